"""The rosbag2 recording of ``legfoot process`` (``outputs.process_recording``) holds the
ProcessResult: written topic by topic with the batched writers, it reads back (rosbags) to the
result's own arrays, message for message."""

from __future__ import annotations

import json

import numpy as np
import pytest

from legfoot_ros.files.marker_maps import load_marker_map
from legfoot_ros.outputs.process_recording import segment_poses, write_process_recording
from legfoot_ros.files.trials import read_trial
from legfoot_ros.recordings.recording import (CLOUD_POINT_DTYPE, DIAGNOSTICS_TOPIC, FORCEPLATES_TOPIC,
                                            JOINT_STATES_TOPIC, MARKER_LABELS_TOPIC, MARKERS_FILTERED_TOPIC,
                                            MARKERS_TOPIC, PLATE_POINT_DTYPE, REACTION_POINT_DTYPE, REACTIONS_TOPIC,
                                            SEGMENTS_TOPIC, SUMMARY_TOPIC, read_recording, read_recording_reactions,
                                            read_recording_trial, recording_summary)
from legfoot_ros.core.conventions import DOF_NAMES
from legfoot_ros.core.model import SLOTS
from legfoot_ros.core.protocol import PROTOCOL_MARKERS
from legfoot_ros.core.pipeline import process_trial
from support import DATA

CHIBA03 = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"

pytestmark = pytest.mark.skipif(not CHIBA03.is_file(), reason=f"shared data not found at {DATA}")


@pytest.fixture(scope="module")
def processed(tmp_path_factory):
    trial = read_trial(CHIBA03)
    result = process_trial(trial, load_marker_map("chiba_msfoot"), "right", mass_kg=trial.subject["mass_kg"],
                           height_m=trial.subject["height_m"])
    path = tmp_path_factory.mktemp("process") / "recording"
    counts = write_process_recording(result, trial, path)
    return result, trial, path, counts


def _ns(t: np.ndarray) -> list[int]:
    return [int(round(float(x) * 1e9)) for x in t]


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def test_recording_reads_back_to_the_process_result(processed):
    """Every topic's messages equal the result's arrays: marker clouds (float32, NaN kept) raw and
    filtered per frame, joint states, the reactions cloud and segment poses at the frames with
    kinetics, diagnostics per frame, the plate cloud per plate sample (every plate's force, COP,
    NaN where unloaded, and free moment, as the trial has them; no per-plate topics: the graph's
    layout), the labels and the summary; header stamp = log time = the sample's time in ns."""
    result, trial, path, counts = processed
    rec = read_recording(path)
    assert {t: len(v) for t, v in rec.items()} == counts
    for topic, msgs in rec.items():
        assert all(t == _stamp(m) for t, m in msgs if hasattr(m, "header")), topic
    n = len(result.time_s)
    stamps = _ns(result.time_s)
    valid = np.asarray(result.valid, dtype=bool)
    vstamps = [s for s, ok in zip(stamps, valid) if ok]
    labels = list(PROTOCOL_MARKERS)
    assert json.loads(rec[MARKER_LABELS_TOPIC][0][1].data)["labels"] == labels
    nan = np.full((n, 3), np.nan)
    for topic, source in ((MARKERS_TOPIC, result.markers.raw), (MARKERS_FILTERED_TOPIC, result.markers.positions)):
        want = np.stack([source.get(m, nan) for m in labels], 1).astype(np.float32)
        assert [t for t, _ in rec[topic]] == stamps
        pts = np.stack([np.frombuffer(m.data.tobytes(), dtype=CLOUD_POINT_DTYPE) for _, m in rec[topic]])
        np.testing.assert_array_equal(np.stack([pts["x"], pts["y"], pts["z"]], -1), want)
    js = rec[JOINT_STATES_TOPIC]
    assert [t for t, _ in js] == vstamps and all(list(m.name) == list(DOF_NAMES) for _, m in js)
    np.testing.assert_array_equal(np.stack([m.position for _, m in js]), result.drivers.angles[valid])
    np.testing.assert_array_equal(np.stack([m.velocity for _, m in js]), result.drivers.angular_velocity[valid])
    effort = np.stack([m.effort for _, m in js])
    np.testing.assert_array_equal(effort, -result.kinetics.joint_moments[valid])
    # the ROS convention: effort is the generalized force of position, so effort x velocity is the
    # joint's power (results.csv <dof>_power_w, generation +), for every DOF
    velocity = np.stack([m.velocity for _, m in js])
    np.testing.assert_allclose(effort * velocity, result.joint_power_w[valid], rtol=1e-12, atol=1e-9)

    # the reactions cloud per frame with kinetics, point j = joint j of mtp, midtarsal, talocalcaneal,
    # talocrural, knee: its centre (the model points P2, P4, P7, P8, P9 of docs/model.md in the
    # solved configuration), the force of the proximal on the distal body, the moment (the knee's only)
    kin = result.kinetics
    assert not [t for t in rec if t.startswith("/legfoot/reaction/")]  # no per-joint topics: the graph's layout
    clouds = rec[REACTIONS_TOPIC]
    assert [t for t, _ in clouds] == vstamps
    assert all((m.width, m.point_step, m.header.frame_id) == (5, 80, "lab") for _, m in clouds)
    points = np.stack([np.frombuffer(m.data.tobytes(), dtype=REACTION_POINT_DTYPE) for _, m in clouds])
    assert (points["joint"] == np.arange(5)).all()
    q = kin.q[valid].reshape(int(valid.sum()), -1, 3)
    for j, point in enumerate(("P2", "P4", "P7", "P8", "P9")):
        got = points[:, j]
        np.testing.assert_array_equal(np.stack([got["x"], got["y"], got["z"]], -1), q[:, SLOTS.index(point)])
        force = np.stack([got["force_x"], got["force_y"], got["force_z"]], -1)
        moment = np.stack([got["moment_x"], got["moment_y"], got["moment_z"]], -1)
        np.testing.assert_array_equal(force, kin.reaction_forces[valid, j] if j < 4 else kin.knee_force[valid])
        np.testing.assert_array_equal(moment, 0.0 if j < 4 else kin.knee_moment[valid])
    back = read_recording_reactions(path)
    assert back.layout == "cloud" and back.stamps_ns.tolist() == vstamps
    np.testing.assert_array_equal(back.forces_n[:, :4], kin.reaction_forces[valid])
    np.testing.assert_array_equal(back.moments_nm[:, 4], kin.knee_moment[valid])
    origins, quats = segment_poses(result)
    poses = rec[SEGMENTS_TOPIC]
    assert [t for t, _ in poses] == vstamps
    np.testing.assert_array_equal(
        np.array([[[p.position.x, p.position.y, p.position.z] for p in msg.poses] for _, msg in poses]), origins[valid])
    np.testing.assert_array_equal(np.array([[[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]
                                             for p in msg.poses] for _, msg in poses]), quats[valid])
    diag = rec[DIAGNOSTICS_TOPIC]
    assert [t for t, _ in diag] == stamps
    loaded_body = result.loaded_body
    for k, (_, msg) in enumerate(diag):
        (st,) = msg.status
        assert (st.level, st.message) == ((0, "ok") if valid[k] else (1, "no kinetics"))
        assert {kv.key: kv.value for kv in st.values} == {
            "quality": str(int(result.quality[k])), "constraint_residual": f"{kin.residual[k]:.3e}",
            "loaded_body": loaded_body[k]}
    assert not [t for t in rec if t.startswith("/legfoot/forceplate") and t != FORCEPLATES_TOPIC]
    clouds = rec[FORCEPLATES_TOPIC]
    assert all(np.array_equal(pl.time_s, trial.plates[0].time_s) for pl in trial.plates)  # one analog rate
    assert [t for t, _ in clouds] == _ns(trial.plates[0].time_s)
    points = np.stack([np.frombuffer(m.data.tobytes(), dtype=PLATE_POINT_DTYPE) for _, m in clouds])
    assert points.shape == (len(clouds), len(trial.plates)) and (points["plate"] == np.arange(1, 5)).all()
    for k, plate in enumerate(trial.plates):
        got = points[:, k]
        np.testing.assert_array_equal(np.stack([got["force_x"], got["force_y"], got["force_z"]], -1), plate.force_n)
        np.testing.assert_array_equal(np.stack([got["x"], got["y"], got["z"]], -1), plate.cop_m)
        np.testing.assert_array_equal(np.stack([got["free_moment_x"], got["free_moment_y"], got["free_moment_z"]], -1),
                                      plate.free_moment_nm)
    cops = np.stack([pl.cop_m for pl in trial.plates])
    assert np.isnan(cops).any() and np.isfinite(cops).any()                   # unloaded and loaded samples
    summary = json.loads(rec[SUMMARY_TOPIC][0][1].data)
    assert summary == {"source": result.source, "side": result.side, "frames": n,
                       "frames_with_kinetics": int(valid.sum())}


def test_recording_summary_and_size(processed):
    """recording_summary counts the messages; the zstd-chunked file is a fraction of the raw
    messages' size (about 0.67 MB for chiba a03, 8,120 messages)."""
    result, trial, path, counts = processed
    s = recording_summary(path)
    plates = len(trial.plates[0].time_s)                     # one plate cloud per plate sample
    frames, solved = len(result.time_s), int(result.valid.sum())
    # per frame markers raw and filtered, diagnostics; per solved frame joint states, reactions, segments
    assert s["message_count"] == sum(counts.values()) == plates + 3 * frames + 3 * solved + 2
    assert s["reaction_layout"] == "cloud" and s["plate_layout"] == "cloud"
    assert {t: v["count"] for t, v in s["topics"].items()} == counts
    size = sum(p.stat().st_size for p in path.iterdir())
    assert size < 2_000_000, size


def test_the_recording_reads_back_as_the_trial(processed):
    """``read_recording_trial`` of a process recording (what ``legfoot process`` and ``replay``
    read from a bag) gives back the trial's plates from the plate cloud: the same samples and
    times, force, COP and free moment; rate 1500 Hz."""
    result, trial, path, _ = processed
    again = read_recording_trial(path)
    assert len(again.plates) == len(trial.plates) == 4
    t0 = result.time_s[0]
    for a, b in zip(again.plates, trial.plates):
        assert a.rate_hz == pytest.approx(b.rate_hz) == pytest.approx(1500.0)
        np.testing.assert_allclose(a.time_s, b.time_s - t0, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(a.force_n, b.force_n)
        np.testing.assert_array_equal(a.cop_m, b.cop_m)
        np.testing.assert_array_equal(a.free_moment_nm, b.free_moment_nm)
