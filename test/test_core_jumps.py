"""The restart rule at a marker jump (issue #23 point 3): a step of the markers between two frames
that walking cannot make (a recording or the QTM emulator looping back to its start, two trials
joined) restarts the estimates as a gap does, by every path (``FilterStage`` for the streaming
stages, ``LegProcessor.run_trial``'s zero_phase stage for ``legfoot process``).

Before it, chiba a03 played twice end to end (the times going on) gave joint moments of
+184.6/-197.6 N·m at the seam (single pass within -1.8/-1.5 N·m of it there): the filters and the
derivatives bridged a 4.3 m step as one frame.

The reference is the trial played once: a seam may cost the frames settling after it, it must
not change any other frame. Walking itself never crosses the bound: every shared trial is
checked, marker by marker."""

from __future__ import annotations

import numpy as np
import pytest

from legfoot_ros.core.leg import QUALITY_SETTLING, FilterStage, LegProcessor
from support import CHIBA03, CHIBA04, CHIBA16, DATA, OPENSIM, REHAZENTER, needs

STAGES = [("fixed_lag", 10), ("causal", 0), ("none", 0)]


@pytest.fixture(scope="module")
def trial():
    from legfoot_ros.core.pipeline import leg_calibration, leg_inputs
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial

    t = read_trial(CHIBA03)
    mmap = load_marker_map("chiba_msfoot")
    cal = leg_calibration(t, mmap, "right", mass_kg=57.0, height_m=1.555)
    return cal, leg_inputs(t, mmap, "right")


def _looped(inp, passes: int = 2):
    """The trial played ``passes`` times end to end, as a looping source plays it: the times go
    on by the trial's span plus one period per pass (no step in the frame times), the markers
    jump back to the trial's start at each seam."""
    n = len(inp.time_s)
    span = inp.time_s[-1] - inp.time_s[0] + 1.0 / inp.rate_hz
    t = np.concatenate([inp.time_s + p * span for p in range(passes)])
    return (t, np.concatenate([inp.own_m] * passes), np.concatenate([inp.other_m] * passes),
            np.concatenate([inp.plates] * passes), n)


def _processor(trial, stage, lag):
    cal, inp = trial
    return LegProcessor(cal, rate_hz=inp.rate_hz, stage=stage, lag_frames=lag, n_plates=inp.plates.shape[1],
                        plate_outlines=inp.plate_outlines)


def _stream(sp, t, own, other, plates):
    out = []
    for k in range(len(t)):
        out += sp.push_all(t[k], own[k], other[k], plates[k])
    return out + sp.flush()


def _peak(frames) -> float:
    return max(float(np.abs(f.result.joint_moments).max()) for f in frames if f.result is not None)


@needs(CHIBA03)
@pytest.mark.parametrize("stage,lag", STAGES)
def test_a_looped_trial_restarts_at_the_seam_and_each_pass_equals_the_single_pass(trial, stage, lag):
    """chiba a03 played twice, the times going on: one restart (one jump) at the seam, every
    frame comes out once, and each pass's frames equal the single pass's bit for bit (angles,
    moments, quality: the seam is the end of one stream and the start of another); no moment
    beyond the single pass's peak (before: +184.6/-197.6 N·m at the seam)."""
    _, inp = trial
    t, own, other, plates, n = _looped(inp)
    # the reference of each pass: the trial alone at that pass's times
    alone = [_stream(_processor(trial, stage, lag), t[p * n:(p + 1) * n], inp.own_m, inp.other_m, inp.plates)
             for p in range(2)]
    once = alone[0]
    sp = _processor(trial, stage, lag)
    twice = _stream(sp, t, own, other, plates)
    assert [f.frame for f in twice] == list(range(2 * n))
    assert _peak(twice) <= _peak(once) + 1e-9, f"{stage}: a moment of {_peak(twice):.1f} N·m (single pass " \
                                                f"{_peak(once):.1f} N·m)"
    assert sp.restarts == 1 and sp.filter_stage.jumps == 1
    for p in range(2):
        for a, b in zip(alone[p], twice[p * n:(p + 1) * n]):
            assert a.quality == b.quality, f"{stage}: pass {p + 1}, frame {a.frame}: quality {b.quality} for {a.quality}"
            if a.result is not None:
                assert np.array_equal(a.result.joint_moments, b.result.joint_moments), \
                    f"{stage}: pass {p + 1}, frame {a.frame}: moments differ from the single pass"
    settling = sum(bool(f.quality & QUALITY_SETTLING) for f in twice)
    assert settling == 2 * sum(bool(f.quality & QUALITY_SETTLING) for f in once)
    assert sp.counts[QUALITY_SETTLING] == settling
    assert [w.code for w in sp.warnings()].count("marker_jump") == 1


@needs(CHIBA03)
def test_a_tiled_trial_processed_whole_is_each_copy_processed_alone(trial):
    """``legfoot process``'s stage (zero_phase over the whole trial, ``run_trial``) on the trial
    tiled three times: each copy is filtered on its own, so its frames equal the single trial's
    bit for bit; two restarts (jumps) counted, one ``marker_jump`` warning (before: the
    filter spread each 4.3 m seam over its neighbours, 799 frames over 2.5 N·m/kg on a tiled
    10-minute trial marked ok)."""
    _, inp = trial
    t, own, other, plates, n = _looped(inp, 3)
    sp = _processor(trial, "zero_phase", 0)
    tiled = sp.run_trial(t, own, other, plates)
    assert [f.frame for f in tiled] == list(range(3 * n))
    single = _processor(trial, "zero_phase", 0).run_trial(inp.time_s, inp.own_m, inp.other_m, inp.plates)
    assert _peak(tiled) <= _peak(single) + 1e-6, f"a moment of {_peak(tiled):.1f} N·m (single {_peak(single):.1f})"
    for p in range(3):  # each copy against the trial alone at that copy's times
        once = _processor(trial, "zero_phase", 0).run_trial(t[p * n:(p + 1) * n], inp.own_m, inp.other_m, inp.plates)
        for a, b in zip(once, tiled[p * n:(p + 1) * n]):
            assert a.quality == b.quality
            assert (a.result is None) == (b.result is None)
            if a.result is not None:
                assert np.array_equal(a.result.joint_moments, b.result.joint_moments)
            assert np.array_equal(a.markers_m, b.markers_m, equal_nan=True)
    assert sp.restarts == 2 and sp.filter_stage.jumps == 2
    assert [w.code for w in sp.warnings("tiled.c3d")].count("marker_jump") == 1


@needs(CHIBA03)
@pytest.mark.parametrize("stage,lag", STAGES[:2] + [("zero_phase", 0)])
def test_one_frame_thrown_a_metre_costs_kinetics_never_a_spike(trial, stage, lag):
    """In mid-stance every marker of one frame is 1 m off (a frame of another volume): two jumps
    (there and back), that frame and the ones settling after it have no kinetics, every frame
    still comes out once (a stream of one frame between two restarts too), and no moment departs
    from the clean trial's by more than 3 N·m (the restarted filters' shorter history) (before:
    the filters spread the metre over their neighbours)."""
    _, inp = trial
    n = len(inp.time_s)
    k = 320
    own, other = inp.own_m.copy(), inp.other_m.copy()
    own[k] += [1.0, 0.0, 0.0]
    other[k] += [1.0, 0.0, 0.0]
    clean_sp = _processor(trial, stage, lag)
    sp = _processor(trial, stage, lag)
    if stage == "zero_phase":
        clean = clean_sp.run_trial(inp.time_s, inp.own_m, inp.other_m, inp.plates)
        got = sp.run_trial(inp.time_s, own, other, inp.plates)
    else:
        clean = _stream(clean_sp, inp.time_s, inp.own_m, inp.other_m, inp.plates)
        got = _stream(sp, inp.time_s, own, other, inp.plates)
    assert [f.frame for f in got] == list(range(n))
    assert got[k].result is None
    worst = max(float(np.abs(a.result.joint_moments - b.result.joint_moments).max())
                for a, b in zip(clean, got) if a.result is not None and b.result is not None)
    assert worst <= 3.0, f"{stage}: a moment {worst:.1f} N·m off the clean trial"
    assert sp.filter_stage.jumps == 2 and sp.restarts == 2


def _smooth(n: int, channels: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    f = rng.uniform(0.5, 3.0, channels)
    return np.sin(2 * np.pi * f * t[:, None] + rng.uniform(0, 6, channels))


def test_the_filter_stage_restarts_at_a_jump_as_at_a_step_in_the_frame_times():
    """A marker stream of 120 frames at 100 Hz whose second half is 2 m on: the push of frame 60
    says it restarted and hands over what the stage held; everything that comes out equals, bit for
    bit, a stage fed the first half, flushed, and a fresh one fed the second. A step just within
    the bound (0.149 m at 100 Hz) does not restart; one marker alone jumping does."""
    from legfoot_ros.core.jumps import jump_bound_m

    n, cut, rate = 120, 60, 100.0
    t = np.arange(n) / rate
    mk = 0.05 * _smooth(n, 6).reshape(n, 2, 3)
    mk[cut:] += [2.0, 0.0, 0.0]
    for mode, kw in (("fixed_lag", {"lag_frames": 8}), ("causal", {}), ("none", {})):
        whole = FilterStage(2, 0, rate_hz=rate, stage=mode, **kw)
        got = []
        for i in range(n):
            step = whole.push(t[i], mk[i])
            assert step.restarted == (i == cut)
            got += step.ended + step.frames
        got += whole.flush()
        assert whole.restarts == whole.jumps == 1 and whole.frames_in == whole.frames_out == n
        ref = []
        for part in (range(cut), range(cut, n)):
            alone = FilterStage(2, 0, rate_hz=rate, stage=mode, **kw)
            ref += [f for i in part for f in alone.push(t[i], mk[i]).frames] + alone.flush()
        assert len(got) == len(ref) == n
        for f, r in zip(got, ref):
            assert np.array_equal(f.markers_m, r.markers_m)
    bound = jump_bound_m(rate)
    s = FilterStage(2, 0, rate_hz=rate, stage="none")
    x = np.zeros((2, 3))
    s.push(0.0, x)
    assert not s.push(0.01, x + [0.0, 0.99 * bound, 0.0]).restarted
    assert s.push(0.02, x + [[0.0, 0.99 * bound, 0.0], [0.0, 0.0, 1.01 * bound]]).restarted
    assert s.jumps == 1
    x2 = np.full((2, 3), np.nan)  # an occluded marker is not compared: its return is the gap rule's
    assert not s.push(0.03, x2).restarted and not s.push(0.04, x2 + 5.0).restarted


def test_the_bound_is_a_speed_per_frame_with_a_floor():
    """15 m/s times the frame period, never under 0.15 m: 0.30 m at 50 Hz, 0.25 m at 60 Hz, 0.15 m
    at 100 Hz and above; a rate that is not a positive number is refused, naming it."""
    from legfoot_ros.core.jumps import JumpConfigError, jump_bound_m, jump_frames

    assert jump_bound_m(50.0) == pytest.approx(0.30)
    assert jump_bound_m(60) == pytest.approx(0.25)
    for rate in (100.0, 150.0, 300.0, 1000.0):
        assert jump_bound_m(rate) == pytest.approx(0.15)
    for bad in (0.0, -100.0, float("nan"), float("inf"), True):
        with pytest.raises(JumpConfigError, match="rate_hz"):
            jump_bound_m(bad)
    p = np.zeros((5, 2, 3))
    p[3:, 1, 2] = 0.2
    assert jump_frames(p, 0.15) == [3] and jump_frames(p[:1], 0.15) == []
    with pytest.raises(JumpConfigError, match="markers_m"):
        jump_frames(np.zeros((5, 3)), 0.15)


WALKS = [
    (CHIBA03, "chiba_msfoot", None), (CHIBA04, "chiba_msfoot", None), (CHIBA16, "chiba_msfoot", None),
    (REHAZENTER / "2014001_C1_01.c3d", "rehazenter_2014001", REHAZENTER / "2014001_ST.c3d"),
    (OPENSIM / "subject01_walk1.trc", "opensim_gait2354", OPENSIM / "subject01_static.trc"),
]


@pytest.mark.parametrize("path,map_name,static", WALKS, ids=[w[0].stem for w in WALKS])
def test_walking_never_jumps(path, map_name, static):
    """Every shared walking trial, every protocol marker of both legs as the leg processor gets
    them (this leg gap-filled as ``process`` fills it, and as a stream has it; the other leg): no
    step between two frames reaches half the bound (measured: at most 3.2 cm at 150 Hz, 5.7 cm at
    60 Hz, for bounds of 15 and 25 cm), so no walking trial restarts at a jump."""
    if not path.exists() or (static is not None and not static.exists()):
        pytest.skip(f"shared data not found under {DATA}")
    from legfoot_ros.core.jumps import jump_bound_m
    from legfoot_ros.core.pipeline import MappedTrial, leg_inputs
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial

    t = read_trial(path)
    st = read_trial(static) if static is not None else None
    mmap = load_marker_map(map_name)
    mt = MappedTrial.of(t, mmap, st)
    for side in [s for s in ("right", "left") if mmap.sides.get(s)]:
        inp = leg_inputs(mt, mmap, side, static=st)
        pm, _, _ = mt.filled(side, 10)
        n = len(pm.time_s)
        filled = np.stack([pm.positions.get(m, np.full((n, 3), np.nan)) for m in PROTOCOL_MARKERS], axis=1)
        bound = jump_bound_m(inp.rate_hz)
        for name, arr in (("filled", filled), ("streamed", inp.own_m), ("other leg", inp.other_m)):
            step = np.nanmax(np.linalg.norm(np.diff(arr, axis=0), axis=-1))
            assert step < 0.5 * bound, f"{path.name} {side} {name}: a step of {step:.3f} m (bound {bound:.3f} m)"


def test_a_streams_jump_decision_is_the_whole_trials_frame_by_frame():
    """``jumped`` (one frame pair, compiled, as a streaming stage asks) and ``jump_frames`` (a
    whole trial, numpy) decide alike on every pair of consecutive frames, also for steps a hair
    either side of the bound and with unknown markers (NaN never jumps)."""
    from legfoot_ros.core.jumps import jump_frames, jumped

    rng = np.random.default_rng(11)
    bound = 0.15
    x = np.cumsum(rng.normal(scale=0.01, size=(3000, 26, 3)), axis=0)
    for k in range(1, 3000, 7):  # a step of one marker set at the bound's distance, times 1 +- a few ulp
        j = rng.integers(26)
        step = rng.normal(size=3)
        step *= bound / np.sqrt(step[0] * step[0] + step[1] * step[1] + step[2] * step[2])
        x[k:, j] += step * (1.0 + rng.choice([-4e-16, 0.0, 4e-16, 1e-9, -1e-9]))
    x[rng.random(x.shape[:2]) < 0.02] = np.nan
    whole = set(jump_frames(x, bound))
    stream = {k for k in range(1, len(x)) if jumped(x[k - 1], x[k], bound)}
    assert stream == whole and 100 < len(whole) < 3000 - 100
