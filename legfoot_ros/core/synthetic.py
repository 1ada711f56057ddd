"""A built-in synthetic walking motion with exact derivatives (for the demo and tests).

Joint angles follow periodic cubic splines through gait-like key points (degrees at gait-cycle
fractions), the ankle P8 stays put during stance and swings forward by one stride with a
quintic profile, the shank leans about the lab's lateral axis, and a ground reaction force with
the classic double hump (about 1.1 body weight), braking then propulsion, rolls its centre of
pressure from the heel (P6) over the MTP joint (P3) towards the toe tip (P1) during stance. Lab
frame: x walking direction, z up, ground z = 0. It is a plausible motion, not a measured one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from .conventions import DOF_NAMES
from .dynamics import ExternalLoad
from .kinematics import DriverSample, static_stance_drivers
from .model import LegFootModel

Array = NDArray[np.float64]

STANCE_FRACTION = 0.6

# key points: gait-cycle fraction -> degrees (the last equals the first: periodic)
ANGLE_KEYS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "mtp_flexion": ((0.0, 0.4, 0.55, 0.65, 0.75, 0.9, 1.0), (5, 5, 25, 35, 10, 5, 5)),
    "midtarsal_flexion": ((0.0, 0.2, 0.5, 0.65, 0.8, 1.0), (0, 4, 6, -6, -2, 0)),
    "midtarsal_abduction": ((0.0, 0.3, 0.6, 0.8, 1.0), (0, 2, -1, -2, 0)),
    "midfoot_rotation": ((0.0, 0.25, 0.6, 0.8, 1.0), (0, -3, 3, 1, 0)),
    "talocalcaneal_inversion": ((0.0, 0.15, 0.4, 0.6, 0.8, 1.0), (2, -4, -2, 6, 2, 2)),
    "leg_rotation": ((0.0, 0.3, 0.6, 0.8, 1.0), (-3, 2, 5, -2, -3)),
}
SHANK_KEYS = ((0.0, 0.15, 0.4, 0.6, 0.75, 0.9, 1.0), (-8, 0, 12, 20, 15, -12, -8))
"""Shank lean (deg, knee forward of the ankle +)."""
FOOT_PITCH_KEYS = ((0.0, 0.08, 0.4, 0.5, 0.62, 0.75, 0.88, 1.0), (8, 0, 0, -8, -40, -20, 5, 8))
"""Foot pitch (deg, toes up +); talocrural dorsiflexion = shank lean + foot pitch."""


@dataclass
class SyntheticTrial:
    """Drivers, loads and ground reaction force of the synthetic walk (SI, lab frame)."""

    time_s: Array
    drivers: DriverSample
    loads: list[ExternalLoad | None]
    grf_n: Array
    cop_m: Array
    loaded_body: list[str]
    gait_phase: Array
    cycle_s: float


def _periodic(keys: tuple[tuple[float, ...], tuple[float, ...]]) -> CubicSpline:
    x, y = keys
    return CubicSpline(np.array(x), np.radians(np.array(y, dtype=float)), bc_type="periodic")


def _quintic(u: Array) -> tuple[Array, Array, Array]:
    """0 -> 1 with zero first and second derivatives at both ends (value, d/du, d²/du²)."""
    return (10 * u**3 - 15 * u**4 + 6 * u**5, 30 * u**2 - 60 * u**3 + 30 * u**4, 60 * u - 180 * u**2 + 120 * u**3)


def synthetic_walk(model: LegFootModel, *, cycles: int = 2, rate_hz: float = 100.0,
                   cycle_s: float = 1.1, speed_m_s: float = 1.3) -> SyntheticTrial:
    """Synthetic walking trial of ``cycles`` gait cycles sampled at ``rate_hz``."""
    n = int(round(cycles * cycle_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    f = 1.0 / cycle_s
    phase = (t * f) % 1.0
    cycle_index = np.floor(t * f)
    angles = np.zeros((n, 7))
    vel = np.zeros((n, 7))
    acc = np.zeros((n, 7))
    shank, pitch = _periodic(SHANK_KEYS), _periodic(FOOT_PITCH_KEYS)
    for k, name in enumerate(DOF_NAMES):
        if name == "talocrural_flexion":
            for spl in (shank, pitch):
                angles[:, k] += spl(phase)
                vel[:, k] += spl(phase, 1) * f
                acc[:, k] += spl(phase, 2) * f * f
        else:
            spl = _periodic(ANGLE_KEYS[name])
            angles[:, k], vel[:, k], acc[:, k] = spl(phase), spl(phase, 1) * f, spl(phase, 2) * f * f

    # ankle (P8): still in stance, one stride forward during swing
    stride = speed_m_s * cycle_s
    ref = model.reference_slots
    ankle_height = float(-min(ref["P1"][2], ref["P6"][2], ref["P3"][2]))
    swing = np.clip((phase - STANCE_FRACTION) / (1.0 - STANCE_FRACTION), 0.0, 1.0)
    in_swing = phase > STANCE_FRACTION
    s, sd, sdd = _quintic(swing)
    du = f / (1.0 - STANCE_FRACTION) * in_swing
    lift = 0.05
    b = np.sin(np.pi * swing)
    c = np.cos(np.pi * swing)
    bump, bump_d, bump_dd = b**4, 4 * b**3 * c * np.pi, np.pi**2 * (12 * b**2 * c**2 - 4 * b**4)
    y0 = 0.1 * model.side_sign * -1.0  # right leg on the right of the walking line (y < 0)
    ankle = np.stack([stride * (cycle_index + s), np.full(n, y0), ankle_height + lift * bump], axis=1)
    ankle_v = np.stack([stride * sd * du, np.zeros(n), lift * bump_d * du], axis=1)
    ankle_a = np.stack([stride * sdd * du**2, np.zeros(n), lift * bump_dd * du**2], axis=1)

    # shank lean: rotation about the lab y axis
    lean, lean_d, lean_dd = shank(phase), shank(phase, 1) * f, shank(phase, 2) * f * f
    cl, sl = np.cos(lean), np.sin(lean)
    zero, one = np.zeros(n), np.ones(n)
    rot = np.stack([np.stack([cl, zero, sl], -1), np.stack([zero, one, zero], -1),
                    np.stack([-sl, zero, cl], -1)], axis=1)  # (n, 3, 3)
    ref_x = ref["v7"]
    ref_y = ref["v8"]
    knee_x = rot @ ref_x
    knee_y = rot @ ref_y
    omega = np.stack([zero, lean_d, zero], axis=1)
    alpha = np.stack([zero, lean_dd, zero], axis=1)
    shin = rot @ (ref["P9"] - ref["P8"])
    knee = ankle + shin
    w_x_shin = np.cross(omega, shin)
    knee_v = ankle_v + w_x_shin
    knee_a = ankle_a + np.cross(alpha, shin) + np.cross(omega, w_x_shin)
    drivers = DriverSample(angles, vel, acc, knee, knee_v, knee_a, knee_x, knee_y, omega, alpha)

    # ground reaction force during stance, COP from heel to toe
    weight = model.anthropometry.subject.mass_kg * 9.81
    x = np.clip(phase / STANCE_FRACTION, 0.0, 1.0)
    stance = phase < STANCE_FRACTION
    grf = np.zeros((n, 3))
    grf[:, 2] = weight * (1.25 * np.sin(np.pi * x) + 0.35 * np.sin(3 * np.pi * x)) * stance  # peaks ~1.13 BW
    grf[:, 0] = -0.2 * weight * np.sin(2 * np.pi * x) * stance
    grf[:, 1] = 0.05 * weight * np.sin(np.pi * x) * stance * -y0 / abs(y0)
    free = np.zeros((n, 3))
    free[:, 2] = 2.0 * np.sin(2 * np.pi * x) * stance
    cop = np.full((n, 3), np.nan)
    bodies: list[str] = []
    loads: list[ExternalLoad | None] = []
    heel_to_mtp = 0.7  # fraction of stance at which the COP reaches the MTP joint
    for k in range(n):
        if not stance[k] or grf[k, 2] < 20.0:  # contact threshold: no load, no force
            grf[k] = 0.0
            free[k] = 0.0
            bodies.append("")
            loads.append(None)
            continue
        q = model.forward_kinematics(angles[k], knee[k], knee_x[k], knee_y[k]).reshape(-1, 3)
        p6, p5, p3, p1 = q[5], q[4], q[2], q[0]
        if x[k] < heel_to_mtp:
            u = x[k] / heel_to_mtp
            point = p6 + u * (p3 - p6)
            heel_share = float(np.dot(point - p6, p5 - p6) / np.dot(p5 - p6, p5 - p6))
            body = "rearfoot" if heel_share < 1.0 else "midfoot"
        else:
            u = (x[k] - heel_to_mtp) / (1.0 - heel_to_mtp)
            point = p3 + 0.6 * u * (p1 - p3)
            body = "toes" if u > 0.05 else "midfoot"
        cop[k] = point
        bodies.append(body)
        loads.append(ExternalLoad(body, grf[k].copy(), point, free[k].copy()))
    return SyntheticTrial(t, drivers, loads, grf, cop, bodies, phase, cycle_s)


__all__ = ["SyntheticTrial", "synthetic_walk", "static_stance_drivers", "STANCE_FRACTION"]
