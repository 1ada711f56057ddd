"""Compiled row evaluations of the constraint equations and the multibody quantities built on
them (numba, cached on disk).

Each equation row r is

    Phi_r = sum_k w_k * term_k(q) + sum_c L_rc q_c - b_r(t) + const_r

where a term is a dot product x·y or a triple product x·(y×z) of vector expressions
E_e = Q[a_e] - Q[b_e] (Q the 21 slots of q, slot 21 meaning zero) and w_k = coef_k * f[factor_k]
with f = [1, sin theta_1..7, -cos theta_1..7] (or their time derivatives). The model's
structure is in the ``ConstraintTables`` (``LegFootModel.constraint_tables``); these loops only
do arithmetic. The Python wrappers are in ``kinematics``, ``dynamics`` and ``model``.

Each per-frame kernel ``name(..., tables, ...)`` is a thin entry that names the tables
(``ConstraintTables(*tables)``) and calls its body ``_name(..., t, ...)``, inlined by numba (as
into the batch loops, which build the NamedTuple once per call). The bodies read the table
fields into locals once, outside their loops: numba counts references to every array taken out
of a tuple, and such counting inside the loops, or across a call boundary, cost up to a third of
the small kernels (measured on ``reactions``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from legfoot_ros.core.kernels.compiled import kernel

from .geometry import cross, inv3_into, matmul3_into, rotate_about, triple

_NS = 21  # number of slots (9 points + 12 vectors); index 21 is the zero slot


class ConstraintTables(NamedTuple):
    """The fixed structure of a model's equation rows (``LegFootModel.constraint_tables``)."""

    expr: np.ndarray
    """(n_expr, 2) intp: slots a, b of each vector expression E = Q[a] - Q[b] (b = 21: Q[a])."""
    dot_terms: np.ndarray
    """(n_dot, 4) intp: row, expression i, expression j, factor of each dot term w E_i·E_j."""
    dot_coef: np.ndarray
    """(n_dot,) float: the constant of each dot term's weight (w = coef * f[factor])."""
    tri_terms: np.ndarray
    """(n_tri, 5) intp: row, expressions i, j, l, factor of each triple term w E_i·(E_j×E_l)."""
    tri_coef: np.ndarray
    """(n_tri,) float."""
    lin_terms: np.ndarray
    """(n_lin, 2) intp: row, coordinate of each nonzero of the linear part L."""
    lin_coef: np.ndarray
    """(n_lin,) float: its value."""
    const: np.ndarray
    """(n_rows,) float: constant of each row."""
    knee_rows: np.ndarray
    """(9,) intp: rows of the knee drivers (point P9, then v7, v8), minus their targets b(t)."""


class DriverTables(NamedTuple):
    """Anatomical angle -> driver angle theta = offset + sign * angle (``LegFootModel.driver_tables``)."""

    offsets: np.ndarray
    """(7,) rad: driver angles of the reference pose."""
    sign: np.ndarray
    """(7,): anatomical sign of each joint angle."""


class ReactionTables(NamedTuple):
    """Rows and slots the reactions are read from (``LegFootModel.reaction_tables``)."""

    rows_mtp: np.ndarray
    """(3,) intp: rows of the MTP point joint."""
    rows_midtarsal: np.ndarray
    """(3,) intp: rows of the midtarsal point joint."""
    rows_link: np.ndarray
    """(4,) intp: rows of the talus link (length, axes angle, link·v5, link·v6)."""
    rows_knee_point: np.ndarray
    """(3,) intp."""
    rows_knee_x: np.ndarray
    """(3,) intp."""
    rows_knee_y: np.ndarray
    """(3,) intp."""
    link_slots: np.ndarray
    """(6,) intp: slots of P7, P8, v5, v6, v7, v8."""
    proximal_slots: np.ndarray
    """(4, 4) intp: (r_i, r_j, u, v) of the proximal frame of each reaction joint."""
    proximal_xref_inv: np.ndarray
    """(4, 3, 3): inverse of each proximal frame's X = [r_j - r_i, u, v] in the reference pose."""


class TreeTables(NamedTuple):
    """The kinematic tree of the closed-form forward kinematics (``LegFootModel.tree_tables``)."""

    knee_xref_inv: np.ndarray
    """(3, 3): inverse of [v7, v8, v7 × v8] in the reference pose."""
    p9_ref: np.ndarray
    """(3,): the knee point P9 in the reference pose."""
    axis: np.ndarray
    """(n_joints, 3): unit axis of each tree joint (reference pose), from the leg down."""
    point: np.ndarray
    """(n_joints, 3): a point on each axis."""
    dof: np.ndarray
    """(n_joints,) intp: the joint angle each tree joint turns by."""
    slot_frame: np.ndarray
    """(21,) intp: the frame that carries each slot (0: leg_a, k + 1: child of joint k)."""
    q_ref: np.ndarray
    """(63,): the reference configuration."""


# ----------------------------------------------------------------------------- rows
@kernel
def expressions(q, expr):
    """The vector expressions (n_expr, 3) at q."""
    n = expr.shape[0]
    e = np.empty((n, 3))
    for k in range(n):
        a = 3 * expr[k, 0]
        b = expr[k, 1]
        if b < _NS:
            b3 = 3 * b
            for c in range(3):
                e[k, c] = q[a + c] - q[b3 + c]
        else:
            for c in range(3):
                e[k, c] = q[a + c]
    return e


@kernel
def _add_grad(jac, row, a, b, w, g0, g1, g2):
    jac[row, 3 * a] += w * g0
    jac[row, 3 * a + 1] += w * g1
    jac[row, 3 * a + 2] += w * g2
    if b < _NS:
        jac[row, 3 * b] -= w * g0
        jac[row, 3 * b + 1] -= w * g1
        jac[row, 3 * b + 2] -= w * g2


@kernel
def position(q, f0, knee_b, tables, phi, jac):
    """Fill phi (rows) and jac (rows x 63) at q; f0 (15) row weights, knee_b (9) knee targets,
    ``tables`` the ``ConstraintTables`` (or their packed tuple)."""
    _position(q, f0, knee_b, ConstraintTables(*tables), phi, jac)


@kernel(inline="always")
def _position(q, f0, knee_b, t, phi, jac):
    """``position`` with the NamedTuple itself (also the batch loop's body)."""
    ex, dt, dot_coef, tt, tri_coef = t.expr, t.dot_terms, t.dot_coef, t.tri_terms, t.tri_coef
    lin, lin_coef, knee_rows = t.lin_terms, t.lin_coef, t.knee_rows
    e = expressions(q, ex)
    phi[:] = t.const
    jac[:, :] = 0.0
    for k in range(lin.shape[0]):
        r = lin[k, 0]
        col = lin[k, 1]
        phi[r] += lin_coef[k] * q[col]
        jac[r, col] += lin_coef[k]
    for k in range(knee_rows.shape[0]):
        phi[knee_rows[k]] -= knee_b[k]
    for k in range(dt.shape[0]):
        w = dot_coef[k] * f0[dt[k, 3]]
        r = dt[k, 0]
        i = dt[k, 1]
        j = dt[k, 2]
        phi[r] += w * (e[i, 0] * e[j, 0] + e[i, 1] * e[j, 1] + e[i, 2] * e[j, 2])
        _add_grad(jac, r, ex[i, 0], ex[i, 1], w, e[j, 0], e[j, 1], e[j, 2])
        _add_grad(jac, r, ex[j, 0], ex[j, 1], w, e[i, 0], e[i, 1], e[i, 2])
    for k in range(tt.shape[0]):
        w = tri_coef[k] * f0[tt[k, 4]]
        r = tt[k, 0]
        i = tt[k, 1]
        j = tt[k, 2]
        m = tt[k, 3]
        x0, x1, x2 = e[i, 0], e[i, 1], e[i, 2]
        y0, y1, y2 = e[j, 0], e[j, 1], e[j, 2]
        z0, z1, z2 = e[m, 0], e[m, 1], e[m, 2]
        gx0, gx1, gx2 = cross(y0, y1, y2, z0, z1, z2)
        gy0, gy1, gy2 = cross(z0, z1, z2, x0, x1, x2)
        gz0, gz1, gz2 = cross(x0, x1, x2, y0, y1, y2)
        phi[r] += w * (x0 * gx0 + x1 * gx1 + x2 * gx2)
        _add_grad(jac, r, ex[i, 0], ex[i, 1], w, gx0, gx1, gx2)
        _add_grad(jac, r, ex[j, 0], ex[j, 1], w, gy0, gy1, gy2)
        _add_grad(jac, r, ex[m, 0], ex[m, 1], w, gz0, gz1, gz2)


@kernel
def velocity(q, f1, knee_bd, tables, nu):
    """Fill nu = -dPhi/dt (q held fixed); f1 (15) dw/dt, knee_bd (9) the knee targets' rates."""
    _velocity(q, f1, knee_bd, ConstraintTables(*tables), nu)


@kernel(inline="always")
def _velocity(q, f1, knee_bd, t, nu):
    """``velocity`` with the NamedTuple itself (also the batch loop's body)."""
    dt, dot_coef, tt, tri_coef, knee_rows = t.dot_terms, t.dot_coef, t.tri_terms, t.tri_coef, t.knee_rows
    e = expressions(q, t.expr)
    nu[:] = 0.0
    for k in range(knee_rows.shape[0]):
        nu[knee_rows[k]] += knee_bd[k]
    for k in range(dt.shape[0]):
        w = dot_coef[k] * f1[dt[k, 3]]
        if w != 0.0:
            i = dt[k, 1]
            j = dt[k, 2]
            nu[dt[k, 0]] -= w * (e[i, 0] * e[j, 0] + e[i, 1] * e[j, 1] + e[i, 2] * e[j, 2])
    for k in range(tt.shape[0]):
        w = tri_coef[k] * f1[tt[k, 4]]
        if w != 0.0:
            i = tt[k, 1]
            j = tt[k, 2]
            m = tt[k, 3]
            g0, g1, g2 = cross(e[j, 0], e[j, 1], e[j, 2], e[m, 0], e[m, 1], e[m, 2])
            nu[tt[k, 0]] -= w * (e[i, 0] * g0 + e[i, 1] * g1 + e[i, 2] * g2)


@kernel
def acceleration(q, qd, f, knee_bdd, tables, gamma):
    """Fill gamma = -(Phi_tt + 2 Phi_qt qd + (Phi_q qd)_q qd); f is (3, 15): w, dw/dt, d²w/dt²."""
    _acceleration(q, qd, f, knee_bdd, ConstraintTables(*tables), gamma)


@kernel(inline="always")
def _acceleration(q, qd, f, knee_bdd, t, gamma):
    """``acceleration`` with the NamedTuple itself (also the batch loop's body)."""
    dt, dot_coef, tt, tri_coef, knee_rows = t.dot_terms, t.dot_coef, t.tri_terms, t.tri_coef, t.knee_rows
    e = expressions(q, t.expr)
    ed = expressions(qd, t.expr)
    gamma[:] = 0.0
    for k in range(knee_rows.shape[0]):
        gamma[knee_rows[k]] += knee_bdd[k]
    for k in range(dt.shape[0]):
        fa = dt[k, 3]
        c = dot_coef[k]
        i = dt[k, 1]
        j = dt[k, 2]
        v = e[i, 0] * e[j, 0] + e[i, 1] * e[j, 1] + e[i, 2] * e[j, 2]
        vd = (ed[i, 0] * e[j, 0] + ed[i, 1] * e[j, 1] + ed[i, 2] * e[j, 2]
              + e[i, 0] * ed[j, 0] + e[i, 1] * ed[j, 1] + e[i, 2] * ed[j, 2])
        vdd = 2.0 * (ed[i, 0] * ed[j, 0] + ed[i, 1] * ed[j, 1] + ed[i, 2] * ed[j, 2])
        gamma[dt[k, 0]] -= c * (f[2, fa] * v + 2.0 * f[1, fa] * vd + f[0, fa] * vdd)
    for k in range(tt.shape[0]):
        fa = tt[k, 4]
        c = tri_coef[k]
        i = tt[k, 1]
        j = tt[k, 2]
        m = tt[k, 3]
        x0, x1, x2 = e[i, 0], e[i, 1], e[i, 2]
        y0, y1, y2 = e[j, 0], e[j, 1], e[j, 2]
        z0, z1, z2 = e[m, 0], e[m, 1], e[m, 2]
        dx0, dx1, dx2 = ed[i, 0], ed[i, 1], ed[i, 2]
        dy0, dy1, dy2 = ed[j, 0], ed[j, 1], ed[j, 2]
        dz0, dz1, dz2 = ed[m, 0], ed[m, 1], ed[m, 2]
        v = triple(x0, x1, x2, y0, y1, y2, z0, z1, z2)
        vd = (triple(dx0, dx1, dx2, y0, y1, y2, z0, z1, z2) + triple(x0, x1, x2, dy0, dy1, dy2, z0, z1, z2)
              + triple(x0, x1, x2, y0, y1, y2, dz0, dz1, dz2))
        vdd = 2.0 * (triple(dx0, dx1, dx2, dy0, dy1, dy2, z0, z1, z2)
                     + triple(dx0, dx1, dx2, y0, y1, y2, dz0, dz1, dz2)
                     + triple(x0, x1, x2, dy0, dy1, dy2, dz0, dz1, dz2))
        gamma[tt[k, 0]] -= c * (f[2, fa] * v + 2.0 * f[1, fa] * vd + f[0, fa] * vdd)


@kernel
def frame_factors(angles, angvel, angacc, knee_point, knee_vel, knee_acc, kx, ky, omega, alpha, tables, f, knee):
    """Fill f (3, 15) = row weights [1, sin theta, -cos theta] and their time derivatives, and
    knee (3, 9) = knee driver targets (P9, v7, v8) with first and second derivatives, from one
    frame's drivers (the fields of ``kinematics.DriverSample``) and the ``DriverTables``.
    Returns the knee axes' largest deviation from orthonormality (NaN if any input is NaN)."""
    return _frame_factors(angles, angvel, angacc, knee_point, knee_vel, knee_acc, kx, ky, omega, alpha,
                          DriverTables(*tables), f, knee)


@kernel(inline="always")
def _frame_factors(angles, angvel, angacc, knee_point, knee_vel, knee_acc, kx, ky, omega, alpha, t, f, knee):
    """``frame_factors`` with the NamedTuple itself (also the batch loop's body)."""
    offsets, sign = t.offsets, t.sign
    f[0, 0] = 1.0
    f[1, 0] = 0.0
    f[2, 0] = 0.0
    n = angles.shape[0]
    for k in range(n):
        th = offsets[k] + sign[k] * angles[k]
        td = sign[k] * angvel[k]
        tdd = sign[k] * angacc[k]
        s = np.sin(th)
        c = np.cos(th)
        f[0, 1 + k] = s
        f[0, 1 + n + k] = -c
        f[1, 1 + k] = c * td
        f[1, 1 + n + k] = s * td
        f[2, 1 + k] = -s * td * td + c * tdd
        f[2, 1 + n + k] = c * td * td + s * tdd
    w0, w1, w2 = omega[0], omega[1], omega[2]
    a0, a1, a2 = alpha[0], alpha[1], alpha[2]
    for c in range(3):
        knee[0, c] = knee_point[c]
        knee[1, c] = knee_vel[c]
        knee[2, c] = knee_acc[c]
    for b in range(2):
        v = kx if b == 0 else ky
        o = 3 + 3 * b
        d0, d1, d2 = cross(w0, w1, w2, v[0], v[1], v[2])
        e0, e1, e2 = cross(a0, a1, a2, v[0], v[1], v[2])
        g0, g1, g2 = cross(w0, w1, w2, d0, d1, d2)
        knee[0, o], knee[0, o + 1], knee[0, o + 2] = v[0], v[1], v[2]
        knee[1, o], knee[1, o + 1], knee[1, o + 2] = d0, d1, d2
        knee[2, o], knee[2, o + 1], knee[2, o + 2] = e0 + g0, e1 + g1, e2 + g2
    dev = max(abs(kx[0] * kx[0] + kx[1] * kx[1] + kx[2] * kx[2] - 1.0),
              abs(ky[0] * ky[0] + ky[1] * ky[1] + ky[2] * ky[2] - 1.0),
              abs(kx[0] * ky[0] + kx[1] * ky[1] + kx[2] * ky[2]))
    total = dev
    for k in range(3):
        total += knee[0, k] + knee[1, k] + knee[2, k] + omega[k] + alpha[k]
    for k in range(1, f.shape[1]):
        total += f[1, k] + f[2, k]
    if total != total:  # a NaN or inf somewhere
        return np.nan
    return dev


@kernel
def driver_angles(q, tables, out):
    """out (7) = phi = atan2(F_sin, F_cos) of every angle driver at q, rad (factor 1..n: F_cos,
    n+1..2n: F_sin of driver k, n = out.shape[0])."""
    _driver_angles(q, ConstraintTables(*tables), out)


@kernel(inline="always")
def _driver_angles(q, t, out):
    """``driver_angles`` with the NamedTuple itself (also the batch loop's body)."""
    dt, dot_coef, tt, tri_coef = t.dot_terms, t.dot_coef, t.tri_terms, t.tri_coef
    n_drivers = out.shape[0]
    e = expressions(q, t.expr)
    fc = np.zeros(n_drivers)
    fs = np.zeros(n_drivers)
    for k in range(dt.shape[0]):
        fa = dt[k, 3]
        if fa == 0:
            continue
        i = dt[k, 1]
        j = dt[k, 2]
        v = dot_coef[k] * (e[i, 0] * e[j, 0] + e[i, 1] * e[j, 1] + e[i, 2] * e[j, 2])
        if fa <= n_drivers:
            fc[fa - 1] += v
        else:
            fs[fa - 1 - n_drivers] += v
    for k in range(tt.shape[0]):
        fa = tt[k, 4]
        if fa == 0:
            continue
        i = tt[k, 1]
        j = tt[k, 2]
        m = tt[k, 3]
        v = tri_coef[k] * triple(e[i, 0], e[i, 1], e[i, 2], e[j, 0], e[j, 1], e[j, 2], e[m, 0], e[m, 1], e[m, 2])
        if fa <= n_drivers:
            fc[fa - 1] += v
        else:
            fs[fa - 1 - n_drivers] += v
    for k in range(n_drivers):
        out[k] = np.arctan2(fs[k], fc[k])


# ----------------------------------------------------------------------------- bodies and loads
@kernel
def frame_rotation(q, slots, xref_inv, out):
    """out (3, 3) = X X_ref^-1 with X = [r_j - r_i, u, v] from slots (i, j, u, v)."""
    i, j, u, v = 3 * slots[0], 3 * slots[1], 3 * slots[2], 3 * slots[3]
    for r in range(3):
        x0 = q[j + r] - q[i + r]
        x1 = q[u + r]
        x2 = q[v + r]
        for c in range(3):
            out[r, c] = x0 * xref_inv[0, c] + x1 * xref_inv[1, c] + x2 * xref_inv[2, c]


@kernel
def reactions(q, lam, tables, forces, local, knee_force, knee_moment):
    """Reaction forces (4, 3) of the proximal on the distal body (mtp, midtarsal,
    talocalcaneal, talocrural) in the lab and the proximal frames, and the knee wrench, from
    the multipliers lam and the ``ReactionTables``."""
    _reactions(q, lam, ReactionTables(*tables), forces, local, knee_force, knee_moment)


@kernel(inline="always")
def _reactions(q, lam, t, forces, local, knee_force, knee_moment):
    """``reactions`` with the NamedTuple itself (also the batch loop's body)."""
    ls, rl, kx, ky = t.link_slots, t.rows_link, t.rows_knee_x, t.rows_knee_y
    rows_mtp, rows_midtarsal, rows_knee_point = t.rows_mtp, t.rows_midtarsal, t.rows_knee_point
    proximal_slots, proximal_xref_inv = t.proximal_slots, t.proximal_xref_inv
    p7, p8, v5, v6, v7, v8 = 3 * ls[0], 3 * ls[1], 3 * ls[2], 3 * ls[3], 3 * ls[4], 3 * ls[5]
    for c in range(3):
        forces[0, c] = -lam[rows_mtp[c]]
        forces[1, c] = -lam[rows_midtarsal[c]]
        d = q[p7 + c] - q[p8 + c]
        ft = -(2.0 * lam[rl[0]] * d + lam[rl[2]] * q[v5 + c] + lam[rl[3]] * q[v6 + c])
        forces[2, c] = ft
        forces[3, c] = ft
        knee_force[c] = -lam[rows_knee_point[c]]
    x0, x1, x2 = cross(q[v7], q[v7 + 1], q[v7 + 2], -lam[kx[0]], -lam[kx[1]], -lam[kx[2]])
    y0, y1, y2 = cross(q[v8], q[v8 + 1], q[v8 + 2], -lam[ky[0]], -lam[ky[1]], -lam[ky[2]])
    knee_moment[0] = x0 + y0
    knee_moment[1] = x1 + y1
    knee_moment[2] = x2 + y2
    rot = np.empty((3, 3))
    for j in range(4):
        frame_rotation(q, proximal_slots[j], proximal_xref_inv[j], rot)
        for c in range(3):
            local[j, c] = rot[0, c] * forces[j, 0] + rot[1, c] * forces[j, 1] + rot[2, c] * forces[j, 2]


@kernel
def external_force(q, slots, force, point, moment, out):
    """Add to out (63) the generalized force of ``force`` at ``point`` and a free ``moment`` on
    the basic body with slots (r_i, r_j, u, v)."""
    i, j, u, v = 3 * slots[0], 3 * slots[1], 3 * slots[2], 3 * slots[3]
    x = np.empty((3, 3))
    for r in range(3):
        x[r, 0] = q[j + r] - q[i + r]
        x[r, 1] = q[u + r]
        x[r, 2] = q[v + r]
    xinv = np.empty((3, 3))
    inv3_into(x, xinv)
    c = np.zeros(3)
    for r in range(3):
        for k in range(3):
            c[r] += xinv[r, k] * (point[k] - q[i + k])
    # 1/2 [T]x X^-T
    t0, t1, t2 = moment[0], moment[1], moment[2]
    qm = np.empty((3, 3))
    for col in range(3):
        a0, a1, a2 = xinv[col, 0], xinv[col, 1], xinv[col, 2]
        m0, m1, m2 = cross(t0, t1, t2, a0, a1, a2)
        qm[0, col] = 0.5 * m0
        qm[1, col] = 0.5 * m1
        qm[2, col] = 0.5 * m2
    for r in range(3):
        out[i + r] += (1.0 - c[0]) * force[r] - qm[r, 0]
        out[j + r] += c[0] * force[r] + qm[r, 0]
        out[u + r] += c[1] * force[r] + qm[r, 1]
        out[v + r] += c[2] * force[r] + qm[r, 2]


@kernel
def forward_kinematics(delta, knee_point, kx, ky, tables, out):
    """Closed-form q (63): rotate the reference pose joint by joint from the knee frame down,
    by the tree joints' angles delta (7, rad, driver sense) from the knee pose.

    Frame 0 is leg_a (the knee frame), frame k+1 the child of tree joint k; ``slot_frame``
    gives the frame that carries each slot (``TreeTables``). (No separate inlined body, unlike
    the row kernels: measured 0.4 us slower per call so; the batch loop passes the tables on.)"""
    t = TreeTables(*tables)
    nj = t.dof.shape[0]
    rs = np.empty((nj + 1, 3, 3))
    ts = np.empty((nj + 1, 3))
    xl = np.empty((3, 3))
    z0, z1, z2 = cross(kx[0], kx[1], kx[2], ky[0], ky[1], ky[2])
    for r in range(3):
        xl[r, 0] = kx[r]
        xl[r, 1] = ky[r]
    xl[0, 2], xl[1, 2], xl[2, 2] = z0, z1, z2
    matmul3_into(xl, t.knee_xref_inv, rs[0])
    p9 = t.p9_ref
    for r in range(3):
        ts[0, r] = knee_point[r] - (rs[0, r, 0] * p9[0] + rs[0, r, 1] * p9[1] + rs[0, r, 2] * p9[2])
    rot = np.empty((3, 3))
    for k in range(nj):
        rotate_about(t.axis[k], delta[t.dof[k]], rot)
        p = t.point[k]
        matmul3_into(rs[k], rot, rs[k + 1])
        for r in range(3):
            ts[k + 1, r] = (ts[k, r] + (rs[k, r, 0] * p[0] + rs[k, r, 1] * p[1] + rs[k, r, 2] * p[2])
                            - (rs[k + 1, r, 0] * p[0] + rs[k + 1, r, 1] * p[1] + rs[k + 1, r, 2] * p[2]))
    q_ref = t.q_ref
    for s in range(t.slot_frame.shape[0]):
        fr = t.slot_frame[s]
        for r in range(3):
            acc = 0.0
            for c in range(3):
                acc += rs[fr, r, c] * q_ref[3 * s + c]
            out[3 * s + r] = acc + (ts[fr, r] if s < 9 else 0.0)


# ----------------------------------------------------------------------------- whole-trial loops
# (the NamedTuple built once per call, the bodies compiled once for the per-frame entries and these)


@kernel
def driver_angles_batch(q, tables, out):
    t = ConstraintTables(*tables)
    for k in range(q.shape[0]):
        _driver_angles(q[k], t, out[k])
