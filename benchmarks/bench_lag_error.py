"""Error of the fixed-lag stream against the offline pipeline, versus the lag (issue #4).

Run:  .venv/bin/python benchmarks/bench_lag_error.py [--json] [--lags-ms 20,40,...]
  or  .venv/bin/python benchmarks/bench_lag_error.py

For real trials from the shared data (chiba_msfoot walkNorm_NP1023a03 right leg, and a04 when
present), processes the trial offline (``pipeline.process_trial``, zero-phase filters), then
streams the raw markers and the foot's frame-rate plate load through
``LegProcessor(stage="fixed_lag")`` at each lag and prints, per DOF, the RMS difference
of the joint moments over the plate stance in % of the offline peak, with the end-to-end delay
of the output (lag + 1 derivative frame, ms). The issue's target is <= 1 % for every DOF.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from legfoot_ros.core.conventions import DOF_NAMES  # noqa: E402
from legfoot_ros.core.leg import LegProcessor  # noqa: E402

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "chiba_msfoot"
TRIALS = (("walkNorm_NP1023a03.c3d", "right"), ("walkNorm_NP1023a04.c3d", "right"))
SUBJECT = {"mass_kg": 57.0, "height_m": 1.555}


def offline(path: Path, side: str):
    """(whole-trial ProcessResult, LegInputs) of one trial."""
    from legfoot_ros.adapters.marker_maps import load_marker_map
    from legfoot_ros.adapters.readers import read_trial
    from legfoot_ros.pipeline import leg_inputs, process_trial

    trial = read_trial(path)
    mmap = load_marker_map("chiba_msfoot")
    return process_trial(trial, mmap, side, **SUBJECT), leg_inputs(trial, mmap, side)


def rms_over_peak(result, inp, lag: int) -> tuple[np.ndarray, int]:
    """Per DOF RMS(stream - whole trial) / max|whole trial| of the joint moments over the plate
    stance frames both computed, and how many frames that is."""
    sp = LegProcessor(result.calibration, rate_hz=result.rate_hz, stage="fixed_lag", lag_frames=lag,
                      n_plates=inp.plates.shape[1], plate_outlines=inp.plate_outlines)
    got = {}
    for k in range(len(result.time_s)):
        for f in sp.push_all(inp.time_s[k], inp.own_m[k], inp.other_m[k], inp.plates[k]):
            got[f.frame] = f
    for f in sp.flush():
        got[f.frame] = f
    ks = [k for k, f in got.items() if f.result is not None and result.valid[k] and result.load.contact[k]]
    if not ks:
        return np.full(len(DOF_NAMES), np.nan), 0
    ours = np.array([got[k].result.joint_moments for k in ks])
    off = result.kinetics.joint_moments[ks]
    return np.sqrt(np.mean((ours - off) ** 2, axis=0)) / np.max(np.abs(off), axis=0), len(ks)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--lags-ms", default="20,40,60,80,100,150,200,250,300",
                    help="lags in ms, comma separated (rounded to frames at the trial rate)")
    ap.add_argument("--first-only", action="store_true", help="only the first trial (a03)")
    args = ap.parse_args(argv)
    lags_ms = [float(v) for v in args.lags_ms.split(",") if v.strip()]
    trials = [(DATA / f, s) for f, s in TRIALS if (DATA / f).exists()][: 1 if args.first_only else None]
    if not trials:
        print(f"shared data not found: {DATA}", file=sys.stderr)
        return 2
    report = []
    for path, side in trials:
        result, inp = offline(path, side)
        rate = result.rate_hz
        rows = []
        for ms in lags_ms:
            lag = max(0, int(round(ms * 1e-3 * rate)))
            rel, count = rms_over_peak(result, inp, lag)
            rows.append({"lag_ms": ms, "lag_frames": lag, "delay_ms": 1e3 * (lag + 1) / rate, "stance_frames": count,
                         "rms_over_peak_pct": {d: float(100 * r) for d, r in zip(DOF_NAMES, rel)},
                         "max_pct": float(100 * np.nanmax(rel)) if count else float("nan")})
        report.append({"trial": path.name, "side": side, "rate_hz": rate, "rows": rows})
    if args.json:
        print(json.dumps({"trials": report}))
        return 0
    short = [d.replace("_flexion", "").replace("_abduction", "_abd").replace("_inversion", "").replace("_rotation", "_rot")
             for d in DOF_NAMES]
    for t in report:
        print(f"{t['trial']} {t['side']} leg, {t['rate_hz']:g} Hz: joint moment RMS difference, % of the offline peak"
              " (plate stance)")
        print(f"  {'lag ms':>6} {'frames':>6} {'delay ms':>8} " + " ".join(f"{s[:12]:>12}" for s in short) + "      max")
        for r in t["rows"]:
            vals = " ".join(f"{r['rms_over_peak_pct'][d]:12.3f}" for d in DOF_NAMES)
            print(f"  {r['lag_ms']:6g} {r['lag_frames']:6d} {r['delay_ms']:8.1f} {vals} {r['max_pct']:8.3f}"
                  f"{'' if r['stance_frames'] else '   (no plate stance)'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
