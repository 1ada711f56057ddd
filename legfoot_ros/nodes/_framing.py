"""Pairing marker clouds and plate messages of one camera frame (shared by the filter and the
dynamics node). Frames are keyed by their header stamp (ns): the marker source stamps the
markers and the plate messages of one camera frame alike."""

from __future__ import annotations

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
    """Collects the messages of each stamp; a frame is complete when its markers and every
    plate's wrench and COP are in, or when markers of a later stamp arrive (then it goes with
    what it has). Bounded: at most ``max_pending`` stamps are kept."""

    def __init__(self, n_plates: int, max_pending: int = 64) -> None:
        self.n_plates = n_plates
        self.max_pending = max_pending
        self._frames: OrderedDict[int, PendingFrame] = OrderedDict()
        self.incomplete = 0

    def _get(self, stamp: int) -> PendingFrame:
        f = self._frames.get(stamp)
        if f is None:
            f = self._frames[stamp] = PendingFrame(stamp)
            while len(self._frames) > self.max_pending:
                self._frames.popitem(last=False)
        return f

    def add_markers(self, stamp: int, markers: np.ndarray) -> list[PendingFrame]:
        self._get(stamp).markers = markers
        return self._ready(stamp)

    def add_wrench(self, n: int, stamp: int, force: np.ndarray, torque: np.ndarray) -> list[PendingFrame]:
        self._get(stamp).wrench[n] = (force, torque)
        return self._ready(stamp)

    def add_cop(self, n: int, stamp: int, cop: np.ndarray) -> list[PendingFrame]:
        self._get(stamp).cop[n] = cop
        return self._ready(stamp)

    def _complete(self, f: PendingFrame) -> bool:
        return f.markers is not None and len(f.wrench) == self.n_plates and len(f.cop) == self.n_plates

    def _ready(self, newest: int) -> list[PendingFrame]:
        out: list[PendingFrame] = []
        newest_markers = max((s for s, f in self._frames.items() if f.markers is not None), default=None)
        for stamp in list(self._frames):
            f = self._frames[stamp]
            if f.markers is None:
                continue
            if self._complete(f) or (newest_markers is not None and stamp < newest_markers):
                if not self._complete(f):
                    self.incomplete += 1
                out.append(self._frames.pop(stamp))
            else:
                break
        return sorted(out, key=lambda f: f.stamp_ns)

    def flush(self) -> list[PendingFrame]:
        out = [f for f in self._frames.values() if f.markers is not None]
        self._frames.clear()
        return out
