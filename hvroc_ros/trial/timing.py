"""Loop timing: statistics of a periodic loop and a bare Python loop to compare against (pure).

A step is released at its deadline ``t0 + k * period`` and starts ``lateness`` later. A deadline
miss is a step that starts a full period or more late, i.e. after the next step's deadline (its
slot was lost; the loop catches up by running the late steps back to back).
"""

import time
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class LoopStats:
    """Summary of one periodic loop; times in ms.

    Attributes
    ----------
    period_ms : float
        Nominal period.
    steps : int
    period_median_ms, period_p99_ms, period_max_ms : float
        Of the intervals between consecutive step starts.
    lateness_median_ms, lateness_p99_ms, lateness_max_ms : float
        Of the step starts after their deadlines.
    misses : int
        Steps started one period or more after their deadline.
    """

    period_ms: float
    steps: int
    period_median_ms: float
    period_p99_ms: float
    period_max_ms: float
    lateness_median_ms: float
    lateness_p99_ms: float
    lateness_max_ms: float
    misses: int

    def as_dict(self) -> dict[str, float]:
        """Return the fields as a JSON-ready dict."""
        return asdict(self)


class LoopTimer:
    """Collects the start time and deadline of each step (preallocated, no allocation per step).

    Parameters
    ----------
    period_ns : int
    capacity : int
        Steps kept; later steps are counted in ``steps`` but not in the statistics.
    """

    def __init__(self, period_ns: int, capacity: int = 1_000_000) -> None:
        self.period_ns = int(period_ns)
        self._starts = np.zeros(capacity, dtype=np.int64)
        self._deadlines = np.zeros(capacity, dtype=np.int64)
        self.steps = 0

    def record(self, start_ns: int, deadline_ns: int) -> None:
        """Note one step that started at ``start_ns`` for the deadline ``deadline_ns``."""
        if self.steps < self._starts.shape[0]:
            self._starts[self.steps] = start_ns
            self._deadlines[self.steps] = deadline_ns
        self.steps += 1

    def period_p99_ms(self, since_step: int = 0) -> float | None:
        """Return the p99 period [ms] of the steps from ``since_step`` on, None before two.

        For a live figure: only the new periods are sorted, so a call costs the loop little
        however long the run is.
        """
        kept = min(self.steps, self._starts.shape[0])
        starts = self._starts[max(since_step - 1, 0):kept]  # the step before: its first period
        if starts.size < 2:
            return None
        return float(np.percentile(np.diff(starts), 99) / 1e6)

    def stats(self) -> LoopStats:
        """Return the statistics of the steps recorded so far."""
        n = min(self.steps, self._starts.shape[0])
        return loop_stats(self._starts[:n], self._deadlines[:n], self.period_ns)


NS_PER_UNIT = {'us': 1e3, 'ms': 1e6}


class DurationRecorder:
    """Durations [ns]: a callback's, an input's age or its round trip.

    Preallocated, so that noting one costs no allocation; after ``capacity`` the later ones are
    counted, not kept.
    """

    def __init__(self, capacity: int = 1_000_000) -> None:
        self._ns = np.zeros(int(capacity), dtype=np.int64)
        self.count = 0

    def record(self, duration_ns: int) -> None:
        """Note one duration."""
        if self.count < self._ns.shape[0]:
            self._ns[self.count] = duration_ns
        self.count += 1

    def latest(self, unit: str = 'ms') -> float | None:
        """Return the newest kept duration in ``unit``, or None before the first."""
        if self.count == 0 or self.count > self._ns.shape[0]:
            return None
        return float(self._ns[self.count - 1] / NS_PER_UNIT[unit])

    def stats(self, unit: str = 'ms') -> dict[str, float]:
        """Return ``count`` and median, p99 and max in ``unit`` (us or ms), zeros if empty."""
        kept = self._ns[: min(self.count, self._ns.shape[0])] / NS_PER_UNIT[unit]
        if kept.size == 0:
            return {'count': 0, f'median_{unit}': 0.0, f'p99_{unit}': 0.0, f'max_{unit}': 0.0}
        return {
            'count': self.count,
            f'median_{unit}': float(np.median(kept)),
            f'p99_{unit}': float(np.percentile(kept, 99)),
            f'max_{unit}': float(kept.max()),
        }


def timing_warning(stats: dict, dt_s: float) -> str:
    """Return why a realtime loop's timing needs a look, or '' (misses > 1 %, p99 > 1.5 dt)."""
    problems = []
    steps = max(int(stats['steps']), 1)
    if stats['misses'] > 0.01 * steps:
        problems.append(f'{stats["misses"]} of {steps} deadlines missed '
                        f'({stats["misses"] / steps:.1%})')
    if stats['period_p99_ms'] > 1.5 * dt_s * 1e3:
        problems.append(f'p99 period {stats["period_p99_ms"]:.2f} ms > 1.5 dt')
    return '; '.join(problems)


def loop_stats(starts_ns: np.ndarray, deadlines_ns: np.ndarray, period_ns: int) -> LoopStats:
    """Return :class:`LoopStats` from step start times and deadlines [ns] (equal sizes)."""
    starts = np.asarray(starts_ns, dtype=np.int64)
    lateness = (starts - np.asarray(deadlines_ns, dtype=np.int64)) / 1e6
    periods = np.diff(starts) / 1e6
    if periods.size == 0:
        periods = np.zeros(1)
    if lateness.size == 0:
        lateness = np.zeros(1)
    return LoopStats(
        period_ms=period_ns / 1e6,
        steps=int(starts.size),
        period_median_ms=float(np.median(periods)),
        period_p99_ms=float(np.percentile(periods, 99)),
        period_max_ms=float(periods.max()),
        lateness_median_ms=float(np.median(lateness)),
        lateness_p99_ms=float(np.percentile(lateness, 99)),
        lateness_max_ms=float(lateness.max()),
        misses=int(np.count_nonzero(lateness >= period_ns / 1e6)),
    )


def bare_loop(period_s: float, steps: int) -> LoopStats:
    """Run an empty periodic loop (``time.sleep`` to absolute deadlines) as the baseline."""
    period_ns = round(period_s * 1e9)
    timer = LoopTimer(period_ns, steps)
    deadline = time.monotonic_ns() + period_ns
    for _ in range(steps):
        remaining = deadline - time.monotonic_ns()
        if remaining > 0:
            time.sleep(remaining / 1e9)
        timer.record(time.monotonic_ns(), deadline)
        deadline += period_ns
    return timer.stats()


def plain_loop_s(additions: int = 10_000_000) -> float:
    """Return how long a plain Python loop of ``additions`` additions takes here [s].

    The machine's baseline, as tools/run_tests.sh prints it: the preflight's machine check and
    the benchmarks quote against it, measured in the same run.
    """
    started = time.perf_counter()
    total = 0
    for i in range(additions):
        total += i
    return time.perf_counter() - started
