"""``legfoot_dynamics``: joint angles, moments and internal reaction forces for every frame.

Subscribes (reliable; the labels latched): ``/legfoot/markers`` (or ``markers_topic``),
``/legfoot/markers/labels``, and with ``plates`` > 0 ``/legfoot/forceplates`` (every plate of a
camera frame in one cloud; + ``/filtered`` when ``filtered`` is true). Each camera frame (both
legs' markers and every plate of one stamp) goes through the leg processor
(``core.leg.LegProcessor``), the same one ``legfoot process`` runs over a whole trial: its
filter stage (``mode`` ``fixed_lag``, default, or ``causal``; ``prefiltered`` behind the filter
node), the plate-to-foot rule, the planted rule, the drivers and the inverse dynamics. The node
only wires topics to it.

Publishes (stamp = the frame's capture time): ``/legfoot/joint_states`` (JointState, reliable:
the seven DOF, position rad, velocity rad/s, effort N·m in the sense of position, the ROS
convention: ``conventions.joint_effort`` = -moment, results.csv keeping Winter's moment sign),
``/legfoot/joint_states/best_effort`` (best effort, keep last 1: the controller estimate, below),
``/legfoot/reactions`` (PointCloud2, one point per joint: mtp, midtarsal, talocalcaneal,
talocrural, at the joint centre, force of the proximal on the distal body, N, lab frame, and the
knee, force and moment of the thigh on the leg; ``wire.REACTION_CLOUD_FIELDS``; with
``reaction_topics`` true also one WrenchStamped per joint on ``/legfoot/reaction/<joint>``),
``/legfoot/segments`` (PoseArray of the six bodies), ``/legfoot/visualization`` (MarkerArray for
rviz2/Foxglove, lab frame: :mod:`.visualization`; at most ``visualization_rate_hz`` frames per
second of capture time, default 30, 0 = off; a frame without kinetics deletes the segments and
arrows), ``/diagnostics`` at 1 Hz (frames in/out,
frames without kinetics, gaps in the frame stamps, constraint residual, processing latency).
Every frame comes out as a joint state: a frame without kinetics (markers missing, a load that
no plate measured) has NaN efforts (and NaN positions/velocities where the markers were
missing); the reactions and segments are published only for frames with kinetics.

End of a replay: when the upstream stage says it is done (``/legfoot/filter/done``, or
``/legfoot/source/done`` when ``filtered`` is false; latched String JSON with its frame count),
the node waits until it has every announced frame (or 1 s without a new one: frames lost while
it was down), emits the frames its derivative stencil still holds (one-sided at the end, as
offline), logs ``done: ...``, writes ``summary_path`` and publishes its statistics on
``/legfoot/dynamics/done`` (latched). ``timing_path``: per-frame publish times (``_timing``).

Controllers: with ``controller`` true (default) a second leg processor (stage ``controller``: the
newest frame's pose and load, its velocities and accelerations from the causal filter; no
delay, core.leg) makes the estimate of each frame for ``/legfoot/joint_states/best_effort``,
before the recorded stream's work for that frame. When the
node is behind (several frames waiting: each callback drains both input subscriptions), it
estimates only the newest and counts the others as ``controller_skipped``; an estimate older than
``controller_max_age_ms`` at publish is not sent (``controller_stale``). Ages at publish (the
frame's release by its source to the publish, ``_age``): per output, median, p99, max and the
frames ``late`` (past the output's stated delay by more than ``late_ms``), in the summary and
on ``/diagnostics``. Every stamp is the capture time of the frame the values describe.

Names: the topics above are the canonical ones; on the wire they are under the node's namespace
(``-r __ns:=/subj1``: ``/subj1/markers``, ``/subj1/joint_states``; ``/legfoot`` without one).
``inputs_namespace`` reads the inputs from another namespace: a leg's node of a both-legs graph
runs in ``<ns>/right`` or ``<ns>/left`` and reads the graph's ``<ns>``.

Readiness: once its subscriptions exist and its kernels are warmed up, and (behind the filter
node, ``filtered`` true) once its marker and plate inputs hear a publisher, it says so on
``/legfoot/dynamics/ready`` (latched JSON, ``wire.ready_text``): a launcher starts the source
then. Topic names, QoS and the reported joints: :mod:`legfoot_ros.wire`.
"""

from __future__ import annotations

import json
import math
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.node import Node

from legfoot_ros import wire
from legfoot_ros.files.atomic import write_summary
from legfoot_ros.core.conventions import DOF_NAMES, REACTION_JOINTS, joint_effort
from legfoot_ros.core.guards import calibration_warnings
from legfoot_ros.core.leg import (DEFAULT_LAG_MS, QUALITY_IMPLAUSIBLE_INPUT, QUALITY_NOT_SOLVED, QUALITY_SETTLING,
                        QUALITY_SHARED_PLATE, LegOptions, LegProcessor)
from legfoot_ros.core.model import BODY_STRUCTURE, SLOTS
from legfoot_ros.wire.node_params import DYNAMICS, DYNAMICS_MODES, lag_given_once
from legfoot_ros.wire import reaction_topic
from legfoot_ros.nodes import _qos
from legfoot_ros.nodes import messages as mm
from legfoot_ros.nodes import visualization as viz
from legfoot_ros.nodes._age import AgeStats, SourceClock
from legfoot_ros.nodes._framing import EndOfStream, FrameAssembler, FrameInputs, input_faults
from legfoot_ros.nodes._ready import Readiness
from legfoot_ros.nodes._run import TimersEndFirst, run_node
from legfoot_ros.nodes._timing import FrameClock
from legfoot_ros.nodes.params import TableParameters, node_kwargs

_BODY_ORIGIN = [SLOTS.index(BODY_STRUCTURE[b][0]) for b in BODY_STRUCTURE]
_NAN7 = np.full(7, np.nan)
_NAN9 = np.full(9, np.nan)
_ZERO3 = np.zeros(3)
MODES = DYNAMICS_MODES
"""``prefiltered``: the markers and plates come filtered upstream (``markers_topic``/``filtered``)."""
_STAGE = {"fixed_lag": "fixed_lag", "causal": "causal", "prefiltered": "none"}
LABELS_GRACE_S = 5.0
"""How long the end of the stream waits for the labels of frames held without them, s."""


def subject_file(v: str) -> str:
    """The named check of ``subject`` (not a range): an existing file ('' when so)."""
    return "" if v and Path(v).is_file() else f"expected a subject.yaml file, got {v!r}"


class DynamicsNode(FrameInputs, TimersEndFirst, TableParameters, Node):
    """Per-frame inverse dynamics of one leg on the graph (see the module docstring). Keyword
    arguments: the parameters of ``node_params.DYNAMICS`` (``subject=path, plates=2``) and those
    of ``rclpy.node.Node`` (``context``, ``namespace``, ...)."""

    PARAMS = DYNAMICS

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(wire.NODE_NAMES["dynamics"], **node_kwargs(DYNAMICS, kwargs))
        self.declare_table({"subject": subject_file})
        self.add_post_set_parameters_callback(self._applied)
        p = lambda n: self.get_parameter(n).value  # noqa: E731
        both = lag_given_once(p("lag_frames"), p("lag_ms"))
        if both:
            raise ValueError(both)
        from legfoot_ros.outputs.process_outputs import read_subject
        self.calibration, _ = read_subject(Path(p("subject")))
        self.input_warnings = calibration_warnings(self.calibration, source=str(p("subject")))
        self.side = self.calibration.anthropometry.subject.side
        self.other = "left" if self.side == "right" else "right"
        self.n_plates = int(p("plates"))
        self.threshold_n = float(p("threshold_n"))
        self.mode = p("mode")
        self.lag = int(p("lag_frames"))
        self.lag_ms = float(p("lag_ms"))
        self.with_controller = bool(p("controller"))
        self.source_clock = SourceClock()
        self.source_rate_hz = 0.0
        """The frame rate the source states on its ready topic (``frame_rate_hz``), Hz; 0: none."""
        self.age = AgeStats(float(p("late_ms")))
        """Ages at publish of the recorded stream (joint states)."""
        self.controller_age = AgeStats(float(p("controller_max_age_ms")))
        """Ages at publish of the controller estimate (its stated delay is its lag; late = not sent)."""
        self.controller_max_age_ms = float(p("controller_max_age_ms"))
        self.controller: LegProcessor | None = None
        self.controller_published = self.controller_skipped = self.controller_stale = 0
        self.controller_failed: dict[str, int] = {}
        self._controller_stamps: dict[int, int] = {}
        self.rate_hz = float(p("rate_hz"))
        self.viz_rate = viz.RateLimiter(float(p("visualization_rate_hz")))
        self.viz_lifetime_s = viz.lifetime_s(self.viz_rate.rate_hz) if self.viz_rate.rate_hz > 0 else 0.0
        self.visualizations = 0
        self.processor: LegProcessor | None = None
        self.assembler = FrameAssembler(self.n_plates)
        self.labels: list[str] | None = None
        self.cols = self.other_cols = None
        self._first_stamps: list[int] = []
        self._early: list = []
        self.frames_in = self.frames_out = self.no_kinetics = self.gaps = self.no_labels = 0
        self._last_stamp: int | None = None
        self._last_recv = 0.0
        self._latency: deque[float] = deque(maxlen=100_000)
        self._residual = 0.0
        self._recv_time: dict[int, float] = {}
        self._pushed: dict[int, int] = {}
        self._peak = np.full(7, -np.inf)
        self.published = 0
        self.with_kinetics = 0
        self.clock = FrameClock()
        self._newest_stamp = 0
        self.expected_frames: int | None = None
        self.done = False
        self.end = EndOfStream()
        self.out_of_order = 0
        self.malformed = 0
        self.malformed_by_topic: dict[str, int] = {}
        self.frames_failed: dict[str, int] = {}
        self._held: deque = deque(maxlen=2000)  # frames that came before the labels
        self.plate_outlines: list | None = None

        reliable = _qos.stream()  # keep last STREAM_DEPTH: a burst behind is caught up, not lost
        latched = _qos.latched()
        fast = _qos.control()
        suffix = wire.FILTERED_SUFFIX if p("filtered") else ""
        topic = p("markers_topic") or (wire.MARKERS_TOPIC + suffix)
        inputs_ns = p("inputs_namespace") or None
        if inputs_ns is not None:
            inputs_ns = wire.check_namespace(inputs_ns)
        src = lambda t: _qos.wire_name(self, t, inputs_ns)  # noqa: E731 - the inputs' names on the wire
        out = lambda t: _qos.wire_name(self, t)  # noqa: E731 - the outputs': the node's own namespace
        self.create_subscription(mm.String, src(wire.MARKER_LABELS_TOPIC), self._on_labels, latched)
        self.create_subscription(mm.String, src(wire.ready_topic("source")), self._on_source_ready, latched)
        # serialized messages: the few fields are read from the CDR bytes (messages.*_from_raw)
        inputs = self._subscribe_frames(src(topic), src(wire.FORCEPLATES_TOPIC + suffix) if self.n_plates else None,
                                        reliable)
        self.pub_js = self.create_publisher(mm.JointState, out(wire.JOINT_STATES_TOPIC), reliable)
        self.pub_fast = self.create_publisher(mm.JointState, out(wire.JOINT_STATES_BEST_EFFORT_TOPIC), fast)
        self.pub_reactions = self.create_publisher(mm.PointCloud2, out(wire.REACTIONS_TOPIC), reliable)
        self.pub_reaction = {j: self.create_publisher(mm.WrenchStamped, out(reaction_topic(j)), reliable)
                             for j in wire.REACTION_JOINTS} if p("reaction_topics") else {}
        self.pub_segments = self.create_publisher(mm.PoseArray, out(wire.SEGMENTS_TOPIC), reliable)
        self.pub_viz = (self.create_publisher(mm.MarkerArray, out(wire.VISUALIZATION_TOPIC), reliable)
                        if self.viz_rate.rate_hz > 0 else None)
        # outputs kept serialized, values rewritten in place per frame (messages.Serialized*)
        self._js_cdr = mm.SerializedJointState(list(wire.REPORTED_JOINTS))
        self._reactions_cdr = mm.SerializedReactions()
        self._reaction_cdr = {j: mm.SerializedWrench() for j in self.pub_reaction}
        self._segments_cdr = mm.SerializedPoses(len(_BODY_ORIGIN))
        self.pub_diag = self.create_publisher(mm.DiagnosticArray, wire.DIAGNOSTICS_TOPIC, reliable)
        self.pub_done = self.create_publisher(mm.String, out(wire.DYNAMICS_DONE_TOPIC), latched)
        upstream = wire.FILTER_DONE_TOPIC if p("filtered") else wire.SOURCE_DONE_TOPIC
        self.create_subscription(mm.String, src(upstream), self._on_upstream_done, latched)
        self.create_timer(1.0, self._diagnostics)
        self.create_timer(0.1, self._check_done)
        # behind the filter node its inputs must hear the filter before a launcher starts the
        # source; straight from the source (filtered false) there is nothing to wait for
        self.readiness = Readiness(self, "dynamics", inputs if p("filtered") else None, side=self.side, mode=self.mode,
                                   plates=self.n_plates, markers_topic=topic)
        self.readiness.warming_up()  # a launcher tells this from a dead node while the kernels load or compile
        self.warm_up_s = self._warm_up()
        self.get_logger().info(f"up: {self.side} leg, mode {self.mode}, {self.n_plates} plates, markers on {src(topic)} "
                               f"(compiled kernels warmed up in {self.warm_up_s:.2f} s)")
        self.readiness.start(warm_up_s=round(self.warm_up_s, 3))

    def _warm_up(self) -> float:
        """Run every per-frame kernel once for each processor the node will run (its stage with its
        lag, and the controller estimate's; ``warm_up.leg_stream``: a throw-away processor over the
        subject standing in its calibration pose with a heel load on a plate with an outline, until
        frames are solved), so that no real frame waits for a kernel to load; returns the time it
        took, s."""
        from legfoot_ros.core.warm_up import leg_stream
        up = int(self.get_parameter("upstream_settle_frames").value)
        stages = [(_STAGE[self.mode], {"lag_frames": self.lag} if self.lag >= 0 else
                   {"lag_ms": self.lag_ms if self.lag_ms >= 0 else DEFAULT_LAG_MS})]
        if self.with_controller:  # as _make_processors makes them
            stages.append(("controller", {}))
        return sum(leg_stream(self.calibration, stage=stage, n_plates=self.n_plates,
                              upstream_settle_frames=None if up < 0 else up, **lag).seconds for stage, lag in stages)

    # ------------------------------------------------------------------ parameters
    def _applied(self, params) -> None:
        for prm in params:
            if prm.name == "threshold_n":  # takes effect from the next frame
                self.threshold_n = float(prm.value)
                if self.processor is not None:
                    self.processor.threshold_n = self.threshold_n

    # ------------------------------------------------------------------ inputs
    def _on_labels(self, msg) -> None:
        labels, _ = mm.labels_from_msg(msg)
        self.labels = labels
        outlines = wire.plate_outlines_of(msg.data)
        if outlines is not None:  # the plates' corners, for the plate-to-foot rule (as legfoot process has them)
            self.plate_outlines = (list(outlines) + [None] * self.n_plates)[:self.n_plates]
            if self.processor is not None:
                self.processor.set_plate_outlines(self.plate_outlines)
        self.cols = mm.protocol_columns(labels, self.side)
        self.other_cols = mm.protocol_columns(labels, self.other)
        held, self._held = list(self._held), deque(maxlen=self._held.maxlen)
        if held:
            self._process_batch(held)

    def _on_upstream_done(self, msg) -> None:
        self.end.announce(msg.data, time.monotonic())
        self._check_done()

    def _check_done(self) -> None:
        """Finish once every announced frame is in, or nothing came for 1 s (frames lost upstream)."""
        if self.done or not self.end.due(self.frames_in, self._last_recv, time.monotonic()):
            return
        if self._held and time.monotonic() - self._last_recv < LABELS_GRACE_S:
            return  # frames still wait for the labels (a latched topic discovered on its own)
        self.expected_frames = self.end.expected
        self.done = True
        rest = self.assembler.flush()
        if rest:
            self._process_batch(rest)
        if self.processor is not None:
            for out in self.processor.flush():
                self._publish_frame(out, 0)  # trigger 0: the end of the stream
        s = self.stats()
        path = self.get_parameter("summary_path").value
        if path:
            write_summary(path, s, self.get_name())
        self.pub_done.publish(mm.String(data=json.dumps(s)))
        self.get_logger().info(f"done: {self.frames_in} of {self.expected_frames} frames in, {self.frames_out} out, "
                               f"{self.with_kinetics} with kinetics")

    def _on_source_ready(self, msg) -> None:
        try:
            doc = wire.parse_ready(msg.data)
        except wire.WireError:
            return
        self.source_clock.update(doc.get("clock"))
        rate = doc.get("frame_rate_hz")
        if isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0:
            self.source_rate_hz = float(rate)

    def _accept_markers(self, stamp: int, markers: np.ndarray) -> bool:
        """A decoded marker cloud: counted, timed, checked against the labels (FrameInputs)."""
        self._last_recv = time.monotonic()
        if self.done:
            self.out_of_order += 1  # after the end of the stream: counted, not processed
            return False
        if self.labels is not None and markers.shape[0] != len(self.labels):
            self._malformed("markers", f"{markers.shape[0]} points for the {len(self.labels)} labels")
            return False
        self._recv_time[stamp] = time.perf_counter()
        if len(self._recv_time) > 256:
            self._recv_time.pop(next(iter(self._recv_time)))
        self.frames_in += 1
        return True

    def _process_batch(self, frames: list) -> None:
        """Frames completed by one callback, oldest first: the controller estimate of the newest
        (the others skipped for it), then every frame's recorded outputs."""
        ready = []
        for f in frames:
            ready += self._admit(f)
        if not ready:
            return
        if self.controller is not None:
            self._control(ready)
        for item in ready:
            self._run(item)

    def _leg(self, cloud: np.ndarray, cols) -> np.ndarray:
        out = np.full((13, 3), np.nan)
        if cols is not None:
            ok = cols >= 0
            out[ok] = cloud[cols[ok]]
        return out

    def _admit(self, f) -> list[tuple]:
        """The frames ready for the processors (held before the labels, collected until the
        rate is known): (stamp, own (13, 3), other (13, 3), plates (P, 9)) each."""
        if self.cols is None:  # no label list yet (its latched topic is discovered on its own): hold
            if len(self._held) == self._held.maxlen:
                self.no_labels += 1  # the oldest held frame is lost: counted
            self._held.append(f)
            return []
        if f.markers.shape[0] != len(self.labels or ()):  # held before the labels came, and not their cloud
            self._malformed("markers", f"{f.markers.shape[0]} points for the {len(self.labels or ())} labels")
            return []
        if self._last_stamp is not None and f.stamp_ns <= self._last_stamp:
            self.out_of_order += 1  # a stamp at or before the last one: counted, not processed
            return []
        item = (f.stamp_ns, self._leg(f.markers, self.cols), self._leg(f.markers, self.other_cols),
                f.plates_or_nan(self.n_plates))
        if self.processor is None:
            self._first_stamps.append(f.stamp_ns)
            self._early.append(item)
            stated = self.rate_hz or self.source_rate_hz  # the parameter, else the source's ready document
            if stated <= 0.0 and len(self._first_stamps) < 2:
                self._last_stamp = f.stamp_ns
                return []
            # the stamps only when no rate is stated: integer ns make 150 Hz 149.9999925 Hz
            rate = stated or 1e9 / (self._first_stamps[1] - self._first_stamps[0])
            self._make_processors(rate)
            early, self._early = self._early, []
            self._last_stamp = f.stamp_ns
            return early
        if f.stamp_ns - self._last_stamp > 1.5 * self.dt_ns:
            self.gaps += 1
        self._last_stamp = f.stamp_ns
        return [item]

    def _make_processors(self, rate: float) -> None:
        """The recorded stream's processor (``mode``, the lag in ms or frames at the stream's
        ``rate``) and the controller's (stage ``controller``: the newest frame at once)."""
        up = int(self.get_parameter("upstream_settle_frames").value)
        make = lambda stage, **lag: LegProcessor(  # noqa: E731
            self.calibration, rate_hz=rate, stage=stage, n_plates=self.n_plates, plate_outlines=self.plate_outlines,
            options=LegOptions(contact_threshold_n=self.threshold_n), upstream_settle_frames=None if up < 0 else up,
            **lag)
        self.processor = make(_STAGE[self.mode], **({"lag_frames": self.lag} if self.lag >= 0 else
                                                   {"lag_ms": self.lag_ms if self.lag_ms >= 0 else DEFAULT_LAG_MS}))
        self.lag = self.processor.lag_frames
        self.dt_ns = 1e9 / rate
        self.age.stated_ms = 1e3 * self.source_clock.wall_delay_s(self.processor.lag_s)
        if self.with_controller:
            self.controller = make("controller")
            self.controller_age.stated_ms = 1e3 * self.source_clock.wall_delay_s(self.controller.lag_s)

    def _control(self, ready: list[tuple]) -> None:
        """The controller estimate: every frame pushed (its rules advance), only the newest
        solved and published; the frames before it in the batch are counted as skipped."""
        proc = self.controller
        newest = None
        last = len(ready) - 1
        for i, (stamp, own, other, plates) in enumerate(ready):
            self._controller_stamps[proc.frames_in] = stamp
            if len(self._controller_stamps) > 64 + proc.lag_frames:
                self._controller_stamps.pop(next(iter(self._controller_stamps)))
            try:
                outs = proc.push_all(stamp * 1e-9, own, other, plates, solve=i == last)
            except Exception as exc:  # noqa: BLE001 - counted; the estimate restarts, the recorded stream goes on
                name = type(exc).__name__
                self.controller_failed[name] = self.controller_failed.get(name, 0) + 1
                proc.reset()
                continue
            if i < last:
                self.controller_skipped += len(outs)
            elif outs:
                self.controller_skipped += len(outs) - 1
                newest = outs[-1]
        if newest is None:
            return
        stamp = self._controller_stamps.get(newest.frame, int(round(newest.time_s * 1e9)))
        release = self.source_clock.release_ns(stamp, time.time_ns())
        if release is not None:
            age_ms = 1e-6 * (time.time_ns() - release)
            if age_ms > self.controller_max_age_ms:
                self.controller_stale += 1
                self.controller_age.add(age_ms)
                return
        js = self._js_cdr.encode(*self._joint_values(newest), stamp)
        self.pub_fast.publish(js)
        if release is not None:
            self.controller_age.add(1e-6 * (time.time_ns() - release))
        self.controller_published += 1

    def _run(self, item: tuple) -> None:
        try:
            self._step(item)
        except Exception as exc:  # noqa: BLE001 - no frame may end the node: counted, logged, the stream restarts
            self.frames_failed[type(exc).__name__] = self.frames_failed.get(type(exc).__name__, 0) + 1
            if sum(self.frames_failed.values()) <= 10:
                self.get_logger().error(f"frame at {item[0]} ns not processed ({type(exc).__name__}: {exc}); "
                                        "the stream restarts")
            self.processor.reset()

    def _step(self, item: tuple) -> None:
        stamp, own, other, plates = item
        self._pushed[self.processor.frames_in] = stamp  # frame index -> exact stamp
        if len(self._pushed) > 64 + self.processor.lag_frames:
            self._pushed.pop(next(iter(self._pushed)))
        self._newest_stamp = stamp
        for out in self.processor.push_all(stamp * 1e-9, own, other, plates):
            self._publish_frame(out, stamp)

    @staticmethod
    def _joint_values(out) -> tuple:
        r, drv = out.result, out.drivers
        return (_NAN7 if drv is None else out.joint_angles, _NAN7 if drv is None else drv.angular_velocity,
                _NAN7 if r is None else joint_effort(r.joint_moments))

    def _publish_frame(self, out, trigger_ns: int) -> None:
        """Publish one estimated frame (``trigger_ns``: the newest input it needed)."""
        self.frames_out += 1
        stamp = self._pushed.get(out.frame, int(round(out.time_s * 1e9)))
        r = out.result
        js = self._js_cdr.encode(*self._joint_values(out), stamp)
        self.pub_js.publish(js)
        if self.controller is None:
            self.pub_fast.publish(js)
        release = self.source_clock.release_ns(stamp, time.time_ns()) if trigger_ns else None
        if release is not None:  # (trigger 0: flushed at the end of the stream, not timed)
            self.age.add(1e-6 * (time.time_ns() - release))
        self.published += 1
        self.clock.mark(stamp, trigger_ns)
        t_in = self._recv_time.get(trigger_ns)
        if t_in is not None:
            self._latency.append(1e3 * (time.perf_counter() - t_in))
        if self.pub_viz is not None and self.viz_rate.due(stamp):
            self._visualize(out, stamp)
        if r is None:
            self.no_kinetics += 1
            return
        self.with_kinetics += 1
        self.pub_reactions.publish(self._reactions_cdr.encode(viz.joint_centres(r.q), r.reaction_forces, r.knee_force,
                                                              r.knee_moment, stamp))
        if self.pub_reaction:  # the per-joint wrenches, on request (reaction_topics)
            for j, name in enumerate(REACTION_JOINTS):
                self.pub_reaction[name].publish(self._reaction_cdr[name].encode(r.reaction_forces[j], _ZERO3, stamp))
            self.pub_reaction["knee"].publish(self._reaction_cdr["knee"].encode(r.knee_force, r.knee_moment, stamp))
        positions = r.q.reshape(-1, 3)[_BODY_ORIGIN]
        quat = self.processor.model.frame_quaternions(r.q)[:6]
        self.pub_segments.publish(self._segments_cdr.encode(positions, quat, stamp))
        self._residual = max(self._residual, r.residual)
        self._peak = np.fmax(self._peak, r.joint_moments)

    def _visualize(self, out, stamp: int) -> None:
        """Publish the frame's MarkerArray (after its joint states: off the controller's path)."""
        r = out.result
        load = np.asarray(out.foot_load, dtype=float)
        reactions = None if r is None else np.vstack([r.reaction_forces, r.knee_force])
        specs = viz.frame_markers(out.markers_m, q=None if r is None else r.q,
                                  cop_m=load[3:6] if out.contact else None, grf_n=load[:3] if out.contact else None,
                                  reaction_forces_n=reactions, lifetime=self.viz_lifetime_s)
        self.pub_viz.publish(mm.marker_array_cdr(specs, stamp))
        self.visualizations += 1

    # ------------------------------------------------------------------ reporting
    def stats(self) -> dict:
        """Counts and figures; latency_ms_*: this node's own time from receiving the markers of
        the newest frame an output needs to publishing that output, ms."""
        lat = np.array(self._latency) if self._latency else np.array([np.nan])
        return {"side": self.side, "mode": self.mode, "frames_in": self.frames_in, "frames_out": self.frames_out,
                "frames_without_kinetics": self.no_kinetics, "frames_shared_plate": 0 if self.processor is None else self.processor.counts[QUALITY_SHARED_PLATE],
                "frames_dropped_without_labels": self.no_labels, "frames_dropped_out_of_order": self.out_of_order,
                "messages_malformed": self.malformed, "messages_malformed_by_topic": dict(self.malformed_by_topic),
                "frames_failed": dict(self.frames_failed),
                "frames_screened": {} if self.processor is None else dict(self.processor.screen.counts),
                "frames_implausible": 0 if self.processor is None else self.processor.counts[QUALITY_IMPLAUSIBLE_INPUT],
                "frames_settling": 0 if self.processor is None else self.processor.counts[QUALITY_SETTLING],
                "frames_not_solved": 0 if self.processor is None else self.processor.counts[QUALITY_NOT_SOLVED],
                "stream_restarts": 0 if self.processor is None else self.processor.restarts,
                "marker_jumps": 0 if self.processor is None else self.processor.filter_stage.jumps,
                "stamp_gaps": self.gaps, "incomplete_frames": self.assembler.incomplete, "messages_late": self.assembler.late, "frames_late": self.assembler.late_markers,
                "max_constraint_residual": self._residual, "joint_states_published": self.published,
                "frames_with_kinetics": self.with_kinetics, "visualizations_published": self.visualizations,
                "peak_moments_nm": dict(zip(DOF_NAMES, [float(v) if np.isfinite(v) else None for v in self._peak])),
                "latency_ms_median": float(np.median(lat)), "latency_ms_p99": float(np.percentile(lat, 99)),
                "age_at_publish": self.age.stats(), "frames_late_published": self.age.late,
                "age_measured": bool(self.source_clock.measurable), "age_not_measured_why": self.source_clock.reason,
                "controller": None if self.controller is None else {
                    "lag_frames": self.controller.lag_frames, "published": self.controller_published,
                    "skipped": self.controller_skipped, "stale": self.controller_stale,
                    "failed": dict(self.controller_failed), "max_age_ms": self.controller_max_age_ms,
                    "age_at_publish": self.controller_age.stats()},
                "lag_frames": None if self.processor is None else self.processor.lag_frames,
                "lag_ms": None if self.processor is None else round(1e3 * self.processor.lag_s, 3),
                "done": self.done, "frames_expected": self.expected_frames,
                "warnings": [w.to_dict() for w in self.input_warnings]
                + ([] if self.processor is None else [w.to_dict() for w in self.processor.warnings()]),
                "frames_missing": None if self.expected_frames is None else max(self.expected_frames - self.frames_in, 0)}

    def _diagnostics(self) -> None:
        s = self.stats()
        faults = input_faults(s)
        statuses = [{
            "name": "legfoot_dynamics", "level": 0 if not faults else 1,
            "message": "ok" if not faults else ", ".join(f"{k} {v}" for k, v in faults.items()),
            "hardware_id": "legfoot_dynamics", "values": {k: str(v) for k, v in s.items() if k != "warnings"}}]
        if s["warnings"]:  # the leg processor's input findings, one status with a value per code
            statuses.append({"name": "legfoot_dynamics/input_warnings", "level": 1,
                             "message": ", ".join(w["code"] for w in s["warnings"]), "hardware_id": "legfoot_dynamics",
                             "values": {w["code"]: w["message"] for w in s["warnings"]}})
        self.pub_diag.publish(mm.diagnostics_msg(statuses, self.get_clock().now().nanoseconds))

def main(args: list[str] | None = None) -> None:
    run_node(DynamicsNode, "legfoot_dynamics", args)


if __name__ == "__main__":
    main()
