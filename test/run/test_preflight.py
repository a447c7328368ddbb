"""``hvroc preflight``: go with the emulated driver, no-go for its faults, bad input refused.

The runs are real: the driver emulator and the display node as processes over DDS on the test's
domain, the measurement in its own process. They judge the wall clock (the driver's rate), so
they run alone, after the other tests (test/conftest.py SERIAL). The references are numpy's
pseudo-inverse of Pinocchio's flange Jacobian and the configured faults, not preflight's code.
"""

import json

import numpy as np
import pytest

from hvroc_ros.cli import main
from hvroc_ros.robot.model import flange_jacobian, load_iiwa14
from hvroc_ros.run.preflight import CHECKS, newest_record, rate_check, topic_timing, verdict

pytestmark = pytest.mark.ros

# Shorter than the shipped 3 s: enough for 300 cycles of the 200 Hz driver.
FAST = 'preflight:\n  ros__parameters:\n    measure_duration: 1.5\n    display_duration: 1.0\n'
KUKA_HZ = 200.0  # config/drivers.yaml, kuka_drivers: period 0.005 s


def _preflight(capsys, out, params: str | None = None, *extra: str):
    args = ['preflight', '--robot-driver', 'kuka_drivers', '--emulate-driver', '--out', str(out)]
    if params is not None:
        path = out.parent / 'lab_params.yaml'
        path.write_text(params)
        args += ['--params-file', str(path)]
    try:
        code = main([*args, *extra])
    except SystemExit as refused:  # argparse's one line for a bad option value
        code = refused.code
    captured = capsys.readouterr()
    return code, captured.out.strip().splitlines(), captured.err


def _line(lines: list[str], check: str) -> str:
    (line,) = [line for line in lines if line.split(' ', 1)[1].startswith(f'{check}:')]
    return line


def test_the_emulated_driver_is_a_go_and_the_record_says_so(tmp_path, capsys):
    out = tmp_path / 'study'
    code, lines, err = _preflight(capsys, out, FAST, '--display', 'headless')
    assert code == 0, (lines, err)
    assert lines[-1] == 'preflight: GO'
    # First the limits a robot-driver session runs with: the person profile's, not the sim's.
    assert lines[0].startswith('safety limits (') and 'person_safety.yaml' in lines[0]
    assert 'automation force 100 N' in lines[0]
    assert [line.split(':')[0] for line in lines[1:-1]] == [f'PASS {name}' for name in CHECKS]
    assert 'headless at' in _line(lines, 'display')
    record = newest_record(out)
    assert record['verdict'] == 'GO'
    assert [check['name'] for check in record['checks']] == list(CHECKS)
    rates = record['checks'][1]['topics']
    assert set(rates) == {'/joint_states', '/external_torque_broadcaster/joint_states'}
    for timing in rates.values():
        assert timing['rate_hz'] == pytest.approx(KUKA_HZ, rel=0.1)
    # The emulator's default estimate has no bias: what is left is the mean of its noise.
    assert record['force_bias']['magnitude'] < 2.0
    assert record['emulated'] and record['robot_driver']['name'] == 'kuka_drivers'
    assert record['safety_limits']['mass_damper_sim']['max_automation_force'] == 100.0


def test_a_torque_bias_of_the_emulator_is_a_no_go_naming_the_bias(tmp_path, capsys):
    params = FAST + 'driver_emulator:\n  ros__parameters:\n    torque_bias: [5.0]\n'
    code, lines, _ = _preflight(capsys, tmp_path / 'study', params)
    assert code == 1
    assert lines[-1] == 'preflight: NO-GO (force bias)'
    line = _line(lines, 'force bias')
    assert line.startswith('FAIL force bias: bias ') and '> max 10 N' in line
    robot = load_iiwa14()
    jacobian = flange_jacobian(robot, robot.create_data(), robot.q_start)
    expected = np.linalg.pinv(jacobian.T) @ np.full(robot.nv, 5.0)
    measured = newest_record(tmp_path / 'study')['force_bias']
    assert measured['magnitude'] == pytest.approx(np.linalg.norm(expected[:3]), abs=1.5)


def test_a_doubled_driver_period_is_a_no_go_naming_the_rate(tmp_path, capsys):
    params = FAST + '/**/driver_emulator:\n  ros__parameters:\n    period: 0.01\n'
    code, lines, _ = _preflight(capsys, tmp_path / 'study', params)
    assert code == 1
    assert lines[-1] == 'preflight: NO-GO (driver rate)'
    line = _line(lines, 'driver rate')
    assert line.startswith('FAIL driver rate: /joint_states ') and 'rate' in line.split(':', 1)[1]
    record = newest_record(tmp_path / 'study')
    for timing in record['checks'][1]['topics'].values():
        assert timing['rate_hz'] == pytest.approx(KUKA_HZ / 2, rel=0.1)


@pytest.mark.parametrize(('params', 'extra', 'names'), [
    ('preflight:\n  ros__parameters:\n    rate_tolerance: 5.0\n', (), 'preflight.rate_tolerance'),
    ('preflight:\n  ros__parameters:\n    min_cpus: 0\n', (), 'preflight.min_cpus'),
    ('preflight:\n  ros__parameters:\n    force_bias_max: fast\n', (), 'preflight.force_bias_max'),
    (None, ('--robot-driver', 'no_such_driver'), 'no_such_driver'),
])
def test_bad_thresholds_and_options_exit_2_with_one_line_and_write_nothing(
    tmp_path, capsys, params, extra, names
):
    out = tmp_path / 'study'
    code, lines, err = _preflight(capsys, out, params, *extra)
    assert code == 2
    assert lines == []
    assert len(err.strip().splitlines()) == 1 and names in err, err
    assert not out.exists()


def test_the_rate_check_takes_the_stamps_period_and_the_arrivals_rate():
    period = 0.005
    stamps = np.arange(200) * period
    stamps[100:] += period  # one cycle missed: one period twice as long
    arrivals = stamps + 0.001 * (np.arange(200) % 2)  # the transport's jitter, not the driver's
    timing = topic_timing(list(arrivals), list(stamps), period)
    assert timing['count'] == 200
    assert timing['rate_hz'] == pytest.approx(199 / (arrivals[-1] - arrivals[0]))
    assert timing['jitter_p99_s'] == pytest.approx(0.0, abs=1e-12)  # 1 of 199 is above p99
    good = rate_check({'/a': timing}, period, 0.1, 1.0)
    assert good.ok and good.line.startswith('PASS driver rate: /a 19')
    slow = rate_check({'/a': timing}, period / 2, 0.1, 1.0)
    assert not slow.ok and '(rate out of bounds)' in slow.line
    assert verdict([good, slow]) == 'preflight: NO-GO (driver rate)'
    assert json.loads(json.dumps(good.as_record()))['topics']['/a']['count'] == 200


def test_without_a_robot_its_checks_are_not_asked_and_a_window_without_a_screen_is_no_go(
    tmp_path, capsys, monkeypatch
):
    for name in ('DISPLAY', 'WAYLAND_DISPLAY'):
        monkeypatch.delenv(name, raising=False)
    code = main(['preflight', '--out', str(tmp_path / 'study'), '--display', 'windowed'])
    lines = capsys.readouterr().out.strip().splitlines()
    assert code == 1
    assert lines[-1] == 'preflight: NO-GO (display)'
    assert lines[0].startswith('safety limits (simulation)')
    for check in ('driver rate', 'force bias', 'start pose'):
        assert _line(lines, check) == (
            f'PASS {check}: not asked (no --robot-driver: the simulated arm)'
        )
    assert _line(lines, 'display').startswith('FAIL display: windowed: no display available')
