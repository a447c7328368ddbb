"""``hvroc bag``: look after a session's bags (``hvroc bag repair BAG``).

``repair`` makes a bag whose recorder was killed readable again: every complete chunk is
recovered into a new MCAP with summary and index, the original is kept as ``*.mcap.orig`` and
``metadata.yaml`` is regenerated. A bag that was closed is left alone, and one without a single
complete message is refused and left untouched (there is nothing to recover).
"""

import argparse
from pathlib import Path

from hvroc_ros.commands._args import add_subcommand
from hvroc_ros.commands._run import command
from hvroc_ros.io.bag import describe_repair, repair_bag


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand and its actions."""
    parser = add_subcommand(subparsers, run)
    actions = parser.add_subparsers(dest='action', required=True, metavar='ACTION')
    repair = actions.add_parser(
        'repair', help='recover a killed recording (keeps the original as *.mcap.orig)',
        description='Recover every complete chunk of a bag whose recorder was killed, keep the '
        'original bytes, and regenerate metadata.yaml; a closed bag is left alone, one without a '
        'complete message is refused and left untouched.',
    )
    repair.add_argument('bag', type=Path, metavar='BAG', help='bag directory (run-NN)')


@command
def run(args: argparse.Namespace) -> int:
    """Run the action; returns the exit code (2 with one line: not a bag, nothing to recover)."""
    print(describe_repair(repair_bag(args.bag)))
    return 0
