"""QTM TSV reader and writer: hand-written small exports (valid, lenient, malformed) and a
round trip of a real trial converted from C3D (read(write(trial)) == trial within the printed
precision).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.files import read_trial
from legfoot_ros.files.c3d import read_c3d
from legfoot_ros.files.errors import (ImplausibleUnitsError, MissingFileError, MissingItemError, TrialFileError,
                                         TruncatedFileError, UnknownFormatError)
from legfoot_ros.files.qtm_tsv import (COP_DECIMALS, FORCE_DECIMALS, MARKER_DECIMALS, MOMENT_DECIMALS,
                                          TIME_DECIMALS, find_force_files, read_qtm_tsv, write_qtm_tsv)
from legfoot_ros.files.readers import detect_vertical_axis
from support import DATA


MARKERS_3D = """\
FILE_VERSION\t2.0.0
NO_OF_FRAMES\t4
NO_OF_CAMERAS\t8
NO_OF_MARKERS\t2
FREQUENCY\t100
NO_OF_ANALOG\t0
ANALOG_FREQUENCY\t0
DESCRIPTION\t--
TIME_STAMP\t2013-05-02, 10:11:12.345\t1234.5678
DATA_INCLUDED\t3D
EVENT\tRight Foot Strike\t3\t0.020
MARKER_NAMES\tHEEL\tKNEE
TRAJECTORY_TYPES\tMeasured\tMeasured
Frame\tTime\tHEEL X\tHEEL Y\tHEEL Z\tKNEE X\tKNEE Y\tKNEE Z
1\t0.000\t300.000\t420.000\t60.000\t310.000\t425.000\t480.000
2\t0.010\t301.000\t420.000\t59.000\t311.000\t425.000\t481.000
3\t0.020\t0.000\t0.000\t0.000\t312.000\t425.000\t482.000
4\t0.030\t303.000\t420.000\t57.000\t313.000\t425.000\t483.000
"""

# A 600 x 400 mm plate centred at (300, 400, 0) mm, plate axes x = lab x, y = -lab y, z down.
FORCE_1 = """\
NO_OF_SAMPLES\t8
FREQUENCY\t200
TIME_STAMP\t2013-05-02, 10:11:12.345\t1234.5678
FIRST_SAMPLE\t0
DESCRIPTION\tForce data in local (force plate) coordinates
DATA_INCLUDED\tForce
FORCE_PLATE_TYPE\tKistler
FORCE_PLATE_MODEL\t9281E
FORCE_PLATE_NAME\tForce-plate 1
FORCE_PLATE_CORNER_POSX_POSY_X\t600.000
FORCE_PLATE_CORNER_POSX_POSY_Y\t200.000
FORCE_PLATE_CORNER_POSX_POSY_Z\t0.000
FORCE_PLATE_CORNER_NEGX_POSY_X\t0.000
FORCE_PLATE_CORNER_NEGX_POSY_Y\t200.000
FORCE_PLATE_CORNER_NEGX_POSY_Z\t0.000
FORCE_PLATE_CORNER_NEGX_NEGY_X\t0.000
FORCE_PLATE_CORNER_NEGX_NEGY_Y\t600.000
FORCE_PLATE_CORNER_NEGX_NEGY_Z\t0.000
FORCE_PLATE_CORNER_POSX_NEGY_X\t600.000
FORCE_PLATE_CORNER_POSX_NEGY_Y\t600.000
FORCE_PLATE_CORNER_POSX_NEGY_Z\t0.000
FORCE_PLATE_OFFSET_X\t0.000
FORCE_PLATE_LENGTH\t600.000
FORCE_PLATE_WIDTH\t400.000
SAMPLE\tTIME\tForce_X\tForce_Y\tForce_Z\tMoment_X\tMoment_Y\tMoment_Z\tCOP_X\tCOP_Y\tCOP_Z
1\t0.000\t0.000\t0.000\t0.000\t0.000\t0.000\t0.000\t0.000\t0.000\t0.000
2\t0.005\t0.100\t0.000\t2.000\t0.000\t0.000\t0.000\t0.000\t0.000\t0.000
3\t0.010\t20.000\t10.000\t700.000\t-21.000\t-35.000\t3.100\t50.000\t-30.000\t0.000
4\t0.015\t20.000\t10.000\t700.000\t-21.000\t-35.000\t3.100\t50.000\t-30.000\t0.000
5\t0.020\t20.000\t10.000\t700.000\t-21.000\t-35.000\t3.100\t50.000\t-30.000\t0.000
6\t0.025\t20.000\t10.000\t700.000\t-21.000\t-35.000\t3.100\t50.000\t-30.000\t0.000
7\t0.030\t20.000\t10.000\t700.000\t-21.000\t-35.000\t3.100\t50.000\t-30.000\t0.000
8\t0.035\t20.000\t10.000\t700.000\t-21.000\t-35.000\t3.100\t50.000\t-30.000\t0.000
"""


def _write(tmp_path: Path, text_3d: str = MARKERS_3D, force: str | None = FORCE_1, stem: str = "walk",
           newline: str = "\n") -> Path:
    p = tmp_path / f"{stem}.tsv"
    p.write_bytes(text_3d.replace("\n", newline).encode())
    if force is not None:
        (tmp_path / f"{stem}_f_1.tsv").write_bytes(force.replace("\n", newline).encode())
    return p


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), start=1) if needle in line)


def test_small_export_reads_in_si_with_qtm_force_convention(tmp_path):
    """A hand-written QTM export: mm -> m, a 0/0/0 gap -> NaN, 100 Hz markers from t = 0, the
    event (label, context) relative to the first frame, and the plate: QTM's force *on the plate*
    in local plate axes (z down) becomes the ground's force on the foot in the Z-up lab:
    F = (-20, +10, +700) N; COP local (50, -30) mm -> lab (0.35, 0.43, 0) m; the free moment
    M_z - (x F_y - y F_x) = 3.1 - 0.5 - 0.6 = 2 N·m on the plate (about plate z, down) is
    +2 N·m about lab z on the foot; COP NaN and free moment 0 while unloaded."""
    trial = read_trial(_write(tmp_path))
    mk = trial.markers
    assert mk.labels == ["HEEL", "KNEE"] and mk.rate_hz == 100.0
    np.testing.assert_allclose(mk.time_s, [0.0, 0.01, 0.02, 0.03])
    np.testing.assert_allclose(mk.positions_m[0], [[0.300, 0.420, 0.060], [0.310, 0.425, 0.480]])
    assert np.all(np.isnan(mk.positions_m[2, 0])) and np.all(np.isfinite(mk.positions_m[2, 1]))
    assert [(e.label, e.context) for e in trial.events] == [("Foot Strike", "Right")]
    assert trial.events[0].time_s == pytest.approx(0.02)
    np.testing.assert_array_equal(trial.lab_to_file, np.eye(3))
    assert detect_vertical_axis(trial)[:2] == ("z", 1)
    (pl,) = trial.plates
    assert pl.name == "Force-plate 1" and pl.rate_hz == 200.0
    np.testing.assert_allclose(pl.time_s, np.arange(8) / 200.0)
    np.testing.assert_allclose(pl.corners_m, [[0.6, 0.2, 0], [0, 0.2, 0], [0, 0.6, 0], [0.6, 0.6, 0]])
    np.testing.assert_allclose(pl.force_n[2:], np.tile([-20.0, 10.0, 700.0], (6, 1)))
    np.testing.assert_allclose(pl.cop_m[2:], np.tile([0.35, 0.43, 0.0], (6, 1)), atol=1e-12)
    np.testing.assert_allclose(pl.free_moment_nm[2:], np.tile([0.0, 0.0, 2.0], (6, 1)), atol=1e-12)
    assert np.all(np.isnan(pl.cop_m[:2])) and np.all(pl.free_moment_nm[:2] == 0.0)
    np.testing.assert_allclose(pl.force_n[1], [-0.1, 0.0, 2.0])  # kept below the COP guard
    assert any("Kistler" in n and "negated" in n for n in trial.notes)


def test_lab_coordinates_and_lenient_layout(tmp_path):
    """The same plate exported in world (lab) coordinates, with CRLF line ends, no FILE_VERSION,
    no TRAJECTORY_TYPES, no Frame/Time columns nor column row in the 3D file, and trailing tabs,
    reads to the same ground reaction: the moment about the plate centre in lab axes is
    (r × F + T) for the action F = (20, -10, -700) N at r = (0.05, 0.03, 0) m, T = (0, 0, -2)."""
    lines = [ln for ln in MARKERS_3D.splitlines() if not ln.startswith(("FILE_VERSION", "TRAJECTORY", "Frame"))]
    lines = [("\t".join(ln.split("\t")[2:]) + "\t") if ln[:1].isdigit() else ln for ln in lines]
    f_a, r, t_a = np.array([20.0, -10.0, -700.0]), np.array([0.05, 0.03, 0.0]), np.array([0.0, 0.0, -2.0])
    m = np.cross(r, f_a) + t_a
    row = "\t".join(f"{v:.3f}" for v in [*f_a, *m, 350.0, 430.0, 0.0])
    force = FORCE_1.replace("local (force plate)", "world (lab)").split("\nSAMPLE\t")[0] + "\n"
    force += "SAMPLE\tTIME\t" + "\t".join(["Force_X", "Force_Y", "Force_Z", "Moment_X", "Moment_Y", "Moment_Z",
                                          "COP_X", "COP_Y", "COP_Z"]) + "\n"
    force += "".join(f"{i + 1}\t{i * 0.005:.3f}\t{row}\t\n" for i in range(8))
    path = _write(tmp_path, "\n".join(lines) + "\n", force, newline="\r\n")
    trial = read_qtm_tsv(path)
    assert trial.markers.positions_m.shape == (4, 2, 3)
    np.testing.assert_allclose(trial.markers.positions_m[3, 1], [0.313, 0.425, 0.483])
    pl = trial.plates[0]
    np.testing.assert_allclose(pl.force_n, np.tile([-20.0, 10.0, 700.0], (8, 1)))
    np.testing.assert_allclose(pl.cop_m, np.tile([0.35, 0.43, 0.0], (8, 1)), atol=1e-12)
    np.testing.assert_allclose(pl.free_moment_nm, np.tile([0.0, 0.0, 2.0], (8, 1)), atol=1e-3)
    assert any("lab coordinates" in n for n in trial.notes)


def test_force_files_are_found_by_qtm_naming(tmp_path):
    """<stem>_f_1.tsv, <stem>_f_2.tsv ... <stem>_f_10.tsv are found in numeric order next to the 3D
    file; other stems are not; force_tsvs=[] reads no plates; a given force file that does not
    exist is a MissingFileError."""
    path = _write(tmp_path)
    for k in (2, 10):
        (tmp_path / f"walk_f_{k}.tsv").write_text(FORCE_1.replace("Force-plate 1", f"Force-plate {k}"))
    (tmp_path / "walker_f_3.tsv").write_text(FORCE_1)
    assert [f.name for f in find_force_files(path)] == ["walk_f_1.tsv", "walk_f_2.tsv", "walk_f_10.tsv"]
    trial = read_qtm_tsv(path)
    assert [pl.name for pl in trial.plates] == ["Force-plate 1", "Force-plate 2", "Force-plate 10"]
    assert read_qtm_tsv(path, force_tsvs=[]).plates == []
    with pytest.raises(MissingFileError, match="walk_f_9.tsv"):
        read_qtm_tsv(path, force_tsvs=[tmp_path / "walk_f_9.tsv"])


@pytest.mark.parametrize("case", ["truncated_row", "frames_more", "frames_fewer", "non_numeric", "no_names",
                                  "markers_count", "not_3d", "no_frequency"])
def test_malformed_3d_files_name_the_file_and_the_line_or_field(tmp_path, case):
    """Each malformed 3D export raises a TrialFileError (the right subclass) whose message names
    the file and the line, column or header field, with what was expected and what came."""
    text = MARKERS_3D
    if case == "truncated_row":
        text = text.rstrip("\n").rsplit("\t", 3)[0] + "\n"
        expect, words = TruncatedFileError, [f"line {_line_of(MARKERS_3D, '4' + chr(9) + '0.030')} (frame 4)",
                                              "8 tab-separated values", "got 5"]
    elif case == "frames_more":
        text = text.replace("NO_OF_FRAMES\t4", "NO_OF_FRAMES\t5")
        expect, words = TruncatedFileError, ["field NO_OF_FRAMES (line 2)", "5 data rows", "4 data rows"]
    elif case == "frames_fewer":
        text = text.replace("NO_OF_FRAMES\t4", "NO_OF_FRAMES\t3")
        expect, words = TrialFileError, ["field NO_OF_FRAMES", "3 data rows", "4 data rows"]
    elif case == "non_numeric":
        text = text.replace("481.000", "4B1.000")
        expect, words = TrialFileError, [f"line {_line_of(MARKERS_3D, '481.000')} (frame 2)", "column 'KNEE Z'",
                                         "a number", "'4B1.000'"]
    elif case == "no_names":
        text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("MARKER_NAMES")) + "\n"
        expect, words = MissingItemError, ["field MARKER_NAMES", "absent"]
    elif case == "markers_count":
        text = text.replace("NO_OF_MARKERS\t2", "NO_OF_MARKERS\t3")
        expect, words = TrialFileError, ["field NO_OF_MARKERS", "the 2 names", "got 3"]
    elif case == "not_3d":
        text = text.replace("DATA_INCLUDED\t3D", "DATA_INCLUDED\t2D")
        expect, words = UnknownFormatError, ["field DATA_INCLUDED", "expected 3D", "got 2D"]
    else:
        text = text.replace("FREQUENCY\t100", "FREQUENCY\tEXT")
        expect, words = TrialFileError, ["field FREQUENCY", "a number", "'EXT'"]
    path = _write(tmp_path, text)
    with pytest.raises(expect) as err:
        read_trial(path)
    message = str(err.value)
    assert str(path) in message
    for w in words:
        assert w in message, (w, message)


@pytest.mark.parametrize("case", ["missing_corner", "truncated_row", "non_numeric", "samples", "missing_column"])
def test_malformed_force_files_name_the_file_and_the_item(tmp_path, case):
    """A malformed force TSV raises a TrialFileError naming the force file and the field, line or
    column."""
    text = FORCE_1
    if case == "missing_corner":
        text = "\n".join(ln for ln in text.splitlines() if "NEGX_NEGY_Y" not in ln) + "\n"
        expect, words = MissingItemError, ["field FORCE_PLATE_CORNER_NEGX_NEGY_Y"]
    elif case == "truncated_row":
        text = text.rstrip("\n")[:-12] + "\n"
        expect, words = TruncatedFileError, [f"line {len(FORCE_1.splitlines())} (sample 8)"]
    elif case == "non_numeric":
        text = text.replace("-35.000", "n/a", 1)
        expect, words = TrialFileError, ["column 'Moment_Y'", "'n/a'"]
    elif case == "samples":
        text = text.replace("NO_OF_SAMPLES\t8", "NO_OF_SAMPLES\t9")
        expect, words = TruncatedFileError, ["field NO_OF_SAMPLES", "9 data rows", "8 data rows"]
    else:
        text = text.replace("\tCOP_Y", "\tCOP_YY")
        expect, words = MissingItemError, ["column 'COP_Y'"]
    _write(tmp_path, force=text)
    with pytest.raises(expect) as err:
        read_qtm_tsv(tmp_path / "walk.tsv")
    message = str(err.value)
    assert "walk_f_1.tsv" in message
    for w in words:
        assert w in message, (w, message)


def test_missing_marker_and_binary_file(tmp_path):
    """Asking for a marker the export lacks names it; a binary file given as .tsv is refused as
    not text."""
    path = _write(tmp_path)
    assert read_qtm_tsv(path, markers=["KNEE"]).markers.labels == ["KNEE"]
    with pytest.raises(MissingItemError, match="'ANKLE'"):
        read_qtm_tsv(path, markers=["KNEE", "ANKLE"])
    binary = tmp_path / "bin.tsv"
    binary.write_bytes(b"\x00\x01\x02NO_OF_FRAMES")
    with pytest.raises(UnknownFormatError, match="bin.tsv"):
        read_trial(binary)


@pytest.fixture(scope="module")
def real_trial():
    if not DATA.is_dir():
        pytest.skip(f"shared gait data folder {DATA} is absent")
    return read_c3d(DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d")


def _half(decimals: int) -> float:
    return 0.5 * 10.0 ** -decimals


def _assert_round_trip(trial, back, force_tol: float, cop_tol: float, moment_tol: float, corner_tol: float):
    mk0, mk1 = trial.markers, back.markers
    assert mk1.labels == mk0.labels and mk1.rate_hz == mk0.rate_hz
    np.testing.assert_allclose(mk1.time_s, mk0.time_s, atol=1e-12)
    np.testing.assert_array_equal(np.isnan(mk1.positions_m), np.isnan(mk0.positions_m))
    assert np.nanmax(np.abs(mk1.positions_m - mk0.positions_m)) <= _half(MARKER_DECIMALS) * 1e-3 + 1e-12
    assert back.subject == trial.subject
    assert [(e.label, e.context) for e in back.events] == [(e.label, e.context) for e in trial.events]
    np.testing.assert_allclose([e.time_s for e in back.events], [e.time_s for e in trial.events],
                               atol=_half(TIME_DECIMALS) + 1e-12)
    np.testing.assert_allclose(back.lab_to_file, trial.lab_to_file)
    assert [p.name for p in back.plates] == [p.name for p in trial.plates]
    for p0, p1 in zip(trial.plates, back.plates):
        assert p1.rate_hz == p0.rate_hz
        np.testing.assert_allclose(p1.time_s, p0.time_s, atol=_half(TIME_DECIMALS))
        assert np.abs(p1.corners_m - p0.corners_m).max() <= corner_tol
        assert np.abs(p1.force_n - p0.force_n).max() <= force_tol
        near_guard = np.abs(p0.force_n[:, 2] - 10.0) < 2 * force_tol
        m0, m1 = np.isnan(p0.cop_m[:, 0]), np.isnan(p1.cop_m[:, 0])
        np.testing.assert_array_equal(m0[~near_guard], m1[~near_guard])
        both = ~m0 & ~m1
        if both.any():
            assert np.abs(p1.cop_m[both] - p0.cop_m[both]).max() <= cop_tol
        assert np.abs(p1.free_moment_nm[~near_guard] - p0.free_moment_nm[~near_guard]).max() <= moment_tol


def test_round_trip_of_a_real_trial_in_lab_coordinates(real_trial, tmp_path):
    """read(write(trial)) == trial for a real Vicon trial converted from C3D (216 markers at
    150 Hz, 4 plates at 1500 Hz): markers within half the printed 0.001 mm, forces within half
    the printed 0.001 N, COP within 0.0005 mm, corners within 0.0005 mm, free moment within what
    the printed moment, force, COP and corners allow, same NaN gaps, events, subject and rates."""
    files = write_qtm_tsv(real_trial, tmp_path / "walk.tsv")
    assert [f.name for f in files] == ["walk.tsv"] + [f"walk_f_{k}.tsv" for k in range(1, 5)]
    back = read_trial(files[0])
    f_max = max(np.abs(p.force_n).max() for p in real_trial.plates)
    r_max = max(np.nanmax(np.abs(p.cop_m - p.corners_m.mean(axis=0))) for p in real_trial.plates
                if np.isfinite(p.cop_m).any())
    mm = _half(MARKER_DECIMALS) * 1e-3
    moment_tol = (_half(MOMENT_DECIMALS) + r_max * _half(FORCE_DECIMALS) * np.sqrt(3)
                  + f_max * (_half(COP_DECIMALS) * 1e-3 + mm) * np.sqrt(3) * 2)
    _assert_round_trip(real_trial, back, force_tol=_half(FORCE_DECIMALS) + 1e-9,
                       cop_tol=_half(COP_DECIMALS) * 1e-3 + 1e-12, moment_tol=moment_tol, corner_tol=mm + 1e-12)


def test_round_trip_of_a_real_trial_in_plate_coordinates(real_trial, tmp_path):
    """Written in local plate axes, the round trip also holds; the plate axes are rebuilt from the
    printed corners, so the tolerance adds that rotation (<= 2 x 0.0005 mm over the plate's
    shortest side) times the largest force or lever arm."""
    files = write_qtm_tsv(real_trial, tmp_path / "walk.tsv", coordinates="plate")
    back = read_qtm_tsv(files[0], files[1:])
    f_max = max(np.abs(p.force_n).max() for p in real_trial.plates)
    side = min(np.linalg.norm(p.corners_m[0] - p.corners_m[3]) for p in real_trial.plates)
    angle = 4 * _half(MARKER_DECIMALS) * 1e-3 / side
    _assert_round_trip(real_trial, back, force_tol=_half(FORCE_DECIMALS) * 2 + f_max * angle,
                       cop_tol=4e-6, moment_tol=2e-3, corner_tol=_half(MARKER_DECIMALS) * 1e-3 + 1e-12)
    assert any("plate coordinates" in n for n in back.notes)


def test_writer_refuses_plates_without_corners(tmp_path, real_trial):
    """QTM force files need plate corners: a plate with NaN corners (as from an OpenSim .mot) is
    refused by name rather than written wrong."""
    import copy

    trial = copy.deepcopy(real_trial)
    trial.plates = trial.plates[:1]
    trial.plates[0].corners_m = np.full((4, 3), np.nan)
    with pytest.raises(TrialFileError, match="corners"):
        write_qtm_tsv(trial, tmp_path / "x.tsv")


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
        return text[:j] + "x\t\n -.e"[int(rng.integers(7))] + text[j + 1:]
    else:
        return text[:int(rng.integers(len(text)))]
    return "\n".join(lines)


@pytest.mark.filterwarnings("error")
def test_no_other_exception_type_escapes_on_damaged_exports(tmp_path):
    """400 randomly damaged copies of the small export (3D or force file: lines dropped or
    doubled, cells dropped, characters changed, files cut) either read or raise a TrialFileError
    naming the damaged file; no other exception (nor a numpy warning) escapes."""
    rng = np.random.default_rng(7)
    for k in range(400):
        damaged_force = bool(k % 2)
        text_3d = MARKERS_3D if damaged_force else _mutate(MARKERS_3D, rng)
        force = _mutate(FORCE_1, rng) if damaged_force else FORCE_1
        path = _write(tmp_path, text_3d, force)
        try:
            read_qtm_tsv(path)
        except TrialFileError as exc:
            assert ("walk_f_1.tsv" if damaged_force else "walk.tsv") in str(exc)


def test_a_tsv_whose_markers_are_not_mm_is_refused_unless_overridden(tmp_path):
    """QTM writes mm without a unit field: a 3D TSV holding metres (a foot-sized cloud spanning
    a fraction of a millimetre once read as mm) is refused naming the file and saying the data
    look like m; ``marker_units='m'`` reads it so."""
    text = MARKERS_3D
    for mm in ("300.000", "301.000", "302.000", "303.000", "310.000", "311.000", "312.000", "313.000", "420.000",
               "425.000", "60.000", "59.000", "57.000", "480.000", "481.000", "482.000", "483.000"):
        text = text.replace(f"\t{mm}", f"\t{float(mm) / 1000:.6f}")
    path = _write(tmp_path, text, None)
    with pytest.raises(ImplausibleUnitsError) as err:
        read_trial(path, force_files=[])
    message = str(err.value)
    assert message.startswith(f"{path}: marker coordinates (QTM TSV: mm): expected marker coordinates plausible in mm")
    assert "the data look like m " in message
    got = read_trial(path, force_files=[], marker_units="m").markers.positions_m
    want = read_trial(_write(tmp_path, MARKERS_3D, None, stem="mm"), force_files=[]).markers.positions_m
    np.testing.assert_allclose(got, want, atol=1e-9, equal_nan=True)
