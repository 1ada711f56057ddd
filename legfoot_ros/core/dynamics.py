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
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ConvergenceError, InvalidDriverError, InvalidForceError, SingularConfigurationError
from .kinematics import (
    KNEE_ORTHONORMAL_TOLERANCE,
    MAX_ITERATIONS,
    POSITION_TOLERANCE,
    DriverSample,
    check_driver_sample,
    static_stance_drivers,
)
from .kernels import solve as solve_kernels
from .model import BODY_STRUCTURE, LOADABLE_BODIES, N_ANGLE_DRIVERS, N_COORDINATES, LegFootModel, _S

Array = NDArray[np.float64]

_BODY_SLOTS = {name: np.array([_S[s] for s in slots], dtype=np.intp) for name, slots in BODY_STRUCTURE.items()}
_NO_LOAD = np.empty(0, dtype=np.intp)
_FORWARD_KINEMATICS = np.empty(0)
"""An empty guess: ``kernels.solve.frame`` starts from the closed-form forward kinematics."""
_ZERO3 = np.zeros(3)


@dataclass
class ExternalLoad:
    """A ground reaction force on the foot: force (N, lab) applied at the centre of pressure
    (m, lab) plus a free moment (N·m, lab; usually about the vertical), carried by ``body``
    ("toes", "midfoot" or "rearfoot")."""

    body: str
    force: Array
    point: Array
    free_moment: Array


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


def _raise_for(status: int, d: DriverSample, frame: int | None, iterations: int, residual: float,
               deviation: float, tolerance: float) -> None:
    """The error of a ``kernels.solve`` status (``d``: that frame's drivers)."""
    where = "" if frame is None else f" at frame {frame}"
    if status == solve_kernels.KNEE_NOT_ORTHONORMAL:
        if not np.isfinite(deviation):
            check_driver_sample(d)  # names the non-finite field
        raise InvalidDriverError(f"knee_x/knee_y{where}: expected orthonormal leg axes, deviation "
                                 f"{deviation:.2e} > {KNEE_ORTHONORMAL_TOLERANCE:.0e}")
    if status == solve_kernels.NOT_CONVERGED:
        raise ConvergenceError(frame, iterations, residual, tolerance)
    if status == solve_kernels.SINGULAR:
        raise SingularConfigurationError(f"constraint Jacobian is singular{where}")
    if status == solve_kernels.LOAD_NOT_FINITE:
        raise InvalidForceError(f"load{where}: expected finite force, point and free moment")


def _load_slots(load: ExternalLoad | None) -> NDArray[np.intp]:
    if load is None:
        return _NO_LOAD
    try:
        return _BODY_SLOTS[LOADABLE_BODIES[load.body]]
    except KeyError:
        raise InvalidForceError(f"body: expected one of {sorted(LOADABLE_BODIES)}, got {load.body!r}") from None


STATIC_LU_UPDATES = 4 * N_COORDINATES ** 2
"""Capacity of the static LU's update list (``kernels.solve.lu_analyse``): the model's Jacobian
needs about 1,600 in the row orders seen on gait trials (a row order that needs more is not
kept: its frames are factored by partial pivoting)."""


def _frame_work(model: LegFootModel) -> tuple[Any, ...]:
    """Preallocated work arrays of ``kernels.solve.frame``, with the static LU's, analysed in the
    row order of partial pivoting on the model's reference pose standing (one frame solved here:
    the same order for every frame of every stream of the model, so that a frame's result never
    depends on the frames solved before it)."""
    ne, n = model.n_equations, model.n_independent
    n_pattern = model.solve_args[-1][1].shape[0]
    static = (np.zeros(3, dtype=np.intp), np.empty(n, dtype=np.intp), np.empty(n + 1, dtype=np.intp),
              np.empty(n * n, dtype=np.intp), np.empty(n * n), np.empty(n, dtype=np.intp),
              np.empty(n_pattern, dtype=np.intp), np.empty(n + 1, dtype=np.intp), np.empty(n * n, dtype=np.intp),
              np.empty(STATIC_LU_UPDATES, dtype=np.intp))
    work = (np.empty((3, 1 + 2 * N_ANGLE_DRIVERS)), np.empty((3, 9)), np.empty(ne), np.empty((ne, N_COORDINATES)),
            np.empty((n, n)), np.empty(n, dtype=np.intp), np.empty(ne), np.empty(n + 1, dtype=np.intp),
            np.empty(n * n, dtype=np.intp), np.empty(n * n), static)
    solve_kernels.frame(*_driver_arrays(static_stance_drivers(model)), _FORWARD_KINEMATICS, model.solve_args, _NO_LOAD,
                        _ZERO3, _ZERO3, _ZERO3, POSITION_TOLERANCE, MAX_ITERATIONS, KNEE_ORTHONORMAL_TOLERANCE, work,
                        _frame_out(model))
    return work


def _driver_arrays(d: DriverSample) -> tuple[Array, ...]:
    """The drivers' 10 arrays as ``kernels.solve.frame`` takes them: contiguous float64 whatever
    the caller's views (the kernel's one compiled signature)."""
    c = np.ascontiguousarray
    return (c(d.angles, dtype=float), c(d.angular_velocity, dtype=float), c(d.angular_acceleration, dtype=float),
            c(d.knee_point, dtype=float), c(d.knee_velocity, dtype=float), c(d.knee_acceleration, dtype=float),
            c(d.knee_x, dtype=float), c(d.knee_y, dtype=float), c(d.knee_omega, dtype=float),
            c(d.knee_alpha, dtype=float))


def _frame_out(model: LegFootModel) -> tuple[Array, ...]:
    """New output arrays of one frame of ``kernels.solve.frame`` (q, qd, qdd, lam, forces, local,
    knee force, knee moment, joint angles, torques, moments)."""
    n = N_COORDINATES
    return (np.empty(n), np.empty(n), np.empty(n), np.empty(model.n_equations), np.empty((4, 3)), np.empty((4, 3)),
            np.empty(3), np.empty(3), np.empty(7), np.empty(7), np.empty(7))


class InverseDynamicsSolver:
    """Per-frame inverse dynamics of one model (streaming path).

    A frame is solved in one compiled call (``kernels.solve.frame``). The first guess of the
    position analysis is the closed-form forward kinematics of the drivers
    (``warm_start="forward_kinematics"``, exact up to rounding, so no Newton step is needed) or
    the previous frame's solution extrapolated, q + qd·dt + qdd·dt²/2 (``"previous"``, the
    default), which falls back to forward kinematics when it does not converge.
    """

    def __init__(self, model: LegFootModel, *, tolerance: float = POSITION_TOLERANCE,
                 warm_start: str = "previous") -> None:
        if warm_start not in ("previous", "forward_kinematics"):
            raise ValueError(f"warm_start: expected 'previous' or 'forward_kinematics', got {warm_start!r}")
        self.warm_start = warm_start
        self.model = model
        self.tolerance = tolerance
        self._q: Array | None = None
        self._qd = np.zeros(N_COORDINATES)
        self._qdd = np.zeros(N_COORDINATES)
        self._guess = np.empty(N_COORDINATES)
        self._time: float | None = None
        self._frame_work = _frame_work(model)
        self.frames_solved = 0
        self.restarts = 0
        """Frames whose warm-started Newton-Raphson failed and was restarted from forward kinematics."""

    def reset(self) -> None:
        """Forget the previous frame (after a gap)."""
        self._q = None
        self._time = None

    def _guess_for(self, time_s: float | None) -> Array:
        """The extrapolated previous solution, or an empty array (forward kinematics)."""
        if self._q is None or time_s is None or self._time is None or self.warm_start == "forward_kinematics":
            return _FORWARD_KINEMATICS
        dt = time_s - self._time
        np.multiply(self._qdd, 0.5 * dt * dt, out=self._guess)
        self._guess += self._q
        self._guess += dt * self._qd
        return self._guess

    def solve(self, drivers: DriverSample, load: ExternalLoad | None = None, *,
              time_s: float | None = None, frame: int | None = None) -> FrameResult:
        d, m = drivers, self.model
        slots = _load_slots(load)
        force, point, moment = (_ZERO3, _ZERO3, _ZERO3) if load is None else (
            np.asarray(load.force, dtype=float), np.asarray(load.point, dtype=float),
            np.asarray(load.free_moment, dtype=float))
        if force.shape != (3,) or point.shape != (3,) or moment.shape != (3,):
            raise InvalidForceError(f"load: expected force, point and free_moment of 3 values each, got shapes "
                                    f"{force.shape}, {point.shape}, {moment.shape}")
        out = _frame_out(m)
        guess = self._guess_for(time_s)
        args = _driver_arrays(d)
        status, iterations, residual, deviation = solve_kernels.frame(
            *args, guess, m.solve_args, slots, force, point, moment, self.tolerance, MAX_ITERATIONS,
            KNEE_ORTHONORMAL_TOLERANCE, self._frame_work, out)
        if status == solve_kernels.NOT_CONVERGED and guess.size:
            # the extrapolated guess was too far (e.g. after a pause): start again from the
            # closed-form forward kinematics, then fail loudly if that does not converge either
            status, iterations, residual, deviation = solve_kernels.frame(
                *args, _FORWARD_KINEMATICS, m.solve_args, slots, force, point, moment, self.tolerance,
                MAX_ITERATIONS, KNEE_ORTHONORMAL_TOLERANCE, self._frame_work, out)
            self.restarts += 1
        if status != solve_kernels.OK:
            _raise_for(status, d, frame, iterations, residual, deviation, self.tolerance)
        q, qd, qdd, lam, forces, local, kf, km, angles, torques, moments = out
        self._q, self._qd, self._qdd, self._time = q, qd, qdd, time_s
        self.frames_solved += 1
        return FrameResult(q, qd, qdd, lam, angles, torques, moments, forces, local, kf, km, residual, iterations)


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
                           tolerance: float = POSITION_TOLERANCE) -> TrialResult:
    """Whole-trial inverse dynamics (batch path): driver arrays over N frames (leading axis of
    every ``DriverSample`` field) and one optional load per frame.

    The per-frame kernel of the streaming path (``kernels.solve.frame``) in one compiled loop
    over the frames (``kernels.solve.frames``): each frame starts from the closed-form forward
    kinematics of its drivers, so frames are independent and a failed frame names itself.
    Memory scales with the trial (the outputs; the work arrays are one frame's)."""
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
    nc = N_COORDINATES
    out = TrialResult(time_s, np.empty((n, nc)), np.empty((n, nc)), np.empty((n, nc)), np.empty((n, 7)),
                      np.empty((n, 7)), np.empty((n, 7)), np.empty((n, 4, 3)), np.empty((n, 4, 3)),
                      np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.zeros(n, dtype=np.int64))
    lam = np.empty((n, m.n_equations))
    status, deviation = np.zeros(n, dtype=np.int64), np.zeros(n)
    solved = solve_kernels.frames(
        *fields.values(), m.solve_args, body_slots, body_index, force, point, moment, tolerance, MAX_ITERATIONS,
        KNEE_ORTHONORMAL_TOLERANCE, _frame_work(m),
        (out.q, out.qd, out.qdd, lam, out.reaction_forces, out.reaction_forces_local, out.knee_force,
         out.knee_moment, out.joint_angles, out.joint_torques, out.joint_moments),
        status, out.iterations, out.residual, deviation)
    if solved < n:
        k = solved
        _raise_for(int(status[k]), drivers.at(k), k, int(out.iterations[k]), float(out.residual[k]),
                   float(deviation[k]), tolerance)
    return out
