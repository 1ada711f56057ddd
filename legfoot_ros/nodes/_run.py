"""Jazzy-style main() shared by the filter and dynamics nodes."""

from __future__ import annotations

import gc
import inspect
import signal
import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from legfoot_ros.files.atomic import write_summary
from legfoot_ros.nodes._parent import launcher_gone, take_stop_signals


class TimersEndFirst:
    """Mixin for an ``rclpy.node.Node``: ``destroy_node`` cancels the node's timers first.

    rclpy's EventsExecutor drops a removed node's timers only when it next updates its entities,
    and a timer event already queued by then still calls back into the destroyed node (its
    publishers raise ``InvalidHandle``: seen when a test ends one node of several on one
    executor); the queued event of a cancelled timer is skipped."""

    def destroy_node(self) -> None:
        node: Node = self  # type: ignore[assignment]
        for timer in list(node.timers):
            timer.cancel()
        super().destroy_node()  # type: ignore[misc]


def settle_after_start_up() -> None:
    """Once a node is built, before its first frame:

    * the garbage collector: the objects made so far (modules, model, compiled kernels) never
      become garbage, so they are kept out of its scans, and young objects are collected less
      often, so that a full collection does not stall a frame for milliseconds (measured at
      300 Hz: p99 of the graph 4-10 ms instead of 6-19 ms);
    * rclpy's logger: its first message after new modules were imported looks up every module's
      source file (``inspect.getframeinfo``), 100-150 ms here; done now, not when the first
      stream message is logged (it held the live source's first frames back by 150 ms).
    """
    inspect.getframeinfo(inspect.currentframe())
    gc.collect()
    gc.freeze()
    gc.set_threshold(50_000, 20, 100)


def run_node(factory: Callable[[], Node], name: str, args: list[str] | None = None) -> None:
    """Create the node and spin it on rclpy's EventsExecutor (several times less overhead per
    message than the SingleThreadedExecutor: what lets a Python node keep up with 1000 Hz
    frames); SIGINT/SIGTERM end it cleanly at any moment (``_parent.take_stop_signals``: one that
    came during the imports too), without a traceback. A node with ``stats()`` and a
    ``summary_path`` parameter writes its statistics there as JSON on the way out, one with a
    ``clock`` (``FrameClock``) and a ``timing_path`` parameter its per-frame publish times; it ends
    too when the launcher that started it has (``_parent``). A bad parameter (ValueError at start)
    is one line on stderr and exit status 2."""
    node = None
    state: dict[str, object] = {"phase": "starting", "signal": None}

    def on_signal(signum: int, _frame: object) -> None:
        # While spinning, a callback may be running inside the executor's C++ code: an exception
        # raised there aborts the process (pybind11 terminate, no summary written); so the spin
        # loop checks a flag. Before it (the node's construction and warm-up) the first signal
        # interrupts at once; any later one, and any while the node finishes (its summary,
        # destroy_node), only sets the flag: nothing interrupts the way out.
        first = state["signal"] is None
        if first:
            state["signal"] = signal.Signals(signum).name
        if first and state["phase"] == "starting":
            raise KeyboardInterrupt

    error = None
    finished = None
    try:
        try:
            finished = take_stop_signals(on_signal)
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
            node = factory()
            settle_after_start_up()
            executor = EventsExecutor()
            executor.add_node(node)
            state["phase"] = "spinning"
            # spin_once, not spin(): the C++ spin would not return to Python for the signals
            while rclpy.ok() and not launcher_gone() and state["signal"] is None:
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except ValueError as exc:
            state["phase"] = "finishing"
            error = f"{name}: error: {exc}"
        finally:
            state["phase"] = "finishing"
            if node is not None:
                finish_node(node)
            if rclpy.ok():
                rclpy.shutdown()
    except KeyboardInterrupt:  # the first signal in the instant between two of the steps above
        pass
    if finished is not None:
        finished()
    if error is not None:
        print(error, file=sys.stderr)
        sys.exit(2)


def finish_node(node: Node) -> None:
    """The end of a node's run: a node with ``stats()`` and a ``summary_path`` parameter writes
    its statistics there as JSON, one with a ``clock`` (``FrameClock``) and a ``timing_path``
    its per-frame publish times; then it is destroyed (``run_node``, and the tests that run
    nodes in their own process)."""
    path = node.get_parameter("summary_path").value if node.has_parameter("summary_path") else ""
    if path and hasattr(node, "stats"):
        write_summary(path, node.stats(), node.get_name())
    timing = node.get_parameter("timing_path").value if node.has_parameter("timing_path") else ""
    if timing and getattr(node, "clock", None) is not None:
        node.clock.save(timing)
    node.destroy_node()
