"""Parity of a robot-driver session: the force the bridge published against the force applied.

A session through a driver (or the driver emulator) records both ends of the force path: what
the participant applied at the flange (``/iiwa/ee_wrench_applied``, force.x along the task axis)
and what the bridge published to the mass (``/hvroc/human/wrench``). Per session and per trial:

- ``lag_s``: the delay of the published force behind the applied one, the peak of their
  cross-correlation (both held between messages, on a 1 ms grid of receive times): a
  first-order low-pass shows up as about its group delay;
- ``gain``, ``bias_n``: the least-squares line published = gain * applied(t - lag) + bias
  (a load bias shows up as the offset, lbr's damped pseudo-inverse as a gain below 1);
- ``residual_rms_n``: the RMS about that line (the estimate's noise, plus what a pure delay
  does not explain of the filter); ``rms_error_n``: published - applied at the same instant,
  what the mass actually got wrong;
- ``input_age_ms``: receive time - stamp of the published forces (median, p95), the age of the
  sim's input when it arrives (the stamp is the driver's measurement time);
- ``first_order``: the fit published = gain * lowpass_tau(applied)(t - delay) + bias, whose
  tau gives the filter's cutoff and whose residual (``noise_rms_n``) the estimate's noise: the
  simulated participant's force changes every step, so the raw residual is mostly the
  filter's smoothing, not noise;
- ``quiet``: where the applied force has been steady for 0.2 s (between reaches), the offset
  (the bias at rest) and the noise of published - applied, free of timing jitter: as its
  standard deviation (``noise_rms_n``) and as 1.4826 times its median absolute deviation
  (``noise_robust_n``, the same for Gaussian noise), which the few samples a stalled machine
  puts at a wrong receive time do not move.

Time bases: the applied force at its receive time (the recorder hears sim_human's message when
the driver does), the published force at its stamp, the driver's measurement time on the same
wall clock; so the lag and the fit describe the driver's own pipeline, and the transport to
the sim is the input age. On a loaded machine receive times jitter by tens of milliseconds
(p99), which would otherwise swamp a 16 ms filter delay.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy  # its subpackages load on first use: the CLI starts without them

from hvroc_ros import contract
from hvroc_ros.analysis.segment import segment
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.bag import bag_info, read_messages, require_closed
from hvroc_ros.trial.events import trial_from_event

GRID_S = 1e-3
MAX_LAG_S = 0.2
MIN_SAMPLES = 20  # published forces a window needs for a fit
MAX_MODEL_S = 0.06  # largest time constant and delay the first-order fit tries
# A driver filters the newest sample in each cycle (y_k = y_k-1 + alpha (x_k - y_k-1)), the
# continuous filter of the same cutoff advanced by one cycle: the fit allows that much lead.
MAX_LEAD_S = 0.012
QUIET_S = 0.2  # the applied force steady this long: more than 10 time constants of 10 Hz
QUIET_RANGE_N = 1.0  # and within this range


class ParityError(HvrocError, ValueError):
    """A bag without both ends of the force path; the message names the bag and the topic."""


@dataclass(frozen=True, eq=False)
class ForceSeries:
    """A force topic as recorded.

    Attributes
    ----------
    time_ns : (n,) ndarray of int
        When the force held [ns], increasing (receive time or stamp, see the module).
    force : (n,) ndarray
        force.x [N].
    age_ns : (n,) ndarray of int
        Receive time - stamp [ns].
    """

    time_ns: np.ndarray
    force: np.ndarray
    age_ns: np.ndarray

    def held(self, times_ns: np.ndarray) -> np.ndarray:
        """Return the newest value at or before each time (NaN before the first)."""
        index = np.searchsorted(self.time_ns, times_ns, side='right') - 1
        values = self.force[np.clip(index, 0, None)]
        return np.where(index >= 0, values, np.nan)


@dataclass(frozen=True, eq=False)
class ParityRecording:
    """What parity needs of a bag: both forces and the trials' windows of receive time."""

    applied: ForceSeries
    published: ForceSeries
    trials: list[tuple[int, int, int]]  # (trial index, first, last state received [ns])


def estimate_lag(
    applied: ForceSeries, published: ForceSeries, start_ns: int, stop_ns: int,
    *, max_lag_s: float = MAX_LAG_S, grid_s: float = GRID_S,
) -> float:
    """Return the lag [s] (0 .. max_lag_s) maximising the cross-correlation in a window."""
    grid = np.arange(start_ns, stop_ns, round(grid_s * 1e9))
    target = published.held(grid)
    lags = np.arange(round(max_lag_s / grid_s) + 1)
    source = applied.held(grid[:, None] - lags[None, :] * round(grid_s * 1e9))
    usable = np.isfinite(target)[:, None] & np.isfinite(source)
    scores = np.full(lags.size, -np.inf)
    for k in lags:
        ok = usable[:, k]
        if ok.sum() < MIN_SAMPLES:
            continue
        x, y = source[ok, k] - source[ok, k].mean(), target[ok] - target[ok].mean()
        denominator = np.sqrt((x @ x) * (y @ y))
        scores[k] = (x @ y) / denominator if denominator > 0 else -np.inf
    return float(lags[int(np.argmax(scores))] * grid_s)


def first_order_fit(
    applied: ForceSeries, published: ForceSeries, start_ns: int, stop_ns: int,
    *, grid_s: float = GRID_S,
) -> dict[str, float] | None:
    """Fit published = gain * lowpass_tau(applied)(t - delay) + bias in a window.

    The applied force, held between messages on a ``grid_s`` grid, goes through a first-order
    low-pass of time constant tau (0: none) and a pure delay; tau (0 .. :data:`MAX_MODEL_S`)
    and the delay (-:data:`MAX_LEAD_S` .. :data:`MAX_MODEL_S`) are searched on the grid, gain
    and bias are least squares at each published force's time. A driver's first-order torque
    filter of cutoff f_c shows up as tau = 1 / (2 pi f_c), its group delay; what the line
    leaves (``noise_rms_n``) is the estimate's own noise where timing is exact.
    None if the window holds too few forces.
    """
    from scipy.signal import lfilter

    step_ns = round(grid_s * 1e9)
    margin, lead = round(MAX_MODEL_S / grid_s), round(MAX_LEAD_S / grid_s)
    grid = np.arange(start_ns - margin * step_ns, stop_ns + (lead + 1) * step_ns, step_ns)
    source = applied.held(grid)
    known = np.isfinite(source)
    if known.sum() < MIN_SAMPLES:
        return None
    source = np.where(known, source, source[known][0])  # before the first: its value
    inside = (published.time_ns >= start_ns) & (published.time_ns <= stop_ns)
    if inside.sum() < MIN_SAMPLES:
        return None
    measured = published.force[inside]
    at = ((published.time_ns[inside] - grid[0]) // step_ns).astype(int)
    delays = np.arange(-lead, margin + 1)
    columns = at[:, None] - delays[None, :]  # (n, delays), all inside the grid
    best = None
    for tau_steps in range(margin + 1):
        alpha = 1.0 if tau_steps == 0 else 1.0 - np.exp(-1.0 / tau_steps)
        filtered, _ = lfilter([alpha], [1.0, alpha - 1.0], source, zi=[(1 - alpha) * source[0]])
        x = filtered[columns]
        x_centred = x - x.mean(axis=0)
        y_centred = measured - measured.mean()
        sxx = np.einsum('ij,ij->j', x_centred, x_centred)
        sxy = x_centred.T @ y_centred
        gain = np.divide(sxy, sxx, out=np.zeros_like(sxy), where=sxx > 0)
        sse = y_centred @ y_centred - gain * sxy
        k = int(np.argmin(sse))
        if best is None or sse[k] < best[0]:
            bias = measured.mean() - gain[k] * x[:, k].mean()
            best = (sse[k], tau_steps, k, gain[k], bias)
    sse, tau_steps, delay_index, gain, bias = best
    tau = tau_steps * grid_s
    return {
        'time_constant_s': tau,
        'cutoff_hz': float(1 / (2 * np.pi * tau)) if tau > 0 else float('inf'),
        'delay_s': float(delays[delay_index] * grid_s),
        'gain': float(gain),
        'bias_n': float(bias),
        'noise_rms_n': float(np.sqrt(max(sse, 0.0) / measured.size)),
    }


MAD_TO_SIGMA = 1.4826  # 1 / Phi^-1(3/4): the MAD of Gaussian noise times this is its sigma


def quiet_parity(
    applied: ForceSeries, published: ForceSeries, times_ns: np.ndarray, measured: np.ndarray
) -> dict[str, float]:
    """Return the published force's offset and noise where the applied force is steady.

    Where the applied force stayed within :data:`QUIET_RANGE_N` for :data:`QUIET_S` (between
    reaches), any filter has settled and timing no longer matters: published - applied is the
    estimate's bias (``offset_n``) plus its noise (``noise_rms_n``, about the offset). The
    simulated participant's force changes by up to 2 N per millisecond within a reach, so
    there a millisecond of timing jitter looks like 2 N of noise.
    """
    step_ns = round(GRID_S * 1e9)
    width = round(QUIET_S / GRID_S)
    grid = np.arange(times_ns[0] - width * step_ns, times_ns[-1] + step_ns, step_ns)
    held = applied.held(grid)
    spans = np.ptp(np.lib.stride_tricks.sliding_window_view(held, width + 1), axis=1)
    ends = ((times_ns - grid[0]) // step_ns).astype(int) - width  # window ending at each time
    quiet = np.isfinite(spans[ends]) & (spans[ends] <= QUIET_RANGE_N)
    difference = measured[quiet] - held[ends[quiet] + width]
    if difference.size < MIN_SAMPLES:
        return {'samples': int(difference.size), 'offset_n': float('nan'),
                'noise_rms_n': float('nan'), 'noise_robust_n': float('nan')}
    # A stalled recorder can put a few quiet samples many newtons off (a reach's end at a wrong
    # receive time): they inflate the standard deviation, not the MAD.
    deviation = np.abs(difference - np.median(difference))
    return {
        'samples': int(difference.size),
        'offset_n': float(difference.mean()),
        'noise_rms_n': float(difference.std()),
        'noise_robust_n': float(MAD_TO_SIGMA * np.median(deviation)),
    }


def window_parity(
    applied: ForceSeries, published: ForceSeries, start_ns: int, stop_ns: int
) -> dict | None:
    """Return the parity figures of one window of receive time (None: too few forces).

    ``lag_s`` (cross-correlation peak), ``gain`` and ``bias_n`` of the line published =
    gain * applied(t - lag) + bias, ``residual_rms_n`` about it, ``rms_error_n`` (published -
    applied at the same instant), ``input_age_ms``, the ``first_order`` model fit and the
    offset and noise where the applied force is steady (``quiet``).
    """
    inside = (published.time_ns >= start_ns) & (published.time_ns <= stop_ns)
    if inside.sum() < MIN_SAMPLES:
        return None
    lag = estimate_lag(applied, published, start_ns, stop_ns)
    times = published.time_ns[inside]
    measured = published.force[inside]
    aligned = applied.held(times - round(lag * 1e9))
    same_time = applied.held(times)
    ok = np.isfinite(aligned) & np.isfinite(same_time)
    if ok.sum() < MIN_SAMPLES:
        return None
    design = np.column_stack([aligned[ok], np.ones(ok.sum())])
    (gain, bias), *_ = np.linalg.lstsq(design, measured[ok], rcond=None)
    residual = measured[ok] - design @ (gain, bias)
    age_ms = published.age_ns[inside] * 1e-6
    return {
        'samples': int(ok.sum()),
        'lag_s': lag,
        'gain': float(gain),
        'bias_n': float(bias),
        'residual_rms_n': float(np.sqrt(np.mean(residual**2))),
        'rms_error_n': float(np.sqrt(np.mean((measured[ok] - same_time[ok]) ** 2))),
        'input_age_ms': {
            'median': float(np.median(age_ms)), 'p95': float(np.percentile(age_ms, 95))
        },
        'first_order': first_order_fit(applied, published, start_ns, stop_ns),
        'quiet': quiet_parity(applied, published, times, measured),
    }


def _series(rows: list[tuple[int, float, int]], *, at_stamp: bool) -> ForceSeries:
    received = np.array([row[0] for row in rows], dtype=np.int64)
    stamps = np.array([row[2] for row in rows], dtype=np.int64)
    times = stamps if at_stamp else received
    order = np.argsort(times, kind='stable')
    force = np.array([row[1] for row in rows], dtype=float)
    return ForceSeries(times[order], force[order], (received - stamps)[order])


def require_driver_topics(bag: str | Path) -> None:
    """Refuse a bag recorded without a robot driver, from its metadata (before any message).

    A driver (or its emulator) publishes the arm's joint states on its profile's topic; the
    simulated iiwa's ``/iiwa/joint_states`` is the ideal chain, whose applied and published
    forces parity would compare to nothing (0 trials), and a session without an arm has neither.

    Raises
    ------
    ParityError
        If no joint states but the sim's and the simulated iiwa's are recorded.
    BagError
        If it is not a closed bag.
    """
    require_closed(bag)
    topics = bag_info(bag).topics
    ours = {contract.STATE.name, contract.JOINT_STATES.name}
    if not any(t.msgtype == contract.JOINT_STATES.type and t.name not in ours
               for t in topics.values()):
        arm = ('its arm was the simulated iiwa' if contract.JOINT_STATES.name in topics
               else 'it was recorded without an arm')
        raise ParityError(
            f'{bag} has no robot driver topics ({arm}); parity needs a session through a robot '
            'driver or its emulator (hvroc session --robot-driver PROFILE)'
        )


def read_parity(bag: str | Path) -> ParityRecording:
    """Read both forces and the trial windows of a session bag.

    Raises
    ------
    ParityError
        If the bag has no robot driver topics or lacks the applied or the published force (a
        session with the real driver, whose applied force nobody measured).
    BagError
        If it cannot be read.
    """
    require_driver_topics(bag)
    applied, published, states = [], [], {}
    announced = []
    for topic, received, msg in read_messages(bag):
        if topic in (contract.APPLIED_WRENCH.name, contract.HUMAN_WRENCH.name):
            stamp = msg.header.stamp.sec * contract.NS_PER_S + msg.header.stamp.nanosec
            row = (received, float(msg.wrench.force.x), stamp)
            (applied if topic == contract.APPLIED_WRENCH.name else published).append(row)
        elif topic == contract.STATE.name:
            states[msg.header.stamp.sec * contract.NS_PER_S + msg.header.stamp.nanosec] = received
        elif topic == contract.EVENTS.name:
            announced.append(msg.data)  # decoded once the bag is known to be a driver session
    for rows, topic in ((applied, contract.APPLIED_WRENCH), (published, contract.HUMAN_WRENCH)):
        if len(rows) < MIN_SAMPLES:
            raise ParityError(
                f'{bag}: {len(rows)} messages on {topic.name}; parity needs a session through a '
                'robot driver or its emulator (the applied and the published force)'
            )
    events = [contract.decode_event(data) for data in announced]
    trials = []
    for trial in (trial_from_event(e) for e in events if e['phase'] == 'announce'):
        dt_ns = contract.dt_to_ns(trial.dt)
        seen = [
            states[stamp]
            for stamp in range(trial.due_ns, trial.due_ns + trial.samples * dt_ns, dt_ns)
            if stamp in states
        ]
        if seen:
            trials.append((trial.index, min(seen), max(seen)))
    return ParityRecording(
        _series(applied, at_stamp=False), _series(published, at_stamp=True), trials
    )


def bag_parity(bag: str | Path) -> dict:
    """Return ``{"bag", "session": figures, "trials": [{"trial", ...figures}]}`` of a bag."""
    recording = read_parity(bag)
    applied, published = recording.applied, recording.published
    start = int(max(applied.time_ns[0], published.time_ns[0]))
    stop = int(min(applied.time_ns[-1], published.time_ns[-1]))
    trials = []
    for index, first, last in recording.trials:
        figures = window_parity(applied, published, first, last)
        if figures is not None:
            trials.append({'trial': index, **figures})
    return {
        'bag': str(bag),
        'session': window_parity(applied, published, start, stop),
        'trials': trials,
    }


def variance_parity(bag: str | Path, ideal: str | Path) -> dict:
    """Compare the driver path's reaches with the ideal chain's: what it does to the science.

    ``ideal`` is a session of the same participant, seed and trials through the ideal chain
    (``iiwa_sim``: tau = J^T F exactly, no delay, no filter). Both bags' human-only reaches of the
    analysed transition, as ``hvroc analyze`` cuts them (p re-referenced to each reach's start).

    Returns
    -------
    dict
        ``ideal`` (its path), ``trials`` and ``ideal_trials`` (reaches), ``peak_var_ratio``
        (peak position variance, driver path / ideal), ``peak_var_ratio_interval`` (the 95 %
        interval of that ratio for two independent samples of these sizes with equal variance,
        from the F distribution: a point-wise approximation for the peak), ``within_sampling``
        (the ratio inside it), ``var_relative_rms`` (RMS over the samples where the ideal
        variance is > 0 of the relative difference of the variance profiles) and ``mean_rms_m``
        (RMS of the difference of the mean profiles [m]).
    """
    sets = [
        segment([path], condition='human', transition=contract.ANALYSED_TRANSITION_M)[0]
        for path in (bag, ideal)
    ]
    driver, reference = (trial_set.data[:, :, 0] for trial_set in sets)
    if driver.shape[1] != reference.shape[1] or min(len(driver), len(reference)) < 2:
        raise ParityError(
            f'{bag} and {ideal}: need at least 2 reaches each on one grid, got '
            f'{driver.shape} and {reference.shape} (reaches, samples)'
        )
    var, var_ideal = driver.var(axis=0, ddof=1), reference.var(axis=0, ddof=1)
    ratio = float(var.max() / var_ideal.max())
    low, high = scipy.stats.f.ppf([0.025, 0.975], len(driver) - 1, len(reference) - 1)
    positive = var_ideal > 0
    relative = (var[positive] - var_ideal[positive]) / var_ideal[positive]
    return {
        'ideal': str(ideal),
        'trials': len(driver),
        'ideal_trials': len(reference),
        'peak_var_ratio': ratio,
        'peak_var_ratio_interval': [float(low), float(high)],
        'within_sampling': bool(low <= ratio <= high),
        'var_relative_rms': float(np.sqrt(np.mean(relative**2))),
        'mean_rms_m': float(np.sqrt(np.mean((driver.mean(axis=0) - reference.mean(axis=0))**2))),
    }
