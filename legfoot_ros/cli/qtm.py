"""``legfoot qtm-emulator``: serve a recorded trial as a QTM real-time server (RT protocol)."""

from __future__ import annotations

import argparse
import math
import signal
import threading
import time
from pathlib import Path


def _rate(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a speed factor (1 = real time), got {text!r}") from None
    if not (math.isfinite(v) and 0.01 <= v <= 100.0):
        raise argparse.ArgumentTypeError(f"expected a speed factor of 0.01 to 100 (1 = real time), got {text!r}")
    return v


def _port(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a TCP port number, got {text!r}") from None
    if not 0 <= n <= 65535:
        raise argparse.ArgumentTypeError(f"expected a TCP port of 0 to 65535 (0: any free port), got {n}")
    return n


def add_parsers(sub) -> None:
    """Register ``qtm-emulator`` on the ``legfoot`` subparsers."""
    p = sub.add_parser("qtm-emulator", help="serve a recorded trial as a QTM real-time server",
                       description="Play a trial file (.c3d, QTM .tsv with its _f_N force files, OpenSim .trc with "
                                   "its _grf.mot) over TCP as Qualisys Track Manager's RT server does (protocol "
                                   "1.18-1.25, little endian): parameters General/3D/Force, 3D marker positions "
                                   "in mm (NaN when occluded) and every force sample of each camera frame, "
                                   "events, NoMoreData at the end. A measurement starts when a client asks for "
                                   "frames. Any QTM RT client (the qtm-rt SDK, legfoot's live source) can "
                                   "connect. Runs until Ctrl-C.")
    p.add_argument("trial", type=Path, metavar="TRIAL", help="trial file (.c3d, .tsv or .trc)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this computer "
                                                      "only)")
    p.add_argument("--port", type=_port, default=22223, help="TCP port (default 22223, QTM's little-endian port; "
                                                            "0: any free port, printed)")
    p.add_argument("--rate", dest="rate_scale", type=_rate, default=1.0, metavar="R",
                   help="speed: R times real time (default 1; timestamps stay the trial's)")
    p.add_argument("--retime", action="store_true",
                   help="with --rate R, serve the trial as a capture R times faster (camera and plate rates and "
                        "timestamps R times the file's: a 150 Hz trial at --rate 2 streams as a 300 Hz capture)")
    p.add_argument("--loop", action="store_true", help="start again after the last frame (frame numbers and "
                                                      "timestamps keep increasing)")
    p.add_argument("--markers", metavar="MAP", default=None,
                   help="serve only the labels that this marker map uses (a shipped map name such as "
                        "chiba_msfoot, or a YAML file); default: every label of the file")
    p.add_argument("--force-coordinates", choices=("plate", "lab"), default="plate",
                   help="axes of the force data: the plate's own (QTM's default) or the lab's")
    p.set_defaults(handler=cmd_qtm_emulator)


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""What stops the emulator: Ctrl-C, a kill."""


def _take_stop_signals(done: dict[str, int]):
    """``STOP_SIGNALS`` set ``done["signal"]`` from now on, however many come and whenever (reading the
    trial, serving, closing the connections): never a KeyboardInterrupt raised into the shutdown (a
    second Ctrl-C used to end in a traceback). A plain flag, not a ``threading.Event``: the handler
    runs in the main thread, which may be inside that Event's lock (``Event.wait``) when the signal
    comes, and ``Event.set`` would then wait for it forever. Returns what to call at the end: a process of its own (Python's
    default handlers were in place) ignores them from then on, so that one during the interpreter's
    exit (Python resets its handlers then) neither raises nor kills it; an in-process caller's own
    handlers are put back. Only in the main thread (another thread keeps its caller's handling)."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = {s: signal.signal(s, lambda signum, _f: done.__setitem__("signal", signum)) for s in STOP_SIGNALS}
    defaults = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}

    def finished() -> None:
        for s, h in previous.items():
            signal.signal(s, signal.SIG_IGN if h is defaults[s] else h)
    return finished


def cmd_qtm_emulator(args: argparse.Namespace) -> int:
    """legfoot qtm-emulator TRIAL [--host H] [--port P] [--rate R] [--loop] [--markers MAP]"""
    done: dict[str, int] = {}
    finished = _take_stop_signals(done)
    try:
        return _serve(args, done)
    finally:
        finished()


def _serve(args: argparse.Namespace, done: dict[str, int]) -> int:
    from legfoot_ros.qtm.emulator import QtmEmulator, marker_map_labels
    from legfoot_ros.files.trials import read_trial

    trial = read_trial(args.trial)
    labels = marker_map_labels(args.markers, trial.markers.labels) if args.markers else None
    emu = QtmEmulator(trial, host=args.host, port=args.port, rate_scale=args.rate_scale, loop=args.loop,
                      labels=labels, force_coordinates=args.force_coordinates, retime=args.retime)
    port = emu.start()
    mk = trial.markers
    print(f"legfoot qtm-emulator: {args.trial} ({len(mk.time_s)} frames at {mk.rate_hz:g} Hz, "
          f"{len(emu.labels)} of {len(mk.labels)} labels, {len(trial.plates)} force plates"
          + (f" at {', '.join(f'{pl.rate_hz:g}' for pl in trial.plates)} Hz" if trial.plates else "") + ")", flush=True)
    print(f"  listening on {args.host}:{port} (QTM RT protocol, little endian), "
          + (f"as a {emu.camera_rate_hz:g} Hz capture" if emu.retimed else f"{args.rate_scale:g}x real time")
          + f"{', looping' if args.loop else ''}; Ctrl-C to stop", flush=True)
    try:
        while not done:
            time.sleep(0.1)
    finally:
        emu.stop()
    s = emu.stats
    print(f"  stopped: {s['connections']} connections, {s['measurements']} measurements, "
          f"{s['frames_sent']} frames sent, {s['errors_sent']} error replies, {s['refused_connections']} "
          f"connections refused (over {emu.max_clients} at once), {s['malformed_packets']} malformed packets "
          f"(connection closed)", flush=True)
    return 0
