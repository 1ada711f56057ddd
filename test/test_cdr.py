"""The one CDR codec (``legfoot_ros.wire.cdr``) against two independent references: rosbags'
serializer (``typestore.serialize_cdr``, which zeroes padding: the bytes must be equal) and
rclpy's (``rclpy.serialization``, which leaves padding bytes unset: its deserializer must read
our bytes as the message the rclpy builders of ``nodes.messages`` make of the same values, and
our decoders must read its bytes). Each type is encoded three ways from one layout: in place
(the hot publishers' ``Serialized*``), in batches (the recordings) and, for the strings of
varying length, by ``CdrWriter``; the decoders (the hot subscribers' ``*_from_raw``) read them
back. Values cover NaN and -0.0 bit for bit, empty and odd-length frame ids (which move the
padding), empty sequences and stamps across the second boundary up to 2**31 s. No DDS.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore

from legfoot_ros.wire import cdr
from legfoot_ros import wire
from legfoot_ros.core.conventions import DOF_NAMES
from legfoot_ros.nodes import messages as mm

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
STAMPS = [0, 999_999_999, 1_000_000_000, 2**31 * 10**9 - 1, 1_797_198_645_147_029_045]
FRAME_IDS = ["", "a", "ab", "abc", "lab", "lab_frame", "é"]     # empty, odd and even lengths, UTF-8
DOF = list(DOF_NAMES)


# ------------------------------------------------------------------------------------ references

def _rosbags(msg: object, msgtype: str) -> bytes:
    return STORE.serialize_cdr(msg, msgtype).tobytes()


def _header(stamp: int, frame_id: str):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9),
                                    frame_id=frame_id)


def _v3(name: str, x) -> object:
    return T[name](x=float(x[0]), y=float(x[1]), z=float(x[2]))


def rb_wrench(stamp, frame_id, f, t) -> bytes:
    return _rosbags(T[wire.WRENCH_STAMPED](header=_header(stamp, frame_id), wrench=T["geometry_msgs/msg/Wrench"](
        force=_v3("geometry_msgs/msg/Vector3", f), torque=_v3("geometry_msgs/msg/Vector3", t))), wire.WRENCH_STAMPED)


def rb_point(stamp, frame_id, p) -> bytes:
    return _rosbags(T[wire.POINT_STAMPED](header=_header(stamp, frame_id), point=_v3("geometry_msgs/msg/Point", p)),
                    wire.POINT_STAMPED)


def rb_joint_state(stamp, frame_id, names, pos, vel, eff) -> bytes:
    return _rosbags(T[wire.JOINT_STATE](header=_header(stamp, frame_id), name=list(names), position=np.asarray(pos, float),
                                        velocity=np.zeros(0) if vel is None else np.asarray(vel, float),
                                        effort=np.zeros(0) if eff is None else np.asarray(eff, float)),
                    wire.JOINT_STATE)


def rb_cloud(stamp, frame_id, fields, points: np.ndarray) -> bytes:
    """A height-1 little-endian cloud of the structured ``points`` (one per point)."""
    step, m = points.dtype.itemsize, len(points)
    return _rosbags(T[wire.POINT_CLOUD2](
        header=_header(stamp, frame_id), height=1, width=m,
        fields=[T["sensor_msgs/msg/PointField"](name=a, offset=b, datatype=c, count=d) for a, b, c, d in fields],
        is_bigendian=False, point_step=step, row_step=step * m, data=np.frombuffer(points.tobytes(), dtype=np.uint8),
        is_dense=False), wire.POINT_CLOUD2)


def marker_points(xyz: np.ndarray) -> np.ndarray:
    pts = np.zeros(len(xyz), dtype=wire.CLOUD_POINT_DTYPE)
    pts["x"], pts["y"], pts["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    pts["label_index"] = np.arange(len(xyz))
    return pts


def row_points(layout: wire.RowCloud, rows: np.ndarray) -> np.ndarray:
    pts = np.zeros(len(rows), dtype=layout.dtype)
    for c, name in enumerate(layout.values):
        pts[name] = rows[:, c]
    pts[layout.index] = np.arange(layout.first_index, layout.first_index + len(rows))
    return pts


def rb_poses(stamp, frame_id, pos, quat) -> bytes:
    q = T["geometry_msgs/msg/Quaternion"]
    return _rosbags(T[wire.POSE_ARRAY](header=_header(stamp, frame_id), poses=[
        T["geometry_msgs/msg/Pose"](position=_v3("geometry_msgs/msg/Point", p),
                                    orientation=q(x=r[0], y=r[1], z=r[2], w=r[3]))
        for p, r in zip(np.asarray(pos).tolist(), np.asarray(quat).tolist())]), wire.POSE_ARRAY)


def same(a: object, b: object) -> bool:
    """Two rclpy messages field by field, NaN equal to NaN (message ``==`` is False for NaN)."""
    if hasattr(a, "get_fields_and_field_types"):
        return type(a) is type(b) and all(same(getattr(a, f), getattr(b, f)) for f in a.get_fields_and_field_types())
    if isinstance(a, (str, bytes, bool, int)):
        return a == b
    if isinstance(a, (list, tuple)) and a and isinstance(a[0], str):
        return list(a) == list(b)
    if isinstance(a, (list, tuple)) and a and hasattr(a[0], "get_fields_and_field_types"):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    x, y = np.asarray(a), np.asarray(b)
    return x.shape == y.shape and (x.size == 0 or np.array_equal(x.astype(float), y.astype(float), equal_nan=True))


def rclpy_reads(raw: bytes, want: object) -> None:
    """rclpy's deserializer reads ``raw`` as ``want`` (an rclpy message). (rclpy's own bytes may
    carry unset padding and trailing bytes, so they are not compared.)"""
    assert same(deserialize_message(raw, type(want)), want), type(want).__name__


def _values(rng, shape, scale=100.0):
    v = rng.normal(0.0, scale, shape)
    flat = v.reshape(-1)
    if flat.size >= 3:
        flat[1], flat[-1] = np.nan, -0.0
    return v


# ------------------------------------------------------------------------------------- encoding

@pytest.mark.parametrize("frame_id", FRAME_IDS)
def test_every_type_encodes_in_place_and_in_batches_to_rosbags_bytes_and_what_rclpy_reads(frame_id):
    """For each wire type, the batch rows and the in-place encoder (rewritten frame after frame)
    give exactly rosbags' bytes of the same message, and rclpy reads them as the message its
    builders make."""
    rng = np.random.default_rng(len(frame_id))
    n = len(STAMPS)
    stamps = np.array(STAMPS, dtype=np.int64)

    vec = _values(rng, (n, 2, 3))
    rows = cdr.wrench_stamped(stamps, frame_id, vec[:, 0], vec[:, 1])
    enc = cdr.SerializedWrench(frame_id)
    for i, s in enumerate(STAMPS):
        want = rb_wrench(s, frame_id, vec[i, 0], vec[i, 1])
        assert rows[i].tobytes() == want == enc.encode(vec[i, 0], vec[i, 1], s)
        rclpy_reads(want, mm.wrench_msg(vec[i, 0], vec[i, 1], s, frame_id))

    rows = cdr.point_stamped(stamps, frame_id, vec[:, 0])
    enc_p = cdr.SerializedPoint(frame_id)
    for i, s in enumerate(STAMPS):
        want = rb_point(s, frame_id, vec[i, 0])
        assert rows[i].tobytes() == want == enc_p.encode(vec[i, 0], s)
        rclpy_reads(want, mm.point_msg(vec[i, 0], s, frame_id))

    for names in ([], ["q"], DOF, ["ab", "cde"]):
        j = len(names)
        pos, vel, eff = _values(rng, (3, n, j), 1.0)
        for v, f in ((vel, eff), (None, None), (vel, None), (None, eff)):
            rows = cdr.joint_state(stamps, frame_id, names, pos, v, f)
            for i, s in enumerate(STAMPS):
                vi, fi = (None if v is None else v[i]), (None if f is None else f[i])
                want = rb_joint_state(s, frame_id, names, pos[i], vi, fi)
                assert rows[i].tobytes() == want, (names, v is None, f is None)
                rclpy_reads(want, mm.joint_state_msg(names, pos[i], s, velocity=vi, effort=fi, frame_id=frame_id))
        if j:
            enc_j = cdr.SerializedJointState(names, frame_id)
            for i, s in enumerate(STAMPS):
                assert enc_j.encode(pos[i], vel[i], eff[i], s) == rb_joint_state(s, frame_id, names, pos[i], vel[i], eff[i])

    for m in (0, 1, 13, 26):
        xyz = _values(rng, (n, m, 3), 1.0)
        rows = cdr.point_cloud(stamps, frame_id, xyz)
        enc_c = cdr.SerializedCloud(m, frame_id) if m else None
        for i, s in enumerate(STAMPS):
            want = rb_cloud(s, frame_id, wire.CLOUD_FIELDS, marker_points(xyz[i]))
            assert rows[i].tobytes() == want
            if enc_c is not None:
                assert enc_c.encode(xyz[i], s) == want
                rclpy_reads(want, mm.cloud_from_markers(xyz[i], s, frame_id))

    for layout, widths in ((wire.PLATE_CLOUD, (1, 2, 4)), (wire.REACTIONS_CLOUD, (5,))):
        for w in widths:
            vals = _values(rng, (n, w, 9))
            rows = cdr.row_cloud(layout, stamps, frame_id, vals)
            assert np.array_equal(rows, (cdr.plate_cloud if layout is wire.PLATE_CLOUD else cdr.reaction_cloud)(
                stamps, frame_id, vals))
            enc_r = (cdr.SerializedPlates(w, frame_id) if layout is wire.PLATE_CLOUD else
                     cdr.SerializedReactions(frame_id))
            for i, s in enumerate(STAMPS):
                want = rb_cloud(s, frame_id, layout.fields, row_points(layout, vals[i]))
                assert rows[i].tobytes() == want == enc_r.encode_rows(vals[i], s)
                rclpy_reads(want, mm.row_cloud(layout, vals[i], s, frame_id))

    for b in (0, 1, 6):
        pos, quat = _values(rng, (n, b, 3)), _values(rng, (n, b, 4), 1.0)
        rows = cdr.pose_array(stamps, frame_id, pos, quat)
        enc_q = cdr.SerializedPoses(b, frame_id) if b else None
        for i, s in enumerate(STAMPS):
            want = rb_poses(s, frame_id, pos[i], quat[i])
            assert rows[i].tobytes() == want
            if enc_q is not None:
                assert enc_q.encode(pos[i], quat[i], s) == want
            rclpy_reads(want, mm.poses_msg(pos[i].reshape(-1, 3), quat[i].reshape(-1, 4), s, frame_id))


@pytest.mark.parametrize("frame_id", FRAME_IDS)
def test_the_messages_of_varying_strings_are_rosbags_bytes_and_what_rclpy_reads(frame_id):
    """DiagnosticArray and String (``CdrWriter``): rosbags' bytes; rclpy reads the diagnostics
    as ``diagnostics_msg`` of the same status dicts and the string as ``string_msg``."""
    status_t, kv = T["diagnostic_msgs/msg/DiagnosticStatus"], T["diagnostic_msgs/msg/KeyValue"]
    for statuses in ([], [(0, "", "", "", [])], [(3, frame_id, "ab" + frame_id, "x", [("k", frame_id), ("", "vé")])],
                     [(1, "a", "bc", "def", []), (2, "legfoot: solver", "frame 1", "", [("residual", "1.000e-09")])]):
        for s in STAMPS:
            msg = T[wire.DIAGNOSTIC_ARRAY](header=_header(s, frame_id), status=[
                status_t(level=lv, name=nm, message=ms, hardware_id=hw, values=[kv(key=k, value=v) for k, v in vals])
                for lv, nm, ms, hw, vals in statuses])
            ours = cdr.diagnostic_array(s, frame_id, statuses)
            assert ours == _rosbags(msg, wire.DIAGNOSTIC_ARRAY)
            if frame_id == "":  # the rclpy builder writes the diagnostics' empty frame id
                rclpy_reads(ours, mm.diagnostics_msg([{"level": lv, "name": nm, "message": ms, "hardware_id": hw,
                                                       "values": dict(vals)} for lv, nm, ms, hw, vals in statuses], s))
    for text in ("", frame_id, "x" * 5, json.dumps({"labels": ["M1", "M2"], "é": 1})):
        ours = cdr.string_message(text)
        assert ours == _rosbags(T[wire.STRING](data=text), wire.STRING)
        rclpy_reads(ours, mm.string_msg(text))


@pytest.mark.parametrize("kinetics", [True, False])
def test_the_marker_array_written_directly_is_rosbags_bytes_and_what_rclpy_serializes(kinetics):
    """The viewers' MarkerArray (``cdr.marker_array``, what the dynamics node publishes): rclpy
    reads it as the message rclpy itself serializes of the same markers (``marker_array_msg``):
    a frame with kinetics (spheres without the NaN marker, the segment lines, GRF and reaction
    arrows) and one without (the DELETEs); rosbags reads it and writes back the same bytes; its
    stamp is read back from the raw bytes."""
    from legfoot_ros.core import LegFootModel, scale_subject
    from legfoot_ros.nodes import visualization as viz

    rng = np.random.default_rng(4)
    markers = rng.normal(size=(13, 3))
    markers[3] = np.nan
    q = LegFootModel(scale_subject(70.0, 1.7, 0.25, "right")).q_reference if kinetics else None
    specs = viz.frame_markers(markers, q=q, cop_m=np.zeros(3) if kinetics else None,
                              grf_n=np.array([5.0, -3.0, 700.0]) if kinetics else None,
                              reaction_forces_n=rng.normal(size=(5, 3)) if kinetics else None, lifetime=0.1)
    for stamp in STAMPS:
        raw = cdr.marker_array(specs, stamp)
        assert raw == mm.marker_array_cdr(specs, stamp)
        theirs = deserialize_message(serialize_message(mm.marker_array_msg(specs, stamp)), mm.MarkerArray)
        ours = deserialize_message(raw, mm.MarkerArray)
        assert same(ours, theirs) and len(ours.markers) == len(specs)
        assert _rosbags(STORE.deserialize_cdr(raw, wire.MARKER_ARRAY), wire.MARKER_ARRAY) == raw
        assert cdr.marker_array_stamp_from_raw(raw) == (stamp if specs else None)
    assert cdr.marker_array_stamp_from_raw(cdr.marker_array([], 5)) is None


def test_encoded_bytes_are_a_snapshot_not_a_view():
    """A message handed to DDS must not change when the next frame is written."""
    wrench = cdr.SerializedWrench()
    first = wrench.encode([1.0, 2.0, 3.0], [0.0, 0.0, 0.5], 10)
    wrench.encode([9.0, 9.0, 9.0], [9.0, 9.0, 9.0], 20)
    assert cdr.wrench_from_raw(first)[1:] and cdr.wrench_from_raw(first)[1].tolist() == [1.0, 2.0, 3.0]
    assert cdr.wrench_from_raw(first)[2].tolist() == [0.0, 0.0, 0.5] and cdr.header_of_raw(first)[0] == 10


def test_in_place_encoders_refuse_empty_layouts():
    for make in (lambda: cdr.SerializedJointState([]), lambda: cdr.SerializedPoses(0), lambda: cdr.SerializedCloud(0),
                 lambda: cdr.SerializedPlates(0), lambda: cdr.SerializedRows(wire.REACTIONS_CLOUD, 0)):
        with pytest.raises(cdr.MessageError, match="expected >= 1"):
            make()


# ------------------------------------------------------------------------------------- decoding

def test_raw_readers_read_what_rclpy_and_rosbags_serialized():
    rng = np.random.default_rng(3)
    f, t, p = rng.normal(size=(3, 3))
    for stamp in STAMPS:
        for raw in (serialize_message(mm.wrench_msg(f, t, stamp, "some_frame")), rb_wrench(stamp, "some_frame", f, t)):
            s, force, torque = cdr.wrench_from_raw(raw)
            assert s == stamp and force.tolist() == f.tolist() and torque.tolist() == t.tolist()
            assert cdr.header_of_raw(raw) == (stamp, "some_frame")
        for raw in (serialize_message(mm.point_msg(p, stamp, "ab")), rb_point(stamp, "ab", p)):
            assert cdr.point_from_raw(raw)[0] == stamp and cdr.point_from_raw(raw)[1].tolist() == p.tolist()
        markers = rng.normal(size=(13, 3)).astype(np.float32).astype(float)
        markers[5] = np.nan
        for raw in (serialize_message(mm.cloud_from_markers(markers, stamp)),
                    rb_cloud(stamp, "lab", wire.CLOUD_FIELDS, marker_points(markers))):
            for _ in range(2):  # through the fields, then through the remembered layout
                s, back = cdr.cloud_from_raw(raw)
                assert s == stamp
                np.testing.assert_array_equal(back, markers)
        plates = _values(rng, (3, 9))
        for raw in (serialize_message(mm.plates_cloud(plates, stamp)),
                    rb_cloud(stamp, "lab", wire.PLATE_CLOUD.fields, row_points(wire.PLATE_CLOUD, plates))):
            for _ in range(2):
                s, back = cdr.plates_from_raw(raw)
                assert s == stamp
                np.testing.assert_array_equal(back, plates)
        for names in (["q"], DOF, ["ab", "cde"]):
            pos, vel, eff = _values(rng, (3, len(names)), 1.0)
            for v, e in ((vel, eff), (None, None), (vel, None), (None, eff)):
                for raw in (serialize_message(mm.joint_state_msg(names, pos, stamp, velocity=v, effort=e, frame_id="ab")),
                            rb_joint_state(stamp, "ab", names, pos, v, e)):
                    s, got_names, got_pos, got_vel, got_eff = cdr.joint_state_from_raw(raw)
                    assert s == stamp and got_names == names
                    np.testing.assert_array_equal(got_pos, pos)
                    for got, want in ((got_vel, v), (got_eff, e)):
                        assert (got is None) == (want is None)
                        if want is not None:
                            np.testing.assert_array_equal(got, want)
        for b in (0, 1, 6):
            pos, quat = _values(rng, (b, 3)), _values(rng, (b, 4), 1.0)
            for raw in (serialize_message(mm.poses_msg(pos, quat, stamp, "a")), rb_poses(stamp, "a", pos, quat)):
                s, got_pos, got_quat = cdr.poses_from_raw(raw)
                assert s == stamp
                np.testing.assert_array_equal(got_pos, pos.reshape(-1, 3))
                np.testing.assert_array_equal(got_quat, quat.reshape(-1, 4))
        reactions = _values(rng, (5, 9))
        for raw in (serialize_message(mm.reactions_cloud(reactions, stamp)),
                    rb_cloud(stamp, "lab", wire.REACTIONS_CLOUD.fields, row_points(wire.REACTIONS_CLOUD, reactions))):
            for _ in range(2):
                s, back = cdr.reactions_from_raw(raw)
                assert s == stamp
                np.testing.assert_array_equal(back, reactions)


def test_cloud_reader_remembers_our_layout_and_still_reads_every_cloud_by_its_fields():
    """``cloud_from_raw`` skips parsing the fields of a cloud whose layout bytes it has seen
    (a stream's every cloud after the first); each cloud of a stream that mixes widths, stamps,
    frame ids, a cloud whose NaN points were dropped and a foreign layout of the same size still
    decodes as rclpy's deserializer + the generic ``markers_from_cloud`` read it."""
    from sensor_msgs.msg import PointField

    rng = np.random.default_rng(5)
    clouds = []
    for k in range(12):
        width = (26, 13)[k % 2]
        markers = rng.normal(size=(width, 3)).astype(np.float32).astype(float)
        markers[rng.integers(0, width)] = np.nan
        clouds.append(cdr.SerializedCloud(width, ("lab", "world")[k % 3 == 0]).encode(markers, STAMPS[k % 3] + k))
    sparse = mm.cloud_from_markers(np.zeros((26, 3)), 7)  # same size as a 26-point cloud of ours
    pts = np.zeros(26, dtype=wire.CLOUD_POINT_DTYPE)
    pts["x"], pts["label_index"] = np.arange(26.0), np.arange(26)[::-1]
    sparse.data = pts.tobytes()
    clouds.append(serialize_message(sparse))
    foreign = mm.cloud_from_markers(rng.normal(size=(26, 3)), 8)  # our size and names, x and y swapped
    foreign.fields = [PointField(name=n, offset=o, datatype=d, count=1) for n, o, d in
                      (("x", 4, PointField.FLOAT32), ("y", 0, PointField.FLOAT32), ("z", 8, PointField.FLOAT32),
                       ("label_index", 12, PointField.UINT32))]
    clouds.append(serialize_message(foreign))
    unnamed = mm.cloud_from_markers(np.zeros((26, 3)), 9)  # no x, y, z: refused by both readers
    unnamed.fields = [PointField(name=n, offset=o, datatype=PointField.FLOAT32, count=1)
                      for n, o in (("a", 0), ("b", 4), ("c", 8), ("d", 12))]
    clouds.append(serialize_message(unnamed))
    for raw in clouds + clouds[:3]:
        msg = deserialize_message(raw, mm.PointCloud2)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        try:
            want = mm.markers_from_cloud(msg)
        except (mm.MessageError, ValueError) as exc:  # a layout the generic reader refuses
            with pytest.raises(type(exc)):
                cdr.cloud_from_raw(raw)
            continue
        got_stamp, got = cdr.cloud_from_raw(raw)
        assert got_stamp == stamp
        np.testing.assert_array_equal(got, want)


def test_raw_readers_refuse_bytes_that_are_not_little_endian_cdr():
    with pytest.raises(cdr.MessageError, match="WrenchStamped: expected little-endian CDR"):
        cdr.wrench_from_raw(b"\x01\x00\x00\x00" + bytes(64))
    with pytest.raises(cdr.MessageError, match="PointCloud2"):
        cdr.cloud_from_raw(b"\x00\x01")
    with pytest.raises(cdr.MessageError, match="MarkerArray: expected little-endian CDR"):
        cdr.marker_array_stamp_from_raw(b"\x00\x00\x00\x00\x01\x00\x00\x00")
    assert mm.MessageError is cdr.MessageError


@pytest.mark.parametrize("n_plates", [1, 4])
def test_plate_cloud_reader_reads_our_clouds_and_another_producers_by_name(n_plates):
    """What SerializedPlates writes, the raw reader reads back (first through the fields, then
    through the remembered layout, rows beyond the plates NaN); a cloud with the fields in
    another order and big endian, decoded by name, gives the same plates."""
    from sensor_msgs.msg import PointCloud2, PointField

    rng = np.random.default_rng(3)
    writer = cdr.SerializedPlates(n_plates)
    for stamp in STAMPS:
        plates = rng.normal(size=(n_plates, 9)) * 300.0
        plates[0, 3:6] = np.nan  # an unloaded plate's COP
        raw = writer.encode(plates, stamp)
        assert [f.name for f in deserialize_message(raw, PointCloud2).fields] == [
            "force_x", "force_y", "force_z", "x", "y", "z", "free_moment_x", "free_moment_y", "free_moment_z", "plate"]
        for _ in range(2):
            got_stamp, got = cdr.plates_from_raw(raw)
            assert got_stamp == stamp
            np.testing.assert_array_equal(got, plates)
        np.testing.assert_array_equal(cdr.plates_from_raw(raw, n_plates + 2)[1][n_plates:], np.nan)
    plates = rng.normal(size=(n_plates, 9))
    names = list(wire.PLATE_CLOUD.values)
    dtype = np.dtype({"names": ["plate", *names[::-1]], "formats": [">u4"] + [">f8"] * 9,
                      "offsets": [0] + [4 + 8 * i for i in range(9)], "itemsize": 76})
    pts = np.zeros(n_plates, dtype=dtype)
    for c, name in enumerate(names):
        pts[name] = plates[:, c]
    pts["plate"] = np.arange(n_plates, 0, -1)  # points in reverse plate order
    other = PointCloud2(height=1, width=n_plates, is_bigendian=True, point_step=76, row_step=76 * n_plates,
                        data=pts.tobytes(), is_dense=False,
                        fields=[PointField(name="plate", offset=0, datatype=PointField.UINT32, count=1)]
                        + [PointField(name=n, offset=4 + 8 * i, datatype=PointField.FLOAT64, count=1)
                           for i, n in enumerate(names[::-1])])
    _, got = cdr.plates_from_raw(serialize_message(other))
    np.testing.assert_array_equal(got, plates[::-1])


def test_reactions_cloud_writer_puts_the_frame_in_rows_and_the_reader_tells_it_from_plates():
    """SerializedReactions writes one frame's joint centres, foot-joint forces, knee force and
    knee moment as the rows [centre, force, moment] per joint (the foot joints' moment zero); the
    raw reader reads them back (through the fields, then the remembered layout), a plate cloud of
    as many points is not taken for it, and a cloud of another producer (fields reversed, big
    endian, points in reverse joint order) decodes by name to the same rows."""
    from sensor_msgs.msg import PointCloud2, PointField

    rng = np.random.default_rng(9)
    writer = cdr.SerializedReactions()
    for stamp in STAMPS:
        centres, feet = rng.normal(size=(5, 3)), rng.normal(size=(4, 3)) * 500.0
        knee_f, knee_m = rng.normal(size=3) * 500.0, rng.normal(size=3) * 50.0
        feet[1, 2] = np.nan
        want = np.zeros((5, 9))
        want[:, 0:3], want[:4, 3:6], want[4, 3:6], want[4, 6:9] = centres, feet, knee_f, knee_m
        raw = writer.encode(centres, feet, knee_f, knee_m, stamp)
        assert raw == rb_cloud(stamp, "lab", wire.REACTIONS_CLOUD.fields, row_points(wire.REACTIONS_CLOUD, want))
        msg = deserialize_message(raw, PointCloud2)
        assert (msg.width, msg.point_step, msg.header.frame_id) == (5, 80, "lab")
        for _ in range(2):
            got_stamp, got = cdr.reactions_from_raw(raw)
            assert got_stamp == stamp
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(mm.reactions_from_cloud(msg), want)
        plates = rng.normal(size=(5, 9))  # a plate cloud of 5 plates: the same size, another layout
        np.testing.assert_array_equal(cdr.plates_from_raw(cdr.SerializedPlates(5).encode(plates, stamp))[1], plates)
        with pytest.raises(cdr.MessageError, match="reactions PointCloud2: no field"):
            cdr.reactions_from_raw(cdr.SerializedPlates(5).encode(plates, stamp))
    names = list(wire.REACTIONS_CLOUD.values)
    dtype = np.dtype({"names": ["joint", *names[::-1]], "formats": [">u4"] + [">f8"] * 9,
                      "offsets": [0] + [4 + 8 * i for i in range(9)], "itemsize": 76})
    pts = np.zeros(5, dtype=dtype)
    for c, name in enumerate(names):
        pts[name] = want[::-1, c]
    pts["joint"] = np.arange(4, -1, -1)
    other = PointCloud2(height=1, width=5, is_bigendian=True, point_step=76, row_step=380, data=pts.tobytes(),
                        is_dense=False,
                        fields=[PointField(name="joint", offset=0, datatype=PointField.UINT32, count=1)]
                        + [PointField(name=n, offset=4 + 8 * i, datatype=PointField.FLOAT64, count=1)
                           for i, n in enumerate(names[::-1])])
    _, got = cdr.reactions_from_raw(serialize_message(other))
    np.testing.assert_array_equal(got, want)
    with pytest.raises(mm.MessageError, match=r"reactions: expected shape \(5, 9\)"):
        mm.reactions_cloud(np.zeros((4, 9)), 0)


def test_with_stamp_rewrites_only_the_header_stamp():
    raw = rb_wrench(5, "lab", [1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    out = cdr.with_stamp(raw, STAMPS[-1])
    assert out[:4] + out[12:] == raw[:4] + raw[12:] and cdr.header_of_raw(out) == (STAMPS[-1], "lab")
    assert out == rb_wrench(STAMPS[-1], "lab", [1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    assert cdr.HEADER_FIRST_TYPES == {wire.POINT_CLOUD2, wire.WRENCH_STAMPED, wire.POINT_STAMPED, wire.JOINT_STATE,
                                      wire.POSE_ARRAY, wire.DIAGNOSTIC_ARRAY}


def test_the_codec_imports_without_ros():
    """The codec is ROS-free (numpy and struct): a fresh interpreter imports it without rclpy,
    rosbags or the message packages."""
    import subprocess
    import sys
    code = ("import sys; import legfoot_ros.wire.cdr; bad = [m for m in ('rclpy', 'rosbags', 'sensor_msgs', 'std_msgs') "
            "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0
