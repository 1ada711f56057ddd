"""Readiness on ROS (``nodes._ready``), in this process on one executor: a stage's ready document
says ready once the inputs it needs are matched (the dynamics node's filtered inputs to the
filter node's publishers, the recorder's recorded outputs), and a source started by a launcher
holds its stream until the launcher's watch listens to its ready topic
(``Readiness.await_listener``): Fast DDS opens a participant's shared-memory port on the first
message to it, and the port's health check can hold every publisher of the sending process for
0.33-0.67 s (measured: one demo in eight played 23 frames late when the watch was matched
mid-stream). The watch is a participant of its own."""

from __future__ import annotations

import json
import os
import time

import numpy as np
from sensor_msgs.msg import PointCloud2

from inprocess import Nodes
from legfoot_ros.nodes import _qos
from legfoot_ros.nodes._parent import LAUNCHER_WATCH_ENV
from legfoot_ros import wire
from legfoot_ros.recordings.recording import RecordingWriter
from legfoot_ros.wire import MARKERS_TOPIC
from support import ros_domain


def _bag(path):
    with RecordingWriter(path) as w:
        w.write_marker_labels(["M1"], stamp_ns=0)
        for k in range(10):
            w.write_markers([[k, 0.0, 0.0]], stamp_ns=k * 10_000_000)
    return path


def _listener(nodes: Nodes, got: list) -> None:
    nodes.plain("listener").create_subscription(PointCloud2, MARKERS_TOPIC, got.append, _qos.stream())


def test_a_stage_is_ready_once_its_inputs_are_matched(tmp_path, synthetic_subject):
    """The dynamics node on the filter's outputs (``filtered``, mode prefiltered) says it waits for
    both filtered topics until a filter node publishes them, then ready with each matched; the
    recorder says ready once every output it records has a publisher (the dynamics node's)."""
    from legfoot_ros.nodes.dynamics import DynamicsNode
    from legfoot_ros.nodes.filter import FilterNode
    from legfoot_ros.nodes.recorder import RecorderNode
    from legfoot_ros.run.graph import recorded_outputs

    filtered = {wire.MARKERS_FILTERED_TOPIC, wire.FORCEPLATES_FILTERED_TOPIC}
    with Nodes() as nodes:
        dyn = nodes.add(DynamicsNode, subject=synthetic_subject, plates=2, filtered=True, mode="prefiltered")
        nodes.spin_for(1.0)
        doc = json.loads(dyn.readiness._text)
        assert not doc["ready"] and set(doc["waiting_for"]) == filtered, doc
        nodes.add(FilterNode, plates=2)
        recorder = nodes.add(RecorderNode, out=tmp_path / "rec", ready_when_matched=recorded_outputs(True))
        nodes.spin_until(lambda: dyn.readiness.ready and recorder.readiness.ready, 30, "both ready")
        doc = json.loads(dyn.readiness._text)
        assert doc["ready"] and not doc["waiting_for"] and set(doc["inputs"]) == filtered, doc
        assert all(n >= 1 for n in doc["inputs"].values()) and doc["plates"] == 2
        doc = json.loads(recorder.readiness._text)
        assert doc["ready"] and set(doc["inputs"]) == set(wire.RECORDED_OUTPUTS), doc
        assert all(n >= 1 for n in doc["inputs"].values())
        nodes.stop_recorder(recorder)


def test_the_stream_starts_once_the_launchers_watch_listens(tmp_path, monkeypatch):
    """No frame goes out while the watch named in the environment is absent (1.5 s, with its
    marker subscriber matched); once the watch joins, the source plays, and by its first frame the
    watch is matched on the ready topic; the summary says how long the stream waited."""
    from legfoot_ros.nodes._watch import GraphWatch
    from legfoot_ros.nodes.marker_source import MarkerSourceNode

    monkeypatch.setenv(LAUNCHER_WATCH_ENV, f"test_watch_{os.getpid()}")
    domain = ros_domain()
    got: list = []
    with Nodes(domain_id=domain) as nodes:
        _listener(nodes, got)
        source = nodes.add(MarkerSourceNode, input=_bag(tmp_path / "bag"), rate=1.0, wait_for_subscribers=1,
                           exit_when_done=True)
        nodes.spin_until(lambda: source._pubs[MARKERS_TOPIC].get_subscription_count() == 1, 30,
                         "the marker subscriber")
        nodes.spin_for(1.5)
        assert source.state != "playing" and source.frames_published == 0 and not got
        t_watch = time.monotonic()
        watch = GraphWatch({"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
                           name="test_watch")
        try:
            matched_at_first_frame: list[list[str]] = []

            def first_frame() -> bool:
                if source.frames_published and not matched_at_first_frame:
                    pub = source.readiness._pub
                    names = [i.node_name for i in source.get_subscriptions_info_by_topic(pub.topic_name)]
                    matched_at_first_frame.append(names if pub.get_subscription_count() >= len(names) else [])
                return source.finished

            end = time.monotonic() + 30
            while not first_frame() and time.monotonic() < end:
                nodes.executor.spin_once(timeout_sec=0.01)
                watch.spin(0.005)
            assert source.finished, "the source did not play within 30 s of the watch joining"
        finally:
            watch.close()
        assert f"test_watch_{os.getpid()}" in matched_at_first_frame[0]
        summary = source._summary()
        nodes.finish(source)
    assert summary["marker_frames"] == 10 and len(got) == 10
    assert 1.4 <= summary["launcher_wait_s"] <= time.monotonic() - t_watch + 1.6  # it waited through the 1.5 s


def test_without_the_watch_the_stream_starts_after_the_bound_and_without_a_launcher_at_once(tmp_path, monkeypatch):
    """A watch that never comes holds the stream ``LAUNCHER_WAIT_S`` (here 0.5 s), then the source
    plays anyway (summary: no wait measured); with no launcher in the environment it does not wait."""
    from legfoot_ros.nodes import marker_source
    from legfoot_ros.nodes.marker_source import MarkerSourceNode

    monkeypatch.setattr(marker_source, "LAUNCHER_WAIT_S", 0.5)
    for watch_name, least_s in (("no_such_watch", 0.5), (None, 0.0)):
        if watch_name is None:
            monkeypatch.delenv(LAUNCHER_WATCH_ENV, raising=False)
        else:
            monkeypatch.setenv(LAUNCHER_WATCH_ENV, watch_name)
        got: list = []
        with Nodes() as nodes:
            _listener(nodes, got)
            source = nodes.add(MarkerSourceNode, input=_bag(tmp_path / f"bag_{least_s}"), rate=1.0,
                               wait_for_subscribers=1, exit_when_done=True)
            t0 = time.monotonic()
            nodes.spin_until(lambda: source.frames_published > 0, 30, "the first frame")
            waited = time.monotonic() - t0
            nodes.spin_until(lambda: source.finished, 30, "the source's end")
            summary = source._summary()
            nodes.finish(source)
        assert summary["launcher_wait_s"] is None and summary["marker_frames"] == 10
        # the wait begins in the source's own thread, started in its constructor, before t0
        assert waited >= 0.8 * least_s and np.isfinite(waited)
