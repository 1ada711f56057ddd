"""The wire contract of the legfoot graph: what goes over ROS 2 between the nodes, the recorder,
the recordings and the launcher. One module, imported by all of them, so a name, a QoS or a
layout is written once.

No rclpy here (plain constants and small functions; numpy for the cloud's point dtype): the
recording adapter and the launcher import it without ROS, and the nodes turn the QoS data into
``rclpy.qos.QoSProfile`` with :func:`legfoot_ros.nodes._qos.profile`.

* **Topics**: :data:`MARKERS_TOPIC` and the other ``*_TOPIC`` constants, :func:`forceplate_topic`,
  :func:`reaction_topic`, :func:`done_topic`, :func:`ready_topic` are the *canonical* names, those
  of the default namespace :data:`NAMESPACE` (``/legfoot``); :func:`plate_number` reads a plate
  topic back. A ROS 2 name token cannot start with a digit, hence ``/legfoot/forceplate<n>/...``.
  On the wire a node puts them under its own namespace (:func:`in_namespace`: ``-r
  __ns:=/subj1`` gives ``/subj1/markers``; a node started without one uses ``/legfoot``); a leg's
  dynamics node of a both-legs graph lives in ``<ns>/right`` or ``<ns>/left`` (:func:`leg_topic`).
  Recordings keep the canonical names (``/legfoot/...``, ``/legfoot/right/...``), whatever
  namespace the graph ran in, so every reader and replay reads them alike.
* **QoS** as data (:class:`Qos`): :data:`STREAM_QOS` (reliable, volatile, keep last
  :data:`STREAM_DEPTH`), :data:`LATCHED_QOS` (reliable, transient local, keep last 1),
  :data:`CONTROL_QOS` (best effort, keep last 1), :data:`RECORDED_STREAM_QOS` (what a
  recording offers for its stream topics); :func:`topic_qos` gives a topic's profile.
* **Frame ids**: :data:`LAB_FRAME` (Z up, SI) for every stamped message with a frame.
* **Marker cloud layout**: :data:`CLOUD_FIELDS`, :data:`CLOUD_POINT_DTYPE`; the labels message
  (:func:`labels_text`, :func:`parse_labels_text`) and the source's labels :func:`leg_labels`.
* **Row clouds** (:class:`RowCloud`: one point of float64 values and a uint32 index per row,
  80-byte points): the force plates of a frame (:data:`PLATE_CLOUD`, :data:`FORCEPLATES_TOPIC`)
  and the joint reactions of a frame (:data:`REACTIONS_CLOUD`, :data:`REACTIONS_TOPIC`,
  :func:`reaction_rows`).
* **Reported joints**: :data:`REPORTED_JOINTS` (= ``core.conventions.DOF_NAMES``, the names
  and order of every JointState), :data:`REACTION_JOINTS` (the points of the reactions cloud:
  the core's four joints and the knee), :data:`SEGMENT_BODIES` (the poses of :data:`SEGMENTS_TOPIC`).
* **Readiness and the end of a stream**: every node publishes a latched JSON document on
  ``/legfoot/<role>/ready`` (:func:`ready_topic`, :func:`ready_text`) once its subscriptions
  exist and, where it matters, its inputs are matched; the stages say
  ``/legfoot/<role>/done`` (latched JSON with their frame counts) at the end of a stream.
  :data:`RECORDED_OUTPUTS` are the outputs the recorder must hear before the source plays.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Final

import numpy as np

from legfoot_ros.core.conventions import DOF_NAMES
from legfoot_ros.core.conventions import REACTION_JOINTS as _CORE_REACTION_JOINTS

__all__ = [
    "NAMESPACE", "LAB_FRAME", "MARKERS_TOPIC", "FILTERED_SUFFIX", "MARKERS_FILTERED_TOPIC", "MARKER_LABELS_TOPIC",
    "JOINT_STATES_TOPIC", "JOINT_STATES_BEST_EFFORT_TOPIC", "SEGMENTS_TOPIC", "VISUALIZATION_TOPIC", "DIAGNOSTICS_TOPIC", "SUMMARY_TOPIC",
    "SUBJECT_TOPIC", "FORCEPLATES_TOPIC", "FORCEPLATES_FILTERED_TOPIC", "FORCEPLATE_PREFIX", "FORCEPLATE_KINDS", "ROLES", "NODE_NAMES", "SOURCE_DONE_TOPIC",
    "FILTER_DONE_TOPIC", "DYNAMICS_DONE_TOPIC", "READY_TOPICS", "READY_PATTERN", "HEARTBEAT_PERIOD_S", "RECORDED_OUTPUTS", "LATCHED_TOPICS",
    "forceplate_topic", "reaction_topic", "done_topic", "ready_topic", "recording_name", "plate_number", "filtered",
    "Qos", "STREAM_DEPTH", "STREAM_QOS", "LATCHED_QOS", "CONTROL_QOS", "RECORDED_STREAM_QOS", "stream_qos",
    "topic_qos", "POINT_CLOUD2", "WRENCH_STAMPED", "POINT_STAMPED", "JOINT_STATE", "POSE_ARRAY",
    "DIAGNOSTIC_ARRAY", "STRING", "MARKER_ARRAY", "graph_topics", "POINTFIELD_UINT32", "POINTFIELD_FLOAT32", "POINTFIELD_FLOAT64", "CLOUD_FIELDS",
    "PLATE_CLOUD_FIELDS", "PLATE_POINT_DTYPE", "PLATE_POINT_STEP", "RowCloud", "PLATE_CLOUD", "REACTIONS_CLOUD",
    "REACTIONS_TOPIC", "REACTION_CLOUD_FIELDS", "REACTION_POINT_DTYPE", "REACTION_POINT_STEP", "reaction_rows",
    "CLOUD_POINT_DTYPE", "CLOUD_POINT_STEP", "labels_text", "parse_labels_text", "plate_outlines_of", "leg_labels", "REPORTED_JOINTS",
    "DOF_NAMES", "REACTION_JOINTS", "SEGMENT_BODIES", "ready_text", "parse_ready", "WireError",
    "check_namespace", "relative", "in_namespace", "leg_topic", "dynamics_outputs", "leg_topics",
]


class WireError(ValueError):
    """A name, number or document that the contract does not allow (says what was expected)."""


# ------------------------------------------------------------------------------------------ frames

LAB_FRAME: Final = "lab"
"""frame_id of every stamped message with a frame: the lab, Z up, SI units."""

# ------------------------------------------------------------------------------------------ topics

NAMESPACE: Final = "/legfoot"
FILTERED_SUFFIX: Final = "/filtered"
"""Appended to a source topic for the filter node's output of it."""

MARKERS_TOPIC: Final = "/legfoot/markers"
MARKERS_FILTERED_TOPIC: Final = MARKERS_TOPIC + FILTERED_SUFFIX
MARKER_LABELS_TOPIC: Final = "/legfoot/markers/labels"
JOINT_STATES_TOPIC: Final = "/legfoot/joint_states"
JOINT_STATES_BEST_EFFORT_TOPIC: Final = JOINT_STATES_TOPIC + "/best_effort"
"""The same joint states, best effort keep last 1 (:data:`CONTROL_QOS`): for controllers."""
SEGMENTS_TOPIC: Final = "/legfoot/segments"
VISUALIZATION_TOPIC: Final = "/legfoot/visualization"
"""MarkerArray for rviz2 and Foxglove (markers, segments, GRF and reaction arrows; lab frame),
decimated by the dynamics node to its ``visualization_rate_hz``."""
DIAGNOSTICS_TOPIC: Final = "/diagnostics"
SUMMARY_TOPIC: Final = "/legfoot/summary"
"""Latched JSON summary of a ``legfoot process`` recording."""
SUBJECT_TOPIC: Final = "/legfoot/subject"
"""Latched JSON subject (mass_kg, height_m, foot_length_m) of the bundled synthetic recording."""

FORCEPLATES_TOPIC: Final = "/legfoot/forceplates"
"""Every force plate of one camera frame in one PointCloud2 (:data:`PLATE_CLOUD_FIELDS`: one
point per plate, its COP as x, y, z so that viewers draw it; the graph's plate input)."""
FORCEPLATES_FILTERED_TOPIC: Final = FORCEPLATES_TOPIC + FILTERED_SUFFIX
REACTIONS_TOPIC: Final = "/legfoot/reactions"
"""Every joint reaction of one frame in one PointCloud2 (:data:`REACTION_CLOUD_FIELDS`: one point
per joint of :data:`REACTION_JOINTS`, at the joint centre so that viewers draw it; the dynamics
node's reaction output, one message per frame with kinetics). The per-joint WrenchStamped
topics (:func:`reaction_topic`) are published only on request."""

FORCEPLATE_PREFIX: Final = "/legfoot/forceplate"
#: ``kind`` of :func:`forceplate_topic` -> topic suffix.
FORCEPLATE_KINDS: Final[Mapping[str, str]] = {
    "wrench": "wrench", "wrench_filtered": "wrench" + FILTERED_SUFFIX,
    "cop": "cop", "cop_filtered": "cop" + FILTERED_SUFFIX}

ROLES: Final[tuple[str, ...]] = ("source", "filter", "dynamics", "recorder")
"""The parts of the graph; ``/legfoot/<role>/ready`` and ``/legfoot/<role>/done`` are theirs."""
NODE_NAMES: Final[Mapping[str, str]] = {
    "marker_source": "legfoot_marker_source", "qtm_source": "legfoot_qtm_source", "filter": "legfoot_filter",
    "dynamics": "legfoot_dynamics", "recorder": "legfoot_recorder"}
"""ROS node names by module (both sources have the role 'source')."""


_TOKEN = r"[A-Za-z_][A-Za-z0-9_]*"


def check_namespace(namespace: str) -> str:
    """A ROS 2 namespace for the graph: absolute, tokens of letters, digits and underscores not
    starting with a digit (``/legfoot``, ``/lab1/subject_3``); a trailing slash is dropped."""
    import re

    ns = str(namespace).rstrip("/") if str(namespace) != "/" else "/"
    if ns == "/" or not re.fullmatch(rf"(/{_TOKEN})+", ns):
        raise WireError(f"namespace: expected an absolute ROS 2 namespace such as /legfoot or /lab1/subject_3 "
                        f"(tokens of letters, digits, _; not starting with a digit), got {namespace!r}")
    return ns


def relative(topic: str) -> str:
    """A canonical topic relative to :data:`NAMESPACE` (``/legfoot/markers`` -> ``markers``); a
    topic outside it (``/diagnostics``) is returned as it is, absolute."""
    return topic[len(NAMESPACE) + 1:] if topic.startswith(NAMESPACE + "/") else topic


def in_namespace(topic: str, namespace: str) -> str:
    """The name on the wire of canonical ``topic`` for a node in ``namespace`` (its ROS namespace;
    ``/`` or empty, a node started without one: :data:`NAMESPACE`). Topics outside
    :data:`NAMESPACE` (``/diagnostics``) stay where they are.

    >>> in_namespace("/legfoot/markers", "/subj1")
    '/subj1/markers'
    """
    rel = relative(topic)
    if rel.startswith("/"):
        return rel
    ns = namespace.rstrip("/") if namespace and namespace != "/" else NAMESPACE
    return f"{ns}/{rel}"


def leg_topic(topic: str, side: str) -> str:
    """The canonical name of a dynamics output of one leg of a both-legs graph: the leg's node
    lives in ``<namespace>/<side>``.

    >>> leg_topic("/legfoot/joint_states", "left")
    '/legfoot/left/joint_states'
    """
    if side not in ("right", "left"):
        raise WireError(f"side: expected 'right' or 'left', got {side!r}")
    rel = relative(topic)
    if rel.startswith("/"):
        raise WireError(f"{topic}: not a topic of the {NAMESPACE} namespace")
    return f"{NAMESPACE}/{side}/{rel}"


def _role(role: str) -> str:
    if role not in ROLES:
        raise WireError(f"node role: expected one of {list(ROLES)}, got {role!r}")
    return role


def done_topic(role: str) -> str:
    """``/legfoot/<role>/done``: latched JSON at the end of a stream (frames published; the next
    stage finishes once it has them all)."""
    return f"{NAMESPACE}/{_role(role)}/done"


def ready_topic(role: str) -> str:
    """``/legfoot/<role>/ready``: latched JSON (:func:`ready_text`) of a node that is up."""
    return f"{NAMESPACE}/{_role(role)}/ready"


def recording_name(segment: int) -> str:
    """The recorder's bag directory in its ``out`` for ``segment``: ``recording``, then
    ``recording.<n>`` for the n-th restart of a recorder by its launcher (the one before is left
    as it was cut)."""
    return "recording" if segment == 0 else f"recording.{segment}"


SOURCE_DONE_TOPIC: Final = done_topic("source")
FILTER_DONE_TOPIC: Final = done_topic("filter")
DYNAMICS_DONE_TOPIC: Final = done_topic("dynamics")
READY_TOPICS: Final[tuple[str, ...]] = tuple(ready_topic(r) for r in ROLES)
READY_PATTERN: Final = f"{NAMESPACE}/*/ready"
"""``fnmatch`` pattern of the ready topics (the recorder leaves them out)."""
HEARTBEAT_PERIOD_S: Final = 1.0
"""A node whose start-up is done publishes its ready document again this often, changed or not: its
heartbeat (a launcher that hears none from a node for a while treats it as dead), s."""

REACTION_JOINTS: Final[tuple[str, ...]] = (*_CORE_REACTION_JOINTS, "knee")
"""The joints of the reactions cloud (:data:`REACTIONS_TOPIC`, point i is joint i) and of the
per-joint ``/legfoot/reaction/<joint>`` topics: the core's four (``mtp``, ``midtarsal``,
``talocalcaneal``, ``talocrural``; force of the proximal on the distal body) and the knee
(force and moment of the thigh on the leg)."""


def forceplate_topic(n: int, kind: str = "wrench") -> str:
    """Topic of force plate ``n`` (1, 2, ... in the input's order): ``kind`` 'wrench', 'cop',
    'wrench_filtered' or 'cop_filtered'.

    >>> forceplate_topic(2, "wrench_filtered")
    '/legfoot/forceplate2/wrench/filtered'

    The plate number is part of the ``forceplate<n>`` token: ROS 2 rejects a name token that
    starts with a digit (``/legfoot/forceplate/2/...`` cannot be published or played back).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise WireError(f"force plate number: expected an integer >= 1, got {n!r}")
    if kind not in FORCEPLATE_KINDS:
        raise WireError(f"force plate topic kind: expected one of {sorted(FORCEPLATE_KINDS)}, got {kind!r}")
    return f"{FORCEPLATE_PREFIX}{int(n)}/{FORCEPLATE_KINDS[kind]}"


def plate_number(topic: str) -> int | None:
    """The plate number of a ``/legfoot/forceplate<n>/...`` topic, None for any other topic."""
    if not topic.startswith(FORCEPLATE_PREFIX):
        return None
    token = topic[len(FORCEPLATE_PREFIX):].split("/", 1)[0]
    return int(token) if token.isdigit() and int(token) >= 1 else None


def reaction_topic(joint: str) -> str:
    """Topic of one joint's reaction wrench (WrenchStamped), ``joint`` in :data:`REACTION_JOINTS`:
    published only on request (the dynamics node's ``reaction_topics``; recordings made before
    the reactions cloud, :data:`REACTIONS_TOPIC`, hold these).

    >>> reaction_topic("knee")
    '/legfoot/reaction/knee'
    """
    if joint not in REACTION_JOINTS:
        raise WireError(f"reaction joint: expected one of {list(REACTION_JOINTS)}, got {joint!r}")
    return f"{NAMESPACE}/reaction/{joint}"


def filtered(topic: str) -> str:
    """The filter node's output topic for a source topic (markers, plate wrench or COP)."""
    return topic + FILTERED_SUFFIX


RECORDED_OUTPUTS: Final[tuple[str, ...]] = (MARKERS_FILTERED_TOPIC, JOINT_STATES_TOPIC, SEGMENTS_TOPIC,
                                            REACTIONS_TOPIC)
"""Outputs of the filter and dynamics nodes that the recorder must hear (a matched publisher)
before the source plays, so that the recording misses no frame to discovery. Without a filter
node the ``/filtered`` ones are left out."""

LATCHED_TOPICS: Final[frozenset[str]] = frozenset({
    MARKER_LABELS_TOPIC, SUMMARY_TOPIC, SUBJECT_TOPIC, SOURCE_DONE_TOPIC, FILTER_DONE_TOPIC, DYNAMICS_DONE_TOPIC,
    *READY_TOPICS})
"""Topics published transient local (latched): a subscriber that comes later still gets them."""

# ---------------------------------------------------------------------------------------- QoS

_RELIABILITY = ("reliable", "best_effort")
_DURABILITY = ("volatile", "transient_local")
_HISTORY = ("keep_last", "keep_all")


@dataclass(frozen=True)
class Qos:
    """A QoS profile as plain data (the policy names of rosbag2's metadata); the nodes make an
    ``rclpy.qos.QoSProfile`` of it (``nodes._qos.profile``), the recordings their rosbag2
    metadata profile (``recordings.rosbag2_mcap.qos_profile_v9``)."""

    reliability: str
    durability: str
    history: str = "keep_last"
    depth: int = 1

    def __post_init__(self) -> None:
        if self.reliability not in _RELIABILITY:
            raise WireError(f"reliability: expected one of {_RELIABILITY}, got {self.reliability!r}")
        if self.durability not in _DURABILITY:
            raise WireError(f"durability: expected one of {_DURABILITY}, got {self.durability!r}")
        if self.history not in _HISTORY:
            raise WireError(f"history: expected one of {_HISTORY}, got {self.history!r}")
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 1:
            raise WireError(f"depth: expected an integer >= 1, got {self.depth!r}")

    def with_depth(self, depth: int) -> Qos:
        return replace(self, depth=int(depth))

    @property
    def latched(self) -> bool:
        return self.durability == "transient_local"


STREAM_DEPTH: Final = 5000
"""Keep-last depth of the reliable stream topics: 5 s of frames at 1000 Hz, so a subscriber may
fall that far behind in a burst (2 cores short for a moment) and catch up without losing a
sample; a sample the transport dropped is resent from the writer's history, so it has to hold
every message until it is acknowledged. The history only grows to it while a subscriber lags."""

STREAM_QOS: Final = Qos("reliable", "volatile", "keep_last", STREAM_DEPTH)
"""Markers, plates, their filtered versions, joint states, reactions, segments, visualization,
diagnostics."""
LATCHED_QOS: Final = Qos("reliable", "transient_local", "keep_last", 1)
"""Labels, summaries, done and ready documents (:data:`LATCHED_TOPICS`)."""
CONTROL_QOS: Final = Qos("best_effort", "volatile", "keep_last", 1)
""":data:`JOINT_STATES_BEST_EFFORT_TOPIC`: always the newest joint state, never a queue."""
RECORDED_STREAM_QOS: Final = Qos("reliable", "volatile", "keep_last", 10)
"""What a recording offers for its stream topics on playback (``ros2 bag play``)."""


def stream_qos(depth: int = STREAM_DEPTH) -> Qos:
    """:data:`STREAM_QOS` with another keep-last depth (a node's ``qos_depth``)."""
    return STREAM_QOS.with_depth(depth)


def topic_qos(topic: str) -> Qos:
    """The QoS a graph topic is published with: latched, control or stream."""
    if topic in LATCHED_TOPICS:
        return LATCHED_QOS
    if topic == JOINT_STATES_BEST_EFFORT_TOPIC:
        return CONTROL_QOS
    return STREAM_QOS


# -------------------------------------------------------------------------------- message types

POINT_CLOUD2: Final = "sensor_msgs/msg/PointCloud2"
WRENCH_STAMPED: Final = "geometry_msgs/msg/WrenchStamped"
POINT_STAMPED: Final = "geometry_msgs/msg/PointStamped"
JOINT_STATE: Final = "sensor_msgs/msg/JointState"
POSE_ARRAY: Final = "geometry_msgs/msg/PoseArray"
DIAGNOSTIC_ARRAY: Final = "diagnostic_msgs/msg/DiagnosticArray"
STRING: Final = "std_msgs/msg/String"
MARKER_ARRAY: Final = "visualization_msgs/msg/MarkerArray"


def dynamics_outputs() -> dict[str, str]:
    """The dynamics node's output topics (canonical, one leg in the graph's namespace) -> type
    (the per-joint reaction topics are published only on request, the reactions cloud always)."""
    out = {JOINT_STATES_TOPIC: JOINT_STATE, JOINT_STATES_BEST_EFFORT_TOPIC: JOINT_STATE, REACTIONS_TOPIC: POINT_CLOUD2}
    out.update({reaction_topic(joint): WRENCH_STAMPED for joint in REACTION_JOINTS})
    out.update({SEGMENTS_TOPIC: POSE_ARRAY, VISUALIZATION_TOPIC: MARKER_ARRAY, DYNAMICS_DONE_TOPIC: STRING})
    return out


def leg_topics(sides: Iterable[str]) -> dict[str, str]:
    """The outputs of one dynamics node per leg of ``sides``, each in ``<ns>/<side>``
    (:func:`leg_topic`) -> type."""
    return {leg_topic(t, side): kind for side in sides for t, kind in dynamics_outputs().items()}


def graph_topics(plates: int) -> dict[str, str]:
    """The data topics of the graph with plates 1..``plates`` -> message type (no ready topics;
    the per-plate and per-joint reaction topics are published only on request, the plate and
    reactions clouds always)."""
    out = {MARKERS_TOPIC: POINT_CLOUD2, MARKERS_FILTERED_TOPIC: POINT_CLOUD2, MARKER_LABELS_TOPIC: STRING,
           FORCEPLATES_TOPIC: POINT_CLOUD2, FORCEPLATES_FILTERED_TOPIC: POINT_CLOUD2}
    for n in range(1, int(plates) + 1):
        for kind in FORCEPLATE_KINDS:
            out[forceplate_topic(n, kind)] = WRENCH_STAMPED if kind.startswith("wrench") else POINT_STAMPED
    out[JOINT_STATES_TOPIC] = JOINT_STATE
    out[JOINT_STATES_BEST_EFFORT_TOPIC] = JOINT_STATE
    out[REACTIONS_TOPIC] = POINT_CLOUD2
    for joint in REACTION_JOINTS:
        out[reaction_topic(joint)] = WRENCH_STAMPED
    out[SEGMENTS_TOPIC] = POSE_ARRAY
    out[VISUALIZATION_TOPIC] = MARKER_ARRAY
    out[SUMMARY_TOPIC] = STRING
    out[SOURCE_DONE_TOPIC] = STRING
    out[FILTER_DONE_TOPIC] = STRING
    out[DYNAMICS_DONE_TOPIC] = STRING
    out[DIAGNOSTICS_TOPIC] = DIAGNOSTIC_ARRAY
    return out


# ------------------------------------------------------------------------------ the marker cloud

POINTFIELD_UINT32: Final = 6   # sensor_msgs/msg/PointField.UINT32
POINTFIELD_FLOAT32: Final = 7  # sensor_msgs/msg/PointField.FLOAT32
POINTFIELD_FLOAT64: Final = 8  # sensor_msgs/msg/PointField.FLOAT64

CLOUD_FIELDS: Final[tuple[tuple[str, int, int, int], ...]] = (
    ("x", 0, POINTFIELD_FLOAT32, 1), ("y", 4, POINTFIELD_FLOAT32, 1), ("z", 8, POINTFIELD_FLOAT32, 1),
    ("label_index", 12, POINTFIELD_UINT32, 1))
"""The marker cloud's PointFields (name, offset, datatype, count): an unordered cloud, height 1,
width M (one point per label), little endian, ``is_dense`` False (NaN points of occluded
markers are kept), point_step 16, row_step 16·M; point i has ``label_index`` i, its index in
the label list of :data:`MARKER_LABELS_TOPIC`, so a consumer can drop NaN points and still
name the rest."""

CLOUD_POINT_DTYPE: Final = np.dtype(
    {"names": ["x", "y", "z", "label_index"], "formats": ["<f4", "<f4", "<f4", "<u4"],
     "offsets": [0, 4, 8, 12], "itemsize": 16})
"""One point of a marker cloud (little endian, 16 bytes): the layout of PointCloud2.data."""
CLOUD_POINT_STEP: Final = CLOUD_POINT_DTYPE.itemsize

# --------------------------------------------------------------------- row clouds: plates, reactions


@dataclass(frozen=True)
class RowCloud:
    """The layout of a PointCloud2 of the graph whose points are rows of a table: per point the
    float64 ``values`` at offsets 0, 8, 16, ..., then the uint32 ``index`` field (the row's
    number: point of row r has index ``first_index`` + r), padded to a multiple of 8 bytes;
    height 1, width = the rows, little endian, ``is_dense`` False (NaN kept). ``what`` names the
    cloud in messages. :attr:`fields` (name, offset, datatype, count) and :attr:`dtype` (one
    point) follow from these. The plate cloud and the reactions cloud are two of them; their
    encoder and decoder (:mod:`legfoot_ros.wire.cdr`: in place, in batches, from raw bytes) and the
    rclpy builders (``nodes.messages``) are written once for any :class:`RowCloud`."""

    what: str
    values: tuple[str, ...]
    index: str
    first_index: int
    fields: tuple[tuple[str, int, int, int], ...] = field(init=False, repr=False, compare=False)
    dtype: np.dtype = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.values)
        step = -(-(8 * n + 4) // 8) * 8
        object.__setattr__(self, "fields", (*((name, 8 * i, POINTFIELD_FLOAT64, 1) for i, name in enumerate(self.values)),
                                            (self.index, 8 * n, POINTFIELD_UINT32, 1)))
        object.__setattr__(self, "dtype", np.dtype({"names": [*self.values, self.index], "formats": ["<f8"] * n + ["<u4"],
                                                    "offsets": [8 * i for i in range(n + 1)], "itemsize": step}))

    @property
    def point_step(self) -> int:
        """Bytes per point."""
        return self.dtype.itemsize

    @property
    def n_values(self) -> int:
        """Values per row (the float64 fields)."""
        return len(self.values)


_PLATE_NAMES: Final = ("force_x", "force_y", "force_z", "x", "y", "z", "free_moment_x", "free_moment_y",
                       "free_moment_z")
PLATE_CLOUD: Final = RowCloud("force-plate", _PLATE_NAMES, "plate", 1)
"""The layout of :data:`FORCEPLATES_TOPIC` (:data:`PLATE_CLOUD_FIELDS`)."""
PLATE_CLOUD_FIELDS: Final[tuple[tuple[str, int, int, int], ...]] = PLATE_CLOUD.fields
"""The PointFields of :data:`FORCEPLATES_TOPIC` (name, offset, datatype, count): one point per
plate of the graph (height 1, width P, little endian, point_step 80, ``is_dense`` False), in plate
order; float64 ``force_x``, ``force_y``, ``force_z`` (the ground on the foot, N), ``x``, ``y``,
``z`` (the centre of pressure, m; NaN when the plate is unloaded), ``free_moment_x``, ``_y``,
``_z`` (N·m, about the COP), all lab frame, and uint32 ``plate`` (its number, 1..P). A plate
whose signal is unknown that frame has NaN force. The first 72 bytes of a point are the core's
(9,) plate row: force, COP, free moment."""

PLATE_POINT_DTYPE: Final = PLATE_CLOUD.dtype
"""One point of a force-plate cloud (little endian, 80 bytes, 4 of them padding)."""
PLATE_POINT_STEP: Final = PLATE_POINT_DTYPE.itemsize

_REACTION_NAMES: Final = ("x", "y", "z", "force_x", "force_y", "force_z", "moment_x", "moment_y", "moment_z")
REACTIONS_CLOUD: Final = RowCloud("reactions", _REACTION_NAMES, "joint", 0)
"""The layout of :data:`REACTIONS_TOPIC` (:data:`REACTION_CLOUD_FIELDS`)."""
REACTION_CLOUD_FIELDS: Final[tuple[tuple[str, int, int, int], ...]] = REACTIONS_CLOUD.fields
"""The PointFields of :data:`REACTIONS_TOPIC` (name, offset, datatype, count): one point per joint
of :data:`REACTION_JOINTS` in that order (height 1, width 5, little endian, point_step 80,
``is_dense`` False); float64 ``x``, ``y``, ``z`` (the joint centre in the solved configuration,
m: the model point the viewers draw the reaction arrow from, ``nodes.visualization.JOINT_POINT_SLOTS``),
``force_x``, ``force_y``, ``force_z`` (the force of the proximal on the distal body, N),
``moment_x``, ``moment_y``, ``moment_z`` (N·m: zero for the four foot joints, the knee moment of
the thigh on the leg for the knee), all lab frame, and uint32 ``joint`` (its index in
:data:`REACTION_JOINTS`, 0..4). The first 72 bytes of a point are a row of :func:`reaction_rows`."""
REACTION_POINT_DTYPE: Final = REACTIONS_CLOUD.dtype
"""One point of a reactions cloud (little endian, 80 bytes, 4 of them padding)."""
REACTION_POINT_STEP: Final = REACTION_POINT_DTYPE.itemsize


def reaction_rows(centres_m: Any, reaction_forces_n: Any, knee_force_n: Any, knee_moment_nm: Any,
                  out: np.ndarray | None = None) -> np.ndarray:
    """The rows of reactions clouds, ``(..., 5, 9)`` in :data:`REACTION_JOINTS` order: joint
    centre (m), force of the proximal on the distal body (N), moment (N·m), lab frame, from
    ``centres_m`` (..., 5, 3), the four foot joints' ``reaction_forces_n`` (..., 4, 3) (the core's
    ``reaction_forces``; their moment is zero: the joints carry no moment), ``knee_force_n`` and
    ``knee_moment_nm`` (..., 3). ``out``: an array of that shape to write them into (returned)."""
    c = np.asarray(centres_m, dtype=float)
    lead = c.shape[:-2]
    for name, value, shape in (("centres_m", c, (len(REACTION_JOINTS), 3)),
                               ("reaction_forces_n", reaction_forces_n, (len(_CORE_REACTION_JOINTS), 3)),
                               ("knee_force_n", knee_force_n, (3,)), ("knee_moment_nm", knee_moment_nm, (3,))):
        if np.shape(value) != lead + shape:
            raise WireError(f"reaction_rows: {name}: expected shape {lead + shape}, got {np.shape(value)}")
    rows = np.empty(lead + (len(REACTION_JOINTS), 9)) if out is None else out
    rows[..., 0:3] = c
    rows[..., :-1, 3:6] = reaction_forces_n
    rows[..., -1, 3:6] = knee_force_n
    rows[..., :-1, 6:9] = 0.0
    rows[..., -1, 6:9] = knee_moment_nm
    return rows


def labels_text(labels: Sequence[str], frame_id: str = LAB_FRAME,
                plate_outlines: Sequence[Sequence[Sequence[float]] | None] | None = None) -> str:
    """The text of a :data:`MARKER_LABELS_TOPIC` message: ``{"labels": [...], "frame_id": "lab"}``
    and, when the source knows them, ``"plate_outlines"``: per plate 1..N its four corners
    ``[[x, y, z], ...]`` in m, lab frame (or null): the leg processor's plate-to-foot rule uses
    them (a planted foot covering a plate stands on it), as ``legfoot process`` does."""
    doc: dict = {"labels": list(labels), "frame_id": frame_id}
    if plate_outlines is not None:
        doc["plate_outlines"] = [None if c is None else [[float(v) for v in row] for row in c] for c in plate_outlines]
    return json.dumps(doc)


def plate_outlines_of(text: str) -> list | None:
    """The ``plate_outlines`` of a labels message's text (per plate (4, 3) corners or None), or
    None when the source gave none."""
    try:
        doc = json.loads(text)
    except ValueError:
        return None
    out = doc.get("plate_outlines") if isinstance(doc, dict) else None
    if not isinstance(out, list):
        return None
    return [None if c is None else c for c in out]


def parse_labels_text(text: str) -> tuple[list[str], str]:
    """(labels, frame_id) of a labels message's text (a plain JSON list is read too)."""
    try:
        doc = json.loads(text)
        labels = doc["labels"] if isinstance(doc, dict) else doc
        frame_id = doc.get("frame_id", LAB_FRAME) if isinstance(doc, dict) else LAB_FRAME
    except (ValueError, KeyError, TypeError, AttributeError):
        raise WireError(f"marker labels: expected JSON {{'labels': [...], 'frame_id': ...}}, "
                        f"got {text!r:.120}") from None
    if not isinstance(labels, list) or not all(isinstance(x, str) for x in labels):
        raise WireError(f"marker labels: 'labels' must be a list of strings, got {labels!r:.120}")
    return labels, str(frame_id)


def leg_labels(sides: Iterable[str]) -> list[str]:
    """Cloud labels of the sources: ``<side>/M1`` .. ``<side>/M13`` for each side, in order."""
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS  # here: core.protocol loads the compiled kernels (numba)

    return [f"{side}/{m}" for side in sides for m in PROTOCOL_MARKERS]


# ---------------------------------------------------------------------------------- the joints

REPORTED_JOINTS: Final[tuple[str, ...]] = DOF_NAMES
"""The names (and order) of every JointState of :data:`JOINT_STATES_TOPIC`: the seven DOF of
``core.conventions.DOF_NAMES``; position rad, velocity rad/s, effort = joint moment N·m."""

SEGMENT_BODIES: Final[tuple[str, ...]] = ("toes", "midfoot_a", "midfoot_b", "rearfoot", "leg_a", "leg_b")
"""Order of the poses of :data:`SEGMENTS_TOPIC` (the model's six bodies)."""

# --------------------------------------------------------------------------------- readiness


def ready_text(role: str, node: str, *, ready: bool, inputs: Mapping[str, int] | None = None,
               waiting_for: Sequence[str] = (), **info: Any) -> str:
    """The JSON of a ``/legfoot/<role>/ready`` message:

    ``{"role", "node" (ROS node name), "pid", "ready" (bool), "inputs" ({topic: publishers
    matched}), "waiting_for" ([topics without a matched publisher that the node waits for]),
    "state" (``warming_up`` while it loads or compiles its kernels, ready false; then ``up``, or a
    source's own: ``waiting``, ``playing``, ...), ...}`` plus what the node adds (a source: ``plates``,
    the number of force plates it publishes, ``plates_from``; the filter and dynamics nodes: the
    ``plates`` they read).
    A node publishes it again when something changes (latched, keep last 1: the newest counts), and
    once its start-up is done every :data:`HEARTBEAT_PERIOD_S` as its heartbeat.
    """
    import os
    doc = {"role": _role(role), "node": node, "pid": os.getpid(), "ready": bool(ready),
           "inputs": dict(inputs or {}), "waiting_for": list(waiting_for)}
    doc.update(info)
    return json.dumps(doc)


def parse_ready(text: str) -> dict[str, Any]:
    """The document of a ready message; :class:`WireError` if it is not one."""
    try:
        doc = json.loads(text)
    except ValueError:
        raise WireError(f"ready message: expected JSON, got {text!r:.120}") from None
    if not isinstance(doc, dict) or doc.get("role") not in ROLES or not isinstance(doc.get("ready"), bool):
        raise WireError(f"ready message: expected JSON with 'role' in {list(ROLES)} and a boolean 'ready', "
                        f"got {text!r:.120}")
    return doc
