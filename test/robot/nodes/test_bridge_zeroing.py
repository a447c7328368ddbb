"""The bridge's zeroing over real DDS: the driver emulator with a torque bias, the bridge zeroing
it in its hands-off phase, the rest force it then publishes, and session.json's record of it.
The session runs in realtime, so the module runs in the wall-clock group (test/conftest.py).

The reference is numpy's pseudo-inverse of Pinocchio's flange Jacobian at the start pose, not
the bridge's or the emulator's code.
"""

import json

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node

from hvroc_ros.driver_profiles import load_profile
from hvroc_ros.io.node_config import node_defaults
from hvroc_ros.io.paths import config_file
from hvroc_ros.robot.bridge_node import MIN_BIAS_SAMPLES
from hvroc_ros.robot.model import flange_jacobian, load_iiwa14
from hvroc_ros.ros.messages import HUMAN_WRENCH_TOPIC, STREAM_QOS, read_wrench
from hvroc_ros.ros.spin import spin_until
from hvroc_ros.run.run_file import driver_parameters
from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec
from test.robot.nodes.conftest import LogProbe

pytestmark = pytest.mark.ros

BIAS_NM = 5.0
ZERO_S = 1.0
FORCES = 300  # 1.5 s of the 200 Hz driver, after the zeroing
WARNING = 30
TIMEOUT_S = 30.0


class ForceProbe(Node):
    def __init__(self) -> None:
        super().__init__('test_force_probe')
        self.forces: list[float] = []
        self.create_subscription(
            WrenchStamped, HUMAN_WRENCH_TOPIC, lambda m: self.forces.append(read_wrench(m)[1]),
            STREAM_QOS,
        )


def start_zeroing(processes, report, *, period: float, noise: float, zero_s: float, **bridge):
    """Start the emulated KUKA driver with a torque bias, and a bridge that zeroes it."""
    driver = driver_parameters(load_profile('kuka_drivers'))
    processes.start('driver_emulator', {'/**/driver_emulator': {
        **node_defaults('driver_emulator', str(config_file('robot.yaml'))), **driver,
        'period': period, 'torque_bias': [BIAS_NM], 'torque_noise_std': noise,
        'min_joint_state_subscribers': 1, 'min_input_subscribers': 1,
    }})
    processes.start('iiwa_admittance_bridge', {'/**/iiwa_admittance_bridge': {
        **driver, 'command_on': 'state', 'zero_duration': zero_s,
        'min_wrench_subscribers': 1, 'min_command_subscribers': 1, 'report_file': str(report),
        **bridge,
    }})


def test_after_zeroing_the_bridge_publishes_a_rest_force_within_the_noise_of_zero(
    ros, processes, tmp_path
):
    executor, add = ros
    logs = add(LogProbe())
    probe = add(ForceProbe())
    report = tmp_path / 'bridge.json'
    start_zeroing(processes, report, period=0.005, noise=1.0, zero_s=ZERO_S,
                  reference_bias=[0.0, 0.0, 0.0], bias_drift_max=2.0)
    assert spin_until(executor, lambda: len(probe.forces) >= FORCES, timeout_s=TIMEOUT_S), (
        f'{len(probe.forces)} forces; bridge log:\n{processes.log("iiwa_admittance_bridge")}'
    )
    warnings = logs.messages('iiwa_admittance_bridge', WARNING)
    codes = processes.stop()
    assert codes == {'driver_emulator': 0, 'iiwa_admittance_bridge': 0}
    forces = np.array(probe.forces)
    robot = load_iiwa14()
    jacobian = flange_jacobian(robot, robot.create_data(), robot.q_start)
    axis = np.array([0.0, 1.0, 0.0])
    unzeroed = (np.linalg.pinv(jacobian.T) @ np.full(robot.nv, BIAS_NM))[:3] @ axis
    assert abs(unzeroed) > 10.0  # what the mass would feel without the zeroing
    # The force at rest is the noise alone, centred on zero (no force published while zeroing).
    assert abs(forces.mean()) < forces.std()
    assert abs(forces.mean()) < 0.1 * abs(unzeroed)
    bias = json.loads(report.read_text())['force_bias']
    assert bias['along_axis'] == pytest.approx(unzeroed, abs=1.0)
    assert bias['duration'] == ZERO_S
    assert bias['drift'] == pytest.approx(bias['magnitude'])
    assert any('drifted' in text for text in warnings), warnings


def test_a_window_short_of_inputs_is_measured_on_until_it_has_enough(ros, processes, tmp_path):
    """A driver at 10 Hz gives the 0.5 s window about 5 inputs, as a stall of the machine would:
    the bridge measures on until it has MIN_BIAS_SAMPLES, and zeroes, instead of not zeroing."""
    executor, add = ros
    probe = add(ForceProbe())
    report = tmp_path / 'bridge.json'
    start_zeroing(processes, report, period=0.1, noise=0.0, zero_s=0.5)
    assert spin_until(executor, lambda: len(probe.forces) >= 3, timeout_s=TIMEOUT_S), (
        f'{len(probe.forces)} forces; bridge log:\n{processes.log("iiwa_admittance_bridge")}'
    )
    processes.stop()
    bias = json.loads(report.read_text())['force_bias']
    assert bias is not None, processes.log('iiwa_admittance_bridge')
    assert bias['samples'] >= MIN_BIAS_SAMPLES
    robot = load_iiwa14()
    jacobian = flange_jacobian(robot, robot.create_data(), robot.q_start)
    expected = (np.linalg.pinv(jacobian.T) @ np.full(robot.nv, BIAS_NM))[:3] @ [0, 1, 0]
    assert bias['along_axis'] == pytest.approx(expected, abs=1.0)
    assert abs(np.mean(probe.forces)) < 1.0  # zeroed: the rest force is near 0 N, not the bias


def test_a_session_with_zeroing_records_the_rest_bias_in_session_json(tmp_path):
    """A realtime emulated-driver session whose bridge zeroes: session.json keeps the bias."""
    result = run_session(SessionSpec(
        'P01', 'human', tmp_path, trials=2, seed=1, lockstep=False, robot_driver='kuka_drivers',
        emulate_driver=True, timeout_s=120, overrides={
            'driver_emulator': {'torque_bias': [BIAS_NM]},
            'iiwa_admittance_bridge': {'zero_duration': 0.5},
        },
    ))
    assert result.report.get('finished'), result.summary
    run = json.loads((result.session_dir / 'session.json').read_text())['runs'][-1]
    robot = load_iiwa14()
    jacobian = flange_jacobian(robot, robot.create_data(), robot.q_start)
    expected = np.linalg.pinv(jacobian.T) @ np.full(robot.nv, BIAS_NM)
    assert run['force_bias']['along_axis'] == pytest.approx(expected[:3] @ [0, 1, 0], abs=1.0)
    assert run['force_bias']['duration'] == 0.5
