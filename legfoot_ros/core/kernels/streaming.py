"""Compiled per-frame marker kinematics: one frame of ``protocol.segment_frames`` +
``drivers.raw_driver_angles`` (``stream_drivers``), the derivative stencils and the loaded
region of ``leg.LegProcessor``, and one frame of ``protocol.FrameMarkerMap``. The tests compare
them with the offline functions and with numpy references (``test/test_core_leg.py``)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from legfoot_ros.core.kernels.compiled import kernel

from .geometry import cross, frame_into, matmul3_bt_into, matmul3_into, projected_angle, vee_into


class StreamDriverTables(NamedTuple):
    """What ``stream_drivers`` needs of a calibration and its model (built once per processor)."""

    side_sign: float
    """+1 right leg, -1 left."""
    vec_frame: np.ndarray
    """(12,) int64: the segment frame (``protocol.SEGMENT_FRAMES`` index) carrying each model vector."""
    vec_local: np.ndarray
    """(12, 3): each model vector in that frame's reference pose (F_ref^T v_ref)."""
    needed: np.ndarray
    """(6,) bool: the segment frames the calibration uses."""
    ref_phi: np.ndarray
    """(7,) rad: raw driver angles of the reference pose."""
    sign: np.ndarray
    """(7,): anatomical sign of each joint angle."""
    mtp_fixed: bool
    """The toes have no frame of their own: the MTP angle is held at 0."""


class MarkerMapTables(NamedTuple):
    """One side's marker map for frames of a fixed label list (``protocol.FrameMarkerMap``)."""

    gather: np.ndarray
    """(13,) int: the label of each protocol marker taken as is, -1 for none."""
    combo_rows: np.ndarray
    """(n_combo,) int64: protocol markers that are weighted label combinations."""
    combo_idx: np.ndarray
    """(n_combo, width) int64: their labels, padded with -1."""
    combo_w: np.ndarray
    """(n_combo, width): their weights, padded with 0."""
    cluster_rows: np.ndarray
    """(n_cluster,) int64: protocol markers fixed in a cluster of three labels."""
    cluster_labels: np.ndarray
    """(n_cluster, 3) int64: the cluster's labels (origin, x towards, plane with)."""
    cluster_offsets: np.ndarray
    """(n_cluster, 3) m: the marker in the cluster's frame."""


@kernel(error_model="numpy")
def segment_frames_one(p, s, frames, ok, origins):
    """Table 5.2 frames of one frame of the 13 protocol markers p (13, 3), NaN rows missing, side
    sign s: frames (6, 3, 3) in ``protocol.SEGMENT_FRAMES`` order, ok (6,) where the frame's
    markers exist (as the keys ``segment_frames`` returns), origins (6, 3)."""
    fin = np.empty(13, dtype=np.bool_)
    for i in range(13):
        fin[i] = np.isfinite(p[i, 0]) and np.isfinite(p[i, 1]) and np.isfinite(p[i, 2])
    ok[:] = False
    if fin[6] and fin[7] and fin[11] and fin[12]:  # M7 M8 M12 M13
        a = 0.5 * (p[6] + p[7])
        kn = 0.5 * (p[11] + p[12])
        d = kn - a
        nd = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        z0, z1, z2 = d[0] / nd, d[1] / nd, d[2] / nd
        lk = p[12] - p[11]
        la = p[7] - p[6]
        c0, c1, c2 = cross(z0, z1, z2, lk[0], lk[1], lk[2])
        frame_into(s * c0, s * c1, s * c2, z0, z1, z2, frames[0])
        c0, c1, c2 = cross(z0, z1, z2, la[0], la[1], la[2])
        frame_into(s * c0, s * c1, s * c2, z0, z1, z2, frames[1])
        ok[0] = ok[1] = True
        origins[0] = kn
        origins[1] = a
    if fin[4] and fin[5] and fin[8]:  # M5 M6 M9
        mid = 0.5 * (p[4] + p[5])
        x = mid - p[8]
        lat = p[5] - p[4]
        c0, c1, c2 = cross(lat[0], lat[1], lat[2], x[0], x[1], x[2])
        frame_into(x[0], x[1], x[2], s * c0, s * c1, s * c2, frames[2])
        ok[2] = True
        origins[2] = p[8]
        if fin[2] and fin[3]:  # M3 M4
            mtp = 0.5 * (p[2] + p[3])
            xm = mtp - mid
            v = p[3] - p[2]
            c0, c1, c2 = cross(v[0], v[1], v[2], xm[0], xm[1], xm[2])
            frame_into(xm[0], xm[1], xm[2], s * c0, s * c1, s * c2, frames[3])
            c0, c1, c2 = cross(lat[0], lat[1], lat[2], xm[0], xm[1], xm[2])
            frame_into(xm[0], xm[1], xm[2], s * c0, s * c1, s * c2, frames[4])
            ok[3] = ok[4] = True
            origins[3] = mid
            origins[4] = mid
    toe = 1 if fin[1] else 0  # M2, else M1
    if fin[toe] and fin[2] and fin[3]:
        mtp = 0.5 * (p[2] + p[3])
        xt = p[toe] - mtp
        v = p[3] - p[2]
        c0, c1, c2 = cross(v[0], v[1], v[2], xt[0], xt[1], xt[2])
        frame_into(xt[0], xt[1], xt[2], s * c0, s * c1, s * c2, frames[5])
        ok[5] = True
        origins[5] = mtp


@kernel(error_model="numpy")
def stream_drivers(p, tables, angles, knee, leg):
    """Joint angles (7, rad), knee point (3, m) and leg frame (3, 3) of one frame of protocol
    markers p (13, 3), with the ``StreamDriverTables``. The 12 model vectors of
    ``drivers.raw_driver_angles`` (order: v2, v10 of midfoot_a; v9 of toes; v4 of rearfoot; v3 of
    midfoot_b; P5-P6 of rearfoot; P3-P4 of midfoot_b; v6 of leg_b; v5 of rearfoot; v12 of leg_b;
    v7, P8-P9 of leg_a) are F[vec_frame] @ vec_local. Returns False (outputs undefined) when a
    needed frame is missing or not finite."""
    t = StreamDriverTables(*tables)
    needed, vec_frame, vec_local, ref_phi, sign = t.needed, t.vec_frame, t.vec_local, t.ref_phi, t.sign
    frames = np.empty((6, 3, 3))
    ok = np.empty(6, dtype=np.bool_)
    origins = np.empty((6, 3))
    segment_frames_one(p, t.side_sign, frames, ok, origins)
    for f in range(6):
        if needed[f] or f == 0:
            if not ok[f]:
                return False
            for i in range(3):
                for j in range(3):
                    if not np.isfinite(frames[f, i, j]):
                        return False
    v = np.empty((12, 3))
    for q in range(12):
        F = frames[vec_frame[q]]
        for i in range(3):
            v[q, i] = F[i, 0] * vec_local[q, 0] + F[i, 1] * vec_local[q, 1] + F[i, 2] * vec_local[q, 2]
    phi = np.empty(7)
    phi[0] = projected_angle(v[1], v[2], v[0])
    phi[1] = projected_angle(v[5], v[4], v[3])
    phi[2] = projected_angle(v[3], v[6], v[4])
    phi[3] = projected_angle(v[4], v[1], v[6])
    c65 = np.empty(3)
    c54 = np.empty(3)
    c65[0], c65[1], c65[2] = cross(v[7, 0], v[7, 1], v[7, 2], v[8, 0], v[8, 1], v[8, 2])
    c54[0], c54[1], c54[2] = cross(v[8, 0], v[8, 1], v[8, 2], v[3, 0], v[3, 1], v[3, 2])
    phi[4] = projected_angle(v[9], c65, v[7])
    phi[5] = projected_angle(c65, c54, v[8])
    phi[6] = projected_angle(v[10], v[9], v[11])
    for q in range(7):
        d = phi[q] - ref_phi[q]
        angles[q] = sign[q] * np.arctan2(np.sin(d), np.cos(d))
    if t.mtp_fixed:
        angles[0] = 0.0
    knee[:] = origins[0]
    leg[:, :] = frames[0]
    return True


@kernel
def window_derivatives(rows, kind, h, vel, acc, omega, alpha):
    """Time derivatives of one frame's drivers from neighbouring frames, rows (m, 19) = angles (7),
    knee point (3), knee frame R (9, row-major), oldest first; the stencils of
    the whole-trial stencils (``np.gradient``, 3-point second differences). kind 0: central, rows 0..2, output row 1, h = span t2 - t0;
    1: end, 4 rows, output row 3 (first derivative (x3 - x2)/h, second 4-point one-sided);
    2: start, 4 rows, output row 0; 3: end, 3 rows, output row 2 (second: the 3-point value);
    4: start, 3 rows, output row 0 (h the frame spacing for kinds 1-4). Angular velocity
    omega = vee(dR/dt R^T), acceleration alpha = vee((d²R/dt² - [omega]x² R) R^T)."""
    n = rows.shape[1]
    if kind == 0:
        dt = 0.5 * h
        for i in range(n):
            vel[i] = (rows[2, i] - rows[0, i]) / h
            acc[i] = (rows[2, i] - 2 * rows[1, i] + rows[0, i]) / (dt * dt)
        r = 1
    elif kind == 1:
        for i in range(n):
            vel[i] = (rows[3, i] - rows[2, i]) / h
            acc[i] = (2.0 * rows[3, i] - 5.0 * rows[2, i] + 4.0 * rows[1, i] - rows[0, i]) / (h * h)
        r = 3
    elif kind == 2:
        for i in range(n):
            vel[i] = (rows[1, i] - rows[0, i]) / h
            acc[i] = (2.0 * rows[0, i] - 5.0 * rows[1, i] + 4.0 * rows[2, i] - rows[3, i]) / (h * h)
        r = 0
    elif kind == 3:
        for i in range(n):
            vel[i] = (rows[2, i] - rows[1, i]) / h
            acc[i] = (rows[2, i] - 2.0 * rows[1, i] + rows[0, i]) / (h * h)
        r = 2
    else:
        for i in range(n):
            vel[i] = (rows[1, i] - rows[0, i]) / h
            acc[i] = (rows[2, i] - 2.0 * rows[1, i] + rows[0, i]) / (h * h)
        r = 0
    R = rows[r, 10:19].copy().reshape(3, 3)
    rd = vel[10:19].copy().reshape(3, 3)
    rdd = acc[10:19].copy().reshape(3, 3)
    m = np.empty((3, 3))
    matmul3_bt_into(rd, R, m)
    vee_into(m, omega)
    w = np.zeros((3, 3))
    w[0, 1], w[0, 2], w[1, 2] = -omega[2], omega[1], -omega[0]
    w[1, 0], w[2, 0], w[2, 1] = omega[2], -omega[1], omega[0]
    ww = np.empty((3, 3))
    matmul3_into(w, w, ww)
    wwr = np.empty((3, 3))
    matmul3_into(ww, R, wwr)
    for i in range(3):
        for j in range(3):
            wwr[i, j] = rdd[i, j] - wwr[i, j]
    matmul3_bt_into(wwr, R, m)
    vee_into(m, alpha)


@kernel(error_model="numpy")
def loaded_region(cop, p):
    """The body under the COP (MODEL-NOTES item 8) of one frame: 0 '' (unknown), 1 rearfoot,
    2 midfoot, 3 toes, for the COP (3,) and the 13 protocol markers p (13, 3): along the
    horizontal heel M9 -> M2 axis (the MTP centre without M2) the COP's coordinate against those
    of the midtarsal centre (M5+M6)/2 and the MTP centre (M3+M4)/2."""
    hx, hy = p[8, 0], p[8, 1]
    mx, my = 0.5 * (p[2, 0] + p[3, 0]), 0.5 * (p[2, 1] + p[3, 1])
    tx, ty = 0.5 * (p[4, 0] + p[5, 0]), 0.5 * (p[4, 1] + p[5, 1])
    ox, oy = p[1, 0], p[1, 1]
    if not (np.isfinite(ox) and np.isfinite(oy)):
        ox, oy = mx, my
    ax, ay = ox - hx, oy - hy
    na = np.sqrt(ax * ax + ay * ay)
    ax, ay = ax / na, ay / na
    s = (cop[0] - hx) * ax + (cop[1] - hy) * ay
    s_mt = (tx - hx) * ax + (ty - hy) * ay
    s_mtp = (mx - hx) * ax + (my - hy) * ay
    if not (np.isfinite(s) and np.isfinite(s_mt) and np.isfinite(s_mtp)):
        return 0
    if s < s_mt:
        return 1
    if s < s_mtp:
        return 2
    return 3


@kernel
def loaded_regions(cop, p):
    """``loaded_region`` of every frame: cop (n, 3), p (n, 13, 3) -> (n,) codes."""
    out = np.zeros(cop.shape[0], dtype=np.int64)
    for k in range(cop.shape[0]):
        out[k] = loaded_region(cop[k], p[k])
    return out


@kernel(error_model="numpy")
def protocol_frame(frame_m, tables, out):
    """One frame of ``protocol.FrameMarkerMap.positions``: ``out`` (13, 3) = the frame's label
    positions ``frame_m`` (labels, 3) gathered (absent: NaN), weighted label combinations and
    static-cluster markers (origin + axes @ offset of the frame of three cluster markers: x to
    the second, z normal to the plane with the third, y = z × x), per the ``MarkerMapTables``."""
    t = MarkerMapTables(*tables)
    gather, combo_rows, combo_idx, combo_w = t.gather, t.combo_rows, t.combo_idx, t.combo_w
    cluster_rows, labels, offsets = t.cluster_rows, t.cluster_labels, t.cluster_offsets
    for k in range(out.shape[0]):
        g = gather[k]
        for c in range(3):
            out[k, c] = frame_m[g, c] if g >= 0 else np.nan
    for r in range(combo_rows.shape[0]):
        k = combo_rows[r]
        for c in range(3):
            acc = 0.0
            for j in range(combo_idx.shape[1]):
                if combo_idx[r, j] >= 0:
                    acc += combo_w[r, j] * frame_m[combo_idx[r, j], c]
            out[k, c] = acc
    for r in range(cluster_rows.shape[0]):
        ia, ib, ic = labels[r, 0], labels[r, 1], labels[r, 2]
        ax, ay, az = frame_m[ia, 0], frame_m[ia, 1], frame_m[ia, 2]
        x0, x1, x2 = frame_m[ib, 0] - ax, frame_m[ib, 1] - ay, frame_m[ib, 2] - az
        nx = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        x0, x1, x2 = x0 / nx, x1 / nx, x2 / nx
        c0, c1, c2 = frame_m[ic, 0] - ax, frame_m[ic, 1] - ay, frame_m[ic, 2] - az
        n0, n1, n2 = cross(x0, x1, x2, c0, c1, c2)
        nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        n0, n1, n2 = n0 / nn, n1 / nn, n2 / nn
        y0, y1, y2 = cross(n0, n1, n2, x0, x1, x2)
        o0, o1, o2 = offsets[r, 0], offsets[r, 1], offsets[r, 2]
        k = cluster_rows[r]
        out[k, 0] = ax + x0 * o0 + y0 * o1 + n0 * o2
        out[k, 1] = ay + x1 * o0 + y1 * o1 + n1 * o2
        out[k, 2] = az + x2 * o0 + y2 * o1 + n2 * o2
