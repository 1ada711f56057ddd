"""A node's readiness on ROS: the latched ``/legfoot/<role>/ready`` document of the wire
contract (``wire.ready_text``), kept up to date.

A node builds a :class:`Readiness` once its subscriptions exist, names the inputs that must hear
a publisher before it is ready (``required``; none: ready at once) and what every document says
besides (``info``: plates, mode, ...), calls :meth:`warming_up`
before it loads its compiled kernels (the document says ``ready`` false, ``state``
:data:`WARMING_UP`: a launcher then waits for it longer than for a silent node, since the
kernels may have to be compiled first) and :meth:`start` when that start-up work is done
(``state`` :data:`UP`, or the node's own; the objects of start-up are then frozen out of the
garbage collector's generations, ``gc.freeze``). From then on a timer checks the required
subscriptions' matched publishers and publishes the document again whenever what it says
changes (latched, keep last 1: a launcher that comes later gets the newest), and every
``wire.HEARTBEAT_PERIOD_S`` as it is: the node's heartbeat, published from the node's executor, so
a node that stops spinning (stopped, hung) stops beating. Launchers read it instead of the node's
log.

A source waits before its stream until the launcher's watch listens to its ready topic
(:meth:`Readiness.await_listener`): the first message from one participant to another opens the
receiver's shared-memory port in Fast DDS, whose health check may sleep a third of its 1 s timeout
once or twice (``SharedMemGlobal::Port::healthy_check``, Fast DDS 2.14) while it holds the
participant's sending; a watch matched mid-stream held every publisher of the source for
0.33-0.67 s in about one demo of eight (late frames)."""

from __future__ import annotations

import gc
import threading
import time
from collections.abc import Mapping
from typing import Any

from std_msgs.msg import String

from legfoot_ros import wire
from legfoot_ros.nodes import _qos

CHECK_PERIOD_S = 0.1
WARMING_UP = "warming_up"
"""``state`` of a node loading (or compiling) its compiled kernels: alive, not ready yet."""
UP = "up"
"""``state`` of a node whose start-up work is done (a source may say its own: waiting, playing, ...)."""


class Readiness:
    """Publishes ``role``'s ready document for ``node`` (see the module docstring)."""

    def __init__(self, node: Any, role: str, required: Mapping[str, Any] | None = None, **info: Any) -> None:
        self.node, self.role = node, role
        self.required = dict(required or {})
        """topic -> subscription whose matched publishers make the node ready (or a function
        returning that count, for a subscription made later)."""
        self.info = dict(info)
        self.started = False
        self.ready = False
        self._last: tuple | None = None
        self._pub = node.create_publisher(String, _qos.wire_name(node, wire.ready_topic(role)), _qos.latched())
        self._timer = None
        self._text: str | None = None
        self._heartbeat = None

    def warming_up(self, **info: Any) -> None:
        """The node starts loading its compiled kernels: say so (``ready`` false, ``state``
        :data:`WARMING_UP`, ``kernels_compiled``: whether they were built ahead of time, else numba
        compiles them now or loads them from its cache) before that work, which holds the process."""
        from legfoot_ros.core.kernels import compiled

        self.info.update(info, state=WARMING_UP, kernels_compiled=compiled.mode() == "aot")
        self.update()

    def start(self, **info: Any) -> None:
        """The node's start-up is done: publish now, then keep the document up to date."""
        self.info.update(info)
        if self.info.get("state", WARMING_UP) == WARMING_UP:
            self.info["state"] = UP
        self.info.pop("kernels_compiled", None)
        self.started = True
        # what start-up made (modules, kernels, the warm-up's objects) lives as long as the process: it is
        # moved out of the collector's reach, so that no full collection of it falls on the first frames
        # (measured in the dynamics node: one of 40-100 ms soon after start-up, 335 ms on a loaded machine)
        gc.collect()
        gc.freeze()
        self.update()
        if self.required and not self.ready:
            self._timer = self.node.create_timer(CHECK_PERIOD_S, self.update)
        if self._heartbeat is None:
            self._heartbeat = self.node.create_timer(wire.HEARTBEAT_PERIOD_S, self.beat)

    def beat(self) -> None:
        """Publish the newest document again (the heartbeat)."""
        if self._text is not None:
            self._pub.publish(String(data=self._text))

    def await_listener(self, name: str, timeout_s: float, stop: threading.Event) -> float | None:
        """Wait until the node ``name`` subscribes to this ready topic and every subscriber known
        is matched, then publish the document once more (it leaves once the ports the matching
        opened are open). Returns the seconds waited; None when ``timeout_s`` passed first or
        ``stop`` was set. Call it from a thread other than the node's executor."""
        t0 = time.monotonic()
        while not stop.is_set():
            infos = self.node.get_subscriptions_info_by_topic(self._pub.topic_name)
            if any(i.node_name == name for i in infos) and self._pub.get_subscription_count() >= len(infos):
                self.beat()
                return time.monotonic() - t0
            if time.monotonic() - t0 >= timeout_s:
                return None
            time.sleep(0.01)
        return None

    def set(self, **info: Any) -> None:
        """Change what the document says besides readiness (e.g. a source's plate count)."""
        self.info.update(info)
        if self.started:
            self.update()

    def update(self) -> None:
        counts = {t: int(sub() if callable(sub) else sub.get_publisher_count()) for t, sub in self.required.items()}
        waiting = [t for t, n in counts.items() if n == 0]
        ready = self.started and not waiting
        key = (ready, tuple(waiting), tuple(sorted(self.info.items(), key=lambda kv: kv[0])).__repr__())
        if key == self._last:
            return
        self._last = key
        if ready and not self.ready:
            what = f"; inputs matched: {', '.join(counts)}" if counts else ""
            self.node.get_logger().info(f"ready on {_qos.wire_name(self.node, wire.ready_topic(self.role))}{what}")
        self.ready = ready
        self._text = wire.ready_text(self.role, self.node.get_name(), ready=ready, inputs=counts,
                                     waiting_for=waiting, **self.info)
        self._pub.publish(String(data=self._text))
        if ready and self._timer is not None:  # matched once is enough: the launcher starts the source now
            self._timer.cancel()
            self._timer = None
