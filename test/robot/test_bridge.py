"""The admittance bridge (no ROS), alone and in the pure lockstep chain with the simulated arm.

Every test runs on the shipped iiwa14 and on the example-robot-data panda, with the same code.
"""

import numpy as np
import pinocchio as pin
import pytest

from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.robot.arm_sim import RobotSim
from hvroc_ros.robot.bridge import Bridge, BridgeSettings, JointOrder, TrackingStats
from hvroc_ros.robot.model import flange_jacobian, flange_placement
from hvroc_ros.robot.tracking import IKSettings, TrackingError, tracking_error
from hvroc_ros.robot.wrench import REASON_SINGULAR
from test.robot.conftest import DT, FORCE_TOL, POSE_TOL, SWEEP, reach


def test_wrench_to_torques_to_bridge_recovers_the_task_force(robot, axis):
    """tau = J^T F at the IK pose for each s, estimated back: the force along the axis to 1e-9."""
    sim_data = robot.create_data()
    bridge = Bridge(robot, axis)
    rng = np.random.default_rng(5)
    errors = []
    for s in SWEEP:
        q = bridge.on_state(s).q
        f = rng.normal(0.0, 20.0)
        sim = RobotSim(robot, DT, q0=q)
        result = bridge.on_joint_state(
            sim.q, sim.external_torques(np.r_[f * axis.direction, 0, 0, 0])
        )
        assert result.estimate.valid, result.estimate.reason
        errors.append(result.force - f)
        # A full wrench with off-axis components: only the axis component reaches the mass.
        wrench = rng.normal(0.0, [20, 20, 20, 2, 2, 2])
        tau = flange_jacobian(robot, sim_data, q).T @ wrench
        assert bridge.on_joint_state(q, tau).force == pytest.approx(
            wrench[:3] @ axis.direction, abs=FORCE_TOL
        )
    print(
        f'\n{robot.name}: force recovery error max {np.abs(errors).max():.2e} N over '
        f'{len(SWEEP)} poses'
    )
    assert np.abs(errors).max() < FORCE_TOL


def test_near_a_singularity_the_bridge_refuses_with_the_reason_and_outputs_zero(robot, axis):
    bridge = Bridge(robot, axis)
    result = bridge.on_joint_state(np.zeros(robot.nq), np.ones(robot.nv))
    assert not result.estimate.valid
    assert result.estimate.reason.startswith(REASON_SINGULAR)
    assert 'smallest singular value' in result.estimate.reason
    assert result.force == 0.0
    assert bridge.refusals == 1


def test_ik_command_keeps_the_flange_on_the_axis_with_the_orientation_held(robot, axis):
    bridge = Bridge(robot, axis)
    data = robot.create_data()
    for s in [*SWEEP, *SWEEP[::-1]]:  # out and back, warm-started
        command = bridge.on_state(s)
        assert not command.held and not command.clamped
        placement = flange_placement(robot, data, command.q)
        np.testing.assert_allclose(
            placement.translation, axis.origin + s * axis.direction, rtol=0, atol=POSE_TOL
        )
        angle = np.linalg.norm(pin.log3(axis.rotation @ placement.rotation.T))
        assert angle < POSE_TOL
        assert np.all(command.q >= robot.q_min) and np.all(command.q <= robot.q_max)


def test_beyond_the_axis_limit_the_flange_stops_at_the_limit(robot, axis):
    bridge = Bridge(robot, axis, settings=BridgeSettings(axis_limit=0.25))
    command = bridge.on_state(0.4)
    assert command.clamped and command.s == 0.25 and command.p == 0.4
    assert tracking_error(robot, robot.create_data(), command.q, axis, 0.25).along < POSE_TOL
    assert bridge.clamped == 1


def test_the_commanded_flange_follows_a_jump_at_most_max_axis_step_per_command(robot, axis):
    bridge = Bridge(robot, axis, settings=BridgeSettings(max_axis_step=0.05))
    data = robot.create_data()
    # The mass starts 0.12 m from the start pose (s = 0): 0.05, 0.05, then the last 0.02 m.
    commands = [bridge.on_state(-0.12) for _ in range(4)]
    assert [round(c.s, 12) for c in commands] == [-0.05, -0.1, -0.12, -0.12]
    assert [c.slewed for c in commands] == [True, True, False, False]
    assert bridge.slewed == 2
    for command in commands:
        along = tracking_error(robot, data, command.q, axis, command.s).along
        assert along < POSE_TOL
    # Slower than the limit, the flange is where the mass is.
    assert bridge.on_state(-0.08).s == -0.08


def test_a_smaller_step_bound_for_one_command_holds_it_back(robot, axis):
    """Facing a driver, states that arrive back to back get only the wall time's share."""
    bridge = Bridge(robot, axis, settings=BridgeSettings(max_axis_step=0.05))
    assert round(bridge.on_state(-0.12, max_step=0.01).s, 12) == -0.01
    assert round(bridge.on_state(-0.12, max_step=0.5).s, 12) == -0.06  # never past max_axis_step
    assert round(bridge.on_state(-0.12, max_step=0.0).s, 12) == -0.06  # no time: no motion


@pytest.mark.parametrize('step', [0.0, -0.01, float('nan')])
def test_a_max_axis_step_that_is_not_positive_is_refused(step):
    with pytest.raises(ParameterError, match='max_axis_step: must be > 0'):
        BridgeSettings(max_axis_step=step)


def test_an_unconverged_ik_holds_the_previous_command(robot, axis):
    settings = BridgeSettings(ik=IKSettings(max_iterations=1))
    bridge = Bridge(robot, axis, settings=settings)
    first = bridge.on_state(0.0)  # converged already at the start pose
    assert not first.held
    jump = bridge.on_state(0.2)  # one Newton step cannot reach 1e-10 from 0.2 m away
    assert jump.held and bridge.ik_failures == 1
    np.testing.assert_array_equal(jump.q, first.q)
    assert jump.s == first.s


def test_the_pure_lockstep_chain_passes_the_force_and_tracks_one_step_behind(robot, axis):
    """The node ordering of command_on joint_states, without ROS, over a 0.24 m reach in 1 s."""
    sim = RobotSim(robot, DT)
    bridge = Bridge(robot, axis)
    p = reach()
    f = 30.0 * np.sin(np.linspace(0.0, 2 * np.pi, p.size))
    data = robot.create_data()
    # The mass starts at -0.12 m: first bring the arm there (in a session: the start delay).
    bridge.on_state(p[0])
    for _ in range(50):
        sim.follow(bridge.take_command().q)
    forces, lags, along = [], [], []
    for k in range(p.size):
        bridge.on_state(p[k])  # state k
        result = bridge.on_joint_state(
            sim.q,
            sim.external_torques(  # force k -> joint state k
                np.r_[f[k] * axis.direction, 0, 0, 0]
            ),
        )
        forces.append(result.force)
        along.append(bridge.track(sim.q).along)
        flange = flange_placement(robot, data, sim.q).translation
        lags.append((flange - axis.origin) @ axis.direction - p[k])
        sim.follow(bridge.take_command().q)  # the command for p_k, before force k+1
    np.testing.assert_allclose(forces, f, rtol=0, atol=FORCE_TOL)
    # Tracking against the command the arm executed (p_(k-1)): the IK tolerance.
    assert np.abs(along).max() < POSE_TOL
    assert bridge.stats.summary()['orientation_max'] < POSE_TOL
    # Against the mass: exactly one step behind, p_(k-1) - p_k.
    np.testing.assert_allclose(lags[1:], p[:-1] - p[1:], rtol=0, atol=POSE_TOL)


def test_joint_order_maps_a_driver_order_onto_the_model(robot):
    order = JointOrder(robot.joint_names)
    names = [*reversed(robot.joint_names), 'gripper']
    values = list(range(len(names)))
    taken = order.take(names, values, 'positions')
    np.testing.assert_array_equal(taken, values[:-1][::-1])
    with pytest.raises(ParameterError, match='missing joints'):
        order.indices(robot.joint_names[1:])
    with pytest.raises(ParameterError, match='repeated'):
        order.indices([*robot.joint_names, robot.joint_names[0]])
    with pytest.raises(ParameterError, match='3 efforts for'):
        order.take(robot.joint_names, [0.0, 1.0, 2.0], 'efforts')


def test_tracking_stats_and_cycle_times():
    stats = TrackingStats()
    for along in (3e-3, -4e-3):
        stats.update(TrackingError(0.0, along, 1e-6, 2e-6))
    summary = stats.summary()
    assert summary['count'] == 2
    assert summary['along_max'] == pytest.approx(4e-3)
    assert summary['along_rms'] == pytest.approx(np.sqrt((9e-6 + 16e-6) / 2))
    assert TrackingStats().summary()['along_rms'] == 0.0
