"""The driver emulator's arm and lbr's wrench pipeline (pure, no ROS), and parity on it.

Reference values come from the settings and from closed forms computed here (numpy, the
Pinocchio Jacobian), never from the code under test.
"""

import math

import numpy as np
import pinocchio as pin
import pytest

from hvroc_ros.analysis.parity import ForceSeries, window_parity
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.robot.bridge import Bridge
from hvroc_ros.robot.emulator import EmulatedArm, EmulatorSettings
from hvroc_ros.robot.model import flange_jacobian, load_iiwa14, start_configuration
from hvroc_ros.robot.tracking import horizontal_task_axis
from hvroc_ros.robot.wrench import damped_flange_wrench

AXIS = np.array([0.0, 1.0, 0.0])


@pytest.fixture(scope='module')
def robot():
    return load_iiwa14()


@pytest.fixture(scope='module')
def q0(robot):
    return start_configuration(robot, [])


def quiet(**changes):
    """Settings without noise, filter or smoothing, changed by ``changes``."""
    values = dict(torque_noise_std=0.0, torque_cutoff_frequency=0.0, command_time_constant=0.0)
    return EmulatorSettings(**{**values, **changes})


def test_damped_wrench_is_the_closed_form_of_lbr_pinv(robot, q0):
    jacobian = flange_jacobian(robot, robot.create_data(), q0)
    tau = np.array([3.0, -2.0, 1.0, 4.0, -0.5, 0.7, 0.2])
    for damping in (0.0, 0.2, 1.0):
        # J^+_lambda = J^T (J J^T + lambda^2 I)^-1, the same as V s/(s^2+lambda^2) U^T.
        pinv = jacobian.T @ np.linalg.inv(jacobian @ jacobian.T + damping**2 * np.eye(6))
        expected = pinv.T @ tau
        found = damped_flange_wrench(robot, robot.create_data(), q0, tau, damping)
        np.testing.assert_allclose(found, expected, atol=1e-9)


def test_the_bridge_projects_a_flange_frame_wrench_onto_the_axis(robot, q0):
    data = robot.create_data()
    pin.framesForwardKinematics(robot.model, data, q0)
    rotation = data.oMf[robot.model.getFrameId('lbr_link_ee')].rotation
    bridge = Bridge(robot, horizontal_task_axis(robot, robot.create_data(), q0, AXIS), q_start=q0)
    local = rotation.T @ (12.5 * AXIS + np.array([0.0, 0.0, -30.0]))  # 12.5 N along, 30 N down
    result = bridge.on_wrench(q0, local, (0.3, 0.0, -0.2), 'lbr_link_ee')
    assert result.force == pytest.approx(12.5, abs=1e-9)
    with pytest.raises(ParameterError, match='tool0'):
        bridge.on_wrench(q0, local, (0.0, 0.0, 0.0), 'tool0')


def test_commands_are_smoothed_with_the_configured_time_constant(robot, q0):
    settings = quiet(command_time_constant=0.05, period=0.005)
    arm = EmulatedArm(robot, settings, q0=q0)
    target = q0 + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01])
    arm.command(target)
    for cycles in range(1, 21):
        sample = arm.cycle(np.zeros(6))
        reached = (sample.q[6] - q0[6]) / 0.01
        assert reached == pytest.approx(1 - math.exp(-cycles * 0.005 / 0.05), rel=1e-9)


def test_a_joint_over_its_limit_cuts_the_connection(robot, q0):
    arm = EmulatedArm(robot, quiet(velocity_limit_scale=0.5), q0=q0)
    assert arm.cycle(np.zeros(6)) is not None
    # A1 limit 85 deg/s (1.4835 rad/s); half of it over 5 ms is 3.7 mrad: command 10 mrad.
    arm.command(q0 + np.array([0.01, 0, 0, 0, 0, 0, 0]))
    assert arm.cycle(np.zeros(6)) is None
    assert 'lbr_A1' in arm.cut and 'connection cut' in arm.cut
    assert arm.cycle(np.zeros(6)) is None  # it answers no more


def test_torque_estimate_bias_filter_noise_and_delay(robot, q0):
    wrench = np.array([0.0, 20.0, 0.0, 0.0, 0.0, 0.0])
    bias = np.array([0.5, 0.0, -0.3, 0.0, 0.2, 0.0, 1.0])
    settings = EmulatorSettings(
        torque_noise_std=1.0, torque_bias=tuple(bias), torque_cutoff_frequency=10.0,
        command_time_constant=0.0, delay_cycles=3,
    )
    arm = EmulatedArm(robot, settings, q0=q0, rng=np.random.default_rng(5))
    samples = [arm.cycle(wrench) for _ in range(20_003)]
    assert samples[:3] == [None, None, None]
    assert [s.measured_cycle for s in samples[3:6]] == [0, 1, 2]
    torques = np.array([s.torques for s in samples[1000:]])
    expected = flange_jacobian(robot, robot.create_data(), q0).T @ wrench + bias
    np.testing.assert_allclose(torques.mean(axis=0), expected, atol=0.05)
    alpha = 1 - math.exp(-2 * math.pi * 10.0 * 0.005)
    np.testing.assert_allclose(torques.std(axis=0), math.sqrt(alpha / (2 - alpha)), rtol=0.1)


def test_parity_recovers_the_emulated_filter_bias_and_noise(robot, q0):
    """A recorded-like series from the emulator, timed exactly: parity finds what was set."""
    period, cutoff, bias_a1 = 0.005, 10.0, 2.0
    settings = EmulatorSettings(
        torque_noise_std=1.0, torque_bias=(bias_a1, 0, 0, 0, 0, 0, 0),
        torque_cutoff_frequency=cutoff, command_time_constant=0.0,
    )
    arm = EmulatedArm(robot, settings, q0=q0, rng=np.random.default_rng(7))
    bridge = Bridge(robot, horizontal_task_axis(robot, robot.create_data(), q0, AXIS), q_start=q0)
    rng = np.random.default_rng(8)
    # Applied: a held random walk at 100 Hz with rests, like reaches between pauses.
    steps = 2000
    applied = np.cumsum(rng.normal(0, 3.0, steps))
    applied[(np.arange(steps) // 100) % 2 == 1] = 0.0
    applied_t = np.arange(steps) * 10_000_000
    published_t, published_f = [], []
    for cycle in range(steps * 2):
        force = applied[cycle // 2]
        sample = arm.cycle(np.concatenate([force * AXIS, np.zeros(3)]))
        published_t.append(cycle * 5_000_000)
        published_f.append(bridge.on_joint_state(sample.q, sample.torques).force)
    zeros = np.zeros(steps, dtype=np.int64)
    figures = window_parity(
        ForceSeries(applied_t, applied, zeros),
        ForceSeries(np.array(published_t), np.array(published_f), np.zeros(2 * steps, int)),
        0, int(applied_t[-1]),
    )
    # Independent expectations from the settings and the Jacobian at the start pose.
    inverse_t = np.linalg.pinv(flange_jacobian(robot, robot.create_data(), q0).T)
    along = AXIS @ inverse_t[:3]  # force along the axis per joint torque
    expected_bias = along[0] * bias_a1
    alpha = 1 - math.exp(-2 * math.pi * cutoff * period)
    expected_noise = np.linalg.norm(along) * math.sqrt(alpha / (2 - alpha))
    group_delay = 1 / (2 * math.pi * cutoff)
    fit = figures['first_order']
    print(f'\nexpected bias {expected_bias:.3f} N, noise {expected_noise:.3f} N, '
          f'delay {1e3 * group_delay:.1f} ms; found {figures}')
    # The first-order fit: the filter as its group delay 1 / (2 pi f_c), the bias, the noise.
    assert fit['time_constant_s'] == pytest.approx(group_delay, abs=0.002)
    assert fit['gain'] == pytest.approx(1.0, abs=0.02)
    assert fit['bias_n'] == pytest.approx(expected_bias, abs=0.1)
    assert fit['noise_rms_n'] == pytest.approx(expected_noise, rel=0.1)
    # Between reaches: the bias at rest and the noise, without any model.
    assert figures['quiet']['offset_n'] == pytest.approx(expected_bias, abs=0.1)
    assert figures['quiet']['noise_rms_n'] == pytest.approx(expected_noise, rel=0.1)
    # Gaussian noise without stalls: its MAD gives the same sigma (a less efficient estimate).
    assert figures['quiet']['noise_robust_n'] == pytest.approx(expected_noise, rel=0.15)
    # The raw cross-correlation lag depends on the force's spectrum (a random walk here):
    # short of the group delay, never beyond it plus a cycle.
    assert 0.5 * group_delay <= figures['lag_s'] <= group_delay + period


def test_lbr_wrench_pipeline_through_the_bridge(robot, q0):
    """Emulated lbr F/T sensor -> the bridge: lbr's damped pinv and dead band, nothing else."""
    settings = quiet(output='wrench', wrench_frame='lbr_link_ee')
    arm = EmulatedArm(robot, settings, q0=q0)
    bridge = Bridge(robot, horizontal_task_axis(robot, robot.create_data(), q0, AXIS), q_start=q0)
    jacobian = flange_jacobian(robot, robot.create_data(), q0)
    damped = jacobian.T @ np.linalg.inv(jacobian @ jacobian.T + 0.2**2 * np.eye(6))
    for applied in (-40.0, -1.0, 0.0, 2.5, 30.0):
        sample = arm.cycle(np.concatenate([applied * AXIS, np.zeros(3)]))
        raw = damped.T @ (jacobian.T @ np.concatenate([applied * AXIS, np.zeros(3)]))
        band = np.repeat([2.0, 0.5], 3)
        expected = np.sign(raw) * np.maximum(np.abs(raw) - band, 0.0)  # lbr's dead band
        found = bridge.on_wrench(sample.q, sample.wrench[:3], sample.wrench[3:], 'lbr_link_ee')
        assert found.force == pytest.approx(AXIS @ expected[:3], abs=1e-9), applied
