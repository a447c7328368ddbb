"""The one-line summary of a run, from one reading of its bag and the sim's report.

The counts (trials, steps, messages, errors, invalid trials) are the bag's, never the report's:
after a kill the sim may have written no report, and what the summary promises must be what the
bag holds. The per-trial data quality is :mod:`hvroc_ros.trial.quality`'s.
"""

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from hvroc_ros.analysis.recording import load_recording, trial_positions
from hvroc_ros.io.bag import BagError, bag_info
from hvroc_ros.trial.quality import RunQuality, assess


@dataclass(frozen=True)
class RunSummary:
    """What a run left.

    Attributes
    ----------
    line : str
        The summary line.
    ok : bool
        The run serves its block: finished, bag readable, no error logged outside the trials,
        and enough valid analysed reaches (it may be ``degraded``).
    status : str
        ``ok``, ``degraded`` (trials spoiled, the block still usable), ``refused`` (too few
        valid analysed reaches left), ``finished with errors`` (an error logged that belongs to
        no trial) or ``FAILED``.
    message_count : int
        Messages in the bag (0 if unreadable).
    errors : dict of str to int
        Logged errors per node.
    steps : int
        States recorded (one per sim step).
    trials : int
        Trials announced in the bag.
    complete_trials : int
        Trials with every state recorded and not marked invalid.
    quality : RunQuality or None
        The per-trial data quality (None if the bag is unreadable).
    """

    line: str
    ok: bool
    message_count: int
    errors: dict[str, int]
    steps: int = 0
    trials: int = 0
    complete_trials: int = 0
    status: str = 'FAILED'
    quality: RunQuality | None = None


def summarise(
    head: str, bag: Path, report: dict, failure: str, note: str | None = None
) -> RunSummary:
    """Summarise a run: ``head`` (who and what), the bag, the sim's report, why it failed.

    ``note`` (e.g. what :func:`~hvroc_ros.io.bag.repair_if_needed` recovered) ends the line.
    """
    tail = (f' ({failure})' if failure else '') + (f' [{note}]' if note else '')
    try:
        count = bag_info(bag).message_count
        recording = load_recording(bag)
    except BagError as error:
        return RunSummary(f'{head}: FAILED, bag unreadable ({error}){tail}', False, 0, {})
    complete, _ = trial_positions(recording, analysed_only=False)
    analysed = sum(trial.analysed for trial in complete)
    errors = dict(Counter(node for node, _ in recording.errors))
    steps, wall = len(recording.states), report.get('wall_s', 0.0)
    timing = report.get('timing')
    late = (
        f', p99 lateness {timing["lateness_p99_ms"]:.2f} ms, {timing["misses"]} misses'
        if timing
        else ''
    )
    pace = f' in {wall:.1f} s ({steps / wall:,.0f} steps/s{late})' if wall else ''
    # The sim publishes one state per step plus the initial one; what the bag lacks was lost.
    lost = max(report['steps'] + 1 - steps, 0) if 'steps' in report else 0
    quality = assess(recording.trials, recording.events, recording.states, lost)
    invalid = len(recording.invalid)
    finished = not failure and bool(report.get('finished'))
    if not finished:
        status = 'FAILED'
    elif errors:
        status = 'finished with errors'
    elif not quality.enough:
        status = 'refused'
    else:
        status = quality.status
    logged = ', '.join(f'{node} {n}' for node, n in sorted(errors.items()))
    warning = report.get('timing_warning')
    safety = ', '.join(f'{limit} {n}' for limit, n in recording.safety.items())
    refusal = (
        f' (at least {quality.min_valid_analysed} needed)' if status == 'refused' else ''
    )
    line = (
        f'{head}: {status}, {len(complete)}/{len(recording.trials)} trials recorded '
        f'({analysed} analysed{f", {invalid} marked invalid" if invalid else ""}), '
        f'{quality.phrase()}{refusal}, '
        f'{steps:,} steps recorded{pace}{f", {lost:,} states lost" if lost else ""}, '
        f'{count:,} messages in {bag}, {sum(errors.values())} errors logged'
        + (f' ({logged})' if logged else '')
        + (f', safety envelope held {safety}' if safety else '')
        + (f', timing warning: {warning}' if warning else '')
        + tail
    )
    return RunSummary(
        line, status in ('ok', 'degraded'), count, errors, steps, len(recording.trials),
        len(complete), status, quality,
    )


TELEMETRY_KEYS = ('steps_per_s', 'timing', 'baseline', 'inputs', 'timing_warning')


def telemetry(report: dict, display: dict | None = None) -> dict:
    """Return the timing part of the sim's report, for ``session.json`` and the study report.

    Realtime: the loop's period and lateness (p50, p99, max [ms]) and deadline misses, the bare
    timing loop measured in the same process before the first step (``baseline``), the age of
    each input at each step and a warning when the loop missed more than 1 % of its deadlines
    or its p99 period exceeded 1.5 dt. Lockstep: each input's round trip from the state's
    publication to its answer. With a display, its flip timing (``display``:
    :meth:`hvroc_ros.display.node.DisplayNode.flip_report`).
    """
    figures = {key: report[key] for key in TELEMETRY_KEYS if report.get(key) is not None}
    return figures | ({'display': display} if display else {})
