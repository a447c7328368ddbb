"""The study's LQS human: subject parameters and their LQS problem.

See docs/science.md, 'The human model (LQS)'; the subject is the paper's (Kille, Varga, Hohmann).
"""

from dataclasses import dataclass, field

import numpy as np

from hvroc_ros.core._validate import as_array, check_positive
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.core.lqs import LQSProblem, LQSSolution, solve_lqs
from hvroc_ros.core.moments import Moments, human_loop, propagate_moments
from hvroc_ros.core.plant import (
    N_STATES,
    P_REF,
    Plant,
    PlantParameters,
    build_plant,
    error_coordinates,
)

N_SIGMA = 9
N_TERMINAL_WEIGHTS = 5


@dataclass(frozen=True)
class SubjectParameters:
    """Identified cost and noise parameters of one participant, with the grid they belong to.

    Attributes
    ----------
    R : float
        Effort weight R_H on u_H.
    Q_N : (5,) ndarray
        Terminal weights on [p - p_ref, v, f, g, p_ref] (error coordinates: docs/science.md,
        'The plant').
    sigma : (9,) ndarray
        sigma_1..4 process std on p [m], v [m/s], f [N], g; sigma_5..7 sensory std on p, v, f;
        sigma_8 control-dependent (C_1 = sigma_8 B_H); sigma_9 state-dependent
        (D_j = sigma_9 e_j e_j' H_H, j = 1..3).
    horizon : int
        Number of state samples N of one reach.
    reach : float
        p_ref [m] of the modelled reach (target - start).
    plant : PlantParameters
        Sample time and physical parameters the identification assumed.
    """

    R: float
    Q_N: np.ndarray
    sigma: np.ndarray
    horizon: int = 100
    reach: float = 0.24
    plant: PlantParameters = field(default_factory=PlantParameters)

    def __post_init__(self) -> None:
        check_positive(self.R, 'cost.R')
        Q_N = as_array(self.Q_N, (N_TERMINAL_WEIGHTS,), 'cost.Q_N')
        sigma = as_array(self.sigma, (N_SIGMA,), 'noise.sigma')
        if np.any(Q_N < 0):
            raise ParameterError('cost.Q_N: weights must be >= 0')
        if np.any(sigma < 0):
            raise ParameterError('noise.sigma: standard deviations must be >= 0')
        if int(self.horizon) != self.horizon or self.horizon < 2:
            raise ParameterError(f'horizon: must be an integer >= 2, got {self.horizon!r}')
        if not np.isfinite(self.reach):
            raise ParameterError('reach: must be finite')
        Q_N.setflags(write=False)
        sigma.setflags(write=False)
        object.__setattr__(self, 'Q_N', Q_N)
        object.__setattr__(self, 'sigma', sigma)
        object.__setattr__(self, 'horizon', int(self.horizon))

    @property
    def dt(self) -> float:
        """Sample time [s]."""
        return self.plant.dt


def initial_state(reach: float) -> np.ndarray:
    """Return x_0 (5,) at rest at the start of a reach of ``reach`` metres."""
    x0 = np.zeros(N_STATES)
    x0[P_REF] = reach
    return x0


def human_problem(
    subject: SubjectParameters,
    plant: Plant | None = None,
    *,
    horizon: int | None = None,
    literal_terminal_cost: bool = False,
    check: bool = True,
) -> LQSProblem:
    """Build the human-alone LQS problem of a subject.

    Parameters
    ----------
    subject : SubjectParameters
    plant : Plant, optional
        Defaults to ``build_plant(subject.plant)``.
    horizon : int, optional
        Overrides ``subject.horizon``.
    literal_terminal_cost : bool
        Apply Q_N as a literal diagonal on [p, v, f, g, p_ref] instead of error coordinates. Only
        for the convention guard: the optimal human then does not move.
    check : bool
        Check the problem's arrays (:class:`LQSProblem`). The identification builds hundreds
        of problems from its own parameters, positive by construction, and skips it.

    Returns
    -------
    LQSProblem
        With B = B_H, H = H_H, C (1, 5, 1), D (3, 3, 5), Q (N, 5, 5) zero but for Q[N-1].
    """
    plant = plant or build_plant(subject.plant)
    N = subject.horizon if horizon is None else horizon
    s = subject.sigma
    T = np.eye(N_STATES) if literal_terminal_cost else error_coordinates()
    Q = np.zeros((N, N_STATES, N_STATES))
    Q[-1] = T.T @ np.diag(subject.Q_N) @ T
    C = (s[7] * plant.B_H)[np.newaxis]
    k = plant.H_H.shape[0]
    D = np.stack([s[8] * np.outer(np.eye(k)[j], np.eye(k)[j]) @ plant.H_H for j in range(k)])
    return (LQSProblem if check else LQSProblem.trusted)(
        A=plant.A,
        B=plant.B_H,
        H=plant.H_H,
        C=C,
        D=D,
        Q=Q,
        R=np.array([[subject.R]]),
        Omega_xi=np.diag(np.r_[s[0:4], 0.0] ** 2),
        Omega_omega=np.diag(s[4:7] ** 2),
        Omega_eta=np.zeros((N_STATES, N_STATES)),
        x0=initial_state(subject.reach),
        Sigma0=np.zeros((N_STATES, N_STATES)),
    )


@dataclass(frozen=True)
class HumanModel:
    """A subject's solved human-alone model: problem, gains and exact moments over [x, xhat].

    Attributes
    ----------
    subject : SubjectParameters
    plant : Plant
    problem : LQSProblem
    solution : LQSSolution
    moments : Moments
        Over z = [x, xhat_H] (2n).
    """

    subject: SubjectParameters
    plant: Plant
    problem: LQSProblem
    solution: LQSSolution
    moments: Moments


def solve_human(subject: SubjectParameters, *, horizon: int | None = None) -> HumanModel:
    """Solve a subject's LQS problem and propagate its exact human-alone moments."""
    plant = build_plant(subject.plant)
    problem = human_problem(subject, plant, horizon=horizon)
    solution = solve_lqs(problem)
    moments = propagate_moments(human_loop(problem, solution.L, solution.K))
    return HumanModel(subject, plant, problem, solution, moments)
