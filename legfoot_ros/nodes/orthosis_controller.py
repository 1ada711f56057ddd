"""``legfoot_orthosis_controller``: an example ankle-orthosis controller on the joint states.

Subscribes ``/legfoot/joint_states/best_effort`` (best effort, keep last 1: always the newest
frame, never a queue of stale ones) and publishes on ``/orthosis/ankle_torque_command``
(``std_msgs/Float64``, N·m, plantarflexion +) an assistive torque: a fraction ``gain`` of the
measured talocrural plantarflexion moment, only while it is positive (push-off assistance),
limited to ``max_torque_nm`` and rate-limited by ``max_rate_nm_s``. It also publishes the command
as a ``geometry_msgs/WrenchStamped`` (torque about the joint's local y, stamped with the frame's
capture time) on ``/orthosis/ankle_torque_command/stamped``, so that a recording can relate each
command to its frame. The joint state's ``effort`` is in the sense of its ``position`` (the ROS
convention; dorsiflexion + for ``talocrural_flexion``), so the plantarflexion moment is
``-effort`` (``conventions.moment_from_joint_effort``). An example only: not a medical device.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from rclpy.node import Node
from std_msgs.msg import Float64

from legfoot_ros import wire
from legfoot_ros.core.conventions import moment_from_joint_effort
from legfoot_ros.wire.node_params import CONTROLLER
from legfoot_ros.nodes import _qos
from legfoot_ros.nodes import messages as mm
from legfoot_ros.nodes._run import TimersEndFirst, run_node
from legfoot_ros.nodes.params import TableParameters, node_kwargs


def assist_torque(moment_nm: float, previous_nm: float, dt_s: float, *, gain: float, max_torque_nm: float,
                  max_rate_nm_s: float) -> float:
    """The control law: gain * max(moment, 0), clipped to [0, max_torque] and rate limited. An
    unknown moment (NaN: the frame had no kinetics) asks for no assistance, so the command ramps
    down at the rate limit."""
    known = moment_nm if np.isfinite(moment_nm) else 0.0
    target = float(np.clip(gain * max(known, 0.0), 0.0, max_torque_nm))
    step = max_rate_nm_s * max(dt_s, 0.0)
    return float(np.clip(target, previous_nm - step, previous_nm + step))


_JOINT = "talocrural_flexion"
MOMENT_BOUND_NM = 1000.0
"""A talocrural moment beyond ±1 kN·m is no measurement (walking peaks near 1.5 N·m/kg): such a
frame asks for no assistance, as a frame without kinetics does."""


class OrthosisControllerNode(TimersEndFirst, TableParameters, Node):
    """Example controller (see the module docstring). Keyword arguments: the parameters of
    ``node_params.CONTROLLER`` (``gain=0.5``) and those of ``rclpy.node.Node`` (``context``, ...)."""

    PARAMS = CONTROLLER

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("legfoot_orthosis_controller", **node_kwargs(CONTROLLER, kwargs))
        self.declare_table()
        self._last = 0.0
        self._last_t: float | None = None
        self.commands = 0
        self.ignored: dict[str, int] = {}
        """Joint states not used, by why (malformed, no ankle effort, stamp not advancing, beyond bound)."""
        self.pub_diag = self.create_publisher(mm.DiagnosticArray, wire.DIAGNOSTICS_TOPIC, 10)
        self.create_timer(1.0, self._diagnostics)
        self.create_subscription(mm.JointState, _qos.wire_name(self, wire.JOINT_STATES_BEST_EFFORT_TOPIC), self._on_state,
                                 _qos.control())
        self.pub = self.create_publisher(Float64, "/orthosis/ankle_torque_command", 10)
        self.pub_stamped = self.create_publisher(mm.WrenchStamped, "/orthosis/ankle_torque_command/stamped", 10)
        self.get_logger().info("ready: assisting push-off on /orthosis/ankle_torque_command")

    def _ignore(self, kind: str) -> None:
        self.ignored[kind] = self.ignored.get(kind, 0) + 1
        if sum(self.ignored.values()) <= 10:
            self.get_logger().warning(f"joint state ignored: {kind}")

    def _on_state(self, msg) -> None:
        try:
            names, _, _, effort = mm.joint_state_from_msg(msg)
        except (mm.MessageError, ValueError, TypeError):
            self._ignore("malformed")
            return
        k = names.index(_JOINT) if _JOINT in names else -1
        if effort is None or not 0 <= k < len(effort):
            self._ignore("no talocrural_flexion effort")
            return
        stamp = mm.stamp_ns_of(msg.header)
        t = stamp * 1e-9
        if self._last_t is not None and t <= self._last_t:
            self._ignore("stamp not after the previous")  # a stale or repeated frame must not widen the rate limit
            return
        dt = 0.0 if self._last_t is None else t - self._last_t
        g = lambda n: float(self.get_parameter(n).value)  # noqa: E731
        moment = moment_from_joint_effort(float(effort[k]))  # plantarflexion +
        if not np.isnan(moment) and not abs(moment) <= MOMENT_BOUND_NM:
            self._ignore("moment beyond bound")
            moment = float("nan")  # taken as unknown: no assistance
        self._last = assist_torque(moment, self._last, dt, gain=g("gain"),
                                   max_torque_nm=g("max_torque_nm"), max_rate_nm_s=g("max_rate_nm_s"))
        self._last_t = t
        self.pub.publish(Float64(data=self._last))
        self.pub_stamped.publish(mm.wrench_msg(np.zeros(3), np.array([0.0, self._last, 0.0]), stamp))
        self.commands += 1


    def _diagnostics(self) -> None:
        self.pub_diag.publish(mm.diagnostics_msg([{
            "name": "legfoot_orthosis_controller", "level": 1 if self.ignored else 0,
            "message": ", ".join(f"{k} {v}" for k, v in self.ignored.items()) or "ok",
            "hardware_id": "legfoot_orthosis_controller",
            "values": {"commands": str(self.commands), **{k: str(v) for k, v in self.ignored.items()}}}],
            self.get_clock().now().nanoseconds))


def main(args: list[str] | None = None) -> None:
    run_node(OrthosisControllerNode, "legfoot_orthosis_controller", args)


if __name__ == "__main__":
    main()
