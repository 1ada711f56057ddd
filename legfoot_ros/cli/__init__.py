"""The ``legfoot`` command: :func:`main`, the subcommands one module each (``cli.replay``,
``cli.process``, ...), the command table in ``cli.commands``; :func:`run` is the executable.

Importing this package is cheap: ``main`` imports the command table when it runs.
"""

from __future__ import annotations

import os
import sys
from typing import NoReturn


def main(argv: list[str] | None = None) -> int:
    """``legfoot ARGV`` (``sys.argv[1:]`` when None): the exit status (``cli.commands.main``)."""
    from legfoot_ros.cli.commands import main as run

    return run(argv)


def run() -> NoReturn:
    """The ``legfoot`` executable: :func:`main`, then :func:`end_process`."""
    end_process(main())


def end_process(code: int) -> NoReturn:
    """End the process with ``code`` once what it wrote is flushed, without the interpreter's
    teardown when nothing is left for it to do: the compiled core's (numba, LLVM) unloading took
    0.2 s of every ``legfoot`` command. The ordinary exit (``sys.exit``) when something may still
    need it: a thread or child process still running, a cleanup registered to run at exit
    (``weakref.finalize``, such as a temporary directory's; numba's own are the teardown), rclpy or
    rerun loaded in this process."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (BrokenPipeError, OSError):  # a closed pipe (``| head``): nothing more can be said
        pass
    if not _teardown_needed():
        import logging

        logging.shutdown()
        os._exit(code)
    sys.exit(code)


def _teardown_needed() -> bool:
    import threading
    import weakref

    if "rclpy" in sys.modules or "rerun" in sys.modules:
        return True
    if any(t.is_alive() and not t.daemon for t in threading.enumerate() if t is not threading.main_thread()):
        return True
    mp = sys.modules.get("multiprocessing")
    if mp is not None and mp.active_children():
        return True
    registry = getattr(weakref.finalize, "_registry", {})
    return any(getattr(info, "atexit", True) and not _compiler_cleanup(info.func) for info in list(registry.values()))


def _compiler_cleanup(func: object) -> bool:
    """Whether an exit cleanup is the compiled core's own (numba's dispatchers, its runtime): the
    teardown to skip, since the process's memory goes with it."""
    module = getattr(func, "__module__", "") or ""
    return module.split(".")[0] in ("numba", "llvmlite")
