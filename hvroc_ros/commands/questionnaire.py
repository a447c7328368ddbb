"""``hvroc questionnaire`` (and ``hvroc_questionnaire``): one condition's questionnaires, one file.

Asks the post-condition questionnaires in the terminal (or draws the simulated participant's
answers) and writes the answers file only once all are complete, so an aborted form stores
nothing. Also a console script of its own, so that a questionnaire station needs no ``hvroc``.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

from hvroc_ros.commands._args import add_subcommand, seed
from hvroc_ros.commands._run import command
from hvroc_ros.study.answers import write_answers
from hvroc_ros.study.forms import administer
from hvroc_ros.study.simulated_answers import simulate_condition


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(
        subparsers,
        run,
        help='give the questionnaires of one condition',
        description='Give the post-condition questionnaires (RTLX, Van der Laan, Jian et al.) '
        'in the terminal and write one answers file.',
    )
    parser.add_argument('--participant', required=True, help='pseudonym, e.g. P07')
    parser.add_argument('--condition', required=True, help='condition label, e.g. high or low')
    parser.add_argument('--session', type=int, default=1, help='session number (default 1)')
    parser.add_argument('--out', required=True, type=Path, help='directory of the answers file')
    parser.add_argument(
        '--sim-human', action='store_true', help='draw seeded answers instead of asking'
    )
    parser.add_argument('--seed', type=seed, default=0, help='seed for --sim-human (default 0)')


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code (2 for an aborted form: nothing is written)."""
    if args.sim_human:
        record = simulate_condition(
            participant=args.participant,
            condition=args.condition,
            session=args.session,
            rng=np.random.default_rng(args.seed),
        )
    else:
        record = administer(
            participant=args.participant,
            condition=args.condition,
            session=args.session,
            stdin=sys.stdin,
            stdout=sys.stdout,
        )
    path = write_answers(args.out, record)
    scores = ', '.join(f'{name} {value:.2f}' for name, value in record.scores.items())
    print(f'\nwrote {path}\nscores: {scores}')
    return 0

