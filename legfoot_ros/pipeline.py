"""Markers and force plates -> joint kinetics of one leg, for a whole trial (``legfoot process``).

Steps (thesis chapter V): marker map -> protocol markers of both legs; short gaps filled
(rigid-body fill from the segment's other markers, else spline), longer gaps kept; zero-phase
Butterworth (3rd order, 6 Hz markers, 16 Hz plates); subject calibration (static trial, or a
quiet frame of the walking trial with theoretical talus axes); joint angles and knee pose from
the markers with derivatives of the filtered signals; plates to feet and, frame by frame, to
the body of the foot under the centre of pressure; inverse dynamics of the frames that have
all drivers and a known load; gait events, strides and the gait-cycle axis.

Frames that cannot give kinetics are never made up: they carry NaN and a quality flag.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from .core.calibration import Calibration, calibrate
from .core.conventions import DOF_NAMES, side_sign
from .core.drivers import marker_drivers, with_derivatives
from .core.dynamics import ExternalLoad, TrialResult, inverse_dynamics_trial
from .core.errors import LegfootError
from .core.events import IC, TO, GaitEvent, Stride, detect_events, strides
from .core.filters import zero_phase
from .core.forceplates import FootLoad, assign_plates, cop_outside_foot
from .core.gaps import fill_gaps
from .core.kinematics import DriverSample
from .core.model import LegFootModel
from .core.protocol import MarkerMap, ProtocolMarkers, apply_marker_map
from .core.trial import ForcePlateData, Trial

Array = NDArray[np.float64]

QUALITY_MISSING_MARKERS = 1
"""A marker the drivers need is missing (a gap longer than the fill limit): no kinetics."""
QUALITY_FILLED = 2
"""A marker sample of this frame was gap-filled (kinetics computed, flagged)."""
QUALITY_SHARED_PLATE = 4
"""The foot stands on a plate the other foot also loads: load unknown, no kinetics."""
QUALITY_UNMEASURED_CONTACT = 8
"""The foot is on the ground off the plates: its load is not measured, no kinetics."""
QUALITY_COP_OUTSIDE_FOOT = 16
"""The centre of pressure lies outside the foot (more than 3 cm behind the heel marker, 5 cm
beyond the toe marker or 8 cm beside the foot's long axis): the load cannot be this foot's
alone (e.g. the other foot on the same plate), no kinetics."""

RIGID_GROUPS = {
    "leg": ["M7", "M8", "M12", "M13"],
    "rearfoot": ["M5", "M6", "M9"],
    "forefoot": ["M3", "M4", "M5", "M6"],
    "toes": ["M1", "M2", "M3", "M4"],
}
"""Markers taken as one rigid cluster for gap filling (a gap is filled from at least three
other visible markers of one of its groups)."""


class ProcessingError(LegfootError, RuntimeError):
    """The trial cannot be processed (names the reason)."""


@dataclass
class ProcessOptions:
    """Signal-conditioning settings (thesis defaults)."""

    marker_cutoff_hz: float = 6.0
    force_cutoff_hz: float = 16.0
    max_gap_frames: int = 10
    contact_threshold_n: float = 20.0


@dataclass
class ProcessResult:
    """Everything ``legfoot process`` computes for one leg of one trial (SI, lab frame Z up)."""

    source: str
    side: str
    time_s: Array
    rate_hz: float
    calibration: Calibration
    model: LegFootModel
    markers: ProtocolMarkers
    """Filtered protocol markers of this leg."""
    drivers: DriverSample
    kinetics: TrialResult
    """Inverse dynamics over all frames (NaN where not computed)."""
    load: FootLoad
    valid: NDArray[np.bool_]
    quality: NDArray[np.int_]
    options: ProcessOptions
    measured_dofs: list[str]
    events: list[GaitEvent] = field(default_factory=list)
    strides: list[Stride] = field(default_factory=list)
    gap_summary: dict[str, list[tuple[int, int, str]]] = field(default_factory=dict)
    timing_s: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def loaded_body(self) -> list[str]:
        return [b if self.valid[k] and self.load.contact[k] else "" for k, b in enumerate(self.load.body)]


def _protocol(trial: Trial, mmap: MarkerMap, side: str, static: Trial | None,
              options: ProcessOptions) -> tuple[ProtocolMarkers, NDArray[np.bool_], dict]:
    """Protocol markers of one leg: mapped, gap-filled, filtered; and the filled mask."""
    pm = apply_marker_map(trial.markers, mmap, side, static=None if static is None else static.markers,
                          source=trial.source)
    names = [m for m in pm.positions]
    stack = np.stack([pm.positions[m] for m in names], axis=1)
    groups = {g: [m for m in ms if m in pm.positions] for g, ms in RIGID_GROUPS.items()}
    filled, report, mask = fill_gaps(stack, names, pm.rate_hz, max_gap_frames=options.max_gap_frames,
                                     rigid_groups=groups)
    pm.raw = {m: stack[:, i, :] for i, m in enumerate(names)}  # as mapped, before filling and filtering
    smooth, _ = zero_phase(filled, pm.rate_hz, options.marker_cutoff_hz)
    pm.positions = {m: smooth[:, i, :] for i, m in enumerate(names)}
    gaps = {m: [(g.start_frame, g.end_frame, g.method) for g in report.gaps.get(m, [])] for m in names}
    return pm, mask.any(axis=1), gaps


def _filter_load(load: FootLoad, rate_hz: float, cutoff_hz: float, threshold_n: float) -> FootLoad:
    """16 Hz zero-phase filtering of the foot's force and free moment; the COP is filtered
    within each contact only (it is undefined outside); the contact threshold is applied again
    to the filtered force."""
    f = np.where(np.isfinite(load.force_n), load.force_n, np.nan)
    force, _ = zero_phase(f, rate_hz, cutoff_hz)
    moment, _ = zero_phase(np.where(np.isfinite(load.free_moment_nm), load.free_moment_nm, np.nan), rate_hz,
                           cutoff_hz)
    cop_in = np.where(load.contact[:, None], load.cop_m, np.nan)
    cop, _ = zero_phase(cop_in, rate_hz, cutoff_hz)
    contact = load.contact & (force[:, 2] >= threshold_n)
    force = np.where(contact[:, None] | ~np.isfinite(force), force, 0.0)
    moment = np.where(contact[:, None] | ~np.isfinite(moment), moment, 0.0)
    cop = np.where(contact[:, None], cop, np.nan)
    return FootLoad(load.side, load.time_s, force, cop, moment, list(load.body), contact, load.plate_index,
                    dict(load.flags))


def process_trial(trial: Trial, mmap: MarkerMap, side: str, *, mass_kg: float, height_m: float,
                  foot_length_m: float | None = None, static: Trial | None = None,
                  calibration: Calibration | None = None, options: ProcessOptions | None = None,
                  progress: Callable[[str, float], None] | None = None) -> ProcessResult:
    """Process one leg of a trial (see the module docstring)."""
    options = options or ProcessOptions()
    side_sign(side)
    timing: dict[str, float] = {}
    notes: list[str] = list(trial.notes)
    t0 = time.perf_counter()

    def step(name: str, fraction: float) -> None:
        timing[name] = time.perf_counter() - t0
        if progress is not None:
            progress(name, fraction)

    pm, filled_any, gaps = _protocol(trial, mmap, side, static, options)
    other_side = "left" if side == "right" else "right"
    try:  # the other foot only tells which plate it stands on: its mapped markers suffice
        other = apply_marker_map(trial.markers, mmap, other_side, static=None if static is None else static.markers,
                                 source=trial.source)
        feet = {side: pm.positions, other_side: other.positions}
    except LegfootError as exc:
        feet = {side: pm.positions}
        notes.append(f"{other_side} leg markers unavailable for plate assignment: {exc}")
    step("markers", 0.2)

    if calibration is not None:
        cal = calibration
        notes.append(f"subject model from a subject file (reference pose: {cal.reference})")
    elif static is not None:
        pm_static = apply_marker_map(static.markers, mmap, side, static=static.markers, source=static.source)
        cal = calibrate(pm_static, mass_kg=mass_kg, height_m=height_m, foot_length_m=foot_length_m, static=True,
                        source=static.source)
    else:
        cal = calibrate(pm, mass_kg=mass_kg, height_m=height_m, foot_length_m=foot_length_m, static=False,
                        source=trial.source)
        notes.append("no static trial: the reference pose is a quiet stance frame and the talus link and "
                     "talocalcaneal axis are the thesis's theoretical ones")
    model = LegFootModel(cal.anthropometry)
    step("calibration", 0.3)

    md = marker_drivers(model, cal, pm)
    for k, name in enumerate(DOF_NAMES):
        col = md.angles[:, k]
        if name in md.measured_dofs and np.isfinite(col).any() and np.nanmax(col) - np.nanmin(col) < 1e-6:
            md.measured_dofs.remove(name)
            notes.append(f"{name}: not measured (the marker set makes this joint rigid: its markers are "
                         f"constructed from one segment's markers); held at its reference value")
    drivers = with_derivatives(md, pm.rate_hz)
    finite = np.all(np.isfinite(np.concatenate([
        drivers.angles, drivers.angular_acceleration, drivers.knee_point, drivers.knee_acceleration,
        drivers.knee_x, drivers.knee_y, drivers.knee_alpha], axis=1)), axis=1)
    step("drivers", 0.4)

    n = len(pm.time_s)
    plates: list[ForcePlateData] = [_with_outline(p, notes) for p in trial.plates]
    if plates:
        assignment = assign_plates(plates, feet, pm.time_s, threshold_n=options.contact_threshold_n)
        load = _filter_load(assignment[side], pm.rate_hz, options.force_cutoff_hz, options.contact_threshold_n)
    else:
        z = np.zeros((n, 3))
        load = FootLoad(side, pm.time_s, z, np.full((n, 3), np.nan), z.copy(), [""] * n, np.zeros(n, bool),
                        np.full(n, -1, dtype=np.intp), {})
        notes.append("no force plates: kinetics only where the foot is off the ground")
    from .core.forceplates import loaded_body
    load.body = loaded_body(load.cop_m, pm.positions)
    step("force plates", 0.5)

    events = detect_events(pm.time_s, {s_: _event_markers(m) for s_, m in feet.items()}, {side: load},
                           threshold_n=options.contact_threshold_n)
    own = [e for e in events if e.side == side]
    stance = np.zeros(n, dtype=bool)
    for e in own:
        if e.kind == IC:
            nxt = [x.time_s for x in own if x.kind == TO and x.time_s > e.time_s]
            stance |= (pm.time_s >= e.time_s) & (pm.time_s <= (nxt[0] if nxt else pm.time_s[-1]))
    first_to = [x.time_s for x in own if x.kind == TO]
    first_ic = [x.time_s for x in own if x.kind == IC]
    if first_to and (not first_ic or first_to[0] < first_ic[0]):  # the trial starts in stance
        stance |= pm.time_s <= first_to[0]
    step("events", 0.55)

    quality = np.zeros(n, dtype=int)
    quality[~finite] |= QUALITY_MISSING_MARKERS
    quality[filled_any] |= QUALITY_FILLED
    shared = load.flags.get("shared", np.zeros(n, bool))
    quality[shared] |= QUALITY_SHARED_PLATE
    planted = _kinematic_contact(pm) | stance
    unmeasured = planted & ~load.contact & ~shared
    quality[unmeasured] |= QUALITY_UNMEASURED_CONTACT
    outside = load.contact & cop_outside_foot(load.cop_m, pm.positions)
    quality[outside] |= QUALITY_COP_OUTSIDE_FOOT
    valid = finite & ~shared & ~unmeasured & ~outside

    idx = np.flatnonzero(valid)
    loads: list[ExternalLoad | None] = [load.external_load(int(k)) for k in idx]
    sub = DriverSample(*(np.ascontiguousarray(getattr(drivers, f)[idx]) for f in DriverSample.__dataclass_fields__))
    kin = _empty_result(pm.time_s)
    if idx.size:
        res = inverse_dynamics_trial(model, pm.time_s[idx], sub, loads)
        for name in TrialResult.__dataclass_fields__:
            if name == "time_s":
                continue
            getattr(kin, name)[idx] = getattr(res, name)
    step("inverse dynamics", 0.9)
    return ProcessResult(trial.source, side, pm.time_s, pm.rate_hz, cal, model, pm, drivers, kin, load, valid,
                         quality, options, md.measured_dofs, events, strides(events, side), gaps, timing, notes)


def _event_markers(markers: dict[str, Array]) -> dict[str, Array]:
    """Foot markers for the kinematic event detection, which needs a heel (M9) and a toe (M2)
    marker: without M2 the hallux M1, else the MTP centre, stands in."""
    out = dict(markers)
    if "M2" not in out:
        if "M1" in out:
            out["M2"] = out["M1"]
        elif "M3" in out and "M4" in out:
            out["M2"] = 0.5 * (out["M3"] + out["M4"])
    return out


def _with_outline(plate: ForcePlateData, notes: list[str]) -> ForcePlateData:
    """A plate without corners (e.g. OpenSim .mot) gets the rectangle spanned by its loaded
    centres of pressure plus 5 cm as its outline, for deciding which foot stands on it."""
    c = np.asarray(plate.corners_m, dtype=float)
    if c.shape == (4, 3) and np.all(np.isfinite(c)):
        return plate
    cop = plate.cop_m[np.all(np.isfinite(plate.cop_m), axis=1)]
    if cop.size == 0:
        lo = hi = np.zeros(3)
    else:
        lo, hi = cop.min(axis=0) - 0.05, cop.max(axis=0) + 0.05
    z = float(np.nanmedian(cop[:, 2])) if cop.size else 0.0
    corners = np.array([[lo[0], lo[1], z], [hi[0], lo[1], z], [hi[0], hi[1], z], [lo[0], hi[1], z]])
    notes.append(f"plate {plate.name}: no corners in the file; outline = extent of its COP + 5 cm")
    from dataclasses import replace
    return replace(plate, corners_m=corners)


def _kinematic_contact(pm: ProtocolMarkers) -> NDArray[np.bool_]:
    """Frames in which the foot rests on the ground by its markers: a sole marker (heel or
    metatarsal heads) within 3 cm of its lowest height in the trial and moving slower than
    0.5 m/s horizontally."""
    n = len(pm.time_s)
    out = np.zeros(n, dtype=bool)
    for m in ("M9", "M3", "M4"):
        p = pm.positions.get(m)
        if p is None:
            continue
        z = p[:, 2]
        low = z < np.nanmin(z) + 0.03
        v = np.linalg.norm(np.gradient(p[:, :2], 1.0 / pm.rate_hz, axis=0), axis=1)
        out |= low & (v < 0.5)
    return out


def _empty_result(time_s: Array) -> TrialResult:
    n = len(time_s)
    nan = lambda *s: np.full((n, *s), np.nan)  # noqa: E731
    return TrialResult(time_s, nan(63), nan(63), nan(63), nan(7), nan(7), nan(7), nan(4, 3), nan(4, 3), nan(3),
                       nan(3), nan(), np.full(n, -1, dtype=int))


__all__ = ["ProcessOptions", "ProcessResult", "ProcessingError", "process_trial", "DOF_NAMES",
           "QUALITY_MISSING_MARKERS", "QUALITY_FILLED", "QUALITY_SHARED_PLATE", "QUALITY_UNMEASURED_CONTACT",
           "QUALITY_COP_OUTSIDE_FOOT"]
