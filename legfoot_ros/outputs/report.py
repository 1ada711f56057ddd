"""Gait-cycle report figures like the thesis's chapter VI (figures 6.2-6.17).

:func:`cycle_curves` cuts a trial's signals into strides and resamples each stride on
0..100 % of its own duration; :func:`cycle_stats` gives the mean and ±1 SD over strides;
:func:`write_report` draws the figures of ``FIGURES`` (angles, GRF, moments, powers, reaction
forces; SVG by default, PNG or PDF) with the mean curve, the ±1 SD band, a dashed line at the mean
toe-off, a zero line and the number of strides in every panel title.

Units of the figures: angles in degrees; joint moments in N·m/kg (divided by body mass, as the
thesis); joint powers in W/kg (generation +); ground reaction and internal reaction forces in body weights, BW = m·g with
g = 9.81 m/s² (the thesis normalizes by body mass; 1 BW = 9.81 N/kg). Sign labels come from
:mod:`legfoot_ros.core.conventions`.

NaN (occluded markers, gaps, no contact) stays NaN: a stride resampled across a NaN sample is
NaN there. The mean and SD are ``nanmean``/``nanstd`` (sample SD, ``ddof=1``) over the strides;
a stride with more than 20 % of its points NaN in one curve is dropped from that curve and
reported (``CycleStats.dropped`` and the panel title).

The panels' contents (curves, bands, titles, legends) are computed once as
:class:`~.report_figure.FigureView` and drawn by :mod:`.report_figure`: SVG by the package's
own writer (:mod:`.svg_plot`, no matplotlib, milliseconds a page), PNG and PDF through
matplotlib's object API (``Figure`` + Agg canvas, imported only then; about 0.3 s a page).
"""

from __future__ import annotations

import math
import textwrap
import warnings
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from legfoot_ros.core.conventions import DOF_CONVENTIONS, DOF_NAMES, REACTION_JOINTS, SIDES

from legfoot_ros.outputs.report_figure import FORMATS  # noqa: F401 (the figure formats, as report.FORMATS)
from legfoot_ros.outputs.report_figure import (DPI, FIGSIZE_IN, PAGE_PAD_PX, SPARE_LEGEND_INSET_PX, ZERO_COLOR, Band, Curve, FigureView,
                            LegendEntry, PanelView, VLine, check_format, spare_notes_y, write_figure)
from legfoot_ros.outputs.svg_plot import LINE_SPACING, PX_PER_PT, Margins, grid_boxes, legend_size, wrap_px

G = 9.81
"""Gravity used for body weight, m/s² (BW = body_mass_kg · G)."""

MAX_NAN_FRACTION = 0.2
"""A stride with more NaN than this fraction of its points in a curve is dropped from it."""

AXES = ("x", "y", "z")
FIGURES = ("angles", "grf", "moments", "powers", "reaction_forces")
"""The report's figures, one file each: ``<name>.<format>``."""
CYCLE_TICKS = (0.0, 20.0, 40.0, 60.0, 80.0, 100.0)
"""x ticks of the gait-cycle axis, %."""
NOT_MEASURED = "not measured\n(its markers do not\nmove this joint)"
"""A panel's text for a joint the markers do not measure (``core.measured``: rigid by the
marker set, or an angle range below the floor; summary.json says which)."""

_MEAN_COLOR = "C0"
_REF_COLORS = ("C3", "C2", "C4", "C1", "C5")


# --------------------------------------------------------------------------- resampling


def _as_time(time_s) -> np.ndarray:
    t = np.asarray(time_s, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"time_s: expected a 1-D array of at least 2 samples, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("time_s: contains NaN or inf")
    if not np.all(np.diff(t) > 0):
        raise ValueError("time_s: must be strictly increasing")
    return t


def _as_strides(strides) -> list[tuple[float, float]]:
    out = []
    for k, s in enumerate(strides or ()):
        try:
            t0, t1 = (float(v) for v in s)
        except (TypeError, ValueError):
            raise ValueError(f"strides[{k}]: expected (start_s, end_s), got {s!r}") from None
        if not (math.isfinite(t0) and math.isfinite(t1)) or t1 <= t0:
            raise ValueError(f"strides[{k}]: need finite start < end, got ({t0}, {t1})")
        out.append((t0, t1))
    return out


def cycle_curves(time_s, values, strides: Sequence[tuple[float, float]],
                 points: int = 101) -> np.ndarray:
    """Each stride of ``values`` resampled on 0..100 % of its duration.

    ``time_s`` (frames,) strictly increasing, ``values`` (frames, ...) any trailing shape,
    ``strides`` a list of (start, end) times in s. Returns (strides, points, ...): point ``j``
    of stride ``k`` is ``values`` linearly interpolated at ``start + j/(points-1)·(end-start)``.
    An interpolated point next to a NaN sample is NaN (a sample hit exactly uses only that
    sample); points outside the recorded time are NaN (no extrapolation).
    """
    t = _as_time(time_s)
    v = np.asarray(values, dtype=float)
    if v.ndim < 1 or v.shape[0] != t.size:
        raise ValueError(f"values: expected {t.size} frames first, got shape {v.shape}")
    if int(points) != points or points < 2:
        raise ValueError(f"points: expected an integer >= 2, got {points!r}")
    points = int(points)
    spans = _as_strides(strides)
    trailing = v.shape[1:]
    flat = v.reshape(t.size, -1)
    out = np.full((len(spans), points, flat.shape[1]), np.nan)
    p = np.linspace(0.0, 1.0, points)
    for k, (t0, t1) in enumerate(spans):
        s = t0 + p * (t1 - t0)
        s[-1] = t1
        inside = (s >= t[0]) & (s <= t[-1])
        i = np.clip(np.searchsorted(t, s, side="right") - 1, 0, t.size - 2)
        w = ((s - t[i]) / (t[i + 1] - t[i]))[:, None]
        a, b = flat[i], flat[i + 1]
        with np.errstate(invalid="ignore"):
            y = np.where(w <= 0.0, a, np.where(w >= 1.0, b, (1.0 - w) * a + w * b))
        y[~inside] = np.nan
        out[k] = y
    return out.reshape((len(spans), points) + trailing)


@dataclass(frozen=True)
class CycleStats:
    """Mean and ±1 SD over strides of curves (strides, points, ...).

    ``mean``/``sd`` (points, ...); ``n_used`` (...) strides kept per curve; ``dropped``
    (strides, ...) True where a stride was dropped from that curve (> ``max_nan_fraction`` of
    its points NaN). SD is NaN at points with fewer than two strides.
    """

    mean: np.ndarray
    sd: np.ndarray
    n_used: np.ndarray
    dropped: np.ndarray

    @property
    def n_strides(self) -> int:
        return int(self.dropped.shape[0])


def cycle_stats(curves, max_nan_fraction: float = MAX_NAN_FRACTION) -> CycleStats:
    """nanmean / nanstd (ddof=1) over strides of ``curves`` (strides, points, ...), without the
    strides whose NaN fraction in a curve exceeds ``max_nan_fraction``."""
    c = np.asarray(curves, dtype=float)
    if c.ndim < 2:
        raise ValueError(f"curves: expected (strides, points, ...), got shape {c.shape}")
    nan_frac = np.isnan(c).mean(axis=1) if c.shape[0] else np.zeros((0,) + c.shape[2:])
    dropped = nan_frac > max_nan_fraction
    kept = np.where(dropped[:, None], np.nan, c)
    count = np.sum(~np.isnan(kept), axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(kept, axis=0) if c.shape[0] else np.full(c.shape[1:], np.nan)
        sd = np.nanstd(kept, axis=0, ddof=1) if c.shape[0] > 1 else np.full(c.shape[1:], np.nan)
    sd = np.where(count >= 2, sd, np.nan)
    return CycleStats(mean=mean, sd=sd, n_used=np.sum(~dropped, axis=0), dropped=dropped)


# --------------------------------------------------------------------------- figures


@dataclass
class LegCurves:
    """One leg's signals for a report, per frame of ``time_s`` (s): ``angles_rad`` and
    ``moments_nm`` (frames, 7) in ``DOF_NAMES`` order and sign convention, ``grf_n`` (frames, 3),
    ``reaction_forces_n`` (frames, 4, 3) in ``REACTION_JOINTS`` order, ``powers_w`` (frames, 7)
    joint powers, W, generation + (None: no power figure); ``strides`` (start, end) in s,
    ``toe_off_pct`` per stride (% of its cycle, NaN allowed); ``measured`` the DOFs the marker
    set measures (None: all)."""

    side: str
    time_s: np.ndarray
    strides: Sequence[tuple[float, float]]
    toe_off_pct: Sequence[float] | None
    angles_rad: np.ndarray
    moments_nm: np.ndarray
    grf_n: np.ndarray
    reaction_forces_n: np.ndarray
    powers_w: np.ndarray | None = None
    measured: Sequence[str] | None = None


def pool_legs(legs: Sequence[LegCurves], masses_kg: Sequence[float], reference_mass_kg: float) -> list[LegCurves]:
    """Several trials' curves as one leg per side (right first): each side's trials one after the
    other on a shifted time axis (1 s apart), so every stride of every trial is one stride of the
    pooled leg; kinetic arrays scaled by ``reference_mass_kg / mass`` of their trial, so that the
    figures' division by the reference mass gives each trial's own N·m/kg, W/kg and BW. DOFs
    measured in every trial stay measured."""
    if len(legs) != len(masses_kg):
        raise ValueError(f"masses_kg: expected one per leg ({len(legs)}), got {len(masses_kg)}")
    out = []
    for side in SIDES:
        group = [(leg, m) for leg, m in zip(legs, masses_kg) if leg.side == side]
        if not group:
            continue
        shift, parts = 0.0, []
        for leg, m in group:
            t = _as_time(leg.time_s)
            k = float(reference_mass_kg) / float(m)
            offset = shift - t[0]
            parts.append((t + offset, [(a + offset, b + offset) for a, b in _as_strides(leg.strides)],
                          list(leg.toe_off_pct or [np.nan] * len(leg.strides)), leg, k))
            shift = t[-1] + offset + 1.0
        cat = lambda name: np.concatenate([getattr(p[3], name) * (1.0 if name == "angles_rad" else p[4])  # noqa: E731
                                           for p in parts])
        measured = set(DOF_NAMES)
        for leg, _ in group:
            measured &= set(DOF_NAMES if leg.measured is None else leg.measured)
        powers = None if any(leg.powers_w is None for leg, _ in group) else cat("powers_w")
        out.append(LegCurves(side, np.concatenate([p[0] for p in parts]), [s for p in parts for s in p[1]],
                             [x for p in parts for x in p[2]], cat("angles_rad"), cat("moments_nm"), cat("grf_n"),
                             cat("reaction_forces_n"), powers, sorted(measured, key=DOF_NAMES.index)))
    return out


@dataclass
class _Leg:
    """A checked ``LegCurves``: display colour, strides, mean toe-off."""

    side: str
    time_s: np.ndarray
    strides: list[tuple[float, float]]
    toe_off: float | None
    color: str
    measured: set[str]


@dataclass
class _Panel:
    key: str                 # reference key, e.g. "moments.talocrural_flexion"
    title: str
    ylabel: str
    data: list[np.ndarray]   # per leg, (frames,) in display units
    measured: list[bool]     # per leg; False: the marker set cannot measure this joint ("not measured")


_LEG_COLORS = {"right": "C2", "left": "C3"}
"""Colours of the legs when a report shows both (the gait labs' right green, left red)."""
_NORM_COLOR = "0.55"


def _pretty(name: str) -> str:
    name = name.replace("_", " ")
    return name[:1].upper() + name[1:]


def _wrap(text: str, width: int = 28) -> str:
    return "\n".join(textwrap.wrap(text, width)) or text


def _dof_panels(kind: str, title: str, ylabels: list[str], data: list[np.ndarray], legs: list[_Leg]) -> list[_Panel]:
    return [_Panel(f"{kind}.{c.name}", _pretty(c.name) + title, ylabels[i], [d[:, i] for d in data],
                   [c.name in leg.measured for leg in legs])
            for i, c in enumerate(DOF_CONVENTIONS)]


def _angle_panels(angles_deg: list[np.ndarray], legs: list[_Leg]) -> list[_Panel]:
    return _dof_panels("angles", "", ["deg\n" + _wrap(f"{c.positive_angle.replace('->', '→')}\u00a0+")
                                      for c in DOF_CONVENTIONS], angles_deg, legs)


def _moment_panels(moments_nkg: list[np.ndarray], legs: list[_Leg]) -> list[_Panel]:
    return _dof_panels("moments", " moment", ["N·m/kg\n" + _wrap(f"{c.positive_moment.replace('->', '→')}\u00a0+")
                                              for c in DOF_CONVENTIONS], moments_nkg, legs)


def _power_panels(power_wkg: list[np.ndarray], legs: list[_Leg]) -> list[_Panel]:
    return _dof_panels("powers", " power", ["W/kg\ngeneration\u00a0+"] * len(DOF_CONVENTIONS), power_wkg, legs)


def _grf_panels(grf_bw: list[np.ndarray], legs: list[_Leg]) -> list[_Panel]:
    return [_Panel(f"grf.{a}", f"GRF {a}", f"BW\n{a} +", [g[:, i] for g in grf_bw], [True] * len(legs))
            for i, a in enumerate(AXES)]


def _reaction_panels(rf_bw: list[np.ndarray], legs: list[_Leg]) -> list[_Panel]:
    return [_Panel(f"reaction_forces.{j}.{a}", f"{_pretty(j)} {a}", f"BW\n{a} +", [f[:, r, i] for f in rf_bw],
                   [True] * len(legs))
            for r, j in enumerate(REACTION_JOINTS) for i, a in enumerate(AXES)]


def reference_keys() -> list[str]:
    """Panel keys a ``reference`` or ``normative`` entry of :func:`write_report` may name."""
    keys = [f"angles.{n}" for n in DOF_NAMES] + [f"moments.{n}" for n in DOF_NAMES] + [f"powers.{n}" for n in DOF_NAMES]
    keys += [f"grf.{a}" for a in AXES]
    keys += [f"reaction_forces.{j}.{a}" for j in REACTION_JOINTS for a in AXES]
    return keys


def _parse_reference(reference: Mapping | None) -> dict[str, list[tuple[str, np.ndarray]]]:
    """{panel key: [(legend label, curves (strides, points)), ...]}."""
    out: dict[str, list[tuple[str, np.ndarray]]] = {}
    if not reference:
        return out
    valid = set(reference_keys())
    for name, arr in reference.items():
        key, _, label = str(name).strip().partition(" ")
        if key not in valid:
            raise ValueError(
                f"reference {name!r}: the name must start with a panel key (then an optional "
                f"legend label after a space), one of {sorted(valid)}")
        c = np.asarray(arr, dtype=float)
        if c.ndim == 1:
            c = c[None, :]
        if c.ndim != 2 or c.shape[1] < 2:
            raise ValueError(f"reference {name!r}: expected (strides, points), got shape {c.shape}")
        out.setdefault(key, []).append((label.strip() or "reference", c))
    return out


def _parse_normative(normative: Mapping | None) -> dict[str, tuple[np.ndarray, np.ndarray, int]]:
    """{panel key: (mean, sd, n)} of a normative band in the figure's units on 0..100 %."""
    out: dict[str, tuple[np.ndarray, np.ndarray, int]] = {}
    valid = set(reference_keys())
    for key, band in (normative or {}).items():
        if key not in valid:
            raise ValueError(f"normative {key!r}: expected a panel key, one of {sorted(valid)}")
        try:
            mean, sd, n = band
        except (TypeError, ValueError):
            raise ValueError(f"normative {key!r}: expected (mean, sd, n), got {band!r}") from None
        mean, sd = np.asarray(mean, dtype=float), np.asarray(sd, dtype=float)
        if mean.ndim != 1 or mean.shape != sd.shape or mean.size < 2:
            raise ValueError(f"normative {key!r}: expected mean and sd of one shape (points,), got {mean.shape}, "
                             f"{sd.shape}")
        out[key] = (mean, sd, int(n))
    return out


def _nstr(st: CycleStats) -> str:
    n_all, n = st.n_strides, int(st.n_used)
    if n == n_all:
        return f"n = {n} stride" + ("s" if n != 1 else "")
    return f"n = {n} of {n_all} ({n_all - n} dropped: >{MAX_NAN_FRACTION:.0%} NaN)"


def _panel_view(panel: _Panel, *, legs: list[_Leg], points: int, refs, norms, cycle: bool,
                dropped_log: list[str]) -> PanelView:
    """What one panel shows: mean ± SD per leg over its strides (strides dropped by the NaN
    rule appended to ``dropped_log``), the normative band, the references, the toe-off lines
    and the stride counts in the title; against time when there are no strides."""
    xlim = (0.0, 100.0) if cycle else (min(leg.time_s[0] for leg in legs), max(leg.time_s[-1] for leg in legs))
    ticks = CYCLE_TICKS if cycle else None
    if not any(panel.measured):
        return PanelView(panel.title, panel.ylabel, xlim, ticks, not_measured=NOT_MEASURED)
    view = PanelView(panel.title, panel.ylabel, xlim, ticks)
    if not cycle:
        view.curves = [Curve(leg.time_s, data, leg.color, 1.4) for leg, data, measured
                       in zip(legs, panel.data, panel.measured) if measured]
        view.title = f"{panel.title}\nno strides: whole trial vs time"
        return view
    x = np.linspace(0.0, 100.0, points)
    if panel.key in norms:
        mean, sd, _ = norms[panel.key]
        view.bands.append(Band(np.linspace(0.0, 100.0, mean.size), mean - sd, mean + sd, _NORM_COLOR, 0.3, 1.5))
    counts = []
    for leg, data, measured in zip(legs, panel.data, panel.measured):
        if not measured:
            counts.append(f"{leg.side[0].upper()} not measured")
            continue
        st = cycle_stats(cycle_curves(leg.time_s, data, leg.strides, points))
        for k in np.flatnonzero(st.dropped):
            dropped_log.append(f"{panel.key}: {leg.side} stride {k}" if len(legs) > 1 else f"{panel.key}: stride {k}")
        if len(leg.strides) > 1:
            view.bands.append(Band(x, st.mean - st.sd, st.mean + st.sd, leg.color, 0.25, 2.0))
        view.curves.append(Curve(x, st.mean, leg.color, 1.8))
        if leg.toe_off is not None:
            view.vlines.append(VLine(leg.toe_off, leg.color if len(legs) > 1 else "0.2"))
        if len(legs) == 1:
            counts.append(_nstr(st))
        else:
            n_all, n = st.n_strides, int(st.n_used)
            counts.append(f"{leg.side[0].upper()} n = {n}" + (f" of {n_all}" if n != n_all else ""))
    for r, (label, c) in enumerate(refs.get(panel.key, ())):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            m = np.nanmean(c, axis=0)
        col = _REF_COLORS[r % len(_REF_COLORS)]
        view.curves.append(Curve(np.linspace(0.0, 100.0, c.shape[1]), m, col, 1.6, dashed=True, zorder=4.0))
        view.legend.append(LegendEntry(f"{label} (mean, n = {c.shape[0]})", col, lw=1.6, dashed=True))
    view.title = f"{panel.title}\n{', '.join(counts)}"
    return view


def _legend_entries(cycle: bool, legs: list[_Leg], norm_n: int | None) -> list[LegendEntry]:
    zero = LegendEntry("zero", ZERO_COLOR, lw=0.8)
    if not cycle:
        trials = [LegendEntry(f"{leg.side} trial" if len(legs) > 1 else "trial", leg.color, lw=1.4) for leg in legs]
        return trials + [zero]
    h = []
    for leg in legs:
        name = f"{leg.side} " if len(legs) > 1 else ""
        if len(leg.strides) == 1:
            h.append(LegendEntry(f"{leg.side}, 1 stride" if name else "the one stride", leg.color, lw=1.8))
        else:
            h += [LegendEntry(f"{name}mean over strides", leg.color, lw=1.8),
                  LegendEntry(f"{name}±1 SD", leg.color, "patch", alpha=0.25)]
        if leg.toe_off is not None:
            h.append(LegendEntry(f"{name}mean toe-off ({leg.toe_off:.0f} %)", leg.color if len(legs) > 1 else "0.2",
                                 dashed=True))
    if norm_n is not None:
        h.append(LegendEntry(f"normative mean ±1 SD (n = {norm_n})", _NORM_COLOR, "patch", alpha=0.3))
    return h + [zero]


def _figure(path: Path, panels: list[_Panel], grid: tuple[int, int], *, suptitle: str,
            notes: str, legs: list[_Leg], points, refs, norms, cycle: bool,
            dropped_log: list[str], figure_format: str) -> Path:
    nrows, ncols = grid
    views = [_panel_view(p, legs=legs, points=points, refs=refs, norms=norms, cycle=cycle, dropped_log=dropped_log)
             for p in panels]
    norm_n = max((n for key, (_, _, n) in norms.items() if any(p.key == key for p in panels)), default=None)
    spare = nrows * ncols > len(panels)
    fontsize = 12.0 if spare else 10.0
    page_w, page_h = FIGSIZE_IN[0] * DPI, FIGSIZE_IN[1] * DPI
    line_w = WRAP_SAFETY * (page_w - 2 * PAGE_PAD_PX)  # the suptitle is centred: its lines fit the page's width
    if spare:
        head = wrap_px(suptitle, line_w, fontsize)
    else:
        head = wrap_px(suptitle, line_w, fontsize) + "\n" + wrap_px("; ".join(notes.splitlines()), line_w, fontsize)
    # each suptitle line past three moves the panels down by one line (1.2 font sizes, px -> fraction)
    top = 0.86 - max(0, head.count("\n") - 2) * 1.2 * fontsize * (DPI / 72) / page_h
    entries = _legend_entries(cycle, legs, norm_n)
    view = FigureView(grid, views, "gait cycle (%)" if cycle else "time (s) — no strides", entries, head, fontsize,
                      "", Margins(bottom=0.07 if spare else 0.13, top=top, hspace=0.62 if nrows < 4 else 0.85))
    if spare:
        _fit_spare_cell(view, notes, page_w, page_h)
    return write_figure(view, path, figure_format)


WRAP_SAFETY = 0.95
"""Fraction of the room a wrapped line may fill: ``svg_plot.text_width`` has no kerning, and
matplotlib's Agg renderer draws a line a few px wider than the font's advance widths."""
SPARE_FONTS_PT = (9.0, 8.5, 8.0, 7.5, 7.0, 6.5)
"""Font sizes tried, largest first, for the spare cell's legend and notes until they fit the page."""


def _fit_spare_cell(view: FigureView, notes: str, page_w: float, page_h: float) -> None:
    """The spare cell's legend and notes sized to stay on the page: the legend in the largest
    font whose width fits between the cell's inset and the page's right edge, the notes wrapped
    to the width from the cell's left edge to the page's and in the largest font (8 pt at most)
    whose lines end above the page's bottom edge."""
    box = grid_boxes(view.grid[0], view.grid[1], view.margins, page_w, page_h)[len(view.panels)]
    room = WRAP_SAFETY * (page_w - PAGE_PAD_PX - box.x - SPARE_LEGEND_INSET_PX)
    view.legend_fontsize = next((fs for fs in SPARE_FONTS_PT if legend_size(view.legend, fs)[0] <= room),
                                SPARE_FONTS_PT[-1])
    width = WRAP_SAFETY * (page_w - PAGE_PAD_PX - box.x)
    for fs in (f for f in SPARE_FONTS_PT if f <= 8.0):
        view.notes_fontsize, view.notes = fs, wrap_px(notes, width, fs)
        lines = view.notes.count("\n") + 1
        bottom = spare_notes_y(view, box) + lines * LINE_SPACING * fs * PX_PER_PT
        if bottom <= page_h - PAGE_PAD_PX:
            break


def write_report(out_dir: str | PathLike, *, time_s, strides: Sequence[tuple[float, float]],
                 toe_off_pct: Sequence[float] | None, body_mass_kg: float, side: str,
                 angles_rad, moments_nm, grf_n, reaction_forces_n, title: str,
                 powers_w=None, measured: Sequence[str] | None = None,
                 reference: Mapping[str, np.ndarray] | None = None,
                 normative: Mapping[str, tuple] | None = None,
                 points: int = 101, figure_format: str = "svg") -> list[Path]:
    """One leg's report (:func:`write_legs_report` with one :class:`LegCurves`): the
    ``angles``, ``grf``, ``moments``, ``powers`` (when ``powers_w`` is given) and
    ``reaction_forces`` figures (``FIGURES``) as ``<name>.<figure_format>`` (svg, the default
    and fast; png or pdf through matplotlib) in ``out_dir`` (created if missing); returns their paths.

    Arrays are per frame of ``time_s``: ``angles_rad`` (frames, 7) and ``moments_nm``
    (frames, 7) in :data:`~legfoot_ros.core.conventions.DOF_NAMES` order and sign convention,
    ``grf_n`` (frames, 3), ``reaction_forces_n`` (frames, 4, 3) in
    :data:`~legfoot_ros.core.conventions.REACTION_JOINTS` order, ``powers_w`` (frames, 7)
    joint powers, W, generation +. Angles are drawn in degrees, moments in N·m/kg, powers in
    W/kg, forces in body weights (BW = ``body_mass_kg`` · 9.81 m/s²). DOFs not in ``measured``
    (default: all) are drawn as "not measured". With one stride there is no SD.

    ``strides`` (start, end) in s; ``toe_off_pct`` per stride in % of its cycle (NaN allowed;
    the dashed line is at their mean). With no strides the figures show the whole trial against
    time (s) and say so. ``reference`` overlays curves already in the figure's units on the
    gait-cycle axis: ``{"<panel key>[ <legend label>]": array (strides, points)}``, e.g.
    ``{"moments.talocrural_flexion lab ankle moment": curves}``; the dashed line is their mean
    (keys: :func:`reference_keys`). ``normative``: ``{panel key: (mean, sd, n)}`` on 0..100 %
    in the figure's units, drawn as a grey band behind the curves. References and bands are not
    drawn against time.
    """
    leg = LegCurves(side, time_s, strides, toe_off_pct, angles_rad, moments_nm, grf_n, reaction_forces_n,
                    powers_w, measured)
    return write_legs_report(out_dir, [leg], body_mass_kg=body_mass_kg, title=title, reference=reference,
                             normative=normative, points=points, figure_format=figure_format)


def write_legs_report(out_dir: str | PathLike, legs: Sequence[LegCurves], *, body_mass_kg: float, title: str,
                      reference: Mapping[str, np.ndarray] | None = None,
                      normative: Mapping[str, tuple] | None = None, points: int = 101,
                      figure_format: str = "svg", mass_note: str | None = None) -> list[Path]:
    """The report of one or both legs on the same axes (both: right green, left red, each its
    own mean ± SD over its strides and its toe-off); see :func:`write_report` for the figures,
    units and arguments. The power figure is drawn when every leg has powers. ``mass_note``: the
    footnote on body mass instead of ``body_mass_kg``'s (a visit of several subjects states each one's)."""
    if not legs:
        raise ValueError("legs: expected one or two legs, got none")
    check_format(figure_format)
    m = float(body_mass_kg)
    if not (math.isfinite(m) and m > 0):
        raise ValueError(f"body_mass_kg: expected a positive number, got {body_mass_kg!r}")
    sides = [leg.side for leg in legs]
    for sd in sides:
        if sd not in SIDES:
            raise ValueError(f"side: expected one of {SIDES}, got {sd!r}")
    if len(set(sides)) != len(sides):
        raise ValueError(f"legs: expected different sides, got {sides}")
    checked: list[_Leg] = []
    arrays = {"angles": [], "moments": [], "grf": [], "rf": [], "powers": []}
    for leg in legs:
        t = _as_time(leg.time_s)
        n = t.size

        def arr(name, a, shape, _n=n, _side=leg.side):
            a = np.asarray(a, dtype=float)
            if a.shape != (_n,) + shape:
                where = f"{_side} " if len(legs) > 1 else ""
                raise ValueError(f"{where}{name}: expected shape {(_n,) + shape}, got {a.shape}")
            return a

        arrays["angles"].append(arr("angles_rad", leg.angles_rad, (len(DOF_NAMES),)))
        arrays["moments"].append(arr("moments_nm", leg.moments_nm, (len(DOF_NAMES),)))
        arrays["powers"].append(None if leg.powers_w is None else arr("powers_w", leg.powers_w, (len(DOF_NAMES),)))
        arrays["grf"].append(arr("grf_n", leg.grf_n, (3,)))
        arrays["rf"].append(arr("reaction_forces_n", leg.reaction_forces_n, (len(REACTION_JOINTS), 3)))
        shown = set(DOF_NAMES if leg.measured is None else leg.measured)
        unknown = shown - set(DOF_NAMES)
        if unknown:
            raise ValueError(f"measured: expected DOF names {DOF_NAMES}, got {sorted(unknown)}")
        spans = _as_strides(leg.strides)
        toe_off = None
        if spans and leg.toe_off_pct is not None and len(leg.toe_off_pct):
            to = np.asarray(leg.toe_off_pct, dtype=float)
            if np.any(np.isfinite(to)):
                toe_off = float(np.nanmean(to))
        color = _LEG_COLORS[leg.side] if len(legs) > 1 else _MEAN_COLOR
        checked.append(_Leg(leg.side, t, spans, toe_off, color, shown))
    refs = _parse_reference(reference)
    norms = _parse_normative(normative)

    cycle = all(leg.strides for leg in checked)
    bw = m * G
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    counts = [len(leg.strides) for leg in checked]
    if not cycle:
        mode = "NO STRIDES: whole trial against time (s), not gait-cycle %"
    elif len(checked) > 1:
        mode = ", ".join(f"{leg.side} {len(leg.strides)} stride{'s' if len(leg.strides) != 1 else ''}"
                         for leg in checked) + (", mean ± 1 SD" if max(counts) > 1 else "") + ", 0–100 % gait cycle"
    elif counts[0] == 1:
        mode = "1 stride, 0–100 % gait cycle"
    else:
        mode = f"{counts[0]} strides, mean ± 1 SD, 0–100 % gait cycle"
    head = f"{title} — {' and '.join(sides)} side{'s' if len(sides) > 1 else ''} — {mode}"
    base = [mass_note or f"body mass {m:g}\u00a0kg; 1 BW = m·9.81 = {bw:.0f}\u00a0N"]  # no break before a unit
    if cycle:
        tos = [f"{leg.side} {leg.toe_off:.0f} %" if len(checked) > 1 else f"{leg.toe_off:.0f} %"
               for leg in checked if leg.toe_off is not None]
        base.append(f"mean toe-off {', '.join(tos)} (dashed)" if tos else "toe-off not given")
        base.append(f"strides with >{MAX_NAN_FRACTION:.0%} NaN in a curve are dropped from it")
    elif refs or norms:
        base.append("reference curves and bands not drawn (no gait cycle)")
    common = dict(legs=checked, points=points, refs=refs if cycle else {}, norms=norms if cycle else {},
                  cycle=cycle, figure_format=figure_format)

    dropped: list[str] = []
    paths = [
        _figure(out / "angles", _angle_panels([np.degrees(a) for a in arrays["angles"]], checked), (2, 4),
                suptitle=f"Joint angles (deg) — {head}",
                notes="\n".join(base + ["angles in degrees; sign: '+' direction on each y label"]),
                dropped_log=dropped, **common),
        _figure(out / "grf", _grf_panels([g / bw for g in arrays["grf"]], checked), (2, 2),
                suptitle=f"Ground reaction force (BW) — {head}",
                notes="\n".join(base + ["ground reaction force on the foot in body weights, "
                                        "lab frame components (z up)"]),
                dropped_log=dropped, **common),
        _figure(out / "moments", _moment_panels([a / m for a in arrays["moments"]], checked), (2, 4),
                suptitle=f"Joint moments (N·m/kg) — {head}",
                notes="\n".join(base + ["net moment of the proximal on the distal segment, "
                                        "divided by body mass; '+' sense on each y label"]),
                dropped_log=dropped, **common),
    ]
    if all(p is not None for p in arrays["powers"]):
        paths.append(_figure(out / "powers", _power_panels([p / m for p in arrays["powers"]], checked), (2, 4),
                             suptitle=f"Joint powers (W/kg) — {head}",
                             notes="\n".join(base + ["power of the net joint moment (moment × joint angular "
                                                     "velocity), divided by body mass; + generation, − absorption"]),
                             dropped_log=dropped, **common))
    paths.append(_figure(out / "reaction_forces", _reaction_panels([f / bw for f in arrays["rf"]], checked), (4, 3),
                         suptitle=f"Internal joint reaction forces (BW) — {head}",
                         notes="\n".join(base + ["force of the proximal on the distal body"]),
                         dropped_log=dropped, **common))
    if dropped:
        warnings.warn("write_report: strides dropped (>20 % NaN): " + ", ".join(dropped),
                      RuntimeWarning, stacklevel=2)
    return paths
