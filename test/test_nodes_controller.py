"""The example orthosis controller: its control law and its node on a real (local) graph."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from legfoot_ros.nodes.orthosis_controller import assist_torque
from support import ros_domain

pytestmark = pytest.mark.graph


def test_control_law_assists_push_off_within_limits():
    """Torque = gain x plantarflexion moment while it is positive, never negative, clipped to
    the limit and rate limited."""
    kw = dict(gain=0.3, max_torque_nm=30.0, max_rate_nm_s=500.0)
    assert assist_torque(100.0, 29.0, 1.0, **kw) == pytest.approx(30.0)     # clipped
    assert assist_torque(50.0, 15.0, 1.0, **kw) == pytest.approx(15.0)      # 0.3 * 50
    assert assist_torque(-40.0, 0.0, 1.0, **kw) == 0.0                      # dorsiflexion moment: none
    assert assist_torque(100.0, 0.0, 0.01, **kw) == pytest.approx(5.0)     # 500 N·m/s * 10 ms
    assert assist_torque(float("nan"), 20.0, 0.01, **kw) == pytest.approx(15.0)  # no kinetics: ramps down


def test_controller_node_commands_from_best_effort_joint_states(monkeypatch, tmp_path):
    """A test publisher sends best-effort joint states with a known plantarflexion moment of 40 N·m,
    which is an effort of -40 N·m (effort in the sense of the dorsiflexion-positive angle, the ROS
    convention); the node (a separate process, localhost discovery) answers with the assisted
    plantarflexion torque 0.5 x 40. A positive effort (a dorsiflexion moment) gets none."""
    import rclpy
    from std_msgs.msg import Float64

    from legfoot_ros import wire
    from legfoot_ros.nodes import _qos
    from legfoot_ros.nodes import messages as mm
    from legfoot_ros.runner import _start

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(ros_domain()))
    for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID"):
        monkeypatch.setenv(k, env[k])
    proc = _start("orthosis_controller", {"gain": 0.5, "max_rate_nm_s": 100000.0}, env, tmp_path / "controller.log")
    rclpy.init()
    try:
        node = rclpy.create_node("controller_test")
        got: list[float] = []
        node.create_subscription(Float64, "/orthosis/ankle_torque_command", lambda m: got.append(m.data), 10)
        pub = node.create_publisher(mm.JointState, wire.JOINT_STATES_BEST_EFFORT_TOPIC, _qos.profile(wire.CONTROL_QOS))
        effort = np.zeros(7)
        effort[wire.REPORTED_JOINTS.index("talocrural_flexion")] = -40.0
        end = time.monotonic() + 20.0
        k = 0
        while time.monotonic() < end and len(got) < 3:
            pub.publish(mm.joint_state_msg(list(wire.REPORTED_JOINTS), np.zeros(7), 10**9 + k * 10**7, effort=effort))
            k += 1
            rclpy.spin_once(node, timeout_sec=0.05)
        assert got and got[-1] == pytest.approx(20.0)
        got.clear()
        effort[wire.REPORTED_JOINTS.index("talocrural_flexion")] = 40.0
        end = time.monotonic() + 20.0
        while time.monotonic() < end and len(got) < 3:
            pub.publish(mm.joint_state_msg(list(wire.REPORTED_JOINTS), np.zeros(7), 10**9 + k * 10**7, effort=effort))
            k += 1
            rclpy.spin_once(node, timeout_sec=0.05)
        assert got and got[-1] == 0.0
    finally:
        rclpy.shutdown()
        os.killpg(proc.pid, 2)
        proc.wait(timeout=20)
