"""``legfoot_qtm_source``: live marker and force-plate frames from QTM on the graph.

Connects to Qualisys Track Manager's RT server (``qtm_host``:``qtm_port``) through
:class:`~legfoot_ros.qtm.client.QtmLiveThread` (asyncio client in a background thread,
reconnecting with exponential backoff) and publishes each frame from that thread as it arrives
(``handoff`` ``inline``: rclpy's publishers are thread-safe and a publish does not wait, so
neither loop blocks; ``queue``: frames go through a bounded queue to a thread of their own, one
thread wake-up more per frame, 0.3-0.5 ms on the 2-core VM). It publishes
what the replay source (``legfoot_marker_source``) publishes for a capture file, with the same
topics, types and QoS, so that the filter, dynamics and recorder nodes cannot tell them apart:

=========================================  =======================================================
``/legfoot/markers``                       PointCloud2 of both legs (every side of the marker map,
                                           labels ``right/M1`` .. ``left/M13``), one per camera frame
``/legfoot/markers/labels`` *latched*      String JSON ``{"labels": [...], "frame_id": "lab"}``
``/legfoot/forceplates``                   PointCloud2 of every plate of the camera frame (force N,
                                           COP m, free moment N·m; ``wire.PLATE_CLOUD_FIELDS``)
``/legfoot/forceplate<n>/wrench``          with ``plate_topics`` (or ``plate_samples`` all):
                                           WrenchStamped, ground on foot (N), free moment (N·m)
``/legfoot/forceplate<n>/cop``             with ``plate_topics``: PointStamped, the COP (m)
``/diagnostics``                           DiagnosticArray at 1 Hz: frames published, frames skipped
                                           (from QTM's frame numbers), frames not mapped, reconnects,
                                           connection state, label-map state
``/legfoot/source/done`` *latched*         String JSON at shutdown: ``marker_frames`` published
=========================================  =======================================================

Plates are numbered n = 1, 2, ... in QTM's order. The plate cloud carries, per plate and camera
frame, the samples of the frame's interval (midpoint to the
previous frame .. midpoint to the next) box-averaged as ``core.forceplates.resample_plate``
averages a file for the replay source (compiled for one frame: ``box_average_window``; QTM sends the samples of [t_k, t_k+1) with frame
k, so the average of frame k needs frames k-1 and k: no extra delay). ``plate_topics`` also
publishes each plate's averaged wrench and COP on topics of their own; ``plate_samples`` ``all``
publishes there every force sample with its own stamp instead (the cloud stays per frame).

Stamps: ``stamp_origin`` (s since the epoch) + QTM's frame timestamp (measurement clock), not the
arrival time; ``stamp_origin`` < 0 (default): the wall time at the first frame minus that frame's
timestamp (the first frame is stamped with its arrival time). When QTM restarts its measurement
(timestamps start again), or its timestamp steps back or stands still while frame numbers advance,
the origin advances so that stamps keep increasing by one frame period per frame number: no stamp
on the wire goes back (counted in ``stamp_rebases`` besides restarts). Duplicate and stray frame
numbers are dropped by the client and counted (``duplicates``, ``stepped_back``), as are protocol
errors and undecodable packets; the counts are in the done summary and ``/diagnostics``. A source
that never connected, or never got a frame, exits with status 1 and a line saying so.

Every frame QTM sent that the source did not publish is counted by cause in the summary's
``frames_not_published`` ({cause: n}, every cause listed): the client's
(``qtm.client.NOT_DELIVERED_CAUSES``: non-finite values, a 3D component of the wrong marker count,
undecodable packets, a stuck frame counter, frames beyond the pending queue) and the source's
(:data:`NOT_PUBLISHED_CAUSES`: a stamp outside [0, 2^31 s), a failure while publishing, a full
hand-over queue). These are losses of the run (``run.losses``: ``legfoot live`` exits 1 naming them).

Labels: the marker map (``markers``, shipped name or YAML path, required; ``static`` optional for
static-cluster markers) is applied to each frame with ``core.protocol.apply_marker_map`` — the
function the file path uses — checked once per label set; a label set the map does not fit is
reported (log, diagnostics) and its frames are not published until QTM sends a set that fits.
Connection losses, measurement restarts and label changes are logged and reported in
``/diagnostics``; the node stays alive.

``wait_for_subscribers`` N > 0: do not connect to QTM before N subscribers are matched on
``/legfoot/markers`` (then at most 5 s more for N on the other topics, ``plates`` plate topics
are created up front for that). On SIGINT/SIGTERM the node stops the client, publishes the
frames still queued and the done message, waits for it to be acknowledged, and exits.

Readiness: once its publishers exist the node says so on ``/legfoot/source/ready`` (latched
JSON, ``wire.ready_text``: ``plates`` = the ``plates`` topics created, ``plates_from``
``parameter``); on each connection it says it again with QTM's own plate count
(``plates_from`` ``qtm``, ``connected`` true), so a launcher can tell when QTM streams plates
the graph does not read. Topic names and QoS: :mod:`legfoot_ros.wire`.
Parameters are declared with descriptors and validated; a bad value is refused with a reason (at
start-up the node exits with status 2 and the reason on stderr).
"""

from __future__ import annotations

import json
import sys
import threading
import time
from typing import Any

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from legfoot_ros import wire
from legfoot_ros.files.atomic import write_summary
from legfoot_ros.wire.node_params import QTM_SOURCE
from legfoot_ros.wire import DIAGNOSTICS_TOPIC, LAB_FRAME, MARKER_LABELS_TOPIC, MARKERS_TOPIC, SOURCE_DONE_TOPIC, forceplate_topic
from legfoot_ros.nodes import _qos
from legfoot_ros.nodes import messages as mm
from legfoot_ros.nodes._ready import Readiness
from legfoot_ros.nodes._parent import launcher_gone, take_stop_signals
from legfoot_ros.nodes._run import TimersEndFirst, settle_after_start_up
from legfoot_ros.nodes._timing import FrameClock
from legfoot_ros.nodes.marker_source import SUBSCRIBER_GRACE_S, await_launcher, static_file
from legfoot_ros.nodes.params import TableParameters, node_kwargs

NODE_NAME = wire.NODE_NAMES["qtm_source"]
STAMP_LIMIT_NS = 2**31 * 10**9
"""Stamps the source can publish: [0, 2^31 s) since the epoch (``builtin_interfaces/Time``'s
``sec`` is an int32); a frame whose stamp falls outside is not published (``stamp_out_of_range``)."""
NOT_PUBLISHED_CAUSES = {
    "stamp_out_of_range": "origin + QTM's timestamp outside [0, 2^31 s) (a Time message's int32 seconds)",
    "failed": "an error while the frame was mapped or published (logged)",
    "queue_full": "the hand-over queue was full (handoff queue)",
}
"""The source's own causes in the summary's ``frames_not_published``, beside the QTM client's
(``qtm.client.NOT_DELIVERED_CAUSES``)."""


class QtmSourceError(ValueError):
    """The live source cannot start as asked (names the parameter, what was expected and what came)."""




def _host(v: str) -> str:
    """The named check of ``qtm_host``: not blank."""
    return "" if v.strip() else f"expected a host name or address, got {v!r}"


def _marker_map(v: str) -> str:
    """The named check of ``markers``: required."""
    return "" if v else "required: a marker map (shipped name such as legfoot_synthetic, or a YAML path)"


class LabelMapper:
    """Protocol marker positions of both legs from one QTM frame's labels
    (``core.protocol.FrameMarkerMap`` per side, built once per label set; raises
    ``MarkerMapError`` when the map does not fit the labels)."""

    def __init__(self, mmap: Any, sides: list[str], labels: tuple[str, ...], static: Any = None) -> None:
        from legfoot_ros.core.protocol import FrameMarkerMap
        self.labels = labels
        self._maps = [FrameMarkerMap(labels, mmap, side, static=static, source="QTM") for side in sides]

    def positions(self, positions_m: np.ndarray) -> np.ndarray:
        """(13 * sides, 3) protocol positions (m, lab frame) from the frame's (labels, 3) positions."""
        if len(self._maps) == 1:
            return self._maps[0].positions(positions_m)
        return np.concatenate([m.positions(positions_m) for m in self._maps])


class PlateAverager:
    """Box-averages one plate's samples onto camera frames as ``resample_plate`` does for a file
    (``core.forceplates.box_average_window``, one compiled call per frame):
    frame k's window is [midpoint to frame k-1, midpoint to frame k+1], fed by the samples QTM
    sent with frames k-1 and k."""

    def __init__(self, name: str, rate_hz: float, corners_m: np.ndarray) -> None:
        self.name, self.rate_hz, self.corners_m = name, rate_hz, np.asarray(corners_m, dtype=float)
        self._prev: Any = None
        self._prev_t: float | None = None

    def reset(self) -> None:
        self._prev, self._prev_t = None, None

    def frame(self, t_s: float, period_s: float, samples: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(force N, COP m, free moment N·m) of the frame at ``t_s`` (s, QTM's clock)."""
        from legfoot_ros.core.forceplates import box_average_window
        follows = self._prev_t is not None and abs(t_s - period_s - self._prev_t) < 0.5 * period_s
        prev_t = self._prev_t if follows else t_s - period_s
        parts = [p for p in ((self._prev if follows else None), samples) if p is not None and len(p.time_s)]
        self._prev, self._prev_t = samples, t_s
        out = np.full(9, np.nan)
        if parts:
            if len(parts) == 1:
                p = parts[0]
                t, f, c, m = p.time_s, p.force_n, p.cop_m, p.free_moment_nm
            else:
                a, b = parts
                t, f, c, m = (np.concatenate((a.time_s, b.time_s)), np.concatenate((a.force_n, b.force_n)),
                              np.concatenate((a.cop_m, b.cop_m)), np.concatenate((a.free_moment_nm, b.free_moment_nm)))
            # the window of box_average for the frame times (prev_t, t_s, t_s + period): midpoints
            box_average_window(t, f, c, m, 0.5 * (prev_t + t_s), 0.5 * (t_s + (t_s + period_s)), out)
        return out[0:3], out[3:6], out[6:9]


def _warm_up() -> None:
    """Run the per-frame code paths once (numba kernels of ``resample_plate`` loaded or compiled,
    the qtm-rt SDK imported) so that the first live frames are not held up by seconds of start-up
    work, which would queue frames and release them to the graph in a burst."""
    from types import SimpleNamespace

    import qtm_rt  # noqa: F401 - the SDK's modules, imported by the client only when it connects
    import qtm_rt.packet  # noqa: F401
    import qtm_rt.protocol  # noqa: F401

    from legfoot_ros.qtm import client as qtm_live  # noqa: F401
    av = PlateAverager("warm-up", 1000.0, np.array([[0.0, 0, 0], [0.5, 0, 0], [0.5, 0.5, 0], [0, 0.5, 0]]))
    for k in range(3):
        t = 0.01 * k + 0.001 * np.arange(10)
        force = np.tile([0.0, 0.0, 100.0], (10, 1))
        av.frame(0.01 * k, 0.01, SimpleNamespace(time_s=t, force_n=force, cop_m=np.full((10, 3), 0.2),
                                                 free_moment_nm=np.zeros((10, 3))))
    from legfoot_ros.core.forceplates import plate_records_to_lab
    records = np.frombuffer(np.ones((4, 9), dtype="<f4").tobytes(), dtype="<f4").reshape(4, 9)  # read-only, as a packet's
    plate_records_to_lab(records, 1e-3, np.eye(3), np.zeros(3), True, -1.0, np.eye(3), 20.0,
                         *(np.empty((4, 3)) for _ in range(4)))
    # the label mapping of every frame (kernels.streaming.protocol_frame): the shipped synthetic map on its own
    # labels, since QTM's come only with the stream; the kernel's argument types do not depend on the map
    from legfoot_ros.files.marker_maps import load_marker_map
    labels = tuple(f"{prefix}_{m}" for prefix in ("R", "L") for m in mm.PROTOCOL_MARKERS)
    LabelMapper(load_marker_map("legfoot_synthetic"), ["right", "left"], labels).positions(np.zeros((len(labels), 3)))
    mm.SerializedCloud(2).encode(np.zeros((2, 3)), 0)
    mm.SerializedWrench().encode(np.zeros(3), np.zeros(3), 0)
    mm.SerializedPoint().encode(np.zeros(3), 0)


class QtmSourceNode(TimersEndFirst, TableParameters, Node):
    """Publishes QTM's live stream as the replay source publishes a file (module docstring).
    Keyword arguments: the parameters of ``node_params.QTM_SOURCE`` and those of
    ``rclpy.node.Node``."""

    PARAMS = QTM_SOURCE

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs(QTM_SOURCE, kwargs))
        self.declare_table({"qtm_host": _host, "markers": _marker_map, "static": static_file})
        g = lambda name: self.get_parameter(name).value  # noqa: E731
        self.host, self.port = str(g("qtm_host")), int(g("qtm_port"))
        self.plate_mode = str(g("plate_samples"))
        self.plate_topics = bool(g("plate_topics")) or self.plate_mode == "all"
        self.wait_for = int(g("wait_for_subscribers"))
        self._origin_param = float(g("stamp_origin"))
        self._load_map(str(g("markers")), str(g("static")))
        self.depth = int(g("qos_depth"))
        self._queue_size = int(g("queue_size"))
        self.handoff = str(g("handoff"))
        self.frames_failed = 0
        self.launcher_wait_s: float | None = None
        """How long the connection waited for the launcher's watch to listen (``await_launcher``), s."""
        self.stamps_out_of_range = 0
        wrench_t, point_t = mm.message_class(wire.WRENCH_STAMPED), mm.message_class(wire.POINT_STAMPED)
        self._wrench_t, self._point_t = wrench_t, point_t
        self._pubs: dict[str, Any] = {MARKERS_TOPIC: self.create_publisher(
            mm.message_class(wire.POINT_CLOUD2), _qos.wire_name(self, MARKERS_TOPIC), _qos.stream(self.depth))}
        self._plates_cdr: mm.SerializedPlates | None = None
        if int(g("plates")) > 0:
            self._plates_pub()
        for n in range(1, int(g("plates")) + 1):
            self._plate_pubs(n)
        self._labels_pub = self.create_publisher(String, _qos.wire_name(self, MARKER_LABELS_TOPIC), _qos.latched())
        self._diag_pub = self.create_publisher(mm.message_class(wire.DIAGNOSTIC_ARRAY), DIAGNOSTICS_TOPIC,
                                               _qos.stream(self.depth))
        self._done_pub = self.create_publisher(String, _qos.wire_name(self, SOURCE_DONE_TOPIC), _qos.latched())
        self._labels_pub.publish(mm.labels_msg(self.protocol_labels, LAB_FRAME))

        # stamps are QTM's timestamps on an origin taken from the wall clock at the first frame: capture
        # times on the wall clock, the stages' ages at publish measured from them as they are (_age)
        clock = {"stamp_ns": 0, "wall_ns": 0, "rate": 1.0} if self._origin_param < 0 else None
        self.readiness = Readiness(self, "source", clock=clock, qtm=f"{self.host}:{self.port}", plates=int(g("plates")),
                                   plates_loaded=None, plates_from="parameter", connected=False)
        self.readiness.warming_up()  # a launcher tells this from a dead node while the kernels load or compile
        _warm_up()
        self.clock = FrameClock()
        # outputs kept serialized, values rewritten in place per frame (messages.Serialized*)
        self._cloud_cdr: mm.SerializedCloud | None = None
        self._plate_cdrs: dict[int, tuple[mm.SerializedWrench, mm.SerializedPoint]] = {}
        self.counts: dict[str, int] = {}
        self.frames_received = 0
        self.frames_published = 0
        self.frames_skipped = 0
        self.frames_unmapped = 0
        self.restarts = 0
        self.label_changes = 0
        self.connections = 0
        self.connection_losses = 0
        self.stamp_rebases = 0
        self.connect_failures = 0
        self.last_connect_error = ""
        self.connection_state = "not connected"
        self.label_state = "no labels yet"
        self.skips: list[dict] = []
        self.events: list[str] = []
        self.finished = False
        self._mapper: LabelMapper | None = None
        self._mapper_error = ""
        self._mapper_labels: tuple[str, ...] | None = None
        self._last_fn: int | None = None
        self._last_measurement: int | None = None
        self._origin_ns: int | None = None
        self._offset_ns = 0
        self._last_rel_ns: int | None = None
        self._period_s = 0.0
        self._averagers: dict[int, PlateAverager] = {}
        self._last_diag = (time.monotonic(), 0)
        self._t_first: float | None = None
        self._stop = threading.Event()
        self.live = None
        self.create_timer(1.0, self._publish_diagnostics)
        # logged before the bridge thread starts: rclpy's first log call looks up every module's
        # file (0.2 s here), which would otherwise hold back the first frames
        self.get_logger().info(f"up: QTM at {self.host}:{self.port}, marker map {self.mmap.name!r} "
                               f"(sides {self.sides}), plates {self.plate_mode}"
                               + (f", waiting for {self.wait_for} subscriber(s)" if self.wait_for else ""))
        self.readiness.start()
        self._thread = threading.Thread(target=self._run_guarded, name="legfoot_qtm_source", daemon=True)
        self._thread.start()

    def _load_map(self, markers: str, static: str) -> None:
        from legfoot_ros.files.marker_maps import load_marker_map
        from legfoot_ros.files.trials import read_trial
        try:
            self.mmap = load_marker_map(markers)
            self.static = read_trial(static).markers if static else None
        except (ValueError, OSError) as exc:
            raise QtmSourceError(f"markers/static: expected a marker map and an optional static trial, got "
                                 f"{markers!r}, {static!r}: {exc}") from exc
        self.sides = [s for s in ("right", "left") if s in self.mmap.sides]
        if not self.sides:
            raise QtmSourceError(f"markers: expected a map with a right or left side, got {sorted(self.mmap.sides)}")
        self.protocol_labels = mm.leg_labels(self.sides)

    def _plates_pub(self) -> None:
        if wire.FORCEPLATES_TOPIC not in self._pubs:
            self._pubs[wire.FORCEPLATES_TOPIC] = self.create_publisher(
                mm.message_class(wire.POINT_CLOUD2), _qos.wire_name(self, wire.FORCEPLATES_TOPIC),
                _qos.stream(self.depth))

    def _plate_pubs(self, n: int) -> None:
        if not self.plate_topics:
            return
        for kind, cls in (("wrench", self._wrench_t), ("cop", self._point_t)):
            topic = forceplate_topic(n, kind)
            if topic not in self._pubs:
                self._pubs[topic] = self.create_publisher(cls, _qos.wire_name(self, topic), _qos.stream(self.depth))

    # -- the bridge thread
    def _run_guarded(self) -> None:
        try:
            self._run()
        except Exception as exc:  # noqa: BLE001 - report, never hang
            if not self._stop.is_set():
                self.get_logger().error(f"live source failed: {type(exc).__name__}: {exc}")
                self.connection_state = f"failed: {exc}"

    def _wait_for_subscribers(self) -> None:
        if self.wait_for <= 0:
            return
        markers = self._pubs[MARKERS_TOPIC]
        while not self._stop.is_set() and markers.get_subscription_count() < self.wait_for:
            time.sleep(0.01)
        deadline = time.monotonic() + SUBSCRIBER_GRACE_S
        while not self._stop.is_set() and time.monotonic() < deadline and any(
                p.get_subscription_count() < self.wait_for for p in [*self._pubs.values(), self._labels_pub]):
            time.sleep(0.01)

    def _run(self) -> None:
        from legfoot_ros.qtm.client import QtmLiveThread
        self._wait_for_subscribers()
        self.launcher_wait_s = await_launcher(self, self.readiness, self._stop)
        if self._stop.is_set():
            return
        self.connection_state = "connecting"
        inline = self.handoff == "inline"
        self.live = QtmLiveThread(self.host, self.port, queue_size=self._queue_size,
                                  on_frame=self._handle_inline if inline else None).start()
        while not self._stop.is_set():
            if inline:
                self._stop.wait(0.05)
                self._handle_statuses()
                continue
            frame = self.live.get(0.05)
            self._handle_statuses()
            if frame is not None:
                self._handle_inline(frame)

    def _handle_inline(self, frame: Any) -> None:
        """``_handle`` guarded (in the QTM client's thread, or the queue's): an error is logged and
        counted (the frame is lost, ``frames_failed``), never raised into the client or the thread."""
        try:
            self._handle(frame)
        except Exception as exc:  # noqa: BLE001 - the client's loop must go on
            self.frames_failed += 1
            if self.frames_failed <= 10:
                self.get_logger().error(f"frame {frame.frame_number} not published: {type(exc).__name__}: {exc}")

    def drain(self) -> None:
        """Stop the QTM client and publish what it still had queued (call after the thread ended)."""
        if self.live is None:
            return
        self.live.stop()
        self._handle_statuses()
        for frame in self.live.drain():
            self._handle_inline(frame)

    def _handle_statuses(self) -> None:
        from legfoot_ros.qtm import client as q
        assert self.live is not None
        log = self.get_logger()
        for st in self.live.statuses():
            if isinstance(st, q.Connected):
                self.connections += 1
                self.connection_state = "connected"
                if st.parameters is not None:  # QTM's own plate count (what the stream carries)
                    self.readiness.set(plates=len(st.parameters.plates), plates_from="qtm", connected=True,
                                       frame_rate_hz=st.parameters.camera_rate_hz or None)
                    # the plates' outlines in the lab frame for the plate-to-foot rule, on the latched labels
                    self._labels_pub.publish(mm.labels_msg(self.protocol_labels, LAB_FRAME,
                                                           [p.corners_m.tolist() for p in st.parameters.plates]))
                log.info(st.message if self.connections == 1 else f"reconnected ({self.connections - 1}): {st.message}")
            elif isinstance(st, q.ConnectFailed):
                self.connect_failures += 1
                self.last_connect_error = st.reason
                self.connection_state = f"connect failed (attempt {st.attempt}): {st.reason}"
                if st.attempt == 1 or st.attempt % 10 == 0:
                    log.warning(st.message)
            elif isinstance(st, q.ConnectionLost):
                self.connection_losses += 1
                self.connection_state = "connection lost, reconnecting"
                log.warning(st.message)
            elif isinstance(st, q.MeasurementRestarted):
                log.warning(f"{st.message}; stamps continue after the last frame")
            elif isinstance(st, (q.LabelsChanged, q.ProtocolError, q.FrameDropped, q.TimestampSteppedBack)):
                log.warning(st.message)
            elif isinstance(st, (q.FramesSkipped, q.Stalled, q.MeasurementStopped, q.MeasurementStarted)):
                log.info(st.message)
            elif isinstance(st, q.QtmEventReceived):
                log.debug(st.message)
            else:
                log.warning(st.message)
            if not isinstance(st, q.QtmEventReceived):
                self.events.append(st.message)
                del self.events[:-50]

    def _mapper_for(self, labels: tuple[str, ...]) -> LabelMapper | None:
        from legfoot_ros.core.protocol import MarkerMapError
        if self._mapper is not None and self._mapper.labels == labels:
            return self._mapper
        if self._mapper is None and self._mapper_error and self._mapper_labels == labels:
            return None
        self._mapper_labels = labels
        if self.label_state != "no labels yet":
            self.label_changes += 1
        try:
            self._mapper = LabelMapper(self.mmap, self.sides, labels, self.static)
            self._mapper_error = ""
            self.label_state = f"mapped: {len(labels)} QTM labels onto {len(self.protocol_labels)} protocol markers"
            self.get_logger().info(self.label_state)
        except MarkerMapError as exc:
            self._mapper = None
            self._mapper_error = str(exc)
            self.label_state = f"does not fit: {exc}"
            self.get_logger().error(f"QTM's {len(labels)} labels do not fit the marker map; frames are not "
                                    f"published until they do: {exc}")
        return self._mapper

    def _publish(self, topic: str, msg: Any) -> None:
        self._pubs[topic].publish(msg)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _handle(self, frame: Any) -> None:
        """Map and publish one LiveFrame (positions m, plates ground on foot, lab frame)."""
        self.frames_received += 1
        params = self.live.parameters if self.live is not None else None
        if params is not None and params.camera_rate_hz > 0:
            self._period_s = 1.0 / params.camera_rate_hz
        # skipped frames from QTM's frame numbers (within one measurement; queue drops included)
        new_measurement = self._last_measurement is not None and frame.measurement != self._last_measurement
        if self._last_fn is not None and not new_measurement and frame.frame_number > self._last_fn + 1:
            gap = frame.frame_number - self._last_fn - 1
            self.frames_skipped += gap
            self.skips.append({"after_frame": self._last_fn, "next_frame": frame.frame_number, "frames": gap})
            for av in self._averagers.values():
                av.reset()
        ts_ns = mm.seconds_to_ns(frame.timestamp_s)
        if self._origin_ns is None:
            self._origin_ns = (time.time_ns() - ts_ns if self._origin_param < 0
                               else mm.seconds_to_ns(self._origin_param))
        if new_measurement:
            self.restarts += 1
            for av in self._averagers.values():
                av.reset()
        if self._last_rel_ns is not None and (new_measurement or self._offset_ns + ts_ns <= self._last_rel_ns):
            # QTM's clock started again or stepped back: stamps go on from the last one, a period per frame
            # number (1 at a restart), so that no stamp on the wire goes back
            frames_after = (1 if new_measurement or self._last_fn is None
                            else max(1, frame.frame_number - self._last_fn))
            self._offset_ns = self._last_rel_ns + frames_after * mm.seconds_to_ns(self._period_s) - ts_ns
            if not new_measurement:
                self.stamp_rebases += 1
        self._last_fn, self._last_measurement = frame.frame_number, frame.measurement
        mapper = self._mapper_for(tuple(frame.labels))
        if mapper is None:
            self.frames_unmapped += 1
            return
        positions = mapper.positions(np.asarray(frame.positions_m, dtype=float))
        rel_ns = self._offset_ns + ts_ns
        stamp = self._origin_ns + rel_ns
        last_sample_s = max((float(ps.time_s[-1]) for ps in frame.plates if len(ps.time_s)), default=frame.timestamp_s)
        if not (0 <= stamp and self._origin_ns + self._offset_ns + mm.seconds_to_ns(last_sample_s) < STAMP_LIMIT_NS):
            self.stamps_out_of_range += 1
            if self.stamps_out_of_range <= 10 or self.stamps_out_of_range % 100 == 0:
                self.get_logger().error(
                    f"frame {frame.frame_number} not published: expected a stamp in [0, 2^31 s) since the epoch, got "
                    f"{stamp / 1e9:.3f} s (origin + QTM's timestamp {frame.timestamp_s:.6f} s) "
                    f"({self.stamps_out_of_range} so far)")
            return
        self._last_rel_ns = rel_ns
        if self._cloud_cdr is None or self._cloud_cdr.width != positions.shape[0]:
            self._cloud_cdr = mm.SerializedCloud(positions.shape[0])
        # serialized messages rewritten per frame (the bytes are copies: safe to publish)
        messages: list[tuple[str, Any]] = [(MARKERS_TOPIC, self._cloud_cdr.encode(positions, stamp))]
        plates = params.plates if params is not None else ()
        n_plates = len(frame.plates)
        if n_plates:
            self._plates_pub()
            if self._plates_cdr is None or self._plates_cdr.width != n_plates:
                self._plates_cdr = mm.SerializedPlates(n_plates)
                self._frame_plates = np.full((n_plates, 9), np.nan)
        for n, ps in enumerate(frame.plates, start=1):
            if self.plate_topics and forceplate_topic(n, "wrench") not in self._pubs:
                self._plate_pubs(n)
            av = self._averagers.get(n)
            if av is None:
                setup = plates[n - 1] if n - 1 < len(plates) else None
                rate = setup.rate_hz if setup is not None else 1.0
                corners = setup.corners_m if setup is not None else np.eye(4, 3)
                av = self._averagers[n] = PlateAverager(ps.name, rate, corners)
            f, c, m = av.frame(frame.timestamp_s, self._period_s or 0.01, ps)
            row = self._frame_plates[n - 1]
            row[0:3], row[3:6], row[6:9] = f, c, m
            if self.plate_mode == "frame" and self.plate_topics:
                if n not in self._plate_cdrs:
                    self._plate_cdrs[n] = (mm.SerializedWrench(), mm.SerializedPoint())
                w_cdr, c_cdr = self._plate_cdrs[n]
                messages.append((forceplate_topic(n, "wrench"), w_cdr.encode(f, m, stamp)))
                messages.append((forceplate_topic(n, "cop"), c_cdr.encode(c, stamp)))
            elif self.plate_mode == "all":
                for i in range(len(ps.time_s)):
                    s = self._origin_ns + self._offset_ns + mm.seconds_to_ns(ps.time_s[i])
                    messages.append((forceplate_topic(n, "wrench"),
                                     mm.wrench_msg(ps.force_n[i], ps.free_moment_nm[i], s)))
                    messages.append((forceplate_topic(n, "cop"), mm.point_msg(ps.cop_m[i], s)))
        if n_plates:
            messages.insert(1, (wire.FORCEPLATES_TOPIC, self._plates_cdr.encode(self._frame_plates, stamp)))
        t_ns = time.monotonic_ns()
        for topic, msg in messages:
            self._publish(topic, msg)
        self.clock.mark(stamp, stamp, t_ns)
        self.frames_published += 1
        if self._t_first is None:
            self._t_first = time.monotonic()

    # -- diagnostics and the end
    def frames_not_published(self) -> dict[str, int]:
        """Frames QTM sent that the source did not publish, by cause: the client's
        (``NOT_DELIVERED_CAUSES``) and the source's (``NOT_PUBLISHED_CAUSES``), every cause
        listed. Losses of the run (``run.losses``). Not among them: duplicates (their frame was
        published), strays and frame numbers QTM skipped (``frames_skipped``), label sets the map
        does not fit (``frames_unmapped``)."""
        from legfoot_ros.qtm.client import NOT_DELIVERED_CAUSES
        stats = self.live.stats if self.live is not None else None
        got = dict(stats.not_delivered) if stats is not None else {}
        out = {cause: int(got.get(cause, 0)) for cause in NOT_DELIVERED_CAUSES}
        out.update({"stamp_out_of_range": self.stamps_out_of_range, "failed": self.frames_failed,
                    "queue_full": stats.queue_dropped if stats is not None else 0})
        return out

    def summary(self) -> dict:
        stats = self.live.stats if self.live is not None else None
        return {"node": self.get_name(), "qtm": f"{self.host}:{self.port}", "marker_frames": self.frames_published,
                "launcher_wait_s": self.launcher_wait_s,
                "frames_not_published": self.frames_not_published(),
                "frames_received": self.frames_received, "frames_skipped": self.frames_skipped,
                "frames_failed": self.frames_failed,
                "skips": self.skips[:100], "frames_unmapped": self.frames_unmapped,
                "connections": self.connections, "reconnects": max(self.connections - 1, 0),
                "connection_losses": self.connection_losses, "measurement_restarts": self.restarts,
                "connect_failures": self.connect_failures, "last_connect_error": self.last_connect_error,
                "label_changes": self.label_changes, "queue_dropped": stats.queue_dropped if stats else 0,
                "adapter_frames_skipped": stats.frames_skipped if stats else 0,
                "duplicates": stats.duplicates if stats else 0, "stepped_back": stats.stepped_back if stats else 0,
                "timestamps_back": stats.timestamps_back if stats else 0, "stamp_rebases": self.stamp_rebases,
                "protocol_errors": stats.protocol_errors if stats else 0,
                "packets_malformed": stats.packets_malformed if stats else 0,
                "internal_errors": stats.internal_errors if stats else 0,
                "packets_refused": stats.packets_refused if stats else 0,
                "silent_streams": stats.silent_streams if stats else 0,
                "last_frame_number": self._last_fn, "published": dict(self.counts),
                "connection_state": self.connection_state, "label_map": self.label_state,
                "wall_s": round(time.monotonic() - self._t_first, 4) if self._t_first else 0.0}

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        t_prev, n_prev = self._last_diag
        fps = (self.frames_published - n_prev) / (now - t_prev) if now > t_prev else 0.0
        self._last_diag = (now, self.frames_published)
        s = self.summary()
        bad_map = self._mapper_error != ""
        not_published = sum(s["frames_not_published"].values())
        anomalies = self.frames_skipped + not_published + sum(
            s[k] for k in ("duplicates", "stepped_back", "timestamps_back", "protocol_errors", "packets_malformed",
                           "silent_streams"))
        level = 2 if bad_map or self.connection_state.startswith("failed") else (
            0 if self.connection_state == "connected" and not anomalies else 1)
        values = {k: str(s[k]) for k in ("marker_frames", "frames_received", "frames_skipped", "frames_unmapped",
                                         "reconnects", "connection_losses", "measurement_restarts",
                                         "label_changes", "queue_dropped", "last_frame_number", "duplicates",
                                         "stepped_back", "timestamps_back", "stamp_rebases", "protocol_errors",
                                         "packets_malformed")}
        values.update({"frames_published": str(self.frames_published), "connection": self.connection_state,
                       "frames_not_published": str(not_published),
                       **{f"not_published_{k}": str(v) for k, v in s["frames_not_published"].items() if v},
                       "label_map": self.label_state, "rate_achieved_fps": f"{fps:.1f}",
                       "last_event": self.events[-1] if self.events else ""})
        status = {"name": f"{self.get_name()}: live", "level": level, "hardware_id": NODE_NAME,
                  "message": f"{self.connection_state}; label map {self.label_state}", "values": values}
        try:
            self._diag_pub.publish(mm.diagnostics_msg([status], time.time_ns()))
        except Exception:  # noqa: BLE001 - shutting down
            pass

    def finish(self) -> None:
        """Stop, publish what is queued, the done message and the last diagnostics; wait for acks."""
        self.stop()
        self.drain()
        self.connection_state = "stopped"
        s = self.summary()
        text = json.dumps(s)
        path = str(self.get_parameter("summary_path").value)
        if path:
            write_summary(path, s, self.get_name())
        self._done_pub.publish(String(data=text))
        self._publish_diagnostics()
        self.get_logger().info(f"done: {self.frames_published} marker frames, {self.frames_skipped} skipped, "
                               f"{s['reconnects']} reconnects")
        for pub in [*self._pubs.values(), self._done_pub]:
            pub.wait_for_all_acked(Duration(seconds=5.0))

    def outcome_error(self) -> str:
        """'' when QTM was reached and sent frames; else the one line saying what did not happen."""
        from legfoot_ros.qtm.client import live_outcome_error
        return live_outcome_error(self.summary())

    def stop(self) -> None:
        """Stop the bridge thread (idempotent)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)


def main(args: list[str] | None = None) -> int:
    """Console entry point: ``legfoot_qtm_source --ros-args -p markers:=MAP [-p qtm_host:=H ...]``."""
    stop = threading.Event()
    # before rclpy: a signal during the start-up (held blocked by the launcher until now) sets the flag
    finished = take_stop_signals(lambda *_: stop.set())
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    status = 0
    try:
        node = QtmSourceNode()
        settle_after_start_up()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set() and not launcher_gone():
            executor.spin_once(timeout_sec=0.1)
        node.finish()
        end = time.monotonic() + 0.3
        while time.monotonic() < end:      # let the latched done message and diagnostics go out
            executor.spin_once(timeout_sec=0.05)
        failed = node.outcome_error()
        if failed:
            print(f"{NODE_NAME}: error: {failed}", file=sys.stderr)
            status = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (InvalidParameterValueException, InvalidParameterTypeException, QtmSourceError) as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        status = 2
    finally:
        if node is not None:
            node.stop()
            if node.live is not None:
                node.live.stop()
            timing = str(node.get_parameter("timing_path").value)
            if timing:
                node.clock.save(timing)
            node.destroy_node()
        rclpy.try_shutdown()
        finished()
    return status


if __name__ == "__main__":
    sys.exit(main())
