"""hvroc_ros: HVROC haptic study on ROS 2 Jazzy."""

__version__ = '0.2.0'
