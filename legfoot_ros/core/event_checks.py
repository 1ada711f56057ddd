"""Plausibility of gait events before they make strides: one rule for every source (the trial
file's own events, the plates', the foot-velocity algorithm's) and every path
(``pipeline.trial_events`` is its one caller in the package).

Per foot, in this order (the thresholds are the module constants, each with its reason):

1. **Foot state** (kinematic events only: a plate or a lab measures the contact, the foot-
   velocity algorithm only infers it from an extreme of the vertical velocity). Within
   :data:`STATE_WINDOW_S` of the event some sole marker (:data:`STATE_MARKERS`: heel, metatarsal
   heads, toe) must be *planted*: within ``contact.PLANTED_HEIGHT_M`` of its floor (its lowest
   height in the trial) and moving horizontally at most ``contact.ON_PLATE_SPEED_M_S`` relative
   to the floor (``contact.planted``, the rule the plate assignment uses; the floor's velocity is
   0 overground and the belt's on a treadmill: the sole markers' median velocity while low). An
   event without it is dropped, ``event_off_ground`` (the message gives the heel's height above
   its floor and its speed); one whose foot has no sole marker tracked in the window is kept as
   doubtful, ``event_unchecked``.
2. **Sequence**: a foot's events alternate IC, TO, IC, ... Two of one kind less than
   :data:`MIN_SAME_KIND_FRACTION` of the trial's stride time apart (:data:`MIN_SAME_KIND_S` while
   there is none) cannot both be real: the less reliable one (:data:`SOURCE_RANK`: kinematic
   below plate and file) is dropped, ``event_out_of_sequence``; two equally reliable ones are
   both kept as doubtful. Two of one kind about a stride apart mean an event between them was
   not found: neither is wrong, and no stride is made across the gap (check 4).
3. **Spacing**, against the trial's own stride time T (the median over both feet of the IC-IC
   intervals with one TO between and the TO-TO intervals with one IC between): a stance
   (IC -> TO) shorter than ``STANCE_BOUNDS[0]``·T or a swing (TO -> IC) shorter than
   ``SWING_BOUNDS[0]``·T holds a false event: the less reliable of the two is dropped,
   ``event_too_close`` (equally reliable: both doubtful). A phase that is too *long* is a missing
   event, not a false one: check 4 excludes the stride.
4. **Strides** (``events.strides`` over the kept events) are excluded from the means and
   curves, ``Stride.excluded`` naming the warning code: an event of it is doubtful
   (``stride_event_doubtful``); it holds a second TO of its foot, i.e. an IC between was not
   found (``stride_spans_gap``); its time is outside ``STRIDE_BOUNDS``·T
   (``stride_time_implausible``); its stance is outside ``STANCE_BOUNDS`` of its own time
   (``stance_implausible``).

Every dropped event and every excluded stride is in a warning that names it and says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Final, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from .contact import ON_PLATE_SPEED_M_S, PLANTED_HEIGHT_M, planted
from .events import IC, TO, GaitEvent, InvalidEventInputError, Stride, strides
from .guards import InputWarning

Array = NDArray[np.float64]

STATE_WINDOW_S: Final[float] = 0.05
"""Half-width of the window around a kinematic event in which its foot must be planted, s: the
foot-velocity algorithm's error against plates is 16 +- 15 ms (IC) and 9 +- 15 ms (TO)
(O'Connor et al. 2007), -2.9..+4.2 frames at 150 Hz on the shared trials; mean + 2 SD < 50 ms.
The foot is planted just after a real IC and just before a real TO; in mid-swing (the false
troughs) no sole marker is low and slow for hundreds of ms."""

STATE_MARKERS: Final[tuple[str, ...]] = ("M9", "M3", "M4", "M1", "M2")
"""Sole markers whose height and speed tell that the foot touches the floor: the heel (IC of a
heel strike), the metatarsal heads and the toe (a fore-foot strike, the last contact at TO)."""

MIN_SAME_KIND_FRACTION: Final[float] = 0.5
"""Two ICs (TOs) of one foot less than half the trial's stride time apart cannot both be real:
the foot needs a stance and a swing in between, each at least a tenth of a stride."""

MIN_SAME_KIND_S: Final[float] = 0.3
"""The same, s, while the trial gives no stride time: half the shortest walking stride (0.6 s,
cadence 200 steps/min)."""

STANCE_BOUNDS: Final[tuple[float, float]] = (0.40, 0.90)
"""Stance as a fraction of the stride time. Walking has double support, so stance is above half
the stride: 0.58-0.62 in healthy adults, up to 0.75-0.85 on the unaffected side of hemiparetic
or very slow gait (Perry & Burnfield 2010; the rehazenter very slow walk: 0.65-0.67). The bounds
leave a tenth of a stride beyond what walking shows."""

SWING_BOUNDS: Final[tuple[float, float]] = (1.0 - STANCE_BOUNDS[1], 1.0 - STANCE_BOUNDS[0])
"""Swing as a fraction of the stride time: the complement of ``STANCE_BOUNDS`` (0.10-0.60)."""

STRIDE_BOUNDS: Final[tuple[float, float]] = (0.70, 1.0 / 0.70)
"""A stride's time against the trial's own stride time T. Stride-to-stride variability is 2-3 %
(coefficient of variation) in healthy walking and 5-10 % in pathological gait; the first and
last strides of a walk differ by up to 10-20 %. A stride 30 % shorter or 43 % longer than T
(symmetric in ratio) is a missed or a false event, not variability."""

SOURCE_RANK: Final[dict[str, int]] = {"file": 2, "plate": 2, "kinematic": 1}
"""How much an event's source is trusted when two events conflict: the file's (a lab's choice)
and the plates' (a measured contact) above the foot-velocity algorithm's (an inferred one). A
foot's events come from the file or from the detection, never both (``file_events``)."""

DROP_CODES: Final[tuple[str, ...]] = ("event_off_ground", "event_out_of_sequence", "event_too_close")
"""Warning codes of a dropped event."""

DOUBT_CODES: Final[tuple[str, ...]] = ("event_unchecked", "event_out_of_sequence", "event_too_close")
"""Warning codes of a doubtful event (kept, its strides excluded)."""

STRIDE_CODES: Final[tuple[str, ...]] = ("stride_event_doubtful", "stride_spans_gap", "stride_time_implausible",
                                         "stance_implausible")
"""``Stride.excluded`` codes (the warning code of an excluded stride)."""


@dataclass(frozen=True)
class EventFinding:
    """An event that failed a check (``dropped``) or could not be made sure of (doubtful: kept,
    the strides it makes excluded): ``code`` the warning code, ``reason`` why, with the numbers."""

    event: GaitEvent
    code: str
    reason: str
    dropped: bool

    def describe(self) -> str:
        e = self.event
        label = f" {e.label!r}" if e.label else ""
        return f"{e.side} {e.kind}{label} ({e.source}) at {e.time_s:.3f} s: {self.reason}"

    def to_dict(self) -> dict[str, Any]:
        e = self.event
        return {"side": e.side, "kind": e.kind, "time_s": e.time_s, "source": e.source, "label": e.label or None,
                "code": self.code, "reason": self.reason, "dropped": self.dropped}


@dataclass
class EventCheck:
    """What :func:`check_events` found: the ``events`` kept (time-ordered, both feet), the
    ``findings`` (dropped and doubtful events), every foot's ``strides`` over the kept events
    with ``Stride.excluded`` set, the trial's ``stride_time_s`` T (None when the events give
    none) and one warning per code listing what it concerns."""

    events: list[GaitEvent]
    findings: list[EventFinding]
    strides: dict[str, list[Stride]]
    stride_time_s: float | None
    stride_reasons: dict[tuple[str, float], str] = field(default_factory=dict)
    """(side, start_s) of an excluded stride -> why, with the numbers."""
    warnings: list[InputWarning] = field(default_factory=list)

    @property
    def dropped(self) -> list[EventFinding]:
        return [f for f in self.findings if f.dropped]

    @property
    def doubtful(self) -> list[EventFinding]:
        return [f for f in self.findings if not f.dropped]

    def included(self, side: str) -> list[Stride]:
        """The strides of ``side`` that count in the means and curves."""
        return [s for s in self.strides.get(side, []) if not s.excluded]

    def excluded(self, side: str) -> list[Stride]:
        return [s for s in self.strides.get(side, []) if s.excluded]

    def reason(self, stride: Stride) -> str:
        """Why ``stride`` is excluded ('' when it is not)."""
        return self.stride_reasons.get((stride.side, stride.start_s), "") if stride.excluded else ""

    def to_dict(self) -> dict[str, Any]:
        """summary.json ``event_check``."""
        return {
            "stride_time_s": self.stride_time_s,
            "bounds": {"stance_fraction": list(STANCE_BOUNDS), "swing_fraction": list(SWING_BOUNDS),
                       "stride_time_over_trial": list(STRIDE_BOUNDS), "same_kind_min_fraction": MIN_SAME_KIND_FRACTION,
                       "state_window_s": STATE_WINDOW_S, "planted_height_m": PLANTED_HEIGHT_M,
                       "planted_speed_m_s": ON_PLATE_SPEED_M_S},
            "dropped": [f.to_dict() for f in self.dropped],
            "doubtful": [f.to_dict() for f in self.doubtful],
            "excluded_strides": [{"side": s.side, "start_s": s.start_s, "toe_off_s": s.toe_off_s, "end_s": s.end_s,
                                  "excluded": s.excluded, "reason": self.reason(s)}
                                 for side in sorted(self.strides) for s in self.strides[side] if s.excluded],
            "definitions": "docs/events.md",
        }


# --------------------------------------------------------------------------- foot state


@dataclass
class FootState:
    """One foot's contact with the floor over a trial (``foot_state``)."""

    time_s: Array
    labels: list[str]
    planted: NDArray[np.bool_]
    """(frames,) some sole marker low and slow."""
    tracked: NDArray[np.bool_]
    """(frames,) some sole marker with a finite height and speed."""
    height_m: Array
    """(frames, markers) each sole marker above its floor, m (NaN where not tracked)."""
    speed_m_s: Array
    """(frames, markers) horizontal speed relative to the floor, m/s."""

    def at(self, k: int) -> str:
        """The heel's and the lowest sole marker's height above the floor and speed at frame k."""
        ok = np.isfinite(self.height_m[k]) & np.isfinite(self.speed_m_s[k])
        parts = []
        if "M9" in self.labels and ok[self.labels.index("M9")]:
            i = self.labels.index("M9")
            parts.append(f"the heel (M9) is {self.height_m[k, i]:.2f} m above its floor, moving "
                         f"{self.speed_m_s[k, i]:.1f} m/s")
        if ok.any():
            i = int(np.nanargmin(np.where(ok, self.height_m[k], np.nan)))
            parts.append(f"the lowest sole marker ({self.labels[i]}) is {self.height_m[k, i]:.3f} m up, moving "
                         f"{self.speed_m_s[k, i]:.1f} m/s")
        return "; ".join(parts) or "no sole marker tracked"


def foot_state(time_s: Array, markers: Mapping[str, Array]) -> FootState | None:
    """The 'planted' rule (``contact.planted``, ``ON_PLATE_SPEED_M_S``) over a whole trial for
    one foot: ``markers`` {label: (frames, 3) m, lab frame, Z up, NaN allowed} at ``time_s`` (s);
    the floor under each sole marker its lowest height in the trial; horizontal speeds by central
    differences. None without any of :data:`STATE_MARKERS`."""
    labels = [m for m in STATE_MARKERS if m in markers]
    if not labels:
        return None
    t = np.asarray(time_s, dtype=float)
    x = np.stack([np.asarray(markers[m], dtype=float) for m in labels], axis=1)  # (frames, k, 3)
    if x.shape[0] != t.size or x.shape[2] != 3 or t.size < 2:
        raise InvalidEventInputError(f"foot markers: expected ({t.size}, 3) trajectories at >= 2 times, got "
                                     f"{x.shape[0]} x {x.shape[2]}")
    z = x[:, :, 2]
    finite = np.isfinite(z)
    floor = np.array([np.min(z[finite[:, i], i]) if finite[:, i].any() else np.nan for i in range(len(labels))])
    v = np.gradient(x[:, :, :2], t, axis=0)
    # the floor's own horizontal velocity: 0 overground, the belt's on a treadmill (the sole
    # markers' median velocity while they are low, i.e. in stance)
    low = finite & (z - floor <= PLANTED_HEIGHT_M) & np.all(np.isfinite(v), axis=2)
    floor_v = np.median(v[low], axis=0) if low.any() else np.zeros(2)
    speed = np.hypot(v[..., 0] - floor_v[0], v[..., 1] - floor_v[1])
    ok = finite & np.isfinite(speed)
    return FootState(t, labels, planted(z, speed, floor, ON_PLATE_SPEED_M_S, PLANTED_HEIGHT_M), ok.any(axis=1),
                      np.where(ok, z - floor, np.nan), np.where(ok, speed, np.nan))


def _state_finding(ev: GaitEvent, st: FootState | None) -> EventFinding | None:
    """The foot-state check of one kinematic event (module docstring, 1)."""
    if st is None:
        return EventFinding(ev, "event_unchecked", f"no sole marker ({', '.join(STATE_MARKERS)}) of the {ev.side} "
                                                   "foot is tracked: its contact with the floor cannot be checked",
                            False)
    lo, hi = np.searchsorted(st.time_s, (ev.time_s - STATE_WINDOW_S, ev.time_s + STATE_WINDOW_S + 1e-12))
    window = slice(int(lo), int(hi))
    if not st.tracked[window].any():
        return EventFinding(ev, "event_unchecked", f"no sole marker of the {ev.side} foot is tracked within "
                                                   f"{STATE_WINDOW_S * 1e3:.0f} ms: its contact with the floor "
                                                   "cannot be checked", False)
    if st.planted[window].any():
        return None
    k = int(np.clip(np.searchsorted(st.time_s, ev.time_s), 0, st.time_s.size - 1))
    if k > 0 and abs(st.time_s[k - 1] - ev.time_s) < abs(st.time_s[k] - ev.time_s):
        k -= 1
    return EventFinding(ev, "event_off_ground",
                        f"the foot is off the ground: at the event {st.at(k)} (planted: a sole marker within "
                        f"{PLANTED_HEIGHT_M:g} m of its floor and at most {ON_PLATE_SPEED_M_S:g} m/s, within "
                        f"{STATE_WINDOW_S * 1e3:.0f} ms of the event)", True)


# --------------------------------------------------------------------------- the trial's stride time


def trial_stride_time(events: Sequence[GaitEvent]) -> float | None:
    """T, s: the median over both feet of the IC-IC intervals with exactly one TO of the foot
    between and the TO-TO intervals with exactly one IC between; None when there is none."""
    values: list[float] = []
    for side in sorted({e.side for e in events}):
        own = sorted((e for e in events if e.side == side), key=lambda e: e.time_s)
        for kind, other in ((IC, TO), (TO, IC)):
            times = [e.time_s for e in own if e.kind == kind]
            others = [e.time_s for e in own if e.kind == other]
            for a, b in zip(times[:-1], times[1:]):
                if sum(1 for x in others if a < x < b) == 1:
                    values.append(b - a)
    return float(np.median(values)) if values else None


# --------------------------------------------------------------------------- the rule


def _rank(ev: GaitEvent) -> int:
    return SOURCE_RANK.get(ev.source, 0)


def _key(ev: GaitEvent) -> tuple[str, str, float]:
    return ev.side, ev.kind, ev.time_s


def _conflicts(own: list[GaitEvent], findings: list[EventFinding], doubt: set[tuple[str, str, float]],
               bad: Callable[[GaitEvent, GaitEvent], str | None], code: str) -> list[GaitEvent]:
    """One pass over a foot's time-ordered events: ``bad(a, b)`` gives why a neighbouring pair
    cannot both be real (None if they can); the less reliable one is dropped (and the pass goes
    on with its neighbours), equally reliable ones are both marked doubtful."""
    out = list(own)
    i = 0
    while i < len(out) - 1:
        a, b = out[i], out[i + 1]
        why = bad(a, b)
        if why is None:
            i += 1
            continue
        if _rank(a) != _rank(b):
            loser, other = (a, b) if _rank(a) < _rank(b) else (b, a)
            findings.append(EventFinding(loser, code, f"{why}; the {other.source} {other.kind} at "
                                                      f"{other.time_s:.3f} s is kept", True))
            out.pop(i if loser is a else i + 1)
            i = max(i - 1, 0)
            continue
        for e, o in ((a, b), (b, a)):
            if _key(e) not in doubt:
                doubt.add(_key(e))
                findings.append(EventFinding(e, code, f"{why}; the other ({o.source} {o.kind} at {o.time_s:.3f} s) "
                                                      "is as reliable: both kept, their strides excluded", False))
        i += 1
    return out


def check_events(events: Sequence[GaitEvent], *, time_s: Array | None = None,
                 feet: Mapping[str, Mapping[str, Array]] | None = None, source: str = "") -> EventCheck:
    """The plausibility checks (module docstring) of ``events`` (both feet, any sources).

    ``feet`` side -> {protocol marker: (frames, 3) m, lab frame, Z up} at ``time_s`` (s): the
    markers the kinematic events were found on, for their foot-state check (a foot without
    markers here has its kinematic events doubtful). ``source`` names the trial in warnings."""
    feet = feet or {}
    states: dict[str, FootState | None] = {}
    if time_s is not None:
        for side, markers in feet.items():
            states[side] = foot_state(time_s, markers)
    findings: list[EventFinding] = []
    doubt: set[tuple[str, str, float]] = set()
    kept: list[GaitEvent] = []
    for ev in sorted(events, key=lambda e: (e.time_s, e.side)):
        if ev.kind not in (IC, TO) or not math.isfinite(ev.time_s):
            raise InvalidEventInputError(f"events: expected IC/TO events at finite times, got {ev!r}")
        if ev.source == "kinematic":
            f = _state_finding(ev, states.get(ev.side))
            if f is not None:
                findings.append(f)
                if not f.dropped:
                    doubt.add(_key(ev))
                    kept.append(ev)
                continue
        kept.append(ev)

    period = trial_stride_time(kept)
    same_kind_s = MIN_SAME_KIND_FRACTION * period if period is not None else MIN_SAME_KIND_S

    def same_kind(a: GaitEvent, b: GaitEvent) -> str | None:
        if a.kind == b.kind and b.time_s - a.time_s < same_kind_s:
            return (f"a second {a.kind} {(b.time_s - a.time_s) * 1e3:.0f} ms after the one at {a.time_s:.3f} s, with "
                    f"no {TO if a.kind == IC else IC} between (expected >= {same_kind_s:.2f} s apart)")
        return None

    def too_close(a: GaitEvent, b: GaitEvent) -> str | None:
        if period is None or a.kind == b.kind:
            return None
        phase, low = ("stance", STANCE_BOUNDS[0]) if a.kind == IC else ("swing", SWING_BOUNDS[0])
        d = b.time_s - a.time_s
        if d < low * period:
            return (f"a {phase} of {d:.3f} s ({a.kind} at {a.time_s:.3f} s to {b.kind} at {b.time_s:.3f} s) is "
                    f"{d / period:.2f} of the trial's stride time {period:.3f} s (expected >= {low:.2f})")
        return None

    by_side: dict[str, list[GaitEvent]] = {}
    for side in sorted({e.side for e in kept}):
        own = [e for e in kept if e.side == side]
        own = _conflicts(own, findings, doubt, same_kind, "event_out_of_sequence")
        by_side[side] = _conflicts(own, findings, doubt, too_close, "event_too_close")
    kept = sorted((e for side in by_side for e in by_side[side]), key=lambda e: (e.time_s, e.side))

    out_strides: dict[str, list[Stride]] = {}
    reasons: dict[tuple[str, float], str] = {}
    for side in sorted({e.side for e in events} | set(feet)):
        tos = [e.time_s for e in kept if e.side == side and e.kind == TO]
        found = []
        for s in strides(kept, side):
            code, why = _stride_verdict(s, tos, doubt, period)
            found.append(replace(s, excluded=code) if code else s)
            if code:
                reasons[(side, s.start_s)] = why
        out_strides[side] = found
    check = EventCheck(kept, findings, out_strides, period, reasons)
    check.warnings = _warnings(check, source)
    return check


def _stride_verdict(s: Stride, tos: list[float], doubt: set[tuple[str, str, float]], period: float | None) -> tuple[str, str]:
    """(``Stride.excluded`` code, why) of one stride ('', '' when it counts)."""
    doubtful = [f"{k} at {t:.3f} s" for k, t in ((IC, s.start_s), (TO, s.toe_off_s), (IC, s.end_s))
                if (s.side, k, t) in doubt]
    if doubtful:
        return "stride_event_doubtful", f"its {', '.join(doubtful)} doubtful"
    inside = [x for x in tos if s.start_s < x < s.end_s]
    if len(inside) > 1:
        return "stride_spans_gap", (f"{len(inside)} TOs of the {s.side} foot inside ({', '.join(f'{x:.3f}' for x in inside)}"
                                    f" s): an IC between them was not found or was dropped")
    if period is not None and not STRIDE_BOUNDS[0] <= s.duration_s / period <= STRIDE_BOUNDS[1]:
        return "stride_time_implausible", (f"stride time {s.duration_s:.3f} s is {s.duration_s / period:.2f} x the "
                                           f"trial's {period:.3f} s (expected {STRIDE_BOUNDS[0]:.2f}-"
                                           f"{STRIDE_BOUNDS[1]:.2f})")
    if not STANCE_BOUNDS[0] <= s.stance_fraction <= STANCE_BOUNDS[1]:
        return "stance_implausible", (f"stance {100 * s.stance_fraction:.1f} % of the stride (expected "
                                      f"{100 * STANCE_BOUNDS[0]:.0f}-{100 * STANCE_BOUNDS[1]:.0f} %)")
    return "", ""


def _warnings(check: EventCheck, source: str) -> list[InputWarning]:
    """One warning per code: the dropped events, the doubtful ones, the excluded strides."""
    where = f"{source}: " if source else ""
    out: list[InputWarning] = []
    for dropped, what in ((True, "dropped"), (False, "kept as doubtful (their strides are excluded)")):
        codes = dict.fromkeys(f.code for f in check.findings if f.dropped is dropped)
        for code in codes:
            items = [f for f in check.findings if f.dropped is dropped and f.code == code]
            out.append(InputWarning(code, f"{where}{len(items)} gait event{'s' if len(items) != 1 else ''} {what}: "
                                          + "; ".join(f.describe() for f in items)))
    excluded = [s for side in sorted(check.strides) for s in check.strides[side] if s.excluded]
    for code in dict.fromkeys(s.excluded for s in excluded):
        strides = [s for s in excluded if s.excluded == code]
        out.append(InputWarning(code, f"{where}{len(strides)} stride{'s' if len(strides) != 1 else ''} excluded from "
                                      "the means and curves: " +
                                      "; ".join(f"{s.side} {s.start_s:.3f}-{s.end_s:.3f} s: {check.reason(s)}"
                                                for s in strides)))
    return out


__all__ = ["STATE_WINDOW_S", "STATE_MARKERS", "MIN_SAME_KIND_FRACTION", "MIN_SAME_KIND_S", "STANCE_BOUNDS",
           "SWING_BOUNDS", "STRIDE_BOUNDS", "SOURCE_RANK", "DROP_CODES", "DOUBT_CODES", "STRIDE_CODES",
           "EventFinding", "EventCheck", "FootState", "check_events", "foot_state", "trial_stride_time"]
