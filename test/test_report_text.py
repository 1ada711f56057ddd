"""Every report page's text stays on the page (issue #21: the legend "normative mean ±1 SD (n ="
was cut off at the page's right edge).

Each ``<text>`` of an SVG page is measured with matplotlib's own font metrics for DejaVu Sans (the
first font the pages name), independently of the SVG writer's width estimate
(``svg_plot.text_width``): its box from the anchor (start, middle, end), the baseline and the
rotation must lie inside the 1200 × 800 px page, and no two texts may overlap. Through matplotlib
(PNG, PDF) the same pages are drawn and every text artist's window extent must lie inside the
figure. Pages: one and both legs, with normative bands of n = 123 on every panel, one stride and a
joint not measured, no strides, visits pooling 2, 4 and 9 subjects (each one's mass, or their
range past 4, in the footnote), and table pages.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.xdist_group("matplotlib")
"""With the other module drawing through matplotlib, on one worker: one import of it (about 0.7 s)."""
SVG = "{http://www.w3.org/2000/svg}"
PAGE = (1200.0, 800.0)
MARGIN_PX = 1.0
"""Slack for rounding (the pages' numbers have 2 decimals of px)."""


@lru_cache(maxsize=None)
def _metrics(text: str, size_px: float, bold: bool) -> tuple[float, float, float]:
    """(advance width, ascent, descent) in px of ``text`` in DejaVu Sans of ``size_px``, by matplotlib."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextToPath

    prop = FontProperties(family="DejaVu Sans", weight="bold" if bold else "normal", size=size_px)
    w, h, d = TextToPath().get_text_width_height_descent(text, prop, ismath=False)
    return w, h - d, d


def text_boxes(path: Path) -> list[tuple[str, float, float, float, float]]:
    """(text, x0, y0, x1, y1) px of every ``<text>`` of an SVG page."""
    root = ET.fromstring(Path(path).read_bytes())
    out = []
    for el in root.iter(SVG + "text"):
        s = el.text or ""
        if not s.strip():
            continue
        x, y = float(el.get("x")), float(el.get("y"))
        size = float(el.get("font-size", "10"))
        w, up, down = _metrics(s, size, el.get("font-weight") == "bold")
        anchor = el.get("text-anchor", "start")
        a0 = {"start": 0.0, "middle": -w / 2, "end": -w}[anchor]
        if "rotate(-90" in (el.get("transform") or ""):  # reading upwards: the advance runs to -y
            out.append((s, x - up, y - a0 - w, x + down, y - a0))
        else:
            out.append((s, x + a0, y - up, x + a0 + w, y + down))
    return out


def text_problems(path: Path) -> list[str]:
    """What is wrong with an SVG page's text: a text past an edge of the page, or two texts on
    top of each other."""
    boxes = text_boxes(path)
    problems = []
    for s, x0, y0, x1, y1 in boxes:
        if x0 < -MARGIN_PX or y0 < -MARGIN_PX or x1 > PAGE[0] + MARGIN_PX or y1 > PAGE[1] + MARGIN_PX:
            problems.append(f"{s!r} at x {x0:.0f}..{x1:.0f}, y {y0:.0f}..{y1:.0f} px: outside the "
                            f"{PAGE[0]:.0f} × {PAGE[1]:.0f} px page")
    b = np.array([bx[1:] for bx in boxes]) if boxes else np.zeros((0, 4))
    ix = np.minimum(b[:, None, 2], b[None, :, 2]) - np.maximum(b[:, None, 0], b[None, :, 0])
    iy = np.minimum(b[:, None, 3], b[None, :, 3]) - np.maximum(b[:, None, 1], b[None, :, 1])
    hit = (ix > MARGIN_PX) & (iy > MARGIN_PX)
    for i, j in zip(*np.nonzero(np.triu(hit, 1))):
        problems.append(f"{boxes[i][0]!r} overlaps {boxes[j][0]!r}")
    return problems


# --------------------------------------------------------------------------- pages


def _legs(n_strides: int = 3, sides=("right", "left")):
    from test_outputs_report import _synthetic_trial

    from legfoot_ros.outputs.report import LegCurves

    legs = []
    for side in sides:
        t = _synthetic_trial(n_strides=n_strides)
        legs.append(LegCurves(side, t["time_s"], t["strides"], [61.0] * len(t["strides"]) or None, t["angles_rad"],
                              t["moments_nm"], t["grf_n"], t["reaction_forces_n"], 0.5 * t["moments_nm"]))
    return legs


def _bands(n: int = 123) -> dict:
    from legfoot_ros.outputs.report import reference_keys

    x = np.linspace(0, 1, 101)
    return {k: (np.sin(2 * np.pi * x), 0.2 + 0.1 * x, n) for k in reference_keys()}


CASES = {
    "both legs, normative": dict(legs=("right", "left"), normative=True),
    "one leg, normative": dict(legs=("right",), normative=True),
    "one stride, mtp not measured": dict(legs=("left",), n_strides=1, measured="no mtp"),
    "no strides": dict(legs=("right",), n_strides=0, normative=True),
    "visit of two subjects": dict(legs=("right", "left"), normative=True, visit=2),
    "visit of four subjects": dict(legs=("right", "left"), normative=True, visit=4),
    "visit of nine subjects": dict(legs=("right", "left"), normative=True, visit=9),
}


def _write(case: dict, out: Path, figure_format: str = "svg") -> list[Path]:
    import warnings

    from legfoot_ros.outputs.report import write_legs_report

    legs = _legs(case.get("n_strides", 3), case["legs"])
    if case.get("measured") == "no mtp":
        from legfoot_ros.core.conventions import DOF_NAMES

        for leg in legs:
            leg.measured = [d for d in DOF_NAMES if d != "mtp_flexion"]
    note = {}
    if case.get("visit"):
        from legfoot_ros.outputs.visit_tables import VisitSubject, mass_note

        subjects = [VisitSubject(57.0, 1.555, ("walkNorm_NP1023a03.c3d", "walkNorm_NP1023a04.c3d")),
                    VisitSubject(28.3, 1.28, ("walkNorm_NP1001a16.c3d",))]
        subjects += [VisitSubject(60.25 + k, 1.705, tuple(f"t{j}.c3d" for j in range(12)))
                     for k in range(case["visit"] - 2)]
        note["mass_note"] = mass_note(subjects)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return write_legs_report(out, legs, body_mass_kg=57.0, title="walkNorm_NP1023a03.c3d",
                                 normative=_bands() if case.get("normative") else None, figure_format=figure_format,
                                 **note)


@pytest.mark.parametrize("name", list(CASES))
def test_every_text_of_every_figure_page_is_inside_the_page(tmp_path, name):
    """Each figure page (angles, GRF, moments, powers, reaction forces) of the case, as SVG: no
    text past the page's edges and no two texts overlapping (``text_problems``), the normative
    legend whole."""
    pages = _write(CASES[name], tmp_path)
    assert len(pages) == 5
    problems = {p.name: text_problems(p) for p in pages}
    assert not any(problems.values()), {k: v[:4] for k, v in problems.items() if v}
    if CASES[name].get("normative") and CASES[name].get("n_strides", 3):
        texts = [t[0] for p in pages for t in text_boxes(p)]
        assert "normative mean ±1 SD (n = 123)" in texts


def test_the_table_pages_stay_inside_the_page(tmp_path):
    """A table page of 10 rows and 14 note lines of 150 characters (the most the spatiotemporal
    page writes), with long cells, and the table page of a visit of 6 subjects and 201 trials:
    inside the page, nothing overlapping."""
    from legfoot_ros.outputs.report_figure import TableView, write_table
    from legfoot_ros.outputs.visit_tables import VisitSubject, visit_table

    rows = [[f"Double support {k}", "steps/min", "123.45 ± 12.34  (n=123)", "123.45 ± 12.34  (n=123)"]
            for k in range(10)]
    notes = "\n".join(("left double support, step length, step width: left out stride 12.345-13.456 s: expected "
                       "one right TO between the left IC at 12.345 s and ")[:150] for _ in range(14))
    view = TableView("Spatiotemporal parameters — walkNorm_NP1023a03_with_a_long_name.c3d (processed: both legs)",
                     ["parameter", "unit", "right", "left"], rows, [0.24, 0.12, 0.3, 0.3], notes)
    stat = {"mean": 1.234, "sd": 0.123, "n": 12}
    doc = {s: {"n_strides": 12, "n_steps": 13, "n_trials": 3, **{p: dict(stat) for p in (
        "walking_speed_m_s", "cadence_steps_per_min", "stride_time_s", "stride_length_m", "step_length_m",
        "step_width_m", "stance_pct", "swing_pct", "double_support_pct")}} for s in ("right", "left")}
    subjects = [VisitSubject(57.0 + k, 1.555, tuple(f"walkNorm_NP1023a{k:02d}{j:02d}.c3d" for j in range(40)))
                for k in range(5)] + [VisitSubject(28.3, 1.28, ("walkNorm_NP1001a16.c3d",))]
    for page in (write_table(view, tmp_path / "table", "svg"),
                 write_table(visit_table(doc, subjects, 201), tmp_path / "visit", "svg")):
        assert not text_problems(page), text_problems(page)[:4]


def test_the_matplotlib_pages_keep_their_text_inside_the_figure(tmp_path, monkeypatch):
    """The both-legs normative case drawn through matplotlib (PNG): every visible text artist's
    extent, by matplotlib's renderer, lies inside the 1200 × 800 px figure."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    import legfoot_ros.outputs.report as report
    from legfoot_ros.outputs.report_figure import _mpl_figure

    views = []

    def keep(view, path, figure_format):  # the page's view; the test draws it itself (once, not twice)
        views.append(view)
        out = Path(path).with_suffix("." + figure_format)
        out.touch()
        return out

    monkeypatch.setattr(report, "write_figure", keep)
    _write(CASES["both legs, normative"], tmp_path, "png")
    assert len(views) == 5
    for view in views:
        fig = _mpl_figure(view)
        renderer = FigureCanvasAgg(fig).get_renderer()
        fig.draw(renderer)
        hidden = {id(t) for ax in fig.axes if not ax.axison for axis in (ax.xaxis, ax.yaxis)
                  for t in axis.findobj(Text)}  # an axis switched off draws none of its labels
        checked = 0
        for t in fig.findobj(Text):
            if not t.get_visible() or not t.get_text().strip() or id(t) in hidden:
                continue
            checked += 1
            e = t.get_window_extent(renderer)
            assert e.x0 >= -MARGIN_PX and e.x1 <= PAGE[0] + MARGIN_PX and e.y0 >= -MARGIN_PX \
                and e.y1 <= PAGE[1] + MARGIN_PX, (view.suptitle[:40], t.get_text(), e)
        assert checked > 20
