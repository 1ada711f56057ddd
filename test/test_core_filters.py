"""Signal conditioning (core/filters.py): Butterworth design, gap-aware zero-phase filtering and
derivatives, the streaming causal filter and the fixed-lag smoother."""

from __future__ import annotations

import numpy as np
import pytest
from support import LazyModule

from legfoot_ros.core.errors import LegfootError
from legfoot_ros.core.filters import (
    THESIS_FORCE_CUTOFF_HZ, THESIS_MARKER_CUTOFF_HZ, CausalButterworth, DelayLine, FilterConfigError,
    FixedLagSmoother, SignalShapeError, SignalValueError, _close_segment, _stencil_derivatives, butterworth_sos,
    default_padlen, group_delay_frames, lag_frames_for, zero_phase, zero_phase_derivatives)

RATE, CUTOFF = 100.0, 6.0

signal = LazyModule("scipy.signal")
"""The reference (imported by the worker that runs these tests only)."""
pytestmark = pytest.mark.xdist_group("scipy.signal")
"""With the other modules checked against scipy.signal, on one worker: one import of it."""


def smooth_signal(n: int = 3000, seed: int = 0) -> np.ndarray:
    """(n, 3) smooth test signal at 100 Hz: sums of sines (0.3-3.9 Hz), a drift, a little noise."""
    t = np.arange(n) / RATE
    rng = np.random.default_rng(seed)
    return np.stack([
        np.sin(2 * np.pi * 1.1 * t) + 0.5 * np.sin(2 * np.pi * 2.7 * t + 1) + 0.05 * rng.standard_normal(n),
        np.cos(2 * np.pi * 0.7 * t) + 0.3 * np.sin(2 * np.pi * 3.9 * t),
        0.2 * t + np.sin(2 * np.pi * 0.3 * t),
    ], axis=1)


def one_shot_sosfilt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Reference: one sosfilt call over (n, C) from the steady state of the first sample."""
    zi = signal.sosfilt_zi(sos)[:, :, None] * x[0][None, None, :]  # (n_sections, 2, C) for axis=0
    return signal.sosfilt(sos, x, axis=0, zi=zi)[0]


# ----------------------------------------------------------------------------- design


@pytest.mark.parametrize("cutoff, rate, order", [(0.0, 100.0, 3), (-1.0, 100.0, 3), (50.0, 100.0, 3),
                                                 (60.0, 100.0, 3), (float("nan"), 100.0, 3),
                                                 (6.0, 0.0, 3), (6.0, 100.0, 0), (6.0, 100.0, 2.5)])
def test_design_refuses_cutoff_outside_zero_to_nyquist(cutoff, rate, order):
    """butterworth_sos raises FilterConfigError (a LegfootError and ValueError) for cutoff <= 0,
    cutoff >= Nyquist, a bad rate or a bad order, naming the argument."""
    with pytest.raises(FilterConfigError) as info:
        butterworth_sos(cutoff, rate, order)
    assert isinstance(info.value, LegfootError) and isinstance(info.value, ValueError)
    assert any(word in str(info.value) for word in ("cutoff_hz", "rate_hz", "order"))
    with pytest.raises(FilterConfigError, match="Nyquist"):
        butterworth_sos(50.0, 100.0)


@pytest.mark.parametrize("cutoff, rate", [(THESIS_MARKER_CUTOFF_HZ, 100.0), (THESIS_FORCE_CUTOFF_HZ, 1000.0)])
def test_single_pass_is_minus_3db_and_forward_backward_minus_6db_at_cutoff(cutoff, rate):
    """The 3rd-order design is -3.01 dB at the cutoff; forward-backward squares it: -6.02 dB.
    Checked on the design (sosfreqz) and on a sine at the cutoff: zero_phase keeps half its
    amplitude with no phase shift, one causal pass keeps 1/sqrt(2) with a phase lag."""
    sos = butterworth_sos(cutoff, rate, 3)
    _, h = signal.sosfreqz(sos, worN=[cutoff], fs=rate)
    assert 20 * np.log10(abs(h[0])) == pytest.approx(-3.0103, abs=1e-3)
    assert 20 * np.log10(abs(h[0]) ** 2) == pytest.approx(-6.0206, abs=1e-3)
    n = int(40 * rate / cutoff)  # 40 periods
    t = np.arange(n) / rate
    x = np.sin(2 * np.pi * cutoff * t)
    basis = np.stack([np.sin(2 * np.pi * cutoff * t), np.cos(2 * np.pi * cutoff * t)], axis=1)
    inner = slice(n // 4, 3 * n // 4)

    def fit(y):
        (s, c), *_ = np.linalg.lstsq(basis[inner], y[inner], rcond=None)
        return np.hypot(s, c), np.arctan2(c, s)

    amp2, phase2 = fit(zero_phase(x, rate, cutoff)[0])
    amp1, phase1 = fit(signal.sosfilt(sos, x))
    assert 20 * np.log10(amp2) == pytest.approx(-6.0206, abs=0.02)
    assert abs(phase2) < 1e-3
    assert 20 * np.log10(amp1) == pytest.approx(-3.0103, abs=0.02)
    assert phase1 < -1.0  # a causal 3rd-order low-pass lags by 3π/4 at its cutoff


# ----------------------------------------------------------------------------- zero phase


def test_zero_phase_without_gaps_is_sosfiltfilt_with_odd_padding():
    """Without gaps, zero_phase is scipy's sosfiltfilt (odd extension, padlen 12 for order 3) along
    the frame axis (to rounding: core.dsp's own sosfiltfilt), for any axis position, and reports
    one filtered segment per channel."""
    x = smooth_signal(500)
    sos = butterworth_sos(CUTOFF, RATE)
    assert default_padlen(sos) == 12
    xf, report = zero_phase(x, RATE, CUTOFF)
    np.testing.assert_allclose(xf, signal.sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=12), rtol=0, atol=1e-12)
    assert [(s.channel, s.start, s.stop, s.filtered) for s in report.segments] == \
        [((c,), 0, 500, True) for c in range(3)]
    xt, _ = zero_phase(x.T, RATE, CUTOFF, axis=1)
    assert np.array_equal(xt, xf.T)


def test_zero_phase_filters_each_segment_alone_and_reports_short_ones():
    """On (frames, markers, 3) data, NaN gaps split each channel: every finite segment equals
    sosfiltfilt of that segment alone, gaps stay NaN, and a segment shorter than padlen + 1 = 13
    frames is returned unfiltered and listed in report.too_short."""
    rng = np.random.default_rng(1)
    x = np.cumsum(rng.standard_normal((400, 2, 3)), axis=0) * 1e-3
    x[100:110, 0, :] = np.nan          # marker 0: gap, then a long segment
    x[200:205, 1, :] = np.nan          # marker 1: 8-frame segment between two gaps
    x[213:220, 1, :] = np.nan
    x[50, 1, 2] = np.nan               # one coordinate alone
    xf, report = zero_phase(x, RATE, CUTOFF)
    sos = butterworth_sos(CUTOFF, RATE)
    assert np.array_equal(np.isnan(xf), np.isnan(x))
    for seg in report.segments:
        m, c = seg.channel
        piece = x[seg.start:seg.stop, m, c]
        assert np.isfinite(piece).all()
        expected = signal.sosfiltfilt(sos, piece, padlen=12) if seg.filtered else piece
        assert np.allclose(xf[seg.start:seg.stop, m, c], expected, rtol=0, atol=1e-15)
    assert [(s.channel, s.start, s.stop) for s in report.too_short] == [((1, c), 205, 213) for c in range(3)]
    assert report.min_segment_frames == 13
    # every finite sample is in exactly one segment
    cover = np.zeros(x.shape, dtype=int)
    for seg in report.segments:
        cover[(slice(seg.start, seg.stop),) + seg.channel] += 1
    assert np.array_equal(cover, np.isfinite(x).astype(int))


def test_zero_phase_refuses_infinities_and_scalars():
    """±inf is refused with SignalValueError (NaN marks gaps); a scalar has no frame axis."""
    with pytest.raises(SignalValueError, match="infinite"):
        zero_phase(np.array([0.0, np.inf, 1.0]), RATE, CUTOFF)
    with pytest.raises(SignalShapeError):
        zero_phase(np.float64(1.0), RATE, CUTOFF)


def test_derivatives_match_an_analytic_sine_below_cutoff_and_are_nan_in_gaps():
    """For a 1.5 Hz sine (below the 6 Hz cutoff) at 100 Hz, the filtered value, velocity and
    acceleration match A sin, Aω cos, -Aω² sin within 0.1 % of A, 0.5 % of Aω and 0.5 % of Aω²
    away from the ends (30 frames); they are the central differences of the filtered signal;
    inside a gap all three are NaN, at segment ends they are finite (one-sided stencils)."""
    a, f = 0.05, 1.5
    w = 2 * np.pi * f
    t = np.arange(1000) / RATE
    x = a * np.sin(w * t)
    x[500:507] = np.nan
    xf, d1, d2 = zero_phase_derivatives(x, RATE, CUTOFF)
    inner = np.r_[30:470, 537:970]
    assert np.max(np.abs(xf[inner] - a * np.sin(w * t[inner]))) < 1e-3 * a
    assert np.max(np.abs(d1[inner] - a * w * np.cos(w * t[inner]))) < 5e-3 * a * w
    assert np.max(np.abs(d2[inner] + a * w * w * np.sin(w * t[inner]))) < 5e-3 * a * w * w
    assert np.isnan(d1[500:507]).all() and np.isnan(d2[500:507]).all() and np.isnan(xf[500:507]).all()
    assert np.isfinite(d1[[0, 499, 507, 999]]).all() and np.isfinite(d2[[0, 499, 507, 999]]).all()
    assert np.allclose(d1[1:499], np.gradient(xf[:500], 1 / RATE)[1:499], rtol=0, atol=1e-12)
    *_, report = zero_phase_derivatives(x, RATE, CUTOFF, with_report=True)
    assert len(report.segments) == 2 and not report.too_short


# ----------------------------------------------------------------------------- causal


def test_causal_chunked_equals_one_shot_sosfilt():
    """Any mix of step() and process() chunks gives the output of one sosfilt call started at the
    steady state of the first sample, to 1e-12."""
    rng = np.random.default_rng(2)
    x = smooth_signal(1200) + 0.1 * rng.standard_normal((1200, 3))
    f = CausalButterworth(3, RATE, CUTOFF)
    out, i = [], 0
    while i < len(x):
        size = int(rng.integers(1, 40))
        if size < 8:
            out.append(f.step(x[i])[None, :])
            size = 1
        else:
            out.append(f.process(x[i:i + size]))
        i += size
    got = np.concatenate(out)
    assert np.max(np.abs(got - one_shot_sosfilt(f.sos, x))) <= 1e-12
    assert f.frames_seen == len(x) and not f.gap_count.any()


def test_causal_has_no_start_transient_for_a_constant():
    """A constant input comes out unchanged from the first frame (steady-state initial condition)."""
    f = CausalButterworth(2, RATE, CUTOFF)
    c = np.array([1.25, -0.4])
    first = f.step(c)
    rest = f.process(np.tile(c, (99, 1)))
    assert np.allclose(first, c, rtol=0, atol=1e-12)
    assert np.allclose(rest, c, rtol=0, atol=1e-12)


def test_causal_gaps_give_nan_keep_other_channels_and_restart_cleanly():
    """A NaN run in one channel gives NaN there, leaves the other channels identical to the
    one-shot filter, and the channel restarts at the steady state of its first sample after the
    gap; gaps are counted once even across calls; step and process agree."""
    x = smooth_signal(600)
    x[300:320, 1] = np.nan
    x[450:452, 1] = np.nan
    f = CausalButterworth(3, RATE, CUTOFF)
    y = np.concatenate([f.process(x[:310]), f.process(x[310:451]), np.array([f.step(r) for r in x[451:]])])
    ref = one_shot_sosfilt(f.sos, np.nan_to_num(x))
    assert np.max(np.abs(y[:, [0, 2]] - ref[:, [0, 2]])) <= 1e-12
    assert np.isnan(y[300:320, 1]).all() and np.isnan(y[450:452, 1]).all()
    assert np.max(np.abs(y[:300, 1] - ref[:300, 1])) <= 1e-12
    after = one_shot_sosfilt(f.sos, x[320:450, [1]])[:, 0]
    assert np.max(np.abs(y[320:450, 1] - after)) <= 1e-12
    assert f.gap_count.tolist() == [0, 2, 0] and f.nan_frames.tolist() == [0, 22, 0]
    g = CausalButterworth(3, RATE, CUTOFF)
    assert np.array_equal(np.array([g.step(r) for r in x]), y, equal_nan=True)


def test_causal_refuses_wrong_shapes():
    """A sample must have n_channels values and a block shape (m, n_channels)."""
    f = CausalButterworth(3, RATE, CUTOFF)
    with pytest.raises(SignalShapeError, match=r"\(3,\)"):
        f.step(np.zeros(2))
    with pytest.raises(SignalShapeError):
        f.process(np.zeros((4, 2)))
    with pytest.raises(FilterConfigError):
        CausalButterworth(0, RATE, CUTOFF)


# ----------------------------------------------------------------------------- fixed lag


def _lag_errors(lag: int, x: np.ndarray) -> tuple[float, float, float]:
    """Worst-channel RMS differences fixed-lag vs whole-trial (value, velocity, acceleration),
    each relative to the range of the whole-trial quantity, frames 200..n-200."""
    xf, d1, d2 = zero_phase_derivatives(x, RATE, CUTOFF)
    sm = FixedLagSmoother(x.shape[1], RATE, CUTOFF, lag)
    v, a, b = sm.process(x, derivatives=True)
    inner = slice(200, len(x) - 200)

    def rel(est, ref):
        e = est[lag:][inner] - ref[:len(x) - lag][inner]
        return float(np.max(np.sqrt(np.mean(e ** 2, axis=0)) / np.ptp(ref, axis=0)))

    return rel(v, xf), rel(a, d1), rel(b, d2)


def test_fixed_lag_interior_matches_whole_trial_better_as_lag_grows():
    """On a long smooth signal (100 Hz, 6 Hz cutoff), the fixed-lag estimate of frame k - lag
    differs from zero_phase by an RMS that shrinks with the lag: < 1.5 %, 0.5 %, 0.1 % of the
    range for lags 5, 10, 20 (measured about 0.9 %, 0.16 %, 0.03 %); velocity and acceleration
    at lag 20 within 0.5 % and 1.5 % of their ranges."""
    x = smooth_signal(2500)
    errs = {lag: _lag_errors(lag, x) for lag in (5, 10, 20)}
    assert errs[5][0] < 0.015 and errs[10][0] < 0.005 and errs[20][0] < 0.001
    assert errs[20][0] < errs[10][0] < errs[5][0]
    assert errs[20][1] < 0.005 and errs[20][2] < 0.015


def test_fixed_lag_states_its_delay_and_closes_segments_like_the_whole_trial():
    """The output of step k is frame k - lag (NaN for the first lag steps; lag_s = lag / rate).
    Where the segment end is known when the estimate is due (the last lag frames before a gap,
    or tail() at the end of the data) the estimate equals zero_phase to 1e-10; frames in gaps
    come out NaN; gaps are counted."""
    lag = 10
    x = smooth_signal(900)
    x[400:415, 0] = np.nan
    sm = FixedLagSmoother(3, RATE, CUTOFF, lag)
    assert sm.lag_s == pytest.approx(0.1)
    v = sm.process(x)
    assert np.isnan(v[:lag]).all() and np.isfinite(v[lag:, 1:]).all()
    est = np.concatenate([v[lag:], sm.tail()])  # est[n] estimates frame n
    ref, _ = zero_phase(x, RATE, CUTOFF)
    assert np.isnan(est[400:415, 0]).all()
    # the last lag frames before the gap are estimated after the gap began: closed at frame 399
    assert np.max(np.abs(est[400 - lag:400, 0] - ref[400 - lag:400, 0])) < 1e-10
    assert np.max(np.abs(est[-lag:] - ref[-lag:])) < 1e-10              # closed at the end
    assert sm.gap_count.tolist() == [1, 0, 0]


def test_fixed_lag_short_closed_segment_is_unfiltered_like_zero_phase():
    """A segment of at most padlen frames between gaps is returned unfiltered, as zero_phase does."""
    x = smooth_signal(300)
    x[100:110, 2] = np.nan
    x[118:130, 2] = np.nan
    sm = FixedLagSmoother(3, RATE, CUTOFF, 15)
    est = sm.process(x)[15:]
    assert np.array_equal(est[110:118, 2], x[110:118, 2])


def test_fixed_lag_segment_inside_the_lag_equals_zero_phase_from_its_start_to_its_end():
    """A segment that starts after a gap and ends before the next within the lag (40 frames,
    lag 45) is estimated exactly as zero_phase filters it: odd padding at both ends, so values,
    velocities and accelerations agree to rounding, its first frames included."""
    x = smooth_signal(300)
    x[:100, 0] = np.nan
    x[140:, 0] = np.nan
    lag = 45
    sm = FixedLagSmoother(3, RATE, CUTOFF, lag)
    v, d1, d2 = sm.process(x, derivatives=True)
    r0, r1, r2 = zero_phase_derivatives(x, RATE, CUTOFF)
    seg = slice(100, 140)
    out = slice(100 + lag, 140 + lag)
    assert np.max(np.abs(v[out, 0] - r0[seg, 0])) < 1e-10 * np.ptp(r0[seg, 0])
    assert np.max(np.abs(d1[out, 0] - r1[seg, 0])) < 1e-8 * np.ptp(r1[seg, 0])
    assert np.max(np.abs(d2[out, 0] - r2[seg, 0])) < 1e-8 * np.ptp(r2[seg, 0])


class _CausalReference:
    """``CausalButterworth.step`` in numpy (the reference of its compiled kernel): per frame,
    transposed direct form II section by section over the finite channels, as ``sosfilt``; a NaN
    sample gives NaN and leaves the channel's state alone, the first finite sample after a gap
    (or the first one) restarts the channel at its steady state ``sosfilt_zi * x``."""

    def __init__(self, n_channels: int, rate_hz: float, cutoff_hz: float) -> None:
        self.sos = butterworth_sos(cutoff_hz, rate_hz)
        self.zi_unit = signal.sosfilt_zi(self.sos)
        self.state = np.zeros((self.sos.shape[0], n_channels, 2))
        self.active = np.zeros(n_channels, dtype=bool)
        self.in_gap = np.zeros(n_channels, dtype=bool)
        self.gap_count = np.zeros(n_channels, dtype=np.int64)
        self.nan_frames = np.zeros(n_channels, dtype=np.int64)

    def step(self, x: np.ndarray) -> np.ndarray:
        valid = np.isfinite(x)
        missing = ~valid
        self.gap_count += missing & ~self.in_gap
        self.nan_frames += missing
        self.in_gap[...] = missing
        start = valid & ~self.active
        if start.any():
            self.state[:, start, :] = self.zi_unit[:, None, :] * x[start][None, :, None]
        self.active[...] = valid
        y = np.full(x.shape, np.nan)
        s = self.state[:, valid, :]
        v = x[valid]
        for i, (b0, b1, b2, _a0, a1, a2) in enumerate(self.sos):
            out = b0 * v + s[i, :, 0]
            s[i, :, 0] = b1 * v - a1 * out + s[i, :, 1]
            s[i, :, 1] = b2 * v - a2 * out
            v = out
        self.state[:, valid, :] = s
        y[valid] = v
        return y


def _fixed_lag_estimate_reference(sm: FixedLagSmoother, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The estimates of frame n (value, velocity, acceleration) from a ``FixedLagSmoother``'s
    rings in numpy/scipy (the reference of the compiled ``_estimate``): where the whole window is
    one segment and n is the delayed frame, the smoother's linear weights on the features
    [forward outputs n - margin..k, raw samples k - padlen..k, forward state at k]; otherwise the
    explicit backward pass (``_close_segment``: odd extension of the segment's last raw samples
    through the forward filter, then ``sosfilt`` backwards from the steady state) of the segment
    holding n, closed at its last frame in the window, or the raw samples of a closed segment of
    at most ``padlen`` frames; derivatives by ``_stencil_derivatives`` of that estimate."""
    C, L = sm.n_channels, sm.window_frames
    value, d1, d2 = (np.full(C, np.nan) for _ in range(3))
    k = sm.frames_seen - 1
    if n < 0 or n > k:
        return value, d1, d2
    x, y, state = sm._x, sm._y, sm._s

    def ring(first: int, last: int) -> np.ndarray:
        return np.arange(first, last + 1) % L

    zi = signal.sosfilt_zi(sm.sos)

    def backward(a: int, e: int, pad: int, cols: np.ndarray) -> np.ndarray:
        return _close_segment(sm.sos, zi, y[ring(a, e)][:, cols], x[ring(e - pad, e)][:, cols], state[e % L][:, cols, :])

    dt = 1.0 / sm.rate_hz
    oldest = k - L + 1
    valid = np.isfinite(x[ring(oldest, k)])  # (L, C), row i = frame oldest + i
    margin = sm.DERIVATIVE_MARGIN
    fast = valid.all(axis=0)
    if fast.all() and n == k - sm.lag_frames:
        features = np.concatenate((y[ring(n - margin, k)], x[ring(k - sm.padlen, k)],
                                   state[k % L].transpose(0, 2, 1).reshape(-1, C)))
        est = sm._weights @ features
        return est[0], est[1], est[2]
    if fast.any():  # the whole window is one segment: backward pass from k, full padding
        cols = np.flatnonzero(fast)
        a = n - margin
        z = backward(a, k, sm.padlen, cols)
        value[cols] = z[n - a]
        g1, g2 = _stencil_derivatives(z, dt)
        d1[cols], d2[cols] = g1[n - a], g2[n - a]
    for c in np.flatnonzero(~fast):
        col = valid[:, c]
        i = n - oldest
        if not col[i]:
            continue
        e = i
        while e + 1 < L and col[e + 1]:
            e += 1
        s = i
        while s > 0 and col[s - 1]:
            s -= 1
        seg_len = e - s + 1
        a = max(s, i - margin)
        if e < L - 1 and seg_len <= sm.padlen:  # closed and too short: unfiltered, as zero_phase
            z = x[ring(oldest + a, oldest + e), c][:, None]
        else:
            z = backward(oldest + a, oldest + e, min(sm.padlen, seg_len - 1), np.array([c]))
        value[c] = z[i - a, 0]
        g1, g2 = _stencil_derivatives(z, dt)
        d1[c], d2[c] = g1[i - a, 0], g2[i - a, 0]
    return value, d1, d2


@pytest.mark.parametrize("lag", [0, 3, 12, 30])
def test_compiled_streaming_filters_equal_their_numpy_reference(lag):
    """The compiled step of both streaming filters gives the numpy reference's numbers (to
    rounding, 1e-10 relative) on a signal with gaps of every kind (short, long, all channels at
    once), for the delayed frame and for the tail; the gap counters agree."""
    rng = np.random.default_rng(7)
    x = np.concatenate([smooth_signal(400), smooth_signal(400, seed=1)[:, :2] + rng.standard_normal((400, 2))], axis=1)
    x[100:110, 0] = np.nan
    x[118:130, 0] = np.nan
    x[200:202, 1] = np.nan
    x[150:260, 2] = np.nan
    x[300:303, :] = np.nan
    sm = FixedLagSmoother(5, RATE, CUTOFF, lag)
    fast, ref = CausalButterworth(5, RATE, CUTOFF), _CausalReference(5, RATE, CUTOFF)
    for k in range(len(x)):
        a, b = fast.step(x[k]), ref.step(x[k])
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        sm._push(x[k])
        for n in sorted({k - lag, k - lag // 2, k - 1, k}):
            for got, want in zip(sm._estimate(n, True), _fixed_lag_estimate_reference(sm, n)):
                np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * (1 + np.nanmax(np.abs(want), initial=0)))
    assert fast.gap_count.tolist() == ref.gap_count.tolist() == [3, 2, 2, 1, 1]
    assert fast.nan_frames.tolist() == ref.nan_frames.tolist()
    np.testing.assert_allclose(fast.state, ref.state, rtol=1e-12, atol=1e-12)


def test_streaming_filters_refuse_infinite_samples_and_keep_their_state():
    """A frame holding ±inf is refused by ``step`` of both streaming filters (SignalValueError,
    NaN being the gap marker) and changes nothing: the following frames come out as from a
    filter that never saw it, gap counters included."""
    x = smooth_signal(60)
    bad = x[30].copy()
    bad[1] = -np.inf
    for make in (lambda: CausalButterworth(3, RATE, CUTOFF), lambda: FixedLagSmoother(3, RATE, CUTOFF, 5)):
        hit, clean = make(), make()
        for k in range(60):
            if k == 30:
                with pytest.raises(SignalValueError, match="infinite"):
                    hit.step(bad)
            np.testing.assert_array_equal(hit.step(x[k]), clean.step(x[k]))
        assert hit.frames_seen == clean.frames_seen == 60
        assert hit.gap_count.tolist() == clean.gap_count.tolist() == [0, 0, 0]


def test_fixed_lag_memory_is_flat():
    """After 10,000 steps every array the smoother holds has the shape and size it had at
    construction (fixed ring buffers, no per-frame growth)."""
    sm = FixedLagSmoother(4, RATE, CUTOFF, 10)

    def arrays(obj):
        found = {k: (v.shape, v.nbytes) for k, v in vars(obj).items() if isinstance(v, np.ndarray)}
        found.update({f"causal.{k}": (v.shape, v.nbytes) for k, v in vars(obj._causal).items()
                      if isinstance(v, np.ndarray)})
        return found

    before = arrays(sm)
    rng = np.random.default_rng(3)
    for k in range(10_000):
        sample = rng.standard_normal(4)
        if k % 1000 < 5:
            sample[k % 4] = np.nan
        sm.step(sample)
    assert arrays(sm) == before
    assert {k: v.shape for k, v in sm.buffers().items()}["x"] == (sm.window_frames, 4)
    assert sm.frames_seen == 10_000


def test_fixed_lag_refuses_bad_lag():
    """lag_frames must be an integer >= 0."""
    with pytest.raises(FilterConfigError, match="lag_frames"):
        FixedLagSmoother(2, RATE, CUTOFF, -1)


# ----------------------------------------------------------------------------- lag in time, delays


@pytest.mark.parametrize("lag_ms, rate, frames", [(100.0, 100.0, 10), (100.0, 150.0, 15), (100.0, 300.0, 30),
                                                  (67.0, 150.0, 10), (10.0, 150.0, 2), (5.0, 100.0, 1),
                                                  (4.9, 100.0, 0), (0.0, 300.0, 0), (300.0, 1000.0, 300)])
def test_a_lag_in_ms_is_the_nearest_whole_number_of_frames(lag_ms, rate, frames):
    """lag_ms / 1000 * rate rounded to the nearest frame, halves up (10 ms at 150 Hz is 1.5 frames:
    2), so a lag in time keeps its delay within half a frame at every rate."""
    assert lag_frames_for(lag_ms, rate) == frames


@pytest.mark.parametrize("lag_ms, rate, name", [(-1.0, 100.0, "lag_ms"), (float("nan"), 100.0, "lag_ms"),
                                                (float("inf"), 100.0, "lag_ms"), (True, 100.0, "lag_ms"),
                                                (10.0, 0.0, "rate_hz"), (10.0, float("nan"), "rate_hz")])
def test_a_lag_rule_refuses_what_is_not_a_lag_or_a_rate(lag_ms, rate, name):
    with pytest.raises(FilterConfigError, match=name):
        lag_frames_for(lag_ms, rate)


@pytest.mark.parametrize("rate, cutoff", [(100.0, 6.0), (150.0, 6.0), (300.0, 6.0), (150.0, 16.0), (1000.0, 16.0)])
def test_group_delay_is_scipys_and_a_ramp_lags_by_exactly_it(rate, cutoff):
    """The 0 Hz group delay in frames equals scipy.signal.group_delay of the same design (transfer
    function form), and a ramp through the causal filter comes out as the ramp delayed by exactly
    that many frames once the start transient has died out (unit DC gain, linear phase at 0 Hz)."""
    tau = group_delay_frames(rate, cutoff)
    b, a = signal.butter(3, cutoff, fs=rate)
    _, gd = signal.group_delay((b, a), w=[1e-6], fs=rate)
    assert tau == pytest.approx(float(gd[0]), rel=1e-6)
    n = int(20 * rate / cutoff)
    x = 0.3 + 0.01 * np.arange(n)  # a ramp, 0.01 per frame
    y = CausalButterworth(1, rate, cutoff).process(x[:, None])[:, 0]
    tail = slice(n // 2, n)
    assert np.allclose(y[tail], 0.3 + 0.01 * (np.arange(n)[tail] - tau), atol=1e-9)


def test_a_delay_line_gives_each_sample_back_its_delay_later():
    """Sample k comes back at call k + frames (NaN before), per channel; 0 frames is a copy."""
    x = np.arange(20.0)[:, None] * np.array([1.0, -2.0])
    d = DelayLine(2, 3)
    out = np.array([d.step(row) for row in x])
    assert np.isnan(out[:3]).all() and np.array_equal(out[3:], x[:-3])
    d.reset()
    assert np.isnan(d.step(x[5])).all()
    assert np.array_equal(DelayLine(2, 0).step(x[4]), x[4])
    with pytest.raises(FilterConfigError, match="frames"):
        DelayLine(2, -1)
    with pytest.raises(SignalShapeError, match="sample"):
        DelayLine(2, 1).step(np.zeros(3))
