"""Does the graph keep real time at lab rates (issue #20)? Runs each setup for a while, recorder on,
and prints frames in and out, late frames by stage, the controller estimate's skipped and
withheld frames, and the age at the controller topic (capture -> a listener's callback on
``/legfoot[/<side>]/joint_states/best_effort``, best effort keep last 1, as a controller sees it).

Setups (``--setups``, comma separated):

* ``replay300``: ``legfoot replay`` of chiba walkNorm_NP1023a03 (150 Hz, 4 plates) at ``--rate 2``
  (300 frames/s), both legs, ``--loop-for`` the duration;
* ``live300``: ``legfoot live`` on the QTM emulator serving the same trial as a 300 Hz capture
  (``qtm-emulator --rate 2 --retime --loop``), both legs, ``--duration`` the duration;
* ``replay1000``: ``legfoot replay`` of a synthetic 1000 Hz trial (``legfoot synth --rate 1000``,
  2 plates), one leg;
* ``replay150``: the chiba trial at its own rate (150 Hz), both legs; ``replay100``: a synthetic
  100 Hz trial, one leg (the controller topic's age at the lower lab rates: the target there is
  2 frame periods + 5 ms median).

    .venv/bin/python benchmarks/bench_realtime.py                       # the 300/1000 Hz setups, 10 min each
    .venv/bin/python benchmarks/bench_realtime.py --setups replay150,replay100 --seconds 120
    .venv/bin/python benchmarks/bench_realtime.py --setups replay300 --seconds 60 [--json]

The listener is a process of its own (``--listen``, started by the benchmark); the age of a
message is its receive time (system clock) minus the wall time its frame was released by the
source (the clock the source states on its ready topic, ``nodes._age``: at ``--rate 2`` a stamp of
trial time is mapped to the wall time it was played at). CPU per node: utime + stime over the run
from /proc (the last sample before it exited). Run it on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
CHIBA = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"
LEGFOOT = [sys.executable, "-m", "legfoot_ros.cli"]
SETUPS = ("replay300", "live300", "replay1000", "replay150", "replay100")
DEFAULT_SETUPS = SETUPS[:3]
CONTROLLER_BOUND_MS = 30.0
"""The issue's p99 target at 300 Hz: ages over this are counted apart in the listener's figures."""


# ------------------------------------------------------------------------------------ the listener

def listen(topics: list[str], out: Path) -> int:
    """Subscribe ``topics`` best effort (a controller's QoS) until SIGINT; write the ages (ms) per topic."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from legfoot_ros import wire
    from legfoot_ros.nodes import _qos
    from legfoot_ros.nodes._age import SourceClock
    from legfoot_ros.nodes.messages import header_of_raw

    rclpy.init()
    node = Node("legfoot_bench_listener")
    clock = SourceClock()
    ages: dict[str, list[float]] = {t: [] for t in topics}
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    def on_ready(msg) -> None:
        try:
            clock.update(wire.parse_ready(msg.data).get("clock"))
        except wire.WireError:
            pass

    def on_joints(topic: str, raw: bytes) -> None:
        now = time.time_ns()
        release = clock.release_ns(header_of_raw(raw)[0], now)
        if release is not None:
            ages[topic].append(1e-6 * (now - release))

    node.create_subscription(String, wire.ready_topic("source"), on_ready, _qos.latched())
    for t in topics:
        node.create_subscription(JointState, t, lambda raw, t=t: on_joints(t, raw), _qos.control(), raw=True)
    ex = EventsExecutor()
    ex.add_node(node)
    while not stop.is_set():
        ex.spin_once(timeout_sec=0.1)
    out.write_text(json.dumps({"ages_ms": ages, "clock_stated": clock.stated, "not_measured": clock.reason}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _stats(ms: list[float]) -> dict:
    v = np.asarray(ms, dtype=float)
    if not v.size:
        return {"received": 0}
    return {"received": int(v.size), "median_ms": round(float(np.median(v)), 2),
            "p99_ms": round(float(np.percentile(v, 99)), 2), "max_ms": round(float(v.max()), 2),
            f"over_{CONTROLLER_BOUND_MS:g}_ms": int((v > CONTROLLER_BOUND_MS).sum())}


# ----------------------------------------------------------------------------------- CPU sampling

class CpuSampler(threading.Thread):
    """utime + stime (s) of the processes named in DIR/logs/pids.json, sampled every second."""

    def __init__(self, out: Path) -> None:
        super().__init__(daemon=True)
        self.pids_file = out / "logs" / "pids.json"
        self.cpu: dict[str, float] = {}
        self.halt = threading.Event()
        self.tick = os.sysconf("SC_CLK_TCK")

    def run(self) -> None:
        while not self.halt.wait(1.0):
            try:
                pids = json.loads(self.pids_file.read_text())
            except (OSError, ValueError):
                continue
            for name, pid in pids.items():
                try:
                    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
                except (OSError, IndexError):
                    continue
                self.cpu[name] = (int(fields[11]) + int(fields[12])) / self.tick


# ---------------------------------------------------------------------------------------- a setup

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _subjects(work: Path) -> list[Path]:
    """Each leg's subject of the chiba trial as ``legfoot replay`` calibrates it without a static
    trial (its quiet stance frame): the trial has no static trial for ``live --static``."""
    import argparse

    from legfoot_ros.cli.replay import calibrate_subject

    out = []
    for side in ("right", "left"):
        path = work / f"subject_{side}.yaml"
        if not path.exists():
            calibrate_subject(argparse.Namespace(static=None, input=CHIBA, markers="chiba_msfoot", side=side,
                                                 mass_kg=None, height_m=None, command="replay", marker_units=None),
                              path)
        out.append(path)
    return out


def run_setup(name: str, seconds: float, work: Path, env: dict) -> dict:
    out = work / name
    legs = ("right", "left") if name in ("replay300", "live300", "replay150") else ()
    from legfoot_ros import wire
    topics = [wire.leg_topic(wire.JOINT_STATES_BEST_EFFORT_TOPIC, s) for s in legs] or \
        [wire.JOINT_STATES_BEST_EFFORT_TOPIC]
    ages_file = work / f"{name}_ages.json"
    listener = subprocess.Popen([sys.executable, __file__, "--listen", ",".join(topics), "--listen-out", str(ages_file)],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    emulator = None
    if name in ("replay300", "replay150"):
        cmd = [*LEGFOOT, "replay", str(CHIBA), "--markers", "chiba_msfoot", "--side", "both",
               "--rate", "2" if name == "replay300" else "1",
               "--loop-for", f"{seconds:g}", "--out", str(out), "--overwrite"]
    elif name == "live300":
        port = _free_port()
        emulator = subprocess.Popen([*LEGFOOT, "qtm-emulator", str(CHIBA), "--port", str(port), "--rate", "2",
                                     "--retime", "--loop", "--markers", "chiba_msfoot"], env=env,
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(2.0)
        subjects = _subjects(work)
        cmd = [*LEGFOOT, "live", "--qtm", f"127.0.0.1:{port}", "--markers", "chiba_msfoot", "--side", "both",
               "--subjects", *map(str, subjects), "--duration", f"{seconds:g}", "--out", str(out), "--overwrite"]
    else:
        hz = "1000" if name == "replay1000" else "100"
        trial = work / f"synth{hz}"
        if not (trial / "synthetic_walk.tsv").exists():
            subprocess.run([*LEGFOOT, "synth", "--rate", hz, "--out", str(trial)], env=env, check=True,
                           stdout=subprocess.DEVNULL)
        cmd = [*LEGFOOT, "replay", str(trial / "synthetic_walk.tsv"), "--markers", "legfoot_synthetic",
               "--static", str(trial / "synthetic_static.tsv"), "--loop-for", f"{seconds:g}", "--out", str(out),
               "--overwrite"]
    sampler = CpuSampler(out)
    sampler.start()
    t0 = time.monotonic()
    run = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.monotonic() - t0
    sampler.halt.set()
    listener.send_signal(signal.SIGINT)
    listener.wait(timeout=30)
    if emulator is not None:
        emulator.terminate()  # SIGTERM: a job started in the background of a script ignores SIGINT
        emulator.wait(timeout=30)
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    heard = json.loads(ages_file.read_text()) if ages_file.exists() else {"ages_ms": {}}
    nodes = [(f"dynamics {s}", summary.get("legs", {}).get(s, {}).get("dynamics_node", {})) for s in legs] or \
        [("dynamics", summary.get("dynamics_node", {}))]
    return {
        "setup": name, "seconds": seconds, "wall_s": round(wall, 1), "exit_status": run.returncode,
        "console_tail": run.stdout.strip().splitlines()[-6:] + run.stderr.strip().splitlines()[-3:],
        "source_frames": (summary.get("source_node") or {}).get("marker_frames"),
        "source_age": (summary.get("source_node") or {}).get("age_at_publish"),
        "losses": summary.get("losses"), "late": summary.get("late"),
        "dynamics": {label: {"frames_in": d.get("frames_in"), "frames_out": d.get("frames_out"),
                             "age_at_publish": d.get("age_at_publish"), "controller": d.get("controller")}
                     for label, d in nodes},
        "controller_topic": {t: _stats(v) for t, v in heard["ages_ms"].items()},
        "cpu_s": {k: round(v, 1) for k, v in sampler.cpu.items()},
    }


def _print(r: dict) -> None:
    print(f"{r['setup']}: {r['seconds']:g} s (wall {r['wall_s']} s), exit {r['exit_status']}; source frames "
          f"{r['source_frames']}; losses {r['losses'] or 'none'}; late {r['late'] or 'none'}")
    for label, d in r["dynamics"].items():
        age, c = d["age_at_publish"] or {}, d["controller"] or {}
        print(f"  {label:<16} frames in {d['frames_in']} out {d['frames_out']}; recorded stream age median "
              f"{age.get('median_ms')} p99 {age.get('p99_ms')} max {age.get('max_ms')} ms (stated "
              f"{age.get('stated_delay_ms')}), late {age.get('frames_late')}")
        ca = c.get("age_at_publish") or {}
        print(f"  {'':<16} controller published {c.get('published')} skipped {c.get('skipped')} withheld "
              f"(over {c.get('max_age_ms')} ms) {c.get('stale')}; age at publish median {ca.get('median_ms')} "
              f"p99 {ca.get('p99_ms')} max {ca.get('max_ms')} ms")
    for topic, s in r["controller_topic"].items():
        print(f"  listener {topic}: {s}")
    print(f"  cpu s: {r['cpu_s']}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--setups", default=",".join(DEFAULT_SETUPS),
                    help=f"comma list of {', '.join(SETUPS)} (default {','.join(DEFAULT_SETUPS)})")
    ap.add_argument("--seconds", type=float, default=600.0, help="length of each run, s (default 600)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--domain", type=int, default=77, help="ROS_DOMAIN_ID of the runs (default 77)")
    ap.add_argument("--work", type=Path, default=None, help="keep the runs' outputs here (default: a temp dir)")
    ap.add_argument("--listen", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--listen-out", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.listen is not None:
        return listen(args.listen.split(","), args.listen_out)
    setups = [s.strip() for s in args.setups.split(",") if s.strip()]
    bad = [s for s in setups if s not in SETUPS]
    if bad:
        ap.error(f"--setups: unknown {bad}; expected some of {list(SETUPS)}")
    if any(s in ("replay300", "live300", "replay150") for s in setups) and not CHIBA.exists():
        print(f"shared data not found: {CHIBA}", file=sys.stderr)
        return 2
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(args.domain))
    work = args.work or Path(tempfile.mkdtemp(prefix="legfoot_bench_rt_"))
    work.mkdir(parents=True, exist_ok=True)
    results = []
    for name in setups:
        r = run_setup(name, args.seconds, work, env)
        results.append(r)
        if not args.json:
            _print(r)
    if args.json:
        print(json.dumps({"results": results, "cpus": os.cpu_count(), "work": str(work)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
