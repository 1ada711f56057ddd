"""A small SVG writer for the report's figures: a grid of panels with lines, bands, ticks and text.

No matplotlib (nor rclpy, rerun): a figure is a string built in a few milliseconds. Coordinates
are px of a ``width`` × ``height`` viewBox (default 1200 × 800: 12 × 8 in at 100 dpi), y down;
font sizes and line widths are in points as matplotlib's (1 pt = :data:`PX_PER_PT` px), colours
matplotlib's names for the default cycle (``"C0"`` .. ``"C9"``), grey levels (``"0.35"``) or
``#rrggbb``. Text is measured by an estimate (DejaVu Sans widths, :func:`text_width`); the
viewer lays it out (``text-anchor``), so only legends and y labels depend on the estimate.
Numbers are written with 2 decimals of px.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from html import escape
from os import PathLike
from pathlib import Path
from typing import Sequence

import numpy as np

from legfoot_ros.core.errors import LegfootError

DPI = 100
PX_PER_PT = DPI / 72.0
"""px per typographic point at 100 dpi."""
LINE_SPACING = 1.2
"""Distance of two text lines' baselines, in font sizes (matplotlib's)."""
FONT_FAMILY = "DejaVu Sans, Bitstream Vera Sans, Arial, Helvetica, sans-serif"

CYCLE = {"C0": "#1f77b4", "C1": "#ff7f0e", "C2": "#2ca02c", "C3": "#d62728", "C4": "#9467bd",
         "C5": "#8c564b", "C6": "#e377c2", "C7": "#7f7f7f", "C8": "#bcbd22", "C9": "#17becf"}
"""matplotlib's default colour cycle."""
_NAMED = {"black": "#000000", "white": "#ffffff", "none": "none"}
GRID_COLOR = "#b0b0b0"

_TICK_LEN_PT = 3.5
_TICK_PAD_PT = 3.5
_LABEL_PAD_PT = 4.0
_TITLE_PAD_PT = 6.0


class SvgPlotError(LegfootError, ValueError):
    """A figure cannot be drawn as asked (a bad colour, grid, or array shape)."""


def color(spec: str) -> str:
    """``#rrggbb`` of a colour given as ``"C0"``..``"C9"``, a grey level ``"0"``..``"1"``,
    ``black``/``white``/``none`` or ``#rrggbb`` itself."""
    s = str(spec).strip()
    if s in CYCLE:
        return CYCLE[s]
    if s.lower() in _NAMED:
        return _NAMED[s.lower()]
    if s.startswith("#") and len(s) in (4, 7):
        return s.lower()
    try:
        level = float(s)
    except ValueError:
        raise SvgPlotError(f"colour {spec!r}: expected C0..C9, a grey level 0..1, a name or #rrggbb") from None
    if not 0.0 <= level <= 1.0:
        raise SvgPlotError(f"colour {spec!r}: a grey level is between 0 and 1")
    return "#{0:02x}{0:02x}{0:02x}".format(int(round(level * 255)))


def _n(v: float) -> str:
    """A px number with at most 2 decimals, trailing zeros dropped."""
    s = f"{v:.2f}"
    if s.endswith("00"):
        s = s[:-3]
    elif s.endswith("0"):
        s = s[:-1]
    return "0" if s == "-0" else s


_WIDTH_EM: dict[str, float] = {
    ' ': 0.318, '!': 0.401, '"': 0.46, '#': 0.838, '$': 0.636, '%': 0.95, '&': 0.78, "'": 0.275, '(': 0.39,
    ')': 0.39, '*': 0.5, '+': 0.838, ',': 0.318, '-': 0.361, '.': 0.318, '/': 0.337,
    **dict.fromkeys("0123456789", 0.636), ':': 0.337, ';': 0.337, '<': 0.838, '=': 0.838, '>': 0.838, '?': 0.531,
    '@': 1.0, 'A': 0.684, 'B': 0.686, 'C': 0.698, 'D': 0.77, 'E': 0.632, 'F': 0.575, 'G': 0.775, 'H': 0.752,
    'I': 0.295, 'J': 0.295, 'K': 0.656, 'L': 0.557, 'M': 0.863, 'N': 0.748, 'O': 0.787, 'P': 0.603, 'Q': 0.787,
    'R': 0.695, 'S': 0.635, 'T': 0.611, 'U': 0.732, 'V': 0.684, 'W': 0.989, 'X': 0.685, 'Y': 0.611, 'Z': 0.685,
    '[': 0.39, '\\': 0.337, ']': 0.39, '^': 0.838, '_': 0.5, '`': 0.5, 'a': 0.613, 'b': 0.635, 'c': 0.55,
    'd': 0.635, 'e': 0.615, 'f': 0.352, 'g': 0.635, 'h': 0.634, 'i': 0.278, 'j': 0.278, 'k': 0.579, 'l': 0.278,
    'm': 0.974, 'n': 0.634, 'o': 0.612, 'p': 0.635, 'q': 0.635, 'r': 0.411, 's': 0.521, 't': 0.392, 'u': 0.634,
    'v': 0.592, 'w': 0.818, 'x': 0.592, 'y': 0.592, 'z': 0.525, '{': 0.636, '|': 0.337, '}': 0.636, '~': 0.838,
    '±': 0.838, '·': 0.318, '–': 0.5, '—': 1.0, '→': 0.838, '°': 0.5, 'µ': 0.636, '×': 0.838, '²': 0.401,
    '³': 0.401, '≥': 0.838, '≤': 0.838, 'Δ': 0.684, '\u00a0': 0.318}
"""Advance widths (em) of DejaVu Sans's glyphs (the font's hmtx / 2048 units per em), without kerning."""


def text_width(text: str, fontsize_pt: float) -> float:
    """Estimated px width of the widest line of ``text`` in DejaVu Sans of ``fontsize_pt``."""
    def em(line: str) -> float:
        return sum(_WIDTH_EM.get(ch, 0.72 if ch.isupper() else 0.6) for ch in line)
    return max((em(line) for line in text.split("\n")), default=0.0) * fontsize_pt * PX_PER_PT


# --------------------------------------------------------------------------- ticks


def nice_step(span: float, max_intervals: int) -> float:
    """The smallest step 1, 2 or 5 × 10^k with at most ``max_intervals`` steps over ``span``."""
    span = abs(float(span))
    if not math.isfinite(span) or span <= 0:
        return 1.0
    k = math.floor(math.log10(span / max(int(max_intervals), 1)))
    for e in (k - 1, k, k + 1, k + 2):
        for m in (1.0, 2.0, 5.0):
            step = m * 10.0 ** e
            if span / step <= max_intervals + 1e-9:
                return step
    return 10.0 ** (k + 3)


def nice_ticks(lo: float, hi: float, max_intervals: int = 6, *, outward: bool = True) -> np.ndarray:
    """Ticks on multiples of a 1-2-5 step: ``outward`` from the first multiple at or below
    ``lo`` to the first at or above ``hi`` (at most ``max_intervals`` steps), else the multiples
    within [lo, hi]. NaN, infinite or equal bounds are widened (to -1..1 without a finite one)."""
    lo, hi = _finite_range(lo, hi)
    for step in _steps_from(nice_step(hi - lo, max_intervals + (0 if outward else 1))):
        if outward:
            i0, i1 = math.floor(lo / step + 1e-9), math.ceil(hi / step - 1e-9)
        else:
            i0, i1 = math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9)
        if i1 - i0 <= max_intervals:
            ticks = np.arange(i0, i1 + 1) * step
            ticks[np.abs(ticks) < step * 1e-9] = 0.0
            return ticks
    return np.array([lo, hi])  # pragma: no cover - the step sequence always fits


def _steps_from(step: float):
    """``step`` and the 1-2-5 steps above it."""
    e = math.floor(math.log10(step) + 1e-12)
    m = round(step / 10.0 ** e)
    seq = (1.0, 2.0, 5.0)
    i = seq.index(m) if m in seq else 0
    for _ in range(6):
        yield seq[i] * 10.0 ** e
        i += 1
        if i == 3:
            i, e = 0, e + 1


def _finite_range(lo: float, hi: float) -> tuple[float, float]:
    vals = [v for v in (float(lo), float(hi)) if math.isfinite(v)]
    if not vals:
        return -1.0, 1.0
    lo, hi = min(vals), max(vals)
    if hi - lo <= 1e-12 * max(1.0, abs(lo), abs(hi)):
        half = 0.1 * abs(lo) if lo != 0 else 1.0
        return lo - half, hi + half
    return lo, hi


def tick_labels(ticks: Sequence[float]) -> list[str]:
    """Tick labels with the decimals of the ticks' step and a true minus sign (−)."""
    t = np.asarray(ticks, dtype=float)
    step = float(np.min(np.diff(t))) if t.size > 1 else 1.0
    dec = max(0, -math.floor(math.log10(step) + 1e-9)) if step > 0 else 0
    out = []
    for v in t:
        s = f"{0.0 if abs(v) < 0.5 * 10.0 ** -dec else v:.{dec}f}"
        out.append(s.replace("-", "\u2212"))
    return out


# --------------------------------------------------------------------------- layout


@dataclass(frozen=True)
class Box:
    """An axes rectangle in px: left ``x``, top ``y``, width ``w``, height ``h``."""

    x: float
    y: float
    w: float
    h: float

    @property
    def right(self) -> float:
        return self.x + self.w

    @property
    def bottom(self) -> float:
        return self.y + self.h


@dataclass(frozen=True)
class Margins:
    """A grid's place in the figure, as matplotlib's ``subplots_adjust``: ``left``, ``right``,
    ``bottom``, ``top`` figure fractions (from the bottom-left corner) and ``wspace``/``hspace``
    the gaps in fractions of the mean panel width/height."""

    left: float = 0.07
    right: float = 0.985
    bottom: float = 0.07
    top: float = 0.86
    wspace: float = 0.42
    hspace: float = 0.62


def grid_boxes(nrows: int, ncols: int, margins: Margins, width: float, height: float) -> list[Box]:
    """The panels' boxes of an ``nrows`` × ``ncols`` grid, row by row from the top left."""
    if nrows < 1 or ncols < 1:
        raise SvgPlotError(f"grid: expected at least 1 × 1 panels, got {nrows} × {ncols}")
    m = margins
    cw = (m.right - m.left) * width / (ncols + m.wspace * (ncols - 1))
    ch = (m.top - m.bottom) * height / (nrows + m.hspace * (nrows - 1))
    top = (1.0 - m.top) * height
    return [Box(m.left * width + c * cw * (1 + m.wspace), top + r * ch * (1 + m.hspace), cw, ch)
            for r in range(nrows) for c in range(ncols)]


# --------------------------------------------------------------------------- drawing


@dataclass(frozen=True)
class LegendEntry:
    """A legend row: ``kind`` "line" (``lw`` pt, ``dashed``) or "patch" (filled, ``alpha``)."""

    label: str
    color: str
    kind: str = "line"
    lw: float = 1.0
    dashed: bool = False
    alpha: float = 1.0


def _dash(lw_pt: float) -> str:
    """matplotlib's dashed pattern (3.7, 1.6) × the line width, in px."""
    s = max(lw_pt, 1.0) * PX_PER_PT
    return f' stroke-dasharray="{_n(3.7 * s)},{_n(1.6 * s)}"'


def _fill(col: str, alpha: float = 1.0) -> str:
    return f'fill="{color(col)}"' + (f' fill-opacity="{alpha:.3g}"' if alpha < 1.0 else "")


def _stroke(col: str, lw_pt: float, dashed: bool = False, alpha: float = 1.0) -> str:
    a = f' stroke-opacity="{alpha:.3g}"' if alpha < 1.0 else ""
    return f'stroke="{color(col)}" stroke-width="{_n(lw_pt * PX_PER_PT)}"{a}' + (_dash(lw_pt) if dashed else "")


def _text(x: float, y: float, text: str, fontsize_pt: float, *, anchor: str = "start", valign: str = "baseline",
          col: str = "black", weight: str | None = None, rotate: bool = False) -> str:
    """SVG of ``text`` (lines on ``\\n``) at (x, y) px: ``valign`` of the block "baseline" (of the
    first line), "top", "center" or "bottom" (the last line's baseline); ``rotate``: reading
    upwards (a y label), the lines stacked to the right and ``valign`` along x."""
    lines = text.split("\n")
    fs = fontsize_pt * PX_PER_PT
    pitch = LINE_SPACING * fs
    block = pitch * (len(lines) - 1)
    first = {"baseline": 0.0, "top": 0.76 * fs, "center": 0.3 * fs - block / 2,
             "bottom": -block}.get(valign)
    if first is None:
        raise SvgPlotError(f"valign: expected baseline, top, center or bottom, got {valign!r}")
    attrs = f' font-size="{_n(fs)}"'
    if anchor != "start":
        attrs += f' text-anchor="{anchor}"'
    if color(col) != "#000000":
        attrs += f' fill="{color(col)}"'
    if weight:
        attrs += f' font-weight="{weight}"'
    out = []
    for i, line in enumerate(lines):
        if not line:
            continue
        if rotate:
            bx, by = x + first + i * pitch, y
            out.append(f'<text x="{_n(bx)}" y="{_n(by)}" transform="rotate(-90 {_n(bx)} {_n(by)})"{attrs}>'
                       f'{escape(line, quote=False)}</text>')
        else:
            out.append(f'<text x="{_n(x)}" y="{_n(y + first + i * pitch)}"{attrs}>{escape(line, quote=False)}</text>')
    return "".join(out)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index runs where ``mask`` is True, of two samples or more."""
    m = np.concatenate(([False], mask, [False]))
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(d[::2], d[1::2]) if b - a >= 2]


def _points(px: np.ndarray, py: np.ndarray) -> str:
    return " ".join(f"{a:.2f},{b:.2f}" for a, b in zip(px.tolist(), py.tolist()))


def wrap_px(text: str, width_px: float, fontsize_pt: float) -> str:
    """``text`` with each of its lines broken at spaces into lines of at most ``width_px`` (by
    :func:`text_width`); a word wider than that stays whole on its own line."""
    out: list[str] = []
    for line in text.split("\n"):
        words, current = line.split(" "), ""
        for word in words:
            trial = word if not current else f"{current} {word}"
            if current and text_width(trial, fontsize_pt) > width_px:
                out.append(current)
                current = word
            else:
                current = trial
        out.append(current)
    return "\n".join(out)


def _legend_columns(entries: Sequence[LegendEntry], fontsize_pt: float, ncols: int):
    """The columns of a legend (matplotlib's split: the first columns one entry longer), their
    widths, and the legend's width and height, px."""
    fs = fontsize_pt * PX_PER_PT
    handle, gap, pitch, colgap, pad = 2.0 * fs, 0.8 * fs, 1.5 * fs, 2.0 * fs, 0.4 * fs
    ncols = max(1, min(int(ncols), len(entries)))
    base, large = divmod(len(entries), ncols)
    sizes = [base + 1] * large + [base] * (ncols - large)
    starts = np.concatenate(([0], np.cumsum(sizes)))
    cols = [list(entries[a:b]) for a, b in zip(starts[:-1], starts[1:])]
    widths = [handle + gap + max(text_width(e.label, fontsize_pt) for e in col) for col in cols]
    w = sum(widths) + colgap * (ncols - 1) + 2 * pad
    h = sizes[0] * pitch + 2 * pad - (pitch - fs)
    return cols, widths, w, h


def legend_size(entries: Sequence[LegendEntry], fontsize_pt: float, ncols: int = 1) -> tuple[float, float]:
    """(width, height) px of the legend :meth:`Figure.legend` draws of ``entries`` (0, 0 for none)."""
    if not entries:
        return 0.0, 0.0
    _, _, w, h = _legend_columns(entries, fontsize_pt, ncols)
    return w, h


def _legend(entries: Sequence[LegendEntry], x: float, y: float, fontsize_pt: float, *, ncols: int = 1,
            anchor: str = "nw", frame: bool = False) -> str:
    """A legend of ``entries`` in ``ncols`` columns with its ``anchor`` corner ("nw", "ne") or
    bottom centre ("s") at (x, y) px."""
    if not entries:
        return ""
    fs = fontsize_pt * PX_PER_PT
    handle, gap, pitch, colgap, pad = 2.0 * fs, 0.8 * fs, 1.5 * fs, 2.0 * fs, 0.4 * fs
    cols, widths, w, h = _legend_columns(entries, fontsize_pt, ncols)
    x0 = {"nw": x, "ne": x - w, "s": x - w / 2}.get(anchor)
    if x0 is None:
        raise SvgPlotError(f"legend anchor: expected nw, ne or s, got {anchor!r}")
    y0 = y - h if anchor == "s" else y
    out = []
    if frame:
        out.append(f'<rect x="{_n(x0)}" y="{_n(y0)}" width="{_n(w)}" height="{_n(h)}" fill="#ffffff" '
                   f'fill-opacity="0.8" stroke="#cccccc" stroke-width="{_n(0.8 * PX_PER_PT)}" rx="3"/>')
    cx = x0 + pad
    for col, cw in zip(cols, widths):
        for r, e in enumerate(col):
            mid = y0 + pad + r * pitch + 0.5 * fs
            if e.kind == "patch":
                a = f' fill-opacity="{e.alpha:.3g}"' if e.alpha < 1.0 else ""
                out.append(f'<rect x="{_n(cx)}" y="{_n(mid - 0.35 * fs)}" width="{_n(handle)}" height="{_n(0.7 * fs)}" '
                           f'fill="{color(e.color)}"{a}/>')
            else:
                out.append(f'<line x1="{_n(cx)}" y1="{_n(mid)}" x2="{_n(cx + handle)}" y2="{_n(mid)}" '
                           f'{_stroke(e.color, e.lw, e.dashed, e.alpha)}/>')
            out.append(_text(cx + handle + gap, mid, e.label, fontsize_pt, valign="center"))
        cx += cw + colgap
    return "".join(out)


@dataclass
class Axes:
    """One panel: add artists in data coordinates, set texts; drawn by :meth:`Figure.to_svg`.

    The x limits are :meth:`set_xlim`'s (else the data's); the y limits are the outward nice
    ticks (:func:`nice_ticks`) of every line, band and horizontal line, so the data fill the
    panel from tick to tick."""

    box: Box
    xlim: tuple[float, float] | None = None
    xticks: np.ndarray | None = None
    show_xticklabels: bool = True
    show_yticks: bool = True
    grid: bool = True
    title: str = ""
    title_fontsize: float = 9.0
    ylabel: str = ""
    ylabel_fontsize: float = 8.0
    xlabel: str = ""
    xlabel_fontsize: float = 9.0
    tick_fontsize: float = 8.0
    _items: list = field(default_factory=list)
    _xdata: list = field(default_factory=list)
    _ydata: list = field(default_factory=list)
    _legend: tuple | None = None
    _cache: tuple | None = None

    # -- artists (data coordinates, widths in pt)

    def plot(self, x, y, *, color: str, lw: float = 1.5, dashed: bool = False, zorder: float = 2.0) -> None:
        """A polyline of (x, y); NaN breaks it into pieces."""
        x, y = self._xy(x, y)
        self._add(("line", zorder, x, y, _stroke(color, lw, dashed)), x, [y])

    def fill_between(self, x, y1, y2, *, color: str, alpha: float = 1.0, zorder: float = 1.0) -> None:
        """The area between y1 and y2 over x: one polygon per run of finite points."""
        x, y1 = self._xy(x, y1)
        _, y2 = self._xy(x, y2)
        self._add(("band", zorder, x, (y1, y2), _fill(color, alpha)), x, [y1, y2])

    def axhline(self, y: float, *, color: str, lw: float = 1.0, dashed: bool = False, zorder: float = 1.0) -> None:
        """A horizontal line across the panel at data ``y`` (shown by the y limits)."""
        self._add(("hline", zorder, None, float(y), _stroke(color, lw, dashed)), None, [np.array([float(y)])])

    def axvline(self, x: float, *, color: str, lw: float = 1.0, dashed: bool = False, zorder: float = 1.0) -> None:
        """A vertical line through the panel at data ``x``."""
        self._add(("vline", zorder, float(x), None, _stroke(color, lw, dashed)), None, [])

    def center_text(self, text: str, *, fontsize: float = 9.0, color: str = "black") -> None:
        """Text centred in the panel (lines on ``\\n``)."""
        self._add(("text", 10.0, None, None, (text, fontsize, color)), None, [])

    def legend(self, entries: Sequence[LegendEntry], *, fontsize: float = 7.0) -> None:
        """A framed legend in the panel's upper right corner."""
        self._legend = (list(entries), fontsize)

    def set_xlim(self, lo: float, hi: float) -> None:
        self.xlim, self._cache = (float(lo), float(hi)), None

    def set_xticks(self, ticks) -> None:
        self.xticks, self._cache = np.asarray(ticks, dtype=float), None

    def _add(self, item: tuple, x: np.ndarray | None, ys: list[np.ndarray]) -> None:
        self._items.append(item)
        if x is not None:
            self._xdata.append(x)
        self._ydata += ys
        self._cache = None

    @staticmethod
    def _xy(x, y) -> tuple[np.ndarray, np.ndarray]:
        x, y = np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
        if x.shape != y.shape:
            raise SvgPlotError(f"x and y: expected one length, got {x.size} and {y.size}")
        return x, y

    # -- coordinates

    def limits(self) -> tuple[tuple[float, float], np.ndarray, np.ndarray]:
        """(x limits, x ticks, y ticks); the y limits are the first and last y tick."""
        if self._cache is not None:
            return self._cache
        if self.xlim is not None:
            xlim = self.xlim
        else:
            fx = [float(f(x[np.isfinite(x)])) for x in self._xdata if np.isfinite(x).any() for f in (np.min, np.max)]
            xlim = _finite_range(min(fx, default=np.nan), max(fx, default=np.nan))
        xlim = _finite_range(*xlim)
        xt = self.xticks if self.xticks is not None else nice_ticks(*xlim, max_intervals=max(2, int(self.box.w // 60)),
                                                                     outward=False)
        lo, hi = math.inf, -math.inf
        for v in self._ydata:
            f = v[np.isfinite(v)]
            if f.size:
                lo, hi = min(lo, float(f.min())), max(hi, float(f.max()))
        yt = nice_ticks(lo, hi, max_intervals=min(7, max(4, int(self.box.h // 32))))
        self._cache = (xlim, xt, yt)
        return self._cache

    def to_px(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Data (x, y) -> px, with the limits of :meth:`limits`."""
        (x0, x1), _, yt = self.limits()
        b = self.box
        px = b.x + (np.asarray(x, dtype=float) - x0) * (b.w / (x1 - x0))
        py = b.bottom - (np.asarray(y, dtype=float) - yt[0]) * (b.h / (yt[-1] - yt[0]))
        return px, py

    # -- output

    def to_svg(self) -> str:
        """The panel's SVG (a ``<g>``)."""
        b = self.box
        out = ['<g>']
        (x0, x1), xt, yt = self.limits()
        xt = xt[(xt >= x0 - 1e-9 * (x1 - x0)) & (xt <= x1 + 1e-9 * (x1 - x0))]
        pxt, _ = self.to_px(xt, np.zeros_like(xt))
        _, pyt = self.to_px(np.zeros_like(yt), yt)
        if self.grid:
            g = [f"M{_n(p)} {_n(b.y)}V{_n(b.bottom)}" for p in pxt]
            if self.show_yticks:
                g += [f"M{_n(b.x)} {_n(p)}H{_n(b.right)}" for p in pyt]
            if g:
                out.append(f'<path d="{"".join(g)}" {_stroke(GRID_COLOR, 0.3, alpha=0.5)} fill="none"/>')
        for kind, _z, x, y, style in sorted(self._items, key=lambda it: it[1]):
            out.append(self._item_svg(kind, x, y, style))
        out.append(f'<rect x="{_n(b.x)}" y="{_n(b.y)}" width="{_n(b.w)}" height="{_n(b.h)}" fill="none" '
                   f'{_stroke("black", 0.8)}/>')
        tl = _TICK_LEN_PT * PX_PER_PT
        ticks = [f"M{_n(p)} {_n(b.bottom)}v{_n(tl)}" for p in pxt]
        if self.show_yticks:
            ticks += [f"M{_n(b.x)} {_n(p)}h{_n(-tl)}" for p in pyt]
        if ticks:
            out.append(f'<path d="{"".join(ticks)}" {_stroke("black", 0.8)}/>')
        out += self._texts(pxt, xt, pyt, yt)
        if self._legend and self._legend[0]:
            entries, fs = self._legend
            out.append(_legend(entries, b.right - 4, b.y + 4, fs, anchor="ne", frame=True))
        out.append("</g>")
        return "".join(out)

    def _item_svg(self, kind: str, x, y, style) -> str:
        b = self.box
        if kind == "line":
            px, py = self.to_px(x, y)
            return "".join(f'<polyline points="{_points(px[i:j], py[i:j])}" fill="none" {style} '
                           f'stroke-linejoin="round"/>'
                           for i, j in _runs(np.isfinite(px) & np.isfinite(py)))
        if kind == "band":
            y1, y2 = y
            px, p1 = self.to_px(x, y1)
            _, p2 = self.to_px(x, y2)
            polys = []
            for i, j in _runs(np.isfinite(px) & np.isfinite(p1) & np.isfinite(p2)):
                xs, ys = np.concatenate((px[i:j], px[i:j][::-1])), np.concatenate((p2[i:j], p1[i:j][::-1]))
                polys.append(f'<polygon points="{_points(xs, ys)}" {style}/>')
            return "".join(polys)
        if kind == "hline":
            _, py = self.to_px(0.0, y)
            return f'<line x1="{_n(b.x)}" y1="{_n(py)}" x2="{_n(b.right)}" y2="{_n(py)}" {style}/>'
        if kind == "vline":
            px, _ = self.to_px(x, 0.0)
            return f'<line x1="{_n(px)}" y1="{_n(b.y)}" x2="{_n(px)}" y2="{_n(b.bottom)}" {style}/>'
        text, fs, col = style
        return _text(b.x + b.w / 2, b.y + b.h / 2, text, fs, anchor="middle", valign="center", col=col)

    def _texts(self, pxt, xt, pyt, yt) -> list[str]:
        b = self.box
        tl, pad = _TICK_LEN_PT * PX_PER_PT, _TICK_PAD_PT * PX_PER_PT
        tfs = self.tick_fontsize
        out = []
        below = b.bottom
        if self.show_xticklabels and len(xt):
            out.append("".join(_text(p, b.bottom + tl + pad, s, tfs, anchor="middle", valign="top")
                               for p, s in zip(pxt, tick_labels(xt))))
            below = b.bottom + tl + pad + tfs * PX_PER_PT
        if self.show_yticks and len(yt):
            labels = tick_labels(yt)
            out.append("".join(_text(b.x - tl - pad, p, s, tfs, anchor="end", valign="center")
                               for p, s in zip(pyt, labels)))
            left = b.x - tl - pad - max(text_width(s, tfs) for s in labels)
        else:
            left = b.x - tl
        if self.title:
            out.append(_text(b.x + b.w / 2, b.y - _TITLE_PAD_PT * PX_PER_PT, self.title, self.title_fontsize,
                             anchor="middle", valign="bottom"))
        if self.ylabel:
            fs = self.ylabel_fontsize * PX_PER_PT
            out.append(_text(left - _LABEL_PAD_PT * PX_PER_PT - 0.24 * fs, b.y + b.h / 2, self.ylabel,
                             self.ylabel_fontsize, anchor="middle", valign="bottom", rotate=True))
        if self.xlabel:
            out.append(_text(b.x + b.w / 2, below + _LABEL_PAD_PT * PX_PER_PT, self.xlabel, self.xlabel_fontsize,
                             anchor="middle", valign="top"))
        return out


class Figure:
    """A figure of ``width`` × ``height`` px: panels (:meth:`subplots`), texts and legends."""

    def __init__(self, width: float = 1200, height: float = 800) -> None:
        self.width, self.height = float(width), float(height)
        self.axes: list[Axes] = []
        self._items: list[str] = []

    def subplots(self, nrows: int, ncols: int, margins: Margins = Margins()) -> list[Axes]:
        """``nrows`` × ``ncols`` panels laid out by ``margins``, row by row from the top left."""
        axes = [Axes(b) for b in grid_boxes(nrows, ncols, margins, self.width, self.height)]
        self.axes += axes
        return axes

    def text(self, x: float, y: float, text: str, *, fontsize: float = 10.0, anchor: str = "start",
             valign: str = "top", color: str = "black", weight: str | None = None) -> None:
        """Text (lines on ``\\n``) at (x, y) px; see ``valign`` of the block."""
        self._items.append(_text(x, y, text, fontsize, anchor=anchor, valign=valign, col=color, weight=weight))

    def suptitle(self, text: str, *, fontsize: float = 12.0) -> None:
        """A title centred at the top (2 % of the height below the edge)."""
        self.text(self.width / 2, 0.02 * self.height, text, fontsize=fontsize, anchor="middle")

    def legend(self, entries: Sequence[LegendEntry], x: float, y: float, *, fontsize: float = 9.0,
               ncols: int = 1, anchor: str = "nw") -> None:
        """A frameless legend with its ``anchor`` ("nw", "ne" or "s": bottom centre) at (x, y) px."""
        self._items.append(_legend(entries, x, y, fontsize, ncols=ncols, anchor=anchor))

    def rect(self, x: float, y: float, w: float, h: float, *, stroke: str = "black", lw: float = 1.0,
             fill: str = "none") -> None:
        """A rectangle in px, ``lw`` in pt."""
        self._items.append(f'<rect x="{_n(x)}" y="{_n(y)}" width="{_n(w)}" height="{_n(h)}" '
                           f'fill="{color(fill)}" {_stroke(stroke, lw)}/>')

    def to_svg(self) -> str:
        """The whole figure as an SVG document."""
        head = (f'<?xml version="1.0" encoding="utf-8"?>\n<svg xmlns="http://www.w3.org/2000/svg" '
                f'width="{_n(self.width)}" height="{_n(self.height)}" viewBox="0 0 {_n(self.width)} {_n(self.height)}" '
                f'font-family="{FONT_FAMILY}">\n<rect width="100%" height="100%" fill="#ffffff"/>\n')
        body = [ax.to_svg() for ax in self.axes] + self._items
        return head + "\n".join(body) + "\n</svg>\n"

    def save(self, path: str | PathLike) -> Path:
        """Write :meth:`to_svg` to ``path`` (UTF-8); returns it."""
        p = Path(path)
        p.write_text(self.to_svg(), encoding="utf-8")
        return p


__all__ = ["Axes", "Box", "CYCLE", "DPI", "Figure", "LegendEntry", "Margins", "PX_PER_PT", "SvgPlotError", "color",
           "grid_boxes", "legend_size", "nice_step", "nice_ticks", "text_width", "tick_labels", "wrap_px"]
