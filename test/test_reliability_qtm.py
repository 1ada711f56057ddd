"""Issue #23 points 2 and 7 (QTM): every frame the live client cannot deliver is counted by cause,
a stream that goes silent without closing is a lost connection, a junk packet header is refused
before its payload is read, and the emulator frees the places of idle clients.

The QTM client against the in-process emulator (its ``FrameFault`` faults) or a small server of
the test's own; no ROS. What is expected comes from the faults injected (which frames, how many),
not from the client's code. 127.0.0.1 and ephemeral ports only.
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("qtm_rt")

from legfoot_ros.files.trials import read_trial  # noqa: E402
from legfoot_ros.qtm.client import (Connected, ConnectionLost, FrameDropped, FramesSkipped,  # noqa: E402
                                    LiveFrame, ProtocolError, QtmLiveThread, QtmStatus)
from legfoot_ros.qtm.emulator import FrameFault, QtmEmulator  # noqa: E402
from support import qtm_commands, qtm_reply  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "bags" / "synthetic_walk.tsv"   # 331 frames at 100 Hz, 22 labels


@pytest.fixture(scope="module")
def synthetic():
    """The synthetic trial, with the client's one compiled kernel loaded first (so the first
    frames are not held up while it loads, and the end of a stream is where the test waits)."""
    from legfoot_ros.core.forceplates import plate_records_to_lab
    out = [np.empty((2, 3)) for _ in range(4)]
    records = np.frombuffer(np.ones((2, 9), dtype="<f4").tobytes(), dtype="<f4").reshape(2, 9)  # a packet's
    plate_records_to_lab(records, 1e-3, np.eye(3), np.zeros(3), True, -1.0, np.eye(3), 20.0, *out)
    return read_trial(SYNTHETIC)


def collect(thread: QtmLiveThread, until, timeout: float = 8.0) -> tuple[list[LiveFrame], list[QtmStatus]]:
    """Frames and statuses from the thread until ``until(frames, statuses)`` or ``timeout`` s."""
    frames: list[LiveFrame] = []
    statuses: list[QtmStatus] = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        f = thread.get(0.05)
        if f is not None:
            frames.append(f)
        statuses += thread.statuses()
        if until(frames, statuses):
            break
    frames += thread.drain()
    statuses += thread.statuses()
    return frames, statuses


def of(statuses, kind):
    return [s for s in statuses if isinstance(s, kind)]


def run_to_the_end(emu: QtmEmulator, **client) -> tuple[QtmLiveThread, list[LiveFrame], list[QtmStatus]]:
    """The client from the emulator's first frame to its last (not looping), then 0.3 s more."""
    th = QtmLiveThread("127.0.0.1", emu.port, queue_size=5000, **client)
    with th:
        frames, statuses = collect(th, lambda fr, st: emu.stats["frames_sent"] > 0 and not emu.running)
        time.sleep(0.3)
        more, st2 = collect(th, lambda fr, st: False, timeout=0.2)
    return th, frames + more, statuses + st2


# ---------------------------------------------------------------------------- frames not delivered, by cause
@pytest.mark.parametrize("from_frame", [1, 30])
def test_frame_numbers_stuck_are_counted_as_not_delivered_not_as_duplicates(synthetic, from_frame):
    """From frame ``from_frame`` on QTM's frame counter sticks at 0 while the timestamps and the data
    go on. The rule: the previous frame's number again with a later timestamp is QTM's counter
    stuck, not a packet sent twice; such a frame is not delivered (its place in the stream cannot
    be told) and counted under 'frame_number_stuck', never as a duplicate or a stray. Every frame
    sent is either delivered or counted there: 331 in all."""
    n = len(synthetic.markers.time_s)
    emu = QtmEmulator(synthetic, rate_scale=8.0)
    emu.faults[from_frame] = FrameFault(frame_numbers_stuck_at=0)
    with emu:
        th, frames, statuses = run_to_the_end(emu)
    numbers = [f.frame_number for f in frames]
    delivered_before = list(range(1, from_frame))
    # stuck from the start: the first frame (number 0) is delivered, the rest repeat its number
    assert numbers == (delivered_before if from_frame > 1 else [0])
    assert th.stats.duplicates == 0 and th.stats.stepped_back == 0 and th.stats.restarts == 0
    stuck = th.stats.not_delivered.get("frame_number_stuck", 0)
    assert stuck == n - len(numbers) > 290
    dropped = of(statuses, FrameDropped)
    assert dropped and {d.cause for d in dropped} == {"frame_number_stuck"}
    assert len(dropped) < 20, "reported for the first 10 and every 100th, not once per frame"


def test_a_duplicate_packet_is_still_a_duplicate_not_a_stuck_counter(synthetic):
    """Frame 20 sent twice (the same packet: the same number and timestamp): a duplicate, its frame
    delivered once; nothing counted as not delivered."""
    emu = QtmEmulator(synthetic, rate_scale=8.0)
    emu.faults[20] = FrameFault(repeat=1)
    with emu:
        th, frames, _ = run_to_the_end(emu)
    assert [f.frame_number for f in frames] == list(range(1, len(synthetic.markers.time_s) + 1))
    assert th.stats.duplicates == 1 and not any(th.stats.not_delivered.values())


def test_an_infinite_coordinate_is_counted_before_the_axis_change_and_nan_stays_an_occlusion(synthetic):
    """Frame 25's first marker is +inf (mm) and frame 40's is NaN. The inf is seen on QTM's own
    values, before the mm -> m and axis change (where inf x 0 would turn it into NaN, an occluded
    marker nobody counts): frame 25 is not delivered, counted under 'non_finite', reported naming
    the marker. Frame 40 is delivered with that marker occluded (NaN: QTM's unseen marker)."""
    emu = QtmEmulator(synthetic, rate_scale=8.0)
    emu.faults[25] = FrameFault(marker_value=float("inf"))
    emu.faults[40] = FrameFault(marker_value=float("nan"))
    with emu:
        th, frames, statuses = run_to_the_end(emu)
    by_number = {f.frame_number: f for f in frames}
    n = len(synthetic.markers.time_s)
    assert sorted(by_number) == [k for k in range(1, n + 1) if k != 25]
    assert th.stats.not_delivered == {"non_finite": 1}
    first = emu.labels[0]
    dropped = of(statuses, FrameDropped)
    assert len(dropped) == 1 and dropped[0].cause == "non_finite" and dropped[0].frame_number == 25
    assert first in dropped[0].message and "infinite" in dropped[0].message
    assert np.isnan(by_number[40].positions_m[0]).all() and np.isfinite(by_number[41].positions_m[0]).all()
    assert all(np.isfinite(f.positions_m[~np.isnan(f.positions_m)]).all() for f in frames)


def test_a_3d_component_short_of_a_marker_is_counted_and_the_stream_goes_on(synthetic):
    """Frame 25's 3D component carries 21 markers for the parameters' 22 labels (its sizes right):
    the parameters are read again, still 22, so frame 25 is not delivered and counted under
    'marker_count' (not only a log line); every other frame comes on the same connection."""
    emu = QtmEmulator(synthetic, rate_scale=8.0)
    emu.faults[25] = FrameFault(markers_missing=1)
    with emu:
        th, frames, statuses = run_to_the_end(emu)
    n = len(synthetic.markers.time_s)
    assert [f.frame_number for f in frames] == [k for k in range(1, n + 1) if k != 25]
    assert th.stats.not_delivered == {"marker_count": 1}
    assert th.stats.connections == 1 and not of(statuses, ConnectionLost)


# ---------------------------------------------------------------------------- a stream that goes silent
def test_a_stream_that_stops_without_closing_is_a_lost_connection_and_reconnects(synthetic):
    """After frame 40 the emulator sends this connection no more data while it answers commands
    and keeps the connection open (the measurement goes on). Frames had come, none for
    stall_timeout_s and no stop event from QTM: the stream is silent, a lost connection: dropped,
    counted (silent_streams 1, connection_losses 1), reopened; the new connection streams again,
    and the frames sent during the silence are counted as skipped while reconnecting."""
    emu = QtmEmulator(synthetic, rate_scale=1.0, loop=True)
    emu.faults[41] = FrameFault(silence=True)
    with emu, QtmLiveThread("127.0.0.1", emu.port, queue_size=5000, stall_timeout_s=0.4,
                            backoff_initial_s=0.02) as th:
        frames, statuses = collect(th, lambda fr, st: sum(f.session == 2 for f in fr) >= 10, timeout=6.0)
    first = [f.frame_number for f in frames if f.session == 1]
    second = [f.frame_number for f in frames if f.session == 2]
    assert first == list(range(1, 41)) and len(second) >= 10
    lost = of(statuses, ConnectionLost)
    assert len(lost) == 1 and "silent" in lost[0].reason and "after frame 40" in lost[0].reason
    assert th.stats.silent_streams == 1 and th.stats.connection_losses == 1 and len(of(statuses, Connected)) == 2
    skipped = of(statuses, FramesSkipped)
    assert len(skipped) == 1 and skipped[0].during_reconnect
    assert skipped[0].count == second[0] - 41 >= 40     # at least the 0.4 s of silence at 100 Hz


def test_a_stream_that_ends_with_qtm_s_stop_event_is_not_a_silent_stream(synthetic):
    """The emulator's measurement ends (RTfromFileStopped, NoMoreData): no data any more, but QTM
    said so; the connection is kept and nothing is counted as silent or lost."""
    with QtmEmulator(synthetic, rate_scale=8.0) as emu, QtmLiveThread("127.0.0.1", emu.port, queue_size=5000,
                                                                      stall_timeout_s=0.3) as th:
        frames, statuses = collect(th, lambda fr, st: len(fr) >= len(synthetic.markers.time_s), timeout=6.0)
        time.sleep(1.0)                               # three times the stall timeout after the end
        statuses += th.statuses()
    assert len(frames) == len(synthetic.markers.time_s)
    assert th.stats.silent_streams == 0 and th.stats.connection_losses == 0 and not of(statuses, ConnectionLost)


# ---------------------------------------------------------------------------- a junk packet
def _junk_server(xml: str, junk_size: int) -> tuple[int, dict, threading.Thread]:
    """A server of the test's own: QTM's handshake (welcome, Version, GetParameters), then on
    StreamFrames a Data packet header announcing ``junk_size`` bytes and that many bytes of junk,
    written at once. ``result['sent']``: bytes written before the client reset the connection
    (None: all of them were taken)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(2)
    srv.settimeout(5)
    result: dict = {"sent": None, "error": ""}

    def serve() -> None:
        try:
            conn, _ = srv.accept()
        except OSError:
            return
        with conn:
            qtm_reply(conn, 1, "QTM RT Interface connected")
            buf = b""
            while True:
                chunk = conn.recv(4096)
                if not chunk:
                    return
                commands, buf = qtm_commands(buf + chunk, xml, conn)
                for cmd in commands:
                    if cmd.startswith("streamframes"):
                        data = struct.pack("<II", junk_size, 3) + bytes(range(256)) * ((junk_size - 8) // 256)
                        view, sent = memoryview(data), 0
                        try:
                            while sent < len(data):
                                sent += conn.send(view[sent:sent + (1 << 20)])
                        except OSError as exc:
                            result["sent"], result["error"] = sent, type(exc).__name__
                            return
                        time.sleep(1.0)
                        return

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    return srv.getsockname()[1], result, t


def test_a_15_mib_junk_packet_is_refused_before_it_is_read_and_the_connection_reset(synthetic):
    """QTM's Data packet header announces 15 MiB, and 15 MiB of junk follow. The client refuses the
    announced size at once (more than its stated 1 MiB maximum: what QTM's 3D and Force packets
    need is a few KiB): one ProtocolError naming the size and the bound, counted
    (packets_refused 1, protocol_errors 1), the connection reset before the server could write
    the junk (the kernel's socket buffers hold a few MiB, not 15), and a new attempt follows."""
    from legfoot_ros.qtm.client import MAX_PACKET_BYTES
    junk = 15 << 20
    xml = QtmEmulator(synthetic).parameters_xml()
    port, result, server = _junk_server(xml, junk)
    with QtmLiveThread("127.0.0.1", port, backoff_initial_s=5.0, stall_timeout_s=5.0) as th:
        _, statuses = collect(th, lambda fr, st: bool(of(st, ConnectionLost)), timeout=6.0)
        server.join(6.0)
    assert result["sent"] is not None and result["sent"] < junk, result   # reset before the junk was taken
    errors = of(statuses, ProtocolError)
    assert len(errors) == 1 and errors[0].dropped
    assert f"size {junk}" in errors[0].message and str(MAX_PACKET_BYTES) in errors[0].message
    assert MAX_PACKET_BYTES == 1 << 20
    assert th.stats.packets_refused == 1 and th.stats.protocol_errors == 1 and th.stats.connection_losses == 1


# ---------------------------------------------------------------------------- the emulator's idle clients
def _recv_packet(s: socket.socket) -> tuple[int, bytes]:
    head = b""
    while len(head) < 8:
        chunk = s.recv(8 - len(head))
        if not chunk:
            raise ConnectionError("closed")
        head += chunk
    size, ptype = struct.unpack("<II", head)
    body = b""
    while len(body) < size - 8:
        body += s.recv(size - 8 - len(body))
    return ptype, body


def test_idle_clients_are_dropped_after_the_stated_timeout_and_free_their_places(synthetic):
    """max_clients 3, idle_timeout_s 0.5: three connections that send nothing hold every place (a
    fourth is refused), then each gets an Error saying it was idle and is closed, and a new
    connection is served; a client that streams, and one that sends a command every 0.2 s, are
    kept meanwhile. The default timeout is the stated 30 s."""
    from legfoot_ros.qtm.emulator import IDLE_TIMEOUT_S
    assert IDLE_TIMEOUT_S == 30.0 and QtmEmulator(synthetic).idle_timeout_s == 30.0
    with QtmEmulator(synthetic, max_clients=3, idle_timeout_s=0.5) as emu:
        idle = [socket.create_connection(("127.0.0.1", emu.port), timeout=3) for _ in range(3)]
        for s in idle:
            assert _recv_packet(s)[0] == 1                      # welcome
        extra = socket.create_connection(("127.0.0.1", emu.port), timeout=3)
        ptype, body = _recv_packet(extra)
        assert ptype == 0 and b"Too many connections" in body
        extra.close()
        t0 = time.monotonic()
        for s in idle:
            ptype, body = _recv_packet(s)
            assert ptype == 0 and b"Idle connection" in body and b"0.5 s" in body
            assert s.recv(100) == b""
            s.close()
        assert time.monotonic() - t0 < 2.0
        assert emu.stats["idle_closed"] == 3
        busy = socket.create_connection(("127.0.0.1", emu.port), timeout=3)
        assert _recv_packet(busy)[0] == 1
        with QtmLiveThread("127.0.0.1", emu.port, queue_size=5000) as th:
            cmd = b"QTMVersion\0"
            for _ in range(8):                                  # 1.6 s: three timeouts
                busy.sendall(struct.pack("<II", 8 + len(cmd), 1) + cmd)
                ptype, _ = _recv_packet(busy)
                while ptype == 6:                               # the events of the measurement
                    ptype, _ = _recv_packet(busy)
                assert ptype == 1
                time.sleep(0.2)
            frames, statuses = collect(th, lambda fr, st: False, timeout=0.1)
        busy.close()
        assert emu.stats["idle_closed"] == 3
        assert th.stats.connections == 1 and th.stats.connection_losses == 0 and th.stats.frames_delivered > 50
