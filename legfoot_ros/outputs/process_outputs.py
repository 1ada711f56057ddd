"""Files of ``legfoot process``: results.csv (from one ``ResultColumns``), thesis_angles.csv,
summary.json and subject.yaml (calibration). ``process_writer.write_outputs`` writes them with
every other file of a run."""

from __future__ import annotations

import csv
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from legfoot_ros.core.calibration import Calibration, calibrate
from legfoot_ros.core.conventions import DOF_NAMES, REACTION_JOINTS
from legfoot_ros.core.events import Stride
from legfoot_ros.core.guards import InputWarning
from legfoot_ros.core.normative import BandConditions
from legfoot_ros.core.progression import ProgressionFrame
from legfoot_ros.core.protocol import ProtocolMarkers
from legfoot_ros.core.leg import QUALITY_IMPLAUSIBLE_INPUT, QUALITY_NOT_SOLVED, QUALITY_SETTLING
from legfoot_ros.core.pipeline import (
    QUALITY_COP_OUTSIDE_FOOT,
    QUALITY_FILLED,
    QUALITY_MISSING_MARKERS,
    QUALITY_LOAD_UNKNOWN,
    QUALITY_RIGID_FAULT,
    QUALITY_SHARED_PLATE,
    QUALITY_UNMEASURED_CONTACT,
    ProcessResult,
    stride_kinetics,
)
from legfoot_ros.files.errors import TrialFileError
from legfoot_ros.outputs.process_spatiotemporal import spatiotemporal_summary

QUALITY_NAMES = {
    QUALITY_MISSING_MARKERS: "missing_markers",
    QUALITY_FILLED: "gap_filled",
    QUALITY_SHARED_PLATE: "shared_plate",
    QUALITY_UNMEASURED_CONTACT: "unmeasured_contact",
    QUALITY_COP_OUTSIDE_FOOT: "cop_outside_foot",
    QUALITY_RIGID_FAULT: "rigid_segment_fault",
    QUALITY_LOAD_UNKNOWN: "plate_force_unknown",
    QUALITY_IMPLAUSIBLE_INPUT: "implausible_input",
    QUALITY_SETTLING: "settling",
    QUALITY_NOT_SOLVED: "not_solved",
}


def quality_text(flags: int) -> str:
    """'ok' or the names of the set quality bits joined by '|'."""
    names = [name for bit, name in QUALITY_NAMES.items() if flags & bit]
    return "|".join(names) if names else "ok"


def gait_phase_pct(result: ProcessResult) -> np.ndarray:
    """Per frame, the 0-100 % position in its stride (NaN outside every stride)."""
    out = np.full(len(result.time_s), np.nan)
    for s in result.strides:
        inside = (result.time_s >= s.start_s) & (result.time_s <= s.end_s)
        out[inside] = 100.0 * (result.time_s[inside] - s.start_s) / s.duration_s
    return out


def _fmt(v: float) -> str:
    return "" if not math.isfinite(v) else f"{v:.6g}"


PROGRESSION_AXES = ("ap", "ml", "vertical")


def results_columns() -> list[str]:
    """The columns of results.csv, in order (docs/outputs.md's results.csv table lists each)."""
    cols = ["time_s", "gait_phase_pct"]
    for d in DOF_NAMES:
        cols += [f"{d}_angle_deg", f"{d}_velocity_deg_s", f"{d}_moment_nm", f"{d}_moment_nm_per_kg",
                 f"{d}_power_w", f"{d}_power_w_per_kg"]
    for j in REACTION_JOINTS:
        cols += [f"{j}_force_{a}_n" for a in "xyz"]
    for j in REACTION_JOINTS:
        cols += [f"{j}_force_{a}_n" for a in PROGRESSION_AXES]
    for j in REACTION_JOINTS:
        cols += [f"{j}_force_proximal_{a}_n" for a in "xyz"]
    cols += [f"knee_force_{a}_n" for a in "xyz"] + [f"knee_moment_{a}_nm" for a in "xyz"]
    cols += [f"grf_{a}_n" for a in "xyz"] + [f"grf_{a}_n" for a in PROGRESSION_AXES]
    cols += [f"cop_{a}_m" for a in "xyz"] + ["free_moment_z_nm"]
    cols += ["loaded_body", "kinetics", "quality", "quality_flags", "constraint_residual"]
    return cols


def _formatted(values: np.ndarray) -> np.ndarray:
    """'%.6g' strings of a float array, '' where not finite (vectorized)."""
    out = np.char.mod("%.6g", np.nan_to_num(values, nan=0.0, posinf=0.0, neginf=0.0))
    out[~np.isfinite(values)] = ""
    return out


@dataclass(frozen=True)
class ResultColumns:
    """One leg's per-frame values as the output files have them, built once (``of``, or ``build``
    for the demo) and read by results.csv, cycles.csv, the OpenSim and C3D exports and the rerun
    file. Lab frame, SI; angles and their rates in deg and deg/s; NaN where a value is not
    computed (no kinetics, no contact). Reaction forces: the proximal on the distal body (lab,
    the progression frame: NaN without one, the proximal body's frame); GRF: the ground on the
    foot; moments: Winter's signs; power: generation +."""

    time_s: np.ndarray
    gait_phase_pct: np.ndarray
    angles_deg: np.ndarray
    """(frames, 7)."""
    velocity_deg_s: np.ndarray
    moments_nm: np.ndarray
    moments_nm_per_kg: np.ndarray
    power_w: np.ndarray
    power_w_per_kg: np.ndarray
    reaction_forces_n: np.ndarray
    """(frames, 4, 3), ``REACTION_JOINTS`` order."""
    reaction_forces_progression_n: np.ndarray
    reaction_forces_proximal_n: np.ndarray
    knee_force_n: np.ndarray
    knee_moment_nm: np.ndarray
    grf_n: np.ndarray
    grf_progression_n: np.ndarray
    cop_m: np.ndarray
    """(frames, 3), NaN off contact."""
    free_moment_z_nm: np.ndarray
    loaded_body: list[str]
    kinetics: np.ndarray
    """(frames,) bool: the frame has kinetics."""
    quality: np.ndarray
    residual: np.ndarray
    mass_kg: float

    @classmethod
    def build(cls, *, time_s: np.ndarray, gait_phase_pct: np.ndarray, angles_rad: np.ndarray,
              angular_velocity_rad_s: np.ndarray, moments_nm: np.ndarray, power_w: np.ndarray, mass_kg: float,
              reaction_forces_n: np.ndarray, reaction_forces_proximal_n: np.ndarray, knee_force_n: np.ndarray,
              knee_moment_nm: np.ndarray, grf_n: np.ndarray, cop_m: np.ndarray, free_moment_z_nm: np.ndarray,
              progression: ProgressionFrame | None, loaded_body: list[str], kinetics: np.ndarray,
              quality: np.ndarray, residual: np.ndarray) -> "ResultColumns":
        """The columns from the solved arrays (rad, N·m, W, N, m; ``progression``: the walking
        direction's frame or None): the one rule for the derived ones (deg, per kg, progression
        components)."""
        n = len(time_s)
        if progression is None:
            rf_prog, grf_prog = np.full((n, 4, 3), np.nan), np.full((n, 3), np.nan)
        else:
            rf_prog, grf_prog = progression.components(reaction_forces_n), progression.components(grf_n)
        return cls(np.asarray(time_s), np.asarray(gait_phase_pct, dtype=float), np.degrees(angles_rad),
                   np.degrees(angular_velocity_rad_s), moments_nm, moments_nm / mass_kg, power_w, power_w / mass_kg,
                   reaction_forces_n, rf_prog, reaction_forces_proximal_n, knee_force_n, knee_moment_nm, grf_n,
                   grf_prog, cop_m, np.asarray(free_moment_z_nm, dtype=float), list(loaded_body),
                   np.asarray(kinetics, dtype=bool), np.asarray(quality), np.asarray(residual, dtype=float),
                   float(mass_kg))

    @classmethod
    def of(cls, result: ProcessResult) -> "ResultColumns":
        """The columns of a processed leg: its COP only in contact."""
        k = result.kinetics
        return cls.build(
            time_s=result.time_s, gait_phase_pct=gait_phase_pct(result), angles_rad=result.drivers.angles,
            angular_velocity_rad_s=result.drivers.angular_velocity, moments_nm=k.joint_moments,
            power_w=result.joint_power_w, mass_kg=result.calibration.anthropometry.subject.mass_kg,
            reaction_forces_n=k.reaction_forces, reaction_forces_proximal_n=k.reaction_forces_local,
            knee_force_n=k.knee_force, knee_moment_nm=k.knee_moment, grf_n=result.load.force_n,
            cop_m=np.where(result.load.contact[:, None], result.load.cop_m, np.nan),
            free_moment_z_nm=result.load.free_moment_nm[:, 2], progression=result.progression,
            loaded_body=result.loaded_body, kinetics=result.valid, quality=result.quality, residual=k.residual)

    def with_kinetics(self, values: np.ndarray) -> np.ndarray:
        """``values`` (frames, ...) where the frame has kinetics, NaN elsewhere."""
        return np.where(self.kinetics.reshape(-1, *([1] * (np.ndim(values) - 1))), values, np.nan)


def write_results_csv(result: ProcessResult | ResultColumns, path: Path) -> None:
    """results.csv of a processed leg (``write_results_table`` of its ``ResultColumns``)."""
    write_results_table(path, result if isinstance(result, ResultColumns) else ResultColumns.of(result))


def write_results_table(path: Path, columns: ResultColumns) -> None:
    """One row per frame, columns ``results_columns`` (``ResultColumns``: SI units in the names;
    angles and their rates in deg and deg/s), empty cells where a value is NaN. The one writer of
    results.csv (process and the demo)."""
    c = columns
    n = len(c.time_s)
    per_dof = np.stack([c.angles_deg, c.velocity_deg_s, c.moments_nm, c.moments_nm_per_kg, c.power_w,
                        c.power_w_per_kg], axis=2)
    numeric = np.concatenate([
        c.gait_phase_pct[:, None], per_dof.reshape(n, -1), c.reaction_forces_n.reshape(n, -1),
        c.reaction_forces_progression_n.reshape(n, -1), c.reaction_forces_proximal_n.reshape(n, -1), c.knee_force_n,
        c.knee_moment_nm, c.grf_n, c.grf_progression_n, c.cop_m, c.free_moment_z_nm[:, None]], axis=1)
    numeric = np.where(np.isfinite(numeric), numeric, np.nan)
    row_fmt = ",".join(["%.6g"] * numeric.shape[1])
    res = _formatted(c.residual)
    time_s, quality, loaded_body, kinetics = c.time_s, c.quality, c.loaded_body, c.kinetics
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(results_columns()) + "\n")
        # a block of rows at a time: a 10-minute 300 Hz trial's rows as Python floats at once took ~700 MB
        for start in range(0, n, _ROWS_PER_BLOCK):
            lines = []
            for i, row in enumerate(numeric[start:start + _ROWS_PER_BLOCK].tolist(), start=start):
                q = int(quality[i])
                cells = (row_fmt % tuple(row)).replace("nan", "")  # empty cells where not computed
                lines.append(f"{time_s[i]:.6f},{cells},{loaded_body[i]},{1 if kinetics[i] else 0},{q},"
                             f"{quality_text(q)},{res[i]}\n")
            f.write("".join(lines))


_ROWS_PER_BLOCK = 4096


def write_thesis_angles_csv(result: ProcessResult, path: Path) -> None:
    """The thesis's own marker angles (table 5.3 kinematic angles, table 5.5 driver angles),
    deg, one row per frame, beside the model's joint angles (``protocol.thesis_angles``)."""
    from legfoot_ros.core.protocol import thesis_angles

    th = thesis_angles(result.markers)
    keys = sorted(th)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s"] + [f"{k}_deg" for k in keys])
        for i, t in enumerate(result.time_s):
            w.writerow([f"{t:.6f}"] + [_fmt(math.degrees(th[k][i])) for k in keys])


def stride_peaks(result: ProcessResult, strides: Sequence[Stride] | None = None) -> list[dict]:
    """Per stride (``strides``, default the result's included ones; the excluded ones:
    ``excluded_strides``): events and, where the stance has
    kinetics, the peak moments (N·m, N·m/kg) and the measured DOFs' peak powers (W/kg), the peak
    vertical GRF (BW) and the work; one rule for summary.json and strides.csv."""
    mass = result.calibration.anthropometry.subject.mass_kg
    out = []
    for s in result.included_strides if strides is None else strides:
        inside = (result.time_s >= s.start_s) & (result.time_s <= s.end_s)
        stance = inside & (result.time_s <= s.toe_off_s)
        coverage, kinetic = stride_kinetics(result, s)
        entry = {"start_s": s.start_s, "toe_off_s": s.toe_off_s, "end_s": s.end_s,
                 "duration_s": s.duration_s, "stance_pct": 100.0 * s.stance_fraction,
                 "stance_kinetics_coverage": coverage}
        if kinetic:
            peaks = {}
            for j, d in enumerate(DOF_NAMES):
                m = result.kinetics.joint_moments[inside, j]
                if np.isfinite(m).any():
                    peaks[d] = {"max_nm": float(np.nanmax(m)), "min_nm": float(np.nanmin(m)),
                                "max_nm_per_kg": float(np.nanmax(m) / mass), "min_nm_per_kg": float(np.nanmin(m) / mass)}
            entry["moment_peaks"] = peaks
            entry["power_peaks"] = power_peaks(result, inside)
            fz = result.load.force_n[stance, 2]
            entry["peak_vertical_grf_bw"] = float(np.nanmax(fz) / (mass * 9.81))
        else:
            entry["moment_peaks"] = None
            entry["power_peaks"] = None
            entry["why_no_kinetics"] = "stance not measured by a force plate (or markers missing)"
        entry.update(stride_work(result, inside, kinetic))
        out.append(entry)
    return out


def stride_entry(result: ProcessResult, s: Stride) -> dict:
    """One stride's summary.json entry (``stride_peaks``), also its strides.csv row's values."""
    return stride_peaks(result, [s])[0]


def power_peaks(result: ProcessResult, inside: np.ndarray) -> dict:
    """{dof: {max_w_per_kg, min_w_per_kg}} of the measured DOFs' joint power over the frames
    ``inside`` (a DOF without a finite power there is left out)."""
    mass = result.calibration.anthropometry.subject.mass_kg
    out = {}
    for j, d in enumerate(DOF_NAMES):
        p = result.joint_power_w[inside, j]
        if d in result.measured_dofs and np.isfinite(p).any():
            out[d] = {"max_w_per_kg": float(np.nanmax(p) / mass), "min_w_per_kg": float(np.nanmin(p) / mass)}
    return out


MIN_WORK_COVERAGE = 0.9
"""Least fraction of a stride's frame intervals with power for its work to be reported."""


def stride_work(result: ProcessResult, inside: np.ndarray, stance_measured: bool) -> dict:
    """Per DOF the positive and negative work of the net joint moment over one stride's frames
    (``inside``), J and J/kg (``core.power.work``), when the stance was measured and power covers
    at least ``MIN_WORK_COVERAGE`` of the stride; else ``work`` is None with the reason."""
    from legfoot_ros.core.power import coverage, work

    mass = result.calibration.anthropometry.subject.mass_kg
    p = result.joint_power_w[inside]
    cov = float(np.min(coverage(p))) if p.shape[0] >= 2 else 0.0
    if not stance_measured or cov < MIN_WORK_COVERAGE:
        why = ("stance not measured by a force plate (or markers missing)" if not stance_measured else
               f"power over {cov:.0%} of the stride, expected >= {MIN_WORK_COVERAGE:.0%}")
        return {"work": None, "why_no_work": why, "work_coverage": cov}
    pos, neg = work(result.time_s[inside], p)
    return {"work": {d: {"positive_j": float(pos[j]), "negative_j": float(neg[j]),
                         "positive_j_per_kg": float(pos[j] / mass), "negative_j_per_kg": float(neg[j] / mass)}
                     for j, d in enumerate(DOF_NAMES) if d in result.measured_dofs},
            "work_coverage": cov}


def summary(result: ProcessResult, *, timing_s: dict[str, float] | None = None) -> dict:
    """The summary.json content."""
    cal = result.calibration
    n = len(result.time_s)
    q = result.quality
    return {
        "source": result.source,
        "side": result.side,
        "subject": cal.anthropometry.to_dict()["subject"],
        "frames": n,
        "rate_hz": result.rate_hz,
        "frames_with_kinetics": int(result.valid.sum()),
        "frames_flagged": {name: int(np.count_nonzero(q & bit)) for bit, name in QUALITY_NAMES.items()},
        "events": [{"side": e.side, "kind": e.kind, "time_s": e.time_s, "source": e.source,
                    "kinematic_error_s": None if not math.isfinite(e.kinematic_error_s) else e.kinematic_error_s,
                    "label": e.label or None}
                   for e in result.events],
        **_event_keys(result),
        "strides": stride_peaks(result),
        "excluded_strides": excluded_strides(result),
        "spatiotemporal": spatiotemporal_summary(result),
        "measured": {"markers": {m: p for m, p in cal.markers.items()}, "geometry": cal.measured,
                     "joint_angles": result.measured_dofs,
                     "not_measured": {d: nm.to_dict() for d, nm in result.not_measured.items()}},
        "assumed": cal.assumed + [f"{d} not measured: {nm.reason}" for d, nm in result.not_measured.items()],
        "reference_pose": cal.reference,
        "progression_frame": None if result.progression is None else result.progression.to_dict(),
        "angle_zero": cal.angle_zero,
        "warnings": [w.to_dict() for w in result.warnings],
        "gaps": {m: [{"start_frame": a, "end_frame": b, "method": meth} for a, b, meth in g]
                 for m, g in result.gap_summary.items() if g},
        "options": vars(result.options),
        "max_constraint_residual": float(np.nanmax(result.kinetics.residual)) if result.valid.any() else None,
        "timing_s": timing_s or result.timing_s,
        "notes": result.notes,
        "quality_flags": {name: bit for bit, name in QUALITY_NAMES.items()},
    }


def both_legs_summary(results: dict[str, ProcessResult], docs: dict[str, dict]) -> dict:
    """DIR/summary.json of a both-legs run: the trial and subject once, each leg's own summary
    (as in DIR/<side>/summary.json) under ``legs``, and every leg's warnings with its side."""
    first = next(iter(results.values()))
    out = {
        "source": first.source,
        "sides": list(results),
        "subject": {k: v for k, v in docs[first.side]["subject"].items() if k in ("mass_kg", "height_m")},
        "legs": {side: {"dir": side, **docs[side]} for side in results},
        "warnings": [{"side": side, **w} for side in results for w in docs[side]["warnings"]],
    }
    spt = {side: docs[side]["spatiotemporal"][side] for side in results
           if isinstance(docs[side].get("spatiotemporal"), dict) and side in docs[side]["spatiotemporal"]}
    if spt:
        out["spatiotemporal"] = spt
    return out


def mean_walking_speed(spatiotemporal_doc: dict, side: str) -> float | None:
    """One foot's mean walking speed, m/s, from summary.json ``spatiotemporal`` (None without)."""
    stat = (spatiotemporal_doc.get(side) or {}).get("walking_speed_m_s") or {}
    return stat.get("mean")


def normative_comparison(result: ProcessResult, source: str, bands: dict, conditions: BandConditions | None = None,
                         *, markers: str | None = None,
                         speed_m_s: float | None = None) -> tuple[dict, list[InputWarning]]:
    """summary.json 'normative' and its warnings: per curve of the band file, the subject's mean
    curve over its strides against the band (``core.normative.compare``: RMS z, % of the cycle
    within 1 SD); how the band fits the trial (``core.normative.band_fit``: ``conditions`` of
    the band file, the trial's marker map name ``markers``, angle zero and mean walking speed,
    m/s); each band curve not compared with why (``not_compared``) and, when none was,
    ``empty_why`` with a ``normative_empty`` warning."""
    from legfoot_ros.core.normative import POINTS, band_fit, compare, empty_reason, why_not_compared
    from legfoot_ros.core.pipeline import stride_curves, stride_kinetics

    fit = band_fit(conditions, markers=markers, angle_zero=result.calibration.angle_zero,
                   speed_m_s=speed_m_s, band_file=source, source=result.source)
    points = next(iter(bands.values())).mean.size if bands else POINTS
    curves = stride_curves(result, points)
    with warnings.catch_warnings():  # a point no stride has is NaN, by design
        warnings.simplefilter("ignore", RuntimeWarning)
        means = {k: np.nanmean(np.array(v), axis=0) for k, v in curves.items()
                 if k.split(".")[0] not in fit.skipped_kinds}
    compared = compare(means, bands)
    included = [s for s in result.strides if not getattr(s, "excluded", "")]  # the strides of the means
    not_compared = why_not_compared(sorted(bands), set(compared), n_strides=len(included),
                                    n_kinetic_strides=sum(stride_kinetics(result, s)[1] for s in included),
                                    not_measured={d: nm.reason for d, nm in result.not_measured.items()},
                                    skipped_kinds=fit.skipped_kinds)
    doc = {"file": source, "definition": "z = (subject's mean curve - band mean) / band SD per point of the "
                                         "gait cycle; rms_z over the cycle, within_1sd_pct of the points",
           "curves": compared, "not_compared": not_compared,
           "warnings": [w.to_dict() for w in fit.warnings]}
    found = list(fit.warnings)
    if not compared:
        doc["empty_why"] = empty_reason(not_compared)
        found.append(InputWarning("normative_empty", f"{result.source}: {result.side}: nothing compared with band "
                                                     f"{source}: {doc['empty_why']}"))
        doc["warnings"].append(found[-1].to_dict())
    return doc, found


def _event_keys(result: ProcessResult) -> dict:
    """summary.json ``event_selection`` (mode, per foot 'file' or 'detected', the label map,
    unmapped and ignored labels) and ``event_comparison`` (each file event against the nearest
    detected one: ``difference_s`` = detected - file, s, null when none within ``window_s``)."""
    sel = result.event_selection
    out = {} if sel is None else {"event_selection": sel.selection_dict(), "event_comparison": sel.comparison_dict()}
    if result.trial_events is not None:
        out["event_detection"] = result.trial_events.detection_dict()
        out["event_check"] = result.trial_events.check.to_dict()
    return out


def excluded_strides(result: ProcessResult) -> list[dict]:
    """summary.json ``excluded_strides``: this leg's strides left out of the means and curves, each
    with its events, the warning code (``Stride.excluded``) and why."""
    check = result.trial_events.check if result.trial_events is not None else None
    return [{"start_s": s.start_s, "toe_off_s": s.toe_off_s, "end_s": s.end_s, "excluded": s.excluded,
             "reason": check.reason(s) if check is not None else ""} for s in result.strides if s.excluded]


def write_summary(result: ProcessResult, path: Path, *, normative: tuple | None = None, **kw) -> dict:
    """Write summary.json; ``normative``: (band file, bands, ``BandConditions`` or None, marker
    map name): the comparison is added and its warnings join ``result.warnings`` and the
    summary's."""
    doc = summary(result, **kw)
    if normative is not None:
        file, bands, conditions, markers = normative
        doc["normative"], found = normative_comparison(
            result, file, bands, conditions, markers=markers,
            speed_m_s=mean_walking_speed(doc["spatiotemporal"], result.side))
        result.warnings += found
        doc["warnings"] += [w.to_dict() for w in found]
    path.write_text(json.dumps(doc, indent=2, default=float), encoding="utf-8")
    return doc


# ------------------------------------------------------------------ subject.yaml


def write_subject(calibration: Calibration, pm_reference: dict[str, np.ndarray], *, marker_map: str,
                  static: bool, path: Path) -> None:
    """subject.yaml: what ``legfoot process --subject`` needs to rebuild the same model (subject
    data, reference marker pose) plus the derived geometry and what was measured vs. assumed."""
    doc = {
        "format": "legfoot_ros subject 1",
        "marker_map": marker_map,
        "static": static,
        "reference_markers_m": {m: [float(x) for x in p] for m, p in pm_reference.items()
                                if np.all(np.isfinite(p))},
        **calibration.to_dict(),
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")


def read_subject(path: Path) -> tuple[Calibration, dict]:
    """Rebuild the calibration stored by ``write_subject``."""
    from legfoot_ros.files.yaml_files import read_yaml

    doc = read_yaml(path, "subject file", TrialFileError)
    if not isinstance(doc, dict) or doc.get("format") != "legfoot_ros subject 1":
        raise TrialFileError(f"{path}: expected a subject file written by 'legfoot calibrate' "
                             f"(format: legfoot_ros subject 1)")
    try:
        subj = doc["subject"]
        markers = {m: np.array(v, dtype=float)[None, :] for m, v in doc["reference_markers_m"].items()}
        pm = ProtocolMarkers(subj["side"], np.zeros(1), 1.0, markers, dict(doc.get("markers", {})))
        cal = calibrate(pm, mass_kg=subj["mass_kg"], height_m=subj["height_m"], foot_length_m=subj["foot_length_m"],
                        static=bool(doc.get("static", True)), frame=0, source=str(doc.get("reference_pose", path)))
    except (KeyError, TypeError, ValueError) as exc:
        raise TrialFileError(f"{path}: field missing or malformed ({exc})") from None
    cal.reference = str(doc.get("reference_pose", cal.reference))
    return cal, doc
