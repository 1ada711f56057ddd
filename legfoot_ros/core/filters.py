"""Signal conditioning: low-pass Butterworth filtering of marker and force-plate signals.

The thesis (chapter V, MODEL-NOTES item 9) filtered whole trials offline with a 3rd-order
low-pass Butterworth filter: 6 Hz for marker trajectories (100 Hz cameras), 16 Hz for the
force plates (1000 Hz). Three modes are offered here:

* ``zero_phase`` / ``zero_phase_derivatives``: the thesis's offline mode (forward-backward,
  zero phase), gap-aware: NaN samples split a channel into segments filtered on their own.
* ``CausalButterworth``: streaming, one pass, no look-ahead; it has the phase lag of the
  single-pass design (group delay for slow signals: 0.052 s at 6 Hz / 100 Hz, 0.020 s at
  16 Hz / 1000 Hz, order 3; ``group_delay_s``).
* ``FixedLagSmoother``: streaming zero-phase estimate of the frame ``lag_frames`` back, with
  a fixed, stated delay ``lag_frames / rate_hz`` seconds; velocities and accelerations too.

A lag given in time becomes frames by ``lag_frames_for`` (the one rule of every path);
``group_delay_frames`` is the causal design's delay of a slow signal, ``DelayLine`` holds a
signal back by whole frames (the causal leg stage aligns its plates with its markers so).

Frequency-response facts (checked in ``test/test_core_filters.py``):

* a single pass of the Butterworth design of any order is -3.01 dB (|H| = 1/sqrt 2) at the
  cutoff, with a phase lag;
* forward-backward squares the magnitude: -6.02 dB (|H|² = 1/2) at the cutoff, zero phase at
  every frequency, twice the roll-off (order 3: 120 dB/decade). Its own -3 dB point lies below
  the nominal cutoff (order 3: at about 0.86 fc, 5.2 Hz for fc = 6 Hz).

Units: rates and cutoffs in Hz; a signal in any unit u, its derivatives in u/s and u/s².
Frames are along ``axis`` (default 0); every other index is a channel filtered on its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from . import dsp
from .errors import LegfootError
from .kernels import filters as filter_kernels, packed
from .kernels.filters import CausalState, LagRings, LagTables, SosTables

FloatArray = NDArray[np.float64]

THESIS_MARKER_CUTOFF_HZ: Final[float] = 6.0
"""Cutoff the thesis applied to marker trajectories (3rd-order Butterworth, zero phase)."""
THESIS_FORCE_CUTOFF_HZ: Final[float] = 16.0
"""Cutoff the thesis applied to force-plate signals (3rd-order Butterworth, zero phase)."""
THESIS_ORDER: Final[int] = 3
MAX_ORDER: Final[int] = 10


class FilterConfigError(LegfootError, ValueError):
    """A filter parameter (rate, cutoff, order, padding, lag, channel count) is not acceptable."""


class SignalShapeError(LegfootError, ValueError):
    """A signal, sample or block does not have the expected shape."""


class SignalValueError(LegfootError, ValueError):
    """A signal holds ±inf (NaN marks a gap; infinities are refused)."""


# --------------------------------------------------------------------------- design


def _check_design(cutoff_hz: float, rate_hz: float, order: int) -> None:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= MAX_ORDER:
        raise FilterConfigError(f"order: expected an integer in 1..{MAX_ORDER}, got {order!r}")
    if not (isinstance(rate_hz, (int, float, np.number)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise FilterConfigError(f"rate_hz: expected a finite sampling rate > 0 Hz, got {rate_hz!r}")
    nyquist = rate_hz / 2.0
    if not (isinstance(cutoff_hz, (int, float, np.number)) and math.isfinite(cutoff_hz)
            and 0.0 < cutoff_hz < nyquist):
        raise FilterConfigError(
            f"cutoff_hz: expected 0 < cutoff < Nyquist = {nyquist:g} Hz (rate {rate_hz:g} Hz), "
            f"got {cutoff_hz!r}")


def butterworth_sos(cutoff_hz: float, rate_hz: float, order: int = THESIS_ORDER) -> FloatArray:
    """Low-pass Butterworth design as second-order sections, shape (ceil(order/2), 6).

    One pass is -3.01 dB at ``cutoff_hz`` (Hz); ``rate_hz`` is the sampling rate (Hz).
    Raises ``FilterConfigError`` for cutoff <= 0 or >= Nyquist, a bad rate or order.
    """
    _check_design(cutoff_hz, rate_hz, order)
    return dsp.butter_lowpass_sos(int(order), float(cutoff_hz), float(rate_hz))


def default_padlen(sos: FloatArray) -> int:
    """Frames of odd extension that ``scipy.signal.sosfiltfilt`` uses by default (12 for order 3).

    ``zero_phase`` pads each segment with this many frames at both ends; a segment must be
    longer than the padding (at least ``padlen + 1`` frames) to be filtered.
    """
    n_sections = sos.shape[0]
    zeros = min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    return 3 * (2 * n_sections + 1 - zeros)


def _check_padlen(padlen: int | None, sos: FloatArray) -> int:
    if padlen is None:
        return default_padlen(sos)
    if isinstance(padlen, bool) or not isinstance(padlen, (int, np.integer)) or padlen < 0:
        raise FilterConfigError(f"padlen: expected an integer >= 0 frames or None, got {padlen!r}")
    return int(padlen)


def _as_signal(x: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(x, dtype=float)
    if np.isinf(arr).any():
        raise SignalValueError(f"{name}: expected finite values or NaN for gaps, got "
                               f"{int(np.isinf(arr).sum())} infinite sample(s)")
    return arr


def _runs(valid: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(start, stop) half-open index ranges of the True runs of a 1-D mask."""
    d = np.diff(np.concatenate(([0], valid.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def _pattern_groups(finite: NDArray[np.bool_]) -> list[tuple[NDArray[np.intp], list[tuple[int, int]]]]:
    """Columns of a (frames, channels) mask grouped by identical gap pattern, with their runs."""
    if finite.shape[1] == 0:
        return []
    patterns, inverse = np.unique(finite.T, axis=0, return_inverse=True)
    inverse = np.asarray(inverse).reshape(-1)
    return [(np.flatnonzero(inverse == g), _runs(p)) for g, p in enumerate(patterns)]


# --------------------------------------------------------------------------- offline


@dataclass(frozen=True)
class Segment:
    """A contiguous run of finite samples of one channel: frames ``start`` to ``stop - 1``."""

    channel: tuple[int, ...]
    start: int
    stop: int
    filtered: bool

    @property
    def n_frames(self) -> int:
        return self.stop - self.start


@dataclass(frozen=True)
class FilterReport:
    """What ``zero_phase`` did: every finite segment of every channel, filtered or not.

    ``channel`` indices address the non-frame axes of the input (``()`` for a 1-D signal).
    Segments shorter than ``min_segment_frames`` (= ``padlen + 1``) were left unfiltered.
    """

    rate_hz: float
    cutoff_hz: float
    order: int
    padlen: int
    segments: tuple[Segment, ...]

    @property
    def min_segment_frames(self) -> int:
        return self.padlen + 1

    @property
    def too_short(self) -> tuple[Segment, ...]:
        """Segments returned unfiltered because they are shorter than the padding needs."""
        return tuple(s for s in self.segments if not s.filtered)


def _frames_first(arr: FloatArray, axis: int) -> tuple[FloatArray, tuple[int, ...]]:
    if arr.ndim == 0:
        raise SignalShapeError("x: expected an array with a frame axis, got a scalar")
    try:
        moved = np.moveaxis(arr, axis, 0)
    except np.exceptions.AxisError as exc:
        raise SignalShapeError(f"axis: expected an axis of a {arr.ndim}-D signal, got {axis}") from exc
    return np.ascontiguousarray(moved).reshape(moved.shape[0], math.prod(moved.shape[1:])), moved.shape


_CHANNELS_PER_PASS = 12
"""Channels :func:`zero_phase` filters in one pass (a bound on its working memory)."""


def zero_phase(x: ArrayLike, rate_hz: float, cutoff_hz: float, order: int = THESIS_ORDER, axis: int = 0,
               *, padlen: int | None = None) -> tuple[FloatArray, FilterReport]:
    """Whole-trial zero-phase low-pass filtering (forward-backward Butterworth, as the thesis did).

    The thesis used order 3 with 6 Hz for markers and 16 Hz for force plates. Each channel's
    NaN samples split it into finite segments, each filtered on its own by
    ``dsp.sosfiltfilt`` (``scipy.signal.sosfiltfilt``'s) with odd extension of ``padlen`` frames (default
    ``default_padlen``: 12 for order 3); segments of at most ``padlen`` frames are returned
    unfiltered and listed in ``report.too_short``; gaps stay NaN. Magnitude response |H|² of the
    single-pass design: -6.02 dB at the cutoff, zero phase. Returns (filtered x, report).
    """
    sos = butterworth_sos(cutoff_hz, rate_hz, order)
    pad = _check_padlen(padlen, sos)
    zi = dsp.sosfilt_zi(sos)
    arr = _as_signal(x, "x")
    flat, shape = _frames_first(arr, axis)
    out = np.full_like(flat, np.nan)
    segments: list[Segment] = []
    for group, runs in _pattern_groups(np.isfinite(flat)):
        # a few channels at a time: the filter's padded and passed copies of the whole trial's
        # channels at once were several kB a frame more (each channel is filtered on its own)
        for c0 in range(0, len(group), _CHANNELS_PER_PASS):
            cols = group[c0:c0 + _CHANNELS_PER_PASS]
            for start, stop in runs:
                piece = flat[start:stop][:, cols]
                filtered = stop - start > pad
                out[start:stop, cols] = dsp.sosfiltfilt(sos, piece, pad, zi) if filtered else piece
                segments += [Segment(tuple(int(i) for i in np.unravel_index(c, shape[1:])), start, stop, filtered)
                             for c in cols]
    segments.sort(key=lambda s: (s.channel, s.start))
    report = FilterReport(float(rate_hz), float(cutoff_hz), int(order), pad, tuple(segments))
    return np.moveaxis(out.reshape(shape), 0, axis), report


def _stencil_derivatives(z: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """First and second derivatives along axis 0 of one finite segment (units/s, units/s²).

    Second-order central differences inside; second-order one-sided differences at the two
    ends (4 points for the second derivative). A 3-frame segment gets the constant 3-point
    second difference; segments under 3 frames get NaN (no derivative can be estimated).
    """
    m = z.shape[0]
    d1 = np.full_like(z, np.nan)
    d2 = np.full_like(z, np.nan)
    if m < 3:
        return d1, d2
    d1[1:-1] = (z[2:] - z[:-2]) / (2.0 * dt)
    d1[0] = (-3.0 * z[0] + 4.0 * z[1] - z[2]) / (2.0 * dt)
    d1[-1] = (3.0 * z[-1] - 4.0 * z[-2] + z[-3]) / (2.0 * dt)
    d2[1:-1] = (z[2:] - 2.0 * z[1:-1] + z[:-2]) / dt ** 2
    if m == 3:
        d2[0] = d2[-1] = d2[1]
    else:
        d2[0] = (2.0 * z[0] - 5.0 * z[1] + 4.0 * z[2] - z[3]) / dt ** 2
        d2[-1] = (2.0 * z[-1] - 5.0 * z[-2] + 4.0 * z[-3] - z[-4]) / dt ** 2
    return d1, d2


@overload
def zero_phase_derivatives(x: ArrayLike, rate_hz: float, cutoff_hz: float, order: int = ..., axis: int = ...,
                           *, padlen: int | None = ..., with_report: Literal[False] = ...
                           ) -> tuple[FloatArray, FloatArray, FloatArray]: ...
@overload
def zero_phase_derivatives(x: ArrayLike, rate_hz: float, cutoff_hz: float, order: int = ..., axis: int = ...,
                           *, padlen: int | None = ..., with_report: Literal[True]
                           ) -> tuple[FloatArray, FloatArray, FloatArray, FilterReport]: ...
def zero_phase_derivatives(x: ArrayLike, rate_hz: float, cutoff_hz: float, order: int = THESIS_ORDER,
                           axis: int = 0, *, padlen: int | None = None, with_report: bool = False
                           ) -> tuple[FloatArray, FloatArray, FloatArray] | tuple[FloatArray, FloatArray, FloatArray, FilterReport]:
    """Zero-phase filtered signal and its first and second time derivatives (u, u/s, u/s²).

    The derivatives are those of the filtered signal ``zero_phase`` returns: second-order
    central differences of it, one-sided second-order differences at each segment's ends, so
    they are consistent with the filter (differencing is linear and commutes with it). They are
    NaN in gaps and on segments under 3 frames; segments too short to filter are differenced
    unfiltered (see ``report.too_short``, returned with ``with_report=True``).
    """
    xf, report = zero_phase(x, rate_hz, cutoff_hz, order, axis, padlen=padlen)
    flat, shape = _frames_first(xf, axis)
    d1 = np.full_like(flat, np.nan)
    d2 = np.full_like(flat, np.nan)
    dt = 1.0 / float(rate_hz)
    for cols, runs in _pattern_groups(np.isfinite(flat)):
        for start, stop in runs:
            a, b = _stencil_derivatives(flat[start:stop][:, cols], dt)
            d1[start:stop, cols] = a
            d2[start:stop, cols] = b
    dx = np.moveaxis(d1.reshape(shape), 0, axis)
    ddx = np.moveaxis(d2.reshape(shape), 0, axis)
    return (xf, dx, ddx, report) if with_report else (xf, dx, ddx)


# --------------------------------------------------------------------------- streaming


def lag_frames_for(lag_ms: float, rate_hz: float) -> int:
    """A lag given in time as whole frames at a stream's rate: the nearest whole number to
    ``lag_ms / 1000 * rate_hz`` (halves round up). The one rule every path uses (the leg
    processor's ``lag_ms``, the nodes once they know the rate), so that a lag in ms gives the
    same delay, and about the same accuracy, at any camera rate. ``lag_ms`` in ms, >= 0;
    ``rate_hz`` in Hz, > 0."""
    if isinstance(lag_ms, bool) or not (isinstance(lag_ms, (int, float, np.number)) and math.isfinite(lag_ms)
                                        and lag_ms >= 0):
        raise FilterConfigError(f"lag_ms: expected a finite lag >= 0 ms, got {lag_ms!r}")
    if isinstance(rate_hz, bool) or not (isinstance(rate_hz, (int, float, np.number)) and math.isfinite(rate_hz)
                                         and rate_hz > 0):
        raise FilterConfigError(f"rate_hz: expected a finite frame rate > 0 Hz, got {rate_hz!r}")
    # the small margin keeps a product that should be a whole number and a half (e.g. 10 ms at 150 Hz)
    # from falling just below it in binary
    return int(math.floor(float(lag_ms) * 1e-3 * float(rate_hz) + 0.5 + 1e-9))


def group_delay_frames(rate_hz: float, cutoff_hz: float, order: int = THESIS_ORDER) -> float:
    """Group delay at 0 Hz of the single-pass (causal) Butterworth design, in frames: how far a
    slow signal (a ramp exactly, once the start transient has died out) lags behind its input.
    0.052 s at 6 Hz, 0.018-0.020 s at 16 Hz, order 3, nearly independent of the rate."""
    sos = butterworth_sos(cutoff_hz, rate_hz, order)
    return float(dsp.group_delay_sos(sos, 0.0))


class DelayLine:
    """A fixed delay of ``frames`` frames over ``n_channels`` channels: ``step`` returns the
    sample pushed ``frames`` calls before (NaN until then). Memory: a ring of ``frames + 1``
    samples. Used to hold a faster-filtered signal back so that it lines up with a slower one."""

    def __init__(self, n_channels: int, frames: int) -> None:
        self.n_channels = _check_channels(n_channels)
        if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 0:
            raise FilterConfigError(f"frames: expected an integer >= 0 frames of delay, got {frames!r}")
        self.frames = int(frames)
        self._ring = np.full((self.frames + 1, self.n_channels), np.nan)
        self.frames_seen = 0

    def reset(self) -> None:
        """Forget every held sample."""
        self._ring[...] = np.nan
        self.frames_seen = 0

    def step(self, sample: ArrayLike) -> FloatArray:
        """Take one sample (n_channels,), return the one ``frames`` samples back (a copy)."""
        x = np.asarray(sample, dtype=float)
        if x.shape != (self.n_channels,):
            raise SignalShapeError(f"sample: expected shape ({self.n_channels},), got {x.shape}")
        L = self.frames + 1
        self._ring[self.frames_seen % L] = x
        self.frames_seen += 1
        return self._ring[self.frames_seen % L].copy() if self.frames else x.copy()


def _close_segment(sos: FloatArray, zi_unit: FloatArray, y: FloatArray, x_tail: FloatArray,
                   state: FloatArray) -> FloatArray:
    """Backward pass that ends a segment as ``sosfiltfilt`` ends a signal, per channel (columns).

    ``y`` (m, C): forward-pass outputs of the segment's last m frames; ``x_tail`` (pad + 1, C):
    its last raw samples, oldest first; ``state`` (n_sections, C, 2): forward state after the
    last frame. The raw tail is odd-extended by ``pad`` frames and run through the forward
    filter, then the backward pass starts at the steady state of the extension's last value.
    Returns the zero-phase estimates of the m frames.
    """
    pad = x_tail.shape[0] - 1
    if pad > 0:
        ext = 2.0 * x_tail[-1] - x_tail[-2::-1]
        y_ext = dsp.sosfilt(sos, ext, state.copy())
        y = np.concatenate((y, y_ext), axis=0)
    rev = y[::-1]
    z = dsp.sosfilt(sos, rev, zi_unit[:, None, :] * rev[0][None, :, None])
    return z[::-1][: y.shape[0] - pad]



def _check_channels(n_channels: int) -> int:
    if isinstance(n_channels, bool) or not isinstance(n_channels, (int, np.integer)) or n_channels < 1:
        raise FilterConfigError(f"n_channels: expected an integer >= 1, got {n_channels!r}")
    return int(n_channels)


class CausalButterworth:
    """Streaming one-pass low-pass Butterworth over ``n_channels`` channels, gap-aware.

    Carries the ``sosfilt`` state between calls, so any chunking of the input by ``step``
    (one frame) and ``process`` (a block) gives the output of one ``scipy.signal.sosfilt``
    call with ``zi = sosfilt_zi(sos) * x[0]`` (the first sample's steady state, no start-up
    transient for a constant signal). Single pass: -3.01 dB at the cutoff, causal phase lag.

    Per channel, a NaN sample gives a NaN output and does not touch the state; the frame after
    a gap re-initializes the channel at the steady state of its first valid sample. Gaps (NaN
    runs) are counted in ``gap_count``, NaN frames in ``nan_frames``.
    """

    def __init__(self, n_channels: int, rate_hz: float, cutoff_hz: float, order: int = THESIS_ORDER) -> None:
        self.n_channels = _check_channels(n_channels)
        self.sos = butterworth_sos(cutoff_hz, rate_hz, order)
        self.rate_hz, self.cutoff_hz, self.order = float(rate_hz), float(cutoff_hz), int(order)
        self._zi_unit = dsp.sosfilt_zi(self.sos)  # (n_sections, 2), steady state for input 1
        n_sec = self.sos.shape[0]
        self._state = np.zeros((n_sec, self.n_channels, 2))
        self._active = np.zeros(self.n_channels, dtype=bool)
        self._in_gap = np.zeros(self.n_channels, dtype=bool)
        self._gap_count = np.zeros(self.n_channels, dtype=np.int64)
        self._nan_frames = np.zeros(self.n_channels, dtype=np.int64)
        self.frames_seen = 0
        # the compiled step's design and state (the same arrays, updated in place)
        self._tables = packed(SosTables(self.sos, self._zi_unit))
        self._data = packed(CausalState(self._state, self._active, self._in_gap, self._gap_count, self._nan_frames))

    # -- inspection
    @property
    def gap_count(self) -> NDArray[np.int64]:
        """Number of NaN runs seen so far, per channel."""
        return self._gap_count.copy()

    @property
    def nan_frames(self) -> NDArray[np.int64]:
        """Number of NaN samples seen so far, per channel."""
        return self._nan_frames.copy()

    @property
    def active(self) -> NDArray[np.bool_]:
        """Channels whose last sample was valid (their state is live)."""
        return self._active.copy()

    @property
    def state(self) -> FloatArray:
        """Copy of the carried ``sosfilt`` state, shape (n_sections, n_channels, 2)."""
        return self._state.copy()

    def group_delay_s(self, frequency_hz: float = 0.0) -> float:
        """Group delay of the single-pass design at ``frequency_hz`` (s); its lag for slow signals."""
        w = 2.0 * math.pi * float(frequency_hz) / self.rate_hz
        return dsp.group_delay_sos(self.sos, w) / self.rate_hz

    def reset(self) -> None:
        """Forget all state and counters."""
        self._state[...] = 0.0
        self._active[...] = False
        self._in_gap[...] = False
        self._gap_count[...] = 0
        self._nan_frames[...] = 0
        self.frames_seen = 0

    # -- filtering
    def _check(self, arr: FloatArray, ndim: int, name: str) -> None:
        expected = (self.n_channels,) if ndim == 1 else ("m", self.n_channels)
        if arr.ndim != ndim or arr.shape[-1] != self.n_channels:
            raise SignalShapeError(f"{name}: expected shape {expected}, got {arr.shape}")

    def step(self, sample: ArrayLike) -> FloatArray:
        """Filter one frame, shape (n_channels,); NaN in, NaN out, per channel (compiled kernel,
        ``kernels.filters.causal_step``)."""
        x = np.ascontiguousarray(sample, dtype=float)
        if x.shape != (self.n_channels,):
            self._check(x, 1, "sample")
        y = np.empty(self.n_channels)
        if not filter_kernels.causal_step(x, self._tables, self._data, y):
            _as_signal(x, "sample")  # ±inf: raises (the kernel changed nothing)
        self.frames_seen += 1
        return y

    def process(self, block: ArrayLike) -> FloatArray:
        """Filter several frames, shape (m, n_channels); same result as m calls of ``step``."""
        x = _as_signal(block, "block")
        self._check(x, 2, "block")
        m = x.shape[0]
        if m == 0:
            return np.empty((0, self.n_channels))
        finite = np.isfinite(x)
        if finite.all():
            starting = ~self._active
            if starting.any():
                self._state[:, starting, :] = self._zi_unit[:, None, :] * x[0, starting][None, :, None]
            y = dsp.sosfilt(self.sos, x, self._state)  # in place: the kernel's state is this array
            self._active[...] = True
            self._in_gap[...] = False
            self.frames_seen += m
            return y
        y = np.full_like(x, np.nan)
        for c in range(self.n_channels):
            col = finite[:, c]
            missing = ~col
            prev = np.concatenate(([self._in_gap[c]], missing[:-1]))
            self._gap_count[c] += int((missing & ~prev).sum())
            self._nan_frames[c] += int(missing.sum())
            for start, stop in _runs(col):
                if not (start == 0 and self._active[c]):
                    self._state[:, c, :] = self._zi_unit * x[start, c]
                piece_state = self._state[:, c:c + 1, :].copy()
                y[start:stop, c] = dsp.sosfilt(self.sos, x[start:stop, c:c + 1], piece_state)[:, 0]
                self._state[:, c, :] = piece_state[:, 0, :]
            self._in_gap[c] = bool(missing[-1])
            self._active[c] = bool(col[-1])
        self.frames_seen += m
        return y


class FixedLagSmoother:
    """Streaming zero-phase low-pass estimate with a fixed delay of ``lag_frames`` frames.

    After the sample of frame k, ``step`` returns the estimate for frame k - lag (NaN while
    k < lag); the delay is ``lag_s = lag_frames / rate_hz`` seconds for values, velocities
    and accelerations alike.

    Window (the choice made here): the forward pass is the causal filter carried over the
    whole history (``CausalButterworth``: exact, no window start transient); the backward pass
    runs over the last ``lag + 4`` forward outputs plus ``padlen`` frames of odd extension of
    the latest raw samples (pushed through the forward filter), started from the steady
    state, exactly as ``sosfiltfilt`` ends a trial. So the estimate equals ``zero_phase`` with
    the future beyond frame k replaced by its odd extension; the difference shrinks as the lag
    grows: RMS about 0.9 %, 0.17 %, 0.03 % of the range for lags 5, 10, 20 at 100 Hz, 6 Hz, on
    a smooth signal; derivatives need more lag (acceleration about 33 %, 4 %, 0.7 % of its range).
    Memory: fixed ring buffers of ``window_frames = lag + padlen + 4`` frames. Where the whole
    window is one segment the estimate is a precomputed linear combination of the buffers
    (the explicit backward pass up to rounding, and cheap); near gaps the pass is run explicitly.

    Gap-aware per channel: frames in gaps come out NaN; a segment that ended before the
    delayed frame's estimate is due is closed with odd padding at its true last frame, as
    ``zero_phase`` does (segments of at most ``padlen`` frames are then returned unfiltered);
    a running segment shorter than the padding uses a shorter padding. Segment starts (the
    first frame, the frame after a gap) are those of ``zero_phase`` too: once ``padlen + 1``
    samples of a segment are in, its forward pass is redone from the odd extension of its
    start, as ``sosfiltfilt`` starts a signal (before that, from the first sample's steady
    state). So a segment that starts and ends within the window is estimated exactly as
    ``zero_phase`` filters it. Derivatives: the stencils of ``zero_phase_derivatives``
    applied to the estimate around the delayed frame. ``step`` runs compiled kernels
    (``kernels.filters``; the tests compare them with a numpy/scipy reference).
    """

    DERIVATIVE_MARGIN: Final[int] = 3  # frames before the delayed one needed by the one-sided stencils

    def __init__(self, n_channels: int, rate_hz: float, cutoff_hz: float, lag_frames: int,
                 order: int = THESIS_ORDER, *, padlen: int | None = None) -> None:
        if isinstance(lag_frames, bool) or not isinstance(lag_frames, (int, np.integer)) or lag_frames < 0:
            raise FilterConfigError(f"lag_frames: expected an integer >= 0 frames, got {lag_frames!r}")
        self._causal = CausalButterworth(n_channels, rate_hz, cutoff_hz, order)
        self.n_channels = self._causal.n_channels
        self.sos = self._causal.sos
        self.rate_hz, self.cutoff_hz, self.order = float(rate_hz), float(cutoff_hz), int(order)
        self.lag_frames = int(lag_frames)
        self.padlen = _check_padlen(padlen, self.sos)
        self.window_frames = self.lag_frames + self.padlen + self.DERIVATIVE_MARGIN + 1
        n_sec, L, C = self.sos.shape[0], self.window_frames, self.n_channels
        self._zi_unit = dsp.sosfilt_zi(self.sos)
        self._x = np.full((L, C), np.nan)          # raw samples (NaN in gaps), ring
        self._y = np.full((L, C), np.nan)          # forward-pass output, ring
        self._s = np.zeros((L, n_sec, C, 2))       # forward state after each frame, ring
        self._run = np.zeros(C, dtype=np.int64)    # consecutive finite samples up to the newest, per channel
        self.frames_seen = 0
        self._weights = np.ascontiguousarray(self._fast_weights())
        self._tables = packed(LagTables(self.sos, self._zi_unit, self._weights, L, self.lag_frames, self.padlen,
                                        self.DERIVATIVE_MARGIN, 1.0 / self.rate_hz))
        self._rings = packed(LagRings(self._x, self._y, self._s, self._run))

    @property
    def lag_s(self) -> float:
        """Delay of every output (s)."""
        return self.lag_frames / self.rate_hz

    @property
    def gap_count(self) -> NDArray[np.int64]:
        """Number of NaN runs seen so far, per channel."""
        return self._causal.gap_count

    def buffers(self) -> dict[str, FloatArray]:
        """The fixed-size arrays this object holds (for inspection; do not modify)."""
        return {"x": self._x, "y": self._y, "state": self._s, "causal_state": self._causal._state}

    def reset(self) -> None:
        """Forget all history."""
        self._causal.reset()
        self._x[...] = np.nan
        self._y[...] = np.nan
        self._s[...] = 0.0
        self._run[...] = 0
        self.frames_seen = 0

    # -- internals
    def _fast_weights(self) -> FloatArray:
        """Linear weights (3, K) giving value, velocity and acceleration at the delayed frame from
        the features [forward outputs n-3..k, raw samples k-padlen..k, forward state at k]."""
        m, p, n_sec = self.lag_frames + self.DERIVATIVE_MARGIN + 1, self.padlen + 1, self.sos.shape[0]
        eye = np.eye(m + p + 2 * n_sec)  # each column a unit impulse on one feature
        z = _close_segment(self.sos, self._zi_unit, eye[:m], eye[m:m + p],
                           eye[m + p:].reshape(n_sec, 2, -1).transpose(0, 2, 1))
        d1, d2 = _stencil_derivatives(z, 1.0 / self.rate_hz)
        i = self.DERIVATIVE_MARGIN
        return np.stack((z[i], d1[i], d2[i]))

    def _estimate(self, n: int, derivatives: bool) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Estimates for frame n (<= newest frame) from the buffers (compiled kernel)."""
        C = self.n_channels
        value, d1, d2 = np.empty(C), np.empty(C), np.empty(C)
        filter_kernels.fixed_lag_estimate(int(n), self.frames_seen - 1, bool(derivatives), self._tables, self._rings,
                                          value, d1, d2)
        return value, d1, d2

    def _push(self, sample: ArrayLike) -> None:
        c = self._causal
        x = np.ascontiguousarray(sample, dtype=float)
        if x.shape != (self.n_channels,):
            c._check(x, 1, "sample")
        if not filter_kernels.fixed_lag_push(x, self.frames_seen % self.window_frames, self._tables, c._data,
                                             self._rings):
            _as_signal(x, "sample")  # ±inf: raises (the kernel changed nothing)
        c.frames_seen += 1
        self.frames_seen += 1

    # -- public streaming API
    @overload
    def step(self, sample: ArrayLike, derivatives: Literal[False] = ...) -> FloatArray: ...
    @overload
    def step(self, sample: ArrayLike, derivatives: Literal[True]) -> tuple[FloatArray, FloatArray, FloatArray]: ...
    def step(self, sample: ArrayLike, derivatives: bool = False) -> FloatArray | tuple[FloatArray, FloatArray, FloatArray]:
        """Take frame k (n_channels,), return the estimate for frame k - lag.

        With ``derivatives=True`` returns (value u, velocity u/s, acceleration u/s²) at k - lag.
        """
        self._push(sample)
        value, d1, d2 = self._estimate(self.frames_seen - 1 - self.lag_frames, derivatives)
        return (value, d1, d2) if derivatives else value

    @overload
    def process(self, block: ArrayLike, derivatives: Literal[False] = ...) -> FloatArray: ...
    @overload
    def process(self, block: ArrayLike, derivatives: Literal[True]
                ) -> tuple[FloatArray, FloatArray, FloatArray]: ...
    def process(self, block: ArrayLike, derivatives: bool = False) -> FloatArray | tuple[FloatArray, ...]:
        """``step`` over the rows of a block (m, n_channels); row i is the estimate lag frames back."""
        x = _as_signal(block, "block")
        if x.ndim != 2 or x.shape[1] != self.n_channels:
            raise SignalShapeError(f"block: expected shape (m, {self.n_channels}), got {x.shape}")
        outs = [self.step(row, True) for row in x] if derivatives else [self.step(row) for row in x]
        if not derivatives:
            return np.array(outs).reshape(len(x), self.n_channels)
        return tuple(np.array([o[i] for o in outs]).reshape(len(x), self.n_channels) for i in range(3))

    @overload
    def tail(self, derivatives: Literal[False] = ...) -> FloatArray: ...
    @overload
    def tail(self, derivatives: Literal[True]) -> tuple[FloatArray, FloatArray, FloatArray]: ...
    def tail(self, derivatives: bool = False) -> FloatArray | tuple[FloatArray, ...]:
        """Estimates of the last ``lag_frames`` frames, taking the newest sample as the end of
        the signal (as ``zero_phase`` ends a trial); shape (lag, n_channels). Changes nothing."""
        k = self.frames_seen - 1
        rows = [self._estimate(n, derivatives) for n in range(k - self.lag_frames + 1, k + 1)]
        out = tuple(np.array([r[i] for r in rows]).reshape(self.lag_frames, self.n_channels) for i in range(3))
        return out if derivatives else out[0]
