"""OpenSim files: marker trajectories (.trc) and external loads / ground reaction forces (.mot).

TRC (``PathFileType 4 (X/Y/Z)``): line 2 names the header values of line 3 (DataRate,
CameraRate, NumFrames, NumMarkers, Units, OrigDataRate, ...); line 4 ``Frame# Time <marker>
'' '' ...``; line 5 ``X1 Y1 Z1 ...``; then one tab-separated row per frame. Units 'mm', 'cm' or
'm' from the header (refused when the markers' extent contradicts it; ``marker_units=``
overrides); empty cells are gaps (NaN). OpenSim models are Y-up: the reader finds the
vertical (see ``readers``) and rotates into the Z-up lab (lab x = file x, lab y = -file z,
lab z = file y for the usual X-forward, Y-up file), recording ``lab_to_file``.

GRF .mot (OpenSim storage): header lines up to ``endheader`` (``nRows``, ``nColumns``,
``inDegrees`` ...), a column row, then whitespace-separated numbers. Plates are named by their
column prefixes: ``<p>force_vx/vy/vz`` (the force that the ground applies to the body, N),
``<p>force_px/py/pz`` (the point of application, the COP, m) and ``<p>torque_x/y/z`` (the free
moment about that point, N·m), e.g. ``ground_force_v*`` / ``1_ground_force_v*`` →
plates 'ground_force' and '1_ground_force'. The torque is kept as the full 3-vector the file
gives (a note says when it has horizontal components). A .mot has no plate corners: they are NaN.
The sampling rate comes from the time column (its values are printed to a few decimals); each
plate's ``time_s`` is the .mot time minus the .trc's first time.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Sequence

import numpy as np

from legfoot_ros.core.trial import Array, ForcePlateData, MarkerData, Trial

from legfoot_ros.files.errors import MissingItemError, TrialFileError, TruncatedFileError, UnknownFormatError
from legfoot_ros.files.readers import (COP_MIN_VERTICAL_FORCE_N, axis_label, check_file, check_marker_units, force_vertical_cue,
                      plate_in_lab, quiet_nan, read_text_lines, resolve_marker_unit, resolve_vertical, select_markers)


@dataclass
class MotData:
    """The plates of a GRF .mot in the Z-up lab (``lab_to_file`` as used), with notes."""

    source: str
    plates: list[ForcePlateData]
    lab_to_file: Array
    start_time_s: float
    rate_hz: float
    notes: list[str] = field(default_factory=list)


def _to_float(path: Path, text: str, where: str) -> float:
    t = text.strip()
    if not t or t.lower() in ("nan", "null", "-nan"):
        return float("nan")
    try:
        return float(t)
    except ValueError:
        raise TrialFileError(path, where, "a number", repr(text)) from None


def _uniform_rate(path: Path, t: Array, what: str) -> float:
    """The sampling rate of a printed time column (rounded to an integer when that is within
    its printing error), checking the spacing is uniform."""
    if len(t) < 2:
        return float("nan")
    span = t[-1] - t[0]
    if not span > 0:
        raise TrialFileError(path, f"{what} time column", "increasing times", f"{t[0]} .. {t[-1]}")
    rate = (len(t) - 1) / span
    if abs(rate - round(rate)) < 1e-3 * rate:
        rate = float(round(rate))
    deviation = np.max(np.abs(t - (t[0] + np.arange(len(t)) / rate)))
    if deviation > 0.5 / rate:
        raise TrialFileError(path, f"{what} time column", f"uniform sampling at {rate:g} Hz",
                             f"a deviation of {deviation:.4g} s")
    return rate


# --------------------------------------------------------------------------------------------
# TRC
# --------------------------------------------------------------------------------------------

def _read_trc_raw(path: Path) -> tuple[list[str], Array, float, float, str, list[str]]:
    """labels, positions (frames, markers, 3) in file units, rate, first time, unit, notes."""
    lines = read_text_lines(path)
    if not lines or not lines[0].startswith("PathFileType"):
        raise UnknownFormatError(path, "line 1", "'PathFileType<TAB>4<TAB>(X/Y/Z)...' (an OpenSim TRC)",
                                 repr(lines[0][:40]) if lines else "an empty file")
    if len(lines) < 5:
        raise TruncatedFileError(path, "TRC header", "5 header lines", f"{len(lines)} lines")
    keys = [k.strip() for k in lines[1].split("\t")]
    values = [v.strip() for v in lines[2].split("\t")]
    header = dict(zip(keys, values))
    notes: list[str] = []
    for k in ("DataRate", "NumFrames", "NumMarkers"):
        if k not in header or not header[k]:
            raise MissingItemError(path, f"field {k} (lines 2-3)", "a value under the name", "absent")
    rate = _to_float(path, header["DataRate"], "field DataRate (line 3)")
    if not rate > 0:
        raise TrialFileError(path, "field DataRate (line 3)", "a positive rate", header["DataRate"])
    try:
        n_frames, n_markers = int(header["NumFrames"]), int(header["NumMarkers"])
    except ValueError:
        raise TrialFileError(path, "fields NumFrames/NumMarkers (line 3)", "integers",
                             f"{header['NumFrames']!r}, {header['NumMarkers']!r}") from None
    unit = header.get("Units", "")
    names_row = lines[3].split("\t")
    if len(names_row) < 2 or names_row[0].strip() != "Frame#":
        raise TrialFileError(path, "line 4", "'Frame#<TAB>Time<TAB>marker names'", repr(lines[3][:40]))
    labels = [c.strip() for c in names_row[2::3]]
    while labels and not labels[-1]:
        labels.pop()
    if len(labels) != n_markers:
        raise TrialFileError(path, "field NumMarkers (line 3)", f"the {len(labels)} names of line 4", n_markers)
    width = 2 + 3 * n_markers
    columns = ["Frame#", "Time"] + [f"{n} {a}" for n in labels for a in "XYZ"]
    rows = []
    for line_no, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        cells = line.split("\t")
        while len(cells) > width and not cells[-1].strip():
            cells = cells[:-1]
        where = f"line {line_no} (frame {len(rows) + 1})"
        if len(cells) < width:
            raise TruncatedFileError(path, where, f"{width} tab-separated values", f"{len(cells)}")
        if len(cells) > width:
            raise TrialFileError(path, where, f"{width} tab-separated values", f"{len(cells)}")
        try:
            rows.append(np.asarray([c if c.strip() else "nan" for c in cells], dtype=float))
        except ValueError:
            for k, c in enumerate(cells):
                _to_float(path, c, f"{where}, column {columns[k]!r}")
            raise
    if len(rows) != n_frames:
        err = TruncatedFileError if len(rows) < n_frames else TrialFileError
        raise err(path, "field NumFrames (line 3)", f"{n_frames} data rows", f"{len(rows)} data rows")
    data = np.array(rows).reshape(len(rows), width) if rows else np.zeros((0, width))
    t0 = float(data[0, 1]) if len(data) else 0.0
    return labels, data[:, 2:].reshape(len(data), n_markers, 3), rate, t0, unit, notes


def read_trc(path: str | PathLike, *, markers: Sequence[str] | None = None, vertical_axis: str = "auto",
             subject: dict[str, float] | None = None, marker_units: str | None = None) -> Trial:
    """Read an OpenSim .trc into a Trial (markers only) in the Z-up lab frame. ``marker_units``:
    'mm', 'cm' or 'm' in place of the header's Units (otherwise checked against the data,
    ``readers.check_marker_units``)."""
    with quiet_nan():
        return _trc_trial(path, markers, vertical_axis, subject, marker_units)[0]


def _trc_trial(path, markers, vertical_axis, subject, marker_units=None) -> tuple[Trial, float]:
    p = check_file(path)
    labels, xyz, rate, t0, unit, notes = _read_trc_raw(p)
    scale, unit, check = resolve_marker_unit(p, "field Units (line 3)", unit, marker_units, "mm", notes)
    xyz = xyz * scale
    if check:
        check_marker_units(p, "field Units (line 3)", unit, xyz)
    labels, xyz = select_markers(p, labels, xyz, markers)
    rot, vnotes = resolve_vertical(vertical_axis, p, positions_m=xyz)
    notes += vnotes
    time_s = np.arange(len(xyz)) / rate
    trial = Trial(source=str(p), markers=MarkerData(labels, xyz @ rot, float(rate), time_s), plates=[],
                  subject=dict(subject or {}), events=[], lab_to_file=rot, notes=notes)
    trial.notes.append(f"first TRC time {t0:g} s is time 0")
    return trial, t0


# --------------------------------------------------------------------------------------------
# MOT
# --------------------------------------------------------------------------------------------

_FORCE_COLUMN = re.compile(r"^(?P<pre>.*?)force_v(?P<ax>[xyz])$")


def read_mot(path: str | PathLike, *, lab_to_file: Array | None = None, vertical_axis: str = "auto",
             time_origin_s: float | None = None,
             cop_threshold_n: float = COP_MIN_VERTICAL_FORCE_N) -> MotData:
    """Read an OpenSim GRF .mot: one ForcePlateData per column prefix, in the Z-up lab.

    ``lab_to_file``: the rotation of the matching .trc (default: found from the forces, which
    push up). ``time_origin_s``: the time that becomes 0 (default: the .mot's first time)."""
    with quiet_nan():
        return _read_mot(path, lab_to_file, vertical_axis, time_origin_s, cop_threshold_n)


def _read_mot(path, lab_to_file, vertical_axis, time_origin_s, cop_threshold_n) -> MotData:
    p = check_file(path)
    lines = read_text_lines(p)
    notes: list[str] = []
    header: dict[str, str] = {}
    end = None
    for i, line in enumerate(lines):
        s = line.strip()
        if s.lower() == "endheader":
            end = i
            break
        if "=" in s:
            k, _, v = s.partition("=")
            header[k.strip()] = v.strip()
    if end is None:
        raise MissingItemError(p, "line 'endheader'", "a header ended by 'endheader' (an OpenSim storage file)",
                               "absent")
    if end + 1 >= len(lines):
        raise TruncatedFileError(p, f"line {end + 2}", "a column-name row after 'endheader'", "end of file")
    columns = lines[end + 1].split()
    col_line = end + 2
    if not columns or columns[0].lower() != "time":
        raise TrialFileError(p, f"line {col_line}", "a column row starting with 'time'", repr(lines[end + 1][:40]))
    width = len(columns)
    if "nColumns" in header and header["nColumns"].isdigit() and int(header["nColumns"]) != width:
        raise TrialFileError(p, "field nColumns", f"the {width} columns of line {col_line}", header["nColumns"])
    rows = []
    for line_no, line in enumerate(lines[end + 2:], start=col_line + 1):
        cells = line.split()
        if not cells:
            continue
        where = f"line {line_no} (row {len(rows) + 1})"
        if len(cells) < width:
            raise TruncatedFileError(p, where, f"{width} values", f"{len(cells)}")
        if len(cells) > width:
            raise TrialFileError(p, where, f"{width} values", f"{len(cells)}")
        try:
            rows.append(np.asarray(cells, dtype=float))
        except ValueError:
            for k, c in enumerate(cells):
                _to_float(p, c, f"{where}, column {columns[k]!r}")
            raise
    if "nRows" in header and header["nRows"].isdigit() and int(header["nRows"]) != len(rows):
        n = int(header["nRows"])
        err = TruncatedFileError if len(rows) < n else TrialFileError
        raise err(p, "field nRows", f"{n} data rows", f"{len(rows)} data rows")
    if not rows:
        raise TruncatedFileError(p, "data", "at least one row", "none")
    data = np.array(rows)
    t = data[:, 0]
    rate = _uniform_rate(p, t, ".mot")
    if "inDegrees" in header:
        notes.append(f"inDegrees={header['inDegrees']} (no angles in a GRF file; ignored)")

    prefixes: list[str] = []
    for c in columns:
        m = _FORCE_COLUMN.match(c)
        if m and m.group("pre") not in prefixes:
            prefixes.append(m.group("pre"))
    if not prefixes:
        raise MissingItemError(p, f"columns '*force_vx/vy/vz' (line {col_line})",
                               "at least one plate's force columns", "none")
    plates_file = []
    for pre in prefixes:
        def col(name: str, required: bool = True):
            if name in columns:
                return data[:, columns.index(name)]
            if required:
                raise MissingItemError(p, f"column {name!r} (line {col_line})", f"plate {pre}force's columns",
                                       "absent")
            return None
        force = np.column_stack([col(f"{pre}force_v{a}") for a in "xyz"])
        cop = np.column_stack([col(f"{pre}force_p{a}") for a in "xyz"])
        torque_cols = [col(f"{pre}torque_{a}", required=False) for a in "xyz"]
        if any(c is None for c in torque_cols):
            torque = np.zeros_like(force)
            notes.append(f"plate {pre}force: no {pre}torque_* columns; free moment 0")
        else:
            torque = np.column_stack(torque_cols)
        plates_file.append((f"{pre}force", force, cop, torque))

    if lab_to_file is None:
        rot, vnotes = resolve_vertical(vertical_axis, p, ground_forces=[f for _, f, _, _ in plates_file])
        notes += vnotes
    else:
        rot = np.asarray(lab_to_file, dtype=float)
        cue = force_vertical_cue([f for _, f, _, _ in plates_file])
        if cue is not None and not np.allclose(rot[:, 2], np.eye(3)[cue[0]] * cue[1]):
            notes.append(f"the forces push along file {axis_label(*cue)}, not along the markers' up "
                         f"{np.round(rot[:, 2], 3).tolist()}")
    origin = t[0] if time_origin_s is None else time_origin_s
    time = (t[0] - origin) + np.arange(len(t)) / rate
    plates = []
    up = rot[:, 2]
    for name, force, cop, torque in plates_file:
        loaded = force @ up >= cop_threshold_n
        horizontal = torque - (torque @ up)[:, None] * up
        if loaded.any() and np.max(np.linalg.norm(horizontal[loaded], axis=1)) > 1e-6:
            notes.append(f"plate {name}: the torque has horizontal components (up to "
                         f"{np.max(np.linalg.norm(horizontal[loaded], axis=1)):.3g} N·m while loaded); kept")
        plates.append(plate_in_lab(name, rate, time, force, cop, torque, np.full((4, 3), np.nan), rot,
                                   cop_threshold_n))
    notes.append(f"GRF .mot: {len(plates)} plates {[pl.name for pl in plates]} at {rate:g} Hz; forces N "
                 f"(ground on body), COP m, torque N·m about the COP; no corners (NaN); COP NaN and free "
                 f"moment 0 below {cop_threshold_n:g} N vertical")
    return MotData(source=str(p), plates=plates, lab_to_file=rot, start_time_s=float(t[0]), rate_hz=rate,
                   notes=notes)


def read_opensim(trc: str | PathLike, mot: str | PathLike | None = None, *, markers: Sequence[str] | None = None,
                 vertical_axis: str = "auto", subject: dict[str, float] | None = None,
                 marker_units: str | None = None) -> Trial:
    """Read a .trc and its GRF .mot (default ``<stem>_grf.mot`` next to it, if present);
    ``marker_units`` as :func:`read_trc`."""
    with quiet_nan():
        trial, t0 = _trc_trial(trc, markers, vertical_axis, subject, marker_units)
    p = Path(trc)
    if mot is None:
        candidate = p.with_name(f"{p.stem}_grf.mot")
        if not candidate.is_file():
            trial.notes.append(f"no GRF file {candidate.name} next to the .trc: no plates")
            return trial
        mot = candidate
    grf = read_mot(mot, lab_to_file=trial.lab_to_file, time_origin_s=t0)
    trial.plates = grf.plates
    trial.notes += [f"{Path(grf.source).name}: {n}" for n in grf.notes]
    return trial


__all__ = ["read_trc", "read_mot", "read_opensim", "MotData"]
