"""One process at a time: an exclusive ``flock`` on a file, the one primitive behind the run's
domain claims (``run.claim``) and the one writer per ``--out`` (``outputs.out_lock``). The kernel
drops the lock with its process however the process ends, so a lock is never stale; the record a
holder writes in the file (its pid) says who holds it.
"""

from __future__ import annotations

import errno
import fcntl
import os
from pathlib import Path

__all__ = ["lock_exclusive"]


def lock_exclusive(path: Path, mode: int = 0o600, *, nofollow: bool = False) -> int | None:
    """The descriptor of ``path`` (created with ``mode`` if missing; ``nofollow``: never through a
    symbolic link) locked by this process, or None at once when another process holds it. A file
    removed or replaced while we waited for its lock (its holder let it go) is opened again."""
    flags = os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | (getattr(os, "O_NOFOLLOW", 0) if nofollow else 0)
    while True:
        fd = os.open(path, flags, mode)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                return None
            raise
        except BaseException:
            os.close(fd)
            raise
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)
