"""A lab of several hosts on one Linux machine: network namespaces joined by veth pairs.

Test code, not part of the package: for the multi-host test (``test_multihost.py``) and
benchmark (``benchmarks/bench_multihost.py``) of the node graph (``legfoot replay/live --nodes``):
each "host" is a network namespace with its own loopback and one private IPv4 address on
10.213.X.0/24; the first namespace holds a bridge that the others' veth pairs join (one
Ethernet segment, as a lab switch). With ``multicast`` the links carry multicast and each
namespace has a route for 224.0.0.0/4 (DDS's SPDP discovery); without, the links refuse it
(``ip link set ... multicast off``, no route), as a network without multicast: discovery then
needs a discovery server. Nothing leaves the namespaces (no link to the machine's own
interfaces). Needs root (CAP_NET_ADMIN) and ``ip`` (iproute2).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from legfoot_ros.core.errors import LegfootError


class NetnsUnavailableError(LegfootError):
    """Network namespaces cannot be made here (says why: not root, no ``ip``, refused)."""


def _ip(*args: str) -> str:
    r = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)
    if r.returncode != 0:
        raise NetnsUnavailableError(f"ip {' '.join(args)}: {(r.stderr or r.stdout).strip()}")
    return r.stdout


def unavailable_reason() -> str | None:
    """Why namespaces cannot be made here (None: they can)."""
    if shutil.which("ip") is None:
        return "no 'ip' command (iproute2)"
    if os.geteuid() != 0:
        return "not root: creating network namespaces needs CAP_NET_ADMIN"
    return None


@dataclass
class NetnsLab:
    """Namespaces ``<prefix>-<host>`` for ``hosts``; ``address[host]`` is each one's IPv4
    address. Use as a context manager (or call :meth:`close`): the namespaces, the processes
    started in them and their links are removed, always."""

    hosts: Sequence[str] = ("processing", "capture", "controller")
    """The first is the hub (the bridge)."""
    multicast: bool = True
    prefix: str = field(default_factory=lambda: f"lf{os.getpid()}")
    subnet: int = field(default_factory=lambda: 1 + os.getpid() % 250)
    address: dict[str, str] = field(default_factory=dict)
    procs: list[subprocess.Popen] = field(default_factory=list)
    _made: list[str] = field(default_factory=list)

    def ns(self, host: str) -> str:
        return f"{self.prefix}-{host}"

    def __enter__(self) -> NetnsLab:
        why = unavailable_reason()
        if why:
            raise NetnsUnavailableError(why)
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _build(self) -> None:
        hub = self.hosts[0]
        for host in self.hosts:
            _ip("netns", "add", self.ns(host))
            self._made.append(self.ns(host))
            _ip("-n", self.ns(host), "link", "set", "lo", "up")
        h = self.ns(hub)
        _ip("-n", h, "link", "add", "br0", "type", "bridge", "mcast_snooping", "0")
        for k, host in enumerate(self.hosts, start=1):
            self.address[host] = f"10.213.{self.subnet}.{k}"
            if host == hub:
                dev = "br0"
            else:  # one veth pair per host: eth0 there, a bridge port in the hub
                dev = "eth0"
                port = f"to{k}"
                _ip("-n", self.ns(host), "link", "add", "eth0", "type", "veth", "peer", "name", port, "netns", h)
                _ip("-n", h, "link", "set", port, "master", "br0")
                _ip("-n", h, "link", "set", port, "multicast", "on" if self.multicast else "off")
                _ip("-n", h, "link", "set", port, "up")
            n = self.ns(host)
            _ip("-n", n, "addr", "add", f"{self.address[host]}/24", "dev", dev)
            _ip("-n", n, "link", "set", dev, "multicast", "on" if self.multicast else "off")
            _ip("-n", n, "link", "set", dev, "up")
            if self.multicast:
                _ip("-n", n, "route", "add", "224.0.0.0/4", "dev", dev)

    def device(self, host: str) -> str:
        return "br0" if host == self.hosts[0] else "eth0"

    def tx_bytes(self, host: str) -> int:
        """Bytes the host has sent on its lab link."""
        out = subprocess.run(["ip", "netns", "exec", self.ns(host), "cat",
                              f"/sys/class/net/{self.device(host)}/statistics/tx_bytes"],
                             capture_output=True, text=True, timeout=10).stdout
        return int(out.strip() or 0)

    def popen(self, host: str, args: Sequence[str], env: Mapping[str, str], log) -> subprocess.Popen:
        """Start ``args`` in ``host``'s namespace (its own session: stopped as a group)."""
        p = subprocess.Popen(["ip", "netns", "exec", self.ns(host), *args], env=dict(env), stdout=log,
                             stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append(p)
        return p

    @staticmethod
    def interrupt(p: subprocess.Popen, timeout_s: float = 30.0) -> int | None:
        """SIGINT the process group of ``p``; SIGKILL after ``timeout_s``; its exit status."""
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGINT)
                return p.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGUSR1)  # a Python program that registered faulthandler: its stacks in its log
                time.sleep(0.5)
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
            except ProcessLookupError:
                pass
        return p.returncode

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                self.interrupt(p, timeout_s=10.0)
        for n in reversed(self._made):
            # anything still running in the namespace was started here: end it by pid
            pids = subprocess.run(["ip", "netns", "pids", n], capture_output=True, text=True).stdout.split()
            for pid in pids:
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except (ProcessLookupError, ValueError):
                    pass
            if pids:
                time.sleep(0.2)
            subprocess.run(["ip", "netns", "del", n], capture_output=True)
        self._made.clear()


LAUNCH = "import sys; from legfoot_ros.cli import main; sys.exit(main(sys.argv[1:]))"


EMULATE = """
import sys, time
from legfoot_ros.qtm.emulator import QtmEmulator
from legfoot_ros.files.trials import read_trial
emu = QtmEmulator(read_trial(sys.argv[1]), host="127.0.0.1", port=int(sys.argv[2]), rate_scale=float(sys.argv[3]))
emu.start()
print("listening", flush=True)
while emu.stats["frames_sent"] == 0:
    time.sleep(0.02)
while emu.running:
    time.sleep(0.02)
print(f"sent {emu.stats['frames_sent']}", flush=True)
import faulthandler, signal
faulthandler.register(signal.SIGUSR1)  # NetnsLab.interrupt's stack dump before a SIGKILL
try:
    while True:
        time.sleep(0.5)
except KeyboardInterrupt:
    emu.stop()
"""
"""The QTM emulator for the capture host of :func:`split_replay` (``kind='live'``): serves the
trial once on 127.0.0.1 (the qtm source is on the same host), prints ``sent N`` when done."""
QTM_PORT = 22223


def split_replay(lab: NetnsLab, work, *, walk, markers: str, subject, discovery: str, rate: float = 4.0,
                 python: str | None = None, env: Mapping[str, str] | None = None,
                 timeout_s: float = 90.0, kind: str = "replay", plates: int = 2) -> dict:
    """``legfoot replay`` of ``walk`` across the lab's hosts: the source (``--nodes source``) on ``capture``, filter, dynamics and recorder on
    ``processing`` (the hub), the example controller and a probe (``nodes._probe``) on
    ``controller``. ``discovery``: 'multicast' (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``) or
    'server' (``legfoot discovery-server`` on the processing host, ``ROS_DISCOVERY_SERVER`` on
    all). ``kind`` 'live': ``legfoot live --plates PLATES`` on both hosts instead, the capture
    host's source reading the QTM emulator there (``EMULATE``, at ``rate`` x real time); once
    it has sent every frame the capture host's launcher is stopped with SIGINT, as a user
    would. DDS over UDPv4 only (``FASTDDS_BUILTIN_TRANSPORTS``: no shared memory between the
    namespaces, which share /dev/shm). Returns the paths, exit statuses and the bytes each host
    sent on its link."""
    import sys
    from pathlib import Path

    python = python or sys.executable
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    base = dict(os.environ if env is None else env)
    for k in ("ROS_DISCOVERY_SERVER", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"):
        base.pop(k, None)
    base.update(ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", ROS_DOMAIN_ID=str(base.get("LEGFOOT_LAB_DOMAIN", 42)),
                FASTDDS_BUILTIN_TRANSPORTS="UDPv4")
    logs = {h: open(work / f"{h}.log", "w") for h in ("capture", "processing", "controller", "server")}
    try:
        if discovery == "server":
            server = lab.popen("processing", [python, "-c", LAUNCH, "discovery-server", "--address",
                                              lab.address["processing"], "--port", "11811"], base, logs["server"])
            base["ROS_DISCOVERY_SERVER"] = f"{lab.address['processing']}:11811"
            time.sleep(1.0)
            if server.poll() is not None:
                raise LegfootError(f"the discovery server ended (exit {server.returncode}); see {work / 'server.log'}")
        elif discovery != "multicast":
            raise ValueError(f"discovery: expected 'multicast' or 'server', got {discovery!r}")
        sent0 = {h: lab.tx_bytes(h) for h in lab.hosts}
        probe_out = work / "probe.npz"
        controller = lab.popen("controller", [python, "-m", "legfoot_ros.nodes.orthosis_controller"], base,
                               logs["controller"])
        probe = lab.popen("controller", [python, "-m", "legfoot_ros.nodes._probe", str(probe_out), str(timeout_s)],
                          base, logs["controller"])
        if kind == "replay":
            common = ["replay", str(walk), "--markers", markers, "--rate", str(rate), "--no-rrd", "--filter-in", "node",
                      "--late-ms", "60000"]
            source_args: list[str] = []
        elif kind == "live":
            emu_log = work / "emulator.log"
            logs["emulator"] = open(emu_log, "w")
            emu = lab.popen("capture", [python, "-c", EMULATE, str(walk), str(QTM_PORT), str(rate)], base,
                            logs["emulator"])
            common = ["live", "--markers", markers, "--plates", str(plates), "--no-rrd", "--filter-in", "node",
                      "--late-ms", "60000"]
            source_args = ["--qtm", f"127.0.0.1:{QTM_PORT}"]
        else:
            raise ValueError(f"kind: expected 'replay' or 'live', got {kind!r}")
        proc = lab.popen("processing", [python, "-c", LAUNCH, *common, "--subject", str(subject),
                                        "--out", str(work / "processing"), "--nodes", "filter,dynamics,recorder"],
                         base, logs["processing"])
        cap = lab.popen("capture", [python, "-c", LAUNCH, *common, *source_args, "--out", str(work / "capture"),
                                    "--nodes", "source"], base, logs["capture"])
        end = time.monotonic() + timeout_s
        if kind == "live":  # the emulator has served the trial: stop the capture host as a user would
            while time.monotonic() < end and "sent" not in emu_log.read_text() and cap.poll() is None:
                time.sleep(0.1)
            time.sleep(0.5)
            lab.interrupt(cap)
            lab.interrupt(emu)
        while time.monotonic() < end and (cap.poll() is None or proc.poll() is None or probe.poll() is None):
            time.sleep(0.1)
        status = {"capture": cap.poll(), "processing": proc.poll(), "probe": probe.poll()}
        status["controller"] = lab.interrupt(controller)
        sent = {h: lab.tx_bytes(h) - sent0[h] for h in lab.hosts}
        if discovery == "server":
            status["server"] = lab.interrupt(server)
    finally:
        for f in logs.values():
            f.close()
    return {"work": work, "status": status, "tx_bytes": sent, "probe": probe_out,
            "capture": work / "capture", "processing": work / "processing"}
