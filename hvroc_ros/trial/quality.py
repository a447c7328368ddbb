"""Per-trial data quality: which trials a run spoiled, and whether the run still serves (pure).

A fault that belongs to one trial (a stale input, a safety clamp, late ticks, states missing
from the bag, a node that could not act on the trial) spoils that trial only: the node that saw
it announces an ``invalid`` event with a reason, and the analysis leaves the trial out. A run
with spoiled trials is ``degraded``, not failed; it is refused only when fewer valid analysed
reaches remain than the block needs (``min_valid_analysed``, announced with ``finished``).
Faults that are not trial-bound (a dead node, an unreadable bag, a refused graph, an error
logged outside any trial) still fail the run.

A reason reads ``category: detail``; the category (:func:`reason_category`) is what the summary
counts, e.g. ``3 stale human force, 1 deadline misses``.
"""

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from hvroc_ros.contract import dt_to_ns
from hvroc_ros.trial.events import Trial

STATES_MISSING = 'states missing from the bag'
DEADLINE_MISSES = 'deadline misses'
FIRST_STATE_NOT_SEEN = 'first state not seen'
NON_FINITE_STATE = 'non-finite state'
WATCHDOG = 'watchdog fade'
SAFETY_CLAMP = 'safety clamp'


def reason_category(reason: str) -> str:
    """Return the category of a reason: the text before its first colon."""
    return reason.partition(':')[0].strip()


def input_reason(name: str, status: str) -> str:
    """Return the category of a bad input: ``stale human force``, ``missing automation force``."""
    return f'{status} {name} force'


@dataclass(frozen=True)
class TrialFault:
    """One invalid trial: who marked it and why."""

    trial: int
    node: str
    reason: str

    def as_record(self) -> dict[str, Any]:
        """Return the fault as ``session.json`` holds it."""
        return {'trial': self.trial, 'node': self.node, 'reason': self.reason}


@dataclass(frozen=True)
class RunQuality:
    """The data quality of one run, read from its bag.

    Attributes
    ----------
    planned, planned_analysed : int
        Trials, and analysed reaches, the block planned (before top-up trials).
    announced : int
        Trials announced, top-up trials included.
    recorded : int
        Trials whose every state is in the bag.
    valid, valid_analysed : int
        Trials recorded whole and not marked invalid; of them, the analysed reaches.
    invalid : list of TrialFault
        Every invalid trial once (its first reason), by trial number.
    top_up : int
        Trials appended because analysed reaches were invalid.
    min_valid_analysed : int
        Valid analysed reaches the block needs; fewer and the run is refused.
    lost_states : int
        States the sim published that the bag lacks.
    """

    planned: int
    planned_analysed: int
    announced: int
    recorded: int
    valid: int
    valid_analysed: int
    invalid: list[TrialFault] = field(default_factory=list)
    top_up: int = 0
    min_valid_analysed: int = 0
    lost_states: int = 0

    @property
    def status(self) -> str:
        """``ok``: nothing spoiled; ``degraded``: trials spoiled or states lost."""
        return 'degraded' if self.invalid or self.lost_states else 'ok'

    @property
    def enough(self) -> bool:
        """Whether the run holds the valid analysed reaches its block needs."""
        return self.valid_analysed >= self.min_valid_analysed

    def reasons(self) -> Counter:
        """Return the invalid trials per reason category, commonest first."""
        return Counter(reason_category(fault.reason) for fault in self.invalid)

    def reason_phrase(self, most: int | None = None) -> str:
        """Return ``3 stale human force, 1 deadline misses`` (the ``most`` commonest)."""
        return ', '.join(f'{n} {reason}' for reason, n in self.reasons().most_common(most))

    def phrase(self) -> str:
        """Return the summary's part: valid analysed reaches, the invalid ones, top-up trials."""
        text = f'{self.valid_analysed}/{self.planned_analysed} valid analysed reaches'
        if self.invalid:
            text += f' ({len(self.invalid)} invalid: {self.reason_phrase()})'
        if self.top_up:
            text += f', {self.top_up} top-up trial{"s" if self.top_up != 1 else ""}'
        return text

    def as_record(self) -> dict[str, Any]:
        """Return the run's quality fields of ``session.json``."""
        return {
            'quality': self.status,
            'planned': self.planned,
            'planned_analysed': self.planned_analysed,
            'announced': self.announced,
            'recorded': self.recorded,
            'valid': self.valid,
            'valid_analysed': self.valid_analysed,
            'min_valid_analysed': self.min_valid_analysed,
            'top_up': self.top_up,
            'lost_states': self.lost_states,
            'invalid': [fault.as_record() for fault in self.invalid],
        }


def missing_states(trial: Trial, states: dict[int, Any]) -> int:
    """Return how many of a trial's states the bag lacks."""
    dt_ns = dt_to_ns(trial.dt)
    return sum(trial.due_ns + t * dt_ns not in states for t in range(trial.samples))


def assess(
    trials: list[Trial],
    events: list[dict],
    states: dict[int, Any],
    lost_states: int = 0,
) -> RunQuality:
    """Assess a run from what its bag holds: announced trials, events, states.

    A trial with states missing from the bag is invalid even if no node said so (a stalled
    recorder cannot announce what it never received). The block's plan comes from the
    ``finished`` event; a run that never announced it counts its announced trials as planned.
    """
    faults: dict[int, TrialFault] = {}
    for event in events:
        if event['phase'] == 'invalid':
            index = int(event['trial'])
            faults.setdefault(index, TrialFault(index, str(event.get('node', '?')),
                                                str(event.get('reason', 'marked invalid'))))
    recorded = 0
    for trial in trials:
        missing = missing_states(trial, states)
        if missing:
            faults.setdefault(trial.index, TrialFault(
                trial.index, 'recorder',
                f'{STATES_MISSING}: {missing} of {trial.samples}',
            ))
        else:
            recorded += 1
    valid = [trial for trial in trials if trial.index not in faults]
    finished = next((e for e in events if e['phase'] == 'finished'), {})
    analysed = sum(trial.analysed for trial in trials)
    top_up = int(finished.get('top_up', 0))
    return RunQuality(
        planned=int(finished.get('planned', len(trials) - top_up)),
        planned_analysed=int(finished.get('planned_analysed', analysed)),
        announced=len(trials),
        recorded=recorded,
        valid=len(valid),
        valid_analysed=sum(trial.analysed for trial in valid),
        invalid=[faults[index] for index in sorted(faults)],
        top_up=top_up,
        min_valid_analysed=int(finished.get('min_valid_analysed', 0)),
        lost_states=lost_states,
    )


class TrialDeadlines:
    """The realtime loop's late ticks within each trial, against the trial's budget.

    A trial is spoiled when more than ``budget`` of its ticks miss their deadline (start a
    period or more late), or when any gap between two ticks, or any tick's lateness (the loop
    catching up after a stall), exceeds ``gap_max_ns``: the participant then felt a held force
    for that long, which no model of the reach includes.

    Parameters
    ----------
    period_ns : int
    budget : float
        Largest fraction of a trial's ticks that may miss.
    gap_max_ns : int
    """

    def __init__(self, period_ns: int, budget: float, gap_max_ns: int) -> None:
        self.period_ns = int(period_ns)
        self.budget = float(budget)
        self.gap_max_ns = int(gap_max_ns)
        self._trial: int | None = None
        self._misses = 0
        self._previous_ns: int | None = None

    def tick(self, trial: Trial | None, start_ns: int, deadline_ns: int) -> str | None:
        """Note one tick of ``trial`` (None between trials); return a reason once it is spoiled.

        The caller marks the trial once; later reasons for the same trial are not returned.
        """
        previous, self._previous_ns = self._previous_ns, start_ns
        if trial is None:
            return None
        if trial.index != self._trial:
            self._trial, self._misses = trial.index, 0
        self._misses += start_ns - deadline_ns >= self.period_ns
        if previous is not None and start_ns - previous > self.gap_max_ns:
            return (f'{DEADLINE_MISSES}: a gap of {(start_ns - previous) / 1e6:.0f} ms between '
                    f'two ticks (at most {self.gap_max_ns / 1e6:.0f} ms)')
        if start_ns - deadline_ns > self.gap_max_ns:  # catching up after a stall
            return (f'{DEADLINE_MISSES}: a tick {(start_ns - deadline_ns) / 1e6:.0f} ms late '
                    f'(at most {self.gap_max_ns / 1e6:.0f} ms)')
        if self._misses > self.budget * trial.samples:
            return (f'{DEADLINE_MISSES}: {self._misses} of {trial.samples} ticks late '
                    f'(budget {self.budget:.0%})')
        return None
