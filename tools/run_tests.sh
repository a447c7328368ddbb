#!/usr/bin/env bash
# Set up .venv and run the whole test suite (lint first), in two phases: every test not marked
# serial on two workers (pytest-xdist, one DDS domain each; the tests that run on the wall clock
# take turns on one of them: test/conftest.py WALL_CLOCK), then the serial ones alone (they judge
# timing against a threshold: test/conftest.py SERIAL). Extra arguments go to pytest in both
# phases; to run a subset, call .venv/bin/python -m pytest directly.
set -euo pipefail
# The wall time of each phase and of the whole run, to quote against the baseline
# (docs/performance.md).
began=$(date +%s.%N)
started=$began
phase() {
  local now
  now=$(date +%s.%N)
  awk -v name="$1" -v a="$started" -v b="$now" -v c="$began" \
    'BEGIN { printf "run_tests: %s %.0f s wall (%.0f s since the start)\n", name, b - a, b - c }'
  started=$now
}
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/tools/setup_venv.sh"
cd "$root"
.venv/bin/ruff check .
# The machine's speed moves from day to day and within minutes: print a baseline before and
# after, to quote the suite's time against (docs/performance.md).
baseline() {
  .venv/bin/python -c 'from hvroc_ros.trial.timing import plain_loop_s
print(f"run_tests: baseline {plain_loop_s():.2f} s (a plain Python loop of 10M additions)")'
}
baseline
phase 'venv, lint and baseline'
parallel=0
.venv/bin/python -m pytest -n 2 --dist loadgroup --no-loadscope-reorder -m 'not serial' "$@" || parallel=$?
phase 'parallel phase'
serial=0
.venv/bin/python -m pytest -m serial "$@" || serial=$?
phase 'serial phase'
baseline
echo "run_tests: parallel phase exit $parallel, serial phase exit $serial"
# 5: that phase had no test to run (a subset given as arguments)
[[ $parallel =~ ^[05]$ && $serial =~ ^[05]$ && $parallel$serial != 55 ]]
