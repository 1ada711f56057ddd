"""The progression frame: lab-independent axes a clinician reads (anterior-posterior,
medio-lateral, vertical).

The lab frame has z up (every reader turns its file that way); its x and y depend on how the
lab laid out its walkway. The progression frame keeps z as ``vertical`` and takes ``ap`` as
the walking direction, horizontal, from the data: the horizontal displacement of the heel
markers from their first to their last position in the trial (summed over the feet tracked). When the heel travels less than
:data:`MIN_TRAVEL_M` (a treadmill) the walking direction is the line along which the heel moves
to and fro (its horizontal positions' principal axis), forward being the way the foot points
(heel to the metatarsal heads); the foot's own axis is not used as the direction, because it
is turned out from the walking line by the foot progression angle. The frame says which.
``ml = vertical x ap`` points to the walker's left (a right-handed frame: ap forward, ml left,
vertical up), for both legs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import LegfootError

Array = NDArray[np.float64]

MIN_TRAVEL_M = 0.5
"""Shortest horizontal heel travel over a trial taken as the walking direction, m."""
MIN_SPREAD_M = 0.1
"""Least to-and-fro heel motion (2 SD along its main line) taken as a treadmill's walking line, m."""
AXES = ("ap", "ml", "vertical")


class ProgressionError(LegfootError, ValueError):
    """No walking direction can be found in the data."""


@dataclass(frozen=True)
class ProgressionFrame:
    """``rotation`` (3, 3): rows are the ap, ml and vertical unit vectors in the lab frame, so
    ``rotation @ v`` gives a lab vector's (ap, ml, vertical) components. ``how`` says where the
    walking direction came from; ``travel_m`` is the heel's horizontal travel."""

    rotation: Array
    how: str
    travel_m: float

    def components(self, vectors: Array) -> Array:
        """(..., 3) lab vectors -> (..., 3) ap, ml, vertical components (same units)."""
        return np.asarray(vectors, dtype=float) @ self.rotation.T

    def to_dict(self) -> dict[str, Any]:
        return {"ap_lab": self.rotation[0].tolist(), "ml_lab": self.rotation[1].tolist(),
                "vertical_lab": self.rotation[2].tolist(), "how": self.how, "heel_travel_m": self.travel_m}


def progression_frame(heels_m: Array | list[Array | None], forefoot_m: Array | None = None, *,
                      source: str = "") -> ProgressionFrame:
    """The progression frame of a trial from the heel markers' trajectories: one (n, 3) array
    or a list of them (the processed foot's first, then the other foot's, or None), m, lab
    frame, NaN where missing; the walking direction is their horizontal displacements from
    first to last tracked sample, summed, and ``travel_m`` their mean length. For a treadmill,
    a forefoot point's trajectory (n, 3) of the first heel's foot (the metatarsal heads'
    midpoint) gives the forward sense. Raises ``ProgressionError`` naming ``source`` when
    neither gives a horizontal direction."""
    where = f"{source}: " if source else ""
    listed = [heels_m] if isinstance(heels_m, np.ndarray) else list(heels_m)
    tracks = []
    for i, h in enumerate(listed):
        if h is None:
            continue
        arr = np.asarray(h, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ProgressionError(f"{where}heel trajectory: expected (frames, 3), got {arr.shape}")
        tracks.append(arr)
    if not tracks:
        raise ProgressionError(f"{where}no walking direction: no heel trajectory given")
    heel = tracks[0]
    ok = np.all(np.isfinite(heel), axis=1)
    total, used = np.zeros(3), 0
    for arr in tracks:
        seen = np.flatnonzero(np.all(np.isfinite(arr), axis=1))
        if seen.size >= 2:
            total[:2] += arr[seen[-1], :2] - arr[seen[0], :2]
            used += 1
    travel = float(np.hypot(total[0], total[1])) / used if used else 0.0
    if used and travel >= MIN_TRAVEL_M:
        what = "the heel's" if used == 1 else "the heels' mean"
        return _frame(total / np.hypot(total[0], total[1]),
                      f"walking direction: {what} horizontal travel over the trial ({travel:.2f} m)", travel)
    if forefoot_m is not None and ok.sum() >= 2:
        # a treadmill: the heel moves to and fro along the belt, the line of its horizontal
        # positions' largest spread; forward is the sense the foot points along it
        xy = heel[ok, :2] - heel[ok, :2].mean(axis=0)
        w, v = np.linalg.eigh(xy.T @ xy / len(xy))
        spread = float(2.0 * np.sqrt(max(w[-1], 0.0)))
        fore = np.asarray(forefoot_m, dtype=float)
        if fore.shape == heel.shape and spread >= MIN_SPREAD_M:
            both = ok & np.all(np.isfinite(fore), axis=1)
            if both.any():
                foot = (fore[both] - heel[both])[:, :2].mean(axis=0)
                axis = np.array([v[0, -1], v[1, -1], 0.0])
                sense = float(np.dot(axis[:2], foot))
                if abs(sense) > 1e-3:
                    return _frame(np.sign(sense) * axis,
                                  f"the line of the heel's to-and-fro motion ({spread:.2f} m, 2 SD), forward the "
                                  f"way the foot points (the heel travelled only {travel:.2f} m < {MIN_TRAVEL_M} m "
                                  f"over the trial: a treadmill?)", travel)
    raise ProgressionError(f"{where}no walking direction: the heel travels {travel:.2f} m (expected >= "
                           f"{MIN_TRAVEL_M} m), and neither moves to and fro by {MIN_SPREAD_M} m with a known "
                           f"forefoot (a treadmill) nor has two finite samples")


def _frame(ap: Array, how: str, travel: float) -> ProgressionFrame:
    up = np.array([0.0, 0.0, 1.0])
    ml = np.cross(up, ap)
    return ProgressionFrame(np.array([ap, ml / np.linalg.norm(ml), up]), how, travel)
