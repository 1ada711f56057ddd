"""The signal-processing routines the core uses: Butterworth low-pass design in second-order
sections, ``sosfilt`` with a carried state, its steady state, forward-backward filtering with
odd extension, the group delay, and peak finding with prominences.

These are the algorithms of ``scipy.signal`` (``butter(..., output="sos")``, ``sosfilt``,
``sosfilt_zi``, ``sosfiltfilt``, ``group_delay``, ``find_peaks``), written here because
importing ``scipy.signal`` (which pulls in ``scipy.stats``) takes about 0.6 s, a third of a
``legfoot process`` run. ``test/test_core_dsp.py`` compares every routine with scipy.signal.

Conventions: frames along axis 0, channels along axis 1; a section is b0, b1, b2, a0 (= 1),
a1, a2; the state of a section is that of the transposed direct form II, kept per channel as
(n_sections, channels, 2) (``kernels.filters.CausalState``'s layout).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .kernels.filters import sos_columns

FloatArray = NDArray[np.float64]


def butter_lowpass_sos(order: int, cutoff_hz: float, rate_hz: float) -> FloatArray:
    """Digital low-pass Butterworth filter of ``order`` at ``cutoff_hz`` (Hz) for samples at
    ``rate_hz`` (Hz), as second-order sections (ceil(order / 2), 6).

    The analog prototype's poles, prewarped and mapped by the bilinear transform (all zeros at
    -1), paired into sections as scipy's ``zpk2sos`` pairs them ("nearest"): an odd order gets
    an extra pole and zero at 0; the pole pairs closest to the unit circle go last, each with
    the two remaining zeros nearest to it; the real poles make the first section; the gain is
    in the first section. The caller checks 0 < cutoff < rate / 2.
    """
    n = int(order)
    fs2 = 4.0  # the bilinear transform at the normalised sampling rate 2
    warped = 4.0 * math.tan(math.pi * (2.0 * cutoff_hz / rate_hz) / 2.0)
    analog = -np.exp(1j * math.pi * np.arange(-n + 1, n, 2) / (2 * n)) * warped
    poles = (fs2 + analog) / (fs2 - analog)
    gain = float(np.real(warped ** n / np.prod(fs2 - analog)))
    pairs = sorted((p for p in poles if p.imag > 1e-12 * abs(p)), key=lambda p: abs(1.0 - abs(p)))
    zeros = [-1.0] * n + [0.0] * (n % 2)
    sections: list[list[float]] = []

    def nearest(p: complex) -> float:
        return zeros.pop(min(range(len(zeros)), key=lambda i: abs(zeros[i] - p)))

    for p in pairs:
        z1, z2 = nearest(p), nearest(p)
        sections.append([1.0, -(z1 + z2), z1 * z2, 1.0, -2.0 * p.real, abs(p) ** 2])
    if n % 2:
        real = float(np.real(poles[np.argmin(np.abs(poles.imag))]))
        z1, z2 = zeros
        sections.append([1.0, -(z1 + z2), z1 * z2, 1.0, -real, 0.0])
    sos = np.array(sections[::-1], dtype=float)
    sos[0, :3] *= gain
    return sos


def sosfilt_zi(sos: FloatArray) -> FloatArray:
    """(n_sections, 2): the state of each section in the steady state of a unit input (scale
    it by the first sample to start a filter without a transient)."""
    zi = np.empty((sos.shape[0], 2))
    scale = 1.0
    for i, (b0, b1, b2, _, a1, a2) in enumerate(sos):
        i_minus_a = np.array([[1.0 + a1, -1.0], [a2, 1.0]])
        zi[i] = scale * np.linalg.solve(i_minus_a, np.array([b1 - a1 * b0, b2 - a2 * b0]))
        scale *= (b0 + b1 + b2) / (1.0 + a1 + a2)
    return zi


def sosfilt(sos: FloatArray, x: FloatArray, state: FloatArray) -> FloatArray:
    """Filter ``x`` (frames, channels) through ``sos`` from ``state`` (n_sections, channels, 2),
    which is updated in place to the state after the last frame; returns the output."""
    xc = np.ascontiguousarray(x, dtype=float)
    out = np.empty_like(xc)
    sos_columns(np.ascontiguousarray(sos), xc, state, out)
    return out


def sosfiltfilt(sos: FloatArray, x: FloatArray, padlen: int, zi: FloatArray | None = None) -> FloatArray:
    """Forward-backward filtering of ``x`` (frames, channels), zero phase, as
    ``scipy.signal.sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=padlen)``: odd extension
    of ``padlen`` frames at both ends, each pass started at the steady state of its first
    sample. Needs frames > padlen. ``zi``: ``sosfilt_zi(sos)`` if already at hand."""
    x = np.asarray(x, dtype=float)
    zi = sosfilt_zi(sos) if zi is None else zi
    if padlen > 0:
        ext = np.concatenate((2.0 * x[0] - x[padlen:0:-1], x, 2.0 * x[-1] - x[-2:-padlen - 2:-1]), axis=0)
    else:
        ext = x
    state = zi[:, None, :] * ext[0][None, :, None]
    y = sosfilt(sos, ext, state)
    rev = y[::-1]
    state = zi[:, None, :] * rev[0][None, :, None]
    z = sosfilt(sos, rev, state)[::-1]
    return z[padlen:z.shape[0] - padlen] if padlen > 0 else z


def group_delay_sos(sos: FloatArray, w_rad: float) -> float:
    """Group delay (samples) of the cascade ``sos`` at the normalised angular frequency
    ``w_rad`` (rad/sample): the sum over sections of the numerator's minus the denominator's,
    each Re(Σ k c_k e^{-ikw} / Σ c_k e^{-ikw})."""
    e = np.exp(-1j * w_rad * np.arange(3))
    k = np.arange(3)

    def delay(c: FloatArray) -> float:
        return float(np.real(np.sum(k * c * e) / np.sum(c * e)))

    return sum(delay(s[:3]) - delay(s[3:]) for s in np.asarray(sos, dtype=float))


# --------------------------------------------------------------------------- peaks


def _local_maxima(x: FloatArray) -> NDArray[np.intp]:
    """Indices of the local maxima of ``x``; a flat top gives its middle sample (rounded down)."""
    peaks = []
    i, i_max = 1, x.size - 1
    while i < i_max:
        if x[i - 1] < x[i]:
            ahead = i + 1
            while ahead < i_max and x[ahead] == x[i]:
                ahead += 1
            if x[ahead] < x[i]:
                peaks.append((i + ahead - 1) // 2)
                i = ahead
        i += 1
    return np.asarray(peaks, dtype=np.intp)


def _select_by_distance(peaks: NDArray[np.intp], priority: FloatArray, distance: float) -> NDArray[np.bool_]:
    """Keep the higher-priority peaks, dropping any within ``distance`` samples of a kept one."""
    d = math.ceil(distance)
    keep = np.ones(peaks.size, dtype=bool)
    order = np.argsort(priority)
    for j in order[::-1]:
        if not keep[j]:
            continue
        k = j - 1
        while k >= 0 and peaks[j] - peaks[k] < d:
            keep[k] = False
            k -= 1
        k = j + 1
        while k < peaks.size and peaks[k] - peaks[j] < d:
            keep[k] = False
            k += 1
    return keep


def _prominences(x: FloatArray, peaks: NDArray[np.intp]) -> tuple[FloatArray, NDArray[np.intp], NDArray[np.intp]]:
    """Each peak's prominence and its left and right bases: the lowest samples on each side
    before the signal rises above the peak again (or the data end)."""
    prom = np.empty(peaks.size)
    left = np.empty(peaks.size, dtype=np.intp)
    right = np.empty(peaks.size, dtype=np.intp)
    for n, p in enumerate(peaks):
        top = x[p]
        i, lo, left[n] = p, top, p
        while i >= 0 and x[i] <= top:
            if x[i] < lo:
                lo, left[n] = x[i], i
            i -= 1
        i, lo_r, right[n] = p, top, p
        while i < x.size and x[i] <= top:
            if x[i] < lo_r:
                lo_r, right[n] = x[i], i
            i += 1
        prom[n] = top - max(lo, lo_r)
    return prom, left, right


def find_peaks(x: FloatArray, *, height: float | None = None, distance: float | None = None,
               prominence: bool = False) -> tuple[NDArray[np.intp], dict[str, np.ndarray]]:
    """Local maxima of the 1-D ``x`` as ``scipy.signal.find_peaks``: those at least ``height``
    high, then (``distance``, samples) the highest of any closer together; ``prominence``
    adds ``prominences``, ``left_bases`` and ``right_bases`` to the properties."""
    x = np.asarray(x, dtype=float)
    peaks = _local_maxima(x)
    props: dict[str, np.ndarray] = {}
    if height is not None:
        peaks = peaks[x[peaks] >= height]
        props["peak_heights"] = x[peaks]
    if distance is not None and peaks.size:
        keep = _select_by_distance(peaks, x[peaks], distance)
        peaks = peaks[keep]
        props = {k: v[keep] for k, v in props.items()}
    if prominence:
        props["prominences"], props["left_bases"], props["right_bases"] = _prominences(x, peaks)
    return peaks, props
