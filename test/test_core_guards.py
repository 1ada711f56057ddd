"""Input plausibility guards (legfoot_ros.core.guards) on the real trials of ../shared/data: the
true inputs pass, wrong inputs made from them (other side, swapped labels, a walking trial as the
static one, a wrong height, a label swap or a jump mid-trial) are refused or flagged by name."""

from __future__ import annotations

import dataclasses
from functools import lru_cache
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.files.marker_maps import load_marker_map
from legfoot_ros.files.trials import read_trial
from legfoot_ros.core import guards
from legfoot_ros.core.kernels import packed
from legfoot_ros.core.calibration import calibrate
from legfoot_ros.core.event_checks import DOUBT_CODES, DROP_CODES, STRIDE_CODES
from legfoot_ros.core.guards import (FOOT_TO_HEIGHT_BOUNDS, LEG_TO_HEIGHT_BOUNDS, STATIC_MAX_SPEED_M_S,
                                     STATIC_MAX_SPREAD_M, WARNING_CODES, InputRefusedError, InputWarning,
                                     MovingStaticError, WrongSideError, check_segment_lengths, check_side,
                                     check_static, detect_side, rigid_frame_departures, rigid_reference,
                                     rigid_segment_faults, segment_lengths, static_motion)
from legfoot_ros.core.protocol import PROTOCOL_MARKERS, MarkerMap, ProtocolMarkers, apply_marker_map
from legfoot_ros.core.pipeline import leg_calibration
from legfoot_ros.files.synth import synthetic_static

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CHIBA = DATA / "chiba_msfoot"
REHA = DATA / "rehazenter_2014001"
OSIM = DATA / "opensim_gait2354"
OSIM_SUBJECT = {"mass_kg": 72.6, "height_m": 1.80}  # OpenSim subject01 (the TRC has no subject data)
REHA_HEIGHT_M = 1.655  # 2014001_C1_01.c3d PROCESSING:Height (the static file has none)

needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"shared data not found at {DATA}")

# (case id, trial, marker map, static trial for static-cluster markers)
TRIALS = {
    "chiba03": (CHIBA / "walkNorm_NP1023a03.c3d", "chiba_msfoot", None),
    "chiba04": (CHIBA / "walkNorm_NP1023a04.c3d", "chiba_msfoot", None),
    "chiba16": (CHIBA / "walkNorm_NP1001a16.c3d", "chiba_msfoot", None),
    "reha": (REHA / "2014001_C1_01.c3d", "rehazenter_2014001", None),
    "reha_static": (REHA / "2014001_ST.c3d", "rehazenter_2014001", None),
    "osim": (OSIM / "subject01_walk1.trc", "opensim_gait2354", OSIM / "subject01_static.trc"),
    "osim_static": (OSIM / "subject01_static.trc", "opensim_gait2354", OSIM / "subject01_static.trc"),
}
WALKING = ["chiba03", "chiba04", "chiba16", "reha", "osim"]
REAL_STATICS = ["reha_static", "osim_static"]
BOTH_LEGS = [(case, side) for case in TRIALS for side in ("right", "left")]


@lru_cache(maxsize=None)
def _read(path: Path):
    return read_trial(path)


def _map(case: str) -> MarkerMap:
    return load_marker_map(TRIALS[case][1])


def protocol(case: str, side: str, mmap: MarkerMap | None = None) -> ProtocolMarkers:
    """The case's protocol markers of one leg as mapped (no gap filling, no filtering)."""
    path, name, static = TRIALS[case]
    st = _read(static).markers if static is not None else None
    return apply_marker_map(_read(path).markers, mmap or load_marker_map(name), side, static=st, source=path.name)


def height(case: str) -> float:
    """The subject height the processing uses: the file's PROCESSING group, else the known one."""
    subject = _read(TRIALS[case][0]).subject
    if "height_m" in subject:
        return float(subject["height_m"])
    return OSIM_SUBJECT["height_m"] if case.startswith("osim") else REHA_HEIGHT_M


def swapped_map(mmap: MarkerMap, side: str, *pairs: tuple[str, str]) -> MarkerMap:
    """The map with the sources of each (a, b) protocol marker pair exchanged on ``side``."""
    sides = {s: dict(spec) for s, spec in mmap.sides.items()}
    for a, b in pairs:
        sides[side][a], sides[side][b] = mmap.sides[side][b], mmap.sides[side][a]
    return dataclasses.replace(mmap, sides=sides)


def with_frames(p: dict[str, np.ndarray], changes: dict[str, np.ndarray], frames: slice) -> dict[str, np.ndarray]:
    """A copy of the positions whose markers in ``changes`` take those values on ``frames``."""
    out = {m: a.copy() for m, a in p.items()}
    for m, v in changes.items():
        out[m][frames] = v
    return out


# --------------------------------------------------------------------------------------------
# API shape


def test_warning_and_error_shapes():
    """InputWarning is a frozen (code, message) pair with to_dict; the refusals are LegfootError
    and ValueError subclasses of InputRefusedError; every emitted code is documented."""
    w = InputWarning("rigid_segment_fault", "x.c3d: 20 frames")
    assert w.to_dict() == {"code": "rigid_segment_fault", "message": "x.c3d: 20 frames"}
    with pytest.raises(dataclasses.FrozenInstanceError):
        w.code = "other"  # type: ignore[misc]
    from legfoot_ros.core.errors import LegfootError
    for cls in (WrongSideError, MovingStaticError):
        assert issubclass(cls, InputRefusedError) and issubclass(cls, LegfootError) and issubclass(cls, ValueError)
    from legfoot_ros.core.leg import WARNING_OF
    emitted = ({"foot_length_vs_height", "foot_length_vs_markers", "leg_length_vs_height", "rigid_segment_fault",
                "no_static_trial", "side_auto"} | {code for code, _ in WARNING_OF.values()}
               | {"marker_jump"}  # core.leg: a seam of core.jumps
               | {"event_label_unmapped", "event_unusable", "events_disagree"}  # core.file_events
               | set(DROP_CODES) | set(DOUBT_CODES) | set(STRIDE_CODES))  # core.event_checks
    assert emitted == set(WARNING_CODES)


def test_thresholds_are_documented_constants():
    """Every threshold the checks use is a module constant with a docstring saying why (in the
    source: a string literal right after the assignment)."""
    import ast
    tree = ast.parse(Path(guards.__file__).read_text(encoding="utf-8"))
    body = tree.body
    documented = {node.targets[0].id if isinstance(node, ast.Assign) else node.target.id
                  for node, nxt in zip(body, body[1:])
                  if isinstance(node, (ast.Assign, ast.AnnAssign)) and isinstance(nxt, ast.Expr)
                  and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)}
    for name in ("FOOT_FLAT_MAX_PITCH_DEG", "MIN_HEEL_TO_MTP_M", "MIN_WALK_TRAVEL_M", "PAIR_MIN_OFFSET_M",
                 "STATIC_SPEED_SPAN_S", "STATIC_SPEED_PERCENTILE", "STATIC_MAX_SPEED_M_S", "STATIC_MAX_SPREAD_M",
                 "FOOT_TO_HEIGHT_BOUNDS", "LEG_TO_HEIGHT_BOUNDS", "FOOT_GIVEN_TO_MARKERS_BOUNDS",
                 "RIGID_SEGMENTS", "LOO_MIN_SPREAD_M", "MIN_REFERENCE_FRAMES"):
        assert name in documented, name


# --------------------------------------------------------------------------------------------
# 1. side


@needs_data
@pytest.mark.parametrize("case, side", BOTH_LEGS)
def test_real_trials_pass_for_their_true_side(case, side):
    """Every medial/lateral pair of every real trial, both legs, says the true side: for a right
    leg the lateral marker lies to the right of the medial one along up × forward (negative
    offset), for a left leg to the left; each pair by at least 4 cm in the median and in every
    frame (agreement 1.0), and check_side passes."""
    pm = protocol(case, side)
    ev = check_side(pm, side, source=case)
    assert ev.side == side
    assert len(ev.votes) == 4
    sign = -1.0 if side == "right" else 1.0
    for vote in ev.votes.values():
        assert vote.side == side
        assert sign * vote.median_offset_m > 0.04
        assert vote.agreement == 1.0
    assert ev.agreement == 1.0


@needs_data
@pytest.mark.parametrize("case", ["chiba03", "chiba16", "reha", "reha_static", "osim_static"])
def test_a_right_leg_run_as_left_is_refused(case):
    """A map whose left side points at the right leg's labels (a one-legged marker set run with
    --side left): the markers are a right leg's, so check_side refuses naming the side asked
    for, the file and all four pairs."""
    mmap = _map(case)
    wrong = dataclasses.replace(mmap, sides={"left": mmap.sides["right"]})
    pm = protocol(case, "left", wrong)
    with pytest.raises(WrongSideError) as err:
        check_side(pm, "left", source=TRIALS[case][0].name)
    e = err.value
    assert e.side == "left" and e.detected == "right"
    assert set(e.pairs) == {"M3/M4", "M5/M6", "M7/M8", "M12/M13"}
    text = str(e)
    assert TRIALS[case][0].name in text and "left leg was asked for" in text and "right leg" in text


@needs_data
@pytest.mark.parametrize("case", ["chiba03", "chiba04", "reha", "osim_static"])
@pytest.mark.parametrize("side", ["right", "left"])
def test_swapped_medial_lateral_labels_in_the_map_are_refused_by_pair(case, side):
    """One pair swapped in the map (M7<->M8, or M3<->M4): the other pairs still say the true
    side, so it is a label swap, refused naming that pair. All four swapped: the markers look
    like the other leg, refused as the wrong side. (In the rehazenter map M5/M6 are made from
    the M3/M4 labels, so swapping M3 and M4 in the map also moves them: in every case the
    refusal names exactly the pairs whose order is reversed.)"""
    mmap = _map(case)
    name = TRIALS[case][0].name
    for pair in (("M7", "M8"), ("M3", "M4")):
        pm = protocol(case, side, swapped_map(mmap, side, pair))
        with pytest.raises(WrongSideError) as err:
            check_side(pm, side, source=name)
        assert err.value.pairs == ("/".join(pair),)
        assert "swapped" in str(err.value) and "/".join(pair) in str(err.value) and name in str(err.value)
    every = swapped_map(mmap, side, ("M3", "M4"), ("M5", "M6"), ("M7", "M8"), ("M12", "M13"))
    with pytest.raises(WrongSideError) as err:
        check_side(protocol(case, side, every), side, source=name)
    assert err.value.detected == ("left" if side == "right" else "right")
    assert len(err.value.pairs) == 4


@needs_data
def test_two_of_four_pairs_swapped_is_refused_as_contradictory():
    """Two pairs reversed and two not: no majority; refused naming the two reversed pairs."""
    p = protocol("chiba03", "right").positions
    q = dict(p, M7=p["M8"], M8=p["M7"], M12=p["M13"], M13=p["M12"])
    assert detect_side(q).side is None
    with pytest.raises(WrongSideError) as err:
        check_side(q, "right", source="walkNorm_NP1023a03.c3d")
    assert set(err.value.pairs) == {"M7/M8", "M12/M13"}
    assert "contradictory" in str(err.value)


def test_side_from_the_walking_direction_without_heel_and_metatarsals():
    """Without M9/M3/M4 the forward direction is the ankle's travel over the trial: a made-up
    right leg walking along +y (its lateral markers at +x, to the right) is found right; standing still it
    is undecidable and check_side lets it pass (nothing contradicts it)."""
    n = 50
    travel = np.linspace(0.0, 1.5, n)[:, None] * np.array([0.0, 1.0, 0.0])
    p = {"M7": travel + [0.0, 0.0, 0.08], "M8": travel + [0.07, 0.0, 0.07],
         "M12": travel + [0.0, 0.0, 0.45], "M13": travel + [0.06, 0.0, 0.44]}
    ev = detect_side(p)
    assert ev.side == "right" and "walking direction" in ev.forward
    still = {m: np.repeat(a[:1], n, axis=0) for m, a in p.items()}
    ev = check_side(still, "left")
    assert ev.side is None and not ev.votes


def test_side_of_the_synthetic_subject():
    """The synthetic static trial (model reference pose, both legs): each leg's markers say its
    side; the left leg's offsets are the mirror of the right's."""
    st = synthetic_static()
    mmap = load_marker_map("legfoot_synthetic")
    right = detect_side(apply_marker_map(st.markers, mmap, "right", static=st.markers))
    left = detect_side(apply_marker_map(st.markers, mmap, "left", static=st.markers))
    assert right.side == "right" and left.side == "left"
    for k, v in right.votes.items():
        assert v.median_offset_m == pytest.approx(-left.votes[k].median_offset_m, abs=2e-3)


# --------------------------------------------------------------------------------------------
# 2. static trial


@needs_data
@pytest.mark.parametrize("case", REAL_STATICS)
@pytest.mark.parametrize("side", ["right", "left"])
def test_real_static_trials_pass(case, side):
    """The real static trials stand still: rehazenter's is one frame (no speed, no spread),
    OpenSim's 300 frames move at most 0.03 m/s and 2 mm RMS, well within the limits."""
    pm = protocol(case, side)
    check_static(pm, pm.rate_hz, source=case)
    sm = static_motion(pm, pm.rate_hz)
    if case == "reha_static":
        assert sm.frames == 1 and np.isnan(sm.speed_m_s) and sm.spread_m == 0.0
    else:
        assert sm.speed_m_s < 0.3 * STATIC_MAX_SPEED_M_S and sm.spread_m < 0.1 * STATIC_MAX_SPREAD_M


def test_synthetic_static_passes():
    """The synthetic static (reference pose + 0.3 mm noise, 100 Hz): its noise reads as
    ~0.02 m/s over 0.1 s spans, under the 0.10 m/s limit."""
    st = synthetic_static()
    pm = apply_marker_map(st.markers, load_marker_map("legfoot_synthetic"), "right", static=st.markers)
    check_static(pm, pm.rate_hz, source=st.source)
    assert static_motion(pm, pm.rate_hz).speed_m_s < 0.05


@needs_data
@pytest.mark.parametrize("case", WALKING)
def test_walking_trials_given_as_static_are_refused(case):
    """A walking trial given as the static one: its markers move at 1-4 m/s and spread 0.27 m
    or more RMS; refused naming the file, the marker and the numbers."""
    pm = protocol(case, "right")
    with pytest.raises(MovingStaticError) as err:
        check_static(pm, pm.rate_hz, source=TRIALS[case][0].name)
    sm = err.value.motion
    assert sm.speed_m_s > 5 * STATIC_MAX_SPEED_M_S and sm.spread_m > 5 * STATIC_MAX_SPREAD_M
    assert TRIALS[case][0].name in str(err.value) and sm.speed_marker in str(err.value)


@needs_data
def test_a_static_trial_that_ends_walking_is_refused():
    """The OpenSim static trial followed by 1 s of the walking trial (the subject walks off
    before the recording stops): a sixth of the frames moving lifts the spread past the limit,
    and the mean pose would be off; refused."""
    still, walk = protocol("osim_static", "right"), protocol("osim", "right")
    p = {m: np.concatenate([still.positions[m], walk.positions[m][:60]]) for m in still.positions}
    with pytest.raises(MovingStaticError) as err:
        check_static(p, still.rate_hz, source="subject01_static.trc")
    assert err.value.motion.spread_m > STATIC_MAX_SPREAD_M


# --------------------------------------------------------------------------------------------
# 3. segment lengths


@needs_data
@pytest.mark.parametrize("case, side", BOTH_LEGS)
def test_real_segment_lengths_fit_the_subjects_height(case, side):
    """With the height the processing uses (the C3D PROCESSING group; OpenSim 1.80 m) and the
    foot length measured from the markers (the CLI's default), every real trial's foot is
    0.13-0.18 H (Winter 0.152 H) and its marker leg 0.18-0.25 H (Winter 0.246 H, measured
    from the tibial and fibular heads, which sit below the knee joint): no warning."""
    pm = protocol(case, side)
    h = height(case)
    assert check_segment_lengths(pm, height_m=h, source=case) == []
    sl = segment_lengths(pm)
    assert 0.13 < sl.foot_length_m / h < 0.18
    assert 0.18 < sl.leg_length_m / h < 0.25


@needs_data
@pytest.mark.parametrize("case, factor", [("chiba03", 1.35), ("chiba16", 1.35), ("reha", 1.3), ("osim", 1.5)])
def test_a_wrong_height_scales_the_leg_down_and_is_flagged(case, factor):
    """A height 30-50 % too large (another subject's, a unit slip) makes the markers' leg
    0.14-0.16 H, under 0.17 H: flagged, naming the file and the numbers; the foot is flagged
    exactly when its ratio leaves 0.12-0.19 H. (OpenSim's knee markers are the femoral
    epicondyles, at Winter's 0.246 H, so its height must be 45 % off to be flagged.) A
    Calibration built with a height that makes its leg 0.16 H passes calibrate's own 15-35 %
    refusal and is flagged too; with the true height it is not."""
    pm = protocol(case, "right")
    wrong = factor * height(case)
    sl = segment_lengths(pm)
    codes = {w.code: w for w in check_segment_lengths(pm, height_m=wrong, source=case)}
    assert "leg_length_vs_height" in codes
    msg = codes["leg_length_vs_height"].message
    assert f"{wrong:.3f} m" in msg and f"{sl.leg_length_m:.3f} m" in msg and case in msg
    lo, hi = FOOT_TO_HEIGHT_BOUNDS
    assert ("foot_length_vs_height" in codes) == (not lo <= sl.foot_length_m / wrong <= hi)
    cal = calibrate(pm, mass_kg=60.0, height_m=height(case), static=False, source=case)
    assert check_segment_lengths(cal, height_m=height(case)) == []
    leg = segment_lengths(cal).leg_length_m
    h_cal = leg / 0.16
    cal = calibrate(pm, mass_kg=60.0, height_m=h_cal, static=False, source=case)
    assert "leg_length_vs_height" in {w.code for w in check_segment_lengths(cal, height_m=h_cal)}


@needs_data
def test_a_foot_length_that_is_not_the_foot_is_flagged():
    """The chiba files' PROCESSING FootLength is 150 mm for the 1.555 m adult and the 1.28 m
    child alike (a Plug-in-Gait default, not the foot: the markers say 0.23-0.24 m and 0.21 m).
    Given as the foot length it is 0.6-0.7 times the markers' and under 0.12 H: both flagged.
    A right foot length in cm (24 instead of 0.24) is flagged too."""
    pm = protocol("chiba03", "right")
    given = _read(TRIALS["chiba03"][0]).subject["foot_length_m"]
    assert given == pytest.approx(0.15)
    codes = {w.code for w in check_segment_lengths(pm, height_m=1.555, foot_length_m=given)}
    assert codes == {"foot_length_vs_markers", "foot_length_vs_height"}
    assert check_segment_lengths(pm, height_m=1.555, foot_length_m=0.24) == []
    codes = {w.code for w in check_segment_lengths(pm, height_m=1.555, foot_length_m=24.0)}
    assert codes == {"foot_length_vs_markers", "foot_length_vs_height"}


def test_segment_length_bounds_contain_winters_ratios():
    """Winter's foot (0.152 H) and leg (0.246 H) lie inside the flag bounds."""
    assert FOOT_TO_HEIGHT_BOUNDS[0] < guards.WINTER_FOOT_TO_HEIGHT < FOOT_TO_HEIGHT_BOUNDS[1]
    assert LEG_TO_HEIGHT_BOUNDS[0] < guards.WINTER_LEG_TO_HEIGHT < LEG_TO_HEIGHT_BOUNDS[1]


# --------------------------------------------------------------------------------------------
# 4. rigid segments


CLEAN = [("chiba03", "right"), ("chiba03", "left"), ("chiba04", "right"), ("chiba04", "left"),
         ("chiba16", "right"), ("chiba16", "left"), ("reha", "right"), ("reha", "left"), ("osim", "right"),
         ("osim_static", "right"), ("osim_static", "left"), ("reha_static", "right")]
REFERENCES = ["trial", "calibration"]
"""The rigid-segment reference: the trial's own typical shape (``reference_pose=None``) or the
subject's calibration pose, made the way the pipeline makes it (``leg_calibration``)."""
STATIC_OF = {"reha": REHA / "2014001_ST.c3d", "reha_static": REHA / "2014001_ST.c3d",
             "osim": OSIM / "subject01_static.trc", "osim_static": OSIM / "subject01_static.trc"}


def mass(case: str) -> float:
    if case.startswith("osim"):
        return OSIM_SUBJECT["mass_kg"]
    if case.startswith("reha"):
        return float(_read(TRIALS["reha"][0]).subject["mass_kg"])  # the static file has none
    return float(_read(TRIALS[case][0]).subject["mass_kg"])


@lru_cache(maxsize=None)
def calibration_pose(case: str, side: str) -> dict[str, np.ndarray]:
    """The subject's calibration reference pose as ``legfoot process`` makes it: the static
    trial's mean (rehazenter, OpenSim), else the walk's quietest stance frame (chiba)."""
    static = STATIC_OF.get(case)
    cal = leg_calibration(_read(TRIALS[case][0]), _map(case), side, mass_kg=mass(case), height_m=height(case),
                          static=None if static is None else _read(static))
    return cal.reference_markers_m


def faults(p: dict[str, np.ndarray], rate_hz: float, case: str, side: str, reference: str, source: str = ""):
    """``rigid_segment_faults`` against the trial's shape or the calibration pose."""
    if reference == "trial":
        return rigid_segment_faults(p, rate_hz, source=source)
    return rigid_segment_faults(p, rate_hz, reference_pose=calibration_pose(case, side), side=side, source=source)


def stack13(p: dict[str, np.ndarray]) -> np.ndarray:
    n = len(next(iter(p.values())))
    x = np.full((n, 13, 3), np.nan)
    for i, m in enumerate(PROTOCOL_MARKERS):
        if m in p:
            x[:, i] = p[m]
    return x


def numpy_kabsch(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation with b ≈ R a + t, least squares, det R = +1 (numpy SVD)."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cb - r @ ca


def numpy_frame(p: np.ndarray, ref: guards.RigidReference) -> tuple[np.ndarray, int]:
    """The per-frame rule written again in numpy, from the docstrings: each marker's departure
    (m) and the code (bit 1 a departure over its group's tolerance, bit 2 a medial/lateral pair
    of the wrong order in a flat-foot frame whose heel and MTP markers are not faulty)."""
    out = np.full(13, np.nan)
    code, suspect = 0, False
    for g in range(len(ref.groups)):
        k = int(ref.counts[g])
        idx = ref.markers[g, :k]
        cur, pos = p[idx], ref.positions[g, :k]
        ok = np.all(np.isfinite(cur), axis=1)
        dep = np.full(k, np.nan)
        for i, j in combinations(range(k), 2):
            if ok[i] and ok[j]:
                e = abs(np.linalg.norm(cur[i] - cur[j]) - ref.distances[g, i, j])
                dep[i], dep[j] = np.fmax(dep[i], e), np.fmax(dep[j], e)
        if k == 4 and ok.all():
            for j in range(k):
                if not ref.loo[g, j]:
                    continue
                others = [i for i in range(k) if i != j]
                r, t = numpy_kabsch(pos[others], cur[others])
                dep[j] = np.fmax(dep[j], np.linalg.norm(r @ pos[j] + t - cur[j]))
        over = dep > ref.tolerances[g]
        if over.any():
            code |= 1
            suspect |= bool(set(idx[over]) & {2, 3, 8})  # M3, M4, M9
        out[idx] = np.fmax(out[idx], dep)
    f = 0.5 * (p[2] + p[3]) - p[8]
    horizontal = np.hypot(f[0], f[1])
    if not suspect and np.isfinite(f).all() and horizontal >= abs(f[2]) and np.linalg.norm(f) >= 0.05:
        left = np.array([-f[1], f[0], 0.0]) / horizontal
        for (a, b), sign in zip(ref.pairs, ref.pair_signs):
            d = (p[b] - p[a]) @ left
            if np.isfinite(d) and d * sign < -guards.PAIR_MIN_OFFSET_M:
                code |= 2
    return out, code


def faulty_trial(case: str, side: str) -> tuple[ProtocolMarkers, dict[str, np.ndarray]]:
    """The case's markers with made-up faults: M7/M8 swapped (in the first 15 flat-foot frames
    in a row), M5 5 cm up, M3/M5 swapped, M12 occluded, M9 5 cm forward, each for 15 frames at
    a different place."""
    pm = protocol(case, side)
    p = {m: a.copy() for m, a in pm.positions.items()}
    n = len(pm.time_s)
    f = 0.5 * (p["M3"] + p["M4"]) - p["M9"]
    flat = np.convolve(np.hypot(f[:, 0], f[:, 1]) >= np.abs(f[:, 2]), np.ones(15), "valid") == 15
    at = [slice(int(f * n), int(f * n) + 15) for f in (0.1, 0.3, 0.5, 0.7, 0.85)]
    at[0] = slice(int(np.argmax(flat)), int(np.argmax(flat)) + 15)
    assert flat.any() and at[0].stop <= at[1].start
    p["M7"][at[0]], p["M8"][at[0]] = pm.positions["M8"][at[0]], pm.positions["M7"][at[0]]
    p["M5"][at[1]] += [0.0, 0.0, 0.05]
    if "M3" in p and "M5" in p:
        p["M3"][at[2]], p["M5"][at[2]] = pm.positions["M5"][at[2]], pm.positions["M3"][at[2]]
    p["M12"][at[3]] = np.nan
    p["M9"][at[4]] += [0.05, 0.0, 0.0]
    return pm, p


@needs_data
@pytest.mark.parametrize("case, side", CLEAN)
@pytest.mark.parametrize("reference", REFERENCES)
def test_real_trials_have_no_rigid_segment_faults(case, side, reference):
    """The real trials' rigid groups keep their shape (skin motion and the foot's small joints
    stay within the tolerances) and no medial/lateral pair reverses: zero flagged frames, against
    the trial's own typical shape and against the subject's calibration pose (a static trial's
    mean or, for chiba, the walk's quietest stance frame)."""
    pm = protocol(case, side)
    mask, warnings = faults(pm.positions, pm.rate_hz, case, side, reference, source=case)
    assert mask.shape == (len(pm.time_s),) and not mask.any() and warnings == []


@needs_data
@pytest.mark.parametrize("reference", REFERENCES)
def test_a_real_midfoot_marker_artefact_is_found(reference):
    """OpenSim's left walking trial has a real artefact: L.Midfoot.Sup leaves the foot's shape
    by up to 3.5 cm in 4-5 frames three times (M5 = 2 Sup - Lat doubles it). The flagged frames
    are those: every frame where the raw L.Midfoot.Sup's distance to another left-foot marker
    departs from its median by more than 2.5 cm is flagged, and every flagged frame has such a
    departure of more than 1 cm (against the trial's shape: 13 frames; against the static
    trial's pose: 14)."""
    pm = protocol("osim", "left")
    mask, warnings = faults(pm.positions, pm.rate_hz, "osim", "left", reference, source="subject01_walk1.trc")
    raw = _read(TRIALS["osim"][0]).markers
    sup = raw.trajectory("L.Midfoot.Sup")
    dev = np.zeros(len(mask))
    for other in ("L.Midfoot.Lat", "L.Heel", "L.Toe.Med", "L.Toe.Lat"):
        d = np.linalg.norm(sup - raw.trajectory(other), axis=1)
        dev = np.maximum(dev, np.abs(d - np.median(d)))
    assert 8 <= mask.sum() <= 20
    assert np.all(dev[mask] > 0.01)
    assert np.all(mask[dev > 0.025])
    assert len(warnings) == 1 and warnings[0].code == "rigid_segment_fault" and "M5" in warnings[0].message


SWAPS = [("M7", "M8"), ("M12", "M13"), ("M7", "M12"), ("M8", "M13"), ("M3", "M4"), ("M5", "M6"), ("M5", "M9"),
         ("M6", "M9"), ("M3", "M5"), ("M4", "M6"), ("M1", "M2"), ("M1", "M3")]


@needs_data
@pytest.mark.parametrize("case, side", [("chiba03", "right"), ("chiba16", "left"), ("reha", "right")])
@pytest.mark.parametrize("reference", REFERENCES)
def test_a_label_swap_mid_trial_is_flagged_on_exactly_its_frames(case, side, reference):
    """Two labels of one rigid segment exchanged for 20 frames mid-trial: a swap between
    markers 4-35 cm apart breaks the segment's shape, a medial/lateral swap (which keeps every
    distance) reverses the pair's order and, against a fixed reference, mirrors the four-marker
    group (the other three put the marker on the other side); the mask is exactly those 20
    frames and the warning names them and the markers."""
    pm = protocol(case, side)
    p, n = pm.positions, len(pm.time_s)
    frames = slice(n // 2 - 10, n // 2 + 10)
    expected = np.zeros(n, dtype=bool)
    expected[frames] = True
    for a, b in SWAPS:
        if a not in p or b not in p:
            continue
        q = with_frames(p, {a: p[b][frames], b: p[a][frames]}, frames)
        mask, warnings = faults(q, pm.rate_hz, case, side, reference, source=case)
        assert np.array_equal(mask, expected), (a, b, np.flatnonzero(mask))
        msg = warnings[0].message
        assert f"frames {n // 2 - 10}-{n // 2 + 9}" in msg and (a in msg or b in msg)


@needs_data
@pytest.mark.parametrize("case, side", [("chiba03", "right"), ("chiba16", "left"), ("reha", "right"),
                                        ("osim", "right")])
@pytest.mark.parametrize("reference", REFERENCES)
def test_a_5cm_jump_of_a_leg_or_forefoot_marker_is_flagged_on_exactly_its_frames(case, side, reference):
    """A marker of the leg or fore-foot group displaced 5 cm for 20 frames (a ghost or a merged
    marker), in any of the six axis directions: the other three markers of its group put it
    where it was, 5 cm away, beyond the 2.5-3 cm tolerance; exactly those frames are flagged."""
    pm = protocol(case, side)
    p, n = pm.positions, len(pm.time_s)
    frames = slice(n // 2 - 10, n // 2 + 10)
    for m in ("M3", "M4", "M5", "M6", "M7", "M8", "M12", "M13"):
        for axis in range(3):
            for sign in (1.0, -1.0):
                step = np.zeros(3)
                step[axis] = 0.05 * sign
                mask, warnings = faults(with_frames(p, {m: p[m][frames] + step}, frames), pm.rate_hz, case, side,
                                        reference)
                assert mask.sum() == 20 and mask[frames].all(), (m, axis, sign, np.flatnonzero(mask))
                assert m in warnings[0].message


@needs_data
@pytest.mark.parametrize("case, side", [("chiba03", "right"), ("reha", "right"), ("osim", "right")])
@pytest.mark.parametrize("reference", REFERENCES)
def test_a_5cm_ghost_behind_the_heel_is_flagged(case, side, reference):
    """M9 jumps 5 cm backward along the foot (a reflection behind the heel): its distances to
    M5 and M6 grow by ~4 cm; exactly those frames are flagged. (M9 has only the three-marker
    rear-foot group: a jump across the M5-M6-M9 plane, up or down, changes those distances by
    ~1-2 cm and is not caught; docs/guards.md.)"""
    pm = protocol(case, side)
    p, n = pm.positions, len(pm.time_s)
    frames = slice(n // 2 - 10, n // 2 + 10)
    back = 0.5 * (p["M3"] + p["M4"]) - p["M9"]
    back[:, 2] = 0.0
    back = -back / np.linalg.norm(back, axis=1, keepdims=True)
    mask, _ = faults(with_frames(p, {"M9": p["M9"][frames] + 0.05 * back[frames]}, frames), pm.rate_hz, case, side,
                     reference)
    assert mask.sum() == 20 and mask[frames].all()


# the per-frame kernel


def test_kabsch_fit_matches_numpy_svd():
    """The kernel's 3x3 Kabsch (Jacobi eigenvectors of H^T H, no allocation) puts a left-out
    point where numpy's SVD Kabsch does, within 1e-9 m, for random shapes moved rigidly, with
    noise, with two markers swapped (a mirror image: still a rotation, never a reflection) and
    for nearly flat ones; fewer than three non-collinear points give no fit."""
    rng = np.random.default_rng(7)
    out = np.empty(3)
    for k in range(600):
        ref = rng.normal(size=(4, 3)) * 0.1
        if k % 5 == 0:
            ref[:, 2] *= 1e-3
        rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        rot *= np.sign(np.linalg.det(rot))
        cur = ref @ rot.T + rng.normal(size=3) + rng.normal(size=(4, 3)) * (0.0, 0.003, 0.05)[k % 3]
        if k % 4 == 0:
            cur[[0, 1]] = cur[[1, 0]]
        skip = k % 4
        assert guards._kabsch_predict(ref, cur, 4, skip, out)
        others = [i for i in range(4) if i != skip]
        r, t = numpy_kabsch(ref[others], cur[others])
        np.testing.assert_allclose(out, r @ ref[skip] + t, rtol=0, atol=1e-9)
    line = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.0, 0.1, 0]])
    assert not guards._kabsch_predict(line, line, 4, 3, out)


@needs_data
@pytest.mark.parametrize("reference", REFERENCES + ["distances only"])
@pytest.mark.parametrize("case, side", [("chiba03", "right"), ("chiba16", "left"), ("reha", "right"),
                                        ("osim", "left")])
def test_kernel_matches_a_numpy_reference_and_the_trial_is_the_kernel_looped(case, side, reference):
    """On a trial with made-up faults and an occlusion (and OpenSim's real midfoot artefact):
    ``rigid_frame_departures`` called frame by frame gives the departures and codes of the
    rule written again in numpy (``numpy_frame``; on every frame the kernel flags and every third
    of the others), and ``rigid_segment_faults`` flags exactly
    the frames whose code is not 0. "distances only": the calibration reference without its
    leave-one-out fits, so that the M7/M8 swap is left to the pair order (code 2 alone)."""
    pm, p = faulty_trial(case, side)
    if reference == "trial":
        ref = guards._trial_reference({m: np.asarray(a) for m, a in p.items()}, len(pm.time_s), None)
    else:
        ref = rigid_reference(calibration_pose(case, side), side)
        d = np.linalg.norm(ref.positions[:, :, None] - ref.positions[:, None, :], axis=3)
        assert np.allclose(ref.distances, np.where(np.isnan(ref.distances), np.nan, d), equal_nan=True)
        assert np.isnan(ref.distances[:, range(4), range(4)]).all()
        for g, k in enumerate(ref.counts):  # leave-one-out where the other three span a plane
            for j in range(4):
                spread = 0.0
                if k == 4:
                    others = ref.positions[g, [i for i in range(k) if i != j]]
                    spread = np.linalg.svd(others - others.mean(axis=0), compute_uv=False)[1] / np.sqrt(3)
                assert ref.loo[g, j] == (spread >= guards.LOO_MIN_SPREAD_M)
        if reference == "distances only":
            ref = ref._replace(loo=np.zeros_like(ref.loo))
    x = stack13(p)
    out = np.empty(13)
    codes = np.empty(len(x), dtype=int)
    for t, frame in enumerate(x):
        codes[t] = rigid_frame_departures(frame, packed(ref), out)
        if codes[t] or t % 3 == 0:  # the numpy rule on every faulty frame and on every third of the others
            expected, code = numpy_frame(frame, ref)
            np.testing.assert_allclose(out, expected, rtol=0, atol=1e-9, equal_nan=True, err_msg=f"frame {t}")
            assert codes[t] == code, t
    assert (codes & 1).any() and (codes == 0).any()
    if reference == "distances only":
        assert (codes & 2).any()
    masks = [rigid_segment_faults(p, pm.rate_hz, reference_pose=ref)[0]]
    if reference == "trial":
        masks.append(rigid_segment_faults(p, pm.rate_hz)[0])
    elif reference == "calibration":
        masks.append(rigid_segment_faults(p, pm.rate_hz, reference_pose=calibration_pose(case, side), side=side)[0])
    for mask in masks:
        assert np.array_equal(mask, codes != 0)


@needs_data
def test_a_medial_lateral_swap_is_judged_only_when_the_foot_is_flat():
    """The pair order needs a forward direction of this frame: the horizontal heel -> MTP-centre
    line when the foot is within 45 deg of flat. In the other frames (push-off, swing: a quarter
    of chiba's) a swap of M7/M8 gives no code 2; it still gives code 1 there, against the
    calibration pose, because the swap mirrors the leg group: the other three markers put each
    swapped one 6 or more times the tolerance away."""
    pm = protocol("chiba03", "right")
    p = pm.positions
    ref = rigid_reference(calibration_pose("chiba03", "right"), "right")
    f = 0.5 * (p["M3"] + p["M4"]) - p["M9"]
    flat = np.hypot(f[:, 0], f[:, 1]) >= np.abs(f[:, 2])
    assert 0.1 < 1 - flat.mean() < 0.4
    x = stack13(dict(p, M7=p["M8"], M8=p["M7"]))
    out = np.empty(13)
    codes = np.array([rigid_frame_departures(frame, packed(ref), out) for frame in x])
    assert np.all(codes & 1)
    assert np.array_equal((codes & 2) > 0, flat)


@needs_data
def test_rigid_reference_from_a_partial_pose():
    """Markers missing from the reference pose (absent or NaN) are left out of the groups: a
    group keeps what it has if at least two (leave-one-out fits only with four), a pair is
    checked only with both markers. Markers of the trial the reference lacks are not judged
    (departure NaN); the clean trial stays clean, a swap of M7/M12 is still found."""
    pose = dict(calibration_pose("chiba03", "right"))
    del pose["M1"], pose["M13"]
    pose["M4"] = np.full(3, np.nan)
    ref = rigid_reference(pose, "right")
    names = [ref.marker_names(g) for g in range(len(ref.groups))]
    assert names == [["M7", "M8", "M12"], ["M5", "M6", "M9"], ["M3", "M5", "M6"], ["M2", "M3"]]
    assert not ref.loo.any()
    assert [tuple(r) for r in ref.pairs] == [(4, 5), (6, 7)] and list(ref.pair_signs) == [-1.0, -1.0]
    pm = protocol("chiba03", "right")
    out = np.empty(13)
    rigid_frame_departures(stack13(pm.positions)[100], packed(ref), out)
    assert np.isnan(out[[0, 3, 9, 10, 12]]).all() and np.isfinite(out[[1, 2, 4, 5, 6, 7, 8, 11]]).all()
    assert not rigid_segment_faults(pm, pm.rate_hz, reference_pose=pose, side="right")[0].any()
    p, n = pm.positions, len(pm.time_s)
    frames = slice(n // 2 - 10, n // 2 + 10)
    q = with_frames(p, {"M7": p["M12"][frames], "M12": p["M7"][frames]}, frames)
    mask, _ = rigid_segment_faults(q, pm.rate_hz, reference_pose=pose, side="right")
    assert mask.sum() == 20 and mask[frames].all()


def test_rigid_reference_arguments_are_checked():
    """The reference pose's names and shapes, and the side, are checked; a reference pose
    needs a side; a malformed frame is refused by the kernel."""
    from legfoot_ros.core.guards import GuardArgumentError
    pose = {"M7": np.zeros(3), "M8": np.ones(3)}
    with pytest.raises(GuardArgumentError, match="R.Ankle"):
        rigid_reference({"R.Ankle": np.zeros(3)}, "right")
    with pytest.raises(GuardArgumentError, match="M7"):
        rigid_reference({"M7": np.zeros((2, 3))}, "right")
    with pytest.raises(GuardArgumentError, match="side"):
        rigid_reference(pose, "up")
    with pytest.raises(GuardArgumentError, match="side"):
        rigid_segment_faults({"M7": np.zeros((5, 3))}, 100.0, reference_pose=pose)
    with pytest.raises(ValueError, match="13"):
        rigid_frame_departures(np.zeros((12, 3)), packed(rigid_reference(pose, "left")), np.empty(13))


def test_occluded_frames_are_not_faults_and_a_single_frame_passes():
    """NaN (occluded) samples are judged on the markers present, never flagged themselves; a
    one-frame trial has no median shape to depart from, and against a reference pose it is
    judged like any frame (here: the synthetic static's mean pose, clean; M7 5 cm off,
    flagged); an empty trial gives an empty mask."""
    st = synthetic_static()
    pm = apply_marker_map(st.markers, load_marker_map("legfoot_synthetic"), "right", static=st.markers)
    p = {m: a.copy() for m, a in pm.positions.items()}
    p["M7"][10:30] = np.nan
    pose = {m: np.nanmean(a, axis=0) for m, a in pm.positions.items()}
    for kw in ({}, {"reference_pose": pose, "side": "right"}):
        mask, warnings = rigid_segment_faults(p, pm.rate_hz, **kw)
        assert not mask.any() and warnings == []
        one = {m: a[:1] for m, a in pm.positions.items()}
        assert not rigid_segment_faults(one, pm.rate_hz, **kw)[0].any()
        assert rigid_segment_faults({m: a[:0] for m, a in p.items()}, pm.rate_hz, **kw)[0].shape == (0,)
    jumped = dict(one, M7=one["M7"] + [0.05, 0.0, 0.0])
    mask, warnings = rigid_segment_faults(jumped, pm.rate_hz, reference_pose=pose, side="right")
    assert mask.tolist() == [True] and "M7" in warnings[0].message and "reference pose" in warnings[0].message
    check_static(one, pm.rate_hz)


def test_malformed_arguments_are_named():
    """Positions of different lengths, a non-positive rate or height are refused naming the argument."""
    from legfoot_ros.core.guards import GuardArgumentError
    with pytest.raises(GuardArgumentError, match="M8"):
        detect_side({"M7": np.zeros((5, 3)), "M8": np.zeros((4, 3))})
    with pytest.raises(GuardArgumentError, match="rate_hz"):
        check_static({"M7": np.zeros((5, 3))}, 0.0)
    with pytest.raises(GuardArgumentError, match="height_m"):
        check_segment_lengths({"M7": np.zeros((5, 3))}, height_m=-1.0)
    with pytest.raises(GuardArgumentError, match="side"):
        check_side({"M7": np.zeros((5, 3))}, "up")
