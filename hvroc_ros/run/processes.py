"""The node processes of one run: started from the node table, stopped by pid.

One process per node: the realtime sim loop must be the only Python thread in its interpreter
(an executor thread beside a timing loop fights it for the GIL), a crash of one node cannot take
the recording with it, and the graph is the one ``ros2 launch`` starts on a real install.

A DDS session's processes start before its run exists (:class:`NodesAhead`): they import their
modules while the runner probes the domain, then wait for the run file, the environment and the
log (:func:`hvroc_ros.ros.spin.await_run`).
"""

import ctypes
import functools
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import IO, Any

from hvroc_ros.graph import AWAIT_RUN, NodeSpec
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


def _spawn(argv: list[str], env: dict[str, str], **streams: Any) -> subprocess.Popen:
    """Start a node process in a session of its own that ends with this one (Linux)."""
    return subprocess.Popen(
        argv,
        env=env,
        start_new_session=True,
        preexec_fn=(
            functools.partial(_die_with_parent, os.getpid()) if sys.platform == 'linux' else None
        ),
        **streams,
    )


class NodesAhead:
    """Node processes started before their run exists: ``python -m MODULE --await-run``.

    Each imports its module and waits on its stdin; :meth:`NodeProcesses.start` hands it its
    run. :meth:`close` ends those not handed over (a refused session), which have written
    nothing. One that failed while importing is not handed over: the node is then started anew,
    with a log that shows why.
    """

    def __init__(self, nodes: Iterable[NodeSpec]) -> None:
        self._nodes = tuple(nodes)
        self._waiting: dict[str, subprocess.Popen] = {}

    def start(self, env: dict[str, str]) -> None:
        """Start the processes with ``env`` (once; later calls do nothing)."""
        if not self._nodes:
            return
        self._waiting = {
            node.name: _spawn([sys.executable, '-m', node.module, AWAIT_RUN], dict(env),
                              stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, text=True)
            for node in self._nodes
        }
        self._nodes = ()

    def take(self, name: str) -> subprocess.Popen | None:
        """Return ``name``'s waiting process, if it is still alive."""
        process = self._waiting.pop(name, None)
        return process if process is not None and process.poll() is None else None

    def close(self) -> None:
        """End the processes not handed over: their stdin closes, and they exit."""
        for process in self._waiting.values():
            process.stdin.close()  # type: ignore[union-attr]
        for process in self._waiting.values():
            try:
                process.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        self._waiting.clear()


class NodeProcesses:
    """The node processes of one run, each with its log file (owner-only).

    ``ahead``: processes started while the run was not yet known, taken over by :meth:`start`.
    """

    def __init__(
        self, params_file: Path, log_dir: Path, env: dict[str, str],
        ahead: NodesAhead | None = None,
    ) -> None:
        self.params_file = params_file
        self.log_dir = log_dir
        self.env = env
        self.ahead = ahead
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs: list[IO[Any]] = []

    def start(self, node: NodeSpec) -> None:
        """Start one node of the table with the run file (its process ahead, if there is one)."""
        path, log = self._open_log(node.name)
        waiting = self.ahead.take(node.name) if self.ahead else None
        if waiting is not None:
            run = {'argv': self._arguments(()), 'env': self.env, 'log': str(path)}
            try:
                waiting.stdin.write(json.dumps(run) + '\n')  # type: ignore[union-attr]
                waiting.stdin.close()  # type: ignore[union-attr]
                self.procs[node.name] = waiting
                return
            except OSError:  # it ended after take(): start the node anew
                waiting.wait()
        self.procs[node.name] = self._spawn(node.module, (), log)

    def start_module(self, name: str, module: str, args: Sequence[str] = ()) -> None:
        """Start ``python -m module ARGS --ros-args --params-file RUN_FILE`` as ``name``."""
        _, log = self._open_log(name)
        self.procs[name] = self._spawn(module, args, log)

    def _spawn(self, module: str, args: Sequence[str], log: IO[Any]) -> subprocess.Popen:
        return _spawn([sys.executable, '-m', module, *self._arguments(args)], self.env,
                      stdout=log, stderr=subprocess.STDOUT)

    def _open_log(self, name: str) -> tuple[Path, IO[Any]]:
        """Create the node's log (owner-only), open until close(); return its path and stream."""
        path = self.log_dir / f'{name}.log'
        log = open_private(path, 'w')
        self._logs.append(log)
        return path, log

    def _arguments(self, args: Sequence[str]) -> list[str]:
        return [*args, '--ros-args', '--params-file', str(self.params_file)]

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
