"""``hvroc simulate``: exact moments of the human-only or assisted reach.

Solve the subject's LQS model and print (or write as JSON) the exact mean and variance of p, v, f
over one reach, human-only or with an automation gains file.
"""

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hvroc_ros.commands._args import (
    HORIZON_RANGE,
    add_option,
    add_subcommand,
    existing_file,
    output_file_or_stdout,
)
from hvroc_ros.commands._run import command
from hvroc_ros.contract import DEFAULT_SUBJECT_FILE
from hvroc_ros.core.automation import coupled_loop
from hvroc_ros.core.human import HumanModel, solve_human
from hvroc_ros.core.metrics import peak, time_to_target
from hvroc_ros.core.moments import Moments, expected_cost, propagate_moments
from hvroc_ros.core.plant import STATE_NAMES
from hvroc_ros.io.files import write_json
from hvroc_ros.io.gains_file import load_gains
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import horizon_bytes, load_subject

REPORTED_STATES = ('p', 'v', 'f')


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    add_option(parser, 'subject')
    add_option(parser, 'horizon', help=f'state samples N, {HORIZON_RANGE} (the moments take '
               f'N x {horizon_bytes(1)} bytes; default: the subject file\'s)')
    add_option(parser, 'gains')
    parser.add_argument('--json', type=output_file_or_stdout, metavar='PATH|-', default=None,
                        help='write the result as JSON to PATH, or to stdout with -')
    parser.add_argument('--compare', type=existing_file, nargs='+', default=[], metavar='GAINS',
                        help='more gains files to show in the summary and the figure')
    add_option(parser, 'plot', help='write a figure of mean and variance of p: human-only and '
               'every gains file (the paper\'s Fig. 2b)')


def _assisted_document(model: HumanModel, gains_path: Path) -> dict[str, Any]:
    loaded = load_gains(gains_path, model.subject)
    solution = model.solution
    system = coupled_loop(model.plant, model.problem, solution.L, solution.K, loaded.gains)
    condition = loaded.metadata.get('variability', 'assisted')
    return result_document(model, propagate_moments(system), condition)


def result_document(model: HumanModel, moments: Moments, condition: str) -> dict[str, Any]:
    """Return the JSON document of ``hvroc simulate`` for one set of moments."""
    dt = model.subject.dt
    N = moments.mean.shape[0]
    index = {name: STATE_NAMES.index(name) for name in REPORTED_STATES}
    var_p = moments.cov[:, 0, 0]
    peak_var, peak_time = peak(var_p, dt)
    reach = model.problem.x0[STATE_NAMES.index('p_ref')]
    return {
        'condition': condition,
        'dt': dt,
        'horizon': N,
        't': np.round(np.arange(N) * dt, 12).tolist(),
        'mean': {name: moments.mean[:, i].tolist() for name, i in index.items()},
        'var': {name: moments.cov[:, i, i].tolist() for name, i in index.items()},
        # The human's expected cost in this loop (equal to the solver's E[J] when human-only).
        'expected_cost': expected_cost(model.problem, model.solution.L, moments),
        'iterations': model.solution.iterations,
        'time_to_target': time_to_target(moments.mean[:, 0], reach, dt),
        'peak_var_p': peak_var,
        'peak_var_p_time': peak_time,
        'end_var_p': float(var_p[-1]),
        'end_mean_p': float(moments.mean[-1, 0]),
    }


def _summary(document: dict[str, Any]) -> str:
    sd = np.sqrt(document['var']['p'])
    return (
        f'{document["condition"]}: N={document["horizon"]} dt={document["dt"]} s, '
        f'end mean p {document["end_mean_p"]:.4f} m, peak SD p {100 * sd.max():.3f} cm '
        f'at {document["peak_var_p_time"]:.2f} s, end SD p {100 * sd[-1]:.3f} cm, '
        f'time to target {document["time_to_target"]:.2f} s, '
        f'human E[J] {document["expected_cost"]:.6g}'
    )


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    subject = load_subject(args.subject or config_file(DEFAULT_SUBJECT_FILE)).subject
    if args.horizon is not None:
        subject = replace(subject, horizon=args.horizon)
    model = solve_human(subject)
    curves = [result_document(model, model.moments, 'human')]
    gains_files = ([args.gains] if args.gains is not None else []) + list(args.compare)
    curves += [_assisted_document(model, path) for path in gains_files]
    # The JSON holds one condition: the --gains one if given, else human-only.
    document = curves[1] if args.gains is not None else curves[0]
    if args.plot is not None:
        from hvroc_ros.analysis.figures import plot_conditions

        plot_conditions(args.plot, curves)
    if args.json is None:
        for curve in curves:
            print(_summary(curve))
    elif args.json == '-':
        json.dump(document, sys.stdout)
        sys.stdout.write('\n')
    else:
        write_json(args.json, document)
    return 0
