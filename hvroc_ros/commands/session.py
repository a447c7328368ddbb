"""``hvroc session``: run the live node graph of one study session and record it."""

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from hvroc_ros.commands._args import existing_file, positive_float, positive_int, seed
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.session.runner import (
    CONDITIONS,
    DISCOVERY_ENV,
    DISCOVERY_RANGES,
    DISPLAY_MODES,
    SessionSpec,
)
from hvroc_ros.session.runner import run_session as run_graph


def configure_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the session arguments to ``parser`` and return it."""
    parser.add_argument(
        '--participant',
        required=True,
        metavar='ID',
        help='pseudonym of the participant (study code, e.g. P07)',
    )
    parser.add_argument(
        '--condition',
        required=True,
        choices=CONDITIONS,
        help='human (no automation), high or low (needs --gains)',
    )
    parser.add_argument(
        '--gains',
        type=existing_file,
        metavar='FILE',
        help='automation gains file (.npz) for --subject',
    )
    parser.add_argument(
        '--sim-human',
        action='store_true',
        help="simulate the participant (the subject file's LQS human)",
    )
    parser.add_argument(
        '--subject',
        type=existing_file,
        metavar='FILE',
        help="subject YAML (default: the paper's subject)",
    )
    parser.add_argument(
        '--model',
        type=existing_file,
        metavar='FILE',
        help='subject YAML the gains were synthesised for (default: --subject)',
    )
    parser.add_argument(
        '--trials',
        type=positive_int,
        metavar='N',
        help='reaches of the alternating -0.12 <-> +0.12 m sequence (half of '
        'them, -0.12 -> +0.12, are analysed); default from config/session.yaml',
    )
    parser.add_argument(
        '--seed',
        type=seed,
        default=0,
        metavar='S',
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
    parser.add_argument(
        '--out',
        required=True,
        type=Path,
        metavar='DIR',
        help='study data root; the run goes to DIR/sub-ID/ses-NN/run-NN',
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
    parser.add_argument(
        '--display',
        choices=DISPLAY_MODES,
        help='also start the falling-block display (headless renders off-screen)',
    )
    parser.add_argument(
        '--timeout', type=positive_float, metavar='S', help='give up after S seconds of wall time'
    )
    return parser


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        'session',
        help='run and record a live session (node graph over DDS)',
        description='Start the session node graph (sim, task scheduler, automation, recorder '
        'and optionally the simulated participant), one process per node, record it as a '
        'rosbag2 bag and print a one-line summary.',
    )
    configure_parser(parser)
    parser.set_defaults(run=run)
    return parser


def spec_from_args(args: argparse.Namespace) -> SessionSpec:
    """Build the :class:`SessionSpec` of parsed arguments."""
    lockstep = args.sim_human if args.lockstep is None else args.lockstep
    return SessionSpec(
        participant=args.participant,
        condition=args.condition,
        out=args.out,
        session=args.session,
        order=args.order,
        gains=args.gains,
        subject=args.subject,
        model=args.model,
        sim_human=args.sim_human,
        trials=args.trials,
        seed=args.seed,
        lockstep=lockstep,
        discovery=args.discovery,
        timeout_s=args.timeout,
        robot=args.robot,
        display=args.display,
    )


def run(args: argparse.Namespace) -> int:
    """Run the session of parsed arguments; print the summary; return the exit code.

    0: finished and recorded; 1: the session failed (summary says why); 2: bad arguments or files
    (one ``hvroc session: error:`` line, nothing started).
    """
    try:
        result = run_graph(spec_from_args(args))
    except HvrocError as error:
        print(f'hvroc session: error: {error}', file=sys.stderr)
        return 2
    print(result.summary)
    return 0 if result.ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Standalone entry point (``python -m hvroc_ros.commands.session``)."""
    parser = configure_parser(
        argparse.ArgumentParser(prog='hvroc session', description='Run and record a live session.')
    )
    return run(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
