"""The simulated arm of iiwa_sim (no ROS), on every arm of `ROBOT_CHOICES`."""

import numpy as np
import pytest

from hvroc_ros.core.exceptions import DimensionError, ParameterError
from hvroc_ros.robot.arm_sim import RobotSim, applied_wrench
from hvroc_ros.robot.bridge import Bridge
from hvroc_ros.robot.model import flange_jacobian
from hvroc_ros.robot.tracking import unit_direction
from test.robot.conftest import DT


def test_the_sim_respects_the_joint_velocity_limits(robot):
    sim = RobotSim(robot, DT)
    target = np.clip(robot.q_start + 1.0, robot.q_min, robot.q_max)  # 1 rad away
    limit = robot.v_max * DT
    steps = 0
    while not np.allclose(sim.q, target, rtol=0, atol=1e-12):
        before = sim.q
        after = sim.follow(target)
        step = np.abs(after - before)
        assert np.all(step <= limit * (1 + 1e-12))
        assert np.all(np.abs(sim.v) <= robot.v_max * (1 + 1e-12))
        steps += 1
        assert steps < 1000
    slowest = np.max(np.abs(target - robot.q_start) / limit)
    assert steps == int(np.ceil(slowest - 1e-9))
    assert sim.commands == steps
    sim.follow(target)  # at the target: it holds
    np.testing.assert_array_equal(sim.v, 0.0)


def test_the_sim_refuses_bad_commands_without_moving(robot):
    sim = RobotSim(robot, DT)
    with pytest.raises(DimensionError, match='q_command'):
        sim.follow([0.0, 1.0])
    with pytest.raises(ParameterError, match='q_command'):
        sim.follow(np.full(robot.nq, np.nan))
    np.testing.assert_array_equal(sim.q, robot.q_start)


def test_torque_noise_is_seeded_and_the_estimate_noise_matches_the_least_squares_gain(robot, axis):
    sigma = 0.5  # Nm
    wrench = np.r_[10.0 * axis.direction, 0, 0, 0]

    def torques(seed, n):
        sim = RobotSim(robot, DT, torque_noise_std=sigma, rng=np.random.default_rng(seed))
        return np.array([sim.external_torques(wrench) for _ in range(n)])

    np.testing.assert_array_equal(torques(7, 3), torques(7, 3))
    assert not np.array_equal(torques(7, 3), torques(8, 3))
    bridge = Bridge(robot, axis)
    samples = torques(1, 4000)
    forces = np.array([bridge.on_joint_state(robot.q_start, tau).force for tau in samples])
    J = flange_jacobian(robot, robot.create_data(), robot.q_start)
    e = np.r_[axis.direction, 0, 0, 0]
    expected_std = sigma * np.sqrt(e @ np.linalg.solve(J @ J.T, e))  # cov = sigma^2 (J J^T)^-1
    assert forces.std() == pytest.approx(expected_std, rel=0.05)
    assert abs(forces.mean() - 10.0) < 4 * expected_std / np.sqrt(len(forces))
    with pytest.raises(ParameterError, match='rng'):
        RobotSim(robot, DT, torque_noise_std=sigma)


def test_applied_wrench_frames():
    direction = unit_direction([0.0, 2.0, 0.0])
    np.testing.assert_array_equal(direction, [0, 1, 0])
    task = applied_wrench(
        'world', (5.0, 0, 0), (0, 0, 0), task_frame='world', base='lbr_link_0', direction=direction
    )
    assert task.problem == ''
    np.testing.assert_array_equal(task.wrench, [0, 5, 0, 0, 0, 0])
    full = applied_wrench(
        'lbr_link_0',
        (1, 2, 3),
        (4, 5, 6),
        task_frame='world',
        base='lbr_link_0',
        direction=direction,
    )
    np.testing.assert_array_equal(full.wrench, [1, 2, 3, 4, 5, 6])
    for frame, force, problem in (
        ('tool0', (1, 0, 0), "unknown frame 'tool0'"),
        ('world', (1, 2, 0), 'force.x along the task axis only'),
        ('world', (float('nan'), 0, 0), 'not finite'),
    ):
        bad = applied_wrench(
            frame, force, (0, 0, 0), task_frame='world', base='lbr_link_0', direction=direction
        )
        assert problem in bad.problem
        np.testing.assert_array_equal(bad.wrench, 0.0)
    with pytest.raises(ParameterError, match='zero'):
        unit_direction([0, 0, 0])
