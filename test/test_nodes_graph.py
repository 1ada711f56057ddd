"""The node graph as separate processes on Fast DDS (this machine only): marker source ->
filter (fixed lag) -> dynamics, with the recorder, replaying a shared real trial."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rehazenter_2014001"
pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason=f"shared data not found at {DATA}")
LAG = 10


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(100 + os.getpid() % 100)
    return env


def _node(module: str, *params: str, log: Path) -> subprocess.Popen:
    args = [sys.executable, "-m", f"legfoot_ros.nodes.{module}", "--ros-args"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env=_env(), stdout=open(log, "w"), stderr=subprocess.STDOUT, start_new_session=True)


def test_replay_through_filter_and_dynamics(tmp_path):
    """Every frame the source plays reaches the dynamics node through the fixed-lag filter (the
    filter flushes its last 10 frames when the source says it is done), the dynamics node
    publishes a joint state for every frame it completes (its own counts), the recorder's bag
    reads back with every source frame, and the moments are physical: peak plantarflexion
    0.8-1.5 N·m/kg for this slow walker."""
    from legfoot_ros.cli import main

    subject = tmp_path / "subject.yaml"
    assert main(["calibrate", str(DATA / "2014001_ST.c3d"), "--markers", "rehazenter_2014001", "--side", "right",
                 "--mass", "67", "--height", "1.655", "--out", str(subject)]) == 0
    summary = tmp_path / "dynamics.json"
    procs = [
        _node("dynamics", f"subject:={subject}", "plates:=2", f"summary_path:={summary}", log=tmp_path / "dyn.log"),
        _node("filter", "plates:=2", "mode:=fixed_lag", f"lag_frames:={LAG}", log=tmp_path / "filter.log"),
        _node("recorder", f"out:={tmp_path / 'rec'}", log=tmp_path / "rec.log"),
    ]
    try:
        from legfoot_ros.cli_replay import wait_ready
        wait_ready([tmp_path / "dyn.log", tmp_path / "filter.log"])
        time.sleep(1.5)  # discovery on loopback
        src = subprocess.run([sys.executable, "-m", "legfoot_ros.nodes.marker_source", "--ros-args",
                              "-p", f"input:={DATA / '2014001_C1_01.c3d'}", "-p", "markers:=rehazenter_2014001",
                              "-p", "rate:=1.0", "-p", "wait_for_subscribers:=2", "-p", "exit_when_done:=true"],
                             env=_env(), capture_output=True, text=True, timeout=120)
        assert src.returncode == 0, src.stdout + src.stderr
        time.sleep(6.0)  # let the recorder drain its queues before it is stopped
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
    stats = json.loads(summary.read_text())
    frames = 387
    assert stats["frames_in"] == frames  # the filter flushes its last LAG frames when the source is done
    assert stats["frames_out"] == frames - 2  # the first and the last frame lack a neighbour for derivatives
    assert stats["stamp_gaps"] == 0 and stats["incomplete_frames"] == 0
    assert stats["joint_states_published"] == stats["frames_out"] - stats["frames_without_kinetics"]
    peak = stats["peak_moments_nm"]["talocrural_flexion"] / 67.0
    assert 0.8 < peak < 1.5
    from legfoot_ros.adapters.recording import read_recording
    rec = read_recording(tmp_path / "rec" / "recording")  # a valid bag (its completeness: test_nodes_source_recorder)
    assert len(rec["/legfoot/markers"]) == frames and rec["/legfoot/markers/labels"]


def test_legfoot_replay_of_the_bundled_sample(tmp_path, monkeypatch):
    """'legfoot replay' runs the four nodes as separate processes on the bundled synthetic
    sample: every frame passes the filter and reaches the dynamics node, and the output folder
    has the recording, the rerun file and the summary."""
    from legfoot_ros.cli import main

    root = Path(__file__).resolve().parents[1]
    for k, v in _env().items():
        monkeypatch.setenv(k, v)
    out = tmp_path / "replay"
    assert main(["replay", str(root / "bags" / "synthetic_walk.tsv"), "--markers",
                 str(root / "config" / "markers" / "legfoot_synthetic.yaml"), "--static",
                 str(root / "bags" / "synthetic_static.tsv"), "--out", str(out), "--rate", "3"]) == 0
    doc = json.loads((out / "summary.json").read_text())
    frames = 331
    assert doc["filter_node"]["frames_in"] == frames
    assert doc["filter_node"]["frames_out"] == frames
    assert doc["dynamics_node"]["frames_in"] == frames
    assert doc["dynamics_node"]["joint_states_published"] > 0
    assert (out / "recording" / "metadata.yaml").exists() and (out / "legfoot.rrd").stat().st_size > 0
