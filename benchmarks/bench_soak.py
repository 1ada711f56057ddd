"""Soak of the live graph (issue #15 point 5), on demand: ``legfoot live`` against the QTM
emulator for a long time, with the recorder, reporting frames lost, node restarts and each
node's memory slope.

A synthetic walk at ``--rate`` Hz (``legfoot synth``, 20 gait cycles) is served by the in-process
QTM emulator (RT protocol over TCP on 127.0.0.1) in real time, looped (frame numbers and
timestamps go on increasing), for ``--minutes``. ``legfoot live`` runs the qtm source, filter,
dynamics and recorder (separate processes, this machine only) and stops itself after the
duration (``--duration``). Every ``--every`` seconds each node's resident memory (``VmRSS``, pids
from ``DIR/logs/pids.json``) is sampled. Printed at the end:

* frames the emulator sent, the source published, joint states recorded, and the losses by cause
  (``legfoot_ros.run.losses``: the same rule as the live command's last lines and exit status);
* node restarts by the launcher;
* the seams (issue #23 point 3): passes of the trial, the dynamics (and filter) node's restarts at
  a marker jump (``core.jumps``), its frames settling and without kinetics, each joint's peak
  moment against one pass of the trial through the leg processor (fixed lag, in this process);
* per node: RSS once streaming (after the first tenth), at the end, and the slope over the second
  half in MB per hour (a bounded node shows ~0; a per-frame leak a steady slope); the samples
  are kept in WORK/memory_samples.json.

    .venv/bin/python benchmarks/bench_soak.py                       # an hour at 300 Hz
    .venv/bin/python benchmarks/bench_soak.py --minutes 10 --rate 1000 --filter-in dynamics
    .venv/bin/python benchmarks/bench_soak.py --minutes 2 --json    # a short check
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_memory import sample_rss  # the benchmarks' folder is the script's: on sys.path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
LEGFOOT = [sys.executable, "-m", "legfoot_ros.cli"]


class SoakError(RuntimeError):
    """The soak did not give what it needs (says what was expected and what came)."""


def slope_mb_per_h(rows: list[tuple[float, float]]) -> tuple[float, float, float]:
    """(RSS once streaming, RSS at the end, slope over the second half in MB/h) of (s, MB) samples."""
    t, mb = np.array(rows).T
    start = t[0] + 0.1 * (t[-1] - t[0])
    half = t >= t[0] + 0.5 * (t[-1] - t[0])
    slope = float(np.polyfit(t[half] / 3600.0, mb[half], 1)[0]) if half.sum() >= 3 else float("nan")
    return float(np.interp(start, t, mb)), float(mb[-1]), slope


def single_pass_peaks(trial: Path, lag: int) -> tuple[dict[str, float], int]:
    """The reference of the seams: each joint's largest moment (N·m, signed maximum, as the
    dynamics node's ``peak_moments_nm``) of one pass of the trial through the leg processor
    (fixed lag ``lag`` frames, right leg, calibrated from the static trial), and the frames of
    one pass."""
    from legfoot_ros.core.conventions import DOF_NAMES
    from legfoot_ros.core.leg import LegProcessor
    from legfoot_ros.core.pipeline import leg_calibration, leg_inputs
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial

    walk, static = read_trial(trial / "synthetic_walk.tsv"), read_trial(trial / "synthetic_static.tsv")
    mmap = load_marker_map(str(ROOT / "config" / "markers" / "legfoot_synthetic.yaml"))
    subject = {k: walk.subject[k] for k in ("mass_kg", "height_m", "foot_length_m") if k in walk.subject}
    cal = leg_calibration(walk, mmap, "right", static=static, **subject)
    inp = leg_inputs(walk, mmap, "right", static=static)
    sp = LegProcessor(cal, rate_hz=inp.rate_hz, stage="fixed_lag", lag_frames=lag, n_plates=inp.plates.shape[1],
                      plate_outlines=inp.plate_outlines)
    peak = np.full(7, -np.inf)
    frames = [f for k in range(len(inp.time_s)) for f in sp.push_all(inp.time_s[k], inp.own_m[k], inp.other_m[k],
                                                                      inp.plates[k])] + sp.flush()
    for f in frames:
        if f.result is not None:
            peak = np.fmax(peak, f.result.joint_moments)
    return dict(zip(DOF_NAMES, peak.tolist())), len(inp.time_s)


def run(*, rate_hz: int, minutes: float, every_s: float, filter_in: str, work: Path) -> dict:
    from legfoot_ros.qtm.emulator import QtmEmulator
    from legfoot_ros.run.losses import graph_losses, input_faults_of

    trial = work / f"synth_{rate_hz}"
    if not (trial / "synthetic_walk.tsv").exists():
        subprocess.run([*LEGFOOT, "synth", "--out", str(trial), "--cycles", "20", "--rate", str(rate_hz)],
                       check=True, stdout=subprocess.DEVNULL)
    sent = [0]
    emu = QtmEmulator.from_file(trial / "synthetic_walk.tsv", loop=True)
    emu.on_frame_sent = lambda fn, t: sent.__setitem__(0, sent[0] + 1)
    port = emu.start()
    out = work / "live"
    duration = 60.0 * minutes
    lag = max(1, round(0.1 * rate_hz))
    cmd = [*LEGFOOT, "live", "--qtm", f"127.0.0.1:{port}", "--markers",
           str(ROOT / "config" / "markers" / "legfoot_synthetic.yaml"), "--static", str(trial / "synthetic_static.tsv"),
           "--out", str(out), "--lag", str(lag), "--no-rrd", "--filter-in", filter_in, "--duration", f"{duration:g}"]
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    samples: dict[str, list[tuple[float, float]]] = {}
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    with open(work / "live.log", "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        try:
            sample_rss(proc, out / "logs" / "pids.json", every_s, samples, t0)
            proc.wait(timeout=duration + 300)
        finally:
            if proc.poll() is None:
                proc.kill()
            emu.stop()
    summary_path = out / "summary.json"
    if not summary_path.exists():
        raise SoakError(f"legfoot live: expected {summary_path}, got none (exit {proc.returncode}); see {work / 'live.log'}")
    doc = json.loads(summary_path.read_text())
    memory = {node: dict(zip(("streaming_mb", "end_mb", "slope_mb_per_h"), slope_mb_per_h(rows)))
              for node, rows in sorted(samples.items()) if len(rows) >= 6}
    (work / "memory_samples.json").write_text(json.dumps(samples))  # (s, MB) per node, for a closer look
    dyn = doc.get("dynamics_node") or {}
    single, pass_frames = single_pass_peaks(trial, lag)
    peaks = dyn.get("peak_moments_nm") or {}
    seams = {"passes": round(sent[0] / pass_frames, 2), "marker_jumps": dyn.get("marker_jumps"),
             "stream_restarts": dyn.get("stream_restarts"), "frames_settling": dyn.get("frames_settling"),
             "frames_without_kinetics": dyn.get("frames_without_kinetics"),
             "filter_marker_jumps": (doc.get("filter_node") or {}).get("marker_jumps"),
             "peak_moments_nm": peaks, "single_pass_peak_moments_nm": single,
             "worst_over_single_nm": max(((peaks.get(d) or -np.inf) - v for d, v in single.items()), default=None)}
    return {"seams": seams, "rate_hz": rate_hz, "minutes": minutes, "filter_in": filter_in, "exit_status": proc.returncode,
            "frames_sent": sent[0], "frames_source": (doc.get("source_node") or {}).get("marker_frames"),
            "frames_dynamics_out": dyn.get("frames_out"), "frames_missing": (doc.get("frames_missing") or {}).get("frames"),
            "losses": graph_losses(doc), "input_faults": input_faults_of(doc), "node_restarts": doc.get("restarts"),
            "recorded": (doc.get("recorder_node") or {}).get("messages"), "memory": memory,
            "work": str(work)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rate", type=int, default=300, help="camera rate, Hz (default 300)")
    ap.add_argument("--minutes", type=float, default=60.0, help="how long the live graph runs (default 60)")
    ap.add_argument("--every", type=float, default=10.0, help="memory sampling period, s (default 10)")
    ap.add_argument("--filter-in", choices=("node", "dynamics"), default="node")
    ap.add_argument("--work", type=Path, default=None, help="working directory (default: a temporary one)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    if not args.minutes > 0:
        ap.error(f"--minutes: expected > 0, got {args.minutes:g}")
    work = args.work or Path(tempfile.mkdtemp(prefix="legfoot_bench_soak_"))
    r = run(rate_hz=args.rate, minutes=args.minutes, every_s=args.every, filter_in=args.filter_in, work=work)
    if args.json:
        print(json.dumps(r, indent=2))
        return 0
    print(f"soak: legfoot live, {r['rate_hz']} Hz, {r['minutes']:g} min, filter in {r['filter_in']}, recorder on "
          f"(exit {r['exit_status']})")
    print(f"  frames    sent {r['frames_sent']}  source {r['frames_source']}  dynamics out {r['frames_dynamics_out']}"
          f"  missing {r['frames_missing']}  recorded messages {r['recorded']}")
    print(f"  lost      {r['losses'] or 'nothing'}")
    print(f"  input     {r['input_faults'] or 'no faults'}")
    print(f"  restarts  {r['node_restarts'] or 'none'}")
    sm = r["seams"]
    print(f"  seams     {sm['passes']} passes of the trial: marker jumps {sm['marker_jumps']} (filter node "
          f"{sm['filter_marker_jumps']}), stream restarts {sm['stream_restarts']}, frames settling "
          f"{sm['frames_settling']}, without kinetics {sm['frames_without_kinetics']}")
    print("  peaks     " + ", ".join(f"{d} {sm['peak_moments_nm'].get(d) or float('nan'):.1f}"
                                     f" ({v:.1f})" for d, v in sm["single_pass_peak_moments_nm"].items())
          + " N·m (single pass, core, fixed lag)")
    print(f"  {'node':<12} {'RSS streaming':>14} {'RSS end':>9} {'slope, 2nd half':>16}")
    for node, m in r["memory"].items():
        print(f"  {node:<12} {m['streaming_mb']:11.1f} MB {m['end_mb']:6.1f} MB {m['slope_mb_per_h']:+11.2f} MB/h")
    print(f"  work      {r['work']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
