"""Pure core of ``hvroc replay``: validation, deadlines, the wait, and the replay report.

No rclpy and no bag access here, so every rule is testable without a ROS graph.

Timing rule (as ``ros2 bag play``): with origin ``t_o = t_bag_start + start_offset`` (bag time),
message ``i`` is due at wall time ``t_start + (log_time_i - t_o) / rate`` on a monotonic clock.
Every deadline is computed from ``t_start``, never from the previous publish, so lateness does
not accumulate: a message delayed by a VM stall is sent at once and the next one is on time.
With ``loop``, the next pass starts at the deadline of the previous pass's last message.
With a clock rate, ``/clock`` ticks every 1 / rate of wall time carry the bag time at that
moment (as ``ros2 bag play --clock``), so nodes with ``use_sim_time`` run on the bag's time.
"""

import itertools
import math
import statistics
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

from hvroc_ros.contract import NS_PER_S
from hvroc_ros.core.exceptions import HvrocError

SPIN_WINDOW_NS = 1_000_000  # the last 1 ms before a deadline is busy-waited, not slept
MAX_SLEEP_NS = 50_000_000  # a long wait is cut into 50 ms sleeps so a stop request is seen
LATE_THRESHOLD_NS = 1_000_000  # a message sent more than 1 ms after its deadline counts as late
MIN_RATE_SPAN_NS = 1_000_000  # the achieved rate is reported over at least 1 ms
IDLE_PASS_NS = NS_PER_S  # loop period [ns] when a whole pass is due at once (no bag time spanned)
CLOCK_TOPIC = '/clock'
DEFAULT_CLOCK_HZ = 40.0  # as ros2 bag play --clock without a value
# Documented ranges of the options: beyond them a deadline overflows (a rate of 1e-300 puts the
# next message 1e300 s away), /clock ticks come faster than a timer can keep, or the wait is a
# typo. Offsets must also lie within the bag.
RATE_RANGE = (1e-3, 1e3)
MAX_CLOCK_HZ = 10_000.0
MAX_OFFSET_S = 1e6  # s, 11.6 days of bag time
MAX_DELAY_S = 3600.0  # s

T = TypeVar('T')  # a message payload (CDR bytes in the player)


class ReplayError(HvrocError, ValueError):
    """A replay request is invalid (rate, offset, delay, topic or message type)."""


def check_rate(rate: float) -> float:
    """Return ``rate`` as a float if it is finite and > 0.

    Raises
    ------
    ReplayError
        If the rate is not a number in :data:`RATE_RANGE`.
    """
    try:
        value = float(rate)
    except (TypeError, ValueError):
        raise ReplayError(f'rate must be a number > 0, got {rate!r}') from None
    low, high = RATE_RANGE
    if not low <= value <= high:  # also refuses NaN
        raise ReplayError(
            f'rate must be finite and > 0 (2 plays twice as fast), got {rate!r}; '
            f'the range is {low:g} .. {high:g}'
        )
    return value


def check_clock_rate(clock_hz: float) -> float:
    """Return the /clock rate [Hz] as a float if it is 0 (no clock) or in (0, MAX_CLOCK_HZ].

    Raises
    ------
    ReplayError
        Otherwise.
    """
    return _check_non_negative(clock_hz, 'clock rate', 'Hz', MAX_CLOCK_HZ, ' (0: no clock)')


def _check_non_negative(
    value: float, name: str, unit: str, maximum: float, note: str = ''
) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ReplayError(f'{name} must be a number >= 0 {unit}, got {value!r}') from None
    if not 0 <= number <= maximum:  # also refuses NaN
        raise ReplayError(
            f'{name} must be finite and >= 0 {unit}{note}, got {value!r}; '
            f'the range is 0 .. {maximum:g} {unit}'
        )
    return number


def check_start_offset(offset_s: float, duration_ns: int | None = None) -> float:
    """Return the start offset [s] if it is finite, >= 0 and (if given) within the bag.

    Parameters
    ----------
    offset_s : float
        Bag time [s] to skip from the bag's first message.
    duration_ns : int, optional
        Bag duration [ns] (last minus first log time); an offset beyond it leaves nothing.

    Raises
    ------
    ReplayError
        If the offset is negative, not finite, or past the end of the bag.
    """
    seconds = _check_non_negative(offset_s, 'start offset', 's', MAX_OFFSET_S)
    if duration_ns is not None and seconds * NS_PER_S > duration_ns:
        raise ReplayError(
            f'start offset {seconds:g} s is past the end of the bag '
            f'(duration {duration_ns / NS_PER_S:.3f} s)'
        )
    return seconds


def check_delay(delay_s: float) -> float:
    """Return the delay [s] if it is in 0 .. MAX_DELAY_S.

    Raises
    ------
    ReplayError
        If the delay is negative, not finite or longer than an hour.
    """
    return _check_non_negative(delay_s, 'delay', 's', MAX_DELAY_S)


def select_topics(available: Iterable[str], requested: Iterable[str] | None) -> tuple[str, ...]:
    """Return the topics to replay: all of ``available`` or the ``requested`` ones.

    Parameters
    ----------
    available : iterable of str
        Topics in the bag.
    requested : iterable of str, optional
        Topics asked for (duplicates are ignored); None selects every topic.

    Returns
    -------
    tuple of str
        Selected topics, sorted.

    Raises
    ------
    ReplayError
        If a requested topic is not in the bag (the message lists the bag's topics), or nothing
        is requested.
    """
    bag_topics = sorted(set(available))
    if requested is None:
        return tuple(bag_topics)
    wanted = sorted(set(requested))
    if not wanted:
        raise ReplayError(f'no topic selected; the bag has {", ".join(bag_topics) or "none"}')
    unknown = [topic for topic in wanted if topic not in bag_topics]
    if unknown:
        raise ReplayError(
            f'topic{"s" if len(unknown) > 1 else ""} {", ".join(unknown)} not in the bag; '
            f'it has {", ".join(bag_topics) or "no topics"}'
        )
    return tuple(wanted)


@dataclass(frozen=True)
class ReplayOptions:
    """Validated replay settings.

    Attributes
    ----------
    rate : float
        Speed factor (2 plays twice as fast); finite and > 0.
    start_offset_s : float
        Bag time [s] skipped from the bag's first message; >= 0.
    loop : bool
        Replay again from the offset after the last message, until stopped.
    delay_s : float
        Longest wait [s] before the first message (once, not per loop) for every publisher to
        have a matched subscription; the replay starts as soon as they all have one. 0 starts
        at once, as ``ros2 bag play`` does by default, and volatile subscribers that are still
        being discovered miss the first messages.
    clock_hz : float
        Publish the bag time on ``/clock`` this often [Hz] of wall time; 0: no clock.
    """

    rate: float = 1.0
    start_offset_s: float = 0.0
    loop: bool = False
    delay_s: float = 0.0
    clock_hz: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, 'rate', check_rate(self.rate))
        object.__setattr__(self, 'clock_hz', check_clock_rate(self.clock_hz))
        object.__setattr__(self, 'start_offset_s', check_start_offset(self.start_offset_s))
        object.__setattr__(self, 'delay_s', check_delay(self.delay_s))


@dataclass(frozen=True)
class Schedule:
    """Map bag log times [ns] to wall-clock deadlines [ns] relative to the replay start.

    Attributes
    ----------
    origin_ns : int
        Log time [ns] that is due at the replay start (bag start + start offset).
    rate : float
        Speed factor; finite and > 0.
    """

    origin_ns: int
    rate: float

    def __post_init__(self) -> None:
        object.__setattr__(self, 'rate', check_rate(self.rate))

    @classmethod
    def for_bag(cls, start_ns: int, rate: float, start_offset_s: float = 0.0) -> 'Schedule':
        """Schedule of a bag whose first message was logged at ``start_ns`` [ns]."""
        offset = check_start_offset(start_offset_s)
        return cls(int(start_ns) + round(offset * NS_PER_S), rate)

    def keeps(self, log_time_ns: int) -> bool:
        """Return True if a message logged at ``log_time_ns`` is replayed (not before origin)."""
        return log_time_ns >= self.origin_ns

    def deadline_ns(self, log_time_ns: int) -> int:
        """Wall time [ns] after the replay start at which this message is due."""
        return round((log_time_ns - self.origin_ns) / self.rate)


def relative_deadlines(
    log_times_ns: Sequence[int],
    *,
    rate: float,
    start_offset_s: float = 0.0,
    origin_ns: int | None = None,
) -> list[int]:
    """Deadlines [ns] after the replay start of the messages that a replay sends.

    Parameters
    ----------
    log_times_ns : (n,) sequence of int
        Log (receive) times [ns] in non-decreasing order, as a bag yields them.
    rate : float
        Speed factor, finite and > 0.
    start_offset_s : float
        Bag time [s] skipped from ``origin_ns``.
    origin_ns : int, optional
        Bag start [ns]; default ``log_times_ns[0]``. Pass the bag's start when ``log_times_ns``
        are those of a subset of its topics (``ros2 bag play`` keeps the bag's clock).

    Returns
    -------
    list of int
        ``round((t_i - origin_ns - start_offset_s) / rate)`` for the kept messages, which are
        the last ``len(result)`` entries of ``log_times_ns``; those before the offset are dropped.

    Raises
    ------
    ReplayError
        If the rate or offset is invalid or the log times decrease.
    """
    if any(b < a for a, b in itertools.pairwise(log_times_ns)):
        raise ReplayError('log times must be in non-decreasing order')
    if not log_times_ns:
        check_rate(rate)
        check_start_offset(start_offset_s)
        return []
    start = log_times_ns[0] if origin_ns is None else origin_ns
    schedule = Schedule.for_bag(start, rate, start_offset_s)
    return [schedule.deadline_ns(t) for t in log_times_ns if schedule.keeps(t)]


def timeline(
    read_pass: Callable[[], Iterable[tuple[str, int, T]]],
    schedule: Schedule,
    *,
    loop: bool = False,
    idle_pass_ns: int = IDLE_PASS_NS,
) -> Iterator[tuple[int, int, str, T]]:
    """Yield every message of one pass (or of passes without end) with its deadline.

    Parameters
    ----------
    read_pass : callable
        Returns a fresh iterable of ``(topic, log time [ns], payload)`` in log-time order, once
        per pass. Messages before ``schedule.origin_ns`` are skipped.
    schedule : Schedule
        Origin and rate.
    loop : bool
        Start another pass after the last message, for ever (stops if a pass is empty).
    idle_pass_ns : int
        Pass length [ns] used when all messages of a pass are due at its start.

    Yields
    ------
    tuple
        ``(deadline [ns] after the replay start, pass index, topic, payload)``. Pass ``k + 1``
        starts at the deadline of the last message of pass ``k``, as ``ros2 bag play --loop``
        rewinds its clock; all deadlines are sums of scheduled times, so none drift.
    """
    offset, pass_index = 0, 0
    while True:
        end, count = offset, 0
        for topic, log_time, payload in read_pass():
            if not schedule.keeps(log_time):
                continue
            end = offset + schedule.deadline_ns(log_time)
            count += 1
            yield end, pass_index, topic, payload
        if not loop or count == 0:
            return
        offset = end if end > offset else offset + idle_pass_ns
        pass_index += 1


def with_clock(
    items: Iterable[tuple[int, int, str, tuple[int, T]]], period_ns: int, rate: float
) -> Iterator[tuple[int, int, str, tuple[int, T | None]]]:
    """Interleave clock ticks every ``period_ns`` of wall time with a timeline's messages.

    Parameters
    ----------
    items : iterable
        :func:`timeline` items whose payload is ``(log time [ns], payload)``.
    period_ns : int
        Wall time between ticks [ns], > 0.
    rate : float
        Speed factor of the schedule.

    Yields
    ------
    tuple
        The items, and before each one the ticks due by then: ``(deadline [ns], pass index,
        CLOCK_TOPIC, (bag time [ns], None))``. A tick's bag time is counted back from the next
        message, so it restarts with every pass of a loop. No ticks follow the last message.
    """
    next_tick = 0
    for item in items:
        due, pass_index, _, (log_time, _) = item
        while next_tick <= due:
            bag_time = log_time - round((due - next_tick) * rate)
            yield next_tick, pass_index, CLOCK_TOPIC, (bag_time, None)
            next_tick += period_ns
        yield item


def wait_until(
    deadline_ns: int,
    *,
    spin_ns: int = SPIN_WINDOW_NS,
    max_sleep_ns: int = MAX_SLEEP_NS,
    keep_going: Callable[[], bool] | None = None,
    clock: Callable[[], int] = time.monotonic_ns,
    sleep: Callable[[float], None] = time.sleep,
) -> int | None:
    """Wait until ``clock() >= deadline_ns``: sleep coarsely, busy-wait the last ``spin_ns``.

    Parameters
    ----------
    deadline_ns : int
        Absolute time [ns] on ``clock``.
    spin_ns : int
        Final stretch [ns] that is busy-waited (sleep overshoots by ~0.1 ms on Linux).
    max_sleep_ns : int
        Longest single sleep [ns]; ``keep_going`` is checked between sleeps.
    keep_going : callable, optional
        Returns False to abandon the wait (e.g. ``rclpy.Context.ok``).
    clock, sleep : callable
        Monotonic clock [ns] and sleep [s]; injectable for tests.

    Returns
    -------
    int or None
        The clock reading when the deadline was reached (>= ``deadline_ns``), or None if
        ``keep_going`` returned False first.
    """
    while True:
        now = clock()
        remaining = deadline_ns - now
        if remaining <= 0:
            return now
        if remaining > spin_ns:
            if keep_going is not None and not keep_going():
                return None
            sleep(min(remaining - spin_ns, max_sleep_ns) / NS_PER_S)


@dataclass(frozen=True)
class LateStats:
    """How late messages were sent relative to their deadlines.

    Attributes
    ----------
    count : int
        Messages sent.
    late : int
        Messages sent more than ``threshold_ns`` after their deadline.
    threshold_ns : int
        Lateness [ns] from which a message counts as late.
    median_ns, p99_ns, max_ns : int
        Median, 99th percentile and maximum lateness [ns] (0 without messages).
    """

    count: int
    late: int
    threshold_ns: int
    median_ns: int
    p99_ns: int
    max_ns: int

    @classmethod
    def from_lateness(
        cls, lateness_ns: Sequence[int], threshold_ns: int = LATE_THRESHOLD_NS
    ) -> 'LateStats':
        """Summarise per-message lateness [ns] (send time minus deadline)."""
        if not lateness_ns:
            return cls(0, 0, threshold_ns, 0, 0, 0)
        ordered = sorted(lateness_ns)
        p99 = ordered[min(len(ordered) - 1, math.ceil(0.99 * len(ordered)) - 1)]
        return cls(
            count=len(ordered),
            late=sum(1 for value in ordered if value > threshold_ns),
            threshold_ns=threshold_ns,
            median_ns=round(statistics.median(ordered)),
            p99_ns=p99,
            max_ns=ordered[-1],
        )


@dataclass(frozen=True)
class ReplayReport:
    """Outcome of one replay.

    Attributes
    ----------
    counts : dict of str to int
        Messages published per topic.
    rate : float
        Requested speed factor.
    scheduled_ns : int
        Wall time [ns] between the first and the last deadline.
    wall_ns : int
        Wall time [ns] between the first and the last publish.
    late : LateStats
        Lateness of the published messages.
    loops : int
        Passes through the bag that were completed.
    interrupted : bool
        True if the replay was stopped (Ctrl-C, ROS shutdown) before its end.
    skipped_topics : tuple of str
        Topics left out because their message type is not importable.
    clock_ticks : int
        ``/clock`` messages published (not in ``counts`` or ``late``).
    """

    counts: Mapping[str, int]
    rate: float
    scheduled_ns: int
    wall_ns: int
    late: LateStats
    loops: int = 1
    interrupted: bool = False
    skipped_topics: tuple[str, ...] = field(default_factory=tuple)
    clock_ticks: int = 0

    @property
    def total(self) -> int:
        """Messages published on all topics."""
        return sum(self.counts.values())

    @property
    def achieved_rate(self) -> float:
        """Bag time per wall time from the first to the last publish (NaN below 1 ms of either)."""
        if min(self.wall_ns, self.scheduled_ns) < MIN_RATE_SPAN_NS:
            return math.nan
        return self.rate * self.scheduled_ns / self.wall_ns

    def summary(self) -> str:
        """One line: per-topic counts, wall time, achieved rate, lateness."""
        topics = ', '.join(f'{topic} {count}' for topic, count in self.counts.items())
        late = self.late
        ms = 1e-6
        loops = f', {self.loops} loops' if self.loops > 1 else ''
        wall_s = self.wall_ns / NS_PER_S
        achieved = 'n/a' if math.isnan(self.achieved_rate) else f'{self.achieved_rate:.3f}x'
        text = (
            f'replayed {self.total} messages ({topics or "none"}) in {wall_s:.3f} s '
            f'at {achieved} (requested {self.rate:g}x){loops}; '
            f'late > {late.threshold_ns * ms:g} ms: {late.late} of {late.count}, '
            f'median {late.median_ns * ms:.3f} ms, p99 {late.p99_ns * ms:.3f} ms, '
            f'max {late.max_ns * ms:.3f} ms'
        )
        if self.clock_ticks:
            text += f'; {CLOCK_TOPIC} {self.clock_ticks} ticks'
        if self.skipped_topics:
            text += f'; skipped (type not importable): {", ".join(self.skipped_topics)}'
        if self.interrupted:
            text += '; interrupted'
        return text
