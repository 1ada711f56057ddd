"""Whole-trial throughput of ``legfoot process`` on the shared real trials (issue #3, section 7).

Run:  .venv/bin/python benchmarks/bench_process.py [--json] [--repeats N]

For every shared trial: reading the file, the pipeline (markers, gaps, filters, calibration,
drivers, plates, events, inverse dynamics) and writing results.csv + summary.json, timed in
one process after a warm-up (interpreter start and the kernels' load excluded), as frames
per second of the trial's marker frames. The recording and the report figures are timed
separately. Target: >= 5,000 frames/s for the full pipeline. Then ``legfoot process`` as a whole
new process (one trial, one leg, with and without report and recording, and on numba's JIT
fallback; the imports alone; target 1.0 s with everything, issue #24),
and visits of the three chiba trials and of 12 (4 copies of each, in a temporary directory) on 1
and on 2 workers (issue #13: one trial <= 1.5 s, N trials close to N / jobs times one).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from legfoot_ros.files.marker_maps import load_marker_map  # noqa: E402
from legfoot_ros.outputs.process_outputs import write_results_csv, write_summary  # noqa: E402
from legfoot_ros.files.trials import read_trial  # noqa: E402
from legfoot_ros.core.pipeline import process_trial  # noqa: E402

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TRIALS = [
    ("chiba_msfoot/walkNorm_NP1023a03.c3d", "right", "chiba_msfoot", None, {}),
    ("chiba_msfoot/walkNorm_NP1023a04.c3d", "right", "chiba_msfoot", None, {}),
    ("chiba_msfoot/walkNorm_NP1001a16.c3d", "right", "chiba_msfoot", None, {}),
    ("rehazenter_2014001/2014001_C1_01.c3d", "right", "rehazenter_2014001", "rehazenter_2014001/2014001_ST.c3d", {}),
    ("opensim_gait2354/subject01_walk1.trc", "right", "opensim_gait2354", "opensim_gait2354/subject01_static.trc",
     {"mass_kg": 72.6, "height_m": 1.80}),
]


def run_once(rel: str, side: str, mmap: str, static: str | None, subject: dict, out: Path) -> dict:
    t0 = time.perf_counter()
    trial = read_trial(DATA / rel)
    st = read_trial(DATA / static) if static else None
    t1 = time.perf_counter()
    subj = {**trial.subject, **subject}
    r = process_trial(trial, load_marker_map(mmap), side, mass_kg=subj["mass_kg"], height_m=subj["height_m"], static=st)
    t2 = time.perf_counter()
    write_results_csv(r, out / "results.csv")
    write_summary(r, out / "summary.json")
    t3 = time.perf_counter()
    from legfoot_ros.outputs.process_recording import write_process_recording
    write_process_recording(r, trial, out / "recording")
    t4 = time.perf_counter()
    return {"frames": len(r.time_s), "read_s": t1 - t0, "pipeline_s": t2 - t1, "write_s": t3 - t2,
            "recording_s": t4 - t3, **{f"stage_{k}": v for k, v in r.timing_s.items()}}


def whole_process(argv: list[str], out: Path, repeats: int, **extra_env: str) -> float:
    """Median wall time (s) of ``legfoot ARGV --out OUT`` as a new process (interpreter start,
    imports, the kernels' load, report and recording included); ``extra_env`` e.g.
    ``LEGFOOT_KERNELS="jit"`` for numba's JIT fallback."""
    import shutil
    import statistics
    import subprocess

    # as on a user's machine after the first run: bytecode cached (a session may set
    # PYTHONDONTWRITEBYTECODE, which makes every start compile the package's sources again)
    env = {**{k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}, **extra_env}
    times = []
    for k in range(repeats + 1):  # the first run writes the bytecode and is not timed
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "legfoot_ros.cli", *argv, "--out", str(out)], check=True, env=env,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if k:
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def import_time() -> float:
    """Wall time (s) of a new process that imports what ``legfoot process`` loads and exits."""
    import subprocess

    code = ("import legfoot_ros.cli.process, legfoot_ros.core.pipeline, legfoot_ros.outputs.process_outputs, "
            "legfoot_ros.outputs.process_recording, legfoot_ros.outputs.process_report")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
    return time.perf_counter() - t0


def report_ms(out: Path, repeats: int) -> dict[str, float]:
    """Best in-process wall time (ms) of the report of the first trial, one leg (the spatiotemporal
    page and ``write_legs_report``: ``write_process_report``) and its report.html, per figure format, and
    strides.csv with cycles.csv."""
    from legfoot_ros.outputs.process_report import write_process_report

    rel, side, mmap, _, subject = TRIALS[0]
    trial = read_trial(DATA / rel)
    subj = {**trial.subject, **subject}
    r = process_trial(trial, load_marker_map(mmap), side, mass_kg=subj["mass_kg"], height_m=subj["height_m"])
    from legfoot_ros.outputs.lab_files import write_lab_tables
    from legfoot_ros.outputs.process_report import write_process_document

    best = {}
    for fmt in ("svg", "png"):
        times, docs = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            write_process_report(r, out / f"report_{fmt}", figure_format=fmt)
            t1 = time.perf_counter()
            write_process_document([r], out / f"report_{fmt}.html", out / f"report_{fmt}", figure_format=fmt)
            times.append(t1 - t0)
            docs.append(time.perf_counter() - t1)
        best[fmt] = 1e3 * min(times)
        best[f"{fmt}_document"] = 1e3 * min(docs)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        write_lab_tables([r], out / "lab")
        times.append(time.perf_counter() - t0)
    best["strides_and_cycles_csv"] = 1e3 * min(times)
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--repeats", type=int, default=3, help="timed passes over the trials (best is kept)")
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        print(f"shared data not found at {DATA}", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        run_once(*TRIALS[0], out)  # warm-up: numba kernels, imports
        best: dict[str, dict] = {}
        for _ in range(args.repeats):
            for spec in TRIALS:
                res = run_once(*spec, out)
                core = res["read_s"] + res["pipeline_s"] + res["write_s"]
                if spec[0] not in best or core < best[spec[0]]["full_s"]:
                    best[spec[0]] = {**res, "full_s": core}
        report = report_ms(out, args.repeats)
        chiba = str(DATA / "chiba_msfoot")
        visit = out / "visit12"  # a 12-trial visit: 4 copies of each chiba trial, in the temporary directory
        visit.mkdir()
        for k in range(4):
            for trial in sorted((DATA / "chiba_msfoot").glob("*.c3d")):
                shutil.copyfile(trial, visit / f"{trial.stem}_{k + 1}.c3d")
        one = [str(DATA / TRIALS[0][0]), "--markers", "chiba_msfoot", "--side", "right"]
        whole = {"one_leg_s": whole_process(["process", *one], out / "w1", args.repeats),
                 "one_leg_jit_s": whole_process(["process", *one], out / "w1j", args.repeats, LEGFOOT_KERNELS="jit"),
                 "one_leg_no_rrd_s": whole_process(["process", *one, "--no-rrd"], out / "w1b", args.repeats),
                 "one_leg_no_report_no_recording_s": whole_process(["process", *one, "--no-report", "--no-recording"],
                                                                   out / "w2", args.repeats),
                 "one_leg_results_only_s": whole_process(["process", *one, "--no-report", "--no-recording", "--no-rrd"],
                                                         out / "w2b", args.repeats),
                 "imports_s": import_time(),
                 "visit_3_trials_jobs1_s": whole_process(["process", chiba, "--markers", "chiba_msfoot", "--side",
                                                          "right", "--jobs", "1"], out / "w3", 1),
                 "visit_3_trials_jobs2_s": whole_process(["process", chiba, "--markers", "chiba_msfoot", "--side",
                                                          "right", "--jobs", "2"], out / "w4", 1),
                 "visit_12_trials_jobs1_s": whole_process(["process", str(visit), "--markers", "chiba_msfoot", "--side",
                                                           "right", "--jobs", "1"], out / "w5", 1),
                 "visit_12_trials_jobs2_s": whole_process(["process", str(visit), "--markers", "chiba_msfoot", "--side",
                                                           "right", "--jobs", "2"], out / "w6", 1)}
    frames = sum(b["frames"] for b in best.values())
    full = sum(b["full_s"] for b in best.values())
    pipe = sum(b["pipeline_s"] for b in best.values())
    result = {
        "process_frames_per_s": frames / full,
        "pipeline_only_frames_per_s": frames / pipe,
        "recording_frames_per_s": frames / sum(b["recording_s"] for b in best.values()),
        "frames": frames,
        "whole_process": whole,
        "report_ms": report,
        "trials": {k: {kk: round(vv, 5) if isinstance(vv, float) else vv for kk, vv in v.items()}
                   for k, v in best.items()},
    }
    if args.json:
        print(json.dumps(result))
    else:
        print("legfoot process throughput on the shared trials (best of", args.repeats, "passes)")
        for k, v in best.items():
            print(f"  {k:42s} {v['frames']:5d} frames  read {v['read_s'] * 1e3:6.1f} ms  pipeline "
                  f"{v['pipeline_s'] * 1e3:6.1f} ms  write {v['write_s'] * 1e3:6.1f} ms  recording {v['recording_s'] * 1e3:6.1f} ms")
        print(f"  full (read + pipeline + csv/json): {result['process_frames_per_s']:8.0f} frames/s   (target 5000)")
        print(f"  pipeline only:                     {result['pipeline_only_frames_per_s']:8.0f} frames/s")
        print(f"  recording (MCAP):                  {result['recording_frames_per_s']:8.0f} frames/s")
        print(f"  report svg / png (in process, right leg):  {report['svg']:.0f} / {report['png']:.0f} ms")
        print(f"  report.html of the svg / png pages:        {report['svg_document']:.1f} / {report['png_document']:.1f} ms")
        print(f"  strides.csv and cycles.csv:                {report['strides_and_cycles_csv']:.1f} ms")
        print(f"  whole process, {TRIALS[0][0]} right leg (median of {args.repeats}):")
        from legfoot_ros.core.kernels import compiled

        print(f"    report, recording and rerun file {whole['one_leg_s']:6.2f} s   (target 1.0 s, issue #24; kernels: "
              f"{'built ahead of time' if compiled.mode() == 'aot' else 'JIT: ' + compiled.jit_reason()})")
        print(f"    the same on numba's JIT fallback {whole['one_leg_jit_s']:6.2f} s   (LEGFOOT_KERNELS=jit, numba's cache warm)")
        print(f"    --no-rrd (report and recording)  {whole['one_leg_no_rrd_s']:6.2f} s")
        print(f"    --no-report --no-recording       {whole['one_leg_no_report_no_recording_s']:6.2f} s")
        print(f"    results only (also --no-rrd)     {whole['one_leg_results_only_s']:6.2f} s")
        print(f"    imports alone                    {whole['imports_s']:6.2f} s")
        for n in (3, 12):
            one, two = whole[f"visit_{n}_trials_jobs1_s"], whole[f"visit_{n}_trials_jobs2_s"]
            print(f"  visit of {n:2d} chiba trials (right leg): --jobs 1 {one:.2f} s, --jobs 2 {two:.2f} s (ratio "
                  f"{one / two:.2f}; N x one trial / jobs = {n * whole['one_leg_s'] / 2:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
