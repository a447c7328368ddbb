"""Benchmark: one LQS solve (alone and batched), one moment propagation and the HVROC synthesis.

Each optimised routine runs against a plain per-step reference written here (explicit loops over
the noise channels, inverse matrices, the closed loop rebuilt every step), in the same run, so the
ratio is what the vectorised code buys on this machine. The batched solve's cost per problem is
the floor of a solve here: what the identification's and the synthesis's loops can reach at best.
The syntheses are timed one variant at a time and both side by side, as the study runs them
(the participant waits for these). The functions return their figures (bench/run_all.py collects
them); run alone, this script prints them. Run: .venv/bin/python bench/bench_core.py
"""

import statistics
import time

import numpy as np

from hvroc_ros.core.human import HumanModel, SubjectParameters, human_problem, solve_human
from hvroc_ros.core.hvroc import synthesize, synthesize_variants
from hvroc_ros.core.isoc import parameters_to_vector, vector_to_parameters
from hvroc_ros.core.lqs import LQSProblem, solve_lqs, solve_lqs_batch
from hvroc_ros.core.moments import human_loop, propagate_moments
from hvroc_ros.io.hvroc_config import load_hvroc_settings
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import load_subject

VARIANTS = ('high', 'low')


def reference_controller(p, K):
    n = p.A.shape[0]
    L = np.zeros((p.horizon - 1, 1, n))
    Sx, Se, s = p.Q[-1].copy(), np.zeros((n, n)), 0.0
    for t in reversed(range(p.horizon - 1)):
        s += np.trace(Sx @ p.Omega_xi) + np.trace(
            Se @ (p.Omega_xi + p.Omega_eta + K[t] @ p.Omega_omega @ K[t].T)
        )
        M = p.R + p.B.T @ Sx @ p.B
        for C_i in p.C:
            M = M + C_i.T @ (Sx + Se) @ C_i
        L[t] = np.linalg.inv(M) @ p.B.T @ Sx @ p.A
        state_noise = np.zeros((n, n))
        for D_j in p.D:
            state_noise = state_noise + D_j.T @ K[t].T @ Se @ K[t] @ D_j
        Se_new = p.A.T @ Sx @ p.B @ L[t] + (p.A - K[t] @ p.H).T @ Se @ (p.A - K[t] @ p.H)
        Sx = p.Q[t] + p.A.T @ Sx @ (p.A - p.B @ L[t]) + state_noise
        Se = Se_new
    cost = p.x0 @ Sx @ p.x0 + np.trace((Sx + Se) @ p.Sigma0) + s
    return L, cost


def reference_filter(p, L):
    n, k = p.A.shape[0], p.H.shape[0]
    K = np.zeros((p.horizon - 1, n, k))
    Se, Sxh, Sxe = p.Sigma0.copy(), np.outer(p.x0, p.x0), np.zeros((n, n))
    for t in range(p.horizon - 1):
        P = Se + Sxh + Sxe + Sxe.T
        innovation = p.H @ Se @ p.H.T + p.Omega_omega
        for D_j in p.D:
            innovation = innovation + D_j @ P @ D_j.T
        K[t] = p.A @ Se @ p.H.T @ np.linalg.inv(innovation)
        control_noise = np.zeros((n, n))
        for C_i in p.C:
            control_noise = control_noise + C_i @ L[t] @ Sxh @ L[t].T @ C_i.T
        AL, AK = p.A - p.B @ L[t], p.A - K[t] @ p.H
        Se_new = p.Omega_xi + p.Omega_eta + AK @ Se @ p.A.T + control_noise
        Sxh_new = (p.Omega_eta + K[t] @ p.H @ Se @ p.A.T + AL @ Sxh @ AL.T
                   + AL @ Sxe @ p.H.T @ K[t].T + K[t] @ p.H @ Sxe.T @ AL.T)
        Sxe = AL @ Sxe @ AK.T - p.Omega_eta
        Se, Sxh = Se_new, Sxh_new
    return K


def reference_solve(p, rtol=1e-12, max_iterations=100):
    K = reference_filter(p, np.zeros((p.horizon - 1, 1, p.A.shape[0])))
    previous = None
    for _ in range(max_iterations):
        L, cost = reference_controller(p, K)
        if previous is not None and abs(previous - cost) <= rtol * abs(cost):
            return L, K, cost
        previous = cost
        K = reference_filter(p, L)
    return L, K, cost


def reference_moments(p, L, K):
    n = p.A.shape[0]
    mean = [np.r_[p.x0, p.x0]]
    cov = [np.zeros((2 * n, 2 * n))]
    for t in range(p.horizon - 1):
        F = np.block([[p.A, -p.B @ L[t]], [K[t] @ p.H, p.A - p.B @ L[t] - K[t] @ p.H]])
        E = cov[-1] + np.outer(mean[-1], mean[-1])
        W = np.zeros((2 * n, 2 * n))
        W[:n, :n] = p.Omega_xi
        W[n:, n:] = K[t] @ p.Omega_omega @ K[t].T + p.Omega_eta
        for C_i in p.C:
            W[:n, :n] += C_i @ L[t] @ E[n:, n:] @ L[t].T @ C_i.T
        for D_j in p.D:
            W[n:, n:] += K[t] @ D_j @ E[:n, :n] @ D_j.T @ K[t].T
        mean.append(F @ mean[-1])
        cov.append(F @ cov[-1] @ F.T + W)
    return np.array(mean), np.array(cov)


def timed(function, repeats):
    samples = []
    for _ in range(repeats):
        started = time.perf_counter()
        result = function()
        samples.append(time.perf_counter() - started)
    return statistics.median(samples), result


def lqs_figures(subject: SubjectParameters, repeats: int = 20, reference_repeats: int = 5) -> dict:
    """Median seconds of one LQS solve of ``subject`` and of the plain reference, checked equal."""
    problem = human_problem(subject)
    solve_s, solution = timed(lambda: solve_lqs(problem), repeats)
    reference_s, (_, _, cost_ref) = timed(lambda: reference_solve(problem), reference_repeats)
    assert abs(cost_ref - solution.expected_cost) < 1e-9 * solution.expected_cost
    return {'solve_s': solve_s, 'iterations': solution.iterations, 'reference_s': reference_s}


def batch_problems(subject: SubjectParameters, size: int) -> list[LQSProblem]:
    """``size`` problems around ``subject``: every log10 parameter moved by up to 0.1 decade, as
    the candidates of one identification step are (seeded)."""
    theta = parameters_to_vector(subject)
    rng = np.random.default_rng(0)
    return [
        human_problem(vector_to_parameters(theta + rng.uniform(-0.1, 0.1, theta.size), subject))
        for _ in range(size)
    ]


def batched_solve_s(subject: SubjectParameters, size: int, repeats: int = 3) -> float:
    """Median seconds per problem of one ``solve_lqs_batch`` call on ``size`` problems."""
    problems = batch_problems(subject, size)
    seconds, _ = timed(lambda: solve_lqs_batch(problems), repeats)
    return seconds / size


def moments_figures(subject: SubjectParameters) -> dict:
    """Median seconds of one moment propagation (and its loop build) and of the reference."""
    problem = human_problem(subject)
    solution = solve_lqs(problem)
    loop = human_loop(problem, solution.L, solution.K)
    moments_s, moments = timed(lambda: propagate_moments(loop), 50)
    build_s, _ = timed(lambda: human_loop(problem, solution.L, solution.K), 50)
    reference_s, (_, cov_ref) = timed(
        lambda: reference_moments(problem, solution.L, solution.K), 20
    )
    assert np.allclose(cov_ref, moments.cov, rtol=1e-9, atol=1e-18)
    return {'moments_s': moments_s, 'build_s': build_s, 'reference_s': reference_s}


def synthesis_figure(model: HumanModel, variant: str) -> dict:
    """Seconds and evaluations of one HVROC synthesis with the shipped settings of ``variant``."""
    settings = load_hvroc_settings(config_file('hvroc.yaml'), variant)
    started = time.perf_counter()
    result = synthesize(model, settings)
    return {
        'seconds': time.perf_counter() - started,
        'evaluations': result.evaluations,
        'workers': settings.workers,
    }


def wait_synthesis_figure(model: HumanModel, workers: int = 2) -> dict:
    """Seconds of both variants' syntheses as the study runs them: side by side in ``workers``
    processes (``synthesize_variants``), with the shipped settings."""
    settings = {variant: load_hvroc_settings(config_file('hvroc.yaml'), variant)
                for variant in VARIANTS}
    started = time.perf_counter()
    results = synthesize_variants(model, settings, workers=workers)
    return {
        'seconds': time.perf_counter() - started,
        'evaluations': {variant: result.evaluations for variant, result in results.items()},
        'workers': workers,
    }


def main():
    subject = load_subject(config_file('subject_paper.yaml')).subject
    lqs = lqs_figures(subject)
    print(f'LQS solve (N=100, {lqs["iterations"]} iterations): {1e3 * lqs["solve_s"]:.1f} ms; '
          f'plain reference {1e3 * lqs["reference_s"]:.1f} ms; '
          f'speed-up {lqs["reference_s"] / lqs["solve_s"]:.2f}x')
    for size in (20, 100):
        print(f'LQS solve in a batch of {size}: '
              f'{1e3 * batched_solve_s(subject, size):.1f} ms per problem')
    moments = moments_figures(subject)
    total_s, reference_s = moments['moments_s'] + moments['build_s'], moments['reference_s']
    print(f'moment propagation (N=100, z of 10): {1e3 * total_s:.2f} ms '
          f'(loop build {1e3 * moments["build_s"]:.2f} ms); plain reference '
          f'{1e3 * reference_s:.2f} ms; speed-up {reference_s / total_s:.2f}x')
    model = solve_human(subject)
    for variant in VARIANTS:
        figure = synthesis_figure(model, variant)
        print(f'HVROC synthesis {variant}: {figure["seconds"]:.1f} s, {figure["evaluations"]} '
              f'evaluations, {1e3 * figure["seconds"] / figure["evaluations"]:.2f} ms each '
              f'(workers={figure["workers"]})')
    together = wait_synthesis_figure(model)
    print(f'HVROC synthesis of both variants side by side ({together["workers"]} processes): '
          f'{together["seconds"]:.1f} s')


if __name__ == '__main__':
    main()
