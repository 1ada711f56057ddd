"""Jazzy-style main() shared by the filter and dynamics nodes."""

from __future__ import annotations

import json
import signal
import sys
from pathlib import Path
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def run_node(factory: Callable[[], Node], name: str, args: list[str] | None = None) -> None:
    """Create the node and spin it; SIGINT/SIGTERM end it cleanly. A node with ``stats()`` and a
    ``summary_path`` parameter writes its statistics there as JSON on the way out. A bad
    parameter (ValueError at start) is one line on stderr and exit status 2."""
    rclpy.init(args=args)
    node = None
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        sys.exit(2)
    finally:
        if node is not None:
            path = node.get_parameter("summary_path").value if node.has_parameter("summary_path") else ""
            if path and hasattr(node, "stats"):
                Path(path).write_text(json.dumps(node.stats(), indent=2))
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
