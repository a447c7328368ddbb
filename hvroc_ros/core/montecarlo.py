"""Sampling the LQS human step by step: the simulated participant and batched Monte Carlo.

Trials run as columns: a state batch has shape (n, n_trials). All randomness comes from an explicit
``np.random.Generator``.
"""

from dataclasses import dataclass, field

import numpy as np

from hvroc_ros.core.automation import AutomationAgent, AutomationGains
from hvroc_ros.core.lqs import LQSProblem
from hvroc_ros.core.plant import Plant


def covariance_root(cov: np.ndarray) -> np.ndarray:
    """Return R (a, a) with R R' = cov, for cov PSD and possibly singular (scaled eigenvectors).

    A noise's covariance is the same at every step, so its root is computed once per sampler:
    the eigendecomposition costs several times the draw itself.
    """
    eigenvalues, eigenvectors = np.linalg.eigh(cov)
    return eigenvectors * np.sqrt(np.clip(eigenvalues, 0.0, None))


def _gaussian(root: np.ndarray, size: int, rng: np.random.Generator) -> np.ndarray:
    """Draw ``size`` columns from N(0, root root'). Returns (a, size)."""
    return root @ rng.standard_normal((root.shape[0], size))


@dataclass
class LQSAgent:
    """The LQS human as an agent: noisy perception, non-adaptive filter and feedback controller.

    The agent keeps its estimate xhat (n, n_trials); the caller owns the true state and the clock.
    One transition t -> t+1 is ``u = command(t)``, then the world moves, ``observe(t, x_t)`` folds
    in the measurement of the state at t (taken before the move) together with ``u``.

    Attributes
    ----------
    problem : LQSProblem
    L : (N-1, m, n) ndarray
    K : (N-1, n, k) ndarray
    rng : numpy.random.Generator
    n_trials : int
    """

    problem: LQSProblem
    L: np.ndarray
    K: np.ndarray
    rng: np.random.Generator
    n_trials: int = 1
    _omega_root: np.ndarray = field(init=False, repr=False)
    _eta_root: np.ndarray | None = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._omega_root = covariance_root(self.problem.Omega_omega)
        self._eta_root = (covariance_root(self.problem.Omega_eta)
                          if np.any(self.problem.Omega_eta) else None)
        self.reset()

    def reset(self, x0: np.ndarray | None = None) -> None:
        """Start a new reach; the agent believes the state is ``x0`` (default problem.x0)."""
        start = self.problem.x0 if x0 is None else np.asarray(x0, dtype=float)
        self.xhat = np.repeat(start[:, np.newaxis], self.n_trials, axis=1)

    def command(self, t: int) -> np.ndarray:
        """Return u_t = -L[t] xhat_t, shape (m, n_trials)."""
        return -self.L[t] @ self.xhat

    def sense(self, x: np.ndarray) -> np.ndarray:
        """Return the noisy perception H x + omega + sum_j eps_j D_j x of x (n, n_trials)."""
        problem, rng = self.problem, self.rng
        y = problem.H @ x + _gaussian(self._omega_root, self.n_trials, rng)
        if problem.D.shape[0]:
            eps = rng.standard_normal((problem.D.shape[0], self.n_trials))
            y += np.einsum('jkn,nt,jt->kt', problem.D, x, eps)
        return y

    def observe(self, t: int, y: np.ndarray, u: np.ndarray) -> None:
        """Advance the estimate over t -> t+1 with measurement y_t (k, n_trials) and command u."""
        problem = self.problem
        innovation = y - problem.H @ self.xhat
        self.xhat = problem.A @ self.xhat + problem.B @ u + self.K[t] @ innovation
        if self._eta_root is not None:
            self.xhat += _gaussian(self._eta_root, self.n_trials, self.rng)


class ProcessNoise:
    """The motor noise of ``problem``: xi + sum_i eps_i C_i u for a command batch u.

    Parameters
    ----------
    problem : LQSProblem
    """

    def __init__(self, problem: LQSProblem) -> None:
        self.C = problem.C
        self._xi_root = covariance_root(problem.Omega_xi)

    def __call__(self, u: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Return the noise (n, n_trials) for commands u (m, n_trials)."""
        n_trials = u.shape[1]
        noise = _gaussian(self._xi_root, n_trials, rng)
        if self.C.shape[0]:
            eps = rng.standard_normal((self.C.shape[0], n_trials))
            noise += np.einsum('inm,mt,it->nt', self.C, u, eps)
        return noise


@dataclass(frozen=True)
class Trajectories:
    """Sampled trials.

    Attributes
    ----------
    x : (N, n, n_trials) ndarray
        True states.
    xhat : (N, n, n_trials) ndarray
        The human's estimates.
    u : (N-1, m, n_trials) ndarray
        Human commands.
    """

    x: np.ndarray
    xhat: np.ndarray
    u: np.ndarray


def sample_human_trials(
    problem: LQSProblem,
    L: np.ndarray,
    K: np.ndarray,
    n_trials: int,
    rng: np.random.Generator,
) -> Trajectories:
    """Monte-Carlo trials of the human-alone loop.

    Parameters
    ----------
    problem : LQSProblem
    L : (N-1, m, n) ndarray
    K : (N-1, n, k) ndarray
    n_trials : int
    rng : numpy.random.Generator

    Returns
    -------
    Trajectories
    """
    return _sample(problem, L, K, n_trials, rng, None, None)


def sample_coupled_trials(
    plant: Plant,
    problem: LQSProblem,
    L: np.ndarray,
    K: np.ndarray,
    gains: AutomationGains,
    n_trials: int,
    rng: np.random.Generator,
) -> Trajectories:
    """Monte-Carlo trials of the human with the automation acting through B_A.

    Parameters
    ----------
    plant : Plant
    problem : LQSProblem
        Human-alone problem.
    L : (N-1, 1, n) ndarray
    K : (N-1, n, k) ndarray
        The human's gains.
    gains : AutomationGains
    n_trials : int
    rng : numpy.random.Generator

    Returns
    -------
    Trajectories
        ``u`` holds the human's commands; the automation's are not kept.
    """
    return _sample(problem, L, K, n_trials, rng, plant, gains)


def _sample(
    problem: LQSProblem,
    L: np.ndarray,
    K: np.ndarray,
    n_trials: int,
    rng: np.random.Generator,
    plant: Plant | None,
    gains: AutomationGains | None,
) -> Trajectories:
    """Sample trials from the raw equations; with ``gains`` the automation acts through B_A."""
    steps = L.shape[0]
    n, m = problem.B.shape
    human = LQSAgent(problem, L, K, rng, n_trials)
    automation = None
    if gains is not None:
        automation = AutomationAgent(plant, gains, n_trials)
        automation.reset(problem.x0)
    x = np.empty((steps + 1, n, n_trials))
    xhat = np.empty_like(x)
    u = np.empty((steps, m, n_trials))
    x[0] = problem.x0[:, np.newaxis] + _gaussian(covariance_root(problem.Sigma0), n_trials, rng)
    xhat[0] = human.xhat
    process_noise = ProcessNoise(problem)
    for t in range(steps):
        u[t] = human.command(t)
        y = human.sense(x[t])
        x[t + 1] = problem.A @ x[t] + problem.B @ u[t] + process_noise(u[t], rng)
        if automation is not None:
            u_A = automation.command(t)
            automation.observe(t, plant.H_A @ x[t], u_A)
            x[t + 1] += plant.B_A @ u_A
        human.observe(t, y, u[t])
        xhat[t + 1] = human.xhat
    return Trajectories(x, xhat, u)
