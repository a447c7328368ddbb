"""The node processes of one run: started from the node table, stopped by pid.

One process per node: the realtime sim loop must be the only Python thread in its interpreter
(an executor thread beside a timing loop fights it for the GIL), a crash of one node cannot take
the recording with it, and the graph is the one ``ros2 launch`` starts on a real install.

A DDS session's node processes are forked by one host process (:class:`NodeHost`,
:mod:`hvroc_ros.run.node_host`), which imports the node modules once while the runner probes
the domain: a new interpreter per node would spend most of its start-up importing them again.
"""

import functools
import json
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import IO, Any

from hvroc_ros.graph import NodeSpec
from hvroc_ros.io.files import open_private
from hvroc_ros.run.node_host import die_with_parent

STOP_TIMEOUT_S = 10.0
FORK_TIMEOUT_S = 10.0  # for the host to report a node it was asked to fork
POLL_S = 0.05


def _spawn(argv: list[str], env: dict[str, str], **streams: Any) -> subprocess.Popen:
    """Start a process in a session of its own that ends with this one (Linux)."""
    return subprocess.Popen(
        argv,
        env=env,
        start_new_session=True,
        preexec_fn=functools.partial(die_with_parent, os.getpid()),
        **streams,
    )


class HostedNode:
    """A node process forked by the :class:`NodeHost`, seen as the runner sees its processes.

    It answers the calls of ``subprocess.Popen`` that the runner makes: ``pid``, ``returncode``
    (negative: ended by that signal), ``poll``, ``wait``, ``send_signal`` and ``kill``. Signals go
    through a pidfd, so none can reach another process that took the pid after this one ended.
    """

    def __init__(self, host: 'NodeHost', pid: int) -> None:
        self.pid = pid
        self._host = host
        self._pidfd = os.pidfd_open(pid)

    @property
    def returncode(self) -> int | None:
        """The exit code, once the host has reported it."""
        return self._host.exit_codes.get(self.pid)

    def poll(self) -> int | None:
        """Return the exit code if the process has ended, else None."""
        self._host.collect()
        if self.returncode is None and self._host.returncode is not None and self._ended():
            # The host died without saying how this node ended (killed: the OOM killer, a
            # SIGKILL), and no code will come: the node ended on the SIGTERM its parent's death
            # sent it (die_with_parent).
            self._host.exit_codes[self.pid] = -signal.SIGTERM
        return self.returncode

    def _ended(self) -> bool:
        """Whether the process has ended: its pidfd is readable from then on."""
        return bool(select.select([self._pidfd], [], [], 0)[0])

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the process to end; return its exit code (TimeoutExpired after timeout)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(f'node process {self.pid}', timeout or 0.0)
            time.sleep(POLL_S / 5)
        return self.returncode  # type: ignore[return-value]

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` to the process, unless it has ended."""
        try:
            signal.pidfd_send_signal(self._pidfd, sig)
        except ProcessLookupError:
            pass  # ended; its code is on its way

    def kill(self) -> None:
        """Send SIGKILL."""
        self.send_signal(signal.SIGKILL)

    def close(self) -> None:
        """Close the pidfd."""
        os.close(self._pidfd)


class NodeHost:
    """The process that forks a session's node processes (:mod:`hvroc_ros.run.node_host`).

    :meth:`start` starts it, importing the node modules, while the runner probes the domain;
    :meth:`fork` has it fork one node; :meth:`close` ends it. A refused session closes it
    before any node was forked, having written nothing. Where it cannot serve (it failed, or
    this is no Linux with pidfds), :meth:`fork` returns None and the runner starts the node as
    a process of its own.
    """

    def __init__(self, nodes: Iterable[NodeSpec]) -> None:
        self._modules = [node.module for node in nodes]
        self._process: subprocess.Popen | None = None
        self._pending = b''
        self._started: dict[str, int] = {}
        self.exit_codes: dict[int, int] = {}
        self._nodes: list[HostedNode] = []

    def start(self, env: dict[str, str]) -> None:
        """Start the host with ``env`` (once; later calls do nothing)."""
        if self._process is not None or not self._modules or not hasattr(os, 'pidfd_open'):
            return
        self._process = _spawn([sys.executable, '-m', 'hvroc_ros.run.node_host', *self._modules],
                               dict(env), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                               stderr=subprocess.DEVNULL)

    def fork(self, name: str, module: str, argv: Sequence[str], env: dict[str, str],
             log: Path) -> HostedNode | None:
        """Have the host fork ``name``: ``module.main()`` with ``argv``, ``env`` and ``log``."""
        if self._process is None or self._process.poll() is not None:
            return None
        run = {'name': name, 'module': module, 'argv': list(argv), 'env': env, 'log': str(log)}
        try:
            self._process.stdin.write(json.dumps(run).encode() + b'\n')  # type: ignore[union-attr]
            self._process.stdin.flush()  # type: ignore[union-attr]
        except OSError:
            return None
        deadline = time.monotonic() + FORK_TIMEOUT_S
        while name not in self._started:
            if not self.collect(timeout=POLL_S):
                return None  # the host ended (its nodes with it): the node starts on its own
            if time.monotonic() > deadline:
                # A hung host is killed, so that a node it forks late cannot run beside the one
                # started on its own (its nodes end with it).
                self._process.kill()
                return None
        node = HostedNode(self, self._started.pop(name))
        self._nodes.append(node)
        return node

    @property
    def returncode(self) -> int | None:
        """The host's own exit code, once it has ended (None while it runs, or never started)."""
        return None if self._process is None else self._process.poll()

    def collect(self, timeout: float = 0.0) -> bool:
        """Read what the host has said, waiting up to ``timeout``; return whether it still runs."""
        if self._process is None:
            return False
        stream = self._process.stdout
        while select.select([stream], [], [], timeout)[0]:
            chunk = os.read(stream.fileno(), 1 << 16)  # type: ignore[union-attr]
            if not chunk:
                return False
            *lines, self._pending = (self._pending + chunk).split(b'\n')
            for line in lines:
                message = json.loads(line)
                if 'started' in message:
                    self._started[message['started']] = message['pid']
                else:
                    self.exit_codes[message['exited']] = message['code']
            timeout = 0.0
        return True

    def close(self) -> None:
        """End the host: it stops any node process still running, and exits."""
        if self._process is None:
            return
        self._process.stdin.close()  # type: ignore[union-attr]
        try:
            while self.collect(timeout=POLL_S):
                pass
        finally:
            self._process.wait()
            for node in self._nodes:
                node.close()
            self._nodes.clear()


class NodeProcesses:
    """The node processes of one run, each with its log file (owner-only).

    ``host``: the process that forks the nodes (:class:`NodeHost`), if the session has one.
    """

    def __init__(
        self, params_file: Path, log_dir: Path, env: dict[str, str],
        host: NodeHost | None = None,
    ) -> None:
        self.params_file = params_file
        self.log_dir = log_dir
        self.env = env
        self.host = host
        self.procs: dict[str, subprocess.Popen | HostedNode] = {}
        self._logs: list[IO[Any]] = []

    def start(self, node: NodeSpec) -> None:
        """Start one node of the table with the run file (forked by the host, if there is one)."""
        path, log = self._open_log(node.name)
        hosted = self.host.fork(node.name, node.module, self._arguments(()), self.env, path) \
            if self.host else None
        self.procs[node.name] = hosted or self._spawn(node.module, (), log)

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
