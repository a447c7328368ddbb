"""HVROC upper level: choose the automation's cost weights from the coupled moments.

Proposition 1's structure (Kille et al., arXiv 2405.03502), each term a squared deviation of a
ratio to the human-only model (docs/science.md, 'HVROC synthesis')::

    J = s_high ((O_mid - O_mid,h) / O_mid,h)^2 + s_low (O_mid / O_mid,h)^2
      + s_end (O_N / O_N,h - rho_end)^2 + s_ref (|E p_N - p_ref| / |E p_N,h - p_ref|)^2
      + s_eff sum_t E[u_A,t^2] / sum_t E[u_H,t^2]

with O_t the position variance at sample t, mid = floor(N / 2), and the human-only effort
sum_t E[u_H,t^2] of the human-alone model as the effort scale. The decision variables are
log10 of the automation's LQR weights [q_p, q_v, q_pN, q_vN] with r_A = 1.
"""

from collections.abc import Callable, Mapping
from contextlib import ExitStack
from dataclasses import dataclass

import numpy as np
import scipy  # its subpackages load on first use: the CLI starts without them

from hvroc_ros.core._parallel import ForkedCall, Parent, can_fork, one_blas_thread
from hvroc_ros.core._validate import as_array
from hvroc_ros.core.automation import (
    AutomationGains,
    automation_estimator,
    automation_lqr,
    coupled_loop,
)
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.core.human import HumanModel
from hvroc_ros.core.moments import (
    LinearStochasticSystem,
    Moments,
    control_energy,
    human_loop,
    propagate_stacked,
)
from hvroc_ros.core.plant import P_REF, P, Plant

N_WEIGHTS = 4
# Returned for weights whose coupled loop diverges numerically, so the optimiser moves away.
_DIVERGED = 1e12


@dataclass(frozen=True)
class HvrocSettings:
    """Upper-level objective and optimiser settings of one variant.

    Attributes
    ----------
    s : (4,) ndarray
        [s_highMidVar, s_lowMidVar, s_endVar, s_ref], >= 0; only one of the first two non-zero.
    s_eff : float
        Effort weight (0 is the paper's objective).
    rho_end : float
        Target endpoint-variance ratio: 0 is the literal reading, 1 keeps it human-like.
    bounds_log10 : (2,) ndarray
        Box on each log10 weight.
    aware : bool
        Plan the LQR on A - B_H L_H,t instead of A.
    measurement_std : (2,) ndarray
        Std of the automation's p [m] and v [m/s] measurements, for its estimator.
    popsize, maxiter : int
        Differential-evolution population multiplier and generations at most.
    tol : float
        Differential evolution ends when its population's objectives spread by less than this,
        relatively; the local polish then takes the best point the rest of the way.
    seed : int
        Seed of the optimiser.
    workers : int
        Processes for the population evaluation (1: the whole population is evaluated as one
        batch in this process).
    """

    s: np.ndarray
    s_eff: float = 0.0
    rho_end: float = 1.0
    bounds_log10: np.ndarray = (-6.0, 14.0)  # type: ignore[assignment]
    aware: bool = False
    measurement_std: np.ndarray = (1e-4, 1e-3)  # type: ignore[assignment]
    popsize: int = 6
    maxiter: int = 60
    tol: float = 1e-4
    seed: int = 1
    workers: int = 1

    def __post_init__(self) -> None:
        s = as_array(self.s, (4,), 's')
        if np.any(s < 0):
            raise ParameterError('s: weights must be >= 0')
        if s[0] > 0 and s[1] > 0:
            raise ParameterError('s: only one of s_highMidVar and s_lowMidVar may be non-zero')
        bounds = as_array(self.bounds_log10, (2,), 'bounds_log10')
        if bounds[0] >= bounds[1]:
            raise ParameterError('bounds_log10: lower bound must be below the upper bound')
        if self.s_eff < 0 or not np.isfinite(self.s_eff):
            raise ParameterError('s_eff: must be finite and >= 0')
        if not np.isfinite(self.rho_end) or self.rho_end < 0:
            raise ParameterError('rho_end: must be finite and >= 0')
        if not np.isfinite(self.tol) or self.tol <= 0:
            raise ParameterError('tol: must be finite and > 0')
        std = as_array(self.measurement_std, (2,), 'measurement_std')
        if np.any(std <= 0):
            raise ParameterError('measurement_std: must be > 0')
        for name, value in (('s', s), ('bounds_log10', bounds), ('measurement_std', std)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class HumanReference:
    """Human-only values every ratio refers to."""

    var_mid: float
    var_end: float
    end_error: float
    effort: float


@dataclass(frozen=True)
class Ratios:
    """Achieved ratios of a coupled loop to the human-only model."""

    mid_var: float
    peak_var: float
    end_var: float
    end_error: float
    effort: float


@dataclass(frozen=True)
class HvrocResult:
    """Result of :func:`synthesize`.

    Attributes
    ----------
    gains : AutomationGains
    log10_weights : (4,) ndarray
        log10 [q_p, q_v, q_pN, q_vN].
    objective : float
    ratios : Ratios
    moments : Moments
        Of the coupled loop over [x, xhat_H, xhat_A].
    evaluations : int
    """

    gains: AutomationGains
    log10_weights: np.ndarray
    objective: float
    ratios: Ratios
    moments: Moments
    evaluations: int


def human_reference(model: HumanModel) -> HumanReference:
    """Return the human-only values of a solved model."""
    moments, N = model.moments, model.problem.horizon
    n = model.plant.A.shape[0]
    effort = control_energy(model.solution.L, moments.second_moment()[:, n:, n:]).sum()
    return HumanReference(
        var_mid=float(moments.cov[N // 2, P, P]),
        var_end=float(moments.cov[-1, P, P]),
        end_error=float(abs(moments.mean[-1, P] - model.problem.x0[P_REF])),
        effort=float(effort),
    )


class _Objective:
    """J_HVROC as a picklable callable of log10 weights (so scipy can use worker processes)."""

    def __init__(self, model: HumanModel, settings: HvrocSettings) -> None:
        self.model = model
        self.settings = settings
        self.reference = human_reference(model)
        solution = model.solution
        self.K_A = automation_estimator(
            model.plant, model.problem, solution.L, model.moments, settings.measurement_std
        )
        self.evaluations = 0  # weight vectors evaluated (scipy counts a batch as one call)
        self.human_peak = float(model.moments.cov[:, P, P].max())
        human = human_loop(model.problem, solution.L, solution.K)
        steps, n = solution.L.shape[0], model.plant.A.shape[0]

        def loop(L_A: np.ndarray) -> LinearStochasticSystem:
            gains = AutomationGains(L_A, self.K_A, solution.L)
            return coupled_loop(model.plant, model.problem, solution.L, solution.K, gains, human)

        # The automation's command enters the coupled loop linearly: its transition is affine in
        # L_A and the rest of the loop is the same for every candidate. The loop without
        # automation and one per entry of L_A give every candidate's transition by one product.
        self.zero = loop(np.zeros((steps, 1, n)))
        slopes = [
            (loop(np.broadcast_to(unit, (steps, 1, n))).F - self.zero.F).reshape(steps, -1)
            for unit in np.eye(n)
        ]
        self.F_slope = np.stack(slopes, axis=1)  # (N-1, n, nz * nz)

    def gains(self, log10_weights: np.ndarray) -> np.ndarray:
        """Automation gains (S, N-1, 1, n) for log10 weight rows (S, 4), solved together."""
        weights = 10.0 ** np.asarray(log10_weights, dtype=float)
        model = self.model
        return automation_lqr(
            model.plant,
            weights[:, :2],
            weights[:, 2:],
            model.problem.horizon,
            human_gains=model.solution.L if self.settings.aware else None,
        )

    def moments(self, L_A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Coupled mean (S, N, nz) and covariance (S, N, nz, nz) of stacked L_A, together."""
        zero = self.zero
        steps, nz = zero.F.shape[0], zero.F.shape[1]
        # Built time-major, as the product gives it, and handed over as a view: each step's
        # transitions of the whole batch are then one contiguous block, and nothing is copied.
        F = (np.swapaxes(L_A[:, :, 0, :], 0, 1) @ self.F_slope).reshape(
            steps, L_A.shape[0], nz, nz
        )
        F += zero.F[:, np.newaxis]
        return propagate_stacked(np.swapaxes(F, 0, 1), zero.M, zero.W, zero.mean0, zero.cov0)

    def ratio_arrays(
        self, L_A: np.ndarray, mean: np.ndarray, cov: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Return the fields of :class:`Ratios` (S,) for stacked L_A and their coupled moments."""
        reference, N = self.reference, self.model.problem.horizon
        n = self.model.plant.A.shape[0]
        var_p = cov[:, :, P, P]
        estimate = slice(2 * n, 3 * n)
        second = cov[:, :, estimate, estimate] + (
            mean[:, :, estimate, np.newaxis] * mean[:, :, np.newaxis, estimate]
        )
        effort = control_energy(L_A, second).sum(axis=-1)
        return {
            'mid_var': var_p[:, N // 2] / reference.var_mid,
            'peak_var': var_p.max(axis=1) / self.human_peak,
            'end_var': var_p[:, -1] / reference.var_end,
            'end_error': np.abs(mean[:, -1, P] - self.model.problem.x0[P_REF])
            / reference.end_error,
            'effort': effort / reference.effort,
        }

    def ratios(self, gains: AutomationGains) -> Ratios:
        """Achieved ratios of one automation's gains."""
        L_A = gains.L_A[np.newaxis]
        arrays = self.ratio_arrays(L_A, *self.moments(L_A))
        return Ratios(**{name: float(value[0]) for name, value in arrays.items()})

    def value(self, ratios: dict[str, np.ndarray]) -> np.ndarray:
        """J of ratio arrays (the fields of :class:`Ratios`)."""
        s, settings = self.settings.s, self.settings
        return (
            s[0] * (ratios['mid_var'] - 1.0) ** 2
            + s[1] * ratios['mid_var'] ** 2
            + s[2] * (ratios['end_var'] - settings.rho_end) ** 2
            + s[3] * ratios['end_error'] ** 2
            + settings.s_eff * ratios['effort']
        )

    def __call__(self, log10_weights: np.ndarray) -> float | np.ndarray:
        """J of log10 weights (4,), or of each column of (4, S): scipy's vectorized form."""
        weights = np.asarray(log10_weights, dtype=float)
        with np.errstate(all='ignore'):
            L_A = self.gains(weights.reshape(N_WEIGHTS, -1).T)
            self.evaluations += L_A.shape[0]
            values = self.value(self.ratio_arrays(L_A, *self.moments(L_A)))
        values = np.where(np.isfinite(values), values, _DIVERGED)
        return values if weights.ndim == 2 else float(values[0])

    def result(self, log10_weights: np.ndarray, evaluations: int) -> 'HvrocResult':
        """Gains, coupled moments, ratios and objective of one weight vector (4,)."""
        L_A = self.gains(log10_weights[np.newaxis])
        gains = AutomationGains(L_A[0], self.K_A, self.model.solution.L)
        mean, cov = self.moments(L_A)
        ratios = self.ratio_arrays(L_A, mean, cov)
        return HvrocResult(
            gains,
            log10_weights,
            float(self.value(ratios)[0]),
            Ratios(**{name: float(value[0]) for name, value in ratios.items()}),
            Moments(mean[0], cov[0]),
            evaluations,
        )


def evaluate(
    model: HumanModel, settings: HvrocSettings, log10_weights: np.ndarray
) -> HvrocResult:
    """Gains, coupled moments, ratios and objective for given log10 weights (4,)."""
    weights = as_array(log10_weights, (N_WEIGHTS,), 'log10_weights')
    return _Objective(model, settings).result(weights, 1)


def ratios_with_gains(
    model: HumanModel, settings: HvrocSettings, gains: AutomationGains
) -> Ratios:
    """Return the ratios of fixed gains acting with ``model``'s human (exact coupled moments).

    E.g. gains synthesised for an identified model, evaluated with the true one.
    """
    return _Objective(model, settings).ratios(gains)


@one_blas_thread
def synthesize(
    model: HumanModel, settings: HvrocSettings, progress: Callable[[int], None] | None = None
) -> HvrocResult:
    """Minimise J_HVROC over log10 weights: differential evolution, then a bounded local polish.

    Parameters
    ----------
    model : HumanModel
        The subject's solved human-alone model.
    settings : HvrocSettings
    progress : callable, optional
        Told the steps done (of ``settings.maxiter`` generations plus the polish) after each.

    Returns
    -------
    HvrocResult
        Reproducible for a given ``settings.seed``, and the same for any ``settings.workers``:
        each generation is evaluated as a whole (deferred updating), in one batch or by the
        worker processes.
    """
    objective = _Objective(model, settings)
    bounds = [tuple(settings.bounds_log10)] * N_WEIGHTS
    generations = 0

    def generation_done(intermediate_result: scipy.optimize.OptimizeResult) -> None:
        nonlocal generations
        generations += 1
        if progress is not None:
            progress(generations)

    result = scipy.optimize.differential_evolution(
        objective,
        bounds,
        popsize=settings.popsize,
        maxiter=settings.maxiter,
        seed=settings.seed,
        polish=False,
        tol=settings.tol,
        workers=settings.workers,
        updating='deferred',
        vectorized=settings.workers == 1,
        callback=generation_done,
    )
    polished = scipy.optimize.minimize(
        objective, result.x, method='L-BFGS-B', bounds=bounds, options={'maxiter': 200}
    )
    if progress is not None:
        progress(settings.maxiter + 1)
    best = polished if polished.fun < result.fun else result
    # Worker processes evaluate copies of the objective; scipy counts theirs (not a batch's).
    in_workers = 0 if settings.workers == 1 else int(result.nfev)
    return objective.result(np.asarray(best.x), objective.evaluations + in_workers)


def synthesize_variants(
    model: HumanModel,
    settings: Mapping[str, HvrocSettings],
    *,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
) -> dict[str, HvrocResult]:
    """Synthesise several variants (e.g. 'high' and 'low') for one model, side by side.

    Parameters
    ----------
    model : HumanModel
    settings : mapping
        The settings of each variant, by name.
    workers : int
        Processes at most: with more than one, this process synthesises the first share of the
        variants and processes forked from it the others (each search is Python around small
        matrices, so threads would not run them side by side). Where fork is not available
        they run one after the other here.
    progress : callable, optional
        Told the steps done over all variants (each variant's generations and polish, as
        :func:`synthesize` counts them) whenever one of them moves on.

    Returns
    -------
    dict
        The :func:`synthesize` result of each variant, in the order of ``settings``: the same
        for any ``workers``.
    """
    names = list(settings)
    done = dict.fromkeys(names, 0)

    def advance(told: tuple[str, int]) -> None:
        name, steps = told
        done[name] = steps
        if progress is not None:
            progress(sum(done.values()))

    processes = min(max(workers, 1), len(names)) if can_fork() else 1
    shares = [{n: settings[n] for n in names[index::processes]} for index in range(processes)]
    results: dict[str, HvrocResult] = {}
    with ExitStack() as stack:
        calls = [stack.enter_context(ForkedCall(_synthesize_forked_share, model, share))
                 for share in shares[1:]]

        def advance_here(told: tuple[str, int]) -> None:
            advance(told)
            for call in calls:  # the forked shares' progress, as it comes
                call.poll(advance)

        results.update(_synthesize_share(advance_here, model, shares[0]))
        for call in calls:
            results.update(call.result(advance))
    return {name: results[name] for name in names}


def _synthesize_forked_share(
    parent: Parent, model: HumanModel, settings: Mapping[str, HvrocSettings],
) -> dict[str, HvrocResult]:
    """:func:`_synthesize_share` in a forked process, telling the caller how it moves on."""
    return _synthesize_share(parent.tell, model, settings)


def _synthesize_share(
    tell: Callable[[tuple[str, int]], None], model: HumanModel,
    settings: Mapping[str, HvrocSettings],
) -> dict[str, HvrocResult]:
    """Synthesise each variant of ``settings`` in turn; ``tell`` (name, steps) as each moves on."""
    return {
        name: synthesize(model, variant, progress=lambda steps, name=name: tell((name, steps)))
        for name, variant in settings.items()
    }


def end_variance_floor(plant: Plant, Omega_xi: np.ndarray) -> float:
    """Lower bound [m^2] on the final position variance for any deterministic automation.

    u_A enters through B_A and needs d steps to reach p, d the relative degree of p
    (smallest d with e_p' A^(d-1) B_A != 0; d = 3 for B_A = e_f: f, then v, then p). The process
    noise of the last d transitions is drawn after the last input that can still move p_(N-1), is
    independent of everything before, and so adds its variance whatever the automation does::

        floor = sum_{k=0}^{d-1} (A^k Omega_xi A^k')_pp

    For B_A on the mass (d = 2) this is about 2 sigma_1^2 (docs/science.md, 'HVROC synthesis').

    Parameters
    ----------
    plant : Plant
    Omega_xi : (n, n) ndarray
        Additive process noise covariance.
    """
    A = plant.A
    power = np.eye(A.shape[0])
    floor = 0.0
    while True:
        floor += float((power @ Omega_xi @ power.T)[P, P])
        if abs((power @ plant.B_A)[P, 0]) > 0:
            return floor
        power = A @ power
