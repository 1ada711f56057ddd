"""Compiled row evaluations of the constraint equations (numba, cached on disk).

Each equation row r is

    Phi_r = sum_k w_k * term_k(q) + sum_c L_rc q_c - b_r(t) + const_r

where a term is a dot product x·y or a triple product x·(y×z) of vector expressions
E_e = Q[a_e] - Q[b_e] (Q the 21 slots of q, slot 21 meaning zero) and w_k = coef_k * f[factor_k]
with f = [1, sin theta_1..7, -cos theta_1..7] (or their time derivatives). The Python wrappers
in ``kinematics`` pass the model's structure arrays; these loops only do arithmetic.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_NS = 21  # number of slots (9 points + 12 vectors); index 21 is the zero slot


@njit(cache=True)
def _expressions(q, expr_a, expr_b):
    n = expr_a.shape[0]
    e = np.empty((n, 3))
    for k in range(n):
        a = 3 * expr_a[k]
        b = expr_b[k]
        if b < _NS:
            b3 = 3 * b
            for c in range(3):
                e[k, c] = q[a + c] - q[b3 + c]
        else:
            for c in range(3):
                e[k, c] = q[a + c]
    return e


@njit(cache=True)
def _cross(x0, x1, x2, y0, y1, y2):
    return x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0


@njit(cache=True)
def _add_grad(jac, row, a, b, w, g0, g1, g2):
    jac[row, 3 * a] += w * g0
    jac[row, 3 * a + 1] += w * g1
    jac[row, 3 * a + 2] += w * g2
    if b < _NS:
        jac[row, 3 * b] -= w * g0
        jac[row, 3 * b + 1] -= w * g1
        jac[row, 3 * b + 2] -= w * g2


@njit(cache=True)
def position(q, f0, knee_b, expr_a, expr_b, dot_row, dot_i, dot_j, dot_coef, dot_factor,
             tri_row, tri_i, tri_j, tri_l, tri_coef, tri_factor, lin_rows, lin_cols, lin_vals,
             const, knee_rows, phi, jac):
    """Fill phi (rows) and jac (rows x 63) at q."""
    e = _expressions(q, expr_a, expr_b)
    phi[:] = const
    jac[:, :] = 0.0
    for k in range(lin_rows.shape[0]):
        r = lin_rows[k]
        phi[r] += lin_vals[k] * q[lin_cols[k]]
        jac[r, lin_cols[k]] += lin_vals[k]
    for k in range(knee_rows.shape[0]):
        phi[knee_rows[k]] -= knee_b[k]
    for k in range(dot_row.shape[0]):
        w = dot_coef[k] * f0[dot_factor[k]]
        i = dot_i[k]
        j = dot_j[k]
        r = dot_row[k]
        phi[r] += w * (e[i, 0] * e[j, 0] + e[i, 1] * e[j, 1] + e[i, 2] * e[j, 2])
        _add_grad(jac, r, expr_a[i], expr_b[i], w, e[j, 0], e[j, 1], e[j, 2])
        _add_grad(jac, r, expr_a[j], expr_b[j], w, e[i, 0], e[i, 1], e[i, 2])
    for k in range(tri_row.shape[0]):
        w = tri_coef[k] * f0[tri_factor[k]]
        i = tri_i[k]
        j = tri_j[k]
        m = tri_l[k]
        r = tri_row[k]
        x0, x1, x2 = e[i, 0], e[i, 1], e[i, 2]
        y0, y1, y2 = e[j, 0], e[j, 1], e[j, 2]
        z0, z1, z2 = e[m, 0], e[m, 1], e[m, 2]
        gx0, gx1, gx2 = _cross(y0, y1, y2, z0, z1, z2)
        gy0, gy1, gy2 = _cross(z0, z1, z2, x0, x1, x2)
        gz0, gz1, gz2 = _cross(x0, x1, x2, y0, y1, y2)
        phi[r] += w * (x0 * gx0 + x1 * gx1 + x2 * gx2)
        _add_grad(jac, r, expr_a[i], expr_b[i], w, gx0, gx1, gx2)
        _add_grad(jac, r, expr_a[j], expr_b[j], w, gy0, gy1, gy2)
        _add_grad(jac, r, expr_a[m], expr_b[m], w, gz0, gz1, gz2)


@njit(cache=True)
def velocity(q, f1, knee_bd, expr_a, expr_b, dot_row, dot_i, dot_j, dot_coef, dot_factor,
             tri_row, tri_i, tri_j, tri_l, tri_coef, tri_factor, lin_rows, lin_cols, lin_vals,
             const, knee_rows, nu):
    """Fill nu = -dPhi/dt (q held fixed)."""
    e = _expressions(q, expr_a, expr_b)
    nu[:] = 0.0
    for k in range(knee_rows.shape[0]):
        nu[knee_rows[k]] += knee_bd[k]
    for k in range(dot_row.shape[0]):
        w = dot_coef[k] * f1[dot_factor[k]]
        if w != 0.0:
            i = dot_i[k]
            j = dot_j[k]
            nu[dot_row[k]] -= w * (e[i, 0] * e[j, 0] + e[i, 1] * e[j, 1] + e[i, 2] * e[j, 2])
    for k in range(tri_row.shape[0]):
        w = tri_coef[k] * f1[tri_factor[k]]
        if w != 0.0:
            i = tri_i[k]
            j = tri_j[k]
            m = tri_l[k]
            g0, g1, g2 = _cross(e[j, 0], e[j, 1], e[j, 2], e[m, 0], e[m, 1], e[m, 2])
            nu[tri_row[k]] -= w * (e[i, 0] * g0 + e[i, 1] * g1 + e[i, 2] * g2)


@njit(cache=True)
def _triple(a0, a1, a2, b0, b1, b2, c0, c1, c2):
    g0, g1, g2 = _cross(b0, b1, b2, c0, c1, c2)
    return a0 * g0 + a1 * g1 + a2 * g2


@njit(cache=True)
def acceleration(q, qd, f, knee_bdd, expr_a, expr_b, dot_row, dot_i, dot_j, dot_coef, dot_factor,
                 tri_row, tri_i, tri_j, tri_l, tri_coef, tri_factor, lin_rows, lin_cols, lin_vals,
                 const, knee_rows, gamma):
    """Fill gamma = -(Phi_tt + 2 Phi_qt qd + (Phi_q qd)_q qd); f is (3, 15): w, dw/dt, d²w/dt²."""
    e = _expressions(q, expr_a, expr_b)
    ed = _expressions(qd, expr_a, expr_b)
    gamma[:] = 0.0
    for k in range(knee_rows.shape[0]):
        gamma[knee_rows[k]] += knee_bdd[k]
    for k in range(dot_row.shape[0]):
        fa = dot_factor[k]
        c = dot_coef[k]
        i = dot_i[k]
        j = dot_j[k]
        v = e[i, 0] * e[j, 0] + e[i, 1] * e[j, 1] + e[i, 2] * e[j, 2]
        vd = (ed[i, 0] * e[j, 0] + ed[i, 1] * e[j, 1] + ed[i, 2] * e[j, 2]
              + e[i, 0] * ed[j, 0] + e[i, 1] * ed[j, 1] + e[i, 2] * ed[j, 2])
        vdd = 2.0 * (ed[i, 0] * ed[j, 0] + ed[i, 1] * ed[j, 1] + ed[i, 2] * ed[j, 2])
        gamma[dot_row[k]] -= c * (f[2, fa] * v + 2.0 * f[1, fa] * vd + f[0, fa] * vdd)
    for k in range(tri_row.shape[0]):
        fa = tri_factor[k]
        c = tri_coef[k]
        i = tri_i[k]
        j = tri_j[k]
        m = tri_l[k]
        x0, x1, x2 = e[i, 0], e[i, 1], e[i, 2]
        y0, y1, y2 = e[j, 0], e[j, 1], e[j, 2]
        z0, z1, z2 = e[m, 0], e[m, 1], e[m, 2]
        dx0, dx1, dx2 = ed[i, 0], ed[i, 1], ed[i, 2]
        dy0, dy1, dy2 = ed[j, 0], ed[j, 1], ed[j, 2]
        dz0, dz1, dz2 = ed[m, 0], ed[m, 1], ed[m, 2]
        v = _triple(x0, x1, x2, y0, y1, y2, z0, z1, z2)
        vd = (_triple(dx0, dx1, dx2, y0, y1, y2, z0, z1, z2) + _triple(x0, x1, x2, dy0, dy1, dy2, z0, z1, z2)
              + _triple(x0, x1, x2, y0, y1, y2, dz0, dz1, dz2))
        vdd = 2.0 * (_triple(dx0, dx1, dx2, dy0, dy1, dy2, z0, z1, z2)
                     + _triple(dx0, dx1, dx2, y0, y1, y2, dz0, dz1, dz2)
                     + _triple(x0, x1, x2, dy0, dy1, dy2, dz0, dz1, dz2))
        gamma[tri_row[k]] -= c * (f[2, fa] * v + 2.0 * f[1, fa] * vd + f[0, fa] * vdd)


@njit(cache=True)
def frame_factors(angles, angvel, angacc, offsets, sign, knee_point, knee_vel, knee_acc,
                  kx, ky, omega, alpha, f, knee):
    """Fill f (3, 15) = row weights [1, sin theta, -cos theta] and their time derivatives, and
    knee (3, 9) = knee driver targets (P9, v7, v8) with first and second derivatives.
    Returns the knee axes' largest deviation from orthonormality (NaN if any input is NaN)."""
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
        d0, d1, d2 = _cross(w0, w1, w2, v[0], v[1], v[2])
        e0, e1, e2 = _cross(a0, a1, a2, v[0], v[1], v[2])
        g0, g1, g2 = _cross(w0, w1, w2, d0, d1, d2)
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


@njit(cache=True)
def driver_angles(q, expr_a, expr_b, dot_i, dot_j, dot_coef, dot_factor, tri_i, tri_j, tri_l,
                  tri_coef, tri_factor, n_drivers, out):
    """out (7) = phi = atan2(F_sin, F_cos) of every angle driver at q, rad."""
    e = _expressions(q, expr_a, expr_b)
    fc = np.zeros(n_drivers)
    fs = np.zeros(n_drivers)
    for k in range(dot_i.shape[0]):
        fa = dot_factor[k]
        if fa == 0:
            continue
        i = dot_i[k]
        j = dot_j[k]
        v = dot_coef[k] * (e[i, 0] * e[j, 0] + e[i, 1] * e[j, 1] + e[i, 2] * e[j, 2])
        if fa <= n_drivers:
            fc[fa - 1] += v
        else:
            fs[fa - 1 - n_drivers] += v
    for k in range(tri_i.shape[0]):
        fa = tri_factor[k]
        if fa == 0:
            continue
        i = tri_i[k]
        j = tri_j[k]
        m = tri_l[k]
        v = tri_coef[k] * _triple(e[i, 0], e[i, 1], e[i, 2], e[j, 0], e[j, 1], e[j, 2], e[m, 0], e[m, 1], e[m, 2])
        if fa <= n_drivers:
            fc[fa - 1] += v
        else:
            fs[fa - 1 - n_drivers] += v
    for k in range(n_drivers):
        out[k] = np.arctan2(fs[k], fc[k])


@njit(cache=True)
def frame_rotation(q, slots, xref_inv, out):
    """out (3, 3) = X X_ref^-1 with X = [r_j - r_i, u, v] from slots (i, j, u, v)."""
    i, j, u, v = 3 * slots[0], 3 * slots[1], 3 * slots[2], 3 * slots[3]
    for r in range(3):
        x0 = q[j + r] - q[i + r]
        x1 = q[u + r]
        x2 = q[v + r]
        for c in range(3):
            out[r, c] = x0 * xref_inv[0, c] + x1 * xref_inv[1, c] + x2 * xref_inv[2, c]


@njit(cache=True)
def reactions(q, lam, rows_mtp, rows_midtarsal, rows_link, rows_knee_point, rows_knee_x, rows_knee_y,
              link_slots, proximal_slots, proximal_xref_inv, forces, local, knee_force, knee_moment):
    """Reaction forces (4, 3) of the proximal on the distal body (mtp, midtarsal,
    talocalcaneal, talocrural) in the lab and the proximal frames, and the knee wrench.
    link_slots: slots of P7, P8, v5, v6, v7, v8."""
    p7, p8, v5, v6, v7, v8 = (3 * link_slots[0], 3 * link_slots[1], 3 * link_slots[2],
                              3 * link_slots[3], 3 * link_slots[4], 3 * link_slots[5])
    for c in range(3):
        forces[0, c] = -lam[rows_mtp[c]]
        forces[1, c] = -lam[rows_midtarsal[c]]
        d = q[p7 + c] - q[p8 + c]
        ft = -(2.0 * lam[rows_link[0]] * d + lam[rows_link[2]] * q[v5 + c] + lam[rows_link[3]] * q[v6 + c])
        forces[2, c] = ft
        forces[3, c] = ft
        knee_force[c] = -lam[rows_knee_point[c]]
    x0, x1, x2 = _cross(q[v7], q[v7 + 1], q[v7 + 2], -lam[rows_knee_x[0]], -lam[rows_knee_x[1]], -lam[rows_knee_x[2]])
    y0, y1, y2 = _cross(q[v8], q[v8 + 1], q[v8 + 2], -lam[rows_knee_y[0]], -lam[rows_knee_y[1]], -lam[rows_knee_y[2]])
    knee_moment[0] = x0 + y0
    knee_moment[1] = x1 + y1
    knee_moment[2] = x2 + y2
    rot = np.empty((3, 3))
    for j in range(4):
        frame_rotation(q, proximal_slots[j], proximal_xref_inv[j], rot)
        for c in range(3):
            local[j, c] = rot[0, c] * forces[j, 0] + rot[1, c] * forces[j, 1] + rot[2, c] * forces[j, 2]


@njit(cache=True)
def external_force(q, slots, force, point, moment, out):
    """Add to out (63) the generalized force of ``force`` at ``point`` and a free ``moment`` on
    the basic body with slots (r_i, r_j, u, v)."""
    i, j, u, v = 3 * slots[0], 3 * slots[1], 3 * slots[2], 3 * slots[3]
    x = np.empty((3, 3))
    for r in range(3):
        x[r, 0] = q[j + r] - q[i + r]
        x[r, 1] = q[u + r]
        x[r, 2] = q[v + r]
    xinv = np.linalg.inv(x)
    c = np.zeros(3)
    for r in range(3):
        for k in range(3):
            c[r] += xinv[r, k] * (point[k] - q[i + k])
    # 1/2 [T]x X^-T
    t0, t1, t2 = moment[0], moment[1], moment[2]
    qm = np.empty((3, 3))
    for col in range(3):
        a0, a1, a2 = xinv[col, 0], xinv[col, 1], xinv[col, 2]
        m0, m1, m2 = _cross(t0, t1, t2, a0, a1, a2)
        qm[0, col] = 0.5 * m0
        qm[1, col] = 0.5 * m1
        qm[2, col] = 0.5 * m2
    for r in range(3):
        out[i + r] += (1.0 - c[0]) * force[r] - qm[r, 0]
        out[j + r] += c[0] * force[r] + qm[r, 0]
        out[u + r] += c[1] * force[r] + qm[r, 1]
        out[v + r] += c[2] * force[r] + qm[r, 2]


@njit(cache=True)
def _rotate_about(axis, angle, out):
    k0, k1, k2 = axis[0], axis[1], axis[2]
    s = np.sin(angle)
    c = 1.0 - np.cos(angle)
    out[0, 0] = 1.0 - c * (k1 * k1 + k2 * k2)
    out[0, 1] = -s * k2 + c * k0 * k1
    out[0, 2] = s * k1 + c * k0 * k2
    out[1, 0] = s * k2 + c * k0 * k1
    out[1, 1] = 1.0 - c * (k0 * k0 + k2 * k2)
    out[1, 2] = -s * k0 + c * k1 * k2
    out[2, 0] = -s * k1 + c * k0 * k2
    out[2, 1] = s * k0 + c * k1 * k2
    out[2, 2] = 1.0 - c * (k0 * k0 + k1 * k1)


@njit(cache=True)
def forward_kinematics(delta, knee_point, kx, ky, knee_xref_inv, p9_ref, tree_axis, tree_point,
                       tree_dof, slot_frame, q_ref, out):
    """Closed-form q (63): rotate the reference pose joint by joint from the knee frame down.

    Frame 0 is leg_a (the knee frame), frame k+1 the child of tree joint k; slot_frame gives
    the frame that carries each slot."""
    nj = tree_dof.shape[0]
    rs = np.empty((nj + 1, 3, 3))
    ts = np.empty((nj + 1, 3))
    xl = np.empty((3, 3))
    z0, z1, z2 = _cross(kx[0], kx[1], kx[2], ky[0], ky[1], ky[2])
    for r in range(3):
        xl[r, 0] = kx[r]
        xl[r, 1] = ky[r]
    xl[0, 2], xl[1, 2], xl[2, 2] = z0, z1, z2
    rs[0] = xl @ knee_xref_inv
    ts[0] = knee_point - rs[0] @ p9_ref
    rot = np.empty((3, 3))
    for k in range(nj):
        _rotate_about(tree_axis[k], delta[tree_dof[k]], rot)
        p = tree_point[k]
        rs[k + 1] = rs[k] @ rot
        ts[k + 1] = ts[k] + rs[k] @ p - rs[k + 1] @ p
    for s in range(slot_frame.shape[0]):
        fr = slot_frame[s]
        for r in range(3):
            acc = 0.0
            for c in range(3):
                acc += rs[fr, r, c] * q_ref[3 * s + c]
            out[3 * s + r] = acc + (ts[fr, r] if s < 9 else 0.0)


# ---------------------------------------------------------------- whole-trial loops
@njit(cache=True)
def factors_batch(angles, angvel, angacc, offsets, sign, knee_point, knee_vel, knee_acc, kx, ky,
                  omega, alpha, f, knee):
    for k in range(angles.shape[0]):
        frame_factors(angles[k], angvel[k], angacc[k], offsets, sign, knee_point[k], knee_vel[k], knee_acc[k],
                      kx[k], ky[k], omega[k], alpha[k], f[k], knee[k])


@njit(cache=True)
def forward_kinematics_batch(delta, knee_point, kx, ky, knee_xref_inv, p9_ref, tree_axis, tree_point,
                             tree_dof, slot_frame, q_ref, out):
    for k in range(delta.shape[0]):
        forward_kinematics(delta[k], knee_point[k], kx[k], ky[k], knee_xref_inv, p9_ref, tree_axis,
                           tree_point, tree_dof, slot_frame, q_ref, out[k])


@njit(cache=True)
def position_batch(q, f, knee, expr_a, expr_b, dot_row, dot_i, dot_j, dot_coef, dot_factor,
                   tri_row, tri_i, tri_j, tri_l, tri_coef, tri_factor, lin_rows, lin_cols, lin_vals,
                   const, knee_rows, phi, jac):
    for k in range(q.shape[0]):
        position(q[k], f[k, 0], knee[k, 0], expr_a, expr_b, dot_row, dot_i, dot_j, dot_coef, dot_factor,
                 tri_row, tri_i, tri_j, tri_l, tri_coef, tri_factor, lin_rows, lin_cols, lin_vals,
                 const, knee_rows, phi[k], jac[k])


@njit(cache=True)
def velocity_batch(q, f, knee, expr_a, expr_b, dot_row, dot_i, dot_j, dot_coef, dot_factor,
                   tri_row, tri_i, tri_j, tri_l, tri_coef, tri_factor, lin_rows, lin_cols, lin_vals,
                   const, knee_rows, nu):
    for k in range(q.shape[0]):
        velocity(q[k], f[k, 1], knee[k, 1], expr_a, expr_b, dot_row, dot_i, dot_j, dot_coef, dot_factor,
                 tri_row, tri_i, tri_j, tri_l, tri_coef, tri_factor, lin_rows, lin_cols, lin_vals,
                 const, knee_rows, nu[k])


@njit(cache=True)
def acceleration_batch(q, qd, f, knee, expr_a, expr_b, dot_row, dot_i, dot_j, dot_coef, dot_factor,
                       tri_row, tri_i, tri_j, tri_l, tri_coef, tri_factor, lin_rows, lin_cols, lin_vals,
                       const, knee_rows, gamma):
    for k in range(q.shape[0]):
        acceleration(q[k], qd[k], f[k], knee[k, 2], expr_a, expr_b, dot_row, dot_i, dot_j, dot_coef,
                     dot_factor, tri_row, tri_i, tri_j, tri_l, tri_coef, tri_factor, lin_rows, lin_cols,
                     lin_vals, const, knee_rows, gamma[k])


@njit(cache=True)
def external_force_batch(q, body_slots, body_index, force, point, moment, out):
    """Add each frame's load (body_index < 0: none) to out (N, 63)."""
    for k in range(q.shape[0]):
        b = body_index[k]
        if b >= 0:
            external_force(q[k], body_slots[b], force[k], point[k], moment[k], out[k])


@njit(cache=True)
def reactions_batch(q, lam, rows_mtp, rows_midtarsal, rows_link, rows_knee_point, rows_knee_x, rows_knee_y,
                    link_slots, proximal_slots, proximal_xref_inv, forces, local, knee_force, knee_moment):
    for k in range(q.shape[0]):
        reactions(q[k], lam[k], rows_mtp, rows_midtarsal, rows_link, rows_knee_point, rows_knee_x, rows_knee_y,
                  link_slots, proximal_slots, proximal_xref_inv, forces[k], local[k], knee_force[k],
                  knee_moment[k])


@njit(cache=True)
def driver_angles_batch(q, expr_a, expr_b, dot_i, dot_j, dot_coef, dot_factor, tri_i, tri_j, tri_l,
                        tri_coef, tri_factor, n_drivers, out):
    for k in range(q.shape[0]):
        driver_angles(q[k], expr_a, expr_b, dot_i, dot_j, dot_coef, dot_factor, tri_i, tri_j, tri_l,
                      tri_coef, tri_factor, n_drivers, out[k])


# --------------------------------------------------------------------------- streaming filters
# (``filters.CausalButterworth`` / ``filters.FixedLagSmoother`` fast paths; the Python code
# there is the reference they are tested against.)


@njit(cache=True)
def causal_step(x, sos, zi_unit, state, active, in_gap, gap_count, nan_frames, y):
    """One frame of the gap-aware transposed-direct-form-II ``sosfilt`` over channels.

    x (C,) in, y (C,) out (NaN where x is NaN); state (n_sec, C, 2), active/in_gap (C,) bool,
    gap_count/nan_frames (C,) int64 are updated in place, as ``CausalButterworth.step`` does."""
    n_sec = sos.shape[0]
    for c in range(x.shape[0]):
        v = x[c]
        if not np.isfinite(v):
            if not in_gap[c]:
                gap_count[c] += 1
            nan_frames[c] += 1
            in_gap[c] = True
            active[c] = False
            y[c] = np.nan
            continue
        in_gap[c] = False
        if not active[c]:
            for i in range(n_sec):
                state[i, c, 0] = zi_unit[i, 0] * v
                state[i, c, 1] = zi_unit[i, 1] * v
        active[c] = True
        for i in range(n_sec):
            out = sos[i, 0] * v + state[i, c, 0]
            state[i, c, 0] = sos[i, 1] * v - sos[i, 4] * out + state[i, c, 1]
            state[i, c, 1] = sos[i, 2] * v - sos[i, 5] * out
            v = out
        y[c] = v


@njit(cache=True)
def _sos_run(sos, z, state, out):
    """Filter the 1-D ``z`` through ``sos`` from ``state`` (n_sec, 2; updated) into ``out``."""
    n_sec = sos.shape[0]
    for t in range(z.shape[0]):
        v = z[t]
        for i in range(n_sec):
            o = sos[i, 0] * v + state[i, 0]
            state[i, 0] = sos[i, 1] * v - sos[i, 4] * o + state[i, 1]
            state[i, 1] = sos[i, 2] * v - sos[i, 5] * o
            v = o
        out[t] = v


@njit(cache=True)
def fixed_lag_push(x, j, L, pad, sos, zi_unit, state, active, in_gap, gap_count, nan_frames, xr, yr, sr, run):
    """Take one frame into a ``FixedLagSmoother``'s rings at slot ``j``: causal step, raw sample,
    forward output and state; ``run`` (C,) counts each channel's consecutive finite samples.

    When a segment reaches ``pad + 1`` samples its forward pass is redone from the odd extension
    of its start (``2 x_s - x_{s+pad..s+1}``, steady state of the first extended value), as
    ``sosfiltfilt`` starts a signal, and the carried state replaced by the redone one."""
    C = x.shape[0]
    n_sec = sos.shape[0]
    y = np.empty(C)
    causal_step(x, sos, zi_unit, state, active, in_gap, gap_count, nan_frames, y)
    st = np.empty((n_sec, 2))
    ext = np.empty(2 * pad + 1)
    out = np.empty(2 * pad + 1)
    for c in range(C):
        xr[j, c] = x[c]
        yr[j, c] = y[c]
        for i in range(n_sec):
            sr[j, i, c, 0] = state[i, c, 0]
            sr[j, i, c, 1] = state[i, c, 1]
        if np.isfinite(x[c]):
            run[c] += 1
        else:
            run[c] = 0
        if pad > 0 and run[c] == pad + 1:
            x0 = xr[(j - pad) % L, c]
            for t in range(pad):
                ext[t] = 2.0 * x0 - xr[(j - t) % L, c]  # 2 x_s - x_{s+pad-t}
            for t in range(pad + 1):
                ext[pad + t] = xr[(j - pad + t) % L, c]
            for i in range(n_sec):
                st[i, 0] = zi_unit[i, 0] * ext[0]
                st[i, 1] = zi_unit[i, 1] * ext[0]
            # run the extension, then the segment frame by frame, keeping the states
            _sos_run(sos, ext[:pad], st, out)
            for t in range(pad + 1):
                jj = (j - pad + t) % L
                _sos_run(sos, ext[pad + t:pad + t + 1], st, out[pad + t:pad + t + 1])
                yr[jj, c] = out[pad + t]
                for i in range(n_sec):
                    sr[jj, i, c, 0] = st[i, 0]
                    sr[jj, i, c, 1] = st[i, 1]
            for i in range(n_sec):
                state[i, c, 0] = st[i, 0]
                state[i, c, 1] = st[i, 1]


@njit(cache=True)
def _stencil_at(z, m, i, dt):
    """First and second derivative at index i of z[:m], the stencils of
    ``filters._stencil_derivatives`` (central inside, one-sided at the ends)."""
    if m < 3:
        return np.nan, np.nan
    if i == 0:
        d1 = (-3.0 * z[0] + 4.0 * z[1] - z[2]) / (2.0 * dt)
    elif i == m - 1:
        d1 = (3.0 * z[m - 1] - 4.0 * z[m - 2] + z[m - 3]) / (2.0 * dt)
    else:
        d1 = (z[i + 1] - z[i - 1]) / (2.0 * dt)
    if i > 0 and i < m - 1:
        d2 = (z[i + 1] - 2.0 * z[i] + z[i - 1]) / dt ** 2
    elif m == 3:
        d2 = (z[2] - 2.0 * z[1] + z[0]) / dt ** 2
    elif i == 0:
        d2 = (2.0 * z[0] - 5.0 * z[1] + 4.0 * z[2] - z[3]) / dt ** 2
    else:
        d2 = (2.0 * z[m - 1] - 5.0 * z[m - 2] + 4.0 * z[m - 3] - z[m - 4]) / dt ** 2
    return d1, d2


@njit(cache=True)
def fixed_lag_estimate(n, k, L, lag, pad, margin, dt, derivatives, sos, zi_unit, weights, xr, yr, sr, run,
                       value, d1, d2):
    """Estimates of frame ``n`` (<= newest frame ``k``) of every channel from the rings, as
    ``FixedLagSmoother._estimate_reference``: the linear ``weights`` (3, K) where the whole
    window is one segment and n = k - lag; else the explicit backward pass of the segment
    holding n, closed at its last frame in the window (odd padding), or the raw samples of a
    closed segment of at most ``pad`` frames."""
    C = xr.shape[1]
    n_sec = sos.shape[0]
    oldest = k - L + 1
    value[:] = np.nan
    d1[:] = np.nan
    d2[:] = np.nan
    if n < 0 or n > k:
        return
    m_fast = lag + margin + 1
    buf = np.empty(L + pad)
    z = np.empty(L + pad)
    st = np.empty((n_sec, 2))
    for c in range(C):
        if run[c] >= L and n == k - lag:
            e0 = 0.0
            e1 = 0.0
            e2 = 0.0
            f = 0
            for t in range(m_fast):
                v = yr[(n - margin + t) % L, c]
                e0 += weights[0, f] * v
                e1 += weights[1, f] * v
                e2 += weights[2, f] * v
                f += 1
            for t in range(pad + 1):
                v = xr[(k - pad + t) % L, c]
                e0 += weights[0, f] * v
                e1 += weights[1, f] * v
                e2 += weights[2, f] * v
                f += 1
            ik = k % L
            for i in range(n_sec):
                for q in range(2):
                    v = sr[ik, i, c, q]
                    e0 += weights[0, f] * v
                    e1 += weights[1, f] * v
                    e2 += weights[2, f] * v
                    f += 1
            value[c] = e0
            d1[c] = e1
            d2[c] = e2
            continue
        # segment bounds (window rows, row r = frame oldest + r)
        i = n - oldest
        if not np.isfinite(xr[n % L, c]) or i < 0:
            continue
        e = i
        while e + 1 < L and np.isfinite(xr[(oldest + e + 1) % L, c]):
            e += 1
        s = i
        while s > 0 and np.isfinite(xr[(oldest + s - 1) % L, c]):
            s -= 1
        seg_len = e - s + 1
        ended = e < L - 1
        a = max(s, i - margin)
        m = e - a + 1
        if ended and seg_len <= pad:
            for t in range(m):
                z[t] = xr[(oldest + a + t) % L, c]
        else:
            p = min(pad, seg_len - 1)
            for t in range(m):
                buf[t] = yr[(oldest + a + t) % L, c]
            ie = (oldest + e) % L
            if p > 0:
                xe = xr[ie, c]
                for t in range(p):
                    z[t] = 2.0 * xe - xr[(oldest + e - 1 - t) % L, c]
                for q in range(n_sec):
                    st[q, 0] = sr[ie, q, c, 0]
                    st[q, 1] = sr[ie, q, c, 1]
                _sos_run(sos, z[:p], st, buf[m:m + p])
            tot = m + p
            for t in range(tot):  # reversed
                z[t] = buf[tot - 1 - t]
            for q in range(n_sec):
                st[q, 0] = zi_unit[q, 0] * z[0]
                st[q, 1] = zi_unit[q, 1] * z[0]
            _sos_run(sos, z[:tot], st, buf[:tot])
            for t in range(m):  # reverse back; the first m are frames a..e
                z[t] = buf[tot - 1 - t]
        value[c] = z[i - a]
        if derivatives:
            g1, g2 = _stencil_at(z, m, i - a, dt)
            d1[c] = g1
            d2[c] = g2


# --------------------------------------------------------------------------- streaming kinematics
# (one frame of ``protocol.segment_frames`` + ``drivers.raw_driver_angles``; ``streaming`` uses
# them, and the tests compare them with those reference functions.)


@njit(cache=True, error_model="numpy")
def _frame_into(x0, x1, x2, h0, h1, h2, out):
    """``protocol._frame``: columns x = unit(x), y = unit(hint × x), z = x × y, into out (3, 3)."""
    nx = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / nx, x1 / nx, x2 / nx
    y0, y1, y2 = _cross(h0, h1, h2, x0, x1, x2)
    ny = np.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 / ny, y1 / ny, y2 / ny
    z0, z1, z2 = _cross(x0, x1, x2, y0, y1, y2)
    out[0, 0], out[1, 0], out[2, 0] = x0, x1, x2
    out[0, 1], out[1, 1], out[2, 1] = y0, y1, y2
    out[0, 2], out[1, 2], out[2, 2] = z0, z1, z2


@njit(cache=True, error_model="numpy")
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
        c0, c1, c2 = _cross(z0, z1, z2, lk[0], lk[1], lk[2])
        _frame_into(s * c0, s * c1, s * c2, z0, z1, z2, frames[0])
        c0, c1, c2 = _cross(z0, z1, z2, la[0], la[1], la[2])
        _frame_into(s * c0, s * c1, s * c2, z0, z1, z2, frames[1])
        ok[0] = ok[1] = True
        origins[0] = kn
        origins[1] = a
    if fin[4] and fin[5] and fin[8]:  # M5 M6 M9
        mid = 0.5 * (p[4] + p[5])
        x = mid - p[8]
        lat = p[5] - p[4]
        c0, c1, c2 = _cross(lat[0], lat[1], lat[2], x[0], x[1], x[2])
        _frame_into(x[0], x[1], x[2], s * c0, s * c1, s * c2, frames[2])
        ok[2] = True
        origins[2] = p[8]
        if fin[2] and fin[3]:  # M3 M4
            mtp = 0.5 * (p[2] + p[3])
            xm = mtp - mid
            v = p[3] - p[2]
            c0, c1, c2 = _cross(v[0], v[1], v[2], xm[0], xm[1], xm[2])
            _frame_into(xm[0], xm[1], xm[2], s * c0, s * c1, s * c2, frames[3])
            c0, c1, c2 = _cross(lat[0], lat[1], lat[2], xm[0], xm[1], xm[2])
            _frame_into(xm[0], xm[1], xm[2], s * c0, s * c1, s * c2, frames[4])
            ok[3] = ok[4] = True
            origins[3] = mid
            origins[4] = mid
    toe = 1 if fin[1] else 0  # M2, else M1
    if fin[toe] and fin[2] and fin[3]:
        mtp = 0.5 * (p[2] + p[3])
        xt = p[toe] - mtp
        v = p[3] - p[2]
        c0, c1, c2 = _cross(v[0], v[1], v[2], xt[0], xt[1], xt[2])
        _frame_into(xt[0], xt[1], xt[2], s * c0, s * c1, s * c2, frames[5])
        ok[5] = True
        origins[5] = mtp


@njit(cache=True, error_model="numpy")
def _driver_angle(u, w, a):
    """``drivers._angle`` of one frame: atan2(a·(u_p × w_p), u_p · w_p), projections normal to a."""
    na = np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    a0, a1, a2 = a[0] / na, a[1] / na, a[2] / na
    du = u[0] * a0 + u[1] * a1 + u[2] * a2
    dw = w[0] * a0 + w[1] * a1 + w[2] * a2
    u0, u1, u2 = u[0] - du * a0, u[1] - du * a1, u[2] - du * a2
    w0, w1, w2 = w[0] - dw * a0, w[1] - dw * a1, w[2] - dw * a2
    c0, c1, c2 = _cross(u0, u1, u2, w0, w1, w2)
    return np.arctan2(a0 * c0 + a1 * c1 + a2 * c2, u0 * w0 + u1 * w1 + u2 * w2)


@njit(cache=True, error_model="numpy")
def stream_drivers(p, s, vec_frame, vec_local, needed, ref_phi, sign, mtp_fixed, angles, knee, leg):
    """Joint angles (7, rad), knee point (3, m) and leg frame (3, 3) of one frame of protocol
    markers p (13, 3). The 12 model vectors of ``drivers.raw_driver_angles`` (order: v2, v10 of
    midfoot_a; v9 of toes; v4 of rearfoot; v3 of midfoot_b; P5-P6 of rearfoot; P3-P4 of
    midfoot_b; v6 of leg_b; v5 of rearfoot; v12 of leg_b; v7, P8-P9 of leg_a) are
    F[vec_frame] @ vec_local (vec_local = F_ref^T v_ref). Returns False (outputs undefined)
    when a needed frame (``needed`` (6,) bool) is missing or not finite."""
    frames = np.empty((6, 3, 3))
    ok = np.empty(6, dtype=np.bool_)
    origins = np.empty((6, 3))
    segment_frames_one(p, s, frames, ok, origins)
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
    phi[0] = _driver_angle(v[1], v[2], v[0])
    phi[1] = _driver_angle(v[5], v[4], v[3])
    phi[2] = _driver_angle(v[3], v[6], v[4])
    phi[3] = _driver_angle(v[4], v[1], v[6])
    c65 = np.empty(3)
    c54 = np.empty(3)
    c65[0], c65[1], c65[2] = _cross(v[7, 0], v[7, 1], v[7, 2], v[8, 0], v[8, 1], v[8, 2])
    c54[0], c54[1], c54[2] = _cross(v[8, 0], v[8, 1], v[8, 2], v[3, 0], v[3, 1], v[3, 2])
    phi[4] = _driver_angle(v[9], c65, v[7])
    phi[5] = _driver_angle(c65, c54, v[8])
    phi[6] = _driver_angle(v[10], v[9], v[11])
    for q in range(7):
        d = phi[q] - ref_phi[q]
        angles[q] = sign[q] * np.arctan2(np.sin(d), np.cos(d))
    if mtp_fixed:
        angles[0] = 0.0
    knee[:] = origins[0]
    leg[:, :] = frames[0]
    return True


@njit(cache=True)
def _vee_into(m, out):
    out[0] = 0.5 * (m[2, 1] - m[1, 2])
    out[1] = 0.5 * (m[0, 2] - m[2, 0])
    out[2] = 0.5 * (m[1, 0] - m[0, 1])


@njit(cache=True)
def window_derivatives(rows, kind, h, vel, acc, omega, alpha):
    """Time derivatives of one frame's drivers from neighbouring frames, rows (m, 19) = angles (7),
    knee point (3), knee frame R (9, row-major), oldest first; the stencils of
    ``drivers.with_derivatives``. kind 0: central, rows 0..2, output row 1, h = span t2 - t0;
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
    _vee_into(rd @ R.T, omega)
    w = np.zeros((3, 3))
    w[0, 1], w[0, 2], w[1, 2] = -omega[2], omega[1], -omega[0]
    w[1, 0], w[2, 0], w[2, 1] = omega[2], -omega[1], omega[0]
    _vee_into((rdd - w @ w @ R) @ R.T, alpha)


@njit(cache=True, error_model="numpy")
def loaded_region(cop, p):
    """``forceplates.loaded_body`` of one frame: 0 '' (unknown), 1 rearfoot, 2 midfoot, 3 toes,
    for the COP (3,) and the 13 protocol markers p (13, 3)."""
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


@njit(cache=True)
def planted_step(before, now, after, span_s, sole, lowest):
    """``streaming.StreamingLegProcessor._planted``: a sole marker (rows ``sole`` of the (13, 3)
    markers) within 3 cm of its lowest height so far (``lowest`` (3,), updated) and moving
    slower than 0.5 m/s horizontally between ``before`` and ``after`` (``span_s`` apart)."""
    out = False
    for q in range(sole.shape[0]):
        i = sole[q]
        z = now[i, 2]
        if not np.isfinite(z):
            continue
        if z < lowest[q]:
            lowest[q] = z
        vx = (after[i, 0] - before[i, 0]) / span_s
        vy = (after[i, 1] - before[i, 1]) / span_s
        if z < lowest[q] + 0.03 and np.sqrt(vx * vx + vy * vy) < 0.5:
            out = True
    return out


@njit(cache=True)
def quaternions_xyzw(r, out):
    """Unit quaternions out (n, 4), x, y, z, w with w >= 0, of rotation matrices r (n, 3, 3), by
    Shepperd's method (the largest of 4w², 4x², 4y², 4z² from a square root, no division by a
    small number, near 180° included)."""
    for i in range(r.shape[0]):
        m = r[i]
        t = m[0, 0] + m[1, 1] + m[2, 2]
        if t >= m[0, 0] and t >= m[1, 1] and t >= m[2, 2]:
            s = 2.0 * np.sqrt(max(1.0 + t, 0.0))
            x, y, z, w = m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], s * s / 4.0
        elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
            s = 2.0 * np.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
            x, y, z, w = s * s / 4.0, m[0, 1] + m[1, 0], m[0, 2] + m[2, 0], m[2, 1] - m[1, 2]
        elif m[1, 1] >= m[2, 2]:
            s = 2.0 * np.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 0.0))
            x, y, z, w = m[0, 1] + m[1, 0], s * s / 4.0, m[1, 2] + m[2, 1], m[0, 2] - m[2, 0]
        else:
            s = 2.0 * np.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 0.0))
            x, y, z, w = m[0, 2] + m[2, 0], m[1, 2] + m[2, 1], s * s / 4.0, m[1, 0] - m[0, 1]
        norm = np.sqrt(x * x + y * y + z * z + w * w)
        if norm == 0.0:
            norm = 1.0
        if w < 0.0:
            norm = -norm
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = x / norm, y / norm, z / norm, w / norm


@njit(cache=True, error_model="numpy")
def protocol_frame(frame_m, gather, combo_rows, combo_idx, combo_w, cluster_rows, cluster_labels, cluster_offsets,
                   out):
    """One frame of ``protocol.FrameMarkerMap.positions``: ``out`` (13, 3) = the frame's label
    positions ``frame_m`` (labels, 3) gathered (``gather`` -1: absent, NaN), weighted label
    combinations (``combo_idx``/``combo_w`` rows padded with -1/0) and static-cluster markers
    (origin + axes @ offset of the frame of three cluster markers: x to the second, z normal to
    the plane with the third, y = z × x)."""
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
        ia, ib, ic = cluster_labels[r, 0], cluster_labels[r, 1], cluster_labels[r, 2]
        ax, ay, az = frame_m[ia, 0], frame_m[ia, 1], frame_m[ia, 2]
        x0, x1, x2 = frame_m[ib, 0] - ax, frame_m[ib, 1] - ay, frame_m[ib, 2] - az
        nx = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        x0, x1, x2 = x0 / nx, x1 / nx, x2 / nx
        c0, c1, c2 = frame_m[ic, 0] - ax, frame_m[ic, 1] - ay, frame_m[ic, 2] - az
        n0, n1, n2 = _cross(x0, x1, x2, c0, c1, c2)
        nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        n0, n1, n2 = n0 / nn, n1 / nn, n2 / nn
        y0, y1, y2 = _cross(n0, n1, n2, x0, x1, x2)
        o0, o1, o2 = cluster_offsets[r, 0], cluster_offsets[r, 1], cluster_offsets[r, 2]
        k = cluster_rows[r]
        out[k, 0] = ax + x0 * o0 + y0 * o1 + n0 * o2
        out[k, 1] = ay + x1 * o0 + y1 * o1 + n1 * o2
        out[k, 2] = az + x2 * o0 + y2 * o1 + n2 * o2
