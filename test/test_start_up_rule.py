"""A node still warming up (loading or compiling its kernels) is told apart from a dead one and
from a silent one: the node's ready document (``nodes._ready.Readiness``) says ``warming_up``
before that work, and the launcher (``GraphWatch.wait_ready``) waits for it up to its own bound
with progress lines, while a process that ended is an error at once and a node that says nothing
keeps the start-up bound. No ROS graph and no compile here: a stand-in watch hears scripted
documents, a stand-in node records what Readiness publishes."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from legfoot_ros import wire
from legfoot_ros.core.errors import LegfootError
from legfoot_ros.nodes import _ready
from legfoot_ros.nodes._watch import GraphWatch, NodeEndedError


class FakeProc:
    """A node process: alive until ``end()``."""

    def __init__(self, pid: int) -> None:
        self.pid, self.returncode = pid, None

    def poll(self) -> int | None:
        return self.returncode

    def end(self, status: int = 1) -> None:
        self.returncode = status


def doc(role: str, pid: int, *, ready: bool, state: str, **info) -> dict:
    return {"role": role, "node": f"legfoot_{role}", "pid": pid, "ready": ready, "inputs": {}, "waiting_for": [],
            "state": state, **info}


class ScriptedWatch(GraphWatch):
    """A GraphWatch without rclpy: ``script`` is a list of (seconds after the start, action), an
    action being a ready document (heard then) or a callable."""

    def __init__(self, script: list[tuple[float, object]]) -> None:
        self.namespace = wire.NAMESPACE
        self.ready, self.ready_pids, self.done = {}, {}, {}
        self.on_ready, self.interrupt = [], None
        self._ready_topics = {role: wire.ready_topic(role) for role in wire.ROLES}
        self.script = sorted(script, key=lambda e: e[0])
        self.t0 = time.monotonic()

    def spin(self, seconds: float = 0.05) -> None:
        time.sleep(0.01)
        while self.script and time.monotonic() - self.t0 >= self.script[0][0]:
            _, action = self.script.pop(0)
            if callable(action):
                action()
            else:
                self.ready[action["role"]] = action


LOGS = Path("/tmp/legfoot-logs")
FAST = dict(start_timeout_s=0.3, match_timeout_s=0.3, warm_up_timeout_s=2.0)


def test_a_node_warming_up_is_waited_for_past_the_start_up_bound(monkeypatch):
    """The dynamics node says warming_up (its kernels not compiled) and is ready 1.2 s later, four
    times the start-up bound: wait_ready returns, and the progress lines name the node and say
    it compiles; the filter, ready at once, is not mentioned."""
    monkeypatch.setattr("legfoot_ros.nodes._watch.PROGRESS_EVERY_S", 0.5)
    procs = {"dynamics": FakeProc(11), "filter": FakeProc(12)}
    watch = ScriptedWatch([(0.05, doc("filter", 12, ready=True, state="up")),
                           (0.1, doc("dynamics", 11, ready=False, state="warming_up", kernels_compiled=False)),
                           (1.2, doc("dynamics", 11, ready=True, state="up"))])
    lines: list[str] = []
    t0 = time.monotonic()
    watch.wait_ready(procs, LOGS, warn=pytest.fail, progress=lines.append, **FAST)
    assert 1.2 <= time.monotonic() - t0 < 2.0
    assert 2 <= len(lines) <= 4 and all("dynamics node is warming up" in s and "compiling" in s for s in lines), lines


def test_a_node_that_ends_while_warming_up_is_an_error_at_once():
    """A process that ends while its document says warming_up: NodeEndedError naming its log,
    as soon as it ended, not at a time-out."""
    procs = {"dynamics": FakeProc(21)}
    watch = ScriptedWatch([(0.05, doc("dynamics", 21, ready=False, state="warming_up", kernels_compiled=True)),
                           (0.4, procs["dynamics"].end)])
    t0 = time.monotonic()
    with pytest.raises(NodeEndedError, match=r"the dynamics node ended at start-up \(exit 1\); see .*dynamics\.log"):
        watch.wait_ready(procs, LOGS, **FAST)
    assert time.monotonic() - t0 < 1.0


def test_a_silent_node_keeps_the_start_up_bound():
    """A node alive that never publishes a document: the start-up bound's error, naming its
    ready topic, while the other node warming up does not extend it."""
    procs = {"dynamics": FakeProc(31), "recorder": FakeProc(32)}
    watch = ScriptedWatch([(0.05, doc("dynamics", 31, ready=False, state="warming_up"))])
    t0 = time.monotonic()
    with pytest.raises(LegfootError, match=r"nodes not ready after \d+ s: .*recorder \(not up: no /legfoot/recorder/ready\)"):
        watch.wait_ready(procs, LOGS, **FAST)
    assert 0.3 <= time.monotonic() - t0 < 1.0


def test_a_node_warming_up_too_long_is_an_error():
    """Warming up past its own bound: an error naming the node and the compile command."""
    procs = {"filter": FakeProc(41)}
    watch = ScriptedWatch([(0.05, doc("filter", 41, ready=False, state="warming_up", kernels_compiled=True))])
    with pytest.raises(LegfootError, match=r"filter: still warming up .* after \d+ s; .*legfoot compile-kernels"):
        watch.wait_ready(procs, LOGS, **{**FAST, "warm_up_timeout_s": 0.6})


def test_a_loading_node_gets_no_progress_line_before_its_time():
    """Kernels in the cache (kernels_compiled true) and ready within PROGRESS_AFTER_S: no line."""
    procs = {"dynamics": FakeProc(51)}
    watch = ScriptedWatch([(0.02, doc("dynamics", 51, ready=False, state="warming_up", kernels_compiled=True)),
                           (0.5, doc("dynamics", 51, ready=True, state="up"))])
    lines: list[str] = []
    watch.wait_ready(procs, LOGS, progress=lines.append, **FAST)
    assert lines == []


# ------------------------------------------------------------------ what a node publishes
class FakeNode:
    """What Readiness uses of an rclpy node: a publisher that records, a name, a logger."""

    def __init__(self) -> None:
        self.sent: list[dict] = []
        self.timers: list[tuple[float, object]] = []

    def create_publisher(self, _type, _topic, _qos):
        node = self

        class Pub:
            def publish(self, msg) -> None:
                node.sent.append(wire.parse_ready(msg.data))
        return Pub()

    def get_name(self) -> str:
        return "legfoot_dynamics"

    def get_namespace(self) -> str:
        return "/legfoot"

    def get_logger(self):
        class Log:
            def info(self, _text: str) -> None:
                pass
        return Log()

    def create_timer(self, period_s, callback):
        self.timers.append((period_s, callback))


def test_the_ready_document_says_warming_up_then_up(monkeypatch):
    """warming_up(): ready false, state warming_up, kernels_compiled false under the JIT; start():
    ready true, state up (a source keeps its own state), kernels_compiled gone, the document
    published again by a timer of the heartbeat period from then on, and the objects
    of start-up frozen out of the garbage collector's generations (no full collection of them on
    the first frames)."""
    import gc

    monkeypatch.setattr("legfoot_ros.core.kernels.compiled.mode", lambda: "jit")
    node = FakeNode()
    r = _ready.Readiness(node, "dynamics")
    r.warming_up()
    gc.unfreeze()
    try:
        r.start(side="right")
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
    first, second = node.sent
    assert (first["ready"], first["state"], first["kernels_compiled"]) == (False, _ready.WARMING_UP, False)
    assert (second["ready"], second["state"], second["side"]) == (True, _ready.UP, "right")
    assert "kernels_compiled" not in second
    # once up, the document again every HEARTBEAT_PERIOD_S (the heartbeat the launcher watches)
    (period, beat), = node.timers
    assert period == wire.HEARTBEAT_PERIOD_S
    beat()
    assert node.sent[-1] == second
    node = FakeNode()
    r = _ready.Readiness(node, "source")
    r.warming_up()
    r.start(state="waiting")
    assert [d["state"] for d in node.sent] == [_ready.WARMING_UP, "waiting"]
    assert json.loads(json.dumps(node.sent[-1]))["ready"] is True
