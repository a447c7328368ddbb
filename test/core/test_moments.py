"""Exact moments across time against a hand recursion and against Monte Carlo."""

import numpy as np

from hvroc_ros.core.lqs import solve_lqs
from hvroc_ros.core.moments import (
    LinearStochasticSystem,
    cross_covariance_batch,
    human_loop,
    propagate_moments_batch,
)
from hvroc_ros.core.montecarlo import sample_human_trials
from test.core.reference import subject_problem


def test_cross_covariance_of_a_scalar_system_with_multiplicative_noise():
    # z' = a z + eps b z + w: P' = a^2 P + b^2 (P + m^2) + q and Cov(z_t, z_s) = a^(t-s) P_s.
    a, b, q, m0, steps = 0.9, 0.3, 0.04, 2.0, 12
    system = LinearStochasticSystem(
        F=np.full((steps - 1, 1, 1), a),
        M=np.full((steps - 1, 1, 1, 1), b),
        W=np.full((steps - 1, 1, 1), q),
        mean0=np.array([m0]),
        cov0=np.zeros((1, 1)),
    )
    m, P = m0, 0.0
    variance = []
    for _ in range(steps):
        variance.append(P)
        m, P = a * m, a**2 * P + b**2 * (P + m**2) + q
    t, s = np.meshgrid(np.arange(steps), np.arange(steps), indexing='ij')
    expected = a ** np.abs(t - s) * np.array(variance)[np.minimum(t, s)]
    moments = propagate_moments_batch([system])
    found = cross_covariance_batch([system], moments, [0])[0, :, 0, :, 0]
    np.testing.assert_allclose(found, expected, rtol=1e-12, atol=1e-15)


def test_cross_covariance_agrees_with_monte_carlo():
    problem = subject_problem(100)
    solution = solve_lqs(problem)
    system = human_loop(problem, solution.L, solution.K)
    moments = propagate_moments_batch([system])
    exact = cross_covariance_batch([system], moments, [0, 1, 2])[0]
    n_trials = 20_000
    trials = sample_human_trials(
        problem, solution.L, solution.K, n_trials, np.random.default_rng(11)
    )
    times = [10, 30, 55, 80, 99]
    samples = trials.x[times][:, :3].reshape(len(times) * 3, n_trials)
    sample_cov = np.cov(samples)
    expected = exact[np.ix_(times, range(3), times, range(3))].reshape(len(times) * 3, -1)
    # Compare correlations: their standard error is below (1 - rho^2) / sqrt(n) = 0.007.
    def correlation(cov):
        scale = np.sqrt(np.diag(cov))
        return cov / np.outer(scale, scale)

    difference = np.abs(correlation(sample_cov) - correlation(expected))
    assert difference.max() < 0.035, f'largest correlation difference {difference.max():.3f}'
    np.testing.assert_allclose(np.diag(sample_cov), np.diag(expected), rtol=0.05)
