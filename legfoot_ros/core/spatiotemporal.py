"""Spatiotemporal gait parameters of each foot, from the heel markers and the gait events.

Definitions, with their sources: ``docs/spatiotemporal.md``. Units are SI (m, s, m/s), phases
in % of the stride time, cadence in steps/min. Frame: the lab frame, Z up.

* **Progression direction** ``p``: from the data, not a lab axis: the ``ap`` axis of
  ``core.progression`` (the heels' horizontal displacement from their first to their last
  tracked sample, summed over the tracked heels), the one every output uses; below
  :data:`MIN_PROGRESSION_M` of travel (a treadmill) there is none (:func:`progression_direction`). ``l = z × p`` points to the subject's left.
* **Heel position at an event**: the heel marker (M9, posterior calcaneus) linearly
  interpolated at the event time between the two frames around it (:func:`heel_at`); NaN when
  either frame is NaN or the time is outside the data. Each foot's heel is taken at its *own*
  initial contacts (its footprints), as instrumented walkways and the gait-lab definitions do.
* Per foot X (the other foot C), over X's strides (``events.strides``: IC, TO, next IC):
  ``stride_time_s`` = IC_X(k+1) − IC_X(k); ``stride_length_m`` = (h_X(IC_X(k+1)) −
  h_X(IC_X(k)))·p; ``walking_speed_m_s`` = stride length / stride time;
  ``cadence_steps_per_min`` = 2·60 / stride time (two steps per stride); ``stance_pct`` =
  100·(TO_X − IC_X(k)) / stride time, ``swing_pct`` = 100 − stance; ``double_support_pct`` =
  100·[(TO_C − IC_X(k)) + (TO_X − IC_C)] / stride time, with the one TO of C and the one IC of
  C inside X's stance (initial + terminal double support).
* Steps of X: every IC of X that begins or ends one of X's strides, paired with the one IC of
  C since X's previous IC: ``step_length_m`` = (h_X(IC_X) − h_C(IC_C))·p; ``step_width_m`` =
  ±(h_C(IC_C) − h_X(IC_X))·l, the sign making it positive when the feet are apart (X right of
  C for a right step), negative for a cross-over step.

Each parameter is summarised as mean and sample SD (ddof = 1; None below 2 values) over the
strides (or steps) that give it. A value that cannot be computed (a NaN heel at an event, an
event of the other foot missing, the other foot not tracked, no progression) is left out with
the reason; a parameter with no value is None with the reason. Never a made-up number. A
stride the event checks exclude (``Stride.excluded``, ``event_checks``) is in no mean and no
step; it is listed, with why, under each stride parameter's ``excluded``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Final, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from .errors import LegfootError
from .events import IC, TO, GaitEvent, Stride
from .events import strides as event_strides
from .progression import MIN_TRAVEL_M, ProgressionError, ProgressionFrame, progression_frame

Array = NDArray[np.float64]

SIDES: Final[tuple[str, str]] = ("right", "left")
HEEL: Final[str] = "M9"
"""The protocol's heel marker (posterior aspect of the calcaneus), whose positions at the initial
contacts are the footprints."""
MIN_PROGRESSION_M: Final[float] = MIN_TRAVEL_M
"""Least horizontal heel travel over the trial (m, mean over the tracked heels) for lengths
over the ground; below it (treadmill, standing) the spatial parameters are None."""

PARAMETERS: Final[tuple[str, ...]] = (
    "walking_speed_m_s", "cadence_steps_per_min", "stride_time_s", "stride_length_m", "step_length_m",
    "step_width_m", "stance_pct", "swing_pct", "double_support_pct")
"""The summarised parameters, in report order (SI units and % of the stride in the names)."""
STEP_PARAMETERS: Final[tuple[str, ...]] = ("step_length_m", "step_width_m")
"""Parameters summarised over the steps; the others are over the strides."""


class SpatiotemporalInputError(LegfootError, ValueError):
    """The inputs of the spatiotemporal computation are malformed (names the argument)."""


class NoProgressionError(LegfootError, ValueError):
    """The heels give no walking direction (not tracked, or they do not travel)."""


@dataclass(frozen=True)
class Stat:
    """Mean and sample SD (ddof = 1) of one parameter over ``n`` strides or steps. ``mean`` is
    None when no value could be computed (``reason`` says why), ``sd`` when fewer than two;
    ``excluded`` lists the strides/steps left out and why."""

    mean: float | None
    sd: float | None
    n: int
    reason: str | None = None
    excluded: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"mean": self.mean, "sd": self.sd, "n": self.n}
        if self.reason is not None:
            out["reason"] = self.reason
        if self.excluded:
            out["excluded"] = list(self.excluded)
        return out


@dataclass(frozen=True)
class StrideParameters:
    """One stride of one foot: event times (s) and its parameters (NaN where not computable,
    ``notes`` say why)."""

    start_s: float
    toe_off_s: float
    end_s: float
    stride_time_s: float
    stride_length_m: float
    walking_speed_m_s: float
    cadence_steps_per_min: float
    stance_pct: float
    swing_pct: float
    double_support_pct: float
    initial_double_support_s: float
    terminal_double_support_s: float
    notes: dict[str, str] = field(default_factory=dict)
    """parameter -> why it is NaN."""


@dataclass(frozen=True)
class StepParameters:
    """One step: this foot's IC (s), the other foot's IC before it (s, NaN if missing), and
    the step time (s), length and width (m) (NaN where not computable, ``notes`` say why)."""

    ic_s: float
    contralateral_ic_s: float
    step_time_s: float
    step_length_m: float
    step_width_m: float
    notes: dict[str, str] = field(default_factory=dict)


@dataclass
class SideParameters:
    """The strides and steps of one foot and their summary (:meth:`stats`)."""

    side: str
    strides: list[StrideParameters]
    steps: list[StepParameters]
    reason: str | None = None
    """Why the foot has no strides (then every parameter is None with this reason)."""
    excluded: list[tuple[Stride, str]] = field(default_factory=list)
    """The strides left out of the means (``Stride.excluded``) and why, with the numbers."""

    def stats(self) -> dict[str, Stat]:
        """Mean ± SD of each of :data:`PARAMETERS`."""
        out: dict[str, Stat] = {}
        for name in PARAMETERS:
            if name in STEP_PARAMETERS:
                rows = [(f"step at {s.ic_s:.3f} s", getattr(s, name), s.notes.get(name)) for s in self.steps]
            else:
                rows = [(f"stride {s.start_s:.3f}-{s.end_s:.3f} s", getattr(s, name), s.notes.get(name))
                        for s in self.strides]
            stat = _stat(rows, self.reason)
            if name not in STEP_PARAMETERS and self.excluded:
                stat = replace(stat, excluded=stat.excluded + tuple(
                    f"stride {s.start_s:.3f}-{s.end_s:.3f} s: excluded ({s.excluded}: {why})"
                    for s, why in self.excluded))
            out[name] = stat
        return out

    def to_dict(self) -> dict[str, Any]:
        """{n_strides, n_steps, <parameter>: Stat.to_dict(), per_stride, per_step}; JSON-ready."""
        out: dict[str, Any] = {"n_strides": len(self.strides), "n_steps": len(self.steps)}
        if self.excluded:
            out["n_excluded_strides"] = len(self.excluded)
            out["excluded_strides"] = [{"start_s": s.start_s, "toe_off_s": s.toe_off_s, "end_s": s.end_s,
                                        "excluded": s.excluded, "reason": why} for s, why in self.excluded]
        if self.reason is not None:
            out["reason"] = self.reason
        out.update({k: v.to_dict() for k, v in self.stats().items()})
        out["per_stride"] = [{k: _num(v) for k, v in vars(s).items() if k != "notes"} for s in self.strides]
        out["per_step"] = [{k: _num(v) for k, v in vars(s).items() if k != "notes"} for s in self.steps]
        return out


@dataclass
class Spatiotemporal:
    """Both feet's parameters, with the progression direction they were measured along."""

    sides: dict[str, SideParameters]
    progression: Array | None
    """(3,) unit horizontal walking direction in the lab frame, None when there is none."""
    heel_travel_m: float
    """Mean horizontal heel displacement over the trial, m (NaN without a tracked heel)."""
    progression_reason: str | None = None

    def to_dict(self) -> dict[str, Any]:
        prog = {"direction": None if self.progression is None else [float(x) for x in self.progression],
                "heel_travel_m": _num(self.heel_travel_m),
                "from": f"the heels' ({HEEL}) horizontal displacement over the trial"}
        if self.progression_reason is not None:
            prog["reason"] = self.progression_reason
        return {"progression": prog, **{s: p.to_dict() for s, p in self.sides.items()}}


# --------------------------------------------------------------------------- helpers


def _num(v: float) -> float | None:
    return float(v) if isinstance(v, (int, float, np.floating)) and math.isfinite(v) else None


def _stat(rows: list[tuple[str, float, str | None]], side_reason: str | None) -> Stat:
    values = [v for _, v, _ in rows if math.isfinite(v)]
    excluded = tuple(f"{what}: {why or 'not computable'}" for what, v, why in rows if not math.isfinite(v))
    if not values:
        if side_reason is not None:
            reason = side_reason
        elif not rows:
            reason = "no steps"
        else:  # the distinct reasons, in order
            reason = "; ".join(dict.fromkeys(why or "not computable" for _, _, why in rows))
        return Stat(None, None, 0, reason, excluded if rows and side_reason is None else ())
    a = np.asarray(values)
    sd = float(np.std(a, ddof=1)) if a.size >= 2 else None
    return Stat(float(np.mean(a)), sd, int(a.size), None, excluded)


def _check_inputs(time_s: Array, heels: Mapping[str, Array | None], events: Sequence[GaitEvent]) -> Array:
    t = np.asarray(time_s, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        raise SpatiotemporalInputError(
            f"time_s: expected >= 2 finite, strictly increasing times (s), got shape {t.shape}")
    for side, h in heels.items():
        if side not in SIDES:
            raise SpatiotemporalInputError(f"heels: expected keys among {SIDES}, got {side!r}")
        if h is not None and np.shape(h) != (t.size, 3):
            raise SpatiotemporalInputError(
                f"heels[{side!r}]: expected ({t.size}, 3) positions (m) at time_s, got shape {np.shape(h)}")
    for k, e in enumerate(events):
        if not isinstance(e, GaitEvent) or e.side not in SIDES or e.kind not in (IC, TO) \
                or not math.isfinite(e.time_s):
            raise SpatiotemporalInputError(
                f"events[{k}]: expected a GaitEvent of side {SIDES} and kind IC/TO at a finite time, got {e!r}")
    return t


def heel_at(time_s: Array, heel: Array, t: float) -> Array:
    """(3,) the heel (m) at time ``t`` (s), linear between the frames around it; the frame itself
    when ``t`` falls on one. NaN if either frame is NaN or ``t`` is outside ``time_s``."""
    ts = np.asarray(time_s, dtype=float)
    if not ts[0] <= t <= ts[-1]:
        return np.full(3, np.nan)
    j = int(np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 2))
    w = (t - ts[j]) / (ts[j + 1] - ts[j])
    a, b = np.asarray(heel[j], dtype=float), np.asarray(heel[j + 1], dtype=float)
    if w == 0.0:
        return a.copy()
    if w == 1.0:
        return b.copy()
    return (1.0 - w) * a + w * b if np.all(np.isfinite(a)) and np.all(np.isfinite(b)) else np.full(3, np.nan)


def progression_direction(heels: Mapping[str, Array | None]) -> tuple[Array, float]:
    """(unit (3,) horizontal walking direction, mean heel travel m) of ``core.progression``
    (the rule every output uses) over the tracked heels. Raises NoProgressionError when it
    gives none, or when the heels travel less than :data:`MIN_PROGRESSION_M` on average: on
    a treadmill the footprints do not move over the ground, so there are no lengths."""
    tracked = [heels.get(s) for s in SIDES if heels.get(s) is not None]
    if not tracked:
        raise NoProgressionError(f"no progression direction: no heel marker ({HEEL}) tracked")
    try:
        frame = progression_frame(tracked)
    except ProgressionError as exc:
        raise NoProgressionError(f"no progression direction: {exc}") from None
    return _direction_of(frame)


def _direction_of(frame: ProgressionFrame) -> tuple[Array, float]:
    if frame.travel_m < MIN_PROGRESSION_M:
        raise NoProgressionError(
            f"no progression direction: the heels moved {frame.travel_m:.2f} m horizontally over the trial, expected "
            f">= {MIN_PROGRESSION_M:g} m of walking (treadmill or standing trial?)")
    return frame.rotation[0].copy(), frame.travel_m


def _heel_note(time_s: Array, side: str, what: str, t: float) -> str:
    if not time_s[0] <= t <= time_s[-1]:
        return f"the {side} {what} at {t:.3f} s is outside the data ({time_s[0]:.3f}-{time_s[-1]:.3f} s)"
    return f"{side} heel ({HEEL}) not tracked at its {what} at {t:.3f} s (NaN in a frame around it)"


# --------------------------------------------------------------------------- per foot


def _side(t: Array, side: str, heels: Mapping[str, Array | None], events: Sequence[GaitEvent],
          prog: Array | None, prog_reason: str | None, all_strides: Sequence[Stride],
          reasons: Mapping[tuple[str, float], str]) -> SideParameters:
    other = "left" if side == "right" else "right"
    own_strides = [s for s in all_strides if not s.excluded]
    excluded = [(s, reasons.get((side, s.start_s), "")) for s in all_strides if s.excluded]
    if not own_strides:
        n_ic = sum(1 for e in events if e.side == side and e.kind == IC)
        codes = ", ".join(dict.fromkeys(s.excluded for s, _ in excluded))
        no_strides = (f"all {len(excluded)} {side} strides are excluded from the means ({codes})"
                      if excluded else f"no {side} strides (an IC, a TO and the next IC of the {side} foot; "
                                       f"{n_ic} {side} IC in the events)")
        return SideParameters(side, [], [], no_strides, excluded)
    heel = heels.get(side)
    oheel = heels.get(other)
    o_ic = sorted(e.time_s for e in events if e.side == other and e.kind == IC)
    o_to = sorted(e.time_s for e in events if e.side == other and e.kind == TO)
    own_ic = sorted(e.time_s for e in events if e.side == side and e.kind == IC)
    no_heel = f"the {side} heel marker ({HEEL}) is not tracked" if heel is None else None
    no_oheel = f"the {other} heel marker ({HEEL}) is not tracked" if oheel is None else None
    no_oevents = f"the {other} foot has no gait events" if not (o_ic or o_to) else None

    def pos(h: Array | None, s: str, what: str, at: float) -> tuple[Array, str | None]:
        if h is None:
            return np.full(3, np.nan), f"the {s} heel marker ({HEEL}) is not tracked"
        p = heel_at(t, h, at)
        return p, None if np.all(np.isfinite(p)) else _heel_note(t, s, what, at)

    out_strides: list[StrideParameters] = []
    for s in own_strides:
        notes: dict[str, str] = {}
        dur = s.duration_s
        length = math.nan
        if prog is None:
            notes["stride_length_m"] = prog_reason or "no progression direction"
        else:
            a, why_a = pos(heel, side, "IC", s.start_s)
            b, why_b = pos(heel, side, "IC", s.end_s)
            why_ab = why_a or why_b
            if why_ab:
                notes["stride_length_m"] = why_ab
            else:
                length = float((b - a) @ prog)
        if "stride_length_m" in notes:
            notes["walking_speed_m_s"] = notes["stride_length_m"]
        ids = tds = ds = math.nan
        if no_oevents:
            notes["double_support_pct"] = no_oevents
        else:
            tos = [x for x in o_to if s.start_s < x < s.toe_off_s]
            if len(tos) != 1:
                notes["double_support_pct"] = (f"expected one {other} TO between the {side} IC at {s.start_s:.3f} s "
                                               f"and the {side} TO at {s.toe_off_s:.3f} s, got {len(tos)}")
            else:
                ics = [x for x in o_ic if tos[0] < x < s.toe_off_s]
                if len(ics) != 1:
                    notes["double_support_pct"] = (f"expected one {other} IC between the {other} TO at {tos[0]:.3f} s "
                                                   f"and the {side} TO at {s.toe_off_s:.3f} s, got {len(ics)}")
                else:
                    ids, tds = tos[0] - s.start_s, s.toe_off_s - ics[0]
                    ds = 100.0 * (ids + tds) / dur
        stance = 100.0 * s.stance_fraction
        out_strides.append(StrideParameters(
            s.start_s, s.toe_off_s, s.end_s, dur, length, length / dur, 120.0 / dur, stance, 100.0 - stance,
            ds, ids, tds, notes))

    out_steps: list[StepParameters] = []
    step_ics = sorted({x for s in own_strides for x in (s.start_s, s.end_s)})
    for ic in step_ics:
        notes = {}
        k = own_ic.index(ic)
        if k > 0:
            lo = own_ic[k - 1]
        else:  # the first IC of the foot: look back at most one of its strides
            lo = ic - next(s.duration_s for s in own_strides if s.start_s == ic)
        cics = [x for x in o_ic if lo < x < ic]
        cic = math.nan
        length = width = math.nan
        why = no_oheel or no_oevents or no_heel or (None if prog is not None else (prog_reason or "no progression"))
        if why is None and len(cics) != 1:
            since = f"since the {side} IC at {lo:.3f} s" if k > 0 else f"in the stride time ({ic - lo:.3f} s) before it"
            why = f"expected one {other} IC before the {side} IC at {ic:.3f} s ({since}), got {len(cics)}"
        if len(cics) == 1:
            cic = cics[0]
        if why is None:
            hx, wx = pos(heel, side, "IC", ic)
            hc, wc = pos(oheel, other, "IC", cic)
            why = wx or wc
            if why is None and prog is not None:  # why is None only with a progression direction
                d = hx - hc
                left = np.array([-prog[1], prog[0], 0.0])  # z × p: the subject's left
                length = float(d @ prog)
                width = float(-d @ left) if side == "right" else float(d @ left)
        if why is not None:
            notes["step_length_m"] = notes["step_width_m"] = why
        out_steps.append(StepParameters(ic, cic, ic - cic, length, width, notes))
    return SideParameters(side, out_strides, out_steps, None, excluded)


def spatiotemporal(time_s: Array, heels: Mapping[str, Array | None], events: Sequence[GaitEvent], *,
                   progression: ProgressionFrame | None = None,
                   strides: Mapping[str, Sequence[Stride]] | None = None,
                   exclusion_reasons: Mapping[tuple[str, float], str] | None = None) -> Spatiotemporal:
    """The parameters of both feet (module docstring).

    ``time_s`` (frames,) s, strictly increasing; ``heels`` side -> (frames, 3) heel marker M9
    positions (m, lab, Z up, NaN where not tracked), or None / absent for a foot not tracked;
    ``events`` the gait events of both feet (``events.GaitEvent``). Malformed inputs raise
    SpatiotemporalInputError; missing data gives None values with reasons. ``progression``:
    the trial's progression frame when the caller has it, else it is found from ``heels``.
    ``strides``: side -> every stride of the foot with ``Stride.excluded`` set (``event_checks``;
    default ``events.strides`` of ``events``, all included): the excluded ones are left out of
    the means and listed, with ``exclusion_reasons`` ((side, start_s) -> why)."""
    t = _check_inputs(time_s, heels, events)
    try:
        prog, travel = progression_direction(heels) if progression is None else _direction_of(progression)
        reason = None
    except NoProgressionError as exc:
        prog, reason = None, str(exc)
        travel = progression.travel_m if progression is not None else math.nan
    found = {s: list(strides[s]) if strides is not None and s in strides else event_strides(list(events), s)
             for s in SIDES}
    sides = {s: _side(t, s, heels, events, prog, reason, found[s], exclusion_reasons or {}) for s in SIDES}
    return Spatiotemporal(sides, prog, travel, reason)
