"""The age of a frame at publish: how long after its capture a stage publishes what it computed
from it, and which frames are late (no rclpy here; the nodes own the counters).

A frame's *release time* is the wall time (system clock, ns) at which its source made it
available: for a live source its stamp itself (the capture time on the wall clock), for a
replay the instant the source played it, ``wall_ns + (stamp - stamp_ns) / rate`` by the clock
the source states on its latched ready topic (``wire.ready_text``'s ``clock``: ``{"stamp_ns",
"wall_ns", "rate"}``; ``rate`` 0, as fast as possible: no real time, ages are not measured).
Without a stated clock, stamps within ``IDENTITY_WINDOW_S`` of the wall clock at the first
frame are taken as capture times on the wall clock (a live bridge); otherwise (``ros2 bag play``
of an old recording) ages are not measured and the summary says so.

The *age at publish* of an output is its publish time minus the release time of the frame it
describes. A stage states its own delay (a fixed lag; the controller estimate's frames back);
an output whose age exceeds that delay by more than the stage's ``late_ms`` is *late*: counted,
reported in the summary and on ``/diagnostics``, and a run with late frames ends with exit
status 1, as one with lost frames (``legfoot_ros.run.losses``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from legfoot_ros.wire.node_params import LATE_MS_DEFAULT

IDENTITY_WINDOW_S = 10.0
"""Stamps this close to the wall clock (either way, s) are taken as wall-clock capture times."""
_RING = 1 << 16


class SourceClock:
    """Maps stamps to release times (see the module docstring)."""

    def __init__(self) -> None:
        self.stamp_ns = 0
        self.wall_ns = 0
        self.rate = 1.0
        self.stated = False
        """The source stated its clock (its ready document)."""
        self.measurable: bool | None = None
        """Ages can be measured: True, False, or None until the first frame (or a stated clock)."""
        self.reason = ""

    def update(self, doc: Any) -> None:
        """The ``clock`` of a source's ready document (ignored when absent or malformed)."""
        if not isinstance(doc, dict):
            return
        try:
            stamp, wall, rate = int(doc["stamp_ns"]), int(doc["wall_ns"]), float(doc["rate"])
        except (KeyError, TypeError, ValueError):
            return
        if not (math.isfinite(rate) and rate >= 0.0):
            return
        self.stamp_ns, self.wall_ns, self.rate, self.stated = stamp, wall, rate, True
        self.measurable = rate > 0.0
        self.reason = "" if rate > 0.0 else "the source plays as fast as possible (rate 0): no real time"

    def release_ns(self, stamp_ns: int, now_ns: int) -> float | None:
        """The wall time the frame ``stamp_ns`` was released, or None when ages are not measured
        (the first call without a stated clock decides from ``now_ns``)."""
        if self.measurable is None:
            off = (now_ns - stamp_ns) * 1e-9
            self.measurable = -1.0 <= off <= IDENTITY_WINDOW_S
            if not self.measurable:
                self.reason = (f"the stamps are not wall-clock times ({off:+.1f} s from the wall clock at the first "
                               "frame, and the source states no clock)")
        if not self.measurable:
            return None
        if not self.stated:
            return float(stamp_ns)
        return self.wall_ns + (stamp_ns - self.stamp_ns) / self.rate

    def wall_delay_s(self, delay_s: float) -> float:
        """A delay in stamp time (a lag of frames) as wall time at the source's rate."""
        return delay_s / self.rate if self.stated and self.rate > 0 else delay_s


class AgeStats:
    """The ages at publish of one output: a bounded ring for the median and p99 (the newest
    ``capacity``), the maximum, and the count of late frames (age beyond ``stated_ms`` +
    ``late_ms``)."""

    def __init__(self, late_ms: float = LATE_MS_DEFAULT, capacity: int = _RING) -> None:
        self.late_ms = float(late_ms)
        self.stated_ms = 0.0
        self._ring = np.zeros(int(capacity))
        self.count = 0
        self.late = 0
        self.max_ms = 0.0

    def add(self, age_ms: float) -> bool:
        """Record one output's age; True when it is late."""
        self._ring[self.count % len(self._ring)] = age_ms
        self.count += 1
        if age_ms > self.max_ms:
            self.max_ms = age_ms
        late = age_ms > self.stated_ms + self.late_ms
        self.late += late
        return late

    def stats(self) -> dict[str, Any]:
        n = min(self.count, len(self._ring))
        v = self._ring[:n]
        return {"frames": self.count, "median_ms": round(float(np.median(v)), 3) if n else None,
                "p99_ms": round(float(np.percentile(v, 99)), 3) if n else None,
                "max_ms": round(self.max_ms, 3) if n else None, "stated_delay_ms": round(self.stated_ms, 3),
                "late_ms": self.late_ms, "frames_late": self.late}
