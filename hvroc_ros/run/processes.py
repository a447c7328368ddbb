"""The node processes of one run: started from the node table, stopped by pid.

One process per node: the realtime sim loop must be the only Python thread in its interpreter
(an executor thread beside a timing loop fights it for the GIL), a crash of one node cannot take
the recording with it, and the graph is the one ``ros2 launch`` starts on a real install.
"""

import ctypes
import functools
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from hvroc_ros.graph import NodeSpec
from hvroc_ros.io.files import open_private

STOP_TIMEOUT_S = 10.0
POLL_S = 0.05
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die_with_parent(parent_pid: int) -> None:
    """In a node process before exec: get SIGTERM when the runner dies (Linux prctl).

    The nodes run in sessions of their own (so a terminal's Ctrl-C reaches the runner only, which
    stops them in order); without this, a runner killed with SIGKILL would leave them running.
    A runner that died between the fork and the prctl sends no signal any more, so the node
    then ends here.
    """
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() != parent_pid:
        os._exit(1)


class NodeProcesses:
    """The node processes of one run, each with its log file (owner-only)."""

    def __init__(self, params_file: Path, log_dir: Path, env: dict[str, str]) -> None:
        self.params_file = params_file
        self.log_dir = log_dir
        self.env = env
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs: list[IO[Any]] = []

    def start(self, node: NodeSpec) -> None:
        """Start one node of the table with the run file."""
        self.start_module(node.name, node.module)

    def start_module(self, name: str, module: str, args: Sequence[str] = ()) -> None:
        """Start ``python -m module ARGS --ros-args --params-file RUN_FILE`` as ``name``."""
        log = open_private(self.log_dir / f'{name}.log', 'w')  # closed in close()
        self._logs.append(log)
        self.procs[name] = subprocess.Popen(
            [sys.executable, '-m', module, *args, '--ros-args', '--params-file',
             str(self.params_file)],
            stdout=log,
            stderr=subprocess.STDOUT,
            env=self.env,
            start_new_session=True,
            preexec_fn=(
                functools.partial(_die_with_parent, os.getpid())
                if sys.platform == 'linux'
                else None
            ),
        )

    def exited(self) -> dict[str, int]:
        """Return the exit codes of the nodes that have ended."""
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def stop(self, names: list[str]) -> None:
        """SIGINT, then SIGTERM, then SIGKILL, each to the given pids only."""
        alive = [self.procs[n] for n in names if n in self.procs and self.procs[n].poll() is None]
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            for proc in alive:
                if proc.poll() is None:
                    proc.send_signal(sig)
            deadline = time.monotonic() + STOP_TIMEOUT_S
            while any(p.poll() is None for p in alive) and time.monotonic() < deadline:
                time.sleep(POLL_S)
            alive = [p for p in alive if p.poll() is None]
            if not alive:
                return

    def close(self) -> None:
        """Close the log files."""
        for log in self._logs:
            log.close()
