"""Dask: an embedded LocalCluster by default, or an existing scheduler; tasks with progress.

One task is one participant (or one power repeat). Each task seeds its own generators from the
cohort seed and its index, and the results are collected by index, so the outcome is the same for
any number of workers. Tasks run in worker processes with one thread each and no ROS graph (the
blocks are simulated at the core level), so they never hear each other.
"""

import logging
import os
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from functools import partial
from typing import Any

from hvroc_ros.core.exceptions import HvrocError

CONNECT_TIMEOUT_S = 10.0


class ClusterError(HvrocError, OSError):
    """The Dask scheduler cannot be reached (the message names the address)."""


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None,
                timeout: float = CONNECT_TIMEOUT_S) -> Iterator[Any]:
    """Yield a ``dask.distributed.Client`` of ``scheduler`` or of a new LocalCluster.

    ``scheduler`` is ``tcp://HOST:PORT``; the LocalCluster has ``workers`` single-threaded
    processes (default: the machine's cores).

    Raises
    ------
    ClusterError
        If the scheduler does not answer within ``timeout`` seconds.
    """
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=f'{timeout}s')
        except (OSError, TimeoutError, ValueError) as error:
            reason = ' '.join(str(error).split()) or type(error).__name__
            raise ClusterError(f'cannot reach the Dask scheduler {scheduler} within {timeout:g} '
                               f's ({reason[:200]})') from None
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                           processes=True, dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def timed_call(function: Callable[[Any], Any], task: Any) -> tuple[Any, float]:
    """Return ``function(task)`` and its wall time [s] on the worker that ran it."""
    started = time.perf_counter()
    result = function(task)
    return result, time.perf_counter() - started


def run_tasks(client: Any, function: Callable[[Any], Any], tasks: Sequence[Any],
              on_result: Callable[[int, Any], None], say: Callable[[str], None],
              label: Callable[[Any], str] = str) -> None:
    """Submit one task per item and hand each result to ``on_result(position, result)``.

    Results arrive on the client as tasks finish (files are written here, never on a worker);
    each prints a progress line with the task's own wall time and the time since the start.
    """
    from dask.distributed import as_completed

    if not tasks:
        return
    started = time.perf_counter()
    futures = client.map(partial(timed_call, function), list(tasks), pure=False)
    position = {future.key: index for index, future in enumerate(futures)}
    for done, future in enumerate(as_completed(futures), start=1):
        index = position[future.key]
        result, seconds = future.result()
        on_result(index, result)
        elapsed = time.perf_counter() - started
        bar = '#' * round(20 * done / len(tasks))
        say(f'[{bar:<20}] {done}/{len(tasks)} {label(tasks[index])} done in {seconds:.1f} s '
            f'({elapsed:.1f} s since the start)')
