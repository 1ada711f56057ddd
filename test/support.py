"""What the tests share that is not a fixture: where the shared gait data is, and a ROS domain id
for each graph a test starts.

The shared trials (``../shared/data`` beside the checkout, or ``LEGFOOT_SHARED_DATA``) are read
from there, never copied in; a test that needs one is skipped, saying which, when it is absent.
"""

from __future__ import annotations

import importlib
import itertools
import os
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
"""The checkout (the folder of setup.py)."""

DATA = Path(os.environ.get("LEGFOOT_SHARED_DATA") or ROOT.parent / "shared" / "data")
"""The shared walking trials of other labs (``../shared/data/README.md``)."""

CHIBA = DATA / "chiba_msfoot"
CHIBA03 = CHIBA / "walkNorm_NP1023a03.c3d"
CHIBA04 = CHIBA / "walkNorm_NP1023a04.c3d"
CHIBA16 = CHIBA / "walkNorm_NP1001a16.c3d"
REHAZENTER = DATA / "rehazenter_2014001"
OPENSIM = DATA / "opensim_gait2354"


def needs(*paths: Path) -> pytest.MarkDecorator:
    """Skip unless every one of ``paths`` exists (naming the first missing one)."""
    missing = [p for p in paths if not p.exists()]
    return pytest.mark.skipif(bool(missing), reason=f"shared data not found: {missing[0] if missing else ''}")


class LazyModule:
    """A library imported at its first attribute, not at the test file's import: pytest-xdist
    collects every test file on every worker, and a reference library such as scipy.signal
    (1.3 s) or rerun (0.6 s) is then imported only by the worker that runs the tests using it."""

    def __init__(self, name: str) -> None:
        self._name = name

    def __getattr__(self, attr: str) -> object:
        if attr.startswith("_"):  # pytest's collection probes every module attribute (__test__, fixture marks)
            raise AttributeError(attr)
        module: ModuleType = importlib.import_module(self._name)
        return getattr(module, attr)


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, not yet reaped, is gone)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] not in ("Z", "X")
    except OSError:
        return False


def _domain_ids() -> range:
    """1-101, or the range ``LEGFOOT_TEST_DOMAINS`` gives ("21-40"), so that test runs started
    side by side (one per worktree, one per pytest-xdist worker) keep to ids of their own."""
    text = os.environ.get("LEGFOOT_TEST_DOMAINS", "")
    if not text:
        return range(1, 102)
    low, _, high = text.partition("-")
    ids = range(int(low), int(high or low) + 1)
    if not ids or ids.start < 1 or ids.stop > 102:
        raise ValueError(f"LEGFOOT_TEST_DOMAINS: expected a range within 1-101 such as 21-40, got {text!r}")
    return ids


def _this_worker(ids: range) -> range:
    """The share of ``ids`` of this pytest-xdist worker (``gw0``, ``gw1``, ...): workers never
    share a domain; the whole range without xdist."""
    worker, count = os.environ.get("PYTEST_XDIST_WORKER", ""), int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if not worker.startswith("gw") or count <= 1:
        return ids
    k = int(worker[2:])
    share = ids[k * len(ids) // count:(k + 1) * len(ids) // count]
    return share or ids


DOMAIN_IDS = _this_worker(_domain_ids())
"""ROS domain ids the tests use: 1-101 (0 is the default a user's own graph is on; above 101 Fast
DDS' ports can meet Linux's ephemeral ports, ROS 2's "Choosing a domain ID"), split between
pytest-xdist workers."""

_next = itertools.count()


def ros_domain() -> int:
    """A domain id in :data:`DOMAIN_IDS` for the next graph of this test process: consecutive
    calls differ (len(DOMAIN_IDS) of them before one repeats), and two test processes started
    together most likely start apart (the offset from the pid)."""
    return DOMAIN_IDS[(os.getpid() * 37 + next(_next)) % len(DOMAIN_IDS)]


def local_ros_env(**extra: str) -> dict[str, str]:
    """``os.environ`` for a process of a test's graph: discovery on this machine only, a domain of
    its own (:func:`ros_domain`), unbuffered output."""
    return {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": str(ros_domain()),
            "PYTHONUNBUFFERED": "1", **extra}


def qtm_reply(conn, ptype: int, text: str) -> None:
    """Send a QTM RT packet of ``ptype`` (1 command, 2 XML, ...) holding ``text``, as a fake QTM
    server of a test does."""
    import struct

    body = text.encode() + b"\0"
    conn.sendall(struct.pack("<II", 8 + len(body), ptype) + body)


def qtm_commands(buf: bytes, xml: str, conn) -> tuple[list[str], bytes]:
    """The whole command packets at the start of ``buf`` that a fake QTM server received: the
    handshake's Version and GetParameters answered as QTM does (``xml``: the parameters), the
    other commands returned (lower case) for the test's server to answer; and what is left of
    ``buf`` (a packet not yet whole)."""
    import struct

    others: list[str] = []
    while len(buf) >= 8:
        size, _ = struct.unpack("<II", buf[:8])
        if len(buf) < size:
            break
        cmd, buf = buf[8:size].rstrip(b"\0").decode().lower(), buf[size:]
        if cmd.startswith("version"):
            qtm_reply(conn, 1, "Version set to 1.25")
        elif cmd.startswith("getparameters"):
            qtm_reply(conn, 2, xml)
        else:
            others.append(cmd)
    return others, buf


def mcap_counts(recording) -> dict[str, int]:
    """Messages per topic of a recording's one MCAP file, read with the plain ``mcap`` reader (no
    rosbags, no project code)."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    (path,) = recording.glob("*.mcap")
    with open(path, "rb") as f:
        for _, channel, _ in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts
