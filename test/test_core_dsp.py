"""core.dsp against scipy.signal, the library whose algorithms it re-implements (so that
``legfoot process`` does not import scipy.signal): Butterworth sections, steady states,
sosfilt with a carried state, sosfiltfilt with odd padding, group delay and find_peaks."""

from __future__ import annotations

import numpy as np
import pytest

from legfoot_ros.core import dsp


pytestmark = pytest.mark.xdist_group("scipy.signal")
"""With the other modules checked against scipy.signal, on one worker: one import of it."""


@pytest.fixture(scope="module")
def signal():
    """scipy.signal, the reference (imported by the worker that runs these tests only: 1.2 s)."""
    from scipy import signal
    return signal

DESIGNS = [(6.0, 100.0), (16.0, 1000.0), (0.5, 100.0), (7.0, 120.0), (30.0, 100.0), (45.0, 100.0),
           (24.9, 50.0)]


@pytest.mark.parametrize("order", range(1, 11))
def test_butterworth_sections_are_scipys(order, signal):
    """Every order 1-10, cutoffs from 1 % to 99.6 % of Nyquist (where the pole pairs cross into
    the left half-plane and the pairing of the extra zero at 0 changes): the same sections in
    the same order as scipy.signal.butter(output="sos"), and the same steady states."""
    for cutoff, rate in DESIGNS:
        ours = dsp.butter_lowpass_sos(order, cutoff, rate)
        ref = signal.butter(order, cutoff, fs=rate, output="sos")
        np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-13, err_msg=f"order {order}, {cutoff}/{rate} Hz")
        np.testing.assert_allclose(dsp.sosfilt_zi(ours), signal.sosfilt_zi(ref), rtol=1e-10, atol=1e-12)


def test_sosfilt_carries_its_state_like_scipy(signal):
    """Chunked filtering with the carried state equals scipy's one-shot sosfilt (zi in scipy's
    (sections, 2, channels) layout), and the final state is scipy's zf."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=(400, 4)).cumsum(axis=0)
    sos = signal.butter(4, 8.0, fs=100.0, output="sos")
    zi = rng.normal(size=(2, 2, 4))
    ref, zf = signal.sosfilt(sos, x, axis=0, zi=zi)
    state = zi.transpose(0, 2, 1).copy()
    out = np.concatenate([dsp.sosfilt(sos, x[a:b], state) for a, b in ((0, 1), (1, 150), (150, 400))])
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(state.transpose(0, 2, 1), zf, rtol=0, atol=1e-12)


@pytest.mark.parametrize("padlen", [0, 1, 9, 12, 30])
def test_sosfiltfilt_is_scipys_with_odd_padding(padlen, signal):
    rng = np.random.default_rng(padlen)
    x = rng.normal(size=(120, 3)).cumsum(axis=0)
    for order in (2, 3):
        sos = signal.butter(order, 6.0, fs=100.0, output="sos")
        ref = signal.sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=padlen)
        np.testing.assert_allclose(dsp.sosfiltfilt(sos, x, padlen), ref, rtol=0, atol=1e-10)


def test_second_order_sosfiltfilt_equals_filtfilt_of_b_a(signal):
    """The events' 2nd-order filter: one section forward-backward with padlen 9 is filtfilt(b, a)
    with its default padding (3 · max(len(a), len(b)))."""
    x = np.cumsum(np.random.default_rng(5).normal(size=(80, 3)), axis=0)
    b, a = signal.butter(2, 7.0 / 50.0)
    np.testing.assert_allclose(dsp.sosfiltfilt(dsp.butter_lowpass_sos(2, 7.0, 100.0), x, 9),
                               signal.filtfilt(b, a, x, axis=0), rtol=0, atol=1e-10)


def test_group_delay_of_the_cascade_is_scipys(signal):
    sos = signal.butter(3, 6.0, fs=100.0, output="sos")
    b, a = signal.sos2tf(sos)
    for w in (1e-9, 0.1, 0.377, 1.0, 2.5):
        assert dsp.group_delay_sos(sos, w) == pytest.approx(signal.group_delay((b, a), w=[w])[1][0], rel=1e-9)


def test_find_peaks_matches_scipy_on_plateaus_ties_and_edges(signal):
    """Random signals rounded to 0.1 (so flat tops, ties and peaks next to the ends are common):
    the same peaks, prominences and bases, and the same peaks with a height and a distance."""
    rng = np.random.default_rng(11)
    for trial in range(400):
        x = np.round(rng.normal(size=int(rng.integers(1, 90))), 1)
        ours, props = dsp.find_peaks(x, prominence=True)
        ref, ref_props = signal.find_peaks(x, prominence=(None, None))
        assert np.array_equal(ours, ref), trial
        for key in ("prominences", "left_bases", "right_bases"):
            np.testing.assert_array_equal(props[key], ref_props[key], err_msg=f"{trial} {key}")
        height, distance = float(rng.normal()), int(rng.integers(1, 12))
        ours, _ = dsp.find_peaks(x, height=height, distance=distance)
        ref, _ = signal.find_peaks(x, height=height, distance=distance)
        assert np.array_equal(ours, ref), (trial, height, distance)
