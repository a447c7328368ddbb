"""The live study session: task schedule, trial clock, node-side logic and the session runner.

Everything here except :mod:`hvroc_ros.session.runner` is pure Python on top of
:mod:`hvroc_ros.core` (no rclpy, no message types), so the logic of every node can be tested
without a ROS graph; the nodes in :mod:`hvroc_ros.nodes` only translate messages.
"""
