"""Recordings that survive a kill, and damaged recordings as input (issue #15 points 2 and 3).

A recording whose writer never closed it (the process killed) is recovered by ``legfoot
recording recover DIR``: every complete chunk is kept and the result reads with rosbags and
with the mcap reader. A damaged, empty or cut-short recording given to ``process``,
``calibrate`` or ``replay`` ends in one line naming the file (exit 1), never a traceback."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader

from legfoot_ros.recordings.recording import RecordingWriter, forceplate_topic, read_recording
from legfoot_ros.cli import main

SAMPLE = Path(__file__).resolve().parents[1] / "bags" / "synthetic_walk"
T0 = 1_700_000_000_000_000_000
N = 40_000                                  # WrenchStamped of ~100 bytes: several 1 MiB chunks


def scan_mcap(path: Path):
    from legfoot_ros.recordings.rosbag2_mcap import scan_mcap as scan   # new here: imported where used
    return scan(path)


def _write_unclosed(path: Path, **kw) -> RecordingWriter:
    """A writer left open (as a killed recorder leaves it) after N plate wrenches at 1 kHz."""
    w = RecordingWriter(path, **kw)
    stamps = T0 + np.arange(N, dtype=np.int64) * 1_000_000
    w.write_wrenches(forceplate_topic(1), stamps_ns=stamps, frame_id="lab", forces_n=np.ones((N, 3)),
                     torques_nm=np.zeros((N, 3)))
    return w


def _mcap_count(bag: Path) -> int:
    (f,) = bag.glob("*.mcap")
    with open(f, "rb") as fh:
        return sum(1 for _ in make_reader(fh).iter_messages())


def test_metadata_yaml_exists_from_the_start(tmp_path):
    """metadata.yaml is written when the recording is created (0 messages), before any close."""
    w = RecordingWriter(tmp_path / "rec")
    try:
        info = yaml.safe_load((tmp_path / "rec" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert info["message_count"] == 0 and info["storage_identifier"] == "mcap"
    finally:
        w.close()


def test_a_chunk_is_written_and_flushed_after_the_chunk_period(tmp_path):
    """A chunk far below 1 MiB is on disk, complete, once it is older than chunk_period_s."""
    w = RecordingWriter(tmp_path / "rec", chunk_period_s=0.1)
    try:
        w.write_wrench(forceplate_topic(1), stamp_ns=T0, frame_id="lab", force_n=np.ones(3), torque_nm=np.zeros(3))
        (f,) = (tmp_path / "rec").glob("*.mcap")
        assert len(scan_mcap(f).chunk_indexes) == 0
        time.sleep(0.15)
        w.flush_due()
        scan = scan_mcap(f)
        assert len(scan.chunk_indexes) == 1 and scan.message_count == 1 and scan.damage is not None
    finally:
        w.close()


@pytest.mark.parametrize("cut", ["none", "mid_chunk", "mid_index"])
def test_recover_keeps_every_complete_chunk_and_reads_with_rosbags_and_mcap(tmp_path, cut):
    """A recording never closed (the writer's process killed), optionally torn inside a chunk
    or inside a chunk's message index, is recovered: every message of the complete chunks is
    there, the oldest in order, read by rosbags (and, untorn, by the mcap reader and our own
    reader, each decoding every message), and metadata.yaml has the true counts."""
    w = _write_unclosed(tmp_path / "live")
    bag = tmp_path / "rec"
    shutil.copytree(tmp_path / "live", bag)      # what is on disk at the kill
    w.close()
    (f,) = bag.glob("*.mcap")
    scan = scan_mcap(f)
    assert len(scan.chunk_indexes) >= 3
    keep = len(scan.chunk_indexes)
    per_chunk = scan.message_count // keep + 1          # messages in a full 1 MiB chunk
    if cut != "none":
        last = scan.chunk_indexes[-1]
        at = last.chunk_start_offset + (last.chunk_length // 2 if cut == "mid_chunk" else last.chunk_length + 5)
        with open(f, "r+b") as fh:
            fh.truncate(at)
        keep -= cut == "mid_chunk"
    expected = sum(n for n in (scan_mcap(f).counts.values()))
    assert main(["recording", "recover", str(bag)]) == 0
    after = scan_mcap(f)
    assert after.complete and len(after.chunk_indexes) == keep
    assert N - expected <= (1 + (cut == "mid_chunk")) * per_chunk   # only the open chunk (and a torn one) lost
    with Reader(bag) as r:
        times = [t for _, t, _ in r.messages()]
    assert times == [T0 + i * 1_000_000 for i in range(expected)]   # the oldest messages, in order
    if cut == "none":
        assert _mcap_count(bag) == expected
        assert [s for s, _ in read_recording(bag)[forceplate_topic(1)]] == times
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == expected
    assert info["topics_with_message_count"][0]["message_count"] == expected
    assert info["topics_with_message_count"][0]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")


def _damaged(tmp_path: Path, kind: str) -> Path:
    bag = tmp_path / kind
    if kind == "empty_dir":
        bag.mkdir()
        return bag
    if kind == "no_frames":
        RecordingWriter(bag).close()
        return bag
    shutil.copytree(SAMPLE, bag)
    (f,) = bag.glob("*.mcap")
    data = bytearray(f.read_bytes())
    if kind == "truncated":
        f.write_bytes(bytes(data[: len(data) // 2]))
    elif kind == "flipped":
        for i in range(200, len(data) - 2000, 3000):
            data[i] ^= 0xFF
        f.write_bytes(bytes(data))
    elif kind == "empty_file":
        f.write_bytes(b"")
    elif kind == "no_metadata":
        (bag / "metadata.yaml").unlink()
    return bag


EXPECT = {"truncated": "legfoot recording recover", "flipped": "expected an intact MCAP record",
          "empty_file": "got an empty file", "empty_dir": "empty_dir",     # a folder without trials or recording (one line before this change too)
          "no_metadata": "legfoot recording recover", "no_frames": "no /legfoot/markers messages"}


@pytest.mark.parametrize("kind", list(EXPECT))
@pytest.mark.parametrize("command", ["process", "calibrate", "replay"])
def test_damaged_recordings_give_one_line_naming_the_file(tmp_path, capsys, kind, command):
    """Damaged, empty, cut-short or frameless recordings as input: exit 1 and one line on stderr
    naming the recording and what is wrong, no traceback."""
    bag = _damaged(tmp_path, kind)
    given = bag / f"{SAMPLE.name}.mcap" if kind in ("truncated", "flipped") else bag   # a file or a directory
    argv = {"process": ["process", str(given), "--markers", "legfoot_synthetic", "--out", str(tmp_path / "out"),
                        "--no-rrd"],  # no rerun writer's child: it imports rerun (0.6 CPU-s) for nothing here
            "calibrate": ["calibrate", str(given), "--markers", "legfoot_synthetic", "--side", "right",
                          "--out", str(tmp_path / "subject.yaml")],
            "replay": ["replay", str(given), "--markers", "legfoot_synthetic", "--out", str(tmp_path / "out")]}[command]
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 1, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert str(bag) in err and EXPECT[kind] in err, err


def test_recover_refuses_a_closed_recording_damaged_later_and_leaves_it_as_it_is(tmp_path, capsys):
    """Damaged bytes inside a closed recording are not a torn tail: recover exits 1 naming the
    file and truncates nothing (the intact chunks after the damage stay)."""
    w = _write_unclosed(tmp_path / "rec")
    w.close()
    (f,) = (tmp_path / "rec").glob("*.mcap")
    first = scan_mcap(f).chunk_indexes[0]
    data = bytearray(f.read_bytes())
    data[first.chunk_start_offset + first.chunk_length // 2] ^= 0xFF
    f.write_bytes(bytes(data))
    assert main(["recording", "recover", str(tmp_path / "rec")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(f) in err and "not truncated" in err, err
    assert f.read_bytes() == bytes(data)


def test_recover_of_what_is_not_a_recording_is_one_line(tmp_path, capsys):
    """An empty .mcap and a missing directory: exit 1, one line naming the path."""
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "rec.mcap").write_bytes(b"")
    for path in (tmp_path / "rec", tmp_path / "missing"):
        assert main(["recording", "recover", str(path)]) == 1
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(path) in err and "Traceback" not in err, err


def test_another_writers_lz4_mcap_is_accepted_and_gets_its_metadata_rebuilt(tmp_path):
    """An intact MCAP of another writer (the mcap library, lz4 chunks) without metadata.yaml:
    the check asks for recovery, recover counts its messages, leaves the MCAP as it is and
    writes metadata.yaml, and then the recording passes the check."""
    from mcap.writer import CompressionType, Writer

    from legfoot_ros.files.errors import RecordingCutShortError
    from legfoot_ros.recordings.recording import check_recording, recover_recording

    bag = tmp_path / "other"
    bag.mkdir()
    cdr = b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00"               # std_msgs/String "a"
    with open(bag / "other.mcap", "wb") as f:
        w = Writer(f, compression=CompressionType.LZ4)
        w.start("ros2", "other")
        sid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        cid = w.register_channel("/chatter", "cdr", sid)
        for i in range(500):
            w.add_message(cid, T0 + i, cdr, T0 + i)
        w.finish()
    before = (bag / "other.mcap").read_bytes()
    with pytest.raises(RecordingCutShortError, match="metadata.yaml"):
        check_recording(bag)
    rec = recover_recording(bag)
    assert rec.already_complete and rec.messages == 500
    assert (bag / "other.mcap").read_bytes() == before
    assert check_recording(bag) == bag
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 500 and info["topics_with_message_count"][0]["topic_metadata"]["name"] == "/chatter"
