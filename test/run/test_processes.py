"""Node processes started ahead of their run: a refused session leaves nothing behind."""

import os
import time

from hvroc_ros import graph
from hvroc_ros.graph import AWAIT_RUN
from hvroc_ros.run.processes import NodesAhead
from test.helpers import child_processes


def waiting_children() -> list[int]:
    """The pids of this process's children that wait for their run."""
    return [pid for pid, argv in child_processes(os.getpid()).items()
            if AWAIT_RUN.encode() in argv]


def test_a_node_started_ahead_exits_without_a_run_and_writes_nothing(tmp_path):
    # What a session refused by its domain probe does with the processes it started ahead.
    before = os.getcwd()
    os.chdir(tmp_path)  # anything the node wrote relative to its working directory shows here
    try:
        ahead = NodesAhead([graph.node(graph.RECORDER), graph.node(graph.SIM)])
        ahead.start(dict(os.environ))
        ahead.start(dict(os.environ))  # once only
        time.sleep(0.5)
        assert len(waiting_children()) == 2  # importing or waiting, not gone on their own
        ahead.close()
    finally:
        os.chdir(before)
    assert waiting_children() == []  # ended and reaped
    assert list(tmp_path.iterdir()) == []
    assert ahead.take(graph.RECORDER) is None
