"""Faults of a run, in one replay (issue #23 points 1, 4 and 7).

Two ``legfoot replay`` runs started at the same moment on one ROS domain: one runs, the other is
refused at once (exit 2, one line naming the first run's pid, its --out and the domain) before
any node of it starts. Before, both failed, one after 65 s of "nodes not ready" without naming
the other, or the second's nodes joined the first's graph.

In the run that runs, the recorder is killed (``kill -9`` of its pid from logs/pids.json). The
launcher used to say "lost nothing", "missing None" and exit 0 over an unreadable bag. It restarts
it like the other stages, into a segment of its own (``recording.1``), counts the frames without
a joint state across both recordings, and names ``legfoot recording recover`` for the one left
unfinished.

Then the dynamics node stops responding (SIGSTOP). Its heartbeat (its ready document, every
``wire.HEARTBEAT_PERIOD_S``) stops; ``HEARTBEAT_TIMEOUT_S`` later the launcher says so in one
line, kills it and restarts it as it restarts a node that died. Before, the stopped node went
unnoticed: never continued, the run ended after 132 s with "did not say done". The run exits 1
(frames were lost), every frame has a joint state in one of the recordings or is counted
missing."""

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

from legfoot_ros import wire
from support import alive, mcap_counts, ros_domain

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "bags" / "synthetic_walk"
REFUSED_WITHIN_S = 8.0
"""A refusal comes before the run reads its input: the interpreter's start and the imports only."""


def _joint_state_stamps(bag: Path) -> set[int]:
    from legfoot_ros.recordings.recording import read_recording
    msgs = read_recording(bag, topics=[wire.JOINT_STATES_TOPIC]).get(wire.JOINT_STATES_TOPIC, [])
    return {m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in msgs}


def test_two_runs_one_refused_and_the_recorder_killed_and_the_dynamics_node_stopped_in_the_other(tmp_path):
    """The bundled sample at 0.2x (331 frames at 100 Hz, about 16.5 s), started twice at once:
    the second to claim the domain is refused within ``REFUSED_WITHIN_S``, having made nothing.
    2.5 s after the other's source starts playing its recorder is killed (SIGKILL; a restarted
    recorder takes 2-5 s to hear the graph again on a loaded machine), 0.5 s later its dynamics
    node is stopped (SIGSTOP). The launcher restarts the recorder into ``recording.1``, names
    the dynamics node as stopped once, kills it (silent for the heartbeat's limit, not much
    more) and restarts it, which computes the trial's last frames. The summary lists both
    restarts, the first bag as unfinished, and frames without a joint state (the gaps and the
    torn tail) counted over both recordings: once the first is recovered, the joint states of
    the two plus the frames counted missing are every frame the source played. The run exits
    1, its lost line naming ``legfoot recording recover DIR/recording``; recovered, the first
    bag holds the frames before the kill without a gap, for rosbags and the plain mcap reader."""
    from legfoot_ros.cli import main
    from legfoot_ros.nodes._watch import HEARTBEAT_TIMEOUT_S, GraphWatch

    subject = tmp_path / "subject.yaml"
    assert main(["calibrate", str(ROOT / "bags" / "synthetic_static.tsv"), "--markers", "legfoot_synthetic",
                 "--side", "right", "--out", str(subject)]) == 0
    env = {**os.environ, "PYTHONPATH": str(ROOT), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "ROS_DOMAIN_ID": str(ros_domain()), "LEGFOOT_CLAIM_DIR": str(tmp_path / "claims")}
    outs = [tmp_path / "a", tmp_path / "b"]
    printed = [(tmp_path / f"{o.name}.out", tmp_path / f"{o.name}.err") for o in outs]
    watch = GraphWatch(env, name="test_watch")  # the running source's state on its ready topic
    t0 = time.monotonic()
    procs = []
    for out, (so, se) in zip(outs, printed):
        with open(so, "w") as fo, open(se, "w") as fe:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "legfoot_ros.cli", "replay", str(SAMPLE), "--markers", "legfoot_synthetic",
                 "--subject", str(subject), "--out", str(out), "--rate", "0.2", "--lag-ms", "50", "--no-rrd",
                 "--late-ms", "60000"],
                env=env, stdout=fo, stderr=fe, start_new_session=True))
    ended: dict[int, float] = {}

    def poll() -> None:
        for i, p in enumerate(procs):
            if i not in ended and p.poll() is not None:
                ended[i] = time.monotonic() - t0

    stopped = None
    try:
        while time.monotonic() - t0 < 60 and (watch.ready.get("source") or {}).get("state") != "playing":
            watch.spin(0.02)
            poll()
        watch.close()
        while not ended and time.monotonic() - t0 < 60:
            time.sleep(0.05)
            poll()
        assert len(ended) == 1, f"expected one run refused and one running, ended: {ended}"
        (loser,) = ended
        winner = 1 - loser
        time.sleep(2.5)  # past a chunk period (1 s): the first bag holds frames
        pids = json.loads((outs[winner] / "logs" / "pids.json").read_text())
        os.kill(pids["recorder"], signal.SIGKILL)
        time.sleep(0.5)
        stopped = pids["dynamics"]
        os.kill(stopped, signal.SIGSTOP)
        t_stop = time.monotonic()
        procs[winner].wait(timeout=90)
        took = time.monotonic() - t_stop
    finally:
        watch.close()
        if stopped is not None and alive(stopped):
            os.kill(stopped, signal.SIGKILL)  # never leave it stopped
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
    out_text, err_text = ([p.read_text() for p in pair] for pair in zip(*printed))

    # the refused run
    assert procs[loser].returncode == 2 and ended[loser] < REFUSED_WITHIN_S, (ended, err_text[loser])
    (line,) = err_text[loser].strip().splitlines()
    assert line.startswith("legfoot replay: refused: ") and f"ROS domain {env['ROS_DOMAIN_ID']}" in line
    assert f"pid {procs[winner].pid} " in line and f"--out {outs[winner]}" in line
    assert not (outs[loser] / "logs").exists()  # refused before anything of the run was made

    # the run whose recorder was killed and whose dynamics node stopped
    assert procs[winner].returncode == 1, err_text[winner]  # frames were lost: the exit status says so
    assert took < 45.0  # the trial's 16.5 s and the restarts on a loaded machine; not 132 s
    out = outs[winner]
    doc = json.loads((out / "summary.json").read_text())
    assert sorted((r["node"], r["exit_status"]) for r in doc["restarts"]) == [("dynamics", -9), ("recorder", -9)]
    (dead,) = doc["unresponsive"]
    assert dead["node"] == "dynamics" and dead["pid"] == stopped and not alive(stopped)
    # over the limit when it was killed; the summary rounds to ms (5.0004 s is written 5.0, seen on CI)
    assert HEARTBEAT_TIMEOUT_S <= dead["silent_s"] < HEARTBEAT_TIMEOUT_S + 3.0
    said = [ln for ln in err_text[winner].splitlines() if "stopped responding" in ln]
    assert len(said) == 1 and "dynamics node" in said[0] and f"pid {stopped}" in said[0], err_text[winner]
    first, second = out / "recording", out / "recording.1"
    segs = {s["path"]: s["state"] for s in doc["recorder_segments"]["segments"]}
    assert segs == {str(first): "unfinished", str(second): "complete"}
    missing = doc["frames_missing"]["frames"]
    played = doc["source_node"]["marker_frames"]
    assert played == 331 and isinstance(missing, int) and 0 < missing < played
    assert doc["losses"]["frames without a joint state"] == missing
    hint = f"legfoot recording recover {first}"
    assert any(hint in k for k in doc["losses"]), doc["losses"]
    assert hint in out_text[winner]                              # the lost line names it
    assert doc["losses"].get("recorder: messages not recorded", 0) > 0

    assert main(["recording", "recover", str(first)]) == 0     # what the run told the user to do
    in_first, in_second = _joint_state_stamps(first), _joint_state_stamps(second)
    assert in_second and not in_first & in_second                # the restarted recorder took the rest
    # the recovered bag holds what came before the kill without a gap: consecutive frames, 10 ms apart
    first_stamps = np.sort(np.fromiter(in_first, dtype=np.int64))
    assert first_stamps.size >= 10 and np.all(np.abs(np.diff(first_stamps) - 10_000_000) <= 1)
    assert first_stamps[-1] < min(in_second)
    counts = mcap_counts(first)                                   # and readable by the plain mcap reader
    assert counts[wire.JOINT_STATES_TOPIC] == len(in_first)
    assert len(in_first) + len(in_second) + missing == played
    last_gap_end_s = doc["frames_missing"]["runs"][-1][1]
    assert (max(in_second) - first_stamps[0]) * 1e-9 > last_gap_end_s  # the restarted dynamics node computed the rest
