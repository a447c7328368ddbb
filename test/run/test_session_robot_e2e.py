"""The end-to-end statistics with the simulated iiwa and the admittance bridge in the loop.

The simulated participant's force reaches the mass only through ``iiwa_sim`` (τ = Jᵀ F) and the
bridge's least-squares wrench estimate; the recorded reaches must still have the core's exact
moments, and the force the sim used must equal the force the participant applied. The chain's
node logic is under test, not DDS: the session runs on the in-process transport, whose bags equal
the DDS graph's with the robot chain (test/run/test_inprocess.py).
"""

import json

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages

from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec
from test.run.test_session_e2e import HOLD, TRIALS, analysed_positions, compare, read_bag

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_robot_in_the_loop_keeps_the_human_statistics(tmp_path, model):
    result = run_session(SessionSpec(
        'S02', 'human', tmp_path, trials=TRIALS, seed=1, overrides=HOLD, timeout_s=300,
        transport='inprocess',
    ))
    assert result.ok, result.summary
    data = read_bag(result.bag)
    assert data['errors'] == []
    compare(analysed_positions(data), model.moments.mean[:, 0], model.moments.cov[:, 0, 0],
            'human-only, robot in the loop')
    applied, estimated = {}, data['human']
    for message in read_ros2_messages(str(next(result.bag.glob('*.mcap')))):
        if message.channel.topic == '/iiwa/ee_wrench_applied':
            stamp = message.ros_msg.header.stamp
            applied[stamp.sec * 1_000_000_000 + stamp.nanosec] = message.ros_msg.wrench.force.x
    assert len(applied) == len(estimated) > 10_000
    error = max(abs(applied[stamp] - estimated[stamp]) for stamp in applied)
    assert error < 1e-6, f'the bridge changed the force by {error:.2e} N'
    bridge = json.loads(result.bag.with_name(f'run-{result.run:02d}_bridge.json').read_text())
    print(f"\nbridge tracking: {bridge['tracking']}")
    assert bridge['refusals'] == 0 and bridge['ik_failures'] == 0
    # Along the axis the arm follows the mass one step behind (plus the start transient).
    assert bridge['tracking']['along_rms'] < 0.01
    assert bridge['tracking']['orientation_rms'] < 0.01


@pytest.fixture(scope='module')
def model():
    from hvroc_ros.core.human import solve_human
    from test.helpers import paper_subject

    return solve_human(paper_subject())


def test_no_robot_flag_keeps_the_direct_path(tmp_path):
    result = run_session(SessionSpec('S03', 'human', tmp_path, trials=4, robot=False))
    assert result.ok, result.summary
    topics = {m.channel.topic for m in read_ros2_messages(str(next(result.bag.glob('*.mcap'))))}
    assert '/iiwa/joint_states' not in topics and '/hvroc/human/wrench' in topics
    assert np.isfinite(result.report['steps'])
