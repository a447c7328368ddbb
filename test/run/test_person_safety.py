"""The person profile: every robot-driver session's envelope, not the simulation's caps.

The run file's layers are read back from :func:`run_parameters` (config/session.yaml's caps,
config/person_safety.yaml over them with a driver, a lab's file over that); one short session
against the driver emulator shows the limits in force in its first line, in ``session.json`` and
in the sim's own start-up log.
"""

import io
import json

import pytest
import yaml

from hvroc_ros.io.node_config import node_defaults
from hvroc_ros.io.paths import config_file
from hvroc_ros.run.console import OperatorConsole
from hvroc_ros.run.run_file import run_parameters, safety_limits
from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec, load_inputs

PROFILE = yaml.safe_load(config_file('person_safety.yaml').read_text())
PERSON = PROFILE['/**/mass_damper_sim']['ros__parameters']
FLANGE = PROFILE['/**/iiwa_admittance_bridge']['ros__parameters']
SIMULATION = node_defaults('mass_damper_sim')
LIMITS = ('max_automation_force', 'max_human_force', 'max_speed', 'workspace_limit')


def driver_spec(tmp_path, **values) -> SessionSpec:
    return SessionSpec('P01', 'human', tmp_path, trials=2, seed=3, lockstep=False,
                       robot_driver='kuka_drivers', emulate_driver=True, **values)


def sim_parameters(spec: SessionSpec) -> dict:
    return run_parameters(spec, load_inputs(spec), spec.out / 'bag', spec.out / 'r.json')


def test_the_profile_is_far_below_the_simulation_caps_and_the_hand_limit():
    # ISO/TS 15066 Table A.2: 140 N quasi-static on the hand; the simulation allows 2000 N.
    assert PERSON['max_automation_force'] < 140.0 < SIMULATION['max_automation_force']
    assert PERSON['max_speed'] < SIMULATION['max_speed']


def test_a_driver_session_takes_the_person_profile(tmp_path):
    parameters = sim_parameters(driver_spec(tmp_path))
    sim = parameters['/**/mass_damper_sim']['ros__parameters']
    assert {name: sim[name] for name in LIMITS} == {name: PERSON[name] for name in LIMITS}
    bridge = parameters['/**/iiwa_admittance_bridge']['ros__parameters']
    assert bridge['driver_max_axis_speed'] == FLANGE['driver_max_axis_speed']
    limits = safety_limits(driver_spec(tmp_path), parameters)
    assert limits['profile'] == str(config_file('person_safety.yaml'))
    assert limits['iiwa_admittance_bridge']['flange_speed'] == FLANGE['driver_max_axis_speed']


def test_a_simulated_session_keeps_the_simulation_caps(tmp_path):
    spec = SessionSpec('P01', 'human', tmp_path, trials=2)
    parameters = sim_parameters(spec)
    assert not set(LIMITS) & set(parameters['/**/mass_damper_sim']['ros__parameters'])
    limits = safety_limits(spec, parameters)
    assert limits['profile'] == 'simulation'
    assert limits['mass_damper_sim']['max_automation_force'] == SIMULATION[
        'max_automation_force']
    # The simulated iiwa's bridge takes its joint-states speed, not the driver's.
    assert limits['iiwa_admittance_bridge']['flange_speed'] == node_defaults(
        'iiwa_admittance_bridge', str(config_file('robot.yaml')))['max_axis_speed']


def test_a_params_file_lowers_or_raises_the_profile_within_the_ranges(tmp_path):
    lab = tmp_path / 'lab.yaml'
    lab.write_text(yaml.safe_dump({
        '/**/mass_damper_sim': {'ros__parameters': {'max_automation_force': 40.0}},
        'driver_emulator': {'ros__parameters': {'period': 0.01, 'torque_bias': [5.0] * 7}},
    }))
    parameters = sim_parameters(driver_spec(tmp_path, params_file=lab))
    sim = parameters['/**/mass_damper_sim']['ros__parameters']
    assert sim['max_automation_force'] == 40.0 and sim['max_speed'] == PERSON['max_speed']
    # The profile's driver cycle and the emulator's defaults are layers a lab's file may change.
    emulator = parameters['/**/driver_emulator']['ros__parameters']
    assert emulator['period'] == 0.01 and emulator['torque_bias'] == [5.0] * 7


@pytest.mark.ros
def test_an_emulated_driver_session_says_and_records_the_person_limits(tmp_path):
    stream = io.StringIO()
    result = run_session(driver_spec(tmp_path, timeout_s=120),
                         OperatorConsole('plain', stream))
    first = stream.getvalue().splitlines()[0]
    assert first == (
        f'safety limits ({config_file("person_safety.yaml")}): automation force '
        f'{PERSON["max_automation_force"]:g} N, human force {PERSON["max_human_force"]:g} N, '
        f'mass speed {PERSON["max_speed"]:g} m/s, workspace {PERSON["workspace_limit"]:g} m, '
        f'flange speed {FLANGE["driver_max_axis_speed"]:g} m/s, axis limit '
        f'{FLANGE["axis_limit"]:g} m'
    ), first
    run = json.loads((result.session_dir / 'session.json').read_text())['runs'][-1]
    recorded = run['safety_limits']
    assert recorded['profile'] == str(config_file('person_safety.yaml'))
    assert {name: recorded['mass_damper_sim'][name] for name in LIMITS} == {
        name: PERSON[name] for name in LIMITS}
    assert recorded['hvroc_automation'] == PROFILE['/**/hvroc_automation']['ros__parameters']
    # The sim itself declared them (its start-up log lists every parameter it runs with).
    log = (result.session_dir / 'run-01_logs' / 'mass_damper_sim.log').read_text()
    automation = f'max_automation_force = {PERSON["max_automation_force"]!r}  ('
    assert automation in log, log[:2000]
    assert f'max_automation_force = {SIMULATION["max_automation_force"]!r}' not in log
