"""Marker protocol, marker maps, calibration and marker-driven joint angles (thesis ch. V)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import rotation
from legfoot_ros.files.marker_maps import load_marker_map, shipped_marker_maps
from legfoot_ros.core import DOF_NAMES, LegFootModel
from legfoot_ros.core.calibration import CalibrationError, calibrate
from legfoot_ros.core.filters import zero_phase
from legfoot_ros.core.protocol import MarkerMapError, ProtocolMarkers, apply_marker_map
from legfoot_ros.core.trial import MarkerData
from support import DATA

CHIBA = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"


def _c3d_markers(path: Path) -> MarkerData:
    """Markers of a C3D file in m (a minimal reader for these tests; the adapters have the real one)."""
    ezc3d = pytest.importorskip("ezc3d")
    if not path.exists():
        pytest.skip(f"shared data not found: {path}")
    c = ezc3d.c3d(str(path))
    labels = list(c["parameters"]["POINT"]["LABELS"]["value"])
    pts = c["data"]["points"][:3].transpose(2, 1, 0) / 1000.0
    pts[np.all(pts == 0, axis=2)] = np.nan
    rate = float(c["parameters"]["POINT"]["RATE"]["value"][0])
    return MarkerData(labels, pts, rate, np.arange(pts.shape[0]) / rate)


@pytest.fixture(scope="module")
def chiba() -> MarkerData:
    return _c3d_markers(CHIBA)


def _filtered(pm: ProtocolMarkers) -> ProtocolMarkers:
    pm.positions = {k: zero_phase(v, pm.rate_hz, 6.0)[0] for k, v in pm.positions.items()}
    return pm


def test_shipped_maps_load_and_say_what_they_construct():
    """The three shipped maps load; chiba measures all eleven dynamic landmarks, rehazenter
    constructs the navicular and cuboid and has no toe markers, opensim builds the malleoli and
    knee markers from the static trial through the shank cluster."""
    assert {"chiba_msfoot", "rehazenter_2014001", "opensim_gait2354"} <= set(shipped_marker_maps())
    for name in ("chiba_msfoot", "rehazenter_2014001", "opensim_gait2354"):
        m = load_marker_map(name)
        assert set(m.sides) == {"right", "left"}
    chiba = load_marker_map("chiba_msfoot").side("right")
    assert all(chiba[m].kind == "label" for m in ("M1", "M2", "M3", "M4", "M5", "M6", "M7", "M8", "M9", "M12", "M13"))
    reha = load_marker_map("rehazenter_2014001").side("left")
    assert reha["M5"].kind == "combination" and "M1" not in reha and "M2" not in reha
    osim = load_marker_map("opensim_gait2354").side("right")
    assert osim["M7"].kind == "static_cluster" and osim["M7"].static_label == "R.Ankle.Med"


@pytest.mark.parametrize("text, field", [
    ("name: x\nsides:\n  right:\n    M14: RHEE\n", "M14"),
    ("name: x\nsides:\n  middle:\n    M1: A\n", "middle"),
    ("name: x\nsides:\n  right:\n    M5: {combination: {A: 0.5, B: 0.6}}\n", "sum to 1"),
    ("name: x\nsides:\n  right:\n    M5: {combination: {A: .nan, B: 0.5}}\n", "weight of 'A'"),
    ("name: x\nsides:\n  right:\n    M5: {combination: {A: 0.5, B: .inf}}\n", "weight of 'B'"),
    ("name: x\nsides:\n  right:\n    M5: {combination: {A: -.inf, B: .inf}}\n", "weight of 'A'"),
    ("name: x\nsides:\n  right:\n    M5: {combination: {A: .nan}}\n", "weight of 'A'"),
    ("name: x\nsides:\n  right:\n    M7: {static_cluster: [A, B], static_label: C}\n", "static_cluster"),
    ("name: x\nsides: [1, 2\n", "YAML"),
    ("just text\n", "sides"),
])
def test_malformed_marker_maps_are_refused_by_name(tmp_path, text, field):
    """A malformed map file gives MarkerMapError naming the file and the offending field."""
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(MarkerMapError) as err:
        load_marker_map(path)
    assert "bad.yaml" in str(err.value) and field in str(err.value)


def test_unknown_map_and_missing_label_are_named(chiba):
    """An unknown map name lists the shipped maps; a label the trial lacks names the map, side,
    protocol marker and label."""
    with pytest.raises(MarkerMapError, match="shipped maps"):
        load_marker_map("no_such_lab")
    m = load_marker_map("rehazenter_2014001")  # R_FM1 etc. are not in a chiba trial
    with pytest.raises(MarkerMapError, match=r"rehazenter_2014001.*right M3.*'R_FM1'"):
        apply_marker_map(chiba, m, "right", source=str(CHIBA))


def test_a_mapped_label_that_appears_twice_is_refused_on_every_path(chiba):
    """A trial whose labels hold one mapped label twice (here the right heel's): the offline map
    (apply_marker_map) and the live one (FrameMarkerMap, the same label rule) both refuse, naming
    the label and its two columns; neither silently takes one. A duplicate label the map does not
    use is left alone."""
    from dataclasses import replace

    from legfoot_ros.core.protocol import FrameMarkerMap

    m = load_marker_map("chiba_msfoot")
    heel = m.sides["right"]["M9"].labels[0]
    i, j = chiba.labels.index(heel), len(chiba.labels) - 1
    labels = list(chiba.labels)
    labels[j] = heel
    twice = replace(chiba, labels=labels)
    expected = rf"right M9: label '{heel}' appears 2 times.*columns \[{i}, {j}\]"
    with pytest.raises(MarkerMapError, match=expected):
        apply_marker_map(twice, m, "right", source=str(CHIBA))
    with pytest.raises(MarkerMapError, match=expected):
        FrameMarkerMap(labels, m, "right")
    unused = list(chiba.labels)
    left = [lab for lab in (m.sides["left"][k].labels[0] for k in ("M9", "M2")) if lab in unused]
    assert len(left) == 2
    unused[unused.index(left[0])] = left[1]  # the left leg's labels: not used by the right side's map
    apply_marker_map(replace(chiba, labels=unused), m, "right", source=str(CHIBA))


def _rigid_markers(model: LegFootModel, pose: dict[str, np.ndarray], angles: np.ndarray, kp, kx, ky) -> dict:
    """Markers carried rigidly by the model's bodies from the reference pose: knee markers on
    leg_a, malleoli on leg_b, heel, navicular, cuboid and metatarsal heads on the rear-foot (a
    rigid foot: midtarsal and mid-foot angles zero), toe markers on the toes."""
    owner = {"M12": "leg_a", "M13": "leg_a", "M7": "leg_b", "M8": "leg_b", "M9": "rearfoot", "M5": "rearfoot",
             "M6": "rearfoot", "M3": "rearfoot", "M4": "rearfoot", "M1": "toes", "M2": "toes"}
    ref = model.reference_slots
    q = model.forward_kinematics(angles, kp, kx, ky).reshape(-1, 3)
    from legfoot_ros.core.model import BODY_STRUCTURE, SLOTS
    out = {}
    for m, body in owner.items():
        ri, rj, u, v = BODY_STRUCTURE[body]
        qs = {s: q[SLOTS.index(s)] for s in (ri, rj, u, v)}
        x = np.column_stack([qs[rj] - qs[ri], qs[u], qs[v]])
        xr = np.column_stack([ref[rj] - ref[ri], ref[u], ref[v]])
        origin = pose["M7"] * 0.5 + pose["M8"] * 0.5  # the model frame's origin (P8) in the pose
        out[m] = qs[ri] + x @ np.linalg.solve(xr, (pose[m] - origin) - ref[ri])
    return out


@pytest.mark.parametrize("side", ["right", "left"])
def test_marker_drivers_recover_imposed_joint_angles(chiba, side):
    """Markers moved rigidly with the model's bodies for known MTP, talocrural, talocalcaneal and
    leg-rotation angles and a known knee pose give back exactly those angles (1e-9 rad) and the
    knee pose: the marker-to-driver path inverts the model's forward kinematics."""
    pm = _filtered(apply_marker_map(chiba, load_marker_map("chiba_msfoot"), side))
    cal = calibrate(pm, mass_kg=57.0, height_m=1.555, static=False)
    model = LegFootModel(cal.anthropometry)
    k = int(cal.reference.split()[1])
    pose = {m: p[k] for m, p in pm.positions.items()}
    rng = np.random.default_rng(11)
    n = 6
    angles = np.zeros((n, 7))
    for name in ("mtp_flexion", "talocrural_flexion", "talocalcaneal_inversion", "leg_rotation"):
        angles[:, DOF_NAMES.index(name)] = rng.uniform(-0.4, 0.4, n)
    frames = {m: np.empty((n, 3)) for m in ("M1", "M2", "M3", "M4", "M5", "M6", "M7", "M8", "M9", "M12", "M13")}
    kps, kxs, kys = [], [], []
    for i in range(n):
        r = rotation(rng.normal(size=3), rng.uniform(-0.5, 0.5))
        kx, ky = r @ model.reference_slots["v7"], r @ model.reference_slots["v8"]
        kp = rng.normal(scale=0.2, size=3)
        for m, p in _rigid_markers(model, pose, angles[i], kp, kx, ky).items():
            frames[m][i] = p
        kps.append(kp), kxs.append(kx), kys.append(ky)
    # a frame a second: random poses lie further apart than a walking leg moves in 10 ms, which
    # the restart rule (core.jumps) would take for seams between streams
    synth = ProtocolMarkers(side, np.arange(n) * 1.0, 1.0, frames, {m: "measured" for m in frames})
    drv = _processor_drivers(cal, synth)
    assert np.allclose(drv.angles, angles, atol=1e-9)
    assert np.allclose(drv.knee_x, np.array(kxs), atol=1e-9)
    assert np.allclose(drv.knee_y, np.array(kys), atol=1e-9)


def _processor_drivers(cal, pm: ProtocolMarkers):
    """The model's drivers (angles from the model's reference pose, knee pose) of every frame, as
    the leg processor measures them from the markers (its compiled per-frame path; no filter)."""
    from types import SimpleNamespace

    from legfoot_ros.core.leg import LegProcessor
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS

    n = len(pm.time_s)
    own = np.full((n, 13, 3), np.nan)
    for i, m in enumerate(PROTOCOL_MARKERS):
        if m in pm.positions:
            own[:, i] = pm.positions[m]
    frames = LegProcessor(cal, rate_hz=pm.rate_hz, stage="none").run_trial(pm.time_s, own)
    out = {f: np.full((n, w), np.nan) for f, w in (("angles", 7), ("knee_point", 3), ("knee_x", 3), ("knee_y", 3))}
    for fr in frames:
        if fr.drivers is not None:
            for f in out:
                out[f][fr.frame] = getattr(fr.drivers, f)
    return SimpleNamespace(**out)


@pytest.mark.parametrize("side", ["right", "left"])
def test_model_driven_by_markers_follows_the_measured_foot(chiba, side):
    """On a real walking trial the model, driven by the angles and knee pose measured from the
    markers, puts its heel (P6) and MTP centre (P3) within a few millimetres of the measured
    ones (median < 5 mm, max < 20 mm), and the angles stay in physiological ranges."""
    pm = _filtered(apply_marker_map(chiba, load_marker_map("chiba_msfoot"), side))
    cal = calibrate(pm, mass_kg=57.0, height_m=1.555, static=False)
    model = LegFootModel(cal.anthropometry)
    drv = _processor_drivers(cal, pm)
    ok = np.all(np.isfinite(drv.angles), axis=1)
    errs = []
    for k in np.flatnonzero(ok)[::10]:
        q = model.forward_kinematics(drv.angles[k], drv.knee_point[k], drv.knee_x[k], drv.knee_y[k]).reshape(-1, 3)
        mtp = 0.5 * (pm.positions["M3"][k] + pm.positions["M4"][k])
        errs += [np.linalg.norm(q[5] - pm.positions["M9"][k]), np.linalg.norm(q[2] - mtp)]
    errs = np.array(errs)
    assert np.median(errs) < 0.005 and errs.max() < 0.02
    deg = np.degrees(drv.angles[ok])
    limits = {"mtp_flexion": (-40, 80), "midtarsal_flexion": (-25, 25), "midtarsal_abduction": (-20, 20),
              "midfoot_rotation": (-15, 15), "talocrural_flexion": (-40, 30), "talocalcaneal_inversion": (-20, 25),
              "leg_rotation": (-20, 20)}
    for k, name in enumerate(DOF_NAMES):
        lo, hi = limits[name]
        assert lo < deg[:, k].min() and deg[:, k].max() < hi, (name, deg[:, k].min(), deg[:, k].max())


def test_calibration_names_missing_markers(chiba):
    """Calibrating without the markers that define the segment frames names them."""
    pm = apply_marker_map(chiba, load_marker_map("chiba_msfoot"), "right")
    del pm.positions["M7"], pm.positions["M5"]
    with pytest.raises(CalibrationError, match=r"\['M5', 'M7'\]"):
        calibrate(pm, mass_kg=57.0, height_m=1.555, static=False)


def test_static_markers_m10_m11_define_the_talus_link(chiba):
    """With the static-only markers M10/M11 the talus link point P7 is their midpoint and the
    talocalcaneal axis v5 their direction (table 5.4), and the calibration says so instead of
    assuming the thesis's theoretical link."""
    pm = _filtered(apply_marker_map(chiba, load_marker_map("chiba_msfoot"), "right"))
    from legfoot_ros.core.calibration import quiet_frame
    k = quiet_frame(pm)
    ankle = 0.5 * (pm.positions["M7"][k] + pm.positions["M8"][k])
    axis = np.array([0.7, 0.3, 0.6]) / np.linalg.norm([0.7, 0.3, 0.6])
    centre = ankle + np.array([-0.045, 0.005, -0.04])
    static = ProtocolMarkers("right", np.zeros(1), 100.0,
                             {**{m: p[k][None] for m, p in pm.positions.items()},
                              "M10": (centre + 0.02 * axis)[None], "M11": (centre - 0.02 * axis)[None]},
                             dict(pm.provenance))
    cal = calibrate(static, mass_kg=57.0, height_m=1.555, static=True)
    assert np.allclose(cal.anthropometry.points["P7"], centre - ankle, atol=1e-12)
    assert np.allclose(cal.anthropometry.vectors["v5"], axis, atol=1e-12)
    assert any("M10" in m for m in cal.measured) and not any("talus" in a for a in cal.assumed)
    LegFootModel(cal.anthropometry)  # a consistent model
