"""Gait events from plates and from foot kinematics, strides, normalisation to the gait cycle."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from legfoot_ros.core.events import (
    IC,
    TO,
    GaitEvent,
    InvalidEventInputError,
    Stride,
    StrideOutOfRangeError,
    contact_intervals,
    detect_events,
    kinematic_events,
    normalize_to_cycle,
    plate_events,
    strides,
)
from legfoot_ros.core.forceplates import assign_plates
from test_core_forceplates import PLATE_RATE, RATE, chiba_trial, stance_plate, walk

FRAME = 1.0 / RATE

# --------------------------------------------------------------------------- synthetic walk

STRIDE, STANCE = 1.10, 0.66
RIGHT_IC = [0.2033 + i * STRIDE for i in range(-1, 4)]
LEFT_IC = [0.7517 + i * STRIDE for i in range(-1, 4)]
RIGHT_X = [-1.15 + 1.2 * i for i in range(5)]
LEFT_X = [-0.55 + 1.2 * i for i in range(5)]
EDGE = 0.015 * 20.0 / 700.0  # the 20 N crossing lies 0.43 ms inside the 15 ms force edges


@pytest.fixture(scope="module")
def walk_trial():
    """Four strides per foot; plates under the right stance at x = 1.25 m and the left stance
    at x = 1.85 m only; the other stances are off the plates. Event times off the frame grid."""
    t = np.arange(0.0, 4.0, FRAME)
    tp = np.arange(0.0, 4.0, 1 / PLATE_RATE)
    right = walk(t, [(ic, ic + STANCE, x) for ic, x in zip(RIGHT_IC, RIGHT_X)], -0.08, "right")
    left = walk(t, [(ic, ic + STANCE, x) for ic, x in zip(LEFT_IC, LEFT_X)], 0.08, "left")
    plates = [stance_plate("P1", 1.2, 1.7, -0.25, 0.25, tp, RIGHT_IC[2], RIGHT_IC[2] + STANCE, RIGHT_X[2], -0.08),
              stance_plate("P2", 1.8, 2.3, -0.25, 0.25, tp, LEFT_IC[2], LEFT_IC[2] + STANCE, LEFT_X[2], 0.08)]
    feet = {"right": right, "left": left}
    return t, feet, assign_plates(plates, feet, t)


def _nearest(events, side, kind, t):
    cands = [e for e in events if e.side == side and e.kind == kind]
    return min(cands, key=lambda e: abs(e.time_s - t))


def test_synthetic_plate_events_within_one_frame(walk_trial):
    """A synthetic GRF (15 ms edges) at 1500 Hz with markers at 150 Hz: the plate IC and TO of
    each foot lie within one frame of the true 20 N crossings — within 0.05 frame when timed on
    the plate samples (the default), within 0.7 frame when timed on the box-averaged frames
    (the frame average starts rising up to half a frame before the edge)."""
    t, feet, a = walk_trial
    for side, ics in (("right", RIGHT_IC), ("left", LEFT_IC)):
        load = a[side]
        frames_only = replace(load, plate_samples={})
        for ev, tol in ((plate_events(load), 0.05), (plate_events(frames_only), 0.7)):
            assert [e.kind for e in ev] == [IC, TO]
            assert abs(ev[0].time_s - (ics[2] + EDGE)) < tol * FRAME
            assert abs(ev[1].time_s - (ics[2] + STANCE - EDGE)) < tol * FRAME


def test_synthetic_kinematic_events_within_one_frame(walk_trial):
    """Foot-velocity algorithm on the synthetic foot markers (vertical velocity peaking at TO,
    troughing at IC): every IC whose preceding mid-swing and every TO whose following mid-swing
    lie inside the trial is found within one frame (measured: < 0.01 frame), and no spurious
    events appear."""
    t, feet, _ = walk_trial
    for side, ics in (("right", RIGHT_IC), ("left", LEFT_IC)):
        ev = kinematic_events(t, feet[side], side, cutoff_hz=None)
        tos = [ic + STANCE for ic in ics]
        mid = [(to + ic) / 2 for to, ic in zip(tos, ics[1:])]  # mid-swing after each TO
        true = sorted([(ic, IC) for ic, m in zip(ics[1:], mid) if m > t[0] and ic < t[-1]] +
                      [(to, TO) for to, m in zip(tos, mid) if m < t[-1] and to > t[0]])
        assert [e.kind for e in ev] == [k for _, k in true]
        for e, (tt, _) in zip(ev, true):
            assert abs(e.time_s - tt) <= FRAME, (side, e, tt)


def test_detect_events_prefers_plates_and_reports_the_kinematic_error(walk_trial):
    """detect_events: on-plate events come from the plates (source 'plate') with the
    kinematic estimate's error (within a frame here); off-plate steps come from the kinematics;
    each true event appears exactly once."""
    t, feet, a = walk_trial
    ev = detect_events(t, feet, a.feet, cutoff_hz=None)
    for side, ics in (("right", RIGHT_IC), ("left", LEFT_IC)):
        mine = [e for e in ev if e.side == side]
        assert len(mine) == len(kinematic_events(t, feet[side], side, cutoff_hz=None))
        for kind, tt in ((IC, ics[2] + EDGE), (TO, ics[2] + STANCE - EDGE)):
            e = _nearest(ev, side, kind, tt)
            assert e.source == "plate" and abs(e.kinematic_error_s) <= FRAME
        e = _nearest(ev, side, IC, ics[3])  # off the plates
        assert e.source == "kinematic" and math.isnan(e.kinematic_error_s) and abs(e.time_s - ics[3]) <= FRAME
    st = strides(ev, "right")
    assert len(st) == 2 and all(abs(s.duration_s - STRIDE) <= 2 * FRAME for s in st)
    assert all(abs(s.stance_fraction - STANCE / STRIDE) < 0.02 for s in st)


# --------------------------------------------------------------------------- contact intervals


def test_contact_intervals_interpolate_crossings_and_reject_short_contacts():
    """Threshold crossings are linearly interpolated (exact on a linear ramp); a 50 ms blip is
    shorter than the 0.1 s minimum contact and dropped; a contact already under way at the first
    sample has no IC (NaN), one running into NaN force has no TO; a short gap is merged only
    when asked."""
    t = np.arange(0, 2.0, 0.01)
    fz = np.zeros_like(t)
    ramp = (t >= 0.2) & (t < 0.6)
    fz[ramp] = 1000.0 * (t[ramp] - 0.2)  # crosses 20 N at 0.22 s
    fz[(t >= 0.6) & (t < 0.9)] = 400.0
    fz[(t >= 1.0) & (t < 1.05)] = 300.0  # blip
    fz[(t >= 1.3) & (t < 1.5)] = 300.0
    fz[(t >= 1.52) & (t < 1.7)] = 300.0
    fz[t >= 1.7] = np.nan
    got = contact_intervals(t, fz)
    assert len(got) == 3
    assert got[0][0] == pytest.approx(0.22) and 0.89 < got[0][1] < 0.90
    assert got[2][1] != got[2][1]  # NaN: runs into unknown force
    merged = contact_intervals(t, fz, merge_gap_s=0.035)
    assert len(merged) == 2 and math.isnan(merged[1][1])
    lead = contact_intervals(t, np.where(t < 0.5, 500.0, 0.0))
    assert math.isnan(lead[0][0]) and lead[0][1] == pytest.approx(0.49 + 0.01 * 480 / 500)
    with pytest.raises(InvalidEventInputError, match="threshold_n"):
        contact_intervals(t, fz, threshold_n=0.0)


# --------------------------------------------------------------------------- strides, normalisation


def test_strides_pair_each_ic_with_the_next_and_need_a_toe_off_inside():
    """IC -> next IC of the same foot with that foot's TO between them; an IC pair without TO
    (missed event) is skipped; the other foot's events are ignored."""
    ev = [GaitEvent("right", IC, 0.0, "plate"), GaitEvent("left", TO, 0.1, "plate"),
          GaitEvent("right", TO, 0.6, "plate"), GaitEvent("left", IC, 0.55, "plate"),
          GaitEvent("right", IC, 1.0, "kinematic"), GaitEvent("right", IC, 2.0, "kinematic"),
          GaitEvent("right", TO, 2.62, "kinematic"), GaitEvent("right", IC, 3.0, "kinematic")]
    st = strides(ev, "right")
    assert st == [Stride("right", 0.0, 0.6, 1.0), Stride("right", 2.0, 2.62, 3.0)]
    assert st[0].stance_fraction == pytest.approx(0.6) and strides(ev, "left") == []
    with pytest.raises(InvalidEventInputError, match="side"):
        strides(ev, "both")


def test_normalize_to_cycle_is_linear_keeps_nan_and_checks_the_range():
    """101 points over 0..100 % of the stride: a linear signal maps exactly (also in several
    columns); a NaN sample makes only the points interpolated from it NaN; a stride outside the
    data raises StrideOutOfRangeError."""
    t = np.arange(0, 2.0, 0.01)
    v = np.stack([3.0 * t + 1.0, -t], axis=1)
    s = Stride("left", 0.203, 0.8, 1.297)
    out = normalize_to_cycle(t, v, s)
    x = np.linspace(s.start_s, s.end_s, 101)
    assert out.shape == (101, 2) and np.allclose(out, np.stack([3 * x + 1, -x], 1))
    y = 3.0 * t
    y[60] = np.nan  # t = 0.60 s
    o = normalize_to_cycle(t, y, s)
    bad = np.isnan(o)
    assert bad.any() and np.all(np.abs(x[bad] - 0.60) < 0.01) and np.allclose(o[~bad], 3 * x[~bad])
    with pytest.raises(StrideOutOfRangeError, match="inside the data"):
        normalize_to_cycle(t, y, Stride("left", 1.5, 2.0, 2.5))


def test_kinematic_events_refuse_bad_inputs():
    """Missing heel/toe markers, a non-uniform frame rate and an unknown side are refused."""
    t = np.arange(50) / RATE
    m = {"M9": np.zeros((50, 3)), "M2": np.zeros((50, 3))}
    with pytest.raises(InvalidEventInputError, match="'M2'"):
        kinematic_events(t, {"M9": m["M9"]}, "right")
    with pytest.raises(InvalidEventInputError, match="uniform"):
        kinematic_events(t ** 1.1, m, "right")
    with pytest.raises(InvalidEventInputError, match="side"):
        kinematic_events(t, m, "centre")


# --------------------------------------------------------------------------- real trials

# The chiba C3D events were written by fmoissenet/GaitEventsAlgorithms (commit be9ca55,
# NormSubjects/MAIN_SOFAMEA2020.m + setMeasuredEstimatedGaitEvents.m): mFS = first frame whose
# Fourier-resampled (interpft), 10 N-thresholded plate force exceeds 1e-4, written at time
# (index_1based + first_frame_1based)/rate, i.e. 2 frames after that frame's own time; mFO has
# one more frame (find(...) + temp1 without -1): 3 frames late.
WRITER_OFFSET_FRAMES = {IC: 2.0, TO: 3.0}
C3D_LABELS = {IC: ("Foot Strike", "mFS"), TO: ("Foot Off", "mFO")}
CHIBA_TRIALS = ["walkNorm_NP1023a03", "walkNorm_NP1023a04", "walkNorm_NP1001a16"]


@pytest.mark.parametrize("name", CHIBA_TRIALS)
def test_real_plate_events_agree_with_the_c3d_event_group(name):
    """Plate events of the foot named in the C3D EVENT group (context 'Right') against its
    force-plate events mFS/mFO (Foot Strike/Foot Off). Measured (frames at 150 Hz, ours - C3D,
    a03/a04/a16): 20 N raw: IC -1.8/-2.5/-2.7, TO -3.8/-4.2/-4.3; with the writer's documented
    lag (2 frames IC, 3 frames TO) removed: IC +0.2/-0.5/-0.7, TO -0.8/-1.2/-1.3; at the
    writer's own 10 N threshold, lag removed: IC -0.2/-0.8/-1.0, TO +0.3/0.0/+0.3. Asserted:
    within 2 frames (20 N) and 1.25 frames (10 N) once the lag is removed, 5 frames raw."""
    t, feet, plates, c3d_events = chiba_trial(name)
    checked = 0
    for thr, tol in ((20.0, 2.0), (10.0, 1.25)):
        a = assign_plates(plates, feet, t, threshold_n=thr)
        for kind, labels in C3D_LABELS.items():
            for label, context, time_s in c3d_events:
                if label not in labels or context.lower() not in ("right", "left"):
                    continue
                side = context.lower()
                ours = [e.time_s for e in plate_events(a[side], threshold_n=thr) if e.kind == kind]
                assert ours, (name, side, kind)
                diff = (min(ours, key=lambda x: abs(x - time_s)) - time_s) / FRAME
                assert abs(diff) <= 5.0, (name, kind, thr, diff)
                assert abs(diff + WRITER_OFFSET_FRAMES[kind]) <= tol, (name, kind, thr, diff)
                checked += 1
    assert checked == 4


@pytest.mark.parametrize("name", CHIBA_TRIALS)
def test_real_kinematic_estimates_near_the_plate_events(name):
    """On the real trials every plate event of both feet has a foot-velocity-algorithm
    counterpart (7 Hz filter); measured kinematic - plate errors: -2.9..+1.4 frames (adults),
    -2.7..+4.2 frames (child, TO late) at 150 Hz; asserted within 5 frames (33 ms)."""
    t, feet, plates, _ = chiba_trial(name)
    a = assign_plates(plates, feet, t)
    ev = [e for e in detect_events(t, feet, a.feet) if e.source == "plate"]
    assert len(ev) >= 6
    errs = np.array([e.kinematic_error_s for e in ev]) / FRAME
    assert np.all(np.isfinite(errs)) and np.all(np.abs(errs) <= 5.0), errs
    assert strides(detect_events(t, feet, a.feet), "right")
