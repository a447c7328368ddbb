"""``hvroc power``: the probability of detecting each finding over participants x reaches.

Repeats virtual cohorts over the grid (a pool of identified and synthesised participants per
reach count, fresh blocks per repeat; see hvroc_ros.cohort.power for the approximation) and
writes power.json with the power of each finding at alpha 0.05 and its interval, and power.png.
"""

import argparse
from collections.abc import Callable
from functools import partial
from pathlib import Path

from hvroc_ros.commands._args import add_option, add_subcommand, existing_file, int_range
from hvroc_ros.commands._run import command, output_root
from hvroc_ros.commands.cohort import (
    PARTICIPANTS_RANGE,
    REACHES_RANGE,
    add_dask_options,
    participants,
    reaches,
)
from hvroc_ros.io.paths import config_file

# Each repeat simulates a whole study (P participants, three blocks each) per grid cell; at
# 10,000 repeats the 95 % interval of a power is within +-0.01: more repeats tell a plan nothing.
MAX_REPEATS = 10_000


def int_list(each: Callable[[str], int]) -> Callable[[str], tuple[int, ...]]:
    """Return an argparse type: distinct comma-separated integers, each checked by ``each``."""

    def numbers(value: str) -> tuple[int, ...]:
        checked = tuple(each(part) for part in value.split(','))
        if len(set(checked)) < len(checked):  # a cell given twice would run twice as many repeats
            raise argparse.ArgumentTypeError(f'a count is given twice in {value!r}')
        return checked

    return numbers


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    parser.add_argument('--population', type=existing_file, default=None, metavar='FILE',
                        help='population YAML (default: the shipped config/population.yaml)')
    parser.add_argument('--participants', type=int_list(participants), default=(8, 12, 16, 24),
                        metavar='P,..', help=f'participant counts, each {PARTICIPANTS_RANGE} '
                        '(default 8,12,16,24)')
    parser.add_argument('--reaches', type=int_list(reaches), default=(50, 150), metavar='R,..',
                        help=f'analysed reaches per block, each {REACHES_RANGE} (default 50,150)')
    parser.add_argument('--repeats', type=int_range(1, MAX_REPEATS), default=50, metavar='K',
                        help=f'simulated studies per grid cell, 1 .. {MAX_REPEATS} (default 50)')
    add_option(parser, 'seed')
    add_option(parser, 'out_dir', help='folder of power.json and power.png')
    add_dask_options(parser)


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    from hvroc_ros.cohort.cluster import dask_client
    from hvroc_ros.cohort.power import PowerSpec, format_power_table, run_power
    from hvroc_ros.io.population_file import load_population

    population = Path(args.population or config_file('population.yaml'))
    load_population(population)
    spec = PowerSpec(population, args.participants, args.reaches, args.out, args.repeats,
                     args.seed)
    with dask_client(args.scheduler, args.workers, args.connect_timeout) as client:
        with output_root(args.out):
            rows = run_power(spec, client, partial(print, flush=True))
    print(format_power_table(rows))
    return 0
