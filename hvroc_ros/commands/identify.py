"""``hvroc identify``: the participant's LQS model from the human-only trials of recorded bags."""

import argparse
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hvroc_ros.analysis.segment import segment
from hvroc_ros.commands._args import existing_file, horizon, transition
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.human import solve_human
from hvroc_ros.core.isoc import identify, trial_moments
from hvroc_ros.io.figures import plot_trials
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.session_layout import sha256_file
from hvroc_ros.io.subject_file import load_subject, save_subject

PAPER_TRANSITION = (-0.12, 0.12)


class IdentifyError(HvrocError, ValueError):
    """The bags cannot be identified from (no human-only trials, another grid, ...)."""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        'identify',
        help='identify the LQS model of a participant from human-only trials',
        description='Bi-level inverse stochastic optimal control: fit Q_N, R and sigma_1..9 to '
        'the mean and variance of p, v, f of the human-only trials, and write a subject file.',
    )
    parser.add_argument('bags', nargs='+', type=Path, metavar='BAG', help='bag directories')
    parser.add_argument('--out', type=Path, required=True, help='subject YAML to write')
    parser.add_argument('--transition', type=transition, default=PAPER_TRANSITION,
                        metavar='START:TARGET', help='the reach to identify (default -0.12:0.12)')
    parser.add_argument('--horizon', type=horizon, default=None,
                        help='samples per trial to fit (default: all the trials have)')
    parser.add_argument('--start', type=existing_file, default=None,
                        help='subject YAML of the initial guess and plant (default: the paper\'s)')
    parser.add_argument('--plot', type=Path, default=None,
                        help='data vs identified model figure (default: OUT with .png)')
    parser.set_defaults(run=run)


def _bag_hashes(bags: list[Path]) -> dict[str, str]:
    return {
        str(mcap): sha256_file(mcap) for bag in bags for mcap in sorted(Path(bag).glob('*.mcap'))
    }


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code. Nothing is written unless the fit succeeds."""
    start = load_subject(args.start or config_file('subject_paper.yaml')).subject
    sets = segment(args.bags, condition='human', transition=args.transition)
    trials = sets[0]
    if abs(trials.dt - start.dt) > 1e-12:
        raise IdentifyError(
            f'the bags are sampled at dt = {trials.dt} s but the start model at {start.dt} s'
        )
    samples = trials.data.shape[1]
    N = args.horizon or samples
    if N > samples:
        raise IdentifyError(f'--horizon {N}: the trials have only {samples} samples')
    start = replace(start, horizon=N, reach=trials.reach)
    data = trial_moments(trials.data[:, :N])
    print(
        f'identifying from {data.n_trials} human-only trials {trials.start:+.2f} -> '
        f'{trials.target:+.2f} m, N = {N}, dt = {trials.dt} s'
    )

    def progress(entry: dict[str, Any]) -> None:
        print(
            f'  outer {entry["outer"]} {entry["step"]:5s} objective {entry["objective"]:.6g} '
            f'({entry["seconds"]:.1f} s)',
            flush=True,
        )

    started = time.perf_counter()
    result = identify(data, start, progress=progress)
    elapsed = time.perf_counter() - started
    metadata = {
        'identification': {
            'method': 'bi-level ISOC (alternating cost/noise steps, joint polish), hvroc_ros',
            'trials': data.n_trials,
            'transition': [trials.start, trials.target],
            'bags': _bag_hashes(args.bags),
            'mean_rmse': result.mean_rmse,
            'var_relative_rmse': result.var_relative_rmse,
            'poorly_identifiable': result.poorly_identifiable,
            'log10_standard_error': result.log10_standard_error,
            'flat_directions': result.flat_directions,
            'evaluations': result.evaluations,
            'seconds': round(elapsed, 2),
        }
    }
    save_subject(args.out, result.subject, metadata)
    plot = args.plot or args.out.with_suffix('.png')
    model = solve_human(result.subject).moments
    plot_trials(
        plot,
        np.arange(N) * trials.dt,
        trials.data[:, :N, 0],
        title=f'human-only trials and the identified model ({data.n_trials} trials)',
        model={'mean': {'p': model.mean[:, 0]}, 'var': {'p': model.cov[:, 0, 0]}},
    )
    print(
        f'mean RMSE p {1e3 * result.mean_rmse["p"]:.2f} mm, variance relative RMSE p '
        f'{result.var_relative_rmse["p"]:.3f}; poorly identifiable: '
        f'{", ".join(result.poorly_identifiable) or "none"}; {elapsed:.1f} s; '
        f'wrote {args.out} and {plot}'
    )
    return 0
