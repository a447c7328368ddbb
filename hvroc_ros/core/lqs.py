"""Todorov's (2005) iterative solver of the linear-quadratic sensorimotor (LQS) problem.

The model (Todorov 2005, Neural Computation 17(5); his convention C_i in R^{n x m})::

    x_{t+1} = A x_t + B u_t + xi_t + sum_i eps_i C_i u_t
    y_t     = H x_t + omega_t + sum_j eps_j D_j x_t
    xhat_{t+1} = A xhat_t + B u_t + K_t (y_t - H xhat_t) + eta_t,   u_t = -L_t xhat_t

with cost E[x_N' Q_N x_N + sum_{t<N} (x_t' Q_t x_t + u_t' R u_t)]. Time runs over N state samples
(index 0..N-1) and N-1 transitions; gains are stored as (N-1, ...) arrays, L[t] and K[t]
acting on the transition t -> t+1.
"""

from collections.abc import Callable
from dataclasses import dataclass, field
from types import SimpleNamespace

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
        check_symmetric_psd(checked['Q'], 'Q')
        for name, value in checked.items():
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def trusted(cls, **arrays: np.ndarray) -> 'LQSProblem':
        """Return the problem of ``arrays``, all fields, without checking them.

        For arrays the core builds from a checked subject: the identification builds hundreds of
        problems, and the checks would cost it more than their solves' first pass.
        """
        problem = object.__new__(cls)
        for name, value in arrays.items():
            value = np.asarray(value, dtype=float)
            value.setflags(write=False)
            object.__setattr__(problem, name, value)
        return problem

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


def _sandwich_operator(mats: np.ndarray) -> np.ndarray:
    """Return G (b, a, a, a2*a2) with sum_i mats_i X mats_i' = G vec(X), for mats (b, c, a, a2).

    The noise sums are linear in X, so each pass builds its operator once and applies it with one
    small matmul per time step instead of c products and a sum.
    """
    batch, _, a, a2 = mats.shape
    return np.einsum('bipr,biqs->bpqrs', mats, mats).reshape(batch, a, a, a2 * a2)


def _apply(operator: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Return the stack G vec(X) (b, a, a) for an operator (b, a, a, q*q) and X (b, q, q)."""
    return (operator @ matrix.reshape(matrix.shape[0], 1, -1, 1))[..., 0]


def _symmetric(matrix: np.ndarray) -> np.ndarray:
    """Return the symmetric part of a stack of square matrices (round-off would break symmetry)."""
    return 0.5 * (matrix + matrix.mT)


def _solve_right(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Return matrix^-1 rhs for stacks (b, m, m) and (b, m, q); pinv where singular."""
    if matrix.shape[-1] == 1:
        return rhs / matrix
    try:
        return np.linalg.solve(matrix, rhs)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(matrix) @ rhs


def _stack(problems: list[LQSProblem]) -> SimpleNamespace:
    """Stack the arrays of several problems of one structure on a leading batch axis."""
    first = problems[0]
    for index, problem in enumerate(problems[1:], start=1):
        for name in LQSProblem.__dataclass_fields__:
            if getattr(problem, name).shape != getattr(first, name).shape:
                raise DimensionError(
                    f'problems[{index}].{name}: shape {getattr(problem, name).shape} differs '
                    f'from problems[0].{name} {getattr(first, name).shape}'
                )
    return SimpleNamespace(**{
        name: np.stack([getattr(problem, name) for problem in problems])
        for name in LQSProblem.__dataclass_fields__
    })


def _controller_pass(P: SimpleNamespace, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Optimal control gains for fixed filters (Todorov 2005; his kalman_lqg.m), for a stack.

    Parameters
    ----------
    P : SimpleNamespace
        The stacked arrays of b problems (:func:`_stack`).
    K : (b, N-1, n, k) ndarray
        Filter gains.

    Returns
    -------
    L : (b, N-1, m, n) ndarray
    expected_cost : (b,) ndarray
        E[J] of each (L, K) pair.
    """
    A, B, R = P.A, P.B, P.R
    batch, steps = K.shape[0], K.shape[1]
    n, m = B.shape[1], B.shape[2]
    A_T, B_T, K_T = A.mT, B.mT, K.mT
    control_noise = _sandwich_operator(P.C.mT)  # X (n, n) -> sum_i C_i' X C_i (m, m)
    sensory_noise = _sandwich_operator(P.D.mT)  # Y (k, k) -> sum_j D_j' Y D_j (n, n)
    # Everything that depends on K alone is computed for all t at once.
    closed = A[:, np.newaxis] - K @ P.H[:, np.newaxis]
    closed_T = closed.mT
    estimator_noise = (P.Omega_xi + P.Omega_eta)[:, np.newaxis] + K @ (
        P.Omega_omega[:, np.newaxis] @ K_T
    )
    L = np.empty((batch, steps, m, n))
    # The value function's noise terms are summed over t once the recursion is done.
    Sx_history = np.empty((batch, steps, n, n))
    Se_history = np.empty((batch, steps, n, n))
    Sx = P.Q[:, -1].copy()
    Se = np.zeros_like(Sx)
    for t in range(steps - 1, -1, -1):
        Sx_history[:, t] = Sx
        Se_history[:, t] = Se
        SxB = Sx @ B
        A_T_SxB = A_T @ SxB
        M = R + B_T @ SxB + _apply(control_noise, Sx + Se)
        L_t = _solve_right(M, A_T_SxB.mT)
        L[:, t] = L_t
        A_T_SxBL = A_T_SxB @ L_t
        Se_next = A_T_SxBL + closed_T[:, t] @ Se @ closed[:, t]
        Sx_next = P.Q[:, t] + A_T @ Sx @ A - A_T_SxBL
        Sx = _symmetric(Sx_next + _apply(sensory_noise, K_T[:, t] @ Se @ K[:, t]))
        Se = _symmetric(Se_next)
    s = np.sum(Sx_history * P.Omega_xi[:, np.newaxis], axis=(1, 2, 3)) + np.sum(
        Se_history * estimator_noise, axis=(1, 2, 3)
    )
    x0 = P.x0[:, :, np.newaxis]
    cost = (x0.mT @ Sx @ x0)[:, 0, 0] + np.sum((Sx + Se) * P.Sigma0, axis=(1, 2)) + s
    return L, cost


def _filter_pass(P: SimpleNamespace, L: np.ndarray) -> np.ndarray:
    """Optimal non-adaptive filter gains for fixed controls (Todorov 2005; his kalman_lqg.m).

    Parameters
    ----------
    P : SimpleNamespace
        The stacked arrays of b problems (:func:`_stack`).
    L : (b, N-1, m, n) ndarray
        Control gains.

    Returns
    -------
    K : (b, N-1, n, k) ndarray
    """
    A, B, H = P.A, P.B, P.H
    batch, steps = L.shape[0], L.shape[1]
    n, k = A.shape[1], H.shape[1]
    A_T, H_T, L_T = A.mT, H.mT, L.mT
    sensory_noise = _sandwich_operator(P.D)  # X (n, n) -> sum_j D_j X D_j' (k, k)
    control_noise = _sandwich_operator(P.C)  # Y (m, m) -> sum_i C_i Y C_i' (n, n)
    closed_control = A[:, np.newaxis] - B[:, np.newaxis] @ L
    closed_control_T = closed_control.mT
    K = np.empty((batch, steps, n, k))
    Se = P.Sigma0.copy()
    Sxhat = P.x0[:, :, np.newaxis] * P.x0[:, np.newaxis, :]
    Sxe = np.zeros_like(Se)
    eta = P.Omega_eta
    process = P.Omega_xi + eta
    sensory = P.Omega_omega
    for t in range(steps):
        second_moment = Se + Sxhat + Sxe + Sxe.mT
        SeA_T = Se @ A_T
        innovation = H @ Se @ H_T + sensory + _apply(sensory_noise, second_moment)
        K_t = _solve_right(innovation.mT, H @ SeA_T).mT
        K[:, t] = K_t
        AL, AL_T = closed_control[:, t], closed_control_T[:, t]
        KH = K_t @ H
        A_KH = A - KH
        KHSeA = KH @ SeA_T
        Se_next = process + A_KH @ SeA_T + _apply(control_noise, L[:, t] @ Sxhat @ L_T[:, t])
        cross = AL @ Sxe @ KH.mT
        Sxhat_next = eta + KHSeA + AL @ Sxhat @ AL_T + cross + cross.mT
        Sxe = AL @ Sxe @ A_KH.mT - eta
        Se = _symmetric(Se_next)
        Sxhat = _symmetric(Sxhat_next)
    return K


def solve_lqs_batch(
    problems: list[LQSProblem],
    *,
    rtol: float = 1e-12,
    max_iterations: int = 100,
    atol: float = 0.0,
    raise_on_failure: bool = True,
    initial_filter: np.ndarray | None = None,
    lockstep: bool = False,
    agree: Callable[[bool], bool] | None = None,
) -> list[LQSSolution]:
    """Solve several LQS problems of one structure together (see :func:`solve_lqs`).

    The recursions run on stacked arrays, so b problems cost little more than one: this is what
    the identification and synthesis loops use. Each problem stops on its own criterion; its
    gains, cost and iteration count are those :func:`solve_lqs` returns for it alone.

    Parameters
    ----------
    problems : list of LQSProblem
        All with the same dimensions and horizon.
    rtol, max_iterations, atol, raise_on_failure
        As in :func:`solve_lqs`.
    initial_filter : (N-1, n, k) or (b, N-1, n, k) ndarray, optional
        Filter gains to start from instead of the LQG filter (a warm start from a nearby
        problem's solution saves iterations; the result agrees to the tolerance, not exactly).
    lockstep : bool
        Iterate every problem until all have met the criterion, so that all take the same number
        of iterations from the same start. Finite differences across the batch then see a smooth
        function of the problems' data: stopping each problem on its own adds a jump of the
        size of the tolerance, which a small difference step magnifies.
    agree : callable, optional
        With ``lockstep``, for a batch split over several calls (e.g. in two processes):
        ``agree(done)`` is told whether this call's problems have all met the criterion, after
        every iteration, and returns whether every call's have. The split batch then iterates as
        the whole batch would.

    Returns
    -------
    list of LQSSolution
    """
    if not problems:
        return []
    P = _stack(list(problems))
    batch, steps = len(problems), problems[0].horizon - 1
    m, n = P.B.shape[2], P.A.shape[1]
    if initial_filter is None:
        K = _filter_pass(P, np.zeros((batch, steps, m, n)))
    else:
        K = np.broadcast_to(initial_filter, (batch, steps, n, P.H.shape[1])).copy()
    L = np.zeros((batch, steps, m, n))
    history: list[np.ndarray] = []
    done = np.zeros(batch, dtype=bool)
    iterations = np.zeros(batch, dtype=int)
    # The passes run on the problems not done yet only: each problem's arithmetic is its own, so
    # it gets the gains it would get in any batch, and a batch with one slow problem costs what
    # that problem costs once the others have stopped.
    active = np.arange(batch)
    P_active, K_active = P, K
    for _ in range(max_iterations):
        L_new, cost_new = _controller_pass(P_active, K_active)
        L[active], K[active] = L_new, K_active
        cost = history[-1].copy() if history else np.empty(batch)
        cost[active] = cost_new
        iterations[active] += 1
        if history:
            done[active] = np.abs(history[-1][active] - cost_new) <= np.maximum(
                rtol * np.abs(cost_new), atol
            )
            if lockstep:
                done[:] = done.all() if agree is None else agree(bool(done.all()))
        history.append(cost)
        if done.all():
            break
        if done[active].any():
            active = np.flatnonzero(~done)
            P_active = SimpleNamespace(**{name: value[active] for name, value in vars(P).items()})
        K_active = _filter_pass(P_active, L[active])
    else:
        K[active] = K_active
        if raise_on_failure:
            change = np.abs(history[-2] - history[-1]) if len(history) > 1 else np.inf
            raise ConvergenceError(
                f'LQS solver did not converge in {max_iterations} iterations '
                f'(last cost change {np.max(change):.3e})'
            )
    costs = np.array(history)
    return [
        LQSSolution(L[i], K[i], float(costs[-1, i]), int(iterations[i]), costs[: iterations[i], i])
        for i in range(batch)
    ]


def solve_lqs(
    problem: LQSProblem,
    *,
    rtol: float = 1e-12,
    max_iterations: int = 100,
    atol: float = 0.0,
    raise_on_failure: bool = True,
) -> LQSSolution:
    """Alternate controller and filter passes to convergence (as Todorov's kalman_lqg.m does).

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
    return solve_lqs_batch(
        [problem],
        rtol=rtol,
        max_iterations=max_iterations,
        atol=atol,
        raise_on_failure=raise_on_failure,
    )[0]
