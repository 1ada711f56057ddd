"""Structure and kinematic analysis of the natural-coordinate model (thesis 4.2-4.5)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import configuration, rotation
from legfoot_ros.core import ConvergenceError, DriverSample, LegFootModel, scale_subject
from legfoot_ros.core.errors import InvalidDriverError
from legfoot_ros.core.kinematics import check_driver_sample
from row_analysis import acceleration_rhs, position_terms, solve_position, velocity_rhs


def _driver_rows(model: LegFootModel) -> np.ndarray:
    return np.array([r.kind == "driver" for r in model.rows])


def _random_sample(model: LegFootModel, rng: np.random.Generator) -> DriverSample:
    r = rotation(rng.normal(size=3), rng.uniform(-np.pi, np.pi))
    return DriverSample(rng.uniform(-0.6, 0.6, 7), rng.normal(size=7), rng.normal(size=7),
                        rng.normal(size=3), rng.normal(size=3), rng.normal(size=3),
                        r[:, 0].copy(), r[:, 1].copy(), rng.normal(size=3), rng.normal(size=3))


def test_counts_rank_and_degrees_of_freedom(model):
    """54 thesis coordinates + 3 auxiliary unit vectors = 63; the scleronomic rows (rigid bodies
    and joints) have rank 50 (51 rows, one dependent), leaving 13 DOF; with the 16 driver rows
    the 67 rows have rank 63 and the first 63 rows (the 4 redundant rows kept last) are already
    independent."""
    rng = np.random.default_rng(2)
    d = _random_sample(model, rng)
    q = configuration(model, d)
    _, jac = position_terms(model, q, d)
    drivers = _driver_rows(model)
    assert jac.shape == (67, 63)
    assert drivers.sum() == 16
    scleronomic = jac[~drivers]
    assert scleronomic.shape[0] == 51
    sv = np.linalg.svd(scleronomic, compute_uv=False)
    assert np.sum(sv > 1e-9 * sv[0]) == 50
    assert 63 - 50 == model.describe()["degrees_of_freedom"] == 13
    assert np.linalg.matrix_rank(jac) == 63
    assert np.linalg.matrix_rank(jac[: model.n_independent]) == 63
    assert [r.kind for r in model.rows[63:]] == ["redundant"] * 4


def test_forward_kinematics_is_a_consistent_configuration(model):
    """The closed-form configuration of any joint angles and knee pose satisfies every one of
    the 67 equations, and the joint angles measured back from q are the inputs."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        d = _random_sample(model, rng)
        q = configuration(model, d)
        phi, _ = position_terms(model, q, d)
        assert np.max(np.abs(phi)) < 1e-13
        assert np.allclose(model.joint_angles(q), d.angles, atol=1e-13)


@pytest.mark.parametrize("consistent", [True, False])
def test_jacobian_matches_finite_differences(model, consistent):
    """Phi_q against central finite differences of Phi at random configurations (consistent
    ones and arbitrary perturbed ones)."""
    rng = np.random.default_rng(4)
    for _ in range(3):
        d = _random_sample(model, rng)
        q = configuration(model, d)
        if not consistent:
            q = q + 0.05 * rng.normal(size=q.size)
        _, jac = position_terms(model, q, d)
        h = 1e-6
        fd = np.empty_like(jac)
        for k in range(q.size):
            e = np.zeros(q.size)
            e[k] = h
            fd[:, k] = (position_terms(model, q + e, d)[0] - position_terms(model, q - e, d)[0]) / (2 * h)
        assert np.max(np.abs(jac - fd)) < 1e-8


def _path(model: LegFootModel, motion, t0: float, rng: np.random.Generator):
    """An arbitrary smooth path q(t) = q0 + t v + t²/2 a through a consistent point, with the
    drivers of the manufactured motion at time t."""
    q0 = configuration(model, motion(t0))
    v, a = rng.normal(size=63), rng.normal(size=63)
    return (lambda t: q0 + (t - t0) * v + 0.5 * (t - t0) ** 2 * a), v, a, q0


def test_velocity_and_acceleration_rhs_match_numerical_derivatives(model, motion):
    """Along any smooth path q(t) with time-varying drivers: dPhi/dt = Phi_q qd - nu and
    d²Phi/dt² = Phi_q qdd - gamma (eqs. 4.7, 4.9), checked against central differences of
    Phi(q(t), t)."""
    rng = np.random.default_rng(5)
    for t0 in (0.1, 0.47, 0.83):
        path, v, a, q0 = _path(model, motion, t0, rng)
        h = 1e-4
        phis = [position_terms(model, path(t), motion(t))[0] for t in (t0 - h, t0, t0 + h)]
        d1 = (phis[2] - phis[0]) / (2 * h)
        d2 = (phis[2] - 2 * phis[1] + phis[0]) / h**2
        d = motion(t0)
        _, jac = position_terms(model, q0, d)
        nu = velocity_rhs(model, q0, d)
        gamma = acceleration_rhs(model, q0, v, d)
        assert np.max(np.abs(d1 - (jac @ v - nu))) < 1e-6 * (1 + np.max(np.abs(d1)))
        assert np.max(np.abs(d2 - (jac @ a - gamma))) < 1e-5 * (1 + np.max(np.abs(d2)))


def test_solved_velocities_and_accelerations_are_derivatives_of_the_motion(model, motion):
    """qd from Phi_q qd = nu and qdd from Phi_q qdd = gamma equal the numerical first and second
    time derivatives of the consistent configurations of the manufactured motion."""
    for t0 in (0.2, 0.65):
        d = motion(t0)
        sol, system = solve_position(model, configuration(model, d), d)
        qd = system.solve(velocity_rhs(model, sol.q, d))
        qdd = system.solve(acceleration_rhs(model, sol.q, qd, d))
        h = 1e-4
        qm, q0, qp = (configuration(model, motion(t)) for t in (t0 - h, t0, t0 + h))
        assert np.allclose(qd, (qp - qm) / (2 * h), atol=1e-6 * np.max(np.abs(qd)))
        assert np.allclose(qdd, (qp - 2 * q0 + qm) / h**2, atol=1e-5 * np.max(np.abs(qdd)))


def test_newton_raphson_converges_and_reports(model, motion):
    """From a perturbed guess Newton-Raphson reaches the tolerance, reports how many iterations
    it took and the final residual, and lands on the consistent configuration."""
    rng = np.random.default_rng(6)
    d = motion(0.3)
    q_true = configuration(model, d)
    sol, _ = solve_position(model, q_true + 1e-3 * rng.normal(size=63), d)
    assert 1 <= sol.iterations <= 6
    assert sol.residual <= 1e-11
    assert np.max(np.abs(sol.q - q_true)) < 1e-9


def test_newton_raphson_failure_is_a_named_error(right_model, motion):
    """Too few iterations from a bad guess raises ConvergenceError naming the frame and the
    residual (no silent result)."""
    d = motion(0.3)
    q_bad = configuration(right_model, d) + 0.2
    with pytest.raises(ConvergenceError, match=r"frame 17.*residual"):
        solve_position(right_model, q_bad, d, max_iterations=1, frame=17)


def test_bad_driver_samples_are_refused(right_model, motion):
    """Non-finite driver values and a knee frame that is not orthonormal are refused with the
    field named."""
    d = motion(0.1)
    d.angles = d.angles.copy()
    d.angles[2] = np.nan
    with pytest.raises(InvalidDriverError, match="angles"):
        check_driver_sample(d)
    d = motion(0.1)
    d.knee_y = d.knee_y + 0.1
    with pytest.raises(InvalidDriverError, match="knee_x/knee_y"):
        check_driver_sample(d)


def test_left_leg_is_the_mirror_image(motion):
    """The same anatomical motion on a left leg gives the mirror image (y -> -y) of the right
    leg's configuration when the knee pose is mirrored."""
    right = LegFootModel(scale_subject(70.0, 1.75, 0.26, "right"))
    left = LegFootModel(scale_subject(70.0, 1.75, 0.26, "left"))
    d = motion(0.4)
    m = np.diag([1.0, -1.0, 1.0])
    q_right = configuration(right, d).reshape(-1, 3)
    # mirrored knee pose: point and leg axes mirrored (mirrored v8 is the left leg's v8)
    q_left = left.forward_kinematics(d.angles, m @ d.knee_point, m @ d.knee_x, m @ d.knee_y).reshape(-1, 3)
    assert np.allclose(q_left, q_right @ m, atol=1e-12)


def test_frame_quaternions_match_scipy_rotations(model):
    """The segment poses' quaternions (compiled Shepperd) are scipy's (an independent
    implementation) for the body frames of a configuration, and for rotations near 180° about
    each axis and the identity, where a naive formula divides by almost zero; w >= 0."""
    from scipy.spatial.transform import Rotation

    from legfoot_ros.core.kernels.geometry import quaternions_xyzw

    rng = np.random.default_rng(11)
    q = configuration(model, _random_sample(model, rng))
    frames = model.body_frames(q)
    want = Rotation.from_matrix(frames).as_quat()  # x, y, z, w
    want *= np.where(want[:, 3:4] < 0.0, -1.0, 1.0)
    np.testing.assert_allclose(model.frame_quaternions(q), want, atol=1e-12)

    hard = [rotation(axis, np.pi - 1e-9) for axis in np.eye(3)] + [np.eye(3)]
    hard += [rotation(rng.normal(size=3), a) for a in rng.uniform(-np.pi, np.pi, 40)]
    hard = np.array(hard)
    got = np.empty((len(hard), 4))
    quaternions_xyzw(hard, got)
    ref = Rotation.from_matrix(hard).as_quat()
    ref *= np.where(ref[:, 3:4] < 0.0, -1.0, 1.0)
    # at 180° q and -q both have w = 0: compare the rotations they make
    np.testing.assert_allclose(Rotation.from_quat(got).as_matrix(), hard, atol=1e-9)
    np.testing.assert_allclose(np.abs(got), np.abs(ref), atol=1e-8)
    assert np.all(got[:, 3] >= 0.0)
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-14)
