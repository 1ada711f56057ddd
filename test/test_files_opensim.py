"""OpenSim TRC + GRF .mot reader on the shared gait2354 subject01 trial (Y-up files), the
extension dispatch of read_trial, and malformed TRC/MOT files.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.files import read_trial
from legfoot_ros.files.errors import (ImplausibleUnitsError, MissingFileError, MissingItemError, TrialFileError,
                                         TruncatedFileError, UnknownFormatError)
from legfoot_ros.files.opensim import read_mot, read_opensim, read_trc
from legfoot_ros.files.readers import detect_vertical_axis
from support import DATA

OSIM = DATA / "opensim_gait2354"
WALK, STATIC, GRF = OSIM / "subject01_walk1.trc", OSIM / "subject01_static.trc", OSIM / "subject01_walk1_grf.mot"
Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # p_file = R p_lab

needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"shared gait data folder {DATA} is absent")


@pytest.fixture(scope="module")
def walk():
    if not DATA.is_dir():
        pytest.skip(f"shared gait data folder {DATA} is absent")
    return read_trial(WALK)


def _loaded_frames(trial, plate, minimum_n=100.0):
    loaded = plate.force_n[:, 2] > minimum_n
    frames = np.clip(np.rint(plate.time_s[loaded] * trial.markers.rate_hz).astype(int), 0,
                     len(trial.markers.time_s) - 1)
    return loaded, frames


@needs_data
def test_walk_trc_reads_in_metres_rotated_to_z_up(walk):
    """The walk TRC (60 Hz, 151 frames, 41 markers, mm, Y up) reads in metres and is rotated into
    the Z-up lab: lab x = file x (forward), lab y = -file z, lab z = file y, recorded as
    lab_to_file; the converted trial's vertical, found again from its forces, is +z; the pelvis
    markers ride about 1 m high and the upper shank markers 0.3-0.7 m."""
    mk = walk.markers
    assert mk.rate_hz == 60.0 and mk.positions_m.shape == (151, 41, 3)
    np.testing.assert_allclose(mk.time_s, np.arange(151) / 60.0)
    np.testing.assert_array_equal(walk.lab_to_file, Y_UP)
    assert detect_vertical_axis(walk)[:2] == ("z", 1)
    raw = np.loadtxt(WALK, skiprows=6, usecols=(2, 3, 4), max_rows=1)  # R.ASIS, file frame, mm
    np.testing.assert_allclose(mk.trajectory("R.ASIS")[0], np.array([raw[0], -raw[2], raw[1]]) * 1e-3)
    for label in ("R.ASIS", "L.ASIS", "V.Sacral"):
        assert 0.85 < np.nanmedian(mk.trajectory(label)[:, 2]) < 1.2
    for label in ("R.Shank.Upper", "L.Shank.Upper"):
        assert 0.3 < np.nanmedian(mk.trajectory(label)[:, 2]) < 0.7
    assert any("file +y" in n and "rotated to Z-up" in n for n in walk.notes)


@needs_data
def test_static_trc_knee_heights_and_no_grf():
    """The static TRC (300 frames, 49 markers incl. knee epicondyles) is Y-up too: knee markers
    0.3-0.7 m and malleoli below 0.15 m above the floor; without a <stem>_grf.mot it has no
    plates, and says so."""
    trial = read_trial(STATIC)
    assert trial.markers.positions_m.shape == (300, 49, 3)
    np.testing.assert_array_equal(trial.lab_to_file, Y_UP)
    for label in ("R.Knee.Lat", "R.Knee.Med", "L.Knee.Lat", "L.Knee.Med"):
        assert 0.3 < np.nanmedian(trial.markers.trajectory(label)[:, 2]) < 0.7
    for label in ("R.Ankle.Lat", "L.Ankle.Lat"):
        assert 0.0 < np.nanmedian(trial.markers.trajectory(label)[:, 2]) < 0.15
    assert trial.plates == [] and any("no GRF file" in n for n in trial.notes)


@needs_data
def test_grf_mot_plates_rates_and_timing(walk):
    """The GRF .mot found next to the TRC gives two plates named by their column prefixes at
    600 Hz (1501 samples) against 60 Hz markers (151 frames): ten samples per frame, both spanning
    the same 2.5 s, starting together."""
    assert [pl.name for pl in walk.plates] == ["ground_force", "1_ground_force"]
    for pl in walk.plates:
        assert pl.rate_hz == 600.0 == 10 * walk.markers.rate_hz
        assert len(pl.time_s) == 1501 == 10 * (len(walk.markers.time_s) - 1) + 1
        assert pl.time_s[0] == walk.markers.time_s[0] == 0.0
        assert pl.time_s[-1] == pytest.approx(walk.markers.time_s[-1]) == pytest.approx(2.5)
        assert np.all(np.isnan(pl.corners_m))


@needs_data
def test_grf_is_the_ground_pushing_up_under_the_right_foot(walk):
    """After the same rotation as the markers, each plate's force points up (vertical >= 0, peak
    600-1000 N, shear below 35 % of the peak), its COP sits at floor level (|z| < 1 cm) within
    5 cm of the heel-toe line of one foot while loaded (plate 'ground_force' under the right
    foot, '1_ground_force' under the left), whose heel and toe markers stay below 0.25 m; the
    COP is NaN below the reader's 10 N guard."""
    feet = {"ground_force": "R", "1_ground_force": "L"}
    mk = walk.markers
    for pl in walk.plates:
        fz = pl.force_n[:, 2]
        assert fz.min() >= -1.0 and 600.0 < fz.max() < 1000.0
        assert np.abs(pl.force_n[:, :2]).max() < 0.35 * fz.max()
        loaded, frames = _loaded_frames(walk, pl)
        assert loaded.sum() > 300
        cop = pl.cop_m[loaded]
        assert np.all(np.abs(cop[:, 2]) < 0.01)
        side = feet[pl.name]
        heel, toe = mk.trajectory(f"{side}.Heel")[frames], mk.trajectory(f"{side}.Toe.Tip")[frames]
        a, b, p = heel[:, :2], toe[:, :2], cop[:, :2]
        u = np.clip(np.sum((p - a) * (b - a), axis=1) / np.sum((b - a) ** 2, axis=1), 0.0, 1.0)
        distance = np.linalg.norm(a + u[:, None] * (b - a) - p, axis=1)
        assert np.nanmax(distance) < 0.05, pl.name
        assert np.nanmax(heel[:, 2]) < 0.25 and np.nanmax(toe[:, 2]) < 0.25
        guard = fz < 10.0
        assert np.all(np.isnan(pl.cop_m[guard])) and np.all(pl.free_moment_nm[guard] == 0.0)


@needs_data
def test_read_mot_alone_finds_the_vertical_from_the_forces():
    """Read alone, the .mot's vertical comes from its loaded forces (the ground pushes up): the
    same Y-up rotation as the markers; the torques (free moment about the COP) are kept as the
    file's 3-vectors, rotated."""
    grf = read_mot(GRF)
    np.testing.assert_array_equal(grf.lab_to_file, Y_UP)
    assert grf.rate_hz == 600.0 and grf.start_time_s == 0.0
    raw = np.loadtxt(GRF, skiprows=7)
    pl = grf.plates[0]
    loaded = np.isfinite(pl.cop_m[:, 0])
    np.testing.assert_allclose(pl.force_n, raw[:, [1, 3, 2]] * [1, -1, 1])
    np.testing.assert_allclose(pl.cop_m[loaded], (raw[:, [4, 6, 5]] * [1, -1, 1])[loaded])
    np.testing.assert_allclose(pl.free_moment_nm[loaded], (raw[:, [13, 15, 14]] * [1, -1, 1])[loaded])
    explicit = read_trial(WALK, force_files=[GRF])
    np.testing.assert_array_equal(explicit.plates[1].force_n, read_trial(WALK).plates[1].force_n)


TRC = """\
PathFileType\t4\t(X/Y/Z)\tsmall.trc
DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames
100.00\t100.00\t3\t2\tm\t100.00\t1\t3
Frame#\tTime\tHEAD\t\t\tTOE\t\t
\t\tX1\tY1\tZ1\tX2\tY2\tZ2

1\t0.000\t0.10\t1.70\t0.00\t0.30\t0.02\t0.05
2\t0.010\t0.11\t1.70\t0.00\t\t\t
3\t0.020\t0.12\t1.71\t0.00\t0.32\t0.02\t0.05
"""

MOT_COLUMNS = "\t".join(["time"] + [f"ground_force_{q}{a}" for q in "vp" for a in "xyz"]
                        + [f"ground_torque_{a}" for a in "xyz"])
MOT = f"""\
small_grf.mot
version=1
nRows=3
nColumns=10
inDegrees=yes
endheader
{MOT_COLUMNS}
0\t10\t700\t5\t0.3\t0\t0.05\t0\t2\t0
0.005\t10\t700\t5\t0.31\t0\t0.05\t0\t2\t0
0.01\t10\t5\t5\t0.32\t0\t0.05\t0\t2\t0
"""


def test_small_trc_units_gaps_and_y_up(tmp_path):
    """A hand-written TRC in metres with a gap (empty cells -> NaN) and Y up: HEAD at file
    (0.10, 1.70, 0.00) is lab (0.10, 0.00, 1.70); its .mot (200 Hz) pushes up with 700 N and a
    2 N·m torque about file y = lab z; below 10 N vertical the COP is NaN."""
    (tmp_path / "small.trc").write_text(TRC)
    (tmp_path / "small_grf.mot").write_text(MOT)
    trial = read_opensim(tmp_path / "small.trc")
    np.testing.assert_allclose(trial.markers.positions_m[0, 0], [0.10, 0.0, 1.70])
    np.testing.assert_allclose(trial.markers.positions_m[0, 1], [0.30, -0.05, 0.02])
    assert np.all(np.isnan(trial.markers.positions_m[1, 1]))
    (pl,) = trial.plates
    assert pl.rate_hz == 200.0
    np.testing.assert_allclose(pl.force_n[0], [10.0, -5.0, 700.0])
    np.testing.assert_allclose(pl.cop_m[0], [0.3, -0.05, 0.0])
    np.testing.assert_allclose(pl.free_moment_nm[0], [0.0, 0.0, 2.0])
    assert np.all(np.isnan(pl.cop_m[2])) and np.all(pl.free_moment_nm[2] == 0.0)


@pytest.mark.parametrize("case", ["truncated", "frames", "non_numeric", "not_trc", "units", "missing_marker"])
def test_malformed_trc_names_the_file_and_the_item(tmp_path, case):
    """Malformed TRC files raise a TrialFileError subclass naming the file and the line, column
    or field."""
    text, kwargs = TRC, {}
    if case == "truncated":
        text = text.rstrip("\n")[:-10] + "\n"
        expect, words = TruncatedFileError, ["line 9 (frame 3)", "8 tab-separated values"]
    elif case == "frames":
        text = text.replace("\t3\t2\tm", "\t4\t2\tm")
        expect, words = TruncatedFileError, ["field NumFrames", "4 data rows", "3 data rows"]
    elif case == "non_numeric":
        text = text.replace("1.71", "x.71")
        expect, words = TrialFileError, ["line 9 (frame 3)", "column 'HEAD Y'", "'x.71'"]
    elif case == "not_trc":
        text = "Frame\tTime\n1\t0\n"
        expect, words = UnknownFormatError, ["line 1", "PathFileType"]
    elif case == "units":
        text = text.replace("\tm\t100", "\tfurlong\t100")
        expect, words = TrialFileError, ["field Units", "'furlong'"]
    else:
        kwargs = {"markers": ["HEAD", "HEEL"]}
        expect, words = MissingItemError, ["marker 'HEEL'"]
    path = tmp_path / "bad.trc"
    path.write_text(text)
    with pytest.raises(expect) as err:
        read_trial(path, **kwargs)
    message = str(err.value)
    assert str(path) in message
    for w in words:
        assert w in message, (w, message)


@pytest.mark.parametrize("case", ["no_endheader", "rows", "no_cop", "uneven_time", "short_row"])
def test_malformed_mot_names_the_file_and_the_item(tmp_path, case):
    """Malformed GRF .mot files raise a TrialFileError subclass naming the file and the field,
    line or column."""
    text = MOT
    if case == "no_endheader":
        text = text.replace("endheader\n", "")
        expect, words = MissingItemError, ["'endheader'"]
    elif case == "rows":
        text = text.replace("nRows=3", "nRows=4")
        expect, words = TruncatedFileError, ["field nRows", "4 data rows", "3 data rows"]
    elif case == "no_cop":
        text = text.replace("ground_force_py", "ground_force_qy")
        expect, words = MissingItemError, ["column 'ground_force_py' (line 7)"]
    elif case == "uneven_time":
        text = text.replace("0.01\t10\t5", "0.03\t10\t5")
        expect, words = TrialFileError, ["time column", "uniform sampling"]
    else:
        text = text.rstrip("\n").rsplit("\t", 2)[0] + "\n"
        expect, words = TruncatedFileError, ["line 10 (row 3)", "10 values", "got 8"]
    path = tmp_path / "bad_grf.mot"
    path.write_text(text)
    with pytest.raises(expect) as err:
        read_mot(path)
    message = str(err.value)
    assert str(path) in message
    for w in words:
        assert w in message, (w, message)


def test_read_trial_dispatch_refuses_unknown_or_missing_files(tmp_path):
    """read_trial dispatches on the extension: a .mot alone, an unknown extension and a file that
    does not exist give UnknownFormatError / MissingFileError naming the file, and a .trc given
    two force files is refused."""
    mot = tmp_path / "x.mot"
    mot.write_text(MOT)
    with pytest.raises(UnknownFormatError, match=r"x\.mot.*\.trc"):
        read_trial(mot)
    other = tmp_path / "x.csv"
    other.write_text("a,b\n")
    with pytest.raises(UnknownFormatError, match=r"x\.csv.*'\.csv'"):
        read_trial(other)
    with pytest.raises(MissingFileError, match="absent.trc"):
        read_trial(tmp_path / "absent.trc")
    with pytest.raises(MissingFileError, match="a directory"):
        read_trial(tmp_path)
    (tmp_path / "small.trc").write_text(TRC)
    with pytest.raises(TrialFileError, match="one GRF .mot"):
        read_trial(tmp_path / "small.trc", force_files=[mot, mot])
    assert read_trc(tmp_path / "small.trc").plates == []


def _mutate(text: str, rng) -> str:
    """One random edit: drop/duplicate a line, drop a cell, change or drop a character, cut."""
    lines = text.split("\n")
    i = int(rng.integers(len(lines)))
    kind = int(rng.integers(5))
    if kind == 0:
        del lines[i]
    elif kind == 1:
        lines.insert(i, lines[i])
    elif kind == 2:
        cells = lines[i].split("\t")
        del cells[int(rng.integers(len(cells)))]
        lines[i] = "\t".join(cells)
    elif kind == 3:
        j = int(rng.integers(len(text)))
        return text[:j] + "x\t\n -.e="[int(rng.integers(8))] + text[j + 1:]
    else:
        return text[:int(rng.integers(len(text)))]
    return "\n".join(lines)


@pytest.mark.filterwarnings("error")
def test_no_other_exception_type_escapes_on_damaged_files(tmp_path):
    """400 randomly damaged copies of the small TRC or its GRF .mot either read or raise a
    TrialFileError naming the damaged file; no other exception (nor a numpy warning) escapes."""
    rng = np.random.default_rng(11)
    for k in range(400):
        damaged_mot = bool(k % 2)
        (tmp_path / "small.trc").write_text(TRC if damaged_mot else _mutate(TRC, rng))
        (tmp_path / "small_grf.mot").write_text(_mutate(MOT, rng) if damaged_mot else MOT)
        try:
            read_trial(tmp_path / "small.trc")
        except TrialFileError as exc:
            assert ("small_grf.mot" if damaged_mot else "small.trc") in str(exc)


def _trc_with(tmp_path: Path, units: str, factor: float, name: str = "walk.trc") -> Path:
    """The shared walk TRC with the header's Units set to ``units`` and every coordinate times
    ``factor`` (written with 6 decimals)."""
    lines = WALK.read_text().splitlines()
    keys, values = lines[1].split("\t"), lines[2].split("\t")
    values[keys.index("Units")] = units
    rows = []
    for line in lines[5:]:
        cells = line.split("\t")
        if len(cells) > 2:
            cells[2:] = [f"{float(c) * factor:.6f}" if c.strip() else c for c in cells[2:]]
        rows.append("\t".join(cells))
    path = tmp_path / name
    path.write_text("\n".join(lines[:2] + ["\t".join(values)] + lines[3:5] + rows) + "\n")
    return path


@needs_data
@pytest.mark.parametrize("units, factor, looks", [("m", 1.0, "mm"), ("mm", 1e-3, "m"), ("cm", 1.0, "mm")])
def test_a_trc_unit_the_markers_contradict_is_refused_unless_overridden(tmp_path, units, factor, looks):
    """A TRC whose header says ``units`` but whose markers are in ``looks`` (e.g. 'm' over mm
    numbers: the body would span ~2000 m) is refused with one line naming the file, the Units
    field, the stated unit, the markers' extent and the unit the data look like;
    ``marker_units=looks`` reads it as the unscaled original (a note says it was given)."""
    path = _trc_with(tmp_path, units, factor)
    with pytest.raises(ImplausibleUnitsError) as err:
        read_trial(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"{path}: field Units (line 3): ")
    assert f"plausible in {units} " in message
    assert f"the data look like {looks} " in message and f"--marker-units {looks}" in message
    given = read_trial(path, marker_units=looks)
    original = read_trial(WALK)
    np.testing.assert_allclose(given.markers.positions_m, original.markers.positions_m, atol=2e-6, equal_nan=True)
    assert any("given by the caller" in n for n in given.notes)
