"""Compiled steps of the streaming filters (``filters.CausalButterworth``,
``filters.FixedLagSmoother``); the tests compare them with numpy/scipy references
(``test/test_core_filters.py``).

Model/data: ``SosTables``/``LagTables`` hold a filter's fixed design, ``CausalState`` and
``LagRings`` its state, updated in place (the filter objects keep the arrays and their tables).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from legfoot_ros.core.kernels.compiled import kernel


class SosTables(NamedTuple):
    """A second-order-section design."""

    sos: np.ndarray
    """(n_sec, 6): b0, b1, b2, a0 (= 1), a1, a2 of each section."""
    zi_unit: np.ndarray
    """(n_sec, 2): the steady state of each section for a unit input (``sosfilt_zi``)."""


class CausalState(NamedTuple):
    """The carried state of a gap-aware causal filter over C channels (updated in place)."""

    state: np.ndarray
    """(n_sec, C, 2): transposed-direct-form-II state of each section and channel."""
    active: np.ndarray
    """(C,) bool: the channel's last sample was finite (its state is live)."""
    in_gap: np.ndarray
    """(C,) bool: the channel is in a NaN run."""
    gap_count: np.ndarray
    """(C,) int64: NaN runs seen."""
    nan_frames: np.ndarray
    """(C,) int64: NaN samples seen."""


class LagTables(NamedTuple):
    """The fixed design of a ``FixedLagSmoother``."""

    sos: np.ndarray
    zi_unit: np.ndarray
    weights: np.ndarray
    """(3, K): value, velocity and acceleration at the delayed frame as linear combinations of
    [forward outputs n - margin..k, raw samples k - pad..k, forward state at k]."""
    window: int
    """L: frames in the rings."""
    lag: int
    pad: int
    """Frames of odd extension (``padlen``)."""
    margin: int
    """Frames before the delayed one the one-sided derivative stencils need."""
    dt: float
    """Frame spacing, s."""


class LagRings(NamedTuple):
    """The ring buffers of a ``FixedLagSmoother`` (frame k in row k % L; updated in place)."""

    x: np.ndarray
    """(L, C): raw samples, NaN in gaps."""
    y: np.ndarray
    """(L, C): forward-pass outputs."""
    state: np.ndarray
    """(L, n_sec, C, 2): forward state after each frame."""
    run: np.ndarray
    """(C,) int64: consecutive finite samples up to the newest frame."""


@kernel
def causal_step(x, tables, data, y):
    """One frame of the gap-aware transposed-direct-form-II ``sosfilt`` over channels.

    x (C,) in, y (C,) out (NaN where x is NaN); ``data`` (``CausalState``) is updated in place,
    as ``CausalButterworth.step`` describes: a NaN sample leaves the state alone, the first
    sample after a gap restarts its channel at that sample's steady state. Returns False, and
    changes nothing, when a sample is ±inf (the caller refuses the frame)."""
    t = SosTables(*tables)
    return _causal_step(x, t.sos, t.zi_unit, CausalState(*data), y)


@kernel(inline="always")
def _causal_step(x, sos, zi_unit, d, y):
    """``causal_step`` with the ``CausalState`` itself (also the first part of ``fixed_lag_push``)."""
    state, active, in_gap, gap_count, nan_frames = d.state, d.active, d.in_gap, d.gap_count, d.nan_frames
    n_sec = sos.shape[0]
    for c in range(x.shape[0]):
        if np.isinf(x[c]):
            return False
    for c in range(x.shape[0]):
        v = x[c]
        if not np.isfinite(v):
            if not in_gap[c]:
                gap_count[c] += 1
            nan_frames[c] += 1
            in_gap[c] = True
            active[c] = False
            y[c] = np.nan
            continue
        in_gap[c] = False
        if not active[c]:
            for i in range(n_sec):
                state[i, c, 0] = zi_unit[i, 0] * v
                state[i, c, 1] = zi_unit[i, 1] * v
        active[c] = True
        for i in range(n_sec):
            out = sos[i, 0] * v + state[i, c, 0]
            state[i, c, 0] = sos[i, 1] * v - sos[i, 4] * out + state[i, c, 1]
            state[i, c, 1] = sos[i, 2] * v - sos[i, 5] * out
            v = out
        y[c] = v
    return True


@kernel
def _sos_run(sos, z, state, out):
    """Filter the 1-D ``z`` through ``sos`` from ``state`` (n_sec, 2; updated) into ``out``."""
    n_sec = sos.shape[0]
    for t in range(z.shape[0]):
        v = z[t]
        for i in range(n_sec):
            o = sos[i, 0] * v + state[i, 0]
            state[i, 0] = sos[i, 1] * v - sos[i, 4] * o + state[i, 1]
            state[i, 1] = sos[i, 2] * v - sos[i, 5] * o
            v = o
        out[t] = v


@kernel
def fixed_lag_push(x, j, tables, causal, rings):
    """Take one frame into a ``FixedLagSmoother``'s rings at slot ``j``: causal step (``causal``,
    a ``CausalState``), raw sample, forward output and state; ``rings.run`` counts each
    channel's consecutive finite samples.

    When a segment reaches ``pad + 1`` samples its forward pass is redone from the odd extension
    of its start (``2 x_s - x_{s+pad..s+1}``, steady state of the first extended value), as
    ``sosfiltfilt`` starts a signal, and the carried state replaced by the redone one. Returns
    False, and changes nothing, when a sample is ±inf."""
    t = LagTables(*tables)
    r = LagRings(*rings)
    cs = CausalState(*causal)
    sos, zi_unit, L, pad = t.sos, t.zi_unit, t.window, t.pad
    xr, yr, sr, run, state = r.x, r.y, r.state, r.run, cs.state
    C = x.shape[0]
    n_sec = sos.shape[0]
    y = np.empty(C)
    if not _causal_step(x, sos, zi_unit, cs, y):
        return False
    st = np.empty((n_sec, 2))
    ext = np.empty(2 * pad + 1)
    out = np.empty(2 * pad + 1)
    for c in range(C):
        xr[j, c] = x[c]
        yr[j, c] = y[c]
        for i in range(n_sec):
            sr[j, i, c, 0] = state[i, c, 0]
            sr[j, i, c, 1] = state[i, c, 1]
        if np.isfinite(x[c]):
            run[c] += 1
        else:
            run[c] = 0
        if pad > 0 and run[c] == pad + 1:
            x0 = xr[(j - pad) % L, c]
            for s in range(pad):
                ext[s] = 2.0 * x0 - xr[(j - s) % L, c]  # 2 x_s - x_{s+pad-t}
            for s in range(pad + 1):
                ext[pad + s] = xr[(j - pad + s) % L, c]
            for i in range(n_sec):
                st[i, 0] = zi_unit[i, 0] * ext[0]
                st[i, 1] = zi_unit[i, 1] * ext[0]
            # run the extension, then the segment frame by frame, keeping the states
            _sos_run(sos, ext[:pad], st, out)
            for s in range(pad + 1):
                jj = (j - pad + s) % L
                _sos_run(sos, ext[pad + s:pad + s + 1], st, out[pad + s:pad + s + 1])
                yr[jj, c] = out[pad + s]
                for i in range(n_sec):
                    sr[jj, i, c, 0] = st[i, 0]
                    sr[jj, i, c, 1] = st[i, 1]
            for i in range(n_sec):
                state[i, c, 0] = st[i, 0]
                state[i, c, 1] = st[i, 1]
    return True


@kernel
def _stencil_at(z, m, i, dt):
    """First and second derivative at index i of z[:m], the stencils of
    ``filters._stencil_derivatives`` (central inside, one-sided at the ends)."""
    if m < 3:
        return np.nan, np.nan
    if i == 0:
        d1 = (-3.0 * z[0] + 4.0 * z[1] - z[2]) / (2.0 * dt)
    elif i == m - 1:
        d1 = (3.0 * z[m - 1] - 4.0 * z[m - 2] + z[m - 3]) / (2.0 * dt)
    else:
        d1 = (z[i + 1] - z[i - 1]) / (2.0 * dt)
    if i > 0 and i < m - 1:
        d2 = (z[i + 1] - 2.0 * z[i] + z[i - 1]) / dt ** 2
    elif m == 3:
        d2 = (z[2] - 2.0 * z[1] + z[0]) / dt ** 2
    elif i == 0:
        d2 = (2.0 * z[0] - 5.0 * z[1] + 4.0 * z[2] - z[3]) / dt ** 2
    else:
        d2 = (2.0 * z[m - 1] - 5.0 * z[m - 2] + 4.0 * z[m - 3] - z[m - 4]) / dt ** 2
    return d1, d2


@kernel
def fixed_lag_estimate(n, k, derivatives, tables, rings, value, d1, d2):
    """Estimates of frame ``n`` (<= newest frame ``k``) of every channel from the rings: the
    linear ``weights`` where the whole window is one segment and n = k - lag; else the explicit
    backward pass of the segment holding n, closed at its last frame in the window (odd
    padding), or the raw samples of a closed segment of at most ``pad`` frames (the numpy
    reference is in the tests)."""
    t = LagTables(*tables)
    r = LagRings(*rings)
    sos, zi_unit, weights = t.sos, t.zi_unit, t.weights
    L, lag, pad, margin, dt = t.window, t.lag, t.pad, t.margin, t.dt
    xr, yr, sr, run = r.x, r.y, r.state, r.run
    C = xr.shape[1]
    n_sec = sos.shape[0]
    oldest = k - L + 1
    if n < 0 or n > k:
        value[:] = np.nan
        d1[:] = np.nan
        d2[:] = np.nan
        return
    m_fast = lag + margin + 1
    buf = np.empty(L + pad)
    z = np.empty(L + pad)
    st = np.empty((n_sec, 2))
    fast = n == k - lag
    if not derivatives:
        d1[:] = np.nan
        d2[:] = np.nan
    if fast:
        # the linear weights over every channel at once, row by row (contiguous rows of the rings);
        # a channel whose window is not one segment comes out of it wrong (or NaN) and is redone below
        f = 0
        for s in range(m_fast + pad + 1):
            if s < m_fast:
                row = yr[(n - margin + s) % L]
            else:
                row = xr[(k - pad + s - m_fast) % L]
            w0, w1, w2 = weights[0, f], weights[1, f], weights[2, f]
            if s == 0:
                for c in range(C):
                    value[c] = w0 * row[c]
                    if derivatives:
                        d1[c] = w1 * row[c]
                        d2[c] = w2 * row[c]
            else:
                for c in range(C):
                    value[c] += w0 * row[c]
                    if derivatives:
                        d1[c] += w1 * row[c]
                        d2[c] += w2 * row[c]
            f += 1
        ik = k % L
        for i in range(n_sec):
            for q in range(2):
                w0, w1, w2 = weights[0, f], weights[1, f], weights[2, f]
                for c in range(C):
                    v = sr[ik, i, c, q]
                    value[c] += w0 * v
                    if derivatives:
                        d1[c] += w1 * v
                        d2[c] += w2 * v
                f += 1
    for c in range(C):
        if fast and run[c] >= L:
            continue
        value[c] = np.nan
        d1[c] = np.nan
        d2[c] = np.nan
        # segment bounds (window rows, row r = frame oldest + r)
        i = n - oldest
        if not np.isfinite(xr[n % L, c]) or i < 0:
            continue
        e = i
        while e + 1 < L and np.isfinite(xr[(oldest + e + 1) % L, c]):
            e += 1
        s = i
        while s > 0 and np.isfinite(xr[(oldest + s - 1) % L, c]):
            s -= 1
        seg_len = e - s + 1
        ended = e < L - 1
        a = max(s, i - margin)
        m = e - a + 1
        if ended and seg_len <= pad:
            for u in range(m):
                z[u] = xr[(oldest + a + u) % L, c]
        else:
            p = min(pad, seg_len - 1)
            for u in range(m):
                buf[u] = yr[(oldest + a + u) % L, c]
            ie = (oldest + e) % L
            if p > 0:
                xe = xr[ie, c]
                for u in range(p):
                    z[u] = 2.0 * xe - xr[(oldest + e - 1 - u) % L, c]
                for q in range(n_sec):
                    st[q, 0] = sr[ie, q, c, 0]
                    st[q, 1] = sr[ie, q, c, 1]
                _sos_run(sos, z[:p], st, buf[m:m + p])
            tot = m + p
            for u in range(tot):  # reversed
                z[u] = buf[tot - 1 - u]
            for q in range(n_sec):
                st[q, 0] = zi_unit[q, 0] * z[0]
                st[q, 1] = zi_unit[q, 1] * z[0]
            _sos_run(sos, z[:tot], st, buf[:tot])
            for u in range(m):  # reverse back; the first m are frames a..e
                z[u] = buf[tot - 1 - u]
        value[c] = z[i - a]
        if derivatives:
            g1, g2 = _stencil_at(z, m, i - a, dt)
            d1[c] = g1
            d2[c] = g2


@kernel
def sos_columns(sos, x, state, out):
    """Filter every column of ``x`` (frames, C) through ``sos`` from ``state`` (n_sec, C, 2;
    updated to the state after the last frame) into ``out`` (frames, C): ``sosfilt`` along
    axis 0, transposed direct form II (``dsp.sosfilt``)."""
    n_sec = sos.shape[0]
    for c in range(x.shape[1]):
        for t in range(x.shape[0]):
            v = x[t, c]
            for i in range(n_sec):
                o = sos[i, 0] * v + state[i, c, 0]
                state[i, c, 0] = sos[i, 1] * v - sos[i, 4] * o + state[i, c, 1]
                state[i, c, 1] = sos[i, 2] * v - sos[i, 5] * o
                v = o
            out[t, c] = v
