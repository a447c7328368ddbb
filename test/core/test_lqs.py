import numpy as np
import pytest
import scipy.linalg

from hvroc_ros.core.exceptions import ConvergenceError, DimensionError, ParameterError
from hvroc_ros.core.lqs import LQSProblem, solve_lqs
from hvroc_ros.core.moments import expected_cost, human_loop, propagate_moments
from test.core.reference import (
    SUBJECT_N100,
    SUBJECT_TABLE,
    TODOROV,
    printed_tolerance,
    subject_problem,
    todorov_problem,
)


def test_todorov_example_matches_reference_cost_and_iterations():
    solution = solve_lqs(todorov_problem(), rtol=0.0, atol=1e-15)
    assert solution.expected_cost == pytest.approx(TODOROV['expected_cost'], rel=1e-6)
    assert solution.iterations == TODOROV['iterations']
    np.testing.assert_allclose(solution.cost_history[:3], TODOROV['first_costs'], rtol=1e-5)
    assert np.all(np.diff(solution.cost_history) <= 1e-18), 'cost must not increase'


def test_todorov_example_moments():
    problem = todorov_problem()
    solution = solve_lqs(problem, rtol=0.0, atol=1e-15)
    moments = propagate_moments(human_loop(problem, solution.L, solution.K))
    assert moments.mean[-1, 0] == pytest.approx(TODOROV['terminal_mean_p'], abs=5e-6)
    assert np.sqrt(moments.cov[-1, 0, 0]) == pytest.approx(TODOROV['terminal_sd_p'], abs=5e-7)
    velocity = moments.mean[:, 1]
    assert velocity.max() == pytest.approx(TODOROV['peak_mean_v'], abs=5e-4)
    assert int(velocity.argmax()) == TODOROV['peak_mean_v_sample']


def test_gain_shapes_follow_the_sample_convention():
    problem = subject_problem(100)
    solution = solve_lqs(problem)
    assert solution.L.shape == (99, 1, 5)
    assert solution.K.shape == (99, 5, 3)


@pytest.mark.parametrize('horizon', sorted(SUBJECT_TABLE))
def test_subject_reference_table(horizon):
    row = SUBJECT_TABLE[horizon]
    problem = subject_problem(horizon)
    solution = solve_lqs(problem)
    moments = propagate_moments(human_loop(problem, solution.L, solution.K))
    sd_cm = 100 * np.sqrt(moments.cov[:, 0, 0])

    def close(found, key):
        printed = row[key]
        tolerance = max(1e-4 * abs(float(printed)), printed_tolerance(printed))
        assert abs(found - float(printed)) <= tolerance, (
            f'N={horizon} {key}: expected {printed}, found {found:.6g}'
        )

    close(solution.expected_cost, 'E_J')
    close(moments.mean[-1, 0], 'E_pN')
    close(sd_cm[-1], 'sd_pN_cm')
    close(sd_cm.max(), 'max_sd_cm')
    close(sd_cm[horizon // 2], 'sd_mid_cm')
    close(moments.mean[:, 1].max(), 'peak_Ev')
    assert int(sd_cm.argmax()) == row['max_sd_sample']


def test_subject_n100_variances_and_end_error():
    problem = subject_problem(100)
    solution = solve_lqs(problem)
    moments = propagate_moments(human_loop(problem, solution.L, solution.K))
    assert moments.cov[50, 0, 0] == pytest.approx(SUBJECT_N100['var_p_mid'], rel=1e-4)
    assert moments.cov[-1, 0, 0] == pytest.approx(SUBJECT_N100['var_p_end'], rel=1e-4)
    end_error = abs(moments.mean[-1, 0] - problem.x0[4])
    assert end_error == pytest.approx(SUBJECT_N100['end_error'], rel=1e-4)
    second = moments.second_moment()[:-1, 5:, 5:]
    effort = np.einsum('tma,tmb,tba->', solution.L, solution.L, second)
    assert effort == pytest.approx(SUBJECT_N100['sum_E_uH2'], rel=1e-3)
    for sample, sd in SUBJECT_N100['sd_cm_at'].items():
        assert 100 * np.sqrt(moments.cov[sample, 0, 0]) == pytest.approx(sd, abs=0.005)
    # The mid-movement variance peak: larger at N/2 than at 0.75 N.
    assert moments.cov[50, 0, 0] > moments.cov[75, 0, 0]


@pytest.mark.parametrize('problem_factory', [todorov_problem, subject_problem])
def test_cost_from_moments_equals_solver_cost(problem_factory):
    problem = problem_factory()
    solution = solve_lqs(problem)
    moments = propagate_moments(human_loop(problem, solution.L, solution.K))
    assert expected_cost(problem, solution.L, moments) == pytest.approx(
        solution.expected_cost, rel=1e-9
    )


def test_estimator_is_unbiased_in_the_human_alone_loop():
    problem = subject_problem(100)
    solution = solve_lqs(problem)
    mean = propagate_moments(human_loop(problem, solution.L, solution.K)).mean
    assert np.max(np.abs(mean[:, :5] - mean[:, 5:])) < 1e-10


def test_literal_diagonal_terminal_cost_makes_the_human_stand_still():
    from hvroc_ros.core.human import human_problem
    from test.core.reference import PAPER_SUBJECT

    literal = human_problem(PAPER_SUBJECT, literal_terminal_cost=True)
    solution = solve_lqs(literal)
    mean = propagate_moments(human_loop(literal, solution.L, solution.K)).mean
    assert np.max(np.abs(mean[:, 0])) < 1e-9
    error_coordinates = subject_problem(100)
    solution = solve_lqs(error_coordinates)
    mean = propagate_moments(human_loop(error_coordinates, solution.L, solution.K)).mean
    assert 0.22 <= mean[-1, 0] <= 0.24


def test_cost_scaling_leaves_gains_and_moments_unchanged():
    problem = subject_problem(100)
    base = solve_lqs(problem)
    scaled = solve_lqs(problem.scaled_cost(1e3))
    np.testing.assert_allclose(scaled.L, base.L, rtol=1e-8)
    np.testing.assert_allclose(scaled.K, base.K, rtol=1e-8, atol=1e-14)
    assert scaled.expected_cost == pytest.approx(1e3 * base.expected_cost, rel=1e-9)
    base_cov = propagate_moments(human_loop(problem, base.L, base.K)).cov
    scaled_cov = propagate_moments(human_loop(problem, scaled.L, scaled.K)).cov
    np.testing.assert_allclose(scaled_cov, base_cov, rtol=1e-7, atol=1e-16)


def _lqg_problem(horizon: int, running_cost: bool) -> LQSProblem:
    todorov = todorov_problem()
    Q = np.zeros((horizon, 5, 5))
    Q[-1] = todorov.Q[-1]
    if running_cost:
        # No weight on p_ref, so the stationary problem on (p, v, f, g) is stabilisable.
        Q[:] = np.diag([1.0, 0.04, 4e-4, 1e-3, 0.0])
    return LQSProblem(
        A=todorov.A, B=todorov.B, H=todorov.H, C=np.zeros((0, 5, 1)), D=np.zeros((0, 3, 5)),
        Q=Q, R=todorov.R, Omega_xi=np.diag([1e-6, 1e-5, 1e-3, 1e-3, 0.0]),
        Omega_omega=todorov.Omega_omega, Omega_eta=np.zeros((5, 5)), x0=todorov.x0,
        Sigma0=np.diag([1e-4, 1e-4, 1e-4, 1e-4, 0.0]),
    )


def test_without_multiplicative_noise_gains_are_lqr_and_kalman():
    problem = _lqg_problem(30, running_cost=False)
    solution = solve_lqs(problem, rtol=0.0, atol=1e-18)
    # The controller no longer depends on the filter: the second pass already agrees.
    assert solution.iterations == 2
    A, B, H, R = problem.A, problem.B, problem.H, problem.R
    # Independent finite-horizon Riccati recursion (textbook form).
    S = problem.Q[-1]
    for t in range(28, -1, -1):
        gain = np.linalg.inv(R + B.T @ S @ B) @ B.T @ S @ A
        np.testing.assert_allclose(solution.L[t], gain, rtol=1e-9, atol=1e-9)
        S = problem.Q[t] + A.T @ S @ A - A.T @ S @ B @ gain
    # Independent Kalman predictor recursion.
    P = problem.Sigma0
    for t in range(29):
        gain = A @ P @ H.T @ np.linalg.inv(H @ P @ H.T + problem.Omega_omega)
        np.testing.assert_allclose(solution.K[t], gain, rtol=1e-9, atol=1e-12)
        P = A @ P @ A.T - gain @ H @ P @ A.T + problem.Omega_xi


def test_long_horizon_gains_approach_scipy_stationary_solutions():
    problem = _lqg_problem(400, running_cost=True)
    solution = solve_lqs(problem)
    # p_ref is neither weighted nor observed, and noise-free: compare on (p, v, f, g).
    A_obs, B_obs, H_obs, R = problem.A[:4, :4], problem.B[:4], problem.H[:, :4], problem.R
    S = scipy.linalg.solve_discrete_are(A_obs, B_obs, problem.Q[0][:4, :4], R)
    lqr = np.linalg.solve(R + B_obs.T @ S @ B_obs, B_obs.T @ S @ A_obs)
    np.testing.assert_allclose(solution.L[0][:, :4], lqr, rtol=1e-6)
    P = scipy.linalg.solve_discrete_are(
        A_obs.T, H_obs.T, problem.Omega_xi[:4, :4], problem.Omega_omega
    )
    kalman = A_obs @ P @ H_obs.T @ np.linalg.inv(H_obs @ P @ H_obs.T + problem.Omega_omega)
    np.testing.assert_allclose(solution.K[-1][:4], kalman, rtol=1e-6, atol=1e-10)


def test_bad_shapes_and_values_are_refused_with_the_name():
    problem = todorov_problem()
    with pytest.raises(DimensionError, match=r'R: expected shape \(1, 1\)'):
        LQSProblem(**{**problem.__dict__, 'R': np.eye(2)})
    with pytest.raises(DimensionError, match=r'C: expected shape \(\*, 5, 1\)'):
        LQSProblem(**{**problem.__dict__, 'C': np.zeros((1, 4, 1))})
    with pytest.raises(ParameterError, match='Omega_omega: must be positive semidefinite'):
        LQSProblem(**{**problem.__dict__, 'Omega_omega': -np.eye(3)})
    with pytest.raises(ParameterError, match='x0: contains NaN'):
        LQSProblem(**{**problem.__dict__, 'x0': np.full(5, np.nan)})


def test_iteration_cap_raises():
    with pytest.raises(ConvergenceError, match='did not converge in 2 iterations'):
        solve_lqs(subject_problem(100), rtol=0.0, max_iterations=2)


def test_batch_solve_equals_single_solves():
    from dataclasses import replace

    from hvroc_ros.core.human import human_problem
    from hvroc_ros.core.lqs import solve_lqs_batch
    from test.core.reference import PAPER_SUBJECT

    problems = [
        human_problem(replace(PAPER_SUBJECT, sigma=PAPER_SUBJECT.sigma * scale, R=3.43e-9 * scale))
        for scale in (0.5, 1.0, 2.0, 4.0)
    ]
    batch = solve_lqs_batch(problems)
    for problem, together in zip(problems, batch, strict=True):
        alone = solve_lqs(problem)
        assert together.iterations == alone.iterations
        assert together.expected_cost == pytest.approx(alone.expected_cost, rel=1e-12)
        np.testing.assert_allclose(together.L, alone.L, rtol=1e-10)
        np.testing.assert_allclose(together.K, alone.K, rtol=1e-10, atol=1e-15)
    assert len({solution.iterations for solution in batch}) > 1, 'stopping must be per problem'


def test_batch_refuses_mixed_structures():
    from hvroc_ros.core.lqs import solve_lqs_batch

    with pytest.raises(DimensionError, match=r'problems\[1\]\.Q: shape \(50, 5, 5\) differs'):
        solve_lqs_batch([subject_problem(100), subject_problem(50)])
