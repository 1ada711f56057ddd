"""A node that stops responding is dead to the launcher (issue #23 point 7): SIGSTOP of the dynamics
node while the trial plays. Its heartbeat (its ready document, every ``wire.HEARTBEAT_PERIOD_S``)
stops; ``HEARTBEAT_TIMEOUT_S`` later the launcher says so in one line, kills it and restarts it as
it restarts a node that died; the run ends soon after the trial with the gap counted as lost
(exit 1). Before, the stopped node went unnoticed: never continued, the run ended after 132 s with
"did not say done". The kill is then a dead node's (SIGKILL, exit -9; a node killed by hand takes
the same path): the restarted node picks up the stream, the recording stays valid, and every
frame has a joint state or is counted missing."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros import wire
from legfoot_ros.recordings.recording import read_recording
from support import mcap_counts, ros_domain

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] not in ("Z", "X")
    except OSError:
        return False


def test_a_stopped_dynamics_node_is_killed_and_restarted(tmp_path, monkeypatch, capsys):
    from legfoot_ros.nodes._watch import HEARTBEAT_TIMEOUT_S, GraphWatch

    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain()))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out = tmp_path / "replay"
    result: dict[str, object] = {}

    def run() -> None:
        from legfoot_ros.cli import main
        result["status"] = main(["replay", str(BAGS / "synthetic_walk"), "--markers", "legfoot_synthetic",
                                 "--static", str(BAGS / "synthetic_static.tsv"), "--out", str(out), "--rate", "0.25",
                                 "--no-rrd", "--lag-ms", "50"])

    watch = GraphWatch(os.environ, name="test_watch")  # the source's state on its ready topic
    thread = threading.Thread(target=run)
    pid = None
    try:
        thread.start()
        end = time.monotonic() + 90
        while time.monotonic() < end and (watch.ready.get("source") or {}).get("state") != "playing":
            watch.spin(0.02)
        watch.close()
        time.sleep(0.5)  # 0.1 s of the trial played (13 s at 0.25x: the restarted node gets its last frames)
        pid = json.loads((out / "logs" / "pids.json").read_text())["dynamics"]
        os.kill(pid, signal.SIGSTOP)
        t_stop = time.monotonic()
        thread.join(timeout=75)
        took = time.monotonic() - t_stop
        assert not thread.is_alive(), "the run did not end within 75 s of the stop"
    finally:
        if pid is not None and _alive(pid):
            os.kill(pid, signal.SIGKILL)  # never leave it stopped
        thread.join(timeout=120)
    err = capsys.readouterr().err
    assert result["status"] == 1, err  # frames were lost while it was stopped: the exit status says so
    assert not _alive(pid) and (out / "summary.json").is_file(), err
    doc = json.loads((out / "summary.json").read_text())
    (dead,) = doc["unresponsive"]
    assert dead["node"] == "dynamics" and dead["pid"] == pid
    # over the limit when it was killed; the summary rounds to ms (5.0004 s is written 5.0, seen on CI)
    assert HEARTBEAT_TIMEOUT_S <= dead["silent_s"] < HEARTBEAT_TIMEOUT_S + 3.0
    assert [r["node"] for r in doc["restarts"]] == ["dynamics"] and doc["restarts"][0]["exit_status"] == -9
    line = [ln for ln in err.splitlines() if "stopped responding" in ln]
    assert len(line) == 1 and "dynamics node" in line[0] and f"pid {pid}" in line[0], err
    assert doc["frames_missing"]["frames"] > 0
    assert doc["losses"]["frames without a joint state"] == doc["frames_missing"]["frames"]
    assert took < 45.0  # the trial's 13 s, a restart and the stop on a loaded machine; not 132 s
    frames = doc["source_node"]["marker_frames"]
    gap = doc["frames_missing"]
    assert frames == 331 and gap["frames"] < frames and gap["runs"]  # upstream of the kill: untouched
    last_s = gap["runs"][0][1]
    js = read_recording(out / "recording", topics=[wire.JOINT_STATES_TOPIC])[wire.JOINT_STATES_TOPIC]
    stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in js])
    assert len(stamps) == frames - gap["frames"]                   # every frame: a joint state or counted missing
    assert np.any((stamps - stamps.min()) * 1e-9 > last_s)          # the restarted node produced the rest
    assert mcap_counts(out / "recording")[wire.JOINT_STATES_TOPIC] == len(stamps)  # valid for the plain reader
