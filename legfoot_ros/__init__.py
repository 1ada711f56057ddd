"""legfoot_ros: streaming 13-DOF leg-and-foot inverse dynamics for ROS 2 Jazzy."""

__version__ = "0.1.0"
