"""ROS 2 nodes of legfoot_ros (rclpy). Thin: they wire topics and parameters to the core and the
adapters, and hold no numerics of their own.

* :mod:`.marker_source` (``legfoot_marker_source``): replays a capture file (.c3d/.tsv/.trc) or a
  rosbag2 recording as marker clouds and force-plate wrenches.
* :mod:`.recorder` (``legfoot_recorder``): records the graph's topics into a rosbag2 MCAP and a
  rerun ``.rrd``.
* :mod:`.messages`: numpy <-> standard message conversions with the layouts of the wire
  contract, ``legfoot_ros.wire`` (topic names, QoS, frame ids, the marker cloud).
* :mod:`.params`: a node's parameters declared from its table (``legfoot_ros.wire.node_params``):
  rclpy descriptors with the ranges, every value checked, constructor keyword arguments.
* :mod:`._qos`: the contract's QoS data as ``rclpy.qos.QoSProfile``; :mod:`._ready`: a node's
  latched ready document; :mod:`._watch`: the launcher's own node that waits for them.

Importing this package does not import rclpy; the modules do.
"""
