"""Normative bands from a lab's own control trials, and how a subject compares with them.

A band is, per curve (``angles.<dof>`` deg, ``moments.<dof>`` N·m/kg, ``powers.<dof>`` W/kg,
each on 0..100 % of the gait cycle at ``points`` points), the mean and the sample SD over every
control stride that has the curve, pooled over trials and legs. A subject's curve (its mean over
its strides) is compared point by point: ``z = (subject - mean) / sd``; the comparison gives the
RMS of z over the cycle and the share of points within 1 SD (the SD floored at
:data:`SD_FLOOR_FRACTION` of the band's range).

A band fits a trial only when both were measured alike: a band records what it was built from
(:class:`BandConditions`: the marker map, the angle zero, the subjects' mass, height and age
ranges and their walking speeds), :func:`check_subjects` refuses to pool subjects that differ by
more than :data:`MAX_MASS_FACTOR` in mass or :data:`MAX_HEIGHT_FACTOR` in height unless asked,
and :func:`band_fit` turns every difference between a band and a trial into a warning code
(:data:`NORMATIVE_WARNING_CODES`). Details: docs/normative.md.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from numpy.typing import NDArray

from .calibration import ANGLE_ZERO_FRAMES, ANGLE_ZERO_POSE
from .conventions import DOF_NAMES
from .errors import LegfootError
from .guards import InputWarning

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


# --------------------------------------------------------------------------- does a band fit?

MAX_MASS_FACTOR = 1.8
"""A band pools subjects whose body masses differ by at most this factor (heaviest / lightest)
unless asked (``--allow-mixed``): an adult control group of women and men spans about 50-90 kg
(1.8x); the shared chiba child (28.3 kg) and adult (57 kg) differ by 2.01x, two groups whose
gait differs beyond what dividing by mass removes."""
MAX_HEIGHT_FACTOR = 1.25
"""Likewise for body height (tallest / shortest): an adult group spans about 1.52-1.90 m
(1.25x); a 1.10 m child with a 1.60 m adult differ by 1.45x (the shared chiba child, 1.28 m,
and adult, 1.555 m: 1.21x, within it: their 2.01x in mass refuses them)."""
SPEED_MARGIN = 0.15
"""A subject whose mean walking speed lies outside the controls' range of leg mean speeds
widened by this fraction on each side gets ``normative_speed``: joint moments and powers grow
with speed, so a band of other speeds is not the subject's norm."""

ANGLE_ZERO_TEXT = {ANGLE_ZERO_POSE: "the static trial's pose",
                   ANGLE_ZERO_FRAMES: "aligned segment marker frames (no static trial: a quiet-stance frame "
                                      "gives the geometry)"}
"""How each angle-zero convention (``Calibration.angle_zero``) reads in a message."""

NORMATIVE_WARNING_CODES = {
    "normative_map": "the band was built with another marker map than the trial's: the curves may differ by the "
                     "marker set (landmarks, constructed markers), not by the subject",
    "normative_angle_zero": "the band's joint angles are zeroed otherwise than the trial's (static trial or "
                            "aligned marker frames): its angle curves are not scored (moments and powers are)",
    "normative_speed": "the subject's mean walking speed is outside the controls' speeds (widened by 15 %)",
    "normative_conditions_unknown": "the band file does not record its marker map, angle zero and subjects (an "
                                    "older format): it cannot be checked against the trial",
    "normative_empty": "no curve of the band could be compared with the trial (the reason is in the message and "
                       "in summary.json normative.empty_why)",
}
"""Every warning code of a comparison with a band, with what it means for the user."""


class MixedSubjectsError(NormativeError):
    """Control subjects too different to pool into one band without ``--allow-mixed``."""


@dataclass(frozen=True)
class BandConditions:
    """What a band was built from: ``markers`` (the marker map's name), ``angle_zero`` (the
    controls' ``Calibration.angle_zero``), the subjects' ranges ``mass_kg``, ``height_m``,
    ``age_years`` (min, max; None when not known) and ``speed_m_s`` (min, max of the legs' mean
    walking speeds, m/s), and whether mixed subjects were pooled on purpose."""

    markers: str | None
    angle_zero: str | None
    mass_kg: tuple[float, float] | None = None
    height_m: tuple[float, float] | None = None
    age_years: tuple[float, float] | None = None
    speed_m_s: tuple[float, float] | None = None
    allow_mixed: bool = False


def value_range(values: Sequence[float | None]) -> tuple[float, float] | None:
    """(min, max) of the finite values, None when there is none."""
    v = [float(x) for x in values if x is not None and np.isfinite(x)]
    return (min(v), max(v)) if v else None


def check_subjects(subjects: Sequence[tuple[str, float, float]], *, allow_mixed: bool = False) -> list[str]:
    """Check that control subjects ``(name, mass kg, height m)`` make one group: heaviest /
    lightest at most :data:`MAX_MASS_FACTOR` and tallest / shortest at most
    :data:`MAX_HEIGHT_FACTOR`. Beyond that ``MixedSubjectsError`` naming both subjects and the
    factor, unless ``allow_mixed`` (then the same findings are returned as notes)."""
    found = []
    for what, unit, idx, limit in (("mass", "kg", 1, MAX_MASS_FACTOR), ("height", "m", 2, MAX_HEIGHT_FACTOR)):
        lo = min(subjects, key=lambda s: s[idx])
        hi = max(subjects, key=lambda s: s[idx])
        lo_v, hi_v = cast(float, lo[idx]), cast(float, hi[idx])  # idx is 1 or 2: a number
        if lo_v > 0 and hi_v / lo_v > limit:
            found.append(f"the control subjects' {what} differs by {hi_v / lo_v:.2f}x ({lo_v:g} {unit}: "
                         f"{lo[0]}; {hi_v:g} {unit}: {hi[0]}), more than {limit:g}x")
    if found and not allow_mixed:
        raise MixedSubjectsError("; ".join(found) + ": a band pools one group of subjects (children and adults "
                                 "walk differently); give --allow-mixed to pool them anyway")
    return [f + " (pooled: --allow-mixed)" for f in found]


@dataclass
class BandFit:
    """How a band fits one trial: the ``warnings`` (``NORMATIVE_WARNING_CODES``) and the curve
    kinds not scored (kind -> why)."""

    warnings: list[InputWarning] = field(default_factory=list)
    skipped_kinds: dict[str, str] = field(default_factory=dict)


def angle_zero_mismatch(conditions: BandConditions | None, angle_zero: str) -> str | None:
    """Why a band's angle curves do not fit a trial whose angles are zeroed at ``angle_zero``
    (``Calibration.angle_zero``), None when they do (or the band does not say)."""
    if conditions is None or conditions.angle_zero is None or conditions.angle_zero == angle_zero:
        return None
    return (f"the band's angles are zero at {ANGLE_ZERO_TEXT.get(conditions.angle_zero, conditions.angle_zero)}, "
            f"this trial's at {ANGLE_ZERO_TEXT.get(angle_zero, angle_zero)}")


def band_fit(conditions: BandConditions | None, *, markers: str | None, angle_zero: str, speed_m_s: float | None,
             band_file: str, source: str) -> BandFit:
    """The differences between a band (its ``conditions``; None: not recorded) and a trial
    (its marker map's name, None: not checked; ``Calibration.angle_zero``; its mean walking
    speed, m/s) as warnings;
    a different angle zero also leaves the angle curves unscored (they differ by the subjects'
    standing offsets, e.g. tibial torsion, not by their gait)."""
    fit = BandFit()
    where = f"{source}: band {band_file}"
    if conditions is None:
        fit.warnings.append(InputWarning("normative_conditions_unknown",
                                         f"{where} records no marker map, angle zero or subjects (an older band "
                                         f"file): rebuild it with 'legfoot normative build' to have it checked"))
        return fit
    if conditions.markers is not None and markers is not None and conditions.markers != markers:
        fit.warnings.append(InputWarning("normative_map", f"{where} was built with marker map "
                                                          f"{conditions.markers!r}, this trial uses {markers!r}: "
                                                          f"the curves may differ by the marker set"))
    why = angle_zero_mismatch(conditions, angle_zero)
    if why:
        fit.warnings.append(InputWarning("normative_angle_zero", f"{where}: {why}: the angle curves are not scored "
                                                                 f"(moments and powers are)"))
        fit.skipped_kinds["angles"] = why
    if conditions.speed_m_s is not None and speed_m_s is not None and np.isfinite(speed_m_s):
        lo, hi = conditions.speed_m_s
        if not (lo * (1 - SPEED_MARGIN) <= speed_m_s <= hi * (1 + SPEED_MARGIN)):
            fit.warnings.append(InputWarning("normative_speed", f"{where}: the subject walks at {speed_m_s:.2f} m/s, "
                                                                f"the controls at {lo:.2f}-{hi:.2f} m/s: moments and "
                                                                f"powers grow with speed"))
    return fit


def why_not_compared(band_keys: Sequence[str], compared: set[str], *, n_strides: int, n_kinetic_strides: int,
                     not_measured: Mapping[str, str], skipped_kinds: Mapping[str, str]) -> dict[str, str]:
    """Per band curve that was not compared, why (the first that applies): the trial has no
    stride, its kind is not scored (``skipped_kinds``), its joint is not measured
    (``not_measured``: DOF -> reason), no stride has a force-plate stance (moments, powers), or
    no point of the cycle is known in both."""
    out = {}
    for key in band_keys:
        if key in compared:
            continue
        kind, dof = key.split(".", 1)
        if n_strides == 0:
            out[key] = "the trial has no stride: no gait cycle to compare"
        elif kind in skipped_kinds:
            out[key] = f"{kind} not scored: {skipped_kinds[kind]}"
        elif dof in not_measured:
            out[key] = f"{dof} not measured: {not_measured[dof]}"
        elif kind != "angles" and n_kinetic_strides == 0:
            out[key] = "no stride has its stance measured by a force plate: no kinetic curve"
        else:
            out[key] = "no point of the gait cycle where both the subject's curve and the band are known"
    return out


def empty_reason(not_compared: Mapping[str, str]) -> str:
    """Why nothing was compared, from the per-curve reasons (each distinct reason once, most
    frequent first, with its count)."""
    counts: dict[str, int] = {}
    for why in not_compared.values():
        counts[why] = counts.get(why, 0) + 1
    if not counts:
        return "the band has no curve"
    return "; ".join(f"{why} ({n} curve{'s' if n != 1 else ''})"
                     for why, n in sorted(counts.items(), key=lambda kv: -kv[1]))
