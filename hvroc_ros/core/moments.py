"""Exact mean and covariance of a closed loop with additive and multiplicative noise.

The recursion of the Lemma of Kille et al. (arXiv 2405.03502), for any gains; see docs/science.md,
'HVROC synthesis'.

Every closed loop of the project (human alone over z = [x, xhat_H]; human with automation over
z = [x, xhat_H, xhat_A]) is written in one form::

    z_{t+1} = F_t z_t + sum_j eps_{j,t} M_{j,t} z_t + w_t,   w_t ~ N(0, W_t),  eps ~ N(0, 1)

with all noises independent and white. Then, exactly, m_{t+1} = F_t m_t and
P_{t+1} = F_t P_t F_t' + W_t + sum_j M_{j,t} (P_t + m_t m_t') M_{j,t}'.
"""

from dataclasses import dataclass

import numpy as np

from hvroc_ros.core.lqs import LQSProblem


@dataclass(frozen=True)
class LinearStochasticSystem:
    """A time-varying linear system with multiplicative noise over z (size nz).

    Attributes
    ----------
    F : (N-1, nz, nz) ndarray
        Mean transition.
    M : (N-1, J, nz, nz) ndarray
        Multiplicative noise directions, one per scalar unit-variance noise.
    W : (N-1, nz, nz) ndarray
        Additive noise covariance.
    mean0 : (nz,) ndarray
    cov0 : (nz, nz) ndarray
    """

    F: np.ndarray
    M: np.ndarray
    W: np.ndarray
    mean0: np.ndarray
    cov0: np.ndarray


@dataclass(frozen=True)
class Moments:
    """First and second central moments over the horizon.

    Attributes
    ----------
    mean : (N, nz) ndarray
    cov : (N, nz, nz) ndarray
    """

    mean: np.ndarray
    cov: np.ndarray

    def second_moment(self) -> np.ndarray:
        """Return E[z z'] (N, nz, nz)."""
        return self.cov + np.einsum('ta,tb->tab', self.mean, self.mean)


def propagate_moments(system: LinearStochasticSystem) -> Moments:
    """Propagate mean and covariance exactly over the horizon.

    Parameters
    ----------
    system : LinearStochasticSystem

    Returns
    -------
    Moments
        With mean (N, nz) and cov (N, nz, nz); N = len(system.F) + 1.
    """
    return propagate_moments_batch([system])[0]


def propagate_moments_batch(systems: list[LinearStochasticSystem]) -> list[Moments]:
    """Propagate several systems of one size together (one recursion over stacked arrays).

    Parameters
    ----------
    systems : list of LinearStochasticSystem
        All with the same horizon, nz and number of multiplicative directions.

    Returns
    -------
    list of Moments
    """
    mean, cov = propagate_stacked(
        np.stack([system.F for system in systems]),
        np.stack([system.M for system in systems]),
        np.stack([system.W for system in systems]),
        np.stack([system.mean0 for system in systems]),
        np.stack([system.cov0 for system in systems]),
    )
    return [Moments(mean[i], cov[i]) for i in range(len(systems))]


def propagate_stacked(
    F: np.ndarray, M: np.ndarray, W: np.ndarray, mean0: np.ndarray, cov0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Propagate b systems given as arrays; M, W, mean0 and cov0 may be shared by all.

    Parameters
    ----------
    F : (b, N-1, nz, nz) ndarray
    M : (b, N-1, J, nz, nz) or (N-1, J, nz, nz) ndarray
    W : (b, N-1, nz, nz) or (N-1, nz, nz) ndarray
    mean0 : (b, nz) or (nz,) ndarray
    cov0 : (b, nz, nz) or (nz, nz) ndarray

    Returns
    -------
    mean : (b, N, nz) ndarray
    cov : (b, N, nz, nz) ndarray
    """
    batch, steps, nz = F.shape[0], F.shape[1], F.shape[2]
    mean = np.empty((batch, steps + 1, nz))
    cov = np.empty((batch, steps + 1, nz, nz))
    mean[:, 0] = mean0
    cov[:, 0] = cov0
    F_T = np.swapaxes(F, -1, -2)
    # The multiplicative noise acts from few entries of z onto few others (the human's command
    # and perception); its sum runs on those rows and columns only.
    used = M != 0
    rows = np.flatnonzero(used.any(axis=-1).reshape(-1, nz).any(axis=0))
    columns = np.flatnonzero(used.any(axis=-2).reshape(-1, nz).any(axis=0))
    M_used = M[..., rows[:, np.newaxis], columns]
    M_used_T = np.swapaxes(M_used, -1, -2)
    block = np.ix_(rows, rows)
    shared = M.ndim == 4 and rows.size > 0
    if shared:
        # M shared by all systems (the synthesis's candidates): the sum is linear in E_t, so one
        # operator per step, G_t vec(E) = sum_j M_j E M_j', takes the whole batch in one product
        # (per-system M would make building the operators cost more than they save).
        J, r, c = M_used.shape[1:]
        U = M_used.reshape(steps, J, r * c)
        G = (U.mT @ U).reshape(steps, r, c, r, c).transpose(0, 2, 4, 1, 3).reshape(
            steps, c * c, r * r
        )
        taken = (columns[:, np.newaxis] * nz + columns).reshape(-1)
        put = (rows[:, np.newaxis] * nz + rows).reshape(-1)
    for t in range(steps):
        m_t, P_t = mean[:, t], cov[:, t]
        P_next = F[:, t] @ P_t @ F_T[:, t] + W[..., t, :, :]
        if shared:
            m_used = m_t[:, columns]
            E_t = P_t.reshape(batch, -1)[:, taken] + (
                m_used[:, :, np.newaxis] * m_used[:, np.newaxis, :]
            ).reshape(batch, -1)
            P_next.reshape(batch, -1)[:, put] += E_t @ G[t]
        elif rows.size:
            E_t = (P_t + m_t[:, :, np.newaxis] * m_t[:, np.newaxis, :])[:, columns][:, :, columns]
            noise = M_used[..., t, :, :, :] @ E_t[:, np.newaxis] @ M_used_T[..., t, :, :, :]
            P_next[(slice(None), *block)] += noise.sum(axis=1)
        mean[:, t + 1] = (F[:, t] @ m_t[:, :, np.newaxis])[:, :, 0]
        # Symmetric part, written in place: round-off would break the symmetry.
        symmetric = np.add(P_next, np.swapaxes(P_next, -1, -2), out=cov[:, t + 1])
        symmetric *= 0.5
    return mean, cov


def cross_covariance_batch(
    systems: list[LinearStochasticSystem], moments: list[Moments], columns: list[int]
) -> np.ndarray:
    """Covariance across time of selected entries of z, Cov(z_t[columns], z_s[columns]).

    The noises of step t are zero-mean and independent of z_s for s <= t, so exactly
    Cov(z_{t+1}, z_s) = F_t Cov(z_t, z_s), i.e. Cov(z_t, z_s) = F_{t-1} ... F_s P_s.

    Parameters
    ----------
    systems : list of LinearStochasticSystem
        As for :func:`propagate_moments_batch`.
    moments : list of Moments
        Their moments, in the same order.
    columns : list of int
        The c selected entries of z.

    Returns
    -------
    (b, N, c, N, c) ndarray
        Entry [i, t, a, s, b] is Cov(z_t[columns[a]], z_s[columns[b]]) of system i.
    """
    F = np.stack([system.F for system in systems])
    P = np.stack([moment.cov for moment in moments])
    batch, steps, c = P.shape[0], P.shape[1], len(columns)
    covariance = np.empty((batch, steps, c, steps, c))
    # lagged[:, s] = Cov(z_t, z_s[columns]) (nz, c) for s <= t, carried forward one t at a time.
    lagged = np.empty((batch, steps, P.shape[2], c))
    for t in range(steps):
        if t:
            lagged[:, :t] = F[:, t - 1, np.newaxis] @ lagged[:, :t]
        lagged[:, t] = P[:, t][:, :, columns]
        block = lagged[:, : t + 1][:, :, columns, :]  # (b, s, c_t, c_s)
        covariance[:, t, :, : t + 1, :] = np.transpose(block, (0, 2, 1, 3))
        covariance[:, : t + 1, :, t, :] = np.swapaxes(block, -1, -2)
    return covariance


def human_loop(problem: LQSProblem, L: np.ndarray, K: np.ndarray) -> LinearStochasticSystem:
    """Build the human-alone closed loop over z = [x, xhat] for any gains.

    Parameters
    ----------
    problem : LQSProblem
    L : (N-1, m, n) ndarray
        Control gains, u_t = -L[t] xhat_t.
    K : (N-1, n, k) ndarray
        Filter gains.

    Returns
    -------
    LinearStochasticSystem
        Over z (2n), with J = c + d multiplicative directions.
    """
    A, B, H, C, D = problem.A, problem.B, problem.H, problem.C, problem.D
    steps, n = L.shape[0], A.shape[0]
    BL = B @ L  # (N-1, n, n)
    KH = K @ H
    F = np.zeros((steps, 2 * n, 2 * n))
    F[:, :n, :n] = A
    F[:, :n, n:] = -BL
    F[:, n:, :n] = KH
    F[:, n:, n:] = A - BL - KH
    c, d = C.shape[0], D.shape[0]
    M = np.zeros((steps, c + d, 2 * n, 2 * n))
    # Control-dependent noise C_i u = -C_i L xhat enters the state row.
    M[:, :c, :n, n:] = -np.einsum('inm,tmk->tink', C, L)
    # State-dependent sensory noise D_j x enters the estimate through K.
    M[:, c:, n:, :n] = np.einsum('tnk,jkl->tjnl', K, D)
    W = np.zeros((steps, 2 * n, 2 * n))
    W[:, :n, :n] = problem.Omega_xi
    W[:, n:, n:] = K @ problem.Omega_omega @ K.transpose(0, 2, 1) + problem.Omega_eta
    mean0 = np.r_[problem.x0, problem.x0]
    cov0 = np.zeros((2 * n, 2 * n))
    cov0[:n, :n] = problem.Sigma0
    return LinearStochasticSystem(F, M, W, mean0, cov0)


def expected_cost(problem: LQSProblem, L: np.ndarray, moments: Moments) -> float:
    """Human cost E[J] from the moments of the human-alone loop.

    Parameters
    ----------
    problem : LQSProblem
    L : (N-1, m, n) ndarray
    moments : Moments
        Of ``human_loop(problem, L, K)``; the first n entries of z are x, the next n are xhat.
    """
    n = problem.A.shape[0]
    second = moments.second_moment()
    Exx, Ehh = second[:, :n, :n], second[:-1, n : 2 * n, n : 2 * n]
    state_cost = np.einsum('tab,tba->', problem.Q, Exx)
    effort = np.einsum('tma,mk,tkb,tba->', L, problem.R, L, Ehh)
    return float(state_cost + effort)


def control_energy(L: np.ndarray, second_moment: np.ndarray) -> np.ndarray:
    """Return E[u_t' u_t] (N-1,) for u_t = -L[t] s_t, given E[s s'] (N or N-1, n, n).

    Leading batch axes of both (L (b, N-1, m, n), E[s s'] (b, N, n, n)) give (b, N-1).
    """
    steps = L.shape[-3]
    return np.einsum('...tma,...tmb,...tba->...t', L, L, second_moment[..., :steps, :, :])
