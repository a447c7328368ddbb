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


def settling_time(p: np.ndarray, reach: float, dt: float, fraction: float, dwell: float) -> float:
    """First time [s] a trajectory (N,) stays within ``fraction`` of |reach| of p_ref ``dwell`` s.

    Returns NaN if it never settles inside the recording (a timeout: reported, not imputed).
    """
    inside = np.abs(np.asarray(p) - reach) <= fraction * abs(reach)
    needed = max(round(dwell / dt), 1)
    run = 0
    for index, flag in enumerate(inside):
        run = run + 1 if flag else 0
        if run == needed:
            return float((index - needed + 1) * dt)
    return float('nan')


def onset_time(v: np.ndarray, dt: float, fraction: float) -> float:
    """First time [s] the speed exceeds ``fraction`` of its peak (threshold rule)."""
    speed = np.abs(np.asarray(v))
    if speed.max() <= 0:
        return float('nan')
    return float(np.argmax(speed > fraction * speed.max()) * dt)


def reach_metrics(
    p: np.ndarray,
    v: np.ndarray,
    reach: float,
    dt: float,
    *,
    tolerance: float = 0.05,
    dwell: float = 0.2,
    onset_fraction: float = 0.05,
    f: np.ndarray | None = None,
) -> dict:
    """Objective metrics of repeated reaches on a common time base aligned to the target switch.

    Parameters
    ----------
    p, v : (M, N) ndarray
        Position [m] (re-referenced to each trial's start) and velocity [m/s] of M trials.
    reach : float
        p_ref [m].
    dt : float
        Sample time [s].
    tolerance : float
        Target band as a fraction of |reach| (time to target, settling).
    dwell : float
        Time [s] inside the band that counts as settled.
    onset_fraction : float
        Movement onset: speed above this fraction of the trial's peak speed.
    f : (M, N) ndarray, optional
        Force on the mass [N]; with it the result has ``effort``.

    Returns
    -------
    dict
        ``n_trials``; ``mean_p``, ``var_p`` (N,) lists; ``peak_var_p`` [m^2] and ``peak_var_time``
        [s]; ``end_var_p`` [m^2] (at the last sample); ``time_to_target`` [s] (first entry of the
        mean into the band, the model's definition); ``movement_time`` [s] (mean over trials of
        settling minus onset, settled trials only) with ``movement_time_trials`` and ``timeouts``;
        ``end_error`` [m] (|mean p at the last sample - reach|); with ``f``, ``effort`` [N^2 s]
        (mean over trials of sum_t f_t^2 dt).
    """
    p, v = np.asarray(p, dtype=float), np.asarray(v, dtype=float)
    mean, var = p.mean(axis=0), p.var(axis=0, ddof=1) if p.shape[0] > 1 else np.zeros(p.shape[1])
    peak_var, peak_time = peak(var, dt)
    movement = np.array([
        settling_time(trial_p, reach, dt, tolerance, dwell)
        - onset_time(trial_v, dt, onset_fraction)
        for trial_p, trial_v in zip(p, v, strict=True)
    ])
    settled = movement[np.isfinite(movement)]
    extra = {} if f is None else {'effort': float((np.asarray(f, dtype=float) ** 2).sum(axis=1)
                                                 .mean() * dt)}
    return {
        'n_trials': int(p.shape[0]),
        'mean_p': mean.tolist(),
        'var_p': var.tolist(),
        'peak_var_p': peak_var,
        'peak_var_time': peak_time,
        'end_var_p': float(var[-1]),
        'time_to_target': time_to_target(mean, reach, dt, tolerance),
        'movement_time': float(settled.mean()) if settled.size else float('nan'),
        'movement_time_trials': int(settled.size),
        'timeouts': int(p.shape[0] - settled.size),
        'end_error': float(abs(mean[-1] - reach)),
        **extra,
    }
