"""The end-to-end statistics with the simulated iiwa and the admittance bridge in the loop.

The simulated participant's force reaches the mass only through ``iiwa_sim`` (τ = Jᵀ F) and the
bridge's least-squares wrench estimate. The force the sim used must equal the force the
participant applied, and the recorded states must be those of the node logic without the chain
(test/helpers.py ``pure_session``, the same seed) to the size of that difference: the node
logic's reaches have the core's exact moments (test/test_node_logic.py), so the chain's do too,
without a long session here. The chain's node logic is under test, not DDS: the session runs on
the in-process transport, whose bags equal the DDS graph's with the robot chain
(test/run/test_inprocess.py).
"""

import json

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages

from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec
from test.helpers import pure_session
from test.run.test_session_e2e import HOLD, read_bag

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROBOT_TRIALS = 20  # 2,000 force estimates and more: the chain's faults would show in any reach
SEED = 1


def test_robot_in_the_loop_keeps_the_human_statistics(tmp_path, model):
    result = run_session(SessionSpec(
        'S02', 'human', tmp_path, trials=ROBOT_TRIALS, seed=SEED, overrides=HOLD,
        timeout_s=300, transport='inprocess',
    ))
    assert result.ok, result.summary
    data = read_bag(result.bag)
    assert data['errors'] == []
    applied, estimated = {}, data['human']
    for message in read_ros2_messages(str(next(result.bag.glob('*.mcap')))):
        if message.channel.topic == '/iiwa/ee_wrench_applied':
            stamp = message.ros_msg.header.stamp
            applied[stamp.sec * 1_000_000_000 + stamp.nanosec] = message.ros_msg.wrench.force.x
    assert len(applied) == len(estimated) > 2_000
    error = max(abs(applied[stamp] - estimated[stamp]) for stamp in applied)
    assert error < 1e-6, f'the bridge changed the force by {error:.2e} N'
    # The states of the logic without the chain, step for step: the chain's round trip
    # (τ = Jᵀ F, then the least-squares estimate) returns the force to round-off, and so the
    # states agree to round-off too.
    _, _, states = pure_session(model, None, ROBOT_TRIALS, seed=SEED, hold=0.05)
    assert sorted(states) == sorted(data['state'])
    recorded = np.array([data['state'][stamp] for stamp in sorted(states)])
    logic = np.array([states[stamp] for stamp in sorted(states)])
    deviation = np.abs(recorded - logic).max(axis=0)
    print(f'\nrobot chain against the node logic: max |dp| {deviation[0]:.2e} m, |dv| '
          f'{deviation[1]:.2e} m/s, |df| {deviation[2]:.2e} N')
    assert deviation[0] < 1e-12 and deviation[1] < 1e-12 and deviation[2] < 1e-9, deviation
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
