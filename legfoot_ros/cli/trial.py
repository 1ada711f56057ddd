"""``legfoot process`` of one trial: its legs processed, their files written, its console lines
(``process_one``); the warnings and the subject's numbers as every command prints and resolves them."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from legfoot_ros.cli.arguments import file_subject_number
from legfoot_ros.outputs.process_rrd_writer import RrdJobs, RrdWriter
from legfoot_ros.core.errors import LegfootError

if TYPE_CHECKING:  # the pipeline and the writers are imported when a trial is processed
    from legfoot_ros.outputs.process_writer import LegOutputs, OutputsWanted
    from legfoot_ros.core.calibration import Calibration
    from legfoot_ros.core.pipeline import MappedTrial, ProcessOptions, TrialEvents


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


def process_one(args: argparse.Namespace, path: Path, out: Path, *, quiet: bool,
                rrd: RrdWriter | RrdJobs | None = None) -> dict:
    """One trial into ``out``: its legs (``--side``), their files, and with both legs the
    both-legs summary and report. Returns {"legs": {side: (ProcessResult, summary)}}. ``rrd``:
    the rerun file writer to use (the caller closes it); by default a new one (forked before the
    compiled core loads), unless --no-rrd, closed here."""
    t_start = time.perf_counter()
    if rrd is not None or args.no_rrd:
        return _process_trial(args, path, out, rrd, t_start, quiet=quiet)
    own = RrdWriter()
    try:
        legs = _process_trial(args, path, out, own, t_start, quiet=quiet)
    except BaseException:
        own.close(check=False)
        raise
    own.close()
    return legs


def outputs_wanted(args: argparse.Namespace, rrd: RrdWriter | RrdJobs | None, marker_map: str) -> OutputsWanted:
    """What ``legfoot process``'s options ask ``process_writer.write_outputs`` to write."""
    from legfoot_ros.outputs.process_writer import OutputsWanted

    return OutputsWanted(recording=not args.no_recording, report=not args.no_report, figure_format=args.figure_format,
                         exports=tuple(args.export or ()), rrd=rrd, overwrite=getattr(args, "overwrite", False),
                         normative=args.bands, marker_map=marker_map)


def _process_trial(args: argparse.Namespace, path: Path, out: Path, rrd: RrdWriter | RrdJobs | None, t_start: float, *,
                   quiet: bool) -> dict:
    """Read the trial, map it once (``pipeline.MappedTrial``), process its legs and write their
    files (``process_writer.write_outputs``; both legs: ``write_trial_outputs`` too)."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.outputs.process_outputs import read_subject
    from legfoot_ros.outputs.process_writer import write_trial_outputs
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.events import PLATE_EVENT_THRESHOLD_N
    from legfoot_ros.core.pipeline import MappedTrial, ProcessOptions, legs_in_trial, trial_events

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
    mapped = MappedTrial(trial, mmap, static)  # the map applied once per side, for every step and leg
    if side is None:
        side = "both" if len(legs_in_trial(mapped, mmap, static=static)) == 2 else "auto"
    options = ProcessOptions(args.marker_cutoff, args.force_cutoff, args.max_gap, args.threshold,
                             events=args.events, event_labels=args.event_labels,
                             event_threshold_n=PLATE_EVENT_THRESHOLD_N if args.event_threshold is None
                             else args.event_threshold)
    wanted = outputs_wanted(args, rrd, mmap.name)
    if side != "both":
        leg = _process_leg(args, path, mapped, side, calibration, options, mass, height, out, wanted, t_read, t_start,
                           quiet=quiet)
        return {"legs": {leg.result.side: (leg.result, leg.summary)}}
    legs = legs_in_trial(mapped, mmap, static=static)
    if len(legs) < 2:
        raise LegfootError(f"{path}: --side both: the trial has markers of the {' and '.join(legs) or 'no'} "
                           f"leg only (marker map {mmap.name!r}); give --side {legs[0] if legs else 'right'}")
    # one event set for the trial: both legs' runs and every file of the run show the same strides
    events = trial_events(mapped, mmap, static=static, options=options, sides=tuple(legs))
    done = {}
    for s in legs:
        t_leg = time.perf_counter()
        done[s] = _process_leg(args, path, mapped, s, None, options, mass, height, out / s, wanted, t_leg, t_leg,
                               quiet=quiet, trial_dir=out, legs=tuple(legs), event_set=events)
    written = write_trial_outputs(done, out, wanted)
    if not quiet:
        print(f"legfoot process: both legs of {path}")
        print(f"  wrote                    {', '.join(written)}")
    return {"legs": {s: (leg.result, leg.summary) for s, leg in done.items()}}


def _process_leg(args: argparse.Namespace, path: Path, mapped: MappedTrial, side: str,
                 calibration: Calibration | None, options: ProcessOptions, mass: float, height: float, out: Path,
                 wanted: OutputsWanted, t_read: float, t_start: float, *, quiet: bool,
                 trial_dir: Path | None = None, legs: tuple[str, ...] | None = None,
                 event_set: TrialEvents | None = None) -> LegOutputs:
    """One leg of the mapped trial: select (check) the side, process, write its files
    (``process_writer.write_outputs``); returns its ``LegOutputs``. ``event_set``: the trial's
    events (``pipeline.trial_events``) shared by the run's legs."""
    from legfoot_ros.outputs.process_writer import write_outputs
    from legfoot_ros.core.pipeline import process_trial, select_side

    mmap, static = mapped.mmap, mapped.static
    side, side_warnings = select_side(mapped, mmap, side, static=static)
    if calibration is not None and calibration.anthropometry.subject.side != side:
        raise LegfootError(f"{args.subject}: the subject file is for the {calibration.anthropometry.subject.side} "
                           f"leg, --side says {side}")
    show = not quiet and (args.progress or sys.stderr.isatty())
    progress = _Progress(f"legfoot process {path.name} ({side})", enabled=show)
    result = process_trial(mapped, mmap, side, mass_kg=mass, height_m=height, foot_length_m=args.foot_length_m,
                           static=static, calibration=calibration, options=options, progress=progress,
                           event_set=event_set)
    t_done = time.perf_counter()
    result.warnings[:0] = side_warnings
    timing = {"read_s": t_read - t_start, "process_s": t_done - t_read,
              "frames_per_s": len(result.time_s) / max(t_done - t_read, 1e-9), **result.timing_s}
    leg = write_outputs(result, mapped.trial, out, wanted, timing_s=timing, trial_dir=trial_dir,
                        legs=legs or (side,), progress=progress)
    if not quiet:
        _print_summary(result, leg.summary, out, leg.written)
        print_warnings("legfoot process", result.warnings)
    return leg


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
