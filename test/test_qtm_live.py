"""The live QTM adapter (qtm_live, on the qtm-rt SDK) against the in-process emulator.

Reference values come from read_trial of the same file (markers in m, plates as ground-on-foot
force, COP and free moment in the lab frame): what the adapter delivers from the stream must
equal what the file reader gives, to float32 rounding. Connection losses, restarts and label
changes are made with the emulator's hooks; the adapter must report them with the frame
numbers that the frames themselves show. 127.0.0.1 and ephemeral ports only.
"""

from __future__ import annotations

import asyncio
import socket
import struct
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("qtm_rt")

from legfoot_ros.qtm.emulator import QtmEmulator  # noqa: E402
from legfoot_ros.qtm.client import (ConnectFailed, Connected, ConnectionLost, FramesSkipped,  # noqa: E402
                                           LabelsChanged, LiveFrame, MeasurementRestarted, MeasurementStarted,
                                           MeasurementStopped, QtmConnectionError, QtmLiveClient, QtmLiveThread,
                                           QtmStatus, parse_parameters)
from legfoot_ros.files.trials import read_trial  # noqa: E402
from support import CHIBA03, qtm_commands, qtm_reply  # noqa: E402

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


def collect(thread: QtmLiveThread, until, timeout: float = 8.0) -> tuple[list[LiveFrame], list[QtmStatus]]:
    """Frames and statuses from the thread wrapper until ``until(frames, statuses)`` or timeout."""
    frames: list[LiveFrame] = []
    statuses: list[QtmStatus] = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        f = thread.get(0.05)
        if f is not None:
            frames.append(f)
        statuses += thread.statuses()
        if until(frames, statuses):
            break
    statuses += thread.statuses()
    return frames, statuses


def of(statuses, kind):
    return [s for s in statuses if isinstance(s, kind)]


def assert_frames_equal_trial(frames: list[LiveFrame], trial, first_index: int = 0) -> None:
    """Markers, timestamps and every plate sample of ``frames`` equal the Trial's (read_trial)."""
    rate = trial.markers.rate_hz
    idx = np.array([first_index + f.frame_number - frames[0].frame_number for f in frames])
    np.testing.assert_allclose([f.timestamp_s for f in frames], idx / rate, atol=1e-6)
    pos = np.array([f.positions_m for f in frames])
    ref = trial.markers.positions_m[idx]
    np.testing.assert_array_equal(np.isnan(pos), np.isnan(ref))
    np.testing.assert_allclose(pos, ref, rtol=2e-7, atol=1e-9, equal_nan=True)
    assert frames[0].labels == tuple(trial.markers.labels)
    for k, plate in enumerate(trial.plates):
        force = np.concatenate([f.plates[k].force_n for f in frames])
        cop = np.concatenate([f.plates[k].cop_m for f in frames])
        free = np.concatenate([f.plates[k].free_moment_nm for f in frames])
        times = np.concatenate([f.plates[k].time_s for f in frames])
        lo = int(np.searchsorted(plate.time_s, idx[0] / rate - 1e-9))
        sl = slice(lo, lo + len(force))
        assert len(force) == len(plate.force_n[sl]) > 0
        np.testing.assert_allclose(times, plate.time_s[sl], atol=1e-6)
        np.testing.assert_allclose(force, plate.force_n[sl], rtol=1e-6, atol=1e-4)
        np.testing.assert_array_equal(np.isnan(cop), np.isnan(plate.cop_m[sl]))
        np.testing.assert_allclose(cop, plate.cop_m[sl], rtol=1e-6, atol=1e-6, equal_nan=True)
        np.testing.assert_allclose(free, plate.free_moment_nm[sl], rtol=1e-5, atol=1e-4)


# ---------------------------------------------------------------------------- values
def test_every_frame_in_order_equals_read_trial_c3d(c3d_trial):
    """The whole C3D trial through emulator and adapter (plate axes, QTM's default): every
    frame 1..552 in order, none skipped, timestamps = index / 150 Hz, markers in m equal to
    read_trial's (NaN where occluded), and every force sample of the 4 plates equals the
    Trial's force, COP and free moment (ground on foot, lab frame)."""
    n = len(c3d_trial.markers.time_s)
    with QtmEmulator(c3d_trial, rate_scale=8.0) as emu, QtmLiveThread("127.0.0.1", emu.port, queue_size=n) as th:
        frames, statuses = collect(th, lambda fr, st: len(fr) >= n)
        params = th.parameters
    assert [f.frame_number for f in frames] == list(range(1, n + 1))
    assert all(f.skipped_before == 0 for f in frames)
    assert_frames_equal_trial(frames, c3d_trial)
    assert params.camera_rate_hz == c3d_trial.markers.rate_hz
    assert params.force_rates_hz == tuple(p.rate_hz for p in c3d_trial.plates)
    for setup, plate in zip(params.plates, c3d_trial.plates):
        np.testing.assert_allclose(setup.corners_m, plate.corners_m, atol=1e-8)
    assert of(statuses, Connected) and of(statuses, MeasurementStarted)
    assert not of(statuses, FramesSkipped) and not of(statuses, MeasurementRestarted)


def test_synthetic_sample_in_lab_axes_async_api(synthetic):
    """The async API (QtmLiveClient.run with callbacks) on the bundled synthetic sample, the
    force data in lab axes: every frame equals read_trial's, the end of the measurement is
    reported (MeasurementStopped after the last frame)."""
    n = len(synthetic.markers.time_s)
    with QtmEmulator(synthetic, rate_scale=8.0, force_coordinates="lab") as emu:
        client = QtmLiveClient("127.0.0.1", emu.port, force_coordinates="lab")
        frames: list[LiveFrame] = []
        statuses: list[QtmStatus] = []

        def on_status(s):
            statuses.append(s)
            if isinstance(s, MeasurementStopped):
                client.stop()

        asyncio.run(asyncio.wait_for(client.run(frames.append, on_status), 15))
    assert [f.frame_number for f in frames] == list(range(1, n + 1))
    assert_frames_equal_trial(frames, synthetic)
    assert of(statuses, MeasurementStopped)[0].last_frame_number == n


# ---------------------------------------------------------------------------- connection loss
def test_connection_drop_reconnects_and_counts_the_gap(synthetic):
    """The emulator cuts the connection mid-stream and refuses connections for 0.3 s while the
    measurement goes on: the adapter reports ConnectionLost, failed attempts with growing
    backoff delays, a second Connected, and FramesSkipped whose count equals the gap in the
    frame numbers of the frames delivered on both sides of it; the frames after it still equal
    the file's."""
    with QtmEmulator(synthetic, rate_scale=2.0) as emu, \
            QtmLiveThread("127.0.0.1", emu.port, queue_size=1000, backoff_initial_s=0.02, backoff_max_s=0.1) as th:
        before, st1 = collect(th, lambda fr, st: len(fr) >= 20)
        emu.drop_clients(refuse_s=0.3)
        after, st2 = collect(th, lambda fr, st: any(f.session == 2 for f in fr) and len(fr) >= 30)
    statuses = st1 + st2
    frames = before + after
    lost = of(statuses, ConnectionLost)
    assert len(lost) == 1
    fails = of(statuses, ConnectFailed)
    assert len(fails) >= 2
    delays = [s.retry_in_s for s in fails]
    assert delays == sorted(delays) and delays[0] == pytest.approx(0.02) and max(delays) <= 0.1
    assert len(of(statuses, Connected)) == 2
    i = next(k for k, f in enumerate(frames) if f.session == 2)
    gap = frames[i].frame_number - frames[i - 1].frame_number - 1
    assert gap > 0
    skipped = of(statuses, FramesSkipped)
    assert len(skipped) == 1 and skipped[0].count == gap and skipped[0].during_reconnect
    assert frames[i].skipped_before == gap and th.stats.frames_skipped == gap
    assert lost[0].last_frame_number == frames[i - 1].frame_number
    assert [f.frame_number for f in frames[i:]] == list(range(frames[i].frame_number,
                                                             frames[i].frame_number + len(frames) - i))
    assert_frames_equal_trial(frames[i:], synthetic, first_index=frames[i].frame_number - 1)


def test_gives_up_after_max_attempts():
    """Nothing listening: max_attempts=3 failures in a row end run() with QtmConnectionError
    naming the address and the attempts; the delays between them double from the initial one."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    client = QtmLiveClient("127.0.0.1", port, backoff_initial_s=0.01, backoff_max_s=1.0, max_attempts=3)
    statuses: list[QtmStatus] = []
    with pytest.raises(QtmConnectionError) as err:
        asyncio.run(asyncio.wait_for(client.run(lambda f: None, statuses.append), 10))
    assert f"127.0.0.1:{port}" in str(err.value) and "3 attempts" in str(err.value)
    fails = of(statuses, ConnectFailed)
    assert [s.retry_in_s for s in fails] == [0.01, 0.02, None]


# ---------------------------------------------------------------------------- restarts and labels
def test_measurement_restart_with_events_and_label_change(synthetic):
    """restart_measurement with 5 labels fewer: the adapter reports MeasurementRestarted
    (cause: QTM's start event) and LabelsChanged naming the removed labels; the frames after
    it start again at frame 1 with the new labels and their positions equal the file's."""
    keep = synthetic.markers.labels[5:]
    removed = tuple(synthetic.markers.labels[:5])
    with QtmEmulator(synthetic, rate_scale=4.0) as emu, QtmLiveThread("127.0.0.1", emu.port, queue_size=1000) as th:
        before, st1 = collect(th, lambda fr, st: len(fr) >= 10)
        emu.restart_measurement(labels=keep)
        after, st2 = collect(th, lambda fr, st: any(f.measurement == 2 for f in fr) and len(fr) >= 20)
    statuses = st1 + st2
    restarted = of(statuses, MeasurementRestarted)
    assert len(restarted) == 1 and "Started" in restarted[0].cause
    changed = of(statuses, LabelsChanged)
    assert len(changed) == 1 and changed[0].removed == removed and changed[0].new == tuple(keep)
    new = [f for f in before + after if f.measurement == 2]
    assert new[0].frame_number == 1 and restarted[0].first_frame == 1
    assert all(f.labels == tuple(keep) for f in new)
    cols = [synthetic.markers.labels.index(lab) for lab in keep]
    ref = synthetic.markers.positions_m[[f.frame_number - 1 for f in new]][:, cols]
    np.testing.assert_allclose(np.array([f.positions_m for f in new]), ref, rtol=2e-7, atol=1e-9, equal_nan=True)
    assert not of(statuses, FramesSkipped)


def test_restart_without_events_is_seen_from_the_frame_numbers(synthetic):
    """A restart that QTM does not announce (no events), with 2 labels fewer: the frame numbers
    going back are reported as a restart, and the 3D component's marker count no longer
    matching the parameters makes the adapter read them again and report the label change."""
    keep = synthetic.markers.labels[:-2]
    with QtmEmulator(synthetic, rate_scale=4.0) as emu, QtmLiveThread("127.0.0.1", emu.port, queue_size=1000) as th:
        before, st1 = collect(th, lambda fr, st: len(fr) >= 10)
        emu.restart_measurement(labels=keep, events=False)
        after, st2 = collect(th, lambda fr, st: any(f.measurement == 2 for f in fr) and len(fr) >= 20)
    statuses = st1 + st2
    restarted = of(statuses, MeasurementRestarted)
    assert len(restarted) == 1 and "went back" in restarted[0].cause
    assert restarted[0].previous_frame == max(f.frame_number for f in before + after if f.measurement == 1)
    changed = of(statuses, LabelsChanged)
    assert len(changed) == 1 and changed[0].removed == tuple(synthetic.markers.labels[-2:])
    assert all(f.labels == tuple(keep) for f in before + after if f.measurement == 2)


# ---------------------------------------------------------------------------- queue policy
def test_bounded_queue_drops_the_oldest_and_counts(synthetic):
    """A consumer that does not read: a queue of 5 keeps the 5 newest frames; every other
    delivered frame is counted as dropped."""
    with QtmEmulator(synthetic, rate_scale=10.0) as emu, QtmLiveThread("127.0.0.1", emu.port, queue_size=5) as th:
        t0 = time.monotonic()
        while th.stats.frames_delivered < 60 and time.monotonic() - t0 < 8:
            time.sleep(0.02)
        th.client.stop()
        time.sleep(0.2)
        delivered = th.stats.frames_delivered
        frames = th.drain()
    assert len(frames) == 5 and th.stats.queue_dropped == delivered - 5
    assert [f.frame_number for f in frames] == list(range(delivered - 4, delivered + 1))


def test_parameters_with_y_up_are_rotated_like_the_readers():
    """AxisUpwards +Y: plate corners come out in the Z-up lab frame with the readers' rotation
    (lab x = QTM x, lab y = -QTM z, lab z = QTM y)."""
    xml = ("<QTM_Parameters_Ver_1.25><General><Frequency>100</Frequency></General><The_3D>"
           "<AxisUpwards>+Y</AxisUpwards><Labels>1</Labels><Label><Name>A</Name></Label></The_3D>"
           "<Force><Unit_Length>mm</Unit_Length><Unit_Force>N</Unit_Force><Plate><Force_Plate_Index>1"
           "</Force_Plate_Index><Frequency>1000</Frequency><Name>P</Name><Location>"
           "<Corner1><X>600</X><Y>0</Y><Z>400</Z></Corner1><Corner2><X>0</X><Y>0</Y><Z>400</Z></Corner2>"
           "<Corner3><X>0</X><Y>0</Y><Z>0</Z></Corner3><Corner4><X>600</X><Y>0</Y><Z>0</Z></Corner4>"
           "</Location></Plate></Force></QTM_Parameters_Ver_1.25>")
    p = parse_parameters(xml)
    assert p.labels == ("A",) and p.camera_rate_hz == 100.0
    np.testing.assert_allclose(p.plates[0].corners_m, [[0.6, -0.4, 0], [0, -0.4, 0], [0, 0, 0], [0.6, 0, 0]],
                               atol=1e-12)


def _silent_server(xml: str, answer_probe: bool):
    """A TCP server that answers the handshake and GetParameters like QTM, then sends no data;
    it answers GetState (with an Event) only if ``answer_probe``. Returns (port, stop)."""
    import struct
    import threading
    srv = socket.create_server(("127.0.0.1", 0))
    srv.settimeout(0.1)
    done = threading.Event()

    def serve():
        conns = []
        while not done.is_set():
            try:
                conn, _ = srv.accept()
            except socket.timeout:
                continue
            conns.append(conn)
            conn.settimeout(0.1)
            qtm_reply(conn, 1, "QTM RT Interface connected")
            buf = b""
            while not done.is_set():
                try:
                    chunk = conn.recv(4096)
                except socket.timeout:
                    continue
                except OSError:
                    break
                if not chunk:
                    break
                commands, buf = qtm_commands(buf + chunk, xml, conn)
                for cmd in commands:
                    if cmd.startswith("getstate") and answer_probe:
                        conn.sendall(struct.pack("<II", 9, 6) + bytes([1]))  # Event: Connected
        for c in conns:
            c.close()
        srv.close()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    return srv.getsockname()[1], lambda: (done.set(), t.join(2))


@pytest.mark.parametrize("answer_probe", [True, False])
def test_stalled_stream_is_probed(synthetic, answer_probe):
    """Connected but no data for stall_timeout_s: the adapter sends GetState; answered ->
    a Stalled status (the connection is kept); not answered -> ConnectionLost naming the
    silence, and a new connection attempt."""
    from legfoot_ros.qtm.client import Stalled
    xml = QtmEmulator(synthetic).parameters_xml()
    port, stop = _silent_server(xml, answer_probe)
    th = QtmLiveThread("127.0.0.1", port, stall_timeout_s=0.3, command_timeout_s=0.3, backoff_initial_s=0.05)
    try:
        th.start()
        want = Stalled if answer_probe else ConnectionLost
        _, statuses = collect(th, lambda fr, st: bool(of(st, want)) and (answer_probe or len(of(st, Connected)) >= 2),
                              timeout=6)
    finally:
        th.stop()
        stop()
    if answer_probe:
        assert of(statuses, Stalled) and not of(statuses, ConnectionLost)
    else:
        lost = of(statuses, ConnectionLost)
        assert lost and "no answer" in lost[0].reason and len(of(statuses, Connected)) >= 2


# ---------------------------------------------------------------------------- protocol faults (issue #15)
from legfoot_ros.qtm.emulator import FrameFault  # noqa: E402
from legfoot_ros.qtm.client import FrameDropped, ProtocolError, TimestampSteppedBack  # noqa: E402


def test_size_0_header_is_a_protocol_error_the_connection_is_dropped_and_retried(synthetic):
    """The emulator writes a header announcing 0 bytes before frame 20 (the SDK's receiver would
    loop on it forever): the client reports one ProtocolError naming the size, loses and
    re-opens the connection, and frames come again in a second session, without the process
    spinning (CPU time well below the wall time of the run)."""
    emu = QtmEmulator(synthetic, rate_scale=2.0)
    emu.faults[20] = FrameFault(raw_before=struct.pack("<II", 0, 1))  # a Command packet of size 0
    cpu0, t0 = time.process_time(), time.monotonic()
    with emu, QtmLiveThread("127.0.0.1", emu.port, queue_size=1000, backoff_initial_s=0.02) as th:
        frames, statuses = collect(th, lambda fr, st: any(f.session == 2 for f in fr) and len(fr) >= 40)
    cpu, wall = time.process_time() - cpu0, time.monotonic() - t0
    errors = of(statuses, ProtocolError)
    assert len(errors) == 1 and errors[0].dropped and "size 0" in errors[0].message
    assert th.stats.protocol_errors == 1 and th.stats.connection_losses == 1
    assert len(of(statuses, Connected)) == 2 and any(f.session == 2 for f in frames)
    assert max(f.frame_number for f in frames if f.session == 1) < 20
    assert cpu < 0.8 * wall, (cpu, wall)


def test_malformed_force_component_drops_that_frame_with_one_line_and_no_traceback(synthetic, capfd):
    """Frame 15's Force component announces 3 plates more than it carries: that frame is dropped
    and counted (packets_malformed 1, one ProtocolError that keeps the connection), frame 16
    follows on the same connection, and nothing (no SDK or asyncio traceback) reaches stderr."""
    emu = QtmEmulator(synthetic, rate_scale=4.0)
    emu.faults[15] = FrameFault(corrupt_force=True)
    with emu, QtmLiveThread("127.0.0.1", emu.port, queue_size=1000) as th:
        frames, statuses = collect(th, lambda fr, st: len(fr) >= 30)
    numbers = [f.frame_number for f in frames]
    assert 15 not in numbers and 14 in numbers and 16 in numbers
    errors = of(statuses, ProtocolError)
    assert len(errors) == 1 and not errors[0].dropped and "frame 15" in errors[0].message
    assert th.stats.packets_malformed == 1 and th.stats.protocol_errors == 0 and th.stats.internal_errors == 0
    assert th.stats.connections == 1 and not of(statuses, ConnectionLost)
    err = capfd.readouterr().err
    assert "Traceback" not in err and "data_received" not in err, err


def test_duplicate_frame_numbers_are_dropped_and_counted_not_restarts(synthetic):
    """Frame 20 is sent three times: the two copies are dropped (duplicates 2, FrameDropped
    'duplicate'), the frames delivered are 1, 2, 3 ... without a gap, and no restart or skip
    is reported."""
    emu = QtmEmulator(synthetic, rate_scale=4.0)
    emu.faults[20] = FrameFault(repeat=2)
    with emu, QtmLiveThread("127.0.0.1", emu.port, queue_size=1000) as th:
        frames, statuses = collect(th, lambda fr, st: len(fr) >= 40)
    numbers = [f.frame_number for f in frames]
    assert numbers == list(range(1, len(numbers) + 1))
    dropped = of(statuses, FrameDropped)
    assert [(d.cause, d.frame_number) for d in dropped] == [("duplicate", 20)] * 2
    assert th.stats.duplicates == 2 and th.stats.restarts == 0 and th.stats.frames_skipped == 0
    assert not of(statuses, MeasurementRestarted) and not of(statuses, FramesSkipped)
    assert all(f.measurement == 1 for f in frames)


def test_a_single_frame_number_stepping_back_is_a_stray_not_a_restart(synthetic):
    """Frame 30 carries frame number 5 (a stray): it is dropped (stepped_back 1), the numbering
    goes on at 31 in the same measurement, and the one real frame missing (30) is counted as
    skipped; no restart."""
    emu = QtmEmulator(synthetic, rate_scale=4.0)
    emu.faults[30] = FrameFault(frame_number=5)
    with emu, QtmLiveThread("127.0.0.1", emu.port, queue_size=1000) as th:
        frames, statuses = collect(th, lambda fr, st: len(fr) >= 50)
    numbers = [f.frame_number for f in frames]
    assert numbers == [n for n in range(1, len(numbers) + 2) if n != 30]
    dropped = of(statuses, FrameDropped)
    assert [(d.cause, d.frame_number, d.previous_frame) for d in dropped] == [("stepped_back", 5, 29)]
    assert th.stats.stepped_back == 1 and th.stats.restarts == 0 and th.stats.frames_skipped == 1
    assert not of(statuses, MeasurementRestarted) and all(f.measurement == 1 for f in frames)


def test_a_real_restart_without_events_counts_one_restart_and_keeps_its_first_frame(synthetic):
    """The measurement restarts without QTM's events (frame numbers start again at 1 and go on):
    one restart, no stray, no duplicate, and measurement 2 delivers frames 1, 2, 3 ... from its
    first frame on."""
    with QtmEmulator(synthetic, rate_scale=4.0) as emu, QtmLiveThread("127.0.0.1", emu.port, queue_size=1000) as th:
        before, st1 = collect(th, lambda fr, st: len(fr) >= 20)
        emu.restart_measurement(events=False)
        after, st2 = collect(th, lambda fr, st: sum(f.measurement == 2 for f in fr) >= 20)
    statuses = st1 + st2
    second = [f.frame_number for f in before + after if f.measurement == 2]
    assert second == list(range(1, len(second) + 1))
    assert th.stats.restarts == 1 and len(of(statuses, MeasurementRestarted)) == 1
    assert th.stats.stepped_back == 0 and th.stats.duplicates == 0 and not of(statuses, FrameDropped)


def test_timestamp_stepping_back_while_frame_numbers_advance_is_counted_and_delivered(synthetic):
    """From frame 40 on QTM's timestamps are 1 s earlier while the frame numbers go on: every
    frame is delivered with QTM's own timestamp, the step is counted once (timestamps_back 1,
    one TimestampSteppedBack naming frame 40), and it is neither a restart nor a drop."""
    emu = QtmEmulator(synthetic, rate_scale=4.0)
    emu.faults[40] = FrameFault(timestamp_step_us=-1_000_000)
    with emu, QtmLiveThread("127.0.0.1", emu.port, queue_size=1000) as th:
        frames, statuses = collect(th, lambda fr, st: len(fr) >= 60)
    numbers = [f.frame_number for f in frames]
    assert numbers == list(range(1, len(numbers) + 1))
    ts = np.array([f.timestamp_s for f in frames])
    rate = synthetic.markers.rate_hz
    np.testing.assert_allclose(ts, (np.array(numbers) - 1) / rate - np.where(np.array(numbers) >= 40, 1.0, 0.0),
                               atol=1e-6)
    steps = of(statuses, TimestampSteppedBack)
    assert len(steps) == 1 and steps[0].frame_number == 40 and th.stats.timestamps_back == 1
    assert th.stats.restarts == 0 and th.stats.duplicates == th.stats.stepped_back == 0


def test_fetch_parameters_from_a_server_sending_a_size_0_header_fails_at_once(synthetic):
    """A server that answers the connection with a Command header announcing 0 bytes (the SDK's
    receiver would spin on it): the one-shot parameter probe of ``legfoot live`` raises
    QtmConnectionError naming the size within its timeout instead of hanging."""
    import socket as _socket
    import threading

    from legfoot_ros.qtm.client import fetch_parameters

    server = _socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]

    def serve() -> None:
        conn, _ = server.accept()
        conn.sendall(struct.pack("<II", 0, 1))
        time.sleep(5)
        conn.close()

    threading.Thread(target=serve, daemon=True).start()
    result: list = []

    def probe() -> None:
        try:
            fetch_parameters("127.0.0.1", port, timeout_s=1.0)
        except QtmConnectionError as exc:
            result.append(exc)

    t = threading.Thread(target=probe, daemon=True)
    t.start()
    t.join(6.0)
    server.close()
    assert not t.is_alive(), "fetch_parameters hangs on a size-0 header"
    assert result and "size 0" in str(result[0]), result
