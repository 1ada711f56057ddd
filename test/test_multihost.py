"""The node graph across hosts (``legfoot replay --nodes``): three Linux network namespaces on one
machine (``netns_lab`` of the tests: one bridge, a veth pair per host, private 10.213.X.0/24
addresses, nothing linked to the machine's own interfaces), DDS over UDPv4 only (no shared
memory between the namespaces).

* capture host: ``legfoot replay bags/synthetic_walk.tsv --nodes source`` (the bundled walk,
  331 frames at 100 Hz, played at 4x; no subject on that host), or (``live``) the QTM emulator
  serving the same walk at 2x on the namespace's 127.0.0.1 and ``legfoot live --nodes source
  --plates 2``, stopped with SIGINT once the emulator has sent every frame;
* processing host (the hub): ``--nodes filter,dynamics,recorder``;
* controller host: the example orthosis controller and a probe (``nodes._probe``) that counts
  the joint states and the controller's commands it hears.

Replay over a discovery server, live over multicast: multicast (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, the links carry
multicast) and a discovery server (``legfoot discovery-server`` on the processing host,
``ROS_DISCOVERY_SERVER`` everywhere, multicast off on every link and no multicast route).
Every frame the source published must be in the processing host's recording and at the probe,
and the capture host must have sent the stream over its link. Skipped, saying why, where
network namespaces cannot be made (not root, no ``ip``).
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros import wire
from netns_lab import NetnsLab, NetnsUnavailableError, split_replay, unavailable_reason
from support import ros_domain


ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "bags" / "synthetic_walk.tsv"
STATIC = ROOT / "bags" / "synthetic_static.tsv"
MAP = ROOT / "config" / "markers" / "legfoot_synthetic.yaml"
FRAMES = 331


@pytest.fixture(scope="module")
def lab_ok():
    why = unavailable_reason()
    if why is None:  # can we really? (a container may refuse CAP_NET_ADMIN even to root)
        r = subprocess.run(["ip", "netns", "add", f"lfprobe{os.getpid()}"], capture_output=True, text=True)
        if r.returncode != 0:
            why = f"ip netns add refused: {r.stderr.strip()}"
        else:
            subprocess.run(["ip", "netns", "del", f"lfprobe{os.getpid()}"], capture_output=True)
    if why:
        pytest.skip(f"network namespaces cannot be made here: {why}")


@pytest.fixture(scope="module")
def subject(tmp_path_factory) -> Path:
    from legfoot_ros.cli import main
    path = tmp_path_factory.mktemp("subject") / "subject.yaml"
    assert main(["calibrate", str(STATIC), "--markers", str(MAP), "--side", "right", "--out", str(path)]) == 0
    return path


def _stamps(msgs) -> np.ndarray:
    return np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in msgs], dtype=np.int64)


# each discovery once and each launcher once: replay over a discovery server, live over multicast
@pytest.mark.graph
@pytest.mark.parametrize("kind, discovery", [("replay", "server"), ("live", "multicast")])
def test_every_frame_crosses_three_hosts(tmp_path, lab_ok, subject, kind, discovery):
    from legfoot_ros.recordings.recording import read_recording
    from legfoot_ros.nodes._timing import load_marks

    try:
        with NetnsLab(multicast=discovery == "multicast") as lab:
            if discovery == "server":  # really no multicast on the links
                links = subprocess.run(["ip", "-n", lab.ns("capture"), "link", "show", "eth0"],
                                       capture_output=True, text=True).stdout
                assert "MULTICAST" not in links, links
            run = split_replay(lab, tmp_path, walk=WALK, markers=str(MAP), subject=subject, discovery=discovery,
                               env=dict(os.environ, LEGFOOT_LAB_DOMAIN=str(ros_domain())), kind=kind,
                               rate=4.0 if kind == "replay" else 2.0)
            names = {lab.ns(h) for h in lab.hosts}
    except NetnsUnavailableError as exc:
        pytest.skip(f"network namespaces cannot be made here: {exc}")
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert not any(n in listed for n in names), listed  # cleaned up
    logs = {h: (tmp_path / f"{h}.log").read_text() for h in ("capture", "processing", "controller")}
    assert run["status"]["capture"] == 0 and run["status"]["processing"] == 0, logs
    assert run["status"]["probe"] == 0 and run["status"]["controller"] == 0, logs["controller"]  # ended by its SIGINT

    cap = json.loads((run["capture"] / "summary.json").read_text())
    proc = json.loads((run["processing"] / "summary.json").read_text())
    assert cap["nodes"] == ["source"] and set(proc["nodes"]) == {"dynamics", "filter", "recorder"}
    assert cap["source_node"]["marker_frames"] == FRAMES
    if kind == "live":  # the qtm source read every frame the emulator sent on the capture host
        assert cap["source_node"]["frames_skipped"] == 0 and cap["source_node"]["reconnects"] == 0
    assert proc["filter_node"]["frames_out"] == FRAMES and proc["dynamics_node"]["frames_out"] == FRAMES

    sent = load_marks(run["capture"] / "logs" / "source_timing.npy")[:, 0]
    assert len(sent) == FRAMES
    rec = read_recording(run["processing"] / "recording", topics=[wire.JOINT_STATES_TOPIC, wire.MARKERS_TOPIC])
    js = _stamps(rec[wire.JOINT_STATES_TOPIC])
    assert len(js) == FRAMES and np.array_equal(np.sort(js), np.sort(sent))  # every frame, once
    assert np.array_equal(np.sort(_stamps(rec[wire.MARKERS_TOPIC])), np.sort(sent))
    probe = np.load(run["probe"])
    assert np.array_equal(np.sort(probe["joint_states"][:, 0]), np.sort(sent))  # on the third host too
    assert len(probe["commands"]) > 0 and set(probe["commands"][:, 0]) <= set(sent)  # the controller answered
    # the stream went over the capture host's link (markers and plates: far more than discovery)
    assert run["tx_bytes"]["capture"] > 500_000, run["tx_bytes"]


# -- the options, without a graph

@pytest.mark.parametrize("argv, words", [
    (["replay", str(WALK), "--markers", str(MAP), "--nodes", "source,foo"], ["--nodes", "unknown node 'foo'"]),
    (["replay", str(WALK), "--markers", str(MAP), "--nodes", ","], ["--nodes", "expected a comma list"]),
    (["replay", str(WALK), "--markers", str(MAP), "--nodes", "filter", "--filter-in", "dynamics"],
     ["--nodes: filter", "--filter-in dynamics"]),
    (["replay", str(WALK), "--markers", str(MAP), "--nodes", "recorder", "--no-recorder"], ["--nodes: recorder"]),
    (["replay", str(WALK), "--markers", str(MAP), "--nodes", "source", "--duration", "5"], ["--duration"]),
    (["live", "--markers", str(MAP), "--nodes", "filter,dynamics", "--filter-in", "node"], ["--qtm", "--plates"]),
    (["live", "--markers", str(MAP), "--nodes", "dynamics", "--plates", "2"], ["--subject", "--static"]),
    (["discovery-server", "--address", "lab-host"], ["--address", "IPv4"]),
])
def test_bad_graph_options_are_one_line_naming_the_option(tmp_path, capsys, argv, words):
    from legfoot_ros.cli import main
    assert main([*argv, "--out", str(tmp_path / "out")] if argv[0] != "discovery-server" else argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err


def test_discovery_server_runs_the_wheels_tool_and_says_what_to_give_the_nodes(tmp_path):
    """``legfoot discovery-server`` runs the Fast DDS wheel's server on 127.0.0.1 (its libraries
    found), prints the ROS_DISCOVERY_SERVER the nodes need and ends on SIGINT with exit 0. One
    process, no node: a fast test."""
    import signal
    import socket
    import sys
    import time

    import netns_lab
    from legfoot_ros.cli.discovery import server_command

    cmd, env = server_command(11811, "127.0.0.1")
    ldd = subprocess.run(["ldd", cmd[0]], env=env, capture_output=True, text=True).stdout
    assert "not found" not in ldd, ldd
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # a free UDP port on loopback
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    log = tmp_path / "server.log"
    with open(log, "w") as out:
        p = subprocess.Popen([sys.executable, "-c", netns_lab.LAUNCH, "discovery-server", "--port", str(port)],
                             stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            end = time.monotonic() + 20
            while "Server is running" not in log.read_text() and time.monotonic() < end and p.poll() is None:
                time.sleep(0.1)
            assert f"ROS_DISCOVERY_SERVER=127.0.0.1:{port}" in log.read_text(), log.read_text()
            assert "Server is running" in log.read_text(), log.read_text()
            os.killpg(p.pid, signal.SIGINT)
            assert p.wait(timeout=20) == 0, log.read_text()
        finally:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
