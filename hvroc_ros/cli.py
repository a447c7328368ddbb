"""The ``hvroc`` command line: one subcommand per module in :mod:`hvroc_ros.commands`."""

import sys
from collections.abc import Sequence
from importlib import import_module

from hvroc_ros import __version__
from hvroc_ros.commands._args import Parser

# The registration table: a subcommand is the module hvroc_ros/commands/<name>.py, whose
# add_parser(subparsers) registers it; adding one is adding its name here.
SUBCOMMANDS = (
    'study',
    'session',
    'preflight',
    'simulate',
    'synthesize',
    'identify',
    'analyze',
    'replay',
    'questionnaire',
    'graph',
    'bag',
    'group',
    'cohort',
    'power',
    'parity',
)


def build_parser() -> Parser:
    """Return the parser with every subcommand registered (errors are one line, exit code 2)."""
    parser = Parser(
        prog='hvroc', description='HVROC haptic study: model, synthesis, sessions, analysis.'
    )
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    subparsers = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name in SUBCOMMANDS:
        import_module(f'hvroc_ros.commands.{name}').add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; every subcommand's ``run`` maps bad input to one line and exit code 2."""
    args = build_parser().parse_args(argv)
    return args.run(args)


def questionnaire_main() -> int:
    """Console script ``hvroc_questionnaire``, the same as ``hvroc questionnaire``."""
    return main(['questionnaire', *sys.argv[1:]])


if __name__ == '__main__':
    sys.exit(main())
