"""``hvroc session``: run and record a live session (node graph over DDS, or in one process).

Start the session node graph (sim, task scheduler, automation, recorder and optionally the
simulated participant), one process per node (``--transport inprocess``: all in one process,
lockstep only), record it as a rosbag2 bag and print a one-line summary.
"""

import argparse
import sys

from hvroc_ros.commands._args import (
    NEW_FOLDERS,
    add_driver_options,
    add_option,
    add_subcommand,
    existing_file,
    from_args,
    positive_float,
    positive_int,
)
from hvroc_ros.commands._run import command, output_root
from hvroc_ros.contract import CONDITIONS
from hvroc_ros.graph import DISPLAY_MODES, default_display
from hvroc_ros.run.console import OperatorConsole, output_mode
from hvroc_ros.run.runner import run_session as run_graph
from hvroc_ros.run.spec import DISCOVERY_ENV, DISCOVERY_RANGES, SessionSpec


def configure_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the session arguments to ``parser`` and return it."""
    add_option(parser, 'participant')
    parser.add_argument(
        '--condition',
        required=True,
        choices=CONDITIONS,
        help='human (no automation), high or low (needs --gains)',
    )
    add_option(parser, 'gains', help='automation gains file (.npz) for --subject')
    parser.add_argument(
        '--sim-human',
        action='store_true',
        help="simulate the participant (the subject file's LQS human)",
    )
    add_option(parser, 'subject')
    parser.add_argument(
        '--model',
        type=existing_file,
        metavar='FILE',
        help='subject YAML the gains were synthesised for (default: --subject)',
    )
    add_option(
        parser,
        'trials',
        help='reaches of the alternating -0.12 <-> +0.12 m sequence (half of '
        'them, -0.12 -> +0.12, are analysed); default from config/session.yaml',
    )
    add_option(
        parser,
        'seed',
        help='seed of the simulated participant and plant noise (default 0)',
    )
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        '--lockstep',
        dest='lockstep',
        action='store_true',
        default=None,
        help='step when every input has arrived: reproducible, faster than real '
        'time (default with --sim-human)',
    )
    mode.add_argument(
        '--realtime',
        dest='lockstep',
        action='store_false',
        help='step on the wall clock with zero-order hold, as with a person',
    )
    add_option(
        parser,
        'out_dir',
        help=f'study data root, {NEW_FOLDERS}; the run goes to DIR/sub-ID/ses-NN/run-NN',
    )
    parser.add_argument(
        '--session',
        type=positive_int,
        default=1,
        metavar='N',
        help='session number (one condition per session; default 1)',
    )
    parser.add_argument(
        '--order',
        metavar='ORDER',
        help='condition order recorded in session.json (default: the condition)',
    )
    parser.add_argument(
        '--discovery',
        choices=[*DISCOVERY_RANGES, 'inherit'],
        help='ROS_AUTOMATIC_DISCOVERY_RANGE of the nodes: localhost (default '
        'for simulated sessions), subnet (lab network), system_default, off, or '
        f'inherit the environment (default without --sim-human); '
        f'${DISCOVERY_ENV} sets the default',
    )
    parser.add_argument(
        '--no-robot',
        dest='robot',
        action='store_false',
        help='with --sim-human: apply the force to the sim directly, not through the simulated '
        'iiwa and the admittance bridge (for debugging)',
    )
    add_driver_options(parser)
    add_option(parser, 'params_file')
    parser.add_argument(
        '--display',
        choices=DISPLAY_MODES,
        help='also start the falling-block display (headless renders off-screen)',
    )
    add_option(parser, 'transport')
    add_option(parser, 'pilot_input')
    add_option(parser, 'quiet')
    parser.add_argument(
        '--timeout',
        dest='timeout_s',
        type=positive_float,
        metavar='S',
        help='give up after S seconds of wall time',
    )
    return parser


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    return configure_parser(parser)


def spec_from_args(args: argparse.Namespace) -> SessionSpec:
    """Build the :class:`SessionSpec` of parsed arguments.

    Lockstep follows --sim-human; a pilot (--input) gets a window unless --display says which.
    """
    lockstep = args.sim_human if args.lockstep is None else args.lockstep
    display = default_display(args.display, args.pilot_input)
    return from_args(SessionSpec, args, lockstep=lockstep, display=display)


@command
def run(args: argparse.Namespace) -> int:
    """Run the session of parsed arguments; print the summary; return the exit code.

    0: finished and recorded with enough valid analysed reaches (``ok``, or ``degraded`` when
    trials were spoiled: the summary names them and why); 1: the session failed, a node logged
    an error that belongs to no trial, or too few valid analysed reaches were left
    (``refused``); 2: bad arguments or files, or a DDS domain holding another graph (one
    ``hvroc session: error:`` line, nothing started, no folder left behind).
    """
    with output_root(args.out):
        result = run_graph(
            spec_from_args(args), OperatorConsole(output_mode(args.quiet, sys.stdout))
        )
    print(result.summary)
    return 0 if result.ok else 1

