#!/usr/bin/env bash
# Set up .venv and run the whole test suite (lint first), in two phases: every test not marked
# serial or beside_serial on two workers (pytest-xdist, one DDS domain each; the tests that run on
# the wall clock take turns on one of them: test/conftest.py WALL_CLOCK), then the serial ones
# (they judge timing against a threshold: test/conftest.py SERIAL), with the beside_serial ones
# at the idle scheduling class on the core they leave free (test/conftest.py BESIDE_SERIAL), and
# last the alone ones with nothing beside them (test/conftest.py ALONE). Extra arguments go to
# pytest in every run; to run a subset, call .venv/bin/python -m pytest directly.
set -euo pipefail
# Ctrl-C or SIGTERM ends the whole run, once the pytest run in the foreground has stopped.
trap 'exit 130' INT TERM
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
.venv/bin/python -m pytest -n 2 --dist loadgroup --no-loadscope-reorder \
  -m 'not serial and not beside_serial' "$@" || parallel=$?
phase 'parallel phase'
# The serial phase. The beside_serial tests run at SCHED_IDLE, which gets a CPU only while no
# other process wants it, next to the serial tests that can share the machine that way (memory
# and disk stay shared); their output follows, and their DDS domain is the next one. Then the
# alone ones (the windows) run.
serial_domain=${ROS_DOMAIN_ID:-$((RANDOM % 100 + 1))}
beside_log=$(mktemp)
beside_pid=
# A run that ends early ends the beside_serial run too, with the processes it started (setsid:
# its own process group; a background job would not get a Ctrl-C).
stop_beside() {
  [[ -z $beside_pid ]] || kill -TERM -- "-$beside_pid" 2>/dev/null || true
}
trap 'stop_beside; rm -f "$beside_log"' EXIT
beside=0
ROS_DOMAIN_ID=$((serial_domain % 100 + 1)) setsid chrt --idle 0 \
  .venv/bin/python -m pytest -m beside_serial "$@" >"$beside_log" 2>&1 &
beside_pid=$!
serial=0
ROS_DOMAIN_ID=$serial_domain .venv/bin/python -m pytest -m 'serial and not alone' "$@" || serial=$?
wait "$beside_pid" || beside=$?
beside_pid=
cat "$beside_log"
alone=0
ROS_DOMAIN_ID=$serial_domain .venv/bin/python -m pytest -m alone "$@" || alone=$?
phase 'serial phase'
baseline
echo "run_tests: exits: parallel $parallel, serial $serial, beside_serial $beside, alone $alone"
# Every run passed, or had no test to run (5: a subset given as arguments); one at least ran.
ran=0
for code in $parallel $serial $beside $alone; do
  [[ $code == 0 || $code == 5 ]] || exit 1
  [[ $code == 0 ]] && ran=1
done
((ran))
