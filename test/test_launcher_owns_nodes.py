"""The launcher owns its nodes (issue #15 point 6): ``legfoot replay`` of the bundled sample run as
a user runs it, in a process of its own, then stopped by a signal. Its nodes (their pids are in
DIR/logs/pids.json) do not outlive it whatever ends it; SIGINT and SIGHUP stop the graph as at the
end of the trial (summary written, recording readable, exit 128 + the signal's number, one line);
a node whose launcher is gone ends by itself. (A run refuses to start while nodes of another run
are alive on its domain: test_run_claim, in process.)"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from legfoot_ros import wire
from support import alive, ros_domain

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"
GONE_S = 5.0
"""How soon after the launcher ends its nodes must be gone."""


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "ROS_DOMAIN_ID": str(ros_domain())}


def _replay(out: Path, env: dict[str, str], rate: float = 0.2) -> subprocess.Popen:
    """A slow replay (rate 0.2); a short lag (50 ms) so that its first second of playing has
    joint states out, also when the launcher is killed and nothing is flushed."""
    return subprocess.Popen([sys.executable, "-m", "legfoot_ros.cli", "replay", str(BAGS / "synthetic_walk"),
                             "--markers", "legfoot_synthetic", "--static", str(BAGS / "synthetic_static.tsv"),
                             "--out", str(out), "--rate", str(rate), "--no-rrd", "--lag-ms", "50"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _pids(out: Path) -> dict[str, int]:
    path = out / "logs" / "pids.json"
    try:
        return json.loads(path.read_text()) if path.exists() else {}
    except ValueError:  # being written
        return {}


def _wait_playing(proc: subprocess.Popen, out: Path, started: dict[str, int], timeout_s: float = 90.0) -> dict[str, int]:
    """The run's pids once the source has played for a second (its log says it plays: the test's
    own clock, the launcher does not read logs)."""
    end = time.monotonic() + timeout_s
    log = out / "logs" / "source.log"
    while "source" not in _pids(out) or not log.exists() or ": playing" not in log.read_text(errors="replace"):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, "the source did not start"
        time.sleep(0.1)
    time.sleep(1.0)
    started.update(_pids(out))
    return _pids(out)


def _survivors(pids: dict[str, int], within_s: float = GONE_S) -> dict[str, int]:
    end = time.monotonic() + within_s
    while True:
        left = {name: pid for name, pid in pids.items() if alive(pid)}
        if not left or time.monotonic() > end:
            return left
        time.sleep(0.1)


@pytest.fixture
def started():
    """The pids a test's launcher started (``_wait_playing`` adds them): none is left running
    after the test, whatever it asserted."""
    pids: dict[str, int] = {}
    yield pids
    for pid in pids.values():
        if alive(pid):
            os.kill(pid, signal.SIGKILL)


def _joint_states(out: Path) -> int:
    from legfoot_ros.recordings.recording import read_recording
    return len(read_recording(out / "recording", topics=[wire.JOINT_STATES_TOPIC])[wire.JOINT_STATES_TOPIC])


def test_the_nodes_end_with_their_launcher_however_it_ends(tmp_path, started):
    """Two replays at once, each on a ROS domain of its own, while their trials play:

    * Ctrl-C (SIGINT; a closed terminal, SIGHUP, is the same stop request in the same runner:
      test_live_graph's live moments case): the nodes are stopped in order, every one of them is
      gone, the summary says what stopped the run, the recording reads back with the frames
      played, the exit status is 128 + the signal and stderr has one line about it, no traceback;
    * SIGKILL of the other launcher (nothing of it runs to clean up): each of its nodes gets its
      parent-death signal and stops as on SIGINT within a few seconds; the recorder still closes
      its bag.

    Meanwhile the fallback of the parent-death signal: a node started by a launcher (its pid in
    the environment) that is not its parent any more ends cleanly on its own (exit 0, its summary
    written) instead of running on."""
    from legfoot_ros.nodes._parent import LAUNCHER_PID_ENV

    summary = tmp_path / "filter_summary.json"
    orphan = subprocess.Popen([sys.executable, "-m", "legfoot_ros.nodes.filter", "--ros-args", "-p", "plates:=2",
                               "-p", f"summary_path:={summary}"], env={**_env(), LAUNCHER_PID_ENV: "1"},
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    started["orphan"] = orphan.pid  # started "by" pid 1: its parent is this process
    outs = {"stopped": tmp_path / "stopped", "killed": tmp_path / "killed"}
    procs = {run: _replay(out, _env()) for run, out in outs.items()}
    pids = {}
    for run, proc in procs.items():
        mine: dict[str, int] = {}
        pids[run] = _wait_playing(proc, outs[run], mine)
        started.update({f"{run}_{name}": pid for name, pid in mine.items()})
    procs["stopped"].send_signal(signal.SIGINT)
    procs["killed"].kill()
    _stdout, stderr = procs["stopped"].communicate(timeout=60)
    procs["killed"].communicate(timeout=10)

    out = outs["stopped"]
    assert procs["stopped"].returncode == 128 + signal.SIGINT, stderr
    assert "Traceback" not in stderr and "stopped by SIGINT" in stderr, stderr
    assert _survivors(pids["stopped"], 1.0) == {}
    doc = json.loads((out / "summary.json").read_text())
    assert doc["stopped_by"] == "SIGINT" and doc["interrupted"] is True
    played = doc["source_node"].get("marker_frames")
    assert played and _joint_states(out) > 0

    out = outs["killed"]
    assert _survivors(pids["killed"]) == {}
    assert (out / "recording" / "metadata.yaml").is_file()
    assert _joint_states(out) > 0
    assert orphan.wait(timeout=60) == 0 and summary.is_file()
