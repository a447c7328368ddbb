"""The same model, wrench and IK code on the example-robot-data Franka panda."""

import numpy as np
import pinocchio as pin
import pytest

from hvroc_ros.core.exceptions import DimensionError, ParameterError
from hvroc_ros.robot.model import (
    EXAMPLE_ROBOT_ARMS,
    example_robot_data_dir,
    flange_jacobian,
    flange_placement,
    load_example_robot_arm,
)
from hvroc_ros.robot.tracking import clip_joint_step, horizontal_task_axis, track_axis
from hvroc_ros.robot.wrench import REASON_SINGULAR, estimate_wrench, joint_torques_from_wrench

PANDA_POSES = (
    None,  # the SRDF default pose, q_start
    (0.3, -0.4, -0.2, -2.0, 0.3, 1.8, 0.2),
    (-0.6, 0.5, 0.4, -1.5, -0.5, 2.2, -1.0),
)


@pytest.fixture(scope='module')
def panda():
    return load_example_robot_arm('panda')


@pytest.fixture
def data(panda):
    return panda.create_data()


def test_panda_loads_as_a_seven_joint_arm(panda):
    assert example_robot_data_dir().is_dir()
    assert (panda.nq, panda.nv) == (7, 7)  # fingers locked
    assert panda.joint_names == tuple(f'panda_joint{i}' for i in range(1, 8))
    assert panda.ee_frame == EXAMPLE_ROBOT_ARMS['panda']['ee_frame']
    np.testing.assert_allclose(panda.v_max, (2.175,) * 4 + (2.61,) * 3)


def test_unknown_example_arm_is_refused():
    with pytest.raises(ParameterError, match="expected one of \\['panda'\\], got 'ur5'"):
        load_example_robot_arm('ur5')


@pytest.mark.parametrize('q', PANDA_POSES)
def test_wrench_is_recovered_on_the_panda(panda, data, q):
    q = panda.q_start if q is None else np.array(q)
    rng = np.random.default_rng(3)
    for wrench in rng.normal(0.0, [20, 20, 20, 2, 2, 2], size=(5, 6)):
        tau = joint_torques_from_wrench(panda, data, q, wrench)
        estimate = estimate_wrench(panda, data, q, tau)
        assert estimate.valid, estimate.reason
        np.testing.assert_allclose(estimate.wrench, wrench, rtol=0, atol=1e-9)


def test_stretched_panda_is_refused(panda, data):
    estimate = estimate_wrench(panda, data, np.zeros(7), np.ones(7))
    assert not estimate.valid
    assert estimate.reason.startswith(REASON_SINGULAR)


def test_ik_sweep_on_the_panda(panda, data):
    axis = horizontal_task_axis(panda, data)
    q = panda.q_start
    for s in np.concatenate([np.linspace(0, 0.15, 31), np.linspace(0.15, -0.15, 61)]):
        result = track_axis(panda, data, q, axis, s)
        placement = flange_placement(panda, data, result.q)
        assert result.converged, f's = {s} m: {result}'
        assert np.linalg.norm(placement.translation - axis.position(s)) < 1e-6
        assert np.linalg.norm(pin.log3(axis.rotation.T @ placement.rotation)) < 1e-6
        assert np.all(result.q >= panda.q_min) and np.all(result.q <= panda.q_max)
        sigma = np.linalg.svd(flange_jacobian(panda, data, result.q), compute_uv=False)
        assert sigma[-1] > 0.1
        q = result.q


def test_step_and_input_checks_use_the_panda_sizes(panda, data):
    q_next = clip_joint_step(panda, panda.q_start, panda.q_start + 1.0, 0.001)
    np.testing.assert_allclose(q_next - panda.q_start, panda.v_max * 0.001, atol=1e-15)
    with pytest.raises(DimensionError, match=r'tau_ext: expected shape \(7\) but found \(9,\)'):
        estimate_wrench(panda, data, panda.q_start, np.zeros(9))
