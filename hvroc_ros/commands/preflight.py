"""``hvroc preflight``: go or no-go for a session, before the participant arrives.

Check the DDS domain, the robot driver's topics and rates, the force estimate's rest bias and
noise, the arm's distance to the start pose, the display, the disk space for the planned study
and the machine, one line each (``PASS <check>: ...`` / ``FAIL <check>: ...``), then
``preflight: GO`` or ``preflight: NO-GO (<checks>)``, after a first line with the safety limits
in force; the record goes to DIR/preflight/.
"""

import argparse

from hvroc_ros.commands._args import NEW_FOLDERS, add_driver_options, add_option, add_subcommand
from hvroc_ros.commands._run import command, output_root
from hvroc_ros.graph import DISPLAY_MODES


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    add_option(
        parser, 'out_dir',
        help=f'study data root, {NEW_FOLDERS}; the record goes to DIR/preflight/',
    )
    add_driver_options(parser)
    parser.add_argument(
        '--display', choices=DISPLAY_MODES,
        help='open the display in this mode and check its frame rate (headless: off-screen)',
    )
    add_option(
        parser, 'params_file',
        help="ROS 2 parameter file laid over the shipped defaults: preflight's thresholds "
        '(node preflight, config/preflight.yaml), the emulator\'s faults (torque_bias, period), '
        "the bridge's start pose, the safety limits; checked against the parameter ranges "
        'before anything starts',
    )
    add_option(
        parser, 'trials',
        help='reaches per block of the planned study, for the disk space (default from '
        'config/session.yaml)',
    )
    return parser


@command
def run(args: argparse.Namespace) -> int:
    """Run the checks and print their lines and the verdict; return the exit code.

    0: go; 1: no-go (the verdict names the failing checks); 2: bad input (a bad parameter file
    or threshold, bad options: one ``hvroc preflight: error:`` line, nothing written).
    """
    from hvroc_ros.run.preflight import PreflightSpec, run_preflight

    spec = PreflightSpec(
        out=args.out, robot_driver=args.robot_driver, emulate_driver=args.emulate_driver,
        driver_profiles=args.driver_profiles, display=args.display,
        params_file=args.params_file, trials=args.trials,
    )
    # Input refused inside (a parameter file, the options) leaves no folder behind.
    with output_root(args.out):
        result = run_preflight(spec, lambda line: print(line, flush=True))
    print(result.verdict)
    return 0 if result.go else 1

