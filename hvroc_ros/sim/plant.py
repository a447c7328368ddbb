"""The simulated mass-damper in world coordinates, with the automation's share of the force.

The seed's force row is f_{t+1} = (1 - dt/tau2) f_t + (dt/tau2) g_t + u_A,t (B_A = e_f). The
human's force reaches the handle from outside, so by linearity f = f_H + f_A with

    f_H,{t+1} = (1 - dt/tau2) f_H,t + (dt/tau2) g_t + xi_3     (owned by the human side)
    f_A,{t+1} = (1 - dt/tau2) f_A,t + u_A,t                    (owned here)

and the plant integrates p, v from the total f (rows p and v of the core's ``A``):

    p_{t+1} = p_t + dt v_t + xi_1,    v_{t+1} = (1 - dt d/m) v_t + (dt/m) f_t + xi_2.

xi_1, xi_2 (sigma_1, sigma_2 of the subject model) are the simulated participant's motor noise,
but they move the mass, not the handle force, so they are injected here: only on the N-1
transitions of a trial and only when the sim is told to (``--sim-human``), from its own seeded
generator. Statistically this is exactly the model's process noise on p and v.
"""

import numpy as np

from hvroc_ros.core.plant import F, P, Plant, V


class SplitForcePlant:
    """State p [m], v [m/s], f_A, f_H [N] of the simulated object, stepped at ``plant.dt``.

    Parameters
    ----------
    plant : Plant
        Matrices from :func:`hvroc_ros.core.plant.build_plant` (m, d, tau2, dt are used).
    position : float
        Initial world position [m].
    noise_std : (2,) array_like
        Per-step std of the process noise on p [m] and v [m/s] (sigma_1, sigma_2).
    rng : numpy.random.Generator, optional
        Required if ``noise_std`` is not zero.
    """

    def __init__(
        self,
        plant: Plant,
        position: float,
        noise_std: tuple[float, float] = (0.0, 0.0),
        rng: np.random.Generator | None = None,
    ) -> None:
        self.plant = plant
        self.noise_std = np.asarray(noise_std, dtype=float)
        if np.any(self.noise_std < 0) or not np.all(np.isfinite(self.noise_std)):
            raise ValueError(f'noise_std: must be finite and >= 0, got {noise_std!r}')
        if np.any(self.noise_std > 0) and rng is None:
            raise ValueError('rng: a generator is needed when noise_std is not zero')
        self.rng = rng
        self._rows = plant.A[[P, V]]  # (2, 5): p and v of the next state
        self._f_decay = float(plant.A[F, F])
        self._u_gain = float(plant.B_A[F, 0])
        self.p = float(position)
        self.v = 0.0
        self.f_A = 0.0
        self.f_H = 0.0

    @property
    def effort(self) -> float:
        """Total force on the mass f = f_H + f_A [N]."""
        return self.f_H + self.f_A

    def automation_share(self) -> tuple[float, float]:
        """Return (c, g) of the automation's force share after the next step, f_A = c + g u_A."""
        return self._f_decay * self.f_A, self._u_gain

    def step(self, u_A: float, f_H_next: float, *, noisy: bool = False) -> None:
        """Advance one sample: p, v from the current f; f_A from u_A [N]; f_H := f_H_next [N]."""
        x = np.array([self.p, self.v, self.effort, 0.0, 0.0])
        p, v = self._rows @ x
        if noisy and self.rng is not None:
            p, v = np.array([p, v]) + self.noise_std * self.rng.standard_normal(2)
        self.p, self.v = float(p), float(v)
        self.f_A = self._f_decay * self.f_A + self._u_gain * u_A
        self.f_H = float(f_H_next)

    def reset(self, position: float) -> None:
        """Place the mass at rest at ``position`` [m] with no automation force (trial start)."""
        self.p = float(position)
        self.v = 0.0
        self.f_A = 0.0
