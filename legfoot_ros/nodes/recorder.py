"""``legfoot_recorder``: records the graph into a rosbag2 MCAP and a rerun ``.rrd``.

Parameters (declared with descriptors, validated; a bad value is refused with a reason):

* ``out`` (required): output directory. The bag is ``<out>/recording`` (rosbag2, MCAP, metadata
  version 9, written by :class:`~legfoot_ros.recordings.recording.RecordingWriter`), the summary
  ``<out>/recorder_summary.json``. An existing ``<out>/recording`` is refused unless
  ``overwrite`` is true.
* ``rrd``: path of a rerun ``.rrd`` file to write ('' none; :mod:`legfoot_ros.outputs.rerun_log`).
  Its stream opens in a thread (rerun's import takes 0.45 s): the node is up without it (its ready
  document says it waits for ``rerun stream``, and is ready once it is open, so that the import
  falls before the launcher starts the stream); rows of messages before it opens are kept and
  sent then; a stream that cannot open is an error of the summary (``errors``, ``skipped["rerun"]``).
* ``topics``: topic names or ``fnmatch`` patterns (default ``["/legfoot/*", "/diagnostics"]``);
  ``exclude``: names or patterns left out (default ``["/legfoot/joint_states/best_effort",
  "/legfoot/*/ready"]``: the controller-facing copy of ``/legfoot/joint_states``, the same
  messages, recording it would double the joint-state traffic for nothing; and the nodes' ready
  documents, start-up control; ``[""]`` excludes nothing).
  The known topics of the wire contract that match (``wire.graph_topics``: markers, labels, the
  plate cloud ``/legfoot/forceplates`` and its filtered copy, the per-plate topics of plates
  1..8 (published only on request) and their filtered versions, joint states, the reactions
  cloud ``/legfoot/reactions`` and the per-joint reaction topics (published only on request),
  segments, visualization, summary, done topics, diagnostics) are subscribed at once, each with
  its contract QoS, so nothing is lost to discovery; other matching topics of a supported type are subscribed when they appear in the
  graph (checked every second).
* ``legs`` (``[""]``: none): the sides of a both-legs graph, whose dynamics nodes run in
  ``<ns>/right`` and ``<ns>/left`` (``wire.leg_topics``): their outputs are subscribed at once and
  recorded as ``/legfoot/<side>/...``, and each leg's done document is awaited like the graph's.
* ``ready_when_matched``: topics (names, ``[""]`` none, the default) whose publishers must be
  matched before the node says it is ready on ``/legfoot/recorder/ready`` (latched JSON,
  ``wire.ready_text``; a launcher passes the filter and dynamics outputs of
  ``wire.RECORDED_OUTPUTS`` and starts the source once the recorder hears them).
* ``spawn_viewer`` (false) and ``viewer_port`` (9876): also stream to a rerun viewer started on
  127.0.0.1.
* ``rerun_period_ms`` (100): the rerun rows of the messages handled are kept and sent this often
  (wall time) as columns, one ``rr.send_columns`` per entity (``RerunLog.send``), and at the
  close; a viewer sees them up to this much later. 0: after every message (or poll). An
  ``rr.log`` per message and entity, as before, cost 30-70 µs each; with the columns, the raw
  writing and the plate cloud the recorder's CPU per frame at 300 Hz (both legs, 4 plates) fell
  3-5 times in process and 2-3 times as its own process fed over DDS
  (``benchmarks/bench_recorder.py``, docs/performance.md).
* ``qos_depth`` (5000, ``wire.STREAM_DEPTH``): keep-last depth of the reliable
  subscriptions (a deep queue, so that a burst faster than the recorder writes is buffered, not
  dropped).
* ``announced_wait_s`` (15): at the end (SIGINT/SIGTERM), when the dynamics node's done
  document (``/legfoot/dynamics/done``, its ``joint_states_published``) announced more joint
  states than were recorded, the recorder keeps receiving until they are all in, at most this
  long; a shortfall is then written to the summary's ``errors`` and logged. After the source's
  done document, a document a dynamics node has yet to send is waited for too (same bound).
  The source's done document's ``published`` counts are awaited the same way (stream topics
  recorded here), and what never came is counted per topic in ``recorder_summary.json``'s
  ``missed`` (``{topic: n}``, also the shortfall of announced joint states) and printed.
  Without them the end waits until no message came for 0.3 s (at most 3 s).
* ``chunk_period_s`` (1): the open MCAP chunk is written and flushed at least this often (and at
  1 MiB), ``metadata.yaml`` at the start and every few seconds: a recorder killed (SIGKILL) leaves
  a recording that ``legfoot recording recover DIR`` finishes, losing at most about this much.
* ``poll_period_ms`` (10): the stream topics (all but the latched ones) are subscribed on a
  second node, ``legfoot_recorder_streams``, that is never spun; a timer takes what they hold
  every ``poll_period_ms`` and writes it in stamp order. The recorder then wakes 100 times a
  second instead of for each of the 7-10 messages of a frame, which leaves the CPU to the
  latency-critical nodes (at 1000 Hz frames it halves its share). 0: a callback per message.
  ``qos_depth`` must hold a poll period of messages.

Stamped messages (PointCloud2, WrenchStamped, PointStamped, JointState, PoseArray, MarkerArray:
:data:`RAW_TYPES`) are subscribed serialized and written as received (CDR bytes, no decoding):
the graph's messages have the layouts of a ``legfoot process`` recording
(:mod:`legfoot_ros.nodes.messages` is their live twin), so the bag has them too. The header
stamp is the log time (String messages, which have none, get the receive time; a MarkerArray
its first marker's stamp). Marker clouds wait for the labels of ``/legfoot/markers/labels``:
clouds that arrive before them are held (decoded) and written after them, and the labels are
logged no later than the first cloud. The force-plate clouds (``/legfoot/forceplates``,
``/filtered``: every plate of a frame in one message) and the per-plate topics, when a source
publishes them, are written as received; so are the reactions clouds (``/legfoot/reactions`` and
a leg's ``/legfoot/<side>/reactions``: every joint of a frame in one message,
:data:`REACTION_CLOUDS`; not marker clouds: they never wait for the labels) and, when a dynamics
node is asked for them, the per-joint reaction wrenches. DiagnosticArray and String are decoded
and written with the writer's typed methods. The latched topics of the contract (``wire.LATCHED_TOPICS``:
the labels, ``/legfoot/summary``, the done topics) are subscribed transient local.

The rerun recording (``rrd``, :mod:`legfoot_ros.outputs.rerun_log`) shows the graph's own
topics, decoded from the same bytes: the marker cloud, the plates' GRF arrows and vertical
forces (from the plate cloud, decoded at most once per 5 ms of capture time and then one arrow
per plate; from the per-plate wrench and COP of the same stamp when those come instead, the
same 5 ms bound per plate), ``/legfoot/joint_states`` (angles, moments) and ``/legfoot/segments``
(a both-legs graph's ``/legfoot/<side>/...`` outputs are recorded in the bag, not drawn).

``executor``: ``events`` (default; ``rclpy.experimental.EventsExecutor``, which dispatches about
twice the messages per second of the other: on the chiba trial it records every plate sample of
``plate_samples:=all`` at real time, ~12,000 messages/s) or ``single_threaded``.

SIGINT and SIGTERM end the node cleanly: the handlers only set a flag; the node then processes
what DDS has already delivered (until no message came for 0.3 s, at most 3 s), and the bag is closed (MCAP summary and ``metadata.yaml``),
the rerun rows still kept sent and the ``.rrd`` flushed with its footer, the per-topic counts
logged and printed and written to ``recorder_summary.json`` (with ``rerun_rows``, the rows sent to
the rerun recording; a failure to send them is counted under ``skipped["rerun"]`` and in
``errors``, never ends the node).
"""

from __future__ import annotations

import fnmatch
import json
import signal
import sys
import struct
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions

from legfoot_ros import wire
from legfoot_ros.files.atomic import write_summary
from legfoot_ros.core.conventions import moment_from_joint_effort
from legfoot_ros.recordings.recording import RecordingError, RecordingWriter
from legfoot_ros.wire import (FORCEPLATES_TOPIC, JOINT_STATES_TOPIC, MARKER_LABELS_TOPIC, MARKERS_TOPIC,
                    SEGMENT_BODIES, SEGMENTS_TOPIC, forceplate_topic)
from legfoot_ros.wire.node_params import RECORDER, RECORDER_EXCLUDE, RECORDER_TOPICS
from legfoot_ros.nodes import _qos
from legfoot_ros.nodes import messages as mm
from legfoot_ros.nodes._ready import Readiness
from legfoot_ros.nodes._parent import launcher_gone, take_stop_signals
from legfoot_ros.nodes._run import TimersEndFirst, settle_after_start_up
from legfoot_ros.nodes.params import TableParameters, node_kwargs

NODE_NAME = wire.NODE_NAMES["recorder"]
DEFAULT_TOPICS = list(RECORDER_TOPICS)
DEFAULT_EXCLUDE = list(RECORDER_EXCLUDE)
MAX_KNOWN_PLATES = 8
DRAIN_QUIET_S = 0.3
DRAIN_MAX_S = 3.0
LATCHED = wire.LATCHED_TOPICS
SUPPORTED_TYPES = (wire.POINT_CLOUD2, wire.WRENCH_STAMPED, wire.POINT_STAMPED, wire.JOINT_STATE, wire.POSE_ARRAY,
                   wire.DIAGNOSTIC_ARRAY, wire.STRING, wire.MARKER_ARRAY)
RAW_TYPES = frozenset({wire.POINT_CLOUD2, wire.WRENCH_STAMPED, wire.POINT_STAMPED, wire.JOINT_STATE, wire.POSE_ARRAY,
                       wire.MARKER_ARRAY})
"""Stamped types subscribed serialized and written as received (the stamp is read from the CDR
header; a MarkerArray's from its first marker's header, the receive time for an empty one);
what the rerun recording shows is decoded from the same bytes."""
PLATE_CLOUDS = (wire.FORCEPLATES_TOPIC, wire.FORCEPLATES_FILTERED_TOPIC)
REACTION_CLOUDS = (wire.REACTIONS_TOPIC, *(wire.leg_topic(wire.REACTIONS_TOPIC, side) for side in ("right", "left")))
"""The reactions clouds (the graph's dynamics node's, and each leg's of a both-legs graph):
written as received, never held for the marker labels."""
RERUN_PLATE_PERIOD_NS = 5_000_000
"""At most one GRF arrow (and Fz sample) per plate per this much capture time in the rerun
recording (plates may stream at 1-2 kHz)."""


def known_topics() -> dict[str, str]:
    """The graph's topics of the wire contract (plates 1..8) -> type."""
    return wire.graph_topics(MAX_KNOWN_PLATES)


def _stamp_or_zero(msg: Any, msgtype: str = "") -> int:
    """Header stamp (ns) of a message or its CDR bytes; 0 for one without a header."""
    try:
        if msgtype == wire.MARKER_ARRAY and isinstance(msg, (bytes, bytearray, memoryview)):
            return mm.marker_array_stamp_from_raw(msg) or 0
        return mm.stamp_ns_of(msg)
    except (AttributeError, mm.MessageError, struct.error):
        return 0


_plate_number = wire.plate_number


def _out_dir(v: str) -> str:
    """The named check of ``out``: required, a directory or nothing yet."""
    if not v:
        return "required: the output directory"
    return f"{v}: exists and is not a directory" if Path(v).exists() and not Path(v).is_dir() else ""


def _rrd_file(v: str) -> str:
    """The named check of ``rrd``: '' or a file path ending in .rrd."""
    bad = v and (Path(v).is_dir() or not v.endswith(".rrd"))
    return f"expected a file path ending in .rrd (or '' for none), got {v!r}" if bad else ""


def _topics(v: list[str]) -> str:
    """The named check of ``topics``: absolute names or patterns, at least one."""
    if not v or any(not t.startswith("/") for t in v):
        return f"expected absolute topic names or patterns (e.g. '{wire.NAMESPACE}/*'), got {list(v or [])!r}"
    return ""


def _optional_topics(v: list[str]) -> str:
    """The named check of ``exclude`` and ``ready_when_matched``: absolute names, or [''] for none."""
    if any(t and not t.startswith("/") for t in v):
        return f"expected absolute topic names or patterns, or [''] for none, got {list(v)!r}"
    return ""


def _legs(v: list[str]) -> str:
    """The named check of ``legs``: right and/or left once each, or [''] for none."""
    sides = [x for x in v if x]
    if any(x not in ("right", "left") for x in sides) or len(set(sides)) != len(sides):
        return f"expected sides right and/or left once each, or [''] for none, got {list(v)!r}"
    return ""


RERUN_READY = "rerun stream"
"""What the recorder's ready document waits for besides its inputs: its rerun stream open."""


class RecorderNode(TimersEndFirst, TableParameters, Node):
    """Subscribes to the matching topics and writes the bag (and the rerun recording). Keyword
    arguments: the parameters of ``node_params.RECORDER`` (``out=path``) and those of
    ``rclpy.node.Node``."""

    PARAMS = RECORDER

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs(RECORDER, kwargs))
        self.declare_table({"out": _out_dir, "rrd": _rrd_file, "topics": _topics, "exclude": _optional_topics,
                            "ready_when_matched": _optional_topics, "legs": _legs})
        g = self.get_parameter
        self.executor_kind = str(g("executor").value)
        self.out = Path(str(g("out").value))
        self.patterns = [str(p) for p in g("topics").value]
        self.excluded = [str(p) for p in g("exclude").value if p]
        self.depth = int(g("qos_depth").value)
        self.announced_wait_s = float(g("announced_wait_s").value)
        self.out.mkdir(parents=True, exist_ok=True)
        chunk_period_s = float(g("chunk_period_s").value)
        self.segment = int(g("segment").value)
        bag = self.out / wire.recording_name(self.segment)
        self.writer = RecordingWriter(bag, overwrite=bool(g("overwrite").value) or self.segment > 0,
                                      chunk_period_s=chunk_period_s)
        rrd = str(g("rrd").value)
        if rrd and self.segment > 0:
            rrd = str(Path(rrd).with_suffix(f".{self.segment}.rrd"))
        self.rerun = None
        if rrd or bool(g("spawn_viewer").value):
            from legfoot_ros.outputs.rerun_log import RerunLog
            # rerun (0.45 s to import) opens in a thread: the node is up without waiting for it,
            # the rows of the first messages are kept and sent once it is open
            self.rerun = RerunLog(rrd or None, spawn_viewer=bool(g("spawn_viewer").value),
                                  port=int(g("viewer_port").value), open_now=False)
            self.rerun.open_in_background()
        self.rrd = rrd
        self.received: dict[str, int] = {}
        self.skipped: dict[str, int] = {}
        self.errors: list[str] = []
        self._labels: list[str] | None = None
        self._pending_labels: tuple[list[str], str, int] | None = None
        self._held_clouds: list[tuple[str, Any]] = []
        self._last_wrench: dict[int, tuple[int, np.ndarray]] = {}
        self._rerun_plate_ns: dict[int, int] = {}
        self._rerun_cloud_ns = -10**18            # the last plate cloud decoded for the rerun recording
        self.rerun_period_ms = float(g("rerun_period_ms").value)
        self.rerun_rows = 0
        """Rows sent to the rerun recording (``RerunLog.send``)."""
        self._subs: dict[str, Any] = {}
        self._t0 = self._last_message = time.monotonic()
        self.legs = [str(v) for v in g("legs").value if v]
        self.announced: dict[str, int] = {}
        """joint-state topic -> the count its dynamics node's done document announced."""
        self.write_error: str | None = None
        """Why the bag stopped (a failed write: a full disk); None while it is written."""
        self.not_written: dict[str, int] = {}
        """Messages received after the bag stopped (and the one that failed), per topic."""
        self.source_done = False  # the source said its stream ended (its done document)
        self.source_announced: dict[str, int] = {}
        """stream topic -> messages the source's done document says it published (``published``)."""
        self.closed = False
        poll_ms = float(g("poll_period_ms").value)
        self._polled: list[tuple[str, Any, Callable[[str, Any], None]]] = []
        self._streams: Node | None = None
        if poll_ms > 0:
            # a second node, never spun: its subscriptions are taken by the _poll timer, so the
            # recorder does not wake for each of the 7-10 messages of a frame (CPU the graph's
            # latency-critical nodes need on a small machine)
            self._streams = rclpy.create_node(NODE_NAME + "_streams", context=self.context)
            self.create_timer(poll_ms * 1e-3, self._poll)
        for topic, msgtype in {**known_topics(), **wire.leg_topics(self.legs)}.items():
            if self._wanted(topic):
                self._subscribe(topic, msgtype, wire.topic_qos(topic))
        self.create_timer(1.0, self._discover)
        self.create_timer(min(chunk_period_s, 1.0) / 2, self._flush_chunk)
        if self.rerun is not None and self.rerun_period_ms > 0:
            self.create_timer(self.rerun_period_ms * 1e-3, self._send_rerun)
        self.get_logger().info(f"up: recording {len(self._subs)} topics to {self.writer.path}"
                               + (f" and {rrd}" if rrd else ""))
        required: dict[str, Any] = {t: (lambda t=t: self._matched_publishers(t))
                                    for t in (str(v) for v in g("ready_when_matched").value) if t}
        if self.rerun is not None:
            # ready once the rerun stream is open too: its import (0.45 s of CPU) then falls before the
            # launcher starts the stream, not on its first frames (it made a 1x replay's frames 0.3 s late)
            required[RERUN_READY] = lambda: int(self.rerun is None or self.rerun.opened())
        self.readiness = Readiness(self, "recorder", required)
        self.readiness.start(topics=len(self._subs), recording=str(self.writer.path))

    # -- subscriptions
    def _wanted(self, topic: str) -> bool:
        return (any(fnmatch.fnmatchcase(topic, pat) for pat in self.patterns)
                and not any(fnmatch.fnmatchcase(topic, pat) for pat in self.excluded))

    def _subscribe(self, topic: str, msgtype: str, spec: wire.Qos) -> None:
        """Subscribe ``topic`` with the contract's QoS ``spec`` (a stream topic with the node's
        ``qos_depth``; a best-effort one best effort: a reliable reader would not match it)."""
        cls = mm.message_class(msgtype)
        latched = spec.latched
        qos = _qos.profile(spec if latched else spec.with_depth(self.depth))
        raw = msgtype in RAW_TYPES  # written as received (CDR bytes): several times cheaper per message
        handler = self._handler(topic, msgtype)
        name = _qos.wire_name(self, topic)  # the canonical topic under this node's namespace
        if self._streams is not None and not latched:
            # polled: taken in batches by _poll (no callback of its own)
            sub = self._streams.create_subscription(cls, name, lambda _m: None, qos, raw=raw)
            self._polled.append((topic, sub, handler))
        else:
            sub = self.create_subscription(cls, name, lambda msg, _t=topic, _h=handler: self._on_message(_t, _h, msg),
                                           qos, raw=raw)
        self._subs[topic] = sub

    def _poll(self) -> None:
        """Take what the polled subscriptions hold and handle it in stamp order."""
        batch = []
        for topic, sub, handler in self._polled:
            msgtype = wire.MARKER_ARRAY if sub.msg_type is mm.MarkerArray else ""
            with sub.handle:
                while (taken := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                    batch.append((_stamp_or_zero(taken[0], msgtype), len(batch), topic, handler, taken[0]))
        batch.sort(key=lambda b: (b[0], b[1]))
        for _, _, topic, handler, msg in batch:
            self._on_message(topic, handler, msg, send=False)
        if batch and self.rerun_period_ms == 0:
            self._send_rerun()

    def _send_rerun(self) -> None:
        """Send the rerun rows kept since the last time (``RerunLog.send``: one ``rr.send_columns``
        per entity); a failure is counted in the summary's errors, never ends the node."""
        if self.rerun is None or self.closed:
            return
        try:
            self.rerun_rows += self.rerun.send()
        except Exception as exc:  # noqa: BLE001 - the bag matters more than the view
            self.skipped["rerun"] = self.skipped.get("rerun", 0) + 1
            if len(self.errors) < 50:
                self.errors.append(f"rerun: {exc}")
                self.get_logger().warning(f"rerun rows not sent: {exc}")

    def _raw_writer(self, msgtype: str) -> Callable[[str, Any], None]:
        def write(topic: str, raw: bytes) -> None:
            if msgtype == wire.MARKER_ARRAY:
                stamp = mm.marker_array_stamp_from_raw(raw)
                stamp = self.get_clock().now().nanoseconds if stamp is None else stamp
            else:
                stamp, _ = mm.header_of_raw(raw, topic)
            self.writer.write_serialized(topic, msgtype, raw, stamp_ns=stamp)
        return write

    def _write_raw(self, topic: str, msgtype: str, raw: bytes) -> int:
        """Write a serialized stamped message as received; its header stamp (ns)."""
        stamp, _ = mm.header_of_raw(raw, topic)
        self.writer.write_serialized(topic, msgtype, raw, stamp_ns=stamp)
        return stamp

    def _matched_publishers(self, topic: str) -> int:
        """Publishers matched with this node's subscription of ``topic`` (0 while not subscribed)."""
        sub = self._subs.get(topic)
        return 0 if sub is None else int(sub.get_publisher_count())

    def _canonical(self, name: str) -> str:
        """The canonical topic (``/legfoot/...``) of a name on the wire in this node's namespace;
        a name outside it as it is."""
        prefix = _qos.wire_name(self, wire.NAMESPACE + "/x")[:-1]
        return wire.NAMESPACE + "/" + name[len(prefix):] if name.startswith(prefix) else name

    def _discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            topic = self._canonical(name)
            if topic in self._subs or not self._wanted(topic):
                continue
            supported = [t for t in types if t in SUPPORTED_TYPES]
            if not supported:
                if topic not in self.skipped:
                    self.skipped[topic] = 0
                    self.get_logger().warning(f"{topic}: type {types} not recorded (supported: {SUPPORTED_TYPES})")
                continue
            infos = self.get_publishers_info_by_topic(name)
            latched = bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
            best_effort = bool(infos) and all(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
            spec = wire.LATCHED_QOS if latched or topic in LATCHED else wire.STREAM_QOS
            if best_effort:
                spec = wire.Qos("best_effort", spec.durability, spec.history, spec.depth)
            self._subscribe(topic, supported[0], spec)
            self.get_logger().info(f"recording {topic} ({supported[0]}) found in the graph")

    def _on_message(self, topic: str, handler: Callable[[str, Any], None], msg: Any, send: bool = True) -> None:
        if self.closed:
            return
        self.received[topic] = self.received.get(topic, 0) + 1
        self._last_message = time.monotonic()
        if self.writer.failed is not None:  # the bag stopped at a failed write: counted, not written
            self.not_written[topic] = self.not_written.get(topic, 0) + 1
            if isinstance(getattr(msg, "data", None), str):
                self._note_done(topic, msg.data)  # the end of the stream is still heard
            return
        try:
            handler(topic, msg)
        except OSError as exc:  # a full disk: the bag stops here, left as it was cut
            self._writing_failed(exc, topic)
        except Exception as exc:  # noqa: BLE001 - a message that cannot be written is counted, never ends the node
            self.skipped[topic] = self.skipped.get(topic, 0) + 1
            if len(self.errors) < 50:
                self.errors.append(f"{topic}: {exc}")
                self.get_logger().warning(f"{topic}: message not recorded: {exc}")
        if send and self.rerun_period_ms == 0:
            self._send_rerun()

    def _handler(self, topic: str, msgtype: str) -> Callable[[str, Any], None]:
        """The handler of a topic: serialized messages (:data:`RAW_TYPES`) for all stamped types,
        decoded ones for the labels, other strings and diagnostics."""
        if topic == MARKER_LABELS_TOPIC:
            return self._on_labels
        if msgtype == wire.POINT_CLOUD2:
            if topic in REACTION_CLOUDS:
                return self._on_reactions_raw
            return self._on_plates_raw if topic in PLATE_CLOUDS else self._on_cloud_raw
        return {wire.WRENCH_STAMPED: self._on_wrench_raw, wire.POINT_STAMPED: self._on_point_raw,
                wire.JOINT_STATE: self._on_joints_raw, wire.POSE_ARRAY: self._on_poses_raw,
                wire.MARKER_ARRAY: self._raw_writer(wire.MARKER_ARRAY), wire.DIAGNOSTIC_ARRAY: self._on_diag,
                wire.STRING: self._on_string}[msgtype]

    # -- handlers: message -> arrays -> RecordingWriter (+ rerun)
    def _on_labels(self, topic: str, msg: Any) -> None:
        labels, frame_id = mm.labels_from_msg(msg)
        recv = time.time_ns()
        if self._held_clouds:                 # clouds came first: labels stamped at the first of them
            first = min(mm.stamp_ns_of(m) for _, m in self._held_clouds)
            self.writer.write_marker_labels(labels, stamp_ns=min(recv, first), frame_id=frame_id)
            self._labels = labels
            held, self._held_clouds = self._held_clouds, []
            for t, m in held:
                self._on_message_cloud_now(t, m)
        else:                                 # written with the next cloud, no later than its stamp
            self._pending_labels = (labels, frame_id, recv)

    def _flush_pending_labels(self, stamp_ns: int) -> None:
        if self._pending_labels is not None:
            labels, frame_id, recv = self._pending_labels
            self._pending_labels = None
            self.writer.write_marker_labels(labels, stamp_ns=min(recv, stamp_ns), frame_id=frame_id)
            self._labels = labels

    def _on_cloud_raw(self, topic: str, raw: bytes) -> None:
        """A serialized marker cloud: written as received once the labels are known (decoded
        and held before them); the graph's own clouds drawn in the rerun recording."""
        stamp, _ = mm.header_of_raw(raw, topic)
        self._flush_pending_labels(stamp)
        if self._labels is None:
            self._held_clouds.append((topic, deserialize_message(raw, mm.PointCloud2)))
            return
        self.writer.write_serialized(topic, wire.POINT_CLOUD2, raw, stamp_ns=stamp)
        if self.rerun is not None and topic == MARKERS_TOPIC:
            _, pos = mm.cloud_from_raw(raw, len(self._labels))
            self.rerun.markers(stamp, self._labels, pos)

    def _on_message_cloud_now(self, topic: str, msg: Any) -> None:
        """A held (decoded) marker cloud, once the labels are known."""
        stamp = mm.stamp_ns_of(msg)
        pos = mm.markers_from_cloud(msg, len(self._labels))
        self.writer.write_markers(pos, stamp_ns=stamp, topic=topic, frame_id=msg.header.frame_id)
        if self.rerun is not None and topic == MARKERS_TOPIC:
            self.rerun.markers(stamp, self._labels, pos)

    def _on_plates_raw(self, topic: str, raw: bytes) -> None:
        """A serialized force-plate cloud (every plate of a frame): written as received; the
        graph's raw plates are decoded (once) for the rerun recording's GRF when a plate is due."""
        stamp = self._write_raw(topic, wire.POINT_CLOUD2, raw)
        if (self.rerun is not None and topic == FORCEPLATES_TOPIC
                and stamp - self._rerun_cloud_ns >= RERUN_PLATE_PERIOD_NS):
            self._rerun_cloud_ns = stamp
            _, plates = mm.plates_from_raw(raw)
            for n, row in enumerate(plates, start=1):
                self._rerun_plate(stamp, n, row[0:3], row[3:6])

    def _on_reactions_raw(self, topic: str, raw: bytes) -> None:
        """A serialized reactions cloud (every joint of a frame): written as received."""
        self._write_raw(topic, wire.POINT_CLOUD2, raw)

    def _rerun_plate(self, stamp: int, n: int, force: np.ndarray, cop: np.ndarray) -> None:
        """Plate ``n``'s GRF into the rerun recording, at most once per plate per
        :data:`RERUN_PLATE_PERIOD_NS` of capture time (whether it came in the plate cloud or on
        the plate's own topics)."""
        if stamp - self._rerun_plate_ns.get(n, -10**18) >= RERUN_PLATE_PERIOD_NS:
            self._rerun_plate_ns[n] = stamp
            self.rerun.plate(stamp, n, force, cop)

    def _on_wrench_raw(self, topic: str, raw: bytes) -> None:
        self._write_raw(topic, wire.WRENCH_STAMPED, raw)
        n = _plate_number(topic)
        if self.rerun is not None and n is not None and topic == forceplate_topic(n, "wrench"):
            stamp, force, _ = mm.wrench_from_raw(raw)
            self._last_wrench[n] = (stamp, force)

    def _on_point_raw(self, topic: str, raw: bytes) -> None:
        self._write_raw(topic, wire.POINT_STAMPED, raw)
        n = _plate_number(topic)
        if self.rerun is not None and n is not None and topic == forceplate_topic(n, "cop"):
            stamp, point = mm.point_from_raw(raw)
            last = self._last_wrench.get(n)
            if last is not None and last[0] == stamp:     # the wrench of the same sample
                self._rerun_plate(stamp, n, last[1], point)

    def _on_joints_raw(self, topic: str, raw: bytes) -> None:
        stamp = self._write_raw(topic, wire.JOINT_STATE, raw)
        if self.rerun is not None and topic == JOINT_STATES_TOPIC:
            _, names, position, _, effort = mm.joint_state_from_raw(raw)
            # the plots show moments in results.csv's (Winter's) sign; the effort is -moment
            self.rerun.joint_state(stamp, names, position, None if effort is None else moment_from_joint_effort(effort))

    def _on_poses_raw(self, topic: str, raw: bytes) -> None:
        stamp = self._write_raw(topic, wire.POSE_ARRAY, raw)
        if self.rerun is not None and topic == SEGMENTS_TOPIC:
            _, pos, quat = mm.poses_from_raw(raw)
            names = SEGMENT_BODIES if len(pos) == len(SEGMENT_BODIES) else [f"pose{i}" for i in range(len(pos))]
            self.rerun.segments(stamp, pos, quat, names)

    def _on_diag(self, topic: str, msg: Any) -> None:
        self.writer.write_diagnostics(stamp_ns=mm.stamp_ns_of(msg), statuses=mm.diagnostics_from_msg(msg), topic=topic)

    def _on_string(self, topic: str, msg: Any) -> None:
        self._note_done(topic, msg.data)
        self.writer.write_string(topic, stamp_ns=time.time_ns(), text=msg.data, latched=topic in LATCHED)

    def _note_done(self, topic: str, text: str) -> None:
        """What a done document announces (the source's counts, a dynamics node's joint states)."""
        if topic == wire.SOURCE_DONE_TOPIC:
            self.source_done = True
            self.source_announced = self._published_of(text)
        joints = self._done_topics().get(topic)
        if joints is not None:
            try:
                announced = json.loads(text).get("joint_states_published")
            except (ValueError, AttributeError):
                announced = None
            if isinstance(announced, int) and not isinstance(announced, bool):
                self.announced[joints] = announced

    def _published_of(self, text: str) -> dict[str, int]:
        """The per-topic counts of a source's done document (``published``) of the stream topics
        this node records (latched topics keep only their last message: not compared)."""
        try:
            published = json.loads(text).get("published")
        except (ValueError, AttributeError):
            return {}
        if not isinstance(published, dict):
            return {}
        return {t: n for t, n in published.items() if isinstance(t, str) and isinstance(n, int)
                and not isinstance(n, bool) and t not in LATCHED and self._wanted(t)}

    def _flush_chunk(self) -> None:
        if not self.closed and self.writer.failed is None:
            try:
                self.writer.flush_due()
            except OSError as exc:
                self._writing_failed(exc, None)

    def _writing_failed(self, exc: OSError, topic: str | None) -> None:
        """A write of the bag failed (a full disk): nothing more is written to it (its complete
        chunks stay: ``legfoot recording recover``), the message is counted in ``not_written``
        (so is every later one), and one line says so."""
        if topic is not None:
            self.not_written[topic] = self.not_written.get(topic, 0) + 1
        if self.write_error is None:
            self.write_error = str(exc)
            bag = self.writer.path
            self.errors.append(f"{bag}: writing stopped: {exc}")
            self.get_logger().error(f"writing {bag} stopped: {exc}; the recording is left as it was cut: run "
                                    f"`legfoot recording recover {bag}` once there is room")

    @property
    def missed(self) -> dict[str, int]:
        """Messages announced (source's and dynamics nodes' done documents) but not received
        (source topics) or not recorded (joint states), per topic; only topics with a shortfall."""
        out = {t: n - self.received.get(t, 0) for t, n in self.source_announced.items() if self.received.get(t, 0) < n}
        counts = self.writer.counts
        out.update({t: n - counts.get(t, 0) for t, n in self.announced.items() if counts.get(t, 0) < n})
        return out

    def _done_topics(self) -> dict[str, str]:
        """Each dynamics node's done topic (the graph's, and one per leg of ``legs``) -> its joint states."""
        out = {wire.DYNAMICS_DONE_TOPIC: JOINT_STATES_TOPIC}
        out.update({wire.leg_topic(wire.DYNAMICS_DONE_TOPIC, s): wire.leg_topic(JOINT_STATES_TOPIC, s) for s in self.legs})
        return out

    @property
    def joint_states_announced(self) -> int | None:
        """What the graph's own dynamics node announced (None: no document)."""
        return self.announced.get(JOINT_STATES_TOPIC)

    def _all_announced_written(self) -> bool:
        return (all(int(self.writer.counts.get(t, 0)) >= n for t, n in self.announced.items())
                and all(self.received.get(t, 0) >= n for t, n in self.source_announced.items()))

    def _awaited_announcements(self) -> bool:
        """A dynamics node (a publisher on its done topic) has yet to send its done document."""
        return any(joints not in self.announced and self.count_publishers(_qos.wire_name(self, done)) > 0
                   for done, joints in self._done_topics().items())

    # -- the end
    def drain(self, executor: Any) -> None:
        """Process what DDS has already delivered: spin until no message came for
        :data:`DRAIN_QUIET_S` (at least that long, at most :data:`DRAIN_MAX_S`). When the
        dynamics node's done document announced how many joint states it published, wait for
        them all instead (at most ``announced_wait_s``): quiet is not the end while
        announced samples are still on their way. When the source said its stream ended and a
        dynamics node is there to announce (a publisher on its done topic) but its document has
        not come yet, wait for it first (within the same bound): the dynamics node's last frames
        (its lag) come after the source's end, and a loaded machine may hold them longer than
        the quiet time."""
        start = time.monotonic()
        while True:
            now = time.monotonic()
            if self._polled:
                self._poll()
            failed = self.writer.failed is not None  # the announced counts cannot be written: the quiet rule
            waiting = self.source_done and self._awaited_announcements() and not failed
            if (self.announced or self.source_announced) and not waiting and not failed:
                if self._all_announced_written() or now - start >= self.announced_wait_s:
                    return
            elif waiting and now - start < self.announced_wait_s:
                pass
            elif now - start >= DRAIN_MAX_S or (now - start >= DRAIN_QUIET_S and now - self._last_message >= DRAIN_QUIET_S):
                return
            executor.spin_once(timeout_sec=0.05)

    def close(self, stopped_by: str | None = None) -> dict[str, Any]:
        """Close the bag and the rerun recording and write the summary (idempotent)."""
        if self.closed:
            return self.summary
        if self._polled:
            self._poll()  # what the polled subscriptions still hold
        self.closed = True
        try:
            self._close_bag_content()
        except OSError as exc:
            self._writing_failed(exc, None)
        counts = self.writer.counts
        done_of = {joints: done for done, joints in self._done_topics().items()}
        for joints, n in self.announced.items():
            if counts.get(joints, 0) < n:
                self.errors.append(f"{joints}: {counts.get(joints, 0)} of the {n} joint states the dynamics node "
                                   f"announced on {done_of[joints]} were recorded")
                self.get_logger().warning(self.errors[-1])
        for topic, n in self.missed.items():
            if topic in self.source_announced:
                self.errors.append(f"{topic}: {n} of the {self.source_announced[topic]} messages the source announced "
                                   f"on {wire.SOURCE_DONE_TOPIC} were not received")
                self.get_logger().warning(self.errors[-1])
        announced = self.joint_states_announced
        missed = self.missed
        try:
            self.writer.close()
        except OSError as exc:  # the last chunk or the summary did not fit: left as it was cut
            self._writing_failed(exc, None)
        return self._close_rest(counts, announced, missed, stopped_by)

    def _close_bag_content(self) -> None:
        """What the bag still lacks at the end: labels not yet written, clouds held for labels
        that never came (named by index)."""
        if self.writer.failed is not None:
            return
        if self._pending_labels is not None:
            self._flush_pending_labels(self._pending_labels[2])
        if self._held_clouds:                 # no labels ever came: name the points by index
            width = max(int(m.width) * int(m.height) for _, m in self._held_clouds)
            first = min(mm.stamp_ns_of(m) for _, m in self._held_clouds)
            self.writer.write_marker_labels([f"point{i}" for i in range(width)], stamp_ns=first)
            self._labels = [f"point{i}" for i in range(width)]
            self.errors.append(f"{MARKER_LABELS_TOPIC}: no labels received; clouds written with labels point0..")
            held, self._held_clouds = self._held_clouds, []
            for t, m in held:
                try:
                    self._on_message_cloud_now(t, m)
                except (RecordingError, mm.MessageError) as exc:  # a full disk (OSError) ends the loop
                    self.skipped[t] = self.skipped.get(t, 0) + 1
                    self.errors.append(f"{t}: {exc}")

    def _close_rest(self, counts: dict[str, int], announced: int | None, missed: dict[str, int],
                    stopped_by: str | None) -> dict[str, Any]:
        """The rerun recording closed and the summary written (``files.atomic.write_summary``)."""
        if self.rerun is not None:
            try:
                self.rerun_rows += self.rerun.send(wait=True)  # a stream still opening: its rows too
                self.rerun.close()
            except Exception as exc:  # noqa: BLE001 - the summary is written all the same
                self.errors.append(f"rerun: {exc}")
        self.summary = {"node": NODE_NAME, "recording": str(self.writer.path), "rrd": self.rrd or None,
                        "written": counts, "messages": int(sum(counts.values())), "received": dict(self.received),
                        "joint_states_announced": announced,
                        **({"legs_announced": {s: self.announced.get(wire.leg_topic(JOINT_STATES_TOPIC, s))
                                               for s in self.legs}} if self.legs else {}),
                        "source_announced": dict(self.source_announced), "missed": missed,
                        "skipped": dict(self.skipped), "write_error": self.write_error,
                        "not_written": dict(self.not_written), "errors": self.errors, "stopped_by": stopped_by,
                        "rerun_rows": self.rerun_rows if self.rerun is not None else None,
                        "wall_s": round(time.monotonic() - self._t0, 3)}
        write_summary(self.out / "recorder_summary.json", self.summary, NODE_NAME)
        return self.summary


def main(args: list[str] | None = None) -> int:
    """Console entry point: ``legfoot_recorder --ros-args -p out:=DIR [-p rrd:=FILE.rrd]``.

    SIGINT and SIGTERM only set a flag (checked between callbacks), so a message being written is
    never cut in half; the bag is then closed into a valid recording."""
    stop = {"signal": None}

    def on_signal(signum: int, _frame: Any) -> None:
        stop["signal"] = stop["signal"] or signal.Signals(signum).name

    # before rclpy: a signal during the start-up (held blocked by the launcher until now) sets the flag
    finished = take_stop_signals(on_signal)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    status = 0
    try:
        node = RecorderNode()
        settle_after_start_up()
        executor = EventsExecutor() if node.executor_kind == "events" else SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and stop["signal"] is None:
            executor.spin_once(timeout_sec=0.1)
            if launcher_gone():  # the launcher died (its parent-death signal did not come)
                stop["signal"] = "launcher gone"
        if rclpy.ok():
            node.drain(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (InvalidParameterValueException, InvalidParameterTypeException, RecordingError) as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        status = 2
    finally:
        if node is not None:
            summary = node.close(stop["signal"])
            lines = [f"{NODE_NAME}: {summary['messages']} messages written to {summary['recording']}"
                     + (f" (stopped by {stop['signal']})" if stop["signal"] else "")]
            if summary["write_error"]:
                lines[0] = (f"{NODE_NAME}: writing {summary['recording']} stopped ({summary['write_error']}): the "
                            f"messages in its complete chunks are kept (`legfoot recording recover "
                            f"{summary['recording']}`); {sum(summary['not_written'].values())} received after it")
            lines += [f"  {topic:45s} {n:8d}" for topic, n in summary["written"].items()]
            lines += [f"  missed {topic:38s} {n:8d}" for topic, n in summary["missed"].items()]
            text = "\n".join(lines)
            node.get_logger().info(lines[0])
            try:
                print(text, flush=True)
            except OSError:  # its log on a full disk
                pass
            if node._streams is not None:
                node._streams.destroy_node()
            node.destroy_node()
        rclpy.try_shutdown()
        finished()
    return status


if __name__ == "__main__":
    sys.exit(main())
