"""Cross-host latency of the node graph (issue #14 point 4), beside the one-host figure.

One host: ``legfoot replay`` of the bundled walk (331 frames at 100 Hz, fixed lag 10) with the
whole graph on this machine (Fast DDS's default transports: shared memory between the
processes), then the same with DDS over UDPv4 only. Across hosts: the graph split over three
Linux network namespaces (``test/netns_lab.py``: the source on the capture host; filter,
dynamics and recorder on the processing host; the example controller and a probe on the
controller host), with multicast discovery and with a discovery server. The timing marks are on
``CLOCK_MONOTONIC``, which every namespace of one machine shares, so they join across hosts:

* processing latency: a source frame's publish to the dynamics node's publish of the joint state
  that needed it (the filter's lag and the derivative frame excluded), median / p99;
* end-to-end delay: a frame's publish to its joint state's publish (lags included);
* at the controller host: a frame's publish on the capture host to the joint state's receipt on
  the third host, and to the receipt there of the controller's command for it (less the lag,
  as the processing latency).

Needs root (network namespaces). ``--rate`` is the replay rate factor (default 1: real time).

    .venv/bin/python benchmarks/bench_multihost.py
    .venv/bin/python benchmarks/bench_multihost.py --rate 4 --json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
# the network-namespace lab is test code (test/netns_lab.py), not part of the package
sys.path.insert(0, str(ROOT / "test"))
WALK = ROOT / "bags" / "synthetic_walk.tsv"
STATIC = ROOT / "bags" / "synthetic_static.tsv"
MAP = ROOT / "config" / "markers" / "legfoot_synthetic.yaml"
LAUNCH = "import sys; from legfoot_ros.cli import main; sys.exit(main(sys.argv[1:]))"
LAG = 10


def _pct(values_ms: np.ndarray) -> dict:
    if values_ms.size == 0:
        return {"frames": 0, "median_ms": None, "p99_ms": None}
    return {"frames": int(values_ms.size), "median_ms": round(float(np.median(values_ms)), 3),
            "p99_ms": round(float(np.percentile(values_ms, 99)), 3)}


def _join(source: np.ndarray, received: np.ndarray, trigger: np.ndarray | None = None) -> np.ndarray:
    """Receipt (monotonic ns) of each frame in ``received`` (stamp, monotonic ns) minus the
    source's publish of that frame, or (``trigger``: the dynamics node's marks) of the frame
    that completed it, ms."""
    stamps = received[:, 0]
    if trigger is not None:  # frame k -> the newest input frame the dynamics node needed for it
        need = dict(zip(trigger[:, 0].tolist(), trigger[:, 1].tolist()))
        stamps = np.array([need.get(int(k), -1) for k in stamps], dtype=np.int64)
    order = np.argsort(source[:, 0])
    keys, t_src = source[order, 0], source[order, 2]
    i = np.clip(np.searchsorted(keys, stamps), 0, len(keys) - 1)
    ok = keys[i] == stamps
    return (received[ok, 1] - t_src[i[ok]]) * 1e-6


def one_host(work: Path, subject: Path, rate: float, udp_only: bool) -> dict:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for k in ("ROS_DISCOVERY_SERVER", "FASTDDS_BUILTIN_TRANSPORTS"):
        env.pop(k, None)
    if udp_only:
        env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    out = work / ("one_host_udp" if udp_only else "one_host")
    subprocess.run([sys.executable, "-c", LAUNCH, "replay", str(WALK), "--markers", str(MAP), "--subject", str(subject),
                    "--out", str(out), "--rate", str(rate), "--lag", str(LAG), "--no-rrd"],
                   env=env, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    s = json.loads((out / "summary.json").read_text())
    lat = s["latency_ms"]["dynamics"]
    return {"processing": lat["processing"], "end_to_end": lat["end_to_end"],
            "frames_missing": s["frames_missing"]["frames"], "controller_host": None}


def across(work: Path, subject: Path, rate: float, discovery: str) -> dict:
    from netns_lab import NetnsLab, split_replay
    from legfoot_ros.recordings.recording import read_recording
    from legfoot_ros.nodes._timing import load_marks, stage_latency
    from legfoot_ros.wire import JOINT_STATES_TOPIC

    with NetnsLab(multicast=discovery == "multicast") as lab:
        run = split_replay(lab, work / discovery, walk=WALK, markers=str(MAP), subject=subject, discovery=discovery,
                           rate=rate, timeout_s=60 + 10 / rate)
    if run["status"]["capture"] != 0 or run["status"]["processing"] != 0:
        raise SystemExit(f"{discovery}: the split replay failed {run['status']}; see {run['work']}")
    logs_c, logs_p = run["capture"] / "logs", run["processing"] / "logs"
    source = load_marks(logs_c / "source_timing.npy")
    dyn = load_marks(logs_p / "dynamics_timing.npy")
    lat = stage_latency(source, dyn)
    rec = read_recording(run["processing"] / "recording", topics=[JOINT_STATES_TOPIC])
    recorded = {m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in rec[JOINT_STATES_TOPIC]}
    probe = np.load(run["probe"])
    return {"processing": lat["processing"], "end_to_end": lat["end_to_end"],
            "frames_missing": int(len(set(source[:, 0].tolist()) - recorded)),
            "controller_host": {"joint_state_received_end_to_end": _pct(_join(source, probe["joint_states"])),
                                "joint_state_received_processing": _pct(_join(source, probe["joint_states"], dyn)),
                                "command_received_processing": _pct(_join(source, probe["commands"], dyn)),
                                "joint_states": int(len(probe["joint_states"])),
                                "commands": int(len(probe["commands"]))},
            "tx_bytes": run["tx_bytes"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rate", type=float, default=1.0, help="replay rate factor (default 1: real time)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args()
    from netns_lab import unavailable_reason
    why = unavailable_reason()
    with tempfile.TemporaryDirectory(prefix="bench_multihost_") as tmp:
        work = Path(tmp)
        subject = work / "subject.yaml"
        subprocess.run([sys.executable, "-c", LAUNCH, "calibrate", str(STATIC), "--markers", str(MAP), "--side",
                        "right", "--out", str(subject)], check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
        results = {"one host": one_host(work, subject, args.rate, udp_only=False),
                   "one host, UDPv4 only": one_host(work, subject, args.rate, udp_only=True)}
        if why is None:
            results["3 hosts, multicast"] = across(work, subject, args.rate, "multicast")
            results["3 hosts, discovery server"] = across(work, subject, args.rate, "server")
    if args.json:
        print(json.dumps({"rate": args.rate, "lag_frames": LAG, "results": results,
                          "cross_host_skipped": why}, indent=2))
        return 0
    print(f"bundled walk, 331 frames at 100 Hz, fixed lag {LAG}, replay at {args.rate:g}x; latency ms, "
          "median / p99")
    print(f"{'setup':28} {'source->dynamics':>18} {'end to end':>16} {'missing':>8} "
          f"{'->controller host':>18} {'->command':>16}")
    for name, r in results.items():
        c = r["controller_host"]
        f = lambda d: f"{d['median_ms']} / {d['p99_ms']}" if d and d.get("median_ms") is not None else "-"  # noqa: E731
        print(f"{name:28} {f(r['processing']):>18} {f(r['end_to_end']):>16} {r['frames_missing']!s:>8} "
              f"{f(c['joint_state_received_processing']) if c else '-':>18} "
              f"{f(c['command_received_processing']) if c else '-':>16}")
    if why:
        print(f"(across hosts skipped: {why})")
    print("processing: source publish of the frame that completes frame k -> dynamics publish of k (lags excluded);"
          " ->controller host: the same to the joint state's receipt on the third host, ->command: to the "
          "controller's command's receipt there")
    return 0


if __name__ == "__main__":
    sys.exit(main())
