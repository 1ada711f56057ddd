"""The input guards where the data enters, on the shared real trials with made-up wrong inputs:
refusals end ``legfoot process``/``calibrate`` with exit status 2 and one line naming the file,
marker or side; flagged findings land in summary.json 'warnings' and on stderr; the leg
processor withholds kinetics from frames with a marker fault, in every path."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from support import DATA

ROOT = Path(__file__).resolve().parents[1]
A03 = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"
REHA = DATA / "rehazenter_2014001" / "2014001_C1_01.c3d"
REHA_ST = DATA / "rehazenter_2014001" / "2014001_ST.c3d"
pytestmark = pytest.mark.skipif(not A03.exists(), reason=f"shared data not found: {A03}")
CHIBA_MAP = ROOT / "config" / "markers" / "chiba_msfoot.yaml"


def _map(tmp_path: Path, name: str, edit) -> Path:
    doc = yaml.safe_load(CHIBA_MAP.read_text())
    edit(doc["sides"])
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_a_right_foot_run_as_left_is_refused_by_name(tmp_path, legfoot):
    """A map whose 'left' entries are the right foot's labels: --side left is refused (exit 2,
    one line) naming the side and the pairs' offsets; nothing is written."""
    swapped = _map(tmp_path, "sides", lambda s: s.update(right=s["left"], left=s["right"]))
    code, _, err = legfoot("process", "--no-rrd", str(A03), "--markers", str(swapped), "--side", "left", "--out",
                     str(tmp_path / "out"), "--no-report", "--no-recording")
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "left leg was asked for, but the markers are on a right leg" in err and str(A03) in err
    assert not (tmp_path / "out" / "summary.json").exists()


@pytest.mark.parametrize("pair", [("M7", "M8"), ("M3", "M4")])
def test_swapped_medial_and_lateral_labels_are_refused_naming_the_pair(tmp_path, legfoot, pair):
    """A map with one medial/lateral pair swapped (the malleoli, the metatarsal heads) is refused
    naming that pair, while the other pairs confirm the side."""
    a, b = pair

    def edit(sides):
        r = sides["right"]
        r[a], r[b] = r[b], r[a]

    code, _, err = legfoot("process", "--no-rrd", str(A03), "--markers", str(_map(tmp_path, "pair", edit)), "--side", "right",
                     "--out", str(tmp_path / "out"), "--no-report", "--no-recording")
    assert code == 2 and "Traceback" not in err
    assert f"labels of {a}/{b} are swapped" in err


def test_a_walking_trial_given_as_static_is_refused(tmp_path, legfoot):
    """A walking trial as --static (process) or as the static trial of calibrate is refused: the
    message says it is not a static trial and names the fastest marker's speed."""
    code, _, err = legfoot("process", "--no-rrd", str(A03), "--markers", "chiba_msfoot", "--side", "right", "--static", str(A03),
                     "--out", str(tmp_path / "out"), "--no-report", "--no-recording")
    assert code == 2 and "not a static trial" in err and "m/s" in err
    code, _, err = legfoot("calibrate", str(A03), "--markers", "chiba_msfoot", "--side", "right",
                     "--out", str(tmp_path / "s.yaml"))
    assert code == 2 and "not a static trial" in err and not (tmp_path / "s.yaml").exists()


def test_side_auto_and_the_warnings_of_a_trial_without_static(tmp_path, legfoot):
    """--side auto on a map of both legs takes the right leg once the geometry confirms both, and
    says so; without a static trial the angles' reference is stated (summary 'angle_zero') and
    flagged ``no_static_trial``; a foot on the ground off the plates is flagged
    ``contact_off_plates`` with the count of such frames; each warning is on stderr too."""
    out = tmp_path / "out"
    code, _, err = legfoot("process", "--no-rrd", str(A03), "--markers", "chiba_msfoot", "--side", "auto", "--out", str(out),
                     "--no-report", "--no-recording")
    assert code == 0
    doc = json.loads((out / "summary.json").read_text())
    codes = [w["code"] for w in doc["warnings"]]
    assert doc["side"] == "right"
    assert {"side_auto", "no_static_trial", "contact_off_plates"} <= set(codes)
    assert doc["angle_zero"] == "segment marker frames"
    n_off = doc["frames_flagged"]["unmeasured_contact"]
    assert f"{n_off} of {doc['frames']} frames" in next(w["message"] for w in doc["warnings"]
                                                         if w["code"] == "contact_off_plates")
    for c in codes:
        assert f"warning [{c}]" in err


def test_a_wrong_height_flags_the_leg_length(tmp_path, legfoot):
    """A height 30 % too large (a subject mix-up) makes the markers' knee-ankle distance an
    implausible fraction of it: flagged ``leg_length_vs_height`` (the run goes on)."""
    out = tmp_path / "out"
    code, _, err = legfoot("process", "--no-rrd", str(A03), "--markers", "chiba_msfoot", "--side", "right", "--height",
                     str(1.555 * 1.3), "--out", str(out), "--no-report", "--no-recording")
    assert code == 0
    doc = json.loads((out / "summary.json").read_text())
    assert "leg_length_vs_height" in [w["code"] for w in doc["warnings"]]
    assert "warning [leg_length_vs_height]" in err


def test_a_static_trial_gives_a_pose_reference_without_the_no_static_warning(tmp_path, legfoot):
    """With a real static trial (rehazenter, one frame) the angles are zero in its pose, and no
    ``no_static_trial`` warning is given."""
    out = tmp_path / "out"
    code, _, _ = legfoot("process", "--no-rrd", str(REHA), "--markers", "rehazenter_2014001", "--side", "right", "--static",
                   str(REHA_ST), "--out", str(out), "--no-report", "--no-recording")
    assert code == 0
    doc = json.loads((out / "summary.json").read_text())
    assert doc["angle_zero"] == "reference pose"
    assert "no_static_trial" not in [w["code"] for w in doc["warnings"]]


@pytest.mark.parametrize("stage", ["zero_phase", "fixed_lag", "causal"])
def test_a_label_swap_mid_trial_withholds_those_frames_kinetics(stage):
    """Two labels of one rigid segment swapped for 20 frames mid-stance (the heel and the
    navicular markers of the right foot): the leg processor flags those frames, and the
    neighbours the 6 Hz filter spreads the swap into (within 1/cutoff either side, plus the lag),
    gives them no kinetics, and its warnings say how many; the same trial unswapped has no such
    frame. The same in every filter stage: the whole trial (process) and the streams (replay,
    live)."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.leg import QUALITY_RIGID_FAULT, LegProcessor
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS
    from legfoot_ros.core.pipeline import leg_calibration, leg_inputs

    trial = read_trial(A03)
    mmap = load_marker_map("chiba_msfoot")
    cal = leg_calibration(trial, mmap, "right", mass_kg=57.0, height_m=1.555)
    inp = leg_inputs(trial, mmap, "right")

    def run(own):
        sp = LegProcessor(cal, rate_hz=inp.rate_hz, stage=stage, lag_frames=20, n_plates=inp.plates.shape[1],
                          plate_outlines=inp.plate_outlines)
        return sp, sp.run_trial(inp.time_s, own, inp.other_m, inp.plates)

    _, clean = run(inp.own_m)
    assert not any(f.quality & QUALITY_RIGID_FAULT for f in clean)
    loaded = [f.frame for f in clean if f.result is not None and f.contact]
    mid = loaded[len(loaded) // 2]
    swapped = inp.own_m.copy()
    i, j = PROTOCOL_MARKERS.index("M9"), PROTOCOL_MARKERS.index("M5")
    swapped[mid:mid + 20, [i, j]] = swapped[mid:mid + 20, [j, i]]
    sp, frames = run(swapped)
    flagged = {f.frame for f in frames if f.quality & QUALITY_RIGID_FAULT}
    reach = int(np.ceil(inp.rate_hz / 6.0)) + sp.lag_frames  # the 6 Hz filter's reach, plus the stage's lag
    assert set(range(mid, mid + 20)) <= flagged <= set(range(mid - reach, mid + 20 + reach)), sorted(flagged)
    assert all(frames[k].result is None for k in flagged)
    assert any(w.code == "rigid_segment_fault" and f"{len(flagged)} of" in w.message for w in sp.warnings())
    assert np.isfinite(frames[mid - 10].result.joint_moments).all()


def test_replay_refuses_the_wrong_side_before_any_node_starts(tmp_path, legfoot):
    """``legfoot replay`` checks the side as ``process`` does, before it starts a node: without
    a subject (calibrated from the trial), and with a subject file of the right leg over a map
    whose right entries are the left foot's labels: exit 2, one line, no node logs."""
    swapped = _map(tmp_path, "sides", lambda s: s.update(right=s["left"], left=s["right"]))
    code, _, err = legfoot("replay", str(A03), "--markers", str(swapped), "--side", "right",
                     "--out", str(tmp_path / "r1"), "--no-rrd")
    assert code == 2 and "markers are on a left leg" in err and "Traceback" not in err
    assert not (tmp_path / "r1" / "logs" / "dynamics.log").exists()
    subject = tmp_path / "subject.yaml"
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.outputs.process_outputs import write_subject
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.pipeline import leg_calibration
    cal = leg_calibration(read_trial(A03), load_marker_map("chiba_msfoot"), "right", mass_kg=57.0, height_m=1.555)
    write_subject(cal, cal.reference_markers_m, marker_map="chiba_msfoot", static=False, path=subject)
    code, _, err = legfoot("replay", str(A03), "--markers", str(swapped), "--subject", str(subject),
                     "--out", str(tmp_path / "r2"), "--no-rrd")
    assert code == 2 and "markers are on a left leg" in err
    assert not (tmp_path / "r2" / "logs" / "dynamics.log").exists()
