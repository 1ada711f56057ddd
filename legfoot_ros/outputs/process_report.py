"""Report figures of ``legfoot process`` (thesis figures 6.2-6.17 layout), via ``report``:
SVG by default (no matplotlib), PNG or PDF through matplotlib; and the report document
(``report.html``: ``report_document``) of the pages."""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path
from typing import Sequence

import numpy as np

from legfoot_ros.core.pipeline import ProcessResult
from legfoot_ros.outputs.process_spatiotemporal import spatiotemporal_table, write_spatiotemporal_page
from legfoot_ros.outputs.report import LegCurves, write_legs_report


def leg_curves(result: ProcessResult) -> LegCurves:
    """One processed leg as report curves. Kinetic curves only where the frames have kinetics
    (NaN elsewhere, so strides whose stance was off the plates drop out of the kinetic panels);
    joints the marker set cannot measure are marked so."""
    valid = result.valid[:, None]
    moments = np.where(valid, result.kinetics.joint_moments, np.nan)
    powers = np.where(valid, result.joint_power_w, np.nan)
    grf = np.where(valid & result.load.contact[:, None], result.load.force_n, np.where(valid, 0.0, np.nan))
    reactions = np.where(result.valid[:, None, None], result.kinetics.reaction_forces, np.nan)
    included = result.included_strides  # the excluded strides (Stride.excluded) are in no mean
    return LegCurves(result.side, result.time_s, [(s.start_s, s.end_s) for s in included],
                     [100.0 * s.stance_fraction for s in included] or None, result.drivers.angles, moments, grf,
                     reactions, powers, result.measured_dofs)


def write_process_report(result: ProcessResult, out_dir: Path, reference: dict | None = None, *,
                         normative: dict | None = None, figure_format: str = "svg") -> list[Path]:
    """Angles, GRF (body weights), moments (N·m/kg), powers (W/kg) and reaction forces of one
    leg on the gait-cycle axis, mean ± SD over the strides (``normative``: grey bands)."""
    return _write([result], out_dir, reference, normative, figure_format)


def write_both_legs_report(results: dict[str, ProcessResult], out_dir: Path, *, normative: dict | None = None,
                           figure_format: str = "svg") -> list[Path]:
    """The same figures with both legs on the same axes (right green, left red)."""
    return _write([results[s] for s in ("right", "left") if s in results], out_dir, None, normative, figure_format)


def _write(results: list[ProcessResult], out_dir: Path, reference, normative, figure_format: str) -> list[Path]:
    first = results[0]
    title = Path(first.source).name + ("" if len(results) > 1 else f", {first.side} leg")
    # the first page: spatiotemporal parameters of both feet (the trial's one table, the same in every run)
    pages = [write_spatiotemporal_page(first, out_dir, figure_format=figure_format, both_legs=len(results) > 1)]
    with warnings.catch_warnings():  # strides without force-plate stance drop out of the kinetic panels by design
        warnings.simplefilter("ignore", RuntimeWarning)
        return pages + write_legs_report(out_dir, [leg_curves(r) for r in results],
                                         body_mass_kg=first.calibration.anthropometry.subject.mass_kg, title=title,
                                         reference=reference, normative=normative, figure_format=figure_format)


def report_pages(report_dir: Path, figure_format: str = "svg") -> list[Path]:
    """The figure pages in ``report_dir`` of ``figure_format`` in the report's order
    (``report.FIGURES``; a figure not drawn is left out), without the spatiotemporal table page."""
    from legfoot_ros.outputs.report import FIGURES

    return [p for p in (Path(report_dir) / f"{name}.{figure_format}" for name in FIGURES) if p.is_file()]


def write_process_document(results: Sequence[ProcessResult], path: Path, report_dir: Path, *,
                           figure_format: str = "svg") -> Path:
    """``path`` (report.html) of one trial's legs ``results`` and the report pages in
    ``report_dir`` (of ``figure_format``): the spatiotemporal table (as an HTML table), every
    stride of the legs (``lab_files.stride_rows``) and the figure pages (``report_document``)."""
    from legfoot_ros.outputs.lab_files import stride_rows
    from legfoot_ros.outputs.report_document import write_report_html

    legs = sorted(results, key=lambda r: 0 if r.side == "right" else 1)
    first = legs[0]
    mass = first.calibration.anthropometry.subject.mass_kg
    title = Path(first.source).name + (" — both legs" if len(legs) > 1 else f" — {first.side} leg")
    notes = [f"{first.source}; body mass {mass:g} kg (1 BW = m·9.81 = {mass * 9.81:.0f} N); "
             f"reference pose: {first.calibration.reference}"]
    table = spatiotemporal_table(first)
    if len(legs) > 1:  # the page's numbers are the trial's, whichever leg's run gives them
        table = replace(table, title=table.title.replace(f"(processed: {first.side} leg)",
                                                         "(both legs processed)"))
    return write_report_html(path, title=title, notes=notes, tables=[table],
                             strides=[row for r in legs for row in stride_rows(r)], figures=report_pages(report_dir, figure_format))
