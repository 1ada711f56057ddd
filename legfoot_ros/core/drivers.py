"""Driver values from markers: the model's seven joint angles and the knee pose per frame.

Each body's orientation at frame t is R_b(t) = F_b(t) F_b,ref^T, with F_b its table 5.2 marker
frame and F_b,ref that frame in the reference pose. The model's vectors of body b at t are
R_b(t) v_ref. Each joint angle is then the model driver's angle (model.py) measured on those
vectors, with u and w projected on the plane normal to the joint axis a (the thesis's "(P)"
drivers, table 5.5) because measured segments do not move exactly as the model's joints allow:

    phi = atan2(a · (u_p × w_p), u_p · w_p),   anatomical angle = sign · (phi - phi_ref).

The knee drivers are the knee centre and the leg frame's x and y axes (table 5.5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .calibration import ANGLE_ZERO_FRAMES, Calibration
from .conventions import DOF_NAMES
from .kinematics import DriverSample
from .model import LegFootModel
from .protocol import ProtocolMarkers, segment_frames

Array = NDArray[np.float64]


@dataclass
class MarkerDrivers:
    """Driver values (no derivatives yet) over the frames of a trial; NaN where markers miss."""

    time_s: Array
    angles: Array
    """(frames, 7) anatomical joint angles, rad, ``DOF_NAMES`` order."""
    knee_point: Array
    knee_x: Array
    knee_y: Array
    measured_dofs: list[str]
    """DOFs measured from markers; the others are held at zero (e.g. MTP without toe markers)."""


def _project(v: Array, a: Array) -> Array:
    return v - np.einsum("ni,ni->n", v, a)[:, None] * a


def _angle(u: Array, w: Array, a: Array) -> Array:
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    up, wp = _project(u, a), _project(w, a)
    return np.arctan2(np.einsum("ni,ni->n", a, np.cross(up, wp)), np.einsum("ni,ni->n", up, wp))


def raw_driver_angles(model: LegFootModel, rotations: dict[str, Array]) -> Array:
    """phi (frames, 7) of every angle driver for body rotations R_b (frames, 3, 3) from the
    reference pose (keys: the six body names)."""
    ref = model.reference_slots

    def vec(body: str, name: str) -> Array:
        return np.einsum("nij,j->ni", rotations[body], ref[name])

    def seg(body: str, a: str, b: str) -> Array:
        return np.einsum("nij,j->ni", rotations[body], ref[a] - ref[b])

    phi = np.empty((next(iter(rotations.values())).shape[0], 7))
    v1 = vec("midfoot_a", "v2")
    phi[:, 0] = _angle(vec("midfoot_a", "v10"), vec("toes", "v9"), v1)
    v4 = vec("rearfoot", "v4")
    v3 = vec("midfoot_b", "v3")
    phi[:, 1] = _angle(seg("rearfoot", "P5", "P6"), v3, v4)
    phi[:, 2] = _angle(v4, seg("midfoot_b", "P3", "P4"), v3)
    phi[:, 3] = _angle(v3, vec("midfoot_a", "v10"), seg("midfoot_b", "P3", "P4"))
    v6 = vec("leg_b", "v6")
    v5 = vec("rearfoot", "v5")
    phi[:, 4] = _angle(vec("leg_b", "v12"), np.cross(v6, v5), v6)
    phi[:, 5] = _angle(np.cross(v6, v5), np.cross(v5, v4), v5)
    phi[:, 6] = _angle(vec("leg_a", "v7"), vec("leg_b", "v12"), seg("leg_a", "P8", "P9"))
    return phi


def angle_zero_offset(model: LegFootModel, calibration: Calibration) -> Array:
    """(7,) rad added to the model's joint angles to report them from the calibration's zero.
    The model's angles are zero in its reference pose; with a static trial (``ANGLE_ZERO_POSE``)
    that is the reported zero too (offset 0). Without one (``ANGLE_ZERO_FRAMES``) the reported
    zero is the pose in which every body's marker frame is the same frame (R_b = F_b,ref^T), so
    the offset is the model's angle of that pose, negated."""
    if calibration.angle_zero != ANGLE_ZERO_FRAMES:
        return np.zeros(7)
    rot = {b: calibration.reference_frames[f].T[None] for b, f in calibration.body_frame.items()}
    d = raw_driver_angles(model, {b: np.eye(3)[None] for b in rot})[0] - raw_driver_angles(model, rot)[0]
    out = model.anatomical_sign * np.arctan2(np.sin(d), np.cos(d))
    if calibration.body_frame["toes"] != "toes":
        out[DOF_NAMES.index("mtp_flexion")] = 0.0
    return out


def marker_drivers(model: LegFootModel, calibration: Calibration, pm: ProtocolMarkers) -> MarkerDrivers:
    """The seven joint angles and the knee pose of every frame from protocol markers (already
    filtered). Frames whose markers are missing give NaN."""
    frames = segment_frames(pm)
    n = len(pm.time_s)
    rotations = {}
    for body, fname in calibration.body_frame.items():
        f = frames.get(fname)
        if f is None:
            f = np.full((n, 3, 3), np.nan)
        rotations[body] = f @ calibration.reference_frames[fname].T
    phi_ref = raw_driver_angles(model, {b: np.eye(3)[None] for b in rotations})[0]
    phi = raw_driver_angles(model, rotations)
    d = phi - phi_ref
    angles = model.anatomical_sign * np.arctan2(np.sin(d), np.cos(d))
    measured = list(DOF_NAMES)
    if calibration.body_frame["toes"] != "toes":
        angles[:, DOF_NAMES.index("mtp_flexion")] = 0.0
        measured.remove("mtp_flexion")
    # continuous angles (no 2 pi jumps) over each finite run
    ok = np.isfinite(angles)
    for k in range(7):
        col = angles[:, k]
        good = ok[:, k]
        if good.any():
            col[good] = np.unwrap(col[good])
    leg = frames.get("leg", np.full((n, 3, 3), np.nan))
    knee = frames.get("leg_origin", np.full((n, 3), np.nan))
    return MarkerDrivers(pm.time_s, angles, knee, leg[:, :, 0].copy(), leg[:, :, 1].copy(), measured)


def _vee(m: Array) -> Array:
    return 0.5 * np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], axis=1)


def _d2(x: Array, dt: float) -> Array:
    """Second derivative: the 3-point central difference (x[k+1] - 2x[k] + x[k-1]) / dt², the
    same stencil as the streaming path; one-sided (4-point) at the ends."""
    out = np.empty_like(x)
    out[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / (dt * dt)
    if len(x) >= 4:
        out[0] = (2.0 * x[0] - 5.0 * x[1] + 4.0 * x[2] - x[3]) / (dt * dt)
        out[-1] = (2.0 * x[-1] - 5.0 * x[-2] + 4.0 * x[-3] - x[-4]) / (dt * dt)
    else:
        out[0], out[-1] = out[1] if len(x) > 2 else 0.0, out[-2] if len(x) > 2 else 0.0
    return out


def with_derivatives(md: MarkerDrivers, rate_hz: float) -> DriverSample:
    """DriverSample with time derivatives of the (filtered) driver signals by central differences
    (first: np.gradient, second: the 3-point stencil); the knee frame's angular velocity from
    dR/dt R^T and its angular acceleration from d²R/dt² = ([alpha]x + [omega]x²) R. The streaming
    path (``streaming``) uses the same formulas on a 3-frame window."""
    dt = 1.0 / rate_hz
    ang_v = np.gradient(md.angles, dt, axis=0)
    ang_a = _d2(md.angles, dt)
    kv = np.gradient(md.knee_point, dt, axis=0)
    ka = _d2(md.knee_point, dt)
    z = np.cross(md.knee_x, md.knee_y)
    r = np.stack([md.knee_x, md.knee_y, z], axis=-1)
    rt = np.swapaxes(r, 1, 2)
    omega = _vee(np.gradient(r, dt, axis=0) @ rt)
    w = np.zeros(omega.shape[:1] + (3, 3))
    w[:, 0, 1], w[:, 0, 2], w[:, 1, 2] = -omega[:, 2], omega[:, 1], -omega[:, 0]
    w[:, 1, 0], w[:, 2, 0], w[:, 2, 1] = omega[:, 2], -omega[:, 1], omega[:, 0]
    alpha = _vee((_d2(r, dt) - w @ w @ r) @ rt)
    return DriverSample(md.angles, ang_v, ang_a, md.knee_point, kv, ka, md.knee_x, md.knee_y, omega, alpha)
