"""The streaming (frame-by-frame) leg processor against the offline pipeline on a real trial."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.core import DOF_NAMES
from legfoot_ros.core.streaming import StreamingConfigError, StreamingLegProcessor

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CHIBA03 = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"
pytestmark = pytest.mark.skipif(not CHIBA03.exists(), reason=f"shared data not found: {CHIBA03}")


@pytest.fixture(scope="module")
def offline():
    from legfoot_ros.adapters.marker_maps import load_marker_map
    from legfoot_ros.adapters.readers import read_trial
    from legfoot_ros.core.forceplates import assign_plates
    from legfoot_ros.core.protocol import apply_marker_map
    from legfoot_ros.pipeline import process_trial

    trial = read_trial(CHIBA03)
    mmap = load_marker_map("chiba_msfoot")
    result = process_trial(trial, mmap, "right", mass_kg=57.0, height_m=1.555)
    feet = {s: apply_marker_map(trial.markers, mmap, s).positions for s in ("right", "left")}
    load = assign_plates(trial.plates, feet, result.time_s)["right"]
    return result, load


def _stream(result, load, mode: str, lag: int):
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS

    n = len(result.time_s)
    raw = np.stack([result.markers.raw.get(m, np.full((n, 3), np.nan)) for m in PROTOCOL_MARKERS], axis=1)
    sp = StreamingLegProcessor(result.calibration, rate_hz=result.rate_hz, mode=mode, lag_frames=lag)
    out = {}
    for k in range(n):
        plate = None
        if load.contact[k] and np.all(np.isfinite(load.cop_m[k])):
            plate = np.concatenate([load.force_n[k], load.cop_m[k], load.free_moment_nm[k]])
        frame = sp.push(result.time_s[k], raw[k], plate)
        if frame is not None:
            out[frame.frame] = frame
    return sp, out


def _rms_over_peak(result, frames) -> np.ndarray:
    ks = [k for k, f in frames.items() if f.result is not None and result.valid[k] and result.load.contact[k]]
    ours = np.array([frames[k].result.joint_moments for k in ks])
    off = result.kinetics.joint_moments[ks]
    return np.sqrt(np.mean((ours - off) ** 2, axis=0)) / np.max(np.abs(off), axis=0), len(ks)


def test_fixed_lag_stream_reproduces_the_offline_moments(offline):
    """Fed frame by frame with the raw markers and the plate load, the fixed-lag stream (lag 20
    frames) gives the offline pipeline's joint moments over the plate stance: talocrural and
    talocalcaneal within 1 % RMS of their peaks, every DOF within 6 % (the small MTP moment is
    the most sensitive: millimetres of foot position change its lever arm); outputs are
    exactly lag + 1 frames behind and every input frame comes out."""
    result, load = offline
    sp, frames = _stream(result, load, "fixed_lag", 20)
    rel, count = _rms_over_peak(result, frames)
    assert count > 80
    assert rel[DOF_NAMES.index("talocrural_flexion")] < 0.01
    assert rel[DOF_NAMES.index("talocalcaneal_inversion")] < 0.01
    assert np.all(rel < 0.06), rel
    assert sp.lag_frames == 21 and sp.lag_s == pytest.approx(21 / 150.0)
    assert sp.frames_out == len(result.time_s) - 21 - 1  # the last frame waits for its successor


def test_causal_stream_differs_by_a_measured_amount(offline):
    """The causal stream (no look-ahead) lags the offline zero-phase result: its moments differ
    by about 10-20 % RMS of the peaks over the stance (measured; the price of 1 frame of lag)."""
    result, load = offline
    _, frames = _stream(result, load, "causal", 0)
    rel, count = _rms_over_peak(result, frames)
    assert count > 80
    assert np.all(rel < 0.25) and rel[DOF_NAMES.index("talocrural_flexion")] > 0.02


def test_streaming_settings_are_validated(offline):
    """An unknown mode or a non-positive rate is refused with the setting named."""
    result, _ = offline
    with pytest.raises(StreamingConfigError, match="mode"):
        StreamingLegProcessor(result.calibration, rate_hz=100.0, mode="psychic")
    with pytest.raises(StreamingConfigError, match="rate_hz"):
        StreamingLegProcessor(result.calibration, rate_hz=0.0)


def test_stance_off_the_plates_gives_no_kinetics(offline):
    """As offline, a foot on the ground but off the force plates has an unmeasured load: the
    stream gives no kinetics for it ('unmeasured contact') instead of a made-up swing-like result:
    at least 90 % of the frames the offline pipeline flags so are withheld by the stream."""
    from legfoot_ros.pipeline import QUALITY_UNMEASURED_CONTACT

    result, load = offline
    _, frames = _stream(result, load, "fixed_lag", 10)
    flagged = [k for k in frames if result.quality[k] & QUALITY_UNMEASURED_CONTACT]
    assert len(flagged) > 50
    withheld = [k for k in flagged if frames[k].result is None and frames[k].reason == "unmeasured contact"]
    assert len(withheld) >= 0.9 * len(flagged)
