"""The graph runner: one owner of a graph run's node processes, for ``legfoot replay``,
``legfoot live`` (and ``legfoot demo``, a replay) and the tests.

:class:`GraphRunner` starts node processes from ``graph.NodeSpec`` (each in a session of its own
and owned by this process: ``nodes._parent``), writes their pids to ``logs/pids.json``, restarts a
stage that dies (``NodeSpec.respawn``, at most ``MAX_RESTARTS`` times, each restart recorded) and
stops them in order (the source, then the recorder, then the rest). :func:`run_graph` is the one
run sequence: refuse to start beside another run's nodes (:func:`check_no_other_run`), start the
stages, wait until each says on its ready topic that it is ready (``nodes._watch.GraphWatch``),
start the source, run until the source has played (replay), until a stop signal or the duration
(live) or until the dynamics node says done (the source on another host), stop the source first
so the stages publish the frames their lag holds, then stop the graph. :class:`RunConfig` holds
what differs between the commands, as data. Afterwards :func:`collect_nodes` reads the nodes'
summaries and the timing marks (:func:`timing_summary`), :func:`judge` applies the loss and
lateness rules (``losses``) and :func:`report`/:func:`loss_status` give the console lines and the
exit status both commands share.

SIGINT, SIGTERM and SIGHUP stop a run as its end does (:class:`StopSignals`). No rclpy here: the
watch is made by the caller (``nodes._watch`` imports rclpy).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from legfoot_ros.core.errors import LegfootError

__all__ = ["NODE_ROLES", "STOP_SIGNALS", "AnotherRunError", "GraphRunner", "RunConfig", "RunInterrupted",
           "StopSignals", "check_no_other_run", "collect_nodes", "judge", "loss_status", "node_env",
           "node_summaries", "report", "run_graph", "source_plates_check", "timing_summary"]

NODE_ROLES = ("source", "filter", "dynamics", "recorder")
"""The roles of a whole graph (``--nodes`` chooses from them), in the order they are named in messages."""

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""What stops a graph run as at its end (nodes stopped, recorder first; summary written): Ctrl-C,
a kill, a closed terminal or dropped SSH session."""

RECORDER_NICENESS = 10
"""The recorder runs at a lower CPU priority: it is not on the latency path (its queues absorb
a delay), the filter and dynamics nodes are."""

RESTARTED_RECORDER_WAIT_S = 3.0
"""A restarted recorder waits at most this long at the end for announced messages (s): most of
them went into the segment before it (the launcher counts what the segments lack)."""

STOP_TIMEOUT_S = 30.0
"""How long a node may take to end after SIGINT before it gets SIGKILL, s."""


class RunInterrupted(BaseException):
    """A stop signal came before the run's end (raised at the launcher's next spin; a
    BaseException so that no ``except Exception`` on the way swallows it)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


class AnotherRunError(LegfootError):
    """Nodes of another run are alive on this run's ROS domain and namespace."""


class StopSignals:
    """The launcher's handlers of ``STOP_SIGNALS`` while a graph runs (main thread only): the
    first signal is kept in ``signum`` (later ones change nothing), :meth:`check` raises
    :class:`RunInterrupted` once one came. After SIGHUP a terminal stdout/stderr is pointed at
    /dev/null: the launcher's last lines must not fail on a closed terminal."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict = {}

    def __enter__(self) -> StopSignals:
        import threading
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)

    def _on_signal(self, signum: int, _frame) -> None:
        if self.signum is None:
            self.signum = signum
        if signum == signal.SIGHUP:
            _detach_terminal()

    @property
    def name(self) -> str | None:
        """The signal's name (``SIGINT``), None when none came."""
        return None if self.signum is None else signal.Signals(self.signum).name

    def check(self) -> None:
        if self.signum is not None:
            raise RunInterrupted(self.signum)


def _detach_terminal() -> None:
    for fd in (1, 2):
        try:
            if os.isatty(fd):
                os.dup2(os.open(os.devnull, os.O_WRONLY), fd)
        except OSError:
            pass


def check_no_other_run(watch, roles: tuple[str, ...], env: Mapping[str, str],
                       pids: Mapping[str, int] | None = None) -> None:
    """Refuse (:class:`AnotherRunError`) when legfoot nodes of ``roles`` that this run did not
    start are alive on its domain and namespace: before the nodes start, those the graph API
    shows (``GraphWatch.other_nodes``); with ``pids`` (role -> pid started here, once they are
    ready), the roles another process said it is ready in (what a slower discovery shows
    only then)."""
    from legfoot_ros.wire import NODE_NAMES

    if pids is None:
        wanted = {"dynamics" if r.startswith("dynamics") else r for r in roles}  # dynamics_<side>: legfoot_dynamics
        names = {name for module, name in NODE_NAMES.items()
                 if ("source" if module.endswith("source") else module) in wanted}
        found = watch.other_nodes(names)
    else:
        found = [f"the {role} node" for role in watch.foreign_ready(pids)]
    if found:
        domain = env.get("ROS_DOMAIN_ID", "0")
        raise AnotherRunError(f"nodes of another run are alive on ROS domain {domain}, namespace {watch.namespace}: "
                              f"{', '.join(found)}; stop that run (its DIR/logs/pids.json has their pids), or run this "
                              f"one on another domain (ROS_DOMAIN_ID=<0-232>) or --namespace")


def source_plates_check(read: int, known: int, prog: str, warnings: list[str] | None = None):
    """A ``GraphWatch.on_ready`` callback: warn (once per count) when the source says it
    publishes more force plates than the graph reads and than were known when it started
    (e.g. QTM set up with more plates since)."""
    said: set[int] = set()

    def check(doc: dict) -> None:
        n = doc.get("plates")
        if doc.get("role") != "source" or not isinstance(n, int) or n <= max(read, known) or n in said:
            return
        said.add(n)
        left = f"plate {n} gives" if n == read + 1 else f"plates {read + 1}..{n} give"
        text = (f"the source publishes {n} force plates ({doc.get('plates_from', 'its input')}) but the graph "
                f"reads {read}: {left} no kinetics")
        print(f"{prog}: warning: {text}", file=sys.stderr, flush=True)
        if warnings is not None:
            warnings.append(text)
    return check


DOMAIN_CHOICES = 200
"""A whole graph whose ``ROS_DOMAIN_ID`` is not set runs on the first domain from ``pid % 200`` on
(0-199, wrapping) that no other run of this machine has claimed (:func:`claim_run`)."""


def claim_run(environ: Mapping[str, str], partial: bool, namespace: str, roles: Iterable[str], out: Path | None,
              prog: str, directory: Path | None = None):
    """The run's claim of its ROS domain and ``namespace`` for ``roles`` (``run.claim``), taken
    before the launcher joins the domain or starts a node: the domain ``ROS_DOMAIN_ID`` says (a
    partial graph, ``--nodes``: ROS's default 0 unless set), refused at once
    (``claim.RunClaimedError``, exit 2) when another run of this machine holds it; a whole graph
    without ``ROS_DOMAIN_ID`` takes the first free one from :func:`node_env`'s default on. Its
    ``environ(...)`` gives the environment with that domain. Hold it until the nodes are stopped
    (a ``with`` block)."""
    from legfoot_ros.run.claim import RunClaimedError, claim_domain

    given = (environ.get("ROS_DOMAIN_ID") or "").strip()
    if given or partial:
        try:
            domain = int(given or 0)
        except ValueError:
            raise LegfootError(f"ROS_DOMAIN_ID: expected a whole number 0-232, got {given!r}") from None
        return claim_domain(domain, namespace, roles, out=out, prog=prog, directory=directory)
    first = os.getpid() % DOMAIN_CHOICES
    refused: RunClaimedError | None = None
    for k in range(DOMAIN_CHOICES):
        try:
            return claim_domain((first + k) % DOMAIN_CHOICES, namespace, roles, out=out, prog=prog,
                                directory=directory)
        except RunClaimedError as exc:
            refused = refused or exc
    assert refused is not None
    raise refused


LOCALHOST_ANNOUNCEMENT_S = 0.5
"""The participants' announcement period on this machine only (Fast DDS's default: 3 s), s."""

LOCALHOST_PROFILE = f"""<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="legfoot_localhost" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <leaseAnnouncement><sec>0</sec><nanosec>{int(LOCALHOST_ANNOUNCEMENT_S * 1e9)}</nanosec></leaseAnnouncement>
    </discovery_config></builtin></rtps>
  </participant>
</profiles>
"""
"""The Fast DDS profile of a run on this machine only: under ``LOCALHOST`` (unicast discovery
to 127.0.0.1) a new participant is, in about 4 starts of 10, heard only at the others' next
periodic announcement, 1.5-1.7 s later with the default 3 s period (docs/network.md); every
0.5 s it is heard within 0.5 s."""

PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
"""Where Fast DDS reads a user's profiles from; one that is set is left as it is."""


def localhost_profile() -> Path | None:
    """:data:`LOCALHOST_PROFILE` in a file of the temporary directory (one per user and
    content, written once, atomically); its path, or None where it cannot be written (Fast
    DDS's defaults then: discovery as before, slower at times, nothing else changes)."""
    import hashlib
    import tempfile

    from legfoot_ros.files.atomic import write_text_atomic

    digest = hashlib.sha256(LOCALHOST_PROFILE.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f"legfoot_fastdds_localhost_{os.getuid()}_{digest}.xml"
    try:
        if not path.is_file() or path.read_text(encoding="utf-8") != LOCALHOST_PROFILE:
            write_text_atomic(path, LOCALHOST_PROFILE)
    except OSError:
        return None
    return path


def node_env(environ: Mapping[str, str], partial: bool) -> dict[str, str]:
    """The nodes' environment: this machine only (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)
    unless the range is set, or ``ROS_DISCOVERY_SERVER`` names a discovery server (then SUBNET:
    the server may be another host); on this machine only, Fast DDS's participants announce
    themselves every :data:`LOCALHOST_ANNOUNCEMENT_S` (:data:`LOCALHOST_PROFILE`) unless the
    user gives Fast DDS a profile file. A whole graph gets a domain of its own from the pid
    unless ``ROS_DOMAIN_ID`` is set (:func:`claim_run` sets the one it claimed); a partial one (``--nodes``) must share the other hosts'
    domain, so it keeps ROS's default (0) unless set."""
    env = dict(environ)
    if env.get("ROS_DISCOVERY_SERVER"):
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if env["ROS_AUTOMATIC_DISCOVERY_RANGE"].upper() == "LOCALHOST" and not any(env.get(k) for k in PROFILE_VARIABLES):
        profile = localhost_profile()
        if profile is not None:
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    if not partial:
        env.setdefault("ROS_DOMAIN_ID", str(os.getpid() % DOMAIN_CHOICES))
    return env


def run_env(environ: Mapping[str, str], partial: bool) -> dict[str, str]:
    """The environment of a run's node processes: :func:`node_env`, and Fast DDS sending from
    the publishing thread instead of handing the sample to its async writer thread (measured
    0.3-0.5 ms less per hop on loopback)."""
    env = node_env(environ, partial)
    env.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")
    return env


NODE_SUMMARIES = ("source_summary.json", "dynamics_summary.json", "filter_summary.json", "recorder_summary.json")


def clean_logs(out: Path) -> Path:
    """DIR/logs/ (made if missing) without the summaries and timing marks of an earlier run in
    ``out``; returns it."""
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    for stale in NODE_SUMMARIES:
        (out / stale).unlink(missing_ok=True)
    for old in logs.glob("*_timing*.npy"):
        old.unlink()
    return logs


def _param(value: object) -> str:
    """A parameter value for ``-p name:=value`` (lists as JSON: YAML flow sequences; booleans
    as true/false)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps([str(v) for v in value]) if isinstance(value, (list, tuple)) else str(value)


def _spawn(argv: list[str], env: Mapping[str, str], log: Path, append: bool = False, nice: int = 0,
           node: bool = False) -> subprocess.Popen:
    """One process, in a session of its own (a Ctrl-C at the terminal reaches the launcher only,
    which stops the nodes in order) and owned by this process: it gets SIGINT when this process
    ends, however it ends (``nodes._parent``); stdout and stderr to ``log``. A ``node`` starts with
    its stop signals blocked until its main takes them (``_parent.take_stop_signals``: a signal
    during its imports is handled, not a KeyboardInterrupt traceback)."""
    from legfoot_ros.nodes._parent import LAUNCHER_PID_ENV, node_preexec

    with open(log, "a" if append else "w") as out:
        return subprocess.Popen(argv, env={**env, LAUNCHER_PID_ENV: str(os.getpid())}, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True,
                                preexec_fn=node_preexec(nice, block=node))


def _start(module: str, params: Mapping[str, object], env: Mapping[str, str], log: Path, append: bool = False,
           nice: int = 0, namespace: str | None = None) -> subprocess.Popen:
    """One node process (``legfoot_ros.nodes.<module>`` with ROS parameters ``params``, in
    ``namespace``), started as :func:`_spawn` starts a process."""
    argv = [sys.executable, "-m", f"legfoot_ros.nodes.{module}", "--ros-args"]
    if namespace is not None:
        argv += ["-r", f"__ns:={namespace}"]
    for k, v in params.items():
        argv += ["-p", f"{k}:={_param(v)}"]
    return _spawn(argv, env, log, append, nice, node=True)


@dataclass(frozen=True)
class _Node:
    module: str
    parameters: Mapping[str, object]
    namespace: str | None
    respawn: bool


class GraphRunner:
    """The node processes of one graph: started from their specs (owned by this process and
    the thread that starts them, :func:`_start`; each logs to ``logs/<name>.log``), watched (a
    node whose spec says ``respawn`` that dies while the graph runs is restarted, as launch's
    ``respawn``; each restart is recorded in ``restarts``) and stopped with SIGINT in order
    (:meth:`stop_all`). Their pids are in ``logs/pids.json``. Every node but the recorder gets a
    ``timing_path`` parameter, ``logs/<name>_timing[.<restart>].npy`` (``nodes._timing``)."""

    MAX_RESTARTS = 3

    def __init__(self, specs: Iterable[Any] | Mapping[str, tuple], env: Mapping[str, str], logs: Path,
                 namespace: str | None = None, prog: str = "legfoot replay", timing: bool = True) -> None:
        """``specs``: ``graph.NodeSpec`` (their namespaces and respawn flags), or name ->
        (module, parameters[, namespace]) (not respawned); ``namespace``: the default of the
        latter (None: the node's own); ``prog``: the console lines' prefix; ``timing`` False:
        no ``timing_path`` parameters."""
        if isinstance(specs, Mapping):
            self.specs = {name: _Node(s[0], s[1], s[2] if len(s) > 2 else namespace, False) for name, s in specs.items()}
        else:
            self.specs = {s.name: _Node(s.module, s.parameters, s.namespace, s.respawn) for s in specs}
        self.env, self.logs, self.namespace, self.prog, self.timing = dict(env), logs, namespace, prog, timing
        self.procs: dict[str, subprocess.Popen] = {}
        self.pids: dict[str, int] = {}
        self.restarts: list[dict] = []
        self.unresponsive: list[dict] = []
        """The nodes killed because their heartbeat stopped (:meth:`kill_unresponsive`), in order."""
        self.watch = None
        """The run's ``nodes._watch.GraphWatch`` (``run_graph`` sets it): its heartbeats are watched."""
        self._t0 = time.monotonic()

    @property
    def respawned(self) -> tuple[str, ...]:
        """The names of the nodes restarted when they die (the stages)."""
        return tuple(n for n, s in self.specs.items() if s.respawn)

    def _params(self, name: str, incarnation: int) -> dict:
        params = dict(self.specs[name].parameters)
        if incarnation > 0 and self.specs[name].module == "recorder":
            # a segment of its own beside the bag its predecessor left unfinished; what the source
            # announced went partly into that one: the wait for it is the quiet drain's
            params.update(segment=incarnation, announced_wait_s=RESTARTED_RECORDER_WAIT_S)
        if self.timing and self.specs[name].module != "recorder":
            suffix = "" if incarnation == 0 else f".{incarnation}"
            params["timing_path"] = self.logs / f"{name}_timing{suffix}.npy"
        return params

    def start(self, name: str, incarnation: int = 0) -> subprocess.Popen:
        """Start the node ``name`` (``incarnation`` > 0: a restart, its log appended)."""
        spec = self.specs[name]
        env = self.env
        if self.watch is not None:  # a source waits for it before its stream (nodes._ready)
            from legfoot_ros.nodes._parent import LAUNCHER_WATCH_ENV
            env = {**env, LAUNCHER_WATCH_ENV: self.watch.node.get_name()}
        self.procs[name] = _start(spec.module, self._params(name, incarnation), env, self.logs / f"{name}.log",
                                  append=incarnation > 0, nice=RECORDER_NICENESS if spec.module == "recorder" else 0,
                                  namespace=spec.namespace)
        self.pids[name] = self.procs[name].pid
        self.write_pids()
        return self.procs[name]

    def add(self, name: str, module: str, parameters: Mapping[str, object], namespace: str | None = None,
            respawn: bool = False) -> None:
        """One more node, ``name``, to start (``namespace`` None: the runner's default)."""
        self.specs[name] = _Node(module, dict(parameters), namespace or self.namespace, respawn)

    def spawn(self, name: str, argv: list[str]) -> subprocess.Popen:
        """A process that is not a node (``argv``), owned, logged and stopped as the nodes are."""
        self.procs[name] = _spawn(argv, self.env, self.logs / f"{name}.log")
        self.pids[name] = self.procs[name].pid
        self.write_pids()
        return self.procs[name]

    def start_all(self, names: Iterable[str] | None = None) -> None:
        for name in self.specs if names is None else names:
            self.start(name)

    def write_pids(self) -> None:
        (self.logs / "pids.json").write_text(json.dumps(self.pids))

    def kill_unresponsive(self, timeout_s: float | None = None) -> list[str]:
        """Kill (SIGKILL) the node process of this graph that has stopped responding: alive, but
        :attr:`watch` has not heard its heartbeat (its ready document, ``wire.HEARTBEAT_PERIOD_S``)
        for ``timeout_s`` (default ``nodes._watch.HEARTBEAT_TIMEOUT_S``) while it listened, e.g. a
        node stopped by SIGSTOP or hung. One at a time, the one silent longest: the nodes it holds
        up (a source whose reliable reader stopped acknowledging stalls too) get a new
        ``timeout_s`` from then on (``GraphWatch.listen_anew``). It is recorded in
        :attr:`unresponsive` and said in one line; it is then dead as any dead node is
        (:meth:`respawn_dead` restarts a stage). Returns the names killed. Processes that are not
        nodes (:meth:`spawn`) have no heartbeat: not watched."""
        if self.watch is None:
            return []
        from legfoot_ros.nodes._watch import HEARTBEAT_TIMEOUT_S
        limit = HEARTBEAT_TIMEOUT_S if timeout_s is None else timeout_s
        silent = {name: self.watch.silent_for(p.pid) for name, p in self.procs.items()
                  if name in self.specs and p.poll() is None}
        over = {name: s for name, s in silent.items() if s is not None and s > limit}
        if not over:
            return []
        name = max(over, key=lambda n: over[n])
        p = self.procs[name]
        print(f"{self.prog}: the {name.replace('_', ' ')} node stopped responding (no heartbeat on its ready "
              f"topic for {over[name]:.1f} s, the limit is {limit:g} s); killing it (pid {p.pid})",
              file=sys.stderr, flush=True)
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        try:
            p.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass
        self.unresponsive.append({"node": name, "pid": p.pid, "silent_s": round(over[name], 3),
                                  "at_s": round(time.monotonic() - self._t0, 3)})
        self.watch.listen_anew()
        return [name]

    def respawn_dead(self, names: Iterable[str] | None = None) -> None:
        """Restart each node of ``names`` (default :attr:`respawned`) that has ended, at most
        ``MAX_RESTARTS`` times each (after :meth:`kill_unresponsive`: a node that stopped
        responding is dead)."""
        self.kill_unresponsive()
        for name in self.respawned if names is None else names:
            p = self.procs.get(name)
            if p is None or p.poll() is None:
                continue
            mine = [r for r in self.restarts if r["node"] == name]
            if len(mine) >= self.MAX_RESTARTS:
                continue
            self.restarts.append({"node": name, "exit_status": p.returncode,
                                  "at_s": round(time.monotonic() - self._t0, 3)})
            also = ""
            if self.specs[name].module == "recorder":
                from legfoot_ros.wire import recording_name
                out = Path(str(self.specs[name].parameters.get("out", "")))
                also = (f" into {out / recording_name(len(mine) + 1)} ({out / recording_name(len(mine))} is left as it "
                        f"was cut: `legfoot recording recover` finishes it)")
            print(f"{self.prog}: {name} node ended (exit {p.returncode}); restarting it{also}", file=sys.stderr)
            self.start(name, incarnation=len(mine) + 1)

    def await_done(self, watch, dynamics: Iterable[str], timeout_s: float, warn: Callable[[str], None]) -> None:
        """Wait up to ``timeout_s`` for each of ``dynamics`` (their names) to say done, the
        dead stages restarted meanwhile; a node that does not is reported to ``warn``."""
        for name in dynamics:
            if watch.wait_done(name, timeout_s, between=self.respawn_dead) is None:
                where = self.logs / f"{name}.log" if name in self.specs else "the dynamics node's host"
                warn(f"the {name.replace('_', ' ')} node did not say done on its done topic; see {where}")

    def stop_source(self, timeout_s: float) -> bool:
        """SIGINT the source if it runs (it sends its done message with what it played) and
        wait up to ``timeout_s`` for it to end; False if it did not."""
        src = self.procs.get("source")
        if src is None:
            return True
        if src.poll() is None:
            os.killpg(src.pid, signal.SIGINT)
        try:
            src.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return False
        return True

    def stop_all(self) -> None:
        """SIGINT a source still running (an interrupted run: no more frames), then the recorder,
        waiting for it to close its bag, then the other nodes: a reliable sample the recorder has
        not yet received is resent only while its publisher lives, so the publishers outlive the
        recorder's drain. A node not ended ``STOP_TIMEOUT_S`` after its SIGINT is killed."""
        groups = [[p for name, p in self.procs.items() if name == first] for first in ("source", "recorder")]
        groups.append([p for name, p in self.procs.items() if name not in ("source", "recorder")])
        for group in groups:
            for p in group:
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGINT)
            for p in group:
                try:
                    p.wait(timeout=STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)


@dataclass(frozen=True)
class RunConfig:
    """What one graph run does, besides its nodes. ``prog``: the console lines' prefix;
    ``env``/``logs``: the nodes' environment and log directory; ``local``: the roles run here
    (the whole graph when ``whole_graph``: then a legfoot node of any role on the domain is
    another run's); ``dynamics``: the dynamics nodes whose done message ends the stream.

    The source: ``source_here`` (else it runs on another host: the run lasts until the dynamics
    node says done, a stop signal or ``duration_s``; ``source_name`` names it in the waiting
    line). Here, ``signal_is_end`` False (replay): the run lasts until the source has played its
    input, a stop signal before that is an interruption (the source stopped first, the stages
    given ``interrupt_timeout_s`` to flush); True (live): the run lasts until a stop signal or
    ``duration_s``, the source waited for until it says ready (``started_line`` then printed),
    a source that ends by itself is an error (``source_ended``: its message, with ``{exit}``
    and ``{log}``), and at the end the source gets ``source_stop_timeout_s`` to stop. The
    dynamics nodes get ``done_timeout_s`` to say done. ``warn``: where the run's warnings go
    (default: printed at once as '<prog>: warning: ...')."""

    prog: str
    env: Mapping[str, str]
    logs: Path
    local: tuple[str, ...]
    whole_graph: bool = True
    dynamics: tuple[str, ...] = ("dynamics",)
    source_here: bool = True
    source_name: str = "source"
    signal_is_end: bool = False
    duration_s: float | None = None
    started_line: str | None = None
    source_ended: str = "marker source failed (exit {exit}); see {log}"
    source_stop_timeout_s: float = 20.0
    done_timeout_s: float = 60.0
    interrupt_timeout_s: float = 10.0
    warn: Callable[[str], None] | None = None

    def warning(self, text: str) -> None:
        if self.warn is not None:
            self.warn(text)
        else:
            print(f"{self.prog}: warning: {text}", file=sys.stderr)

    def progress(self, text: str) -> None:
        """A start-up progress line (a node warming up), printed as it comes."""
        print(f"{self.prog}: {text}", file=sys.stderr, flush=True)


def run_graph(cfg: RunConfig, runner: GraphRunner, watch, stops: StopSignals) -> float:
    """The run sequence of ``runner``'s nodes (the stages, and a node named ``source`` when
    ``cfg.source_here``) with ``watch`` (a joined ``nodes._watch.GraphWatch``) while ``stops``
    catches the stop signals (see :class:`RunConfig`); the graph is stopped however the run
    ends. Returns the run's wall time from the start of its nodes, s."""
    stages = tuple(n for n in runner.specs if n != "source")
    roles = (*stages, *(("source",) if cfg.source_here else ()))
    check_no_other_run(watch, NODE_ROLES if cfg.whole_graph else roles, cfg.env)
    runner.watch = watch  # its heartbeats: a node that stops responding is dead (respawn_dead)
    t0 = time.perf_counter()
    watch.interrupt = stops.check  # a stop signal ends the wait under way
    try:
        try:
            stops.check()
            runner.start_all(stages)
            # each node says on its ready topic when it is up and hears what it must (the dynamics
            # node its inputs, the recorder the outputs it records)
            watch.wait_ready({n: runner.procs[n] for n in stages}, cfg.logs, warn=cfg.warning, progress=cfg.progress)
            absent = {r: -1 for r in ("filter", "recorder") if r not in runner.pids} if cfg.whole_graph else {}
            check_no_other_run(watch, roles, cfg.env,
                               {**runner.pids, **({"source": -1} if cfg.source_here else {}), **absent})
            if cfg.source_here:
                src = runner.start("source")  # it waits for its subscribers, here or on other hosts
                if not cfg.signal_is_end:
                    _play(cfg, runner, watch, src)
                    return time.perf_counter() - t0
                watch.wait_ready({"source": src}, cfg.logs, warn=cfg.warning, progress=cfg.progress)
                if cfg.started_line:
                    print(cfg.started_line, flush=True)
            else:
                print(f"{cfg.prog}: {', '.join(cfg.local)} up; waiting for the {cfg.source_name} on another host "
                      f"(ROS_DOMAIN_ID {cfg.env.get('ROS_DOMAIN_ID', '0')}) until the dynamics node says done"
                      + (f" or {cfg.duration_s:g} s" if cfg.duration_s else "") + "; Ctrl-C to stop", flush=True)
        except RunInterrupted:
            if not cfg.signal_is_end:
                # stopped as at the end: the source says done with what it played, the stages flush
                # what they hold (their lag), then the graph stops; the summary says what was played
                watch.interrupt = None
                _stop_source_first(cfg, runner, watch)
                return time.perf_counter() - t0
        watch.interrupt = None
        _stream(cfg, runner, watch, stops)
        return time.perf_counter() - t0
    finally:
        watch.interrupt = None
        runner.stop_all()


def _play(cfg: RunConfig, runner: GraphRunner, watch, src: subprocess.Popen) -> None:
    """The source plays its input (a stop signal interrupts: ``RunInterrupted``), then each
    dynamics node says done once it has every frame."""
    while src.poll() is None:
        runner.respawn_dead()
        watch.spin(0.05)
    if any(u["node"] == "source" for u in runner.unresponsive):
        raise LegfootError(f"the source stopped responding (no heartbeat); it was killed; see "
                           f"{cfg.logs / 'source.log'}")
    if src.returncode != 0:
        raise LegfootError(cfg.source_ended.format(exit=src.returncode, log=cfg.logs / "source.log"))
    runner.await_done(watch, cfg.dynamics, cfg.done_timeout_s, cfg.warning)


def _stop_source_first(cfg: RunConfig, runner: GraphRunner, watch) -> None:
    """An interrupted play: SIGINT the source, then wait a little for each dynamics node's done,
    so the frames its lag holds are published and recorded before the graph stops."""
    src = runner.procs.get("source")
    if src is None or src.poll() is not None or not runner.stop_source(cfg.interrupt_timeout_s):
        return
    for name in cfg.dynamics:
        if name in runner.procs:
            watch.wait_done(name, cfg.interrupt_timeout_s)


def _stream(cfg: RunConfig, runner: GraphRunner, watch, stops: StopSignals) -> None:
    """Until a stop signal or ``cfg.duration_s`` (and, the source elsewhere, until the dynamics
    node says done), the dead stages restarted; then the source stopped first (its done message
    lets the stages finish their last frames) and the dynamics nodes' done awaited."""
    end = None if cfg.duration_s is None else time.monotonic() + cfg.duration_s
    src = runner.procs.get("source")
    while stops.signum is None and (end is None or time.monotonic() < end):
        if src is not None and src.poll() is not None:
            raise LegfootError(cfg.source_ended.format(exit=src.returncode, log=cfg.logs / "source.log"))
        if src is None and "dynamics" in watch.done:  # the remote source stopped and the stages finished
            break
        runner.respawn_dead()
        watch.spin(0.05)
    if src is not None:
        if not runner.stop_source(cfg.source_stop_timeout_s):
            cfg.warning(f"the {cfg.source_name} did not stop within {cfg.source_stop_timeout_s:g} s")
        runner.await_done(watch, cfg.dynamics, cfg.done_timeout_s, cfg.warning)
    elif "dynamics" not in watch.done:
        cfg.warning("stopped before the dynamics node said done")


# ------------------------------------------------------------------------------- after the run

def node_summaries(out: Path) -> Callable[[str], dict]:
    """A reader of the nodes' summary files in ``out``: ``{}`` for one not written, ``{"summary_error":
    "<path>: <why>"}`` for one that cannot be read (empty, cut, not a JSON object); the loss rule
    counts both as a loss of the stage that ran (``losses.stage_summary_problems``)."""
    from legfoot_ros.run.losses import SUMMARY_ERROR

    def load(name: str) -> dict:
        path = out / name
        if not path.exists():
            return {}
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            why = "an empty file" if isinstance(exc, ValueError) and not path.stat().st_size else str(exc)
            return {SUMMARY_ERROR: f"{path}: {why}"}
        return doc if isinstance(doc, dict) and doc else {SUMMARY_ERROR: f"{path}: not a JSON object of counts"}
    return load


def recording_segments(recording: Path, restarts: Iterable[Mapping]) -> list[Path]:
    """The recorder's bags of a run: ``recording``, then one per restart of the recorder
    (``wire.recording_name``)."""
    from legfoot_ros.wire import recording_name
    n = sum(1 for r in restarts if r.get("node") == "recorder")
    return [recording, *(recording.parent / recording_name(i) for i in range(1, n + 1))]


def _segment_state(bag: Path) -> tuple[str, str | None]:
    """(state, error) of one recording: 'complete', 'unfinished' (cut short: nothing changed),
    'unreadable' or 'absent'."""
    from legfoot_ros.recordings.recording import RecordingCutShortError, check_recording

    if not bag.exists():
        return "absent", f"{bag}: not written"
    try:
        check_recording(bag)
        return "complete", None
    except RecordingCutShortError as exc:
        return "unfinished", str(exc)
    except Exception as exc:  # noqa: BLE001 - the readers' named errors, and what a damaged file raises
        return "unreadable", str(exc)


def _segment_counts(bag: Path) -> dict[str, int]:
    """Messages per topic in the complete chunks of a complete or unfinished recording (OSError
    when its files cannot be read)."""
    from legfoot_ros.recordings.rosbag2_mcap import scan_mcap

    counts: dict[str, int] = {}
    for f in sorted(bag.glob("*.mcap")):
        scan = scan_mcap(f)
        for cid, n in scan.counts.items():
            topic = scan.channels[cid].topic
            counts[topic] = counts.get(topic, 0) + n
    return counts


def _segment_stamps(bag: Path, topic: str) -> Any:
    """The header stamps (ns, int64) of ``topic`` in one recording: a complete one read as it is,
    one cut short from a recovered copy in a temporary directory (the bag itself is left as it
    was cut, for ``legfoot recording recover``)."""
    import shutil
    import tempfile

    import numpy as np

    from legfoot_ros.recordings.recording import RecordingCutShortError, read_recording, recover_recording

    def stamps(path: Path) -> Any:
        rec = read_recording(path, topics=[topic])
        return np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in rec.get(topic, [])],
                        dtype=np.int64)
    try:
        return stamps(bag)
    except RecordingCutShortError:
        pass
    with tempfile.TemporaryDirectory(prefix="legfoot_segment_") as tmp:
        copy = Path(tmp) / bag.name
        shutil.copytree(bag, copy)
        recover_recording(copy)
        return stamps(copy)


def recorder_segments(summary: Mapping, recording: Path) -> dict:
    """The run's recordings (``recording_segments``: the first and one per restart of the
    recorder), each with its state (``_segment_state``) and message count; those left
    unfinished (``unfinished``: a killed recorder, a full disk); and, once the recorder was
    restarted or a recording left unfinished, what the complete chunks of the segments together
    lack of what the source and the dynamics nodes announced (``missed``, per topic: the gap of
    the restart and the torn tail)."""
    segments = recording_segments(recording, summary.get("restarts") or [])
    states = [_segment_state(bag) for bag in segments]
    unfinished = [str(bag) for bag, (state, _) in zip(segments, states) if state == "unfinished"]
    counted = len(segments) > 1 or bool(unfinished)  # the recorder's own counts are not what the files hold
    out: dict = {"segments": [], "unfinished": unfinished}
    total: dict[str, int] = {}
    for bag, (state, error) in zip(segments, states):
        counts: dict[str, int] = {}
        if counted and state in ("complete", "unfinished"):
            try:
                counts = _segment_counts(bag)
            except OSError as exc:
                state, error = "unreadable", f"{bag}: {exc}"
        out["segments"].append({"path": str(bag), "state": state, "error": error,
                                "messages": sum(counts.values()) if counted else None})
        for t, n in counts.items():
            total[t] = total.get(t, 0) + n
    if counted:
        from legfoot_ros.wire import JOINT_STATES_TOPIC, leg_topic
        r = summary.get("recorder_node") or {}
        announced = {t: n for t, n in (r.get("source_announced") or {}).items() if isinstance(n, int)}
        if isinstance(r.get("joint_states_announced"), int):
            announced[JOINT_STATES_TOPIC] = r["joint_states_announced"]
        for side, n in (r.get("legs_announced") or {}).items():
            if isinstance(n, int):
                announced[leg_topic(JOINT_STATES_TOPIC, side)] = n
        out["missed"] = {t: n - total.get(t, 0) for t, n in announced.items() if total.get(t, 0) < n}
    return out


def timing_summary(logs: Path, recording: Path, summary: dict, dynamics: str = "dynamics",
                   joint_states_topic: str | None = None) -> dict:
    """Latency percentiles per stage (``nodes._timing``) and the source frames that have no joint
    state in the recording (frames lost, e.g. while a node was restarting): in every segment of
    it (``recording_segments``, an unfinished one read from a recovered copy). ``dynamics``: the
    dynamics node's name (its timing marks ``<name>_timing*.npy``; ``dynamics_<side>`` with both
    legs), ``joint_states_topic`` its joint states in the recording (default the graph's)."""
    import numpy as np

    from legfoot_ros.nodes._timing import load_marks, missing_frames, stage_latency

    source = load_marks(logs / "source_timing.npy")
    out: dict = {"latency_ms": {}, "frames_missing": {"frames": None, "runs": []}}
    if source is None:
        out["frames_missing"]["why"] = f"no source timing marks ({logs / 'source_timing.npy'} not written)"
        return out
    marks = {}
    for stage, name in (("filter", "filter"), ("dynamics", dynamics)):
        parts = [m for m in (load_marks(f) for f in sorted(logs.glob(f"{name}_timing*.npy"))) if m is not None]
        if parts:
            marks[stage] = np.concatenate(parts)
    if "filter" in marks:
        out["latency_ms"]["filter"] = stage_latency(source, marks["filter"])
    if "dynamics" in marks:
        out["latency_ms"]["dynamics"] = stage_latency(source, marks["dynamics"])
    period = float(np.median(np.diff(np.sort(source[:, 0])))) if len(source) > 1 else 0.0
    if not recording.exists() and "dynamics" not in marks:  # neither here (--nodes): not measured on this host
        out["frames_missing"]["from"] = "not measured on this host (no recorder and no dynamics node here)"
        return out
    if not recording.exists():  # no recorder: the dynamics node's own marks of what it published
        out["frames_missing"] = missing_frames(source[:, 0], marks.get("dynamics", np.zeros((0, 3), np.int64))[:, 0],
                                               period)
        out["frames_missing"]["from"] = "dynamics node timing marks"
        return out
    from legfoot_ros.wire import JOINT_STATES_TOPIC
    topic = joint_states_topic or JOINT_STATES_TOPIC
    parts = []
    for bag in recording_segments(recording, summary.get("restarts") or []):
        if bag != recording and not bag.exists():
            continue  # a restarted recorder that wrote nothing: its gap is missing frames
        try:
            parts.append(_segment_stamps(bag, topic))
        except Exception as exc:  # noqa: BLE001 - a summary must still be written
            out["frames_missing"]["error"] = str(exc) if str(bag) in str(exc) else f"{bag}: {exc}"
            return out
    stamps = np.unique(np.concatenate(parts)) if parts else np.zeros(0, np.int64)
    out["frames_missing"] = missing_frames(source[:, 0], stamps, period)
    out["frames_missing"]["from"] = "joint states in the recording" + (" and its restart segments" if len(parts) > 1
                                                                       else "")
    return out


def collect_nodes(summary: dict, legs: Mapping[str, Path], logs: Path, recording: Path,
                  load: Callable[[str], dict]) -> list[tuple[str, dict, dict]]:
    """The dynamics node's (or with ``legs`` each leg's) summary, frames missing and latency into
    ``summary`` (``dynamics_node``, or ``legs``); returns (label, node summary, its part) per
    node for the console."""
    r = summary.get("recorder_node") or {}
    restarted = any(x.get("node") == "recorder" for x in summary.get("restarts") or [])
    from legfoot_ros.run.losses import SUMMARY_ERROR
    if restarted or (recording.exists() and (not r or r.get(SUMMARY_ERROR) or r.get("write_error"))):
        # a recorder that did not close its bag itself: what the files hold is read from them
        summary["recorder_segments"] = recorder_segments(summary, recording)
    if not legs:
        summary["dynamics_node"] = load("dynamics_summary.json")
        summary.update(timing_summary(logs, recording, summary))
        return [("dynamics", summary["dynamics_node"], summary)]
    from legfoot_ros.wire import JOINT_STATES_TOPIC, leg_topic
    summary["legs"] = {side: {"subject": str(path), "dynamics_node": load(f"dynamics_{side}_summary.json"),
                              **timing_summary(logs, recording, summary, f"dynamics_{side}",
                                               leg_topic(JOINT_STATES_TOPIC, side))}
                       for side, path in legs.items()}
    missing = [leg["frames_missing"]["frames"] for leg in summary["legs"].values()]
    summary["frames_missing"] = {"frames": None if None in missing else sum(missing),
                                 "from": "joint states of both legs in the recording"}
    return [(f"dynamics {side[0].upper()}", leg["dynamics_node"], leg) for side, leg in summary["legs"].items()]


def judge(summary: dict, out: Path) -> str | None:
    """The run's losses, the input's faults and the late frames (``losses``) into ``summary``,
    then ``out``/summary.json written whole or not at all (``files.atomic``). Returns None, or
    the one line saying it could not be written (:func:`unwritten_line`: a full disk names the
    path and what was kept); the caller prints it after the report and exits 1."""
    from legfoot_ros.files.atomic import write_json_atomic
    from legfoot_ros.run.losses import graph_late, graph_losses, input_faults_of
    summary["losses"], summary["input_faults"] = graph_losses(summary), input_faults_of(summary)
    summary["late"] = graph_late(summary)
    try:
        write_json_atomic(out / "summary.json", summary)
    except OSError as exc:
        return unwritten_line(exc, out, summary)
    return None


def unwritten_line(exc: OSError, out: Path, summary: Mapping) -> str:
    """The one line of a run whose summary.json could not be written: the error as ``legfoot
    process`` gives it (the OSError, naming the path), then what was kept in ``out`` (the
    recordings, an unfinished one with the ``legfoot recording recover`` it needs, the node
    summaries written, the logs) and what was not."""
    from legfoot_ros.files.atomic import out_of_space
    from legfoot_ros.run.losses import STAGE_SUMMARY_FILES
    kept: list[str] = []
    segments = (summary.get("recorder_segments") or {}).get("segments")
    if segments is None and (out / "recording").is_dir():
        segments = [{"path": str(out / "recording"), "state": "complete", "messages": None}]
    for seg in segments or []:
        if seg["state"] == "complete":
            kept.append(seg["path"] + (f" ({seg['messages']} messages)" if seg["messages"] is not None else ""))
        elif seg["state"] == "unfinished":
            kept.append(f"{seg['path']} ({seg['messages']} messages in complete chunks, left as it was cut: run "
                        f"`legfoot recording recover {seg['path']}` once there is room)")
    names = [*STAGE_SUMMARY_FILES.values(), "dynamics_summary.json", "dynamics_right_summary.json",
             "dynamics_left_summary.json"]
    written = [n for n in names if (out / n).is_file() and (out / n).stat().st_size]
    rrd = out / "legfoot.rrd"
    kept += written + ([f"{rrd.name} ({rrd.stat().st_size} bytes, possibly cut)"] if rrd.is_file() else []) \
        + [f"{out / 'logs'}/"]
    lost = ["summary.json"]
    ran = summary.get("nodes") or []
    lost += [STAGE_SUMMARY_FILES[r] for r in ("source", "filter", "recorder") if r in ran
             and STAGE_SUMMARY_FILES[r] not in written]
    path = exc.filename or out / "summary.json"
    why = "no space left on the disk" if out_of_space(exc) else "it could not be written"
    return (f"{path}: {exc.strerror or exc} ({why}); kept in {out}: {'; '.join(kept)}; not written: "
            f"{', '.join(lost)}")


def report(summary: dict, rows: list[tuple[str, dict, dict]], restarts: list, wrote: list[Path]) -> None:
    """The console lines of a run after its source line: the filter node's frames, each
    dynamics node's frames, latency and controller estimate, the files written, what was lost
    and what was late."""
    from legfoot_ros.run.losses import late_line, loss_lines
    from legfoot_ros.wire import JOINT_STATES_BEST_EFFORT_TOPIC
    if summary["filter_node"]:
        print(f"  filter    frames in {summary['filter_node'].get('frames_in')}  out "
              f"{summary['filter_node'].get('frames_out')}")
    for label, d, part in rows:
        print(f"  {label:<9} frames in {d.get('frames_in')}  out {d.get('frames_out')}  with kinetics "
              f"{d.get('frames_with_kinetics')}  missing {part['frames_missing']['frames']}"
              + (f"  restarts {len(restarts)}" if restarts else ""))
    for label, d, part in rows:
        lat = part.get("latency_ms", {}).get("dynamics", {})
        proc, e2e = lat.get("processing", {}), lat.get("end_to_end", {})
        print(f"  latency   source -> {label} publish: median {proc.get('median_ms')} ms, p99 {proc.get('p99_ms')} ms"
              f" (excluding the lags); end to end median {e2e.get('median_ms')} ms")
        c = d.get("controller") or {}
        age = c.get("age_at_publish") or {}
        if c:
            print(f"  control   {label}: capture -> {JOINT_STATES_BEST_EFFORT_TOPIC.rsplit('/', 2)[-2]}/best_effort "
                  f"median {age.get('median_ms')} ms, p99 {age.get('p99_ms')} ms, max {age.get('max_ms')} ms; "
                  f"published {c.get('published')}, skipped {c.get('skipped')}, over {c.get('max_age_ms'):g} ms "
                  f"not sent {c.get('stale')}")
    print(f"  wrote     {', '.join(map(str, wrote))}")
    for line in loss_lines(summary):
        print(line)
    print(late_line(summary))


def wrote_files(out: Path, local: Iterable[str], rrd: bool) -> list[Path]:
    """What a run wrote in ``out``: the recording (a recorder here), the summary, the .rrd."""
    here = "recorder" in local
    files = ([out / "recording"] if here else []) + [out / "summary.json"] + ([out / "legfoot.rrd"] if here and rrd else [])
    return [f for f in files if f.exists()]


def loss_status(prog: str, summary: Mapping, out: Path, unwritten: str | None = None) -> int:
    """The exit status of a run that was not interrupted: 1 when it lost what it was given or
    did not keep real time (an error line each) or its summary.json could not be written
    (``unwritten``, from :func:`judge`: its line printed already), else 0."""
    if unwritten:
        return 1
    if summary["losses"]:
        print(f"{prog}: error: the run lost what it was given ({'; '.join(summary['losses'])}); see "
              f"{out / 'summary.json'} 'losses'", file=sys.stderr)
        return 1
    if summary["late"]:
        print(f"{prog}: error: the graph did not keep real time ({'; '.join(summary['late'])}); see "
              f"{out / 'summary.json'} 'late'", file=sys.stderr)
        return 1
    return 0
