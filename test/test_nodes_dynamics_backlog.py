"""The dynamics node when it is behind (issue #20 point 2), in one process without a graph: the
node's own batch handler gets a backlog of frames at once, as its input callback hands them over
after draining both subscriptions. The controller estimate is made for the newest frame only (the
others counted as skipped) and stamped with it; an estimate older than the bound is withheld
(counted), and the recorded stream still gets every frame."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros import wire
from inprocess import Nodes

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"

# one node through the module's tests, in order (its stream starts in the first): one xdist worker
pytestmark = pytest.mark.xdist_group("nodes_dynamics_backlog")


@pytest.fixture(scope="module")
def node_and_frames(tmp_path_factory):
    from legfoot_ros.cli import main
    from legfoot_ros.nodes import messages as mm
    from legfoot_ros.nodes._framing import FrameAssembler
    from legfoot_ros.nodes.dynamics import DynamicsNode
    from legfoot_ros.nodes.marker_source import capture_playlist

    subject = tmp_path_factory.mktemp("dyn") / "subject.yaml"
    assert main(["calibrate", str(BAGS / "synthetic_static.tsv"), "--markers", "legfoot_synthetic", "--side",
                 "right", "--out", str(subject)]) == 0
    playlist = capture_playlist(BAGS / "synthetic_walk.tsv", "legfoot_synthetic", "", 0.0, -1.0, "frame")
    origin = time.time_ns() - 3 * 10**9  # wall-clock stamps of a trial "captured" from 3 s ago
    assembler = FrameAssembler(2)
    frames = []
    for ev in playlist.events:
        msgs = dict(ev.build(origin))
        frames += assembler.add_markers(*mm.cloud_from_raw(msgs[wire.MARKERS_TOPIC]))
        frames += assembler.add_plates(*mm.plates_from_raw(msgs[wire.FORCEPLATES_TOPIC], 2))
    with Nodes() as nodes:
        # a bound far above what 60 frames take on a loaded machine (the first test's estimate is as
        # old as that work; 50 ms, the default, was passed once on CI), far below the second's 10 s
        node = nodes.add(DynamicsNode, subject=subject, plates=2, controller_max_age_ms=1000.0)
        node._on_labels(dict(playlist.latched_messages())[wire.MARKER_LABELS_TOPIC])
        sent: list[bytes] = []
        node.pub_fast.publish = sent.append  # what the controller topic gets
        yield node, frames, sent


def test_a_backlog_gets_one_controller_estimate_of_its_newest_frame(node_and_frames):
    from legfoot_ros.nodes import messages as mm

    node, frames, sent = node_and_frames
    node._process_batch(frames[:2])  # the stream starts (the rate comes from its first two frames)
    for f in frames[2:100]:
        node._process_batch([f])
    published, skipped, stale = node.controller_published, node.controller_skipped, node.controller_stale
    out_before = node.frames_out
    # the source says the newest of 60 waiting frames was played just now (the oldest 0.6 s ago)
    node.source_clock.update({"stamp_ns": frames[159].stamp_ns, "wall_ns": time.time_ns(), "rate": 1.0})
    node._process_batch(frames[100:160])
    assert node.controller_published == published + 1 and node.controller_stale == stale
    assert node.controller_skipped == skipped + 59
    assert mm.header_of_raw(sent[-1])[0] == frames[159].stamp_ns  # the newest frame's state, stamped with it
    assert node.frames_out - out_before == 60  # the recorded stream: every frame


def test_an_estimate_older_than_the_bound_is_withheld(node_and_frames):
    node, frames, sent = node_and_frames
    # the source says these frames were played 10 s ago at real time: every estimate is far past the bound
    node.source_clock.update({"stamp_ns": frames[160].stamp_ns, "wall_ns": time.time_ns() - 10**10, "rate": 1.0})
    n_sent, stale = len(sent), node.controller_stale
    for f in frames[160:170]:
        node._process_batch([f])
    assert len(sent) == n_sent and node.controller_stale == stale + 10
    s = node.stats()
    assert s["controller"]["stale"] == node.controller_stale
    assert s["age_at_publish"]["frames_late"] >= 10 and s["age_at_publish"]["max_ms"] > 9000.0


def test_the_reactions_cloud_of_a_solved_frame_holds_that_frames_reactions(node_and_frames):
    """Every frame with kinetics goes out as one reactions cloud (no per-joint wrench without
    ``reaction_topics``), stamped with the frame, whose bytes (read by rclpy's deserializer) hold
    per joint of mtp, midtarsal, talocalcaneal, talocrural, knee the joint centre (the model
    points P2, P4, P7, P8, P9 of the solved configuration), the force of the proximal on the
    distal body and the moment (zero but at the knee) of the frame's own result."""
    from rclpy.serialization import deserialize_message

    from legfoot_ros.core.model import SLOTS
    from legfoot_ros.nodes import messages as mm

    node, frames, _ = node_and_frames
    assert node.pub_reaction == {} and not [p for p in node.publishers if "/reaction/" in p.topic_name]
    clouds: list[bytes] = []
    solved = {}
    node.pub_reactions.publish = clouds.append
    publish_frame = node._publish_frame

    def spy(out, trigger_ns):  # the frame's own result, by the stamp it goes out with
        if out.result is not None:
            solved[node._pushed.get(out.frame, int(round(out.time_s * 1e9)))] = out.result
        publish_frame(out, trigger_ns)

    node._publish_frame = spy
    try:
        for f in frames[170:300]:
            node._process_batch([f])
    finally:
        del node._publish_frame
    assert len(clouds) == len(solved) > 20
    points = [SLOTS.index(p) for p in ("P2", "P4", "P7", "P8", "P9")]
    for raw in clouds:
        msg = deserialize_message(raw, mm.PointCloud2)
        r = solved[mm.stamp_ns_of(msg)]
        pts = np.frombuffer(bytes(msg.data), dtype=wire.REACTION_POINT_DTYPE)
        assert pts["joint"].tolist() == [0, 1, 2, 3, 4] and msg.header.frame_id == wire.LAB_FRAME
        xyz = lambda a: np.stack([pts[f"{a}x"], pts[f"{a}y"], pts[f"{a}z"]], axis=1)  # noqa: E731
        np.testing.assert_array_equal(xyz(""), r.q.reshape(-1, 3)[points])
        np.testing.assert_array_equal(xyz("force_"), np.vstack([r.reaction_forces, r.knee_force]))
        np.testing.assert_array_equal(xyz("moment_"), np.vstack([np.zeros((4, 3)), r.knee_moment]))
