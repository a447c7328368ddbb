"""``hvroc replay``: republish a recorded session bag with its original timing, scaled.

Human topics only, e.g. to drive a running automation node with a recorded session::

    hvroc replay BAG --topics /hvroc/state /hvroc/task/events --delay 5

replays the state and the task topics and not ``/hvroc/automation/wrench``, which the live
automation node publishes itself (add ``/hvroc/task/target`` for a display).
"""

import argparse
import sys
from collections.abc import Sequence

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.replay.schedule import DEFAULT_CLOCK_HZ, ReplayOptions, check_start_offset
from hvroc_ros.replay.source import BagSource


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        'replay',
        help='republish a recorded bag with its original timing',
        description='Publish the raw messages of a rosbag2 bag (MCAP) on their recorded topics '
        'with the QoS ros2 bag play would use, at their recorded log times scaled by --rate, so '
        'that any ROS tool or node consumes them as if live. For human topics only (to drive a '
        'running automation node), select the state and task topics, not '
        '/hvroc/automation/wrench: --topics /hvroc/state /hvroc/task/events.',
    )
    parser.add_argument('bag', help='bag directory (metadata.yaml and the .mcap file)')
    parser.add_argument('--rate', '-r', type=float, default=1.0,
                        help='speed factor, > 0: 2 plays twice as fast (default 1)')
    parser.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                        help='replay only these topics (default: every topic whose message type '
                        'is importable); give BAG first, the list takes every word after it')
    parser.add_argument('--loop', '-l', action='store_true',
                        help='start again after the last message, until Ctrl-C')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of bag time (default 0)')
    parser.add_argument('--delay', '-d', type=float, default=0.0, metavar='D',
                        help='wait up to D seconds before the first message until every '
                        'replayed topic has a subscriber (default 0: start at once)')
    parser.add_argument('--clock', type=float, nargs='?', const=DEFAULT_CLOCK_HZ, default=0.0,
                        metavar='HZ',
                        help='publish the bag time on /clock HZ times a second of wall time '
                        f'(default without HZ: {DEFAULT_CLOCK_HZ:g}), for nodes with '
                        'use_sim_time; give BAG before it')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    options = ReplayOptions(
        rate=args.rate,
        start_offset_s=args.start_offset,
        loop=args.loop,
        delay_s=args.delay,
        clock_hz=args.clock,
    )
    source = BagSource(args.bag, topics=args.topics)
    check_start_offset(options.start_offset_s, source.duration_ns)

    from hvroc_ros.replay.player import replay_bag  # rclpy only once the request is valid

    report = replay_bag(source, options)
    print(report.summary(), flush=True)
    return 0


def main(args: Sequence[str] | None = None) -> int:
    """Run ``hvroc replay`` on its own (``python -m hvroc_ros.commands.replay BAG ...``)."""
    parser = argparse.ArgumentParser(prog='hvroc')
    add_parser(parser.add_subparsers(dest='command', required=True))
    parsed = parser.parse_args(['replay', *(sys.argv[1:] if args is None else args)])
    try:
        return parsed.run(parsed)
    except HvrocError as error:
        print(f'hvroc: error: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
