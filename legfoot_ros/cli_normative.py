"""``legfoot normative build``: normative bands from a lab's control trials."""

from __future__ import annotations

import argparse
from pathlib import Path

from legfoot_ros.cli_types import output_path, subject_number
from legfoot_ros.core.errors import LegfootError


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
    b.add_argument("--out", type=output_path, required=True, metavar="FILE", help="band file to write (JSON)")
    b.set_defaults(handler=cmd_normative_build)


def cmd_normative_build(args: argparse.Namespace) -> int:
    """legfoot normative build TRIAL... --markers MAP --out FILE"""
    from legfoot_ros.adapters.marker_maps import load_marker_map
    from legfoot_ros.adapters.normative_file import write_bands
    from legfoot_ros.adapters.readers import read_trial
    from legfoot_ros.cli_process import _subject_numbers
    from legfoot_ros.core.normative import POINTS, build_bands
    from legfoot_ros.pipeline import legs_in_trial, process_trial, select_side, stride_curves

    mmap = load_marker_map(args.markers)
    pooled: dict[str, list] = {}
    used = []
    for path in args.trials:
        trial = read_trial(path)
        mass, height = _subject_numbers(args, trial.subject, path)
        legs = legs_in_trial(trial, mmap) if args.side == "both" else [args.side]
        if not legs:
            raise LegfootError(f"{path}: marker map {mmap.name!r} finds no leg's markers in the trial")
        for side in legs:
            select_side(trial, mmap, side)  # the geometry confirms the leg
            result = process_trial(trial, mmap, side, mass_kg=mass, height_m=height)
            curves = stride_curves(result, POINTS)
            for key, strides in curves.items():
                pooled.setdefault(key, []).extend(strides)
            used.append({"trial": str(path), "side": side, "strides": len(result.included_strides),
                         "kinetic_strides": len(curves.get("moments.talocrural_flexion", []))})
    bands = build_bands(pooled)
    if not bands:
        raise LegfootError("no curve has two strides: give more control trials (or trials with strides on the "
                           "plates)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_bands(args.out, bands, points=POINTS, built_from={"markers": mmap.name, "legs": used})
    print(f"legfoot normative build: {len(used)} legs of {len(args.trials)} trials, "
          f"{sum(u['strides'] for u in used)} strides ({sum(u['kinetic_strides'] for u in used)} with kinetics)")
    print(f"  curves  {len(bands)} (angles {sum(k.startswith('angles') for k in bands)}, moments "
          f"{sum(k.startswith('moments') for k in bands)}, powers {sum(k.startswith('powers') for k in bands)})")
    print(f"  wrote   {args.out}")
    return 0
