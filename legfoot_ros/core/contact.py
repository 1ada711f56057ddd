"""The 'foot planted' rule: is a foot resting on the ground, by its markers? (one implementation)

A foot is planted when one of its sole markers (heel M9, metatarsal heads M3, M4) is low, within
``PLANTED_HEIGHT_M`` of the floor under it, and slow, moving horizontally at no more than a
speed limit. The floor under each sole marker is the lowest height that marker has had so far,
seeded with its height in the subject's reference pose (static trial) when that is known: a
running minimum, so that a whole trial and a stream frame by frame give the same answer.

Two limits: ``GROUND_SPEED_M_S`` for "the foot rests on the ground" (a foot on the ground off
the plates has an unmeasured load: no kinetics), and ``ON_PLATE_SPEED_M_S`` for "the foot is on
this plate" (the plate ownership rule, which must already hold while the heel lands).
"""

from __future__ import annotations

from typing import Final

import numpy as np
from legfoot_ros.core.kernels.compiled import kernel
from numpy.typing import NDArray

Array = NDArray[np.float64]

SOLE_CONTACT_MARKERS: Final[tuple[str, ...]] = ("M9", "M3", "M4")
"""Markers near the sole whose height and speed tell that the foot is on the ground."""
PLANTED_HEIGHT_M: Final[float] = 0.03
"""How far above its floor height a sole marker may be, m (heel and metatarsal markers sit a
few mm higher at heel-off and foot-flat than in quiet standing)."""
GROUND_SPEED_M_S: Final[float] = 0.5
"""Horizontal speed limit of a sole marker of a foot resting on the ground, m/s."""
ON_PLATE_SPEED_M_S: Final[float] = 1.0
"""Horizontal speed limit of a sole marker of a foot standing on (or landing on) a plate, m/s."""


@kernel
def planted_frame(z: Array, speed: Array, floor: Array, speed_m_s: float, height_m: float) -> bool:
    """The rule for one frame: some sole marker with height ``z`` (m) within ``height_m`` of its
    ``floor`` (m) and horizontal ``speed`` (m/s) at most ``speed_m_s``; NaN never counts."""
    for i in range(z.shape[0]):
        if z[i] <= floor[i] + height_m and speed[i] <= speed_m_s:
            return True
    return False


@kernel
def _planted_frames(z, speed, floor, speed_m_s, height_m):
    out = np.zeros(z.shape[0], dtype=np.bool_)
    for k in range(z.shape[0]):
        out[k] = planted_frame(z[k], speed[k], floor[k], speed_m_s, height_m)
    return out


def planted(z: Array, speed: Array, floor: Array, speed_m_s: float = GROUND_SPEED_M_S,
            height_m: float = PLANTED_HEIGHT_M) -> NDArray[np.bool_]:
    """``planted_frame`` over frames: ``z``, ``speed`` (n, k) or (k,), ``floor`` (n, k) or (k,)
    (broadcast over frames)."""
    z2 = np.atleast_2d(np.asarray(z, dtype=float))
    sp = np.broadcast_to(np.asarray(speed, dtype=float), z2.shape)
    fl = np.broadcast_to(np.asarray(floor, dtype=float), z2.shape)
    out = _planted_frames(np.ascontiguousarray(z2), np.ascontiguousarray(sp), np.ascontiguousarray(fl),
                          float(speed_m_s), float(height_m))
    return out if np.ndim(z) == 2 else out[0]


__all__ = ["SOLE_CONTACT_MARKERS", "PLANTED_HEIGHT_M", "GROUND_SPEED_M_S", "ON_PLATE_SPEED_M_S", "planted",
           "planted_frame"]
