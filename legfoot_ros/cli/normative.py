"""``legfoot normative build``: normative bands from a lab's control trials."""

from __future__ import annotations

import argparse
from pathlib import Path

from legfoot_ros.cli.arguments import output_path, subject_number
from legfoot_ros.core.errors import LegfootError

MAX_MASS_FACTOR = 1.8
MAX_HEIGHT_FACTOR = 1.25
"""``core.normative``'s factors, repeated here so that building the parser loads no compiled
core (test_normative checks they agree)."""


def _age_range(text: str) -> tuple[float, float]:
    """--age: 'Y' or 'MIN-MAX' years, 0 to 120."""
    parts = text.split("-")
    try:
        lo, hi = (float(parts[0]), float(parts[-1])) if len(parts) <= 2 else (None, None)
    except ValueError:
        lo = hi = None
    if lo is None or hi is None or not (0 <= lo <= hi <= 120):
        raise argparse.ArgumentTypeError(f"expected years as a number or MIN-MAX within 0-120, got {text!r}")
    return lo, hi


def add_parsers(sub) -> None:
    """Register ``normative build`` on the ``legfoot`` subparsers."""
    p = sub.add_parser("normative", help="normative bands from a lab's control trials",
                       description="Normative bands (mean ± SD on the gait cycle) for 'legfoot process "
                                   "--normative'.")
    nsub = p.add_subparsers(dest="normative_command", metavar="COMMAND", required=True)
    b = nsub.add_parser("build", help="build a band file from control trials",
                        description="Process each control trial (both legs where the map and the trial have "
                                    "them, as 'legfoot process' does) and pool every stride's angles (deg), "
                                    "moments (N·m/kg) and powers (W/kg) on 0..100 % of the gait cycle into a "
                                    "mean and SD per curve. Kinetic curves come from strides whose stance was "
                                    "measured by a plate. Each trial's subject mass and height come from its "
                                    "file (or --mass/--height for all).")
    b.add_argument("trials", type=Path, nargs="+", metavar="TRIAL", help="control walking trials")
    b.add_argument("--markers", required=True, metavar="MAP", help="marker map (name or YAML file)")
    b.add_argument("--side", choices=("both", "right", "left"), default="both",
                   help="legs to pool (default both: each trial's legs that the map finds)")
    b.add_argument("--mass", dest="mass_kg", type=subject_number("mass_kg"), metavar="KG",
                   help="body mass for every trial, kg, 2 to 400")
    b.add_argument("--height", dest="height_m", type=subject_number("height_m"), metavar="M",
                   help="body height for every trial, m, 0.4 to 2.8")
    b.add_argument("--age", dest="age_years", type=_age_range, metavar="YEARS",
                   help="the controls' age, years: one number or MIN-MAX (the files carry none); recorded in the "
                        "band file")
    b.add_argument("--allow-mixed", action="store_true",
                   help=f"pool subjects whose mass differs by more than {MAX_MASS_FACTOR:g}x or height by more than "
                        f"{MAX_HEIGHT_FACTOR:g}x (refused without it: one band, one group of subjects)")
    b.add_argument("--static", action="append", type=Path, default=None, metavar="STATIC",
                   help="static trial to calibrate from (angles zero at its pose, as 'legfoot process --static'): "
                        "once for every trial, or once per trial in the trials' order; without it each trial's "
                        "angles are zero at its aligned marker frames")
    b.add_argument("--out", type=output_path, required=True, metavar="FILE", help="band file to write (JSON)")
    b.set_defaults(handler=cmd_normative_build)


def cmd_normative_build(args: argparse.Namespace) -> int:
    """legfoot normative build TRIAL... --markers MAP --out FILE"""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.normative_file import write_bands
    from legfoot_ros.outputs.process_outputs import mean_walking_speed
    from legfoot_ros.outputs.process_spatiotemporal import spatiotemporal_summary
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.cli.trial import _subject_numbers
    from legfoot_ros.core.normative import POINTS, BandConditions, build_bands, check_subjects, value_range
    from legfoot_ros.core.pipeline import MappedTrial, legs_in_trial, process_trial, select_side, stride_curves

    mmap = load_marker_map(args.markers)
    statics = args.static or []
    if len(statics) not in (0, 1, len(args.trials)):
        raise LegfootError(f"--static given {len(statics)} times for {len(args.trials)} trials: give it once (one "
                           f"subject) or once per trial, in the trials' order")
    read_static = {p: read_trial(p) for p in dict.fromkeys(statics)}
    trials = []
    for k, path in enumerate(args.trials):  # every subject is known before anything is processed
        trial = read_trial(path)
        static = read_static[statics[k if len(statics) > 1 else 0]] if statics else None
        trials.append((path, trial, static, *_subject_numbers(args, trial.subject, path)))
    mixed = check_subjects([(str(p), m, h) for p, _, _, m, h in trials], allow_mixed=args.allow_mixed)
    pooled: dict[str, list] = {}
    used = []
    for path, trial, static, mass, height in trials:
        mapped = MappedTrial(trial, mmap, static)  # the map applied once per side of the trial
        legs = legs_in_trial(mapped, mmap, static=static) if args.side == "both" else [args.side]
        if not legs:
            raise LegfootError(f"{path}: marker map {mmap.name!r} finds no leg's markers in the trial")
        for side in legs:
            select_side(mapped, mmap, side, static=static)  # the geometry confirms the leg
            result = process_trial(mapped, mmap, side, mass_kg=mass, height_m=height, static=static)
            curves = stride_curves(result, POINTS)
            for key, strides in curves.items():
                pooled.setdefault(key, []).extend(strides)
            used.append({"trial": str(path), "side": side, "strides": len(result.included_strides),
                         "kinetic_strides": len(curves.get("moments.talocrural_flexion", [])),
                         "mass_kg": mass, "height_m": height, "angle_zero": result.calibration.angle_zero,
                         "static": None if static is None else str(static.source),
                         "walking_speed_m_s": mean_walking_speed(spatiotemporal_summary(result), side),
                         "not_measured": sorted(result.not_measured)})
    zeros = sorted({u["angle_zero"] for u in used})
    if len(zeros) > 1:
        raise LegfootError(f"the control legs' angles are zeroed differently ({' and '.join(zeros)}): one band, one "
                           f"convention")
    bands = build_bands(pooled)
    if not bands:
        raise LegfootError("no curve has two strides: give more control trials (or trials with strides on the "
                           "plates)")
    conditions = BandConditions(mmap.name, zeros[0], value_range([u["mass_kg"] for u in used]),
                                value_range([u["height_m"] for u in used]), args.age_years,
                                value_range([u["walking_speed_m_s"] for u in used]), bool(mixed))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_bands(args.out, bands, points=POINTS, built_from={"markers": mmap.name, "legs": used, "notes": mixed},
                conditions=conditions)
    print(f"legfoot normative build: {len(used)} legs of {len(args.trials)} trials, "
          f"{sum(u['strides'] for u in used)} strides ({sum(u['kinetic_strides'] for u in used)} with kinetics)")
    print(f"  curves  {len(bands)} (angles {sum(k.startswith('angles') for k in bands)}, moments "
          f"{sum(k.startswith('moments') for k in bands)}, powers {sum(k.startswith('powers') for k in bands)})")
    print(f"  subjects {_span(conditions.mass_kg, 'kg')}, {_span(conditions.height_m, 'm')}, age "
          f"{_span(conditions.age_years, 'years') if conditions.age_years else 'not given (--age)'}; walking "
          f"{_span(conditions.speed_m_s, 'm/s')}; angles zero at {zeros[0]}")
    for note in mixed:
        print(f"  note    {note}")
    print(f"  wrote   {args.out}")
    return 0


def _span(r: tuple[float, float] | None, unit: str) -> str:
    """A range as 'MIN-MAX UNIT' (one value when min = max)."""
    if r is None:
        return f"? {unit}"
    return f"{r[0]:.4g} {unit}" if r[0] == r[1] else f"{r[0]:.4g}-{r[1]:.4g} {unit}"
