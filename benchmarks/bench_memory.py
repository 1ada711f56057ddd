"""Memory of the streaming nodes over a long replay (the brief: flat over hours of frames), on demand.

Makes a synthetic walking trial of ``--seconds`` at ``--rate`` Hz (``legfoot synth``), plays it
in real time through ``legfoot replay`` (four nodes and the recorder, separate processes, this
machine only) and samples each node's resident memory (``VmRSS`` of ``/proc/<pid>/status``, the
pids from ``DIR/logs/pids.json``) every ``--every`` seconds while the trial plays. Prints, per
node, the RSS once the stream runs (after the first fifth), at the end, and the slope over the
second half of the stream in MB per minute: a bounded node shows ~0 (its rings and queues are
full by then); a per-frame leak shows as a steady slope.

    .venv/bin/python benchmarks/bench_memory.py                    # 300 Hz, 110 s
    .venv/bin/python benchmarks/bench_memory.py --loop-minutes 15  # the 110 s trial again and again
    .venv/bin/python benchmarks/bench_memory.py --rate 1000 --seconds 60 --filter-in dynamics
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LEGFOOT = [sys.executable, "-m", "legfoot_ros.cli"]


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def sample_rss(proc: subprocess.Popen, pids_path: Path, every_s: float,
               samples: dict[str, list[tuple[float, float]]], t0: float) -> None:
    """Until ``proc`` ends, every ``every_s`` the RSS (MB) of each node in ``pids_path`` (the
    launcher's DIR/logs/pids.json) into ``samples``: node -> [(s since ``t0``, MB)]."""
    while proc.poll() is None:
        time.sleep(every_s)
        try:
            pids = json.loads(pids_path.read_text())
        except (OSError, ValueError):
            continue
        for node, pid in pids.items():
            mb = rss_mb(int(pid))
            if mb is not None:
                samples.setdefault(node, []).append((time.monotonic() - t0, mb))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rate", type=int, default=300, help="camera rate, Hz (default 300)")
    ap.add_argument("--seconds", type=float, default=110.0,
                    help="trial length, s (default and most 110: legfoot synth makes 3 to 100 gait cycles of 1.1 s)")
    ap.add_argument("--loop-minutes", type=float, default=0.0,
                    help="play the trial again and again for this long (legfoot replay --loop-for; default: once)")
    ap.add_argument("--every", type=float, default=2.0, help="sampling period, s (default 2)")
    ap.add_argument("--filter-in", choices=("node", "dynamics"), default="node")
    ap.add_argument("--work", type=Path, default=None, help="working directory (default: a temporary one)")
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    work = args.work or Path(tempfile.mkdtemp(prefix="legfoot_bench_memory_"))
    cycles = max(3, math.ceil(args.seconds / 1.1 - 1e-9))
    if cycles > 100:
        ap.error(f"--seconds: expected at most 110 s (100 gait cycles of legfoot synth), got {args.seconds:g}")
    trial = work / f"synth_{args.rate}_{cycles}"
    if not (trial / "synthetic_walk.tsv").exists():
        subprocess.run([*LEGFOOT, "synth", "--out", str(trial), "--cycles", str(cycles), "--rate", str(args.rate)],
                       check=True, stdout=subprocess.DEVNULL)
    out = work / "replay"
    cmd = [*LEGFOOT, "replay", str(trial / "synthetic_walk.tsv"), "--markers", "legfoot_synthetic", "--static",
           str(trial / "synthetic_static.tsv"), "--out", str(out), "--lag", str(max(1, round(0.1 * args.rate))),
           "--no-rrd", "--filter-in", args.filter_in] + (
               ["--loop-for", str(60.0 * args.loop_minutes)] if args.loop_minutes > 0 else [])
    samples: dict[str, list[tuple[float, float]]] = {}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    try:
        sample_rss(proc, out / "logs" / "pids.json", args.every, samples, t0)
    finally:
        if proc.poll() is None:
            proc.kill()
    doc = json.loads((out / "summary.json").read_text())
    print(f"memory of the graph's nodes: {args.rate} Hz, {cycles * 1.1:.0f} s trial"
          + (f" played {doc['source_node'].get('passes')} times ({args.loop_minutes:g} min)" if args.loop_minutes > 0 else "")
          + f", filter in {args.filter_in}, recorder on; frames {doc['source_node'].get('marker_frames')}, "
          f"missing {doc['frames_missing']['frames']}")
    print(f"  {'node':<10} {'samples':>7} {'RSS streaming':>14} {'RSS end':>9} {'slope, 2nd half':>16}")
    for node, rows in sorted(samples.items()):
        t, mb = np.array(rows).T
        if len(t) < 6:
            continue
        # the stream: from the source's first sample on; the last samples are the shutdown
        start = t[0] + 0.2 * (t[-1] - t[0])
        half = t >= t[0] + 0.5 * (t[-1] - t[0])
        slope = np.polyfit(t[half] / 60.0, mb[half], 1)[0] if half.sum() >= 3 else float("nan")
        print(f"  {node:<10} {len(t):7d} {np.interp(start, t, mb):11.1f} MB {mb[-1]:6.1f} MB {slope:+11.2f} MB/min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
