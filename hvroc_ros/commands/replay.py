"""``hvroc replay``: republish a recorded bag with its original timing.

Publish the raw messages of a rosbag2 bag (MCAP) on their recorded topics with the QoS ros2 bag
play would use, at their recorded log times scaled by --rate, so that any ROS tool or node consumes
them as if live. For human topics only (to drive a running automation node, which publishes
/hvroc/automation/wrench itself), select the state and task topics: --topics /hvroc/state
/hvroc/task/events (add /hvroc/task/target for a display).
"""

import argparse

from hvroc_ros.commands._args import add_subcommand, from_args
from hvroc_ros.commands._run import command
from hvroc_ros.replay.schedule import (
    DEFAULT_CLOCK_HZ,
    MAX_CLOCK_HZ,
    MAX_DELAY_S,
    MAX_OFFSET_S,
    RATE_RANGE,
    ReplayOptions,
    check_start_offset,
)
from hvroc_ros.replay.source import BagSource


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    parser.add_argument('bag', help='bag directory (metadata.yaml and the .mcap file)')
    parser.add_argument('--rate', '-r', type=float, default=1.0,
                        help=f'speed factor in {RATE_RANGE[0]:g} .. {RATE_RANGE[1]:g}: 2 plays '
                        'twice as fast (default 1)')
    parser.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                        help='replay only these topics (default: every topic whose message type '
                        'is importable); give BAG first, the list takes every word after it')
    parser.add_argument('--loop', '-l', action='store_true',
                        help='start again after the last message, until Ctrl-C')
    parser.add_argument('--start-offset', dest='start_offset_s', type=float, default=0.0,
                        metavar='S', help=f'skip the first S seconds of bag time, 0 .. '
                        f'{MAX_OFFSET_S:g} and within the bag (default 0)')
    parser.add_argument('--delay', '-d', dest='delay_s', type=float, default=0.0, metavar='D',
                        help=f'wait up to D seconds (0 .. {MAX_DELAY_S:g}) before the first '
                        'message until every replayed topic has a subscriber, then 1 s for the '
                        'subscribers to match back (default 0: start at once)')
    parser.add_argument('--clock', dest='clock_hz', type=float, nargs='?',
                        const=DEFAULT_CLOCK_HZ, default=0.0, metavar='HZ',
                        help='publish the bag time on /clock HZ times a second of wall time, '
                        f'HZ in (0, {MAX_CLOCK_HZ:g}] (default without HZ: '
                        f'{DEFAULT_CLOCK_HZ:g}), for nodes with use_sim_time; give BAG before it')


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    options = from_args(ReplayOptions, args)
    source = BagSource(args.bag, topics=args.topics)
    check_start_offset(options.start_offset_s, source.duration_ns)

    from hvroc_ros.replay.player import replay_bag  # rclpy only once the request is valid

    report = replay_bag(source, options)
    print(report.summary(), flush=True)
    return 0

