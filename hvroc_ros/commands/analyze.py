"""``hvroc analyze``: objective metrics and figures of recorded sessions."""

import argparse
import json
from pathlib import Path

from hvroc_ros.analysis.segment import segment
from hvroc_ros.analysis.summary import write_session_analysis
from hvroc_ros.commands._args import existing_file, transition
from hvroc_ros.io.subject_file import load_subject


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        'analyze',
        help='metrics and figures of recorded sessions',
        description='Segment the trials of one or more bags by their task events, re-reference '
        'each to its start, and write metrics.json (per condition and transition) and figures.',
    )
    parser.add_argument('bags', nargs='+', type=Path, metavar='BAG', help='bag directories')
    parser.add_argument('--out', type=Path, required=True, help='output directory')
    parser.add_argument('--subject', type=existing_file, default=None,
                        help='subject YAML: overlay its human-only model in red')
    parser.add_argument('--transition', type=transition, default=None, metavar='START:TARGET',
                        help='only this transition, e.g. -0.12:0.12 (default: all)')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    subject = None if args.subject is None else load_subject(args.subject).subject
    sets = segment(args.bags, transition=args.transition)
    document = write_session_analysis(sets, args.out, subject)
    (args.out / 'metrics.json').write_text(json.dumps(document, indent=1))
    for condition, transitions in document['conditions'].items():
        for label, metrics in transitions.items():
            print(
                f'{condition} {label} m: {metrics["n_trials"]} trials, peak var p '
                f'{1e4 * metrics["peak_var_p"]:.3f} cm² at {metrics["peak_var_time"]:.2f} s, '
                f'end var {1e4 * metrics["end_var_p"]:.3f} cm², time to target '
                f'{metrics["time_to_target"]:.2f} s, '
                f'movement time {metrics["movement_time"]:.2f} s'
            )
    print(f'wrote {args.out / "metrics.json"} and {len(document["figures"])} figures')
    return 0
