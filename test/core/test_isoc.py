"""Synthetic recovery of the identification from Monte-Carlo trials.

See docs/science.md, 'Identification'.
"""

from dataclasses import replace

import numpy as np
import pytest

from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.core.human import solve_human
from hvroc_ros.core.isoc import (
    PARAMETER_NAMES,
    IdentificationSettings,
    identify,
    parameters_to_vector,
    trial_moments,
    vector_to_parameters,
)
from hvroc_ros.core.montecarlo import sample_human_trials
from test.core.reference import PAPER_SUBJECT

# The data must be able to tell: from 300 trials the sandwich standard error of Q_N[f] is 12-20 %
# and the mean of the noisier subject's data is itself 1.1 mm RMSE from the model mean (standard
# error 2.3 mm at the peak), so no estimator could be held to 25 % and 1 mm there. From 5000
# trials those are 4-9 % and 0.55 mm (docs/science.md, 'Identification').
N_TRIALS = 5000
# Perturbed start: every parameter x3 or /3, far enough that a local search alone would not do.
PERTURBATION = np.log10(3.0) * np.array([1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1])
# The identifiable parameters (R stands for R / Q_N[p], Q_N[p] being 1): the cost scale is fixed,
# and sigma_9's share of a 24 cm reach is too small to tell apart (docs/science.md,
# 'Identification').
IDENTIFIABLE = ('Q_N[v]', 'Q_N[f]', 'R', 'sigma_1', 'sigma_5', 'sigma_8')

SUBJECTS = {
    'paper': PAPER_SUBJECT,
    'noisy_soft_force': replace(
        PAPER_SUBJECT,
        sigma=2 * PAPER_SUBJECT.sigma,
        Q_N=PAPER_SUBJECT.Q_N * np.array([1, 1, 0.25, 1, 1]),
    ),
}


def _trials(subject, n_trials, seed):
    model = solve_human(subject)
    sampled = sample_human_trials(
        model.problem, model.solution.L, model.solution.K, n_trials, np.random.default_rng(seed)
    )
    return model, np.transpose(sampled.x[:, :3, :], (2, 0, 1))


@pytest.fixture(scope='module', params=sorted(SUBJECTS))
def recovery(request):
    truth = SUBJECTS[request.param]
    true_model, trials = _trials(truth, N_TRIALS, seed=5)
    start = vector_to_parameters(parameters_to_vector(truth) + PERTURBATION, truth)
    progress = []
    result = identify(trial_moments(trials), start, progress=progress.append)
    return truth, true_model, result, progress, trials


def test_identified_moments_match_the_true_model(recovery):
    _, true_model, result, _, _ = recovery
    identified = solve_human(result.subject).moments
    true_moments = true_model.moments
    mean_rmse = np.sqrt(np.mean((identified.mean[:, 0] - true_moments.mean[:, 0]) ** 2))
    assert mean_rmse < 1e-3, f'mean RMSE {1e3 * mean_rmse:.2f} mm'
    true_var = true_moments.cov[1:, 0, 0]
    relative = (identified.cov[1:, 0, 0] - true_var) / true_var
    assert np.sqrt(np.mean(relative**2)) < 0.15


def test_identifiable_parameters_are_recovered(recovery):
    truth, _, result, _, _ = recovery
    ratio = 10 ** (parameters_to_vector(result.subject) - parameters_to_vector(truth))
    for name in IDENTIFIABLE:
        value = ratio[PARAMETER_NAMES.index(name)]
        assert 0.75 <= value <= 1.25, f'{name}: identified / true = {value:.3f}'


def test_fit_report_and_progress(recovery):
    _, _, result, progress, trials = recovery
    assert [entry['step'] for entry in progress[:2]] == ['cost', 'noise']
    assert progress[-1]['step'] == 'trajectory'
    assert all(entry['seconds'] >= 0 for entry in progress)
    model = solve_human(result.subject).moments
    for index, name in enumerate(('p', 'v', 'f')):
        data_mean = trials[:, :, index].mean(axis=0)
        data_var = trials[:, 1:, index].var(axis=0, ddof=1)  # zero at the fixed start
        rmse = np.sqrt(np.mean((model.mean[:, index] - data_mean) ** 2))
        assert result.mean_rmse[name] == pytest.approx(rmse, rel=1e-3)
        relative = (model.cov[1:, index, index] - data_var) / data_var
        relative_rmse = np.sqrt(np.mean(relative**2))
        assert result.var_relative_rmse[name] == pytest.approx(relative_rmse, rel=1e-3)
    assert set(result.log10_standard_error) == set(PARAMETER_NAMES)
    # sigma_9 (state-dependent noise) is nearly unidentifiable for a 24 cm reach (4.3 item 3).
    assert 'sigma_9' in result.poorly_identifiable
    assert result.subject.Q_N[0] == 1.0 and result.subject.Q_N[3:].tolist() == [0.0, 0.0]


def test_too_few_trials_are_refused():
    _, trials = _trials(PAPER_SUBJECT, 4, seed=1)
    with pytest.raises(ParameterError, match='at least 5 trials, got 4'):
        trial_moments(trials)


def test_data_on_another_grid_is_refused():
    _, trials = _trials(replace(PAPER_SUBJECT, horizon=50), 10, seed=1)
    with pytest.raises(ParameterError, match='50 samples per trial, but the model horizon is 100'):
        identify(trial_moments(trials), PAPER_SUBJECT)


def test_the_last_step_taken_ahead_in_a_forked_process_gives_the_same_fit():
    # A short grid and few iterations, so that it runs in seconds; the second alternation does
    # not improve on the first, so the last step taken ahead from the first is the one used.
    truth = replace(PAPER_SUBJECT, horizon=40)
    _, trials = _trials(truth, 30, seed=3)
    start = vector_to_parameters(parameters_to_vector(truth) + PERTURBATION, truth)
    settings = IdentificationSettings(max_outer=4, global_points=4, local_iterations=5)
    here, ahead = (identify(trial_moments(trials), start, settings, workers=workers)
                   for workers in (1, 2))
    assert [entry['step'] for entry in ahead.history] == ['cost', 'noise'] * 2 + ['trajectory']
    np.testing.assert_array_equal(parameters_to_vector(ahead.subject),
                                  parameters_to_vector(here.subject))
    assert ahead.log10_standard_error == here.log10_standard_error
    assert (ahead.mean_rmse, ahead.var_relative_rmse) == (here.mean_rmse, here.var_relative_rmse)
    assert ahead.flat_directions == here.flat_directions
    assert ahead.evaluations == here.evaluations
