"""The compiled per-frame inverse dynamics (``kernels.solve``) against LAPACK and a step-by-step
reference.

The LU kernels are checked against ``scipy.linalg.lu_factor``/``lu_solve`` (LAPACK's dgetrf and
dgetrs) on the model's own constraint Jacobians (sparse, 8 % full) and on dense random matrices
that need row exchanges. The whole frame is checked against the reference sequence below: the
row kernels evaluated one by one from Python, every linear system solved by LAPACK, the
generalized load by ``external_generalized_force`` and the results by ``frame_results`` and
``LegFootModel.joint_angles``: the path the package took before the compiled frame.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from legfoot_ros.core import ExternalLoad, InverseDynamicsSolver, LegFootModel, inverse_dynamics_trial, scale_subject
from row_analysis import external_generalized_force, frame_results
from legfoot_ros.core.dynamics import _frame_work
from legfoot_ros.core.errors import ConvergenceError, InvalidDriverError, InvalidForceError
from legfoot_ros.core.kernels import solve as solve_kernels
from row_analysis import acceleration_rhs, factors_for, position_terms, velocity_rhs
from legfoot_ros.core.synthetic import synthetic_walk

N = 63


@pytest.fixture(scope="module")
def walk():
    model = LegFootModel(scale_subject(87.0, 1.87, 0.27, "right"))
    return model, synthetic_walk(model, cycles=1, rate_hz=50.0)


def _lu(a: np.ndarray):
    lu = np.array(a, dtype=float)
    piv = np.empty(a.shape[0], dtype=np.intp)
    info = solve_kernels.lu_factor(lu, piv)
    n = a.shape[0]
    indptr, indices, values = np.empty(n + 1, dtype=np.intp), np.empty(n * n, dtype=np.intp), np.empty(n * n)
    solve_kernels.lu_compact(lu, indptr, indices, values)
    return info, lu, piv, (indptr, indices, values)


def _check_against_lapack(a: np.ndarray, rng: np.random.Generator) -> None:
    info, lu, piv, compact = _lu(a)
    assert info == 0
    ref_lu, ref_piv = sla.lu_factor(a)
    # the same pivots as LAPACK's partial pivoting, hence the same factors
    np.testing.assert_array_equal(piv, ref_piv)
    np.testing.assert_allclose(lu, ref_lu, rtol=1e-12, atol=1e-12 * np.abs(a).max())
    for _ in range(3):
        b = rng.normal(size=a.shape[0])
        x, xt = np.empty_like(b), np.empty_like(b)
        solve_kernels.lu_solve(piv, *compact, b, x)
        solve_kernels.lu_solve_transposed(piv, *compact, b, xt)
        scale = np.linalg.cond(a) * 1e-15 * max(1.0, np.abs(sla.lu_solve((ref_lu, ref_piv), b)).max())
        np.testing.assert_allclose(x, sla.lu_solve((ref_lu, ref_piv), b), atol=10 * scale)
        np.testing.assert_allclose(xt, sla.lu_solve((ref_lu, ref_piv), b, trans=1), atol=10 * scale)


def test_lu_of_the_constraint_jacobians_equals_lapack(walk):
    """On the Jacobian of every 5th frame of a synthetic walk (independent rows): the same
    pivots and factors as dgetrf, and the same solutions of J x = b and J^T x = b as dgetrs."""
    model, trial = walk
    rng = np.random.default_rng(1)
    for k in range(0, len(trial.time_s), 5):
        d = trial.drivers.at(k)
        q = model.forward_kinematics(d.angles, d.knee_point, d.knee_x, d.knee_y)
        _, jac = position_terms(model, q, d)
        _check_against_lapack(np.ascontiguousarray(jac[:N]), rng)


def test_lu_of_dense_matrices_that_need_row_exchanges_equals_lapack():
    """Dense random matrices, and ones with a zero diagonal (every step exchanges rows)."""
    rng = np.random.default_rng(2)
    for n in (1, 2, 7, 40):
        _check_against_lapack(rng.normal(size=(n, n)), rng)
        a = rng.normal(size=(n, n))
        np.fill_diagonal(a, 0.0)
        if n > 1:
            _check_against_lapack(a, rng)


def test_a_singular_matrix_names_its_column():
    """A zero column k has no pivot: ``lu_factor`` returns k + 1."""
    a = np.random.default_rng(3).normal(size=(6, 6))
    a[:, 3] = 0.0
    assert _lu(a)[0] == 4


def _jacobians(model, trial):
    for k in range(len(trial.time_s)):
        d = trial.drivers.at(k)
        q = model.forward_kinematics(d.angles, d.knee_point, d.knee_x, d.knee_y)
        yield k, np.ascontiguousarray(position_terms(model, q, d)[1])


def _static_work(model):
    return _frame_work(model)[-1]


def _analyse(a, model, static):
    """``lu_analyse`` in the row order of partial pivoting on the (square) ``a``."""
    lu, piv = np.array(a, dtype=float), np.empty(a.shape[0], dtype=np.intp)
    assert solve_kernels.lu_factor(lu, piv) == 0
    assert solve_kernels.lu_analyse(piv, model.solve_args[-1], static) == 0
    return piv


def _check_static_solves(jac, static, rng):
    """The static factors' solves of J x = b and J^T x = b equal LAPACK's to 1e-12 relative."""
    a = jac[:N]
    ref = sla.lu_factor(a)
    _, piv, indptr, indices, values = static[:5]
    for _ in range(3):
        b = rng.normal(size=N)
        x, xt = np.empty(N), np.empty(N)
        solve_kernels.lu_solve(piv, indptr, indices, values, b, x)
        solve_kernels.lu_solve_transposed(piv, indptr, indices, values, b, xt)
        want, want_t = sla.lu_solve(ref, b), sla.lu_solve(ref, b, trans=1)
        np.testing.assert_allclose(x, want, rtol=0, atol=1e-12 * np.abs(want).max())
        np.testing.assert_allclose(xt, want_t, rtol=0, atol=1e-12 * np.abs(want_t).max())


def test_the_jacobian_pattern_holds_every_nonzero(walk):
    """``LegFootModel.jacobian_pattern`` (the static LU's fixed pattern) covers every nonzero of
    Phi_q on a synthetic walk, and is not much more: 330 entries of 3969 in the 63 rows."""
    model, trial = walk
    pattern = model.jacobian_pattern
    for _, jac in _jacobians(model, trial):
        assert not np.any((jac != 0.0) & ~pattern)
    indptr, indices = model.solve_args[-1]
    assert indptr[-1] == indices.shape[0] == pattern[:N].sum() < 0.1 * N * N


def test_the_static_lu_of_the_constraint_jacobians_equals_lapack(walk):
    """The row order analysed once, on the reference pose standing (``dynamics._frame_work``), and
    kept (as ``frame`` does): on every frame of the walk either its pivots pass the threshold and
    the static factors' solves equal LAPACK's to 1e-12 relative, or it is refused (that frame is
    factored by partial pivoting, as LAPACK); most frames keep the order."""
    model, trial = walk
    rng = np.random.default_rng(4)
    static = _static_work(model)
    assert static[0][0] == 1 and static[0][1] == 1  # analysed once, by the work set's priming frame
    kept = 0
    for k, jac in _jacobians(model, trial):
        status = solve_kernels.lu_refactor(jac, model.solve_args[-1], static)
        if status == 0:
            kept += 1
            _check_static_solves(jac, static, rng)
        else:
            assert 0 < status <= N
            _check_against_lapack(np.ascontiguousarray(jac[:N]), rng)
    assert static[0][1] == 1
    assert kept > 0.7 * len(trial.time_s)


def _bad_order(model, jac):
    """A row order (piv) of the pattern whose static pivot is tiny on ``jac``: partial pivoting's
    order of ``jac`` with its rows scaled by 1e-6 .. 1e6."""
    scaled = jac[:N] * np.logspace(-6, 6, N)[np.random.default_rng(5).permutation(N)][:, None]
    lu, piv = scaled.copy(), np.empty(N, dtype=np.intp)
    assert solve_kernels.lu_factor(lu, piv) == 0
    return piv


def test_a_tiny_static_pivot_falls_back_to_partial_pivoting(walk):
    """Analysed in a row order whose pivot is tiny on a Jacobian, ``lu_refactor`` refuses it (its
    pivot's step); partial pivoting then factors it as LAPACK does, and its order analysed
    again passes and solves as LAPACK."""
    model, trial = walk
    rng = np.random.default_rng(6)
    _, jac = next(_jacobians(model, trial))
    static = _static_work(model)
    assert solve_kernels.lu_analyse(_bad_order(model, jac), model.solve_args[-1], static) == 0
    status = solve_kernels.lu_refactor(jac, model.solve_args[-1], static)
    assert 0 < status <= N
    _check_against_lapack(np.ascontiguousarray(jac[:N]), rng)  # the fallback: lu_factor, lu_compact, the solves
    _analyse(jac[:N], model, static)
    assert solve_kernels.lu_refactor(jac, model.solve_args[-1], static) == 0
    _check_static_solves(jac, static, rng)


def test_the_frame_falls_back_from_a_bad_static_order(walk):
    """A solver whose static LU is in a bad row order for the frame still solves it as the
    step-by-step LAPACK reference (partial pivoting for that frame), and keeps its order (no
    analysis after the work set's first)."""
    model, trial = walk
    k = 4
    d, load = trial.drivers.at(k), trial.loads[k]
    _, jac = list(_jacobians(model, trial))[k]
    solver = InverseDynamicsSolver(model, warm_start="forward_kinematics")
    state = solver._frame_work[-1][0]
    assert state[0] == 1 and state[1] == 1
    solve_kernels.lu_analyse(_bad_order(model, jac), model.solve_args[-1], solver._frame_work[-1])
    assert state[1] == 2
    got = solver.solve(d, load, frame=k)
    assert state[1] == 2
    ref = _reference_frame(model, d, load)
    for name, want in ref.items():
        np.testing.assert_allclose(getattr(got, name), want, atol=1e-9 * max(1.0, float(np.abs(want).max())),
                                   err_msg=name)


def test_a_frame_solves_the_same_whatever_was_solved_before_it(walk):
    """The static LU's order belongs to the model, not to the stream: each frame of the walk
    solved by one solver in sequence equals, bit for bit, the same frame solved by a fresh one
    (the processor's restarts, the controller's unsolved frames and a replay then give the same
    numbers as a whole trial)."""
    model, trial = walk
    seq = InverseDynamicsSolver(model, warm_start="forward_kinematics")
    for k in range(0, len(trial.time_s), 3):
        got = seq.solve(trial.drivers.at(k), trial.loads[k], frame=k)
        alone = InverseDynamicsSolver(model, warm_start="forward_kinematics").solve(trial.drivers.at(k),
                                                                                    trial.loads[k], frame=k)
        for name in ("q", "qd", "qdd", "multipliers", "joint_moments", "reaction_forces"):
            assert np.array_equal(getattr(got, name), getattr(alone, name)), (k, name)


def _reference_frame(model, d, load):
    """One frame the step-by-step way: LAPACK for every linear system."""
    fac = factors_for(model, d)
    q = model.forward_kinematics(d.angles, d.knee_point, d.knee_x, d.knee_y)
    phi, jac = position_terms(model, q, d, fac)
    for _ in range(10):  # Newton-Raphson, LAPACK solves
        if np.max(np.abs(phi)) <= 1e-11:
            break
        q = q - np.linalg.solve(jac[:N], phi[:N])
        phi, jac = position_terms(model, q, d, fac)
    jr = jac[:N].copy()
    qd = np.linalg.solve(jr, velocity_rhs(model, q, d, fac)[:N])
    qdd = np.linalg.solve(jr, acceleration_rhs(model, q, qd, d, fac)[:N])
    rhs = model.gravity_force - model.mass_matrix @ qdd
    if load is not None:
        rhs = rhs + external_generalized_force(model, q, load)
    lam = np.zeros(model.n_equations)
    lam[:N] = np.linalg.solve(jr.T, rhs)
    torques, moments, forces, local, kf, km = frame_results(model, q, lam)
    return dict(q=q, qd=qd, qdd=qdd, multipliers=lam, joint_angles=model.joint_angles(q), joint_torques=torques,
                joint_moments=moments, reaction_forces=forces, reaction_forces_local=local, knee_force=kf,
                knee_moment=km)


def test_the_compiled_frame_equals_the_step_by_step_reference(walk):
    """Every output of ``InverseDynamicsSolver.solve`` (one compiled call) and of
    ``inverse_dynamics_trial`` (the compiled loop) equals the step-by-step LAPACK reference, on
    every 3rd frame of a synthetic walk, loaded (stance) and unloaded (swing)."""
    model, trial = walk
    solver = InverseDynamicsSolver(model, warm_start="forward_kinematics")
    batch = inverse_dynamics_trial(model, trial.time_s, trial.drivers, trial.loads)
    loaded = 0
    for k in range(0, len(trial.time_s), 3):
        d, load = trial.drivers.at(k), trial.loads[k]
        loaded += load is not None
        ref = _reference_frame(model, d, load)
        got = solver.solve(d, load, frame=k)
        for name, want in ref.items():
            scale = max(1.0, float(np.abs(want).max()))
            np.testing.assert_allclose(getattr(got, name), want, atol=1e-9 * scale, err_msg=f"{name}, frame {k}")
            if name != "multipliers":
                np.testing.assert_allclose(getattr(batch, name)[k], want, atol=1e-9 * scale,
                                           err_msg=f"batch {name}, frame {k}")
    assert 0 < loaded < len(range(0, len(trial.time_s), 3))


def test_the_previous_frame_warm_start_takes_newton_steps_to_the_same_answer(walk):
    """Warm-started from the previous frame's extrapolation the position analysis needs
    Newton-Raphson steps (iterations > 0) and lands on the forward-kinematics answer."""
    model, trial = walk
    warm = InverseDynamicsSolver(model, warm_start="previous")
    exact = InverseDynamicsSolver(model, warm_start="forward_kinematics")
    steps = 0
    for k in range(10):
        d, load, t = trial.drivers.at(k), trial.loads[k], float(trial.time_s[k])
        a, b = warm.solve(d, load, time_s=t), exact.solve(d, load, time_s=t)
        steps += a.iterations
        np.testing.assert_allclose(a.joint_moments, b.joint_moments, atol=1e-7)
        np.testing.assert_allclose(a.q, b.q, atol=1e-9)
    assert steps > 0 and exact.restarts == 0


def test_bad_frames_are_refused_by_name(walk):
    """A knee frame that is not orthonormal, a non-finite load, a tolerance that cannot be met:
    each the error that names it (and the frame); the batch names the first bad frame."""
    model, trial = walk
    d = trial.drivers.at(4)
    solver = InverseDynamicsSolver(model, warm_start="forward_kinematics")
    bent = type(d)(**{**{f: getattr(d, f) for f in d.__dataclass_fields__}, "knee_x": d.knee_x * 1.1})
    with pytest.raises(InvalidDriverError, match="knee_x/knee_y at frame 4: expected orthonormal"):
        solver.solve(bent, None, frame=4)
    nan_load = ExternalLoad("rearfoot", np.array([0.0, 0.0, np.nan]), np.zeros(3), np.zeros(3))
    with pytest.raises(InvalidForceError, match="load at frame 4: expected finite"):
        solver.solve(d, nan_load, frame=4)
    with pytest.raises(InvalidForceError, match="expected force, point and free_moment of 3 values"):
        solver.solve(d, ExternalLoad("rearfoot", np.zeros(2), np.zeros(3), np.zeros(3)))
    with pytest.raises(InvalidForceError, match="body: expected one of"):
        solver.solve(d, ExternalLoad("heel", np.zeros(3), np.zeros(3), np.zeros(3)))
    strict = InverseDynamicsSolver(model, warm_start="forward_kinematics", tolerance=0.0)
    with pytest.raises(ConvergenceError, match="did not converge at frame 4"):
        strict.solve(d, None, frame=4)
    drivers = trial.drivers
    kx = drivers.knee_x.copy()
    kx[7] *= 1.1
    bent_trial = type(drivers)(**{**{f: getattr(drivers, f) for f in drivers.__dataclass_fields__}, "knee_x": kx})
    with pytest.raises(InvalidDriverError, match="orthonormal leg axes"):
        inverse_dynamics_trial(model, trial.time_s, bent_trial, trial.loads)
