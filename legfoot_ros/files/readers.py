"""What the trial file readers share: file and unit checks, the vertical axis, plates in the lab.

Every reader returns a :class:`~legfoot_ros.core.trial.Trial` in SI units in a right-handed,
Z-up lab frame. How the vertical is found (``vertical_axis="auto"``), in this order:

1. force plates with corners: the normal of the plates' corner plane gives the axis; the side
   of the plates on which the markers are gives "up";
2. a file parameter (C3D ``POINT:Y_SCREEN``, the axis drawn upwards on screen);
3. plates without corners (OpenSim .mot): the direction of the loaded ground reaction force
   (the ground pushes the foot up);
4. the markers alone: the progression axis (largest travel of the marker cloud over the trial)
   is set aside and the vertical is the remaining axis with the largest spread of the markers
   within a frame (a standing or walking body is taller than it is wide or deep); "up" is the
   side of positive coordinates (labs put the origin on the floor).

``vertical_axis="x"|"y"|"z"`` forces the axis (the sign still comes from the cues above);
``"+y"``/``"-y"`` etc. force the sign too. A file whose vertical is not +z is rotated:
``p_lab = R^T p_file`` with ``Trial.lab_to_file = R``; the lab x axis is the first file axis
that is not the vertical (so OpenSim's X-forward, Y-up files give lab x = file x, lab y =
-file z, lab z = file y).

Plate samples whose vertical ground reaction force is below :data:`COP_MIN_VERTICAL_FORCE_N`
have a NaN centre of pressure and a zero free moment. This is only the reader's guard against
dividing noise by noise: the contact threshold proper is a later stage's decision, and the
force itself is kept as measured at every sample.
"""

from __future__ import annotations

import warnings
from contextlib import contextmanager
from os import PathLike
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from legfoot_ros.core.trial import Array, ForcePlateData, Trial

from legfoot_ros.files.errors import ImplausibleUnitsError, MissingFileError, MissingItemError, TrialFileError, UnknownFormatError

COP_MIN_VERTICAL_FORCE_N = 10.0
"""Below this vertical ground reaction force (N) a reader leaves the COP NaN (and the free
moment zero). Small on purpose: a guard against noise, not the contact threshold."""

AXIS_NAMES = "xyz"


@contextmanager
def quiet_nan() -> Iterator[None]:
    """Silence numpy's warnings about all-NaN slices and divisions by zero (handled by hand)."""
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


def nanmedian(a: Array, axis: int | None = None) -> Array | float:
    """``np.nanmedian`` (the same values, NaN for an all-NaN slice, no warning) by one sort along
    ``axis`` (NaNs sort last) instead of numpy's masked-array path, which is several times slower
    on (frames, markers, 3) marker arrays; over the whole array by one partition."""
    a = np.asarray(a, dtype=float)
    if axis is None:  # one partition at the middle (np.median partitions twice, ~6x slower)
        v = a[~np.isnan(a)]
        n = v.size
        if n == 0:
            return float("nan")
        k = n // 2
        part = np.partition(v, k)
        return float(part[k]) if n % 2 else float((part[:k].max() + part[k]) / 2)
    s = np.sort(np.moveaxis(a, axis, -1), axis=-1)
    m = s.shape[-1]
    n = m - np.count_nonzero(np.isnan(s), axis=-1)
    lo = np.take_along_axis(s, np.maximum((n - 1) // 2, 0)[..., None], axis=-1)[..., 0]
    hi = np.take_along_axis(s, np.minimum(n // 2, m - 1)[..., None], axis=-1)[..., 0]
    with np.errstate(all="ignore"):
        return np.where(n > 0, (lo + hi) / 2, np.nan)


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------

def check_file(path: str | PathLike) -> Path:
    """``path`` as a Path, or :class:`MissingFileError` if it is not an existing file."""
    p = Path(path)
    if not p.exists():
        raise MissingFileError(p)
    if not p.is_file():
        raise MissingFileError(p, got="a directory" if p.is_dir() else "not a regular file")
    return p


def read_text_lines(path: Path) -> list[str]:
    """The file's lines (UTF-8, with or without BOM; Latin-1 as a fallback), without line ends."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise TrialFileError(path, "file", "a readable file", f"{type(exc).__name__}: {exc}") from exc
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    if "\x00" in text:
        raise UnknownFormatError(path, "content", "a text file", "binary data (NUL bytes)")
    return text.splitlines()


def select_markers(path: Path, labels: list[str], positions: Array,
                   wanted: Sequence[str] | None) -> tuple[list[str], Array]:
    """Keep only the ``wanted`` markers, in that order; :class:`MissingItemError` names those
    the file lacks."""
    if wanted is None:
        return labels, positions
    if isinstance(wanted, str):
        wanted = [wanted]
    index = {}
    for i, label in enumerate(labels):
        index.setdefault(label, i)
    missing = [w for w in wanted if w not in index]
    if missing:
        item = (f"marker {missing[0]!r}" if len(missing) == 1
                else "markers " + ", ".join(repr(m) for m in missing))
        raise MissingItemError(path, item, f"among the file's {len(labels)} marker labels", "absent")
    cols = [index[w] for w in wanted]
    return list(wanted), positions[:, cols, :]


# --------------------------------------------------------------------------------------------
# Vertical axis and the lab frame
# --------------------------------------------------------------------------------------------

def parse_vertical_axis(spec: str, path: str | PathLike = "<argument>") -> tuple[int | None, int | None]:
    """``"auto"`` → (None, None); ``"y"`` → (1, None); ``"-z"`` → (2, -1)."""
    if not isinstance(spec, str):
        raise TrialFileError(path, "argument vertical_axis", "'auto', 'x', 'y', 'z' (optionally signed)",
                             repr(spec))
    s = spec.strip().lower()
    if s == "auto":
        return None, None
    sign = None
    if s[:1] in "+-" and len(s) == 2:
        sign = 1 if s[0] == "+" else -1
        s = s[1:]
    if s not in ("x", "y", "z"):
        raise TrialFileError(path, "argument vertical_axis", "'auto', 'x', 'y', 'z' (optionally signed)",
                             repr(spec))
    return AXIS_NAMES.index(s), sign


def lab_to_file_rotation(axis: int, sign: int) -> Array:
    """R with ``p_file = R p_lab`` for a file whose up direction is ``sign`` times file axis
    ``axis``: lab z = up, lab x = the first file axis that is not the vertical, lab y = z × x."""
    e = np.eye(3)
    z = sign * e[axis]
    x = e[1] if axis == 0 else e[0]
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def axis_label(axis: int, sign: int) -> str:
    return ("+" if sign > 0 else "-") + AXIS_NAMES[axis]


def plate_frame(corners: Array) -> tuple[Array, Array]:
    """Rotation (columns: plate x, y, z in the file/lab frame) and centre of a plate from its
    corners in C3D order (1: +x+y, 2: -x+y, 3: -x-y, 4: +x-y of the plate frame): x along
    corner1 - corner2, y along corner1 - corner4 (made orthogonal), z = x × y. For the usual
    corner order of a floor plate z points down, as the plates' own frames do."""
    c = np.asarray(corners, dtype=float)
    x = c[0] - c[1]
    y = c[0] - c[3]
    z = np.cross(x, y)
    y = np.cross(z, x)
    rot = np.column_stack([x / np.linalg.norm(x), y / np.linalg.norm(y), z / np.linalg.norm(z)])
    return rot, c.mean(axis=0)


def corners_vertical_cue(corners_list: Sequence[Array]) -> tuple[int, Array, list[str]] | None:
    """(axis, mean unit normal, notes) from the plates' corner planes, or None without usable
    corners."""
    normals = []
    for c in corners_list:
        c = np.asarray(c, dtype=float)
        if c.shape != (4, 3) or not np.all(np.isfinite(c)):
            continue
        n = np.cross(c[0] - c[2], c[1] - c[3])  # diagonals: robust to corner order
        norm = np.linalg.norm(n)
        if norm > 0:
            normals.append(n / norm)
    if not normals:
        return None
    axes = [int(np.argmax(np.abs(n))) for n in normals]
    axis = max(set(axes), key=axes.count)
    notes = []
    if len(set(axes)) > 1:
        notes.append(f"plate corner planes disagree on the vertical axis ({[AXIS_NAMES[a] for a in axes]}); "
                     f"took the majority {AXIS_NAMES[axis]}")
    aligned = [n if n[axis] > 0 else -n for n in normals]
    mean = np.mean(aligned, axis=0)
    return axis, mean / np.linalg.norm(mean), notes


def markers_vertical_cue(positions_m: Array, reference: Array | None = None) -> tuple[int, int] | None:
    """(axis, sign) from the marker cloud (see the module docstring), or None without markers.
    ``reference``: the :func:`marker_reference` of ``positions_m`` when already computed (it
    gives the sign when every frame counts)."""
    p = np.asarray(positions_m, dtype=float)
    if p.ndim != 3 or p.size == 0 or p.shape[2] != 3:
        return None
    finite = np.isfinite(p)
    finite = finite[..., 0] & finite[..., 1] & finite[..., 2]
    frames = np.count_nonzero(finite, axis=1) >= 2
    if not frames.any():
        return None
    seen = ~np.isnan(p).all(axis=0).all(axis=1)  # markers never seen change no median, max or min
    q = p[frames] if not frames.all() else p
    q = np.ascontiguousarray(q.transpose(2, 0, 1)[:, :, seen] if not seen.all()
                             else q.transpose(2, 0, 1))  # (3, frames, markers): reduce contiguously
    with quiet_nan():
        spread = nanmedian(np.fmax.reduce(q, axis=2) - np.fmin.reduce(q, axis=2), axis=1)
        centroid = nanmedian(q, axis=2)  # (3, frames): per-frame median of the markers
        travel = np.fmax.reduce(centroid, axis=1) - np.fmin.reduce(centroid, axis=1)
        candidates = [0, 1, 2]
        order = np.argsort(travel)[::-1]
        if travel[order[0]] > 0.5 and travel[order[0]] > 1.5 * travel[order[1]]:
            candidates.remove(int(order[0]))
        axis = max(candidates, key=lambda a: spread[a])
        median = reference[axis] if reference is not None and frames.all() else nanmedian(q[axis])
    return axis, (1 if median >= 0 else -1)


def force_vertical_cue(forces: Sequence[Array], minimum_n: float = 50.0) -> tuple[int, int] | None:
    """(axis, sign) from ground-on-foot forces: the mean direction of the loaded samples."""
    loaded = [f[np.linalg.norm(f, axis=1) > minimum_n] for f in forces if f.size]
    loaded = [f for f in loaded if len(f)]
    if not loaded:
        return None
    mean = np.mean(np.concatenate(loaded), axis=0)
    axis = int(np.argmax(np.abs(mean)))
    return axis, (1 if mean[axis] > 0 else -1)


def resolve_vertical(spec: str, path: str | PathLike, *, positions_m: Array | None = None,
                     plate_corners_m: Sequence[Array] = (), parameter_hint: tuple[int, int, str] | None = None,
                     ground_forces: Sequence[Array] = (),
                     marker_median: Array | None = None) -> tuple[Array, list[str]]:
    """The lab_to_file rotation R of a file and notes saying how its vertical was found.

    ``positions_m`` markers (frames, markers, 3) in the file frame, m; ``plate_corners_m`` the
    plates' corners in the file frame, m; ``parameter_hint`` (axis, sign, what) from a file
    parameter; ``ground_forces`` ground-on-foot forces in the file frame (plates without corners);
    ``marker_median`` the :func:`marker_reference` of ``positions_m`` if the caller has it.
    """
    want_axis, want_sign = parse_vertical_axis(spec, path)
    plate_cue = corners_vertical_cue(plate_corners_m) if len(plate_corners_m) else None
    marker_cue = markers_vertical_cue(positions_m, marker_median) if positions_m is not None else None
    force_cue = force_vertical_cue(ground_forces) if len(ground_forces) else None
    notes: list[str] = []
    axis_how = sign_how = None
    axis = sign = None

    if want_axis is not None:
        axis, axis_how = want_axis, "given by the caller"
    elif plate_cue is not None:
        axis, axis_how = plate_cue[0], "the force plates' corner planes"
        notes.extend(plate_cue[2])
    elif parameter_hint is not None:
        axis, axis_how = parameter_hint[0], parameter_hint[2]
    elif force_cue is not None:
        axis, axis_how = force_cue[0], "the direction of the loaded ground reaction force"
    elif marker_cue is not None:
        axis, axis_how = marker_cue[0], "the marker cloud (largest spread within a frame, progression axis set aside)"
    else:
        axis, axis_how = 2, "nothing to tell (no plates, parameter or markers): assumed"

    if want_sign is not None:
        sign, sign_how = want_sign, "given by the caller"
    elif plate_cue is not None and plate_cue[0] == axis and positions_m is not None and marker_cue is not None:
        level = float(np.mean([np.mean(np.asarray(c)[:, axis]) for c in plate_corners_m
                               if np.all(np.isfinite(c))]))
        median = (marker_median[axis] if marker_median is not None
                  else nanmedian(np.asarray(positions_m, dtype=float)[..., axis]))
        sign, sign_how = (1 if median >= level else -1), "the markers' side of the plates"
    elif parameter_hint is not None and parameter_hint[0] == axis:
        sign, sign_how = parameter_hint[1], parameter_hint[2]
    elif force_cue is not None and force_cue[0] == axis:
        sign, sign_how = force_cue[1], "the ground reaction force pushing up"
    elif marker_cue is not None and marker_cue[0] == axis:
        sign, sign_how = marker_cue[1], "the markers' coordinates being positive (origin on the floor)"
    else:
        sign, sign_how = 1, "nothing to tell: assumed positive"

    rot = lab_to_file_rotation(axis, sign)
    how = axis_how if sign_how == axis_how else f"{axis_how}; up side from {sign_how}"
    if axis == 2 and sign == 1:
        notes.append(f"vertical axis: file +z (from {how}); no rotation")
    else:
        notes.append(f"vertical axis: file {axis_label(axis, sign)} (from {how}); rotated to Z-up: "
                     f"p_lab = R^T p_file, lab_to_file R = {np.rint(rot).astype(int).tolist()}")
    if marker_cue is not None and want_axis is None and (marker_cue[0] != axis):
        notes.append(f"the marker cloud alone would suggest {axis_label(*marker_cue)} as up")
    return rot, notes


def detect_vertical_axis(trial: Trial) -> tuple[str, int, str]:
    """The vertical of a Trial as it stands (after a reader's conversion it should be ('z', +1)):
    (axis letter, sign, what told)."""
    corners = [pl.corners_m for pl in trial.plates if np.all(np.isfinite(pl.corners_m))]
    cue = corners_vertical_cue(corners) if corners else None
    positions = trial.markers.positions_m
    if cue is not None:
        axis = cue[0]
        level = float(np.mean([c[:, axis].mean() for c in corners]))
        with quiet_nan():
            median = float(np.nanmedian(positions[..., axis])) if positions.size else np.nan
        sign = 1 if not np.isfinite(median) or median >= level else -1
        return AXIS_NAMES[axis], sign, "plates"
    fcue = force_vertical_cue([pl.force_n for pl in trial.plates])
    if fcue is not None:
        return AXIS_NAMES[fcue[0]], fcue[1], "forces"
    mcue = markers_vertical_cue(positions)
    if mcue is not None:
        return AXIS_NAMES[mcue[0]], mcue[1], "markers"
    return "z", 1, "nothing"


# --------------------------------------------------------------------------------------------
# Plates
# --------------------------------------------------------------------------------------------

def marker_reference(positions_m: Array | None) -> Array | None:
    """The median marker position (each coordinate over every frame and marker, NaNs left out),
    or None without a finite marker sample: what :func:`plate_up` compares a plate with."""
    if positions_m is None:
        return None
    p = np.asarray(positions_m, dtype=float).reshape(-1, 3)
    if not np.isfinite(p).any():
        return None
    return np.array([nanmedian(p[:, k]) for k in range(3)])


def plate_up(rot_plate: Array, centre: Array, positions_m: Array | None, fallback_up: Array, *,
             reference: Array | None = None) -> Array:
    """The unit normal of a plate's surface pointing out of the plate, towards the subject: the
    side of the markers (median position) when there are markers, else the side of
    ``fallback_up``. Independent of the lab's vertical, so a wrong vertical_axis cannot flip
    the force. ``reference``: the markers' :func:`marker_reference`, when already computed
    (then ``positions_m`` is not used)."""
    n = -np.asarray(rot_plate, dtype=float)[:, 2]
    if reference is None:
        reference = marker_reference(positions_m)
    side = reference - centre if reference is not None else None
    side = side if side is not None and np.all(np.isfinite(side)) else fallback_up
    return n if float(n @ side) >= 0 else -n


def ground_on_foot_sign(force_file: Array, up_file: Array,
                        threshold_n: float = COP_MIN_VERTICAL_FORCE_N) -> int | None:
    """+1 if the loaded samples of ``force_file`` push along ``up_file`` (the plate's outward
    normal: it is the ground's force on the foot), -1 if they push against it (the foot's force
    on the plate), None if the plate is never loaded."""
    v = force_file @ up_file
    loaded = np.abs(v) >= threshold_n
    if not loaded.any():
        return None
    return 1 if float(np.sum(v[loaded])) >= 0 else -1


def plate_in_lab(name: str, rate_hz: float, time_s: Array, force_file: Array, cop_file: Array,
                 free_moment_file: Array, corners_file: Array, lab_to_file: Array,
                 threshold_n: float = COP_MIN_VERTICAL_FORCE_N) -> ForcePlateData:
    """A ForcePlateData in the Z-up lab frame from ground-on-foot quantities in the file frame
    (SI): rotates, sets the COP NaN and the free moment zero below ``threshold_n`` vertical."""
    r = np.asarray(lab_to_file, dtype=float)
    force = np.asarray(force_file, dtype=float) @ r
    cop = np.asarray(cop_file, dtype=float) @ r
    moment = np.asarray(free_moment_file, dtype=float) @ r
    corners = np.asarray(corners_file, dtype=float) @ r
    unloaded = ~(force[:, 2] >= threshold_n)
    cop = cop.copy()
    cop[unloaded] = np.nan
    moment = np.where(unloaded[:, None], 0.0, moment)
    moment[~np.isfinite(moment)] = 0.0
    return ForcePlateData(name=name, rate_hz=float(rate_hz), time_s=np.asarray(time_s, dtype=float),
                          force_n=force, cop_m=cop, free_moment_nm=moment, corners_m=corners)


def length_unit_scale(unit: str) -> float | None:
    """Metres per unit for 'mm', 'cm', 'm' (case-insensitive), else None."""
    return {"mm": 1e-3, "millimeter": 1e-3, "millimeters": 1e-3, "millimetre": 1e-3, "millimetres": 1e-3,
            "cm": 1e-2, "m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0}.get(
        unit.strip().lower())


MARKER_UNITS = ("mm", "cm", "m")
"""The length units a marker file may state, and that ``marker_units=`` (``--marker-units``) may give."""

MARKER_SPAN_RANGE_M = (0.01, 10.0)
"""Plausible extent (m) of one frame's markers: the diagonal of their bounding box, median over
the frames with two markers or more. From a 1 cm cluster to a whole body and a far reference marker: a foot alone
spans ~0.1-0.3 m, a lower-limb set ~1 m. Millimetres read as metres span hundreds of 'metres',
metres read as millimetres a few millimetres."""

EXTENT_FRAMES = 200
"""Frames (at least, evenly spread) over which :func:`marker_extent_m` takes its median."""

MARKER_COORDINATE_MAX_M = 100.0
"""With no frame of two markers: the median coordinate magnitude (m) must not exceed this."""


def marker_extent_m(positions_m: Array) -> tuple[str, float] | None:
    """('span', median per-frame bounding-box diagonal, m) over the frames with >= 2 finite
    markers (every k-th frame of a long trial, see :data:`EXTENT_FRAMES`), else ('coordinates',
    median |coordinate|, m) over the finite samples, else None."""
    p = np.asarray(positions_m, dtype=float)
    if p.ndim != 3 or p.size == 0:
        return None
    p = p[::max(1, len(p) // EXTENT_FRAMES)]  # a median over ~200 evenly spread frames is as good
    with quiet_nan():
        q = np.ascontiguousarray(p.transpose(2, 0, 1))  # (3, frames, markers): reduce contiguously
        frames = np.count_nonzero(np.isfinite(q).all(axis=0), axis=1) >= 2
        if frames.any():
            q = q[:, frames]
            extent = np.fmax.reduce(q, axis=2) - np.fmin.reduce(q, axis=2)  # NaNs left out
            return "span", float(nanmedian(np.sqrt(np.sum(extent * extent, axis=0))))
        v = np.abs(p[np.isfinite(p)])
    return ("coordinates", float(nanmedian(v))) if v.size else None


MARKER_SPACING_MIN_M = 0.015
"""Smallest plausible spacing (m) of a frame's markers: the median distance from each marker to
its nearest neighbour, median over the frames (:func:`marker_spacing_m`). Markers are balls of 6
to 25 mm stuck on the skin apart from each other; the shared trials' sets lie 4 to 11 cm apart. A
set in cm read as mm lies 4 to 11 mm apart while still spanning 0.15-0.25 m like a leg, so the
span alone does not see it."""

SPACING_MARKERS_MAX = 400
"""Markers of a frame (at most, the first ones) over which :func:`marker_spacing_m` looks for
nearest neighbours."""

SPACING_FRAMES = 24
"""Frames (at most, evenly spread) over which :func:`marker_spacing_m` takes its median: a frame
costs a markers x markers distance table (321 points of a C3D with model outputs: 4 ms), and a
marker set's spacing does not change during a trial the way its extent may."""


def marker_spacing_m(positions_m: Array) -> float | None:
    """The median over the frames (at most :data:`SPACING_FRAMES`, evenly spread) of the median
    distance (m) from each finite marker to its nearest neighbour, over the frames with 3 or more
    finite markers and a non-zero distance; None without such frames. Markers at one position
    (virtual points stored twice) are counted once."""
    p = np.asarray(positions_m, dtype=float)
    if p.ndim != 3 or p.size == 0:
        return None
    p = p[np.unique(np.linspace(0, len(p) - 1, min(len(p), SPACING_FRAMES)).round().astype(int)), :SPACING_MARKERS_MAX]
    found = []
    with quiet_nan():
        for frame in p:
            q = np.unique(frame[np.isfinite(frame).all(axis=1)], axis=0)
            if len(q) < 3:
                continue
            d = q[:, None, :] - q[None, :, :]
            d2 = np.einsum("ijk,ijk->ij", d, d)
            np.fill_diagonal(d2, np.inf)
            found.append(float(np.sqrt(np.median(d2.min(axis=1)))))
    return float(np.median(found)) if found else None


def check_marker_units(path: str | PathLike, field: str, stated: str, positions_m: Array) -> None:
    """Refuse a marker unit the data contradict: ``positions_m`` (frames, markers, 3) are the
    markers converted with the ``stated`` unit of the file's ``field`` (e.g. 'field POINT:UNITS',
    'field Units (line 3)', 'format (QTM TSV: mm)'). Their extent (:func:`marker_extent_m`) must
    lie in :data:`MARKER_SPAN_RANGE_M` (or the coordinates within :data:`MARKER_COORDINATE_MAX_M`),
    and their spacing (:func:`marker_spacing_m`) be at least :data:`MARKER_SPACING_MIN_M` (cm read
    as mm spans like a leg but lies mm apart), else :class:`ImplausibleUnitsError` says what the
    data look like. The one unit rule of every
    file reader; ``marker_units=`` (``--marker-units``) replaces the stated unit and skips it."""
    found = marker_extent_m(positions_m)
    if found is None:
        return
    kind, value = found
    scale = length_unit_scale(stated) or 1.0
    lo, hi = MARKER_SPAN_RANGE_M if kind == "span" else (0.0, MARKER_COORDINATE_MAX_M)
    if lo <= value <= hi:
        if kind == "span":
            _check_marker_spacing(path, field, stated, positions_m, value)
        return
    raw = value / scale  # the same extent in the file's numbers
    fits = [u for u in MARKER_UNITS if lo <= raw * length_unit_scale(u) <= hi and u != stated.strip().lower()]
    best = min(fits, key=lambda u: abs(np.log(raw * length_unit_scale(u)))) if fits else None
    what = ("span" if kind == "span" else "have a median coordinate of")
    got = (f"the markers {what} {value:.4g} m (median over the frames) read as {stated}"
           + (f": the data look like {best}" if best else ""))
    raise ImplausibleUnitsError(
        path, field, f"marker coordinates plausible in {stated} ("
        + (f"a frame's markers spanning {lo:g} to {hi:g} m" if kind == "span" else f"coordinates up to {hi:g} m")
        + ")", got, f"give --marker-units {best} if they are" if best else "give --marker-units to state the unit")


def _check_marker_spacing(path: str | PathLike, field: str, stated: str, positions_m: Array, span_m: float) -> None:
    """The second half of :func:`check_marker_units`: markers spanning a plausible extent must also
    lie :data:`MARKER_SPACING_MIN_M` apart (cm read as mm passes the span test)."""
    spacing = marker_spacing_m(positions_m)
    if spacing is None or spacing >= MARKER_SPACING_MIN_M:
        return
    scale = length_unit_scale(stated) or 1.0
    fits = [u for u in MARKER_UNITS if u != stated.strip().lower()
            and spacing / scale * length_unit_scale(u) >= MARKER_SPACING_MIN_M  # type: ignore[operator]
            and span_m / scale * length_unit_scale(u) <= MARKER_SPAN_RANGE_M[1]]  # type: ignore[operator]
    best = min(fits, key=lambda u: length_unit_scale(u) or 1.0) if fits else None
    raise ImplausibleUnitsError(
        path, field, f"marker coordinates plausible in {stated} (a frame's markers {MARKER_SPACING_MIN_M * 1e3:g} mm "
        f"or more from their nearest neighbour)",
        f"the markers lie {spacing * 1e3:.3g} mm from their nearest neighbour and span {span_m:.3g} m (medians over "
        f"the frames) read as {stated}" + (f": the data look like {best}" if best else ""),
        f"give --marker-units {best} if they are" if best else "give --marker-units to state the unit")


PLATE_FORCE_MAX_N = 10_000.0
"""Largest plausible median force (N) on a loaded plate: several body weights of a heavy person
landing. A plate in kN read as N stays far below it; N read as kN goes far beyond."""

PLATE_COP_MAX_M = 2.0
"""Largest plausible median distance (m) of the loaded COP from the plate's centre (at least
this, or twice the plate's half diagonal): moments 1000 times too large (N·mm read as N·m) put
the COP tens of metres away."""


def check_plate_units(path: str | PathLike, field: str, plate: str, force_n: Array, cop_m: Array,
                      half_diagonal_m: float, stated: str) -> None:
    """Refuse plate channel units (``field``, e.g. ANALOG:UNITS, saying ``stated``) that the
    loaded samples contradict: the median force of the samples above a fifth of the plate's
    peak beyond :data:`PLATE_FORCE_MAX_N`, or their COP (plate coordinates, origin at the
    surface centre, m) a median beyond :data:`PLATE_COP_MAX_M` from the centre.
    :class:`ImplausibleUnitsError` names the file, the field and the plate. A plate never loaded
    (peak below 50 N) cannot be judged and passes."""
    with quiet_nan():
        f = np.linalg.norm(np.asarray(force_n, dtype=float), axis=1)
        if not np.isfinite(f).any():
            return
        peak = float(np.nanpercentile(f, 99.0))
        if not peak >= 50.0:
            return
        loaded = f >= 0.2 * peak
        typical = float(nanmedian(f[loaded]))
        if typical > PLATE_FORCE_MAX_N:
            raise ImplausibleUnitsError(path, field, f"plate forces plausible in {stated} (a median loaded force up to "
                                        f"{PLATE_FORCE_MAX_N / 1000:g} kN)",
                                        f"{plate} loaded with a median {typical / 1000:.4g} kN: a force unit looks "
                                        f"1000 times too large (N given as kN?)")
        distance = float(nanmedian(np.linalg.norm(np.asarray(cop_m, dtype=float)[loaded, :2], axis=1)))
        limit = max(PLATE_COP_MAX_M, 2.0 * half_diagonal_m)
        if distance > limit:
            raise ImplausibleUnitsError(path, field, f"plate moments plausible in {stated} (the loaded COP within "
                                        f"{limit:g} m of the plate centre)",
                                        f"{plate}'s COP a median {distance:.4g} m from its centre: a moment unit looks "
                                        f"1000 times too large (N·mm given as N·m?)")


def resolve_marker_unit(path: str | PathLike, field: str, stated: str | None, given: str | None,
                        default: str, notes: list[str]) -> tuple[float, str, bool]:
    """(m per unit, unit, check) of a file's markers: the caller's ``given`` unit (a note says it
    replaced the file's; not checked), else the file's ``stated`` one (checked with
    :func:`check_marker_units`), else ``default`` (a note; checked)."""
    if given is not None:
        scale = length_unit_scale(given) if given.strip().lower() in MARKER_UNITS else None
        if scale is None:
            raise TrialFileError(path, "argument marker_units", " or ".join(MARKER_UNITS), repr(given))
        notes.append(f"marker units {given} given by the caller (the file's {field}: {stated or 'absent'}); "
                     f"the unit plausibility check is not applied")
        return scale, given.strip().lower(), False
    if stated:
        scale = length_unit_scale(stated)
        if scale is None:
            raise TrialFileError(path, field, "mm, cm or m", repr(stated))
        notes.append(f"marker units {stated} -> m")
        return scale, stated, True
    notes.append(f"{field} absent: marker units {default} assumed")
    return length_unit_scale(default), default, True


__all__ = ["COP_MIN_VERTICAL_FORCE_N", "detect_vertical_axis", "lab_to_file_rotation",
           "plate_frame", "check_file"]
