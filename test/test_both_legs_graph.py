"""Both legs at once: one dynamics node per leg, in ``/legfoot/right`` and ``/legfoot/left``
(``wire.leg_topic``), each reading the graph's markers and plates from ``/legfoot``
(``inputs_namespace``) and publishing its own joint states, reactions and segments under its
namespace; the recorder (``legs``) writes both legs' topics and waits for both legs' done
documents. Each leg's moments equal ``legfoot process`` of that leg alone. The nodes run in this
process on one executor; ``legfoot replay --side both`` as a graph of processes is
test_nodes_graph's transport test."""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros import wire
from legfoot_ros.core.conventions import DOF_NAMES
from inprocess import Nodes
from support import DATA

TRIAL = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"
LAG = 90  # frames: as test_core_leg's long lag, the stream's smoother sees each load segment end first

pytestmark = pytest.mark.skipif(not TRIAL.is_file(), reason=f"shared trial {TRIAL} not present")


def _subject(tmp: Path, side: str) -> Path:
    """The leg's subject file as ``legfoot replay`` makes it without --static (``calibrate_subject``)."""
    from legfoot_ros.cli.replay import calibrate_subject

    path = tmp / f"subject_{side}.yaml"
    args = argparse.Namespace(static=None, input=TRIAL, markers="chiba_msfoot", side=side, mass_kg=None,
                              height_m=None, command="replay")
    calibrate_subject(args, path)
    return path


def _offline(tmp: Path, side: str) -> tuple[np.ndarray, float]:
    from legfoot_ros.cli import main

    out = tmp / f"process_{side}"
    assert main(["process", str(TRIAL), "--markers", "chiba_msfoot", "--side", side, "--out", str(out),
                 "--no-recording", "--no-report", "--no-rrd"]) == 0
    rows = list(csv.DictReader(open(out / "results.csv")))
    rate = json.loads((out / "summary.json").read_text())["rate_hz"]
    return np.array([[float(r[f"{d}_moment_nm"] or "nan") for d in DOF_NAMES] for r in rows]), rate


def _moments(recording: Path, topic: str, rate: float, n: int) -> np.ndarray:
    """Winter moments (n, 7) by frame index from the joint states of ``topic`` (-effort)."""
    from legfoot_ros.recordings.recording import read_recording

    js = read_recording(recording, topics=[topic])[topic]
    st = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in js], dtype=np.int64)
    k = np.round((st - st.min()) * 1e-9 * rate).astype(int)
    out = np.full((n, 7), np.nan)
    out[k] = np.array([-np.asarray(m.effort, dtype=float) for _, m in js])
    return out


def test_two_dynamics_nodes_one_per_leg_each_give_their_legs_moments(tmp_path):
    from legfoot_ros.files.plate_inventory import input_plates

    plates = input_plates(TRIAL).count
    subjects = {side: _subject(tmp_path, side) for side in ("right", "left")}
    from legfoot_ros.nodes.dynamics import DynamicsNode
    from legfoot_ros.nodes.marker_source import MarkerSourceNode
    from legfoot_ros.nodes.recorder import RecorderNode

    out = tmp_path / "rec"
    legs_ready = [wire.leg_topic(wire.JOINT_STATES_TOPIC, s) for s in subjects]
    with Nodes() as nodes:
        recorder = nodes.add(RecorderNode, namespace=wire.NAMESPACE, out=out, legs=list(subjects),
                             ready_when_matched=legs_ready, announced_wait_s=20.0)
        legs = {side: nodes.add(DynamicsNode, namespace=f"{wire.NAMESPACE}/{side}", subject=subject, plates=plates,
                                mode="fixed_lag", lag_frames=LAG, inputs_namespace=wire.NAMESPACE,
                                summary_path=tmp_path / f"dynamics_{side}.json", reaction_topics=side == "left")
                for side, subject in subjects.items()}
        source = nodes.add(MarkerSourceNode, namespace=wire.NAMESPACE, input=TRIAL, markers="chiba_msfoot", rate=3.0,
                           wait_for_subscribers=3, exit_when_done=True)
        nodes.spin_until(lambda: source.finished, 120, "the source's end")
        nodes.finish(source)
        nodes.spin_until(lambda: all(leg.done for leg in legs.values()), 60, "both dynamics nodes' done")
        nodes.stop_recorder(recorder)
        for leg in legs.values():
            nodes.finish(leg)
    summary = json.loads((out / "recorder_summary.json").read_text())
    assert not summary["errors"], summary["errors"]
    for side in subjects:
        topic = wire.leg_topic(wire.JOINT_STATES_TOPIC, side)
        assert summary["legs_announced"][side] == summary["written"][topic] > 500, (side, summary["written"])
        # the reactions cloud per solved frame; the left leg's node was asked for the per-joint wrenches too
        dyn = json.loads((tmp_path / f"dynamics_{side}.json").read_text())
        clouds = summary["written"][wire.leg_topic(wire.REACTIONS_TOPIC, side)]
        assert clouds == dyn["frames_with_kinetics"] > 100, (side, summary["written"])
        per_joint = [summary["written"].get(wire.leg_topic(wire.reaction_topic(j), side), 0) for j in wire.REACTION_JOINTS]
        assert per_joint == [clouds if side == "left" else 0] * len(wire.REACTION_JOINTS), (side, per_joint)
        assert summary["written"][wire.leg_topic(wire.SEGMENTS_TOPIC, side)] > 100
    assert wire.JOINT_STATES_TOPIC not in summary["written"]  # no node in the graph's own namespace published
    for side in subjects:
        offline, rate = _offline(tmp_path, side)
        ours = _moments(out / "recording", wire.leg_topic(wire.JOINT_STATES_TOPIC, side), rate, len(offline))
        both = np.isfinite(ours).all(axis=1) & np.isfinite(offline).all(axis=1)
        assert both.sum() > 100, side
        rel = np.sqrt(np.mean((ours[both] - offline[both]) ** 2, axis=0)) / np.max(np.abs(offline[both]), axis=0)
        print(f"{side}: {int(both.sum())} frames; RMS/peak % " + " ".join(f"{100 * r:.3f}" for r in rel), file=sys.stderr)
        assert np.all(rel <= 0.01), (side, dict(zip(DOF_NAMES, rel.round(4))))


def test_replay_side_both_with_one_legs_subject_file_is_refused(tmp_path, capsys):
    """``legfoot replay --side both`` runs a dynamics node per leg, each calibrated from the trial
    (test_nodes_graph's transport test replays so); with --subject (one leg's model) it is
    refused before anything starts."""
    from legfoot_ros.cli import main

    assert main(["replay", str(TRIAL), "--markers", "chiba_msfoot", "--side", "both", "--subject",
                 str(tmp_path / "s.yaml"), "--out", str(tmp_path / "x")]) == 1
    assert "a subject file holds one leg" in capsys.readouterr().err
    assert not (tmp_path / "x" / "logs" / "pids.json").exists()  # no node started
