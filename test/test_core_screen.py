"""The frame screen (``core.screen``, one compiled call a frame) against its rule written again in
numpy here: a marker with a coordinate beyond ±100 m or infinite is removed whole (NaN is an
occlusion, no fault); a plate whose force or free moment is beyond its bound or infinite, or
whose COP is so while the plate is loaded (|Fz| at the contact threshold or more), is removed
whole; each frame counts once per kind found (infinite, finite beyond a bound)."""

from __future__ import annotations

import numpy as np

from legfoot_ros.core import screen


def _reference(rows: np.ndarray, bounds: np.ndarray, threshold_n: float | None) -> tuple[np.ndarray, bool, bool]:
    """(rows screened, an infinite value removed, a finite value removed) by the rule in numpy."""
    out = rows.copy()
    beyond = np.abs(out) > bounds
    if threshold_n is not None:
        loaded = np.abs(out[:, 2]) >= threshold_n
        beyond[:, 3:6] &= loaded[:, None]
    removed = out[beyond]
    out[beyond.any(axis=1)] = np.nan
    return out, bool(np.isinf(removed).any()), bool(np.isfinite(removed).any())


def _frames(rng: np.random.Generator, shape: tuple[int, int], scale: float, bounds: np.ndarray):
    """Random frames with, here and there, NaN, ±inf and values just above and below the bounds."""
    for k in range(400):
        x = rng.normal(size=shape) * scale
        for _ in range(k % 4):
            i, j = rng.integers(shape[0]), rng.integers(shape[1])
            x[i, j] = rng.choice([np.nan, np.inf, -np.inf, bounds[j] * 1.000001, -bounds[j] * 0.999999,
                                  bounds[j] * 3.0, 1e300])
        yield x


def test_markers_are_screened_as_the_rule_says():
    rng = np.random.default_rng(3)
    s = screen.FrameScreen()
    counts = {k: 0 for k in screen.KINDS}
    bounds = np.full(3, screen.MARKER_BOUND_M)
    for x in _frames(rng, (26, 3), 1.0, bounds):
        want, inf, finite = _reference(x, bounds, None)
        got = x.copy()
        assert s.markers(got) == (inf or finite)
        np.testing.assert_array_equal(got, want)
        counts[screen.MARKER_NON_FINITE] += inf
        counts[screen.MARKER_BEYOND_BOUND] += finite
    assert s.counts == counts and counts[screen.MARKER_NON_FINITE] > 50 and counts[screen.MARKER_BEYOND_BOUND] > 50


def test_plates_are_screened_as_the_rule_says_the_cop_only_while_loaded():
    rng = np.random.default_rng(4)
    s = screen.FrameScreen()
    counts = {k: 0 for k in screen.KINDS}
    bounds = np.array([screen.PLATE_FORCE_BOUND_N] * 3 + [screen.COP_BOUND_M] * 3 + [screen.PLATE_MOMENT_BOUND_NM] * 3)
    cop_only = 0
    for x in _frames(rng, (4, 9), 30.0, bounds):
        want, inf, finite = _reference(x, bounds, 20.0)
        got = x.copy()
        assert s.plates(got, threshold_n=20.0) == (inf or finite)
        np.testing.assert_array_equal(got, want)
        counts[screen.PLATE_NON_FINITE] += inf
        counts[screen.PLATE_BEYOND_BOUND] += finite
        cop_only += bool(((np.abs(x[:, 3:6]) > bounds[3:6]).any(axis=1) & (np.abs(x[:, 2]) < 20.0)).any())
    assert s.counts == counts and cop_only > 10  # an unloaded plate's wild COP was met, and kept


def test_a_strided_or_float32_frame_is_screened_in_place_too():
    """The compiled call takes C-contiguous float64 rows: other arrays are screened through a copy
    written back, with the same result."""
    s = screen.FrameScreen()
    big = np.zeros((6, 3))
    big[::2][1, 0] = np.inf
    view = big[::2]
    assert s.markers(view) and np.isnan(big[2]).all() and np.isfinite(np.delete(big, 2, axis=0)).all()
    small = np.zeros((2, 9), dtype=np.float32)
    small[1, 0] = 3e4
    assert s.plates(small, threshold_n=20.0) and np.isnan(small[1]).all() and not np.isnan(small[0]).any()
    assert s.counts[screen.MARKER_NON_FINITE] == 1 and s.counts[screen.PLATE_BEYOND_BOUND] == 1
