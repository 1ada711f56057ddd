"""Independent cross-check of the core's inverse dynamics against Pinocchio's RNEA.

The core solves the 13-DOF leg-foot model in natural coordinates with Lagrange multipliers
(M qdd + Phi_q^T lambda = g + f_ext). Here the *same* mechanical system is rebuilt as a
Pinocchio kinematic tree from the scaled anthropometry alone (reference points, unit vectors,
masses, centres of mass, principal inertias) -- no core kinematics is used -- and driven by a
manufactured motion: analytic (sum-of-sines) trajectories of the knee pose (free flyer, 6 DOF)
and of the seven joint angles, with exact first and second derivatives given to both sides.
For a tree, the recursive Newton-Euler algorithm gives the joint generalized forces and the
spatial force transmitted through every joint, which must equal the core's driver torques,
joint reaction forces and knee wrench.

Tree (reference pose; every joint angle zero there, every body frame = model frame):
leg_a (free flyer, origin P9) -> leg_b about (P8-P9)/|P8-P9| through P8 -> talus (massless)
about v6 through P8 -> rearfoot about v5 through P7 -> cross (massless) about v4 through P5
-> midfoot_b about v3 through P4 -> midfoot_a about (P3-P4)/|P3-P4| through P4 -> toes about
v1 through P3. Joint coordinate = anatomical_sign[k] * anatomical angle k.
"""

from __future__ import annotations

import numpy as np
import pytest
from support import LazyModule

from legfoot_ros.core import (
    DOF_NAMES, DriverSample, ExternalLoad, InverseDynamicsSolver, LegFootModel, scale_subject,
)

pin = LazyModule("pinocchio")  # imported by the worker that runs these tests only

REL_TOL = 1e-6
TIMES = np.linspace(0.0, 0.9, 7)  # s, instants of the manufactured motion
GRAVITY = np.array([0.0, 0.0, -9.81])

# ---------------------------------------------------------------- manufactured motion
# each scalar signal s(t) = c0 + sum_i A_i sin(w_i t + p_i): exact derivatives.
_ANGLE_SIGNALS = {  # anatomical joint angles, rad (DOF_NAMES order)
    "mtp_flexion": (0.20, [(0.35, 7.0, 0.3), (0.08, 17.0, 1.1)]),
    "midtarsal_flexion": (-0.05, [(0.12, 9.0, -0.4), (0.04, 21.0, 0.7)]),
    "midtarsal_abduction": (0.03, [(0.10, 8.0, 2.0), (0.03, 19.0, -1.3)]),
    "midfoot_rotation": (-0.04, [(0.09, 11.0, 0.9), (0.03, 23.0, 0.2)]),
    "talocrural_flexion": (-0.10, [(0.30, 6.0, 0.1), (0.06, 15.0, -0.8)]),
    "talocalcaneal_inversion": (0.05, [(0.15, 8.5, -1.7), (0.05, 18.0, 0.5)]),
    "leg_rotation": (0.02, [(0.12, 5.5, 1.4), (0.04, 13.0, -2.1)]),
}
_KNEE_POINT_SIGNALS = (  # m, lab
    (0.10, [(0.25, 6.0, 0.0), (0.03, 14.0, 0.6)]),
    (-0.05, [(0.06, 5.0, 1.0), (0.02, 12.0, -0.4)]),
    (0.50, [(0.04, 12.0, 0.5), (0.01, 25.0, 1.9)]),
)
_KNEE_ROT_AXES = (np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]),
                  np.array([0.0, 0.0, 1.0]))  # R = R_a1(s1) R_a2(s2) R_a3(s3)
_KNEE_ROT_SIGNALS = (
    (0.15, [(0.45, 6.0, 0.2), (0.05, 16.0, -0.3)]),
    (0.05, [(0.10, 7.0, -1.0), (0.03, 18.0, 0.8)]),
    (-0.10, [(0.20, 4.5, 0.4), (0.04, 11.0, 1.5)]),
)


def _signal(spec, t):
    """(s, ds/dt, d2s/dt2) of c0 + sum A sin(w t + p)."""
    c0, terms = spec
    s, sd, sdd = c0, 0.0, 0.0
    for a, w, p in terms:
        s += a * np.sin(w * t + p)
        sd += a * w * np.cos(w * t + p)
        sdd -= a * w * w * np.sin(w * t + p)
    return s, sd, sdd


def _rot(axis, angle):
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def knee_pose(t):
    """Knee-frame rotation R(t), lab angular velocity omega, lab angular acceleration alpha,
    and knee point p, p_dot, p_ddot (lab)."""
    sig = [_signal(s, t) for s in _KNEE_ROT_SIGNALS]
    r = np.eye(3)
    omega = np.zeros(3)
    alpha = np.zeros(3)
    for axis, (s, sd, sdd) in zip(_KNEE_ROT_AXES, sig):
        u = r @ axis  # current lab direction of this factor's axis, du/dt = omega_before x u
        alpha = alpha + u * sdd + np.cross(omega, u) * sd
        omega = omega + u * sd
        r = r @ _rot(axis, s)
    p = np.array([_signal(s, t) for s in _KNEE_POINT_SIGNALS])
    return r, omega, alpha, p[:, 0], p[:, 1], p[:, 2]


def joint_angles(t):
    """Anatomical angles, angular velocities, angular accelerations (7 each)."""
    a = np.array([_signal(_ANGLE_SIGNALS[n], t) for n in DOF_NAMES])
    return a[:, 0], a[:, 1], a[:, 2]


def drivers_at(anth, t):
    """The core's DriverSample of the manufactured motion at time t."""
    r, omega, alpha, p, pd, pdd = knee_pose(t)
    ang, angd, angdd = joint_angles(t)
    return DriverSample(ang, angd, angdd, p, pd, pdd, r @ anth.vectors["v7"], r @ anth.vectors["v8"],
                        omega, alpha)


# ---------------------------------------------------------------- Pinocchio model
_UNIT = lambda a: a / np.linalg.norm(a)  # noqa: E731


def build_pinocchio(anth):
    """Pinocchio model of the tree from the anthropometry alone.

    Every joint frame has the model-frame orientation in the reference pose and its origin on
    its axis: leg_a at P9, the others at the point listed. Returns (model, joint ids by body
    name, dof index of each revolute joint, joint origin in the reference pose by body name).
    """
    p, v = anth.points, anth.vectors
    tree = (  # (body, parent body, axis, point on axis, dof name)
        ("leg_b", "leg_a", _UNIT(p["P8"] - p["P9"]), p["P8"], "leg_rotation"),
        ("talus", "leg_b", v["v6"], p["P8"], "talocrural_flexion"),
        ("rearfoot", "talus", v["v5"], p["P7"], "talocalcaneal_inversion"),
        ("cross", "rearfoot", v["v4"], p["P5"], "midtarsal_flexion"),
        ("midfoot_b", "cross", v["v3"], p["P4"], "midtarsal_abduction"),
        ("midfoot_a", "midfoot_b", _UNIT(p["P3"] - p["P4"]), p["P4"], "midfoot_rotation"),
        ("toes", "midfoot_a", v["v1"], p["P3"], "mtp_flexion"),
    )
    model = pin.Model()
    model.gravity = pin.Motion(np.concatenate([GRAVITY, np.zeros(3)]))
    origin = {"leg_a": p["P9"].copy()}
    jid = {"leg_a": model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "leg_a")}
    dof = {}
    for body, parent, axis, point, name in tree:
        placement = pin.SE3(np.eye(3), point - origin[parent])
        jid[body] = model.addJoint(jid[parent], pin.JointModelRevoluteUnaligned(axis), placement, body)
        origin[body] = point.copy()
        dof[body] = DOF_NAMES.index(name)
    for b in anth.bodies:
        inertia = pin.Inertia(b.mass_kg, b.com_m - origin[b.name], np.diag(b.inertia_kgm2))
        model.appendBodyToJoint(jid[b.name], inertia, pin.SE3.Identity())
    # the massless talus and cross keep Pinocchio's zero inertia
    return model, jid, dof, origin


def pinocchio_state(model, jid, dof, anatomical_sign, t):
    """q, v, a of the manufactured motion in Pinocchio's conventions.

    Free flyer: q = (position of the joint origin P9, quaternion of R); v = (R^T p_dot,
    R^T omega) is the spatial velocity in the local frame, and a = dv/dt componentwise:
    d(R^T p_dot)/dt = R^T p_ddot - omega_loc x v_loc (the spatial, not classical, linear
    acceleration), d(R^T omega)/dt = R^T alpha. Revolutes: anatomical_sign * angle.
    """
    r, omega, alpha, pt, pd, pdd = knee_pose(t)
    ang, angd, angdd = joint_angles(t)
    q = np.zeros(model.nq)
    v = np.zeros(model.nv)
    a = np.zeros(model.nv)
    q[:7] = pin.SE3ToXYZQUAT(pin.SE3(r, pt))
    w_loc = r.T @ omega
    v_loc = r.T @ pd
    v[:3], v[3:6] = v_loc, w_loc
    a[:3], a[3:6] = r.T @ pdd - np.cross(w_loc, v_loc), r.T @ alpha
    for body, k in dof.items():
        j = model.joints[jid[body]]
        q[j.idx_q] = anatomical_sign[k] * ang[k]
        v[j.idx_v] = anatomical_sign[k] * angd[k]
        a[j.idx_v] = anatomical_sign[k] * angdd[k]
    return q, v, a


# ---------------------------------------------------------------- loads
_LOADED = {"toes": "toes", "midfoot": "midfoot_a", "rearfoot": "rearfoot"}
_SOLE_POINT = {"toes": ("P1", "P2"), "midfoot": ("P3", "P4"), "rearfoot": ("P6", "P5")}


def load_at(anth, body, data, jid, origin, t):
    """A ground-reaction-like load on a body: vertical ~600-800 N, shear, a free moment about
    z, centre of pressure 1 cm below the midpoint of two of the body's points (lab)."""
    if body is None:
        return None
    a, b = _SOLE_POINT[body]
    local = 0.5 * (anth.points[a] + anth.points[b]) + np.array([0.0, 0.0, -0.01]) - origin[_LOADED[body]]
    cop = data.oMi[jid[_LOADED[body]]].act(local)
    force = np.array([60.0 * np.sin(3.0 * t + 0.4), -35.0 * np.cos(2.0 * t), 700.0 + 120.0 * np.sin(5.0 * t)])
    free = np.array([0.0, 0.0, 4.0 * np.sin(4.0 * t + 1.0)])
    return ExternalLoad(body, force, cop, free)


def pinocchio_fext(model, data, jid, load):
    """One pin.Force per joint, local frame: the lab force at the COP plus the free moment,
    written as a wrench at the lab origin (F, c x F + T) and moved into the loaded body's
    joint frame."""
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    if load is not None:
        f_world = pin.Force(load.force, np.cross(load.point, load.force) + load.free_moment)
        j = jid[_LOADED[load.body]]
        fext[j] = data.oMi[j].actInv(f_world)
    return fext


# ---------------------------------------------------------------- the comparison
_REACTION_BODY = ("toes", "cross", "rearfoot", "talus")  # distal body of mtp, midtarsal, talocalc., talocrural
_POINT_BODY = {"P1": "toes", "P2": "toes", "P3": "midfoot_a", "P4": "midfoot_a", "P5": "rearfoot",
               "P6": "rearfoot", "P7": "rearfoot", "P8": "leg_a", "P9": "leg_a"}


def run_motion(side, body):
    """Core results and Pinocchio RNEA results over the instants, stacked."""
    anth = scale_subject(87, 1.87, 0.27, side)
    core_model = LegFootModel(anth, gravity_m_s2=tuple(GRAVITY))
    solver = InverseDynamicsSolver(core_model)
    sign = core_model.anatomical_sign
    model, jid, dof, origin = build_pinocchio(anth)
    data = model.createData()
    assert abs(sum(i.mass for i in model.inertias) - core_model.total_mass) < 1e-12
    out = {k: [] for k in ("core_tau", "pin_tau", "core_rf", "pin_rf", "core_kf", "pin_kf",
                           "core_km", "pin_km", "pos_err", "talus_n3")}
    for t in TIMES:
        q, v, a = pinocchio_state(model, jid, dof, sign, t)
        pin.forwardKinematics(model, data, q)
        load = load_at(anth, body, data, jid, origin, t)
        fext = pinocchio_fext(model, data, jid, load)
        tau = pin.rnea(model, data, q, v, a, fext)
        res = solver.solve(drivers_at(anth, t), load)
        # same configuration? (core points vs the Pinocchio tree's placement of them)
        qs = res.q.reshape(-1, 3)
        pts = [data.oMi[jid[_POINT_BODY[n]]].act(anth.points[n] - origin[_POINT_BODY[n]])
               for n in _POINT_BODY]
        out["pos_err"].append(np.max(np.abs(qs[:9] - np.array(pts))))
        out["core_tau"].append(res.joint_torques)
        pt = np.zeros(7)
        for b, k in dof.items():
            pt[k] = tau[model.joints[jid[b]].idx_v]
        out["pin_tau"].append(pt)
        lab = lambda b: data.oMi[jid[b]].rotation @ data.f[jid[b]].linear  # noqa: E731
        out["core_rf"].append(res.reaction_forces)
        out["pin_rf"].append(np.array([lab(b) for b in _REACTION_BODY]))
        out["talus_n3"].append(np.max(np.abs(lab("rearfoot") - lab("talus"))))
        r0 = data.oMi[jid["leg_a"]].rotation
        out["core_kf"].append(res.knee_force)
        out["core_km"].append(res.knee_moment)
        out["pin_kf"].append(r0 @ tau[0:3])   # free-flyer tau = wrench at its origin P9, local
        out["pin_km"].append(r0 @ tau[3:6])
    return {k: np.array(v) for k, v in out.items()}


def _rel(core, ref, axis):
    """max |core - ref| / peak magnitude of ref over the motion (per quantity)."""
    diff = np.linalg.norm(core - ref, axis=axis) if axis is not None else np.abs(core - ref)
    mag = np.linalg.norm(ref, axis=axis) if axis is not None else np.abs(ref)
    peak = np.maximum(mag.max(axis=0), 1e-9)
    return (diff.max(axis=0) / peak)


CASES = [(side, body) for side in ("right", "left") for body in (None, "toes", "midfoot", "rearfoot")]


@pytest.mark.parametrize("side,body", CASES, ids=[f"{s}-{b or 'noload'}" for s, b in CASES])
def test_inverse_dynamics_matches_pinocchio_rnea(side, body):
    """Newton-Euler of the same tree gives the core's Lagrange-multiplier results.

    For the manufactured motion (knee pose + seven joint angles, exact derivatives; gravity,
    inertia and, except in the unloaded case, a ground-reaction force with free moment on
    toes / midfoot_a / rearfoot), at every instant:
    * the configuration the core solves equals the Pinocchio tree's placement of P1..P9;
    * each driver torque (proximal on distal, about the tree axis) equals RNEA's joint
      generalized force tau = S^T f of that revolute;
    * each reaction force (proximal on distal, lab) equals the linear part of the spatial
      force transmitted through the joint (data.f, rotated to the lab); midtarsal is the
      rearfoot -> cross joint, talocalcaneal talus -> rearfoot, talocrural leg_b -> talus;
    * the knee force and couple (thigh on leg at P9) equal the free flyer's tau, the wrench
      the root joint supplies at its origin P9, rotated to the lab;
    * (sanity) the massless talus transmits the same force at both its joints (Newton III);
    all to 1e-6 of each quantity's peak over the motion.
    """
    r = run_motion(side, body)
    rel = {
        "joint_torques": _rel(r["core_tau"], r["pin_tau"], None),
        "reaction_forces": _rel(r["core_rf"], r["pin_rf"], -1),
        "knee_force": _rel(r["core_kf"], r["pin_kf"], -1),
        "knee_moment": _rel(r["core_km"], r["pin_km"], -1),
    }
    print(f"\n[{side}, load={body}] max position diff {r['pos_err'].max():.2e} m; "
          f"talus Newton III |F_tc - F_cr| max {r['talus_n3'].max():.2e} N")
    for k, v in rel.items():
        print(f"  {k}: max rel diff {np.max(v):.2e} (per item {np.array2string(v, precision=1)})")
    assert r["pos_err"].max() < 1e-9
    assert r["talus_n3"].max() < 1e-9 * max(1.0, np.abs(r["pin_rf"]).max())
    for k, v in rel.items():
        assert np.max(v) < REL_TOL, (k, v)


def test_manufactured_motion_derivatives():
    """The analytic derivatives handed to both solvers are those of the trajectories:
    central differences of the angles, the knee point and the knee frame (omega from
    dR/dt R^T, alpha from d omega/dt) agree with them; also R stays a proper rotation."""
    h = 1e-5
    for t in (0.13, 0.58):
        ang = [joint_angles(t + s * h) for s in (-1, 0, 1)]
        np.testing.assert_allclose((ang[2][0] - ang[0][0]) / (2 * h), ang[1][1], atol=1e-8)
        np.testing.assert_allclose((ang[2][1] - ang[0][1]) / (2 * h), ang[1][2], atol=1e-6)
        kp = [knee_pose(t + s * h) for s in (-1, 0, 1)]
        r, omega, alpha, p, pd, pdd = kp[1]
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(r) > 0
        np.testing.assert_allclose((kp[2][3] - kp[0][3]) / (2 * h), pd, atol=1e-8)
        np.testing.assert_allclose((kp[2][4] - kp[0][4]) / (2 * h), pdd, atol=1e-6)
        w = (kp[2][0] - kp[0][0]) / (2 * h) @ r.T
        np.testing.assert_allclose(np.array([w[2, 1], w[0, 2], w[1, 0]]), omega, atol=1e-8)
        np.testing.assert_allclose((kp[2][1] - kp[0][1]) / (2 * h), alpha, atol=1e-6)


def test_pinocchio_free_flyer_acceleration_convention():
    """Pinocchio's free-flyer (v, a) built here reproduce the lab kinematics of the knee:
    the classical acceleration of P9 from Pinocchio equals p_ddot and the frame's angular
    acceleration equals alpha (guards the spatial-vs-classical conversion)."""
    anth = scale_subject(87, 1.87, 0.27, "right")
    sign = LegFootModel(anth).anatomical_sign
    model, jid, dof, _ = build_pinocchio(anth)
    data = model.createData()
    t = 0.37
    q, v, a = pinocchio_state(model, jid, dof, sign, t)
    pin.forwardKinematics(model, data, q, v, a)
    r, omega, alpha, p, pd, pdd = knee_pose(t)
    j = jid["leg_a"]
    acc = pin.getClassicalAcceleration(model, data, j, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    vel = pin.getVelocity(model, data, j, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(data.oMi[j].translation, p, atol=1e-14)
    np.testing.assert_allclose(vel.linear, pd, atol=1e-12)
    np.testing.assert_allclose(vel.angular, omega, atol=1e-12)
    np.testing.assert_allclose(acc.linear, pdd, atol=1e-11)
    np.testing.assert_allclose(acc.angular, alpha, atol=1e-11)
