"""End to end: `hvroc session` runs the node graph (one process per node, real DDS) and records
exactly the numbers of the node logic.

The sessions are seeded and lockstep: their bags must hold, value for value, the states of the
node logic run without ROS (test/helpers.py ``pure_session``) and of the same seed again. The
node logic's reaches have the core's moments (test/test_node_logic.py), so the recorded ones
have them too; a longer session would only repeat that check through the transport. The bag is
read back with mcap_ros2 (independent of the recorder's mcap writer and of the package's
rosbags-based reader), cut into trials by the task events.
"""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap_ros2.reader import read_ros2_messages

from hvroc_ros.core.human import solve_human
from hvroc_ros.io.session_layout import read_session
from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec
from test.helpers import (
    fixed_weight_gains,
    paper_subject,
    pure_session,
    write_test_gains,
)

pytestmark = [pytest.mark.ros, pytest.mark.slow]
DDS_TRIALS = 10  # alternating: 5 analysed reaches -0.12 -> +0.12
SHORT_TRIALS = 4
HOLD = {'task_scheduler': {'hold_time': 0.05}}


def read_bag(bag: Path) -> dict:
    """Decode states, forces and events with mcap_ros2 (stamps in ns)."""
    (mcap,) = bag.glob('*.mcap')
    out = {'state': {}, 'human': {}, 'automation': {}, 'events': [], 'errors': [], 'topics': {}}
    names = {
        '/hvroc/state': 'state',
        '/hvroc/human/wrench': 'human',
        '/hvroc/automation/wrench': 'automation',
    }
    for message in read_ros2_messages(str(mcap)):
        topic, msg = message.channel.topic, message.ros_msg
        out['topics'][topic] = message.schema.name
        if topic in names:
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            value = (
                (msg.position[0], msg.velocity[0], msg.effort[0])
                if topic == '/hvroc/state'
                else msg.wrench.force.x
            )
            out[names[topic]][stamp] = value
        elif topic == '/hvroc/task/events':
            out['events'].append(json.loads(msg.data))
        elif topic == '/rosout' and msg.level >= 40:
            out['errors'].append((msg.name, msg.msg))
    return out


def analysed_positions(data: dict) -> np.ndarray:
    """p(t) - p(0) of every analysed reach, cut out by the start events' due_ns."""
    rows = []
    for event in data['events']:
        if event['phase'] == 'start' and event['analysed']:
            dt_ns = round(event['dt'] * 1e9)
            p = [data['state'][event['due_ns'] + t * dt_ns][0] for t in range(event['samples'])]
            rows.append(np.array(p) - p[0])
    return np.array(rows)


@pytest.fixture(scope='module')
def model():
    return solve_human(paper_subject())


@pytest.fixture(scope='module')
def sessions(tmp_path_factory):
    root = tmp_path_factory.mktemp('study')
    gains = write_test_gains(root / 'low.npz', variability='low')
    human = {'participant': 'S01', 'condition': 'human', 'seed': 1}
    low = {'participant': 'S01', 'condition': 'low', 'seed': 2, 'gains': gains}
    runs = {
        'human_dds': SessionSpec(**human, out=root, trials=DDS_TRIALS),
        'repeat_dds': SessionSpec(**human, out=root, session=2, trials=SHORT_TRIALS),
        'low_dds': SessionSpec(**low, out=root, session=3, trials=DDS_TRIALS),
    }
    results = {}
    for name, spec in runs.items():
        result = run_session(replace(spec, overrides=HOLD, robot=False, timeout_s=600))
        print(f'\n{result.summary}')
        assert result.ok, result.summary
        results[name] = (result, read_bag(result.bag))
    return results


def test_session_records_the_contract(sessions):
    result, data = sessions['human_dds']
    assert data['topics']['/hvroc/state'] == 'sensor_msgs/msg/JointState'
    assert data['topics']['/hvroc/human/wrench'] == 'geometry_msgs/msg/WrenchStamped'
    assert data['topics']['/hvroc/automation/wrench'] == 'geometry_msgs/msg/WrenchStamped'
    assert data['topics']['/hvroc/task/target'] == 'geometry_msgs/msg/PointStamped'
    assert data['topics']['/hvroc/task/events'] == 'std_msgs/msg/String'
    assert data['errors'] == []
    meta = yaml.safe_load((result.bag / 'metadata.yaml').read_text())
    meta = meta['rosbag2_bagfile_information']
    qos = {
        t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
        for t in meta['topics_with_message_count']
    }
    assert qos['/hvroc/state'][0]['reliability'] == 'reliable'
    assert qos['/hvroc/task/events'][0]['durability'] == 'transient_local'
    steps = result.report['steps']
    assert len(data['state']) == steps + 1  # every step, none lost
    assert len(data['human']) == len(data['automation']) == steps + 1
    assert set(data['automation'].values()) == {0.0}  # condition human
    phases = [e['phase'] for e in data['events']]
    assert phases.count('start') == phases.count('end') == DDS_TRIALS
    (finished,) = [e for e in data['events'] if e['phase'] == 'finished']
    assert finished['step'] == steps and finished['due_ns'] == max(data['state'])
    for event in data['events']:
        if event['phase'] != 'finished':
            assert {'trial', 'phase', 'start', 'target', 'condition', 'step'} <= set(event)
    run = read_session(result.session_dir)['runs'][-1]
    assert run['status'] == 'complete' and run['message_count'] > 3 * steps


@pytest.mark.parametrize('name, seed', [('human', 1), ('low', 2)])
def test_graph_computes_exactly_the_node_logic(sessions, model, name, seed):
    """Over DDS, in lockstep, the graph records the same numbers as its logic run in-process."""
    _, data = sessions[f'{name}_dds']
    gains = fixed_weight_gains(model) if name == 'low' else None
    _, _, states = pure_session(model, gains, DDS_TRIALS, seed=seed, hold=0.05)
    assert sorted(states) == sorted(data['state'])
    assert all(states[s] == data['state'][s] for s in states)
    assert (set(data['automation'].values()) != {0.0}) == (name == 'low')


def assert_begins_with(short: dict, long: dict, trials: int) -> None:
    """The shorter run's values are the longer run's, up to the shorter run's last sample (after
    it the longer run goes on with the next trial), and so are its trials' start positions."""
    last = max(
        e['due_ns'] + (e['samples'] - 1) * round(e['dt'] * 1e9)
        for e in short['events']
        if e['phase'] == 'end'
    )
    for key in ('state', 'human', 'automation'):
        common = sorted(s for s in short[key] if s <= last)
        assert len(common) > trials * 100 and all(stamp in long[key] for stamp in common)
        assert [short[key][s] for s in common] == [long[key][s] for s in common], key
    starts = [e for e in short['events'] if e['phase'] == 'start']
    assert [e['position'] for e in starts] == [
        e['position'] for e in long['events'] if e['phase'] == 'start'
    ][:trials]


def test_same_seed_records_identical_values(sessions):
    assert_begins_with(sessions['repeat_dds'][1], sessions['human_dds'][1], SHORT_TRIALS)


def test_cli_runs_a_short_session(tmp_path):
    command = [
        sys.executable,
        '-m',
        'hvroc_ros',
        'session',
        '--participant',
        'C01',
        '--condition',
        'human',
        '--sim-human',
        '--trials',
        '2',
        '--seed',
        '3',
        '--out',
        str(tmp_path),
        '--timeout',
        '60',
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=90)
    assert done.returncode == 0, done.stderr + done.stdout
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('hvroc session: sub-C01/ses-01/run-01 human')
    assert ': ok, 2/2 trials recorded (1 analysed)' in lines[0]


def test_realtime_session_runs_on_the_wall_clock(tmp_path):
    spec = SessionSpec(
        'R01', 'human', tmp_path, trials=2, seed=4, lockstep=False, overrides=HOLD,
            robot=False, timeout_s=60
    )
    result = run_session(spec)
    print(f'\n{result.summary}')
    assert result.ok, result.summary
    report = result.report
    steps = report['steps']
    assert report['mode'] == 'realtime' and report['errors'] == 0
    assert report['wall_s'] == pytest.approx(steps * 0.01, rel=0.05)
    assert report['timing']['period_median_ms'] == pytest.approx(10.0, abs=0.1)
    data = read_bag(result.bag)
    assert len(data['state']) == steps + 1 and data['errors'] == []
    stamps = sorted(data['state'])
    assert stamps[0] > 1_000_000_000 * 1_000_000_000 and set(np.diff(stamps)) == {10_000_000}
    assert analysed_positions(data).shape == (1, 100)
