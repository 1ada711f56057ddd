"""Subject calibration: the model's geometry from a marker pose (thesis tables 5.2, 5.4).

The reference pose of the subject's model is a measured pose: the static trial's mean marker
positions, or, without a static trial, a quiet frame of the walking trial (the stance frame in
which the foot markers move least). In that pose every joint angle is zero; angles and moments
are measured from it. Points and axes come from the markers (table 5.4):

=========  ==========================================  ==========================================
item       from markers                                 without the markers
=========  ==========================================  ==========================================
P9, P8     knee centre (M12+M13)/2, ankle centre (M7+M8)/2
P5 = P4    midtarsal centre (M5+M6)/2
P6         M9 (posterior calcaneus)
P3 = P2    MTP centre (M3+M4)/2
P1         P2 + toes length (27 % foot length) along x_Toes  (x_MFFF1 without toe markers)
P7, v5     (M10+M11)/2, M10 - M11 (static trial)         talus link and axis of table 4.4 / TALUS_LINK
v6         malleolar axis M8 - M7
v4         rear-foot lateral axis (-side * y_RF)
v3, v10    z of MFFF2, z of MFFF1
v1 = v2    MTP axis M4 - M3
v9         z of the toes frame                           z of MFFF1 (toes rigid with the fore-foot)
v7, v8     x, y of the leg frame (the knee drivers)
=========  ==========================================  ==========================================

Masses and inertias come from table 3.18 (body mass, height, foot length); centres of mass are
placed from the measured joints: toes and rear-foot by the table's offsets in their frames, the
mid/fore-foot at the middle of P4-P3 (the thesis's assumption), the leg along the knee-ankle line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .anthropometry import TALUS_LINK, Anthropometry, Body, Segment, Subject, scale_subject
from .conventions import side_sign
from .errors import LegfootError
from .protocol import ProtocolMarkers, segment_frames

if TYPE_CHECKING:
    from .guards import InputWarning  # guards imports this module

Array = NDArray[np.float64]

BODY_FRAME: dict[str, str] = {
    "toes": "toes", "midfoot_a": "midfoot_1", "midfoot_b": "midfoot_2", "rearfoot": "rearfoot",
    "leg_a": "leg", "leg_b": "leg_malleoli",
}
"""Marker frame (table 5.2) that carries each body."""

ANGLE_ZERO_POSE = "reference pose"
"""Joint angles are zero in the static trial's mean pose."""
ANGLE_ZERO_FRAMES = "segment marker frames"
"""Joint angles are zero where adjacent segments' marker frames (table 5.2) are aligned: the
reference without a static trial (no frame of the walk is taken as neutral)."""

REQUIRED_MARKERS = ("M3", "M4", "M5", "M6", "M7", "M8", "M9", "M12", "M13")


class CalibrationError(LegfootError, ValueError):
    """The markers cannot define the subject's model (names the missing markers or frames)."""


@dataclass
class Calibration:
    """A subject's model geometry and what it was made from."""

    anthropometry: Anthropometry
    reference_frames: dict[str, Array]
    """Marker frames (3 x 3) of the segments in the reference pose (lab axes)."""
    body_frame: dict[str, str]
    """Body -> marker frame that carries it (toes -> midfoot_1 without toe markers)."""
    reference: str
    """Which pose is the reference (static trial, or frame k of the walking trial)."""
    measured: list[str] = field(default_factory=list)
    assumed: list[str] = field(default_factory=list)
    markers: dict[str, str] = field(default_factory=dict)
    """Protocol marker -> provenance (measured / constructed)."""
    reference_markers_m: dict[str, Array] = field(default_factory=dict)
    """Protocol marker -> its position (3,) m in the reference pose (lab frame)."""
    angle_zero: str = ANGLE_ZERO_POSE
    """Where the joint angles are zero: ``ANGLE_ZERO_POSE`` (the reference pose, a static trial)
    or ``ANGLE_ZERO_FRAMES`` (adjacent segments' marker frames aligned: no static trial)."""

    warnings: list[InputWarning] = field(default_factory=list)
    """``guards.InputWarning`` findings about the inputs the calibration was made from."""

    @property
    def sole_heights_m(self) -> dict[str, float]:
        """Height (m) of each sole marker in the reference pose, when that pose is a static
        trial (the floor under the foot for ``contact.planted``); {} otherwise."""
        if self.angle_zero != ANGLE_ZERO_POSE:
            return {}
        return {m: float(p[2]) for m, p in self.reference_markers_m.items()
                if m in ("M1", "M2", "M3", "M4", "M5", "M6", "M9") and np.all(np.isfinite(p))}

    def to_dict(self) -> dict[str, Any]:
        """A JSON/YAML-ready record: subject, geometry, and what was measured vs. assumed."""
        return {
            "subject": self.anthropometry.to_dict()["subject"],
            "reference_pose": self.reference,
            "angle_zero": self.angle_zero,
            "measured": self.measured,
            "assumed": self.assumed,
            "markers": self.markers,
            "points_m": {k: v.tolist() for k, v in self.anthropometry.points.items()},
            "vectors": {k: v.tolist() for k, v in self.anthropometry.vectors.items()},
            "reference_frames": {k: v.tolist() for k, v in self.reference_frames.items()},
            "body_frame": self.body_frame,
            "notes": list(self.anthropometry.notes),
        }


def _unit(v: Array) -> Array:
    return v / np.linalg.norm(v)


def quiet_frame(pm: ProtocolMarkers) -> int:
    """The frame in which the foot markers (M9, M3, M4) move least among frames where every
    required marker is visible: a foot-flat stance frame of a walking trial."""
    have = [m for m in REQUIRED_MARKERS if m in pm.positions]
    ok = np.all(np.isfinite(np.stack([pm.positions[m] for m in have], axis=1)).reshape(len(pm.time_s), -1), axis=1)
    speed = np.zeros(len(pm.time_s))
    for m in ("M9", "M3", "M4"):
        if m in pm.positions:
            speed += np.linalg.norm(np.gradient(pm.positions[m], axis=0), axis=1)
    speed[~ok | ~np.isfinite(speed)] = np.inf
    if not np.isfinite(speed).any():
        raise CalibrationError(f"no frame has all of {list(have)} visible")
    return int(np.argmin(speed))


def reference_pose(pm: ProtocolMarkers, frame: int | None) -> dict[str, Array]:
    """Marker positions of the reference pose: a given frame, or the mean over all frames
    (a static trial)."""
    if frame is None:
        return {m: np.nanmean(p, axis=0) for m, p in pm.positions.items()}
    return {m: p[frame].copy() for m, p in pm.positions.items()}


def calibrate(pm: ProtocolMarkers, *, mass_kg: float, height_m: float, foot_length_m: float | None = None,
              static: bool = True, frame: int | None = None, source: str = "") -> Calibration:
    """The subject's model from one marker pose.

    ``static=True``: ``pm`` is a static trial and its mean pose is the reference. Otherwise the
    reference is ``frame`` of the walking trial (default: ``quiet_frame``)."""
    missing = [m for m in REQUIRED_MARKERS if m not in pm.positions]
    if missing:
        raise CalibrationError(f"calibration{' of ' + source if source else ''}: markers {missing} are needed "
                               f"(table 5.2 frames of the leg, rear-foot and mid/fore-foot); they are neither "
                               f"measured nor constructed by the marker map")
    if not static and frame is None:
        frame = quiet_frame(pm)
    pose = reference_pose(pm, None if static else frame)
    bad = [m for m in REQUIRED_MARKERS if not np.all(np.isfinite(pose[m]))]
    if bad:
        raise CalibrationError(f"calibration{' of ' + source if source else ''}: markers {bad} are not visible "
                               f"in the reference pose")
    single = ProtocolMarkers(pm.side, np.zeros(1), pm.rate_hz, {m: p[None, :] for m, p in pose.items()},
                             dict(pm.provenance))
    frames3 = {k: v[0] for k, v in segment_frames(single).items()}
    s = side_sign(pm.side)
    measured: list[str] = []
    assumed: list[str] = []

    ankle = 0.5 * (pose["M7"] + pose["M8"])
    knee = 0.5 * (pose["M12"] + pose["M13"])
    mid56 = 0.5 * (pose["M5"] + pose["M6"])
    mtp = 0.5 * (pose["M3"] + pose["M4"])
    heel = pose["M9"]
    has_toes = "toes" in frames3
    has_talus = all(m in pose and np.all(np.isfinite(pose[m])) for m in ("M10", "M11"))

    if foot_length_m is None:
        tip = pose["M1"] if "M1" in pose and np.all(np.isfinite(pose["M1"])) else None
        if tip is not None:
            foot_length_m = float(np.linalg.norm((tip - heel)[:2])) + 0.02  # markers sit ~1 cm off the skin ends
            measured.append(f"foot length {foot_length_m:.3f} m from M9-M1 (+2 cm for marker offsets)")
        else:
            foot_length_m = float(np.linalg.norm((mtp - heel)[:2])) / 0.73
            measured.append(f"foot length {foot_length_m:.3f} m from M9 to the MTP centre / 0.73 (table 3.10)")
    table = scale_subject(mass_kg, height_m, foot_length_m, pm.side)
    lf = table.subject.foot_length_m

    f_leg, f_mal, f_rf, f_mf1, f_mf2 = (frames3[k] for k in ("leg", "leg_malleoli", "rearfoot", "midfoot_1", "midfoot_2"))
    f_toes = frames3["toes"] if has_toes else f_mf1
    # thesis foot frame -> rear-foot marker frame (table 5.4: x_RF <-> P6->P5)
    th = scale_subject(mass_kg, height_m, lf, pm.side)
    x_th = _unit(th.points["P5"] - th.points["P6"])
    y_th = np.cross(np.array([0.0, 0.0, 1.0]), x_th)
    y_th = _unit(y_th)
    c_th = np.column_stack([x_th, y_th, np.cross(x_th, y_th)])  # rear-foot frame axes in thesis coordinates

    def from_thesis(v: Array) -> Array:
        return f_rf @ (c_th.T @ v)

    o = ankle
    points = {
        "P8": ankle - o,
        "P9": knee - o,
        "P5": mid56 - o,
        "P4": mid56 - o,
        "P6": heel - o,
        "P3": mtp - o,
        "P2": mtp - o,
    }
    points["P1"] = points["P2"] + 0.27 * lf * f_toes[:, 0]
    measured += ["knee centre P9 (M12, M13)", "ankle centre P8 (M7, M8)", "midtarsal centre P4/P5 (M5, M6)",
                 "calcaneus P6 (M9)", "MTP centre P2/P3 (M3, M4)", "talocrural axis v6 (M7, M8)",
                 "MTP axis v1/v2 (M3, M4)", "rear-foot frame (M5, M6, M9)", "mid/fore-foot frames (M3-M6)"]
    assumed.append("toe tip P1 at 27 % of the foot length along the toes' x axis (table 3.10)")
    if has_talus:
        points["P7"] = 0.5 * (pose["M10"] + pose["M11"]) - o
        v5 = _unit(pose["M10"] - pose["M11"])
        measured.append("talus link P7 and talocalcaneal axis v5 (M10, M11)")
    else:
        points["P7"] = points["P8"] + from_thesis(np.array(TALUS_LINK) * lf * np.array([1.0, s, 1.0]))
        v5 = from_thesis(th.vectors["v5"])
        assumed.append("talus link and talocalcaneal axis of the thesis (table 4.4; TALUS_LINK), no M10/M11")
    v6 = _unit(pose["M8"] - pose["M7"])
    v1 = _unit(pose["M4"] - pose["M3"])
    z_leg = _unit(points["P9"] - points["P8"])
    vectors = {
        "v1": v1, "v2": v1.copy(),
        "v3": f_mf2[:, 2].copy(),
        "v4": -s * f_rf[:, 1],
        "v5": v5,
        "v6": v6,
        "v7": f_leg[:, 0].copy(), "v8": f_leg[:, 1].copy(),
        "v9": f_toes[:, 2].copy(),
        "v10": f_mf1[:, 2].copy(),
        "v11": f_mf2[:, 1].copy(),
        "v12": s * _unit(np.cross(z_leg, v6)),  # forward on both legs (mirror images)
    }
    if not has_toes:
        assumed.append("no toe markers: toes rigid with the mid/fore-foot in the reference pose, MTP angle held at 0")

    # masses and inertias: table 3.18; centres of mass from the measured joints
    seg = table.segments
    com_toes = points["P2"] + f_toes @ (seg["toes"].com_m * np.array([1.0, s, 1.0]))
    com_mid = 0.5 * (points["P3"] + points["P4"])
    com_rear = points["P8"] + from_thesis(seg["rearfoot"].com_m * np.array([1.0, s, 1.0]))
    com_leg = points["P9"] - 0.1052 * table.subject.height_m * z_leg
    m_mid, m_leg = seg["midfoot"].mass_kg / 2, seg["leg"].mass_kg / 2
    rf_axes = f_rf @ c_th.T  # thesis axes -> lab: the rear-foot's principal axes
    bodies = (
        Body(1, "toes", "toes", seg["toes"].mass_kg, seg["toes"].inertia_kgm2, com_toes, ("P1", "P2"), ("v1", "v9"), f_toes.copy()),
        Body(2, "midfoot_a", "midfoot", m_mid, seg["midfoot"].inertia_kgm2 / 2, com_mid, ("P3", "P4"), ("v2", "v10"), f_mf1.copy()),
        Body(3, "midfoot_b", "midfoot", m_mid, seg["midfoot"].inertia_kgm2 / 2, com_mid.copy(), ("P3", "P4"), ("v3", "v11"), f_mf2.copy()),
        Body(4, "rearfoot", "rearfoot", seg["rearfoot"].mass_kg, seg["rearfoot"].inertia_kgm2, com_rear,
             ("P5", "P6", "P7"), ("v4", "v5"), rf_axes),
        Body(5, "leg_a", "leg", m_leg, seg["leg"].inertia_kgm2 / 2, com_leg, ("P8", "P9"), ("v7", "v8"), f_leg.copy()),
        Body(6, "leg_b", "leg", m_leg, seg["leg"].inertia_kgm2 / 2, com_leg.copy(), ("P8", "P9"), ("v6", "v12"), f_mal.copy()),
    )
    assumed += ["segment masses, inertias and centre-of-mass offsets of table 3.18 (mass, height, foot length)",
                "mid/fore-foot centre of mass at the middle of P4-P3 (thesis section 3.2.2)"]
    segments = {k: Segment(v.name, v.length_m, v.mass_kg, v.com_m, v.adjacent_joint, v.inertia_kgm2)
                for k, v in seg.items()}
    reference = ("static trial" + (f" {source}" if source else "") + " (mean pose)") if static else \
        (f"frame {frame} of {source or 'the walking trial'} (quiet stance frame; no static trial)")
    notes = (f"reference pose: {reference}; joint angles are zero there",
             "model frame: lab axes of the reference pose, origin at the ankle centre P8")
    anth = Anthropometry(Subject(table.subject.mass_kg, table.subject.height_m, lf, pm.side), segments, bodies,
                         points, vectors, notes)
    _check_geometry(anth, source)
    body_frame = dict(BODY_FRAME)
    if not has_toes:
        body_frame["toes"] = "midfoot_1"
    ref_frames = {k: v for k, v in frames3.items() if not k.endswith("_origin")}
    return Calibration(anth, ref_frames, body_frame, reference, measured, assumed, dict(pm.provenance),
                       {m: np.asarray(p, dtype=float).copy() for m, p in pose.items()},
                       ANGLE_ZERO_POSE if static else ANGLE_ZERO_FRAMES)


def _check_geometry(anth: Anthropometry, source: str) -> None:
    """Refuse a geometry that cannot be a leg (markers swapped or mislabelled)."""
    p = anth.points
    where = f" ({source})" if source else ""
    leg = float(np.linalg.norm(p["P9"] - p["P8"]))
    h = anth.subject.height_m
    if not 0.15 * h < leg < 0.35 * h:
        raise CalibrationError(f"knee-ankle distance {leg:.3f} m is implausible for a height of {h:.2f} m{where}: "
                               f"expected 15-35 % of the height; check M7, M8, M12, M13")
    foot = float(np.linalg.norm(p["P3"] - p["P6"]))
    if not 0.3 * anth.subject.foot_length_m < foot < 1.0 * anth.subject.foot_length_m:
        raise CalibrationError(f"heel to MTP distance {foot:.3f} m is implausible for a {anth.subject.foot_length_m:.3f} m "
                               f"foot{where}; check M3, M4, M9")
    angle = math.degrees(math.acos(np.clip(anth.vectors["v6"] @ anth.vectors["v7"], -1, 1)))
    if not 45.0 < angle < 135.0:
        raise CalibrationError(f"malleolar axis makes {angle:.0f} deg with the leg's x axis{where}: expected about 90; "
                               f"check the medial/lateral malleolus and knee markers and the side")
