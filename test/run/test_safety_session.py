"""The sim's safety envelope in a real session: each limit crossed on purpose is held, said in
the bag and the summary, counted in the report, the trial it happened in is marked invalid, and
the session goes on.

The sim's node logic is under test, not DDS: the nodes run lockstep on the in-process transport
(its bags equal the DDS graph's, test/run/test_inprocess.py); the bag is read back with
mcap_ros2. The limits are set far below what the simulated participant and the low gains do
(human force up to about 250 N, speed 0.6 m/s, overshoot to 0.17 m; the workspace just beyond
the +-0.12 m targets).
"""

import json

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages

from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec
from test.helpers import write_test_gains

pytestmark = [pytest.mark.ros, pytest.mark.slow]
LIMITS = {'max_human_force': 120.0, 'max_automation_force': 4.0, 'max_speed': 0.45,
          'workspace_limit': 0.121}


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    root = tmp_path_factory.mktemp('safety')
    result = run_session(SessionSpec(
        'P01', 'low', root, gains=write_test_gains(root / 'low.npz', variability='low'),
        trials=6, seed=3, robot=False, transport='inprocess',
        overrides={'mass_damper_sim': LIMITS, 'task_scheduler': {'hold_time': 0.05}},
    ))
    states, human, events = [], [], []
    for message in read_ros2_messages(str(next(result.bag.glob('*.mcap')))):
        topic, msg = message.channel.topic, message.ros_msg
        if topic == '/hvroc/state':
            states.append((msg.position[0], msg.velocity[0], msg.effort[0]))
        elif topic == '/hvroc/human/wrench':
            human.append(msg.wrench.force.x)
        elif topic == '/hvroc/task/events':
            event = json.loads(msg.data)
            if event['phase'] == 'safety':
                events.append(event)
    return result, np.array(states), np.array(human), events


def test_the_session_goes_on_and_says_what_was_held(session):
    result, _, _, events = session
    assert result.report['finished'], result.summary
    assert 'safety envelope held' in result.summary
    # Each clamp spoils its trial: the limits here are crossed in every trial, so no analysed
    # reach is left valid and the block is refused, with the reason said, not silently kept.
    quality = result.quality
    assert quality.valid_analysed == 0 and result.status == 'refused' and not result.ok
    assert {fault.reason.split(':')[0] for fault in quality.invalid} == {'safety clamp'}
    assert f'{len(quality.invalid)} safety clamp' in result.summary
    episodes = result.report['safety']['episodes']
    for limit in ('human_force', 'automation_force', 'speed', 'workspace'):
        in_bag = [e for e in events if e['limit'] == limit]
        assert in_bag and episodes[limit] == len(in_bag), (limit, episodes)
        assert all(e['node'] == 'mass_damper_sim' for e in in_bag)
        assert f'{limit} {len(in_bag)}' in result.summary
    assert episodes['watchdog'] == 0  # lockstep: no lost input to fade


def test_the_human_and_automation_forces_are_clamped(session):
    _, states, human, events = session
    assert np.abs(human).max() > LIMITS['max_human_force']  # what the participant asked
    # The force on the mass is f_H + f_A, each held to its limit.
    limit = LIMITS['max_human_force'] + LIMITS['max_automation_force']
    assert np.abs(states[:, 2]).max() <= limit + 1e-9
    automation = [e for e in events if e['limit'] == 'automation_force']
    assert all(abs(e['value']) > abs(e['bound']) == LIMITS['max_automation_force']
               for e in automation)


def test_speed_and_workspace_hold_the_mass(session):
    _, states, _, events = session
    p, v = states[:, 0], states[:, 1]
    assert np.abs(v).max() <= LIMITS['max_speed'] + 1e-12
    assert np.abs(p).max() <= LIMITS['workspace_limit'] + 1e-12
    at_wall = np.isclose(np.abs(p), LIMITS['workspace_limit'], rtol=0, atol=1e-12)
    assert at_wall.any() and np.all(v[at_wall] == 0.0)
    for limit, bound in (('speed', 'max_speed'), ('workspace', 'workspace_limit')):
        crossing = [e for e in events if e['limit'] == limit]
        assert all(abs(e['value']) > abs(e['bound']) == LIMITS[bound] for e in crossing)
