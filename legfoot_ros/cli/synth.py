"""``legfoot synth``: regenerate the bundled synthetic sample (``bags/``)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from legfoot_ros.cli.arguments import output_path

MAX_CYCLES = 100
DEFAULTS = {"cycles": 3, "rate_hz": 100.0, "seed": 0}
"""The arguments of the shipped sample (``legfoot synth --out bags``)."""


def _cycles(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of gait cycles, got {text!r}") from None
    if not 3 <= n <= MAX_CYCLES:
        raise argparse.ArgumentTypeError(f"expected 3 to {MAX_CYCLES} gait cycles (both force plates are stepped "
                                         f"on inside the trial), got {n}")
    return n


def _rate(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a camera rate in Hz, got {text!r}") from None
    if not (math.isfinite(v) and 10.0 <= v <= 1000.0):
        raise argparse.ArgumentTypeError(f"expected a camera rate of 10 to 1000 Hz, got {text!r}")
    return v


def _seed(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {n}")
    return n


def add_parsers(sub) -> None:
    """Register ``synth`` on the ``legfoot`` subparsers."""
    p = sub.add_parser("synth", help="regenerate the bundled synthetic sample recording (bags/)",
                       description="Write the synthetic walking sample that the model makes itself: both legs "
                                   "walking (forward kinematics of the built-in joint-angle curves, the foot "
                                   "rolling on the floor), the 13 protocol markers with 0.3 mm noise and short "
                                   "gaps, two force plates with a heel-to-toe centre of pressure. Writes "
                                   "DIR/synthetic_walk/ (rosbag2 MCAP), DIR/synthetic_walk.tsv with its force "
                                   "files _f_1.tsv and _f_2.tsv (QTM TSV), DIR/synthetic_static.tsv (the static "
                                   "trial) and DIR/README.md. The defaults give the shipped sample exactly; "
                                   "the same arguments always give identical files.")
    p.add_argument("--out", type=output_path, default=Path("bags"), metavar="DIR",
                   help="output directory (default: bags; created if missing, the sample's files are replaced)")
    p.add_argument("--cycles", type=_cycles, default=DEFAULTS["cycles"], metavar="N",
                   help=f"gait cycles of 1.1 s (default {DEFAULTS['cycles']}; at least 3)")
    p.add_argument("--rate", dest="rate_hz", type=_rate, default=DEFAULTS["rate_hz"], metavar="HZ",
                   help=f"camera (marker) rate in Hz (default {DEFAULTS['rate_hz']:g}; plates at 1000 Hz)")
    p.add_argument("--seed", type=_seed, default=DEFAULTS["seed"], metavar="S",
                   help=f"seed of the marker noise (default {DEFAULTS['seed']})")
    p.set_defaults(handler=cmd_synth)


def cmd_synth(args: argparse.Namespace) -> int:
    """legfoot synth [--out DIR] [--cycles N] [--rate HZ] [--seed S]"""
    from legfoot_ros.files.synth import write_sample

    written = write_sample(args.out, cycles=args.cycles, rate_hz=args.rate_hz, seed=args.seed)
    total = 0
    for p in written:
        total += sum(f.stat().st_size for f in p.iterdir()) if p.is_dir() else p.stat().st_size
    print(f"legfoot synth: synthetic walk (not measured), {args.cycles} gait cycles, markers at "
          f"{args.rate_hz:g} Hz, seed {args.seed}")
    for p in written:
        print(f"  wrote {p}{'/' if p.is_dir() else ''}")
    print(f"  total {total / 1e6:.2f} MB")
    return 0
