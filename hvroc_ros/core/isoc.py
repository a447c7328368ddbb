"""Inverse stochastic optimal control of the LQS human: bi-level identification from trials.

A reconstruction of Karg et al.'s bi-level scheme (arXiv 2210.17265 and 2311.02014, whose code is
not public; docs/science.md, 'Identification'). The lower level
is the LQS solve and the exact moments; the upper level alternates a cost step (match the mean
trajectories) and a noise step (match the variance trajectories, relative residuals), each in log10
space inside a box, each started from the best of a quasi-random batch around the current estimate
(the global start) and refined by L-BFGS-B with batched finite-difference gradients. A last step
refines all parameters together on the Gaussian quasi-likelihood of whole trajectories, whose
covariance across time the exact moments also give: means and variances sample by sample leave
Q_N[f] and sigma_5 trading off against the other force and sensory noises, the covariance across
time separates them.

Parameters identified (12, in this order): log10 of Q_N[v], Q_N[f], R (cost; Q_N[p - p_ref] is
fixed to 1, Q_N[g] and Q_N[p_ref] to 0) and of sigma_1..sigma_9 (noise).
"""

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import scipy  # its subpackages load on first use: the CLI starts without them

from hvroc_ros.core._validate import as_array
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.core.human import SubjectParameters, human_problem
from hvroc_ros.core.lqs import solve_lqs_batch
from hvroc_ros.core.moments import (
    LinearStochasticSystem,
    Moments,
    cross_covariance_batch,
    human_loop,
    propagate_moments_batch,
)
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
    """Sample mean and variance of recorded trials on the model grid, and the trials.

    Attributes
    ----------
    mean, var : (N, c) ndarray
        Per sample and channel (ddof = 1 variance).
    trials : (M, N, c) ndarray
        The trials themselves: the trajectory likelihood needs how samples vary together, its
        standard errors how each trial scores.
    channels : tuple of str
        State names of the columns, from 'p', 'v', 'f'.
    """

    mean: np.ndarray
    var: np.ndarray
    trials: np.ndarray
    channels: tuple[str, ...] = ('p', 'v', 'f')

    @property
    def n_trials(self) -> int:
        """Number of trials M."""
        return self.trials.shape[0]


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
    return TrialMoments(data.mean(axis=0), data.var(axis=0, ddof=1), data, channels)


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
        Iterations per step at most (L-BFGS-B; Fisher scoring in the trajectory step).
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
        Parameters whose log10 standard error exceeds log10(1.25), i.e. worse than +-25 %.
    log10_standard_error : dict
        Standard errors of the log10 parameters per parameter: the sandwich estimate of the
        trajectory quasi-likelihood (Fisher information and the trials' own score spread, so it
        holds for the heavy tails the multiplicative noise gives the trials).
    flat_directions : list of dict
        Eigenvectors of that Fisher information with eigenvalue below 1e-6 of the largest:
        ``{'eigenvalue': ..., 'loadings': {name: weight}}``.
    history : list of dict
        One entry per step: outer, step ('cost', 'noise', 'trajectory'), objective, seconds.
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

    def _solve(self, thetas: np.ndarray) -> tuple[list[LinearStochasticSystem], list[Moments]]:
        problems = [
            human_problem(vector_to_parameters(theta, self.template), self.plant)
            for theta in np.atleast_2d(thetas)
        ]
        # Far from the optimum some problems settle slowly; their last iterate is good enough to
        # steer the search, and the final model is re-solved at the solver's default tolerance.
        # At rtol 1e-13 the likelihood of 2000 trials repeats to about 1e-4 nats (1e-3 at 1e-10).
        solutions = solve_lqs_batch(
            problems,
            rtol=1e-13,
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
        return systems, propagate_moments_batch(systems)

    def __call__(self, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return mean, var (b, N, c) for log10 parameter rows thetas (b, 12)."""
        _, moments = self._solve(thetas)
        mean = np.stack([m.mean[:, self.columns] for m in moments])
        var = np.stack([m.cov[:, self.columns, self.columns] for m in moments])
        return mean, var

    def trajectory(self, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return mean (b, N, c) and covariance across time (b, N, c, N, c) for thetas (b, 12)."""
        systems, moments = self._solve(thetas)
        mean = np.stack([m.mean[:, self.columns] for m in moments])
        return mean, cross_covariance_batch(systems, moments, self.columns)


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


class _TrajectoryLikelihood:
    """Gaussian quasi-likelihood of the recorded trajectories under the model's exact moments.

    Over the samples with data variance > 0, each scaled by the data's standard deviation so the
    covariance stays well conditioned (a constant shift of the likelihood). Minus the
    log-likelihood of n trials is n (log det S + tr(S^-1 (C + d d'))) / 2 up to a constant, with
    model covariance S, data covariance C (ddof = 0) and mean error d. It is kept in nats, not
    per sample: L-BFGS-B stops on a relative change, and per sample that change would be tens of
    nats of the whole data.
    """

    def __init__(self, model: _Model, data: TrialMoments) -> None:
        self.model = model
        valid = data.var.reshape(-1) > 0
        # The model starts each reach from its known start state, so its first sample has no
        # variance; a recorded spread there (a person's force at the start, which a simulated
        # participant relaxes) would make S singular, and says nothing about the parameters.
        valid[: data.var.shape[-1]] = False
        self.valid = valid
        self.scale = np.sqrt(data.var.reshape(-1)[valid])
        self.trials = data.trials.reshape(data.n_trials, -1)[:, valid] / self.scale
        self.data_mean = self.trials.mean(axis=0)
        self.data_cov = np.cov(self.trials, rowvar=False, ddof=0)
        self.n_trials = data.n_trials

    def moments(self, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scaled model mean (b, D) and covariance (b, D, D) on the valid samples."""
        mean, cov = self.model.trajectory(thetas)
        batch, size = mean.shape[0], mean[0].size
        mean = mean.reshape(batch, size)[:, self.valid] / self.scale
        cov = cov.reshape(batch, size, size)[:, self.valid][:, :, self.valid]
        return mean, cov / np.outer(self.scale, self.scale)

    def __call__(self, thetas: np.ndarray) -> np.ndarray:
        """Minus the log quasi-likelihood of the trials (b,) [nats]; inf where S is not PD."""
        mean, cov = self.moments(thetas)
        values = np.full(mean.shape[0], np.inf)
        for i in range(mean.shape[0]):
            try:
                factor = scipy.linalg.cho_factor(cov[i], lower=True)
            except np.linalg.LinAlgError:
                continue
            values[i] = self._value(mean[i], factor)[0]
        return values

    def _value(self, mean: np.ndarray, factor: tuple) -> tuple[float, np.ndarray, np.ndarray]:
        """Return minus the log-likelihood, S^-1 (C + d d') and d for a mean and S's factor."""
        error = self.data_mean - mean
        inv_scatter = scipy.linalg.cho_solve(factor, self.data_cov + np.outer(error, error))
        log_det = 2.0 * np.log(np.diag(factor[0])).sum()
        return 0.5 * self.n_trials * (log_det + np.trace(inv_scatter)), inv_scatter, error

    def _linearise(self, theta: np.ndarray, step: float) -> tuple:
        """Model mean, Cholesky factor of S, and forward-difference d_mean (12, D), d_cov."""
        mean, cov = self.moments(np.vstack([theta, theta + step * np.eye(theta.size)]))
        d_mean = (mean[1:] - mean[0]) / step
        d_cov = (cov[1:] - cov[0]) / step
        factor = scipy.linalg.cho_factor(cov[0], lower=True)
        inv_d_cov = np.stack([scipy.linalg.cho_solve(factor, d) for d in d_cov])
        return mean[0], factor, d_mean, d_cov, inv_d_cov

    def derivatives(
        self, theta: np.ndarray, step: float = 1e-4
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """Return the value, gradient (12,) and Fisher information (12, 12) at theta.

        From forward differences of the model mean and covariance, not of the likelihood, which
        carries a large constant and would lose the digits the differences need. With mean error
        d, A = C + d d' and n trials::

            gradient_i = n/2 (tr(S^-1 dS_i) - tr(S^-1 dS_i S^-1 A) - 2 dm_i' S^-1 d)
            information_ij = n (dm_i' S^-1 dm_j + tr(S^-1 dS_i S^-1 dS_j) / 2)
        """
        mean, factor, d_mean, _, inv_d_cov = self._linearise(theta, step)
        value, inv_scatter, error = self._value(mean, factor)
        inv_error = scipy.linalg.cho_solve(factor, error)
        inv_d_mean = scipy.linalg.cho_solve(factor, d_mean.T)
        gradient = (
            0.5
            * self.n_trials
            * (
                np.einsum('iaa->i', inv_d_cov)
                - np.einsum('iab,ba->i', inv_d_cov, inv_scatter)
                - 2.0 * d_mean @ inv_error
            )
        )
        spread = np.einsum('iab,jba->ij', inv_d_cov, inv_d_cov)
        information = self.n_trials * (d_mean @ inv_d_mean + 0.5 * spread)
        return float(value), gradient, information

    def score_covariance(self, theta: np.ndarray, step: float = 1e-4) -> np.ndarray:
        """Return J (12, 12), the sum over trials of each trial's score times its transpose.

        Score of trial k: (tr(S^-1 dS_i) - e_k' S^-1 dS_i S^-1 e_k) / 2 - dm_i' S^-1 e_k with
        e_k = y_k - m. For Gaussian trials J equals the Fisher information; the multiplicative
        noise makes the trials heavy-tailed and J larger, so the standard errors use both.
        """
        mean, factor, d_mean, d_cov, inv_d_cov = self._linearise(theta, step)
        errors = self.trials - mean  # (M, D)
        inv_errors = scipy.linalg.cho_solve(factor, errors.T)  # (D, M)
        quadratic = np.stack([np.sum((d @ inv_errors) * inv_errors, axis=0) for d in d_cov])
        traces = np.einsum('iaa->i', inv_d_cov)
        scores = 0.5 * (traces[:, np.newaxis] - quadratic) - d_mean @ inv_errors  # (12, M)
        return scores @ scores.T


def _fisher_scoring(
    likelihood: _TrajectoryLikelihood, theta: np.ndarray, bounds: np.ndarray, iterations: int
) -> np.ndarray:
    """Minimise the trajectory quasi-likelihood by Fisher scoring with Levenberg damping.

    Quasi-Newton with finite-difference gradients of the likelihood stalls here: its curvature
    spans ten decades between the well-determined and the flat directions, and the differences
    drown in round-off. The Fisher information is the expected Hessian from first derivatives.
    Steps stay in the box and within half a decade per parameter.
    """
    value, gradient, information = likelihood.derivatives(theta)
    damping = 1e-3
    for _ in range(iterations):
        diagonal = np.diag(information)
        scale = np.maximum(diagonal, 1e-9 * diagonal.max())
        step = -np.linalg.solve(information + damping * np.diag(scale), gradient)
        step = np.clip(step, -0.5, 0.5)
        trial = np.clip(theta + step, bounds[:, 0], bounds[:, 1])
        trial_value = float(likelihood(trial[np.newaxis])[0])
        if trial_value < value:
            decrease = value - trial_value
            theta = trial
            value, gradient, information = likelihood.derivatives(theta)
            damping = max(damping / 10.0, 1e-9)
            if decrease < 1e-3:
                break
        else:
            damping *= 10.0
            if damping > 1e9:
                break
    return theta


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
    likelihood: _TrajectoryLikelihood, theta: np.ndarray
) -> tuple[dict[str, float], list[dict]]:
    """Return standard errors of the log10 parameters and the flat directions.

    Standard errors from the sandwich I^-1 J I^-1 (Fisher information I, score covariance J of
    the trials), flat directions from I.
    """
    information = likelihood.derivatives(theta)[2]
    eigenvalues, eigenvectors = np.linalg.eigh(information)
    # Not pinv: dropping the flat directions would hide how uncertain the parameters in them are.
    floored = np.maximum(eigenvalues, 1e-15 * eigenvalues[-1])
    inverse = (eigenvectors / floored) @ eigenvectors.T
    covariance = inverse @ likelihood.score_covariance(theta) @ inverse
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

    trajectory_objective = _TrajectoryLikelihood(model, data)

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
    alternated = []  # theta after each alternation
    for outer in range(settings.max_outer):
        steps = (('cost', mean_objective, COST), ('noise', var_objective, NOISE))
        for name, objective, block in steps:
            theta = _minimise_step(
                objective, theta, block, bounds, settings, settings.seed + outer,
                settings.global_points,
            )
            record(outer + 1, name, objective, theta)
        alternated.append(theta)
        current = (history[-2]['objective'], history[-1]['objective'])
        changes = [
            abs(a - b) / max(abs(b), 1e-300) for a, b in zip(previous, current, strict=True)
        ]
        previous = current
        if max(changes) < settings.tol:
            break
    # The alternation need not descend: the noise also shapes the mean (signal-dependent noise
    # changes the optimal controller), so a noise step that fits the variance can spoil the
    # mean, and on 20 reaches of the paper's subject both objectives grew at every alternation
    # (mean RMSE 46 mm at the end against 3 mm after the first). The last step starts from the
    # alternation its own criterion rates best. It weighs every sample, and how samples vary
    # together, by the trajectory quasi-likelihood.
    scores = trajectory_objective(np.array(alternated))
    theta = alternated[int(np.argmin(scores))]
    theta = _fisher_scoring(trajectory_objective, theta, bounds, settings.local_iterations)
    record(len(history) // 2, 'trajectory', trajectory_objective, theta)
    mean, var = model(theta[np.newaxis])
    valid = data.var > 0
    mean_rmse = np.sqrt(np.mean((mean[0] - data.mean) ** 2, axis=0))
    relative = np.where(valid, (var[0] - data.var) / np.where(valid, data.var, 1.0), 0.0)
    var_rmse = np.sqrt(np.sum(relative**2, axis=0) / np.maximum(valid.sum(axis=0), 1))
    standard_error, flat = _identifiability(trajectory_objective, theta)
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
