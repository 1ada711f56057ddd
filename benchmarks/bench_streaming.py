"""Per-frame cost of the streaming leg processor and of the streaming filters (issue #4).

Run:  .venv/bin/python benchmarks/bench_streaming.py [--json] [--repeats N]
  or  .venv/bin/python benchmarks/bench_streaming.py

Prints the median and 99th percentile of ``LegProcessor.push`` in microseconds for each filter
stage (both legs' 26 markers and every plate in; plate-to-foot rule, planted rule, drivers and
inverse dynamics included; "prefiltered" = the ``none`` stage; "controller" = the controller
estimator, which the dynamics node runs beside the main processor; "fixed_lag, solve=False" =
a push that advances every rule but skips the inverse dynamics) on a real trial
(chiba_msfoot walkNorm_NP1023a03, right leg, 150 Hz, from the shared data; exit status 2
without it), and of one ``step`` of ``CausalButterworth`` and ``FixedLagSmoother`` (lags 20 and
30) over 96 channels (the filter node: 26 markers x 3 + 2 plates x 9). Targets on the 2-core
reference machine: push median <= 100 us prefiltered (the processor's frame: drivers, plates,
inverse dynamics), <= 400 us fixed_lag/causal; filter step <= 150 us. Measured after a warm-up that compiles the numba kernels.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from legfoot_ros.core.filters import CausalButterworth, FixedLagSmoother  # noqa: E402
from legfoot_ros.core.leg import LegProcessor  # noqa: E402

MODES = ("prefiltered", "causal", "fixed_lag", "controller", "fixed_lag_unsolved")
STAGE = {"prefiltered": "none", "causal": "causal", "fixed_lag": "fixed_lag", "controller": "controller",
         "fixed_lag_unsolved": "fixed_lag"}
"""Benchmark rows (names kept from earlier figures) -> leg processor filter stages."""
TRIAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"


def real_trial():
    """(offline ProcessResult, LegInputs) of the trial."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.pipeline import leg_inputs, process_trial

    trial = read_trial(TRIAL)
    mmap = load_marker_map("chiba_msfoot")
    return process_trial(trial, mmap, "right", mass_kg=57.0, height_m=1.555), leg_inputs(trial, mmap, "right")


def push_times(result, inp, stage: str, lag: int, repeats: int, solve: bool = True) -> np.ndarray:
    """Wall time of every push (us) over ``repeats`` passes of the trial."""
    out = []
    for _ in range(repeats):
        sp = LegProcessor(result.calibration, rate_hz=inp.rate_hz, stage=stage,
                          lag_frames=lag if stage == "fixed_lag" else None,
                          n_plates=inp.plates.shape[1], plate_outlines=inp.plate_outlines)
        for k in range(len(inp.time_s)):
            t0 = time.perf_counter()
            sp.push(inp.time_s[k], inp.own_m[k], inp.other_m[k], inp.plates[k], solve=solve)
            out.append(time.perf_counter() - t0)
    return np.array(out) * 1e6


def step_times(make, frames: int = 3000, channels: int = 96) -> np.ndarray:
    """Wall time of every ``step`` (us) on a random walk, with a few short gaps."""
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.standard_normal((frames, channels)), axis=0)
    x[1000:1005, :3] = np.nan
    f = make(channels)
    out = []
    for k in range(frames):
        t0 = time.perf_counter()
        f.step(x[k])
        out.append(time.perf_counter() - t0)
    return np.array(out[100:]) * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--repeats", type=int, default=5, help="passes over the trial per mode (default 5)")
    ap.add_argument("--lag", type=int, default=20, help="fixed_lag lag in frames (default 20)")
    args = ap.parse_args(argv)

    if not TRIAL.exists():
        print(f"shared data not found: {TRIAL}", file=sys.stderr)
        return 2
    offline, inp = real_trial()
    rate, t = inp.rate_hz, inp.time_s
    for mode in MODES:  # warm-up: compile every kernel path (loads too)
        push_times(offline, inp, STAGE[mode], args.lag, 1, mode != "fixed_lag_unsolved")
    result: dict[str, float | int | str] = {"trial": TRIAL.name, "rate_hz": rate, "frames": len(t), "lag_frames": args.lag,
                                            "plates": int(inp.plates.shape[1])}
    for mode in MODES:
        us = push_times(offline, inp, STAGE[mode], args.lag, args.repeats, mode != "fixed_lag_unsolved")
        result[f"push_{mode}_median_us"] = float(np.median(us))
        result[f"push_{mode}_p99_us"] = float(np.percentile(us, 99))
    filters = {
        "causal": lambda c: CausalButterworth(c, 1000.0, 6.0),
        "fixed_lag_20": lambda c: FixedLagSmoother(c, 1000.0, 6.0, 20),
        "fixed_lag_30": lambda c: FixedLagSmoother(c, 1000.0, 6.0, 30),
    }
    for name, make in filters.items():
        step_times(make, 200)  # warm-up
        us = step_times(make)
        result[f"step96_{name}_median_us"] = float(np.median(us))
        result[f"step96_{name}_p99_us"] = float(np.percentile(us, 99))
    result.update({"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count()})
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"legfoot_ros streaming benchmark ({TRIAL.name}, right leg, {rate:g} Hz, {len(t)} frames x {args.repeats})")
    targets = {"prefiltered": 100, "causal": 400, "fixed_lag": 400, "controller": 400, "fixed_lag_unsolved": None}
    for mode, target in targets.items():
        name = {"fixed_lag": f"fixed_lag (lag {args.lag})", "fixed_lag_unsolved": "fixed_lag, solve=False"}.get(mode, mode)
        goal = f"   (target median {target})" if target else ""
        print(f"  push, {name:<22} median {result[f'push_{mode}_median_us']:8.1f} us"
              f"   p99 {result[f'push_{mode}_p99_us']:8.1f} us{goal}")
    for name in filters:
        print(f"  filter step, 96 channels, {name:<13} median {result[f'step96_{name}_median_us']:7.1f} us"
              f"   p99 {result[f'step96_{name}_p99_us']:7.1f} us   (target 150)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
