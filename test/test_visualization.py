"""The viewers' MarkerArray of a frame (``nodes.visualization``, ``messages.marker_array_msg``):
spheres at the markers (NaN ones left out), the GRF arrow from the COP scaled 1 mm/N, reaction
arrows at the joint centres, everything in ``lab``; DELETEs where a frame has nothing to draw;
the rate limiter lets at most rate_hz frames per second of stamps through."""

from __future__ import annotations

import numpy as np
import pytest

from legfoot_ros import wire
from legfoot_ros.core.model import SLOTS
from legfoot_ros.nodes import visualization as viz

RNG = np.random.default_rng(7)


def _frame():
    markers = RNG.normal(size=(13, 3))
    markers[[2, 9]] = np.nan
    q = RNG.normal(size=3 * len(SLOTS))
    cop = np.array([0.3, 0.1, 0.0])
    grf = np.array([20.0, -35.0, 650.0])
    reactions = RNG.normal(scale=300.0, size=(5, 3))
    return markers, q, cop, grf, reactions


def _by_key(specs):
    return {(s.ns, s.id): s for s in specs}


def test_a_frame_with_kinetics_draws_markers_segments_grf_and_reactions_in_lab():
    markers, q, cop, grf, reactions = _frame()
    specs = viz.frame_markers(markers, q=q, cop_m=cop, grf_n=grf, reaction_forces_n=reactions, lifetime=0.1)
    got = _by_key(specs)
    assert len(got) == len(specs) == 3 + 5
    assert all(s.frame_id == wire.LAB_FRAME == "lab" and s.action == viz.ADD and s.lifetime_s == 0.1 for s in specs)
    spheres = got[(viz.NS_MARKERS, 0)]
    assert spheres.type == viz.SPHERE_LIST
    np.testing.assert_array_equal(spheres.points, np.delete(markers, [2, 9], axis=0))
    arrow = got[(viz.NS_GRF, 0)]
    assert arrow.type == viz.ARROW and viz.GRF_ARROW_M_PER_N == 1e-3
    np.testing.assert_allclose(arrow.points, [cop, cop + 1e-3 * grf])
    p = q.reshape(-1, 3)
    for i, joint in enumerate(wire.REACTION_JOINTS):
        r = got[(viz.NS_REACTION, i)]
        at = p[SLOTS.index(viz.JOINT_POINT_SLOTS[joint])]
        assert r.type == viz.ARROW
        np.testing.assert_allclose(r.points, [at, at + viz.REACTION_ARROW_M_PER_N * reactions[i]])
    lines = got[(viz.NS_SEGMENTS, 0)]
    assert lines.type == viz.LINE_LIST and len(lines.points) == 2 * len(viz.SEGMENT_LINES)
    np.testing.assert_array_equal(lines.points[:2], [p[SLOTS.index("P1")], p[SLOTS.index("P2")]])
    assert all(s.scale[0] > 0 for s in specs)


def test_joint_points_are_those_of_the_recordings():
    from legfoot_ros.outputs.process_recording import JOINT_POINTS
    assert viz.JOINT_POINT_SLOTS == JOINT_POINTS and tuple(JOINT_POINTS) == wire.REACTION_JOINTS


def test_a_frame_without_kinetics_or_contact_deletes_what_it_cannot_draw():
    """Same (ns, id) set every frame; no kinetics: segments and reactions DELETE; no contact
    (COP None or NaN): the GRF DELETE; no marker seen: the spheres DELETE."""
    markers, q, cop, grf, reactions = _frame()
    full = _by_key(viz.frame_markers(markers, q=q, cop_m=cop, grf_n=grf, reaction_forces_n=reactions))
    bare = _by_key(viz.frame_markers(np.full((13, 3), np.nan), cop_m=np.full(3, np.nan), grf_n=grf))
    assert set(bare) == set(full)
    assert all(s.action == viz.DELETE and len(s.points) == 0 for s in bare.values())
    no_contact = _by_key(viz.frame_markers(markers, q=q, reaction_forces_n=reactions))
    assert no_contact[(viz.NS_GRF, 0)].action == viz.DELETE
    assert no_contact[(viz.NS_SEGMENTS, 0)].action == viz.ADD
    with pytest.raises(viz.VisualizationError, match="reaction_forces_n"):
        viz.frame_markers(markers, q=q, reaction_forces_n=np.zeros((4, 3)))


def test_marker_array_message_keeps_frame_ids_stamps_points_and_lifetime():
    from rclpy.serialization import serialize_message
    from visualization_msgs.msg import Marker

    from legfoot_ros.nodes import messages as mm

    markers, q, cop, grf, reactions = _frame()
    specs = viz.frame_markers(markers, q=q, cop_m=cop, grf_n=grf, reaction_forces_n=reactions,
                              lifetime=viz.lifetime_s(30.0))
    stamp = 1_700_000_001_250_000_000
    msg = mm.marker_array_msg(specs, stamp)
    assert [m.header.frame_id for m in msg.markers] == ["lab"] * len(specs)
    assert all(mm.stamp_ns_of(m.header) == stamp for m in msg.markers)
    assert msg.markers[0].type == Marker.SPHERE_LIST and msg.markers[2].type == Marker.ARROW
    assert msg.markers[1].type == Marker.LINE_LIST and msg.markers[0].action == Marker.ADD == viz.ADD
    assert Marker.DELETE == viz.DELETE
    assert msg.markers[0].lifetime.sec == 0 and msg.markers[0].lifetime.nanosec == 100_000_000
    np.testing.assert_allclose([[p.x, p.y, p.z] for p in msg.markers[2].points], [cop, cop + 1e-3 * grf])
    assert mm.marker_array_stamp_from_raw(serialize_message(msg)) == stamp
    assert mm.marker_array_stamp_from_raw(serialize_message(mm.MarkerArray())) is None


def test_rate_limiter_lets_at_most_rate_hz_frames_per_second_of_stamps_through():
    """100 Hz frames at 30 Hz: one per 1/30 s slot, 30 of a second; 0 Hz: none; a stamp
    not after the last one let through: not due."""
    stamps = [1_000_000_000_000 + k * 10_000_000 for k in range(300)]  # 3 s at 100 Hz
    lim = viz.RateLimiter(30.0)
    due = [s for s in stamps if lim.due(s)]
    assert len(due) == 90
    assert min(np.diff(due)) >= 30_000_000 and max(np.diff(due)) <= 40_000_000
    assert not lim.due(due[-1])
    off = viz.RateLimiter(0.0)
    assert not any(off.due(s) for s in stamps)
    everything = viz.RateLimiter(1000.0)
    assert all(everything.due(s) for s in stamps)
    with pytest.raises(viz.VisualizationError, match="rate_hz"):
        viz.RateLimiter(-1.0)
