"""The node graph as separate processes on Fast DDS (this machine only), through ``legfoot
replay`` and ``legfoot demo``: the transport test (both legs of a shared real trial through the
source, two dynamics nodes and the recorder: the recorded joint states are what the leg
processor computes in one process; the launcher's readiness heard from ROS) and the demo (the
bundled sample at 10x through the four nodes, under a namespace, its recording readable by rviz
and Foxglove). The filter node's graph runs in test_multihost (``--filter-in node`` on both
hosts); what the nodes do with their inputs is tested in process (test_nodes_*)."""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros import wire
from support import DATA, ros_domain


ROOT = Path(__file__).resolve().parents[1]
CHIBA03 = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"
CHIBA04 = DATA / "chiba_msfoot" / "walkNorm_NP1023a04.c3d"
needs_data = pytest.mark.skipif(not CHIBA03.exists(), reason=f"shared trial {CHIBA03} not found")
needs_a04 = pytest.mark.skipif(not CHIBA04.exists(), reason=f"shared trial {CHIBA04} not found")
WORDLESS_LOGS = "[{severity}] [{name}]: {time}"
"""rcutils' console format without the message: the nodes' logs then hold no word they log."""


@pytest.fixture(autouse=True)
def _local_ros(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain()))


TEST_LATE_MS = "60000"
"""The late bound of the graph runs here: their timing is the benchmarks' (bench_realtime); on a
loaded test machine a replay at 10x falls behind, which is not what these tests check."""


def _legfoot(*args: str) -> None:
    from legfoot_ros.cli import main
    late = ["--late-ms", TEST_LATE_MS] if args[0] in ("replay", "demo") and "--late-ms" not in args else []
    assert main([*args, *late]) == 0


def _held_open(path: Path) -> bool:
    """Whether this process has ``path`` open."""
    for fd in os.listdir("/proc/self/fd"):
        try:
            if os.readlink(f"/proc/self/fd/{fd}") == str(path):
                return True
        except OSError:
            pass
    return False


def _stamps(msgs) -> np.ndarray:
    return np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in msgs], dtype=np.int64)


def _mcap_counts(recording: Path) -> dict[str, int]:
    """Messages per topic read with the plain ``mcap`` reader (no rosbags, no project code)."""
    from mcap.reader import make_reader
    counts: dict[str, int] = {}
    (path,) = recording.glob("*.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f)
        schemas = {c.topic: reader.get_summary().schemas[c.schema_id].name
                   for c in reader.get_summary().channels.values()}
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert schemas["/legfoot/joint_states"] == "sensor_msgs/msg/JointState"  # self-describing (the contract's name)
    return counts


def _count_joint_states(topics: list[str], stop: threading.Event, counts: dict[str, int]) -> None:
    """Count the joint states heard on each of ``topics`` (reliable, like the recorder) until ``stop``."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from legfoot_ros.nodes import _qos
    from legfoot_ros.nodes import messages as mm

    context = Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("namespace_probe", context=context)
        for t in topics:
            counts[t] = 0
            node.create_subscription(mm.JointState, t, lambda _m, t=t: counts.__setitem__(t, counts[t] + 1),
                                     _qos.stream())
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    finally:
        rclpy.shutdown(context=context)


@pytest.mark.graph
def test_demo_plays_the_bundled_recording_through_the_graph_at_ten_times_real_time(tmp_path, monkeypatch):
    """``legfoot demo`` (the main job) plays the bundled rosbag2 sample, whose markers carry the
    lab-style labels R_M1.. and whose plates run at 1000 Hz, through the four nodes; at 10x
    (331 frames in 0.33 s) nothing is lost between the nodes or in the recording, and the output
    folder has the recording, the rerun file and the summary. Under ``--namespace
    /lab1/subject_3`` every topic is under it: a listener hears joint states on
    /lab1/subject_3/joint_states and none on /legfoot/joint_states, and the recorder, in that
    namespace, records every frame under the canonical /legfoot/... names. The source plays once
    the launcher's watch listens to its ready topic (its summary says how long it waited). The nodes' log lines are
    stripped of their words (rcutils' format without the message): readiness and the end of the
    run come through ROS, so every frame still goes through and the summary is complete."""
    monkeypatch.setenv("RCUTILS_CONSOLE_OUTPUT_FORMAT", WORDLESS_LOGS)
    out = tmp_path / "demo"
    ns_topic = wire.in_namespace(wire.JOINT_STATES_TOPIC, "/lab1/subject_3")
    assert ns_topic == "/lab1/subject_3/joint_states"
    stop, heard = threading.Event(), {}
    probe = threading.Thread(target=_count_joint_states, args=([ns_topic, wire.JOINT_STATES_TOPIC], stop, heard))
    probe.start()
    try:
        _legfoot("demo", "--out", str(out), "--rate", "10", "--namespace", "/lab1/subject_3")
        time.sleep(0.5)
    finally:
        stop.set()
        probe.join(timeout=20)
    doc = json.loads((out / "summary.json").read_text())
    frames = 331
    # the probe may join after the first frames (volatile QoS); the recorder, in the namespace, has them all
    assert heard[ns_topic] > 0 and heard[wire.JOINT_STATES_TOPIC] == 0, heard
    assert doc["source_node"]["marker_frames"] == frames
    # the source played once the launcher's watch listened (nodes._ready.Readiness.await_listener)
    assert doc["source_node"]["launcher_wait_s"] is not None
    assert doc["dynamics_node"]["frames_out"] == frames
    assert doc["frames_missing"]["frames"] == 0
    assert (out / "recording" / "metadata.yaml").exists() and (out / "legfoot.rrd").stat().st_size > 0
    assert _mcap_counts(out / "recording")[wire.JOINT_STATES_TOPIC] == frames
    assert doc["dynamics_node"]["frames_with_kinetics"] > 100  # both plate stances of the right foot
    _check_visualization(out / "recording", doc["dynamics_node"]["visualizations_published"], 3.31)
    assert doc["dynamics_node"]["done"] and doc["plates"]["read"] == 2
    logs = "".join(p.read_text() for p in (out / "logs").glob("*.log"))
    assert "legfoot_dynamics]" in logs and not any(w in logs for w in ("ready", "matched", "done:"))


def _check_visualization(recording: Path, published: int, duration_s: float) -> None:
    """The viewers' topic in the recording, in Foxglove's terms (mcap reader: schema
    ``visualization_msgs/msg/MarkerArray``, encoding ros2msg with every dependent definition,
    messages cdr) and rviz's (every marker in frame ``lab``; rosbags decodes it): every
    MarkerArray the dynamics node published, at most 30 per second of capture time, with
    sphere, line and reaction-arrow markers."""
    from mcap.reader import make_reader

    from legfoot_ros.recordings.recording import read_recording
    (path,) = recording.glob("*.mcap")
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    (channel,) = [c for c in summary.channels.values() if c.topic == wire.VISUALIZATION_TOPIC]
    schema = summary.schemas[channel.schema_id]
    assert schema.name == "visualization_msgs/msg/MarkerArray" and schema.encoding == "ros2msg"
    assert channel.message_encoding == "cdr"
    text = schema.data.decode()
    for dep in ("visualization_msgs/Marker", "std_msgs/Header", "std_msgs/ColorRGBA", "builtin_interfaces/Duration",
                "geometry_msgs/Point"):
        assert f"MSG: {dep}\n" in text
    arrays = read_recording(recording, topics=[wire.VISUALIZATION_TOPIC])[wire.VISUALIZATION_TOPIC]
    assert 0 < len(arrays) == published <= 30 * duration_s + 1
    markers = [m for _, a in arrays for m in a.markers]
    assert {m.header.frame_id for m in markers} == {wire.LAB_FRAME}
    # the GRF arrow (tested in test_visualization) is left out here: under a loaded CI the 10x
    # demo's stance frames can lose their plates as late ("incomplete"; issue #15 point 7)
    assert {(m.ns, m.type) for m in markers if m.action == 0} >= {("markers", 7), ("segments", 5), ("reaction", 0)}


def test_replay_loop_for_is_the_marker_sources_loop(tmp_path, monkeypatch, capsys):
    """``--loop-for S``: the replay's marker source is given ``loop`` and ``loop_for_s`` S (what the
    source then plays, whole passes with stamps going on, each loop a seam the estimates restart
    at, is test_reliability_loop_seams', in one process); without it the source plays once. A
    time that is not a positive number is refused naming the option."""
    from legfoot_ros.cli import main
    import legfoot_ros.run.graph as graph

    class Specs(BaseException):
        """Raised with the node specs in place of starting the graph."""

    real = graph.replay_nodes

    def specs_only(**kwargs):
        raise Specs({n.name: n.parameters for n in real(**kwargs)})

    monkeypatch.setattr(graph, "replay_nodes", specs_only)
    monkeypatch.setenv("LEGFOOT_CLAIM_DIR", str(tmp_path / "claims"))
    argv = ["replay", str(ROOT / "bags" / "synthetic_walk"), "--markers", "legfoot_synthetic", "--static",
            str(ROOT / "bags" / "synthetic_static.tsv"), "--no-rrd"]
    for extra, loop in (([], {}), (["--loop-for", "0.5"], {"loop": True, "loop_for_s": 0.5})):
        with pytest.raises(Specs) as got:
            main([*argv, "--out", str(tmp_path / f"r{len(extra)}"), *extra])
        source = got.value.args[0]["source"]
        assert {k: source[k] for k in ("loop", "loop_for_s") if k in source} == loop, source
    assert main(["replay", "x", "--markers", "m", "--static", "s", "--out", str(tmp_path / "no"),
                 "--loop-for", "0"]) == 1
    assert "--loop-for: expected a positive number of seconds, got 0.0" in capsys.readouterr().err


def test_demo_subject_options_need_offline(capsys):
    """The graph demo plays the sample's own subject: a subject option without --offline is
    refused (exit 2) with the option named."""
    from legfoot_ros.cli import main
    assert main(["demo", "--out", "x", "--mass", "70"]) == 2
    assert "--mass" in capsys.readouterr().err


def _moments_by_frame(recording: Path, rate_hz: float, n: int) -> np.ndarray:
    """Joint moments (n, 7) of the recording's joint states, by frame index (NaN: none): -effort
    (the effort is in the sense of the joint's position, the moment in Winter's)."""
    from legfoot_ros.recordings.recording import read_recording
    js = read_recording(recording, topics=[wire.JOINT_STATES_TOPIC])[wire.JOINT_STATES_TOPIC]
    st = _stamps(js)
    k = np.round((st - st.min()) * 1e-9 * rate_hz).astype(int)
    out = np.full((n, 7), np.nan)
    out[k] = np.array([-np.asarray(m.effort, dtype=float) for _, m in js])
    return out


def _leg_processor_in_process(path: Path, markers: str, side: str, lag: int):
    """What the dynamics node computes for a file replayed without a subject, in this process: the
    processor of ``legfoot process``'s calibration (the file's own mass and height) fed the mapped
    markers as the wire carries them (float32 points, ``messages.marker_cloud``) and every plate
    box-averaged to the frames; by frame index."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.leg import LegProcessor
    from legfoot_ros.core.pipeline import leg_inputs, process_trial
    from test_core_leg import push_trial

    trial, mmap = read_trial(path), load_marker_map(markers)
    result = process_trial(trial, mmap, side, mass_kg=trial.subject["mass_kg"], height_m=trial.subject["height_m"])
    inp = leg_inputs(trial, mmap, side)
    own, other = (m.astype(np.float32).astype(np.float64) for m in (inp.own_m, inp.other_m))
    sp = LegProcessor(result.calibration, rate_hz=result.rate_hz, stage="fixed_lag", lag_frames=lag,
                      n_plates=len(inp.plate_data), plate_outlines=[p.corners_m for p in inp.plate_data])
    return result.rate_hz, push_trial(sp, result.time_s, own, other, inp.plates)


@pytest.mark.graph
@needs_data
def test_the_graph_publishes_what_the_leg_processor_computes(tmp_path, capsys, monkeypatch):
    """The transport test: a fixed-lag replay of chiba a03 (552 frames, 150 Hz, 4 plates) with
    ``--side both`` through the separate source, two dynamics nodes (one per leg, in
    /legfoot/right and /legfoot/left, each leg calibrated into DIR/subject_<side>.yaml) and the
    recorder on DDS records, for every frame of each leg, the joint angles and moments the same
    leg processor gives in one process for the same inputs (``legfoot process``'s calibration,
    the file's frame rate, the markers rounded to the wire's float32): the angles bit for bit
    (with the rate from the integer-ns stamps, 149.9999925 Hz, they differed by 7e-9 rad), the
    moments within 2e-6 of each DOF's peak (measured 1e-6: 7.9e-5 N·m of 80, on every frame
    with kinetics; the plates, the calibration and the times are the same, the difference is in
    the solve and not traced), NaN (no kinetics) on the same frames. Nothing is missing, each
    leg has its console line and its place in the summary, and no joint state is published in
    the graph's own namespace. How close the streaming stages come to ``legfoot process`` is
    core.leg's, tested in process (test_core_leg, on every shared trial: a long lag gives
    process's moments); together the two say replay gives process's answer (the replays that
    re-proved this over DDS are gone).

    The launcher's readiness comes from ROS, not from the logs: the nodes' log lines carry no
    words (rcutils' format without the message), and the launcher's wait (``GraphWatch.wait_ready``)
    returns once each stage's own ready document (its pid) says ready, the recorder's with the
    outputs it records matched (what each stage's document requires: test_nodes_ready). With
    ``--cpu-latency-us`` the request is written before the graph starts and withdrawn when it
    has stopped (a stand-in file for the PM QoS device). A node that ends at start-up (a subject
    file that is not there) is an error naming its log."""
    from legfoot_ros.nodes._watch import GraphWatch, NodeEndedError
    from legfoot_ros.recordings.recording import read_recording, recording_summary
    from legfoot_ros.run import cpu_latency

    monkeypatch.setenv("RCUTILS_CONSOLE_OUTPUT_FORMAT", WORDLESS_LOGS)
    heard: dict[str, dict] = {}
    wait_ready = GraphWatch.wait_ready

    def keep_ready(self, procs, logs, **kw):  # the documents the launcher's wait returned on
        wait_ready(self, procs, logs, **kw)
        heard.update({role: self.ready_of(role, proc.pid) for role, proc in procs.items()})

    monkeypatch.setattr(GraphWatch, "wait_ready", keep_ready)
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    monkeypatch.setattr(cpu_latency, "DEVICE", device)
    out = tmp_path / "replay"
    _legfoot("replay", str(CHIBA03), "--markers", "chiba_msfoot", "--side", "both", "--out", str(out),
             "--filter", "fixed_lag", "--lag", "37", "--no-rrd", "--cpu-latency-us", "0")
    assert device.read_bytes() == b"\x00\x00\x00\x00"
    assert not _held_open(device)
    text = capsys.readouterr().out
    assert "dynamics R frames in 552  out 552" in text and "dynamics L frames in 552  out 552" in text
    doc = json.loads((out / "summary.json").read_text())
    assert doc["frames_missing"]["frames"] == 0 and set(doc["legs"]) == {"right", "left"}
    assert doc["cpu_latency_us"] == 0
    legs = {side: wire.leg_topic(wire.JOINT_STATES_TOPIC, side) for side in ("right", "left")}
    assert set(heard) == {"dynamics_right", "dynamics_left", "recorder"}, heard  # the source plays once they are
    assert all(d is not None and d["ready"] and not d["waiting_for"] for d in heard.values()), heard
    assert set(legs.values()) <= set(heard["recorder"]["inputs"]), heard["recorder"]
    assert all(n >= 1 for n in heard["recorder"]["inputs"].values())
    logs = "".join(p.read_text() for p in (out / "logs").glob("*.log"))
    assert "legfoot_dynamics]" in logs and not any(w in logs for w in ("ready", "matched", "up:")), logs
    assert wire.JOINT_STATES_TOPIC not in recording_summary(out / "recording")["topics"]
    for side in ("right", "left"):
        assert (out / f"subject_{side}.yaml").is_file() and doc["legs"][side]["frames_missing"]["frames"] == 0
        rate_hz, frames = _leg_processor_in_process(CHIBA03, "chiba_msfoot", side, 37)
        topic = wire.leg_topic(wire.JOINT_STATES_TOPIC, side)
        js = read_recording(out / "recording", topics=[topic])[topic]
        st = _stamps(js)
        index = np.round((st - st.min()) * 1e-9 * rate_hz).astype(int)
        assert sorted(index) == sorted(frames) and len(frames) == 552, side
        angles = np.array([frames[k].joint_angles for k in index])
        moments = np.array([np.full(7, np.nan) if frames[k].result is None else frames[k].result.joint_moments
                            for k in index])
        got_angles = np.array([np.asarray(m.position, dtype=float) for _, m in js])
        got_moments = np.array([-np.asarray(m.effort, dtype=float) for _, m in js])  # effort: -moment
        assert np.array_equal(np.isnan(got_moments), np.isnan(moments)), side
        assert np.isfinite(moments).all(axis=1).sum() > 250, side
        np.testing.assert_array_equal(got_angles, angles, err_msg=side)
        peak = np.nanmax(np.abs(moments), axis=0)
        assert np.all(np.nanmax(np.abs(got_moments - moments), axis=0) < 2e-6 * peak), side

    env = dict(os.environ)
    bad, bad_logs = _node_graph(tmp_path / "bad", env, {"dynamics": ("dynamics", {"subject": tmp_path / "none.yaml"})})
    watch = GraphWatch(env, name="test_watch")
    try:
        bad.start_all()
        with pytest.raises(NodeEndedError, match=r"the dynamics node ended at start-up \(exit 2\); see .*dynamics\.log"):
            wait_ready(watch, bad.procs, bad_logs)
    finally:
        bad.stop_all()
        watch.close()


def _node_graph(tmp_path: Path, env: dict, specs: dict):
    from legfoot_ros.run.runner import GraphRunner as Graph
    logs = tmp_path / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    return Graph(specs, env, logs), logs


@needs_a04
def test_replay_reads_every_plate_by_default_and_fewer_are_warned_about(tmp_path, capsys):
    """chiba a04 has four plates, the right foot on plates 3 and 4: without --plates replay
    reads all four: the filter and dynamics nodes are given 4 plates (that the leg processor gives the
    stance on plates 3 and 4 its kinetics is test_core_leg's, on this trial). --plates N below the
    plates of the input is the user's choice, told on stderr when it leaves loaded plates out
    (naming them); more than the input has is refused (exit 2)."""
    from legfoot_ros.files.plate_inventory import input_plates
    from legfoot_ros.cli import main
    from legfoot_ros.cli.replay import choose_plates
    from legfoot_ros.run.graph import replay_nodes

    inv = input_plates(CHIBA04)
    assert (inv.count, inv.loaded, inv.not_read(2)) == (4, (1, 3, 4), (3, 4))
    assert choose_plates(None, inv, "legfoot replay") == 4 and capsys.readouterr().err == ""
    nodes = replay_nodes(input_path=CHIBA04, markers="chiba_msfoot", subject=tmp_path / "s.yaml", plates=4,
                         out=tmp_path / "r", filter_in="node")
    given = {n.name: n.parameters.get("plates") for n in nodes}
    assert given == {"source": None, "filter": 4, "dynamics": 4, "recorder": None}, given  # the source plays all
    assert choose_plates(2, inv, "legfoot replay") == 2
    err = capsys.readouterr().err
    assert "legfoot replay: warning: --plates 2 leaves out loaded plates 3, 4 of" in err and "no kinetics" in err
    assert choose_plates(3, inv, "legfoot replay") == 3 and "loaded plate 4 of" in capsys.readouterr().err
    assert main(["replay", str(CHIBA04), "--markers", "chiba_msfoot", "--static", str(CHIBA04), "--out",
                 str(tmp_path / "no"), "--plates", "5"]) == 2
    assert "--plates 5:" in capsys.readouterr().err and not (tmp_path / "no").exists()
    assert main(["replay", str(CHIBA04), "--markers", "chiba_msfoot", "--static", str(CHIBA04), "--out",
                 str(tmp_path / "no"), "--plates", "-1"]) == 2
