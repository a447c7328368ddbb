"""``hvroc synthesize``: HVROC automation gains for a subject.

Choose the automation's LQR weights by the HVROC upper level and write the time-indexed gains (L_A,
K_A) with the metadata needed to check them later.
"""

import argparse

from hvroc_ros.commands._args import (
    SEED_RANGE,
    add_option,
    add_subcommand,
    existing_file,
    finite_float,
)
from hvroc_ros.commands._run import command
from hvroc_ros.io.hvroc_config import VARIANTS
from hvroc_ros.offline import synthesize_to_file


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    add_option(parser, 'subject', required=True, help='subject YAML')
    parser.add_argument('--variability', choices=VARIANTS, required=True)
    add_option(parser, 'out_file', metavar='GAINS', help='gains file to write (.npz)')
    add_option(parser, 'seed', default=None,
               help=f'optimiser seed, {SEED_RANGE} (default: config)')
    parser.add_argument('--rho-end', type=finite_float, default=None,
                        help='target endpoint-variance ratio: 1 keeps it human-like, 0 is the '
                        'literal reading of Proposition 1 (default: config)')
    parser.add_argument('--config', type=existing_file, default=None, metavar='FILE',
                        help='HVROC settings YAML (default: the shipped config/hvroc.yaml)')


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    overrides = {
        name: value
        for name, value in (('seed', args.seed), ('rho_end', args.rho_end))
        if value is not None
    }
    result, metadata = synthesize_to_file(
        args.subject, args.variability, args.out, config=args.config, overrides=overrides
    )
    ratios = result.ratios
    print(
        f'{args.variability}: mid-variance ratio {ratios.mid_var:.3f}, '
        f'peak-variance ratio {ratios.peak_var:.3f}, end-variance ratio {ratios.end_var:.3f}, '
        f'end-error ratio {ratios.end_error:.3f}, effort ratio {ratios.effort:.3g}, '
        f'time to target {metadata["time_to_target"]:.2f} s, objective {result.objective:.4g}; '
        f'{result.evaluations} evaluations in {metadata["seconds"]:.1f} s; wrote {args.out}'
    )
    return 0
