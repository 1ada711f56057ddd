"""Peer benchmark: one inverse-dynamics frame of legfoot_ros, OpenSim and Pinocchio, in one run.

Run:  .venv/bin/python benchmarks/bench_peers.py [--json] [--rounds N] [--block N]
(imports this checkout's legfoot_ros, the folder above this one; about 5 s on the reference machine)

What each figure measures. Every per-frame figure is one time.perf_counter() pair around the
call(s) named, one frame at a time, on one core (BLAS single-threaded), Python call overhead
included; median and 99th percentile over all timed frames, in microseconds. The motion is the
built-in synthetic walk (87 kg, 1.87 m, 0.27 m foot, right leg, 100 Hz, 221 frames, loads on),
cycled through.

* legfoot frame: ``InverseDynamicsSolver(model, warm_start="forward_kinematics").solve(sample,
  load)``, the leg processor's per-frame path (as ``bench_frame.py`` times it). From the drivers
  (7 anatomical joint angles and the knee pose, P9 + two axes, with first and second time
  derivatives) and the ground reaction (force, centre of pressure, free moment) it does the
  position analysis (closed-form forward kinematics of the 63 natural coordinates, then the 67
  constraint rows and their Jacobian evaluated and the residual checked), the velocity and
  acceleration analyses, the Lagrange multipliers (Phi_q^T lambda = g - M qdd; one LU of the
  63 x 63 Jacobian serves all three solves) and the reported quantities (joint angles, torques,
  Winter moments, 4 joint reaction forces in lab and proximal frames, knee force and couple),
  returned as numpy arrays in a ``FrameResult``.
* legfoot batch: ``inverse_dynamics_trial`` on one block of frames (the same frames as the others
  in that round, loads on): frames/s = block / time of the call, median over the blocks (and the
  per-frame time it implies). ``bench_frame.py`` measures it on one 20,000-frame call instead.
* OpenSim core: ``opensim.InverseDynamicsSolver.solve(state, udot)`` alone. Before the timer the
  frame's q and u are set in the state and the state is realized to Stage::Velocity; the call
  realizes Stage::Dynamics (the model's forces: gravity) and runs Simbody's
  calcResidualForceIgnoringConstraints (recursive Newton-Euler) and returns a SimTK::Vector of
  the 13 generalized forces. Gravity only: NO ground reaction (see below).
* OpenSim from numpy: the whole frame from numpy arrays already in the state's order:
  ``state.setQ(Vector.createFromMat(q))``, ``setU(...)``, ``model.realizeVelocity(state)``,
  ``solve(state, Vector.createFromMat(udot))``, ``.to_numpy()``. Gravity only.
* Pinocchio rnea: ``pin.rnea(model, data, q, v, a)`` on numpy arrays (gravity, no ground
  reaction), and ``pin.rnea(model, data, q, v, a, fext)`` with the frame's ground reaction as a
  ``pin.StdVec_Force`` (one local-frame wrench per joint) built before the timer.
* ratio legfoot/OpenSim core: median(legfoot frame) / median(OpenSim core), and the median over
  rounds of the per-round ratio of medians (robust to drift).

Interleaving: ``--rounds`` rounds; in each round every measurement runs one block of ``--block``
consecutive frames (the same frames for all), in an order rotated by one every round, so machine
drift reaches all of them alike. One warm-up block of each before the first round. The first
frames of a block run on caches the previous measurement cooled: they are in the p99 (for
Pinocchio's ~2 us call most of its p99; without each block's first 5 frames it is ~4 us).

How the peers' models correspond to legfoot's. Equal: the mechanical system and the motion.
Both peers get the kinematic tree of ``test/test_dynamics_pinocchio.py``, built here from the
scaled anthropometry alone: leg_a (free joint at the knee point P9; 6 DOF) -> leg_b (leg
rotation about P9->P8 through P8) -> talus (massless; talocrural about v6 through P8) ->
rearfoot (talocalcaneal about v5 through P7) -> cross (massless; midtarsal flexion about v4
through P5) -> midfoot_b (midtarsal abduction about v3 through P4) -> midfoot_a (midfoot
rotation about P4->P3 through P4) -> toes (MTP about v1 through P3): 13 DOF, the seven joint
coordinates of ``DOF_NAMES`` as revolutes (coordinate = anatomical_sign x anatomical angle), the
six massive bodies' masses, centres of mass and inertia tensors of ``scale_subject``, lab
gravity (0, 0, -9.81). Each frame's q, v, a are the synthetic walk's drivers converted exactly:
OpenSim's FreeJoint q = body-fixed X-Y-Z Euler angles + P9 in ground (the state holds 14 q; one
slot is unused), u = angular velocity and velocity of P9 in ground, udot = their lab
derivatives; Pinocchio's free flyer q = P9 + quaternion, v and a the local-frame spatial
velocity and (spatial) acceleration. Checked every run, outside the timing, over the whole
trial: the peers' 7 revolute generalized forces equal legfoot's joint torques, and their free
joint's wrench legfoot's knee force and couple, to ~1e-14 of the peak ("agreement" below;
OpenSim with the ground reaction added as J^T F, Pinocchio through fext).
Differs: the work. The peers run inverse dynamics on given q, v, a of a minimal-coordinate tree
(13 speeds): no position, velocity or acceleration analysis, no constraint system; legfoot's
natural coordinates solve the position/velocity/acceleration analysis from the drivers too and
a 63-unknown multiplier system, so it does more work per frame than an rnea on given q, v, a,
and reports more (reaction forces at four joints, moments in Winter's signs). The OpenSim
figures carry no ground reaction (``solve(state, udot)`` applies the model's forces only;
legfoot applies it on every loaded frame, ~60 % of them); in Newton-Euler a ground reaction is
one spatial force more in the backward pass, its cost the difference between the two Pinocchio
figures. Python overhead differs: legfoot's call checks and wraps ten driver arrays and the
load and allocates its results; Pinocchio's is one boost.python call; OpenSim's a SWIG call
returning a SimTK::Vector.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's legfoot_ros, not whichever the venv's editable install names

# one core: keep BLAS single-threaded (as bench_frame.py)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import legfoot_ros  # noqa: E402
import opensim as osim  # noqa: E402
import pinocchio as pin  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from legfoot_ros.core import (  # noqa: E402
    DOF_NAMES, InverseDynamicsSolver, LegFootModel, inverse_dynamics_trial, scale_subject,
)
from legfoot_ros.core.kinematics import DriverSample  # noqa: E402
from legfoot_ros.core.synthetic import synthetic_walk  # noqa: E402

GRAVITY = np.array([0.0, 0.0, -9.81])
LOADED = {"toes": "toes", "midfoot": "midfoot_a", "rearfoot": "rearfoot"}
"""ExternalLoad.body -> tree body that carries it (legfoot's LOADABLE_BODIES)."""


def _unit(a: np.ndarray) -> np.ndarray:
    return a / np.linalg.norm(a)


# ---------------------------------------------------------------- the tree (both peers)
def chain(anth):
    """(body, parent, unit axis, point on the axis, dof name) of the seven revolutes and the joint
    origin of every body in the reference pose (leg_a: P9), as test_dynamics_pinocchio.py."""
    p, v = anth.points, anth.vectors
    tree = (
        ("leg_b", "leg_a", _unit(p["P8"] - p["P9"]), p["P8"], "leg_rotation"),
        ("talus", "leg_b", v["v6"], p["P8"], "talocrural_flexion"),
        ("rearfoot", "talus", v["v5"], p["P7"], "talocalcaneal_inversion"),
        ("cross", "rearfoot", v["v4"], p["P5"], "midtarsal_flexion"),
        ("midfoot_b", "cross", v["v3"], p["P4"], "midtarsal_abduction"),
        ("midfoot_a", "midfoot_b", _unit(p["P3"] - p["P4"]), p["P4"], "midfoot_rotation"),
        ("toes", "midfoot_a", v["v1"], p["P3"], "mtp_flexion"),
    )
    origin = {"leg_a": p["P9"].copy()}
    for body, _, _, point, _ in tree:
        origin[body] = point.copy()
    return tree, origin


def knee_rotations(anth, d: DriverSample) -> np.ndarray:
    """(n, 3, 3) rotation of leg_a from its reference pose: R v7 = knee_x, R v8 = knee_y."""
    v7, v8 = anth.vectors["v7"], anth.vectors["v8"]
    ref = np.column_stack([v7, v8, np.cross(v7, v8)])
    now = np.stack([d.knee_x, d.knee_y, np.cross(d.knee_x, d.knee_y)], axis=-1)
    return now @ ref.T


def build_pinocchio(anth):
    """Pinocchio model: (model, joint id by body, dof index by revolute body, origins)."""
    tree, origin = chain(anth)
    model = pin.Model()
    model.gravity = pin.Motion(np.concatenate([GRAVITY, np.zeros(3)]))
    jid = {"leg_a": model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "leg_a")}
    dof = {}
    for body, parent, axis, point, name in tree:
        placement = pin.SE3(np.eye(3), point - origin[parent])
        jid[body] = model.addJoint(jid[parent], pin.JointModelRevoluteUnaligned(axis), placement, body)
        dof[body] = DOF_NAMES.index(name)
    for b in anth.bodies:  # the massless talus and cross keep Pinocchio's zero inertia
        model.appendBodyToJoint(jid[b.name], pin.Inertia(b.mass_kg, b.com_m - origin[b.name], b.inertia_tensor()),
                                pin.SE3.Identity())
    return model, jid, dof, origin


def pinocchio_motion(anth, legfoot, pmodel, jid, dof, trial):
    """q (n, 14), v, a (n, 13) of the trial; fext (StdVec_Force per frame, local joint frames)."""
    d = trial.drivers
    n = len(trial.time_s)
    rot = knee_rotations(anth, d)
    q, v, a = np.zeros((n, pmodel.nq)), np.zeros((n, pmodel.nv)), np.zeros((n, pmodel.nv))
    data = pmodel.createData()
    sign = legfoot.anatomical_sign
    fext = []
    for k in range(n):
        r = rot[k]
        q[k, :7] = pin.SE3ToXYZQUAT(pin.SE3(r, d.knee_point[k]))
        w_loc, v_loc = r.T @ d.knee_omega[k], r.T @ d.knee_velocity[k]
        v[k, :3], v[k, 3:6] = v_loc, w_loc
        a[k, :3], a[k, 3:6] = r.T @ d.knee_acceleration[k] - np.cross(w_loc, v_loc), r.T @ d.knee_alpha[k]
        for body, j in dof.items():
            jm = pmodel.joints[jid[body]]
            q[k, jm.idx_q] = sign[j] * d.angles[k, j]
            v[k, jm.idx_v] = sign[j] * d.angular_velocity[k, j]
            a[k, jm.idx_v] = sign[j] * d.angular_acceleration[k, j]
        pin.forwardKinematics(pmodel, data, q[k])
        forces = pin.StdVec_Force()
        for _ in range(pmodel.njoints):
            forces.append(pin.Force.Zero())
        load = trial.loads[k]
        if load is not None:
            world = pin.Force(load.force, np.cross(load.point, load.force) + load.free_moment)
            j = jid[LOADED[load.body]]
            forces[j] = data.oMi[j].actInv(world)
        fext.append(forces)
    return q, v, a, fext


def build_opensim(anth):
    """OpenSim model of the same tree: (model, state, bodies by name, q index, u index by
    coordinate name). Every body frame has its joint origin and the model-frame orientation in
    the reference pose; each revolute a PinJoint whose joint frames put z on the axis."""
    tree, origin = chain(anth)
    seg = {b.name: b for b in anth.bodies}
    model = osim.Model()
    model.setName("legfoot_chain")
    model.setGravity(osim.Vec3(*GRAVITY))
    bodies = {}
    for name in origin:
        if name in seg:
            b = seg[name]
            inertia = b.inertia_tensor()
            bodies[name] = osim.Body(name, b.mass_kg, osim.Vec3(*(b.com_m - origin[name])),
                                     osim.Inertia(inertia[0, 0], inertia[1, 1], inertia[2, 2],
                                                  inertia[0, 1], inertia[0, 2], inertia[1, 2]))
        else:  # talus, cross: massless links (Simbody accepts them inside the chain)
            bodies[name] = osim.Body(name, 0.0, osim.Vec3(0.0), osim.Inertia(0.0, 0.0, 0.0))
        model.addBody(bodies[name])
    zero = osim.Vec3(0.0)
    model.addJoint(osim.FreeJoint("knee", model.getGround(), zero, zero, bodies["leg_a"], zero, zero))
    for body, parent, axis, point, name in tree:
        helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = _unit(np.cross(helper, axis))
        euler = osim.Vec3(*Rotation.from_matrix(np.column_stack([x, np.cross(axis, x), axis])).as_euler("XYZ"))
        model.addJoint(osim.PinJoint(name, bodies[parent], osim.Vec3(*(point - origin[parent])), euler,
                                     bodies[body], zero, euler))
    state = model.initSystem()
    coords = model.getCoordinateSet()
    qi, ui = {}, {}
    for i in range(coords.getSize()):  # where each coordinate lives in the state's Q and U
        c = coords.get(i)
        probe = osim.State(state)
        c.setValue(probe, 1.0, False)
        qi[c.getName()] = int(np.flatnonzero(probe.getQ().to_numpy())[0])
        probe = osim.State(state)
        c.setSpeedValue(probe, 1.0)
        ui[c.getName()] = int(np.flatnonzero(probe.getU().to_numpy())[0])
    return model, state, bodies, qi, ui


def opensim_motion(anth, legfoot, state, qi, ui, trial):
    """Q (n, nq), U, UDOT (n, nu) of the trial in the state's order."""
    d = trial.drivers
    n = len(trial.time_s)
    euler = Rotation.from_matrix(knee_rotations(anth, d)).as_euler("XYZ")
    q, u, ud = np.zeros((n, state.getNQ())), np.zeros((n, state.getNU())), np.zeros((n, state.getNU()))
    for k in range(3):  # FreeJoint: coords 0-2 rotation (Euler X-Y-Z), 3-5 translation; u in ground
        rc, tc = f"knee_coord_{k}", f"knee_coord_{k + 3}"
        q[:, qi[rc]], u[:, ui[rc]], ud[:, ui[rc]] = euler[:, k], d.knee_omega[:, k], d.knee_alpha[:, k]
        q[:, qi[tc]], u[:, ui[tc]], ud[:, ui[tc]] = d.knee_point[:, k], d.knee_velocity[:, k], d.knee_acceleration[:, k]
    sign = legfoot.anatomical_sign
    for j, name in enumerate(DOF_NAMES):
        c = f"{name}_coord_0"
        q[:, qi[c]] = sign[j] * d.angles[:, j]
        u[:, ui[c]] = sign[j] * d.angular_velocity[:, j]
        ud[:, ui[c]] = sign[j] * d.angular_acceleration[:, j]
    return q, u, ud


# ---------------------------------------------------------------- agreement (untimed)
def _rel(peer: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(peer - ref).max() / max(np.abs(ref).max(), 1e-12))


def agreement(legfoot, trial, pmodel, jid, dof, pq, pv, pa, fext, omodel, ostate, obodies, qi, ui, oq, ou, oud):
    """Largest difference of each peer from legfoot over the trial, relative to the peak:
    revolute generalized forces vs joint torques, free-joint wrench vs knee force and couple."""
    ref = inverse_dynamics_trial(legfoot, trial.time_s, trial.drivers, trial.loads)
    n = len(trial.time_s)
    data = pmodel.createData()
    ptau = np.zeros((n, 7))
    pkf, pkm = np.zeros((n, 3)), np.zeros((n, 3))
    for k in range(n):
        tau = pin.rnea(pmodel, data, pq[k], pv[k], pa[k], fext[k])
        for body, j in dof.items():
            ptau[k, j] = tau[pmodel.joints[jid[body]].idx_v]
        r0 = pin.XYZQUATToSE3(pq[k, :7]).rotation  # (rnea leaves data.oMi alone)
        pkf[k], pkm[k] = r0 @ tau[0:3], r0 @ tau[3:6]  # the free flyer's wrench at P9, local -> lab
    solver = osim.InverseDynamicsSolver(omodel)
    matter = omodel.getMatterSubsystem()
    nu = ostate.getNU()
    otau = np.zeros((n, nu))
    for k in range(n):
        ostate.setQ(osim.Vector.createFromMat(oq[k]))
        ostate.setU(osim.Vector.createFromMat(ou[k]))
        omodel.realizeVelocity(ostate)
        tau = solver.solve(ostate, osim.Vector.createFromMat(oud[k])).to_numpy()
        load = trial.loads[k]
        if load is not None:  # the ground reaction as generalized forces J^T F, subtracted
            body = obodies[LOADED[load.body]]
            x = body.getTransformInGround(ostate)
            r = np.array([[x.R().get(i, j) for j in range(3)] for i in range(3)])
            station = r.T @ (load.point - x.p().to_numpy())
            f = osim.Vector(nu, 0.0)
            matter.multiplyByFrameJacobianTranspose(
                ostate, body.getMobilizedBodyIndex(), osim.Vec3(*station),
                osim.SpatialVec(osim.Vec3(*load.free_moment), osim.Vec3(*load.force)), f)
            tau = tau - f.to_numpy()
        otau[k] = tau
    o7 = otau[:, [ui[f"{name}_coord_0"] for name in DOF_NAMES]]
    okm, okf = otau[:, [ui[f"knee_coord_{k}"] for k in range(3)]], otau[:, [ui[f"knee_coord_{k}"] for k in range(3, 6)]]
    return {
        "pinocchio_joint_torques": _rel(ptau, ref.joint_torques),
        "pinocchio_knee_wrench": max(_rel(pkf, ref.knee_force), _rel(pkm, ref.knee_moment)),
        "opensim_joint_torques": _rel(o7, ref.joint_torques),
        "opensim_knee_wrench": max(_rel(okf, ref.knee_force), _rel(okm, ref.knee_moment)),
    }


# ---------------------------------------------------------------- timed blocks
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--rounds", type=int, default=100, help="interleaved rounds (default 100)")
    ap.add_argument("--block", type=int, default=200, help="frames per measurement per round (default 200)")
    args = ap.parse_args(argv)

    anth = scale_subject(87.0, 1.87, 0.27, "right")
    legfoot = LegFootModel(anth)
    trial = synthetic_walk(legfoot, cycles=2)
    n = len(trial.time_s)
    d = trial.drivers
    fields = DriverSample.__dataclass_fields__
    samples = [DriverSample(**{f: getattr(d, f)[k] for f in fields}) for k in range(n)]
    times = [float(t) for t in trial.time_s]

    pmodel, jid, dof, _ = build_pinocchio(anth)
    pdata = pmodel.createData()
    pq, pv, pa, fext = pinocchio_motion(anth, legfoot, pmodel, jid, dof, trial)
    omodel, ostate, obodies, qi, ui = build_opensim(anth)
    oq, ou, oud = opensim_motion(anth, legfoot, ostate, qi, ui, trial)
    agree = agreement(legfoot, trial, pmodel, jid, dof, pq, pv, pa, fext, omodel, ostate, obodies, qi, ui,
                      oq, ou, oud)
    oq_v = [osim.Vector.createFromMat(x) for x in oq]  # the core figure's inputs, made once
    ou_v = [osim.Vector.createFromMat(x) for x in ou]
    oud_v = [osim.Vector.createFromMat(x) for x in oud]
    osolver = osim.InverseDynamicsSolver(omodel)
    lsolver = InverseDynamicsSolver(legfoot, warm_start="forward_kinematics")
    loads = trial.loads
    clock = time.perf_counter
    block = args.block

    def frames_of(start: int) -> list[int]:
        return [(start + i) % n for i in range(block)]

    def legfoot_frame(ks, out):
        for k in ks:
            t0 = clock()
            lsolver.solve(samples[k], loads[k], time_s=times[k], frame=k)
            out.append(clock() - t0)

    def legfoot_batch(ks, out):
        idx = np.array(ks)
        sub = DriverSample(**{f: np.ascontiguousarray(getattr(d, f)[idx]) for f in fields})
        sub_t, sub_loads = trial.time_s[idx], [loads[k] for k in ks]
        t0 = clock()
        inverse_dynamics_trial(legfoot, sub_t, sub, sub_loads)
        out.append(clock() - t0)

    def opensim_core(ks, out):
        for k in ks:
            ostate.setQ(oq_v[k])
            ostate.setU(ou_v[k])
            omodel.realizeVelocity(ostate)
            t0 = clock()
            osolver.solve(ostate, oud_v[k])
            out.append(clock() - t0)

    def opensim_numpy(ks, out):
        vec = osim.Vector.createFromMat
        for k in ks:
            t0 = clock()
            ostate.setQ(vec(oq[k]))
            ostate.setU(vec(ou[k]))
            omodel.realizeVelocity(ostate)
            osolver.solve(ostate, vec(oud[k])).to_numpy()
            out.append(clock() - t0)

    def pinocchio_rnea(ks, out):
        for k in ks:
            q, v, a = pq[k], pv[k], pa[k]
            t0 = clock()
            pin.rnea(pmodel, pdata, q, v, a)
            out.append(clock() - t0)

    def pinocchio_rnea_fext(ks, out):
        for k in ks:
            q, v, a, f = pq[k], pv[k], pa[k], fext[k]
            t0 = clock()
            pin.rnea(pmodel, pdata, q, v, a, f)
            out.append(clock() - t0)

    runs = {"legfoot_frame": legfoot_frame, "legfoot_batch": legfoot_batch, "opensim_core": opensim_core,
            "opensim_numpy": opensim_numpy, "pinocchio_rnea": pinocchio_rnea,
            "pinocchio_rnea_fext": pinocchio_rnea_fext}
    names = list(runs)
    for name in names:  # warm-up
        runs[name](frames_of(0), [])
    samples_s: dict[str, list[float]] = {name: [] for name in names}
    per_round: dict[str, list[float]] = {name: [] for name in names}
    t_start = clock()
    for r in range(args.rounds):
        ks = frames_of(r * block)
        order = names[r % len(names):] + names[:r % len(names)]
        for name in order:
            got: list[float] = []
            runs[name](ks, got)
            samples_s[name] += got
            per_round[name].append(float(np.median(got)) if name != "legfoot_batch" else got[0] / block)
    wall_s = clock() - t_start

    us = {name: np.array(v) * 1e6 for name, v in samples_s.items()}
    result: dict[str, object] = {}
    for name in names:
        if name == "legfoot_batch":
            fps = block / (us[name] * 1e-6)
            result["legfoot_batch_frames_per_s"] = float(np.median(fps))
            result["legfoot_batch_us_per_frame"] = float(np.median(us[name]) / block)
            continue
        result[f"{name}_median_us"] = float(np.median(us[name]))
        result[f"{name}_p99_us"] = float(np.percentile(us[name], 99))
    result["ratio_legfoot_to_opensim_core"] = result["legfoot_frame_median_us"] / result["opensim_core_median_us"]
    result["ratio_legfoot_to_opensim_core_per_round_median"] = float(np.median(
        np.array(per_round["legfoot_frame"]) / np.array(per_round["opensim_core"])))
    result["ratio_legfoot_to_pinocchio_rnea_fext"] = (result["legfoot_frame_median_us"]
                                                      / result["pinocchio_rnea_fext_median_us"])
    result.update({f"agreement_{k}": v for k, v in agree.items()})
    result.update({
        "rounds": args.rounds, "block_frames": block, "per_frame_samples": int(us["legfoot_frame"].size),
        "loaded_frames_fraction": float(np.mean([ld is not None for ld in loads])),
        "timed_wall_s": wall_s, "legfoot_ros": str(Path(legfoot_ros.__file__).parent), "opensim": osim.GetVersion(), "pinocchio": pin.__version__,
        "python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(),
    })
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"peer benchmark, one inverse-dynamics frame (synthetic walk, 87 kg, 100 Hz; {args.rounds} interleaved "
          f"rounds x {block} frames each; OpenSim {result['opensim']}, Pinocchio {result['pinocchio']})")
    print(f"  {'measurement':64s} {'median us':>10s} {'p99 us':>10s}")
    rows = (("legfoot frame, solve(), forward-kinematics start, loads on", "legfoot_frame"),
            ("OpenSim core: InverseDynamicsSolver.solve(state, udot)", "opensim_core"),
            ("OpenSim from numpy: setQ/setU, realizeVelocity, solve, to_numpy", "opensim_numpy"),
            ("Pinocchio rnea(q, v, a)", "pinocchio_rnea"),
            ("Pinocchio rnea(q, v, a, fext)", "pinocchio_rnea_fext"))
    for label, key in rows:
        print(f"  {label:64s} {result[key + '_median_us']:10.1f} {result[key + '_p99_us']:10.1f}")
    print(f"  {'legfoot batch, inverse_dynamics_trial per block':64s} "
          f"{result['legfoot_batch_us_per_frame']:10.1f} {'':>10s}  = {result['legfoot_batch_frames_per_s']:.0f} frames/s")
    print(f"  ratio legfoot frame / OpenSim core: {result['ratio_legfoot_to_opensim_core']:.2f} "
          f"(per-round median {result['ratio_legfoot_to_opensim_core_per_round_median']:.2f}); "
          f"legfoot / Pinocchio rnea+fext: {result['ratio_legfoot_to_pinocchio_rnea_fext']:.1f}")
    print(f"  agreement with legfoot over the trial (max diff / peak): OpenSim torques "
          f"{agree['opensim_joint_torques']:.1e}, knee wrench {agree['opensim_knee_wrench']:.1e}; Pinocchio torques "
          f"{agree['pinocchio_joint_torques']:.1e}, knee wrench {agree['pinocchio_knee_wrench']:.1e}")
    print("  (OpenSim figures: gravity only, no ground reaction; legfoot and rnea+fext: ground reaction on "
          f"{100 * result['loaded_frames_fraction']:.0f} % of frames; legfoot_ros from {result['legfoot_ros']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
