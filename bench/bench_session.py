"""Benchmark of the live session graph over DDS (one process per node, this machine).

0. The machine's baseline (a plain Python loop of 10 million additions); what a command costs
   outside its steps (``hvroc --help``, a 2-trial DDS session from the command to its exit,
   each as seconds and as baseline loops); then lockstep steps
   per second over DDS against the same nodes on the in-process transport, with the robot
   chain and on the direct path: the ratio DDS / in-process is what the graph costs.
1. Lockstep: steps per second of a simulated session, with rclpy's EventsExecutor (default)
   and with the SingleThreadedExecutor (``HVROC_EXECUTOR=single``), human-only and with gains.
2. Realtime at 100 Hz and at 1 kHz: the sim loop's period median / p99 / max, start lateness
   and deadline misses (a step started a full period late), against a bare Python timing loop
   (``time.sleep`` to absolute deadlines) run in a separate process over the same window (it
   starts when the sim logs its first step), so both see the same load; ratios are sim / bare.
   "bare alone" is the same loop measured just before, with the graph not running. The VM
   stalls for tens of ms now and then, so the bare loop's max is the floor of any loop here.

Fixed problems and seeds. The 1 kHz subject is the paper's with dt = 1 ms and N = 1000 (timing
only; the identified parameters belong to dt = 10 ms). Usage::

    .venv/bin/python bench/bench_session.py [--quick] [--out DIR]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from baseline import python_loop_s

from hvroc_ros.core.automation import AutomationGains, automation_estimator, automation_lqr
from hvroc_ros.core.human import solve_human
from hvroc_ros.io.gains_file import save_gains
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import load_subject, save_subject
from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec
from hvroc_ros.trial.timing import bare_loop

HOLD = 0.05  # s between trials


def make_gains(subject, path: Path) -> Path:
    model = solve_human(subject)
    L_A = automation_lqr(model.plant, (1e6, 0.0), (1e8, 1e5), subject.horizon)
    K_A = automation_estimator(
        model.plant, model.problem, model.solution.L, model.moments, np.array([1e-4, 1e-3])
    )
    save_gains(path, AutomationGains(L_A, K_A, model.solution.L), subject, {'variability': 'low'})
    return path


def session(
    root: Path,
    label: str,
    *,
    condition: str,
    gains,
    subject,
    trials: int,
    lockstep: bool,
    executor: str = 'events',
    transport: str = 'dds',
    robot: bool = True,
    failure_ok: bool = False,
) -> dict:
    """Run one session; return the sim's report (a failed one only if ``failure_ok``)."""
    os.environ['HVROC_EXECUTOR'] = executor
    spec = SessionSpec(
        label,
        condition,
        root,
        gains=gains,
        subject=subject,
        trials=trials,
        seed=1,
        lockstep=lockstep,
        transport=transport,
        robot=robot,
        timeout_s=600,
        overrides={'task_scheduler': {'hold_time': HOLD}},
    )
    result = run_session(spec)
    os.environ.pop('HVROC_EXECUTOR')
    if not result.ok:
        if not (failure_ok and result.report):
            raise SystemExit(f'session failed: {result.summary}')
        # A realtime loop that could not keep up: its figures are the finding.
        print(f'\n(the session failed: {result.summary})')
    return result.report


BARE_LOOP = """
import json, sys, time
from pathlib import Path
from hvroc_ros.trial.timing import bare_loop
log, period, steps = Path(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
while not (log.exists() and 'starting (realtime)' in log.read_text()):
    time.sleep(0.01)
print(json.dumps(bare_loop(period, steps).as_dict()))
"""


def concurrent_bare_loop(sim_log: Path, period_s: float, steps: int) -> subprocess.Popen:
    """Start a bare loop in its own process; it runs once the sim logs its first step."""
    return subprocess.Popen(
        [sys.executable, '-c', BARE_LOOP, str(sim_log), str(period_s), str(steps)],
        stdout=subprocess.PIPE,
        text=True,
    )


def realtime(
    root: Path, label: str, *, condition: str, gains, subject, trials: int, dt: float
) -> tuple[dict, dict, dict]:
    alone = bare_loop(dt, int(3.0 / dt)).as_dict()
    steps = int((1.0 + trials * (subject_horizon(subject) * dt + HOLD)) / dt)
    sim_log = root / f'sub-{label}' / 'ses-01' / 'run-01_logs' / 'mass_damper_sim.log'
    bare = concurrent_bare_loop(sim_log, dt, steps)
    report = session(
        root,
        label,
        condition=condition,
        gains=gains,
        subject=subject,
        trials=trials,
        lockstep=False,
        failure_ok=True,
    )
    during = json.loads(bare.communicate()[0])
    return report, during, alone


def subject_horizon(path) -> int:
    return load_subject(path or config_file('subject_paper.yaml')).subject.horizon


def print_realtime(title: str, report: dict, bare: dict, alone: dict) -> None:
    sim = report['timing']
    print(
        f'\n{title}: {sim["steps"]} steps; inputs not yet answered at the tick: '
        f'{report["late_inputs"]}'
    )
    print(f'  {"":24s} {"sim loop":>10s} {"bare loop":>10s} {"ratio":>7s} {"bare alone":>11s}')
    for key, name in (
        ('period_median_ms', 'period median [ms]'),
        ('period_p99_ms', 'period p99 [ms]'),
        ('period_max_ms', 'period max [ms]'),
        ('lateness_median_ms', 'lateness median [ms]'),
        ('lateness_p99_ms', 'lateness p99 [ms]'),
        ('lateness_max_ms', 'lateness max [ms]'),
        ('misses', 'deadline misses'),
    ):
        ratio = sim[key] / bare[key] if bare[key] else float('inf') if sim[key] else 1.0
        print(f'  {name:24s} {sim[key]:10.3f} {bare[key]:10.3f} {ratio:7.2f} {alone[key]:11.3f}')


def command_s(*arguments: str) -> float:
    """Seconds ``python -m hvroc_ros.cli ARGUMENTS`` takes, from its start to its exit."""
    started = time.perf_counter()
    subprocess.run(
        [sys.executable, '-m', 'hvroc_ros.cli', *arguments], check=True, capture_output=True
    )
    return time.perf_counter() - started


def startup_figures(root: Path) -> dict[str, float]:
    """Seconds, from the command to its exit (best of 2), of ``hvroc --help`` and a 2-trial DDS
    session: what a command costs before and after its steps."""
    short_session = (
        'session', '--participant', 'B01', '--condition', 'human', '--sim-human', '--no-robot',
        '--trials', '2',
    )
    return {
        'hvroc --help': min(command_s('--help') for _ in range(2)),
        '2-trial DDS session': min(
            command_s(*short_session, '--out', str(root / f'startup{k}')) for k in range(2)
        ),
    }


def transport_rates(root: Path, trials: int) -> dict[tuple[bool, str], dict]:
    """Lockstep sessions of ``trials`` trials, condition human, in-process and over DDS, with
    the robot chain (True) and on the direct path (False); the sims' reports by (robot,
    transport)."""
    reports = {}
    for robot in (True, False):
        for transport in ('inprocess', 'dds'):
            reports[robot, transport] = session(
                root, f'T{len(reports) + 1:02d}{int(robot)}', condition='human', gains=None,
                subject=None, trials=trials, lockstep=True, transport=transport, robot=robot,
            )
    return reports


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='fewer trials')
    parser.add_argument('--out', type=Path, default=None, help='keep the bags here')
    args = parser.parse_args()
    root = args.out or Path(tempfile.mkdtemp(prefix='hvroc_bench_'))
    paper = load_subject(config_file('subject_paper.yaml')).subject
    gains = make_gains(paper, root / 'low.npz')
    fast = replace(paper, horizon=1000, plant=replace(paper.plant, dt=0.001))
    fast_file = root / 'subject_1khz.yaml'
    save_subject(fast_file, fast)
    fast_gains = make_gains(fast, root / 'low_1khz.npz')
    n_lock = 20 if args.quick else 60
    print(f'hvroc_ros session benchmark, {os.cpu_count()} CPUs, bags in {root}')
    baseline_s = python_loop_s()
    print(f'baseline: a plain Python loop of 10M additions takes {baseline_s:.2f} s')
    print('\nstart-up and stop, from the command to its exit (best of 2):')
    for label, seconds in startup_figures(root).items():
        print(f'  {label:20s} {seconds:6.2f} s ({seconds / baseline_s:.2f} baseline loops)')
    print(f'\nlockstep, {n_lock} trials, condition human: DDS against in-process')
    reports = transport_rates(root, n_lock)
    for robot in (True, False):
        inprocess = reports[robot, 'inprocess']['steps_per_s']
        dds = reports[robot, 'dds']['steps_per_s']
        print(
            f'  {"robot chain" if robot else "direct path"}: in-process {inprocess:7.0f} '
            f'steps/s, DDS {dds:7.0f} steps/s, DDS / in-process {dds / inprocess:.1%}'
        )

    print(f'\nlockstep, {n_lock} trials of N = {paper.horizon} (+ {HOLD} s hold), over DDS:')
    rates = {}
    for executor in ('events', 'single'):
        for condition, gains_file in (('human', None), ('low', gains)):
            started = time.monotonic()
            report = session(
                root,
                f'L{len(rates) + 1:02d}',
                condition=condition,
                gains=gains_file,
                subject=None,
                trials=n_lock,
                lockstep=True,
                executor=executor,
            )
            rates[executor, condition] = report['steps_per_s']
            print(
                f'  {executor:6s} executor, {condition:5s}: {report["steps"]} steps, '
                f'{report["steps_per_s"]:7.0f} steps/s ({1e3 / report["steps_per_s"]:.3f} '
                f'ms/step; session {time.monotonic() - started:.1f} s wall incl. start-up)'
            )
    for condition in ('human', 'low'):
        ratio = rates['events', condition] / rates['single', condition]
        print(f'  EventsExecutor / SingleThreadedExecutor ({condition}): {ratio:.2f}x')

    n_rt = 3 if args.quick else 8
    report, bare, alone = realtime(
        root, 'R01', condition='low', gains=gains, subject=None, trials=n_rt, dt=paper.dt
    )
    print_realtime(
        f'realtime 100 Hz (dt {paper.dt} s), condition low, {n_rt} trials', report, bare, alone
    )
    n_rt = 2 if args.quick else 6
    report, bare, alone = realtime(
        root, 'R02', condition='low', gains=fast_gains, subject=fast_file, trials=n_rt, dt=fast.dt
    )
    print_realtime(
        f'realtime 1 kHz (dt {fast.dt} s, N {fast.horizon}), condition low, {n_rt} trials',
        report,
        bare,
        alone,
    )


if __name__ == '__main__':
    main()
