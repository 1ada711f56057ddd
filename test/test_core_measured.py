"""Measured means measured (``core.measured``): a joint whose markers cannot move it, or whose
angle hardly moves, is not measured: not drawn, not scored, listed with the reason."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from legfoot_ros.files.marker_maps import load_marker_map
from legfoot_ros.files.trials import read_trial
from legfoot_ros.core.calibration import BODY_FRAME
from legfoot_ros.core.conventions import DOF_NAMES
from legfoot_ros.core.measured import (DOF_BODIES, MIN_ANGLE_RANGE_DEG, ONE_MARKER_FRAME, RANGE_BELOW_FLOOR,
                                       RIGID_BY_CONSTRUCTION, not_measured_joints, not_measured_warnings,
                                       rigid_joints)
from legfoot_ros.core.protocol import MarkerSource, apply_marker_map, segment_frames
from support import DATA

CHIBA03 = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"
REHA = DATA / "rehazenter_2014001"
needs_data = pytest.mark.skipif(not (CHIBA03.is_file() and REHA.is_dir()), reason=f"shared data not found at {DATA}")

MIDFOOT = ("midtarsal_flexion", "midtarsal_abduction", "midfoot_rotation")


def _body_frame(mmap, side: str) -> dict[str, str]:
    """The calibration's body -> marker frame: the toes ride on the mid/fore-foot frame without toe markers."""
    bf = dict(BODY_FRAME)
    if not any(m in mmap.side(side) for m in ("M1", "M2")):
        bf["toes"] = "midfoot_1"
    return bf


def test_the_shipped_maps_rigid_joints():
    """rehazenter builds M5/M6 from the heel and the metatarsal heads: the rear-foot and both
    mid/fore-foot frames are made of the same three markers (FCC, FM1, FM5), so the midtarsal
    and mid-foot joints are rigid by construction, and without toe markers the MTP has no frame
    of its own; chiba measures every joint; opensim carries all four leg markers on one shank
    cluster, so the leg's axial rotation is rigid."""
    for side, p in (("right", "R_"), ("left", "L_")):
        mm = load_marker_map("rehazenter_2014001")
        rigid = rigid_joints(mm.side(side), _body_frame(mm, side))
        assert list(rigid) == ["mtp_flexion", *MIDFOOT], rigid
        assert rigid["mtp_flexion"].code == ONE_MARKER_FRAME
        for dof in MIDFOOT:
            assert rigid[dof].code == RIGID_BY_CONSTRUCTION
            assert f"{p}FCC, {p}FM1, {p}FM5" in rigid[dof].reason
    mm = load_marker_map("chiba_msfoot")
    assert rigid_joints(mm.side("right"), _body_frame(mm, "right")) == {}
    mm = load_marker_map("opensim_gait2354")
    assert list(rigid_joints(mm.side("right"), _body_frame(mm, "right"))) == ["leg_rotation"]
    # a map that places M5/M6 measures the joint again; one constructed from four labels too
    side = dict(load_marker_map("rehazenter_2014001").side("right"))
    side["M5"] = MarkerSource("label", ("R_NAV",))
    assert not set(MIDFOOT) & set(rigid_joints(side, _body_frame(load_marker_map("rehazenter_2014001"), "right")))


def _max_relative_rotation_deg(frames_a: np.ndarray, frames_b: np.ndarray) -> float:
    """Largest rotation (deg) of frame b relative to frame a away from its first pose, over the
    frames where both are known: an angle-axis magnitude, independent of any joint convention."""
    ok = np.isfinite(frames_a).all(axis=(1, 2)) & np.isfinite(frames_b).all(axis=(1, 2))
    rel = np.einsum("nji,njk->nik", frames_a[ok], frames_b[ok])  # R_a^T R_b
    d = np.einsum("ji,njk->nik", rel[0], rel)  # from the first pose
    cos = np.clip((np.trace(d, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos)).max())


@needs_data
def test_constructed_markers_leave_the_segments_one_body_on_real_walks():
    """The physics behind the rule, from the marker frames alone (the relative rotation's
    angle-axis magnitude, no joint convention): on chiba a03 the rear-foot turns against the
    mid/fore-foot by several degrees with the lab's own navicular and 5th-metatarsal-base
    markers, and by less than the range floor when M5/M6 are constructed on the heel-to-
    metatarsal-head lines as rehazenter's map does (then only the skin motion of the heel and
    metatarsal-head markers remains); rehazenter's own walk is the same."""
    trial = read_trial(CHIBA03)
    real = apply_marker_map(trial.markers, load_marker_map("chiba_msfoot"), "right")
    f = segment_frames(real)
    measured = _max_relative_rotation_deg(f["rearfoot"], f["midfoot_2"])
    mm = load_marker_map("chiba_msfoot")
    side = dict(mm.side("right"))
    side["M5"] = MarkerSource("combination", ("RHEE", "RDMT1"), (0.42, 0.58))
    side["M6"] = MarkerSource("combination", ("RHEE", "RDMT5"), (0.45, 0.55))
    constructed_map = dataclasses.replace(mm, sides={"right": side})
    g = segment_frames(apply_marker_map(trial.markers, constructed_map, "right"))
    constructed = _max_relative_rotation_deg(g["rearfoot"], g["midfoot_2"])
    assert measured > 5 * MIN_ANGLE_RANGE_DEG and constructed < MIN_ANGLE_RANGE_DEG, (measured, constructed)
    assert set(MIDFOOT) <= set(rigid_joints(side, BODY_FRAME))
    reha = read_trial(REHA / "2014001_C1_01.c3d")
    h = segment_frames(apply_marker_map(reha.markers, load_marker_map("rehazenter_2014001"), "right"))
    assert _max_relative_rotation_deg(h["rearfoot"], h["midfoot_2"]) < MIN_ANGLE_RANGE_DEG


def test_an_angle_that_hardly_moves_is_not_measured():
    """With a marker set that can measure every joint, an angle spanning less than the floor
    over the trial is not measured (range_below_floor, its range in the reason, and a warning);
    one spanning more, or known in no frame, stays; a rigid joint is listed by its construction
    first, without a warning."""
    t = np.linspace(0.0, 2.0, 201)
    angles = np.radians(10.0 * np.sin(2 * np.pi * t))[:, None].repeat(7, axis=1)
    k = DOF_NAMES.index("leg_rotation")
    angles[:, k] = np.radians(0.4 * np.sin(2 * np.pi * t))  # spans 0.8 deg
    angles[:, DOF_NAMES.index("midfoot_rotation")] = np.nan
    chiba = load_marker_map("chiba_msfoot")
    nm = not_measured_joints(chiba.side("right"), BODY_FRAME, angles)
    assert list(nm) == ["leg_rotation"] and nm["leg_rotation"].code == RANGE_BELOW_FLOOR
    assert "0.8°" in nm["leg_rotation"].reason
    (w,) = not_measured_warnings(nm, "right", "x.c3d")
    assert w.code == "joint_not_measured" and "x.c3d: right leg_rotation" in w.message
    angles[:, k] = np.radians(0.6 * np.sin(2 * np.pi * t))  # 1.2 deg: measured
    assert not_measured_joints(chiba.side("right"), BODY_FRAME, angles) == {}
    reha = load_marker_map("rehazenter_2014001")
    nm = not_measured_joints(reha.side("right"), _body_frame(reha, "right"), np.zeros((5, 7)))
    assert list(nm) == list(DOF_NAMES)  # rigid ones by construction, the rest by their (zero) range
    assert [d for d, x in nm.items() if x.code == RANGE_BELOW_FLOOR] == [
        d for d in DOF_NAMES if d not in ("mtp_flexion", *MIDFOOT)]
    assert not_measured_warnings({d: x for d, x in nm.items() if x.code != RANGE_BELOW_FLOOR}, "right", "x") == []
    assert set(DOF_BODIES) == set(DOF_NAMES)
