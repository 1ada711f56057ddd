"""Latency and throughput of the node graph (issue #4, section 5), on demand.

For each camera rate it makes a synthetic walking trial (``legfoot synth``: markers at that
rate, plates at 1000 Hz) and plays it in real time through ``legfoot replay`` (source, filter
in ``fixed_lag``, dynamics, and the recorder unless ``--no-recorder``), as separate processes
on Fast DDS (this machine only), then reads the summary:

* processing latency: a source frame's publish to the dynamics node's publish of the joint state
  that needed it (the filter's configured lag and the derivative frame excluded), median / p99;
* end-to-end delay: a frame's publish to its joint state's publish (lags included);
* frames in and out of every node, frames missing from the output, restarts.

    .venv/bin/python benchmarks/bench_graph.py                    # 100 and 300 Hz, 10 s each
    .venv/bin/python benchmarks/bench_graph.py --rates 1000 --seconds 60 --no-recorder
    .venv/bin/python benchmarks/bench_graph.py --json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LEGFOOT = [sys.executable, "-m", "legfoot_ros.cli"]


def run(rate_hz: int, seconds: float, lag_ms: float, recorder: bool, work: Path, filter_in: str = "node",
        cpu_latency_us: int | None = None) -> dict:
    cycles = max(3, math.ceil(seconds / 1.1))
    trial = work / f"synth_{rate_hz}_{cycles}"
    if not (trial / "synthetic_walk.tsv").exists():
        subprocess.run([*LEGFOOT, "synth", "--out", str(trial), "--cycles", str(cycles), "--rate", str(rate_hz)],
                       check=True, stdout=subprocess.DEVNULL)
    lag = max(1, round(lag_ms * 1e-3 * rate_hz))
    out = work / f"replay_{rate_hz}_{'rec' if recorder else 'norec'}_{filter_in}"
    cmd = [*LEGFOOT, "replay", str(trial / "synthetic_walk.tsv"), "--markers",
           str(ROOT / "config" / "markers" / "legfoot_synthetic.yaml"), "--static", str(trial / "synthetic_static.tsv"),
           "--out", str(out), "--lag", str(lag), "--no-rrd", "--filter-in", filter_in] + ([] if recorder else ["--no-recorder"])
    if cpu_latency_us is not None:
        cmd += ["--cpu-latency-us", str(cpu_latency_us)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    doc = json.loads((out / "summary.json").read_text())
    lat = doc["latency_ms"].get("dynamics", {})
    flt = doc["latency_ms"].get("filter", {})
    d = doc["dynamics_node"]
    return {"rate_hz": rate_hz, "seconds": round(cycles * 1.1, 1), "recorder": recorder, "filter_in": filter_in,
            "lag_frames": lag,
            "lag_ms": round(1e3 * lag / rate_hz, 1),
            "frames_source": doc["source_node"].get("marker_frames"),
            "frames_filter_out": doc["filter_node"].get("frames_out"), "frames_dynamics_out": d.get("frames_out"),
            "frames_missing": doc["frames_missing"]["frames"], "restarts": len(doc["restarts"]),
            "source_late_frames": doc["source_node"].get("frames_late"),
            "processing_ms": lat.get("processing"), "filter_processing_ms": flt.get("processing"),
            "end_to_end_ms": lat.get("end_to_end"),
            "recorder_written": (doc.get("recorder_node") or {}).get("messages")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rates", type=int, nargs="+", default=[100, 300], help="camera rates, Hz")
    ap.add_argument("--seconds", type=float, default=10.0, help="trial length per rate, s (default 10)")
    ap.add_argument("--lag-ms", type=float, default=100.0, help="fixed_lag lag, ms (default 100)")
    ap.add_argument("--no-recorder", action="store_true", help="run without the recorder node")
    ap.add_argument("--filter-in", choices=("node", "dynamics"), default="node",
                    help="the filter as its own node (default) or inside the dynamics node")
    ap.add_argument("--work", type=Path, default=None, help="working directory (default: a temporary one)")
    ap.add_argument("--cpu-latency-us", type=int, default=None, metavar="US",
                    help="legfoot replay --cpu-latency-us US (hold the CPUs' wake-up latency; needs root)")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    work = args.work or Path(tempfile.mkdtemp(prefix="legfoot_bench_graph_"))
    work.mkdir(parents=True, exist_ok=True)
    rows = [run(r, args.seconds, args.lag_ms, not args.no_recorder, work, args.filter_in, args.cpu_latency_us)
            for r in args.rates]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"node graph latency (legfoot replay, fixed_lag {args.lag_ms:g} ms, filter in {args.filter_in}, recorder "
          f"{'off' if args.no_recorder else 'on'}; {os.cpu_count()} CPUs; CPU wake-up latency "
          f"{'not bounded' if args.cpu_latency_us is None else f'held at {args.cpu_latency_us} us'})")
    print(f"{'rate':>6} {'frames':>7} {'out':>7} {'missing':>7} {'proc med':>9} {'proc p99':>9} "
          f"{'filt med':>9} {'e2e med':>8} {'e2e p99':>8}")
    for r in rows:
        p, f, e = r["processing_ms"] or {}, r["filter_processing_ms"] or {}, r["end_to_end_ms"] or {}
        print(f"{r['rate_hz']:>4}Hz {r['frames_source']:>7} {r['frames_dynamics_out']:>7} {r['frames_missing']:>7} "
              f"{p.get('median_ms', float('nan')):>7.2f}ms {p.get('p99_ms', float('nan')):>7.2f}ms "
              f"{f.get('median_ms', float('nan')):>7.2f}ms {e.get('median_ms', float('nan')):>6.1f}ms "
              f"{e.get('p99_ms', float('nan')):>6.1f}ms")
    print("proc: source publish -> joint state publish, lags excluded; filt: source -> filtered markers; "
          "e2e: lags included")
    return 0


if __name__ == "__main__":
    sys.exit(main())
