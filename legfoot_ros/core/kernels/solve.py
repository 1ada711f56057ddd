"""One frame of inverse dynamics in one compiled call (numba, cached on disk).

``frame`` does what ``dynamics.InverseDynamicsSolver`` needs of a frame, in the order of the
thesis (eqs. 4.5-4.9, 4.23): the driver row weights, the closed-form first guess (or a given
one), Newton-Raphson on Phi = 0, the LU of the 63 independent rows of Phi_q, velocities,
accelerations, the right-hand side g - M qdd + Q_ext, the multipliers from Phi_q^T lambda, the
reactions and the joint angles of the solved configuration. Every step is a kernel of ``rows``;
this module adds the LU and runs them without returning to Python between the steps (the
Python sequence cost 80-90 us a frame, about half of it call overhead and half LAPACK's dense
LU of a matrix 8 % full).

The constraint Jacobian has 328 nonzeros of 3969, at fixed places (``LegFootModel.jacobian_pattern``),
and little fill. A frame's LU is static where it can be: ``lu_analyse`` takes a row order
(partial pivoting's on a frame) and computes once the pattern of L + U in that order (about 700
entries) and the list of its eliminations (about 1,600 updates); ``lu_refactor`` then factors each
frame's Jacobian over that pattern alone, gathering its 330 entries straight from the Jacobian
(no pivot search, no scan of zeros, no gather of the factors), and checks every pivot against
its column (``PIVOT_THRESHOLD``). The row order is analysed once per work set, from the model's
reference pose standing (``dynamics._frame_work``), and never changed: a frame's result depends on
that frame alone, whatever was solved before it. A frame whose pivot fails is factored by partial
pivoting (``lu_factor``: the dense array, skipping its zeros, then its nonzeros gathered by rows,
``lu_compact``): on the shared gait trials 9-17 % of the frames. Both give the CSR form the solves take
(``lu_solve``, ``lu_solve_transposed``). The tests compare them with LAPACK's
(``scipy.linalg.lu_factor``/``lu_solve``) on the model's Jacobians and on random matrices.
"""

from __future__ import annotations

import numpy as np
from legfoot_ros.core.kernels.compiled import kernel

from .rows import (ConstraintTables, DriverTables, ReactionTables, _acceleration, _driver_angles, _frame_factors,
                   _position, _reactions, _velocity, external_force, forward_kinematics)

OK = 0
KNEE_NOT_ORTHONORMAL = 1
"""The knee axes deviate from orthonormal more than the tolerance (or are not finite)."""
NOT_CONVERGED = 2
"""max |Phi| still above the tolerance after the last Newton-Raphson step."""
SINGULAR = 3
"""A zero pivot: the constraint Jacobian is singular."""
LOAD_NOT_FINITE = 4
"""The load's force, point or moment is not finite."""


@kernel
def lu_factor(a, piv):
    """Factor the square ``a`` in place as P a = L U (unit lower L below the diagonal, U on and
    above it) by partial pivoting; ``piv[k]`` is the row swapped with row k at step k (LAPACK's
    ipiv, 0-based). Returns 0, or k + 1 when column k has no nonzero pivot."""
    n = a.shape[0]
    cols = np.empty(n, dtype=np.intp)
    for k in range(n):
        p = k
        best = abs(a[k, k])
        for i in range(k + 1, n):
            v = abs(a[i, k])
            if v > best:
                best = v
                p = i
        piv[k] = p
        if best == 0.0:
            return k + 1
        if p != k:
            for j in range(n):
                t = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = t
        nc = 0
        for j in range(k + 1, n):
            if a[k, j] != 0.0:
                cols[nc] = j
                nc += 1
        inv = 1.0 / a[k, k]
        for i in range(k + 1, n):
            if a[i, k] != 0.0:
                f = a[i, k] * inv
                a[i, k] = f
                for c in range(nc):
                    j = cols[c]
                    a[i, j] -= f * a[k, j]
    return 0


@kernel
def lu_compact(lu, indptr, indices, values):
    """The nonzeros of ``lu_factor``'s result by rows (CSR: row i in
    ``indptr[i]:indptr[i + 1]``, the diagonal first, then the rest in column order), so that
    the solves visit only them."""
    n = lu.shape[0]
    k = 0
    for i in range(n):
        indptr[i] = k
        indices[k] = i
        values[k] = lu[i, i]
        k += 1
        for j in range(n):
            v = lu[i, j]
            if v != 0.0 and j != i:
                indices[k] = j
                values[k] = v
                k += 1
    indptr[n] = k


PIVOT_THRESHOLD = 0.1
"""The static LU (``lu_refactor``) keeps its pivot k while |U[k, k]| >= this times the largest
|entry| of column k of the reduced matrix (threshold partial pivoting: growth per step at most
1 + 1 / threshold, against 2 for partial pivoting); else the frame is factored by ``lu_factor``."""


@kernel
def lu_analyse(piv, pattern, static):
    """The symbolic LU of the pattern ``pattern`` (CSR (indptr, indices) of A's structural
    nonzeros) in the row order of ``piv`` (``lu_factor``'s swaps): the pattern of L + U with
    fill, and the operation lists of ``lu_refactor``, into ``static``:

    (state (3) intp: [1 when analysed, analyses so far, nonzeros of L + U], piv (n), indptr
    (n + 1), indices, values (capacity >= nonzeros of L + U): the factors in ``lu_compact``'s
    CSR form (row k: the diagonal, then U's columns, then L's, each ascending), u_end (n): the
    end of row k's U part, gather (nonzeros of A): the slot of each of A's entries in values,
    l_ptr (n + 1), l_slot: the slots of column k of L, by rows, update (capacity): for each
    entry (i, k) of L in order, the slots of row i's (i, j) for the j of row k of U).

    Returns 0, or -1 (``static`` left unanalysed) when the fill exceeds the capacities."""
    state, s_piv, indptr, indices, values, u_end, gather, l_ptr, l_slot, update = static
    p_indptr, p_indices = pattern
    n = piv.shape[0]
    state[0] = 0
    state[1] += 1
    perm = np.arange(n)
    for k in range(n):
        s_piv[k] = piv[k]
        p = piv[k]
        t = perm[k]
        perm[k] = perm[p]
        perm[p] = t
    filled = np.zeros((n, n), dtype=np.bool_)
    for k in range(n):
        r = perm[k]
        for e in range(p_indptr[r], p_indptr[r + 1]):
            filled[k, p_indices[e]] = True
    n_update = 0
    cols = np.empty(n, dtype=np.intp)
    for k in range(n):
        nc = 0
        for j in range(k + 1, n):
            if filled[k, j]:
                cols[nc] = j
                nc += 1
        for i in range(k + 1, n):
            if filled[i, k]:
                n_update += nc
                for c in range(nc):
                    filled[i, cols[c]] = True
    nnz = 0
    for i in range(n):
        filled[i, i] = True
        for j in range(n):
            nnz += filled[i, j]
    if nnz > values.shape[0] or nnz > indices.shape[0] or n_update > update.shape[0]:
        return -1
    slot = np.full((n, n), -1, dtype=np.intp)
    e = 0
    for i in range(n):
        indptr[i] = e
        slot[i, i] = e
        indices[e] = i
        e += 1
        for j in range(i + 1, n):
            if filled[i, j]:
                slot[i, j] = e
                indices[e] = j
                e += 1
        u_end[i] = e
        for j in range(i):
            if filled[i, j]:
                slot[i, j] = e
                indices[e] = j
                e += 1
    indptr[n] = e
    n_l = 0
    t = 0
    for k in range(n):
        l_ptr[k] = n_l
        for i in range(k + 1, n):
            if filled[i, k]:
                if n_l == l_slot.shape[0]:
                    return -1
                l_slot[n_l] = slot[i, k]
                n_l += 1
                for c in range(indptr[k] + 1, u_end[k]):
                    update[t] = slot[i, indices[c]]
                    t += 1
    l_ptr[n] = n_l
    for k in range(n):
        r = perm[k]
        for e in range(p_indptr[r], p_indptr[r + 1]):
            gather[e] = slot[k, p_indices[e]]
    state[0] = 1
    state[2] = nnz
    return 0


@kernel
def lu_refactor(a, pattern, static):
    """P A = L U over the fixed pattern and row order of ``lu_analyse`` (no search, no fill
    beyond it): A's entries (rows of ``a``, which may have more rows than A) gathered into
    ``static``'s values, then the eliminations of its operation lists in ``lu_factor``'s order (the
    same factors as ``lu_factor`` when its pivots are the same). Returns 0, or k + 1 when the
    static pivot k is zero, not finite or below ``PIVOT_THRESHOLD`` of its column (the factors
    are then unusable: factor ``a`` by ``lu_factor``), or -1 when ``static`` is not analysed."""
    state, s_piv, indptr, indices, values, u_end, gather, l_ptr, l_slot, update = static
    p_indptr, p_indices = pattern
    if state[0] != 1:
        return -1
    n = s_piv.shape[0]
    for e in range(state[2]):
        values[e] = 0.0
    for r in range(n):
        for e in range(p_indptr[r], p_indptr[r + 1]):
            values[gather[e]] = a[r, p_indices[e]]
    t = 0
    for k in range(n):
        d = values[indptr[k]]
        big = 0.0
        for e in range(l_ptr[k], l_ptr[k + 1]):
            v = abs(values[l_slot[e]])
            if v > big:
                big = v
        if not (abs(d) >= PIVOT_THRESHOLD * big and d != 0.0):  # NaN too
            return k + 1
        inv = 1.0 / d
        u0 = indptr[k] + 1
        nu = u_end[k] - u0
        for e in range(l_ptr[k], l_ptr[k + 1]):
            s = l_slot[e]
            f = values[s] * inv
            values[s] = f
            if f != 0.0:
                for c in range(nu):
                    values[update[t + c]] -= f * values[u0 + c]
            t += nu
    return 0


@kernel
def lu_solve(piv, indptr, indices, values, b, x):
    """x with A x = b from the compact LU of A (``lu_factor``, ``lu_compact``); b and x may be
    the same array."""
    n = piv.shape[0]
    for i in range(n):
        x[i] = b[i]
    for k in range(n):
        p = piv[k]
        if p != k:
            t = x[k]
            x[k] = x[p]
            x[p] = t
    for i in range(n):  # L y = P b (unit diagonal)
        s = x[i]
        for k in range(indptr[i] + 1, indptr[i + 1]):
            j = indices[k]
            if j < i:
                s -= values[k] * x[j]
        x[i] = s
    for i in range(n - 1, -1, -1):  # U x = y
        s = x[i]
        for k in range(indptr[i] + 1, indptr[i + 1]):
            j = indices[k]
            if j > i:
                s -= values[k] * x[j]
        x[i] = s / values[indptr[i]]


@kernel
def lu_solve_transposed(piv, indptr, indices, values, b, x):
    """x with A^T x = b from the compact LU of A: A^T = U^T L^T P, so U^T y = b, L^T z = y,
    x = P^T z (column sweeps over the rows of U and L); b and x may be the same array."""
    n = piv.shape[0]
    for i in range(n):
        x[i] = b[i]
    for i in range(n):  # U^T y = b: y_i final once the rows above are done
        d = indptr[i]
        y = x[i] / values[d]
        x[i] = y
        for k in range(d + 1, indptr[i + 1]):
            j = indices[k]
            if j > i:
                x[j] -= values[k] * y
    for i in range(n - 1, -1, -1):  # L^T z = y
        z = x[i]
        for k in range(indptr[i] + 1, indptr[i + 1]):
            j = indices[k]
            if j < i:
                x[j] -= values[k] * z
    for k in range(n - 1, -1, -1):
        p = piv[k]
        if p != k:
            t = x[k]
            x[k] = x[p]
            x[p] = t


@kernel
def frame(angles, angvel, angacc, knee_point, knee_vel, knee_acc, kx, ky, omega, alpha, guess, tables,
          load_slots, force, point, moment, tolerance, max_iterations, orthonormal_tolerance, work, out):
    """Inverse dynamics of one frame.

    Drivers: the fields of ``kinematics.DriverSample`` (anatomical angles, rad, and their
    derivatives; knee point, m, and axes, lab). ``guess`` (63): the first guess of q, or an
    empty array for the closed-form forward kinematics. ``tables``: (driver, tree, constraint,
    reaction tables, mass matrix (63, 63) as CSR (indptr, indices, values), generalized gravity (63), driver scale (7), rows of
    the angle drivers (7) intp): ``LegFootModel.solve_args``. ``load_slots`` (4,) intp: slots of the loaded body (r_i, r_j, u, v),
    or empty for no load; ``force`` (N), ``point`` (m), ``moment`` (N·m), lab. ``work``: (f
    (3, 15), knee (3, 9), phi (67), jac (67, 63), lu (63, 63), piv (63) intp, rhs (67), the
    compact LU: indptr (64) intp, indices (3969) intp, values (3969), and the static LU's tuple
    (``lu_analyse``), kept from frame to frame: ``dynamics._frame_work``). ``tables`` ends with
    the pattern of Phi_q's first 63 rows, CSR (indptr, indices).
    ``out``: (q, qd, qdd (63), lam (67), forces, local (4, 3), knee force, knee moment (3),
    joint angles (7, rad), joint torques (7, N·m, +phi sense), joint moments (7, N·m, Winter));
    as ``dynamics.FrameResult`` defines them.

    Returns (status, iterations, residual max |Phi|, knee axes' deviation): status ``OK``,
    ``KNEE_NOT_ORTHONORMAL``, ``NOT_CONVERGED``, ``SINGULAR`` or ``LOAD_NOT_FINITE``.
    """
    driver_t, tree_t, constraint_t, reaction_t, mass, gravity, scale, angle_rows, pattern = tables
    mass_indptr, mass_indices, mass_values = mass
    f, knee, phi, jac, lu, piv, rhs, indptr, indices, values, static = work
    static_piv, static_indptr, static_indices, static_values = static[1], static[2], static[3], static[4]
    q, qd, qdd, lam, forces, local, knee_force, knee_moment, joint_angles, torques, moments = out
    dt = DriverTables(*driver_t)
    sign = dt.sign
    ct = ConstraintTables(*constraint_t)
    n = lu.shape[0]
    ne = phi.shape[0]
    deviation = _frame_factors(angles, angvel, angacc, knee_point, knee_vel, knee_acc, kx, ky, omega, alpha, dt,
                               f, knee)
    if not deviation <= orthonormal_tolerance:
        return KNEE_NOT_ORTHONORMAL, 0, np.inf, deviation
    if guess.shape[0] == 0:
        delta = np.empty(angles.shape[0])
        for k in range(angles.shape[0]):
            delta[k] = sign[k] * angles[k]
        forward_kinematics(delta, knee_point, kx, ky, tree_t, q)
    else:
        q[:] = guess
    residual = np.inf
    iterations = 0
    while True:
        _position(q, f[0], knee[0], ct, phi, jac)
        residual = 0.0
        for r in range(ne):
            v = abs(phi[r])
            if not v <= residual:  # NaN too
                residual = v
        if lu_refactor(jac, pattern, static) == 0:
            f_piv, f_indptr, f_indices, f_values = static_piv, static_indptr, static_indices, static_values
        else:  # a static pivot too small (or not analysed yet): partial pivoting for this frame
            lu[:, :] = jac[:n, :]
            if lu_factor(lu, piv) != 0:
                return SINGULAR, iterations, residual, deviation
            lu_compact(lu, indptr, indices, values)
            if static[0][0] != 1:  # the work set's first frame (its priming): its order for every frame after
                lu_analyse(piv, pattern, static)
            f_piv, f_indptr, f_indices, f_values = piv, indptr, indices, values
        if residual <= tolerance:
            break
        if not np.isfinite(residual) or iterations == max_iterations:
            return NOT_CONVERGED, iterations, residual, deviation
        lu_solve(f_piv, f_indptr, f_indices, f_values, phi[:n], rhs[:n])
        for c in range(n):
            q[c] -= rhs[c]
        iterations += 1
    _velocity(q, f[1], knee[1], ct, rhs)
    lu_solve(f_piv, f_indptr, f_indices, f_values, rhs[:n], qd)
    _acceleration(q, qd, f, knee[2], ct, rhs)
    lu_solve(f_piv, f_indptr, f_indices, f_values, rhs[:n], qdd)
    for r in range(n):
        s = gravity[r]
        for k in range(mass_indptr[r], mass_indptr[r + 1]):
            s -= mass_values[k] * qdd[mass_indices[k]]
        rhs[r] = s
    if load_slots.shape[0] == 4:
        for c in range(3):
            if not (np.isfinite(force[c]) and np.isfinite(point[c]) and np.isfinite(moment[c])):
                return LOAD_NOT_FINITE, iterations, residual, deviation
        external_force(q, load_slots, force, point, moment, rhs[:n])
    lam[:] = 0.0
    lu_solve_transposed(f_piv, f_indptr, f_indices, f_values, rhs[:n], lam[:n])
    _reactions(q, lam, ReactionTables(*reaction_t), forces, local, knee_force, knee_moment)
    _driver_angles(q, ct, joint_angles)
    offsets = dt.offsets
    for k in range(joint_angles.shape[0]):
        d = joint_angles[k] - offsets[k]
        joint_angles[k] = sign[k] * np.arctan2(np.sin(d), np.cos(d))
        torques[k] = scale[k] * lam[angle_rows[k]]
        moments[k] = -sign[k] * torques[k]
    return OK, iterations, residual, deviation


@kernel
def frames(angles, angvel, angacc, knee_point, knee_vel, knee_acc, kx, ky, omega, alpha, tables, body_slots,
           body_index, force, point, moment, tolerance, max_iterations, orthonormal_tolerance, work, out, status,
           iterations, residual, deviation):
    """``frame`` over N frames (leading axis of the drivers, loads and ``out`` fields), each from
    the closed-form forward kinematics; ``body_index[k]`` the row of ``body_slots`` (n_bodies, 4)
    loaded at frame k (-1: none). Fills ``status``, ``iterations``, ``residual`` and
    ``deviation`` per frame and stops at the first frame that is not ``OK``; returns how many
    frames were solved (N when all were)."""
    q, qd, qdd, lam, forces, local, knee_force, knee_moment, joint_angles, torques, moments = out
    no_guess = np.empty(0)
    no_load = np.empty(0, dtype=np.intp)
    for k in range(angles.shape[0]):
        slots = no_load if body_index[k] < 0 else body_slots[body_index[k]]
        s, it, res, dev = frame(angles[k], angvel[k], angacc[k], knee_point[k], knee_vel[k], knee_acc[k], kx[k], ky[k],
                                omega[k], alpha[k], no_guess, tables, slots, force[k], point[k], moment[k], tolerance,
                                max_iterations, orthonormal_tolerance, work,
                                (q[k], qd[k], qdd[k], lam[k], forces[k], local[k], knee_force[k], knee_moment[k],
                                 joint_angles[k], torques[k], moments[k]))
        status[k], iterations[k], residual[k], deviation[k] = s, it, res, dev
        if s != OK:
            return k
    return angles.shape[0]
