"""``legfoot``: the command line of legfoot_ros.

Subcommands:

* ``legfoot anthropometry``: scale the model to a subject and print the segments, bodies,
  points and vectors (a table, or ``--json``);
* ``legfoot demo``: anthropometry + whole-trial inverse dynamics of the built-in synthetic walk,
  written to ``--out DIR`` (anthropometry.json, results.csv, summary.json);
* ``legfoot calibrate``: a subject model (subject.yaml) from a static trial;
* ``legfoot process``: a recorded trial to joint angles, moments, reaction forces, a recording
  and report figures (``cli_process``);
* ``legfoot recording recover DIR``: finish a recording cut short (``cli_recording``);
* ``legfoot compile-kernels``: build the numerical kernels ahead of time (``build_kernels``);
* ``legfoot conventions``: the table of joint names and sign conventions.

Exit status: 0 success, 1 failure while running, 2 bad command line or subject parameters.
All numerical work is done by ``legfoot_ros.core`` (imported lazily, so ``--help`` is fast);
this module parses arguments, calls the core and formats what it returns.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, NoReturn, Sequence

from legfoot_ros import __version__
from legfoot_ros.cli.arguments import UsageError, output_path

PROG = "legfoot"

SIDES: tuple[str, ...] = ("right", "left")
"""Same as ``legfoot_ros.core.conventions.SIDES`` (repeated here so that ``--help`` does not
import the compiled core; test_cli checks they agree)."""

SUBJECT_FLAGS: dict[str, str] = {
    "mass_kg": "--mass",
    "height_m": "--height",
    "foot_length_m": "--foot-length",
    "side": "--side",
}
"""Core argument names (``InvalidSubjectError.argument``) -> command-line flags."""

DEFAULT_SUBJECT: dict[str, Any] = {"mass_kg": 87.0, "height_m": 1.87, "foot_length_m": 0.27, "side": "right"}
"""The thesis's subject 1 (chapter VI)."""

MAX_CYCLES = 1000
ERROR_LINE_LIMIT = 2000
"""Characters of an error line at most (``core.errors.printable``)."""
G_M_S2 = 9.81
"""Standard gravity used for body weight (the model's default lab gravity is (0, 0, -9.81))."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors raise ``UsageError`` instead of printing the usage block."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: error: {message} (see {self.prog} --help)")


# ---------------------------------------------------------------------------- argument types
def _number(text: str) -> float:
    """A float as typed; range checks are the core's (validate_subject)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def _cycles(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of gait cycles, got {text!r}") from None
    if not 1 <= n <= MAX_CYCLES:
        raise argparse.ArgumentTypeError(f"expected 1 to {MAX_CYCLES} gait cycles, got {n}")
    return n


def _add_subject_options(p: argparse.ArgumentParser, *, required: bool) -> None:
    d = DEFAULT_SUBJECT
    dflt = (lambda key, unit: "" if required else f" (default {d[key]:g} {unit})")  # noqa: E731
    p.add_argument("--mass", dest="mass_kg", type=_number, required=required, default=None if required else d["mass_kg"],
                   metavar="KG", help="body mass in kg" + dflt("mass_kg", "kg"))
    p.add_argument("--height", dest="height_m", type=_number, required=required,
                   default=None if required else d["height_m"], metavar="M",
                   help="body height in m" + dflt("height_m", "m"))
    p.add_argument("--foot-length", dest="foot_length_m", type=_number, required=required,
                   default=None if required else d["foot_length_m"], metavar="M",
                   help="foot length (heel to longest toe) in m" + dflt("foot_length_m", "m"))
    p.add_argument("--side", dest="side", choices=SIDES, required=required,
                   default=None if required else d["side"],
                   help="which leg: right or left (a left leg is the mirror image, y -> -y)"
                        + ("" if required else " (default right)"))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``legfoot`` and its subcommands."""
    top = _Parser(prog=PROG, description="13-DOF leg-and-foot inverse dynamics (legfoot_ros).",
                  epilog="Exit status: 0 success, 1 failure while running, 2 bad arguments. "
                         f"Run '{PROG} COMMAND --help' for the options of a command.")
    top.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = top.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("anthropometry", help="scale the model to a subject and print it",
                       description="Scale the leg-foot model to a subject (thesis table 3.18, tables "
                                   "4.2-4.4) and print segments (length m, mass kg, centre of mass mm, "
                                   "principal inertias kg·m²), bodies, points P1-P9 (mm, model frame) and "
                                   "unit vectors v1-v12.")
    _add_subject_options(p, required=True)
    p.add_argument("--json", action="store_true",
                   help="print the full description as JSON (SI units, named in the keys: _m, _kg, _kgm2)")
    p.set_defaults(handler=cmd_anthropometry)

    p = sub.add_parser("demo", help="the main job on the bundled sample: play it through the node graph",
                       description="Play the bundled sample recording (bags/synthetic_walk: a synthetic walk "
                                   "made by the model, markers with the lab-style labels R_M1.., 1000 Hz plates) "
                                   "through the node graph, as 'legfoot replay' does: calibrate the subject from "
                                   "bags/synthetic_static.tsv, start the dynamics node (fixed lag) and the "
                                   "recorder as separate processes, play the sample in real time and "
                                   "write DIR/recording/ (rosbag2 MCAP), DIR/legfoot.rrd and DIR/summary.json. "
                                   "With --offline: scale the model, generate the built-in synthetic walk, run "
                                   "whole-trial inverse dynamics in this process and write "
                                   "DIR/anthropometry.json, DIR/results.csv and DIR/summary.json (the subject "
                                   "options apply only there; the default subject is the thesis's subject 1).")
    p.add_argument("--out", type=output_path, required=True, metavar="DIR",
                   help="output directory (created if missing; the files the demo writes are overwritten, and "
                        "DIR/recording/ when legfoot wrote it: a recording of another tool is refused)")
    from legfoot_ros.cli.arguments import add_overwrite_option
    add_overwrite_option(p, "an existing DIR/recording/ that another tool wrote (the graph demo)")
    p.add_argument("--offline", action="store_true",
                   help="whole-trial inverse dynamics of the built-in walk in this process, no node graph")
    p.add_argument("--rate", type=float, default=1.0, metavar="R", help="replay rate factor for the graph (default 1)")
    from legfoot_ros.cli.replay import _late_ms, add_namespace_option
    from legfoot_ros.run.graph import LATE_MS
    add_namespace_option(p)
    p.add_argument("--late-ms", type=_late_ms, default=LATE_MS, metavar="MS",
                   help=f"the graph's late bound, as for replay (default {LATE_MS:g})")
    _add_subject_options(p, required=False)
    p.add_argument("--cycles", type=_cycles, default=2, metavar="N",
                   help="number of gait cycles of 1.1 s each (default 2)")
    p.set_defaults(handler=cmd_demo)

    from legfoot_ros.cli.process import add_parsers
    add_parsers(sub)
    from legfoot_ros.cli.normative import add_parsers as add_normative
    add_normative(sub)
    from legfoot_ros.cli.synth import add_parsers as add_synth
    add_synth(sub)
    from legfoot_ros.cli.replay import add_parsers as add_replay
    add_replay(sub)
    from legfoot_ros.cli.qtm import add_parsers as add_qtm
    add_qtm(sub)
    from legfoot_ros.cli.live import add_parsers as add_live
    add_live(sub)
    from legfoot_ros.cli.discovery import add_parsers as add_discovery
    add_discovery(sub)
    from legfoot_ros.cli.recording import add_parsers as add_recording
    add_recording(sub)

    p = sub.add_parser("compile-kernels", help="build the numerical kernels ahead of time (once after installing)",
                       description="Build every numerical kernel the commands and nodes use ahead of time into one "
                                   "extension module beside the package's sources (numba's AOT compiler; a minute "
                                   "or two on 2 cores, once: ./dev env, pip install and colcon build run it). "
                                   "Without it legfoot compiles them with numba at run time and says so. Does "
                                   "nothing when the built module is current for these sources and this CPU.")
    p.add_argument("--force", action="store_true", help="build them again")
    p.add_argument("--check", action="store_true",
                   help="only say whether they are built (exit 0) or not (exit 1); build nothing")
    p.add_argument("--quiet", action="store_true", help="print nothing when there is nothing to do")
    p.set_defaults(handler=cmd_compile_kernels)

    p = sub.add_parser("conventions", help="print the joint names and sign conventions",
                       description="Print the table of degrees of freedom, axes and sign conventions "
                                   "(angles in rad/deg, moments in N·m, Winter's convention) as Markdown.")
    p.set_defaults(handler=cmd_conventions)
    return top


# ---------------------------------------------------------------------------- helpers
def _scale(args: argparse.Namespace):
    """scale_subject from the parsed options; InvalidSubjectError propagates."""
    from legfoot_ros.core import scale_subject
    return scale_subject(args.mass_kg, args.height_m, args.foot_length_m, args.side)


def _subject_error_message(prog: str, err: Exception) -> str:
    """One line naming the flag as the user typed it instead of the core's argument name."""
    argument = getattr(err, "argument", "")
    text = str(err)
    if argument and text.startswith(f"{argument}: "):
        text = text[len(argument) + 2:]
    flag = SUBJECT_FLAGS.get(argument, argument)
    return f"{prog}: error: {flag}: {text}" if flag else f"{prog}: error: {text}"


def _fmt_num(x: float, fmt: str) -> str:
    """format(x, fmt) without a "-0.00" for values that round to zero."""
    s = format(x, fmt)
    return format(0.0, fmt) if float(s) == 0.0 else s


def _fmt_vec(v: Sequence[float], scale: float = 1.0, fmt: str = "8.2f") -> str:
    return " ".join(_fmt_num(float(x) * scale, fmt) for x in v)


def anthropometry_table(anth) -> str:
    """A readable, aligned text table of an ``Anthropometry``."""
    from legfoot_ros.core.anthropometry import POINT_NAMES, VECTOR_NAMES
    s = anth.subject
    out = [f"Subject: {s.mass_kg:g} kg, {s.height_m:g} m, foot length {s.foot_length_m:g} m, {s.side} leg",
           "Model frame of the reference pose: origin talocrural joint P8, x forward, y left, z up.",
           "",
           "Segments (table 3.18; CoM relative to the adjacent joint; inertias principal, about the CoM)",
           f"  {'segment':<9} {'length m':>9} {'mass kg':>8} {'rel. to':>11}   {'CoM x y z mm':^26}"
           f"   {'Ixx':>10} {'Iyy':>10} {'Izz':>10}  kg·m²"]
    for name, seg in anth.segments.items():
        out.append(f"  {name:<9} {seg.length_m:9.4f} {seg.mass_kg:8.4f} {seg.adjacent_joint:>11}   "
                   f"{_fmt_vec(seg.com_m, 1000.0)}   " + " ".join(f"{i:10.3e}" for i in seg.inertia_kgm2))
    out += ["",
            "Bodies (split segments carry half the mass and inertia; CoM in the model frame)",
            f"  {'#':>1} {'body':<10} {'segment':<9} {'mass kg':>8}   {'CoM x y z mm':^26}"
            f"   {'Ixx':>10} {'Iyy':>10} {'Izz':>10}  kg·m²   points / vectors"]
    for b in anth.bodies:
        out.append(f"  {b.index:>1} {b.name:<10} {b.segment:<9} {b.mass_kg:8.4f}   {_fmt_vec(b.com_m, 1000.0)}   "
                   + " ".join(f"{i:10.3e}" for i in b.inertia_kgm2)
                   + f"   {', '.join(b.points)} / {', '.join(b.vectors)}")
    out += ["", "Points (model frame, mm)", f"  {'':<4}{'name':<20} {'x':>8} {'y':>8} {'z':>8}"]
    for p, xyz in anth.points.items():
        out.append(f"  {p:<4}{POINT_NAMES[p]:<20} {_fmt_vec(xyz, 1000.0)}")
    out += ["", "Unit vectors (model frame)", f"  {'':<4}{'name':<26} {'x':>8} {'y':>8} {'z':>8}"]
    for v, xyz in anth.vectors.items():
        out.append(f"  {v:<4}{VECTOR_NAMES[v]:<26} {_fmt_vec(xyz, fmt='8.4f')}")
    if anth.notes:
        out += ["", "Notes"] + [f"  - {n}" for n in anth.notes]
    return "\n".join(out)


def write_demo_results(path: Path, model, trial, result, mass_kg: float, grf) -> None:
    """results.csv of the demo: the columns of ``legfoot process`` (``process_outputs``), every
    frame with kinetics; the progression frame from the ankle point's travel."""
    import numpy as np
    from legfoot_ros.outputs.process_outputs import ResultColumns, write_results_table
    from legfoot_ros.core.model import SLOTS
    from legfoot_ros.core.power import joint_power
    from legfoot_ros.core.progression import progression_frame

    n = len(result.time_s)
    qs = result.q.reshape(n, -1, 3)
    frame = progression_frame(qs[:, SLOTS.index("P8")], source="synthetic walk")
    free = np.array([ld.free_moment[2] if ld is not None else np.nan for ld in trial.loads])
    write_results_table(path, ResultColumns.build(
        time_s=result.time_s, gait_phase_pct=100.0 * np.asarray(trial.gait_phase), angles_rad=result.joint_angles,
        angular_velocity_rad_s=trial.drivers.angular_velocity, moments_nm=result.joint_moments,
        power_w=joint_power(result.joint_torques, trial.drivers.angular_velocity, model.anatomical_sign),
        mass_kg=mass_kg, reaction_forces_n=result.reaction_forces,
        reaction_forces_proximal_n=result.reaction_forces_local, knee_force_n=result.knee_force,
        knee_moment_nm=result.knee_moment, grf_n=grf, cop_m=trial.cop_m, free_moment_z_nm=free, progression=frame,
        loaded_body=list(trial.loaded_body), kinetics=np.ones(n, dtype=bool), quality=np.zeros(n, dtype=int),
        residual=result.residual))


def demo_summary(model, trial, result, grf, processing_s: float, cycles: int) -> dict[str, Any]:
    """summary.json: peaks per DOF, GRF, residual and the whole-system force balance."""
    import numpy as np
    from legfoot_ros.core import DOF_NAMES
    subject = model.anthropometry.subject
    mass = subject.mass_kg
    n = len(result.time_s)
    dofs: dict[str, Any] = {}
    for j, dof in enumerate(DOF_NAMES):
        mom = result.joint_moments[:, j]
        ang = np.degrees(result.joint_angles[:, j])
        pos, neg = max(float(mom.max()), 0.0), min(float(mom.min()), 0.0)
        dofs[dof] = {"peak_positive_moment_nm": pos, "peak_negative_moment_nm": neg,
                     "peak_positive_moment_nm_per_kg": pos / mass, "peak_negative_moment_nm_per_kg": neg / mass,
                     "angle_min_deg": float(ang.min()), "angle_max_deg": float(ang.max()),
                     "angle_range_deg": float(ang.max() - ang.min())}
    # Newton for the whole leg-foot system: sum m_i a_i = GRF + M g + knee force (thigh on leg)
    com_acc = model.com_positions(result.qdd)                    # (N, 6, 3)
    momentum_rate = np.einsum("b,nbi->ni", model.body_masses, com_acc)
    external = grf + model.total_mass * model.gravity + result.knee_force
    balance = np.linalg.norm(momentum_rate - external, axis=1)
    dt = np.diff(result.time_s)
    return {
        "motion": "synthetic",
        "note": "The motion is the built-in synthetic walk (legfoot_ros.core.synthetic), plausible "
                "but not measured: the numbers demonstrate the pipeline, they are not gait data.",
        "subject": {"mass_kg": mass, "height_m": subject.height_m, "foot_length_m": subject.foot_length_m},
        "side": subject.side,
        "frames": n,
        "rate_hz": round(float(1.0 / np.median(dt)), 6) if n > 1 else None,
        "duration_s": float(result.time_s[-1] - result.time_s[0]) if n else 0.0,
        "gait_cycles": cycles,
        "units": "moments N·m (Winter: plantarflexion, eversion, adduction, lateral->medial +) and N·m/kg; "
                 "angles deg (dorsiflexion, abduction, inversion, medial->lateral +)",
        "dofs": dofs,
        "peak_vertical_grf_bw": float(grf[:, 2].max() / (mass * G_M_S2)) if n else 0.0,
        "max_constraint_residual": float(result.residual.max()),
        "balance_error_max_n": float(balance.max()),
        "balance_error_definition": "max over frames of |sum_i m_i a_i - (GRF + M g + knee force)|, N",
        "processing_time_s": processing_s,
        "frames_per_s": n / processing_s if processing_s > 0 else None,
        "processing_note": "wall time of inverse_dynamics_trial in this process, including loading the "
                           "compiled kernels on first use",
    }


# ---------------------------------------------------------------------------- subcommands
def cmd_anthropometry(args: argparse.Namespace) -> int:
    """Print the scaled anthropometry as a table or JSON."""
    anth = _scale(args)
    if args.json:
        print(json.dumps(anth.to_dict(), indent=2))
    else:
        print(anthropometry_table(anth))
    return 0


def sample_dir() -> Path:
    """The bundled sample: ``bags/`` of the source tree, or ``share/legfoot_ros/bags`` of an
    installed package (pip or colcon)."""
    here = Path(__file__).resolve().parents[2] / "bags"
    if (here / "synthetic_walk" / "metadata.yaml").is_file():
        return here
    for prefix in (Path(sys.prefix), *(Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p)):
        cand = prefix / "share" / "legfoot_ros" / "bags"
        if (cand / "synthetic_walk" / "metadata.yaml").is_file():
            return cand
    raise UsageError(f"{PROG} demo: error: the bundled sample (bags/synthetic_walk) was not found next to the "
                     f"package ({here}) nor in share/legfoot_ros/bags")


def cmd_demo(args: argparse.Namespace) -> int:
    """The bundled sample through the node graph (default), or with --offline anthropometry +
    whole-trial inverse dynamics of the built-in synthetic walk, written to --out."""
    if not args.offline:
        flags = {"mass_kg": "--mass", "height_m": "--height", "foot_length_m": "--foot-length", "side": "--side"}
        given = [flag for key, flag in flags.items() if getattr(args, key) != DEFAULT_SUBJECT[key]]
        if args.cycles != 2:
            given.append("--cycles")
        if given:
            raise UsageError(f"{PROG} demo: error: {', '.join(given)}: these options apply to --offline only "
                             "(the bundled sample has its own subject and length)")
        bags = sample_dir()
        if not args.overwrite:  # its own earlier output goes (a recording legfoot wrote), nothing else
            from legfoot_ros.cli.arguments import check_output_dir, remove_own_recording
            check_output_dir(args.out, f"{PROG} demo", overwrite=False, recordings=(args.out / "recording",),
                             replace_own=True)
            remove_own_recording(args.out / "recording")
        return main(["replay", str(bags / "synthetic_walk"), "--markers", "legfoot_synthetic", "--static",
                     str(bags / "synthetic_static.tsv"), "--out", str(args.out), "--rate", str(args.rate),
                     "--namespace", args.namespace, "--late-ms", f"{args.late_ms:g}",
                     *(["--overwrite"] if args.overwrite else [])])
    import numpy as np
    anth = _scale(args)
    from legfoot_ros.core import LegFootModel, inverse_dynamics_trial
    from legfoot_ros.core.synthetic import synthetic_walk

    out: Path = args.out
    from legfoot_ros.cli.arguments import check_output_dir
    check_output_dir(out, f"{PROG} demo", overwrite=args.overwrite)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"{PROG} demo: error: --out: cannot create directory {str(out)!r}: "
                         f"{e.strerror or e}") from None
    model = LegFootModel(anth)
    trial = synthetic_walk(model, cycles=args.cycles)
    t0 = time.perf_counter()
    result = inverse_dynamics_trial(model, trial.time_s, trial.drivers, trial.loads)
    processing_s = time.perf_counter() - t0
    # the force actually applied to the model in each frame (zero where no load is given)
    grf = np.array([ld.force if ld is not None else np.zeros(3) for ld in trial.loads], dtype=float)
    summary = demo_summary(model, trial, result, grf, processing_s, args.cycles)
    summary["files"] = {"anthropometry": "anthropometry.json", "results": "results.csv", "summary": "summary.json"}

    (out / "anthropometry.json").write_text(json.dumps(anth.to_dict(), indent=2) + "\n", encoding="utf-8")
    write_demo_results(out / "results.csv", model, trial, result, anth.subject.mass_kg, grf)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")

    s = anth.subject
    tc = summary["dofs"]["talocrural_flexion"]
    print(f"legfoot demo: synthetic walk (not measured), {s.side} leg, {s.mass_kg:g} kg, {s.height_m:g} m, "
          f"foot {s.foot_length_m:g} m")
    lines = [
        ("frames", f"{summary['frames']} at {summary['rate_hz']:g} Hz ({args.cycles} gait cycles, "
                   f"{summary['duration_s']:.2f} s)"),
        ("peak talocrural moment", f"{tc['peak_positive_moment_nm_per_kg']:.3f} N·m/kg plantarflexion "
                                   f"({tc['peak_positive_moment_nm']:.1f} N·m)"),
        ("peak vertical GRF", f"{summary['peak_vertical_grf_bw']:.3f} BW"),
        ("force balance error", f"{summary['balance_error_max_n']:.2e} N (max over frames)"),
        ("max constraint residual", f"{summary['max_constraint_residual']:.2e}"),
        ("inverse dynamics", f"{processing_s * 1000:.1f} ms ({summary['frames_per_s']:.0f} frames/s)"),
        ("files", f"{out}/anthropometry.json, results.csv, summary.json"),
    ]
    for label, text in lines:
        print(f"  {label:<25}{text}")
    return 0


def cmd_compile_kernels(args: argparse.Namespace) -> int:
    """Build the kernels ahead of time (``cli.build_kernels``, in a process of its own: it compiles
    with numba's JIT, which this process may not use)."""
    import subprocess

    flags = [f for f, on in (("--force", args.force), ("--check", args.check), ("--quiet", args.quiet)) if on]
    return subprocess.run([sys.executable, "-m", "legfoot_ros.cli.build_kernels", *flags,
                           "--prog", f"{PROG} compile-kernels"]).returncode


def cmd_conventions(args: argparse.Namespace) -> int:
    """Print the sign-convention table."""
    from legfoot_ros.core.conventions import conventions_markdown
    print(conventions_markdown())
    return 0


# ---------------------------------------------------------------------------- entry point
def _silence_stdout() -> None:
    """After a closed pipe, point stdout at /dev/null so the interpreter's final flush is quiet."""
    import os
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def main(argv: list[str] | None = None) -> int:
    """Run ``legfoot``; returns the exit status (0, 1 or 2) instead of raising SystemExit."""
    parser = build_parser()
    try:
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:  # --help, --version
            return e.code if isinstance(e.code, int) else 0
        from legfoot_ros.core.errors import InvalidSubjectError, LegfootError, printable
        try:
            return args.handler(args)
        except InvalidSubjectError as e:
            print(_subject_error_message(f"{PROG} {args.command}", e), file=sys.stderr)
            return 2
        except LegfootError as e:  # one line, printable: a damaged file's text is escaped, never raw
            # core.guards (numba) is not imported here for every command: what raised its error imported it
            guards = sys.modules.get("legfoot_ros.core.guards")
            if getattr(e, "refused", False) or (guards is not None and isinstance(e, guards.InputRefusedError)):
                # implausible inputs (wrong side, a static that moves), a ROS domain another run holds: refused
                print(f"{PROG} {args.command}: refused: {printable(e, ERROR_LINE_LIMIT)}", file=sys.stderr)
                return 2
            print(f"{PROG} {args.command}: error: {printable(e, ERROR_LINE_LIMIT)}", file=sys.stderr)
            return 1
        except RuntimeError as e:
            if "no locator available" not in str(e):  # numba: no writable cache directory for a kernel
                raise
            from legfoot_ros.core.kernels.compiled import NO_CACHE_DIR
            print(f"{PROG} {args.command}: error: {NO_CACHE_DIR} (numba: {e})", file=sys.stderr)
            return 1
        except BrokenPipeError:  # e.g. `legfoot anthropometry ... | head`
            _silence_stdout()
            return 0
        except OSError as e:
            print(f"{PROG} {args.command}: error: {e}", file=sys.stderr)
            return 1
    except UsageError as e:
        print(e, file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
