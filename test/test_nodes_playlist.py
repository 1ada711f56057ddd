"""What the replay source plays (``nodes.marker_source`` playlists, issue #20): every plate of a
camera frame in one plate cloud, from capture files and from recordings of the earlier layout
(plates on topics of their own), with the per-plate topics only on request. No DDS: the
playlists' messages are built and decoded here."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from legfoot_ros import wire
from legfoot_ros.recordings.recording import RecordingWriter
from legfoot_ros.nodes import messages as mm
from legfoot_ros.nodes.marker_source import bag_playlist, capture_playlist

ROOT = Path(__file__).resolve().parents[1]
S = 1_000_000_000


def _old_layout_recording(path: Path, frames: int = 5) -> np.ndarray:
    """A recording as the earlier graph wrote it: markers, and per plate a wrench and a COP
    topic; returns the plates (frames, 2, 9) written."""
    rng = np.random.default_rng(5)
    plates = rng.normal(size=(frames, 2, 9)) * 100.0
    with RecordingWriter(path) as w:
        w.write_marker_labels(wire.leg_labels(["right"]), stamp_ns=S)
        for k in range(frames):
            stamp = S + k * 10_000_000
            w.write_markers(rng.normal(size=(13, 3)), stamp_ns=stamp)
            for n in (1, 2):
                p = plates[k, n - 1]
                w.write_wrench(wire.forceplate_topic(n, "wrench"), stamp_ns=stamp, frame_id="lab", force_n=p[0:3],
                               torque_nm=p[6:9])
                w.write_point(wire.forceplate_topic(n, "cop"), stamp_ns=stamp, frame_id="lab", point_m=p[3:6])
    return plates


def test_an_old_layout_recording_plays_its_plates_as_the_plate_cloud(tmp_path):
    plates = _old_layout_recording(tmp_path / "old")
    pl = bag_playlist(tmp_path / "old", 0.0, -1.0)
    assert pl.plates == 2 and wire.FORCEPLATES_TOPIC in pl.topics
    assert not any(wire.plate_number(t) for t in pl.topics if t != wire.FORCEPLATES_TOPIC)
    origin = 7 * S
    for k, ev in enumerate(e for e in pl.events if e.marker_frame):
        msgs = dict(ev.build(origin))
        stamp, got = mm.plates_from_raw(msgs[wire.FORCEPLATES_TOPIC])
        np.testing.assert_array_equal(got, plates[k])
        assert stamp == mm.header_of_raw(msgs[wire.MARKERS_TOPIC])[0] == origin + k * 10_000_000
    with_topics = bag_playlist(tmp_path / "old", 0.0, -1.0, plate_topics=True)
    assert wire.forceplate_topic(2, "cop") in with_topics.topics


def test_a_capture_file_plays_one_plate_cloud_per_frame_and_the_plate_topics_on_request():
    trial = ROOT / "bags" / "synthetic_walk.tsv"
    pl = capture_playlist(trial, "legfoot_synthetic", "", 0.0, 0.05, "frame")
    assert pl.plates == 2 and set(pl.topics) == {wire.MARKERS_TOPIC, wire.FORCEPLATES_TOPIC}
    per_plate = capture_playlist(trial, "legfoot_synthetic", "", 0.0, 0.05, "frame", plate_topics=True)
    ev = dict(per_plate.events[2].build(0))
    _, cloud = mm.plates_from_raw(ev[wire.FORCEPLATES_TOPIC])
    _, force, moment = mm.wrench_from_raw(ev[wire.forceplate_topic(2, "wrench")])
    _, cop = mm.point_from_raw(ev[wire.forceplate_topic(2, "cop")])
    np.testing.assert_array_equal(cloud[1], np.concatenate([force, cop, moment]))
