"""Pairing the marker cloud and the force-plate cloud of one camera frame (shared by the filter
and the dynamics node). Frames are keyed by their header stamp (ns): a source stamps the markers
and the plates of one camera frame alike."""

from __future__ import annotations

import struct
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class PendingFrame:
    stamp_ns: int
    markers: np.ndarray | None = None
    plates: np.ndarray | None = None
    """(P, 9) force (N), COP (m), free moment (N·m) of every plate (``wire.FORCEPLATES_TOPIC``)."""

    def plates_or_nan(self, n_plates: int) -> np.ndarray:
        """(n_plates, 9): the frame's plates, NaN where the plate message is missing or short."""
        out = np.full((n_plates, 9), np.nan)
        if self.plates is not None:
            k = min(n_plates, self.plates.shape[0])
            out[:k] = self.plates[:k]
        return out


class FrameAssembler:
    """Pairs each stamp's marker cloud with its force-plate cloud and hands out frames in stamp
    order. A frame is complete when its markers and (with plates) its plate cloud are in. The
    two topics arrive independently (a busy node receives them in any interleaving), so an
    incomplete frame waits while up to ``patience`` newer frames have their markers; then it
    goes with what it has (counted in ``incomplete``). Bounded: at most ``max_pending`` stamps
    are kept (the oldest frame beyond goes out incomplete), and plate clouds of a stamp already
    handed out are counted in ``late`` and dropped (marker clouds of such a stamp in
    ``late_markers``: a frame stamped at or before one already handed out)."""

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

    def add_plates(self, stamp: int, plates: np.ndarray) -> list[PendingFrame]:
        """The plate cloud of ``stamp``: (P, 9) (plates beyond ``n_plates`` are not read)."""
        f = self._get(stamp)
        if f is None:
            return []
        f.plates = plates
        return self._ready()

    def _complete(self, f: PendingFrame) -> bool:
        return f.markers is not None and (self.n_plates == 0 or f.plates is not None)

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


def take_pending(sub: Any) -> list[bytes]:
    """Every message a raw subscription holds now (taken, so the executor will not call back
    for them): how a node that is behind sees its backlog at once."""
    out = []
    with sub.handle:
        while (taken := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
            out.append(taken[0])
    return out


class FrameInputs:
    """The frame inputs shared by the filter and dynamics nodes (a mixin of their Node class):
    the marker and force-plate clouds (serialized) into ``self.assembler``; at each callback the
    two subscriptions are drained (:func:`take_pending`), and the frames completed go to
    ``self._process_batch`` (oldest first, so a node that is behind sees its whole backlog in
    one call); unreadable messages counted in ``self.malformed`` and logged."""

    assembler: FrameAssembler
    malformed: int
    malformed_by_topic: dict[str, int]
    _markers_sub: Any
    _plates_sub: Any

    def _subscribe_frames(self, markers_topic: str, plates_topic: str | None, qos: Any) -> dict[str, Any]:
        """Raw subscriptions of the marker cloud and (``plates_topic`` not None) the plate cloud,
        names on the wire; returns {name: subscription}."""
        from legfoot_ros.nodes import messages as mm
        node: Any = self
        self._markers_sub = node.create_subscription(mm.PointCloud2, markers_topic, self._on_markers_raw, qos,
                                                     raw=True)
        subs = {markers_topic: self._markers_sub}
        self._plates_sub = None
        if plates_topic is not None:
            self._plates_sub = node.create_subscription(mm.PointCloud2, plates_topic, self._on_plates_raw, qos,
                                                        raw=True)
            subs[plates_topic] = self._plates_sub
        return subs

    def _on_markers_raw(self, raw: bytes) -> None:
        self._drain([(raw, True)])

    def _on_plates_raw(self, raw: bytes) -> None:
        self._drain([(raw, False)])

    def _drain(self, first: list[tuple[bytes, bool]]) -> None:
        """The message of this callback and everything both subscriptions hold now, decoded and
        added in stamp order (a backlog of markers is not paired before its plates are in)."""
        items = first + [(raw, True) for raw in take_pending(self._markers_sub)]
        if self._plates_sub is not None:
            items += [(raw, False) for raw in take_pending(self._plates_sub)]
        decoded = [d for raw, is_markers in items if (d := self._decode(raw, is_markers)) is not None]
        if len(decoded) > 1:
            decoded.sort(key=lambda d: d[0])
        frames: list[PendingFrame] = []
        for stamp, is_markers, value in decoded:
            if is_markers:
                if self._accept_markers(stamp, value):  # type: ignore[attr-defined]
                    frames += self.assembler.add_markers(stamp, value)
            else:
                frames += self.assembler.add_plates(stamp, value)
        if frames:
            self._process_batch(frames)  # type: ignore[attr-defined]

    def _decode(self, raw: bytes, is_markers: bool) -> tuple[int, bool, np.ndarray] | None:
        """(stamp, is_markers, marker positions (M, 3) or plates (P, 9)) of a serialized cloud, or
        None for one that cannot be read (counted per topic)."""
        from legfoot_ros.nodes import messages as mm
        try:
            if is_markers:
                stamp, value = mm.cloud_from_raw(raw)
            else:
                stamp, value = mm.plates_from_raw(raw, self.assembler.n_plates)
        except (mm.MessageError, ValueError, struct.error) as exc:
            self._malformed("markers" if is_markers else "forceplates", exc)
            return None
        return stamp, is_markers, value

    def _malformed(self, topic: str, exc: Exception | str) -> None:
        """A message that cannot be read (or that contradicts the labels): counted in total and per
        topic (``malformed_by_topic``), logged (the first few), not processed."""
        self.malformed += 1
        by = self.malformed_by_topic
        by[topic] = by.get(topic, 0) + 1
        if self.malformed <= 10:
            self.get_logger().warning(f"{topic}: message not readable, skipped ({exc})")  # type: ignore[attr-defined]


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
    for key in ("stream_restarts", "marker_jumps", "stamp_gaps", "frames_dropped_out_of_order"):
        out[key] = stats.get(key) or 0
    return {k: v for k, v in out.items() if v}
