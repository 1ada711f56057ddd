"""Normative band files (JSON) of ``legfoot normative build``, read by ``legfoot process
--normative``.

Format ``legfoot_ros normative 2``: ``points`` (per cycle, 0..100 %), ``curves`` (``<kind>.<dof>``
-> ``{mean: [...], sd: [...], n: strides, unit}``), what it was built from (``markers``,
``legs``: each leg's trial, side, strides, subject mass and height, angle zero and mean walking
speed) and ``conditions`` (``core.normative.BandConditions``: ``markers``, ``angle_zero``,
``mass_kg``/``height_m``/``age_years``/``speed_m_s`` as ``{min, max}`` or null, ``allow_mixed``).
Format 1 (no ``conditions``) is still read; its bands cannot be checked against a trial.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from legfoot_ros.core.normative import CURVE_KINDS, Band, BandConditions, curve_keys
from legfoot_ros.files.errors import TrialFileError

FORMAT = "legfoot_ros normative 2"
FORMATS = ("legfoot_ros normative 1", FORMAT)
"""The formats ``read_bands`` reads (1: without ``conditions``)."""
RANGES = ("mass_kg", "height_m", "age_years", "speed_m_s")


class NormativeFileError(TrialFileError):
    """A normative band file is missing, unreadable or malformed (names the file and field)."""


def conditions_dict(c: BandConditions) -> dict:
    """``conditions`` of a band file."""
    out: dict = {"markers": c.markers, "angle_zero": c.angle_zero}
    for name in RANGES:
        r = getattr(c, name)
        out[name] = None if r is None else {"min": round(float(r[0]), 6), "max": round(float(r[1]), 6)}
    out["allow_mixed"] = bool(c.allow_mixed)
    return out


def band_conditions(doc: dict, path: Path) -> BandConditions | None:
    """The ``conditions`` of a band file's document (None for format 1); ``NormativeFileError``
    naming the file and the field when malformed."""
    if doc.get("format") != FORMAT:
        return None
    c = doc.get("conditions")
    if not isinstance(c, dict):
        raise NormativeFileError(f"{path}: conditions: expected an object (marker map, angle zero, subjects' "
                                 f"ranges), got {type(c).__name__}")
    for name in ("markers", "angle_zero"):
        if c.get(name) is not None and not isinstance(c.get(name), str):
            raise NormativeFileError(f"{path}: conditions.{name}: expected a string or null, got {c.get(name)!r}")
    ranges = {}
    for name in RANGES:
        r = c.get(name)
        if r is None:
            ranges[name] = None
            continue
        try:
            lo, hi = float(r["min"]), float(r["max"])
        except (KeyError, TypeError, ValueError):
            raise NormativeFileError(f"{path}: conditions.{name}: expected {{min, max}} numbers or null, "
                                     f"got {r!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise NormativeFileError(f"{path}: conditions.{name}: expected finite min <= max, got {lo}, {hi}")
        ranges[name] = (lo, hi)
    return BandConditions(c.get("markers"), c.get("angle_zero"), allow_mixed=bool(c.get("allow_mixed", False)),
                          **ranges)


def write_bands(path: Path, bands: dict[str, Band], *, points: int, built_from: dict,
                conditions: BandConditions) -> None:
    """Write ``bands`` (``core.normative.build_bands``) with what they were built from."""
    curves = {}
    for key, b in sorted(bands.items()):
        curves[key] = {"unit": CURVE_KINDS[key.split(".")[0]], "n": b.n,
                       "mean": [None if not math.isfinite(v) else round(float(v), 6) for v in b.mean],
                       "sd": [None if not math.isfinite(v) else round(float(v), 6) for v in b.sd]}
    doc = {"format": FORMAT, "points": points, **built_from, "conditions": conditions_dict(conditions),
           "curves": curves}
    Path(path).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


def read_bands(path: Path) -> tuple[dict[str, Band], dict]:
    """The bands of a file and its document; ``NormativeFileError`` naming the file and the
    field when it is not a band file of this format."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise NormativeFileError(f"{path}: cannot read the normative file ({exc.strerror})") from None
    except ValueError as exc:
        raise NormativeFileError(f"{path}: not JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") not in FORMATS:
        raise NormativeFileError(f"{path}: expected a band file of 'legfoot normative build' (format: {FORMAT})")
    points = doc.get("points")
    if not isinstance(points, int) or points < 2:
        raise NormativeFileError(f"{path}: points: expected an integer >= 2, got {points!r}")
    curves = doc.get("curves")
    if not isinstance(curves, dict) or not curves:
        raise NormativeFileError(f"{path}: curves: expected a non-empty object")
    valid = set(curve_keys())
    bands = {}
    for key, c in curves.items():
        if key not in valid:
            raise NormativeFileError(f"{path}: curves.{key}: unknown curve (expected <kind>.<dof>, e.g. "
                                     f"moments.talocrural_flexion)")
        try:
            mean = np.array([np.nan if v is None else v for v in c["mean"]], dtype=float)
            sd = np.array([np.nan if v is None else v for v in c["sd"]], dtype=float)
            n = int(c["n"])
        except (KeyError, TypeError, ValueError) as exc:
            raise NormativeFileError(f"{path}: curves.{key}: field missing or malformed ({exc})") from None
        if mean.shape != (points,) or sd.shape != (points,):
            raise NormativeFileError(f"{path}: curves.{key}: expected {points} mean and sd values, got "
                                     f"{mean.size} and {sd.size}")
        if np.any(sd[np.isfinite(sd)] < 0):
            raise NormativeFileError(f"{path}: curves.{key}.sd: negative values")
        bands[key] = Band(mean, sd, n)
    band_conditions(doc, path)  # a malformed conditions field is refused here, by name
    return bands, doc
