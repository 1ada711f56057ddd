"""C3D reader: the shared real trials (Vicon chiba_msfoot, Qualisys rehazenter) and synthetic
files with a known load on TYPE 2, 3 and 4 plates.

The shared data are read from ../shared/data (never copied into the repository); the tests
skip only when that folder is absent.
"""
from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.files import read_trial
from legfoot_ros.files.c3d import AnalogCalibration, plate_analogs, read_c3d, stored_counts, unwrap_16bit
from legfoot_ros.files.errors import (ImplausibleUnitsError, MissingFileError, MissingItemError, TrialFileError,
                                         TruncatedFileError, UnknownFormatError)
from legfoot_ros.files.readers import COP_MIN_VERTICAL_FORCE_N, detect_vertical_axis, plate_frame
from support import DATA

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


def _wrapped_samples(c, plate_index: int) -> np.ndarray:
    """Samples of a plate (ezc3d reading) where one of its channels has a 16-bit wrap undone by
    the reader: there our plate and ezc3d's (which keeps the wrap) must differ."""
    analog = c["parameters"]["ANALOG"]
    scale = np.asarray(analog["SCALE"]["value"], dtype=float) * float(analog["GEN_SCALE"]["value"][0])
    offset = np.abs(np.asarray(analog["OFFSET"]["value"], dtype=float))
    channels = np.asarray(c["parameters"]["FORCE_PLATFORM"]["CHANNEL"]["value"])[:6, plate_index] - 1
    values = c["data"]["analogs"][0]
    changed = np.zeros(values.shape[1], dtype=bool)
    for ch in channels:
        info = unwrap_16bit(values[ch] / scale[ch] + offset[ch])
        if info["offset"] is not None:
            changed |= info["offset"] != 0
    return changed


@needs_data
def test_force_cop_and_free_moment_agree_with_ezc3d_platform_module(trials):
    """Our computation from CHANNEL/ORIGIN/CORNERS and the analog channels agrees with ezc3d's own
    force-platform extraction (an independent implementation) to 1e-6 relative: force (relative
    to the plate's peak), COP (relative to the plate's size) and free moment (relative to its
    peak), wherever both define them (loaded samples) and the reader has not undone a 16-bit wrap
    of a moment channel (NP1001a16: FP1, FP3, FP4, where ezc3d keeps the wrapped moments)."""
    import ezc3d

    for name in CHIBA + REHA[:1]:
        t = trials[name]
        c = ezc3d.c3d(str(_path(name)), extract_forceplat_data=True)
        assert len(c["data"]["platform"]) == len(t.plates)
        r = t.lab_to_file
        for k, (pl, ez) in enumerate(zip(t.plates, c["data"]["platform"])):
            assert ez["unit_force"] == "N" and ez["unit_position"] == "mm" and ez["unit_moment"] == "Nmm"
            force = ez["force"].T @ r
            scale = max(np.abs(force).max(), 1e-12)
            assert np.abs(pl.force_n - force).max() <= 1e-6 * scale, (name, pl.name)
            wrapped = _wrapped_samples(c, k)
            if name == "walkNorm_NP1001a16.c3d" and pl.name != "FP2":
                assert wrapped.sum() > 10, pl.name
            else:
                assert not wrapped.any(), (name, pl.name)
            loaded = np.isfinite(pl.cop_m[:, 0]) & ~wrapped
            if not loaded.any():
                continue
            cop = ez["center_of_pressure"].T[loaded] @ r * 1e-3
            size = np.ptp(pl.corners_m, axis=0).max()
            assert np.abs(pl.cop_m[loaded] - cop).max() <= 1e-6 * size, (name, pl.name)
            tz = ez["Tz"].T[loaded] @ r * 1e-3
            assert np.abs(pl.free_moment_nm[loaded] - tz).max() <= 1e-6 * np.abs(tz).max(), (name, pl.name)


@needs_data
def test_stored_numbers_behind_ezc3d_analogs_are_the_file_words():
    """The 16-bit unwrapping works on the stored numbers: recovered from ezc3d's scaled samples
    (:func:`stored_counts`), they are the float words of every analog channel of every shared
    C3D, read straight from the data section, bit for bit; the reader's markers are ezc3d's
    samples in m (NaN where ezc3d has NaN or the sample is exactly (0, 0, 0))."""
    import ezc3d

    for name in CHIBA + REHA:
        path = _path(name)
        c = ezc3d.c3d(str(path))
        raw = path.read_bytes()
        words = struct.unpack("<12H", raw[:24])
        n_points, analog_per_frame, data_start = words[1], words[2], words[8]
        values = c["data"]["analogs"][0]
        n_frames = c["data"]["points"].shape[2]
        block = np.frombuffer(raw, dtype="<f4", count=n_frames * (4 * n_points + analog_per_frame),
                              offset=(data_start - 1) * 512).reshape(n_frames, -1)[:, 4 * n_points:]
        if values.shape[0]:
            stored = block.reshape(-1, values.shape[0]).T
            cal = AnalogCalibration.from_params(c["parameters"], values.shape[0], True)
            np.testing.assert_array_equal(stored_counts(values, cal, np.arange(values.shape[0])), stored,
                                          err_msg=name)
        trial = read_c3d(path)
        point = c["parameters"]["POINT"]
        labels = point["LABELS"]["value"] + (point["LABELS2"]["value"] if "LABELS2" in point else [])
        mine = [k for k, lab in enumerate(trial.markers.labels) if labels.count(lab) == 1]
        expected = np.transpose(c["data"]["points"][:3, [labels.index(trial.markers.labels[k]) for k in mine]],
                                (2, 1, 0)) * 1e-3
        expected[np.all(expected == 0, axis=2)] = np.nan
        assert len(mine) > 40
        np.testing.assert_array_equal(trial.markers.positions_m[:, mine], expected, err_msg=name)


@needs_data
def test_wrapped_moments_of_np1001a16_are_unwrapped(trials):
    """In walkNorm_NP1001a16 the plate moments are 16-bit counts (float words holding integers
    within [-32768, 32767], ANALOG:SCALE 1 N·mm) that wrapped when |M| passed 32768 N·mm; unwrapped,
    the right foot's COP on FP1 (at the marker frames, force-weighted over each frame's samples)
    runs from the heel to the toes along the walking direction: never more than 5 mm back from
    its furthest point, never more than 3 cm between consecutive frames (it jumped ~20 cm back
    before), over more than 10 cm; a note names the file, plate, channel and samples."""
    t = trials["walkNorm_NP1001a16.c3d"]
    pl = t.plates[0]
    assert pl.name == "FP1"
    per = int(round(pl.rate_hz / t.markers.rate_hz))
    n_frames = len(t.markers.time_s)
    weights = np.ones(per + 1) if per % 2 == 0 else np.ones(per)
    if per % 2 == 0:
        weights[[0, -1]] = 0.5
    idx = np.arange(n_frames)[:, None] * per + np.arange(weights.size)[None, :] - weights.size // 2
    inside = (idx >= 0) & (idx < len(pl.time_s))
    idx = np.clip(idx, 0, len(pl.time_s) - 1)
    fz = pl.force_n[:, 2]
    loaded = np.isfinite(pl.cop_m[:, 0]) & (fz > 0)
    w = np.where(inside, weights, 0.0) * np.where(loaded, fz, 0.0)[idx]
    with np.errstate(invalid="ignore", divide="ignore"):
        cop = np.einsum("fk,fkj->fj", w, np.nan_to_num(pl.cop_m)[idx]) / w.sum(axis=1)[:, None]
    mean_fz = (np.where(inside, weights, 0.0) * fz[idx]).sum(axis=1) / np.where(inside, weights, 0.0).sum(axis=1)
    stance = np.flatnonzero(mean_fz > 50.0)
    assert len(stance) > 60 and np.all(np.diff(stance) == 1)
    heel = np.nanmean(t.markers.trajectory("RHEE")[stance], axis=0)
    toe = np.nanmean(t.markers.trajectory("RTOE")[stance], axis=0)
    ahead = (toe - heel)[:2] / np.linalg.norm((toe - heel)[:2])
    s = cop[stance, :2] @ ahead
    assert np.all(np.linalg.norm(np.diff(cop[stance], axis=0), axis=1) <= 0.03)
    assert np.all(np.maximum.accumulate(s) - s <= 0.005)
    assert s[-1] - s[0] > 0.10
    assert abs(s[0] - heel[:2] @ ahead) < 0.03 and s[-1] > toe[:2] @ ahead - 0.02
    notes = [n for n in t.notes if n.startswith("walkNorm_NP1001a16.c3d: FP1 channel") and "wrap-around undone" in n]
    assert {n.split("(")[1].split(")")[0] for n in notes} == {"Moment.Mx1", "Moment.My1"}
    for n in notes:
        count = int(re.search(r"(\d+) samples unwrapped", n).group(1))
        assert 0 < count < len(pl.time_s) // 10
        assert "65536 counts = 65536 Nmm" in n and "ANALOG:FORMAT SIGNED" in n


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


def _write_synthetic(path: Path, ptype: int, origin_mm, cal=None, n_frames: int = 20, per_frame: int = 10,
                     tamper=None, zero=None, point_units: str = "mm", units: list[str] | None = None,
                     leave_out: tuple[str, ...] = ()):
    """A one-plate C3D carrying the known load; ``tamper(channels)`` may alter the channels
    (channels x samples) before they are written; ``zero`` = FORCE_PLATFORM:ZERO (first, last);
    ``point_units``, ``units`` (ANALOG:UNITS) replace the right units; FORCE_PLATFORM parameters
    named in ``leave_out`` are not written (ezc3d writes its empty default instead)."""
    import ezc3d

    n = n_frames * per_frame
    force, cop, free = _known_load(n)
    channels = _plate_channels(ptype, force, cop, free, origin_mm, cal)
    if tamper is not None:
        channels = tamper(channels)
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("HEAD", "KNEE", "HEEL")
    pts = np.ones((4, 3, n_frames))
    pts[:3, :, :] = np.array([[800.0, 300.0, 1700.0], [800.0, 300.0, 500.0], [750.0, 300.0, 60.0]]).T[:, :, None]
    c["data"]["points"] = pts
    c.add_parameter("POINT", "UNITS", [point_units])
    c["parameters"]["ANALOG"]["RATE"]["value"] = [100.0 * per_frame]
    k = channels.shape[0]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(f"ch{i + 1}" for i in range(k))
    units = units or {2: ["N"] * 3 + ["Nmm"] * 3, 3: ["N"] * 8, 4: ["V"] * 6}[ptype]
    c["parameters"]["ANALOG"]["UNITS"]["value"] = tuple(units)
    c["data"]["analogs"] = channels[None, :, :]
    plate_corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float) * HALF
    corners_lab = CENTRE + np.column_stack([plate_corners, np.zeros(4)]) @ R_PLATE.T
    _int_parameter(c, "FORCE_PLATFORM", "USED", [1], (1,))
    _int_parameter(c, "FORCE_PLATFORM", "TYPE", [ptype], (1,))
    _int_parameter(c, "FORCE_PLATFORM", "CHANNEL", np.arange(1, k + 1), (k, 1))
    if "CORNERS" not in leave_out:
        c.add_parameter("FORCE_PLATFORM", "CORNERS", (corners_lab.T * 1e3).reshape(3, 4, 1))
    if "ORIGIN" not in leave_out:
        c.add_parameter("FORCE_PLATFORM", "ORIGIN", np.asarray(origin_mm, dtype=float).reshape(3, 1))
    if cal is not None and "CAL_MATRIX" not in leave_out:
        c.add_parameter("FORCE_PLATFORM", "CAL_MATRIX", cal.reshape(6, 6, 1))
    if zero is not None:
        _int_parameter(c, "FORCE_PLATFORM", "ZERO", zero, (2,))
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


def _wrap16(counts: np.ndarray) -> np.ndarray:
    """What a signed 16-bit word keeps of integer counts: (counts + 32768) mod 65536 - 32768."""
    return np.mod(counts + 32768.0, 65536.0) - 32768.0


def test_a_wrapped_smooth_moment_comes_back_exactly():
    """A smooth moment signal (integer counts, up to ~2.7 times the 16-bit range, unloaded ~0 at
    both ends), wrapped as a 16-bit word would store it, is unwrapped exactly, every wrap found;
    unsigned words (FORMAT UNSIGNED, 0..65535) too; a channel whose numbers go beyond the 16-bit
    range is left alone."""
    t = np.linspace(0.0, 1.0, 3000)
    stance = np.clip((t - 0.2) / 0.6, 0.0, 1.0)
    true = np.round(90000.0 * np.sin(np.pi * stance) * np.cos(2.5 * np.pi * stance) + 40.0 * np.sin(40 * t))
    wrapped = _wrap16(true)
    assert np.abs(wrapped).max() <= 32768 and np.abs(np.diff(wrapped)).max() > 60000
    info = unwrap_16bit(wrapped)
    np.testing.assert_array_equal(wrapped + info["offset"], true)
    assert info["wraps"] == np.count_nonzero(np.diff(np.floor((true + 32768) / 65536)))
    assert info["unwrapped"] == np.count_nonzero(wrapped != true) and info["ambiguous"] is None
    unsigned = np.mod(true + 30000.0, 65536.0)
    back = unsigned + unwrap_16bit(unsigned, unsigned=True)["offset"]
    np.testing.assert_array_equal(back, true + 30000.0)
    assert unwrap_16bit(true)["offset"] is None  # beyond the 16-bit range: not a wrapped word


def test_a_jump_that_is_not_a_clean_wrap_is_left_and_flagged():
    """A jump of 40000 counts (more than half the range, but 25536 from a wrap: neither a clean
    wrap nor an ordinary step) is not unwrapped; the samples whose value depends on it are
    flagged (the reader sets their COP NaN)."""
    x = np.round(2000.0 * np.sin(np.linspace(0.0, 6.0, 1000))) - 20000.0
    x[400:450] += 40000.0  # -20000 -> +20000 and back
    info = unwrap_16bit(x)
    assert info["wraps"] == 0 and info["jumps"] == 2 and not np.any(info["offset"])
    np.testing.assert_array_equal(np.flatnonzero(info["ambiguous"]), np.arange(400, 450))


def test_reader_unwraps_a_synthetic_plate_and_flags_an_ambiguous_jump(tmp_path):
    """A TYPE 2 plate whose moment channels (integer N·mm) are stored wrapped at the 16-bit range
    reads exactly as the same plate stored unwrapped (force, COP, free moment), with a note per
    wrapped channel naming the file, plate, channel and samples; a jump that is not a clean wrap
    leaves the COP NaN on the samples it affects, and a note says so."""
    origin = (1.5, -2.0, -40.0)
    plain = tmp_path / "plain.c3d"
    _write_synthetic(plain, 2, origin, tamper=np.round)
    wrapped = tmp_path / "wrapped.c3d"
    _write_synthetic(wrapped, 2, origin, tamper=lambda ch: np.vstack([np.round(ch[:3]), _wrap16(np.round(ch[3:]))]))
    a, b = read_c3d(plain), read_c3d(wrapped)
    assert not any("wrap" in n for n in a.notes)
    for key in ("force_n", "cop_m", "free_moment_nm"):
        np.testing.assert_array_equal(getattr(b.plates[0], key), getattr(a.plates[0], key), err_msg=key)
    notes = [n for n in b.notes if "wrap-around undone" in n]
    assert notes and all(n.startswith("wrapped.c3d: FP1 channel ") for n in notes)
    assert any("(ch5)" in n for n in notes)  # My: +-45000 N·mm, wraps twice
    np.testing.assert_allclose(b.plates[0].cop_m, _known_load(200)[1], atol=2e-3)  # N·mm rounding

    def jump(ch):
        ch = np.round(ch)
        ch[3, 80:120] = np.clip(ch[3, 80:120] + 40000.0, -32768, 32767)  # Mx: -28000..6600 N·mm
        return ch
    odd = tmp_path / "jump.c3d"
    _write_synthetic(odd, 2, origin, tamper=jump)
    c = read_c3d(odd)
    cop = c.plates[0].cop_m
    assert np.all(np.isnan(cop[80:120])) and np.all(np.isfinite(cop[:80])) and np.all(np.isfinite(cop[120:]))
    assert any("jump.c3d: FP1 channel 4 (ch4)" in n and "COP set NaN on 40 samples" in n for n in c.notes)


def _unloaded_with_offset(offset):
    """A tamper: the plate unloaded (channels 0) over the first 3 frames (30 samples), then a
    constant offset per channel on every sample (a plate not zeroed before the trial)."""
    def tamper(channels):
        channels = channels.copy()
        channels[:, :30] = 0.0
        return channels + np.asarray(offset, dtype=float)[:, None]
    return tamper


@pytest.mark.parametrize("ptype, offset", [(2, [12.0, -8.0, 25.0, 1500.0, -900.0, 300.0]),
                                           (4, [0.02, -0.01, 0.05, 0.004, -0.003, 0.002])])
def test_force_platform_zero_removes_a_constant_offset(tmp_path, ptype, offset):
    """A plate whose channels carry a constant offset (TYPE 2 in N and N·mm; TYPE 4 in V, before
    its CAL_MATRIX) and FORCE_PLATFORM:ZERO = [1, 3] covering its unloaded frames reads as the
    same plate written without the offset (force, COP, free moment), with a note giving the
    baselines; with ZERO = [0, 0], or none, or a range past the file's frames or over frames
    where the plate is loaded (notes say so), the offset stays in the forces."""
    origin = (1.5, -2.0, -40.0)
    rng = np.random.default_rng(ptype)
    cal = np.diag([500.0, 500.0, 1000.0, 300e3, 250e3, 150e3]) + rng.normal(0.0, 5.0, (6, 6)) if ptype == 4 else None
    clean = tmp_path / "clean.c3d"
    _write_synthetic(clean, ptype, origin, cal, tamper=_unloaded_with_offset(np.zeros(6)))
    reference = read_c3d(clean).plates[0]
    assert np.all(reference.force_n[:30] == 0.0)
    zeroed = tmp_path / "zeroed.c3d"
    _write_synthetic(zeroed, ptype, origin, cal, tamper=_unloaded_with_offset(offset), zero=(1, 3))
    trial = read_c3d(zeroed)
    pl = trial.plates[0]
    peak = np.abs(reference.force_n).max()
    np.testing.assert_allclose(pl.force_n, reference.force_n, rtol=0, atol=1e-6 * peak)
    np.testing.assert_allclose(pl.cop_m, reference.cop_m, rtol=0, atol=1e-6)
    np.testing.assert_allclose(pl.free_moment_nm, reference.free_moment_nm, rtol=0, atol=1e-5)
    note = next(n for n in trial.notes if "FORCE_PLATFORM:ZERO" in n)
    assert note.startswith("FP1: FORCE_PLATFORM:ZERO (mean of frames 1-3, 30 samples): baseline removed per channel: ")
    assert f"{offset[2]:.4g} {'N' if ptype == 2 else 'V'}" in note
    for zero, name in (((0, 0), "zero_none.c3d"), (None, "no_zero.c3d"), ((15, 40), "zero_past.c3d"),
                       ((5, 8), "zero_loaded.c3d")):
        path = tmp_path / name
        _write_synthetic(path, ptype, origin, cal, tamper=_unloaded_with_offset(offset), zero=zero)
        kept = read_c3d(path)
        unloaded = np.abs(kept.plates[0].force_n[:30]).max(axis=0)
        assert unloaded.max() > 5.0 and np.ptp(kept.plates[0].force_n[:30], axis=0).max() < 1e-6, name
        assert any("beyond the file's 20 frames: not applied" in n for n in kept.notes) == (zero == (15, 40)), name
        assert any("FP1: FORCE_PLATFORM:ZERO (mean of frames 5-8, 40 samples): not applied, its vertical force is"
                   in n and "the plate is loaded in those frames" in n for n in kept.notes) == (zero == (5, 8)), name
        assert not any("baseline removed" in n for n in kept.notes), name


def test_missing_plate_parameters_and_wrong_units_are_named(tmp_path):
    """A plate without CORNERS or ORIGIN, a TYPE 4 plate without CAL_MATRIX, marker units or a
    plate channel unit the reader does not know: each raises a TrialFileError naming the file
    and the field, saying what was expected and what came."""
    origin = (1.5, -2.0, -40.0)
    cases = [("no_corners", dict(leave_out=("CORNERS",)), MissingItemError,
              "field FORCE_PLATFORM:CORNERS: expected 4 corners for each of 1 plates, got 0 values"),
             ("no_origin", dict(leave_out=("ORIGIN",)), MissingItemError,
              "field FORCE_PLATFORM:ORIGIN: expected 3 values for each of 1 plates, got 0 values"),
             ("no_cal", dict(ptype=4, leave_out=("CAL_MATRIX",)), MissingItemError,
              "plate 1 FORCE_PLATFORM:CAL_MATRIX: expected a 6x6 matrix (TYPE 4), got 0 values"),
             ("inches", dict(point_units="in"), TrialFileError, "field POINT:UNITS: expected mm, cm or m, got 'in'"),
             ("pounds", dict(units=["lbf"] * 3 + ["Nmm"] * 3), TrialFileError,
              "plate 1 (TYPE 2) channel 1 unit: expected a force (N, kN) or moment (N·mm, N·m) unit, got 'lbf'")]
    for name, kwargs, error, message in cases:
        path = tmp_path / f"{name}.c3d"
        ptype = kwargs.pop("ptype", 2)
        _write_synthetic(path, ptype, origin, np.eye(6) if ptype == 4 else None, **kwargs)
        with pytest.raises(error) as err:
            read_trial(path)
        assert str(err.value) == f"{path}: {message}", name


# --------------------------------------------------------------------------------------------
# Hand-built C3D files: integer storage, DEC and MIPS processors, malformed parameter sections
# --------------------------------------------------------------------------------------------

def _ieee_to_dec(data: bytes) -> bytes:
    """Little-endian IEEE float32 words as DEC (VAX F) floats: the 16-bit halves swapped and the
    exponent raised by 2 (1.0 is 80 40 00 00); zero stays zero."""
    b = np.frombuffer(data, dtype=np.uint8).reshape(-1, 4)
    out = np.zeros_like(b)
    nonzero = b.any(axis=1)
    out[nonzero] = np.column_stack([b[:, 2], b[:, 3] + 1, b[:, 0], b[:, 1]])[nonzero]
    return out.tobytes()


def _c3d_bytes(processor: int, as_float: bool, points: np.ndarray, analogs: np.ndarray, rate: float,
               point_scale: float, scale, offset, gen: float, fmt: str = "SIGNED",
               frames_param: int | None = None) -> bytes:
    """A minimal C3D: header, POINT and ANALOG groups, data. ``points`` (frames, points, 4) and
    ``analogs`` (frames * samples per frame, channels) are the stored words (residual word
    included); ``processor`` 84 (Intel), 85 (DEC: little-endian integers, DEC floats) or 86
    (MIPS, big-endian). ``scale``/``offset`` may be shorter than the channels (a malformed
    file); ``frames_param`` is POINT:FRAMES (default: the frames given)."""
    n_frames, n_points = points.shape[:2]
    n_channels = analogs.shape[1]
    per_frame = analogs.shape[0] // n_frames
    endian = ">" if processor == 86 else "<"
    i2 = endian + "h"

    def floats(*values) -> bytes:
        data = struct.pack(endian + f"{len(values)}f", *values)
        return _ieee_to_dec(data) if processor == 85 else data

    def record(gid: int, name: str, body: bytes) -> bytes:
        return struct.pack("bb", len(name), gid) + name.encode() + struct.pack(endian + "H", len(body) + 2) + body

    def param(name: str, kind: int, dims: list, data: bytes) -> bytes:
        return record(1 if name.startswith("P:") else 2, name[2:],
                      struct.pack("bB", kind, len(dims)) + bytes(dims) + data + b"\0")

    def chars(values: list[str], width: int) -> bytes:
        return "".join(v.ljust(width) for v in values).encode()

    labels = [f"M{i}" for i in range(n_points)]
    records = [record(-1, "POINT", b"\0"), record(-2, "ANALOG", b"\0"),
               param("P:USED", 2, [], struct.pack(i2, n_points)),
               param("P:SCALE", 4, [], floats(-abs(point_scale) if as_float else point_scale)),
               param("P:RATE", 4, [], floats(rate)),
               param("P:FRAMES", 2, [], struct.pack(i2, n_frames if frames_param is None else frames_param)),
               param("P:LABELS", -1, [4, n_points], chars(labels, 4)),
               param("P:UNITS", -1, [2], b"mm"),
               param("A:USED", 2, [], struct.pack(i2, n_channels)),
               param("A:RATE", 4, [], floats(rate * per_frame)),
               param("A:GEN_SCALE", 4, [], floats(gen)),
               param("A:SCALE", 4, [len(scale)], floats(*scale)),
               param("A:OFFSET", 2, [len(offset)], struct.pack(endian + f"{len(offset)}h", *offset)),
               param("A:LABELS", -1, [3, n_channels], chars([f"A{i}" for i in range(n_channels)], 3)),
               param("A:FORMAT", -1, [len(fmt)], fmt.encode())]
    records[-1] = records[-1][:2 + len("FORMAT")] + b"\0\0" + records[-1][4 + len("FORMAT"):]  # last: offset 0
    section = b"".join(records)
    n_blocks = (4 + len(section)) // 512 + 1
    params = (struct.pack("BBBB", 1, 0x50, n_blocks, processor) + section).ljust(512 * n_blocks, b"\0")
    data_start = 2 + n_blocks
    header = struct.pack(endian + "BBHHHHH", 2, 0x50, n_points, n_channels * per_frame, 1, n_frames, 0)
    header += floats(-abs(point_scale) if as_float else point_scale)
    header += struct.pack(endian + "HH", data_start, per_frame) + floats(rate)
    words = [np.concatenate([points[k].ravel(), analogs[k * per_frame:(k + 1) * per_frame].ravel()])
             for k in range(n_frames)]
    frames = np.concatenate(words).astype(endian + ("f" if as_float else "h")).tobytes()
    if as_float and processor == 85:
        frames = _ieee_to_dec(frames)
    return header.ljust(512, b"\0") + params + frames


def _hand_built_words(seed: int = 5):
    """Stored words of a 6-frame, 3-point, 4-channel trial (2 samples per frame): points with a
    residual word (one sample invalid, one exactly (0, 0, 0)), integer analog counts."""
    rng = np.random.default_rng(seed)
    n_frames, n_points, per_frame, n_channels = 6, 3, 2, 4
    points = rng.integers(-3000, 3000, size=(n_frames, n_points, 4)).astype(float)
    points[..., 3] = rng.integers(0, 100, size=(n_frames, n_points))
    points[2, 1, 3] = -1  # invalid
    points[3, 2, :3] = 0  # exactly (0, 0, 0)
    analogs = rng.integers(-30000, 30000, size=(n_frames * per_frame, n_channels)).astype(float)
    return points, analogs


def test_integer_dec_files_read_and_mips_files_are_refused(tmp_path):
    """Integer storage: markers are the words times POINT:SCALE, a negative residual word =
    invalid, (0, 0, 0) invalid; the analog words come back from ezc3d's scaled samples exactly
    ((word - |OFFSET|) * SCALE * GEN_SCALE, a negative OFFSET taken by magnitude), and as unsigned
    words when ANALOG:FORMAT is UNSIGNED. The same trial written for a DEC processor (integer and
    float storage) reads to the same values; a MIPS (big-endian) file, which ezc3d does not read,
    is refused by name."""
    import ezc3d

    points, analogs = _hand_built_words()
    scale, offset, gen = [0.5, 2.0, 1.0, -0.25], [10, -5, 0, 3], 1.5
    args = (points, analogs, 100.0, 0.1, scale, offset, gen)
    intel = tmp_path / "intel_int.c3d"
    intel.write_bytes(_c3d_bytes(84, False, *args))
    trial = read_c3d(intel, vertical_axis="+z")
    mk = trial.markers.positions_m
    assert mk.shape == (6, 3, 3) and trial.markers.rate_hz == 100.0
    assert np.isnan(mk[2, 1]).all() and np.isnan(mk[3, 2]).all() and np.isfinite(mk).sum() == 3 * (18 - 2)
    np.testing.assert_allclose(mk[0, 0], points[0, 0, :3] * 0.1e-3, rtol=1e-6)
    c = ezc3d.c3d(str(intel))
    cal = AnalogCalibration.from_params(c["parameters"], 4, False)
    np.testing.assert_array_equal(cal.offset, [10, 5, 0, 3])
    counts = stored_counts(c["data"]["analogs"][0], cal, range(4))
    np.testing.assert_array_equal(counts, analogs.T)
    scaled, _ = plate_analogs(c["data"]["analogs"][0], cal, range(4))
    np.testing.assert_allclose(scaled, (analogs - np.abs(offset)).T * np.array(scale)[:, None] * gen, rtol=1e-12)

    unsigned = tmp_path / "intel_unsigned.c3d"
    unsigned.write_bytes(_c3d_bytes(84, False, *args, fmt="UNSIGNED"))
    cu = ezc3d.c3d(str(unsigned))
    cal_u = AnalogCalibration.from_params(cu["parameters"], 4, False)
    assert cal_u.unsigned
    scaled_u, counts_u = plate_analogs(cu["data"]["analogs"][0], cal_u, range(4))
    words_u = np.mod(analogs, 65536.0).T
    np.testing.assert_array_equal(counts_u, words_u)
    np.testing.assert_allclose(scaled_u, (words_u - np.abs(offset)[:, None]) * np.array(scale)[:, None] * gen,
                               rtol=1e-12)

    for as_float in (False, True):
        dec = tmp_path / f"dec_{'float' if as_float else 'int'}.c3d"
        stored = points * np.array([0.1, 0.1, 0.1, 1.0]) if as_float else points
        dec.write_bytes(_c3d_bytes(85, as_float, stored, *args[1:]))
        d = ezc3d.c3d(str(dec))
        np.testing.assert_allclose(read_c3d(dec, vertical_axis="+z").markers.positions_m, mk, rtol=1e-6, atol=0)
        np.testing.assert_array_equal(d["data"]["analogs"][0], c["data"]["analogs"][0])
        assert any("processor type 85 (DEC)" in n for n in read_c3d(dec, vertical_axis="+z").notes)
    mips = tmp_path / "mips.c3d"
    mips.write_bytes(_c3d_bytes(86, True, *args))
    with pytest.raises(UnknownFormatError, match="mips.c3d: C3D parameter section processor type: expected 84 "
                                                 r"\(Intel\) or 85 \(DEC\).*got 86 \(MIPS\)"):
        read_trial(mips)


def test_analog_lists_shorter_than_the_channels_are_refused_by_name(tmp_path):
    """ANALOG:SCALE or OFFSET with fewer values than ANALOG:USED (ezc3d reads past such a list:
    garbage samples, or a crash for an empty one) is refused with a MissingItemError naming
    the file and the field, before ezc3d reads the file."""
    points, analogs = _hand_built_words()
    cases = {"short_scale": ([0.5, 2.0], [10, -5, 0, 3], "ANALOG:SCALE: expected 4 values (ANALOG:USED), got 2"),
             "short_offset": ([1.0] * 4, [10], "ANALOG:OFFSET: expected 4 values (ANALOG:USED), got 1"),
             "no_offset": ([1.0] * 4, [], "ANALOG:OFFSET: expected 4 values (ANALOG:USED), got 0")}
    for name, (scale, offset, message) in cases.items():
        path = tmp_path / f"{name}.c3d"
        path.write_bytes(_c3d_bytes(84, True, points, analogs, 100.0, 0.1, scale, offset, 1.0))
        with pytest.raises(MissingItemError) as err:
            read_trial(path)
        assert f"{path}: field {message}" in str(err.value)


def test_a_file_ending_before_its_point_frames_is_truncated(tmp_path):
    """POINT:FRAMES announcing more frames than the data section holds (the header's own frame
    range fits the file): ezc3d stops at the end of the file without a word; the reader raises a
    TruncatedFileError naming the file and both counts."""
    points, analogs = _hand_built_words()
    path = tmp_path / "short.c3d"
    path.write_bytes(_c3d_bytes(84, True, points, analogs, 100.0, 0.1, [1.0] * 4, [0] * 4, 1.0, frames_param=9))
    with pytest.raises(TruncatedFileError) as err:
        read_trial(path)
    assert f"{path}: C3D data section: expected 9 frames (POINT:FRAMES or the header), got 6 complete frames" \
        == str(err.value)


def test_malformed_parameter_records_are_refused_by_name(tmp_path):
    """Parameter records ezc3d would read past, loop over or crash on (it checks a record's end
    against its "offset to next" word only after reading it): more than 127 dimensions (ezc3d
    reads the count signed), an unknown type, a record that does not end where its offset
    says, are refused with a TrialFileError naming the file and the record."""
    points, analogs = _hand_built_words()
    good = _c3d_bytes(84, True, points, analogs, 100.0, 0.1, [1.0] * 4, [0] * 4, 1.0)
    pos = good.index(b"\x04\x02USED")  # ANALOG:USED: name length 4, group 2
    cases = {"dims": (pos + 9, 145, "expected 0 to 127 dimensions (at least 1 for CHAR), got 145"),
             "type": (pos + 8, 3, "expected type -1 (CHAR), 1 (BYTE), 2 (INT) or 4 (FLOAT), got 3"),
             "offset": (pos + 6, 9, f"expected a record ending at byte {pos + 6 + 9} (its offset to the next record), "
                                    f"got one ending at byte {pos + 6 + 7}")}
    for name, (where, value, message) in cases.items():
        damaged = bytearray(good)
        damaged[where] = value
        path = tmp_path / f"{name}.c3d"
        path.write_bytes(bytes(damaged))
        with pytest.raises(TrialFileError) as err:
            read_trial(path)
        assert str(err.value) == f"{path}: C3D parameter record 'USED' at byte {pos}: {message}", name


@needs_data
def test_damaged_parameter_sections_never_crash_the_process(tmp_path):
    """Random bytes written over the parameter section of a real C3D (40 damaged copies, one of
    them a dimension count that made ezc3d crash the interpreter) either read or raise a
    TrialFileError: run in a child process, which must exit normally."""
    script = f"""
import numpy as np, sys
from pathlib import Path
from legfoot_ros.files.c3d import read_c3d
from legfoot_ros.files.errors import TrialFileError
src = np.frombuffer(Path({str(_path("2014001_C1_01.c3d"))!r}).read_bytes(), dtype=np.uint8)
start = (int(src[0]) - 1) * 512
stop = start + 512 * int(src[start + 2])
path = Path({str(tmp_path / "damaged.c3d")!r})
outcomes = set()
for k in range(40):
    rng = np.random.default_rng(k)
    damaged = src.copy()
    where = rng.integers(start + 4, stop, size=int(rng.integers(1, 20)))
    damaged[where] = rng.integers(0, 256, size=where.size).astype(np.uint8)
    path.write_bytes(damaged.tobytes())
    try:
        read_c3d(path)
        outcomes.add("read")
    except TrialFileError as exc:
        assert str(path) in str(exc), exc
        outcomes.add("TrialFileError")
print(sorted(outcomes))
"""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                          cwd=Path(__file__).resolve().parents[1], stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    assert proc.stdout.strip() == "['TrialFileError', 'read']"


@needs_data
@pytest.mark.parametrize("units, looks", [("m", "mm"), ("cm", "mm")])
def test_a_point_unit_the_markers_contradict_is_refused_unless_overridden(tmp_path, units, looks):
    """A C3D whose POINT:UNITS says ``units`` over millimetre data is refused naming the file,
    the field, the stated unit and what the data look like; ``marker_units='mm'`` reads it as
    the original (markers and the plates, whose geometry is in POINT:UNITS too)."""
    import ezc3d

    src = _path("2014001_C1_01.c3d")
    c = ezc3d.c3d(str(src))
    c["parameters"]["POINT"]["UNITS"]["value"] = [units]
    path = tmp_path / "lying.c3d"
    c.write(str(path))
    with pytest.raises(ImplausibleUnitsError) as err:
        read_trial(path)
    message = str(err.value)
    assert message.startswith(f"{path}: field POINT:UNITS: expected marker coordinates plausible in {units} ")
    assert f"the data look like {looks} " in message and "\n" not in message
    given, original = read_trial(path, marker_units=looks), read_trial(src)
    np.testing.assert_allclose(given.markers.positions_m, original.markers.positions_m, equal_nan=True)
    for a, b in zip(given.plates, original.plates):
        np.testing.assert_allclose(a.cop_m, b.cop_m, equal_nan=True)


@pytest.mark.parametrize("units, what", [(["kN"] * 3 + ["Nmm"] * 3, "force unit looks 1000 times too large"),
                                         (["N"] * 3 + ["Nm"] * 3, "moment unit looks 1000 times too large")])
def test_plate_channel_units_the_loads_contradict_are_refused(tmp_path, units, what):
    """A TYPE 2 plate whose ANALOG:UNITS say kN over channels in N (a median loaded force of
    hundreds of kN), or N·m over moments in N·mm (the COP tens of metres off the plate), is
    refused naming the file, the field and the plate; the right units read (no error)."""
    _write_synthetic(tmp_path / "right.c3d", 2, (1.5, -2.0, -40.0))
    read_c3d(tmp_path / "right.c3d")
    path = tmp_path / "lying.c3d"
    _write_synthetic(path, 2, (1.5, -2.0, -40.0), units=units)
    with pytest.raises(ImplausibleUnitsError) as err:
        read_c3d(path)
    assert str(err.value).startswith(f"{path}: field ANALOG:UNITS (FP1 channels [1, 2, 3, 4, 5, 6]): ")
    assert what in str(err.value)


def _full_ezc3d(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(markers (frames, points, 3), analogs (channels, samples)) of ezc3d's own whole-file read."""
    import ezc3d

    c = ezc3d.c3d(str(path))
    return c["data"]["points"][:3].transpose(2, 1, 0), c["data"]["analogs"][0]


def test_the_data_section_reads_bit_for_bit_as_ezc3d_reads_it(tmp_path):
    """``read_data_section`` (numpy over the file's words; ezc3d reads only the header and
    parameters, from a copy of the first blocks) gives ezc3d's own whole-file read bit for bit:
    every shared C3D trial (float storage; invalid samples NaN on the same samples) and
    hand-built integer and DEC files, float and integer, signed and unsigned analog formats,
    two sets of scales and offsets."""
    from legfoot_ros.files.c3d import c3d_layout, read_data_section, read_ezc3d

    files = [_path(name) for name in CHIBA + REHA if _path(name).is_file()]
    for seed, (scale, offset, gen, point_scale) in enumerate([([0.5, 2.0, 1.0, -0.25], [10, -5, 0, 3], 1.5, 0.1),
                                                               ([0.0031, 1.7, 0.3, 3.3], [0, 0, 2, -7], 0.77, 0.037)]):
        points, analogs = _hand_built_words(5 + seed)
        for processor, as_float, fmt in ((84, False, "SIGNED"), (84, False, "UNSIGNED"), (84, True, "SIGNED"),
                                         (85, False, "SIGNED"), (85, True, "SIGNED")):
            stored = points * np.array([0.1, 0.1, 0.1, 1.0]) if as_float else points
            path = tmp_path / f"hand_{seed}_{processor}_{'float' if as_float else 'int'}_{fmt}.c3d"
            path.write_bytes(_c3d_bytes(processor, as_float, stored, analogs, 100.0, point_scale, scale, offset, gen,
                                        fmt=fmt))
            files.append(path)
    assert len(files) >= 10
    invalid = 0
    for path in files:
        layout = c3d_layout(path)
        c = read_ezc3d(path, layout)
        markers, samples = read_data_section(path, layout, c["header"], c["parameters"])
        ez_markers, ez_samples = _full_ezc3d(path)
        np.testing.assert_array_equal(markers, ez_markers, err_msg=path.name)
        if ez_samples.shape[0]:
            np.testing.assert_array_equal(samples, ez_samples, err_msg=path.name)
        invalid += int(np.isnan(markers).any())
    assert invalid >= 10  # the hand-built files' invalid sample, the chiba trials' occlusions


def test_a_c3d_read_where_no_temporary_copy_can_be_made_is_an_error_naming_the_file(tmp_path, monkeypatch):
    """ezc3d reads the header and parameters from a copy in a temporary folder: where none can be
    made (the temporary folder is not there) the read is a TrialFileError naming the trial and
    the cause, no traceback of an OSError."""
    from legfoot_ros.files.errors import TrialFileError

    path = tmp_path / "trial.c3d"
    path.write_bytes(_c3d_bytes(84, True, *(np.array([0.1, 0.1, 0.1, 1.0]) * w if i == 0 else w
                                          for i, w in enumerate(_hand_built_words())),
                                100.0, 0.1, [1.0] * 4, [0] * 4, 1.0))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "no_such_folder"))  # as TMPDIR, were it checked
    with pytest.raises(TrialFileError, match=r"trial\.c3d: C3D header and parameters: expected a temporary folder"):
        read_c3d(path, vertical_axis="+z")
