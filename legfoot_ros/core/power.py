"""Joint power and work (the power of the net joint moments).

A joint's driver row is a torque ``tau`` of the proximal on the distal body about the joint
axis, in the +phi sense of the model's joint coordinate phi (``dynamics``); the reaction
``-tau`` acts on the proximal body. The power the joint's net moment delivers to the segments
is therefore ``tau * (omega_distal - omega_proximal) . axis = tau * dphi/dt``: positive when
the muscles and ligaments crossing the joint generate energy (concentric), negative when they
absorb it. With the anatomical angle ``theta = anatomical_sign * (phi - phi0)`` and Winter's
moment ``M = -anatomical_sign * tau`` (``conventions``), the same power is ``-M * dtheta/dt``:
generation when the moment acts in the sense opposite to the positive angle while the joint
moves that way (a plantarflexion moment while the ankle plantarflexes, at push-off).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .errors import LegfootError

Array = NDArray[np.float64]


class PowerInputError(LegfootError, ValueError):
    """Inputs of a power or work computation are malformed."""


def joint_power(torques_nm: Array, angular_velocity_rad_s: Array, anatomical_sign: Array) -> Array:
    """Power of each joint's net moment, W (..., 7): ``tau * dphi/dt`` with
    ``dphi/dt = anatomical_sign * dtheta/dt``; positive = generation. ``torques_nm`` (..., 7)
    are the model's joint torques (proximal on distal, +phi sense), ``angular_velocity_rad_s``
    (..., 7) the anatomical joint angle rates, ``anatomical_sign`` (7,) ±1 per DOF."""
    tau = np.asarray(torques_nm, dtype=float)
    rate = np.asarray(angular_velocity_rad_s, dtype=float)
    sign = np.asarray(anatomical_sign, dtype=float)
    if tau.shape != rate.shape or tau.shape[-1:] != sign.shape:
        raise PowerInputError(f"joint_power: expected torques and angular velocities of one shape (..., "
                              f"{sign.shape[0] if sign.ndim else '?'}), got {tau.shape} and {rate.shape}")
    return tau * (sign * rate)


def work(time_s: Array, power_w: Array) -> tuple[Array, Array]:
    """Positive and negative work, J, of power samples (frames, ...) at ``time_s`` (s): the
    trapezoid integral of max(P, 0) and of min(P, 0) over consecutive samples where both are
    finite (an interval with a NaN end is left out; ``coverage`` says how many there were)."""
    t = np.asarray(time_s, dtype=float)
    p = np.asarray(power_w, dtype=float)
    if t.ndim != 1 or p.shape[:1] != t.shape or t.size < 2:
        raise PowerInputError(f"work: expected time (n >= 2,) and power (n, ...), got {t.shape} and {p.shape}")
    dt = np.diff(t).reshape((-1,) + (1,) * (p.ndim - 1))
    ok = np.isfinite(p[1:]) & np.isfinite(p[:-1])
    pos = np.where(ok, 0.5 * (np.clip(p[1:], 0, None) + np.clip(p[:-1], 0, None)) * dt, 0.0).sum(axis=0)
    neg = np.where(ok, 0.5 * (np.clip(p[1:], None, 0) + np.clip(p[:-1], None, 0)) * dt, 0.0).sum(axis=0)
    return pos, neg


def coverage(power_w: Array) -> Array:
    """Fraction of the intervals between samples (frames, ...) with both ends finite."""
    p = np.asarray(power_w, dtype=float)
    if p.shape[0] < 2:
        return np.zeros(p.shape[1:])
    return (np.isfinite(p[1:]) & np.isfinite(p[:-1])).mean(axis=0)
