"""The batched paths of identification and synthesis against their direct counterparts.

Lockstep LQS batches, the trajectory likelihood's derivatives from one finite-difference batch,
the whitening of its covariances, the synthesis's stacked coupled moments, and the optimiser's
path on few trials.
"""

from dataclasses import replace

import numpy as np
import pytest

from hvroc_ros.core.automation import AutomationGains, automation_lqr, coupled_loop
from hvroc_ros.core.human import human_problem, solve_human
from hvroc_ros.core.hvroc import HvrocSettings, _Objective
from hvroc_ros.core.isoc import (
    _Model,
    _TrajectoryLikelihood,
    _whiten,
    identify,
    parameters_to_vector,
    trial_moments,
    vector_to_parameters,
)
from hvroc_ros.core.lqs import solve_lqs, solve_lqs_batch
from hvroc_ros.core.moments import propagate_moments
from hvroc_ros.core.montecarlo import sample_human_trials
from test.core.reference import PAPER_SUBJECT

PERTURBATION = np.log10(3.0) * np.array([1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1])


def _data(n_trials, seed):
    model = solve_human(PAPER_SUBJECT)
    sampled = sample_human_trials(
        model.problem, model.solution.L, model.solution.K, n_trials, np.random.default_rng(seed)
    )
    return trial_moments(np.transpose(sampled.x[:, :3, :], (2, 0, 1)))


def test_lockstep_runs_every_problem_as_long_as_the_slowest():
    problems = [
        human_problem(replace(PAPER_SUBJECT, sigma=PAPER_SUBJECT.sigma * scale, R=3.43e-9 * scale))
        for scale in (0.5, 1.0, 2.0, 4.0)
    ]
    alone = [solve_lqs(problem) for problem in problems]
    together = solve_lqs_batch(problems, lockstep=True)
    slowest = max(solution.iterations for solution in alone)
    assert len({solution.iterations for solution in alone}) > 1
    for single, batched in zip(alone, together, strict=True):
        assert batched.iterations == slowest
        assert batched.expected_cost == pytest.approx(single.expected_cost, rel=1e-12)
        np.testing.assert_allclose(batched.L, single.L, rtol=1e-6)


def test_likelihood_derivatives_equal_central_differences_of_its_values():
    data = _data(20, seed=3)
    theta = parameters_to_vector(PAPER_SUBJECT) + PERTURBATION / 3
    start = vector_to_parameters(theta, PAPER_SUBJECT)
    likelihood = _TrajectoryLikelihood(_Model(start, data.channels), data)
    value, gradient, information = likelihood.derivatives(theta)
    assert value == pytest.approx(likelihood(theta[np.newaxis])[0], abs=1e-3)
    step = 1e-3
    points = np.vstack([theta + step * np.eye(12), theta - step * np.eye(12)])
    values = likelihood(points)
    central = (values[:12] - values[12:]) / (2 * step)
    assert np.max(np.abs(gradient - central)) < 1e-3 * np.max(np.abs(central))
    np.testing.assert_allclose(information, information.T, rtol=1e-10, atol=1e-8)
    assert np.linalg.eigvalsh(information).min() > -1e-8 * np.abs(information).max()


def test_whitening_equals_the_explicit_inverse():
    rng = np.random.default_rng(4)
    root = rng.standard_normal((30, 40))
    factor = np.linalg.cholesky(root @ root.T / 40 + 0.1 * np.eye(30))
    halves = rng.standard_normal((3, 30, 30))
    matrices = halves + np.swapaxes(halves, -1, -2)
    inverse = np.linalg.inv(factor)
    expected = inverse @ matrices @ inverse.T
    np.testing.assert_allclose(_whiten(factor, matrices), expected, rtol=1e-10, atol=1e-12)


def test_stacked_synthesis_moments_equal_each_candidates_coupled_loop():
    model = solve_human(PAPER_SUBJECT)
    objective = _Objective(model, HvrocSettings(s=[1.0, 0.0, 1.0, 0.5]))
    weights = np.array([[3.0, -2.0, 5.0, 1.0], [6.0, 0.0, 9.0, 3.0], [-1.0, -6.0, 2.0, -4.0]])
    L_A = objective.gains(weights)
    mean, cov = objective.moments(L_A)
    for index, row in enumerate(10.0**weights):
        gains = automation_lqr(model.plant, row[:2], row[2:], model.problem.horizon)
        direct = propagate_moments(coupled_loop(
            model.plant, model.problem, model.solution.L, model.solution.K,
            AutomationGains(gains, objective.K_A, model.solution.L),
        ))
        scale = np.abs(direct.cov).max(axis=(1, 2))[:, np.newaxis, np.newaxis]
        np.testing.assert_allclose(mean[index], direct.mean, rtol=1e-10, atol=1e-12)
        assert np.all(np.abs(cov[index] - direct.cov) <= 1e-10 * scale)


@pytest.mark.slow
def test_few_trials_do_not_lengthen_the_optimisers_path():
    # The bench's start (every parameter x3 or /3) and trial counts; time follows the solves.
    start = vector_to_parameters(parameters_to_vector(PAPER_SUBJECT) + PERTURBATION, PAPER_SUBJECT)
    evaluations = {
        n_trials: identify(_data(n_trials, seed=n_trials), start).evaluations
        for n_trials in (17, 75)
    }
    assert evaluations[17] <= 1.5 * evaluations[75], evaluations
