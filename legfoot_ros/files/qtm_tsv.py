"""Qualisys Track Manager (QTM) TSV exports: a 3D marker file plus one force file per plate.

The thesis exported its trials this way (section 5.2.1). Layout followed (QTM manual, "Motion
data (.tsv)" and "Force data (_f.tsv)"), lenient about optional lines:

3D file (``<stem>.tsv``), header lines ``KEYWORD<TAB>value...``::

    FILE_VERSION 2.0.0 (optional)   NO_OF_FRAMES n   NO_OF_CAMERAS k   NO_OF_MARKERS m
    FREQUENCY f   NO_OF_ANALOG   ANALOG_FREQUENCY   DESCRIPTION   TIME_STAMP   DATA_INCLUDED 3D
    EVENT <name> <frame> <time>  (zero or more)   MARKER_NAMES <m names>
    TRAJECTORY_TYPES ... (optional)   then optionally a column row 'Frame Time <name> X ...'

then one tab-separated row per frame: optional frame number and time, then X Y Z of each
marker in mm (a file without a unit field: refused when the markers' extent contradicts mm,
``marker_units=`` overrides). A gap is written as 0.000 for all three coordinates (or left
empty): read as NaN.

Force file per plate (``<stem>_f_1.tsv``, ``<stem>_f_2.tsv`` ..., or ``<stem>_f.tsv``)::

    NO_OF_SAMPLES   FREQUENCY   TIME_STAMP   FIRST_SAMPLE   DESCRIPTION   DATA_INCLUDED Force
    FORCE_PLATE_TYPE   FORCE_PLATE_MODEL   FORCE_PLATE_NAME
    FORCE_PLATE_CORNER_{POSX_POSY,NEGX_POSY,NEGX_NEGY,POSX_NEGY}_{X,Y,Z}   (lab, mm)
    FORCE_PLATE_LENGTH / _WIDTH / FORCE_PLATE_OFFSET_* ... (optional, not needed)
    [SAMPLE TIME] Force_X Force_Y Force_Z Moment_X Moment_Y Moment_Z COP_X COP_Y COP_Z

in N, N·m and mm. Conventions read (and written by :func:`write_qtm_tsv`):

* QTM exports the force **exerted on the plate** (the subject's action; its 3D view draws the
  opposite). The reader negates force and moment to get the ground's force on the foot. If a
  file's loaded samples then point into the plate (away from the markers), the file held the
  reaction already: the reader keeps it as stored and says so in the notes.
* DESCRIPTION says the coordinate system: "local (force plate) coordinates" (plate axes, z
  down, origin at the plate centre, from the corners) or "world"/"lab"/"global" coordinates
  (lab axes; COP in lab coordinates; the moment taken about the plate centre, the mean of the
  corners). Without either word the data are taken as local (QTM's default); a note says so.
  ``force_coordinates=`` overrides.
* The free moment is the moment about the COP, ``M - (COP - centre) × F``, projected on the
  plate normal (the vertical), so that an offset of the moment's reference point along the
  normal does not leak into it.

Times: markers start at 0 at the first row; a plate's ``time_s`` is its TIME column minus the
3D file's first Time (both start at 0 when either lacks a time column). The 3D DESCRIPTION
field, unused by QTM, carries the subject (``legfoot_ros subject: mass_kg=...; height_m=...``)
when :func:`write_qtm_tsv` wrote the file.
"""

from __future__ import annotations

import datetime as _dt
import re
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Sequence

import numpy as np

from legfoot_ros.core.trial import Array, ForcePlateData, MarkerData, Trial, TrialEvent

from legfoot_ros.files.errors import MissingItemError, TrialFileError, TruncatedFileError, UnknownFormatError
from legfoot_ros.files.readers import (COP_MIN_VERTICAL_FORCE_N, check_file, check_marker_units, ground_on_foot_sign, plate_frame,
                      plate_in_lab, plate_up, quiet_nan, read_text_lines, resolve_marker_unit, resolve_vertical,
                      select_markers)

FORCE_COLUMNS = ("Force_X", "Force_Y", "Force_Z", "Moment_X", "Moment_Y", "Moment_Z", "COP_X", "COP_Y", "COP_Z")
CORNER_NAMES = ("POSX_POSY", "NEGX_POSY", "NEGX_NEGY", "POSX_NEGY")  # C3D corner order 1..4
CORNER_KEYS = tuple(f"FORCE_PLATE_CORNER_{c}_{a}" for c in CORNER_NAMES for a in "XYZ")

# Printed precision of write_qtm_tsv (decimals): mm, N, N·m, s.
MARKER_DECIMALS = 3
FORCE_DECIMALS = 3
MOMENT_DECIMALS = 4
COP_DECIMALS = 3
TIME_DECIMALS = 6

KNOWN_CONTEXTS = ("Left", "Right", "General", "Invalid")
_KEYWORD = re.compile(r"^[A-Z][A-Z0-9_]*$")
_SUBJECT_KEY = re.compile(r"([a-z_]+_(?:kg|m))\s*=\s*([-+0-9.eE]+)")


@dataclass
class _Parsed:
    fields: dict[str, list[str]] = field(default_factory=dict)
    field_lines: dict[str, int] = field(default_factory=dict)
    events: list[tuple[list[str], int]] = field(default_factory=list)
    columns: list[str] | None = None
    column_line: int | None = None
    rows: list[tuple[int, str]] = field(default_factory=list)
    """(line number, line) of each data row: split into cells only when its numbers are read
    (a 10-minute 300 Hz trial's rows as lists of cell strings took ~700 MB)."""


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def _parse(path: Path, is_column_row) -> _Parsed:
    """Split a QTM TSV into header fields, EVENT lines, an optional column row and data rows
    (line numbers are 1-based)."""
    out = _Parsed()
    lines = read_text_lines(path)
    in_data = False
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        if in_data:
            out.rows.append((n, line))
            continue
        cells = line.split("\t")
        first = cells[0].strip()
        if not in_data:
            if out.columns is None and is_column_row(cells):
                out.columns = [c.strip() for c in cells]
                out.column_line = n
                in_data = True
                continue
            if _KEYWORD.match(first) and not _is_number(first):
                if first == "EVENT":
                    out.events.append((cells[1:], n))
                else:
                    out.fields[first] = cells[1:]
                    out.field_lines[first] = n
                continue
            in_data = True
        out.rows.append((n, line))
    return out


def _field(path: Path, parsed: _Parsed, key: str, *, required: bool = True, kind=float):
    if key not in parsed.fields:
        if required:
            raise MissingItemError(path, f"field {key}", "a header line '" + key + "<TAB>value'", "absent")
        return None
    values = [v.strip() for v in parsed.fields[key]]
    text = values[0] if values else ""
    try:
        return kind(text)
    except ValueError:
        raise TrialFileError(path, f"field {key} (line {parsed.field_lines[key]})",
                             "an integer" if kind is int else "a number", repr(text)) from None


def _numeric_rows(path: Path, parsed: _Parsed, width: int, names: Sequence[str], what: str) -> Array:
    """(rows, width) floats; empty / NaN / NULL cells → NaN. Errors name the line and column."""
    data = np.empty((len(parsed.rows), width))
    for r, (line_no, line) in enumerate(parsed.rows):
        cells = line.split("\t")
        while len(cells) > width and not cells[-1].strip():
            cells = cells[:-1]
        where = f"line {line_no} ({what} {r + 1})"
        if len(cells) < width:
            raise TruncatedFileError(path, where, f"{width} tab-separated values", f"{len(cells)}")
        if len(cells) > width:
            raise TrialFileError(path, where, f"{width} tab-separated values", f"{len(cells)}")
        clean = [c if c.strip() and c.strip().lower() not in ("null", "nan", "-nan") else "nan" for c in cells]
        try:
            data[r] = np.asarray(clean, dtype=float)
        except ValueError:
            for k, c in enumerate(clean):
                if not _is_number(c):
                    raise TrialFileError(path, f"{where}, column {names[k]!r}", "a number", repr(cells[k])) from None
            raise
    return data


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------

def find_force_files(marker_tsv: str | PathLike) -> list[Path]:
    """QTM's force files next to a 3D TSV: ``<stem>_f_1.tsv``, ``<stem>_f_2.tsv`` ... in
    numeric order, or ``<stem>_f.tsv``."""
    p = Path(marker_tsv)
    numbered = []
    for q in p.parent.glob(f"{glob_escape(p.stem)}_f_*.tsv"):
        m = re.fullmatch(re.escape(p.stem) + r"_f_(\d+)\.tsv", q.name)
        if m:
            numbered.append((int(m.group(1)), q))
    if numbered:
        return [q for _, q in sorted(numbered)]
    single = p.with_name(f"{p.stem}_f.tsv")
    return [single] if single.is_file() else []


def glob_escape(text: str) -> str:
    return re.sub(r"([*?\[])", r"[\1]", text)


def read_qtm_tsv(marker_tsv: str | PathLike, force_tsvs: Sequence[str | PathLike] | None = None, *,
                 markers: Sequence[str] | None = None, vertical_axis: str = "auto",
                 force_coordinates: str = "auto", subject: dict[str, float] | None = None,
                 cop_threshold_n: float = COP_MIN_VERTICAL_FORCE_N, marker_units: str | None = None) -> Trial:
    """Read a QTM 3D TSV and its force TSVs (default: found next to it) into a Trial.

    ``force_tsvs=[]`` reads no plates. ``force_coordinates``: 'auto' (from each file's
    DESCRIPTION), 'plate' or 'lab'. ``marker_units``: the 3D file's unit in place of QTM's mm
    (which is otherwise checked against the data, ``readers.check_marker_units``). See the
    module docstring for the conventions."""
    with quiet_nan():
        return _read_qtm_tsv(marker_tsv, force_tsvs, markers, vertical_axis, force_coordinates, subject,
                             cop_threshold_n, marker_units)


def _read_qtm_tsv(marker_tsv, force_tsvs, markers, vertical_axis, force_coordinates, subject,
                  cop_threshold_n, marker_units=None) -> Trial:
    p = check_file(marker_tsv)
    if force_coordinates not in ("auto", "plate", "lab"):
        raise TrialFileError(p, "argument force_coordinates", "'auto', 'plate' or 'lab'", repr(force_coordinates))
    notes: list[str] = []
    parsed = _parse(p, lambda cells: cells[0].strip() == "Frame" and len(cells) > 1)
    if "DATA_INCLUDED" in parsed.fields and parsed.fields["DATA_INCLUDED"][:1] != ["3D"]:
        got = parsed.fields["DATA_INCLUDED"][0].strip() if parsed.fields["DATA_INCLUDED"] else "''"
        raise UnknownFormatError(p, f"field DATA_INCLUDED (line {parsed.field_lines['DATA_INCLUDED']})", "3D", got)
    names = [n.strip() for n in parsed.fields.get("MARKER_NAMES", [])]
    while names and not names[-1]:
        names.pop()
    if "MARKER_NAMES" not in parsed.fields:
        raise MissingItemError(p, "field MARKER_NAMES", "a header line 'MARKER_NAMES<TAB>name<TAB>...'", "absent")
    rate = _field(p, parsed, "FREQUENCY")
    if not rate > 0:
        raise TrialFileError(p, f"field FREQUENCY (line {parsed.field_lines['FREQUENCY']})", "a positive rate", rate)
    n_markers = _field(p, parsed, "NO_OF_MARKERS", required=False, kind=int)
    if n_markers is not None and n_markers != len(names):
        raise TrialFileError(p, f"field NO_OF_MARKERS (line {parsed.field_lines['NO_OF_MARKERS']})",
                             f"the {len(names)} names of MARKER_NAMES", n_markers)
    m = len(names)
    if parsed.columns is not None:
        lead = 2 if len(parsed.columns) > 1 and parsed.columns[1] == "Time" else 1
    elif parsed.rows:
        cells = parsed.rows[0][1].split("\t")
        while len(cells) > 3 * m and not cells[-1].strip():
            cells = cells[:-1]
        lead = {3 * m: 0, 3 * m + 1: 1, 3 * m + 2: 2}.get(len(cells), 2 if len(cells) > 3 * m else 0)
    else:
        lead = 0
    col_names = (["Frame", "Time"][:lead]) + [f"{n} {a}" for n in names for a in "XYZ"]
    data = _numeric_rows(p, parsed, lead + 3 * m, col_names, "frame")
    n_frames = _field(p, parsed, "NO_OF_FRAMES", required=False, kind=int)
    if n_frames is not None and n_frames != len(data):
        err = TruncatedFileError if len(data) < n_frames else TrialFileError
        raise err(p, f"field NO_OF_FRAMES (line {parsed.field_lines['NO_OF_FRAMES']})",
                  f"{n_frames} data rows", f"{len(data)} data rows")
    if len(data) == 0:
        raise TruncatedFileError(p, "data", "at least one frame", "no data rows")
    t0 = float(data[0, lead - 1]) if lead == 2 else 0.0
    xyz = data[:, lead:].reshape(len(data), m, 3)
    gaps = np.all(xyz == 0.0, axis=2)
    scale, unit, check = resolve_marker_unit(p, "marker coordinates (QTM TSV: mm)", "mm", marker_units, "mm", notes)
    xyz = xyz * scale
    xyz[gaps] = np.nan
    if check:
        check_marker_units(p, "marker coordinates (QTM TSV: mm)", unit, xyz)
    names, xyz = select_markers(p, names, xyz, markers)

    events = []
    for cells, line_no in parsed.events:
        cells = [c.strip() for c in cells]
        if len(cells) < 3 or not _is_number(cells[2]):
            raise TrialFileError(p, f"line {line_no} (EVENT)", "EVENT<TAB>name<TAB>frame<TAB>time",
                                 "\t".join(cells))
        label, context = cells[0], ""
        head, _, rest = cells[0].partition(" ")
        if head in KNOWN_CONTEXTS and rest:
            context, label = head, rest
        events.append(TrialEvent(label, context, float(cells[2]) - t0))
    events.sort(key=lambda e: e.time_s)

    subj: dict[str, float] = {}
    description = " ".join(parsed.fields.get("DESCRIPTION", []))
    if "subject" in description.lower():
        for key, value in _SUBJECT_KEY.findall(description):
            subj[key] = float(value)
        if subj:
            notes.append(f"subject from DESCRIPTION: {sorted(subj)}")
    if subject:
        subj.update(subject)
        notes.append(f"subject values given by the caller: {sorted(subject)}")

    # ---- force files
    files = find_force_files(p) if force_tsvs is None else [check_file(f) for f in force_tsvs]
    raw_plates = [_read_force_file(Path(f), force_coordinates) for f in files]
    if force_tsvs is None:
        notes.append(f"force files found next to the 3D file: {[f.name for f in files]}" if files
                     else "no force files found next to the 3D file (<stem>_f_<n>.tsv)")
    rot, vnotes = resolve_vertical(vertical_axis, p, positions_m=xyz,
                                   plate_corners_m=[rp["corners"] for rp in raw_plates])
    notes += vnotes
    plates: list[ForcePlateData] = []
    for rp in raw_plates:
        action = rp["force"]
        r_p, centre = plate_frame(rp["corners"])
        sign = ground_on_foot_sign(-action, plate_up(r_p, centre, xyz, rot[:, 2]), cop_threshold_n)
        if sign == -1:
            factor = 1.0
            how = "the file holds the force on the foot already (loaded samples point up): kept"
        else:
            factor = -1.0
            how = ("force on the plate negated to the ground's force on the foot" if sign == 1
                   else "never loaded; force on the plate negated as QTM's convention says")
        notes.append(f"{rp['path'].name}: plate {rp['name']!r} ({rp['type']}, {rp['model']}), {rp['rate']:g} Hz, "
                     f"{rp['coordinates']} coordinates{rp['coord_note']}; {how}")
        time = rp["t0"] - t0 + np.arange(len(action)) / rp["rate"]
        plates.append(plate_in_lab(rp["name"], rp["rate"], time, factor * action, rp["cop"], factor * rp["free"],
                                   rp["corners"], rot, cop_threshold_n))
    if plates:
        notes.append(f"COP NaN and free moment 0 below {cop_threshold_n:g} N vertical")
    time_s = np.arange(len(xyz)) / rate
    return Trial(source=str(p), markers=MarkerData(names, xyz @ rot, float(rate), time_s), plates=plates,
                 subject=subj, events=events, lab_to_file=rot, notes=notes)


def _read_force_file(path: Path, coordinates: str) -> dict:
    """One QTM force TSV in the file's lab frame (SI), as the force on the plate."""
    parsed = _parse(path, lambda cells: "Force_X" in [c.strip() for c in cells])
    if "DATA_INCLUDED" in parsed.fields and parsed.fields["DATA_INCLUDED"][:1] != ["Force"]:
        got = parsed.fields["DATA_INCLUDED"][0].strip() if parsed.fields["DATA_INCLUDED"] else "''"
        raise UnknownFormatError(path, f"field DATA_INCLUDED (line {parsed.field_lines['DATA_INCLUDED']})", "Force",
                                 got)
    rate = _field(path, parsed, "FREQUENCY")
    if not rate > 0:
        raise TrialFileError(path, f"field FREQUENCY (line {parsed.field_lines['FREQUENCY']})", "a positive rate",
                             rate)
    corners = np.array([_field(path, parsed, k) for k in CORNER_KEYS], dtype=float).reshape(4, 3) * 1e-3
    if parsed.columns is not None:
        columns = parsed.columns
        while columns and not columns[-1]:
            columns = columns[:-1]
        missing = [c for c in FORCE_COLUMNS if c not in columns]
        if missing:
            raise MissingItemError(path, f"column {missing[0]!r} (line {parsed.column_line})",
                                   "columns " + " ".join(FORCE_COLUMNS), "absent")
        width = len(columns)
        index = [columns.index(c) for c in FORCE_COLUMNS]
        time_col = columns.index("TIME") if "TIME" in columns else None
    else:
        cells = parsed.rows[0][1].split("\t") if parsed.rows else []
        width = 11 if len([c for c in cells if c.strip()]) >= 11 else 9
        columns = (["SAMPLE", "TIME"] if width == 11 else []) + list(FORCE_COLUMNS)
        index = list(range(width - 9, width))
        time_col = 1 if width == 11 else None
    data = _numeric_rows(path, parsed, width, columns, "sample")
    n = _field(path, parsed, "NO_OF_SAMPLES", required=False, kind=int)
    if n is not None and n != len(data):
        err = TruncatedFileError if len(data) < n else TrialFileError
        raise err(path, f"field NO_OF_SAMPLES (line {parsed.field_lines['NO_OF_SAMPLES']})",
                  f"{n} data rows", f"{len(data)} data rows")
    force, moment, cop = data[:, index[0:3]], data[:, index[3:6]], data[:, index[6:9]] * 1e-3
    description = " ".join(parsed.fields.get("DESCRIPTION", [])).lower()
    coord_note = ""
    if coordinates == "auto":
        if "local" in description or "force plate" in description:
            coordinates = "plate"
        elif any(w in description for w in ("world", "global", "lab")):
            coordinates = "lab"
        else:
            coordinates, coord_note = "plate", " (DESCRIPTION does not say; QTM's default local assumed)"
    r_p, centre = plate_frame(corners)
    if coordinates == "plate":
        force, moment, cop = force @ r_p.T, moment @ r_p.T, cop @ r_p.T + centre
    normal = r_p[:, 2]
    free = moment - np.cross(cop - centre, force)
    free = (free @ normal)[:, None] * normal
    free[~np.isfinite(free)] = 0.0
    name = " ".join(parsed.fields.get("FORCE_PLATE_NAME", [])).strip() or path.stem
    return {"path": path, "name": name, "rate": float(rate), "force": force, "cop": cop, "free": free,
            "corners": corners, "coordinates": coordinates, "coord_note": coord_note,
            "t0": float(data[0, time_col]) if time_col is not None and len(data) else 0.0,
            "type": " ".join(parsed.fields.get("FORCE_PLATE_TYPE", [])).strip() or "type not given",
            "model": " ".join(parsed.fields.get("FORCE_PLATE_MODEL", [])).strip() or "model not given"}


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------

def _fmt(values: Array, decimals: int) -> list[str]:
    return [f"{v:.{decimals}f}" for v in values]


def write_qtm_tsv(trial: Trial, path: str | PathLike, *, coordinates: str = "lab") -> list[Path]:
    """Write ``trial`` as a QTM 3D TSV at ``path`` and one force TSV per plate
    (``<stem>_f_1.tsv`` ...), in the trial's Z-up lab frame; returns the paths written.

    Forces are written as QTM does, as the force on the plate (the negated ground reaction),
    ``coordinates='lab'`` (DESCRIPTION "world (lab) coordinates", moment about the plate centre)
    or ``'plate'`` (local plate axes from the corners). Precision: MARKER_DECIMALS (mm),
    FORCE_DECIMALS (N), MOMENT_DECIMALS (N·m), COP_DECIMALS (mm), TIME_DECIMALS (s)."""
    p = Path(path)
    if coordinates not in ("lab", "plate"):
        raise TrialFileError(p, "argument coordinates", "'lab' or 'plate'", repr(coordinates))
    mk = trial.markers
    rate = float(mk.rate_hz)
    stamp = _dt.datetime.now().strftime("%Y-%m-%d, %H:%M:%S.%f")[:-3]
    subject = "; ".join(f"{k}={float(v)!r}" for k, v in sorted(trial.subject.items()))
    lines = [f"NO_OF_FRAMES\t{len(mk.time_s)}", "NO_OF_CAMERAS\t0", f"NO_OF_MARKERS\t{len(mk.labels)}",
             f"FREQUENCY\t{rate:g}", "NO_OF_ANALOG\t0", "ANALOG_FREQUENCY\t0",
             f"DESCRIPTION\t{'legfoot_ros subject: ' + subject if subject else '--'}",
             f"TIME_STAMP\t{stamp}\t0.000", "DATA_INCLUDED\t3D"]
    for e in trial.events:
        name = f"{e.context} {e.label}".strip()
        lines.append(f"EVENT\t{name}\t{int(round(e.time_s * rate)) + 1}\t{e.time_s:.{TIME_DECIMALS}f}")
    lines.append("MARKER_NAMES\t" + "\t".join(mk.labels))
    lines.append("TRAJECTORY_TYPES\t" + "\t".join("Measured" for _ in mk.labels))
    lines.append("Frame\tTime\t" + "\t".join(f"{n} {a}" for n in mk.labels for a in "XYZ"))
    mm = np.nan_to_num(mk.positions_m * 1e3, nan=0.0).reshape(len(mk.time_s), -1)
    body = [f"{i + 1}\t{t:.{TIME_DECIMALS}f}\t" + "\t".join(_fmt(row, MARKER_DECIMALS))
            for i, (t, row) in enumerate(zip(mk.time_s, mm))]
    p.write_text("\n".join(lines + body) + "\n", encoding="utf-8")
    written = [p]
    for k, pl in enumerate(trial.plates, start=1):
        q = p.with_name(f"{p.stem}_f_{k}.tsv")
        corners = np.asarray(pl.corners_m, dtype=float)
        if not np.all(np.isfinite(corners)):
            raise TrialFileError(q, f"plate {pl.name!r} corners", "finite corners (QTM needs them)", "NaN")
        r_p, centre = plate_frame(corners)
        loaded = np.isfinite(pl.cop_m).all(axis=1)
        f_action = -pl.force_n
        cop = np.where(loaded[:, None], pl.cop_m, centre)
        moment = np.where(loaded[:, None], np.cross(cop - centre, f_action) - pl.free_moment_nm, 0.0)
        if coordinates == "plate":
            f_out, m_out, cop_out = f_action @ r_p, moment @ r_p, (cop - centre) @ r_p
            cop_out[~loaded] = 0.0
            desc = "Force data in local (force plate) coordinates"
        else:
            f_out, m_out, cop_out = f_action, moment, np.where(loaded[:, None], cop, 0.0)
            desc = "Force data in world (lab) coordinates"
        head = [f"NO_OF_SAMPLES\t{len(pl.time_s)}", f"FREQUENCY\t{pl.rate_hz:g}", f"TIME_STAMP\t{stamp}\t0.000",
                f"FIRST_SAMPLE\t{int(round(pl.time_s[0] * pl.rate_hz)) if len(pl.time_s) else 0}",
                f"DESCRIPTION\t{desc}", "DATA_INCLUDED\tForce", "FORCE_PLATE_TYPE\tUnknown",
                "FORCE_PLATE_MODEL\tUnknown", f"FORCE_PLATE_NAME\t{pl.name}"]
        head += [f"{key}\t{v:.{MARKER_DECIMALS}f}" for key, v in zip(CORNER_KEYS, (corners * 1e3).ravel())]
        head += [f"FORCE_PLATE_LENGTH\t{np.linalg.norm(corners[0] - corners[1]) * 1e3:.{MARKER_DECIMALS}f}",
                 f"FORCE_PLATE_WIDTH\t{np.linalg.norm(corners[0] - corners[3]) * 1e3:.{MARKER_DECIMALS}f}",
                 "SAMPLE\tTIME\t" + "\t".join(FORCE_COLUMNS)]
        rows = [f"{i + 1}\t{t:.{TIME_DECIMALS}f}\t" + "\t".join(
                    _fmt(f, FORCE_DECIMALS) + _fmt(mo, MOMENT_DECIMALS) + _fmt(c * 1e3, COP_DECIMALS))
                for i, (t, f, mo, c) in enumerate(zip(pl.time_s, f_out, m_out, cop_out))]
        q.write_text("\n".join(head + rows) + "\n", encoding="utf-8")
        written.append(q)
    return written


__all__ = ["read_qtm_tsv", "write_qtm_tsv", "find_force_files", "MARKER_DECIMALS", "FORCE_DECIMALS",
           "MOMENT_DECIMALS", "COP_DECIMALS", "TIME_DECIMALS"]
