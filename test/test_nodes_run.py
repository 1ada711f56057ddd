"""``run_node`` (the filter, dynamics and controller nodes' main): a stop signal that comes while
a callback runs inside rclpy's EventsExecutor ends the node cleanly, its summary written, exit 0.
An exception raised inside the executor's C++ code would abort the process instead (pybind11
``terminate``: exit by SIGABRT, no summary), which is what a Python ``KeyboardInterrupt`` from
rclpy's own signal handler did."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from support import ros_domain

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]

_NODE = """
import sys, time
from rclpy.node import Node
from legfoot_ros.nodes._run import run_node

class Busy(Node):
    def __init__(self):
        super().__init__("legfoot_test_busy")
        self.declare_parameter("summary_path", sys.argv[1])
        self.ticks = 0
        self.create_timer(0.01, self.tick)

    def tick(self):  # busy most of the time: a signal lands inside a callback
        self.ticks += 1
        if self.ticks == 1:
            print("spinning", flush=True)
        time.sleep(0.2)

    def stats(self):
        return {"ticks": self.ticks}

run_node(Busy, "legfoot_test_busy", [])
"""


def test_a_signal_during_a_callback_ends_the_node_cleanly(tmp_path):
    summary = tmp_path / "summary.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "ROS_DOMAIN_ID": str(ros_domain())}
    proc = subprocess.Popen([sys.executable, "-c", _NODE, str(summary)], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "spinning", proc.communicate(timeout=30)
    time.sleep(0.5)
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGTERM):  # each lands in a callback's sleep (0.2 s of 0.21 s)
        proc.send_signal(sig)
        time.sleep(0.05)
    _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "terminate called" not in err and "Traceback" not in err, err
    assert json.loads(summary.read_text())["ticks"] >= 1
