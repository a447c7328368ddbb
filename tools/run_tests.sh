#!/usr/bin/env bash
# Set up .venv and run the whole test suite (lint first), in two phases: every test not marked
# serial or beside on two workers (pytest-xdist, one DDS domain each; the tests that run on the
# wall clock take turns on one of them: test/conftest.py WALL_CLOCK), then the serial ones (they
# judge timing against a threshold: test/conftest.py SERIAL). The beside ones (test/conftest.py
# BESIDE) only compute: where an idle CPU cgroup can be made, they run in it from the start, on
# the CPU time the others leave; elsewhere they run after the serial ones. Extra arguments go to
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
# pytest keeps each test module's rewritten asserts as bytecode; with PYTHONDONTWRITEBYTECODE set,
# each of the suite's pytest processes would rewrite every module again while it collects.
unset PYTHONDONTWRITEBYTECODE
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
# One DDS domain per pytest process that runs at the same time: the parallel phase's two workers
# take the domain and the next (test/conftest.py), the beside run the one after, and the serial
# run, which comes after the parallel phase, the first again.
domain=${ROS_DOMAIN_ID:-$((RANDOM % 100 + 1))}
# An idle CPU cgroup (cpu.idle, Linux 5.15 and later; making one needs root) gets a CPU only while
# no other process wants it, and every process started in it stays in it. SCHED_IDLE alone does
# not do this: the nodes and the in-process sessions run in sessions of their own, and under the
# kernel's autogroup scheduling each session weighs as much as any other, whatever its class.
idle_cgroup() {
  local base group
  for base in /sys/fs/cgroup/cpu /sys/fs/cgroup; do
    group=$base/hvroc-beside-$$
    mkdir "$group" 2>/dev/null || continue
    if [[ -f $group/cpu.idle ]] && echo 1 >"$group/cpu.idle" 2>/dev/null; then
      echo "$group"
      return
    fi
    rmdir "$group" 2>/dev/null || true
  done
}
cgroup=$(idle_cgroup)
beside_log=$(mktemp)
beside_pid=
# A run that ends early ends the beside run too, with the processes it started (setsid: its own
# process group; a background job would not get a Ctrl-C), and removes the cgroup once it is
# empty.
stop_beside() {
  [[ -z $beside_pid ]] || kill -TERM -- "-$beside_pid" 2>/dev/null || true
  if [[ -n $cgroup ]]; then
    for _ in {1..50}; do
      rmdir "$cgroup" 2>/dev/null && break
      sleep 0.1
    done
  fi
}
trap 'stop_beside; rm -f "$beside_log"' EXIT
beside=0
beside_domain=$(((domain + 1) % 100 + 1))
beside_command=(.venv/bin/python -m pytest -m beside "$@")
if [[ -n $cgroup ]]; then
  (echo "$BASHPID" >"$cgroup/cgroup.procs" &&
    ROS_DOMAIN_ID=$beside_domain exec setsid "${beside_command[@]}") >"$beside_log" 2>&1 &
  beside_pid=$!
else
  echo "run_tests: no idle CPU cgroup could be made (it needs root and Linux 5.15 or later): the beside tests run after the serial ones"
fi
parallel=0
ROS_DOMAIN_ID=$domain .venv/bin/python -m pytest -n 2 --dist loadgroup --no-loadscope-reorder \
  -m 'not serial and not beside' "$@" || parallel=$?
phase 'parallel phase'
serial=0
ROS_DOMAIN_ID=$domain .venv/bin/python -m pytest -m serial "$@" || serial=$?
if [[ -n $beside_pid ]]; then
  wait "$beside_pid" || beside=$?
  beside_pid=
  cat "$beside_log"
else
  ROS_DOMAIN_ID=$beside_domain "${beside_command[@]}" || beside=$?
fi
phase 'serial phase'
baseline
echo "run_tests: exits: parallel $parallel, serial $serial, beside $beside"
# Every run passed, or had no test to run (5: a subset given as arguments); one at least ran.
ran=0
for code in $parallel $serial $beside; do
  [[ $code == 0 || $code == 5 ]] || exit 1
  [[ $code == 0 ]] && ran=1
done
((ran))
