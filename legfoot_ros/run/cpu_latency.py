"""Holding the CPUs out of their idle states while the graph runs (Linux PM QoS).

An idle CPU that halts takes time to wake when a message arrives; on a virtual machine the
halt is an exit to the host, and a node graph at 100 Hz (idle 80 % of the time) then spends
about a third of its latency waking up. Linux lets a process ask for a bound on that wake-up
latency through ``/dev/cpu_dma_latency``: while the file is held open with a value written to
it, no CPU enters an idle state whose exit latency exceeds that many microseconds (0: the CPUs
poll instead of halting). Closing the file withdraws the request. This is what cyclictest and
tuned's ``latency-performance`` profile do. The cost is power (and, on a VM, the host sees the
vCPUs busy); the graph's own CPU time does not change.

Writing the file needs root or a udev rule granting write access, e.g.
``KERNEL=="cpu_dma_latency", GROUP="realtime", MODE="0660"``.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from types import TracebackType

from legfoot_ros.core.errors import LegfootError

DEVICE = Path("/dev/cpu_dma_latency")
_S32 = struct.Struct("=i")


class CpuLatencyError(LegfootError):
    """A CPU wake-up latency bound could not be requested (names the file and why)."""


class CpuLatencyHold:
    """A request that no CPU sleeps deeper than ``max_us`` µs of wake-up latency, held from
    :meth:`acquire` (or ``with``) until :meth:`release`.

    ``device``: the PM QoS file (default :data:`DEVICE`, ``/dev/cpu_dma_latency``; another path
    for tests).
    """

    def __init__(self, max_us: int, *, device: Path | str | None = None) -> None:
        if isinstance(max_us, bool) or not isinstance(max_us, int) or not 0 <= max_us <= 2**31 - 1:
            raise CpuLatencyError(f"CPU wake-up latency: expected a whole number of microseconds >= 0, got {max_us!r}")
        self.max_us = max_us
        self.device = Path(DEVICE if device is None else device)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> CpuLatencyHold:
        """Open the device and write the bound; raises :class:`CpuLatencyError` when the kernel
        has no such device or this user may not write it."""
        if self._fd is not None:
            return self
        try:
            fd = os.open(self.device, os.O_WRONLY)
        except FileNotFoundError:
            raise CpuLatencyError(f"{self.device}: no such device (a Linux kernel with PM QoS is needed to bound "
                                  "the CPUs' wake-up latency)") from None
        except PermissionError:
            raise CpuLatencyError(f"{self.device}: no write access (root, or a udev rule giving this user write "
                                  "access, is needed to bound the CPUs' wake-up latency)") from None
        except OSError as exc:
            raise CpuLatencyError(f"{self.device}: cannot open for writing ({exc.strerror})") from exc
        try:
            os.write(fd, _S32.pack(self.max_us))
        except OSError as exc:
            os.close(fd)
            raise CpuLatencyError(f"{self.device}: writing {self.max_us} µs failed ({exc.strerror})") from exc
        self._fd = fd
        return self

    def release(self) -> None:
        """Withdraw the request (closing the file is what the kernel listens to)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> CpuLatencyHold:
        return self.acquire()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()


def current_bound_us(device: Path | str | None = None) -> int:
    """The bound the kernel applies now (the smallest request held by any process), µs."""
    device = DEVICE if device is None else device
    try:
        raw = Path(device).read_bytes()
    except OSError as exc:
        raise CpuLatencyError(f"{device}: cannot read the current bound ({exc.strerror})") from exc
    if len(raw) < _S32.size:
        raise CpuLatencyError(f"{device}: expected a 4-byte value, got {len(raw)} bytes")
    return _S32.unpack_from(raw)[0]
