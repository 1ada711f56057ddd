"""CDR serialization of N messages of one type at once, with numpy (the recording's batched writers).

Each function returns ``(N, S)`` uint8: row i is message i, serialized exactly as rosbags'
``typestore.serialize_cdr`` (and ROS 2's Fast-CDR) serializes it: the encapsulation header
``00 01 00 00`` (CDR, little endian), then the fields in order, each primitive aligned to its
size counted from the end of the header; a string is a uint32 length (bytes + 1) then its UTF-8
bytes and a NUL; a sequence a uint32 count then its elements (aligned to the element only when
there is one); padding bytes are zero. All messages of a call have the same layout (one
``frame_id``, fixed names and counts), so the layout is computed once (:class:`CdrLayout`),
a template row holds the constant bytes and the varying fields are numpy columns.

Times: ``stamps_ns`` (N,) integer ns → ``header.stamp`` (sec = stamp // 10⁹, nanosec = the rest).
Units and frames are those of the message types (m, N, N·m, rad, ...); the caller says which.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Final, TypeAlias

import numpy as np

from legfoot_ros.wire import CLOUD_FIELDS, CLOUD_POINT_DTYPE, PLATE_CLOUD, REACTIONS_CLOUD, RowCloud

__all__ = ["CDR_HEADER", "CdrLayout", "wrench_stamped", "point_stamped", "joint_state", "point_cloud",
           "row_cloud", "plate_cloud", "reaction_cloud", "pose_array", "Status", "diagnostic_array", "string_message"]

CDR_HEADER: Final = b"\x00\x01\x00\x00"
"""The encapsulation header: CDR, little endian, no options."""


class CdrLayout:
    """The byte layout of one CDR message whose sizes are all known: build it field by field
    (:meth:`header`, :meth:`const`, :meth:`string`, :meth:`field`, ...), then :meth:`rows`
    gives N rows with the constant bytes set and a structured view to fill the named fields."""

    def __init__(self) -> None:
        self.pos = 0                                    # bytes after the encapsulation header
        self._names: list[str] = []
        self._formats: list[object] = []
        self._offsets: list[int] = []
        self._consts: list[tuple[int, bytes]] = []

    def _align(self, n: int) -> None:
        self.pos += -self.pos % n

    def const(self, fmt: str, value: int | float | bool) -> None:
        """A primitive of struct format ``fmt`` (one of B ? I i d ...) with the same value in every row."""
        data = struct.pack("<" + fmt, value)
        self._align(len(data))
        self._consts.append((self.pos, data))
        self.pos += len(data)

    def string(self, text: str) -> None:
        """A string constant in every row."""
        data = text.encode("utf-8") + b"\x00"
        self.const("I", len(data))
        self._consts.append((self.pos, data))
        self.pos += len(data)

    def field(self, name: str, dtype: str | np.dtype, shape: tuple[int, ...] = (), align: int | None = None) -> None:
        """A varying field ``name`` of ``dtype`` (little endian) and ``shape`` per row, aligned to
        ``align`` (default: the dtype's item size)."""
        dt = np.dtype(dtype)
        self._align(dt.itemsize if align is None else align)
        self._names.append(name)
        self._formats.append((dt, shape) if shape else dt)
        self._offsets.append(4 + self.pos)
        self.pos += dt.itemsize * int(np.prod(shape, dtype=np.int64))

    def header(self, frame_id: str) -> None:
        """``std_msgs/msg/Header``: fields ``sec`` (int32) and ``nanosec`` (uint32), the constant frame_id."""
        self.field("sec", "<i4")
        self.field("nanosec", "<u4")
        self.string(frame_id)

    def float64_sequence(self, name: str, count: int) -> None:
        """A ``float64[]`` of ``count`` elements per row (field ``name``, shape (count,)); none when 0."""
        self.const("I", count)
        if count:
            self.field(name, "<f8", (count,))

    @property
    def size(self) -> int:
        """Bytes per message, encapsulation header included."""
        return 4 + self.pos

    def rows(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(raw, view)``: raw ``(n, size)`` uint8 with the header and constants set (padding
        zero), and the structured ``(n,)`` view of the same memory whose fields are to be filled."""
        template = bytearray(self.size)
        template[:4] = CDR_HEADER
        for pos, data in self._consts:
            template[4 + pos:4 + pos + len(data)] = data
        raw = np.empty((n, self.size), dtype=np.uint8)
        raw[:] = np.frombuffer(bytes(template), dtype=np.uint8)
        dtype = np.dtype({"names": self._names, "formats": self._formats, "offsets": self._offsets,
                          "itemsize": self.size})
        return raw, raw.reshape(-1).view(dtype)


def _stamp_fields(view: np.ndarray, stamps_ns: np.ndarray) -> None:
    sec, nsec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
    view["sec"] = sec
    view["nanosec"] = nsec


def wrench_stamped(stamps_ns: np.ndarray, frame_id: str, forces: np.ndarray, torques: np.ndarray) -> np.ndarray:
    """``geometry_msgs/msg/WrenchStamped`` rows: forces and torques (N, 3) float64."""
    lay = CdrLayout()
    lay.header(frame_id)
    lay.field("wrench", "<f8", (6,))
    raw, view = lay.rows(len(stamps_ns))
    _stamp_fields(view, stamps_ns)
    w = view["wrench"]
    w[:, :3] = forces
    w[:, 3:] = torques
    return raw


def point_stamped(stamps_ns: np.ndarray, frame_id: str, points: np.ndarray) -> np.ndarray:
    """``geometry_msgs/msg/PointStamped`` rows: points (N, 3) float64."""
    lay = CdrLayout()
    lay.header(frame_id)
    lay.field("point", "<f8", (3,))
    raw, view = lay.rows(len(stamps_ns))
    _stamp_fields(view, stamps_ns)
    view["point"] = points
    return raw


def joint_state(stamps_ns: np.ndarray, frame_id: str, names: Sequence[str], position: np.ndarray,
                velocity: np.ndarray | None, effort: np.ndarray | None) -> np.ndarray:
    """``sensor_msgs/msg/JointState`` rows: the same ``names`` in every message; position,
    velocity, effort (N, len(names)) float64, velocity/effort None for empty arrays."""
    n = len(names)
    lay = CdrLayout()
    lay.header(frame_id)
    lay.const("I", len(names))
    for name in names:
        lay.string(name)
    lay.float64_sequence("position", n)
    lay.float64_sequence("velocity", 0 if velocity is None else n)
    lay.float64_sequence("effort", 0 if effort is None else n)
    raw, view = lay.rows(len(stamps_ns))
    _stamp_fields(view, stamps_ns)
    if n:
        for key, value in (("position", position), ("velocity", velocity), ("effort", effort)):
            if value is not None:
                view[key] = value
    return raw


def _cloud_layout(frame_id: str, fields: Sequence[tuple[str, int, int, int]], point: np.dtype,
                  width: int) -> CdrLayout:
    """The layout of an unordered ``sensor_msgs/msg/PointCloud2`` (height 1, ``width`` points of
    dtype ``point``, little endian, is_dense False) whose points are the field ``points``."""
    step = point.itemsize
    lay = CdrLayout()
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


def point_cloud(stamps_ns: np.ndarray, frame_id: str, positions: np.ndarray) -> np.ndarray:
    """``sensor_msgs/msg/PointCloud2`` rows of the marker clouds (the layout of
    ``wire.CLOUD_FIELDS``: height 1, width M, x y z float32 + label_index uint32 = i, 16-byte
    points, little endian, is_dense False): positions (N, M, 3) float64, cast to float32."""
    m = positions.shape[1]
    raw, view = _cloud_layout(frame_id, CLOUD_FIELDS, CLOUD_POINT_DTYPE, m).rows(len(stamps_ns))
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
    raw, view = _cloud_layout(frame_id, layout.fields, layout.dtype, w).rows(len(stamps_ns))
    _stamp_fields(view, stamps_ns)
    pts = view["points"]
    for c, name in enumerate(layout.values):
        pts[name] = rows[:, :, c]
    pts[layout.index] = np.arange(layout.first_index, layout.first_index + w, dtype=np.uint32)
    return raw


def plate_cloud(stamps_ns: np.ndarray, frame_id: str, plates: np.ndarray) -> np.ndarray:
    """``sensor_msgs/msg/PointCloud2`` rows of the force-plate clouds (``wire.PLATE_CLOUD``, the
    layout of ``wire.PLATE_CLOUD_FIELDS``: height 1, width P, 80-byte points of float64
    force_x/_y/_z (N), x, y, z (COP, m), free_moment_x/_y/_z (N·m) and uint32 plate = i + 1, the 4
    bytes after it zero, little endian, is_dense False): plates (N, P, 9) float64, NaN kept."""
    return row_cloud(PLATE_CLOUD, stamps_ns, frame_id, plates)


def reaction_cloud(stamps_ns: np.ndarray, frame_id: str, reactions: np.ndarray) -> np.ndarray:
    """``sensor_msgs/msg/PointCloud2`` rows of the reactions clouds (``wire.REACTIONS_CLOUD``, the
    layout of ``wire.REACTION_CLOUD_FIELDS``: height 1, width 5, 80-byte points of float64 x, y, z
    (joint centre, m), force_x/_y/_z (N), moment_x/_y/_z (N·m) and uint32 joint = i, little
    endian, is_dense False): reactions (N, 5, 9) float64 (``wire.reaction_rows``), NaN kept."""
    return row_cloud(REACTIONS_CLOUD, stamps_ns, frame_id, reactions)


def pose_array(stamps_ns: np.ndarray, frame_id: str, positions: np.ndarray, quaternions: np.ndarray) -> np.ndarray:
    """``geometry_msgs/msg/PoseArray`` rows: positions (N, B, 3) and quaternions (N, B, 4)
    x, y, z, w float64."""
    b = positions.shape[1]
    lay = CdrLayout()
    lay.header(frame_id)
    lay.const("I", b)
    if b:
        lay.field("poses", "<f8", (b, 7))
    raw, view = lay.rows(len(stamps_ns))
    _stamp_fields(view, stamps_ns)
    if b:
        poses = view["poses"]
        poses[:, :, :3] = positions
        poses[:, :, 3:] = quaternions
    return raw


Status: TypeAlias = tuple[int, str, str, str, Sequence[tuple[str, str]]]
"""One ``diagnostic_msgs/msg/DiagnosticStatus``: level (0-3), name, message, hardware_id and the
(key, value) pairs."""

_U32: Final = struct.Struct("<I")


def _put_u32(buf: bytearray, value: int) -> None:
    buf.extend(bytes(-(len(buf) - 4) % 4))
    buf.extend(_U32.pack(value))


def _put_string(buf: bytearray, text: str) -> None:
    data = text.encode("utf-8")
    _put_u32(buf, len(data) + 1)
    buf.extend(data)
    buf.append(0)


def diagnostic_array(stamp_ns: int, frame_id: str, statuses: Sequence[Status]) -> bytes:
    """One ``diagnostic_msgs/msg/DiagnosticArray`` (its strings vary from message to message, so
    it is built piece by piece, not as numpy rows)."""
    buf = bytearray(CDR_HEADER)
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    buf.extend(struct.pack("<iI", sec, nsec))
    _put_string(buf, frame_id)
    _put_u32(buf, len(statuses))
    for level, name, message, hardware_id, values in statuses:
        buf.append(level)
        _put_string(buf, name)
        _put_string(buf, message)
        _put_string(buf, hardware_id)
        _put_u32(buf, len(values))
        for key, value in values:
            _put_string(buf, key)
            _put_string(buf, value)
    return bytes(buf)


def string_message(text: str) -> bytes:
    """One ``std_msgs/msg/String``."""
    buf = bytearray(CDR_HEADER)
    _put_string(buf, text)
    return bytes(buf)
