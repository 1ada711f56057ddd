"""A full disk (issue #23 point 6). Today a replay onto a full disk ended with "marker source
failed (exit 1)", ENOSPC tracebacks in the node logs, 0-byte node summaries, no summary.json and
a torn bag. Now: node summaries are written whole or not at all (``files.atomic``), a recorder
whose write fails stops writing and leaves the bag as it was cut (``legfoot recording recover``
finishes it, even once there is room again), and the launcher's last line names the path and
what was kept.

The disk is a small tmpfs mounted for the test (root only: skipped where mounting is not
permitted), filled up with a filler file: a real ENOSPC, not a mock."""

from __future__ import annotations

import errno
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros import wire


def _fill(where: Path) -> Path:
    """Write a filler file in ``where`` until the file system is full; the filler's path."""
    filler = where / "filler"
    with open(filler, "wb", buffering=0) as f:
        for size in (65536, 4096, 512, 1):
            try:
                while True:
                    f.write(b"\0" * size)
            except OSError as exc:
                assert exc.errno == errno.ENOSPC
    return filler


@pytest.fixture
def small_disk(tmp_path):
    """A 256 KiB tmpfs at tmp_path/disk (unmounted afterwards); skipped when it cannot be mounted."""
    where = tmp_path / "disk"
    where.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(where)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode(errors='replace').strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


class _FakeNode:
    """What ``finish_node`` reads of a node: its parameters, ``stats()``, ``destroy_node()``."""

    def __init__(self, summary: Path) -> None:
        self.params = {"summary_path": str(summary), "timing_path": ""}

    def has_parameter(self, name: str) -> bool:
        return name in self.params

    def get_parameter(self, name: str):
        class P:
            value = self.params[name]
        return P()

    def get_name(self) -> str:
        return "legfoot_filter"

    def stats(self) -> dict:
        return {"frames_in": 331, "frames_out": 331}

    def destroy_node(self) -> None:
        pass


def test_a_node_summary_on_a_full_disk_is_missing_not_empty_and_no_traceback(small_disk, capsys):
    """``finish_node`` (the filter and dynamics nodes' end) on a full disk: today it raised
    ENOSPC (a traceback in the node's log) and left a 0-byte summary. Now one line on stderr
    names the file, and no file (nor a temporary one) is left: the launcher counts the stage's
    summary as missing."""
    from legfoot_ros.nodes._run import finish_node

    _fill(small_disk)
    summary = small_disk / "filter_summary.json"
    finish_node(_FakeNode(summary))
    assert not summary.exists()
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler"]
    err = capsys.readouterr().err
    assert f"cannot write its summary {summary}" in err and "No space left on device" in err


def test_a_summary_replaced_on_a_full_disk_keeps_its_old_content(small_disk):
    from legfoot_ros.files.atomic import write_json_atomic

    path = small_disk / "summary.json"
    write_json_atomic(path, {"frames": 1})
    _fill(small_disk)
    with pytest.raises(OSError) as exc:
        write_json_atomic(path, {"frames": list(range(10_000))})
    assert exc.value.errno == errno.ENOSPC
    assert json.loads(path.read_text()) == {"frames": 1}


def _write_until_full(writer, n: int = 5000) -> int:
    """Joint states into ``writer`` until a write fails; how many were handed over."""
    rng = np.random.default_rng(0)
    for i in range(n):
        try:
            writer.write_joint_state(stamp_ns=1_000_000_000 + i * 10_000_000, names=list(wire.DOF_NAMES),
                                     position=rng.random(7), velocity=rng.random(7), effort=rng.random(7))
        except OSError as exc:
            assert exc.errno == errno.ENOSPC
            return i
    raise AssertionError("the disk never filled")


def test_a_recording_cut_by_a_full_disk_stays_recoverable_when_room_comes_back(small_disk):
    """A RecordingWriter whose chunk write fails: it raises, writes nothing more (every later
    write raises too), and its close writes nothing; once the filler is removed (room again) the
    bag is still a recording cut short, and ``recover`` keeps every complete chunk. Today the
    writer went on after the torn chunk and closed the file with a footer after it: a closed
    recording damaged in the middle, which recovery refuses."""
    from legfoot_ros.recordings.recording import (RecordingCutShortError, RecordingWriter, check_recording,
                                                  read_recording, recover_recording)

    bag = small_disk / "recording"
    writer = RecordingWriter(bag, chunk_period_s=0.05)
    filler = _fill(small_disk)
    os.truncate(filler, filler.stat().st_size - 96 * 1024)  # about 96 KiB left
    handed = _write_until_full(writer)
    filler.unlink()                                             # room again
    with pytest.raises(OSError):
        writer.write_joint_state(stamp_ns=9_000_000_000, names=list(wire.DOF_NAMES), position=np.zeros(7))
    writer.close()
    with pytest.raises(RecordingCutShortError):
        check_recording(bag)
    rec = recover_recording(bag)
    # handed: the writes that returned; the one that raised may have completed its chunk on the disk
    # before the write of what follows the chunk (its index) failed: then that chunk is kept too
    assert not rec.already_complete and 0 < rec.counts[wire.JOINT_STATES_TOPIC] <= handed + 1
    kept = read_recording(bag, topics=[wire.JOINT_STATES_TOPIC])[wire.JOINT_STATES_TOPIC]
    assert len(kept) == rec.counts[wire.JOINT_STATES_TOPIC]
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in kept]
    assert stamps == [1_000_000_000 + i * 10_000_000 for i in range(len(kept))]  # the first ones, in order
    assert writer.failed is not None and writer.failed.errno == errno.ENOSPC


def test_the_run_s_summary_on_a_full_disk_is_one_line_naming_the_path_and_what_was_kept(small_disk):
    """``runner.judge`` when summary.json does not fit: the losses are still judged, and the line
    names summary.json, the disk, the recording kept (cut: with its recover command), the node
    summaries written and those not; nothing is raised."""
    from legfoot_ros.recordings.recording import RecordingWriter
    from legfoot_ros.run.runner import collect_nodes, judge, node_summaries

    out = small_disk / "out"
    (out / "logs").mkdir(parents=True)
    (out / "dynamics_summary.json").write_text(json.dumps({"frames_in": 331}))
    writer = RecordingWriter(out / "recording", chunk_period_s=0.05)
    _fill(small_disk)
    _write_until_full(writer)
    writer.close()
    load = node_summaries(out)
    summary = {"nodes": ["source", "dynamics", "recorder"], "restarts": [], "source_node": load("source_summary.json"),
               "filter_node": {}, "recorder_node": load("recorder_summary.json")}
    collect_nodes(summary, {}, out / "logs", out / "recording", load)
    line = judge(summary, out)
    assert line is not None and not (out / "summary.json").exists()
    assert line.startswith(f"{out / 'summary.json'}: No space left on device (no space left on the disk)")
    assert f"{out / 'recording'} (" in line and f"`legfoot recording recover {out / 'recording'}`" in line
    assert "dynamics_summary.json" in line.split("not written")[0]
    assert line.endswith("not written: summary.json, source_summary.json, recorder_summary.json")
    assert "\n" not in line
    assert "recorder: no summary (recorder_summary.json not written; its counts are unknown)" in summary["losses"]


@pytest.mark.graph
def test_replay_onto_a_full_disk_ends_in_one_line_and_leaves_the_recording_recoverable(small_disk, monkeypatch, capsys):
    """``legfoot replay`` of the bundled sample with --out on a 256 KiB disk (the recording and
    the .rrd fill it mid-replay): exit 1, the last line names summary.json, the disk and the
    recording kept with ``legfoot recording recover``; no node log holds a traceback, no summary
    is a 0-byte file; once there is room, recover finishes the bag."""
    from legfoot_ros.cli import main
    from support import ros_domain

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain()))
    root = Path(__file__).resolve().parents[1]
    subject = small_disk.parent / "subject.yaml"
    assert main(["calibrate", str(root / "bags" / "synthetic_static.tsv"), "--markers", "legfoot_synthetic",
                 "--side", "right", "--out", str(subject)]) == 0
    out = small_disk / "out"
    status = main(["replay", str(root / "bags" / "synthetic_walk"), "--markers", "legfoot_synthetic", "--subject",
                   str(subject), "--out", str(out), "--late-ms", "60000"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 1
    last = err[-1]
    assert last.startswith(f"legfoot replay: error: {out / 'summary.json'}: No space left on device")
    assert f"`legfoot recording recover {out / 'recording'}`" in last
    for log in (out / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text(errors="replace"), log
    for name in ("source_summary.json", "dynamics_summary.json", "recorder_summary.json"):
        assert not (out / name).exists() or (out / name).stat().st_size > 0
    (out / "legfoot.rrd").unlink(missing_ok=True)                 # room again
    assert main(["recording", "recover", str(out / "recording")]) == 0
