"""Replay of recorded session bags onto the ROS graph with their original timing.

:mod:`~hvroc_ros.replay.schedule` holds the pure rules (validation, deadlines, report),
:mod:`~hvroc_ros.replay.source` checks the bag and streams its raw messages (no rclpy), and
:mod:`~hvroc_ros.replay.player` publishes them (rclpy, imported only from there).
"""

from hvroc_ros.replay.schedule import (
    LateStats,
    ReplayError,
    ReplayOptions,
    ReplayReport,
    Schedule,
    relative_deadlines,
    select_topics,
    timeline,
    wait_until,
)
from hvroc_ros.replay.source import BagSource, OpenBag, ReplayTopic

__all__ = [
    'BagSource',
    'LateStats',
    'OpenBag',
    'ReplayError',
    'ReplayOptions',
    'ReplayReport',
    'ReplayTopic',
    'Schedule',
    'relative_deadlines',
    'select_topics',
    'timeline',
    'wait_until',
]
