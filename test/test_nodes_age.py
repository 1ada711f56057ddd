"""A frame's age at publish and the late rule (``nodes._age``, issue #20 point 1), and what a run
says of it (``losses.graph_late``, ``late_line``)."""

from __future__ import annotations

import numpy as np

from legfoot_ros.run.losses import graph_late, late_line
from legfoot_ros.nodes._age import AgeStats, SourceClock

S = 1_000_000_000


def test_a_stated_clock_maps_stamps_to_the_wall_time_they_were_played_at_any_rate():
    """A replay at rate 2 stamps trial time but plays twice as fast: the frame stamped 1 s after
    the anchor is released 0.5 s after it on the wall clock."""
    c = SourceClock()
    c.update({"stamp_ns": 100 * S, "wall_ns": 5000 * S, "rate": 2.0})
    assert c.release_ns(101 * S, 0) == 5000 * S + 0.5 * S
    assert c.wall_delay_s(0.04) == 0.02  # a lag of 40 ms of stamp time is 20 ms of wall time


def test_rate_zero_and_foreign_stamps_are_not_measured_and_say_why():
    c = SourceClock()
    c.update({"stamp_ns": 0, "wall_ns": 0, "rate": 0.0})
    assert c.release_ns(5, 10) is None and "as fast as possible" in c.reason
    old = SourceClock()  # no stated clock, stamps of a recording made an hour ago (ros2 bag play)
    assert old.release_ns(1000 * S, 4600 * S) is None and "not wall-clock" in old.reason
    live = SourceClock()  # no stated clock, stamps 3 ms behind the wall clock: capture times
    assert live.release_ns(1000 * S, 1000 * S + 3_000_000) == 1000 * S


def test_malformed_clock_documents_are_ignored():
    c = SourceClock()
    for doc in (None, "x", {"stamp_ns": 1}, {"stamp_ns": 0, "wall_ns": 0, "rate": -1.0},
                {"stamp_ns": "a", "wall_ns": 0, "rate": 1.0}):
        c.update(doc)
    assert not c.stated


def test_late_means_beyond_the_stated_delay_plus_the_bound():
    a = AgeStats(late_ms=100.0)
    a.stated_ms = 40.0
    assert not a.add(139.0) and a.add(141.0)
    for v in np.linspace(40.0, 50.0, 99):
        a.add(v)
    s = a.stats()
    assert s["frames"] == 101 and s["frames_late"] == 1 and s["max_ms"] == 141.0
    assert 44.0 < s["median_ms"] < 46.0 and s["stated_delay_ms"] == 40.0


def test_the_ring_bounds_memory_and_keeps_the_newest():
    a = AgeStats(capacity=8)
    for v in range(100):
        a.add(float(v))
    assert a.stats()["frames"] == 100 and a.stats()["median_ms"] == 95.5 and a._ring.size == 8


def _age(late: int, max_ms: float = 50.0) -> dict:
    return {"age_at_publish": {"frames_late": late, "max_ms": max_ms}}


def test_the_run_names_the_late_stage_and_says_nothing_was_late_otherwise():
    clean = {"late_ms": 100.0, "source_node": _age(0), "dynamics_node": _age(0)}
    assert graph_late(clean) == {}
    assert late_line(clean) == "  late      nothing (every frame within 100.0 ms of its stated delay)"
    both = {"late_ms": 100.0, "source_node": _age(0), "legs": {"right": {"dynamics_node": _age(0)},
                                                                 "left": {"dynamics_node": _age(12, 900.0)}}}
    assert graph_late(both) == {"dynamics left: frames published late": 12}
    assert "dynamics left max 900.0 ms" in late_line(both)
    unmeasured = {"dynamics_node": {"age_not_measured_why": "the source plays as fast as possible (rate 0)"}}
    assert late_line(unmeasured).startswith("  late      not measured: the source plays")
