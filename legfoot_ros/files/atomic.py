"""Files written whole or not at all: a summary is written to a temporary file beside it, then
renamed over it (``os.replace``), so a reader never sees a 0-byte or cut summary, whatever
stopped the writer (a kill, a full disk). One helper for every node's summary and the run's
``summary.json``.

:func:`out_of_space` is the one test of "the disk is full" (ENOSPC, EDQUOT, EFBIG) the nodes and
the launcher share.
"""

from __future__ import annotations

import errno
import json
import os
import sys
from pathlib import Path
from typing import Any

__all__ = ["out_of_space", "say", "write_bytes_atomic", "write_json_atomic", "write_summary", "write_text_atomic"]

_NO_ROOM = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def out_of_space(exc: BaseException) -> bool:
    """True for an OSError that says there is no room left: a full disk (ENOSPC), a quota
    (EDQUOT), a file size limit (EFBIG)."""
    return isinstance(exc, OSError) and exc.errno in _NO_ROOM


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through ``path``'s directory's temporary file
    ``.<name>.<pid>.tmp`` and ``os.replace``: ``path`` then holds either its old content or all
    of ``data``. On an error (OSError: a full disk) the temporary file is removed and the error
    raised; ``path`` is left as it was."""
    target = Path(path)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """``text`` (UTF-8) to ``path`` by :func:`write_bytes_atomic`."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | os.PathLike, doc: Any) -> None:
    """``doc`` as indented JSON (a final newline) to ``path`` by :func:`write_text_atomic`."""
    write_text_atomic(path, json.dumps(doc, indent=2) + "\n")


def write_summary(path: str | os.PathLike, doc: Any, who: str) -> str | None:
    """A node's summary ``doc`` to ``path`` (:func:`write_json_atomic`); a failure (a full disk)
    is one line on stderr, ``<who>: error: cannot write its summary: <the OSError>``, never a
    traceback, and returned (None: written). The summary is then missing, not empty: the
    launcher counts a stage without its summary as a loss (``run.losses``)."""
    try:
        write_json_atomic(path, doc)
    except OSError as exc:
        text = f"cannot write its summary {path}: {exc.strerror or exc}"
        say(f"{who}: error: {text}")
        return text
    return None


def say(line: str) -> None:
    """``line`` on stderr, if it can be written: a node's log on a full disk may take no more
    (an error about the disk must not become a traceback itself)."""
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass
