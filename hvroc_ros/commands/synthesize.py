"""``hvroc synthesize``: HVROC automation gains ("high" or "low" variability) for a subject."""

import argparse
import time
from pathlib import Path

from hvroc_ros.commands._args import existing_file
from hvroc_ros.core.human import solve_human
from hvroc_ros.core.hvroc import synthesize
from hvroc_ros.core.metrics import time_to_target
from hvroc_ros.core.plant import P_REF, P
from hvroc_ros.io.gains_file import save_gains
from hvroc_ros.io.hvroc_config import VARIANTS, load_hvroc_settings
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import load_subject, subject_hash


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        'synthesize',
        help='HVROC automation gains for a subject',
        description='Choose the automation\'s LQR weights by the HVROC upper level and write the '
        'time-indexed gains (L_A, K_A) with the metadata needed to check them later.',
    )
    parser.add_argument('--subject', type=existing_file, required=True, help='subject YAML')
    parser.add_argument('--variability', choices=VARIANTS, required=True)
    parser.add_argument('--out', type=Path, required=True, help='gains file to write (.npz)')
    parser.add_argument('--seed', type=int, default=None, help='optimiser seed (default: config)')
    parser.add_argument('--rho-end', type=float, default=None,
                        help='target endpoint-variance ratio: 1 keeps it human-like, 0 is the '
                        'literal reading of Proposition 1 (default: config)')
    parser.add_argument('--config', type=existing_file, default=None,
                        help='HVROC settings YAML (default: the shipped config/hvroc.yaml)')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    subject = load_subject(args.subject).subject
    overrides = {
        name: value
        for name, value in (('seed', args.seed), ('rho_end', args.rho_end))
        if value is not None
    }
    settings = load_hvroc_settings(
        args.config or config_file('hvroc.yaml'), args.variability, overrides
    )
    started = time.perf_counter()
    model = solve_human(subject)
    result = synthesize(model, settings)
    elapsed = time.perf_counter() - started
    ratios = result.ratios
    reach = model.problem.x0[P_REF]
    metadata = {
        'variability': args.variability,
        'weights_log10': result.log10_weights.tolist(),
        'weights_names': ['q_p', 'q_v', 'q_pN', 'q_vN'],
        'r_A': 1.0,
        'objective': result.objective,
        'ratios': ratios.__dict__,
        'time_to_target': time_to_target(result.moments.mean[:, P], reach, subject.dt),
        'settings': {
            name: (value.tolist() if hasattr(value, 'tolist') else value)
            for name, value in settings.__dict__.items()
        },
        'subject_file': str(args.subject),
        'evaluations': result.evaluations,
        'seconds': elapsed,
    }
    save_gains(args.out, result.gains, subject, metadata)
    print(
        f'{args.variability}: mid-variance ratio {ratios.mid_var:.3f}, '
        f'peak-variance ratio {ratios.peak_var:.3f}, end-variance ratio {ratios.end_var:.3f}, '
        f'end-error ratio {ratios.end_error:.3f}, effort ratio {ratios.effort:.3g}, '
        f'time to target {metadata["time_to_target"]:.2f} s, objective {result.objective:.4g}; '
        f'{result.evaluations} evaluations in {elapsed:.1f} s; '
        f'subject {subject_hash(subject)[:12]}; wrote {args.out}'
    )
    return 0
