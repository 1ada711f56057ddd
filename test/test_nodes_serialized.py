"""The nodes' serialized (CDR) hot paths against rclpy's own serialization (no DDS).

The writers (``messages.Serialized*``) rewrite a template's bytes in place; rclpy's deserializer,
an independent reader of the same bytes, must give the message the plain builders make, for
random values, stamps across the second boundary, NaN and the frame ids the nodes use. The
readers (``messages.*_from_raw``) must read what rclpy's serializer wrote.
"""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from legfoot_ros.core.conventions import DOF_NAMES
from legfoot_ros.nodes import messages as mm

STAMPS = [0, 999_999_999, 1_000_000_000, 1_797_198_645_147_029_045]


@pytest.mark.parametrize("frame_id", ["lab", "", "a_longer_frame_name"])
def test_serialized_writers_decode_to_the_messages_the_builders_make(frame_id):
    rng = np.random.default_rng(7)
    wrench, point = mm.SerializedWrench(frame_id), mm.SerializedPoint(frame_id)
    joints = mm.SerializedJointState(list(DOF_NAMES), frame_id)
    poses, cloud = mm.SerializedPoses(6, frame_id), mm.SerializedCloud(26, frame_id)
    for stamp in STAMPS:  # the same template rewritten frame after frame
        f, t = rng.normal(size=(2, 3)) * 100.0
        assert deserialize_message(wrench.encode(f, t, stamp), mm.WrenchStamped) == mm.wrench_msg(f, t, stamp, frame_id)
        p = rng.normal(size=3)
        assert deserialize_message(point.encode(p, stamp), mm.PointStamped) == mm.point_msg(p, stamp, frame_id)
        pos, vel, eff = rng.normal(size=(3, 7))
        eff[2] = np.nan  # a frame without kinetics has NaN efforts
        got = deserialize_message(joints.encode(pos, vel, eff, stamp), mm.JointState)
        want = mm.joint_state_msg(list(DOF_NAMES), pos, stamp, velocity=vel, effort=eff, frame_id=frame_id)
        assert got.name == want.name and mm.stamp_ns_of(got) == stamp and got.header.frame_id == frame_id
        np.testing.assert_array_equal(np.array([got.position, got.velocity, got.effort]), [pos, vel, eff])
        xyz, quat = rng.normal(size=(6, 3)), rng.normal(size=(6, 4))
        assert deserialize_message(poses.encode(xyz, quat, stamp), mm.PoseArray) == mm.poses_msg(xyz, quat, stamp,
                                                                                                 frame_id)
        markers = rng.normal(size=(26, 3))
        markers[[3, 17]] = np.nan  # occluded markers stay NaN points
        raw = cloud.encode(markers, stamp)
        back = deserialize_message(raw, mm.PointCloud2)
        built = mm.cloud_from_markers(markers, stamp, frame_id)
        assert (back.header, back.width, back.fields, back.point_step) == (built.header, built.width, built.fields,
                                                                         built.point_step)
        assert bytes(back.data) == bytes(built.data)  # float32 x, y, z and the label index, NaN bit patterns too
        assert mm.stamp_ns_of(raw) == stamp


def test_encoded_bytes_are_a_snapshot_not_a_view():
    """A message handed to DDS must not change when the next frame is written."""
    wrench = mm.SerializedWrench()
    first = wrench.encode([1.0, 2.0, 3.0], [0.0, 0.0, 0.5], 10)
    wrench.encode([9.0, 9.0, 9.0], [9.0, 9.0, 9.0], 20)
    force, torque = mm.wrench_from_msg(deserialize_message(first, mm.WrenchStamped))
    assert force.tolist() == [1.0, 2.0, 3.0] and torque.tolist() == [0.0, 0.0, 0.5]


def test_raw_readers_read_what_rclpy_serialized():
    rng = np.random.default_rng(3)
    f, t, p = rng.normal(size=(3, 3))
    stamp = STAMPS[-1]
    s, force, torque = mm.wrench_from_raw(serialize_message(mm.wrench_msg(f, t, stamp)))
    assert s == stamp and force.tolist() == f.tolist() and torque.tolist() == t.tolist()
    s, point = mm.point_from_raw(serialize_message(mm.point_msg(p, stamp, "some_frame")))
    assert s == stamp and point.tolist() == p.tolist()
    markers = rng.normal(size=(13, 3)).astype(np.float32).astype(float)
    markers[5] = np.nan
    s, back = mm.cloud_from_raw(serialize_message(mm.cloud_from_markers(markers, stamp)))
    assert s == stamp
    np.testing.assert_array_equal(back, markers)
    assert mm.header_of_raw(serialize_message(mm.point_msg(p, stamp, "some_frame"))) == (stamp, "some_frame")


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
        clouds.append(mm.SerializedCloud(width, ("lab", "world")[k % 3 == 0]).encode(markers, STAMPS[k % 4] + k))
    sparse = mm.cloud_from_markers(np.zeros((26, 3)), 7)  # same size as a 26-point cloud of ours
    pts = np.zeros(26, dtype=mm.CLOUD_POINT_DTYPE)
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
                mm.cloud_from_raw(raw)
            continue
        got_stamp, got = mm.cloud_from_raw(raw)
        assert got_stamp == stamp
        np.testing.assert_array_equal(got, want)


def test_raw_readers_refuse_bytes_that_are_not_little_endian_cdr():
    with pytest.raises(mm.MessageError, match="WrenchStamped: expected little-endian CDR"):
        mm.wrench_from_raw(b"\x01\x00\x00\x00" + bytes(64))
    with pytest.raises(mm.MessageError, match="PointCloud2"):
        mm.cloud_from_raw(b"\x00\x01")


@pytest.mark.parametrize("n_plates", [1, 4])
def test_plate_cloud_writer_and_reader_against_rclpy_and_a_field_by_field_decode(n_plates):
    """The plate cloud (``wire.PLATE_CLOUD_FIELDS``): what SerializedPlates writes, rclpy's
    deserializer reads as the cloud plates_cloud builds; the raw reader reads it back (first
    through the fields, then through the remembered layout), and a cloud with the fields in
    another order and big endian, decoded by name, gives the same plates."""
    from sensor_msgs.msg import PointCloud2, PointField

    rng = np.random.default_rng(3)
    writer = mm.SerializedPlates(n_plates)
    for stamp in STAMPS:
        plates = rng.normal(size=(n_plates, 9)) * 300.0
        plates[0, 3:6] = np.nan  # an unloaded plate's COP
        raw = writer.encode(plates, stamp)
        msg = deserialize_message(raw, PointCloud2)
        assert msg == mm.plates_cloud(plates, stamp)
        assert [f.name for f in msg.fields] == ["force_x", "force_y", "force_z", "x", "y", "z", "free_moment_x",
                                                "free_moment_y", "free_moment_z", "plate"]
        for _ in range(2):
            got_stamp, got = mm.plates_from_raw(raw)
            assert got_stamp == stamp
            np.testing.assert_array_equal(got, plates)
        np.testing.assert_array_equal(mm.plates_from_raw(raw, n_plates + 2)[1][n_plates:], np.nan)
    # another producer's layout: reversed field order, big endian, float32 forces
    plates = rng.normal(size=(n_plates, 9))
    names = ["force_x", "force_y", "force_z", "x", "y", "z", "free_moment_x", "free_moment_y", "free_moment_z"]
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
    _, got = mm.plates_from_raw(serialize_message(other))
    np.testing.assert_array_equal(got, plates[::-1])


def test_with_stamp_rewrites_only_the_header_stamp():
    msg = mm.wrench_msg(np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0]), 5, "lab")
    out = deserialize_message(mm.with_stamp(serialize_message(msg), STAMPS[-1]), mm.WrenchStamped)
    assert mm.stamp_ns_of(out) == STAMPS[-1] and out.header.frame_id == "lab" and out.wrench == msg.wrench


@pytest.mark.parametrize("kinetics", [True, False])
def test_the_marker_array_written_directly_is_what_rclpy_serializes(kinetics):
    """The viewers' MarkerArray written as CDR bytes (``marker_array_cdr``, what the dynamics node
    publishes) deserializes, with rclpy, to the message rclpy itself serializes of the same
    markers (``marker_array_msg``): a frame with kinetics (spheres without the NaN marker, the
    segment lines, GRF and reaction arrows) and one without (the DELETEs)."""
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
        ours = deserialize_message(mm.marker_array_cdr(specs, stamp), mm.MarkerArray)
        theirs = deserialize_message(serialize_message(mm.marker_array_msg(specs, stamp)), mm.MarkerArray)
        assert ours == theirs and len(ours.markers) == len(specs)


def test_reactions_cloud_writer_and_reader_against_rclpy_and_a_field_by_field_decode():
    """The reactions cloud (``wire.REACTION_CLOUD_FIELDS``): what SerializedReactions writes from
    one frame's joint centres, foot-joint forces, knee force and knee moment, rclpy's deserializer
    reads as the cloud reactions_cloud builds of the rows [centre, force, moment] per joint (the
    foot joints' moment zero); the raw reader reads the rows back (through the fields, then the
    remembered layout), a plate cloud of as many points is not taken for it, and a cloud of
    another producer (fields reversed, big endian, points in reverse joint order) decodes by name
    to the same rows."""
    from sensor_msgs.msg import PointCloud2, PointField

    rng = np.random.default_rng(9)
    writer = mm.SerializedReactions()
    for stamp in STAMPS:
        centres, feet = rng.normal(size=(5, 3)), rng.normal(size=(4, 3)) * 500.0
        knee_f, knee_m = rng.normal(size=3) * 500.0, rng.normal(size=3) * 50.0
        feet[1, 2] = np.nan
        want = np.zeros((5, 9))
        want[:, 0:3], want[:4, 3:6], want[4, 3:6], want[4, 6:9] = centres, feet, knee_f, knee_m
        raw = writer.encode(centres, feet, knee_f, knee_m, stamp)
        msg = deserialize_message(raw, PointCloud2)
        assert msg == mm.reactions_cloud(want, stamp)
        assert [f.name for f in msg.fields] == ["x", "y", "z", "force_x", "force_y", "force_z", "moment_x",
                                                "moment_y", "moment_z", "joint"]
        assert (msg.width, msg.point_step, msg.header.frame_id) == (5, 80, "lab")
        for _ in range(2):
            got_stamp, got = mm.reactions_from_raw(raw)
            assert got_stamp == stamp
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(mm.reactions_from_cloud(msg), want)
        plates = rng.normal(size=(5, 9))  # a plate cloud of 5 plates: the same size, another layout
        np.testing.assert_array_equal(mm.plates_from_raw(mm.SerializedPlates(5).encode(plates, stamp))[1], plates)
        with pytest.raises(mm.MessageError, match="reactions PointCloud2: no field"):
            mm.reactions_from_raw(mm.SerializedPlates(5).encode(plates, stamp))
    names = ["x", "y", "z", "force_x", "force_y", "force_z", "moment_x", "moment_y", "moment_z"]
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
    _, got = mm.reactions_from_raw(serialize_message(other))
    np.testing.assert_array_equal(got, want)
    with pytest.raises(mm.MessageError, match=r"reactions: expected shape \(5, 9\)"):
        mm.reactions_cloud(np.zeros((4, 9)), 0)
