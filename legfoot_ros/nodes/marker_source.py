"""``legfoot_marker_source``: replays a trial as marker and force-plate frames on the graph.

Input (parameter ``input``):

* a capture file that :func:`~legfoot_ros.files.trials.read_trial` reads (.c3d, .tsv, .trc).
  The marker map (``markers``: shipped name or YAML path; required) maps the lab's labels onto the
  protocol markers M1..M13 of **every side the map defines**, and every camera frame becomes one
  marker cloud of both legs (26 points for a two-sided map, labels ``right/M1`` .. ``right/M13``,
  ``left/M1`` .. ``left/M13``; a marker the map lacks or the camera lost is a NaN point, so the
  layout never changes). ``static`` (optional) is the static trial for static-cluster markers.
* a rosbag2 directory (MCAP or any storage rosbags reads) holding our topics (``legfoot process``
  recordings, ``legfoot_recorder`` output, or anyone's): without ``markers``, every message is
  re-published on its topic with its type, with the bag's relative log times scaled by ``rate``;
  ``/diagnostics`` and the done and ready topics of the bag (``/legfoot/<role>/done``,
  ``/legfoot/<role>/ready``) are not replayed (the node publishes its own; a recorded stage's end
  would end the live stages). With ``markers``, the recording is read as a trial
  (``recordings.recording.read_recording_trial``: the clouds with the lab's own labels, the plates
  at their own rate) and played like a capture file: labels mapped onto the protocol, plates
  per camera frame (the bundled ``bags/synthetic_walk`` has labels ``R_M1``.. and 1000 Hz
  plates).

Published (QoS reliable, keep-last ``qos_depth``, volatile unless *latched*: reliable,
keep-last 1, transient local; frame_id ``lab``):

=========================================  =======================================================
``/legfoot/markers``                       PointCloud2, one per camera frame (layout: ``messages``)
``/legfoot/markers/labels`` *latched*      String JSON ``{"labels": [...], "frame_id": "lab"}``
``/legfoot/forceplates``                   PointCloud2 of every plate of the camera frame (one point
                                           per plate, n = 1, 2, ... in file order: force N, COP m,
                                           free moment N·m; ``wire.PLATE_CLOUD_FIELDS``)
``/legfoot/forceplate<n>/wrench``          with ``plate_topics`` (or ``plate_samples`` all):
                                           WrenchStamped, ground on foot (N) and free moment (N·m)
``/legfoot/forceplate<n>/cop``             with ``plate_topics``: PointStamped, the COP (m), NaN
                                           unloaded
``/diagnostics``                           DiagnosticArray at 1 Hz: frames published / dropped /
                                           late, achieved rate
``/legfoot/source/done`` *latched*         String JSON at the end: messages published per topic
=========================================  =======================================================

Plates: one plate cloud per camera frame, with the frame's stamp: each plate's samples of the
frame's interval box-averaged exactly as offline (``core.forceplates.resample_plate``: mean force,
Fz-weighted COP, free moment with the COP transfer term) — what the streaming dynamics consumes,
one message per frame for all plates. ``plate_topics`` also publishes each plate's wrench and COP
on topics of their own (for viewers that draw a WrenchStamped); ``plate_samples`` ``all``
publishes there every plate sample at the plate rate, stamped with its own sample time, each
batch together with the camera frame whose interval holds it (the cloud stays per frame). A
recording of the earlier layout (plates only on their own topics) is played with the plate cloud
made of them. No contact threshold is applied (the consumer's decision); the reader's COP is NaN and the
free moment zero below 10 N.

Timing and stamps: frame k of the trial is published at wall time ``t_play + (t_k - t_first) /
rate`` (``rate`` 1.0 = real time, 2.0 = twice as fast, 0 = as fast as possible; may be changed
while playing), within ``[start_s, stop_s]`` of trial time (``stop_s`` < 0: to the end). Its
header stamp is its capture time: ``stamp_origin + t_k`` (trial time, s), where ``stamp_origin``
(s since the epoch) defaults (-1) to the wall time when the first frame is played minus its trial
time, so that at rate 1 every frame is stamped with the wall time it is played at; bag messages
are restamped ``stamp_origin + (stamp - first log time of the bag)``. The ready document's
``clock`` (``{"stamp_ns", "wall_ns", "rate"}``, sent when playback starts and at each rate
change) says which stamp is played at which wall time: the stages measure each frame's age at
publish from it (``nodes._age``), at any rate. With
``loop`` the trial repeats and the origin advances by the window's span plus one frame period per
pass, so stamps keep increasing; ``loop_for_s`` > 0 ends the repeats once that much wall time has
passed since playback started (the pass under way is completed), then the node says done as
after a single pass (a soak run of fixed length). Frames that are late are published late, never skipped
(``frames_dropped`` counts only failed publishes).

QoS depth (``qos_depth``, default :data:`STREAM_DEPTH`, 5000): a sample that the transport drops
(a busy subscriber's shared-memory port overflows) is resent from the publisher's history, so the
history has to hold every message published until the subscriber's acknowledgement; at ``rate``
10 (13,500 messages/s on the chiba trial) a depth of 100 lost 1-7 % of the frames to a recorder
on a 2-core machine, 1000 none; at 1000 Hz frames a subscriber that falls more than the depth
behind in a burst loses samples (1000 lost up to 4000 frames of a minute on 2 cores). ``plate_samples: all`` at real time (12,000 messages/s) is at the limit of a Python
subscriber: ``legfoot_recorder`` keeps up without a ``.rrd``, not always with one.

``wait_for_subscribers`` N > 0 holds playback until N subscribers are matched on
``/legfoot/markers`` (then at most 5 s more for N on every other stream topic; the latched ones
need no wait), so that no frame is lost to discovery. ``exit_when_done`` ends the process after the done message is acknowledged.

Once its publishers exist the node says so on ``/legfoot/source/ready`` (latched JSON,
``wire.ready_text``) with the number of force plates it publishes (``plates``, topics
plates 1..N of the cloud), the loaded ones (``plates_loaded``, vertical force >= 20 N at some sample) and
its ``state`` (``waiting`` for subscribers, ``playing``, ``done``). Topic names and QoS:
:mod:`legfoot_ros.wire`.

Parameters are declared with descriptors and validated; a bad value is refused with a reason (at
start-up the node then exits with status 2 and the reason on stderr).
"""

from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from std_msgs.msg import String

from legfoot_ros import wire
from legfoot_ros.files.atomic import write_summary
from legfoot_ros.wire.node_params import MARKER_SOURCE
from legfoot_ros.wire import DIAGNOSTICS_TOPIC, LAB_FRAME, LATCHED_TOPICS, MARKER_LABELS_TOPIC, MARKERS_TOPIC, forceplate_topic
from legfoot_ros.nodes import _qos
from legfoot_ros.nodes import messages as mm
from legfoot_ros.nodes._age import AgeStats
from legfoot_ros.nodes._ready import Readiness
from legfoot_ros.nodes._parent import launcher_gone, launcher_watch, take_stop_signals
from legfoot_ros.nodes._run import TimersEndFirst, settle_after_start_up
from legfoot_ros.nodes._timing import FrameClock
from legfoot_ros.nodes.params import TableParameters, node_kwargs

NODE_NAME = wire.NODE_NAMES["marker_source"]
DONE_TOPIC = wire.SOURCE_DONE_TOPIC
CAPTURE_SUFFIXES = (".c3d", ".tsv", ".trc")
#: Topics of a bag that are not replayed (the node publishes its own).
NOT_REPLAYED = frozenset({DIAGNOSTICS_TOPIC, wire.SOURCE_DONE_TOPIC, wire.FILTER_DONE_TOPIC,
                          wire.DYNAMICS_DONE_TOPIC, *wire.READY_TOPICS})
SUBSCRIBER_GRACE_S = 5.0
LAUNCHER_WAIT_S = 10.0
"""How long a source started by a launcher waits for the launcher's watch to listen before its
stream starts (``_ready.Readiness.await_listener``), s; then it starts anyway and says so."""
ACK_WAIT_S = 5.0
"""At the end of the input, how long the source waits for its subscribers to acknowledge what it
published before it ends (all publishers together), s."""
ACK_SLICE_S = 0.05


def await_launcher(node: Node, readiness: Readiness, stop: threading.Event) -> float | None:
    """Before a source's stream: wait (at most ``LAUNCHER_WAIT_S``) for the watch of the launcher
    that started ``node`` to listen to its ready topic, so that DDS opens that participant's port
    before the first frame, not during the stream (``nodes._ready``); warn when it did not. The
    seconds waited; None for a node no launcher started, or when the wait ran out or was stopped."""
    name = launcher_watch()
    if name is None:
        return None
    waited = readiness.await_listener(name, LAUNCHER_WAIT_S, stop)
    if waited is None and not stop.is_set():
        node.get_logger().warning(f"starting the stream although the launcher's watch ({name}) has not subscribed to "
                                  f"{_qos.wire_name(node, wire.ready_topic('source'))} after {LAUNCHER_WAIT_S:g} s: "
                                  "frames may be held up to 0.7 s when it does")
    return None if waited is None else round(waited, 4)


def wait_acked(pubs: list, timeout_s: float) -> bool:
    """Wait up to ``timeout_s`` in all until every subscriber of each of ``pubs`` acknowledged what
    it published; True if they all did. In slices of ``ACK_SLICE_S``: rclpy holds the GIL while it
    waits, and the node's executor must get it between them (its heartbeat: a reader that died
    unannounced is acknowledged by no one until DDS drops it)."""
    deadline = time.monotonic() + timeout_s
    for pub in pubs:
        while not pub.wait_for_all_acked(Duration(seconds=ACK_SLICE_S)):
            if time.monotonic() >= deadline:
                return False
    return True


class SourceError(ValueError):
    """The input cannot be replayed as asked (names the parameter and the reason)."""


# ----------------------------------------------------------------------------------- the playlist

@dataclass
class Event:
    """What is published at one instant of trial time: ``build(origin_ns)`` -> [(topic, msg)]."""

    t_s: float
    build: Callable[[int], list[tuple[str, Any]]]
    marker_frame: bool


@dataclass
class Playlist:
    """A replayable input: topics and types, latched messages (published once) and the events."""

    description: str
    topics: dict[str, type]
    latched: dict[str, type]
    events: list[Event]
    latched_messages: Callable[[], list[tuple[str, Any]]] = lambda: []
    period_s: float = 0.0
    notes: list[str] = field(default_factory=list)
    plates_loaded: tuple[int, ...] | None = None
    """Numbers of the plates that carry a load (None: not known)."""
    plates: int = 0
    """Force plates published (points of the plate cloud, plates 1..N)."""
    rate_hz: float = 0.0
    """The capture rate of the frames, Hz, as the file states it (0: not stated: a recording)."""

    @property
    def span_s(self) -> float:
        return self.events[-1].t_s - self.events[0].t_s if self.events else 0.0


def _window(t: np.ndarray, start_s: float, stop_s: float, t0: float | None = None) -> np.ndarray:
    """Indices of the times ``t`` within [start_s, stop_s] after ``t0`` (default t[0])."""
    if t0 is None:
        t0 = float(t[0]) if t.size else 0.0
    rel = t - t0
    keep = rel >= start_s - 1e-9
    if stop_s >= 0:
        keep &= rel <= stop_s + 1e-9
    return np.flatnonzero(keep)


def capture_playlist(path: Path, markers: str, static: str, start_s: float, stop_s: float,
                     plate_samples: str, marker_units: str = "", plate_topics: bool = False) -> Playlist:
    """The playlist of a capture file: one event per camera frame (markers of every side of the
    map; the plate cloud of every plate's box-averaged wrench and COP; with ``plate_topics`` each
    plate's wrench and COP on its own topics too, and with ``plate_samples`` 'all' every sample of
    that frame there). ``marker_units``: the files' marker unit in place of theirs ('' : theirs,
    checked)."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.plate_inventory import loaded_plates
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.errors import LegfootError
    from legfoot_ros.core.forceplates import resample_plate, with_outline
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS, apply_marker_map

    if not markers:
        raise SourceError(f"markers: a marker map (shipped name or YAML path) is needed to replay the capture "
                          f"file {path}")
    try:
        mmap = load_marker_map(markers)
        trial = read_trial(path, marker_units=marker_units or None)
        static_trial = read_trial(static, marker_units=marker_units or None) if static else None
    except (ValueError, OSError, LegfootError) as exc:  # the readers' errors name the file and the field
        raise SourceError(str(exc)) from exc
    sides = [s for s in ("right", "left") if s in mmap.sides]
    n_frames = len(trial.markers.time_s)
    clouds = []
    for side in sides:
        try:
            pm = apply_marker_map(trial.markers, mmap, side,
                                  static=None if static_trial is None else static_trial.markers, source=str(path))
        except ValueError as exc:
            raise SourceError(str(exc)) from exc
        nan = np.full((n_frames, 3), np.nan)
        clouds.append(np.stack([pm.positions.get(m, nan) for m in PROTOCOL_MARKERS], axis=1))
    positions = np.concatenate(clouds, axis=1)                       # (F, 13 * sides, 3)
    labels = mm.leg_labels(sides)
    t = np.asarray(trial.markers.time_s, dtype=float)
    frames = _window(t, start_s, stop_s)
    if frames.size == 0:
        raise SourceError(f"start_s/stop_s: the window [{start_s}, {stop_s}] s holds no frame of {path} "
                          f"(0 to {t[-1] - t[0]:.3f} s)")
    period = 1.0 / float(trial.markers.rate_hz)
    cloud_t = mm.message_class("sensor_msgs/msg/PointCloud2")
    topics: dict[str, type] = {MARKERS_TOPIC: cloud_t}
    wrench_t, point_t = mm.message_class("geometry_msgs/msg/WrenchStamped"), mm.message_class(
        "geometry_msgs/msg/PointStamped")
    per_plate = plate_topics or plate_samples == "all"
    n_plates = len(trial.plates)
    framed = np.full((n_frames, max(n_plates, 1), 9), np.nan)   # per camera frame, every plate (the cloud)
    samples = []                                                # plate_samples all: every sample
    outlines = []
    for n, plate in enumerate(trial.plates, start=1):
        plate = with_outline(plate)[0]  # as `legfoot process` takes a plate without corners
        outlines.append(np.asarray(plate.corners_m, dtype=float).tolist())
        if per_plate:
            topics[forceplate_topic(n, "wrench")] = wrench_t
            topics[forceplate_topic(n, "cop")] = point_t
        avg = resample_plate(plate, t)
        framed[:, n - 1, 0:3], framed[:, n - 1, 3:6], framed[:, n - 1, 6:9] = avg.force_n, avg.cop_m, avg.free_moment_nm
        if plate_samples == "all":
            pt = np.asarray(plate.time_s, dtype=float)
            edges = np.concatenate(([-np.inf], 0.5 * (t[1:] + t[:-1]), [np.inf]))
            # the frame whose interval [edge, next edge) holds the sample; a sample on an edge (to
            # rounding) goes to the later frame
            owner = np.searchsorted(edges - 1e-9, pt, side="right") - 1
            starts = np.searchsorted(owner, np.arange(n_frames + 1), side="left")
            samples.append((n, pt, plate.force_n, plate.cop_m, plate.free_moment_nm, starts))
    if n_plates:
        topics[wire.FORCEPLATES_TOPIC] = cloud_t

    # one message per topic, refilled for every frame (published before the next is made)
    # (kept serialized: rclpy publishes the bytes as they are, messages.Serialized*)
    cloud_cdr = mm.SerializedCloud(positions.shape[1])
    plates_cdr = mm.SerializedPlates(n_plates) if n_plates else None
    plate_cdrs = {n: (mm.SerializedWrench(), mm.SerializedPoint()) for n in range(1, n_plates + 1)}

    def build(k: int) -> Callable[[int], list[tuple[str, Any]]]:
        def make(origin_ns: int) -> list[tuple[str, Any]]:
            stamp = origin_ns + mm.seconds_to_ns(t[k])
            out: list[tuple[str, Any]] = [(MARKERS_TOPIC, cloud_cdr.encode(positions[k], stamp))]
            if plates_cdr is not None:
                out.append((wire.FORCEPLATES_TOPIC, plates_cdr.encode(framed[k, :n_plates], stamp)))
            if plate_samples == "frame" and per_plate:
                for n in range(1, n_plates + 1):
                    w, c = plate_cdrs[n]
                    v = framed[k, n - 1]
                    out.append((forceplate_topic(n, "wrench"), w.encode(v[0:3], v[6:9], stamp)))
                    out.append((forceplate_topic(n, "cop"), c.encode(v[3:6], stamp)))
            for n, pt, force, cop, moment, starts in samples:
                for i in range(starts[k], starts[k + 1]):  # every sample: messages of their own
                    s = origin_ns + mm.seconds_to_ns(pt[i])
                    out.append((forceplate_topic(n, "wrench"), mm.wrench_msg(force[i], moment[i], s)))
                    out.append((forceplate_topic(n, "cop"), mm.point_msg(cop[i], s)))
            return out
        return make

    events = [Event(float(t[k]), build(int(k)), True) for k in frames]
    labels_type = mm.message_class("std_msgs/msg/String")
    what = f"{path.name}: {len(frames)} of {n_frames} frames at {trial.markers.rate_hz:g} Hz, sides {sides}, " \
           f"{len(trial.plates)} plates ({plate_samples})"
    return Playlist(what, topics, {MARKER_LABELS_TOPIC: labels_type}, events,
                    lambda: [(MARKER_LABELS_TOPIC, mm.labels_msg(labels, LAB_FRAME, outlines))], period,
                    list(trial.notes), loaded_plates(trial.plates), n_plates, float(trial.markers.rate_hz))


def bag_playlist(path: Path, start_s: float, stop_s: float, plate_topics: bool = False) -> Playlist:
    """The playlist of a rosbag2 directory: its messages grouped by log time, restamped (in their
    CDR bytes where the type starts with a header). A recording of the earlier layout, with the
    plates only on ``/legfoot/forceplate<n>/wrench`` and ``/cop``, is played with the plate cloud
    made of them (``wire.FORCEPLATES_TOPIC``) and its per-plate topics only with
    ``plate_topics``."""
    from rosbags.rosbag2 import Reader

    from legfoot_ros.files.errors import TrialFileError
    from legfoot_ros.recordings.recording import check_recording
    try:
        path = check_recording(path)
    except TrialFileError as exc:                   # damaged, empty or cut short: the one check of every reader
        raise SourceError(f"input: {exc}") from exc
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:                        # noqa: BLE001 - rosbags raises several types
        raise SourceError(f"input: {path}: not a readable rosbag2 recording ({exc})") from exc
    topics: dict[str, type] = {}
    latched: dict[str, type] = {}
    types: dict[str, str] = {}
    notes: list[str] = []
    conns = []
    try:
        for c in reader.connections:
            if c.topic in NOT_REPLAYED:
                continue
            try:
                cls = mm.message_class(c.msgtype)
            except mm.MessageError as exc:
                notes.append(f"{c.topic}: not replayed ({exc})")
                continue
            qos = getattr(c.ext, "offered_qos_profiles", None) or []
            durable = any(getattr(q.durability, "name", "").lower() == "transient_local" for q in qos)
            (latched if durable or c.topic in LATCHED_TOPICS else topics)[c.topic] = cls
            types[c.topic] = c.msgtype
            conns.append(c)
        raw = [(stamp, c.topic, bytes(data)) for c, stamp, data in reader.messages(connections=conns)] if conns else []
    finally:
        reader.close()
    if not raw:
        raise SourceError(f"input: {path}: the recording holds no message to replay")
    # the earlier layout: plates on topics of their own only (raw sources' wrench and COP, not /filtered)
    old_plates = sorted({n for tp in topics if (n := wire.plate_number(tp)) is not None
                         and tp in (forceplate_topic(n, "wrench"), forceplate_topic(n, "cop"))})
    n_plates = max(old_plates, default=0)
    convert = wire.FORCEPLATES_TOPIC not in topics and n_plates > 0
    if convert:
        topics[wire.FORCEPLATES_TOPIC] = mm.message_class("sensor_msgs/msg/PointCloud2")
        notes.append(f"{path}: plates 1..{n_plates} on topics of their own: played as {wire.FORCEPLATES_TOPIC}")
        if not plate_topics:
            for n in old_plates:
                for kind in ("wrench", "cop"):
                    topics.pop(forceplate_topic(n, kind), None)
    elif wire.FORCEPLATES_TOPIC in topics:
        n_plates = 0
    raw.sort(key=lambda r: r[0])
    t0 = raw[0][0]
    classes = {**topics, **latched}
    groups: dict[int, list[tuple[str, bytes]]] = {}
    latched_raw: list[tuple[str, bytes]] = []
    first_latched: set[str] = set()
    for stamp, topic, data in raw:
        if topic in latched and topic not in first_latched:
            latched_raw.append((topic, data))          # the first latched message goes out before playback
            first_latched.add(topic)
            continue
        groups.setdefault(stamp, []).append((topic, data))
    stamps = np.array(sorted(groups), dtype=np.int64)
    rel = (stamps - t0) / 1e9
    keep = _window(rel, start_s, stop_s, 0.0)
    if keep.size == 0:
        raise SourceError(f"start_s/stop_s: the window [{start_s}, {stop_s}] s holds no message of {path}")
    plates_cdr = mm.SerializedPlates(n_plates) if convert else None
    if plates_cdr is None and wire.FORCEPLATES_TOPIC in topics:
        n_plates = next((int(mm.plates_from_raw(d)[1].shape[0]) for _, tp, d in raw if tp == wire.FORCEPLATES_TOPIC), 0)

    def restamp(topic: str, data: bytes, origin_ns: int) -> Any:
        msgtype = types.get(topic, "")
        if msgtype in mm.HEADER_FIRST_TYPES:
            stamp, _ = mm.header_of_raw(data, topic)
            return mm.with_stamp(data, origin_ns + (stamp - t0))
        msg = deserialize_message(data, classes[topic])
        for h in [getattr(msg, "header", None), *(getattr(m, "header", None) for m in getattr(msg, "markers", ()))]:
            if h is not None and hasattr(h, "stamp"):
                h.stamp = mm.time_msg(origin_ns + (mm.stamp_ns_of(h.stamp) - t0))
        return msg

    def build(items: list[tuple[str, bytes]]) -> Callable[[int], list[tuple[str, Any]]]:
        plate_items = [(tp, d) for tp, d in items if convert and wire.plate_number(tp) in old_plates
                       and tp in (forceplate_topic(wire.plate_number(tp), "wrench"),
                                  forceplate_topic(wire.plate_number(tp), "cop"))]
        marker_stamp = next((mm.header_of_raw(d, tp)[0] for tp, d in items if tp == MARKERS_TOPIC), None)

        def make(origin_ns: int) -> list[tuple[str, Any]]:
            out = [(topic, restamp(topic, data, origin_ns)) for topic, data in items if topic in classes]
            if plates_cdr is not None and plate_items and marker_stamp is not None:
                plates = np.full((n_plates, 9), np.nan)
                for tp, d in plate_items:
                    n = wire.plate_number(tp)
                    if tp == forceplate_topic(n, "wrench"):
                        _, f, m = mm.wrench_from_raw(d)
                        plates[n - 1, 0:3], plates[n - 1, 6:9] = f, m
                    else:
                        plates[n - 1, 3:6] = mm.point_from_raw(d)[1]
                out.append((wire.FORCEPLATES_TOPIC, plates_cdr.encode(plates, origin_ns + (marker_stamp - t0))))
            return out
        return make

    events = [Event(float(rel[i]), build(groups[int(stamps[i])]), any(tp == MARKERS_TOPIC for tp, _ in
                                                                       groups[int(stamps[i])])) for i in keep]
    marker_times = [e.t_s for e in events if e.marker_frame]
    period = float(np.median(np.diff(marker_times))) if len(marker_times) > 1 else 0.0

    def latched_messages() -> list[tuple[str, Any]]:
        return [(topic, deserialize_message(data, classes[topic])) for topic, data in latched_raw]

    what = f"{path.name}: rosbag2, {len(events)} instants, {sum(len(groups[int(stamps[i])]) for i in keep)} " \
           f"messages on {len(classes)} topics"
    return Playlist(what, topics, latched, events, latched_messages, period, notes, None, n_plates)


def load_playlist(input_path: str, markers: str, static: str, start_s: float, stop_s: float,
                  plate_samples: str, marker_units: str = "", plate_topics: bool = False) -> Playlist:
    p = Path(input_path)
    if p.suffix.lower() == ".mcap" and p.is_file():
        p = p.parent
    if p.is_dir() and not markers:
        return bag_playlist(p, start_s, stop_s, plate_topics)
    # a capture file, or a recording with a marker map: its (lab's own) labels are mapped onto
    # the protocol and its plates resampled per camera frame, as for a capture file
    return capture_playlist(p, markers, static, start_s, stop_s, plate_samples, marker_units, plate_topics)


# ----------------------------------------------------------------------------------------- the node

def input_file(v: str) -> str:
    """The named check of ``input`` (not a range): a capture file or a rosbag2 recording ('' when so)."""
    if not v:
        return "required: a capture file (.c3d, .tsv, .trc) or a rosbag2 directory"
    path = Path(v)
    if not path.exists():
        return f"{v}: no such file or directory"
    if path.is_file() and path.suffix.lower() not in CAPTURE_SUFFIXES + (".mcap",):
        return (f"{v}: expected a capture file ({', '.join(CAPTURE_SUFFIXES)}) or a rosbag2 directory, "
                f"got a {path.suffix or 'suffix-less'} file")
    if path.is_dir() and not (path / "metadata.yaml").is_file() and not list(path.glob("*.mcap")):
        return f"{v}: a directory but not a rosbag2 recording (no metadata.yaml or .mcap)"
    return ""


def static_file(v: str) -> str:
    """The named check of ``static``: '' (none) or an existing file."""
    return f"expected '' or a static trial file, got {v!r} (no such file)" if v and not Path(v).is_file() else ""


class MarkerSourceNode(TimersEndFirst, TableParameters, Node):
    """Replays ``input`` (see the module docstring) once the parameters are valid. Keyword
    arguments: the parameters of ``node_params.MARKER_SOURCE`` (``input=path, rate=0.0``) and
    those of ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...)."""

    PARAMS = MARKER_SOURCE

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs(MARKER_SOURCE, kwargs))
        self.declare_table({"input": input_file, "static": static_file})
        self.add_post_set_parameters_callback(self._apply)
        g = self.get_parameter
        self.rate = float(g("rate").value)
        self.loop = bool(g("loop").value)
        self.loop_for_s = float(g("loop_for_s").value)
        self.exit_when_done = bool(g("exit_when_done").value)
        self.wait_for = int(g("wait_for_subscribers").value)
        self._origin_param = float(g("stamp_origin").value)
        self.playlist = load_playlist(str(g("input").value), str(g("markers").value), str(g("static").value),
                                      float(g("start_s").value), float(g("stop_s").value),
                                      str(g("plate_samples").value), str(g("marker_units").value),
                                      bool(g("plate_topics").value))
        depth = int(g("qos_depth").value)
        # the playlist's canonical topics (/legfoot/...) go out under this node's namespace
        self._pubs = {topic: self.create_publisher(cls, _qos.wire_name(self, topic), _qos.stream(depth))
                      for topic, cls in self.playlist.topics.items()}
        self._pubs.update({topic: self.create_publisher(cls, _qos.wire_name(self, topic), _qos.latched())
                           for topic, cls in self.playlist.latched.items()})
        self._diag_pub = self.create_publisher(mm.message_class(wire.DIAGNOSTIC_ARRAY), DIAGNOSTICS_TOPIC,
                                               _qos.stream(depth))
        self._done_pub = self.create_publisher(String, _qos.wire_name(self, DONE_TOPIC), _qos.latched())
        self.counts: dict[str, int] = {topic: 0 for topic in self._pubs}
        self.frames_total = sum(e.marker_frame for e in self.playlist.events)
        self.frames_published = 0
        self.clock = FrameClock()
        self.frames_dropped = 0
        self.frames_late = 0
        self.launcher_wait_s: float | None = None
        """How long the stream waited for the launcher's watch to listen (``await_launcher``), s."""
        self.age = AgeStats(float(g("late_ms").value))
        """Publish time minus due time of each frame (the source's own lateness)."""
        self.passes = 0
        self.state = "waiting" if self.wait_for else "starting"
        self.finished = False
        self._stopped_summary = False
        self.done_text = ""
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._t_start: float | None = None
        self._t_end: float | None = None
        self._trial_played_s = 0.0
        self._last_diag = (time.monotonic(), 0)
        self.get_logger().info(f"replaying {self.playlist.description} at rate {self.rate:g}"
                               + (f", waiting for {self.wait_for} subscriber(s) on {MARKERS_TOPIC}"
                                  if self.wait_for else ""))
        for note in self.playlist.notes:
            self.get_logger().debug(note)
        self.create_timer(1.0, self._publish_diagnostics)
        self.readiness = Readiness(self, "source")
        self.readiness.start(state=self.state, input=str(g("input").value), plates=self.playlist.plates,
                             plates_loaded=None if self.playlist.plates_loaded is None
                             else list(self.playlist.plates_loaded), plates_from="input",
                             marker_frames=self.frames_total, frame_rate_hz=self.playlist.rate_hz or None)
        self._thread = threading.Thread(target=self._play_guarded, name="legfoot_marker_source_play", daemon=True)
        self._thread.start()

    # -- parameters
    def _apply(self, params: list[Parameter]) -> None:
        """post-set callback: the parameters that may change while playing (rate, loop)."""
        for p in params:
            if p.name == "rate":
                self.rate = float(p.value)
            elif p.name == "loop":
                self.loop = bool(p.value)

    # -- playback
    def _play_guarded(self) -> None:
        try:
            self._play()
        except Exception as exc:                         # noqa: BLE001 - report and end, never hang
            if not self._stop.is_set():
                self.get_logger().error(f"playback failed: {type(exc).__name__}: {exc}")
                self.state = "failed"
                self.readiness.set(state=self.state)
                self.finished = True

    def _publish(self, topic: str, msg: Any) -> bool:
        try:
            self._pubs[topic].publish(msg)
        except Exception as exc:                         # noqa: BLE001 - a context shut down mid-publish
            if not self._stop.is_set():
                self.get_logger().warning(f"{topic}: publish failed: {exc}")
            return False
        with self._lock:
            self.counts[topic] += 1
        return True

    def _wait_for_subscribers(self) -> None:
        """Hold playback until ``wait_for`` subscribers are matched on the markers, then at most
        ``SUBSCRIBER_GRACE_S`` for as many on the other stream topics (the latched ones need no
        wait: a subscriber that comes later gets their message)."""
        if self.wait_for <= 0:
            return
        markers = self._pubs.get(MARKERS_TOPIC)
        while markers is not None and not self._stop.is_set() and markers.get_subscription_count() < self.wait_for:
            time.sleep(0.01)
        streams = {t: p for t, p in self._pubs.items() if t not in self.playlist.latched}
        deadline = time.monotonic() + SUBSCRIBER_GRACE_S
        while not self._stop.is_set() and time.monotonic() < deadline and any(
                p.get_subscription_count() < self.wait_for for p in streams.values()):
            time.sleep(0.01)
        short = {t: p.get_subscription_count() for t, p in streams.items()
                 if p.get_subscription_count() < self.wait_for}
        if short:
            self.get_logger().info(f"playing although these topics have fewer than {self.wait_for} subscribers "
                                   f"after {SUBSCRIBER_GRACE_S:g} s: {short}")

    def _play(self) -> None:
        self._wait_for_subscribers()
        self.launcher_wait_s = await_launcher(self, self.readiness, self._stop)
        if self._stop.is_set():
            return
        events = self.playlist.events
        t_first = events[0].t_s
        pass_s = self.playlist.span_s + self.playlist.period_s   # trial time of one pass (loop)
        for topic, msg in self.playlist.latched_messages():
            self._publish(topic, msg)
        self.state = "playing"
        self.get_logger().info("playing")
        late_s = max(self.playlist.period_s, 0.005)
        # one anchor for the whole run (re-anchored only when the rate changes): frame k of pass p
        # is due at anchor_wall + (p * pass_s + t_k - anchor_t) / rate; its stamp is origin + that
        # trial time. The origin is taken now, after the latched messages went out, so that a stamp
        # is the wall time its frame is played at (at rate 1).
        now_wall, now_mono = time.time_ns(), time.monotonic()
        origin_ns = now_wall - mm.seconds_to_ns(t_first) if self._origin_param < 0 else \
            mm.seconds_to_ns(self._origin_param)
        anchor_mono, anchor_t, rate = now_mono, t_first, self.rate
        self._state_clock(origin_ns + mm.seconds_to_ns(anchor_t), now_wall, rate)
        self._t_start = now_mono
        while not self._stop.is_set():
            offset_s = self.passes * pass_s
            for ev in events:
                if self._stop.is_set():
                    return
                t_ev = offset_s + ev.t_s
                if self.rate != rate:                 # re-anchor on a rate change
                    anchor_mono, anchor_t, rate = time.monotonic(), t_ev, self.rate
                    self._state_clock(origin_ns + mm.seconds_to_ns(anchor_t), time.time_ns(), rate)
                if rate > 0:
                    due = anchor_mono + (t_ev - anchor_t) / rate
                    wait = due - time.monotonic()
                    if wait > 0:
                        self._stop.wait(wait)
                    elif -wait > late_s and ev.marker_frame:
                        self.frames_late += 1
                    if ev.marker_frame:
                        self.age.add(max(0.0, -1e3 * (due - time.monotonic())))
                ok = True
                messages = ev.build(origin_ns + mm.seconds_to_ns(offset_s))
                t_ns = time.monotonic_ns()
                for topic, msg in messages:
                    ok &= self._publish(topic, msg)
                if ev.marker_frame:
                    stamp = next((mm.stamp_ns_of(m) if not isinstance(m, bytes) else mm.header_of_raw(m)[0]
                                  for tp, m in messages if tp == MARKERS_TOPIC), None)
                    if stamp is not None:
                        self.clock.mark(stamp, stamp, t_ns)
                    if ok:
                        self.frames_published += 1
                    else:
                        self.frames_dropped += 1
                self._trial_played_s = t_ev - t_first
            self.passes += 1
            if not self.loop or (self.loop_for_s > 0 and time.monotonic() - self._t_start >= self.loop_for_s):
                break
        self._t_end = time.monotonic()
        self._finish()

    def _state_clock(self, stamp_ns: int, wall_ns: int, rate: float) -> None:
        """Say on the ready topic how stamps map to the wall clock (``_age.SourceClock``): the
        frame stamped ``stamp_ns`` is played at ``wall_ns``, and ``rate`` stamp seconds per second
        after it."""
        self.readiness.set(state=self.state, clock={"stamp_ns": int(stamp_ns), "wall_ns": int(wall_ns),
                                                    "rate": float(rate)})

    def _summary(self, stopped_early: bool = False) -> dict:
        """What was played (written to ``summary_path`` and sent as the done message)."""
        elapsed = 0.0 if self._t_start is None else (self._t_end or time.monotonic()) - self._t_start
        with self._lock:
            counts = dict(self.counts)
        summary = {"node": self.get_name(), "input": str(self.get_parameter("input").value),
                   "published": counts, "marker_frames": self.frames_published,
                   "frames_dropped": self.frames_dropped, "frames_late": self.frames_late,
                   "launcher_wait_s": self.launcher_wait_s,
                   "age_at_publish": self.age.stats(),
                   "passes": self.passes, "wall_s": round(elapsed, 4),
                   "rate_achieved": round(self._trial_played_s / elapsed, 4) if elapsed > 0 else None,
                   "stopped_early": stopped_early}
        path = str(self.get_parameter("summary_path").value)
        if path:
            write_summary(path, summary, self.get_name())
        return summary

    def _finish(self) -> None:
        summary = self._summary()
        elapsed, counts = summary["wall_s"], summary["published"]
        self.done_text = json.dumps(summary)
        self._done_pub.publish(String(data=self.done_text))
        self.state = "done"
        self.readiness.set(state=self.state)
        self._publish_diagnostics()
        self.get_logger().info(f"done: {self.frames_published} marker frames in {elapsed:.3f} s; {counts}")
        if self.exit_when_done:
            wait_acked([*self._pubs.values(), self._done_pub], ACK_WAIT_S)
            self.finished = True

    # -- diagnostics
    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        t_prev, n_prev = self._last_diag
        fps = (self.frames_published - n_prev) / (now - t_prev) if now > t_prev else 0.0
        self._last_diag = (now, self.frames_published)
        elapsed = ((self._t_end or now) - self._t_start) if self._t_start else 0.0
        level = 0 if self.frames_dropped == 0 and self.state != "failed" else (2 if self.state == "failed" else 1)
        with self._lock:
            published = sum(self.counts.values())
        status = {"name": f"{self.get_name()}: playback", "level": level, "hardware_id": NODE_NAME,
                  "message": self.state,
                  "values": {"frames_published": str(self.frames_published), "frames_total": str(self.frames_total),
                             "frames_dropped": str(self.frames_dropped), "frames_late": str(self.frames_late),
                             "messages_published": str(published), "rate_achieved_fps": f"{fps:.1f}",
                             "rate_factor": f"{self._trial_played_s / elapsed:.3f}" if elapsed > 0 else "",
                             "rate_requested": f"{self.rate:g}", "passes": str(self.passes)}}
        try:
            self._diag_pub.publish(mm.diagnostics_msg([status], time.time_ns()))
        except Exception:                               # noqa: BLE001 - shutting down
            pass

    def stop(self) -> None:
        """Stop playback (idempotent) and join the playback thread; stopped before the end (a
        signal), the summary of what was played is written with ``stopped_early`` and sent as the
        done message (acknowledged within 2 s), so the stages flush what they hold, as at the end."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)
        if self.state not in ("done", "failed") and not self._stopped_summary:
            self._stopped_summary = True
            self._t_end = self._t_end or time.monotonic()
            if self._t_start is not None:  # something was played: the stages are told how much
                self.done_text = json.dumps(self._summary(stopped_early=True))
                try:
                    self._done_pub.publish(String(data=self.done_text))
                    self._done_pub.wait_for_all_acked(Duration(seconds=2.0))
                except Exception:                    # noqa: BLE001 - the context is shutting down
                    pass
            else:
                self._summary(stopped_early=True)


def main(args: list[str] | None = None) -> int:
    """Console entry point: ``legfoot_marker_source --ros-args -p input:=... -p markers:=...``.

    SIGINT and SIGTERM only set a flag (rclpy's own handler would shut the context down first),
    so that a source stopped early can still send its done message (``MarkerSourceNode.stop``)."""
    from rclpy.signals import SignalHandlerOptions

    stopped = {"signal": None}
    # before rclpy: a signal during the start-up (held blocked by the launcher until now) sets the flag
    finished = take_stop_signals(lambda signum, _f: stopped.__setitem__("signal", signum))
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    status = 0
    try:
        node = MarkerSourceNode()
        settle_after_start_up()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not node.finished and not launcher_gone() and stopped["signal"] is None:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (InvalidParameterValueException, InvalidParameterTypeException, SourceError) as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        status = 2
    finally:
        if node is not None:
            node.stop()
            timing = str(node.get_parameter("timing_path").value)
            if timing:
                node.clock.save(timing)
            node.destroy_node()
        rclpy.try_shutdown()
        finished()
    return status


if __name__ == "__main__":
    sys.exit(main())
