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

from .errors import InvalidDriverError
from .model import N_ANGLE_DRIVERS, LegFootModel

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


def static_stance_drivers(model: LegFootModel, *, knee_height_m: float | None = None) -> DriverSample:
    """Drivers of the reference pose standing still (all joint angles zero, no motion)."""
    ref = model.reference_slots
    h = float(-min(ref["P1"][2], ref["P6"][2])) if knee_height_m is None else knee_height_m
    z = np.zeros(3)
    return DriverSample(np.zeros(7), np.zeros(7), np.zeros(7), ref["P9"] + np.array([0.0, 0.0, h]), z, z,
                        ref["v7"].copy(), ref["v8"].copy(), z, z)
