"""Per-frame and whole-trial speed of kinematic analysis + inverse dynamics (issue #2).

Run:  .venv/bin/python benchmarks/bench_frame.py [--json] [--frames N]
  or  .venv/bin/python benchmarks/bench_frame.py

Prints, for one frame on one core (position, velocity and acceleration analysis, multipliers,
results), the median and 99th percentile in microseconds with the two warm starts: the closed-form
forward kinematics, the start the leg processor uses (``LegProcessor``: every path, process,
replay, live), first; then the previous frame extrapolated (the solver's default for its own
callers: two Newton iterations on most frames), and the batch throughput of
``inverse_dynamics_trial`` in frames/s, on the built-in synthetic walk (87 kg, 1.87 m, 0.27 m,
100 Hz, loads on). Targets on the 2-core reference machine: median <= 250 us, p99 <= 1 ms,
batch >= 10,000 frames/s. Both are measured in the same run after a warm-up (on the kernels
built ahead of time; under numba's JIT fallback the warm-up compiles them).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

# one core: keep BLAS single-threaded (the frame's linear algebra is 63 x 63)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from legfoot_ros.core import InverseDynamicsSolver, LegFootModel, inverse_dynamics_trial, scale_subject  # noqa: E402
from legfoot_ros.core.kinematics import DriverSample  # noqa: E402
from legfoot_ros.core.synthetic import synthetic_walk  # noqa: E402


def _frame_times(model: LegFootModel, trial, warm_start: str, repeats: int) -> np.ndarray:
    n = len(trial.time_s)
    fields = DriverSample.__dataclass_fields__
    samples = [DriverSample(**{f: getattr(trial.drivers, f)[k] for f in fields}) for k in range(n)]
    times = []
    for _ in range(repeats):
        solver = InverseDynamicsSolver(model, warm_start=warm_start)
        for k in range(n):
            t0 = time.perf_counter()
            solver.solve(samples[k], trial.loads[k], time_s=float(trial.time_s[k]), frame=k)
            times.append(time.perf_counter() - t0)
    return np.array(times) * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--frames", type=int, default=20000, help="frames in the batch run (default 20000)")
    ap.add_argument("--repeats", type=int, default=20, help="passes over the trial for the per-frame run")
    args = ap.parse_args(argv)

    model = LegFootModel(scale_subject(87.0, 1.87, 0.27, "right"))
    trial = synthetic_walk(model, cycles=2)
    _frame_times(model, trial, "previous", 1)  # warm-up: compile the kernels
    fk = _frame_times(model, trial, "forward_kinematics", args.repeats)
    prev = _frame_times(model, trial, "previous", args.repeats)

    cycles = max(1, int(np.ceil(args.frames / (1.1 * 100.0))))
    long_trial = synthetic_walk(model, cycles=cycles)
    t0 = time.perf_counter()
    inverse_dynamics_trial(model, long_trial.time_s, long_trial.drivers, long_trial.loads)
    batch_s = time.perf_counter() - t0
    frames = len(long_trial.time_s)

    result = {
        "frame_median_us": float(np.median(fk)),          # the leg processor's start
        "frame_p99_us": float(np.percentile(fk, 99)),
        "frame_previous_start_median_us": float(np.median(prev)),
        "frame_previous_start_p99_us": float(np.percentile(prev, 99)),
        "batch_frames_per_s": frames / batch_s,
        "batch_frames": frames,
        "per_frame_samples": int(fk.size),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print("legfoot_ros frame benchmark (synthetic walk, 87 kg, 100 Hz, loads on)")
        print(f"  per frame, forward-kinematics start (the leg processor's): median {result['frame_median_us']:8.1f} us"
              f"   p99 {result['frame_p99_us']:8.1f} us   (targets 250 / 1000)")
        print(f"  per frame, previous frame extrapolated:                     median "
              f"{result['frame_previous_start_median_us']:8.1f} us   p99 {result['frame_previous_start_p99_us']:8.1f} us")
        print(f"  batch ({frames} frames): {result['batch_frames_per_s']:10.0f} frames/s   (target 10000)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
