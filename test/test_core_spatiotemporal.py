"""Spatiotemporal parameters (core.spatiotemporal) on a synthetic two-foot walk built here with
known footprints and event frames: the module must give back the speed, cadence, stride and
step lengths, step width and phase percentages the walk was built with, and None with a reason
wherever the data cannot give a value."""

from __future__ import annotations

import math

import numpy as np
import pytest

from legfoot_ros.core.events import IC, TO, GaitEvent
from legfoot_ros.core.spatiotemporal import (
    PARAMETERS,
    NoProgressionError,
    SpatiotemporalInputError,
    heel_at,
    progression_direction,
    spatiotemporal,
)

RATE = 100.0
FRAMES = 420
STRIDE_F = 110          # stride: 1.10 s
STANCE_F = 66           # stance: 60 % of the stride
LEFT_AFTER_F = 54       # the left IC 0.54 s after the right IC (right-to-left step 0.54 s, left-to-right 0.56 s)
RIGHT_IC0_F = 20
STEP_R, STEP_L = 0.70, 0.60   # m: right heel ahead of the left footprint at right IC, and the reverse
WIDTH = 0.12            # m between the two lines of footprints
HEADING = 2.3           # rad: walking direction in the lab (not a lab axis)
ORIGIN = np.array([1.7, -0.4, 0.0])
HEEL_Z = 0.03


def _walk(step_r=None, step_l=None, heading=HEADING, belt_m_s=0.0):
    """(time_s, {side: heel (frames, 3)}, events, p, l): heel markers of a walk whose footprints
    are ``step_r``/``step_l`` apart along p (lists per step, default constant) on two lines WIDTH
    apart; the heel sits on its footprint from IC to TO and swings to the next one (cosine
    blend, lifted 8 cm). ``belt_m_s``: everything moved back along p at this speed (treadmill)."""
    t = np.arange(FRAMES) / RATE
    p = np.array([math.cos(heading), math.sin(heading), 0.0])
    left = np.array([-p[1], p[0], 0.0])
    ks = range(-1, 5)
    ic = {"right": [RIGHT_IC0_F + k * STRIDE_F for k in ks], "left": [RIGHT_IC0_F + LEFT_AFTER_F + k * STRIDE_F for k in ks]}
    sr = step_r or [STEP_R] * 6
    sl = step_l or [STEP_L] * 6
    # footprints along p: R0, L0 = R0 + sl, R1 = L0 + sr, ...
    along = {"right": [], "left": []}
    s = 0.1 - (STEP_R + STEP_L)
    for k in range(6):
        along["right"].append(s)
        along["left"].append(s + sl[k])
        s = s + sl[k] + sr[k]
    heels, events = {}, []
    for side, lat in (("right", -WIDTH / 2), ("left", WIDTH / 2)):
        prints = [ORIGIN + a * p + lat * left + [0, 0, HEEL_Z] for a in along[side]]
        h = np.full((FRAMES, 3), np.nan)
        for f in range(FRAMES):
            for k, f_ic in enumerate(ic[side]):
                f_to = f_ic + STANCE_F
                if f_ic <= f <= f_to:
                    h[f] = prints[k]
                elif k + 1 < len(ic[side]) and f_to < f < ic[side][k + 1]:
                    w = (f - f_to) / (ic[side][k + 1] - f_to)
                    c = 0.5 - 0.5 * math.cos(math.pi * w)
                    h[f] = (1 - c) * prints[k] + c * prints[k + 1] + [0, 0, 0.08 * math.sin(math.pi * w)]
        h -= belt_m_s * t[:, None] * p
        heels[side] = h
        for f_ic in ic[side]:
            if 0 <= f_ic < FRAMES:
                events.append(GaitEvent(side, IC, float(t[f_ic]), "kinematic"))
            if 0 <= f_ic + STANCE_F < FRAMES:
                events.append(GaitEvent(side, TO, float(t[f_ic + STANCE_F]), "kinematic"))
    events.sort(key=lambda e: e.time_s)
    return t, heels, events, p, left


def test_the_walk_built_here_is_what_the_module_reports():
    """Right strides 0.2-1.3-2.4-3.5 s (3), left 0.74-1.84-2.94-4.04 s (3): stride time 1.10 s,
    cadence 120/1.1 steps/min, stance 60 %, swing 40 %, double support (0.10 + 0.12)/1.10 = 20 %,
    stride length 1.30 m, speed 1.30/1.10 m/s, right step 0.70 m, left step 0.60 m, width 0.12 m,
    all with SD 0; the direction is the built heading, not a lab axis. The right step at the first
    right IC (0.2 s) has no left IC before it in the data: left out with that reason (3 of 4)."""
    t, heels, events, p, _ = _walk()
    st = spatiotemporal(t, heels, events)
    np.testing.assert_allclose(st.progression, p, atol=1e-12)
    expected = {"stride_time_s": 1.10, "cadence_steps_per_min": 120 / 1.10, "stance_pct": 60.0, "swing_pct": 40.0,
                "double_support_pct": 20.0, "stride_length_m": STEP_R + STEP_L,
                "walking_speed_m_s": (STEP_R + STEP_L) / 1.10, "step_width_m": WIDTH}
    for side, step, n_steps in (("right", STEP_R, 3), ("left", STEP_L, 4)):
        stats = st.sides[side].stats()
        assert len(st.sides[side].strides) == 3 and len(st.sides[side].steps) == 4
        for name, value in {**expected, "step_length_m": step}.items():
            assert stats[name].mean == pytest.approx(value, abs=1e-9), (side, name)
            assert stats[name].sd == pytest.approx(0.0, abs=1e-9), (side, name)
            assert stats[name].reason is None
        assert stats["step_length_m"].n == n_steps and stats["stride_time_s"].n == 3
    right_steps = st.sides["right"].stats()["step_length_m"]
    assert right_steps.excluded == ("step at 0.200 s: expected one left IC before the right IC at 0.200 s "
                                    "(in the stride time (1.100 s) before it), got 0",)
    d = st.sides["left"].strides[0]
    assert d.initial_double_support_s == pytest.approx(0.12, abs=1e-12)
    assert d.terminal_double_support_s == pytest.approx(0.10, abs=1e-12)


def test_uneven_steps_give_the_built_values_and_their_sample_sd():
    """Footprints with step lengths that change from step to step: every per-stride and per-step
    value is the one built, and the SD is the sample SD (ddof = 1) of those values."""
    sr = [0.70, 0.74, 0.66, 0.71, 0.69, 0.70]
    sl = [0.60, 0.58, 0.65, 0.61, 0.59, 0.60]
    t, heels, events, _, _ = _walk(sr, sl)
    st = spatiotemporal(t, heels, events)
    # footprints index k=1 is the first right IC in the data (0.2 s): right strides k=1->2, 2->3, 3->4
    right_strides = [sl[k] + sr[k] for k in (1, 2, 3)]
    right_steps = [sr[k] for k in (1, 2, 3)]  # right steps at the ICs k=2, 3, 4 (the one at k=1 has no left IC)
    left_steps = [sl[k] for k in (1, 2, 3, 4)]
    r, left = st.sides["right"], st.sides["left"]
    np.testing.assert_allclose([s.stride_length_m for s in r.strides], right_strides, atol=1e-9)
    np.testing.assert_allclose([s.step_length_m for s in r.steps[1:]], right_steps, atol=1e-9)
    np.testing.assert_allclose([s.step_length_m for s in left.steps], left_steps, atol=1e-9)
    stats = r.stats()
    assert stats["stride_length_m"].sd == pytest.approx(float(np.std(right_strides, ddof=1)), abs=1e-9)
    assert stats["walking_speed_m_s"].mean == pytest.approx(float(np.mean(right_strides)) / 1.10, abs=1e-9)
    assert left.stats()["step_length_m"].sd == pytest.approx(float(np.std(left_steps, ddof=1)), abs=1e-9)


def test_cross_over_steps_have_negative_width():
    """Step width is signed: with the right heel landing on the left of the left footprints
    (heels' lines swapped), both feet's widths are -0.12 m."""
    t, heels, events, _, _ = _walk()
    heels = {"right": heels["left"], "left": heels["right"]}
    # the events stay with the foot: relabel them too
    swap = {"right": "left", "left": "right"}
    events = [GaitEvent(swap[e.side], e.kind, e.time_s, e.source) for e in events]
    st = spatiotemporal(t, heels, events)
    for side in ("right", "left"):
        assert st.sides[side].stats()["step_width_m"].mean == pytest.approx(-WIDTH, abs=1e-9)


def test_a_heel_gap_at_an_initial_contact_leaves_those_values_out_with_the_reason():
    """The right heel NaN in the frame of its IC at 2.4 s: the two right strides that begin or
    end there lose stride length and speed (n 1 of 3), the right step at 2.4 s and the left step
    at 2.94 s (which uses the right footprint of 2.4 s) are left out, each naming the heel and the
    time; the stride times and phases keep all 3 strides; no other value changes."""
    t, heels, events, _, _ = _walk()
    heels["right"][240] = np.nan
    st = spatiotemporal(t, heels, events)
    r = st.sides["right"].stats()
    why = "right heel (M9) not tracked at its IC at 2.400 s (NaN in a frame around it)"
    assert r["stride_length_m"].n == 1 and r["walking_speed_m_s"].n == 1
    assert r["stride_length_m"].mean == pytest.approx(STEP_R + STEP_L, abs=1e-9)
    assert r["stride_length_m"].excluded == (f"stride 1.300-2.400 s: {why}", f"stride 2.400-3.500 s: {why}")
    assert r["stride_time_s"].n == 3 and r["double_support_pct"].n == 3
    assert r["step_length_m"].n == 2 and f"step at 2.400 s: {why}" in r["step_length_m"].excluded
    left = st.sides["left"].stats()
    assert left["step_width_m"].n == 3 and left["step_width_m"].excluded == (f"step at 2.940 s: {why}",)
    assert left["stride_length_m"].n == 3


def test_without_the_other_foot_the_two_foot_parameters_are_none_with_the_reason():
    """The left heel not tracked: the right step length and width are None ("the left heel marker
    (M9) is not tracked"), the right stride values stay exact; the left strides (from its events)
    keep their times and phases but have no length. Without the left foot's events as well, the
    right double support is None ("the left foot has no gait events") and the left foot has no
    strides."""
    t, heels, events, _, _ = _walk()
    st = spatiotemporal(t, {"right": heels["right"], "left": None}, events)
    r = st.sides["right"].stats()
    for name in ("step_length_m", "step_width_m"):
        assert r[name].mean is None and r[name].n == 0
        assert r[name].reason == "the left heel marker (M9) is not tracked"
    assert r["stride_length_m"].mean == pytest.approx(STEP_R + STEP_L, abs=1e-9)
    assert r["double_support_pct"].mean == pytest.approx(20.0, abs=1e-9)
    left = st.sides["left"].stats()
    assert left["stride_time_s"].mean == pytest.approx(1.10, abs=1e-12)
    assert left["stride_length_m"].mean is None and "left heel marker (M9) is not tracked" in left["stride_length_m"].reason

    right_only = [e for e in events if e.side == "right"]
    st = spatiotemporal(t, {"right": heels["right"], "left": None}, right_only)
    r = st.sides["right"].stats()
    assert r["double_support_pct"].mean is None and r["double_support_pct"].reason == "the left foot has no gait events"
    assert r["stance_pct"].mean == pytest.approx(60.0, abs=1e-9)
    assert st.sides["left"].strides == [] and st.sides["left"].reason.startswith("no left strides")
    for name in PARAMETERS:
        assert st.sides["left"].stats()[name].mean is None


def test_no_strides_gives_none_everywhere_with_the_reason():
    """Events with no complete stride (one IC per foot): every parameter of both feet is None
    with n 0 and the reason 'no <side> strides ...'; nothing is raised."""
    t, heels, events, _, _ = _walk()
    few = [e for e in events if e.time_s < 0.8]
    st = spatiotemporal(t, heels, few)
    for side in ("right", "left"):
        assert st.sides[side].reason.startswith(f"no {side} strides")
        for name, s in st.sides[side].stats().items():
            assert s.mean is None and s.sd is None and s.n == 0 and s.reason == st.sides[side].reason
        assert st.sides[side].to_dict()["n_strides"] == 0


def test_a_treadmill_walk_gives_times_but_no_lengths():
    """The same walk on a belt (everything moving back at the walking speed): the heels do not
    progress, so there is no direction: lengths, speed and width are None with the reason (the
    heels' travel in m); times and phases are exact."""
    t, heels, events, _, _ = _walk(belt_m_s=(STEP_R + STEP_L) / 1.10)
    st = spatiotemporal(t, heels, events)
    assert st.progression is None and "travel" in st.progression_reason and "0.5 m" in st.progression_reason
    with pytest.raises(NoProgressionError, match="expected >= 0.5 m"):
        progression_direction(heels)
    for side in ("right", "left"):
        s = st.sides[side].stats()
        for name in ("stride_length_m", "walking_speed_m_s", "step_length_m", "step_width_m"):
            assert s[name].mean is None and s[name].reason == st.progression_reason
        assert s["stride_time_s"].mean == pytest.approx(1.10, abs=1e-12)
        assert s["double_support_pct"].mean == pytest.approx(20.0, abs=1e-9)


def test_heel_at_interpolates_linearly_and_refuses_nan_and_outside():
    """Between frames the heel is interpolated linearly (exact for a linear path); at a frame it
    is that frame; next to a NaN frame, or outside the data, it is NaN."""
    t = np.arange(10) / 100.0
    h = np.stack([2.0 * t + 1.0, -t, 0.5 * t], axis=1)
    np.testing.assert_allclose(heel_at(t, h, 0.0437), [2 * 0.0437 + 1, -0.0437, 0.5 * 0.0437], atol=1e-15)
    h[5] = np.nan
    np.testing.assert_array_equal(heel_at(t, h, 0.04), h[4])
    assert np.isnan(heel_at(t, h, 0.045)).all() and np.isnan(heel_at(t, h, 0.055)).all()
    assert np.isnan(heel_at(t, h, 0.2)).all()


def test_malformed_inputs_are_refused_naming_the_argument():
    """Wrong shapes, a non-increasing time and an unknown side raise SpatiotemporalInputError
    saying what was expected and what came."""
    t, heels, events, _, _ = _walk()
    with pytest.raises(SpatiotemporalInputError, match=r"heels\['right'\]: expected \(420, 3\).*got shape \(419, 3\)"):
        spatiotemporal(t, {**heels, "right": heels["right"][1:]}, events)
    with pytest.raises(SpatiotemporalInputError, match="time_s: expected >= 2 finite, strictly increasing"):
        spatiotemporal(t[::-1], heels, events)
    with pytest.raises(SpatiotemporalInputError, match="heels: expected keys among"):
        spatiotemporal(t, {"middle": heels["right"]}, events)
    with pytest.raises(SpatiotemporalInputError, match=r"events\[0\]: expected a GaitEvent"):
        spatiotemporal(t, heels, [GaitEvent("right", "HS", 0.2, "plate")])


def test_to_dict_is_json_ready_with_the_documented_keys():
    """The summary.json block per side: n_strides, n_steps, each parameter {mean, sd, n} (+ reason
    when None, + excluded when some left out), per_stride and per_step without NaN (None)."""
    import json

    t, heels, events, _, _ = _walk()
    doc = json.loads(json.dumps(spatiotemporal(t, heels, events).to_dict(), allow_nan=False))
    assert set(doc) == {"progression", "right", "left"}
    right = doc["right"]
    assert right["n_strides"] == 3 and right["n_steps"] == 4
    for name in PARAMETERS:
        assert {"mean", "sd", "n"} <= set(right[name])
    assert "excluded" in right["step_length_m"] and "excluded" not in right["stride_length_m"]
    assert right["per_step"][0]["step_length_m"] is None and right["per_step"][0]["contralateral_ic_s"] is None
    assert right["per_stride"][0]["stride_length_m"] == pytest.approx(STEP_R + STEP_L)
