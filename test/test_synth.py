"""The bundled synthetic sample (``bags/``) and ``legfoot synth``, which makes it.

The sample is the model's own forward kinematics, so its truth is known: the imposed joint
angles (``synth.imposed_joint_angles``) and the model's inverse dynamics of the exact motion
(``synth.synthetic_truth``). ``legfoot process`` of the shipped files must recover them.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.cli import commands as cli
from legfoot_ros.files import synth
from legfoot_ros.core.conventions import DOF_NAMES

REPO = Path(__file__).resolve().parents[1]
BAGS = REPO / "bags"
WALK = BAGS / "synthetic_walk.tsv"
STATIC = BAGS / "synthetic_static.tsv"
RECORDING = BAGS / "synthetic_walk"
MARKERS = REPO / "config" / "markers" / "legfoot_synthetic.yaml"
SAMPLE_FILES = ("README.md", "synthetic_walk.tsv", "synthetic_walk_f_1.tsv", "synthetic_walk_f_2.tsv",
                "synthetic_static.tsv", "synthetic_walk/metadata.yaml", "synthetic_walk/synthetic_walk.mcap")
MASS, G = 87.0, 9.81
FRAMES = 331  # 3 cycles of 1.1 s at 100 Hz, both ends included


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _column(rows: list[dict[str, str]], name: str) -> np.ndarray:
    return np.array([float(r[name]) if r[name] else np.nan for r in rows])


@pytest.fixture(scope="module")
def processed(tmp_path_factory) -> dict:
    """``legfoot process`` of the shipped sample, right leg, calibrated on the static trial."""
    out = tmp_path_factory.mktemp("synthetic_process")
    rc = cli.main(["process", str(WALK), "--static", str(STATIC), "--markers", str(MARKERS), "--side", "right",
                   "--out", str(out), "--no-report", "--no-recording", "--no-rrd"])
    assert rc == 0
    rows = _rows(out / "results.csv")
    return {"rows": rows, "summary": json.loads((out / "summary.json").read_text()),
            "time": _column(rows, "time_s"), "valid": np.array([r["kinetics"] == "1" for r in rows])}


# ------------------------------------------------------------------------------ the files

def test_sample_regenerates_identically_from_the_command(tmp_path, legfoot):
    """`legfoot synth --out DIR` with its defaults writes exactly the shipped sample: the same
    files, the text files (QTM TSV, README, metadata.yaml) byte for byte, and a recording with
    the same topics, types, QoS and messages at the same stamps: marker clouds and strings
    byte-identical, the plate clouds' layout byte-identical and their values equal to 1e-9 (on
    one machine the whole MCAP file is byte-identical; another CPU's floating point may differ
    in the last bit)."""
    from rosbags.rosbag2 import Reader

    from legfoot_ros.recordings.recording import FORCEPLATES_TOPIC, PLATE_POINT_DTYPE, typestore

    out = tmp_path / "bags"
    run = legfoot("synth", "--out", out)
    assert run.code == 0 and "synthetic_walk.tsv" in run.out
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == sorted(SAMPLE_FILES)
    for name in SAMPLE_FILES:
        if not name.endswith(".mcap"):
            assert (out / name).read_bytes() == (BAGS / name).read_bytes(), f"{name} differs from bags/{name}"

    def content(path: Path) -> tuple[list, list]:
        with Reader(path) as r:
            conns = sorted((c.topic, c.msgtype, repr(c.ext.offered_qos_profiles)) for c in r.connections)
            msgs = [(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in r.messages()]
        return conns, msgs

    (conns_a, msgs_a), (conns_b, msgs_b) = content(out / "synthetic_walk"), content(RECORDING)
    assert conns_a == conns_b
    assert [m[:3] for m in msgs_a] == [m[:3] for m in msgs_b]
    store = typestore()
    for (topic, msgtype, _, raw_a), (_, _, _, raw_b) in zip(msgs_a, msgs_b):
        if raw_a == raw_b:
            continue
        assert topic == FORCEPLATES_TOPIC, topic
        a, b = store.deserialize_cdr(raw_a, msgtype), store.deserialize_cdr(raw_b, msgtype)
        assert (a.header, a.fields, a.width, a.point_step) == (b.header, b.fields, b.width, b.point_step)
        pa, pb = (np.frombuffer(m.data.tobytes(), dtype=PLATE_POINT_DTYPE) for m in (a, b))
        assert np.array_equal(pa["plate"], pb["plate"])
        for name in PLATE_POINT_DTYPE.names[:9]:
            assert np.allclose(pa[name], pb[name], rtol=0.0, atol=1e-9, equal_nan=True), (topic, name)


def test_sample_is_a_few_megabytes():
    """Everything in bags/ together stays under 5 MB (it is about 1.1 MB)."""
    total = sum(p.stat().st_size for p in BAGS.rglob("*") if p.is_file())
    assert total < 5_000_000, f"bags/ holds {total / 1e6:.2f} MB"
    for name in SAMPLE_FILES:
        assert (BAGS / name).is_file(), name


def test_recording_reads_back_with_rosbags():
    """The rosbag2 recording reads back with rosbags: one marker cloud per camera frame (331,
    22 labelled points each, the occluded samples NaN), the latched labels R_M*/L_M* (no
    static-only M10/M11), the subject JSON, and a plate cloud of both plates per 1000 Hz sample
    (no per-plate topics), the COP only while loaded; the clouds equal the QTM TSV's markers and
    the plates its force files."""
    from legfoot_ros.files.qtm_tsv import read_qtm_tsv
    from legfoot_ros.recordings.recording import (CLOUD_POINT_DTYPE, FORCEPLATES_TOPIC, MARKER_LABELS_TOPIC,
                                                MARKERS_TOPIC, read_recording, read_recording_plates,
                                                recording_summary)

    rec = read_recording(RECORDING)
    summary = recording_summary(RECORDING)
    assert summary["storage"] == "mcap" and summary["version"] == 9
    assert summary["topics"][MARKER_LABELS_TOPIC]["durability"] == "transient_local"
    labels = json.loads(rec[MARKER_LABELS_TOPIC][0][1].data)["labels"]
    expected = [f"{s}_M{i}" for s in "RL" for i in (1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 13)]
    assert labels == expected
    clouds = rec[MARKERS_TOPIC]
    assert len(clouds) == FRAMES
    assert clouds[0][0] == synth.START_NS and clouds[-1][0] == synth.START_NS + 3_300_000_000
    points = [np.frombuffer(m.data.tobytes(), dtype=CLOUD_POINT_DTYPE) for _, m in clouds]
    assert all(np.array_equal(p["label_index"], np.arange(22)) for p in points)
    xyz = np.stack([np.column_stack([p["x"], p["y"], p["z"]]).astype(float) for p in points])
    assert xyz.shape == (FRAMES, 22, 3) and clouds[0][1].width == 22
    tsv = read_qtm_tsv(WALK)
    assert tsv.markers.labels == labels
    assert np.array_equal(np.isnan(xyz), np.isnan(tsv.markers.positions_m))
    gaps = np.isnan(xyz[:, :, 0]).sum(axis=0)
    assert {labels[i]: int(n) for i, n in enumerate(gaps) if n} == {"R_M8": 6, "L_M9": 4}
    assert np.nanmax(np.abs(xyz - tsv.markers.positions_m)) < 1e-5
    subject = json.loads(rec[synth.SUBJECT_TOPIC][0][1].data)
    assert subject == {"mass_kg": 87.0, "height_m": 1.87, "foot_length_m": 0.27}
    assert sorted(t for t in rec if t.startswith("/legfoot/forceplate")) == [FORCEPLATES_TOPIC]
    assert len(rec[FORCEPLATES_TOPIC]) == 3301 and {m.width for _, m in rec[FORCEPLATES_TOPIC]} == {2}
    plates = read_recording_plates(RECORDING)
    assert [p.number for p in plates] == [1, 2]
    for plate, file_plate in zip(plates, tsv.plates):
        assert len(plate.stamps_ns) == 3301
        np.testing.assert_allclose((plate.stamps_ns - synth.START_NS) * 1e-9, file_plate.time_s, rtol=0, atol=1e-9)
        fz = plate.force_n[:, 2]
        assert 1.10 < fz.max() / (MASS * G) < 1.16
        assert np.array_equal(np.isfinite(plate.cop_m).all(axis=1), fz > 0)
        np.testing.assert_allclose(plate.force_n, file_plate.force_n, rtol=0, atol=0.01)   # TSV: 3 decimals


# ------------------------------------------------------------------------------ the motion

def test_synthetic_walk_keeps_the_foot_on_the_floor_and_rolls_heel_to_toe():
    """Both legs: no sole point ever goes below the floor, the sole touches it (within 2.5 mm)
    all through stance and clears it in mid-swing; each plate is loaded once, by its own foot
    (right on plate 1, left on plate 2), with the COP inside the plate, moving forward from
    under the heel marker to beyond the MTP markers."""
    trial = synth.synthetic_trial()
    legs = synth._legs(87.0, 1.87, 0.27, 1.3, synth.CYCLE_S)
    t = np.arange(0.0, 3.3, 0.002)
    for side, leg in legs.items():
        z = leg.sole_points(leg.configuration(t))[:, :, 2].min(axis=1)
        phase, _ = synth.gait_phase(t, side)
        assert z.min() > -1e-6, side
        assert z[phase < synth.STANCE_FRACTION].max() < 0.0025, side
        assert z[(phase > 0.75) & (phase < 0.9)].min() > 0.005, side
    for n, plate in enumerate(trial.plates, start=1):
        side = "right" if n == 1 else "left"
        loaded = plate.force_n[:, 2] > 0
        runs = np.flatnonzero(np.diff(loaded.astype(int)) == 1)
        assert len(runs) == 1, f"plate {n} is stepped on {len(runs)} times"
        cop = plate.cop_m[loaded]
        lo, hi = plate.corners_m.min(axis=0), plate.corners_m.max(axis=0)
        assert np.all((cop[:, :2] > lo[:2]) & (cop[:, :2] < hi[:2]))
        assert np.all(np.diff(cop[:, 0]) >= -1e-9)  # heel to toe
        k = plate.time_s[loaded]
        frames = np.round(k[[0, -1]] * 100).astype(int)
        mk = {m: trial.markers.trajectory(f"{side[0].upper()}_{m}") for m in ("M9", "M3", "M4")}
        assert abs(cop[0, 0] - mk["M9"][frames[0], 0]) < 0.03
        assert cop[-1, 0] > max(mk["M3"][frames[1], 0], mk["M4"][frames[1], 0])


def test_static_trial_calibrates_to_the_generating_model():
    """The static trial (reference pose, all 13 markers) calibrates (thesis table 5.4) to the
    model that made the sample, because the marker pairs straddle its joints along its axes:
    joint centres P3, P4, P7 within 1 mm, the knee centre on the leg's long axis (the tibial and
    fibular head markers sit 2 cm below the knee point P9), and the joint axes v1, v4, v5, v6
    within 0.5 deg."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.core.calibration import calibrate
    from legfoot_ros.core.protocol import apply_marker_map

    static = synth.synthetic_static()
    assert len(static.markers.labels) == 26 and "R_M10" in static.markers.labels
    pm = apply_marker_map(static.markers, load_marker_map(MARKERS), "right", static=static.markers)
    cal = calibrate(pm, mass_kg=87.0, height_m=1.87, static=True)
    true = synth._legs(87.0, 1.87, 0.27, 1.3, synth.CYCLE_S)["right"].model.anthropometry
    for p in ("P3", "P4", "P7"):
        assert np.linalg.norm(cal.anthropometry.points[p] - true.points[p]) < 0.001, p
    knee = cal.anthropometry.points["P9"]
    axis = true.points["P9"] / np.linalg.norm(true.points["P9"])  # P8 is the origin of both
    assert np.linalg.norm(knee - (knee @ axis) * axis) < 0.001
    assert abs(np.linalg.norm(true.points["P9"] - knee) - 0.02) < 0.001
    for v in ("v1", "v4", "v5", "v6"):
        cos = float(cal.anthropometry.vectors[v] @ true.vectors[v])
        assert math.degrees(math.acos(min(1.0, cos))) < 0.5, v
    assert abs(cal.anthropometry.subject.foot_length_m - 0.27) < 0.005


# ------------------------------------------------------------------------------ processing

def test_process_recovers_the_imposed_joint_angles(processed):
    """`legfoot process bags/synthetic_walk.tsv --static bags/synthetic_static.tsv --markers
    config/markers/legfoot_synthetic.yaml --side right` recovers the seven imposed joint angles
    in every frame with kinetics: after removing the reference-pose offset (the mean error,
    itself < 0.3 deg: the static trial stands in the reference pose) each stays within 2.5 deg
    (about 1 deg at most in practice; RMS < 0.6 deg)."""
    rows, t, valid = processed["rows"], processed["time"], processed["valid"]
    assert len(rows) == FRAMES and valid.sum() > 100
    truth = np.degrees(synth.imposed_joint_angles(t, "right"))
    for j, name in enumerate(DOF_NAMES):
        err = _column(rows, f"{name}_angle_deg")[valid] - truth[valid, j]
        offset = float(np.mean(err))
        assert abs(offset) < 0.3, (name, offset)
        assert np.max(np.abs(err - offset)) < 2.5, (name, np.max(np.abs(err - offset)))
        assert np.sqrt(np.mean((err - offset) ** 2)) < 0.6, name


def test_process_gives_the_grf_and_the_models_own_moments(processed):
    """The processed sample's vertical GRF peaks at ~1.13 body weight, its talocrural moment
    peaks positive (plantarflexion) at 1.0-2.0 N·m/kg, and over the plate stance every joint
    moment follows the model's own inverse dynamics of the exact motion (synthetic_truth):
    RMS differences under 2 % of the talocrural peak (~150 N·m); the strides are the sample's
    own (true) events, and among the detected ones compared with them the plate's heel strike is
    at 1.1 s and the kinematic ones within 50 ms of the true ones."""
    rows, t, valid = processed["rows"], processed["time"], processed["valid"]
    grf = np.nanmax(_column(rows, "grf_z_n")) / (MASS * G)
    assert 1.08 < grf < 1.18
    tc = _column(rows, "talocrural_flexion_moment_nm_per_kg")
    assert 1.0 < np.nanmax(tc) < 2.0 and abs(np.nanmin(tc)) < np.nanmax(tc)
    truth = synth.synthetic_truth(t, "right")
    loaded = np.array([ld is not None for ld in truth.loads])
    sel = valid & loaded
    assert sel.sum() > 50
    peak = np.abs(truth.result.joint_moments[sel, DOF_NAMES.index("talocrural_flexion")]).max()
    for j, name in enumerate(DOF_NAMES):
        got, want = _column(rows, f"{name}_moment_nm")[sel], truth.result.joint_moments[sel, j]
        rms = float(np.sqrt(np.mean((got - want) ** 2)))
        assert rms < 0.02 * peak, (name, rms, peak)
    # the sample's own (true) events make the strides; the detected ones are compared with them
    ic = [e for e in processed["summary"]["events"] if e["side"] == "right" and e["kind"] == "IC"]
    assert ic and all(e["source"] == "file" and abs(e["time_s"] - round(e["time_s"] / 1.1) * 1.1) < 1e-6 for e in ic)
    found = [c for c in processed["summary"]["event_comparison"]["events"]
             if c["side"] == "right" and c["kind"] == "IC" and c["detected_source"] is not None]
    plate_ic = [c for c in found if c["detected_source"] == "plate"]
    assert len(plate_ic) == 1 and abs(plate_ic[0]["detected_time_s"] - 1.1) < 0.005
    assert len(found) >= 2 and all(abs(c["difference_s"]) < 0.05 for c in found)  # kinematic ICs too


# ------------------------------------------------------------------------------ the command

def test_synth_options_and_errors(tmp_path, legfoot):
    """--cycles/--rate/--seed change the sample (a fourth cycle adds 110 frames; another seed
    other noise, same motion); bad values exit with status 2 and a message naming the flag."""
    out = tmp_path / "s"
    assert legfoot("synth", "--out", out, "--cycles", "4", "--rate", "50", "--seed", "7").code == 0
    from legfoot_ros.files.qtm_tsv import read_qtm_tsv
    trial = read_qtm_tsv(out / "synthetic_walk.tsv")
    assert len(trial.markers.time_s) == 4 * 55 + 1 and trial.markers.rate_hz == 50
    assert "legfoot synth --out bags --cycles 4 --rate 50 --seed 7" in (out / "README.md").read_text()
    a, b = synth.synthetic_trial(seed=1), synth.synthetic_trial(seed=2)
    d = np.nan_to_num(a.markers.positions_m - b.markers.positions_m)
    assert 0 < np.abs(d).max() < 0.003
    for flag, value in (("--cycles", "2"), ("--rate", "0"), ("--seed", "-1"), ("--cycles", "x")):
        run = legfoot("synth", "--out", out, flag, value)
        assert run.code == 2 and flag in run.err
