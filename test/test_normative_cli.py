"""The issue's cases of a band that does not fit, end to end through the CLI (``legfoot
normative build``, ``legfoot process --normative``) on the shared trials: a band built without
a static trial applied to a static-calibrated trial of another marker map, a child pooled with
an adult, a trial with no stride. Only the CLI and its files are used, so each case also runs
on the code before the change (where it went through silently)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import svg_texts

from legfoot_ros.cli import main

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CHIBA, REHA, OSIM = DATA / "chiba_msfoot", DATA / "rehazenter_2014001", DATA / "opensim_gait2354"
pytestmark = pytest.mark.skipif(not all(d.is_dir() for d in (CHIBA, REHA, OSIM)),
                                reason=f"shared data not found at {DATA}")


@pytest.fixture(scope="module")
def band(tmp_path_factory) -> Path:
    """A band of chiba a03's adult (both legs), built without a static trial: its angles are
    zero at the aligned marker frames."""
    path = tmp_path_factory.mktemp("band") / "band.json"
    assert main(["normative", "build", str(CHIBA / "walkNorm_NP1023a03.c3d"), "--markers", "chiba_msfoot",
                 "--out", str(path)]) == 0
    return path


def _codes(doc: dict) -> list[str]:
    return [w["code"] for w in doc["warnings"]]


def test_a_band_of_another_angle_zero_and_map_warns_and_leaves_the_angles_unscored(band, tmp_path):
    """rehazenter's left leg, calibrated on its static trial (angles zero at the standing
    pose), walking at 0.4 m/s, against the chiba band (no static trial, 1.15-1.20 m/s): before,
    every angle was scored without a word (the issue: leg rotation rms_z 20.9, the standing
    offsets and not the gait); now the three differences are warning codes, no angle curve is
    scored or drawn (each listed with the reason), the moments still are, and the joints the
    constructed M5/M6 make rigid are listed as not measured."""
    out = tmp_path / "reha"
    assert main(["process", str(REHA / "2014001_C1_01.c3d"), "--static", str(REHA / "2014001_ST.c3d"),
                 "--markers", "rehazenter_2014001", "--side", "left", "--normative", str(band),
                 "--out", str(out), "--no-recording", "--no-rrd"]) == 0
    doc = json.loads((out / "summary.json").read_text())
    assert "midtarsal_abduction" not in doc["measured"]["joint_angles"]  # M5/M6 constructed: rigid
    assert {"normative_map", "normative_angle_zero", "normative_speed"} <= set(_codes(doc))
    cmp = doc["normative"]
    assert not [k for k in cmp["curves"] if k.startswith("angles.")], cmp["curves"].keys()
    assert cmp["not_compared"]["angles.leg_rotation"].startswith("angles not scored")
    assert "moments.talocrural_flexion" in cmp["curves"]  # the kinetics of its plate stance are
    assert cmp["not_compared"]["moments.midtarsal_flexion"].startswith("midtarsal_flexion not measured")
    assert not any(t.startswith("normative mean") for t in svg_texts(out / "report" / "angles.svg"))
    assert any(t.startswith("normative mean") for t in svg_texts(out / "report" / "moments.svg"))


def test_a_child_and_an_adult_are_pooled_only_with_allow_mixed(tmp_path, capsys):
    """chiba a16 (28.3 kg, 1.28 m child) with a03 (57 kg, 1.555 m adult): before, pooled into
    one band without a word; now refused (exit 1, no file) naming the factor, and with
    --allow-mixed written with both subjects' ranges and the note."""
    trials = [str(CHIBA / "walkNorm_NP1023a03.c3d"), str(CHIBA / "walkNorm_NP1001a16.c3d")]
    out = tmp_path / "mixed.json"
    assert main(["normative", "build", *trials, "--markers", "chiba_msfoot", "--out", str(out)]) != 0
    assert "2.01x" in capsys.readouterr().err and not out.exists()
    assert main(["normative", "build", *trials, "--markers", "chiba_msfoot", "--out", str(out),
                 "--allow-mixed"]) == 0
    doc = json.loads(out.read_text())
    mass = doc["conditions"]["mass_kg"]
    assert (mass["min"], mass["max"]) == pytest.approx((28.3, 57.0), abs=1e-4) and doc["conditions"]["allow_mixed"]
    assert any("2.01x" in n for n in doc["notes"])


def test_an_empty_comparison_says_why(band, tmp_path):
    """OpenSim's left leg has no full stride in the trial: before, ``normative: {}`` with no
    word; now ``empty_why`` says there is no stride and a normative_empty warning is given."""
    out = tmp_path / "osim"
    assert main(["process", str(OSIM / "subject01_walk1.trc"), "--static", str(OSIM / "subject01_static.trc"),
                 "--markers", "opensim_gait2354", "--side", "left", "--mass", "72.6", "--height", "1.8",
                 "--normative", str(band), "--out", str(out), "--no-recording", "--no-rrd", "--no-report"]) == 0
    doc = json.loads((out / "summary.json").read_text())
    assert doc["strides"] == [] and doc["normative"]["curves"] == {}
    assert doc["normative"]["empty_why"].startswith("the trial has no stride")
    assert "normative_empty" in _codes(doc)


def test_a_rigid_joint_is_neither_scored_nor_drawn_against_a_band_that_fits(tmp_path):
    """The issue's case: on rehazenter M5/M6 are constructed from the three fore-foot markers,
    so midtarsal abduction spans 0.18°; it was listed in measured.joint_angles, drawn and scored
    against the band. A band of rehazenter's own walk built with its static trial (the same map
    and angle zero: no warning of the fit) now records its angle zero, scores the measured
    angles, and leaves the rigid joints out of the band, the score, the figure and
    measured.joint_angles, listed under measured.not_measured with the reason."""
    walk, static = str(REHA / "2014001_C1_01.c3d"), str(REHA / "2014001_ST.c3d")
    band = tmp_path / "band.json"
    assert main(["normative", "build", walk, "--static", static, "--markers", "rehazenter_2014001",
                 "--out", str(band)]) == 0
    built = json.loads(band.read_text())
    assert built["conditions"]["angle_zero"] == "reference pose"
    rigid = {"midtarsal_flexion", "midtarsal_abduction", "midfoot_rotation", "mtp_flexion"}
    assert not {k.split(".")[1] for k in built["curves"]} & rigid
    out = tmp_path / "reha"
    assert main(["process", walk, "--static", static, "--markers", "rehazenter_2014001", "--side", "left",
                 "--normative", str(band), "--out", str(out), "--no-recording", "--no-rrd"]) == 0
    doc = json.loads((out / "summary.json").read_text())
    assert not [c for c in _codes(doc) if c.startswith("normative_")], _codes(doc)
    assert set(doc["measured"]["not_measured"]) == rigid
    assert doc["measured"]["not_measured"]["midtarsal_abduction"]["code"] == "rigid_by_construction"
    assert not rigid & set(doc["measured"]["joint_angles"])
    scored = {k.split(".")[1] for k in doc["normative"]["curves"]}
    assert "talocrural_flexion" in scored and not scored & rigid
    texts = svg_texts(out / "report" / "angles.svg")
    assert sum(t.startswith("not measured") for t in texts) == len(rigid)


def test_static_trials_pair_with_the_trials_or_are_refused(tmp_path, capsys):
    """--static is given once (every trial) or once per trial; two for three trials is refused
    by name before anything is read."""
    trials = [str(CHIBA / n) for n in ("walkNorm_NP1023a03.c3d", "walkNorm_NP1023a04.c3d", "walkNorm_NP1001a16.c3d")]
    st = str(REHA / "2014001_ST.c3d")
    assert main(["normative", "build", *trials, "--static", st, "--static", st, "--markers", "chiba_msfoot",
                 "--out", str(tmp_path / "b.json")]) != 0
    assert "--static given 2 times for 3 trials" in capsys.readouterr().err
