"""Tests of the report's own SVG writer (``outputs.svg_plot``): the layout maps data to the
panel's pixels, NaN breaks lines and bands, nice ticks, colours, escaping, and the report pages
drawn with it."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from legfoot_ros.outputs.svg_plot import (Figure, LegendEntry, Margins, SvgPlotError, color, grid_boxes, nice_ticks,
                                           tick_labels)

SVG = "{http://www.w3.org/2000/svg}"

# the panel size of a 2 × 4 grid with the report's margins, from matplotlib's subplots_adjust rule:
# the gaps are wspace (hspace) times the panel width (height)
M = Margins()
W = (M.right - M.left) * 1200 / (4 + 3 * M.wspace)
H = (M.top - M.bottom) * 800 / (2 + 1 * M.hspace)


def _parse(fig: Figure) -> ET.Element:
    return ET.fromstring(fig.to_svg().encode("utf-8"))


def _points(el: ET.Element) -> np.ndarray:
    return np.array([[float(v) for v in p.split(",")] for p in el.get("points").split()])


def _shapes(root: ET.Element, tag: str, col: str) -> list[np.ndarray]:
    return [_points(e) for e in root.iter(SVG + tag) if col in (e.get("stroke"), e.get("fill"))]


def test_the_grid_is_matplotlibs_subplots_adjust():
    """Panel 0 of a 2 × 4 grid: left 0.07 × 1200 px, top (1 − 0.86) × 800 px; panel 5 (row 1,
    column 1) one panel and one gap further each way."""
    boxes = grid_boxes(2, 4, M, 1200, 800)
    assert len(boxes) == 8
    b0, b5 = boxes[0], boxes[5]
    assert (b0.x, b0.y, b0.w, b0.h) == pytest.approx((84.0, 112.0, W, H))
    assert (b5.x, b5.y) == pytest.approx((84.0 + W * (1 + M.wspace), 112.0 + H * (1 + M.hspace)))
    assert boxes[3].right == pytest.approx(M.right * 1200)
    assert boxes[7].bottom == pytest.approx((1 - M.bottom) * 800)
    with pytest.raises(SvgPlotError, match="grid"):
        grid_boxes(0, 4, M, 1200, 800)


def test_a_line_y_equals_x_runs_corner_to_corner():
    """y = x on 0..100 with x limits 0..100: its y ticks are 0..100 too, so the polyline starts
    at the panel's bottom-left corner and ends at its top-right corner (2 decimals of px)."""
    fig = Figure()
    ax = fig.subplots(2, 4)[0]
    ax.plot([0.0, 50.0, 100.0], [0.0, 50.0, 100.0], color="C0", lw=1.8)
    ax.set_xlim(0, 100)
    (lines,) = _shapes(_parse(fig), "polyline", "#1f77b4")
    np.testing.assert_allclose(lines, [[84.0, 112.0 + H], [84.0 + W / 2, 112.0 + H / 2], [84.0 + W, 112.0]], atol=0.006)
    assert ax.limits()[2][[0, -1]].tolist() == [0.0, 100.0]


def test_nan_breaks_a_line_and_a_band():
    """A NaN sample splits the polyline in two (3 and 2 points; a lone finite point between
    NaNs draws nothing); the band mean ± sd over a NaN gives two polygons whose upper edges are
    mean + sd and lower edges mean − sd, in px."""
    fig = Figure()
    ax = fig.subplots(1, 1)[0]
    x = np.arange(8.0)
    ax.plot(x, [0, 1, 2, np.nan, 4, 5, np.nan, 7], color="C1")
    mean, sd = x / 2, np.full(8, 0.5)
    mean[4] = np.nan
    ax.fill_between(x, mean - sd, mean + sd, color="C2", alpha=0.25)
    root = _parse(fig)
    lines = _shapes(root, "polyline", "#ff7f0e")
    assert [len(p) for p in lines] == [3, 2]
    np.testing.assert_allclose(lines[1], np.stack(ax.to_px(x[4:6], [4, 5]), axis=1), atol=0.006)
    polys = _shapes(root, "polygon", "#2ca02c")
    assert [len(p) for p in polys] == [8, 6]
    for poly, idx in zip(polys, (np.arange(0, 4), np.arange(5, 8))):
        top = np.stack(ax.to_px(x[idx], (mean + sd)[idx]), axis=1)
        bottom = np.stack(ax.to_px(x[idx], (mean - sd)[idx]), axis=1)[::-1]
        np.testing.assert_allclose(poly, np.concatenate([top, bottom]), atol=0.006)
    band = next(e for e in root.iter(SVG + "polygon"))
    assert band.get("fill-opacity") == "0.25"


@pytest.mark.parametrize("lo, hi, expected", [
    (-3.2, 7.9, [-4, -2, 0, 2, 4, 6, 8]),     # step 2, outward to multiples of it
    (0.0, 100.0, [0, 20, 40, 60, 80, 100]),
    (0.001, 0.0072, [0, 0.002, 0.004, 0.006, 0.008]),
    (-1.3, 0.05, [-1.5, -1.0, -0.5, 0.0, 0.5]),
    (5.0, 5.0, [4.4, 4.6, 4.8, 5.0, 5.2, 5.4, 5.6]),   # constant: widened by 10 %
    (np.nan, np.nan, [-1, -0.5, 0, 0.5, 1]),           # no data: -1..1
])
def test_nice_ticks_of_known_ranges(lo, hi, expected):
    """At most 6 steps of 1, 2 or 5 × 10^k, the first tick at or below the data, the last at or
    above; equal or NaN bounds are widened, not an error."""
    np.testing.assert_allclose(nice_ticks(lo, hi, 6), expected, atol=1e-12)


def test_inward_ticks_and_their_labels():
    """Inward ticks stay within the range (a time axis 0.13..3.4 s); labels carry the step's
    decimals and a true minus sign, and never '−0'."""
    np.testing.assert_allclose(nice_ticks(0.13, 3.4, 6, outward=False), [0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    assert tick_labels([-4.0, -2.0, 0.0, 2.0]) == ["\u22124", "\u22122", "0", "2"]
    assert tick_labels([-0.5, -1e-17, 0.5]) == ["\u22120.5", "0.0", "0.5"]
    assert tick_labels([0.0, 0.002, 0.004]) == ["0.000", "0.002", "0.004"]


def test_colours_are_matplotlibs():
    """The default cycle's hex values and grey levels as matplotlib gives them."""
    assert [color(f"C{i}") for i in range(6)] == ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]
    assert color("0.35") == "#595959" and color("0") == "#000000" and color("1") == "#ffffff"
    assert color("#ABCDEF") == "#abcdef"
    with pytest.raises(SvgPlotError, match="colour"):
        color("1.5")
    with pytest.raises(SvgPlotError, match="colour"):
        color("teal")


def test_text_is_escaped_and_an_all_nan_panel_draws():
    """Titles, labels, legends and notes with <, & and > stay well-formed XML and read back as
    written; an all-NaN line and band draw nothing and the panel still gets ticks (−1..1)."""
    fig = Figure()
    ax, empty = fig.subplots(1, 2)
    ax.title = 'a <b> & "c"\nsecond line'
    ax.ylabel = "N·m/kg\n<plantar> +"
    ax.plot([0, 1], [1, 2], color="C0")
    ax.legend([LegendEntry("ref <1> & 2", "C3", dashed=True)])
    empty.plot(np.arange(5.0), np.full(5, np.nan), color="C4")
    empty.fill_between(np.arange(5.0), np.full(5, np.nan), np.full(5, np.nan), color="C4", alpha=0.3)
    fig.suptitle("x < y && z > w")
    fig.text(10, 700, "note: <&>", fontsize=8)
    root = _parse(fig)
    texts = [t.text for t in root.iter(SVG + "text")]
    for s in ('a <b> & "c"', "second line", "<plantar> +", "ref <1> & 2", "x < y && z > w", "note: <&>"):
        assert s in texts
    assert not _shapes(root, "polyline", "#9467bd") and not _shapes(root, "polygon", "#9467bd")
    assert empty.limits()[2][[0, -1]].tolist() == [-1.0, 1.0]
    assert "\u22121.0" in texts


def test_bad_arguments_are_named():
    """Lines of unequal x and y, and an unknown legend anchor, raise SvgPlotError."""
    fig = Figure()
    ax = fig.subplots(1, 1)[0]
    with pytest.raises(SvgPlotError, match="x and y"):
        ax.plot([0, 1, 2], [0, 1], color="C0")
    with pytest.raises(SvgPlotError, match="anchor"):
        fig.legend([LegendEntry("a", "C0")], 10, 10, anchor="middle")


def test_report_pages_with_an_all_nan_signal_and_their_legends(tmp_path):
    """A report whose talocrural angle is all NaN is written (that panel has no curve; its title
    says the stride was dropped); the legend goes in the spare grid cell of the 2 × 4 angles page
    and along the bottom of the full 4 × 3 reaction-forces page."""
    from test_outputs_report import _synthetic_trial

    from legfoot_ros.outputs.report import write_report

    trial = _synthetic_trial(n_strides=3)
    trial["angles_rad"][:, 4] = np.nan
    with pytest.warns(RuntimeWarning, match="talocrural_flexion"):
        paths = {p.stem: p for p in write_report(tmp_path, **trial, toe_off_pct=[60.0] * 3, title="nan")}
    angles = ET.fromstring(paths["angles"].read_bytes())
    texts = {t.text: t for t in angles.iter(SVG + "text")}
    assert "n = 0 of 3 (3 dropped: >20% NaN)" in texts
    assert len(_shapes(angles, "polyline", "#1f77b4")) == 6
    spare = grid_boxes(2, 4, M, 1200, 800)[7]
    assert float(texts["zero"].get("x")) > spare.x and float(texts["zero"].get("y")) > spare.y
    forces = ET.fromstring(paths["reaction_forces"].read_bytes())
    zero = next(t for t in forces.iter(SVG + "text") if t.text == "zero")
    assert float(zero.get("y")) > 0.9 * 800


def test_a_bottom_legend_of_seven_entries_in_six_columns():
    """Both legs' bottom legend (7 entries, 6 columns), as matplotlib lays it: the first column
    holds two entries, the others one; every label is written above the anchor, centred on it
    (the estimate of text widths, within a tenth of the width)."""
    fig = Figure()
    labels = [f"entry {k}" for k in range(7)]
    fig.legend([LegendEntry(s, "C2") for s in labels], 600, 794, ncols=6, anchor="s")
    texts = {t.text: t for t in _parse(fig).iter(SVG + "text")}
    assert set(texts) == set(labels)
    x = {s: float(t.get("x")) for s, t in texts.items()}
    y = {s: float(t.get("y")) for s, t in texts.items()}
    assert x["entry 0"] == x["entry 1"] and y["entry 1"] > y["entry 0"]
    assert len({y[s] for s in labels[2:]}) == 1 and sorted(x[s] for s in labels[1:]) == [x[s] for s in labels[1:]]
    assert max(y.values()) < 794
    assert abs((x["entry 0"] + x["entry 6"]) / 2 - 600) < 120
