"""Driver values from markers: the model's seven joint angles and the knee pose per frame.

Each body's orientation at frame t is R_b(t) = F_b(t) F_b,ref^T, with F_b its table 5.2 marker
frame and F_b,ref that frame in the reference pose. The model's vectors of body b at t are
R_b(t) v_ref. Each joint angle is then the model driver's angle (model.py) measured on those
vectors, with u and w projected on the plane normal to the joint axis a (the thesis's "(P)"
drivers, table 5.5) because measured segments do not move exactly as the model's joints allow:

    phi = atan2(a · (u_p × w_p), u_p · w_p),   anatomical angle = sign · (phi - phi_ref).

The knee drivers are the knee centre and the leg frame's x and y axes (table 5.5).

The per-frame path is the compiled ``kernels.streaming.stream_drivers`` (the leg processor);
``raw_driver_angles`` here gives the reference-pose angles its tables are built from and is the
formula the tests hold the kernel to.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .calibration import ANGLE_ZERO_FRAMES, Calibration
from .conventions import DOF_NAMES
from .model import LegFootModel

Array = NDArray[np.float64]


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
