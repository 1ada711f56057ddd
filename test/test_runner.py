"""The graph runner's process handling without ROS: the stop order, the parameters' text and the
nodes' environment."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from legfoot_ros.run.runner import GraphRunner, _param

# a process that says when it got SIGINT (wall time, ns), lingers ``hold`` s as a node draining
# its queues does, then says when it ended
_SCRIPT = """
import signal, sys, time
name, hold, log = sys.argv[1], float(sys.argv[2]), sys.argv[3]
def stop(*_):
    with open(log, "a") as f:
        f.write(f"{name} sigint {time.time_ns()}\\n")
    time.sleep(hold)
    with open(log, "a") as f:
        f.write(f"{name} ended {time.time_ns()}\\n")
    sys.exit(0)
signal.signal(signal.SIGINT, stop)
print("up", flush=True)
while True:
    time.sleep(0.01)
"""


def test_stop_all_stops_the_source_then_the_recorder_then_the_rest(tmp_path: Path) -> None:
    """``stop_all`` sends SIGINT to the source first and waits for it, then to the recorder and
    waits until it has ended (it closes its bag while the publishers still live), and only then
    to the other nodes; every process ends and its pid is in logs/pids.json."""
    events = tmp_path / "events.txt"
    runner = GraphRunner({}, {}, tmp_path, prog="test", timing=False)
    holds = {"dynamics": 0.0, "recorder": 0.5, "source": 0.2, "filter": 0.0}
    procs = {name: runner.spawn(name, [sys.executable, "-c", _SCRIPT, name, str(hold), str(events)])
             for name, hold in holds.items()}
    deadline = time.monotonic() + 30
    for name in holds:
        while "up" not in (tmp_path / f"{name}.log").read_text():
            assert time.monotonic() < deadline and procs[name].poll() is None, (tmp_path / f"{name}.log").read_text()
            time.sleep(0.02)
    assert json.loads((tmp_path / "pids.json").read_text()) == {n: p.pid for n, p in procs.items()}
    runner.stop_all()
    assert all(p.returncode == 0 for p in procs.values())
    at = {}
    for line in events.read_text().split("\n"):
        if line:
            name, what, ns = line.split()
            at[name, what] = int(ns)
    assert at["source", "ended"] < at["recorder", "sigint"]
    assert at["recorder", "ended"] < min(at["dynamics", "sigint"], at["filter", "sigint"])


def test_parameters_are_written_as_ros_takes_them() -> None:
    """``-p name:=value`` text: booleans as true/false, lists as YAML flow sequences of strings
    (JSON), paths and numbers as their text."""
    assert _param(True) == "true" and _param(False) == "false"
    assert _param(["/legfoot/markers", Path("/a b")]) == '["/legfoot/markers", "/a b"]'
    assert _param(Path("/tmp/x.yaml")) == "/tmp/x.yaml" and _param(2) == "2" and _param(0.5) == "0.5"


def test_a_run_on_this_machine_only_gives_fast_dds_a_short_announcement_period(tmp_path: Path) -> None:
    """Under ``LOCALHOST`` (the default) the nodes' environment names the launcher's Fast DDS
    profile: an XML document whose default participant announces itself every 0.5 s (Fast DDS's
    default 3 s left a new participant unheard for 1.5-1.7 s in about 4 starts of 10, measured;
    docs/network.md). A profile file the user gives (either variable) and a run over the
    network (``SUBNET``, a discovery server) are left as they are. rclpy makes a node with
    the profile without a word from Fast DDS's XML parser."""
    import os
    import subprocess
    import xml.etree.ElementTree as ET

    from legfoot_ros.run.runner import LOCALHOST_ANNOUNCEMENT_S, node_env

    base = {k: v for k, v in os.environ.items()
            if k not in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DISCOVERY_SERVER", "FASTRTPS_DEFAULT_PROFILES_FILE",
                         "FASTDDS_DEFAULT_PROFILES_FILE")}
    env = node_env(base, partial=False)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    profile = Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"])
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    (participant,) = ET.parse(profile).getroot().findall("f:participant", ns)
    assert participant.get("is_default_profile") == "true"
    period = participant.find("f:rtps/f:builtin/f:discovery_config/f:leaseAnnouncement", ns)
    seconds = int(period.find("f:sec", ns).text) + int(period.find("f:nanosec", ns).text) * 1e-9
    assert seconds == LOCALHOST_ANNOUNCEMENT_S == 0.5
    mine = tmp_path / "mine.xml"
    for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        given = node_env({**base, var: str(mine)}, partial=False)
        assert given[var] == str(mine) and given.get("FASTRTPS_DEFAULT_PROFILES_FILE", str(mine)) == str(mine)
    for network in ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, {"ROS_DISCOVERY_SERVER": "10.0.0.2:11811"}):
        assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in node_env({**base, **network}, partial=True)
    import tempfile
    from unittest import mock
    not_a_folder = tmp_path / "a_file"
    not_a_folder.write_text("")
    with mock.patch.object(tempfile, "gettempdir", return_value=str(not_a_folder)):  # the profile cannot be written
        assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in node_env(base, partial=False)  # Fast DDS's defaults

    code = ("import rclpy; rclpy.init(); n = rclpy.create_node('profile_check'); "
            "print(n.get_name()); n.destroy_node(); rclpy.shutdown()")
    done = subprocess.run([sys.executable, "-c", code], env={**env, "ROS_DOMAIN_ID": "101"}, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == "profile_check", done.stderr
    assert "XMLPARSER" not in done.stderr and "rror" not in done.stderr, done.stderr
