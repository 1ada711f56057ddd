"""Kinematic analysis in natural coordinates (thesis section 4.2, eqs. 4.3-4.10).

Constraint residual Phi(q, t), Jacobian Phi_q, velocity right-hand side nu (eq. 4.7) and
acceleration right-hand side gamma (eq. 4.9) of every row of a ``LegFootModel``. The row
evaluations are compiled loops (``kernels.rows``, numba): the profile of a vectorized numpy version
spent 90 % of a frame in the overhead of ~60 small array operations per evaluation.

A row is sum_k w_k(t) * term_k(q) + (L q)_row - b_row(t) + const_row, where each term is a dot
product x·y or a triple product x·(y×z) of linear vector expressions (point differences or unit
vectors) and w_k(t) is 1 (structural rows) or sin/cos of a driver angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import ConvergenceError, InvalidDriverError, SingularConfigurationError
from .kernels import rows as row_kernels
from .model import N_ANGLE_DRIVERS, N_COORDINATES, LegFootModel

Array = NDArray[np.float64]

POSITION_TOLERANCE = 1e-11
"""Newton-Raphson stops when max |Phi| <= this (rows in m² or dimensionless)."""
MAX_ITERATIONS = 25
KNEE_ORTHONORMAL_TOLERANCE = 1e-6
"""Largest |x·x - 1|, |y·y - 1|, |x·y| accepted for the knee driver axes."""


@dataclass
class DriverSample:
    """Driver values at one instant or over frames (leading axes), SI units.

    ``angles`` are the anatomical joint angles (..., 7, rad, conventions table) with their first
    and second time derivatives; the knee pose is the point P9 (m) and the orthonormal leg axes
    x = v7, y = v8 (lab frame) with the knee frame's angular velocity and acceleration (rad/s,
    rad/s², lab frame).
    """

    angles: Array
    angular_velocity: Array
    angular_acceleration: Array
    knee_point: Array
    knee_velocity: Array
    knee_acceleration: Array
    knee_x: Array
    knee_y: Array
    knee_omega: Array
    knee_alpha: Array

    def at(self, frame: int) -> "DriverSample":
        """The sample of one frame of a whole-trial sample (views, no copies)."""
        return DriverSample(*(getattr(self, f)[frame] for f in self.__dataclass_fields__))



def check_driver_sample(d: DriverSample, *, orthonormal_tolerance: float = 1e-6) -> None:  # noqa: D401
    """Refuse non-finite driver values or a knee frame that is not orthonormal."""
    for name in ("angles", "angular_velocity", "angular_acceleration"):
        v = np.asarray(getattr(d, name))
        if v.shape[-1] != N_ANGLE_DRIVERS:
            raise InvalidDriverError(f"{name}: expected {N_ANGLE_DRIVERS} values per frame, got shape {v.shape}")
    for name in ("angles", "angular_velocity", "angular_acceleration", "knee_point", "knee_velocity",
                 "knee_acceleration", "knee_x", "knee_y", "knee_omega", "knee_alpha"):
        v = np.asarray(getattr(d, name))
        if not np.all(np.isfinite(v)):
            bad = np.argwhere(~np.isfinite(v.reshape(-1, v.shape[-1])).all(axis=-1)).ravel()
            raise InvalidDriverError(f"{name}: non-finite values at frame(s) {bad[:10].tolist()}")
    x, y = np.asarray(d.knee_x), np.asarray(d.knee_y)
    err = np.max(np.abs(np.stack([np.einsum("...i,...i", x, x) - 1, np.einsum("...i,...i", y, y) - 1,
                                  np.einsum("...i,...i", x, y)])))
    if err > orthonormal_tolerance:
        raise InvalidDriverError(f"knee_x/knee_y: expected orthonormal leg axes, deviation {err:.2e} "
                                 f"> {orthonormal_tolerance:.0e}")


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
