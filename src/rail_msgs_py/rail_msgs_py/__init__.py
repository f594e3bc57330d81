"""numpy helpers for rail_msgs: codecs, topic names, QoS profiles, bag types, diagnostics.

The sensor_msgs / sensor_msgs_py pattern: ``rail_msgs`` holds the interface definitions,
this package the Python helpers around them. Modules:

- :mod:`rail_msgs_py.topics`: the graph's topic names and their message types.
- :mod:`rail_msgs_py.channels`: the channel names of AxleBoxAcceleration records.
- :mod:`rail_msgs_py.qos`: QoS profiles per topic (rclpy objects and rosbags/metadata form).
- :mod:`rail_msgs_py.typestore`: a rosbags typestore with rail_msgs registered from its .msg files.
- :mod:`rail_msgs_py.codecs`: numpy <-> message conversion for rclpy and rosbags messages.
- :mod:`rail_msgs_py.diagnostics`: a small REP-107 diagnostic updater for rclpy nodes.

Only :mod:`codecs` (rclpy part), :mod:`qos` (rclpy part) and :mod:`diagnostics` import rclpy, and
only when used, so bag tools work without a ROS installation.
"""
