"""Every file of one ``legfoot process`` run: :func:`write_outputs` (a processed leg) and
:func:`write_trial_outputs` (a trial of both legs), as :class:`OutputsWanted` says."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from legfoot_ros.core.normative import BandConditions
from legfoot_ros.core.trial import Trial
from legfoot_ros.core.pipeline import ProcessResult
from legfoot_ros.outputs.process_outputs import (ResultColumns, both_legs_summary, write_results_csv, write_summary,
                              write_thesis_angles_csv)


@dataclass(frozen=True)
class Normative:
    """A band file of ``legfoot normative build`` (``--normative``): its path, the bands and
    their conditions (``core.normative.BandConditions`` or None)."""

    file: str
    bands: dict
    conditions: BandConditions | None = None


@dataclass(frozen=True)
class OutputsWanted:
    """What :func:`write_outputs` writes besides results.csv, thesis_angles.csv and summary.json
    (always): the recording (rosbag2), the report figures and report.html, the rerun file (through
    ``rrd``, a ``process_rrd_writer.RrdWriter`` or ``RrdJobs``; None: not written), the lab's
    formats (``exports``: 'c3d', 'opensim'), and the normative comparison."""

    recording: bool = True
    report: bool = True
    figure_format: str = "svg"
    exports: tuple[str, ...] = ()
    rrd: Any = None
    overwrite: bool = False
    """Replace a recording another tool wrote (``recording.check_recording_path``)."""
    normative: Normative | None = None
    marker_map: str = ""
    """The marker map's name (how the normative band fits the trial)."""


@dataclass
class LegOutputs:
    """One processed leg and what :func:`write_outputs` wrote of it."""

    result: ProcessResult
    summary: dict
    """The summary.json content."""
    columns: ResultColumns
    written: list[str]
    """The files written, names in the leg's directory (absolute paths for files elsewhere)."""


def band_panels(normative: Normative | None, *results: ProcessResult, skip_angles: bool = False) -> dict | None:
    """Normative bands as the report's ``normative`` argument ({panel key: (mean, sd, n)});
    without the angle bands when the band's angle zero (``Normative.conditions``) is not that of
    one of ``results`` (processed legs), or ``skip_angles`` (``core.normative.band_fit``: not
    scored, so not drawn either)."""
    from legfoot_ros.core.normative import angle_zero_mismatch

    if normative is None:
        return None
    skip = skip_angles or any(angle_zero_mismatch(normative.conditions, r.calibration.angle_zero) for r in results)
    return {key: (b.mean, b.sd, b.n) for key, b in normative.bands.items()
            if not (skip and key.startswith("angles."))}


def write_outputs(result: ProcessResult, trial: Trial, out: Path, wanted: OutputsWanted, *,
                  timing_s: dict[str, float], trial_dir: Path | None = None, legs: tuple[str, ...] | None = None,
                  progress: Callable[[str, float], None] | None = None) -> LegOutputs:
    """Every file of one processed leg into ``out`` (created): results.csv, thesis_angles.csv,
    then as ``wanted`` says legfoot.rrd, recording/, report/, strides.csv and cycles.csv,
    report.html, the exports, and last summary.json (with ``timing_s``; the normative comparison's
    warnings join ``result.warnings``). The per-frame files read one ``ResultColumns``.
    ``trial`` is the trial as read (the recording's plates); ``trial_dir`` and ``legs``: the
    run's directory and legs (the C3D export holds every leg, written after the last)."""
    from legfoot_ros.outputs.lab_files import write_lab_tables

    out.mkdir(parents=True, exist_ok=True)
    columns = ResultColumns.of(result)
    write_results_csv(columns, out / "results.csv")
    write_thesis_angles_csv(result, out / "thesis_angles.csv")
    written = ["results.csv", "summary.json", "thesis_angles.csv"]
    if wanted.rrd is not None:
        from legfoot_ros.outputs.process_rerun import RRD_NAME
        wanted.rrd.submit(result, out / RRD_NAME, columns)
        written.append(RRD_NAME)
    if wanted.recording:
        from legfoot_ros.outputs.process_recording import write_process_recording
        write_process_recording(result, trial, out / "recording", overwrite=wanted.overwrite)
        written.append("recording/")
        if progress is not None:
            progress("recording", 0.95)
    if wanted.report:
        from legfoot_ros.outputs.process_report import write_process_report
        write_process_report(result, out / "report", figure_format=wanted.figure_format,
                             normative=band_panels(wanted.normative, result))
        written.append("report/")
    written += write_lab_tables([result], out, [columns])
    if wanted.report:
        written.append(_write_document([result], out, wanted))
    if wanted.exports:  # the lab's formats (outputs.exports); the C3D once the run's last leg is done
        from legfoot_ros.outputs.exports import export_leg
        written += export_leg(wanted.exports, result, out, trial_dir=trial_dir or out, legs=legs or (result.side,),
                              columns=columns)
    if progress is not None:
        progress("done", 1.0)
    nm = wanted.normative
    doc = write_summary(result, out / "summary.json", timing_s=timing_s,
                        normative=None if nm is None else (nm.file, nm.bands, nm.conditions, wanted.marker_map))
    return LegOutputs(result, doc, columns, written)


def write_trial_outputs(legs: dict[str, LegOutputs], out: Path, wanted: OutputsWanted) -> list[str]:
    """The files of a trial of both legs over its legs' (``write_outputs``): ``out``/summary.json
    (``both_legs_summary``), unless not ``wanted.report`` ``out``/report/ with the legs on the
    same axes, strides.csv and cycles.csv of both, and report.html; the paths written."""
    from legfoot_ros.outputs.lab_files import write_lab_tables

    results = {side: leg.result for side, leg in legs.items()}
    doc = both_legs_summary(results, {side: leg.summary for side, leg in legs.items()})
    (out / "summary.json").write_text(json.dumps(doc, indent=2, default=float), encoding="utf-8")
    written = [str(out / "summary.json")] + [str(out / side) + "/" for side in legs]
    if wanted.report:
        from legfoot_ros.outputs.process_report import write_both_legs_report
        write_both_legs_report(results, out / "report", figure_format=wanted.figure_format,
                               normative=band_panels(wanted.normative, *results.values()))
        written.append(str(out / "report") + "/")
    names = write_lab_tables(list(results.values()), out, [leg.columns for leg in legs.values()])
    if wanted.report:
        names.append(_write_document(list(results.values()), out, wanted))
    return written + [str(out / name) for name in names]


def _write_document(results: list[ProcessResult], out: Path, wanted: OutputsWanted) -> str:
    """``out``/report.html of ``results`` and the pages in ``out``/report/; its name."""
    from legfoot_ros.outputs.process_report import write_process_document
    from legfoot_ros.outputs.report_document import REPORT_HTML

    return write_process_document(results, out / REPORT_HTML, out / "report", figure_format=wanted.figure_format).name
