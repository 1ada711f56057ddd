"""A QTM real-time server that plays a recorded trial: ``legfoot qtm-emulator TRIAL``.

It speaks the Qualisys Track Manager RT protocol over TCP (little-endian port, protocol
versions :data:`MIN_VERSION` to :data:`MAX_VERSION`), as described in Qualisys's "QTM
Real-time server protocol" documentation and as the official ``qtm-rt`` Python SDK expects it,
so that a live client (``legfoot_ros.qtm.client`` or any QTM client) can be developed
and tested without a motion-capture lab.

Packets: ``<size uint32><type uint32><payload>``, size counting the 8 header bytes, little
endian. Types: Error 0, Command 1, XML 2, Data 3, NoMoreData 4, Event 6 (C3DFile 5, Discover 7
and QTMFile 8 are not served). Text payloads (Command, Error, XML) end with a NUL byte.

What is served (all from the trial as :func:`~legfoot_ros.files.trials.read_trial` gives
it: SI, Z-up lab frame, ground-on-foot forces):

* on connection the Command ``QTM RT Interface connected``;
* parameters (``GetParameters General 3D Force`` or ``All``): General (camera frequency, the
  capture time, no cameras), The_3D (``AxisUpwards +Z``, the labels), Force
  (``Unit_Length mm``, ``Unit_Force N``, per plate index, name, frequency, length and width
  in mm and its corners in lab mm, in the trial's corner order);
* Data packets: timestamp (int64, µs of measurement time: frame index / camera rate, not
  scaled by ``rate_scale``), frame number (uint32, :data:`FIRST_FRAME_NUMBER` at the start of
  a measurement, +1 per camera frame, continuing through loops) and components

  - 3D (type 1): marker count, drop rate 0, out-of-sync rate 0, then x y z float32 per label
    in mm, NaN for an occluded marker (as QTM sends labelled markers that are not seen);
    3D residual (9: residual 0, NaN when occluded), 3D no labels (2: the seen markers, with
    their label index + 1 as id);
  - Force (type 4): plate count, then per plate its index, the sample count and the number of
    the first sample, then per sample Fx Fy Fz (N), Mx My Mz (N·m, about the plate centre)
    and the application point (COP, mm), float32. QTM's convention: the force **on the
    plate** (the negated ground reaction). ``force_coordinates='plate'`` (default, QTM's
    default) gives them in the plate's own axes (from its corners: x corner1-corner2, y
    corner1-corner4, z = x × y, origin at the centre of the corners), ``'lab'`` in lab axes
    (COP in lab mm). A camera frame carries every force sample whose time lies in
    [frame time, next frame time) (a client streaming at a reduced rate gets every sample
    since its previous frame). An unloaded sample (no COP in the trial) has its application
    point at the plate centre and only the free moment. Force single (15): the last sample.
* Events (type 6, one byte): RTfromFileStarted (8) when a measurement starts, RTfromFileStopped
  (9) when it ends or is restarted; then NoMoreData to every streaming client at the end (not
  looping).

Commands (case-insensitive, as QTM): ``Version [1.n]``, ``QTMVersion``, ``ByteOrder``,
``GetState`` (answered with an Event), ``GetParameters``, ``GetCurrentFrame <components>``,
``StreamFrames AllFrames|Frequency:n|FrequencyDivisor:n <components>`` (no reply: data
follows), ``StreamFrames Stop`` (no reply), ``TakeControl [password]``, ``ReleaseControl``,
``Start [RTFromFile]`` and ``Stop`` (master only), ``SetQTMEvent``/``Event <label>``. Anything
else, a component it does not have, UDP streaming, an XML packet (SetParameters) or a malformed
packet is answered with an Error packet naming what was expected and what came; the connection
stays open (a header whose size cannot be right, < 8 bytes or > :data:`MAX_PACKET_BYTES`,
closes that connection after the Error, since the byte stream cannot be re-synchronised: so a
connection holds at most that much of a partial packet). At most ``max_clients``
(:data:`MAX_CLIENTS`) connections are served at once; one more gets an Error and is closed. A
connection that neither streams nor sends anything for ``idle_timeout_s`` (:data:`IDLE_TIMEOUT_S`,
30 s; None: never) gets an Error saying so and is closed, freeing its place.

The measurement is shared by every client, as in QTM: it starts when a client asks for frames
while none is running (or with ``Start``), runs in real time times ``rate_scale`` whether
clients are connected or not, and ends after the last frame (or loops with ``loop=True``).
A client that cannot keep up (more than :data:`MAX_CLIENT_BACKLOG_BYTES` unsent) loses
frames, as over a slow network; its force samples come with its next frame.

Tests and benchmarks use it in-process: ``QtmEmulator(trial).start()`` (port 0: an ephemeral
port, returned), :meth:`QtmEmulator.drop_clients` (cut every connection, optionally refusing
new ones for a while), :meth:`QtmEmulator.restart_measurement` (frame numbers start again,
events sent, optionally another label set), :attr:`QtmEmulator.on_frame_sent` (a hook with the
frame number and ``time.perf_counter()`` just before a frame is written), :attr:`QtmEmulator.faults`
(:class:`FrameFault` by frame number: another frame number, duplicates, a timestamp step, a corrupt
Force component, raw bytes such as a size-0 header, frame numbers stuck from a frame on, a 3D
component short of markers, a non-finite marker, a stream that goes silent), :meth:`QtmEmulator.stop`.
Everything binds to 127.0.0.1 unless told otherwise.
"""

from __future__ import annotations

import asyncio
import math
import struct
import threading
import time
from dataclasses import dataclass, field
from os import PathLike
from typing import Callable, Sequence
from xml.sax.saxutils import escape

import numpy as np

from legfoot_ros.core.errors import LegfootError
from legfoot_ros.core.trial import Trial

from legfoot_ros.files.readers import COP_MIN_VERTICAL_FORCE_N, plate_frame

MIN_VERSION = (1, 18)
MAX_VERSION = (1, 25)
"""Protocol versions accepted by ``Version`` (the qtm-rt 3.1 SDK asks for 1.25)."""
FIRST_FRAME_NUMBER = 1
MAX_PACKET_BYTES = 64 << 10
"""A client packet announcing more than this (or fewer than 8 bytes) is malformed: what one
connection may hold as a partial packet (clients send commands of a few bytes)."""
MAX_CLIENTS = 32
"""Connections served at once; one more gets an Error packet and is closed."""
MAX_CLIENT_BACKLOG_BYTES = 4 << 20
"""Frames are skipped for a client whose unsent data exceed this."""
IDLE_TIMEOUT_S = 30.0
"""A client that neither streams nor sends a command for this long gets an Error and is closed
(so that idle connections cannot hold the ``max_clients`` places)."""
DEFAULT_PORT = 22223

PACKET_ERROR, PACKET_COMMAND, PACKET_XML, PACKET_DATA, PACKET_NO_MORE_DATA = 0, 1, 2, 3, 4
PACKET_C3D, PACKET_EVENT, PACKET_DISCOVER, PACKET_QTM = 5, 6, 7, 8
COMPONENT_3D, COMPONENT_3D_NO_LABELS, COMPONENT_FORCE = 1, 2, 4
COMPONENT_3D_RES, COMPONENT_FORCE_SINGLE = 9, 15

EVENT_CONNECTED, EVENT_CONNECTION_CLOSED = 1, 2
EVENT_RT_FROM_FILE_STARTED, EVENT_RT_FROM_FILE_STOPPED = 8, 9

SERVED_COMPONENTS = {"3d": COMPONENT_3D, "3dres": COMPONENT_3D_RES, "3dnolabels": COMPONENT_3D_NO_LABELS,
                     "force": COMPONENT_FORCE, "forcesingle": COMPONENT_FORCE_SINGLE}
KNOWN_COMPONENTS = ("2d", "2dlin", "3dnolabelsres", "analog", "analogsingle", "6d", "6dres", "6deuler",
                    "6deulerres", "image", "gazevector", "eyetracker", "timecode", "skeleton")
PARAMETER_SECTIONS = ("general", "3d", "force", "6d", "analog", "image", "gazevector", "eyetracker",
                      "skeleton", "calibration")

_HEADER = struct.Struct("<II")
_DATA_HEADER = struct.Struct("<qII")
_COMPONENT_HEADER = struct.Struct("<II")
_3D_HEADER = struct.Struct("<IHH")
_PLATE_HEADER = struct.Struct("<iii")


class EmulatorError(LegfootError):
    """The emulator cannot serve what it was given (trial, labels, port)."""


@dataclass(frozen=True)
class FrameFault:
    """A fault injected into one frame's Data packet (tests and benchmarks of a client), keyed by
    frame number in :attr:`QtmEmulator.faults`; every field's default leaves the frame as it is."""

    frame_number: int | None = None
    """Send this frame number instead of the frame's own (e.g. a stray number stepping back)."""
    repeat: int = 0
    """Send the packet this many more times (duplicate frame numbers)."""
    timestamp_step_us: int = 0
    """From this frame on, timestamps are shifted by this (µs; < 0: QTM's clock steps back)."""
    corrupt_force: bool = False
    """The Force component announces 3 plates more than it carries (its size stays right)."""
    raw_before: bytes = b""
    """Bytes written to the client before the packet (e.g. a header announcing 0 bytes)."""
    frame_numbers_stuck_at: int | None = None
    """From this frame on (until the measurement restarts) every frame carries this frame number,
    its timestamp and data going on (a frame counter stuck at 0, say)."""
    markers_missing: int = 0
    """The 3D component carries this many markers fewer than the parameters list (its sizes
    consistent with the count it announces)."""
    marker_value: float | None = None
    """The first served marker's x, y and z in the 3D component are this (mm, e.g. inf)."""
    silence: bool = False
    """From this frame on, each client streaming now gets no more Data packets on its connection
    (commands are still answered, the connection stays open: a stream that stops without
    closing); a new connection streams again."""


def packet(ptype: int, payload: bytes = b"") -> bytes:
    """One RT packet: 8-byte header (size including the header, type) and the payload."""
    return _HEADER.pack(_HEADER.size + len(payload), ptype) + payload


def text_packet(ptype: int, text: str) -> bytes:
    """A Command, Error or XML packet: the text in UTF-8, NUL-terminated."""
    return packet(ptype, text.encode("utf-8") + b"\0")


@dataclass
class _PlateFeed:
    """One plate's samples ready to send: records (samples, 9) float32 as QTM sends them and the
    sample range [start[k], stop[k]) of each camera frame k."""

    index: int
    name: str
    rate_hz: float
    records: np.ndarray
    start: np.ndarray
    stop: np.ndarray
    corners_mm: np.ndarray
    length_mm: float
    width_mm: float

    @property
    def per_pass(self) -> int:
        return int(self.stop[-1]) if len(self.stop) else 0


def _plate_feed(index: int, plate, camera_rate: float, n_frames: int, coordinates: str,
                threshold_n: float) -> _PlateFeed:
    """QTM force records of a Trial plate (ground on foot, lab, SI) -> force on the plate, N,
    N·m about the plate centre, application point mm, in plate or lab axes."""
    rot, centre = plate_frame(plate.corners_m)
    force = -np.asarray(plate.force_n, dtype=float)
    free = -np.asarray(plate.free_moment_nm, dtype=float)
    cop = np.asarray(plate.cop_m, dtype=float).copy()
    missing = ~np.all(np.isfinite(cop), axis=1)
    unloaded = missing & ~(np.asarray(plate.force_n)[:, 2] >= threshold_n)
    cop[unloaded] = centre  # QTM puts an unloaded plate's point somewhere; the centre, with M = free
    free = np.where(np.isfinite(free), free, 0.0)
    moment = np.cross(cop - centre, force) + free
    if coordinates == "plate":
        force, moment, point = force @ rot, moment @ rot, (cop - centre) @ rot
    else:
        point = cop
    records = np.concatenate([force, moment, point * 1e3], axis=1).astype("<f4")
    frame_of = np.floor(np.asarray(plate.time_s, dtype=float) * camera_rate + 1e-6).astype(np.int64)
    keep = (frame_of >= 0) & (frame_of < n_frames)
    records, frame_of = np.ascontiguousarray(records[keep]), frame_of[keep]
    start = np.searchsorted(frame_of, np.arange(n_frames), side="left")
    stop = np.searchsorted(frame_of, np.arange(n_frames), side="right")
    corners_mm = np.asarray(plate.corners_m, dtype=float) * 1e3
    length = float(np.linalg.norm(corners_mm[0] - corners_mm[1]))
    width = float(np.linalg.norm(corners_mm[0] - corners_mm[3]))
    return _PlateFeed(index, plate.name, float(plate.rate_hz), records, start, stop, corners_mm, length, width)


@dataclass
class _Client:
    """One connected client's state."""

    transport: asyncio.Transport
    peer: str
    buffer: bytearray = field(default_factory=bytearray)
    version: tuple[int, int] = MAX_VERSION
    master: bool = False
    streaming: bool = False
    components: tuple[str, ...] = ()
    mode: str = "allframes"
    mode_value: float = 0.0
    first_g: int = 0
    next_time_s: float = 0.0
    last_g: int | None = None
    frames_sent: int = 0
    frames_skipped: int = 0
    last_command_s: float = 0.0
    """Loop time of the connection or of its last packet (the idle timeout's clock)."""
    silenced: bool = False
    """A ``FrameFault.silence`` hit this connection: no more Data packets for it."""


class _ClientProtocol(asyncio.Protocol):
    def __init__(self, emulator: "QtmEmulator") -> None:
        self.emulator = emulator
        self.client: _Client | None = None

    def connection_made(self, transport) -> None:  # type: ignore[override]
        peer = transport.get_extra_info("peername")
        self.client = _Client(transport, f"{peer[0]}:{peer[1]}" if peer else "?")
        self.emulator._client_connected(self.client)

    def data_received(self, data: bytes) -> None:
        if self.client is not None:
            self.emulator._data_received(self.client, data)

    def connection_lost(self, exc) -> None:
        if self.client is not None:
            self.emulator._client_gone(self.client)


class QtmEmulator:
    """Serve ``trial`` as a QTM RT server (see the module docstring).

    ``rate_scale``: wall-clock speed (2 = twice real time; timestamps stay trial time).
    ``retime``: with ``rate_scale`` R, serve the trial as a capture R times faster instead: its
    camera and plate rates (parameters XML) and timestamps are R times the file's, so a 150 Hz
    trial at R = 2 streams as a 300 Hz capture, in real time (the motion is R times faster).
    ``loop``: start again after the last frame, frame numbers and timestamps increasing;
    ``passes``: with ``loop``, end after that many passes of the trial (None: never).
    ``labels``: the marker labels served, in this order (default: all of the trial's).
    ``force_coordinates``: 'plate' (QTM's default) or 'lab' axes for the force data.
    """

    def __init__(self, trial: Trial, *, host: str = "127.0.0.1", port: int = 0, rate_scale: float = 1.0,
                 loop: bool = False, passes: int | None = None, labels: Sequence[str] | None = None,
                 force_coordinates: str = "plate", retime: bool = False,
                 cop_threshold_n: float = COP_MIN_VERTICAL_FORCE_N, max_clients: int = MAX_CLIENTS,
                 idle_timeout_s: float | None = IDLE_TIMEOUT_S) -> None:
        if not (isinstance(max_clients, int) and max_clients >= 1):
            raise EmulatorError(f"max_clients: expected an integer >= 1, got {max_clients!r}")
        if idle_timeout_s is not None and not (isinstance(idle_timeout_s, (int, float))
                                               and math.isfinite(idle_timeout_s) and idle_timeout_s > 0):
            raise EmulatorError(f"idle_timeout_s: expected None (never) or a positive number of s, got "
                                f"{idle_timeout_s!r}")
        if passes is not None and not (isinstance(passes, int) and not isinstance(passes, bool) and passes >= 1):
            raise EmulatorError(f"passes: expected None (loop for ever) or an integer >= 1, got {passes!r}")
        if not (isinstance(rate_scale, (int, float)) and math.isfinite(rate_scale) and rate_scale > 0):
            raise EmulatorError(f"rate_scale: expected a positive number, got {rate_scale!r}")
        if force_coordinates not in ("plate", "lab"):
            raise EmulatorError(f"force_coordinates: expected 'plate' or 'lab', got {force_coordinates!r}")
        mk = trial.markers
        if len(mk.time_s) == 0 or not mk.rate_hz > 0:
            raise EmulatorError(f"{trial.source}: expected at least one frame at a positive rate, got "
                                f"{len(mk.time_s)} frames at {mk.rate_hz} Hz")
        self.trial = trial
        self.host = host
        self.requested_port = int(port)
        self.rate_scale = float(rate_scale)
        self.loop = bool(loop)
        self.passes = passes
        self.force_coordinates = force_coordinates
        self.camera_rate_hz = float(mk.rate_hz)
        self.n_frames = len(mk.time_s)
        self._mm = np.ascontiguousarray(np.asarray(mk.positions_m, dtype=float) * 1e3, dtype="<f4")
        self._plates = [_plate_feed(i + 1, pl, self.camera_rate_hz, self.n_frames, force_coordinates,
                                    cop_threshold_n) for i, pl in enumerate(trial.plates)]
        if retime:  # the same frames and samples, announced and timed as a faster capture
            self.camera_rate_hz *= self.rate_scale
            for pl in self._plates:
                pl.rate_hz *= self.rate_scale
            self.rate_scale = 1.0
        self.retimed = bool(retime)
        self._labels: list[str] = []
        self._cols = np.zeros(0, dtype=int)
        self._set_labels(labels if labels is not None else mk.labels)
        self.on_frame_sent: Callable[[int, float], None] | None = None
        """Called in the server thread after each frame is written: (frame number, perf_counter s
        just before the write)."""
        self.max_clients = max_clients
        self.idle_timeout_s = None if idle_timeout_s is None else float(idle_timeout_s)
        self.faults: dict[int, FrameFault] = {}
        """Faults to inject, by frame number (:class:`FrameFault`); set before the frame is due."""
        self._ts_shift_us = 0
        self._stuck_number: int | None = None
        self._idle_task: asyncio.Task | None = None
        self.stats = {"connections": 0, "commands": 0, "errors_sent": 0, "frames_sent": 0,
                      "measurements": 0, "dropped_connections": 0, "refused_connections": 0,
                      "malformed_packets": 0, "idle_closed": 0}
        self._clients: list[_Client] = []
        self._aloop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server: asyncio.base_events.Server | None = None
        self._player: asyncio.Task | None = None
        self._wake: asyncio.Event | None = None
        self._running = False
        self._state = EVENT_CONNECTED
        self._g_next = 0
        self._t0 = 0.0
        self.port = 0
        self._closing = False

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_file(cls, path: str | PathLike, *, markers: Sequence[str] | None = None, **kwargs) -> "QtmEmulator":
        """An emulator of a trial file (anything :func:`read_trial` reads)."""
        from legfoot_ros.files.trials import read_trial
        return cls(read_trial(path), labels=markers, **kwargs)

    def _set_labels(self, labels: Sequence[str], rename: dict[str, str] | None = None) -> None:
        index = {}
        for i, lab in enumerate(self.trial.markers.labels):
            index.setdefault(lab, i)
        missing = [lab for lab in labels if lab not in index]
        if missing:
            raise EmulatorError(f"labels: expected labels of the trial ({len(index)} labels), got "
                                f"{', '.join(repr(m) for m in missing[:5])}{' ...' if len(missing) > 5 else ''}")
        self._cols = np.array([index[lab] for lab in labels], dtype=int)
        rename = rename or {}
        self._labels = [rename.get(lab, lab) for lab in labels]

    @property
    def labels(self) -> list[str]:
        """The labels served now (after any rename)."""
        return list(self._labels)

    # ------------------------------------------------------------------ lifecycle (any thread)
    def start(self, timeout: float = 10.0) -> int:
        """Start serving in a background thread; returns the bound port."""
        if self._thread is not None:
            return self.port
        ready = threading.Event()
        failure: list[BaseException] = []

        def main() -> None:
            aloop = asyncio.new_event_loop()
            self._aloop = aloop
            asyncio.set_event_loop(aloop)
            try:
                aloop.run_until_complete(self._open())
            except BaseException as exc:  # noqa: BLE001 - reported to start()
                failure.append(exc)
                ready.set()
                aloop.close()
                return
            ready.set()
            try:
                aloop.run_forever()
            finally:
                aloop.run_until_complete(self._close())
                aloop.close()

        self._thread = threading.Thread(target=main, name="qtm-emulator", daemon=True)
        self._thread.start()
        if not ready.wait(timeout):
            raise EmulatorError(f"start: expected the server to listen within {timeout:g} s, got no answer")
        if failure:
            self._thread = None
            exc = failure[0]
            raise EmulatorError(f"start: expected to listen on {self.host}:{self.requested_port}, got "
                                f"{type(exc).__name__}: {exc}") from exc
        return self.port

    def stop(self, timeout: float = 5.0) -> None:
        """Close every connection and the server; joins the thread."""
        if self._thread is None or self._aloop is None:
            return
        self._aloop.call_soon_threadsafe(self._aloop.stop)
        self._thread.join(timeout)
        self._thread = None

    def __enter__(self) -> "QtmEmulator":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _call(self, fn, *args, timeout: float = 5.0):
        """Run ``fn(*args)`` (a coroutine function) in the server loop and wait for its result."""
        if self._aloop is None or self._thread is None:
            raise EmulatorError("the emulator is not running: expected start() first")
        return asyncio.run_coroutine_threadsafe(fn(*args), self._aloop).result(timeout)

    def drop_clients(self, refuse_s: float = 0.0) -> int:
        """Cut every client connection at once (a TCP reset, as a crashed network would);
        with ``refuse_s`` > 0 also stop listening for that long. Returns how many were cut.
        The measurement goes on meanwhile."""
        return self._call(self._drop, float(refuse_s))

    def restart_measurement(self, labels: Sequence[str] | None = None,
                            rename: dict[str, str] | None = None, *, events: bool = True) -> None:
        """End the measurement and start a new one now: RTfromFileStopped and RTfromFileStarted
        events, frame numbers and timestamps from the start again, from the trial's first frame.
        ``labels`` (trial labels) and ``rename`` (served name per trial label) change the label
        set served from then on (parameters and 3D component). ``events=False``: no events (a
        client then sees only the frame numbers going back)."""
        relabel = None
        if labels is not None or rename:
            relabel = (list(labels) if labels is not None else [self.trial.markers.labels[c] for c in self._cols],
                       rename)
        self._call(self._restart, events, relabel)  # one step in the server loop: no frame in between

    def start_measurement(self) -> None:
        """Start the measurement now if none is running (as a master client's ``Start``)."""
        self._call(self._start_measurement_async)

    @property
    def running(self) -> bool:
        """Whether a measurement is being played."""
        return self._running

    @property
    def client_count(self) -> int:
        return len(self._clients)

    # ------------------------------------------------------------------ server loop internals
    async def _open(self) -> None:
        loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        self._server = await loop.create_server(lambda: _ClientProtocol(self), self.host, self.requested_port)
        self.port = self._server.sockets[0].getsockname()[1]
        self._player = loop.create_task(self._play())
        if self.idle_timeout_s is not None:
            self._idle_task = loop.create_task(self._close_idle(self.idle_timeout_s))

    async def _close_idle(self, timeout_s: float) -> None:
        """Every ``timeout_s`` / 4 (at most 1 s): close the clients idle for ``timeout_s``
        (not streaming, no packet from them): an Error saying so, then the connection closed."""
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(min(1.0, timeout_s / 4))
            now = loop.time()
            for c in list(self._clients):
                if c.streaming or c.transport.is_closing() or now - c.last_command_s < timeout_s:
                    continue
                self.stats["idle_closed"] += 1
                self._error(c, f"Idle connection: expected a command or StreamFrames within {timeout_s:g} s, got "
                               f"nothing for {now - c.last_command_s:.1f} s; closing the connection")
                c.transport.close()
                self._client_gone(c)  # its place is free at once

    async def _close(self) -> None:
        self._closing = True
        if self._idle_task is not None:
            self._idle_task.cancel()
        if self._player is not None:
            self._player.cancel()
            try:
                await self._player
            except (asyncio.CancelledError, Exception):
                pass
        for c in list(self._clients):
            c.transport.close()
        if self._server is not None:
            self._server.close()
            try:
                await asyncio.wait_for(self._server.wait_closed(), 2.0)
            except (asyncio.TimeoutError, Exception):
                pass

    async def _drop(self, refuse_s: float) -> int:
        n = len(self._clients)
        for c in list(self._clients):
            c.transport.abort()
        self.stats["dropped_connections"] += n
        if refuse_s > 0 and self._server is not None:
            self._server.close()
            loop = asyncio.get_running_loop()

            async def reopen() -> None:
                await asyncio.sleep(refuse_s)
                if not self._closing:
                    self._server = await loop.create_server(lambda: _ClientProtocol(self), self.host, self.port)

            loop.create_task(reopen())
        return n

    async def _restart(self, events: bool = True,
                       relabel: tuple[list[str], dict[str, str] | None] | None = None) -> None:
        if relabel is not None:
            self._set_labels(*relabel)
        if self._running and events:
            self._broadcast_event(EVENT_RT_FROM_FILE_STOPPED)
        self._begin(events)

    async def _start_measurement_async(self) -> None:
        if not self._running:
            self._begin()

    def _begin(self, events: bool = True) -> None:
        """Start a measurement at frame 0 now (an event to every client)."""
        self._running = True
        self._state = EVENT_RT_FROM_FILE_STARTED
        self._g_next = 0
        self._ts_shift_us = 0
        self._stuck_number = None
        self._t0 = asyncio.get_running_loop().time()
        self.stats["measurements"] += 1
        for c in self._clients:
            c.last_g = None
            c.first_g = 0
            c.next_time_s = 0.0
        if events:
            self._broadcast_event(EVENT_RT_FROM_FILE_STARTED)
        assert self._wake is not None
        self._wake.set()

    def _end(self) -> None:
        """The last frame was sent (not looping): RTfromFileStopped, NoMoreData to streamers."""
        self._running = False
        self._state = EVENT_RT_FROM_FILE_STOPPED
        self._broadcast_event(EVENT_RT_FROM_FILE_STOPPED)
        for c in self._clients:
            if c.streaming and not c.transport.is_closing():
                c.transport.write(packet(PACKET_NO_MORE_DATA))

    async def _play(self) -> None:
        """Send each frame at its time (real time × rate_scale) to every streaming client."""
        loop = asyncio.get_running_loop()
        assert self._wake is not None
        burst = 0
        while True:
            if not self._running:
                self._wake.clear()
                await self._wake.wait()
                continue
            g = self._g_next
            if not self.loop:
                last: int | None = self.n_frames
            else:
                last = None if self.passes is None else self.n_frames * self.passes
            if last is not None and g >= last:
                self._end()
                continue
            due = self._t0 + g / (self.camera_rate_hz * self.rate_scale)
            delay = due - loop.time()
            if delay > 0:
                burst = 0
                self._wake.clear()
                try:
                    await asyncio.wait_for(self._wake.wait(), delay)
                except asyncio.TimeoutError:
                    pass
                continue
            self._g_next = g + 1
            self._send_frame(g)
            burst += 1
            if burst % 16 == 0:  # behind schedule: catch up, but let commands through
                await asyncio.sleep(0)

    def _send_frame(self, g: int) -> None:
        sent = False
        fault = self.faults.get(FIRST_FRAME_NUMBER + g) if self.faults else None
        if fault is not None:
            self._ts_shift_us += fault.timestamp_step_us
            if fault.frame_numbers_stuck_at is not None:
                self._stuck_number = int(fault.frame_numbers_stuck_at)
        t_send = time.perf_counter()  # before the write: a client may have the frame before this thread goes on
        for c in self._clients:
            if not c.streaming or c.transport.is_closing() or c.silenced:
                continue
            if fault is not None and fault.silence:
                c.silenced = True
                continue
            if not self._wants(c, g):
                continue
            if c.transport.get_write_buffer_size() > MAX_CLIENT_BACKLOG_BYTES:
                c.frames_skipped += 1
                continue
            data = self._data_packet(g, c.components, c.last_g, fault)
            if fault is not None:
                data = fault.raw_before + data * (1 + fault.repeat)
            c.transport.write(data)
            c.last_g = g
            c.frames_sent += 1
            sent = True
        if sent:
            self.stats["frames_sent"] += 1
            hook = self.on_frame_sent
            if hook is not None:
                hook(FIRST_FRAME_NUMBER + g, t_send)

    def _wants(self, c: _Client, g: int) -> bool:
        if c.mode == "allframes":
            return True
        if c.mode == "divisor":
            return (g - c.first_g) % int(c.mode_value) == 0
        t = g / self.camera_rate_hz
        if t + 1e-9 >= c.next_time_s:
            c.next_time_s = max(c.next_time_s + 1.0 / c.mode_value, t)
            return True
        return False

    # ------------------------------------------------------------------ packets
    def _data_packet(self, g: int, components: Sequence[str], last_g: int | None,
                     fault: FrameFault | None = None) -> bytes:
        """The Data packet of global frame ``g``; force samples of the frames after ``last_g``;
        ``fault``'s frame number and force corruption applied (its timestamp step is in
        ``_ts_shift_us``)."""
        k = g % self.n_frames
        timestamp_us = int(round(g * 1e6 / self.camera_rate_hz)) + self._ts_shift_us
        parts = []
        for name in components:
            ctype = SERVED_COMPONENTS[name]
            if ctype == COMPONENT_3D:
                xyz = self._mm[k, self._cols]
                if fault is not None and (fault.markers_missing or fault.marker_value is not None):
                    xyz = np.ascontiguousarray(xyz[:max(len(xyz) - fault.markers_missing, 0)])
                    if fault.marker_value is not None and len(xyz):
                        xyz[0] = fault.marker_value
                body = _3D_HEADER.pack(len(xyz), 0, 0) + xyz.tobytes()
            elif ctype == COMPONENT_3D_RES:
                xyz = self._mm[k, self._cols]
                res = np.where(np.isnan(xyz[:, :1]), np.float32("nan"), np.float32(0.0)).astype("<f4")
                body = _3D_HEADER.pack(len(self._cols), 0, 0) + np.concatenate([xyz, res], axis=1).tobytes()
            elif ctype == COMPONENT_3D_NO_LABELS:
                xyz = self._mm[k, self._cols]
                seen = np.flatnonzero(~np.isnan(xyz).any(axis=1))
                rec = np.zeros(len(seen), dtype=[("p", "<f4", 3), ("id", "<u4")])
                rec["p"] = xyz[seen]
                rec["id"] = seen + 1
                body = _3D_HEADER.pack(len(seen), 0, 0) + rec.tobytes()
            elif ctype == COMPONENT_FORCE:
                first = g if last_g is None or last_g >= g or g - last_g > self.n_frames else last_g + 1
                extra = 3 if fault is not None and fault.corrupt_force else 0
                body = struct.pack("<i", len(self._plates) + extra) + b"".join(
                    self._plate_block(pl, first, g) for pl in self._plates)
            else:  # force single: the latest sample of the frame (NaN if none)
                chunks = [struct.pack("<i", len(self._plates))]
                for pl in self._plates:
                    s0, s1 = int(pl.start[k]), int(pl.stop[k])
                    rec = pl.records[s1 - 1] if s1 > s0 else np.full(9, np.nan, dtype="<f4")
                    chunks.append(struct.pack("<i", pl.index) + rec.tobytes())
                body = b"".join(chunks)
            parts.append(_COMPONENT_HEADER.pack(_COMPONENT_HEADER.size + len(body), ctype) + body)
        number = FIRST_FRAME_NUMBER + g if fault is None or fault.frame_number is None else fault.frame_number
        if self._stuck_number is not None:
            number = self._stuck_number
        payload = _DATA_HEADER.pack(timestamp_us, number & 0xFFFFFFFF, len(parts)) + b"".join(parts)
        return packet(PACKET_DATA, payload)

    def _plate_block(self, pl: _PlateFeed, g_first: int, g_last: int) -> bytes:
        """One plate in a Force component: index, count, first sample number, samples of the
        global frames g_first..g_last."""
        n = self.n_frames
        chunks = []
        count = 0
        number = None
        g = g_first
        while g <= g_last:
            p, k = divmod(g, n)
            k_end = min(n - 1, k + (g_last - g))  # stay within this pass
            s0, s1 = int(pl.start[k]), int(pl.stop[k_end])
            if number is None:
                number = 1 + p * pl.per_pass + s0
            if s1 > s0:
                chunks.append(pl.records[s0:s1].tobytes())
                count += s1 - s0
            g += k_end - k + 1
        return _PLATE_HEADER.pack(pl.index, count, (number or 1) & 0x7FFFFFFF) + b"".join(chunks)

    def parameters_xml(self, sections: Sequence[str] = ("general", "3d", "force")) -> str:
        """The parameters XML of the requested sections (QTM's layout, protocol MAX_VERSION)."""
        v = f"{MAX_VERSION[0]}.{MAX_VERSION[1]}"
        out = [f"<QTM_Parameters_Ver_{v}>"]
        for s in sections:
            if s == "general":
                out.append("<General>"
                           f"<Frequency>{self.camera_rate_hz:g}</Frequency>"
                           f"<Capture_Time>{self.n_frames / self.camera_rate_hz:.6f}</Capture_Time>"
                           "<Start_On_External_Trigger>false</Start_On_External_Trigger>"
                           "<Start_On_Trigger_NO>false</Start_On_Trigger_NO>"
                           "<Start_On_Trigger_NC>false</Start_On_Trigger_NC>"
                           "<Start_On_Trigger_Software>false</Start_On_Trigger_Software>"
                           "</General>")
            elif s == "3d":
                labels = "".join(f"<Label><Name>{escape(lab)}</Name><RGBColor>65280</RGBColor>"
                                 f"<Trajectory_Type>Measured</Trajectory_Type></Label>" for lab in self._labels)
                out.append(f"<The_3D><AxisUpwards>+Z</AxisUpwards><CalibrationTime></CalibrationTime>"
                           f"<Labels>{len(self._labels)}</Labels>{labels}<Bones></Bones></The_3D>")
            elif s == "force":
                plates = []
                for pl in self._plates:
                    corners = "".join(f"<Corner{i + 1}><X>{c[0]:.6f}</X><Y>{c[1]:.6f}</Y><Z>{c[2]:.6f}</Z>"
                                      f"</Corner{i + 1}>" for i, c in enumerate(pl.corners_mm))
                    plates.append(f"<Plate><Force_Plate_Index>{pl.index}</Force_Plate_Index>"
                                  f"<Analog_Device_ID>0</Analog_Device_ID><Frequency>{pl.rate_hz:.6f}</Frequency>"
                                  f"<Type>Emulated</Type><Name>{escape(pl.name)}</Name>"
                                  f"<Length>{pl.length_mm:.6f}</Length><Width>{pl.width_mm:.6f}</Width>"
                                  f"<Location>{corners}</Location>"
                                  f"<Origin><X>0.000000</X><Y>0.000000</Y><Z>0.000000</Z></Origin></Plate>")
                out.append("<Force><Unit_Length>mm</Unit_Length><Unit_Force>N</Unit_Force>"
                           + "".join(plates) + "</Force>")
            elif s == "6d":
                out.append("<The_6D><Bodies>0</Bodies></The_6D>")
            elif s == "analog":
                out.append("<Analog></Analog>")
            elif s == "skeleton":
                out.append("<Skeletons></Skeletons>")
            elif s == "image":
                out.append("<Image></Image>")
            elif s == "gazevector":
                out.append("<Gaze_Vector></Gaze_Vector>")
            elif s == "eyetracker":
                out.append("<Eye_Tracker></Eye_Tracker>")
            elif s == "calibration":
                out.append("<calibration></calibration>")
        out.append(f"</QTM_Parameters_Ver_{v}>")
        return "".join(out)

    def _broadcast_event(self, event: int) -> None:
        for c in self._clients:
            if not c.transport.is_closing():
                c.transport.write(packet(PACKET_EVENT, bytes([event])))

    # ------------------------------------------------------------------ client handling
    def _client_connected(self, c: _Client) -> None:
        if len(self._clients) >= self.max_clients:
            self.stats["refused_connections"] += 1
            self._error(c, f"Too many connections: expected at most {self.max_clients} clients at once, got one "
                           f"more; closing the connection")
            c.transport.close()
            return
        c.last_command_s = asyncio.get_running_loop().time()
        self._clients.append(c)
        self.stats["connections"] += 1
        c.transport.write(text_packet(PACKET_COMMAND, "QTM RT Interface connected"))

    def _client_gone(self, c: _Client) -> None:
        if c in self._clients:
            self._clients.remove(c)

    def _error(self, c: _Client, text: str) -> None:
        self.stats["errors_sent"] += 1
        if not c.transport.is_closing():
            c.transport.write(text_packet(PACKET_ERROR, text))

    def _reply(self, c: _Client, text: str) -> None:
        if not c.transport.is_closing():
            c.transport.write(text_packet(PACKET_COMMAND, text))

    def _data_received(self, c: _Client, data: bytes) -> None:
        c.last_command_s = asyncio.get_running_loop().time()
        c.buffer += data
        while len(c.buffer) >= _HEADER.size:
            size, ptype = _HEADER.unpack_from(c.buffer, 0)
            if size < _HEADER.size or size > MAX_PACKET_BYTES:
                self.stats["malformed_packets"] += 1
                self._error(c, f"Malformed packet: expected a size of 8 to {MAX_PACKET_BYTES} bytes in the "
                               f"header, got {size}; closing the connection")
                c.buffer.clear()
                c.transport.close()
                return
            if len(c.buffer) < size:
                return
            payload = bytes(c.buffer[_HEADER.size:size])
            del c.buffer[:size]
            try:
                self._packet_received(c, ptype, payload)
            except Exception as exc:  # noqa: BLE001 - a bad command must not kill the server
                self._error(c, f"Internal error on that command: {type(exc).__name__}: {exc}")

    def _packet_received(self, c: _Client, ptype: int, payload: bytes) -> None:
        text = payload.split(b"\0", 1)[0].decode("utf-8", errors="replace").strip()
        if ptype == PACKET_XML:
            self._error(c, "Setting parameters failed: expected no XML from clients (the emulator's "
                           "parameters come from the trial file), got an XML packet")
            return
        if ptype != PACKET_COMMAND:
            self._error(c, f"Parse error: expected a Command packet (type 1), got type {ptype}")
            return
        self.stats["commands"] += 1
        self._command(c, text)

    def _command(self, c: _Client, text: str) -> None:
        words = text.split()
        if not words:
            self._error(c, "Parse error: expected a command, got an empty one")
            return
        cmd, args = words[0].lower(), words[1:]
        if cmd == "version":
            if not args:
                self._reply(c, f"Version is {c.version[0]}.{c.version[1]}")
                return
            try:
                major, minor = (int(x) for x in args[0].split("."))
            except ValueError:
                self._error(c, f"Parse error: expected Version <major>.<minor>, got {text!r}")
                return
            if not MIN_VERSION <= (major, minor) <= MAX_VERSION:
                self._error(c, f"Version NOT supported: expected {MIN_VERSION[0]}.{MIN_VERSION[1]} to "
                               f"{MAX_VERSION[0]}.{MAX_VERSION[1]}, got {major}.{minor}")
                return
            c.version = (major, minor)
            self._reply(c, f"Version set to {major}.{minor}")
        elif cmd == "qtmversion":
            from legfoot_ros import __version__
            self._reply(c, f"QTM Version is legfoot_ros QTM emulator {__version__} (RT protocol "
                           f"{MAX_VERSION[0]}.{MAX_VERSION[1]})")
        elif cmd == "byteorder":
            self._reply(c, "Byte order is little endian")
        elif cmd == "getstate":
            c.transport.write(packet(PACKET_EVENT, bytes([self._state])))
        elif cmd == "getparameters":
            wanted = [a.lower() for a in args] or ["all"]
            if "all" in wanted:
                wanted = list(PARAMETER_SECTIONS)
            bad = [w for w in wanted if w not in PARAMETER_SECTIONS and w != "skeleton:global"]
            if bad:
                self._error(c, f"Parse error: expected parameters among All, {', '.join(PARAMETER_SECTIONS)}, "
                               f"got {bad[0]!r}")
                return
            c.transport.write(text_packet(PACKET_XML, self.parameters_xml(
                [("skeleton" if w == "skeleton:global" else w) for w in wanted])))
        elif cmd == "getcurrentframe":
            comps = self._components(c, args, "GetCurrentFrame")
            if comps is not None:
                g = max(self._g_next - 1, 0) if self._running else 0
                c.transport.write(self._data_packet(g, comps, None))
        elif cmd == "streamframes":
            self._stream_frames(c, args, text)
        elif cmd == "takecontrol":
            self._reply(c, "You are already master" if c.master else "You are now master")
            c.master = True
        elif cmd == "releasecontrol":
            self._reply(c, "You are now a regular client" if c.master else "You are already a regular client")
            c.master = False
        elif cmd in ("start", "stop"):
            if not c.master:
                self._error(c, f"{words[0]}: expected a master client (TakeControl first), got a regular client")
                return
            if cmd == "start":
                rt = bool(args) and args[0].lower() == "rtfromfile"
                if self._running:
                    self._error(c, "Start: expected no measurement running, got one running (Stop first)")
                    return
                self._reply(c, "Starting RT from file" if rt else "Starting measurement")
                self._begin()
            else:
                if not self._running:
                    self._error(c, "Stop: expected a measurement running, got none")
                    return
                self._reply(c, "Stopping measurement")
                self._end()
        elif cmd in ("setqtmevent", "event"):
            if not args:
                self._error(c, f"Parse error: expected {words[0]} <label>, got no label")
                return
            self._reply(c, "Event set")
        else:
            self._error(c, f"Parse error: unknown command {words[0]!r}; expected one of Version, QTMVersion, "
                           f"ByteOrder, GetState, GetParameters, GetCurrentFrame, StreamFrames, TakeControl, "
                           f"ReleaseControl, Start, Stop, SetQTMEvent")

    def _components(self, c: _Client, args: Sequence[str], command: str) -> tuple[str, ...] | None:
        comps = []
        for a in args:
            name = a.lower().split(":", 1)[0] if a.lower() != "skeleton:global" else "skeleton"
            if name in SERVED_COMPONENTS:
                if name not in comps:
                    comps.append(name)
            elif name in KNOWN_COMPONENTS:
                self._error(c, f"{command}: component {a!r} not available: expected one of 3D, 3DRes, "
                               f"3DNoLabels, Force, ForceSingle (the trial has markers and force plates)")
                return None
            else:
                self._error(c, f"Parse error: expected a component name, got {a!r}")
                return None
        if not comps:
            self._error(c, f"Parse error: expected {command} <components> (e.g. 3D Force), got no component")
            return None
        return tuple(comps)

    def _stream_frames(self, c: _Client, args: list[str], text: str) -> None:
        if not args:
            self._error(c, "Parse error: expected StreamFrames Stop|AllFrames|Frequency:n|FrequencyDivisor:n "
                           "<components>, got nothing")
            return
        how = args[0].lower()
        if how == "stop":
            c.streaming = False
            return
        mode, value = "allframes", 0.0
        if how == "allframes":
            pass
        elif how.startswith("frequencydivisor:") or how.startswith("frequency:"):
            try:
                value = float(how.split(":", 1)[1])
            except ValueError:
                value = float("nan")
            if not (math.isfinite(value) and value > 0):
                self._error(c, f"Parse error: expected a positive number in {args[0]!r}")
                return
            mode = "divisor" if how.startswith("frequencydivisor:") else "frequency"
            if mode == "divisor" and value != int(value):
                self._error(c, f"Parse error: expected a whole divisor in {args[0]!r}")
                return
        else:
            self._error(c, f"Parse error: expected AllFrames, Frequency:n or FrequencyDivisor:n after "
                           f"StreamFrames, got {args[0]!r}")
            return
        rest = args[1:]
        if any(a.lower().startswith("udp") for a in rest):
            self._error(c, "StreamFrames: UDP streaming not available: expected the data over this TCP "
                           "connection (no UDP argument)")
            return
        comps = self._components(c, rest, "StreamFrames")
        if comps is None:
            return
        c.components, c.mode, c.mode_value = comps, mode, value
        c.first_g = self._g_next
        c.next_time_s = self._g_next / self.camera_rate_hz
        c.last_g = None
        c.streaming = True
        if not self._running:
            self._begin()


def marker_map_labels(name_or_path: str, available: Sequence[str]) -> list[str]:
    """The trial labels that a marker map refers to (both sides), in the trial's order."""
    from legfoot_ros.files.marker_maps import load_marker_map
    mmap = load_marker_map(name_or_path)
    wanted: set[str] = set()
    for side in mmap.sides.values():
        for src in side.values():
            wanted.update(src.labels)
    labels = [lab for lab in available if lab in wanted]
    if not labels:
        raise EmulatorError(f"--markers {name_or_path}: expected labels of the trial among the map's "
                            f"{len(wanted)} labels, got none of them")
    return labels


__all__ = ["QtmEmulator", "EmulatorError", "FrameFault", "MAX_CLIENTS", "MAX_PACKET_BYTES", "IDLE_TIMEOUT_S",
           "marker_map_labels",
           "MIN_VERSION", "MAX_VERSION",
           "FIRST_FRAME_NUMBER", "DEFAULT_PORT", "packet", "text_packet"]
