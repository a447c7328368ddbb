"""Node processes forked by the node host: each starts as ``python -m MODULE`` would.

A fork inherits the host's imports, so what a new interpreter would have fresh is checked here:
the command line, the environment, the standard streams on the node's log, handlers of its own,
a session and a name of its own, the exit code, and an end with the host. A refused session's
host ends having written nothing.
"""

import json
import os
import signal
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import pytest

from hvroc_ros import graph
from hvroc_ros.run import processes
from hvroc_ros.run.processes import NodeHost
from test.helpers import child_processes

# A node module stand-in: it reports what its process looks like and exits with code 3.
REPORTING = textwrap.dedent('''
    import json, os, signal, sys
    from pathlib import Path

    def main():
        print(json.dumps({
            'argv': sys.argv[1:],
            'marker': os.environ.get('HOST_TEST_MARKER'),
            'inherited': 'HOST_TEST_HOST_ONLY' in os.environ,
            'session_leader': os.getsid(0) == os.getpid(),
            'comm': Path('/proc/self/comm').read_text().strip(),
            'sigterm_default': signal.getsignal(signal.SIGTERM) == signal.SIG_DFL,
            'sigint_python': signal.getsignal(signal.SIGINT) is signal.default_int_handler,
            'stdin': sys.stdin.read(),
        }))
        print('to stderr', file=sys.stderr)
        sys.exit(3)
''')
SLEEPING = 'import time\n\n\ndef main():\n    time.sleep(60)\n'
BROKEN = 'raise RuntimeError("broken install")\n'


@pytest.fixture
def host(tmp_path):
    """A node host over three stand-in node modules of tmp_path/modules."""
    modules = tmp_path / 'modules'
    modules.mkdir()
    for name, text in (('reporting', REPORTING), ('sleeping', SLEEPING), ('broken', BROKEN)):
        (modules / f'{name}_node.py').write_text(text)
    nodes = [replace(graph.node(graph.SIM), name=name, module=f'{name}_node')
             for name in ('reporting', 'sleeping', 'broken')]
    host = NodeHost(nodes)
    env = dict(os.environ, PYTHONPATH=f'{modules}:{os.environ.get("PYTHONPATH", "")}',
               HOST_TEST_HOST_ONLY='1')
    host.start(env)
    yield host
    host.close()


def alive(pid: int) -> bool:
    """Whether ``pid`` runs: neither gone nor a zombie waiting to be reaped."""
    try:
        return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def node_env() -> dict[str, str]:
    return {'HOST_TEST_MARKER': 'run env', 'PATH': os.environ['PATH']}


def test_a_forked_node_has_its_own_command_line_environment_log_and_handlers(tmp_path, host):
    log = tmp_path / 'reporting.log'
    log.touch()
    node = host.fork('reporting', 'reporting_node', ['a', '--ros-args'], node_env(), log)
    assert node is not None
    assert node.wait(timeout=30) == 3
    report_line, stderr_line = log.read_text().splitlines()
    assert json.loads(report_line) == {
        'argv': ['a', '--ros-args'],
        'marker': 'run env',
        'inherited': False,  # the run's environment replaces the host's
        'session_leader': True,  # a terminal's Ctrl-C reaches the runner only
        'comm': 'reporting',  # what top and ps -o comm show
        'sigterm_default': True,
        'sigint_python': True,
        'stdin': '',  # /dev/null, not the runner's input
    }
    assert stderr_line == 'to stderr'
    assert node.poll() == 3 and node.returncode == 3


def test_a_module_that_fails_to_import_leaves_its_traceback_in_its_log(tmp_path, host):
    log = tmp_path / 'broken.log'
    log.touch()
    node = host.fork('broken', 'broken_node', [], node_env(), log)
    assert node is not None and node.wait(timeout=30) == 1
    text = log.read_text()
    assert 'Traceback (most recent call last):' in text
    assert text.strip().endswith('RuntimeError: broken install')


def test_signals_end_a_forked_node_as_they_end_python(tmp_path, host):
    log = tmp_path / 'sleeping.log'
    log.touch()
    node = host.fork('sleeping', 'sleeping_node', [], node_env(), log)
    node.send_signal(signal.SIGINT)  # at once: it waits, blocked, until the node is set up
    assert node.wait(timeout=30) == -signal.SIGINT
    assert 'KeyboardInterrupt' in log.read_text()
    node = host.fork('sleeping', 'sleeping_node', [], node_env(), log)
    node.kill()
    assert node.wait(timeout=30) == -signal.SIGKILL
    node.kill()  # ended: nothing is sent


def test_a_forked_node_ends_with_its_host(tmp_path, host):
    log = tmp_path / 'sleeping.log'
    log.touch()
    node = host.fork('sleeping', 'sleeping_node', [], node_env(), log)
    (host_pid,) = [pid for pid, argv in child_processes(os.getpid()).items()
                   if b'hvroc_ros.run.node_host' in argv]
    os.kill(host_pid, signal.SIGKILL)
    deadline = time.monotonic() + 30
    while alive(node.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(node.pid)  # SIGTERM from the kernel
    assert host.fork('sleeping', 'sleeping_node', [], node_env(), log) is None  # start anew


def test_a_refused_sessions_host_ends_and_writes_nothing(tmp_path):
    # What a session refused by its domain probe does with its host.
    before = os.getcwd()
    os.chdir(tmp_path)  # anything the host wrote relative to its working directory shows here
    try:
        host = NodeHost([graph.node(graph.RECORDER), graph.node(graph.SIM)])
        host.start(dict(os.environ))
        host.start(dict(os.environ))  # once only
        hosts = [pid for pid, argv in child_processes(os.getpid()).items()
                 if b'hvroc_ros.run.node_host' in argv]
        assert len(hosts) == 1
        host.close()
    finally:
        os.chdir(before)
    assert not os.path.exists(f'/proc/{hosts[0]}')  # ended and reaped
    assert list(tmp_path.iterdir()) == []


def test_a_hung_host_is_killed_so_that_no_late_node_runs_beside_its_stand_in(
    tmp_path, host, monkeypatch
):
    monkeypatch.setattr(processes, 'FORK_TIMEOUT_S', 0.5)
    (host_pid,) = [pid for pid, argv in child_processes(os.getpid()).items()
                   if b'hvroc_ros.run.node_host' in argv]
    os.kill(host_pid, signal.SIGSTOP)  # hung: it reads nothing, forks nothing
    log = tmp_path / 'sleeping.log'
    log.touch()
    assert host.fork('sleeping', 'sleeping_node', [], node_env(), log) is None
    deadline = time.monotonic() + 30
    while alive(host_pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(host_pid)  # killed, not left to fork later (reaped by close)
    assert host.fork('sleeping', 'sleeping_node', [], node_env(), log) is None
    assert log.read_text() == ''
