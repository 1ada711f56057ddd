"""Spatiotemporal parameters of ``legfoot process``: summary.json ``spatiotemporal`` and the
report's first page (``report/spatiotemporal.svg``, or .png/.pdf). The numbers come from
:mod:`legfoot_ros.core.spatiotemporal` (definitions: docs/spatiotemporal.md)."""

from __future__ import annotations

import textwrap
from pathlib import Path

from legfoot_ros.core.spatiotemporal import HEEL, PARAMETERS, Spatiotemporal, spatiotemporal
from legfoot_ros.core.pipeline import ProcessResult
from legfoot_ros.outputs.report_figure import TableView, check_format, write_table

FILE = "spatiotemporal.svg"
"""The report page's file name (the default format; another format changes the suffix)."""

LABELS = {
    "walking_speed_m_s": ("Walking speed", "m/s", 2),
    "cadence_steps_per_min": ("Cadence", "steps/min", 1),
    "stride_time_s": ("Stride time", "s", 3),
    "stride_length_m": ("Stride length", "m", 3),
    "step_length_m": ("Step length", "m", 3),
    "step_width_m": ("Step width", "m", 3),
    "stance_pct": ("Stance", "% stride", 1),
    "swing_pct": ("Swing", "% stride", 1),
    "double_support_pct": ("Double support", "% stride", 1),
}
"""Parameter -> (label, unit, decimals) on the report page."""


def spatiotemporal_of(result: ProcessResult) -> Spatiotemporal:
    """Both feet's parameters: the trial's one table (``pipeline.trial_events``: both heels as
    mapped, the checked events of both feet, the excluded strides left out), the same in every
    leg's run of the trial. A result without the trial's event set (made by hand) gets the
    table of its own events."""
    if result.trial_events is not None:
        return result.trial_events.spatiotemporal
    other = "left" if result.side == "right" else "right"
    own = result.markers.raw.get(HEEL, result.markers.positions.get(HEEL))
    heels = {result.side: own, other: result.other_markers.get(HEEL)}
    return spatiotemporal(result.time_s, heels, result.events, progression=result.progression)


def spatiotemporal_summary(result: ProcessResult) -> dict:
    """summary.json ``spatiotemporal``: ``progression`` and, per side, ``n_strides``,
    ``n_steps``, each parameter as {mean, sd, n[, reason][, excluded]}, ``per_stride`` and
    ``per_step``."""
    doc = spatiotemporal_of(result).to_dict()
    doc["heel_marker"] = f"{HEEL} (posterior calcaneus), as mapped, at each foot's own initial contacts"
    doc["definitions"] = "docs/spatiotemporal.md"
    return doc


def _cell(stat: dict, decimals: int) -> str:
    if stat["mean"] is None:
        return "—"
    sd = "" if stat["sd"] is None else f" ± {stat['sd']:.{decimals}f}"
    return f"{stat['mean']:.{decimals}f}{sd}  (n={stat['n']})"


def spatiotemporal_table(result: ProcessResult, *, both_legs: bool = False) -> TableView:
    """The report page's content: the parameters per side (mean ± SD, n), the progression
    direction and, for each missing or excluded value, the reason. ``both_legs``: the page of a
    both-legs run (its title says so; the numbers are the same as in each leg's)."""
    doc = spatiotemporal_summary(result)
    sides = ("right", "left")
    rows = []
    for name in PARAMETERS:
        label, unit, dec = LABELS[name]
        rows.append([label, unit] + [_cell(doc[s][name], dec) for s in sides])
    rows.append(["Strides / steps", ""] + [f"{doc[s]['n_strides']} / {doc[s]['n_steps']}"
                                          + (f" ({doc[s]['n_excluded_strides']} strides excluded)"
                                             if doc[s].get("n_excluded_strides") else "") for s in sides])
    prog = doc["progression"]
    notes = []
    if prog["direction"] is not None:
        dx, dy, _ = prog["direction"]
        notes.append(f"progression direction (lab x, y) = ({dx:.3f}, {dy:.3f}), from the heels' horizontal "
                     f"displacement ({prog['heel_travel_m']:.2f} m); step width is perpendicular to it")
    else:
        notes.append(prog.get("reason", "no progression direction"))
    notes.append(f"heel marker {doc['heel_marker']}; mean ± SD over strides (step length and width over "
                 f"steps); walking speed = stride length / stride time; cadence = 120 / stride time")
    for s in sides:  # one line per distinct reason, naming the parameters it concerns
        if doc[s].get("reason"):
            notes.append(f"{s}: {doc[s]['reason']}")
            continue
        why: dict[str, list[str]] = {}
        for name in PARAMETERS:
            stat = doc[s][name]
            if stat["mean"] is None:  # the reason, unless it is the progression's (the first line)
                texts = [stat["reason"]] if stat["reason"] != prog.get("reason") else []
            else:
                texts = [f"left out {e}" for e in stat.get("excluded", [])]
            for text in texts:
                why.setdefault(text, []).append(LABELS[name][0].lower())
        notes += [f"{s} {', '.join(names)}: {text}" for text, names in why.items()]
    processed = "both legs processed" if both_legs else f"processed: {result.side} leg"
    return TableView(f"Spatiotemporal parameters — {Path(result.source).name} ({processed})",
                     ["parameter", "unit", "right", "left"], rows, [0.24, 0.12, 0.3, 0.3],
                     "\n".join("\n".join(textwrap.wrap(n, 150)) for n in notes[:14]))


def write_spatiotemporal_page(result: ProcessResult, out_dir: Path, *, figure_format: str = "svg",
                              both_legs: bool = False) -> Path:
    """``out_dir/spatiotemporal.<figure_format>`` (svg, the default and fast; png or pdf through
    matplotlib): the table of :func:`spatiotemporal_table`."""
    check_format(figure_format)
    view = spatiotemporal_table(result, both_legs=both_legs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return write_table(view, out / FILE, figure_format)


__all__ = ["FILE", "spatiotemporal_of", "spatiotemporal_summary", "spatiotemporal_table", "write_spatiotemporal_page"]
