"""The progression frame (``core.progression``) on constructed heel paths with a known answer."""

from __future__ import annotations

import numpy as np
import pytest

from legfoot_ros.core.progression import MIN_TRAVEL_M, ProgressionError, progression_frame


def _walk(heading_deg: float, n: int = 200, toe_out_deg: float = 10.0, treadmill: bool = False):
    """A heel walking 3 m along ``heading_deg`` (or, on a treadmill, swinging 0.6 m to and fro
    along it), bobbing and swaying; the forefoot 0.18 m ahead, turned out by ``toe_out_deg``."""
    h = np.radians(heading_deg)
    d = np.array([np.cos(h), np.sin(h), 0.0])
    left = np.array([-np.sin(h), np.cos(h), 0.0])
    s = np.linspace(0.0, 1.0, n)
    along = 0.3 * np.sin(2 * np.pi * 3 * s) if treadmill else 3.0 * s
    heel = along[:, None] * d + 0.02 * np.sin(2 * np.pi * 6 * s)[:, None] * left
    heel[:, 2] = 0.05 + 0.03 * np.abs(np.sin(2 * np.pi * 3 * s))
    t = np.radians(heading_deg - toe_out_deg)
    fore = heel + 0.18 * np.array([np.cos(t), np.sin(t), 0.0])
    return heel, fore, d, left


@pytest.mark.parametrize("heading", [0.0, 90.0, 200.0, -35.0])
def test_overground_the_heels_travel_is_forward_and_ml_points_left(heading):
    """ap = the heel's horizontal travel direction, ml = the walker's left (up x ap), vertical
    = lab z; a lab vector's components are its projections on them."""
    heel, fore, d, left = _walk(heading)
    f = progression_frame(heel, fore)
    np.testing.assert_allclose(f.rotation[0], d, atol=1e-12)
    np.testing.assert_allclose(f.rotation[1], left, atol=1e-12)
    np.testing.assert_allclose(f.rotation[2], [0, 0, 1])
    v = 100.0 * d - 20.0 * left + np.array([0, 0, 700.0])  # braking force, pushing right, up
    np.testing.assert_allclose(f.components(v), [100.0, -20.0, 700.0], atol=1e-9)
    assert f.travel_m == pytest.approx(3.0) and "travel" in f.how


def test_treadmill_uses_the_heels_line_not_the_turned_out_foot():
    """Heel travel below MIN_TRAVEL_M: ap is the line of the heel's to-and-fro motion, forward
    the way the foot points; the 10 deg toe-out does not turn it."""
    heel, fore, d, left = _walk(30.0, treadmill=True)
    assert np.hypot(*(heel[-1] - heel[0])[:2]) < MIN_TRAVEL_M
    f = progression_frame(heel, fore)
    np.testing.assert_allclose(f.rotation[0], d, atol=2e-3)
    assert "treadmill" in f.how


def test_no_direction_is_an_error_naming_the_source():
    """A heel standing still (no travel, no to-and-fro) or never seen has no walking direction."""
    still = np.tile([0.1, 0.2, 0.05], (50, 1))
    with pytest.raises(ProgressionError, match="trial.c3d: no walking direction"):
        progression_frame(still, still + [0.18, 0, 0], source="trial.c3d")
    with pytest.raises(ProgressionError, match="no walking direction"):
        progression_frame(np.full((50, 3), np.nan))
    with pytest.raises(ProgressionError, match="expected \\(frames, 3\\)"):
        progression_frame(np.zeros((50, 2)))
