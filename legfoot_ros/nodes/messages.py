"""numpy <-> ROS 2 standard messages (rclpy classes), with the layouts of the wire contract
(:mod:`legfoot_ros.wire`) that ``recordings.recording`` writes too.

Every message built here is the live twin of what :class:`~legfoot_ros.recordings.recording.RecordingWriter`
writes into a bag, so a node's output recorded by ``legfoot_recorder`` and a ``legfoot process``
recording look alike:

* marker clouds: ``sensor_msgs/PointCloud2``, height 1, width M, little endian, ``is_dense``
  False (NaN points kept), point_step 16, fields ``x`` 0 FLOAT32, ``y`` 4 FLOAT32, ``z`` 8 FLOAT32,
  ``label_index`` 12 UINT32 (:data:`~legfoot_ros.wire.CLOUD_FIELDS`, ``wire.CLOUD_POINT_DTYPE``); point i
  has label_index i, its index in the label list;
* force plates of one camera frame: ``sensor_msgs/PointCloud2``, one point per plate, point_step
  80, float64 ``force_x/_y/_z`` (N), ``x``, ``y``, ``z`` (the COP, m), ``free_moment_x/_y/_z``
  (N·m) and uint32 ``plate`` (:data:`~legfoot_ros.wire.PLATE_CLOUD_FIELDS`);
* joint reactions of one frame: ``sensor_msgs/PointCloud2``, one point per joint of
  ``wire.REACTION_JOINTS``, point_step 80, float64 ``x``, ``y``, ``z`` (the joint centre, m),
  ``force_x/_y/_z`` (N), ``moment_x/_y/_z`` (N·m) and uint32 ``joint``
  (:data:`~legfoot_ros.wire.REACTION_CLOUD_FIELDS`); both are row clouds (``wire.RowCloud``:
  :func:`row_cloud`, :func:`rows_from_cloud`, :func:`rows_from_raw`, :class:`SerializedRows`);
* marker labels: ``std_msgs/String`` with the JSON text ``{"labels": [...], "frame_id": "lab"}``;
* plate wrenches ``geometry_msgs/WrenchStamped`` (ground on foot, N, and the free moment, N·m, at
  the COP), COPs ``geometry_msgs/PointStamped`` (m), joint states ``sensor_msgs/JointState``
  (rad, rad/s, N·m), segment poses ``geometry_msgs/PoseArray`` (quaternions x, y, z, w),
  diagnostics ``diagnostic_msgs/DiagnosticArray`` (statuses as the dicts of
  ``RecordingWriter.write_diagnostics``), the viewers' drawing ``visualization_msgs/MarkerArray``
  (of :func:`legfoot_ros.nodes.visualization.frame_markers`).

Times: a stamp is an integer count of nanoseconds (``stamp_ns``, as in the recording adapter) or
seconds (float); :func:`time_msg` / :func:`stamp_ns_of` convert to and from
``builtin_interfaces/Time`` (sec = floor(ns / 1e9), nanosec = the non-negative rest).

No DDS is needed for anything here: only the rclpy message classes. The CDR bytes themselves
(the hot publishers' in-place ``Serialized*`` encoders, the raw ``*_from_raw`` decoders, the
MarkerArray the dynamics node sends, the generic cloud readers ``markers_from_cloud`` /
``rows_from_cloud``) are :mod:`legfoot_ros.wire.cdr`'s, re-exported here for the nodes.
"""

from __future__ import annotations

import importlib
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, Pose, PoseArray, Quaternion, Vector3, Wrench, WrenchStamped
from sensor_msgs.msg import JointState, PointCloud2, PointField
from builtin_interfaces.msg import Duration
from std_msgs.msg import ColorRGBA, Header, String
from visualization_msgs.msg import Marker, MarkerArray

from legfoot_ros.wire import cdr
from legfoot_ros import wire
from legfoot_ros.wire.cdr import (HEADER_FIRST_TYPES, MessageError, SerializedCloud, SerializedJointState, SerializedMessage,
                   SerializedPlates, SerializedPoint, SerializedPoses, SerializedReactions, SerializedRows,
                   SerializedWrench, cloud_from_raw, header_of_raw, joint_state_from_raw, marker_array_stamp_from_raw,
                   markers_from_cloud, poses_from_raw,
                   plates_from_raw, point_from_raw, reactions_from_raw, rows_from_cloud, rows_from_raw, with_stamp,
                   wrench_from_raw)
from legfoot_ros.core.protocol import PROTOCOL_MARKERS
from legfoot_ros.wire import CLOUD_FIELDS, CLOUD_POINT_DTYPE, LAB_FRAME

__all__ = [
    "MessageError", "seconds_to_ns", "ns_to_seconds", "time_msg", "stamp_ns_of", "header",
    "cloud_from_markers", "markers_from_cloud", "labels_msg", "labels_from_msg", "protocol_columns",
    "leg_labels", "wrench_msg", "wrench_from_msg", "point_msg", "point_from_msg", "joint_state_msg",
    "joint_state_from_msg", "poses_msg", "poses_from_msg", "diagnostics_msg", "diagnostics_from_msg",
    "string_msg", "message_class", "message_type_name", "header_of_raw", "wrench_from_raw", "point_from_raw",
    "cloud_from_raw", "SerializedMessage", "SerializedWrench", "SerializedPoint", "SerializedJointState",
    "SerializedPoses", "SerializedCloud", "SerializedRows", "SerializedPlates", "SerializedReactions", "row_cloud",
    "rows_from_cloud", "rows_from_raw", "plates_cloud", "plates_from_cloud", "plates_from_raw", "reactions_cloud",
    "reactions_from_cloud", "reactions_from_raw", "with_stamp", "HEADER_FIRST_TYPES", "marker_array_msg",
    "marker_array_cdr", "marker_array_stamp_from_raw", "MarkerArray", "joint_state_from_raw", "poses_from_raw",
]

_NS = 10**9


# --------------------------------------------------------------------------------------------- time

def seconds_to_ns(seconds: float) -> int:
    """Seconds (float) to integer nanoseconds, rounded to the nearest ns."""
    s = float(seconds)
    if not math.isfinite(s):
        raise MessageError(f"stamp: expected a finite time in s, got {seconds!r}")
    return int(round(s * 1e9))


def ns_to_seconds(stamp_ns: int) -> float:
    return int(stamp_ns) / 1e9


def time_msg(stamp_ns: int) -> Time:
    """``builtin_interfaces/Time`` of a stamp in ns (sec floor, nanosec in [0, 1e9))."""
    ns = int(stamp_ns)
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def stamp_ns_of(stamp: Time | Header | Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``, a ``Header`` or a message with a header
    (also serialized: CDR bytes)."""
    if isinstance(stamp, (bytes, bytearray, memoryview)):
        return header_of_raw(stamp)[0]
    if hasattr(stamp, "header"):
        stamp = stamp.header
    if hasattr(stamp, "stamp"):
        stamp = stamp.stamp
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def header(stamp_ns: int, frame_id: str = LAB_FRAME) -> Header:
    if not isinstance(frame_id, str):
        raise MessageError(f"frame_id: expected a string, got {frame_id!r}")
    return Header(stamp=time_msg(stamp_ns), frame_id=frame_id)


def _array(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise MessageError(f"{name}: expected numbers of shape {shape}, got {value!r}") from None
    if arr.shape != shape:
        raise MessageError(f"{name}: expected shape {shape}, got {arr.shape}")
    return arr


def _vec3(v: Vector3 | Point) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=float)


# ------------------------------------------------------------------------------------------ markers

assert (wire.POINTFIELD_FLOAT32, wire.POINTFIELD_UINT32) == (PointField.FLOAT32, PointField.UINT32)
assert cdr.FIELD_DTYPES == {PointField.INT8: "i1", PointField.UINT8: "u1", PointField.INT16: "i2",
                            PointField.UINT16: "u2", PointField.INT32: "i4", PointField.UINT32: "u4",
                            PointField.FLOAT32: "f4", PointField.FLOAT64: "f8"}
def cloud_from_markers(positions_m: np.ndarray, stamp_ns: int, frame_id: str = LAB_FRAME) -> PointCloud2:
    """A marker cloud: ``positions_m`` (M, 3) in m, one row per label (NaN rows kept)."""
    pos = np.asarray(positions_m, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] < 1:
        raise MessageError(f"positions_m: expected shape (M, 3) with M >= 1, got {pos.shape}")
    m = pos.shape[0]
    points = np.zeros(m, dtype=CLOUD_POINT_DTYPE)
    points["x"], points["y"], points["z"] = pos[:, 0], pos[:, 1], pos[:, 2]
    points["label_index"] = np.arange(m, dtype=np.uint32)
    msg = PointCloud2()
    msg.header = header(stamp_ns, frame_id)
    msg.height, msg.width = 1, m
    msg.fields = [PointField(name=n, offset=o, datatype=d, count=c) for n, o, d, c in CLOUD_FIELDS]
    msg.is_bigendian = False
    msg.point_step = CLOUD_POINT_DTYPE.itemsize
    msg.row_step = CLOUD_POINT_DTYPE.itemsize * m
    msg.data = points.tobytes()
    msg.is_dense = False
    return msg


def row_cloud(layout: wire.RowCloud, rows: np.ndarray, stamp_ns: int, frame_id: str = LAB_FRAME,
              what: str = "rows") -> PointCloud2:
    """A cloud of ``layout`` (:class:`legfoot_ros.wire.RowCloud`, e.g. ``wire.PLATE_CLOUD``): ``rows``
    (N, layout.n_values) float64, NaN kept; point i holds row i and index ``layout.first_index`` + i.
    ``what`` names the rows in an error."""
    r = np.asarray(rows, dtype=float)
    if r.ndim != 2 or r.shape[1] != layout.n_values:
        raise MessageError(f"{what}: expected shape (N, {layout.n_values}) ({', '.join(layout.values)}), got {r.shape}")
    points = np.zeros(r.shape[0], dtype=layout.dtype)
    for c, name in enumerate(layout.values):
        points[name] = r[:, c]
    points[layout.index] = np.arange(layout.first_index, layout.first_index + r.shape[0], dtype=np.uint32)
    msg = PointCloud2()
    msg.header = header(stamp_ns, frame_id)
    msg.height, msg.width = 1, r.shape[0]
    msg.fields = [PointField(name=n, offset=o, datatype=d, count=c) for n, o, d, c in layout.fields]
    msg.is_bigendian = False
    msg.point_step = layout.point_step
    msg.row_step = layout.point_step * r.shape[0]
    msg.data = points.tobytes()
    msg.is_dense = False
    return msg


def plates_cloud(plates: np.ndarray, stamp_ns: int, frame_id: str = LAB_FRAME) -> PointCloud2:
    """The force-plate cloud of one camera frame (``wire.PLATE_CLOUD``): ``plates`` (P, 9) per
    plate force (N), COP (m), free moment (N·m), lab frame, NaN where unknown; point i is plate i + 1."""
    p = np.asarray(plates, dtype=float)
    if p.ndim != 2 or p.shape[1] != 9:
        raise MessageError(f"plates: expected shape (P, 9) (force, COP, free moment), got {p.shape}")
    return row_cloud(wire.PLATE_CLOUD, p, stamp_ns, frame_id, "plates")


def plates_from_cloud(msg: Any, n_plates: int | None = None) -> np.ndarray:
    """(P, 9) force (N), COP (m), free moment (N·m) per plate from a force-plate cloud (rclpy or
    rosbags message, any endianness and field order with the names of
    :data:`~legfoot_ros.wire.PLATE_CLOUD_FIELDS`). Row n - 1 is the point whose ``plate`` is n
    (point order without that field); P is ``n_plates`` if given, else the largest plate number.
    A plate without a point, or beyond P, is NaN / left out."""
    return rows_from_cloud(wire.PLATE_CLOUD, msg, n_plates)


def reactions_cloud(rows: np.ndarray, stamp_ns: int, frame_id: str = LAB_FRAME) -> PointCloud2:
    """The reactions cloud of one frame (``wire.REACTIONS_CLOUD``): ``rows`` (5, 9) per joint of
    ``wire.REACTION_JOINTS`` its centre (m), force of the proximal on the distal body (N) and
    moment (N·m), lab frame (``wire.reaction_rows``); point i is joint i."""
    r = np.asarray(rows, dtype=float)
    if r.shape != (len(wire.REACTION_JOINTS), 9):
        raise MessageError(f"reactions: expected shape ({len(wire.REACTION_JOINTS)}, 9) (per joint of "
                           f"{list(wire.REACTION_JOINTS)}: centre, force, moment), got {r.shape}")
    return row_cloud(wire.REACTIONS_CLOUD, r, stamp_ns, frame_id, "reactions")


def reactions_from_cloud(msg: Any) -> np.ndarray:
    """(5, 9) per joint of ``wire.REACTION_JOINTS``: centre (m), force (N), moment (N·m) from a
    reactions cloud (rclpy or rosbags message, any endianness and field order with the names of
    :data:`~legfoot_ros.wire.REACTION_CLOUD_FIELDS`; row j is the point whose ``joint`` is j, a
    joint without a point NaN)."""
    return rows_from_cloud(wire.REACTIONS_CLOUD, msg, len(wire.REACTION_JOINTS))


def labels_msg(labels: Sequence[str], frame_id: str = LAB_FRAME, plate_outlines: Sequence | None = None) -> String:
    """The labels message: JSON ``{"labels": [...], "frame_id": ..., "plate_outlines": ...}``
    (``wire.labels_text``; as ``write_marker_labels``)."""
    if isinstance(labels, str) or not isinstance(labels, Iterable):
        raise MessageError(f"labels: expected a list of strings, got {labels!r}")
    labels = list(labels)
    if not labels or any(not isinstance(x, str) or not x for x in labels):
        raise MessageError(f"labels: expected a non-empty list of non-empty strings, got {labels!r}")
    if len(set(labels)) != len(labels):
        raise MessageError(f"labels: expected unique labels, got {labels!r}")
    return String(data=wire.labels_text(labels, frame_id, plate_outlines))


def labels_from_msg(msg: Any) -> tuple[list[str], str]:
    """(labels, frame_id) of a labels message; :class:`MessageError` if it is not that JSON."""
    try:
        return wire.parse_labels_text(msg.data)
    except (wire.WireError, TypeError, AttributeError) as exc:
        raise MessageError(str(exc) if isinstance(exc, wire.WireError) else
                           f"marker labels: expected a String of JSON, got {msg!r:.120}") from None


leg_labels = wire.leg_labels


_LABEL_RE = re.compile(r"^(?:(right|left)/)?(M(?:[1-9]|1[0-3]))$")


def protocol_columns(labels: Sequence[str], side: str) -> np.ndarray:
    """Indices (13,) of the protocol markers M1..M13 of ``side`` in a cloud's label list, -1 where
    absent. Labels ``<side>/M<i>`` (the marker source) and plain ``M<i>`` (one leg, as
    ``legfoot process`` records) are both understood; prefixed labels win over plain ones."""
    out = np.full(len(PROTOCOL_MARKERS), -1, dtype=np.int64)
    prefixed = np.zeros(len(PROTOCOL_MARKERS), dtype=bool)
    for i, label in enumerate(labels):
        m = _LABEL_RE.match(label)
        if not m:
            continue
        k = PROTOCOL_MARKERS.index(m.group(2))
        if m.group(1) == side:
            out[k], prefixed[k] = i, True
        elif m.group(1) is None and not prefixed[k]:
            out[k] = i
    return out


# --------------------------------------------------------------------------------- other geometry

def wrench_msg(force_n: np.ndarray, torque_nm: np.ndarray, stamp_ns: int, frame_id: str = LAB_FRAME) -> WrenchStamped:
    f = _array("force_n", force_n, (3,)).tolist()
    t = _array("torque_nm", torque_nm, (3,)).tolist()
    return WrenchStamped(header=header(stamp_ns, frame_id),
                         wrench=Wrench(force=Vector3(x=f[0], y=f[1], z=f[2]),
                                       torque=Vector3(x=t[0], y=t[1], z=t[2])))


def wrench_from_msg(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """(force (3,) N, torque (3,) N·m)."""
    return _vec3(msg.wrench.force), _vec3(msg.wrench.torque)


def point_msg(point_m: np.ndarray, stamp_ns: int, frame_id: str = LAB_FRAME) -> PointStamped:
    p = _array("point_m", point_m, (3,)).tolist()
    return PointStamped(header=header(stamp_ns, frame_id), point=Point(x=p[0], y=p[1], z=p[2]))


def point_from_msg(msg: Any) -> np.ndarray:
    return _vec3(msg.point)


def joint_state_msg(names: Sequence[str], position: np.ndarray, stamp_ns: int, *,
                    velocity: np.ndarray | None = None, effort: np.ndarray | None = None,
                    frame_id: str = "") -> JointState:
    """JointState: position rad, velocity rad/s, effort N·m; velocity/effort None -> empty."""
    if isinstance(names, str):
        raise MessageError(f"names: expected a list of strings, got {names!r}")
    names = list(names)
    n = len(names)
    msg = JointState(header=header(stamp_ns, frame_id), name=names)
    msg.position = _array("position", position, (n,)).tolist()
    msg.velocity = [] if velocity is None else _array("velocity", velocity, (n,)).tolist()
    msg.effort = [] if effort is None else _array("effort", effort, (n,)).tolist()
    return msg


def joint_state_from_msg(msg: Any) -> tuple[list[str], np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(names, position, velocity or None, effort or None); empty arrays give None."""
    def arr(v: Any) -> np.ndarray | None:
        a = np.asarray(v, dtype=float)
        return a if a.size else None
    return list(msg.name), np.asarray(msg.position, dtype=float), arr(msg.velocity), arr(msg.effort)


def poses_msg(positions_m: np.ndarray, quaternions_xyzw: np.ndarray, stamp_ns: int,
              frame_id: str = LAB_FRAME) -> PoseArray:
    pos = np.asarray(positions_m, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise MessageError(f"positions_m: expected shape (B, 3), got {pos.shape}")
    quat = _array("quaternions_xyzw", quaternions_xyzw, (pos.shape[0], 4))
    poses = [Pose(position=Point(x=p[0], y=p[1], z=p[2]), orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))
             for p, q in zip(pos.tolist(), quat.tolist())]
    return PoseArray(header=header(stamp_ns, frame_id), poses=poses)


def poses_from_msg(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """(positions (B, 3) m, quaternions (B, 4) x, y, z, w)."""
    pos = np.array([[p.position.x, p.position.y, p.position.z] for p in msg.poses], dtype=float).reshape(-1, 3)
    quat = np.array([[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w] for p in msg.poses],
                    dtype=float).reshape(-1, 4)
    return pos, quat


def diagnostics_msg(statuses: Sequence[Mapping[str, Any]], stamp_ns: int) -> DiagnosticArray:
    """DiagnosticArray of statuses ``{name, level (0..3), message, hardware_id, values: {str: str}}``."""
    out = []
    for i, st in enumerate(statuses):
        level = st.get("level", 0)
        if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or not 0 <= level <= 3:
            raise MessageError(f"statuses[{i}].level: expected 0 (OK), 1 (WARN), 2 (ERROR) or 3 (STALE), got {level!r}")
        values = [KeyValue(key=str(k), value=str(v)) for k, v in (st.get("values") or {}).items()]
        out.append(DiagnosticStatus(level=bytes([int(level)]), name=str(st["name"]),
                                    message=str(st.get("message", "")),
                                    hardware_id=str(st.get("hardware_id", "")), values=values))
    return DiagnosticArray(header=header(stamp_ns, ""), status=out)


def _level(value: Any) -> int:
    if isinstance(value, (bytes, bytearray)):
        return value[0] if value else 0
    return int(value)


def diagnostics_from_msg(msg: Any) -> list[dict[str, Any]]:
    """The statuses as dicts (the input format of ``RecordingWriter.write_diagnostics``)."""
    return [{"name": s.name, "level": _level(s.level), "message": s.message, "hardware_id": s.hardware_id,
             "values": {kv.key: kv.value for kv in s.values}} for s in msg.status]


def marker_array_msg(specs: Sequence[Any], stamp_ns: int) -> MarkerArray:
    """MarkerArray of :class:`~legfoot_ros.nodes.visualization.MarkerSpec` s, every header at
    ``stamp_ns`` in the spec's frame (lab); lifetime s -> Duration."""
    stamp = time_msg(stamp_ns)
    out = []
    for sp in specs:
        life = max(int(round(float(sp.lifetime_s) * _NS)), 0)
        out.append(Marker(
            header=Header(stamp=stamp, frame_id=sp.frame_id), ns=sp.ns, id=int(sp.id), type=int(sp.type),
            action=int(sp.action), pose=Pose(orientation=Quaternion(w=1.0)),
            scale=Vector3(x=float(sp.scale[0]), y=float(sp.scale[1]), z=float(sp.scale[2])),
            color=ColorRGBA(r=float(sp.color[0]), g=float(sp.color[1]), b=float(sp.color[2]), a=float(sp.color[3])),
            lifetime=Duration(sec=life // _NS, nanosec=life % _NS), frame_locked=False,
            points=[Point(x=p[0], y=p[1], z=p[2]) for p in np.asarray(sp.points, dtype=float).tolist()]))
    return MarkerArray(markers=out)


marker_array_cdr = cdr.marker_array
"""The CDR bytes of :func:`marker_array_msg` of the same specs, written directly (about 20 times
cheaper than the rclpy messages; the dynamics node sends one per visualized frame)."""


def string_msg(text: str) -> String:
    if not isinstance(text, str):
        raise MessageError(f"text: expected a string, got {text!r}")
    return String(data=text)


# ------------------------------------------------------------------------------------- type names

def message_class(msgtype: str) -> type:
    """The rclpy class of a type name ``pkg/msg/Name`` (or ``pkg/Name``)."""
    parts = msgtype.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise MessageError(f"message type: expected 'package/msg/Name', got {msgtype!r}")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError):
        raise MessageError(f"message type {msgtype!r}: not importable in this environment") from None


def message_type_name(cls_or_msg: Any) -> str:
    """``pkg/msg/Name`` of an rclpy message class or instance."""
    cls = cls_or_msg if isinstance(cls_or_msg, type) else type(cls_or_msg)
    pkg, kind = cls.__module__.split(".")[:2]
    return f"{pkg}/{kind}/{cls.__name__}"
