"""The launcher owns its nodes: a node it started ends when it ends, however it ends.

``legfoot replay``/``live`` start each node with ``LAUNCHER_PID_ENV`` set to their own pid and
(Linux) a parent-death signal, SIGINT, set through ``prctl`` before the node's program starts
(:func:`node_preexec`). The signal covers a launcher that is
killed (SIGKILL included); :func:`launcher_gone` is the fallback the nodes' spin loops check
(no prctl, or a launcher that died before it was set): the node's parent is no longer the
launcher that started it. Either way the node stops as on SIGINT (the recorder closes its bag).
A node started otherwise (``ros2 run``, a launch file) has no ``LAUNCHER_PID_ENV`` and is not
watched.

A stop signal may come at any moment of a node's life, also before its ``main`` has its handlers
(Python's own SIGINT handler would raise KeyboardInterrupt inside an import: a traceback in the
node's log). So the launcher starts a node with ``STOP_SIGNALS`` blocked (``node_preexec``; the
mask outlives exec), and the node's main installs its handlers and only then unblocks them
(:func:`take_stop_signals`): a signal that came meanwhile was held by the kernel and arrives at
the handler then.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from typing import Any

LAUNCHER_PID_ENV = "LEGFOOT_LAUNCHER_PID"
"""Environment variable: the pid of the ``legfoot`` launcher that started this node."""

LAUNCHER_WATCH_ENV = "LEGFOOT_LAUNCHER_WATCH"
"""Environment variable: the node name of that launcher's watch (``nodes._watch.GraphWatch``),
which listens to every node's ready topic; a source waits for it before its stream
(``_ready.Readiness.await_listener``)."""

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""What stops a node (the launcher's SIGINT, its parent-death signal; SIGTERM of a process manager)."""

_PR_SET_PDEATHSIG = 1
_launcher = os.environ.get(LAUNCHER_PID_ENV, "")
_LAUNCHER_PID = int(_launcher) if _launcher.isdigit() else None


def launcher_watch() -> str | None:
    """The node name of the launcher's watch (``LAUNCHER_WATCH_ENV``), None for a node started otherwise."""
    return os.environ.get(LAUNCHER_WATCH_ENV) or None


def launcher_gone() -> bool:
    """True when this node was started by a launcher that is no longer its parent (it died;
    the node was re-parented). A cheap check (one getppid), called between callbacks."""
    return _LAUNCHER_PID is not None and os.getppid() != _LAUNCHER_PID


def take_stop_signals(handler: Callable[[int, Any], None]) -> Callable[[], None]:
    """Install ``handler`` for ``STOP_SIGNALS`` in this (main) thread, then unblock them (a node
    started by the launcher has them blocked until now: one that came meanwhile is handled now).
    Returns what to call once the node is finished: it ignores the stop signals from then on (the
    process ends after its main): a later one (a second Ctrl-C, the parent-death signal of a
    launcher that was killed meanwhile) must not kill the interpreter's shutdown or raise into it.
    (It put the previous handlers back in a process the launcher had not started: three signals
    50 ms apart then killed a node that had finished within 100 ms, exit -15.)"""
    for s in STOP_SIGNALS:
        signal.signal(s, handler)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)

    def finished() -> None:
        for s in STOP_SIGNALS:
            signal.signal(s, signal.SIG_IGN)
    return finished


def node_preexec(nice: int = 0, sig: int = signal.SIGINT, block: bool = False) -> Callable[[], None]:
    """A ``subprocess.Popen(preexec_fn=...)`` for a node: its niceness raised by ``nice``,
    (Linux ``PR_SET_PDEATHSIG``) ``sig`` sent to it when its parent, the launcher's thread that
    starts it, ends, and with ``block`` ``STOP_SIGNALS`` blocked until the node's main takes them
    (:func:`take_stop_signals`; only for a program that does). libc is looked up here, in the
    launcher: nothing is imported between fork and exec."""
    prctl = None
    try:
        import ctypes

        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):  # not Linux: launcher_gone() is the watch
        pass

    def preexec() -> None:
        if block:
            signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        if nice:
            os.nice(nice)
        if prctl is not None:
            prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    return preexec
