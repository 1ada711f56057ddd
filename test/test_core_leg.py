"""The one leg processor (``core.leg``): its streaming stages against its whole-trial form on a
real trial, every frame out, the compiled per-frame kinematics against numpy reference formulas
written here, and its settings."""

from __future__ import annotations

import numpy as np
import pytest

from legfoot_ros.core import DOF_NAMES
from legfoot_ros.core.leg import QUALITY_UNMEASURED_CONTACT, LegConfigError, LegProcessor

from support import CHIBA03, CHIBA04, CHIBA16, OPENSIM, REHAZENTER, needs

pytestmark = needs(CHIBA03)


@pytest.fixture(scope="module")
def offline():
    """``legfoot process`` of chiba a03 (right leg) and the raw per-frame inputs a stream gets:
    both legs' mapped markers and every plate box-averaged to the frames."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.pipeline import leg_inputs, process_trial

    trial = read_trial(CHIBA03)
    mmap = load_marker_map("chiba_msfoot")
    result = process_trial(trial, mmap, "right", mass_kg=57.0, height_m=1.555)
    inp = leg_inputs(trial, mmap, "right")
    return result, {"right": inp.own_m, "left": inp.other_m}, inp.plate_data, inp.plates


def push_trial(sp: LegProcessor, time_s, own, other, plates, every: bool = True) -> dict:
    """Feed a processor a trial frame by frame (``every``: ``push_all`` and ``flush``, else ``push``):
    its frames by index, each given once."""
    out = {}
    for k in range(len(time_s)):
        args = (time_s[k], own[k], other[k], plates[k])
        for frame in sp.push_all(*args) if every else [sp.push(*args)]:
            if frame is not None:
                assert frame.frame not in out
                out[frame.frame] = frame
    for frame in sp.flush() if every else []:
        assert frame.frame not in out
        out[frame.frame] = frame
    return out


def _stream(offline, stage: str, lag: int, every: bool = False):
    """Feed the trial frame by frame; ``every``: with ``push_all`` and ``flush``."""
    result, legs, plates, pl = offline
    sp = LegProcessor(result.calibration, rate_hz=result.rate_hz, stage=stage, lag_frames=lag,
                      n_plates=len(plates), plate_outlines=[p.corners_m for p in plates])
    return sp, push_trial(sp, result.time_s, legs["right"], legs["left"], pl, every)


def _rms_over_peak(result, frames) -> tuple[np.ndarray, int]:
    ks = [k for k, f in frames.items() if f.result is not None and result.valid[k] and result.load.contact[k]]
    ours = np.array([frames[k].result.joint_moments for k in ks])
    off = result.kinetics.joint_moments[ks]
    return np.sqrt(np.mean((ours - off) ** 2, axis=0)) / np.max(np.abs(off), axis=0), len(ks)


LAG_1PC = 37
"""Fixed lag (frames, 150 Hz: 247 ms + 1 derivative frame) from which every joint moment of the
stream is within 1 % RMS of its whole-trial peak over the plate stance of this trial
(benchmarks/bench_lag_error.py prints the curve)."""


def test_fixed_lag_stream_reproduces_the_whole_trial_moments(offline):
    """Fed frame by frame with the raw markers of both legs and every plate, the fixed-lag stream
    at lag 37 frames gives the whole-trial joint moments over the plate stance within 1 % RMS of
    each DOF's peak: the same processor, only the filter stage differs (the future beyond the
    lag replaced by the odd extension). Outputs are lag + 1 frames behind; ``push`` leaves out
    the first frame and the last lag + 1."""
    result = offline[0]
    sp, frames = _stream(offline, "fixed_lag", LAG_1PC)
    rel, count = _rms_over_peak(result, frames)
    assert count > 80
    assert np.all(rel <= 0.01), dict(zip(DOF_NAMES, rel))
    assert sp.lag_frames == LAG_1PC + 1 and sp.lag_s == pytest.approx((LAG_1PC + 1) / 150.0)
    assert sp.frames_out == len(result.time_s) - (LAG_1PC + 1) - 1
    assert sorted(frames) == list(range(1, len(result.time_s) - LAG_1PC - 1))


def test_a_lag_spanning_the_stance_gives_the_whole_trial_answer(offline):
    """With a lag longer than the stance (90 frames = 0.6 s) every stance frame is estimated
    after its plate's load segment ended, so the stream's filters see what the whole-trial
    filter sees there: moments within 0.01 % RMS of the peaks, and the same frames carry
    kinetics (within 2 % of them)."""
    result = offline[0]
    _, frames = _stream(offline, "fixed_lag", 90)
    rel, count = _rms_over_peak(result, frames)
    assert count > 80
    assert np.all(rel < 1e-4), dict(zip(DOF_NAMES, rel))
    ks = sorted(frames)
    ours = {k for k in ks if frames[k].result is not None}
    theirs = {k for k in ks if result.valid[k]}
    assert len(ours ^ theirs) <= 0.02 * len(theirs), sorted(ours ^ theirs)


@pytest.mark.parametrize("stage,lag", [("fixed_lag", 20), ("causal", 0), ("none", 0)])
def test_push_all_and_flush_give_every_input_frame_once_in_order(offline, stage, lag):
    """``push_all`` plus ``flush`` give every input frame exactly once, in order, in each stage.
    With fixed_lag the last frames come out as the whole trial ends (odd padding at the newest
    sample, one-sided differences at the last frame): the drivers of the last frames equal the
    whole-trial ones (angles 1e-9 rad, accelerations 1e-6 rad/s²)."""
    result = offline[0]
    n = len(result.time_s)
    sp, frames = _stream(offline, stage, lag, every=True)
    assert list(frames) == list(range(n)) and sp.frames_out == n
    if stage == "fixed_lag":
        d = result.drivers
        for k in range(n - lag + 1, n):
            got = frames[k]
            assert np.max(np.abs(got.joint_angles - d.angles[k])) < 1e-9
            assert np.max(np.abs(got.drivers.angular_velocity - d.angular_velocity[k])) < 1e-7
            assert np.max(np.abs(got.drivers.angular_acceleration - d.angular_acceleration[k])) < 1e-6
            assert np.max(np.abs(got.drivers.knee_alpha - d.knee_alpha[k])) < 1e-6
    assert sp.flush() == []  # a flushed processor holds nothing


@pytest.mark.parametrize("stage,lag", [("fixed_lag", 20), ("causal", 0), ("none", 0)])
def test_the_processor_s_filter_stage_is_the_filter_stage(offline, stage, lag):
    """The leg processor filters with ``FilterStage`` (the filter node publishes the same): fed the
    trial, with 15 frames lost mid-trial (a restart) and one infinite marker value, every frame's
    filtered markers are the stage's of both legs' markers of that frame, bit for bit, dated
    alike (frame, capture time), ``lag_frames`` = the stage's delay + the central difference's
    frame, and the screen and restart counts are the stage's."""
    from legfoot_ros.core.leg import FilterStage

    result, legs, plates, pl = offline
    n = len(result.time_s)
    keep = np.r_[0:n // 2, n // 2 + 15:n]
    own, other, pk, t = legs["right"][keep].copy(), legs["left"][keep], pl[keep], result.time_s[keep]
    own[100, 3, 0] = np.inf
    sp = LegProcessor(result.calibration, rate_hz=result.rate_hz, stage=stage, lag_frames=lag,
                      n_plates=len(plates), plate_outlines=[p.corners_m for p in plates])
    fs = FilterStage(26, len(plates), rate_hz=result.rate_hz, stage=stage, lag_frames=lag)
    frames, filtered = [], {}
    for k in range(len(t)):
        frames += sp.push_all(t[k], own[k], other[k], pk[k])
        step = fs.push(t[k], np.concatenate([own[k], other[k]]), pk[k])
        filtered.update({f.index: f for f in step.ended + step.frames})
    frames += sp.flush()
    filtered.update({f.index: f for f in fs.flush()})
    assert [f.frame for f in frames] == list(filtered) == list(range(len(t)))
    for f in frames:
        ref = filtered[f.frame]
        assert f.time_s == ref.time_s and np.array_equal(f.markers_m, ref.markers_m[:13], equal_nan=True)
    assert sp.lag_frames == fs.delay_frames + 1 and sp.restarts == fs.restarts == 1
    assert sp.screen.counts == fs.screen.counts and sum(fs.screen.counts.values()) == 1


def _reference_drivers(cal, model, side: str, markers: np.ndarray):
    """Joint angles (7), knee point (3) and leg frame (3, 3) of one frame of markers (13, 3), by
    the numpy functions ``segment_frames`` and ``raw_driver_angles`` (the formulas the compiled
    kernel implements)."""
    from legfoot_ros.core.drivers import raw_driver_angles
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS, ProtocolMarkers, segment_frames

    pos = {m: markers[i][None, :] for i, m in enumerate(PROTOCOL_MARKERS) if np.all(np.isfinite(markers[i]))}
    frames = segment_frames(ProtocolMarkers(side, np.zeros(1), 100.0, pos))
    rot = {}
    for body, fname in cal.body_frame.items():
        f = frames.get(fname)
        if f is None or not np.all(np.isfinite(f)):
            return None
        rot[body] = f @ cal.reference_frames[fname].T
    ref = raw_driver_angles(model, {b: np.eye(3)[None] for b in cal.body_frame})[0]
    d = raw_driver_angles(model, rot)[0] - ref
    angles = model.anatomical_sign * np.arctan2(np.sin(d), np.cos(d))
    if cal.body_frame["toes"] != "toes":
        angles[DOF_NAMES.index("mtp_flexion")] = 0.0
    return angles, frames["leg_origin"][0], frames["leg"][0]


def test_compiled_frame_kinematics_equal_the_reference_formulas(offline):
    """Per frame, the compiled kinematics give what segment_frames + raw_driver_angles and
    loaded_body give (1e-12), on every other frame of the trial (every frame for the loaded body)
    and with markers taken away (M2 missing: the toes frame falls back to M1; a rearfoot marker
    missing: no drivers)."""
    from legfoot_ros.core.kernels.streaming import loaded_region
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS

    result = offline[0]
    sp = LegProcessor(result.calibration, rate_hz=result.rate_hz, stage="none")
    n = len(result.time_s)
    full = np.full((n, 13, 3), np.nan)
    for m, p in result.markers.positions.items():
        full[:, PROTOCOL_MARKERS.index(m)] = p
    no_m2 = full.copy()
    no_m2[:, PROTOCOL_MARKERS.index("M2")] = np.nan
    no_m9 = full[:5].copy()
    no_m9[:, PROTOCOL_MARKERS.index("M9")] = np.nan
    checked = 0
    for frames in (full[::2], no_m2[::2], no_m9):  # every other frame of the trial, each a new pose
        for k in range(len(frames)):
            got = sp._drivers_of(frames[k])
            want = _reference_drivers(result.calibration, sp.model, "right", frames[k])
            assert (got is None) == (want is None)
            if want is None:
                continue
            np.testing.assert_allclose(got[:7], want[0], rtol=0, atol=1e-12)
            np.testing.assert_allclose(got[7:10], want[1], rtol=0, atol=1e-12)
            np.testing.assert_allclose(got[10:].reshape(3, 3), want[2], rtol=0, atol=1e-12)
            checked += 1
    assert checked == 2 * len(full[::2])
    load = result.load
    cop = np.where(load.contact[:, None], load.cop_m, np.nan)
    want = _reference_loaded_body(cop, full)
    assert [("", "rearfoot", "midfoot", "toes")[loaded_region(cop[k], full[k])] for k in range(n)] == want
    assert {"rearfoot", "midfoot", "toes"} <= set(want)


def _reference_loaded_body(cop: np.ndarray, p: np.ndarray) -> list[str]:
    """MODEL-NOTES item 8 in numpy: the COP's coordinate along the horizontal heel M9 -> M2 axis
    (the MTP centre without M2) against the midtarsal (M5+M6)/2 and MTP (M3+M4)/2 centres."""
    heel, mtp = p[:, 8, :2], 0.5 * (p[:, 2, :2] + p[:, 3, :2])
    mid, toe = 0.5 * (p[:, 4, :2] + p[:, 5, :2]), p[:, 1, :2]
    toe = np.where(np.all(np.isfinite(toe), axis=1)[:, None], toe, mtp)
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = (toe - heel) / np.linalg.norm(toe - heel, axis=1)[:, None]
        s = np.einsum("ij,ij->i", cop[:, :2] - heel, axis)
        s_mt = np.einsum("ij,ij->i", mid - heel, axis)
        s_mtp = np.einsum("ij,ij->i", mtp - heel, axis)
    known = np.isfinite(s) & np.isfinite(s_mt) & np.isfinite(s_mtp)
    return [("" if not k else "rearfoot" if a < b else "midfoot" if a < c else "toes")
            for k, a, b, c in zip(known, s, s_mt, s_mtp)]


def test_compiled_contact_rules_equal_numpy_formulas(offline):
    """The planted rule (``contact.planted_frame``) and the COP-outside-the-foot rule
    (``forceplates.cop_outside_frame``) equal their numpy formulas written here, on every frame of
    the trial's markers with speeds between neighbouring frames and the floor as a running
    minimum, and on COPs placed around the foot."""
    from legfoot_ros.core.contact import GROUND_SPEED_M_S, PLANTED_HEIGHT_M, planted_frame
    from legfoot_ros.core.forceplates import cop_outside_frame
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS

    result = offline[0]
    n = len(result.time_s)
    full = np.full((n, 13, 3), np.nan)
    for m, p in result.markers.positions.items():
        full[:, PROTOCOL_MARKERS.index(m)] = p
    sole = [PROTOCOL_MARKERS.index(m) for m in ("M9", "M3", "M4")]
    floor = np.full(3, np.inf)
    count = 0
    for k in range(1, n - 1):
        z = full[k, sole, 2]
        floor = np.fmin(floor, np.where(np.isfinite(z), z, np.inf))
        v = (full[k + 1, sole, :2] - full[k - 1, sole, :2]) * (result.rate_hz / 2)
        speed = np.hypot(v[:, 0], v[:, 1])
        want = bool(np.any((z <= floor + PLANTED_HEIGHT_M) & (speed <= GROUND_SPEED_M_S)))
        assert planted_frame(z, speed, floor, GROUND_SPEED_M_S, PLANTED_HEIGHT_M) == want
        count += want
    assert 0.2 * n < count < 0.8 * n
    rng = np.random.default_rng(3)
    outside = 0
    for k in rng.integers(0, n, 200):
        p = full[k]
        heel, toe = p[8, :2], p[1, :2]
        u = (toe - heel) / np.linalg.norm(toe - heel)
        along, across = rng.uniform(-0.1, np.linalg.norm(toe - heel) + 0.1), rng.uniform(-0.12, 0.12)
        cop = np.array([*(heel + along * u + across * np.array([-u[1], u[0]])), 0.0])
        want = along < -0.03 or along > np.linalg.norm(toe - heel) + 0.05 or abs(across) > 0.08
        assert cop_outside_frame(cop, p) == want
        outside += want
    assert 20 < outside < 180


def test_causal_stream_differs_by_a_measured_amount(offline):
    """The causal stream (no look-ahead): as it was (``compensate_delay=False``: each output dated
    1 frame back, its markers 53 ms and its plates 19 ms older than that) its moments differ by
    5-20 % RMS of the peaks over the stance (measured: talocrural 11.4 %); with its plates held
    back to the markers' group delay and its outputs dated by it (9 frames, 60 ms at 150 Hz) the
    talocrural and midtarsal moments are within 1.5 % (measured 0.67, 0.84 %), every DOF within
    8 % (the small MTP moment: 5.0 %)."""
    result = offline[0]
    sp, frames = _stream(offline, "causal", 0)
    rel, count = _rms_over_peak(result, frames)
    assert count > 80 and sp.lag_frames == 9
    got = dict(zip(DOF_NAMES, rel))
    assert got["talocrural_flexion"] < 0.015 and got["midtarsal_flexion"] < 0.015 and np.all(rel < 0.08), got
    _, legs, plates, pl = offline
    before = LegProcessor(result.calibration, rate_hz=result.rate_hz, stage="causal", n_plates=len(plates),
                          plate_outlines=[p.corners_m for p in plates], compensate_delay=False)
    assert before.lag_frames == 1
    frames = {f.frame: f for f in before.run_trial(result.time_s, legs["right"], legs["left"], pl)}
    rel, count = _rms_over_peak(result, frames)
    assert count > 80 and np.all(rel < 0.25) and rel[DOF_NAMES.index("talocrural_flexion")] > 0.05


def test_settings_are_validated(offline):
    """An unknown stage, a non-positive rate, a negative plate count and plates of the wrong
    shape are refused with the setting named."""
    cal = offline[0].calibration
    with pytest.raises(LegConfigError, match="stage"):
        LegProcessor(cal, rate_hz=100.0, stage="psychic")
    with pytest.raises(LegConfigError, match="rate_hz"):
        LegProcessor(cal, rate_hz=0.0)
    with pytest.raises(LegConfigError, match="n_plates"):
        LegProcessor(cal, rate_hz=100.0, n_plates=-1)
    sp = LegProcessor(cal, rate_hz=100.0, stage="none", n_plates=2)
    with pytest.raises(LegConfigError, match="plates"):
        sp.push(0.0, np.zeros((13, 3)), None, np.zeros((3, 9)))


def test_stance_off_the_plates_gives_no_kinetics(offline):
    """A foot on the ground but off the force plates has an unmeasured load: the stream gives no
    kinetics for it ('unmeasured contact'), as the whole trial does: at least 90 % of the frames
    the whole trial flags so are withheld by the stream."""
    result = offline[0]
    _, frames = _stream(offline, "fixed_lag", 10)
    flagged = [k for k in frames if result.quality[k] & QUALITY_UNMEASURED_CONTACT]
    assert len(flagged) > 50
    withheld = [k for k in flagged if frames[k].result is None and frames[k].quality & QUALITY_UNMEASURED_CONTACT]
    assert len(withheld) >= 0.9 * len(flagged)


@pytest.mark.parametrize("stage", ["zero_phase", "causal"])
def test_a_plate_dropout_under_the_foot_gives_no_kinetics(offline, stage):
    """The plate under the stance foot loses its signal for 10 frames (NaN force, COP and free
    moment): those frames have an unknown load, so they get no kinetics (``plate_force_unknown``)
    instead of being solved as if the foot carried nothing; frames away from the dropout keep theirs."""
    from legfoot_ros.core.leg import QUALITY_LOAD_UNKNOWN

    result, legs, plates, pl = offline
    loaded = np.flatnonzero(result.valid & result.load.contact)
    mid = int(loaded[len(loaded) // 2])
    ip = int(result.load.plate_index[mid])
    cut = pl.copy()
    cut[mid:mid + 10, ip] = np.nan
    sp = LegProcessor(result.calibration, rate_hz=result.rate_hz, stage=stage, n_plates=len(plates),
                      plate_outlines=[p.corners_m for p in plates])
    frames = sp.run_trial(result.time_s, legs["right"], legs["left"], cut)
    for k in range(mid, mid + 10):
        assert frames[k].result is None and frames[k].quality & QUALITY_LOAD_UNKNOWN, k
    assert frames[mid - 15].result is not None and frames[mid + 25].result is not None
    assert any(w.code == "plate_force_unknown" for w in sp.warnings())


TRIALS = [  # (trial, side, marker map, static trial): each shared lab's files and protocol
    pytest.param(CHIBA03, "right", "chiba_msfoot", None, id="chiba-a03"),
    pytest.param(CHIBA04, "right", "chiba_msfoot", None, id="chiba-a04"),
    pytest.param(CHIBA16, "left", "chiba_msfoot", None, id="chiba-a16"),
    pytest.param(REHAZENTER / "2014001_C1_01.c3d", "right", "rehazenter_2014001", REHAZENTER / "2014001_ST.c3d",
                 id="rehazenter"),
    pytest.param(OPENSIM / "subject01_walk1.trc", "right", "opensim_gait2354", OPENSIM / "subject01_static.trc",
                 id="opensim"),
]


@needs(CHIBA04, CHIBA16, REHAZENTER, OPENSIM)
@pytest.mark.parametrize("path,side,markers,static_path", TRIALS)
def test_a_long_lag_stream_gives_the_whole_trial_moments_on_every_shared_trial(path, side, markers, static_path):
    """What ``legfoot replay`` with a lag longer than a stance runs per frame (the leg processor fed
    the raw mapped markers of both legs and every plate box-averaged to the frames), on each
    lab's trial and protocol (C3D and TRC, left and right, calibrated from the trial or from a
    static trial): every DOF's moment within 0.1 % RMS of its whole-trial peak over the plate
    stance, and the same frames carry kinetics (within 2 %). That the node processes publish what
    this processor computes: the transport test (test_nodes_graph)."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.pipeline import leg_inputs, process_trial

    trial, mmap = read_trial(path), load_marker_map(markers)
    static = None if static_path is None else read_trial(static_path)
    subject = {"mass_kg": 72.6, "height_m": 1.80, **trial.subject}  # opensim's TRC has none: its model's
    result = process_trial(trial, mmap, side, mass_kg=subject["mass_kg"], height_m=subject["height_m"], static=static)
    inp = leg_inputs(trial, mmap, side, static=static)
    sp = LegProcessor(result.calibration, rate_hz=result.rate_hz, stage="fixed_lag", lag_frames=90,
                      n_plates=len(inp.plate_data), plate_outlines=[p.corners_m for p in inp.plate_data])
    frames = push_trial(sp, result.time_s, inp.own_m, inp.other_m, inp.plates)
    assert sorted(frames) == list(range(len(result.time_s)))
    rel, count = _rms_over_peak(result, frames)
    assert count > 50
    assert np.all(rel < 1e-3), dict(zip(DOF_NAMES, rel))
    ours = {k for k, f in frames.items() if f.result is not None}
    theirs = {k for k in frames if result.valid[k]}
    assert len(ours ^ theirs) <= 0.02 * len(theirs), sorted(ours ^ theirs)


def test_a_foot_standing_on_two_plates_gets_their_sum(offline):
    """The processor's plate rule for one foot over two plates (the heel on A, the forefoot on B,
    standing still in its calibration pose): both plates are its own, its load is their sum
    (force added, COP weighted by the vertical forces, the free moment what keeps the moment
    about the lab origin: computed here from the two wrenches), the plate index the one with
    more vertical force, two plates summed, in contact, the COP on the foot."""
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS

    result = offline[0]
    cal = result.calibration
    pose = np.array([cal.reference_markers_m.get(m, [np.nan] * 3) for m in PROTOCOL_MARKERS], dtype=float)
    heel, mtp = pose[8], 0.5 * (pose[2] + pose[3])
    ca, cb = np.array([heel[0], heel[1], 0.0]), np.array([mtp[0], mtp[1], 0.0])
    fa, fb = np.array([10.0, 0.0, 400.0]), np.array([-4.0, 3.0, 250.0])
    ta = np.array([0.0, 0.0, 0.5])
    split = 0.5 * (ca[0] + cb[0])  # the plates' common edge between heel and forefoot (x)

    def outline(x0, x1):
        return np.array([[x0, ca[1] - 0.3, 0.0], [x1, ca[1] - 0.3, 0.0], [x1, ca[1] + 0.3, 0.0],
                         [x0, ca[1] + 0.3, 0.0]])

    lo, hi = sorted((ca[0], cb[0]))
    heel_first = ca[0] < cb[0]
    outlines = [outline(lo - 0.3, split) if heel_first else outline(split, hi + 0.3),
                outline(split, hi + 0.3) if heel_first else outline(lo - 0.3, split)]
    plates = np.array([np.r_[fa, ca, ta], np.r_[fb, cb, np.zeros(3)]])
    sp = LegProcessor(cal, rate_hz=100.0, stage="none", n_plates=2, plate_outlines=outlines)
    frames = [f for k in range(40) for f in sp.push_all(k / 100.0, pose, None, plates)] + sp.flush()
    force = fa + fb
    cop = (fa[2] * ca + fb[2] * cb) / (fa[2] + fb[2])
    free = np.cross(ca, fa) + ta + np.cross(cb, fb) - np.cross(cop, force)
    for f in frames[3:-3]:
        assert f.plates_summed == 2 and f.plate_index == 0 and f.contact and f.loaded_body
        np.testing.assert_allclose(f.foot_load[0:3], force, rtol=0, atol=1e-9)
        np.testing.assert_allclose(f.foot_load[3:6], cop, rtol=0, atol=1e-12)
        np.testing.assert_allclose(f.foot_load[6:9], free, rtol=0, atol=1e-9)
