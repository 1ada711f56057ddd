"""Cost of one call of the per-frame rigid-segment kernel ``guards.rigid_frame_departures``.

Run:  .venv/bin/python benchmarks/bench_rigid_kernel.py [--calls 10000] [--repeats 7]

Builds the reference once from the synthetic subject's static pose (``rigid_reference``: every
group present, 11 leave-one-out fits) and calls the kernel from Python on the frames of the
synthetic static trial, ``--calls`` times per repeat; prints the best and median time per call
(what the streaming leg processor pays per frame, numba's argument dispatch included), and the
time per frame inside the compiled whole-trial loop of ``rigid_segment_faults``. Target: <= 15
us per call on the 2-core reference machine (docs/guards.md gives a measurement).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()

    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.core import guards
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS, apply_marker_map
    from legfoot_ros.files.synth import synthetic_static

    st = synthetic_static()
    pm = apply_marker_map(st.markers, load_marker_map("legfoot_synthetic"), "right", static=st.markers)
    ref = guards.rigid_reference({m: np.nanmean(a, axis=0) for m, a in pm.positions.items()}, "right")
    n = len(pm.time_s)
    x = np.full((n, len(PROTOCOL_MARKERS), 3), np.nan)
    for i, m in enumerate(PROTOCOL_MARKERS):
        if m in pm.positions:
            x[:, i] = pm.positions[m]
    frames = [np.ascontiguousarray(f) for f in x]
    out = np.empty(len(PROTOCOL_MARKERS))
    t0 = time.perf_counter()
    guards.rigid_frame_departures(frames[0], ref, out)  # compile or load from the cache
    warm = time.perf_counter() - t0
    per_call = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        for i in range(args.calls):
            guards.rigid_frame_departures(frames[i % n], ref, out)
        per_call.append((time.perf_counter() - t0) / args.calls * 1e6)
    mask, _ = guards.rigid_segment_faults(pm, pm.rate_hz, reference_pose=ref)  # compiles the loop
    big = np.ascontiguousarray(np.tile(x, (max(1, args.calls // n + 1), 1, 1))[:args.calls])
    dep = np.empty((len(big), len(ref.groups), 4))
    off = np.empty((len(big), len(ref.pairs)))
    codes = np.empty(len(big), dtype=np.int64)
    loop = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        guards._trial_departures(big, ref, dep, off, codes)
        loop.append((time.perf_counter() - t0) / len(big) * 1e6)
    print(f"first call (compile or cache load): {warm:.2f} s")
    print(f"rigid_frame_departures from Python, {args.calls} calls x {args.repeats}: "
          f"best {min(per_call):.2f} us, median {np.median(per_call):.2f} us per call")
    print(f"compiled whole-trial loop: best {min(loop):.2f} us, median {np.median(loop):.2f} us per frame")
    print(f"flagged frames of the synthetic static: {int(mask.sum())} of {n}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
