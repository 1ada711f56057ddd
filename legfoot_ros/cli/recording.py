"""``legfoot recording recover DIR``: finish a recording whose recorder was killed.

The recorder writes complete, flushed MCAP chunks as it goes (at most ``chunk_period_s`` apart)
and an early ``metadata.yaml``; a recorder killed (SIGKILL, power to the process lost) leaves
the MCAP without its summary. ``recover`` keeps every complete chunk from the start
(CRC-checked), drops the torn tail, writes the summary, footer and magic and rewrites
``metadata.yaml`` with the true counts, so ``ros2 bag``, rosbags and the mcap reader read it.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parsers(sub) -> None:
    """Register ``recording`` (subcommand ``recover``) on the ``legfoot`` subparsers."""
    p = sub.add_parser("recording", help="tools for rosbag2 recordings (recover one cut short)",
                       description="Tools for the rosbag2 recordings legfoot writes.")
    rsub = p.add_subparsers(dest="recording_command", metavar="ACTION", required=True)
    r = rsub.add_parser("recover", help="finish a recording cut short (its recorder killed)",
                        description=__doc__.split("\n\n")[1])
    r.add_argument("dir", type=Path, metavar="DIR", help="the rosbag2 directory (or its .mcap file)")
    r.set_defaults(handler=cmd_recover)


def cmd_recover(args: argparse.Namespace) -> int:
    """Recover DIR and print what was kept and dropped (exit 0; 1 if DIR is not a recording)."""
    from legfoot_ros.recordings.recording import recover_recording

    rec = recover_recording(args.dir)
    prog = "legfoot recording recover"
    if rec.already_complete:
        print(f"{prog}: {args.dir}: complete already ({rec.chunks} chunks, {rec.messages} messages); nothing to do")
        return 0
    print(f"{prog}: {args.dir}: kept {rec.chunks} complete chunks, {rec.messages} messages; dropped "
          f"{rec.dropped_bytes} bytes of a torn tail" + (f" ({rec.reason})" if rec.reason else ""))
    for topic, n in rec.counts.items():
        print(f"  {topic:45s} {n:8d}")
    return 0
