"""Cut recorded sessions into trials on the model grid, from the task events.

Every ``/hvroc/state`` message is stamped with the nominal time of its step and every trial's
events carry its first step's stamp ``due_ns``, its sample time and its number of samples
(:mod:`hvroc_ros.trial.events`), so a state belongs to sample t of a trial exactly when
``stamp = due_ns + t * dt``: no resampling, no kinematic detection. Each trial is re-referenced
to its own start: p minus the measured p of its first state.
"""

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hvroc_ros.analysis.recording import load_recording
from hvroc_ros.contract import dt_to_ns
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.bag import require_closed
from hvroc_ros.trial.events import Trial

CHANNELS = ('p', 'v', 'f')


class SegmentationError(HvrocError, ValueError):
    """The recording holds no usable trials of the kind asked for."""


@dataclass(frozen=True)
class TrialSet:
    """Trials of one condition and one transition, on a common grid.

    Attributes
    ----------
    condition : str
    start, target : float
        World positions [m] of the transition.
    dt : float
        Sample time [s].
    data : (M, N, 3) ndarray
        p (re-referenced to each trial's start) [m], v [m/s] and f [N] of M trials.
    trials : tuple of int
        Trial numbers, in the order of ``data``.
    sources : tuple of str
        The bags the trials came from.
    excluded : int
        Complete trials of this condition and transition left out because a node marked them
        ``invalid`` (it could not act on them as the model assumes).
    """

    condition: str
    start: float
    target: float
    dt: float
    data: np.ndarray
    trials: tuple[int, ...]
    sources: tuple[str, ...]
    excluded: int = 0

    @property
    def reach(self) -> float:
        """Nominal reach target - start [m]."""
        return self.target - self.start


def read_trials(bag: str | Path) -> tuple[list[Trial], dict[int, np.ndarray], set[int]]:
    """Return the trials a bag announces, per trial number its samples (N, 3), and the invalid.

    A trial whose recording misses any of its samples (the session stopped, a message was lost)
    is left out rather than padded; the third value holds the trials a node marked invalid.
    """
    recording = load_recording(bag)
    complete = {}
    for trial in recording.trials:
        dt_ns = dt_to_ns(trial.dt)
        stamps = [trial.due_ns + t * dt_ns for t in range(trial.samples)]
        if all(stamp in recording.states for stamp in stamps):
            complete[trial.index] = np.array([recording.states[stamp] for stamp in stamps])
    return recording.trials, complete, recording.invalid


def segment(
    bags: Iterable[str | Path],
    *,
    condition: str | None = None,
    transition: tuple[float, float] | None = None,
    analysed_only: bool = False,
) -> list[TrialSet]:
    """Group the complete trials of one or more bags by (condition, start, target).

    Parameters
    ----------
    bags : iterable of paths
    condition : str, optional
        Keep only this condition ('human', 'high', 'low').
    transition : (start, target), optional
        Keep only this transition [m] (matched to 1 mm).
    analysed_only : bool
        Keep only trials the scheduler marked for analysis.

    Returns
    -------
    list of TrialSet
        Sorted by condition, start, target.

    Raises
    ------
    SegmentationError
        If no trial is left, or trials of one group disagree on dt or N.
    UnclosedBagError
        If a bag was not closed by its recorder (checked for every bag before any is read).
    """
    bags = list(bags)
    for bag in bags:
        require_closed(bag)
    groups: dict[tuple[str, float, float], list[tuple[str, Trial, np.ndarray]]] = defaultdict(list)
    excluded: dict[tuple[str, float, float], int] = defaultdict(int)
    for bag in bags:
        trials, complete, invalid = read_trials(bag)
        for trial in trials:
            if trial.index not in complete:
                continue
            if condition is not None and trial.condition != condition:
                continue
            if analysed_only and not trial.analysed:
                continue
            key = (trial.condition, round(trial.start, 3), round(trial.target, 3))
            if transition is not None and key[1:] != tuple(round(x, 3) for x in transition):
                continue
            if trial.index in invalid:
                excluded[key] += 1
                continue
            groups[key].append((str(bag), trial, complete[trial.index]))
    if not groups:
        wanted = ', '.join(
            text for text in (
                f'condition {condition}' if condition else '',
                f'transition {transition[0]:+.2f} -> {transition[1]:+.2f} m' if transition else '',
            ) if text
        )
        raise SegmentationError(f'no complete trials{" of " + wanted if wanted else ""} found')
    sets = []
    for (name, start, target), members in sorted(groups.items()):
        grids = {(trial.dt, trial.samples) for _, trial, _ in members}
        if len(grids) > 1:
            raise SegmentationError(
                f'{name} {start:+.2f} -> {target:+.2f} m: trials on different grids '
                f'{sorted(grids)}'
            )
        data = np.stack([samples for _, _, samples in members])
        data[:, :, 0] -= data[:, :1, 0]
        sets.append(TrialSet(
            condition=name,
            start=start,
            target=target,
            dt=members[0][1].dt,
            data=data,
            trials=tuple(trial.index for _, trial, _ in members),
            sources=tuple(sorted({source for source, _, _ in members})),
            excluded=excluded[(name, start, target)],
        ))
    return sets
