"""Per-frame timing of the graph's stages, for the latency figures of ``legfoot replay`` and the
benchmarks.

Every stage (source, filter, dynamics) marks, for each frame it publishes, the frame's stamp
(capture time, ns), the stamp of the newest input frame that the output needed (its *trigger*:
the same frame for the source; frame k + lag for the fixed-lag filter; frame k + 1 for the
dynamics node's central differences) and the time of the publish call on ``CLOCK_MONOTONIC``
(``time.monotonic_ns``), which all processes of one machine share. Joining two stages on the
stamps then gives

* the *processing latency* of a stage: its publish of frame k minus the source's publish of
  frame k's trigger (what the graph adds, excluding the configured lags), and
* the *end-to-end delay*: its publish of frame k minus the source's publish of frame k (lags
  included).

Memory is bounded: a ring of ``capacity`` frames (the newest kept).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

DEFAULT_CAPACITY = 1 << 18
"""262,144 frames: 4.4 min at 1000 Hz, 44 min at 100 Hz (6 MB)."""


class FrameClock:
    """A bounded ring of (stamp_ns, trigger_ns, monotonic_ns) per published frame."""

    def __init__(self, capacity: int = DEFAULT_CAPACITY) -> None:
        if capacity < 1:
            raise ValueError(f"capacity: expected >= 1 frames, got {capacity}")
        self._rows = np.zeros((int(capacity), 3), dtype=np.int64)
        self.count = 0
        """Frames marked since the start (the ring keeps the newest ``capacity``)."""

    def mark(self, stamp_ns: int, trigger_ns: int, t_ns: int | None = None) -> None:
        """Record that the frame ``stamp_ns`` (needing input up to ``trigger_ns``) is published now."""
        row = self._rows[self.count % len(self._rows)]
        row[0], row[1], row[2] = stamp_ns, trigger_ns, time.monotonic_ns() if t_ns is None else t_ns
        self.count += 1

    def rows(self) -> NDArray[np.int64]:
        """(n, 3) marks in publish order, the oldest first."""
        n, cap = self.count, len(self._rows)
        if n <= cap:
            return self._rows[:n].copy()
        i = n % cap
        return np.concatenate((self._rows[i:], self._rows[:i]))

    def save(self, path: Path | str) -> None:
        """Write the marks as a .npy file (columns stamp_ns, trigger_ns, monotonic_ns), whole or
        not at all (``files.atomic``); a failure (a full disk) is one line on stderr, not raised:
        the launcher then says the stage's marks are missing."""
        import io

        from legfoot_ros.files.atomic import say, write_bytes_atomic
        buf = io.BytesIO()
        np.save(buf, self.rows())
        try:
            write_bytes_atomic(Path(path), buf.getvalue())
        except OSError as exc:
            say(f"error: cannot write the timing marks {path}: {exc.strerror or exc}")


def load_marks(path: Path | str) -> NDArray[np.int64] | None:
    """The marks a stage saved, or None when the file is missing or unreadable."""
    try:
        rows = np.load(Path(path))
    except (OSError, ValueError):
        return None
    return rows if rows.ndim == 2 and rows.shape[1] == 3 else None


def _percentiles(ms: NDArray[np.float64]) -> dict[str, float | int | None]:
    if ms.size == 0:
        return {"frames": 0, "median_ms": None, "p99_ms": None, "max_ms": None}
    return {"frames": int(ms.size), "median_ms": round(float(np.median(ms)), 3),
            "p99_ms": round(float(np.percentile(ms, 99)), 3), "max_ms": round(float(ms.max()), 3)}


def _map_trigger(stage: NDArray[np.int64], upstream: NDArray[np.int64]) -> NDArray[np.int64]:
    """``stage`` with its triggers (frames of the upstream stage's output) replaced by the
    upstream stage's own triggers for those frames; rows without an upstream mark are dropped
    (a trigger 0, a frame flushed at the end of the stream, stays 0)."""
    order = np.argsort(upstream[:, 0], kind="stable")
    keys, trig = upstream[order, 0], upstream[order, 1]
    i = np.clip(np.searchsorted(keys, stage[:, 1]), 0, len(keys) - 1)
    ok = keys[i] == stage[:, 1]
    out = stage[ok].copy()
    out[:, 1] = np.where(out[:, 1] == 0, 0, trig[i[ok]])
    return out


def stage_latency(source: NDArray[np.int64], stage: NDArray[np.int64],
                  upstream: NDArray[np.int64] | None = None) -> dict[str, dict]:
    """Processing latency (from the trigger frame's source publish) and end-to-end delay (from
    the frame's own source publish) of ``stage`` against ``source``, ms: frames, median, p99, max.
    ``upstream``: the marks of the stage between (the filter), whose outputs are ``stage``'s
    inputs: the trigger then goes through it back to the source frame. Frames whose source mark
    is missing (played before a restart, or out of the ring) are left out, and so are frames a
    stage flushed at the end of the stream (trigger 0: in a live run they go out at the stop,
    seconds after their capture, which is no delay of the graph's).
    """
    if upstream is not None and upstream.size and stage.size:
        stage = _map_trigger(stage, upstream)
    if source.size == 0 or stage.size == 0:
        return {"processing": _percentiles(np.array([])), "end_to_end": _percentiles(np.array([]))}
    order = np.argsort(source[:, 0], kind="stable")
    keys, t_src = source[order, 0], source[order, 2]

    def lookup(stamps: NDArray[np.int64]) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:
        i = np.clip(np.searchsorted(keys, stamps), 0, len(keys) - 1)
        return keys[i] == stamps, t_src[i]

    ok_t, t_trigger = lookup(stage[:, 1])
    ok_s, t_own = lookup(stage[:, 0])
    ok_s &= stage[:, 1] != 0  # trigger 0: flushed at the end of the stream (a live stop), not by a new frame
    return {"processing": _percentiles((stage[ok_t, 2] - t_trigger[ok_t]) * 1e-6),
            "end_to_end": _percentiles((stage[ok_s, 2] - t_own[ok_s]) * 1e-6)}


def missing_frames(source_stamps: NDArray[np.int64], out_stamps: NDArray[np.int64],
                   period_ns: float) -> dict[str, object]:
    """Source frames with no output: how many, and as runs ``[first_s, last_s, frames]`` of
    capture time relative to the first source frame."""
    src = np.unique(source_stamps)
    missing = np.setdiff1d(src, np.unique(out_stamps))
    runs: list[list[float]] = []
    if missing.size:
        idx = np.searchsorted(src, missing)
        breaks = np.flatnonzero(np.diff(idx) > 1)
        for a, b in zip(np.r_[0, breaks + 1], np.r_[breaks, missing.size - 1]):
            runs.append([round((missing[a] - src[0]) * 1e-9, 4), round((missing[b] - src[0]) * 1e-9, 4),
                         int(b - a + 1)])
    return {"frames": int(missing.size), "runs": runs, "period_s": period_ns * 1e-9}
