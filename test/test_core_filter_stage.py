"""The streaming filter stage (``core.leg.FilterStage``), the one the leg processor and the filter
node run: against scipy's zero-phase filter of a whole short stream (fixed lag), against the
analytic delay of a ramp through a causal Butterworth (its 0 Hz group delay, scipy's design),
the restart at a step in the frame times as the end of one stream and the start of another,
and the screen. Every frame pushed comes out once, in order."""

from __future__ import annotations

import numpy as np
import pytest
from support import LazyModule

from legfoot_ros.core import screen
from legfoot_ros.core.filters import group_delay_frames
from legfoot_ros.core.leg import GAP_STEP, FilterStage, LegConfigError, causal_delays

RATE = 100.0

signal = LazyModule("scipy.signal")
"""The reference (imported by the worker that runs these tests only)."""
pytestmark = pytest.mark.xdist_group("scipy.signal")
"""With the other modules checked against scipy.signal, on one worker: one import of it."""


def _smooth(n: int, channels: int, seed: int = 3) -> np.ndarray:
    """(n, channels) sums of a few sines of 0.5-4 Hz with random phases (a smooth gait-like signal)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None] / RATE
    f = rng.uniform(0.5, 4.0, (3, channels))
    ph = rng.uniform(0, 2 * np.pi, (3, channels))
    return sum(np.sin(2 * np.pi * f[i] * t + ph[i]) for i in range(3))


def _run(stage: FilterStage, times, markers, plates):
    """Every frame out of push + flush, by index (each once)."""
    out = {}
    for k in range(len(times)):
        step = stage.push(times[k], markers[k], plates[k])
        for f in step.ended + step.frames:
            assert f.index not in out
            out[f.index] = f
    for f in stage.flush():
        assert f.index not in out
        out[f.index] = f
    return out


def test_a_stream_within_the_window_is_scipy_s_zero_phase_filter():
    """Fixed lag 60 frames, a 45-frame stream: every frame comes out of ``flush``, and markers and
    loaded plates equal ``scipy.signal.sosfiltfilt`` of the whole stream (6 and 16 Hz, order 3,
    scipy's odd padding), to rounding; an unloaded plate's COP is NaN (undefined below the
    threshold) while its force is filtered."""
    n = 45
    mk = 0.1 * _smooth(n, 6).reshape(n, 2, 3)
    pl = np.zeros((n, 2, 9))
    pl[:, 0, :] = 10.0 * _smooth(n, 9, seed=4)
    pl[:, 0, 2] += 400.0  # loaded throughout
    pl[:, 1, 2] = 5.0 + _smooth(n, 1, seed=5)[:, 0]  # below the 20 N threshold
    stage = FilterStage(2, 2, rate_hz=RATE, stage="fixed_lag", lag_frames=60)
    out = _run(stage, np.arange(n) / RATE, mk, pl)
    assert list(out) == list(range(n)) and stage.delay_frames == 60
    ref_m = signal.sosfiltfilt(signal.butter(3, 6.0, fs=RATE, output="sos"), mk.reshape(n, -1), axis=0)
    ref_p = signal.sosfiltfilt(signal.butter(3, 16.0, fs=RATE, output="sos"), pl[:, 0], axis=0)
    ref_f = signal.sosfiltfilt(signal.butter(3, 16.0, fs=RATE, output="sos"), pl[:, 1, 2])
    got_m = np.array([out[k].markers_m.reshape(-1) for k in range(n)])
    got_p = np.array([out[k].plates for k in range(n)])
    assert np.allclose(got_m, ref_m, rtol=0, atol=1e-10)
    assert np.allclose(got_p[:, 0], ref_p, rtol=0, atol=1e-8)
    assert np.allclose(got_p[:, 1, 2], ref_f, rtol=0, atol=1e-10) and np.isnan(got_p[:, 1, 3:6]).all()
    assert [out[k].time_s for k in range(n)] == list(np.arange(n) / RATE)


@pytest.mark.parametrize("rate", [100.0, 300.0])
def test_the_causal_stage_dates_each_frame_by_the_markers_group_delay(rate):
    """Markers gliding and a plate force rising as ramps: each frame's filtered values are its own
    inputs within the rounding of each filter's group delay to whole frames (D - tau frames of the
    ramp; ``causal_delays``), past the start transient and through the end of the stream, whose
    frames the odd extension gives (the odd extension of a ramp is the ramp: the filters see it go
    on). Every frame comes out once; the last D_m of them from ``flush``."""
    n = int(2 * rate)
    k = np.arange(n, dtype=float)
    mk = np.zeros((n, 2, 3))
    mk[:, :, 0] = 1e-3 * k[:, None]  # 1 mm per frame
    pl = np.zeros((n, 1, 9))
    pl[:, 0, 2] = 300.0 + 10.0 * k  # 10 N per frame
    pl[:, 0, 3] = 0.2
    stage = FilterStage(2, 1, rate_hz=rate, stage="causal")
    d_m, d_p = causal_delays(rate, 6.0, 16.0)
    assert stage.delay_frames == d_m and stage.lag_s == d_m / rate
    out, pushed = {}, 0
    for i in range(n):
        for f in stage.push(k[i] / rate, mk[i], pl[i]).frames:
            assert f.index == i - d_m
            out[f.index] = f
            pushed += 1
    tail = stage.flush()
    assert [f.index for f in tail] == list(range(n - d_m, n)) and pushed == n - d_m
    out.update({f.index: f for f in tail})
    err_m, err_p = d_m - group_delay_frames(rate, 6.0), d_p - group_delay_frames(rate, 16.0)
    late = range(int(rate), n)  # 1 s: the start transients are gone
    dx = np.array([out[j].markers_m[:, 0] - mk[j, :, 0] for j in late])
    dfz = np.array([out[j].plates[0, 2] - pl[j, 0, 2] for j in late])
    assert np.allclose(dx, 1e-3 * err_m, atol=1e-5) and np.allclose(dfz, 10.0 * err_p, atol=0.1)
    assert stage.residual_delay_s == pytest.approx((group_delay_frames(rate, 6.0) - d_m) / rate)


def test_a_step_in_the_frame_times_ends_one_stream_and_starts_another():
    """Ten frames never arrive: the push after the step says it restarted and gives the frames the
    stage still held; everything that comes out equals, bit for bit, ``flush`` of a stage fed the
    first part alone followed by a fresh stage fed the second part (frame indices go on). A step
    back in time restarts too; a period within ``GAP_STEP`` does not."""
    n, cut = 120, 60
    t = np.r_[np.arange(cut), np.arange(cut + 10, n + 10)] / RATE
    mk = 0.1 * _smooth(n, 6).reshape(n, 2, 3)
    pl = (_smooth(n, 9, seed=4) * [10.0, 10.0, 50.0, 0.05, 0.05, 0.0, 1.0, 1.0, 1.0]).reshape(n, 1, 9)
    pl[:, 0, 2] += 400.0
    for mode, kw in (("fixed_lag", {"lag_frames": 8}), ("causal", {})):
        whole = FilterStage(2, 1, rate_hz=RATE, stage=mode, **kw)
        got = []
        for i in range(n):
            step = whole.push(t[i], mk[i], pl[i])
            assert step.restarted == (i == cut)
            if i == cut:
                assert [f.index for f in step.ended] == list(range(cut - whole.delay_frames, cut))
            got += step.ended + step.frames
        got += whole.flush()
        assert whole.restarts == 1 and whole.frames_in == whole.frames_out == n and whole.pending == 0
        ref = []
        for part, offset in ((range(cut), 0), (range(cut, n), cut)):
            alone = FilterStage(2, 1, rate_hz=RATE, stage=mode, **kw)
            frames = [f for i in part for f in alone.push(t[i], mk[i], pl[i]).frames] + alone.flush()
            ref += [(f.index + offset, f) for f in frames]
        assert [f.index for f in got] == [i for i, _ in ref] == list(range(n))
        for f, (_, r) in zip(got, ref):
            assert f.time_s == r.time_s and not f.screened and np.array_equal(f.markers_m, r.markers_m)
            assert np.array_equal(f.plates, r.plates)
    s = FilterStage(2, 0, rate_hz=RATE, stage="none")
    s.push(0.0, mk[0])
    assert not s.push(GAP_STEP / RATE * 0.999, mk[1]).restarted and s.push(0.0, mk[2]).restarted


def test_a_value_no_capture_system_measures_becomes_a_counted_gap():
    """An infinite marker coordinate and a 3e5 N force: removed (NaN) before filtering, the frame
    flagged ``screened``, each kind counted once; the filters carry on (no exception)."""
    n = 30
    mk = 0.1 * _smooth(n, 6).reshape(n, 2, 3)
    pl = np.full((n, 1, 9), 1.0)
    pl[:, 0, 2] = 500.0
    mk[10, 1, 2] = np.inf
    pl[20, 0, 2] = 3e5
    for mode in ("none", "causal", "fixed_lag"):
        stage = FilterStage(2, 1, rate_hz=RATE, stage=mode, lag_frames=5)
        out = _run(stage, np.arange(n) / RATE, mk, pl)
        assert list(out) == list(range(n)) and [k for k, f in out.items() if f.screened] == [10, 20]
        assert stage.screen.counts[screen.MARKER_NON_FINITE] == 1
        assert stage.screen.counts[screen.PLATE_BEYOND_BOUND] == 1 and sum(stage.screen.counts.values()) == 2
        if mode == "none":
            assert np.isnan(out[10].markers_m[1]).all() and np.isnan(out[20].plates[0]).all()
            assert np.isfinite(out[11].markers_m).all() and np.isfinite(out[21].plates).all()


def test_settings_are_checked():
    with pytest.raises(LegConfigError, match="stage"):
        FilterStage(2, 1, rate_hz=RATE, stage="zero_phase")
    with pytest.raises(LegConfigError, match="not both"):
        FilterStage(2, 1, rate_hz=RATE, lag_frames=3, lag_ms=30.0)
    with pytest.raises(LegConfigError, match="n_markers"):
        FilterStage(0, 1, rate_hz=RATE)
    with pytest.raises(LegConfigError, match="rate_hz"):
        FilterStage(2, 1, rate_hz=0.0)
    stage = FilterStage(2, 1, rate_hz=150.0, lag_ms=100.0)
    assert stage.delay_frames == stage.smoother_lag_frames == 15
    with pytest.raises(LegConfigError, match=r"markers: expected \(2, 3\)"):
        stage.push(0.0, np.zeros((3, 3)))
    with pytest.raises(LegConfigError, match=r"plates: expected shape \(1, 9\)"):
        stage.push(0.0, np.zeros((2, 3)), np.zeros((2, 9)))
    assert stage.frames_in == 0  # a refused frame changes nothing
