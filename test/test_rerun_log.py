"""The recorder's rerun recording sent in columns (``outputs.rerun_log.RerunLog``: rows kept per
message, one ``rr.send_columns`` per entity at each ``send``) holds what an ``rr.log`` per message
and entity wrote before: read back with rerun's own reader (``rerun.chunk.RrdReader``), every
entity has the same components with the same values at the same capture times, in the same
order, and the same static rows.

The reference is the per-message code the recorder used until then (:class:`PerMessageLog`),
kept here as the check of the batched one."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from support import LazyModule, ros_domain

from legfoot_ros.outputs import rerun_log
from legfoot_ros.outputs.rerun_log import AXES_LENGTH_M, GRF_ARROW_M_PER_N, LOG_TIME_TIMELINE, TIMELINE, RerunLog

rr = LazyModule("rerun")  # imported by the worker that runs these tests only

ROW_ID = "rerun.controls.RowId"


class PerMessageLog(RerunLog):
    """The recorder's rerun logging before the columns: one ``rr.log`` per message and entity
    (the same recording set-up: sinks, blueprint, view coordinates)."""

    def _time(self, stamp_ns: int) -> None:
        self._rec.set_time(TIMELINE, timestamp=np.datetime64(int(stamp_ns), "ns"))

    def _log_scalar(self, path: str, name: str, value: float) -> None:
        self._style(path, name)
        self._rec.log(path, rr.Scalars(float(value)))

    def markers(self, stamp_ns: int, labels: Sequence[str], positions_m: np.ndarray) -> None:
        pos = np.asarray(positions_m, dtype=float)
        ok = np.all(np.isfinite(pos), axis=1)
        names = [labels[i] if i < len(labels) else f"p{i}" for i in np.flatnonzero(ok)]
        colors = [rerun_log._RIGHT if n.startswith("right/") else rerun_log._LEFT if n.startswith("left/")
                  else rerun_log._OTHER for n in names]
        self._time(stamp_ns)
        self._rec.log("/lab/markers", rr.Points3D(pos[ok], labels=names, colors=colors, radii=0.007,
                                                  show_labels=False))

    def segments(self, stamp_ns: int, positions_m: np.ndarray, quaternions_xyzw: np.ndarray,
                 names: Sequence[str]) -> None:
        self._time(stamp_ns)
        for name, p, q in zip(names, np.asarray(positions_m, dtype=float), np.asarray(quaternions_xyzw, dtype=float)):
            if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
                continue
            self._rec.log(f"/lab/segments/{name}", rr.Transform3D(translation=p, quaternion=rr.Quaternion(xyzw=q)),
                          rr.TransformAxes3D(AXES_LENGTH_M))

    def plate(self, stamp_ns: int, n: int, force_n: np.ndarray, cop_m: np.ndarray) -> None:
        f = np.asarray(force_n, dtype=float)
        c = np.asarray(cop_m, dtype=float)
        self._time(stamp_ns)
        if np.all(np.isfinite(f)):
            self._log_scalar(f"/plates/fz_n/forceplate{n}", f"plate {n}", f[2])
        path = f"/lab/grf/forceplate{n}"
        if np.all(np.isfinite(c)) and np.all(np.isfinite(f)):
            self._rec.log(path, rr.Arrows3D(origins=[c], vectors=[f * GRF_ARROW_M_PER_N], colors=[rerun_log._ARROW],
                                            labels=[f"{np.linalg.norm(f):.0f} N"], show_labels=False))
            self._loaded[n] = True
        elif self._loaded.get(n, True):
            self._rec.log(path, rr.Clear(recursive=False))
            self._loaded[n] = False

    def joint_state(self, stamp_ns: int, names: Sequence[str], position_rad: np.ndarray,
                    moment_nm: np.ndarray | None) -> None:
        self._time(stamp_ns)
        for name, a in zip(names, np.asarray(position_rad, dtype=float)):
            if np.isfinite(a):
                self._log_scalar(f"/joints/angle_deg/{name}", name, np.degrees(a))
        if moment_nm is not None:
            for name, m in zip(names, np.asarray(moment_nm, dtype=float)):
                if np.isfinite(m):
                    self._log_scalar(f"/joints/moment_nm/{name}", name, m)


def rrd_content(path: Path) -> tuple[dict, dict, dict]:
    """(temporal, static, timelines) of an .rrd read with rerun's reader: per entity and
    component the rows ``(capture ns, value)`` in (capture time, row id) order; per entity the
    static components' values; per entity the timelines of its temporal rows (sets)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    (recording,) = reader.recordings()
    rows: dict[str, dict[str, list]] = {}
    static: dict[str, dict[str, list]] = {}
    timelines: dict[str, set] = {}
    for chunk in reader.stream(store=recording):
        rb = chunk.to_record_batch()
        names = rb.schema.names
        entity = str(chunk.entity_path)
        if chunk.is_static:
            for name in names:
                if name != ROW_ID:
                    static.setdefault(entity, {})[name] = rb.column(name).to_pylist()
            continue
        times = [n for n in names if pa.types.is_timestamp(rb.column(n).type)]
        timelines.setdefault(entity, set()).update(times)
        capture = rb.column(TIMELINE).cast(pa.int64()).to_pylist()
        row_ids = rb.column(ROW_ID).to_pylist()
        for name in names:
            if name == ROW_ID or name in times:
                continue
            values = rb.column(name).to_pylist()
            rows.setdefault(entity, {}).setdefault(name, []).extend(
                (t, rid, v) for t, rid, v in zip(capture, row_ids, values) if v is not None)
    for comps in rows.values():
        for name, items in comps.items():
            items.sort(key=lambda x: (x[0], x[1]))
            comps[name] = [(t, v) for t, _, v in items]
    return rows, static, timelines


def _log_times(path: Path) -> list[int]:
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    (recording,) = reader.recordings()
    out = []
    for chunk in reader.stream(store=recording):
        rb = chunk.to_record_batch()
        if not chunk.is_static and LOG_TIME_TIMELINE in rb.schema.names:
            out += rb.column(LOG_TIME_TIMELINE).cast(pa.int64()).to_pylist()
    return out


LABELS = [f"right/M{i}" for i in range(1, 5)] + [f"left/M{i}" for i in range(1, 4)] + ["other"]
DOFS = ["mtp_flexion", "midtarsal_flexion", "talocrural_flexion"]
BODIES = ["toes", "forefoot", "rearfoot"]
T0 = 1_767_225_600_000_000_000


def feed(log: RerunLog, frames: int = 45, send_every: int = 7) -> None:
    """A short stream at 300 Hz through the per-message methods: markers with occluded points, a
    frame with none visible, a label set that changes (and a cloud wider than its labels);
    segments with a body missing (NaN); two plates, loaded, unloaded (NaN COP) and of unknown
    signal (NaN force); joint states with NaN angles and frames without moments. ``send`` at
    uneven intervals (no-op for the per-message log)."""
    rng = np.random.default_rng(3)
    labels = list(LABELS)
    for k in range(frames):
        t = T0 + k * 3_333_333
        if k == 30:
            labels = list(LABELS[:6])              # fewer labels: the clouds' extra points are p6, p7
        pos = rng.normal(0.0, 0.5, (len(LABELS), 3))
        pos[(k % 5), :] = np.nan
        if k == 12:
            pos[:] = np.nan
        log.markers(t, labels, pos)
        sp, sq = rng.normal(size=(3, 3)), rng.normal(size=(3, 4))
        sq /= np.linalg.norm(sq, axis=1, keepdims=True)
        if k % 4 == 1:
            sp[1, 0] = np.nan
        log.segments(t, sp, sq, BODIES)
        for n in (1, 2):
            force = rng.normal(0.0, 50.0, 3) + [0.0, 0.0, 600.0]
            cop = rng.normal(0.0, 0.1, 3)
            if n == 2 and 10 <= k < 20 or n == 1 and k < 3:
                cop[:] = np.nan                   # unloaded: arrow cleared once per unloaded run
            if n == 1 and k == 25:
                force[:] = np.nan                 # signal unknown this frame
            log.plate(t, n, force, cop)
        angles = rng.normal(0.0, 0.3, len(DOFS))
        if k % 6 == 0:
            angles[1] = np.nan
        moments = None if k % 9 == 4 else rng.normal(0.0, 40.0, len(DOFS))
        log.joint_state(t, DOFS, angles, moments)
        if k % send_every == send_every - 1:
            log.send()


def test_columns_hold_what_one_rr_log_per_message_wrote(tmp_path):
    """The same stream through the per-message reference and through the kept-and-sent rows
    gives two .rrd files with the same entities; per entity the same components, values and
    capture times in the same order; the same static rows (view coordinates, series styles,
    blueprint aside); and every temporal row on the ``capture`` and ``log_time`` timelines, the
    sent rows' log times those of the wall clock while they were kept."""
    before, after = tmp_path / "per_message.rrd", tmp_path / "columns.rrd"
    log = PerMessageLog(before, recording_id="a")
    feed(log)
    log.close()
    start = time.time_ns()
    log = RerunLog(after, recording_id="b")
    feed(log)
    assert log.pending > 0                         # the last rows wait for close()
    log.close()
    end = time.time_ns()
    rows_a, static_a, timelines_a = rrd_content(before)
    rows_b, static_b, timelines_b = rrd_content(after)
    assert set(rows_a) == set(rows_b)
    assert {"/lab/markers", "/lab/segments/forefoot", "/lab/grf/forceplate2", "/plates/fz_n/forceplate1",
            "/joints/angle_deg/mtp_flexion", "/joints/moment_nm/talocrural_flexion"} <= set(rows_a)
    for entity in rows_a:
        assert set(rows_a[entity]) == set(rows_b[entity]), entity
        for component in rows_a[entity]:
            assert rows_a[entity][component] == rows_b[entity][component], (entity, component)
    assert static_a.pop("/__properties").keys() == static_b.pop("/__properties").keys()   # the start times
    assert static_a == static_b
    assert timelines_a == timelines_b == {e: {TIMELINE, LOG_TIME_TIMELINE} for e in rows_a}
    logged = _log_times(after)
    assert logged and start <= min(logged) and max(logged) <= end
    # the stream's own features reached the file: clears of the unloaded runs, a frame without points
    assert [t for t, _ in rows_b["/lab/grf/forceplate2"]["Clear:is_recursive"]] == [T0 + 10 * 3_333_333]
    assert [] in [v for _, v in rows_b["/lab/markers"]["Points3D:positions"]]
    assert "p7" in {x for _, v in rows_b["/lab/markers"]["Points3D:labels"] for x in v}


def test_send_sends_each_row_once_and_close_the_rest(tmp_path):
    """``send`` returns the rows it sent and keeps none; a second ``send`` sends nothing;
    ``close`` sends what is left, so the file has every row once."""
    log = RerunLog(tmp_path / "x.rrd")
    log.markers(T0, LABELS, np.zeros((len(LABELS), 3)))
    log.plate(T0, 1, [0.0, 0.0, 700.0], [0.1, 0.2, 0.0])   # a series row and an arrow row
    assert log.pending == 3
    assert log.send() == 3 and log.pending == 0 and log.send() == 0
    log.joint_state(T0 + 1, DOFS, np.zeros(3), np.ones(3))
    log.close()
    rows, _, _ = rrd_content(tmp_path / "x.rrd")
    assert [t for t, _ in rows["/lab/markers"]["Points3D:positions"]] == [T0]
    assert [v for _, v in rows["/plates/fz_n/forceplate1"]["Scalars:scalars"]] == [[700.0]]
    assert [t for t, _ in rows["/joints/moment_nm/mtp_flexion"]["Scalars:scalars"]] == [T0 + 1]


# ------------------------------------------------------------------ the recorder node, in process

def _recorder(tmp_path: Path, monkeypatch, **params):
    """A RecorderNode in its own rclpy context (never spun: its handlers are called directly)."""

    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from legfoot_ros.nodes.recorder import RecorderNode

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain()))
    context = Context()
    rclpy.init(context=context)
    try:
        node = RecorderNode(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    except BaseException:
        context.try_shutdown()
        raise
    return node, context


@pytest.mark.parametrize("open_late", [False, True], ids=["", "stream_open_late"])
def test_the_recorder_writes_the_plate_cloud_as_received_and_sends_the_per_message_rows(tmp_path, monkeypatch,
                                                                                        open_late):
    """The recorder fed (in process, through its polled subscriptions' handlers, in stamp order)
    the graph's serialized messages of 40 frames at 300 Hz: the marker cloud, the plate cloud of 3
    plates and its filtered copy, plate 1's own wrench and COP too (a source asked for them), the
    joint state and the segment poses. The bag holds every message byte for byte as received
    (both clouds, the per-plate topics); the .rrd, sent in columns every few frames and at the
    close, holds the rows of the per-message log fed the same values: markers (float32 as on the
    wire), every plate's GRF at most once per 5 ms of capture time (plate 1 once, though it came
    twice), unloaded plates cleared, the angles and the moments (-effort). The summary's
    ``rerun_rows`` counts them, also when the rerun stream opens only after the last frame (its
    import and open take 1 s more here: every row is kept and sent at the close; the count said 0
    of 951 rows when that happened on a loaded machine)."""
    from rosbags.rosbag2 import Reader

    if open_late:
        from legfoot_ros.outputs import rerun_log
        opening = rerun_log.RerunLog._open

        def late(self) -> None:
            time.sleep(1.0)
            opening(self)

        monkeypatch.setattr(rerun_log.RerunLog, "_open", late)

    from legfoot_ros import wire
    from legfoot_ros.nodes import messages as mm

    rrd = tmp_path / "view.rrd"
    node, context = _recorder(tmp_path, monkeypatch, out=str(tmp_path / "rec"), rrd=str(rrd), rerun_period_ms=50.0)
    rng = np.random.default_rng(9)
    labels = mm.leg_labels(["right", "left"])
    cloud, plates_cdr, filtered_cdr = mm.SerializedCloud(len(labels)), mm.SerializedPlates(3), mm.SerializedPlates(3)
    wrench, point = mm.SerializedWrench(), mm.SerializedPoint()
    joints, poses = mm.SerializedJointState(list(wire.DOF_NAMES)), mm.SerializedPoses(len(wire.SEGMENT_BODIES))
    frames = []
    for k in range(40):
        t = T0 + k * 3_333_333
        markers = rng.normal(0.0, 0.5, (len(labels), 3))
        markers[k % 7] = np.nan
        plates = rng.normal(0.0, 30.0, (3, 9)) + [0, 0, 600, 0, 0, 0, 0, 0, 0]
        plates[:, 3:6] = rng.normal(0.0, 0.2, (3, 3))
        plates[1, 3:6] = np.nan if k < 20 else plates[1, 3:6]    # plate 2 unloaded, then loaded
        plates[2] = np.nan if k == 9 else plates[2]               # plate 3's signal unknown once
        angles, effort = rng.normal(0.0, 0.3, 7), rng.normal(0.0, 30.0, 7)
        pos, quat = rng.normal(0.0, 0.3, (6, 3)), rng.normal(size=(6, 4))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        frames.append((t, markers, plates, angles, effort, pos, quat, [
            (wire.MARKERS_TOPIC, cloud.encode(markers, t)),
            (wire.FORCEPLATES_TOPIC, plates_cdr.encode(plates, t)),
            (wire.FORCEPLATES_FILTERED_TOPIC, filtered_cdr.encode(plates * 0.9, t)),
            (wire.forceplate_topic(1, "wrench"), wrench.encode(plates[0, 0:3], plates[0, 6:9], t)),
            (wire.forceplate_topic(1, "cop"), point.encode(plates[0, 3:6], t)),
            (wire.JOINT_STATES_TOPIC, joints.encode(angles, np.zeros(7), effort, t)),
            (wire.SEGMENTS_TOPIC, poses.encode(pos, quat, t))]))
    handlers = {topic: (sub, handler) for topic, sub, handler in node._polled}
    sent: dict[str, list[bytes]] = {}
    try:
        node._on_message(wire.MARKER_LABELS_TOPIC, node._handler(wire.MARKER_LABELS_TOPIC, wire.STRING),
                         mm.labels_msg(labels))
        for k, (*_, messages) in enumerate(frames):
            for topic, raw in messages:
                sub, handler = handlers[topic]
                assert sub.raw, topic                              # subscribed serialized: no decoding in rclpy
                node._on_message(topic, handler, raw, send=False)
                sent.setdefault(topic, []).append(raw)
            if k % 15 == 14:                                      # the rerun timer's period (50 ms = 15 frames)
                node._send_rerun()
        assert node.rerun.pending > 0
        summary = node.close()
    finally:
        node.destroy_node()
        context.try_shutdown()
    assert not summary["errors"] and not summary["skipped"]
    got: dict[str, list[bytes]] = {}
    with Reader(tmp_path / "rec" / "recording") as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, _, raw in reader.messages():
            got.setdefault(conn.topic, []).append(bytes(raw))
    assert types[wire.FORCEPLATES_TOPIC] == types[wire.FORCEPLATES_FILTERED_TOPIC] == "sensor_msgs/msg/PointCloud2"
    for topic, raws in sent.items():
        assert got[topic] == raws, topic
    np.testing.assert_array_equal(mm.plates_from_raw(got[wire.FORCEPLATES_TOPIC][3])[1], frames[3][2])

    ref_path = tmp_path / "per_message.rrd"
    ref = PerMessageLog(ref_path)
    last: dict[int, int] = {}
    for t, markers, plates, angles, effort, pos, quat, _ in frames:
        ref.markers(t, labels, markers.astype(np.float32).astype(float))
        for n, row in enumerate(plates, start=1):
            if t - last.get(n, -10**18) >= 5_000_000:
                last[n] = t
                ref.plate(t, n, row[0:3], row[3:6])
        ref.joint_state(t, list(wire.DOF_NAMES), angles, -effort)
        ref.segments(t, pos, quat, list(wire.SEGMENT_BODIES))
    ref.close()
    rows_a, static_a, _ = rrd_content(ref_path)
    rows_b, static_b, _ = rrd_content(rrd)
    per_row = ("Points3D:positions", "Transform3D:translation", "Arrows3D:origins", "Clear:is_recursive",
               "Scalars:scalars")                                   # one of each per row rr.log wrote
    assert summary["rerun_rows"] == sum(len(c.get(k, [])) for c in rows_b.values() for k in per_row)
    assert set(rows_a) == set(rows_b)
    for entity in rows_a:
        assert rows_a[entity] == rows_b[entity], entity
    assert len(rows_b["/lab/grf/forceplate1"]["Arrows3D:origins"]) == 20            # every other frame of 40
    assert [t for t, _ in rows_b["/lab/grf/forceplate2"]["Clear:is_recursive"]] == [T0]
    static_a.pop("/__properties"), static_b.pop("/__properties")
    assert static_a == static_b


def test_the_rerun_period_is_checked_and_0_sends_with_every_message(tmp_path, monkeypatch):
    """``rerun_period_ms`` outside 0 or 1..10000 ms ends the recorder at start-up with the
    reason; 0 sends each message's rows as it is handled (nothing kept, once the stream is open)."""
    from rclpy.exceptions import InvalidParameterValueException

    from legfoot_ros import wire
    from legfoot_ros.nodes import messages as mm

    for bad in (-1.0, 0.5, 20000.0):
        with pytest.raises(InvalidParameterValueException, match=r"rerun_period_ms: expected a period of 1..10000 ms "
                                                                 r"\(or 0: after every message\)"):
            _recorder(tmp_path, monkeypatch, out=str(tmp_path / f"bad{bad}"), rrd=str(tmp_path / "x.rrd"),
                      rerun_period_ms=bad)
    node, context = _recorder(tmp_path, monkeypatch, out=str(tmp_path / "rec"), rrd=str(tmp_path / "y.rrd"),
                              rerun_period_ms=0.0)
    try:
        node.rerun._opening.join(30)  # the stream opens in a thread (rows before it are kept, then sent)
        handlers = {topic: handler for topic, _, handler in node._polled}
        plates = np.tile([0.0, 0.0, 700.0, 0.1, 0.2, 0.0, 0.0, 0.0, 1.0], (2, 1))
        node._on_message(wire.FORCEPLATES_TOPIC, handlers[wire.FORCEPLATES_TOPIC],
                         mm.SerializedPlates(2).encode(plates, T0))
        assert node.rerun.pending == 0 and node.rerun_rows == 4      # per plate its Fz and its arrow
        summary = node.close()
    finally:
        node.destroy_node()
        context.try_shutdown()
    assert summary["rerun_rows"] == 4


def test_the_recorder_writes_reactions_clouds_as_received_even_before_the_labels(tmp_path, monkeypatch):
    """The reactions clouds (the graph's dynamics node's and a leg's of a both-legs graph) are not
    marker clouds waiting for the labels: fed to the recorder (in process, through its polled
    subscriptions' handlers) before and after the labels, every one is in the bag byte for byte as
    received, in order, on a PointCloud2 topic of its own, and nothing is skipped or held."""
    from rosbags.rosbag2 import Reader

    from legfoot_ros import wire
    from legfoot_ros.nodes import messages as mm

    node, context = _recorder(tmp_path, monkeypatch, out=str(tmp_path / "rec"), legs=["left"])
    rng = np.random.default_rng(4)
    reactions = mm.SerializedReactions()
    left = wire.leg_topic(wire.REACTIONS_TOPIC, "left")
    sent: dict[str, list[bytes]] = {}
    handlers = {topic: (sub, handler) for topic, sub, handler in node._polled}
    try:
        for k in range(10):
            if k == 5:
                node._on_message(wire.MARKER_LABELS_TOPIC, node._handler(wire.MARKER_LABELS_TOPIC, wire.STRING),
                                 mm.labels_msg(mm.leg_labels(["right"])))
            for topic in (wire.REACTIONS_TOPIC, left):
                raw = reactions.encode(rng.normal(size=(5, 3)), rng.normal(size=(4, 3)), rng.normal(size=3),
                                       rng.normal(size=3), T0 + k * 10_000_000)
                sub, handler = handlers[topic]
                assert sub.raw, topic
                node._on_message(topic, handler, raw, send=False)
                sent.setdefault(topic, []).append(raw)
        assert not node._held_clouds
        summary = node.close()
    finally:
        node.destroy_node()
        context.try_shutdown()
    assert not summary["errors"] and not summary["skipped"]
    got: dict[str, list[bytes]] = {}
    with Reader(tmp_path / "rec" / "recording") as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, _, raw in reader.messages():
            got.setdefault(conn.topic, []).append(bytes(raw))
    assert types[wire.REACTIONS_TOPIC] == types[left] == wire.POINT_CLOUD2
    assert got[wire.REACTIONS_TOPIC] == sent[wire.REACTIONS_TOPIC] and got[left] == sent[left]


@pytest.fixture
def slow_open(monkeypatch):
    """``RerunLog``'s stream opens only once the returned event is set (the test holds the opening)."""
    import threading

    from legfoot_ros.outputs import rerun_log

    gate = threading.Event()
    real_open = rerun_log.RerunLog._open

    def held_open(self):
        gate.wait(10)
        real_open(self)

    monkeypatch.setattr(rerun_log.RerunLog, "_open", held_open)
    return gate


def test_a_log_opened_in_the_background_keeps_the_rows_until_it_is_open(tmp_path, monkeypatch, slow_open):
    """``open_now=False`` then ``open_in_background`` (the recorder node: up without waiting 0.45 s
    for rerun's import): while the stream opens, ``send`` sends nothing and keeps every row; once
    open it sends them, and ``close`` waits for the opening, so the file has every row once. A
    stream that cannot be opened is an error of ``send`` and of ``close``, naming why."""

    from legfoot_ros.outputs import rerun_log

    gate = slow_open
    log = RerunLog(tmp_path / "x.rrd", open_now=False)
    log.open_in_background()
    log.markers(T0, LABELS, np.zeros((len(LABELS), 3)))
    assert log.send() == 0 and log.pending == 1          # not open yet: kept
    gate.set()
    log._opening.join(10)
    log.plate(T0 + 5, 1, [0.0, 0.0, 700.0], [0.1, 0.2, 0.0])
    assert log.send() == 3 and log.pending == 0
    log.joint_state(T0 + 7, DOFS, np.zeros(3), np.ones(3))
    log.close()
    rows, _, _ = rrd_content(tmp_path / "x.rrd")
    assert [t for t, _ in rows["/lab/markers"]["Points3D:positions"]] == [T0]
    assert [v for _, v in rows["/plates/fz_n/forceplate1"]["Scalars:scalars"]] == [[700.0]]
    assert len(rows["/joints/angle_deg/mtp_flexion"]["Scalars:scalars"]) == 1

    def failing_open(self):
        raise OSError("no space left on device")

    monkeypatch.setattr(rerun_log.RerunLog, "_open", failing_open)
    bad = RerunLog(tmp_path / "y.rrd", open_now=False)
    bad.open_in_background()
    bad.markers(T0, LABELS, np.zeros((len(LABELS), 3)))
    bad._opening.join(10)
    with pytest.raises(rerun_log.RerunLogError, match="could not be opened: OSError: no space left on device"):
        bad.send()
    with pytest.raises(rerun_log.RerunLogError, match="could not be opened"):
        bad.close()


def test_the_recorder_is_ready_once_its_rerun_stream_is_open(tmp_path, monkeypatch, slow_open):
    """The recorder's rerun stream opens in a thread (the node up without rerun's 0.45 s import);
    its ready document waits for it (``RERUN_READY``), so that the import falls before the
    launcher starts the stream (it made a 1x replay's frames 0.3 s late when it fell on them)."""
    import json

    from legfoot_ros.nodes.recorder import RERUN_READY

    gate = slow_open
    node, context = _recorder(tmp_path, monkeypatch, out=str(tmp_path / "rec"), rrd=str(tmp_path / "x.rrd"))
    try:
        doc = json.loads(node.readiness._text)
        assert doc["ready"] is False and doc["waiting_for"] == [RERUN_READY], doc
        gate.set()
        node.rerun._opening.join(30)
        node.readiness.update()
        doc = json.loads(node.readiness._text)
        assert doc["ready"] is True and doc["waiting_for"] == [], doc
        node.close()
    finally:
        node.destroy_node()
        context.try_shutdown()


def test_rerun_is_imported_on_first_use_or_when_asked():
    """``outputs.rerun_log`` imports rerun (0.45 s) on its first use, so that the recorder node is
    up before it; ``import_rerun`` imports it at once (``legfoot process``'s rerun file writer, a
    forked child, does at its start, while the parent processes the trial: without it the import
    fell after the trial, 1.40 s against 0.89 s a process)."""
    import subprocess
    import sys

    code = ("import sys; import legfoot_ros.outputs.rerun_log as r; a = 'rerun' in sys.modules; "
            "r.import_rerun(); print(a, 'rerun' in sys.modules, 'rerun.blueprint' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True).stdout
    assert out.split() == ["False", "True", "True"], out
    source = (Path(__file__).resolve().parents[1] / "legfoot_ros" / "outputs" / "process_rrd_writer.py").read_text()
    assert "rerun_log.import_rerun()" in source.split("def _rrd_child", 1)[1].split("pickle.load", 1)[0]
