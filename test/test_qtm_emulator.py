"""The QTM RT emulator, spoken to with the plain qtm-rt SDK (no project code on the client side).

The reference is read_trial of the same file: marker positions in mm, plate samples of the
Trial re-expressed as QTM sends them (force on the plate, plate axes from the corners, moment
about the plate centre, application point in mm), computed here independently of the
emulator. Everything runs on 127.0.0.1 with ephemeral ports.
"""

from __future__ import annotations

import asyncio
import socket
import struct
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

qtm_rt = pytest.importorskip("qtm_rt")
from qtm_rt.packet import QRTComponentType, QRTEvent  # noqa: E402
from qtm_rt.protocol import QRTCommandException  # noqa: E402

from legfoot_ros.qtm.emulator import QtmEmulator  # noqa: E402
from legfoot_ros.files.trials import read_trial  # noqa: E402
from support import CHIBA03  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "bags" / "synthetic_walk.tsv"
C3D = CHIBA03


@pytest.fixture(scope="module")
def synthetic():
    return read_trial(SYNTHETIC)


@pytest.fixture(scope="module")
def c3d_trial():
    if not C3D.is_file():
        pytest.skip(f"shared trial {C3D} not available")
    return read_trial(C3D)


def run(coro, timeout: float = 20.0):
    return asyncio.run(asyncio.wait_for(coro, timeout))


async def connect(port: int, **kw):
    conn = await qtm_rt.connect("127.0.0.1", port, version="1.25", timeout=3, **kw)
    assert conn is not None, "the SDK could not connect and set version 1.25"
    return conn


async def stream(conn, n: int, components=("3d", "force"), frames="allframes", timeout=15.0):
    """The first n packets of a stream."""
    got = []
    done = asyncio.get_running_loop().create_future()

    def on_packet(p):
        got.append(p)
        if len(got) >= n and not done.done():
            done.set_result(None)

    await conn.stream_frames(frames=frames, components=list(components), on_packet=on_packet)
    await asyncio.wait_for(done, timeout)
    await conn.stream_frames_stop()
    return got[:n]


def qtm_records(plate) -> np.ndarray:
    """A Trial plate as QTM would send it in plate axes: (samples, 9) F (on the plate, N),
    M about the plate centre (N·m), application point (mm); unloaded samples at the centre."""
    c = np.asarray(plate.corners_m)
    x = c[0] - c[1]
    y = c[0] - c[3]
    z = np.cross(x, y)
    y = np.cross(z, x)
    r = np.column_stack([v / np.linalg.norm(v) for v in (x, y, z)])
    centre = c.mean(axis=0)
    f = -plate.force_n
    cop = np.where(np.isnan(plate.cop_m), centre, plate.cop_m)
    m = np.cross(cop - centre, f) - plate.free_moment_nm
    return np.concatenate([f @ r, m @ r, (cop - centre) @ r * 1e3], axis=1)


# ---------------------------------------------------------------------------- handshake, parameters
def test_handshake_and_parameters_match_the_file(c3d_trial):
    """The SDK connects with version 1.25 (welcome message, 'Version set to'); byte order is
    little endian; the parameters XML lists the file's labels in order, the camera rate, and
    one Force plate per Trial plate with its rate, mm units and its corners in mm."""
    with QtmEmulator(c3d_trial) as emu:
        async def main():
            raw = socket.create_connection(("127.0.0.1", emu.port), timeout=3)
            size, ptype = struct.unpack("<II", raw.recv(8))
            welcome = raw.recv(size - 8)
            raw.close()
            assert ptype == 1 and welcome == b"QTM RT Interface connected\0"
            conn = await connect(emu.port)
            assert (await conn.byte_order()) == b"Byte order is little endian"
            assert (await conn._protocol.send_command("version 1.25")) == b"Version set to 1.25"
            xml = await conn.get_parameters(["general", "3d", "force"])
            conn.disconnect()
            return xml
        root = ET.fromstring(run(main()))
    assert float(root.findtext("General/Frequency")) == c3d_trial.markers.rate_hz
    labels = [e.findtext("Name") for e in root.findall("The_3D/Label")]
    assert labels == c3d_trial.markers.labels
    assert int(root.findtext("The_3D/Labels")) == len(labels)
    assert root.findtext("Force/Unit_Length") == "mm" and root.findtext("Force/Unit_Force") == "N"
    plates = root.findall("Force/Plate")
    assert len(plates) == len(c3d_trial.plates)
    for xml_plate, plate in zip(plates, c3d_trial.plates):
        assert float(xml_plate.findtext("Frequency")) == plate.rate_hz
        assert xml_plate.findtext("Name") == plate.name
        corners = np.array([[float(xml_plate.findtext(f"Location/Corner{i}/{a}")) for a in "XYZ"]
                            for i in range(1, 5)])
        np.testing.assert_allclose(corners, plate.corners_m * 1e3, atol=1e-5)


def test_unsupported_version_is_refused(synthetic):
    """A version outside the emulator's range gets an Error reply (the SDK's connect fails)."""
    with QtmEmulator(synthetic) as emu:
        async def main():
            return await qtm_rt.connect("127.0.0.1", emu.port, version="1.2", timeout=3)
        assert run(main()) is None


# ---------------------------------------------------------------------------- data
def test_3d_and_force_packets_equal_the_file(c3d_trial):
    """Every frame of the C3D trial: frame numbers 1, 2, ... consecutive; timestamps = index /
    rate in µs; 3D positions = the file's markers in mm (float32), NaN where occluded; per plate
    the force samples of the frame (10 at 1500 Hz / 150 Hz), force numbers continuing, values =
    the Trial's plate samples re-expressed as QTM sends them."""
    n = len(c3d_trial.markers.time_s)
    with QtmEmulator(c3d_trial, rate_scale=8.0) as emu:
        async def main():
            conn = await connect(emu.port)
            packets = await stream(conn, n)
            conn.disconnect()
            return packets
        packets = run(main())
    rate = c3d_trial.markers.rate_hz
    assert [p.framenumber for p in packets] == list(range(1, n + 1))
    assert [p.timestamp for p in packets] == [round(k * 1e6 / rate) for k in range(n)]
    ref_mm = c3d_trial.markers.positions_m * 1e3
    xyz = np.array([[tuple(m) for m in p.get_3d_markers()[1]] for p in packets])
    assert xyz.shape == ref_mm.shape
    np.testing.assert_array_equal(np.isnan(xyz), np.isnan(ref_mm))
    np.testing.assert_allclose(xyz, ref_mm, rtol=2e-7, atol=1e-6, equal_nan=True)
    assert packets[0].get_3d_markers()[0].marker_count == len(c3d_trial.markers.labels)
    for k, plate in enumerate(c3d_trial.plates):
        numbers, samples = [], []
        for p in packets:
            info, pl = p.get_force()[1][k]
            assert info.id == k + 1 and info.force_count == 10
            numbers.append(info.force_number)
            samples += [tuple(s) for s in pl]
        assert numbers == list(range(1, 10 * n + 1, 10))
        got = np.array(samples)
        ref = qtm_records(plate)
        np.testing.assert_allclose(got[:, 0:3], ref[:, 0:3], rtol=1e-6, atol=1e-4)
        np.testing.assert_allclose(got[:, 3:6], ref[:, 3:6], rtol=1e-6, atol=1e-4)
        np.testing.assert_allclose(got[:, 6:9], ref[:, 6:9], rtol=1e-6, atol=1e-3)


def test_force_of_the_synthetic_sample_in_lab_axes(synthetic):
    """force_coordinates='lab': the application point is the file's COP in lab mm (the QTM TSV
    force files' own values), the force is the negated ground reaction; the last frame holds
    the one sample left at its time (3301 samples for 331 frames)."""
    n = len(synthetic.markers.time_s)
    with QtmEmulator(synthetic, rate_scale=8.0, force_coordinates="lab") as emu:
        async def main():
            conn = await connect(emu.port)
            packets = await stream(conn, n, components=("force",))
            conn.disconnect()
            return packets
        packets = run(main())
    for k, plate in enumerate(synthetic.plates):
        counts = [p.get_force()[1][k][0].force_count for p in packets]
        assert counts == [10] * (n - 1) + [1]
        got = np.array([tuple(s) for p in packets for s in p.get_force()[1][k][1]])
        loaded = ~np.isnan(plate.cop_m[:, 0])
        np.testing.assert_allclose(got[:, 0:3], -plate.force_n, rtol=1e-6, atol=1e-4)
        np.testing.assert_allclose(got[loaded, 6:9], plate.cop_m[loaded] * 1e3, rtol=1e-6, atol=1e-3)


def test_reduced_rate_keeps_every_force_sample(synthetic):
    """StreamFrames FrequencyDivisor:5: every 5th frame, carrying the force samples of the
    frames in between (50 per packet at 1000 Hz / 100 Hz), force numbers contiguous."""
    with QtmEmulator(synthetic, rate_scale=8.0) as emu:
        async def main():
            conn = await connect(emu.port)
            packets = await stream(conn, 10, frames="frequencydivisor:5")
            conn.disconnect()
            return packets
        packets = run(main())
    assert [p.framenumber for p in packets] == list(range(1, 50, 5))
    info = [p.get_force()[1][0][0] for p in packets]
    assert info[0].force_count == 10  # the first frame: its own samples only
    assert [i.force_count for i in info[1:]] == [50] * 9
    for a, b in zip(info, info[1:]):
        assert b.force_number == a.force_number + a.force_count


def test_events_get_state_current_frame_and_end_of_data(synthetic):
    """A measurement starts with StreamFrames (RTfromFileStarted), ends after the last frame
    (RTfromFileStopped, then NoMoreData resolves the SDK's stream); GetState reports the state
    as an event; GetCurrentFrame answers with one Data packet."""
    n = len(synthetic.markers.time_s)
    with QtmEmulator(synthetic, rate_scale=10.0) as emu:
        async def main():
            events = []
            conn = await connect(emu.port, on_event=events.append)
            assert await conn.get_state() == QRTEvent.EventConnected
            packets = await stream(conn, 5)
            current = await conn.get_current_frame(["3d"])
            assert QRTComponentType.Component3d in current.components
            state_running = await conn.get_state()
            got = []
            await conn.stream_frames(components=["3d"], on_packet=got.append)
            t0 = time.monotonic()
            while QRTEvent.EventRTfromFileStopped not in events and time.monotonic() - t0 < 10:
                await asyncio.sleep(0.05)
            state_after = await conn.get_state()
            conn.disconnect()
            return events, packets, state_running, state_after, got
        events, packets, running, after, got = run(main())
    # events also carry the GetState answers (Connected first, as asked before streaming)
    assert events[0] == QRTEvent.EventConnected and events[1] == QRTEvent.EventRTfromFileStarted
    assert events.index(QRTEvent.EventRTfromFileStopped) > 1
    assert running == QRTEvent.EventRTfromFileStarted and after == QRTEvent.EventRTfromFileStopped
    assert got[-1].framenumber == n  # the stream went to the last frame


def test_errors_for_bad_commands_and_the_server_keeps_serving(synthetic):
    """Unknown commands, unknown components, a missing component, UDP streaming, bad
    parameters, a bad version string, an XML (SetParameters) packet, a non-command packet type
    and Start without control all get an Error reply saying what was expected; the same
    connection then still streams."""
    with QtmEmulator(synthetic, rate_scale=10.0) as emu:
        async def main():
            conn = await connect(emu.port)
            proto = conn._protocol
            errors = []
            for cmd in ("Bogus", "GetCurrentFrame 6D", "GetCurrentFrame", "StreamFrames AllFrames UDP:4545 3D",
                        "StreamFrames Sometimes 3D", "GetParameters Nothing", "Version x.y", "Start"):
                with pytest.raises(QRTCommandException) as err:
                    await asyncio.wait_for(proto.send_command(cmd), 3)
                errors.append(err.value.value)
            from qtm_rt.packet import QRTPacketType
            with pytest.raises(QRTCommandException) as err:
                await asyncio.wait_for(proto.send_command("<QTM_Settings/>", command_type=QRTPacketType.PacketXML), 3)
            errors.append(err.value.value)
            with pytest.raises(QRTCommandException) as err:
                await asyncio.wait_for(proto.send_command("x", command_type=QRTPacketType.PacketData), 3)
            errors.append(err.value.value)
            packets = await stream(conn, 3)
            conn.disconnect()
            return errors, packets
        errors, packets = run(main())
    assert all(b"expected" in e for e in errors), errors
    assert b"unknown command 'Bogus'" in errors[0]
    assert b"'6D' not available" in errors[1]
    assert b"master" in errors[7]
    assert [p.framenumber for p in packets] == [1, 2, 3]


def test_survives_garbage_abrupt_disconnects_and_successive_clients(synthetic):
    """Raw garbage (a header announcing 3 bytes, random bytes) gets an Error and that
    connection is closed; a client vanishing mid-stream does not stop the server; afterwards
    several clients one after another connect and stream."""
    with QtmEmulator(synthetic, rate_scale=4.0) as emu:
        s = socket.create_connection(("127.0.0.1", emu.port), timeout=3)
        s.recv(64)
        s.sendall(struct.pack("<II", 3, 1) + b"\xff" * 50)
        size, ptype = struct.unpack("<II", s.recv(8))
        assert ptype == 0 and b"Malformed packet" in s.recv(size - 8)
        assert s.recv(100) == b""  # closed by the server
        s.close()
        s = socket.create_connection(("127.0.0.1", emu.port), timeout=3)
        s.recv(64)
        cmd = b"StreamFrames AllFrames 3D Force\0"
        s.sendall(struct.pack("<II", 8 + len(cmd), 1) + cmd)
        s.recv(4096)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        s.close()  # an RST in the middle of the stream

        async def one_client():
            conn = await connect(emu.port)
            packets = await stream(conn, 3)
            conn.disconnect()
            return [p.framenumber for p in packets]
        numbers = [run(one_client()) for _ in range(3)]
    for ns in numbers:
        assert ns == list(range(ns[0], ns[0] + 3))


def test_rate_scaling(synthetic):
    """rate_scale 2 and 5: 60 frames of a 100 Hz trial take about 60 / (100 · scale) s of wall
    time (within 25 % and 30 ms), while timestamps stay in trial time (10 ms apart)."""
    for scale in (2.0, 5.0):
        with QtmEmulator(synthetic, rate_scale=scale) as emu:
            arrivals = []

            async def main():
                conn = await connect(emu.port)
                got = []

                def on_packet(p):
                    arrivals.append(time.perf_counter())
                    got.append(p)
                await conn.stream_frames(components=["3d"], on_packet=on_packet)
                while len(got) < 61:
                    await asyncio.sleep(0.005)
                conn.disconnect()
                return got
            got = run(main())
        elapsed = arrivals[60] - arrivals[0]
        expected = 60 / (100.0 * scale)
        assert abs(elapsed - expected) < 0.25 * expected + 0.03, (scale, elapsed, expected)
        assert got[60].timestamp - got[0].timestamp == 600_000


def test_loop_restart_and_drop_hooks(synthetic):
    """loop=True: after the last frame, frame numbers and timestamps keep increasing and the
    data start again from the file's first frame; restart_measurement(): events Stopped then
    Started, frame numbers start again at 1; drop_clients() cuts the connection (the SDK sees
    a disconnect)."""
    n = len(synthetic.markers.time_s)
    head = synthetic.markers.positions_m[:3] * 1e3
    with QtmEmulator(synthetic, rate_scale=20.0, loop=True) as emu:
        async def main():
            events, lost = [], asyncio.Event()
            conn = await connect(emu.port, on_event=events.append, on_disconnect=lambda exc: lost.set())
            packets = await stream(conn, n + 3, components=("3d",))
            got = []
            await conn.stream_frames(components=["3d"], on_packet=got.append)
            while not got:
                await asyncio.sleep(0.01)
            await asyncio.get_running_loop().run_in_executor(None, emu.restart_measurement)
            t0 = time.monotonic()
            while not any(p.framenumber == 2 for p in got) and time.monotonic() - t0 < 5:
                await asyncio.sleep(0.01)
            dropped = await asyncio.get_running_loop().run_in_executor(None, emu.drop_clients)
            await asyncio.wait_for(lost.wait(), 3)
            return events, packets, got, dropped
        events, packets, got, dropped = run(main())
    assert [p.framenumber for p in packets] == list(range(1, n + 4))
    assert packets[n].timestamp == round(n * 1e6 / 100.0)
    wrapped = np.array([[tuple(m) for m in p.get_3d_markers()[1]] for p in packets[n:]])
    np.testing.assert_allclose(wrapped, head, rtol=2e-7, atol=1e-6, equal_nan=True)
    stop_at = events.index(QRTEvent.EventRTfromFileStopped)
    assert events[stop_at + 1] == QRTEvent.EventRTfromFileStarted
    numbers = [p.framenumber for p in got]
    back = next(i for i in range(1, len(numbers)) if numbers[i] < numbers[i - 1])
    assert numbers[back] == 1
    assert dropped == 1


def test_cli_serves_a_file_until_sigterm(tmp_path):
    """`legfoot qtm-emulator FILE --port 0 --rate 5` prints the port it listens on; the SDK
    streams from it; SIGTERM stops it with exit status 0 and a summary line."""
    import os
    import signal
    import subprocess
    import sys
    proc = subprocess.Popen([sys.executable, "-m", "legfoot_ros.cli", "qtm-emulator", str(SYNTHETIC), "--port", "0",
                             "--rate", "5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=str(ROOT), env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        first = proc.stdout.readline()
        second = proc.stdout.readline()
        assert "22 of 22 labels" in first, first
        port = int(second.split("127.0.0.1:")[1].split()[0])

        async def main():
            conn = await connect(port)
            packets = await stream(conn, 3)
            conn.disconnect()
            return [p.framenumber for p in packets]
        assert run(main()) == [1, 2, 3]
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "stopped: 1 connections" in out


# ---------------------------------------------------------------------------- bounds (issue #15)
def _recv_packet(s: socket.socket) -> tuple[int, bytes]:
    head = b""
    while len(head) < 8:
        chunk = s.recv(8 - len(head))
        assert chunk, "closed before a packet"
        head += chunk
    size, ptype = struct.unpack("<II", head)
    body = b""
    while len(body) < size - 8:
        body += s.recv(size - 8 - len(body))
    return ptype, body


def test_a_connection_holds_a_bounded_partial_packet_and_the_connections_are_bounded(synthetic):
    """A client announcing a 1 MiB packet (more than the 64 KiB a command can need) gets an Error
    naming the size and is closed instead of having the megabyte buffered; with max_clients 3 a
    fourth connection gets an Error saying so and is closed, while the three are served; both
    are counted in the emulator's stats."""
    with QtmEmulator(synthetic, max_clients=3) as emu:
        s = socket.create_connection(("127.0.0.1", emu.port), timeout=3)
        _recv_packet(s)  # welcome
        s.sendall(struct.pack("<II", 1 << 20, 1) + b"x" * 1000)
        ptype, body = _recv_packet(s)
        assert ptype == 0 and b"Malformed packet" in body and str(1 << 20).encode() in body
        assert s.recv(100) == b""
        s.close()
        held = [socket.create_connection(("127.0.0.1", emu.port), timeout=3) for _ in range(3)]
        for h in held:
            assert _recv_packet(h)[0] == 1  # welcome
        extra = socket.create_connection(("127.0.0.1", emu.port), timeout=3)
        ptype, body = _recv_packet(extra)
        assert ptype == 0 and b"Too many connections" in body and b"at most 3" in body
        assert extra.recv(100) == b""
        extra.close()
        cmd = b"QTMVersion\0"
        held[0].sendall(struct.pack("<II", 8 + len(cmd), 1) + cmd)
        assert _recv_packet(held[0])[0] == 1
        for h in held:
            h.close()
        assert emu.stats["refused_connections"] == 1 and emu.stats["malformed_packets"] == 1


def test_retime_serves_the_trial_as_a_faster_capture(synthetic):
    """``retime`` at rate 2: the parameters say twice the camera and plate rates, the frames come
    in real time at that rate with timestamps of that rate (frame k at k / (2 x 100 Hz)), and every
    frame keeps its markers and its force samples (the same packets, retimed)."""
    async def go():
        emu = QtmEmulator(synthetic, rate_scale=2.0, retime=True)
        port = emu.start()
        try:
            root = ET.fromstring(emu.parameters_xml(("general", "force")))
            conn = await connect(port)
            t0 = time.monotonic()
            got = await stream(conn, 40)
            wall = time.monotonic() - t0
            conn.disconnect()
        finally:
            emu.stop()
        return root, got, wall

    root, got, wall = run(go())
    rate = synthetic.markers.rate_hz
    assert float(root.find("General/Frequency").text) == 2 * rate
    assert [float(p.text) for p in root.iter("Frequency")][1:] == [2 * pl.rate_hz for pl in synthetic.plates]
    ts = np.array([p.timestamp for p in got], dtype=float)
    np.testing.assert_allclose(np.diff(ts), 1e6 / (2 * rate), atol=1.0)   # µs: the 200 Hz capture's
    assert wall < 40 / rate  # 40 frames in less than their 0.4 s at the file's rate (0.2 s at 200 Hz)
    assert [p.framenumber for p in got] == list(range(1, 41))
    xyz = np.array([[tuple(m) for m in p.get_3d_markers()[1]] for p in got])
    np.testing.assert_allclose(xyz, synthetic.markers.positions_m[:40] * 1e3, rtol=2e-7, atol=1e-6, equal_nan=True)
    per_frame = [sum(len(pl) for _, pl in p.get_force()[1]) for p in got]
    assert per_frame[1:] == [sum(int(round(pl.rate_hz / rate)) for pl in synthetic.plates)] * 39
