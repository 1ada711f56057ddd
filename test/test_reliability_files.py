"""Issue #23 point 5: the files a user gives that were read wrong with exit status 0 or blamed on
the wrong thing: a C3D longer than the header can count, marker maps that send two markers to
one label or hold a key twice, combination weights that are not numbers in range, a TRC in cm
labelled mm, and an ``.mcap`` file read together with its folder's other recordings."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.core.protocol import MarkerMapError
from legfoot_ros.files.errors import ImplausibleUnitsError, RecordingCutShortError, TrialFileError
from legfoot_ros.files.marker_maps import load_marker_map
from legfoot_ros.files.trials import read_trial
from support import OPENSIM, needs

REPO = Path(__file__).resolve().parents[1]
SAMPLE_BAG = REPO / "bags" / "synthetic_walk"


# ------------------------------------------------------------------------------------------- C3D

def _c3d(path: Path, frames: int) -> Path:
    """A C3D of one marker and ``frames`` frames, as ezc3d writes it: past 65,535 frames its header
    and POINT:FRAMES say 65,535 while the data section holds them all."""
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [300.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("A",)
    c["data"]["points"] = np.ones((4, 1, frames))
    c.write(str(path))
    return path


def test_a_c3d_longer_than_65535_frames_is_refused_naming_the_counts(tmp_path):
    """70,000 frames in the file, 65,535 in the header (its 16-bit limit; ezc3d reads only those):
    refused, naming the file, the announced count and the count the file's size holds, instead
    of a trial cut to 65,535 frames (15 s of a 300 Hz trial lost without a word)."""
    path = _c3d(tmp_path / "long.c3d", 70_000)
    with pytest.raises(TrialFileError) as err:
        read_trial(path)
    text = str(err.value)
    assert str(path) in text and "65535 frames" in text and "room for 700" in text and "65,535" in text, text


def test_a_c3d_with_more_frames_than_announced_is_refused_and_its_padding_is_not(tmp_path):
    """A short file's last block padding is not frames (it reads); frames appended beyond the
    announced ones (more than a block) are refused rather than left out."""
    path = _c3d(tmp_path / "short.c3d", 100)
    # read_trial refuses a one-marker file for other reasons only after the layout is checked
    from legfoot_ros.files.c3d import c3d_layout
    assert c3d_layout(path)["frames"] == 100
    with open(path, "ab") as fh:
        fh.write(np.ones(4 * 200, dtype=np.float32).tobytes())  # 200 more frames of one marker
    with pytest.raises(TrialFileError) as err:
        c3d_layout(path)
    assert "the 100 frames" in str(err.value) and "more frames than announced" in str(err.value)


# ------------------------------------------------------------------------------------ marker maps

def _map(tmp_path: Path, right: str, left: str = "") -> Path:
    path = tmp_path / "lab.yaml"
    path.write_text("name: lab\nsides:\n  right:\n" + right + (("  left:\n" + left) if left else ""), encoding="utf-8")
    return path


GOOD_RIGHT = "".join(f"    M{k}: R{k}\n" for k in (1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 13))


def test_a_map_sending_two_protocol_markers_to_one_label_is_refused(tmp_path):
    """M3 and M4 (the first and fifth metatarsal heads) both on RTOE put the MTP axis through one
    point: the map is refused, naming the file, both markers and the label."""
    path = _map(tmp_path, GOOD_RIGHT.replace("M4: R4", "M4: R3"))
    with pytest.raises(MarkerMapError) as err:
        load_marker_map(path)
    text = str(err.value)
    assert str(path) in text and "sides.right.M4" in text and "sides.right.M3" in text and "'R3'" in text, text


def test_a_map_sending_one_label_to_both_legs_is_refused(tmp_path):
    """The left leg's M9 on the right heel's label: refused like two markers of one side."""
    path = _map(tmp_path, GOOD_RIGHT, "    M1: L1\n    M9: R9\n")
    with pytest.raises(MarkerMapError) as err:
        load_marker_map(path)
    assert "sides.left.M9" in str(err.value) and "sides.right.M9" in str(err.value)


def test_a_marker_deliberately_built_from_another_label_stays_allowed(tmp_path):
    """The documented way to reuse a label (a combination of weight 1, reported as constructed), as
    the shipped OpenSim map does for M2, is not a duplicate."""
    mmap = load_marker_map(_map(tmp_path, GOOD_RIGHT.replace("M2: R2", "M2: {combination: {R1: 1.0}}")))
    assert mmap.sides["right"]["M2"].kind == "combination"
    load_marker_map("opensim_gait2354")


def test_a_map_with_a_key_given_twice_is_refused(tmp_path):
    """YAML keeps the last of two ``M5:`` keys silently: the map is refused naming the key and both lines."""
    path = _map(tmp_path, GOOD_RIGHT + "    M5: R55\n")
    with pytest.raises(MarkerMapError) as err:
        load_marker_map(path)
    text = str(err.value)
    assert str(path) in text and "'M5'" in text and "twice" in text and "lines 8 and 15" in text, text


@pytest.mark.parametrize("weights", ["{R1: true, R2: false}", "{R1: -1000, R2: 1001}", "{R1: '0.5', R2: 0.5}",
                                     "{R1: .nan, R2: 1.0}", "{R1: 11.0, R2: -10.0}"])
def test_combination_weights_must_be_finite_numbers_within_the_stated_range(tmp_path, weights):
    """Booleans (YAML true/false are 1 and 0 to Python), strings, NaN and weights beyond +-10 are
    refused naming the marker, even when they sum to 1."""
    path = _map(tmp_path, GOOD_RIGHT.replace("M5: R5", f"M5: {{combination: {weights}}}"))
    with pytest.raises(MarkerMapError) as err:
        load_marker_map(path)
    text = str(err.value)
    assert str(path) in text and "sides.right.M5" in text and "from -10 to 10" in text, text


def test_extrapolating_weights_within_the_range_stay_allowed(tmp_path):
    """2 and -1 (a point mirrored about another, the shipped OpenSim map's M5) and 10/-9 are read."""
    mmap = load_marker_map(_map(tmp_path, GOOD_RIGHT.replace("M5: R5", "M5: {combination: {R5: 10, R6: -9.0}}")))
    assert mmap.sides["right"]["M5"].weights == (10.0, -9.0)


# ------------------------------------------------------------------------------------------ units

def _trc_scaled(src: Path, out: Path, factor: float) -> Path:
    """A copy of the TRC ``src`` with every coordinate times ``factor``, its Units field kept."""
    lines = src.read_text(encoding="utf-8").split("\n")
    rows = []
    for line in lines[5:]:
        f = line.split("\t")
        if len(f) > 2:
            f = f[:2] + [f"{float(x) * factor:.5f}" if x.strip() else x for x in f[2:]]
        rows.append("\t".join(f))
    out.write_text("\n".join(lines[:5] + rows), encoding="utf-8")
    return out


@needs(OPENSIM)
def test_a_trc_in_cm_labelled_mm_is_refused_by_the_unit_check(tmp_path):
    """The OpenSim walk (Units mm) with its numbers in cm spans 0.2 m 'in mm' (a plausible leg) but
    its markers lie 11 mm apart: the unit check refuses it, naming the Units field and cm,
    instead of a foot-length error about an option that was not given."""
    path = _trc_scaled(OPENSIM / "subject01_walk1.trc", tmp_path / "walk_cm.trc", 0.1)
    with pytest.raises(ImplausibleUnitsError) as err:
        read_trial(path, force_files=[OPENSIM / "subject01_walk1_grf.mot"])
    text = str(err.value)
    assert str(path) in text and "field Units" in text and "look like cm" in text and "--marker-units cm" in text
    given = read_trial(path, force_files=[OPENSIM / "subject01_walk1_grf.mot"], marker_units="cm")
    original = read_trial(OPENSIM / "subject01_walk1.trc")
    np.testing.assert_allclose(given.markers.positions_m, original.markers.positions_m, atol=1e-7, equal_nan=True)


@needs(OPENSIM)
def test_the_cm_as_mm_case_through_process_names_the_unit_not_foot_length(tmp_path, legfoot):
    """`legfoot process` of that file: exit 1, one line about the marker unit, no --foot-length."""
    path = _trc_scaled(OPENSIM / "subject01_walk1.trc", tmp_path / "walk_cm.trc", 0.1)
    shutil.copy(OPENSIM / "subject01_walk1_grf.mot", tmp_path / "walk_cm_grf.mot")
    run = legfoot("process", path, "--markers", "opensim_gait2354", "--static", OPENSIM / "subject01_static.trc",
                  "--side", "right", "--mass", 72.6, "--height", 1.8, "--out", tmp_path / "out", "--no-rrd")
    assert run.code == 1, run
    assert "look like cm" in run.err and "foot-length" not in run.err and "foot length" not in run.err, run.err


# ------------------------------------------------------------------------------------ recordings

def _cut(src: Path, out: Path) -> Path:
    data = src.read_bytes()
    out.write_bytes(data[: len(data) * 2 // 3])
    return out


def test_an_mcap_file_is_read_without_its_siblings(tmp_path):
    """A folder of two recordings as .mcap files, one cut short: the intact one is read whole (the
    same trial as its own rosbag2 directory), and the cut one's error names the cut file, not
    its sibling."""
    intact = tmp_path / "a.mcap"
    shutil.copy(SAMPLE_BAG / "synthetic_walk.mcap", intact)
    cut = _cut(SAMPLE_BAG / "synthetic_walk.mcap", tmp_path / "b.mcap")
    trial, reference = read_trial(intact), read_trial(SAMPLE_BAG)
    np.testing.assert_array_equal(trial.markers.positions_m, reference.markers.positions_m)
    assert len(trial.plates) == len(reference.plates)
    with pytest.raises(RecordingCutShortError) as err:
        read_trial(cut)
    assert str(cut) in str(err.value) and "a.mcap" not in str(err.value)


def test_an_mcap_file_beside_a_damaged_one_is_processed(tmp_path, legfoot):
    """`legfoot process x.mcap` beside a cut sibling: exit 0, the intact file's frames."""
    shutil.copy(SAMPLE_BAG / "synthetic_walk.mcap", tmp_path / "a.mcap")
    _cut(SAMPLE_BAG / "synthetic_walk.mcap", tmp_path / "b.mcap")
    run = legfoot("process", tmp_path / "a.mcap", "--markers", "legfoot_synthetic", "--static",
                  REPO / "bags" / "synthetic_static.tsv", "--side", "right", "--mass", 87, "--height", 1.87,
                  "--out", tmp_path / "out", "--no-report", "--no-rrd", "--no-recording")
    assert run.code == 0, run.err
    assert "b.mcap" not in run.err
