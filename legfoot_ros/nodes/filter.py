"""``legfoot_filter``: streaming Butterworth smoothing of markers and force plates.

Subscribes ``/legfoot/markers`` and (``plates`` > 0) ``/legfoot/forceplates``, the plate cloud;
each camera frame (markers and plates of one stamp) goes through the leg processor's filter
stage, ``core.leg.FilterStage`` (3rd-order Butterworth; ``marker_cutoff_hz`` 6,
``force_cutoff_hz`` 16; the same screen of implausible values and the same restart at a step in
the frame stamps):

* ``mode`` ``fixed_lag``: zero-phase smoothing over a sliding window; the output for frame k is
  published when frame k + ``lag_frames`` has arrived (``lag_frames`` or ``lag_ms``; neither:
  ``core.leg.DEFAULT_LAG_MS``);
* ``mode`` ``causal``: one pass, its group delay compensated as the leg processor's causal stage
  does: the plates held back to the markers' group delay (``core.leg.causal_delays``), each
  output published for the frame that delay back (5 frames at 100 Hz, 6 Hz), so that its stamp
  is the capture time of the state it describes and markers and plates are of one instant.

Every input frame is published once, in order: at the end of a stream (a restart, or the
source's done) the fixed-lag smoother takes the newest frame as the signal's end and the causal
stage continues the inputs by their odd extension. Gap-aware: an occluded marker (NaN) or an
unloaded plate does not poison the state. The plates are filtered as the leg processor's filter
stage takes them (``core.leg.plate_filter_input``): force and free moment as measured, the COP
only where the vertical force reaches ``threshold_n`` (undefined, NaN, below it).
Publishes, stamped with the capture time of the frame they estimate, the plate cloud
``/legfoot/forceplates/filtered`` first (an unknown or unloaded plate's force as zero, its COP
NaN), then ``/legfoot/markers/filtered`` (so a consumer has the plates when the markers arrive).
Not in a graph by default (the dynamics node filters its own inputs): ``legfoot replay|live
--filter-in node`` adds it, for viewers and recordings of the filtered signals.
When the source says it is done (``/legfoot/source/done``) the filter flushes its last frames
and says so on ``/legfoot/filter/done`` (latched String JSON ``{"frames_in", "frames_out",
"source": ...}``), so the dynamics node knows how many frames to expect. ``timing_path``:
per-frame publish times (``_timing``). Once its subscriptions and publishers exist and its
kernels are warmed up it says so on ``/legfoot/filter/ready`` (latched JSON, ``wire.ready_text``).
Topic names and QoS: :mod:`legfoot_ros.wire`.
"""

from __future__ import annotations

import json
import time
from collections import deque
from typing import Any

import numpy as np
from rclpy.node import Node

from legfoot_ros import wire
from legfoot_ros.core.leg import FilteredFrame, FilterStage
from legfoot_ros.core.screen import FrameScreen
from legfoot_ros.wire.node_params import FILTER, FILTER_MODES, lag_given_once
from legfoot_ros.nodes import _qos
from legfoot_ros.nodes import messages as mm
from legfoot_ros.nodes._age import AgeStats, SourceClock
from legfoot_ros.nodes._framing import EndOfStream, FrameAssembler, FrameInputs, input_faults
from legfoot_ros.nodes._ready import Readiness
from legfoot_ros.nodes._run import TimersEndFirst, run_node
from legfoot_ros.nodes._timing import FrameClock
from legfoot_ros.nodes.params import TableParameters, node_kwargs

MODES = FILTER_MODES


class FilterNode(FrameInputs, TimersEndFirst, TableParameters, Node):
    """Streaming low-pass filter of the marker and force-plate frames. Keyword arguments: the
    parameters of ``node_params.FILTER`` (``mode="causal"``, ``plates=1``) and those of
    ``rclpy.node.Node`` (``context``, ``namespace``, ...)."""

    PARAMS = FILTER

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(wire.NODE_NAMES["filter"], **node_kwargs(FILTER, kwargs))
        self.declare_table()
        p = lambda n: self.get_parameter(n).value  # noqa: E731
        both = lag_given_once(p("lag_frames"), p("lag_ms"))
        if both:
            raise ValueError(both)
        self.mode, self.lag = p("mode"), int(p("lag_frames"))
        self.lag_ms = float(p("lag_ms"))
        self.source_clock = SourceClock()
        self.age = AgeStats(float(p("late_ms")))
        self.n_plates = int(p("plates"))
        self.threshold = float(p("threshold_n"))
        self.assembler = FrameAssembler(self.n_plates)
        self.stage: FilterStage | None = None
        """The filter stage, made once the stream's rate is known (the first frames)."""
        self._stamp_of: dict[int, int] = {}
        """The stage's input frame index -> its stamp (ns), until the frame is published."""
        self._first: list = []
        self._screen = FrameScreen()  # the counts before the stage exists (none: nothing screened yet)
        self.frames_in = self.frames_out = 0
        reliable = _qos.stream()  # keep last STREAM_DEPTH: a burst behind is caught up, not lost
        latched = _qos.latched()
        name = lambda t: _qos.wire_name(self, t)  # noqa: E731 - canonical topic -> the name on the wire
        self._subscribe_frames(name(wire.MARKERS_TOPIC), name(wire.FORCEPLATES_TOPIC) if self.n_plates else None,
                               reliable)
        self.create_subscription(mm.String, name(wire.SOURCE_DONE_TOPIC), self._on_done, latched)
        self.create_subscription(mm.String, name(wire.ready_topic("source")), self._on_source_ready, latched)
        self.flushed = False
        # outputs kept serialized, values rewritten in place per frame (messages.Serialized*)
        self._plates_cdr = mm.SerializedPlates(self.n_plates) if self.n_plates else None
        self._cloud_cdr: mm.SerializedCloud | None = None
        self.end = EndOfStream()
        self._last_recv = 0.0
        self.late_frames = 0
        self.malformed = 0
        self.malformed_by_topic: dict[str, int] = {}
        self.frames_failed: dict[str, int] = {}
        self.frames_dropped = 0
        """Frames the stage held when a frame failed (its stream reset): counted, not published."""
        self._n_markers: int | None = None
        self._recv: dict[int, int] = {}
        self._latency: deque[float] = deque(maxlen=100_000)
        self.create_timer(0.1, self._check_done)
        self.clock = FrameClock()
        self.pub_done = self.create_publisher(mm.String, name(wire.FILTER_DONE_TOPIC), latched)
        self.pub_diag = self.create_publisher(mm.DiagnosticArray, wire.DIAGNOSTICS_TOPIC, reliable)
        self.create_timer(1.0, self._diagnostics)
        self.pub_markers = self.create_publisher(mm.PointCloud2, name(wire.MARKERS_FILTERED_TOPIC), reliable)
        self.pub_plates = (self.create_publisher(mm.PointCloud2, name(wire.FORCEPLATES_FILTERED_TOPIC), reliable)
                           if self.n_plates else None)
        # its input is the source, which a launcher starts once the graph is ready: nothing to wait for
        self.readiness = Readiness(self, "filter", plates=self.n_plates, mode=self.mode, lag_frames=self.lag)
        self.readiness.warming_up()  # a launcher tells this from a dead node while the kernels load or compile
        from legfoot_ros.core.warm_up import filter_stream
        warm_up_s = filter_stream(self.lag, self.n_plates).seconds  # every per-frame kernel before the first frame
        self.get_logger().info(f"up: mode {self.mode}, lag {self.lag} frames, {self.n_plates} plates "
                               f"(kernels warmed up in {warm_up_s:.2f} s)")
        self.readiness.start(warm_up_s=round(warm_up_s, 3))

    def _on_source_ready(self, msg) -> None:
        try:
            self.source_clock.update(wire.parse_ready(msg.data).get("clock"))
        except wire.WireError:
            pass

    def _on_done(self, msg) -> None:
        self.end.announce(msg.data, time.monotonic())
        self._check_done()

    @property
    def screen(self) -> FrameScreen:
        """Counts, per kind, of the frames with a value removed (the filter stage's ``core.screen``)."""
        return self.stage.screen if self.stage is not None else self._screen

    @property
    def restarts(self) -> int:
        """Steps in the frame stamps after which the stream restarted (the stage's rule)."""
        return self.stage.restarts if self.stage is not None else 0

    def _check_done(self) -> None:
        """Once the source's last frame is in (or nothing came for 1 s after its done message):
        filter what is pending and end the stream (``FilterStage.flush``: the frames the stage
        still holds, their window ending with the trial, as offline), then say done."""
        if self.flushed or not self.end.due(self.frames_in, self._last_recv, time.monotonic()):
            return
        self.flushed = True
        self._process_batch(self.assembler.flush())
        if self.stage is not None:
            self._publish_all(self.stage.flush(), 0)  # trigger 0: the end of the stream
        self.pub_done.publish(mm.String(data=json.dumps({"frames_in": self.frames_in, "frames_out": self.frames_out,
                                                          "source": self.end.upstream})))
        self.get_logger().info(f"done: {self.frames_in} frames in, {self.frames_out} out")

    def _accept_markers(self, stamp: int, markers: np.ndarray) -> bool:
        """A decoded marker cloud (FrameInputs): counted and timed, or after the end refused."""
        self._last_recv = time.monotonic()
        if self.flushed:
            self.late_frames += 1  # after the end of the stream: counted, not filtered
            return False
        self.frames_in += 1
        self._recv[stamp] = time.monotonic_ns()
        if len(self._recv) > 256:
            self._recv.pop(next(iter(self._recv)))
        return True

    def _process_batch(self, frames: list) -> None:
        for f in frames:
            self._process(f)

    def _make_stage(self, n_markers: int, rate: float) -> None:
        p = lambda n: float(self.get_parameter(n).value)  # noqa: E731
        lag = ({"lag_frames": self.lag} if self.lag >= 0 else {"lag_ms": self.lag_ms} if self.lag_ms >= 0 else {})
        self.stage = FilterStage(n_markers, self.n_plates, rate_hz=rate, stage=self.mode,
                                 marker_cutoff_hz=p("marker_cutoff_hz"), force_cutoff_hz=p("force_cutoff_hz"),
                                 threshold_n=self.threshold, **lag)
        self.lag = self.stage.smoother_lag_frames  # the fixed-lag smoother's, in frames at the rate (causal: 0)
        # an output is the stage's delay behind the newest input (causal: the markers' group delay)
        self.age.stated_ms = 1e3 * self.source_clock.wall_delay_s(self.stage.lag_s)

    def _process(self, f) -> None:
        if self.stage is None:
            self._first.append(f)
            rate = float(self.get_parameter("rate_hz").value)
            if rate <= 0.0:
                if len(self._first) < 2:
                    return
                rate = 1e9 / (self._first[1].stamp_ns - self._first[0].stamp_ns)
            self._make_stage(f.markers.shape[0], rate)
            first, self._first = self._first, []
            for e in first:
                self._run(e)
            return
        self._run(f)

    def _run(self, f) -> None:
        stage = self.stage
        if f.markers.shape[0] != stage.n_markers:
            self._malformed("markers", f"{f.markers.shape[0]} points, the stream has {stage.n_markers}")
            return
        index = stage.frames_in
        self._stamp_of[index] = f.stamp_ns
        try:
            # a step in the stamps (frames lost, or the clock stepped) ends the stream there (step.ended), as in the
            # leg processor: the filters would bridge the step as one frame
            step = stage.push(1e-9 * f.stamp_ns, f.markers, f.plates_or_nan(self.n_plates))
        except Exception as exc:  # noqa: BLE001 - no frame may end the node: counted, logged, the stream restarts
            self.frames_failed[type(exc).__name__] = self.frames_failed.get(type(exc).__name__, 0) + 1
            if sum(self.frames_failed.values()) <= 10:
                self.get_logger().error(f"frame at {f.stamp_ns} ns not filtered ({type(exc).__name__}: {exc})")
            self._stamp_of.pop(index, None)  # counted in frames_failed
            self.frames_dropped += len(self._stamp_of)  # the frames pushed before it and not yet published
            self._stamp_of.clear()
            stage.reset()
            return
        self._publish_all(step.ended + step.frames, f.stamp_ns)

    def _publish_all(self, frames: list[FilteredFrame], trigger: int) -> None:
        """Publish the stage's outputs, each stamped with the capture time of the frame it describes;
        ``trigger``: the stamp of the input that completed them (0: the end of the stream)."""
        for out in frames:
            self._publish(self._stamp_of.pop(out.index), out.markers_m, out.plates, trigger)

    def _publish(self, stamp: int, mk: np.ndarray, plates: np.ndarray, trigger: int) -> None:
        if self._plates_cdr is not None:
            plates = plates.copy()
            wrench = plates[:, [0, 1, 2, 6, 7, 8]]
            plates[:, [0, 1, 2, 6, 7, 8]] = np.where(np.isfinite(wrench), wrench, 0.0)  # unknown, unloaded: zero
            self.pub_plates.publish(self._plates_cdr.encode(plates, stamp))
        if self._cloud_cdr is None or self._cloud_cdr.width != mk.shape[0]:
            self._cloud_cdr = mm.SerializedCloud(mk.shape[0])
        self.pub_markers.publish(self._cloud_cdr.encode(mk, stamp))
        self.clock.mark(stamp, trigger)
        if trigger in self._recv:
            self._latency.append(1e-6 * (time.monotonic_ns() - self._recv[trigger]))
        release = self.source_clock.release_ns(stamp, time.time_ns()) if trigger else None
        if release is not None:
            self.age.add(1e-6 * (time.time_ns() - release))
        self.frames_out += 1

    def stats(self) -> dict:
        return {"mode": self.mode, "lag_frames": self.lag,
                "delay_frames": None if self.stage is None else self.stage.delay_frames,
                "frames_in": self.frames_in, "frames_out": self.frames_out, "frames_dropped": self.frames_dropped,
                "incomplete_frames": self.assembler.incomplete, "messages_late": self.assembler.late,
                "frames_late": self.assembler.late_markers,
                "frames_after_done": self.late_frames, "done": self.flushed, "messages_malformed": self.malformed,
                "messages_malformed_by_topic": dict(self.malformed_by_topic), "frames_screened": dict(self.screen.counts),
                "frames_failed": dict(self.frames_failed), "stream_restarts": self.restarts,
                "marker_jumps": 0 if self.stage is None else self.stage.jumps,
                "age_at_publish": self.age.stats(), "age_not_measured_why": self.source_clock.reason,
                "latency_ms_median": float(np.median(self._latency)) if self._latency else None,
                "latency_ms_p99": float(np.percentile(self._latency, 99)) if self._latency else None}


    def _diagnostics(self) -> None:
        """1 Hz status: the input faults by kind (``input_faults``), level 1 (warn) when any."""
        s = self.stats()
        faults = input_faults(s)
        self.pub_diag.publish(mm.diagnostics_msg([{
            "name": "legfoot_filter", "level": 1 if faults else 0,
            "message": ", ".join(f"{k} {v}" for k, v in faults.items()) or "ok", "hardware_id": "legfoot_filter",
            "values": {k: str(v) for k, v in s.items()}}], self.get_clock().now().nanoseconds))


def main(args: list[str] | None = None) -> None:
    run_node(FilterNode, "legfoot_filter", args)


if __name__ == "__main__":
    main()
