"""``legfoot replay``: play a recording or capture file through the node graph (separate processes).

Starts ``legfoot_dynamics``, ``legfoot_filter`` and ``legfoot_recorder``, then
``legfoot_marker_source`` (which waits until the filter and the recorder are matched, so no frame
is lost to discovery), waits for the source to finish and the graph to drain, stops the nodes
with SIGINT, and writes DIR/summary.json (frames in and out per node, lags, latency) beside
DIR/recording/ (rosbag2 MCAP) and DIR/legfoot.rrd. DDS discovery stays on this machine unless
ROS_AUTOMATIC_DISCOVERY_RANGE is set otherwise in the environment.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from legfoot_ros.core.errors import LegfootError


def add_parsers(sub) -> None:
    p = sub.add_parser("replay", help="play a trial through the node graph (source, filter, dynamics, recorder)",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("input", type=Path, metavar="INPUT", help="rosbag2 recording or capture file (.c3d, .tsv, .trc)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    p.add_argument("--markers", required=True, metavar="MAP", help="marker map (shipped name or YAML)")
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--subject", type=Path, metavar="YAML", help="subject file from 'legfoot calibrate'")
    who.add_argument("--static", type=Path, metavar="STATIC", help="static trial to calibrate from")
    p.add_argument("--side", choices=("right", "left"), default="right", help="leg for --static (default right)")
    p.add_argument("--mass", dest="mass_kg", type=float, metavar="KG", help="body mass for --static, kg")
    p.add_argument("--height", dest="height_m", type=float, metavar="M", help="body height for --static, m")
    p.add_argument("--rate", type=float, default=1.0, metavar="R", help="replay rate factor (1 = real time)")
    p.add_argument("--filter", choices=("causal", "fixed_lag"), default="fixed_lag", help="filter mode")
    p.add_argument("--lag", type=int, default=10, metavar="FRAMES", help="fixed_lag lag in frames (default 10)")
    p.add_argument("--plates", type=int, default=2, metavar="N", help="number of force plates (default 2)")
    p.add_argument("--no-rrd", action="store_true", help="do not write DIR/legfoot.rrd")
    p.set_defaults(handler=cmd_replay)


def _start(module: str, params: dict, env: dict, log: Path) -> subprocess.Popen:
    args = [sys.executable, "-m", f"legfoot_ros.nodes.{module}", "--ros-args"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    return subprocess.Popen(args, env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT, start_new_session=True)


def wait_ready(logs: list[Path], timeout_s: float = 60.0) -> None:
    """Wait until every node log says 'ready' (its subscriptions exist), so that no frame is lost
    to a node still starting (loading its model, importing rclpy)."""
    end = time.monotonic() + timeout_s
    pending = list(logs)
    while pending and time.monotonic() < end:
        pending = [p for p in pending if not (p.exists() and "ready" in p.read_text(errors="replace"))]
        time.sleep(0.1)
    if pending:
        raise LegfootError(f"nodes not ready after {timeout_s:.0f} s: {', '.join(str(p) for p in pending)}")


def cmd_replay(args: argparse.Namespace) -> int:
    if not args.rate > 0:
        raise LegfootError(f"--rate: expected a positive rate factor, got {args.rate}")
    if not args.input.exists():
        raise LegfootError(f"{args.input}: no such file or recording")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    subject = args.subject
    if subject is None:
        from legfoot_ros.cli import main as legfoot
        subject = out / "subject.yaml"
        cal = ["calibrate", str(args.static), "--markers", args.markers, "--side", args.side, "--out", str(subject)]
        if args.mass_kg:
            cal += ["--mass", str(args.mass_kg)]
        if args.height_m:
            cal += ["--height", str(args.height_m)]
        if legfoot(cal) != 0:
            return 1
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 200))
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    nodes = {
        "dynamics": _start("dynamics", {"subject": subject, "plates": args.plates,
                                        "summary_path": out / "dynamics_summary.json"}, env, logs / "dynamics.log"),
        "filter": _start("filter", {"plates": args.plates, "mode": args.filter, "lag_frames": args.lag,
                                    "summary_path": out / "filter_summary.json"}, env, logs / "filter.log"),
        "recorder": _start("recorder", {"out": out, "overwrite": "true",
                                        "rrd": "" if args.no_rrd else out / "legfoot.rrd"}, env, logs / "recorder.log"),
    }
    t0 = time.perf_counter()
    try:
        wait_ready([logs / "dynamics.log", logs / "filter.log"])
        time.sleep(1.0)  # their subscriptions' discovery on loopback
        src = subprocess.run([sys.executable, "-m", "legfoot_ros.nodes.marker_source", "--ros-args",
                              "-p", f"input:={args.input}", "-p", f"markers:={args.markers}", "-p", f"rate:={args.rate}",
                              "-p", "wait_for_subscribers:=2", "-p", "exit_when_done:=true"],
                             env=env, stdout=open(logs / "source.log", "w"), stderr=subprocess.STDOUT)
        if src.returncode != 0:
            raise LegfootError(f"marker source failed (exit {src.returncode}); see {logs / 'source.log'}")
        time.sleep(3.0)  # drain: the graph's last frames and the recorder's queues
    finally:
        for p in nodes.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p in nodes.values():
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
    elapsed = time.perf_counter() - t0

    def load(name: str) -> dict:
        path = out / name
        return json.loads(path.read_text()) if path.exists() else {}

    summary = {"input": str(args.input), "rate": args.rate, "filter": args.filter, "lag_frames": args.lag,
               "elapsed_s": elapsed, "filter_node": load("filter_summary.json"),
               "dynamics_node": load("dynamics_summary.json"), "recorder_node": load("recorder_summary.json")}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    d = summary["dynamics_node"]
    print(f"legfoot replay: {args.input} at {args.rate:g}x, filter {args.filter}")
    print(f"  filter    frames in {summary['filter_node'].get('frames_in')}  out {summary['filter_node'].get('frames_out')}")
    print(f"  dynamics  frames in {d.get('frames_in')}  out {d.get('frames_out')}  joint states {d.get('joint_states_published')}"
          f"  latency median {d.get('latency_ms_median', float('nan')):.1f} ms  p99 {d.get('latency_ms_p99', float('nan')):.1f} ms")
    print(f"  wrote     {out / 'recording'}, {out / 'summary.json'}" + ("" if args.no_rrd else f", {out / 'legfoot.rrd'}"))
    return 0
