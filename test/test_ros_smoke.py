"""Smoke test of the PyPI ROS 2 stack: rclpy + Fast DDS + sensor_msgs work in .venv."""
import os
import subprocess
import sys
import uuid
from support import ros_domain

PROBE = r'''
import sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

topic = sys.argv[1]
rclpy.init()
try:
    pub_node = rclpy.create_node('legfoot_smoke_pub')
    sub_node = rclpy.create_node('legfoot_smoke_sub')
    received = []
    sub_node.create_subscription(JointState, topic, received.append, 10)
    pub = pub_node.create_publisher(JointState, topic, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(pub_node)
    executor.add_node(sub_node)
    msg = JointState()
    msg.name = ['ankle', 'knee']
    msg.position = [0.25, -0.5]
    deadline = time.monotonic() + 10.0
    while not received and time.monotonic() < deadline:
        msg.header.stamp = pub_node.get_clock().now().to_msg()
        pub.publish(msg)
        executor.spin_once(timeout_sec=0.1)
    if not received:
        sys.exit('no JointState received within 10 s')
    got = received[0]
    assert list(got.name) == ['ankle', 'knee'], got
    assert list(got.position) == [0.25, -0.5], got
    print('OK', topic)
finally:
    rclpy.shutdown()
'''


def test_rclpy_publisher_subscriber_exchange_jointstate():
    """In a subprocess with LOCALHOST discovery (and a ROS_DOMAIN_ID from this pid),
    rclpy creates nodes, publishes sensor_msgs/JointState on a unique topic, and a
    subscriber in the same process receives it, intact, within 10 s."""
    topic = f'/legfoot_smoke_{os.getpid()}_{uuid.uuid4().hex[:8]}'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(ros_domain()))
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; would conflict with the range
    proc = subprocess.run([sys.executable, '-c', PROBE, topic], env=env,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, f'stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}'
    assert f'OK {topic}' in proc.stdout


def test_optional_stack_imports():
    """pinocchio (test cross-check), rosbags, mcap, rerun, scipy, numpy and ezc3d all
    import in .venv (they are pinned in requirements*.txt)."""
    code = ('import pinocchio, rosbags, mcap, rerun, scipy, numpy, ezc3d; '
            'print(pinocchio.__version__)')
    proc = subprocess.run([sys.executable, '-c', code], stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
