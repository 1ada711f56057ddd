"""Markers and force plates -> joint kinetics of one leg, for a whole trial (``legfoot process``).

Steps (thesis chapter V): marker map -> protocol markers of both legs (applied once per trial and
side, ``MappedTrial``, which every step below reads); short gaps filled
(rigid-body fill from the segment's other markers, else spline), longer gaps kept; zero-phase
Butterworth (3rd order, 6 Hz markers, 16 Hz plates); subject calibration (static trial, or a
quiet frame of the walking trial with theoretical talus axes); joint angles and knee pose from
the markers with derivatives of the filtered signals; plates to feet and, frame by frame, to
the body of the foot under the centre of pressure; inverse dynamics of the frames that have
all drivers and a known load. The gait events of both feet are found once per trial
(``trial_events``: the file's own or detected, ``ProcessOptions.events``; plate events on the
unfiltered force at the plates' rate), checked (``core.event_checks``), and give every leg's
run the same strides, gait-cycle axis and spatiotemporal table.

Frames that cannot give kinetics are never made up: they carry NaN and a quality flag.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from legfoot_ros.core.calibration import ANGLE_ZERO_FRAMES, Calibration, calibrate
from legfoot_ros.core.conventions import DOF_NAMES, side_sign
from legfoot_ros.core.dynamics import TrialResult
from legfoot_ros.core.errors import LegfootError
from legfoot_ros.core.event_checks import EventCheck, check_events
from legfoot_ros.core.events import PLATE_EVENT_THRESHOLD_N, GaitEvent, Stride, detect_events
from legfoot_ros.core.file_events import EventSelection, event_labels, select_events
from legfoot_ros.core.forceplates import FootLoad, assign_plates, resample_plate, with_outline
from legfoot_ros.core.gaps import fill_gaps
from legfoot_ros.core.guards import RIGID_SEGMENTS, InputWarning, calibration_warnings, check_side, check_static
from legfoot_ros.core.kinematics import DriverSample
from legfoot_ros.core.leg import (QUALITY_COP_OUTSIDE_FOOT, QUALITY_FILLED, QUALITY_LOAD_UNKNOWN, QUALITY_MISSING_MARKERS,
                       QUALITY_RIGID_FAULT,
                       QUALITY_SHARED_PLATE, QUALITY_UNMEASURED_CONTACT, LegFrame, LegOptions, LegProcessor)
from legfoot_ros.core.model import LegFootModel
from legfoot_ros.core.measured import NotMeasured, not_measured_joints, not_measured_warnings
from legfoot_ros.core.power import joint_power
from legfoot_ros.core.progression import ProgressionError, ProgressionFrame, progression_frame
from legfoot_ros.core.protocol import PROTOCOL_MARKERS, MarkerMap, MarkerMapError, ProtocolMarkers, apply_marker_map
from legfoot_ros.core.spatiotemporal import Spatiotemporal, spatiotemporal
from legfoot_ros.core.trial import ForcePlateData, Trial

Array = NDArray[np.float64]

RIGID_GROUPS = {g.name: list(g.markers) for g in RIGID_SEGMENTS}
"""Markers taken as one rigid cluster for gap filling (a gap is filled from at least three
other visible markers of one of its groups)."""


class ProcessingError(LegfootError, RuntimeError):
    """The trial cannot be processed (names the reason)."""


class TrialTooShortError(ProcessingError):
    """A walking trial with fewer marker frames than the filters and derivatives need."""


def min_trial_frames() -> int:
    """Marker frames a walking trial needs: more than the zero-phase filter's odd padding (12 for
    the thesis's 3rd order), so that the markers are filtered and differentiated, not passed
    through raw (13 frames)."""
    from legfoot_ros.core.filters import THESIS_MARKER_CUTOFF_HZ, THESIS_ORDER, butterworth_sos, default_padlen

    return default_padlen(butterworth_sos(THESIS_MARKER_CUTOFF_HZ, 100.0, THESIS_ORDER)) + 1


def check_walking_trial(trial: Trial) -> None:
    """Refuse a walking trial too short to process (0, 1, 2 ... frames): ``TrialTooShortError``
    naming the file, its frame count and what is needed."""
    n = len(trial.markers.time_s)
    need = min_trial_frames()
    if n < need:
        raise TrialTooShortError(f"{trial.source}: {n} marker frame{'s' if n != 1 else ''}; a walking trial needs "
                                 f"at least {need} (the markers are filtered forward and backward with "
                                 f"{need - 1} frames of padding, then differentiated)")


def check_static_trial(trial: Trial) -> None:
    """Refuse a static trial without a marker frame (one frame is a legitimate static trial):
    ``TrialTooShortError`` naming the file."""
    if len(trial.markers.time_s) == 0:
        raise TrialTooShortError(f"{trial.source}: 0 marker frames; a static trial needs at least 1")


@dataclass
class ProcessOptions:
    """Signal-conditioning settings (thesis defaults)."""

    marker_cutoff_hz: float = 6.0
    force_cutoff_hz: float = 16.0
    max_gap_frames: int = 10
    contact_threshold_n: float = 20.0
    events: str = "auto"
    """Which events make the strides: 'auto', 'file' or 'detect' (``core.file_events``)."""
    event_labels: dict[str, list[str]] | None = None
    """File-event labels per kind ('IC', 'TO', 'ignore') over the marker map's (``--event-labels``)."""
    event_threshold_n: float = PLATE_EVENT_THRESHOLD_N
    """Vertical force whose crossings are the plate events, N (``--event-threshold``; the kinetics'
    contact threshold is ``contact_threshold_n``)."""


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
    """Every stride of this leg, included and excluded (``Stride.excluded`` says why): the means and
    curves take only the included ones (``included_strides``)."""
    gap_summary: dict[str, list[tuple[int, int, str]]] = field(default_factory=dict)
    timing_s: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    warnings: list[InputWarning] = field(default_factory=list)
    """Flagged findings about the inputs (``guards``, the leg processor): summary.json 'warnings'."""
    progression: ProgressionFrame | None = None
    """The walking direction's frame (ap, ml, vertical), None when the data gives none (a note says why)."""
    other_markers: dict[str, Array] = field(default_factory=dict)
    """The other leg's mapped protocol markers (m, lab; NaN where missing; not gap-filled or
    filtered); empty when the other leg is not tracked."""
    not_measured: dict[str, NotMeasured] = field(default_factory=dict)
    """The joints the markers do not measure, with why (``core.measured``); ``measured_dofs`` are the others."""

    @property
    def joint_power_w(self) -> Array:
        """(frames, 7) power of each joint's net moment, W, positive = generation (``core.power``);
        NaN where there are no kinetics."""
        return joint_power(self.kinetics.joint_torques, self.drivers.angular_velocity, self.model.anatomical_sign)
    event_selection: EventSelection | None = None
    """Where ``events`` came from (file or detected), the detected ones and their comparison."""
    trial_events: TrialEvents | None = None
    """The trial's one event set (both feet, checked; ``trial_events``), shared by every leg's run."""

    @property
    def included_strides(self) -> list[Stride]:
        """The strides of this leg that count in the means and curves (not ``Stride.excluded``)."""
        return [s for s in self.strides if not s.excluded]

    @property
    def loaded_body(self) -> list[str]:
        return [b if self.valid[k] and self.load.contact[k] else "" for k, b in enumerate(self.load.body)]


class MappedTrial:
    """A trial with the marker map applied once per side (``apply_marker_map``): both legs'
    protocol markers as mapped (m, lab frame; NaN where missing; not gap-filled or filtered), the
    one mapping every step of ``legfoot process`` reads (``select_side``, ``legs_in_trial``,
    ``trial_events``, ``leg_calibration``, ``leg_inputs``, ``process_trial``). A side the map
    cannot apply keeps its error, raised where that side is asked for. ``static``: the static
    trial, mapped the same way (its markers as the static clusters' reference), or None. The
    arrays are shared between the steps: none of them writes into them."""

    def __init__(self, trial: Trial, mmap: MarkerMap, static: Trial | None = None) -> None:
        self.trial, self.mmap, self.static = trial, mmap, static
        self._legs: dict[str, ProtocolMarkers | LegfootError] = {}
        # a static trial given as the trial itself (``legfoot calibrate``) is mapped once, too
        self._static_legs: dict[str, ProtocolMarkers | LegfootError] = self._legs if static is trial else {}
        self._filled: dict[tuple[str, int], tuple[ProtocolMarkers, NDArray[np.bool_], dict[str, Any]]] = {}

    @staticmethod
    def of(trial: "Trial | MappedTrial", mmap: MarkerMap, static: Trial | None = None) -> "MappedTrial":
        """``trial`` if it is mapped already (by ``mmap``, with ``static``), else ``trial`` mapped."""
        if isinstance(trial, MappedTrial):
            if trial.mmap is not mmap or trial.static is not static:
                raise ProcessingError(f"{trial.trial.source}: mapped with marker map {trial.mmap.name!r} and "
                                      f"{'a' if trial.static is not None else 'no'} static trial, asked for "
                                      f"{mmap.name!r} and {'a' if static is not None else 'no'} static trial")
            return trial
        return MappedTrial(trial, mmap, static)

    def leg(self, side: str) -> ProtocolMarkers:
        """This trial's protocol markers of ``side`` as mapped (a new object over the shared
        arrays; the map is applied at the first call for the side); raises the mapping's error
        (``MarkerMapError`` ...) when the map cannot apply, at every call."""
        return _copy(_mapped(self._legs, self.trial, self.mmap, side, self.static))

    def static_leg(self, side: str) -> ProtocolMarkers:
        """The static trial's protocol markers of ``side`` as mapped (``leg``), its own markers
        the static clusters' reference."""
        if self.static is None:
            raise ProcessingError(f"{self.trial.source}: no static trial was given")
        return _copy(_mapped(self._static_legs, self.static, self.mmap, side, self.static))

    def filled(self, side: str, max_gap_frames: int) -> tuple[ProtocolMarkers, NDArray[np.bool_], dict[str, Any]]:
        """``side``'s markers gap-filled (``_protocol``), computed once per side and gap length;
        each call gets its own ``ProtocolMarkers`` object (``process_trial`` replaces its
        ``positions`` with the filtered markers)."""
        key = (side, int(max_gap_frames))
        if key not in self._filled:
            self._filled[key] = _protocol(self.leg(side), max_gap_frames)
        pm, mask, gaps = self._filled[key]
        return _copy(pm), mask, gaps


def _mapped(cache: dict[str, ProtocolMarkers | LegfootError], trial: Trial, mmap: MarkerMap, side: str,
            static: Trial | None) -> ProtocolMarkers:
    """``apply_marker_map`` of ``side`` once per ``cache``: its markers, or its error raised again."""
    if side not in cache:
        try:
            cache[side] = apply_marker_map(trial.markers, mmap, side, static=None if static is None else static.markers,
                                           source=trial.source)
        except LegfootError as exc:
            cache[side] = exc
    got = cache[side]
    if isinstance(got, LegfootError):
        raise got
    return got


def _copy(pm: ProtocolMarkers) -> ProtocolMarkers:
    """A new ``ProtocolMarkers`` with new dicts over the same (read-only) arrays."""
    return ProtocolMarkers(pm.side, pm.time_s, pm.rate_hz, dict(pm.positions), dict(pm.provenance), dict(pm.raw))


def _protocol(mapped: ProtocolMarkers, max_gap_frames: int) -> tuple[ProtocolMarkers, NDArray[np.bool_], dict[str, Any]]:
    """Protocol markers of one leg: mapped (``raw``) and gap-filled (``positions``); the filled mask."""
    pm = _copy(mapped)
    names = [m for m in pm.positions]
    stack = np.stack([pm.positions[m] for m in names], axis=1)
    groups = {g: [m for m in ms if m in pm.positions] for g, ms in RIGID_GROUPS.items()}
    filled, report, mask = fill_gaps(stack, names, pm.rate_hz, max_gap_frames=max_gap_frames,
                                     rigid_groups=groups)
    pm.raw = {m: stack[:, i, :] for i, m in enumerate(names)}  # as mapped, before filling and filtering
    pm.positions = {m: filled[:, i, :] for i, m in enumerate(names)}
    gaps = {m: [(g.start_frame, g.end_frame, g.method) for g in report.gaps.get(m, [])] for m in names}
    return pm, mask.any(axis=1), gaps


def _plates_at_frames(plates: list[ForcePlateData], time_s: Array) -> Array:
    """(frames, plates, 9) each plate's wrench box-averaged over each frame (force N, COP m,
    free moment N·m; ``resample_plate``), as the marker source publishes it per frame."""
    out = np.full((time_s.size, len(plates), 9), np.nan)
    for i, p in enumerate(plates):
        r = resample_plate(p, time_s)
        out[:, i, 0:3], out[:, i, 3:6], out[:, i, 6:9] = r.force_n, r.cop_m, r.free_moment_nm
    return out


@dataclass
class LegInputs:
    """A trial as the leg processor takes it frame by frame (what the marker source publishes):
    both legs' mapped protocol markers and every plate box-averaged to the frames."""

    time_s: Array
    rate_hz: float
    own_m: Array
    """(frames, 13, 3) m, this leg, NaN where missing."""
    other_m: Array
    """(frames, 13, 3) m, the other leg."""
    plates: Array
    """(frames, plates, 9): force N, COP m, free moment N·m (``_plates_at_frames``)."""
    plate_outlines: list[Array | None]
    plate_data: list[ForcePlateData] = field(default_factory=list)
    """The trial's plates at their own rate, each with an outline (``forceplates.with_outline``)."""
    notes: list[str] = field(default_factory=list)


def leg_inputs(trial: Trial | MappedTrial, mmap: MarkerMap, side: str, *, static: Trial | None = None) -> LegInputs:
    """The raw per-frame inputs of one leg of a trial (no gap filling, no filtering); ``trial``
    may be mapped already (``MappedTrial``, with this ``mmap`` and ``static``)."""
    mt = MappedTrial.of(trial, mmap, static)
    own = mt.leg(side)
    n = len(own.time_s)
    legs = [np.full((n, 13, 3), np.nan), np.full((n, 13, 3), np.nan)]
    other_side = "left" if side == "right" else "right"
    notes: list[str] = []
    try:  # the other foot tells which plate it stands on: its mapped markers suffice
        other = mt.leg(other_side).positions
    except LegfootError as exc:
        other = {}
        notes.append(f"{other_side} leg markers unavailable for plate assignment: {exc}")
    for leg, pos in zip(legs, (own.positions, other)):
        for i, m in enumerate(PROTOCOL_MARKERS):
            if m in pos:
                leg[:, i] = pos[m]
    plates = [_with_outline(p, notes) for p in mt.trial.plates]
    return LegInputs(own.time_s, own.rate_hz, legs[0], legs[1], _plates_at_frames(plates, own.time_s),
                     [np.asarray(p.corners_m, dtype=float) for p in plates], plates, notes)


def legs_in_trial(trial: Trial | MappedTrial, mmap: MarkerMap, *, static: Trial | None = None) -> list[str]:
    """The legs ('right', 'left', in that order) whose markers the map finds in the trial: every
    label the map needs for that side is there (``apply_marker_map`` does not refuse it) and its
    heel marker M9 is seen."""
    mt = MappedTrial.of(trial, mmap, static)
    out = []
    for s in ("right", "left"):
        if not mmap.sides.get(s):
            continue
        try:
            pos = mt.leg(s).positions
        except MarkerMapError:
            continue
        if "M9" in pos and np.isfinite(pos["M9"]).all(axis=1).any():
            out.append(s)
    return out


def select_side(trial: Trial | MappedTrial, mmap: MarkerMap, side: str, *,
                static: Trial | None = None) -> tuple[str, list[InputWarning]]:
    """The leg to process, checked against the marker geometry (``guards.check_side``: the
    medial/lateral markers against the walking direction and the vertical). ``side`` 'right' or
    'left' is refused (``WrongSideError``) when the markers are the other leg's or some medial
    and lateral labels are swapped; 'auto' takes the map's only side, or with both sides mapped
    the right one, once the geometry confirms it (the other side is checked too: a map with one
    side's labels swapped is refused either way). ``static``: the static trial, for maps that
    carry markers of it in segment clusters. ``trial`` may be mapped already (``MappedTrial``)."""
    mt = MappedTrial.of(trial, mmap, static)
    trial = mt.trial
    for t in (trial, static):  # a walking trial of 0 frames is refused by check_walking_trial before
        if t is not None:
            check_static_trial(t)
    def mapped(s: str) -> dict[str, Any]:
        return mt.leg(s).positions

    if side != "auto":
        check_side(mapped(side), side, source=trial.source)
        return side, []
    sides = [s for s in ("right", "left") if s in mmap.sides and mmap.sides[s]]
    if not sides:
        raise ProcessingError(f"marker map {mmap.name!r}: no side to process")
    for s in sides:
        check_side(mapped(s), s, source=trial.source)
    chosen = sides[0]
    why = "the map's only side" if len(sides) == 1 else "both legs are mapped; --side left for the other"
    return chosen, [InputWarning("side_auto", f"{trial.source}: --side auto: the {chosen} leg ({why}); its "
                                              f"medial/lateral markers confirm it")]


def leg_calibration(trial: Trial | MappedTrial, mmap: MarkerMap, side: str, *, mass_kg: float, height_m: float,
                    foot_length_m: float | None = None, static: Trial | None = None) -> Calibration:
    """The subject's model for one leg, as every path makes it, with the inputs checked
    (``guards``): from the static trial's mean pose (angles zero there; a static trial that moves
    or is the other leg is refused), else from the walking trial's quietest stance frame for the
    geometry with the angles zero where adjacent segments' marker frames align (no frame of the
    walk is taken as neutral; flagged ``no_static_trial``). Segment lengths against the subject's
    numbers are flagged in ``Calibration.warnings``. ``trial`` may be mapped already (``MappedTrial``)."""
    mt = MappedTrial.of(trial, mmap, static)
    trial = mt.trial
    if static is not None:
        check_static_trial(static)
        pm_static = mt.static_leg(side)
        check_static(pm_static.positions, pm_static.rate_hz, source=static.source)
        check_side(pm_static.positions, side, source=static.source)
        cal = calibrate(pm_static, mass_kg=mass_kg, height_m=height_m, foot_length_m=foot_length_m, static=True,
                        source=static.source)
    else:
        pm = mt.leg(side)
        cal = calibrate(pm, mass_kg=mass_kg, height_m=height_m, foot_length_m=foot_length_m, static=False,
                        source=trial.source)
    cal.warnings += calibration_warnings(cal, foot_length_m=foot_length_m, source=(static or trial).source)
    return cal


@dataclass
class TrialEvents:
    """The gait events of one trial for both feet, found once (``trial_events``): every leg's run
    of the trial and every output of the run (each leg's summary and report, the both-legs ones)
    use these, so they show the same strides and the same spatiotemporal table."""

    selection: EventSelection
    """The file's events or the detected ones per foot, and their comparison (``file_events``)."""
    check: EventCheck
    """The plausibility checks: the events kept, dropped or doubtful, the strides with
    ``Stride.excluded`` (``event_checks``)."""
    spatiotemporal: Spatiotemporal
    """Both feet's spatiotemporal parameters over the included strides (``core.spatiotemporal``)."""
    plate_threshold_n: float
    """The vertical force whose crossings are the plate events, N."""
    plate_rates_hz: list[float] = field(default_factory=list)
    """The rates of the plates the plate events are timed at (their own, unfiltered), Hz."""
    notes: list[str] = field(default_factory=list)
    warnings: list[InputWarning] = field(default_factory=list)

    @property
    def events(self) -> list[GaitEvent]:
        """The events kept (both feet, time-ordered)."""
        return self.check.events

    def strides(self, side: str) -> list[Stride]:
        """Every stride of ``side`` (included and excluded, ``Stride.excluded``)."""
        return list(self.check.strides.get(side, []))

    def detection_dict(self) -> dict[str, Any]:
        """summary.json ``event_detection``: how the detected events were timed."""
        return {"plate_threshold_n": self.plate_threshold_n,
                "plate_force": "vertical ground reaction force, unfiltered, at each plate's own rate "
                               "(threshold crossings interpolated between samples)",
                "plate_rates_hz": sorted(set(self.plate_rates_hz)),
                "kinematic": "foot-velocity algorithm (O'Connor et al. 2007) on the heel-toe midpoint, "
                             "7 Hz low-pass, from the gap-filled mapped markers of each foot",
                "definitions": "docs/events.md"}


def trial_events(trial: Trial | MappedTrial, mmap: MarkerMap, *, static: Trial | None = None,
                 options: ProcessOptions | None = None, sides: str | tuple[str, ...] = ("right", "left"),
                 ) -> TrialEvents:
    """The gait events of ``trial`` for both feet, the same whichever leg is processed: both
    feet's markers mapped and gap-filled alike (not filtered: the foot-velocity algorithm
    filters its own signal), both feet's plate loads at the plates' own rate, thresholded at
    ``options.event_threshold_n``; the file's events or the detected ones per foot
    (``options.events``); the plausibility checks (``core.event_checks``); the spatiotemporal
    parameters over the included strides. ``sides``: the legs the run processes (with
    ``--events file`` each must have file events: ``FileEventError`` otherwise, raised before
    the detection runs). ``trial`` may be mapped already (``MappedTrial``).

    The plates go to the feet by ``forceplates.assign_plates`` over the whole trial: the ownership
    rule of the leg processor (``forceplates.ownership_step``), but on the plates' unfiltered
    force at the event threshold, with the edge frames of a loaded run taking the nearest
    decision. The processor's own per-frame owners agree wherever it has them, but stop at its
    contact threshold on the filtered force (a few frames short at each contact's ends, where
    the events are timed): taken for the events they would move the plate events by up to
    17 ms on the shared trials and split a stance in two where a shared plate's force is unknown."""
    mt = MappedTrial.of(trial, mmap, static)
    trial = mt.trial
    options = options or ProcessOptions()
    wanted = (sides,) if isinstance(sides, str) else tuple(sides)
    event_args = _event_args(trial, mmap, options)
    select_events(trial.events, [], wanted, **event_args)  # a file event that cannot be used stops here, not late
    notes: list[str] = []
    feet: dict[str, dict[str, Array]] = {}
    heels: dict[str, Array | None] = {}
    fores: dict[str, list[Array | None]] = {}
    t = trial.markers.time_s
    for s in ("right", "left"):
        if not mmap.sides.get(s):
            continue
        try:
            pm, _, _ = mt.filled(s, options.max_gap_frames)
        except LegfootError as exc:
            notes.append(f"{s} foot markers unavailable for the gait events: {exc}")
            continue
        feet[s] = dict(pm.positions)
        heels[s] = pm.raw.get("M9")
        fores[s] = [pm.raw.get(m, pm.positions.get(m)) for m in ("M3", "M4")]
        t = pm.time_s
    plates = [_with_outline(p, []) for p in trial.plates]
    threshold = options.event_threshold_n
    loads = dict(assign_plates(plates, feet, t, threshold_n=threshold).feet) if plates and feet else {}
    detected = detect_events(t, {s: _event_markers(m) for s, m in feet.items()}, loads, threshold_n=threshold) \
        if feet else []
    selection = select_events(trial.events, detected, wanted, **event_args)
    check = check_events(selection.events, time_s=t, feet=feet, source=trial.source)
    spt = spatiotemporal(t, {s: heels.get(s) for s in ("right", "left")}, check.events, strides=check.strides,
                         exclusion_reasons=check.stride_reasons,
                         progression=_trial_progression(heels, fores, trial.source))
    return TrialEvents(selection, check, spt, threshold, [p.rate_hz for p in plates], notes + selection.notes,
                       selection.warnings + check.warnings)


def _trial_progression(heels: dict[str, Array | None], fores: dict[str, list[Array | None]],
                       source: str) -> ProgressionFrame | None:
    """The trial's progression frame for its one spatiotemporal table: both heels as mapped,
    the first tracked foot's fore-foot (metatarsal heads' midpoint: a treadmill's forward
    sense); None when the data give none (the table then says why)."""
    sides = [s for s in ("right", "left") if heels.get(s) is not None]
    if not sides:
        return None
    fore = [f for f in fores.get(sides[0], []) if f is not None]
    try:
        return progression_frame([heels[s] for s in sides], np.mean(fore, axis=0) if fore else None, source=source)
    except ProgressionError:
        return None


def process_trial(trial: Trial | MappedTrial, mmap: MarkerMap, side: str, *, mass_kg: float, height_m: float,
                  foot_length_m: float | None = None, static: Trial | None = None,
                  calibration: Calibration | None = None, options: ProcessOptions | None = None,
                  progress: Callable[[str, float], None] | None = None,
                  event_set: TrialEvents | None = None) -> ProcessResult:
    """Process one leg of a trial (see the module docstring). ``event_set``: the trial's event set
    (``trial_events``) when the caller processes several legs of it (each uses the same), else it
    is found here (the same either way). ``trial`` may be mapped already (``MappedTrial``: the
    map applied once for every step and every leg of the run)."""
    mt = MappedTrial.of(trial, mmap, static)
    trial = mt.trial
    check_walking_trial(trial)
    options = options or ProcessOptions()
    side_sign(side)
    timing: dict[str, float] = {}
    notes: list[str] = list(trial.notes)
    t0 = time.perf_counter()

    def step(name: str, fraction: float) -> None:
        timing[name] = time.perf_counter() - t0
        if progress is not None:
            progress(name, fraction)

    # before the inverse dynamics: a file event that cannot be used stops the run here, not late
    te = event_set if event_set is not None else trial_events(mt, mmap, static=static, options=options,
                                                              sides=side)
    step("events", 0.1)

    pm, filled_any, gaps = mt.filled(side, options.max_gap_frames)
    n = len(pm.time_s)
    inp = leg_inputs(mt, mmap, side, static=static)  # the other leg and the plates, as a stream has them
    notes += inp.notes
    other_markers = {m: inp.other_m[:, i] for i, m in enumerate(PROTOCOL_MARKERS)
                     if np.isfinite(inp.other_m[:, i]).any()} or None
    step("markers", 0.2)

    if calibration is not None:
        cal = calibration
        notes.append(f"subject model from a subject file (reference pose: {cal.reference})")
    else:
        cal = leg_calibration(mt, mmap, side, mass_kg=mass_kg, height_m=height_m, foot_length_m=foot_length_m,
                              static=static)
    if cal.angle_zero == ANGLE_ZERO_FRAMES:
        notes.append("no static trial: the model's geometry comes from a quiet stance frame of the walk, the joint "
                     "angles are zero where adjacent segments' marker frames align (not in a pose of the walk), and "
                     "the talus link and talocalcaneal axis are the thesis's theoretical ones")
    step("calibration", 0.3)

    plates = inp.plate_data
    if not plates:
        notes.append("no force plates: kinetics only where the foot is off the ground")
    # this leg gap-filled (whole trials only), the other leg and the plates as the stream gets them
    own_filled = np.stack([pm.positions.get(m, np.full((n, 3), np.nan)) for m in PROTOCOL_MARKERS], axis=1)
    proc = LegProcessor(cal, rate_hz=pm.rate_hz, stage="zero_phase", n_plates=len(plates),
                        plate_outlines=inp.plate_outlines,
                        options=LegOptions(options.marker_cutoff_hz, options.force_cutoff_hz,
                                           options.contact_threshold_n))
    # the frames into columns as they are solved: never every frame's objects at once
    columns = _FrameColumns(pm.time_s)
    count = 0
    for f in proc.iter_trial(pm.time_s, own_filled, inp.other_m, inp.plates):
        if f.frame != count or count >= n:
            raise ProcessingError(f"{trial.source}: the leg processor gave frame {f.frame} as frame {count} of {n}")
        columns.add(count, f)
        count += 1
    if count != n:
        raise ProcessingError(f"{trial.source}: the leg processor gave {count} frames for {n}")
    pm.positions = {m: np.ascontiguousarray(columns.markers[:, i]) for i, m in enumerate(PROTOCOL_MARKERS)
                    if m in pm.positions}
    step("inverse dynamics", 0.8)

    drivers = DriverSample(**columns.drivers)
    not_measured = not_measured_joints(mmap.side(side), cal.body_frame, drivers.angles)  # core.measured
    measured = [d for d in DOF_NAMES if d not in not_measured]
    notes += [f"{d}: not measured ({nm.reason})" for d, nm in not_measured.items()]
    kin = columns.kinetics
    load = columns.foot_load(side, pm.time_s)
    quality = columns.quality
    quality[filled_any] |= QUALITY_FILLED
    valid = columns.valid
    del columns

    notes += te.notes
    warnings = list(cal.warnings) + proc.warnings(trial.source) + te.warnings
    warnings += not_measured_warnings(not_measured, side, trial.source)
    progression = None
    try:
        # the heels as mapped (this leg's before gap filling and filtering, like the other leg's)
        raw = {**pm.positions, **pm.raw}
        fore = [raw[m] for m in ("M3", "M4") if m in raw]
        heels = [raw.get("M9", np.full((n, 3), np.nan)), (other_markers or {}).get("M9")]
        progression = progression_frame(heels, np.mean(fore, axis=0) if fore else None, source=trial.source)
        notes.append(f"progression frame: {progression.how}")
    except ProgressionError as exc:
        notes.append(f"no progression frame, the ap/ml/vertical columns are empty: {exc}")
    return ProcessResult(trial.source, side, pm.time_s, pm.rate_hz, cal, proc.model, pm, drivers, kin, load, valid,
                         quality, options, measured, list(te.events), te.strides(side), gaps, timing, notes, warnings,
                         progression, other_markers=other_markers or {}, event_selection=te.selection, trial_events=te,
                         not_measured=not_measured)


def _event_args(trial: Trial, mmap: MarkerMap, options: ProcessOptions) -> dict[str, Any]:
    """``select_events`` keywords for a trial: the mode, the label map (defaults, the marker
    map's ``events:``, the options'), the trial's frame range (s) and one frame (s)."""
    tm = trial.markers.time_s
    return dict(mode=options.events, labels=event_labels(mmap.events, options.event_labels, map_name=mmap.name),
                time_range_s=(float(tm[0]), float(tm[-1])) if tm.size else (0.0, 0.0),
                frame_s=1.0 / trial.markers.rate_hz, source=trial.source)


_DRIVER_WIDTHS: dict[str, int] = {"angles": 7, "angular_velocity": 7, "angular_acceleration": 7, "knee_point": 3,
                                  "knee_velocity": 3, "knee_acceleration": 3, "knee_x": 3, "knee_y": 3,
                                  "knee_omega": 3, "knee_alpha": 3}
_KINETICS_FIELDS: tuple[str, ...] = tuple(name for name in TrialResult.__dataclass_fields__ if name != "time_s")


class _FrameColumns:
    """The leg processor's frames of a trial kept as columns, one frame at a time (``add``): the
    filtered markers (n, 13, 3), the reported drivers (angles from the calibration's zero; NaN
    where the markers were missing), the kinetics, this foot's filtered load as the processor
    used it, the quality bits and which frames have kinetics."""

    def __init__(self, time_s: Array) -> None:
        n = len(time_s)
        self.markers = np.full((n, 13, 3), np.nan)
        self.drivers = {k: np.full((n, w), np.nan) for k, w in _DRIVER_WIDTHS.items()}
        self.kinetics = _empty_result(time_s)
        """The kinetics of every frame (NaN where a frame has none)."""
        self._foot = np.empty((n, 9))
        self._shared = np.zeros(n, dtype=bool)
        self._multi = np.zeros(n, dtype=bool)
        self._body: list[str] = [""] * n
        self._contact = np.zeros(n, dtype=bool)
        self._plate = np.zeros(n, dtype=np.intp)
        self.quality = np.zeros(n, dtype=int)
        self.valid = np.zeros(n, dtype=bool)

    def add(self, k: int, f: LegFrame) -> None:
        """Frame ``k``'s values (the same numbers ``LegFrame`` holds)."""
        self.markers[k] = f.markers_m
        if f.drivers is not None:
            for name in _DRIVER_WIDTHS:
                self.drivers[name][k] = getattr(f.drivers, name)
            self.drivers["angles"][k] = f.joint_angles
        if f.result is not None:
            for name in _KINETICS_FIELDS:
                getattr(self.kinetics, name)[k] = getattr(f.result, name)
        self._foot[k] = f.foot_load
        self._shared[k] = bool(f.quality & QUALITY_SHARED_PLATE)
        self._multi[k] = f.plates_summed >= 2
        self._body[k] = f.loaded_body
        self._contact[k] = f.contact
        self._plate[k] = f.plate_index
        self.quality[k] = f.quality
        self.valid[k] = f.result is not None

    def foot_load(self, side: str, time_s: Array) -> FootLoad:
        """This foot's filtered load at every frame, as the leg processor used it."""
        fl = self._foot
        return FootLoad(side, time_s, fl[:, 0:3].copy(), fl[:, 3:6].copy(), fl[:, 6:9].copy(), self._body,
                        self._contact, self._plate, {"shared": self._shared, "multi_plate": self._multi})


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
    """``forceplates.with_outline``, its note kept in ``notes``."""
    out, note = with_outline(plate)
    if note:
        notes.append(note)
    return out


def _empty_result(time_s: Array) -> TrialResult:
    n = len(time_s)
    nan = lambda *s: np.full((n, *s), np.nan)  # noqa: E731
    return TrialResult(time_s, nan(63), nan(63), nan(63), nan(7), nan(7), nan(7), nan(4, 3), nan(4, 3), nan(3),
                       nan(3), nan(), np.full(n, -1, dtype=int))


__all__ = ["ProcessOptions", "ProcessResult", "ProcessingError", "process_trial", "DOF_NAMES",
           "QUALITY_MISSING_MARKERS", "QUALITY_FILLED", "QUALITY_SHARED_PLATE", "QUALITY_UNMEASURED_CONTACT",
           "QUALITY_COP_OUTSIDE_FOOT", "QUALITY_RIGID_FAULT", "QUALITY_LOAD_UNKNOWN", "leg_calibration", "leg_inputs", "LegInputs", "select_side",
           "MappedTrial"]


MIN_STANCE_KINETICS = 0.9
"""Least fraction of a stride's stance with kinetics for its kinetic values (peaks, work,
normative curves) to be reported."""


def stride_kinetics(result: ProcessResult, stride: Stride) -> tuple[float, bool]:
    """(fraction of the stride's stance frames with kinetics, whether the stride's kinetics
    count: at least ``MIN_STANCE_KINETICS`` of the stance and a measured contact in it)."""
    t = result.time_s
    stance = (t >= stride.start_s) & (t <= stride.toe_off_s)
    coverage = float(result.valid[stance].mean()) if stance.any() else 0.0
    return coverage, coverage >= MIN_STANCE_KINETICS and bool(result.load.contact[stance].any())


def stride_curves(result: ProcessResult, points: int = 101) -> dict[str, list[Array]]:
    """Each included stride's curves on 0..100 % of its cycle (``events.normalize_to_cycle``), by
    ``core.normative`` key: ``angles.<dof>`` (deg) of every included stride (``Stride.excluded``
    ones are left out), ``moments.<dof>`` (N·m/kg) and ``powers.<dof>`` (W/kg) of those whose
    kinetics count (``stride_kinetics``); only the DOFs the marker set measures."""
    from legfoot_ros.core.events import normalize_to_cycle

    mass = result.calibration.anthropometry.subject.mass_kg
    valid = result.valid[:, None]
    series = {"angles": np.degrees(result.drivers.angles),
              "moments": np.where(valid, result.kinetics.joint_moments, np.nan) / mass,
              "powers": np.where(valid, result.joint_power_w, np.nan) / mass}
    out: dict[str, list[Array]] = {}
    for stride in result.included_strides:
        kinetic = stride_kinetics(result, stride)[1]
        for kind, values in series.items():
            if kind != "angles" and not kinetic:
                continue
            cyc = normalize_to_cycle(result.time_s, values, stride, points)
            for j, d in enumerate(DOF_NAMES):
                if d in result.measured_dofs:
                    out.setdefault(f"{kind}.{d}", []).append(cyc[:, j])
    return out
