"""legfoot_ros.recordings.recording: rosbag2 (MCAP) recordings of standard ROS 2 Jazzy messages.

A 50-frame recording holding every message type is written once (module fixture) and read back
three ways: rosbags' Reader with the Jazzy type store, the plain ``mcap`` library, and the
module's own ``read_recording``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

from legfoot_ros.recordings import recording as rec
from legfoot_ros.recordings.recording import (
    CLOUD_POINT_DTYPE, DIAGNOSTICS_TOPIC, FORCEPLATES_FILTERED_TOPIC, FORCEPLATES_TOPIC, JOINT_STATES_TOPIC,
    MARKER_LABELS_TOPIC, MARKERS_FILTERED_TOPIC, MARKERS_TOPIC, PLATE_POINT_DTYPE, REACTION_JOINTS,
    REACTION_POINT_DTYPE, REACTIONS_TOPIC, SEGMENT_BODIES, SEGMENTS_TOPIC, SUMMARY_TOPIC, RecordedPlate, RecordingError,
    RecordingExistsError, RecordingWriter, forceplate_topic, reaction_topic, read_recording, read_recording_plates,
    read_recording_reactions, read_recording_trial, recording_summary,
    rotation_to_quaternion,
)

STORE = get_typestore(Stores.ROS2_JAZZY)
FRAMES = 50
T0 = 1_700_000_000_123_456_789          # ns
DT = 10_000_000                         # 100 Hz
LABELS = ["RKNE", "RLMAL", "RHEE", "RMT1", "RMT5", "RTOE"]
DOF = ["mtp_flexion", "midtarsal_flexion", "midtarsal_abduction", "midfoot_rotation",
       "talocrural_flexion", "talocalcaneal_inversion", "leg_rotation"]
PLATES = (1, 2)
PLATE_KINDS = ("wrench", "wrench_filtered", "cop")


# ---------------------------------------------------------------------------------------- helpers

def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions (..., 4) x, y, z, w (the textbook formula)."""
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def axis_angle_quat(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = np.asarray(angle, dtype=float)[..., None] / 2
    return np.concatenate([axis * np.sin(half), np.cos(half)], axis=-1)


class Expected:
    """The known values written at frame i (deterministic)."""

    def __init__(self) -> None:
        rng = np.random.default_rng(7)
        self.stamps = T0 + DT * np.arange(FRAMES)
        self.markers = rng.normal(0.0, 0.4, (FRAMES, len(LABELS), 3)) + [0.0, 0.0, 0.5]
        self.markers[10:20, 2] = np.nan                  # RHEE occluded
        self.markers[45:, 5] = np.nan                    # RTOE occluded
        self.filtered = self.markers * 0.5 + 0.01
        self.force = rng.normal(0.0, 300.0, (FRAMES, len(PLATES), 2, 3))   # raw, filtered
        self.torque = rng.normal(0.0, 5.0, (FRAMES, len(PLATES), 2, 3))
        self.cop = rng.normal(0.0, 0.2, (FRAMES, len(PLATES), 3))
        # the plate clouds (raw, filtered): per frame and plate force N, COP m, free moment N·m;
        # plate 2 unloaded (COP NaN) for 15 frames, plate 1's signal unknown (all NaN) for 3
        self.plates = rng.normal(0.0, 200.0, (2, FRAMES, len(PLATES), 9))
        self.plates[:, :, :, 3:6] = rng.normal(0.0, 0.3, (2, FRAMES, len(PLATES), 3))
        self.plates[:, 20:35, 1, 3:6] = np.nan
        self.plates[0, 40:43, 0, :] = np.nan
        self.plates[1, 5, 0, 2] = -0.0
        self.angle = rng.normal(0.0, 0.3, (FRAMES, 7))
        self.velocity = rng.normal(0.0, 3.0, (FRAMES, 7))
        self.effort = rng.normal(0.0, 50.0, (FRAMES, 7))
        self.reaction_f = rng.normal(0.0, 400.0, (FRAMES, len(REACTION_JOINTS), 3))
        self.reaction_m = rng.normal(0.0, 20.0, (FRAMES, len(REACTION_JOINTS), 3))
        self.seg_pos = rng.normal(0.0, 0.3, (FRAMES, 6, 3))
        q = rng.normal(size=(FRAMES, 6, 4))
        q /= np.linalg.norm(q, axis=-1, keepdims=True)
        self.seg_quat = rotation_to_quaternion(quat_to_matrix(q))
        self.summary = json.dumps({"frames": FRAMES, "peak_moment_nm": 123.5})
        # the reactions clouds: per frame and joint centre m, force N, moment N·m (NaN kept, -0.0 too)
        self.reactions = rng.normal(0.0, 300.0, (FRAMES, len(REACTION_JOINTS), 9))
        self.reactions[:, :, 0:3] = rng.normal(0.0, 0.4, (FRAMES, len(REACTION_JOINTS), 3))
        self.reactions[:, :4, 6:9] = 0.0
        self.reactions[7, 2, 3:6] = np.nan
        self.reactions[8, 4, 8] = -0.0

    def diagnostics(self, i: int) -> list[dict]:
        return [{"name": "legfoot: solver", "level": i % 3, "message": f"frame {i}",
                 "hardware_id": "qualisys", "values": {"frame": str(i), "residual": f"{1e-9 * i:.3e}"}},
                {"name": "legfoot: markers", "level": 0, "message": "ok", "hardware_id": "", "values": {}}]


EXPECTED_TYPES = {
    MARKER_LABELS_TOPIC: "std_msgs/msg/String", MARKERS_TOPIC: "sensor_msgs/msg/PointCloud2",
    MARKERS_FILTERED_TOPIC: "sensor_msgs/msg/PointCloud2", JOINT_STATES_TOPIC: "sensor_msgs/msg/JointState",
    SEGMENTS_TOPIC: "geometry_msgs/msg/PoseArray", DIAGNOSTICS_TOPIC: "diagnostic_msgs/msg/DiagnosticArray",
    SUMMARY_TOPIC: "std_msgs/msg/String", FORCEPLATES_TOPIC: "sensor_msgs/msg/PointCloud2",
    FORCEPLATES_FILTERED_TOPIC: "sensor_msgs/msg/PointCloud2", REACTIONS_TOPIC: "sensor_msgs/msg/PointCloud2",
    **{forceplate_topic(n, k): "geometry_msgs/msg/PointStamped" if k == "cop" else "geometry_msgs/msg/WrenchStamped"
       for n in PLATES for k in PLATE_KINDS},
    **{reaction_topic(j): "geometry_msgs/msg/WrenchStamped" for j in REACTION_JOINTS},
}
EXPECTED_COUNTS = {t: 1 if t in (MARKER_LABELS_TOPIC, SUMMARY_TOPIC) else FRAMES for t in EXPECTED_TYPES}


def write_full_recording(path: Path, e: Expected) -> dict[str, int]:
    with RecordingWriter(path) as w:
        assert w.write_marker_labels(LABELS, stamp_ns=int(e.stamps[0]))
        for i, t in enumerate(e.stamps.tolist()):
            w.write_markers(e.markers[i], stamp_ns=t)
            w.write_markers(e.filtered[i], stamp_ns=t, topic=MARKERS_FILTERED_TOPIC)
            w.write_plates(e.plates[0, i], stamp_ns=t)
            w.write_plates(e.plates[1, i], stamp_ns=t, topic=FORCEPLATES_FILTERED_TOPIC, frame_id="lab")
            for p, n in enumerate(PLATES):
                for f, kind in enumerate(("wrench", "wrench_filtered")):
                    w.write_wrench(forceplate_topic(n, kind), stamp_ns=t, frame_id="lab",
                                   force_n=e.force[i, p, f], torque_nm=e.torque[i, p, f])
                w.write_point(forceplate_topic(n, "cop"), stamp_ns=t, frame_id="lab", point_m=e.cop[i, p])
            w.write_joint_state(stamp_ns=t, names=DOF, position=e.angle[i], velocity=e.velocity[i],
                                effort=e.effort[i])
            for j, joint in enumerate(REACTION_JOINTS):
                w.write_wrench(reaction_topic(joint), stamp_ns=t, frame_id="lab",
                               force_n=e.reaction_f[i, j], torque_nm=e.reaction_m[i, j])
            w.write_reactions(e.reactions[i], stamp_ns=t)
            w.write_poses(stamp_ns=t, frame_id="lab", positions_m=e.seg_pos[i], quaternions_xyzw=e.seg_quat[i])
            w.write_diagnostics(stamp_ns=t, statuses=e.diagnostics(i))
        w.write_string(SUMMARY_TOPIC, stamp_ns=int(e.stamps[-1]), text=e.summary)
        assert w.topics == EXPECTED_TYPES
        return w.counts


def stamp_ns(header) -> int:
    return header.stamp.sec * 10**9 + header.stamp.nanosec


def check_messages(messages: dict[str, list[tuple[int, object]]], e: Expected) -> None:
    """Every message equals what was written (float32 precision for clouds, exact otherwise)."""
    assert set(messages) == set(EXPECTED_TYPES)
    assert {t: len(v) for t, v in messages.items()} == EXPECTED_COUNTS
    (t_lab, lab), = messages[MARKER_LABELS_TOPIC]
    assert t_lab == e.stamps[0]
    assert json.loads(lab.data) == {"labels": LABELS, "frame_id": "lab"}
    (t_sum, summ), = messages[SUMMARY_TOPIC]
    assert t_sum == e.stamps[-1] and summ.data == e.summary
    for i, t in enumerate(e.stamps.tolist()):
        for topic, want in ((MARKERS_TOPIC, e.markers[i]), (MARKERS_FILTERED_TOPIC, e.filtered[i])):
            ts, m = messages[topic][i]
            assert ts == t and stamp_ns(m.header) == t and m.header.frame_id == "lab"
            assert (m.height, m.width, m.is_dense, m.is_bigendian) == (1, len(LABELS), False, False)
            assert (m.point_step, m.row_step) == (16, 16 * len(LABELS))
            assert [(f.name, f.offset, f.datatype, f.count) for f in m.fields] == [
                ("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("label_index", 12, 6, 1)]
            pts = np.frombuffer(m.data.tobytes(), dtype=CLOUD_POINT_DTYPE)
            got = np.stack([pts["x"], pts["y"], pts["z"]], axis=-1)
            assert got.dtype == np.float32
            np.testing.assert_array_equal(got, want.astype(np.float32))     # NaN == NaN here
            np.testing.assert_array_equal(pts["label_index"], np.arange(len(LABELS)))
        for topic, want in ((FORCEPLATES_TOPIC, e.plates[0, i]), (FORCEPLATES_FILTERED_TOPIC, e.plates[1, i])):
            ts, m = messages[topic][i]
            assert ts == t and stamp_ns(m.header) == t and m.header.frame_id == "lab"
            assert (m.height, m.width, m.is_dense, m.is_bigendian) == (1, len(PLATES), False, False)
            assert (m.point_step, m.row_step) == (80, 80 * len(PLATES))
            assert [(f.name, f.offset, f.datatype, f.count) for f in m.fields] == [
                *((name, 8 * k, 8, 1) for k, name in enumerate(("force_x", "force_y", "force_z", "x", "y", "z",
                                                                "free_moment_x", "free_moment_y", "free_moment_z"))),
                ("plate", 72, 6, 1)]
            raw = m.data.tobytes()
            pts = np.frombuffer(raw, dtype=PLATE_POINT_DTYPE)
            got = np.stack([pts[name] for name in PLATE_POINT_DTYPE.names[:9]], axis=-1)
            assert got.tobytes() == want.tobytes()                          # bit for bit: NaN, -0.0
            assert pts["plate"].tolist() == list(PLATES)
            assert all(raw[80 * k + 76:80 * k + 80] == bytes(4) for k in range(len(PLATES)))
        for p, n in enumerate(PLATES):
            for f, kind in enumerate(("wrench", "wrench_filtered")):
                ts, m = messages[forceplate_topic(n, kind)][i]
                assert ts == t and stamp_ns(m.header) == t and m.header.frame_id == "lab"
                w = m.wrench
                assert [w.force.x, w.force.y, w.force.z] == e.force[i, p, f].tolist()
                assert [w.torque.x, w.torque.y, w.torque.z] == e.torque[i, p, f].tolist()
            ts, m = messages[forceplate_topic(n, "cop")][i]
            assert ts == t and stamp_ns(m.header) == t
            assert [m.point.x, m.point.y, m.point.z] == e.cop[i, p].tolist()
        ts, m = messages[JOINT_STATES_TOPIC][i]
        assert ts == t and stamp_ns(m.header) == t and list(m.name) == DOF
        assert m.position.tolist() == e.angle[i].tolist()
        assert m.velocity.tolist() == e.velocity[i].tolist()
        assert m.effort.tolist() == e.effort[i].tolist()
        for j, joint in enumerate(REACTION_JOINTS):
            ts, m = messages[reaction_topic(joint)][i]
            assert ts == t
            w = m.wrench
            assert [w.force.x, w.force.y, w.force.z] == e.reaction_f[i, j].tolist()
            assert [w.torque.x, w.torque.y, w.torque.z] == e.reaction_m[i, j].tolist()
        ts, m = messages[REACTIONS_TOPIC][i]
        assert ts == t and stamp_ns(m.header) == t and m.header.frame_id == "lab"
        assert (m.height, m.width, m.is_dense, m.is_bigendian) == (1, len(REACTION_JOINTS), False, False)
        assert (m.point_step, m.row_step) == (80, 80 * len(REACTION_JOINTS))
        assert [(f.name, f.offset, f.datatype, f.count) for f in m.fields] == [
            *((name, 8 * k, 8, 1) for k, name in enumerate(("x", "y", "z", "force_x", "force_y", "force_z",
                                                            "moment_x", "moment_y", "moment_z"))),
            ("joint", 72, 6, 1)]
        raw = m.data.tobytes()
        pts = np.frombuffer(raw, dtype=REACTION_POINT_DTYPE)
        got = np.stack([pts[name] for name in REACTION_POINT_DTYPE.names[:9]], axis=-1)
        assert got.tobytes() == e.reactions[i].tobytes()                    # bit for bit: NaN, -0.0
        assert pts["joint"].tolist() == list(range(len(REACTION_JOINTS)))
        assert all(raw[80 * k + 76:80 * k + 80] == bytes(4) for k in range(len(REACTION_JOINTS)))
        ts, m = messages[SEGMENTS_TOPIC][i]
        assert ts == t and stamp_ns(m.header) == t and len(m.poses) == len(SEGMENT_BODIES)
        assert [[p.position.x, p.position.y, p.position.z] for p in m.poses] == e.seg_pos[i].tolist()
        assert [[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]
                for p in m.poses] == e.seg_quat[i].tolist()
        ts, m = messages[DIAGNOSTICS_TOPIC][i]
        assert ts == t and stamp_ns(m.header) == t
        assert [{"name": s.name, "level": s.level, "message": s.message, "hardware_id": s.hardware_id,
                 "values": {kv.key: kv.value for kv in s.values}} for s in m.status] == e.diagnostics(i)


def write_full_recording_batched(path: Path, e: Expected) -> dict[str, int]:
    """The recording of :func:`write_full_recording`, each topic written as one batch."""
    with RecordingWriter(path) as w:
        assert w.write_marker_labels(LABELS, stamp_ns=int(e.stamps[0]))
        w.write_markers_batch(e.markers, stamps_ns=e.stamps)
        w.write_markers_batch(e.filtered, stamps_ns=e.stamps, topic=MARKERS_FILTERED_TOPIC)
        w.write_plates_batch(e.plates[0], stamps_ns=e.stamps)
        w.write_plates_batch(e.plates[1], stamps_ns=e.stamps, topic=FORCEPLATES_FILTERED_TOPIC, frame_id="lab")
        for p, n in enumerate(PLATES):
            for f, kind in enumerate(("wrench", "wrench_filtered")):
                w.write_wrenches(forceplate_topic(n, kind), stamps_ns=e.stamps, frame_id="lab",
                                 forces_n=e.force[:, p, f], torques_nm=e.torque[:, p, f])
            w.write_points(forceplate_topic(n, "cop"), stamps_ns=e.stamps, frame_id="lab", points_m=e.cop[:, p])
        w.write_joint_states(stamps_ns=e.stamps, names=DOF, position=e.angle, velocity=e.velocity, effort=e.effort)
        for j, joint in enumerate(REACTION_JOINTS):
            w.write_wrenches(reaction_topic(joint), stamps_ns=e.stamps, frame_id="lab",
                             forces_n=e.reaction_f[:, j], torques_nm=e.reaction_m[:, j])
        w.write_reactions_batch(e.reactions, stamps_ns=e.stamps, frame_id="lab")
        w.write_poses_batch(stamps_ns=e.stamps, frame_id="lab", positions_m=e.seg_pos, quaternions_xyzw=e.seg_quat)
        w.write_diagnostics_batch(stamps_ns=e.stamps, statuses=[e.diagnostics(i) for i in range(FRAMES)])
        w.write_string(SUMMARY_TOPIC, stamp_ns=int(e.stamps[-1]), text=e.summary)
        assert w.topics == EXPECTED_TYPES
        return w.counts


@pytest.fixture(scope="module", params=["single", "batched"])
def recorded(request, tmp_path_factory) -> tuple[Path, Expected, dict[str, int]]:
    """The full recording written message by message, or topic by topic with the batched writers."""
    path = tmp_path_factory.mktemp(f"rec_{request.param}") / "walk"
    e = Expected()
    write = write_full_recording if request.param == "single" else write_full_recording_batched
    counts = write(path, e)
    return path, e, counts


def mcap_file(path: Path) -> Path:
    files = sorted(path.glob("*.mcap"))
    assert len(files) == 1, files
    return files[0]


# ------------------------------------------------------------------------------------- round trip

def test_writer_counts_messages_per_topic(recorded):
    """The writer's ``counts`` give the messages written per topic, and ``topics`` their types."""
    _, _, counts = recorded
    assert counts == EXPECTED_COUNTS


def test_roundtrip_rosbags_reader(recorded):
    """rosbags' Reader + the Jazzy type store deserialize every message to the values written:
    cloud points to float32 precision (NaN kept), everything else exactly, header stamps and log
    times equal to stamp_ns."""
    path, e, _ = recorded
    messages: dict[str, list] = {}
    with Reader(path) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == EXPECTED_TYPES
        for conn, t, raw in reader.messages():
            messages.setdefault(conn.topic, []).append((t, STORE.deserialize_cdr(raw, conn.msgtype)))
    check_messages(messages, e)


def test_roundtrip_read_recording(recorded):
    """read_recording returns every message per topic, deserialized, equal to what was written."""
    path, e, _ = recorded
    check_messages(read_recording(path), e)
    only = read_recording(path, topics=[MARKER_LABELS_TOPIC, SUMMARY_TOPIC])
    assert set(only) == {MARKER_LABELS_TOPIC, SUMMARY_TOPIC}


def test_roundtrip_plain_mcap(recorded):
    """The plain mcap library reads the file: profile ros2, one channel per topic (cdr), schemas
    named by the standard ROS 2 types with ros2msg encoding, message counts per channel as
    written, and the CDR payloads decode to the values written."""
    path, e, _ = recorded
    with mcap_file(path).open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        channels = summary.channels
        assert len(channels) == len(EXPECTED_TYPES)
        assert {c.topic: summary.schemas[c.schema_id].name for c in channels.values()} == EXPECTED_TYPES
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {s.name for s in summary.schemas.values()} == set(EXPECTED_TYPES.values())
        for s in summary.schemas.values():       # self-describing: the full definition, as rosbags writes it
            assert s.data.decode() == STORE.generate_msgdef(s.name, ros_version=2)[0], s.name
        assert {c.message_encoding for c in channels.values()} == {"cdr"}
        stats = summary.statistics
        assert stats.message_count == sum(EXPECTED_COUNTS.values())
        assert {channels[cid].topic: n for cid, n in stats.channel_message_counts.items()} == EXPECTED_COUNTS
        messages: dict[str, list] = {}
        for schema, channel, message in reader.iter_messages():
            assert message.log_time == message.publish_time
            messages.setdefault(channel.topic, []).append(
                (message.log_time, STORE.deserialize_cdr(message.data, schema.name)))
    check_messages(messages, e)


def test_metadata_yaml_counts_and_latched_labels(recorded):
    """metadata.yaml (rosbag2 version 9, mcap) lists every topic with its type and message count;
    the labels topic is offered reliable + transient local (keep last 1) so a player latches it,
    streams volatile; the MCAP channel metadata carries the same profiles."""
    path, _, _ = recorded
    info = YAML(typ="safe").load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [mcap_file(path).name]
    assert info["message_count"] == sum(EXPECTED_COUNTS.values())
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0
    assert info["duration"]["nanoseconds"] == (FRAMES - 1) * DT
    topics = {x["topic_metadata"]["name"]: x for x in info["topics_with_message_count"]}
    assert {t: x["message_count"] for t, x in topics.items()} == EXPECTED_COUNTS
    assert {t: x["topic_metadata"]["type"] for t, x in topics.items()} == EXPECTED_TYPES
    assert all(x["topic_metadata"]["serialization_format"] == "cdr" for x in topics.values())
    assert all(x["topic_metadata"]["type_description_hash"].startswith("RIHS01_") for x in topics.values())
    (labels_qos,) = topics[MARKER_LABELS_TOPIC]["topic_metadata"]["offered_qos_profiles"]
    assert labels_qos["durability"] == "transient_local"
    assert labels_qos["reliability"] == "reliable"
    assert labels_qos["history"] == "keep_last" and labels_qos["depth"] == 1
    (markers_qos,) = topics[MARKERS_TOPIC]["topic_metadata"]["offered_qos_profiles"]
    assert markers_qos["durability"] == "volatile" and markers_qos["reliability"] == "reliable"
    with mcap_file(path).open("rb") as f:
        channels = make_reader(f).get_summary().channels.values()
    by_topic = {c.topic: YAML(typ="safe").load(c.metadata["offered_qos_profiles"]) for c in channels}
    assert by_topic[MARKER_LABELS_TOPIC][0]["durability"] == "transient_local"
    assert by_topic[MARKERS_TOPIC][0]["durability"] == "volatile"


def test_recording_summary(recorded):
    """recording_summary gives the topics with type, count and durability, the message count,
    the first/last log time and the duration."""
    path, _, _ = recorded
    s = recording_summary(path)
    assert s["storage"] == "mcap" and s["version"] == 9
    assert s["message_count"] == sum(EXPECTED_COUNTS.values())
    assert {t: v["type"] for t, v in s["topics"].items()} == EXPECTED_TYPES
    assert {t: v["count"] for t, v in s["topics"].items()} == EXPECTED_COUNTS
    assert s["topics"][MARKER_LABELS_TOPIC]["durability"] == "transient_local"
    assert s["topics"][MARKERS_TOPIC]["durability"] == "volatile"
    assert (s["start_ns"], s["end_ns"], s["duration_ns"]) == (T0, T0 + (FRAMES - 1) * DT, (FRAMES - 1) * DT)
    assert s["plate_layout"] == "cloud"
    json.dumps(s)


def test_nan_survives_in_pointcloud(recorded):
    """Occluded markers stay NaN points in the cloud (is_dense False), other points are finite,
    and label_index still names each point after dropping the NaN ones."""
    path, e, _ = recorded
    clouds = read_recording(path, topics=[MARKERS_TOPIC])[MARKERS_TOPIC]
    pts = np.frombuffer(clouds[12][1].data.tobytes(), dtype=CLOUD_POINT_DTYPE)
    xyz = np.stack([pts["x"], pts["y"], pts["z"]], -1)
    assert np.isnan(xyz[2]).all() and np.isfinite(np.delete(xyz, 2, axis=0)).all()
    visible = pts[~np.isnan(pts["x"])]
    assert [LABELS[k] for k in visible["label_index"]] == [x for x in LABELS if x != "RHEE"]
    assert not clouds[12][1].is_dense
    last = np.frombuffer(clouds[-1][1].data.tobytes(), dtype=CLOUD_POINT_DTYPE)
    assert np.isnan(last["z"][5]) and np.isnan(e.markers[-1, 5]).all()


def test_rclpy_deserializes_the_payloads(recorded):
    """The payloads are what ROS 2 Jazzy itself reads: rclpy deserializes one message of each
    type into the real message classes with the values written."""
    pytest.importorskip("rclpy")
    from importlib import import_module

    from rclpy.serialization import deserialize_message

    def get_message(name: str) -> type:
        package, _, typename = name.split("/")
        return getattr(import_module(f"{package}.msg"), typename)
    from legfoot_ros.nodes import messages as mm

    path, e, _ = recorded
    seen = set()
    with mcap_file(path).open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            key = channel.topic if schema.name == "sensor_msgs/msg/PointCloud2" else schema.name
            if key in seen:
                continue
            seen.add(key)
            msg = deserialize_message(message.data, get_message(schema.name))
            if channel.topic == MARKERS_TOPIC:
                assert msg.width == len(LABELS) and [f.name for f in msg.fields][-1] == "label_index"
                pts = np.frombuffer(bytes(msg.data), dtype=CLOUD_POINT_DTYPE)
                np.testing.assert_array_equal(pts["x"], e.markers[0, :, 0].astype(np.float32))
            elif channel.topic in (FORCEPLATES_TOPIC, FORCEPLATES_FILTERED_TOPIC):
                # the graph's own decoders read the recorded cloud, from rclpy's message and from the bytes
                want = e.plates[0 if channel.topic == FORCEPLATES_TOPIC else 1, 0]
                np.testing.assert_array_equal(mm.plates_from_cloud(msg), want)
                stamp, rows = mm.plates_from_raw(message.data)
                assert stamp == e.stamps[0]
                np.testing.assert_array_equal(rows, want)
            elif channel.topic == REACTIONS_TOPIC:  # the graph's decoders read the recorded reactions too
                np.testing.assert_array_equal(mm.reactions_from_cloud(msg), e.reactions[0])
                stamp, rows = mm.reactions_from_raw(message.data)
                assert stamp == e.stamps[0]
                np.testing.assert_array_equal(rows, e.reactions[0])
            elif schema.name == "sensor_msgs/msg/JointState":
                assert list(msg.name) == DOF and list(msg.effort) == e.effort[0].tolist()
            elif schema.name == "diagnostic_msgs/msg/DiagnosticArray":
                assert msg.status[0].level == b"\x00" and msg.status[0].values[0].value == "0"
            elif schema.name == "geometry_msgs/msg/PoseArray":
                assert msg.poses[0].orientation.w == e.seg_quat[0, 0, 3]
    assert seen == (set(EXPECTED_TYPES.values()) - {"sensor_msgs/msg/PointCloud2"}) | {
        MARKERS_TOPIC, MARKERS_FILTERED_TOPIC, FORCEPLATES_TOPIC, FORCEPLATES_FILTERED_TOPIC, REACTIONS_TOPIC}


def test_recorded_plate_cloud_is_what_the_graph_publishes(recorded):
    """A recorded plate cloud and the graph's own (``nodes.messages.plates_cloud``, serialized
    by rclpy, and ``SerializedPlates``) of the same plates and stamp deserialize, in rclpy, to the
    same message: header, layout and data bytes (rclpy leaves CDR padding unset, so the fields are
    compared, not the bytes)."""
    pytest.importorskip("rclpy")
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import PointCloud2

    from legfoot_ros.nodes import messages as mm

    path, e, _ = recorded
    recorded_raw = {}
    with mcap_file(path).open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=[FORCEPLATES_TOPIC]):
            recorded_raw[message.log_time] = message.data
    serialized = mm.SerializedPlates(len(PLATES))
    for i in (0, 20, 41):
        t = int(e.stamps[i])
        ours = deserialize_message(recorded_raw[t], PointCloud2)
        for theirs in (deserialize_message(serialize_message(mm.plates_cloud(e.plates[0, i], t)), PointCloud2),
                       deserialize_message(serialized.encode(e.plates[0, i], t), PointCloud2)):
            assert ours.header == theirs.header and ours.fields == theirs.fields
            assert (ours.height, ours.width, ours.is_bigendian, ours.point_step, ours.row_step, ours.is_dense) == \
                (theirs.height, theirs.width, theirs.is_bigendian, theirs.point_step, theirs.row_step, theirs.is_dense)
            assert bytes(ours.data) == bytes(theirs.data)


def test_recorded_reactions_cloud_is_what_the_dynamics_node_publishes(recorded):
    """A recorded reactions cloud (``write_reactions``, rosbags' serializer; ``write_reactions_batch``,
    numpy) and the dynamics node's own (``nodes.messages.SerializedReactions`` of the same centres,
    forces and moments, and ``reactions_cloud`` serialized by rclpy) deserialize, in rclpy, to the
    same message: header, layout and data bytes; the readers give back the rows written."""
    pytest.importorskip("rclpy")
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import PointCloud2

    from legfoot_ros.nodes import messages as mm

    path, e, _ = recorded
    recorded_raw = {}
    with mcap_file(path).open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=[REACTIONS_TOPIC]):
            recorded_raw[message.log_time] = message.data
    serialized = mm.SerializedReactions()
    for i in (0, 7, 8, 41):
        t, rows = int(e.stamps[i]), e.reactions[i]
        ours = deserialize_message(recorded_raw[t], PointCloud2)
        node = serialized.encode(rows[:, 0:3], rows[:4, 3:6], rows[4, 3:6], rows[4, 6:9], t)
        for theirs in (deserialize_message(serialize_message(mm.reactions_cloud(rows, t)), PointCloud2),
                       deserialize_message(node, PointCloud2)):
            assert ours.header == theirs.header and ours.fields == theirs.fields
            assert (ours.height, ours.width, ours.is_bigendian, ours.point_step, ours.row_step, ours.is_dense) == \
                (theirs.height, theirs.width, theirs.is_bigendian, theirs.point_step, theirs.row_step, theirs.is_dense)
            assert bytes(ours.data) == bytes(theirs.data)
    got = read_recording_reactions(path)
    assert (got.topic, got.layout) == (REACTIONS_TOPIC, "cloud")   # the cloud wins over the per-joint topics
    np.testing.assert_array_equal(got.stamps_ns, e.stamps)
    np.testing.assert_array_equal(np.concatenate([got.centres_m, got.forces_n, got.moments_nm], -1), e.reactions)


def test_type_hashes_match_the_jazzy_interfaces(recorded):
    """Each topic's type_description_hash in metadata.yaml is the RIHS01 hash that the installed
    ROS 2 Jazzy interface packages publish for that type (share/<pkg>/msg/<Type>.json)."""
    import sys
    path, _, _ = recorded
    info = YAML(typ="safe").load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    checked = 0
    for x in info["topics_with_message_count"]:
        name = x["topic_metadata"]["type"]
        package, _, typename = name.split("/")
        desc = Path(sys.prefix) / "share" / package / "msg" / f"{typename}.json"
        if not desc.is_file():
            continue
        hashes = {h["type_name"]: h["hash_string"] for h in json.loads(desc.read_text())["type_hashes"]}
        assert x["topic_metadata"]["type_description_hash"] == hashes[name], name
        checked += 1
    if not checked:
        pytest.skip("no ROS 2 interface descriptions installed")


# --------------------------------------------------------------------------------- batched writers

# (the codec's bytes against rosbags and rclpy: test_cdr.py)

def test_batched_writers_write_the_messages_of_the_single_ones(tmp_path):
    """A recording written with the batched writers holds, per topic, the same message bytes at
    the same log times as one written message by message, and the same topics, types and QoS."""
    e = Expected()
    write_full_recording(tmp_path / "single", e)
    write_full_recording_batched(tmp_path / "batched", e)

    def content(path):
        with Reader(path) as reader:
            conns = {c.topic: (c.msgtype, c.ext) for c in reader.connections}
            msgs: dict[str, list] = {}
            for conn, t, raw in reader.messages():
                msgs.setdefault(conn.topic, []).append((t, bytes(raw)))
        return conns, msgs
    assert content(tmp_path / "single") == content(tmp_path / "batched")


def test_wire_type_definitions_are_rosbags_own():
    """The schemas and type hashes written for the wire types without the type store
    (``ros2_definitions``) are exactly what rosbags generates (regenerate the module with
    ``python -m legfoot_ros.recordings.definitions`` when this fails)."""
    from legfoot_ros import wire
    from legfoot_ros.recordings.definitions import DEFINITIONS, generate
    assert set(DEFINITIONS) == {wire.STRING, wire.POINT_CLOUD2, wire.WRENCH_STAMPED, wire.POINT_STAMPED,
                                wire.JOINT_STATE, wire.POSE_ARRAY, wire.DIAGNOSTIC_ARRAY, wire.MARKER_ARRAY}
    assert DEFINITIONS == generate(list(DEFINITIONS))


def test_batched_recording_needs_no_type_store(tmp_path):
    """Strings and the batched writers never build rosbags' type store (0.1 s at a process's start)."""
    rec.typestore.cache_clear()
    with RecordingWriter(tmp_path / "lean") as w:
        w.write_marker_labels(["A"], stamp_ns=1)
        w.write_markers_batch(np.zeros((2, 1, 3)), stamps_ns=[1, 2])
        w.write_wrenches("/w", stamps_ns=[1], frame_id="lab", forces_n=np.ones((1, 3)), torques_nm=np.ones((1, 3)))
        w.write_serialized("/s", "std_msgs/msg/String", bytes.fromhex("00010000020000006100"), stamp_ns=3)
        w.write_string(SUMMARY_TOPIC, stamp_ns=2, text="{}")
    assert rec.typestore.cache_info().currsize == 0
    assert [m.data for _, m in read_recording(tmp_path / "lean")["/s"]] == ["a"]


def test_big_batches_span_chunks_compressed_and_indexed(tmp_path):
    """A batch larger than a chunk is split over zstd chunks (each smaller than its raw data,
    CRCs valid); each chunk's message index points at the message records of its channel at
    their log times; readers get the messages in log-time order, also where a batch's stamps
    are not sorted and single messages are interleaved."""
    import zstandard
    n = 20_000
    rng = np.random.default_rng(3)
    stamps = np.arange(n, dtype=np.int64) * 1_000_000
    stamps[[10, 11]] = stamps[[11, 10]]                     # out of order within the batch
    force = rng.normal(0.0, 300.0, (n, 3)).round(1)          # compressible, like plate samples
    path = tmp_path / "big"
    with RecordingWriter(path) as w:
        w.write_string("/legfoot/note", stamp_ns=5_500_000, text="between")
        w.write_wrenches(forceplate_topic(1), stamps_ns=stamps, frame_id="lab", forces_n=force,
                         torques_nm=np.zeros((n, 3)))
        w.write_string("/legfoot/note", stamp_ns=3_000_000, text="earlier")
    msgs = read_recording(path)
    wr = msgs[forceplate_topic(1)]
    assert [t for t, _ in wr] == sorted(stamps.tolist())
    order = np.argsort(stamps, kind="stable")
    got = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in wr])
    np.testing.assert_array_equal(got, force[order])
    assert [(t, m.data) for t, m in msgs["/legfoot/note"]] == [(3_000_000, "earlier"), (5_500_000, "between")]
    with mcap_file(path).open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        chunks = summary.chunk_indexes
        assert len(chunks) >= 2                             # 2.7 MB of records, 1 MiB chunks
        assert {c.compression for c in chunks} == {"zstd"}
        assert all(c.compressed_size < c.uncompressed_size for c in chunks)
        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
        assert times == sorted(times) and len(times) == n + 2
        raw = mcap_file(path).read_bytes()
    import struct
    seen = 0
    for c in chunks:
        head = c.chunk_start_offset + 9
        start, end, size, crc, clen = struct.unpack_from("<QQQII", raw, head)
        comp = raw[head + 32 + clen:head + 32 + clen + 8]
        (dlen,) = struct.unpack("<Q", comp)
        data = zstandard.ZstdDecompressor().decompress(raw[head + 40 + clen:head + 40 + clen + dlen],
                                                       max_output_size=size)
        assert len(data) == size == c.uncompressed_size
        for cid, offset in c.message_index_offsets.items():
            assert raw[offset] == 0x07
            ch, nbytes = struct.unpack_from("<HI", raw, offset + 9)
            assert ch == cid
            entries = np.frombuffer(raw, dtype="<u8", count=nbytes // 8, offset=offset + 15).reshape(-1, 2)
            assert np.all(np.diff(entries[:, 0].astype(np.int64)) >= 0)
            for log_time, pos in entries.tolist():
                assert data[pos] == 0x05
                mch, _, mlog, mpub = struct.unpack_from("<HIQQ", data, pos + 9)
                assert (mch, mlog, mpub) == (cid, log_time, log_time)
                assert start <= log_time <= end
            seen += len(entries)
    assert seen == n + 2


def test_batched_arguments_are_checked(tmp_path):
    """The batched writers check like the single ones, naming the argument and what was
    expected: integer stamps (N,) in range, one row per stamp, labels first, the topic's type,
    the number of status lists; an empty batch writes nothing (no topic)."""
    z3 = np.zeros((2, 3))
    with RecordingWriter(tmp_path / "args") as w:
        with pytest.raises(RecordingError, match="stamps_ns: expected .N,. integer"):
            w.write_wrenches("/w", stamps_ns=[1.0, 2.0], frame_id="lab", forces_n=z3, torques_nm=z3)
        with pytest.raises(RecordingError, match="stamps_ns: expected .N,. integer"):
            w.write_points("/p", stamps_ns=[[1, 2]], frame_id="lab", points_m=z3)
        with pytest.raises(RecordingError, match="stamps_ns: expected 0 <= stamp"):
            w.write_points("/p", stamps_ns=[-1, 2], frame_id="lab", points_m=z3)
        with pytest.raises(RecordingError, match="stamps_ns"):
            w.write_points("/p", stamps_ns=[True, False], frame_id="lab", points_m=z3)
        with pytest.raises(RecordingError, match=r"torques_nm: expected shape \(2, 3\)"):
            w.write_wrenches("/w", stamps_ns=[1, 2], frame_id="lab", forces_n=z3, torques_nm=np.zeros((3, 3)))
        with pytest.raises(RecordingError, match="frame_id"):
            w.write_points("/p", stamps_ns=[1, 2], frame_id=None, points_m=z3)
        with pytest.raises(RecordingError, match="topic"):
            w.write_points("/legfoot/forceplate/1/cop", stamps_ns=[1, 2], frame_id="lab", points_m=z3)
        with pytest.raises(RecordingError, match="labels first"):
            w.write_markers_batch(np.zeros((2, 2, 3)), stamps_ns=[1, 2])
        with pytest.raises(RecordingError, match=r"plates: expected shape \(2, P, 9\)"):
            w.write_plates_batch(np.zeros((2, 3, 6)), stamps_ns=[1, 2])
        with pytest.raises(RecordingError, match=r"plates: expected shape \(2, P, 9\)"):
            w.write_plates_batch(np.zeros((3, 1, 9)), stamps_ns=[1, 2])
        with pytest.raises(RecordingError, match=r"P >= 1"):
            w.write_plates_batch(np.zeros((2, 0, 9)), stamps_ns=[1, 2])
        with pytest.raises(RecordingError, match=r"plates: expected shape \(P, 9\)"):
            w.write_plates(np.zeros(9), stamp_ns=1)
        with pytest.raises(RecordingError, match=r"reactions: expected shape \(2, 5, 9\)"):
            w.write_reactions_batch(np.zeros((2, 4, 9)), stamps_ns=[1, 2])
        with pytest.raises(RecordingError, match=r"reactions: expected shape \(5, 9\)"):
            w.write_reactions(np.zeros((5, 6)), stamp_ns=1)
        w.write_marker_labels(["A", "B"], stamp_ns=0)
        with pytest.raises(RecordingError, match=r"positions_m: expected shape \(2, 2, 3\)"):
            w.write_markers_batch(np.zeros((2, 3, 3)), stamps_ns=[1, 2])
        with pytest.raises(RecordingError, match="effort"):
            w.write_joint_states(stamps_ns=[1, 2], names=["a"], position=np.zeros((2, 1)), effort=np.zeros((2, 2)))
        with pytest.raises(RecordingError, match="names"):
            w.write_joint_states(stamps_ns=[1, 2], names="ab", position=np.zeros((2, 2)))
        with pytest.raises(RecordingError, match="quaternions_xyzw"):
            w.write_poses_batch(stamps_ns=[1, 2], frame_id="lab", positions_m=np.zeros((2, 6, 3)),
                                quaternions_xyzw=np.zeros((2, 5, 4)))
        with pytest.raises(RecordingError, match="statuses: expected 2 lists"):
            w.write_diagnostics_batch(stamps_ns=[1, 2], statuses=[[]])
        with pytest.raises(RecordingError, match=r"statuses\[1\]\[0\].level"):
            w.write_diagnostics_batch(stamps_ns=[1, 2], statuses=[[], [{"name": "x", "level": 9}]])
        w.write_points("/p", stamps_ns=[1, 2], frame_id="lab", points_m=z3)
        with pytest.raises(RecordingError, match="geometry_msgs/msg/PointStamped"):
            w.write_wrenches("/p", stamps_ns=[3], frame_id="lab", forces_n=np.zeros((1, 3)), torques_nm=np.zeros((1, 3)))
        w.write_wrenches("/empty", stamps_ns=np.zeros(0, dtype=np.int64), frame_id="lab", forces_n=np.zeros((0, 3)),
                         torques_nm=np.zeros((0, 3)))
        w.write_points("/p", stamps_ns=[], frame_id="lab", points_m=np.zeros((0, 3)))
        assert w.counts == {MARKER_LABELS_TOPIC: 1, "/p": 2}
    with pytest.raises(RecordingError, match="closed"):
        w.write_points("/p", stamps_ns=[5], frame_id="lab", points_m=np.zeros((1, 3)))
    assert [t for t, _ in read_recording(tmp_path / "args")["/p"]] == [1, 2]


# ---------------------------------------------------------- plates: the cloud and the older layout

def _walk_plates(n: int = 60, rate_hz: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
    """(stamps (n,), plates (n, 3, 9)) of three plates at one rate: plate 1 loaded from sample 10
    to 40 (COP NaN elsewhere, zero free moment as a reader leaves it), plate 2 never, plate 3
    loaded throughout."""
    rng = np.random.default_rng(5)
    stamps = T0 + np.arange(n, dtype=np.int64) * int(round(1e9 / rate_hz))
    plates = np.zeros((n, 3, 9))
    plates[:, :, 0:3] = rng.normal(0.0, 2.0, (n, 3, 3))
    plates[:, :, 3:6] = np.nan
    plates[10:40, 0, 2] = 700.0 + rng.normal(0.0, 30.0, 30)
    plates[10:40, 0, 3:6] = [0.3, -0.1, 0.0] + rng.normal(0.0, 0.01, (30, 3))
    plates[10:40, 0, 8] = rng.normal(0.0, 3.0, 30)
    plates[:, 2, 2] = 400.0
    plates[:, 2, 3:6] = [1.5, 0.2, 0.001]
    return stamps, plates


def _write_markers_for(w: RecordingWriter, n: int = 6) -> None:
    w.write_marker_labels(LABELS, stamp_ns=T0)
    w.write_markers_batch(np.random.default_rng(1).normal(size=(n, len(LABELS), 3)),
                          stamps_ns=T0 + DT * np.arange(n, dtype=np.int64))


def _write_old_layout(path: Path, stamps: np.ndarray, plates: np.ndarray) -> None:
    """A recording as they were written before the plate cloud: per plate a wrench per sample
    and a COP per loaded sample (``legfoot process``, ``legfoot synth`` and the per-plate
    topics of a replay's recorder), with today's writer methods."""
    with RecordingWriter(path) as w:
        _write_markers_for(w)
        for k in range(plates.shape[1]):
            w.write_wrenches(forceplate_topic(k + 1), stamps_ns=stamps, frame_id="lab", forces_n=plates[:, k, 0:3],
                             torques_nm=plates[:, k, 6:9])
            loaded = np.all(np.isfinite(plates[:, k, 3:6]), axis=1)
            w.write_points(forceplate_topic(k + 1, "cop"), stamps_ns=stamps[loaded], frame_id="lab",
                           points_m=plates[loaded, k, 3:6])


def test_plates_read_back_from_the_cloud_and_from_older_recordings(tmp_path):
    """The same plates recorded as the plate cloud (batched and one by one) and in the older
    per-plate layout read back alike: ``read_recording_plates`` gives each plate's stamps, force,
    COP (NaN unloaded) and free moment exactly as written, from the cloud when there is one;
    ``read_recording_trial`` makes the same ForcePlateData of either (rate from the stamps, time
    from the first marker frame) and says which layout it read; ``input_plates`` (what replay
    reads by default) counts the same plates and the same loaded ones."""
    from legfoot_ros.files.plate_inventory import input_plates

    stamps, plates = _walk_plates()
    with RecordingWriter(tmp_path / "cloud") as w:
        _write_markers_for(w)
        w.write_plates_batch(plates, stamps_ns=stamps)
    with RecordingWriter(tmp_path / "cloud_single") as w:
        _write_markers_for(w)
        for t, row in zip(stamps.tolist(), plates):
            w.write_plates(row, stamp_ns=t)
    _write_old_layout(tmp_path / "old", stamps, plates)
    with RecordingWriter(tmp_path / "both") as w:     # a recorder that heard both: the cloud wins
        _write_markers_for(w)
        w.write_plates_batch(plates, stamps_ns=stamps)
        w.write_wrenches(forceplate_topic(1), stamps_ns=stamps[:3], frame_id="lab", forces_n=np.ones((3, 3)),
                         torques_nm=np.ones((3, 3)))
    for name, topic in (("cloud", FORCEPLATES_TOPIC), ("cloud_single", FORCEPLATES_TOPIC), ("both", FORCEPLATES_TOPIC),
                        ("old", None)):
        got = read_recording_plates(tmp_path / name)
        assert [p.number for p in got] == [1, 2, 3], name
        for k, plate in enumerate(got):
            assert plate.topic == (topic or forceplate_topic(k + 1)), name
            np.testing.assert_array_equal(plate.stamps_ns, stamps)
            np.testing.assert_array_equal(plate.force_n, plates[:, k, 0:3])
            np.testing.assert_array_equal(plate.cop_m, plates[:, k, 3:6])
            np.testing.assert_array_equal(plate.free_moment_nm, plates[:, k, 6:9])
    assert read_recording_plates(tmp_path / "cloud", filtered=True) == []
    # an older recording's plates as the plate clouds a replay of it publishes: the same table
    from legfoot_ros.recordings.recording import plate_rows
    old = read_recording_plates(tmp_path / "old")
    clouds_ns, rows = plate_rows(old, [p.stamps_ns for p in old])
    np.testing.assert_array_equal(clouds_ns, stamps)
    np.testing.assert_array_equal(rows, plates)
    few = [old[0], RecordedPlate(2, old[1].topic, old[1].stamps_ns[::2], old[1].force_n[::2], old[1].cop_m[::2],
                                 old[1].free_moment_nm[::2])]   # plate 2 at half the rate: NaN between
    clouds_ns, rows = plate_rows(few, [p.stamps_ns for p in few])
    np.testing.assert_array_equal(clouds_ns, stamps)
    assert np.isnan(rows[1::2, 1]).all() and np.array_equal(rows[::2, 1, :3], plates[::2, 1, :3])
    trials = {name: read_recording_trial(tmp_path / name) for name in ("cloud", "old")}
    for name, trial in trials.items():
        assert len(trial.plates) == 3
        for k, fp in enumerate(trial.plates):
            assert fp.name == f"plate {k + 1}" and fp.rate_hz == pytest.approx(1000.0)
            np.testing.assert_allclose(fp.time_s, (stamps - T0) * 1e-9, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(fp.force_n, plates[:, k, 0:3])
            np.testing.assert_array_equal(fp.cop_m, plates[:, k, 3:6])
            np.testing.assert_array_equal(fp.free_moment_nm, plates[:, k, 6:9])
    np.testing.assert_array_equal(trials["cloud"].plates[0].corners_m, trials["old"].plates[0].corners_m)
    assert FORCEPLATES_TOPIC in trials["cloud"].notes[0] and forceplate_topic(1) in trials["old"].notes[0]
    assert [recording_summary(tmp_path / name)["plate_layout"] for name in ("cloud", "old", "both")] == [
        "cloud", "per_plate", "cloud"]
    inventories = [input_plates(tmp_path / name) for name in ("cloud", "old")]
    assert [(i.count, i.loaded) for i in inventories] == [(3, (1, 3)), (3, (1, 3))]


def test_reactions_read_back_from_the_cloud_and_from_older_recordings(tmp_path):
    """The same joint reactions recorded as the reactions cloud (batched, one by one, and under a
    leg's namespace) and in the older per-joint layout (a WrenchStamped per joint: force, and the
    moment, zero at the foot joints) read back alike with ``read_recording_reactions``: stamps,
    forces and moments exactly as written, the joint centres from the cloud (NaN from the older
    layout, which has none), a joint message missing at a stamp NaN; ``recording_summary`` says
    which layout a recording holds."""
    from legfoot_ros import wire

    rng = np.random.default_rng(11)
    n = 40
    stamps = T0 + DT * np.arange(n, dtype=np.int64)
    centres, feet = rng.normal(0.0, 0.4, (n, 5, 3)), rng.normal(0.0, 500.0, (n, 4, 3))
    knee_f, knee_m = rng.normal(0.0, 500.0, (n, 3)), rng.normal(0.0, 50.0, (n, 3))
    rows = wire.reaction_rows(centres, feet, knee_f, knee_m)
    forces = np.concatenate([feet, knee_f[:, None]], axis=1)
    moments = np.concatenate([np.zeros((n, 4, 3)), knee_m[:, None]], axis=1)
    with RecordingWriter(tmp_path / "cloud") as w:
        w.write_reactions_batch(rows, stamps_ns=stamps)
        w.write_reactions_batch(rows[::-1] * 2.0, stamps_ns=stamps, topic=wire.leg_topic(REACTIONS_TOPIC, "left"))
    with RecordingWriter(tmp_path / "cloud_single") as w:
        for t, r in zip(stamps.tolist(), rows):
            w.write_reactions(r, stamp_ns=t)
    with RecordingWriter(tmp_path / "old") as w:  # as the dynamics node published them before the cloud
        for j, joint in enumerate(REACTION_JOINTS):
            keep = np.arange(n) != 13 if joint == "talocrural" else np.ones(n, dtype=bool)  # one message lost
            w.write_wrenches(reaction_topic(joint), stamps_ns=stamps[keep], frame_id="lab", forces_n=forces[keep, j],
                             torques_nm=moments[keep, j])
    for name in ("cloud", "cloud_single", "old"):
        got = read_recording_reactions(tmp_path / name)
        np.testing.assert_array_equal(got.stamps_ns, stamps)
        want_f = forces.copy()
        if name == "old":
            assert (got.layout, got.topic) == ("per_joint", reaction_topic("mtp"))
            assert np.isnan(got.centres_m).all()
            want_f[13, 3] = np.nan
        else:
            assert (got.layout, got.topic) == ("cloud", REACTIONS_TOPIC)
            np.testing.assert_array_equal(got.centres_m, centres)
        np.testing.assert_array_equal(got.forces_n, want_f)
        np.testing.assert_array_equal(got.moments_nm[np.arange(n) != 13], moments[np.arange(n) != 13])
        assert recording_summary(tmp_path / name)["reaction_layout"] == ("per_joint" if name == "old" else "cloud")
    left = read_recording_reactions(tmp_path / "cloud", side="left")
    assert left.topic == wire.leg_topic(REACTIONS_TOPIC, "left")
    np.testing.assert_array_equal(left.forces_n, 2.0 * forces[::-1])
    none = read_recording_reactions(tmp_path / "cloud", side="right")
    assert none.layout is None and none.stamps_ns.shape == (0,) and none.forces_n.shape == (0, 5, 3)


def test_a_foreign_reactions_cloud_is_refused_naming_the_topic(tmp_path):
    """A cloud on /legfoot/reactions that is not of the reactions layout (a plate cloud, the same
    point size) is refused naming the recording, the topic and the fields found."""
    with RecordingWriter(tmp_path / "foreign") as w:
        w.write_plates(np.zeros((5, 9)), stamp_ns=T0, topic=REACTIONS_TOPIC)
    with pytest.raises(RecordingError, match=r"foreign: /legfoot/reactions message 0: expected a reactions cloud of "
                                             r"fields \['x', 'y', 'z', 'force_x'.*got fields \['force_x'"):
        read_recording_reactions(tmp_path / "foreign")


def test_a_foreign_plate_cloud_is_refused_naming_the_topic(tmp_path):
    """A cloud on /legfoot/forceplates that is not of the plate layout (here a marker cloud) is
    refused by the readers with an error naming the recording, the topic and the fields found."""
    with RecordingWriter(tmp_path / "foreign") as w:
        _write_markers_for(w)
        w.write_markers(np.zeros((len(LABELS), 3)), stamp_ns=T0, topic=FORCEPLATES_TOPIC)
    with pytest.raises(RecordingError, match=r"foreign: /legfoot/forceplates message 0: expected a force-plate "
                                             r"cloud.*got fields \['x', 'y', 'z', 'label_index'\]"):
        read_recording_plates(tmp_path / "foreign")


# ------------------------------------------------------------------------------- failure behaviour

def test_exception_inside_with_leaves_a_readable_bag(tmp_path):
    """An exception inside the ``with`` block propagates, and the bag is still closed properly:
    metadata.yaml exists and the messages written before the error read back."""
    path = tmp_path / "crash"
    with pytest.raises(RuntimeError, match="boom"):
        with RecordingWriter(path) as w:
            w.write_marker_labels(["A", "B"], stamp_ns=100)
            for k in range(3):
                w.write_markers(np.full((2, 3), float(k)), stamp_ns=200 + k)
            w.write_wrenches(forceplate_topic(1), stamps_ns=[300, 301], frame_id="lab", forces_n=np.ones((2, 3)),
                             torques_nm=np.zeros((2, 3)))
            raise RuntimeError("boom")
    assert w.closed
    assert (path / "metadata.yaml").is_file()
    messages = read_recording(path)
    assert [t for t, _ in messages[MARKERS_TOPIC]] == [200, 201, 202]
    assert [t for t, _ in messages[forceplate_topic(1)]] == [300, 301]
    assert len(messages[MARKER_LABELS_TOPIC]) == 1
    with mcap_file(path).open("rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == 6
    with pytest.raises(RecordingError, match="closed"):
        w.write_string("/x", stamp_ns=1, text="late")


def test_existing_path_is_not_overwritten(tmp_path):
    """Writing into an existing path raises an error naming the path and leaves it untouched;
    overwrite=True replaces an existing recording but refuses a directory that is not one."""
    path = tmp_path / "taken"
    path.mkdir()
    (path / "keep.txt").write_text("mine")
    with pytest.raises(RecordingExistsError, match=str(path)) as info:
        RecordingWriter(path)
    assert isinstance(info.value, FileExistsError)
    assert (path / "keep.txt").read_text() == "mine"
    with pytest.raises(RecordingExistsError, match=str(path)):
        RecordingWriter(path, overwrite=True)
    assert (path / "keep.txt").read_text() == "mine"

    bag = tmp_path / "bag"
    with RecordingWriter(bag) as w:
        w.write_string("/legfoot/note", stamp_ns=1, text="first")
    with pytest.raises(RecordingExistsError, match=str(bag)):
        RecordingWriter(bag)
    with RecordingWriter(bag, overwrite=True) as w:
        w.write_string("/legfoot/note", stamp_ns=2, text="second")
    assert [(t, m.data) for t, m in read_recording(bag)["/legfoot/note"]] == [(2, "second")]


def test_labels_written_once_and_again_on_change(tmp_path):
    """Labels are written once, not again when unchanged, again when they change; clouds must
    follow the current labels (count and order), and markers need labels first."""
    with RecordingWriter(tmp_path / "lab") as w:
        with pytest.raises(RecordingError, match="labels first"):
            w.write_markers(np.zeros((2, 3)), stamp_ns=0)
        assert w.write_marker_labels(["A", "B"], stamp_ns=0)
        assert not w.write_marker_labels(["A", "B"], stamp_ns=5)
        w.write_markers(np.zeros((2, 3)), stamp_ns=10)
        assert w.write_marker_labels(["A", "B", "C"], stamp_ns=20)
        with pytest.raises(RecordingError, match=r"\(3, 3\)"):
            w.write_markers(np.zeros((2, 3)), stamp_ns=30)
        w.write_markers(np.ones((3, 3)), stamp_ns=30)
        with pytest.raises(RecordingError, match="duplicates"):
            w.write_marker_labels(["A", "A"], stamp_ns=40)
        with pytest.raises(RecordingError, match="write_marker_labels"):
            w.write_string(MARKER_LABELS_TOPIC, stamp_ns=40, text="{}")
        assert w.counts == {MARKER_LABELS_TOPIC: 2, MARKERS_TOPIC: 2}
    msgs = read_recording(tmp_path / "lab")
    assert [json.loads(m.data)["labels"] for _, m in msgs[MARKER_LABELS_TOPIC]] == [["A", "B"], ["A", "B", "C"]]
    assert [m.width for _, m in msgs[MARKERS_TOPIC]] == [2, 3]


def test_arguments_are_checked(tmp_path):
    """Bad arguments raise RecordingError naming the argument: float or negative stamps, wrong
    shapes, invalid topic names, a topic reused with another type, bad diagnostic levels."""
    with RecordingWriter(tmp_path / "args") as w:
        with pytest.raises(RecordingError, match="stamp_ns"):
            w.write_point("/p", stamp_ns=1.5, frame_id="lab", point_m=[0, 0, 0])
        with pytest.raises(RecordingError, match="stamp_ns"):
            w.write_point("/p", stamp_ns=-1, frame_id="lab", point_m=[0, 0, 0])
        with pytest.raises(RecordingError, match="point_m"):
            w.write_point("/p", stamp_ns=1, frame_id="lab", point_m=[0, 0])
        with pytest.raises(RecordingError, match="topic"):
            w.write_point("/legfoot/forceplate/1/cop", stamp_ns=1, frame_id="lab", point_m=[0, 0, 0])
        with pytest.raises(RecordingError, match="effort"):
            w.write_joint_state(stamp_ns=1, names=["a", "b"], position=[0, 0], effort=[1.0])
        with pytest.raises(RecordingError, match="level"):
            w.write_diagnostics(stamp_ns=1, statuses=[{"name": "x", "level": 7, "message": ""}])
        with pytest.raises(RecordingError, match="values"):
            w.write_diagnostics(stamp_ns=1, statuses=[{"name": "x", "level": 0, "values": {"n": 1}}])
        with pytest.raises(RecordingError, match="quaternions_xyzw"):
            w.write_poses(stamp_ns=1, frame_id="lab", positions_m=np.zeros((2, 3)), quaternions_xyzw=np.zeros((3, 4)))
        w.write_point("/p", stamp_ns=np.int64(1), frame_id="lab", point_m=[0, 0, 0])
        with pytest.raises(RecordingError, match="geometry_msgs/msg/PointStamped"):
            w.write_string("/p", stamp_ns=2, text="x")
        w.write_joint_state(stamp_ns=3, names=["a"], position=[0.5])
    (_, js), = read_recording(tmp_path / "args")[JOINT_STATES_TOPIC]
    assert js.position.tolist() == [0.5] and js.velocity.size == 0 and js.effort.size == 0


def test_topic_helpers():
    """forceplate_topic and reaction_topic (the wire contract's, re-exported by the recording
    adapter) build the project's topic names (valid ROS 2 names: no token starts with a digit)
    and reject unknown plates, kinds and joints; the reaction joints are the core's plus the
    knee."""
    from legfoot_ros import wire
    from legfoot_ros.core import REACTION_JOINTS as CORE_REACTION_JOINTS
    assert forceplate_topic is wire.forceplate_topic and reaction_topic is wire.reaction_topic
    assert forceplate_topic(1) == "/legfoot/forceplate1/wrench"
    assert forceplate_topic(2, "wrench_filtered") == "/legfoot/forceplate2/wrench/filtered"
    assert forceplate_topic(3, "cop") == "/legfoot/forceplate3/cop"
    assert reaction_topic("talocalcaneal") == "/legfoot/reaction/talocalcaneal"
    assert set(REACTION_JOINTS) == set(CORE_REACTION_JOINTS) | {"knee"}
    for bad in (0, -1, True, 1.0):
        with pytest.raises(wire.WireError, match="force plate number"):
            forceplate_topic(bad)
    with pytest.raises(wire.WireError, match="kind"):
        forceplate_topic(1, "force")
    with pytest.raises(wire.WireError, match="reaction joint"):
        reaction_topic("hip")
    try:
        from rclpy.validate_full_topic_name import validate_full_topic_name
    except ImportError:
        return
    for topic in EXPECTED_TYPES:
        validate_full_topic_name(topic)


# ------------------------------------------------------------------------------------ quaternions

def test_rotation_to_quaternion_roundtrip():
    """rotation_to_quaternion (Shepperd) round-trips rotation matrices to 1e-12: random
    rotations, angles at and near 180° (about random and coordinate axes), near 0°, batched
    shapes; the quaternion is unit, has w >= 0 and equals the generating one up to sign."""
    rng = np.random.default_rng(11)
    q_rand = rng.normal(size=(2000, 4))
    axes = np.concatenate([rng.normal(size=(600, 3)), np.eye(3), [[1, 1, 0], [1, -1, 1], [0, 1, -1]]])
    near_pi = np.pi - np.concatenate([np.zeros(606 // 3), np.full(606 // 3, 1e-9), np.full(606 - 2 * (606 // 3), 1e-6)])
    near_zero = np.concatenate([np.zeros(200), np.full(200, 1e-12), np.full(206, 1e-7)])
    q_true = np.concatenate([
        q_rand / np.linalg.norm(q_rand, axis=-1, keepdims=True),
        axis_angle_quat(axes, near_pi), axis_angle_quat(axes, near_zero),
        axis_angle_quat(axes, -near_pi),
    ])
    r = quat_to_matrix(q_true)
    q = rotation_to_quaternion(r)
    assert q.shape == q_true.shape
    np.testing.assert_allclose(quat_to_matrix(q), r, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, rtol=0, atol=1e-14)
    assert (q[:, 3] >= 0).all()
    sign = np.where(np.sum(q * q_true, axis=-1) < 0, -1.0, 1.0)[:, None]
    np.testing.assert_allclose(q, sign * q_true, rtol=0, atol=1e-12)
    batched = rotation_to_quaternion(r[:60].reshape(3, 4, 5, 3, 3))
    assert batched.shape == (3, 4, 5, 4)
    np.testing.assert_array_equal(batched.reshape(60, 4), q[:60])
    np.testing.assert_array_equal(rotation_to_quaternion(np.eye(3)), [0.0, 0.0, 0.0, 1.0])
    with pytest.raises(RecordingError, match="rotation"):
        rotation_to_quaternion(np.eye(4))


def test_module_exports():
    """The names in __all__ exist (constants documented in the module docstring)."""
    for name in rec.__all__:
        assert hasattr(rec, name), name
    for topic in (MARKERS_TOPIC, MARKERS_FILTERED_TOPIC, MARKER_LABELS_TOPIC, JOINT_STATES_TOPIC,
                  SEGMENTS_TOPIC, DIAGNOSTICS_TOPIC, SUMMARY_TOPIC):
        assert topic in rec.__doc__.replace("``", "")
