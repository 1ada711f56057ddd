"""Normative band files (JSON) of ``legfoot normative build``, read by ``legfoot process
--normative``.

Format ``legfoot_ros normative 1``: ``points`` (per cycle, 0..100 %), ``curves`` (``<kind>.<dof>``
-> ``{mean: [...], sd: [...], n: strides, unit}``), and what it was built from (``trials``,
``markers``, ``legs``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..core.normative import CURVE_KINDS, Band, curve_keys
from .errors import TrialFileError

FORMAT = "legfoot_ros normative 1"


class NormativeFileError(TrialFileError):
    """A normative band file is missing, unreadable or malformed (names the file and field)."""


def write_bands(path: Path, bands: dict[str, Band], *, points: int, built_from: dict) -> None:
    """Write ``bands`` (``core.normative.build_bands``) with what they were built from."""
    curves = {}
    for key, b in sorted(bands.items()):
        curves[key] = {"unit": CURVE_KINDS[key.split(".")[0]], "n": b.n,
                       "mean": [None if not math.isfinite(v) else round(float(v), 6) for v in b.mean],
                       "sd": [None if not math.isfinite(v) else round(float(v), 6) for v in b.sd]}
    doc = {"format": FORMAT, "points": points, **built_from, "curves": curves}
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
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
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
    return bands, doc
