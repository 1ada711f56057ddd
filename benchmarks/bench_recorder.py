"""The recorder's CPU per camera frame, on a fixed message mix (independent of the graph).

Run:  .venv/bin/python benchmarks/bench_recorder.py [--layout cloud|per-plate] [--side both|right]
                                                   [--reactions cloud|per-joint] [--rate 300] [--seconds 10]
                                                   [--plates 4] [--no-rrd] [--dds] [--json]

The mix is what the graph sends per camera frame: the marker cloud (26 points) and its filtered
copy; the force plates either as the plate cloud ``/legfoot/forceplates`` and its filtered copy
(``--layout cloud``, 2 messages) or as the per-plate topics (``per-plate``: a wrench and a COP
per plate, raw and filtered, 4 per plate); per leg (``--side both``: ``/legfoot/right/...`` and
``/legfoot/left/...``; ``right``: the graph's own topics, which the rerun recording shows) the
joint state, the segment poses and the joint reactions, either as the reactions cloud
``/legfoot/reactions`` (``--reactions cloud``, 1 message) or as five reaction wrenches
(``per-joint``, what the dynamics node published before the cloud); the labels once and
diagnostics at 1 Hz. Values come from the synthetic walk (``legfoot_ros.files.synth``, plates resampled to the frames,
copied to ``--plates``), so the plates are loaded and unloaded as in a walk.

Two ways, both with the rerun recording on (``--no-rrd``: off):

* in process (default): a ``RecorderNode`` is built (rclpy, no executor) and the messages of
  each 10 ms of frames (its ``poll_period_ms``) go through its polled subscriptions' handlers in
  stamp order, as its poll timer hands them over (each message deserialized first where the
  subscription is not raw, the part of rclpy's take that depends on it); the MCAP chunks are
  flushed and the rerun rows sent on their timers' periods of stamp time. Figure: the process's
  CPU time (all threads: rerun's encoder and file sink too) per frame, and wall time per frame,
  as fast as it goes, without DDS.
* ``--dds``: the recorder runs as its own process (``python -m legfoot_ros.nodes.recorder``),
  this one publishes the mix at ``--rate`` frames/s for ``--seconds`` (serialized messages,
  reliable, keep-last 5000, as the nodes publish them); figure: the recorder process's utime +
  stime (``/proc/<pid>/stat``) from its first message to its last divided by the frames, and
  the frames it recorded. ROS_DOMAIN_ID from the environment (set one of your own).

The module under test is whatever ``legfoot_ros`` imports (``PYTHONPATH=/other/checkout`` times
another version; a recorder without the plate cloud needs ``--layout per-plate``, one without
the reactions cloud ``--reactions per-joint``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np  # noqa: E402

from legfoot_ros import wire  # noqa: E402

DOFS = list(wire.DOF_NAMES)
POLL_MS = 10.0
RERUN_MS = 100.0
FLUSH_S = 0.5


def frame_arrays(rate_hz: float, seconds: float, n_plates: int) -> dict[str, np.ndarray]:
    """Per frame: markers (F, 26, 3) m, plates (F, P, 9) (force N, COP m, free moment N·m),
    joint angles/velocities/efforts (F, 7), segment poses (F, 6, 7), reactions (F, 5, 6)."""
    from legfoot_ros.files.synth import synthetic_trial

    trial = synthetic_trial(cycles=3, rate_hz=rate_hz, plate_rate_hz=1000.0, seed=0)
    n_src = len(trial.markers.time_s)
    frames = int(round(seconds * rate_hz))
    k = np.arange(frames) % n_src
    m = trial.markers.positions_m[:, :26]
    markers = np.full((frames, 26, 3), np.nan)
    markers[:, :m.shape[1]] = m[k]
    t = trial.markers.time_s[k]
    plates = np.full((frames, n_plates, 9), np.nan)
    for p in range(n_plates):
        fp = trial.plates[p % len(trial.plates)]
        i = np.clip(np.searchsorted(fp.time_s, t), 0, len(fp.time_s) - 1)
        plates[:, p, 0:3], plates[:, p, 3:6], plates[:, p, 6:9] = fp.force_n[i], fp.cop_m[i], fp.free_moment_nm[i]
    phase = 2 * np.pi * np.arange(frames)[:, None] / rate_hz
    angles = 0.3 * np.sin(phase + np.arange(7))
    poses = np.zeros((frames, 6, 7))
    poses[:, :, :3] = markers[:, :6]
    poses[:, :, 6] = 1.0
    return {"markers": markers, "plates": plates, "angles": angles,
            "velocity": np.cos(phase + np.arange(7)), "effort": 40.0 * np.sin(phase), "poses": poses,
            "reactions": np.tile(np.sin(phase)[:, :, None], (1, 5, 6)) * 300.0}


def message_mix(rate_hz: float, seconds: float, n_plates: int, layout: str, side: str, t0_ns: int,
                reactions: str = "cloud") -> tuple[list[list[tuple[str, bytes]]], dict[str, str],
                                                   list[tuple[str, bytes]]]:
    """(per frame the (topic, CDR bytes) it sends, topic -> type, the latched messages)."""
    from rclpy.serialization import serialize_message

    from legfoot_ros.nodes import messages as mm

    a = frame_arrays(rate_hz, seconds, n_plates)
    labels = mm.leg_labels(["right", "left"])
    cloud, plates = mm.SerializedCloud(26), mm.SerializedPlates(n_plates)
    wrench, point = mm.SerializedWrench(), mm.SerializedPoint()
    joints, poses = mm.SerializedJointState(DOFS), mm.SerializedPoses(6)
    reactions_cdr = mm.SerializedRows(wire.REACTIONS_CLOUD, 5) if reactions == "cloud" else None
    legs = [None] if side == "right" else ["right", "left"]

    def leg(topic: str, s: str | None) -> str:
        return topic if s is None else wire.leg_topic(topic, s)

    types = {wire.MARKERS_TOPIC: wire.POINT_CLOUD2, wire.MARKERS_FILTERED_TOPIC: wire.POINT_CLOUD2}
    if layout == "cloud":
        types.update({wire.FORCEPLATES_TOPIC: wire.POINT_CLOUD2, wire.FORCEPLATES_FILTERED_TOPIC: wire.POINT_CLOUD2})
    else:
        for n in range(1, n_plates + 1):
            for kind in wire.FORCEPLATE_KINDS:
                types[wire.forceplate_topic(n, kind)] = wire.WRENCH_STAMPED if kind.startswith("wrench") \
                    else wire.POINT_STAMPED
    for s in legs:
        types[leg(wire.JOINT_STATES_TOPIC, s)] = wire.JOINT_STATE
        types[leg(wire.SEGMENTS_TOPIC, s)] = wire.POSE_ARRAY
        if reactions == "cloud":
            types[leg(wire.REACTIONS_TOPIC, s)] = wire.POINT_CLOUD2
        else:
            for j in wire.REACTION_JOINTS:
                types[leg(wire.reaction_topic(j), s)] = wire.WRENCH_STAMPED
    types[wire.DIAGNOSTICS_TOPIC] = wire.DIAGNOSTIC_ARRAY
    frames = []
    period = 1e9 / rate_hz
    for f in range(len(a["markers"])):
        stamp = t0_ns + int(round(f * period))
        out = [(wire.MARKERS_TOPIC, cloud.encode(a["markers"][f], stamp)),
               (wire.MARKERS_FILTERED_TOPIC, cloud.encode(a["markers"][f], stamp))]
        p = a["plates"][f]
        if layout == "cloud":
            out += [(wire.FORCEPLATES_TOPIC, plates.encode(p, stamp)),
                    (wire.FORCEPLATES_FILTERED_TOPIC, plates.encode(p, stamp))]
        else:
            for n in range(1, n_plates + 1):
                row = p[n - 1]
                for suffix in ("", "_filtered"):
                    out += [(wire.forceplate_topic(n, "wrench" + suffix), wrench.encode(row[0:3], row[6:9], stamp)),
                            (wire.forceplate_topic(n, "cop" + suffix), point.encode(row[3:6], stamp))]
        for s in legs:
            out.append((leg(wire.JOINT_STATES_TOPIC, s),
                        joints.encode(a["angles"][f], a["velocity"][f], a["effort"][f], stamp)))
            out.append((leg(wire.SEGMENTS_TOPIC, s), poses.encode(a["poses"][f, :, :3], a["poses"][f, :, 3:], stamp)))
            if reactions_cdr is not None:  # centres (the segment origins stand in), forces, moments
                r = a["reactions"][f]
                rows = np.concatenate([a["poses"][f, :5, :3], r], axis=1)
                out.append((leg(wire.REACTIONS_TOPIC, s), reactions_cdr.encode_rows(rows, stamp)))
            else:
                for j, joint in enumerate(wire.REACTION_JOINTS):
                    r = a["reactions"][f, j]
                    out.append((leg(wire.reaction_topic(joint), s), wrench.encode(r[:3], r[3:], stamp)))
        if f % int(round(rate_hz)) == 0:
            out.append((wire.DIAGNOSTICS_TOPIC, serialize_message(mm.diagnostics_msg(
                [{"name": "bench: source", "level": 0, "message": "ok", "values": {"frame": str(f)}}], stamp))))
        frames.append(out)
    latched = [(wire.MARKER_LABELS_TOPIC, serialize_message(mm.labels_msg(labels)))]
    return frames, types, latched


def _node(out: Path, rrd: bool, side: str):
    import rclpy
    from rclpy.parameter import Parameter

    from legfoot_ros.nodes.recorder import RecorderNode

    params = [Parameter("out", value=str(out)), Parameter("rrd", value=str(out / "view.rrd") if rrd else ""),
              Parameter("legs", value=["right", "left"] if side == "both" else [""])]
    if not rclpy.ok():
        rclpy.init()
    return RecorderNode(parameter_overrides=params)


def in_process(args: argparse.Namespace) -> dict:
    """The recorder's handlers on the mix, in this process (see the module docstring)."""
    from rclpy.serialization import deserialize_message

    from legfoot_ros.nodes import messages as mm

    t0_ns = time.time_ns()
    frames, _, latched = message_mix(args.rate, args.seconds, args.plates, args.layout, args.side, t0_ns,
                                     args.reactions)
    with tempfile.TemporaryDirectory() as tmp:
        node = _node(Path(tmp), not args.no_rrd, args.side)
        handlers = {topic: (sub, handler) for topic, sub, handler in node._polled}
        latched_subs = {t: s for t, s in node._subs.items() if t not in handlers}
        for topic, raw in latched:            # the labels (latched: a callback, not polled)
            sub = latched_subs[topic]
            node._on_message(topic, node._handler(topic, wire.STRING), deserialize_message(raw, sub.msg_type))
        missing = sorted({t for f in frames for t, _ in f if t not in handlers})
        if missing:
            raise SystemExit(f"the recorder does not subscribe {missing} (a version without the plate cloud needs "
                             "--layout per-plate, one without the reactions cloud --reactions per-joint)")
        send = getattr(node, "_send_rerun", None)
        per_poll = max(1, int(round(args.rate * POLL_MS / 1000)))
        per_send = max(1, int(round(args.rate * RERUN_MS / 1000)))
        per_flush = max(1, int(round(args.rate * FLUSH_S)))
        messages = 0
        cpu0, wall0 = time.process_time(), time.perf_counter()
        for start in range(0, len(frames), per_poll):
            batch = []
            for frame in frames[start:start + per_poll]:
                for topic, raw in frame:
                    sub, handler = handlers[topic]
                    msg = raw if sub.raw else deserialize_message(raw, sub.msg_type)
                    batch.append((mm.stamp_ns_of(raw), len(batch), topic, handler, msg))
            batch.sort(key=lambda b: (b[0], b[1]))
            for _, _, topic, handler, msg in batch:
                node._on_message(topic, handler, msg)
            messages += len(batch)
            end = start + per_poll
            if send is not None and end // per_send != start // per_send:
                send()
            if end // per_flush != start // per_flush:
                node._flush_chunk()
        if send is not None:
            send()
        if node.rerun is not None:
            node.rerun._rec.flush()           # rerun's encoder and file sink finish their share
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        summary = node.close()
        node.destroy_node()
    n = len(frames)
    return {"mode": "in_process", "layout": args.layout, "reactions": args.reactions, "side": args.side,
            "rrd": not args.no_rrd,
            "rate_hz": args.rate, "frames": n, "messages_per_frame": round(messages / n, 2),
            "cpu_us_per_frame": round(1e6 * cpu / n, 1), "wall_us_per_frame": round(1e6 * wall / n, 1),
            "cpu_share_at_rate": round(cpu / n * args.rate, 3), "written": int(summary["messages"]),
            "skipped": summary["skipped"], "errors": summary["errors"][:3]}


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def over_dds(args: argparse.Namespace) -> dict:
    """The recorder as its own process, the mix published to it at the rate (module docstring)."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from legfoot_ros.nodes import messages as mm

    t0_ns = time.time_ns() + int(5e9)
    frames, types, latched = message_mix(args.rate, args.seconds, args.plates, args.layout, args.side, t0_ns,
                                         args.reactions)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        cmd = [sys.executable, "-m", "legfoot_ros.nodes.recorder", "--ros-args", "-p", f"out:={out}",
               "-p", f"rrd:={out / 'view.rrd' if not args.no_rrd else ''}",
               "-p", f"legs:={json.dumps(['right', 'left'] if args.side == 'both' else [''])}"]
        rec = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, start_new_session=True, cwd=tmp)   # not a checkout: PYTHONPATH's package
        rclpy.init()
        node = rclpy.create_node("bench_recorder_driver")
        stream = QoSProfile(depth=wire.STREAM_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        latch = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pubs = {t: node.create_publisher(mm.message_class(k), t, stream) for t, k in types.items()}
        pubs.update({t: node.create_publisher(mm.message_class(wire.STRING), t, latch) for t, _ in latched})
        try:
            deadline = time.monotonic() + 60
            while min(p.get_subscription_count() for p in pubs.values()) < 1:
                if time.monotonic() > deadline or rec.poll() is not None:
                    raise SystemExit("the recorder did not subscribe every topic: " + (rec.stdout.read()
                                                                                       if rec.poll() else ""))
                time.sleep(0.05)
            time.sleep(1.0)
            for topic, raw in latched:
                pubs[topic].publish(raw)
            time.sleep(0.5)
            cpu0 = _cpu_s(rec.pid)
            start = time.perf_counter()
            period = 1.0 / args.rate
            for k, frame in enumerate(frames):
                delay = start + k * period - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                for topic, raw in frame:
                    pubs[topic].publish(raw)
            sent_s = time.perf_counter() - start
            for p in pubs.values():
                p.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
            time.sleep(0.3)                      # its last poll and rerun period
            cpu = _cpu_s(rec.pid) - cpu0
        finally:
            rec.send_signal(2)
            try:
                text, _ = rec.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                rec.kill()
                text, _ = rec.communicate()
            node.destroy_node()
            rclpy.try_shutdown()
        summary = json.loads((out / "recorder_summary.json").read_text())
    n = len(frames)
    return {"mode": "dds", "layout": args.layout, "reactions": args.reactions, "side": args.side,
            "rrd": not args.no_rrd, "rate_hz": args.rate,
            "frames": n, "messages_per_frame": round(sum(len(f) for f in frames) / n, 2),
            "sent_s": round(sent_s, 2), "cpu_us_per_frame": round(1e6 * cpu / n, 1),
            "cpu_share_at_rate": round(cpu / sent_s, 3),
            "markers_recorded": summary["written"].get(wire.MARKERS_TOPIC, 0), "skipped": summary["skipped"],
            "rerun_in_columns": "rerun_rows" in summary}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--layout", choices=("cloud", "per-plate"), default="cloud")
    ap.add_argument("--side", choices=("both", "right"), default="both")
    ap.add_argument("--reactions", choices=("cloud", "per-joint"), default="cloud",
                    help="the joint reactions as the reactions cloud or as one wrench per joint (before the cloud)")
    ap.add_argument("--rate", type=float, default=300.0, help="camera frames per second")
    ap.add_argument("--seconds", type=float, default=10.0, help="seconds of frames")
    ap.add_argument("--plates", type=int, default=4)
    ap.add_argument("--no-rrd", action="store_true", help="no rerun recording")
    ap.add_argument("--dds", action="store_true", help="the recorder as its own process, the mix over DDS")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    import legfoot_ros
    res = over_dds(args) if args.dds else in_process(args)
    res["package"] = str(Path(legfoot_ros.__file__).parent)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"recorder, {res['mode']}: {res['frames']} frames at {res['rate_hz']:g} Hz, {res['side']} legs, "
              f"plates {res['layout']}, reactions {res['reactions']} ({res['messages_per_frame']} messages/frame), rerun "
              f"{'on' if res['rrd'] else 'off'}; {res['package']}")
        print(f"  CPU {res['cpu_us_per_frame']:.0f} us/frame = {100 * res['cpu_share_at_rate']:.0f} % of a core "
              f"at {res['rate_hz']:g} Hz" + (f"; wall {res['wall_us_per_frame']:.0f} us/frame"
                                             if "wall_us_per_frame" in res else
                                             f"; markers recorded {res['markers_recorded']} of {res['frames']}"))
        if res.get("skipped"):
            print(f"  skipped: {res['skipped']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
