"""The per-stride files labs expect beside results.csv: ``strides.csv`` and ``cycles.csv``.

**strides.csv**: one row per stride and side (``STRIDE_COLUMNS``), every stride of
``ProcessResult.strides``, included or excluded (``excluded`` the reason, a warning code; empty
when the stride counts in the means and curves): the events (s), the spatiotemporal parameters
of the stride (``core.spatiotemporal``: stride time and length, speed, cadence, stance, swing,
double support; the step that ends at the stride's initial contact for step length and width),
the kinetics coverage of its stance (``pipeline.stride_kinetics``) and, where its kinetics
count, the peak moments (N·m/kg) and powers (W/kg) of the measured DOFs over the stride, the
peak vertical GRF (BW) and the positive and negative work (J/kg): the values of summary.json
``strides[]`` (``process_outputs.stride_entry``), one rule for both files. Empty cells where a
value is not computed; ``kinetics_note`` says why.

**cycles.csv**: the curves of every stride time-normalised to 0-100 % of its cycle, 101 points
(``core.events.normalize_to_cycle``), one row per variable, axis, stride and side, in the layout
pyCGM2 exports its cycles (``Label``, ``EventContext``, ``Axis``, ``Cycle`` and the points
``Frame0``, ``Frame001`` ... ``Frame100``) with Vicon's model-output labels (those of the C3D
export, ``exports.C3D_JOINTS``: ``RTalocruralAngles`` ...; x the rotation about the joint's
medio-lateral axis, y the antero-posterior, z the vertical or long one). Angles in deg for every
stride; moments in N·m/kg and powers in W/kg for the strides whose kinetics count; only the DOFs
the marker set measures. A power row is one DOF's power on that DOF's axis (the C3D export sums a
joint's DOFs in z, as Nexus does). ``Cycle`` is the stride's index among its side's strides, the
``cycle`` of strides.csv; ``Trial`` names the trial file, so a visit's files are the trials' rows
one after the other.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence


from legfoot_ros.core.conventions import DOF_NAMES
from legfoot_ros.core.events import normalize_to_cycle
from legfoot_ros.core.pipeline import ProcessResult, stride_kinetics
from legfoot_ros.outputs.exports import C3D_JOINTS, SIDE_PREFIX
from legfoot_ros.outputs.process_outputs import ResultColumns

STRIDES_FILE = "strides.csv"
CYCLES_FILE = "cycles.csv"
POINTS = 101
"""Points of a time-normalised cycle (0, 1, ... 100 %)."""
FRAME_COLUMNS: tuple[str, ...] = ("Frame0",) + tuple(f"Frame{i:03d}" for i in range(1, POINTS))
"""The point columns of cycles.csv, named as pyCGM2's exports name them."""
CYCLE_ID_COLUMNS: tuple[str, ...] = ("Trial", "EventContext", "Cycle", "Included", "Excluded", "Label", "Axis", "DOF",
                                     "Unit")
CONTEXT = {"right": "Right", "left": "Left"}
"""EventContext of a side, as C3D event contexts and pyCGM2 write it."""

SPATIOTEMPORAL_COLUMNS: tuple[str, ...] = (
    "stride_time_s", "stance_pct", "swing_pct", "stride_length_m", "walking_speed_m_s", "cadence_steps_per_min",
    "double_support_pct", "step_length_m", "step_width_m")
PER_DOF_COLUMNS: tuple[str, ...] = ("moment_max_nm_per_kg", "moment_min_nm_per_kg", "power_max_w_per_kg",
                                    "power_min_w_per_kg", "work_positive_j_per_kg", "work_negative_j_per_kg")
STRIDE_COLUMNS: tuple[str, ...] = (
    ("trial", "side", "cycle", "included", "excluded", "start_s", "toe_off_s", "end_s") + SPATIOTEMPORAL_COLUMNS
    + ("mass_kg", "kinetics", "stance_kinetics_coverage", "work_coverage", "peak_vertical_grf_bw")
    + tuple(f"{d}_{c}" for d in DOF_NAMES for c in PER_DOF_COLUMNS) + ("kinetics_note",))
"""The columns of strides.csv, in order (units in the names; per kg of the trial's body mass)."""

_DOF_AXIS: dict[str, tuple[str, str]] = {dof: (j.stem, "XYZ"[c]) for j in C3D_JOINTS for dof, c in j.components.items()}
"""DOF -> (the C3D label stem of its joint, its axis)."""
_KINDS = (("Angles", "deg"), ("Moment", "N.m/kg"), ("Power", "W/kg"))


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, str):
        return v
    v = float(v)
    return f"{v:.6g}" if math.isfinite(v) else ""


def _csv_text(v: str) -> str:
    """A text cell, quoted when it holds a comma, a quote or a line break."""
    if any(ch in v for ch in ',"\n\r'):
        return '"' + v.replace('"', '""') + '"'
    return v


def trial_name(result: ProcessResult) -> str:
    """The trial's file name, as the files' ``trial`` column gives it."""
    return Path(result.source).name


def _spatiotemporal_rows(result: ProcessResult) -> tuple[dict, dict]:
    """This leg's foot's per-stride and per-step spatiotemporal parameters, keyed by the
    stride's (start, end) and by the step's IC time (s)."""
    from legfoot_ros.outputs.process_spatiotemporal import spatiotemporal_of

    side = spatiotemporal_of(result).sides[result.side]
    return ({(s.start_s, s.end_s): s for s in side.strides}, {s.ic_s: s for s in side.steps})


def stride_rows(result: ProcessResult) -> list[dict[str, str]]:
    """strides.csv rows of one processed leg: every stride of ``result.strides`` (module docstring)."""
    from legfoot_ros.outputs.process_outputs import stride_entry

    mass = result.calibration.anthropometry.subject.mass_kg
    per_stride, per_step = _spatiotemporal_rows(result)
    rows = []
    for k, s in enumerate(result.strides):
        e = stride_entry(result, s)
        sp = per_stride.get((s.start_s, s.end_s))
        step = per_step.get(s.start_s)
        row: dict[str, object] = {
            "trial": trial_name(result), "side": s.side, "cycle": str(k), "included": "0" if s.excluded else "1",
            "excluded": s.excluded, "start_s": s.start_s, "toe_off_s": s.toe_off_s, "end_s": s.end_s,
            "stride_time_s": s.duration_s, "stance_pct": 100.0 * s.stance_fraction,
            "swing_pct": 100.0 - 100.0 * s.stance_fraction, "mass_kg": mass,
            "kinetics": "1" if e["moment_peaks"] is not None else "0",
            "stance_kinetics_coverage": e["stance_kinetics_coverage"], "work_coverage": e["work_coverage"],
            "peak_vertical_grf_bw": e.get("peak_vertical_grf_bw")}
        if sp is not None:
            for name in ("stride_length_m", "walking_speed_m_s", "cadence_steps_per_min", "double_support_pct"):
                row[name] = getattr(sp, name)
        if step is not None:
            row["step_length_m"], row["step_width_m"] = step.step_length_m, step.step_width_m
        for d, p in (e["moment_peaks"] or {}).items():
            if d in result.measured_dofs:
                row[f"{d}_moment_max_nm_per_kg"] = p["max_nm_per_kg"]
                row[f"{d}_moment_min_nm_per_kg"] = p["min_nm_per_kg"]
        for d, p in (e["power_peaks"] or {}).items():
            row[f"{d}_power_max_w_per_kg"], row[f"{d}_power_min_w_per_kg"] = p["max_w_per_kg"], p["min_w_per_kg"]
        for d, w in (e["work"] or {}).items():
            row[f"{d}_work_positive_j_per_kg"] = w["positive_j_per_kg"]
            row[f"{d}_work_negative_j_per_kg"] = w["negative_j_per_kg"]
        notes = (e.get("why_no_kinetics"), e.get("why_no_work"))
        row["kinetics_note"] = "; ".join(dict.fromkeys(x for x in notes if x))
        rows.append({c: _cell(row.get(c)) for c in STRIDE_COLUMNS})
    return rows


def write_strides_csv(results: Sequence[ProcessResult], path: str | Path) -> int:
    """``path``: strides.csv of the legs ``results`` (right first); returns the number of rows."""
    rows = [r for result in _right_first(results) for r in stride_rows(result)]
    lines = [",".join(STRIDE_COLUMNS)] + [",".join(_csv_text(row[c]) for c in STRIDE_COLUMNS) for row in rows]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return len(rows)


def _right_first(results: Sequence[ProcessResult]) -> list[ProcessResult]:
    return sorted(results, key=lambda r: 0 if r.side == "right" else 1)


def cycle_lines(result: ProcessResult, columns: ResultColumns | None = None) -> list[str]:
    """cycles.csv lines (without the header) of one processed leg (module docstring), its values
    from ``columns`` (``process_outputs.ResultColumns`` of ``result``, built here when None)."""
    c = columns if columns is not None else ResultColumns.of(result)
    series = (c.angles_deg, c.with_kinetics(c.moments_nm_per_kg), c.with_kinetics(c.power_w_per_kg))
    prefix = SIDE_PREFIX[result.side]
    trial = _csv_text(trial_name(result))
    dofs = [(j, d) for j, d in enumerate(DOF_NAMES) if d in result.measured_dofs]
    lines = []
    for k, stride in enumerate(result.strides):
        kinetic = stride_kinetics(result, stride)[1]
        head = f"{trial},{CONTEXT[result.side]},{k},{0 if stride.excluded else 1},{_csv_text(stride.excluded)}"
        for (kind, unit), values in zip(_KINDS, series):
            if kind != "Angles" and not kinetic:
                continue
            cyc = normalize_to_cycle(result.time_s, values[:, [j for j, _ in dofs]], stride, POINTS)
            for c, (_, d) in enumerate(dofs):
                stem, axis = _DOF_AXIS[d]
                points = ",".join(_cell(v) for v in cyc[:, c].tolist())
                lines.append(f"{head},{prefix}{stem}{kind},{axis},{d},{unit},{points}")
    return lines


def write_cycles_csv(results: Sequence[ProcessResult], path: str | Path,
                     columns: Sequence[ResultColumns] | None = None) -> int:
    """``path``: cycles.csv of the legs ``results`` (right first; ``columns``: their
    ``ResultColumns`` in the same order, else built); returns the number of rows."""
    cols = dict(zip((id(r) for r in results), columns or [None] * len(results)))
    lines = [line for result in _right_first(results) for line in cycle_lines(result, cols[id(result)])]
    Path(path).write_text("\n".join([",".join(CYCLE_ID_COLUMNS + FRAME_COLUMNS)] + lines) + "\n", encoding="utf-8")
    return len(lines)


def write_lab_tables(results: Sequence[ProcessResult], out_dir: str | Path,
                     columns: Sequence[ResultColumns] | None = None) -> list[str]:
    """``out_dir/strides.csv`` and ``out_dir/cycles.csv`` of the legs ``results`` (one trial;
    ``columns``: their ``ResultColumns``, else built); returns the names written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_strides_csv(results, out / STRIDES_FILE)
    write_cycles_csv(results, out / CYCLES_FILE, columns)
    return [STRIDES_FILE, CYCLES_FILE]


def concatenate_tables(trial_dirs: Sequence[Path], out_dir: str | Path) -> list[str]:
    """A visit's ``out_dir/strides.csv`` and ``cycles.csv``: the rows of each trial's files one
    after the other (the header once); returns the names written (none when no trial has them)."""
    written = []
    for name in (STRIDES_FILE, CYCLES_FILE):
        parts = [Path(d) / name for d in trial_dirs if (Path(d) / name).is_file()]
        if not parts:
            continue
        header, body = None, []
        for p in parts:
            lines = p.read_text(encoding="utf-8").splitlines()
            header = header or lines[0]
            body += lines[1:]
        (Path(out_dir) / name).write_text("\n".join([header] + body) + "\n", encoding="utf-8")
        written.append(name)
    return written


__all__ = ["CYCLES_FILE", "CYCLE_ID_COLUMNS", "FRAME_COLUMNS", "POINTS", "STRIDES_FILE", "STRIDE_COLUMNS",
           "concatenate_tables", "cycle_lines", "stride_rows", "trial_name", "write_cycles_csv", "write_lab_tables",
           "write_strides_csv"]
