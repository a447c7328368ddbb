"""The shared input guards: finite check, zero-order hold with staleness, lockstep matching."""

import math

import pytest

from hvroc_ros.trial.guards import (
    InputGuard,
    InputStatus,
    all_finite,
    finite_or_none,
    saturate,
)

MS = 1_000_000


@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf, 'x', None, True])
def test_finite_or_none_rejects(value):
    assert finite_or_none(value) is None


def test_finite_or_none_accepts_numbers():
    assert finite_or_none(3) == 3.0
    assert finite_or_none(-1.5) == -1.5
    assert all_finite(0.0, 1.0, -2.0)
    assert not all_finite(0.0, math.nan)


def test_saturate():
    assert saturate(3.0, 2.0) == (2.0, True)
    assert saturate(-3.0, 2.0) == (-2.0, True)
    assert saturate(1.0, 2.0) == (1.0, False)


def test_hold_is_fresh_then_stale():
    guard = InputGuard('human force', timeout_ns=50 * MS)
    assert guard.hold(0).status is InputStatus.MISSING
    guard.receive(12.5, stamp_ns=0, received_ns=100 * MS)
    assert guard.hold(140 * MS).value == 12.5
    assert guard.hold(140 * MS).ok
    stale = guard.hold(151 * MS)
    assert (stale.value, stale.status) == (0.0, InputStatus.STALE)


@pytest.mark.parametrize('bad', [math.nan, math.inf])
def test_non_finite_is_latched_as_zero(bad):
    guard = InputGuard('human force', timeout_ns=50 * MS)
    guard.receive(5.0, stamp_ns=0, received_ns=0)
    assert not guard.receive(bad, stamp_ns=10, received_ns=1)
    held = guard.hold(2)
    assert (held.value, held.status) == (0.0, InputStatus.NOT_FINITE)
    matched = guard.matching(10)
    assert (matched.value, matched.status) == (0.0, InputStatus.NOT_FINITE)
    assert guard.has_answer(10)


def test_matching_needs_the_same_stamp():
    guard = InputGuard('automation input', timeout_ns=MS)
    guard.receive(2.0, stamp_ns=10, received_ns=0)
    assert guard.matching(10).value == 2.0
    missing = guard.matching(20)
    assert (missing.value, missing.status) == (0.0, InputStatus.MISSING)
    assert not guard.has_answer(20)


def test_report_only_on_transitions():
    guard = InputGuard('human force', timeout_ns=MS)
    guard.receive(1.0, 0, 0)
    assert guard.report(guard.hold(0)) is None  # ok -> ok
    stale = guard.hold(10 * MS)
    assert 'stale' in guard.report(stale)
    assert guard.report(stale) is None  # still stale: no repeat
    guard.receive(1.0, 1, 10 * MS)
    assert 'recovered' in guard.report(guard.hold(10 * MS))


def test_an_input_that_has_not_spoken_yet_is_missing_only_after_the_timeout():
    guard = InputGuard('human force', 100 * MS)
    guard.start(1_000 * MS)
    waiting = guard.hold(1_100 * MS)
    assert waiting.ok and waiting.value == 0.0
    assert guard.report(waiting) is None
    assert guard.hold(1_101 * MS).status is InputStatus.MISSING
    guard.receive(3.0, 0, 1_050 * MS)
    assert guard.hold(1_101 * MS).value == 3.0
