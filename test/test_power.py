"""Joint power and work against the energy balance of the whole model.

Ideal joints do no work, so over the 6 bodies

    dT/dt = sum_k P_k + P_knee + P_ground + P_gravity

with T = 1/2 qd' M qd the kinetic energy (dT/dt = qd' M qdd), P_k the power of joint k's net
moment (``core.power.joint_power``, the quantity under test), P_knee = F_knee · v_P9 +
M_knee · omega_leg the power of the thigh's wrench on the leg, P_ground = F · v_c + T · omega
the ground reaction's power on the loaded body (v_c the velocity of the body point under the
centre of pressure, omega the body's angular velocity, both from q and qd here) and
P_gravity = sum m_i g · v_com,i (centres of mass from the anthropometry). Everything on the
right but P_k is computed in this test from the kinematics, independently of the joint power;
a sign error in any joint's power breaks the balance.
"""

from __future__ import annotations

import numpy as np
import pytest

from legfoot_ros.core import LegFootModel, inverse_dynamics_trial, scale_subject
from legfoot_ros.core.conventions import DOF_NAMES
from legfoot_ros.core.model import BODY_STRUCTURE, LOADABLE_BODIES, SLOTS
from legfoot_ros.core.power import PowerInputError, coverage, joint_power, work
from legfoot_ros.core.synthetic import STANCE_FRACTION, synthetic_walk


def _slots(q: np.ndarray) -> dict[str, np.ndarray]:
    return {s: q.reshape(-1, 3)[i] for i, s in enumerate(SLOTS)}


def _frame(qs: dict, body: str) -> np.ndarray:
    ri, rj, u, v = BODY_STRUCTURE[body]
    return np.column_stack([qs[rj] - qs[ri], qs[u], qs[v]])


def _omega(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
    """Angular velocity from a body-fixed basis X and its rate: [w]x = Xd X^-1."""
    w = xd @ np.linalg.inv(x)
    w = 0.5 * (w - w.T)
    return np.array([w[2, 1], w[0, 2], w[1, 0]])


@pytest.fixture(scope="module")
def walk():
    model = LegFootModel(scale_subject(87.0, 1.87, 0.27, "right"))
    trial = synthetic_walk(model, cycles=1, rate_hz=100.0)
    res = inverse_dynamics_trial(model, trial.time_s, trial.drivers, trial.loads)
    power = joint_power(res.joint_torques, trial.drivers.angular_velocity, model.anatomical_sign)
    return model, trial, res, power


def test_joint_powers_close_the_energy_balance_every_frame(walk):
    """dT/dt - (P_knee + P_ground + P_gravity) = sum of the joint powers, every frame of a
    loaded synthetic walk, to 1e-6 of the largest term."""
    model, trial, res, power = walk
    anth = model.anthropometry
    ref = {**anth.points, **anth.vectors}
    d = trial.drivers
    for k in range(len(trial.time_s)):
        q, qd, qdd = res.q[k], res.qd[k], res.qdd[k]
        qs, qds = _slots(q), _slots(qd)
        dT = qd @ model.mass_matrix @ qdd
        p_knee = res.knee_force[k] @ d.knee_velocity[k] + res.knee_moment[k] @ d.knee_omega[k]
        p_grav = 0.0
        for b in anth.bodies:
            ri = BODY_STRUCTURE[b.name][0]
            xr = np.column_stack([ref[BODY_STRUCTURE[b.name][1]] - ref[ri], ref[BODY_STRUCTURE[b.name][2]],
                                  ref[BODY_STRUCTURE[b.name][3]]])
            c = np.linalg.solve(xr, b.com_m - ref[ri])
            v_com = qds[ri] + _frame(qds, b.name) @ c
            p_grav += b.mass_kg * model.gravity @ v_com
        p_ground = 0.0
        load = trial.loads[k]
        if load is not None:
            body = LOADABLE_BODIES[load.body]
            x, xd = _frame(qs, body), _frame(qds, body)
            ri = BODY_STRUCTURE[body][0]
            c = np.linalg.solve(x, load.point - qs[ri])
            p_ground = load.force @ (qds[ri] + xd @ c) + load.free_moment @ _omega(x, xd)
        joints = float(np.sum(power[k]))
        scale = max(abs(dT), abs(p_knee), abs(p_ground), abs(p_grav), 1.0)
        assert abs(dT - (p_knee + p_ground + p_grav) - joints) <= 1e-6 * scale, (k, dT, p_knee, p_ground, p_grav, joints)


def test_the_ankle_generates_at_push_off_and_absorbs_in_mid_stance(walk):
    """The sign: in late stance (the foot rolls off, the ankle plantarflexes under a
    plantarflexion moment) talocrural power is positive (generation), as in every gait lab's
    ankle power curve; in mid stance (the shank rolls forward over the planted foot, the ankle
    dorsiflexes under a plantarflexion moment) it is negative (absorption). The moment and the
    angle rate are read from the results and the drivers, and -M * dtheta/dt gives the same."""
    model, trial, res, power = walk
    k = DOF_NAMES.index("talocrural_flexion")
    phase = (trial.time_s % trial.cycle_s) / trial.cycle_s
    rate = trial.drivers.angular_velocity[:, k]
    moment = res.joint_moments[:, k]
    np.testing.assert_allclose(power[:, k], -moment * rate, rtol=1e-12, atol=1e-9)
    push = (phase > 0.45) & (phase < STANCE_FRACTION) & (rate < 0) & (moment > 0)
    mid = (phase > 0.1) & (phase < 0.4) & (rate > 0) & (moment > 0)
    assert push.sum() >= 3 and mid.sum() >= 3
    assert np.all(power[push, k] > 0)
    assert np.all(power[mid, k] < 0)


def test_work_of_a_known_power_curve():
    """P = sin(2 pi t) over one period: positive work 1/pi J, negative -1/pi J (to the
    trapezoid error); a NaN sample leaves its two intervals out of both and of the coverage."""
    t = np.linspace(0.0, 1.0, 2001)
    p = np.sin(2 * np.pi * t)
    pos, neg = work(t, p)
    assert pos == pytest.approx(1 / np.pi, rel=1e-5) and neg == pytest.approx(-1 / np.pi, rel=1e-5)
    p[1000] = np.nan
    assert coverage(p) == pytest.approx(1 - 2 / 2000)
    pos2, neg2 = work(t, p)
    assert pos2 < pos and neg2 == pytest.approx(neg, rel=1e-5)
    with pytest.raises(PowerInputError, match="expected torques and angular velocities of one shape"):
        joint_power(np.zeros((3, 7)), np.zeros((3, 6)), np.ones(7))
