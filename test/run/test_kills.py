"""SIGKILL of each node of a session, of a sim at its end, and bags whose recorder was killed.

The ROS part kills one node of a real lockstep session (direct path), or the node host that
forked them all (as the OOM killer would), about 1 s into stepping and checks what the user found
wrong: the summary's counts must be the bag's (read here
independently with ``mcap_ros2``), the run ``interrupted``, the bag readable (repaired by the
runner after a recorder kill) and no node process left. The pure part checks ``hvroc bag repair``
and the refusal of an unclosed bag by ``hvroc analyze`` and ``hvroc identify``.
"""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap_ros2.reader import read_ros2_messages
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from hvroc_ros.io.bag import BagWriter, bag_info, needs_repair
from hvroc_ros.io.status_file import read_status
from test.helpers import node_processes, parent_pids, stepping_session, stopped

NODES = ('recorder', 'mass_damper_sim', 'sim_human', 'task_scheduler', 'hvroc_automation')
# The process that forked them: its nodes end with it, and the runner must see them end.
HOST = 'node_host'
TRIALS = 40
KILL_AT = 400  # steps, a tenth of the 40 trials: several of the recorder's chunks
# The trial counts, then (past the valid analysed reaches and any top-up) the states recorded.
SUMMARY = re.compile(
    r'(\d+)/(\d+) trials recorded \(\d+ analysed[^)]*\), \d+/\d+ valid analysed reaches.*?'
    r'([\d,]+) steps recorded'
)


def node_parameters(path: Path, node: str, **values: float) -> str:
    """Write a params file that sets ``values`` of ``node``; return its path for --params-file.

    It belongs beside the session's data folder, not in it.
    """
    lines = ''.join(f'    {key}: {value}\n' for key, value in values.items())
    path.write_text(f'/**/{node}:\n  ros__parameters:\n{lines}')
    return str(path)


def hvroc(*argv: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'hvroc_ros.cli', *argv], capture_output=True,
                          text=True, timeout=120, **kwargs)


def read_independently(bag: Path) -> tuple[int, int, int]:
    """Return (complete trials, announced trials, states) of a bag, read with mcap_ros2.

    A trial counts as complete if every state it announced is in the bag and no node marked it
    invalid.
    """
    states, trials, invalid = set(), [], set()
    for mcap in sorted(bag.glob('*.mcap')):
        for message in read_ros2_messages(str(mcap), topics=['/hvroc/state',
                                                             '/hvroc/task/events']):
            if message.channel.topic == '/hvroc/state':
                stamp = message.ros_msg.header.stamp
                states.add(stamp.sec * 1_000_000_000 + stamp.nanosec)
            elif (event := json.loads(message.ros_msg.data))['phase'] == 'announce':
                trials.append(event)
            elif event['phase'] == 'invalid':
                invalid.add(event['trial'])
    complete = sum(
        e['trial'] not in invalid
        and all(e['due_ns'] + t * round(e['dt'] * 1e9) in states for t in range(e['samples']))
        for e in trials
    )
    return complete, len(trials), len(states)


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize('node', [*NODES, HOST])
def test_sigkill_of_a_node_ends_the_run_interrupted_with_the_bags_counts(tmp_path, node):
    # A kill of the recorder loses the chunk in progress, up to flush_interval of states. At the
    # shipped 0.5 s a fast machine steps all KILL_AT states inside the first chunk; flushed
    # often, the bag keeps all but the last few at any stepping speed.
    params = node_parameters(tmp_path / 'often_flushed.yaml', 'recorder', flush_interval=0.05)
    session, logs = stepping_session(tmp_path / 'data', TRIALS, '--lockstep', '--params-file',
                                     params)
    run_dir = logs.parent
    # Well into stepping, by the sim's own count rather than by the clock: a slow machine steps
    # fewer states per second, and a killed recorder's bag keeps only its complete chunks.
    status = run_dir / 'run-01_mass_damper_sim_status.json'
    deadline = time.monotonic() + 60
    while session.poll() is None and time.monotonic() < deadline:
        if read_status(status).get('steps', 0) >= KILL_AT:
            break
        time.sleep(0.02)
    pids = node_processes(logs)
    if node == HOST:
        parents = parent_pids()
        target = parents.get(pids.get('recorder'))
        assert parents.get(target) == session.pid, 'the recorder was not forked by the host'
    else:
        target = pids.get(node)
    assert session.poll() is None and target, 'the session ended before the kill'
    killed = time.monotonic()
    os.kill(target, signal.SIGKILL)
    output, _ = session.communicate(timeout=60)
    ended_s = time.monotonic() - killed
    print(f'\nSIGKILL {node}: the session ended {ended_s:.2f} s later; {output.strip()}')

    assert session.returncode == 1, output
    assert node_processes(logs) == {}  # no node outlived its session
    entry = json.loads((run_dir / 'session.json').read_text())['runs'][0]
    assert entry['status'] == 'interrupted'
    bag = run_dir / 'run-01'
    assert not needs_repair(bag)
    if node == 'recorder':
        assert (bag / 'run-01_0.mcap.orig').is_file() and 'repaired' in output, output
    if node == HOST:
        assert '(the node host ended (-9), and its nodes with it)' in output, output
    complete, announced, states = read_independently(bag)
    match = SUMMARY.search(output)
    assert match, output
    assert (int(match[1]), int(match[2]), int(match[3].replace(',', ''))) == (
        complete, announced, states)
    assert states > 50 and announced < TRIALS  # killed while stepping, not after
    assert f'{bag_info(bag).message_count:,} messages' in output
    assert ended_s < 15


@pytest.mark.ros
@pytest.mark.slow
def test_a_sim_killed_while_its_last_states_wait_for_acknowledgement_keeps_its_report(tmp_path):
    """The sim writes its report when its stepping ends, before it waits for the acks.

    A stopped recorder acknowledges nothing, so the sim waits for it at the end: the wait, and
    the leaving of the graph after it, are the last things a sim does, and a kill there must not
    take the report of a run whose stepping is done.
    """
    session, logs = stepping_session(tmp_path, 2, '--realtime')
    sim_log = logs / 'mass_damper_sim.log'
    report_file = logs.parent / 'run-01_report.json'
    deadline = time.monotonic() + 60
    pids = node_processes(logs)
    assert session.poll() is None and {'recorder', 'mass_damper_sim'} <= set(pids), pids
    with stopped(pids['recorder']):
        while (session.poll() is None and not report_file.exists()
               and time.monotonic() < deadline):
            time.sleep(0.02)
        log_then = sim_log.read_text()
        sim_running = node_processes(logs).get('mass_damper_sim') == pids['mass_damper_sim']
        os.kill(pids['mass_damper_sim'], signal.SIGKILL)
    output, _ = session.communicate(timeout=60)
    print(f'\n{output.strip()}')

    assert report_file.exists() and sim_running, output
    assert 'not acknowledged' not in log_then  # written before the wait for the acks ended
    report = json.loads(report_file.read_text())
    assert report['finished'] and report['steps'] > 0, report
    assert session.returncode == 1 and node_processes(logs) == {}, output
    assert '(the sim exited with -9 (see its log))' in output, output


@pytest.mark.ros
@pytest.mark.slow
def test_last_states_never_acknowledged_count_as_an_error_in_the_report_and_the_status(
        tmp_path):
    # The report is written before that wait; the error it may end with must still reach the
    # report and the final status, which the console shows. The wait is shortened: its length
    # is not under test, only what follows when it runs out.
    params = node_parameters(tmp_path / 'short_ack.yaml', 'mass_damper_sim', ack_timeout=1.0)
    session, logs = stepping_session(tmp_path / 'data', 2, '--realtime', '--params-file', params)
    sim_log = logs / 'mass_damper_sim.log'
    pids = node_processes(logs)
    assert session.poll() is None and 'recorder' in pids, pids
    with stopped(pids['recorder']):
        deadline = time.monotonic() + 60
        while (session.poll() is None and 'not acknowledged' not in sim_log.read_text()
               and time.monotonic() < deadline):
            time.sleep(0.05)
    output, _ = session.communicate(timeout=60)
    print(f'\n{output.strip()}')

    assert 'not acknowledged' in sim_log.read_text(), output
    assert 'within 1.0 s' in sim_log.read_text(), output  # the parameter file's wait
    report = json.loads((logs.parent / 'run-01_report.json').read_text())
    status = read_status(logs.parent / 'run-01_mass_damper_sim_status.json')
    assert report['finished'] and report['errors'] >= 1, report
    assert status['finished'] and status['errors'] == report['errors'], status


# -- unclosed bags, without ROS ---------------------------------------------------------------


@pytest.fixture
def torn_bag(tmp_path) -> Path:
    """A bag cut inside its last chunk and without metadata, as a killed recorder leaves it."""
    closed = tmp_path / 'closed'
    with BagWriter(closed) as bag:
        bag.add_connection('/hvroc/task/events', 'std_msgs/msg/String')
        for i in range(400):
            bag.write('/hvroc/task/events', 1 + i, serialize_message(String(data=f'{i:0200d}')))
            if i % 100 == 99:
                bag.flush()
    torn = tmp_path / 'run-01'
    torn.mkdir()
    data = (closed / 'closed_0.mcap').read_bytes()
    (torn / 'run-01_0.mcap').write_bytes(data[: len(data) * 7 // 10])
    shutil.rmtree(closed)
    return torn


@pytest.mark.parametrize('command', [['analyze', '--out', 'OUT'], ['identify', '--out', 'S.yaml']])
def test_analyze_and_identify_refuse_an_unclosed_bag_with_the_repair_command(
    torn_bag, tmp_path, command
):
    name, *options = command
    out = tmp_path / options[1]
    result = hvroc(name, str(torn_bag), options[0], str(out))
    assert result.returncode == 2 and result.stdout == ''
    assert result.stderr.splitlines() == [
        f'hvroc {name}: error: {torn_bag} was not closed by its recorder (killed, or still '
        f'recording); repair it with: hvroc bag repair {torn_bag}'
    ]
    assert not out.exists() and not (torn_bag / 'run-01_0.mcap.orig').exists()


def test_bag_repair_recovers_and_keeps_the_original_then_leaves_the_bag_alone(torn_bag):
    original = (torn_bag / 'run-01_0.mcap').read_bytes()
    result = hvroc('bag', 'repair', str(torn_bag))
    assert result.returncode == 0, result.stderr
    info = bag_info(torn_bag)
    assert info.message_count in (200, 300) and not needs_repair(torn_bag)
    assert result.stdout.startswith(
        f'{torn_bag}: repaired, {info.message_count} messages on 1 topic recovered')
    assert 'originals kept: run-01_0.mcap.orig' in result.stdout
    assert (torn_bag / 'run-01_0.mcap.orig').read_bytes() == original
    again = hvroc('bag', 'repair', str(torn_bag))
    assert again.stdout == f'{torn_bag}: already closed, nothing to repair\n'


@pytest.mark.parametrize('what', ['missing', 'file', 'not mcap'])
def test_bag_repair_of_what_is_not_a_bag_is_one_line_and_exit_2(tmp_path, what):
    path = tmp_path / 'run-01'
    if what == 'file':
        path.write_text('x')
    elif what == 'not mcap':
        path.mkdir()
        (path / 'run-01_0.mcap').write_text('not an mcap file')
    result = hvroc('bag', 'repair', str(path))
    assert result.returncode == 2 and result.stdout == ''
    assert len(result.stderr.splitlines()) == 1 and result.stderr.startswith('hvroc bag: error: ')
