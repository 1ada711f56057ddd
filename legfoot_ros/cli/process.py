"""``legfoot calibrate`` and ``legfoot process``: a recorded trial to joint kinetics."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from legfoot_ros.cli.arguments import (UsageError, add_marker_units_option, add_overwrite_option, check_output_dir, output_path,
                                  subject_number, subject_overrides_error)
from legfoot_ros.cli.trial import _subject_numbers, print_warnings, process_one
from legfoot_ros.core.errors import LegfootError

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
    from legfoot_ros.outputs.exports import export_kinds
    p.add_argument("--export", type=export_kinds, default=(), metavar="c3d,opensim",
                   help="also write the results in the lab's formats: c3d, a copy of the C3D trial with the "
                        "outputs added as points (DIR/<stem>_legfoot.c3d, both legs in one file); opensim, "
                        "angles.mot and moments.sto beside each leg's results.csv")
    p.set_defaults(handler=cmd_process)


def cmd_calibrate(args: argparse.Namespace) -> int:
    """legfoot calibrate STATIC ..."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.outputs.process_outputs import write_subject
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.calibration import reference_pose
    from legfoot_ros.core.pipeline import MappedTrial, leg_calibration, select_side

    mmap = load_marker_map(args.markers)
    static = read_trial(args.static, vertical_axis=args.vertical_axis, marker_units=args.marker_units)
    mass, height = _subject_numbers(args, static.subject, args.static)
    mapped = MappedTrial(static, mmap, static)  # the static trial mapped once (its own clusters' reference)
    args.side, side_warnings = select_side(mapped, mmap, args.side, static=static)
    cal = leg_calibration(mapped, mmap, args.side, mass_kg=mass, height_m=height, foot_length_m=args.foot_length_m,
                          static=static)
    pm = mapped.static_leg(args.side)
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
        raise UsageError(refused)
    from legfoot_ros.outputs.out_lock import OutputLock, OutputLockedError

    created = not args.out.exists()
    lock = OutputLock(args.out, "legfoot process")
    try:
        lock.acquire()  # one writer per --out, before anything in it is checked or written
    except OutputLockedError as exc:
        raise UsageError(f"legfoot process: error: --out: {exc}") from None
    except OSError as exc:
        raise UsageError(f"legfoot process: error: --out: {args.out}: cannot create the lock file "
                         f"{lock.path} ({exc.strerror or exc})") from None
    if lock.took_over is not None:
        print(f"legfoot process: {args.out}: took over the lock of pid {lock.took_over}, which is no longer "
              f"running (its run ended without releasing it; its files may be incomplete and are replaced)",
              file=sys.stderr)
    try:
        return _process_locked(args)
    finally:
        lock.release()
        if created:
            try:
                args.out.rmdir()  # only when nothing was written (a run refused before writing)
            except OSError:
                pass


def _process_locked(args: argparse.Namespace) -> int:
    """``cmd_process`` holding the --out lock."""
    check_output_dir(args.out, "legfoot process", overwrite=args.overwrite, replace_own=True,
                     find_recordings=not args.no_recording)
    args.bands = None  # the band file (process_writer.Normative), read once for the run
    if args.normative is not None:
        from legfoot_ros.files.normative_file import band_conditions, read_bands
        from legfoot_ros.outputs.process_writer import Normative
        bands, band_doc = read_bands(args.normative)
        args.bands = Normative(str(args.normative), bands, band_conditions(band_doc, args.normative))
    paths = trial_paths(args.trials, static=args.static)
    if len(paths) == 1 and (not args.trials[0].is_dir() or _is_recording(args.trials[0])):
        process_one(args, paths[0], args.out, quiet=False)
        return 0
    from legfoot_ros.cli.visit import process_visit
    return process_visit(args, paths)


TRIAL_SUFFIXES = (".c3d", ".tsv", ".trc")


def _is_recording(path: Path) -> bool:
    from legfoot_ros.files.trials import is_recording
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

