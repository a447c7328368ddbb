"""The falling-block task schedule: sequences, timeline, event cursor."""

import itertools

import pytest

from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.session.schedule import (
    PAPER_ANALYSED,
    PAPER_REPETITIONS,
    EventCursor,
    ScheduleConfig,
    TaskSchedule,
    alternating_targets,
    paper_targets,
)


def test_alternating_sequence_marks_half_as_analysed():
    schedule = TaskSchedule(ScheduleConfig(alternating_targets(200), -0.12, 100, 0.01))
    trials = schedule.trials()
    assert len(trials) == 200
    assert schedule.n_analysed == 100
    assert all(t.analysed == (t.start == -0.12 and t.target == 0.12) for t in trials)
    assert all(a.target == b.start for a, b in itertools.pairwise(trials))


def test_paper_sequence_has_the_papers_counts():
    targets = paper_targets()
    schedule = TaskSchedule(ScheduleConfig(targets, -0.12, 100, 0.01))
    assert len(targets) == PAPER_REPETITIONS
    assert schedule.n_analysed == PAPER_ANALYSED
    assert set(targets) == {-0.12, 0.0, 0.12}
    assert paper_targets() == targets  # fixed order


def test_timing_in_steps():
    config = ScheduleConfig(
        [0.12, -0.12], -0.12, 100, 0.01, start_delay=1.0, hold=0.5, announce_lead=0.3
    )
    schedule = TaskSchedule(config)
    first, second = schedule.trials(anchor_ns=5)
    assert (first.step, second.step) == (100, 100 + 99 + 50)
    assert first.due_ns == 5 + 100 * 10_000_000
    assert schedule.finished_step == second.step + 99 + 50
    timeline = schedule.timeline()
    assert timeline[0][:2] == (70, 'announce')
    phases = [(step, phase) for step, phase, _ in timeline]
    assert (100, 'start') in phases and (199, 'end') in phases
    assert phases[-1] == (schedule.finished_step - 30, 'finished')
    assert timeline[-1][2]['step'] == schedule.finished_step


def test_cursor_hands_out_each_event_once_and_catches_up():
    schedule = TaskSchedule(
        ScheduleConfig([0.12], -0.12, 10, 0.01, start_delay=0.1, hold=0.05, announce_lead=0.05)
    )
    cursor = EventCursor(schedule, anchor_ns=0)
    assert cursor.due(4) == []
    assert [p for p, _ in cursor.due(5)] == ['announce']
    assert [p for p, _ in cursor.due(30)] == ['start', 'end', 'finished']
    assert cursor.done
    assert cursor.due(40) == []


@pytest.mark.parametrize(
    'kwargs, match',
    [
        ({'targets': []}, 'sequence'),
        ({'samples': 1}, 'trial_samples'),
        ({'hold': -1.0}, 'hold'),
    ],
)
def test_config_rejects(kwargs, match):
    values = {'targets': [0.12], 'initial_position': -0.12, 'samples': 100, 'dt': 0.01, **kwargs}
    with pytest.raises(ParameterError, match=match):
        ScheduleConfig(**values)
