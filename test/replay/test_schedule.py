"""Pure replay rules: validation, deadlines, the wait loop (fake clock), statistics, summary."""

import itertools
import math

import pytest

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.replay.schedule import (
    CLOCK_TOPIC,
    LateStats,
    ReplayError,
    ReplayOptions,
    ReplayReport,
    Schedule,
    check_delay,
    check_rate,
    check_start_offset,
    relative_deadlines,
    select_topics,
    timeline,
    wait_until,
    with_clock,
)

T0 = 1_700_000_000_000_000_000  # ns
MS = 1_000_000  # ns


# -- validation -------------------------------------------------------------------------------


@pytest.mark.parametrize('rate', [0, -1.0, math.nan, math.inf, -math.inf])
def test_rate_must_be_finite_and_positive(rate):
    with pytest.raises(ReplayError, match=r'rate must be finite and > 0'):
        check_rate(rate)


def test_rate_errors_are_package_errors_and_value_errors():
    with pytest.raises(ReplayError, match=r"rate must be a number > 0, got 'fast'") as info:
        check_rate('fast')
    assert isinstance(info.value, HvrocError) and isinstance(info.value, ValueError)
    assert check_rate('2.5') == 2.5


@pytest.mark.parametrize('value', [-0.1, math.nan, math.inf])
def test_offset_and_delay_must_be_finite_and_not_negative(value):
    with pytest.raises(ReplayError, match=r'start offset must be finite and >= 0 s'):
        check_start_offset(value)
    with pytest.raises(ReplayError, match=r'delay must be finite and >= 0 s'):
        check_delay(value)
    assert check_start_offset(0) == 0.0 and check_delay(1) == 1.0


def test_offset_past_the_end_of_the_bag_is_refused():
    assert check_start_offset(2.0, duration_ns=2_000 * MS) == 2.0
    with pytest.raises(ReplayError, match=r'start offset 2.5 s is past the end of the bag '
                       r'\(duration 2.000 s\)'):
        check_start_offset(2.5, duration_ns=2_000 * MS)


def test_options_validate_every_field():
    options = ReplayOptions(rate=4, start_offset_s=1, loop=True, delay_s=2)
    assert (options.rate, options.start_offset_s, options.delay_s) == (4.0, 1.0, 2.0)
    with pytest.raises(ReplayError, match='rate'):
        ReplayOptions(rate=0)
    with pytest.raises(ReplayError, match='start offset'):
        ReplayOptions(start_offset_s=-1)
    with pytest.raises(ReplayError, match='delay'):
        ReplayOptions(delay_s=-1)


def test_topics_default_to_all_and_unknown_ones_are_named_with_the_bags_topics():
    bag = ['/hvroc/task/events', '/hvroc/state', '/hvroc/automation/wrench']
    assert select_topics(bag, None) == (
        '/hvroc/automation/wrench',
        '/hvroc/state',
        '/hvroc/task/events',
    )
    assert select_topics(bag, ['/hvroc/state', '/hvroc/state']) == ('/hvroc/state',)
    with pytest.raises(
        ReplayError,
        match=r'^topic /hvroc/stat not in the bag; it has /hvroc/automation/wrench, '
        r'/hvroc/state, /hvroc/task/events$',
    ):
        select_topics(bag, ['/hvroc/state', '/hvroc/stat'])
    with pytest.raises(ReplayError, match=r'^topics /a, /b not in the bag'):
        select_topics(bag, ['/b', '/a'])
    with pytest.raises(ReplayError, match='no topic selected'):
        select_topics(bag, [])


# -- deadlines --------------------------------------------------------------------------------


@pytest.mark.parametrize('rate', [1.0, 4.0, 0.5, 3.0])
def test_deadlines_are_log_time_offsets_divided_by_the_rate(rate):
    times = [T0 + i * 10 * MS + (i % 3) * 17 for i in range(100)]
    deadlines = relative_deadlines(times, rate=rate)
    assert deadlines[0] == 0
    assert deadlines == [round((t - T0) / rate) for t in times]
    # exact to the nanosecond after 1 s of bag time, i.e. no accumulated rounding
    assert relative_deadlines([T0, T0 + 10**9], rate=rate)[1] == round(10**9 / rate)


def test_deadlines_of_a_day_long_bag_keep_nanosecond_resolution():
    day = 86_400 * 10**9
    assert relative_deadlines([T0, T0 + day + 1], rate=1.0) == [0, day + 1]
    assert relative_deadlines([T0, T0 + day + 3], rate=2.0) == [0, day // 2 + 2]


def test_start_offset_drops_earlier_messages_and_shifts_the_rest():
    times = [T0 + i * 10 * MS for i in range(10)]
    deadlines = relative_deadlines(times, rate=2.0, start_offset_s=0.035)
    # kept: the last len(deadlines) entries, i.e. log times >= T0 + 35 ms
    assert len(deadlines) == 6
    assert deadlines == [round((t - T0 - 35 * MS) / 2) for t in times[4:]]
    assert relative_deadlines(times, rate=1.0, start_offset_s=0.04)[0] == 0


def test_a_topic_subset_keeps_the_bags_clock():
    events = [T0 + 500 * MS, T0 + 1_000 * MS]
    assert relative_deadlines(events, rate=1.0) == [0, 500 * MS]
    assert relative_deadlines(events, rate=1.0, origin_ns=T0) == [500 * MS, 1_000 * MS]
    schedule = Schedule.for_bag(T0, 4.0, 0.25)
    assert schedule.origin_ns == T0 + 250 * MS
    assert not schedule.keeps(T0 + 249 * MS) and schedule.keeps(T0 + 250 * MS)
    assert schedule.deadline_ns(T0 + 650 * MS) == 100 * MS


def test_deadline_input_is_checked():
    with pytest.raises(ReplayError, match='non-decreasing'):
        relative_deadlines([T0, T0 - 1], rate=1.0)
    with pytest.raises(ReplayError, match='rate'):
        relative_deadlines([T0], rate=0.0)
    with pytest.raises(ReplayError, match='rate'):
        relative_deadlines([], rate=-1.0)
    assert relative_deadlines([], rate=1.0) == []
    assert relative_deadlines([T0, T0], rate=1.0) == [0, 0]


# -- the wait ---------------------------------------------------------------------------------


class FakeClock:
    """Monotonic ns clock; sleep() advances it by the request plus an overshoot."""

    def __init__(self, overshoot_ns=0, tick_ns=1_000):
        self.now = 0
        self.sleeps = []
        self.overshoot_ns = overshoot_ns
        self.tick_ns = tick_ns  # each clock read while spinning costs this much

    def clock(self):
        self.now += self.tick_ns
        return self.now

    def sleep(self, seconds):
        self.sleeps.append(seconds)
        self.now += round(seconds * 1e9) + self.overshoot_ns


def test_wait_sleeps_coarsely_then_spins_the_last_stretch():
    fake = FakeClock(overshoot_ns=80_000)
    deadline = 20 * MS
    reached = wait_until(deadline, spin_ns=MS, clock=fake.clock, sleep=fake.sleep)
    assert deadline <= reached < deadline + 2_000
    # one sleep up to 1 ms before the deadline, the rest spun, never sleeping past it
    assert len(fake.sleeps) == 1
    assert fake.sleeps[0] == pytest.approx((deadline - MS - 1_000) / 1e9)


def test_long_waits_are_cut_into_slices_and_can_be_abandoned():
    fake = FakeClock()
    assert wait_until(200 * MS, max_sleep_ns=50 * MS, clock=fake.clock, sleep=fake.sleep) >= (
        200 * MS
    )
    assert max(fake.sleeps) <= 0.05 and len(fake.sleeps) >= 4
    fake = FakeClock()
    polls = iter([True, True, False])
    assert (
        wait_until(
            10**9,
            max_sleep_ns=50 * MS,
            keep_going=lambda: next(polls),
            clock=fake.clock,
            sleep=fake.sleep,
        )
        is None
    )
    assert len(fake.sleeps) == 2


def test_a_passed_deadline_returns_at_once():
    fake = FakeClock()
    fake.now = 5 * MS
    assert wait_until(MS, clock=fake.clock, sleep=fake.sleep) == 5 * MS + 1_000
    assert fake.sleeps == []


def test_the_real_wait_is_accurate_on_this_machine():
    import statistics
    import time

    start = time.monotonic_ns()
    lateness = []
    for i in range(1, 41):
        deadline = start + i * 2 * MS
        lateness.append(wait_until(deadline) - deadline)
    # busy-waiting the last ms: idle, all within 5 us; under load the loop is preempted and
    # catches up late, so ask only that a quarter of the deadlines is met within 0.2 ms
    assert statistics.quantiles(lateness, n=4)[0] < 200_000, lateness
    assert min(lateness) >= 0


# -- report -----------------------------------------------------------------------------------


def test_late_statistics():
    stats = LateStats.from_lateness([0, 10, 20, 2 * MS, 30, 5 * MS] + [0] * 94)
    assert stats.count == 100 and stats.late == 2 and stats.max_ns == 5 * MS
    assert stats.median_ns == 0 and stats.p99_ns == 2 * MS
    assert LateStats.from_lateness([]) == LateStats(0, 0, MS, 0, 0, 0)
    assert LateStats.from_lateness([3 * MS], threshold_ns=4 * MS).late == 0


def test_summary_line_has_counts_wall_time_achieved_rate_and_lateness():
    report = ReplayReport(
        counts={'/hvroc/state': 200, '/hvroc/task/events': 4},
        rate=4.0,
        scheduled_ns=497_500_000,
        wall_ns=500_000_000,
        late=LateStats(204, 1, MS, 2_000, 40_000, 3_500_000),
        skipped_topics=('/lbr/state',),
    )
    assert report.total == 204
    assert report.achieved_rate == pytest.approx(3.98)
    line = report.summary()
    assert '\n' not in line
    assert line == (
        'replayed 204 messages (/hvroc/state 200, /hvroc/task/events 4) in 0.500 s at 3.980x '
        '(requested 4x); late > 1 ms: 1 of 204, median 0.002 ms, p99 0.040 ms, max 3.500 ms; '
        'skipped (type not importable): /lbr/state'
    )
    looped = ReplayReport({'/a': 8}, 1.0, 10 * MS, 10 * MS, LateStats.from_lateness([0] * 8),
                          loops=2, interrupted=True)
    assert looped.summary().endswith('; interrupted') and ', 2 loops;' in looped.summary()
    empty = ReplayReport({'/a': 0}, 1.0, 0, 0, LateStats.from_lateness([]), loops=0)
    assert math.isnan(empty.achieved_rate)
    assert empty.summary().startswith(
        'replayed 0 messages (/a 0) in 0.000 s at n/a (requested 1x); late'
    )
    instant = ReplayReport({'/a': 2}, 0.01, 100, 30_000, LateStats.from_lateness([0, 0]))
    assert math.isnan(instant.achieved_rate)


# -- passes -----------------------------------------------------------------------------------


def _pass(times):
    return lambda: [('/t', t, i) for i, t in enumerate(times)]


def test_one_pass_yields_the_kept_messages_with_their_deadlines():
    schedule = Schedule.for_bag(T0, 2.0, 0.01)
    got = list(timeline(_pass([T0, T0 + 10 * MS, T0 + 30 * MS]), schedule))
    assert got == [(0, 0, '/t', 1), (10 * MS, 0, '/t', 2)]


def test_loop_passes_start_where_the_previous_one_ended():
    schedule = Schedule.for_bag(T0, 1.0)
    times = [T0 + 5 * MS, T0 + 20 * MS, T0 + 100 * MS]
    got = list(itertools.islice(timeline(_pass(times), schedule, loop=True), 9))
    assert [d for d, *_ in got] == [
        5 * MS, 20 * MS, 100 * MS, 105 * MS, 120 * MS, 200 * MS, 205 * MS, 220 * MS, 300 * MS
    ]
    assert [k for _, k, *_ in got] == [0, 0, 0, 1, 1, 1, 2, 2, 2]


def test_loop_stops_on_an_empty_pass_and_idles_on_a_pass_without_duration():
    schedule = Schedule.for_bag(T0, 1.0, 1.0)
    assert list(timeline(_pass([T0, T0 + 10 * MS]), schedule, loop=True)) == []
    flat = timeline(_pass([T0, T0]), Schedule.for_bag(T0, 4.0), loop=True, idle_pass_ns=7)
    assert [d for d, *_ in itertools.islice(flat, 6)] == [0, 0, 7, 7, 14, 14]


# -- clock ------------------------------------------------------------------------------------


def _stamped_pass(times):
    return lambda: [('/t', t, (t, i)) for i, t in enumerate(times)]


def test_clock_ticks_carry_the_bag_time_of_their_wall_time():
    # rate 2: bag time at wall time w is T0 + 2 w; messages due at 0, 5 and 15 ms.
    schedule = Schedule.for_bag(T0, 2.0)
    items = timeline(_stamped_pass([T0, T0 + 10 * MS, T0 + 30 * MS]), schedule)
    got = list(with_clock(items, 4 * MS, 2.0))
    assert got == [
        (0, 0, CLOCK_TOPIC, (T0, None)),
        (0, 0, '/t', (T0, 0)),
        (4 * MS, 0, CLOCK_TOPIC, (T0 + 8 * MS, None)),
        (5 * MS, 0, '/t', (T0 + 10 * MS, 1)),
        (8 * MS, 0, CLOCK_TOPIC, (T0 + 16 * MS, None)),
        (12 * MS, 0, CLOCK_TOPIC, (T0 + 24 * MS, None)),
        (15 * MS, 0, '/t', (T0 + 30 * MS, 2)),
    ]


def test_clock_restarts_with_every_pass_of_a_loop():
    schedule = Schedule.for_bag(T0, 1.0)
    items = timeline(_stamped_pass([T0, T0 + 10 * MS]), schedule, loop=True)
    ticks = [
        (due, bag_time - T0)
        for due, _, topic, (bag_time, _) in itertools.islice(with_clock(items, 5 * MS, 1.0), 11)
        if topic == CLOCK_TOPIC
    ]
    assert ticks == [(0, 0), (5 * MS, 5 * MS), (10 * MS, 10 * MS), (15 * MS, 5 * MS),
                     (20 * MS, 10 * MS), (25 * MS, 5 * MS)]


@pytest.mark.parametrize('clock_hz', [-1.0, math.nan, math.inf, 'fast'])
def test_a_clock_rate_that_is_not_a_finite_number_at_least_0_is_refused(clock_hz):
    with pytest.raises(ReplayError, match='clock rate must be'):
        ReplayOptions(clock_hz=clock_hz)
