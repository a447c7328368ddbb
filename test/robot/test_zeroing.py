"""The rest bias of a driver's force input (no ROS): measured hands-off, then subtracted.

The references are numpy's pseudo-inverse of Pinocchio's flange Jacobian and the wrench a
rotation carries, never the bridge's own estimate. Every arm of the robot fixture.
"""

import numpy as np
import pytest

from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.robot.bridge import BiasMeter, Bridge
from hvroc_ros.robot.model import flange_jacobian, flange_placement

BIAS_NM = 5.0
NOISE_NM = 0.4
SAMPLES = 400


def _rest_torques(robot, q, rng):
    return BIAS_NM + NOISE_NM * rng.standard_normal((SAMPLES, robot.nv))


def test_a_joint_torque_bias_is_measured_as_its_flange_force_and_then_subtracted(robot, axis):
    bridge = Bridge(robot, axis)
    q = bridge.q_start
    rng = np.random.default_rng(2)
    meter = BiasMeter(bridge, 'joint_torques')
    for tau in _rest_torques(robot, q, rng):
        meter.add_torques(q, tau)
    bias = meter.result()
    jacobian = flange_jacobian(robot, robot.create_data(), q)
    expected = (np.linalg.pinv(jacobian.T) @ np.full(robot.nv, BIAS_NM))[:3]
    # The mean of 400 noisy torques: within a few standard errors of the configured bias.
    assert bias.offset == pytest.approx(np.full(robot.nv, BIAS_NM), abs=4 * NOISE_NM / 20)
    assert np.linalg.norm(bias.force - expected) < 0.1 * np.linalg.norm(expected) + 0.5
    assert bias.along == pytest.approx(bias.force @ axis.direction)
    assert bias.samples == SAMPLES
    assert bias.noise_magnitude > 0
    before = bridge.on_joint_state(q, np.full(robot.nv, BIAS_NM)).force
    assert before == pytest.approx(expected @ axis.direction, abs=1e-6)
    bridge.set_bias(bias)
    after = [bridge.on_joint_state(q, tau).force for tau in _rest_torques(robot, q, rng)]
    assert abs(np.mean(after)) < np.std(after)
    assert abs(np.mean(after)) < 0.1 * abs(before) + 0.1
    # A push on the flange after zeroing still reaches the mass in full.
    push = np.r_[10.0 * axis.direction, 0.0, 0.0, 0.0]
    tau = jacobian.T @ push + bias.offset
    assert bridge.on_joint_state(q, tau).force == pytest.approx(10.0, abs=1e-6)
    record = bias.as_record()
    assert record['magnitude'] == pytest.approx(np.linalg.norm(bias.force))
    assert bias.drift(bias.force) == pytest.approx(0.0)
    assert bias.drift([0.0, 0.0, 0.0]) == pytest.approx(bias.magnitude)


def test_a_wrench_bias_is_rotated_into_base_axes_and_subtracted_in_its_frame(robot, axis):
    bridge = Bridge(robot, axis)
    q = bridge.q_start
    frame = robot.ee_frame
    offset = np.array([3.0, -2.0, 1.0, 0.1, 0.2, 0.3])
    meter = BiasMeter(bridge, 'wrench', frame)
    for _ in range(3):
        meter.add_wrench(q, offset[:3], offset[3:])
    bias = meter.result()
    rotation = flange_placement(robot, robot.create_data(), q).rotation
    assert bias.force == pytest.approx(rotation @ offset[:3], abs=1e-9)
    assert bias.noise_magnitude == pytest.approx(0.0, abs=1e-9)
    bridge.set_bias(bias)
    assert bridge.on_wrench(q, offset[:3], offset[3:], frame).force == pytest.approx(0.0, abs=1e-9)


def test_too_few_inputs_or_an_unknown_input_give_no_bias(robot, axis):
    bridge = Bridge(robot, axis)
    meter = BiasMeter(bridge, 'joint_torques')
    meter.add_torques(bridge.q_start, np.zeros(robot.nv))
    with pytest.raises(ParameterError, match='need at least 2'):
        meter.result()
    with pytest.raises(ParameterError, match='rest bias input'):
        BiasMeter(bridge, 'lbr_state')
