"""The launcher owns its nodes: a node it started ends when it ends, however it ends.

``legfoot replay``/``live`` start each node with ``LAUNCHER_PID_ENV`` set to their own pid and
(Linux) a parent-death signal, SIGINT, set through ``prctl`` before the node's program starts
(:func:`node_preexec`). The signal covers a launcher that is
killed (SIGKILL included); :func:`launcher_gone` is the fallback the nodes' spin loops check
(no prctl, or a launcher that died before it was set): the node's parent is no longer the
launcher that started it. Either way the node stops as on SIGINT (the recorder closes its bag).
A node started otherwise (``ros2 run``, a launch file) has no ``LAUNCHER_PID_ENV`` and is not
watched.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable

LAUNCHER_PID_ENV = "LEGFOOT_LAUNCHER_PID"
"""Environment variable: the pid of the ``legfoot`` launcher that started this node."""

_PR_SET_PDEATHSIG = 1
_launcher = os.environ.get(LAUNCHER_PID_ENV, "")
_LAUNCHER_PID = int(_launcher) if _launcher.isdigit() else None


def launcher_gone() -> bool:
    """True when this node was started by a launcher that is no longer its parent (it died;
    the node was re-parented). A cheap check (one getppid), called between callbacks."""
    return _LAUNCHER_PID is not None and os.getppid() != _LAUNCHER_PID


def node_preexec(nice: int = 0, sig: int = signal.SIGINT) -> Callable[[], None]:
    """A ``subprocess.Popen(preexec_fn=...)`` for a node: its niceness raised by ``nice`` and
    (Linux ``PR_SET_PDEATHSIG``) ``sig`` sent to it when its parent, the launcher's thread that
    starts it, ends. libc is looked up here, in the launcher: nothing is imported between fork
    and exec."""
    prctl = None
    try:
        import ctypes

        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):  # not Linux: launcher_gone() is the watch
        pass

    def preexec() -> None:
        if nice:
            os.nice(nice)
        if prctl is not None:
            prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    return preexec
