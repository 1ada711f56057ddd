"""``legfoot process`` of several trials (a visit): worker processes, one progress bar, a run
summary and a report over every stride of every trial.

Each trial goes to ``DIR/<trial stem>/`` exactly as a one-trial run writes ``DIR/`` (both legs:
``DIR/<stem>/right/``, ``left/``). A trial that fails is recorded with its error in
``DIR/summary.json`` and the run goes on; the exit status is 1 when any failed. ``DIR/report/``
pools every stride of every processed trial per side (mean ± SD).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from legfoot_ros.core.errors import LegfootError


def _out_dirs(paths: list[Path], out: Path) -> list[Path]:
    """``out/<stem>`` per trial, a suffix ``_2``, ``_3`` ... where stems repeat."""
    seen: dict[str, int] = {}
    dirs = []
    for p in paths:
        n = seen.get(p.stem, 0) + 1
        seen[p.stem] = n
        dirs.append(out / (p.stem if n == 1 else f"{p.stem}_{n}"))
    return dirs


def _run(args: argparse.Namespace, path: Path, out: Path, rrd=None) -> dict:
    """One trial in a worker: its outputs in ``out``, and what the run's summary and report need
    (per leg: counts, warnings, the report curves and the body mass). Never raises: an error
    is returned with its kind. ``rrd``: the run's rerun file writer when the trial runs in the
    parent; in a worker the ``.rrd`` columns go back to the parent (``rrd_jobs``)."""
    from legfoot_ros.outputs.process_rrd_writer import RrdJobs
    from legfoot_ros.cli.trial import process_one
    from legfoot_ros.core.guards import InputRefusedError

    t0 = time.perf_counter()
    entry: dict = {"trial": str(path), "out": str(out)}
    jobs = None if args.no_rrd or rrd is not None else RrdJobs()  # a worker: no writer of its own
    try:
        done = process_one(args, path, out, quiet=True, rrd=rrd or jobs)
    except InputRefusedError as exc:
        return {**entry, "status": "refused", "error": str(exc), "wall_s": time.perf_counter() - t0}
    except (LegfootError, OSError) as exc:
        return {**entry, "status": "error", "error": str(exc), "wall_s": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001 - a bug on one trial must not lose the others; its trace is kept
        return {**entry, "status": "error", "error": f"internal error: {type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(), "wall_s": time.perf_counter() - t0}
    from legfoot_ros.outputs.process_report import leg_curves

    legs = {}
    for side, (result, doc) in done["legs"].items():
        legs[side] = {"strides": len(doc["strides"]),
                      "strides_with_kinetics": sum(1 for s in doc["strides"] if s.get("moment_peaks")),
                      "frames": doc["frames"], "frames_with_kinetics": doc["frames_with_kinetics"],
                      "warnings": [w["code"] for w in doc["warnings"]],
                      "curves": leg_curves(result), "mass_kg": result.calibration.anthropometry.subject.mass_kg}
    from legfoot_ros.outputs.visit_tables import trial_sides

    subject = next(iter(done["legs"].values()))[0].calibration.anthropometry.subject
    visit = {"sides": trial_sides({side: r for side, (r, _) in done["legs"].items()}),
             "subject": (path.name, subject.mass_kg, subject.height_m)}
    return {**entry, "status": "ok", "legs": legs, "wall_s": time.perf_counter() - t0, VISIT_KEY: visit,
            **({"rrd_jobs": jobs.jobs} if jobs is not None else {})}


VISIT_KEY = "visit_tables"
"""A worker's entry: what the visit's spatiotemporal table and subjects need (not in the run summary)."""


def process_visit(args: argparse.Namespace, paths: list[Path]) -> int:
    """Process ``paths`` into ``args.out`` on ``args.jobs`` workers (default the CPU count)."""
    from legfoot_ros.outputs.process_rrd_writer import RrdWriter

    t0 = time.perf_counter()
    rrd = None if args.no_rrd else RrdWriter()  # one import of rerun for the run, before the core loads
    try:
        return _visit(args, paths, rrd, t0)
    except BaseException:
        if rrd is not None:
            rrd.close(check=False)
        raise


def _visit(args: argparse.Namespace, paths: list[Path], rrd, t0: float) -> int:
    from legfoot_ros.cli.trial import _Progress

    import legfoot_ros.core.pipeline  # noqa: F401 - once here, not in every worker: numba and the core
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    dirs = _out_dirs(paths, out)
    jobs = min(args.jobs or os.cpu_count() or 1, len(paths))
    show = args.progress or sys.stderr.isatty()
    progress = _Progress(f"legfoot process: {len(paths)} trials on {jobs} workers", enabled=show)
    progress("starting", 0.0)
    done: list[dict] = [{}] * len(paths)
    if jobs == 1:
        for i, (p, d) in enumerate(zip(paths, dirs)):
            done[i] = _run(args, p, d, rrd)
            progress(f"{i + 1}/{len(paths)} trials", (i + 1) / len(paths))
    else:
        # fork: the workers start with the modules and compiled kernels already loaded
        ctx = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else None)
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
            futures = {pool.submit(_run, args, p, d): i for i, (p, d) in enumerate(zip(paths, dirs))}
            for n, fut in enumerate(as_completed(futures), start=1):
                done[futures[fut]] = fut.result()
                for columns, path in done[futures[fut]].pop("rrd_jobs", ()):
                    rrd.submit_columns(columns, path)
                progress(f"{n}/{len(paths)} trials", n / len(paths))
    rrd_error = None
    if rrd is not None:
        try:
            rrd.close()
        except LegfootError as exc:  # a .rrd not written: said, and the run fails
            rrd_error = str(exc)
    ok = [d for d in done if d["status"] == "ok"]
    from legfoot_ros.outputs.lab_files import concatenate_tables
    from legfoot_ros.outputs.visit_tables import visit_spatiotemporal, visit_subjects

    written = [str(out / name) for name in concatenate_tables([Path(d["out"]) for d in ok], out)]
    subjects = visit_subjects([d[VISIT_KEY]["subject"] for d in ok])
    spatiotemporal = visit_spatiotemporal([d[VISIT_KEY]["sides"] for d in ok]) if ok else {}
    if ok and not args.no_report:
        written += _visit_report(args, ok, out, subjects, spatiotemporal)
    summary = {
        "trials": [{k: v for k, v in d.items() if k not in ("legs", VISIT_KEY)}
                   | ({"legs": {s: {k: v for k, v in leg.items() if k not in ("curves", "mass_kg")}
                                for s, leg in d["legs"].items()}} if "legs" in d else {})
                   for d in done],
        "processed": len(ok), "failed": len(done) - len(ok), "jobs": jobs,
        "strides": {side: sum(d["legs"][side]["strides"] for d in ok if side in d["legs"]) for side in ("right", "left")},
        "subjects": [s.to_dict() for s in subjects],
        "spatiotemporal": spatiotemporal,
        "wall_s": time.perf_counter() - t0,
        **({"rrd_error": rrd_error} if rrd_error else {}),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    print(f"legfoot process: {len(ok)} of {len(paths)} trials processed on {jobs} workers in "
          f"{summary['wall_s']:.1f} s")
    for d in done:
        name = Path(d["trial"]).name
        if d["status"] == "ok":
            legs = ", ".join(f"{s} {leg['strides']} strides ({leg['strides_with_kinetics']} with kinetics)"
                             for s, leg in d["legs"].items())
            warned = sorted({w for leg in d["legs"].values() for w in leg["warnings"]})
            print(f"  ok       {name}: {legs}" + (f"; warnings: {', '.join(warned)}" if warned else ""))
        else:
            print(f"  {d['status']:<8} {name}: {d['error']}")
    print(f"  wrote    {out / 'summary.json'}" + "".join(f", {w}" for w in written) + f", {out}/<trial>/")
    for d in done:
        if d["status"] != "ok":
            print(f"legfoot process: {d['status']}: {d['trial']}: {d['error']}", file=sys.stderr)
    if rrd_error:
        print(f"legfoot process: error: {rrd_error}", file=sys.stderr)
    return 0 if len(ok) == len(done) and not rrd_error else 1


def _visit_report(args: argparse.Namespace, ok: list[dict], out: Path, subjects, spatiotemporal: dict) -> list[str]:
    """``out/report/``: the visit's spatiotemporal table (``visit_tables``) and every stride of
    every processed trial, per side, in one report (``report.pool_legs``), each subject's own mass
    in the footnotes; ``out/report.html``, the document of those pages. Returns what was written."""
    import csv
    import warnings

    from legfoot_ros.outputs.lab_files import STRIDES_FILE
    from legfoot_ros.outputs.report import pool_legs, write_legs_report
    from legfoot_ros.outputs.report_document import REPORT_HTML, write_report_html
    from legfoot_ros.outputs.report_figure import write_table
    from legfoot_ros.outputs.visit_tables import mass_note, visit_table
    from legfoot_ros.outputs.process_writer import band_panels

    legs = [leg for d in ok for leg in d["legs"].values()]
    mass = legs[0]["mass_kg"]
    pooled = pool_legs([leg["curves"] for leg in legs], [leg["mass_kg"] for leg in legs], mass)
    table = visit_table(spatiotemporal, subjects, len(ok))
    report = out / "report"
    report.mkdir(parents=True, exist_ok=True)
    pages = [write_table(table, report / "spatiotemporal", args.figure_format)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        pages += write_legs_report(report, pooled, body_mass_kg=mass, title=f"visit: {len(ok)} trials",
                                   normative=band_panels(args.bands, skip_angles=any(  # a trial's angles not scored
                                       "normative_angle_zero" in leg["warnings"] for leg in legs)),
                                   figure_format=args.figure_format, mass_note=mass_note(subjects))
    rows = []
    if (out / STRIDES_FILE).is_file():
        with open(out / STRIDES_FILE, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    notes = [f"{len(ok)} trials: " + ", ".join(Path(d["trial"]).name for d in ok)]
    write_report_html(out / REPORT_HTML, title=f"Visit: {len(ok)} trials", notes=notes, tables=[table], strides=rows,
                      figures=pages[1:])
    return [str(report) + "/", str(out / REPORT_HTML)]
