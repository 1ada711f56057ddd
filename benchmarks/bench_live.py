"""Latency of the live graph (issue #5): QTM emulator send -> joint state published, on demand.

For each camera rate it makes a synthetic walking trial (``legfoot synth``: markers at that rate,
plates at 1000 Hz), serves it in real time from the in-process QTM emulator (RT protocol over TCP
on 127.0.0.1) and runs ``legfoot live`` on it (qtm source, filter ``fixed_lag``, dynamics,
recorder; separate processes on Fast DDS, this machine only) until the emulator has sent its
last frame, then SIGINT.

Clocks: the emulator's ``on_frame_sent`` hook gives ``time.perf_counter()`` just before a frame is
written to the socket; on Linux that is ``clock_gettime(CLOCK_MONOTONIC)`` (checked at start), the
clock of ``time.monotonic_ns`` that the nodes' timing marks use (``nodes._timing``), shared by all
processes of the machine, so perf_counter s * 1e9 is comparable with the marks. Frames are joined
on their stamps: the source stamps frame g with ``--stamp-origin`` + g / rate (QTM's timestamp).

Figures (ms, median and p99 over the frames):

* wire -> joint state (*processing*): the send of the newest frame a joint state needed (its
  frame + the filter's lag + 1 for the central differences) to the joint state's publish: what
  the live path adds (TCP, qtm-rt decoding, the source, DDS, filter, dynamics);
* end to end: the send of the joint state's own frame to its publish (lags included);
* QTM hop: the send of a frame to the source's publish of its marker cloud; wire -> filter: the
  send of the newest frame the filtered frame needed to the filter's publish.

    .venv/bin/python benchmarks/bench_live.py                  # 100 and 300 Hz, 10 s each
    .venv/bin/python benchmarks/bench_live.py --rates 300 --seconds 20 --json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
LEGFOOT = [sys.executable, "-m", "legfoot_ros.cli"]
ORIGIN_S = 1_700_000_000
"""Stamp origin (epoch s) given to the source, so that stamp - origin is QTM's timestamp."""


class BenchError(RuntimeError):
    """A run did not give what the benchmark needs (says what was expected and what came)."""


def _check_clocks() -> None:
    info = time.get_clock_info("perf_counter")
    if "CLOCK_MONOTONIC" not in info.implementation:
        raise BenchError(f"perf_counter: expected clock_gettime(CLOCK_MONOTONIC) (shared with monotonic_ns), "
                         f"got {info.implementation}")


def _marks(logs: Path, stage: str) -> np.ndarray:
    from legfoot_ros.nodes._timing import load_marks
    parts = [m for m in (load_marks(f) for f in sorted(logs.glob(f"{stage}_timing*.npy"))) if m is not None]
    if not parts:
        raise BenchError(f"{logs}: expected timing marks of the {stage} node, got none")
    return np.concatenate(parts)


def run(rate_hz: int, seconds: float, lag_ms: float, work: Path, cpu_latency_us: int | None = None) -> dict:
    from legfoot_ros.qtm.emulator import FIRST_FRAME_NUMBER, QtmEmulator
    from legfoot_ros.nodes._timing import stage_latency

    cycles = max(3, math.ceil(seconds / 1.1))
    trial = work / f"synth_{rate_hz}_{cycles}"
    if not (trial / "synthetic_walk.tsv").exists():
        subprocess.run([*LEGFOOT, "synth", "--out", str(trial), "--cycles", str(cycles), "--rate", str(rate_hz)],
                       check=True, stdout=subprocess.DEVNULL)
    lag = max(1, round(lag_ms * 1e-3 * rate_hz))
    out = work / f"live_{rate_hz}"
    sent: dict[int, float] = {}
    emu = QtmEmulator.from_file(trial / "synthetic_walk.tsv")
    emu.on_frame_sent = lambda fn, t: sent.__setitem__(fn, t)
    port = emu.start()
    cmd = [*LEGFOOT, "live", "--qtm", f"127.0.0.1:{port}", "--markers",
           str(ROOT / "config" / "markers" / "legfoot_synthetic.yaml"), "--static", str(trial / "synthetic_static.tsv"),
           "--out", str(out), "--lag", str(lag), "--no-rrd", "--stamp-origin", str(ORIGIN_S)]
    if cpu_latency_us is not None:
        cmd += ["--cpu-latency-us", str(cpu_latency_us)]
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "live.log", "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        try:
            end = time.monotonic() + seconds * 3 + 120
            while (not sent or emu.running) and proc.poll() is None and time.monotonic() < end:
                time.sleep(0.05)
            time.sleep(1.0)
            if proc.poll() is not None:
                raise BenchError(f"legfoot live: expected it to run until SIGINT, got exit {proc.returncode}; "
                                 f"see {out / 'live.log'}")
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=90)
        finally:
            if proc.poll() is None:
                proc.kill()
            emu.stop()
    doc = json.loads((out / "summary.json").read_text())
    logs = out / "logs"
    period_us = 1e6 / rate_hz
    origin_ns = ORIGIN_S * 1_000_000_000

    def stamp_of(fn: int) -> int:  # what the source stamps frame fn with (QTM timestamp in µs, as sent)
        return origin_ns + int(round((fn - FIRST_FRAME_NUMBER) * period_us)) * 1000

    wire = np.array([(stamp_of(fn), stamp_of(fn), int(round(t * 1e9))) for fn, t in sorted(sent.items())],
                    dtype=np.int64)
    np.save(logs / "wire_timing.npy", wire)  # the emulator's send marks, for a closer look
    source, filt, dyn = _marks(logs, "source"), _marks(logs, "filter"), _marks(logs, "dynamics")
    # the last lag + 1 frames come out only when the source says done (at SIGINT): not streaming figures
    dyn = dyn[dyn[:, 0] <= stamp_of(max(sent) - lag - 1)]
    lat = stage_latency(wire, dyn)  # the dynamics node hears the source itself (its own filter stage)
    hop = stage_latency(wire, source)["end_to_end"]
    to_filter = stage_latency(wire, filt[filt[:, 0] <= stamp_of(max(sent) - lag - 1)])["processing"]
    src = doc["source_node"]
    return {"rate_hz": rate_hz, "seconds": round(cycles * 1.1, 1), "lag_frames": lag,
            "lag_ms": round(1e3 * lag / rate_hz, 1), "frames_sent": len(sent),
            "frames_source": src.get("marker_frames"), "frames_skipped": src.get("frames_skipped"),
            "frames_dynamics_out": doc["dynamics_node"].get("frames_out"),
            "frames_missing": doc["frames_missing"]["frames"],
            "wire_to_joint_state_ms": lat["processing"], "end_to_end_ms": lat["end_to_end"], "qtm_hop_ms": hop,
            "wire_to_filter_ms": to_filter,
            "graph_processing_ms": doc["latency_ms"].get("dynamics", {}).get("processing")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rates", type=int, nargs="+", default=[100, 300], help="camera rates, Hz")
    ap.add_argument("--seconds", type=float, default=10.0, help="trial length per rate, s (default 10)")
    ap.add_argument("--lag-ms", type=float, default=100.0, help="fixed_lag lag, ms (default 100)")
    ap.add_argument("--work", type=Path, default=None, help="working directory (default: a temporary one)")
    ap.add_argument("--cpu-latency-us", type=int, default=None, metavar="US",
                    help="legfoot live --cpu-latency-us US (hold the CPUs' wake-up latency; needs root)")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args()
    _check_clocks()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))
    work = args.work or Path(tempfile.mkdtemp(prefix="legfoot_bench_live_"))
    work.mkdir(parents=True, exist_ok=True)
    rows = [run(r, args.seconds, args.lag_ms, work, args.cpu_latency_us) for r in args.rates]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"live graph latency (QTM emulator -> legfoot live, fixed_lag {args.lag_ms:g} ms, recorder on; "
          f"{os.cpu_count()} CPUs; CPU wake-up latency "
          f"{'not bounded' if args.cpu_latency_us is None else f'held at {args.cpu_latency_us} us'})")
    print(f"{'rate':>6} {'sent':>6} {'out':>6} {'skip':>5} {'miss':>5} {'wire med':>9} {'wire p99':>9} "
          f"{'hop med':>8} {'hop p99':>8} {'filt med':>8} {'e2e med':>8} {'e2e p99':>8}")
    nan = float("nan")
    for r in rows:
        w, h, e, f = r["wire_to_joint_state_ms"], r["qtm_hop_ms"], r["end_to_end_ms"], r["wire_to_filter_ms"]
        print(f"{r['rate_hz']:>4}Hz {r['frames_sent']:>6} {r['frames_dynamics_out']:>6} {r['frames_skipped']:>5} "
              f"{r['frames_missing']:>5} {w.get('median_ms') or nan:>7.2f}ms {w.get('p99_ms') or nan:>7.2f}ms "
              f"{h.get('median_ms') or nan:>6.2f}ms {h.get('p99_ms') or nan:>6.2f}ms {f.get('median_ms') or nan:>6.2f}ms "
              f"{e.get('median_ms') or nan:>6.1f}ms {e.get('p99_ms') or nan:>6.1f}ms")
    print("wire: emulator send of the newest frame needed -> joint state publish (lags excluded); "
          "hop: send -> source publish; e2e: own frame's send -> joint state publish (lags included)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
