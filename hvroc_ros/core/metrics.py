"""Objective metrics of a reach, from mean and variance trajectories (model or data)."""

import numpy as np


def time_to_target(mean_p: np.ndarray, reach: float, dt: float, fraction: float = 0.05) -> float:
    """First time [s] the mean position is within ``fraction`` of the reach distance of p_ref.

    Parameters
    ----------
    mean_p : (N,) ndarray
        Mean position [m] in the reach's displacement frame (0 at the start).
    reach : float
        p_ref [m].
    dt : float
        Sample time [s]; sample i is at time i * dt.
    fraction : float
        Tolerance as a fraction of |reach|.

    Returns
    -------
    float
        The time, or NaN if the mean never gets that close.
    """
    inside = np.flatnonzero(np.abs(np.asarray(mean_p) - reach) <= fraction * abs(reach))
    return float(inside[0] * dt) if inside.size else float('nan')


def peak(values: np.ndarray, dt: float) -> tuple[float, float]:
    """Return (maximum, time [s] of the maximum) of a sampled trajectory (N,)."""
    index = int(np.argmax(values))
    return float(values[index]), index * dt
