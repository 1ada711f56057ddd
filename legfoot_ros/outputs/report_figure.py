"""The report's pages as data, drawn by either backend.

:class:`FigureView` (a grid of :class:`PanelView`: curves, bands, dashed lines, titles, legends)
and :class:`TableView` (the spatiotemporal table) hold what a page shows, in the figure's units;
:func:`write_figure` and :func:`write_table` draw them as SVG with :mod:`.svg_plot` (no
matplotlib: a few ms a page) or as PNG/PDF with matplotlib (imported there, object API with
an Agg canvas: about 0.3 s a page). Both backends use one layout: 12 × 8 in at 100 dpi
(1200 × 800 px) and the same margins (:class:`~.svg_plot.Margins`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from legfoot_ros.core.errors import LegfootError

from legfoot_ros.outputs import svg_plot
from legfoot_ros.outputs.svg_plot import LegendEntry, Margins

FIGSIZE_IN = (12.0, 8.0)
DPI = 100
FORMATS = ("svg", "png", "pdf")
"""Figure formats; svg is drawn without matplotlib."""
ZERO_COLOR = "0.35"
_WIDTH_PX, _HEIGHT_PX = FIGSIZE_IN[0] * DPI, FIGSIZE_IN[1] * DPI


class FigureFormatError(LegfootError, ValueError):
    """A figure format that is not one of :data:`FORMATS`."""


@dataclass(frozen=True)
class Curve:
    """A line of (``x``, ``y``) in data units (NaN: a gap), ``lw`` in pt."""

    x: np.ndarray
    y: np.ndarray
    color: str
    lw: float
    dashed: bool = False
    zorder: float = 3.0


@dataclass(frozen=True)
class Band:
    """The area between ``lo`` and ``hi`` over ``x`` (NaN: a gap)."""

    x: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    color: str
    alpha: float
    zorder: float = 2.0


@dataclass(frozen=True)
class VLine:
    """A vertical line at data ``x`` across the panel."""

    x: float
    color: str
    lw: float = 1.0
    dashed: bool = True
    zorder: float = 1.0


@dataclass
class PanelView:
    """One panel: ``not_measured`` (the centred text of a panel without data, no y ticks) or a
    zero line and the curves, bands and vertical lines; ``legend`` the panel's own
    (upper right); ``xticks`` None: nice ticks within ``xlim``."""

    title: str
    ylabel: str
    xlim: tuple[float, float]
    xticks: Sequence[float] | None = None
    curves: list[Curve] = field(default_factory=list)
    bands: list[Band] = field(default_factory=list)
    vlines: list[VLine] = field(default_factory=list)
    legend: list[LegendEntry] = field(default_factory=list)
    not_measured: str | None = None


@dataclass
class FigureView:
    """A page of panels on a ``grid`` (rows, columns), filled row by row. With a spare grid
    cell the legend and ``notes`` go there (the panel above it gets x tick labels); without,
    the legend goes along the bottom and ``notes`` should be in ``suptitle``."""

    grid: tuple[int, int]
    panels: list[PanelView]
    xlabel: str
    legend: list[LegendEntry]
    suptitle: str
    suptitle_fontsize: float
    notes: str
    margins: Margins
    legend_fontsize: float = 9.0
    """pt of the figure's legend (smaller where the spare cell is narrow: ``report._figure`` fits it)."""
    legend_ncols: int | None = None
    """Columns of a bottom legend (None: as many as entries, at most 6)."""
    notes_fontsize: float = 8.0
    notes_y: float | None = None
    """px from the top where the spare cell's notes begin (None: below the legend, at least halfway down the cell)."""

    @property
    def spare(self) -> bool:
        return self.grid[0] * self.grid[1] > len(self.panels)


@dataclass
class TableView:
    """A table page: ``columns`` headers (bold), ``rows`` of cells, ``col_widths`` in
    fractions of the page width, ``notes`` lines below the table."""

    title: str
    columns: list[str]
    rows: list[list[str]]
    col_widths: list[float]
    notes: str


def check_format(figure_format: str) -> str:
    """``figure_format`` if it is one of :data:`FORMATS`, else :class:`FigureFormatError`."""
    if figure_format not in FORMATS:
        raise FigureFormatError(f"figure_format: expected one of {FORMATS}, got {figure_format!r}")
    return figure_format


def write_figure(view: FigureView, path: Path, figure_format: str) -> Path:
    """``path`` with the suffix of ``figure_format``: the page drawn; returns that path."""
    return _write(view, path, figure_format, _svg_figure, _mpl_figure)


def write_table(view: TableView, path: Path, figure_format: str) -> Path:
    """``path`` with the suffix of ``figure_format``: the table page drawn; returns that path."""
    return _write(view, path, figure_format, _svg_table, _mpl_table)


def _write(view, path: Path, figure_format: str, svg, mpl) -> Path:
    out = Path(path).with_suffix("." + check_format(figure_format))
    if figure_format == "svg":
        svg(view).save(out)
    else:
        mpl(view).savefig(out, dpi=DPI, format=figure_format)
    return out


# --------------------------------------------------------------------------- SVG


SPARE_LEGEND_INSET_PX = 6.0
"""The spare cell's legend starts this far right of and below the cell's corner."""
PAGE_PAD_PX = 6.0
"""Least distance of a text from the page's edges."""


def spare_notes_y(view: FigureView, box: svg_plot.Box) -> float:
    """px from the top where the spare cell's notes begin: below the legend (one line apart), at
    least halfway down the cell."""
    _, h = svg_plot.legend_size(view.legend, view.legend_fontsize)
    below_legend = box.y + SPARE_LEGEND_INSET_PX + h + 1.5 * view.legend_fontsize * svg_plot.PX_PER_PT
    return max(box.y + 0.55 * box.h, below_legend)


def bottom_legend_ncols(view: FigureView) -> int:
    """Columns of a bottom legend: ``legend_ncols``, else the most (at most 6, at most one per
    entry) whose legend fits the page's width."""
    if view.legend_ncols is not None:
        return view.legend_ncols
    for ncols in range(min(len(view.legend), 6), 1, -1):
        if svg_plot.legend_size(view.legend, view.legend_fontsize, ncols)[0] <= _WIDTH_PX - 2 * PAGE_PAD_PX:
            return ncols
    return 1


def _below_is_empty(i: int, n: int, grid: tuple[int, int]) -> bool:
    """The panel ``i`` of ``n`` has no panel below it (bottom row or above a spare cell)."""
    return i + grid[1] >= n


def _svg_figure(view: FigureView) -> svg_plot.Figure:
    fig = svg_plot.Figure(_WIDTH_PX, _HEIGHT_PX)
    nrows, ncols = view.grid
    axes = fig.subplots(nrows, ncols, view.margins)
    n = len(view.panels)
    for i, (ax, p) in enumerate(zip(axes, view.panels)):
        if not p.not_measured:
            ax.axhline(0.0, color=ZERO_COLOR, lw=0.8, zorder=1)
        for b in p.bands:
            ax.fill_between(b.x, b.lo, b.hi, color=b.color, alpha=b.alpha, zorder=b.zorder)
        for c in p.curves:
            ax.plot(c.x, c.y, color=c.color, lw=c.lw, dashed=c.dashed, zorder=c.zorder)
        for v in p.vlines:
            ax.axvline(v.x, color=v.color, lw=v.lw, dashed=v.dashed, zorder=v.zorder)
        if p.not_measured:
            ax.center_text(p.not_measured, fontsize=9, color="0.3")
            ax.show_yticks = ax.grid = False
        if p.legend:
            ax.legend(p.legend, fontsize=7)
        ax.set_xlim(*p.xlim)
        if p.xticks is not None:
            ax.set_xticks(p.xticks)
        ax.title, ax.ylabel = p.title, p.ylabel
        ax.show_xticklabels = _below_is_empty(i, n, view.grid)
        ax.xlabel = view.xlabel if ax.show_xticklabels else ""
    del fig.axes[n:]
    if view.spare:
        box = axes[n].box
        fig.legend(view.legend, box.x + SPARE_LEGEND_INSET_PX, box.y + SPARE_LEGEND_INSET_PX,
                   fontsize=view.legend_fontsize)
        fig.text(box.x, spare_notes_y(view, box) if view.notes_y is None else view.notes_y, view.notes,
                 fontsize=view.notes_fontsize)
    else:
        fig.legend(view.legend, _WIDTH_PX / 2, _HEIGHT_PX - 6, fontsize=view.legend_fontsize,
                   ncols=bottom_legend_ncols(view), anchor="s")
    fig.suptitle(view.suptitle, fontsize=view.suptitle_fontsize)
    return fig


def _svg_table(view: TableView) -> svg_plot.Figure:
    fig = svg_plot.Figure(_WIDTH_PX, _HEIGHT_PX)
    fig.suptitle(view.title, fontsize=12)
    x0, top, row_h, fs = 28.0, 45.0, 33.0, 11.0
    widths = [w * (_WIDTH_PX - 2 * x0) / sum(view.col_widths) for w in view.col_widths]
    lefts = np.concatenate(([x0], x0 + np.cumsum(widths)[:-1]))
    for r, cells in enumerate([view.columns] + view.rows):
        y = top + r * row_h
        for left, w, text in zip(lefts, widths, cells):
            fig.rect(left, y, w, row_h, lw=1.0)
            fig.text(left + 28.0, y + row_h / 2, text, fontsize=fs, valign="center",
                     weight="bold" if r == 0 else None)
    fig.text(4.0, top + (len(view.rows) + 1) * row_h + 80.0, view.notes, fontsize=8.5)
    return fig


# --------------------------------------------------------------------------- matplotlib


def _mpl_key(k: LegendEntry):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if k.kind == "patch":
        return Patch(color=k.color, alpha=k.alpha, label=k.label)
    return Line2D([], [], color=k.color, lw=k.lw, ls="--" if k.dashed else "-", alpha=k.alpha, label=k.label)


def _mpl_figure(view: FigureView):
    from matplotlib.figure import Figure

    nrows, ncols = view.grid
    m = view.margins
    # a fixed layout: matplotlib's constrained layout measures every text several times (about
    # 0.5 s a figure)
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI)
    fig.subplots_adjust(left=m.left, right=m.right, bottom=m.bottom, top=m.top, wspace=m.wspace, hspace=m.hspace)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True)
    flat = list(axes.ravel())
    for ax, p in zip(flat, view.panels):
        if not p.not_measured:
            ax.axhline(0.0, color=ZERO_COLOR, lw=0.8, zorder=1)
        for b in p.bands:
            ax.fill_between(b.x, b.lo, b.hi, color=b.color, alpha=b.alpha, lw=0, zorder=b.zorder)
        for c in p.curves:
            ax.plot(c.x, c.y, color=c.color, lw=c.lw, ls="--" if c.dashed else "-", zorder=c.zorder)
        for v in p.vlines:
            ax.axvline(v.x, color=v.color, lw=v.lw, ls="--" if v.dashed else "-", zorder=v.zorder)
        if p.not_measured:
            ax.text(0.5, 0.5, p.not_measured, transform=ax.transAxes, ha="center", va="center", fontsize=9,
                    color="0.3")
            ax.set_yticks([])
        else:
            ax.grid(True, lw=0.3, alpha=0.5)
        if p.legend:
            ax.legend(handles=[_mpl_key(k) for k in p.legend], loc="best", fontsize=7, framealpha=0.8)
        ax.set_xlim(*p.xlim)
        if p.xticks is not None:
            ax.set_xticks(p.xticks)
        ax.set_title(p.title, fontsize=9)
        ax.set_ylabel(p.ylabel, fontsize=8)
        ax.tick_params(labelsize=8)
    for ax in axes[-1]:
        ax.set_xlabel(view.xlabel, fontsize=9)
    spare = flat[len(view.panels):]
    handles = [_mpl_key(k) for k in view.legend]
    if spare:
        for ax in spare:
            ax.set_axis_off()
            i = flat.index(ax)
            if i >= ncols:
                flat[i - ncols].tick_params(labelbottom=True)
                flat[i - ncols].set_xlabel(view.xlabel, fontsize=9)
        box = spare[0]
        cell = svg_plot.grid_boxes(nrows, ncols, m, _WIDTH_PX, _HEIGHT_PX)[len(view.panels)]
        box.legend(handles=handles, loc="upper left", fontsize=view.legend_fontsize, frameon=False)
        top = spare_notes_y(view, cell) if view.notes_y is None else view.notes_y
        box.text(0.0, 1.0 - (top - cell.y) / cell.h, view.notes, transform=box.transAxes, va="top", ha="left",
                 fontsize=view.notes_fontsize)
    else:
        fig.legend(handles=handles, loc="lower center", ncols=bottom_legend_ncols(view), fontsize=view.legend_fontsize,
                   frameon=False)
    fig.suptitle(view.suptitle, fontsize=view.suptitle_fontsize)
    return fig


def _mpl_table(view: TableView):
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout="constrained")
    ax = fig.subplots()
    ax.set_axis_off()
    table = ax.table(cellText=view.rows, colLabels=view.columns, loc="upper center", cellLoc="left", colLoc="left",
                     colWidths=view.col_widths)
    table.auto_set_font_size(False)
    table.set_fontsize(11)
    table.scale(1.0, 1.6)
    for (r, _), cell in table.get_celld().items():
        if r == 0:
            cell.set_text_props(weight="bold")
    ax.text(0.0, 0.40, view.notes, transform=ax.transAxes, va="top", ha="left", fontsize=8.5)
    fig.suptitle(view.title, fontsize=12)
    return fig


__all__ = ["Band", "Curve", "DPI", "FIGSIZE_IN", "FORMATS", "FigureFormatError", "FigureView", "LegendEntry",
           "PanelView", "TableView", "VLine", "check_format", "write_figure", "write_table"]
