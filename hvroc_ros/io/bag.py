"""Session recording as rosbag2 bags (Jazzy, MCAP): one import point for writer, reader, repair.

See :mod:`hvroc_ros.io.bag_writer`, :mod:`hvroc_ros.io.bag_reader` and
:mod:`hvroc_ros.io.bag_repair`; QoS conversion lives in :mod:`hvroc_ros.io.qos`.
"""

from hvroc_ros.io.bag_reader import BagInfo, bag_info, load_metadata, read_messages
from hvroc_ros.io.bag_repair import (
    RepairSummary,
    UnclosedBagError,
    describe_repair,
    needs_repair,
    repair_bag,
    repair_if_needed,
    require_closed,
)
from hvroc_ros.io.bag_writer import BagError, BagTopic, BagWriter

__all__ = [
    'BagError',
    'BagInfo',
    'BagTopic',
    'BagWriter',
    'RepairSummary',
    'UnclosedBagError',
    'bag_info',
    'describe_repair',
    'load_metadata',
    'needs_repair',
    'read_messages',
    'repair_bag',
    'repair_if_needed',
    'require_closed',
]
