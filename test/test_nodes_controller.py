"""The example orthosis controller: its control law, and its node in this process on DDS."""

from __future__ import annotations

import time

import numpy as np
import pytest

from inprocess import Nodes
from legfoot_ros.nodes.orthosis_controller import assist_torque


def test_control_law_assists_push_off_within_limits():
    """Torque = gain x plantarflexion moment while it is positive, never negative, clipped to
    the limit and rate limited."""
    kw = dict(gain=0.3, max_torque_nm=30.0, max_rate_nm_s=500.0)
    assert assist_torque(100.0, 29.0, 1.0, **kw) == pytest.approx(30.0)     # clipped
    assert assist_torque(50.0, 15.0, 1.0, **kw) == pytest.approx(15.0)      # 0.3 * 50
    assert assist_torque(-40.0, 0.0, 1.0, **kw) == 0.0                      # dorsiflexion moment: none
    assert assist_torque(100.0, 0.0, 0.01, **kw) == pytest.approx(5.0)     # 500 N·m/s * 10 ms
    assert assist_torque(float("nan"), 20.0, 0.01, **kw) == pytest.approx(15.0)  # no kinetics: ramps down


def test_controller_node_commands_from_best_effort_joint_states():
    """A test publisher sends best-effort joint states with a known plantarflexion moment of 40 N·m,
    which is an effort of -40 N·m (effort in the sense of the dorsiflexion-positive angle, the ROS
    convention); the node (in this process, on the test's executor, over DDS on this machine)
    answers with the assisted plantarflexion torque 0.5 x 40. A positive effort (a dorsiflexion
    moment) gets none."""
    from std_msgs.msg import Float64

    from legfoot_ros import wire
    from legfoot_ros.nodes import _qos
    from legfoot_ros.nodes import messages as mm
    from legfoot_ros.nodes.orthosis_controller import OrthosisControllerNode

    with Nodes() as nodes:
        controller = nodes.add(OrthosisControllerNode, gain=0.5, max_rate_nm_s=100000.0)
        assert controller.get_parameter("gain").value == 0.5
        node = nodes.plain("controller_test")
        got: list[float] = []
        node.create_subscription(Float64, "/orthosis/ankle_torque_command", lambda m: got.append(m.data), 10)
        pub = node.create_publisher(mm.JointState, wire.JOINT_STATES_BEST_EFFORT_TOPIC, _qos.profile(wire.CONTROL_QOS))
        effort = np.zeros(7)
        k = 0

        def send(moment_effort: float) -> None:
            nonlocal k
            effort[wire.REPORTED_JOINTS.index("talocrural_flexion")] = moment_effort
            got.clear()
            end = time.monotonic() + 20.0
            while time.monotonic() < end and len(got) < 3:
                pub.publish(mm.joint_state_msg(list(wire.REPORTED_JOINTS), np.zeros(7), 10**9 + k * 10**7,
                                               effort=effort))
                k += 1
                nodes.spin_for(0.05)

        send(-40.0)
        assert got and got[-1] == pytest.approx(20.0)
        send(40.0)
        assert got and got[-1] == 0.0


def test_the_controllers_parameters_are_refused_outside_their_table_ranges():
    """``gain`` outside 0..1 and a torque limit of 0 are refused at start (ParameterError, a
    ValueError: status 2 from ``main``) and when set, with the table's reason; rclpy itself holds
    the ranges (the descriptors' FloatingPointRange)."""
    from rclpy.parameter import Parameter

    from legfoot_ros.nodes.orthosis_controller import OrthosisControllerNode
    from legfoot_ros.nodes.params import ParameterError

    with Nodes() as nodes:
        with pytest.raises(ParameterError, match=r"gain: expected a fraction 0..1, got 1.5"):
            nodes.add(OrthosisControllerNode, gain=1.5)
        node = nodes.add(OrthosisControllerNode)
        r = node.set_parameters([Parameter("max_torque_nm", value=0.0), Parameter("gain", value=0.8)])
        assert not r[0].successful and "max_torque_nm: expected a torque > 0" in r[0].reason
        assert r[1].successful and node.get_parameter("gain").value == 0.8
        rng = node.describe_parameter("gain").floating_point_range[0]
        assert (rng.from_value, rng.to_value) == (0.0, 1.0)
        # rclpy's own check, past the node's: what a caller of the services gets too
        assert not node._apply_descriptor(Parameter("gain", value=1.01), node.describe_parameter("gain"),
                                          False).successful
