"""``legfoot calibrate`` and ``legfoot process``: a recorded trial to joint kinetics."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from legfoot_ros.cli_types import (add_marker_units_option, add_overwrite_option, check_output_dir, file_subject_number,
                                  output_path, subject_number, subject_overrides_error)
from legfoot_ros.core.errors import LegfootError


class _Progress:
    """A one-line progress bar on stderr when it is a terminal (or when ``force``)."""

    def __init__(self, label: str, *, enabled: bool) -> None:
        self.label = label
        self.enabled = enabled

    def __call__(self, stage: str, fraction: float) -> None:
        if not self.enabled:
            return
        width = 30
        done = int(round(width * max(0.0, min(1.0, fraction))))
        sys.stderr.write(f"\r{self.label} [{'#' * done}{'.' * (width - done)}] {100 * fraction:3.0f}% {stage:<20}")
        sys.stderr.flush()
        if fraction >= 1.0:
            sys.stderr.write("\n")


class _RrdWriter:
    """A forked child that imports rerun at once (0.4 s, on another core while this process reads
    and processes the trial) and then writes each ``.rrd`` whose columns (``process_rerun.RrdColumns``)
    are sent to it. Where there is no fork, :meth:`submit` writes at once. :meth:`close` waits and
    raises ``LegfootError`` naming the file that could not be written."""

    def __init__(self) -> None:
        self._pid: int | None = None
        if not hasattr(os, "fork"):
            return
        sys.stdout.flush()
        sys.stderr.flush()
        jobs_r, jobs_w = os.pipe()
        done_r, done_w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            os.close(jobs_w)
            os.close(done_r)
            os._exit(_rrd_child(jobs_r, done_w))
        os.close(jobs_r)
        os.close(done_w)
        self._pid, self._jobs, self._done = pid, os.fdopen(jobs_w, "wb"), os.fdopen(done_r, "rb")

    def submit(self, result, path: Path) -> None:
        """Write ``path`` for one processed leg (``ProcessResult``), in the child."""
        from legfoot_ros.adapters.process_rerun import rrd_columns

        self.submit_columns(rrd_columns(result), path)

    def submit_columns(self, columns, path: Path) -> None:
        """Write ``path`` from ``process_rerun.RrdColumns``, in the child."""
        if self._pid is None:  # no fork here
            from legfoot_ros.adapters.rrd_file import log_rrd

            log_rrd(columns, path)
            return
        import pickle

        try:
            pickle.dump((columns, Path(path)), self._jobs, protocol=pickle.HIGHEST_PROTOCOL)
            self._jobs.flush()
        except BrokenPipeError:
            pass  # the child is gone: close() says why

    def close(self, *, check: bool = True) -> None:
        if self._pid is None:
            return
        import pickle

        pid, self._pid = self._pid, None
        try:
            self._jobs.close()
        except BrokenPipeError:
            pass
        try:
            errors = pickle.load(self._done)
        except (EOFError, pickle.UnpicklingError):
            errors = None
        self._done.close()
        _, status = os.waitpid(pid, 0)
        if check and errors:
            raise LegfootError("; ".join(errors))
        if check and (errors is None or status != 0):
            raise LegfootError(f"the rerun file writer process ended with status {status}")


class RrdJobs:
    """Stands in for ``_RrdWriter`` in a visit's worker process: keeps each leg's ``.rrd`` columns
    for the parent, whose one writer child (one import of rerun per run) writes them."""

    def __init__(self) -> None:
        self.jobs: list[tuple[object, Path]] = []

    def submit(self, result, path: Path) -> None:
        from legfoot_ros.adapters.process_rerun import rrd_columns

        self.jobs.append((rrd_columns(result), Path(path)))

    def close(self, *, check: bool = True) -> None:
        pass


def _rrd_child(jobs_fd: int, done_fd: int) -> int:
    """The body of ``_RrdWriter``'s child: write each job's ``.rrd``; send back the errors."""
    import pickle

    errors: list[str] = []
    try:
        from legfoot_ros.adapters import rerun_log  # noqa: F401 - rerun's import, the slow part, before a job comes
        from legfoot_ros.adapters.rrd_file import log_rrd

        with os.fdopen(jobs_fd, "rb") as jobs:
            while True:
                try:
                    columns, path = pickle.load(jobs)
                except EOFError:
                    break
                try:
                    log_rrd(columns, path)
                except Exception as exc:  # noqa: BLE001 - reported to the parent, which names the file
                    errors.append(f"{path}: {type(exc).__name__}: {exc}")
    except BaseException as exc:  # noqa: BLE001
        errors.append(f"the rerun file writer: {type(exc).__name__}: {exc}")
    with os.fdopen(done_fd, "wb") as done:
        pickle.dump(errors, done)
    return 0


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite positive number, got {text!r}")
    return v


def _whole_number(what: str, minimum: int):
    """An argparse type: a whole number of ``what`` >= ``minimum``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number of {what}, got {text!r}") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"expected {minimum} or more {what}, got {v}")
        return v
    return parse


_jobs = _whole_number("worker processes", 1)
_frames = _whole_number("frames", 0)


def _event_labels(text: str) -> dict[str, list[str]]:
    """--event-labels KIND=LABEL,... (``core.file_events.parse_event_labels``)."""
    from legfoot_ros.core.file_events import EventLabelError, parse_event_labels

    try:
        return parse_event_labels(text)
    except EventLabelError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--event-labels: ")) from None


def _add_leg_options(p: argparse.ArgumentParser, *, both: bool = False) -> None:
    """--markers, --side and the subject numbers, shared by calibrate and process (``both``:
    --side both, the default when the map and the trial have both legs)."""
    p.add_argument("--markers", required=True, metavar="MAP",
                   help="marker map: a shipped name (chiba_msfoot, rehazenter_2014001, opensim_gait2354) or a "
                        "YAML file")
    if both:
        p.add_argument("--side", choices=("right", "left", "auto", "both"), default=None,
                       help="which leg; both (the default when the map and the trial have both legs' markers): "
                            "DIR/right/ and DIR/left/ and a report with both; auto: the map's side (right when "
                            "both are mapped). Each side is confirmed by the medial/lateral marker geometry; a side "
                            "the markers contradict is refused")
    else:
        p.add_argument("--side", choices=("right", "left", "auto"), required=True,
                       help="which leg; auto: the map's side (right when both are mapped), confirmed by the medial/"
                            "lateral marker geometry. A side the markers contradict is refused")
    p.add_argument("--mass", dest="mass_kg", type=subject_number("mass_kg"), metavar="KG",
                   help="body mass in kg, 2 to 400 (default: the file's subject data)")
    p.add_argument("--height", dest="height_m", type=subject_number("height_m"), metavar="M",
                   help="body height in m, 0.4 to 2.8 (default: the file's subject data)")
    p.add_argument("--foot-length", dest="foot_length_m", type=subject_number("foot_length_m"), metavar="M",
                   help="foot length in m, 0.05 to 0.5 (default: measured from the markers)")
    add_marker_units_option(p)


def add_parsers(sub) -> None:
    """Register ``calibrate`` and ``process`` on the ``legfoot`` subparsers."""
    p = sub.add_parser("calibrate", help="build a subject model from a static trial",
                       description="Build the subject's model from a static trial: the mean marker pose is the "
                                   "reference pose (all joint angles zero), joints and axes come from the "
                                   "markers (thesis table 5.4), masses and inertias from table 3.18. Writes "
                                   "a subject.yaml that 'legfoot process --subject' reads and that records "
                                   "what was measured and what was assumed.")
    p.add_argument("static", type=Path, metavar="STATIC", help="static trial (.c3d, QTM .tsv or OpenSim .trc)")
    _add_leg_options(p)
    p.add_argument("--vertical-axis", default="auto", metavar="AXIS",
                   help="the lab's vertical: auto (default), x, y, z, or signed (+y, -z ...)")
    p.add_argument("--out", type=output_path, required=True, metavar="FILE", help="subject file to write (YAML)")
    p.set_defaults(handler=cmd_calibrate)

    p = sub.add_parser("process", help="joint angles, moments and reaction forces of a recorded trial",
                       description="Process a recorded walking trial (both legs when the map and the trial "
                                   "have them), or several trials or a folder of them: marker map, gap filling, "
                                   "Butterworth filtering, calibration, joint angles, force plates, inverse "
                                   "dynamics, gait events and strides. Writes DIR/results.csv, "
                                   "DIR/summary.json, DIR/thesis_angles.csv (the thesis's table 5.3/5.5 "
                                   "marker angles for comparison), DIR/strides.csv (one row per stride), "
                                   "DIR/cycles.csv (the curves on 101 points per stride), DIR/recording/ (rosbag2 "
                                   "MCAP), DIR/legfoot.rrd (rerun), DIR/report/ (figures on the gait-cycle axis) and "
                                   "DIR/report.html (one document); both legs: DIR/right/, "
                                   "DIR/left/ and a report of both; several trials: DIR/<trial>/ each and a report "
                                   "over all. Frames without measured markers or without a measured ground load "
                                   "during contact get no kinetics and a quality flag.")
    p.add_argument("trials", type=Path, nargs="+", metavar="TRIAL",
                   help="walking trial(s) (.c3d, QTM .tsv or OpenSim .trc), or a folder of them (a visit): several "
                        "are processed on --jobs worker processes into DIR/<trial>/, with a report over all")
    who = p.add_mutually_exclusive_group()
    who.add_argument("--static", type=Path, metavar="STATIC",
                     help="static trial to calibrate from (else: a quiet stance frame of the trial)")
    who.add_argument("--subject", type=Path, metavar="YAML", help="subject file from 'legfoot calibrate'")
    _add_leg_options(p, both=True)
    p.add_argument("--force-file", action="append", type=Path, default=None, metavar="FILE",
                   help="force file of a QTM .tsv trial (repeat per plate; default: <stem>_f_N.tsv beside it)")
    p.add_argument("--vertical-axis", default="auto", metavar="AXIS",
                   help="the lab's vertical: auto (default), x, y, z, or signed (+y, -z ...)")
    p.add_argument("--marker-cutoff", type=_positive, default=6.0, metavar="HZ",
                   help="marker low-pass cutoff in Hz (default 6, thesis)")
    p.add_argument("--force-cutoff", type=_positive, default=16.0, metavar="HZ",
                   help="force-plate low-pass cutoff in Hz (default 16, thesis)")
    p.add_argument("--max-gap", type=_frames, default=10, metavar="FRAMES",
                   help="longest marker gap filled, in frames (default 10); longer gaps stay gaps")
    p.add_argument("--threshold", type=_positive, default=20.0, metavar="N",
                   help="contact threshold on the vertical force in N for the kinetics (default 20)")
    p.add_argument("--event-threshold", type=_positive, default=None, metavar="N",
                   help="plate gait events: crossings of the unfiltered vertical force at the plate's own rate "
                        "through this threshold in N (default 10: core.events.PLATE_EVENT_THRESHOLD_N)")
    p.add_argument("--events", choices=("auto", "file", "detect"), default="auto",
                   help="which gait events make the strides: file (the trial file's own, e.g. the C3D EVENT "
                        "group), detect (from the plates and the foot markers), auto (default: per foot the "
                        "file's when they make a stride, else detected). The file's are compared with the "
                        "detected ones in summary.json either way")
    p.add_argument("--event-labels", type=_event_labels, default=None, metavar="KIND=LABEL,...",
                   help="the file's event labels per kind, over the marker map's and the defaults (Foot Strike, "
                        "Heel Strike, FS, IC -> IC; Foot Off, Toe Off, FO, TO -> TO): e.g. IC=mFS,TO=mFO,"
                        "ignore=eFS; a kind named here takes only the labels named (case-insensitive, a trailing "
                        "number allowed: 'Foot Strike1')")
    p.add_argument("--out", type=output_path, required=True, metavar="DIR",
                   help="output directory (created if missing; the files this command writes are overwritten)")
    add_overwrite_option(p, "a recording in DIR that another tool wrote (one legfoot wrote is replaced without it)")
    p.add_argument("--no-recording", action="store_true", help="do not write DIR/recording/")
    p.add_argument("--no-report", action="store_true", help="do not write DIR/report/")
    p.add_argument("--no-rrd", action="store_true",
                   help="do not write DIR/legfoot.rrd (rerun: markers, segments, GRF and joint reaction forces as "
                        "arrows, the plots on the capture and the gait-cycle timelines; 'rerun DIR/legfoot.rrd')")
    p.add_argument("--figure-format", choices=("svg", "png", "pdf"), default="svg",
                   help="file format of the report's figures: svg (default, fast: the package's own writer, "
                        "milliseconds a page), png or pdf (through matplotlib: about 1-2 s more a report)")
    p.add_argument("--normative", type=Path, metavar="FILE",
                   help="band file of 'legfoot normative build': drawn grey behind the curves, and the subject's "
                        "curves compared with it in summary.json ('normative')")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when stderr is not a terminal")
    p.add_argument("--jobs", type=_jobs, default=None, metavar="N",
                   help="worker processes for several trials (default: the CPU count)")
    from legfoot_ros.adapters.exports import export_kinds
    p.add_argument("--export", type=export_kinds, default=(), metavar="c3d,opensim",
                   help="also write the results in the lab's formats: c3d, a copy of the C3D trial with the "
                        "outputs added as points (DIR/<stem>_legfoot.c3d, both legs in one file); opensim, "
                        "angles.mot and moments.sto beside each leg's results.csv")
    p.set_defaults(handler=cmd_process)


def _subject_numbers(args: argparse.Namespace, subject: dict, path: Path) -> tuple[float, float]:
    mass = args.mass_kg if args.mass_kg is not None else subject.get("mass_kg")
    height = args.height_m if args.height_m is not None else subject.get("height_m")
    missing = [flag for flag, v in (("--mass", mass), ("--height", height)) if v is None]
    if missing:
        raise LegfootError(f"{path}: the file has no subject {' and '.join(f[2:] for f in missing)}; "
                           f"give {' and '.join(missing)}")
    if args.mass_kg is None:
        mass = file_subject_number(path, "mass_kg", mass)
    if args.height_m is None:
        height = file_subject_number(path, "height_m", height)
    return float(mass), float(height)


def cmd_calibrate(args: argparse.Namespace) -> int:
    """legfoot calibrate STATIC ..."""
    from legfoot_ros.adapters.marker_maps import load_marker_map
    from legfoot_ros.adapters.process_outputs import write_subject
    from legfoot_ros.adapters.readers import read_trial
    from legfoot_ros.core.calibration import reference_pose
    from legfoot_ros.core.protocol import apply_marker_map

    from legfoot_ros.pipeline import leg_calibration, select_side

    mmap = load_marker_map(args.markers)
    static = read_trial(args.static, vertical_axis=args.vertical_axis, marker_units=args.marker_units)
    mass, height = _subject_numbers(args, static.subject, args.static)
    args.side, side_warnings = select_side(static, mmap, args.side, static=static)
    cal = leg_calibration(static, mmap, args.side, mass_kg=mass, height_m=height, foot_length_m=args.foot_length_m,
                          static=static)
    pm = apply_marker_map(static.markers, mmap, args.side, static=static.markers, source=str(args.static))
    print_warnings("legfoot calibrate", side_warnings + cal.warnings)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_subject(cal, reference_pose(pm, None), marker_map=mmap.name, static=True, path=args.out)
    print(f"legfoot calibrate: {args.side} leg, {mass:g} kg, {height:g} m, foot {cal.anthropometry.subject.foot_length_m:.3f} m")
    print(f"  measured: {', '.join(cal.measured)}")
    print(f"  assumed:  {', '.join(cal.assumed)}")
    print(f"  wrote {args.out}")
    return 0


def cmd_process(args: argparse.Namespace) -> int:
    """legfoot process TRIAL [TRIAL ... | FOLDER] ..."""
    refused = subject_overrides_error(args, "legfoot process")
    if refused:
        from legfoot_ros.cli import UsageError
        raise UsageError(refused)
    check_output_dir(args.out, "legfoot process", overwrite=args.overwrite, replace_own=True,
                     find_recordings=not args.no_recording)
    args.bands = args.band_conditions = None
    if args.normative is not None:
        from legfoot_ros.adapters.normative_file import band_conditions, read_bands
        args.bands, band_doc = read_bands(args.normative)
        args.band_conditions = band_conditions(band_doc, args.normative)
    paths = trial_paths(args.trials, static=args.static)
    if len(paths) == 1 and (not args.trials[0].is_dir() or _is_recording(args.trials[0])):
        process_one(args, paths[0], args.out, quiet=False)
        return 0
    from legfoot_ros.cli_visit import process_visit
    return process_visit(args, paths)


TRIAL_SUFFIXES = (".c3d", ".tsv", ".trc")


def _is_recording(path: Path) -> bool:
    from legfoot_ros.adapters.readers import is_recording
    return is_recording(path)


def trial_paths(given: list[Path], *, static: Path | None = None) -> list[Path]:
    """The trials of ``given`` (files, or folders: their .c3d, .tsv and .trc files, sorted, without
    QTM force files ``*_f_<n>.tsv`` and the ``--static`` file), each once."""
    import re

    out: list[Path] = []
    skip = {static.resolve()} if static is not None else set()
    for g in given:
        if g.is_dir() and not _is_recording(g):
            found = sorted(p for p in g.iterdir() if p.is_file() and p.suffix.lower() in TRIAL_SUFFIXES
                           and not re.search(r"_f_\d+\.tsv$", p.name, re.IGNORECASE) and p.resolve() not in skip)
            if not found:
                raise LegfootError(f"{g}: no trial files (.c3d, .tsv, .trc) in the folder")
            out += found
        else:
            out.append(g)
    seen: set[Path] = set()
    unique = []
    for p in out:
        if p.resolve() not in seen:
            seen.add(p.resolve())
            unique.append(p)
    return unique


def process_one(args: argparse.Namespace, path: Path, out: Path, *, quiet: bool,
                rrd: _RrdWriter | RrdJobs | None = None) -> dict:
    """One trial into ``out``: its legs (``--side``), their files, and with both legs the
    both-legs summary and report. Returns {"legs": {side: (ProcessResult, summary)}}. ``rrd``:
    the rerun file writer to use (the caller closes it); by default a new one (forked before the
    compiled core loads), unless --no-rrd, closed here."""
    t_start = time.perf_counter()
    if rrd is not None or args.no_rrd:
        return _process_trial(args, path, out, rrd, t_start, quiet=quiet)
    own = _RrdWriter()
    try:
        legs = _process_trial(args, path, out, own, t_start, quiet=quiet)
    except BaseException:
        own.close(check=False)
        raise
    own.close()
    return legs


def _process_trial(args: argparse.Namespace, path: Path, out: Path, rrd: _RrdWriter | RrdJobs | None, t_start: float, *,
                   quiet: bool) -> dict:
    from legfoot_ros.adapters.marker_maps import load_marker_map
    from legfoot_ros.adapters.process_outputs import read_subject
    from legfoot_ros.adapters.readers import read_trial
    from legfoot_ros.core.events import PLATE_EVENT_THRESHOLD_N
    from legfoot_ros.pipeline import ProcessOptions, legs_in_trial, trial_events

    mmap = load_marker_map(args.markers)
    trial = read_trial(path, force_files=args.force_file, vertical_axis=args.vertical_axis,
                       marker_units=args.marker_units)
    t_read = time.perf_counter()
    calibration = None
    static = None
    side = args.side
    if args.subject is not None:
        calibration, doc = read_subject(args.subject)
        subject_side = calibration.anthropometry.subject.side
        if side == "both":
            raise LegfootError(f"{args.subject}: a subject file holds one leg's model (the {subject_side} leg); "
                               f"give --side {subject_side}, or --static for both legs")
        if side in (None, "auto"):  # the subject file's leg, checked against the trial's geometry below
            side = subject_side
        mass, height = calibration.anthropometry.subject.mass_kg, calibration.anthropometry.subject.height_m
    else:
        if args.static is not None:
            static = read_trial(args.static, vertical_axis=args.vertical_axis, marker_units=args.marker_units)
        mass, height = _subject_numbers(args, trial.subject, path)
    if side is None:
        side = "both" if len(legs_in_trial(trial, mmap, static=static)) == 2 else "auto"
    options = ProcessOptions(args.marker_cutoff, args.force_cutoff, args.max_gap, args.threshold,
                             events=args.events, event_labels=args.event_labels,
                             event_threshold_n=PLATE_EVENT_THRESHOLD_N if args.event_threshold is None
                             else args.event_threshold)
    if side != "both":
        result, doc = _process_leg(args, path, trial, mmap, side, static, calibration, options, mass, height, out,
                                   t_read, t_start, quiet=quiet, rrd=rrd)
        return {"legs": {result.side: (result, doc)}}
    legs = legs_in_trial(trial, mmap, static=static)
    if len(legs) < 2:
        raise LegfootError(f"{path}: --side both: the trial has markers of the {' and '.join(legs) or 'no'} "
                           f"leg only (marker map {mmap.name!r}); give --side {legs[0] if legs else 'right'}")
    # one event set for the trial: both legs' runs and every file of the run show the same strides
    events = trial_events(trial, mmap, static=static, options=options, sides=tuple(legs))
    results = {}
    for leg in legs:
        t_leg = time.perf_counter()
        results[leg] = _process_leg(args, path, trial, mmap, leg, static, None, options, mass, height, out / leg,
                                    t_leg, t_leg, quiet=quiet, rrd=rrd, trial_dir=out, legs=tuple(legs),
                                    event_set=events)
    _write_both(args, path, out, results, quiet=quiet)
    return {"legs": results}


def _process_leg(args: argparse.Namespace, path: Path, trial, mmap, side: str, static, calibration, options,
                 mass: float, height: float, out: Path, t_read: float, t_start: float, *, quiet: bool,
                 rrd: _RrdWriter | RrdJobs | None = None, trial_dir: Path | None = None,
                 legs: tuple[str, ...] | None = None, event_set=None):
    """One leg: select (check) the side, process, write DIR's files; returns (result, summary).
    ``event_set``: the trial's events (``pipeline.trial_events``) shared by the run's legs."""
    from legfoot_ros.adapters.process_outputs import write_results_csv, write_summary, write_thesis_angles_csv
    from legfoot_ros.pipeline import process_trial, select_side

    side, side_warnings = select_side(trial, mmap, side, static=static)
    if calibration is not None and calibration.anthropometry.subject.side != side:
        raise LegfootError(f"{args.subject}: the subject file is for the {calibration.anthropometry.subject.side} "
                           f"leg, --side says {side}")
    show = not quiet and (args.progress or sys.stderr.isatty())
    progress = _Progress(f"legfoot process {path.name} ({side})", enabled=show)
    result = process_trial(trial, mmap, side, mass_kg=mass, height_m=height, foot_length_m=args.foot_length_m,
                           static=static, calibration=calibration, options=options, progress=progress,
                           event_set=event_set)
    t_done = time.perf_counter()
    result.warnings[:0] = side_warnings
    out.mkdir(parents=True, exist_ok=True)
    write_results_csv(result, out / "results.csv")
    write_thesis_angles_csv(result, out / "thesis_angles.csv")
    written = ["results.csv", "summary.json", "thesis_angles.csv"]
    if rrd is not None:
        from legfoot_ros.adapters.process_rerun import RRD_NAME
        rrd.submit(result, out / RRD_NAME)
        written.append(RRD_NAME)
    if not args.no_recording:
        from legfoot_ros.adapters.process_recording import write_process_recording
        write_process_recording(result, trial, out / "recording", overwrite=getattr(args, "overwrite", False))
        written.append("recording/")
        progress("recording", 0.95)
    if not args.no_report:
        from legfoot_ros.adapters.process_report import write_process_report
        write_process_report(result, out / "report", figure_format=args.figure_format,
                             normative=_band_panels(args.bands, args.band_conditions, result))
        written.append("report/")
    written += _lab_files(args, [result], out)
    if args.export:  # the lab's formats (adapters.exports); the C3D once the run's last leg is done
        from legfoot_ros.adapters.exports import export_leg
        written += export_leg(args.export, result, out, trial_dir=trial_dir or out, legs=legs or (side,))
    progress("done", 1.0)
    timing = {"read_s": t_read - t_start, "process_s": t_done - t_read,
              "frames_per_s": len(result.time_s) / max(t_done - t_read, 1e-9), **result.timing_s}
    doc = write_summary(result, out / "summary.json", timing_s=timing,
                        normative=None if args.bands is None else (str(args.normative), args.bands,
                                                                   args.band_conditions, mmap.name))
    if not quiet:
        _print_summary(result, doc, out, written)
        print_warnings("legfoot process", result.warnings)
    return result, doc


def _write_both(args: argparse.Namespace, path: Path, out: Path, results: dict, *, quiet: bool) -> None:
    """``out``/summary.json over both legs and, unless --no-report, ``out``/report/ with both
    legs on the same axes."""
    from legfoot_ros.adapters.process_outputs import both_legs_summary

    doc = both_legs_summary({side: r for side, (r, _) in results.items()}, {side: d for side, (_, d) in results.items()})
    (out / "summary.json").write_text(json.dumps(doc, indent=2, default=float), encoding="utf-8")
    written = [str(out / "summary.json")] + [str(out / side) + "/" for side in results]
    if not args.no_report:
        from legfoot_ros.adapters.process_report import write_both_legs_report
        write_both_legs_report({side: r for side, (r, _) in results.items()}, out / "report",
                               figure_format=args.figure_format,
                               normative=_band_panels(args.bands, args.band_conditions,
                                                      *(r for r, _ in results.values())))
        written.append(str(out / "report") + "/")
    written += [str(out / name) for name in _lab_files(args, [r for r, _ in results.values()], out)]
    if not quiet:
        print(f"legfoot process: both legs of {path}")
        print(f"  wrote                    {', '.join(written)}")


def _lab_files(args: argparse.Namespace, results: list, out: Path) -> list[str]:
    """``out``/strides.csv and cycles.csv of one trial's processed legs ``results`` and, unless
    --no-report, ``out``/report.html of them and the pages in ``out``/report/; the names written."""
    from legfoot_ros.adapters.lab_files import write_lab_tables

    written = write_lab_tables(results, out)
    if not args.no_report:
        from legfoot_ros.adapters.process_report import write_process_document
        from legfoot_ros.adapters.report_document import REPORT_HTML
        written.append(write_process_document(results, out / REPORT_HTML, out / "report",
                                              figure_format=args.figure_format).name)
    return written


def _band_panels(bands, conditions=None, *results, skip_angles: bool = False) -> dict | None:
    """Normative bands as the report's ``normative`` argument ({panel key: (mean, sd, n)});
    without the angle bands when the band's angle zero (``conditions``) is not that of one of
    ``results`` (processed legs), or ``skip_angles`` (``core.normative.band_fit``: not scored,
    so not drawn either)."""
    from legfoot_ros.core.normative import angle_zero_mismatch

    if bands is None:
        return None
    skip = skip_angles or any(angle_zero_mismatch(conditions, r.calibration.angle_zero) for r in results)
    return {key: (b.mean, b.sd, b.n) for key, b in bands.items() if not (skip and key.startswith("angles."))}


def print_warnings(prog: str, warnings) -> None:
    """Each flagged finding on one line of stderr (they are in summary.json 'warnings' too)."""
    from legfoot_ros.core.errors import printable

    for w in warnings:
        print(f"{prog}: warning [{w.code}]: {printable(w.message, 2000)}", file=sys.stderr)


def _print_summary(result, doc: dict, out: Path, written: list[str]) -> None:
    import numpy as np
    from legfoot_ros.core.conventions import DOF_NAMES

    mass = result.calibration.anthropometry.subject.mass_kg
    k = result.kinetics
    tc = DOF_NAMES.index("talocrural_flexion")
    peak = np.nanmax(k.joint_moments[:, tc]) / mass if result.valid.any() else float("nan")
    fz = np.nanmax(np.where(result.load.contact, result.load.force_n[:, 2], np.nan)) / (mass * 9.81) \
        if result.load.contact.any() else float("nan")
    print(f"legfoot process: {result.source} ({result.side} leg, {mass:g} kg)")
    print(f"  frames                   {len(result.time_s)} at {result.rate_hz:g} Hz, "
          f"{int(result.valid.sum())} with kinetics")
    n_out = len(result.strides) - len(result.included_strides)
    print(f"  strides                  {len(result.included_strides)} "
          f"({sum(1 for s in doc['strides'] if s.get('moment_peaks'))} with force-plate stance"
          + (f"; {n_out} excluded, see the warnings)" if n_out else ")"))
    print(f"  peak talocrural moment   {peak:.3f} N·m/kg (plantarflexion +)")
    print(f"  peak vertical GRF        {fz:.3f} BW")
    print(f"  reference pose           {result.calibration.reference}")
    print(f"  processing               {doc['timing_s']['process_s'] * 1e3:.0f} ms "
          f"({doc['timing_s']['frames_per_s']:.0f} frames/s)")
    print(f"  wrote                    {', '.join(str(out / w) for w in written)}")

