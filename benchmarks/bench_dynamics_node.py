"""The dynamics node's own work per frame, in process, without DDS (issue #4), on demand.

Builds ``legfoot_dynamics`` (rclpy node, its publishers have no subscribers) with the bundled
synthetic subject, and feeds it the serialized messages the marker source publishes for each
frame of the bundled sample (a cloud of both legs and a wrench and a COP per plate, CDR bytes as
they come off the wire: a marker cloud and a plate cloud per frame), calling the node's own input
callbacks. The time per frame is what the
node spends on a frame besides rclpy's take and Fast DDS: decoding, frame assembly, plates to the
foot, the streaming filter and inverse dynamics, encoding and publish calls. It is also a
gauge of the machine: compare it between runs before comparing graph latencies. Printed: the
wall time per frame, the process's CPU time per frame (all threads: Fast DDS's too) and the
messages published per frame by topic.

``--recorder``: a ``legfoot_recorder`` process subscribes the node's outputs (over DDS, as in the
graph; ROS_DOMAIN_ID from the environment: set one of your own) and each pass starts once every
stream output is matched, so the publish calls pay for a matched reader (without it a publish
with no subscriber is cheap).

    .venv/bin/python benchmarks/bench_dynamics_node.py [--mode fixed_lag|prefiltered] [--repeats 3]
    .venv/bin/python benchmarks/bench_dynamics_node.py --trial /tmp/synth_1000 --lag 100   # legfoot synth --rate 1000
    .venv/bin/python benchmarks/bench_dynamics_node.py --trial /tmp/synth_300 --recorder    # legfoot synth --rate 300
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mode", choices=("fixed_lag", "prefiltered", "causal"), default="fixed_lag",
                    help="fixed_lag/causal: the filter inside the node (--filter-in dynamics); prefiltered: behind "
                         "the filter node")
    ap.add_argument("--repeats", type=int, default=3, help="passes over the trial, each with a fresh node")
    ap.add_argument("--trial", type=Path, default=ROOT / "bags",
                    help="a 'legfoot synth --out DIR' folder (default: the bundled sample in bags/)")
    ap.add_argument("--lag", type=int, default=None, help="fixed_lag lag, frames (default: the node's lag in ms)")
    ap.add_argument("--no-controller", action="store_true", help="without the controller estimate")
    ap.add_argument("--reaction-topics", action="store_true",
                    help="also the per-joint reaction wrenches (the node's reaction_topics)")
    ap.add_argument("--recorder", action="store_true",
                    help="a recorder process subscribes the outputs (each pass waits until they are matched)")
    ap.add_argument("--profile", action="store_true", help="print cProfile's top functions of the last pass")
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    work = Path(tempfile.mkdtemp(prefix="legfoot_bench_dyn_"))
    subject = work / "subject.yaml"
    subprocess.run([sys.executable, "-m", "legfoot_ros.cli", "calibrate", str(args.trial / "synthetic_static.tsv"),
                    "--markers", "legfoot_synthetic", "--side", "right", "--out", str(subject)],
                   check=True, stdout=subprocess.DEVNULL)

    import rclpy

    from legfoot_ros.nodes.dynamics import DynamicsNode
    from legfoot_ros.nodes.marker_source import capture_playlist
    from legfoot_ros import wire
    from legfoot_ros.wire import MARKERS_TOPIC

    playlist = capture_playlist(args.trial / "synthetic_walk.tsv", "legfoot_synthetic",
                                args.trial / "synthetic_static.tsv", 0.0, float("inf"), "frame")
    frames = [[(topic, bytes(msg)) for topic, msg in ev.build(10**18)] for ev in playlist.events]
    lag = [] if args.lag is None else ["-p", f"lag_frames:={args.lag}"]
    rclpy.init(args=["--ros-args", "-p", f"subject:={subject}", "-p", f"mode:={args.mode}", *lag,
                     "-p", f"controller:={'false' if args.no_controller else 'true'}",
                     *(["-p", "reaction_topics:=true"] if args.reaction_topics else []),
                     "-p", f"filtered:={'true' if args.mode == 'prefiltered' else 'false'}"])
    per_frame, cpu_per_frame, publish_frame, publish_calls = [], [], [], []
    recorder = None
    if args.recorder:
        recorder = subprocess.Popen([sys.executable, "-m", "legfoot_ros.nodes.recorder", "--ros-args", "-p",
                                     f"out:={work / 'recorder'}"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL, start_new_session=True, cwd=work)
    try:
        for _ in range(args.repeats):
            node = DynamicsNode()
            if recorder is not None:  # every stream output (not the best-effort copy) heard by the recorder
                stream = set(wire.dynamics_outputs()) - {wire.JOINT_STATES_BEST_EFFORT_TOPIC, wire.DYNAMICS_DONE_TOPIC}
                wanted = [p for p in node.publishers if p.topic_name in stream]
                deadline = time.monotonic() + 60
                while min(p.get_subscription_count() for p in wanted) < 1:
                    if time.monotonic() > deadline or recorder.poll() is not None:
                        raise SystemExit("the recorder did not subscribe the outputs "
                                         f"{[p.topic_name for p in wanted if not p.get_subscription_count()]}")
                    time.sleep(0.05)
            sent: dict[str, int] = {}
            spent: dict[str, float] = {}
            for pub in node.publishers:  # count and time what each output publishes (overhead: ~0.3 us a call)
                def counted(msg, _publish=pub.publish, _topic=pub.topic_name):
                    t = time.perf_counter()
                    _publish(msg)
                    spent[_topic] = spent.get(_topic, 0.0) + time.perf_counter() - t
                    sent[_topic] = sent.get(_topic, 0) + 1
                pub.publish = counted
            outputs = [0.0]  # the time in _publish_frame: the recorded stream's encoding and publish calls

            def timed(out, trigger_ns, _publish_frame=node._publish_frame):
                t = time.perf_counter()
                _publish_frame(out, trigger_ns)
                outputs[0] += time.perf_counter() - t
            node._publish_frame = timed
            for _topic, msg in playlist.latched_messages():
                node._on_labels(msg)
            inputs = [(node._on_markers_raw if topic == MARKERS_TOPIC else node._on_plates_raw, raw)
                      for msgs in frames for topic, raw in msgs]
            prof = None
            if args.profile and _ == args.repeats - 1:
                import cProfile
                prof = cProfile.Profile()
                prof.enable()
            t0, c0 = time.perf_counter(), time.process_time()
            for call, raw in inputs:
                call(raw)
            per_frame.append((time.perf_counter() - t0) / len(frames))
            cpu_per_frame.append((time.process_time() - c0) / len(frames))
            publish_frame.append(outputs[0] / len(frames))
            publish_calls.append(sum(spent.values()) / len(frames))
            if prof is not None:
                import pstats
                prof.disable()
                pstats.Stats(prof).sort_stats("tottime").print_stats(25)
            kinetic = node.with_kinetics
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
        if recorder is not None:
            recorder.send_signal(2)
            try:
                recorder.wait(timeout=30)
            except subprocess.TimeoutExpired:
                recorder.kill()
    us, cpu = 1e6 * np.array(per_frame), 1e6 * np.array(cpu_per_frame)
    streams = {t: n for t, n in sent.items() if n > 2}  # per-frame outputs (not ready/done/diagnostics)
    print(f"dynamics node, mode {args.mode}, {len(frames)} frames of {args.trial / 'synthetic_walk.tsv'} "
          f"({kinetic} with kinetics), "
          f"{os.cpu_count()} CPUs{', outputs matched by a recorder' if args.recorder else ''}: {np.median(us):.0f} us "
          f"per frame (passes: {', '.join(f'{u:.0f}' for u in us)}), CPU {np.median(cpu):.0f} us per frame "
          f"(passes: {', '.join(f'{u:.0f}' for u in cpu)})")
    print(f"  messages published per frame: {sum(streams.values()) / len(frames):.2f} "
          f"({', '.join(f'{t} {n}' for t, n in sorted(streams.items()))})")
    pf, pc = 1e6 * np.array(publish_frame), 1e6 * np.array(publish_calls)
    print(f"  in _publish_frame (the recorded stream's outputs: encoding and publish): {np.median(pf):.1f} us per frame "
          f"(passes: {', '.join(f'{u:.1f}' for u in pf)}); in publish calls (every output): {np.median(pc):.1f} us "
          f"per frame (passes: {', '.join(f'{u:.1f}' for u in pc)}); by topic, us per message: "
          + ", ".join(f"{t} {1e6 * spent[t] / n:.1f}" for t, n in sorted(streams.items())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
