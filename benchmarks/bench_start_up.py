"""Start-up of the node processes (issue #24 point 4: a node up within 1 s of the process start).

For each node of the package (the console scripts ``legfoot_dynamics``, ``legfoot_filter``,
``legfoot_marker_source``, ``legfoot_recorder``, ``legfoot_orthosis_controller``), ``--runs``
times, each a new process: the time from ``Popen`` to its readiness on ROS as a launcher sees it,
heard by a listener node of this process made before the node starts (discovery included):

* *first*: the first ``/legfoot/<role>/ready`` document heard (``wire.ready_text``, latched:
  a listener that discovers the node late hears only the newest one; the dynamics and filter
  nodes say ``warming_up`` before they load their kernels);
* *up*: the first document with ``ready`` true, or ``state`` ``up`` (start-up done, ``waiting_for``
  inputs that have no publisher here: the recorder with the launcher's ``ready_when_matched``);
* *ready*: the first with ``ready`` true, if it comes (``-`` when the node waits for inputs);
* *pub*: when the node published its first document (*1st pub*) and that *up* document (noted in
  the node process by the wrapper below, on the shared monotonic clock; not the heard sample's
  source timestamp: keep last 1 and the nodes' 1 s heartbeat make that the newest re-publication):
  *up* minus *pub* is the delivery to the listener (discovery, when it was not discovered yet).

The listener is a new one (a DDS participant of its own) made just before each node starts, as a
launcher makes its watch node before its nodes; ``--persistent-listener``: one for all runs, each run
at a random moment of its life (a node joining a graph whose launcher has been up a while, e.g. a
respawned node). Either way *up* - *pub* is sometimes ~3 s (*late*: the runs where it is over 1 s):
with Fast DDS 2.14 and LOCALHOST discovery the node's documents reach the listener once the node has
heard the listener's participant announcement, its first quick ones or then one every 3 s (Fast
DDS' default period; measured: a 0.3 s period on the listener alone brought *up* - *pub* under
~0.6 s, on the node nothing).

The orthosis controller publishes no ready document: its *up* is the moment the listener sees its
last publisher (``/orthosis/ankle_torque_command/stamped``, made at the end of its constructor).
Each node gets the parameters ``run.graph.replay_nodes`` gives a replay of
``bags/synthetic_walk.tsv`` (markers ``legfoot_synthetic``, 2 plates, the filter node too; the
source waits for its subscribers, so it does not play), in ``/legfoot``, started as
``run.runner`` starts a node (a session of its own, stop signals blocked until its main takes
them, the parent-death signal, ``run_env``), then stopped with SIGINT and waited for.

Whether numba was imported: each node runs its console script (``runpy``) in a ``python -c``
wrapper that installs an atexit hook printing ``'numba' in sys.modules`` on stderr (at the end of
the process: the node's whole life up to the SIGINT) and a ``sys.meta_path`` finder that notes the
first ``import numba`` (when, and the innermost legfoot_ros frame that asked). The dynamics node
runs a second time per round with ``LEGFOOT_KERNELS=jit`` (numba's JIT fallback on a warm cache),
interleaved with the normal runs. Floors: ``python -c "import rclpy"`` (to its exit), and a
minimal rclpy node publishing one latched document (heard as the nodes' are).

A round of every case is run first and not counted (it writes the bytecode and numba's cache).
``PYTHONDONTWRITEBYTECODE`` is removed from the nodes' environment. Discovery on this machine only
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), ``ROS_DOMAIN_ID`` ``--domain`` (default 117:
outside 1-101, the test suite's, so that a suite running meanwhile and this never meet).

    .venv/bin/python benchmarks/bench_start_up.py                 # 5 runs of each
    .venv/bin/python benchmarks/bench_start_up.py --runs 3 --json
    .venv/bin/python benchmarks/bench_start_up.py --importtime    # + one run each under -X importtime
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
BIN = Path(sys.executable).parent
"""The venv's bin: the console scripts."""
WALK = ROOT / "bags" / "synthetic_walk.tsv"
STATIC = ROOT / "bags" / "synthetic_static.tsv"
MARKERS = "legfoot_synthetic"
TARGET_S = 1.0
"""Issue #24 point 4: a node up within 1 s of the process start."""
TAG = "bench_start_up:"
PUB_TAG = "bench_start_up published:"
CONTROLLER_LAST_TOPIC = "/orthosis/ankle_torque_command/stamped"
FLOOR_TOPIC = "/bench_start_up/floor/ready"  # the floor node's own, not a topic of the wire contract
LATE_S = 1.0
"""A document heard more than this after it was published waited for discovery (*late*)."""
ANNOUNCEMENT_PERIOD_S = 3.0
"""Fast DDS' default period of a participant's announcements once its first few are sent."""

WRAPPER = f"""\
import atexit, json, sys, time
_t = time.monotonic()
_seen = {{}}
class _Spy:
    @staticmethod
    def find_spec(name, path=None, target=None):
        if name == "numba" and not _seen:
            import traceback
            mine = [f for f in traceback.extract_stack()[:-1] if "legfoot_ros" in f.filename]
            _seen.update(at=time.monotonic(),
                         by=f"{{mine[-1].filename.rsplit('legfoot_ros', 1)[-1]}}:{{mine[-1].lineno}}" if mine else "")
        return None
sys.meta_path.insert(0, _Spy)
def _say():
    print({TAG!r}, json.dumps(dict(started=_t, numba="numba" in sys.modules, numba_at=_seen.get("at"),
                                   numba_by=_seen.get("by"))), file=sys.stderr, flush=True)
atexit.register(_say)
from legfoot_ros.nodes import _ready
_update = _ready.Readiness.update
def _noted_update(self):
    before = self._text
    _update(self)
    if self._text is not before:
        print({PUB_TAG!r}, json.dumps(dict(at=time.monotonic(), doc=json.loads(self._text))), file=sys.stderr,
              flush=True)
_ready.Readiness.update = _noted_update
import runpy
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""
"""Runs the console script ``argv[1]`` (its arguments after it) as ``python SCRIPT`` would, says on stderr
at exit when the interpreter reached this code, whether numba was imported, when and from where, and
when the node publishes a new ready document (``Readiness.update`` noted: the heard sample's source
timestamp may be a later heartbeat's, as keep last 1 keeps only the newest)."""

FLOOR_NODE = f"""\
import json, os, signal
stop = []
signal.signal(signal.SIGINT, lambda *_: stop.append(1))
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node("legfoot_bench_floor")
qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
pub = node.create_publisher(String, {FLOOR_TOPIC!r}, qos)
pub.publish(String(data=json.dumps(dict(pid=os.getpid(), ready=True, state="up"))))
while not stop:
    rclpy.spin_once(node, timeout_sec=0.1)
node.destroy_node()
rclpy.shutdown()
"""
"""The floor of a node: rclpy, one node, one latched document (the contract's QoS), spinning."""


class BenchError(RuntimeError):
    """A run did not give what the benchmark needs (says what was expected and what came)."""


@dataclass
class Case:
    """One thing started ``--runs`` times: ``name`` (and ``mode``: aot, jit, floor), ``argv``,
    ``topic`` (its ready document; None: ``graph_topic``'s publisher, or the process's exit)."""

    name: str
    mode: str
    argv: list[str]
    topic: str | None = None
    graph_topic: str | None = None
    env: dict[str, str] = field(default_factory=dict)
    node: bool = True
    """A legfoot node: started with its stop signals blocked (its main takes them) and wrapped."""
    fresh_out: bool = False
    """The recorder: a new out directory each run."""


def _param(value: object) -> str:
    from legfoot_ros.run.runner import _param as runner_param

    return runner_param(value)


def make_cases(work: Path) -> list[Case]:
    """The cases, parameters as ``graph.replay_nodes`` gives them (the launcher's)."""
    from legfoot_ros import wire
    from legfoot_ros.run.graph import replay_nodes

    subject = work / "subject.yaml"
    done = subprocess.run([sys.executable, "-m", "legfoot_ros.cli", "calibrate", str(STATIC), "--markers", MARKERS,
                           "--side", "right", "--out", str(subject)], cwd=ROOT, env=_pythonpath(dict(os.environ)),
                          capture_output=True, text=True)
    if done.returncode != 0 or not subject.exists():
        raise BenchError(f"legfoot calibrate: expected {subject}, got status {done.returncode}: {done.stderr[-800:]}")
    specs = {s.name: s for s in replay_nodes(input_path=WALK, markers=MARKERS, subject=subject, plates=2,
                                             out=work / "out", filter_in="node")}
    (work / "out").mkdir(exist_ok=True)

    def node_case(name: str, script: str, role: str | None, params: dict, mode: str = "aot", **kw) -> Case:
        argv = [str(BIN / script), "--ros-args", "-r", f"__ns:={wire.NAMESPACE}"]
        for k, v in params.items():
            argv += ["-p", f"{k}:={_param(v)}"]
        return Case(name, mode, argv, wire.ready_topic(role) if role else None, **kw)

    dyn = specs["dynamics"].parameters
    return [
        Case("python -c 'import rclpy'", "floor", [sys.executable, "-c", "import rclpy"], node=False),
        Case("rclpy node, 1 latched msg", "floor", [sys.executable, "-c", FLOOR_NODE], FLOOR_TOPIC, node=False),
        node_case("dynamics", "legfoot_dynamics", "dynamics", dyn),
        node_case("dynamics", "legfoot_dynamics", "dynamics", dyn, mode="jit", env={"LEGFOOT_KERNELS": "jit"}),
        node_case("filter", "legfoot_filter", "filter", specs["filter"].parameters),
        node_case("marker_source", "legfoot_marker_source", "source", specs["source"].parameters),
        node_case("recorder", "legfoot_recorder", "recorder", specs["recorder"].parameters, fresh_out=True),
        node_case("orthosis_controller", "legfoot_orthosis_controller", None, {}, graph_topic=CONTROLLER_LAST_TOPIC),
    ]


def _pythonpath(env: dict[str, str]) -> dict[str, str]:
    """``env`` with this checkout first on the path (the nodes import its package, not the venv's
    editable install) and bytecode written (``PYTHONDONTWRITEBYTECODE`` costs ~0.3 s a process)."""
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


class Listener:
    """A node of this process hearing the ready documents (and the graph) of the cases, in a context
    (a DDS participant) of its own."""

    def __init__(self, topics: list[str]) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String

        from legfoot_ros.nodes import _qos

        self.rclpy, self.context = rclpy, Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("legfoot_bench_start_up", context=self.context)
        self.heard: list[tuple[float, str, dict, int]] = []
        """(monotonic s, topic, document, source timestamp ns) of every document heard."""
        for topic in topics:
            self.node.create_subscription(String, topic, lambda msg, info, t=topic: self._on(t, msg, info),
                                          _qos.latched())
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on(self, topic: str, msg, info) -> None:
        now = time.monotonic()
        try:
            doc = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(doc, dict):
            self.heard.append((now, topic, doc, int(info.get("source_timestamp", 0))))

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.005, max(0.0, end - time.monotonic())))

    def publishers(self, topic: str) -> int:
        return self.node.count_publishers(topic)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def run_once(case: Case, listener: Listener | None, env: dict[str, str], work: Path, index: int,
             timeout_s: float, importtime: bool = False) -> dict:
    """One process of ``case``: its times (s from Popen) and what its wrapper said."""
    from legfoot_ros.nodes._parent import LAUNCHER_PID_ENV, node_preexec

    argv = list(case.argv)
    if case.fresh_out:
        argv = [a.replace(str(work / "out"), str(work / f"rec_{index}")) for a in argv]  # out, rrd
    if case.node:
        argv = [sys.executable, *(["-X", "importtime"] if importtime else []), "-c", WRAPPER, *argv]
        env = {**env, **case.env, LAUNCHER_PID_ENV: str(os.getpid())}
    elif importtime:
        argv = [argv[0], "-X", "importtime", *argv[1:]]
    if case.graph_topic and listener is not None:  # the previous run's publisher gone from the graph first
        end = time.monotonic() + 10.0
        while listener.publishers(case.graph_topic) and time.monotonic() < end:
            listener.spin(0.05)
    log_path = work / f"log_{case.name.split()[0]}_{case.mode}_{index}.txt"
    seen_before = len(listener.heard) if listener is not None else 0
    with open(log_path, "w") as log:
        t0_wall = time.time_ns()
        t0 = time.monotonic()
        proc = subprocess.Popen(argv, env=env, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True, preexec_fn=node_preexec(block=case.node) if case.node else None)
    row: dict = {"first_s": None, "first_state": None, "up_s": None, "up_pub_s": None, "first_pub_s": None,
                 "ready_s": None, "waiting_for": None}
    try:
        if listener is None:  # to its exit
            proc.wait(timeout=timeout_s)
            row["exit_s"] = time.monotonic() - t0
        else:
            end = t0 + timeout_s
            while time.monotonic() < end:
                listener.spin(0.005)
                if case.topic is None:
                    if listener.publishers(case.graph_topic or "") > 0:
                        row["up_s"] = time.monotonic() - t0
                        break
                else:
                    for now, topic, doc, stamp in listener.heard[seen_before:]:
                        if topic != case.topic or doc.get("pid") != proc.pid:
                            continue
                        state = doc.get("state")
                        if row["first_s"] is None:
                            row["first_s"], row["first_state"] = now - t0, state
                        if row["up_s"] is None and (doc.get("ready") is True or state == "up"):
                            row["up_s"] = now - t0
                            if not case.node:  # published once: its source timestamp (a node's: its wrapper's note)
                                row["up_pub_s"] = (stamp - t0_wall) * 1e-9 if stamp else None
                            row["up_state"] = state
                            row["warm_up_s"] = doc.get("warm_up_s")
                            row["waiting_for"] = len(doc.get("waiting_for") or [])
                        if doc.get("ready") is True and row["ready_s"] is None:
                            row["ready_s"] = now - t0
                    seen_before = len(listener.heard)
                    # no publisher of the inputs it waits for runs here: it is as ready as it gets
                    if row["ready_s"] is not None or (row["up_s"] is not None and row["waiting_for"]):
                        break
                if proc.poll() is not None:
                    break
            if row["up_s"] is None:
                raise BenchError(f"{case.name} ({case.mode}): expected it up within {timeout_s:g} s, got "
                                 f"{'exit status ' + str(proc.returncode) if proc.poll() is not None else 'nothing'}"
                                 f"; log {log_path}:\n{log_path.read_text()[-1500:]}")
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
                row["killed"] = True
    row["returncode"] = proc.returncode
    text = log_path.read_text(errors="replace")
    for line in text.splitlines():
        if line.startswith(PUB_TAG):
            try:
                said = json.loads(line[len(PUB_TAG):])
            except ValueError:
                continue
            doc = said["doc"]
            if row.get("first_pub_s") is None:
                row["first_pub_s"], row["first_pub_state"] = said["at"] - t0, doc.get("state")
            if row.get("up_pub_s") is None and (doc.get("ready") is True or doc.get("state") == "up"):
                row["up_pub_s"] = said["at"] - t0
        elif line.startswith(TAG):
            try:
                said = json.loads(line[len(TAG):])
            except ValueError:
                continue
            row["main_s"] = said["started"] - t0
            row["numba"] = said["numba"]
            row["numba_at_s"] = None if said["numba_at"] is None else said["numba_at"] - t0
            row["numba_by"] = said["numba_by"]
    if importtime:
        row["imports"] = _top_imports(text)
    return row


def _top_imports(text: str, n: int = 8) -> dict:
    """What ``-X importtime`` says (s): ``total`` (every module's own time), ``legfoot_ros`` (the
    package's modules' own time) and ``packages``, the ``n`` top-level packages (other than
    legfoot_ros) with the largest cumulative time at their first import (they nest: rclpy's
    includes what rclpy imports first)."""
    total = own = 0.0
    packages: dict[str, float] = {}
    for line in text.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        self_us, cumulative_us, name = line[len("import time:"):].split("|", 2)
        if not self_us.strip().isdigit():
            continue  # the header
        name = name.strip()
        total += int(self_us) * 1e-6
        if name.startswith("legfoot_ros"):
            own += int(self_us) * 1e-6
        elif "." not in name and not name.startswith("_"):
            packages[name] = max(packages.get(name, 0.0), int(cumulative_us) * 1e-6)
    top = sorted(packages.items(), key=lambda kv: -kv[1])[:n]
    return {"total_s": total, "legfoot_ros_s": own, "packages": top}


def _stats(values: list[float | None]) -> dict | None:
    got = [v for v in values if v is not None]
    if not got:
        return None
    return {"median_s": statistics.median(got), "min_s": min(got), "max_s": max(got), "n": len(got)}


def summarize(case: Case, rows: list[dict]) -> dict:
    numba = {r["numba"] for r in rows if "numba" in r}
    by = sorted({r["numba_by"] for r in rows if r.get("numba_by")})
    return {"name": case.name, "mode": case.mode, "runs": len(rows),
            **{k: _stats([r.get(f"{k}_s") for r in rows])
               for k in ("exit", "main", "first", "first_pub", "up", "up_pub", "ready", "warm_up", "numba_at")},
            "first_states": sorted({str(r["first_state"]) for r in rows if r.get("first_state")}),
            "up_states": sorted({str(r["up_state"]) for r in rows if r.get("up_state")}),
            "numba": numba.pop() if len(numba) == 1 else ("mixed" if numba else None),
            "late": sum(1 for r in rows if r.get("up_pub_s") is not None and r["up_s"] - r["up_pub_s"] > LATE_S),
            "numba_by": by, "exits": sorted({r["returncode"] for r in rows}),
            "killed": sum(bool(r.get("killed")) for r in rows), "rows": rows}


def _cell(s: dict | None) -> str:
    return "-" if s is None else f"{s['median_s']:.3f}"


def _span(s: dict | None) -> str:
    return "-" if s is None else f"{s['median_s']:.3f} [{s['min_s']:.3f}-{s['max_s']:.3f}]"


def print_table(results: list[dict], runs: int, listener: str) -> None:
    print(f"node start-up, s from Popen: median [min-max] of {runs} runs each (a noisy machine: read the medians); "
          f"{os.cpu_count()} CPUs, ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}, LOCALHOST; listener: "
          + ("one for all runs, up a while" if listener == "persistent" else "a new one just before each node"))
    head = (f"{'node':<26} {'mode':<5} {'main':>5} {'1stpub':>6} {'first':>5} {'up pub (node)':>19} "
            f"{'up heard (listener)':>19} {'late':>4} {'ready':>5} {'warm':>5} {'numba':>5}  first heard -> up state")
    print(head)
    print("-" * len(head))
    for r in results:
        if r["first_states"] or r["up_states"]:
            states = f"{','.join(r['first_states'])} -> {','.join(r['up_states'])}"
        elif r["exit"] is not None:
            states = "(heard: its exit)"
        else:
            states = "(no ready doc: heard = its last publisher seen)"
        numba = {True: "yes", False: "no", None: "-"}.get(r["numba"], str(r["numba"]))
        late = f"{r['late']}/{r['runs']}" if r["up_pub"] is not None else "-"
        print(f"{r['name']:<26} {r['mode']:<5} {_cell(r['main']):>5} {_cell(r['first_pub']):>6} {_cell(r['first']):>5} "
              f"{_span(r['up_pub']):>19} {_span(r['up'] or r['exit']):>19} {late:>4} {_cell(r['ready']):>5} "
              f"{_cell(r['warm_up']):>5} {numba:>5}  {states}")
    print("main: the wrapper's first line runs (interpreter, site); 1stpub: the node publishes its first ready "
          "document; first: the first one heard; up: its first document ready, or state up waiting for inputs (pub: "
          "published, heard: by the listener); late: runs heard > 1 s after published (discovery); ready: ready "
          "true heard; warm: the document's warm_up_s (kernels loaded, first frames run); numba: in sys.modules at "
          "exit")
    for r in results:
        if r["exits"] != [0] or r["killed"]:
            print(f"  {r['name']} ({r['mode']}): exit statuses {r['exits']} after SIGINT, {r['killed']} killed")
        if r["numba_by"]:
            print(f"  {r['name']} ({r['mode']}): numba first imported at {_cell(r['numba_at'])} s by "
                  f"legfoot_ros{', '.join(r['numba_by'])}")
    nodes = [r for r in results if r["mode"] == "aot"]
    for what, key in (("published by the node (pub)", "up_pub"), ("heard by the listener (up: a launcher's view, "
                                                                  "discovery included)", "up")):
        have = [r for r in nodes if r[key] is not None]
        slow = [f"{r['name']} {r[key]['median_s']:.3f} s" for r in have if r[key]["median_s"] > TARGET_S]
        print(f"target (issue #24 point 4), up within {TARGET_S:g} s of the process start, {what}, median: "
              + (f"met by all {len(have)}" if not slow else f"not met by {', '.join(slow)}")
              + f" (of {', '.join(r['name'] for r in have)})")
    for r in results:
        run = r.get("importtime_run")
        if run:
            imp = run["imports"]
            when = (f"published at {run['up_pub_s']:.3f}" if run["up_pub_s"] is not None
                    else f"heard at {run['up_s']:.3f}")
            print(f"  -X importtime, {r['name']} ({r['mode']}, one run, slowed by it: up {when} s): imports "
                  f"{imp['total_s']:.3f} s, legfoot_ros's own {imp['legfoot_ros_s']:.3f} s; cumulative: "
                  + ", ".join(f"{k} {v:.3f}" for k, v in imp["packages"]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="processes per node and mode (default 5)")
    ap.add_argument("--domain", type=int, default=117, help="ROS_DOMAIN_ID of the runs (default 117)")
    ap.add_argument("--timeout", type=float, default=120.0, help="s a process may take to be up (default 120)")
    ap.add_argument("--importtime", action="store_true",
                    help="also one run of each under python -X importtime: its slowest top-level imports")
    ap.add_argument("--persistent-listener", action="store_true",
                    help="one listener for all runs, a random 0-3 s after its start (a node joining a graph whose "
                         "launcher has been up a while: a respawned node), not a new one made just before each node")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args()
    if args.runs < 1 or not 0 < args.domain <= 232:
        ap.error("expected --runs >= 1 and --domain 1-232")
    info = time.get_clock_info("monotonic")
    if "CLOCK_MONOTONIC" not in info.implementation:
        raise BenchError(f"monotonic: expected clock_gettime(CLOCK_MONOTONIC) (shared by the processes), "
                         f"got {info.implementation}")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    os.environ.pop("ROS_DISCOVERY_SERVER", None)
    from legfoot_ros.run.runner import run_env

    env = _pythonpath(run_env(dict(os.environ), partial=False))
    with tempfile.TemporaryDirectory(prefix="legfoot_bench_start_up_") as tmp:
        work = Path(tmp)
        cases = make_cases(work)
        topics = sorted({c.topic for c in cases if c.topic})
        shared = Listener(topics) if args.persistent_listener else None
        pause = random.Random(args.runs)

        def timed(c: Case, i: int, importtime: bool = False) -> dict:
            if c.topic is None and c.graph_topic is None:  # to its exit
                return run_once(c, None, env, work, i, args.timeout, importtime)
            if shared is not None:  # at a random phase of its 3 s announcements (else the runs lock onto them)
                shared.spin(pause.uniform(0.0, ANNOUNCEMENT_PERIOD_S))
            listener = shared or Listener(topics)  # a launcher's: made just before the node starts
            try:
                return run_once(c, listener, env, work, i, args.timeout, importtime)
            finally:
                if listener is not shared:
                    listener.close()

        try:
            warm = {f"{c.name} {c.mode}": timed(c, -1) for c in cases}  # bytecode, numba's cache: not counted
            rows: list[list[dict]] = [[] for _ in cases]
            for i in range(args.runs):  # interleaved: each round starts every case once
                for k, c in enumerate(cases):
                    rows[k].append(timed(c, i))
            results = [summarize(c, r) for c, r in zip(cases, rows)]
            if args.importtime:
                for c, r in zip(cases, results):
                    if c.node:
                        r["importtime_run"] = timed(c, 1000, importtime=True)
        finally:
            if shared is not None:
                shared.close()
    listener = "persistent" if args.persistent_listener else "fresh"
    if args.json:
        print(json.dumps({"runs": args.runs, "domain": args.domain, "cpus": os.cpu_count(), "target_s": TARGET_S,
                          "listener": listener, "warm_up": warm, "results": results}, indent=2))
    else:
        print_table(results, args.runs, listener)
    return 0


if __name__ == "__main__":
    sys.exit(main())
