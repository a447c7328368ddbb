"""Recorded sessions through analysis, identification and synthesis, end to end.

Sessions run as real `hvroc session` processes, lockstep and seeded, on the in-process
transport (its bags equal the DDS graph's, test/run/test_inprocess.py); bags are read back
independently with mcap_ros2 for the reference values.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap_ros2.reader import read_ros2_messages

from hvroc_ros.core.human import solve_human
from hvroc_ros.io.gains_file import load_gains
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import load_subject
from test.shared_study import HUMAN_TRIALS

pytestmark = pytest.mark.slow
PAPER = config_file('subject_paper.yaml')


def hvroc(*args, check=True):
    result = subprocess.run(
        [sys.executable, '-m', 'hvroc_ros.cli', *map(str, args)],
        capture_output=True, text=True, timeout=600,
    )
    if check:
        assert result.returncode == 0, result.stdout + result.stderr
    return result


def session(out, condition, trials, seed, *extra):
    # The direct force path: these tests are about the bags, not the robot chain.
    hvroc('session', '--participant', 'P01', '--condition', condition, '--sim-human',
          '--no-robot', '--trials', trials, '--seed', seed, '--out', out,
          '--transport', 'inprocess', *extra)
    return sorted(Path(out).glob('sub-P01/ses-*/run-*[0-9]'))[-1]


@pytest.fixture(scope='module')
def human_bag(tmp_path_factory):
    return session(tmp_path_factory.mktemp('human'), 'human', 80, 11)


def _trials_from_bag(bag):
    """Independent segmentation: mcap_ros2 decoding, stamps, announce events."""
    (mcap,) = bag.glob('*.mcap')
    states, trials = {}, {}
    for message in read_ros2_messages(str(mcap)):
        topic, msg = message.channel.topic, message.ros_msg
        if topic == '/hvroc/state':
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            states[stamp] = msg.position[0]
        elif topic == '/hvroc/task/events':
            event = json.loads(msg.data)
            if event['phase'] == 'announce' and event['start'] < 0 < event['target']:
                trials[event['trial']] = event
    rows = []
    for event in trials.values():
        dt_ns = round(event['dt'] * 1e9)
        p = np.array([states[event['due_ns'] + t * dt_ns] for t in range(event['samples'])])
        rows.append(p - p[0])
    return np.array(rows)


def test_analyze_equals_an_independent_reading_and_agrees_with_the_core(human_bag, tmp_path):
    out = tmp_path / 'analysis'
    result = hvroc('analyze', human_bag, '--out', out, '--subject', PAPER)
    assert 'human -0.12->+0.12 m: 40 trials' in result.stdout
    metrics = json.loads((out / 'metrics.json').read_text())['conditions']['human']
    forward = metrics['-0.12->+0.12']
    reference = _trials_from_bag(human_bag)
    np.testing.assert_allclose(forward['mean_p'], reference.mean(axis=0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(forward['var_p'], reference.var(axis=0, ddof=1), rtol=1e-10)
    assert forward['peak_var_p'] == pytest.approx(reference.var(axis=0, ddof=1).max())
    # Against the exact moments of the simulated human: 40 trials.
    exact = solve_human(load_subject(PAPER).subject).moments
    se = np.sqrt(exact.cov[1:, 0, 0] / 40)
    assert np.max(np.abs(np.array(forward['mean_p'][1:]) - exact.mean[1:, 0]) / se) < 4.5
    ratio = np.array(forward['var_p'][1:]) / exact.cov[1:, 0, 0]
    assert 0.7 < ratio.mean() < 1.3
    for name in ('fig2a_human_-0.12-+0.12.png', 'fig2a_human_+0.12--0.12.png'):
        assert (out / name).read_bytes()[:4] == b'\x89PNG'


def test_identify_synthesize_and_assisted_session(finished_study, tmp_path):
    # The shared study (test/shared_study.py) identified its participant from its human-only
    # bag and synthesised both gains with the functions `hvroc identify` and `hvroc synthesize`
    # call (hvroc_ros.offline); those commands' own runs: test_window_pilot.py (identify) and
    # the test below (synthesize). Here: what they wrote, and an assisted session on it.
    out, printed = finished_study
    analysed = HUMAN_TRIALS // 2  # every other trial is the -0.12 -> +0.12 m reach
    assert (f'identifying from {analysed} human-only trials -0.12 -> +0.12 m, N = 100'
            in printed)
    assert 'outer 1 cost' in printed and 'trajectory' in printed
    model = out / 'sub-P03' / 'model'
    subject_path = model / 'subject_identified.yaml'
    document = yaml.safe_load(subject_path.read_text())
    info = document['identification']
    assert info['trials'] == analysed and info['transition'] == [-0.12, 0.12]
    assert len(info['bags']) == 1 and all(len(h) == 64 for h in info['bags'].values())
    # Within 1.5 times the data mean's own standard error (RMS over the reach), which for 20
    # trials of the simulated (paper) subject is 3.1 mm.
    true_var = solve_human(load_subject(PAPER).subject).moments.cov[:, 0, 0]
    assert info['mean_rmse']['p'] < 1.5 * np.sqrt(np.mean(true_var / analysed))
    assert subject_path.with_suffix('.png').is_file()
    identified = load_subject(subject_path).subject
    for variability in ('high', 'low'):
        gains = load_gains(model / f'gains_{variability}.npz', identified)
        assert gains.metadata['variability'] == variability
    bag = session(tmp_path / 'assisted', 'low', 12, 5, '--gains', model / 'gains_low.npz',
                  '--subject', subject_path)
    counts = {}
    for message in read_ros2_messages(str(next(bag.glob('*.mcap')))):
        counts[message.channel.topic] = counts.get(message.channel.topic, 0) + 1
        if message.channel.topic == '/hvroc/automation/wrench':
            counts.setdefault('nonzero', 0)
            counts['nonzero'] += message.ros_msg.wrench.force.x != 0.0
    assert counts['nonzero'] > 100, 'the synthesised automation must act in the session'


def test_identify_refuses_bags_without_human_only_trials(tmp_path):
    gains = tmp_path / 'low.npz'
    hvroc('synthesize', '--subject', PAPER, '--variability', 'low', '--out', gains)
    assert load_gains(gains, load_subject(PAPER).subject).metadata['variability'] == 'low'
    bag = session(tmp_path / 'assisted', 'low', 12, 2, '--gains', gains)
    out = tmp_path / 'subject.yaml'
    result = hvroc('identify', bag, '--out', out, check=False)
    assert result.returncode == 2
    assert 'no complete trials of condition human' in result.stderr
    assert not out.exists()


def test_identify_refuses_too_few_trials_and_another_dt(tmp_path):
    bag = session(tmp_path / 'short', 'human', 8, 2)
    out = tmp_path / 'subject.yaml'
    result = hvroc('identify', bag, '--out', out, check=False)
    assert result.returncode == 2 and 'at least 5 trials, got 4' in result.stderr
    fast = tmp_path / 'fast.yaml'
    fast.write_text(PAPER.read_text().replace('dt: 0.01 ', 'dt: 0.005 '))
    result = hvroc('identify', bag, '--out', out, '--start', fast, check=False)
    assert result.returncode == 2
    assert 'sampled at dt = 0.01 s but the start model at 0.005 s' in result.stderr
    assert not out.exists()
