"""Test-session isolation: every run gets its own DDS domain, localhost-only discovery."""

import os
import random

# Set before rclpy is imported anywhere, so that child processes inherit them too.
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
