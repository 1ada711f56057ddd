"""ROS 2 nodes of legfoot_ros (rclpy). Thin: they wire topics and parameters to the core and the
adapters, and hold no numerics of their own.

* :mod:`.marker_source` (``legfoot_marker_source``): replays a capture file (.c3d/.tsv/.trc) or a
  rosbag2 recording as marker clouds and force-plate wrenches.
* :mod:`.recorder` (``legfoot_recorder``): records the graph's topics into a rosbag2 MCAP and a
  rerun ``.rrd``.
* :mod:`.messages`: numpy <-> standard message conversions with the layouts of
  ``legfoot_ros.adapters.recording``.

Importing this package does not import rclpy; the modules do.
"""
