"""C3D reader: markers, force plates (computed here), subject data and events.

The header and parameters are read by ezc3d (the declared dependency: Intel and DEC processor
formats, the header reconciled with POINT:FRAMES/RATE/USED and ANALOG:USED/RATE), from a copy of
the file's first blocks; the data section (float or integer storage) is read here with numpy,
exactly as ezc3d reads it (:func:`read_data_section`: ezc3d builds an object per sample, 20 times
slower; a test compares the two). Before ezc3d sees it, :func:`c3d_layout` checks the header, the size of the
parameter and data sections and the ANALOG lists ezc3d indexes without a bound check, so that a
cut or malformed file is refused by name instead of read half (ezc3d stops silently at the end
of a short file), read as garbage or crashing the process (an ANALOG:OFFSET shorter than
ANALOG:USED); MIPS (big-endian) files, which ezc3d does not read, are refused the same way.

What it does with a C3D file, in SI units and a Z-up lab frame (see ``readers`` for the lab):

* **Markers**: POINT:LABELS (+ LABELS2, LABELS3 ... past 255 points), scaled by POINT:UNITS
  (mm, cm or m; refused when the markers' extent contradicts it, ``readers.check_marker_units``,
  unless ``marker_units=`` gives the unit). Points that Vicon lists in POINT:ANGLES/FORCES/MOMENTS/POWERS/SCALARS/
  REACTIONS are model outputs in other units, not markers: they are left out (a note says how
  many). A sample with a negative residual (the C3D "invalid" flag, NaN from ezc3d) or exactly
  (0, 0, 0) is NaN.
* **Force plates** of TYPE 2, 3 and 4 are computed here from the analog channels and the
  FORCE_PLATFORM parameters, not by ezc3d's platform module (a test compares the two):

  - the analog samples are ezc3d's ``(stored - |ANALOG:OFFSET|) · ANALOG:SCALE ·
    ANALOG:GEN_SCALE``; integer words are signed, or unsigned when ANALOG:FORMAT is UNSIGNED,
    as the C3D manual says (ezc3d reads them signed: such channels are recomputed from the
    stored words, see :func:`stored_counts`);
    channel units from ANALOG:UNITS (N, kN; N·mm, N·m), type 4 outputs in N and N·POINT:UNITS;
    units the loaded samples contradict (a median force beyond 10 kN, a COP metres off the
    plate) are refused (``readers.check_plate_units``);
  - **16-bit wrap-around**: a plate channel whose stored numbers all lie within the range of a
    16-bit word but jump by nearly the whole range (65536 counts, i.e. 65536 · |SCALE| ·
    GEN_SCALE in the channel's unit) between two samples has overflowed the word (NP1001a16's
    moments: integer N·mm stored as floats, wrapped at ±32768 N·mm although ANALOG:BITS says
    12). Clean wraps are undone (:func:`unwrap_16bit`; a note names the file, plate, channel and
    the samples unwrapped); samples that depend on a jump that is not a clean wrap keep their
    stored value and get a NaN COP (and a zero free moment), with a note;
  - **FORCE_PLATFORM:ZERO** = [first, last] (1-based marker frames of the file, [0, 0] or
    last < first: none): the mean of each plate channel over those frames' samples (after any
    unwrapping) is subtracted from the channel, and a note gives the baselines; a range beyond
    the file's frames, or one whose mean is a vertical force above ``ZERO_MAX_BASELINE_N``
    (50 N: the plate was loaded then), is not applied (a note says so);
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
    ``time_s`` starts with the first marker frame); the TYPE 3 FPCOPPOLY correction is not
    applied (a note says so when the file has it).
* **Subject**: PROCESSING:Bodymass / Height (mm → m) and any *FootLength parameter, or the
  SUBJECT group's LABELS/VALUES/UNITS (weight, height, foot length); ``subject=`` overrides.
* **Events**: EVENT:LABELS / CONTEXTS / TIMES (minutes, seconds) in s from the first frame.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Sequence

import numpy as np

from legfoot_ros.core.trial import Array, ForcePlateData, MarkerData, Trial, TrialEvent

from legfoot_ros.files.errors import MissingItemError, TrialFileError, TruncatedFileError, UnknownFormatError
from legfoot_ros.files.readers import (COP_MIN_VERTICAL_FORCE_N, check_file, check_marker_units, check_plate_units, ground_on_foot_sign,
                      length_unit_scale, marker_reference, nanmedian, plate_frame, plate_in_lab, plate_up, quiet_nan,
                      resolve_marker_unit, resolve_vertical, select_markers)

MODEL_OUTPUT_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS")
FORCE_UNITS = {"n": 1.0, "newton": 1.0, "newtons": 1.0, "kn": 1000.0}
MOMENT_UNITS = {"nmm": 1e-3, "n.mm": 1e-3, "n*mm": 1e-3, "n·mm": 1e-3, "nm": 1.0, "n.m": 1.0, "n*m": 1.0,
                "n·m": 1.0, "knm": 1000.0}  # keys lower case, spaces removed
PLATE_CHANNELS = {2: 6, 3: 8, 4: 6}
PROCESSORS = {84: "Intel", 85: "DEC", 86: "MIPS"}


# --------------------------------------------------------------------------------------------
# What the file announces (before ezc3d reads it: a cut or malformed file is named as such)
# --------------------------------------------------------------------------------------------

def c3d_layout(path: Path) -> dict:
    """What the header and parameter section say about the file, checked before ezc3d reads it.

    Returns a dict: ``processor`` (84 Intel, 85 DEC), ``float`` storage, ``points``,
    ``analog_per_frame`` (header words), ``first_frame``, ``last_frame``, ``data_start``
    (block), ``size`` (bytes), ``expected_size`` (bytes the header's counts imply),
    ``frames`` (POINT:FRAMES when non-zero, else the header's frame range: what ezc3d reads,
    unless the file ends first), ``parameters`` (see :func:`parameter_records`), ``param_end``
    (the byte after the parameter section) and ``bytes`` (the file's contents).

    Raises TruncatedFileError when the file is shorter than its header and parameter section
    announce, UnknownFormatError when it is not a C3D or is a MIPS (big-endian) one, which
    ezc3d does not read, TrialFileError naming the parameter when a record of the parameter
    section is malformed, and MissingItemError naming the field when a list ezc3d indexes
    without a bound check is too short (see :func:`check_indexed_parameters`)."""
    buf = path.read_bytes()
    size = len(buf)
    if size < 512:
        raise TruncatedFileError(path, "C3D header", "512 bytes", f"{size} bytes")
    if buf[1] != 0x50:
        raise UnknownFormatError(path, "C3D header byte 2", "0x50 (the C3D key)", f"0x{buf[1]:02x}",
                                 "not a C3D file")
    if buf[0] < 2:
        raise UnknownFormatError(path, "C3D header byte 1 (parameter block)", ">= 2", buf[0])
    param_start = (buf[0] - 1) * 512
    if size < param_start + 4:
        raise TruncatedFileError(path, "C3D parameter section", f"a parameter block at byte {param_start}",
                                 f"a {size}-byte file")
    n_param_blocks, processor = buf[param_start + 2], buf[param_start + 3]
    if processor not in (84, 85):
        raise UnknownFormatError(path, "C3D parameter section processor type",
                                 "84 (Intel) or 85 (DEC), the formats ezc3d reads",
                                 f"{processor} ({PROCESSORS.get(processor, 'unknown')})")
    param_end = param_start + n_param_blocks * 512
    if size < param_end:
        raise TruncatedFileError(path, "C3D parameter section", f"{n_param_blocks} blocks up to byte {param_end}",
                                 f"a {size}-byte file")
    words = struct.unpack("<12H", buf[:24])
    n_points, analog_per_frame, first, last, data_start = words[1], words[2], words[3], words[4], words[8]
    is_float = bool(buf[13] & 0x80) if processor == 85 else struct.unpack("<f", buf[12:16])[0] < 0
    word = 4 if is_float else 2
    layout = {"processor": processor, "float": is_float, "points": n_points,
              "analog_per_frame": analog_per_frame, "first_frame": first, "last_frame": last,
              "data_start": data_start, "size": size, "param_end": param_end, "bytes": buf}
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
    params = parameter_records(path, buf, param_start, processor)
    layout["parameters"] = params
    frames = params.get(("POINT", "FRAMES"))
    count = frames[2] if frames and frames[2] is not None and np.isfinite(frames[2]) else 0.0
    if frames and frames[0] == 2 and count < 0:
        count += 65536.0  # an INT parameter holding an unsigned count
    layout["frames"] = int(count) if int(count) != 0 else max(n_frames, 0)
    check_frames_fit(path, layout, n_points * 4 + analog_per_frame, word)
    check_indexed_parameters(path, params, analog_per_frame // words[9] if words[9] else 0)
    return layout


def parameter_records(path: Path, buf: bytes, param_start: int,
                      processor: int) -> dict[tuple[str, str], tuple[int, int, float | None]]:
    """``(GROUP, NAME) -> (type, number of values, first value)`` of the parameter section of
    the file ``buf`` (types: -1 CHAR, number of strings, no value; 1 BYTE, 2 INT, 4 FLOAT).

    The records are walked as ezc3d reads them (name, "offset to next", type, dimensions, data,
    description), and each must be one ezc3d can read: a known type, at most 127 dimensions, a
    CHAR parameter with dimensions, a description of at most 127 characters (ezc3d reads these
    bytes signed), and its end where its "offset to next" points (ezc3d's own check, which it
    makes only after reading the record, however large) or, for the last, within the file.
    Otherwise TrialFileError names the record (TruncatedFileError when the file ends first)."""
    groups: dict[int, str] = {}
    found: list[tuple[int, str, tuple[int, int, float | None]]] = []
    size = len(buf)
    pos = param_start + 4
    while True:
        if pos + 2 > size:
            raise TruncatedFileError(path, "C3D parameter section", f"a parameter record at byte {pos}",
                                     f"the end of the {size}-byte file")
        n_chars, gid = struct.unpack_from("<bb", buf, pos)
        if n_chars == 0:
            break
        at = pos + 2 + abs(n_chars)
        name = buf[pos + 2:at].decode("latin-1").strip()
        what = f"C3D {'group' if gid < 0 else 'parameter'} record {name!r} at byte {pos}"
        body = buf[at:at + 264]  # offset (2), type, dimensions (1 + up to 127 + 1), description length
        if len(body) < 4:
            raise TruncatedFileError(path, what, "a complete record", f"the end of the {size}-byte file")
        offset_next = struct.unpack_from("<H", body)[0]
        nxt = at + offset_next if offset_next else 0
        at += 2
        value = None
        if gid < 0:
            groups[-gid] = name
        else:
            ptype, n_dims = struct.unpack_from("<bb", buf, at)
            if ptype not in (-1, 1, 2, 4):
                raise TrialFileError(path, what, "type -1 (CHAR), 1 (BYTE), 2 (INT) or 4 (FLOAT)", ptype)
            if n_dims < 0 or (ptype == -1 and n_dims == 0):
                raise TrialFileError(path, what, "0 to 127 dimensions (at least 1 for CHAR)", buf[at + 1])
            dims = list(buf[at + 2:at + 2 + n_dims])
            at += 2 + n_dims
            count = int(np.prod(dims)) if dims else 1
            if ptype in (1, 2, 4) and count and at + ptype <= size:
                raw = buf[at:at + ptype]
                if ptype == 4 and processor == 85:  # DEC: 16-bit halves swapped, exponent 2 above IEEE
                    value = struct.unpack("<f", raw[2:4] + raw[0:2])[0] / 4.0
                else:
                    value = float(struct.unpack({1: "<b", 2: "<h", 4: "<f"}[ptype], raw)[0])
            at += count * abs(ptype)
            found.append((gid, name, (ptype, int(np.prod(dims[1:])) if ptype == -1 else count, value)))
        if at < size and buf[at] > 127:
            raise TrialFileError(path, what, "a description of at most 127 characters", buf[at])
        end = at + 1 + (buf[at] if at < size else 0)
        if end > size:
            raise TruncatedFileError(path, what, f"a record up to byte {end}", f"the end of the {size}-byte file")
        if nxt and end != nxt:
            raise TrialFileError(path, what, f"a record ending at byte {nxt} (its offset to the next record)",
                                 f"one ending at byte {end}")
        if not nxt:
            break
        pos = nxt
    return {(groups.get(gid, f"GROUP{gid}"), name): entry for gid, name, entry in found}


def check_indexed_parameters(path: Path, params: dict[tuple[str, str], tuple[int, int, float | None]],
                             header_channels: int) -> None:
    """The lists ezc3d indexes without a bound check must be long enough: POINT:USED, SCALE,
    RATE, FRAMES and ANALOG:USED, RATE, GEN_SCALE, when present, one value; ANALOG:SCALE and
    OFFSET (with SCALE2, OFFSET2 ...) a value per channel of ANALOG:USED (else the header's
    count, ``header_channels``): a short list gives garbage samples, an empty one a crash.
    The SHADOW group's files are let through (ezc3d gives them default scales and offsets).
    Raises MissingItemError naming the field."""
    for group, name in (("POINT", "USED"), ("POINT", "SCALE"), ("POINT", "RATE"), ("POINT", "FRAMES"),
                        ("ANALOG", "USED"), ("ANALOG", "RATE"), ("ANALOG", "GEN_SCALE")):
        entry = params.get((group, name))
        if entry is not None and (entry[0] == -1 or entry[1] < 1):
            raise MissingItemError(path, f"field {group}:{name}", "one number",
                                   "text" if entry[0] == -1 else "no value")
    used = params.get(("ANALOG", "USED"))
    n = int(used[2]) if used and used[2] is not None and np.isfinite(used[2]) else header_channels
    if n <= 0 or any(group == "SHADOW" for group, _ in params):
        return
    for name in ("SCALE", "OFFSET"):
        count, k = 0, 1
        while ("ANALOG", name if k == 1 else f"{name}{k}") in params:
            count += params[("ANALOG", name if k == 1 else f"{name}{k}")][1]
            k += 1
        if count < n:
            raise MissingItemError(path, f"field ANALOG:{name}", f"{n} values (ANALOG:USED)",
                                   f"{count}" + ("" if k > 1 else " (absent)"),
                                   "ezc3d reads every channel with its own scale and offset")


# --------------------------------------------------------------------------------------------
# Parameters (as ezc3d gives them)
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
# Analog channels (ezc3d's scaled samples, and the stored numbers behind them)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class AnalogCalibration:
    """How ezc3d scaled the analog channels: ``value = (stored - offset) · scale · gen`` with
    ``scale`` (ANALOG:SCALE + SCALE2 ..., per channel), ``offset`` (|ANALOG:OFFSET| + OFFSET2
    ..., per channel) and ``gen`` (ANALOG:GEN_SCALE); ``unsigned`` when integer words are to be
    read unsigned (ANALOG:FORMAT UNSIGNED), ``is_float`` for float storage."""

    scale: Array
    offset: Array
    gen: float
    unsigned: bool
    is_float: bool

    @classmethod
    def from_params(cls, params, n_channels: int, is_float: bool) -> "AnalogCalibration":
        lists = {}
        for name in ("SCALE", "OFFSET"):
            values, k = [_numbers(_param(params, "ANALOG", name))], 2
            while _param(params, "ANALOG", f"{name}{k}") is not None:
                values.append(_numbers(_param(params, "ANALOG", f"{name}{k}")))
                k += 1
            full = np.concatenate(values)
            lists[name] = np.concatenate([full, np.full(max(n_channels - full.size, 0), np.nan)])[:n_channels]
        fmt = _strings(_param(params, "ANALOG", "FORMAT"))
        gen = _first_number(_param(params, "ANALOG", "GEN_SCALE"))
        return cls(scale=lists["SCALE"], offset=np.abs(lists["OFFSET"]), gen=1.0 if gen is None else gen,
                   unsigned=not is_float and bool(fmt) and fmt[0].upper() == "UNSIGNED", is_float=is_float)


def stored_counts(values: Array, cal: AnalogCalibration, channels: Sequence[int]) -> Array:
    """The stored numbers (channels, samples), float32, behind ezc3d's scaled samples ``values``
    (channels, samples) of ``channels``: ``float32(value / (scale · gen)) + float32(offset)``.
    ezc3d computes ``float32(stored - offset)`` before scaling in float64, so this is the stored
    word exactly for integer words (read signed, as ezc3d reads them) and for float words
    whenever that float32 subtraction was exact (OFFSET 0, or integer numbers); NaN where
    scale · gen is 0 (nothing is left to recover)."""
    rows = np.asarray(channels, dtype=int)
    factor = cal.scale[rows] * cal.gen
    with np.errstate(all="ignore"):
        scaled = np.where(factor[:, None] != 0, values / factor[:, None], np.nan).astype(np.float32)
    return scaled + cal.offset[rows].astype(np.float32)[:, None]


def plate_analogs(values: Array, cal: AnalogCalibration, channels: Sequence[int]) -> tuple[Array, Array]:
    """A plate's channels, scaled (channels x samples, float64: ezc3d's samples, or for unsigned
    integer words ``(word - |OFFSET|) · SCALE · GEN_SCALE`` in ezc3d's order of operations), and
    the stored numbers they come from (float32, unsigned words as such), for the 16-bit
    unwrapping."""
    rows = np.asarray(channels, dtype=int)
    counts = stored_counts(values, cal, rows)
    if not cal.unsigned:
        return np.array(values, dtype=float), counts
    counts = np.where(counts < 0, counts + np.float32(65536), counts).astype(np.float32)
    off = cal.offset[rows].astype(np.float32)[:, None]
    return (counts - off).astype(float) * cal.scale[rows, None] * cal.gen, counts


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


WORD_RANGE = 65536
"""Counts a 16-bit analog word can hold; a sample that overflows it wraps by this much."""


def unwrap_16bit(counts: Array, unsigned: bool = False) -> dict:
    """Undo the wrap-around of a 16-bit analog channel (one channel's stored numbers, before
    ANALOG:OFFSET/SCALE): where consecutive samples jump by more than half of the 65536-count
    range, the signal very likely crossed the end of the range (+32767 -> -32768 or back); it is
    unwrapped when the step, less the range, is a plausible sample-to-sample change.

    Only a channel whose stored numbers all lie within the 16-bit range ([-32768, 32767], or
    [0, 65535] when unsigned) can have wrapped: others are left alone. A wrap is *plausible*
    when the unwrapped step is at most ``limit`` = max(8 x the 99.9th percentile of the
    channel's ordinary steps, 1024 counts), and never more than a quarter of the range; a jump
    of more than half the range whose unwrapped step is larger than that is *ambiguous* (a
    wrap or a genuine jump). The plausible wraps are undone (cumulative multiples of 65536).
    Unwrapping fixes the signal only up to one multiple of 65536 for the whole channel: the one
    taken keeps the channel nearest zero (smallest median magnitude), as a force-plate channel
    is about zero unloaded and swings both ways loaded; with an unloaded plate most of the time
    that is the multiple that leaves most samples as stored. Samples whose value depends on how
    the ambiguous jumps are read are reported, not changed.

    Returns a dict: ``offset`` (samples, multiples of 65536 counts to add, float), ``wraps``
    (plausible wraps undone), ``unwrapped`` (samples changed), ``ambiguous`` (bool mask of the
    samples that cannot be decided), ``jumps`` (ambiguous jumps), ``limit``."""
    x = np.asarray(counts, dtype=float)
    n = x.size
    none = {"offset": None, "wraps": 0, "unwrapped": 0, "ambiguous": None, "jumps": 0, "limit": 0.0}
    if n < 2:
        return none
    half = WORD_RANGE / 2
    lo, hi = (0.0, WORD_RANGE - 1.0) if unsigned else (-half, half - 1.0)
    with np.errstate(invalid="ignore"):
        step = np.diff(x)
        big = np.abs(step) > half
    if not big.any():
        return none
    finite = x[np.isfinite(x)]
    if finite.min() < lo or finite.max() > hi:
        return none  # not a 16-bit signal: its numbers go beyond what the word holds
    ordinary = np.abs(step[~big & np.isfinite(step)])
    typical = float(np.percentile(ordinary, 99.9)) if ordinary.size else 0.0
    limit = min(WORD_RANGE / 4, max(8.0 * typical, WORD_RANGE / 64))
    where = np.flatnonzero(big)
    direction = -np.sign(step[where])  # add the range after a downward wrap (+32767 -> -32768)
    plausible = np.abs(step[where] + direction * WORD_RANGE) <= limit

    def offsets(mask: Array) -> Array:
        k = np.zeros(n)
        np.add.at(k, where[mask] + 1, direction[mask])
        k = np.cumsum(k)
        best, best_size = 0.0, np.inf
        for m in np.unique(k):  # the global multiple: the one that keeps the channel nearest zero
            size = nanmedian(np.abs(x + (k - m) * WORD_RANGE))
            if size < best_size:
                best, best_size = m, size
        return (k - best) * WORD_RANGE

    k_plausible = offsets(plausible)
    ambiguous = None
    if not plausible.all():
        ambiguous = offsets(np.ones_like(plausible)) != k_plausible
    return {"offset": k_plausible, "wraps": int(plausible.sum()), "unwrapped": int(np.count_nonzero(k_plausible)),
            "ambiguous": ambiguous, "jumps": int((~plausible).sum()), "limit": limit}


def unwrap_plate_channels(p: Path, plate: str, params, cal: AnalogCalibration, idx: Array, counts: Array,
                          channels: Array, labels: list[str], units: list[str], notes: list[str]) -> Array | None:
    """:func:`unwrap_16bit` on each of a plate's channels: ``channels`` (scaled, channels x
    samples) is corrected in place (offset x 65536 x |SCALE| x GEN_SCALE added where a wrap was
    undone) and a note names the file, plate, channel and samples. Returns the mask of samples
    whose COP cannot be trusted (an ambiguous jump), or None."""
    unreliable = None
    fmt = _strings(_param(params, "ANALOG", "FORMAT"))
    bits = _first_number(_param(params, "ANALOG", "BITS"))
    for j, ch in enumerate(idx):
        info = unwrap_16bit(counts[j], cal.unsigned)
        if info["offset"] is None:
            continue
        label = labels[ch] if ch < len(labels) else f"channel {ch + 1}"
        unit = units[j] if j < len(units) and units[j] else "stored units"
        step = WORD_RANGE * cal.scale[ch] * cal.gen
        storage = (f"stored as {'float' if cal.is_float else 'integer'} words, ANALOG:FORMAT "
                   f"{fmt[0] if fmt else '(absent)'}, BITS {f'{bits:g}' if bits is not None else '(absent)'}, "
                   f"SCALE {cal.scale[ch]:g}, OFFSET {cal.offset[ch]:g}, GEN_SCALE "
                   f"{cal.gen:g}; the stored values lie within the 16-bit range, so a wrap is "
                   f"65536 counts = {abs(step):g} {unit}")
        what = f"{p.name}: {plate} channel {ch + 1} ({label})"
        if info["wraps"]:
            channels[j] += info["offset"] * (cal.scale[ch] * cal.gen)
            notes.append(f"{what}: 16-bit wrap-around undone: {info['wraps']} wraps, {info['unwrapped']} samples "
                         f"unwrapped by a multiple of 65536 counts ({storage})")
        if info["ambiguous"] is not None:
            bad = info["ambiguous"]
            unreliable = bad if unreliable is None else (unreliable | bad)
            notes.append(f"{what}: {info['jumps']} jumps of more than half the 16-bit range that are not clean "
                         f"wraps (unwrapped step > {info['limit']:g} counts): left as stored, COP set NaN on "
                         f"{int(bad.sum())} samples of {plate} whose value depends on them")
    return unreliable


def zero_frames(params, n_frames: int, notes: list[str]) -> tuple[int, int] | None:
    """FORCE_PLATFORM:ZERO as (first, last) 1-based marker frames of the file when it names a
    baseline within the file's ``n_frames`` ([0, 0] or last < first: none, no note); a range
    beyond the file is not applied (a note says so)."""
    zero = _numbers(_param(params, "FORCE_PLATFORM", "ZERO"))
    if zero.size < 2 or not np.all(np.isfinite(zero[:2])):
        return None
    first, last = int(zero[0]), int(zero[1])
    if first < 1 or last < first:
        return None
    if last > n_frames:
        notes.append(f"FORCE_PLATFORM:ZERO = [{first}, {last}] lies beyond the file's {n_frames} frames: "
                     f"not applied")
        return None
    return first, last


ZERO_MAX_BASELINE_N = 50.0
"""A FORCE_PLATFORM:ZERO baseline whose vertical force is larger than this (N) is not applied:
the plate was loaded during those frames (a foot on it, a cropped trial), not merely offset."""


def zero_baseline(p: Path, name: str, d: dict, channels: Array, frames: tuple[int, int], per_frame: int,
                  units: list[str], length_scale: float, notes: list[str]) -> None:
    """Subtract from each of a plate's channels (channels x samples, in place) its mean over the
    samples of the marker frames ``frames`` (FORCE_PLATFORM:ZERO, 1-based, inclusive), unless
    that mean amounts to a vertical force above :data:`ZERO_MAX_BASELINE_N`; a channel without
    a finite sample there is left alone. A note gives the baselines, or why none was removed."""
    first, last = frames
    window = slice((first - 1) * per_frame, last * per_frame)
    with quiet_nan():
        base = np.nanmean(channels[:, window], axis=1)
    base = np.where(np.isfinite(base), base, 0.0)
    force, _ = plate_wrench(p, d["index"], d["type"], base[:, None], d["origin"], d["cal"], units, length_scale, [])
    what = f"{name}: FORCE_PLATFORM:ZERO (mean of frames {first}-{last}, {window.stop - window.start} samples)"
    if abs(force[0, 2]) > ZERO_MAX_BASELINE_N:
        notes.append(f"{what}: not applied, its vertical force is {abs(force[0, 2]):.4g} N (more than "
                     f"{ZERO_MAX_BASELINE_N:g} N: the plate is loaded in those frames)")
        return
    channels -= base[:, None]
    values = ", ".join(f"{b:.4g}" + (f" {u}" if u else "") for b, u in zip(base, units))
    notes.append(f"{what}: baseline removed per channel: {values}")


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
             cop_threshold_n: float = COP_MIN_VERTICAL_FORCE_N, marker_units: str | None = None) -> Trial:
    """Read a C3D file into a Trial (SI, Z-up lab). See the module docstring for the details.

    ``markers``: keep only these labels, in this order (MissingItemError names any absent one).
    ``vertical_axis``: 'auto' or 'x'/'y'/'z' (optionally '+'/'-' signed) for the file's up axis.
    ``marker_units``: 'mm', 'cm' or 'm' in place of POINT:UNITS (which is otherwise checked
    against the data: ``readers.check_marker_units``); it scales the plates' geometry too.
    """
    p = check_file(path)
    try:
        layout = c3d_layout(p)
    except TrialFileError:
        raise
    except OSError as exc:
        raise TrialFileError(p, "file", "a readable file", f"{type(exc).__name__}: {exc}") from exc
    except Exception as exc:  # a header or parameter record the checks did not foresee
        raise TrialFileError(p, "C3D structure", "a readable C3D header and parameter section",
                             f"{type(exc).__name__}: {exc}") from exc
    if layout["frames"] == 0:  # ezc3d would read one frame of whatever follows the parameters
        raise TrialFileError(p, "C3D frame count (header first/last frame, POINT:FRAMES)", "at least 1 frame",
                             f"0 frames (header frames {layout['first_frame']} to {layout['last_frame']})")
    c = read_ezc3d(p, layout)
    try:
        with quiet_nan():  # corrupt samples (NaN, inf) stay NaN without warnings
            return _trial_from_ezc3d(p, c, layout, markers, vertical_axis, subject, cop_threshold_n, marker_units)
    except TrialFileError:
        raise
    except Exception as exc:  # malformed parameters: wrap, name the file
        raise TrialFileError(p, "C3D parameters", "consistent POINT/ANALOG/FORCE_PLATFORM groups",
                             f"{type(exc).__name__}: {exc}") from exc


C3D_MAX_HEADER_FRAMES = 65_535
"""Most frames the C3D header's 16-bit frame words (and an INT POINT:FRAMES) can say; ezc3d 1.7.2
reads no more than this many, whatever the file holds."""


def check_frames_fit(path: Path, layout: dict, words_per_frame: int, word: int) -> None:
    """The data section holds the frames the file announces (``layout['frames']``) and not more:
    a file whose size holds more whole frames than that, beyond the last 512-byte block's padding
    (a trial over 65,535 frames, which the 16-bit header cannot count and ezc3d reads only 65,535
    of), is refused naming both counts rather than cut silently. Sets ``layout['frames_in_file']``."""
    data_start = layout["data_start"]
    frame_bytes = words_per_frame * word
    if data_start < 2 or frame_bytes <= 0:
        return
    data_bytes = layout["size"] - (data_start - 1) * 512
    in_file = max(data_bytes, 0) // frame_bytes
    layout["frames_in_file"] = in_file
    announced = layout["frames"]
    if announced < 1:
        return  # a file announcing no frame is refused as such (a trial needs at least 1)
    if in_file > announced and data_bytes - announced * frame_bytes >= 512:
        raise TrialFileError(
            path, "C3D frame count",
            f"the {announced} frames the header (frames {layout['first_frame']} to {layout['last_frame']}) and "
            f"POINT:FRAMES announce",
            f"a data section of {data_bytes} bytes: room for {in_file} frames of {frame_bytes} bytes (its last "
            f"block's padding included)",
            f"a trial over {C3D_MAX_HEADER_FRAMES:,} frames: the header cannot count them and ezc3d reads only "
            f"{C3D_MAX_HEADER_FRAMES:,}; refused rather than cut. Export it in parts of at most "
            f"{C3D_MAX_HEADER_FRAMES:,} frames" if in_file > C3D_MAX_HEADER_FRAMES else
            "more frames than announced: refused rather than read in part")


def read_ezc3d(p: Path, layout: dict):
    """The header and parameters of the file as ezc3d reads them (``c["header"]``,
    ``c["parameters"]``; its exceptions wrapped into TrialFileError naming the file), from a copy
    of the file's header and parameter section alone: ezc3d 1.7.2 has no header-only read, and
    its reading of the data section builds an object per sample (110-140 ms for a 300-point
    trial, 20 times what :func:`read_data_section` takes). The copy holds the first frame (ezc3d's
    python layer needs one) and ezc3d reconciles POINT:FRAMES to it: ``layout['frames']``
    (:func:`c3d_layout`) is the count to use."""
    import tempfile

    import ezc3d

    frame_bytes = (layout["points"] * 4 + layout["analog_per_frame"]) * (4 if layout["float"] else 2)
    end = max(layout["param_end"], (max(layout["data_start"], 2) - 1) * 512) + frame_bytes
    try:
        temporary = tempfile.TemporaryDirectory(prefix="legfoot_c3d_")
    except OSError as exc:
        raise TrialFileError(p, "C3D header and parameters", "a temporary folder for a copy of them",
                             f"{type(exc).__name__}: {exc}") from exc
    with temporary as folder:
        copy = Path(folder) / "header.c3d"
        try:
            copy.write_bytes(layout["bytes"][:end])  # and one frame: ezc3d's python Data needs a frame 0
        except OSError as exc:
            raise TrialFileError(p, "C3D header and parameters", f"a copy of them written to {copy}",
                                 f"{type(exc).__name__}: {exc}") from exc
        try:
            return ezc3d.c3d(str(copy))
        except Exception as exc:  # RuntimeError, ValueError, IndexError ... from the C++ reader
            raise TrialFileError(p, "C3D structure", "a C3D file ezc3d can read",
                                 f"{type(exc).__name__}: {exc}") from exc


def read_data_section(p: Path, layout: dict, header, params) -> tuple[Array, Array]:
    """The data section as ezc3d reads it, bit for bit (a test compares the two on every shared
    trial and on hand-built integer, DEC and float files): (markers (frames, points, 3) float64
    in POINT:UNITS, NaN where the residual word is negative; analogs (channels, samples) float64,
    ``(float32(stored) - float32(|OFFSET|)) · SCALE · GEN_SCALE``). Words are float32 (DEC
    floats: 16-bit halves swapped, / 4) or int16 (markers times POINT:SCALE), frame by frame:
    the points' x, y, z and residual words, then the analog samples, sample by sample. Raises
    TruncatedFileError when the file ends before ``layout['frames']`` complete frames."""
    buf: bytes = layout["bytes"]
    n_frames = int(layout["frames"])
    n_points = int(header["points"]["size"])
    n_channels = int(header["analogs"]["size"])
    per_frame = int(round(float(header["analogs"]["frame_rate"]) / float(header["points"]["frame_rate"]))) \
        if n_channels else 0
    words = 4 * n_points + n_channels * per_frame
    start = (int(layout["data_start"]) - 1) * 512
    width = 4 if layout["float"] else 2
    complete = max(len(buf) - start, 0) // (words * width) if words else n_frames
    if complete < n_frames:
        raise TruncatedFileError(p, "C3D data section", f"{n_frames} frames (POINT:FRAMES or the header)",
                                 f"{complete} complete frames")
    count = n_frames * words
    if not layout["float"]:
        w: Array = np.frombuffer(buf, "<i2", count=count, offset=start).astype(float)
    elif layout["processor"] == 85:  # DEC: the 16-bit halves of each word swapped, the exponent 2 above IEEE
        halves = np.frombuffer(buf, "<u2", count=2 * count, offset=start).reshape(-1, 2)[:, ::-1]
        w = (np.ascontiguousarray(halves).view("<f4").reshape(-1) / np.float32(4.0)).astype(np.float32)
    else:
        w = np.frombuffer(buf, "<f4", count=count, offset=start)
    w = w.reshape(n_frames, words)
    pts = w[:, :4 * n_points].reshape(n_frames, n_points, 4)
    if layout["float"]:
        xyz = pts[..., :3].astype(float)
    else:
        xyz = pts[..., :3] * _first_number(_param(params, "POINT", "SCALE", [1.0]))
    xyz[pts[..., 3] < 0] = np.nan
    stored = w[:, 4 * n_points:].reshape(n_frames * per_frame, n_channels).T.astype(np.float32)
    cal = AnalogCalibration.from_params(params, n_channels, layout["float"])
    analogs = (stored - cal.offset.astype(np.float32)[:, None]).astype(float) * cal.scale[:, None] * cal.gen
    return xyz, analogs


def _trial_from_ezc3d(p: Path, c, layout: dict, wanted: Sequence[str] | None, vertical_axis: str,
                      subject_override: dict[str, float] | None, threshold_n: float,
                      marker_units: str | None = None) -> Trial:
    import ezc3d

    notes: list[str] = [f"C3D header and parameters read with ezc3d {ezc3d.__version__}, its data section as "
                        f"ezc3d reads it; processor type {layout['processor']} "
                        f"({PROCESSORS[layout['processor']]}), {'float' if layout['float'] else 'integer'} storage"]
    params = c["parameters"]
    rate = float(c["header"]["points"]["frame_rate"])
    first0 = int(c["header"]["points"]["first_frame"])  # 0-based
    if not rate > 0:
        raise TrialFileError(p, "C3D header point rate", "a positive rate", rate)
    # (frames, points, 3) in file units, NaN where the residual is negative; (channels, samples) scaled
    points, analog_samples = read_data_section(p, layout, c["header"], params)
    n_frames, n_points = int(points.shape[0]), int(points.shape[1])

    # ---- markers
    labels = point_labels(params)
    if len(labels) < n_points:
        labels += [f"POINT{i + 1}" for i in range(len(labels), n_points)]
        notes.append("POINT:LABELS shorter than POINT:USED; unnamed points labelled POINT<n>")
    labels = labels[:n_points]
    model_outputs = set()
    for g in MODEL_OUTPUT_GROUPS:
        model_outputs.update(_strings(_param(params, "POINT", g)))
    keep = [i for i, lab in enumerate(labels) if lab not in model_outputs]
    if len(keep) < n_points:
        notes.append(f"left out {n_points - len(keep)} model-output points (POINT:{'/'.join(MODEL_OUTPUT_GROUPS)})")
    # (frames, markers, 3) as stored, then in m, NaN where the residual is negative or the sample is (0, 0, 0)
    xyz = np.ascontiguousarray(points[:, keep, :])
    unit_list = _strings(_param(params, "POINT", "UNITS"))
    stated = unit_list[0] if unit_list and unit_list[0] else None
    if stated is None and marker_units is None:
        with quiet_nan():
            big = np.nanmedian(np.abs(xyz)) > 10.0 if np.isfinite(xyz).any() else True
        scale, unit, check = (1e-3 if big else 1.0), ("mm" if big else "m"), False
        notes.append(f"POINT:UNITS absent; marker units guessed as {unit} from magnitudes")
    else:
        scale, unit, check = resolve_marker_unit(p, "field POINT:UNITS", stated, marker_units, "mm", notes)
    zero = (xyz[..., 0] == 0) & (xyz[..., 1] == 0) & (xyz[..., 2] == 0)
    xyz *= np.where(zero, np.nan, scale)[..., None]
    if check:
        check_marker_units(p, "field POINT:UNITS", unit, xyz)
    labels = [labels[i] for i in keep]
    if len(set(labels)) < len(labels):
        seen: set[str] = set()
        dupes = sorted({lab for lab in labels if lab in seen or seen.add(lab)})
        notes.append(f"duplicate marker labels (the first is used by name): {dupes}")
    labels, xyz = select_markers(p, labels, xyz, wanted)

    # ---- plates: geometry first (it tells the vertical)
    plate_defs = _plate_definitions(p, params, scale, notes)
    hint = None
    y_screen = _strings(_param(params, "POINT", "Y_SCREEN"))
    if y_screen and re.fullmatch(r"[+-]?[XYZxyz]", y_screen[0]):
        s = y_screen[0]
        hint = ("XYZ".index(s[-1].upper()), -1 if s.startswith("-") else 1, f"POINT:Y_SCREEN = {s}")
    reference = marker_reference(xyz)  # median marker position: the up side of the plates
    rot, vnotes = resolve_vertical(vertical_axis, p, positions_m=xyz, marker_median=reference,
                                   plate_corners_m=[d["corners"] for d in plate_defs], parameter_hint=hint)
    notes += vnotes
    up_file = rot[:, 2]

    plates: list[ForcePlateData] = []
    if plate_defs:
        analogs = analog_samples
        n_channels = int(analogs.shape[0])
        per_frame = int(round(float(c["header"]["analogs"]["frame_rate"]) / rate))
        analog_rate = per_frame * rate
        n_samples = n_frames * per_frame
        cal = AnalogCalibration.from_params(params, n_channels, layout["float"])
        analog_units = _strings(_param(params, "ANALOG", "UNITS"))
        analog_labels = _strings(_param(params, "ANALOG", "LABELS"))
        notes.append("analog samples: (stored - |ANALOG:OFFSET|) * ANALOG:SCALE * ANALOG:GEN_SCALE"
                     + (" (ANALOG:FORMAT UNSIGNED: integer words read as unsigned)" if cal.unsigned else ""))
        baseline = zero_frames(params, n_frames, notes)
        time = np.arange(n_samples) / analog_rate
        for d in plate_defs:
            idx = d["channels"]
            if idx.size and (idx.min() < 0 or idx.max() >= n_channels):
                raise TrialFileError(p, f"plate {d['index'] + 1} FORCE_PLATFORM:CHANNEL",
                                     f"channels 1..{n_channels}", (idx + 1).tolist())
            name = f"FP{d['index'] + 1}"
            units = [analog_units[i] if i < len(analog_units) else "" for i in idx]
            channels, counts = plate_analogs(analogs[idx, :n_samples], cal, idx)
            wnotes: list[str] = []
            unreliable = unwrap_plate_channels(p, name, params, cal, idx, counts, channels, analog_labels, units,
                                               wnotes)
            if baseline is not None:
                zero_baseline(p, name, d, channels, baseline, per_frame, units, scale, wnotes)
            pnotes: list[str] = []
            force, moment_c = plate_wrench(p, d["index"], d["type"], channels, d["origin"], d["cal"],
                                           units, scale, pnotes)
            cop_p, free_p = cop_and_free_moment(force, moment_c)
            if d["type"] in (2, 3):  # their channels are in ANALOG:UNITS (TYPE 4: CAL_MATRIX outputs)
                stated = ", ".join(sorted(set(u for u in units if u))) or "absent: N and N·POINT:UNITS assumed"
                check_plate_units(p, f"field ANALOG:UNITS ({name} channels {(idx + 1).tolist()})", name, force,
                                  cop_p if unreliable is None else np.where(unreliable[:, None], np.nan, cop_p),
                                  float(np.max(np.linalg.norm(d["corners"] - d["corners"].mean(axis=0), axis=1))),
                                  stated)
            if unreliable is not None:
                cop_p[unreliable] = np.nan
                free_p[unreliable] = np.nan  # -> 0 in plate_in_lab, as wherever the COP is NaN
            r_p, centre = plate_frame(d["corners"])
            f_file = force @ r_p.T
            cop_file = cop_p @ r_p.T + centre
            free_file = free_p @ r_p.T
            sign = ground_on_foot_sign(f_file, plate_up(r_p, centre, None, up_file, reference=reference),
                                       threshold_n)
            desc = f"{name}: C3D TYPE {d['type']}"
            if sign is None:
                desc += ", never loaded (channels kept as stored)"
                sign = 1
            elif sign > 0:
                desc += ", channels hold the force of the plate on the foot (kept)"
            else:
                desc += ", channels hold the force of the foot on the plate (negated)"
            notes.append(desc + (f"; channel units {sorted(set(u for u in units if u))}" if any(units) else ""))
            notes.extend(wnotes)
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


__all__ = ["read_c3d", "c3d_layout", "read_ezc3d", "read_data_section", "point_labels", "subject_from_params", "events_from_params",
           "AnalogCalibration", "stored_counts", "plate_analogs", "unwrap_16bit", "plate_wrench",
           "cop_and_free_moment"]
