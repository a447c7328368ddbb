"""Inverse stochastic optimal control of the LQS human: bi-level identification from trials.

A reconstruction of Karg et al.'s bi-level scheme (arXiv 2210.17265 and 2311.02014, whose code is
not public; docs/science.md, 'Identification'). The lower level is the LQS solve and the exact
moments; the upper level alternates a cost step (match the mean trajectories) and a noise step
(match the variance trajectories, relative residuals), each in log10 space inside a box, each a
least-squares fit started from the best of a Latin hypercube around the current estimate (the
global start) and refined by Gauss-Newton with Levenberg damping, its Jacobian from forward
differences whose points go through one batched LQS solve. A last step refines all parameters
together on the Gaussian quasi-likelihood of whole trajectories by Fisher scoring, whose
covariance across time the exact moments also give: means and variances sample by sample leave
Q_N[f] and sigma_5 trading off against the other force and sensory noises, the covariance across
time separates them.

Parameters identified (12, in this order): log10 of Q_N[v], Q_N[f], R (cost; Q_N[p - p_ref] is
fixed to 1, Q_N[g] and Q_N[p_ref] to 0) and of sigma_1..sigma_9 (noise).
"""

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy  # its subpackages load on first use: the CLI starts without them

from hvroc_ros.core._parallel import ForkedCall, Parent, can_fork, one_blas_thread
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
# The global start only ranks its candidates, whose objectives differ by far more than the
# variances' error at this relative tolerance of the cost (about 1e-3, the means' 1e-4): they are
# ordered as at the default 1e-13, in a fraction of the iterations.
_SCREENING_RTOL = 1e-7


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
        Latin-hypercube points of each step's global start.
    global_decades : float
        Half-width of the global start's box around the current estimate, in decades.
    local_iterations : int
        Iterations per step at most (Gauss-Newton; Fisher scoring in the trajectory step).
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
        # The last solved point and its filter gains, and how the gains moved with the
        # parameters in the last finite-difference batch: the warm start of the next batch.
        self._anchor: tuple[np.ndarray, np.ndarray] | None = None
        self._tangent: tuple[np.ndarray, np.ndarray] | None = None
        # In a forked process, the process that forked it: once it waits, it solves half of
        # each finite-difference batch of :meth:`trajectory` (:meth:`trajectory_rows`).
        self.partner: Parent | None = None

    def _rows(
        self, thetas: np.ndarray, initial_filter: np.ndarray | None, rtol: float,
        lockstep: bool, agree: Callable[[bool], bool] | None = None,
    ) -> tuple[np.ndarray, list[LinearStochasticSystem], list[Moments]]:
        """Solve and propagate rows of ``thetas``; return their filter gains, loops and moments.

        Every row's arithmetic is its own: a row gives the same bits in any batch, which is what
        lets a batch be split (``agree`` as in solve_lqs_batch).
        """
        problems = [
            human_problem(vector_to_parameters(theta, self.template), self.plant, check=False)
            for theta in thetas
        ]
        # Far from the optimum some problems settle slowly; their last iterate is good enough to
        # steer the search, and the final model is re-solved at the solver's default tolerance.
        solutions = solve_lqs_batch(
            problems,
            rtol=rtol,
            max_iterations=60,
            raise_on_failure=False,
            initial_filter=initial_filter,
            lockstep=lockstep,
            agree=agree,
        )
        systems = [
            human_loop(problem, solution.L, solution.K)
            for problem, solution in zip(problems, solutions, strict=True)
        ]
        gains = np.stack([solution.K for solution in solutions])
        return gains, systems, propagate_moments_batch(systems)

    def trajectory_rows(
        self, thetas: np.ndarray, initial_filter: np.ndarray | None, rtol: float,
        lockstep: bool, exchange: Callable[[Any], Any] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the filter gains, mean and covariance across time of rows (:meth:`trajectory`).

        ``exchange`` trades with the process that solves the batch's other rows (Parent.exchange
        on one side, the served request's on the other), so that both halves stop together.
        Changes nothing here: what the partner runs for a forked process's batch.
        """
        agree = None if exchange is None else lambda done: bool(exchange(done)) and done
        gains, systems, moments = self._rows(thetas, initial_filter, rtol, lockstep, agree)
        mean = np.stack([m.mean[:, self.columns] for m in moments])
        return gains, mean, cross_covariance_batch(systems, moments, self.columns)

    def _remember(self, thetas: np.ndarray, gains: np.ndarray, lockstep: bool) -> None:
        """Count the rows and keep what the next batch's warm start is made from."""
        self._anchor = (thetas[0], gains[0])
        if lockstep and len(thetas) > 1:
            self._tangent = (thetas[1:] - thetas[0], gains[1:] - gains[0])
        self.evaluations += len(thetas)

    @property
    def warm_state(self) -> tuple:
        """What the next batch's warm start is made from (restored to repeat a search)."""
        return self._anchor, self._tangent

    @warm_state.setter
    def warm_state(self, state: tuple) -> None:
        self._anchor, self._tangent = state

    def _warm_start(self, thetas: np.ndarray) -> np.ndarray | None:
        """Return filter gains (b, N-1, n, k) to start each row of ``thetas`` from.

        They are the last solved point's, moved to first order by the changes of the last
        finite-difference batch. The solver converges by a constant factor per iteration, so a
        start closer by that first-order term saves iterations; rows off the batch's directions
        get their share.
        """
        if self._anchor is None:
            return None
        theta, gains = self._anchor
        if self._tangent is None:
            return np.broadcast_to(gains, (len(thetas), *gains.shape))
        directions, changes = self._tangent
        coefficients = np.linalg.lstsq(directions.T, (thetas - theta).T, rcond=None)[0]
        moved = coefficients.T @ changes.reshape(changes.shape[0], -1)
        return gains + moved.reshape(len(thetas), *gains.shape)

    def __call__(
        self, thetas: np.ndarray, *, rtol: float = 1e-13, lockstep: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return mean, var (b, N, c) for log10 parameter rows thetas (b, 12).

        At rtol 1e-13 the likelihood of 2000 trials repeats to about 1e-4 nats (1e-3 at 1e-10):
        the default, for values the search compares. A global start only ranks its candidates
        and asks for less; a finite-difference batch asks for ``lockstep`` (solve_lqs_batch).
        """
        thetas = np.atleast_2d(thetas)
        gains, _, moments = self._rows(thetas, self._warm_start(thetas), rtol, lockstep)
        self._remember(thetas, gains, lockstep)
        mean = np.stack([m.mean[:, self.columns] for m in moments])
        var = np.stack([m.cov[:, self.columns, self.columns] for m in moments])
        return mean, var

    def trajectory(
        self, thetas: np.ndarray, *, rtol: float = 1e-13, lockstep: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return mean (b, N, c) and covariance across time (b, N, c, N, c) for thetas (b, 12).

        ``rtol`` and ``lockstep`` as in :meth:`__call__`. With a partner that waits, the partner
        solves the second half of a lockstep batch while this process solves the first, the two
        agreeing on every iteration: the same bits as one batch, in about the time of half.
        """
        thetas = np.atleast_2d(thetas)
        warm = self._warm_start(thetas)
        if (lockstep and len(thetas) > 1 and self.partner is not None
                and self.partner.helping()):
            half = (len(thetas) + 1) // 2
            self.partner.request(
                ('trajectory', thetas[half:], None if warm is None else warm[half:], rtol)
            )
            first = self.trajectory_rows(
                thetas[:half], None if warm is None else warm[:half], rtol, True,
                self.partner.exchange,
            )
            gains, mean, cov = (
                np.concatenate(pair) for pair in zip(first, self.partner.answer(), strict=True)
            )
        else:
            gains, mean, cov = self.trajectory_rows(thetas, warm, rtol, lockstep)
        self._remember(thetas, gains, lockstep)
        return mean, cov


def _mean_residuals(mean: np.ndarray, data: TrialMoments) -> np.ndarray:
    """Mean-matching residuals (b, N c): errors per sample, each channel scaled to its range.

    Their sum of squares is the mean squared scaled error, the cost step's objective.
    """
    scale = np.max(np.abs(data.mean), axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    errors = (mean - data.mean) / scale
    return errors.reshape(errors.shape[0], -1) / np.sqrt(data.mean.size)


def _var_residuals(var: np.ndarray, data: TrialMoments) -> np.ndarray:
    """Variance-matching residuals (b, valid): relative errors where the data var > 0.

    Their sum of squares is the mean squared relative error, the noise step's objective.
    """
    valid = data.var > 0
    relative = (var[:, valid] - data.var[valid]) / data.var[valid]
    return relative / np.sqrt(relative.shape[1])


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
        # A square root of the data covariance C (ddof = 0), C = R R': the centred trials
        # themselves when they are fewer than the samples, so that whitening C costs one
        # triangular solve with min(trials, samples) columns.
        centred = (self.trials - self.data_mean).T / np.sqrt(data.n_trials)
        if centred.shape[1] > centred.shape[0]:
            eigenvalues, eigenvectors = np.linalg.eigh(centred @ centred.T)
            centred = eigenvectors * np.sqrt(np.clip(eigenvalues, 0.0, None))
        self.data_root = centred
        self.n_trials = data.n_trials
        # The last linearisation, and the one of the lowest value the derivatives gave: a search
        # stays at its lowest point when it rejects a trial point, and the standard errors need
        # the derivatives where the fit ended.
        self._last: tuple | None = None
        self._lowest: tuple = (np.inf, None)

    def moments(self, thetas: np.ndarray, **accuracy: Any) -> tuple[np.ndarray, np.ndarray]:
        """Scaled model mean (b, D) and covariance (b, D, D) on the valid samples."""
        mean, cov = self.model.trajectory(thetas, **accuracy)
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
                factor = scipy.linalg.cholesky(cov[i], lower=True)
            except np.linalg.LinAlgError:
                continue
            values[i] = self._value(mean[i], factor)[0]
        return values

    def _value(self, mean: np.ndarray, factor: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """Minus the log-likelihood, the whitened data root G^-1 R and error G^-1 d.

        G is S's lower Cholesky factor, C = R R' the data covariance.
        """
        white_error = _whiten_vectors(factor, self.data_mean - mean)
        white_root = _whiten_vectors(factor, self.data_root)
        log_det = 2.0 * np.log(np.diag(factor)).sum()
        trace = np.sum(white_root**2) + white_error @ white_error  # tr(S^-1 (C + d d'))
        return 0.5 * self.n_trials * (log_det + trace), white_root, white_error

    def _linearise(self, theta: np.ndarray, step: float) -> tuple:
        """Model mean, S's Cholesky factor G and the whitened forward-difference derivatives.

        Those are G^-1 d_mean (D, 12) and G^-1 dS_i G^-T (12, D, D).
        """
        key = (theta.tobytes(), step)
        for kept in (self._last, self._lowest[1]):
            if kept is not None and kept[0] == key:
                return kept[1]
        points = np.vstack([theta, theta + step * np.eye(theta.size)])
        mean, cov = self.moments(points, lockstep=True)
        factor = scipy.linalg.cholesky(cov[0], lower=True)
        white_d_mean = _whiten_vectors(factor, ((mean[1:] - mean[0]) / step).T)
        white_d_cov = _whiten(factor, (cov[1:] - cov[0]) / step)
        linearised = (mean[0], factor, white_d_mean, white_d_cov)
        self._last = (key, linearised)
        return linearised

    def derivatives(
        self, theta: np.ndarray, step: float = 1e-4
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """Return the value, gradient (12,) and Fisher information (12, 12) at theta.

        From forward differences of the model mean and covariance, not of the likelihood, which
        carries a large constant and would lose the digits the differences need. With mean error
        d, A = C + d d' and n trials::

            gradient_i = n/2 (tr(S^-1 dS_i) - tr(S^-1 dS_i S^-1 A) - 2 dm_i' S^-1 d)
            information_ij = n (dm_i' S^-1 dm_j + tr(S^-1 dS_i S^-1 dS_j) / 2)

        computed on the whitened derivatives, where each trace is a sum of elementwise products
        of symmetric matrices.
        """
        mean, factor, white_d_mean, white_d_cov = self._linearise(theta, step)
        value, white_root, white_error = self._value(mean, factor)
        if value < self._lowest[0]:
            self._lowest = (value, self._last)
        scatter = white_root @ white_root.T + np.outer(white_error, white_error)
        flat = white_d_cov.reshape(white_d_cov.shape[0], -1)
        gradient = (
            0.5
            * self.n_trials
            * (
                np.einsum('iaa->i', white_d_cov)
                - flat @ scatter.reshape(-1)
                - 2.0 * white_error @ white_d_mean
            )
        )
        information = self.n_trials * (white_d_mean.T @ white_d_mean + 0.5 * flat @ flat.T)
        return float(value), gradient, information

    def score_covariance(self, theta: np.ndarray, step: float = 1e-4) -> np.ndarray:
        """Return J (12, 12), the sum over trials of each trial's score times its transpose.

        Score of trial k: (tr(S^-1 dS_i) - e_k' S^-1 dS_i S^-1 e_k) / 2 - dm_i' S^-1 e_k with
        e_k = y_k - m. For Gaussian trials J equals the Fisher information; the multiplicative
        noise makes the trials heavy-tailed and J larger, so the standard errors use both.

        It is summed over two halves of the trials, the second by a partner that waits, if any:
        with 5000 trials the products of every trial's error with every derivative cost about
        as much as two finite-difference batches.
        """
        linearised = self._linearise(theta, step)
        half = self.n_trials // 2
        partner = self.model.partner
        if partner is not None and partner.helping():
            partner.request(('scores', linearised, half))
            return self.score_share(linearised, slice(None, half)) + partner.answer()
        return (self.score_share(linearised, slice(None, half))
                + self.score_share(linearised, slice(half, None)))

    def take_share(self, request: tuple, exchange: Callable[[Any], Any]) -> Any:
        """Do the share of a forked copy's work it asks for, as its partner (``serve``).

        ``('trajectory', thetas, initial_filter, rtol)``: the rows of a lockstep batch
        (:meth:`_Model.trajectory`); ``('scores', linearised, half)``: the second half of the
        score covariance (:meth:`score_covariance`). Changes nothing here.
        """
        kind, *arguments = request
        if kind == 'trajectory':
            thetas, initial_filter, rtol = arguments
            return self.model.trajectory_rows(thetas, initial_filter, rtol, True, exchange)
        linearised, half = arguments
        return self.score_share(linearised, slice(half, None))

    def score_share(self, linearised: tuple, trials: slice) -> np.ndarray:
        """Return the share of J (12, 12) of ``trials``, from :meth:`_linearise`'s result."""
        mean, factor, white_d_mean, white_d_cov = linearised
        white_errors = _whiten_vectors(factor, (self.trials[trials] - mean).T)  # (D, M)
        quadratic = np.stack([
            np.sum((d @ white_errors) * white_errors, axis=0) for d in white_d_cov
        ])
        traces = np.einsum('iaa->i', white_d_cov)
        scores = 0.5 * (traces[:, np.newaxis] - quadratic) - white_d_mean.T @ white_errors
        return scores @ scores.T


def _whiten_vectors(factor: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Return G^-1 vectors for a lower triangular G and vectors (D,) or (D, r)."""
    return scipy.linalg.solve_triangular(factor, vectors, lower=True, check_finite=False)


def _whiten(factor: np.ndarray, matrices: np.ndarray) -> np.ndarray:
    """Return G^-1 X_i G^-T (b, D, D) for a lower triangular G and symmetric X_i (b, D, D).

    Two triangular solves with all b matrices side by side, not b pairs of small ones.
    """
    count, size = matrices.shape[0], matrices.shape[1]
    left = _whiten_vectors(factor, np.transpose(matrices, (1, 0, 2)).reshape(size, -1))
    # left holds the blocks G^-1 X_i; X_i symmetric makes their transposes X_i G^-T.
    transposed = left.reshape(size, count, size).transpose(2, 1, 0).reshape(size, -1)
    both = _whiten_vectors(factor, transposed)
    return both.reshape(size, count, size).transpose(1, 0, 2)


def _levenberg(
    derivatives: Callable[[np.ndarray], tuple[float, np.ndarray, np.ndarray]],
    x: np.ndarray,
    bounds: np.ndarray,
    iterations: int,
    tolerance: Callable[[float], float],
    patient: bool = False,
) -> tuple[np.ndarray, float]:
    """Minimise by damped Newton steps on a curvature from first derivatives (Levenberg).

    ``derivatives(x)`` returns the value, gradient and a positive semidefinite curvature (the
    Fisher information of a likelihood, 2 J'J of a sum of squared residuals). A trial point is
    scored by its derivatives, not by its value alone: most trials are accepted, their batch of
    finite-difference points then already holds the next step's derivatives, and a point solved
    alone costs about as much as that whole batch. Steps stay in the box and within half a decade
    per parameter. It stops
    when the step the quadratic model predicts, or an accepted step, gains less than
    ``tolerance(value)``: a last derivative batch that cannot move the fit is not paid for.
    ``patient``: only the gain predicted for an unclipped step ends it, for a search whose end is
    the result: a small gain the model did not predict asks for a shorter step, and the model of
    the next point may predict more.

    Returns the point and its value.
    """
    current, gradient, curvature = derivatives(x)

    def proposal(damping: float) -> tuple[np.ndarray, np.ndarray]:
        """Return the damped Newton step from x, and that step clipped as the search takes it."""
        diagonal = np.diag(curvature)
        scale = np.maximum(diagonal, 1e-9 * max(diagonal.max(), 1e-300))
        free = -np.linalg.solve(curvature + damping * np.diag(scale), gradient)
        return free, np.clip(np.clip(free, -0.5, 0.5) + x, bounds[:, 0], bounds[:, 1]) - x

    damping = 1e-3
    for _ in range(iterations):
        free, step = proposal(damping)
        predicted = -(gradient @ step + 0.5 * step @ curvature @ step)
        if predicted < tolerance(current):
            if not patient or np.array_equal(step, free):
                break
            # A clipped step is not the model's optimum, and its predicted gain says nothing
            # about convergence: a flat direction asked for far more than half a decade.
            damping *= 10.0
            if damping > 1e9:
                break
            continue
        trial = derivatives(x + step)
        decrease = current - trial[0]
        if decrease > 0:
            x = x + step
            current, gradient, curvature = trial
        # Patient, the damping follows how well the quadratic model predicted the gain
        # (Marquardt); otherwise any gain shortens the damping and any loss lengthens it.
        agreement = decrease / predicted
        if agreement > 0.75 or (decrease > 0 and not patient):
            damping = max(damping / 10.0, 1e-9)
        elif agreement < 0.25 or decrease <= 0:
            damping *= 10.0
            # Patient, a rejected step must come back at most half as long. Where the clipping
            # set it (a flat direction asks for decades), a tenfold damping alone leaves it as
            # it was, and each retry would pay a whole derivative batch for the same loss.
            if patient and decrease <= 0:
                rejected = np.linalg.norm(step)
                while damping <= 1e9 and np.linalg.norm(proposal(damping)[1]) > 0.5 * rejected:
                    damping *= 10.0
            if damping > 1e9:
                break
        if 0 < decrease < tolerance(current) and not patient:
            break
    return x, current


def _latin_hypercube(points: int, dimensions: int, seed: int) -> np.ndarray:
    """Return ``points`` rows in [0, 1)^dimensions, one per stratum of every dimension."""
    rng = np.random.default_rng(seed)
    strata = rng.permuted(np.tile(np.arange(points), (dimensions, 1)), axis=1).T
    return (strata + rng.random((points, dimensions))) / points


def _minimise_step(
    residuals: Callable[..., np.ndarray],
    theta: np.ndarray,
    active: slice,
    bounds: np.ndarray,
    settings: IdentificationSettings,
    rng_seed: int,
    global_points: int,
) -> tuple[np.ndarray, float]:
    """Minimise the sum of squared ``residuals`` over the ``active`` block; the rest stays fixed.

    ``residuals(thetas)`` maps rows of full parameter vectors to residual rows. The start is the
    best of the current estimate and a Latin hypercube around it; Gauss-Newton with Levenberg
    damping refines it, with the Jacobian from forward differences, the point and a step along
    every active parameter in one batch. Returns the refined theta and its objective.
    """
    low, high = bounds[active, 0], bounds[active, 1]
    start = theta[active]

    def full(block: np.ndarray) -> np.ndarray:
        rows = np.repeat(theta[np.newaxis], block.shape[0], axis=0)
        rows[:, active] = block
        return rows

    def value(blocks: np.ndarray, **accuracy: Any) -> np.ndarray:
        return np.sum(residuals(full(blocks), **accuracy) ** 2, axis=1)

    step = 1e-5

    def derivatives(block: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        points = np.vstack([block, block + step * np.eye(block.size)])
        rows = residuals(full(points), lockstep=True)
        jacobian = (rows[1:] - rows[0]) / step  # (parameters, residuals)
        return float(rows[0] @ rows[0]), 2.0 * jacobian @ rows[0], 2.0 * jacobian @ jacobian.T

    candidates = start[np.newaxis]
    if global_points:
        unit = _latin_hypercube(global_points, start.size, rng_seed)
        spread = np.clip(start + (2 * unit - 1) * settings.global_decades, low, high)
        candidates = np.vstack([candidates, spread])
    best = candidates[int(np.argmin(value(candidates, rtol=_SCREENING_RTOL)))]
    block, objective = _levenberg(
        derivatives,
        best,
        bounds[active],
        settings.local_iterations,
        lambda current: 0.1 * settings.tol * current,
    )
    refined = theta.copy()
    refined[active] = block
    return refined, objective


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


@one_blas_thread
def identify(
    data: TrialMoments,
    start: SubjectParameters,
    settings: IdentificationSettings | None = None,
    progress: Callable[[dict], None] | None = None,
    *,
    workers: int = 1,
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
    workers : int
        Processes: with 2 or more, while an alternation runs, a process forked from this one
        already takes the last step from the best alternation so far, which is where it starts
        whenever the running alternation does not improve on that one (the alternating ends
        there, as it mostly does). The result is the same for any ``workers``.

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

    def mean_residuals(thetas: np.ndarray, **accuracy: Any) -> np.ndarray:
        return _mean_residuals(model(thetas, **accuracy)[0], data)

    def var_residuals(thetas: np.ndarray, **accuracy: Any) -> np.ndarray:
        return _var_residuals(model(thetas, **accuracy)[1], data)

    likelihood = _TrajectoryLikelihood(model, data)

    history: list[dict] = []
    started = time.perf_counter()

    def record(outer: int, step: str, objective: float) -> None:
        entry = {
            'outer': outer,
            'step': step,
            'objective': objective,
            'seconds': time.perf_counter() - started,
        }
        history.append(entry)
        if progress is not None:
            progress(entry)

    def finish(parent: Parent | None, theta: np.ndarray, warm: tuple) -> tuple:
        """Take the last step from ``theta``; return where it ends and that point's figures.

        It starts from the warm start the solver had when ``theta`` was scored, so that it gives
        the same wherever and whenever it runs (here or ahead, in a forked process, whose
        ``parent`` takes a share of its work once it has nothing else to do). The last
        step weighs every sample, and how samples vary together, by the trajectory
        quasi-likelihood; Fisher scoring, because quasi-Newton with finite-difference gradients
        of the likelihood stalls here: its curvature spans ten decades between the
        well-determined and the flat directions, and the differences drown in round-off. It
        ends when the model predicts less than 0.01 nats, what moving the parameters by a
        seventh of their standard errors costs: on 300 trials the last tenth of that took as
        many iterations as the rest.
        """
        model.warm_state = warm
        model.partner = parent
        counted = model.evaluations
        theta, objective = _levenberg(
            likelihood.derivatives, theta, bounds, settings.local_iterations,
            lambda current: 1e-2, patient=True,
        )
        mean, var = model(theta[np.newaxis])
        return (theta, objective, mean, var, *_identifiability(likelihood, theta),
                model.evaluations - counted)

    previous = (np.inf, np.inf)
    best, best_score = None, np.inf  # the alternation the trajectory likelihood rates best
    ahead: ForkedCall | None = None  # the last step from ``best``, taken while an alternation runs
    try:
        for outer in range(settings.max_outer):
            steps = (('cost', mean_residuals, COST), ('noise', var_residuals, NOISE))
            for name, residuals, block in steps:
                theta, objective = _minimise_step(
                    residuals, theta, block, bounds, settings, settings.seed + outer,
                    settings.global_points,
                )
                record(outer + 1, name, objective)
            # The alternation need not descend: the noise also shapes the mean (signal-dependent
            # noise changes the optimal controller), so a noise step that fits the variance can
            # spoil the mean, and on 20 reaches of the paper's subject both objectives grew at
            # every alternation (mean RMSE 46 mm at the end against 3 mm after the first). The
            # last step starts from the alternation its own criterion rates best, and an
            # alternation that does not improve that criterion ends the alternating.
            score = float(likelihood(theta[np.newaxis])[0])
            if best is not None and score >= best_score:
                break
            if ahead is not None:
                ahead.close()
                ahead = None
            best, best_score, warm = theta, score, model.warm_state
            current = (history[-2]['objective'], history[-1]['objective'])
            changes = [
                abs(a - b) / max(abs(b), 1e-300) for a, b in zip(previous, current, strict=True)
            ]
            previous = current
            if max(changes) < settings.tol:
                break
            if workers > 1 and outer + 1 < settings.max_outer and can_fork():
                ahead = ForkedCall(finish, best, warm, serve=likelihood.take_share)
        if ahead is None:
            theta, objective, mean, var, standard_error, flat, _ = finish(None, best, warm)
            evaluations = model.evaluations
        else:
            theta, objective, mean, var, standard_error, flat, taken = ahead.result()
            evaluations = model.evaluations + taken
    finally:
        if ahead is not None:
            ahead.close()
    record(len(history) // 2, 'trajectory', objective)
    valid = data.var > 0
    mean_rmse = np.sqrt(np.mean((mean[0] - data.mean) ** 2, axis=0))
    relative = np.where(valid, (var[0] - data.var) / np.where(valid, data.var, 1.0), 0.0)
    var_rmse = np.sqrt(np.sum(relative**2, axis=0) / np.maximum(valid.sum(axis=0), 1))
    threshold = np.log10(1.25)
    return IdentificationResult(
        subject=vector_to_parameters(theta, start),
        mean_rmse=dict(zip(data.channels, mean_rmse.tolist(), strict=True)),
        var_relative_rmse=dict(zip(data.channels, var_rmse.tolist(), strict=True)),
        poorly_identifiable=[name for name, se in standard_error.items() if se > threshold],
        log10_standard_error=standard_error,
        flat_directions=flat,
        history=history,
        evaluations=evaluations,
    )
