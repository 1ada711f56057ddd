"""Marker gap filling (core/gaps.py): rigid-body fill, spline fill, limits and the report."""

from __future__ import annotations

import numpy as np
import pytest

from legfoot_ros.core.errors import LegfootError
from legfoot_ros.core.gaps import Gap, GapFillConfigError, fill_gaps, kabsch

RATE = 100.0
N = 300
T = np.arange(N) / RATE
CLUSTER_LOCAL = np.array([[0.00, 0.00, 0.00], [0.06, 0.01, 0.00], [0.01, 0.05, 0.01],
                          [0.02, 0.01, 0.07], [0.05, 0.04, 0.03]])  # m, non-coplanar
CLUSTER = ["S1", "S2", "S3", "S4", "S5"]


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation matrix about a unit axis (rad)."""
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * k @ k


def rigid_cluster() -> np.ndarray:
    """(N, 5, 3) markers of one segment moving rigidly: rotation about a turning axis plus a
    walking translation (m)."""
    out = np.empty((N, len(CLUSTER_LOCAL), 3))
    for f, t in enumerate(T):
        r = rotation([0.3, np.cos(t), 0.5], 0.6 * np.sin(2 * np.pi * 0.9 * t))
        p = np.array([1.2 * t, 0.05 * np.sin(2 * np.pi * t), 0.4 + 0.03 * np.cos(2 * np.pi * 2 * t)])
        out[f] = CLUSTER_LOCAL @ r.T + p
    return out


def smooth_marker() -> np.ndarray:
    """(N, 3) smooth marker trajectory (m): walking drift plus 1-2 Hz oscillations."""
    return np.stack([0.4 * T + 0.02 * np.sin(2 * np.pi * T), 0.03 * np.sin(2 * np.pi * 2 * T + 0.3),
                     0.1 + 0.05 * np.cos(2 * np.pi * T)], axis=1)


def test_kabsch_recovers_a_known_rigid_transform():
    """kabsch returns the rotation and translation that generated a point set, residual ~0."""
    r = rotation([1.0, -2.0, 0.5], 2.3)
    t = np.array([0.1, -0.4, 1.0])
    rr, tt, rms = kabsch(CLUSTER_LOCAL, CLUSTER_LOCAL @ r.T + t)
    assert np.allclose(rr, r, atol=1e-12) and np.allclose(tt, t, atol=1e-12) and rms < 1e-12


def test_rigid_fill_reproduces_a_marker_of_a_rigid_cluster():
    """A marker of a rigidly moving cluster removed for 8 frames is put back by rigid fill to
    1e-9 m; the mask flags exactly those samples and the report says 'rigid'."""
    truth = rigid_cluster()
    p = truth.copy()
    p[120:128, 0] = np.nan
    out, report, mask = fill_gaps(p, CLUSTER, RATE, rigid_groups={"shank": CLUSTER})
    assert np.max(np.abs(out[120:128, 0] - truth[120:128, 0])) < 1e-9
    assert report.gaps["S1"] == [(120, 127, "rigid")]
    assert all(report.gaps[m] == [] for m in CLUSTER[1:])
    expected = np.zeros((N, 5), dtype=bool)
    expected[120:128, 0] = True
    assert np.array_equal(mask, expected)
    assert report.rigid_rms_m[("S1", 120)] < 1e-9 and "shank" in report.details[("S1", 120)]
    assert np.array_equal(out[~mask], truth[~mask])


def test_spline_fill_of_a_5_frame_gap_is_accurate():
    """A 5-frame gap in a smooth trajectory (no rigid group) is filled by a cubic spline to within
    0.05 mm (measured 0.018 mm); the neighbouring samples are untouched."""
    truth = smooth_marker()[:, None, :]
    p = truth.copy()
    p[100:105, 0] = np.nan
    out, report, mask = fill_gaps(p, ["M1"], RATE)
    assert report.gaps == {"M1": [Gap(100, 104, "spline")]}
    assert np.max(np.abs(out[100:105, 0] - truth[100:105, 0])) < 5e-5
    assert mask.sum() == 5 and mask[100:105, 0].all()


def test_long_gap_stays_nan_and_is_reported_unfilled():
    """A 25-frame gap (> max_gap_frames = 10) is left NaN, reported 'unfilled' with the reason,
    and not flagged as filled, even when a rigid fill would be possible."""
    p = rigid_cluster()
    p[50:75, 1] = np.nan
    out, report, mask = fill_gaps(p, CLUSTER, RATE, rigid_groups={"shank": CLUSTER})
    assert np.isnan(out[50:75, 1]).all() and not mask.any()
    assert report.gaps["S2"] == [(50, 74, "unfilled")]
    assert "max_gap_frames" in report.details[("S2", 50)]


def test_edge_gaps_are_not_extrapolated():
    """Gaps touching the first or last frame of a marker without a rigid group stay NaN and are
    reported 'unfilled'; with a rigid group they are rigid-filled (no extrapolation in time)."""
    truth = smooth_marker()[:, None, :]
    p = truth.copy()
    p[:3, 0] = np.nan
    p[-4:, 0] = np.nan
    out, report, mask = fill_gaps(p, ["M1"], RATE)
    assert report.gaps["M1"] == [(0, 2, "unfilled"), (N - 4, N - 1, "unfilled")]
    assert np.isnan(out[:3]).all() and np.isnan(out[-4:]).all() and not mask.any()
    assert "edge" in report.details[("M1", 0)]
    cluster = rigid_cluster()
    q = cluster.copy()
    q[:3, 2] = np.nan
    out2, report2, _ = fill_gaps(q, CLUSTER, RATE, rigid_groups={"shank": CLUSTER})
    assert report2.gaps["S3"] == [(0, 2, "rigid")]
    assert np.max(np.abs(out2[:3, 2] - cluster[:3, 2])) < 1e-9


def test_rigid_fill_falls_back_to_spline_with_only_two_group_markers_visible():
    """If in some gap frame only 2 other markers of the group are measured, the gap is filled by
    spline instead, and the report says why."""
    truth = rigid_cluster()[:, :4]
    p = truth.copy()
    p[150:156, 0] = np.nan
    p[152, 3] = np.nan  # leaves S2, S3 only in frame 152
    labels = CLUSTER[:4]
    out, report, mask = fill_gaps(p, labels, RATE, rigid_groups={"shank": labels})
    assert report.gaps["S1"] == [(150, 155, "spline")]
    assert report.gaps["S4"] == [(152, 152, "spline")]  # S1 missing there too: S2, S3 only
    assert "rigid fill not possible" in report.details[("S1", 150)]
    assert np.max(np.abs(out[150:156, 0] - truth[150:156, 0])) < 1e-3
    assert mask[150:156, 0].all()


def test_report_lists_every_gap_exactly_once():
    """With many random gaps on several markers, the report's gaps tile exactly the missing
    samples (no gap missed, none twice, in frame order), every label has an entry, and the mask
    marks exactly the samples of the gaps reported filled."""
    rng = np.random.default_rng(4)
    p = np.concatenate([rigid_cluster(), smooth_marker()[:, None, :]], axis=1)
    labels = CLUSTER + ["M1"]
    for _ in range(40):
        m, start, length = int(rng.integers(0, 6)), int(rng.integers(0, N)), int(rng.integers(1, 30))
        p[start:start + length, m] = np.nan
    missing = np.isnan(p).any(axis=2)
    out, report, mask = fill_gaps(p, labels, RATE, rigid_groups={"shank": CLUSTER})
    assert set(report.gaps) == set(labels)
    cover = np.zeros_like(missing, dtype=int)
    filled = np.zeros_like(missing)
    for m, label in enumerate(labels):
        gaps = report.gaps[label]
        assert [g.start_frame for g in gaps] == sorted(g.start_frame for g in gaps)
        for g in gaps:
            assert g.method in ("rigid", "spline", "unfilled")
            cover[g.start_frame:g.end_frame + 1, m] += 1
            filled[g.start_frame:g.end_frame + 1, m] = g.method != "unfilled"
    assert np.array_equal(cover, missing.astype(int))
    assert np.array_equal(mask, filled)
    assert np.isfinite(out[mask]).all() and np.isnan(out[missing & ~mask]).all()
    assert report.n_gaps == sum(len(v) for v in report.gaps.values())
    assert {k for k in report.details} == {(lab, g.start_frame) for lab in labels for g in report.gaps[lab]}


@pytest.mark.parametrize("kwargs, word", [
    ({"positions_m": np.zeros((10, 2))}, "positions_m"),
    ({"labels": ["A"]}, "labels"),
    ({"labels": ["A", "A"]}, "duplicates"),
    ({"rigid_groups": {"g": ["A", "Z"]}}, "unknown"),
    ({"max_gap_frames": -1}, "max_gap_frames"),
    ({"rate_hz": 0.0}, "rate_hz"),
])
def test_bad_inputs_raise_named_errors(kwargs, word):
    """Malformed positions, labels, groups or limits raise GapFillConfigError naming the argument."""
    args = {"positions_m": np.zeros((10, 2, 3)), "labels": ["A", "B"], "rate_hz": RATE, **kwargs}
    with pytest.raises(GapFillConfigError, match=word) as info:
        fill_gaps(args.pop("positions_m"), args.pop("labels"), args.pop("rate_hz"), **args)
    assert isinstance(info.value, LegfootError)
