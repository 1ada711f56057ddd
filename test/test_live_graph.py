"""``legfoot live``: the node graph on a live QTM stream, against the in-process QTM emulator over
real TCP on loopback (127.0.0.1, an ephemeral port), with ``legfoot live`` as a subprocess
stopped with SIGINT as a user would.

References are independent of the live path: the file itself (``read_trial``: frame count and
times) and ``legfoot replay`` of the same file through the same filter and dynamics nodes. The
emulator plays the bundled synthetic walk (331 frames at 100 Hz, two 1000 Hz plates) at twice
real time.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("qtm_rt")

from legfoot_ros import wire  # noqa: E402
from legfoot_ros.qtm.emulator import QtmEmulator  # noqa: E402
from legfoot_ros.files.trials import read_trial  # noqa: E402
from support import ros_domain


ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "bags" / "synthetic_walk.tsv"
STATIC = ROOT / "bags" / "synthetic_static.tsv"
MAP = ROOT / "config" / "markers" / "legfoot_synthetic.yaml"
RATE_SCALE = 2.0
LAG = 10
REAL = ROOT.parent / "shared" / "data" / "rehazenter_2014001"


@pytest.fixture(autouse=True)
def _local_ros(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain()))


@pytest.fixture(scope="module")
def subject(tmp_path_factory) -> Path:
    from legfoot_ros.cli import main
    path = tmp_path_factory.mktemp("subject") / "subject.yaml"
    assert main(["calibrate", str(STATIC), "--markers", str(MAP), "--side", "right", "--out", str(path)]) == 0
    return path


@pytest.fixture(scope="module")
def trial():
    return read_trial(WALK)


def _stamps(msgs) -> np.ndarray:
    return np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in msgs], dtype=np.int64)


def _moments(recording: Path, rate_hz: float, n: int, topic: str = wire.JOINT_STATES_TOPIC) -> np.ndarray:
    """Joint moments (n, 7) by frame index from the joint states' stamps on ``topic`` (NaN: no
    frame): -effort (the effort is in the sense of the joint's position, the moment in Winter's)."""
    from legfoot_ros.recordings.recording import read_recording
    js = read_recording(recording, topics=[topic])[topic]
    st = _stamps(js)
    k = np.round((st - st.min()) * 1e-9 * rate_hz).astype(int)
    out = np.full((n, 7), np.nan)
    out[k] = np.array([-np.asarray(m.effort, dtype=float) for _, m in js])
    return out


def _run_live(emu: QtmEmulator, port: int, subject: Path | None, out: Path, during=None, timeout_s: float = 40.0,
              markers: str = str(MAP), who: list[str] | None = None, sig: int = signal.SIGINT) -> dict:
    """``legfoot live`` against the emulator until it has sent its last frame (plus 0.5 s), then
    ``sig`` (SIGINT: Ctrl-C); ``during(emu)`` is called once the stream has started; ``who``: the
    subject options (default --subject SUBJECT). Returns summary.json."""
    cmd = [sys.executable, "-c", "import sys; from legfoot_ros.cli import main; sys.exit(main(sys.argv[1:]))",
           "live", "--qtm", f"127.0.0.1:{port}", "--markers", markers, *(who or ["--subject", str(subject)]),
           "--out", str(out), "--filter", "fixed_lag", "--lag", str(LAG), "--no-rrd", "--late-ms", "60000"]
    out.mkdir(parents=True, exist_ok=True)
    log = open(out / "live.log", "w")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ))
    try:
        end = time.monotonic() + timeout_s
        while emu.stats["frames_sent"] == 0 and time.monotonic() < end and proc.poll() is None:
            time.sleep(0.02)
        if during is not None:
            during(emu)
        while emu.running and time.monotonic() < end and proc.poll() is None:
            time.sleep(0.02)
        time.sleep(0.5)
        assert proc.poll() is None, (out / "live.log").read_text()
        proc.send_signal(sig)
        assert proc.wait(timeout=60) == 0, (out / "live.log").read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
        log.close()
    return json.loads((out / "summary.json").read_text())


def _live_in_process(emu: QtmEmulator, port: int, subject: Path, out: Path, during=None,
                     timeout_s: float = 40.0) -> dict:
    """The live graph's nodes in this process (``inprocess.Nodes``: the QTM source, the dynamics
    node filtering itself with a fixed lag of LAG frames, the recorder) against the emulator until
    it has sent its last frame (plus 0.5 s), then ended as ``legfoot live`` ends them at Ctrl-C
    (the source first, the dynamics node's done, the recorder); ``during(emu)`` runs in a thread
    once the stream has started. Returns the nodes' summaries: ``source_node``, ``dynamics_node``,
    ``recorder``; the recording is ``out/recording``."""
    import threading

    from legfoot_ros.nodes.dynamics import DynamicsNode
    from legfoot_ros.nodes.qtm_source import QtmSourceNode
    from legfoot_ros.nodes.recorder import RecorderNode
    from inprocess import Nodes

    out.mkdir(parents=True, exist_ok=True)
    with Nodes() as nodes:
        recorder = nodes.add(RecorderNode, namespace=wire.NAMESPACE, out=out, announced_wait_s=20.0)
        dyn = nodes.add(DynamicsNode, namespace=wire.NAMESPACE, subject=subject, plates=2, mode="fixed_lag",
                        lag_frames=LAG, summary_path=out / "dynamics_summary.json", late_ms=60000.0)
        source = nodes.add(QtmSourceNode, namespace=wire.NAMESPACE, qtm_host="127.0.0.1", qtm_port=port,
                           markers=str(MAP), plates=2, wait_for_subscribers=2,
                           summary_path=out / "source_summary.json")
        nodes.spin_until(lambda: emu.stats["frames_sent"] > 0, timeout_s, "the emulator's first frame")
        thread = threading.Thread(target=during, args=(emu,)) if during is not None else None
        if thread is not None:
            thread.start()
        nodes.spin_until(lambda: not emu.running and (thread is None or not thread.is_alive()), timeout_s,
                         "the emulator's last frame")
        nodes.spin_for(0.5)
        source.finish()  # as its main at SIGINT: the done message (the frame count) and the summary
        nodes.spin_until(lambda: dyn.done, 30, "the dynamics node's done")
        recorder_summary = nodes.stop_recorder(recorder)
        nodes.finish(dyn)
        nodes.finish(source)  # destroyed last: no callback of it runs on the executor after that
    return {"source_node": json.loads((out / "source_summary.json").read_text()),
            "dynamics_node": json.loads((out / "dynamics_summary.json").read_text()), "recorder": recorder_summary}


def _live_unreachable(out: Path, subject: Path, result: dict) -> None:
    """``legfoot live --plates 2 --duration 3`` (so QTM is not asked first) with nothing listening
    at --qtm, on a ROS domain of its own; ``result``: the port, the exit status, stderr."""
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        result["port"] = port = s.getsockname()[1]
    cmd = [sys.executable, "-c", "import sys; from legfoot_ros.cli import main; sys.exit(main(sys.argv[1:]))",
           "live", "--qtm", f"127.0.0.1:{port}", "--markers", str(MAP), "--subject", str(subject), "--out", str(out),
           "--plates", "2", "--duration", "3", "--no-rrd"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=180,
                          env={**os.environ, "ROS_DOMAIN_ID": str(ros_domain())})
    result["status"], result["err"] = proc.returncode, proc.stdout + proc.stderr


@pytest.mark.graph
def test_live_graph_every_frame_in_order_stamped_by_qtm_and_moments_as_replay(tmp_path, trial, subject):
    """``legfoot live --side both --static``: the emulator serves the bundled walk once (no
    loop; that a real trial with its lab's plates in plate axes comes through the QTM client as
    the file reads is test_qtm_live's, in one process), each leg is calibrated from the static
    trial and has its own dynamics node in /legfoot/<side>, and the run is stopped by SIGHUP (the
    terminal closed, the SSH session dropped: a stop request as SIGINT is; the source first, then
    the graph, summary.json saying so, exit 0, no node of the run left running): the live source
    publishes every one of its frames, in order, stamped origin + QTM timestamp (the recording's
    marker stamps are exactly the file's frame times after the first, 10 ms apart), nothing is
    skipped or lost through either dynamics node, both legs' joint states are recorded under
    /legfoot/right/ and /legfoot/left/ (none in the graph's own namespace), and each leg's joint
    moments equal those of ``legfoot replay --side both`` of the same file with the same filter
    (fixed lag 10) to 1e-3 of each DOF's peak. Why that tolerance: the only difference between
    the two paths is QTM's wire format, float32 marker positions in mm (0.06 µm resolution here)
    and float32 forces (1e-5 N at 1 kN, as the adapter test shows); differentiated twice at 100 Hz
    the marker rounding gives ~0.01 m/s², far below 1e-3 of the moments. The box-averaged plate
    wrench is computed from the live samples as from the file's.

    Meanwhile, on a domain of its own, a live run against an unreachable QTM (nothing listening at
    --qtm; ``--plates 2 --duration 3``, so QTM is not asked first): the graph runs its 3 s, then
    the run exits 1 with one stderr line saying it never connected to that address, and no
    traceback; the source's summary counts the failed attempts and no frame (the source node's own
    exit status 1 is the launcher's reason)."""
    import threading

    from legfoot_ros.recordings.recording import read_recording, recording_summary
    from legfoot_ros.cli import main

    unreachable: dict = {}
    beside = threading.Thread(target=_live_unreachable, args=(tmp_path / "unreachable", subject, unreachable),
                              daemon=True)
    beside.start()

    walk, markers = WALK, str(MAP)
    both = ["--static", str(STATIC), "--side", "both"]
    n = len(trial.markers.time_s)
    emu = QtmEmulator(trial, rate_scale=RATE_SCALE)
    port = emu.start()
    try:
        doc = _run_live(emu, port, None, tmp_path / "live", markers=markers, sig=signal.SIGHUP, who=both)
    finally:
        emu.stop()
    assert doc["stopped_by"] == "SIGHUP"
    pids = json.loads((tmp_path / "live" / "logs" / "pids.json").read_text())
    left = [name for name, pid in pids.items() if Path(f"/proc/{pid}").exists()
            and Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"]
    for name in left:
        os.kill(pids[name], signal.SIGKILL)
    assert left == []
    src = doc["source_node"]
    assert src["marker_frames"] == n and src["frames_skipped"] == 0 and src["reconnects"] == 0
    assert src["frames_unmapped"] == 0 and doc["qtm_frames_skipped"] == 0
    # no --plates: every plate QTM has (asked before the graph starts), no warning about them or the stream
    assert doc["plates"] == {"read": len(trial.plates), "in_qtm": len(trial.plates), "requested": None}
    assert {w["code"] for w in doc["warnings"]} <= {"contact_off_plates"}, doc["warnings"]
    assert doc["frames_missing"]["frames"] == 0
    topics = recording_summary(tmp_path / "live" / "recording")["topics"]
    assert wire.JOINT_STATES_TOPIC not in topics
    for side in ("right", "left"):
        leg = doc["legs"][side]
        assert leg["dynamics_node"]["frames_out"] == n and leg["frames_missing"]["frames"] == 0, side
        assert topics[wire.leg_topic(wire.JOINT_STATES_TOPIC, side)]["count"] == n, side
        lat = leg["latency_ms"]["dynamics"]["processing"]
        assert lat["frames"] > 0.9 * n and lat["median_ms"] > 0, side

    rec = read_recording(tmp_path / "live" / "recording", topics=[wire.MARKERS_TOPIC, wire.FORCEPLATES_TOPIC])
    st = _stamps(rec[wire.MARKERS_TOPIC])
    assert len(st) == n
    expected = np.array([round(float(t) * 1e9) for t in trial.markers.time_s], dtype=np.int64)
    assert np.array_equal(st - st[0], expected - expected[0])          # in order, QTM's times
    assert np.all(np.diff(st) == round(1e9 / trial.markers.rate_hz))   # 10 ms exactly
    assert np.array_equal(_stamps(rec[wire.FORCEPLATES_TOPIC]), st)    # one plate cloud per frame, same stamp

    rp = tmp_path / "replay"
    assert main(["replay", str(walk), "--markers", markers, *both, "--out", str(rp),
                 "--filter", "fixed_lag", "--lag", str(LAG), "--rate", str(RATE_SCALE), "--no-rrd",
                 "--late-ms", "60000"]) == 0
    for side in ("right", "left"):
        topic = wire.leg_topic(wire.JOINT_STATES_TOPIC, side)
        live_m = _moments(tmp_path / "live" / "recording", trial.markers.rate_hz, n, topic)
        replay_m = _moments(rp / "recording", trial.markers.rate_hz, n, topic)
        assert np.array_equal(np.isfinite(live_m), np.isfinite(replay_m)), side
        solved = np.isfinite(live_m).all(axis=1)
        assert solved.sum() > 100, side
        peak = np.max(np.abs(replay_m[solved]), axis=0)
        rel = np.max(np.abs(live_m[solved] - replay_m[solved]), axis=0) / peak
        assert np.all(rel <= 1e-3), (side, rel)

    beside.join(timeout=180)
    err, port = unreachable.get("err", ""), unreachable.get("port")
    assert unreachable.get("status") == 1, unreachable
    lines = [ln for ln in err.splitlines() if ln.startswith("legfoot live: error:")]
    assert len(lines) == 1 and f"never connected to QTM at 127.0.0.1:{port}" in lines[0], err
    assert "Traceback" not in err
    logs = list((tmp_path / "unreachable" / "logs").glob("*.log"))
    assert logs and not [p for p in logs if "Traceback" in p.read_text(errors="replace")]
    src = json.loads((tmp_path / "unreachable" / "summary.json").read_text())["source_node"]
    assert src["connections"] == 0 and src["connect_failures"] >= 1 and src["marker_frames"] == 0


def test_connection_dropped_mid_stream_reconnects_and_reports_the_skipped_frames(tmp_path, subject, trial):
    """The emulator cuts the connection after about 100 frames and refuses new ones for 0.3 s
    (the measurement goes on): the source reconnects, the frames QTM sent meanwhile are counted
    as skipped, and that count equals the gap in QTM's frame numbers that the recording's stamps
    show (and the frames published plus skipped are the file's frames); the last /diagnostics of
    the source reports the reconnect and the same count; the graph stays alive and every frame
    after the gap gets a joint state."""
    from legfoot_ros.recordings.recording import read_recording
    from legfoot_ros.nodes import messages as mm

    n = len(trial.markers.time_s)
    emu = QtmEmulator(trial, rate_scale=RATE_SCALE)
    port = emu.start()

    def drop(e: QtmEmulator) -> None:
        end = time.monotonic() + 20
        while e.stats["frames_sent"] < 100 and time.monotonic() < end:
            time.sleep(0.005)
        assert e.drop_clients(refuse_s=0.3) == 1

    try:
        doc = _live_in_process(emu, port, subject, tmp_path / "live", during=drop)
    finally:
        emu.stop()
    src = doc["source_node"]
    rec = read_recording(tmp_path / "live" / "recording",
                         topics=[wire.MARKERS_TOPIC, wire.JOINT_STATES_TOPIC, wire.DIAGNOSTICS_TOPIC])
    st = _stamps(rec[wire.MARKERS_TOPIC])
    period = round(1e9 / trial.markers.rate_hz)
    k = (st - st[0]) // period
    assert np.array_equal((st - st[0]) % period, np.zeros_like(st))
    gaps = np.diff(k) - 1
    assert np.all(gaps >= 0) and np.count_nonzero(gaps) == 1          # in order, one gap
    assert src["reconnects"] == 1
    assert src["frames_skipped"] == int(gaps.sum()) > 0
    assert src["marker_frames"] + src["frames_skipped"] == n == len(st) + int(gaps.sum())
    diag = [s for _, m in rec[wire.DIAGNOSTICS_TOPIC] for s in mm.diagnostics_from_msg(m)
            if s["hardware_id"] == "legfoot_qtm_source"]
    assert diag and diag[-1]["values"]["reconnects"] == "1"
    assert diag[-1]["values"]["frames_skipped"] == str(src["frames_skipped"])
    js = _stamps(rec[wire.JOINT_STATES_TOPIC])
    after = st[1:][gaps > 0][0]                                      # first frame after the gap
    assert np.count_nonzero(js >= after) == np.count_nonzero(st >= after) > 100
    assert len(js) == len(st)                                         # a joint state for every frame


def test_duplicate_stray_and_stepped_back_timestamp_are_classified_and_stamps_never_go_back(tmp_path, subject,
                                                                                           trial):
    """QTM sends frame 60 twice, frame 120 with the stray frame number 7, and from frame 180 on
    timestamps 2 s earlier (frame numbers going on): the source drops the duplicate and the stray
    (counted: duplicates 1, stepped_back 1, frame 120 missing), counts the timestamp step
    (timestamps_back 1) and publishes every other frame with stamps that keep increasing by one
    period per frame number (stamp_rebases 1, no restart); the filter and the dynamics node get
    every published frame; the counts are in the source's summary and its last /diagnostics
    (the nodes in this process: what the classification does to the stream)."""
    from legfoot_ros.qtm.emulator import FrameFault
    from legfoot_ros.recordings.recording import read_recording
    from legfoot_ros.nodes import messages as mm

    n = len(trial.markers.time_s)
    emu = QtmEmulator(trial, rate_scale=RATE_SCALE)
    emu.faults.update({60: FrameFault(repeat=1), 120: FrameFault(frame_number=7),
                       180: FrameFault(timestamp_step_us=-2_000_000)})
    port = emu.start()
    try:
        doc = _live_in_process(emu, port, subject, tmp_path / "live")
    finally:
        emu.stop()
    src = doc["source_node"]
    assert (src["duplicates"], src["stepped_back"], src["timestamps_back"], src["stamp_rebases"]) == (1, 1, 1, 1)
    assert src["measurement_restarts"] == 0 and src["frames_skipped"] == 1 and src["marker_frames"] == n - 1
    rec = read_recording(tmp_path / "live" / "recording",
                         topics=[wire.MARKERS_TOPIC, wire.JOINT_STATES_TOPIC, wire.DIAGNOSTICS_TOPIC])
    st = _stamps(rec[wire.MARKERS_TOPIC])
    period = round(1e9 / trial.markers.rate_hz)
    steps = np.diff(st)
    assert len(st) == n - 1 and np.all(steps > 0)
    assert np.count_nonzero(np.abs(steps - period) > 1000) == 1          # only the stray's missing frame
    assert abs(int(steps.max()) - 2 * period) <= 1000
    assert doc["dynamics_node"]["frames_in"] == doc["dynamics_node"]["frames_out"] == n - 1
    js = _stamps(rec[wire.JOINT_STATES_TOPIC])
    assert len(js) == n - 1 and np.all(np.diff(js) > 0)
    diag = [s for _, m in rec[wire.DIAGNOSTICS_TOPIC] for s in mm.diagnostics_from_msg(m)
            if s["hardware_id"] == "legfoot_qtm_source"]
    assert diag and (diag[-1]["values"]["duplicates"], diag[-1]["values"]["stepped_back"],
                     diag[-1]["values"]["timestamps_back"]) == ("1", "1", "1")


def test_label_set_that_does_not_fit_is_not_published_and_the_graph_recovers(tmp_path, subject, trial):
    """QTM restarts its measurement with R_M1 renamed (the marker map needs R_M1): the source
    publishes none of those frames (counted as not mapped; /diagnostics says the map does not
    fit, at level ERROR), stays alive, and when QTM restarts again with the original labels it
    publishes again, its stamps still increasing (the origin advances over each restart); every
    published frame gets a joint state."""
    from legfoot_ros.recordings.recording import read_recording
    from legfoot_ros.nodes import messages as mm

    emu = QtmEmulator(trial, rate_scale=RATE_SCALE)
    port = emu.start()
    labels = list(trial.markers.labels)
    seen: dict[str, int] = {}

    def relabel(e: QtmEmulator) -> None:
        end = time.monotonic() + 20
        while e.stats["frames_sent"] < 60 and time.monotonic() < end:
            time.sleep(0.005)
        e.restart_measurement(rename={"R_M1": "X_M1"})
        time.sleep(1.2)                       # over a 1 Hz diagnostics tick
        seen["before_recovery"] = e.stats["frames_sent"]
        e.restart_measurement(labels=labels)

    try:
        doc = _live_in_process(emu, port, subject, tmp_path / "live", during=relabel)
    finally:
        emu.stop()
    src = doc["source_node"]
    n = len(trial.markers.time_s)
    assert src["measurement_restarts"] == 2 and src["label_changes"] == 2 and src["reconnects"] == 0
    assert src["frames_unmapped"] > 0
    assert src["marker_frames"] + src["frames_unmapped"] == src["frames_received"]
    assert src["marker_frames"] >= n + 60                              # the whole last measurement
    rec = read_recording(tmp_path / "live" / "recording",
                         topics=[wire.MARKERS_TOPIC, wire.JOINT_STATES_TOPIC, wire.DIAGNOSTICS_TOPIC])
    st = _stamps(rec[wire.MARKERS_TOPIC])
    assert len(st) == src["marker_frames"] and np.all(np.diff(st) > 0)
    assert len(_stamps(rec[wire.JOINT_STATES_TOPIC])) == len(st)
    diag = [s for _, m in rec[wire.DIAGNOSTICS_TOPIC] for s in mm.diagnostics_from_msg(m)
            if s["hardware_id"] == "legfoot_qtm_source"]
    assert any(s["level"] == 2 and "does not fit" in s["values"]["label_map"] for s in diag)
    assert diag[-1]["values"]["label_map"].startswith("mapped")


def test_label_mapper_equals_the_marker_map_frame_by_frame():
    """The live source maps each frame with ``FrameMarkerMap`` (labels looked up and static
    cluster offsets computed once per label set); it gives what ``apply_marker_map`` gives for
    the whole trial, frame by frame, occluded markers included: renamed labels and static
    clusters (the bundled sample with its static trial) and combinations (rehazenter's navicular
    and cuboid from other markers, shared real trial)."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS, apply_marker_map
    from legfoot_ros.nodes.qtm_source import LabelMapper

    cases = [(read_trial(WALK), load_marker_map(str(MAP)), read_trial(STATIC).markers)]
    if REAL.is_dir():
        cases.append((read_trial(REAL / "2014001_C1_01.c3d"), load_marker_map("rehazenter_2014001"), None))
    for trial, mmap, static in cases:
        sides = [s for s in ("right", "left") if s in mmap.sides]
        markers = trial.markers
        markers.positions_m[::7, 3] = np.nan            # occlusions, also of cluster and combination labels
        markers.positions_m[::11, len(markers.labels) // 2] = np.nan
        whole = [apply_marker_map(markers, mmap, side, static=static) for side in sides]
        mapper = LabelMapper(mmap, sides, tuple(markers.labels), static)
        for k in range(0, len(markers.time_s), 5):
            got = mapper.positions(markers.positions_m[k])
            want = np.concatenate([np.stack([pm.positions[m][k] if m in pm.positions else np.full(3, np.nan)
                                             for m in PROTOCOL_MARKERS]) for pm in whole])
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, equal_nan=True)

def test_plates_are_asked_of_qtm_and_the_live_source_says_what_it_streams(tmp_path, trial, monkeypatch, capfd):
    """``legfoot live`` without --plates asks QTM for its force plates before the graph starts
    (the emulator of the bundled walk: 2; a QTM that cannot be reached is an error that says to
    give --plates). The live source started for 1 plate says so on its ready topic, then, once
    connected, QTM's own count (2, ``plates_from`` qtm), and the launcher's check warns on
    stderr that plate 2 is not read."""
    from legfoot_ros.cli.live import qtm_plates
    from legfoot_ros.run.runner import source_plates_check
    from legfoot_ros.core.errors import LegfootError
    from legfoot_ros.nodes._watch import GraphWatch

    from legfoot_ros.nodes.qtm_source import QtmSourceNode
    from inprocess import Nodes

    emu = QtmEmulator(trial, rate_scale=RATE_SCALE)
    port = emu.start()
    watch = GraphWatch(dict(os.environ), name="test_watch")
    try:
        inv = qtm_plates("127.0.0.1", port)
        assert (inv.count, inv.loaded) == (len(trial.plates), None) == (2, None)
        assert emu.stats["frames_sent"] == 0 and not emu.running        # asked, nothing streamed
        seen = []
        watch.on_ready.append(seen.append)
        told: list[str] = []
        watch.on_ready.append(source_plates_check(1, 1, "legfoot live", told))
        with Nodes(domain_id=int(os.environ["ROS_DOMAIN_ID"])) as nodes:  # in this process: its ready document names this pid
            nodes.add(QtmSourceNode, qtm_host="127.0.0.1", qtm_port=port, markers=str(MAP), plates=1)
            end = time.monotonic() + 40
            while time.monotonic() < end and not any(d.get("plates_from") == "qtm" for d in seen):
                nodes.spin_for(0.02)
                watch.spin(0.02)
        docs = [d for d in seen if d["role"] == "source" and d["pid"] == os.getpid()]
        # the latched topic keeps the newest document only: the first one (before the source connected)
        # is seen unless the source connects before this node subscribes
        assert docs and all(d["plates"] == 1 for d in docs if d["plates_from"] == "parameter")
        assert docs[-1]["plates"] == 2 and docs[-1]["plates_from"] == "qtm" and docs[-1]["connected"]
        assert told == ["the source publishes 2 force plates (qtm) but the graph reads 1: plate 2 gives no kinetics"]
        assert "legfoot live: warning: the source publishes 2 force plates" in capfd.readouterr().err
    finally:
        watch.close()
        emu.stop()
    with pytest.raises(LegfootError, match="give --plates N"):
        qtm_plates("127.0.0.1", port, timeout_s=0.5)
