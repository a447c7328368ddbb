"""Run the benchmarks in one go and write the performance page.

    .venv/bin/python bench/run_all.py --write docs/performance.md [--quick] [--suite-log FILE]

The figures come from the measuring functions of the other scripts here (bench_core,
bench_identify, bench_session, bench_cohort), each still runnable alone. The plain-loop baseline
(10 million additions, as tools/run_tests.sh prints it) is measured first and last, and every
figure is given as its value and as a ratio to its reference: the baseline loop, a bare timing
loop run in the same window for realtime, or the batched LQS solve per problem (the solve's
floor). ``--quick`` keeps each measurement short (a few minutes on a loaded 2-core machine);
without it the sessions are longer, the identification runs at 17, 75, 300 and 5000 trials and a
virtual cohort is timed. ``--suite-log`` adds a run of the test suite (its output, as
bench/bench_suite.py keeps it), phase by phase. Without ``--write`` the page goes to standard
output.

Every DDS session gets a free ROS_DOMAIN_ID of its own from the runner (hvroc_ros.run.domain);
discovery is pinned to localhost here, so that a lab's ``HVROC_DISCOVERY_RANGE`` in the
environment cannot put the benchmark's graphs on the network.
"""

import argparse
import datetime
import importlib.metadata
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from baseline import python_loop_s
from bench_cohort import cohort_s
from bench_core import batched_solve_s, lqs_figures, synthesis_figure, wait_synthesis_figure
from bench_identify import identification_figures
from bench_session import command_s, make_gains, realtime, startup_figures, transport_rates
from bench_suite import suite_figures

import hvroc_ros
from hvroc_ros.commands._args import Parser, output_file
from hvroc_ros.core.human import solve_human
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import load_subject
from hvroc_ros.offline import load_wait_libraries
from hvroc_ros.study.report import participant_wait_s

ROOT = Path(__file__).resolve().parent.parent
FLOOR_BATCH = 100  # problems per batched solve: the solve's floor per problem
IDENTIFICATION_TRIALS = 75  # the study's analysed reaches (config/session.yaml: 150 trials)
LIBRARIES = (('numpy', 'numpy'), ('scipy', 'scipy'), ('rclpy', 'ros-jazzy-rclpy'),
             ('pinocchio', 'pin'))


@dataclass(frozen=True)
class Plan:
    """How long each measurement runs."""

    name: str
    lqs_repeats: int
    batch_repeats: int
    trial_counts: tuple[int, ...]
    identification_rounds: int  # each trial count identified this many times, interleaved
    lockstep_trials: int
    realtime_trials: int
    study_options: tuple[str, ...]
    cohort: tuple[int, int, int] | None  # participants, reaches, workers


# The human-only block keeps its 150 trials in both: identification from fewer analysed reaches
# takes longer, not shorter, so a short block would not shorten the study.
QUICK = Plan('quick', 10, 3, (IDENTIFICATION_TRIALS,), 1, 10, 3, ('--assisted-trials', '10'), None)
FULL = Plan('full', 20, 5, (17, IDENTIFICATION_TRIALS, 300, 5000), 5, 60, 8, (), (4, 75, 2))
STUDY = ('study', '--participant', 'P01', '--sim-human', '--transport', 'inprocess', '--quiet')


def say(line: str) -> None:
    """Progress on stderr, so that the page alone goes to stdout."""
    print(f'run_all: {line}', file=sys.stderr, flush=True)


def measure(plan: Plan, root: Path) -> dict:
    """Run every benchmark of ``plan`` (bags and study folders under ``root``); the figures."""
    figures: dict = {'baseline_before': python_loop_s()}
    say(f'baseline {figures["baseline_before"]:.2f} s')
    # As a study does before its human-only block: no figure below pays for an import.
    load_wait_libraries()
    paper = load_subject(config_file('subject_paper.yaml')).subject
    figures['lqs'] = lqs_figures(paper, plan.lqs_repeats, max(1, plan.lqs_repeats // 4))
    figures['batched'] = {
        size: batched_solve_s(paper, size, plan.batch_repeats) for size in (20, FLOOR_BATCH)
    }
    say(f'LQS solve {1e3 * figures["lqs"]["solve_s"]:.1f} ms, floor '
        f'{1e3 * figures["batched"][FLOOR_BATCH]:.1f} ms per problem')
    model = solve_human(paper)
    # The machine's speed drifts within minutes: the trial counts take turns, round after round,
    # and each keeps its fastest round, so that their ratios compare like with like. The fits
    # are the same in every round (the same trials, a deterministic search).
    figures['identification'] = {}
    for _ in range(plan.identification_rounds):
        for n_trials in plan.trial_counts:
            figure = identification_figures(paper, model, n_trials)
            best = figures['identification'].setdefault(n_trials, figure)
            best['rounds_s'] = [*best.get('rounds_s', []), figure['seconds']]
            best['seconds'] = min(best['rounds_s'])
            say(f'identification from {n_trials} trials {figure["seconds"]:.1f} s')
    # The participant waits for the identification and then for both syntheses, of the
    # identified model, side by side as the study runs them.
    identified = solve_human(figures['identification'][IDENTIFICATION_TRIALS]['result'].subject)
    figures['synthesis'] = {
        variant: synthesis_figure(identified, variant) for variant in ('high', 'low')
    }
    figures['wait_synthesis'] = wait_synthesis_figure(identified)
    say('synthesis ' + ', '.join(f'{v} {f["seconds"]:.1f} s'
                                 for v, f in figures['synthesis'].items()))
    figures['lockstep'] = transport_rates(root, plan.lockstep_trials)
    say('lockstep sessions done')
    gains = make_gains(paper, root / 'low.npz')
    figures['realtime'] = realtime(root, 'R01', condition='low', gains=gains, subject=None,
                                   trials=plan.realtime_trials, dt=paper.dt)
    say('realtime session done')
    figures['commands'] = startup_figures(root)
    figures['commands']['study'] = command_s(
        *STUDY, *plan.study_options, '--out', str(root / 'study')
    )
    figures['study_wait'] = study_wait_s(root / 'study' / 'sub-P01' / 'study.json')
    say(f'study {figures["commands"]["study"]:.1f} s, the participant waited '
        f'{figures["study_wait"]:.1f} s')
    if plan.cohort is not None:
        participants, reaches, workers = plan.cohort
        figures['cohort'] = cohort_s(root / 'cohort', participants, reaches, 'sampled', workers)
        say(f'cohort {figures["cohort"]:.1f} s')
    figures['baseline_after'] = python_loop_s()
    say(f'baseline again {figures["baseline_after"]:.2f} s')
    return figures


def study_wait_s(state_file: Path) -> float:
    """The participant's wait in a study's own record, as its report gives it."""
    wait = participant_wait_s(json.loads(state_file.read_text())['steps'])
    if wait is None:
        raise RuntimeError(f'{state_file} does not time the human-only and the first block')
    return wait


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (the platform's name elsewhere)."""
    cpuinfo = Path('/proc/cpuinfo')
    if cpuinfo.is_file():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith('model name'):
                return line.split(':', 1)[1].strip()
    return platform.processor() or 'unknown'


def source_version() -> str:
    """``git describe`` of the checkout (``-dirty``: with uncommitted changes)."""
    done = subprocess.run(['git', '-C', str(ROOT), 'describe', '--always', '--dirty'],
                          capture_output=True, text=True, check=False)
    return done.stdout.strip() or 'not a git checkout'


def value_s(seconds: float) -> str:
    """Seconds as ms below one second."""
    return f'{1e3 * seconds:.1f} ms' if seconds < 1 else f'{seconds:.1f} s'


def ratio(x: float) -> str:
    """Three significant digits, no exponent."""
    if x >= 100:
        return f'{x:,.0f}'
    return f'{x:.2f}' if x >= 1 else f'{x:#.3g}'


def table(header: tuple[str, ...], rows: list[tuple]) -> list[str]:
    """A Markdown table and the blank line after it."""
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(str(cell) for cell in row) + ' |' for row in rows]
    return [*lines, '']


class Page:
    """The Markdown page of one run's figures, section by section."""

    def __init__(self, figures: dict, plan: Plan) -> None:
        self.figures, self.plan = figures, plan
        self.b = (figures['baseline_before'] + figures['baseline_after']) / 2
        self.floor = figures['batched'][FLOOR_BATCH]

    def loops(self, seconds: float) -> str:
        """A time in baseline loops."""
        return ratio(seconds / self.b)

    def header(self, command: str, started: datetime.datetime, wall_s: float,
               load: tuple[tuple[float, ...], tuple[float, ...]]) -> list[str]:
        load_text = ' / '.join(', '.join(f'{x:.2f}' for x in loads) for loads in load)
        before, after = self.figures['baseline_before'], self.figures['baseline_after']
        return [
            '# Performance',
            '',
            'This page is written by `bench/run_all.py`: re-run `.venv/bin/python '
            'bench/run_all.py --write docs/performance.md` (add `--quick` for short '
            'measurements, and `--suite-log FILE` for a run of the test suite) whenever a '
            'change moves a figure, and commit the page it writes. The '
            "figures depend on the machine's speed, which moves from day to day and within "
            'minutes, so read the ratios to the references measured in the same run rather '
            'than the absolute values.',
            '',
            '## This run',
            '',
            *table(('Item', 'Value'), [
                ('Script', '`bench/run_all.py`'),
                ('Command', f'`{command}`'),
                ('Mode', f'{self.plan.name}'),
                ('Date', started.strftime('%Y-%m-%d %H:%M UTC')),
                ('Wall time of the run', f'{wall_s / 60:.1f} min'),
                ('Source', f'hvroc_ros {hvroc_ros.__version__}, `{source_version()}`'),
                ('CPUs', f'{os.cpu_count()} × {cpu_model()}'),
                ('Load average (1, 5, 15 min), start / end', load_text),
                ('Python', platform.python_version()),
                *((name, importlib.metadata.version(dist)) for name, dist in LIBRARIES),
            ]),
            '## The baseline',
            '',
            'A plain Python loop of 10 million additions (the one `tools/run_tests.sh` '
            'prints), timed at the start and at the end of the run. Ratios to the baseline '
            f'below use the mean of the two, b = {self.b:.2f} s: a time divided by b is that '
            'many baseline loops.',
            '',
            *table(('Baseline loop', 'Before', 'After', 'Mean b'),
                   [('10M additions', f'{before:.2f} s', f'{after:.2f} s', f'{self.b:.2f} s')]),
        ]

    def solver(self) -> list[str]:
        lqs, batched = self.figures['lqs'], self.figures['batched']
        return [
            '## The LQS solve',
            '',
            "One solve of the paper's subject (N = 100), alone and batched with "
            '`solve_lqs_batch` on problems around it (every log10 parameter moved by up to 0.1 '
            f"decade, as the identification's candidates are). The batch of {FLOOR_BATCH}'s cost "
            'per problem is the floor of a solve here.',
            '',
            *table(('Figure', 'Value', 'Reference', 'Ratio'), [
                (f'Solve alone ({lqs["iterations"]} iterations)', value_s(lqs['solve_s']),
                 'the floor', ratio(lqs['solve_s'] / self.floor)),
                ('Plain per-step reference solve (bench_core)', value_s(lqs['reference_s']),
                 'the solve alone', ratio(lqs['reference_s'] / lqs['solve_s'])),
                ('Per problem, batch of 20', value_s(batched[20]), 'the floor',
                 ratio(batched[20] / self.floor)),
                (f'Per problem, batch of {FLOOR_BATCH} (the floor)', value_s(self.floor),
                 'the baseline', self.loops(self.floor)),
            ]),
        ]

    def identification(self) -> list[str]:
        runs = self.figures['identification']
        reference_s = runs[IDENTIFICATION_TRIALS]['seconds']
        lines = [
            '## Identification',
            '',
            "From trials of the paper's subject sampled at the core level (each trial an "
            'analysed reach; the study analyses 75), started from every parameter ×3 or /3, '
            'with its last step taken ahead in a second process as the study runs it. '
            f'The trial counts take turns, {self.plan.identification_rounds} round(s), and each '
            "gives the time of its fastest round (every round is listed): the machine's speed "
            'drifts within minutes, and turns in one stretch of time compare like with like. '
            'Its solves at the floor are its model evaluations times the floor. The recovery is '
            "the identified model's against the true one: the RMSE of the mean position and "
            'the relative RMSE of the position variance.',
            '',
            *table(
                ('Trials', 'Time', 'Rounds', 'Baseline loops', 'Model evaluations',
                 'Solves at the floor',
                 'Time / solves at the floor', f'Time / {IDENTIFICATION_TRIALS}-trial time',
                 'Mean RMSE', 'Variance relative RMSE'),
                [
                    (n, value_s(f['seconds']), ', '.join(value_s(t) for t in f['rounds_s']),
                     self.loops(f['seconds']), f['evaluations'],
                     value_s(f['evaluations'] * self.floor),
                     ratio(f['seconds'] / (f['evaluations'] * self.floor)),
                     ratio(f['seconds'] / reference_s), f'{1e3 * f["mean_rmse_m"]:.2f} mm',
                     f'{f["var_relative_rmse"]:.3f}')
                    for n, f in runs.items()
                ],
            ),
        ]
        if len(runs) == 1:
            lines += [f'With `--quick` only {IDENTIFICATION_TRIALS} trials; the full run adds '
                      f'{", ".join(str(n) for n in FULL.trial_counts if n not in runs)}.', '']
        return lines

    def synthesis(self) -> list[str]:
        synthesis, together = self.figures['synthesis'], self.figures['wait_synthesis']
        wait_s = (self.figures['identification'][IDENTIFICATION_TRIALS]['seconds']
                  + together['seconds'])
        return [
            "## HVROC synthesis and the participant's wait",
            '',
            f'Each variant synthesised for the model identified from {IDENTIFICATION_TRIALS} '
            "trials, with the shipped settings (config/hvroc.yaml), alone and both side by side "
            f"in {together['workers']} processes. The participant's wait between the human-only "
            'block and the first assisted block is the identification and both syntheses side '
            'by side, as the study runs them; the goal is at most 10 baseline loops. The main '
            "job's study (under Commands) records the same wait with its reading of the bag, "
            'its files and its start of the next block.',
            '',
            *table(('Figure', 'Value', 'Baseline loops', 'Evaluations', 'Per evaluation'), [
                *((f'Synthesis {variant} ({f["workers"]} worker)', value_s(f['seconds']),
                   self.loops(f['seconds']), f['evaluations'],
                   value_s(f['seconds'] / f['evaluations']))
                  for variant, f in synthesis.items()),
                (f'Both side by side ({together["workers"]} processes)',
                 value_s(together['seconds']), self.loops(together['seconds']),
                 sum(together['evaluations'].values()), ''),
                ("The participant's wait", value_s(wait_s), self.loops(wait_s), '', ''),
                ("The wait in the main job's study.json",
                 value_s(self.figures['study_wait']), self.loops(self.figures['study_wait']),
                 '', ''),
            ]),
        ]

    def lockstep(self) -> list[str]:
        reports = self.figures['lockstep']
        return [
            '## Lockstep sessions',
            '',
            f'Condition human, {self.plan.lockstep_trials} trials each, stepping as fast as the '
            'inputs arrive: the same nodes in one process (`--transport inprocess`) and one '
            'process per node over DDS, with the robot chain (simulated iiwa and admittance '
            'bridge) and on the direct path (`--no-robot`). Steps per baseline loop is the '
            'rate times b.',
            '',
            *table(('Path', 'Transport', 'Steps', 'Steps/s', 'Steps per baseline loop',
                    'DDS / in-process'), [
                ('robot chain' if robot else 'direct path', transport, report['steps'],
                 f'{report["steps_per_s"]:.0f}', f'{report["steps_per_s"] * self.b:.0f}',
                 ratio(report['steps_per_s'] / reports[robot, 'inprocess']['steps_per_s'])
                 if transport == 'dds' else '')
                for (robot, transport), report in reports.items()
            ]),
        ]

    def realtime(self) -> list[str]:
        report, bare, alone = self.figures['realtime']
        sim = report['timing']
        status = 'finished' if report.get('finished') else 'did NOT finish'
        rows = []
        for key, name in (
            ('misses', 'Deadline misses'),
            ('lateness_median_ms', 'Lateness median [ms]'),
            ('lateness_p99_ms', 'Lateness p99 [ms]'),
            ('lateness_max_ms', 'Lateness max [ms]'),
            ('period_p99_ms', 'Period p99 [ms]'),
            ('period_max_ms', 'Period max [ms]'),
        ):
            cells = [loop[key] if key == 'misses' else f'{loop[key]:.3f}'
                     for loop in (sim, bare, alone)]
            if bare[key]:
                share = ratio(sim[key] / bare[key])
            else:
                share = '∞' if sim[key] else '–'
            rows.append((name, cells[0], cells[1], share, cells[2]))
        return [
            '## Realtime at 100 Hz',
            '',
            'One realtime session over DDS with the robot chain, condition low, '
            f'{self.plan.realtime_trials} trials, {sim["steps"]} steps ({status}). The '
            'reference is a bare timing loop (`time.sleep` to absolute deadlines) in a process '
            'of its own over the same window, so that both see the same load; "bare alone" is '
            'that loop just before, with no graph running. A deadline miss is a step started a '
            'full period late. Inputs not yet answered at their tick: '
            + ', '.join(f'{name} {count}' for name, count in report['late_inputs'].items())
            + '.',
            '',
            *table(('Figure', 'Sim loop', 'Bare loop, same window', 'Sim / bare', 'Bare alone'),
                   rows),
        ]

    def commands(self) -> list[str]:
        commands = self.figures['commands']
        study = shlex.join(['hvroc', *STUDY, *self.plan.study_options]) + ' --out DIR'
        return [
            '## Commands',
            '',
            'From the command to its exit. `hvroc --help` and the 2-trial DDS session (a direct '
            'path, human-only, lockstep) are the best of two: what a command costs before and '
            'after its steps. The main job is one whole simulated study, `' + study + '`: the '
            'human-only block (config/session.yaml: 150 trials, 75 analysed), the '
            'identification, both syntheses, the two assisted blocks, the questionnaires and '
            'the report.',
            '',
            *table(('Command', 'Wall time', 'Baseline loops'), [
                *((f'`{label}`' if label.startswith('hvroc') else label, value_s(seconds),
                   self.loops(seconds))
                  for label, seconds in commands.items() if label != 'study'),
                ('The main job, `hvroc study` in-process', value_s(commands['study']),
                 self.loops(commands['study'])),
            ]),
        ]

    def cohort(self) -> list[str]:
        if self.plan.cohort is None:
            return ['With `--quick` no cohort; the full run times `hvroc cohort` per '
                    'participant.', '']
        participants, reaches, workers = self.plan.cohort
        seconds = self.figures['cohort']
        return [
            '## Cohort',
            '',
            f'`hvroc cohort` of the shipped population: {participants} virtual participants, '
            f'{reaches} reaches per block, sampled blocks, {workers} workers.',
            '',
            *table(('Figure', 'Value', 'Baseline loops'), [
                ('Cohort', value_s(seconds), self.loops(seconds)),
                ('Per participant', value_s(seconds / participants),
                 self.loops(seconds / participants)),
            ]),
        ]

    def suite(self) -> list[str]:
        suite = self.figures.get('suite')
        if suite is None:
            return ['## The test suite', '', 'Not on this page: give `--suite-log FILE`, the '
                    'output of a run of `tools/run_tests.sh` (bench/bench_suite.py runs it and '
                    'keeps the log).', '']
        b = suite['b']
        *counts, last = [f'{count:,}' for count in suite['passed']] or ['none']
        passed = f'{", ".join(counts)} and {last}' if counts else last
        return [
            '## The test suite',
            '',
            'One run of the README\'s test command, `tools/run_tests.sh`, read from its output '
            f'({suite["log"]}): the wall time of each phase, and its own plain-loop baseline, '
            f'{suite["baseline_before"]:.2f} s before and {suite["baseline_after"]:.2f} s '
            f'after (b = {b:.2f} s). The bound is 10 min × max(1, b)^0.8. Tests passed in '
            'each pytest run, in the order of the output (the parallel phase; the serial '
            f'tests; the compute-only ones that ran beside both phases): {passed}.',
            '',
            *table(('Phase', 'Wall time', 'Baseline loops', 'Share of the bound'), [
                *((name, value_s(wall), ratio(wall / b), ratio(wall / suite['bound_s']))
                  for name, wall in suite['phases']),
                ('The whole run', value_s(suite['total_s']), ratio(suite['total_s'] / b),
                 ratio(suite['total_s'] / suite['bound_s'])),
                ('The bound', value_s(suite['bound_s']), ratio(suite['bound_s'] / b), '1'),
            ]),
        ]

    def text(self, *header: object) -> str:
        """The whole page; ``header`` as :meth:`header` takes it."""
        lines = self.header(*header)
        for section in (self.solver, self.identification, self.synthesis, self.lockstep,
                        self.realtime, self.commands, self.cohort, self.suite):
            lines += section()
        return '\n'.join(lines).rstrip('\n') + '\n'


def suite_log(path: str) -> dict:
    """The suite figures of a run's output file (argparse type: a bad file ends the command
    before anything is measured)."""
    try:
        text = Path(path).read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as error:
        raise argparse.ArgumentTypeError(f'{path}: {error}') from None
    try:
        figures = suite_figures(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f'{path}: {error}') from None
    written = datetime.datetime.fromtimestamp(Path(path).stat().st_mtime, datetime.UTC)
    return {**figures, 'log': f'`{Path(path).name}`, written {written:%Y-%m-%d %H:%M UTC}'}


def main() -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument('--write', type=output_file, metavar='FILE',
                        help='write the page here (default: standard output)')
    parser.add_argument('--quick', action='store_true', help='short measurements')
    parser.add_argument('--suite-log', type=suite_log, metavar='FILE',
                        help='the output of a run of tools/run_tests.sh, for the suite section')
    args = parser.parse_args()
    os.environ['HVROC_DISCOVERY_RANGE'] = 'localhost'
    plan = QUICK if args.quick else FULL
    python = os.path.relpath(sys.executable, ROOT)
    command = shlex.join([python, 'bench/run_all.py',
                          *(('--write', os.path.relpath(args.write.resolve(), ROOT))
                            if args.write else ()),
                          *(('--quick',) if args.quick else ())])
    started = datetime.datetime.now(datetime.UTC)
    started_s, load_start = time.monotonic(), os.getloadavg()
    with tempfile.TemporaryDirectory(prefix='hvroc_bench_') as folder:
        figures = measure(plan, Path(folder))
    if args.suite_log is not None:
        figures['suite'] = args.suite_log
    text = Page(figures, plan).text(command, started, time.monotonic() - started_s,
                                    (load_start, os.getloadavg()))
    if args.write:
        args.write.write_text(text, encoding='utf-8')
        say(f'wrote {args.write}')
    else:
        sys.stdout.write(text)


if __name__ == '__main__':
    main()
