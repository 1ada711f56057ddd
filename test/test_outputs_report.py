"""Tests of the gait-cycle report: stride resampling, mean/SD with the NaN rule, the figures (SVG by
default without matplotlib, PNG and PDF through matplotlib)."""

from __future__ import annotations

import subprocess
import sys
import warnings
import xml.etree.ElementTree as ET

from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.core.conventions import DOF_NAMES

from legfoot_ros.outputs.report import (
    FIGURES,
    cycle_curves,
    cycle_stats,
    reference_keys,
    write_report,
)

pytestmark = pytest.mark.xdist_group("matplotlib")
"""With the other module drawing through matplotlib, on one worker: one import of it (about 0.7 s)."""
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_periodic_sine_strides_resample_to_one_cycle():
    """sin(2πt/T) sampled at 200 Hz, cut into strides of period T: every resampled stride equals
    sin(2πp) on p = 0..1 to 1e-3, with shape (strides, 101)."""
    T = 1.13
    t = np.arange(0.0, 4 * T + 0.05, 1 / 200)
    y = np.sin(2 * np.pi * t / T)
    strides = [(k * T, (k + 1) * T) for k in range(4)]
    c = cycle_curves(t, y, strides)
    assert c.shape == (4, 101)
    p = np.linspace(0, 1, 101)
    np.testing.assert_allclose(c, np.broadcast_to(np.sin(2 * np.pi * p), c.shape), atol=1e-3)


def test_unequal_stride_durations_and_trailing_shape():
    """Strides of 0.9, 1.4 and 1.1 s, each carrying one full cycle of a phase that runs linearly
    within the stride, all resample to sin(2πp) to 1e-3; trailing dimensions (frames, 4, 3) are
    kept as (strides, points, 4, 3) with each channel resampled independently."""
    bounds = np.array([0.2, 1.1, 2.5, 3.6])
    t = np.arange(0.0, 3.8, 1 / 500)
    phase = np.interp(t, bounds, np.arange(4.0))  # one cycle per stride, clamped outside
    base = np.sin(2 * np.pi * phase)
    scale = np.arange(1.0, 13.0).reshape(4, 3)
    values = base[:, None, None] * scale
    strides = list(zip(bounds[:-1], bounds[1:]))
    c = cycle_curves(t, values, strides, points=51)
    assert c.shape == (3, 51, 4, 3)
    expected = np.sin(2 * np.pi * np.linspace(0, 1, 51))[None, :, None, None] * scale
    np.testing.assert_allclose(c, np.broadcast_to(expected, c.shape), atol=1e-3 * 12)
    np.testing.assert_allclose(c[..., 0, 0], np.broadcast_to(expected[..., 0, 0], (3, 51)), atol=1e-3)


def test_linear_signal_is_interpolated_exactly_and_outside_time_is_nan():
    """A linear signal is reproduced exactly between samples (linear interpolation); stride
    points outside the recorded time are NaN, not extrapolated."""
    t = np.linspace(0.0, 2.0, 21)
    y = 3.0 * t + 1.0
    c = cycle_curves(t, y, [(0.03, 1.97), (1.5, 2.5)], points=11)
    s = 0.03 + np.linspace(0, 1, 11) * 1.94
    np.testing.assert_allclose(c[0], 3.0 * s + 1.0, rtol=0, atol=1e-12)
    s2 = 1.5 + np.linspace(0, 1, 11)
    assert np.all(np.isnan(c[1][s2 > 2.0 + 1e-12]))
    np.testing.assert_allclose(c[1][s2 <= 2.0], 3.0 * s2[s2 <= 2.0] + 1.0, atol=1e-12)


def test_nan_stays_nan_and_only_touches_neighbouring_points():
    """A NaN sample makes the resampled points next to it NaN and leaves the others finite; a
    resampled point falling exactly on a finite sample next to a NaN sample stays finite."""
    t = np.arange(0.0, 1.0 + 1e-9, 0.01)  # 101 samples, one per percent on a 0-1 s stride
    y = np.sin(2 * np.pi * t)
    y[40] = np.nan
    c = cycle_curves(t, y, [(0.0, 1.0)])[0]
    assert np.isnan(c[40])
    assert np.isfinite(np.delete(c, 40)).all()
    c2 = cycle_curves(t, y, [(0.0, 1.0)], points=201)[0]  # half-percent steps
    assert np.isnan(c2[79:82]).all()
    assert np.isfinite(np.delete(c2, [79, 80, 81])).all()


def test_stats_nanmean_and_the_twenty_percent_rule():
    """cycle_stats: a stride with ≤20 % NaN in a curve is kept (nanmean/nanstd skip its NaN
    points); a stride with >20 % NaN is dropped from that curve only, reported in `dropped`,
    and `n_used` counts the strides kept; SD is the sample SD (ddof=1)."""
    p = np.linspace(0, 1, 101)
    base = np.sin(2 * np.pi * p)
    curves = np.stack([base + d for d in (-0.1, 0.0, 0.1, 0.5)])[:, :, None].repeat(2, axis=2)
    curves[1, :15, 0] = np.nan   # 15 % NaN: kept
    curves[3, :30, 0] = np.nan   # 30 % NaN: dropped from channel 0
    st = cycle_stats(curves)
    assert st.n_strides == 4
    np.testing.assert_array_equal(st.dropped[:, 0], [False, False, False, True])
    np.testing.assert_array_equal(st.dropped[:, 1], [False, False, False, False])
    np.testing.assert_array_equal(st.n_used, [3, 4])
    # channel 0 after 30 %: strides 0,1,2 -> mean = base, sd = 0.1
    np.testing.assert_allclose(st.mean[30:, 0], base[30:], atol=1e-12)
    np.testing.assert_allclose(st.sd[30:, 0], 0.1, atol=1e-12)
    # where stride 1 is NaN only strides 0 and 2 count: mean = base, sd = std([-.1, .1], ddof=1)
    np.testing.assert_allclose(st.mean[:15, 0], base[:15], atol=1e-12)
    np.testing.assert_allclose(st.sd[:15, 0], np.std([-0.1, 0.1], ddof=1), atol=1e-12)
    # channel 1 keeps all four strides
    np.testing.assert_allclose(st.mean[:, 1], base + 0.125, atol=1e-12)


def test_stats_of_all_nan_or_single_stride_is_nan_without_warnings():
    """A curve whose strides are all dropped has a NaN mean and SD, a single stride has a NaN SD,
    and neither emits numpy's empty-slice warnings."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        st = cycle_stats(np.full((2, 11), np.nan))
        assert np.isnan(st.mean).all() and np.isnan(st.sd).all() and st.n_used == 0
        one = cycle_stats(np.ones((1, 11)))
        np.testing.assert_array_equal(one.mean, 1.0)
        assert np.isnan(one.sd).all()


def test_cycle_curves_rejects_bad_input():
    """Non-increasing time, a frame-count mismatch and a stride with end <= start raise
    ValueError naming the argument."""
    t = np.linspace(0, 1, 11)
    with pytest.raises(ValueError, match="time_s"):
        cycle_curves(t[::-1], t, [(0, 1)])
    with pytest.raises(ValueError, match="values"):
        cycle_curves(t, t[:-1], [(0, 1)])
    with pytest.raises(ValueError, match=r"strides\[0\]"):
        cycle_curves(t, t, [(0.5, 0.5)])


# --------------------------------------------------------------------------- figures


def _synthetic_trial(n_strides=3, T=1.1, fs=100.0):
    t = np.arange(0.0, n_strides * T + 0.1, 1 / fs)
    ph = (t % T) / T
    stance = ph < 0.6
    ang = np.stack([np.radians(20 * np.sin(2 * np.pi * ph + k)) for k in range(7)], axis=1)
    fz = np.where(stance, 800 * np.sin(np.pi * ph / 0.6), 0.0)
    grf = np.stack([0.2 * fz * np.sin(2 * np.pi * ph / 0.6), 0.05 * fz, fz], axis=1)
    mom = np.stack([np.where(stance, 90 * np.sin(np.pi * ph / 0.6 + k), 0.0) for k in range(7)], 1)
    rf = -grf[:, None, :] * (1 + 0.1 * np.arange(4))[None, :, None]
    rng = np.random.default_rng(1)
    ang = ang + rng.normal(0, 0.01, ang.shape)
    strides = [(k * T, (k + 1) * T) for k in range(n_strides)]
    return dict(time_s=t, strides=strides, body_mass_kg=80.0, side="right", angles_rad=ang,
                moments_nm=mom, grf_n=grf, reaction_forces_n=rf)


def _check_png(path):
    import matplotlib.image as mpimg

    assert path.is_file()
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 500 and img.shape[1] > 500
    # not a blank canvas: a figure with curves has many non-white pixels
    assert (img[..., :3] < 0.9).any(axis=-1).mean() > 0.01
    return img


def _check_svg(path) -> ET.Element:
    """The file parses as XML: an <svg> of a 1200 × 800 px viewBox (12 × 8 in at 100 dpi)."""
    assert path.is_file() and path.suffix == ".svg"
    root = ET.fromstring(path.read_bytes())
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    assert root.get("viewBox") == "0 0 1200 800"
    return root


def _texts(root: ET.Element) -> list[str]:
    return [t.text or "" for t in root.iter("{http://www.w3.org/2000/svg}text")]


def test_write_report_three_strides_writes_four_valid_pngs(tmp_path):
    """A synthetic 3-stride trial (with a reference ankle moment overlaid) writes angles.png,
    grf.png, moments.png and reaction_forces.png through matplotlib into a new nested
    directory; each starts with the PNG signature and reads back with matplotlib as an image
    of 1200×800 px (12×8 in at 100 dpi)."""
    out = tmp_path / "new" / "report"
    ref = {"moments.talocrural_flexion lab ankle moment":
           np.tile(np.sin(np.linspace(0, np.pi, 101)), (4, 1))}
    paths = write_report(out, **_synthetic_trial(), toe_off_pct=[60.0, 61.0, np.nan],
                         title="synthetic", reference=ref, figure_format="png")
    assert [p.name for p in paths] == [f"{n}.png" for n in FIGURES if n != "powers"]
    for p in paths:
        assert p.parent == out
        img = _check_png(p)
        assert img.shape[:2] == (800, 1200)


def test_the_default_svg_report_has_the_reference_and_needs_no_matplotlib(tmp_path):
    """The default format is SVG, written in a new process that never imports matplotlib; the
    reference curve is a dashed line named in the moments panel's legend, and the panel
    titles count the strides."""
    code = f"""
import sys
import numpy as np
sys.path.insert(0, {str(Path(__file__).parent)!r})
from test_outputs_report import _synthetic_trial
from legfoot_ros.outputs.report import write_report
ref = {{"moments.talocrural_flexion lab ankle moment": np.tile(np.sin(np.linspace(0, np.pi, 101)), (4, 1))}}
paths = write_report({str(tmp_path)!r}, **_synthetic_trial(), toe_off_pct=[60.0, 61.0, 59.0], title="t", reference=ref)
print(",".join(p.name for p in paths))
assert "matplotlib" not in sys.modules, "matplotlib imported"
"""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().split(",") == [f"{n}.svg" for n in FIGURES if n != "powers"]
    texts = _texts(_check_svg(tmp_path / "moments.svg"))
    assert "lab ankle moment (mean, n = 4)" in texts
    assert texts.count("n = 3 strides") == 7
    root = _check_svg(tmp_path / "angles.svg")
    assert "mean toe-off (60 %)" in _texts(root)


def test_write_report_zero_strides_plots_against_time(tmp_path):
    """With no strides (and no toe-off) the four figures are still written as valid SVGs
    (drawn against time, said in the titles and the x label), and a reference is accepted but
    not drawn."""
    trial = _synthetic_trial()
    trial.update(strides=[], side="left")
    ref = {"grf.z": np.ones((2, 101))}
    paths = write_report(tmp_path, **trial, toe_off_pct=None, title="no strides", reference=ref)
    assert sorted(p.name for p in paths) == sorted(f"{n}.svg" for n in FIGURES if n != "powers")
    for p in paths:
        texts = _texts(_check_svg(p))
        assert "no strides: whole trial vs time" in texts
        assert "time (s) — no strides" in texts
        assert not any("(mean, n = 2)" in t for t in texts)


def test_write_report_warns_about_dropped_strides(tmp_path):
    """A stride whose angles are more than 20 % NaN is dropped from those curves and
    write_report reports it with a RuntimeWarning naming the panel and the stride."""
    trial = _synthetic_trial(n_strides=3)
    t = trial["time_s"]
    a = trial["angles_rad"].copy()
    a[(t > 1.1) & (t < 1.6), 4] = np.nan  # about 45 % of stride 1, talocrural only
    trial["angles_rad"] = a
    with pytest.warns(RuntimeWarning, match=r"angles\.talocrural_flexion: stride 1"):
        write_report(tmp_path, **trial, toe_off_pct=[60, 60, 60], title="gaps")


def test_write_report_rejects_bad_arguments(tmp_path):
    """An unknown reference panel key, a wrong array shape, a bad side or a non-positive body
    mass raise ValueError before any figure is written."""
    trial = _synthetic_trial()
    with pytest.raises(ValueError, match="reference"):
        write_report(tmp_path / "a", **trial, toe_off_pct=None, title="x",
                     reference={"ankle": np.zeros((1, 101))})
    bad = dict(trial, moments_nm=trial["moments_nm"][:, :6])
    with pytest.raises(ValueError, match="moments_nm"):
        write_report(tmp_path / "b", **bad, toe_off_pct=None, title="x")
    with pytest.raises(ValueError, match="side"):
        write_report(tmp_path / "c", **dict(trial, side="both"), toe_off_pct=None, title="x")
    with pytest.raises(ValueError, match="body_mass_kg"):
        write_report(tmp_path / "d", **dict(trial, body_mass_kg=0.0), toe_off_pct=None, title="x")
    assert not any((tmp_path / d).exists() for d in "abcd")
    assert "moments.talocrural_flexion" in reference_keys()
    assert "reaction_forces.talocrural.z" in reference_keys()


def _svg_texts(paths) -> dict[str, str]:
    """Each SVG's texts, one line each (titles and labels are split into lines)."""
    return {p.stem: "\n".join(_texts(_check_svg(p))) for p in paths}


def test_powers_one_stride_not_measured_and_svg(tmp_path):
    """With powers the report has a powers figure (W/kg, 'generation' on its axes); a DOF left
    out of ``measured`` says 'not measured' in its angle, moment and power panels and the
    others do not; one stride gives neither '± 1 SD' nor 'mean' in titles and legends (three
    do); PDF is written through matplotlib when asked."""
    trial = _synthetic_trial(n_strides=1)
    power = trial["moments_nm"] * 0.5
    measured = [d for d in DOF_NAMES if d != "mtp_flexion"]
    one = _svg_texts(write_report(tmp_path / "one", **trial, toe_off_pct=[60.0], title="one",
                                  powers_w=power, measured=measured))
    three = _svg_texts(write_report(tmp_path / "three", **_synthetic_trial(n_strides=3), toe_off_pct=[60.0] * 3,
                                    title="three", figure_format="svg"))
    assert sorted(one) == sorted(FIGURES)
    assert "W/kg" in one["powers"] and "generation" in one["powers"]
    for name in ("angles", "moments", "powers"):
        assert one[name].count("not measured") == 1, name
    assert "not measured" not in one["grf"]
    for text in one.values():
        assert "± 1 SD" not in text and "±1 SD" not in text and "mean over strides" not in text
        assert "1 stride" in text
    assert all("±1 SD" in text and "mean over strides" in text for text in three.values())
    pdf = write_report(tmp_path / "pdf", **trial, toe_off_pct=None, title="pdf", figure_format="pdf")
    assert all(p.suffix == ".pdf" and p.read_bytes()[:5] == b"%PDF-" for p in pdf)
    with pytest.raises(ValueError, match="figure_format"):
        write_report(tmp_path / "bad", **trial, toe_off_pct=None, title="x", figure_format="jpg")
    with pytest.raises(ValueError, match="measured"):
        write_report(tmp_path / "bad", **trial, toe_off_pct=None, title="x", measured=["ankle"])


def test_a_table_page_in_svg_and_through_matplotlib(tmp_path):
    """The spatiotemporal page's table (a TableView) as SVG: the title, the bold header and every
    cell as text, escaped; as PNG through matplotlib: a 1200×800 px image."""
    from legfoot_ros.outputs.report_figure import TableView, write_table

    view = TableView("Spatiotemporal <test> & co", ["parameter", "unit", "right", "left"],
                     [["Walking speed", "m/s", "1.18 ± 0.06  (n=2)", "—"], ["Strides / steps", "", "2 / 3", "3 / 4"]],
                     [0.24, 0.12, 0.3, 0.3], "note one\nnote <two>")
    svg = write_table(view, tmp_path / "page", "svg")
    assert svg.name == "page.svg"
    root = _check_svg(svg)
    texts = _texts(root)
    assert texts[0] == "Spatiotemporal <test> & co"
    for cell in ("parameter", "Walking speed", "1.18 ± 0.06  (n=2)", "—", "3 / 4", "note <two>"):
        assert cell in texts
    bold = [t.text for t in root.iter("{http://www.w3.org/2000/svg}text") if t.get("font-weight") == "bold"]
    assert bold == ["parameter", "unit", "right", "left"]
    img = _check_png(write_table(view, tmp_path / "page", "png"))
    assert img.shape[:2] == (800, 1200)
