"""C3D reader (via ezc3d): markers, force plates (computed here), subject data and events.

What it does with a C3D file, in SI units and a Z-up lab frame (see ``readers`` for the lab):

* **Markers**: POINT:LABELS (+ LABELS2, LABELS3 ... past 255 points), scaled by POINT:UNITS
  (mm, cm or m). Points that Vicon lists in POINT:ANGLES/FORCES/MOMENTS/POWERS/SCALARS/
  REACTIONS are model outputs in other units, not markers: they are left out (a note says how
  many). A sample with a negative residual (the C3D "invalid" flag) or exactly (0, 0, 0) is NaN.
* **Force plates** of TYPE 2, 3 and 4 are computed here from the analog channels and the
  FORCE_PLATFORM parameters, not by ezc3d's platform module (a test compares the two):

  - the analog samples are those ezc3d returns, already ``(raw - ANALOG:OFFSET) ·
    ANALOG:SCALE · ANALOG:GEN_SCALE`` (a test re-reads raw words from the file to check it);
    channel units from ANALOG:UNITS (N, kN; N·mm, N·m), type 4 outputs in N and N·POINT:UNITS;
  - TYPE 2: channels Fx Fy Fz Mx My Mz about the plate's origin O, in plate coordinates;
    TYPE 4: the same after ``[F; M] = CAL_MATRIX · channels`` (6×6 per plate, column order);
    TYPE 3 (Kistler, 8 channels fx12 fx34 fy14 fy23 fz1 fz2 fz3 fz4), with a, b the sensor
    offsets ORIGIN(1), ORIGIN(2): F = (fx12+fx34, fy14+fy23, Σfz),
    M_O = (b(fz1+fz2-fz3-fz4), a(-fz1+fz2+fz3-fz4), b(fx34-fx12) + a(fy14-fy23));
  - ORIGIN is the vector from O to the centre C of the working surface in plate coordinates
    (z down, so z <= 0); a positive z (as some systems write it) is negated, for TYPE 3 only
    its z (a and b are distances);
  - moment about C: M_C = M_O + F × ORIGIN; COP in plate coordinates (-M_Cy/Fz, M_Cx/Fz, 0);
    free moment about the plate normal Tz = M_Cz - (x·Fy - y·Fx);
  - plate axes from FORCE_PLATFORM:CORNERS (x along corner1-corner2, y along corner1-corner4,
    z = x × y), C = mean of the corners; every vector is rotated into the file frame and then
    into the Z-up lab frame;
  - sign: the channels of a C3D may hold the force of the foot on the plate (the plate makers'
    convention) or of the plate on the foot (what Vicon Nexus and QTM store for their processed
    TYPE 2 plates). The ground can only push the foot out of the plate surface (towards the
    markers), so a plate whose loaded samples point into it is negated (force and free moment;
    the COP does not change); a note says which. This uses the plate's own normal, not the lab
    vertical, so a wrong ``vertical_axis`` cannot flip the forces;
  - the COP is NaN while the vertical force is below ``COP_MIN_VERTICAL_FORCE_N`` (10 N), where
    the free moment is set to zero; nothing is resampled (plates keep the analog rate, their
    ``time_s`` starts with the first marker frame); FORCE_PLATFORM:ZERO baselines and the TYPE 3
    FPCOPPOLY correction are not applied (a note says so when the file has them).
* **Subject**: PROCESSING:Bodymass / Height (mm → m) and any *FootLength parameter, or the
  SUBJECT group's LABELS/VALUES/UNITS (weight, height, foot length); ``subject=`` overrides.
* **Events**: EVENT:LABELS / CONTEXTS / TIMES (minutes, seconds) in s from the first frame.
"""

from __future__ import annotations

import re
import struct
from os import PathLike
from pathlib import Path
from typing import Sequence

import numpy as np

from legfoot_ros.core.trial import Array, ForcePlateData, MarkerData, Trial, TrialEvent

from .errors import MissingItemError, TrialFileError, TruncatedFileError, UnknownFormatError
from .readers import (COP_MIN_VERTICAL_FORCE_N, check_file, ground_on_foot_sign, length_unit_scale, plate_frame,
                      plate_in_lab, plate_up, quiet_nan, resolve_vertical, select_markers)

MODEL_OUTPUT_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS")
FORCE_UNITS = {"n": 1.0, "newton": 1.0, "newtons": 1.0, "kn": 1000.0}
MOMENT_UNITS = {"nmm": 1e-3, "n.mm": 1e-3, "n*mm": 1e-3, "n·mm": 1e-3, "nm": 1.0, "n.m": 1.0, "n*m": 1.0,
                "n·m": 1.0, "knm": 1000.0}  # keys lower case, spaces removed
PLATE_CHANNELS = {2: 6, 3: 8, 4: 6}


# --------------------------------------------------------------------------------------------
# Raw header check (before ezc3d sees the file: ezc3d crashes on some truncated files)
# --------------------------------------------------------------------------------------------

def c3d_layout(path: Path) -> dict:
    """What the 512-byte header says about the file: processor, float or integer storage,
    points, analog values per frame, frames, data start, and the byte size that implies.

    Raises TruncatedFileError when the file is shorter than its header and parameter section
    announce, UnknownFormatError when it is not a C3D."""
    size = path.stat().st_size
    with path.open("rb") as fh:
        head = fh.read(512)
        if len(head) < 512:
            raise TruncatedFileError(path, "C3D header", "512 bytes", f"{len(head)} bytes")
        if head[1] != 0x50:
            raise UnknownFormatError(path, "C3D header byte 2", "0x50 (the C3D key)", f"0x{head[1]:02x}",
                                     "not a C3D file")
        param_start = (head[0] - 1) * 512
        if head[0] < 2:
            raise UnknownFormatError(path, "C3D header byte 1 (parameter block)", ">= 2", head[0])
        fh.seek(param_start)
        phead = fh.read(4)
    if len(phead) < 4:
        raise TruncatedFileError(path, "C3D parameter section", f"a parameter block at byte {param_start}",
                                 f"a {size}-byte file")
    n_param_blocks, processor = phead[2], phead[3]
    if processor not in (84, 85, 86):
        raise UnknownFormatError(path, "C3D parameter section processor type", "84 (Intel), 85 (DEC) or 86 (MIPS)",
                                 processor)
    endian = ">" if processor == 86 else "<"
    words = struct.unpack(endian + "12H", head[:24])
    n_points, analog_per_frame, first, last, data_start = words[1], words[2], words[3], words[4], words[8]
    if processor == 85:  # DEC float: the sign bit is the top bit of the second byte
        is_float = bool(head[13] & 0x80)
    else:
        is_float = struct.unpack(endian + "f", head[12:16])[0] < 0
    word = 4 if is_float else 2
    layout = {"processor": processor, "float": is_float, "points": n_points,
              "analog_per_frame": analog_per_frame, "first_frame": first, "last_frame": last,
              "data_start": data_start, "size": size}
    param_end = param_start + n_param_blocks * 512
    if size < param_end:
        raise TruncatedFileError(path, "C3D parameter section", f"{n_param_blocks} blocks up to byte {param_end}",
                                 f"a {size}-byte file")
    n_frames = last - first + 1
    if data_start >= 2 and n_frames > 0:
        expected = (data_start - 1) * 512 + n_frames * (n_points * 4 + analog_per_frame) * word
        layout["expected_size"] = expected
        if size < expected:
            raise TruncatedFileError(
                path, "C3D data section",
                f"{expected} bytes ({n_frames} frames of {n_points} points and {analog_per_frame} analog values, "
                f"{'float' if is_float else 'integer'} storage, data from block {data_start})",
                f"{size} bytes")
    return layout


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------

def _param(params, group: str, name: str, default=None):
    try:
        return params[group][name]["value"]
    except (KeyError, TypeError):
        return default


def _strings(value) -> list[str]:
    if value is None:
        return []
    if isinstance(value, str):
        return [value.strip()]
    return [str(v).strip() for v in value]


def _numbers(value) -> Array:
    if value is None:
        return np.zeros(0)
    return np.asarray(value, dtype=float).ravel(order="F")


def _first_number(value) -> float | None:
    a = _numbers(value)
    return float(a[0]) if a.size else None


def point_labels(params) -> list[str]:
    labels = _strings(_param(params, "POINT", "LABELS"))
    k = 2
    while _param(params, "POINT", f"LABELS{k}") is not None:
        labels += _strings(_param(params, "POINT", f"LABELS{k}"))
        k += 1
    return labels


def subject_from_params(params) -> tuple[dict[str, float], list[str]]:
    """mass_kg, height_m, foot_length_m (and per side) from PROCESSING or SUBJECT groups."""
    subject: dict[str, float] = {}
    notes: list[str] = []

    def metres(v: float, unit: str | None, what: str) -> float:
        scale = length_unit_scale(unit) if unit else None
        if scale is None:
            scale = 1e-3 if v > 3.0 else 1.0
            notes.append(f"{what} {v:g} taken as {'mm' if scale == 1e-3 else 'm'} (no unit given)")
        return v * scale

    processing = params["PROCESSING"] if "PROCESSING" in params else {}
    for key in processing:
        if key == "__METADATA__":
            continue
        v = _first_number(_param(params, "PROCESSING", key))
        if v is None or not np.isfinite(v):
            continue
        low = key.lower()
        if low in ("bodymass", "body_mass", "mass", "weight"):
            subject["mass_kg"] = v
            notes.append(f"subject mass from PROCESSING:{key} = {v:g} kg")
        elif low in ("height", "bodyheight", "body_height"):
            subject["height_m"] = metres(v, None, f"PROCESSING:{key}")
            notes.append(f"subject height from PROCESSING:{key} = {v:g} -> {subject['height_m']:.4g} m")
        elif "footlength" in low.replace("_", ""):
            side = {"l": "left", "r": "right"}.get(low[0]) if low[0] in "lr" and low[1:].startswith("foot") else None
            name = f"foot_length_{side}_m" if side else "foot_length_m"
            subject[name] = metres(v, None, f"PROCESSING:{key}")
            notes.append(f"{name} from PROCESSING:{key}")
    labels = [s.lower() for s in _strings(_param(params, "SUBJECT", "LABELS"))]
    values = _numbers(_param(params, "SUBJECT", "VALUES"))
    units = _strings(_param(params, "SUBJECT", "UNITS"))
    for i, label in enumerate(labels):
        if i >= values.size or not np.isfinite(values[i]):
            continue
        v, unit = float(values[i]), (units[i] if i < len(units) else None)
        key = label.replace(" ", "").replace("_", "")
        if key in ("weight", "mass", "bodymass") and "mass_kg" not in subject:
            subject["mass_kg"] = v * (1e-3 if unit and unit.strip().lower() == "g" else 1.0)
            notes.append(f"subject mass from SUBJECT:{label} = {v:g} {unit or 'kg'}")
        elif key in ("height", "bodyheight") and "height_m" not in subject:
            subject["height_m"] = metres(v, unit, f"SUBJECT:{label}")
            notes.append(f"subject height from SUBJECT:{label} = {v:g} {unit or ''}".rstrip())
        elif "footlength" in key and "foot_length_m" not in subject:
            subject["foot_length_m"] = metres(v, unit, f"SUBJECT:{label}")
    if "foot_length_m" not in subject and "foot_length_left_m" in subject and "foot_length_right_m" in subject:
        subject["foot_length_m"] = 0.5 * (subject["foot_length_left_m"] + subject["foot_length_right_m"])
    return subject, notes


def events_from_params(params, start_s: float) -> list[TrialEvent]:
    labels = _strings(_param(params, "EVENT", "LABELS"))
    contexts = _strings(_param(params, "EVENT", "CONTEXTS"))
    times = _param(params, "EVENT", "TIMES")
    used = _first_number(_param(params, "EVENT", "USED"))
    if times is None or not labels:
        return []
    t = np.asarray(times, dtype=float)
    if t.ndim == 1:
        t = t.reshape(2, -1, order="F") if t.size % 2 == 0 else t.reshape(1, -1)
    seconds = t[0] * 60.0 + t[1] if t.shape[0] >= 2 else t[0]
    n = min(len(labels), seconds.size, int(used) if used is not None else len(labels))
    events = [TrialEvent(labels[i], contexts[i] if i < len(contexts) else "", float(seconds[i] - start_s))
              for i in range(n)]
    return sorted(events, key=lambda e: e.time_s)


# --------------------------------------------------------------------------------------------
# Force plates
# --------------------------------------------------------------------------------------------

def _unit_factor(path: Path, unit: str, table: dict[str, float], default: float, item: str) -> float:
    u = unit.strip().lower().replace(" ", "") if unit else ""
    if not u:
        return default
    if u in table:
        return table[u]
    raise TrialFileError(path, item, "a force (N, kN) or moment (N·mm, N·m) unit", repr(unit))


def plate_wrench(path: Path, index: int, ptype: int, channels: Array, origin_m: Array, cal: Array | None,
                 units: list[str], length_scale: float, notes: list[str]) -> tuple[Array, Array]:
    """Force F (N) and moment M_C (N·m) about the centre of the working surface, plate
    coordinates, (N, 3) each, from a plate's analog channels (n_channels, N)."""
    label = f"plate {index + 1} (TYPE {ptype})"
    if ptype in (2, 4):
        data = channels[:6].astype(float)
        if ptype == 4:
            if cal is None:
                raise MissingItemError(path, f"{label} FORCE_PLATFORM:CAL_MATRIX", "a 6x6 matrix", "absent")
            data = cal @ data
            fscale, mscale = 1.0, length_scale
            notes.append(f"{label}: CAL_MATRIX applied; outputs taken as N and N·{_length_name(length_scale)}")
        else:
            fscale = np.array([_unit_factor(path, units[i], FORCE_UNITS, 1.0, f"{label} channel {i + 1} unit")
                               for i in range(3)])
            mscale = np.array([_unit_factor(path, units[i], MOMENT_UNITS, length_scale,
                                            f"{label} channel {i + 1} unit") for i in range(3, 6)])
        force = data[:3].T * fscale
        moment_o = data[3:6].T * mscale
        org = origin_m.copy()
        if org[2] > 0:
            org = -org
            notes.append(f"{label}: ORIGIN z was positive; negated (ORIGIN points from the plate origin "
                         f"up to the surface centre, z down)")
        moment_c = moment_o + np.cross(force, org)
    elif ptype == 3:
        ch = channels[:8].astype(float).T * np.array(
            [_unit_factor(path, units[i], FORCE_UNITS, 1.0, f"{label} channel {i + 1} unit")
             for i in range(8)])
        fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4 = ch.T
        a, b, az0 = origin_m
        if az0 > 0:
            az0 = -az0
            notes.append(f"{label}: ORIGIN z (az0) was positive; negated")
        force = np.column_stack([fx12 + fx34, fy14 + fy23, fz1 + fz2 + fz3 + fz4])
        moment_o = np.column_stack([b * (fz1 + fz2 - fz3 - fz4), a * (-fz1 + fz2 + fz3 - fz4),
                                    b * (fx34 - fx12) + a * (fy14 - fy23)])
        moment_c = moment_o + np.cross(force, np.array([0.0, 0.0, az0]))
    else:
        raise TrialFileError(path, f"plate {index + 1} FORCE_PLATFORM:TYPE", "2, 3 or 4", ptype)
    return force, moment_c


def _length_name(scale: float) -> str:
    return {1e-3: "mm", 1e-2: "cm", 1.0: "m"}.get(scale, f"({scale:g} m)")


def cop_and_free_moment(force: Array, moment_c: Array) -> tuple[Array, Array]:
    """COP on the working surface and free moment about the plate normal (plate coordinates,
    the surface centre as origin): x = -M_Cy/Fz, y = M_Cx/Fz, Tz = M_Cz - (x Fy - y Fx)."""
    with quiet_nan():
        x = -moment_c[:, 1] / force[:, 2]
        y = moment_c[:, 0] / force[:, 2]
        tz = moment_c[:, 2] - (x * force[:, 1] - y * force[:, 0])
    cop = np.column_stack([x, y, np.zeros_like(x)])
    free = np.column_stack([np.zeros_like(tz), np.zeros_like(tz), tz])
    return cop, free


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------

def read_c3d(path: str | PathLike, *, markers: Sequence[str] | None = None, vertical_axis: str = "auto",
             subject: dict[str, float] | None = None,
             cop_threshold_n: float = COP_MIN_VERTICAL_FORCE_N) -> Trial:
    """Read a C3D file into a Trial (SI, Z-up lab). See the module docstring for the details.

    ``markers``: keep only these labels, in this order (MissingItemError names any absent one).
    ``vertical_axis``: 'auto' or 'x'/'y'/'z' (optionally '+'/'-' signed) for the file's up axis.
    """
    p = check_file(path)
    try:
        layout = c3d_layout(p)
    except OSError as exc:
        raise TrialFileError(p, "file", "a readable file", f"{type(exc).__name__}: {exc}") from exc
    import ezc3d  # the only place this package imports it

    try:
        c = ezc3d.c3d(str(p), extract_forceplat_data=False)
    except Exception as exc:  # ezc3d raises OSError/RuntimeError/ValueError on bad files
        raise TrialFileError(p, "C3D structure", "a file ezc3d can parse", f"{type(exc).__name__}: {exc}") from exc
    try:
        with quiet_nan():  # corrupt samples (NaN, inf) stay NaN without warnings
            return _trial_from_ezc3d(p, c, layout, markers, vertical_axis, subject, cop_threshold_n)
    except TrialFileError:
        raise
    except Exception as exc:  # malformed parameters: wrap, name the file
        raise TrialFileError(p, "C3D parameters", "consistent POINT/ANALOG/FORCE_PLATFORM groups",
                             f"{type(exc).__name__}: {exc}") from exc


def _trial_from_ezc3d(p: Path, c, layout: dict, wanted: Sequence[str] | None, vertical_axis: str,
                      subject_override: dict[str, float] | None, threshold_n: float) -> Trial:
    notes: list[str] = [f"C3D read with ezc3d; processor type {layout['processor']}, "
                        f"{'float' if layout['float'] else 'integer'} storage"]
    params = c["parameters"]
    header = c["header"]
    rate = float(header["points"]["frame_rate"])
    first0 = int(header["points"]["first_frame"])  # 0-based in ezc3d
    n_frames_header = int(header["points"]["last_frame"]) - first0 + 1
    points = np.asarray(c["data"]["points"], dtype=float)
    n_frames = points.shape[2]
    if n_frames != n_frames_header:
        raise TruncatedFileError(p, "C3D data section", f"{n_frames_header} frames (header)", f"{n_frames} frames")
    if not rate > 0:
        raise TrialFileError(p, "C3D header point rate", "a positive rate", rate)

    # ---- markers
    labels = point_labels(params)
    n_points = points.shape[1]
    if len(labels) < n_points:
        labels += [f"POINT{i + 1}" for i in range(len(labels), n_points)]
        notes.append(f"POINT:LABELS shorter than POINT:USED; unnamed points labelled POINT<n>")
    labels = labels[:n_points]
    model_outputs = set()
    for g in MODEL_OUTPUT_GROUPS:
        model_outputs.update(_strings(_param(params, "POINT", g)))
    keep = [i for i, lab in enumerate(labels) if lab not in model_outputs]
    if len(keep) < n_points:
        notes.append(f"left out {n_points - len(keep)} model-output points (POINT:{'/'.join(MODEL_OUTPUT_GROUPS)})")
    unit_list = _strings(_param(params, "POINT", "UNITS"))
    xyz = np.transpose(points[:3][:, keep, :], (2, 1, 0))  # (frames, markers, 3)
    if unit_list and unit_list[0]:
        scale = length_unit_scale(unit_list[0])
        if scale is None:
            raise TrialFileError(p, "field POINT:UNITS", "mm, cm or m", repr(unit_list[0]))
        notes.append(f"marker units {unit_list[0]} -> m")
    else:
        with quiet_nan():
            big = np.nanmedian(np.abs(xyz)) > 10.0 if np.isfinite(xyz).any() else True
        scale = 1e-3 if big else 1.0
        notes.append(f"POINT:UNITS absent; marker units guessed as {'mm' if big else 'm'} from magnitudes")
    residuals = np.asarray(c["data"]["meta_points"]["residuals"], dtype=float)
    invalid = np.zeros(xyz.shape[:2], dtype=bool)
    if residuals.size:
        invalid |= (residuals[0][keep, :] < 0).T
    invalid |= np.all(xyz == 0.0, axis=2)
    xyz = xyz * scale
    xyz[invalid] = np.nan
    labels = [labels[i] for i in keep]
    dupes = sorted({lab for lab in labels if labels.count(lab) > 1})
    if dupes:
        notes.append(f"duplicate marker labels (the first is used by name): {dupes}")
    labels, xyz = select_markers(p, labels, xyz, wanted)

    # ---- plates: geometry first (it tells the vertical)
    plate_defs = _plate_definitions(p, params, scale, notes)
    hint = None
    y_screen = _strings(_param(params, "POINT", "Y_SCREEN"))
    if y_screen and re.fullmatch(r"[+-]?[XYZxyz]", y_screen[0]):
        s = y_screen[0]
        hint = ("XYZ".index(s[-1].upper()), -1 if s.startswith("-") else 1, f"POINT:Y_SCREEN = {s}")
    rot, vnotes = resolve_vertical(vertical_axis, p, positions_m=xyz,
                                   plate_corners_m=[d["corners"] for d in plate_defs], parameter_hint=hint)
    notes += vnotes
    up_file = rot[:, 2]

    plates: list[ForcePlateData] = []
    if plate_defs:
        analogs = np.asarray(c["data"]["analogs"], dtype=float)
        analogs = analogs[0] if analogs.ndim == 3 else analogs
        analog_rate = float(header["analogs"]["frame_rate"])
        n_samples = analogs.shape[1] if analogs.ndim == 2 else 0
        per_frame = int(round(analog_rate / rate)) if rate > 0 else 0
        if n_samples != n_frames * per_frame:
            raise TruncatedFileError(p, "C3D analog data", f"{n_frames * per_frame} samples per channel",
                                     f"{n_samples}")
        analog_units = _strings(_param(params, "ANALOG", "UNITS"))
        notes.append("analog samples as scaled by ezc3d: (raw - ANALOG:OFFSET) * ANALOG:SCALE * ANALOG:GEN_SCALE")
        time = np.arange(n_samples) / analog_rate
        for d in plate_defs:
            idx = d["channels"]
            if idx.size and (idx.min() < 0 or idx.max() >= analogs.shape[0]):
                raise TrialFileError(p, f"plate {d['index'] + 1} FORCE_PLATFORM:CHANNEL",
                                     f"channels 1..{analogs.shape[0]}", (idx + 1).tolist())
            units = [analog_units[i] if i < len(analog_units) else "" for i in idx]
            pnotes: list[str] = []
            force, moment_c = plate_wrench(p, d["index"], d["type"], analogs[idx], d["origin"], d["cal"],
                                           units, scale, pnotes)
            cop_p, free_p = cop_and_free_moment(force, moment_c)
            r_p, centre = plate_frame(d["corners"])
            f_file = force @ r_p.T
            cop_file = cop_p @ r_p.T + centre
            free_file = free_p @ r_p.T
            sign = ground_on_foot_sign(f_file, plate_up(r_p, centre, xyz, up_file), threshold_n)
            name = f"FP{d['index'] + 1}"
            desc = f"{name}: C3D TYPE {d['type']}"
            if sign is None:
                desc += ", never loaded (channels kept as stored)"
                sign = 1
            elif sign > 0:
                desc += ", channels hold the force of the plate on the foot (kept)"
            else:
                desc += ", channels hold the force of the foot on the plate (negated)"
            notes.append(desc + (f"; channel units {sorted(set(u for u in units if u))}" if any(units) else ""))
            notes.extend(pnotes)
            plates.append(plate_in_lab(name, analog_rate, time, sign * f_file, cop_file, sign * free_file,
                                       d["corners"], rot, threshold_n))
        notes.append(f"plates at {analog_rate:g} Hz (not resampled); COP NaN and free moment 0 below "
                     f"{threshold_n:g} N vertical")

    # ---- subject, events
    subject, snotes = subject_from_params(params)
    notes += snotes
    if subject_override:
        subject.update(subject_override)
        notes.append(f"subject values given by the caller: {sorted(subject_override)}")
    events = events_from_params(params, first0 / rate)
    if events:
        notes.append(f"{len(events)} events from the EVENT group, times relative to the first frame "
                     f"({first0 / rate:.4f} s of capture time)")

    positions_lab = xyz @ rot
    time_s = np.arange(n_frames) / rate
    return Trial(source=str(p), markers=MarkerData(labels, positions_lab, rate, time_s), plates=plates,
                 subject=subject, events=events, lab_to_file=rot, notes=notes)


def _plate_definitions(p: Path, params, length_scale: float, notes: list[str]) -> list[dict]:
    """Per plate: index, type, channel indices (0-based), origin (m), corners (4, 3) in the file
    frame (m), calibration matrix (type 4)."""
    if "FORCE_PLATFORM" not in params:
        return []
    used = _first_number(_param(params, "FORCE_PLATFORM", "USED"))
    if not used:
        return []
    n = int(used)
    types = _numbers(_param(params, "FORCE_PLATFORM", "TYPE")).astype(int)
    channel = np.asarray(_param(params, "FORCE_PLATFORM", "CHANNEL", []), dtype=int)
    corners = np.asarray(_param(params, "FORCE_PLATFORM", "CORNERS", []), dtype=float)
    origin = np.asarray(_param(params, "FORCE_PLATFORM", "ORIGIN", []), dtype=float)
    cal = np.asarray(_param(params, "FORCE_PLATFORM", "CAL_MATRIX", []), dtype=float)
    if types.size < n:
        raise TrialFileError(p, "field FORCE_PLATFORM:TYPE", f"{n} values (FORCE_PLATFORM:USED)", types.size)
    if channel.ndim == 1:
        channel = channel.reshape(-1, n, order="F") if channel.size % max(n, 1) == 0 and channel.size else channel
    if corners.size < 12 * n:
        raise MissingItemError(p, "field FORCE_PLATFORM:CORNERS", f"4 corners for each of {n} plates",
                               f"{corners.size} values")
    corners = corners.reshape(3, 4, -1, order="F") if corners.ndim != 3 else corners
    if origin.size < 3 * n:
        raise MissingItemError(p, "field FORCE_PLATFORM:ORIGIN", f"3 values for each of {n} plates",
                               f"{origin.size} values")
    origin = origin.reshape(3, -1, order="F") if origin.ndim != 2 else origin
    zero = _numbers(_param(params, "FORCE_PLATFORM", "ZERO"))
    if zero.size >= 2 and zero[0] >= 1 and zero[1] >= zero[0]:
        notes.append(f"FORCE_PLATFORM:ZERO = {zero[:2].astype(int).tolist()} not applied (no baseline removed)")
    if _param(params, "FORCE_PLATFORM", "FPCOPPOLY") is not None and np.any(types[:n] == 3):
        notes.append("FORCE_PLATFORM:FPCOPPOLY (Kistler COP correction) not applied")
    defs = []
    for i in range(n):
        t = int(types[i])
        if t not in PLATE_CHANNELS:
            notes.append(f"plate {i + 1}: TYPE {t} not supported (2, 3, 4 are); left out")
            continue
        k = PLATE_CHANNELS[t]
        if channel.ndim != 2 or channel.shape[0] < k or channel.shape[1] <= i:
            raise MissingItemError(p, f"plate {i + 1} FORCE_PLATFORM:CHANNEL", f"{k} channels for TYPE {t}",
                                   f"shape {channel.shape}")
        m = None
        if t == 4:
            if cal.ndim == 3 and cal.shape[0] >= 6 and cal.shape[1] >= 6 and cal.shape[2] > i:
                m = cal[:6, :6, i]
            elif cal.size >= 36 * (i + 1):
                m = cal.ravel(order="F")[36 * i:36 * (i + 1)].reshape(6, 6, order="F")
            else:
                raise MissingItemError(p, f"plate {i + 1} FORCE_PLATFORM:CAL_MATRIX", "a 6x6 matrix (TYPE 4)",
                                       f"{cal.size} values")
        defs.append({"index": i, "type": t, "channels": channel[:k, i] - 1,
                     "origin": origin[:, i] * length_scale, "corners": corners[:, :, i].T * length_scale,
                     "cal": m})
    return defs


__all__ = ["read_c3d", "c3d_layout"]
