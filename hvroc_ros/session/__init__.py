"""The live study session's node-side logic: task schedule, trial clock, guards, each side.

Pure Python on top of :mod:`hvroc_ros.core` (no rclpy, no message types), so the logic of every
node can be tested without a ROS graph; the nodes in :mod:`hvroc_ros.nodes` only translate
messages, and :mod:`hvroc_ros.run` starts them.
"""
