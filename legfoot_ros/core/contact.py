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


def planted(z: Array, speed: Array, floor: Array, speed_m_s: float = GROUND_SPEED_M_S,
            height_m: float = PLANTED_HEIGHT_M) -> NDArray[np.bool_]:
    """The rule, over the last axis (the sole markers): any marker with height ``z`` (m) within
    ``height_m`` of its ``floor`` (m) and horizontal ``speed`` (m/s) at most ``speed_m_s``.
    Unknown values (NaN) never count. Works on one frame (k,) or on frames (n, k)."""
    with np.errstate(invalid="ignore"):
        ok = (z <= floor + height_m) & (speed <= speed_m_s)
    return np.any(ok, axis=-1)


def running_floor(z: Array, seed: Array | None = None) -> Array:
    """Floor height under each sole marker at every frame, (n, k) m: the lowest finite height so
    far (NaN samples skipped), starting from ``seed`` (k,) (reference-pose heights) if given."""
    zz = np.where(np.isfinite(z), z, np.inf)
    if seed is not None:
        zz = np.vstack([np.where(np.isfinite(seed), seed, np.inf)[None], zz])
        out = np.minimum.accumulate(zz, axis=0)[1:]
    else:
        out = np.minimum.accumulate(zz, axis=0)
    return np.where(np.isfinite(out), out, np.nan)


__all__ = ["SOLE_CONTACT_MARKERS", "PLANTED_HEIGHT_M", "GROUND_SPEED_M_S", "ON_PLATE_SPEED_M_S", "planted",
           "running_floor"]
