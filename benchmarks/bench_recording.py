"""The MCAP recording of ``legfoot process``: the batched writers against the same messages
written one by one (the single-message writers), chiba a03 right leg (552 frames; 8,120
messages since the plates are one cloud per sample and the joint reactions one cloud per frame,
28,880 before either), in one process after a warm-up.

Run:  .venv/bin/python benchmarks/bench_recording.py [--json] [--repeats N]

``batched`` is ``outputs.process_recording.write_process_recording`` (each topic one call:
numpy CDR, one block of MCAP records); ``per_message`` writes every message with
``write_markers``, ``write_plates``, ``write_reactions``, ... as ``write_process_recording`` did before the batched
writers. Both recordings are checked to hold the same messages (CDR bytes and log times per
topic). Target: ``batched`` <= 150 ms. Prints the median and minimum wall time and the size of
each recording.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from legfoot_ros.files.marker_maps import load_marker_map  # noqa: E402
from legfoot_ros.outputs.process_recording import (_ns, _ns_array, joint_points, segment_poses,  # noqa: E402
                                                    write_process_recording)
from legfoot_ros.files.trials import read_trial  # noqa: E402
from legfoot_ros.recordings.recording import RecordingWriter, plate_rows  # noqa: E402
from legfoot_ros.core.conventions import DOF_NAMES, joint_effort  # noqa: E402
from legfoot_ros.core.protocol import PROTOCOL_MARKERS  # noqa: E402
from legfoot_ros.core.pipeline import ProcessResult, process_trial  # noqa: E402
from legfoot_ros.wire import LAB_FRAME, MARKERS_FILTERED_TOPIC, SUMMARY_TOPIC, reaction_rows  # noqa: E402

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TRIAL = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"


def write_per_message(result: ProcessResult, trial, path: Path) -> dict[str, int]:
    """The messages of ``write_process_recording``, each written with a single-message writer."""
    labels = list(PROTOCOL_MARKERS)
    n = len(result.time_s)
    nan = np.full((n, 3), np.nan)
    filt = np.stack([result.markers.positions.get(m, nan) for m in labels], 1)
    rawarr = np.stack([result.markers.raw.get(m, nan) for m in labels], 1)
    origins, quats = segment_poses(result)
    kin = result.kinetics
    reactions = reaction_rows(joint_points(result), kin.reaction_forces, kin.knee_force, kin.knee_moment)
    loaded_body = result.loaded_body
    with RecordingWriter(path, overwrite=True) as w:
        w.write_marker_labels(labels, stamp_ns=_ns(result.time_s[0]))
        for k, t in enumerate(result.time_s):
            ns = _ns(t)
            w.write_markers(rawarr[k], stamp_ns=ns)
            w.write_markers(filt[k], stamp_ns=ns, topic=MARKERS_FILTERED_TOPIC)
            if result.valid[k]:
                w.write_joint_state(stamp_ns=ns, names=list(DOF_NAMES), position=result.drivers.angles[k],
                                    velocity=result.drivers.angular_velocity[k],
                                    effort=joint_effort(kin.joint_moments[k]))
                w.write_reactions(reactions[k], stamp_ns=ns, frame_id=LAB_FRAME)
                w.write_poses(stamp_ns=ns, frame_id=LAB_FRAME, positions_m=origins[k], quaternions_xyzw=quats[k])
            w.write_diagnostics(stamp_ns=ns, statuses=[{
                "name": "legfoot_process: frame", "level": 0 if result.valid[k] else 1,
                "message": "ok" if result.valid[k] else "no kinetics", "hardware_id": "legfoot_process",
                "values": {"quality": str(int(result.quality[k])), "constraint_residual": f"{kin.residual[k]:.3e}",
                           "loaded_body": loaded_body[k]}}])
        plate_ns, plates = plate_rows(trial.plates, [_ns_array(p.time_s) for p in trial.plates])
        for ns, rows in zip(plate_ns.tolist(), plates):
            w.write_plates(rows, stamp_ns=ns, frame_id=LAB_FRAME)
        w.write_string(SUMMARY_TOPIC, stamp_ns=_ns(result.time_s[-1]),
                       text=json.dumps({"source": result.source, "side": result.side,
                                        "frames": len(result.time_s), "frames_with_kinetics": int(result.valid.sum())}))
        return dict(w.counts)


def _content(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    from rosbags.rosbag2 import Reader

    out: dict[str, list[tuple[int, bytes]]] = {}
    with Reader(path) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, bytes(raw)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs of each writer (interleaved)")
    args = ap.parse_args(argv)
    if not TRIAL.is_file():
        print(f"shared trial not found at {TRIAL}", file=sys.stderr)
        return 1
    trial = read_trial(TRIAL)
    result = process_trial(trial, load_marker_map("chiba_msfoot"), "right", mass_kg=trial.subject["mass_kg"],
                           height_m=trial.subject["height_m"])
    writers = {"per_message": write_per_message, "batched": write_process_recording}
    times: dict[str, list[float]] = {k: [] for k in writers}
    sizes: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for name, write in writers.items():                    # warm-up, and the content check
            write(result, trial, out / name)
        same = _content(out / "per_message") == _content(out / "batched")
        count = sum(len(v) for v in _content(out / "batched").values())
        for _ in range(args.repeats):
            for name, write in writers.items():
                shutil.rmtree(out / name, ignore_errors=True)
                t0 = time.perf_counter()
                write(result, trial, out / name)
                times[name].append(time.perf_counter() - t0)
                sizes[name] = sum(f.stat().st_size for f in (out / name).iterdir())
    res = {name: {"median_ms": 1e3 * statistics.median(ts), "min_ms": 1e3 * min(ts), "bytes": sizes[name]}
           for name, ts in times.items()}
    res["messages"] = count
    res["same_messages"] = same
    if args.json:
        print(json.dumps(res))
    else:
        print(f"recording of {TRIAL.name}, right leg: {count} messages, same messages both ways: {same}")
        for name in writers:
            r = res[name]
            print(f"  {name:12s} median {r['median_ms']:7.1f} ms  min {r['min_ms']:7.1f} ms  "
                  f"{r['bytes'] / 1e6:.2f} MB   (of {args.repeats} runs)")
        print("  target: batched <= 150 ms")
    return 0 if same else 2


if __name__ == "__main__":
    sys.exit(main())
