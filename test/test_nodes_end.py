"""A node ended while others on the same executor go on (``_run.TimersEndFirst``): none of its
timer callbacks runs after ``destroy_node``.

rclpy's EventsExecutor queues one dispatch per due timer and stops a ``spin_once`` after the
first user callback; a node removed and destroyed then still had its other due timer's dispatch
queued, which called into the destroyed node (``InvalidHandle`` from its publisher: the
readiness heartbeat of a finished source, seen once on CI)."""

from __future__ import annotations

import time

from rclpy.node import Node
from std_msgs.msg import String

from inprocess import Nodes
from legfoot_ros.nodes._run import TimersEndFirst


class _TwoTimers(TimersEndFirst, Node):
    """Two timers of one period, both due at once after a pause: two dispatches queued."""

    def __init__(self, *, context: object) -> None:
        super().__init__("legfoot_test_two_timers", context=context)
        self.pub = self.create_publisher(String, "legfoot_test_two_timers", 1)
        self.calls: list[str] = []
        self.destroyed = False
        self.after_destroy: list[str] = []
        for name in ("a", "b"):
            self.create_timer(0.05, lambda name=name: self._tick(name))

    def _tick(self, name: str) -> None:
        (self.after_destroy if self.destroyed else self.calls).append(name)
        self.pub.publish(String(data=name))  # raises InvalidHandle on a destroyed node

    def destroy_node(self) -> None:
        super().destroy_node()
        self.destroyed = True


def test_a_destroyed_node_gets_no_timer_callback_already_queued():
    with Nodes() as nodes:
        node = nodes.add(_TwoTimers)
        time.sleep(0.15)  # both timers overdue when the executor next looks: both dispatches queued
        nodes.spin_until(lambda: bool(node.calls), 5, "a first timer callback")
        nodes.executor.remove_node(node)
        nodes.nodes.remove(node)
        node.destroy_node()
        nodes.spin_for(0.3)  # raises if a queued dispatch calls the destroyed node's publisher
        assert node.after_destroy == []
