"""Momentum balance, Newton's third law, the mass matrix and the redundancy of the multipliers.

Centre-of-mass accelerations here come from finite differences of centre-of-mass positions
computed by the test from the anthropometry and the solved body frames' points, not from the
mass matrix under test. The minimum-norm multipliers of all 67 rows (the second formulation the
solver's 63 independent rows are checked against) are computed here, with numpy's SVD least
squares (``_minimum_norm_frame``).
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import configuration
from legfoot_ros.core import ExternalLoad, InverseDynamicsSolver, LegFootModel, inverse_dynamics_trial
from row_analysis import external_generalized_force, frame_results
from legfoot_ros.core.kinematics import POSITION_TOLERANCE
from row_analysis import acceleration_rhs, factors_for, position_terms, velocity_rhs
from legfoot_ros.core.model import BODY_STRUCTURE, SLOTS
from legfoot_ros.core.synthetic import synthetic_walk

BODIES = list(BODY_STRUCTURE)


def _coms(model: LegFootModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """Centres of mass from q: r = r_i + X X_ref^-1 (c_ref - r_i,ref) with X = [r_j - r_i, u, v]."""
    anth = model.anthropometry
    qs = {s: q.reshape(-1, 3)[i] for i, s in enumerate(SLOTS)}
    ref = {**anth.points, **anth.vectors}
    out = {}
    for b in anth.bodies:
        ri, rj, u, v = BODY_STRUCTURE[b.name]
        x = np.column_stack([qs[rj] - qs[ri], qs[u], qs[v]])
        xr = np.column_stack([ref[rj] - ref[ri], ref[u], ref[v]])
        out[b.name] = qs[ri] + x @ np.linalg.solve(xr, b.com_m - ref[ri])
    return out


def _com_accelerations(model, motion, t, h=1e-4):
    c = [_coms(model, configuration(model, motion(s))) for s in (t - h, t, t + h)]
    return {b: (c[2][b] - 2 * c[1][b] + c[0][b]) / h**2 for b in BODIES}, c[1]


def _load(body: str, coms: dict) -> ExternalLoad:
    target = {"toes": "toes", "midfoot": "midfoot_a", "rearfoot": "rearfoot"}[body]
    return ExternalLoad(body, np.array([40.0, -25.0, 720.0]), coms[target] + np.array([0.01, 0.0, -0.03]),
                        np.array([0.0, 0.0, 1.5]))


@pytest.mark.parametrize("body", ["toes", "midfoot", "rearfoot"])
def test_newton_euler_balance_of_the_whole_system_and_of_each_distal_chain(model, motion, body):
    """Ground force + gravity + knee force = sum m_i a_i for the whole system, and each joint's
    reaction force (force of the proximal on the distal body) + the external forces on the
    distal chain = the chain's sum m_i a_i: MTP (toes), midtarsal (toes + mid/fore-foot),
    talocalcaneal (+ rear-foot), and, by Newton's third law through the massless talus, the
    talocrural force on the leg side."""
    g = model.gravity
    mass = {b.name: b.mass_kg for b in model.anthropometry.bodies}
    solver = InverseDynamicsSolver(model)
    for t in (0.15, 0.55):
        acc, coms = _com_accelerations(model, motion, t)
        load = _load(body, coms)
        res = solver.solve(motion(t), load, time_s=t)
        loaded = {"toes": "toes", "midfoot": "midfoot_a", "rearfoot": "rearfoot"}[body]

        def chain_balance(members):
            inertia = sum(mass[b] * acc[b] for b in members)
            ext = sum(mass[b] * g for b in members) + (load.force if loaded in members else 0.0)
            return inertia - ext

        scale = np.linalg.norm(load.force)
        assert np.allclose(res.reaction_forces[0], chain_balance(["toes"]), atol=1e-5 * scale)
        assert np.allclose(res.reaction_forces[1], chain_balance(["toes", "midfoot_a", "midfoot_b"]),
                           atol=1e-5 * scale)
        foot = ["toes", "midfoot_a", "midfoot_b", "rearfoot"]
        assert np.allclose(res.reaction_forces[2], chain_balance(foot), atol=1e-5 * scale)
        # leg side: knee force - (force of the leg on the talus) + weight = m a of the leg
        leg = sum(mass[b] * (acc[b] - g) for b in ("leg_a", "leg_b"))
        assert np.allclose(res.knee_force - res.reaction_forces[3], leg, atol=1e-5 * scale)
        whole = chain_balance(BODIES)
        assert np.allclose(res.knee_force, whole, atol=1e-5 * scale)


def test_balance_every_frame_of_the_synthetic_walk(right_model):
    """Over a whole synthetic walking trial (batch path): GRF + M g + knee force = sum m_i a_i
    at every frame, with accelerations of the solved qdd mapped to the centres of mass."""
    trial = synthetic_walk(right_model, cycles=1)
    res = inverse_dynamics_trial(right_model, trial.time_s, trial.drivers, trial.loads)
    m = right_model
    inertia = np.einsum("b,nbi->ni", m.body_masses, m.com_positions(res.qdd))
    external = trial.grf_n * np.array([ld is not None for ld in trial.loads])[:, None]
    residual = inertia - (external + m.total_mass * m.gravity + res.knee_force)
    assert np.max(np.abs(residual)) < 1e-8
    assert np.max(res.residual) < 1e-11


def test_mass_matrix_gives_rigid_body_kinetic_energy(model):
    """For a random rigid motion of each body (v_G of its centre of mass, omega) in a rotated
    pose, 1/2 qd_e^T M_e qd_e of the body's constant mass matrix (eq. 4.45) equals the textbook
    1/2 m v_G^2 + 1/2 omega^T R I_G R^T omega."""
    rng = np.random.default_rng(7)
    anth = model.anthropometry
    from conftest import rotation
    r = rotation(rng.normal(size=3), 1.1)
    for b in anth.bodies:
        slots = BODY_STRUCTURE[b.name]
        omega, vg = rng.normal(size=3), rng.normal(size=3)
        ref = {**anth.points, **anth.vectors}
        qd = np.concatenate([vg + np.cross(omega, r @ (ref[s] - b.com_m)) if s.startswith("P")
                             else np.cross(omega, r @ ref[s]) for s in slots])
        energy = 0.5 * qd @ model.body_mass_matrices[b.name] @ qd
        inertia = r @ np.diag(b.inertia_kgm2) @ r.T
        expected = 0.5 * b.mass_kg * vg @ vg + 0.5 * omega @ inertia @ omega
        assert energy == pytest.approx(expected, rel=1e-10)
    assert model.total_mass == pytest.approx(sum(b.mass_kg for b in anth.bodies))


def test_external_force_does_the_right_virtual_power(right_model, motion):
    """The generalized force of a force F at a point p plus a free moment T does, on any rigid
    velocity field of its body (v at p, omega), the power F·v + T·omega."""
    rng = np.random.default_rng(8)
    m = right_model
    q = configuration(m, motion(0.3))
    qs = q.reshape(-1, 3)
    for body, name in (("toes", "toes"), ("midfoot", "midfoot_a"), ("rearfoot", "rearfoot")):
        p = qs[SLOTS.index(BODY_STRUCTURE[name][0])] + rng.normal(scale=0.03, size=3)
        f, t = rng.normal(size=3) * 100, rng.normal(size=3)
        gen = external_generalized_force(m, q, ExternalLoad(body, f, p, t))
        omega, vp = rng.normal(size=3), rng.normal(size=3)
        qd = np.zeros(63)
        for slot in BODY_STRUCTURE[name]:
            i = SLOTS.index(slot)
            qd[3 * i:3 * i + 3] = vp + np.cross(omega, qs[i] - p) if slot.startswith("P") else np.cross(omega, qs[i])
        assert gen @ qd == pytest.approx(f @ vp + t @ omega, rel=1e-10)


def _lstsq(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least-squares solution of a x = b of least norm (LAPACK's SVD-based gelsd)."""
    return np.linalg.lstsq(a, b, rcond=None)[0]


def _minimum_norm_frame(model: LegFootModel, d, load: ExternalLoad | None) -> dict[str, np.ndarray]:
    """One frame on all 67 rows, as Apollo (eq. 4.10): Newton-Raphson, velocities and
    accelerations by least squares over the whole (consistent, rank 63) system, and the
    multipliers the minimum-norm solution of Phi_q^T lambda = g - M qdd (63 equations in 67
    unknowns), all by SVD; the results from the multipliers by ``frame_results``."""
    fac = factors_for(model, d)
    q = model.forward_kinematics(d.angles, d.knee_point, d.knee_x, d.knee_y)
    phi, jac = position_terms(model, q, d, fac)
    for _ in range(25):
        if np.max(np.abs(phi)) <= POSITION_TOLERANCE:
            break
        q = q - _lstsq(jac, phi)
        phi, jac = position_terms(model, q, d, fac)
    assert np.max(np.abs(phi)) <= POSITION_TOLERANCE
    jac = jac.copy()
    qd = _lstsq(jac, velocity_rhs(model, q, d, fac))
    qdd = _lstsq(jac, acceleration_rhs(model, q, qd, d, fac))
    rhs = model.gravity_force - model.mass_matrix @ qdd
    if load is not None:
        rhs = rhs + external_generalized_force(model, q, load)
    lam = _lstsq(jac.T, rhs)
    assert np.allclose(jac.T @ lam, rhs, atol=1e-9 * max(1.0, float(np.abs(rhs).max())))
    torques, moments, forces, local, kf, km = frame_results(model, q, lam)
    return dict(multipliers=lam, joint_torques=torques, joint_moments=moments, reaction_forces=forces,
                knee_force=kf, knee_moment=km)


def test_minimum_norm_multipliers_give_the_same_physics(model, motion):
    """Solving all 67 rows by SVD least squares / minimum norm re-splits the multipliers of the
    4 redundant rows (so the multiplier vectors differ) but every reported quantity - joint
    torques, reaction forces, knee force and moment - is the same as with the 63 independent
    rows."""
    d = motion(0.37)
    q = configuration(model, d)
    load = ExternalLoad("rearfoot", np.array([30.0, 10.0, 650.0]), q.reshape(-1, 3)[5] + [0.02, 0.0, -0.01],
                        np.array([0.0, 0.0, 1.0]))
    a = InverseDynamicsSolver(model).solve(d, load)
    b = _minimum_norm_frame(model, d, load)
    assert np.max(np.abs(a.multipliers - b["multipliers"])) > 1e-3
    assert np.allclose(a.joint_torques, b["joint_torques"], atol=1e-8)
    assert np.allclose(a.reaction_forces, b["reaction_forces"], atol=1e-7)
    assert np.allclose(a.knee_force, b["knee_force"], atol=1e-7)
    assert np.allclose(a.knee_moment, b["knee_moment"], atol=1e-7)
    assert np.linalg.norm(b["multipliers"]) < np.linalg.norm(a.multipliers)


def test_streaming_and_batch_paths_agree(right_model):
    """The per-frame solver (warm start from the previous frame) and the whole-trial batch give
    the same results frame by frame."""
    trial = synthetic_walk(right_model, cycles=1, rate_hz=50.0)
    batch = inverse_dynamics_trial(right_model, trial.time_s, trial.drivers, trial.loads)
    solver = InverseDynamicsSolver(right_model)
    from legfoot_ros.core import DriverSample
    for k in range(0, len(trial.time_s), 5):
        d = DriverSample(**{f: getattr(trial.drivers, f)[k] for f in DriverSample.__dataclass_fields__})
        r = solver.solve(d, trial.loads[k], time_s=float(trial.time_s[k]))
        assert np.allclose(r.joint_moments, batch.joint_moments[k], atol=1e-7)
        assert np.allclose(r.reaction_forces, batch.reaction_forces[k], atol=1e-6)


def test_batch_minimum_norm_equals_reduced(right_model):
    """The whole-trial path (63 independent rows) gives, frame by frame, the moments and reaction
    forces of the minimum-norm multipliers of all 67 rows."""
    trial = synthetic_walk(right_model, cycles=1, rate_hz=25.0)
    a = inverse_dynamics_trial(right_model, trial.time_s, trial.drivers, trial.loads)
    for k in range(len(trial.time_s)):
        b = _minimum_norm_frame(right_model, trial.drivers.at(k), trial.loads[k])
        assert np.allclose(a.joint_moments[k], b["joint_moments"], atol=1e-7), k
        assert np.allclose(a.reaction_forces[k], b["reaction_forces"], atol=1e-6), k
    assert np.array_equal(trial.drivers.at(3).angles, trial.drivers.angles[3])
