"""Every node survives any message (issue #15 point 1): a stream of the bundled synthetic walk
with, at known frames, one message of each bad kind (unreadable bytes, a cloud whose point count
contradicts its labels, an infinite and an absurd marker coordinate, an infinite and an absurd
plate force, unreadable plate bytes) and, for the controller, joint states without its joint,
with an absurd effort and with a stamp that goes back. The filter, dynamics, recorder and
controller nodes (in this process, on one executor, over DDS on this machine) all run to the end
and end as at SIGINT; the filter and dynamics nodes count
each kind in their summaries and on /diagnostics, the frame gets no kinetics; the recorder counts
what it could not write; the controller counts what it ignored and never commands NaN."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros import wire
from legfoot_ros.core import screen

from inprocess import Nodes

ROOT = Path(__file__).resolve().parents[1]

BAD = {  # frame index -> what that frame's message carries instead
    100: "cloud_inf", 120: "cloud_huge", 140: "cloud_width", 160: "cloud_bytes",
    180: "plate_inf", 200: "plate_huge", 220: "plate_bytes",
}

def _publish(node, bad: dict[int, str]) -> None:
    """The test's stream (module docstring): the bundled synthetic walk, the bad messages at their
    frames, then the controller's bad joint states and the source's done; from a thread of its
    own while the test spins the nodes."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.nodes import _qos
    from legfoot_ros.nodes import messages as mm
    from legfoot_ros.core.pipeline import leg_inputs

    trial = read_trial(ROOT / "bags" / "synthetic_walk.tsv")
    inp = leg_inputs(trial, load_marker_map("legfoot_synthetic"), "right")
    labels = [f"right/{m}" for m in mm.PROTOCOL_MARKERS] + [f"left/{m}" for m in mm.PROTOCOL_MARKERS]
    stream, latched, fast = _qos.stream(), _qos.latched(), _qos.control()
    pub_labels = node.create_publisher(mm.String, wire.MARKER_LABELS_TOPIC, latched)
    pub_markers = node.create_publisher(mm.PointCloud2, wire.MARKERS_TOPIC, stream)
    pub_plates = node.create_publisher(mm.PointCloud2, wire.FORCEPLATES_TOPIC, stream)
    pub_done = node.create_publisher(mm.String, wire.SOURCE_DONE_TOPIC, latched)
    pub_js = node.create_publisher(mm.JointState, wire.JOINT_STATES_BEST_EFFORT_TOPIC, fast)
    pub_labels.publish(mm.labels_msg(labels))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and min(pub_markers.get_subscription_count(),
                                              pub_plates.get_subscription_count()) < 3:
        time.sleep(0.05)
    time.sleep(1.0)
    garbage = b"\x00\x01\x00\x00" + bytes(range(7, 60))
    n = len(inp.time_s)
    for k in range(n):
        stamp = mm.seconds_to_ns(inp.time_s[k])
        what = bad.get(k, "")
        plates = inp.plates[k].copy()
        if what == "plate_inf":
            plates[0, 2] = np.inf
        if what == "plate_huge":
            plates[0, 2] = 3e5
        pub_plates.publish(garbage if what == "plate_bytes" else mm.plates_cloud(plates, stamp))
        cloud = np.concatenate([inp.own_m[k], inp.other_m[k]])
        if what == "cloud_inf":
            cloud[3, 0] = np.inf
        if what == "cloud_huge":
            cloud[3, 0] = 1e9
        if what == "cloud_bytes":
            pub_markers.publish(garbage)
        elif what == "cloud_width":
            pub_markers.publish(mm.cloud_from_markers(cloud[:3], stamp))
        else:
            pub_markers.publish(mm.cloud_from_markers(cloud, stamp))
        time.sleep(0.004)
    # the controller's own bad inputs, after the stream
    t_end = mm.seconds_to_ns(inp.time_s[-1])
    names = list(wire.REPORTED_JOINTS)
    for nm, eff, stamp in [(names[:2], [1.0, 2.0], t_end + 10**8), (names, [1e7] * len(names), t_end + 2 * 10**8),
                           (names, [-5.0] * len(names), t_end - 10**9)]:
        pub_js.publish(mm.joint_state_msg(nm, np.zeros(len(nm)), stamp, effort=np.array(eff)))
        time.sleep(0.05)
    pub_done.publish(mm.String(data=json.dumps({"frames_out": n - 2})))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The four nodes and the test's publisher in this process, on one executor; each node ended
    as its main ends it at SIGINT (summaries written, the recording closed)."""
    tmp = tmp_path_factory.mktemp("bad")
    from legfoot_ros.cli import main
    from legfoot_ros.nodes.dynamics import DynamicsNode
    from legfoot_ros.nodes.filter import FilterNode
    from legfoot_ros.nodes.orthosis_controller import OrthosisControllerNode
    from legfoot_ros.nodes.recorder import RecorderNode

    subject = tmp / "subject.yaml"
    assert main(["calibrate", str(ROOT / "bags" / "synthetic_static.tsv"), "--markers", "legfoot_synthetic",
                 "--side", "right", "--out", str(subject)]) == 0
    rec = tmp / "rec"
    failed: list[BaseException] = []
    with Nodes() as nodes:
        dynamics = nodes.add(DynamicsNode, subject=subject, plates=2, summary_path=tmp / "dynamics.json")
        nodes.add(FilterNode, plates=2, summary_path=tmp / "filter.json", lag_frames=10)
        recorder = nodes.add(RecorderNode, out=rec, announced_wait_s=5.0,
                             topics=["/legfoot/*", "/diagnostics", "/orthosis/*"])
        controller = nodes.add(OrthosisControllerNode)
        publisher = nodes.plain("bad_input_publisher")

        def publish() -> None:
            try:
                _publish(publisher, BAD)
            except BaseException as exc:  # noqa: BLE001 - reported by the fixture
                failed.append(exc)

        thread = threading.Thread(target=publish, daemon=True)
        thread.start()
        nodes.spin_until(lambda: not thread.is_alive(), 120, "the publisher's stream")
        assert not failed, failed
        nodes.spin_until(lambda: dynamics.done, 30, "the dynamics node's done")
        nodes.spin_for(2.5)  # a diagnostics period after the end, for the recording
        nodes.stop_recorder(recorder)
        ignored = dict(controller.ignored)
        for node in list(nodes.nodes):
            if node is not publisher:
                nodes.finish(node)
    return {"tmp": tmp, "rec": rec, "ignored": ignored}


def test_every_node_lives_through_the_bad_messages_and_ends_cleanly(run):
    """No callback raised (the executor would have raised it in the fixture), every node ended
    with its summary written."""
    for name in ("dynamics.json", "filter.json", "rec/recorder_summary.json"):
        assert json.loads((run["tmp"] / name).read_text()), name
    assert run["ignored"]["no talocrural_flexion effort"] == 1


@pytest.mark.parametrize("node", ["dynamics", "filter"])
def test_each_bad_kind_is_counted_in_the_summary(run, node):
    s = json.loads((run["tmp"] / f"{node}.json").read_text())
    assert s["messages_malformed_by_topic"] == {"markers": 2, "forceplates": 1}
    assert s["frames_screened"] == {screen.MARKER_NON_FINITE: 1, screen.MARKER_BEYOND_BOUND: 1,
                                    screen.PLATE_NON_FINITE: 1, screen.PLATE_BEYOND_BOUND: 1}
    assert s["frames_failed"] == {}


def _recorded(rec: Path, topic: str) -> list:
    from legfoot_ros.recordings.recording import read_recording
    return [m for _, m in read_recording(rec / "recording", topics=[topic]).get(topic, [])]


def test_the_bad_frames_have_no_kinetics_and_nothing_absurd_is_published(run):
    js = _recorded(run["rec"], wire.JOINT_STATES_TOPIC)
    from legfoot_ros.nodes import messages as mm
    by_stamp = {mm.stamp_ns_of(m): np.asarray(m.effort, dtype=float) for m in js}
    stamps = sorted(by_stamp)
    t0 = stamps[0]
    rate = 100.0
    for k in (100, 120, 180, 200):  # the screened frames (the unreadable ones never became frames)
        stamp = min(stamps, key=lambda s: abs((s - t0) * 1e-9 * rate - k))
        assert np.isnan(by_stamp[stamp]).all(), k
    efforts = np.array([e for e in by_stamp.values()])
    assert np.nanmax(np.abs(efforts)) < 300.0  # no spike from a removed value


def test_diagnostics_name_the_kinds(run):
    diags = _recorded(run["rec"], wire.DIAGNOSTICS_TOPIC)
    last = {}
    for m in diags:
        for st in m.status:
            last[st.name] = st
    for name in ("legfoot_dynamics", "legfoot_filter"):
        assert last[name].level == 1
        for kind in (screen.MARKER_NON_FINITE, screen.PLATE_BEYOND_BOUND, "malformed markers"):
            assert kind in last[name].message, last[name].message
    ctl = last["legfoot_orthosis_controller"]
    values = {kv.key: kv.value for kv in ctl.values}
    assert values.get("no talocrural_flexion effort") == "1"
    assert values.get("moment beyond bound") == "1"
    assert int(values.get("stamp not after the previous", "0")) >= 1


def test_the_recorder_counts_what_it_could_not_write(run):
    s = json.loads((run["rec"] / "recorder_summary.json").read_text())
    assert s["skipped"].get(wire.MARKERS_TOPIC, 0) >= 1 or s["skipped"].get(wire.FORCEPLATES_TOPIC, 0) >= 1
    commands = _recorded(run["rec"], "/orthosis/ankle_torque_command/stamped")
    assert commands and all(np.isfinite(m.wrench.torque.y) for m in commands)
