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

import math
import warnings
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Callable, Final, Mapping, Sequence

import numpy as np
from legfoot_ros.core.kernels.compiled import kernel
from numpy.typing import NDArray

from .contact import planted
from .errors import LegfootError
from .trial import ForcePlateData
from .vectors import cross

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
    force = np.asarray(plate.force_n, dtype=float)
    fz = force[:, 2]
    contact = fz >= thr  # False at NaN
    off = np.isfinite(fz) & ~contact
    force = np.where(off[:, None], 0.0, force)
    free = np.where(off[:, None], 0.0, np.asarray(plate.free_moment_nm, dtype=float))
    cop = np.where(contact[:, None], np.asarray(plate.cop_m, dtype=float), np.nan)
    out = replace(plate, time_s=np.array(plate.time_s, dtype=float), force_n=force, cop_m=cop,
                  free_moment_nm=free, corners_m=np.array(plate.corners_m, dtype=float))
    return out, contact


def _frame_bounds(time_s: Array) -> Array:
    """Edges of the frame intervals: midpoints between frames, half a spacing outside the ends."""
    mid = 0.5 * (time_s[1:] + time_s[:-1])
    return np.concatenate(([time_s[0] - (time_s[1] - time_s[0]) / 2], mid,
                           [time_s[-1] + (time_s[-1] - time_s[-2]) / 2]))


@kernel
def _sample_terms(force, cop, free, i, v):
    """Sample i's terms of the box average into ``v`` (16,): [valid, F (3), T (3), Fz p (3),
    p x F (3), F of a loaded sample (3)], F and T finite (0 where unknown), the loaded terms only
    with a finite COP and Fz > 0; all 0 for a sample without a finite force."""
    for j in range(16):
        v[j] = 0.0
    fx, fy, fz = force[i, 0], force[i, 1], force[i, 2]
    if not (np.isfinite(fx) and np.isfinite(fy) and np.isfinite(fz)):
        return
    v[0] = 1.0
    v[1], v[2], v[3] = fx, fy, fz
    for j in range(3):
        if np.isfinite(free[i, j]):
            v[4 + j] = free[i, j]
    px, py, pz = cop[i, 0], cop[i, 1], cop[i, 2]
    if np.isfinite(px) and np.isfinite(py) and np.isfinite(pz) and fz > 0:
        v[7], v[8], v[9] = fz * px, fz * py, fz * pz
        v[10] = py * fz - pz * fy
        v[11] = pz * fx - px * fz
        v[12] = px * fy - py * fx
        v[13], v[14], v[15] = fx, fy, fz


@kernel
def _window_sums(force, cop, free, lo, hi):
    """Sums over the frame windows of the per-sample terms of ``resample_plate``, (frames, 16):
    [valid, F (3), T (3), Fz p (3), p x F (3), F of the loaded samples (3)] with F, T the finite
    force and free moment (0 where unknown) and p, F of the loaded samples (finite COP, Fz > 0;
    0 otherwise). ``lo``/``hi`` per window edge: first sample at/after it, first sample past it;
    a sample lying on an edge counts half to each side. The sums are differences of running
    sums (accumulated in sample order)."""
    ns = force.shape[0]
    c = np.zeros((ns + 1, 16))
    acc = np.zeros(16)
    v = np.zeros(16)
    for i in range(ns):
        _sample_terms(force, cop, free, i, v)
        for j in range(16):
            acc[j] = v[j] if i == 0 else acc[j] + v[j]
            c[i + 1, j] = acc[j]
    nf = lo.size - 1
    out = np.empty((nf, 16))
    for k in range(nf):
        for j in range(16):
            inner = c[lo[k + 1], j] - c[hi[k], j]
            out[k, j] = inner + 0.5 * (c[hi[k], j] - c[lo[k], j]) + 0.5 * (c[hi[k + 1], j] - c[lo[k + 1], j])
    return out


def with_outline(plate: ForcePlateData) -> tuple[ForcePlateData, str]:
    """A plate without corners (e.g. OpenSim .mot) gets the rectangle spanned by its loaded
    centres of pressure plus 5 cm as its outline (for deciding which foot stands on it), at the
    median COP height; returns (the plate, a note saying so, '' when it had corners)."""
    c = np.asarray(plate.corners_m, dtype=float)
    if c.shape == (4, 3) and np.all(np.isfinite(c)):
        return plate, ""
    cop = plate.cop_m[np.all(np.isfinite(plate.cop_m), axis=1)]
    if cop.size == 0:
        lo = hi = np.zeros(3)
    else:
        lo, hi = cop.min(axis=0) - 0.05, cop.max(axis=0) + 0.05
    z = float(np.nanmedian(cop[:, 2])) if cop.size else 0.0
    corners = np.array([[lo[0], lo[1], z], [hi[0], lo[1], z], [hi[0], hi[1], z], [lo[0], hi[1], z]])
    return replace(plate, corners_m=corners), f"plate {plate.name}: no corners in the file; outline = extent of its COP + 5 cm"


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
    mean_f, p, mean_t = box_average(np.asarray(plate.time_s, dtype=float), plate.force_n, plate.cop_m,
                                    plate.free_moment_nm, t)
    rate = float(1.0 / np.median(np.diff(t)))
    return replace(plate, rate_hz=rate, time_s=t.copy(), force_n=mean_f, cop_m=p, free_moment_nm=mean_t,
                   corners_m=np.array(plate.corners_m, dtype=float))


def box_average(sample_time_s: Array, force_n: Array, cop_m: Array, free_moment_nm: Array,
                time_s: Array) -> tuple[Array, Array, Array]:
    """The averages of :func:`resample_plate` (force N, COP m, free moment N·m, each (frames, 3))
    from bare sample arrays, unchecked: for a stream that averages a few samples per frame (the
    live source), where building and checking a ``ForcePlateData`` would cost more than the sums."""
    pt = np.asarray(sample_time_s, dtype=float)
    t = np.asarray(time_s, dtype=float)
    bounds = _frame_bounds(t)
    eps = 1e-6 * float(np.median(np.diff(pt))) if pt.size > 1 else 1e-12
    idx = (np.searchsorted(pt, bounds - eps, side="left"), np.searchsorted(pt, bounds + eps, side="right"))

    sums = _window_sums(np.ascontiguousarray(force_n, dtype=float),
                        np.ascontiguousarray(cop_m, dtype=float),
                        np.ascontiguousarray(free_moment_nm, dtype=float), idx[0], idx[1])
    n, sum_f, sum_t = sums[:, 0], sums[:, 1:4], sums[:, 4:7]
    sum_fzp, sum_pxf, sum_fl = sums[:, 7:10], sums[:, 10:13], sums[:, 13:16]
    sum_fz = sum_fl[:, 2]

    with np.errstate(invalid="ignore", divide="ignore"):
        mean_f = sum_f / n[:, None]
        p = np.where(sum_fz[:, None] > 0, sum_fzp / sum_fz[:, None], np.nan)
        transfer = np.where(sum_fz[:, None] > 0, sum_pxf - cross(np.where(np.isnan(p), 0.0, p), sum_fl), 0.0)
        mean_t = (sum_t + transfer) / n[:, None]
    empty = n <= 0
    mean_f[empty] = np.nan
    mean_t[empty] = np.nan
    p[empty] = np.nan
    return mean_f, p, mean_t

@kernel
def box_average_window(sample_time_s: Array, force_n: Array, cop_m: Array, free_moment_nm: Array,
                       start_s: float, end_s: float, out: Array) -> None:
    """One frame's :func:`box_average` (compiled, for a stream): the samples (sorted times, s)
    averaged over the window [``start_s``, ``end_s``], a sample within 1e-6 of the median sample
    spacing of an edge counting half, as ``box_average`` weighs the samples of a frame window.
    ``out`` (9,): force N, COP m, free moment N·m (NaN without a sample; COP NaN without a
    loaded sample)."""
    ns = sample_time_s.shape[0]
    eps = 1e-12
    if ns > 1:
        eps = 1e-6 * np.median(np.diff(sample_time_s))
    s = np.zeros(16)
    v = np.zeros(16)
    for i in range(ns):
        t = sample_time_s[i]
        if start_s - eps <= t <= start_s + eps or end_s - eps <= t <= end_s + eps:
            w = 0.5
        elif start_s + eps < t < end_s - eps:
            w = 1.0
        else:
            continue
        _sample_terms(force_n, cop_m, free_moment_nm, i, v)
        for j in range(16):
            s[j] += w * v[j]
    n = s[0]
    if n <= 0:
        out[:] = np.nan
        return
    for j in range(3):
        out[j] = s[1 + j] / n
    sfz = s[15]
    if sfz > 0:
        px, py, pz = s[7] / sfz, s[8] / sfz, s[9] / sfz
        out[3], out[4], out[5] = px, py, pz
        # mean free moment + the transfer of the loaded samples' moments to the mean COP
        out[6] = (s[4] + s[10] - (py * s[15] - pz * s[14])) / n
        out[7] = (s[5] + s[11] - (pz * s[13] - px * s[15])) / n
        out[8] = (s[6] + s[12] - (px * s[14] - py * s[13])) / n
    else:
        out[3] = out[4] = out[5] = np.nan
        for j in range(3):
            out[6 + j] = s[4 + j] / n


@kernel
def plate_records_to_lab(records: Array | NDArray[np.float32], length_unit_m: float, plate_rotation: Array,
                         plate_centre_m: Array, in_plate_frame: bool, sign: float, lab_to_file: Array,
                         threshold_n: float, force_n: Array, moment_nm: Array, cop_m: Array,
                         free_moment_nm: Array) -> None:
    """Force-plate records (samples, 9: force N, moment N·m, application point in length units;
    plate frame when ``in_plate_frame``, else the file's lab frame) -> the lab frame (Z up)
    ground-on-foot ``force_n``, ``moment_nm`` (the records' moment, rotated and signed),
    ``cop_m`` (NaN below ``threshold_n`` vertical) and the vertical-to-plate ``free_moment_nm``
    (M - (p - centre) x F projected on the plate normal; 0 below the threshold or unknown),
    each (samples, 3), filled in place. ``plate_rotation``: plate -> file frame (columns: plate
    axes); ``sign`` -1 for records of the force on the plate; ``lab_to_file``: v_lab = v_file @ it.
    The compiled form of ``files.qtm_tsv``'s force conversion with ``readers.plate_in_lab``."""
    r, c0, lab = plate_rotation, plate_centre_m, lab_to_file
    nx, ny, nz = r[0, 2], r[1, 2], r[2, 2]
    f = np.empty(3)
    m = np.empty(3)
    p = np.empty(3)
    for i in range(records.shape[0]):
        for j in range(3):
            f[j] = records[i, j]
            m[j] = records[i, 3 + j]
            p[j] = records[i, 6 + j] * length_unit_m
        if in_plate_frame:
            f0, f1, f2 = f[0], f[1], f[2]
            m0, m1, m2 = m[0], m[1], m[2]
            p0, p1, p2 = p[0], p[1], p[2]
            for j in range(3):
                f[j] = r[j, 0] * f0 + r[j, 1] * f1 + r[j, 2] * f2
                m[j] = r[j, 0] * m0 + r[j, 1] * m1 + r[j, 2] * m2
                p[j] = r[j, 0] * p0 + r[j, 1] * p1 + r[j, 2] * p2 + c0[j]
        dx, dy, dz = p[0] - c0[0], p[1] - c0[1], p[2] - c0[2]
        tx = m[0] - (dy * f[2] - dz * f[1])
        ty = m[1] - (dz * f[0] - dx * f[2])
        tz = m[2] - (dx * f[1] - dy * f[0])
        along = tx * nx + ty * ny + tz * nz
        free0, free1, free2 = along * nx, along * ny, along * nz
        free0 = free0 if np.isfinite(free0) else 0.0
        free1 = free1 if np.isfinite(free1) else 0.0
        free2 = free2 if np.isfinite(free2) else 0.0
        for j in range(3):
            force_n[i, j] = sign * (f[0] * lab[0, j] + f[1] * lab[1, j] + f[2] * lab[2, j])
            moment_nm[i, j] = sign * (m[0] * lab[0, j] + m[1] * lab[1, j] + m[2] * lab[2, j])
            cop_m[i, j] = p[0] * lab[0, j] + p[1] * lab[1, j] + p[2] * lab[2, j]
            free_moment_nm[i, j] = sign * (free0 * lab[0, j] + free1 * lab[1, j] + free2 * lab[2, j])
        if not force_n[i, 2] >= threshold_n:
            for j in range(3):
                cop_m[i, j] = np.nan
                free_moment_nm[i, j] = 0.0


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
#
# Compiled (numba) loops over frames: a sole outline has at most seven vertices and a plate
# four, so per-frame numpy calls would cost far more in overhead than the arithmetic. A
# polygon is stored as a padded (frames, vertices, 2) array and a vertex count per frame
# (0: no polygon, i.e. fewer than three distinct finite points or all of them collinear).


@kernel
def _cross3(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@kernel
def _hulls(points):
    """Counter-clockwise convex hulls (Andrew's monotone chain, collinear points dropped) of
    the finite points of each frame, ``points`` (frames, m, 2): (vertices (frames, m, 2),
    counts (frames,)); count 0 where the hull has fewer than three vertices."""
    n, m = points.shape[0], points.shape[1]
    hull = np.full((n, m, 2), np.nan)
    count = np.zeros(n, dtype=np.int64)
    q = np.empty((m, 2))
    h = np.empty((2 * m + 1, 2))
    for k in range(n):
        c = 0
        for i in range(m):
            x, y = points[k, i, 0], points[k, i, 1]
            if np.isfinite(x) and np.isfinite(y):
                # insertion sort by (x, y)
                j = c - 1
                while j >= 0 and (q[j, 0] > x or (q[j, 0] == x and q[j, 1] > y)):
                    q[j + 1, 0] = q[j, 0]
                    q[j + 1, 1] = q[j, 1]
                    j -= 1
                q[j + 1, 0] = x
                q[j + 1, 1] = y
                c += 1
        if c < 3:
            continue
        u = 1  # drop repeated points
        for i in range(1, c):
            if q[i, 0] != q[u - 1, 0] or q[i, 1] != q[u - 1, 1]:
                q[u, 0] = q[i, 0]
                q[u, 1] = q[i, 1]
                u += 1
        if u < 3:
            continue
        kk = 0
        for i in range(u):  # lower chain
            while kk >= 2 and _cross3(h[kk - 2, 0], h[kk - 2, 1], h[kk - 1, 0], h[kk - 1, 1], q[i, 0], q[i, 1]) <= 0:
                kk -= 1
            h[kk, 0] = q[i, 0]
            h[kk, 1] = q[i, 1]
            kk += 1
        t = kk + 1
        for i in range(u - 2, -1, -1):  # upper chain
            while kk >= t and _cross3(h[kk - 2, 0], h[kk - 2, 1], h[kk - 1, 0], h[kk - 1, 1], q[i, 0], q[i, 1]) <= 0:
                kk -= 1
            h[kk, 0] = q[i, 0]
            h[kk, 1] = q[i, 1]
            kk += 1
        kk -= 1  # the last point repeats the first
        if kk < 3:
            continue
        for i in range(kk):
            hull[k, i, 0] = h[i, 0]
            hull[k, i, 1] = h[i, 1]
        count[k] = kk
    return hull, count


@kernel
def _area(poly, c):
    """Signed area of the polygon poly[:c] (positive counter-clockwise)."""
    s1 = 0.0
    s2 = 0.0
    for i in range(c):
        j = (i + 1) % c
        s1 += poly[i, 0] * poly[j, 1]
        s2 += poly[i, 1] * poly[j, 0]
    return 0.5 * (s1 - s2)


@kernel
def _distances(hull, count, point, frames):
    """Horizontal distance (m) from ``point[k, :2]`` to the convex CCW polygon of frame k,
    for k in ``frames``: 0 inside (or on the edge), NaN without polygon or point."""
    out = np.full(frames.size, np.nan)
    for r in range(frames.size):
        k = frames[r]
        c = count[k]
        px, py = point[k, 0], point[k, 1]
        if c == 0 or not (np.isfinite(px) and np.isfinite(py)):
            continue
        inside = True
        for i in range(c):
            j = (i + 1) % c
            ex, ey = hull[k, j, 0] - hull[k, i, 0], hull[k, j, 1] - hull[k, i, 1]
            wx, wy = px - hull[k, i, 0], py - hull[k, i, 1]
            if ex * wy - ey * wx < 0:
                inside = False
                break
        if inside:
            out[r] = 0.0
            continue
        best = np.inf
        for i in range(c):
            j = (i + 1) % c
            ex, ey = hull[k, j, 0] - hull[k, i, 0], hull[k, j, 1] - hull[k, i, 1]
            wx, wy = px - hull[k, i, 0], py - hull[k, i, 1]
            s = (wx * ex + wy * ey) / (ex * ex + ey * ey)
            s = min(max(s, 0.0), 1.0)
            d = math.hypot(wx - s * ex, wy - s * ey)
            if d < best:
                best = d
        out[r] = best
    return out


@kernel
def _overlaps(hull, count, clipper, frames):
    """Fraction of the area of frame k's convex polygon lying inside the convex CCW polygon
    ``clipper`` (Sutherland-Hodgman clipping), for k in ``frames``; 0 without polygon."""
    out = np.zeros(frames.size)
    nc = clipper.shape[0]
    size = hull.shape[1] * 2 ** nc + 1
    buf_a = np.empty((size, 2))
    buf_b = np.empty((size, 2))
    for r in range(frames.size):
        k = frames[r]
        c = count[k]
        if c == 0:
            continue
        area = _area(hull[k], c)
        if area <= 0:
            continue
        inp, res = buf_a, buf_b
        for i in range(c):
            inp[i, 0] = hull[k, i, 0]
            inp[i, 1] = hull[k, i, 1]
        ni = c
        for e in range(nc):
            if ni == 0:
                break
            ax, ay = clipper[e, 0], clipper[e, 1]
            bx, by = clipper[(e + 1) % nc, 0], clipper[(e + 1) % nc, 1]
            no = 0
            for j in range(ni):
                cx, cy = inp[j, 0], inp[j, 1]
                jp = j - 1 if j > 0 else ni - 1
                qx, qy = inp[jp, 0], inp[jp, 1]
                sc = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
                sp = (bx - ax) * (qy - ay) - (by - ay) * (qx - ax)
                if sc >= 0:
                    if sp < 0:
                        f = sp / (sp - sc)
                        res[no, 0] = qx + (cx - qx) * f
                        res[no, 1] = qy + (cy - qy) * f
                        no += 1
                    res[no, 0] = cx
                    res[no, 1] = cy
                    no += 1
                elif sp >= 0:
                    f = sp / (sp - sc)
                    res[no, 0] = qx + (cx - qx) * f
                    res[no, 1] = qy + (cy - qy) * f
                    no += 1
            inp, res = res, inp
            ni = no
        out[r] = _area(inp, ni) / area if ni >= 3 else 0.0
    return out


def _sole_points(markers: Mapping[str, Array], n: int) -> Array:
    """Horizontal positions (frames, sole markers, 2) of the sole markers, NaN where missing."""
    pts = np.full((n, len(SOLE_MARKERS), 2), np.nan)
    for i, label in enumerate(SOLE_MARKERS):
        if label in markers:
            pts[:, i, :] = np.asarray(markers[label], dtype=float)[:, :2]
    return pts


# --------------------------------------------------------------------------- body under the COP


_BODIES = np.array(["", "rearfoot", "midfoot", "toes"], dtype=object)


def loaded_body(cop: Array, foot_markers: Mapping[str, Array]) -> list[str]:
    """Per frame, the foot body whose sole region holds the COP's horizontal projection
    (``kernels.streaming.loaded_region``, the leg processor's rule, over every frame): along the
    foot's long axis, heel M9 -> M2 (horizontal; the MTP midpoint where M2 is missing), the
    COP's coordinate below the midtarsal point (M5+M6)/2 -> 'rearfoot' (behind the heel
    included), below the MTP point (M3+M4)/2 -> 'midfoot', beyond -> 'toes'. '' where the COP or
    a needed marker is NaN. ``cop`` (frames, 3) m, lab frame.

    Limitation: the anatomical midtarsal and MTP lines are oblique; a COP under the head of the
    first metatarsal (distal of the MTP midpoint) already counts as 'toes'."""
    from .kernels.streaming import loaded_regions
    from .protocol import PROTOCOL_MARKERS

    c = np.asarray(cop, dtype=float)
    if c.ndim != 2 or c.shape[1] != 3:
        raise InvalidFootMarkersError(f"cop: expected shape (frames, 3), got {c.shape}")
    n = c.shape[0]
    _check_markers(foot_markers, n, "foot_markers")
    for label in ("M9", "M3", "M4", "M5", "M6"):
        if label not in foot_markers:
            raise InvalidFootMarkersError(
                f"foot_markers: expected M9, M3, M4, M5, M6 (and M2) for the body regions, missing {label!r}")
    p = np.full((n, len(PROTOCOL_MARKERS), 3), np.nan)
    for i, m in enumerate(PROTOCOL_MARKERS):
        if m in foot_markers:
            p[:, i] = np.asarray(foot_markers[m], dtype=float)
    return _BODIES[loaded_regions(np.ascontiguousarray(c), p)].tolist()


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
    """Per plate index: (time_s, Fz N) at the plate's own rate, unfiltered and not thresholded,
    kept at the samples of frames where that plate is this foot's and at every sample below the
    contact threshold, 0 elsewhere, NaN where shared: the plate events are timed on these
    (finer than the frames; a crossing interpolated between the samples around it)."""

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
    hull, count = _hulls(np.ascontiguousarray(np.asarray(plate.corners_m, dtype=float)[None, :, :2]))
    if count[0] == 0:
        raise InvalidPlateError(f"plate {plate.name!r} corners_m: expected 4 corners spanning an area")
    return np.ascontiguousarray(hull[0, :count[0]])


def _runs(mask: BoolArray) -> list[tuple[int, int]]:
    """(start, stop) of the runs of True in a boolean array (stop exclusive)."""
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _planted(markers: Mapping[str, Array], time_s: Array, height_m: float, speed_m_s: float) -> BoolArray:
    """``contact.planted`` over the sole markers, the floor under each being its lowest height
    in the trial (the whole trial is known here), speeds by central differences."""
    labels = [label for label in SOLE_MARKERS if label in markers]
    if not labels:
        return np.zeros(time_s.size, dtype=bool)
    x = np.stack([np.asarray(markers[label], dtype=float) for label in labels], axis=1)  # (frames, m, 3)
    z = x[:, :, 2]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN markers: never low
        floor = np.nanmin(z, axis=0)
    v = np.gradient(x[:, :, :2], time_s, axis=0)
    return planted(z, np.hypot(v[..., 0], v[..., 1]), floor, speed_m_s, height_m)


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
    ns = len(sides)

    frame_plates = [_at_frames(p, t, thr)[1] for p in plates]
    hulls = [_hulls(_sole_points(feet[s], n)) for s in sides]
    planted = [_planted(feet[s], t, planted_height_m, planted_speed_m_s) for s in sides]

    # owner codes: side index, _shared(ns), _unmatched(ns + 1), unloaded (ns + 2)
    code = np.full((len(plates), n), ns + 2, dtype=np.intp)
    shared_by = np.zeros((len(plates), ns, n), dtype=bool)  # feet that share plate ip at frame k
    for ip, plate in enumerate(frame_plates):
        plate_poly = _plate_polygon(plate)
        fz = plate.force_n[:, 2]
        loaded = np.isfinite(fz) & (fz > 0)
        contact = loaded & (fz >= thr)
        frames = np.flatnonzero(contact)
        if frames.size == 0:
            continue
        cop = np.ascontiguousarray(plate.cop_m, dtype=float)
        dist, on = [], []
        for i in range(ns):
            hull, count = hulls[i]
            d = _distances(hull, count, cop, frames)
            pl = planted[i][frames]
            ov = np.zeros(frames.size)
            if pl.any():
                ov[pl] = _overlaps(hull, count, plate_poly, frames[pl])
            on.append((pl & ((ov >= min_overlap) | (d <= max_cop_distance_m))).tolist())
            dist.append(d.tolist())
        decided = _decide(sides, dist, on, max_cop_distance_m, release_distance_m)
        for start, stop in _runs(loaded):
            lo, hi = np.searchsorted(frames, (start, stop))
            if lo == hi:
                continue
            fr = frames[lo:hi]
            codes, shared_sets = decided(lo, hi)
            code[ip, fr] = codes
            for r, who in shared_sets:
                shared_by[ip, who, fr[r]] = True
            # edge frames below the threshold take the nearest decision of the run
            ks = np.arange(start, stop)[~contact[start:stop]]
            if ks.size:
                pos = np.searchsorted(fr, ks)
                before = fr[np.maximum(pos - 1, 0)]
                after = fr[np.minimum(pos, fr.size - 1)]
                j = np.where((pos > 0) & ((pos == fr.size) | (ks - before <= after - ks)), before, after)
                code[ip, ks] = code[ip, j]
                shared_by[ip][:, ks] = shared_by[ip][:, j]

    labels = np.array(sides + [SHARED, UNMATCHED, ""], dtype=object)
    owner = labels[code]
    loads = {s: _foot_load(s, t, frame_plates, list(plates), code == i, shared_by[:, i, :], feet[s], thr,
                           hulls[i], release_distance_m) for i, s in enumerate(sides)}
    return PlateAssignment(feet=loads, owner=owner, plates=frame_plates)


@kernel
def ownership_step(state: int, dist: Array, on: NDArray[np.bool_], rank: NDArray[np.int64], acquire_m: float,
                   release_m: float, who: NDArray[np.bool_]) -> tuple[int, int]:
    """The plate ownership rule for one contact frame of one plate (see ``PlateOwnership``):
    ``state`` the foot holding the plate (-1 none), ``dist`` (feet,) COP distance to each sole
    outline (m, NaN unknown), ``on`` (feet,) foot on the plate, ``rank`` (feet,) tie-break order.
    Returns (owner code: foot index, feet = shared, feet + 1 = unmatched; the new state) and
    marks the sharing feet in ``who``."""
    ns = dist.shape[0]
    n_on = 0
    for i in range(ns):
        who[i] = on[i]
        if on[i]:
            n_on += 1
    if state >= 0 and not on[state] and not dist[state] > release_m:
        who[state] = True
        n_on += 1
    if n_on >= 2:
        return ns, -1
    for i in range(ns):
        who[i] = False
    if state >= 0 and (not dist[state] > release_m or on[state]):
        return state, state
    best = -1
    for i in range(ns):
        if dist[i] <= acquire_m and (best < 0 or dist[i] < dist[best]
                                     or (dist[i] == dist[best] and rank[i] < rank[best])):
            best = i
    if best >= 0:
        return best, best
    if n_on == 1:
        for i in range(ns):
            if on[i]:
                return i, i
    return ns + 1, -1


class PlateOwnership:
    """Which foot stands on one plate, contact frame by contact frame: the rule of
    ``assign_plates`` and of the leg processor (one implementation, ``ownership_step``).

    Per contact frame, ``dist[i]`` is the horizontal distance (m) from the plate's COP to foot
    i's sole polygon (NaN unknown) and ``on[i]`` says foot i is on the plate (planted, and its
    polygon over the plate or holding the COP within ``acquire_m``). Two feet on the plate ->
    shared; otherwise the foot holding the plate keeps it while the COP stays within
    ``release_m`` of it (or it is still on the plate); failing that the nearest foot within
    ``acquire_m`` (ties by side name), else the only foot on the plate, takes it; else nobody
    (unmatched). Call ``reset`` when the plate is unloaded (a new loaded run starts afresh)."""

    def __init__(self, n_feet: int, acquire_m: float, release_m: float, sides: Sequence[str] = SIDES) -> None:
        self.n_feet = int(n_feet)
        self.acquire_m = float(acquire_m)
        self.release_m = float(release_m)
        self.rank = np.argsort(np.argsort(np.array(list(sides)[:self.n_feet], dtype=object))).astype(np.int64)
        self.state = -1
        self._who = np.zeros(self.n_feet, dtype=np.bool_)

    @property
    def shared_code(self) -> int:
        return self.n_feet

    @property
    def unmatched_code(self) -> int:
        return self.n_feet + 1

    def reset(self) -> None:
        """The plate is unloaded: nobody holds it."""
        self.state = -1

    def step(self, dist: Sequence[float], on: Sequence[bool]) -> tuple[int, list[int]]:
        """Owner code of this contact frame (foot index, ``shared_code`` or ``unmatched_code``)
        and the feet sharing the plate ([] unless shared)."""
        code, self.state = ownership_step(self.state, np.asarray(dist, dtype=float), np.asarray(on, dtype=np.bool_),
                                          self.rank, self.acquire_m, self.release_m, self._who)
        return code, ([i for i in range(self.n_feet) if self._who[i]] if code == self.n_feet else [])


def _decide(sides: list[str], dist: list[list[float]], on: list[list[bool]], acquire_m: float, release_m: float
            ) -> Callable[[int, int], tuple[list[int], list[tuple[int, list[int]]]]]:
    """``PlateOwnership`` over the contact frames of one plate: ``dist[i][r]`` COP distance to
    foot i's polygon and ``on[i][r]`` foot i on the plate at contact frame r. Returns a function
    of a run's contact frames [lo, hi) giving (owner codes per frame, [(r - lo, sharing feet)]);
    the state starts afresh in each run."""
    ns = len(sides)
    owner = PlateOwnership(ns, acquire_m, release_m, sides)

    def run(lo: int, hi: int) -> tuple[list[int], list[tuple[int, list[int]]]]:
        codes: list[int] = []
        shared: list[tuple[int, list[int]]] = []
        owner.reset()
        for r in range(lo, hi):
            code, who = owner.step([dist[i][r] for i in range(ns)], [on[i][r] for i in range(ns)])
            codes.append(code)
            if who:
                shared.append((r - lo, who))
        return codes, shared

    return run


def _foot_load(side: str, t: Array, plates: list[ForcePlateData], native: list[ForcePlateData],
               mine: BoolArray, shared_by: BoolArray, markers: Mapping[str, Array], thr: float,
               hull: tuple[Array, NDArray[np.int64]], release_m: float) -> FootLoad:
    """Load of one foot: ``plates`` at the frames (thresholded), ``native`` the plates as given
    (unfiltered, their own rate, not thresholded: the events' samples), ``mine`` (plates, frames)
    the plates it owns, ``shared_by`` (plates, frames) the plates it shares with the other foot."""
    n = t.size
    shared = shared_by.any(axis=0)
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
    off_foot = np.zeros(n, dtype=bool)
    frames = np.flatnonzero(contact)
    if frames.size:
        off_foot[frames] = _distances(*hull, np.ascontiguousarray(cop), frames) > release_m
    needed = all(label in markers for label in ("M9", "M3", "M4", "M5", "M6"))
    body = loaded_body(cop, markers) if needed else [""] * n
    samples: dict[int, tuple[Array, Array]] = {}
    bounds = _frame_bounds(t)
    for ip, p in enumerate(native):
        involved = mine[ip] | shared_by[ip]
        if not involved.any():
            continue
        pt = np.asarray(p.time_s, dtype=float)
        frame = np.searchsorted(bounds, pt, side="right") - 1
        inside = (frame >= 0) & (frame < n)
        fr = np.clip(frame, 0, n - 1)
        raw = np.asarray(p.force_n[:, 2], dtype=float)
        # this foot's frames as measured; elsewhere the samples below the threshold too (no
        # contact, but the sample before a crossing: the crossing is interpolated on the
        # force itself, not on a force zeroed below the threshold), the others 0
        below = np.isfinite(raw) & (raw < thr)
        fz = np.where(inside & (mine[ip][fr] | below), raw, 0.0)
        fz[inside & involved[fr] & ~mine[ip][fr]] = np.nan
        samples[ip] = (pt.copy(), fz)
    return FootLoad(side=side, time_s=t.copy(), force_n=force, cop_m=cop, free_moment_nm=free, body=body,
                    contact=contact, plate_index=plate_index,
                    flags={"shared": shared, "multi_plate": multi, "cop_off_foot": off_foot},
                    plate_samples=samples)


# --------------------------------------------------------------------------- COP and foot outline


COP_BEHIND_HEEL_M: Final[float] = 0.03
"""A COP more than this far behind the heel marker along the foot's axis is outside the foot, m."""
COP_BEYOND_TOE_M: Final[float] = 0.05
"""... more than this far beyond the toe marker (the COP runs past the marker near toe-off), m."""
COP_BESIDE_AXIS_M: Final[float] = 0.08
"""... or more than this far beside the heel-toe axis (half a foot's width plus margin), m."""


@kernel
def cop_outside_frame(cop: Array, p: Array) -> bool:
    """The COP (3,) lies outside the foot of protocol markers p (13, 3): along the horizontal
    heel M9 -> toe axis (M2, else M1, else the MTP centre) more than ``COP_BEHIND_HEEL_M``
    behind the heel or ``COP_BEYOND_TOE_M`` beyond the toe marker, or more than
    ``COP_BESIDE_AXIS_M`` from that axis. False where the axis or the COP is unknown."""
    if not (np.isfinite(cop[0]) and np.isfinite(cop[1]) and np.isfinite(cop[2])):
        return False
    hx, hy = p[8, 0], p[8, 1]
    if np.isfinite(p[1, 0]) and np.isfinite(p[1, 1]):
        tx, ty = p[1, 0], p[1, 1]
    elif np.isfinite(p[0, 0]) and np.isfinite(p[0, 1]):
        tx, ty = p[0, 0], p[0, 1]
    else:
        tx, ty = 0.5 * (p[2, 0] + p[3, 0]), 0.5 * (p[2, 1] + p[3, 1])
    ax, ay = tx - hx, ty - hy
    length = math.hypot(ax, ay)
    if not (np.isfinite(length) and length > 0.0):
        return False
    ux, uy = ax / length, ay / length
    rx, ry = cop[0] - hx, cop[1] - hy
    along = rx * ux + ry * uy
    across = abs(rx * uy - ry * ux)
    return along < -COP_BEHIND_HEEL_M or along > length + COP_BEYOND_TOE_M or across > COP_BESIDE_AXIS_M
