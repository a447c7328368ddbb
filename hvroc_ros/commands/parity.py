"""``hvroc parity``: the force the bridge published against the force applied at the flange.

For sessions through a robot driver or its emulator: per session and trial, the lag
(cross-correlation peak), gain and bias of the line published against applied, the RMS error,
the input age, a first-order fit (time constant, delay, gain, bias, noise) and, where the
applied force is steady, the offset and noise. With ``--ideal BAG`` (the same participant, seed
and trials through the ideal chain), also what the mismatch does to the science: the recorded
position variance profile against the ideal one. Check it on an emulated session before the
first participant (docs/real_robot.md, 'Parity').
"""

import argparse
from pathlib import Path

from hvroc_ros.analysis.figures import plot_parity
from hvroc_ros.analysis.parity import bag_parity, variance_parity
from hvroc_ros.commands._args import add_option, add_subcommand, output_file
from hvroc_ros.commands._run import command
from hvroc_ros.io.files import write_json


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    parser = add_subcommand(subparsers, run)
    add_option(parser, 'bags')
    parser.add_argument('--json', type=output_file, default=None, metavar='PATH',
                        help='write the figures as JSON')
    add_option(parser, 'plot', help='applied vs published force of the first bag (PNG)')
    parser.add_argument('--ideal', type=Path, default=None, metavar='BAG',
                        help='a session of the same participant, seed and trials through the '
                        'ideal chain: compare the recorded variance profiles')


def _line(label: str, figures: dict) -> str:
    fit = figures['first_order'] or {}
    return (
        f'{label}: lag {1e3 * figures["lag_s"]:.1f} ms, gain {figures["gain"]:.3f}, bias '
        f'{figures["bias_n"]:+.2f} N, RMS error {figures["rms_error_n"]:.2f} N, input age '
        f'{figures["input_age_ms"]["median"]:.1f} ms (p95 {figures["input_age_ms"]["p95"]:.1f}); '
        f'first order: tau {1e3 * fit.get("time_constant_s", float("nan")):.0f} ms '
        f'({fit.get("cutoff_hz", float("nan")):.1f} Hz), delay '
        f'{1e3 * fit.get("delay_s", float("nan")):.0f} ms, noise '
        f'{fit.get("noise_rms_n", float("nan")):.2f} N; at rest: offset '
        f'{figures["quiet"]["offset_n"]:+.2f} N, noise {figures["quiet"]["noise_rms_n"]:.2f} N'
    )


def _ideal_line(figures: dict) -> str:
    low, high = figures['peak_var_ratio_interval']
    verdict = 'within' if figures['within_sampling'] else 'beyond'
    return (
        f'  against the ideal chain ({figures["trials"]} and {figures["ideal_trials"]} reaches): '
        f'peak variance ratio {figures["peak_var_ratio"]:.3f} ({verdict} the 95 % sampling '
        f'interval {low:.2f} .. {high:.2f}), variance profile relative RMS '
        f'{figures["var_relative_rms"]:.3f}, mean profile RMS {1e3 * figures["mean_rms_m"]:.2f} mm'
    )


@command
def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code. Nothing is written unless every bag reads."""
    documents = [bag_parity(bag) for bag in args.bags]
    if args.ideal is not None:
        for document in documents:
            document['against_ideal'] = variance_parity(Path(document['bag']), args.ideal)
    for document in documents:
        if document['session'] is not None:
            print(_line(f'{document["bag"]} session', document['session']))
        print(f'  {len(document["trials"])} trials with parity figures')
        if 'against_ideal' in document:
            print(_ideal_line(document['against_ideal']))
    if args.json is not None:
        write_json(args.json, {'bags': documents}, indent=1)
    if args.plot is not None:
        plot_parity(args.plot, args.bags[0], documents[0])
    return 0
