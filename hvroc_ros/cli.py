"""The ``hvroc`` command line: one subcommand per module in :mod:`hvroc_ros.commands`."""

import argparse
import sys
from collections.abc import Sequence

from hvroc_ros.commands import (
    analyze,
    identify,
    replay,
    session,
    simulate,
    study,
    synthesize,
)
from hvroc_ros.core.exceptions import HvrocError

SUBCOMMANDS = (study, session, simulate, synthesize, identify, analyze, replay)


def build_parser() -> argparse.ArgumentParser:
    """Return the parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog='hvroc', description='HVROC haptic study: model, synthesis, sessions, analysis.'
    )
    subparsers = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for module in SUBCOMMANDS:
        module.add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; maps the package's errors to one line on stderr and exit code 2."""
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except HvrocError as error:
        print(f'hvroc: error: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
