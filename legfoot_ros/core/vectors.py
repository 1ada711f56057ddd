"""Small vector helpers for the per-frame paths (a handful of 3-vectors a frame, where numpy's
general routines cost more in argument handling than in arithmetic)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def cross(a: Array, b: Array) -> Array:
    """a × b for (..., 3) arrays: the arithmetic of ``np.cross`` (same results to the bit),
    without its axis handling (several times faster on a few vectors)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
