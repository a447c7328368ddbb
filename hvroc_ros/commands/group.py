"""``hvroc group``: paired statistics of the four findings and the scales across participants.

Reads every completed participant of a study root (the three blocks' metrics and both
questionnaires), writes the per-participant table, the Wilcoxon signed-rank and paired t-tests
with effect sizes, bootstrap intervals and Holm correction, the figures and one self-contained
HTML report, and refreshes the root's dataset files (dataset_description.json, participants.tsv,
participants.json, README).
"""

import argparse
from functools import partial

from hvroc_ros.commands._args import add_option, add_subcommand, output_file
from hvroc_ros.commands._run import command
from hvroc_ros.study.group import load_group, write_group


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    parser.add_argument('root', metavar='STUDY_ROOT', help='study data root (hvroc study --out)')
    add_option(parser, 'out_dir', help='folder of the group outputs (created if missing)')
    parser.add_argument('--json', type=output_file, default=None, metavar='PATH',
                        help='statistics as JSON (default: OUT/group_stats.json)')


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code. Nothing is written for too few participants."""
    load_group(args.root)  # refuses a root without two completed participants, before writing
    write_group(args.root, args.out, json_path=args.json, report=partial(print, flush=True))
    return 0
