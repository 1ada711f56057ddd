"""One writer per output directory: ``DIR/.legfoot.lock`` names the process writing ``DIR``.

A second ``legfoot process`` on the same ``--out`` is refused at once (exit 2), naming the pid
that holds it, instead of both writing and one's files replacing the other's. The lock is an
``flock`` on the file (the kernel releases it when its process ends, however it ends); the pid
written in the file says who holds it. A lock file left by a process that was killed (its pid
is in it, nobody holds the ``flock``) is taken over, and the caller says so.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Final

from legfoot_ros.core.errors import LegfootError
from legfoot_ros.files.locks import lock_exclusive

LOCK_NAME: Final = ".legfoot.lock"
"""The lock file's name in the output directory."""


class OutputLockedError(LegfootError):
    """Another process writes the output directory (``pid``: its process id, None if unknown)."""

    def __init__(self, message: str, pid: int | None) -> None:
        super().__init__(message)
        self.pid = pid


def _pid_in(text: str) -> int | None:
    first = text.split(maxsplit=1)[0] if text.split() else ""
    return int(first) if first.isdigit() else None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class OutputLock:
    """The lock of output directory ``out`` (created if missing), held from :meth:`acquire` to
    :meth:`release` (or the ``with`` block). ``took_over``: the pid of a dead process whose lock
    file was left (None when the lock was free)."""

    def __init__(self, out: Path, what: str = "legfoot process") -> None:
        self.out = Path(out)
        self.path = self.out / LOCK_NAME
        self.what = what
        self.took_over: int | None = None
        self._fd: int | None = None

    def acquire(self) -> OutputLock:
        """Take the lock, or raise :class:`OutputLockedError` naming the holder's pid."""
        self.out.mkdir(parents=True, exist_ok=True)
        fd = lock_exclusive(self.path, 0o644, nofollow=True)
        if fd is None:
            pid = self._holder()
            who = f"pid {pid}" if pid is not None else "another process"
            raise OutputLockedError(
                f"{self.out}: another {self.what} is writing this directory ({who}, lock file {self.path}); "
                f"wait for it to finish or choose another --out", pid)
        old = _pid_in(os.pread(fd, 64, 0).decode("ascii", "replace"))
        if old is not None and old != os.getpid() and not _alive(old):
            self.took_over = old
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {self.what}\n".encode(), 0)
        self._fd = fd
        return self

    def _holder(self) -> int | None:
        """The pid in the lock file (a few tries: its holder writes it just after locking)."""
        import time

        for _ in range(10):
            try:
                pid = _pid_in(self.path.read_text(encoding="ascii", errors="replace"))
            except OSError:
                pid = None
            if pid is not None:
                return pid
            time.sleep(0.01)
        return None

    def release(self) -> None:
        """Remove the lock file and let the lock go (idempotent)."""
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


__all__ = ["LOCK_NAME", "OutputLock", "OutputLockedError"]
