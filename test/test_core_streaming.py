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


def _stream(result, load, mode: str, lag: int, every: bool = False):
    """Feed the trial's raw protocol markers and this foot's plate load (the frame-rate load
    the offline pipeline filters: sub-threshold force included, COP only in contact) frame by
    frame; ``every``: with ``push_all`` and ``flush`` (every input frame comes out)."""
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS

    n = len(result.time_s)
    raw = np.stack([result.markers.raw.get(m, np.full((n, 3), np.nan)) for m in PROTOCOL_MARKERS], axis=1)
    sp = StreamingLegProcessor(result.calibration, rate_hz=result.rate_hz, mode=mode, lag_frames=lag)
    out = {}
    for k in range(n):
        plate = None
        if np.all(np.isfinite(load.force_n[k])) and np.any(load.force_n[k] != 0):
            cop = load.cop_m[k] if load.contact[k] else np.full(3, np.nan)
            plate = np.concatenate([load.force_n[k], cop, load.free_moment_nm[k]])
        frames = sp.push_all(result.time_s[k], raw[k], plate) if every else [sp.push(result.time_s[k], raw[k], plate)]
        for frame in frames:
            if frame is not None:
                assert frame.frame not in out
                out[frame.frame] = frame
    if every:
        for frame in sp.flush():
            assert frame.frame not in out
            out[frame.frame] = frame
    return sp, out


def _rms_over_peak(result, frames) -> np.ndarray:
    ks = [k for k, f in frames.items() if f.result is not None and result.valid[k] and result.load.contact[k]]
    ours = np.array([frames[k].result.joint_moments for k in ks])
    off = result.kinetics.joint_moments[ks]
    return np.sqrt(np.mean((ours - off) ** 2, axis=0)) / np.max(np.abs(off), axis=0), len(ks)


LAG_1PC = 37
"""Fixed lag (frames, 150 Hz: 247 ms + 1 derivative frame) from which every joint moment of the
stream is within 1 % RMS of its offline peak over the plate stance of this trial (measured
curve, benchmarks/bench_lag_error.py: MTP 5.8 % at 20 frames, 1.4 % at 30, 0.9 % at 37, 0.2 %
at 40, 0.05 % at 60, 0 once the lag spans the stance)."""


def test_fixed_lag_stream_reproduces_the_offline_moments(offline):
    """Fed frame by frame with the raw markers and the plate load, the fixed-lag stream at lag
    37 frames gives the offline pipeline's joint moments over the plate stance within 1 % RMS of
    each DOF's peak, MTP included. The MTP moment is the most sensitive: its peak (about 7 N·m)
    is small next to the force on the toes (about 500 N), so the millimetre-level common shift
    of the marker estimates that the unknown future beyond the lag leaves (zero_phase's
    backward pass sees the odd extension instead) moves its lever arm by a visible fraction,
    and near the midfoot/toes boundary it can flip which body carries the COP. Outputs are
    exactly lag + 1 frames behind; ``push`` leaves out the first frame and the last lag + 1."""
    result, load = offline
    sp, frames = _stream(result, load, "fixed_lag", LAG_1PC)
    rel, count = _rms_over_peak(result, frames)
    assert count > 80
    assert np.all(rel <= 0.01), dict(zip(DOF_NAMES, rel))
    assert sp.lag_frames == LAG_1PC + 1 and sp.lag_s == pytest.approx((LAG_1PC + 1) / 150.0)
    assert sp.frames_out == len(result.time_s) - (LAG_1PC + 1) - 1
    assert sorted(frames) == list(range(1, len(result.time_s) - LAG_1PC - 1))


def test_a_lag_spanning_the_stance_gives_the_offline_moments(offline):
    """With a lag longer than the stance (90 frames = 0.6 s), every stance frame is estimated
    after its load segment ended, so nothing is left that differs from the offline pipeline
    (same filters with odd padding at both ends of the COP segment, sub-threshold force filtered
    as offline, same differences, same planted and loaded-body rules): RMS < 0.01 % of the peaks."""
    result, load = offline
    _, frames = _stream(result, load, "fixed_lag", 90)
    rel, count = _rms_over_peak(result, frames)
    assert count > 80
    assert np.all(rel < 1e-4), dict(zip(DOF_NAMES, rel))


@pytest.mark.parametrize("mode,lag", [("fixed_lag", 20), ("causal", 0), ("prefiltered", 0)])
def test_push_all_and_flush_give_every_input_frame_once_in_order(offline, mode, lag):
    """``push_all`` plus ``flush`` give every input frame exactly once, in order, in each mode.
    In fixed_lag mode the last frames come out as the offline pipeline ends a trial (odd padding
    at the newest sample, one-sided differences at the last frame): the drivers of the last
    frames equal the offline ones (angles 1e-9 rad, accelerations 1e-6 rad/s²)."""
    result, load = offline
    n = len(result.time_s)
    sp, frames = _stream(result, load, mode, lag, every=True)
    assert list(frames) == list(range(n)) and sp.frames_out == n
    if mode == "fixed_lag":
        d = result.drivers
        for k in range(n - lag + 1, n):  # the frames flush estimates, and their neighbours
            got = frames[k].drivers
            assert np.max(np.abs(got.angles - d.angles[k])) < 1e-9
            assert np.max(np.abs(got.angular_velocity - d.angular_velocity[k])) < 1e-7
            assert np.max(np.abs(got.angular_acceleration - d.angular_acceleration[k])) < 1e-6
            assert np.max(np.abs(got.knee_alpha - d.knee_alpha[k])) < 1e-6
    assert sp.flush() == []  # a flushed processor holds nothing


def _drivers_reference(sp: StreamingLegProcessor, markers: np.ndarray):
    """Joint angles (7), knee point (3) and leg frame (3, 3) of one frame of markers (13, 3) by
    the offline functions, ``segment_frames`` and ``raw_driver_angles`` on the body rotations
    from the calibration's reference frames (what the compiled ``_drivers_of`` computes); None
    where a frame the calibration needs is missing or not finite."""
    from legfoot_ros.core.drivers import raw_driver_angles
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS, ProtocolMarkers, segment_frames

    pos = {m: markers[i][None, :] for i, m in enumerate(PROTOCOL_MARKERS) if np.all(np.isfinite(markers[i]))}
    frames = segment_frames(ProtocolMarkers(sp.side, np.zeros(1), sp.rate_hz, pos))
    cal = sp.calibration
    rot = {}
    for body, fname in cal.body_frame.items():
        f = frames.get(fname)
        if f is None or not np.all(np.isfinite(f)):
            return None
        rot[body] = f @ cal.reference_frames[fname].T
    ref_phi = raw_driver_angles(sp.model, {b: np.eye(3)[None] for b in cal.body_frame})[0]
    d = raw_driver_angles(sp.model, rot)[0] - ref_phi
    angles = sp.model.anatomical_sign * np.arctan2(np.sin(d), np.cos(d))
    if cal.body_frame["toes"] != "toes":
        angles[DOF_NAMES.index("mtp_flexion")] = 0.0
    return angles, frames["leg_origin"][0], frames["leg"][0]


def _planted_reference(before, now, after, span_s, sole, lowest) -> bool:
    """The streaming planted rule in numpy: a sole marker (rows ``sole``) within 3 cm of its
    lowest height so far (``lowest``, updated) and moving slower than 0.5 m/s horizontally
    between ``before`` and ``after``, ``span_s`` apart."""
    idx = list(sole)
    z = now[idx, 2]
    ok = np.isfinite(z)
    lowest[ok] = np.minimum(lowest[ok], z[ok])
    speed = np.linalg.norm((after[idx, :2] - before[idx, :2]) / span_s, axis=1)
    with np.errstate(invalid="ignore"):
        return bool(np.any(ok & (z < lowest + 0.03) & (speed < 0.5)))


def test_compiled_frame_kinematics_equal_the_reference_functions(offline):
    """Per frame, the compiled kinematics give what segment_frames + raw_driver_angles,
    loaded_body and the numpy planted rule give (1e-12), on every frame of the trial and with
    markers taken away (M2 missing: the toes frame falls back to M1; a rearfoot marker missing:
    no drivers)."""
    from legfoot_ros.core.forceplates import loaded_body
    from legfoot_ros.core.kernels.streaming import loaded_region, planted_step
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS

    result, load = offline
    sp = StreamingLegProcessor(result.calibration, rate_hz=result.rate_hz, mode="prefiltered")
    n = len(result.time_s)
    mk = np.stack([result.markers.positions[m] for m in PROTOCOL_MARKERS if m in result.markers.positions], axis=1)
    full = np.full((n, 13, 3), np.nan)
    full[:, [PROTOCOL_MARKERS.index(m) for m in result.markers.positions]] = mk
    no_m2 = full.copy()
    no_m2[:, PROTOCOL_MARKERS.index("M2")] = np.nan
    no_m9 = full[:5].copy()
    no_m9[:, PROTOCOL_MARKERS.index("M9")] = np.nan
    checked = 0
    for frames in (full, no_m2, no_m9):
        for k in range(len(frames)):
            got, want = sp._drivers_of(frames[k]), _drivers_reference(sp, frames[k])
            assert (got is None) == (want is None)
            if want is None:
                continue
            np.testing.assert_allclose(got[:7], want[0], rtol=0, atol=1e-12)
            np.testing.assert_allclose(got[7:10], want[1], rtol=0, atol=1e-12)
            np.testing.assert_allclose(got[10:].reshape(3, 3), want[2], rtol=0, atol=1e-12)
            checked += 1
    assert checked == 2 * n
    cop = np.where(load.contact[:, None], load.cop_m, np.nan)
    pos = {m: full[:, i] for i, m in enumerate(PROTOCOL_MARKERS)}
    want = loaded_body(cop, pos)
    assert [("", "rearfoot", "midfoot", "toes")[loaded_region(cop[k], full[k])] for k in range(n)] == want
    assert {"rearfoot", "midfoot", "toes"} <= set(want)
    sole = np.array([PROTOCOL_MARKERS.index(m) for m in ("M9", "M3", "M4")], dtype=np.int64)
    fast, ref = np.full(3, np.inf), np.full(3, np.inf)
    planted = 0
    for k in range(1, n - 1):
        got = planted_step(full[k - 1], full[k], full[k + 1], 2 / 150.0, sole, fast)
        assert got == _planted_reference(full[k - 1], full[k], full[k + 1], 2 / 150.0, sole, ref)
        planted += got
    assert 0 < planted < n - 2
    np.testing.assert_array_equal(fast, ref)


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
