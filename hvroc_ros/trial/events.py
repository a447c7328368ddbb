"""Task events on ``/hvroc/task/events`` (one JSON object per std_msgs/String) and the trial clock.

Time base. Every ``/hvroc/state`` message is stamped with the nominal time of its step,
``stamp_k = epoch + k * dt`` (integer ns; ``epoch`` = 0 in ``--lockstep``, the ROS time at start
in ``--realtime``). A trial starting at step ``s`` is due at ``due_ns = epoch + s * dt``, so any
node finds the sample index of a state within a trial as ``t = (stamp - due_ns) / dt`` without
knowing the epoch or counting messages.

Phases, each with ``trial``, ``phase``, ``start``, ``target`` (world positions [m]),
``condition``, ``step`` (the step the event refers to), ``due`` [s] and ``due_ns`` [ns] (the
stamp of that step), ``samples`` (N), ``dt`` [s] and ``analysed``:

``announce``
    Published ``announce_lead`` before the trial's first step: a display lets the block fall,
    and the sim, the simulated participant and the automation arm the trial from it. Nodes
    follow the trial clock from announcements, never from ``start``, so that in lockstep they
    act on exactly the right step.
``start`` / ``end``
    Published when the scheduler sees the trial's first / last state (t = 0 / t = N-1); also
    carry ``position``, the measured p of that state [m], and ``stamp`` [s].
``finished``
    The last step of the session (``step``, ``due_ns``), announced ``announce_lead`` ahead;
    ``trial`` is the number of trials.
``invalid``
    Published by the node that could not act on ``trial`` (``node``, ``reason``); analysis
    leaves the trial out.
"""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hvroc_ros.contract import NS_PER_S, EventError, decode_event, dt_to_ns, encode_event


@dataclass(frozen=True)
class Trial:
    """One reach of the task, as announced.

    Attributes
    ----------
    index : int
        Trial number, from 0.
    start, target : float
        World positions [m] of the start target and the target.
    condition : str
        ``human``, ``high`` or ``low``.
    step : int
        Step index of the first sample (t = 0).
    due_ns : int
        Stamp [ns] of the first sample.
    samples : int
        N, samples of the reach (t = 0 .. N-1).
    dt : float
        Sample time [s].
    analysed : bool
        True for the reaches the study analyses (-0.12 m -> +0.12 m by default).
    """

    index: int
    start: float
    target: float
    condition: str
    step: int
    due_ns: int
    samples: int
    dt: float
    analysed: bool = False

    @property
    def reach(self) -> float:
        """Nominal reach p_ref = target - start [m]."""
        return self.target - self.start

    @property
    def end_ns(self) -> int:
        """Stamp [ns] of the last sample (t = N-1)."""
        return self.due_ns + (self.samples - 1) * dt_to_ns(self.dt)

    def sample_index(self, stamp_ns: int) -> int | None:
        """Return t for a state stamp inside the trial, else None."""
        offset = stamp_ns - self.due_ns
        dt_ns = dt_to_ns(self.dt)
        if offset < 0 or offset % dt_ns:
            return None
        t = offset // dt_ns
        return t if t < self.samples else None

    def fields(self) -> dict[str, Any]:
        """Return the trial's event fields (without ``phase``)."""
        return {
            'trial': self.index,
            'start': self.start,
            'target': self.target,
            'condition': self.condition,
            'step': self.step,
            'due': self.due_ns / NS_PER_S,
            'due_ns': self.due_ns,
            'samples': self.samples,
            'dt': self.dt,
            'analysed': self.analysed,
        }


def trial_from_event(event: Mapping[str, Any]) -> Trial:
    """Build the :class:`Trial` an announce/start/end event describes."""
    try:
        trial = Trial(
            index=int(event['trial']),
            start=float(event['start']),
            target=float(event['target']),
            condition=str(event['condition']),
            step=int(event['step']),
            due_ns=int(event['due_ns']),
            samples=int(event['samples']),
            dt=float(event['dt']),
            analysed=bool(event.get('analysed', False)),
        )
    except (KeyError, TypeError, ValueError) as error:
        raise EventError(f'event is not a trial ({error!r})') from None
    if trial.samples < 2 or trial.dt <= 0:
        raise EventError(f'trial {trial.index}: samples must be >= 2 and dt > 0')
    return trial


@dataclass(frozen=True)
class Location:
    """Where a state stamp falls: its trial and sample index t."""

    trial: Trial
    t: int


class TrialClock:
    """The trials a node has been told about, looked up by state stamp.

    Parameters
    ----------
    dt : float
        The node's own sample time [s]; a trial announced on another grid is refused.
    condition : str, optional
        The session's condition; a trial announced for another one is refused (a scheduler of
        another session, or a wrong run file), so no node acts on it as this session's.
    """

    def __init__(self, dt: float, condition: str | None = None) -> None:
        self.dt = dt
        self.condition = condition
        self.dt_ns = dt_to_ns(dt)
        self._trials: dict[int, Trial] = {}
        self.refused: list[int] = []  # trials announced but not taken; the node marks them invalid
        self.invalid: set[int] = set()  # trials some node marked invalid
        self.finished_ns: int | None = None
        self.latest_stamp_ns: int | None = None

    def add(self, event: Mapping[str, Any]) -> str | None:
        """Take one decoded event into account; return a problem to log, or None.

        An announcement for a trial whose first step has already been processed is refused:
        starting a reach mid-way would be a silent wrong step.
        """
        phase = event['phase']
        if phase == 'invalid':
            self.invalid.add(int(event['trial']))
            return None
        if phase == 'finished':
            self.finished_ns = int(event['due_ns'])
            return None
        if phase != 'announce':
            return None
        trial = trial_from_event(event)
        if dt_to_ns(trial.dt) != self.dt_ns:
            self.refused.append(trial.index)
            return (
                f'trial {trial.index}: announced with dt {trial.dt} s but this node runs at '
                f'{self.dt} s; ignoring the trial'
            )
        if self.condition is not None and trial.condition != self.condition:
            self.refused.append(trial.index)
            return (
                f'trial {trial.index}: announced for condition {trial.condition} but this '
                f'session runs {self.condition}; ignoring the trial'
            )
        if self.latest_stamp_ns is not None and trial.due_ns <= self.latest_stamp_ns:
            self.refused.append(trial.index)
            return (
                f'trial {trial.index}: announced too late (due {trial.due_ns} ns, already at '
                f'{self.latest_stamp_ns} ns); ignoring the trial'
            )
        self._trials[trial.index] = trial
        return None

    def observe(self, stamp_ns: int) -> None:
        """Note that the state stamped ``stamp_ns`` is being processed; drop finished trials."""
        self.latest_stamp_ns = stamp_ns
        done = [i for i, trial in self._trials.items() if trial.end_ns < stamp_ns]
        for index in done:
            del self._trials[index]

    def locate(self, stamp_ns: int) -> Location | None:
        """Return the trial and t of the state stamped ``stamp_ns``, or None between trials."""
        for trial in self._trials.values():
            t = trial.sample_index(stamp_ns)
            if t is not None:
                return Location(trial, t)
        return None

    def overlapping(self, first_ns: int, last_ns: int) -> list[Trial]:
        """Return the trials with a sample stamped between ``first_ns`` and ``last_ns``."""
        return [t for t in self._trials.values() if t.due_ns <= last_ns and t.end_ns >= first_ns]

    def starting_at(self, stamp_ns: int) -> Trial | None:
        """Return the trial whose first sample is stamped ``stamp_ns``, if any."""
        for trial in self._trials.values():
            if trial.due_ns == stamp_ns:
                return trial
        return None

    def is_finished(self, stamp_ns: int) -> bool:
        """Return whether ``stamp_ns`` has reached the announced last step of the session."""
        return self.finished_ns is not None and stamp_ns >= self.finished_ns


class InvalidTrials:
    """The trials a node could not act on, each reported once as an ``invalid`` event.

    Parameters
    ----------
    node : str
        The reporting node's name, written into the event.
    """

    def __init__(self, node: str) -> None:
        self.node = node
        self.marked: set[int] = set()

    def mark(self, trial: int, reason: str) -> str | None:
        """Return the event text for a newly invalid trial, or None if it was marked before."""
        if trial in self.marked:
            return None
        self.marked.add(trial)
        return encode_event('invalid', {'trial': trial, 'node': self.node, 'reason': reason})


def take_event(clock: TrialClock, text: str) -> str | None:
    """Decode one event message into ``clock``; return a problem to log, or None."""
    try:
        return clock.add(decode_event(text))
    except EventError as error:
        return f'task event ignored: {error}'
