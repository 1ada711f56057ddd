"""One graph run per ROS domain, decided before any node starts.

A ``legfoot replay``/``live`` (and ``demo``) run claims its ROS domain and namespace for the roles
it runs (the whole graph: every role of ``runner.NODE_ROLES``; ``--nodes``: those) before it joins
the domain or starts a node: one lock file per (domain, namespace, role) in a directory of this
user's (:func:`claim_dir`), held with ``flock`` for the whole run, naming the run that holds it
(pid, ``--out``, command, when). Taking it is atomic (the kernel grants the lock to one process;
the others are refused at once, :class:`RunClaimedError`, naming the holder), and a claim of a run
that ended however it ended (kill -9 included) is free: the kernel dropped its lock with the
process. A file left naming a pid whose lock is gone is a stale claim; it is taken over and said
(:attr:`DomainClaim.stale`).

A lock file sees only this machine's runs of this user: the runner still looks for another run's
nodes on the domain through ROS (``runner.check_no_other_run``: another host's run, a node
started by hand).

No rclpy here.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from legfoot_ros.core.errors import LegfootError
from legfoot_ros.files.locks import lock_exclusive

__all__ = ["CLAIM_DIR_ENV", "ClaimError", "DomainClaim", "RunClaimedError", "claim_dir", "claim_domain",
           "claim_path", "holder_text"]

CLAIM_DIR_ENV = "LEGFOOT_CLAIM_DIR"
"""Environment variable: the directory of the claims instead of :func:`claim_dir`'s default (tests)."""

HOLDER_READ_S = 1.0
"""How long a refused claim waits for the holder's record (the holder writes it right after it got
the lock), s."""


class ClaimError(LegfootError):
    """The claim directory cannot be used (not ours, not a directory, not writable)."""


class RunClaimedError(LegfootError):
    """Another run on this machine holds the ROS domain and namespace (or one of the roles) this run
    asked for. A refusal: exit status 2 (``refused``)."""

    refused = True

    def __init__(self, domain: int, namespace: str, role: str, holder: Mapping[str, Any] | None) -> None:
        self.domain, self.namespace, self.role = domain, namespace, role
        self.holder = dict(holder or {})
        super().__init__(f"ROS domain {domain}, namespace {namespace} is taken by another run on this machine: "
                         f"{holder_text(self.holder)}; stop that run, or run this one on another domain "
                         f"(ROS_DOMAIN_ID=<0-232>) or --namespace")


def holder_text(holder: Mapping[str, Any]) -> str:
    """A run's claim record as words: ``pid 123 (legfoot replay --out DIR, since 02:31:05 UTC)``."""
    if not holder.get("pid"):
        return "a run that is starting (its record is not written yet)"
    what = [str(holder.get("prog") or "a run") + (f" --out {holder['out']}" if holder.get("out") else "")]
    if isinstance(holder.get("since"), (int, float)):
        what.append(f"since {time.strftime('%H:%M:%S UTC', time.gmtime(holder['since']))}")
    return f"pid {holder['pid']} ({', '.join(what)})"


def claim_dir(environ: Mapping[str, str] | None = None) -> Path:
    """The directory of this user's claims, made (mode 0700) if missing: ``$LEGFOOT_CLAIM_DIR``, else
    ``$XDG_RUNTIME_DIR/legfoot`` (a per-user runtime directory), else ``<tmp>/legfoot-<uid>``. One
    that another user owns is refused (:class:`ClaimError`): its locks would not be this user's."""
    env = os.environ if environ is None else environ
    if env.get(CLAIM_DIR_ENV):
        path = Path(env[CLAIM_DIR_ENV])
    elif env.get("XDG_RUNTIME_DIR") and Path(env["XDG_RUNTIME_DIR"]).is_dir():
        path = Path(env["XDG_RUNTIME_DIR"]) / "legfoot"
    else:
        path = Path(tempfile.gettempdir()) / f"legfoot-{os.getuid()}"
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = path.lstat()
    except OSError as exc:
        raise ClaimError(f"{path}: expected a directory for the runs' domain claims, got {exc}") from exc
    if not path.is_dir() or path.is_symlink():
        raise ClaimError(f"{path}: expected a directory for the runs' domain claims, got something else")
    if st.st_uid != os.getuid():
        raise ClaimError(f"{path}: expected a directory of this user (uid {os.getuid()}) for the runs' domain "
                         f"claims, got one of uid {st.st_uid}; set {CLAIM_DIR_ENV}=DIR")
    return path


def claim_path(directory: Path, domain: int, namespace: str, role: str) -> Path:
    """The lock file of ``role`` in ``namespace`` on ``domain`` (``/`` of the namespace as ``%``)."""
    return directory / f"domain-{int(domain)}{namespace.replace('/', '%')}-{role}.lock"


def _read_holder(fd: int) -> dict[str, Any]:
    try:
        text = os.pread(fd, 4096, 0).decode("utf-8", "replace")
        doc = json.loads(text) if text.strip() else {}
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


class DomainClaim:
    """The lock files a run holds (see the module docstring); :meth:`release` (or the end of a
    ``with`` block, or the process) frees them."""

    def __init__(self, domain: int, namespace: str, roles: tuple[str, ...], held: list[tuple[Path, int]],
                 stale: list[dict[str, Any]]) -> None:
        self.domain, self.namespace, self.roles = domain, namespace, roles
        self._held = held
        self.stale = stale
        """The records of runs that held these claims and ended without freeing them (killed): taken over."""

    @property
    def paths(self) -> list[Path]:
        return [p for p, _ in self._held]

    def environ(self, environ: Mapping[str, str]) -> dict[str, str]:
        """``environ`` with this claim's domain as ``ROS_DOMAIN_ID``."""
        return {**environ, "ROS_DOMAIN_ID": str(self.domain)}

    def stale_lines(self) -> list[str]:
        """One line per stale claim taken over."""
        return [f"took over the claim of ROS domain {self.domain}, namespace {self.namespace} from "
                f"{holder_text(h)}, which ended without freeing it" for h in self.stale]

    def release(self) -> None:
        """Free the claims (the records emptied first: a free claim names no run)."""
        held, self._held = self._held, []
        for _, fd in held:
            try:
                os.ftruncate(fd, 0)
            except OSError:
                pass
            os.close(fd)  # closing the last descriptor drops the lock

    def __enter__(self) -> DomainClaim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _holder_of(path: Path) -> dict[str, Any]:
    """The record of the run that holds ``path`` (waits up to ``HOLDER_READ_S`` for it to be written)."""
    end = time.monotonic() + HOLDER_READ_S
    while True:
        try:
            fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
        except OSError:
            return {}
        try:
            doc = _read_holder(fd)
        finally:
            os.close(fd)
        if doc.get("pid") or time.monotonic() >= end:
            return doc
        time.sleep(0.02)


def claim_domain(domain: int, namespace: str, roles: Iterable[str], *, out: Path | str | None = None,
                 prog: str = "legfoot", directory: Path | None = None) -> DomainClaim:
    """Claim ``roles`` in ``namespace`` on ROS ``domain`` for this process (``out`` and ``prog`` name
    the run in its record), all or none: :class:`RunClaimedError` naming the run that holds one of
    them. ``directory``: where the lock files are (default :func:`claim_dir`)."""
    directory = claim_dir() if directory is None else directory
    roles = tuple(roles)
    record = json.dumps({"pid": os.getpid(), "out": None if out is None else str(Path(out).absolute()),
                         "prog": prog, "domain": int(domain), "namespace": namespace, "roles": list(roles),
                         "since": round(time.time(), 3)}).encode()
    held: list[tuple[Path, int]] = []
    stale: list[dict[str, Any]] = []
    try:
        for role in roles:
            path = claim_path(directory, domain, namespace, role)
            fd = lock_exclusive(path)
            if fd is None:
                raise RunClaimedError(domain, namespace, role, _holder_of(path))
            held.append((path, fd))
            before = _read_holder(fd)
            if before.get("pid") and before.get("pid") != os.getpid() and before not in stale:
                stale.append(before)
            os.ftruncate(fd, 0)
            os.pwrite(fd, record, 0)
    except BaseException:
        DomainClaim(domain, namespace, roles, held, []).release()
        raise
    return DomainClaim(domain, namespace, roles, held, stale)
