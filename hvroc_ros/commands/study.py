"""``hvroc study``: run (or resume) the study procedure of one participant.

Human-only block, identification, synthesis of the high and low gains, two assisted blocks in the
counterbalanced order with questionnaires after each, and the report. Running the same command
again resumes after the last completed step.
"""

import argparse
import sys
from functools import partial

from hvroc_ros.commands._args import (
    NEW_FOLDERS,
    SEED_RANGE,
    TRIALS_RANGE,
    add_driver_options,
    add_option,
    add_subcommand,
    from_args,
)
from hvroc_ros.commands._run import command, output_root
from hvroc_ros.graph import DISPLAY_MODES
from hvroc_ros.run.console import OperatorConsole, output_mode
from hvroc_ros.study.group import refresh_dataset_files
from hvroc_ros.study.procedure import Study, StudySpec, StudyStoppedError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    add_option(parser, 'participant',
               help='pseudonym with a number, e.g. P07 (its parity sets the order)')
    add_option(parser, 'out_dir', help=f'study data root, {NEW_FOLDERS}')
    parser.add_argument('--sim-human', action='store_true',
                        help='simulated participant: lockstep blocks, seeded questionnaires')
    add_option(parser, 'trials', dest='human_trials',
               help=f'reaches of the human-only block, {TRIALS_RANGE}, enough for the '
               'identification\'s analysed reaches (default: config/session.yaml)')
    add_option(parser, 'trials', '--assisted-trials',
               help=f'reaches of each assisted block, {TRIALS_RANGE} '
               '(default: config/session.yaml)')
    add_option(parser, 'seed', help=f'seed, {SEED_RANGE} minus the last session number '
               '(each block adds its session number; default 0)')
    add_option(parser, 'subject',
               help='the simulated participant\'s parameters (default: the paper\'s)')
    parser.add_argument('--display', choices=DISPLAY_MODES, default=None,
                        help='start the falling-block display in every block')
    add_option(parser, 'transport')
    add_driver_options(parser)
    add_option(parser, 'params_file')
    add_option(parser, 'pilot_input')
    add_option(parser, 'quiet')
    parser.add_argument('--allow-pilot-mix', action='store_true',
                        help='let a pilot study add blocks to a participant with non-pilot '
                        'sessions, or the other way round (refused otherwise)')
    parser.add_argument('--repair-checkpoint', action='store_true',
                        help='rebuild study.json from the files on disk (the sessions\' '
                        'sidecars and bags, model/, the answers, report/), keeping the old one '
                        'as study.json.orig, then go on')


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code.

    0: the study is complete; 1: the preflight before the first block said no-go, or a block
    failed or was refused for too few valid analysed reaches (one line names it; running the
    same command again goes on from there); 2: bad input (one line, nothing started).
    """
    with output_root(args.out):
        study = Study(
            from_args(StudySpec, args),
            stdin=sys.stdin,
            stdout=sys.stdout,
            report=partial(print, flush=True),
            repair_checkpoint=args.repair_checkpoint,
            console=OperatorConsole(output_mode(args.quiet, sys.stdout)),
        )
        try:
            report = study.run()
        except StudyStoppedError as error:  # not bad input: exit 1, and running it again goes on
            print(f'hvroc study: {error}', file=sys.stderr)
            return 1
        refresh_dataset_files(args.out)
    print(f'study of {args.participant} complete: report {report}; dataset files in {args.out}')
    return 0
