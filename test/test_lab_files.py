"""The files labs expect beside results.csv (issue #21): ``strides.csv`` (one row per stride and
side), ``cycles.csv`` (every angle, moment and power on 0-100 % of each stride, 101 points, the
pyCGM2 layout) and ``report.html`` (one self-contained document of the report), on a chiba trial
processed with both legs (one run for the module).

Reference values come from results.csv, the per-frame output, computed here independently: a
peak is the max of the csv column over the stride's frames, a cycle point is ``numpy.interp`` of
the csv column at ``start + j/100 (end - start)``, work the trapezoid sum of the clipped power.
The column names and the C3D-style labels are written out here, not taken from the package.
"""

from __future__ import annotations

import csv
import json
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from conftest import svg_texts

from legfoot_ros.cli import main
from support import DATA

CHIBA03 = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"

pytestmark = pytest.mark.skipif(not CHIBA03.is_file(), reason=f"shared trial not found: {CHIBA03}")

LABELS = {"mtp_flexion": ("MTP", "X"), "midtarsal_flexion": ("Midtarsal", "X"),
          "midtarsal_abduction": ("Midtarsal", "Z"), "midfoot_rotation": ("Midfoot", "Y"),
          "talocrural_flexion": ("Talocrural", "X"), "talocalcaneal_inversion": ("Talocalcaneal", "Y"),
          "leg_rotation": ("Leg", "Z")}
"""DOF -> (the joint's label stem, the axis), as Vicon's model outputs and the C3D export name them."""
FRAMES = ["Frame0"] + [f"Frame{i:03d}" for i in range(1, 101)]


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _num(cell: str) -> float:
    return float(cell) if cell != "" else np.nan


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    """chiba NP1023a03, both legs (the default), SVG report, no recording or rerun file."""
    out = tmp_path_factory.mktemp("lab") / "a03"
    assert main(["process", str(CHIBA03), "--markers", "chiba_msfoot", "--out", str(out), "--no-recording",
                 "--no-rrd"]) == 0
    return out


def _leg(run: Path, side: str) -> tuple[dict, dict[str, np.ndarray]]:
    doc = json.loads((run / side / "summary.json").read_text())
    table = _rows(run / side / "results.csv")
    skip = ("loaded_body", "quality_flags")
    return doc, {k: np.array([_num(r[k]) for r in table]) for k in table[0] if k not in skip}


def test_strides_csv_has_one_row_per_stride_and_side_with_the_per_frame_peaks(run):
    """DIR/strides.csv lists every stride of both legs (right first, then left; each leg's own
    DIR/<side>/strides.csv the same rows): its events as in the leg's summary.json, included with
    no reason (or excluded with one), stride time = next IC − IC, stance % of it, speed = stride
    length / stride time, the stride's parameters equal to the summary's ``per_stride``; where its
    kinetics count, every measured DOF's peak moment and power equal to the max/min of
    results.csv over the stride's frames and the talocrural work to the trapezoid sum of the
    clipped power; without kinetics those cells are empty and ``kinetics_note`` says why."""
    rows = _rows(run / "strides.csv")
    assert list(rows[0])[:8] == ["trial", "side", "cycle", "included", "excluded", "start_s", "toe_off_s", "end_s"]
    sides = [r["side"] for r in rows]
    assert sides == sorted(sides, key=lambda s: 0 if s == "right" else 1) and set(sides) == {"right", "left"}
    kinetic = 0
    for side in ("right", "left"):
        doc, csv_ = _leg(run, side)
        mine = [r for r in rows if r["side"] == side]
        assert mine == _rows(run / side / "strides.csv")
        assert len(mine) == len(doc["strides"]) >= 1
        per_stride = {(round(s["start_s"], 6), round(s["end_s"], 6)): s
                      for s in doc["spatiotemporal"][side]["per_stride"]}
        t = csv_["time_s"]
        for k, (row, s) in enumerate(zip(mine, doc["strides"])):
            assert row["trial"] == CHIBA03.name and row["cycle"] == str(k)
            assert row["included"] == ("0" if row["excluded"] else "1")
            for key in ("start_s", "toe_off_s", "end_s"):
                assert float(row[key]) == pytest.approx(s[key], rel=1e-5)
            st = float(row["end_s"]) - float(row["start_s"])
            assert float(row["stride_time_s"]) == pytest.approx(st, rel=1e-5)
            stance = 100 * (float(row["toe_off_s"]) - float(row["start_s"])) / st
            assert float(row["stance_pct"]) == pytest.approx(stance, rel=1e-4)
            ref = per_stride[(round(s["start_s"], 6), round(s["end_s"], 6))]
            for key in ("stride_length_m", "walking_speed_m_s", "cadence_steps_per_min", "double_support_pct"):
                assert _num(row[key]) == pytest.approx(ref[key] if ref[key] is not None else np.nan, rel=1e-5,
                                                       nan_ok=True), key
            if row["stride_length_m"]:
                assert float(row["walking_speed_m_s"]) == pytest.approx(float(row["stride_length_m"]) / st, rel=1e-4)
            inside = (t >= s["start_s"] - 5e-7) & (t <= s["end_s"] + 5e-7)
            if row["kinetics"] == "1":
                kinetic += 1
                assert s["moment_peaks"] is not None
                for d in doc["measured"]["joint_angles"]:
                    m = csv_[f"{d}_moment_nm_per_kg"][inside]
                    p = csv_[f"{d}_power_w_per_kg"][inside]
                    assert float(row[f"{d}_moment_max_nm_per_kg"]) == pytest.approx(np.nanmax(m), rel=2e-5, abs=1e-6)
                    assert float(row[f"{d}_moment_min_nm_per_kg"]) == pytest.approx(np.nanmin(m), rel=2e-5, abs=1e-6)
                    assert float(row[f"{d}_power_max_w_per_kg"]) == pytest.approx(np.nanmax(p), rel=2e-5, abs=1e-6)
                    assert float(row[f"{d}_power_min_w_per_kg"]) == pytest.approx(np.nanmin(p), rel=2e-5, abs=1e-6)
                if row["talocrural_flexion_work_positive_j_per_kg"]:
                    p = csv_["talocrural_flexion_power_w_per_kg"][inside]
                    dt, ok = np.diff(t[inside]), np.isfinite(p[1:]) & np.isfinite(p[:-1])
                    pos = np.sum(np.where(ok, 0.5 * (np.clip(p[1:], 0, None) + np.clip(p[:-1], 0, None)) * dt, 0))
                    neg = np.sum(np.where(ok, 0.5 * (np.clip(p[1:], None, 0) + np.clip(p[:-1], None, 0)) * dt, 0))
                    assert float(row["talocrural_flexion_work_positive_j_per_kg"]) == pytest.approx(pos, rel=1e-3)
                    assert float(row["talocrural_flexion_work_negative_j_per_kg"]) == pytest.approx(neg, rel=1e-3)
            else:
                assert s["moment_peaks"] is None and row["kinetics_note"]
                assert row["talocrural_flexion_moment_max_nm_per_kg"] == "" and row["peak_vertical_grf_bw"] == ""
    assert kinetic >= 2


def test_cycles_csv_is_every_curve_on_101_points_per_stride_and_side(run):
    """DIR/cycles.csv, pyCGM2's layout: the id columns then Frame0, Frame001 ... Frame100; per
    stride and side (EventContext Right/Left, Cycle as strides.csv's) the angles of every measured
    DOF and, for the strides with kinetics, its moments and powers, labelled as Vicon's model
    outputs (R/L + joint + Angles/Moment/Power, the DOF's axis); each point equals numpy.interp of
    results.csv at start + j/100 (end − start), empty where the csv is."""
    rows = _rows(run / "cycles.csv")
    assert list(rows[0]) == ["Trial", "EventContext", "Cycle", "Included", "Excluded", "Label", "Axis", "DOF",
                             "Unit"] + FRAMES
    strides = _rows(run / "strides.csv")
    compared = 0
    for side in ("right", "left"):
        doc, csv_ = _leg(run, side)
        t = csv_["time_s"]
        measured = doc["measured"]["joint_angles"]
        mine = [r for r in rows if r["EventContext"] == side.capitalize()]
        assert mine == _rows(run / side / "cycles.csv")
        for stride in (s for s in strides if s["side"] == side):
            cyc = [r for r in mine if r["Cycle"] == stride["cycle"]]
            kinds = ["Angles"] + (["Moment", "Power"] if stride["kinetics"] == "1" else [])
            want = {(f"{side[0].upper()}{LABELS[d][0]}{kind}", LABELS[d][1], d) for kind in kinds for d in measured}
            assert {(r["Label"], r["Axis"], r["DOF"]) for r in cyc} == want
            s = doc["strides"][int(stride["cycle"])]  # full precision (strides.csv prints 6 digits)
            x = np.linspace(s["start_s"], s["end_s"], 101)
            for r in cyc:
                assert r["Included"] == stride["included"] and r["Excluded"] == stride["excluded"]
                kind = {"Angles": "angle_deg", "Moment": "moment_nm_per_kg", "Power": "power_w_per_kg"}[
                    r["Label"][len(side[0]) + len(LABELS[r["DOF"]][0]):]]
                assert r["Unit"] == {"angle_deg": "deg", "moment_nm_per_kg": "N.m/kg", "power_w_per_kg": "W/kg"}[kind]
                y = csv_[f"{r['DOF']}_{kind}"]
                expected = np.interp(x, t, y)
                got = np.array([_num(r[f]) for f in FRAMES])
                scale = np.nanmax(np.abs(y)) if np.isfinite(y).any() else 1.0
                both = np.isfinite(expected) & np.isfinite(got)
                # results.csv prints time_s to 1 µs: where a curve jumps between two frames (kinetics
                # starting), that rounding moves the interpolated value by up to 0.5 µs x its slope
                early, late = np.interp(x - 5e-7, t, y), np.interp(x + 5e-7, t, y)
                slack = np.abs(late - early)
                assert np.all(np.abs(got[both] - expected[both]) <= 2e-5 * scale + 1e-9 + slack[both]), \
                    (r["Label"], r["Cycle"])
                assert np.array_equal(np.isnan(got), np.isnan(expected)) or kind != "angle_deg"
                compared += int(both.sum())
    assert compared > 3000


class _Html(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)


def test_report_html_is_one_self_contained_document_of_the_tables_and_figures(run):
    """DIR/report.html (and each leg's): an HTML page that needs no other file (no script, style
    sheet, link or image outside it), with the spatiotemporal table, one row per stride of
    strides.csv, and every figure page of report/ inlined as SVG markup (the pages' own texts).
    The both-legs document's table says both legs were processed, not 'processed: right leg'."""
    for where, n_strides in ((run, len(_rows(run / "strides.csv"))),
                             (run / "right", len(_rows(run / "right" / "strides.csv")))):
        text = (where / "report.html").read_text(encoding="utf-8")
        page = _Html()
        page.feed(text)
        for tag, attrs in page.tags:
            assert tag not in ("script", "link", "iframe"), tag
            for key in ("src", "href", "data"):
                assert key not in attrs or attrs[key].startswith("data:"), (tag, attrs)
        figures = sorted(p for p in (where / "report").glob("*.svg") if p.stem != "spatiotemporal")
        assert len(figures) == 5
        assert sum(1 for tag, _ in page.tags if tag == "svg") == len(figures)
        words = "\n".join(page.text)
        chunks = set(page.text)
        for p in figures:  # every text of every page, as the page has it
            missing = [t for t in svg_texts(p) if t and t not in chunks]
            assert not missing, (p.name, missing[:3])
        assert "Walking speed" in words and "Double support" in words
        rows = [attrs for tag, attrs in page.tags if tag == "tr"]
        assert len(rows) >= n_strides + 11  # the table's 10 rows and header, the strides and their header
        if where == run:
            assert "(both legs processed)" in words and "processed: right leg" not in words
        else:
            assert "(processed: right leg)" in words


def test_every_report_page_of_the_run_has_its_text_inside_the_page(run):
    """The real pages (both legs' report and each leg's): no text runs past the page's edges or
    out of its spare cell (``test_report_text.text_problems``)."""
    from test_report_text import text_problems

    pages = sorted(run.glob("report/*.svg")) + sorted(run.glob("*/report/*.svg"))
    assert len(pages) == 18
    problems = {p.relative_to(run).as_posix(): text_problems(p) for p in pages}
    assert not any(problems.values()), {k: v[:3] for k, v in problems.items() if v}


def test_report_html_inlines_png_and_pdf_pages_as_data(tmp_path):
    """A report drawn as PNG or PDF (``--figure-format``) is inlined in report.html as a base64
    ``data:`` URI of the page's own bytes (decoded here), so the page still needs no other file."""
    import base64
    import re

    from legfoot_ros.outputs.report_document import write_report_html

    png = tmp_path / "report" / "angles.png"
    pdf = tmp_path / "report" / "grf.pdf"
    png.parent.mkdir()
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    pdf.write_bytes(b"%PDF-1.4\n" + bytes(range(256)))
    html = write_report_html(tmp_path / "report.html", title="t", figures=[png, pdf]).read_text(encoding="utf-8")
    found = re.findall(r'(?:src|data)="data:(image/png|application/pdf);base64,([A-Za-z0-9+/=]+)"', html)
    assert [(kind, base64.b64decode(data)) for kind, data in found] == [("image/png", png.read_bytes()),
                                                                        ("application/pdf", pdf.read_bytes())]
