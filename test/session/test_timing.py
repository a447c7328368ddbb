"""Loop timing statistics."""

import numpy as np

from hvroc_ros.session.timing import LoopTimer, bare_loop, loop_stats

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
