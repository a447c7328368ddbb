"""Loop timing statistics."""

import numpy as np
import pytest

from hvroc_ros.trial.timing import (
    DurationRecorder,
    LoopTimer,
    bare_loop,
    loop_stats,
    timing_warning,
)

MS = 1_000_000


def test_stats_of_a_synthetic_loop():
    deadlines = np.arange(10) * 10 * MS
    starts = deadlines + np.array([0, 1, 0, 0, 12, 0, 0, 0, 0, 2]) * MS
    stats = loop_stats(starts, deadlines, 10 * MS)
    assert stats.steps == 10
    assert stats.misses == 1  # 12 ms late at a 10 ms period
    assert stats.lateness_max_ms == 12.0
    assert stats.period_median_ms == 10.0


def test_timer_and_bare_loop():
    timer = LoopTimer(MS, capacity=3)
    for k in range(5):
        timer.record(k * MS, k * MS)
    assert timer.steps == 5 and timer.stats().steps == 3
    stats = bare_loop(0.002, 50)
    assert stats.steps == 50
    assert 1.0 < stats.period_median_ms < 3.0


def test_duration_recorder_quantiles_in_ms_and_us():
    recorder = DurationRecorder(capacity=1000)
    assert recorder.stats() == {'count': 0, 'median_ms': 0.0, 'p99_ms': 0.0, 'max_ms': 0.0}
    for delay_us in range(1, 102):  # 1 .. 101 us
        recorder.record(delay_us * 1000)
    stats = recorder.stats()
    assert stats['count'] == 101
    assert stats['median_ms'] == 0.051 and stats['max_ms'] == 0.101
    assert stats['p99_ms'] == pytest.approx(0.100)  # numpy's linear rule: 1 + 0.99 * 100 us
    kept_two = DurationRecorder(capacity=2)
    for ns in (1000, 3000, 999_000):  # the third is counted, not kept
        kept_two.record(ns)
    assert kept_two.stats('us') == {
        'count': 3, 'median_us': 2.0, 'p99_us': pytest.approx(2.98), 'max_us': 3.0,
    }


def test_timing_warning_thresholds():
    quiet = {'steps': 1000, 'misses': 10, 'period_p99_ms': 15.0}
    assert timing_warning(quiet, 0.01) == ''  # 1 % and 1.5 dt are still fine
    missed = {**quiet, 'misses': 11}
    assert timing_warning(missed, 0.01) == '11 of 1000 deadlines missed (1.1%)'
    slow = {**quiet, 'period_p99_ms': 15.5}
    assert timing_warning(slow, 0.01) == 'p99 period 15.50 ms > 1.5 dt'
