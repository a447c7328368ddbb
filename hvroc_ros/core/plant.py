"""The 1-D mass-damper with the human muscle filter (paper eqs. sys_p, sys_v, sys_f, sys_g).

State x = [p, v, f, g, p_ref] in the displacement frame of one reach: p = 0 at the start target and
p_ref = target - start (docs/science.md, 'The plant').
"""

from dataclasses import dataclass

import numpy as np

from hvroc_ros.core._validate import check_positive
from hvroc_ros.core.exceptions import ParameterError

STATE_NAMES = ('p', 'v', 'f', 'g', 'p_ref')
P, V, F, G, P_REF = range(5)
N_STATES = 5


@dataclass(frozen=True)
class PlantParameters:
    """Physical parameters of the simulated object and the muscle filter.

    Attributes
    ----------
    dt : float
        Sample time [s].
    mass : float
        Simulated mass m [kg].
    damping : float
        Viscous damping d [kg/s].
    tau1, tau2 : float
        Muscle filter time constants [s]; tau1 acts on g (activation), tau2 on f (force).
    """

    dt: float = 0.01
    mass: float = 50.0
    damping: float = 75.0
    tau1: float = 0.04
    tau2: float = 0.04

    def __post_init__(self) -> None:
        for name in ('dt', 'mass', 'tau1', 'tau2'):
            check_positive(getattr(self, name), name)
        if not np.isfinite(self.damping) or self.damping < 0:
            raise ParameterError(f'damping: must be a finite number >= 0, got {self.damping!r}')


@dataclass(frozen=True)
class Plant:
    """Discrete-time matrices of the plant, Euler-discretised at ``dt``.

    Attributes
    ----------
    A : (5, 5) ndarray
        State transition.
    B_H : (5, 1) ndarray
        Human input (neural activation u_H, enters g).
    B_A : (5, 1) ndarray
        Automation input u_A [N], enters f directly: B_A = e_f, as the paper writes it.
    H_H : (3, 5) ndarray
        Human perception of p, v, f.
    H_A : (2, 5) ndarray
        Automation measurement of p, v.
    """

    parameters: PlantParameters
    A: np.ndarray
    B_H: np.ndarray
    B_A: np.ndarray
    H_H: np.ndarray
    H_A: np.ndarray

    @property
    def dt(self) -> float:
        """Sample time [s]."""
        return self.parameters.dt


def build_plant(parameters: PlantParameters | None = None) -> Plant:
    """Build the discretised plant matrices from physical parameters.

    Parameters
    ----------
    parameters : PlantParameters, optional
        Defaults to the study's values (dt 0.01 s, m 50 kg, d 75 kg/s, tau1 = tau2 = 0.04 s).

    Returns
    -------
    Plant
        Frozen matrices; see :class:`Plant` for shapes.
    """
    params = parameters or PlantParameters()
    dt = params.dt
    A = np.eye(N_STATES)
    A[P, V] = dt
    A[V, V] = 1.0 - dt * params.damping / params.mass
    A[V, F] = dt / params.mass
    A[F, F] = 1.0 - dt / params.tau2
    A[F, G] = dt / params.tau2
    A[G, G] = 1.0 - dt / params.tau1
    B_H = np.zeros((N_STATES, 1))
    B_H[G, 0] = dt / params.tau1
    B_A = np.zeros((N_STATES, 1))
    B_A[F, 0] = 1.0
    H_H = np.eye(3, N_STATES)
    H_A = np.eye(2, N_STATES)
    for matrix in (A, B_H, B_A, H_H, H_A):
        matrix.setflags(write=False)
    return Plant(params, A, B_H, B_A, H_H, H_A)


def error_coordinates() -> np.ndarray:
    """Return T (5, 5) mapping x to error coordinates [p - p_ref, v, f, g, p_ref]."""
    T = np.eye(N_STATES)
    T[P, P_REF] = -1.0
    return T
