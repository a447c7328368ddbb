"""The machine's baseline: a plain Python loop of 10 million additions, as tools/run_tests.sh
prints it. The machine's speed moves from day to day, so the benchmarks quote their figures
against this loop, measured in the same run."""

import time


def python_loop_s(n: int = 10_000_000) -> float:
    """Seconds a plain Python loop of ``n`` additions takes here."""
    started = time.perf_counter()
    total = 0
    for i in range(n):
        total += i
    return time.perf_counter() - started
