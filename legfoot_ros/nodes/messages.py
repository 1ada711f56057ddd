"""numpy <-> ROS 2 standard messages (rclpy classes), with the layouts of the wire contract
(:mod:`legfoot_ros.wire`) that ``adapters.recording`` writes too.

Every message built here is the live twin of what :class:`~legfoot_ros.adapters.recording.RecordingWriter`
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

No DDS is needed for anything here: only the rclpy message classes.
"""

from __future__ import annotations

import importlib
import math
import re
import struct
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, Pose, PoseArray, Quaternion, Vector3, Wrench, WrenchStamped
from sensor_msgs.msg import JointState, PointCloud2, PointField
from builtin_interfaces.msg import Duration
from std_msgs.msg import ColorRGBA, Header, String
from visualization_msgs.msg import Marker, MarkerArray

from .. import wire
from ..core.protocol import PROTOCOL_MARKERS
from ..wire import CLOUD_FIELDS, CLOUD_POINT_DTYPE, LAB_FRAME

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
    "marker_array_cdr", "marker_array_stamp_from_raw", "MarkerArray",
]

_NS = 10**9


class MessageError(ValueError):
    """A message (or the arrays for one) does not have the expected layout; names the field."""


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
_FIELD_DTYPES = {PointField.INT8: "i1", PointField.UINT8: "u1", PointField.INT16: "i2", PointField.UINT16: "u2",
                 PointField.INT32: "i4", PointField.UINT32: "u4", PointField.FLOAT32: "f4",
                 PointField.FLOAT64: "f8"}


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


def markers_from_cloud(msg: Any, n_labels: int | None = None) -> np.ndarray:
    """Marker positions (M, 3), m, float64, from a PointCloud2 (rclpy or rosbags message).

    Points are placed by their ``label_index`` (so a cloud whose NaN points were dropped still
    gives every marker its row; rows without a point are NaN). Without a ``label_index`` field
    point i is row i. M is ``n_labels`` if given, else the largest index + 1 (the width).
    Any little- or big-endian layout with FLOAT32/FLOAT64 x, y, z is read.
    """
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in ("x", "y", "z") if n not in fields]
    if missing:
        raise MessageError(f"PointCloud2: no field(s) {missing}; fields are {sorted(fields)}")
    endian = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for name in ("x", "y", "z", "label_index"):
        f = fields.get(name)
        if f is None:
            continue
        code = _FIELD_DTYPES.get(int(f.datatype))
        if code is None or int(f.count) != 1:
            raise MessageError(f"PointCloud2 field {name!r}: unsupported datatype {f.datatype} / count {f.count}")
        names.append(name)
        formats.append(endian + code)
        offsets.append(int(f.offset))
    step = int(msg.point_step)
    n_points = int(msg.width) * int(msg.height)
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    raw = np.frombuffer(bytes(msg.data) if not isinstance(msg.data, np.ndarray) else msg.data.tobytes(),
                        dtype=np.uint8)
    if raw.size < n_points * step:
        raise MessageError(f"PointCloud2: data holds {raw.size} bytes, expected {n_points} points x {step}")
    if int(msg.height) > 1 and int(msg.row_step) != step * int(msg.width):
        rows = raw[: int(msg.row_step) * int(msg.height)].reshape(int(msg.height), int(msg.row_step))
        raw = rows[:, : step * int(msg.width)].reshape(-1)
    points = raw[: n_points * step].view(dtype)
    xyz = np.stack([points["x"], points["y"], points["z"]], axis=1).astype(float)
    if "label_index" in names:
        index = points["label_index"].astype(np.int64)
    else:
        index = np.arange(n_points)
    m = int(n_labels) if n_labels is not None else (int(index.max()) + 1 if index.size else 0)
    if index.size and (index.min() < 0 or index.max() >= m):
        raise MessageError(f"PointCloud2: label_index {int(index.max())} out of range for {m} labels")
    out = np.full((m, 3), np.nan)
    out[index] = xyz
    return out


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


def rows_from_cloud(layout: wire.RowCloud, msg: Any, n_rows: int | None = None) -> np.ndarray:
    """(N, layout.n_values) float64 rows of a cloud of ``layout`` (rclpy or rosbags message, any
    endianness, field order and numeric datatypes with the layout's names). Row r is the point
    whose index field is ``layout.first_index`` + r (point order without that field); N is
    ``n_rows`` if given, else the largest index - first_index + 1. A row without a point is NaN,
    a point beyond N left out."""
    fields = {f.name: f for f in msg.fields}
    names = list(layout.values)
    what = f"{layout.what} PointCloud2"
    missing = [n for n in names if n not in fields]
    if missing:
        raise MessageError(f"{what}: no field(s) {missing}; fields are {sorted(fields)}")
    endian = ">" if msg.is_bigendian else "<"
    formats, offsets = [], []
    wanted = names + ([layout.index] if layout.index in fields else [])
    for name in wanted:
        f = fields[name]
        code = _FIELD_DTYPES.get(int(f.datatype))
        if code is None or int(f.count) != 1:
            raise MessageError(f"{what} field {name!r}: unsupported datatype {f.datatype} / count {f.count}")
        formats.append(endian + code)
        offsets.append(int(f.offset))
    step = int(msg.point_step)
    n_points = int(msg.width) * int(msg.height)
    dtype = np.dtype({"names": wanted, "formats": formats, "offsets": offsets, "itemsize": step})
    raw = np.frombuffer(bytes(msg.data) if not isinstance(msg.data, np.ndarray) else msg.data.tobytes(), dtype=np.uint8)
    if raw.size < n_points * step:
        raise MessageError(f"{what}: data holds {raw.size} bytes, expected {n_points} points x {step}")
    points = raw[: n_points * step].view(dtype)
    first = layout.first_index
    row = (points[layout.index].astype(np.int64) - first) if layout.index in wanted else np.arange(n_points)
    if row.size and row.min() < 0:
        raise MessageError(f"{what}: {layout.index} {int(row.min()) + first}, expected {first}, {first + 1}, ...")
    n = int(n_rows) if n_rows is not None else (int(row.max()) + 1 if row.size else 0)
    out = np.full((n, layout.n_values), np.nan)
    keep = row < n
    for c, name in enumerate(names):
        out[row[keep], c] = points[name][keep]
    return out


_ROW_LAYOUTS: dict[tuple[str, int], tuple[bytes, int, int]] = {}
"""Row clouds of our own layouts seen so far: (layout.what, size of the body after the header) ->
(the layout bytes from height to the data length, points, offset of the points after the
header) (as ``_OWN_LAYOUTS``)."""


def rows_from_raw(layout: wire.RowCloud, raw: bytes, n_rows: int | None = None) -> tuple[int, np.ndarray]:
    """(stamp ns, rows) of a serialized cloud of ``layout`` (as :func:`rows_from_cloud`; a cloud of
    the layout of :func:`row_cloud` is read without parsing its fields again)."""
    body = _cdr_body(raw, "PointCloud2")
    stamp, o = _after_header(body)
    o = _align(o, 4)
    known = _ROW_LAYOUTS.get((layout.what, len(body) - o))
    if known is not None and body[o:o + len(known[0])] == known[0] and (n_rows is None or n_rows == known[1]):
        pts = np.frombuffer(body, dtype=layout.dtype, count=known[1], offset=o + known[2])
        if np.array_equal(pts[layout.index], np.arange(layout.first_index, layout.first_index + known[1])):
            return stamp, (pts.view(np.uint8).reshape(known[1], layout.point_step)[:, :8 * layout.n_values].copy()
                           .view("<f8").astype(float))
    cloud = _RawCloud(raw)
    f = cloud.fields
    if ([(x.name, x.offset, x.datatype, x.count) for x in f] == list(layout.fields) and not cloud.is_bigendian
            and int(cloud.point_step) == layout.point_step and int(cloud.height) == 1 and len(_ROW_LAYOUTS) < 64):
        full = memoryview(raw)[4:]
        start = cloud.data_start
        _ROW_LAYOUTS[(layout.what, len(full) - cloud.layout_start)] = (
            bytes(full[cloud.layout_start:start]), int(cloud.width), start - cloud.layout_start)
    return cloud.header, rows_from_cloud(layout, cloud, n_rows)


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


def plates_from_raw(raw: bytes, n_plates: int | None = None) -> tuple[int, np.ndarray]:
    """(stamp ns, (P, 9) plates) of a serialized force-plate cloud (as :func:`plates_from_cloud`;
    a cloud of the layout of :func:`plates_cloud` is read without parsing its fields again)."""
    return rows_from_raw(wire.PLATE_CLOUD, raw, n_plates)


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


def reactions_from_raw(raw: bytes) -> tuple[int, np.ndarray]:
    """(stamp ns, (5, 9) rows) of a serialized reactions cloud (as :func:`reactions_from_cloud`)."""
    return rows_from_raw(wire.REACTIONS_CLOUD, raw, len(wire.REACTION_JOINTS))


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


class _Cdr:
    """A little-endian CDR writer (encapsulation 00 01): each value aligned to its size from the
    start of the body, as Fast CDR writes them."""

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(_CDR_LE + b"\x00\x00")

    def _pad(self, size: int) -> None:
        self.buf += b"\x00" * (-(len(self.buf) - 4) % size)

    def u32(self, v: int) -> None:
        self._pad(4)
        self.buf += _U32.pack(v)

    def i32(self, v: int) -> None:
        self._pad(4)
        self.buf += struct.pack("<i", v)

    def string(self, text: str) -> None:
        data = text.encode() + b"\x00"
        self.u32(len(data))
        self.buf += data

    def f64s(self, values: np.ndarray) -> None:
        self._pad(8)
        self.buf += np.ascontiguousarray(values, dtype="<f8").tobytes()

    def f32s(self, values: Sequence[float]) -> None:
        self._pad(4)
        self.buf += np.asarray(values, dtype="<f4").tobytes()

    def boolean(self, v: bool) -> None:
        self.buf.append(1 if v else 0)


_POSE_IDENTITY = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def marker_array_cdr(specs: Sequence[Any], stamp_ns: int) -> bytes:
    """The CDR bytes of :func:`marker_array_msg` of the same specs (what rclpy would serialize; the
    tests hold them to rclpy's deserializer), written directly: about 20 times cheaper than making
    the rclpy messages and converting them (the dynamics node sends one per visualized frame)."""
    sec, nsec = divmod(int(stamp_ns), _NS)
    w = _Cdr()
    w.u32(len(specs))
    for sp in specs:
        w.i32(sec)
        w.u32(nsec)
        w.string(sp.frame_id)
        w.string(sp.ns)
        w.i32(int(sp.id))
        w.i32(int(sp.type))
        w.i32(int(sp.action))
        w.f64s(_POSE_IDENTITY)
        w.f64s(np.asarray(sp.scale, dtype=float))
        w.f32s(sp.color)
        life = max(int(round(float(sp.lifetime_s) * _NS)), 0)
        w.i32(life // _NS)
        w.u32(life % _NS)
        w.boolean(False)
        pts = np.asarray(sp.points, dtype=float).reshape(-1, 3)
        w.u32(len(pts))
        if len(pts):
            w.f64s(pts)
        w.u32(0)                  # colors
        w.string("")              # texture_resource
        w.i32(0)                  # texture: header stamp
        w.u32(0)
        w.string("")              # frame_id
        w.string("")              # format
        w.u32(0)                  # data
        w.u32(0)                  # uv_coordinates
        w.string("")              # text
        w.string("")              # mesh_resource
        w.string("")              # mesh_file: filename
        w.u32(0)                  # data
        w.boolean(False)          # mesh_use_embedded_materials
    return bytes(w.buf)


def marker_array_stamp_from_raw(raw: bytes) -> int | None:
    """Stamp (ns) of a serialized MarkerArray: its first marker's header stamp, None for an empty array."""
    if len(raw) < 8 or bytes(raw[:2]) != _CDR_LE:
        raise MessageError(f"MarkerArray: expected little-endian CDR (encapsulation 00 01), got {bytes(raw[:4])!r}")
    (n,) = _U32.unpack_from(raw, 4)
    if n == 0:
        return None
    if len(raw) < 16:
        raise MessageError(f"MarkerArray: {n} markers do not fit a {len(raw)}-byte message")
    sec, nanosec = _SEC_NANOSEC.unpack_from(raw, 8)
    return sec * _NS + nanosec


_SEC_NANOSEC = struct.Struct("<iI")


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


# ------------------------------------------------------------------ serialized (raw) inputs
# The hot subscriptions of the filter and dynamics nodes take the serialized message (rclpy
# ``raw=True``) and read the few fields they need from its CDR bytes (little-endian XCDR1: a
# 4-byte encapsulation header, then every primitive aligned to its size from there): a third
# cheaper than rclpy building the Python message. Checked against rclpy.serialization.

_CDR_LE = b"\x00\x01"
_HEADER = struct.Struct("<iII")
_U32 = struct.Struct("<I")
_U32x3 = struct.Struct("<III")


def _cdr_body(raw: bytes, what: str) -> memoryview:
    if len(raw) < 16 or raw[:2] != _CDR_LE:
        raise MessageError(f"{what}: expected little-endian CDR (encapsulation 00 01), got {bytes(raw[:4])!r}")
    return memoryview(raw)[4:]


def _after_header(body: memoryview) -> tuple[int, int]:
    """(stamp ns, offset of the first field after the Header)."""
    sec, nanosec, n = _HEADER.unpack_from(body, 0)
    return sec * _NS + nanosec, 12 + n


def header_of_raw(raw: bytes, what: str = "message") -> tuple[int, str]:
    """(stamp ns, frame_id) of a serialized message that starts with a std_msgs/Header."""
    body = _cdr_body(raw, what)
    sec, nanosec, n = _HEADER.unpack_from(body, 0)
    if n < 1 or 12 + n > len(body):
        raise MessageError(f"{what}: header frame_id of {n} bytes does not fit a {len(body)}-byte message")
    return sec * _NS + nanosec, bytes(body[12:11 + n]).decode(errors="replace")


HEADER_FIRST_TYPES = frozenset({"sensor_msgs/msg/PointCloud2", "geometry_msgs/msg/WrenchStamped",
                                "geometry_msgs/msg/PointStamped", "sensor_msgs/msg/JointState",
                                "geometry_msgs/msg/PoseArray", "diagnostic_msgs/msg/DiagnosticArray"})
"""Types whose CDR starts with a std_msgs/Header: their stamp is bytes 4..12 (:func:`with_stamp`)."""


def with_stamp(raw: bytes, stamp_ns: int) -> bytes:
    """A copy of a serialized message of :data:`HEADER_FIRST_TYPES` with its header stamp set."""
    _cdr_body(raw, "message")
    buf = bytearray(raw)
    _HEADER.pack_into(buf, 4, *divmod(int(stamp_ns), _NS), _HEADER.unpack_from(buf, 4)[2])
    return bytes(buf)


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) & ~(size - 1)


def wrench_from_raw(raw: bytes) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, force (3,), torque (3,)) of a serialized geometry_msgs/WrenchStamped."""
    body = _cdr_body(raw, "WrenchStamped")
    stamp, o = _after_header(body)
    v = np.frombuffer(body, dtype="<f8", count=6, offset=_align(o, 8))
    return stamp, v[0:3].copy(), v[3:6].copy()


def point_from_raw(raw: bytes) -> tuple[int, np.ndarray]:
    """(stamp ns, point (3,)) of a serialized geometry_msgs/PointStamped."""
    body = _cdr_body(raw, "PointStamped")
    stamp, o = _after_header(body)
    return stamp, np.frombuffer(body, dtype="<f8", count=3, offset=_align(o, 8)).copy()


class _Field(NamedTuple):
    """A PointField of a serialized cloud (the attributes :func:`markers_from_cloud` reads)."""

    name: str
    offset: int
    datatype: int
    count: int


class _RawCloud:
    """The fields of a serialized PointCloud2 that :func:`markers_from_cloud` reads."""

    __slots__ = ("header", "height", "width", "fields", "is_bigendian", "point_step", "row_step", "data",
                 "layout_start", "data_start")

    def __init__(self, raw: bytes) -> None:
        body = _cdr_body(raw, "PointCloud2")
        self.header, o = _after_header(body)
        o = _align(o, 4)
        self.layout_start = o
        self.height, self.width, n_fields = _U32x3.unpack_from(body, o)
        o += 12
        fields = []
        for _ in range(n_fields):
            o = _align(o, 4)
            (n,) = _U32.unpack_from(body, o)
            name = bytes(body[o + 4:o + 3 + n]).decode()
            o = _align(o + 4 + n, 4)
            (offset,) = _U32.unpack_from(body, o)
            datatype = body[o + 4]
            o = _align(o + 5, 4)
            (count,) = _U32.unpack_from(body, o)
            o += 4
            fields.append(_Field(name, offset, datatype, count))
        self.fields = fields
        self.is_bigendian = bool(body[o])
        o = _align(o + 1, 4)
        self.point_step, self.row_step, n_data = _U32x3.unpack_from(body, o)
        o += 12
        if o + n_data > len(body):
            raise MessageError(f"PointCloud2: {n_data} data bytes announced, {len(body) - o} present")
        self.data = np.frombuffer(body, dtype=np.uint8, count=n_data, offset=o)
        self.data_start = o


_OWN_LAYOUTS: dict[int, tuple[bytes, int, int]] = {}
"""Clouds of our own layout seen so far: size of the body after the header -> (the layout bytes
from height to the data length, points, offset of the points after the header)."""


def _own_points(raw: bytes) -> tuple[int, np.ndarray] | None:
    """(stamp ns, points) of a cloud whose layout bytes equal one seen before, else None."""
    body = _cdr_body(raw, "PointCloud2")
    stamp, o = _after_header(body)
    o = _align(o, 4)
    known = _OWN_LAYOUTS.get(len(body) - o)
    if known is None or body[o:o + len(known[0])] != known[0]:
        return None
    return stamp, np.frombuffer(body, dtype=CLOUD_POINT_DTYPE, count=known[1], offset=o + known[2])


def _positions(pts: np.ndarray, n_labels: int | None) -> np.ndarray | None:
    index = pts["label_index"].astype(np.int64)
    m = int(n_labels) if n_labels is not None else (int(index.max()) + 1 if index.size else 0)
    if index.size and index.max() >= m:
        return None
    out = np.full((m, 3), np.nan)
    out[index, 0], out[index, 1], out[index, 2] = pts["x"], pts["y"], pts["z"]
    return out


def cloud_from_raw(raw: bytes, n_labels: int | None = None) -> tuple[int, np.ndarray]:
    """(stamp ns, marker positions (M, 3) m) of a serialized PointCloud2 (as ``markers_from_cloud``)."""
    fast = _own_points(raw)
    if fast is not None:  # a layout seen before (a stream's every cloud after the first): no parsing
        out = _positions(fast[1], n_labels)
        if out is not None:
            return fast[0], out
    cloud = _RawCloud(raw)
    f = cloud.fields
    if (len(f) == 4 and not cloud.is_bigendian and int(cloud.point_step) == 16 and int(cloud.height) == 1
            and [(x.name, x.offset, x.datatype) for x in f] == [(n, o, d) for n, o, d, _ in CLOUD_FIELDS]
            and cloud.data.size >= 16 * int(cloud.width)):
        # our own layout (cloud_from_markers): read the points directly
        pts = cloud.data[:16 * int(cloud.width)].view(CLOUD_POINT_DTYPE)
        o, start = cloud.layout_start, cloud.data_start
        if len(_OWN_LAYOUTS) < 64:
            body = memoryview(raw)[4:]
            _OWN_LAYOUTS[len(body) - o] = (bytes(body[o:start]), int(cloud.width), start - o)
        out = _positions(pts, n_labels)
        if out is not None:
            return cloud.header, out
    return cloud.header, markers_from_cloud(cloud, n_labels)


# ------------------------------------------------------------------ serialized (raw) outputs
# The hot publishers keep each message serialized and rewrite its stamp and numbers in place:
# rclpy publishes ``bytes`` as they are (``publish_raw``), which skips the conversion of the
# Python message to C and its serialization (10-30 us per message, 3 us left). A message whose
# strings and sequence lengths are fixed keeps one CDR layout whatever its values, so the offsets
# of its float64 fields are found once, in rclpy's own serialization of a template whose fields
# hold marker values. (rclpy leaves CDR padding bytes unset, so the tests compare what rclpy's
# deserializer reads, not the bytes.)

_STAMP = struct.Struct("<iI")


def _marker_values(n: int, block: int) -> list[float]:
    """n distinct doubles unlike anything a message holds, to find a field block's offset."""
    return [-1.0e300 * (1.0 + 1.0e-6 * (1000 * block + i + 1)) for i in range(n)]


class SerializedMessage:
    """The CDR bytes of one message of fixed layout whose stamp and float64 blocks are rewritten
    in place; a subclass's ``encode`` returns the bytes to publish (a copy, so the next frame can
    be written while DDS still holds this one)."""

    __slots__ = ("_buf", "_blocks", "msgtype")

    def __init__(self, template: Any, markers: Sequence[Sequence[float]]) -> None:
        """``template``: an rclpy message starting with a std_msgs/Header whose float64 blocks
        hold ``markers`` (one list per block, from :func:`_marker_values`)."""
        from rclpy.serialization import serialize_message
        self.msgtype = message_type_name(template)
        self._buf = bytearray(serialize_message(template))
        if self._buf[:2] != _CDR_LE:
            raise MessageError(f"{self.msgtype}: rclpy serialized with encapsulation {bytes(self._buf[:2])!r}, "
                               "expected little-endian CDR 00 01")
        self._blocks = []
        for values in markers:
            key = np.asarray(values, dtype="<f8").tobytes()
            at = self._buf.find(key)
            if at < 0 or self._buf.find(key, at + 1) >= 0:
                raise MessageError(f"{self.msgtype}: a block of {len(values)} float64 fields not found once")
            self._blocks.append(np.frombuffer(self._buf, dtype="<f8", count=len(values), offset=at))

    def _stamped(self, stamp_ns: int) -> bytes:
        """Write the stamp; the bytes to publish (a copy of the template)."""
        _STAMP.pack_into(self._buf, 4, *divmod(int(stamp_ns), _NS))
        return bytes(self._buf)


class SerializedWrench(SerializedMessage):
    """A geometry_msgs/WrenchStamped (force N, torque N·m) kept serialized."""

    __slots__ = ()

    def __init__(self, frame_id: str = LAB_FRAME) -> None:
        v = _marker_values(6, 0)
        super().__init__(wrench_msg(v[:3], v[3:], 0, frame_id), [v])

    def encode(self, force_n: Any, torque_nm: Any, stamp_ns: int) -> bytes:
        b = self._blocks[0]
        b[0:3] = force_n
        b[3:6] = torque_nm
        return self._stamped(stamp_ns)


class SerializedPoint(SerializedMessage):
    """A geometry_msgs/PointStamped (m) kept serialized."""

    __slots__ = ()

    def __init__(self, frame_id: str = LAB_FRAME) -> None:
        v = _marker_values(3, 0)
        super().__init__(point_msg(v, 0, frame_id), [v])

    def encode(self, point_m: Any, stamp_ns: int) -> bytes:
        self._blocks[0][:] = point_m
        return self._stamped(stamp_ns)


class SerializedJointState(SerializedMessage):
    """A sensor_msgs/JointState of fixed names (position rad, velocity rad/s, effort N·m)."""

    __slots__ = ()

    def __init__(self, names: Sequence[str], frame_id: str = "") -> None:
        n = len(names)
        blocks = [_marker_values(n, b) for b in range(3)]
        super().__init__(joint_state_msg(names, blocks[0], 0, velocity=blocks[1], effort=blocks[2],
                                         frame_id=frame_id), blocks)

    def encode(self, position: Any, velocity: Any, effort: Any, stamp_ns: int) -> bytes:
        p, v, e = self._blocks
        p[:], v[:], e[:] = position, velocity, effort
        return self._stamped(stamp_ns)


class SerializedPoses(SerializedMessage):
    """A geometry_msgs/PoseArray of a fixed number of poses (positions m, quaternions x, y, z, w)."""

    __slots__ = ("_poses",)

    def __init__(self, n_poses: int, frame_id: str = LAB_FRAME) -> None:
        v = _marker_values(7 * int(n_poses), 0)
        block = np.asarray(v).reshape(-1, 7)
        super().__init__(poses_msg(block[:, :3], block[:, 3:], 0, frame_id), [v])
        self._poses = self._blocks[0].reshape(-1, 7)

    def encode(self, positions_m: Any, quaternions_xyzw: Any, stamp_ns: int) -> bytes:
        self._poses[:, :3] = positions_m
        self._poses[:, 3:] = quaternions_xyzw
        return self._stamped(stamp_ns)


class SerializedRows(SerializedMessage):
    """A cloud of ``layout`` (:func:`row_cloud`: ``n_rows`` rows of a :class:`legfoot_ros.wire.RowCloud`)
    kept serialized; :attr:`values` is the (n_rows, layout.n_values) float64 view of its rows."""

    __slots__ = ("values", "width")

    def __init__(self, layout: wire.RowCloud, n_rows: int, frame_id: str = LAB_FRAME) -> None:
        n = int(n_rows)
        if n < 1:
            raise MessageError(f"{layout.what} PointCloud2: expected >= 1 rows, got {n_rows!r}")
        k = layout.n_values
        pattern = np.arange(1, k * n + 1, dtype=float).reshape(n, k) * -1.0e300
        super().__init__(row_cloud(layout, pattern, 0, frame_id), [])
        key = pattern[0].astype("<f8").tobytes()
        at = self._buf.find(key)
        if at < 0 or self._buf.find(key, at + 1) >= 0:
            raise MessageError(f"{layout.what} PointCloud2: the data of {n} rows not found once in its serialization")
        self.width = n
        step = layout.point_step // 8
        self.values = np.frombuffer(self._buf, dtype="<f8", count=step * n, offset=at).reshape(n, step)[:, :k]

    def encode_rows(self, rows: Any, stamp_ns: int) -> bytes:
        """``rows`` (n_rows, layout.n_values), NaN kept."""
        self.values[:] = rows
        return self._stamped(stamp_ns)


class SerializedPlates(SerializedRows):
    """A force-plate cloud of :func:`plates_cloud` (P plates) kept serialized."""

    __slots__ = ()

    def __init__(self, n_plates: int, frame_id: str = LAB_FRAME) -> None:
        if int(n_plates) < 1:
            raise MessageError(f"n_plates: expected >= 1, got {n_plates!r}")
        super().__init__(wire.PLATE_CLOUD, n_plates, frame_id)

    def encode(self, plates: Any, stamp_ns: int) -> bytes:
        """``plates`` (P, 9): force N, COP m, free moment N·m per plate (NaN kept)."""
        return self.encode_rows(plates, stamp_ns)


class SerializedReactions(SerializedRows):
    """The reactions cloud of :func:`reactions_cloud` (the five joints) kept serialized."""

    __slots__ = ()

    def __init__(self, frame_id: str = LAB_FRAME) -> None:
        super().__init__(wire.REACTIONS_CLOUD, len(wire.REACTION_JOINTS), frame_id)

    def encode(self, centres_m: Any, reaction_forces_n: Any, knee_force_n: Any, knee_moment_nm: Any,
               stamp_ns: int) -> bytes:
        """The reactions of one frame (``wire.reaction_rows``, written in place): joint centres
        (5, 3) m, the foot joints' forces (4, 3) N, the knee force (3,) N and moment (3,) N·m."""
        wire.reaction_rows(centres_m, reaction_forces_n, knee_force_n, knee_moment_nm, out=self.values)
        return self._stamped(stamp_ns)


class SerializedCloud(SerializedMessage):
    """A marker cloud of :func:`cloud_from_markers` (M points, m) kept serialized."""

    __slots__ = ("_xyz", "width")

    def __init__(self, n_markers: int, frame_id: str = LAB_FRAME) -> None:
        m = int(n_markers)
        pattern = np.arange(1, 3 * m + 1, dtype=float).reshape(m, 3) * -1.0e30
        super().__init__(cloud_from_markers(pattern, 0, frame_id), [])
        points = np.zeros(m, dtype=CLOUD_POINT_DTYPE)
        points["x"], points["y"], points["z"] = pattern[:, 0], pattern[:, 1], pattern[:, 2]
        points["label_index"] = np.arange(m, dtype=np.uint32)
        key = points.tobytes()
        at = self._buf.find(key)
        if at < 0 or self._buf.find(key, at + 1) >= 0:
            raise MessageError(f"PointCloud2: the data of {m} points not found once in its serialization")
        self.width = m
        self._xyz = np.frombuffer(self._buf, dtype="<f4", count=4 * m, offset=at).reshape(m, 4)[:, :3]

    def encode(self, positions_m: Any, stamp_ns: int) -> bytes:
        """``positions_m`` (M, 3), m (NaN kept)."""
        self._xyz[:] = positions_m
        return self._stamped(stamp_ns)
