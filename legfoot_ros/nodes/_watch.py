"""The launcher's own rclpy node: it learns through ROS, not from the nodes' log text, when the
graph is ready and when a stage is done.

:class:`GraphWatch` joins the graph's domain (the same ``ROS_DOMAIN_ID`` and
``ROS_AUTOMATIC_DISCOVERY_RANGE`` as the node processes it starts) and subscribes to every
``/legfoot/<role>/ready`` and ``/legfoot/<role>/done`` topic of the wire contract (latched, so
a document published before the watch was discovered still arrives). :meth:`GraphWatch.wait_ready`
returns once each expected node process has said it is ready (its subscriptions exist and,
where it matters, its inputs are matched); a process that ends meanwhile is an error naming its
log. A node that says it is warming up (``state`` ``warming_up``: loading, or on a cold cache
compiling, its numerical kernels) is waited for up to ``WARM_UP_TIMEOUT_S`` with a progress
line; one that has said nothing yet, up to ``START_TIMEOUT_S``. What a node still waits for is
reported with the graph API's view of the topic (how many publishers the graph has), so a stuck
start-up says where it is stuck.

It has its own ``rclpy.Context`` (and no signal handlers), so it can run inside a process that
uses rclpy otherwise, e.g. a test.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from collections.abc import Callable, Collection, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from legfoot_ros import wire
from legfoot_ros.core.errors import LegfootError
from legfoot_ros.nodes import _qos
from legfoot_ros.nodes._ready import WARMING_UP

START_TIMEOUT_S = 60.0
"""How long a node may take to say anything on its ready topic (rclpy import, model, subscriptions)."""
WARM_UP_TIMEOUT_S = 600.0
"""How long a node that says it is warming up may take (compiling every kernel on a cold cache:
about a minute on 2 cores, several with the other nodes compiling beside it)."""
PROGRESS_AFTER_S = 10.0
"""A node warming up this long gets a progress line (loading cached kernels takes 0.3-2 s, up to 6 s
with the other nodes starting beside it on 2 cores), then
every ``PROGRESS_EVERY_S``; at once if it says its kernels are not compiled."""
PROGRESS_EVERY_S = 15.0
OTHERS_WAIT_S = 1.0
"""How long after joining the domain the launcher listens for nodes of another run before it starts
its own (DDS discovery of a running participant on loopback takes 0.2 to 3 s: what is not seen by
then is seen in their ready documents while this run's nodes start, ``OTHERS_SEEN_S``)."""
OTHERS_SEEN_S = 3.5
"""By then a running participant has been discovered (Fast DDS announces every 3 s)."""
HEARTBEAT_TIMEOUT_S = 5.0
"""A node process whose start-up is done and that has not published its ready document (its
heartbeat, every ``wire.HEARTBEAT_PERIOD_S``) for this long while the launcher listened has stopped
responding (stopped, hung): the launcher treats it as dead (``runner.GraphRunner.kill_unresponsive``).
Five heartbeats: a node's executor is never held that long by its own work (a frame takes
milliseconds; loading kernels happens before start-up is done)."""
MATCH_TIMEOUT_S = 15.0
"""How long after that the inputs may take to be matched (DDS discovery, a second or two on
loopback) before the run goes on with a warning."""


class NodeEndedError(LegfootError):
    """A node process ended while the graph was starting (names the node and its log)."""


@contextmanager
def _environ(values: Mapping[str, str]) -> Iterator[None]:
    """``os.environ`` with ``values`` while the block runs (rcl reads the discovery range from the
    environment when the context is initialised)."""
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class GraphWatch:
    """A small node of the launcher that hears the graph's ready and done documents."""

    def __init__(self, env: Mapping[str, str], name: str = "legfoot_launcher", namespace: str = wire.NAMESPACE,
                 legs: tuple[str, ...] = ()) -> None:
        self.namespace = wire.check_namespace(namespace)
        """The graph's namespace: the ready and done topics are heard under it; with ``legs`` (both
        legs at once) also each leg's dynamics node's, in ``<namespace>/<side>``, as ``dynamics_<side>``."""
        domain = int(env.get("ROS_DOMAIN_ID") or 0)
        discovery = {k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS",
                                         "ROS_DISCOVERY_SERVER", "FASTRTPS_DEFAULT_PROFILES_FILE") if k in env}
        self.context = Context()
        # the DDS participant may be made with the context or the first node: both under the env
        with _environ(discovery):
            rclpy.init(context=self.context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
            self.node = rclpy.create_node(f"{name}_{os.getpid()}", context=self.context, enable_rosout=False,
                                          start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.created = time.monotonic()
        """When the watch joined the domain (discovery goes on in DDS's threads from then on)."""
        self.ready: dict[str, dict[str, Any]] = {}
        """role -> the newest ready document heard."""
        self.ready_pids: dict[str, set[int]] = {}
        """role -> the pids of every process that said it is ready in that role."""
        self.done: dict[str, dict[str, Any]] = {}
        """role -> the newest done document heard (its JSON)."""
        self.on_ready: list[Callable[[dict[str, Any]], None]] = []
        """Called with every ready document as it arrives (e.g. to compare a source's plates)."""
        self.interrupt: Callable[[], None] | None = None
        """Called before each spin: the launcher's stop check (it raises to end a wait)."""
        self.heard: dict[int, tuple[float, str | None]] = {}
        """pid -> (when its newest ready document was heard, monotonic s; the state it says)."""
        self._listening_since = time.monotonic()
        self._last_spin: float | None = None
        latched = _qos.latched()
        ready = {role: self._name(wire.ready_topic(role)) for role in wire.ROLES}
        done = {role: self._name(wire.done_topic(role)) for role in ("source", "filter", "dynamics")}
        for side in legs:
            ready[f"dynamics_{side}"] = wire.in_namespace(wire.ready_topic("dynamics"), f"{self.namespace}/{side}")
            done[f"dynamics_{side}"] = wire.in_namespace(wire.done_topic("dynamics"), f"{self.namespace}/{side}")
        self._ready_topics = ready
        for key, topic in ready.items():
            self.node.create_subscription(String, topic, lambda msg, key=key: self._on_ready(msg, key), latched)
        for key, topic in done.items():
            self.node.create_subscription(String, topic, lambda msg, key=key: self._on_done(key, msg), latched)

    def _name(self, topic: str) -> str:
        return wire.in_namespace(topic, self.namespace)

    # -- callbacks
    def _on_ready(self, msg: String, key: str | None = None) -> None:
        try:
            doc = wire.parse_ready(msg.data)
        except wire.WireError:
            return
        self.ready[key or doc["role"]] = doc
        if isinstance(doc.get("pid"), int):
            self.ready_pids.setdefault(key or doc["role"], set()).add(doc["pid"])
            self.heard[doc["pid"]] = (time.monotonic(), doc.get("state"))
        for f in self.on_ready:
            f(doc)

    def _on_done(self, role: str, msg: String) -> None:
        try:
            doc = json.loads(msg.data)
        except ValueError:
            doc = {"text": msg.data}
        self.done[role] = doc if isinstance(doc, dict) else {"value": doc}

    # -- waiting
    def spin(self, seconds: float = 0.05) -> None:
        """Handle what has arrived, for about ``seconds``."""
        start = time.monotonic()
        if self._last_spin is None or start - self._last_spin > wire.HEARTBEAT_PERIOD_S:
            self._listening_since = start  # not listening meanwhile: silences count from now
        end = start + seconds
        try:
            while True:
                if self.interrupt is not None:
                    self.interrupt()
                self.executor.spin_once(timeout_sec=max(0.0, min(0.05, end - time.monotonic())))
                if time.monotonic() >= end:
                    return
        finally:
            self._last_spin = time.monotonic()

    def listen_anew(self) -> None:
        """Count every node's silence from now on (:meth:`silent_for`), as after a pause of the
        launcher's own listening: e.g. once a node that held the others up was killed."""
        self._listening_since = time.monotonic()

    def silent_for(self, pid: int) -> float | None:
        """How long the process ``pid`` has not been heard on its ready topic (its heartbeat) while
        this watch listened, s; None while it has not beaten yet (nothing heard, or it says it is
        warming up: loading kernels holds a node before its heartbeat starts)."""
        heard = self.heard.get(pid)
        if heard is None or heard[1] == WARMING_UP:
            return None
        return time.monotonic() - max(heard[0], self._listening_since)

    def ready_of(self, role: str, pid: int | None = None) -> dict[str, Any] | None:
        """The newest ready document of ``role`` (of the process ``pid``, when given)."""
        doc = self.ready.get(role)
        if doc is None or (pid is not None and doc.get("pid") != pid):
            return None
        return doc

    def _waiting(self, role: str, doc: dict[str, Any] | None) -> str:
        if doc is None:
            return f"{role} (not up: no {self._ready_topics.get(role, role)})"
        if doc.get("state") == WARMING_UP:
            return f"{role} (warming up: loading or compiling its kernels)"
        topics = [self._name(t) for t in doc.get("waiting_for") or []]
        seen = ", ".join(f"{t}: {self.node.count_publishers(t)} publisher(s) in the graph" for t in topics)
        return f"{role} (waiting for a matched publisher on {seen or 'its inputs'})"

    def wait_ready(self, procs: Mapping[str, subprocess.Popen], logs: Path, *,
                   start_timeout_s: float = START_TIMEOUT_S, match_timeout_s: float = MATCH_TIMEOUT_S,
                   warm_up_timeout_s: float = WARM_UP_TIMEOUT_S, warn: Callable[[str], None] | None = None,
                   progress: Callable[[str], None] | None = None) -> None:
        """Wait until the node process of each role in ``procs`` has published a ready document
        saying ``ready`` (its own: the pid is checked). A process that ends meanwhile raises
        :class:`NodeEndedError` naming ``logs/<role>.log``; a node that has said nothing after
        ``start_timeout_s``, or still says it is warming up after ``warm_up_timeout_s`` (it is
        alive: loading or compiling its kernels; ``progress`` gets a line about it now and then),
        raises :class:`LegfootError`; one up but with inputs still unmatched ``match_timeout_s``
        later is reported to ``warn`` and the run goes on (it may miss the first frames of those
        inputs)."""
        t0 = time.monotonic()
        up_at: float | None = None
        told: dict[str, float] = {}  # role -> when its last progress line was given
        while True:
            for role, proc in procs.items():
                if proc.poll() is not None:
                    raise NodeEndedError(f"the {role} node ended at start-up (exit {proc.returncode}); "
                                         f"see {logs / (role + '.log')}")
            docs = {role: self.ready_of(role, proc.pid) for role, proc in procs.items()}
            if all(d is not None and d["ready"] for d in docs.values()):
                return
            now = time.monotonic()
            silent = [r for r, d in docs.items() if d is None]
            warming = [r for r, d in docs.items() if d is not None and not d["ready"] and d.get("state") == WARMING_UP]
            if silent and now - t0 > start_timeout_s:
                pending = [self._waiting(r, d) for r, d in docs.items() if d is None or not d["ready"]]
                raise LegfootError(f"nodes not ready after {start_timeout_s:.0f} s: {'; '.join(pending)}; "
                                   f"see their logs in {logs}")
            if warming and now - t0 > warm_up_timeout_s:
                raise LegfootError(f"{', '.join(warming)}: still warming up (loading or compiling the numerical "
                                   f"kernels) after {warm_up_timeout_s:.0f} s; see {logs}/<node>.log, and run "
                                   "'legfoot compile-kernels' once before a run")
            for role in warming:
                self._tell_warming(role, docs[role], now - t0, told, progress)
            if not silent and not warming:
                up_at = up_at if up_at is not None else now
                if now - up_at > match_timeout_s:
                    pending = [self._waiting(r, d) for r, d in docs.items() if not d["ready"]]
                    if warn is not None:
                        warn(f"after {match_timeout_s:g} s still {'; '.join(pending)}; "
                             "the recording may miss their first frames")
                    return
            self.spin(0.05)

    @staticmethod
    def _tell_warming(role: str, doc: dict[str, Any], waited_s: float, told: dict[str, float],
                      progress: Callable[[str], None] | None) -> None:
        """A progress line for a node warming up (see ``PROGRESS_AFTER_S``)."""
        cold = doc.get("kernels_compiled") is False
        last = told.get(role)
        due = (waited_s >= PROGRESS_AFTER_S or cold) if last is None else waited_s - last >= PROGRESS_EVERY_S
        if progress is None or not due:
            return
        told[role] = waited_s
        why = ("compiling the numerical kernels with numba (not built ahead of time: 'legfoot compile-kernels' "
               "builds them once, a minute or two)" if cold else "loading its compiled kernels")
        progress(f"the {role.replace('_', ' ')} node is warming up: {why}; {waited_s:.0f} s so far")

    def other_nodes(self, names: Collection[str], wait_s: float = OTHERS_WAIT_S) -> list[str]:
        """The legfoot nodes named ``names`` (ROS node names, ``wire.NODE_NAMES``) alive in the
        graph's namespace or below it, as the graph API sees them until ``wait_s`` after the watch
        was created (returns as soon as one is seen): called before this run's nodes start, they belong to another run
        on the same domain. Returns their full names, sorted."""
        end = self.created + wait_s
        prefix = self.namespace.rstrip("/") + "/"
        while True:
            found = sorted({f"{ns.rstrip('/')}/{name}" for name, ns in self.node.get_node_names_and_namespaces()
                            if name in names and (ns == self.namespace or ns.startswith(prefix))})
            if found or time.monotonic() >= end:
                return found
            self.spin(0.02)

    def foreign_ready(self, pids: Mapping[str, int]) -> list[str]:
        """The roles of ``pids`` (role -> the pid this run started) that a process with another
        pid said it is ready in: a node of another run in this graph's namespace and domain
        (heard until ``OTHERS_SEEN_S`` after the watch was created at least)."""
        while time.monotonic() < self.created + OTHERS_SEEN_S:
            self.spin(0.05)
        return sorted(role for role, pid in pids.items() if self.ready_pids.get(role, set()) - {pid})

    def wait_done(self, role: str, timeout_s: float, between: Callable[[], None] | None = None) -> dict | None:
        """The done document of ``role`` once it has been published (None after ``timeout_s``);
        ``between`` is called between the spins (e.g. to restart a node that died)."""
        end = time.monotonic() + timeout_s
        while role not in self.done and time.monotonic() < end:
            if between is not None:
                between()
            self.spin(0.05)
        return self.done.get(role)

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            if self.context.ok():
                rclpy.shutdown(context=self.context)
