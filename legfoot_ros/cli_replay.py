"""``legfoot replay``: play a recording or capture file through the node graph (separate processes).

Counts the force plates of INPUT (every plate is read unless --plates says fewer), starts
``legfoot_dynamics``, ``legfoot_filter`` and ``legfoot_recorder``, waits until each says on
its ready topic that it is up and hears what it must (the graph is ready), then starts
``legfoot_marker_source`` (which waits for its subscribers, so no frame is lost to discovery),
waits for the source to finish and the dynamics node's done message, stops the nodes with
SIGINT, and writes DIR/summary.json (frames in and out per node, lags, latency) beside
DIR/recording/ (rosbag2 MCAP) and DIR/legfoot.rrd. DDS discovery stays on this machine unless
ROS_AUTOMATIC_DISCOVERY_RANGE is set otherwise in the environment (or ROS_DISCOVERY_SERVER names
a discovery server). --nodes runs part of the graph here, the rest on other hosts (docs/network.md); without the source here the run ends when the dynamics node says done.

Readiness and the end of the run come through ROS (``nodes._watch.GraphWatch``: the ready and
done topics of ``legfoot_ros.wire``), never from the nodes' log text. The launcher owns its nodes
(``nodes._parent``: they stop when it ends, however it ends); SIGINT, SIGTERM and SIGHUP stop the
run as its end does (``StopSignals``), and a run refuses to start beside the nodes of another run
on its domain and namespace (``check_no_other_run``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from contextlib import ExitStack
from pathlib import Path

from legfoot_ros.cli_types import (add_marker_units_option, add_overwrite_option, check_output_dir, file_subject_number,
                                  output_path, subject_number, subject_overrides_error)
from legfoot_ros.core.errors import LegfootError


def add_parsers(sub) -> None:
    p = sub.add_parser("replay", help="play a trial through the node graph (source, filter, dynamics, recorder)",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("input", type=Path, metavar="INPUT", help="rosbag2 recording or capture file (.c3d, .tsv, .trc)")
    p.add_argument("--out", type=output_path, required=True, metavar="DIR", help="output directory")
    add_overwrite_option(p, "an existing DIR/recording/")
    p.add_argument("--markers", required=True, metavar="MAP", help="marker map (shipped name or YAML)")
    who = p.add_mutually_exclusive_group()
    who.add_argument("--subject", type=Path, metavar="YAML", help="subject file from 'legfoot calibrate'")
    who.add_argument("--static", type=Path, metavar="STATIC", help="static trial to calibrate from")
    add_subjects_option(who)
    from legfoot_ros.wire import JOINT_STATES_TOPIC, leg_topic

    p.add_argument("--side", choices=("right", "left", "auto", "both"), default="right",
                   help="leg to calibrate (default right; auto: from the map and the marker geometry); both: both "
                        "legs at once, one dynamics node per leg in <namespace>/right and <namespace>/left "
                        f"(their topics {leg_topic(JOINT_STATES_TOPIC, 'right')}, ...), each calibrated from --static "
                        "or INPUT")
    p.add_argument("--mass", dest="mass_kg", type=subject_number("mass_kg"), metavar="KG",
                   help="body mass, kg, 2 to 400 (default: the file's; not with --subject)")
    p.add_argument("--height", dest="height_m", type=subject_number("height_m"), metavar="M",
                   help="body height, m, 0.4 to 2.8 (default: the file's; not with --subject)")
    add_marker_units_option(p)
    p.add_argument("--rate", type=float, default=1.0, metavar="R", help="replay rate factor (1 = real time)")
    p.add_argument("--loop-for", type=float, default=None, metavar="S",
                   help="play INPUT again and again until S seconds of wall time have passed (the pass under "
                        "way is completed; stamps keep increasing): a soak run")
    add_lag_options(p)
    add_plates_option(p, "INPUT has")
    p.add_argument("--no-rrd", action="store_true", help="do not write DIR/legfoot.rrd")
    add_namespace_option(p)
    add_filter_in_option(p)
    p.add_argument("--no-recorder", action="store_true",
                   help="run the graph without the recorder (no DIR/recording/: only the summary; benchmarks)")
    add_nodes_option(p)
    p.add_argument("--duration", type=_seconds, default=None, metavar="S",
                   help="with --nodes without source: stop after S seconds at the latest (default: when the "
                        "dynamics node says done, or Ctrl-C)")
    add_cpu_latency_option(p)
    p.set_defaults(handler=cmd_replay)


def _namespace(text: str) -> str:
    from legfoot_ros.wire import WireError, check_namespace
    try:
        return check_namespace(text)
    except WireError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("namespace: ")) from None


def add_namespace_option(p: argparse.ArgumentParser) -> None:
    """``--namespace`` of the graph commands (replay, live, demo)."""
    from legfoot_ros.wire import JOINT_STATES_TOPIC, MARKERS_TOPIC, NAMESPACE

    p.add_argument("--namespace", type=_namespace, default=NAMESPACE, metavar="NS",
                   help=f"ROS namespace of the graph's nodes and topics (default {NAMESPACE}: {MARKERS_TOPIC}, "
                        f"{JOINT_STATES_TOPIC}, ...); e.g. /lab1/subject3 for a second subject on the same network. "
                        f"Recordings keep the {NAMESPACE}/... names")


NODE_ROLES = ("source", "filter", "dynamics", "recorder")
"""The nodes ``--nodes`` chooses from, in the order they are named in messages."""


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return v


def _node_list(text: str) -> tuple[str, ...]:
    """``--nodes`` value: a comma list of ``NODE_ROLES`` (each once, in the order given)."""
    expected = f"expected a comma list of {', '.join(NODE_ROLES)}"
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{expected}, got {text!r}")
    unknown = [n for n in names if n not in NODE_ROLES]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown node{'s' if len(unknown) > 1 else ''} "
                                         f"{', '.join(map(repr, unknown))}: {expected}")
    return tuple(dict.fromkeys(names))


def add_nodes_option(p: argparse.ArgumentParser) -> None:
    """``--nodes`` of the graph commands (replay, live): which nodes this host runs."""
    p.add_argument("--nodes", type=_node_list, default=None, metavar="LIST",
                   help="run only these nodes here, a comma list of source, filter, dynamics, recorder (default "
                        "all): the graph across hosts, e.g. --nodes source on the capture host and --nodes "
                        "filter,dynamics,recorder on another, with the same ROS_DOMAIN_ID and discovery "
                        "(ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET or ROS_DISCOVERY_SERVER; docs/network.md)")


def chosen_nodes(requested: tuple[str, ...] | None, graph: list[str], prog: str,
                 why: dict[str, str] | None = None) -> tuple[str, ...]:
    """The nodes of ``graph`` (names) this host runs: ``requested`` (``--nodes``), else all of
    them; a requested node the graph does not have is a usage error saying why (``why``)."""
    if requested is None:
        return tuple(graph)
    for name in requested:
        if name not in graph:
            from legfoot_ros.cli import UsageError
            reason = (why or {}).get(name, "not part of this graph")
            raise UsageError(f"{prog}: error: --nodes: {name}: {reason}")
    return tuple(n for n in graph if n in requested)


def is_partial(args: argparse.Namespace) -> bool:
    """True when ``--nodes`` leaves part of the graph to other hosts."""
    return getattr(args, "nodes", None) is not None and set(args.nodes) != set(NODE_ROLES)


def _microseconds(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of microseconds, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected microseconds >= 0, got {v}")
    return v


def _count(text: str) -> int:
    """``--plates``: the nodes' ``plates`` rule (``node_params.PLATES``)."""
    from legfoot_ros.node_params import PLATES, option_type
    return option_type(PLATES, what="a whole number of plates")(text)


def add_plates_option(p: argparse.ArgumentParser, where: str) -> None:
    """``--plates`` of the graph commands (replay, live): default every plate."""
    p.add_argument("--plates", type=_count, default=None, metavar="N",
                   help=f"read force plates 1..N only (default: every plate {where}); a loaded plate left out "
                        "gives no kinetics and a warning")


def choose_plates(requested: int | None, inventory, prog: str) -> int:
    """The number of plates the graph reads: every plate of ``inventory``
    (``adapters.plate_inventory.PlateInventory``) unless ``requested``; a request beyond the
    plates there are is refused (those topics would never carry a message), one that leaves
    loaded plates out is warned about on stderr."""
    if requested is None:
        return inventory.count
    if requested > inventory.count:
        from legfoot_ros.cli import UsageError
        raise UsageError(f"{prog}: error: --plates {requested}: {inventory.source} has {inventory.count} "
                         f"force plate{'s' if inventory.count != 1 else ''}")
    left = inventory.not_read(requested)
    if left:
        what = "loaded plate" if inventory.loaded is not None else "plate"
        print(f"{prog}: warning: --plates {requested} leaves out {what}{'s' if len(left) > 1 else ''} "
              f"{', '.join(map(str, left))} of {inventory.source} ({inventory.count} plates): no kinetics from "
              f"{'their' if len(left) > 1 else 'its'} loads", file=sys.stderr)
    return requested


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


def add_cpu_latency_option(p: argparse.ArgumentParser) -> None:
    """``--cpu-latency-us`` of the graph commands (replay, live)."""
    p.add_argument("--cpu-latency-us", type=_microseconds, default=None, metavar="US",
                   help="while the graph runs, keep every CPU out of idle states that take longer than US "
                        "microseconds to wake (Linux /dev/cpu_dma_latency; 0: the CPUs poll): less latency at "
                        "low frame rates, more power; needs root or write access to the device")


def hold_cpu_latency(max_us: int | None) -> ExitStack:
    """The CPU wake-up latency bound of a graph run, held until the stack is closed (nothing
    held without the option); raises ``CpuLatencyError`` when the kernel refuses it."""
    from legfoot_ros.adapters.cpu_latency import CpuLatencyHold
    stack = ExitStack()
    if max_us is not None:
        stack.enter_context(CpuLatencyHold(max_us))
    return stack


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""What stops a graph run as at its end (nodes stopped, recorder first; summary written): Ctrl-C,
a kill, a closed terminal or dropped SSH session."""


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


RECORDER_NICENESS = 10
"""The recorder runs at a lower CPU priority: it is not on the latency path (its queues absorb
a delay), the filter and dynamics nodes are."""


def _param(value: object) -> str:
    """A parameter value for ``-p name:=value`` (lists as JSON: YAML flow sequences; booleans
    as true/false)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps([str(v) for v in value]) if isinstance(value, (list, tuple)) else str(value)


def _start(module: str, params: dict, env: dict, log: Path, append: bool = False, nice: int = 0,
           namespace: str | None = None) -> subprocess.Popen:
    """One node process, in a session of its own (a Ctrl-C at the terminal reaches the launcher
    only, which stops the nodes in order) and owned by this process: it gets SIGINT when this
    process ends, however it ends (``nodes._parent``)."""
    from legfoot_ros.nodes._parent import LAUNCHER_PID_ENV, node_preexec

    args = [sys.executable, "-m", f"legfoot_ros.nodes.{module}", "--ros-args"]
    if namespace is not None:
        args += ["-r", f"__ns:={namespace}"]
    for k, v in params.items():
        args += ["-p", f"{k}:={_param(v)}"]
    return subprocess.Popen(args, env={**env, LAUNCHER_PID_ENV: str(os.getpid())}, stdout=open(log, "a" if append else "w"),
                            stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=node_preexec(nice))


class Graph:
    """The node processes of one replay: started (owned by this process and the thread that
    starts them, ``_start``), watched (a node that dies while the trial plays is restarted, as
    launch's ``respawn``; each restart is recorded) and stopped with SIGINT. Their pids are in
    ``logs/pids.json``."""

    MAX_RESTARTS = 3

    def __init__(self, specs: dict[str, tuple], env: dict, logs: Path, namespace: str | None = None) -> None:
        """``specs``: name -> (module, parameters[, namespace]); ``namespace``: the nodes' default."""
        self.specs, self.env, self.logs, self.namespace = specs, env, logs, namespace
        self.procs: dict[str, subprocess.Popen] = {}
        self.pids: dict[str, int] = {}
        self.restarts: list[dict] = []
        self._t0 = time.monotonic()

    def _namespace(self, name: str) -> str | None:
        spec = self.specs[name]
        return spec[2] if len(spec) > 2 else self.namespace

    def _params(self, name: str, incarnation: int) -> dict:
        params = dict(self.specs[name][1])
        if name != "recorder":
            suffix = "" if incarnation == 0 else f".{incarnation}"
            params["timing_path"] = self.logs / f"{name}_timing{suffix}.npy"
        return params

    def start(self, name: str, incarnation: int = 0) -> None:
        module = self.specs[name][0]
        self.procs[name] = _start(module, self._params(name, incarnation), self.env, self.logs / f"{name}.log",
                                  append=incarnation > 0, nice=RECORDER_NICENESS if module == "recorder" else 0,
                                  namespace=self._namespace(name))
        self.pids[name] = self.procs[name].pid
        self.write_pids()

    def start_all(self) -> None:
        for name in self.specs:
            self.start(name)

    def write_pids(self) -> None:
        (self.logs / "pids.json").write_text(json.dumps(self.pids))

    def respawn_dead(self, names: tuple[str, ...]) -> None:
        for name in names:
            p = self.procs.get(name)
            if p is None or p.poll() is None:
                continue
            mine = [r for r in self.restarts if r["node"] == name]
            if len(mine) >= self.MAX_RESTARTS:
                continue
            self.restarts.append({"node": name, "exit_status": p.returncode,
                                  "at_s": round(time.monotonic() - self._t0, 3)})
            print(f"legfoot replay: {name} node ended (exit {p.returncode}); restarting it", file=sys.stderr)
            self.start(name, incarnation=len(mine) + 1)

    def stop_all(self) -> None:
        """SIGINT a source still running (an interrupted run: no more frames), then the recorder,
        waiting for it to close its bag, then the other nodes: a reliable sample the recorder has
        not yet received is resent only while its publisher lives, so the publishers outlive the
        recorder's drain."""
        groups = [[p for name, p in self.procs.items() if name == first] for first in ("source", "recorder")]
        groups.append([p for name, p in self.procs.items() if name not in ("source", "recorder")])
        for group in groups:
            for p in group:
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGINT)
            for p in group:
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)


def _timing_summary(logs: Path, recording: Path, summary: dict, dynamics: str = "dynamics",
                    joint_states_topic: str | None = None) -> dict:
    """Latency percentiles per stage (``nodes._timing``) and the source frames that have no joint
    state in the recording (frames lost, e.g. while a node was restarting). ``dynamics``: the
    dynamics node's name (its timing marks ``<name>_timing*.npy``; ``dynamics_<side>`` with both
    legs), ``joint_states_topic`` its joint states in the recording (default the graph's)."""
    import numpy as np

    from legfoot_ros.nodes._timing import load_marks, missing_frames, stage_latency

    source = load_marks(logs / "source_timing.npy")
    out: dict = {"latency_ms": {}, "frames_missing": {"frames": None, "runs": []}}
    if source is None:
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
    try:
        from legfoot_ros.adapters.recording import read_recording
        from legfoot_ros.wire import JOINT_STATES_TOPIC
        topic = joint_states_topic or JOINT_STATES_TOPIC
        rec = read_recording(recording, topics=[topic])
        stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                           for _, m in rec.get(topic, [])], dtype=np.int64)
    except Exception as exc:  # noqa: BLE001 - a summary must still be written
        out["frames_missing"]["error"] = f"{recording}: {exc}"
        return out
    out["frames_missing"] = missing_frames(source[:, 0], stamps, period)
    out["frames_missing"]["from"] = "joint states in the recording"
    return out


def node_env(environ: Mapping[str, str], partial: bool) -> dict[str, str]:
    """The nodes' environment: this machine only (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)
    unless the range is set, or ``ROS_DISCOVERY_SERVER`` names a discovery server (then SUBNET:
    the server may be another host). A whole graph gets a domain of its own from the pid
    unless ``ROS_DOMAIN_ID`` is set; a partial one (``--nodes``) must share the other hosts'
    domain, so it keeps ROS's default (0) unless set."""
    env = dict(environ)
    if env.get("ROS_DISCOVERY_SERVER"):
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if not partial:
        env.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 200))
    return env


def prepare_run(args: argparse.Namespace, subject_needed: bool = True) -> tuple[Path | None, dict[str, str], Path] | None:
    """What a graph run (replay or live) needs before its nodes start: ``args.out`` checked
    (``cli_types.check_output_dir``: no link out of it, no recording replaced without
    --overwrite) and created, the
    subject (``args.subject``, or calibrated from ``args.static`` into DIR/subject.yaml; None if
    that fails or, ``subject_needed`` False, no dynamics node runs here), the nodes' environment
    (``node_env``) and DIR/logs/ without the summaries and timing marks of an earlier run."""
    out: Path = args.out
    nodes = getattr(args, "nodes", None)
    recorder = not getattr(args, "no_recorder", False) and (nodes is None or "recorder" in nodes)
    check_output_dir(out, f"legfoot {args.command}", overwrite=getattr(args, "overwrite", False),
                     recordings=(out / "recording",) if recorder else ())
    out.mkdir(parents=True, exist_ok=True)
    subject = args.subject
    args.warnings = []
    if subject is None and subject_needed:  # from --static, or (replay) from INPUT as `legfoot process` does
        subject = out / "subject.yaml"
        args.warnings = calibrate_subject(args, subject)
    env = node_env(os.environ, is_partial(args))
    # Fast DDS sends from the publishing thread instead of handing the sample to its async
    # writer thread: measured 0.3-0.5 ms less per hop on loopback
    env.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    for stale in ("source_summary.json", "dynamics_summary.json", "filter_summary.json", "recorder_summary.json"):
        (out / stale).unlink(missing_ok=True)
    for old in logs.glob("*_timing*.npy"):
        old.unlink()
    return subject, env, logs


def calibrate_subject(args: argparse.Namespace, subject: Path) -> list:
    """The subject's model of a graph run, exactly as ``legfoot calibrate``/``process`` make it
    (``pipeline.select_side`` and ``pipeline.leg_calibration``: the side checked against the
    marker geometry, a static trial that moves refused; without --static the geometry from the
    input trial's quietest stance frame and the angles zero where the segments' marker frames
    align), written to ``subject``; returns its warnings (``guards.InputWarning``). Refusals raise
    (``InputRefusedError``: exit 2)."""
    from legfoot_ros.adapters.marker_maps import load_marker_map
    from legfoot_ros.adapters.process_outputs import write_subject
    from legfoot_ros.adapters.readers import read_trial
    from legfoot_ros.cli_process import print_warnings
    from legfoot_ros.pipeline import leg_calibration, select_side

    units = getattr(args, "marker_units", None)
    static = read_trial(args.static, marker_units=units) if args.static is not None else None
    has_input = getattr(args, "input", None) is not None  # live has no input file
    walk = read_trial(args.input, marker_units=units) if has_input else None
    if walk is not None:
        from legfoot_ros.pipeline import check_walking_trial
        check_walking_trial(walk)
    trial = static if static is not None else walk
    mmap = load_marker_map(args.markers)
    args.side, warnings = select_side(trial, mmap, args.side, static=static)
    # the subject's numbers as `legfoot process` takes them: the options, else the files' subject data
    known = {**((walk.subject if walk is not None else None) or {}), **((static.subject if static else None) or {})}
    mass = args.mass_kg if args.mass_kg is not None else known.get("mass_kg")
    height = args.height_m if args.height_m is not None else known.get("height_m")
    missing = [flag for flag, v in (("--mass", mass), ("--height", height)) if v is None]
    if missing:
        raise LegfootError(f"{args.static or args.input}: the file has no subject {' and '.join(f[2:] for f in missing)}; "
                           f"give {' and '.join(missing)}" + ("" if static is not None else " (or --subject/--static)"))
    def source(name: str):  # the file a subject number came from (the static trial's win)
        return args.static if static is not None and name in (static.subject or {}) else args.input

    if args.mass_kg is None:
        mass = file_subject_number(source("mass_kg"), "mass_kg", mass)
    if args.height_m is None:
        height = file_subject_number(source("height_m"), "height_m", height)
    cal = leg_calibration(trial, mmap, args.side, mass_kg=float(mass), height_m=float(height), static=static)
    write_subject(cal, cal.reference_markers_m, marker_map=mmap.name, static=static is not None, path=subject)
    warnings += cal.warnings
    print_warnings(f"legfoot {args.command}", warnings)
    return warnings


def add_subjects_option(group) -> None:
    """``--subjects RIGHT.yaml LEFT.yaml`` of replay and live (``--side both``)."""
    group.add_argument("--subjects", type=Path, nargs=2, metavar="YAML",
                       help="with --side both: one subject file per leg from 'legfoot calibrate' (each states its "
                            "side), in place of calibrating both legs from --static")


def subjects_by_side(paths: list[Path]) -> dict[str, Path]:
    """The two files of ``--subjects`` by the side each states: one right and one left leg."""
    from legfoot_ros.adapters.process_outputs import read_subject
    sides = {}
    for path in paths:
        side = read_subject(path)[0].anthropometry.subject.side
        if side in sides:
            raise LegfootError(f"--subjects: {sides[side]} and {path} are both {side} legs; expected one right and "
                               "one left subject file")
        sides[side] = path
    return {side: sides[side] for side in ("right", "left")}


def calibrate_legs(args: argparse.Namespace) -> dict[str, Path]:
    """``--side both``: each leg's subject from ``--subjects``, or calibrated as
    :func:`calibrate_subject` does one leg's, into DIR/subject_right.yaml and
    DIR/subject_left.yaml; its warnings added to ``args.warnings``."""
    if args.subject is not None:
        raise LegfootError(f"{args.subject}: a subject file holds one leg's model; --side both calibrates each leg "
                           f"from --static" + (" or INPUT" if getattr(args, "input", None) is not None else "")
                           + ", or give --subjects RIGHT.yaml LEFT.yaml")
    if getattr(args, "subjects", None):
        return subjects_by_side(args.subjects)
    legs = {}
    for side in ("right", "left"):
        path = args.out / f"subject_{side}.yaml"
        args.warnings += calibrate_subject(argparse.Namespace(**{**vars(args), "side": side}), path)
        legs[side] = path
    return legs


def dynamics_rows(summary: dict, legs: Mapping[str, Path], logs: Path, recording: Path,
                  load: Callable[[str], dict]) -> list[tuple[str, dict, dict]]:
    """The dynamics node's (or with ``legs`` each leg's) summary, frames missing and latency into
    ``summary`` (``dynamics_node``, or ``legs``); returns (label, node summary, its part) per
    node for the console."""
    if not legs:
        summary["dynamics_node"] = load("dynamics_summary.json")
        summary.update(_timing_summary(logs, recording, summary))
        return [("dynamics", summary["dynamics_node"], summary)]
    from legfoot_ros.wire import JOINT_STATES_TOPIC, leg_topic
    summary["legs"] = {side: {"subject": str(path), "dynamics_node": load(f"dynamics_{side}_summary.json"),
                              **_timing_summary(logs, recording, summary, f"dynamics_{side}",
                                                leg_topic(JOINT_STATES_TOPIC, side))}
                       for side, path in legs.items()}
    missing = [leg["frames_missing"]["frames"] for leg in summary["legs"].values()]
    summary["frames_missing"] = {"frames": None if None in missing else sum(missing),
                                 "from": "joint states of both legs in the recording"}
    return [(f"dynamics {side[0].upper()}", leg["dynamics_node"], leg) for side, leg in summary["legs"].items()]


def print_dynamics_rows(rows: list[tuple[str, dict, dict]], restarts: list) -> None:
    """The console lines of :func:`dynamics_rows`: frames, then latency and the controller
    estimate's age at publish, per dynamics node."""
    from legfoot_ros.wire import JOINT_STATES_BEST_EFFORT_TOPIC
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


def check_input_side(args: argparse.Namespace, subject: Path) -> None:
    """The input trial's markers against the subject's leg (``guards.check_side``): a subject
    file or static trial of one leg replayed over markers of the other, or over a map with
    medial and lateral labels swapped, is refused (``WrongSideError``: exit 2)."""
    from legfoot_ros.adapters.marker_maps import load_marker_map
    from legfoot_ros.adapters.process_outputs import read_subject
    from legfoot_ros.adapters.readers import read_trial
    from legfoot_ros.pipeline import select_side

    side = read_subject(subject)[0].anthropometry.subject.side
    static = read_trial(args.static, marker_units=args.marker_units) if args.static is not None else None
    select_side(read_trial(args.input, marker_units=args.marker_units), load_marker_map(args.markers), side,
                static=static)


def add_filter_in_option(p: argparse.ArgumentParser) -> None:
    """``--filter-in node|dynamics`` of replay and live."""
    p.add_argument("--filter-in", choices=("node", "dynamics"), default="dynamics",
                   help="dynamics (default): the dynamics node filters its own inputs; node: also run the filter "
                        "node, which publishes and records the filtered markers and plates (one process more)")


def _milliseconds(text: str) -> float:
    """``--lag-ms``: the nodes' ``lag_ms`` rule (``node_params.LAG_MS``, without its unset -1)."""
    from legfoot_ros.node_params import LAG_MS, option_type
    return option_type(LAG_MS, what="milliseconds")(text)


def _late_ms(text: str) -> float:
    """``--late-ms``: the nodes' ``late_ms`` rule (``node_params.LATE_MS``)."""
    from legfoot_ros.node_params import LATE_MS, option_type
    return option_type(LATE_MS, what="milliseconds")(text)


def _lag_frames(text: str) -> int:
    """``--lag``: the nodes' ``lag_frames`` rule (``node_params.LAG_FRAMES``, without its unset -1)."""
    from legfoot_ros.node_params import LAG_FRAMES, option_type
    return option_type(LAG_FRAMES, what="a whole number of frames")(text)


def add_lag_options(p: argparse.ArgumentParser) -> None:
    """``--filter``, ``--lag-ms`` / ``--lag``, ``--late-ms`` of replay and live."""
    from legfoot_ros.graph import LATE_MS

    from legfoot_ros.node_params import FILTER

    p.add_argument("--filter", choices=FILTER["mode"].choices, default=FILTER["mode"].default,
                   help="the recorded stream's filter: fixed_lag (default; zero phase over a sliding window, --lag-ms "
                        "of delay) or causal (no look-ahead, 53-60 ms of group delay, stamped with the state it "
                        "describes). The controller topic has its own estimate, at once")
    lag = p.add_mutually_exclusive_group()
    lag.add_argument("--lag-ms", type=_milliseconds, default=None, metavar="MS",
                     help=f"fixed_lag lag in ms, whatever the camera rate (default {DEFAULT_LAG_HELP} ms: every "
                          "joint moment within about 1 %% of legfoot process; rounded to whole frames)")
    lag.add_argument("--lag", type=_lag_frames, default=None, metavar="FRAMES", help="fixed_lag lag in frames instead")
    p.add_argument("--late-ms", type=_late_ms, default=LATE_MS, metavar="MS",
                   help=f"a frame published more than MS past its stated delay counts as late: the run then "
                        f"ends with exit status 1, as for losses (default {LATE_MS:g})")


DEFAULT_LAG_HELP = "300"
"""``core.leg.DEFAULT_LAG_MS`` as the help text states it (the parser loads no numba;
test_cli checks the two agree)."""


def lag_text(args: argparse.Namespace) -> str:
    """' (lag 300 ms)' / ' (lag 10 frames)' of the console's first line ('' for causal)."""
    if args.filter != "fixed_lag":
        return ""
    return f" (lag {args.lag} frames)" if args.lag is not None else \
        f" (lag {DEFAULT_LAG_HELP if args.lag_ms is None else f'{args.lag_ms:g}'} ms)"


def graph_specs(args: argparse.Namespace, subject: Path, plates: int, with_filter: bool = True,
                recorder: bool = True, legs: dict[str, Path] | None = None) -> dict[str, tuple[str, dict, str]]:
    """The filter, dynamics (with ``legs``: one per leg) and recorder nodes of a run (replay or
    live) reading force plates 1..``plates`` (``graph.replay_nodes``, the definitions
    ``launch/legfoot.launch.py`` uses too): name -> (module, parameters, namespace). The
    recorder says it is ready once it hears the outputs of ``graph.recorded_outputs``."""
    return {n.name: (n.module, n.parameters, n.namespace)
            for n in _replay_nodes(args, subject, plates, with_filter, recorder, legs) if n.name != "source"}


def _replay_nodes(args: argparse.Namespace, subject: Path, plates: int, with_filter: bool, recorder: bool,
                  legs: dict[str, Path] | None = None):
    from legfoot_ros.graph import replay_nodes

    return replay_nodes(input_path=getattr(args, "input", ""), markers=args.markers, subject=subject, plates=plates,
                        out=args.out, filter_mode=args.filter, lag_frames=args.lag, lag_ms=args.lag_ms,
                        late_ms=args.late_ms, rate=getattr(args, "rate", 1.0),
                        static=getattr(args, "static", None), filter_in="node" if with_filter else "dynamics",
                        recorder=recorder, rrd=not args.no_rrd, loop_for_s=getattr(args, "loop_for", None),
                        namespace=args.namespace, legs=legs, marker_units=getattr(args, "marker_units", None),
                        overwrite=getattr(args, "overwrite", False))


def cmd_replay(args: argparse.Namespace) -> int:
    refused = subject_overrides_error(args, "legfoot replay")
    if refused:
        from legfoot_ros.cli import UsageError
        raise UsageError(refused)
    if not args.rate > 0:
        raise LegfootError(f"--rate: expected a positive rate factor, got {args.rate}")
    if args.loop_for is not None and not (math.isfinite(args.loop_for) and args.loop_for > 0):
        raise LegfootError(f"--loop-for: expected a positive number of seconds, got {args.loop_for}")
    if not args.input.exists():
        raise LegfootError(f"{args.input}: no such file or recording")
    with hold_cpu_latency(args.cpu_latency_us):  # first: a refused request stops the run before anything starts
        return _replay(args)


def read_input_plates(path: Path, marker_units: str | None = None):
    """The force plates of the replay's input (``adapters.plate_inventory.input_plates``)."""
    from legfoot_ros.adapters.plate_inventory import input_plates
    try:
        return input_plates(path, marker_units=marker_units)
    except (ValueError, OSError) as exc:  # the readers' errors name the file and what is wrong
        raise LegfootError(f"{path}: cannot read its force plates: {exc}") from exc


def _play_source(graph: Graph, watch, source_params: dict, env: dict, logs: Path, stages: tuple[str, ...],
                 dynamics: tuple[str, ...] = ("dynamics",)) -> None:
    """Start the marker source (it waits for its subscribers, here or on other hosts), wait
    until it has played INPUT, then for each dynamics node's done message (here or elsewhere;
    ``dynamics``: their names, one per leg with both legs)."""
    source_log = logs / "source.log"
    src = _start("marker_source", {**source_params, "timing_path": logs / "source_timing.npy"}, env, source_log,
                 namespace=graph.namespace)
    graph.procs["source"], graph.pids["source"] = src, src.pid  # stopped with the graph if the run is interrupted
    graph.write_pids()
    while src.poll() is None:
        graph.respawn_dead(stages)
        watch.spin(0.05)
    if src.returncode != 0:
        raise LegfootError(f"marker source failed (exit {src.returncode}); see {source_log}")
    # every frame out of the dynamics node: it says done (its latched done topic) once it
    # has all the filter's frames
    for name in dynamics:
        if watch.wait_done(name, 60.0, between=lambda: graph.respawn_dead(stages)) is None:
            where = logs / f"{name}.log" if name in stages else "the dynamics node's host"
            print(f"legfoot replay: warning: the {name.replace('_', ' ')} node did not say done on its done topic; "
                  f"see {where}", file=sys.stderr)


def _stop_source_first(graph: Graph, watch, dynamics: tuple[str, ...], timeout_s: float = 10.0) -> None:
    """An interrupted replay: SIGINT the source (it sends its done message with the frames it
    played), then wait a little for each dynamics node's done, so the frames its lag holds are
    published and recorded before the graph stops."""
    src = graph.procs.get("source")
    if src is None or src.poll() is not None:
        return
    os.killpg(src.pid, signal.SIGINT)
    try:
        src.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return
    for name in dynamics:
        if name in graph.procs:
            watch.wait_done(name, timeout_s)


def _await_remote_source(args: argparse.Namespace, graph: Graph, watch, stages: tuple[str, ...],
                         local: tuple[str, ...], stops: StopSignals) -> None:
    """No source here (``--nodes``): run until the dynamics node (here or elsewhere) says done,
    a stop signal (here the expected end: no interruption) or ``--duration``."""
    end = None if args.duration is None else time.monotonic() + args.duration
    print(f"legfoot replay: {', '.join(local)} up; waiting for the source on another host (ROS_DOMAIN_ID "
          f"{graph.env.get('ROS_DOMAIN_ID', '0')}) until the dynamics node says done"
          + (f" or {args.duration:g} s" if end else "") + "; Ctrl-C to stop", flush=True)
    watch.interrupt = None
    while stops.signum is None and (end is None or time.monotonic() < end) and "dynamics" not in watch.done:
        graph.respawn_dead(stages)
        watch.spin(0.05)
    if "dynamics" not in watch.done:
        print("legfoot replay: warning: stopped before the dynamics node said done", file=sys.stderr)


def _replay(args: argparse.Namespace) -> int:
    inventory = read_input_plates(args.input, args.marker_units)
    plates = choose_plates(args.plates, inventory, "legfoot replay")
    graph_names = [n.name for n in _replay_nodes(args, "", plates, args.filter_in == "node", not args.no_recorder)]
    local = chosen_nodes(args.nodes, graph_names, "legfoot replay",
                         {"filter": "--filter-in dynamics filters inside the dynamics node (no filter node)",
                          "recorder": "--no-recorder runs the graph without one"})
    if args.duration is not None and "source" in local:
        from legfoot_ros.cli import UsageError
        raise UsageError("legfoot replay: error: --duration: only for --nodes without source (with the source "
                         "here the run ends when it has played INPUT)")
    both = args.side == "both"
    if both and args.nodes is not None:
        raise LegfootError("--side both: not with --nodes yet (both legs' dynamics nodes run on one host)")
    from legfoot_ros.nodes._watch import GraphWatch

    # joined first: DDS discovers the nodes of a run already on the domain while the subject is
    # calibrated (check_no_other_run)
    watch = GraphWatch(node_env(os.environ, is_partial(args)), namespace=args.namespace,
                       legs=("right", "left") if both else ())
    try:
        with StopSignals() as stops:
            return _replay_run(args, watch, stops, inventory, plates, local)
    finally:
        watch.close()


def _replay_run(args: argparse.Namespace, watch, stops: StopSignals, inventory, plates: int,
                local: tuple[str, ...]) -> int:
    """The replay once its inputs are checked: the graph run with ``watch`` (joined) while
    ``stops`` catches the stop signals; the summary; the exit status (128 + the signal's number
    when one interrupted the source's play)."""
    out: Path = args.out
    both = args.side == "both"
    prepared = prepare_run(args, subject_needed="dynamics" in local and not both)
    if prepared is None:
        return 1
    subject, env, logs = prepared
    legs = calibrate_legs(args) if both else {}
    if both:
        for side, path in legs.items():
            check_input_side(argparse.Namespace(**{**vars(args), "side": side}), path)
    elif "dynamics" in local and (args.subject is not None or args.static is not None):
        check_input_side(args, subject)
    nodes = _replay_nodes(args, subject or "", plates, args.filter_in == "node", not args.no_recorder, legs or None)
    specs = {n.name: (n.module, n.parameters, n.namespace) for n in nodes
             if n.name != "source" and (n.name in local or n.name.startswith("dynamics_"))}
    source_params = next(n.parameters for n in nodes if n.name == "source")
    roles = (*specs, *(("source",) if "source" in local else ()))
    # the whole graph here: a legfoot node of any role on the domain is another run's (a filter node
    # of another run would feed our recorder); with --nodes the others may be this run's, elsewhere
    check_no_other_run(watch, NODE_ROLES if args.nodes is None else roles, env)
    graph = Graph(specs, env, logs, args.namespace)
    t0 = time.perf_counter()
    stages = tuple(n for n in specs if n.startswith("dynamics") or n == "filter")
    watch.on_ready.append(source_plates_check(plates, inventory.count, "legfoot replay"))
    watch.interrupt = stops.check  # a stop signal ends the wait under way
    try:
        stops.check()
        graph.start_all()
        # each node says on its ready topic when it is up and hears what it must (the dynamics
        # node the filter, the recorder the filter's and dynamics node's outputs)
        watch.wait_ready(graph.procs, logs,
                         warn=lambda text: print(f"legfoot replay: warning: {text}", file=sys.stderr),
                         progress=lambda text: print(f"legfoot replay: {text}", file=sys.stderr, flush=True))
        absent = {} if args.nodes is not None else {r: -1 for r in ("filter", "recorder") if r not in graph.pids}
        check_no_other_run(watch, roles, env, {**graph.pids, **({"source": -1} if "source" in local else {}), **absent})
        if "source" in local:
            _play_source(graph, watch, source_params, env, logs, stages,
                         tuple(f"dynamics_{side}" for side in legs) or ("dynamics",))
        else:
            _await_remote_source(args, graph, watch, stages, local, stops)
    except RunInterrupted:
        # stopped as at the end: the source says done with what it played, the stages flush what
        # they hold (their lag), then the graph stops; the summary says what was played
        watch.interrupt = None
        _stop_source_first(graph, watch, tuple(f"dynamics_{side}" for side in legs) or ("dynamics",))
    finally:
        watch.interrupt = None
        graph.stop_all()
    interrupted = stops.name if "source" in local else None  # without the source here a signal is the end
    elapsed = time.perf_counter() - t0

    def load(name: str) -> dict:
        path = out / name
        return json.loads(path.read_text()) if path.exists() else {}

    summary = {"input": str(args.input), "rate": args.rate, "loop_for_s": args.loop_for, "filter": args.filter,
               "lag_frames": args.lag, "lag_ms": args.lag_ms, "late_ms": args.late_ms,
               "plates": {"read": plates, "in_input": inventory.count, "loaded": list(inventory.loaded or []),
                          "requested": args.plates},
               "filter_in": args.filter_in, "nodes": list(local), "cpu_latency_us": args.cpu_latency_us,
               "elapsed_s": round(elapsed, 3), "restarts": graph.restarts, "stopped_by": stops.name,
               "interrupted": interrupted is not None,
               "source_node": load("source_summary.json"), "filter_node": load("filter_summary.json"),
               "recorder_node": load("recorder_summary.json")}
    recording = out / ("recording" if "recorder" in specs else "no-recorder")
    rows = dynamics_rows(summary, legs, logs, recording, load)
    # the launcher's findings (side, calibration), then the dynamics nodes' not already said (by code)
    said = [w.to_dict() for w in args.warnings]
    summary["warnings"] = said + [w for _, d, _ in rows for w in d.get("warnings", [])
                                  if w["code"] not in {x["code"] for x in said}]
    from legfoot_ros.losses import graph_late, graph_losses, input_faults_of, late_line, loss_lines
    summary["losses"], summary["input_faults"] = graph_losses(summary), input_faults_of(summary)
    summary["late"] = graph_late(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"legfoot replay: {args.input} at {args.rate:g}x, filter {args.filter}" + lag_text(args))
    print(f"  source    frames {summary['source_node'].get('marker_frames')}  plates {plates} read of "
          f"{inventory.count}" + (f" (loaded: {', '.join(map(str, inventory.loaded))})" if inventory.loaded else ""))
    if summary["filter_node"]:
        print(f"  filter    frames in {summary['filter_node'].get('frames_in')}  out "
              f"{summary['filter_node'].get('frames_out')}")
    print_dynamics_rows(rows, graph.restarts)
    wrote = ([out / "recording"] if "recorder" in local else []) + [out / "summary.json"] + \
        ([out / "legfoot.rrd"] if "recorder" in local and not args.no_rrd else [])
    print(f"  wrote     {', '.join(map(str, wrote))}")
    for line in loss_lines(summary):
        print(line)
    print(late_line(summary))
    for w in summary["warnings"][len(args.warnings):]:  # the launcher's own were printed as they came
        print(f"legfoot replay: warning [{w['code']}]: {w['message']}", file=sys.stderr)
    if interrupted is not None:
        print(f"legfoot replay: stopped by {interrupted} before the end of {args.input}: the graph was stopped as at "
              f"the end; {out / 'summary.json'} and the recording hold what was played", file=sys.stderr)
        return 128 + int(stops.signum)
    if summary["losses"]:
        print(f"legfoot replay: error: the run lost what it was given ({'; '.join(summary['losses'])}); see "
              f"{out / 'summary.json'} 'losses'", file=sys.stderr)
        return 1
    if summary["late"]:
        print(f"legfoot replay: error: the graph did not keep real time ({'; '.join(summary['late'])}); see "
              f"{out / 'summary.json'} 'late'", file=sys.stderr)
        return 1
    return 0
