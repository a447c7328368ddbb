"""``hvroc analyze``: metrics and figures of recorded sessions.

Segment the trials of one or more bags by their task events, re-reference each to its start, and
write metrics.json (per condition and transition) and figures.
"""

import argparse

from hvroc_ros.analysis.segment import segment
from hvroc_ros.analysis.summary import write_session_analysis
from hvroc_ros.commands._args import NEW_FOLDERS, add_option, add_subcommand
from hvroc_ros.commands._run import command, output_root
from hvroc_ros.io.files import write_json
from hvroc_ros.io.subject_file import load_subject


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    add_option(parser, 'bags')
    add_option(parser, 'out_dir', help=f'output folder, {NEW_FOLDERS}')
    add_option(parser, 'subject', help='subject YAML: overlay its human-only model in red')
    add_option(parser, 'transition', help='only this transition, e.g. -0.12:0.12 (default: all)')


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code. Nothing is written unless the bags segment."""
    subject = None if args.subject is None else load_subject(args.subject).subject
    sets = segment(args.bags, transition=args.transition)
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
