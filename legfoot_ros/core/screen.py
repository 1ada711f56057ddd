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

from legfoot_ros.core.kernels.compiled import kernel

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
    in use. Both are edited in place (removed values set to NaN). One compiled call a frame
    (``_screen_rows``)."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {k: 0 for k in KINDS}
        self._found = np.zeros(2, dtype=np.int64)

    def markers(self, markers: Array) -> bool:
        """Remove the markers with a coordinate that is infinite or beyond ``MARKER_BOUND_M``;
        True when any was removed (the frame's count of each kind found goes up by one)."""
        return self._screen(markers, _MARKER_BOUNDS, 3, np.inf, MARKER_NON_FINITE, MARKER_BEYOND_BOUND)

    def plates(self, plates: Array, threshold_n: float) -> bool:
        """Remove the plates whose force or free moment is infinite or beyond its bound, or whose
        COP is so while the plate is loaded (vertical force at ``threshold_n`` or more); True
        when any was removed."""
        return self._screen(plates, _PLATE_BOUNDS, 3, float(threshold_n), PLATE_NON_FINITE, PLATE_BEYOND_BOUND)

    def _screen(self, rows: Array, bounds: Array, cop_from: int, threshold_n: float, non_finite: str,
                beyond: str) -> bool:
        if rows.size == 0:
            return False
        flat = rows if rows.flags.c_contiguous and rows.dtype == np.float64 else np.ascontiguousarray(rows, dtype=float)
        found = self._found
        removed = _screen_rows(flat.reshape(-1, bounds.size), bounds, cop_from, threshold_n, found)
        if flat is not rows:
            rows[...] = flat
        if removed:
            if found[0]:
                self.counts[non_finite] += 1
            if found[1]:
                self.counts[beyond] += 1
        return bool(removed)


_MARKER_BOUNDS = np.full(3, MARKER_BOUND_M)


@kernel
def _screen_rows(rows, bounds, cop_from, threshold_n, found):
    """Screen ``rows`` (R, C) in place against ``bounds`` (C,): a row with a value beyond its
    bound (|v| > bound; NaN compares False) is set to NaN, except that columns ``cop_from`` to
    ``cop_from + 2`` count only in a row whose column 2 is at ``threshold_n`` or more in
    magnitude (a plate's COP while loaded; marker rows have 3 columns, none of them a COP's).
    ``found`` (2,): 1 where a removed value was infinite, 1 where one was finite. Returns whether
    a row was removed."""
    found[0] = 0
    found[1] = 0
    removed = False
    n_cols = rows.shape[1]
    for r in range(rows.shape[0]):
        loaded = abs(rows[r, 2]) >= threshold_n  # a NaN force is not loaded
        bad = False
        for c in range(n_cols):
            if cop_from <= c < cop_from + 3 and not loaded:
                continue
            v = rows[r, c]
            if abs(v) > bounds[c]:
                bad = True
                if np.isinf(v):
                    found[0] = 1
                else:
                    found[1] = 1
        if bad:
            removed = True
            for c in range(n_cols):
                rows[r, c] = np.nan
    return removed
