"""``legfoot replay``: play a recording or capture file through the node graph (separate processes).

Counts the force plates of INPUT (every plate is read unless --plates says fewer), starts
``legfoot_dynamics``, ``legfoot_filter`` and ``legfoot_recorder``, waits until each says on
its ready topic that it is up and hears what it must (the graph is ready), then starts
``legfoot_marker_source`` (which waits for its subscribers, so no frame is lost to discovery),
waits for the source to finish and the dynamics node's done message, stops the nodes with
SIGINT, and writes DIR/summary.json (frames in and out per node, lags, latency) beside
DIR/recording/ (rosbag2 MCAP) and DIR/legfoot.rrd. DDS discovery stays on this machine unless
ROS_AUTOMATIC_DISCOVERY_RANGE is set otherwise in the environment (or ROS_DISCOVERY_SERVER names
a discovery server). --nodes runs part of the graph here, the rest on other hosts (docs/network.md); without the source here the run ends when the dynamics node says done.

Readiness and the end of the run come through ROS (``nodes._watch.GraphWatch``: the ready and
done topics of ``legfoot_ros.wire``), never from the nodes' log text. The launcher owns its nodes
(``nodes._parent``: they stop when it ends, however it ends); SIGINT, SIGTERM and SIGHUP stop the
run as its end does (``runner.StopSignals``), and a run refuses to start beside the nodes of another
run on its domain and namespace (``runner.check_no_other_run``). The run itself is
``runner.run_graph``; this module parses the command and calls it.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from contextlib import ExitStack
from pathlib import Path

from legfoot_ros.cli.arguments import (add_marker_units_option, add_overwrite_option, check_output_dir, file_subject_number,
                                  output_path, subject_number, subject_overrides_error)
from legfoot_ros.core.errors import LegfootError
from legfoot_ros.run.runner import NODE_ROLES, clean_logs, run_env


def add_parsers(sub) -> None:
    p = sub.add_parser("replay", help="play a trial through the node graph (source, filter, dynamics, recorder)",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("input", type=Path, metavar="INPUT", help="rosbag2 recording or capture file (.c3d, .tsv, .trc)")
    p.add_argument("--out", type=output_path, required=True, metavar="DIR", help="output directory")
    add_overwrite_option(p, "an existing DIR/recording/")
    p.add_argument("--markers", required=True, metavar="MAP", help="marker map (shipped name or YAML)")
    who = p.add_mutually_exclusive_group()
    who.add_argument("--subject", type=Path, metavar="YAML", help="subject file from 'legfoot calibrate'")
    who.add_argument("--static", type=Path, metavar="STATIC", help="static trial to calibrate from")
    add_subjects_option(who)
    from legfoot_ros.wire import JOINT_STATES_TOPIC, leg_topic

    p.add_argument("--side", choices=("right", "left", "auto", "both"), default="right",
                   help="leg to calibrate (default right; auto: from the map and the marker geometry); both: both "
                        "legs at once, one dynamics node per leg in <namespace>/right and <namespace>/left "
                        f"(their topics {leg_topic(JOINT_STATES_TOPIC, 'right')}, ...), each calibrated from --static "
                        "or INPUT")
    p.add_argument("--mass", dest="mass_kg", type=subject_number("mass_kg"), metavar="KG",
                   help="body mass, kg, 2 to 400 (default: the file's; not with --subject)")
    p.add_argument("--height", dest="height_m", type=subject_number("height_m"), metavar="M",
                   help="body height, m, 0.4 to 2.8 (default: the file's; not with --subject)")
    add_marker_units_option(p)
    p.add_argument("--rate", type=float, default=1.0, metavar="R", help="replay rate factor (1 = real time)")
    p.add_argument("--loop-for", type=float, default=None, metavar="S",
                   help="play INPUT again and again until S seconds of wall time have passed (the pass under "
                        "way is completed; stamps keep increasing): a soak run")
    add_lag_options(p)
    add_plates_option(p, "INPUT has")
    p.add_argument("--no-rrd", action="store_true", help="do not write DIR/legfoot.rrd")
    add_namespace_option(p)
    add_filter_in_option(p)
    p.add_argument("--no-recorder", action="store_true",
                   help="run the graph without the recorder (no DIR/recording/: only the summary; benchmarks)")
    add_nodes_option(p)
    p.add_argument("--duration", type=_seconds, default=None, metavar="S",
                   help="with --nodes without source: stop after S seconds at the latest (default: when the "
                        "dynamics node says done, or Ctrl-C)")
    add_cpu_latency_option(p)
    p.set_defaults(handler=cmd_replay)


def _namespace(text: str) -> str:
    from legfoot_ros.wire import WireError, check_namespace
    try:
        return check_namespace(text)
    except WireError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("namespace: ")) from None


def add_namespace_option(p: argparse.ArgumentParser) -> None:
    """``--namespace`` of the graph commands (replay, live, demo)."""
    from legfoot_ros.wire import JOINT_STATES_TOPIC, MARKERS_TOPIC, NAMESPACE

    p.add_argument("--namespace", type=_namespace, default=NAMESPACE, metavar="NS",
                   help=f"ROS namespace of the graph's nodes and topics (default {NAMESPACE}: {MARKERS_TOPIC}, "
                        f"{JOINT_STATES_TOPIC}, ...); e.g. /lab1/subject3 for a second subject on the same network. "
                        f"Recordings keep the {NAMESPACE}/... names")


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return v


def _node_list(text: str) -> tuple[str, ...]:
    """``--nodes`` value: a comma list of ``NODE_ROLES`` (each once, in the order given)."""
    expected = f"expected a comma list of {', '.join(NODE_ROLES)}"
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{expected}, got {text!r}")
    unknown = [n for n in names if n not in NODE_ROLES]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown node{'s' if len(unknown) > 1 else ''} "
                                         f"{', '.join(map(repr, unknown))}: {expected}")
    return tuple(dict.fromkeys(names))


def add_nodes_option(p: argparse.ArgumentParser) -> None:
    """``--nodes`` of the graph commands (replay, live): which nodes this host runs."""
    p.add_argument("--nodes", type=_node_list, default=None, metavar="LIST",
                   help="run only these nodes here, a comma list of source, filter, dynamics, recorder (default "
                        "all): the graph across hosts, e.g. --nodes source on the capture host and --nodes "
                        "filter,dynamics,recorder on another, with the same ROS_DOMAIN_ID and discovery "
                        "(ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET or ROS_DISCOVERY_SERVER; docs/network.md)")


def chosen_nodes(requested: tuple[str, ...] | None, graph: list[str], prog: str,
                 why: dict[str, str] | None = None) -> tuple[str, ...]:
    """The nodes of ``graph`` (names) this host runs: ``requested`` (``--nodes``), else all of
    them; a requested node the graph does not have is a usage error saying why (``why``)."""
    if requested is None:
        return tuple(graph)
    for name in requested:
        if name not in graph:
            from legfoot_ros.cli.arguments import UsageError
            reason = (why or {}).get(name, "not part of this graph")
            raise UsageError(f"{prog}: error: --nodes: {name}: {reason}")
    return tuple(n for n in graph if n in requested)


def is_partial(args: argparse.Namespace) -> bool:
    """True when ``--nodes`` leaves part of the graph to other hosts."""
    return getattr(args, "nodes", None) is not None and set(args.nodes) != set(NODE_ROLES)


def _microseconds(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of microseconds, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected microseconds >= 0, got {v}")
    return v


def _count(text: str) -> int:
    """``--plates``: the nodes' ``plates`` rule (``node_params.PLATES``)."""
    from legfoot_ros.wire.node_params import PLATES, option_type
    return option_type(PLATES, what="a whole number of plates")(text)


def add_plates_option(p: argparse.ArgumentParser, where: str) -> None:
    """``--plates`` of the graph commands (replay, live): default every plate."""
    p.add_argument("--plates", type=_count, default=None, metavar="N",
                   help=f"read force plates 1..N only (default: every plate {where}); a loaded plate left out "
                        "gives no kinetics and a warning")


def choose_plates(requested: int | None, inventory, prog: str) -> int:
    """The number of plates the graph reads: every plate of ``inventory``
    (``files.plate_inventory.PlateInventory``) unless ``requested``; a request beyond the
    plates there are is refused (those topics would never carry a message), one that leaves
    loaded plates out is warned about on stderr."""
    if requested is None:
        return inventory.count
    if requested > inventory.count:
        from legfoot_ros.cli.arguments import UsageError
        raise UsageError(f"{prog}: error: --plates {requested}: {inventory.source} has {inventory.count} "
                         f"force plate{'s' if inventory.count != 1 else ''}")
    left = inventory.not_read(requested)
    if left:
        what = "loaded plate" if inventory.loaded is not None else "plate"
        print(f"{prog}: warning: --plates {requested} leaves out {what}{'s' if len(left) > 1 else ''} "
              f"{', '.join(map(str, left))} of {inventory.source} ({inventory.count} plates): no kinetics from "
              f"{'their' if len(left) > 1 else 'its'} loads", file=sys.stderr)
    return requested


def add_cpu_latency_option(p: argparse.ArgumentParser) -> None:
    """``--cpu-latency-us`` of the graph commands (replay, live)."""
    p.add_argument("--cpu-latency-us", type=_microseconds, default=None, metavar="US",
                   help="while the graph runs, keep every CPU out of idle states that take longer than US "
                        "microseconds to wake (Linux /dev/cpu_dma_latency; 0: the CPUs poll): less latency at "
                        "low frame rates, more power; needs root or write access to the device")


def hold_cpu_latency(max_us: int | None) -> ExitStack:
    """The CPU wake-up latency bound of a graph run, held until the stack is closed (nothing
    held without the option); raises ``CpuLatencyError`` when the kernel refuses it."""
    from legfoot_ros.run.cpu_latency import CpuLatencyHold
    stack = ExitStack()
    if max_us is not None:
        stack.enter_context(CpuLatencyHold(max_us))
    return stack


def prepare_run(args: argparse.Namespace, subject_needed: bool = True,
                environ: dict[str, str] | None = None) -> tuple[Path | None, dict[str, str], Path] | None:
    """What a graph run (replay or live) needs before its nodes start: ``args.out`` checked
    (``cli_types.check_output_dir``: no link out of it, no recording replaced without
    --overwrite) and created, the
    subject (``args.subject``, or calibrated from ``args.static`` into DIR/subject.yaml; None if
    that fails or, ``subject_needed`` False, no dynamics node runs here), the nodes' environment
    (``runner.run_env`` of ``environ``, default ``os.environ``: the claimed domain's, ``claim_graph``)
    and DIR/logs/ without the summaries and timing marks of an earlier run."""
    out: Path = args.out
    nodes = getattr(args, "nodes", None)
    recorder = not getattr(args, "no_recorder", False) and (nodes is None or "recorder" in nodes)
    check_output_dir(out, f"legfoot {args.command}", overwrite=getattr(args, "overwrite", False),
                     recordings=(out / "recording",) if recorder else ())
    out.mkdir(parents=True, exist_ok=True)
    subject = args.subject
    args.warnings = []
    if subject is None and subject_needed:  # from --static, or (replay) from INPUT as `legfoot process` does
        subject = out / "subject.yaml"
        args.warnings = calibrate_subject(args, subject)
    env = run_env(os.environ if environ is None else environ, is_partial(args))
    logs = clean_logs(out)
    return subject, env, logs


def calibrate_subject(args: argparse.Namespace, subject: Path) -> list:
    """The subject's model of a graph run, exactly as ``legfoot calibrate``/``process`` make it
    (``pipeline.select_side`` and ``pipeline.leg_calibration``: the side checked against the
    marker geometry, a static trial that moves refused; without --static the geometry from the
    input trial's quietest stance frame and the angles zero where the segments' marker frames
    align), written to ``subject``; returns its warnings (``guards.InputWarning``). Refusals raise
    (``InputRefusedError``: exit 2)."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.outputs.process_outputs import write_subject
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.cli.trial import print_warnings
    from legfoot_ros.core.pipeline import leg_calibration, select_side

    units = getattr(args, "marker_units", None)
    static = read_trial(args.static, marker_units=units) if args.static is not None else None
    has_input = getattr(args, "input", None) is not None  # live has no input file
    walk = read_trial(args.input, marker_units=units) if has_input else None
    if walk is not None:
        from legfoot_ros.core.pipeline import check_walking_trial
        check_walking_trial(walk)
    trial = static if static is not None else walk
    mmap = load_marker_map(args.markers)
    args.side, warnings = select_side(trial, mmap, args.side, static=static)
    # the subject's numbers as `legfoot process` takes them: the options, else the files' subject data
    known = {**((walk.subject if walk is not None else None) or {}), **((static.subject if static else None) or {})}
    mass = args.mass_kg if args.mass_kg is not None else known.get("mass_kg")
    height = args.height_m if args.height_m is not None else known.get("height_m")
    missing = [flag for flag, v in (("--mass", mass), ("--height", height)) if v is None]
    if missing:
        raise LegfootError(f"{args.static or args.input}: the file has no subject {' and '.join(f[2:] for f in missing)}; "
                           f"give {' and '.join(missing)}" + ("" if static is not None else " (or --subject/--static)"))
    def source(name: str):  # the file a subject number came from (the static trial's win)
        return args.static if static is not None and name in (static.subject or {}) else args.input

    if args.mass_kg is None:
        mass = file_subject_number(source("mass_kg"), "mass_kg", mass)
    if args.height_m is None:
        height = file_subject_number(source("height_m"), "height_m", height)
    cal = leg_calibration(trial, mmap, args.side, mass_kg=float(mass), height_m=float(height), static=static)
    write_subject(cal, cal.reference_markers_m, marker_map=mmap.name, static=static is not None, path=subject)
    warnings += cal.warnings
    print_warnings(f"legfoot {args.command}", warnings)
    return warnings


def add_subjects_option(group) -> None:
    """``--subjects RIGHT.yaml LEFT.yaml`` of replay and live (``--side both``)."""
    group.add_argument("--subjects", type=Path, nargs=2, metavar="YAML",
                       help="with --side both: one subject file per leg from 'legfoot calibrate' (each states its "
                            "side), in place of calibrating both legs from --static")


def subjects_by_side(paths: list[Path]) -> dict[str, Path]:
    """The two files of ``--subjects`` by the side each states: one right and one left leg."""
    from legfoot_ros.outputs.process_outputs import read_subject
    sides = {}
    for path in paths:
        side = read_subject(path)[0].anthropometry.subject.side
        if side in sides:
            raise LegfootError(f"--subjects: {sides[side]} and {path} are both {side} legs; expected one right and "
                               "one left subject file")
        sides[side] = path
    return {side: sides[side] for side in ("right", "left")}


def calibrate_legs(args: argparse.Namespace) -> dict[str, Path]:
    """``--side both``: each leg's subject from ``--subjects``, or calibrated as
    :func:`calibrate_subject` does one leg's, into DIR/subject_right.yaml and
    DIR/subject_left.yaml; its warnings added to ``args.warnings``."""
    if args.subject is not None:
        raise LegfootError(f"{args.subject}: a subject file holds one leg's model; --side both calibrates each leg "
                           f"from --static" + (" or INPUT" if getattr(args, "input", None) is not None else "")
                           + ", or give --subjects RIGHT.yaml LEFT.yaml")
    if getattr(args, "subjects", None):
        return subjects_by_side(args.subjects)
    legs = {}
    for side in ("right", "left"):
        path = args.out / f"subject_{side}.yaml"
        args.warnings += calibrate_subject(argparse.Namespace(**{**vars(args), "side": side}), path)
        legs[side] = path
    return legs


def check_input_side(args: argparse.Namespace, subject: Path) -> None:
    """The input trial's markers against the subject's leg (``guards.check_side``): a subject
    file or static trial of one leg replayed over markers of the other, or over a map with
    medial and lateral labels swapped, is refused (``WrongSideError``: exit 2)."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.outputs.process_outputs import read_subject
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.pipeline import select_side

    side = read_subject(subject)[0].anthropometry.subject.side
    static = read_trial(args.static, marker_units=args.marker_units) if args.static is not None else None
    select_side(read_trial(args.input, marker_units=args.marker_units), load_marker_map(args.markers), side,
                static=static)


def add_filter_in_option(p: argparse.ArgumentParser) -> None:
    """``--filter-in node|dynamics`` of replay and live."""
    p.add_argument("--filter-in", choices=("node", "dynamics"), default="dynamics",
                   help="dynamics (default): the dynamics node filters its own inputs; node: also run the filter "
                        "node, which publishes and records the filtered markers and plates (one process more)")


def _milliseconds(text: str) -> float:
    """``--lag-ms``: the nodes' ``lag_ms`` rule (``node_params.LAG_MS``, without its unset -1)."""
    from legfoot_ros.wire.node_params import LAG_MS, option_type
    return option_type(LAG_MS, what="milliseconds")(text)


def _late_ms(text: str) -> float:
    """``--late-ms``: the nodes' ``late_ms`` rule (``node_params.LATE_MS``)."""
    from legfoot_ros.wire.node_params import LATE_MS, option_type
    return option_type(LATE_MS, what="milliseconds")(text)


def _lag_frames(text: str) -> int:
    """``--lag``: the nodes' ``lag_frames`` rule (``node_params.LAG_FRAMES``, without its unset -1)."""
    from legfoot_ros.wire.node_params import LAG_FRAMES, option_type
    return option_type(LAG_FRAMES, what="a whole number of frames")(text)


def add_lag_options(p: argparse.ArgumentParser) -> None:
    """``--filter``, ``--lag-ms`` / ``--lag``, ``--late-ms`` of replay and live."""
    from legfoot_ros.run.graph import LATE_MS

    from legfoot_ros.wire.node_params import FILTER

    p.add_argument("--filter", choices=FILTER["mode"].choices, default=FILTER["mode"].default,
                   help="the recorded stream's filter: fixed_lag (default; zero phase over a sliding window, --lag-ms "
                        "of delay) or causal (no look-ahead, 53-60 ms of group delay, stamped with the state it "
                        "describes). The controller topic has its own estimate, at once")
    lag = p.add_mutually_exclusive_group()
    lag.add_argument("--lag-ms", type=_milliseconds, default=None, metavar="MS",
                     help=f"fixed_lag lag in ms, whatever the camera rate (default {DEFAULT_LAG_HELP} ms: every "
                          "joint moment within about 1 %% of legfoot process; rounded to whole frames)")
    lag.add_argument("--lag", type=_lag_frames, default=None, metavar="FRAMES", help="fixed_lag lag in frames instead")
    p.add_argument("--late-ms", type=_late_ms, default=LATE_MS, metavar="MS",
                   help=f"a frame published more than MS past its stated delay counts as late: the run then "
                        f"ends with exit status 1, as for losses (default {LATE_MS:g})")


DEFAULT_LAG_HELP = "300"
"""``core.leg.DEFAULT_LAG_MS`` as the help text states it (the parser loads no numba;
test_cli checks the two agree)."""


def lag_text(args: argparse.Namespace) -> str:
    """' (lag 300 ms)' / ' (lag 10 frames)' of the console's first line ('' for causal)."""
    if args.filter != "fixed_lag":
        return ""
    return f" (lag {args.lag} frames)" if args.lag is not None else \
        f" (lag {DEFAULT_LAG_HELP if args.lag_ms is None else f'{args.lag_ms:g}'} ms)"


def graph_specs(args: argparse.Namespace, subject: Path, plates: int, with_filter: bool = True,
                recorder: bool = True, legs: dict[str, Path] | None = None) -> dict[str, tuple[str, dict, str]]:
    """The filter, dynamics (with ``legs``: one per leg) and recorder nodes of a run (replay or
    live) reading force plates 1..``plates`` (``graph.replay_nodes``, the definitions
    ``launch/legfoot.launch.py`` uses too): name -> (module, parameters, namespace). The
    recorder says it is ready once it hears the outputs of ``graph.recorded_outputs``."""
    return {n.name: (n.module, n.parameters, n.namespace)
            for n in _replay_nodes(args, subject, plates, with_filter, recorder, legs) if n.name != "source"}


def _replay_nodes(args: argparse.Namespace, subject: Path, plates: int, with_filter: bool, recorder: bool,
                  legs: dict[str, Path] | None = None):
    from legfoot_ros.run.graph import replay_nodes

    return replay_nodes(input_path=getattr(args, "input", ""), markers=args.markers, subject=subject, plates=plates,
                        out=args.out, filter_mode=args.filter, lag_frames=args.lag, lag_ms=args.lag_ms,
                        late_ms=args.late_ms, rate=getattr(args, "rate", 1.0),
                        static=getattr(args, "static", None), filter_in="node" if with_filter else "dynamics",
                        recorder=recorder, rrd=not args.no_rrd, loop_for_s=getattr(args, "loop_for", None),
                        namespace=args.namespace, legs=legs, marker_units=getattr(args, "marker_units", None),
                        overwrite=getattr(args, "overwrite", False))


def cmd_replay(args: argparse.Namespace) -> int:
    refused = subject_overrides_error(args, "legfoot replay")
    if refused:
        from legfoot_ros.cli.arguments import UsageError
        raise UsageError(refused)
    if not args.rate > 0:
        raise LegfootError(f"--rate: expected a positive rate factor, got {args.rate}")
    if args.loop_for is not None and not (math.isfinite(args.loop_for) and args.loop_for > 0):
        raise LegfootError(f"--loop-for: expected a positive number of seconds, got {args.loop_for}")
    if not args.input.exists():
        raise LegfootError(f"{args.input}: no such file or recording")
    with hold_cpu_latency(args.cpu_latency_us):  # first: a refused request stops the run before anything starts
        return _replay(args)


def read_input_plates(path: Path, marker_units: str | None = None):
    """The force plates of the replay's input (``files.plate_inventory.input_plates``)."""
    from legfoot_ros.files.plate_inventory import input_plates
    try:
        return input_plates(path, marker_units=marker_units)
    except (ValueError, OSError) as exc:  # the readers' errors name the file and what is wrong
        raise LegfootError(f"{path}: cannot read its force plates: {exc}") from exc




def claim_graph(args: argparse.Namespace, prog: str):
    """The run's claim of its ROS domain and namespace (``runner.claim_run``) before anything else
    of the run: the whole graph's every role, with ``--nodes`` those; another run of this machine
    holding it refuses this one at once (exit 2, naming it). A stale claim taken over is said."""
    from legfoot_ros.run.runner import claim_run
    partial = is_partial(args)
    roles = tuple(r for r in NODE_ROLES if not partial or r in args.nodes)
    claim = claim_run(os.environ, partial, args.namespace, roles, args.out, prog)
    for line in claim.stale_lines():
        print(f"{prog}: note: {line}", file=sys.stderr)
    return claim


def _replay(args: argparse.Namespace) -> int:
    local = _replay_roles(args)  # the options first: a bad one is said whatever else runs
    with claim_graph(args, "legfoot replay") as claim:
        return _replay_claimed(args, claim.environ(os.environ), local)


def _replay_roles(args: argparse.Namespace) -> tuple[str, ...]:
    """The roles this replay runs here (``--nodes``), its options checked against them."""
    graph_names = [n.name for n in _replay_nodes(args, "", 0, args.filter_in == "node", not args.no_recorder)]
    local = chosen_nodes(args.nodes, graph_names, "legfoot replay",
                         {"filter": "--filter-in dynamics filters inside the dynamics node (no filter node)",
                          "recorder": "--no-recorder runs the graph without one"})
    if args.duration is not None and "source" in local:
        from legfoot_ros.cli.arguments import UsageError
        raise UsageError("legfoot replay: error: --duration: only for --nodes without source (with the source "
                         "here the run ends when it has played INPUT)")
    if args.side == "both" and args.nodes is not None:
        raise LegfootError("--side both: not with --nodes yet (both legs' dynamics nodes run on one host)")
    return local


def _replay_claimed(args: argparse.Namespace, environ: dict[str, str], local: tuple[str, ...]) -> int:
    from legfoot_ros.run.runner import StopSignals, node_env
    inventory = read_input_plates(args.input, args.marker_units)
    plates = choose_plates(args.plates, inventory, "legfoot replay")
    both = args.side == "both"
    from legfoot_ros.nodes._watch import GraphWatch

    # joined first: DDS discovers the nodes of a run already on the domain while the subject is
    # calibrated (check_no_other_run)
    watch = GraphWatch(node_env(environ, is_partial(args)), namespace=args.namespace,
                       legs=("right", "left") if both else ())
    try:
        with StopSignals() as stops:
            return _replay_run(args, watch, stops, inventory, plates, local, environ)
    finally:
        watch.close()


def _replay_run(args: argparse.Namespace, watch, stops, inventory, plates: int, local: tuple[str, ...],
                environ: dict[str, str]) -> int:
    """The replay once its inputs are checked: the graph run (``runner.run_graph``) with
    ``watch`` (joined) while ``stops`` catches the stop signals, the nodes' environment from
    ``environ`` (the claimed domain); the summary; the exit status (128 + the signal's number when
    one interrupted the source's play)."""
    from legfoot_ros.run.runner import (GraphRunner, RunConfig, collect_nodes, judge, loss_status, node_summaries, report,
                                    run_graph, source_plates_check, wrote_files)
    out: Path = args.out
    both = args.side == "both"
    prepared = prepare_run(args, subject_needed="dynamics" in local and not both, environ=environ)
    if prepared is None:
        return 1
    subject, env, logs = prepared
    legs = calibrate_legs(args) if both else {}
    if both:
        for side, path in legs.items():
            check_input_side(argparse.Namespace(**{**vars(args), "side": side}), path)
    elif "dynamics" in local and (args.subject is not None or args.static is not None):
        check_input_side(args, subject)
    nodes = _replay_nodes(args, subject or "", plates, args.filter_in == "node", not args.no_recorder, legs or None)
    here = [n for n in nodes if n.name in local or n.name.startswith("dynamics_")]
    runner = GraphRunner(here, env, logs, args.namespace, "legfoot replay")
    watch.on_ready.append(source_plates_check(plates, inventory.count, "legfoot replay"))
    cfg = RunConfig("legfoot replay", env, logs, local, whole_graph=args.nodes is None,
                    dynamics=tuple(f"dynamics_{side}" for side in legs) or ("dynamics",),
                    source_here="source" in local, duration_s=args.duration)
    elapsed = run_graph(cfg, runner, watch, stops)
    interrupted = stops.name if "source" in local else None  # without the source here a signal is the end
    load = node_summaries(out)
    summary = {"input": str(args.input), "rate": args.rate, "loop_for_s": args.loop_for, "filter": args.filter,
               "lag_frames": args.lag, "lag_ms": args.lag_ms, "late_ms": args.late_ms,
               "plates": {"read": plates, "in_input": inventory.count, "loaded": list(inventory.loaded or []),
                          "requested": args.plates},
               "filter_in": args.filter_in, "nodes": list(local), "cpu_latency_us": args.cpu_latency_us,
               "elapsed_s": round(elapsed, 3), "restarts": runner.restarts, "unresponsive": runner.unresponsive,
               "stopped_by": stops.name, "interrupted": interrupted is not None,
               "source_node": load("source_summary.json"), "filter_node": load("filter_summary.json"),
               "recorder_node": load("recorder_summary.json")}
    rows = collect_nodes(summary, legs, logs, out / ("recording" if "recorder" in runner.specs else "no-recorder"),
                         load)
    # the launcher's findings (side, calibration), then the dynamics nodes' not already said (by code)
    said = [w.to_dict() for w in args.warnings]
    summary["warnings"] = said + [w for _, d, _ in rows for w in d.get("warnings", [])
                                  if w["code"] not in {x["code"] for x in said}]
    unwritten = judge(summary, out)
    print(f"legfoot replay: {args.input} at {args.rate:g}x, filter {args.filter}" + lag_text(args))
    print(f"  source    frames {summary['source_node'].get('marker_frames')}  plates {plates} read of "
          f"{inventory.count}" + (f" (loaded: {', '.join(map(str, inventory.loaded))})" if inventory.loaded else ""))
    report(summary, rows, runner.restarts, wrote_files(out, local, not args.no_rrd))
    if unwritten:
        print(f"legfoot replay: error: {unwritten}", file=sys.stderr)
    for w in summary["warnings"][len(args.warnings):]:  # the launcher's own were printed as they came
        print(f"legfoot replay: warning [{w['code']}]: {w['message']}", file=sys.stderr)
    if interrupted is not None:
        print(f"legfoot replay: stopped by {interrupted} before the end of {args.input}: the graph was stopped as at "
              f"the end; {out / 'summary.json'} and the recording hold what was played", file=sys.stderr)
        return 128 + int(stops.signum)
    return loss_status("legfoot replay", summary, out, unwritten)
