"""Benchmark: the test suite's phases against its time bound, from what tools/run_tests.sh prints.

tools/run_tests.sh (the README's test command) prints the plain-loop baseline before and after,
and the wall time of each phase. :func:`suite_figures` reads those lines from its output;
bench/run_all.py puts them on the performance page (``--suite-log FILE``). Run alone, this
script runs the README's test command, keeps its output in a log and prints the figures:

    .venv/bin/python bench/bench_suite.py [--log FILE]
"""

import argparse
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BASELINE = re.compile(r'^run_tests: baseline (\d+\.\d+) s', re.MULTILINE)
PHASE = re.compile(r'^run_tests: (.+?) (\d+) s wall \((\d+) s since the start\)$', re.MULTILINE)
EXITS = re.compile(r'^run_tests: exits: (.+)$', re.MULTILINE)  # 'parallel 0, serial 0, ...'
PASSED = re.compile(r'^=* ?(\d+) passed\b.* in ', re.MULTILINE)
# The goal: 10 minutes on a day when the baseline loop takes 1 s, scaling as b^0.8 on slower days.
BOUND_S, BOUND_EXPONENT = 600.0, 0.8


def bound_s(b: float) -> float:
    """The suite's time bound for a baseline of ``b`` seconds."""
    return BOUND_S * max(1.0, b) ** BOUND_EXPONENT


def suite_figures(text: str) -> dict:
    """Return the baselines, each phase's wall time and the whole run's from a run's output.

    Raises
    ------
    ValueError
        If the output lacks the two baselines, the phases or the exit line (a run cut short).
    """
    baselines = [float(value) for value in BASELINE.findall(text)]
    lines = PHASE.findall(text)
    exits = EXITS.search(text)
    if len(baselines) != 2 or len(lines) != 3 or exits is None:
        raise ValueError('not the whole output of tools/run_tests.sh: it needs two baselines, '
                         'three phases and the exit line')
    phases = [(name, float(wall)) for name, wall, _ in lines]
    total_s = float(lines[-1][2])  # the last phase's time since the start
    b = sum(baselines) / 2
    return {
        'baseline_before': baselines[0],
        'baseline_after': baselines[1],
        'b': b,
        'phases': phases,
        'total_s': total_s,
        'bound_s': bound_s(b),
        'passed': [int(count) for count in PASSED.findall(text)],
        'exits': {run: int(code) for run, code in
                  (part.split() for part in exits.group(1).split(', '))},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--log', type=Path, help="keep the run's whole output in this file")
    args = parser.parse_args()
    done = subprocess.run(['bash', str(ROOT / 'tools' / 'run_tests.sh'), '-q'],
                          capture_output=True, text=True, check=False)
    if args.log is not None:
        args.log.write_text(done.stdout + done.stderr, encoding='utf-8')
    figures = suite_figures(done.stdout)
    for name, wall in figures['phases']:
        print(f'{name}: {wall:.0f} s = {wall / figures["b"]:.0f} b')
    print(f'the whole run: {figures["total_s"]:.0f} s against the bound of '
          f'{figures["bound_s"]:.0f} s ({figures["total_s"] / figures["bound_s"]:.2f}); b = '
          f'{figures["b"]:.2f} s, the plain loop {figures["baseline_before"]:.2f} s before and '
          f'{figures["baseline_after"]:.2f} s after; exits {figures["exits"]}')
    return done.returncode


if __name__ == '__main__':
    sys.exit(main())
