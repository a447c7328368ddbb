"""Run ``python -m hvroc_ros.cli`` cases fast: a driver imports the package once and forks one
process per case (a refusal then costs a fork, not an interpreter start and the imports).

``python -m test.cli_fork`` is a driver: each line on its stdin is ``[argv, cwd, stdout,
stderr]`` (JSON; the child's output goes to those two files), and it answers each with a line
``[exit code, seconds]``. A case that runs longer than ``CASE_TIMEOUT_S`` did work instead of
refusing: it is killed and its code is -9.
"""

import importlib
import json
import os
import runpy
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CASE_TIMEOUT_S = 20.0  # a refusal takes a second; more means the command started work
# What the commands import only once they run (lazily, or in the forked child each time).
PRELOADED = ('hvroc_ros.offline', 'hvroc_ros.study.procedure', 'hvroc_ros.task.node',
             'hvroc_ros.replay.source', 'hvroc_ros.run.runner')


def _run_in_child(argv: list[str], cwd: str, stdout: str, stderr: str) -> int:
    """Fork, run ``python -m hvroc_ros.cli argv`` in the child, return its exit code."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover (the child)
        code = 70
        try:
            os.chdir(cwd)
            for fd, path in ((1, stdout), (2, stderr)):
                os.dup2(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600), fd)
            os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
            sys.argv = ['hvroc', *argv]
            sys.modules.pop('hvroc_ros.cli')  # run as __main__, as -m does; its imports stay
            try:
                runpy.run_module('hvroc_ros.cli', run_name='__main__', alter_sys=True)
                code = 0
            except SystemExit as done:
                code = done.code if isinstance(done.code, int) else 1
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    deadline = time.monotonic() + CASE_TIMEOUT_S
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        time.sleep(0.02)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    return -signal.SIGKILL


def _drive() -> None:
    """The driver: import every command once, then answer each case line on stdin."""
    from hvroc_ros.cli import build_parser

    build_parser()  # imports every command module once, before the forks
    for name in PRELOADED:
        importlib.import_module(name)
    for line in sys.stdin:
        argv, cwd, stdout, stderr = json.loads(line)
        started = time.monotonic()
        code = _run_in_child(argv, cwd, stdout, stderr)
        print(json.dumps([code, round(time.monotonic() - started, 2)]), flush=True)


def start_driver(env: dict[str, str] | None = None) -> subprocess.Popen:
    """Start a driver (``python -m test.cli_fork``) with pipes on its stdin and stdout."""
    environment = dict(os.environ if env is None else env, PYTHONPATH=str(REPO))
    return subprocess.Popen(
        [sys.executable, '-m', 'test.cli_fork'], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        text=True, cwd=REPO, env=environment,
    )


def run_case(driver: subprocess.Popen, argv: list[str], cwd: Path, logs: Path) -> tuple:
    """Run one case on a driver; return (exit code, stdout, stderr, seconds).

    ``logs`` is a folder for the case's two output files (outside what the case may change).
    """
    logs.mkdir(parents=True, exist_ok=True)
    out, err = logs / 'stdout', logs / 'stderr'
    driver.stdin.write(json.dumps([argv, str(cwd), str(out), str(err)]) + '\n')
    driver.stdin.flush()
    code, seconds = json.loads(driver.stdout.readline())
    return code, out.read_text(), err.read_text(), seconds


if __name__ == '__main__':
    _drive()
