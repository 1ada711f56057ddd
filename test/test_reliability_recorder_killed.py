"""A recorder killed mid-replay (issue #23 point 1): ``kill -9`` of its pid from logs/pids.json.
Today's launcher said "lost nothing", "missing None" and exit 0 over an unreadable bag. The
launcher restarts it like the other stages, into a segment of its own (``recording.1``), counts
the frames without a joint state across both recordings, and names ``legfoot recording recover``
for the one left unfinished; the run exits 1."""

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
from support import mcap_counts, ros_domain

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "bags" / "synthetic_walk"


@pytest.fixture(autouse=True)
def _local_ros(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain()))


def _joint_state_stamps(bag: Path) -> set[int]:
    from legfoot_ros.recordings.recording import read_recording
    msgs = read_recording(bag, topics=[wire.JOINT_STATES_TOPIC]).get(wire.JOINT_STATES_TOPIC, [])
    return {m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in msgs}


def test_recorder_killed_mid_replay_is_restarted_its_gap_counted_and_recover_named(tmp_path, capsys):
    """The bundled sample at 0.35x (331 frames at 100 Hz, about 9.5 s; a restarted recorder
    takes 2-5 s to hear the graph again on a loaded machine): SIGKILL the recorder 2.5 s after
    the source starts playing. The launcher restarts it into ``recording.1``; the summary lists the
    restart, the first bag as unfinished, and frames without a joint state (the restart's gap
    and the torn tail) counted over both recordings: once the first is recovered, the joint
    states of the two plus the frames counted missing are every frame the source played. The
    run exits 1, its lost line naming ``legfoot recording recover DIR/recording``; recovered, the
first bag holds the frames before the kill without a gap, for rosbags and the plain mcap reader."""
    from legfoot_ros.cli import main
    from legfoot_ros.nodes._watch import GraphWatch

    subject = tmp_path / "subject.yaml"
    assert main(["calibrate", str(ROOT / "bags" / "synthetic_static.tsv"), "--markers", "legfoot_synthetic",
                 "--side", "right", "--out", str(subject)]) == 0
    out = tmp_path / "replay"
    result: dict[str, object] = {}

    def run() -> None:
        result["status"] = main(["replay", str(SAMPLE), "--markers", "legfoot_synthetic", "--subject", str(subject),
                                 "--out", str(out), "--rate", "0.35", "--no-rrd", "--late-ms", "60000"])

    watch = GraphWatch(os.environ, name="test_watch")  # the source's state on its ready topic
    try:
        thread = threading.Thread(target=run)
        thread.start()
        end = time.monotonic() + 60
        while time.monotonic() < end and (watch.ready.get("source") or {}).get("state") != "playing":
            watch.spin(0.02)
    finally:
        watch.close()
    time.sleep(2.5)  # past a chunk period (1 s): the first bag holds frames
    pid = json.loads((out / "logs" / "pids.json").read_text())["recorder"]
    os.kill(pid, signal.SIGKILL)
    thread.join(timeout=120)
    assert not thread.is_alive()
    printed = capsys.readouterr()
    assert result["status"] == 1, printed.err

    doc = json.loads((out / "summary.json").read_text())
    assert [r["node"] for r in doc["restarts"]] == ["recorder"] and doc["restarts"][0]["exit_status"] == -9
    first, second = out / "recording", out / "recording.1"
    segs = {s["path"]: s["state"] for s in doc["recorder_segments"]["segments"]}
    assert segs == {str(first): "unfinished", str(second): "complete"}
    missing = doc["frames_missing"]["frames"]
    played = doc["source_node"]["marker_frames"]
    assert played == 331 and isinstance(missing, int) and 0 < missing < played
    assert doc["losses"]["frames without a joint state"] == missing
    hint = f"legfoot recording recover {first}"
    assert any(hint in k for k in doc["losses"]), doc["losses"]
    assert hint in printed.out                                   # the lost line names it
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
