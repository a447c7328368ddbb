"""``hvroc power``: the probability of detecting each finding over participants x reaches.

Repeats virtual cohorts over the grid (a pool of identified and synthesised participants per
reach count, fresh blocks per repeat; see hvroc_ros.cohort.power for the approximation) and
writes power.json with the power of each finding at alpha 0.05 and its interval, and power.png.
"""

import argparse
from functools import partial
from pathlib import Path

from hvroc_ros.commands._args import add_option, add_subcommand, existing_file, positive_int
from hvroc_ros.commands._run import command, output_root
from hvroc_ros.commands.cohort import add_dask_options
from hvroc_ros.io.paths import config_file


def int_list(value: str) -> tuple[int, ...]:
    """Argparse type: comma-separated integers, e.g. ``8,12,16,24``."""
    try:
        numbers = tuple(int(part) for part in value.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected integers like 8,12, got {value!r}') from None
    if any(number < 1 for number in numbers):
        raise argparse.ArgumentTypeError(f'must all be >= 1, got {value!r}')
    return numbers


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    parser.add_argument('--population', type=existing_file, default=None, metavar='FILE',
                        help='population YAML (default: the shipped config/population.yaml)')
    parser.add_argument('--participants', type=int_list, default=(8, 12, 16, 24), metavar='P,..',
                        help='participant counts, each >= 2 (default 8,12,16,24)')
    parser.add_argument('--reaches', type=int_list, default=(50, 150), metavar='R,..',
                        help='analysed reaches per block (default 50,150)')
    parser.add_argument('--repeats', type=positive_int, default=50, metavar='K',
                        help='simulated studies per grid cell (default 50)')
    add_option(parser, 'seed')
    add_option(parser, 'out_dir', help='folder of power.json and power.png')
    add_dask_options(parser)


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    from hvroc_ros.cohort.cluster import dask_client
    from hvroc_ros.cohort.cohort import check_participants
    from hvroc_ros.cohort.power import PowerSpec, format_power_table, run_power
    from hvroc_ros.io.population_file import load_population

    population = Path(args.population or config_file('population.yaml'))
    for count in args.participants:
        check_participants(count)
    load_population(population)
    spec = PowerSpec(population, args.participants, args.reaches, args.out, args.repeats,
                     args.seed)
    with dask_client(args.scheduler, args.workers, args.connect_timeout) as client:
        with output_root(args.out):
            rows = run_power(spec, client, partial(print, flush=True))
    print(format_power_table(rows))
    return 0
