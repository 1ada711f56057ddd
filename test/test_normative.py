"""Normative bands: the statistics on constructed curves, a band file built from shared trials
against the same band recomputed here from the trials' own results.csv, and another trial
checked against it."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from conftest import svg_texts

from legfoot_ros.files.normative_file import NormativeFileError, band_conditions, read_bands
from legfoot_ros.cli import main
from legfoot_ros.core.calibration import ANGLE_ZERO_FRAMES
from legfoot_ros.core.normative import (MAX_HEIGHT_FACTOR, MAX_MASS_FACTOR, SD_FLOOR_FRACTION, Band,
                                        MixedSubjectsError, NormativeError, build_bands, check_subjects, compare)
from support import DATA

CHIBA = DATA / "chiba_msfoot"


def test_band_statistics_and_z_scores_of_constructed_curves():
    """Strides mean(p) + c_k * s(p) with c = -1, 0, 1: the band's mean is mean(p) and its SD
    s(p) (sample SD of -1, 0, 1 is 1); a subject at mean + 0.5 s has rms z 0.5 and is within
    1 SD everywhere, at mean + 2 s rms z 2 and nowhere within; a NaN stride point is left out
    of that point only; one stride is no band."""
    p = np.linspace(0, 1, 101)
    mean, s = np.sin(2 * np.pi * p) * 10, 1.0 + p
    curves = [mean + c * s for c in (-1.0, 0.0, 1.0)]
    bands = build_bands({"angles.talocrural_flexion": curves, "moments.mtp_flexion": [mean]})
    assert set(bands) == {"angles.talocrural_flexion"} and bands["angles.talocrural_flexion"].n == 3
    b = bands["angles.talocrural_flexion"]
    np.testing.assert_allclose(b.mean, mean, atol=1e-12)
    np.testing.assert_allclose(b.sd, s, atol=1e-12)
    holed = [c.copy() for c in curves]
    holed[0][50] = np.nan
    h = build_bands({"angles.talocrural_flexion": holed})["angles.talocrural_flexion"]
    assert h.mean[50] == pytest.approx(np.mean([curves[1][50], curves[2][50]]))
    np.testing.assert_allclose(np.delete(h.mean, 50), np.delete(mean, 50), atol=1e-12)
    near = compare({"angles.talocrural_flexion": mean + 0.5 * s}, bands)["angles.talocrural_flexion"]
    far = compare({"angles.talocrural_flexion": mean + 2.0 * s}, bands)["angles.talocrural_flexion"]
    assert near["rms_z"] == pytest.approx(0.5) and near["within_1sd_pct"] == 100.0
    assert far["rms_z"] == pytest.approx(2.0) and far["within_1sd_pct"] == 0.0
    # a band that hardly varies: its SD counts as SD_FLOOR_FRACTION of the mean's range
    flat = {"moments.mtp_flexion": Band(mean, np.full(101, 1e-9), 5)}
    z = compare({"moments.mtp_flexion": mean + 1.0}, flat)["moments.mtp_flexion"]["rms_z"]
    assert z == pytest.approx(1.0 / (SD_FLOOR_FRACTION * np.ptp(mean)))
    with pytest.raises(NormativeError, match="curve 'ankle'"):
        build_bands({"ankle": curves})


def _cycle(t: np.ndarray, y: np.ndarray, a: float, b: float) -> np.ndarray:
    x = np.linspace(a, b, 101)
    return np.interp(x, t, y, left=np.nan, right=np.nan)


@pytest.mark.skipif(not CHIBA.is_dir(), reason=f"shared data not found at {CHIBA}")
def test_a_band_from_shared_trials_and_another_trial_checked_against_it(tmp_path, capsys):
    """``normative build`` over chiba a03 (both legs) gives a talocrural moment band equal to
    the mean and SD recomputed here from a03's own results.csv and strides (np.interp on each
    stride, kinetic strides only); a04 (the same adult, another trial, a little faster: its
    peak is above this narrow 3-stride band) is close to it (rms z under 2), its sign-flipped
    curve is not (rms z over 3); the band file is drawn in the report and refused by name when malformed."""
    band_file = tmp_path / "band.json"
    assert main(["normative", "build", str(CHIBA / "walkNorm_NP1023a03.c3d"), "--markers", "chiba_msfoot",
                 "--out", str(band_file)]) == 0
    bands, doc = read_bands(band_file)
    assert {leg["side"] for leg in doc["legs"]} == {"right", "left"}
    cond = band_conditions(doc, band_file)  # what the band was built from
    assert cond.markers == "chiba_msfoot" and cond.angle_zero == ANGLE_ZERO_FRAMES and cond.age_years is None
    assert cond.mass_kg == (57.0, 57.0) and cond.height_m == pytest.approx((1.555, 1.555))
    # the same band from a03's results.csv
    assert main(["process", "--no-rrd", str(CHIBA / "walkNorm_NP1023a03.c3d"), "--markers", "chiba_msfoot", "--out",
                 str(tmp_path / "a03"), "--no-recording", "--no-report"]) == 0
    strides = []
    for side in ("right", "left"):
        rows = list(csv.DictReader(open(tmp_path / "a03" / side / "results.csv")))
        t = np.array([float(r["time_s"]) for r in rows])
        m = np.array([float(r["talocrural_flexion_moment_nm_per_kg"] or "nan") for r in rows])
        for s in json.loads((tmp_path / "a03" / side / "summary.json").read_text())["strides"]:
            if s["moment_peaks"]:
                strides.append(_cycle(t, m, s["start_s"], s["end_s"]))
    speeds = [json.loads((tmp_path / "a03" / side / "summary.json").read_text())["spatiotemporal"][side]
              ["walking_speed_m_s"]["mean"] for side in ("right", "left")]
    assert cond.speed_m_s == pytest.approx((min(speeds), max(speeds)), abs=1e-6)
    band = bands["moments.talocrural_flexion"]
    assert band.n == len(strides) >= 2
    ok = np.all(np.isfinite(strides), axis=0)
    np.testing.assert_allclose(band.mean[ok], np.mean(strides, axis=0)[ok], atol=2e-3)
    np.testing.assert_allclose(band.sd[ok], np.std(strides, axis=0, ddof=1)[ok], atol=2e-3)
    # another trial against it
    out = tmp_path / "a04"
    assert main(["process", "--no-rrd", str(CHIBA / "walkNorm_NP1023a04.c3d"), "--markers", "chiba_msfoot", "--side", "right",
                 "--normative", str(band_file), "--out", str(out), "--no-recording"]) == 0
    a04 = json.loads((out / "summary.json").read_text())
    cmp = a04["normative"]["curves"]["moments.talocrural_flexion"]
    assert cmp["rms_z"] < 2.0
    # the same map and angle zero: no warning of the band's fit
    assert not [w for w in a04["warnings"] if w["code"] in ("normative_map", "normative_angle_zero")]
    rows = list(csv.DictReader(open(out / "results.csv")))
    t = np.array([float(r["time_s"]) for r in rows])
    m = np.array([float(r["talocrural_flexion_moment_nm_per_kg"] or "nan") for r in rows])
    s = [s for s in json.loads((out / "summary.json").read_text())["strides"] if s["moment_peaks"]][0]
    mine = _cycle(t, m, s["start_s"], s["end_s"])
    flipped = compare({"moments.talocrural_flexion": -mine}, bands)["moments.talocrural_flexion"]
    assert flipped["rms_z"] > 3.0
    assert any(t.startswith("normative mean ±1 SD (n = ") for t in svg_texts(out / "report" / "moments.svg"))
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "legfoot_ros normative 1", "points": 101,
                               "curves": {"moments.talocrural_flexion": {"mean": [0.0] * 100, "sd": [1.0] * 101,
                                                                         "n": 3}}}))
    with pytest.raises(NormativeFileError, match="bad.json: curves.moments.talocrural_flexion: expected 101"):
        read_bands(bad)
    capsys.readouterr()
    assert main(["process", "--no-rrd", str(CHIBA / "walkNorm_NP1023a04.c3d"), "--markers", "chiba_msfoot", "--side", "right",
                 "--normative", str(bad), "--out", str(tmp_path / "x")]) != 0
    assert "bad.json: curves.moments.talocrural_flexion" in capsys.readouterr().err


def test_subjects_of_different_groups_are_pooled_only_when_asked():
    """Heaviest / lightest above MAX_MASS_FACTOR or tallest / shortest above MAX_HEIGHT_FACTOR
    is refused, naming both subjects and the factor (28.3 kg child and 57 kg adult: 2.01x; a
    1.10 m child with a 1.60 m adult: 1.45x); with allow_mixed the findings come back as notes;
    an adult group of 50-90 kg and 1.52-1.90 m pools without a word."""
    child, adult = ("a16.c3d", 28.3, 1.28), ("a03.c3d", 57.0, 1.555)
    with pytest.raises(MixedSubjectsError) as err:
        check_subjects([adult, child])
    msg = str(err.value)
    assert "mass differs by 2.01x (28.3 kg: a16.c3d; 57 kg: a03.c3d)" in msg and "--allow-mixed" in msg
    assert "height" not in msg  # 1.555 / 1.28 = 1.21x is within the height factor
    with pytest.raises(MixedSubjectsError, match=r"height differs by 1.45x \(1.1 m: small; 1.6 m: tall\)"):
        check_subjects([("small", 40.0, 1.10), ("tall", 60.0, 1.60)])
    assert len(check_subjects([adult, child], allow_mixed=True)) == 1
    assert check_subjects([("a", 50.0, 1.52), ("b", 90.0, 1.90), ("c", 70.0, 1.75)]) == []
    from legfoot_ros.cli import normative as cli_normative  # its --allow-mixed help states the same factors
    assert (cli_normative.MAX_MASS_FACTOR, cli_normative.MAX_HEIGHT_FACTOR) == (MAX_MASS_FACTOR, MAX_HEIGHT_FACTOR)


@pytest.mark.skipif(not CHIBA.is_dir(), reason=f"shared data not found at {CHIBA}")
def test_normative_build_refuses_a_child_with_an_adult(tmp_path, capsys):
    """The issue's case: 'normative build' pooled the 28.3 kg child of a16 with the 57 kg adult
    of a03 without a word. It now stops before processing anything, names both trials and asks
    for --allow-mixed; no band file is written."""
    band = tmp_path / "band.json"
    argv = ["normative", "build", str(CHIBA / "walkNorm_NP1023a03.c3d"), str(CHIBA / "walkNorm_NP1001a16.c3d"),
            "--markers", "chiba_msfoot", "--out", str(band)]
    assert main(argv) != 0
    err = capsys.readouterr().err
    assert "--allow-mixed" in err and "walkNorm_NP1001a16.c3d" in err and "2.01x" in err
    assert not band.exists()


def test_band_file_conditions_are_read_and_checked(tmp_path):
    """A format-2 file's conditions come back as written; a format-1 file (no conditions) reads
    as None (its comparison then warns normative_conditions_unknown); malformed conditions are
    refused naming the field."""
    from legfoot_ros.files.normative_file import write_bands
    from legfoot_ros.core.normative import BandConditions

    x = np.linspace(0, 1, 101)
    bands = build_bands({"angles.talocrural_flexion": [np.sin(6 * x) + c for c in (-1.0, 0.0, 1.0)]})
    cond = BandConditions("chiba_msfoot", ANGLE_ZERO_FRAMES, (50.0, 70.0), (1.6, 1.8), (20.0, 30.0), (1.1, 1.4))
    path = tmp_path / "b.json"
    write_bands(path, bands, points=101, built_from={"markers": "chiba_msfoot", "legs": []}, conditions=cond)
    assert band_conditions(read_bands(path)[1], path) == cond
    doc = json.loads(path.read_text())
    old = {k: v for k, v in doc.items() if k != "conditions"} | {"format": "legfoot_ros normative 1"}
    (tmp_path / "old.json").write_text(json.dumps(old))
    assert band_conditions(read_bands(tmp_path / "old.json")[1], tmp_path / "old.json") is None
    doc["conditions"]["mass_kg"] = {"min": 70.0, "max": 50.0}
    path.write_text(json.dumps(doc))
    with pytest.raises(NormativeFileError, match="b.json: conditions.mass_kg: expected finite min <= max"):
        read_bands(path)


def test_the_controls_age_is_one_number_or_a_range():
    """--age (the files carry no age): '25' is 25-25 years, '20-30' the range; a reversed or
    out-of-range value is refused by argparse naming it."""
    import argparse

    from legfoot_ros.cli.normative import _age_range

    assert _age_range("25") == (25.0, 25.0) and _age_range("20-30") == (20.0, 30.0)
    for bad in ("30-20", "150", "x", "1-2-3"):
        with pytest.raises(argparse.ArgumentTypeError, match=repr(bad)):
            _age_range(bad)
