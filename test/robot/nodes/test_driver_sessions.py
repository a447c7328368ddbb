"""The real-robot path over DDS in realtime: sessions against the driver emulator.

Each profile's session runs once per module (a few trials) and several tests read it. The
references are the configured non-idealities and closed forms on the recorded joint positions
(Pinocchio's Jacobian here, numpy's pseudo-inverses), never the emulator's or parity's code.
"""

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from hvroc_ros.analysis.parity import bag_parity
from hvroc_ros.io.bag import read_messages
from hvroc_ros.robot.model import load_iiwa14
from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec

pytestmark = [pytest.mark.ros, pytest.mark.slow]

AXIS = np.array([0.0, 1.0, 0.0])
TRIALS = 6
NOISE_NM, CUTOFF_HZ, BIAS_NM = 1.0, 10.0, (2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
GROUP_DELAY_S = 1 / (2 * math.pi * CUTOFF_HZ)  # 15.9 ms
EMULATOR = {'torque_noise_std': NOISE_NM, 'torque_cutoff_frequency': CUTOFF_HZ}


def driver_session(root, profile, emulator=None, trials=TRIALS, **values):
    return run_session(SessionSpec(
        'P01', 'human', root, trials=trials, seed=3, lockstep=False, robot_driver=profile,
        emulate_driver=True, overrides={'driver_emulator': {**EMULATOR, **(emulator or {})}},
        timeout_s=240, **values,
    ))


@pytest.fixture(scope='module')
def kuka(tmp_path_factory):
    return driver_session(tmp_path_factory.mktemp('kuka'), 'kuka_drivers',
                          {'torque_bias': list(BIAS_NM)})


@pytest.fixture(scope='module')
def ideal(tmp_path_factory):
    """The kuka session's participant, seed and trials through the ideal chain (iiwa_sim).

    In lockstep: the reference has no timing non-idealities of its own, and no input can go
    stale in it. A realtime reference on a stalled machine can have too few valid reaches
    for the comparison (a stale input invalidates its trial). On the in-process transport:
    its bag equals the DDS graph's with the robot chain (test/run/test_inprocess.py).
    """
    return run_session(SessionSpec('P01', 'human', tmp_path_factory.mktemp('ideal'),
                                   trials=TRIALS, seed=3, timeout_s=240, transport='inprocess'))


@pytest.fixture(scope='module')
def lbr(tmp_path_factory):
    return driver_session(tmp_path_factory.mktemp('lbr'), 'lbr_wrench', trials=4)


def recorded(result, topic):
    return [msg for name, _, msg in read_messages(result.bag, [topic]) if name == topic]


def driver_errors(result):
    """Errors logged by the driver path (the emulator and the bridge)."""
    return [
        (msg.name, msg.msg) for msg in recorded(result, '/rosout')
        if msg.level >= 40 and msg.name in ('driver_emulator', 'iiwa_admittance_bridge')
    ]


def jacobians(result, joint_states):
    """Flange Jacobians (LOCAL_WORLD_ALIGNED) at every recorded joint position."""
    robot = load_iiwa14()
    data, frame = robot.model.createData(), robot.model.getFrameId('lbr_link_ee')
    return [
        pin.computeFrameJacobian(robot.model, data, np.array(msg.position), frame,
                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        for msg in recorded(result, joint_states)
    ]


def test_kuka_drivers_session_runs_the_real_path(kuka):
    report = kuka.report
    print(f'\n{kuka.summary}')
    assert report.get('finished'), kuka.summary
    assert driver_errors(kuka) == []
    session = json.loads((kuka.session_dir / 'session.json').read_text())
    run = session['runs'][-1]
    assert run['status'] == 'complete', run
    driver = run['robot_driver']
    assert driver['profile']['name'] == 'kuka_drivers' and driver['emulated'] is True
    assert driver['emulator']['torque_bias'] == list(BIAS_NM)
    assert driver['emulator']['period'] == 0.005
    torques = recorded(kuka, '/external_torque_broadcaster/joint_states')
    assert len(torques) > 0.8 * report['steps'] * 0.01 / 0.005  # its own 5 ms cycle
    assert list(torques[0].name) == [f'joint_{i}' for i in range(1, 8)]
    commands = recorded(kuka, '/forward_position_controller/commands')
    assert len(commands) >= report['steps'] - 5 and len(commands[-1].data) == 7
    assert 'iiwa_sim' not in kuka.exit_codes


def test_kuka_parity_recovers_the_configured_filter_bias_and_noise(kuka):
    figures = bag_parity(kuka.bag)['session']
    fit, quiet = figures['first_order'], figures['quiet']
    # Force along the axis per joint torque, at every recorded pose.
    along = [AXIS @ np.linalg.pinv(j.T)[:3] for j in jacobians(kuka, '/joint_states')]
    bias = [a @ BIAS_NM for a in along]
    alpha = 1 - math.exp(-2 * math.pi * CUTOFF_HZ * 0.005)
    noise = [np.linalg.norm(a) * NOISE_NM * math.sqrt(alpha / (2 - alpha)) for a in along]
    print(f'\nparity {figures}\nexpected bias {min(bias):.3f} .. {max(bias):.3f} N, noise '
          f'{min(noise):.3f} .. {max(noise):.3f} N, group delay {1e3 * GROUP_DELAY_S:.1f} ms')
    assert fit['gain'] == pytest.approx(1.0, abs=0.05)
    # The filter as its group delay; DDS jitter on this shared machine blurs a few ms.
    assert 0.010 <= fit['time_constant_s'] <= 0.025
    assert 0.5 * GROUP_DELAY_S <= figures['lag_s'] <= GROUP_DELAY_S + 0.015
    # Between reaches: the load bias as the offset, the estimate's noise as its spread (robust:
    # a stall of this shared machine can put a reach's end at a wrong receive time).
    assert min(bias) - 0.3 <= quiet['offset_n'] <= max(bias) + 0.3
    assert 0.8 * min(noise) <= quiet['noise_robust_n'] <= 1.3 * max(noise)
    assert quiet['noise_rms_n'] >= 0.8 * quiet['noise_robust_n']
    assert figures['input_age_ms']['median'] < 10


def test_hvroc_parity_writes_its_figures_and_plot(kuka, tmp_path, capsys):
    from hvroc_ros.cli import main

    document, figure = tmp_path / 'parity.json', tmp_path / 'parity.png'
    assert main(['parity', str(kuka.bag), '--json', str(document), '--plot', str(figure)]) == 0
    written = json.loads(document.read_text())['bags'][0]
    assert written['session'] == bag_parity(kuka.bag)['session']
    assert len(written['trials']) == TRIALS
    assert {'lag_s', 'gain', 'bias_n', 'rms_error_n', 'input_age_ms'} <= set(written['trials'][0])
    assert figure.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'lag' in capsys.readouterr().out


def test_lbr_wrench_session_publishes_the_estimated_ft_sensor(lbr):
    print(f'\n{lbr.summary}')
    assert lbr.report.get('finished'), lbr.summary
    assert driver_errors(lbr) == []
    wrenches = recorded(lbr, '/lbr/force_torque_broadcaster/wrench')
    assert wrenches and {w.header.frame_id for w in wrenches} == {'lbr_link_ee'}
    # lbr's damped pseudo-inverse (lambda 0.2) shrinks the force along the axis.
    gains, noise = [], []
    alpha = 1 - math.exp(-2 * math.pi * CUTOFF_HZ * 0.01)  # lbr's 10 ms cycle
    for j in jacobians(lbr, '/lbr/joint_states'):
        damped = j.T @ np.linalg.inv(j @ j.T + 0.2**2 * np.eye(6))
        gains.append(AXIS @ (damped.T @ j.T)[:3, :3] @ AXIS)
        along = AXIS @ damped.T[:3]
        noise.append(np.linalg.norm(along) * NOISE_NM * math.sqrt(alpha / (2 - alpha)))
    figures = bag_parity(lbr.bag)['session']
    print(f'parity {figures}\nexpected gain {min(gains):.3f} .. {max(gains):.3f}, noise '
          f'without the dead band {min(noise):.3f} .. {max(noise):.3f} N')
    # The 2 N dead band takes up to 2 N off every force, a few per cent of the slope.
    assert min(gains) - 0.06 <= figures['first_order']['gain'] <= max(gains) + 0.01
    # The 2 N dead band swallows most of the noise at rest.
    assert figures['quiet']['noise_rms_n'] < 0.75 * min(noise)


def test_velocity_limit_cut_ends_the_session_cleanly(tmp_path):
    result = driver_session(tmp_path, 'kuka_drivers', {'velocity_limit_scale': 0.3}, trials=4)
    print(f'\n{result.summary}')
    assert not result.ok
    assert 'driver_emulator exited early (4)' in result.summary
    assert 'velocity limit exceeded' in result.summary and 'connection cut' in result.summary
    run = json.loads((result.session_dir / 'session.json').read_text())['runs'][-1]
    assert run['status'] == 'interrupted'
    states = recorded(result, '/hvroc/state')  # readable up to the cut
    assert states and result.exit_codes['recorder'] == 0
    assert all(code != -9 for code in result.exit_codes.values())  # nothing needed a kill


def test_a_driver_that_never_appears_is_named(tmp_path):
    result = run_session(SessionSpec(
        'P01', 'human', tmp_path, sim_human=False, lockstep=False,
        robot_driver='kuka_drivers', timeout_s=120,
        overrides={'iiwa_admittance_bridge': {'startup_timeout': 2.0}},
    ))
    print(f'\n{result.summary}')
    assert not result.ok and result.exit_codes['iiwa_admittance_bridge'] == 3
    assert 'robot driver not found' in result.summary
    assert '/joint_states' in result.summary
    assert '/external_torque_broadcaster/joint_states' in result.summary


def analysed_positions(bag):
    """p(t) - p(0) of the human-only reaches -0.12 -> +0.12 m not marked invalid, read here."""
    states, starts, invalid = {}, [], set()
    for topic, _, msg in read_messages(bag, ['/hvroc/state', '/hvroc/task/events']):
        if topic == '/hvroc/state':
            states[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = \
                msg.position[0]
            continue
        event = json.loads(msg.data)
        if event['phase'] == 'invalid':
            invalid.add(event['trial'])
        elif event['phase'] == 'start' and event['start'] < 0 < event['target']:
            starts.append(event)
    rows = []
    for event in starts:
        dt_ns = round(event['dt'] * 1e9)
        stamps = [event['due_ns'] + k * dt_ns for k in range(event['samples'])]
        if event['trial'] not in invalid and all(stamp in states for stamp in stamps):
            rows.append(np.array([states[stamp] for stamp in stamps]) - states[stamps[0]])
    return np.array(rows)


def test_parity_against_the_ideal_chain_compares_the_variance_profiles(kuka, ideal, tmp_path,
                                                                        capsys):
    from hvroc_ros.cli import main

    document = tmp_path / 'parity.json'
    code = main(['parity', str(kuka.bag), '--ideal', str(ideal.bag), '--json', str(document)])
    assert code == 0, capsys.readouterr().err
    figures = json.loads(document.read_text())['bags'][0]['against_ideal']
    driver, reference = analysed_positions(kuka.bag), analysed_positions(ideal.bag)
    assert (figures['trials'], figures['ideal_trials']) == (len(driver), len(reference))
    var, var_ideal = driver.var(axis=0, ddof=1), reference.var(axis=0, ddof=1)
    assert figures['peak_var_ratio'] == pytest.approx(var.max() / var_ideal.max(), rel=1e-9)
    low, high = figures['peak_var_ratio_interval']
    assert low < 1 < high and figures['within_sampling'] == (low <= figures['peak_var_ratio']
                                                             <= high)
    assert figures['mean_rms_m'] == pytest.approx(
        np.sqrt(np.mean((driver.mean(axis=0) - reference.mean(axis=0)) ** 2)), rel=1e-9)
    assert 'against the ideal chain' in capsys.readouterr().out
