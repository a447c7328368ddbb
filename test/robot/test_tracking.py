"""Task-axis tracking by iterative IK, the start pose and the velocity-limited step (iiwa14)."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from hvroc_ros.core.exceptions import DimensionError, ParameterError
from hvroc_ros.robot.model import (
    IIWA14_START_POSE_DEG,
    flange_jacobian,
    flange_placement,
    iiwa14_start_pose,
    load_iiwa14,
)
from hvroc_ros.robot.tracking import (
    IKSettings,
    TaskAxis,
    clip_joint_step,
    horizontal_task_axis,
    track_axis,
)
from hvroc_ros.robot.wrench import DEFAULT_SIGMA_MIN

POSITION_TOLERANCE = 1e-6  # m
ORIENTATION_TOLERANCE = 1e-6  # rad
SWEEP_HALF_WIDTH = 0.15  # m
AXIS_HALF_WIDTH = 0.2  # m, the conditioning promise in model.py


@pytest.fixture(scope='module')
def robot():
    return load_iiwa14()


@pytest.fixture
def data(robot):
    return robot.create_data()


@pytest.fixture
def axis(robot, data):
    return horizontal_task_axis(robot, data)


def pose_errors(robot, data, q, axis, s):
    """Position [m] and orientation [rad] error of the flange at q, computed independently."""
    placement = flange_placement(robot, data, q)
    position_error = np.linalg.norm(placement.translation - axis.position(s))
    orientation_error = np.linalg.norm(pin.log3(axis.rotation.T @ placement.rotation))
    return position_error, orientation_error


def sweep(start, stop, step=0.005):
    return np.linspace(start, stop, round(abs(stop - start) / step) + 1)


def test_start_pose_is_bent_and_the_robot_default(robot):
    q = iiwa14_start_pose()
    np.testing.assert_allclose(np.degrees(q), IIWA14_START_POSE_DEG)
    np.testing.assert_array_equal(robot.q_start, q)
    assert np.min(np.minimum(q - robot.q_min, robot.q_max - q)) >= np.radians(30) - 1e-12


def test_start_pose_points_the_flange_down_in_front_of_the_base(robot, data, axis):
    np.testing.assert_allclose(axis.origin, (0.5798, 0.0, 0.2481), atol=1e-4)
    np.testing.assert_allclose(axis.rotation[:, 2], (0.0, 0.0, -1.0), atol=1e-12)
    np.testing.assert_allclose(axis.direction, (0.0, 1.0, 0.0))
    sigma = np.linalg.svd(flange_jacobian(robot, data, robot.q_start), compute_uv=False)
    np.testing.assert_allclose(sigma, (1.844, 1.812, 1.081, 0.396, 0.363, 0.230), atol=1e-3)
    assert sigma[0] / sigma[-1] == pytest.approx(8.02, abs=0.01)


def test_axis_stays_well_conditioned_over_its_full_width(robot, data, axis):
    q = robot.q_start
    sigma_min, condition, margin = np.inf, 0.0, np.inf
    path = np.concatenate([sweep(0.0, AXIS_HALF_WIDTH), sweep(AXIS_HALF_WIDTH, -AXIS_HALF_WIDTH)])
    for s in path:
        result = track_axis(robot, data, q, axis, s)
        assert result.converged, f's = {s} m: {result}'
        q = result.q
        sigma = np.linalg.svd(flange_jacobian(robot, data, q), compute_uv=False)
        sigma_min, condition = min(sigma_min, sigma[-1]), max(condition, sigma[0] / sigma[-1])
        margin = min(margin, np.min(np.minimum(q - robot.q_min, robot.q_max - q)))
    assert sigma_min >= 0.216, f'expected sigma_min >= 0.216 over +-0.2 m, found {sigma_min}'
    assert condition <= 8.6, f'expected condition number <= 8.6 over +-0.2 m, found {condition}'
    assert sigma_min > 4 * DEFAULT_SIGMA_MIN
    margin_deg = np.degrees(margin)
    assert margin_deg >= 30 - 1e-9, f'expected >= 30 deg to every limit, found {margin_deg} deg'


def test_sweep_tracks_the_axis_within_tolerance_and_limits(robot, data, axis):
    q = robot.q_start
    path = np.concatenate(
        [
            sweep(0.0, SWEEP_HALF_WIDTH),
            sweep(SWEEP_HALF_WIDTH, -SWEEP_HALF_WIDTH),
            sweep(-SWEEP_HALF_WIDTH, 0.0),
        ]
    )
    for s in path:
        result = track_axis(robot, data, q, axis, s)
        position_error, orientation_error = pose_errors(robot, data, result.q, axis, s)
        assert result.converged, f's = {s} m: {result}'
        assert position_error < POSITION_TOLERANCE, f's = {s} m: {position_error} m'
        assert orientation_error < ORIENTATION_TOLERANCE, f's = {s} m: {orientation_error} rad'
        assert result.position_error == pytest.approx(position_error, abs=1e-12)
        assert np.all(result.q >= robot.q_min) and np.all(result.q <= robot.q_max), result.q
        assert result.iterations <= 5
        q = result.q
    # The nullspace term has pulled the elbow self-motion back to the start posture.
    np.testing.assert_allclose(q, robot.q_start, atol=1e-6)


@pytest.mark.parametrize('s', [-SWEEP_HALF_WIDTH, -0.07, 0.0, 0.11, SWEEP_HALF_WIDTH])
def test_cold_start_from_the_start_pose_converges(robot, data, axis, s):
    result = track_axis(robot, data, robot.q_start, axis, s)
    position_error, orientation_error = pose_errors(robot, data, result.q, axis, s)
    assert result.converged
    assert position_error < POSITION_TOLERANCE
    assert orientation_error < ORIENTATION_TOLERANCE


def test_converged_start_returns_without_steps(robot, data, axis):
    result = track_axis(robot, data, robot.q_start, axis, 0.0)
    assert result.converged
    assert result.iterations == 0
    np.testing.assert_array_equal(result.q, robot.q_start)


def test_unreachable_target_is_flagged_and_stays_inside_the_limits(robot, data, axis):
    result = track_axis(robot, data, robot.q_start, axis, 1.5)  # 1.6 m from the base
    assert not result.converged
    assert result.iterations == IKSettings().max_iterations
    assert result.position_error > 0.1
    assert np.all(result.q >= robot.q_min) and np.all(result.q <= robot.q_max)


def test_joint_on_its_limit_is_clamped_and_the_others_take_over(robot, data):
    q = robot.q_start.copy()
    q[6] = np.radians(170.0)  # A7, limit 175 deg
    placement = flange_placement(robot, data, q)
    # 10 deg more about the flange z axis: A7 alone would need 180 deg.
    rotation = placement.rotation @ pin.exp3(np.array([0.0, 0.0, np.radians(10.0)]))
    axis = TaskAxis(origin=placement.translation, direction=(0.0, 1.0, 0.0), rotation=rotation)
    result = track_axis(robot, data, q, axis, 0.0, q_posture=q)
    position_error, orientation_error = pose_errors(robot, data, result.q, axis, 0.0)
    assert result.converged, result
    assert position_error < POSITION_TOLERANCE
    assert orientation_error < ORIENTATION_TOLERANCE
    assert result.q[6] == robot.q_max[6]
    assert np.all(result.q >= robot.q_min) and np.all(result.q <= robot.q_max)


def test_posture_pull_can_be_switched_off(robot, data, axis):
    settings = IKSettings(nullspace_gain=0.0)
    result = track_axis(robot, data, robot.q_start, axis, 0.1, settings=settings)
    assert result.converged
    assert pose_errors(robot, data, result.q, axis, 0.1)[0] < POSITION_TOLERANCE


def test_task_axis_validation():
    rotation = np.eye(3)
    with pytest.raises(ParameterError, match='direction: must have norm 1'):
        TaskAxis(origin=np.zeros(3), direction=(2.0, 0.0, 0.0), rotation=rotation)
    with pytest.raises(ParameterError, match='rotation: must be a rotation matrix'):
        TaskAxis(origin=np.zeros(3), direction=(1.0, 0.0, 0.0), rotation=np.diag([1, 1, -1]))
    with pytest.raises(DimensionError, match=r'origin: expected shape \(3\)'):
        TaskAxis(origin=np.zeros(2), direction=(1.0, 0.0, 0.0), rotation=rotation)
    axis = TaskAxis(origin=(0.5, 0.0, 0.3), direction=(0.0, 1.0, 0.0), rotation=rotation)
    np.testing.assert_allclose(axis.position(-0.1), (0.5, -0.1, 0.3))
    with pytest.raises(ValueError, match='read-only'):
        axis.origin[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        axis.origin = np.zeros(3)


def test_horizontal_task_axis_normalises_and_rejects_vertical(robot, data):
    axis = horizontal_task_axis(robot, data, direction=(3.0, 4.0, 0.0))
    np.testing.assert_allclose(axis.direction, (0.6, 0.8, 0.0))
    with pytest.raises(ParameterError, match='must be horizontal'):
        horizontal_task_axis(robot, data, direction=(1.0, 0.0, 0.1))
    with pytest.raises(ParameterError, match='must not be zero'):
        horizontal_task_axis(robot, data, direction=(0.0, 0.0, 0.0))


@pytest.mark.parametrize(
    ('field', 'value', 'match'),
    [
        ('max_iterations', 0, 'max_iterations'),
        ('max_iterations', 2.5, 'max_iterations'),
        ('damping', -1.0, 'damping'),
        ('nullspace_gain', 1.5, 'nullspace_gain'),
        ('position_tolerance', 0.0, 'position_tolerance'),
        ('max_step', np.nan, 'max_step'),
    ],
)
def test_ik_settings_validation(field, value, match):
    with pytest.raises(ParameterError, match=match):
        IKSettings(**{field: value})


def test_bad_input_to_tracking_is_rejected(robot, data, axis):
    with pytest.raises(DimensionError, match=r'q: expected shape \(7\) but found \(6,\)'):
        track_axis(robot, data, np.zeros(6), axis, 0.0)
    with pytest.raises(ParameterError, match='q: contains NaN'):
        track_axis(robot, data, np.full(7, np.nan), axis, 0.0)
    with pytest.raises(ParameterError, match='s: must be finite'):
        track_axis(robot, data, robot.q_start, axis, np.nan)
    with pytest.raises(DimensionError, match='q_posture'):
        track_axis(robot, data, robot.q_start, axis, 0.0, q_posture=np.zeros(3))


def test_step_is_clipped_to_the_velocity_limits(robot):
    dt = 0.001
    q = robot.q_start
    far = np.where(np.arange(7) % 2 == 0, q + 1.0, q - 1.0)
    q_next = clip_joint_step(robot, q, far, dt)
    np.testing.assert_allclose(q_next - q, np.sign(far - q) * robot.v_max * dt, atol=1e-15)
    near = q + 0.5 * robot.v_max * dt
    np.testing.assert_allclose(clip_joint_step(robot, q, near, dt), near, atol=1e-15)


def test_step_reaches_a_command_in_the_time_the_slowest_joint_needs(robot):
    dt = 0.001
    q = robot.q_start
    command = q + np.radians(5.0)
    steps = 0
    while not np.allclose(q, command, atol=1e-12):
        q = clip_joint_step(robot, q, command, dt)
        steps += 1
    assert steps == int(np.ceil(np.radians(5.0) / (np.min(robot.v_max) * dt)))  # A4, 75 deg/s


def test_step_stays_inside_the_position_limits(robot):
    q = robot.q_max - 1e-4
    q_next = clip_joint_step(robot, q, robot.q_max + 1.0, 0.01)
    np.testing.assert_array_equal(q_next, robot.q_max)


def test_bad_input_to_step_is_rejected(robot):
    q = robot.q_start
    with pytest.raises(ParameterError, match='dt: must be a finite number > 0'):
        clip_joint_step(robot, q, q, 0.0)
    with pytest.raises(DimensionError, match='q_command'):
        clip_joint_step(robot, q, q[:6], 0.001)
    with pytest.raises(ParameterError, match='q_command: contains NaN'):
        clip_joint_step(robot, q, np.full(7, np.nan), 0.001)
