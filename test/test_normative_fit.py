"""What a normative comparison may score, on rehazenter's walk (static-calibrated, M5/M6
constructed): joints the markers do not measure are neither drawn nor scored, a band of another
angle zero or marker map is a warning code, and an empty comparison says why."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import svg_texts

from legfoot_ros.files.marker_maps import load_marker_map
from legfoot_ros.outputs.process_outputs import normative_comparison, summary
from legfoot_ros.outputs.process_report import write_process_report
from legfoot_ros.files.trials import read_trial
from legfoot_ros.core.calibration import ANGLE_ZERO_FRAMES, ANGLE_ZERO_POSE
from legfoot_ros.core.conventions import DOF_NAMES
from legfoot_ros.core.measured import RIGID_BY_CONSTRUCTION
from legfoot_ros.core.normative import NORMATIVE_WARNING_CODES, Band, BandConditions
from legfoot_ros.core.pipeline import process_trial, stride_curves

REHA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rehazenter_2014001"
pytestmark = pytest.mark.skipif(not REHA.is_dir(), reason=f"shared data not found at {REHA}")
MIDFOOT = ("midtarsal_flexion", "midtarsal_abduction", "midfoot_rotation")
MAP = "rehazenter_2014001"


@pytest.fixture(scope="module")
def reha():
    """rehazenter's walk, left leg (its one stride's stance is on a plate: angles and kinetics),
    calibrated on its static trial, processed once."""
    trial, static = read_trial(REHA / "2014001_C1_01.c3d"), read_trial(REHA / "2014001_ST.c3d")
    return process_trial(trial, load_marker_map(MAP), "left", mass_kg=trial.subject.get("mass_kg", 67.0),
                         height_m=trial.subject.get("height_m", 1.655), static=static)


def _own_band(result) -> dict:
    """A band whose mean is the trial's own mean curve (SD 1 in the curve's unit), and for every
    curve the trial does not have (the joints it does not measure) a made-up one."""
    curves = stride_curves(result, 101)
    x = np.linspace(0, 1, 101)
    bands = {}
    for kind in ("angles", "moments", "powers"):
        for d in DOF_NAMES:
            key = f"{kind}.{d}"
            with warnings.catch_warnings():  # a point no stride has stays NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                mean = np.nanmean(curves[key], axis=0) if key in curves else np.sin(2 * np.pi * x)
            bands[key] = Band(mean, np.ones(101), 3)
    return bands


def test_rigid_joints_are_not_measured_drawn_or_scored(reha, tmp_path):
    """The issue's case: rehazenter's midtarsal abduction (M5/M6 constructed) spans a fraction of
    a degree yet was listed in measured.joint_angles, drawn and scored (rms_z 4.07). Now it and
    the other joints of the same three markers are under measured.not_measured with their
    construction as the reason, the angle figure says 'not measured' in their four panels (the
    MTP without toe markers being the fourth), their curves are neither pooled into a band
    (``stride_curves``) nor scored, and each band curve left out says why."""
    doc = summary(reha)
    nm = doc["measured"]["not_measured"]
    assert set(nm) == {"mtp_flexion", *MIDFOOT}, nm
    for d in MIDFOOT:
        assert nm[d]["code"] == RIGID_BY_CONSTRUCTION and "L_FCC, L_FM1, L_FM5" in nm[d]["reason"]
    assert doc["measured"]["joint_angles"] == [d for d in DOF_NAMES if d not in nm]
    span = np.degrees(np.ptp(reha.drivers.angles[:, DOF_NAMES.index("midtarsal_abduction")]))
    assert 0.0 < span < 1.0  # what the old rule (range < 1e-6 rad) called measured
    assert not {k.split(".")[1] for k in stride_curves(reha, 101)} & set(nm)
    paths = write_process_report(reha, tmp_path / "report")
    assert svg_texts(next(p for p in paths if p.stem == "angles")).count("not measured") == 4
    cmp, _ = normative_comparison(reha, "band.json", _own_band(reha),
                                  BandConditions(MAP, ANGLE_ZERO_POSE), markers=MAP)
    assert "angles.midtarsal_abduction" not in cmp["curves"]
    assert cmp["not_compared"]["angles.midtarsal_abduction"].startswith("midtarsal_abduction not measured: the "
                                                                        "marker map builds")
    assert cmp["curves"]["angles.talocrural_flexion"]["rms_z"] == pytest.approx(0.0, abs=1e-9)  # its own mean


def test_a_band_of_another_angle_zero_or_map_is_a_warning(reha):
    """A band whose angles are zero at aligned marker frames (built without static trials)
    against this static-calibrated trial: normative_angle_zero, and its angle curves are not
    scored (each listed with the reason) while its moments are; a band of another marker map:
    normative_map; a band file that records nothing: normative_conditions_unknown; a band that
    fits: no warning."""
    bands = _own_band(reha)
    fits, found = normative_comparison(reha, "b.json", bands, BandConditions(MAP, ANGLE_ZERO_POSE), markers=MAP)
    assert found == [] and fits["warnings"] == []
    cmp, found = normative_comparison(reha, "b.json", bands, BandConditions(MAP, ANGLE_ZERO_FRAMES), markers=MAP)
    assert [w.code for w in found] == ["normative_angle_zero"]
    assert "static trial's pose" in found[0].message and "b.json" in found[0].message
    assert not [k for k in cmp["curves"] if k.startswith("angles.")]
    assert cmp["not_compared"]["angles.talocrural_flexion"].startswith("angles not scored: the band's angles are zero")
    kinetic = [k for k in fits["curves"] if not k.startswith("angles.")]
    assert kinetic and all(cmp["curves"][k] == fits["curves"][k] for k in kinetic)
    _, found = normative_comparison(reha, "b.json", bands, BandConditions("chiba_msfoot", ANGLE_ZERO_POSE),
                                    markers=MAP)
    assert [w.code for w in found] == ["normative_map"] and "'chiba_msfoot'" in found[0].message
    _, found = normative_comparison(reha, "b.json", bands, None, markers=MAP)
    assert [w.code for w in found] == ["normative_conditions_unknown"]
    assert {"normative_map", "normative_angle_zero", "normative_conditions_unknown"} <= set(NORMATIVE_WARNING_CODES)


def test_an_empty_comparison_says_why(reha):
    """A trial without a stride against a band: no curve, ``empty_why`` says there is no
    stride, and a normative_empty warning (the old code wrote ``normative: {}`` silently)."""
    none = dataclasses.replace(reha, strides=[])
    cmp, found = normative_comparison(none, "b.json", _own_band(reha), BandConditions(MAP, ANGLE_ZERO_POSE),
                                      markers=MAP)
    assert cmp["curves"] == {}
    assert set(cmp["not_compared"]) == set(_own_band(reha)) and len(set(cmp["not_compared"].values())) == 1
    assert cmp["empty_why"] == f"the trial has no stride: no gait cycle to compare ({len(_own_band(reha))} curves)"
    assert [w.code for w in found] == ["normative_empty"] and "no stride" in found[0].message
