"""Inverse stochastic optimal control of the LQS human: bi-level identification from trials.

A reconstruction of Karg et al.'s bi-level scheme (algorithms.md section 4.2). The lower level is
the LQS solve and the exact moments; the upper level alternates a cost step (match the mean
trajectories) and a noise step (match the variance trajectories, relative residuals), each in log10
space inside a box, each started from the best of a quasi-random batch around the current estimate
(the global start) and refined by L-BFGS-B with batched finite-difference gradients.

Parameters identified (12, in this order): log10 of Q_N[v], Q_N[f], R (cost; Q_N[p - p_ref] is
fixed to 1, Q_N[g] and Q_N[p_ref] to 0) and of sigma_1..sigma_9 (noise).
"""

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.optimize
import scipy.stats

from hvroc_ros.core._validate import as_array
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.core.human import SubjectParameters, human_problem
from hvroc_ros.core.lqs import solve_lqs_batch
from hvroc_ros.core.moments import human_loop, propagate_moments_batch
from hvroc_ros.core.plant import STATE_NAMES, build_plant

PARAMETER_NAMES = (
    'Q_N[v]', 'Q_N[f]', 'R',
    'sigma_1', 'sigma_2', 'sigma_3', 'sigma_4', 'sigma_5', 'sigma_6', 'sigma_7', 'sigma_8',
    'sigma_9',
)  # fmt: skip
COST = slice(0, 3)
NOISE = slice(3, 12)
MIN_TRIALS = 5


@dataclass(frozen=True)
class TrialMoments:
    """Sample mean and variance of recorded trials on the model grid.

    Attributes
    ----------
    mean, var : (N, c) ndarray
        Per sample and channel (ddof = 1 variance).
    n_trials : int
    channels : tuple of str
        State names of the columns, from 'p', 'v', 'f'.
    """

    mean: np.ndarray
    var: np.ndarray
    n_trials: int
    channels: tuple[str, ...] = ('p', 'v', 'f')


def trial_moments(
    trials: np.ndarray, channels: tuple[str, ...] = ('p', 'v', 'f')
) -> TrialMoments:
    """Sample moments of trials (M, N, c), each re-referenced to its own start.

    Raises
    ------
    ParameterError
        With fewer than ``MIN_TRIALS`` trials or non-finite samples.
    """
    data = as_array(trials, (None, None, len(channels)), 'trials')
    if data.shape[0] < MIN_TRIALS:
        raise ParameterError(
            f'trials: identification needs at least {MIN_TRIALS} trials, got {data.shape[0]}'
        )
    return TrialMoments(data.mean(axis=0), data.var(axis=0, ddof=1), data.shape[0], channels)


@dataclass(frozen=True)
class IdentificationSettings:
    """Upper-level settings.

    Attributes
    ----------
    max_outer : int
        Cost/noise alternations at most.
    tol : float
        Stop when both objectives change by less than this, relatively, in one alternation.
    box_decades : float
        Half-width of the search box around the start, in decades per parameter.
    global_points : int
        Quasi-random (Sobol) points of each step's global start.
    global_decades : float
        Half-width of the global start's box around the current estimate, in decades.
    local_iterations : int
        L-BFGS-B iterations per step at most.
    seed : int
    """

    max_outer: int = 5
    tol: float = 1e-3
    box_decades: float = 1.5
    global_points: int = 16
    global_decades: float = 0.5
    local_iterations: int = 60
    seed: int = 0


@dataclass(frozen=True)
class IdentificationResult:
    """Result of :func:`identify`.

    Attributes
    ----------
    subject : SubjectParameters
        The identified model, on the grid of the start.
    mean_rmse : dict
        RMSE of the model mean against the data mean per channel, SI units.
    var_relative_rmse : dict
        RMSE of (model var - data var) / data var per channel (samples with data var > 0).
    poorly_identifiable : list of str
        Parameters whose log10 standard error (Gauss-Newton, from the data's sampling noise)
        exceeds log10(1.25), i.e. worse than +-25 %.
    log10_standard_error : dict
        Those standard errors per parameter.
    flat_directions : list of dict
        Eigenvectors of the Gauss-Newton Hessian with eigenvalue below 1e-6 of the largest:
        ``{'eigenvalue': ..., 'loadings': {name: weight}}``.
    history : list of dict
        One entry per step: outer, step ('cost', 'noise', 'joint'), objective, seconds.
    evaluations : int
        Model evaluations (LQS solves).
    """

    subject: SubjectParameters
    mean_rmse: dict[str, float]
    var_relative_rmse: dict[str, float]
    poorly_identifiable: list[str]
    log10_standard_error: dict[str, float]
    flat_directions: list[dict]
    history: list[dict] = field(repr=False)
    evaluations: int = 0


def parameters_to_vector(subject: SubjectParameters) -> np.ndarray:
    """Return the 12 log10 parameters of a subject (see the module docstring)."""
    values = np.r_[subject.Q_N[1], subject.Q_N[2], subject.R, subject.sigma]
    if np.any(values <= 0):
        bad = [name for name, value in zip(PARAMETER_NAMES, values, strict=True) if value <= 0]
        raise ParameterError(f'start: parameters must be > 0 to be identified in log space: {bad}')
    return np.log10(values)


def vector_to_parameters(theta: np.ndarray, template: SubjectParameters) -> SubjectParameters:
    """Return ``template`` with the 12 log10 parameters ``theta`` applied."""
    values = 10.0 ** np.asarray(theta, dtype=float)
    Q_N = np.array([1.0, values[0], values[1], 0.0, 0.0])
    return replace(template, Q_N=Q_N, R=float(values[2]), sigma=values[3:])


class _Model:
    """Batched lower level: log10 parameters -> model mean and variance of the data channels."""

    def __init__(self, template: SubjectParameters, channels: tuple[str, ...]) -> None:
        self.template = template
        self.plant = build_plant(template.plant)
        self.columns = [STATE_NAMES.index(name) for name in channels]
        self.evaluations = 0
        self._warm_filter: np.ndarray | None = None

    def __call__(self, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return mean, var (b, N, c) for log10 parameter rows thetas (b, 12)."""
        problems = [
            human_problem(vector_to_parameters(theta, self.template), self.plant)
            for theta in np.atleast_2d(thetas)
        ]
        # Far from the optimum some problems settle slowly; their last iterate is good enough to
        # steer the search, and the final model is re-solved at the solver's default tolerance.
        solutions = solve_lqs_batch(
            problems,
            rtol=1e-10,
            max_iterations=60,
            raise_on_failure=False,
            initial_filter=self._warm_filter,
        )
        self._warm_filter = solutions[0].K
        self.evaluations += len(problems)
        systems = [
            human_loop(problem, solution.L, solution.K)
            for problem, solution in zip(problems, solutions, strict=True)
        ]
        moments = propagate_moments_batch(systems)
        mean = np.stack([m.mean[:, self.columns] for m in moments])
        var = np.stack([m.cov[:, self.columns, self.columns] for m in moments])
        return mean, var


def _mean_objective(mean: np.ndarray, data: TrialMoments) -> np.ndarray:
    """Mean-matching objective (b,): squared error per sample, each channel scaled to its range."""
    scale = np.max(np.abs(data.mean), axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    return np.mean(((mean - data.mean) / scale) ** 2, axis=(1, 2))


def _var_objective(var: np.ndarray, data: TrialMoments) -> np.ndarray:
    """Variance-matching objective (b,): mean squared relative error where the data var > 0."""
    valid = data.var > 0
    relative = (var[:, valid] - data.var[valid]) / data.var[valid]
    return np.mean(relative**2, axis=1)


def _scaled_residuals(mean: np.ndarray, var: np.ndarray, data: TrialMoments) -> np.ndarray:
    """Residuals (b, r) scaled to unit sampling variance, on samples with data var > 0.

    Mean residuals are divided by the standard error of the sample mean, variance residuals by
    that of the sample variance, var * sqrt(2 / (M - 1)) (Gaussian data).
    """
    valid = data.var > 0
    mean_se = np.sqrt(data.var[valid] / data.n_trials)
    var_se = data.var[valid] * np.sqrt(2.0 / (data.n_trials - 1))
    return np.hstack([
        (mean[:, valid] - data.mean[valid]) / mean_se,
        (var[:, valid] - data.var[valid]) / var_se,
    ])


def _minimise_step(
    objective: Callable[[np.ndarray], np.ndarray],
    theta: np.ndarray,
    active: slice,
    bounds: np.ndarray,
    settings: IdentificationSettings,
    rng_seed: int,
    global_points: int,
) -> np.ndarray:
    """Minimise a batched objective over the ``active`` block of theta; the rest stays fixed."""
    low, high = bounds[active, 0], bounds[active, 1]
    start = theta[active]

    def full(block: np.ndarray) -> np.ndarray:
        rows = np.repeat(theta[np.newaxis], block.shape[0], axis=0)
        rows[:, active] = block
        return rows

    candidates = start[np.newaxis]
    if global_points:
        sampler = scipy.stats.qmc.Sobol(d=start.size, scramble=True, seed=rng_seed)
        unit = sampler.random(global_points)
        spread = np.clip(start + (2 * unit - 1) * settings.global_decades, low, high)
        candidates = np.vstack([candidates, spread])
    values = objective(full(candidates))
    best = candidates[int(np.argmin(values))]
    step = 1e-5

    def value_and_gradient(block: np.ndarray) -> tuple[float, np.ndarray]:
        # One batch: the point and a forward step along every active parameter.
        points = np.vstack([block, block + step * np.eye(block.size)])
        values = objective(full(points))
        return float(values[0]), (values[1:] - values[0]) / step

    result = scipy.optimize.minimize(
        value_and_gradient,
        best,
        jac=True,
        method='L-BFGS-B',
        bounds=list(zip(low, high, strict=True)),
        options={'maxiter': settings.local_iterations},
    )
    refined = theta.copy()
    refined[active] = result.x if result.fun <= values.min() else best
    return refined


def _identifiability(
    model: _Model, theta: np.ndarray, data: TrialMoments
) -> tuple[dict[str, float], list[dict]]:
    """Gauss-Newton standard errors of the log10 parameters and the flat directions.

    From the Jacobian of :func:`_scaled_residuals`, so the errors are those the data's sampling
    noise implies.
    """
    step = 1e-4
    points = np.vstack([theta, theta + step * np.eye(theta.size)])
    residuals = _scaled_residuals(*model(points), data)
    jacobian = (residuals[1:] - residuals[0]).T / step  # (n_residuals, 12)
    hessian = jacobian.T @ jacobian
    eigenvalues, eigenvectors = np.linalg.eigh(hessian)
    # Not pinv: dropping the flat directions would hide how uncertain the parameters in them are.
    floored = np.maximum(eigenvalues, 1e-15 * eigenvalues[-1])
    covariance = (eigenvectors / floored) @ eigenvectors.T
    standard_error = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    flat = [
        {
            'eigenvalue': float(eigenvalues[i]),
            'loadings': {
                name: round(float(weight), 3)
                for name, weight in zip(PARAMETER_NAMES, eigenvectors[:, i], strict=True)
                if abs(weight) > 0.2
            },
        }
        for i in range(theta.size)
        if eigenvalues[i] < 1e-6 * eigenvalues[-1]
    ]
    return dict(zip(PARAMETER_NAMES, standard_error.tolist(), strict=True)), flat


def identify(
    data: TrialMoments,
    start: SubjectParameters,
    settings: IdentificationSettings | None = None,
    progress: Callable[[dict], None] | None = None,
) -> IdentificationResult:
    """Identify cost and noise parameters from trial moments by alternating cost and noise steps.

    Parameters
    ----------
    data : TrialMoments
        On the grid of ``start`` (N = start.horizon samples of dt = start.dt).
    start : SubjectParameters
        Initial guess; also fixes the plant, grid and reach.
    settings : IdentificationSettings, optional
    progress : callable, optional
        Called after every step with the history entry (outer, step, objective, seconds).

    Returns
    -------
    IdentificationResult

    Raises
    ------
    ParameterError
        If the data does not match the start's horizon, or a start parameter is not > 0.
    """
    settings = settings or IdentificationSettings()
    if data.mean.shape[0] != start.horizon:
        raise ParameterError(
            f'data: {data.mean.shape[0]} samples per trial, but the model horizon is '
            f'{start.horizon}'
        )
    model = _Model(start, data.channels)
    theta = parameters_to_vector(start)
    bounds = np.column_stack([theta - settings.box_decades, theta + settings.box_decades])

    def mean_objective(thetas: np.ndarray) -> np.ndarray:
        return _mean_objective(model(thetas)[0], data)

    def var_objective(thetas: np.ndarray) -> np.ndarray:
        return _var_objective(model(thetas)[1], data)

    def joint_objective(thetas: np.ndarray) -> np.ndarray:
        return np.mean(_scaled_residuals(*model(thetas), data) ** 2, axis=1)

    history: list[dict] = []
    started = time.perf_counter()

    def record(outer: int, step: str, objective: Callable, theta: np.ndarray) -> None:
        entry = {
            'outer': outer,
            'step': step,
            'objective': float(objective(theta[np.newaxis])[0]),
            'seconds': time.perf_counter() - started,
        }
        history.append(entry)
        if progress is not None:
            progress(entry)
    previous = (np.inf, np.inf)
    for outer in range(settings.max_outer):
        steps = (('cost', mean_objective, COST), ('noise', var_objective, NOISE))
        for name, objective, block in steps:
            theta = _minimise_step(
                objective, theta, block, bounds, settings, settings.seed + outer,
                settings.global_points,
            )
            record(outer + 1, name, objective, theta)
        current = (history[-2]['objective'], history[-1]['objective'])
        changes = [
            abs(a - b) / max(abs(b), 1e-300) for a, b in zip(previous, current, strict=True)
        ]
        previous = current
        if max(changes) < settings.tol:
            break
    # The alternation matches means and variances apart; a last joint step on the residuals
    # scaled by their sampling noise weighs them as the data supports.
    theta = _minimise_step(
        joint_objective, theta, slice(0, theta.size), bounds, settings, settings.seed, 0
    )
    record(len(history) // 2, 'joint', joint_objective, theta)
    mean, var = model(theta[np.newaxis])
    valid = data.var > 0
    mean_rmse = np.sqrt(np.mean((mean[0] - data.mean) ** 2, axis=0))
    relative = np.where(valid, (var[0] - data.var) / np.where(valid, data.var, 1.0), 0.0)
    var_rmse = np.sqrt(np.sum(relative**2, axis=0) / np.maximum(valid.sum(axis=0), 1))
    standard_error, flat = _identifiability(model, theta, data)
    threshold = np.log10(1.25)
    return IdentificationResult(
        subject=vector_to_parameters(theta, start),
        mean_rmse=dict(zip(data.channels, mean_rmse.tolist(), strict=True)),
        var_relative_rmse=dict(zip(data.channels, var_rmse.tolist(), strict=True)),
        poorly_identifiable=[name for name, se in standard_error.items() if se > threshold],
        log10_standard_error=standard_error,
        flat_directions=flat,
        history=history,
        evaluations=model.evaluations,
    )
