"""The bundled sample: a synthetic walking trial that the model makes itself (``legfoot synth``).

Both legs walk on a Z-up lab floor (z = 0) in +x: the right leg at y = -0.1 m, the left leg,
the mirror image (``scale_subject(..., 'left')``), at y = +0.1 m and half a gait cycle later.
Every frame is the model's own forward kinematics of

* the seven joint angles of the built-in synthetic walk (``core.synthetic``: periodic splines
  through gait-like key points, the talocrural angle = shank lean + foot pitch) and its shank
  lean about the lab's lateral axis;
  with two changes to the talocrural angle that make the foot meet the floor as a walking
  foot does: 12 deg more dorsiflexion around heel strike (about 20 deg of foot pitch; the
  curves have 8), and in stance the angle that keeps the foot flat from 12 % to 40 % of the
  cycle and then lifts the heel smoothly into the curves' push-off at toe-off
  (``imposed_joint_angles`` gives the angles imposed, the truth);
* an ankle (P8) path that keeps the sole on the floor in stance: the ankle height puts the
  lowest of seven sole points (heel centre and edges, MTP centre, metatarsal heads I and V,
  toe tip; 12 mm of soft tissue below the model's points for a 0.27 m foot) on the floor by a
  soft minimum (at most ~2 mm of air under a flat foot), and horizontally the foot rolls over
  the heel, then the MTP joint, then the toe tip without sliding. In swing a quintic Hermite
  curve (position, velocity and acceleration matched at toe-off and at the next heel strike)
  plus a lift (5 cm at most, falling ever faster until a brisk landing) carries the ankle one
  stride on. The path is C², the sole never goes below the floor, and the foot-velocity
  algorithm finds the contacts within a few tens of ms of the force plates.

Markers M1..M13 (thesis table 5.1) are fixed in the model's bodies at offsets from the model's
points, chosen so that the table 5.4 calibration of ``legfoot process`` rebuilds the model's
own joints and axes (:data:`MARKER_PLACEMENT`): the malleoli M7/M8 3.5 cm either side of P8
along the talocrural axis v6, the tibial/fibular heads M12/M13 either side of the knee P9, M9
behind and above the calcaneus P6, M5/M6 either side of the midtarsal joint P4 along v4,
M3/M4 either side of the MTP joint P3 along v1, M1 on the medial hallux, M2 on the second toe,
and, in the static trial only, M10/M11 on the talocalcaneal axis v5 either side of P7. Optical
noise (0.3 mm Gaussian, seeded) is added and a few short gaps (:data:`GAPS`) exercise gap
filling. Labels are ``R_M1``.. / ``L_M1``.. (``config/markers/legfoot_synthetic.yaml``).

Two 0.6 x 0.4 m force plates lie in the walkway: plate 1 under one right stance in the middle
of the trial, plate 2 under the next left stance. Each plate records, at ``plate_rate_hz``, the
ground reaction of the foot on it (the synthetic walk's double hump, ~1.13 body weight, braking
then propulsion, a medial component and a free moment), its centre of pressure on the plate
surface rolling from the heel over the MTP joint towards the toe tip, and zero elsewhere.

Everything is deterministic: the same arguments give the same files, byte for byte (fixed
stamps from :data:`START_NS`, seeded noise, a fixed QTM TIME_STAMP).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from os import PathLike
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from legfoot_ros import wire
from legfoot_ros.core.anthropometry import scale_subject
from legfoot_ros.core.conventions import DOF_NAMES, side_sign
from legfoot_ros.core.dynamics import ExternalLoad, TrialResult
from legfoot_ros.core.kinematics import DriverSample
from legfoot_ros.core.model import BODY_STRUCTURE, FRAME_NAMES, LegFootModel
from legfoot_ros.core.synthetic import ANGLE_KEYS, FOOT_PITCH_KEYS, SHANK_KEYS, STANCE_FRACTION, _periodic
from legfoot_ros.core.trial import ForcePlateData, MarkerData, Trial, TrialEvent

Array = NDArray[np.float64]

CYCLE_S: Final = 1.1
"""Gait cycle of the synthetic walk, s (``core.synthetic``)."""
PHASE_OFFSET: Final[dict[str, float]] = {"right": 0.0, "left": 0.5}
"""Gait phase of each leg at t = 0: the right heel strikes at t = 0, the left half a cycle later."""
LEG_Y_M: Final[dict[str, float]] = {"right": -0.1, "left": 0.1}
"""Lateral position of each foot's line of progression (lab y), m."""
PLATE_SIZE_M: Final = (0.6, 0.4)
"""Force plate length (along the walkway, x) and width (y), m."""
NOISE_SD_M: Final = 0.0003
"""Optical noise, standard deviation per coordinate, m."""
SOLE_PAD_M: Final = 0.012
"""Soft tissue under the model's sole points (heel, MTP, toe tip), m for a 0.27 m foot."""
CONTACT_SOFTNESS_M: Final = 0.001
"""Length scale of the soft minimum that sets the stance ankle height, m."""
SWING_LIFT_M: Final = 0.05
"""Largest ankle lift added to the swing curve, m (``_swing_lift``)."""
SWING_RISE: Final = 0.4
"""Fraction of the swing over which the lift rises (then it falls ever faster)."""
SWING_LANDING: Final = 0.08
"""Fraction of the swing over which the falling foot is brought to rest on the heel."""
START_NS: Final = 1_767_225_600 * 10**9
"""Stamp of the sample's first frame (2026-01-01T00:00:00Z), ns; every stamp is this plus the
sample time, so a regenerated recording is identical."""
QTM_TIME_STAMP: Final = "2026-01-01, 00:00:00.000"
"""TIME_STAMP written into the QTM files instead of the time of writing."""
GRAVITY: Final = 9.81
TALOCRURAL: Final = DOF_NAMES.index("talocrural_flexion")
STRIKE_DORSIFLEXION_DEG: Final = 12.0
"""Extra talocrural dorsiflexion at heel strike: the curves' foot meets the floor at 8 deg of
pitch, a walking foot at about 20 deg. It fades in during mid-swing (STRIKE_RAMP, phases
relative to heel strike) and out from just before heel strike through the loading response
(STRIKE_FALL), so that the toes are already coming down when the heel lands."""
STRIKE_RAMP: Final = (-0.30, -0.12)
STRIKE_FALL: Final = (-0.06, 0.10)
FLAT_PHASES: Final = (0.0, 0.12, 0.40)
"""Gait phases of the stance: the foot rotates down onto the floor from the heel between the
first two (the curves' heel-strike pitch fading out), is flat until the third, then the heel
rises to meet the curves' push-off at toe-off."""

DYNAMIC_MARKERS: Final[tuple[str, ...]] = ("M1", "M2", "M3", "M4", "M5", "M6", "M7", "M8", "M9", "M12", "M13")
STATIC_MARKERS: Final[tuple[str, ...]] = tuple(f"M{i}" for i in range(1, 14))

MARKER_PLACEMENT: Final[dict[str, tuple[str, str]]] = {
    "M1": ("toes", "medial aspect of the hallux: P1 + (-30, +18 medial, +14) mm"),
    "M2": ("toes", "top of the second toe: P2 + (+40, -15 lateral, +22) mm"),
    "M3": ("midfoot_a", "medial head of metatarsal I: P3 - 45 mm * v1"),
    "M4": ("midfoot_a", "lateral head of metatarsal V: P3 + 45 mm * v1"),
    "M5": ("rearfoot", "navicular, medial of the midtarsal joint: P4 - 35 mm * v4"),
    "M6": ("rearfoot", "cuboid, lateral of the midtarsal joint: P4 + 35 mm * v4"),
    "M7": ("leg_b", "medial malleolus: P8 - 35 mm * v6"),
    "M8": ("leg_b", "lateral malleolus: P8 + 35 mm * v6"),
    "M9": ("rearfoot", "posterior calcaneus: P6 + (-8, 0, +25) mm"),
    "M10": ("rearfoot", "super-medial talus (static only): P7 + 50 mm * v5"),
    "M11": ("rearfoot", "postero-lateral heel (static only): P7 - 50 mm * v5"),
    "M12": ("leg_a", "medial tibial head: P9 + (+10, +45 medial, -20) mm"),
    "M13": ("leg_a", "lateral fibular head: P9 + (-10, -45 lateral, -20) mm"),
}
"""Protocol marker -> (body it is fixed in, placement in the reference pose of a right leg; foot
offsets scale with foot length / 0.27 m, knee offsets with height / 1.87 m; a left leg is the
mirror image). Pairs straddle the model's joint centres along its own axes, so the calibration's
joint centres and axes (table 5.4) are the model's."""

GAPS: Final[tuple[tuple[str, str, float, int], ...]] = (("right", "M8", 0.30, 6), ("left", "M9", 0.75, 4))
"""Occlusions: (leg, marker, gait phase of the leg's force-plate cycle where the gap starts,
frames). The R_M8 gap (in the plate stance) is filled rigidly from the leg markers, the L_M9
gap (in swing) by a spline."""

_FRAME_INDEX = {name: i for i, name in enumerate(FRAME_NAMES)}
_SLOT_INDEX = {name: i for i, name in enumerate(("P1", "P2", "P3", "P4", "P5", "P6", "P7", "P8", "P9"))}


# ----------------------------------------------------------------------------------- gait curves

def gait_curves(phase: Array) -> tuple[Array, Array]:
    """Base anatomical joint angles (n, 7) rad (``DOF_NAMES`` order) and shank lean (n,) rad
    (knee forward of the ankle +) at gait phases in [0, 1): the curves of ``core.synthetic``,
    with :data:`STRIKE_DORSIFLEXION_DEG` more talocrural dorsiflexion around heel strike. The
    legs add their stance correction (``_Leg.curves``)."""
    phase = np.asarray(phase, dtype=float)
    angles = np.zeros(phase.shape + (7,))
    lean = _periodic(SHANK_KEYS)(phase)
    for k, name in enumerate(DOF_NAMES):
        if name == "talocrural_flexion":
            d = (phase + 0.5) % 1.0 - 0.5  # phase from heel strike, in [-0.5, 0.5)
            (r0, r1), (f0, f1) = STRIKE_RAMP, STRIKE_FALL
            bump = math.radians(STRIKE_DORSIFLEXION_DEG) * _smoothstep((d - r0) / (r1 - r0)) \
                * (1.0 - _smoothstep((d - f0) / (f1 - f0)))
            angles[..., k] = lean + _periodic(FOOT_PITCH_KEYS)(phase) + bump
        else:
            angles[..., k] = _periodic(ANGLE_KEYS[name])(phase)
    return angles, lean


def gait_phase(time_s: Array, side: str, cycle_s: float = CYCLE_S) -> tuple[Array, Array]:
    """(phase in [0, 1), cycle index) of a leg at times ``time_s``; cycle k starts with that
    leg's heel strike k."""
    phi = np.asarray(time_s, dtype=float) / cycle_s + PHASE_OFFSET[side]
    k = np.floor(phi + 1e-12)
    return np.clip(phi - k, 0.0, None), k.astype(int)


def imposed_joint_angles(time_s: Array, side: str = "right", *, mass_kg: float = 87.0, height_m: float = 1.87,
                         foot_length_m: float = 0.27) -> Array:
    """The joint angles (n, 7) rad that the synthetic trial imposes on a leg at ``time_s``: the
    truth that ``legfoot process`` should recover (zero in the static trial's pose)."""
    leg = _legs(mass_kg, height_m, foot_length_m, 1.3, CYCLE_S)[side]
    return leg.curves(gait_phase(time_s, side, CYCLE_S)[0])[0]


def _smoothstep(u: Array) -> Array:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u * u)


def _swing_lift(s: Array) -> Array:
    """Lift (m) added to the ankle height over the swing, s from toe-off (0) to heel strike (1):
    up during the first SWING_RISE, then down ever faster (a concave fall) until the landing
    brakes it over the last SWING_LANDING, as a walking foot does (its vertical speed is
    largest just before heel strike, where the foot-velocity algorithm puts the contact). Zero,
    with its first two derivatives, at both ends."""
    def shape(x: Array) -> Array:
        return _smoothstep(x / SWING_RISE) * (1.0 - x) * (1.0 + x) * (1.0 - np.exp(-((1.0 - x) / SWING_LANDING) ** 2))
    peak = shape(np.linspace(0.0, 1.0, 2001)).max()
    return SWING_LIFT_M * shape(s) / peak


def _hermite5(s: Array, p0: Array, v0: Array, a0: Array, p1: Array, v1: Array, a1: Array) -> Array:
    """Quintic Hermite curve on s in [0, 1] matching value, first and second derivative (d/ds)
    at both ends; the boundary arrays are (n, 3)."""
    s = s[:, None]
    s2, s3, s4, s5 = s * s, s**3, s**4, s**5
    return ((1 - 10 * s3 + 15 * s4 - 6 * s5) * p0 + (s - 6 * s3 + 8 * s4 - 3 * s5) * v0
            + (0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5) * a0 + (0.5 * s3 - s4 + 0.5 * s5) * a1
            + (-4 * s3 + 7 * s4 - 3 * s5) * v1 + (10 * s3 - 15 * s4 + 6 * s5) * p1)


# ------------------------------------------------------------------------------------------ legs

def _marker_reference(model: LegFootModel) -> dict[str, tuple[str, Array]]:
    """Protocol marker -> (body, position in the model frame of the reference pose)."""
    anth = model.anthropometry
    p, v = anth.points, anth.vectors
    s = side_sign(anth.subject.side)
    kf = anth.subject.foot_length_m / 0.27
    kh = anth.subject.height_m / 1.87
    mirror = np.array([1.0, s, 1.0])

    def off(x: float, y: float, z: float, k: float) -> Array:
        return np.array([x, y, z]) * 1e-3 * k * mirror

    pos = {
        "M1": p["P1"] + off(-30, 18, 14, kf),
        "M2": p["P2"] + off(40, -15, 22, kf),
        "M3": p["P3"] - 0.045 * kf * v["v1"],
        "M4": p["P3"] + 0.045 * kf * v["v1"],
        "M5": p["P4"] - 0.035 * kf * v["v4"],
        "M6": p["P4"] + 0.035 * kf * v["v4"],
        "M7": p["P8"] - 0.035 * kf * v["v6"],
        "M8": p["P8"] + 0.035 * kf * v["v6"],
        "M9": p["P6"] + off(-8, 0, 25, kf),
        "M10": p["P7"] + 0.05 * kf * v["v5"],
        "M11": p["P7"] - 0.05 * kf * v["v5"],
        "M12": p["P9"] + off(10, 45, -20, kh),
        "M13": p["P9"] + off(-10, -45, -20, kh),
    }
    return {m: (MARKER_PLACEMENT[m][0], pos[m]) for m in STATIC_MARKERS}


def _sole_reference(model: LegFootModel) -> list[tuple[str, Array]]:
    """Floor-contact points of the sole (body, reference position): heel centre, MTP centre and
    toe tip first (the COP path), then the heel edges and the metatarsal heads I and V. All lie
    in the plane ``SOLE_PAD_M`` below P3 (the lowest model point of a flat foot)."""
    anth = model.anthropometry
    p, v = anth.points, anth.vectors
    kf = anth.subject.foot_length_m / 0.27
    floor = p["P3"][2] - SOLE_PAD_M * kf
    heel = np.array([p["P6"][0], p["P6"][1], floor])
    lat = np.array([0.0, 0.02 * kf * -side_sign(anth.subject.side), 0.0])
    mtp = p["P3"] - np.array([0.0, 0.0, SOLE_PAD_M * kf])
    toe = p["P1"].copy()
    toe[2] = floor
    return [("rearfoot", heel), ("midfoot_a", mtp), ("toes", toe), ("rearfoot", heel + lat),
            ("rearfoot", heel - lat), ("midfoot_a", mtp - 0.045 * kf * v["v1"]),
            ("midfoot_a", mtp + 0.045 * kf * v["v1"])]


def _attached(model: LegFootModel, q: Array, refs: list[tuple[str, Array]]) -> Array:
    """World positions (n, len(refs), 3) of points fixed in bodies, from configurations q (n, 63)."""
    frames = model.body_frames(q)
    qs = q.reshape(len(q), -1, 3)
    ref = model.reference_slots
    out = np.empty((len(q), len(refs), 3))
    for j, (body, r) in enumerate(refs):
        origin = BODY_STRUCTURE[body][0]
        out[:, j] = qs[:, _SLOT_INDEX[origin]] + frames[:, _FRAME_INDEX[body]] @ (r - ref[origin])
    return out


@dataclass
class _Leg:
    """One walking leg of the synthetic subject."""

    side: str
    model: LegFootModel
    stride_m: float
    cycle_s: float

    def __post_init__(self) -> None:
        self.offset = PHASE_OFFSET[self.side]
        self.y0 = LEG_Y_M[self.side]
        self.markers = _marker_reference(self.model)
        self.sole = _sole_reference(self.model)
        ref = self.model.reference_slots
        self.shin = ref["P9"] - ref["P8"]
        self.ref_x, self.ref_y = ref["v7"], ref["v8"]
        # the foot rolls over the heel, then the MTP joint, then the toe tip: each hand-over
        # (phases) happens while both pivots are on the floor; the next anchor is placed so that
        # both rules agree in the middle of the hand-over
        self.handovers = ((0.15, 0.35), (0.50, STANCE_FRACTION))
        rel = self._relative(np.array([0.25, 0.55]))[1]
        self.anchor_offsets = (np.zeros(3), (rel[0, 1] - rel[0, 0]) * np.array([1.0, 1.0, 0.0]))
        self.anchor_offsets += (self.anchor_offsets[1] + (rel[1, 2] - rel[1, 1]) * np.array([1.0, 1.0, 0.0]),)

    # -- kinematics relative to the ankle
    def curves(self, phase: Array) -> tuple[Array, Array]:
        """Joint angles (n, 7) rad and shank lean (n,) rad of this leg at gait phases: the curves
        of ``core.synthetic``, the talocrural one corrected in stance for a flat foot and a smooth
        heel rise (``_flat_correction``)."""
        angles, lean = gait_curves(phase)
        angles[:, TALOCRURAL] += self._flat_correction(phase)
        return angles, lean

    def _flat_correction(self, phase: Array) -> Array:
        """Talocrural correction (rad) to the curves' angle: zero at heel strike and from toe-off
        on, the foot-flat and heel-rise angle (``_heel_lift_target``) in between (a periodic
        spline through the solutions on a fine phase grid)."""
        if not hasattr(self, "_flat_spline"):
            grid = np.linspace(0.0, 1.0, 801)
            corr = np.zeros_like(grid)
            sel = (grid > FLAT_PHASES[0]) & (grid < STANCE_FRACTION)
            keys = gait_curves(grid[sel])[0][:, TALOCRURAL]
            corr[sel] = self._talocrural_for_lift(grid[sel], self._heel_lift_target(grid[sel])) - keys
            self._flat_spline = CubicSpline(grid, corr, bc_type="periodic")
        return self._flat_spline(np.asarray(phase, dtype=float) % 1.0)

    def _heel_lift(self, phase: Array, theta: Array | None = None) -> Array:
        """Height (m) of the heel sole point above the MTP sole point, relative to the ankle,
        with the curves' angles (or talocrural angle ``theta``)."""
        angles, lean = gait_curves(phase)
        if theta is not None:
            angles[:, TALOCRURAL] = theta
        rel = self._relative_angles(angles, lean)[1]
        return rel[:, 0, 2] - rel[:, 1, 2]

    def _heel_lift_target(self, phase: Array) -> Array:
        """The heel's height above the MTP sole point that the stance should have: the curves'
        own at heel strike, fading to a flat foot (0) by FLAT_PHASES[1], flat until
        FLAT_PHASES[2], then a smooth heel rise (quintic, from rest) that meets the curves' own
        value, slope and curvature at toe-off."""
        a, b, c = FLAT_PHASES
        out = np.zeros_like(phase)
        early = phase < b
        out[early] = (1.0 - _smoothstep((phase[early] - a) / (b - a))) * self._heel_lift(phase[early])
        late = phase >= c
        if late.any():
            h = 1e-4
            end = self._heel_lift(STANCE_FRACTION + h * np.array([-2.0, -1.0, 0.0, 1.0, 2.0]))
            d1 = (end[0] - 8 * end[1] + 8 * end[3] - end[4]) / (12 * h)
            d2 = (-end[0] + 16 * end[1] - 30 * end[2] + 16 * end[3] - end[4]) / (12 * h * h)
            span = STANCE_FRACTION - c
            z = np.zeros((late.sum(), 3))
            one = np.ones((late.sum(), 1))
            curve = _hermite5((phase[late] - c) / span, z, z, z, one * end[2], one * d1 * span,
                              one * d2 * span**2)
            out[late] = curve[:, 0]
        return out

    def _talocrural_for_lift(self, phase: Array, target: Array) -> Array:
        """Talocrural angle (rad) that gives the heel lift ``target`` (m) with the other angles
        and the shank lean of the curves (secant iterations from the curves' angle)."""
        x0 = gait_curves(phase)[0][:, TALOCRURAL]
        x1 = x0 + 0.01
        f0, f1 = self._heel_lift(phase, x0) - target, self._heel_lift(phase, x1) - target
        for _ in range(12):
            den = np.where(f1 != f0, f1 - f0, 1.0)
            x0, f0, x1 = x1, f1, x1 - f1 * (x1 - x0) / den
            f1 = self._heel_lift(phase, x1) - target
            if np.abs(f1).max() < 1e-11:
                break
        return x1

    def _relative(self, phase: Array) -> tuple[Array, Array]:
        """(q with the ankle P8 at the origin (n, 63), sole points relative to the ankle (n, 7, 3))."""
        return self._relative_angles(*self.curves(phase))

    def _relative_angles(self, angles: Array, lean: Array) -> tuple[Array, Array]:
        c, s = np.cos(lean), np.sin(lean)
        zero, one = np.zeros_like(lean), np.ones_like(lean)
        rot = np.stack([np.stack([c, zero, s], -1), np.stack([zero, one, zero], -1),
                        np.stack([-s, zero, c], -1)], axis=1)
        knee = rot @ self.shin
        q = self.model.forward_kinematics(angles, knee, rot @ self.ref_x, rot @ self.ref_y)
        q = np.atleast_2d(q)
        return q, _attached(self.model, q, self.sole)

    def _stance_ankle(self, cycle: Array, phase: Array) -> Array:
        """Ankle positions (n, 3) of the stance rule at (cycle, phase): the lowest sole point on
        the floor (soft minimum), rolling over the heel, then over the MTP joint."""
        _, rel = self._relative(phase)
        z = rel[:, :, 2]
        zmin = z.min(axis=1)
        tau = CONTACT_SOFTNESS_M
        low = zmin - tau * np.log(np.exp(-(z - zmin[:, None]) / tau).sum(axis=1))
        heel_anchor = np.stack([(cycle - self.offset) * self.stride_m, np.full(len(phase), self.y0),
                                np.zeros(len(phase))], axis=1)
        (a0, a1), (b0, b1) = self.handovers
        w1 = _smoothstep((phase - a0) / (a1 - a0))[:, None]
        w2 = _smoothstep((phase - b0) / (b1 - b0))[:, None]
        pivots = [heel_anchor + off - rel[:, j] for j, off in enumerate(self.anchor_offsets)]
        xy = (1 - w1) * pivots[0] + w1 * ((1 - w2) * pivots[1] + w2 * pivots[2])
        return np.column_stack([xy[:, 0], xy[:, 1], -low])

    def _stance_state(self, cycle: Array, phase: Array, h: float = 1e-4) -> tuple[Array, Array, Array]:
        """Stance ankle position and its first and second derivatives with respect to the phase."""
        n = len(phase)
        offsets = np.array([-2.0, -1.0, 0.0, 1.0, 2.0]) * h
        pts = self._stance_ankle(np.repeat(cycle, 5), (phase[:, None] + offsets).ravel()).reshape(n, 5, 3)
        d1 = (pts[:, 0] - 8 * pts[:, 1] + 8 * pts[:, 3] - pts[:, 4]) / (12 * h)
        d2 = (-pts[:, 0] + 16 * pts[:, 1] - 30 * pts[:, 2] + 16 * pts[:, 3] - pts[:, 4]) / (12 * h * h)
        return pts[:, 2], d1, d2

    def ankle(self, time_s: Array) -> Array:
        """Ankle (P8) path (n, 3) in the lab, m."""
        phase, cycle = gait_phase(time_s, self.side, self.cycle_s)
        out = np.empty((len(phase), 3))
        st = phase < STANCE_FRACTION
        if st.any():
            out[st] = self._stance_ankle(cycle[st], phase[st])
        sw = ~st
        if sw.any():
            ks = cycle[sw]
            span = 1.0 - STANCE_FRACTION
            p0, v0, a0 = self._stance_state(ks, np.full(ks.size, STANCE_FRACTION))
            p1, v1, a1 = self._stance_state(ks + 1, np.zeros(ks.size))
            s = (phase[sw] - STANCE_FRACTION) / span
            path = _hermite5(s, p0, v0 * span, a0 * span**2, p1, v1 * span, a1 * span**2)
            path[:, 2] += _swing_lift(s)
            out[sw] = path
        return out

    def configuration(self, time_s: Array) -> Array:
        """q (n, 63) of the leg at ``time_s``: the ankle-relative configuration moved to the ankle."""
        time_s = np.atleast_1d(np.asarray(time_s, dtype=float))
        phase, _ = gait_phase(time_s, self.side, self.cycle_s)
        q, _ = self._relative(phase)
        q = q.copy().reshape(len(phase), -1, 3)
        q[:, :9] += self.ankle(time_s)[:, None, :]
        return q.reshape(len(phase), -1)

    def sole_points(self, q: Array) -> Array:
        return _attached(self.model, q, self.sole)

    def marker_positions(self, q: Array, names: tuple[str, ...]) -> Array:
        return _attached(self.model, q, [self.markers[m] for m in names])

    def ground_reaction(self, time_s: Array, weight_n: float) -> tuple[Array, Array, Array, Array, Array]:
        """(force (n, 3) N of the ground on the foot, COP (n, 3) m on the floor (NaN off stance),
        free moment (n, 3) N·m, stance mask, cycle index): the synthetic walk's GRF."""
        phase, cycle = gait_phase(time_s, self.side, self.cycle_s)
        x = np.clip(phase / STANCE_FRACTION, 0.0, 1.0)
        stance = phase < STANCE_FRACTION
        medial = -math.copysign(1.0, self.y0)
        force = np.zeros((len(phase), 3))
        force[:, 2] = weight_n * (1.25 * np.sin(np.pi * x) + 0.35 * np.sin(3 * np.pi * x))
        force[:, 0] = -0.2 * weight_n * np.sin(2 * np.pi * x)
        force[:, 1] = 0.05 * weight_n * np.sin(np.pi * x) * medial
        free = np.zeros((len(phase), 3))
        free[:, 2] = 2.0 * np.sin(2 * np.pi * x) * medial
        force[~stance] = 0.0
        free[~stance] = 0.0
        cop = np.full((len(phase), 3), np.nan)
        if stance.any():
            sole = self.sole_points(self.configuration(np.asarray(time_s)[stance]))
            heel, mtp, toe = sole[:, 0], sole[:, 1], sole[:, 2]
            xs = x[stance][:, None]
            roll = 0.7  # fraction of stance at which the COP passes under the MTP joint
            point = np.where(xs < roll, heel + (xs / roll) * (mtp - heel),
                             mtp + 0.6 * ((xs - roll) / (1 - roll)) * (toe - mtp))
            point[:, 2] = 0.0
            cop[stance] = point
        cop[force[:, 2] <= 0.0] = np.nan
        return force, cop, free, stance, cycle


@lru_cache(maxsize=8)
def _legs(mass_kg: float, height_m: float, foot_length_m: float, speed_m_s: float,
          cycle_s: float) -> dict[str, _Leg]:
    stride = speed_m_s * cycle_s
    return {side: _Leg(side, LegFootModel(scale_subject(mass_kg, height_m, foot_length_m, side)), stride, cycle_s)
            for side in ("right", "left")}


def _plate_cycles(cycles: int) -> dict[str, int]:
    """The cycle of each leg that lands on its plate: right stance k, then the next left stance,
    both in the middle of the trial and complete."""
    k = min(max(1, (cycles - 1) // 2), cycles - 2)
    return {"right": k, "left": k + 1}


def _labels(side: str, names: tuple[str, ...]) -> list[str]:
    return [f"{side[0].upper()}_{m}" for m in names]


def _check_rate(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: expected a finite positive number, got {value!r}")


def _check(cycles: int, rate_hz: float, plate_rate_hz: float) -> None:
    if isinstance(cycles, bool) or not isinstance(cycles, (int, np.integer)) or cycles < 3:
        raise ValueError(f"cycles: expected a whole number >= 3 (both plates are stepped on inside the "
                         f"trial), got {cycles!r}")
    _check_rate("rate_hz", rate_hz)
    _check_rate("plate_rate_hz", plate_rate_hz)


# ------------------------------------------------------------------------------------------ trials

def synthetic_trial(*, mass_kg: float = 87.0, height_m: float = 1.87, foot_length_m: float = 0.27,
                    cycles: int = 3, rate_hz: float = 100.0, plate_rate_hz: float = 1000.0,
                    speed_m_s: float = 1.3, seed: int = 0) -> Trial:
    """A synthetic walking trial of both legs: ``cycles`` gait cycles of 1.1 s (frames at
    ``rate_hz`` from t = 0, the right heel strike, to ``cycles`` x 1.1 s), markers R_M*/L_M*
    (M10, M11 absent: static only) with 0.3 mm seeded noise and the :data:`GAPS`, two force
    plates at ``plate_rate_hz``, the true gait events, and the subject (mass, height, foot
    length) in ``Trial.subject``. See the module docstring."""
    _check(cycles, rate_hz, plate_rate_hz)
    legs = _legs(mass_kg, height_m, foot_length_m, speed_m_s, CYCLE_S)
    duration = cycles * CYCLE_S
    n = int(round(duration * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    labels: list[str] = []
    blocks = []
    for side, leg in legs.items():
        q = leg.configuration(t)
        blocks.append(leg.marker_positions(q, DYNAMIC_MARKERS))
        labels += _labels(side, DYNAMIC_MARKERS)
    xyz = np.concatenate(blocks, axis=1)
    rng = np.random.default_rng(seed)
    xyz = xyz + rng.normal(0.0, NOISE_SD_M, xyz.shape)
    plate_cycle = _plate_cycles(cycles)
    for side, marker, phase0, frames in GAPS:
        start = int(round(((plate_cycle[side] - PHASE_OFFSET[side]) + phase0) * CYCLE_S * rate_hz))
        xyz[start:start + frames, labels.index(f"{side[0].upper()}_{marker}")] = np.nan

    weight = mass_kg * GRAVITY
    n_plate = int(round(duration * plate_rate_hz)) + 1
    tp = np.arange(n_plate) / plate_rate_hz
    plates = []
    for number, side in enumerate(("right", "left"), start=1):
        leg = legs[side]
        force, cop, free, stance, cycle = leg.ground_reaction(tp, weight)
        on = stance & (cycle == plate_cycle[side])
        force[~on] = 0.0
        free[~on] = 0.0
        cop[~on] = np.nan
        # the plate under this stance: centred on the footprint along x, on the walkway's centre line
        k = plate_cycle[side]
        ts = (k - PHASE_OFFSET[side] + np.linspace(0.0, STANCE_FRACTION, 61)) * CYCLE_S
        sole = leg.sole_points(leg.configuration(ts))
        grounded = sole[:, :, 2] < 0.005
        xs = sole[:, :, 0][grounded]
        cx = round(0.5 * (xs.min() + xs.max()), 3)
        lx, wy = PLATE_SIZE_M[0] / 2, PLATE_SIZE_M[1] / 2
        # C3D corner order in the plate frame (x forward, y right, z down): +x+y, -x+y, -x-y, +x-y
        corners = np.array([[cx + lx, -wy, 0.0], [cx - lx, -wy, 0.0], [cx - lx, wy, 0.0], [cx + lx, wy, 0.0]])
        plates.append(ForcePlateData(f"plate {number}", float(plate_rate_hz), tp, force, cop, free, corners))

    events = []
    for side in ("right", "left"):
        context = side.capitalize()
        for k in range(-1, cycles + 2):
            for label, frac in (("Foot Strike", 0.0), ("Foot Off", STANCE_FRACTION)):
                te = (k - PHASE_OFFSET[side] + frac) * CYCLE_S
                if -1e-9 <= te <= duration + 1e-9:
                    events.append(TrialEvent(label, context, round(te, 9)))
    events.sort(key=lambda e: (e.time_s, e.context, e.label))
    subject = {"mass_kg": float(mass_kg), "height_m": float(height_m), "foot_length_m": float(foot_length_m)}
    notes = [f"synthetic walk made by legfoot synth (seed {seed}): forward kinematics of the model, "
             "not a measurement", f"plate 1: right stance {plate_cycle['right']}, plate 2: left stance "
             f"{plate_cycle['left']}"]
    return Trial(source="legfoot synth: synthetic walk", markers=MarkerData(labels, xyz, float(rate_hz), t),
                 plates=plates, subject=subject, events=events, notes=notes)


def synthetic_static(*, mass_kg: float = 87.0, height_m: float = 1.87, foot_length_m: float = 0.27,
                     duration_s: float = 1.0, rate_hz: float = 100.0, seed: int = 0) -> Trial:
    """A static trial: the subject stands 1 s in the model's reference pose (every joint angle
    zero, legs vertical, feet flat on the floor at y = -/+0.1 m, ankles at x = 0), all 13
    markers of each leg (M10, M11 included), 0.3 mm seeded noise, no force plates."""
    _check_rate("rate_hz", rate_hz)
    _check_rate("duration_s", duration_s)
    n = max(1, int(round(duration_s * rate_hz)))
    t = np.arange(n) / rate_hz
    labels: list[str] = []
    blocks = []
    for side, leg in _legs(mass_kg, height_m, foot_length_m, 1.3, CYCLE_S).items():
        q = leg.model.q_reference.reshape(-1, 3).copy()
        sole = leg.sole_points(leg.model.q_reference[None])[0]
        q[:9] += np.array([0.0, leg.y0, -sole[:, 2].min()])
        q = np.repeat(q.reshape(1, -1), n, axis=0)
        blocks.append(leg.marker_positions(q, STATIC_MARKERS))
        labels += _labels(side, STATIC_MARKERS)
    xyz = np.concatenate(blocks, axis=1)
    rng = np.random.default_rng([seed, 1])
    xyz = xyz + rng.normal(0.0, NOISE_SD_M, xyz.shape)
    subject = {"mass_kg": float(mass_kg), "height_m": float(height_m), "foot_length_m": float(foot_length_m)}
    return Trial(source="legfoot synth: synthetic static trial", markers=MarkerData(labels, xyz, float(rate_hz), t),
                 subject=subject, notes=["static trial in the model's reference pose (all joint angles zero)"])


@dataclass
class SyntheticTruth:
    """What the synthetic trial imposes on one leg at given times (SI, lab frame): the exact
    drivers (joint angles and knee pose with their derivatives), the ground load of the leg's
    force-plate stance (None elsewhere), and the model's own inverse dynamics of that motion."""

    time_s: Array
    drivers: DriverSample
    loads: list[ExternalLoad | None]
    result: TrialResult


def synthetic_truth(time_s: Array, side: str = "right", *, mass_kg: float = 87.0, height_m: float = 1.87,
                    foot_length_m: float = 0.27, cycles: int = 3, speed_m_s: float = 1.3,
                    threshold_n: float = 20.0) -> SyntheticTruth:
    """The truth of ``synthetic_trial`` for one leg at ``time_s``: drivers with derivatives by
    central differences (h = 0.1 ms) of the exact motion, the plate stance's load on the body
    under the COP (``core.forceplates.loaded_body`` on the noise-free markers; vertical force
    >= ``threshold_n``), and ``inverse_dynamics_trial`` of the generating model."""
    from legfoot_ros.core.dynamics import inverse_dynamics_trial
    from legfoot_ros.core.forceplates import loaded_body

    t = np.asarray(time_s, dtype=float)
    leg = _legs(mass_kg, height_m, foot_length_m, speed_m_s, CYCLE_S)[side]
    h = 1e-4
    samples = []
    for tk in (t - h, t, t + h):
        angles = leg.curves(gait_phase(tk, side, CYCLE_S)[0])[0]
        q = leg.configuration(tk).reshape(len(tk), -1, 3)
        x, y = q[:, 9 + 6], q[:, 9 + 7]  # v7, v8
        samples.append((angles, q[:, 8], np.stack([x, y, np.cross(x, y)], axis=-1)))
    (a0, p0, r0), (a1, p1, r1), (a2, p2, r2) = samples
    rt = np.swapaxes(r1, 1, 2)
    w = (r2 - r0) / (2 * h) @ rt
    omega = np.stack([w[:, 2, 1], w[:, 0, 2], w[:, 1, 0]], axis=1)
    wx = w - np.swapaxes(w, 1, 2)
    wx *= 0.5
    acc = ((r2 - 2 * r1 + r0) / h**2 - wx @ wx @ r1) @ rt
    alpha = 0.5 * np.stack([acc[:, 2, 1] - acc[:, 1, 2], acc[:, 0, 2] - acc[:, 2, 0], acc[:, 1, 0] - acc[:, 0, 1]], 1)
    drivers = DriverSample(a1, (a2 - a0) / (2 * h), (a2 - 2 * a1 + a0) / h**2, p1, (p2 - p0) / (2 * h),
                           (p2 - 2 * p1 + p0) / h**2, r1[:, :, 0].copy(), r1[:, :, 1].copy(), omega, alpha)
    force, cop, free, stance, cycle = leg.ground_reaction(t, mass_kg * GRAVITY)
    on = stance & (cycle == _plate_cycles(cycles)[side]) & (force[:, 2] >= threshold_n)
    q = leg.configuration(t)
    mk = leg.marker_positions(q, STATIC_MARKERS)
    body = loaded_body(np.where(on[:, None], cop, np.nan), {m: mk[:, i] for i, m in enumerate(STATIC_MARKERS)})
    loads = [ExternalLoad(body[k], force[k].copy(), cop[k].copy(), free[k].copy()) if on[k] and body[k] else None
             for k in range(len(t))]
    return SyntheticTruth(t, drivers, loads, inverse_dynamics_trial(leg.model, t, drivers, loads))


# ------------------------------------------------------------------------------------------ files

SUBJECT_TOPIC: Final = wire.SUBJECT_TOPIC
WALK_NAME: Final = "synthetic_walk"
STATIC_NAME: Final = "synthetic_static"


def _ns(t: float) -> int:
    return START_NS + int(round(t * 1e9))


def write_recording(trial: Trial, path: str | PathLike) -> dict[str, int]:
    """``trial`` as a rosbag2 MCAP recording on the project's topics (replacing ``path``): the
    latched labels and ``/legfoot/subject`` (JSON: mass_kg, height_m, foot_length_m) at the first
    stamp, one ``/legfoot/markers`` cloud per camera frame (NaN points where occluded), and per
    plate sample one ``/legfoot/forceplates`` cloud of every plate (the ground's force on the
    foot, the COP, NaN while unloaded, and the free moment about it: the graph's layout);
    messages in time order, stamps ``START_NS`` + sample time. Returns the counts."""
    from legfoot_ros.recordings.recording import RecordingWriter, plate_rows

    mk = trial.markers
    plate_ns, plates = plate_rows(trial.plates, [np.array([_ns(float(t)) for t in p.time_s], dtype=np.int64)
                                                 for p in trial.plates])
    events = sorted([(_ns(float(t)), 0, i) for i, t in enumerate(mk.time_s)]
                    + [(int(t), 1, i) for i, t in enumerate(plate_ns)])   # (stamp, kind, index): markers first
    t0 = _ns(float(mk.time_s[0]))
    # chunks by size only (no wall-clock period): the same trial gives the same bytes on any machine
    with RecordingWriter(path, overwrite=True, chunk_period_s=math.inf) as w:
        w.write_marker_labels(mk.labels, stamp_ns=t0)
        w.write_string(SUBJECT_TOPIC, stamp_ns=t0, latched=True,
                       text=json.dumps({k: trial.subject[k] for k in ("mass_kg", "height_m", "foot_length_m")}))
        for stamp, kind, i in events:
            if kind == 0:
                w.write_markers(mk.positions_m[i], stamp_ns=stamp)
            else:
                w.write_plates(plates[i], stamp_ns=stamp, frame_id=wire.LAB_FRAME)
        return dict(w.counts)


def _write_tsv(trial: Trial, path: Path) -> list[Path]:
    from legfoot_ros.files.qtm_tsv import write_qtm_tsv

    written = write_qtm_tsv(trial, path)
    for p in written:
        lines = p.read_text(encoding="utf-8").split("\n")
        # a fixed TIME_STAMP instead of the time of writing (reproducible files); an unloaded
        # plate's negated zeros written as plain zeros
        lines = [f"TIME_STAMP\t{QTM_TIME_STAMP}\t0.000" if ln.startswith("TIME_STAMP\t")
                 else "\t".join(c[1:] if c in ("-0.000", "-0.0000") else c for c in ln.split("\t"))
                 for ln in lines]
        p.write_text("\n".join(lines), encoding="utf-8")
    return written


def _readme(args: dict, files: list[tuple[str, int]], trial: Trial) -> str:
    cmd = "legfoot synth --out bags"
    extra = [f"--{k} {v:g}" if isinstance(v, float) else f"--{k} {v}"
             for k, v, d in (("cycles", args["cycles"], 3), ("rate", args["rate_hz"], 100.0), ("seed", args["seed"], 0))
             if v != d]
    if extra:
        cmd += " " + " ".join(extra)
    plates = "\n".join(
        f"- plate {i}: corners x {p.corners_m[:, 0].min():.3f} to {p.corners_m[:, 0].max():.3f} m, "
        f"y {p.corners_m[:, 1].min():.3f} to {p.corners_m[:, 1].max():.3f} m, under the "
        f"{'right' if i == 1 else 'left'} foot once" for i, p in enumerate(trial.plates, start=1))
    listing = "\n".join(f"| `{name}` | {size / 1024:.0f} KiB |" for name, size in files)
    gaps = ", ".join(f"{side[0].upper()}_{m} for {n} frames" for side, m, _, n in GAPS)
    s = trial.subject
    return f"""# bags/

The bundled sample: a **synthetic** walking trial that the project makes itself (it is not a
measurement). `legfoot_ros/files/synth.py` writes it, deterministically (seeded noise, fixed
stamps), so this command rebuilds these files identically:

```bash
{cmd}
```

Subject {s['mass_kg']:g} kg, {s['height_m']:g} m, foot length {s['foot_length_m']:g} m; {args['cycles']} gait cycles of
1.1 s at 1.3 m/s; markers at {args['rate_hz']:g} Hz, force plates at {args['plate_rate_hz']:g} Hz (seed {args['seed']}).

How it is made: both legs of the 13-DOF model walk, the left (its mirror image) half a cycle
after the right, the feet at y = -0.1 m and +0.1 m. Every frame is the model's forward
kinematics of the joint-angle curves of the built-in synthetic walk
(`legfoot_ros/core/synthetic.py`), with a talocrural angle that lands the foot at about 20 deg,
keeps it flat in mid-stance and lifts the heel smoothly in push-off. The ankle path keeps the
sole on or above the floor (z = 0): in stance the foot rolls over the heel, the MTP joint and
the toes without sliding. The 13 markers of the thesis protocol (table 5.1) are fixed in the
model's bodies, with labels `R_M1`..`R_M13` and `L_M1`..`L_M13`, which
`config/markers/legfoot_synthetic.yaml` maps. M10 and M11 exist only in the static trial. The
markers carry {NOISE_SD_M * 1e3:g} mm Gaussian noise and short gaps ({gaps}). The
ground reaction force is a double hump of about 1.13 body weight, with its centre of pressure
rolling from the heel over the MTP joint towards the toes:

{plates}

Process it with

```bash
legfoot process bags/{WALK_NAME}.tsv --static bags/{STATIC_NAME}.tsv \\
    --markers config/markers/legfoot_synthetic.yaml --side right --out out/synthetic
```

It recovers the imposed joint angles (`legfoot_ros.files.synth.imposed_joint_angles`) to about a
degree, and the model's own inverse dynamics of the exact motion
(`legfoot_ros.files.synth.synthetic_truth`). `test/test_synth.py` checks both.

| file | size |
| --- | --- |
{listing}

- `{WALK_NAME}/`: rosbag2 (MCAP, metadata version 9) on the project's topics
  (`legfoot_ros/recordings/recording.py`): `{wire.MARKER_LABELS_TOPIC}` (latched JSON),
  `{wire.SUBJECT_TOPIC}` (latched JSON: mass_kg, height_m, foot_length_m), `{wire.MARKERS_TOPIC}`
  (a PointCloud2 per camera frame, NaN points where occluded) and `{wire.FORCEPLATES_TOPIC}` (a
  PointCloud2 per plate sample, one point per plate: the ground's force on the foot, the COP,
  NaN while unloaded, and the free moment about it; `wire.PLATE_CLOUD_FIELDS`). Stamps start at
  2026-01-01T00:00:00Z. (Recordings made before the plate cloud hold a
  `{wire.FORCEPLATE_PREFIX}<n>/wrench` per plate sample and a `{wire.FORCEPLATE_PREFIX}<n>/cop` per
  loaded one instead; the readers take either.)
- `{WALK_NAME}.tsv`, `{WALK_NAME}_f_1.tsv`, `{WALK_NAME}_f_2.tsv`: the same trial as a QTM TSV
  export (3D file plus one force file per plate, lab coordinates, the subject in DESCRIPTION,
  the true gait events as EVENT lines).
- `{STATIC_NAME}.tsv`: 1 s of standing in the model's reference pose, where every joint angle is
  zero.

`setup.py` installs the regular files directly in this folder to `share/legfoot_ros/bags/`.
"""


def write_sample(out_dir: str | PathLike = "bags", *, cycles: int = 3, rate_hz: float = 100.0,
                 seed: int = 0, plate_rate_hz: float = 1000.0) -> list[Path]:
    """Write the sample into ``out_dir``: ``synthetic_walk/`` (rosbag2 MCAP), the same trial as
    QTM TSV (``synthetic_walk.tsv`` + ``_f_1``/``_f_2`` force files), the static trial
    ``synthetic_static.tsv`` and ``README.md``. Returns the paths written (files and the
    recording directory). Identical arguments give identical files."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    trial = synthetic_trial(cycles=cycles, rate_hz=rate_hz, plate_rate_hz=plate_rate_hz, seed=seed)
    static = synthetic_static(rate_hz=rate_hz, seed=seed)
    written: list[Path] = []
    write_recording(trial, out / WALK_NAME)
    written.append(out / WALK_NAME)
    written += _write_tsv(trial, out / f"{WALK_NAME}.tsv")
    written += _write_tsv(static, out / f"{STATIC_NAME}.tsv")
    files = []
    for p in written:
        if p.is_dir():
            files += [(f"{p.name}/{f.name}", f.stat().st_size) for f in sorted(p.iterdir())]
        else:
            files.append((p.name, p.stat().st_size))
    args = {"cycles": cycles, "rate_hz": float(rate_hz), "seed": seed, "plate_rate_hz": float(plate_rate_hz)}
    readme = out / "README.md"
    readme.write_text(_readme(args, files, trial), encoding="utf-8")
    written.append(readme)
    return written


__all__ = ["synthetic_trial", "synthetic_static", "write_sample", "write_recording", "imposed_joint_angles",
           "gait_curves", "gait_phase", "synthetic_truth", "SyntheticTruth", "MARKER_PLACEMENT", "GAPS", "CYCLE_S",
           "START_NS", "SUBJECT_TOPIC"]
