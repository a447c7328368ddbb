"""Benchmark of hvroc cohort and hvroc power (run by hand): time per participant with recorded
and with sampled blocks, 1 vs 2 workers, the power table of the shipped population, and a plain
Python loop as the day's baseline.

    .venv/bin/python bench/bench_cohort.py [--participants 4] [--reaches 75] [--repeats 20]
"""

import argparse
import tempfile
import time
from pathlib import Path

from baseline import python_loop_s

from hvroc_ros.cohort.cluster import dask_client
from hvroc_ros.cohort.cohort import CohortSpec, run_cohort
from hvroc_ros.cohort.power import PowerSpec, format_power_table, run_power
from hvroc_ros.io.paths import config_file


def cohort_s(
    folder: Path, participants: int, reaches: int, blocks: str, workers: int
) -> float:
    """Seconds of one cohort of the shipped population into ``folder`` (a new LocalCluster)."""
    spec = CohortSpec(participants, config_file('population.yaml'), folder, reaches, None, 0,
                      blocks)
    with dask_client(workers=workers) as client:
        started = time.perf_counter()
        run_cohort(spec, client, lambda line: None)
        return time.perf_counter() - started


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser()
    parser.add_argument('--participants', type=int, default=4)
    parser.add_argument('--reaches', type=int, default=75)
    parser.add_argument('--repeats', type=int, default=20)
    parser.add_argument('--grid-participants', default='8,12,16,24')
    parser.add_argument('--grid-reaches', default='50,150')
    args = parser.parse_args()
    population = config_file('population.yaml')
    print(f'baseline: 10 million additions {python_loop_s():.2f} s')
    with tempfile.TemporaryDirectory() as folder:
        for blocks, workers in (('sampled', 1), ('sampled', 2), ('recorded', 2)):
            elapsed = cohort_s(Path(folder) / f'{blocks}_w{workers}', args.participants,
                               args.reaches, blocks, workers)
            print(f'cohort {args.participants} x {args.reaches} reaches, {blocks} blocks, '
                  f'{workers} worker(s): {elapsed:.1f} s, '
                  f'{elapsed / args.participants:.1f} s per participant')
        spec = PowerSpec(population, tuple(map(int, args.grid_participants.split(','))),
                         tuple(map(int, args.grid_reaches.split(','))), Path(folder) / 'power',
                         args.repeats, 0)
        with dask_client(workers=2) as client:
            started = time.perf_counter()
            rows = run_power(spec, client, lambda line: None)
            print(f'power grid, {args.repeats} repeats, 2 workers: '
                  f'{time.perf_counter() - started:.0f} s')
        print(format_power_table(rows))
        print(format_power_table(rows, 't'))
    print(f'baseline again: {python_loop_s():.2f} s')


if __name__ == '__main__':
    main()
