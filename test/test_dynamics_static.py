"""Analytic static cases: the foot at rest under gravity and a known ground force.

At rest (qd = qdd = 0) the torque that the proximal body exerts about a joint axis a through
a point c balances the external forces on everything distal to the joint:
    tau = -a · sum_k (r_k - c) x F_k
(F_k: the distal bodies' weights at their centres of mass and the ground force at the centre of
pressure). Positions are the reference geometry of the anthropometry placed rigidly in the lab
by the test itself; the core only receives drivers and the load.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import rotation
from legfoot_ros.core import DOF_NAMES, DriverSample, ExternalLoad, InverseDynamicsSolver, LegFootModel, scale_subject

# distal bodies of each joint (massless talus and universal cross carry nothing)
DISTAL = {
    "mtp_flexion": ["toes"],
    "midfoot_rotation": ["toes", "midfoot_a"],
    "midtarsal_flexion": ["toes", "midfoot_a", "midfoot_b"],
    "midtarsal_abduction": ["toes", "midfoot_a", "midfoot_b"],
    "talocalcaneal_inversion": ["toes", "midfoot_a", "midfoot_b", "rearfoot"],
    "talocrural_flexion": ["toes", "midfoot_a", "midfoot_b", "rearfoot"],
    "leg_rotation": ["toes", "midfoot_a", "midfoot_b", "rearfoot", "leg_b"],
}
LOAD_BODY = {"toes": "toes", "midfoot": "midfoot_a", "rearfoot": "rearfoot"}


def _axis_and_point(points: dict, vectors: dict, dof: str) -> tuple[np.ndarray, np.ndarray]:
    def unit(v):
        return v / np.linalg.norm(v)
    return {
        "mtp_flexion": (vectors["v1"], points["P3"]),
        "midfoot_rotation": (unit(points["P3"] - points["P4"]), points["P4"]),
        "midtarsal_flexion": (vectors["v4"], points["P5"]),
        "midtarsal_abduction": (vectors["v3"], points["P4"]),
        "talocalcaneal_inversion": (vectors["v5"], points["P7"]),
        "talocrural_flexion": (vectors["v6"], points["P8"]),
        "leg_rotation": (unit(points["P8"] - points["P9"]), points["P8"]),
    }[dof]


@pytest.mark.parametrize("side", ["right", "left"])
@pytest.mark.parametrize("load_body", ["toes", "midfoot", "rearfoot"])
def test_joint_torques_equal_r_cross_f_at_rest(side, load_body):
    """Each of the seven joint torques equals the analytic moment of the distal weights and of
    a vertical ground force at a known centre of pressure about that joint's axis, to 1e-9
    relative, in a posture rotated and translated arbitrarily in the lab."""
    anth = scale_subject(87.0, 1.87, 0.27, side)
    model = LegFootModel(anth)
    r = rotation([0.2, -0.3, 1.0], 0.7) @ rotation([1.0, 0.0, 0.0], 0.15)
    knee = np.array([0.3, -0.2, 0.55])

    def place(p):
        return knee + r @ (p - anth.points["P9"])

    points = {k: place(v) for k, v in anth.points.items()}
    vectors = {k: r @ v for k, v in anth.vectors.items()}
    coms = {b.name: place(b.com_m) for b in anth.bodies}
    masses = {b.name: b.mass_kg for b in anth.bodies}
    g = np.array([0.0, 0.0, -9.81])
    # centre of pressure: a point of the loaded body below its centre of mass
    com = coms[LOAD_BODY[load_body]]
    cop = com + r @ np.array([0.01, 0.004, -0.02])
    force = np.array([0.0, 0.0, 650.0])
    free = np.array([0.0, 0.0, 0.8])

    z = np.zeros(3)
    drivers = DriverSample(np.zeros(7), np.zeros(7), np.zeros(7), knee, z, z,
                           r @ anth.vectors["v7"], r @ anth.vectors["v8"], z, z)
    res = InverseDynamicsSolver(model).solve(drivers, ExternalLoad(load_body, force, cop, free))

    for k, dof in enumerate(DOF_NAMES):
        axis, c = _axis_and_point(points, vectors, dof)
        moment = np.zeros(3)
        for body in DISTAL[dof]:
            moment += np.cross(coms[body] - c, masses[body] * g)
        if LOAD_BODY[load_body] in DISTAL[dof]:
            moment += np.cross(cop - c, force) + free
        expected = -axis @ moment
        scale = max(1.0, np.linalg.norm(np.cross(cop - c, force)))
        assert abs(res.joint_torques[k] - expected) <= 1e-9 * scale, (dof, res.joint_torques[k], expected)
    assert np.allclose(res.qd, 0.0, atol=1e-14) and np.allclose(res.qdd, 0.0, atol=1e-12)


def test_forefoot_load_gives_plantarflexion_moment_at_rest():
    """Winter's convention: a vertical ground force under the fore-foot (ahead of the ankle)
    needs a plantarflexion moment at the talocrural joint (positive), and a force under the
    heel (behind it) a dorsiflexion moment (negative); both sides."""
    for side in ("right", "left"):
        anth = scale_subject(87.0, 1.87, 0.27, side)
        model = LegFootModel(anth)
        z = np.zeros(3)
        knee = anth.points["P9"] + np.array([0.0, 0.0, 0.1])
        d = DriverSample(np.zeros(7), np.zeros(7), np.zeros(7), knee, z, z, anth.vectors["v7"], anth.vectors["v8"], z, z)
        off = knee - anth.points["P9"]
        ankle = DOF_NAMES.index("talocrural_flexion")
        fore = InverseDynamicsSolver(model).solve(
            d, ExternalLoad("midfoot", np.array([0.0, 0.0, 700.0]), anth.points["P3"] + off, z))
        heel = InverseDynamicsSolver(model).solve(
            d, ExternalLoad("rearfoot", np.array([0.0, 0.0, 700.0]), anth.points["P6"] + off, z))
        assert fore.joint_moments[ankle] > 20.0
        assert heel.joint_moments[ankle] < -20.0
