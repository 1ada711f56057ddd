<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>legfoot_ros</name>
  <version>0.1.0</version>
  <description>
    Streaming 13-DOF leg-and-foot inverse dynamics (natural coordinates, Lagrange
    multipliers) for gait analysis, with a ROS 2 Jazzy node graph.
  </description>
  <maintainer email="dev@legfoot-ros.invalid">legfoot_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- rosbags, mcap, zstandard, rerun-sdk, qtm-rt and ezc3d have no rosdep keys: install them with
       `pip install -r requirements.txt` (pinned versions, see docs/install.md). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
