"""``hvroc identify``: identify the LQS model of a participant from human-only trials.

Bi-level inverse stochastic optimal control: fit Q_N, R and sigma_1..9 to the mean and variance of
p, v, f of the human-only trials, and write a subject file.
"""

import argparse
from functools import partial

from hvroc_ros.commands._args import add_option, add_subcommand, existing_file, output_file
from hvroc_ros.commands._run import command
from hvroc_ros.offline import PAPER_TRANSITION, identify_from_bags


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    add_option(parser, 'bags')
    add_option(parser, 'out_file', metavar='SUBJECT.yaml', help='subject YAML to write')
    add_option(parser, 'transition', default=PAPER_TRANSITION,
               help='the reach to identify (default -0.12:0.12)')
    add_option(parser, 'horizon', help='samples per trial to fit (default: all the trials have)')
    parser.add_argument('--start', type=existing_file, default=None, metavar='FILE',
                        help='subject YAML of the initial guess and plant (default: the paper\'s)')
    add_option(parser, 'plot', help='data vs identified model figure (default: OUT with .png)')


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code. Nothing is written unless the fit succeeds."""
    identify_from_bags(
        args.bags,
        args.out,
        start_file=args.start,
        transition=args.transition,
        horizon=args.horizon,
        plot=args.plot or output_file(args.out.with_suffix('.png')),
        report=partial(print, flush=True),
    )
    return 0
