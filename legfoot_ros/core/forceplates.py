"""Force plates to foot loads: contact threshold, resampling to the marker frames, which foot
stands on which plate, and which body of the foot carries the load (MODEL-NOTES item 8).

Frames and units: lab frame, Z up, SI (N, m, N·m). ``force_n`` is the force of the ground on
the foot; ``cop_m`` the centre of pressure (NaN where undefined); ``free_moment_nm`` the free
moment as a 3-vector (vertical for coplanar plates).

Combining wrenches (samples of one plate inside a frame, or two plates under one foot) keeps
the resultant force and the resultant moment about every point::

    F = sum F_i
    p = sum(Fz_i p_i) / sum(Fz_i)                     (vertical-force-weighted COP)
    T = sum T_i + sum (p_i - p) x F_i                 (transfer of moments to p)

With every p_i in one horizontal plane the horizontal components of the transfer term cancel
(sum dy_i Fz_i = sum dx_i Fz_i = 0 by the choice of p), so T stays a vertical free moment.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from .errors import LegfootError
from .trial import ForcePlateData

if TYPE_CHECKING:  # pragma: no cover
    from .dynamics import ExternalLoad

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

SIDES: tuple[str, ...] = ("right", "left")
SOLE_MARKERS: tuple[str, ...] = ("M1", "M2", "M3", "M4", "M5", "M6", "M9")
"""Protocol markers whose horizontal convex hull stands for the foot's sole outline (the
malleoli M7/M8 sit above the sole and are left out)."""

SHARED = "shared"
UNMATCHED = "unmatched"


class InvalidPlateError(LegfootError, ValueError):
    """Force-plate samples are malformed (shapes, times, threshold)."""


class InvalidFootMarkersError(LegfootError, ValueError):
    """Foot marker trajectories are malformed or lack the markers a computation needs."""


# --------------------------------------------------------------------------- validation


def _check_plate(plate: ForcePlateData, name: str = "plate") -> int:
    t = np.asarray(plate.time_s, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise InvalidPlateError(f"{name}.time_s: expected a non-empty 1-D array, got shape {t.shape}")
    n = t.size
    for attr in ("force_n", "cop_m", "free_moment_nm"):
        a = np.asarray(getattr(plate, attr))
        if a.shape != (n, 3):
            raise InvalidPlateError(f"{name}.{attr}: expected shape ({n}, 3) to match time_s, got {a.shape}")
    c = np.asarray(plate.corners_m)
    if c.shape != (4, 3) or not np.all(np.isfinite(c)):
        raise InvalidPlateError(f"{name}.corners_m: expected 4 finite corners (4, 3), got {c.shape}")
    if n > 1 and not np.all(np.diff(t) > 0):
        raise InvalidPlateError(f"{name}.time_s: expected strictly increasing times")
    return n


def _check_time(time_s: Array, name: str = "time_s") -> Array:
    t = np.asarray(time_s, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        raise InvalidPlateError(f"{name}: expected >= 2 finite, strictly increasing times (s), got shape {t.shape}")
    return t


def _check_threshold(threshold_n: float) -> float:
    if not np.isfinite(threshold_n) or threshold_n < 0:
        raise InvalidPlateError(f"threshold_n: expected a finite force >= 0 N, got {threshold_n!r}")
    return float(threshold_n)


def _check_markers(markers: Mapping[str, Array], frames: int, name: str) -> None:
    for label, traj in markers.items():
        a = np.asarray(traj)
        if a.shape != (frames, 3):
            raise InvalidFootMarkersError(
                f"{name}[{label!r}]: expected shape ({frames}, 3) (frames, xyz m), got {a.shape}")


def _check_feet(feet: Mapping[str, Mapping[str, Array]], frames: int) -> None:
    if not feet:
        raise InvalidFootMarkersError("feet: expected at least one of 'right'/'left', got none")
    for side, markers in feet.items():
        if side not in SIDES:
            raise InvalidFootMarkersError(f"feet: expected keys among {SIDES}, got {side!r}")
        _check_markers(markers, frames, f"feet[{side!r}]")


# --------------------------------------------------------------------------- threshold, resampling


def apply_contact_threshold(plate: ForcePlateData, threshold_n: float = 20.0) -> tuple[ForcePlateData, BoolArray]:
    """Copy of ``plate`` where samples with vertical force Fz < ``threshold_n`` (N) have zero
    force and free moment and an undefined (NaN) COP; returns it and the contact mask
    (Fz >= threshold). NaN force samples (missing data) stay NaN and are not in contact."""
    _check_plate(plate)
    thr = _check_threshold(threshold_n)
    force = np.array(plate.force_n, dtype=float)
    fz = force[:, 2]
    finite = np.isfinite(fz)
    contact = np.zeros(fz.shape, dtype=bool)
    contact[finite] = fz[finite] >= thr
    off = finite & ~contact
    cop = np.array(plate.cop_m, dtype=float)
    free = np.array(plate.free_moment_nm, dtype=float)
    force[off] = 0.0
    free[off] = 0.0
    cop[~contact] = np.nan
    out = replace(plate, time_s=np.array(plate.time_s, dtype=float), force_n=force, cop_m=cop,
                  free_moment_nm=free, corners_m=np.array(plate.corners_m, dtype=float))
    return out, contact


def _frame_bounds(time_s: Array) -> Array:
    """Edges of the frame intervals: midpoints between frames, half a spacing outside the ends."""
    mid = 0.5 * (time_s[1:] + time_s[:-1])
    return np.concatenate(([time_s[0] - (time_s[1] - time_s[0]) / 2], mid,
                           [time_s[-1] + (time_s[-1] - time_s[-2]) / 2]))


def _window_sum(values: Array, idx: tuple[NDArray[np.intp], NDArray[np.intp]]) -> Array:
    """Sums over the frame windows; a sample lying on a window edge counts half to each side."""
    lo, hi = idx  # first sample at/after each edge, first sample past each edge
    c = np.concatenate((np.zeros((1,) + values.shape[1:]), np.cumsum(values, axis=0)))
    inner = c[lo[1:]] - c[hi[:-1]]
    return inner + 0.5 * (c[hi[:-1]] - c[lo[:-1]]) + 0.5 * (c[hi[1:]] - c[lo[1:]])


def resample_plate(plate: ForcePlateData, time_s: Array) -> ForcePlateData:
    """Plate samples brought to the frame times ``time_s`` (s) by averaging the samples whose
    times fall inside each frame's interval [midpoint to the previous frame, midpoint to the
    next; a sample on an edge counts half to each side, so that the window is centred on the
    frame) — a box-car average, i.e. a mild anti-aliasing low-pass (first zero at the frame rate).

    The averaged wrench is exact (module docstring): force = mean force over the interval; COP =
    vertical-force-weighted mean over the loaded samples (finite COP, Fz > 0); free moment =
    mean free moment + mean of (p_i - p) x F_i over the loaded samples. Samples with a force but
    no COP add their force as if applied at p. Frames with no plate sample: force, free moment
    and COP NaN. Threshold the plate first (``apply_contact_threshold``) so that unloaded noise
    does not enter the averages."""
    _check_plate(plate)
    t = _check_time(time_s)
    pt = np.asarray(plate.time_s, dtype=float)
    bounds = _frame_bounds(t)
    eps = 1e-6 * float(np.median(np.diff(pt))) if pt.size > 1 else 1e-12
    idx = (np.searchsorted(pt, bounds - eps, side="left"), np.searchsorted(pt, bounds + eps, side="right"))

    force = np.asarray(plate.force_n, dtype=float)
    cop = np.asarray(plate.cop_m, dtype=float)
    free = np.asarray(plate.free_moment_nm, dtype=float)
    valid = np.all(np.isfinite(force), axis=1)
    f0 = np.where(valid[:, None], force, 0.0)
    t0 = np.where(valid[:, None] & np.isfinite(free), free, 0.0)
    loaded = valid & np.all(np.isfinite(cop), axis=1) & (f0[:, 2] > 0)
    fl = np.where(loaded[:, None], f0, 0.0)
    pl = np.where(loaded[:, None], cop, 0.0)
    fz = fl[:, 2]

    n = _window_sum(valid.astype(float), idx)
    sum_f = _window_sum(f0, idx)
    sum_t = _window_sum(t0, idx)
    sum_fz = _window_sum(fz, idx)
    sum_fzp = _window_sum(fz[:, None] * pl, idx)
    sum_pxf = _window_sum(np.cross(pl, fl), idx)
    sum_fl = _window_sum(fl, idx)

    with np.errstate(invalid="ignore", divide="ignore"):
        mean_f = sum_f / n[:, None]
        p = np.where(sum_fz[:, None] > 0, sum_fzp / sum_fz[:, None], np.nan)
        transfer = np.where(sum_fz[:, None] > 0, sum_pxf - np.cross(np.nan_to_num(p), sum_fl), 0.0)
        mean_t = (sum_t + transfer) / n[:, None]
    empty = n <= 0
    mean_f[empty] = np.nan
    mean_t[empty] = np.nan
    p[empty] = np.nan
    rate = float(1.0 / np.median(np.diff(t)))
    return replace(plate, rate_hz=rate, time_s=t.copy(), force_n=mean_f, cop_m=p, free_moment_nm=mean_t,
                   corners_m=np.array(plate.corners_m, dtype=float))


def combine_wrenches(forces: Array, cops: Array, free_moments: Array) -> tuple[Array, Array, Array]:
    """Sum of several wrenches per frame, ``forces``/``cops``/``free_moments`` of shape
    (n_wrenches, frames, 3): F = sum F_i, p = sum(Fz_i p_i)/sum(Fz_i), T = sum T_i +
    sum (p_i - p) x F_i (lab frame, N, m, N·m). Wrenches without a COP (NaN) or with Fz <= 0
    add their force and free moment only; p is NaN where no wrench has a COP; F is NaN at
    frames where any force is NaN (the sum would be incomplete)."""
    f = np.asarray(forces, dtype=float)
    c = np.asarray(cops, dtype=float)
    m = np.asarray(free_moments, dtype=float)
    if f.ndim != 3 or f.shape[-1] != 3 or c.shape != f.shape or m.shape != f.shape:
        raise InvalidPlateError(
            f"combine_wrenches: expected forces, cops, free_moments of one shape (n, frames, 3), "
            f"got {f.shape}, {c.shape}, {m.shape}")
    f0 = np.nan_to_num(f)
    has_p = np.all(np.isfinite(c), axis=2) & (f0[..., 2] > 0)
    fz = np.where(has_p, f0[..., 2], 0.0)
    pl = np.where(has_p[..., None], c, 0.0)
    fl = np.where(has_p[..., None], f0, 0.0)
    total_f = np.sum(f0, axis=0)
    unknown = np.any(~np.isfinite(f), axis=(0, 2))
    total_f[unknown] = np.nan
    sfz = fz.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = np.where(sfz[:, None] > 0, np.einsum("nk,nki->ki", fz, pl) / sfz[:, None], np.nan)
    transfer = np.cross(pl, fl).sum(axis=0) - np.cross(np.nan_to_num(p), fl.sum(axis=0))
    total_t = np.nan_to_num(m).sum(axis=0) + np.where(sfz[:, None] > 0, transfer, 0.0)
    return total_f, p, total_t


# --------------------------------------------------------------------------- planar geometry


def _hull(points: Array) -> Array | None:
    """Counter-clockwise convex hull of finite 2-D points (monotone chain); None if < 3."""
    pts = points[np.all(np.isfinite(points), axis=1)]
    if len(pts) < 3:
        return None
    pts = np.unique(pts, axis=0)
    if len(pts) < 3:
        return None
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    hull = np.array(lower[:-1] + upper[:-1])
    return hull if len(hull) >= 3 else None


def _area(poly: Array) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _distance_to_polygon(point: Array, poly: Array | None) -> float:
    """Horizontal distance (m) from a point to a convex CCW polygon; 0 inside; NaN if unknown."""
    if poly is None or not np.all(np.isfinite(point)):
        return float("nan")
    a = poly
    b = np.roll(poly, -1, axis=0)
    e = b - a
    w = point - a
    if np.all(e[:, 0] * w[:, 1] - e[:, 1] * w[:, 0] >= 0):
        return 0.0
    s = np.clip(np.einsum("ij,ij->i", w, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
    d = w - s[:, None] * e
    return float(np.min(np.hypot(d[:, 0], d[:, 1])))


def _clip(subject: Array, clipper: Array) -> Array:
    """Sutherland-Hodgman: part of convex polygon ``subject`` inside convex CCW ``clipper``."""
    out = list(subject)
    for i in range(len(clipper)):
        a, b = clipper[i], clipper[(i + 1) % len(clipper)]
        inp, out = out, []
        if not inp:
            break

        def side(p):
            return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])

        for j in range(len(inp)):
            cur, prev = inp[j], inp[j - 1]
            sc, sp = side(cur), side(prev)
            if sc >= 0:
                if sp < 0:
                    out.append(prev + (cur - prev) * (sp / (sp - sc)))
                out.append(cur)
            elif sp >= 0:
                out.append(prev + (cur - prev) * (sp / (sp - sc)))
    return np.array(out)


def _overlap_fraction(poly: Array | None, plate_poly: Array) -> float:
    """Fraction of the foot polygon's area lying over the plate (0 if unknown)."""
    if poly is None:
        return 0.0
    area = _area(poly)
    if area <= 0:
        return 0.0
    inter = _clip(poly, plate_poly)
    return _area(inter) / area if len(inter) >= 3 else 0.0


# --------------------------------------------------------------------------- body under the COP


def _marker(markers: Mapping[str, Array], label: str, frames: int) -> Array:
    if label in markers:
        return np.asarray(markers[label], dtype=float)
    return np.full((frames, 3), np.nan)


def loaded_body(cop: Array, foot_markers: Mapping[str, Array]) -> list[str]:
    """Per frame, the foot body whose sole region holds the COP's horizontal projection
    (MODEL-NOTES item 8): along the foot's long axis, heel M9 -> M2 (horizontal; the MTP
    midpoint where M2 is missing), the coordinate s of the COP is compared with those of the
    midtarsal point (M5+M6)/2 and the MTP point (M3+M4)/2: s below the midtarsal point ->
    'rearfoot' (behind the heel included), below the MTP point -> 'midfoot', beyond -> 'toes'.
    '' where the COP or a needed marker is NaN. ``cop`` (frames, 3) m, lab frame.

    Limitation: the anatomical midtarsal and MTP lines are oblique; a COP under the head of the
    first metatarsal (distal of the MTP midpoint) already counts as 'toes'."""
    c = np.asarray(cop, dtype=float)
    if c.ndim != 2 or c.shape[1] != 3:
        raise InvalidFootMarkersError(f"cop: expected shape (frames, 3), got {c.shape}")
    n = c.shape[0]
    _check_markers(foot_markers, n, "foot_markers")
    for label in ("M9", "M3", "M4", "M5", "M6"):
        if label not in foot_markers:
            raise InvalidFootMarkersError(
                f"foot_markers: expected M9, M3, M4, M5, M6 (and M2) for the body regions, missing {label!r}")
    heel = _marker(foot_markers, "M9", n)[:, :2]
    mtp = 0.5 * (_marker(foot_markers, "M3", n) + _marker(foot_markers, "M4", n))[:, :2]
    midtarsal = 0.5 * (_marker(foot_markers, "M5", n) + _marker(foot_markers, "M6", n))[:, :2]
    toe = _marker(foot_markers, "M2", n)[:, :2]
    toe = np.where(np.all(np.isfinite(toe), axis=1)[:, None], toe, mtp)
    axis = toe - heel
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = axis / np.linalg.norm(axis, axis=1)[:, None]
    s = np.einsum("ij,ij->i", c[:, :2] - heel, axis)
    s_mt = np.einsum("ij,ij->i", midtarsal - heel, axis)
    s_mtp = np.einsum("ij,ij->i", mtp - heel, axis)
    out: list[str] = []
    for k in range(n):
        if not (np.isfinite(s[k]) and np.isfinite(s_mt[k]) and np.isfinite(s_mtp[k])):
            out.append("")
        elif s[k] < s_mt[k]:
            out.append("rearfoot")
        elif s[k] < s_mtp[k]:
            out.append("midfoot")
        else:
            out.append("toes")
    return out


# --------------------------------------------------------------------------- foot on plate


@dataclass
class FootLoad:
    """The ground reaction load of one foot at the marker frames (lab frame, Z up, SI).

    ``force_n`` (frames, 3) N: sum of the plates assigned to this foot; 0 where no plate loads
    the foot (off the plates or in swing); NaN where unknown (a plate shared with the other
    foot). ``cop_m`` (frames, 3) m: combined COP, NaN where undefined. ``free_moment_nm``
    (frames, 3) N·m about the COP. ``body``: 'rearfoot'|'midfoot'|'toes'|'' per frame (where
    the COP falls, ``loaded_body``). ``contact``: Fz >= the contact threshold. ``plate_index``:
    the plate carrying most of the vertical force, -1 for none. ``flags``: boolean masks
    'shared' (a plate this foot stands on carries the other foot too: load unknown),
    'multi_plate' (two or more plates summed) and 'cop_off_foot' (the COP lies outside the
    foot by more than the release distance: suspect COP, suspect ``body``)."""

    side: str
    time_s: Array
    force_n: Array
    cop_m: Array
    free_moment_nm: Array
    body: list[str]
    contact: BoolArray
    plate_index: NDArray[np.intp]
    flags: dict[str, BoolArray] = field(default_factory=dict)
    plate_samples: dict[int, tuple[Array, Array]] = field(default_factory=dict)
    """Per plate index: (time_s, Fz N) at the plate's own rate after the contact threshold,
    kept at the samples of frames where that plate is this foot's, 0 elsewhere, NaN where
    shared: the plate events are timed on these (finer than the frames)."""

    def external_load(self, frame: int) -> "ExternalLoad | None":
        """The load of one frame for the inverse dynamics, or None without a usable load
        (no contact, unknown force, or no body under the COP)."""
        from .dynamics import ExternalLoad

        if not self.contact[frame] or not self.body[frame]:
            return None
        f, p, t = self.force_n[frame], self.cop_m[frame], self.free_moment_nm[frame]
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(p)) and np.all(np.isfinite(t))):
            return None
        return ExternalLoad(self.body[frame], f.copy(), p.copy(), t.copy())


@dataclass
class PlateAssignment:
    """Result of ``assign_plates``: ``feet`` maps side -> FootLoad; ``owner`` (plates, frames)
    says who loads each plate at each frame: 'right', 'left', 'shared' (both feet, assigned to
    neither), 'unmatched' (loaded but no foot near the COP) or '' (unloaded); ``plates`` are the
    plates at the frame times after thresholding."""

    feet: dict[str, FootLoad]
    owner: NDArray[np.object_]
    plates: list[ForcePlateData]

    def __getitem__(self, side: str) -> FootLoad:
        return self.feet[side]


def _plate_polygon(plate: ForcePlateData) -> Array:
    poly = _hull(np.asarray(plate.corners_m, dtype=float)[:, :2])
    if poly is None:
        raise InvalidPlateError(f"plate {plate.name!r} corners_m: expected 4 corners spanning an area")
    return poly


def _runs(mask: BoolArray) -> list[tuple[int, int]]:
    """(start, stop) of the runs of True in a boolean array (stop exclusive)."""
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _planted(markers: Mapping[str, Array], time_s: Array, height_m: float, speed_m_s: float) -> BoolArray:
    """True where some sole marker is both low (within ``height_m`` of its lowest height in the
    trial) and slow (horizontal speed <= ``speed_m_s``): the foot rests on the ground."""
    n = time_s.size
    out = np.zeros(n, dtype=bool)
    for label in SOLE_MARKERS:
        if label not in markers:
            continue
        x = np.asarray(markers[label], dtype=float)
        if not np.any(np.isfinite(x[:, 2])):
            continue
        low = x[:, 2] <= np.nanmin(x[:, 2]) + height_m
        v = np.gradient(x[:, :2], time_s, axis=0)
        slow = np.hypot(v[:, 0], v[:, 1]) <= speed_m_s
        out |= low & slow
    return out


def _at_frames(plate: ForcePlateData, time_s: Array, threshold_n: float) -> tuple[ForcePlateData, ForcePlateData]:
    """(thresholded plate at its own rate, the same at the frame times)."""
    native = apply_contact_threshold(plate, threshold_n)[0]
    pt = np.asarray(plate.time_s, dtype=float)
    if pt.shape == time_s.shape and np.allclose(pt, time_s, rtol=0.0, atol=1e-9):
        return native, native
    return native, resample_plate(native, time_s)


def assign_plates(
    plates: Sequence[ForcePlateData],
    feet: Mapping[str, Mapping[str, Array]],
    time_s: Array,
    threshold_n: float = 20.0,
    max_cop_distance_m: float = 0.05,
    release_distance_m: float = 0.10,
    min_overlap: float = 0.15,
    planted_height_m: float = 0.03,
    planted_speed_m_s: float = 1.0,
) -> PlateAssignment:
    """Decide, for each plate and frame, which foot stands on it and build each foot's load.

    ``feet`` maps 'right'/'left' to protocol marker trajectories {'M1'..'M9': (frames, 3) m,
    lab, NaN allowed} at the frame times ``time_s`` (s). Plates at other times are thresholded
    at their own rate (``threshold_n``, N) and box-averaged to the frames (``resample_plate``);
    plates already at the frame times are thresholded there.

    Rule, per loaded run of a plate (consecutive frames with Fz > 0), on its contact frames
    (Fz >= threshold): a foot is *on* the plate when it is planted (some sole marker low and
    slow, see ``planted_height_m``/``planted_speed_m_s``) and its sole polygon (convex hull of
    M1-M6, M9) lies over the plate by at least ``min_overlap`` of its area or holds the COP
    within ``max_cop_distance_m``. Two feet on the plate -> 'shared', assigned to neither
    (their loads become NaN and are flagged). Otherwise the foot whose polygon is nearest the
    COP (horizontally, within ``max_cop_distance_m``; failing that, the only foot on the
    plate) takes the plate and keeps it (hysteresis) for as long as the COP stays within
    ``release_distance_m`` of its polygon (the COP of a light load near toe-off runs a few cm
    beyond the hallux marker), its markers are missing, or it is still the only foot on the
    plate (a COP glitch does not move the force to nobody); otherwise -> 'unmatched'. Frames
    where the COP lies farther than ``release_distance_m`` from the foot are flagged
    'cop_off_foot' (suspect COP). Frames of the run below the threshold inherit the owner of
    the nearest contact frame. A foot loading several plates gets their sum (module docstring
    for the formula)."""
    t = _check_time(time_s)
    thr = _check_threshold(threshold_n)
    n = t.size
    _check_feet(feet, n)
    for i, plate in enumerate(plates):
        _check_plate(plate, f"plates[{i}]")
    if not (0 <= max_cop_distance_m <= release_distance_m):
        raise InvalidPlateError(
            f"max_cop_distance_m, release_distance_m: expected 0 <= acquire <= release (m), got "
            f"{max_cop_distance_m!r}, {release_distance_m!r}")
    sides = [s for s in SIDES if s in feet]

    native_plates, frame_plates = zip(*[_at_frames(p, t, thr) for p in plates]) if plates else ((), ())
    native_plates, frame_plates = list(native_plates), list(frame_plates)
    polys = {s: [_hull(np.stack([_marker(feet[s], m, n)[k, :2] for m in SOLE_MARKERS])) for k in range(n)]
             for s in sides}
    planted = {s: _planted(feet[s], t, planted_height_m, planted_speed_m_s) for s in sides}

    owner = np.full((len(plates), n), "", dtype=object)
    shared_with: list[dict[int, list[str]]] = [dict() for _ in plates]
    for ip, plate in enumerate(frame_plates):
        plate_poly = _plate_polygon(plate)
        fz = plate.force_n[:, 2]
        loaded = np.isfinite(fz) & (fz > 0)
        contact = loaded & (fz >= thr)
        for start, stop in _runs(loaded):
            frames = [k for k in range(start, stop) if contact[k]]
            if not frames:
                continue
            state: str | None = None
            for k in frames:
                cop = plate.cop_m[k, :2]
                d = {s: _distance_to_polygon(cop, polys[s][k]) for s in sides}
                on = [s for s in sides if planted[s][k] and (
                    _overlap_fraction(polys[s][k], plate_poly) >= min_overlap or d[s] <= max_cop_distance_m)]
                if state is not None and state not in on and not d[state] > release_distance_m:
                    on.append(state)
                if len(on) >= 2:
                    owner[ip, k] = SHARED
                    shared_with[ip][k] = on
                    state = None
                    continue
                if state is not None and (not d[state] > release_distance_m or state in on):
                    owner[ip, k] = state
                    continue
                near = sorted((d[s], s) for s in sides if d[s] <= max_cop_distance_m)
                if near:
                    state = near[0][1]
                elif len(on) == 1:
                    state = on[0]
                else:
                    state = None
                owner[ip, k] = state if state is not None else UNMATCHED
            # edge frames below the threshold take the nearest decision of the run
            fr = np.array(frames)
            for k in range(start, stop):
                if not contact[k]:
                    j = fr[np.argmin(np.abs(fr - k))]
                    owner[ip, k] = owner[ip, j]
                    if j in shared_with[ip]:
                        shared_with[ip][k] = shared_with[ip][j]

    loads = {s: _foot_load(s, t, frame_plates, native_plates, owner, shared_with, feet[s], thr, polys[s],
                           release_distance_m) for s in sides}
    return PlateAssignment(feet=loads, owner=owner, plates=frame_plates)


def _foot_load(side: str, t: Array, plates: list[ForcePlateData], native: list[ForcePlateData],
               owner: NDArray[np.object_],
               shared_with: list[dict[int, list[str]]], markers: Mapping[str, Array], thr: float,
               polys: list[Array | None], release_m: float) -> FootLoad:
    n = t.size
    mine = owner == side  # (plates, frames)
    shared = np.zeros(n, dtype=bool)
    for ip in range(len(plates)):
        for k, who in shared_with[ip].items():
            if side in who:
                shared[k] = True
    if plates:
        f = np.stack([np.where(mine[i][:, None], p.force_n, 0.0) for i, p in enumerate(plates)])
        c = np.stack([np.where(mine[i][:, None], p.cop_m, np.nan) for i, p in enumerate(plates)])
        m = np.stack([np.where(mine[i][:, None], p.free_moment_nm, 0.0) for i, p in enumerate(plates)])
        force, cop, free = combine_wrenches(f, c, m)
        fz_each = np.where(mine, f[..., 2], -np.inf)
        plate_index = np.where(mine.any(axis=0), np.argmax(fz_each, axis=0), -1).astype(np.intp)
        multi = mine.sum(axis=0) >= 2
    else:
        force, cop, free = np.zeros((n, 3)), np.full((n, 3), np.nan), np.zeros((n, 3))
        plate_index = np.full(n, -1, dtype=np.intp)
        multi = np.zeros(n, dtype=bool)
    force[shared] = np.nan
    cop[shared] = np.nan
    free[shared] = np.nan
    contact = np.isfinite(force[:, 2]) & (np.nan_to_num(force[:, 2]) >= thr)
    cop[~contact] = np.nan
    off_foot = np.array([bool(contact[k]) and _distance_to_polygon(cop[k, :2], polys[k]) > release_m
                         for k in range(n)], dtype=bool)
    needed = all(label in markers for label in ("M9", "M3", "M4", "M5", "M6"))
    body = loaded_body(cop, markers) if needed else [""] * n
    samples: dict[int, tuple[Array, Array]] = {}
    bounds = _frame_bounds(t)
    for ip, p in enumerate(native):
        involved = mine[ip] | np.array([side in shared_with[ip].get(k, ()) for k in range(n)])
        if not involved.any():
            continue
        pt = np.asarray(p.time_s, dtype=float)
        frame = np.searchsorted(bounds, pt, side="right") - 1
        inside = (frame >= 0) & (frame < n)
        fr = np.clip(frame, 0, n - 1)
        fz = np.where(inside & mine[ip][fr], p.force_n[:, 2], 0.0)
        fz[inside & involved[fr] & ~mine[ip][fr]] = np.nan
        samples[ip] = (pt.copy(), fz)
    return FootLoad(side=side, time_s=t.copy(), force_n=force, cop_m=cop, free_moment_nm=free, body=body,
                    contact=contact, plate_index=plate_index,
                    flags={"shared": shared, "multi_plate": multi, "cop_off_foot": off_foot},
                    plate_samples=samples)
