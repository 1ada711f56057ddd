"""The wire contract (``legfoot_ros.wire``): one module for topic names, QoS, frame ids, the
marker cloud layout, the reported joints and the ready/done documents, imported by the nodes,
the recorder, the recording adapter and the launcher. No DDS here: the contract's own values,
that its users take them from it (no topic literal elsewhere), and that its QoS data becomes the
same rclpy and rosbags profiles."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros import wire

ROOT = Path(__file__).resolve().parents[1]


def test_the_contract_imports_without_rclpy():
    """The recording adapter and the launcher use the contract without ROS: importing it (and
    the recording adapter) loads no rclpy module."""
    code = ("import sys, legfoot_ros.wire, legfoot_ros.recordings.recording; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rcl_interfaces')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_topic_names_are_the_graphs_and_valid_ros_names():
    """The names have not changed (another issue moves them to relative names): markers,
    plates, joint states, reactions, segments, done topics; plus the ready topics; every one is
    a valid ROS 2 name and plate_number reads a plate topic back."""
    assert wire.MARKERS_TOPIC == "/legfoot/markers" and wire.MARKERS_FILTERED_TOPIC == "/legfoot/markers/filtered"
    assert wire.JOINT_STATES_TOPIC == "/legfoot/joint_states"
    assert wire.JOINT_STATES_BEST_EFFORT_TOPIC == "/legfoot/joint_states/best_effort"
    assert wire.forceplate_topic(3, "cop_filtered") == "/legfoot/forceplate3/cop/filtered"
    assert [wire.done_topic(r) for r in ("source", "filter", "dynamics")] == [
        "/legfoot/source/done", "/legfoot/filter/done", "/legfoot/dynamics/done"]
    assert wire.READY_TOPICS == tuple(f"/legfoot/{r}/ready" for r in ("source", "filter", "dynamics", "recorder"))
    with pytest.raises(wire.WireError, match="role"):
        wire.ready_topic("controller")
    topics = wire.graph_topics(4)
    for n in range(1, 5):
        for kind in wire.FORCEPLATE_KINDS:
            assert wire.plate_number(wire.forceplate_topic(n, kind)) == n
            assert wire.forceplate_topic(n, kind) in topics
    assert wire.plate_number(wire.MARKERS_TOPIC) is None and wire.plate_number("/legfoot/forceplateX/cop") is None
    from rclpy.validate_full_topic_name import validate_full_topic_name
    for topic in [*topics, *wire.READY_TOPICS]:
        validate_full_topic_name(topic)


def test_qos_is_data_and_becomes_the_same_rclpy_and_rosbags_profiles():
    """Stream topics reliable, volatile, keep last 5000; latched ones reliable, transient local,
    keep last 1; the controller's best effort keep last 1; the rclpy profiles of
    ``nodes._qos`` and the recording's offered profiles are these."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    from legfoot_ros.recordings import recording
    from legfoot_ros.nodes import _qos

    assert wire.topic_qos(wire.MARKERS_TOPIC) == wire.Qos("reliable", "volatile", "keep_last", 5000)
    assert wire.topic_qos(wire.MARKER_LABELS_TOPIC) == wire.LATCHED_QOS == wire.Qos("reliable", "transient_local")
    assert all(wire.topic_qos(t).latched for t in wire.READY_TOPICS + (wire.SOURCE_DONE_TOPIC,))
    assert wire.topic_qos(wire.JOINT_STATES_BEST_EFFORT_TOPIC) == wire.Qos("best_effort", "volatile", depth=1)
    with pytest.raises(wire.WireError, match="reliability"):
        wire.Qos("sometimes", "volatile")
    with pytest.raises(wire.WireError, match="depth"):
        wire.Qos("reliable", "volatile", depth=0)
    p = _qos.stream(123)
    assert (p.reliability, p.durability, p.history, p.depth) == (
        ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, HistoryPolicy.KEEP_LAST, 123)
    p = _qos.latched()
    assert (p.reliability, p.durability, p.depth) == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL, 1)
    assert _qos.control().reliability == ReliabilityPolicy.BEST_EFFORT
    from legfoot_ros.recordings.rosbag2_mcap import qos_profile_v9
    assert recording._QOS_LATCHED is wire.LATCHED_QOS and recording._QOS_STREAM is wire.RECORDED_STREAM_QOS
    latched = qos_profile_v9(recording._QOS_LATCHED)
    assert (latched["durability"], latched["reliability"], latched["depth"]) == ("transient_local", "reliable", 1)
    assert qos_profile_v9(recording._QOS_STREAM)["depth"] == wire.RECORDED_STREAM_QOS.depth
    assert recording.LATCHED_TOPICS is wire.LATCHED_TOPICS


def test_cloud_layout_labels_and_joints():
    """The cloud's fields and point dtype agree, and are what nodes.messages builds; the labels
    text round-trips; the reported joints are DOF_NAMES; the segment order is the model's."""
    from legfoot_ros.core.conventions import DOF_NAMES
    from legfoot_ros.core.model import BODY_STRUCTURE
    from legfoot_ros.nodes import messages as mm

    dt = wire.CLOUD_POINT_DTYPE
    assert [(n, o) for n, o, _, _ in wire.CLOUD_FIELDS] == [(n, dt.fields[n][1]) for n in dt.names]
    assert wire.CLOUD_POINT_STEP == 16
    cloud = mm.cloud_from_markers(np.zeros((2, 3)), 0)
    assert [(f.name, f.offset, f.datatype, f.count) for f in cloud.fields] == list(wire.CLOUD_FIELDS)
    assert cloud.point_step == wire.CLOUD_POINT_STEP and cloud.header.frame_id == wire.LAB_FRAME == "lab"
    text = wire.labels_text(["right/M1", "left/M1"])
    assert json.loads(text) == {"labels": ["right/M1", "left/M1"], "frame_id": "lab"}
    assert wire.parse_labels_text(text) == (["right/M1", "left/M1"], "lab")
    with pytest.raises(wire.WireError):
        wire.parse_labels_text("not json")
    assert wire.leg_labels(["right"])[0] == "right/M1" and len(wire.leg_labels(["right", "left"])) == 26
    assert wire.REPORTED_JOINTS is DOF_NAMES and wire.DOF_NAMES is DOF_NAMES
    assert wire.REACTION_JOINTS[-1] == "knee" and len(wire.REACTION_JOINTS) == 5
    assert wire.SEGMENT_BODIES == tuple(BODY_STRUCTURE)


def test_row_clouds_plates_and_reactions():
    """The two row clouds share one layout rule and keep their fields: the plate cloud exactly as
    before (force, COP, free moment float64 at 0..64, uint32 plate at 72, 80-byte points), the
    reactions cloud x, y, z, force, moment float64 at 0..64 and uint32 joint at 72, 80 bytes;
    each dtype agrees with its fields. The reactions cloud is a dynamics output in every list the
    graph is built from (and the recorder's readiness waits for it); the per-joint topics stay in
    the contract. reaction_rows puts the foot joints' force with zero moment and the knee's force
    and moment in REACTION_JOINTS order."""
    plate = (*((n, 8 * i, 8, 1) for i, n in enumerate(("force_x", "force_y", "force_z", "x", "y", "z", "free_moment_x",
                                                       "free_moment_y", "free_moment_z"))), ("plate", 72, 6, 1))
    assert wire.PLATE_CLOUD_FIELDS == plate and wire.PLATE_POINT_STEP == 80
    reactions = (*((n, 8 * i, 8, 1) for i, n in enumerate(("x", "y", "z", "force_x", "force_y", "force_z", "moment_x",
                                                           "moment_y", "moment_z"))), ("joint", 72, 6, 1))
    assert wire.REACTION_CLOUD_FIELDS == reactions and wire.REACTION_POINT_STEP == 80
    for fields, dt in ((wire.PLATE_CLOUD_FIELDS, wire.PLATE_POINT_DTYPE),
                       (wire.REACTION_CLOUD_FIELDS, wire.REACTION_POINT_DTYPE)):
        assert [(n, o) for n, o, _, _ in fields] == [(n, dt.fields[n][1]) for n in dt.names]
        assert [dt.fields[n][0].str for n in dt.names] == ["<f8"] * 9 + ["<u4"]
    assert wire.REACTIONS_TOPIC == "/legfoot/reactions"
    assert wire.graph_topics(2)[wire.REACTIONS_TOPIC] == wire.dynamics_outputs()[wire.REACTIONS_TOPIC] == \
        wire.POINT_CLOUD2
    assert wire.leg_topics(["left"])["/legfoot/left/reactions"] == wire.POINT_CLOUD2
    assert wire.REACTIONS_TOPIC in wire.RECORDED_OUTPUTS
    assert all(wire.reaction_topic(j) in wire.graph_topics(0) for j in wire.REACTION_JOINTS)
    centres, feet = np.arange(15.0).reshape(5, 3), -np.arange(12.0).reshape(4, 3)
    rows = wire.reaction_rows(centres, feet, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    assert rows.tolist() == [[*centres[j], *feet[j], 0.0, 0.0, 0.0] for j in range(4)] + [
        [*centres[4], 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]]
    batch = wire.reaction_rows(np.stack([centres] * 3), np.stack([feet] * 3), np.ones((3, 3)), np.zeros((3, 3)))
    assert batch.shape == (3, 5, 9)
    with pytest.raises(wire.WireError, match=r"reaction_forces_n: expected shape \(4, 3\)"):
        wire.reaction_rows(centres, np.zeros((5, 3)), np.zeros(3), np.zeros(3))


def test_ready_documents():
    """A ready document names its role, node and process, says ready or not, and lists the
    inputs matched and still waited for; parse_ready refuses anything else."""
    doc = wire.parse_ready(wire.ready_text("recorder", "legfoot_recorder", ready=False,
                                           inputs={wire.JOINT_STATES_TOPIC: 0}, waiting_for=[wire.JOINT_STATES_TOPIC],
                                           topics=40))
    assert doc["role"] == "recorder" and doc["ready"] is False and doc["waiting_for"] == [wire.JOINT_STATES_TOPIC]
    assert doc["inputs"] == {wire.JOINT_STATES_TOPIC: 0} and doc["topics"] == 40 and isinstance(doc["pid"], int)
    for bad in ("x", json.dumps({"role": "nobody", "ready": True}), json.dumps({"role": "filter", "ready": "yes"})):
        with pytest.raises(wire.WireError):
            wire.parse_ready(bad)


def _string_literals(path: Path) -> list[tuple[int, str]]:
    """The string constants of a module that are not docstrings (f-string parts included)."""
    tree = ast.parse(path.read_text())
    docs = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                docs.add(id(first.value))
    # attribute docstrings (a string expression after an assignment) are documentation too
    for node in ast.walk(tree):
        for field in ("body", "orelse", "finalbody"):
            stmts = getattr(node, field, None)
            for stmt in stmts if isinstance(stmts, list) else []:
                if isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant):
                    docs.add(id(stmt.value))
    return [(n.lineno, n.value) for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs]


def test_no_topic_literal_outside_the_contract():
    """Every "/legfoot/..." (and "/diagnostics") a node, the recorder, the readers, the
    launcher or a benchmark uses comes from the contract: no such string literal in their code
    (docstrings aside), only in legfoot_ros/wire/__init__.py."""
    # only a file whose text holds the names can hold such a literal (an implicit concatenation
    # "/leg" "foot/..." aside): the others are not parsed
    files = [p for p in sorted((ROOT / "legfoot_ros").rglob("*.py")) + sorted((ROOT / "benchmarks").glob("*.py"))
             if p != ROOT / "legfoot_ros" / "wire" / "__init__.py"
             and any(name in p.read_text() for name in ("/legfoot", "/diagnostics"))]
    found = [f"{p.relative_to(ROOT)}:{line}: {text!r}" for p in files for line, text in _string_literals(p)
             if "/legfoot/" in text or text.startswith("/legfoot") or text == "/diagnostics"]
    assert not found, "\n".join(found)


def test_the_launchers_do_not_read_the_nodes_logs():
    """Readiness and the end of a run come through ROS (ready and done topics, graph API): the
    launchers hold no log-text polling: no text they would look for in a node's log ("ready",
    "matched", "done:"), no reading of a log file, no wait_ready/wait_matched of old."""
    for name in ("cli/replay.py", "cli/live.py", "run/runner.py"):
        path = ROOT / "legfoot_ros" / name
        source = path.read_text()
        for line, text in _string_literals(path):  # the phrases once looked for: ready, publisher matched: T, done:
            low = text.lower().strip()
            assert low != "ready" and not any(w in low for w in ("publisher matched", "ready:")), \
                f"{name}:{line}: {text!r}"
            assert not (low.startswith("done:") or " done:" in low or '"done:' in low), \
                f"{name}:{line}: {text!r}"
        assert "wait_matched" not in source and "def wait_ready" not in source and " _read(" not in source
        tree = ast.parse(source)
        for node in ast.walk(tree):  # no .read_text() / open() of a path built with ".log"
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "read_text":
                assert ".log" not in ast.unparse(node.func.value), f"{name}:{node.lineno}: {ast.unparse(node)}"


def test_labels_carry_the_plate_outlines():
    """The latched labels document carries the plates' corners when the source knows them (the
    plate-to-foot rule needs them in every path), round trips them, and reads as before without."""
    from legfoot_ros import wire
    corners = [[[0.0, 0.0, 0.0], [0.6, 0.0, 0.0], [0.6, 0.4, 0.0], [0.0, 0.4, 0.0]], None]
    text = wire.labels_text(["right/M1"], plate_outlines=corners)
    assert wire.parse_labels_text(text) == (["right/M1"], "lab")
    assert wire.plate_outlines_of(text) == corners
    assert wire.plate_outlines_of(wire.labels_text(["right/M1"])) is None
