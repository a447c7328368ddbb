"""The falling-block task: trial sequence and timing, as a list of events per step (pure).

Timeline of trial j (all in steps of ``dt``)::

    announce          start (t = 0)                 end (t = N-1)        next start
    s_j - lead  ...   s_j  ...........................  s_j + N - 1  hold  s_{j+1}

with ``s_0 = start_delay / dt`` and ``s_{j+1} = s_j + N - 1 + hold`` (hold >= 1 step). Each trial
starts where the previous one's target was (the first at ``initial_position``). The session ends
at ``finished_step = s_last + N - 1 + hold``, announced like a trial.
"""

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hvroc_ros.contract import ANALYSED_TRANSITION_M, TARGETS_M, dt_to_ns
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.trial.events import Trial

PAPER_REPETITIONS = 75
PAPER_ANALYSED = 17
SEQUENCE_MODES = ('alternate', 'paper', 'explicit')


def alternating_targets(n_trials: int, low: float = -0.12, high: float = 0.12) -> list[float]:
    """Targets of ``n_trials`` reaches low -> high -> low ..., starting at ``low``."""
    if n_trials < 1:
        raise ParameterError(f'trials: must be >= 1, got {n_trials}')
    return [high if j % 2 == 0 else low for j in range(n_trials)]


def paper_targets(seed: int = 0) -> list[float]:
    """Return 75 targets over -0.12 / 0 / +0.12 m, 17 reaches -0.12 -> +0.12, from -0.12 m.

    The paper gives the counts (75 repetitions, 17 of them -12 cm -> +12 cm) but not the order.
    This is a fixed shuffle of 17 cycles (+0.12, -0.12) and 10 cycles (0, +0.12, 0, -0.12), each
    starting and ending at -0.12 m, then a last reach to 0 m.
    """
    low, mid, high = TARGETS_M
    cycles = [(high, low)] * PAPER_ANALYSED + [(mid, high, mid, low)] * 10
    order = np.random.default_rng(seed).permutation(len(cycles))
    targets = [target for i in order for target in cycles[i]] + [mid]
    assert len(targets) == PAPER_REPETITIONS
    return targets


@dataclass(frozen=True)
class ScheduleConfig:
    """Parameters of the task.

    Attributes
    ----------
    targets : sequence of float
        World target [m] of each trial, in order.
    initial_position : float
        Where the first trial starts [m].
    samples : int
        N, samples per trial.
    dt : float
        Sample time [s].
    start_delay, hold, announce_lead : float
        First start after the session start, time between a trial's end and the next start,
        and how early a trial is announced [s].
    condition : str
    analysed : (float, float)
        Start and target [m] of the reaches marked ``analysed``.
    """

    targets: Sequence[float]
    initial_position: float
    samples: int
    dt: float
    start_delay: float = 1.0
    hold: float = 0.5
    announce_lead: float = 0.5
    condition: str = 'human'
    analysed: tuple[float, float] = ANALYSED_TRANSITION_M

    def __post_init__(self) -> None:
        if not self.targets:
            raise ParameterError('sequence: needs at least one target')
        if self.samples < 2:
            raise ParameterError(f'trial_samples: must be >= 2, got {self.samples}')
        for name in ('dt', 'announce_lead'):
            if not getattr(self, name) > 0:
                raise ParameterError(f'{name}: must be > 0, got {getattr(self, name)!r}')
        for name in ('start_delay', 'hold'):
            if not getattr(self, name) >= 0:
                raise ParameterError(f'{name}: must be >= 0, got {getattr(self, name)!r}')


def _steps(seconds: float, dt: float) -> int:
    return round(seconds / dt)


class TaskSchedule:
    """All trials of a session and the events due at each step.

    Parameters
    ----------
    config : ScheduleConfig
    """

    def __init__(self, config: ScheduleConfig) -> None:
        self.config = config
        self.dt_ns = dt_to_ns(config.dt)
        self.hold_steps = max(1, _steps(config.hold, config.dt))
        self.lead_steps = max(1, _steps(config.announce_lead, config.dt))
        self._plans: list[tuple[int, float, float, int, bool]] = []
        self._next_step = _steps(config.start_delay, config.dt)
        self._position = float(config.initial_position)
        for target in config.targets:
            self._append(target)
        self.planned = len(self._plans)
        self.planned_analysed = self.n_analysed

    def _append(self, target: float) -> None:
        start, analysed = self._position, self.config.analysed
        is_analysed = bool(np.isclose(start, analysed[0]) and np.isclose(target, analysed[1]))
        self._plans.append((len(self._plans), start, float(target), self._next_step, is_analysed))
        self._position = float(target)
        self._next_step += self.config.samples - 1 + self.hold_steps

    @property
    def finished_step(self) -> int:
        """The session's last step: one hold after the last trial's last sample."""
        return self._next_step

    @property
    def top_up(self) -> int:
        """Trials appended after the planned ones (:meth:`add_analysed_reaches`)."""
        return len(self._plans) - self.planned

    def add_analysed_reaches(self, count: int) -> int:
        """Append ``count`` analysed reaches after the last trial; return the trials added.

        Each is preceded by a reach back to the analysed start when the last trial ends
        elsewhere, so an alternating sequence stays alternating. The new trials start where
        the session would have finished, which is also when that was to be announced.
        """
        before = len(self._plans)
        start, target = self.config.analysed
        for _ in range(count):
            if not np.isclose(self._position, start):
                self._append(start)
            self._append(target)
        return len(self._plans) - before

    def trials(self, anchor_ns: int = 0) -> list[Trial]:
        """Return every trial, with stamps relative to the stamp ``anchor_ns`` of step 0."""
        cfg = self.config
        return [
            Trial(
                index,
                start,
                target,
                cfg.condition,
                step,
                anchor_ns + step * self.dt_ns,
                cfg.samples,
                cfg.dt,
                analysed,
            )
            for index, start, target, step, analysed in self._plans
        ]

    @property
    def n_analysed(self) -> int:
        """Number of analysed trials."""
        return sum(plan[4] for plan in self._plans)

    def timeline(self, anchor_ns: int = 0) -> list[tuple[int, str, dict[str, Any]]]:
        """Return ``(publish step, phase, fields)`` of every event, sorted by publish step.

        ``announce`` and ``finished`` are published ``announce_lead`` before their step (at step
        0 at the earliest); ``start`` and ``end`` at their step.
        """
        entries: list[tuple[int, int, str, dict[str, Any]]] = []
        for trial in self.trials(anchor_ns):
            fields = trial.fields()
            end = trial.step + trial.samples - 1
            entries.append((max(trial.step - self.lead_steps, 0), 0, 'announce', fields))
            entries.append((trial.step, 1, 'start', fields))
            entries.append((end, 2, 'end', {**fields, 'step': end}))
        last = self.finished_step
        entries.append(
            (
                max(last - self.lead_steps, 0),
                3,
                'finished',
                {
                    'trial': len(self._plans),
                    'planned': self.planned,
                    'planned_analysed': self.planned_analysed,
                    'top_up': self.top_up,
                    'condition': self.config.condition,
                    'step': last,
                    'due': (anchor_ns + last * self.dt_ns) / 1e9,
                    'due_ns': anchor_ns + last * self.dt_ns,
                    'dt': self.config.dt,
                },
            )
        )
        entries.sort(key=lambda entry: (entry[0], entry[1], entry[3]['step']))
        return [(step, phase, fields) for step, _, phase, fields in entries]


class EventCursor:
    """Hands out the events of a :class:`TaskSchedule` as the steps go by, each exactly once.

    Parameters
    ----------
    schedule : TaskSchedule
    anchor_ns : int
        Stamp [ns] of step 0 (the first state the scheduler sees).
    before_finish : callable, optional
        Called with the schedule just before ``finished`` would be handed out; it may append
        trials to the schedule (top-up trials), and then their events come instead.
    """

    def __init__(
        self,
        schedule: TaskSchedule,
        anchor_ns: int,
        before_finish: Callable[[TaskSchedule], None] | None = None,
    ) -> None:
        self.schedule = schedule
        self._timeline = schedule.timeline(anchor_ns)
        self._next = 0
        self.dt_ns = schedule.dt_ns
        self.anchor_ns = anchor_ns
        self._before_finish = before_finish

    def step_of(self, stamp_ns: int) -> int:
        """Return the step index of a state stamp."""
        return (stamp_ns - self.anchor_ns) // self.dt_ns

    def due(self, step: int) -> list[tuple[str, dict[str, Any]]]:
        """Return the events to publish at ``step`` (and any earlier ones not yet handed out)."""
        out = []
        while self._next < len(self._timeline) and self._timeline[self._next][0] <= step:
            _, phase, fields = self._timeline[self._next]
            if phase == 'finished' and self._extended():
                continue
            out.append((phase, fields))
            self._next += 1
        return out

    def _extended(self) -> bool:
        """Let ``before_finish`` append trials; if it did, take their events in."""
        if self._before_finish is None:
            return False
        trials = len(self.schedule.trials())
        self._before_finish(self.schedule)
        if len(self.schedule.trials()) == trials:
            return False
        # Everything handed out so far stays; the new trials' events replace the finish.
        self._timeline = self._timeline[:self._next] + [
            entry for entry in self.schedule.timeline(self.anchor_ns)
            if entry[1] == 'finished' or entry[2]['trial'] >= trials
        ]
        return True

    @property
    def done(self) -> bool:
        """True once every event has been handed out."""
        return self._next >= len(self._timeline)
