"""Subject scaling of the leg-foot model (thesis chapter III, table 3.18; tables 4.2-4.4).

All lengths in metres, masses in kilograms, inertias in kg·m² about the centre of mass along
the segment's principal axes. Geometry is given in the *model frame* of the reference pose:
origin at the talocrural joint P8, x forward along the medial foot line, z up, y to the left
(medial for a right foot). In the reference pose every body frame coincides with the model
frame, so a body's local coordinates are its reference coordinates minus its centre of mass.
A left leg is the mirror image (y -> -y) of a right leg.

Readings of ambiguous places (MODEL-NOTES): inertia I = m·(r%·L)² (item 1); v3 normal to the
mid/fore-foot long axis (item 14); the massless talus link r_l (item 11, see ``TALUS_LINK``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from .conventions import SIDES
from .errors import InvalidSubjectError

Vec3 = NDArray[np.float64]

FOOT_TO_HEIGHT_RANGE: Final[tuple[float, float]] = (0.10, 0.20)
"""Plausible foot length / body height (adults ~0.15; children up to ~0.17)."""

MASS_RANGE_KG: Final[tuple[float, float]] = (2.0, 400.0)
HEIGHT_RANGE_M: Final[tuple[float, float]] = (0.4, 2.8)
FOOT_LENGTH_RANGE_M: Final[tuple[float, float]] = (0.05, 0.5)

SUBJECT_BOUNDS: Final[dict[str, tuple[tuple[float, float], str]]] = {
    "mass_kg": (MASS_RANGE_KG, "kg"), "height_m": (HEIGHT_RANGE_M, "m"), "foot_length_m": (FOOT_LENGTH_RANGE_M, "m")}
"""Bounds (inclusive) and unit of each subject number: what :func:`check_subject_value` accepts."""


@dataclass(frozen=True)
class SegmentTableRow:
    """One row of table 3.18, as fractions (not percent)."""

    length_fraction: float
    length_reference: str  # "foot_length" or "height"
    com_fraction: tuple[float, float, float]
    com_reference: str
    adjacent_joint: str
    mass_fraction: float
    gyration_fraction: tuple[float, float, float]


SEGMENT_TABLE: Final[dict[str, SegmentTableRow]] = {
    "toes": SegmentTableRow(0.27, "foot_length", (0.0996, 0.0, 0.0685), "foot_length", "mtp",
                            0.00289, (0.3029, 0.3029, 0.4284)),
    "midfoot": SegmentTableRow(0.33, "foot_length", (0.1485, 0.0, -0.0704), "foot_length", "midtarsal",
                               0.00676, (0.3981, 0.4118, 0.4370)),
    "rearfoot": SegmentTableRow(0.40, "foot_length", (0.0120, 0.0, -0.1431), "foot_length", "talocrural",
                                0.01014, (0.2194, 0.3421, 0.3428)),
    "leg": SegmentTableRow(0.24, "height", (0.0, 0.0, -0.1052), "height", "knee",
                           0.04943, (0.2711, 0.2531, 0.0860)),
}

# Table 4.2 / 4.3 vectors (fractions of foot length, leg: of height), right foot.
_S1 = (0.1704, 0.0, -0.0685)   # CM1 -> P1
_S2 = (-0.0996, 0.0, -0.0685)  # CM1 -> P2
_S3 = (0.1815, 0.0, -0.0704)   # CM2 -> P3
_S4 = (-0.1485, 0.0, 0.0704)   # CM2 -> P4
_S5 = (0.1540, 0.0, -0.0469)   # CM3 -> P5
_S6 = (-0.2460, 0.0, -0.1369)  # CM3 -> P6
_R3 = (0.0120, 0.0, -0.1431)   # P8 -> CM3
_S8 = (0.0, 0.0, -0.1377)      # CM4 -> P8 (height)
_S9 = (0.0, 0.0, 0.1052)       # CM4 -> P9 (height)

TALUS_LINK: Final[tuple[float, float, float]] = (-0.1806, -0.0293, -0.1554)
"""r_l, P8 -> P7, as fractions of foot length (right foot).

The thesis takes the massless link from Dul & Johnson (1985) without printing its numbers.
We use the talocrural-centre -> subtalar-centre offset of the Inman-axis ankle used by the
Delp/OpenSim lower-limb models (-48.8, -42.0 down, 7.9 lateral mm for a 0.27 m foot),
rotated into our axes: backward 18.1 %, lateral 2.9 %, down 15.5 % of foot length.
A static trial with markers M10/M11 replaces it (issue 3)."""

_DEG = math.pi / 180.0

POINT_NAMES: Final[dict[str, str]] = {
    "P1": "toe_tip",
    "P2": "mtp_toes",
    "P3": "mtp_midfoot",
    "P4": "midtarsal_midfoot",
    "P5": "midtarsal_rearfoot",
    "P6": "calcaneus",
    "P7": "talocalcaneal",
    "P8": "talocrural",
    "P9": "knee",
}

VECTOR_NAMES: Final[dict[str, str]] = {
    "v1": "mtp_axis_toes",
    "v2": "mtp_axis_midfoot",
    "v3": "midtarsal_vertical_axis",
    "v4": "midtarsal_horizontal_axis",
    "v5": "talocalcaneal_axis",
    "v6": "talocrural_axis",
    "v7": "leg_x",
    "v8": "leg_y",
    "v9": "toes_z",
    "v10": "midfoot_a_z",
    "v11": "midfoot_b_y",
    "v12": "leg_b_x",
}
"""v1-v9 as in MODEL-NOTES; v10-v12 are second unit vectors that make bodies 2, 3 and 6 basic
rigid bodies (two points, two non-coplanar vectors; MODEL-NOTES item 3)."""


@dataclass(frozen=True)
class Subject:
    """Who is measured. SI units."""

    mass_kg: float
    height_m: float
    foot_length_m: float
    side: str

    def __post_init__(self) -> None:
        validate_subject(self.mass_kg, self.height_m, self.foot_length_m, self.side)


@dataclass(frozen=True)
class Segment:
    """One anatomical segment (table 3.18)."""

    name: str
    length_m: float
    mass_kg: float
    com_m: Vec3
    """Centre of mass relative to ``adjacent_joint``, segment frame, m."""
    adjacent_joint: str
    inertia_kgm2: Vec3
    """Principal inertias about the centre of mass (x, y, z), kg·m²."""


@dataclass(frozen=True)
class Body:
    """One rigid body of the multibody model (split segments carry half mass and inertia)."""

    index: int
    name: str
    segment: str
    mass_kg: float
    inertia_kgm2: Vec3
    com_m: Vec3
    """Centre of mass in the model frame of the reference pose, m."""
    points: tuple[str, ...]
    vectors: tuple[str, ...]
    inertia_axes: Vec3 | None = None
    """Principal axes (3 x 3, columns) of ``inertia_kgm2`` in the model frame; None: the
    model frame's own axes (the theoretical model)."""

    def inertia_tensor(self) -> NDArray[np.float64]:
        """Inertia tensor about the centre of mass in the model frame, kg·m²."""
        d = np.diag(self.inertia_kgm2)
        return d if self.inertia_axes is None else self.inertia_axes @ d @ self.inertia_axes.T


@dataclass(frozen=True)
class Anthropometry:
    """A scaled subject: segments, bodies, reference points and unit vectors."""

    subject: Subject
    segments: dict[str, Segment]
    bodies: tuple[Body, ...]
    points: dict[str, Vec3]
    """P1..P9 in the model frame of the reference pose, m."""
    vectors: dict[str, Vec3]
    """v1..v12 unit vectors in the model frame of the reference pose."""
    notes: tuple[str, ...] = field(default=())

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(f"no body named {name!r}; bodies are {[b.name for b in self.bodies]}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (units in the key names)."""
        s = self.subject
        return {
            "subject": {"mass_kg": s.mass_kg, "height_m": s.height_m,
                        "foot_length_m": s.foot_length_m, "side": s.side},
            "segments": {
                name: {"length_m": seg.length_m, "mass_kg": seg.mass_kg,
                       "com_m": seg.com_m.tolist(), "com_relative_to": seg.adjacent_joint,
                       "inertia_kgm2": seg.inertia_kgm2.tolist()}
                for name, seg in self.segments.items()
            },
            "bodies": [
                {"index": b.index, "name": b.name, "segment": b.segment, "mass_kg": b.mass_kg,
                 "inertia_kgm2": b.inertia_kgm2.tolist(), "com_model_frame_m": b.com_m.tolist(),
                 "points_local_m": {p: (self.points[p] - b.com_m).tolist() for p in b.points},
                 "vectors_local": {v: self.vectors[v].tolist() for v in b.vectors}}
                for b in self.bodies
            ],
            "points": {p: {"name": POINT_NAMES[p], "model_frame_m": xyz.tolist()}
                       for p, xyz in self.points.items()},
            "vectors": {v: {"name": VECTOR_NAMES[v], "model_frame": xyz.tolist()}
                        for v, xyz in self.vectors.items()},
            "frame": "model frame of the reference pose: origin talocrural joint P8, x forward, "
                     "z up, y left; body-local frames coincide with it in that pose",
            "notes": list(self.notes),
        }


def _finite_positive(argument: str, value: float, unit: str, bounds: tuple[float, float]) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidSubjectError(argument, f"expected a number in {unit}, got {value!r}") from None
    lo, hi = bounds
    if not math.isfinite(v) or v <= 0.0:
        raise InvalidSubjectError(argument, f"expected a finite positive value in {unit} ({lo} to {hi} {unit}), "
                                            f"got {value!r}")
    if not lo <= v <= hi:
        raise InvalidSubjectError(argument, f"expected {lo} to {hi} {unit}, got {v:g} {unit}"
                                  + (" (was it given in other units?)" if v > hi else ""))
    return v


def check_subject_value(argument: str, value: float) -> float:
    """``value`` as a float if it is finite, positive and within ``SUBJECT_BOUNDS[argument]``
    (mass_kg, height_m, foot_length_m), else InvalidSubjectError naming ``argument``."""
    bounds, unit = SUBJECT_BOUNDS[argument]
    return _finite_positive(argument, value, unit, bounds)


def validate_subject(mass_kg: float, height_m: float, foot_length_m: float, side: str) -> None:
    """Refuse implausible subject parameters with a message that names the argument."""
    check_subject_value("mass_kg", mass_kg)
    h = check_subject_value("height_m", height_m)
    f = check_subject_value("foot_length_m", foot_length_m)
    lo, hi = FOOT_TO_HEIGHT_RANGE
    if not lo <= f / h <= hi:
        raise InvalidSubjectError(
            "foot_length_m",
            f"a {f:g} m foot is implausible for a height of {h:g} m (foot/height = {f / h:.3f}, "
            f"expected {lo} to {hi})")
    if side not in SIDES:
        raise InvalidSubjectError("side", f"expected one of {SIDES}, got {side!r}")


def _unit(v: NDArray[np.float64]) -> Vec3:
    return v / np.linalg.norm(v)


def scale_subject(mass_kg: float, height_m: float, foot_length_m: float, side: str) -> Anthropometry:
    """Scale the model to a subject (table 3.18, tables 4.2-4.4)."""
    subject = Subject(float(mass_kg), float(height_m), float(foot_length_m), side)
    lf, hb, mb = subject.foot_length_m, subject.height_m, subject.mass_kg
    ref = {"foot_length": lf, "height": hb}

    segments: dict[str, Segment] = {}
    for name, row in SEGMENT_TABLE.items():
        length = row.length_fraction * ref[row.length_reference]
        mass = row.mass_fraction * mb
        com = np.array(row.com_fraction) * ref[row.com_reference]
        inertia = mass * (np.array(row.gyration_fraction) * length) ** 2
        segments[name] = Segment(name, length, mass, com, row.adjacent_joint, inertia)

    f = lambda t: np.array(t, dtype=float) * lf  # noqa: E731 - foot fraction -> m
    h = lambda t: np.array(t, dtype=float) * hb  # noqa: E731 - height fraction -> m
    p8 = np.zeros(3)
    cm3 = p8 + f(_R3)
    p5 = cm3 + f(_S5)
    p4 = p5.copy()
    cm2 = p4 - f(_S4)
    p3 = cm2 + f(_S3)
    p2 = p3.copy()
    cm1 = p2 - f(_S2)
    p1 = cm1 + f(_S1)
    p6 = cm3 + f(_S6)
    p7 = p8 + f(TALUS_LINK)
    cm4 = p8 - h(_S8)
    p9 = cm4 + h(_S9)
    points = {"P1": p1, "P2": p2, "P3": p3, "P4": p4, "P5": p5, "P6": p6, "P7": p7, "P8": p8, "P9": p9}

    s18, c18 = math.sin(18 * _DEG), math.cos(18 * _DEG)
    v1 = np.array([-s18, -c18, 0.0])
    v4 = np.array([0.0, -1.0, 0.0])
    v5 = np.array([math.cos(35.3 * _DEG) * math.cos(19.8 * _DEG),
                   math.cos(35.3 * _DEG) * math.sin(19.8 * _DEG), math.sin(35.3 * _DEG)])
    v6 = np.array([-math.sin(6 * _DEG) * math.cos(8 * _DEG),
                   -math.cos(6 * _DEG) * math.cos(8 * _DEG), -math.sin(8 * _DEG)])
    x_midfoot = _unit(p3 - p4)
    z_leg = _unit(p9 - p8)
    v3 = _unit(np.cross(v4, x_midfoot))   # z_MFFF2 = v_midtarsal x x_MFFF2 (MODEL-NOTES 14)
    vectors = {
        "v1": v1, "v2": v1.copy(), "v3": v3,
        "v4": v4, "v5": _unit(v5), "v6": _unit(v6),
        "v7": np.array([1.0, 0.0, 0.0]), "v8": np.array([0.0, 1.0, 0.0]),
        "v9": _unit(np.cross(v1, _unit(p1 - p2))),  # z_Toes = v_MTP x x_Toes
        "v10": _unit(np.cross(v1, x_midfoot)),      # z_MFFF1 = v_MTP x x_MFFF1
        "v11": _unit(np.cross(v3, x_midfoot)), "v12": _unit(np.cross(z_leg, v6)),
    }

    seg = segments
    half = lambda s: (seg[s].mass_kg / 2.0, seg[s].inertia_kgm2 / 2.0)  # noqa: E731
    m2, i2 = half("midfoot")
    m5, i5 = half("leg")
    bodies = (
        Body(1, "toes", "toes", seg["toes"].mass_kg, seg["toes"].inertia_kgm2, cm1, ("P1", "P2"), ("v1", "v9")),
        Body(2, "midfoot_a", "midfoot", m2, i2, cm2, ("P3", "P4"), ("v2", "v10")),
        Body(3, "midfoot_b", "midfoot", m2, i2, cm2.copy(), ("P3", "P4"), ("v3", "v11")),
        Body(4, "rearfoot", "rearfoot", seg["rearfoot"].mass_kg, seg["rearfoot"].inertia_kgm2, cm3,
             ("P5", "P6", "P7"), ("v4", "v5")),
        Body(5, "leg_a", "leg", m5, i5, cm4, ("P8", "P9"), ("v7", "v8")),
        Body(6, "leg_b", "leg", m5, i5, cm4.copy(), ("P8", "P9"), ("v6", "v12")),
    )
    notes = (
        "inertia I = m*(r%*L)^2 (MODEL-NOTES 1)",
        "leg length_m is table 3.18 (24% of height); the knee point uses table 4.3 (24.29%)",
        "talus link r_l from the Inman-axis ankle of the Delp/OpenSim models (see TALUS_LINK)",
        "v3 normal to the mid/fore-foot long axis P4->P3 (MODEL-NOTES 14)",
        "v10-v12 complete bodies 2, 3, 6 as basic rigid bodies (MODEL-NOTES 3)",
    )
    anth = Anthropometry(subject, segments, bodies, points, vectors, notes)
    return mirror_if_left(anth)


def mirror_if_left(anth: Anthropometry) -> Anthropometry:
    """A left leg is the mirror image (y -> -y) of the right leg's geometry."""
    if anth.subject.side == "right":
        return anth
    m = np.array([1.0, -1.0, 1.0])
    segments = {k: Segment(s.name, s.length_m, s.mass_kg, s.com_m * m, s.adjacent_joint, s.inertia_kgm2)
                for k, s in anth.segments.items()}
    bodies = tuple(Body(b.index, b.name, b.segment, b.mass_kg, b.inertia_kgm2, b.com_m * m, b.points, b.vectors)
                   for b in anth.bodies)
    return Anthropometry(anth.subject, segments, bodies,
                         {k: v * m for k, v in anth.points.items()},
                         {k: v * m for k, v in anth.vectors.items()},
                         anth.notes + ("left leg: mirror image (y -> -y) of the right",))
