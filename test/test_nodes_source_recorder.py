"""The marker source and recorder nodes: message conversions (no DDS), then the nodes on DDS.

The nodes run in the test's process on one executor (``inprocess.Nodes``: LOCALHOST discovery, a
ROS_DOMAIN_ID of their own); the two tests about signals and kills (``graph``) start
``legfoot_marker_source`` and ``legfoot_recorder`` as separate processes (``python -m
legfoot_ros.nodes.<node> --ros-args ...``), each in its own process group (killed in
``finally``). What the recorder wrote is read with rosbags, the ``mcap`` reader and rerun's
footer check.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from legfoot_ros import wire
from legfoot_ros.recordings.recording import RecordingWriter, read_recording
from legfoot_ros.nodes import messages as mm
from legfoot_ros.wire import CLOUD_POINT_DTYPE, MARKER_LABELS_TOPIC, MARKERS_TOPIC, forceplate_topic
from inprocess import Nodes
from support import CHIBA03


TRIAL = CHIBA03
needs_trial = pytest.mark.skipif(not TRIAL.is_file(), reason=f"shared trial {TRIAL} not present")
SIDES = ["right", "left"]


# ------------------------------------------------------------------------------ message round trips

def _raw_messages(path: Path) -> dict[str, list[bytes]]:
    from rosbags.rosbag2 import Reader
    out: dict[str, list[bytes]] = {}
    with Reader(path) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(bytes(raw))
    return out


def test_messages_are_byte_identical_to_the_recording_adapter(tmp_path):
    """Every message built by nodes.messages equals, field by field, what rclpy deserializes
    from the CDR bytes that RecordingWriter writes for the same arrays: marker cloud (fields,
    offsets, label_index, data bytes with a NaN point), labels JSON, plate wrench, COP, joint
    state, segment poses, diagnostics. (The CDR bytes themselves differ only in alignment
    padding, which Fast CDR leaves unset.)"""
    from rclpy.serialization import deserialize_message

    stamp = 1_700_000_123_456_789_012
    labels = mm.leg_labels(SIDES)
    pos = np.random.default_rng(1).normal(size=(26, 3))
    pos[3] = np.nan
    statuses = [{"name": "src: playback", "level": 1, "message": "late", "hardware_id": "hw",
                 "values": {"frames": "3", "rate": "1.0"}}]
    quat = np.array([[0.0, 0.0, 0.0, 1.0], [0.5, 0.5, 0.5, 0.5]])
    with RecordingWriter(tmp_path / "bag") as w:
        w.write_marker_labels(labels, stamp_ns=stamp)
        w.write_markers(pos, stamp_ns=stamp)
        w.write_wrench(forceplate_topic(1), stamp_ns=stamp, frame_id="lab", force_n=[1, 2, 700], torque_nm=[0, 0, 3])
        w.write_point(forceplate_topic(1, "cop"), stamp_ns=stamp, frame_id="lab", point_m=[0.1, 0.2, 0.0])
        w.write_joint_state(stamp_ns=stamp, names=["a", "b"], position=[0.1, 0.2], velocity=[1, 2], effort=[3, 4])
        w.write_poses(stamp_ns=stamp, frame_id="lab", positions_m=[[1, 2, 3], [4, 5, 6]], quaternions_xyzw=quat)
        w.write_diagnostics(stamp_ns=stamp, statuses=statuses)
    raw = _raw_messages(tmp_path / "bag")
    ours = {
        MARKER_LABELS_TOPIC: mm.labels_msg(labels),
        MARKERS_TOPIC: mm.cloud_from_markers(pos, stamp),
        forceplate_topic(1): mm.wrench_msg([1, 2, 700], [0, 0, 3], stamp),
        forceplate_topic(1, "cop"): mm.point_msg([0.1, 0.2, 0.0], stamp),
        wire.JOINT_STATES_TOPIC: mm.joint_state_msg(["a", "b"], [0.1, 0.2], stamp, velocity=[1, 2], effort=[3, 4]),
        wire.SEGMENTS_TOPIC: mm.poses_msg([[1, 2, 3], [4, 5, 6]], quat, stamp),
        wire.DIAGNOSTICS_TOPIC: mm.diagnostics_msg(statuses, stamp),
    }
    assert set(raw) == set(ours)
    for topic, msg in ours.items():
        assert deserialize_message(raw[topic][0], type(msg)) == msg, topic


def test_messages_round_trip_arrays_and_stamps():
    """numpy -> message -> numpy gives the arrays back (float32 for cloud points), and stamps
    survive ns -> builtin_interfaces/Time -> ns, negative and sub-second ones included."""
    stamp = mm.seconds_to_ns(1_797_000_000.123456789)
    pos = np.array([[0.1, 0.2, 0.3], [np.nan, np.nan, np.nan], [1.5, -2.5, 3.25]])
    cloud = mm.cloud_from_markers(pos, stamp, "lab")
    back = mm.markers_from_cloud(cloud)
    np.testing.assert_allclose(back, pos.astype(np.float32), equal_nan=True)
    assert mm.stamp_ns_of(cloud) == stamp and cloud.header.frame_id == "lab"
    assert [(f.name, f.offset, f.datatype) for f in cloud.fields] == [
        (n, CLOUD_POINT_DTYPE.fields[n][1], d) for n, d in (("x", 7), ("y", 7), ("z", 7), ("label_index", 6))]
    for ns in (0, 1, 999_999_999, 10**9, -1, -1_500_000_000, 2**31 * 10**9 - 1):
        t = mm.time_msg(ns)
        assert 0 <= t.nanosec < 10**9 and mm.stamp_ns_of(t) == ns
    assert mm.ns_to_seconds(mm.seconds_to_ns(12.3456789)) == pytest.approx(12.3456789, abs=1e-9)

    f, tq = mm.wrench_from_msg(mm.wrench_msg([1.0, -2.0, 700.5], [0.0, 0.1, -3.0], stamp))
    assert f.tolist() == [1.0, -2.0, 700.5] and tq.tolist() == [0.0, 0.1, -3.0]
    assert mm.point_from_msg(mm.point_msg([0.1, np.nan, 0.0], stamp))[0] == 0.1
    names, p, v, e = mm.joint_state_from_msg(mm.joint_state_msg(["a", "b"], [0.1, 0.2], stamp, effort=[5.0, 6.0]))
    assert names == ["a", "b"] and p.tolist() == [0.1, 0.2] and v is None and e.tolist() == [5.0, 6.0]
    q = np.array([[0.0, 0.0, 0.0, 1.0]])
    pp, qq = mm.poses_from_msg(mm.poses_msg([[1.0, 2.0, 3.0]], q, stamp))
    assert pp.tolist() == [[1.0, 2.0, 3.0]] and qq.tolist() == q.tolist()
    st = [{"name": "n", "level": 2, "message": "m", "hardware_id": "h", "values": {"k": "v"}}]
    assert mm.diagnostics_from_msg(mm.diagnostics_msg(st, stamp)) == st
    labels, frame = mm.labels_from_msg(mm.labels_msg(["right/M1", "left/M1"]))
    assert labels == ["right/M1", "left/M1"] and frame == "lab"
    with pytest.raises(mm.MessageError, match="labels"):
        mm.labels_from_msg(mm.string_msg("not json"))
    with pytest.raises(mm.MessageError, match="positions_m"):
        mm.cloud_from_markers(np.zeros((3, 2)), stamp)


def test_foreign_cloud_layouts_and_protocol_columns():
    """Clouds of other layouts are read by their fields: big-endian float64 xyz without a
    label_index (point i is row i), and a cloud whose NaN points were dropped (rows placed by
    label_index). protocol_columns finds M1..M13 of one side in prefixed and plain labels."""
    from sensor_msgs.msg import PointCloud2, PointField

    xyz = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    msg = PointCloud2(height=1, width=2, is_bigendian=True, point_step=24, row_step=48, is_dense=True,
                      fields=[PointField(name=n, offset=8 * i, datatype=PointField.FLOAT64, count=1)
                              for i, n in enumerate("xyz")])
    msg.data = xyz.astype(">f8").tobytes()
    np.testing.assert_array_equal(mm.markers_from_cloud(msg), xyz)

    points = np.zeros(2, dtype=CLOUD_POINT_DTYPE)
    points["x"], points["label_index"] = [7.0, 9.0], [1, 3]
    sparse = mm.cloud_from_markers(np.zeros((2, 3)), 0)
    sparse.data = points.tobytes()
    got = mm.markers_from_cloud(sparse, n_labels=4)
    assert got[1, 0] == 7.0 and got[3, 0] == 9.0 and np.isnan(got[0]).all() and np.isnan(got[2]).all()

    cols = mm.protocol_columns(mm.leg_labels(SIDES), "left")
    assert cols.tolist() == list(range(13, 26))
    plain = mm.protocol_columns(["M2", "M1", "x"], "right")
    assert plain[:2].tolist() == [1, 0] and (plain[2:] == -1).all()


# ------------------------------------------------------------------------------------- the graph

def _mcap_counts(bag: Path) -> tuple[dict[str, int], dict[str, tuple[str, str, str]]]:
    from mcap.reader import make_reader
    counts: dict[str, int] = {}
    kinds: dict[str, tuple[str, str, str]] = {}
    (mcap_file,) = bag.glob("*.mcap")
    with open(mcap_file, "rb") as f:
        for schema, channel, _ in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            kinds[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
    return counts, kinds


def _metadata(bag: Path) -> dict:
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return info


def _mapped_trial() -> tuple[np.ndarray, np.ndarray]:
    """Time (F,) and the protocol markers of both legs (F, 26, 3) as the source maps them."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS, apply_marker_map
    trial = read_trial(TRIAL)
    mmap = load_marker_map("chiba_msfoot")
    n = len(trial.markers.time_s)
    legs = []
    for side in SIDES:
        pm = apply_marker_map(trial.markers, mmap, side)
        legs.append(np.stack([pm.positions.get(m, np.full((n, 3), np.nan)) for m in PROTOCOL_MARKERS], 1))
    return trial.markers.time_s, np.concatenate(legs, 1)


@needs_trial
def test_graph_replays_the_chiba_trial_and_records_every_frame(tmp_path):
    """The source replays the chiba trial (552 frames at 150 Hz, rate 10) and waits for one
    subscriber: it is started 1.5 s before the recorder, and still no frame is lost (both in this
    process, on one executor, over DDS). After the source's done message (it ends once every
    message is acknowledged) the recorder ends as at SIGINT and closes a valid bag: exactly 552 marker clouds (rosbags and the mcap reader agree; 1/150 s
    apart; the points are the mapped protocol markers of both legs), the labels once, 552 plate
    clouds with every plate (the loaded ones 1, 3, 4 over 500 N at their peaks), the done JSON, a metadata.yaml (version 9, mcap, the
    same counts) and recorder_summary.json; the .rrd is non-empty, has its footer and holds the
    markers and the GRF arrows."""
    from legfoot_ros.nodes.marker_source import MarkerSourceNode
    from legfoot_ros.nodes.recorder import RecorderNode

    out = tmp_path / "rec"
    rrd = out / "view.rrd"
    with Nodes() as nodes:
        t0 = time.monotonic()
        source = nodes.add(MarkerSourceNode, input=TRIAL, markers="chiba_msfoot", rate=10.0, wait_for_subscribers=1,
                           exit_when_done=True)
        nodes.spin_for(1.5)
        recorder = nodes.add(RecorderNode, out=out, rrd=rrd)
        nodes.spin_until(lambda: source.finished, 60, "the source's end")
        t_source = time.monotonic() - t0
        nodes.finish(source)
        assert nodes.stop_recorder(recorder)["stopped_by"] == "SIGINT"
        print(f"source ran {t_source:.1f} s (start-up, wait, 0.37 s of replay, acknowledgements)")

    bag = out / "recording"
    msgs = read_recording(bag)
    clouds = msgs[MARKERS_TOPIC]
    assert len(clouds) == 552
    (labels_msg,) = msgs[MARKER_LABELS_TOPIC]
    labels, frame_id = mm.labels_from_msg(labels_msg[1])
    assert labels == mm.leg_labels(SIDES) and frame_id == "lab"
    stamps = np.array([mm.stamp_ns_of(m) for _, m in clouds])
    assert labels_msg[0] <= stamps[0]
    np.testing.assert_allclose(np.diff(stamps), 1e9 / 150, atol=2)
    assert [s for s, _ in clouds] == stamps.tolist()                     # log time = capture stamp
    t, expected = _mapped_trial()
    got = np.stack([mm.markers_from_cloud(m, len(labels)) for _, m in clouds])
    np.testing.assert_allclose(got, expected.astype(np.float32), rtol=0, atol=1e-6, equal_nan=True)
    np.testing.assert_allclose((stamps - stamps[0]) / 1e9, t - t[0], atol=1e-8)
    plates = msgs[wire.FORCEPLATES_TOPIC]
    assert len(plates) == 552 and not any(wire.plate_number(t) for t in msgs if t != wire.FORCEPLATES_TOPIC)
    assert [mm.stamp_ns_of(m) for _, m in plates] == stamps.tolist()
    fz = np.array([mm.plates_from_cloud(m)[:, 2] for _, m in plates])
    assert fz.shape == (552, 4) and (np.nanmax(fz, axis=0)[[0, 2, 3]] > 500.0).all()
    (done,) = msgs[wire.SOURCE_DONE_TOPIC]
    summary = json.loads(done[1].data)
    assert summary["published"][MARKERS_TOPIC] == 552 and summary["frames_dropped"] == 0
    print(f"source: {summary['marker_frames']} frames in {summary['wall_s']} s, rate {summary['rate_achieved']}x")

    counts, kinds = _mcap_counts(bag)
    assert counts[MARKERS_TOPIC] == 552 and counts[MARKER_LABELS_TOPIC] == 1
    assert kinds[MARKERS_TOPIC] == ("sensor_msgs/msg/PointCloud2", "ros2msg", "cdr")
    info = _metadata(bag)
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    meta_counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert meta_counts == counts and info["message_count"] == sum(counts.values())
    rec_summary = json.loads((out / "recorder_summary.json").read_text())
    assert rec_summary["written"] == counts and not rec_summary["skipped"]

    import rerun_bindings
    assert rrd.stat().st_size > 10_000 and rerun_bindings.check_for_rrd_footer(str(rrd))
    entities = {str(c.entity_path) for c in rerun_bindings.RrdReaderInternal(str(rrd)).stream()}
    assert {"/lab/markers", "/lab/grf/forceplate1", "/plates/fz_n/forceplate3"} <= entities


@needs_trial
def test_a_recorder_stopped_as_at_sigterm_leaves_a_valid_bag_of_a_trial_window(tmp_path):
    """A window of the trial (start_s 1.0 to stop_s 1.5: 76 frames) at real time, plates at the
    plate rate (plate_samples all: 10 samples per frame and plate, each stamped with its own
    time); once the source has every message acknowledged, the recorder is ended as its main
    ends it at SIGTERM (SIGINT and SIGTERM are one handler, ``_parent.STOP_SIGNALS``; that a recorder
    process ends so on a signal, exit 0, is test_reliability_node_signals') and leaves a valid bag,
    with every message, and metadata.yaml."""
    from legfoot_ros.nodes.marker_source import MarkerSourceNode
    from legfoot_ros.nodes.recorder import RecorderNode

    out = tmp_path / "rec"
    with Nodes() as nodes:
        recorder = nodes.add(RecorderNode, out=out)
        source = nodes.add(MarkerSourceNode, input=TRIAL, markers="chiba_msfoot", rate=1.0, start_s=1.0, stop_s=1.5,
                           plate_samples="all", wait_for_subscribers=1, exit_when_done=True)
        # the source ends once the recorder has acknowledged every message (a sample the
        # transport dropped under load is resent before that), so the stop finds them all in
        nodes.spin_until(lambda: source.finished, 60, "the source's end")
        nodes.finish(source)
        assert nodes.stop_recorder(recorder, "SIGTERM")["stopped_by"] == "SIGTERM"
    bag = out / "recording"
    msgs = read_recording(bag)
    clouds = msgs[MARKERS_TOPIC]
    assert len(clouds) == 76
    t0 = mm.stamp_ns_of(clouds[0][1])
    wrenches = msgs[forceplate_topic(3, "wrench")]
    assert len(wrenches) == 760
    ws = np.array([mm.stamp_ns_of(m) for _, m in wrenches])
    np.testing.assert_allclose(np.diff(ws), 1e9 / 1500, atol=2)
    assert abs(ws[0] - t0) <= 1e9 / 150 / 2 + 2                              # within frame 0's interval
    info = _metadata(bag)
    assert info["message_count"] == sum(len(v) for v in msgs.values())
    counts, _ = _mcap_counts(bag)
    assert counts[MARKERS_TOPIC] == 76


def test_bag_input_is_replayed_with_its_relative_timing(tmp_path):
    """A rosbag2 recording (written by RecordingWriter with trial-time stamps 0, 10, ... 190 ms)
    given as ``input`` is re-published topic by topic: the recorder gets its 20 clouds, the
    latched labels and, the recording being of the earlier layout (a plate on a topic of its
    own), 20 plate clouds made of its wrenches, restamped to stamp_origin + the recorded offset."""
    src = tmp_path / "in_bag"
    with RecordingWriter(src) as w:
        w.write_marker_labels(["M1", "M2"], stamp_ns=0)
        for k in range(20):
            w.write_markers([[k, 0.0, 0.0], [0.0, k, np.nan]], stamp_ns=k * 10_000_000)
            w.write_wrench(forceplate_topic(2), stamp_ns=k * 10_000_000, frame_id="lab",
                           force_n=[0, 0, 10.0 * k], torque_nm=[0, 0, 0])
    origin = 1_800_000_000
    out = tmp_path / "rec"
    from legfoot_ros.nodes.marker_source import MarkerSourceNode
    from legfoot_ros.nodes.recorder import RecorderNode

    with Nodes() as nodes:
        recorder = nodes.add(RecorderNode, out=out)
        source = nodes.add(MarkerSourceNode, input=src, rate=2.0, stamp_origin=origin, wait_for_subscribers=1,
                           exit_when_done=True)
        nodes.spin_until(lambda: source.finished, 60, "the source's end")
        nodes.finish(source)
        nodes.stop_recorder(recorder)
    msgs = read_recording(out / "recording")
    clouds = msgs[MARKERS_TOPIC]
    assert len(clouds) == 20 and len(msgs[wire.FORCEPLATES_TOPIC]) == 20 and forceplate_topic(2) not in msgs
    assert mm.labels_from_msg(msgs[MARKER_LABELS_TOPIC][0][1])[0] == ["M1", "M2"]
    stamps = [mm.stamp_ns_of(m) for _, m in clouds]
    assert stamps == [origin * 10**9 + k * 10_000_000 for k in range(20)]
    assert [mm.markers_from_cloud(m)[0, 0] for _, m in clouds] == list(range(20))
    assert [mm.plates_from_cloud(m)[1, 2] for _, m in msgs[wire.FORCEPLATES_TOPIC]] == [10.0 * k for k in range(20)]
    assert [mm.stamp_ns_of(m) for _, m in msgs[wire.FORCEPLATES_TOPIC]] == stamps


@needs_trial
def test_bad_parameters_are_refused_with_a_reason(tmp_path):
    """At start-up a bad rate, a missing input, a negative ``loop_for_s`` and a recorder without
    ``out`` are refused with the reason (``ParameterError``, a ValueError: the node's main prints
    it and ends with status 2); on a running source, set_parameters refuses a negative or NaN rate
    and a change of the read-only input, each with a reason, and accepts a new rate (integer or
    float) and loop. rclpy holds the ranges too (the descriptors' ranges from the table)."""
    from rclpy.parameter import Parameter

    from legfoot_ros.nodes.marker_source import MarkerSourceNode
    from legfoot_ros.nodes.params import ParameterError
    from legfoot_ros.nodes.recorder import RecorderNode

    good = dict(input=TRIAL, markers="chiba_msfoot")
    with Nodes() as nodes:
        for cls, params, reason in [
                (MarkerSourceNode, dict(good, rate=-2.0), "rate: expected a replay rate factor >= 0"),
                (MarkerSourceNode, dict(input=tmp_path / "missing.c3d"), "missing.c3d: no such file or directory"),
                (MarkerSourceNode, dict(good, loop=True, loop_for_s=-1.0), "loop_for_s: expected a wall time >= 0 s"),
                (RecorderNode, {}, "out: required")]:
            with pytest.raises(ParameterError) as refused:
                nodes.add(cls, **params)
            assert isinstance(refused.value, ValueError) and reason in str(refused.value)
        node = nodes.add(MarkerSourceNode, **good, wait_for_subscribers=1)
        got = {}
        for name, value in (('rate', -1.0), ('rate', float('nan')), ('rate', 2), ('rate', 0.5),
                            ('input', '/elsewhere.c3d'), ('loop', True)):
            r = node.set_parameters([Parameter(name, value=value)])[0]
            got[f'{name}={value}'] = [r.successful, r.reason]
        assert node.rate == 0.5
        rng = node.describe_parameter("rate").floating_point_range[0]
        assert rng.from_value == 0.0 and rng.to_value > 1e300
    assert got["rate=-1.0"][0] is False and "rate: expected a replay rate factor >= 0" in got["rate=-1.0"][1]
    assert got["rate=nan"][0] is False and "finite" in got["rate=nan"][1]
    assert got["rate=2"] == [True, ""] and got["rate=0.5"] == [True, ""]
    assert got["input=/elsewhere.c3d"][0] is False and "read-only" in got["input=/elsewhere.c3d"][1]
    assert got["loop=True"][0] is True


def _latched():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _matched(*pubs) -> None:
    deadline = time.monotonic() + 20
    while any(p.get_subscription_count() < 1 for p in pubs):
        if time.monotonic() > deadline:
            raise AssertionError("no recorder matched")
        time.sleep(0.05)


def _in_thread(target, *args) -> tuple[threading.Thread, list]:
    """``target(*args)`` in a thread of its own (a test's publisher while the test spins the
    nodes); the list gets what it raised."""
    failed: list[BaseException] = []

    def run() -> None:
        try:
            target(*args)
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            failed.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, failed


def _announce(node, announced: int, sent: int, late: float | None = None,
              source_done_sent: threading.Event | None = None) -> None:
    """What the dynamics node sends at its end: ``sent`` joint states, then its done document
    announcing ``announced``; with ``late``, the source's done document first and the rest
    ``late`` s after it."""
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from rclpy.qos import QoSProfile

    joints = node.create_publisher(JointState, wire.JOINT_STATES_TOPIC, QoSProfile(depth=100))
    done = node.create_publisher(String, wire.DYNAMICS_DONE_TOPIC, _latched())
    source_done = node.create_publisher(String, wire.SOURCE_DONE_TOPIC, _latched())
    _matched(joints, done, source_done)
    if late is not None:
        source_done.publish(String(data=json.dumps({"frames_published": sent})))
        source_done.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
        if source_done_sent is not None:
            source_done_sent.set()
        time.sleep(late)
    for i in range(sent):
        msg = JointState(name=["talocrural_dorsiflexion"], position=[0.1 * i], velocity=[0.0], effort=[1.0])
        msg.header.stamp.sec = 1 + i
        joints.publish(msg)
    done.publish(String(data=json.dumps({"joint_states_published": announced})))
    for pub in (joints, done):
        pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5))


@pytest.mark.parametrize("announced,sent", [(3, 3), (5, 3)])
def test_the_recorder_ends_on_the_joint_states_the_dynamics_node_announced(tmp_path, announced, sent):
    """At its end (as at SIGINT) the recorder has what the dynamics node's done document announced
    (``joint_states_published``): all of them, and no error; or, when fewer came within
    ``announced_wait_s``, the summary names the topic and the shortfall (nothing lost silently)."""
    from legfoot_ros.nodes.recorder import RecorderNode

    out = tmp_path / "rec"
    with Nodes() as nodes:
        recorder = nodes.add(RecorderNode, out=out, announced_wait_s=1.0)
        thread, failed = _in_thread(_announce, nodes.plain("announcer"), announced, sent)
        nodes.spin_until(lambda: not thread.is_alive(), 60, "the announcer")
        assert not failed, failed
        t0 = time.monotonic()
        nodes.stop_recorder(recorder)
        took = time.monotonic() - t0
    summary = json.loads((out / "recorder_summary.json").read_text())
    assert summary["joint_states_announced"] == announced
    assert summary["written"][wire.JOINT_STATES_TOPIC] == sent
    short = [e for e in summary["errors"] if e.startswith(wire.JOINT_STATES_TOPIC)]
    if sent == announced:
        assert short == []
    else:
        assert short == [f"{wire.JOINT_STATES_TOPIC}: {sent} of the {announced} joint states the dynamics node "
                         f"announced on {wire.DYNAMICS_DONE_TOPIC} were recorded"]
        assert took >= 1.0  # it waited announced_wait_s for the rest


def test_after_the_sources_end_the_recorder_waits_for_the_dynamics_nodes_announcement(tmp_path):
    """The recorder ended (as at SIGINT) right after the source's done document, while the
    dynamics node (a publisher on its done topic) is still to send its last joint states and its
    own done document (1.5 s later, as its lag's frames come after the source's end on a loaded
    machine): the recorder waits for that document and records all of them, where it used to stop
    after 0.3 s of quiet and lose them (a replay's `frames_missing` equal to the lag)."""
    from legfoot_ros.nodes.recorder import RecorderNode

    out = tmp_path / "rec"
    with Nodes() as nodes:
        recorder = nodes.add(RecorderNode, out=out, announced_wait_s=10.0)
        said = threading.Event()
        thread, failed = _in_thread(_announce, nodes.plain("announcer"), 4, 4, 1.5, said)
        nodes.spin_until(said.is_set, 60, "the source's done document")
        nodes.spin_for(0.2)  # the recorder has the source's document
        nodes.stop_recorder(recorder)
        thread.join(10)
        assert not failed, failed
    summary = json.loads((out / "recorder_summary.json").read_text())
    assert summary["joint_states_announced"] == 4
    assert summary["written"][wire.JOINT_STATES_TOPIC] == 4
    assert not [e for e in summary["errors"] if e.startswith(wire.JOINT_STATES_TOPIC)]


def _stream(node, count: int, announce: int) -> None:
    """``count`` plate wrenches at 200 Hz, then the source's done document announcing ``announce``."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile
    from std_msgs.msg import String

    topic = wire.forceplate_topic(1, "wrench")
    pub = node.create_publisher(WrenchStamped, topic, QoSProfile(depth=1000))
    done = node.create_publisher(String, wire.SOURCE_DONE_TOPIC, _latched())
    _matched(pub, done)
    for i in range(count):
        ns = time.time_ns()
        msg = WrenchStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        msg.wrench.force.z = float(i)
        pub.publish(msg)
        time.sleep(0.005)
    pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
    done.publish(String(data=json.dumps({"published": {topic: announce}, "marker_frames": 0})))
    done.wait_for_all_acked(rclpy.duration.Duration(seconds=5))




@pytest.mark.parametrize("published,announced", [(40, 40), (40, 55)])
def test_the_recorder_counts_what_the_source_announced_and_it_missed(tmp_path, published, announced):
    """The source's done document announces per-topic ``published`` counts: the recorder waits
    for them (at most ``announced_wait_s``) and writes what never came to
    recorder_summary.json's ``missed`` ({topic: n}) and its errors."""
    from legfoot_ros.nodes.recorder import RecorderNode

    out = tmp_path / "rec"
    topic = forceplate_topic(1, "wrench")
    with Nodes() as nodes:
        recorder = nodes.add(RecorderNode, out=out, announced_wait_s=1.0)
        thread, failed = _in_thread(_stream, nodes.plain("streamer"), published, announced)
        nodes.spin_until(lambda: not thread.is_alive(), 60, "the streamer")
        assert not failed, failed
        nodes.stop_recorder(recorder)
    summary = json.loads((out / "recorder_summary.json").read_text())
    assert summary["written"][topic] == published
    assert summary["source_announced"] == {topic: announced}
    if announced == published:
        assert summary["missed"] == {} and not [x for x in summary["errors"] if x.startswith(topic)]
    else:
        assert summary["missed"] == {topic: announced - published}
        assert [x for x in summary["errors"] if x.startswith(topic)] == [
            f"{topic}: {announced - published} of the {announced} messages the source announced on "
            f"{wire.SOURCE_DONE_TOPIC} were not received"]
