"""The trial file's own gait events (a C3D EVENT group, a QTM event list) as IC/TO, the choice
between them and the detected ones (``events.detect_events``), and how the two agree.

* Labels: a file event's label is matched to IC or TO case-insensitively, ignoring a trailing
  number ('Foot Strike1', 'Foot Strike 2') and runs of spaces, '_' or '-'. The defaults are
  ``DEFAULT_EVENT_LABELS``; a lab overrides them per kind (the marker map's ``events:``
  section, then ``legfoot process --event-labels``): a kind given explicitly takes only the
  labels given. Labels listed under ``ignore`` are left out with a note; any other label that
  maps to nothing is left out and flagged ``event_label_unmapped``.
* Context: 'Left'/'Right' (any case) is the foot. A mapped event with another context cannot
  be given to a foot: ``FileEventError`` naming the file and the event when the file's events
  are to be used, flagged ``event_unusable`` with ``--events detect``.
* Time: an event outside the trial's frames (by more than half a frame) is left out and
  flagged ``event_unusable``.
* Choice (``EVENT_MODES``): 'file' uses the file's events only; 'detect' the detected ones
  only; 'auto' (default) per foot the file's events when they make at least one stride of
  that foot (IC, TO, next IC), else the detected ones (with a note when the file had some).
* Comparison: each file event against the nearest detected event of the same foot and kind
  within ``EVENT_MATCH_WINDOW_S`` (none there: not compared, a note); farther than
  ``EVENT_AGREEMENT_TOLERANCE_S`` is flagged ``events_disagree``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Final, Mapping, Sequence

from .errors import LegfootError
from .events import IC, TO, GaitEvent, strides
from .guards import InputWarning
from .trial import TrialEvent

EVENT_MODES: Final[tuple[str, ...]] = ("auto", "file", "detect")
"""``legfoot process --events``: which events make the strides (module docstring)."""

IGNORE: Final[str] = "ignore"
"""The label-map key of labels deliberately left out (a note, no warning)."""

DEFAULT_EVENT_LABELS: Final[dict[str, tuple[str, ...]]] = {
    IC: ("Foot Strike", "Heel Strike", "Initial Contact", "FS", "HS", "IC"),
    TO: ("Foot Off", "Toe Off", "FO", "TO"),
}
"""Labels taken as IC / TO when the marker map and the command line name none for that kind
(Vicon and Qualisys write 'Foot Strike' / 'Foot Off')."""

EVENT_MATCH_WINDOW_S: Final[float] = 0.25
"""A detected event is a file event's counterpart only within this distance, s: a quarter of a
normal stride; consecutive events of one foot and kind are a stride (about 1 s) apart, so the
nearest one inside the window is the same event."""

EVENT_AGREEMENT_TOLERANCE_S: Final[float] = 0.05
"""A file event and its detected counterpart agree within this, s: the foot-velocity
algorithm's error against plates is 16 +- 15 ms (IC) and 9 +- 15 ms (TO) (O'Connor et al.
2007), mean + 2 SD < 50 ms; plate events with different force thresholds (20 N here, 10 N or
a lab's own elsewhere) differ by 1-3 frames at 100-150 Hz. 50 ms is about 5 % of a normal
stride."""

SIDE_OF_CONTEXT: Final[dict[str, str]] = {"left": "left", "right": "right"}
"""File event context (lower case) -> foot."""


class EventLabelError(LegfootError, ValueError):
    """A label map (marker map ``events:``, ``--event-labels``) is malformed: an unknown kind,
    a label that is not text, or one label given to two kinds."""


class FileEventError(LegfootError, ValueError):
    """A file event cannot be used: its context names no foot, or the file has no event of the
    foot asked for with ``--events file`` (the message names the file and the event)."""


def normalise_label(label: str) -> str:
    """The form labels are compared in: case-folded, a trailing number removed ('Foot Strike1'
    -> 'foot strike'), runs of spaces, '_' and '-' made one space."""
    text = re.sub(r"[\s_\-]+", " ", str(label)).strip().casefold()
    return re.sub(r"\s*\d+$", "", text).strip()


@dataclass(frozen=True)
class EventLabels:
    """Which file labels are IC, TO, or deliberately ignored; ``origin`` per kind says where
    each list came from ('defaults', 'marker map NAME', '--event-labels')."""

    ic: tuple[str, ...]
    to: tuple[str, ...]
    ignore: tuple[str, ...] = ()
    origin: Mapping[str, str] = field(default_factory=dict)

    def kind_of(self, label: str) -> str | None:
        """'IC', 'TO', 'ignore' or None (maps to nothing) for a file label."""
        key = normalise_label(label)
        for kind, labels in ((IC, self.ic), (TO, self.to), (IGNORE, self.ignore)):
            if key in {normalise_label(x) for x in labels}:
                return kind
        return None

    def to_dict(self) -> dict[str, Any]:
        return {IC: list(self.ic), TO: list(self.to), IGNORE: list(self.ignore), "from": dict(self.origin)}


def label_lists(spec: Mapping[str, object] | None, where: str) -> dict[str, tuple[str, ...]]:
    """{kind: labels} of one label-map layer (``where`` names it in errors), checked: the kinds
    IC, TO and ignore (any case), each a label or a list of labels. Raises EventLabelError."""
    out: dict[str, tuple[str, ...]] = {}
    for key, value in (spec or {}).items():
        kind = {"ic": IC, "to": TO, IGNORE: IGNORE}.get(str(key).strip().casefold())
        if kind is None:
            raise EventLabelError(f"{where}: event kind {key!r}: expected IC, TO or ignore")
        items = [value] if isinstance(value, str) else value
        if not isinstance(items, (list, tuple)) or not items or not all(isinstance(x, str) and x.strip() for x in items):
            raise EventLabelError(f"{where}: {key}: expected a label or a list of labels, got {value!r}")
        out[kind] = out.get(kind, ()) + tuple(x.strip() for x in items)
    return out


def event_labels(map_events: Mapping[str, object] | None = None, override: Mapping[str, object] | None = None,
                 *, map_name: str = "") -> EventLabels:
    """The label map in force: ``DEFAULT_EVENT_LABELS``, each kind replaced by the marker map's
    ``events:`` list for it (``map_events``), then by ``override`` (``--event-labels``);
    ``ignore`` lists add up. A label a later layer names leaves the kinds an earlier layer gave
    it (``--event-labels IC=eFS`` takes eFS out of the map's ignore list). Raises
    EventLabelError for a malformed layer or a label one layer gives two kinds."""
    lists: dict[str, tuple[str, ...]] = {IC: DEFAULT_EVENT_LABELS[IC], TO: DEFAULT_EVENT_LABELS[TO], IGNORE: ()}
    origin = {IC: "defaults", TO: "defaults"}
    for layer, name in ((map_events, f"marker map {map_name}".strip()), (override, "--event-labels")):
        given = label_lists(layer, name)
        seen: dict[str, str] = {}
        for kind, labels in given.items():
            for label in labels:
                key = normalise_label(label)
                if seen.get(key, kind) != kind:
                    raise EventLabelError(f"{name}: event label {label!r} is given as {seen[key]} and as {kind}: "
                                          f"expected one kind")
                seen[key] = kind
        for kind in (IC, TO, IGNORE):  # this layer's labels leave the earlier layers' other kinds
            lists[kind] = tuple(x for x in lists[kind] if seen.get(normalise_label(x), kind) == kind)
        for kind in (IC, TO):
            if kind in given:
                lists[kind], origin[kind] = given[kind], name
        if IGNORE in given:
            lists[IGNORE] += given[IGNORE]
            origin[IGNORE] = ", ".join(x for x in (origin.get(IGNORE), name) if x)
    return EventLabels(lists[IC], lists[TO], lists[IGNORE], origin)


def parse_event_labels(text: str) -> dict[str, list[str]]:
    """``--event-labels`` text, ``KIND=LABEL[,KIND=LABEL...]`` with KIND IC, TO or ignore (a kind
    may repeat: ``IC=mFS,IC=Heel Strike,TO=mFO``) -> {kind: [labels]}. Raises EventLabelError."""
    out: dict[str, list[str]] = {}
    for item in (x for x in text.split(",") if x.strip()):
        kind, sep, label = item.partition("=")
        if not sep or not label.strip():
            raise EventLabelError(f"--event-labels: expected KIND=LABEL (KIND IC, TO or ignore), got {item.strip()!r}")
        out.setdefault(kind.strip(), []).append(label.strip())
    if not out:
        raise EventLabelError(f"--event-labels: expected KIND=LABEL[,KIND=LABEL...], got {text!r}")
    label_lists(out, "--event-labels")  # the kinds checked here, with the option's name
    return out


# --------------------------------------------------------------------------- the file's events


@dataclass
class FileEvents:
    """The file's events as IC/TO (``events``, source 'file', time-ordered) and what was left
    out: labels that map to nothing and ignored labels (label -> count), unusable events."""

    events: list[GaitEvent]
    unmapped: dict[str, int] = field(default_factory=dict)
    ignored: dict[str, int] = field(default_factory=dict)
    unusable: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    warnings: list[InputWarning] = field(default_factory=list)


def _describe(ev: TrialEvent) -> str:
    return f"event {ev.label!r} (context {ev.context!r}) at {ev.time_s:.3f} s"


def file_events(events: Sequence[TrialEvent], labels: EventLabels, *, time_range_s: tuple[float, float],
                source: str = "", frame_s: float = 0.0, strict: bool = True) -> FileEvents:
    """The IC/TO events among a file's ``events`` (module docstring). ``time_range_s``: the
    trial's first and last frame times, s; ``frame_s``: one frame, s (events within half a
    frame of the range count as inside). ``strict``: a mapped event whose context names no foot
    raises FileEventError (else it is flagged ``event_unusable`` and left out)."""
    t0, t1 = time_range_s
    margin = 0.5 * frame_s + 1e-9
    out = FileEvents([])
    unusable: list[str] = []
    for ev in events:
        kind = labels.kind_of(ev.label)
        if kind is None:
            out.unmapped[ev.label] = out.unmapped.get(ev.label, 0) + 1
            continue
        if kind == IGNORE:
            out.ignored[ev.label] = out.ignored.get(ev.label, 0) + 1
            continue
        side = SIDE_OF_CONTEXT.get(ev.context.strip().casefold())
        if side is None:
            msg = (f"{source}: {_describe(ev)} is {kind} but its context names no foot: expected 'Left' or 'Right'")
            if strict:
                raise FileEventError(f"{msg}; correct the file, or --events detect to leave the file's events out")
            unusable.append(msg)
            continue
        if not (t0 - margin <= ev.time_s <= t1 + margin) or not math.isfinite(ev.time_s):
            unusable.append(f"{source}: {_describe(ev)} is outside the trial's frames {t0:.3f}..{t1:.3f} s")
            continue
        out.events.append(GaitEvent(side, kind, float(ev.time_s), "file", label=ev.label))
    out.events.sort(key=lambda e: (e.time_s, e.side))
    out.unusable = unusable
    for msg in unusable:
        out.warnings.append(InputWarning("event_unusable", f"{msg}: left out"))
    if out.unmapped:
        listed = ", ".join(f"{lab!r} ({n})" for lab, n in out.unmapped.items())
        out.warnings.append(InputWarning(
            "event_label_unmapped",
            f"{source}: file event labels {listed} map to neither IC ({', '.join(labels.ic)}) nor TO "
            f"({', '.join(labels.to)}): not used; name them in the marker map's events: section or with "
            f"--event-labels (IC=..., TO=..., ignore=...)"))
    if out.ignored:
        listed = ", ".join(f"{lab!r} ({n})" for lab, n in out.ignored.items())
        out.notes.append(f"file events {listed} ignored as the label map says ({labels.origin.get(IGNORE, '')})")
    return out


# --------------------------------------------------------------------------- comparison


@dataclass(frozen=True)
class EventMatch:
    """A file event and the nearest detected event of its foot and kind within the window:
    ``difference_s`` = detected - file (s), None (and ``detected_*`` None) when none is in the
    window; ``agrees``: |difference| <= tolerance, None when none is in the window (nothing to
    agree or disagree with: e.g. the first IC of a trial, before any mid-swing)."""

    side: str
    kind: str
    label: str
    time_s: float
    detected_time_s: float | None
    detected_source: str | None
    difference_s: float | None
    agrees: bool | None

    def to_dict(self) -> dict[str, Any]:
        return {"side": self.side, "kind": self.kind, "label": self.label, "time_s": self.time_s,
                "detected_time_s": self.detected_time_s, "detected_source": self.detected_source,
                "difference_s": self.difference_s, "agrees": self.agrees}


def compare_events(file: Sequence[GaitEvent], detected: Sequence[GaitEvent], *,
                   window_s: float = EVENT_MATCH_WINDOW_S,
                   tolerance_s: float = EVENT_AGREEMENT_TOLERANCE_S) -> list[EventMatch]:
    """Each file event against the nearest detected event of the same side and kind (s)."""
    out: list[EventMatch] = []
    for ev in file:
        cands = [d for d in detected
                 if d.side == ev.side and d.kind == ev.kind and abs(d.time_s - ev.time_s) <= window_s]
        if cands:
            d = min(cands, key=lambda x: abs(x.time_s - ev.time_s))
            diff = d.time_s - ev.time_s
            out.append(EventMatch(ev.side, ev.kind, ev.label, ev.time_s, d.time_s, d.source, diff,
                                  abs(diff) <= tolerance_s))
        else:
            out.append(EventMatch(ev.side, ev.kind, ev.label, ev.time_s, None, None, None, None))
    return out


def disagreement_warning(matches: Sequence[EventMatch], *, source: str = "",
                         window_s: float = EVENT_MATCH_WINDOW_S,
                         tolerance_s: float = EVENT_AGREEMENT_TOLERANCE_S) -> InputWarning | None:
    """One ``events_disagree`` warning listing the file events whose detected counterpart is
    more than ``tolerance_s`` away (None when all that have one agree)."""
    bad = [m for m in matches if m.agrees is False]
    if not bad:
        return None
    parts = [f"{m.side} {m.kind} {m.label!r} at {m.time_s:.3f} s: detected {m.detected_source} "
             f"{m.difference_s * 1e3:+.0f} ms" for m in bad if m.difference_s is not None]
    paired = sum(1 for m in matches if m.agrees is not None)
    return InputWarning("events_disagree", f"{source}: {len(bad)} of {paired} file events disagree with the "
                                           f"detected ones (within {window_s:g} s) by more than "
                                           f"{tolerance_s * 1e3:.0f} ms: " + "; ".join(parts))


# --------------------------------------------------------------------------- choice


@dataclass
class EventSelection:
    """The events a trial is processed with and where they came from.

    ``events``: the chosen ones (time-ordered, each with its ``source``); ``sides``: per foot
    'file' or 'detected' (absent: no events of that foot); ``detected``: what the detection
    found (plates, kinematics); ``comparison``: every usable file event against it."""

    mode: str
    events: list[GaitEvent]
    sides: dict[str, str]
    labels: EventLabels
    file: FileEvents
    detected: list[GaitEvent]
    comparison: list[EventMatch]
    window_s: float = EVENT_MATCH_WINDOW_S
    tolerance_s: float = EVENT_AGREEMENT_TOLERANCE_S
    notes: list[str] = field(default_factory=list)
    warnings: list[InputWarning] = field(default_factory=list)

    def selection_dict(self) -> dict[str, Any]:
        """summary.json ``event_selection``."""
        return {"mode": self.mode, "sides": dict(self.sides), "labels": self.labels.to_dict(),
                "file_events_used": sum(1 for e in self.events if e.source == "file"),
                "file_events_read": len(self.file.events), "unmapped_labels": dict(self.file.unmapped),
                "ignored_labels": dict(self.file.ignored), "unusable": list(self.file.unusable)}

    def comparison_dict(self) -> dict[str, Any]:
        """summary.json ``event_comparison``."""
        return {"tolerance_s": self.tolerance_s, "window_s": self.window_s,
                "events": [m.to_dict() for m in self.comparison]}


def select_events(trial_events: Sequence[TrialEvent], detected: Sequence[GaitEvent], side: str | Sequence[str], *,
                  mode: str = "auto", labels: EventLabels | None = None, time_range_s: tuple[float, float],
                  frame_s: float = 0.0, source: str = "",
                  window_s: float = EVENT_MATCH_WINDOW_S,
                  tolerance_s: float = EVENT_AGREEMENT_TOLERANCE_S) -> EventSelection:
    """The events of both feet to process ``side`` (a leg, or the legs of a run: one selection for
    all of them) with (module docstring), from the file's ``trial_events`` and the ``detected``
    ones (``events.detect_events``). Raises FileEventError: a mapped file event whose context
    names no foot (modes 'auto', 'file'); no file IC/TO of a leg of ``side`` with mode 'file'.
    Raises EventLabelError for an unknown mode."""
    wanted = (side,) if isinstance(side, str) else tuple(side)
    if mode not in EVENT_MODES:
        raise EventLabelError(f"events mode: expected one of {EVENT_MODES}, got {mode!r}")
    labels = labels or event_labels()
    fe = file_events(trial_events, labels, time_range_s=time_range_s, source=source, frame_s=frame_s,
                     strict=mode != "detect")
    detected = sorted(detected, key=lambda e: (e.time_s, e.side))
    notes = list(fe.notes)
    warnings = list(fe.warnings)
    file_sides = {e.side for e in fe.events}
    detected_sides = {e.side for e in detected}
    sides: dict[str, str] = {}
    if mode == "file":
        for side in (s for s in wanted if s not in file_sides):
            found = sorted({f"{e.label!r}/{e.context!r}" for e in trial_events}) or ["none"]
            raise FileEventError(f"{source}: --events file: the file has no IC/TO event of the {side} foot "
                                 f"(IC labels {', '.join(labels.ic)}; TO labels {', '.join(labels.to)}; "
                                 f"the file's label/context pairs: {', '.join(found)}); expected at least one")
        sides = {s: "file" for s in sorted(file_sides)}
    elif mode == "detect":
        sides = {s: "detected" for s in sorted(detected_sides)}
    else:
        for s in sorted(file_sides | detected_sides):
            if s in file_sides and strides(fe.events, s):
                sides[s] = "file"
            elif s in detected_sides:
                sides[s] = "detected"
                if s in file_sides:
                    n = sum(1 for e in fe.events if e.side == s)
                    notes.append(f"--events auto: the file's {n} {s} event(s) make no stride (IC, TO, next IC): "
                                 f"{s} events detected instead (--events file to use them)")
    events = [e for e in fe.events if sides.get(e.side) == "file"] + \
             [e for e in detected if sides.get(e.side) == "detected"]
    events.sort(key=lambda e: (e.time_s, e.side))
    for side in (s for s in wanted if not strides(events, s)):
        notes.append(f"no {side} stride (IC, TO, next IC of the {side} foot) in the chosen events: no gait-cycle axis")
    comparison = compare_events(fe.events, detected, window_s=window_s, tolerance_s=tolerance_s)
    w = disagreement_warning(comparison, source=source, window_s=window_s, tolerance_s=tolerance_s)
    if w is not None:
        warnings.append(w)
    alone = [m for m in comparison if m.agrees is None]
    if alone:
        notes.append(f"{len(alone)} file event(s) without a detected event of the same foot and kind within "
                     f"{window_s:g} s (not compared): " +
                     ", ".join(f"{m.side} {m.kind} {m.label!r} at {m.time_s:.3f} s" for m in alone))
    return EventSelection(mode, events, sides, labels, fe, list(detected), comparison, window_s, tolerance_s,
                          notes, warnings)


__all__ = ["EVENT_MODES", "DEFAULT_EVENT_LABELS", "EVENT_MATCH_WINDOW_S", "EVENT_AGREEMENT_TOLERANCE_S",
           "EventLabelError", "FileEventError", "EventLabels", "event_labels", "parse_event_labels",
           "normalise_label", "label_lists", "FileEvents", "file_events", "EventMatch", "compare_events",
           "disagreement_warning",
           "EventSelection", "select_events"]
