"""Todorov's (2005) iterative solver of the linear-quadratic sensorimotor (LQS) problem.

The model (algorithms.md section 2.1, paper convention C_i in R^{n x m})::

    x_{t+1} = A x_t + B u_t + xi_t + sum_i eps_i C_i u_t
    y_t     = H x_t + omega_t + sum_j eps_j D_j x_t
    xhat_{t+1} = A xhat_t + B u_t + K_t (y_t - H xhat_t) + eta_t,   u_t = -L_t xhat_t

with cost E[x_N' Q_N x_N + sum_{t<N} (x_t' Q_t x_t + u_t' R u_t)]. Time runs over N state samples
(index 0..N-1) and N-1 transitions; gains are stored as (N-1, ...) arrays, L[t] and K[t]
acting on the transition t -> t+1.
"""

from dataclasses import dataclass, field

import numpy as np

from hvroc_ros.core._validate import as_array, check_symmetric_psd
from hvroc_ros.core.exceptions import ConvergenceError, DimensionError, ParameterError


@dataclass(frozen=True)
class LQSProblem:
    """An LQS problem over N state samples.

    Attributes
    ----------
    A : (n, n) ndarray
    B : (n, m) ndarray
    H : (k, n) ndarray
    C : (c, n, m) ndarray
        Control-dependent noise matrices (c may be 0).
    D : (d, k, n) ndarray
        State-dependent sensory noise matrices (d may be 0).
    Q : (N, n, n) ndarray
        State cost; Q[N-1] is the terminal cost Q_N, Q[t] the running cost at sample t.
    R : (m, m) ndarray
        Control cost, applied at samples 0..N-2.
    Omega_xi, Omega_eta : (n, n) ndarray
        Process and internal (estimator) noise covariance.
    Omega_omega : (k, k) ndarray
        Sensory noise covariance.
    x0 : (n,) ndarray
        Initial state mean, known to the estimator (xhat_0 = x0).
    Sigma0 : (n, n) ndarray
        Initial state covariance.
    """

    A: np.ndarray
    B: np.ndarray
    H: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    Omega_xi: np.ndarray
    Omega_omega: np.ndarray
    Omega_eta: np.ndarray
    x0: np.ndarray
    Sigma0: np.ndarray

    def __post_init__(self) -> None:
        A = as_array(self.A, (None, None), 'A')
        n = A.shape[0]
        if A.shape != (n, n):
            raise DimensionError(f'A: expected a square matrix but found {A.shape}')
        B = as_array(self.B, (n, None), 'B')
        m = B.shape[1]
        H = as_array(self.H, (None, n), 'H')
        k = H.shape[0]
        checked = {
            'A': A,
            'B': B,
            'H': H,
            'C': as_array(self.C, (None, n, m), 'C'),
            'D': as_array(self.D, (None, k, n), 'D'),
            'Q': as_array(self.Q, (None, n, n), 'Q'),
            'R': as_array(self.R, (m, m), 'R'),
            'Omega_xi': as_array(self.Omega_xi, (n, n), 'Omega_xi'),
            'Omega_omega': as_array(self.Omega_omega, (k, k), 'Omega_omega'),
            'Omega_eta': as_array(self.Omega_eta, (n, n), 'Omega_eta'),
            'x0': as_array(self.x0, (n,), 'x0'),
            'Sigma0': as_array(self.Sigma0, (n, n), 'Sigma0'),
        }
        if checked['Q'].shape[0] < 2:
            raise ParameterError('Q: the horizon needs at least 2 state samples')
        for name in ('R', 'Omega_xi', 'Omega_omega', 'Omega_eta', 'Sigma0'):
            check_symmetric_psd(checked[name], name)
        for t, Q_t in enumerate(checked['Q']):
            check_symmetric_psd(Q_t, f'Q[{t}]')
        for name, value in checked.items():
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def horizon(self) -> int:
        """Number of state samples N."""
        return self.Q.shape[0]

    def scaled_cost(self, factor: float) -> 'LQSProblem':
        """Return the same problem with Q and R multiplied by ``factor``."""
        return LQSProblem(**{**self.__dict__, 'Q': self.Q * factor, 'R': self.R * factor})


@dataclass(frozen=True)
class LQSSolution:
    """Result of :func:`solve_lqs`.

    Attributes
    ----------
    L : (N-1, m, n) ndarray
        Control gains, u_t = -L[t] xhat_t.
    K : (N-1, n, k) ndarray
        Filter gains.
    expected_cost : float
        E[J] of the returned (L, K) pair, from the value function.
    iterations : int
        Number of controller/filter alternations performed.
    cost_history : (iterations,) ndarray
        E[J] after each controller pass.
    """

    L: np.ndarray
    K: np.ndarray
    expected_cost: float
    iterations: int
    cost_history: np.ndarray = field(repr=False)


def _noise_sum(mats: np.ndarray, middle: np.ndarray) -> np.ndarray:
    """Return sum_i mats[i] @ middle @ mats[i].T for a stack (c, a, b) and middle (b, b)."""
    if mats.shape[0] == 0:
        return np.zeros((mats.shape[1], mats.shape[1]))
    return np.tensordot(mats @ middle, mats, axes=([0, 2], [0, 2]))


def _noise_sum_transposed(mats: np.ndarray, middle: np.ndarray) -> np.ndarray:
    """Return sum_i mats[i].T @ middle @ mats[i] for a stack (c, a, b) and middle (a, a)."""
    if mats.shape[0] == 0:
        return np.zeros((mats.shape[2], mats.shape[2]))
    return np.tensordot(mats, middle @ mats, axes=([0, 1], [0, 1]))


def _solve(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve matrix @ X = rhs, with pinv where matrix is singular (as kalman_lqg.m does)."""
    try:
        return np.linalg.solve(matrix, rhs)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(matrix) @ rhs


def controller_pass(problem: LQSProblem, K: np.ndarray) -> tuple[np.ndarray, float]:
    """Optimal control gains for a fixed filter (algorithms.md section 2.2).

    Parameters
    ----------
    problem : LQSProblem
    K : (N-1, n, k) ndarray
        Filter gains.

    Returns
    -------
    L : (N-1, m, n) ndarray
        Control gains.
    expected_cost : float
        E[J] for (L, K).
    """
    A, B, H, C, D, R = problem.A, problem.B, problem.H, problem.C, problem.D, problem.R
    steps = problem.horizon - 1
    n, m = B.shape
    L = np.empty((steps, m, n))
    Sx = problem.Q[-1].copy()
    Se = np.zeros((n, n))
    s = 0.0
    process = problem.Omega_xi
    estimator_noise = process + problem.Omega_eta
    for t in range(steps - 1, -1, -1):
        K_t = K[t]
        s += np.sum(Sx * process) + np.sum(
            Se * (estimator_noise + K_t @ problem.Omega_omega @ K_t.T)
        )
        SxB = Sx @ B
        M = R + B.T @ SxB + _noise_sum_transposed(C, Sx + Se)
        L_t = _solve(M, SxB.T @ A)
        L[t] = L_t
        closed = A - K_t @ H
        Se_next = A.T @ SxB @ L_t + closed.T @ Se @ closed
        Sx = problem.Q[t] + A.T @ Sx @ (A - B @ L_t) + _noise_sum_transposed(
            D, K_t.T @ Se @ K_t
        )
        Sx = 0.5 * (Sx + Sx.T)
        Se = 0.5 * (Se_next + Se_next.T)
    x0 = problem.x0
    cost = float(x0 @ Sx @ x0 + np.sum((Sx + Se) * problem.Sigma0) + s)
    return L, cost


def filter_pass(problem: LQSProblem, L: np.ndarray) -> np.ndarray:
    """Optimal non-adaptive filter gains for fixed control gains (algorithms.md section 2.3).

    Parameters
    ----------
    problem : LQSProblem
    L : (N-1, m, n) ndarray
        Control gains.

    Returns
    -------
    K : (N-1, n, k) ndarray
        Filter gains.
    """
    A, B, H, C, D = problem.A, problem.B, problem.H, problem.C, problem.D
    steps = problem.horizon - 1
    n, k = A.shape[0], H.shape[0]
    K = np.empty((steps, n, k))
    Se = problem.Sigma0.copy()
    Sxhat = np.outer(problem.x0, problem.x0)
    Sxe = np.zeros((n, n))
    eta = problem.Omega_eta
    for t in range(steps):
        L_t = L[t]
        second_moment = Se + Sxhat + Sxe + Sxe.T
        innovation = H @ Se @ H.T + problem.Omega_omega + _noise_sum(D, second_moment)
        K_t = _solve(innovation.T, H @ Se @ A.T).T
        K[t] = K_t
        closed_control = A - B @ L_t
        closed_filter = A - K_t @ H
        KHSeA = K_t @ H @ Se @ A.T
        Se_next = problem.Omega_xi + eta + closed_filter @ Se @ A.T + _noise_sum(
            C, L_t @ Sxhat @ L_t.T
        )
        cross = closed_control @ Sxe @ H.T @ K_t.T
        Sxhat_next = eta + KHSeA + closed_control @ Sxhat @ closed_control.T + cross + cross.T
        Sxe = closed_control @ Sxe @ closed_filter.T - eta
        Se = 0.5 * (Se_next + Se_next.T)
        Sxhat = 0.5 * (Sxhat_next + Sxhat_next.T)
    return K


def solve_lqs(
    problem: LQSProblem,
    *,
    rtol: float = 1e-12,
    max_iterations: int = 100,
    atol: float = 0.0,
    raise_on_failure: bool = True,
) -> LQSSolution:
    """Alternate controller and filter passes to convergence (algorithms.md section 2.4).

    Starts from the LQG filter (the filter for L = 0, ``kalman_lqg.m``'s Init = 1) and stops when
    |cost_prev - cost| <= max(rtol * |cost|, atol).

    Parameters
    ----------
    problem : LQSProblem
    rtol : float
        Relative tolerance on the change of the expected cost between iterations.
    max_iterations : int
        Cap on controller/filter alternations.
    atol : float
        Absolute tolerance (``kalman_lqg.m`` uses 1e-15 with rtol = 0).
    raise_on_failure : bool
        Raise ConvergenceError if the cap is hit; otherwise return the last iterate.

    Returns
    -------
    LQSSolution

    Raises
    ------
    ConvergenceError
        If the cost has not settled after ``max_iterations`` and ``raise_on_failure`` is set.
    """
    steps = problem.horizon - 1
    m, n = problem.B.shape[1], problem.A.shape[0]
    K = filter_pass(problem, np.zeros((steps, m, n)))
    history: list[float] = []
    for _ in range(max_iterations):
        L, cost = controller_pass(problem, K)
        history.append(cost)
        if len(history) > 1 and abs(history[-2] - cost) <= max(rtol * abs(cost), atol):
            # Stop before the filter update so that L is optimal for K and cost is E[J] of (L, K).
            break
        K = filter_pass(problem, L)
    else:
        if raise_on_failure:
            raise ConvergenceError(
                f'LQS solver did not converge in {max_iterations} iterations '
                f'(last cost change {abs(history[-2] - history[-1]):.3e})'
            )
    return LQSSolution(L, K, history[-1], len(history), np.array(history))
