"""``hvroc identify``: the participant's LQS model from the human-only trials of recorded bags."""

import argparse
from functools import partial
from pathlib import Path

from hvroc_ros.commands._args import existing_file, horizon, transition
from hvroc_ros.workflow import PAPER_TRANSITION, identify_from_bags


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        'identify',
        help='identify the LQS model of a participant from human-only trials',
        description='Bi-level inverse stochastic optimal control: fit Q_N, R and sigma_1..9 to '
        'the mean and variance of p, v, f of the human-only trials, and write a subject file.',
    )
    parser.add_argument('bags', nargs='+', type=Path, metavar='BAG', help='bag directories')
    parser.add_argument('--out', type=Path, required=True, help='subject YAML to write')
    parser.add_argument('--transition', type=transition, default=PAPER_TRANSITION,
                        metavar='START:TARGET', help='the reach to identify (default -0.12:0.12)')
    parser.add_argument('--horizon', type=horizon, default=None,
                        help='samples per trial to fit (default: all the trials have)')
    parser.add_argument('--start', type=existing_file, default=None,
                        help='subject YAML of the initial guess and plant (default: the paper\'s)')
    parser.add_argument('--plot', type=Path, default=None,
                        help='data vs identified model figure (default: OUT with .png)')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code. Nothing is written unless the fit succeeds."""
    identify_from_bags(
        args.bags,
        args.out,
        start_file=args.start,
        transition=args.transition,
        horizon=args.horizon,
        plot=args.plot,
        report=partial(print, flush=True),
    )
    return 0
