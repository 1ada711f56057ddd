"""The leg processor after a gap, a step in the frame times or a value no capture system measures
(issue #15 points 1 and 8): the stream restarts its estimates, the frames until they are valid
again carry no kinetics (flagged ``settling``), a removed value is counted by kind, and no
frame's joint moment departs from the same frame of the stream that had no fault.

The reference is the same stream fed the unspoiled trial: a fault may cost kinetics, it must not
change them. Before the restart rule the first frames after a 150-frame gap were off by up to
36 N·m (fixed lag 10) and 130 N·m (causal) on chiba a03, and an infinite sample raised."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from legfoot_ros.core import screen
from legfoot_ros.core.leg import (QUALITY_IMPLAUSIBLE_INPUT, QUALITY_SETTLING, LegConfigError, LegProcessor,
                                  settle_frames)
from support import DATA

CHIBA03 = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"
pytestmark = pytest.mark.skipif(not CHIBA03.exists(), reason=f"shared data not found: {CHIBA03}")

TOLERANCE_NM = 3.0
"""Largest departure allowed from the unspoiled stream, N·m: the restarted filters see a shorter
history than the unspoiled ones (measured: at most 1.4 N·m once settled); a spike is tens."""
STAGES = [("fixed_lag", 10), ("causal", 0)]


@pytest.fixture(scope="module")
def trial():
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.pipeline import leg_calibration, leg_inputs

    t = read_trial(CHIBA03)
    mmap = load_marker_map("chiba_msfoot")
    cal = leg_calibration(t, mmap, "right", mass_kg=57.0, height_m=1.555)
    return cal, leg_inputs(t, mmap, "right")


def _stream(trial, stage, lag, own=None, other=None, plates=None, time_s=None):
    cal, inp = trial
    sp = LegProcessor(cal, rate_hz=inp.rate_hz, stage=stage, lag_frames=lag, n_plates=inp.plates.shape[1],
                      plate_outlines=inp.plate_outlines)
    own = inp.own_m if own is None else own
    other = inp.other_m if other is None else other
    plates = inp.plates if plates is None else plates
    time_s = inp.time_s if time_s is None else time_s
    out = {}  # by the frame's index in the unspoiled trial (its capture time)
    index = lambda f: round((f.time_s - inp.time_s[0]) * inp.rate_hz)  # noqa: E731
    for k in range(len(time_s)):
        for f in sp.push_all(time_s[k], own[k], other[k], plates[k]):
            out[index(f)] = f
    for f in sp.flush():
        out[index(f)] = f
    return sp, out


def _departure(ref: dict, got: dict) -> float:
    """Largest |moment difference| over the frames both give kinetics, N·m."""
    d = [np.abs(got[k].result.joint_moments - ref[k].result.joint_moments).max()
         for k in got if got[k].result is not None and k in ref and ref[k].result is not None]
    return max(d) if d else 0.0


@pytest.fixture(scope="module")
def unspoiled(trial):
    return {s: _stream(trial, s, lag)[1] for s, lag in STAGES + [("none", 0)]}


AFTER_GAP_FRAMES = 120
"""Frames after a gap's end (plus the lag) whose moments are compared: 0.8 s at 150 Hz, over
four times the causal settling and many time constants of the 6 Hz filters, so a spike from
the restart would be inside it."""


def _gapped(trial, stage, lag, starts):
    """For each frame of ``starts``: the unspoiled stream's processor as it was before that frame
    (a deep copy taken in one pass), for the caller to feed the spoiled frames from there.
    Returns {start: processor}."""
    cal, inp = trial
    sp = LegProcessor(cal, rate_hz=inp.rate_hz, stage=stage, lag_frames=lag, n_plates=inp.plates.shape[1],
                      plate_outlines=inp.plate_outlines)
    at = {}
    for k in range(max(starts) + 1):
        if k in starts:
            at[k] = copy.deepcopy(sp)
        if k < max(starts):
            sp.push_all(inp.time_s[k], inp.own_m[k], inp.other_m[k], inp.plates[k])
    return at


@pytest.mark.parametrize("stage,lag", STAGES)
@pytest.mark.parametrize("fault", ["all markers 150 frames", "ankle marker 30 frames", "heel marker 5 frames"])
def test_no_spike_after_a_marker_gap(trial, unspoiled, stage, lag, fault):
    """A gap anywhere in the trial (every 25 frames): the moments after it stay within
    ``TOLERANCE_NM`` of the unspoiled stream, and the frames right after it are flagged settling.
    Each gapped stream is the unspoiled one up to the gap (its processor copied there), so only
    the gap and the ``AFTER_GAP_FRAMES`` after it are streamed again."""
    _, inp = trial
    n = len(inp.time_s)
    length, cols = {"all markers 150 frames": (150, slice(None)), "ankle marker 30 frames": (30, [3]),
                    "heel marker 5 frames": (5, [8])}[fault]
    starts = list(range(20, n - length - 40, 25))
    index = lambda f: round((f.time_s - inp.time_s[0]) * inp.rate_hz)  # noqa: E731
    worst = 0.0
    settling = 0
    for start, sp in _gapped(trial, stage, lag, starts).items():
        own, other = inp.own_m.copy(), inp.other_m.copy()
        own[start:start + length, cols] = np.nan
        if cols == slice(None):
            other[start:start + length] = np.nan
        got = {}
        for k in range(start, min(n, start + length + lag + AFTER_GAP_FRAMES)):
            for f in sp.push_all(inp.time_s[k], own[k], other[k], inp.plates[k]):
                got[index(f)] = f
        worst = max(worst, _departure(unspoiled[stage], got))
        settling += sp.counts[QUALITY_SETTLING] > 0
    assert worst <= TOLERANCE_NM, f"{stage}: a moment {worst:.1f} N·m off the unspoiled stream after a gap"
    assert settling == len(starts)


@pytest.mark.parametrize("stage,lag", STAGES)
def test_lost_frames_restart_the_stream(trial, unspoiled, stage, lag):
    """Twenty frames never arrive (a step of 21 periods in the frame times): the stream restarts
    once there, and the moments after it match the unspoiled stream's at the same capture times."""
    _, inp = trial
    keep = np.r_[0:300, 320:len(inp.time_s)]
    sp, got = _stream(trial, stage, lag, inp.own_m[keep], inp.other_m[keep], inp.plates[keep], inp.time_s[keep])
    assert sp.restarts == 1
    assert _departure(unspoiled[stage], got) <= TOLERANCE_NM
    assert any(f.quality & QUALITY_SETTLING for k, f in got.items() if k >= 320)


@pytest.mark.parametrize("stage,lag", STAGES + [("none", 0)])
@pytest.mark.parametrize("where,value,kind", [
    ("marker", np.inf, screen.MARKER_NON_FINITE), ("marker", -np.inf, screen.MARKER_NON_FINITE),
    ("marker", 1e9, screen.MARKER_BEYOND_BOUND), ("plate", np.inf, screen.PLATE_NON_FINITE),
    ("plate", 3e5, screen.PLATE_BEYOND_BOUND), ("cop", 1e6, screen.PLATE_BEYOND_BOUND)])
def test_a_value_no_capture_system_measures_is_removed_and_counted(trial, unspoiled, stage, lag, where, value,
                                                                     kind):
    """One frame in stance with an infinite or absurd value: no exception, that frame has no
    kinetics (flagged ``implausible_input``), the kind is counted once, and no other frame's
    moment departs from the unspoiled stream beyond the tolerance (before: an infinity raised,
    a 3e5 N force gave 1e7 N·m)."""
    _, inp = trial
    own, plates = inp.own_m.copy(), inp.plates.copy()
    k = 320  # mid-stance of the right foot, on plate 1 or 2
    loaded = int(np.nanargmax(plates[k, :, 2]))
    if where == "marker":
        own[k, 3, 1] = value
    elif where == "plate":
        plates[k, loaded, 2] = value
    else:
        plates[k, loaded, 3] = value
    start = k - 20  # the stream is the unspoiled one up to here: its processor copied there streams on
    (sp,) = _gapped(trial, stage, lag, [start]).values()
    index = lambda f: round((f.time_s - inp.time_s[0]) * inp.rate_hz)  # noqa: E731
    got = {index(f): f for j in range(start, k + lag + AFTER_GAP_FRAMES)
           for f in sp.push_all(inp.time_s[j], own[j], inp.other_m[j], plates[j])}
    assert sp.screen.counts[kind] == 1
    assert sum(sp.screen.counts.values()) == 1  # the unspoiled trial up to the copy has none
    assert got[k].result is None and got[k].quality & QUALITY_IMPLAUSIBLE_INPUT
    assert _departure(unspoiled[stage], got) <= TOLERANCE_NM


def test_an_unloaded_plate_s_centre_of_pressure_is_not_screened():
    """Below the contact threshold a plate's COP (moment over a force near zero) is undefined and
    may be anything: it is not a fault."""
    s = screen.FrameScreen()
    plates = np.array([[0.0, 0.0, 2.0, 1e7, -1e7, 0.0, 0.0, 0.0, 0.0]])
    assert not s.plates(plates, threshold_n=20.0)
    assert np.isfinite(plates).all() and sum(s.counts.values()) == 0


def test_settle_frames_by_stage():
    """Fixed lag: ``padlen + 1 - lag`` frames (none once the lag covers the smoother's redo of a
    segment start); causal: one period of the marker cutoff; zero phase: none."""
    assert settle_frames("fixed_lag", 150.0, 6.0, 10, 12) == 3
    assert settle_frames("fixed_lag", 150.0, 6.0, 13, 12) == 0
    assert settle_frames("causal", 150.0, 6.0, 0, 0) == 25
    assert settle_frames("causal", 300.0, 6.0, 0, 0) == 50
    assert settle_frames("zero_phase", 150.0, 6.0, 0, 12) == 0


def test_a_lag_past_the_segment_start_redo_needs_no_settling(trial):
    """With a fixed lag of padlen + 1 frames the smoother has redone a segment's start before it
    estimates it, so a gap leaves no spike though no frame is held back for settling: the rule's
    fixed-lag count is the smoother's own edge, not a guess."""
    cal, inp = trial
    sp = LegProcessor(cal, rate_hz=inp.rate_hz, stage="fixed_lag", lag_frames=13, n_plates=inp.plates.shape[1])
    assert sp.settle_frames == 0
    ref = _stream(trial, "fixed_lag", 13)[1]
    own, other = inp.own_m.copy(), inp.other_m.copy()
    own[150:300] = np.nan
    other[150:300] = np.nan
    _, got = _stream(trial, "fixed_lag", 13, own, other)
    assert _departure(ref, got) <= TOLERANCE_NM


def test_upstream_settle_frames_is_validated(trial):
    cal, inp = trial
    with pytest.raises(LegConfigError, match="upstream_settle_frames"):
        LegProcessor(cal, rate_hz=inp.rate_hz, stage="none", upstream_settle_frames=-1)
    assert LegProcessor(cal, rate_hz=150.0, stage="none").settle_frames == 25  # as if causal, unknown upstream
