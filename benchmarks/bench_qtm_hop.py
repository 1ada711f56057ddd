"""Latency of the live QTM hop: emulator send -> qtm_live frame delivered (issue #5).

Run:  .venv/bin/python benchmarks/bench_qtm_hop.py [--json] [--seconds S]

For each case (trial, camera rate) the emulator (``QtmEmulator``, in this process, its own
thread and asyncio loop) streams the trial over TCP on 127.0.0.1 and a ``QtmLiveThread``
(another thread and loop, the qtm-rt SDK) receives, decodes and converts every frame to SI
(markers m, plates ground-on-foot N / m / N·m, lab frame) and queues it; the main thread takes
it from the queue. Per frame, with ``time.perf_counter()`` (one clock, one process):

* ``packet_ms``: emulator wrote the frame -> the adapter starts handling its packet;
* ``delivered_ms``: emulator wrote the frame -> the consumer thread holds the converted frame.

Median and 99th percentile in ms after a 0.5 s warm-up; frames lost (queue drops, skipped
frame numbers) are counted. The three threads share the GIL, so these are upper bounds of
what separate processes (QTM on another machine) would add on the client side.
Cases: the bundled synthetic walk (22 markers, 2 plates at 1000 Hz) at 100 Hz and 300 Hz (3x
real time), and the shared Chiba C3D (216 markers, 4 plates at 1500 Hz) at 100 Hz and 300 Hz
when present.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from legfoot_ros.qtm.emulator import QtmEmulator
from legfoot_ros.qtm.client import QtmLiveThread
from legfoot_ros.files.trials import read_trial

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "bags" / "synthetic_walk.tsv"
C3D = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"
WARMUP_S = 0.5


def measure(trial, name: str, camera_hz: float, seconds: float) -> dict:
    """Stream ``trial`` at ``camera_hz`` frames per wall second for ``seconds``."""
    scale = camera_hz / trial.markers.rate_hz
    sent: dict[int, float] = {}
    emu = QtmEmulator(trial, rate_scale=scale, loop=True)
    emu.on_frame_sent = lambda fn, t: sent.__setitem__(fn, t)
    port = emu.start()
    th = QtmLiveThread("127.0.0.1", port, queue_size=4096).start()
    packet, delivered = [], []
    t_end = time.perf_counter() + WARMUP_S + seconds
    t_warm = time.perf_counter() + WARMUP_S
    frames = 0
    try:
        while time.perf_counter() < t_end:
            f = th.get(0.1)
            if f is None:
                continue
            now = time.perf_counter()
            frames += 1
            t_sent = sent.get(f.frame_number)
            if t_sent is None or now < t_warm:
                continue
            packet.append(f.received_s - t_sent)
            delivered.append(now - t_sent)
    finally:
        th.stop()
        emu.stop()
    p = np.array(packet) * 1e3
    d = np.array(delivered) * 1e3
    return {"case": name, "camera_hz": camera_hz, "markers": len(trial.markers.labels), "plates": len(trial.plates),
            "force_samples_per_frame": [round(pl.rate_hz / trial.markers.rate_hz) for pl in trial.plates],
            "frames_measured": int(len(d)), "frames_received": frames,
            "packet_ms_median": float(np.median(p)), "packet_ms_p99": float(np.percentile(p, 99)),
            "delivered_ms_median": float(np.median(d)), "delivered_ms_p99": float(np.percentile(d, 99)),
            "delivered_ms_max": float(d.max()),
            "frames_skipped": th.stats.frames_skipped, "queue_dropped": th.stats.queue_dropped}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--seconds", type=float, default=5.0, help="measured seconds per case (default 5)")
    args = ap.parse_args()
    cases = [(read_trial(SYNTHETIC), "synthetic_walk.tsv")]
    if C3D.is_file():
        cases.append((read_trial(C3D), C3D.name))
    results = [measure(trial, name, hz, args.seconds) for trial, name in cases for hz in (100.0, 300.0)]
    out = {"benchmark": "qtm_hop", "python": sys.version.split()[0], "machine": platform.machine(),
           "processor": platform.processor() or None, "seconds_per_case": args.seconds, "results": results}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print("QTM RT hop on 127.0.0.1: emulator wrote the frame -> adapter (packet) / consumer (delivered), ms")
    print(f"  {'case':<28} {'Hz':>5} {'mk':>4} {'pl':>3} {'frames':>7} {'packet med/p99':>16} "
          f"{'delivered med/p99':>19} {'max':>7} {'lost':>5}")
    for r in results:
        print(f"  {r['case']:<28} {r['camera_hz']:5.0f} {r['markers']:4d} {r['plates']:3d} {r['frames_measured']:7d} "
              f"{r['packet_ms_median']:7.3f}/{r['packet_ms_p99']:<8.3f} {r['delivered_ms_median']:8.3f}/"
              f"{r['delivered_ms_p99']:<9.3f} {r['delivered_ms_max']:7.2f} {r['frames_skipped'] + r['queue_dropped']:5d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
