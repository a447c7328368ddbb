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
import os
from functools import partial
from pathlib import Path

from hvroc_ros.cohort import BLOCKS
from hvroc_ros.commands._args import (
    NEW_FOLDERS,
    add_option,
    add_subcommand,
    existing_file,
    int_range,
    positive_float,
)
from hvroc_ros.commands._run import command, output_root
from hvroc_ros.core.group_stats import MIN_PARTICIPANTS
from hvroc_ros.io.paths import config_file

# The counts of a planned study, checked before any work (a typo must not run for months). A lab
# plans tens of participants, a virtual cohort or a power grid at most a thousand: a sampled
# participant identifies and synthesises, a recorded one runs three blocks of sessions.
MAX_PARTICIPANTS = 1000
# Analysed reaches of one block: the paper's block has 150, and no person reaches a thousand in
# one block (a recorded block runs two trials per analysed reach).
MAX_REACHES = 1000
PARTICIPANTS_RANGE = f'{MIN_PARTICIPANTS} .. {MAX_PARTICIPANTS}'
REACHES_RANGE = f'1 .. {MAX_REACHES}'
participants = int_range(MIN_PARTICIPANTS, MAX_PARTICIPANTS,
                         f'paired statistics need at least {MIN_PARTICIPANTS}')
reaches = int_range(1, MAX_REACHES)
# More single-threaded worker processes than cores only share the cores.
CORES = os.cpu_count() or 1


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    parser.add_argument('--participants', type=participants, required=True, metavar='N',
                        help=f'virtual participants, {PARTICIPANTS_RANGE} (paired statistics '
                        f'need at least {MIN_PARTICIPANTS})')
    parser.add_argument('--population', type=existing_file, default=None, metavar='FILE',
                        help='population YAML (default: the shipped config/population.yaml)')
    add_option(parser, 'trials', '--reaches', type=reaches, default=75,
               help=f'analysed reaches of the human-only block, {REACHES_RANGE} (default 75)')
    add_option(parser, 'trials', '--assisted-reaches', type=reaches,
               help=f'analysed reaches of each assisted block, {REACHES_RANGE} (default: '
               '--reaches)')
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
    parser.add_argument('--workers', type=int_range(1, CORES, 'the machine\'s cores'),
                        default=None, metavar='W',
                        help=f'LocalCluster worker processes, 1 .. {CORES} (the machine\'s '
                        'cores; default: all)')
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
