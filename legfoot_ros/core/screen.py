"""Screening of one frame's numbers before they reach a filter: values no capture system can
measure (±inf, or beyond the bounds below) are removed and counted by kind.

Every path runs it where its frames enter the numerical core: the leg processor (``legfoot
process``, the dynamics node) and the filter node. A removed value becomes NaN, the mark of a
sample that is not known: a marker's three coordinates together, a plate's whole wrench. The
filters then treat it as a gap (their state is not poisoned, as it would be by one 1e9 m sample
or by an infinity, which they refuse), and the frame gets no kinetics. NaN itself is not a
fault: it is how an occluded marker or an unknown plate sample arrives.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

MARKER_BOUND_M: Final[float] = 100.0
"""A marker coordinate beyond ±100 m is not a measurement: the largest motion-capture volumes
are tens of metres across, and a unit slip (mm read as m) lands at kilometres."""
PLATE_FORCE_BOUND_N: Final[float] = 20_000.0
"""A force component beyond ±20 kN: above the range of gait force plates (typically 10-20 kN
vertical) and about 25 body weights of an 80 kg subject."""
PLATE_MOMENT_BOUND_NM: Final[float] = 2_000.0
"""A free-moment component beyond ±2 kN·m (walking gives under 20 N·m)."""
COP_BOUND_M: Final[float] = MARKER_BOUND_M
"""A centre of pressure beyond ±100 m, where the plate is loaded (at or above the contact
threshold; an unloaded plate's COP is undefined and not used)."""

MARKER_NON_FINITE: Final[str] = "marker_non_finite"
MARKER_BEYOND_BOUND: Final[str] = "marker_beyond_bound"
PLATE_NON_FINITE: Final[str] = "plate_non_finite"
PLATE_BEYOND_BOUND: Final[str] = "plate_beyond_bound"
KINDS: Final[tuple[str, ...]] = (MARKER_NON_FINITE, MARKER_BEYOND_BOUND, PLATE_NON_FINITE, PLATE_BEYOND_BOUND)
"""The kinds of screened value, each counted per frame that has one (``FrameScreen.counts``)."""

_PLATE_BOUNDS = np.array([PLATE_FORCE_BOUND_N] * 3 + [COP_BOUND_M] * 3 + [PLATE_MOMENT_BOUND_NM] * 3)


class FrameScreen:
    """Screens frames and counts, per kind, the frames that had a value removed.

    ``markers``: (M, 3) m, lab frame; ``plates``: (P, 9) force N, COP m, free moment N·m, with
    the contact threshold ``threshold_n`` (N) on the vertical force deciding whether the COP is
    in use. Both are edited in place (removed values set to NaN)."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {k: 0 for k in KINDS}

    def markers(self, markers: Array) -> bool:
        """Remove the markers with a coordinate that is infinite or beyond ``MARKER_BOUND_M``;
        True when any was removed (the frame's count of each kind found goes up by one)."""
        beyond = np.abs(markers) > MARKER_BOUND_M  # NaN compares False: an occlusion is no fault
        if not beyond.any():
            return False
        self._count(markers[beyond], MARKER_NON_FINITE, MARKER_BEYOND_BOUND)
        markers[beyond.any(axis=-1)] = np.nan
        return True

    def plates(self, plates: Array, threshold_n: float) -> bool:
        """Remove the plates whose force or free moment is infinite or beyond its bound, or whose
        COP is so while the plate is loaded (vertical force at ``threshold_n`` or more); True
        when any was removed."""
        if plates.size == 0:
            return False
        beyond = np.abs(plates) > _PLATE_BOUNDS
        loaded = np.abs(plates[:, 2]) >= threshold_n  # a NaN force is not loaded: its COP is not read
        beyond[:, 3:6] &= loaded[:, None]
        if not beyond.any():
            return False
        self._count(plates[beyond], PLATE_NON_FINITE, PLATE_BEYOND_BOUND)
        plates[beyond.any(axis=1)] = np.nan
        return True

    def _count(self, removed: Array, non_finite: str, beyond: str) -> None:
        """One frame more for each kind among the ``removed`` values (infinite, finite beyond a bound)."""
        if np.isinf(removed).any():
            self.counts[non_finite] += 1
        if np.isfinite(removed).any():
            self.counts[beyond] += 1
