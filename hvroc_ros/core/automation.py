"""HVROC automation, lower level: time-variant control law, state estimator, coupled moments.

Conventions (docs/science.md, 'HVROC synthesis'): the automation acts through B_A =
e_f, measures y_A = H_A x = [p, v] and runs its own time-variant estimator whose internal model
predicts the human's input by certainty equivalence, u_H ~ -L_H,t xhat_A. The human's gains are the
human-alone LQS solution and the human's internal model ignores u_A.
"""

from dataclasses import dataclass

import numpy as np

from hvroc_ros.core._validate import as_array
from hvroc_ros.core.exceptions import DimensionError
from hvroc_ros.core.lqs import LQSProblem
from hvroc_ros.core.moments import LinearStochasticSystem, Moments, human_loop
from hvroc_ros.core.plant import P, Plant, V, error_coordinates


@dataclass(frozen=True)
class AutomationGains:
    """Time-indexed gains of the automation for one reach.

    Attributes
    ----------
    L_A : (N-1, 1, n) ndarray
        Control gains, u_A,t = -L_A[t] xhat_A,t [N].
    K_A : (N-1, n, 2) ndarray
        Estimator (predictor) gains on the measured [p, v].
    L_H : (N-1, 1, n) ndarray
        The human gains the estimator assumes (certainty equivalence).
    """

    L_A: np.ndarray
    K_A: np.ndarray
    L_H: np.ndarray

    def __post_init__(self) -> None:
        L_A = as_array(self.L_A, (None, 1, None), 'L_A')
        steps, n = L_A.shape[0], L_A.shape[2]
        checked = {
            'L_A': L_A,
            'K_A': as_array(self.K_A, (steps, n, 2), 'K_A'),
            'L_H': as_array(self.L_H, (steps, 1, n), 'L_H'),
        }
        for name, value in checked.items():
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def horizon(self) -> int:
        """Number of state samples N the gains cover."""
        return self.L_A.shape[0] + 1


def automation_lqr(
    plant: Plant,
    running_weights: np.ndarray,
    terminal_weights: np.ndarray,
    horizon: int,
    *,
    r_A: float = 1.0,
    human_gains: np.ndarray | None = None,
) -> np.ndarray:
    """Finite-horizon LQR of the automation on the plant (docs/science.md, 'HVROC synthesis').

    Cost sum_t (e_t' Q e_t + r_A u_A,t^2) + e_N' Q_N e_N on e = [p - p_ref, v], with
    Q = diag(running_weights) for t < N-1 and Q_N = diag(terminal_weights).

    Parameters
    ----------
    plant : Plant
    running_weights, terminal_weights : (2,) or (S, 2) array_like
        Weights on p - p_ref [1/m^2] and v [s^2/m^2], >= 0; with a leading axis, S weight
        pairs are solved together (one recursion over stacked arrays).
    horizon : int
        State samples N.
    r_A : float
        Effort weight [1/N^2]; the scale is redundant with the weights, so fix it to 1.
    human_gains : (N-1, 1, n) ndarray, optional
        If given, plan on A - B_H L_H,t (the "aware" variant); else on A.

    Returns
    -------
    L_A : (N-1, 1, n) ndarray, or (S, N-1, 1, n) for stacked weights
    """
    shape = (None, 2) if np.ndim(running_weights) == 2 else (2,)
    running = as_array(running_weights, shape, 'running_weights').reshape(-1, 2)
    terminal = as_array(terminal_weights, shape, 'terminal_weights').reshape(-1, 2)
    if running.shape != terminal.shape:
        raise DimensionError(
            f'terminal_weights: {terminal.shape[0]} rows, running_weights {running.shape[0]}'
        )
    T = error_coordinates()[[P, V]]
    Q_run = np.einsum('ai,sa,aj->sij', T, running, T)
    S = np.einsum('ai,sa,aj->sij', T, terminal, T)
    A, B = plant.A, plant.B_A
    n = A.shape[0]
    L_A = np.empty((running.shape[0], horizon - 1, 1, n))
    for t in range(horizon - 2, -1, -1):
        A_t = A if human_gains is None else A - plant.B_H @ human_gains[t]
        SB = S @ B
        # Scalar input: (r + B'SB) is 1 x 1; dividing avoids a solve with weights up to 1e30.
        L_t = (SB.mT @ A_t) / (r_A + B.T @ SB)
        L_A[:, t] = L_t
        # Joseph form: a sum of PSD terms. The short form Q + A'S(A - BL) cancels catastrophically
        # once S is ~1e16 times Q (weights up to 1e30 are in the search box).
        closed = A_t - B @ L_t
        S = Q_run + r_A * L_t.mT @ L_t + closed.mT @ S @ closed
        S = 0.5 * (S + S.mT)
    return L_A if len(shape) == 2 else L_A[0]


def automation_estimator(
    plant: Plant,
    problem: LQSProblem,
    L_H: np.ndarray,
    human_moments: Moments,
    measurement_std: np.ndarray,
) -> np.ndarray:
    """Time-variant predictor gains K_A of the automation's estimator.

    The estimator's model is x_{t+1} = (A - B_H L_H,t) x_t + B_A u_A,t + w_t. Its process noise w
    stands for everything that model leaves out of the human, at its human-alone size: the additive
    process noise, the control-dependent noise and the human's own estimation error seen through
    L_H, all taken from the human-alone moments. Measurements are y_A = H_A x + v, v ~ N(0,
    diag(measurement_std^2)).

    Parameters
    ----------
    plant : Plant
    problem : LQSProblem
        The human-alone problem (its Omega_xi, C and x0 are used).
    L_H : (N-1, 1, n) ndarray
    human_moments : Moments
        Of the human-alone loop over [x, xhat_H].
    measurement_std : (2,) array_like
        Std of the p [m] and v [m/s] measurements, > 0.

    Returns
    -------
    K_A : (N-1, n, 2) ndarray
    """
    std = as_array(measurement_std, (2,), 'measurement_std')
    if np.any(std <= 0):
        raise DimensionError('measurement_std: both entries must be > 0')
    A, B_H, H = plant.A, plant.B_H, plant.H_A
    n = A.shape[0]
    R_meas = np.diag(std**2)
    steps = L_H.shape[0]
    second = human_moments.second_moment()
    cov = human_moments.cov
    K_A = np.empty((steps, n, 2))
    Sigma = np.zeros((n, n))
    for t in range(steps):
        BL = B_H @ L_H[t]
        A_t = A - BL
        xhat_second = second[t, n:, n:]
        human_error = cov[t, :n, :n] + cov[t, n:, n:] - cov[t, :n, n:] - cov[t, n:, :n]
        W = (
            problem.Omega_xi
            + np.einsum('inm,mk,kl,ipl->np', problem.C, L_H[t], xhat_second, problem.C @ L_H[t])
            + BL @ human_error @ BL.T
        )
        innovation = H @ Sigma @ H.T + R_meas
        K_t = np.linalg.solve(innovation.T, H @ Sigma @ A_t.T).T
        K_A[t] = K_t
        Sigma = A_t @ Sigma @ (A_t - K_t @ H).T + W
        Sigma = 0.5 * (Sigma + Sigma.T)
    return K_A


def coupled_loop(
    plant: Plant,
    problem: LQSProblem,
    L_H: np.ndarray,
    K_H: np.ndarray,
    gains: AutomationGains,
    human: LinearStochasticSystem | None = None,
) -> LinearStochasticSystem:
    """Build the human-automation closed loop over z = [x, xhat_H, xhat_A] for any gains.

    Extends :func:`hvroc_ros.core.moments.human_loop` by the automation's estimator block; with
    L_A = 0 the [x, xhat_H] blocks are exactly the human-alone loop.

    Parameters
    ----------
    plant : Plant
    problem : LQSProblem
        Human-alone problem (B = B_H, H = H_H).
    L_H : (N-1, 1, n) ndarray
    K_H : (N-1, n, k) ndarray
    gains : AutomationGains
    human : LinearStochasticSystem, optional
        ``human_loop(problem, L_H, K_H)``, if already built: the synthesis couples many gains
        with one human.

    Returns
    -------
    LinearStochasticSystem
        Over z (3n).
    """
    if gains.L_A.shape[0] != L_H.shape[0]:
        raise DimensionError(
            f'gains: cover {gains.horizon} samples but the human model {L_H.shape[0] + 1}'
        )
    human = human_loop(problem, L_H, K_H) if human is None else human
    n = plant.A.shape[0]
    steps = L_H.shape[0]
    nz = 3 * n
    F = np.zeros((steps, nz, nz))
    F[:, : 2 * n, : 2 * n] = human.F
    B_A_L_A = plant.B_A @ gains.L_A
    K_A_H_A = gains.K_A @ plant.H_A
    F[:, :n, 2 * n :] = -B_A_L_A
    F[:, 2 * n :, :n] = K_A_H_A
    F[:, 2 * n :, 2 * n :] = plant.A - plant.B_H @ gains.L_H - B_A_L_A - K_A_H_A
    M = np.zeros((steps, human.M.shape[1], nz, nz))
    M[:, :, : 2 * n, : 2 * n] = human.M
    W = np.zeros((steps, nz, nz))
    W[:, : 2 * n, : 2 * n] = human.W
    mean0 = np.r_[human.mean0, problem.x0]
    cov0 = np.zeros((nz, nz))
    cov0[: 2 * n, : 2 * n] = human.cov0
    return LinearStochasticSystem(F, M, W, mean0, cov0)


@dataclass
class AutomationAgent:
    """The automation as a step-by-step controller with its estimator (batch of trials as columns).

    One transition t -> t+1: ``u = command(t)``, then ``observe(t, y_t, u)`` with the measured
    [p, v] of the state at t. After the horizon the automation holds zero output.
    """

    plant: Plant
    gains: AutomationGains
    n_trials: int = 1

    def __post_init__(self) -> None:
        self.reset(np.zeros(self.plant.A.shape[0]))

    def reset(self, x0: np.ndarray) -> None:
        """Start a reach with estimate ``x0`` (n,), in the reach's displacement frame."""
        self.xhat = np.repeat(np.asarray(x0, dtype=float)[:, np.newaxis], self.n_trials, axis=1)

    def command(self, t: int) -> np.ndarray:
        """Return u_A,t (1, n_trials) [N]; zero outside the horizon."""
        if not 0 <= t < self.gains.L_A.shape[0]:
            return np.zeros((1, self.n_trials))
        return -self.gains.L_A[t] @ self.xhat

    def observe(self, t: int, y: np.ndarray, u: np.ndarray) -> None:
        """Advance the estimate over t -> t+1 with measured [p, v] y (2, n_trials) and u_A,t."""
        if not 0 <= t < self.gains.L_A.shape[0]:
            return
        plant = self.plant
        predicted_human = -plant.B_H @ self.gains.L_H[t] @ self.xhat
        innovation = y - plant.H_A @ self.xhat
        self.xhat = (
            plant.A @ self.xhat + plant.B_A @ u + predicted_human + self.gains.K_A[t] @ innovation
        )
