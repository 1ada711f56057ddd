"""``legfoot process`` on real walking trials of other labs (../shared/data), checked against
what physics and the gait literature say (MODEL-NOTES 'magnitudes'), not against snapshots."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.files.marker_maps import load_marker_map
from legfoot_ros.files.trials import read_trial
from legfoot_ros.core import DOF_NAMES
from legfoot_ros.core.pipeline import QUALITY_UNMEASURED_CONTACT, ProcessResult, process_trial
from support import DATA

CHIBA = DATA / "chiba_msfoot"
REHA = DATA / "rehazenter_2014001"
OSIM = DATA / "opensim_gait2354"
G = 9.81

pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason=f"shared data not found at {DATA}")

_CACHE: dict[tuple, ProcessResult] = {}


def run(path: Path, side: str, mmap: str, static: Path | None = None, **subject) -> ProcessResult:
    key = (str(path), side, mmap, str(static))
    if key not in _CACHE:
        trial = read_trial(path)
        st = read_trial(static) if static else None
        subj = {**trial.subject, **subject}
        _CACHE[key] = process_trial(trial, load_marker_map(mmap), side, mass_kg=subj["mass_kg"],
                                    height_m=subj["height_m"], static=st)
    return _CACHE[key]


CASES = [
    pytest.param(CHIBA / "walkNorm_NP1023a03.c3d", "right", "chiba_msfoot", None, {}, id="chiba03-right"),
    pytest.param(CHIBA / "walkNorm_NP1023a03.c3d", "left", "chiba_msfoot", None, {}, id="chiba03-left"),
    pytest.param(CHIBA / "walkNorm_NP1023a04.c3d", "right", "chiba_msfoot", None, {}, id="chiba04-right"),
    pytest.param(CHIBA / "walkNorm_NP1001a16.c3d", "right", "chiba_msfoot", None, {}, id="chiba16-child-right"),
    pytest.param(REHA / "2014001_C1_01.c3d", "right", "rehazenter_2014001", REHA / "2014001_ST.c3d", {}, id="reha-right"),
    pytest.param(OSIM / "subject01_walk1.trc", "right", "opensim_gait2354", OSIM / "subject01_static.trc",
                 {"mass_kg": 72.6, "height_m": 1.80}, id="opensim-right"),
]


def _stance(r: ProcessResult) -> np.ndarray:
    return r.valid & r.load.contact


@pytest.mark.parametrize("path, side, mmap, static, subject", CASES)
def test_ground_reaction_and_ankle_moment_magnitudes(path, side, mmap, static, subject):
    """Vertical GRF peaks at 1.0-1.5 body weight (0.9 for very slow walking); the peak
    talocrural plantarflexion moment (positive, Winter) is 1.0-1.9 N·m/kg (0.8 for the child
    and the very slow walker) and falls in late stance (after 40 % of the contact)."""
    r = run(path, side, mmap, static, **subject)
    mass = r.calibration.anthropometry.subject.mass_kg
    stance = _stance(r)
    assert stance.sum() > 20
    fz = r.load.force_n[stance, 2] / (mass * G)
    slow = "reha" in str(path) or "NP1001" in str(path)
    assert (0.9 if slow else 1.0) <= fz.max() <= 1.5
    tc = r.kinetics.joint_moments[:, DOF_NAMES.index("talocrural_flexion")] / mass
    peak = np.nanmax(np.where(stance, tc, np.nan))
    assert (0.8 if slow else 1.0) <= peak <= 1.9
    t_peak = r.time_s[np.flatnonzero(stance)[np.nanargmax(tc[stance])]]
    own = [e for e in r.events if e.side == side]
    ic = max((e.time_s for e in own if e.kind == "IC" and e.time_s <= t_peak), default=r.time_s[0])
    to = min((e.time_s for e in own if e.kind == "TO" and e.time_s >= t_peak), default=r.time_s[-1])
    assert (t_peak - ic) / (to - ic) >= 0.4  # late stance (the thesis: ~75 % of stance)


@pytest.mark.parametrize("path, side, mmap, static, subject", CASES)
def test_swing_moments_are_small_and_reactions_mirror_the_ground_force(path, side, mmap, static, subject):
    """In swing (kinetics, no contact) the joint moments are inertial only: |M| < 0.1 N·m/kg at
    every joint; in stance the talocrural reaction force (leg on talus) mirrors the GRF: their
    sum equals the foot's weight and inertial force, well under 0.1 body weight."""
    r = run(path, side, mmap, static, **subject)
    mass = r.calibration.anthropometry.subject.mass_kg
    swing = r.valid & ~r.load.contact & ~(r.quality & QUALITY_UNMEASURED_CONTACT).astype(bool)
    if swing.sum() > 5:
        assert np.nanmax(np.abs(r.kinetics.joint_moments[swing])) / mass < 0.1
    stance = _stance(r)
    total = r.kinetics.reaction_forces[stance, 3] + r.load.force_n[stance]
    assert np.max(np.linalg.norm(total, axis=1)) / (mass * G) < 0.1
    # and it really mirrors: opposite direction, same magnitude as the GRF at the GRF peak
    k = np.argmax(r.load.force_n[stance, 2])
    assert r.kinetics.reaction_forces[stance, 3][k, 2] < -0.8 * r.load.force_n[stance][k, 2]


@pytest.mark.parametrize("path, side, mmap, static, subject", CASES)
def test_angles_are_physiological(path, side, mmap, static, subject):
    """Joint angles stay within physiological ranges of walking (deg) and the measured ankle
    goes through a plantarflexion of at least 10 deg from its maximum dorsiflexion. Without a
    static trial the angles are zero where the segments' marker frames align, so they carry the
    subject's standing offsets (tibial torsion, the toe marker's height): then the excursion
    about the trial's median is what must stay within the ranges."""
    r = run(path, side, mmap, static, **subject)
    deg = np.degrees(r.drivers.angles[np.all(np.isfinite(r.drivers.angles), axis=1)])
    if static is None:
        deg = deg - np.median(deg, axis=0)
    limits = {"mtp_flexion": (-40, 80), "midtarsal_flexion": (-30, 30), "midtarsal_abduction": (-25, 25),
              "midfoot_rotation": (-20, 20), "talocrural_flexion": (-45, 35), "talocalcaneal_inversion": (-25, 25),
              "leg_rotation": (-25, 25)}
    for k, name in enumerate(DOF_NAMES):
        lo, hi = limits[name]
        assert lo < deg[:, k].min() and deg[:, k].max() < hi, (name, deg[:, k].min(), deg[:, k].max())
    tc = deg[:, DOF_NAMES.index("talocrural_flexion")]
    assert tc.max() - tc.min() > 10.0


def test_left_and_right_are_mirror_consistent():
    """The two legs of one trial (chiba NP1023a03: right on FP1, left on FP4/FP3) give the same
    anatomical picture: plantarflexion peaks within 25 % of each other, both GRF peaks 1.0-1.5
    BW, and the frontal-plane moments have the same sign on both sides (eversion moment, Winter
    +, dominant in stance) - a mirror error would flip them."""
    right = run(CHIBA / "walkNorm_NP1023a03.c3d", "right", "chiba_msfoot")
    left = run(CHIBA / "walkNorm_NP1023a03.c3d", "left", "chiba_msfoot")
    tc = DOF_NAMES.index("talocrural_flexion")
    stj = DOF_NAMES.index("talocalcaneal_inversion")
    peaks = []
    signs = []
    for r in (right, left):
        s = _stance(r)
        m = r.kinetics.joint_moments[s] / r.calibration.anthropometry.subject.mass_kg
        peaks.append(np.max(m[:, tc]))
        signs.append(np.sign(np.mean(m[:, stj])))
    assert abs(peaks[0] - peaks[1]) < 0.25 * max(peaks)
    assert signs[0] == signs[1]


def _pig_ankle_moment(path: Path, side: str) -> tuple[np.ndarray, np.ndarray]:
    """The lab's own Plug-in-Gait ankle moment (N·mm/kg, 3 components) from the C3D."""
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d(str(path))
    point = c["parameters"]["POINT"]
    labels = list(point["LABELS"]["value"]) + list(point.get("LABELS2", {}).get("value", []))
    name = ("R" if side == "right" else "L") + "AnkleMoment"
    if name not in labels:
        pytest.skip(f"{path.name} has no {name}")
    rate = float(c["parameters"]["POINT"]["RATE"]["value"][0])
    m = c["data"]["points"][:3, labels.index(name), :].T
    return np.arange(m.shape[0]) / rate, m


def test_ankle_moment_shape_matches_the_labs_plug_in_gait():
    """Our talocrural moment and the lab's single-segment Plug-in-Gait ankle moment (sagittal
    component) have the same shape over the force-plate stance: correlation > 0.9. Their peaks
    differ because PiG's foot is one segment about the ankle centre while ours is about the
    talocrural axis with the rear-foot, mid/fore-foot and toes; the ratio is reported in the
    issue notes (measured here within 0.6-1.5)."""
    path = CHIBA / "walkNorm_NP1023a03.c3d"
    r = run(path, "right", "chiba_msfoot")
    t, pig = _pig_ankle_moment(path, "right")
    stance = _stance(r)
    ours = r.kinetics.joint_moments[stance, DOF_NAMES.index("talocrural_flexion")] / r.calibration.anthropometry.subject.mass_kg
    comp = np.argmax(np.nanmax(np.abs(pig[stance]), axis=0))  # the sagittal component is the largest
    theirs = pig[stance, comp] / 1000.0
    if np.corrcoef(ours, theirs)[0, 1] < 0:
        theirs = -theirs
    corr = np.corrcoef(ours, theirs)[0, 1]
    assert corr > 0.9
    assert 0.6 < ours.max() / theirs.max() < 1.5


@pytest.mark.parametrize("side", ["right", "left"])
def test_joint_angles_agree_with_the_thesis_marker_angles(side):
    """The model's joint angles (rotations about the joint axes from the reference pose) and the
    thesis's own kinematic angles of table 5.3 (angles between table 5.2 marker vectors) are two
    independent definitions of the same motions: each pair correlates positively (> 0.9) over
    the trial on both legs, which checks the sign conventions against the thesis's."""
    from legfoot_ros.core.protocol import thesis_angles

    r = run(CHIBA / "walkNorm_NP1023a03.c3d", side, "chiba_msfoot")
    th = thesis_angles(r.markers)
    for k, name in enumerate(DOF_NAMES):
        a = th["table_5_3." + name]
        ok = np.isfinite(a) & np.isfinite(r.drivers.angles[:, k])
        assert np.corrcoef(a[ok], r.drivers.angles[ok, k])[0, 1] > 0.9, name


def test_a_short_gap_is_filled_and_a_long_one_is_not():
    """A marker of the leg occluded for 6 frames mid-stance (within the 10-frame fill limit) is
    filled from its rigid segment and those frames keep their kinetics, flagged gap_filled; the
    same marker gone for 30 frames stays a gap: those frames get no kinetics (missing_markers)."""
    from legfoot_ros.core.pipeline import QUALITY_FILLED, QUALITY_MISSING_MARKERS

    base = run(CHIBA / "walkNorm_NP1023a03.c3d", "right", "chiba_msfoot")
    stance = np.flatnonzero(_stance(base))
    mid = int(stance[len(stance) // 2])
    mmap = load_marker_map("chiba_msfoot")
    label = mmap.side("right")["M8"].labels[0]
    for length, kinetics in ((6, True), (30, False)):
        trial = read_trial(CHIBA / "walkNorm_NP1023a03.c3d")
        i = trial.markers.labels.index(label)
        trial.markers.positions_m[mid:mid + length, i] = np.nan
        r = process_trial(trial, mmap, "right", mass_kg=57.0, height_m=1.555)
        gap = slice(mid, mid + length)
        if kinetics:
            assert r.valid[gap].all() and np.all(r.quality[gap] & QUALITY_FILLED)
            rel = np.abs(r.kinetics.joint_moments[gap] - base.kinetics.joint_moments[gap]).max(axis=0)
            assert np.all(rel <= 0.05 * np.abs(base.kinetics.joint_moments[stance]).max(axis=0)), rel
        else:
            assert not r.valid[gap].any() and np.all(r.quality[gap] & QUALITY_MISSING_MARKERS)


def _longest_stance(r: ProcessResult) -> np.ndarray:
    idx = np.flatnonzero(_stance(r))
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    return max(runs, key=len)


@pytest.mark.parametrize("path, side, mmap, static, subject", [c for c in CASES if "reha" not in c.id])
def test_progression_axes_show_braking_propulsion_and_a_medial_push(path, side, mmap, static, subject):
    """In the progression frame (from the walking direction, whatever the lab's axes) the GRF
    of a whole stance on a plate brakes first (ap < 0 over its first quarter) and propels last
    (ap > 0 over its last quarter), pushes the foot medially on average (ml, + to the walker's
    left: > 0 for a right foot, < 0 for a left), and its vertical component is the lab's z; the
    reaction forces' components keep their length. (The very slow rehazenter walk has no plate
    stance with propulsion; the OpenSim trial is a treadmill walk: the frame comes from the
    heel's to-and-fro line.)"""
    r = run(path, side, mmap, static, **subject)
    run_ = _longest_stance(r)
    g = r.progression.components(r.load.force_n[run_])
    q = max(1, len(run_) // 4)
    assert g[:q, 0].mean() < 0 < g[-q:, 0].mean()
    assert (g[:, 1].mean() > 0) == (side == "right")
    np.testing.assert_allclose(g[:, 2], r.load.force_n[run_, 2])
    rf = r.kinetics.reaction_forces[run_]
    np.testing.assert_allclose(np.linalg.norm(r.progression.components(rf), axis=-1), np.linalg.norm(rf, axis=-1))


@pytest.mark.parametrize("path, side, mmap, static, subject", [c for c in CASES if "reha" not in c.id])
def test_ankle_power_bursts_at_push_off(path, side, mmap, static, subject):
    """Talocrural power (moment x angular velocity, generation +) peaks at push-off: its
    maximum over the last 40 % of a plate stance is 1.5-4.5 W/kg (the A2 burst of normal
    walking, about 3 W/kg in Winter's data) and larger than any absorption in that stance."""
    r = run(path, side, mmap, static, **subject)
    run_ = _longest_stance(r)
    mass = r.calibration.anthropometry.subject.mass_kg
    p = r.joint_power_w[run_, DOF_NAMES.index("talocrural_flexion")] / mass
    late = p[int(0.6 * len(run_)):]
    assert 1.5 <= late.max() <= 4.5
    assert late.max() > -p.min()
