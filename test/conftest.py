"""Test-session isolation: every run gets its own DDS domain, localhost-only discovery."""

import os
import random

# Set before rclpy is imported anywhere, so that child processes inherit them too.
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
# rclpy otherwise serialises an int assigned to a float64 field as garbage, without an error.
os.environ.setdefault('ROS_PYTHON_CHECK_FIELDS', '1')

from test.shared_study import finished_study  # noqa: F401 (a fixture for every module)
