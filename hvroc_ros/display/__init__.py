"""Participant display: falling-block scene model (pure), pygame-ce renderer and its ROS node."""
