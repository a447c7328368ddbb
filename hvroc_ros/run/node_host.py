"""The process that imports a session's node modules once and forks its node processes.

A new ``python -m MODULE`` per node would spend most of its start-up importing what the others
import too (numpy, scipy, Pinocchio, rclpy and the package). The runner starts this host while
it probes the DDS domain (``python -m hvroc_ros.run.node_host MODULE...``); the host imports the
modules, then forks one process per node on request. It never initialises ROS, and it runs no
thread of its own, so every fork starts from the state a new interpreter would reach after its
imports.

Its protocol is one JSON object per line. On stdin, from the runner::

    {"name": ..., "module": ..., "argv": [...], "env": {...}, "log": path}

and on stdout, to the runner, ``{"started": name, "pid": pid}`` for each, and
``{"exited": pid, "code": code}`` when a node process ends (negative: by that signal). At the end
of its input it stops the node processes still running and exits.
"""

import atexit
import ctypes
import importlib
import io
import json
import os
import select
import signal
import sys
import traceback

PR_SET_PDEATHSIG = 1  # linux/prctl.h
PR_SET_NAME = 15
COMM_LENGTH = 15  # a process name's bytes, without its terminating zero
REAP_POLL_S = 0.02  # how often the host looks for ended node processes
STOP_GRACE_S = 5.0  # at the end of input: SIGTERM, then SIGKILL after this


def die_with_parent(parent_pid: int, name: str | None = None) -> None:
    """Get SIGTERM when the parent dies (Linux prctl); take ``name`` as the process name.

    A parent that died before the prctl sends no signal any more, so this process then ends here.
    """
    if sys.platform == 'linux':
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        if name is not None:
            libc.prctl(PR_SET_NAME, name.encode()[:COMM_LENGTH])
    if os.getppid() != parent_pid:
        os._exit(1)


def _import(modules: list[str]) -> None:
    """Import the modules; one that fails is left to its node process, whose log says why."""
    for module in modules:
        try:
            importlib.import_module(module)
        except Exception:  # the node's own process imports it again and prints the traceback
            pass


def _fresh_interpreter_state(run: dict) -> None:
    """Give this forked process what a new ``python -m MODULE`` would have.

    Its own exit handlers, standard streams (its log for output, nothing for input),
    environment and command line. The host sets no signal handler of its own.
    """
    atexit._clear()  # the host's exit handlers are not the node's to run
    log = os.open(run['log'], os.O_WRONLY | os.O_APPEND)
    nothing = os.open(os.devnull, os.O_RDONLY)
    os.dup2(nothing, 0)
    for stream in (1, 2):
        os.dup2(log, stream)
    os.close(log)
    os.close(nothing)
    sys.stdin = io.TextIOWrapper(io.FileIO(0, 'r', closefd=False))
    sys.stdout = io.TextIOWrapper(io.FileIO(1, 'w', closefd=False), line_buffering=True,
                                  write_through=True)
    sys.stderr = io.TextIOWrapper(io.FileIO(2, 'w', closefd=False), line_buffering=True,
                                  write_through=True, errors='backslashreplace')
    os.environ.clear()
    os.environ.update(run['env'])
    sys.argv = [run['module'], *run['argv']]


def _run_node(run: dict, host_pid: int, mask: set) -> None:
    """In the forked process: become the node, run its module's ``main()``, exit as python would.

    It runs in a session of its own (so a terminal's Ctrl-C reaches the runner only, which stops
    the nodes in order) and ends with the host, which ends with the runner. ``mask``: the signal
    mask to restore once it has its own state (signals wait, blocked, until then).
    """
    code, interrupted = 1, False
    try:
        os.setsid()
        die_with_parent(host_pid, run['name'])
        _fresh_interpreter_state(run)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        importlib.import_module(run['module']).main()
        code = 0
    except SystemExit as exit_:
        if exit_.code is None or isinstance(exit_.code, int):
            code = exit_.code or 0
        else:
            print(exit_.code, file=sys.stderr)
    except KeyboardInterrupt:
        traceback.print_exc()
        interrupted = True
    except BaseException:  # a traceback in its log, as python -m would print it
        traceback.print_exc()
    finally:
        try:
            atexit._run_exitfuncs()
            sys.stdout.flush()
            sys.stderr.flush()
            if interrupted:  # as python ends on an uncaught KeyboardInterrupt: by SIGINT
                signal.signal(signal.SIGINT, signal.SIG_DFL)
                os.kill(os.getpid(), signal.SIGINT)
        finally:
            os._exit(code)


def _say(message: dict) -> None:
    sys.stdout.write(json.dumps(message) + '\n')
    sys.stdout.flush()


def _reap(children: set[int], block: bool = False) -> None:
    """Report the node processes that have ended."""
    while children:
        pid, status = os.waitpid(-1, 0 if block else os.WNOHANG)
        if not pid:
            return
        children.discard(pid)
        _say({'exited': pid, 'code': os.waitstatus_to_exitcode(status)})


def _stop(children: set[int]) -> None:
    """SIGTERM the node processes still running, then SIGKILL those that outlast the grace."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in children:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        deadline = os.times().elapsed + STOP_GRACE_S
        while children and os.times().elapsed < deadline:
            _reap(children)
            select.select([], [], [], REAP_POLL_S)
    _reap(children, block=True)


def main() -> None:
    """``python -m hvroc_ros.run.node_host MODULE...``: serve the runner until its input ends."""
    die_with_parent(os.getppid())
    _import(sys.argv[1:])
    host = os.getpid()
    children: set[int] = set()
    pending = b''
    while True:
        readable, _, _ = select.select([0], [], [], REAP_POLL_S)
        _reap(children)
        if not readable:
            continue
        chunk = os.read(0, 1 << 16)
        if not chunk:
            break
        *lines, pending = (pending + chunk).split(b'\n')
        for line in lines:
            run = json.loads(line)
            # A stop asked the moment after the fork waits until the node has its own state.
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
            pid = os.fork()
            if pid == 0:
                _run_node(run, host, mask)
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            children.add(pid)
            _say({'started': run['name'], 'pid': pid})
    _stop(children)


if __name__ == '__main__':
    main()
