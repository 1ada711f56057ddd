"""The leg processor's streaming estimators (issue #20): the lag given in time, the causal stage
with its delay compensated (analytic ramps: a causal Butterworth delays a ramp by exactly its
0 Hz group delay), the controller estimator against the offline path on a short synthetic walk,
and pushing without solving against the same stream solved throughout."""

from __future__ import annotations

import numpy as np
import pytest

from legfoot_ros.core import DOF_NAMES
from legfoot_ros.core.filters import group_delay_frames
from legfoot_ros.core.leg import (QUALITY_NOT_REQUESTED, QUALITY_SETTLING, LegConfigError, LegProcessor,
                                  causal_delays)
from legfoot_ros.core.protocol import PROTOCOL_MARKERS

RATE = 100.0


@pytest.fixture(scope="module")
def walk():
    """The synthetic walk at 100 Hz (3 gait cycles, 0.3 mm marker noise, short gaps): its offline
    result (``pipeline.process_trial``, zero phase) and the stream's inputs."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.core.pipeline import leg_inputs, process_trial
    from legfoot_ros.files.synth import synthetic_static, synthetic_trial

    trial, static = synthetic_trial(rate_hz=RATE), synthetic_static(rate_hz=RATE)
    mmap = load_marker_map("legfoot_synthetic")
    s = trial.subject
    result = process_trial(trial, mmap, "right", mass_kg=s["mass_kg"], height_m=s["height_m"],
                           foot_length_m=s["foot_length_m"], static=static)
    return result, leg_inputs(trial, mmap, "right", static=static)


def _processor(walk, **kw) -> LegProcessor:
    result, inp = walk
    return LegProcessor(result.calibration, rate_hz=inp.rate_hz, n_plates=inp.plates.shape[1],
                        plate_outlines=inp.plate_outlines, **kw)


def _stream(sp, inp, solve=lambda k: True, time_s=None):
    """{frame: LegFrame} of every output, and (newest input index, output frame) of each push."""
    t = inp.time_s if time_s is None else time_s
    out, pairs = {}, []
    for k in range(len(t)):
        for f in sp.push_all(t[k], inp.own_m[k], inp.other_m[k], inp.plates[k], solve=solve(k)):
            assert f.frame not in out
            out[f.frame] = f
            pairs.append((k, f.frame))
    for f in sp.flush():
        out[f.frame] = f
    return out, pairs


def _rms_pct(result, frames) -> dict[str, float]:
    ks = [k for k, f in frames.items() if f.result is not None and result.valid[k] and result.load.contact[k]]
    assert len(ks) > 30
    ours = np.array([frames[k].result.joint_moments for k in ks])
    off = result.kinetics.joint_moments[ks]
    return dict(zip(DOF_NAMES, 100 * np.sqrt(np.mean((ours - off) ** 2, axis=0)) / np.max(np.abs(off), axis=0)))


# ----------------------------------------------------------------------------- lag in time

@pytest.mark.parametrize("rate, frames", [(100.0, 10), (150.0, 15), (300.0, 30)])
def test_a_lag_in_ms_gives_the_same_delay_at_every_rate(walk, rate, frames):
    """``lag_ms=100`` is 10, 15 and 30 frames at 100, 150 and 300 Hz: the output is lag + 1
    (central difference) frames, 110, 107 and 103 ms, behind the newest input."""
    sp = LegProcessor(walk[0].calibration, rate_hz=rate, stage="fixed_lag", lag_ms=100.0)
    assert sp.smoother_lag_frames == frames and sp.lag_frames == frames + 1
    assert sp.lag_s == pytest.approx((frames + 1) / rate)
    assert LegProcessor(walk[0].calibration, rate_hz=rate, stage="fixed_lag", lag_frames=frames).lag_frames \
        == frames + 1


def test_a_lag_is_given_once_as_frames_or_as_time(walk):
    cal = walk[0].calibration
    with pytest.raises(LegConfigError, match="not both"):
        LegProcessor(cal, rate_hz=RATE, lag_frames=10, lag_ms=100.0)
    with pytest.raises(LegConfigError, match="lag_ms"):
        LegProcessor(cal, rate_hz=RATE, lag_ms=-5.0)
    with pytest.raises(LegConfigError, match="lag_frames"):
        LegProcessor(cal, rate_hz=RATE, lag_frames=-1)


# ----------------------------------------------------------------------------- causal, compensated

def _standing_foot(cal, n: int):
    """This foot standing still in its reference pose on a plate under it: markers (n, 13, 3),
    the plate's outline, and a plate (n, 1, 9) whose vertical force and COP rise as ramps."""
    ref = np.array([cal.reference_markers_m.get(m, [np.nan] * 3) for m in PROTOCOL_MARKERS])
    c = np.nanmean(ref[[PROTOCOL_MARKERS.index(m) for m in ("M3", "M4", "M5", "M6", "M9")]], axis=0)
    outline = np.array([[c[0] - 0.3, c[1] - 0.2, 0], [c[0] + 0.3, c[1] - 0.2, 0], [c[0] + 0.3, c[1] + 0.2, 0],
                        [c[0] - 0.3, c[1] + 0.2, 0]])
    plates = np.zeros((n, 1, 9))
    plates[:, 0, 2] = 300.0 + 10.0 * np.arange(n)      # N, 10 N per frame
    plates[:, 0, 3] = c[0] - 0.05 + 1e-3 * np.arange(n)  # m, 1 mm per frame
    plates[:, 0, 4] = c[1]
    return np.repeat(ref[None], n, axis=0), outline, plates


@pytest.mark.parametrize("rate", [100.0, 150.0, 300.0])
def test_the_compensated_causal_stage_lines_the_load_up_with_its_frame(walk, rate):
    """A foot standing on a plate whose force and COP ramp: each output's load is the load of the
    frame it is dated (``LegFrame.frame``) to within the rounding of the plates' group delay to
    whole frames (|D_p - tau_p| frames of the ramp), where without the compensation it is the
    load tau_p frames earlier (tau_p from scipy's design, ``group_delay_frames``); the output is
    the markers' group delay + 1 frame behind the newest input."""
    n = int(3 * rate)
    own, outline, plates = _standing_foot(walk[0].calibration, n)
    tau_p = group_delay_frames(rate, 16.0)
    d_m, d_p = causal_delays(rate, 6.0, 16.0)
    for compensate, lag, err in ((True, d_m + 1, d_p - tau_p), (False, 1, -tau_p)):
        sp = LegProcessor(walk[0].calibration, rate_hz=rate, stage="causal", n_plates=1, plate_outlines=[outline],
                          compensate_delay=compensate)
        assert sp.lag_frames == lag
        frames = []
        for k in range(n):
            f = sp.push(k / rate, own[k], None, plates[k])
            if f is not None:
                assert f.frame == k - lag and f.time_s == pytest.approx(f.frame / rate)
                frames.append(f)
        late = [f for f in frames if f.frame > 2 * d_m + rate / 6.0]
        assert len(late) > rate and all(f.contact for f in late)
        force = np.array([f.foot_load[2] - plates[f.frame, 0, 2] for f in late])
        cop = np.array([f.foot_load[3] - plates[f.frame, 0, 3] for f in late])
        # within 1 % of a frame's change: what is left of the filters' start transients
        assert np.allclose(force, 10.0 * err, atol=0.1) and np.allclose(cop, 1e-3 * err, atol=1e-5)


@pytest.mark.parametrize("rate", [100.0, 300.0])
def test_the_compensated_causal_stage_dates_moving_markers_by_their_delay(walk, rate):
    """The foot gliding at 0.5 m/s: each output's filtered markers are the input markers of its
    frame within the rounding of the 6 Hz group delay (|D_m - tau_m| frames of the motion);
    without the compensation they are tau_m frames (53 ms, 26 mm) behind their frame."""
    n = int(3 * rate)
    ref, _, _ = _standing_foot(walk[0].calibration, 1)
    step = np.array([0.5 / rate, 0.0, 0.0])
    own = ref + np.arange(n)[:, None, None] * step
    tau_m = group_delay_frames(rate, 6.0)
    d_m, _ = causal_delays(rate, 6.0, 16.0)
    for compensate, err in ((True, d_m - tau_m), (False, -tau_m)):
        sp = LegProcessor(walk[0].calibration, rate_hz=rate, stage="causal", compensate_delay=compensate)
        late = [f for f in (sp.push(k / rate, own[k]) for k in range(n)) if f is not None and f.frame > 3 * rate / 6]
        dx = np.array([f.markers_m[:, 0] - own[f.frame, :, 0] for f in late])
        ok = np.isfinite(dx)
        assert ok.sum() > 10 * len(late)
        assert np.allclose(dx[ok], err * step[0], atol=0.01 * step[0])  # 1 % of a frame's motion: the transient
    assert abs(sp.residual_delay_s) == pytest.approx(tau_m / rate)


def test_every_frame_comes_out_of_the_compensated_causal_stage_once(walk):
    """push_all + flush give every input frame once, in order, though the last frames are held
    back by the group delay: the stream's end is continued by its odd extension through the filters."""
    result, inp = walk
    frames, _ = _stream(_processor(walk, stage="causal"), inp)
    assert list(frames) == list(range(len(inp.time_s)))


# ----------------------------------------------------------------------------- controller

def test_the_controller_estimate_describes_the_newest_frame_within_1_5_pc_of_the_offline_moments(walk):
    """The controller stage (the newest frame's markers and plates, velocities and accelerations
    from the causally filtered markers) gives, at each push, the frame just pushed (0 frames of
    delay, dated by its own capture time), and its talocrural and midtarsal moments over the
    plate stance are within 1.5 % RMS of their peaks of the offline zero-phase result of the same
    trial (measured 0.65 and 0.48 %; benchmarks/bench_lag_error.py). Frames after the start
    settle for one period of the marker cutoff."""
    result, inp = walk
    sp = _processor(walk, stage="controller")
    assert sp.lag_frames == 0 and sp.lag_s == 0.0 and sp.derivative_delay_frames == 6
    frames, pairs = _stream(sp, inp)
    assert all(k == j for k, j in pairs) and list(frames) == list(range(len(inp.time_s)))
    assert all(frames[k].time_s == inp.time_s[k] for k in frames)
    assert all(frames[k].quality & QUALITY_SETTLING and frames[k].result is None for k in range(sp.settle_frames))
    rel = _rms_pct(result, frames)
    assert rel["talocrural_flexion"] < 1.5 and rel["midtarsal_flexion"] < 1.5, rel


# ----------------------------------------------------------------------------- advance without solving

@pytest.mark.parametrize("stage, kw", [("fixed_lag", {"lag_ms": 67.0}), ("causal", {}), ("controller", {})])
def test_frames_pushed_without_solving_leave_the_solved_ones_unchanged(walk, stage, kw):
    """The stream pushed with ``solve=False`` for 2 of every 3 frames, with 15 frames lost mid-
    stance (the restart rule): every frame it solves equals the same stream solved throughout
    (moments, drivers, load, quality), and the skipped ones come out unsolved, flagged and counted."""
    result, inp = walk
    loaded = np.flatnonzero(result.valid & result.load.contact)
    cut = int(loaded[len(loaded) // 2])
    keep = np.r_[0:cut, cut + 15:len(inp.time_s)]
    t = inp.time_s[keep]

    class Kept:
        time_s, own_m, other_m, plates = t, inp.own_m[keep], inp.other_m[keep], inp.plates[keep]

    whole, _ = _stream(_processor(walk, stage=stage, **kw), Kept)
    sp = _processor(walk, stage=stage, **kw)
    mixed, _ = _stream(sp, Kept, solve=lambda k: k % 3 == 0)
    assert sp.restarts == 1 and list(mixed) == list(whole)
    solved = skipped = 0
    for k, f in mixed.items():
        w = whole[k]
        if f.quality & QUALITY_NOT_REQUESTED:
            skipped += 1
            assert f.result is None and (f.quality & ~QUALITY_NOT_REQUESTED) == w.quality
        else:
            assert f.quality == w.quality
            if f.result is not None:
                solved += 1
                assert np.array_equal(f.result.joint_moments, w.result.joint_moments)
        assert np.array_equal(f.foot_load, w.foot_load, equal_nan=True) and f.contact == w.contact
        if f.drivers is not None:
            assert np.array_equal(f.drivers.angular_acceleration, w.drivers.angular_acceleration, equal_nan=True)
    assert solved > 20 and skipped > 40 and sp.frames_skipped == skipped
