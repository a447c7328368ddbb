"""The falling-block task schedule: sequences, timeline, event cursor."""

import itertools

import pytest

from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.task.schedule import (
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


def test_top_up_reaches_keep_the_alternation_and_replace_the_finish():
    """Appended analysed reaches follow the last trial seamlessly, and the finish moves on."""
    config = ScheduleConfig(alternating_targets(4), -0.12, 10, 0.01, start_delay=0.1,
                            hold=0.05, announce_lead=0.05)
    schedule = TaskSchedule(config)
    planned_finish = schedule.finished_step
    asked = []

    def top_up(s: TaskSchedule) -> None:
        if not asked:  # once: two analysed reaches for two invalid ones
            asked.append(s.add_analysed_reaches(2))

    cursor = EventCursor(schedule, anchor_ns=0, before_finish=top_up)
    events = [event for step in range(1000) for event in cursor.due(step)]
    assert asked == [3]  # the block ended at -0.12: +0.12, back, +0.12
    trials = schedule.trials()
    assert [t.target for t in trials] == [0.12, -0.12, 0.12, -0.12, 0.12, -0.12, 0.12]
    assert all(a.target == b.start for a, b in itertools.pairwise(trials))
    assert trials[4].step == planned_finish  # where the block would have finished
    assert (schedule.planned, schedule.planned_analysed, schedule.top_up) == (4, 2, 3)
    assert schedule.n_analysed == 4
    phases = [phase for phase, _ in events]
    assert phases.count('finished') == 1 and phases[-1] == 'finished'
    assert phases.count('announce') == 7 and phases.count('end') == 7
    finished = events[-1][1]
    assert (finished['planned'], finished['planned_analysed'], finished['top_up']) == (4, 2, 3)
    assert finished['step'] == schedule.finished_step > planned_finish
    # Each trial's events come once, in order, each announced before it starts.
    announced = [fields['trial'] for phase, fields in events if phase == 'announce']
    assert announced == list(range(7))


def test_top_up_from_the_analysed_target_goes_back_first():
    schedule = TaskSchedule(ScheduleConfig(alternating_targets(3), -0.12, 10, 0.01))
    assert schedule.add_analysed_reaches(1) == 2  # ended at +0.12: back to -0.12, then the reach
    assert [t.analysed for t in schedule.trials()[3:]] == [False, True]
