"""Inverse dynamics by Lagrange multipliers (thesis eqs. 4.23, 4.45, 4.46).

    Phi_q^T lambda = g - M qdd

M is the constant mass matrix of the basic rigid bodies (eq. 4.45), g the generalized gravity
and external forces. In M qdd + Phi_q^T lambda = g the constraint forces are -Phi_q^T lambda:

* joint moments: a driver row equals c·sin(theta - phi), so its constraint force is the torque
  tau = c·lambda about the joint axis, exerted by the proximal body on the distal body in the
  +phi sense. Reported moments follow Winter: moment = -anatomical_sign · tau (conventions);
* reaction forces: rows P_distal - P_proximal = 0 give the force -lambda on the distal body;
  the massless talus link transmits the same force from the leg to the rear-foot;
* knee: the point driver gives the force of the thigh on the leg at P9, the vector drivers a
  couple v7 × (-lambda_x) + v8 × (-lambda_y).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .conventions import DOF_NAMES, REACTION_JOINTS
from .errors import ConvergenceError, InvalidDriverError, InvalidForceError, SingularConfigurationError
from scipy.linalg import lapack

from .kinematics import (
    DriverSample,
    FrameFactors,
    Workspace,
    check_driver_sample,
    LinearizedSystem,
    acceleration_rhs,
    factors_for,
    position_terms,
    solve_position,
    velocity_rhs,
    POSITION_TOLERANCE,
)
from .kernels import rows as row_kernels
from .model import BODY_STRUCTURE, LOADABLE_BODIES, N_COORDINATES, LegFootModel, _S

Array = NDArray[np.float64]

_BODY_SLOTS = {name: np.array([_S[s] for s in slots], dtype=np.intp) for name, slots in BODY_STRUCTURE.items()}


@dataclass
class ExternalLoad:
    """A ground reaction force on the foot: force (N, lab) applied at the centre of pressure
    (m, lab) plus a free moment (N·m, lab; usually about the vertical), carried by ``body``
    ("toes", "midfoot" or "rearfoot")."""

    body: str
    force: Array
    point: Array
    free_moment: Array


def external_generalized_force(model: LegFootModel, q: Array, load: ExternalLoad) -> Array:
    """Generalized force (63) of a force at a point of a body plus a free moment.

    The point's body coordinates c solve X c = p - r_i with X = [r_j - r_i, u, v]; the force
    maps by C(c)^T (eq. 4.35). A moment T maps to 1/2 [T]x X^-T on the columns of X (its
    virtual power is T·omega with [omega]x = dX/dt X^-1)."""
    try:
        body = LOADABLE_BODIES[load.body]
    except KeyError:
        raise InvalidForceError(f"body: expected one of {sorted(LOADABLE_BODIES)}, got {load.body!r}") from None
    f = np.asarray(load.force, dtype=float)
    p = np.asarray(load.point, dtype=float)
    t = np.asarray(load.free_moment, dtype=float)
    for name, v in (("force", f), ("point", p), ("free_moment", t)):
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise InvalidForceError(f"{name}: expected 3 finite values, got {v!r}")
    out = np.zeros(N_COORDINATES)
    row_kernels.external_force(q, _BODY_SLOTS[body], f, p, t, out)
    return out


@dataclass
class FrameResult:
    """Everything one frame of inverse dynamics gives. SI units, lab frame unless stated."""

    q: Array
    qd: Array
    qdd: Array
    multipliers: Array
    joint_angles: Array
    """(7) rad, anatomical conventions, in ``DOF_NAMES`` order."""
    joint_torques: Array
    """(7) N·m, torque of the proximal on the distal body about the joint axis (+phi sense)."""
    joint_moments: Array
    """(7) N·m, Winter's convention (plantarflexion, eversion, adduction, lateral->medial +)."""
    reaction_forces: Array
    """(4, 3) N, force of the proximal on the distal body at mtp, midtarsal, talocalcaneal,
    talocrural (``REACTION_JOINTS`` order), lab frame."""
    reaction_forces_local: Array
    """(4, 3) N, the same in the proximal body's frame (``REACTION_PROXIMAL_FRAME``)."""
    knee_force: Array
    """(3) N, force of the thigh on the leg at P9."""
    knee_moment: Array
    """(3) N·m, couple of the thigh on the leg."""
    residual: float
    """max |Phi| at the solved position."""
    iterations: int

    def as_dict(self) -> dict[str, float]:
        """Flat named values (for tables and messages)."""
        out: dict[str, float] = {}
        for k, name in enumerate(DOF_NAMES):
            out[f"{name}_angle_rad"] = float(self.joint_angles[k])
            out[f"{name}_moment_nm"] = float(self.joint_moments[k])
        for j, name in enumerate(REACTION_JOINTS):
            for a, axis in enumerate("xyz"):
                out[f"{name}_force_{axis}_n"] = float(self.reaction_forces[j, a])
        return out


def joint_torques_and_moments(model: LegFootModel, lam: Array) -> tuple[Array, Array]:
    """Torques about the joint axes (c · lambda of the angle drivers, proximal on distal, +phi
    sense) and Winter's moments (-anatomical_sign · torque), N·m; any leading batch shape."""
    torques = model.driver_scale * lam[..., model.rows_angle_drivers]
    return torques, -model.anatomical_sign * torques


def frame_results(model: LegFootModel, q: Array, lam: Array) -> tuple[Array, ...]:
    """Joint torques/moments, reaction forces (lab and proximal frames) and the knee wrench of one
    frame from its Lagrange multipliers (compiled ``kernels.rows.reactions``)."""
    torques, moments = joint_torques_and_moments(model, lam)
    forces = np.empty((4, 3))
    local = np.empty((4, 3))
    kf = np.empty(3)
    km = np.empty(3)
    row_kernels.reactions(q, lam, model._reaction_args, forces, local, kf, km)
    return torques, moments, forces, local, kf, km


class InverseDynamicsSolver:
    """Per-frame inverse dynamics of one model (streaming path).

    Holds the previous frame's solution to warm-start the next position analysis: the guess is
    q + qd·dt + qdd·dt²/2 of the previous frame (``dt`` = time since it), or the closed-form
    forward kinematics of the drivers when there is no previous frame (or with
    ``warm_start="forward_kinematics"``, used by the batch path).
    """

    def __init__(self, model: LegFootModel, *, redundancy: str = "reduced",
                 tolerance: float = POSITION_TOLERANCE, warm_start: str = "previous") -> None:
        if warm_start not in ("previous", "forward_kinematics"):
            raise ValueError(f"warm_start: expected 'previous' or 'forward_kinematics', got {warm_start!r}")
        self.warm_start = warm_start
        self.model = model
        self.redundancy = redundancy
        self.tolerance = tolerance
        self._q: Array | None = None
        self._qd = np.zeros(N_COORDINATES)
        self._qdd = np.zeros(N_COORDINATES)
        self._time: float | None = None
        self._work = Workspace(model)
        self.frames_solved = 0
        self.restarts = 0
        """Frames whose warm-started Newton-Raphson failed and was restarted from forward kinematics."""

    def reset(self) -> None:
        """Forget the previous frame (after a gap)."""
        self._q = None
        self._time = None

    def solve(self, drivers: DriverSample, load: ExternalLoad | None = None, *,
              time_s: float | None = None, frame: int | None = None) -> FrameResult:
        m = self.model
        if self._q is None or time_s is None or self._time is None or self.warm_start == "forward_kinematics":
            guess = m.forward_kinematics(drivers.angles, drivers.knee_point, drivers.knee_x, drivers.knee_y)
        else:
            dt = time_s - self._time
            guess = self._q + dt * self._qd + (0.5 * dt * dt) * self._qdd
        w = self._work
        factors = factors_for(m, drivers, w.factors, frame)
        try:
            pos, system = solve_position(m, guess, drivers, tolerance=self.tolerance, redundancy=self.redundancy,
                                         frame=frame, factors=factors, work=w)
        except ConvergenceError:
            if self.warm_start == "forward_kinematics" or self._q is None:
                raise
            # the extrapolated guess was too far (e.g. after a pause): start again from the
            # closed-form forward kinematics, then fail loudly if that does not converge either
            guess = m.forward_kinematics(drivers.angles, drivers.knee_point, drivers.knee_x, drivers.knee_y)
            pos, system = solve_position(m, guess, drivers, tolerance=self.tolerance, redundancy=self.redundancy,
                                         frame=frame, factors=factors, work=w)
            self.restarts += 1
        q = pos.q
        qd = system.solve(velocity_rhs(m, q, drivers, factors, w))
        qdd = system.solve(acceleration_rhs(m, q, qd, drivers, factors, w))
        rhs = m.gravity_force - m.mass_matrix @ qdd
        if load is not None:
            rhs = rhs + external_generalized_force(m, q, load)
        lam = system.solve_transposed(rhs)
        torques, moments, forces, local, kf, km = frame_results(m, q, lam)
        self._q, self._qd, self._qdd, self._time = q, qd, qdd, time_s
        self.frames_solved += 1
        return FrameResult(q, qd, qdd, lam, m.joint_angles(q), torques, moments, forces, local, kf, km,
                           pos.residual, pos.iterations)


@dataclass
class TrialResult:
    """Inverse dynamics of a whole trial: the ``FrameResult`` fields stacked over frames."""

    time_s: Array
    q: Array
    qd: Array
    qdd: Array
    joint_angles: Array
    joint_torques: Array
    joint_moments: Array
    reaction_forces: Array
    reaction_forces_local: Array
    knee_force: Array
    knee_moment: Array
    residual: Array
    iterations: Array


def inverse_dynamics_trial(model: LegFootModel, time_s: Array, drivers: DriverSample,
                           loads: list[ExternalLoad | None] | None = None, *,
                           tolerance: float = POSITION_TOLERANCE, chunk: int = 32,
                           redundancy: str = "reduced") -> TrialResult:
    """Whole-trial inverse dynamics (batch path): driver arrays over N frames (leading axis of
    every ``DriverSample`` field) and one optional load per frame.

    The same equations and kernels as the streaming path, run frame-parallel: each frame starts
    from the closed-form forward kinematics of its drivers (frames are independent, a failed
    frame names itself), frames still above ``tolerance`` get Newton-Raphson steps, and each
    frame's Jacobian is LU-factorized once for its velocity, acceleration and multiplier
    solves. Work arrays are per ``chunk`` of frames (32: the Jacobians stay in cache between
    the kernels and LAPACK, measured 1.3x faster than 1024), so memory scales with the trial."""
    if redundancy != "reduced":
        return _trial_frame_by_frame(model, time_s, drivers, loads, tolerance, redundancy)
    m = model
    time_s = np.asarray(time_s, dtype=float)
    n = time_s.shape[0]
    fields = {f: np.ascontiguousarray(getattr(drivers, f), dtype=float) for f in DriverSample.__dataclass_fields__}
    for name, arr in fields.items():
        if arr.shape[0] != n:
            raise InvalidDriverError(f"drivers.{name}: expected {n} frames, got {arr.shape[0]}")
    check_driver_sample(drivers)
    body_index = np.full(n, -1, dtype=np.intp)
    force, point, moment = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    if loads is not None:
        if len(loads) != n:
            raise InvalidForceError(f"loads: expected one entry per frame ({n}), got {len(loads)}")
        order = list(BODY_STRUCTURE)
        for k, load in enumerate(loads):
            if load is None:
                continue
            if load.body not in LOADABLE_BODIES:
                raise InvalidForceError(f"loads[{k}].body: expected one of {sorted(LOADABLE_BODIES)}, got {load.body!r}")
            body_index[k] = order.index(LOADABLE_BODIES[load.body])
            force[k], point[k], moment[k] = load.force, load.point, load.free_moment
        bad = ~np.all(np.isfinite(np.hstack([force, point, moment])), axis=1)
        if np.any(bad):
            raise InvalidForceError(f"loads: non-finite force, point or moment at frame(s) {np.flatnonzero(bad)[:10].tolist()}")
    body_slots = np.array([_BODY_SLOTS[b] for b in BODY_STRUCTURE], dtype=np.intp)
    st = m._constraint_args
    nc, ne, ni = N_COORDINATES, m.n_equations, m.n_independent
    out = TrialResult(time_s, np.empty((n, nc)), np.empty((n, nc)), np.empty((n, nc)), np.empty((n, 7)),
                      np.empty((n, 7)), np.empty((n, 7)), np.empty((n, 4, 3)), np.empty((n, 4, 3)),
                      np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.zeros(n, dtype=int))
    for a in range(0, n, chunk):
        b = min(n, a + chunk)
        c = b - a
        d = {k: v[a:b] for k, v in fields.items()}
        f = np.empty((c, 3, 15))
        knee = np.empty((c, 3, 9))
        row_kernels.factors_batch(d["angles"], d["angular_velocity"], d["angular_acceleration"], d["knee_point"],
                                  d["knee_velocity"], d["knee_acceleration"], d["knee_x"], d["knee_y"],
                                  d["knee_omega"], d["knee_alpha"], m._driver_args, f, knee)
        q = out.q[a:b]
        row_kernels.forward_kinematics_batch(d["angles"] * m.anatomical_sign, d["knee_point"], d["knee_x"],
                                             d["knee_y"], m._tree_args, q)
        phi = np.empty((c, ne))
        jac = np.empty((c, ne, nc))
        row_kernels.position_batch(q, f, knee, st, phi, jac)
        res = np.max(np.abs(phi), axis=1)
        for k in np.flatnonzero(res > tolerance):  # closed form not exact enough: Newton-Raphson
            dk = DriverSample(**{name: v[k] for name, v in d.items()})
            fac = FrameFactors(f[k], knee[k])
            pos, _ = solve_position(m, q[k], dk, tolerance=tolerance, frame=a + int(k), factors=fac)
            q[k] = pos.q
            out.iterations[a + k] = pos.iterations
            phi[k], jac[k] = position_terms(m, q[k], dk, fac)
            res[k] = pos.residual
        out.residual[a:b] = res
        nu = np.empty((c, ne))
        row_kernels.velocity_batch(q, f, knee, st, nu)
        qd, qdd = out.qd[a:b], out.qdd[a:b]
        piv = np.empty((c, ni), dtype=np.int32)
        getrf, getrs = lapack.dgetrf, lapack.dgetrs
        for k in range(c):
            lu, piv[k], info = getrf(jac[k, :ni].T, overwrite_a=1)
            if info > 0:
                raise SingularConfigurationError(f"constraint Jacobian is singular at frame {a + k}")
            qd[k] = getrs(lu, piv[k], nu[k, :ni], trans=1)[0]
        gamma = np.empty((c, ne))
        row_kernels.acceleration_batch(q, qd, f, knee, st, gamma)
        for k in range(c):
            qdd[k] = getrs(jac[k, :ni].T, piv[k], gamma[k, :ni], trans=1)[0]
        rhs = m.gravity_force - qdd @ m.mass_matrix.T
        row_kernels.external_force_batch(q, body_slots, body_index[a:b], force[a:b], point[a:b], moment[a:b], rhs)
        lam = np.zeros((c, ne))
        for k in range(c):
            lam[k, :ni] = getrs(jac[k, :ni].T, piv[k], rhs[k], trans=0)[0]
        out.joint_torques[a:b], out.joint_moments[a:b] = joint_torques_and_moments(m, lam)
        row_kernels.reactions_batch(q, lam, m._reaction_args, out.reaction_forces[a:b],
                                    out.reaction_forces_local[a:b], out.knee_force[a:b], out.knee_moment[a:b])
        out.joint_angles[a:b] = m.joint_angles(q)
    return out


def _trial_frame_by_frame(model: LegFootModel, time_s: Array, drivers: DriverSample,
                          loads: list[ExternalLoad | None] | None, tolerance: float, redundancy: str) -> TrialResult:
    """The per-frame solver over a trial (used for ``redundancy="minimum_norm"``)."""
    time_s = np.asarray(time_s, dtype=float)
    n = time_s.shape[0]
    if loads is not None and len(loads) != n:
        raise InvalidForceError(f"loads: expected one entry per frame ({n}), got {len(loads)}")
    solver = InverseDynamicsSolver(model, redundancy=redundancy, tolerance=tolerance, warm_start="forward_kinematics")
    frames = [solver.solve(drivers.at(k), None if loads is None else loads[k], time_s=float(time_s[k]), frame=k)
              for k in range(n)]

    def stack(name: str) -> Array:
        return np.array([getattr(r, name) for r in frames])

    return TrialResult(time_s, stack("q"), stack("qd"), stack("qdd"), stack("joint_angles"), stack("joint_torques"),
                       stack("joint_moments"), stack("reaction_forces"), stack("reaction_forces_local"),
                       stack("knee_force"), stack("knee_moment"), stack("residual"), stack("iterations"))
