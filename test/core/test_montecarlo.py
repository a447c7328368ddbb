import numpy as np

from hvroc_ros.core.lqs import solve_lqs
from hvroc_ros.core.moments import human_loop, propagate_moments
from hvroc_ros.core.montecarlo import sample_human_trials
from test.core.reference import subject_problem

N_TRIALS = 20_000


def test_monte_carlo_agrees_with_exact_moments():
    problem = subject_problem(100)
    solution = solve_lqs(problem)
    exact = propagate_moments(human_loop(problem, solution.L, solution.K))
    rng = np.random.default_rng(7)
    trials = sample_human_trials(problem, solution.L, solution.K, N_TRIALS, rng)
    for index, name in enumerate(('p', 'v', 'f')):
        samples = trials.x[1:, index]
        variance = exact.cov[1:, index, index]
        standard_error = np.sqrt(variance / N_TRIALS)
        z = np.abs(samples.mean(axis=1) - exact.mean[1:, index]) / standard_error
        assert z.max() < 4.5, f'{name}: mean off by {z.max():.2f} standard errors'
        # The variance estimate's relative SE is about sqrt(2 / n) = 1 %; allow 5 %.
        ratio = samples.var(axis=1, ddof=1) / variance
        assert np.max(np.abs(ratio - 1)) < 0.05, f'{name}: variance ratio {ratio.min():.3f}'


def test_same_seed_same_trials_and_other_seed_differs():
    problem = subject_problem(50)
    solution = solve_lqs(problem)
    first = sample_human_trials(problem, solution.L, solution.K, 10, np.random.default_rng(3))
    again = sample_human_trials(problem, solution.L, solution.K, 10, np.random.default_rng(3))
    other = sample_human_trials(problem, solution.L, solution.K, 10, np.random.default_rng(4))
    np.testing.assert_array_equal(first.x, again.x)
    assert not np.allclose(first.x[-1], other.x[-1])
