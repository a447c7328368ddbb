"""Reference values computed independently of this package, in the units they were printed in.

They come from a direct numpy implementation of Todorov's (2005) recursions and of the exact
moments, cross-checked by Monte Carlo (40 000 trials), under the conventions of docs/science.md.

Each table entry keeps the value as printed; ``printed_tolerance`` turns the number of printed
digits into an absolute tolerance (half a unit in the last place), because several values are
rounded more coarsely than the rtol 1e-4 the tests otherwise use.
"""

from decimal import Decimal

import numpy as np

from hvroc_ros.core.human import SubjectParameters, human_problem
from hvroc_ros.core.lqs import LQSProblem

# Todorov's (2005) reaching example.
TODOROV = {
    'iterations': 7,
    'first_costs': (2.79427e-3, 1.21287e-3, 1.20359e-3),
    'expected_cost': 1.2035827e-3,
    'terminal_mean_p': 0.08863,  # m
    'terminal_sd_p': 7.065e-3,  # m
    'peak_mean_v': 0.625,  # m/s
    'peak_mean_v_sample': 15,
}

# The paper's subject, human alone, error-coordinate Q_N. Keyed by horizon N.
# (iterations are left out: they depend on the stopping rule, which the table does not state.)
SUBJECT_TABLE = {
    50: {'E_J': '0.058046', 'E_pN': '0.1133', 'sd_pN_cm': '2.135', 'max_sd_cm': '2.135',
         'max_sd_sample': 49, 'sd_mid_cm': '1.669', 'peak_Ev': '0.363'},
    100: {'E_J': '0.030269', 'E_pN': '0.2291', 'sd_pN_cm': '1.570', 'max_sd_cm': '1.823',
          'max_sd_sample': 41, 'sd_mid_cm': '1.714', 'peak_Ev': '0.496'},
    150: {'E_J': '0.028199', 'E_pN': '0.2376', 'sd_pN_cm': '1.360', 'max_sd_cm': '1.681',
          'max_sd_sample': 63, 'sd_mid_cm': '1.609', 'peak_Ev': '0.307'},
    200: {'E_J': '0.027863', 'E_pN': '0.2390', 'sd_pN_cm': '1.334', 'max_sd_cm': '1.723',
          'max_sd_sample': 87, 'sd_mid_cm': '1.684', 'peak_Ev': '0.215'},
}
SUBJECT_N100 = {
    'var_p_mid': 2.9365e-4,  # m^2, Omega^p at N/2
    'var_p_end': 2.4662e-4,  # m^2
    'end_error': 1.0948e-2,  # m, |E p_N - p_ref|
    'sum_E_uH2': 5.691e5,  # N^2
    'sd_cm_at': {25: 1.37, 50: 1.71, 75: 1.37, 99: 1.57},
}

# The paper's identified subject (section "Numerical example").
PAPER_SUBJECT = SubjectParameters(
    R=3.43e-9,
    Q_N=np.array([1.0, 0.253, 34.2, 0.0, 0.0]),
    sigma=np.array([1.8e-3, 1.10e-5, 1.63e-2, 1.68e-2, 1.61e-2, 4.12e-2, 1.53e-2, 1.25, 1.4e-3]),
)


def printed_tolerance(printed: str) -> float:
    """Return half a unit in the last printed digit of ``printed``."""
    exponent = Decimal(printed).as_tuple().exponent
    return 0.5 * 10.0**exponent


def todorov_problem(*, control_noise: float = 0.5) -> LQSProblem:
    """Todorov's (2005) reaching example: m = 1, b = 0, T = 30, R = 1e-5/T."""
    dt, tau, horizon = 0.01, 0.04, 30
    A = np.array([
        [1, dt, 0, 0, 0],
        [0, 1, dt, 0, 0],
        [0, 0, 1 - dt / tau, dt / tau, 0],
        [0, 0, 0, 1 - dt / tau, 0],
        [0, 0, 0, 0, 1.0],
    ])
    B = np.array([[0], [0], [0], [dt / tau], [0.0]])
    d = np.array([[1, 0, 0, 0, -1], [0, 0.2, 0, 0, 0], [0, 0, 0.02, 0, 0.0]])
    Q = np.zeros((horizon, 5, 5))
    Q[-1] = d.T @ d
    return LQSProblem(
        A=A, B=B, H=np.eye(3, 5), C=(control_noise * B)[np.newaxis], D=np.zeros((0, 3, 5)),
        Q=Q, R=np.array([[1e-5 / horizon]]), Omega_xi=np.zeros((5, 5)),
        Omega_omega=np.diag((0.5 * np.array([0.02, 0.2, 1.0])) ** 2),
        Omega_eta=np.zeros((5, 5)), x0=np.array([0, 0, 0, 0, 0.1]), Sigma0=np.zeros((5, 5)),
    )


def subject_problem(horizon: int = 100) -> LQSProblem:
    return human_problem(PAPER_SUBJECT, horizon=horizon)
