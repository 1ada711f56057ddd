"""``legfoot live``: run the node graph on QTM's live stream (separate processes).

Asks QTM how many force plates it has (every plate is read unless --plates says fewer), starts
``legfoot_dynamics``, ``legfoot_filter`` and ``legfoot_recorder`` as ``legfoot replay`` does and
waits until they say on their ready topics that the graph is ready, then ``legfoot_qtm_source``
(which connects to QTM once the filter and the recorder are matched, so no frame is lost to
discovery), runs until SIGINT, SIGTERM or SIGHUP (exit 0) or ``--duration`` seconds, then stops the source first (its
done message lets the filter and dynamics nodes finish their last frames), waits for the
dynamics node's done message, stops the graph with SIGINT and writes DIR/summary.json (frames
per node, QTM frames skipped, reconnects, latency) beside DIR/recording/ (rosbag2 MCAP) and
DIR/legfoot.rrd. DDS discovery stays on this machine unless ROS_AUTOMATIC_DISCOVERY_RANGE is set
otherwise in the environment (or ROS_DISCOVERY_SERVER names a discovery server). --nodes runs part
of the graph here, the rest on other hosts (docs/network.md); without the source here the run
ends when the dynamics node says done (after the remote source stopped), on SIGINT or --duration.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from legfoot_ros.cli.arguments import add_overwrite_option, output_path, subject_number, subject_overrides_error
from legfoot_ros.core.errors import LegfootError

DEFAULT_QTM_PORT = 22223
SOURCE_STOP_TIMEOUT_S = 20.0
DONE_TIMEOUT_S = 60.0
PLATES_PROBE_S = 10.0
"""How long ``legfoot live`` without --plates tries to read QTM's force parameters."""


def parse_qtm(text: str) -> tuple[str, int]:
    """``HOST[:PORT]`` -> (host, port); port 22223 (QTM's little-endian port) when omitted."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, str(DEFAULT_QTM_PORT)
    if not host:
        raise argparse.ArgumentTypeError(f"expected HOST[:PORT], got {text!r}")
    try:
        n = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HOST[:PORT] with a numeric port, got {text!r}") from None
    from legfoot_ros.wire.node_params import QTM_SOURCE
    reason = QTM_SOURCE["qtm_port"].check(n)  # the qtm_source node's rule
    if reason:
        raise argparse.ArgumentTypeError(reason)
    return host, n


def add_parsers(sub) -> None:
    """Register ``live`` on the ``legfoot`` subparsers."""
    p = sub.add_parser("live", help="run the node graph on a live QTM stream (qtm source, filter, dynamics, recorder)",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("--qtm", type=parse_qtm, metavar="HOST[:PORT]",
                   help="QTM RT server (default port 22223); required unless --nodes has no source and --plates "
                        "is given")
    p.add_argument("--markers", required=True, metavar="MAP", help="marker map (shipped name or YAML)")
    who = p.add_mutually_exclusive_group()
    who.add_argument("--subject", type=Path, metavar="YAML",
                     help="subject file from 'legfoot calibrate' (this or --static: required where the dynamics "
                          "node runs)")
    who.add_argument("--static", type=Path, metavar="STATIC", help="static trial to calibrate from")
    from legfoot_ros.cli.replay import add_subjects_option
    add_subjects_option(who)
    p.add_argument("--side", choices=("right", "left", "both"), default="right",
                   help="leg for --static (default right); both: both legs at once from --static, one dynamics node "
                        "per leg in <namespace>/right and <namespace>/left")
    p.add_argument("--mass", dest="mass_kg", type=subject_number("mass_kg"), metavar="KG",
                   help="body mass for --static, kg, 2 to 400 (not with --subject)")
    p.add_argument("--height", dest="height_m", type=subject_number("height_m"), metavar="M",
                   help="body height for --static, m, 0.4 to 2.8 (not with --subject)")
    p.add_argument("--marker-units", choices=("mm", "cm", "m"), default=None,
                   help="the --static file's marker unit in place of the one it states (checked against its markers "
                        "otherwise); QTM streams millimetres")
    p.add_argument("--out", type=output_path, required=True, metavar="DIR", help="output directory")
    add_overwrite_option(p, "an existing DIR/recording/")
    from legfoot_ros.cli.replay import (_seconds, add_cpu_latency_option, add_filter_in_option, add_lag_options,
                                        add_namespace_option, add_nodes_option, add_plates_option)
    add_lag_options(p)
    add_filter_in_option(p)
    add_plates_option(p, "QTM has")
    add_namespace_option(p)
    add_nodes_option(p)
    from legfoot_ros.wire.node_params import QTM_SOURCE, option_type
    p.add_argument("--plate-samples", choices=QTM_SOURCE["plate_samples"].choices,
                   default=QTM_SOURCE["plate_samples"].default,
                   help="plates box-averaged per camera frame (default) or every force sample")
    p.add_argument("--no-rrd", action="store_true", help="do not write DIR/legfoot.rrd")
    p.add_argument("--stamp-origin", type=option_type(QTM_SOURCE["stamp_origin"], what="an epoch in s"),
                   default=QTM_SOURCE["stamp_origin"].default, metavar="EPOCH_S",
                   help="stamps = EPOCH_S + QTM's timestamp (default: wall time at the first frame)")
    p.add_argument("--duration", type=_seconds, metavar="S", help="stop after S seconds (default: SIGINT, SIGTERM or SIGHUP)")
    add_cpu_latency_option(p)
    p.set_defaults(handler=cmd_live)


def qtm_plates(host: str, port: int, timeout_s: float = PLATES_PROBE_S):
    """The force plates QTM has (``files.plate_inventory.PlateInventory``), from one short
    connection that reads its parameters (no streaming); retried for ``timeout_s`` while QTM
    cannot be reached, then an error that says to give --plates."""
    from legfoot_ros.files.plate_inventory import qtm_plates as inventory
    from legfoot_ros.qtm.client import QtmLiveError, fetch_parameters

    end = time.monotonic() + timeout_s
    said = False
    while True:
        try:
            return inventory(fetch_parameters(host, port, timeout_s=min(3.0, timeout_s)), f"QTM at {host}:{port}")
        except QtmLiveError as exc:
            if time.monotonic() >= end:
                raise LegfootError(f"cannot read QTM's force plates: {exc}; start QTM's real-time server first, or "
                                   "give --plates N to start without asking") from None
            if not said:
                print(f"legfoot live: waiting for QTM at {host}:{port} to read its force plates ({exc})",
                      file=sys.stderr, flush=True)
                said = True
            time.sleep(0.5)


def cmd_live(args: argparse.Namespace) -> int:
    from legfoot_ros.cli.replay import hold_cpu_latency

    with hold_cpu_latency(args.cpu_latency_us):  # first: a refused request stops the run before anything starts
        return _live(args)


def _live(args: argparse.Namespace) -> int:
    from legfoot_ros.cli.replay import claim_graph

    local = _live_roles(args)  # the options first: a bad one is said whatever else runs
    with claim_graph(args, "legfoot live") as claim:  # before QTM is asked or any node starts
        return _live_claimed(args, claim.environ(os.environ), local)


def _live_roles(args: argparse.Namespace) -> tuple[str, ...]:
    """The roles this live run runs here (``--nodes``), its options checked against them."""
    from legfoot_ros.cli.arguments import UsageError
    from legfoot_ros.cli.replay import chosen_nodes
    from legfoot_ros.run.runner import NODE_ROLES

    refused = subject_overrides_error(args, "legfoot live")
    if refused:
        raise UsageError(refused)
    with_filter = args.filter_in == "node"
    local = chosen_nodes(args.nodes, [r for r in NODE_ROLES if with_filter or r != "filter"], "legfoot live",
                         {"filter": "--filter-in dynamics filters inside the dynamics node (no filter node)"})
    has_source = "source" in local
    if args.qtm is None and (has_source or args.plates is None):
        need = "the qtm source connects to it" if has_source else "to ask QTM's force plates (or give --plates N)"
        raise UsageError(f"legfoot live: error: --qtm HOST[:PORT] is required: {need}")
    if getattr(args, "subjects", None) and args.side != "both":
        raise UsageError("legfoot live: error: --subjects: one file per leg, for --side both")
    if "dynamics" in local and args.subject is None and args.static is None and not args.subjects:
        raise UsageError("legfoot live: error: one of the arguments --subject --static is required "
                         "(the dynamics node's subject)")
    if args.side == "both" and args.nodes is not None:
        raise LegfootError("--side both: not with --nodes yet (both legs' dynamics nodes run on one host)")
    return local


def _live_claimed(args: argparse.Namespace, environ: dict[str, str], local: tuple[str, ...]) -> int:
    from legfoot_ros.cli.replay import calibrate_legs, choose_plates, lag_text, prepare_run
    from legfoot_ros.run.graph import NodeSpec
    from legfoot_ros.run.runner import (GraphRunner, RunConfig, StopSignals, collect_nodes, judge,
                                    loss_status, node_summaries, report, run_graph, source_plates_check, wrote_files)
    from legfoot_ros.wire import NODE_NAMES

    has_source = "source" in local
    host, port = args.qtm if args.qtm is not None else ("", DEFAULT_QTM_PORT)
    out: Path = args.out
    if args.plates is None:  # every plate QTM has
        inventory = qtm_plates(host, port)
        plates = choose_plates(None, inventory, "legfoot live")
    else:  # as asked, without asking QTM; the source says later if QTM has more
        inventory, plates = None, args.plates
    both = args.side == "both"
    prepared = prepare_run(args, subject_needed="dynamics" in local and not both, environ=environ)
    if prepared is None:
        return 1
    subject, env, logs = prepared
    legs = calibrate_legs(args) if both else {}
    from legfoot_ros.cli.replay import _replay_nodes
    stages = [n for n in _replay_nodes(args, subject or "", plates, args.filter_in == "node", True, legs or None)
              if n.name != "source"]
    source = NodeSpec("source", "qtm_source", NODE_NAMES["qtm_source"], NODE_NAMES["qtm_source"],
                      {"qtm_host": host, "qtm_port": port, "markers": args.markers, "plates": plates,
                       "plate_samples": args.plate_samples, "wait_for_subscribers": len(stages),  # here or elsewhere
                       "stamp_origin": float(args.stamp_origin), "summary_path": str(out / "source_summary.json")},
                      namespace=args.namespace)
    runner = GraphRunner([n for n in stages if n.name in local or n.name.startswith("dynamics_")]
                         + ([source] if has_source else []), env, logs, args.namespace, "legfoot live")
    warnings: list[str] = []
    told: list[str] = []  # warnings printed as they came (the plates QTM streams)
    cfg = RunConfig("legfoot live", env, logs, local, whole_graph=args.nodes is None,
                    dynamics=tuple(f"dynamics_{side}" for side in legs) or ("dynamics",), source_here=has_source,
                    source_name="qtm source", signal_is_end=True, duration_s=args.duration,
                    started_line=f"legfoot live: streaming from QTM at {host}:{port} into {out}"
                                 + (f" for {args.duration:g} s" if args.duration else "; Ctrl-C to stop"),
                    source_ended="the qtm source ended (exit {exit}); see {log}",
                    source_stop_timeout_s=SOURCE_STOP_TIMEOUT_S, done_timeout_s=DONE_TIMEOUT_S, warn=warnings.append)
    from legfoot_ros.nodes._watch import GraphWatch

    with StopSignals() as stops:  # SIGINT, SIGTERM, SIGHUP: the stop of a live run
        watch = GraphWatch(env, namespace=args.namespace, legs=tuple(legs))
        try:
            watch.on_ready.append(source_plates_check(plates, inventory.count if inventory else plates,
                                                      "legfoot live", told))
            elapsed = run_graph(cfg, runner, watch, stops)
        finally:
            watch.close()
    for w in warnings:
        print(f"legfoot live: warning: {w}", file=sys.stderr)
    load = node_summaries(out)
    src_doc = load("source_summary.json")
    summary = {"qtm": f"{host}:{port}", "markers": args.markers, "filter": args.filter, "lag_frames": args.lag,
               "lag_ms": args.lag_ms, "late_ms": args.late_ms,
               "plate_samples": args.plate_samples,
               "plates": {"read": plates, "in_qtm": inventory.count if inventory else None, "requested": args.plates},
               "cpu_latency_us": args.cpu_latency_us, "elapsed_s": round(elapsed, 3), "restarts": runner.restarts,
               "unresponsive": runner.unresponsive, "stopped_by": stops.name,
               "qtm_frames_skipped": src_doc.get("frames_skipped"), "reconnects": src_doc.get("reconnects"),
               "warnings": told + warnings, "source_node": src_doc, "filter_node": load("filter_summary.json"),
               "recorder_node": load("recorder_summary.json")}
    summary["nodes"] = list(local)
    rows = collect_nodes(summary, legs, logs, out / "recording", load)
    unwritten = judge(summary, out)
    print(f"legfoot live: QTM {host}:{port}, filter {args.filter}" + lag_text(args) + f", {elapsed:.1f} s")
    print(f"  source    frames {src_doc.get('marker_frames')}  QTM frames skipped {src_doc.get('frames_skipped')}"
          f"  reconnects {src_doc.get('reconnects')}  not mapped {src_doc.get('frames_unmapped')}")
    report(summary, rows, runner.restarts, wrote_files(out, local, not args.no_rrd))
    if unwritten:
        print(f"legfoot live: error: {unwritten}", file=sys.stderr)
    if has_source:
        print(f"  QTM       duplicates {src_doc.get('duplicates')}  stepped back {src_doc.get('stepped_back')}"
              f"  timestamps back {src_doc.get('timestamps_back')}  protocol errors {src_doc.get('protocol_errors')}"
              f"  malformed packets {src_doc.get('packets_malformed')}"
              f"  restarts {src_doc.get('measurement_restarts')}")
        from legfoot_ros.qtm.client import live_outcome_error
        failed = live_outcome_error(src_doc) if src_doc else "the qtm source wrote no summary; see " + \
            str(logs / "source.log")
        if failed:
            print(f"legfoot live: error: {failed}", file=sys.stderr)
            return 1
    return loss_status("legfoot live", summary, out, unwritten)
