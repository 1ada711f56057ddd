"""Normative bands from a lab's own control trials, and how a subject compares with them.

A band is, per curve (``angles.<dof>`` deg, ``moments.<dof>`` N·m/kg, ``powers.<dof>`` W/kg,
each on 0..100 % of the gait cycle at ``points`` points), the mean and the sample SD over every
control stride that has the curve, pooled over trials and legs. A subject's curve (its mean over
its strides) is compared point by point: ``z = (subject - mean) / sd``; the comparison gives the
RMS of z over the cycle and the share of points within 1 SD (the SD floored at
:data:`SD_FLOOR_FRACTION` of the band's range).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .conventions import DOF_NAMES
from .errors import LegfootError

Array = NDArray[np.float64]

POINTS = 101
CURVE_KINDS = {"angles": "deg", "moments": "N·m/kg", "powers": "W/kg"}
"""The curves a band holds (``<kind>.<dof>``) and their units."""
MIN_STRIDES = 2
"""Least strides a curve needs for a band (an SD needs two)."""
SD_FLOOR_FRACTION = 0.05
"""In comparisons the band's SD counts as at least this fraction of its mean curve's range over
the cycle: where the controls hardly vary (a moment in swing, near zero) a z-score of a tiny SD
would call a negligible difference huge."""


class NormativeError(LegfootError, ValueError):
    """A band cannot be built from, or compared with, the curves given."""


@dataclass(frozen=True)
class Band:
    """One curve's band: ``mean`` and ``sd`` (points,) in the curve's unit, over ``n`` strides."""

    mean: Array
    sd: Array
    n: int


def curve_keys() -> list[str]:
    """Every curve a band may hold, ``<kind>.<dof>``."""
    return [f"{kind}.{d}" for kind in CURVE_KINDS for d in DOF_NAMES]


def build_bands(curves: dict[str, list[Array]], *, min_strides: int = MIN_STRIDES) -> dict[str, Band]:
    """Bands from stride curves: ``curves[key]`` a list of (points,) arrays (one per stride,
    NaN allowed where a stride has no value). A point's mean and SD are over the strides
    finite there; a curve with fewer than ``min_strides`` strides is left out."""
    out: dict[str, Band] = {}
    valid = set(curve_keys())
    for key, strides in curves.items():
        if key not in valid:
            raise NormativeError(f"curve {key!r}: expected one of {sorted(valid)}")
        if len(strides) < min_strides:
            continue
        c = np.asarray(strides, dtype=float)
        if c.ndim != 2 or c.shape[1] < 2:
            raise NormativeError(f"curve {key!r}: expected strides of (points,), got shape {c.shape}")
        count = np.isfinite(c).sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.nansum(c, axis=0) / count
            sd = np.sqrt(np.nansum((c - mean) ** 2, axis=0) / (count - 1))
        mean = np.where(count >= 1, mean, np.nan)
        sd = np.where(count >= min_strides, sd, np.nan)
        out[key] = Band(mean, sd, len(strides))
    return out


def compare(subject: dict[str, Array], bands: dict[str, Band]) -> dict[str, dict[str, float]]:
    """Per curve in both: ``rms_z`` (RMS over the cycle of (subject - mean) / sd) and
    ``within_1sd_pct`` (% of the points within mean ± sd), over the points where both are
    known, with sd floored at ``SD_FLOOR_FRACTION`` of the band mean's range; curves without
    such a point (or a band that does not vary at all) are left out."""
    out: dict[str, dict[str, float]] = {}
    for key, y in subject.items():
        band = bands.get(key)
        if band is None:
            continue
        y = np.asarray(y, dtype=float)
        if y.shape != band.mean.shape:
            raise NormativeError(f"curve {key!r}: expected {band.mean.shape[0]} points like the band, got {y.shape}")
        ok = np.isfinite(y) & np.isfinite(band.mean) & np.isfinite(band.sd)
        if not ok.any():
            continue
        floor = SD_FLOOR_FRACTION * float(np.ptp(band.mean[ok]))
        sd = np.maximum(band.sd[ok], floor)
        if not np.all(sd > 0):
            continue
        z = (y[ok] - band.mean[ok]) / sd
        out[key] = {"rms_z": float(np.sqrt(np.mean(z ** 2))), "within_1sd_pct": float(100.0 * np.mean(np.abs(z) <= 1)),
                    "points": int(ok.sum())}
    return out
