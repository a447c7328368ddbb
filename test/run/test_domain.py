"""Two sessions on one machine: refused on a shared domain, apart on domains of their own."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from test.run.test_session_e2e import read_bag

pytestmark = [pytest.mark.ros, pytest.mark.slow]
# The two sessions started together overlap for most of their length at any count; their
# bags are compared value for value with the references.
TOGETHER_TRIALS = 10


def session_command(participant, out, seed, trials):
    return [
        sys.executable, '-m', 'hvroc_ros.cli', 'session', '--participant', participant,
        '--condition', 'human', '--sim-human', '--no-robot', '--trials', str(trials),
        '--seed', str(seed), '--out', str(out),
    ]


def environment(domain):
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)
    if domain is not None:
        env['ROS_DOMAIN_ID'] = str(domain)
    return env


def run_alone(participant, out, seed, trials, domain=None):
    # The reference: the same session on the in-process transport, whose bags equal the DDS
    # graph's (test/run/test_inprocess.py), four times as fast.
    done = subprocess.run(
        [*session_command(participant, out, seed, trials), '--transport', 'inprocess'],
        env=environment(domain),
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    return decoded(out, participant)


def bag_dir(out, participant):
    return Path(out) / f'sub-{participant}' / 'ses-01' / 'run-01'


def decoded(out, participant):
    data = read_bag(bag_dir(out, participant))
    return {key: data[key] for key in ('state', 'human', 'automation', 'events')}


def run_record(out, participant):
    sidecar = Path(out) / f'sub-{participant}' / 'ses-01' / 'session.json'
    return json.loads(sidecar.read_text())['runs'][0]


def test_a_second_session_on_the_same_domain_is_refused_before_recording(tmp_path):
    domain = int(os.environ['ROS_DOMAIN_ID'])
    # 40 trials, 6,000 steps: the first is still stepping long after the second, started 1 s
    # after the first's bag, has been refused (a few domain probe periods).
    alone = run_alone('P01', tmp_path / 'alone', seed=3, trials=40, domain=domain)
    first = subprocess.Popen(
        session_command('P01', tmp_path / 'first', 3, 40), env=environment(domain),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    bag = bag_dir(tmp_path / 'first', 'P01')
    deadline = time.monotonic() + 60
    while not list(bag.glob('*.mcap')) and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)  # the first session's nodes are up
    second = subprocess.run(
        session_command('P02', tmp_path / 'second', 3, 60), env=environment(domain),
        capture_output=True, text=True, timeout=120, check=False,
    )
    out, err = first.communicate(timeout=300)
    assert first.returncode == 0, out + err
    assert second.returncode == 2, second.stdout + second.stderr
    (line,) = second.stderr.strip().splitlines()
    assert f'ROS_DOMAIN_ID={domain} is in use by another graph' in line
    assert "foreign node '" in line
    assert not (tmp_path / 'second').exists()
    assert decoded(tmp_path / 'first', 'P01') == alone
    assert run_record(tmp_path / 'first', 'P01')['ros_domain_id'] == str(domain)


def test_two_sessions_without_a_domain_take_one_each(tmp_path):
    alone = {
        'P01': run_alone('P01', tmp_path / 'alone', seed=4, trials=TOGETHER_TRIALS),
        'P02': run_alone('P02', tmp_path / 'alone', seed=5, trials=TOGETHER_TRIALS),
    }
    together = [
        subprocess.Popen(
            session_command(participant, tmp_path / 'together', seed, TOGETHER_TRIALS),
            env=environment(None), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        for participant, seed in (('P01', 4), ('P02', 5))
    ]
    for process in together:
        out, err = process.communicate(timeout=300)
        assert process.returncode == 0, out + err
    domains = {run_record(tmp_path / 'together', p)['ros_domain_id'] for p in alone}
    assert len(domains) == 2
    for participant, values in alone.items():
        assert decoded(tmp_path / 'together', participant) == values
