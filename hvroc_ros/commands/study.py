"""``hvroc study``: the whole study procedure of one participant, resumable."""

import argparse
import sys
from functools import partial
from pathlib import Path

from hvroc_ros.commands._args import existing_file, positive_int, seed
from hvroc_ros.session.runner import DISPLAY_MODES
from hvroc_ros.study.procedure import Study, StudySpec


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        'study',
        help='run (or resume) the study procedure of one participant',
        description='Human-only block, identification, synthesis of the high and low gains, two '
        'assisted blocks in the counterbalanced order with questionnaires after each, and the '
        'report. Running the same command again resumes after the last completed step.',
    )
    parser.add_argument('--participant', required=True, metavar='ID',
                        help='pseudonym with a number, e.g. P07 (its parity sets the order)')
    parser.add_argument('--out', type=Path, required=True, metavar='DIR', help='study data root')
    parser.add_argument('--sim-human', action='store_true',
                        help='simulated participant: lockstep blocks, seeded questionnaires')
    parser.add_argument('--trials', type=positive_int, default=None, metavar='N',
                        help='reaches of the human-only block (default: config/session.yaml)')
    parser.add_argument('--assisted-trials', type=positive_int, default=None, metavar='N',
                        help='reaches of each assisted block (default: config/session.yaml)')
    parser.add_argument('--seed', type=seed, default=0, metavar='S')
    parser.add_argument('--subject', type=existing_file, default=None,
                        help='the simulated participant\'s parameters (default: the paper\'s)')
    parser.add_argument('--display', choices=DISPLAY_MODES, default=None,
                        help='start the falling-block display in every block')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    spec = StudySpec(
        participant=args.participant,
        out=args.out,
        sim_human=args.sim_human,
        human_trials=args.trials,
        assisted_trials=args.assisted_trials,
        seed=args.seed,
        subject=args.subject,
        display=args.display,
    )
    study = Study(spec, stdin=sys.stdin, stdout=sys.stdout, report=partial(print, flush=True))
    report = study.run()
    print(f'study of {args.participant} complete: report {report}')
    return 0
