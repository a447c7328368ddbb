"""The one-line summary of a run, from one reading of its bag and the sim's report."""

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from hvroc_ros.io.bag import BagError, bag_info
from hvroc_ros.session.analysis import load_recording, trial_positions


@dataclass(frozen=True)
class RunSummary:
    """What a run left.

    Attributes
    ----------
    line : str
        The summary line.
    ok : bool
        Finished, bag readable, and no error logged.
    message_count : int
        Messages in the bag (0 if unreadable).
    errors : dict of str to int
        Logged errors per node.
    """

    line: str
    ok: bool
    message_count: int
    errors: dict[str, int]


def summarise(head: str, bag: Path, report: dict, failure: str) -> RunSummary:
    """Summarise a run: ``head`` (who and what), the bag, the sim's report, why it failed."""
    try:
        count = bag_info(bag).message_count
        recording = load_recording(bag)
    except BagError as error:
        return RunSummary(f'{head}: FAILED, bag unreadable ({error}) ({failure})', False, 0, {})
    complete, _ = trial_positions(recording, analysed_only=False)
    analysed = sum(trial.analysed for trial in complete)
    errors = dict(Counter(node for node, _ in recording.errors))
    steps, wall = report.get('steps', 0), report.get('wall_s', 0.0)
    rate = f'{steps / wall:,.0f} steps/s' if wall else 'no steps'
    timing = report.get('timing')
    late = (
        f', p99 lateness {timing["lateness_p99_ms"]:.2f} ms, {timing["misses"]} misses'
        if timing
        else ''
    )
    ok = not failure and bool(report.get('finished')) and not errors
    if ok:
        status = 'ok'
    elif failure or not report.get('finished'):
        status = 'FAILED'
    else:
        status = 'finished with errors'
    logged = ', '.join(f'{node} {n}' for node, n in sorted(errors.items()))
    line = (
        f'{head}: {status}, {len(complete)}/{len(recording.trials)} trials recorded '
        f'({analysed} analysed), {steps:,} steps in {wall:.1f} s ({rate}{late}), '
        f'{count:,} messages in {bag}, {sum(errors.values())} errors logged'
        + (f' ({logged})' if logged else '')
        + (f' ({failure})' if failure else '')
    )
    return RunSummary(line, ok, count, errors)
