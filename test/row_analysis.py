"""The constraint rows' analyses one at a time, for the tests: position terms, velocity and
acceleration right-hand sides, Newton-Raphson with an LU of the Jacobian, the generalized external
force and the results from given multipliers.

The package solves a frame in one compiled call (``kernels.solve.frame``); these separate
analyses over the same row kernels (``kernels.rows``) are the tests' second formulation of it
(test_core_solve, test_dynamics_balance, test_model_structure).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from legfoot_ros.core.dynamics import _BODY_SLOTS, ExternalLoad
from legfoot_ros.core.errors import ConvergenceError, InvalidDriverError, InvalidForceError, SingularConfigurationError
from legfoot_ros.core.kernels import rows as row_kernels
from legfoot_ros.core.kinematics import (
    KNEE_ORTHONORMAL_TOLERANCE,
    MAX_ITERATIONS,
    POSITION_TOLERANCE,
    DriverSample,
    check_driver_sample,
)
from legfoot_ros.core.model import LOADABLE_BODIES, N_ANGLE_DRIVERS, N_COORDINATES, LegFootModel

Array = NDArray[np.float64]


def _factors(model: LegFootModel, d: DriverSample, out: "FrameFactors | None" = None,
             frame: int | None = None) -> "FrameFactors":
    """Row weights w, dw/dt, d²w/dt² for factor indices [1, sin theta_k, -cos theta_k] and the
    knee driver targets, computed once per frame. Refuses non-finite driver values and a knee
    frame that is not orthonormal (``InvalidDriverError``)."""
    if out is None:
        out = FrameFactors(np.empty((3, 1 + 2 * N_ANGLE_DRIVERS)), np.empty((3, 9)))
    deviation = row_kernels.frame_factors(d.angles, d.angular_velocity, d.angular_acceleration, d.knee_point,
                                          d.knee_velocity, d.knee_acceleration, d.knee_x, d.knee_y, d.knee_omega,
                                          d.knee_alpha, model._driver_args, out.weights, out.knee)
    if not deviation <= KNEE_ORTHONORMAL_TOLERANCE:  # also catches NaN
        where = "" if frame is None else f" at frame {frame}"
        check_driver_sample(d)  # names the non-finite field
        raise InvalidDriverError(f"knee_x/knee_y{where}: expected orthonormal leg axes, deviation "
                                 f"{deviation:.2e} > {KNEE_ORTHONORMAL_TOLERANCE:.0e}")
    return out


@dataclass
class FrameFactors:
    """Per-frame time functions of the driver rows: ``weights`` (3, 15) = w, dw/dt, d²w/dt²;
    ``knee`` (3, 9) = knee targets and their first and second derivatives."""

    weights: Array
    knee: Array


class Workspace:
    """Preallocated arrays of one frame's analyses (reused frame after frame)."""

    def __init__(self, model: LegFootModel) -> None:
        self.phi = np.empty(model.n_equations)
        self.jac = np.empty((model.n_equations, N_COORDINATES))
        self.nu = np.empty(model.n_equations)
        self.gamma = np.empty(model.n_equations)
        self.factors = FrameFactors(np.empty((3, 1 + 2 * N_ANGLE_DRIVERS)), np.empty((3, 9)))


def position_terms(model: LegFootModel, q: Array, d: DriverSample,
                   factors: FrameFactors | None = None, work: Workspace | None = None) -> tuple[Array, Array]:
    """Phi (67) and Phi_q (67, 63) at q and the drivers' time (into ``work`` when given)."""
    fac = factors or _factors(model, d)
    if work is None:
        phi = np.empty(model.n_equations)
        jac = np.empty((model.n_equations, N_COORDINATES))
    else:
        phi, jac = work.phi, work.jac
    row_kernels.position(q, fac.weights[0], fac.knee[0], model._constraint_args, phi, jac)
    return phi, jac


def velocity_rhs(model: LegFootModel, q: Array, d: DriverSample,
                 factors: FrameFactors | None = None, work: Workspace | None = None) -> Array:
    """nu = -dPhi/dt (67), eq. 4.7."""
    fac = factors or _factors(model, d)
    out = np.empty(model.n_equations) if work is None else work.nu
    row_kernels.velocity(q, fac.weights[1], fac.knee[1], model._constraint_args, out)
    return out


def acceleration_rhs(model: LegFootModel, q: Array, qd: Array, d: DriverSample,
                     factors: FrameFactors | None = None, work: Workspace | None = None) -> Array:
    """gamma = -(Phi_tt + 2 Phi_qt qd + (Phi_q qd)_q qd) (67), eq. 4.9."""
    fac = factors or _factors(model, d)
    out = np.empty(model.n_equations) if work is None else work.gamma
    row_kernels.acceleration(q, qd, fac.weights, fac.knee[2], model._constraint_args, out)
    return out


@dataclass
class PositionSolution:
    """Result of the position analysis of one frame."""

    q: Array
    iterations: int
    residual: float
    """max |Phi| over all 67 rows at the solution."""


class LinearizedSystem:
    """The constraint Jacobian at a solved configuration, factorized once and reused for the
    velocity, acceleration and multiplier solves of that frame.

    LU of the 63 independent rows (the 4 redundant rows get zero multipliers).
    """

    def __init__(self, model: LegFootModel, jac: Array) -> None:
        self.model = model
        n = model.n_independent
        from scipy.linalg import lapack  # here, not at import: scipy.linalg costs 0.2 s of a process run

        # factor J^T: the transpose of the C-ordered rows is Fortran-ordered, so LAPACK
        # works in place without a copy; J x = b is then the transposed solve.
        self.lu, self.piv, info = lapack.dgetrf(jac[:n].T, overwrite_a=1)
        if info > 0:
            raise SingularConfigurationError(f"constraint Jacobian is singular (pivot {info})")

    def solve(self, rhs: Array) -> Array:
        """x with Phi_q x = rhs (rhs over all 67 rows)."""
        from scipy.linalg import lapack

        x, _ = lapack.dgetrs(self.lu, self.piv, rhs[: self.model.n_independent], trans=1)
        return x

    def solve_transposed(self, rhs: Array) -> Array:
        """lambda (67) with Phi_q^T lambda = rhs (63)."""
        from scipy.linalg import lapack

        lam = np.zeros(self.model.n_equations)
        lam[: self.model.n_independent], _ = lapack.dgetrs(self.lu, self.piv, rhs, trans=0)
        return lam


def solve_position(model: LegFootModel, q_guess: Array, d: DriverSample, *,
                   tolerance: float = POSITION_TOLERANCE, max_iterations: int = MAX_ITERATIONS,
                   frame: int | None = None,
                   factors: FrameFactors | None = None, work: Workspace | None = None
                   ) -> tuple[PositionSolution, LinearizedSystem]:
    """Newton-Raphson on Phi(q, t) = 0 (eq. 4.5) from ``q_guess``.

    Returns the solution and the factorization of the Jacobian at it (which overwrites that
    Jacobian: call ``position_terms`` again to inspect it). Raises ``ConvergenceError``
    when max |Phi| stays above ``tolerance`` after ``max_iterations`` steps.
    """
    factors = factors or _factors(model, d)
    q = np.array(q_guess, dtype=float)
    residual = np.inf
    for it in range(max_iterations + 1):
        phi, jac = position_terms(model, q, d, factors, work)
        residual = float(np.max(np.abs(phi)))
        system = LinearizedSystem(model, jac)
        if residual <= tolerance:
            return PositionSolution(q, it, residual), system
        if not np.isfinite(residual) or it == max_iterations:
            break
        q -= system.solve(phi)
    raise ConvergenceError(frame, max_iterations, residual, tolerance)


def factors_for(model: LegFootModel, d: DriverSample, out: FrameFactors | None = None,
                frame: int | None = None) -> FrameFactors:
    """Row weights of a driver sample, computed once and shared by the analyses of a frame."""
    return _factors(model, d, out, frame)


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
