"""Nodes of a test in the test's own process, on one executor: no subprocess, no launcher.

For the tests about a node's logic (what it publishes for what it hears, what it counts): the
node classes take their parameters as keyword arguments (``nodes.params``), so a test makes
``DynamicsNode(subject=..., plates=2)``, ``FilterNode(...)``, the controller, the sources and
the recorder in one rclpy context with a domain id of its own (``support.ros_domain``), discovery
on this machine only, and spins them itself. What only processes can show (a launcher owning its
nodes, signals, kills, several hosts) stays in the graph tests.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import pytest

from support import ros_domain


class Nodes:
    """One rclpy context and one executor (rclpy's EventsExecutor, as the nodes' own ``main``)
    for the nodes of a test; ``close`` ends them and the context. A context manager. ``domain_id``:
    the ROS domain (default: one of its own, ``support.ros_domain``), e.g. the one a probe of the
    test listens on."""

    def __init__(self, domain_id: int | None = None) -> None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=ros_domain() if domain_id is None else domain_id)
        self.executor = EventsExecutor(context=self.context)
        self.nodes: list[Any] = []

    def __enter__(self) -> Nodes:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def add(self, cls: Callable[..., Any], **params: Any) -> Any:
        """A node of class ``cls`` with ``params`` (its parameters, or ``namespace=``...), spun
        by this executor."""
        node = cls(context=self.context, **params)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def plain(self, name: str) -> Any:
        """A plain node of the test's own (publishers, subscriptions), spun too."""
        import rclpy

        node = rclpy.create_node(name, context=self.context)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def spin_until(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin until ``done()``; fail naming ``what`` after ``timeout`` s."""
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end:
                pytest.fail(f"{what}: not within {timeout} s")
            self.executor.spin_once(timeout_sec=0.02)

    def finish(self, node: Any) -> None:
        """End ``node`` as its ``main`` does at SIGINT: the summary and timing files written
        (``nodes._run.finish_node``), the node destroyed."""
        from legfoot_ros.nodes._run import finish_node

        self.executor.remove_node(node)
        self.nodes.remove(node)
        if hasattr(node, "stop"):  # a source: its playback thread joined, its done summary written
            node.stop()
        finish_node(node)

    def stop_recorder(self, recorder: Any, stopped_by: str = "SIGINT") -> dict[str, Any]:
        """End a recorder as its ``main`` does at SIGINT: what DDS delivered drained, the bag
        and the summary closed; its summary."""
        recorder.drain(self.executor)
        summary = recorder.close(stopped_by)
        self.executor.remove_node(recorder)
        self.nodes.remove(recorder)
        if recorder._streams is not None:
            recorder._streams.destroy_node()
        recorder.destroy_node()
        return summary

    def close(self) -> None:
        import rclpy

        for node in self.nodes:
            self.executor.remove_node(node)
            if hasattr(node, "stop"):
                node.stop()
            node.destroy_node()
        self.nodes.clear()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
