"""``hvroc graph``: the nodes and topic edges that ``hvroc session`` starts with these options."""

import argparse
import json

from hvroc_ros.commands._args import add_driver_options, add_option, add_subcommand
from hvroc_ros.commands._run import command
from hvroc_ros.driver_profiles import load_profile
from hvroc_ros.graph import DISPLAY_MODES, default_display, describe, mode_from_options

HELP = 'print the node graph a session with these options starts'
DESCRIPTION = (
    'List the nodes, their executables and the topics each publishes and subscribes, for the '
    'graph `hvroc session` starts with the same options (the node table of hvroc_ros.graph).'
)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run, HELP, DESCRIPTION)
    parser.add_argument('--sim-human', action='store_true',
                        help='with the simulated participant')
    parser.add_argument('--no-robot', action='store_true',
                        help='with --sim-human: the direct path, without the simulated iiwa')
    add_driver_options(parser)
    parser.add_argument('--display', choices=DISPLAY_MODES, help='with the display')
    add_option(parser, 'pilot_input')
    parser.add_argument('--json', action='store_true', help='print the graph as JSON')


def _text(graph: dict) -> str:
    lines = []
    for node in graph['nodes']:
        lines.append(f'{node["name"]} ({node["executable"]})')
        lines += [f'  publishes  {topic}' for topic in node['publishes']]
        lines += [f'  subscribes {topic}' for topic in node['subscribes']]
    return '\n'.join(lines)


@command
def run(args: argparse.Namespace) -> int:
    """Print the graph; returns the exit code."""
    driver = (
        load_profile(args.robot_driver, args.driver_profiles) if args.robot_driver else None
    )
    mode = mode_from_options(
        sim_human=args.sim_human, no_robot=args.no_robot, robot_driver=driver,
        emulate_driver=args.emulate_driver,
        display=default_display(args.display, args.pilot_input),
        pilot_input=args.pilot_input,
    )
    graph = describe(mode)
    print(json.dumps(graph, indent=2) if args.json else _text(graph))
    return 0
