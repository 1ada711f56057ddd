"""Peak memory of ``legfoot process`` on a long trial (issue #23 point 7: a 10-minute 300 Hz trial
took 2.41 GB), on demand.

Makes a synthetic walking trial of ``--minutes`` at ``--rate`` Hz (``files.synth.synthetic_trial``,
both legs, two plates at 1000 Hz; written as QTM TSV like ``legfoot synth``) and its static
trial, then runs ``legfoot process`` on it as a new process, once per output set (``--variants``):
``all`` (the defaults: results, report, recording, rerun file), ``core`` (``--no-report --no-rrd
--no-recording``). Prints, per variant, the peak resident memory (``ru_maxrss``) of the
``legfoot`` process and of its children (the rerun writer), the wall time, and the frames.

    .venv/bin/python benchmarks/bench_process_memory.py                 # 10 min at 300 Hz
    .venv/bin/python benchmarks/bench_process_memory.py --minutes 2 --json
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RUN = """
import json, resource, sys
from legfoot_ros.cli import main
code = main(sys.argv[1:])
print(json.dumps({"code": code, "self_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "children_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}))
"""

VARIANTS = {"all": [], "core": ["--no-report", "--no-rrd", "--no-recording"]}


def make_trial(folder: Path, minutes: float, rate_hz: float) -> tuple[Path, Path, int]:
    """The walk and static TSVs of a synthetic trial of ``minutes`` at ``rate_hz`` in ``folder``."""
    from legfoot_ros.files.synth import CYCLE_S, STATIC_NAME, WALK_NAME, _write_tsv, synthetic_static, synthetic_trial

    cycles = max(3, math.ceil(minutes * 60.0 / CYCLE_S))
    trial = synthetic_trial(cycles=cycles, rate_hz=rate_hz)
    _write_tsv(trial, folder / f"{WALK_NAME}.tsv")
    _write_tsv(synthetic_static(rate_hz=rate_hz), folder / f"{STATIC_NAME}.tsv")
    return folder / f"{WALK_NAME}.tsv", folder / f"{STATIC_NAME}.tsv", len(trial.markers.time_s)


def run(walk: Path, static: Path, out: Path, extra: list[str]) -> dict:
    argv = ["process", str(walk), "--markers", "legfoot_synthetic", "--static", str(static), "--out", str(out),
            *extra]
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", RUN, *argv], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    lines = done.stdout.strip().splitlines()
    if done.returncode != 0 or not lines:
        raise SystemExit(f"legfoot process failed ({done.returncode}): {done.stderr.strip()[-2000:]}")
    doc = json.loads(lines[-1])
    if doc["code"] != 0:
        raise SystemExit(f"legfoot process exit {doc['code']}: {done.stderr.strip()[-2000:]}")
    return {"peak_rss_mb": round(doc["self_mb"], 1), "children_peak_rss_mb": round(doc["children_mb"], 1),
            "wall_s": round(wall, 1)}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=10.0, help="trial length in minutes (default 10)")
    p.add_argument("--rate", type=float, default=300.0, help="marker rate in Hz (default 300)")
    p.add_argument("--variants", default="core,all", help="comma list of: " + ", ".join(VARIANTS))
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="legfoot-mem-") as tmp:
        folder = Path(tmp)
        t0 = time.perf_counter()
        walk, static, frames = make_trial(folder, args.minutes, args.rate)
        made = time.perf_counter() - t0
        result = {"minutes": args.minutes, "rate_hz": args.rate, "frames": frames, "trial_mb":
                  round(walk.stat().st_size / 2**20, 1), "make_s": round(made, 1), "variants": {}}
        for name in args.variants.split(","):
            result["variants"][name] = run(walk, static, folder / f"out_{name}", VARIANTS[name])
            if not args.json:
                v = result["variants"][name]
                print(f"{name:5s} {frames} frames ({args.minutes:g} min at {args.rate:g} Hz): peak RSS "
                      f"{v['peak_rss_mb']:.0f} MB (children {v['children_peak_rss_mb']:.0f} MB), {v['wall_s']:.1f} s",
                      flush=True)
    if args.json:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
