"""Benchmark: identification wall time and recovery on 17, 75, 300 and 5000 trials.

Trials come from the simulated human with the paper's subject (seeded), sampled at the core
level (a block's analysed reaches, without a live session); the start is every parameter x3 or
/3. The references are one cold LQS solve and the solve's floor (per problem in a batch of 100)
timed in the same run, so the figure can be read as "identification costs this many LQS
solves", and the plain-loop baseline b before and after. :func:`identification_figures` returns
the figures of one trial count (bench/run_all.py collects them); run alone, this script prints
them, each count's time against the 75-trial time, and the participant's wait: identification
from 75 analysed reaches and both syntheses of the identified model, side by side as the study
runs them.
Run: .venv/bin/python bench/bench_identify.py
"""

import os
import time

import numpy as np
from baseline import python_loop_s
from bench_core import batched_solve_s, wait_synthesis_figure

from hvroc_ros.core.human import HumanModel, SubjectParameters, human_problem, solve_human
from hvroc_ros.core.isoc import (
    PARAMETER_NAMES,
    IdentificationResult,
    identify,
    parameters_to_vector,
    trial_moments,
    vector_to_parameters,
)
from hvroc_ros.core.lqs import solve_lqs
from hvroc_ros.core.montecarlo import sample_human_trials
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import load_subject

PERTURBATION = np.log10(3.0) * np.array([1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1])
IDENTIFIABLE = ('Q_N[v]', 'Q_N[f]', 'R', 'sigma_1', 'sigma_5', 'sigma_8')
TRIAL_COUNTS = (17, 75, 300, 5000)
STUDY_TRIALS = 75  # the study's analysed reaches (config/session.yaml: 150 trials)
FLOOR_BATCH = 100  # problems per batched solve: the solve's floor per problem


def identification_figures(
    truth: SubjectParameters, model: HumanModel, n_trials: int, workers: int = 2
) -> dict:
    """Identify ``truth`` from ``n_trials`` sampled reaches; return time, cost and recovery.

    ``model`` is ``solve_human(truth)``. Only :func:`identify` is timed, with ``workers`` as the
    study runs it. The recovery is the
    identified model's against the true model's: the RMSE of the mean position [m] and the
    relative RMSE of the position variance.
    """
    sampled = sample_human_trials(
        model.problem, model.solution.L, model.solution.K, n_trials,
        np.random.default_rng(n_trials),
    )
    data = trial_moments(np.transpose(sampled.x[:, :3, :], (2, 0, 1)))
    start = vector_to_parameters(parameters_to_vector(truth) + PERTURBATION, truth)
    started = time.perf_counter()
    result = identify(data, start, workers=workers)
    seconds = time.perf_counter() - started
    identified = solve_human(result.subject).moments
    true_var = model.moments.cov[1:, 0, 0]
    return {
        'trials': n_trials,
        'seconds': seconds,
        'evaluations': result.evaluations,
        'steps': len(result.history),
        'mean_rmse_m': float(np.sqrt(np.mean(
            (identified.mean[:, 0] - model.moments.mean[:, 0]) ** 2
        ))),
        'var_relative_rmse': float(np.sqrt(np.mean(
            ((identified.cov[1:, 0, 0] - true_var) / true_var) ** 2
        ))),
        'result': result,
    }


def recovery_line(truth: SubjectParameters, result: IdentificationResult) -> str:
    """Identified / true ratio and standard error of each identifiable parameter."""
    ratio = 10 ** (parameters_to_vector(result.subject) - parameters_to_vector(truth))
    se = result.log10_standard_error
    return ', '.join(
        f'{name} {ratio[PARAMETER_NAMES.index(name)]:.2f} (x/ {10 ** se[name]:.2f})'
        for name in IDENTIFIABLE
    )


def main():
    baseline_before = python_loop_s()
    truth = load_subject(config_file('subject_paper.yaml')).subject
    model = solve_human(truth)
    started = time.perf_counter()
    solve_lqs(human_problem(truth))
    solve_s = time.perf_counter() - started
    floor_s = batched_solve_s(truth, FLOOR_BATCH)
    print(f'cores: {os.cpu_count()}; one cold LQS solve: {1e3 * solve_s:.1f} ms; the floor '
          f'(batch of {FLOOR_BATCH}): {1e3 * floor_s:.1f} ms per problem')
    figures = {}
    for n_trials in TRIAL_COUNTS:
        figure = figures[n_trials] = identification_figures(truth, model, n_trials)
        elapsed = figure['seconds']
        print(
            f'{n_trials:4d} trials: {elapsed:.1f} s ({elapsed / solve_s:.0f} cold solves, '
            f'{elapsed / (figure["evaluations"] * floor_s):.2f} x its solves at the floor), '
            f'{figure["evaluations"]} model evaluations, {figure["steps"]} steps; vs the true '
            f'model: mean RMSE {1e3 * figure["mean_rmse_m"]:.2f} mm, variance relative RMSE '
            f'{figure["var_relative_rmse"]:.3f}'
        )
        print('      identified / true (+- standard error): '
              + recovery_line(truth, figure['result']))
    reference_s = figures[STUDY_TRIALS]['seconds']
    print(f'time / {STUDY_TRIALS}-trial time: ' + ', '.join(
        f'{n} trials {f["seconds"] / reference_s:.2f}' for n, f in figures.items()
    ))
    identified = solve_human(figures[STUDY_TRIALS]['result'].subject)
    synthesis = wait_synthesis_figure(identified)
    wait_s = reference_s + synthesis['seconds']
    baseline_after = python_loop_s()
    b = 0.5 * (baseline_before + baseline_after)
    print(
        f"the participant's wait from {STUDY_TRIALS} analysed reaches: {wait_s:.1f} s "
        f'= {wait_s / b:.1f} b (identification {reference_s:.1f} s, both syntheses side by '
        f'side in {synthesis["workers"]} processes {synthesis["seconds"]:.1f} s); b = {b:.2f} s, '
        f'the plain loop {baseline_before:.2f} s before and {baseline_after:.2f} s after'
    )


if __name__ == '__main__':
    main()
