"""Benchmark: identification wall time and recovery on 17, 100, 300 and 5000 trials.

Trials come from the simulated human with the paper's subject (seeded); the start is every
parameter x3 or /3. The baseline is one cold LQS solve timed in the same run, so the figure can be
read as "identification costs this many LQS solves". Run: .venv/bin/python bench/bench_identify.py
"""

import os
import time

import numpy as np

from hvroc_ros.core.human import human_problem, solve_human
from hvroc_ros.core.isoc import (
    PARAMETER_NAMES,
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


def main():
    truth = load_subject(config_file('subject_paper.yaml')).subject
    model = solve_human(truth)
    started = time.perf_counter()
    solve_lqs(human_problem(truth))
    solve_s = time.perf_counter() - started
    print(f'cores: {os.cpu_count()}; one cold LQS solve: {1e3 * solve_s:.1f} ms')
    start = vector_to_parameters(parameters_to_vector(truth) + PERTURBATION, truth)
    for n_trials in (17, 100, 300, 5000):
        sampled = sample_human_trials(
            model.problem, model.solution.L, model.solution.K, n_trials,
            np.random.default_rng(n_trials),
        )
        data = trial_moments(np.transpose(sampled.x[:, :3, :], (2, 0, 1)))
        started = time.perf_counter()
        result = identify(data, start)
        elapsed = time.perf_counter() - started
        identified = solve_human(result.subject).moments
        true_var = model.moments.cov[1:, 0, 0]
        mean_rmse = np.sqrt(np.mean((identified.mean[:, 0] - model.moments.mean[:, 0]) ** 2))
        var_rmse = np.sqrt(np.mean(((identified.cov[1:, 0, 0] - true_var) / true_var) ** 2))
        print(
            f'{n_trials:4d} trials: {elapsed:.1f} s ({elapsed / solve_s:.0f} cold solves), '
            f'{result.evaluations} model evaluations, {len(result.history)} steps; vs the true '
            f'model: mean RMSE {1e3 * mean_rmse:.2f} mm, variance relative RMSE {var_rmse:.3f}'
        )
        ratio = 10 ** (parameters_to_vector(result.subject) - parameters_to_vector(truth))
        se = result.log10_standard_error
        print('      identified / true (+- standard error): ' + ', '.join(
            f'{name} {ratio[PARAMETER_NAMES.index(name)]:.2f} (x/ {10 ** se[name]:.2f})'
            for name in IDENTIFIABLE
        ))


if __name__ == '__main__':
    main()
