"""``--transport inprocess`` records what the DDS graph records.

The same seed through the DDS lockstep graph and through the in-process bus: every recorded
topic holds the same decoded messages in the same order (read back by mcap_ros2, not our
reader), with the same types, bag metadata and sidecars. ``/rosout`` differs by nature (wall
clock stamps, one process's log) and is compared by its error count only; ``/diagnostics`` (the
bridge's wrench quality on a wall-clock timer) is checked against the recorded poses.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from mcap_ros2.reader import read_ros2_messages

from hvroc_ros.robot.model import find_urdf

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROSOUT = '/rosout'
DIAGNOSTICS = '/diagnostics'
WALL_CLOCK = {ROSOUT, DIAGNOSTICS}


def run_session(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-m', 'hvroc_ros.cli', 'session', '--participant', 'P05',
         '--condition', 'human', '--sim-human', '--trials', '6', '--seed', '11',
         '--out', str(out), *extra],
        capture_output=True, text=True, timeout=300,
    )


def fields(value):
    """A decoded message as plain data (mcap_ros2 gives objects with __slots__)."""
    if hasattr(value, '__slots__'):
        return {name: fields(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, (list, tuple)):
        return [fields(item) for item in value]
    return value


def recorded(run_dir: Path) -> dict[str, list]:
    (mcap,) = run_dir.glob('*.mcap')
    topics: dict[str, list] = {}
    for message in read_ros2_messages(str(mcap)):
        topics.setdefault(message.channel.topic, []).append(fields(message.ros_msg))
    return topics


def metadata(run_dir: Path) -> dict:
    info = yaml.safe_load((run_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {
        'topics': sorted(
            (t['topic_metadata']['name'], t['topic_metadata']['type'], t['message_count'])
            for t in info['topics_with_message_count']
            if t['topic_metadata']['name'] not in WALL_CLOCK
        ),
        'custom_data': {
            k: v for k, v in (info.get('custom_data') or {}).items() if 'path' not in k
        },
    }


@pytest.fixture(scope='module', params=['robot', 'no-robot'])
def both_transports(request, tmp_path_factory):
    extra = ('--no-robot',) if request.param == 'no-robot' else ()
    runs = {}
    for transport in ('dds', 'inprocess'):
        out = tmp_path_factory.mktemp(f'{request.param}-{transport}')
        result = run_session(out, '--transport', transport, *extra)
        assert result.returncode == 0, result.stdout + result.stderr
        runs[transport] = (out / 'sub-P05' / 'ses-01', result.stdout)
    return request.param, runs


def test_the_bag_holds_the_same_messages(both_transports):
    chain, runs = both_transports
    dds, inprocess = (recorded(runs[t][0] / 'run-01') for t in ('dds', 'inprocess'))
    assert sorted(set(dds) - WALL_CLOCK) == sorted(set(inprocess) - WALL_CLOCK)
    expected = {'/hvroc/state', '/hvroc/human/wrench', '/hvroc/automation/wrench',
                '/hvroc/task/events', '/hvroc/task/target'}
    if chain == 'robot':
        expected |= {'/iiwa/joint_states', '/iiwa/ee_wrench_applied',
                     '/iiwa/forward_position_controller/commands'}
    assert expected <= set(dds)
    for topic in sorted(set(dds) - WALL_CLOCK):
        assert dds[topic] == inprocess[topic], topic
    states = dds['/hvroc/state']
    assert len(states) > 900  # 6 trials of 1 s at 100 Hz and the holds in between
    # Errors are what /rosout must carry on both paths: none here.
    for logs in (dds[ROSOUT], inprocess[ROSOUT]):
        assert [log['msg'] for log in logs if log['level'] >= 40] == []
    assert {log['name'] for log in inprocess[ROSOUT]} >= {'mass_damper_sim', 'recorder'}
    if chain == 'robot':
        check_wrench_quality(dds[DIAGNOSTICS], dds['/iiwa/joint_states'])


def check_wrench_quality(diagnostics: list, joint_states: list) -> None:
    """The bridge's /diagnostics against sigma_min of the flange Jacobian over the recorded poses.

    Computed here with Pinocchio directly (the iiwa14 URDF, frame lbr_link_ee, LOCAL: the
    singular values do not depend on the frame's orientation).
    """
    model = pin.buildModelFromUrdf(str(find_urdf()))
    data, frame = model.createData(), model.getFrameId('lbr_link_ee')
    sigma = []
    for state in joint_states:
        q = np.array(state['position'])
        jacobian = pin.computeFrameJacobian(model, data, q, frame, pin.ReferenceFrame.LOCAL)
        sigma.append(np.linalg.svd(jacobian, compute_uv=False).min())
    statuses = [message['status'][0] for message in diagnostics]
    assert len(statuses) >= 2  # 10 Hz over the session's few seconds
    for status in statuses:
        values = {pair['key']: pair['value'] for pair in status['values']}
        assert status['name'] == 'iiwa_admittance_bridge: wrench estimate'
        assert values['refused'] == '0' and values['near_singular'] == 'False'
        assert float(values['sigma_min_threshold']) == 0.05
        if int(values['estimates']):
            assert min(sigma) - 1e-9 <= float(values['sigma_min']) <= max(sigma) + 1e-9


def test_metadata_sidecars_and_session_file_match(both_transports):
    chain, runs = both_transports
    (dds_dir, dds_line), (in_dir, in_line) = runs['dds'], runs['inprocess']
    assert metadata(dds_dir / 'run-01') == metadata(in_dir / 'run-01')
    for name in ('run-01_params.yaml', 'run-01_report.json'):
        assert (in_dir / name).stat().st_mode & 0o777 == 0o600
    dds_report, in_report = (
        json.loads((d / 'run-01_report.json').read_text()) for d in (dds_dir, in_dir)
    )
    assert in_report['steps'] == dds_report['steps'] and in_report['finished']
    # Telemetry: each lockstep step's round trip, per input, in the report and session.json.
    for report in (dds_report, in_report):
        for name in ('human', 'automation'):
            trip = report['inputs'][name]
            assert trip['kind'] == 'round_trip' and trip['count'] == report['steps'] + 1
    if chain == 'robot':
        bridge = [json.loads((d / 'run-01_bridge.json').read_text()) for d in (dds_dir, in_dir)]
        assert bridge[0]['forces'] == bridge[1]['forces'] == dds_report['steps'] + 1
        assert bridge[0]['tracking'] == bridge[1]['tracking']
    runs_of = [json.loads((d / 'session.json').read_text())['runs'][0] for d in (dds_dir, in_dir)]
    assert [r['transport'] for r in runs_of] == ['dds', 'inprocess']
    assert [r['telemetry']['inputs'] for r in runs_of] == [
        dds_report['inputs'], in_report['inputs']]
    assert [r['status'] for r in runs_of] == ['complete', 'complete']
    assert 'lockstep in-process: ok' in in_line and 'lockstep: ok' in dds_line
    assert (in_dir / 'run-01_logs' / 'inprocess.log').exists()
