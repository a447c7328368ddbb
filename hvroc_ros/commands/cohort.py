"""``hvroc cohort``: a virtual cohort drawn from a population, through the procedure, on Dask.

Each participant (one Dask task) is drawn from the population file's log-normal spreads, goes
through a human-only block, identification, synthesis, the two assisted blocks in the
counterbalanced order and the questionnaire stand-in; then ``hvroc group`` runs on the result. A
killed cohort run again resumes. ``--blocks recorded`` (default) runs the study procedure with
each block a recorded lockstep session of the node graph (in-process transport: bags, models,
answers and a report per participant); ``--blocks sampled`` samples the blocks from the same
model at the core level (no nodes, no bags; many times faster, what ``hvroc power`` repeats).
"""

import argparse
from functools import partial
from pathlib import Path

from hvroc_ros.cohort import BLOCKS
from hvroc_ros.commands._args import (
    NEW_FOLDERS,
    add_option,
    add_subcommand,
    existing_file,
    positive_float,
    positive_int,
)
from hvroc_ros.commands._run import command, output_root
from hvroc_ros.io.paths import config_file


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    parser.add_argument('--participants', type=int, required=True, metavar='N',
                        help='virtual participants, at least 2 (paired statistics)')
    parser.add_argument('--population', type=existing_file, default=None, metavar='FILE',
                        help='population YAML (default: the shipped config/population.yaml)')
    add_option(parser, 'trials', '--reaches', default=75,
               help='analysed reaches of the human-only block (default 75)')
    add_option(parser, 'trials', '--assisted-reaches',
               help='analysed reaches of each assisted block (default: --reaches)')
    add_option(parser, 'seed')
    add_option(parser, 'out_dir', help=f'study data root of the cohort, {NEW_FOLDERS}')
    parser.add_argument('--blocks', choices=BLOCKS, default='recorded',
                        help='recorded: each block a recorded session of the node graph '
                        '(in-process transport); sampled: the core\'s Monte Carlo of the same '
                        'model, no bags (default recorded)')
    add_dask_options(parser)


def add_dask_options(parser: argparse.ArgumentParser) -> None:
    """Add --scheduler, --workers and --connect-timeout (shared with hvroc power)."""
    parser.add_argument('--scheduler', default=None, metavar='tcp://HOST:PORT',
                        help='an existing Dask scheduler (default: an embedded LocalCluster)')
    parser.add_argument('--workers', type=positive_int, default=None, metavar='W',
                        help='LocalCluster worker processes (default: the machine\'s cores)')
    parser.add_argument('--connect-timeout', type=positive_float, default=10.0, metavar='S',
                        help='seconds to wait for --scheduler (default 10)')


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    from hvroc_ros.cohort.cluster import dask_client
    from hvroc_ros.cohort.cohort import CohortSpec, cohort_tasks, run_cohort

    spec = CohortSpec(args.participants, Path(args.population or config_file('population.yaml')),
                      args.out, args.reaches, args.assisted_reaches, args.seed, args.blocks)
    tasks = cohort_tasks(spec)  # population file and participant count checked first
    with dask_client(args.scheduler, args.workers, args.connect_timeout) as client:
        with output_root(args.out):
            run_cohort(spec, client, partial(print, flush=True), tasks=tasks)
    return 0
