"""C3D reader: markers, force plates (computed here), subject data and events.

The header, parameter and data sections are parsed here with numpy (Intel, DEC and MIPS
processor formats, float or integer storage): ~1.5 ms for a 4 MB Vicon trial where ezc3d takes
~70 ms to build its per-sample objects. The values are those ezc3d reads, bit for bit (a test
checks every parameter, marker sample and analog sample of the shared trials), including how
ezc3d reconciles the header with POINT:FRAMES/RATE/USED and ANALOG:USED/RATE; ezc3d itself is
only used by the tests, as the reference.

What it does with a C3D file, in SI units and a Z-up lab frame (see ``readers`` for the lab):

* **Markers**: POINT:LABELS (+ LABELS2, LABELS3 ... past 255 points), scaled by POINT:UNITS
  (mm, cm or m). Points that Vicon lists in POINT:ANGLES/FORCES/MOMENTS/POWERS/SCALARS/
  REACTIONS are model outputs in other units, not markers: they are left out (a note says how
  many). A sample with a negative residual (the C3D "invalid" flag) or exactly (0, 0, 0) is NaN.
* **Force plates** of TYPE 2, 3 and 4 are computed here from the analog channels and the
  FORCE_PLATFORM parameters, not by ezc3d's platform module (a test compares the two):

  - the analog samples are ``(stored - |ANALOG:OFFSET|) · ANALOG:SCALE · ANALOG:GEN_SCALE``
    (as ezc3d; a test re-reads raw words from the file to check it; integer words are signed,
    or unsigned when ANALOG:FORMAT is UNSIGNED, as the C3D manual says);
    channel units from ANALOG:UNITS (N, kN; N·mm, N·m), type 4 outputs in N and N·POINT:UNITS;
  - **16-bit wrap-around**: a plate channel whose stored numbers all lie within the range of a
    16-bit word but jump by nearly the whole range (65536 counts, i.e. 65536 · |SCALE| ·
    GEN_SCALE in the channel's unit) between two samples has overflowed the word (NP1001a16's
    moments: integer N·mm stored as floats, wrapped at ±32768 N·mm although ANALOG:BITS says
    12). Clean wraps are undone (:func:`unwrap_16bit`; a note names the file, plate, channel and
    the samples unwrapped); samples that depend on a jump that is not a clean wrap keep their
    stored value and get a NaN COP (and a zero free moment), with a note;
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
from .readers import (COP_MIN_VERTICAL_FORCE_N, check_file, ground_on_foot_sign, length_unit_scale, marker_reference,
                      nanmedian, plate_frame, plate_in_lab, plate_up, quiet_nan, resolve_vertical, select_markers)

MODEL_OUTPUT_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS")
FORCE_UNITS = {"n": 1.0, "newton": 1.0, "newtons": 1.0, "kn": 1000.0}
MOMENT_UNITS = {"nmm": 1e-3, "n.mm": 1e-3, "n*mm": 1e-3, "n·mm": 1e-3, "nm": 1.0, "n.m": 1.0, "n*m": 1.0,
                "n·m": 1.0, "knm": 1000.0}  # keys lower case, spaces removed
PLATE_CHANNELS = {2: 6, 3: 8, 4: 6}


# --------------------------------------------------------------------------------------------
# Raw header check (before the sections are parsed: a truncated file is named as such)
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
# Parameter and data sections (read here with numpy; ezc3d reads the same values, a test checks)
# --------------------------------------------------------------------------------------------

PARAM_TYPES = {-1: "CHAR", 1: "BYTE", 2: "INT", 4: "FLOAT"}


def _dec_to_ieee(raw: Array) -> Array:
    """DEC (VAX F) floats, as 4-byte groups, to IEEE float32: the two 16-bit halves swapped and
    the exponent lowered by 2 (a factor 4), as ezc3d and the C3D manual do it."""
    b = np.asarray(raw, dtype=np.uint8).reshape(-1, 4)
    out = np.empty_like(b)
    out[:, 0], out[:, 1], out[:, 2] = b[:, 2], b[:, 3], b[:, 0]
    out[:, 3] = np.where(b[:, 1] != 0, b[:, 1] - 1, b[:, 1])
    return out.reshape(-1).view("<f4")


def _floats(buf, offset: int, count: int, processor: int) -> Array:
    """``count`` float32 words at ``offset`` in the file's processor format, as float32."""
    if processor == 85:
        return _dec_to_ieee(np.frombuffer(buf, dtype=np.uint8, count=4 * count, offset=offset))
    return np.frombuffer(buf, dtype=(">f4" if processor == 86 else "<f4"), count=count, offset=offset)


def _c3d_string(raw: bytes) -> str:
    raw = raw.replace(b"\x00", b"")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return text.rstrip(" ")


def _c3d_strings(data: bytes, width: int) -> list[str]:
    """Consecutive ``width``-byte strings, NULs dropped, trailing spaces removed (as ezc3d)."""
    if data.isascii():
        text = data.decode("ascii")
        if "\x00" in text:
            return [text[k:k + width].replace("\x00", "").rstrip(" ") for k in range(0, len(text), width)]
        return [text[k:k + width].rstrip(" ") for k in range(0, len(text), width)]
    return [_c3d_string(data[k:k + width]) for k in range(0, len(data), width)]


def read_parameters(buf: bytes, param_start: int, processor: int) -> dict:
    """The parameter section as ``{group: {name: {"type", "value", "description"}}}`` with the
    values as ezc3d gives them: INT/BYTE as int arrays and FLOAT as float arrays shaped by the
    dimensions (first index fastest), CHAR as a list of strings (first dimension = length, NULs
    dropped, trailing spaces removed). Records are followed by their "offset to next" word."""
    endian = ">" if processor == 86 else "<"
    u16 = struct.Struct(endian + "H")
    i16 = np.dtype(endian + "i2")
    size = len(buf)
    groups: dict[int, str] = {}
    by_group: dict[int, dict] = {}
    pos = param_start + 4
    while pos + 2 <= size:
        n_chars = buf[pos] - 256 if buf[pos] > 127 else buf[pos]
        if n_chars == 0:
            break
        gid = buf[pos + 1] - 256 if buf[pos + 1] > 127 else buf[pos + 1]
        at = pos + 2 + abs(n_chars)
        name = _c3d_string(buf[pos + 2:at])
        offset_next = u16.unpack_from(buf, at)[0]
        nxt = at + offset_next if offset_next else 0
        at += 2
        if gid < 0:
            groups[-gid] = name
        elif gid > 0:
            type_code = buf[at] - 256 if buf[at] > 127 else buf[at]
            if type_code not in PARAM_TYPES:
                raise ValueError(f"parameter {name}: type {type_code} (expected -1, 1, 2 or 4)")
            n_dims = buf[at + 1]
            dims = list(buf[at + 2:at + 2 + n_dims])
            if len(dims) < n_dims:
                raise ValueError(f"parameter {name}: dimensions past the end of the file")
            at += 2 + n_dims
            count = 1
            for dim in dims:
                count *= dim
            if type_code == -1:
                data = buf[at:at + count]
                if len(data) < count:
                    raise ValueError(f"parameter {name}: {count} characters past the end of the file")
                width = dims[0] if dims else 1
                if len(dims) <= 1:
                    value = [_c3d_string(data)] if width else []
                elif width:
                    value = _c3d_strings(data, width)
                else:  # zero-length strings: still one (empty) string per element
                    value = [""] * int(np.prod(dims[1:]))
            else:
                nbytes = abs(type_code)
                if at + count * nbytes > size:
                    raise ValueError(f"parameter {name}: {count} values past the end of the file")
                if type_code == 4:
                    flat = _floats(buf, at, count, processor).astype(float)
                else:
                    flat = np.frombuffer(buf, np.int8 if type_code == 1 else i16, count, at).astype(int)
                value = flat.reshape(dims if dims else [1], order="F")
            at += count * abs(type_code)
            desc_len = buf[at] if at < size else 0
            desc = _c3d_string(buf[at + 1:at + 1 + desc_len])
            by_group.setdefault(gid, {})[name] = {"type": PARAM_TYPES[type_code], "value": value,
                                                  "description": desc}
        if not nxt or nxt <= pos:
            break
        pos = nxt
    params: dict[str, dict] = {}
    for gid, name in groups.items():
        params.setdefault(name, {}).update(by_group.pop(gid, {}))
    for gid, entries in by_group.items():  # parameters of an undeclared group
        params.setdefault(f"GROUP{gid}", {}).update(entries)
    return params


def _int_param(params, group: str, name: str) -> int | None:
    v = _first_number(_param(params, group, name))
    if v is None or not np.isfinite(v):
        return None
    return int(v)


def read_c3d_raw(path: Path, layout: dict) -> dict:
    """Header, parameters and data section of a C3D, read with numpy (a test checks every
    value against ezc3d). The header is reconciled with the parameters as ezc3d does it:
    POINT:FRAMES (when non-zero), POINT:RATE, POINT:USED, ANALOG:USED and ANALOG:RATE /
    POINT:RATE samples per frame override the header words.

    Returns a dict: ``params``; ``first_frame`` (0-based), ``rate``, ``n_frames``,
    ``n_points``, ``n_analogs``, ``samples_per_frame``; the data ``block`` (frames, words per
    frame) as stored (float32 or int16, not copied) that :func:`raw_points`,
    :func:`raw_analog_counts` and :func:`scale_analogs` decode; the per-channel
    ``analog_scale`` (ANALOG:SCALE, 1 where missing), ``analog_offset`` (|ANALOG:OFFSET|, 0
    where missing) and ``analog_gen_scale``. TruncatedFileError when the data section holds
    fewer frames than announced."""
    buf = path.read_bytes()
    processor, is_float = layout["processor"], layout["float"]
    endian = ">" if processor == 86 else "<"
    params = read_parameters(buf, (buf[0] - 1) * 512, processor)
    words = np.frombuffer(buf, endian + "u2", 12, 0)
    first_word, last_word = int(words[3]), int(words[4])
    first0 = first_word - 1 if first_word else 0
    last0 = last_word - 1 if (last_word and first_word) else last_word
    header_rate = float(_floats(buf, 20, 1, processor)[0])
    n_frames = last0 - first0 + 1

    frames_param = _param(params, "POINT", "FRAMES")
    if frames_param is not None and np.size(frames_param):
        f = float(np.ravel(frames_param)[0])
        if np.ravel(frames_param).dtype.kind == "i" and f < 0:
            f += 65536.0  # an INT parameter holding an unsigned count
        if int(f) != 0 and int(f) != n_frames:
            n_frames = int(f)
    rate = header_rate
    point_rate = _first_number(_param(params, "POINT", "RATE"))
    n_points = _int_param(params, "POINT", "USED")
    n_points = int(words[1]) if n_points is None else n_points
    if point_rate is not None and int(point_rate * 1e4) != int(header_rate * 1e4):
        if not (point_rate == 0.0 and n_points != 0):
            rate = float(np.float32(point_rate))
    per_frame = int(words[9])
    analog_rate_param = _first_number(_param(params, "ANALOG", "RATE"))
    if point_rate is not None and int(point_rate) == 0:
        per_frame = 1
    elif point_rate is not None and analog_rate_param is not None:
        if int(analog_rate_param / point_rate) != per_frame and not (per_frame == 1 and "SHADOW" in params):
            per_frame = int(analog_rate_param / point_rate)
    n_analogs = _int_param(params, "ANALOG", "USED")
    if n_analogs is None:
        n_analogs = int(words[2]) // per_frame if per_frame else 0
    if per_frame == 0:
        n_analogs = 0
    if n_points < 0 or n_analogs < 0 or n_frames < 0:
        raise ValueError(f"negative counts: {n_points} points, {n_analogs} analog channels, {n_frames} frames")

    word = 4 if is_float else 2
    frame_words = 4 * n_points + per_frame * n_analogs
    start = (int(words[8]) - 1) * 512
    available = (len(buf) - start) // (frame_words * word) if frame_words and start >= 0 else 0
    if n_frames and frame_words and available < n_frames:
        raise TruncatedFileError(path, "C3D data section",
                                 f"{n_frames} frames of {n_points} points and {per_frame} x {n_analogs} analog values",
                                 f"{max(available, 0)} complete frames")
    count = n_frames * frame_words
    if is_float:
        block = _floats(buf, start, count, processor).reshape(n_frames, frame_words)
    else:
        block = np.frombuffer(buf, endian + "i2", count, start).reshape(n_frames, frame_words)
    if is_float:  # the residual word's sign flags an invalid sample: the sign bit of the 4th float
        sign_bytes = np.frombuffer(buf, np.uint8, count * 4, start).reshape(n_frames, frame_words * 4)
        sign_bytes = sign_bytes[:, {84: 15, 85: 13, 86: 12}[processor]:16 * n_points:16]
        point_scale = 1.0
    else:  # ... or of the 4th 16-bit word
        sign_bytes = None
        point_scale = _first_number(_param(params, "POINT", "SCALE"))
        point_scale = abs(point_scale) if point_scale else abs(float(_floats(buf, 12, 1, processor)[0]))

    fmt = _strings(_param(params, "ANALOG", "FORMAT"))
    unsigned = not is_float and bool(fmt) and fmt[0].upper() == "UNSIGNED"
    scales = _numbers(_param(params, "ANALOG", "SCALE"))
    offsets = _numbers(_param(params, "ANALOG", "OFFSET"))
    for name in ("SCALE", "OFFSET"):
        k = 2
        while _param(params, "ANALOG", f"{name}{k}") is not None:
            more = _numbers(_param(params, "ANALOG", f"{name}{k}"))
            if name == "SCALE":
                scales = np.concatenate([scales, more])
            else:
                offsets = np.concatenate([offsets, more])
            k += 1
    gen = _first_number(_param(params, "ANALOG", "GEN_SCALE"))
    scale_ch, offset_ch = np.ones(n_analogs), np.zeros(n_analogs)
    m = min(n_analogs, scales.size)
    scale_ch[:m] = scales[:m]
    m = min(n_analogs, offsets.size)
    offset_ch[:m] = np.abs(offsets[:m])
    return {"params": params, "processor": processor, "float": is_float, "first_frame": first0, "rate": rate,
            "n_frames": n_frames, "n_points": n_points, "n_analogs": n_analogs, "samples_per_frame": per_frame,
            "block": block, "sign_bytes": sign_bytes, "point_scale": point_scale,
            "analog_unsigned": unsigned, "analog_scale": scale_ch, "analog_offset": offset_ch,
            "analog_gen_scale": 1.0 if gen is None else gen,
            "short_scale_or_offset": scales.size < n_analogs or offsets.size < n_analogs}


def raw_points(raw: dict, columns: Sequence[int] | None = None, scale: float = 1.0,
               zeros_invalid: bool = False) -> Array:
    """Marker samples (frames, points, 3) of the ``columns`` points (all by default) as stored
    (integer files: times POINT:SCALE) times ``scale``, NaN where the residual word is negative
    (as ezc3d) and, with ``zeros_invalid``, where the sample is exactly (0, 0, 0)."""
    n_points, n_frames = raw["n_points"], raw["n_frames"]
    cols = np.arange(n_points) if columns is None else np.asarray(columns, dtype=int)
    pts = raw["block"][:, :4 * n_points].reshape(n_frames, n_points, 4)
    xyz = np.empty((n_frames, cols.size, 3))
    cuts = np.flatnonzero(np.diff(cols) != 1) + 1  # copy runs of consecutive points as slices
    for a, b in zip(np.concatenate(([0], cuts)), np.concatenate((cuts, [cols.size]))):
        if b > a:
            xyz[:, a:b, :] = pts[:, cols[a]:cols[a] + (b - a), :3]
    if raw["float"]:
        invalid = (raw["sign_bytes"][:, cols] & 0x80) != 0
    else:
        xyz *= raw["point_scale"]  # int16 -> float is exact, as ezc3d's float(int) * POINT:SCALE
        invalid = pts[:, cols, 3] < 0
    if zeros_invalid:
        invalid |= (xyz[..., 0] == 0) & (xyz[..., 1] == 0) & (xyz[..., 2] == 0)
    xyz *= np.where(invalid, np.nan, scale)[..., None]
    return xyz


def raw_analog_counts(raw: dict, channels: Sequence[int] | None = None) -> Array:
    """The stored analog numbers (channels, samples) of ``channels`` (all by default), float32
    (integer files: signed words, or unsigned when ANALOG:FORMAT is UNSIGNED)."""
    n_analogs, per_frame = raw["n_analogs"], raw["samples_per_frame"]
    rows = np.arange(n_analogs) if channels is None else np.asarray(channels, dtype=int)
    data = raw["block"][:, 4 * raw["n_points"]:].reshape(raw["n_frames"] * per_frame, n_analogs)[:, rows].T
    if raw["analog_unsigned"]:
        data = data.astype(np.int32) & 0xFFFF  # the same words read as unsigned
    return data.astype(np.float32)


def scale_analogs(raw: dict, channels: Sequence[int], counts: Array) -> Array:
    """(counts - |ANALOG:OFFSET|) · ANALOG:SCALE · ANALOG:GEN_SCALE per channel, in ezc3d's order
    of operations (the subtraction in float32), float64."""
    rows = np.asarray(channels, dtype=int)
    off = raw["analog_offset"][rows].astype(np.float32)[:, None]
    return (np.asarray(counts, dtype=np.float32) - off).astype(float) * raw["analog_scale"][rows, None] \
        * raw["analog_gen_scale"]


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


def unwrap_plate_channels(p: Path, plate: str, raw: dict, idx: Array, counts: Array, channels: Array,
                          labels: list[str], units: list[str], notes: list[str]) -> Array | None:
    """:func:`unwrap_16bit` on each of a plate's channels: ``channels`` (scaled, channels x
    samples) is corrected in place (offset x 65536 x |SCALE| x GEN_SCALE added where a wrap was
    undone) and a note names the file, plate, channel and samples. Returns the mask of samples
    whose COP cannot be trusted (an ambiguous jump), or None."""
    unreliable = None
    fmt = _strings(_param(raw["params"], "ANALOG", "FORMAT"))
    bits = _first_number(_param(raw["params"], "ANALOG", "BITS"))
    for j, ch in enumerate(idx):
        info = unwrap_16bit(counts[j], raw["analog_unsigned"])
        if info["offset"] is None:
            continue
        label = labels[ch] if ch < len(labels) else f"channel {ch + 1}"
        unit = units[j] if j < len(units) and units[j] else "stored units"
        step = WORD_RANGE * raw["analog_scale"][ch] * raw["analog_gen_scale"]
        storage = (f"stored as {'float' if raw['float'] else 'integer'} words, ANALOG:FORMAT "
                   f"{fmt[0] if fmt else '(absent)'}, BITS {f'{bits:g}' if bits is not None else '(absent)'}, "
                   f"SCALE {raw['analog_scale'][ch]:g}, OFFSET {raw['analog_offset'][ch]:g}, GEN_SCALE "
                   f"{raw['analog_gen_scale']:g}; the stored values lie within the 16-bit range, so a wrap is "
                   f"65536 counts = {abs(step):g} {unit}")
        what = f"{p.name}: {plate} channel {ch + 1} ({label})"
        if info["wraps"]:
            channels[j] += info["offset"] * (raw["analog_scale"][ch] * raw["analog_gen_scale"])
            notes.append(f"{what}: 16-bit wrap-around undone: {info['wraps']} wraps, {info['unwrapped']} samples "
                         f"unwrapped by a multiple of 65536 counts ({storage})")
        if info["ambiguous"] is not None:
            bad = info["ambiguous"]
            unreliable = bad if unreliable is None else (unreliable | bad)
            notes.append(f"{what}: {info['jumps']} jumps of more than half the 16-bit range that are not clean "
                         f"wraps (unwrapped step > {info['limit']:g} counts): left as stored, COP set NaN on "
                         f"{int(bad.sum())} samples of {plate} whose value depends on them")
    return unreliable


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
    try:
        raw = read_c3d_raw(p, layout)
    except TrialFileError:
        raise
    except Exception as exc:  # malformed parameter section or header words
        raise TrialFileError(p, "C3D structure", "a readable C3D parameter and data section",
                             f"{type(exc).__name__}: {exc}") from exc
    try:
        with quiet_nan():  # corrupt samples (NaN, inf) stay NaN without warnings
            return _trial_from_raw(p, raw, layout, markers, vertical_axis, subject, cop_threshold_n)
    except TrialFileError:
        raise
    except Exception as exc:  # malformed parameters: wrap, name the file
        raise TrialFileError(p, "C3D parameters", "consistent POINT/ANALOG/FORCE_PLATFORM groups",
                             f"{type(exc).__name__}: {exc}") from exc


def _trial_from_raw(p: Path, raw: dict, layout: dict, wanted: Sequence[str] | None, vertical_axis: str,
                    subject_override: dict[str, float] | None, threshold_n: float) -> Trial:
    notes: list[str] = [f"C3D read; processor type {layout['processor']}, "
                        f"{'float' if layout['float'] else 'integer'} storage"]
    params = raw["params"]
    rate = float(raw["rate"])
    first0 = int(raw["first_frame"])
    n_frames = int(raw["n_frames"])
    if not rate > 0:
        raise TrialFileError(p, "C3D header point rate", "a positive rate", rate)

    # ---- markers
    labels = point_labels(params)
    n_points = int(raw["n_points"])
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
    if unit_list and unit_list[0]:
        scale = length_unit_scale(unit_list[0])
        if scale is None:
            raise TrialFileError(p, "field POINT:UNITS", "mm, cm or m", repr(unit_list[0]))
        notes.append(f"marker units {unit_list[0]} -> m")
    else:
        stored = raw_points(raw, keep)
        with quiet_nan():
            big = np.nanmedian(np.abs(stored)) > 10.0 if np.isfinite(stored).any() else True
        scale = 1e-3 if big else 1.0
        notes.append(f"POINT:UNITS absent; marker units guessed as {'mm' if big else 'm'} from magnitudes")
    # (frames, markers, 3) in m, NaN where the residual is negative or the sample is (0, 0, 0)
    xyz = raw_points(raw, keep, scale, zeros_invalid=True)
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
        per_frame = int(raw["samples_per_frame"])
        n_channels = int(raw["n_analogs"])
        analog_rate = per_frame * rate
        n_samples = n_frames * per_frame
        analog_units = _strings(_param(params, "ANALOG", "UNITS"))
        analog_labels = _strings(_param(params, "ANALOG", "LABELS"))
        notes.append("analog samples: (stored - |ANALOG:OFFSET|) * ANALOG:SCALE * ANALOG:GEN_SCALE"
                     + (" (ANALOG:FORMAT UNSIGNED: integer words read as unsigned)" if raw["analog_unsigned"] else ""))
        if raw["short_scale_or_offset"]:
            notes.append("ANALOG:SCALE or OFFSET shorter than ANALOG:USED: missing scales taken as 1, offsets as 0")
        time = np.arange(n_samples) / analog_rate
        for d in plate_defs:
            idx = d["channels"]
            if idx.size and (idx.min() < 0 or idx.max() >= n_channels):
                raise TrialFileError(p, f"plate {d['index'] + 1} FORCE_PLATFORM:CHANNEL",
                                     f"channels 1..{n_channels}", (idx + 1).tolist())
            name = f"FP{d['index'] + 1}"
            units = [analog_units[i] if i < len(analog_units) else "" for i in idx]
            counts = raw_analog_counts(raw, idx)
            channels = scale_analogs(raw, idx, counts)
            wnotes: list[str] = []
            unreliable = unwrap_plate_channels(p, name, raw, idx, counts, channels, analog_labels, units, wnotes)
            pnotes: list[str] = []
            force, moment_c = plate_wrench(p, d["index"], d["type"], channels, d["origin"], d["cal"],
                                           units, scale, pnotes)
            cop_p, free_p = cop_and_free_moment(force, moment_c)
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
