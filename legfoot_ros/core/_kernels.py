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
