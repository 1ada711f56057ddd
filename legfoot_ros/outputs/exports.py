"""Results back in the lab's formats (``legfoot process --export c3d,opensim``).

**C3D** (``c3d``, only for a C3D trial): a copy of the input file, ``DIR/<stem>_legfoot.c3d``,
with the model's outputs added as points the way Vicon Nexus stores model outputs (Plug-in
Gait's ``RAnkleAngles``, ``RAnkleMoment`` ...): each output is a 3-component point per frame,
its label listed in ``POINT:ANGLES``, ``MOMENTS``, ``POWERS`` or ``FORCES``, the units in
``POINT:ANGLE_UNITS``, ``MOMENT_UNITS``, ``POWER_UNITS``, ``FORCE_UNITS`` (one per file; the
file's own are kept and ours are scaled to them, else Nexus's ``deg``, ``Nmm``, ``W``, ``N``
are set) and the kinetics divided by body mass as Nexus does (N·mm/kg, W/kg, N/kg). Labels
are ``R``/``L`` + the joint + ``Angles``/``Moment``/``Power``/``Force`` (``C3D_JOINTS``):

* angles, moments: x the DOF about the joint's medio-lateral axis (flexion), y about the
  antero-posterior axis (midfoot rotation, talocalcaneal inversion), z about the vertical or
  long axis (midtarsal abduction, leg rotation); a component the joint does not have is 0;
  signs those of results.csv (``conventions``: Winter's moments);
* powers: z the joint's power (the sum over its DOFs), x = y = 0, as Nexus;
* forces (mtp, midtarsal, talocalcaneal, talocrural): results.csv's
  ``<joint>_force_proximal_{x,y,z}_n`` / mass, the proximal body's axes.

A frame where an output is not computed is an invalid point (residual -1; ezc3d writes
(0, 0, 0, -1) and reads NaN). The original points, analogs and parameters are kept; POINT:USED,
LABELS(2...), DESCRIPTIONS(2...) grow with the new points (``docs/exports.md`` lists what ezc3d
changes on writing). The detected gait events are appended to the EVENT group (``add_events``:
``Foot Strike`` / ``Foot Off``, contexts ``Right`` / ``Left``), after the file's own.

**OpenSim** (``opensim``, any trial): per leg ``angles.mot`` (deg, ``inDegrees=yes``) and
``moments.sto`` (N·m, ``inDegrees=no``) in the leg's directory, storage files version 1
readable by ``opensim.TimeSeriesTable`` and ``opensim.Storage``. Columns ``<dof>_r`` /
``<dof>_l`` and ``<dof>_r_moment``, as OpenSim's inverse kinematics and dynamics name theirs;
the moment is OpenSim's generalized force, + in the coordinate's + sense, i.e. minus
results.csv's Winter moment. OpenSim's Storage stops reading at a NaN, so a frame is written
only where every column of the file has a value (the rows are the frames with kinetics for
moments.sto, with angles for angles.mot); values are printed as results.csv prints them.
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from legfoot_ros.core.conventions import DOF_NAMES, REACTION_JOINTS, REACTION_PROXIMAL_FRAME
from legfoot_ros.core.errors import LegfootError

if TYPE_CHECKING:  # numpy and the pipeline are imported when something is written
    import numpy as np

    from legfoot_ros.outputs.process_outputs import ResultColumns
    from legfoot_ros.core.pipeline import ProcessResult

EXPORT_KINDS: tuple[str, ...] = ("c3d", "opensim")
"""What ``--export`` takes (comma-separated)."""

MAX_LABELS_PER_PARAMETER = 255
"""C3D parameter dimensions are one byte: labels past 255 go to LABELS2, LABELS3 ..."""


class ExportError(LegfootError):
    """An export cannot be written (names the file and the reason)."""


class ExportOptionError(ExportError, argparse.ArgumentTypeError):
    """``--export`` names a format that is not one of ``EXPORT_KINDS``."""


class ExportInputError(ExportError, ValueError):
    """The trial cannot be exported as asked (``--export c3d`` of a trial that is not a C3D)."""


class ExportFileError(ExportError):
    """The input C3D does not fit the results (frames, rate), or ezc3d cannot read or write it."""


class ExportLabelError(ExportError, ValueError):
    """A label to add is already a point of the input C3D (e.g. a file exported before)."""


class ExportUnitsError(ExportError, ValueError):
    """The file's POINT:<kind>_UNITS is a unit the outputs cannot be written in."""


@dataclass(frozen=True)
class C3DJoint:
    """One joint's points: the label stem and which DOF goes to which component (0 x, 1 y, 2 z)."""

    joint: str
    stem: str
    components: dict[str, int]


C3D_JOINTS: tuple[C3DJoint, ...] = (
    C3DJoint("mtp", "MTP", {"mtp_flexion": 0}),
    C3DJoint("midtarsal", "Midtarsal", {"midtarsal_flexion": 0, "midtarsal_abduction": 2}),
    C3DJoint("midfoot", "Midfoot", {"midfoot_rotation": 1}),
    C3DJoint("talocrural", "Talocrural", {"talocrural_flexion": 0}),
    C3DJoint("talocalcaneal", "Talocalcaneal", {"talocalcaneal_inversion": 1}),
    C3DJoint("leg", "Leg", {"leg_rotation": 2}),
)
"""The joints of the 7 DOF as C3D points (every DOF once; ``DOF_CONVENTIONS`` joint names)."""

REACTION_STEMS: dict[str, str] = {j.joint: j.stem for j in C3D_JOINTS if j.joint in REACTION_JOINTS}
"""Label stems of the four joints whose reaction force is exported."""

SIDE_PREFIX: dict[str, str] = {"right": "R", "left": "L"}
OPENSIM_SUFFIX: dict[str, str] = {"right": "_r", "left": "_l"}

# C3D model-output groups: POINT:<group> lists the labels, POINT:<unit> their unit, the first
# unit Nexus's (the one set when the file has none), with the factor from our per-kg SI value.
C3D_GROUPS: dict[str, tuple[str, str, dict[str, float]]] = {
    "ANGLES": ("ANGLE_UNITS", "deg", {"deg": 1.0, "degree": 1.0, "degrees": 1.0, "rad": math.pi / 180.0}),
    "MOMENTS": ("MOMENT_UNITS", "Nmm", {"nmm": 1000.0, "nm": 1.0}),
    "POWERS": ("POWER_UNITS", "W", {"w": 1.0}),
    "FORCES": ("FORCE_UNITS", "N", {"n": 1.0}),
}
TYPE_GROUPS_PAIRS = (("ANGLES", "ANGLE"), ("POWERS", "POWER"), ("FORCES", "FORCE"), ("MOMENTS", "MOMENT"))
"""POINT:TYPE_GROUPS as Nexus writes it: each group's name and its units' prefix."""

C3D_SUFFIX = "_legfoot.c3d"
ANGLES_FILE = "angles.mot"
MOMENTS_FILE = "moments.sto"


def export_kinds(text: str) -> tuple[str, ...]:
    """``--export c3d,opensim`` -> ('c3d', 'opensim') in that order (``ExportOptionError``
    naming an unknown one; an argparse type)."""
    kinds = [k.strip().lower() for k in text.split(",") if k.strip()]
    unknown = [k for k in kinds if k not in EXPORT_KINDS]
    if unknown or not kinds:
        raise ExportOptionError(f"expected one or more of {', '.join(EXPORT_KINDS)} (comma-separated), "
                                f"got {text!r}")
    return tuple(k for k in EXPORT_KINDS if k in kinds)


# ------------------------------------------------------------------------------ the CLI's one call

_PENDING: dict[Path, dict[str, tuple["ProcessResult", "ResultColumns"]]] = {}
"""Legs processed so far of a both-legs run, per exported C3D path (written with the last leg)."""


def export_leg(kinds: Sequence[str], result: "ProcessResult", leg_dir: Path, *, trial_dir: Path,
               legs: Sequence[str], columns: "ResultColumns | None" = None) -> list[str]:
    """The exports of one processed leg: ``angles.mot`` and ``moments.sto`` into ``leg_dir``
    (opensim) and, once the last of ``legs`` (the run's legs, in processing order) is done,
    ``trial_dir/<stem>_legfoot.c3d`` with every leg's outputs (c3d). Returns the written files
    (names in ``leg_dir``, else absolute paths) for the run's 'wrote' line. ``columns``: the
    leg's ``process_outputs.ResultColumns`` (built here when None), what the files hold."""
    from legfoot_ros.outputs.process_outputs import ResultColumns

    source = Path(result.source)
    if "c3d" in kinds and not (source.suffix.lower() == ".c3d" and source.is_file()):
        raise ExportInputError(f"--export c3d: needs a C3D trial, got {source} (the C3D export is a copy of the "
                               f"input file with the outputs added); use --export opensim for this trial")
    written: list[str] = []
    cols = columns if columns is not None else ResultColumns.of(result)
    if "opensim" in kinds:
        written += [p.name for p in write_opensim(result, leg_dir, cols)]
    if "c3d" in kinds:
        out = c3d_export_path(source, trial_dir)
        if result.side == legs[0]:
            _PENDING[out] = {}
        pending = _PENDING.setdefault(out, {})
        pending[result.side] = (result, cols)
        if result.side == legs[-1]:
            del _PENDING[out]
            done = [pending[s] for s in legs if s in pending]
            write_c3d(source, [r for r, _ in done], out, [c for _, c in done])
            written.append(str(out.absolute()))
    return written


def c3d_export_path(source: Path, trial_dir: Path) -> Path:
    """``trial_dir/<source stem>_legfoot.c3d``."""
    return Path(trial_dir) / (Path(source).stem + C3D_SUFFIX)


# ------------------------------------------------------------------------------------------ C3D

@dataclass
class C3DPoint:
    """One output point: label, group (ANGLES ...), description, values (frames, 3) in the
    file's unit and where they are valid (frames)."""

    label: str
    group: str
    description: str
    values: "np.ndarray"
    valid: "np.ndarray"


def c3d_labels(side: str) -> dict[str, list[str]]:
    """The labels one leg adds, per group (``C3D_GROUPS`` order)."""
    p = SIDE_PREFIX[side]
    return {"ANGLES": [f"{p}{j.stem}Angles" for j in C3D_JOINTS],
            "MOMENTS": [f"{p}{j.stem}Moment" for j in C3D_JOINTS],
            "POWERS": [f"{p}{j.stem}Power" for j in C3D_JOINTS],
            "FORCES": [f"{p}{REACTION_STEMS[j]}Force" for j in REACTION_JOINTS]}


def _unit_key(text: str) -> str:
    key = text.strip().lower()
    for ch in " .·*":
        key = key.replace(ch, "")
    return key.removesuffix("/kg")


def _components_text(components: dict[str, int], what: str) -> str:
    parts = [f"{'xyz'[c]} {dof} {what}" for dof, c in sorted(components.items(), key=lambda kv: kv[1])]
    zero = [a for i, a in enumerate("xyz") if i not in components.values()]
    return "; ".join(parts + ([f"{', '.join(zero)} 0"] if zero else []))


def c3d_points(result: "ProcessResult", factors: dict[str, float], units: dict[str, str],
               columns: "ResultColumns | None" = None) -> list[C3DPoint]:
    """One leg's output points (``C3D_JOINTS``), in the file's units (``factors``: per deg,
    per N·m/kg, W/kg, N/kg), NaN where not computed; the values from ``columns`` (the leg's
    ``process_outputs.ResultColumns``, built here when None)."""
    import numpy as np

    from legfoot_ros.outputs.process_outputs import ResultColumns

    c = columns if columns is not None else ResultColumns.of(result)
    n = len(c.time_s)
    with np.errstate(invalid="ignore"):
        angles = c.angles_deg * factors["ANGLES"]
        moments = c.moments_nm_per_kg * factors["MOMENTS"]
        power = c.power_w_per_kg * factors["POWERS"]
        forces = c.reaction_forces_proximal_n / c.mass_kg * factors["FORCES"]
    labels = c3d_labels(result.side)
    points: list[C3DPoint] = []
    for group, source, what in (("ANGLES", angles, "angle"), ("MOMENTS", moments, "moment")):
        for joint, label in zip(C3D_JOINTS, labels[group]):
            xyz = np.zeros((n, 3))
            for dof, c in joint.components.items():
                xyz[:, c] = source[:, DOF_NAMES.index(dof)]
            desc = (f"legfoot_ros {joint.joint} {what}s, {units[group]}"
                    f"{'/kg' if group == 'MOMENTS' else ''}: {_components_text(joint.components, what)}")
            points.append(_point(label, group, desc, xyz, joint.components.values()))
    for joint, label in zip(C3D_JOINTS, labels["POWERS"]):
        xyz = np.zeros((n, 3))
        xyz[:, 2] = sum(power[:, DOF_NAMES.index(dof)] for dof in joint.components)
        desc = (f"legfoot_ros {joint.joint} power, {units['POWERS']}/kg: z {' + '.join(joint.components)} "
                f"(+ generation); x, y 0")
        points.append(_point(label, "POWERS", desc, xyz, (2,)))
    for k, (joint, label) in enumerate(zip(REACTION_JOINTS, labels["FORCES"])):
        desc = (f"legfoot_ros {joint} reaction force on the distal body, {units['FORCES']}/kg, "
                f"{REACTION_PROXIMAL_FRAME[joint]} axes")
        points.append(_point(label, "FORCES", desc, forces[:, k, :], (0, 1, 2)))
    return points


def _point(label: str, group: str, description: str, xyz, carried) -> C3DPoint:
    import numpy as np

    valid = np.isfinite(xyz[:, sorted(set(carried))]).all(axis=1)
    values = np.where(valid[:, None], xyz, np.nan)
    return C3DPoint(label, group, description, values, valid)


def _chunk_names(base: str, group: dict) -> list[str]:
    names, i = [base], 2
    while f"{base}{i}" in group:
        names.append(f"{base}{i}")
        i += 1
    return names


def _char_param(values: list[str]) -> dict:
    return {"type": -1, "description": "", "is_locked": False, "value": list(values)}


def _append_chunked(point: dict, base: str, sizes: list[int], flat: list[str]) -> None:
    """Write ``flat`` to POINT:<base>, <base>2 ... in chunks of ``sizes``."""
    start = 0
    for i, size in enumerate(sizes):
        name = base if i == 0 else f"{base}{i + 1}"
        chunk = flat[start:start + size]
        start += size
        if name in point:
            point[name]["value"] = chunk
        else:
            point[name] = _char_param(chunk)


def _file_units(point: dict, path: Path) -> tuple[dict[str, float], dict[str, str]]:
    """Per group the factor from our per-kg value and the unit text (the file's, else Nexus's)."""
    factors, units = {}, {}
    for group, (param, default, table) in C3D_GROUPS.items():
        text = point[param]["value"][0] if param in point and point[param]["value"] else default
        key = _unit_key(text)
        if key not in table:
            raise ExportUnitsError(f"{path}: POINT:{param} is {text!r}; the outputs can be written in "
                                   f"{', '.join(sorted(table))}")
        factors[group], units[group] = table[key], text
    return factors, units


def write_c3d(source: str | os.PathLike, results: Sequence["ProcessResult"], out: str | os.PathLike,
              columns: Sequence["ResultColumns"] | None = None) -> Path:
    """A copy of the C3D ``source`` with the outputs of ``results`` (one per leg; ``columns``:
    their ``ResultColumns``, else built) added as points (module docstring); written to ``out``
    with ezc3d (through a temporary file, then renamed)."""
    import ezc3d
    import numpy as np

    source, out = Path(source), Path(out)
    try:
        c = ezc3d.c3d(str(source))
    except Exception as exc:  # ezc3d raises RuntimeError/ValueError on a bad file
        raise ExportFileError(f"{source}: ezc3d cannot read the C3D to export into ({exc})") from exc
    point = c["parameters"]["POINT"]
    data = c["data"]
    n_old, n_frames = data["points"].shape[1], data["points"].shape[2]
    rate = float(point["RATE"]["value"][0])
    for r in results:
        if len(r.time_s) != n_frames or not math.isclose(r.rate_hz, rate, rel_tol=1e-6):
            raise ExportFileError(f"{source}: {n_frames} frames at {rate:g} Hz, the {r.side} leg's results have "
                                  f"{len(r.time_s)} at {r.rate_hz:g} Hz (not the same trial?)")
    factors, units = _file_units(point, source)
    points = [p for r, c in zip(results, columns or [None] * len(results)) for p in c3d_points(r, factors, units, c)]

    label_names = _chunk_names("LABELS", point)
    old_labels = [lab for name in label_names for lab in point[name]["value"]]
    if len(old_labels) != n_old:
        raise ExportFileError(f"{source}: POINT:LABELS name {len(old_labels)} points, the data has {n_old}")
    clash = sorted({p.label for p in points} & {lab.strip() for lab in old_labels})
    if clash:
        raise ExportLabelError(f"{source}: already has points {', '.join(clash)} (a file exported before?); "
                               f"export from the original trial")

    # labels and descriptions: the last chunk filled to 255, then new chunks
    sizes = [len(point[name]["value"]) for name in label_names]
    total = n_old + len(points)
    while sum(sizes) < total:
        if sizes[-1] < MAX_LABELS_PER_PARAMETER:
            sizes[-1] = min(MAX_LABELS_PER_PARAMETER, sizes[-1] + total - sum(sizes))
        else:
            sizes.append(0)
    old_desc = [d for name in _chunk_names("DESCRIPTIONS", point) if name in point for d in point[name]["value"]]
    old_desc = (old_desc + [""] * n_old)[:n_old]
    _append_chunked(point, "LABELS", sizes, old_labels + [p.label for p in points])
    descriptions = old_desc + [p.description for p in points]
    _append_chunked(point, "DESCRIPTIONS", sizes, descriptions)

    for group, (param, default, _) in C3D_GROUPS.items():
        mine = [p.label for p in points if p.group == group]
        if group in point:
            point[group]["value"] = list(point[group]["value"]) + mine
        else:
            point[group] = _char_param(mine)
        if param not in point:
            point[param] = _char_param([default])
    if "TYPE_GROUPS" in point:
        have = list(point["TYPE_GROUPS"]["value"])
        pairs = set(zip(have[0::2], have[1::2]))
        point["TYPE_GROUPS"]["value"] = have + [x for pair in TYPE_GROUPS_PAIRS if pair not in pairs for x in pair]
    else:
        point["TYPE_GROUPS"] = _char_param([x for pair in TYPE_GROUPS_PAIRS for x in pair])

    add_events(c["parameters"], export_events(results), start_s=float(c["header"]["points"]["first_frame"]) / rate)

    new = np.ones((4, len(points), n_frames))
    new[:3] = np.stack([p.values.T for p in points], axis=1)
    residuals = np.stack([np.where(p.valid, 0.0, -1.0) for p in points])[None]
    data["points"] = np.concatenate([data["points"], new], axis=1)
    meta = data["meta_points"]
    meta["residuals"] = np.concatenate([meta["residuals"], residuals], axis=1)
    meta["camera_masks"] = np.concatenate([meta["camera_masks"], np.zeros((7, len(points), n_frames), bool)], axis=1)

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".part.c3d")
    try:
        c.write(str(tmp))
        if total > MAX_LABELS_PER_PARAMETER and any(descriptions[:MAX_LABELS_PER_PARAMETER]):
            _restore_first_descriptions(tmp, descriptions[:MAX_LABELS_PER_PARAMETER])
        os.replace(tmp, out)
    except Exception as exc:
        tmp.unlink(missing_ok=True)
        raise ExportFileError(f"{out}: ezc3d cannot write the exported C3D ({exc})") from exc
    return out


C3D_EVENT_LABELS: dict[str, str] = {"IC": "Foot Strike", "TO": "Foot Off"}
"""The C3D EVENT:LABELS of the gait events, as Vicon Nexus names them."""
C3D_EVENT_ICONS: dict[str, int] = {"IC": 1, "TO": 2}
"""EVENT:ICON_IDS as Nexus writes them (1 foot strike, 2 foot off)."""
C3D_CONTEXTS: dict[str, str] = {"right": "Right", "left": "Left"}
_EVENT_DESCRIPTIONS = {"plate": "legfoot_ros: force plate threshold crossing",
                       "kinematic": "legfoot_ros: foot-velocity algorithm (markers)"}


def export_events(results: Sequence["ProcessResult"]) -> list:
    """The gait events the exported C3D gets (``core.events.GaitEvent``, by time): per foot, the
    events of that foot's leg's run (the first leg's when the foot was not processed) that are
    not the file's own (those are in the copied EVENT group already)."""
    by_side = {r.side: r for r in results}
    out = []
    for side in C3D_CONTEXTS:
        source = by_side.get(side, results[0])
        out += [e for e in source.events if e.side == side and e.source != "file"]
    return sorted(out, key=lambda e: e.time_s)


def add_events(params: dict, events: Sequence, *, start_s: float) -> int:
    """Append ``events`` (``GaitEvent``) to the EVENT group of the ezc3d parameters ``params`` (made
    when the file has none): LABELS ``Foot Strike``/``Foot Off``, CONTEXTS ``Right``/``Left``,
    TIMES (minutes 0, seconds of capture time: the trial time + ``start_s``, the first frame's),
    DESCRIPTIONS naming the detector, SUBJECTS the file's subject (SUBJECTS:NAMES, else ''),
    ICON_IDS as Nexus's, GENERIC_FLAGS 0; USED counts them. The file's own events are kept as they
    were. Returns the number added."""
    import ezc3d
    import numpy as np

    if not events:
        return 0
    group = params["EVENT"] if "EVENT" in params else None
    if group is None:
        group = {"__METADATA__": {"DESCRIPTION": "gait events", "IS_LOCKED": False}}
        params["EVENT"] = group

    def old(name: str, default):
        return group[name]["value"] if name in group else default

    used = old("USED", None)
    n_old = int(np.asarray(used).ravel()[0]) if used is not None and np.asarray(used).size else len(old("LABELS", []))
    times = np.asarray(old("TIMES", np.zeros((2, 0))), dtype=float)
    if times.ndim != 2 or times.shape[0] != 2:  # as c3d.events_from_params reads it: (minutes, seconds) pairs
        flat = times.ravel(order="F")
        times = flat.reshape(2, -1, order="F") if flat.size % 2 == 0 else np.vstack([np.zeros(flat.size), flat])
    n_old = min(n_old, times.shape[1])
    subjects_group = params["SUBJECTS"] if "SUBJECTS" in params else {}
    subject = (list(subjects_group["NAMES"]["value"]) or [""])[0] if "NAMES" in subjects_group else ""

    def strings(name: str) -> list[str]:
        have = [str(s) for s in old(name, [])][:n_old]
        return have + [""] * (n_old - len(have))

    def numbers(name: str) -> list[int]:
        have = [int(v) for v in np.asarray(old(name, []), dtype=float).ravel()][:n_old]
        return have + [0] * (n_old - len(have))

    new_times = np.array([[0.0] * len(events), [e.time_s + start_s for e in events]])
    values = {
        "USED": (ezc3d.ezc3d.INT, np.array([n_old + len(events)])),
        "TIMES": (ezc3d.ezc3d.FLOAT, np.concatenate([times[:, :n_old], new_times], axis=1)),
        "CONTEXTS": (ezc3d.ezc3d.CHAR, strings("CONTEXTS") + [C3D_CONTEXTS[e.side] for e in events]),
        "LABELS": (ezc3d.ezc3d.CHAR, strings("LABELS") + [C3D_EVENT_LABELS[e.kind] for e in events]),
        "DESCRIPTIONS": (ezc3d.ezc3d.CHAR, strings("DESCRIPTIONS")
                         + [_EVENT_DESCRIPTIONS.get(e.source, f"legfoot_ros: {e.source}") for e in events]),
        "SUBJECTS": (ezc3d.ezc3d.CHAR, strings("SUBJECTS") + [subject] * len(events)),
        "ICON_IDS": (ezc3d.ezc3d.INT, np.array(numbers("ICON_IDS") + [C3D_EVENT_ICONS[e.kind] for e in events])),
        "GENERIC_FLAGS": (ezc3d.ezc3d.INT, np.array(numbers("GENERIC_FLAGS") + [0] * len(events))),
    }
    for name, (kind, value) in values.items():
        if name in group:
            group[name]["value"] = value
            if kind != ezc3d.ezc3d.CHAR:
                group[name]["type"] = kind
        else:
            group[name] = {"type": kind, "description": "", "is_locked": False, "value": value}
    return len(events)


def _restore_first_descriptions(path: Path, first: list[str]) -> None:
    """ezc3d 1.7.2's ``c3d.write`` leaves POINT:DESCRIPTIONS (the first 255) empty when a file has
    more than 255 points; set them again through ezc3d's own C++ object and write once more."""
    import ezc3d

    raw = ezc3d.ezc3d.c3d(str(path))
    param = ezc3d.ezc3d.Parameter("DESCRIPTIONS")
    param.set(ezc3d.ezc3d.VecString(first), [len(first)])
    raw.parameter("POINT", param)
    raw.write(str(path), ezc3d.ezc3d.WriteOptions(collapseStringMatrices=True, forceZeroBasedOnFrameCount=False))


# --------------------------------------------------------------------------------------- OpenSim

def opensim_columns(side: str) -> tuple[list[str], list[str]]:
    """The coordinate columns of angles.mot and moments.sto of one leg (without ``time``)."""
    sfx = OPENSIM_SUFFIX[side]
    return [f"{d}{sfx}" for d in DOF_NAMES], [f"{d}{sfx}_moment" for d in DOF_NAMES]


def write_opensim(result: "ProcessResult", leg_dir: str | os.PathLike,
                  columns: "ResultColumns | None" = None) -> list[Path]:
    """``leg_dir/angles.mot`` (deg) and ``leg_dir/moments.sto`` (N·m, OpenSim's sign) of one leg,
    from ``columns`` (its ``process_outputs.ResultColumns``, built here when None)."""
    import numpy as np

    from legfoot_ros.outputs.process_outputs import ResultColumns

    c = columns if columns is not None else ResultColumns.of(result)
    leg_dir = Path(leg_dir)
    leg_dir.mkdir(parents=True, exist_ok=True)
    angle_cols, moment_cols = opensim_columns(result.side)
    angles = np.asarray(c.angles_deg, dtype=float)
    moments = -np.asarray(c.moments_nm, dtype=float)
    paths = [leg_dir / ANGLES_FILE, leg_dir / MOMENTS_FILE]
    write_storage(paths[0], "Coordinates", result.time_s, angle_cols, angles, in_degrees=True, side=result.side)
    write_storage(paths[1], "Inverse Dynamics Generalized Forces", result.time_s, moment_cols, moments,
                  in_degrees=False, side=result.side)
    return paths


def write_storage(path: Path, name: str, time_s, columns: Sequence[str], values, *, in_degrees: bool,
                  side: str) -> int:
    """An OpenSim storage file (version 1, tab-separated): the rows where every value is finite,
    time '%.6f' s and values '%.6g' (as results.csv); returns the number of rows."""
    import numpy as np

    values = np.asarray(values, dtype=float)
    rows = np.flatnonzero(np.isfinite(values).all(axis=1))
    lines = [name, "version=1", f"nRows={rows.size}", f"nColumns={len(columns) + 1}",
             f"inDegrees={'yes' if in_degrees else 'no'}", f"legfoot_side={side}", "endheader",
             "\t".join(["time", *columns])]
    fmt = "\t".join(["%.6f"] + ["%.6g"] * len(columns))
    lines += [fmt % (time_s[i], *values[i]) for i in rows]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return int(rows.size)


__all__ = ["EXPORT_KINDS", "C3D_JOINTS", "C3D_EVENT_LABELS", "add_events", "export_events", "ExportError",
           "ExportOptionError", "ExportInputError", "ExportFileError",
           "ExportLabelError", "ExportUnitsError", "export_kinds", "export_leg", "write_c3d", "write_opensim",
           "write_storage", "c3d_labels", "opensim_columns", "c3d_export_path"]
