"""Marker gap filling for (frames, markers, 3) position arrays (m) with NaN gaps.

A marker is missing in a frame when any of its coordinates is NaN; a gap is a maximal run of
missing frames of one marker. Gaps of at most ``max_gap_frames`` frames are filled by

* ``'rigid'``: the marker belongs to a rigid group (markers on one segment) and in every gap
  frame at least 3 other markers of the group are measured; the rigid transform (Kabsch/SVD)
  from the nearest frame before or after the gap where the marker and those markers are all
  measured carries the marker into the gap frame. It needs no extrapolation in time, so it is
  also used for gaps at the start or end of the trial;
* ``'spline'``: otherwise a cubic spline through up to ``spline_context_frames`` measured
  frames on each side (at least 2 each side); edge gaps (touching the first or last frame)
  are never extrapolated.

Anything else stays NaN (``'unfilled'``): longer gaps, edge gaps without a rigid fill, gaps
without enough context. Only measured samples are used as sources (never filled ones), so
the result does not depend on the order of the markers. Nothing is made up silently: every
gap is listed once in the ``GapReport`` and every filled sample is flagged in the mask.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import LegfootError

FloatArray = NDArray[np.float64]

METHODS: Final[tuple[str, ...]] = ("rigid", "spline", "unfilled")
MIN_RIGID_MARKERS: Final[int] = 3
MIN_SPLINE_CONTEXT: Final[int] = 2
_COLLINEAR_RATIO: Final[float] = 1e-6  # second/first singular value below this: markers on a line


class GapFillConfigError(LegfootError, ValueError):
    """Positions, labels, groups or limits given to ``fill_gaps`` are not acceptable."""


class Gap(NamedTuple):
    """One gap of one marker: frames ``start_frame`` to ``end_frame`` inclusive, and how it was treated."""

    start_frame: int
    end_frame: int
    method: str

    @property
    def n_frames(self) -> int:
        return self.end_frame - self.start_frame + 1


@dataclass(frozen=True)
class GapReport:
    """Every gap of every marker, exactly once, in frame order.

    ``gaps[label]``: the marker's gaps (an empty list if it has none); ``details[(label,
    start_frame)]``: why and how (group, reference frame, fit residual, or the reason it was
    left unfilled); ``rigid_rms_m[(label, start_frame)]``: the largest RMS residual (m) of the
    rigid fits used for that gap.
    """

    rate_hz: float
    max_gap_frames: int
    gaps: dict[str, list[Gap]]
    details: dict[tuple[str, int], str] = field(default_factory=dict)
    rigid_rms_m: dict[tuple[str, int], float] = field(default_factory=dict)

    def duration_s(self, gap: Gap) -> float:
        """Length of a gap in seconds."""
        return gap.n_frames / self.rate_hz

    @property
    def n_gaps(self) -> int:
        return sum(len(g) for g in self.gaps.values())


def _check_inputs(positions_m: ArrayLike, labels: Sequence[str], rate_hz: float, max_gap_frames: int,
                  rigid_groups: dict[str, list[str]] | None, spline_context_frames: int
                  ) -> tuple[FloatArray, list[str], dict[str, list[int]]]:
    p = np.asarray(positions_m, dtype=float)
    if p.ndim != 3 or p.shape[2] != 3:
        raise GapFillConfigError(f"positions_m: expected shape (frames, markers, 3), got {p.shape}")
    if np.isinf(p).any():
        raise GapFillConfigError(f"positions_m: expected finite values or NaN for gaps, got "
                                 f"{int(np.isinf(p).sum())} infinite value(s)")
    names = [str(x) for x in labels]
    if len(names) != p.shape[1]:
        raise GapFillConfigError(f"labels: expected {p.shape[1]} labels (one per marker), got {len(names)}")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise GapFillConfigError(f"labels: expected unique labels, got duplicates {dup}")
    if not (isinstance(rate_hz, (int, float, np.number)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise GapFillConfigError(f"rate_hz: expected a finite rate > 0 Hz, got {rate_hz!r}")
    for name, v, low in (("max_gap_frames", max_gap_frames, 0),
                         ("spline_context_frames", spline_context_frames, MIN_SPLINE_CONTEXT)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
            raise GapFillConfigError(f"{name}: expected an integer >= {low}, got {v!r}")
    index = {n: i for i, n in enumerate(names)}
    groups: dict[str, list[int]] = {}
    for gname, members in (rigid_groups or {}).items():
        unknown = [m for m in members if m not in index]
        if unknown:
            raise GapFillConfigError(f"rigid_groups[{gname!r}]: expected labels of the markers, got unknown {unknown}")
        groups[str(gname)] = sorted({index[m] for m in members})
    return p, names, groups


def _runs(missing: NDArray[np.bool_]) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate(([0], missing.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def kabsch(source: FloatArray, target: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Rigid transform (R, t) with target ≈ R @ source + t for (k, 3) point sets (m).

    Least squares (Kabsch/SVD) with a proper rotation (det R = +1). Returns (R, t, rms residual
    in m). Collinear sets (rotation about the line undetermined) raise ``GapFillConfigError``.
    """
    cs, ct = source.mean(axis=0), target.mean(axis=0)
    h = (source - cs).T @ (target - ct)
    u, sv, vt = np.linalg.svd(h)
    if sv[0] <= 0 or sv[1] <= _COLLINEAR_RATIO * sv[0]:
        raise GapFillConfigError("kabsch: expected at least 3 non-collinear points, got a degenerate set")
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    t = ct - r @ cs
    rms = float(np.sqrt(np.mean(np.sum((source @ r.T + t - target) ** 2, axis=1))))
    return r, t, rms


def _is_collinear(points: FloatArray) -> bool:
    c = points - points.mean(axis=0)
    sv = np.linalg.svd(c, compute_uv=False)
    return bool(sv[0] <= 0 or sv[1] <= _COLLINEAR_RATIO * sv[0])


def _rigid_fill(p: FloatArray, vis: NDArray[np.bool_], m: int, start: int, stop: int, group: list[int]
                ) -> tuple[FloatArray, float, list[int]] | None:
    """Positions (stop - start, 3) of marker m over the gap by rigid fill from ``group``, or None."""
    others = [j for j in group if j != m]
    candidates = np.flatnonzero(vis[:, m])  # frames where marker m is measured (all outside the gap)
    filled = np.empty((stop - start, 3))
    worst, refs = 0.0, []
    for f in range(start, stop):
        seen = [j for j in others if vis[f, j]]
        if len(seen) < MIN_RIGID_MARKERS or _is_collinear(p[f, seen]):
            return None
        for r in candidates[np.argsort(np.abs(candidates - f), kind="stable")]:
            used = [j for j in seen if vis[r, j]]
            if (len(used) >= MIN_RIGID_MARKERS and not _is_collinear(p[r, used])
                    and not _is_collinear(p[f, used])):
                break
        else:
            return None
        rot, t, rms = kabsch(p[r, used], p[f, used])
        filled[f - start] = rot @ p[r, m] + t
        worst = max(worst, rms)
        refs.append(int(r))
    return filled, worst, refs


def _spline_fill(p: FloatArray, vis: NDArray[np.bool_], m: int, start: int, stop: int, rate_hz: float,
                 context: int) -> FloatArray | None:
    """Positions (stop - start, 3) of marker m over an interior gap by cubic spline, or None."""
    n = p.shape[0]
    before = list(range(start - 1, max(start - 1 - context, -1), -1))
    after = list(range(stop, min(stop + context, n)))
    before = before[: next((i for i, f in enumerate(before) if not vis[f, m]), len(before))][::-1]
    after = after[: next((i for i, f in enumerate(after) if not vis[f, m]), len(after))]
    if len(before) < MIN_SPLINE_CONTEXT or len(after) < MIN_SPLINE_CONTEXT:
        return None
    from scipy.interpolate import CubicSpline  # here: scipy.interpolate costs 0.5 s, and most trials fill no gap

    frames = np.array(before + after)
    spline = CubicSpline(frames / rate_hz, p[frames, m], axis=0)
    return spline(np.arange(start, stop) / rate_hz)


def fill_gaps(positions_m: ArrayLike, labels: Sequence[str], rate_hz: float, *, max_gap_frames: int = 10,
              rigid_groups: dict[str, list[str]] | None = None, spline_context_frames: int = 5
              ) -> tuple[FloatArray, GapReport, NDArray[np.bool_]]:
    """Fill marker gaps of at most ``max_gap_frames`` frames; see the module docstring.

    ``positions_m``: (frames, markers, 3) in m, NaN where a marker is missing; ``labels``: one
    per marker; ``rate_hz``: frame rate (Hz), the spline's time base; ``rigid_groups``: group
    name -> labels of markers on one rigid segment (a marker may be in several; they are tried
    in order). Returns (filled copy, ``GapReport``, mask (frames, markers) of filled samples).
    Unfilled samples are returned as they came.
    """
    p, names, groups = _check_inputs(positions_m, labels, rate_hz, max_gap_frames, rigid_groups,
                                     spline_context_frames)
    n = p.shape[0]
    vis = np.isfinite(p).all(axis=2)
    out = p.copy()
    mask = np.zeros(vis.shape, dtype=bool)
    gaps: dict[str, list[Gap]] = {name: [] for name in names}
    details: dict[tuple[str, int], str] = {}
    rigid_rms: dict[tuple[str, int], float] = {}
    for m, name in enumerate(names):
        member_of = [(g, idx) for g, idx in groups.items() if m in idx]
        for start, stop in _runs(~vis[:, m]):
            key, length, edge = (name, start), stop - start, start == 0 or stop == n
            method, values = "unfilled", None
            if length > max_gap_frames:
                details[key] = f"unfilled: {length} frames, longer than max_gap_frames = {max_gap_frames}"
            else:
                for gname, idx in member_of:
                    res = _rigid_fill(p, vis, m, start, stop, idx)
                    if res is not None:
                        values, rms, refs = res
                        method = "rigid"
                        rigid_rms[key] = rms
                        details[key] = (f"rigid: group {gname!r}, reference frames {sorted(set(refs))}, "
                                        f"largest fit rms {rms:.3g} m")
                        break
                if values is None and edge:
                    details[key] = "unfilled: edge gap (start/end of the trial), not extrapolated"
                elif values is None:
                    values = _spline_fill(p, vis, m, start, stop, float(rate_hz), spline_context_frames)
                    if values is None:
                        details[key] = (f"unfilled: fewer than {MIN_SPLINE_CONTEXT} measured frames on a side "
                                        f"for the spline")
                    else:
                        method = "spline"
                        details[key] = "spline: cubic through measured frames on both sides" + (
                            "" if not member_of else f" (rigid fill not possible: < {MIN_RIGID_MARKERS} "
                                                     f"usable group markers in some frame)")
            if values is not None:
                out[start:stop, m] = values
                mask[start:stop, m] = True
            gaps[name].append(Gap(start, stop - 1, method))
    report = GapReport(float(rate_hz), int(max_gap_frames), gaps, details, rigid_rms)
    return out, report, mask
