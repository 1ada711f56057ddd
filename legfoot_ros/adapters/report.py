"""Gait-cycle report figures like the thesis's chapter VI (figures 6.2-6.17).

:func:`cycle_curves` cuts a trial's signals into strides and resamples each stride on
0..100 % of its own duration; :func:`cycle_stats` gives the mean and ±1 SD over strides;
:func:`write_report` draws the figures of ``FIGURES`` (angles, GRF, moments, powers, reaction
forces; PNG, SVG or PDF) with the mean curve, the ±1 SD band, a dashed line at the mean
toe-off, a zero line and the number of strides in every panel title.

Units of the figures: angles in degrees; joint moments in N·m/kg (divided by body mass, as the
thesis); joint powers in W/kg (generation +); ground reaction and internal reaction forces in body weights, BW = m·g with
g = 9.81 m/s² (the thesis normalizes by body mass; 1 BW = 9.81 N/kg). Sign labels come from
:mod:`legfoot_ros.core.conventions`.

NaN (occluded markers, gaps, no contact) stays NaN: a stride resampled across a NaN sample is
NaN there. The mean and SD are ``nanmean``/``nanstd`` (sample SD, ``ddof=1``) over the strides;
a stride with more than 20 % of its points NaN in one curve is dropped from that curve and
reported (``CycleStats.dropped`` and the panel title).

Matplotlib is imported only by :func:`write_report`, through its object API (``Figure`` +
Agg canvas): no pyplot, no global backend switch, no display.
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

G = 9.81
"""Gravity used for body weight, m/s² (BW = body_mass_kg · G)."""

MAX_NAN_FRACTION = 0.2
"""A stride with more NaN than this fraction of its points in a curve is dropped from it."""

FIGSIZE_IN = (12.0, 8.0)
DPI = 100
AXES = ("x", "y", "z")
FIGURES = ("angles", "grf", "moments", "powers", "reaction_forces")
"""The report's figures, one file each: ``<name>.<format>``."""
FORMATS = ("png", "svg", "pdf")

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
class _Panel:
    key: str          # reference key, e.g. "moments.talocrural_flexion"
    title: str
    ylabel: str
    data: np.ndarray  # (frames,) in display units
    measured: bool = True  # False: the marker set cannot measure this joint; drawn as "not measured"


def _pretty(name: str) -> str:
    name = name.replace("_", " ")
    return name[:1].upper() + name[1:]


def _wrap(text: str, width: int = 28) -> str:
    return "\n".join(textwrap.wrap(text, width)) or text


def _angle_panels(angles_deg: np.ndarray, measured: set[str]) -> list[_Panel]:
    return [_Panel(f"angles.{c.name}", _pretty(c.name),
                   "deg\n" + _wrap(f"{c.positive_angle.replace('->', '→')}\u00a0+"), angles_deg[:, i],
                   c.name in measured)
            for i, c in enumerate(DOF_CONVENTIONS)]


def _moment_panels(moments_nkg: np.ndarray, measured: set[str]) -> list[_Panel]:
    return [_Panel(f"moments.{c.name}", _pretty(c.name) + " moment",
                   "N·m/kg\n" + _wrap(f"{c.positive_moment.replace('->', '→')}\u00a0+"),
                   moments_nkg[:, i], c.name in measured)
            for i, c in enumerate(DOF_CONVENTIONS)]


def _power_panels(power_wkg: np.ndarray, measured: set[str]) -> list[_Panel]:
    return [_Panel(f"powers.{c.name}", _pretty(c.name) + " power", "W/kg\ngeneration\u00a0+", power_wkg[:, i],
                   c.name in measured)
            for i, c in enumerate(DOF_CONVENTIONS)]


def _grf_panels(grf_bw: np.ndarray) -> list[_Panel]:
    return [_Panel(f"grf.{a}", f"GRF {a}", f"BW\n{a} +", grf_bw[:, i]) for i, a in enumerate(AXES)]


def _reaction_panels(rf_bw: np.ndarray) -> list[_Panel]:
    return [_Panel(f"reaction_forces.{j}.{a}", f"{_pretty(j)} {a}", f"BW\n{a} +", rf_bw[:, r, i])
            for r, j in enumerate(REACTION_JOINTS) for i, a in enumerate(AXES)]


def reference_keys() -> list[str]:
    """Panel keys a ``reference`` entry of :func:`write_report` may name."""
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


def _nstr(st: CycleStats) -> str:
    n_all, n = st.n_strides, int(st.n_used)
    if n == n_all:
        return f"n = {n} stride" + ("s" if n != 1 else "")
    return f"n = {n} of {n_all} ({n_all - n} dropped: >{MAX_NAN_FRACTION:.0%} NaN)"


def _draw_panel(ax, panel: _Panel, *, time_s, strides, points, toe_off, refs, cycle: bool,
                dropped_log: list[str]):
    ax.axhline(0.0, color="0.35", lw=0.8, zorder=1)
    if not panel.measured:
        ax.text(0.5, 0.5, "not measured\n(the marker set makes\nthis joint rigid)", transform=ax.transAxes,
                ha="center", va="center", fontsize=9, color="0.3")
        ax.set_title(panel.title, fontsize=9)
        ax.set_ylabel(panel.ylabel, fontsize=8)
        ax.tick_params(labelsize=8)
        if cycle:
            ax.set_xlim(0.0, 100.0)
        return
    if cycle:
        x = np.linspace(0.0, 100.0, points)
        st = cycle_stats(cycle_curves(time_s, panel.data, strides, points))
        for k in np.flatnonzero(st.dropped):
            dropped_log.append(f"{panel.key}: stride {k}")
        if len(strides) > 1:
            ax.fill_between(x, st.mean - st.sd, st.mean + st.sd, color=_MEAN_COLOR, alpha=0.25,
                            lw=0, label="±1 SD", zorder=2)
        ax.plot(x, st.mean, color=_MEAN_COLOR, lw=1.8, label="mean" if len(strides) > 1 else "stride", zorder=3)
        if toe_off is not None:
            ax.axvline(toe_off, color="0.2", ls="--", lw=1.0, label=f"toe-off {toe_off:.0f} %",
                       zorder=1)
        ref_lines = []
        for r, (label, c) in enumerate(refs.get(panel.key, ())):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                m = np.nanmean(c, axis=0)
            ref_lines += ax.plot(np.linspace(0.0, 100.0, c.shape[1]), m,
                                 color=_REF_COLORS[r % len(_REF_COLORS)], ls="--", lw=1.6,
                                 label=f"{label} (mean, n = {c.shape[0]})", zorder=4)
        if ref_lines:
            ax.legend(handles=ref_lines, loc="best", fontsize=7, framealpha=0.8)
        ax.set_xlim(0.0, 100.0)
        ax.set_xticks(np.arange(0, 101, 20))
        ax.set_title(f"{panel.title}\n{_nstr(st)}", fontsize=9)
    else:
        ax.plot(time_s, panel.data, color=_MEAN_COLOR, lw=1.4, label="trial", zorder=3)
        ax.set_xlim(time_s[0], time_s[-1])
        ax.set_title(f"{panel.title}\nno strides: whole trial vs time", fontsize=9)
    ax.set_ylabel(panel.ylabel, fontsize=8)
    ax.tick_params(labelsize=8)
    ax.grid(True, lw=0.3, alpha=0.5)


def _legend_handles(cycle: bool, toe_off, n_strides: int):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if not cycle:
        return [Line2D([], [], color=_MEAN_COLOR, lw=1.4, label="trial"),
                Line2D([], [], color="0.35", lw=0.8, label="zero")]
    if n_strides == 1:
        h = [Line2D([], [], color=_MEAN_COLOR, lw=1.8, label="the one stride")]
    else:
        h = [Line2D([], [], color=_MEAN_COLOR, lw=1.8, label="mean over strides"),
             Patch(color=_MEAN_COLOR, alpha=0.25, label="±1 SD")]
    if toe_off is not None:
        h.append(Line2D([], [], color="0.2", ls="--", lw=1.0, label=f"mean toe-off ({toe_off:.0f} %)"))
    h.append(Line2D([], [], color="0.35", lw=0.8, label="zero"))
    return h


def _figure(path: Path, panels: list[_Panel], grid: tuple[int, int], *, suptitle: str,
            notes: str, time_s, strides, points, toe_off, refs, cycle: bool,
            dropped_log: list[str], figure_format: str) -> Path:
    from matplotlib.figure import Figure

    nrows, ncols = grid
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True)
    flat = list(axes.ravel())
    for ax, panel in zip(flat, panels):
        _draw_panel(ax, panel, time_s=time_s, strides=strides, points=points, toe_off=toe_off,
                    refs=refs, cycle=cycle, dropped_log=dropped_log)
    xlabel = "gait cycle (%)" if cycle else "time (s) — no strides"
    for ax in axes[-1]:
        ax.set_xlabel(xlabel, fontsize=9)
    spare = flat[len(panels):]
    handles = _legend_handles(cycle, toe_off, len(strides))
    if spare:
        # a free grid cell holds the legend and the notes; the panel above it gets its x ticks
        for ax in spare:
            ax.set_axis_off()
            above = flat[flat.index(ax) - ncols] if flat.index(ax) >= ncols else None
            if above is not None:
                above.tick_params(labelbottom=True)
                above.set_xlabel(xlabel, fontsize=9)
        box = spare[0]
        box.legend(handles=handles, loc="upper left", fontsize=9, frameon=False)
        text = "\n".join(_wrap(line, 46) for line in notes.splitlines())
        box.text(0.0, 0.45, text, transform=box.transAxes, va="top", ha="left", fontsize=8)
        fig.suptitle(suptitle, fontsize=12)
    else:
        fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=9,
                   frameon=False)
        fig.suptitle(suptitle + "\n" + "\n".join(textwrap.wrap("; ".join(notes.splitlines()), 150)),
                     fontsize=10)
    path = path.with_suffix("." + figure_format)
    fig.savefig(path, dpi=DPI, format=figure_format)
    return path


def write_report(out_dir: str | PathLike, *, time_s, strides: Sequence[tuple[float, float]],
                 toe_off_pct: Sequence[float] | None, body_mass_kg: float, side: str,
                 angles_rad, moments_nm, grf_n, reaction_forces_n, title: str,
                 powers_w=None, measured: Sequence[str] | None = None,
                 reference: Mapping[str, np.ndarray] | None = None,
                 points: int = 101, figure_format: str = "png") -> list[Path]:
    """Write ``angles``, ``grf``, ``moments``, ``powers`` (when ``powers_w`` is given) and
    ``reaction_forces`` figures (``FIGURES``) as ``<name>.<figure_format>`` (png, svg or pdf)
    into ``out_dir`` (created if missing) and return their paths.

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
    (keys: :func:`reference_keys`). References are not drawn against time.
    """
    t = _as_time(time_s)
    n = t.size
    spans = _as_strides(strides)
    if side not in SIDES:
        raise ValueError(f"side: expected one of {SIDES}, got {side!r}")
    m = float(body_mass_kg)
    if not (math.isfinite(m) and m > 0):
        raise ValueError(f"body_mass_kg: expected a positive number, got {body_mass_kg!r}")

    def arr(name, a, shape):
        a = np.asarray(a, dtype=float)
        if a.shape != (n,) + shape:
            raise ValueError(f"{name}: expected shape {(n,) + shape}, got {a.shape}")
        return a

    if figure_format not in FORMATS:
        raise ValueError(f"figure_format: expected one of {FORMATS}, got {figure_format!r}")
    angles = arr("angles_rad", angles_rad, (len(DOF_NAMES),))
    moments = arr("moments_nm", moments_nm, (len(DOF_NAMES),))
    powers = None if powers_w is None else arr("powers_w", powers_w, (len(DOF_NAMES),))
    shown = set(DOF_NAMES if measured is None else measured)
    unknown = shown - set(DOF_NAMES)
    if unknown:
        raise ValueError(f"measured: expected DOF names {DOF_NAMES}, got {sorted(unknown)}")
    grf = arr("grf_n", grf_n, (3,))
    rf = arr("reaction_forces_n", reaction_forces_n, (len(REACTION_JOINTS), 3))
    refs = _parse_reference(reference)

    cycle = len(spans) > 0
    toe_off = None
    if cycle and toe_off_pct is not None and len(toe_off_pct):
        to = np.asarray(toe_off_pct, dtype=float)
        if np.any(np.isfinite(to)):
            toe_off = float(np.nanmean(to))

    bw = m * G
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    if cycle and len(spans) == 1:
        mode = "1 stride, 0–100 % gait cycle"
    elif cycle:
        mode = f"{len(spans)} strides, mean ± 1 SD, 0–100 % gait cycle"
    else:
        mode = "NO STRIDES: whole trial against time (s), not gait-cycle %"
    head = f"{title} — {side} side — {mode}"
    base = [f"body mass {m:g} kg; 1 BW = m·9.81 = {bw:.0f} N"]
    if cycle:
        base.append(f"mean toe-off {toe_off:.0f} % (dashed)" if toe_off is not None
                    else "toe-off not given")
        base.append(f"strides with >{MAX_NAN_FRACTION:.0%} NaN in a curve are dropped from it")
    elif refs:
        base.append("reference curves not drawn (no gait cycle)")
    common = dict(time_s=t, strides=spans, points=points, toe_off=toe_off,
                  refs=refs if cycle else {}, cycle=cycle, figure_format=figure_format)

    dropped: list[str] = []
    paths = [
        _figure(out / "angles", _angle_panels(np.degrees(angles), shown), (2, 4),
                suptitle=f"Joint angles (deg) — {head}",
                notes="\n".join(base + ["angles in degrees; sign: '+' direction on each y label"]),
                dropped_log=dropped, **common),
        _figure(out / "grf", _grf_panels(grf / bw), (2, 2),
                suptitle=f"Ground reaction force (BW) — {head}",
                notes="\n".join(base + ["ground reaction force on the foot in body weights, "
                                        "lab frame components (z up)"]),
                dropped_log=dropped, **common),
        _figure(out / "moments", _moment_panels(moments / m, shown), (2, 4),
                suptitle=f"Joint moments (N·m/kg) — {head}",
                notes="\n".join(base + ["net moment of the proximal on the distal segment, "
                                        "divided by body mass; '+' sense on each y label"]),
                dropped_log=dropped, **common),
    ]
    if powers is not None:
        paths.append(_figure(out / "powers", _power_panels(powers / m, shown), (2, 4),
                             suptitle=f"Joint powers (W/kg) — {head}",
                             notes="\n".join(base + ["power of the net joint moment (moment × joint angular "
                                                     "velocity), divided by body mass; + generation, − absorption"]),
                             dropped_log=dropped, **common))
    paths += [
        _figure(out / "reaction_forces", _reaction_panels(rf / bw), (4, 3),
                suptitle=f"Internal joint reaction forces (BW) — {head}",
                notes="\n".join(base + ["force of the proximal on the distal body"]),
                dropped_log=dropped, **common),
    ]
    if dropped:
        warnings.warn("write_report: strides dropped (>20 % NaN): " + ", ".join(dropped),
                      RuntimeWarning, stacklevel=2)
    return paths
