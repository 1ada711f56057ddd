"""Live frames from Qualisys Track Manager (QTM) over its RT protocol, on the ``qtm-rt`` SDK.

No ROS here: :class:`QtmLiveClient` is an asyncio client, :class:`QtmLiveThread` runs one in
a background thread and hands frames over through a bounded queue (for an rclpy node or any
synchronous code).

What a frame holds (:class:`LiveFrame`), converted as :func:`~legfoot_ros.files.trials.read_trial`
converts a QTM file:

* ``frame_number`` (QTM's), ``timestamp_s`` (QTM's timestamp, µs → s, measurement clock),
  ``received_s`` (``time.perf_counter()`` when the packet was handled, this computer);
* ``labels`` and ``positions_m`` (markers, 3) in m in the right-handed Z-up lab frame (QTM's
  frame rotated if its ``AxisUpwards`` is not +Z, as the readers rotate a Y-up file), NaN for
  an occluded marker;
* ``plates``: per force plate (:class:`PlateSamples`) every force sample QTM sent with this
  camera frame: ``force_n`` (samples, 3) the ground's force on the foot, N; ``moment_nm`` the
  moment of that force about the plate centre, N·m; ``cop_m`` the application point (centre of
  pressure), m, NaN while the vertical force is below ``cop_threshold_n`` (10 N, as the
  readers); ``free_moment_nm`` the free moment about the plate normal through the COP, N·m
  (zero when unloaded); all in the lab frame; ``sample_numbers`` QTM's force sample numbers
  and ``time_s`` = frame timestamp + i / plate rate.

QTM sends the force **on the plate** (``force_sign='on_plate'``, the default: negated here to
the ground's force on the foot; ``'on_foot'`` keeps the sign), in the plate's own axes
(``force_coordinates='plate'``, QTM's default: rotated with the axes of the plate's corners,
origin at their centre) or in lab axes (``'lab'``), application point in the parameters'
``Unit_Length`` (mm).

Streaming health is reported as :class:`QtmStatus` objects (``on_status``): :class:`Connected`,
:class:`ConnectFailed` (with the next attempt's delay: exponential backoff from
``backoff_initial_s``, doubling, at most ``backoff_max_s``; ``max_attempts`` failed attempts in
a row end :meth:`QtmLiveClient.run` with :class:`QtmConnectionError`), :class:`ConnectionLost`,
:class:`FramesSkipped` (missing frame numbers: during a connection loss, or frames QTM did not
send), :class:`MeasurementStarted`, :class:`MeasurementRestarted` (frame numbers went back, or a
start event of QTM after frames), :class:`MeasurementStopped`, :class:`LabelsChanged`,
:class:`Stalled` (connected but no data yet), :class:`QtmEventReceived` (any QTM event),
:class:`ProtocolError` (bytes the client cannot use: a bad header, one announcing more than
:data:`MAX_PACKET_BYTES` included, is refused before its payload is read and drops the connection,
which is then retried; an undecodable Data packet is dropped), :class:`FrameDropped` (a duplicate
frame, a stray number stepping back, or a frame not delivered for one of
:data:`NOT_DELIVERED_CAUSES`: a non-finite value, a 3D component of the wrong marker count, an
undecodable packet, a stuck frame counter) and :class:`TimestampSteppedBack` (QTM's timestamp did
not advance while the frame number did; the frame is delivered). Each is counted in
:class:`LiveStats` (frames not delivered by cause in ``not_delivered``). A stream that sent frames
and then none for ``stall_timeout_s`` without a stop event from QTM is a lost connection
(``silent_streams``): dropped and reopened.
No traceback of the SDK or of asyncio reaches stderr: the stream is checked before the SDK parses
it and the loop's exception handler turns anything else into one status line.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import math
import struct
import threading
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from legfoot_ros.core.errors import LegfootError
from legfoot_ros.core.forceplates import plate_records_to_lab

from legfoot_ros.files.readers import AXIS_NAMES, COP_MIN_VERTICAL_FORCE_N, lab_to_file_rotation, length_unit_scale, plate_frame

logging.getLogger("qtm_rt").addHandler(logging.NullHandler())
# the SDK logs each refused connection as an error; here they are ConnectFailed statuses, so keep
# them off stderr unless the application configures logging itself

DEFAULT_PORT = 22223
PROTOCOL_VERSION = "1.25"
COMPONENTS = ("3d", "force")
MAX_PACKET_BYTES = 1 << 20
"""A packet header announcing more than this (1 MiB; or fewer than its own 8 bytes) is refused
before its payload is read: a protocol error, counted (``LiveStats.packets_refused``), the connection
reset and retried, so a junk header costs at most this much buffer. What QTM sends stays far below
it: a Data packet of 3D and Force is 12 B per marker plus 36 B per force sample (200 markers and 12
plates at 2 kHz with a 100 Hz camera: 11 KiB); the parameters XML of General, 3D and Force is tens of
KiB for a large lab."""
PACKET_TYPES = range(0, 9)
"""The RT protocol's packet types (Error 0 .. QTMFile 8); any other is a protocol error."""


# ============================================================================ errors
class QtmLiveError(LegfootError):
    """Base of the live QTM client's errors."""


class QtmConnectionError(QtmLiveError):
    """QTM cannot be reached, or the connection gave out for good (after ``max_attempts``)."""


class QtmProtocolError(QtmLiveError):
    """QTM answered something the client cannot use (a packet, a reply)."""


class QtmParametersError(QtmProtocolError):
    """The parameters XML lacks something or has it in a form the client cannot use."""


# ============================================================================ data
@dataclass(frozen=True)
class PlateSetup:
    """One force plate as QTM describes it, in the Z-up lab frame: ``corners_m`` (4, 3) in
    QTM's corner order, ``rotation`` (3, 3) columns = plate x, y, z axes in QTM's frame,
    ``centre_m`` the centre of the corners in QTM's frame, ``rate_hz`` the force rate."""

    index: int
    name: str
    rate_hz: float
    corners_m: np.ndarray
    rotation: np.ndarray
    centre_m: np.ndarray
    length_m: float
    width_m: float
    corners_qtm_m: np.ndarray


@dataclass(frozen=True)
class QtmParameters:
    """What QTM's parameters say: camera rate (Hz), labels, plates, up axis and units."""

    camera_rate_hz: float
    labels: tuple[str, ...]
    plates: tuple[PlateSetup, ...]
    axis_upwards: str = "+Z"
    lab_to_qtm: np.ndarray = field(default_factory=lambda: np.eye(3))
    """R with p_qtm = R p_lab (identity when QTM's z is up)."""
    length_unit_m: float = 1e-3
    force_unit: str = "N"

    @property
    def force_rates_hz(self) -> tuple[float, ...]:
        return tuple(p.rate_hz for p in self.plates)


@dataclass
class PlateSamples:
    """The force samples of one plate in one camera frame (lab frame, SI, ground on foot)."""

    index: int
    name: str
    sample_numbers: np.ndarray
    time_s: np.ndarray
    force_n: np.ndarray
    moment_nm: np.ndarray
    cop_m: np.ndarray
    free_moment_nm: np.ndarray


@dataclass
class LiveFrame:
    """One camera frame from QTM (see the module docstring for units and frames)."""

    frame_number: int
    timestamp_s: float
    received_s: float
    labels: tuple[str, ...]
    positions_m: np.ndarray
    plates: tuple[PlateSamples, ...]
    skipped_before: int = 0
    """Frames missing just before this one (0 when it follows the previous one)."""
    session: int = 0
    """Connection count (1 for the first connection); a reconnection increments it."""
    measurement: int = 0
    """Measurement count (starts at 1; a restart increments it)."""


@dataclass
class LiveStats:
    """Counters of a client (and of the thread wrapper's queue)."""

    frames_delivered: int = 0
    frames_skipped: int = 0
    frames_discarded: int = 0
    """Frames received but not delivered (while the parameters were being read again)."""
    connections: int = 0
    connection_losses: int = 0
    connect_failures: int = 0
    restarts: int = 0
    label_changes: int = 0
    queue_dropped: int = 0
    last_frame_number: int | None = None
    protocol_errors: int = 0
    """Connections dropped for a packet header that cannot be right (size, type) or undecodable."""
    packets_malformed: int = 0
    """Data packets whose components could not be decoded (dropped, the connection kept)."""
    duplicates: int = 0
    """Frames dropped: the same frame number as the previous frame."""
    stepped_back: int = 0
    """Frames dropped: a single frame number below the previous one, the numbering going on after it."""
    timestamps_back: int = 0
    """Frames delivered whose QTM timestamp did not advance while their frame number did."""
    internal_errors: int = 0
    """Exceptions caught in the client's event loop (logged as one line each)."""
    packets_refused: int = 0
    """Packet headers announcing more than :data:`MAX_PACKET_BYTES` (refused unread, connection reset;
    also in ``protocol_errors``)."""
    silent_streams: int = 0
    """Connections dropped (and reopened) because frames had come and then none for
    ``stall_timeout_s`` with no stop event from QTM (also in ``connection_losses``)."""
    not_delivered: dict[str, int] = field(default_factory=dict)
    """Frames QTM sent that were not delivered, by cause (:data:`NOT_DELIVERED_CAUSES`)."""


NOT_DELIVERED_CAUSES: dict[str, str] = {
    "non_finite": "an infinite coordinate or force value (checked on QTM's values, before any unit or axis change; "
                  "NaN is an occluded marker)",
    "marker_count": "a 3D component whose marker count differs from the parameters' labels, read again",
    "undecodable": "a Data packet whose components could not be decoded",
    "frame_number_stuck": "the previous frame's number again with a later timestamp (QTM's frame counter stuck)",
    "parameters_pending": "more than 4096 frames came while the parameters were being read again",
}
"""The causes of ``LiveStats.not_delivered``: frames received from QTM and not delivered. Not
among them: a duplicate (the previous frame's number and timestamp again: a packet sent twice, its
frame was delivered; ``duplicates``) and a stray frame number (``stepped_back``; the frame number
it took is counted as skipped)."""


# ============================================================================ statuses
@dataclass
class QtmStatus:
    """Base of the status reports; ``message`` says what happened in words."""

    message: str
    time_s: float = field(default_factory=time.perf_counter, kw_only=True)

    def __str__(self) -> str:
        return self.message


@dataclass
class Connected(QtmStatus):
    host: str = ""
    port: int = 0
    session: int = 0
    parameters: QtmParameters | None = None


@dataclass
class ConnectFailed(QtmStatus):
    attempt: int = 0
    retry_in_s: float | None = None
    reason: str = ""


@dataclass
class ConnectionLost(QtmStatus):
    last_frame_number: int | None = None
    reason: str = ""


@dataclass
class FramesSkipped(QtmStatus):
    expected_frame: int = 0
    got_frame: int = 0
    count: int = 0
    during_reconnect: bool = False


@dataclass
class MeasurementStarted(QtmStatus):
    first_frame: int = 0


@dataclass
class MeasurementRestarted(QtmStatus):
    previous_frame: int = 0
    first_frame: int = 0
    cause: str = ""


@dataclass
class MeasurementStopped(QtmStatus):
    last_frame_number: int | None = None


@dataclass
class LabelsChanged(QtmStatus):
    old: tuple[str, ...] = ()
    new: tuple[str, ...] = ()
    added: tuple[str, ...] = ()
    removed: tuple[str, ...] = ()


@dataclass
class Stalled(QtmStatus):
    seconds: float = 0.0


@dataclass
class QtmEventReceived(QtmStatus):
    event: str = ""


@dataclass
class ProtocolError(QtmStatus):
    """QTM sent bytes the client cannot use; ``dropped`` True: the connection is dropped and
    retried (the stream cannot be re-synchronised), False: only that packet is dropped."""

    reason: str = ""
    dropped: bool = True


@dataclass
class FrameDropped(QtmStatus):
    """A frame not delivered: ``cause`` 'duplicate' (the previous frame number and timestamp
    again), 'stepped_back' (one frame number below the previous one, the numbering going on after
    it) or one of :data:`NOT_DELIVERED_CAUSES`."""

    frame_number: int = 0
    previous_frame: int = 0
    cause: str = ""


@dataclass
class TimestampSteppedBack(QtmStatus):
    """QTM's timestamp did not advance while the frame number did (the frame is delivered)."""

    frame_number: int = 0
    timestamp_s: float = 0.0
    previous_timestamp_s: float = 0.0


# ============================================================================ parameters
def _text(node: ET.Element | None, tag: str, what: str) -> str:
    child = node.find(tag) if node is not None else None
    if child is None or child.text is None:
        raise QtmParametersError(f"parameters: {what}: expected a <{tag}> element, got none")
    return child.text.strip()


def _number(node: ET.Element | None, tag: str, what: str) -> float:
    text = _text(node, tag, what)
    try:
        return float(text)
    except ValueError:
        raise QtmParametersError(f"parameters: {what} <{tag}>: expected a number, got {text!r}") from None


def parse_parameters(xml: str | bytes) -> QtmParameters:
    """QtmParameters from QTM's ``GetParameters General 3D Force`` XML."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        head = xml[:60] if isinstance(xml, str) else xml[:60].decode("utf-8", "replace")
        raise QtmParametersError(f"parameters: expected XML, got {head!r}... ({exc})") from None
    general = root.find("General")
    rate = _number(general, "Frequency", "General")
    if not (math.isfinite(rate) and rate > 0):
        raise QtmParametersError(f"parameters: General <Frequency>: expected a positive rate, got {rate:g}")
    the3d = root.find("The_3D")
    labels: tuple[str, ...] = ()
    up = "+Z"
    if the3d is not None:
        labels = tuple((lab.findtext("Name") or "").strip() for lab in the3d.findall("Label"))
        up = (the3d.findtext("AxisUpwards") or "+Z").strip().upper() or "+Z"
    if len(up) != 2 or up[0] not in "+-" or up[1] not in "XYZ":
        raise QtmParametersError(f"parameters: The_3D <AxisUpwards>: expected +X, -X, +Y, -Y, +Z or -Z, got {up!r}")
    rot = lab_to_file_rotation(AXIS_NAMES.index(up[1].lower()), 1 if up[0] == "+" else -1)
    force = root.find("Force")
    scale, unit, plates = 1e-3, "N", []
    if force is not None:
        unit_len = (force.findtext("Unit_Length") or "mm").strip()
        s = length_unit_scale(unit_len)
        if s is None:
            raise QtmParametersError(f"parameters: Force <Unit_Length>: expected mm, cm or m, got {unit_len!r}")
        scale = s
        unit = (force.findtext("Unit_Force") or "N").strip()
        if unit != "N":
            raise QtmParametersError(f"parameters: Force <Unit_Force>: expected N, got {unit!r}")
        for k, pl in enumerate(force.findall("Plate")):
            what = f"Force plate {k + 1}"
            index = int(_number(pl, "Force_Plate_Index", what))
            prate = _number(pl, "Frequency", what)
            loc = pl.find("Location")
            corners = np.array([[_number(loc.find(f"Corner{i}") if loc is not None else None, a,
                                         f"{what} <Location><Corner{i}>") for a in "XYZ"] for i in range(1, 5)])
            corners *= scale
            r_p, centre = plate_frame(corners)
            if not np.all(np.isfinite(r_p)):
                raise QtmParametersError(f"parameters: {what} <Location>: expected four corners of a "
                                         f"rectangle, got {corners.tolist()}")
            name = (pl.findtext("Name") or f"plate {index}").strip()
            plates.append(PlateSetup(index, name, prate, corners @ rot, r_p, centre,
                                     float(np.linalg.norm(corners[0] - corners[1])),
                                     float(np.linalg.norm(corners[0] - corners[3])), corners))
    return QtmParameters(rate, labels, tuple(plates), up, rot, scale, unit)


# ============================================================================ packet decoding
_RT_HEADER = struct.Struct("<II")  # packet size (including these 8 bytes), type
_3D_HEADER_SIZE = 8  # marker count uint32, drop rate int16, out-of-sync rate int16
_PLATE_HEADER_SIZE = 12  # id, force count, force number (int32)


def _component_3d(packet) -> tuple[int, np.ndarray] | None:
    """(marker count, (count, 3) float32 mm) of a packet's 3D component, or None."""
    from qtm_rt.packet import QRTComponentType
    pos = packet.components.get(QRTComponentType.Component3d)
    if pos is None:
        return None
    count = int.from_bytes(packet.data[pos:pos + 4], "little")
    xyz = np.frombuffer(packet.data, dtype="<f4", count=3 * count, offset=pos + _3D_HEADER_SIZE)
    return count, xyz.reshape(count, 3)


def _component_force(packet) -> list[tuple[int, int, np.ndarray]] | None:
    """[(plate id, first sample number, (count, 9) float32)] of the Force component, or None."""
    from qtm_rt.packet import QRTComponentType
    pos = packet.components.get(QRTComponentType.ComponentForce)
    if pos is None:
        return None
    data = packet.data
    (n_plates,) = np.frombuffer(data, dtype="<i4", count=1, offset=pos)
    pos += 4
    out = []
    for _ in range(int(n_plates)):
        pid, count, number = (int(x) for x in np.frombuffer(data, dtype="<i4", count=3, offset=pos))
        pos += _PLATE_HEADER_SIZE
        rec = np.frombuffer(data, dtype="<f4", count=9 * count, offset=pos).reshape(count, 9)
        pos += 36 * count
        out.append((pid, number, rec))
    return out



def convert_plate(setup: PlateSetup, params: QtmParameters, records: np.ndarray, first_number: int,
                  timestamp_s: float, *, force_coordinates: str = "plate", force_sign: str = "on_plate",
                  cop_threshold_n: float = COP_MIN_VERTICAL_FORCE_N) -> PlateSamples:
    """QTM force records (samples, 9: F N, M N·m, application point in Unit_Length) -> SI lab
    ground-on-foot samples, as ``qtm_tsv`` converts a force file (compiled:
    ``core.forceplates.plate_records_to_lab``, one call per plate and frame)."""
    n = len(records)
    numbers = first_number + np.arange(n)
    times = timestamp_s + np.arange(n) / setup.rate_hz
    out = np.empty((4, n, 3))
    if n:
        rec = np.asarray(records)  # the packet's float32 as they are (no copy), anything else as float64
        rec = np.ascontiguousarray(rec, dtype=np.float32 if rec.dtype == np.float32 else float)
        plate_records_to_lab(rec, params.length_unit_m, setup.rotation,
                             setup.centre_m, force_coordinates == "plate", -1.0 if force_sign == "on_plate" else 1.0,
                             params.lab_to_qtm, cop_threshold_n, out[0], out[1], out[2], out[3])
    return PlateSamples(setup.index, setup.name, numbers, times, out[0], out[1], out[2], out[3])


def _infinite_values(xyz: np.ndarray | None, forces: list[tuple[int, int, np.ndarray]],
                     labels: tuple[str, ...]) -> str:
    """'' when QTM's raw values (3D mm, force records) hold no ±inf, else what and where (NaN is
    QTM's occluded marker, and a plate's missing point: not a fault here)."""
    if xyz is not None:
        rows = np.flatnonzero(np.isinf(xyz).any(axis=1))
        if len(rows):
            names = [labels[i] if i < len(labels) else f"marker {i + 1}" for i in rows[:3]]
            return f"{len(rows)} markers with an infinite coordinate ({', '.join(names)}{' ...' if len(rows) > 3 else ''})"
    for pid, _, rec in forces:
        if np.isinf(rec).any():
            return f"an infinite force record value on plate {pid}"
    return ""


# ============================================================================ a bounded receiver
_GUARDED_PROTOCOL = None


def _guarded_protocol_class():
    """``qtm_rt.protocol.QTMProtocol`` with its byte stream checked before the SDK sees it
    (built on first use: the SDK is imported only when connecting).

    The SDK's receiver loops forever on a header announcing 0 bytes (it never advances) and
    lets any exception out of ``data_received`` (asyncio then prints a traceback and closes the
    transport). Here every header is checked as soon as its 8 bytes are in (size 8 to
    :data:`MAX_PACKET_BYTES`, a known type), before any of its payload is kept; a bad one, or an
    exception while the SDK handles a packet, calls ``on_protocol_error`` with a one-line reason
    (and whether the header announced too many bytes) and aborts the transport (a reset; the client
    then reconnects)."""
    global _GUARDED_PROTOCOL
    if _GUARDED_PROTOCOL is not None:
        return _GUARDED_PROTOCOL
    from qtm_rt.protocol import QRTCommandException, QTMProtocol

    class GuardedProtocol(QTMProtocol):
        def __init__(self, *, on_protocol_error: Callable[[str, bool], None], **kwargs) -> None:
            super().__init__(**kwargs)
            self.on_protocol_error = on_protocol_error
            self._buf = bytearray()
            self._failed = False

        def data_received(self, data: bytes) -> None:
            if self._failed:
                return
            buf = self._buf
            buf += data
            pos, n = 0, len(buf)
            while n - pos >= 8:
                size, ptype = _RT_HEADER.unpack_from(buf, pos)
                if not (8 <= size <= MAX_PACKET_BYTES) or ptype not in PACKET_TYPES:
                    self._fail(f"expected a packet header of 8 to {MAX_PACKET_BYTES} bytes and a type 0 to 8, got "
                               f"size {size}, type {ptype}", size > MAX_PACKET_BYTES)
                    return
                if n - pos < size:
                    break
                pos += size
            if pos == 0:
                return
            with memoryview(buf) as view:  # one copy of the whole packets, not two
                chunk = bytes(view[:pos])
            del buf[:pos]
            try:
                self._receiver.data_received(chunk)  # whole packets only: the SDK's buffer stays empty
            except Exception as exc:  # noqa: BLE001 - the SDK's (or a callback's) failure: one line, not a traceback
                self._fail(f"a packet could not be handled: {type(exc).__name__}: {exc}")

        def _fail(self, reason: str, oversize: bool = False) -> None:
            self._failed = True
            self._buf.clear()
            self.on_protocol_error(reason, oversize)
            for future in self.request_queue:  # commands waiting for a reply get the error at once
                if not future.done():
                    future.set_exception(QRTCommandException(f"protocol error: {reason}"))
            self.request_queue.clear()
            if self.transport is not None:
                self.transport.abort()

    _GUARDED_PROTOCOL = GuardedProtocol
    return GuardedProtocol


async def open_connection(host: str, port: int, version: str, timeout_s: float, *,
                          on_event: Callable | None = None, on_disconnect: Callable | None = None,
                          on_protocol_error: Callable[[str, bool], None] | None = None):
    """``qtm_rt.connect`` on :func:`_guarded_protocol_class`'s protocol: a ``QRTConnection``
    with protocol ``version`` set (commands time out after ``timeout_s``), or
    :class:`QtmConnectionError` when the version is refused or the stream is broken."""
    from qtm_rt.protocol import QRTCommandException
    from qtm_rt.qrt import QRTConnection

    loop = asyncio.get_running_loop()
    cls = _guarded_protocol_class()
    _, protocol = await loop.create_connection(
        lambda: cls(loop=loop, on_event=on_event, on_disconnect=on_disconnect,
                    on_protocol_error=on_protocol_error or (lambda reason, oversize: None)), host, port)
    try:
        await protocol.set_version(version)
    except QRTCommandException as exc:
        if protocol.transport is not None:
            protocol.transport.close()
        raise QtmConnectionError(f"QTM at {host}:{port}: expected an RT server accepting protocol {version}, "
                                 f"got {exc}") from None
    return QRTConnection(protocol, timeout=timeout_s)


# ============================================================================ the client
_START_EVENTS = ("EventRTfromFileStarted", "EventCaptureStarted", "EventConnected")
_STOP_EVENTS = ("EventRTfromFileStopped", "EventCaptureStopped", "EventConnectionClosed")
_PARAMETER_EVENTS = _START_EVENTS + ("EventCameraSettingsChanged", "EventCalibrationStopped")

FrameCallback = Callable[[LiveFrame], None]
StatusCallback = Callable[[QtmStatus], None]


class QtmLiveClient:
    """Stream 3D and force frames from QTM, reconnecting when the connection is lost.

    ``await client.run(on_frame, on_status)`` runs until :meth:`stop` (then returns) or until
    ``max_attempts`` connection attempts in a row failed (then raises
    :class:`QtmConnectionError`). Both callbacks are called in the event loop's thread and
    must return quickly. ``frames``: QTM's 'allframes', 'frequency:n' or 'frequencydivisor:n'.
    ``stall_timeout_s`` (2 s): frames came on this connection and then none for that long, without
    a stop event from QTM -> the stream is silent: the connection is lost (dropped, reopened,
    counted in ``stats.silent_streams`` and ``connection_losses``); no frame yet on this connection
    -> it is probed (GetState, answered by an event): no answer within ``command_timeout_s`` -> lost,
    an answer -> :class:`Stalled` (no measurement streaming yet; the connection is kept).
    Frames received and not delivered are counted by cause in ``stats.not_delivered``
    (:data:`NOT_DELIVERED_CAUSES`).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, *, version: str = PROTOCOL_VERSION,
                 frames: str = "allframes", force_coordinates: str = "plate", force_sign: str = "on_plate",
                 cop_threshold_n: float = COP_MIN_VERTICAL_FORCE_N, command_timeout_s: float = 3.0,
                 backoff_initial_s: float = 0.1, backoff_max_s: float = 5.0, max_attempts: int | None = None,
                 stall_timeout_s: float = 2.0) -> None:
        if force_coordinates not in ("plate", "lab"):
            raise QtmLiveError(f"force_coordinates: expected 'plate' or 'lab', got {force_coordinates!r}")
        if force_sign not in ("on_plate", "on_foot"):
            raise QtmLiveError(f"force_sign: expected 'on_plate' or 'on_foot', got {force_sign!r}")
        if not (backoff_initial_s > 0 and backoff_max_s >= backoff_initial_s):
            raise QtmLiveError(f"backoff: expected 0 < backoff_initial_s <= backoff_max_s, got "
                               f"{backoff_initial_s!r}, {backoff_max_s!r}")
        if max_attempts is not None and max_attempts < 1:
            raise QtmLiveError(f"max_attempts: expected None or >= 1, got {max_attempts!r}")
        f = frames.lower()
        if not (f == "allframes" or f.startswith("frequency:") or f.startswith("frequencydivisor:")):
            raise QtmLiveError(f"frames: expected 'allframes', 'frequency:n' or 'frequencydivisor:n', got {frames!r}")
        self.host, self.port, self.version, self.frames = host, int(port), version, f
        self.force_coordinates, self.force_sign, self.cop_threshold_n = force_coordinates, force_sign, cop_threshold_n
        self.command_timeout_s = command_timeout_s
        self.backoff_initial_s, self.backoff_max_s, self.max_attempts = backoff_initial_s, backoff_max_s, max_attempts
        self.stall_timeout_s = stall_timeout_s
        self.parameters: QtmParameters | None = None
        self.stats = LiveStats()
        self._on_frame: FrameCallback | None = None
        self._on_status: StatusCallback | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._lost: asyncio.Event | None = None
        self._lost_reason = ""
        self._session = 0
        self._measurement = 0
        self._last_fn: int | None = None
        self._session_first = True
        self._restart_cause: str | None = None
        self._measuring = True
        self._stale = False
        self._pending: collections.deque = collections.deque(maxlen=4096)
        self._refetch: asyncio.Task | None = None
        self._last_packet = 0.0
        self._session_packets = 0
        self._conn = None
        self._plate_by_id: dict[int, PlateSetup] = {}
        self._mismatch_refetched = False
        self._mismatch_reported = False
        self._probing = False
        self._held: LiveFrame | None = None
        self._held_stuck = False
        """The held frame repeats a stuck frame number (dropped as stuck, not as a stray)."""
        self._last_ts: float | None = None
        self._protocol_error = ""

    # ------------------------------------------------------------------ public
    def backoff_delay(self, attempt: int) -> float:
        """Seconds before connection attempt ``attempt + 1`` after ``attempt`` failures."""
        return min(self.backoff_max_s, self.backoff_initial_s * 2.0 ** max(attempt - 1, 0))

    def stop(self) -> None:
        """Ask :meth:`run` to return (thread-safe)."""
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None:
            try:
                loop.call_soon_threadsafe(stop.set)
            except RuntimeError:  # the loop has ended: run() is over already
                pass

    async def run(self, on_frame: FrameCallback, on_status: StatusCallback | None = None) -> None:
        """Connect, stream and deliver frames until :meth:`stop` (see the class docstring)."""
        self._on_frame, self._on_status = on_frame, on_status
        self._loop = asyncio.get_running_loop()
        self._loop.set_exception_handler(self._loop_exception)
        self._stop = asyncio.Event()
        failures = 0
        try:
            while not self._stop.is_set():
                try:
                    conn = await self._connect()
                except QtmConnectionError as exc:
                    failures += 1
                    self.stats.connect_failures += 1
                    if self.max_attempts is not None and failures >= self.max_attempts:
                        self._status(ConnectFailed(f"{exc}; giving up after {failures} attempts in a row",
                                                   attempt=failures, retry_in_s=None, reason=str(exc)))
                        raise QtmConnectionError(f"QTM at {self.host}:{self.port}: expected a connection within "
                                                 f"{self.max_attempts} attempts, got {failures} failures "
                                                 f"(last: {exc})") from exc
                    delay = self.backoff_delay(failures)
                    self._status(ConnectFailed(f"{exc}; next attempt in {delay:.2f} s", attempt=failures,
                                               retry_in_s=delay, reason=str(exc)))
                    await self._sleep(delay)
                    continue
                failures = 0
                await self._stream(conn)
                if not self._stop.is_set():
                    await self._sleep(self.backoff_initial_s)
        finally:
            self._close_conn()
            self._loop.set_exception_handler(None)
            self._loop = None

    # ------------------------------------------------------------------ internals
    def _loop_exception(self, loop, context: dict) -> None:
        """What asyncio would print as a traceback (a failed callback or transport): one status
        line, counted in ``stats.internal_errors``."""
        exc = context.get("exception")
        self.stats.internal_errors += 1
        what = f"{type(exc).__name__}: {exc}" if exc is not None else str(context.get("message", "?"))
        self._status(QtmStatus(f"QTM client: {context.get('message', 'error')} ({what})"))

    def _on_protocol_error(self, reason: str, oversize: bool = False) -> None:
        self.stats.protocol_errors += 1
        self.stats.packets_refused += bool(oversize)
        self._protocol_error = f"protocol error: {reason}"
        self._status(ProtocolError(f"QTM at {self.host}:{self.port}: {reason}; dropping the connection",
                                   reason=reason, dropped=True))

    async def _open(self):
        """:func:`open_connection` with this client's callbacks (QtmConnectionError if refused)."""
        lost = self._lost

        def on_disconnect(exc) -> None:
            self._lost_reason = self._protocol_error or (f"{type(exc).__name__}: {exc}" if exc else "closed by QTM")
            lost.set()

        return await open_connection(self.host, self.port, self.version, self.command_timeout_s,
                                     on_event=self._on_event, on_disconnect=on_disconnect,
                                     on_protocol_error=self._on_protocol_error)

    def _status(self, status: QtmStatus) -> None:
        if self._on_status is not None:
            self._on_status(status)

    async def _sleep(self, seconds: float) -> None:
        assert self._stop is not None
        try:
            await asyncio.wait_for(self._stop.wait(), seconds)
        except asyncio.TimeoutError:
            pass

    def _close_conn(self) -> None:
        conn, self._conn = self._conn, None
        if conn is not None and conn.has_transport():
            try:
                conn.disconnect()
            except Exception:  # noqa: BLE001 - closing a dead transport
                pass
        if self._refetch is not None:
            self._refetch.cancel()
            self._refetch = None

    async def _connect(self):
        """Connect, set the version, read the parameters; QtmConnectionError if QTM cannot be
        reached or does not answer as QTM."""
        from qtm_rt.protocol import QRTCommandException

        where = f"QTM at {self.host}:{self.port}"
        self._lost = asyncio.Event()
        self._protocol_error = ""
        try:
            conn = await asyncio.wait_for(self._open(), self.command_timeout_s + 2.0)
        except (asyncio.TimeoutError, OSError) as exc:
            raise QtmConnectionError(f"{where}: expected an RT server, got {type(exc).__name__} {exc}") from None
        self._conn = conn
        try:
            xml = await conn.get_parameters(["general", "3d", "force"])
            params = parse_parameters(xml)
        except (asyncio.TimeoutError, QRTCommandException, QtmParametersError) as exc:
            self._close_conn()
            raise QtmConnectionError(f"{where}: expected the parameters General 3D Force, got "
                                     f"{type(exc).__name__} {exc}") from None
        self._session += 1
        self.stats.connections += 1
        self._set_parameters(params)
        self._session_first = True
        self._session_packets = 0
        self._measuring = True
        self._stale = False
        self._pending.clear()
        self._status(Connected(f"connected to {where} (protocol {self.version}): {len(params.labels)} labels at "
                               f"{params.camera_rate_hz:g} Hz, {len(params.plates)} force plates "
                               f"({', '.join(f'{r:g}' for r in params.force_rates_hz) or 'none'} Hz)",
                               host=self.host, port=self.port, session=self._session, parameters=params))
        return conn

    def _set_parameters(self, params: QtmParameters) -> None:
        old = self.parameters
        self.parameters = params
        self._plate_by_id = {p.index: p for p in params.plates}
        if old is not None and old.labels != params.labels:
            self.stats.label_changes += 1
            added = tuple(lab for lab in params.labels if lab not in old.labels)
            removed = tuple(lab for lab in old.labels if lab not in params.labels)
            what = (f"added {list(added)}" if added else "") + ("; " if added and removed else "") + \
                   (f"removed {list(removed)}" if removed else "")
            self._status(LabelsChanged(f"marker labels changed: expected the {len(old.labels)} previous labels, "
                                       f"got {len(params.labels)} labels ({what or 'same names, another order'})",
                                       old=old.labels, new=params.labels, added=added, removed=removed))

    async def _stream(self, conn) -> None:
        """Stream until the connection is lost or stop() is asked."""
        from qtm_rt.protocol import QRTCommandException
        assert self._stop is not None and self._lost is not None
        self._last_packet = time.perf_counter()
        # the SDK's stream_frames returns with the first Data packet: wait for it, a loss or stop()
        started = asyncio.ensure_future(conn.stream_frames(frames=self.frames, components=list(COMPONENTS),
                                                           on_packet=self._on_packet))
        waiters = [asyncio.ensure_future(self._stop.wait()), asyncio.ensure_future(self._lost.wait())]
        await asyncio.wait([started, *waiters], return_when=asyncio.FIRST_COMPLETED)
        for w in waiters:
            w.cancel()
        if not started.done():
            started.add_done_callback(lambda t: t.cancelled() or t.exception())  # retrieved: no warning
        else:
            exc = started.exception()
            if isinstance(exc, QRTCommandException) and not self._protocol_error:
                self._status(ConnectionLost(f"QTM refused StreamFrames {self.frames} 3D Force: {exc}",
                                            last_frame_number=self._last_fn, reason=str(exc)))
                self._close_conn()
                return
            # asyncio.TimeoutError: no data yet (no measurement running): keep listening
        stalled_reported = False
        while not self._stop.is_set() and not self._lost.is_set():
            waiters = [asyncio.ensure_future(self._stop.wait()), asyncio.ensure_future(self._lost.wait())]
            await asyncio.wait(waiters, timeout=min(0.5, self.stall_timeout_s / 2),
                               return_when=asyncio.FIRST_COMPLETED)
            for w in waiters:
                w.cancel()
            idle = time.perf_counter() - self._last_packet
            if self._measuring and idle > self.stall_timeout_s and self._session_packets and not self._lost.is_set():
                # frames came, then none, and QTM said nothing of a stop: a stream that stopped without closing
                self.stats.silent_streams += 1
                self._lost_reason = (f"the stream went silent: no data for {idle:.1f} s (more than "
                                     f"{self.stall_timeout_s:g} s) after frame {self._last_fn} while no stop event "
                                     f"came from QTM")
                self._lost.set()
                break
            if self._measuring and idle > self.stall_timeout_s and not self._lost.is_set():
                # GetState is answered with an Event, outside the SDK's command/reply queue (in which an
                # unanswered StreamFrames would take the reply of any other command)
                self._probing = True
                try:
                    await asyncio.wait_for(conn.get_state(), self.command_timeout_s)
                except (asyncio.TimeoutError, QRTCommandException, Exception) as exc:  # noqa: BLE001
                    self._lost_reason = (f"no data for {idle:.1f} s and no answer to GetState within "
                                         f"{self.command_timeout_s:g} s ({type(exc).__name__})")
                    self._lost.set()
                    break
                finally:
                    self._probing = False
                if not stalled_reported:
                    self._status(Stalled(f"connected, but no data for {idle:.1f} s (expected frames at "
                                         f"{self.parameters.camera_rate_hz if self.parameters else 0:g} Hz)",
                                         seconds=idle))
                    stalled_reported = True
            elif idle <= self.stall_timeout_s:
                stalled_reported = False
        if self._lost.is_set() and not self._stop.is_set():
            self.stats.connection_losses += 1
            self._status(ConnectionLost(f"connection to QTM at {self.host}:{self.port} lost after frame "
                                        f"{self._last_fn}: {self._lost_reason}; reconnecting",
                                        last_frame_number=self._last_fn, reason=self._lost_reason))
        self._flush_held()
        self._close_conn()

    def _on_event(self, event) -> None:
        name = getattr(event, "name", str(event))
        if self._probing:  # the answer to our GetState probe: the state, not a change
            self._probing = False
            return
        self._status(QtmEventReceived(f"QTM event {name}", event=name))
        if name in _START_EVENTS:
            self._measuring = True
            self._last_packet = time.perf_counter()  # the silence of a new measurement counts from its start
            if self._last_fn is not None and not self._session_first:
                self._restart_cause = f"QTM event {name}"
        elif name in _STOP_EVENTS:
            self._measuring = False
            self._status(MeasurementStopped(f"measurement stopped ({name}) after frame {self._last_fn}",
                                            last_frame_number=self._last_fn))
        if name in _PARAMETER_EVENTS:
            self._schedule_refetch()

    def _schedule_refetch(self) -> None:
        """Read the parameters again; frames that arrive meanwhile wait (then use the new ones)."""
        if self._conn is None or (self._refetch is not None and not self._refetch.done()):
            self._stale = True
            return
        self._stale = True
        self._refetch = asyncio.ensure_future(self._refetch_parameters(self._conn))

    async def _refetch_parameters(self, conn) -> None:
        from qtm_rt.protocol import QRTCommandException
        try:
            xml = await conn.get_parameters(["general", "3d", "force"])
            params = parse_parameters(xml)
        except (asyncio.TimeoutError, QRTCommandException, QtmParametersError) as exc:
            self._status(QtmEventReceived(f"could not read the parameters again: {exc}", event="parameters"))
            self._stale = False
            self._flush_pending()
            return
        self._set_parameters(params)
        self._stale = False
        self._flush_pending()

    def _flush_pending(self) -> None:
        while self._pending and not self._stale:
            self._handle(self._pending.popleft())

    def _on_packet(self, packet) -> None:
        self._last_packet = time.perf_counter()
        self._session_packets += 1
        if self._stale:
            if len(self._pending) == self._pending.maxlen:
                self.stats.frames_discarded += 1
                self._count_not_delivered("parameters_pending")
            self._pending.append(packet)
            return
        self._handle(packet)

    def _handle(self, packet) -> None:
        params = self.parameters
        assert params is not None
        received = time.perf_counter()
        try:
            fn, ts = int(packet.framenumber), packet.timestamp * 1e-6
            c3d = _component_3d(packet)
        except (ValueError, IndexError, KeyError, struct.error) as exc:
            self._malformed(packet, exc)
            return
        if c3d is not None and c3d[0] != len(params.labels):
            if self._mismatch_refetched:  # read again already, still not matching: discard
                self.stats.frames_discarded += 1
                self._count_not_delivered("marker_count")
                if not self._mismatch_reported:
                    self._mismatch_reported = True
                    self._status(QtmStatus(f"frame {fn}: expected {len(params.labels)} markers as the parameters "
                                           f"list, got {c3d[0]} in the 3D component; frames discarded until they "
                                           f"match"))
                return
            # a label set QTM has not told about yet: read the parameters, then this frame again
            self._mismatch_refetched = True
            self._pending.appendleft(packet)
            self._schedule_refetch()
            return
        self._mismatch_refetched = self._mismatch_reported = False
        try:
            forces = _component_force(packet) or []
            bad = _infinite_values(c3d[1] if c3d is not None else None, forces, params.labels)
            if bad:  # on QTM's own values: the axis change below would turn inf into NaN (inf x 0)
                self._not_delivered(fn, "non_finite", f"expected finite values (NaN: an occluded marker), got {bad}")
                return
            if c3d is None:
                positions = np.full((len(params.labels), 3), np.nan)
            else:
                positions = (c3d[1].astype(float) * 1e-3) @ params.lab_to_qtm
            plates = []
            for pid, number, rec in forces:
                setup = self._plate_by_id.get(pid)
                if setup is None:
                    continue
                plates.append(convert_plate(setup, params, rec, number, ts, force_coordinates=self.force_coordinates,
                                            force_sign=self.force_sign, cop_threshold_n=self.cop_threshold_n))
        except (ValueError, IndexError, KeyError, struct.error) as exc:
            self._malformed(packet, exc)
            return
        self._accept(LiveFrame(fn, ts, received, params.labels, positions, tuple(plates), 0,
                               self._session, self._measurement))

    def _malformed(self, packet, exc: Exception) -> None:
        """A Data packet whose components cannot be decoded: dropped and counted (the packet's
        size was right, so the stream goes on); reported for the first 10, then every 100th."""
        self.stats.packets_malformed += 1
        self._count_not_delivered("undecodable")
        n = self.stats.packets_malformed
        if n <= 10 or n % 100 == 0:
            fn = getattr(packet, "framenumber", "?")
            self._status(ProtocolError(f"QTM at {self.host}:{self.port}: frame {fn} dropped: expected a Data packet "
                                       f"with decodable 3D and Force components, got {type(exc).__name__}: {exc} "
                                       f"({n} so far)", reason=str(exc), dropped=False))

    def _step(self) -> int:
        if self.frames.startswith("frequencydivisor:"):
            return max(1, int(float(self.frames.split(":", 1)[1])))
        if self.frames.startswith("frequency:") and self.parameters is not None:
            return max(1, math.ceil(self.parameters.camera_rate_hz / float(self.frames.split(":", 1)[1]) - 1e-9))
        return 1

    def _count_not_delivered(self, cause: str) -> int:
        nd = self.stats.not_delivered
        nd[cause] = nd.get(cause, 0) + 1
        return nd[cause]

    def _not_delivered(self, frame_number: int, cause: str, why: str) -> None:
        """Frame ``frame_number`` not delivered for ``cause`` (:data:`NOT_DELIVERED_CAUSES`):
        counted; a FrameDropped status for the first 10 of a cause, then every 100th."""
        n = self._count_not_delivered(cause)
        if n <= 10 or n % 100 == 0:
            last = self._last_fn if self._last_fn is not None else 0
            self._status(FrameDropped(f"frame {frame_number} dropped: {why} ({n} so far)", frame_number=frame_number,
                                      previous_frame=last, cause=cause))

    def _drop(self, frame: LiveFrame, cause: str) -> None:
        last = self._last_fn if self._last_fn is not None else 0
        if cause == "duplicate":
            self.stats.duplicates += 1
            why = f"frame {frame.frame_number} dropped: a duplicate of the previous frame number"
        else:
            self.stats.stepped_back += 1
            why = (f"frame {frame.frame_number} dropped: a stray frame number stepping back (expected after "
                   f"{last}, the numbering went on after it)")
        self._status(FrameDropped(why, frame_number=frame.frame_number, previous_frame=last, cause=cause))

    def _accept(self, frame: LiveFrame) -> None:
        """Classify ``frame`` by its frame number against the previous one and deliver or drop it.

        The previous number again is dropped: with the previous timestamp or an earlier one it
        is a duplicate ('duplicate': the frame was delivered), with a later timestamp QTM's frame
        counter is stuck ('frame_number_stuck', a frame not delivered: its place in the stream
        cannot be told, so gaps and restarts could not be either); a number below the previous one is held
        until the next frame tells: if the numbering goes on from before it was a stray
        (dropped, 'stepped_back'), if it goes on from the held one the measurement restarted
        (both delivered, one restart counted; the held frame is one frame late), if the next frame
        has the held one's number again with a later timestamp the counter stuck there (both
        'frame_number_stuck'). A QTM start event makes the next frame a restart at once."""
        cause, self._restart_cause = self._restart_cause, None
        held, self._held = self._held, None
        held_stuck, self._held_stuck = self._held_stuck, False
        if held is not None:
            last = self._last_fn
            if cause is None and last is not None and held.frame_number < frame.frame_number <= last:
                self._deliver(held, f"frame numbers went back (expected after {self._last_fn}, got "
                                    f"{held.frame_number}, then {frame.frame_number})")
            elif held_stuck or (cause is None and frame.frame_number == held.frame_number
                                and frame.timestamp_s > held.timestamp_s):
                self._held_stuck = frame.frame_number == held.frame_number
                self._not_delivered(held.frame_number, "frame_number_stuck",
                                    f"expected frame numbers going on after {held.frame_number}, got "
                                    f"{held.frame_number} again for later timestamps")
            else:  # the old numbering went on (or a start event came after it): a stray
                self._drop(held, "stepped_back")
        last = self._last_fn
        if last is not None and cause is None:
            if frame.frame_number == last:
                if self._last_ts is not None and frame.timestamp_s > self._last_ts:
                    self._not_delivered(frame.frame_number, "frame_number_stuck",
                                        f"expected a frame number after {last} for a later timestamp "
                                        f"({frame.timestamp_s:.6f} s after {self._last_ts:.6f} s), got {last} again")
                    return
                self._drop(frame, "duplicate")
                return
            if frame.frame_number < last:
                self._held = frame
                return
        self._held_stuck = False
        self._deliver(frame, cause)

    def _flush_held(self) -> None:
        """At the end of a connection: a held frame nothing confirmed is dropped as a stray."""
        held, self._held = self._held, None
        held_stuck, self._held_stuck = self._held_stuck, False
        if held is not None:
            if held_stuck:
                self._not_delivered(held.frame_number, "frame_number_stuck", "the frame counter stuck at its number")
            else:
                self._drop(held, "stepped_back")

    def _deliver(self, frame: LiveFrame, restart: str | None) -> None:
        ts = frame.timestamp_s
        back = restart is None and self._last_ts is not None and ts <= self._last_ts
        frame.skipped_before = self._sequence(frame.frame_number, restart)
        if back and self._last_fn is not None:
            self.stats.timestamps_back += 1
            n = self.stats.timestamps_back
            if n <= 10 or n % 100 == 0:
                self._status(TimestampSteppedBack(
                    f"frame {frame.frame_number}: QTM's timestamp did not advance (expected after "
                    f"{self._last_ts:.6f} s, got {ts:.6f} s) while the frame number did; delivered ({n} so far)",
                    frame_number=frame.frame_number, timestamp_s=ts, previous_timestamp_s=self._last_ts))
        frame.measurement = self._measurement
        self._last_fn, self._last_ts = frame.frame_number, ts
        self.stats.last_frame_number = frame.frame_number
        self.stats.frames_delivered += 1
        if self._on_frame is not None:
            self._on_frame(frame)

    def _sequence(self, fn: int, cause: str | None) -> int:
        """Check frame number ``fn`` against the previous one (``cause``: why it restarts the
        measurement, or None); report starts, restarts and skips; returns the frames skipped
        just before it."""
        last, first_of_session = self._last_fn, self._session_first
        self._session_first = False
        if last is None:
            self._measurement += 1
            self._status(MeasurementStarted(f"measurement started at frame {fn}", first_frame=fn))
            return 0
        if cause is not None:
            self._measurement += 1
            self.stats.restarts += 1
            self._status(MeasurementRestarted(f"measurement restarted: {cause}; previous frame {last}, now {fn}",
                                              previous_frame=last, first_frame=fn, cause=cause))
            return 0
        step = self._step()
        if fn - last > step:
            count = fn - last - step if step == 1 else (fn - last) // step - 1
            if count > 0:
                self.stats.frames_skipped += count
                where = "while reconnecting" if first_of_session else "in the stream"
                self._status(FramesSkipped(f"{count} frames skipped {where}: expected frame {last + step}, "
                                           f"got {fn}", expected_frame=last + step, got_frame=fn, count=count,
                                           during_reconnect=first_of_session))
                return count
        return 0


# ============================================================================ one look at the parameters
def fetch_parameters(host: str = "127.0.0.1", port: int = DEFAULT_PORT, *, version: str = PROTOCOL_VERSION,
                     timeout_s: float = 3.0) -> QtmParameters:
    """Connect once, read QTM's parameters (General, 3D, Force) and disconnect, without
    streaming: what a launcher asks before it starts the graph (how many force plates QTM has).
    :class:`QtmConnectionError` when QTM cannot be reached or does not answer within
    ``timeout_s``; :class:`QtmParametersError` when the parameters cannot be used."""
    from qtm_rt.protocol import QRTCommandException

    where = f"QTM at {host}:{port}"

    async def probe() -> QtmParameters:
        try:
            conn = await asyncio.wait_for(open_connection(host, port, version, timeout_s), timeout_s + 2.0)
        except (asyncio.TimeoutError, OSError) as exc:
            raise QtmConnectionError(f"{where}: expected an RT server, got {type(exc).__name__} {exc}") from None
        try:
            xml = await asyncio.wait_for(conn.get_parameters(["general", "3d", "force"]), timeout_s)
        except (asyncio.TimeoutError, QRTCommandException) as exc:
            raise QtmConnectionError(f"{where}: expected the parameters General 3D Force, got "
                                     f"{type(exc).__name__} {exc}") from None
        finally:
            if conn.has_transport():
                conn.disconnect()
        return parse_parameters(xml)

    return asyncio.run(probe())


def live_outcome_error(summary: dict) -> str:
    """From a live source's summary (``nodes.qtm_source.QtmSourceNode.summary``: ``qtm``,
    ``connections``, ``connect_failures``, ``last_connect_error``, ``frames_received``): '' when
    it connected and received frames, else one line saying that it never connected (with the last reason) or
    never received a frame: the rule by which the source and ``legfoot live`` exit 1."""
    where = f"QTM at {summary.get('qtm', '?')}"
    if not summary.get("connections"):
        last = summary.get("last_connect_error") or "no attempt finished"
        return (f"never connected to {where} ({summary.get('connect_failures', 0)} failed attempts; last: {last}); "
                "is QTM's real-time server running and reachable?")
    if not summary.get("frames_received"):
        return (f"connected to {where} but received no frame (is a measurement running, or RT from file "
                "playing?)")
    return ""


# ============================================================================ thread wrapper
class QtmLiveThread:
    """A :class:`QtmLiveClient` in a background thread with its own asyncio loop.

    Frames go into a bounded queue (``queue_size``); when it is full the oldest frame is
    dropped (``drop='oldest'``, keeps the newest data) or the new one (``drop='newest'``), and
    counted in ``stats.queue_dropped``. Statuses go into a second bounded queue (read with
    :meth:`statuses`) and to ``on_status`` (called in the background thread) if given.
    ``on_frame``: called in the background thread with each frame instead of queueing it (no
    thread hand-over; it must be quick and must not raise).
    ``client_kwargs`` are :class:`QtmLiveClient`'s options. :attr:`error` holds what ended the
    client (e.g. :class:`QtmConnectionError` after ``max_attempts``), else None.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, *, queue_size: int = 256,
                 drop: str = "oldest", on_status: StatusCallback | None = None, status_queue_size: int = 1000,
                 on_frame: FrameCallback | None = None, **client_kwargs) -> None:
        if queue_size < 1:
            raise QtmLiveError(f"queue_size: expected >= 1, got {queue_size!r}")
        if drop not in ("oldest", "newest"):
            raise QtmLiveError(f"drop: expected 'oldest' or 'newest', got {drop!r}")
        self.client = QtmLiveClient(host, port, **client_kwargs)
        self.drop = drop
        self._frames: collections.deque[LiveFrame] = collections.deque()
        self._queue_size = queue_size
        self._status_q: collections.deque[QtmStatus] = collections.deque(maxlen=status_queue_size)
        self._cond = threading.Condition()
        self._on_status = on_status
        self._on_frame = on_frame
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self._connected = threading.Event()

    @property
    def stats(self) -> LiveStats:
        return self.client.stats

    @property
    def parameters(self) -> QtmParameters | None:
        return self.client.parameters

    def start(self) -> "QtmLiveThread":
        """Start the background thread (returns at once)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._main, name="qtm-live", daemon=True)
            self._thread.start()
        return self

    def wait_connected(self, timeout: float | None = None) -> bool:
        """Block until the first connection (True) or the timeout (False)."""
        return self._connected.wait(timeout)

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the client and join the thread."""
        if self._thread is None:
            return
        self.client.stop()
        self._thread.join(timeout)
        self._thread = None
        with self._cond:
            self._cond.notify_all()

    def __enter__(self) -> "QtmLiveThread":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def get(self, timeout: float | None = None) -> LiveFrame | None:
        """The oldest queued frame, waiting up to ``timeout`` s (None: forever); None if none."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not self._frames:
                if not self.alive:
                    return None
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self._cond.wait(remaining if remaining is not None else 0.5)
            return self._frames.popleft()

    def get_nowait(self) -> LiveFrame | None:
        with self._cond:
            return self._frames.popleft() if self._frames else None

    def drain(self) -> list[LiveFrame]:
        """Every queued frame, oldest first."""
        with self._cond:
            out = list(self._frames)
            self._frames.clear()
            return out

    def statuses(self) -> list[QtmStatus]:
        """The statuses reported since the last call, oldest first."""
        with self._cond:
            out = list(self._status_q)
            self._status_q.clear()
            return out

    def _put_frame(self, frame: LiveFrame) -> None:
        with self._cond:
            if len(self._frames) >= self._queue_size:
                self.client.stats.queue_dropped += 1
                if self.drop == "newest":
                    return
                self._frames.popleft()
            self._frames.append(frame)
            self._cond.notify()

    def _put_status(self, status: QtmStatus) -> None:
        if isinstance(status, Connected):
            self._connected.set()
        with self._cond:
            self._status_q.append(status)
        if self._on_status is not None:
            self._on_status(status)

    def _main(self) -> None:
        try:
            asyncio.run(self.client.run(self._on_frame or self._put_frame, self._put_status))
        except BaseException as exc:  # noqa: BLE001 - kept for the owner
            self.error = exc
        finally:
            with self._cond:
                self._cond.notify_all()


__all__ = ["QtmLiveClient", "QtmLiveThread", "LiveFrame", "PlateSamples", "PlateSetup", "QtmParameters",
           "LiveStats", "parse_parameters", "convert_plate", "QtmStatus", "Connected", "ConnectFailed",
           "ConnectionLost", "FramesSkipped", "MeasurementStarted", "MeasurementRestarted", "MeasurementStopped",
           "LabelsChanged", "Stalled", "QtmEventReceived", "ProtocolError", "FrameDropped",
           "TimestampSteppedBack", "QtmLiveError", "NOT_DELIVERED_CAUSES", "MAX_PACKET_BYTES", "QtmConnectionError",
           "QtmProtocolError", "QtmParametersError", "DEFAULT_PORT", "live_outcome_error"]
