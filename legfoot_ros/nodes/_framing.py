"""Pairing marker clouds and plate messages of one camera frame (shared by the filter and the
dynamics node). Frames are keyed by their header stamp (ns): the marker source stamps the
markers and the plate messages of one camera frame alike."""

from __future__ import annotations

import struct
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np


@dataclass
class PendingFrame:
    stamp_ns: int
    markers: np.ndarray | None = None
    wrench: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    cop: dict[int, np.ndarray] = field(default_factory=dict)

    def plate(self, n: int) -> np.ndarray | None:
        """(9,) force, COP, free moment of plate n, or None when a part is missing."""
        if n not in self.wrench or n not in self.cop:
            return None
        f, t = self.wrench[n]
        return np.concatenate([f, self.cop[n], t])


class FrameAssembler:
    """Collects the messages of each stamp and hands out frames in stamp order. A frame is
    complete when its markers and every plate's wrench and COP are in. The topics arrive
    independently (a busy node receives them in any interleaving), so an incomplete frame waits
    while up to ``patience`` newer frames have their markers; then it goes with what it has
    (counted in ``incomplete``). Bounded: at most ``max_pending`` stamps are kept (the oldest
    frame beyond goes out incomplete), and plate messages of a stamp already handed out are
    counted in ``late`` and dropped (marker clouds of such a stamp in ``late_markers``: a frame
    stamped at or before one already handed out)."""

    def __init__(self, n_plates: int, max_pending: int = 512, patience: int = 200) -> None:
        self.n_plates = n_plates
        self.max_pending = max_pending
        self.patience = patience
        self._frames: OrderedDict[int, PendingFrame] = OrderedDict()
        self._with_markers = 0
        self._last_out: int | None = None
        self.incomplete = 0
        self.late = 0
        self.late_markers = 0

    def _get(self, stamp: int, markers: bool = False) -> PendingFrame | None:
        if self._last_out is not None and stamp <= self._last_out:
            if markers:
                self.late_markers += 1
            else:
                self.late += 1
            return None
        f = self._frames.get(stamp)
        if f is None:
            f = PendingFrame(stamp)
            if self._frames and stamp < next(reversed(self._frames)):  # keep the dict in stamp order
                items = sorted([*self._frames.items(), (stamp, f)])
                self._frames = OrderedDict(items)
            else:
                self._frames[stamp] = f
        return f

    def add_markers(self, stamp: int, markers: np.ndarray) -> list[PendingFrame]:
        f = self._get(stamp, markers=True)
        if f is None:
            return []
        if f.markers is None:
            self._with_markers += 1
        f.markers = markers
        return self._ready()

    def add_wrench(self, n: int, stamp: int, force: np.ndarray, torque: np.ndarray) -> list[PendingFrame]:
        f = self._get(stamp)
        if f is None:
            return []
        f.wrench[n] = (force, torque)
        return self._ready()

    def add_cop(self, n: int, stamp: int, cop: np.ndarray) -> list[PendingFrame]:
        f = self._get(stamp)
        if f is None:
            return []
        f.cop[n] = cop
        return self._ready()

    def _complete(self, f: PendingFrame) -> bool:
        return f.markers is not None and len(f.wrench) == self.n_plates and len(f.cop) == self.n_plates

    def _pop_first(self) -> PendingFrame:
        stamp, f = self._frames.popitem(last=False)
        if f.markers is not None:
            self._with_markers -= 1
        self._last_out = stamp
        return f

    def _ready(self) -> list[PendingFrame]:
        out: list[PendingFrame] = []
        while self._frames:
            f = next(iter(self._frames.values()))
            if self._complete(f):
                out.append(self._pop_first())
            elif self._with_markers - (f.markers is not None) > self.patience or len(self._frames) > self.max_pending:
                self._pop_first()
                if f.markers is not None:
                    self.incomplete += 1
                    out.append(f)
            else:
                break
        return out

    def flush(self) -> list[PendingFrame]:
        """Every pending frame with markers, in stamp order (the end of the stream)."""
        out = []
        while self._frames:
            f = self._pop_first()
            if f.markers is not None:
                if not self._complete(f):
                    self.incomplete += 1
                out.append(f)
        return out


class EndOfStream:
    """When a stage may finish: the upstream stage has said it is done with ``expected`` frames,
    and either they are all in or nothing new came for ``quiet_s`` (frames lost upstream; the
    done message travels on its own topic, so it can overtake the last frames)."""

    def __init__(self, quiet_s: float = 1.0) -> None:
        self.quiet_s = quiet_s
        self.expected: int | None = None
        self.upstream: object = None
        self._since = 0.0

    def announce(self, text: str, now_s: float, count_keys: tuple[str, ...] = ("frames_out", "marker_frames")) -> None:
        """The upstream done message (JSON text with the frame count under one of ``count_keys``)."""
        import json
        try:
            doc = json.loads(text)
        except ValueError:
            doc = {}
        self.upstream = doc
        n = next((doc[k] for k in count_keys if isinstance(doc, dict) and isinstance(doc.get(k), int)), None)
        self.expected = -1 if n is None else int(n)
        self._since = now_s

    def due(self, frames_in: int, last_input_s: float, now_s: float) -> bool:
        if self.expected is None:
            return False
        return frames_in >= self.expected or now_s - max(self._since, last_input_s) >= self.quiet_s


class FrameInputs:
    """The plate inputs shared by the filter and dynamics nodes (a mixin of their Node class):
    serialized wrench/COP messages into ``self.assembler``, the frames it completes to
    ``self._process``; unreadable messages counted in ``self.malformed`` and logged."""

    assembler: FrameAssembler
    malformed: int
    malformed_by_topic: dict[str, int]

    def _on_plate_raw(self, kind: str, n: int, raw: bytes) -> None:
        from . import messages as mm
        try:
            if kind == "wrench":
                frames = self.assembler.add_wrench(n, *mm.wrench_from_raw(raw))
            else:
                frames = self.assembler.add_cop(n, *mm.point_from_raw(raw))
        except (mm.MessageError, ValueError, struct.error) as exc:
            self._malformed(f"forceplate{n}/{kind}", exc)
            return
        self._emit(frames)

    def _malformed(self, topic: str, exc: Exception | str) -> None:
        """A message that cannot be read (or that contradicts the labels): counted in total and per
        topic (``malformed_by_topic``), logged (the first few), not processed."""
        self.malformed += 1
        by = self.malformed_by_topic
        by[topic] = by.get(topic, 0) + 1
        if self.malformed <= 10:
            self.get_logger().warning(f"{topic}: message not readable, skipped ({exc})")  # type: ignore[attr-defined]

    def _emit(self, frames: list[PendingFrame]) -> None:
        for f in frames:
            self._process(f)  # type: ignore[attr-defined]


def input_faults(stats: dict) -> dict[str, int]:
    """What a node's statistics count as faults of its inputs, by kind (non-zero only): unreadable
    messages per topic, screened values per kind, frames that failed, stream restarts, gaps."""
    out: dict[str, int] = {}
    for topic, n in (stats.get("messages_malformed_by_topic") or {}).items():
        out[f"malformed {topic}"] = n
    for kind, n in (stats.get("frames_screened") or {}).items():
        out[kind] = n
    for kind, n in (stats.get("frames_failed") or {}).items():
        out[f"failed {kind}"] = n
    for key in ("stream_restarts", "stamp_gaps", "frames_dropped_out_of_order"):
        out[key] = stats.get(key) or 0
    return {k: v for k, v in out.items() if v}
