"""The machine's baseline: a plain Python loop of 10 million additions, as tools/run_tests.sh
prints it. The machine's speed moves from day to day, so the benchmarks quote their figures
against this loop, measured in the same run (the package's own, which preflight uses too)."""

from hvroc_ros.trial.timing import plain_loop_s as python_loop_s

__all__ = ['python_loop_s']
