"""Pairing each camera frame's marker cloud with its plate cloud, and draining a backlog
(``nodes._framing``, issue #20): without DDS, fake subscriptions hold serialized clouds the way
rclpy's do (``take_message`` until None)."""

from __future__ import annotations

import numpy as np

from legfoot_ros.nodes import messages as mm
from legfoot_ros.nodes._framing import FrameAssembler, FrameInputs


class _Handle:
    def __init__(self, queue: list) -> None:
        self.queue = queue

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def take_message(self, _type, _raw):
        return (self.queue.pop(0), None) if self.queue else None


class _Sub:
    msg_type, raw = object, True

    def __init__(self) -> None:
        self.queue: list[bytes] = []
        self.handle = _Handle(self.queue)


class _Log:
    def warning(self, _text: str) -> None:
        pass


class _Node(FrameInputs):
    def __init__(self, n_plates: int) -> None:
        self.assembler = FrameAssembler(n_plates)
        self.malformed, self.malformed_by_topic = 0, {}
        self._markers_sub, self._plates_sub = _Sub(), _Sub()
        self.batches: list[list] = []

    def _accept_markers(self, stamp, markers) -> bool:
        return True

    def _process_batch(self, frames) -> None:
        self.batches.append(frames)

    def get_logger(self):
        return _Log()


def _clouds(k: int) -> tuple[bytes, bytes]:
    stamp = 10**18 + k * 3_333_333
    markers = np.full((26, 3), float(k))
    plates = np.full((4, 9), float(k))
    return (mm.SerializedCloud(26).encode(markers, stamp), mm.SerializedPlates(4).encode(plates, stamp))


def test_a_backlog_is_seen_at_once_and_paired_whole_in_stamp_order():
    """600 frames waiting (all markers queued before all plates, as a node that fell behind finds
    them): one callback takes them all, pairs every frame (none goes incomplete, though the
    markers alone exceed the assembler's patience of 200) and hands them over in one batch."""
    node = _Node(4)
    clouds = [_clouds(k) for k in range(600)]
    node._markers_sub.queue += [m for m, _ in clouds[1:]]
    node._plates_sub.queue += [p for _, p in clouds]
    node._on_markers_raw(clouds[0][0])
    assert len(node.batches) == 1 and len(node.batches[0]) == 600
    assert node.assembler.incomplete == 0 and node.assembler.late == 0
    for k, f in enumerate(node.batches[0]):
        assert f.markers[0, 0] == k and f.plates[3, 8] == k
    assert not node._markers_sub.queue and not node._plates_sub.queue


def test_unreadable_clouds_are_counted_per_topic_and_the_frame_waits_for_its_plates():
    node = _Node(4)
    m, p = _clouds(0)
    node._on_plates_raw(b"\x00\x01\x00\x00junk")
    node._on_markers_raw(m)
    assert node.malformed_by_topic == {"forceplates": 1} and node.batches == []
    node._on_plates_raw(p)
    assert len(node.batches) == 1 and node.batches[0][0].plates_or_nan(4)[0, 0] == 0.0


def test_frames_without_plates_go_with_markers_alone():
    node = _Node(0)
    node._plates_sub = None
    node._on_markers_raw(_clouds(0)[0])
    f = node.batches[0][0]
    assert f.plates is None and f.plates_or_nan(0).shape == (0, 9)
