"""The one CDR codec of the legfoot wire types (no ROS: numpy and struct only).

Every message type the graph publishes or a recording holds has one layout description here
(:class:`CdrLayout`, built by the ``*_layout`` functions from the wire contract,
:mod:`legfoot_ros.wire`), used three ways:

* **in place** for the hot publishers: ``Serialized*`` (:class:`SerializedWrench`,
  :class:`SerializedJointState`, :class:`SerializedCloud`, ...) keep one message's bytes and
  rewrite its stamp and numbers where the layout puts them; ``encode`` returns the bytes to
  publish (``publish_raw``-ready, a copy);
* **in batches** for the recordings: :func:`wrench_stamped`, :func:`point_stamped`,
  :func:`joint_state`, :func:`point_cloud`, :func:`row_cloud`, :func:`plate_cloud`,
  :func:`reaction_cloud`, :func:`pose_array` give ``(N, S)`` uint8, row i message i;
  :func:`diagnostic_array`, :func:`string_message`, :func:`marker_array` (strings vary from
  message to message) are written by :class:`CdrWriter`;
* **decoded** for the hot subscribers: :func:`header_of_raw`, :func:`wrench_from_raw`,
  :func:`point_from_raw`, :func:`cloud_from_raw`, :func:`rows_from_raw` (:func:`plates_from_raw`,
  :func:`reactions_from_raw`), :func:`joint_state_from_raw`, :func:`poses_from_raw`,
  :func:`marker_array_stamp_from_raw`; :func:`with_stamp` restamps.

The bytes are exactly rosbags' ``typestore.serialize_cdr`` (and what ROS 2's Fast-CDR reads):
the encapsulation header ``00 01 00 00`` (CDR, little endian), then the fields in order, each
primitive aligned to its size counted from the end of the header; a string is a uint32 length
(bytes + 1), its UTF-8 bytes and a NUL; a sequence a uint32 count then its elements; padding
bytes are zero (rclpy's own serializer leaves them unset, so ``test_cdr`` compares with it by
deserializing). Times: integer nanoseconds (``stamp_ns``) -> ``header.stamp`` (sec = stamp //
10⁹, nanosec = the rest). Units and frames are those of the message types (m, N, N·m, rad, ...).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final, TypeAlias

import numpy as np

from legfoot_ros import wire
from legfoot_ros.wire import CLOUD_FIELDS, CLOUD_POINT_DTYPE, LAB_FRAME, PLATE_CLOUD, REACTIONS_CLOUD, RowCloud

__all__ = [
    "MessageError", "CDR_HEADER", "CdrLayout", "CdrWriter", "wrench_layout", "point_layout", "joint_state_layout",
    "cloud_layout", "pose_array_layout", "wrench_stamped", "point_stamped", "joint_state", "point_cloud", "row_cloud",
    "plate_cloud", "reaction_cloud", "pose_array", "Status", "diagnostic_array", "string_message", "marker_array",
    "SerializedMessage", "SerializedWrench", "SerializedPoint", "SerializedJointState", "SerializedPoses",
    "SerializedCloud", "SerializedRows", "SerializedPlates", "SerializedReactions", "HEADER_FIRST_TYPES",
    "header_of_raw", "with_stamp", "wrench_from_raw", "point_from_raw", "cloud_from_raw", "rows_from_raw",
    "plates_from_raw", "reactions_from_raw", "joint_state_from_raw", "poses_from_raw", "marker_array_stamp_from_raw", "markers_from_cloud", "rows_from_cloud",
    "FIELD_DTYPES",
]

_NS: Final = 10**9

CDR_HEADER: Final = b"\x00\x01\x00\x00"
"""The encapsulation header: CDR, little endian, no options."""
_CDR_LE: Final = CDR_HEADER[:2]


class MessageError(ValueError):
    """A message (or the arrays for one) does not have the expected layout; names the field."""


# ------------------------------------------------------------------------------------------ layouts

class CdrLayout:
    """The byte layout of one CDR message whose sizes are all known: build it field by field
    (:meth:`header`, :meth:`const`, :meth:`string`, :meth:`field`, ...); :meth:`rows` gives N
    messages with the constant bytes set and a structured view to fill the named fields,
    :meth:`offset` a field's byte offset (encapsulation header included)."""

    def __init__(self, msgtype: str) -> None:
        self.msgtype = msgtype
        self.pos = 0                                    # bytes after the encapsulation header
        self._names: list[str] = []
        self._formats: list[object] = []
        self._offsets: list[int] = []
        self._consts: list[tuple[int, bytes]] = []

    def _align(self, n: int) -> None:
        self.pos += -self.pos % n

    def const(self, fmt: str, value: int | float | bool) -> None:
        """A primitive of struct format ``fmt`` (one of B ? I i d ...) with the same value in every message."""
        data = struct.pack("<" + fmt, value)
        self._align(len(data))
        self._consts.append((self.pos, data))
        self.pos += len(data)

    def string(self, text: str) -> None:
        """A string constant in every message."""
        data = text.encode("utf-8") + b"\x00"
        self.const("I", len(data))
        self._consts.append((self.pos, data))
        self.pos += len(data)

    def field(self, name: str, dtype: str | np.dtype, shape: tuple[int, ...] = (), align: int | None = None) -> None:
        """A varying field ``name`` of ``dtype`` (little endian) and ``shape`` per message, aligned
        to ``align`` (default: the dtype's item size)."""
        dt = np.dtype(dtype)
        self._align(dt.itemsize if align is None else align)
        self._names.append(name)
        self._formats.append((dt, shape) if shape else dt)
        self._offsets.append(4 + self.pos)
        self.pos += dt.itemsize * int(np.prod(shape, dtype=np.int64))

    def header(self, frame_id: str) -> None:
        """``std_msgs/msg/Header``: fields ``sec`` (int32) and ``nanosec`` (uint32), the constant frame_id."""
        if not isinstance(frame_id, str):
            raise MessageError(f"frame_id: expected a string, got {frame_id!r}")
        self.field("sec", "<i4")
        self.field("nanosec", "<u4")
        self.string(frame_id)

    def float64_sequence(self, name: str, count: int) -> None:
        """A ``float64[]`` of ``count`` elements per message (field ``name``, shape (count,)); none when 0."""
        self.const("I", count)
        if count:
            self.field(name, "<f8", (count,))

    @property
    def size(self) -> int:
        """Bytes per message, encapsulation header included."""
        return 4 + self.pos

    def offset(self, name: str) -> int:
        """Byte offset of field ``name`` in a message (encapsulation header included)."""
        return self._offsets[self._names.index(name)]

    def template(self) -> bytearray:
        """One message with the header and constants set, padding and fields zero."""
        out = bytearray(self.size)
        out[:4] = CDR_HEADER
        for pos, data in self._consts:
            out[4 + pos:4 + pos + len(data)] = data
        return out

    def rows(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(raw, view)``: raw ``(n, size)`` uint8 with the header and constants set (padding
        zero), and the structured ``(n,)`` view of the same memory whose fields are to be filled."""
        raw = np.empty((n, self.size), dtype=np.uint8)
        raw[:] = np.frombuffer(bytes(self.template()), dtype=np.uint8)
        dtype = np.dtype({"names": self._names, "formats": self._formats, "offsets": self._offsets,
                          "itemsize": self.size})
        return raw, raw.reshape(-1).view(dtype)


def wrench_layout(frame_id: str = LAB_FRAME) -> CdrLayout:
    """``geometry_msgs/msg/WrenchStamped``: field ``wrench`` (6,) float64 = force N, torque N·m."""
    lay = CdrLayout(wire.WRENCH_STAMPED)
    lay.header(frame_id)
    lay.field("wrench", "<f8", (6,))
    return lay


def point_layout(frame_id: str = LAB_FRAME) -> CdrLayout:
    """``geometry_msgs/msg/PointStamped``: field ``point`` (3,) float64, m."""
    lay = CdrLayout(wire.POINT_STAMPED)
    lay.header(frame_id)
    lay.field("point", "<f8", (3,))
    return lay


def joint_state_layout(frame_id: str, names: Sequence[str], velocity: bool = True, effort: bool = True) -> CdrLayout:
    """``sensor_msgs/msg/JointState`` of fixed ``names``: fields ``position`` (rad), ``velocity``
    (rad/s, empty when False) and ``effort`` (N·m, empty when False), (len(names),) float64 each."""
    if isinstance(names, str) or any(not isinstance(x, str) for x in names):
        raise MessageError(f"names: expected a list of strings, got {names!r}")
    n = len(names)
    lay = CdrLayout(wire.JOINT_STATE)
    lay.header(frame_id)
    lay.const("I", n)
    for name in names:
        lay.string(name)
    lay.float64_sequence("position", n)
    lay.float64_sequence("velocity", n if velocity else 0)
    lay.float64_sequence("effort", n if effort else 0)
    return lay


def cloud_layout(frame_id: str, fields: Sequence[tuple[str, int, int, int]], point: np.dtype,
                 width: int) -> CdrLayout:
    """An unordered ``sensor_msgs/msg/PointCloud2`` (height 1, ``width`` points of dtype ``point``
    with the PointFields ``fields`` (name, offset, datatype, count), little endian, is_dense
    False) whose points are the field ``points``."""
    step = point.itemsize
    lay = CdrLayout(wire.POINT_CLOUD2)
    lay.header(frame_id)
    lay.const("I", 1)                   # height
    lay.const("I", width)               # width
    lay.const("I", len(fields))
    for name, offset, datatype, count in fields:
        lay.string(name)
        lay.const("I", offset)
        lay.const("B", datatype)
        lay.const("I", count)
    lay.const("?", False)               # is_bigendian
    lay.const("I", step)                # point_step
    lay.const("I", step * width)        # row_step
    lay.const("I", step * width)        # data: uint8[] count
    lay.field("points", point, (width,), align=1)
    lay.const("?", False)               # is_dense
    return lay


def pose_array_layout(frame_id: str, n_poses: int) -> CdrLayout:
    """``geometry_msgs/msg/PoseArray`` of ``n_poses``: field ``poses`` (B, 7) float64 = position m,
    quaternion x, y, z, w (none when B = 0)."""
    lay = CdrLayout(wire.POSE_ARRAY)
    lay.header(frame_id)
    lay.const("I", n_poses)
    if n_poses:
        lay.field("poses", "<f8", (n_poses, 7))
    return lay


# ------------------------------------------------------------------------------------ batch encode

def _stamp_fields(view: np.ndarray, stamps_ns: np.ndarray) -> None:
    sec, nsec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), _NS)
    view["sec"] = sec
    view["nanosec"] = nsec


def wrench_stamped(stamps_ns: np.ndarray, frame_id: str, forces: np.ndarray, torques: np.ndarray) -> np.ndarray:
    """``geometry_msgs/msg/WrenchStamped`` rows: forces and torques (N, 3) float64."""
    raw, view = wrench_layout(frame_id).rows(len(stamps_ns))
    _stamp_fields(view, stamps_ns)
    w = view["wrench"]
    w[:, :3] = forces
    w[:, 3:] = torques
    return raw


def point_stamped(stamps_ns: np.ndarray, frame_id: str, points: np.ndarray) -> np.ndarray:
    """``geometry_msgs/msg/PointStamped`` rows: points (N, 3) float64."""
    raw, view = point_layout(frame_id).rows(len(stamps_ns))
    _stamp_fields(view, stamps_ns)
    view["point"] = points
    return raw


def joint_state(stamps_ns: np.ndarray, frame_id: str, names: Sequence[str], position: np.ndarray,
                velocity: np.ndarray | None, effort: np.ndarray | None) -> np.ndarray:
    """``sensor_msgs/msg/JointState`` rows: the same ``names`` in every message; position,
    velocity, effort (N, len(names)) float64, velocity/effort None for empty arrays."""
    raw, view = joint_state_layout(frame_id, names, velocity is not None, effort is not None).rows(len(stamps_ns))
    _stamp_fields(view, stamps_ns)
    if len(names):
        for key, value in (("position", position), ("velocity", velocity), ("effort", effort)):
            if value is not None:
                view[key] = value
    return raw


def point_cloud(stamps_ns: np.ndarray, frame_id: str, positions: np.ndarray) -> np.ndarray:
    """``sensor_msgs/msg/PointCloud2`` rows of the marker clouds (the layout of
    ``wire.CLOUD_FIELDS``: height 1, width M, x y z float32 + label_index uint32 = i, 16-byte
    points, little endian, is_dense False): positions (N, M, 3) float64, cast to float32."""
    m = positions.shape[1]
    raw, view = cloud_layout(frame_id, CLOUD_FIELDS, CLOUD_POINT_DTYPE, m).rows(len(stamps_ns))
    _stamp_fields(view, stamps_ns)
    pts = view["points"]
    for k, axis in enumerate("xyz"):
        pts[axis] = positions[:, :, k]
    pts["label_index"] = np.arange(m, dtype=np.uint32)
    return raw


def row_cloud(layout: RowCloud, stamps_ns: np.ndarray, frame_id: str, rows: np.ndarray) -> np.ndarray:
    """``sensor_msgs/msg/PointCloud2`` rows of the clouds of ``layout`` (a ``wire.RowCloud``: height
    1, width W, points of float64 ``layout.values`` and the uint32 ``layout.index`` =
    ``layout.first_index`` + i, the padding after it zero, little endian, is_dense False):
    ``rows`` (N, W, layout.n_values) float64, NaN kept."""
    w = rows.shape[1]
    raw, view = cloud_layout(frame_id, layout.fields, layout.dtype, w).rows(len(stamps_ns))
    _stamp_fields(view, stamps_ns)
    pts = view["points"]
    for c, name in enumerate(layout.values):
        pts[name] = rows[:, :, c]
    pts[layout.index] = np.arange(layout.first_index, layout.first_index + w, dtype=np.uint32)
    return raw


def plate_cloud(stamps_ns: np.ndarray, frame_id: str, plates: np.ndarray) -> np.ndarray:
    """Rows of force-plate clouds (``wire.PLATE_CLOUD``: per plate force N, COP m, free moment
    N·m, plate = i + 1): plates (N, P, 9) float64, NaN kept."""
    return row_cloud(PLATE_CLOUD, stamps_ns, frame_id, plates)


def reaction_cloud(stamps_ns: np.ndarray, frame_id: str, reactions: np.ndarray) -> np.ndarray:
    """Rows of reactions clouds (``wire.REACTIONS_CLOUD``: per joint of ``wire.REACTION_JOINTS``
    centre m, force N, moment N·m, joint = i): reactions (N, 5, 9) float64, NaN kept."""
    return row_cloud(REACTIONS_CLOUD, stamps_ns, frame_id, reactions)


def pose_array(stamps_ns: np.ndarray, frame_id: str, positions: np.ndarray, quaternions: np.ndarray) -> np.ndarray:
    """``geometry_msgs/msg/PoseArray`` rows: positions (N, B, 3) m and quaternions (N, B, 4)
    x, y, z, w float64."""
    b = positions.shape[1]
    raw, view = pose_array_layout(frame_id, b).rows(len(stamps_ns))
    _stamp_fields(view, stamps_ns)
    if b:
        poses = view["poses"]
        poses[:, :, :3] = positions
        poses[:, :, 3:] = quaternions
    return raw


# --------------------------------------------------------------------- messages of varying strings

_U32: Final = struct.Struct("<I")
_I32: Final = struct.Struct("<i")


class CdrWriter:
    """A little-endian CDR writer (encapsulation 00 01): each value aligned to its size from the
    end of the encapsulation header, padding zero, as Fast CDR and rosbags write them."""

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(CDR_HEADER)

    def _pad(self, size: int) -> None:
        self.buf += bytes(-(len(self.buf) - 4) % size)

    def u8(self, v: int) -> None:
        self.buf.append(v)

    def u32(self, v: int) -> None:
        self._pad(4)
        self.buf += _U32.pack(v)

    def i32(self, v: int) -> None:
        self._pad(4)
        self.buf += _I32.pack(v)

    def stamp(self, stamp_ns: int) -> None:
        """A ``builtin_interfaces/Time``."""
        sec, nsec = divmod(int(stamp_ns), _NS)
        self.i32(sec)
        self.u32(nsec)

    def string(self, text: str) -> None:
        data = text.encode("utf-8") + b"\x00"
        self.u32(len(data))
        self.buf += data

    def f64s(self, values: Any) -> None:
        self._pad(8)
        self.buf += np.ascontiguousarray(values, dtype="<f8").tobytes()

    def f32s(self, values: Any) -> None:
        self._pad(4)
        self.buf += np.asarray(values, dtype="<f4").tobytes()

    def boolean(self, v: bool) -> None:
        self.buf.append(1 if v else 0)

    def bytes(self) -> bytes:
        return bytes(self.buf)


Status: TypeAlias = tuple[int, str, str, str, Sequence[tuple[str, str]]]
"""One ``diagnostic_msgs/msg/DiagnosticStatus``: level (0-3), name, message, hardware_id and the
(key, value) pairs."""


def diagnostic_array(stamp_ns: int, frame_id: str, statuses: Sequence[Status]) -> bytes:
    """One ``diagnostic_msgs/msg/DiagnosticArray``."""
    w = CdrWriter()
    w.stamp(stamp_ns)
    w.string(frame_id)
    w.u32(len(statuses))
    for level, name, message, hardware_id, values in statuses:
        w.u8(level)
        w.string(name)
        w.string(message)
        w.string(hardware_id)
        w.u32(len(values))
        for key, value in values:
            w.string(key)
            w.string(value)
    return w.bytes()


def string_message(text: str) -> bytes:
    """One ``std_msgs/msg/String``."""
    w = CdrWriter()
    w.string(text)
    return w.bytes()


_POSE_IDENTITY: Final = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def marker_array(specs: Sequence[Any], stamp_ns: int) -> bytes:
    """One ``visualization_msgs/msg/MarkerArray`` of
    :class:`~legfoot_ros.nodes.visualization.MarkerSpec` s (every header at ``stamp_ns`` in the
    spec's frame, identity pose, lifetime s -> Duration, points m; the viewers' drawing that the
    dynamics node sends per visualized frame)."""
    w = CdrWriter()
    w.u32(len(specs))
    for sp in specs:
        w.stamp(stamp_ns)
        w.string(sp.frame_id)
        w.string(sp.ns)
        w.i32(int(sp.id))
        w.i32(int(sp.type))
        w.i32(int(sp.action))
        w.f64s(_POSE_IDENTITY)
        w.f64s(np.asarray(sp.scale, dtype=float))
        w.f32s(sp.color)
        w.stamp(max(int(round(float(sp.lifetime_s) * _NS)), 0))   # lifetime: a Duration
        w.boolean(False)          # frame_locked
        pts = np.asarray(sp.points, dtype=float).reshape(-1, 3)
        w.u32(len(pts))
        if len(pts):
            w.f64s(pts)
        w.u32(0)                  # colors
        w.string("")              # texture_resource
        w.stamp(0)                # texture: header stamp
        w.string("")              # frame_id
        w.string("")              # format
        w.u32(0)                  # data
        w.u32(0)                  # uv_coordinates
        w.string("")              # text
        w.string("")              # mesh_resource
        w.string("")              # mesh_file: filename
        w.u32(0)                  # data
        w.boolean(False)          # mesh_use_embedded_materials
    return w.bytes()


# --------------------------------------------------------------------------------- in-place encode
# The hot publishers keep each message serialized and rewrite its stamp and numbers in place:
# rclpy publishes ``bytes`` as they are (``publish_raw``), which skips the conversion of a
# Python message to C and its serialization (10-30 us per message, 3 us left). A message whose
# strings and sequence lengths are fixed keeps one layout whatever its values.

_STAMP: Final = struct.Struct("<iI")


class SerializedMessage:
    """The CDR bytes of one message of a fixed :class:`CdrLayout` whose stamp and fields are
    rewritten in place; a subclass's ``encode`` returns the bytes to publish (a copy, so the next
    frame can be written while DDS still holds this one). ``msgtype`` is its ROS type name."""

    __slots__ = ("_buf", "msgtype")

    def __init__(self, layout: CdrLayout) -> None:
        self.msgtype = layout.msgtype
        self._buf = layout.template()

    def _f64(self, layout: CdrLayout, name: str, count: int) -> np.ndarray:
        """The float64 view of ``count`` values of field ``name`` in the buffer."""
        return np.frombuffer(self._buf, dtype="<f8", count=count, offset=layout.offset(name))

    def _stamped(self, stamp_ns: int) -> bytes:
        """Write the stamp; the bytes to publish (a copy)."""
        _STAMP.pack_into(self._buf, 4, *divmod(int(stamp_ns), _NS))
        return bytes(self._buf)


class SerializedWrench(SerializedMessage):
    """A geometry_msgs/WrenchStamped (force N, torque N·m) kept serialized."""

    __slots__ = ("_w",)

    def __init__(self, frame_id: str = LAB_FRAME) -> None:
        lay = wrench_layout(frame_id)
        super().__init__(lay)
        self._w = self._f64(lay, "wrench", 6)

    def encode(self, force_n: Any, torque_nm: Any, stamp_ns: int) -> bytes:
        w = self._w
        w[0:3] = force_n
        w[3:6] = torque_nm
        return self._stamped(stamp_ns)


class SerializedPoint(SerializedMessage):
    """A geometry_msgs/PointStamped (m) kept serialized."""

    __slots__ = ("_p",)

    def __init__(self, frame_id: str = LAB_FRAME) -> None:
        lay = point_layout(frame_id)
        super().__init__(lay)
        self._p = self._f64(lay, "point", 3)

    def encode(self, point_m: Any, stamp_ns: int) -> bytes:
        self._p[:] = point_m
        return self._stamped(stamp_ns)


class SerializedJointState(SerializedMessage):
    """A sensor_msgs/JointState of fixed names (position rad, velocity rad/s, effort N·m)."""

    __slots__ = ("_p", "_v", "_e")

    def __init__(self, names: Sequence[str], frame_id: str = "") -> None:
        n = len(names)
        if n < 1:
            raise MessageError(f"names: expected >= 1 joint names, got {list(names)!r}")
        lay = joint_state_layout(frame_id, names)
        super().__init__(lay)
        self._p, self._v, self._e = (self._f64(lay, key, n) for key in ("position", "velocity", "effort"))

    def encode(self, position: Any, velocity: Any, effort: Any, stamp_ns: int) -> bytes:
        self._p[:], self._v[:], self._e[:] = position, velocity, effort
        return self._stamped(stamp_ns)


class SerializedPoses(SerializedMessage):
    """A geometry_msgs/PoseArray of a fixed number of poses (positions m, quaternions x, y, z, w)."""

    __slots__ = ("_poses",)

    def __init__(self, n_poses: int, frame_id: str = LAB_FRAME) -> None:
        n = int(n_poses)
        if n < 1:
            raise MessageError(f"n_poses: expected >= 1, got {n_poses!r}")
        lay = pose_array_layout(frame_id, n)
        super().__init__(lay)
        self._poses = self._f64(lay, "poses", 7 * n).reshape(n, 7)

    def encode(self, positions_m: Any, quaternions_xyzw: Any, stamp_ns: int) -> bytes:
        self._poses[:, :3] = positions_m
        self._poses[:, 3:] = quaternions_xyzw
        return self._stamped(stamp_ns)


class SerializedRows(SerializedMessage):
    """A cloud of ``layout`` (``n_rows`` rows of a :class:`legfoot_ros.wire.RowCloud`) kept
    serialized; :attr:`values` is the (n_rows, layout.n_values) float64 view of its rows."""

    __slots__ = ("values", "width")

    def __init__(self, layout: RowCloud, n_rows: int, frame_id: str = LAB_FRAME) -> None:
        n = int(n_rows)
        if n < 1:
            raise MessageError(f"{layout.what} PointCloud2: expected >= 1 rows, got {n_rows!r}")
        lay = cloud_layout(frame_id, layout.fields, layout.dtype, n)
        super().__init__(lay)
        at = lay.offset("points")
        pts = np.frombuffer(self._buf, dtype=layout.dtype, count=n, offset=at)
        pts[layout.index] = np.arange(layout.first_index, layout.first_index + n, dtype=np.uint32)
        self.width = n
        step = layout.point_step // 8
        self.values = np.frombuffer(self._buf, dtype="<f8", count=step * n, offset=at).reshape(n, step)[:, :layout.n_values]

    def encode_rows(self, rows: Any, stamp_ns: int) -> bytes:
        """``rows`` (n_rows, layout.n_values), NaN kept."""
        self.values[:] = rows
        return self._stamped(stamp_ns)


class SerializedPlates(SerializedRows):
    """A force-plate cloud (``wire.PLATE_CLOUD``, P plates) kept serialized."""

    __slots__ = ()

    def __init__(self, n_plates: int, frame_id: str = LAB_FRAME) -> None:
        if int(n_plates) < 1:
            raise MessageError(f"n_plates: expected >= 1, got {n_plates!r}")
        super().__init__(PLATE_CLOUD, n_plates, frame_id)

    def encode(self, plates: Any, stamp_ns: int) -> bytes:
        """``plates`` (P, 9): force N, COP m, free moment N·m per plate (NaN kept)."""
        return self.encode_rows(plates, stamp_ns)


class SerializedReactions(SerializedRows):
    """The reactions cloud (``wire.REACTIONS_CLOUD``, the five joints) kept serialized."""

    __slots__ = ()

    def __init__(self, frame_id: str = LAB_FRAME) -> None:
        super().__init__(REACTIONS_CLOUD, len(wire.REACTION_JOINTS), frame_id)

    def encode(self, centres_m: Any, reaction_forces_n: Any, knee_force_n: Any, knee_moment_nm: Any,
               stamp_ns: int) -> bytes:
        """The reactions of one frame (``wire.reaction_rows``, written in place): joint centres
        (5, 3) m, the foot joints' forces (4, 3) N, the knee force (3,) N and moment (3,) N·m."""
        wire.reaction_rows(centres_m, reaction_forces_n, knee_force_n, knee_moment_nm, out=self.values)
        return self._stamped(stamp_ns)


class SerializedCloud(SerializedMessage):
    """A marker cloud (``wire.CLOUD_FIELDS``, M points, m as float32) kept serialized."""

    __slots__ = ("_xyz", "width")

    def __init__(self, n_markers: int, frame_id: str = LAB_FRAME) -> None:
        m = int(n_markers)
        if m < 1:
            raise MessageError(f"n_markers: expected >= 1, got {n_markers!r}")
        lay = cloud_layout(frame_id, CLOUD_FIELDS, CLOUD_POINT_DTYPE, m)
        super().__init__(lay)
        at = lay.offset("points")
        np.frombuffer(self._buf, dtype=CLOUD_POINT_DTYPE, count=m, offset=at)["label_index"] = np.arange(m)
        self.width = m
        self._xyz = np.frombuffer(self._buf, dtype="<f4", count=4 * m, offset=at).reshape(m, 4)[:, :3]

    def encode(self, positions_m: Any, stamp_ns: int) -> bytes:
        """``positions_m`` (M, 3), m (NaN kept)."""
        self._xyz[:] = positions_m
        return self._stamped(stamp_ns)


# ------------------------------------------------------------------------------------------ decode
# The hot subscriptions of the filter, dynamics and recorder nodes take the serialized message
# (rclpy ``raw=True``) and read the few fields they need from its CDR bytes: a third cheaper
# than rclpy building the Python message.

FIELD_DTYPES: Final = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
"""numpy codes of the sensor_msgs/PointField datatypes INT8 (1) .. FLOAT64 (8)."""

_HEADER: Final = struct.Struct("<iII")
_U32x3: Final = struct.Struct("<III")

HEADER_FIRST_TYPES: Final = frozenset({wire.POINT_CLOUD2, wire.WRENCH_STAMPED, wire.POINT_STAMPED, wire.JOINT_STATE,
                                       wire.POSE_ARRAY, wire.DIAGNOSTIC_ARRAY})
"""Types whose CDR starts with a std_msgs/Header: their stamp is bytes 4..12 (:func:`with_stamp`)."""


def _cdr_body(raw: bytes, what: str) -> memoryview:
    if len(raw) < 16 or raw[:2] != _CDR_LE:
        raise MessageError(f"{what}: expected little-endian CDR (encapsulation 00 01), got {bytes(raw[:4])!r}")
    return memoryview(raw)[4:]


def _after_header(body: memoryview) -> tuple[int, int]:
    """(stamp ns, offset of the first field after the Header)."""
    sec, nanosec, n = _HEADER.unpack_from(body, 0)
    return sec * _NS + nanosec, 12 + n


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) & ~(size - 1)


def header_of_raw(raw: bytes, what: str = "message") -> tuple[int, str]:
    """(stamp ns, frame_id) of a serialized message that starts with a std_msgs/Header."""
    body = _cdr_body(raw, what)
    sec, nanosec, n = _HEADER.unpack_from(body, 0)
    if n < 1 or 12 + n > len(body):
        raise MessageError(f"{what}: header frame_id of {n} bytes does not fit a {len(body)}-byte message")
    return sec * _NS + nanosec, bytes(body[12:11 + n]).decode(errors="replace")


def with_stamp(raw: bytes, stamp_ns: int) -> bytes:
    """A copy of a serialized message of :data:`HEADER_FIRST_TYPES` with its header stamp set."""
    _cdr_body(raw, "message")
    buf = bytearray(raw)
    _HEADER.pack_into(buf, 4, *divmod(int(stamp_ns), _NS), _HEADER.unpack_from(buf, 4)[2])
    return bytes(buf)


def wrench_from_raw(raw: bytes) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, force (3,) N, torque (3,) N·m) of a serialized geometry_msgs/WrenchStamped."""
    body = _cdr_body(raw, "WrenchStamped")
    stamp, o = _after_header(body)
    v = np.frombuffer(body, dtype="<f8", count=6, offset=_align(o, 8))
    return stamp, v[0:3].copy(), v[3:6].copy()


def point_from_raw(raw: bytes) -> tuple[int, np.ndarray]:
    """(stamp ns, point (3,) m) of a serialized geometry_msgs/PointStamped."""
    body = _cdr_body(raw, "PointStamped")
    stamp, o = _after_header(body)
    return stamp, np.frombuffer(body, dtype="<f8", count=3, offset=_align(o, 8)).copy()


def _f64_sequence(body: memoryview, o: int, what: str) -> tuple[np.ndarray, int]:
    """(float64[] at offset ``o`` of the body, offset after it)."""
    o = _align(o, 4)
    (n,) = _U32.unpack_from(body, o)
    o += 4
    if n:
        o = _align(o, 8)
    if o + 8 * n > len(body):
        raise MessageError(f"{what}: a sequence of {n} float64 does not fit a {len(body)}-byte message")
    return np.frombuffer(body, dtype="<f8", count=n, offset=o).astype(float), o + 8 * n


def joint_state_from_raw(raw: bytes) -> tuple[int, list[str], np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(stamp ns, names, position rad, velocity rad/s or None, effort N·m or None) of a serialized
    sensor_msgs/JointState (an empty array gives None, as ``nodes.messages.joint_state_from_msg``)."""
    body = _cdr_body(raw, "JointState")
    stamp, o = _after_header(body)
    o = _align(o, 4)
    (n,) = _U32.unpack_from(body, o)
    o += 4
    names = []
    for _ in range(n):
        o = _align(o, 4)
        (k,) = _U32.unpack_from(body, o)
        names.append(bytes(body[o + 4:o + 3 + k]).decode())
        o += 4 + k
    position, o = _f64_sequence(body, o, "JointState")
    velocity, o = _f64_sequence(body, o, "JointState")
    effort, o = _f64_sequence(body, o, "JointState")
    return stamp, names, position, (velocity if velocity.size else None), (effort if effort.size else None)


def poses_from_raw(raw: bytes) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, positions (B, 3) m, quaternions (B, 4) x, y, z, w) of a serialized geometry_msgs/PoseArray."""
    body = _cdr_body(raw, "PoseArray")
    stamp, o = _after_header(body)
    o = _align(o, 4)
    (n,) = _U32.unpack_from(body, o)
    o = _align(o + 4, 8) if n else o + 4
    if o + 56 * n > len(body):
        raise MessageError(f"PoseArray: {n} poses do not fit a {len(body)}-byte message")
    poses = np.frombuffer(body, dtype="<f8", count=7 * n, offset=o).reshape(n, 7).astype(float)
    return stamp, poses[:, :3].copy(), poses[:, 3:].copy()


def marker_array_stamp_from_raw(raw: bytes) -> int | None:
    """Stamp (ns) of a serialized MarkerArray: its first marker's header stamp, None for an empty array."""
    if len(raw) < 8 or bytes(raw[:2]) != _CDR_LE:
        raise MessageError(f"MarkerArray: expected little-endian CDR (encapsulation 00 01), got {bytes(raw[:4])!r}")
    (n,) = _U32.unpack_from(raw, 4)
    if n == 0:
        return None
    if len(raw) < 16:
        raise MessageError(f"MarkerArray: {n} markers do not fit a {len(raw)}-byte message")
    sec, nanosec = _STAMP.unpack_from(raw, 8)
    return sec * _NS + nanosec


# -- PointCloud2: any layout by its fields (duck-typed messages: rclpy, rosbags or a raw cloud)

def _cloud_points(msg: Any, names: Sequence[str], what: str) -> np.ndarray:
    """The points of a PointCloud2 as a structured array of the fields ``names`` (those present),
    in the cloud's endianness; row padding of an organized cloud skipped."""
    fields = {f.name: f for f in msg.fields}
    endian = ">" if msg.is_bigendian else "<"
    wanted, formats, offsets = [], [], []
    for name in names:
        f = fields.get(name)
        if f is None:
            continue
        code = FIELD_DTYPES.get(int(f.datatype))
        if code is None or int(f.count) != 1:
            raise MessageError(f"{what} field {name!r}: unsupported datatype {f.datatype} / count {f.count}")
        wanted.append(name)
        formats.append(endian + code)
        offsets.append(int(f.offset))
    step = int(msg.point_step)
    n_points = int(msg.width) * int(msg.height)
    dtype = np.dtype({"names": wanted, "formats": formats, "offsets": offsets, "itemsize": step})
    raw = np.frombuffer(bytes(msg.data) if not isinstance(msg.data, np.ndarray) else msg.data.tobytes(),
                        dtype=np.uint8)
    if raw.size < n_points * step:
        raise MessageError(f"{what}: data holds {raw.size} bytes, expected {n_points} points x {step}")
    if int(msg.height) > 1 and int(msg.row_step) != step * int(msg.width):
        rows = raw[: int(msg.row_step) * int(msg.height)].reshape(int(msg.height), int(msg.row_step))
        raw = rows[:, : step * int(msg.width)].reshape(-1)
    return raw[: n_points * step].view(dtype)


def markers_from_cloud(msg: Any, n_labels: int | None = None) -> np.ndarray:
    """Marker positions (M, 3), m, float64, from a PointCloud2 (rclpy or rosbags message).

    Points are placed by their ``label_index`` (so a cloud whose NaN points were dropped still
    gives every marker its row; rows without a point are NaN). Without a ``label_index`` field
    point i is row i. M is ``n_labels`` if given, else the largest index + 1 (the width).
    Any little- or big-endian layout with FLOAT32/FLOAT64 x, y, z is read.
    """
    fields = {f.name for f in msg.fields}
    missing = [n for n in ("x", "y", "z") if n not in fields]
    if missing:
        raise MessageError(f"PointCloud2: no field(s) {missing}; fields are {sorted(fields)}")
    points = _cloud_points(msg, ("x", "y", "z", "label_index"), "PointCloud2")
    xyz = np.stack([points["x"], points["y"], points["z"]], axis=1).astype(float)
    if "label_index" in fields:
        index = points["label_index"].astype(np.int64)
    else:
        index = np.arange(len(points))
    m = int(n_labels) if n_labels is not None else (int(index.max()) + 1 if index.size else 0)
    if index.size and (index.min() < 0 or index.max() >= m):
        raise MessageError(f"PointCloud2: label_index {int(index.max())} out of range for {m} labels")
    out = np.full((m, 3), np.nan)
    out[index] = xyz
    return out


def rows_from_cloud(layout: RowCloud, msg: Any, n_rows: int | None = None) -> np.ndarray:
    """(N, layout.n_values) float64 rows of a cloud of ``layout`` (rclpy or rosbags message, any
    endianness, field order and numeric datatypes with the layout's names). Row r is the point
    whose index field is ``layout.first_index`` + r (point order without that field); N is
    ``n_rows`` if given, else the largest index - first_index + 1. A row without a point is NaN,
    a point beyond N left out."""
    fields = {f.name for f in msg.fields}
    names = list(layout.values)
    what = f"{layout.what} PointCloud2"
    missing = [n for n in names if n not in fields]
    if missing:
        raise MessageError(f"{what}: no field(s) {missing}; fields are {sorted(fields)}")
    points = _cloud_points(msg, names + [layout.index], what)
    first = layout.first_index
    row = (points[layout.index].astype(np.int64) - first) if layout.index in fields else np.arange(len(points))
    if row.size and row.min() < 0:
        raise MessageError(f"{what}: {layout.index} {int(row.min()) + first}, expected {first}, {first + 1}, ...")
    n = int(n_rows) if n_rows is not None else (int(row.max()) + 1 if row.size else 0)
    out = np.full((n, layout.n_values), np.nan)
    keep = row < n
    for c, name in enumerate(names):
        out[row[keep], c] = points[name][keep]
    return out


@dataclass(frozen=True, slots=True)
class _Field:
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


_KNOWN: dict[tuple[str, int], tuple[bytes, int, int]] = {}
"""Clouds of our own layouts seen so far: (the layout's name, size of the body after the header)
-> (the layout bytes from height to the data length, points, offset of the points after the
header). A stream's every cloud after the first is read without parsing its fields again."""


def _known_points(kind: str, raw: bytes, dtype: np.dtype) -> tuple[int, np.ndarray] | None:
    """(stamp ns, points) of a cloud whose layout bytes equal one of ``kind`` seen before, else None."""
    body = _cdr_body(raw, "PointCloud2")
    stamp, o = _after_header(body)
    o = _align(o, 4)
    known = _KNOWN.get((kind, len(body) - o))
    if known is None or body[o:o + len(known[0])] != known[0]:
        return None
    return stamp, np.frombuffer(body, dtype=dtype, count=known[1], offset=o + known[2])


def _remember(kind: str, raw: bytes, cloud: _RawCloud) -> None:
    if len(_KNOWN) < 128:
        body = memoryview(raw)[4:]
        o, start = cloud.layout_start, cloud.data_start
        _KNOWN[(kind, len(body) - o)] = (bytes(body[o:start]), int(cloud.width), start - o)


def _own_layout(cloud: _RawCloud, fields: Sequence[tuple[str, int, int, int]], step: int) -> bool:
    return (not cloud.is_bigendian and int(cloud.point_step) == step and int(cloud.height) == 1
            and [(x.name, x.offset, x.datatype, x.count) for x in cloud.fields] == list(fields)
            and cloud.data.size >= step * int(cloud.width))


def _positions(pts: np.ndarray, n_labels: int | None) -> np.ndarray | None:
    index = pts["label_index"].astype(np.int64)
    m = int(n_labels) if n_labels is not None else (int(index.max()) + 1 if index.size else 0)
    if index.size and index.max() >= m:
        return None
    out = np.full((m, 3), np.nan)
    out[index, 0], out[index, 1], out[index, 2] = pts["x"], pts["y"], pts["z"]
    return out


def cloud_from_raw(raw: bytes, n_labels: int | None = None) -> tuple[int, np.ndarray]:
    """(stamp ns, marker positions (M, 3) m) of a serialized PointCloud2 (as :func:`markers_from_cloud`)."""
    fast = _known_points("markers", raw, CLOUD_POINT_DTYPE)
    if fast is not None:
        out = _positions(fast[1], n_labels)
        if out is not None:
            return fast[0], out
    cloud = _RawCloud(raw)
    if _own_layout(cloud, CLOUD_FIELDS, CLOUD_POINT_DTYPE.itemsize):
        _remember("markers", raw, cloud)
        out = _positions(cloud.data[:16 * int(cloud.width)].view(CLOUD_POINT_DTYPE), n_labels)
        if out is not None:
            return cloud.header, out
    return cloud.header, markers_from_cloud(cloud, n_labels)


def rows_from_raw(layout: RowCloud, raw: bytes, n_rows: int | None = None) -> tuple[int, np.ndarray]:
    """(stamp ns, rows) of a serialized cloud of ``layout`` (as :func:`rows_from_cloud`; a cloud of
    the layout's own encoding is read without parsing its fields again)."""
    fast = _known_points(layout.what, raw, layout.dtype)
    if fast is not None and (n_rows is None or n_rows == len(fast[1])):
        pts = fast[1]
        if np.array_equal(pts[layout.index], np.arange(layout.first_index, layout.first_index + len(pts))):
            return fast[0], (pts.view(np.uint8).reshape(len(pts), layout.point_step)[:, :8 * layout.n_values]
                             .copy().view("<f8").astype(float))
    cloud = _RawCloud(raw)
    if _own_layout(cloud, layout.fields, layout.point_step):
        _remember(layout.what, raw, cloud)
    return cloud.header, rows_from_cloud(layout, cloud, n_rows)


def plates_from_raw(raw: bytes, n_plates: int | None = None) -> tuple[int, np.ndarray]:
    """(stamp ns, (P, 9) force N, COP m, free moment N·m per plate) of a serialized force-plate cloud."""
    return rows_from_raw(PLATE_CLOUD, raw, n_plates)


def reactions_from_raw(raw: bytes) -> tuple[int, np.ndarray]:
    """(stamp ns, (5, 9) centre m, force N, moment N·m per joint of ``wire.REACTION_JOINTS``) of a
    serialized reactions cloud."""
    return rows_from_raw(REACTIONS_CLOUD, raw, len(wire.REACTION_JOINTS))
