"""A listener for the multi-host test and benchmark: counts the joint states it receives (reliable,
as the recorder) and the example controller's stamped commands, with the receipt time of each
(``CLOCK_MONOTONIC``, shared by every namespace of one machine, so it joins the source's timing
marks), until the dynamics node says done (latched) or SIGINT/``timeout_s``; then writes
``out`` (.npz: ``joint_states`` and ``commands``, rows of stamp_ns, received monotonic_ns).

``python -m legfoot_ros.nodes._probe OUT [TIMEOUT_S]``; prints ``ready`` once subscribed.
"""

from __future__ import annotations

import sys
import time

import numpy as np


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out, timeout_s = argv[0], float(argv[1]) if len(argv) > 1 else 120.0
    import rclpy
    from std_msgs.msg import String

    from legfoot_ros import wire
    from legfoot_ros.nodes import _qos
    from legfoot_ros.nodes import messages as mm

    rclpy.init()
    node = rclpy.create_node("legfoot_probe")
    states: list[tuple[int, int]] = []
    commands: list[tuple[int, int]] = []
    done: list[str] = []

    def stamp(msg) -> int:
        return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec

    node.create_subscription(mm.JointState, wire.JOINT_STATES_TOPIC,
                             lambda m: states.append((stamp(m), time.monotonic_ns())),
                             _qos.profile(wire.topic_qos(wire.JOINT_STATES_TOPIC)))
    node.create_subscription(mm.WrenchStamped, "/orthosis/ankle_torque_command/stamped",
                             lambda m: commands.append((stamp(m), time.monotonic_ns())), 10)
    node.create_subscription(String, wire.DYNAMICS_DONE_TOPIC, lambda m: done.append(m.data), _qos.latched())
    print("ready", flush=True)
    end = time.monotonic() + timeout_s
    try:
        while not done and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        tail = time.monotonic() + 1.0  # the controller's last commands
        while time.monotonic() < tail:
            rclpy.spin_once(node, timeout_sec=0.05)
    except KeyboardInterrupt:
        pass
    np.savez(out, joint_states=np.array(states, dtype=np.int64).reshape(-1, 2),
             commands=np.array(commands, dtype=np.int64).reshape(-1, 2), done=np.array([bool(done)]))
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
