"""The rerun file writer of ``legfoot process``: a child process forked at the run's start that
imports rerun (0.4 s) on another core while the parent reads and processes the trials, then writes
each leg's ``DIR/legfoot.rrd`` from the columns sent to it (``process_rerun.RrdColumns``).

This module imports nothing of the compiled core (the fork comes before it loads): the columns
are built in the parent (``process_rerun.rrd_columns``, imported when a leg is submitted).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from legfoot_ros.core.errors import LegfootError

__all__ = ["RrdJobs", "RrdWriter"]


class RrdWriter:
    """A forked child that imports rerun at once (0.4 s, on another core while this process reads
    and processes the trial) and then writes each ``.rrd`` whose columns (``process_rerun.RrdColumns``)
    are sent to it. Where there is no fork, :meth:`submit` writes at once. :meth:`close` waits and
    raises ``LegfootError`` naming the file that could not be written."""

    def __init__(self) -> None:
        self._pid: int | None = None
        if not hasattr(os, "fork"):
            return
        sys.stdout.flush()
        sys.stderr.flush()
        jobs_r, jobs_w = os.pipe()
        done_r, done_w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            os.close(jobs_w)
            os.close(done_r)
            os._exit(_rrd_child(jobs_r, done_w))
        os.close(jobs_r)
        os.close(done_w)
        self._pid, self._jobs, self._done = pid, os.fdopen(jobs_w, "wb"), os.fdopen(done_r, "rb")

    def submit(self, result, path: Path, columns=None) -> None:
        """Write ``path`` for one processed leg (``ProcessResult``; ``columns``: its
        ``process_outputs.ResultColumns``, else built), in the child."""
        from legfoot_ros.outputs.process_rerun import rrd_columns

        self.submit_columns(rrd_columns(result, columns), path)

    def submit_columns(self, columns, path: Path) -> None:
        """Write ``path`` from ``process_rerun.RrdColumns``, in the child."""
        if self._pid is None:  # no fork here
            from legfoot_ros.outputs.rrd_file import log_rrd

            log_rrd(columns, path)
            return
        import pickle

        try:
            pickle.dump((columns, Path(path)), self._jobs, protocol=pickle.HIGHEST_PROTOCOL)
            self._jobs.flush()
        except BrokenPipeError:
            pass  # the child is gone: close() says why

    def close(self, *, check: bool = True) -> None:
        if self._pid is None:
            return
        import pickle

        pid, self._pid = self._pid, None
        try:
            self._jobs.close()
        except BrokenPipeError:
            pass
        try:
            errors = pickle.load(self._done)
        except (EOFError, pickle.UnpicklingError):
            errors = None
        self._done.close()
        _, status = os.waitpid(pid, 0)
        if check and errors:
            raise LegfootError("; ".join(errors))
        if check and (errors is None or status != 0):
            raise LegfootError(f"the rerun file writer process ended with status {status}")


class RrdJobs:
    """Stands in for ``RrdWriter`` in a visit's worker process: keeps each leg's ``.rrd`` columns
    for the parent, whose one writer child (one import of rerun per run) writes them."""

    def __init__(self) -> None:
        self.jobs: list[tuple[object, Path]] = []

    def submit(self, result, path: Path, columns=None) -> None:
        """Keep ``path``'s columns (``RrdWriter.submit``) for the parent."""
        from legfoot_ros.outputs.process_rerun import rrd_columns

        self.jobs.append((rrd_columns(result, columns), Path(path)))

    def close(self, *, check: bool = True) -> None:
        pass


def _rrd_child(jobs_fd: int, done_fd: int) -> int:
    """The body of ``RrdWriter``'s child: write each job's ``.rrd``; send back the errors."""
    import pickle

    errors: list[str] = []
    try:
        from legfoot_ros.outputs import rerun_log

        rerun_log.import_rerun()  # rerun's import, the slow part, before a job comes
        from legfoot_ros.outputs.rrd_file import log_rrd

        with os.fdopen(jobs_fd, "rb") as jobs:
            while True:
                try:
                    columns, path = pickle.load(jobs)
                except EOFError:
                    break
                try:
                    log_rrd(columns, path)
                except Exception as exc:  # noqa: BLE001 - reported to the parent, which names the file
                    errors.append(f"{path}: {type(exc).__name__}: {exc}")
    except BaseException as exc:  # noqa: BLE001
        errors.append(f"the rerun file writer: {type(exc).__name__}: {exc}")
    with os.fdopen(done_fd, "wb") as done:
        pickle.dump(errors, done)
    return 0
