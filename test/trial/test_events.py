"""Task events: JSON round trip, validation and the trial clock."""

import json

import pytest

from hvroc_ros.contract import EventError, decode_event, dt_to_ns, encode_event
from hvroc_ros.task.schedule import ScheduleConfig, TaskSchedule
from hvroc_ros.trial.events import TrialClock, trial_from_event

DT_NS = dt_to_ns(0.01)


def announce(index=0, step=100, samples=100, dt=0.01, anchor=0):
    schedule = TaskSchedule(ScheduleConfig([0.12], -0.12, samples, dt, start_delay=step * dt))
    trial = schedule.trials(anchor)[0]
    return decode_event(encode_event('announce', {**trial.fields(), 'trial': index}))


def test_round_trip_keeps_the_contract_fields():
    event = announce()
    for key in ('trial', 'phase', 'start', 'target', 'condition', 'step', 'due', 'due_ns'):
        assert key in event
    trial = trial_from_event(event)
    assert (trial.start, trial.target, trial.step, trial.due_ns) == (-0.12, 0.12, 100, 100 * DT_NS)
    assert trial.reach == pytest.approx(0.24)
    assert trial.analysed


@pytest.mark.parametrize(
    'text, match',
    [
        ('not json', 'not JSON'),
        ('[1, 2]', 'not a JSON object'),
        ('{"phase": "jump"}', 'phase'),
        ('{"phase": "start", "trial": 0}', 'missing'),
    ],
)
def test_decode_rejects(text, match):
    with pytest.raises(EventError, match=match):
        decode_event(text)


def test_decode_rejects_non_finite_numbers():
    event = json.loads(encode_event('announce', trial_from_event(announce()).fields()))
    event['due_ns'] = float('nan')
    with pytest.raises(EventError, match='due_ns must be a finite number'):
        decode_event(json.dumps(event))


def test_clock_locates_samples():
    clock = TrialClock(0.01)
    assert clock.add(announce()) is None
    assert clock.locate(99 * DT_NS) is None
    where = clock.locate(100 * DT_NS)
    assert (where.trial.index, where.t) == (0, 0)
    assert clock.locate(199 * DT_NS).t == 99
    assert clock.locate(200 * DT_NS) is None
    assert clock.starting_at(100 * DT_NS).index == 0
    assert clock.locate(100 * DT_NS + 1) is None  # off the grid


def test_clock_refuses_late_announcements_and_other_grids():
    clock = TrialClock(0.01)
    clock.observe(100 * DT_NS)
    assert 'too late' in clock.add(announce())
    assert clock.locate(100 * DT_NS) is None
    assert 'dt 0.001' in TrialClock(0.01).add(announce(dt=0.001))


def test_clock_forgets_finished_trials_and_knows_the_end():
    clock = TrialClock(0.01)
    clock.add(announce())
    clock.observe(200 * DT_NS)
    assert clock.locate(150 * DT_NS) is None
    assert not clock.is_finished(300 * DT_NS)
    clock.add({'phase': 'finished', 'trial': 1, 'step': 300, 'due_ns': 300 * DT_NS})
    assert clock.is_finished(300 * DT_NS)


def test_a_trial_announced_for_another_condition_is_refused_and_marked():
    """A scheduler of another session (or a wrong run file) never drives this session's nodes."""
    clock = TrialClock(0.01, 'high')
    event = {'phase': 'announce', 'trial': 4, 'start': -0.12, 'target': 0.12,
             'condition': 'low', 'step': 10, 'due_ns': 100_000_000, 'samples': 5, 'dt': 0.01}
    problem = clock.add(event)
    assert problem == ('trial 4: announced for condition low but this session runs high; '
                       'ignoring the trial')
    assert clock.refused == [4] and clock.locate(100_000_000) is None
    assert TrialClock(0.01, 'low').add(event) is None
