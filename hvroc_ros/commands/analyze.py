"""``hvroc analyze``: metrics and figures of recorded sessions.

Segment the trials of one or more bags by their task events, re-reference each to its start, and
write metrics.json (per condition and transition) and figures.
"""

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

from hvroc_ros.analysis.segment import TrialSet, segment
from hvroc_ros.analysis.summary import write_session_analysis
from hvroc_ros.commands._args import NEW_FOLDERS, add_option, add_subcommand
from hvroc_ros.commands._run import command, output_root
from hvroc_ros.contract import dt_to_ns
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.human import SubjectParameters
from hvroc_ros.io.bag import bag_info, require_closed
from hvroc_ros.io.files import write_json
from hvroc_ros.io.subject_file import load_subject


class AnalyzeInputError(HvrocError, ValueError):
    """Bags or a subject that would make the analysis wrong without an error of its own."""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    add_option(parser, 'bags')
    add_option(parser, 'out_dir', help=f'output folder, {NEW_FOLDERS}')
    add_option(parser, 'subject', help='subject YAML: overlay its human-only model in red')
    add_option(parser, 'transition', help='only this transition, e.g. -0.12:0.12 (default: all)')


def check_distinct(bags: Sequence[Path]) -> None:
    """Refuse a bag given twice, by two paths or as a copy: its trials would count twice.

    One recording is told by its metadata: the first and last receive time (wall clock, in ns)
    and the message count, with the custom data; two runs never share them.
    """
    seen: dict[tuple, Path] = {}
    for bag in bags:
        require_closed(bag)
        info = bag_info(bag)
        key = (info.start_ns, info.end_ns, info.message_count,
               tuple(sorted(info.custom_data.items())))
        first = seen.setdefault(key, bag)
        if first is not bag:
            if Path(first) == Path(bag):
                what = f'{bag} is given twice'
            elif os.path.samefile(first, bag):
                what = f'{first} and {bag} are the same bag'
            else:
                what = f'{first} and {bag} are copies of one recording'
            raise AnalyzeInputError(f'{what}: its trials would count twice; give each bag once')


def check_subject_dt(subject: SubjectParameters, path: Path, sets: Sequence[TrialSet]) -> None:
    """Refuse a subject whose sample time is not the human-only trials'.

    Its model curve is drawn on the trials' time grid, so another dt would stretch it in time.
    """
    for trial_set in sets:
        if trial_set.condition == 'human' and dt_to_ns(trial_set.dt) != dt_to_ns(subject.dt):
            raise AnalyzeInputError(
                f'--subject {path}: its model has dt {subject.dt:g} s, the bags\' human-only '
                f'trials dt {trial_set.dt:g} s; overlay a model of the bags\' dt'
            )


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code. Nothing is written unless the bags segment."""
    subject = None if args.subject is None else load_subject(args.subject).subject
    check_distinct(args.bags)
    sets = segment(args.bags, transition=args.transition)
    if subject is not None:
        check_subject_dt(subject, args.subject, sets)
    for trial_set in sets:
        if trial_set.excluded:
            print(
                f'{trial_set.condition} {trial_set.start:+.2f}->{trial_set.target:+.2f} m: '
                f'{trial_set.excluded} trials marked invalid left out'
            )
    with output_root(args.out):
        document = write_session_analysis(sets, args.out, subject)
        metrics = write_json(args.out / 'metrics.json', document, indent=1)
    for condition, transitions in document['conditions'].items():
        for label, values in transitions.items():
            print(
                f'{condition} {label} m: {values["n_trials"]} trials, peak var p '
                f'{1e4 * values["peak_var_p"]:.3f} cm² at {values["peak_var_time"]:.2f} s, '
                f'end var {1e4 * values["end_var_p"]:.3f} cm², time to target '
                f'{values["time_to_target"]:.2f} s, '
                f'movement time {values["movement_time"]:.2f} s'
            )
    print(f'wrote {metrics} and {len(document["figures"])} figures')
    return 0
