"""Holding the CPUs' wake-up latency (``run.cpu_latency``, ``--cpu-latency-us``): the
request is written as the kernel's PM QoS interface expects (one native int32, µs), held while
the file is open and withdrawn on release; a device that is missing or cannot be written is a
named error before any node starts; on a kernel where this process may write the real device,
the kernel's bound follows the request and returns to its former value after release."""

from __future__ import annotations

import os
import struct
from pathlib import Path

import pytest

from legfoot_ros.run import cpu_latency
from legfoot_ros.run.cpu_latency import CpuLatencyError, CpuLatencyHold, current_bound_us

ROOT = Path(__file__).resolve().parents[1]


def _open_fds_on(path: Path) -> int:
    n = 0
    for fd in os.listdir("/proc/self/fd"):
        try:
            if os.readlink(f"/proc/self/fd/{fd}") == str(path):
                n += 1
        except OSError:
            pass
    return n


def test_the_request_is_one_native_int32_held_until_release(tmp_path):
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    hold = CpuLatencyHold(7, device=device)
    assert not hold.held and _open_fds_on(device) == 0
    with hold:
        assert hold.held and _open_fds_on(device) == 1
        assert device.read_bytes() == struct.pack("=i", 7)
        assert current_bound_us(device) == 7
        hold.acquire()  # a second acquire keeps the one request
        assert _open_fds_on(device) == 1
    assert not hold.held and _open_fds_on(device) == 0
    with pytest.raises(RuntimeError):
        with CpuLatencyHold(0, device=device):
            raise RuntimeError("the graph failed")
    assert _open_fds_on(device) == 0  # released on the way out of a failure too


@pytest.mark.parametrize("value", [-1, 1.5, True, "0", 2**31])
def test_a_bound_that_is_not_whole_microseconds_is_refused(value):
    with pytest.raises(CpuLatencyError, match="expected a whole number of microseconds >= 0"):
        CpuLatencyHold(value)


def test_a_missing_or_unwritable_device_is_an_error_naming_it(tmp_path):
    with pytest.raises(CpuLatencyError, match=f"{tmp_path / 'absent'}: no such device"):
        CpuLatencyHold(0, device=tmp_path / "absent").acquire()
    with pytest.raises(CpuLatencyError, match=f"{tmp_path}: cannot open for writing"):
        CpuLatencyHold(0, device=tmp_path).acquire()  # a directory
    short = tmp_path / "short"
    short.write_bytes(b"\x00\x01")
    with pytest.raises(CpuLatencyError, match="expected a 4-byte value, got 2 bytes"):
        current_bound_us(short)


real_device = pytest.mark.skipif(not os.access(cpu_latency.DEVICE, os.W_OK),
                                 reason=f"{cpu_latency.DEVICE} is not writable here")


@real_device
def test_the_kernel_bound_follows_the_request_and_comes_back():
    before = current_bound_us()
    with CpuLatencyHold(0):
        assert current_bound_us() == 0  # the smallest request of all processes: ours
    assert current_bound_us() == before


def test_replay_with_a_refused_request_stops_before_any_node_starts(tmp_path, monkeypatch, capsys):
    from legfoot_ros.cli import main
    monkeypatch.setattr(cpu_latency, "DEVICE", tmp_path / "no_cpu_dma_latency")
    out = tmp_path / "replay"
    status = main(["replay", str(ROOT / "bags" / "synthetic_walk"), "--markers", "legfoot_synthetic",
                   "--static", str(ROOT / "bags" / "synthetic_static.tsv"), "--out", str(out),
                   "--cpu-latency-us", "0"])
    assert status == 1
    assert f"{tmp_path / 'no_cpu_dma_latency'}: no such device" in capsys.readouterr().err
    assert not out.exists()  # nothing calibrated, no node started


@pytest.mark.parametrize("command", ["replay", "live"])
def test_a_negative_bound_is_a_usage_error(command, capsys):
    from legfoot_ros.cli import main
    extra = ["--qtm", "127.0.0.1"] if command == "live" else ["x.tsv"]
    assert main([command, *extra, "--markers", "m", "--static", "s", "--out", "o", "--cpu-latency-us", "-3"]) == 2
    assert "--cpu-latency-us: expected microseconds >= 0, got -3" in capsys.readouterr().err
