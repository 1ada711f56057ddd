"""C3D reader: the shared real trials (Vicon chiba_msfoot, Qualisys rehazenter) and synthetic
files with a known load on TYPE 2, 3 and 4 plates.

The shared data are read from ../shared/data (never copied into the repository); the tests
skip only when that folder is absent.
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.adapters import read_trial
from legfoot_ros.adapters.c3d import read_c3d
from legfoot_ros.adapters.errors import (MissingFileError, MissingItemError, TrialFileError, TruncatedFileError,
                                         UnknownFormatError)
from legfoot_ros.adapters.readers import COP_MIN_VERTICAL_FORCE_N, detect_vertical_axis, plate_frame

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CHIBA = ["walkNorm_NP1023a03.c3d", "walkNorm_NP1023a04.c3d", "walkNorm_NP1001a16.c3d"]
REHA = ["2014001_C1_01.c3d", "2014001_ST.c3d"]
G = 9.81

needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"shared gait data folder {DATA} is absent")


def _path(name: str) -> Path:
    return DATA / ("chiba_msfoot" if name in CHIBA else "rehazenter_2014001") / name


@pytest.fixture(scope="module")
def trials():
    if not DATA.is_dir():
        pytest.skip(f"shared gait data folder {DATA} is absent")
    return {name: read_c3d(_path(name)) for name in CHIBA + REHA}


def _stance(trial, plate_index: int, minimum_n: float = 50.0) -> np.ndarray:
    """Marker frames during which a plate carries more than ``minimum_n`` vertically."""
    pl = trial.plates[plate_index]
    loaded_t = pl.time_s[pl.force_n[:, 2] > minimum_n]
    frames = np.unique(np.clip(np.rint(loaded_t * trial.markers.rate_hz).astype(int), 0,
                               len(trial.markers.time_s) - 1))
    return frames


@needs_data
def test_every_shared_c3d_reads_into_a_consistent_z_up_trial(trials):
    """Every shared C3D reads: arrays have the documented shapes, plates keep their analog rate
    (1500 Hz, ten samples per 150 Hz frame, fifteen per 100 Hz frame) and start with the first
    marker frame, the files are already Z-up (no rotation), and the converted trial's vertical,
    found again from its plates or markers, is +z."""
    expected = {"walkNorm_NP1023a03.c3d": (150.0, 552, 4), "walkNorm_NP1023a04.c3d": (150.0, 520, 4),
                "walkNorm_NP1001a16.c3d": (150.0, 593, 4), "2014001_C1_01.c3d": (100.0, 387, 2),
                "2014001_ST.c3d": (100.0, 1, 0)}
    for name, (rate, frames, n_plates) in expected.items():
        t = trials[name]
        mk = t.markers
        assert mk.rate_hz == rate and mk.positions_m.shape == (frames, len(mk.labels), 3)
        np.testing.assert_allclose(mk.time_s, np.arange(frames) / rate)
        assert len(t.plates) == n_plates
        for pl in t.plates:
            assert pl.rate_hz == 1500.0
            n = len(pl.time_s)
            assert n == frames * 1500 / rate
            assert pl.time_s[0] == 0.0
            assert pl.force_n.shape == pl.cop_m.shape == pl.free_moment_nm.shape == (n, 3)
            assert pl.corners_m.shape == (4, 3)
        np.testing.assert_array_equal(t.lab_to_file, np.eye(3))
        assert detect_vertical_axis(t)[:2] == ("z", 1), name
        assert any("vertical axis" in note for note in t.notes)
        assert any("marker units mm" in note for note in t.notes)


@needs_data
def test_model_outputs_are_not_markers(trials):
    """Vicon stores Plug-in-Gait angles, forces, moments and powers as C3D points in other units;
    they are left out of the markers while the landmarks stay."""
    t = trials["walkNorm_NP1023a03.c3d"]
    assert "RHEE" in t.markers.labels and "RANKM" in t.markers.labels
    assert not any(label.endswith(("Angles", "Moment", "Power", "Force")) for label in t.markers.labels)
    assert any("model-output points" in note for note in t.notes)


@needs_data
def test_marker_heights_are_plausible_in_metres(trials):
    """Units are metres: knee markers ride 0.3-0.7 m above the floor (median over the trial,
    child and adults), and the foot markers of the right foot stay below 0.25 m while that foot
    stands on its plate (chiba: FP1 in NP1023a03; rehazenter: FP1)."""
    cases = {"walkNorm_NP1023a03.c3d": (("RKNE", "LKNE"), ("RHEE", "RTOE", "RDMT1", "RDMT5", "RANK"), 0),
             "walkNorm_NP1001a16.c3d": (("RKNE", "LKNE"), ("RHEE", "RTOE", "RDMT1", "RDMT5", "RANK"), 0),
             "2014001_C1_01.c3d": (("R_FLE", "L_FLE"), ("R_FCC", "R_FM1", "R_FM5", "R_FAL"), 0)}
    for name, (knees, feet, plate) in cases.items():
        t = trials[name]
        for label in knees:
            assert 0.3 < np.nanmedian(t.markers.trajectory(label)[:, 2]) < 0.7, (name, label)
        stance = _stance(t, plate)
        assert len(stance) > 20, name
        for label in feet:
            z = t.markers.trajectory(label)[stance, 2]
            assert np.nanmax(z) < 0.25 and np.nanmin(z) > 0.0, (name, label)
    static = trials["2014001_ST.c3d"]
    for label in ("R_FLE", "L_FLE"):
        assert 0.3 < static.markers.trajectory(label)[0, 2] < 0.7


@needs_data
def test_cop_lies_inside_the_plate_while_loaded(trials):
    """While a plate carries more than 50 N the centre of pressure lies within the plate's corners
    (in the plate's own axes, with 2 mm slack) and on its surface; below the reader's 10 N guard
    it is NaN and the free moment is zero."""
    for name in CHIBA + REHA[:1]:
        for pl in trials[name].plates:
            rot, centre = plate_frame(pl.corners_m)
            half = np.abs((pl.corners_m - centre) @ rot).max(axis=0)
            loaded = pl.force_n[:, 2] > 50.0
            local = (pl.cop_m[loaded] - centre) @ rot
            assert np.all(np.abs(local[:, 0]) <= half[0] + 0.002), (name, pl.name)
            assert np.all(np.abs(local[:, 1]) <= half[1] + 0.002), (name, pl.name)
            np.testing.assert_allclose(local[:, 2], 0.0, atol=1e-9)
            guard = pl.force_n[:, 2] < COP_MIN_VERTICAL_FORCE_N
            assert np.all(np.isnan(pl.cop_m[guard])) and np.all(pl.free_moment_nm[guard] == 0.0)
            assert np.all(np.isfinite(pl.cop_m[~guard]))


@needs_data
def test_vertical_grf_peaks_near_body_weight(trials):
    """The ground pushes the foot up: during stance the vertical force is positive and peaks at
    0.9-1.5 body weight (file's Bodymass) in normal walking (chiba adults and child), ~1.0 BW in
    the very slow rehazenter trial; the plate nobody steps on (FP2 in chiba) stays near zero."""
    for name in CHIBA:
        t = trials[name]
        weight = t.subject["mass_kg"] * G
        for pl in t.plates:
            peak = pl.force_n[:, 2].max()
            if pl.name == "FP2":
                assert peak < 0.02 * weight
                continue
            assert 0.9 < peak / weight < 1.5, (name, pl.name, peak / weight)
            assert pl.force_n[:, 2].min() > -0.02 * weight
    t = trials["2014001_C1_01.c3d"]
    weight = t.subject["mass_kg"] * G
    for pl in t.plates:
        assert 0.95 < pl.force_n[:, 2].max() / weight < 1.1, pl.name


@needs_data
def test_force_cop_and_free_moment_agree_with_ezc3d_platform_module(trials):
    """Our computation from CHANNEL/ORIGIN/CORNERS and the analog channels agrees with ezc3d's own
    force-platform extraction (an independent implementation) to 1e-6 relative: force (relative
    to the plate's peak), COP (relative to the plate's size) and free moment (relative to its
    peak), wherever both define them (loaded samples)."""
    import ezc3d

    for name in CHIBA + REHA[:1]:
        t = trials[name]
        c = ezc3d.c3d(str(_path(name)), extract_forceplat_data=True)
        assert len(c["data"]["platform"]) == len(t.plates)
        r = t.lab_to_file
        for pl, ez in zip(t.plates, c["data"]["platform"]):
            assert ez["unit_force"] == "N" and ez["unit_position"] == "mm" and ez["unit_moment"] == "Nmm"
            force = ez["force"].T @ r
            scale = max(np.abs(force).max(), 1e-12)
            assert np.abs(pl.force_n - force).max() <= 1e-6 * scale, (name, pl.name)
            loaded = np.isfinite(pl.cop_m[:, 0])
            if not loaded.any():
                continue
            cop = ez["center_of_pressure"].T[loaded] @ r * 1e-3
            size = np.ptp(pl.corners_m, axis=0).max()
            assert np.abs(pl.cop_m[loaded] - cop).max() <= 1e-6 * size, (name, pl.name)
            tz = ez["Tz"].T[loaded] @ r * 1e-3
            assert np.abs(pl.free_moment_nm[loaded] - tz).max() <= 1e-6 * np.abs(tz).max(), (name, pl.name)


@needs_data
def test_analog_channels_are_calibrated_as_the_c3d_standard_says():
    """The channels the plate computation uses are (raw - ANALOG:OFFSET) * ANALOG:SCALE *
    ANALOG:GEN_SCALE: checked against raw float words read straight from the rehazenter file
    (Qualisys, SCALE far from 1), independently of ezc3d."""
    import ezc3d

    path = _path("2014001_C1_01.c3d")
    c = ezc3d.c3d(str(path))
    raw = path.read_bytes()
    words = struct.unpack("<12H", raw[:24])
    n_points, analog_per_frame, data_start = words[1], words[2], words[8]
    n_channels = c["parameters"]["ANALOG"]["USED"]["value"][0]
    per_frame = analog_per_frame // n_channels
    scale = np.asarray(c["parameters"]["ANALOG"]["SCALE"]["value"], dtype=float)
    offset = np.asarray(c["parameters"]["ANALOG"]["OFFSET"]["value"], dtype=float)
    gen = float(c["parameters"]["ANALOG"]["GEN_SCALE"]["value"][0])
    assert np.any(np.abs(scale) != 1.0)
    frame_bytes = (n_points * 4 + analog_per_frame) * 4
    analogs = c["data"]["analogs"][0]
    for frame in (0, 150, 386):
        start = (data_start - 1) * 512 + frame * frame_bytes + n_points * 16
        block = np.frombuffer(raw, dtype="<f4", count=analog_per_frame, offset=start).reshape(per_frame, n_channels)
        expected = (block.astype(float) - offset) * scale * gen
        got = analogs[:, frame * per_frame:(frame + 1) * per_frame].T
        np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-9)


@needs_data
def test_subject_data_from_processing_or_subject_group(trials):
    """Body mass and height come from PROCESSING (Vicon: Height in mm -> m) or the SUBJECT group
    (Qualisys rehazenter: weight kg, height m); foot lengths when the file has them."""
    t = trials["walkNorm_NP1023a03.c3d"].subject
    assert t["mass_kg"] == pytest.approx(57.0) and t["height_m"] == pytest.approx(1.555)
    assert 0.1 < t["foot_length_m"] < 0.35
    t = trials["walkNorm_NP1001a16.c3d"].subject
    assert t["mass_kg"] == pytest.approx(28.3, abs=1e-4) and t["height_m"] == pytest.approx(1.28)
    t = trials["2014001_C1_01.c3d"].subject
    assert t["mass_kg"] == pytest.approx(67.0) and t["height_m"] == pytest.approx(1.655, abs=1e-6)
    override = read_c3d(_path("2014001_ST.c3d"), subject={"mass_kg": 70.0})
    assert override.subject == {"mass_kg": 70.0}


@needs_data
def test_events_are_relative_to_the_first_frame(trials):
    """EVENT times are capture times; relative to the file's first frame (frame 23 in NP1001a16)
    the force-plate-measured foot strike (mFS, right) falls within 30 ms of FP1's loading onset
    and every event lies within the trial."""
    for name in CHIBA:
        t = trials[name]
        duration = t.markers.time_s[-1]
        assert t.events and all(0.0 <= e.time_s <= duration for e in t.events)
        assert [e.time_s for e in t.events] == sorted(e.time_s for e in t.events)
        mfs = next(e for e in t.events if e.label == "mFS")
        assert mfs.context == "Right"
        plate = {"walkNorm_NP1023a04.c3d": "FP4"}.get(name, "FP1")
        pl = next(p for p in t.plates if p.name == plate)
        onset = pl.time_s[np.argmax(pl.force_n[:, 2] > 20.0)]
        assert abs(mfs.time_s - onset) < 0.03, (name, mfs.time_s, onset)
    reha = trials["2014001_C1_01.c3d"].events
    assert [(e.label, e.context) for e in reha][:2] == [("Foot Strike1", "Left"), ("Foot Off", "Right")]


@needs_data
def test_vertical_axis_override_rotates_the_lab(tmp_path):
    """vertical_axis='y' treats file +y as up: the trial is rotated (p_lab = R^T p_file) and
    records R; 'z' gives the auto result; a nonsense value is refused by name."""
    path = _path("2014001_C1_01.c3d")
    auto = read_c3d(path)
    forced = read_c3d(path, vertical_axis="+y")
    np.testing.assert_allclose(forced.lab_to_file[:, 2], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(forced.markers.positions_m, auto.markers.positions_m @ forced.lab_to_file,
                               equal_nan=True)
    np.testing.assert_allclose(forced.plates[0].force_n[:, 2], auto.plates[0].force_n[:, 1], atol=1e-12)
    np.testing.assert_array_equal(read_c3d(path, vertical_axis="z").lab_to_file, np.eye(3))
    with pytest.raises(TrialFileError, match="vertical_axis"):
        read_c3d(path, vertical_axis="up")


@needs_data
@pytest.mark.parametrize("fraction", [0.5, 0.9, 0.999, 0.002, 0.0001])
def test_truncated_c3d_raises_truncated_file_error(tmp_path, fraction):
    """A copy cut to a fraction of its bytes (data, parameter section or header) is refused with a
    TruncatedFileError naming the file, before ezc3d can misread it (ezc3d itself reads a
    half file silently and crashes on a file cut inside its parameters)."""
    src = _path("walkNorm_NP1023a03.c3d").read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(src[:max(1, int(len(src) * fraction))])
    with pytest.raises(TruncatedFileError) as err:
        read_trial(cut)
    assert str(cut) in str(err.value)


@needs_data
@pytest.mark.filterwarnings("error")
def test_damaged_data_section_reads_or_raises_trial_file_error(tmp_path):
    """Random bytes written over the data section of a real C3D (marker and plate samples,
    including NaN/inf floats) leave a file that reads (garbage in, garbage out, no numpy warning)
    or raises a TrialFileError naming it; no other exception type escapes."""
    src = np.frombuffer(_path("2014001_C1_01.c3d").read_bytes(), dtype=np.uint8)
    data_start = (struct.unpack("<12H", src[:24].tobytes())[8] - 1) * 512
    rng = np.random.default_rng(3)
    path = tmp_path / "damaged.c3d"
    for k in range(8):
        damaged = src.copy()
        where = rng.integers(data_start, len(src), size=3000)
        damaged[where] = rng.integers(0, 256, size=3000).astype(np.uint8)
        if k % 2:
            damaged[data_start:data_start + 4096] = 255  # NaN floats
        path.write_bytes(damaged.tobytes())
        try:
            trial = read_c3d(path)
        except TrialFileError as exc:
            assert str(path) in str(exc)
        else:
            assert trial.markers.positions_m.shape == (387, 52, 3) and len(trial.plates) == 2


@needs_data
def test_missing_marker_and_bad_files_raise_trial_file_errors(tmp_path):
    """Asking for a marker the file lacks names the file and the marker; a file that is not a C3D,
    a missing file and a .c3d given force files all raise TrialFileError subclasses."""
    path = _path("walkNorm_NP1023a03.c3d")
    picked = read_c3d(path, markers=["RHEE", "RTOE"])
    assert picked.markers.labels == ["RHEE", "RTOE"] and picked.markers.positions_m.shape[1] == 2
    with pytest.raises(MissingItemError) as err:
        read_trial(path, markers=["RHEE", "R_NOPE"])
    assert "R_NOPE" in str(err.value) and str(path) in str(err.value)
    garbage = tmp_path / "garbage.c3d"
    garbage.write_bytes(b"not a c3d file at all " * 40)
    with pytest.raises(UnknownFormatError, match="garbage.c3d"):
        read_trial(garbage)
    with pytest.raises(MissingFileError, match="nowhere.c3d") as err:
        read_trial(tmp_path / "nowhere.c3d")
    assert isinstance(err.value, FileNotFoundError)
    with pytest.raises(TrialFileError, match="force_files"):
        read_trial(path, force_files=["x.tsv"])


# --------------------------------------------------------------------------------------------
# Synthetic plates with a known load
# --------------------------------------------------------------------------------------------

CENTRE = np.array([0.8, 0.3, 0.0])  # lab, m
HALF = np.array([0.25, 0.20])       # plate half length (x), half width (y), m
R_PLATE = np.diag([1.0, -1.0, -1.0])  # plate axes in the lab: x = lab x, y = -lab y, z down


def _known_load(n: int):
    """Ground-on-foot force, COP and free moment (lab, SI) varying over n samples."""
    s = np.linspace(0.0, 1.0, n)
    force = np.column_stack([40 * np.sin(3 * s), -25 + 50 * s, 300 + 500 * np.sin(np.pi * s) ** 2])
    cop = CENTRE + np.column_stack([-0.15 + 0.3 * s, 0.05 * np.cos(2 * s), np.zeros(n)])
    free = np.column_stack([np.zeros(n), np.zeros(n), 4.0 * np.sin(5 * s)])
    return force, cop, free


def _plate_channels(ptype: int, force, cop, free, origin_mm, cal=None):
    """Channels a plate of this type would record for the foot's load (plate axes, N, N·mm)."""
    f_p = -force @ R_PLATE            # action on the plate, plate axes (R symmetric)
    r_p = (cop - CENTRE) @ R_PLATE
    t_p = -free @ R_PLATE
    m_c = np.cross(r_p, f_p) + t_p  # about the surface centre, N·m
    origin = np.asarray(origin_mm, dtype=float) * 1e-3
    if ptype in (2, 4):
        org = -origin if origin[2] > 0 else origin
        m_o = m_c + np.cross(org, f_p)  # M_O = M_C + (C - O) x F
        ch = np.column_stack([f_p, m_o * 1e3]).T
        return np.linalg.solve(cal, ch) if ptype == 4 else ch
    a, b, az0 = origin
    az0 = -abs(az0)
    m_o = m_c - np.cross(f_p, np.array([0.0, 0.0, az0]))
    fx, fy, fz = f_p.T
    mx, my, mz = m_o.T
    d1 = mz / (2 * b)
    lhs = np.array([[1, 1, 1, 1], [1, 1, -1, -1], [-1, 1, 1, -1], [1, -1, 1, -1]], dtype=float)
    fz4 = np.linalg.solve(lhs, np.vstack([fz, mx / b, my / a, np.zeros_like(fz)]))
    return np.vstack([fx / 2 - d1, fx / 2 + d1, fy / 2, fy / 2, fz4])


def _int_parameter(c, group: str, name: str, values, shape) -> None:
    """An INT parameter (ezc3d's add_parameter stores Python ints as floats, which its
    platform module refuses for USED/TYPE/CHANNEL)."""
    import ezc3d

    swig = ezc3d.ezc3d
    param = swig.Parameter(name, "")
    param.set(swig.VecInt([int(v) for v in np.asarray(values).ravel(order="F")]), list(shape))
    c._storage["parameters"].add_parameter(group, param)


def _write_synthetic(path: Path, ptype: int, origin_mm, cal=None, n_frames: int = 20, per_frame: int = 10):
    import ezc3d

    n = n_frames * per_frame
    force, cop, free = _known_load(n)
    channels = _plate_channels(ptype, force, cop, free, origin_mm, cal)
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("HEAD", "KNEE", "HEEL")
    pts = np.ones((4, 3, n_frames))
    pts[:3, :, :] = np.array([[800.0, 300.0, 1700.0], [800.0, 300.0, 500.0], [750.0, 300.0, 60.0]]).T[:, :, None]
    c["data"]["points"] = pts
    c.add_parameter("POINT", "UNITS", ["mm"])
    c["parameters"]["ANALOG"]["RATE"]["value"] = [100.0 * per_frame]
    k = channels.shape[0]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(f"ch{i + 1}" for i in range(k))
    units = {2: ["N"] * 3 + ["Nmm"] * 3, 3: ["N"] * 8, 4: ["V"] * 6}[ptype]
    c["parameters"]["ANALOG"]["UNITS"]["value"] = tuple(units)
    c["data"]["analogs"] = channels[None, :, :]
    plate_corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float) * HALF
    corners_lab = CENTRE + np.column_stack([plate_corners, np.zeros(4)]) @ R_PLATE.T
    _int_parameter(c, "FORCE_PLATFORM", "USED", [1], (1,))
    _int_parameter(c, "FORCE_PLATFORM", "TYPE", [ptype], (1,))
    _int_parameter(c, "FORCE_PLATFORM", "CHANNEL", np.arange(1, k + 1), (k, 1))
    c.add_parameter("FORCE_PLATFORM", "CORNERS", (corners_lab.T * 1e3).reshape(3, 4, 1))
    c.add_parameter("FORCE_PLATFORM", "ORIGIN", np.asarray(origin_mm, dtype=float).reshape(3, 1))
    if cal is not None:
        c.add_parameter("FORCE_PLATFORM", "CAL_MATRIX", cal.reshape(6, 6, 1))
    c.write(str(path))
    return force, cop, free


@pytest.mark.parametrize("ptype, origin_mm", [(2, (1.5, -2.0, -40.0)), (2, (0.0, 0.0, 38.0)),
                                              (3, (120.0, 200.0, -45.0)), (4, (0.5, 1.0, -41.0))])
def test_synthetic_plate_types_recover_a_known_load(tmp_path, ptype, origin_mm):
    """A known load (ground-on-foot force, moving COP, free moment) turned into the channels a
    TYPE 2 (F, M about the transducer origin), TYPE 3 (Kistler 8 channels, sensor offsets a, b,
    az0) or TYPE 4 (6 channels through a full calibration matrix) plate would record, with the
    plate's z axis down and the ORIGIN below the surface (also written with the wrong, positive
    sign), comes back from the reader: force, COP and free moment to float32 precision, and, where
    ezc3d supports the same computation, ezc3d agrees."""
    import ezc3d

    rng = np.random.default_rng(ptype)
    cal = np.diag([500.0, 500.0, 1000.0, 300e3, 250e3, 150e3]) + rng.normal(0.0, 5.0, (6, 6)) if ptype == 4 else None
    path = tmp_path / f"type{ptype}.c3d"
    force, cop, free = _write_synthetic(path, ptype, origin_mm, cal)
    trial = read_c3d(path)
    assert detect_vertical_axis(trial)[:2] == ("z", 1)
    pl = trial.plates[0]
    np.testing.assert_allclose(pl.force_n, force, rtol=0, atol=1e-4 * np.abs(force).max())
    np.testing.assert_allclose(pl.cop_m, cop, rtol=0, atol=2e-6)
    np.testing.assert_allclose(pl.free_moment_nm, free, rtol=0, atol=1e-4 * 4.0 + 2e-6 * 800)
    np.testing.assert_allclose(pl.corners_m.mean(axis=0), CENTRE, atol=1e-9)
    if origin_mm[2] > 0:
        assert any("ORIGIN z was positive" in n for n in trial.notes)
    assert any("FP1" in n and "force of the foot on the plate (negated)" in n for n in trial.notes)
    ez = ezc3d.c3d(str(path), extract_forceplat_data=True)["data"]["platform"][0]
    np.testing.assert_allclose(-ez["force"].T, pl.force_n, rtol=0, atol=1e-6 * np.abs(force).max())
    np.testing.assert_allclose(ez["center_of_pressure"].T * 1e-3, pl.cop_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(-ez["Tz"].T * 1e-3, pl.free_moment_nm, rtol=0, atol=1e-6 * 4.0)
