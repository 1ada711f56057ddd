"""Accuracy and delay of the streaming estimators against the offline pipeline (issues #4, #20).

Run:  .venv/bin/python benchmarks/bench_lag_error.py [--json] [--lags-ms 20,33,...] [--quick]

For each trial and camera rate, processes the trial offline (``pipeline.process_trial``: the
zero-phase filters of ``legfoot process``), then streams the raw markers of both legs and every
plate box-averaged to the frames (``pipeline.leg_inputs``, what the marker source publishes)
through ``core.leg.LegProcessor`` with each estimator:

* ``fixed_lag`` at each lag in ms (``--lags-ms``, turned into frames by ``filters.lag_frames_for``),
* ``causal`` as it was (``compensate_delay=False``) and compensated (plates held back to the
  markers' group delay, outputs dated by it),
* ``controller`` (the newest frame's markers and plates, velocities and accelerations from the
  causal filter),

and prints the delay of the output (ms from the newest input's capture to that of the frame the
output describes, ``LegProcessor.lag_s``) and per DOF the RMS difference of the joint moments
over the plate-stance frames both solve, in % of the offline peak (talocrural and midtarsal
first). Then, for the controller, the per-term table: each term of its estimate (pose, load,
velocities, accelerations) swapped for the offline value of the same frame (what is left), and
each term alone its own with the rest offline (what it costs), solved with the model's
``InverseDynamicsSolver``; and design alternatives measured the same way (other sources of the
derivatives, of the pose and load).

Trials: the shared chiba trials at their 150 Hz (walkNorm_NP1023a03 right and left, a04 right;
left legs without plate stance are skipped), the same trials resampled to 100 and 300 Hz
(each marker's trajectory by a cubic spline through its samples, gaps kept; the 1500 Hz plates
untouched, so that the stream box-averages them per new frame as the source would), and the
synthetic walk written by ``legfoot synth --rate R`` (QTM TSV, read back as ``legfoot
process`` reads it, with its static trial and the ``legfoot_synthetic`` map) at 100, 150 and
300 Hz. Run time: about a minute on the 2-core machine (``--quick``: 150 Hz only).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from legfoot_ros.core.conventions import DOF_NAMES  # noqa: E402
from legfoot_ros.core.dynamics import ExternalLoad, InverseDynamicsSolver  # noqa: E402
from legfoot_ros.core.errors import LegfootError  # noqa: E402
from legfoot_ros.core.kinematics import DriverSample  # noqa: E402
from legfoot_ros.core.leg import LegOptions, LegProcessor  # noqa: E402

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "chiba_msfoot"
CHIBA = (("walkNorm_NP1023a03.c3d", "right"), ("walkNorm_NP1023a04.c3d", "right"),
         ("walkNorm_NP1023a03.c3d", "left"), ("walkNorm_NP1023a04.c3d", "left"))
SUBJECT = {"mass_kg": 57.0, "height_m": 1.555}
RATES = (100.0, 150.0, 300.0)
ORDER = ("talocrural_flexion", "midtarsal_flexion", "midtarsal_abduction", "talocalcaneal_inversion",
         "leg_rotation", "midfoot_rotation", "mtp_flexion")
"""DOFs in the printed order (the controller's two targets first)."""
SHORT = {"talocrural_flexion": "talocrural", "midtarsal_flexion": "mt flex", "midtarsal_abduction": "mt abd",
         "talocalcaneal_inversion": "talocalc", "leg_rotation": "leg rot", "midfoot_rotation": "midfoot rot",
         "mtp_flexion": "mtp"}
POSE = ("angles", "knee_point", "knee_x", "knee_y")
VELOCITIES = ("angular_velocity", "knee_velocity", "knee_omega")
ACCELERATIONS = ("angular_acceleration", "knee_acceleration", "knee_alpha")


# ----------------------------------------------------------------------------- trials

def resample_markers(trial, rate_hz: float):
    """The trial with its markers at ``rate_hz``: each marker's finite runs interpolated by a cubic
    spline (scipy), NaN outside them; plates, events and subject as they are."""
    from scipy.interpolate import CubicSpline

    m = trial.markers
    n = int(np.floor((m.time_s[-1] - m.time_s[0]) * rate_hz + 1e-9)) + 1
    t = m.time_s[0] + np.arange(n) / rate_hz
    out = np.full((n, m.positions_m.shape[1], 3), np.nan)
    for j in range(m.positions_m.shape[1]):
        ok = np.isfinite(m.positions_m[:, j]).all(axis=1)
        d = np.diff(np.concatenate(([0], ok.astype(np.int8), [0])))
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            if b - a < 4:
                continue
            inside = (t >= m.time_s[a] - 1e-9) & (t <= m.time_s[b - 1] + 1e-9)
            out[inside, j] = CubicSpline(m.time_s[a:b], m.positions_m[a:b, j], axis=0)(t[inside])
    return replace(trial, markers=replace(m, positions_m=out, rate_hz=float(rate_hz), time_s=t),
                   notes=list(trial.notes) + [f"markers resampled to {rate_hz:g} Hz (cubic spline)"])


def chiba_trials(rates):
    """(label, offline ProcessResult, LegInputs) of the chiba trials at each rate."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.pipeline import leg_inputs, process_trial

    mmap = load_marker_map("chiba_msfoot")
    out = []
    for name, side in CHIBA:
        if not (DATA / name).exists():
            continue
        base = read_trial(DATA / name)
        for rate in rates:
            trial = base if abs(rate - base.markers.rate_hz) < 1e-6 else resample_markers(base, rate)
            result = process_trial(trial, mmap, side, **SUBJECT)
            if not (result.valid & result.load.contact).any():
                break  # no plate stance on this leg
            how = "" if trial is base else f", resampled from {base.markers.rate_hz:g}"
            out.append((f"chiba {name[-7:-4]} {side}{how}", result, leg_inputs(trial, mmap, side)))
    return out


def synthetic_trials(rates, tmp: Path):
    """(label, ProcessResult, LegInputs) of ``legfoot synth --rate R`` read back from its TSV."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.pipeline import leg_inputs, process_trial
    from legfoot_ros.files.synth import write_sample

    mmap = load_marker_map("legfoot_synthetic")
    out = []
    for rate in rates:
        d = tmp / f"synth_{rate:g}"
        write_sample(d, rate_hz=rate)
        trial, static = read_trial(d / "synthetic_walk.tsv"), read_trial(d / "synthetic_static.tsv")
        s = {"mass_kg": 87.0, "height_m": 1.87, "foot_length_m": 0.27, **trial.subject}
        result = process_trial(trial, mmap, "right", mass_kg=s["mass_kg"], height_m=s["height_m"],
                               foot_length_m=s["foot_length_m"], static=static)
        out.append(("synthetic right", result, leg_inputs(trial, mmap, "right", static=static)))
    return out


# ----------------------------------------------------------------------------- measures

def stream(result, inp, **kw):
    """(processor, {frame: LegFrame}) of the trial pushed frame by frame (``push_all`` + ``flush``)."""
    sp = LegProcessor(result.calibration, rate_hz=inp.rate_hz, n_plates=inp.plates.shape[1],
                      plate_outlines=inp.plate_outlines, **kw)
    got = {}
    for k in range(len(inp.time_s)):
        for f in sp.push_all(inp.time_s[k], inp.own_m[k], inp.other_m[k], inp.plates[k]):
            got[f.frame] = f
    for f in sp.flush():
        got[f.frame] = f
    return sp, got


def stance_frames(result, got) -> list[int]:
    """The plate-stance frames both the offline pipeline and the stream solved."""
    return [k for k, f in got.items() if f.result is not None and result.valid[k] and result.load.contact[k]]


def rms_pct(result, ks, moments) -> dict[str, float]:
    """Per DOF RMS(moments - offline) over frames ``ks`` in % of max|offline| over them."""
    if not ks:
        return {d: float("nan") for d in DOF_NAMES}
    off = result.kinetics.joint_moments[ks]
    rel = 100 * np.sqrt(np.mean((np.asarray(moments) - off) ** 2, axis=0)) / np.max(np.abs(off), axis=0)
    return {d: float(r) for d, r in zip(DOF_NAMES, rel)}


def estimator_row(name, result, inp, **kw):
    t0 = time.perf_counter()
    sp, got = stream(result, inp, **kw)
    ks = stance_frames(result, got)
    return {"estimator": name, "lag_frames": sp.lag_frames, "delay_ms": 1e3 * sp.lag_s,
            "state_older_than_stamp_ms": 1e3 * sp.residual_delay_s, "stance_frames": len(ks),
            "rms_over_peak_pct": rms_pct(result, ks, [got[k].result.joint_moments for k in ks]),
            "seconds": time.perf_counter() - t0}, sp, got


def offline_parts(result, sp):
    """Per frame the offline drivers (model angles) and foot load, as the solver takes them."""
    d = result.drivers
    parts = {}
    for k in range(len(result.time_s)):
        if not (result.valid[k] and result.load.contact[k]):
            continue
        ds = d.at(k)
        ds.angles = ds.angles - sp.angle_offset
        ld = result.load
        parts[k] = (ds, ExternalLoad(ld.body[k], ld.force_n[k].copy(), ld.cop_m[k].copy(),
                                     np.nan_to_num(ld.free_moment_nm[k]).copy()))
    return parts


def _mix(own: DriverSample, other: DriverSample, fields) -> DriverSample:
    return DriverSample(*[getattr(other if f in fields else own, f).copy() for f in DriverSample.__dataclass_fields__])


def term_table(result, sp, got, extra: dict[str, dict[int, DriverSample]] | None = None) -> list[dict]:
    """The controller's estimate with terms swapped for the offline values (see the module docstring)."""
    parts = offline_parts(result, sp)
    ks = [k for k in stance_frames(result, got) if k in parts]
    solver = InverseDynamicsSolver(sp.model, warm_start="forward_kinematics")
    every = POSE + VELOCITIES + ACCELERATIONS
    rows = [("controller, all its own", (), False),
            ("offline pose", POSE, False), ("offline load", (), True), ("offline velocities", VELOCITIES, False),
            ("offline accelerations", ACCELERATIONS, False),
            ("offline velocities + accelerations", VELOCITIES + ACCELERATIONS, False),
            ("only the pose its own", VELOCITIES + ACCELERATIONS, True),
            ("only the load its own", every, False),
            ("only the velocities its own", POSE + ACCELERATIONS, True),
            ("only the accelerations its own", POSE + VELOCITIES, True)]
    out = []
    for label, fields, offline_load in rows:
        moments, used = [], []
        for k in ks:
            off_d, off_l = parts[k]
            f = got[k]
            try:
                r = solver.solve(_mix(f.drivers, off_d, fields), off_l if offline_load else f.load)
            except LegfootError:
                continue
            moments.append(r.joint_moments)
            used.append(k)
        out.append({"case": label, "frames": len(used), "rms_over_peak_pct": rms_pct(result, used, moments)})
    for label, derivs in (extra or {}).items():  # design alternatives: other sources of the derivatives
        moments, used = [], []
        for k in ks:
            if k not in derivs:
                continue
            d = _mix(got[k].drivers, derivs[k], VELOCITIES + ACCELERATIONS)
            try:
                r = solver.solve(d, got[k].load)
            except LegfootError:
                continue
            moments.append(r.joint_moments)
            used.append(k)
        out.append({"case": label, "frames": len(used), "rms_over_peak_pct": rms_pct(result, used, moments)})
    return out


def alternatives(result, inp, sp_ctrl, got_ctrl, rate: float) -> tuple[dict, list[dict]]:
    """Design alternatives to the controller, solved like it: the derivatives of the fixed-lag
    stream at 67 ms, the newest it has at each frame (``lag_frames`` old), in place of the causal
    ones; and, with the controller's derivatives, the pose and load of the fixed-lag smoother's
    newest estimate (lag 0, the window's end), of the smoother 2 frames back, and of the causal
    stage with 15 Hz markers, compensated (a few frames back), in place of the raw frame's."""
    _, fl = stream(result, inp, stage="fixed_lag", lag_ms=67.0)
    lag = LegProcessor(result.calibration, rate_hz=rate, stage="fixed_lag", lag_ms=67.0).lag_frames
    derivs = {k: fl[k - lag].drivers for k in got_ctrl if k - lag in fl and fl[k - lag].drivers is not None}
    solver = InverseDynamicsSolver(sp_ctrl.model, warm_start="forward_kinematics")
    rows = []
    fast = LegOptions(marker_cutoff_hz=15.0)
    for label, kw in (("fixed-lag window end (lag 0)", {"stage": "fixed_lag", "lag_frames": 0}),
                      ("fixed-lag 2 frames back", {"stage": "fixed_lag", "lag_frames": 2}),
                      ("causal 15 Hz markers, compensated", {"stage": "causal", "options": fast})):
        sp, other = stream(result, inp, **kw)
        delay = sp.lag_frames - (0 if kw["stage"] == "controller" else 1)  # the pose needs no derivative frame
        moments, used = [], []
        for k in stance_frames(result, got_ctrl):
            e = other.get(k)
            if e is None or e.drivers is None or e.load is None:
                continue
            try:
                r = solver.solve(_mix(e.drivers, got_ctrl[k].drivers, VELOCITIES + ACCELERATIONS), e.load)
            except LegfootError:
                continue
            moments.append(r.joint_moments)
            used.append(k)
        rows.append({"case": f"pose + load: {label}, {delay} frames late", "frames": len(used),
                     "delay_frames": delay, "rms_over_peak_pct": rms_pct(result, used, moments)})
    age = sp_ctrl.derivative_delay_frames
    old = {}
    for k in got_ctrl:
        if k - age >= 0 and np.isfinite(result.drivers.angles[k - age]).all():
            old[k] = result.drivers.at(k - age)  # (only its velocities and accelerations are used)
    return {f"offline velocities + accelerations, {age} frames old (as the controller's)": old,
            f"velocities + accelerations: fixed_lag 67 ms, {lag} frames old": derivs}, rows


# ----------------------------------------------------------------------------- main

def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--lags-ms", default="20,33,50,67,100,150,200,250,300",
                    help="fixed_lag lags in ms, comma separated (frames at each rate by filters.lag_frames_for)")
    ap.add_argument("--quick", action="store_true", help="150 Hz only")
    ap.add_argument("--no-synthetic", action="store_true", help="the chiba trials only")
    args = ap.parse_args(argv)
    lags_ms = [float(v) for v in args.lags_ms.split(",") if v.strip()]
    rates = (150.0,) if args.quick else RATES
    t_start = time.perf_counter()
    trials = chiba_trials(rates)
    if not trials:
        print(f"shared data not found: {DATA}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        if not args.no_synthetic:
            trials += synthetic_trials(rates, Path(tmp))
    report = []
    for label, result, inp in trials:
        rate = inp.rate_hz
        rows = []
        for ms in lags_ms:
            rows.append(estimator_row(f"fixed_lag {ms:g} ms", result, inp, stage="fixed_lag", lag_ms=ms)[0])
        rows.append(estimator_row("causal, before", result, inp, stage="causal", compensate_delay=False)[0])
        rows.append(estimator_row("causal, compensated", result, inp, stage="causal")[0])
        row, sp, got = estimator_row("controller", result, inp, stage="controller")
        rows.append(row)
        extra, alt_rows = alternatives(result, inp, sp, got, rate)
        terms = term_table(result, sp, got, extra) + alt_rows
        stance = result.valid & result.load.contact
        peak = np.max(np.abs(result.kinetics.joint_moments[stance]), axis=0)
        report.append({"trial": label, "rate_hz": rate, "stance_frames": int(stance.sum()),
                       "peak_nm": {d: float(v) for d, v in zip(DOF_NAMES, peak)},
                       "estimators": rows, "controller_terms": terms})
    summary = summarize(report, lags_ms)
    doc = {"trials": report, "summary": summary, "seconds": time.perf_counter() - t_start}
    if args.json:
        print(json.dumps(doc))
        return 0
    print_report(doc)
    return 0


def summarize(report, lags_ms) -> list[dict]:
    """Per rate and estimator: the largest RMS % over the trials, per DOF."""
    out = []
    for rate in sorted({t["rate_hz"] for t in report}):
        ts = [t for t in report if t["rate_hz"] == rate]
        for i, row in enumerate(ts[0]["estimators"]):
            worst = {d: float(np.nanmax([t["estimators"][i]["rms_over_peak_pct"][d] for t in ts])) for d in DOF_NAMES}
            out.append({"rate_hz": rate, "estimator": row["estimator"], "delay_ms": row["delay_ms"],
                        "trials": len(ts), "worst_rms_over_peak_pct": worst})
    return out


def _line(name: str, delay, vals: dict, width: int = 38) -> str:
    d = f"{delay:8.1f}" if delay is not None else " " * 8
    return f"  {name:<{width}} {d} " + " ".join(f"{vals[k]:11.2f}" for k in ORDER)


def print_report(doc) -> None:
    head = " ".join(f"{SHORT[k]:>11}" for k in ORDER)
    for t in doc["trials"]:
        print(f"{t['trial']}, {t['rate_hz']:g} Hz: joint moment RMS difference from legfoot process, % of its peak "
              f"({t['estimators'][-1]['stance_frames']} plate-stance frames)")
        print(f"  {'estimator':<38} {'delay ms':>8} {head}")
        print(_line("(offline peak, N·m)", None, t["peak_nm"]))
        for r in t["estimators"]:
            print(_line(r["estimator"], r["delay_ms"], r["rms_over_peak_pct"]))
        print("  controller terms (each swapped for the offline value / alone its own):")
        for r in t["controller_terms"]:
            print(_line("  " + r["case"], None, r["rms_over_peak_pct"], 72))
        print()
    print("Worst over the trials of each rate (RMS % of the peak):")
    print(f"  {'rate':>5} {'estimator':<32} {'delay ms':>8} {head}")
    for s in doc["summary"]:
        print(f"  {s['rate_hz']:5g} {s['estimator']:<32} {s['delay_ms']:8.1f} "
              + " ".join(f"{s['worst_rms_over_peak_pct'][k]:11.2f}" for k in ORDER))
    print(f"({doc['seconds']:.0f} s)")


if __name__ == "__main__":
    sys.exit(main())
