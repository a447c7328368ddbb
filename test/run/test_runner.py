"""The run file, the spec checks and the `hvroc session` parser, without starting a graph."""

import argparse
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from hvroc_ros.commands.session import add_parser, configure_parser, run, spec_from_args
from hvroc_ros.io.gains_file import GainsFileError
from hvroc_ros.run.run_file import run_parameters
from hvroc_ros.run.runner import last_error, node_environment
from hvroc_ros.run.spec import SessionError, SessionSpec, check_spec, load_inputs
from test.display.xvfb import NO_X_SERVER, screen_env
from test.helpers import other_subject, paper_subject, write_test_gains

REPO = Path(__file__).resolve().parents[2]


def parse(*argv):
    return configure_parser(argparse.ArgumentParser()).parse_args(list(argv))


def test_parser_defaults_and_modes(tmp_path):
    args = parse(
        '--participant', 'P01', '--condition', 'human', '--sim-human', '--out', str(tmp_path)
    )
    spec = spec_from_args(args)
    assert spec.lockstep and spec.sim_human and spec.seed == 0 and spec.session == 1
    args = parse(
        '--participant',
        'P01',
        '--condition',
        'human',
        '--sim-human',
        '--realtime',
        '--out',
        str(tmp_path),
    )
    assert not spec_from_args(args).lockstep
    with pytest.raises(SystemExit):
        parse(
            '--participant',
            'P01',
            '--condition',
            'human',
            '--lockstep',
            '--realtime',
            '--out',
            str(tmp_path),
        )


def test_registers_on_the_hvroc_subparsers(tmp_path):
    parser = argparse.ArgumentParser(prog='hvroc')
    add_parser(parser.add_subparsers(dest='command'))
    args = parser.parse_args(
        ['session', '--participant', 'P01', '--condition', 'human', '--out', str(tmp_path)]
    )
    assert args.run is run


@pytest.mark.parametrize(
    'kwargs, match',
    [
        ({'condition': 'low'}, 'needs --gains'),
        ({'condition': 'human', 'gains': Path('x.npz')}, 'drop --gains'),
        ({'condition': 'human', 'sim_human': False}, '--lockstep needs --sim-human'),
        ({'condition': 'sideways'}, 'condition'),
    ],
)
def test_check_spec_refuses(tmp_path, kwargs, match):
    with pytest.raises(SessionError, match=match):
        check_spec(SessionSpec('P01', out=tmp_path, **{'condition': 'human', **kwargs}))


def test_check_spec_refuses_gains_of_another_subject(tmp_path):
    gains = write_test_gains(tmp_path / 'other.npz', subject=other_subject())
    with pytest.raises(GainsFileError, match='another subject'):
        check_spec(SessionSpec('P01', 'low', tmp_path, gains=gains))
    gains = write_test_gains(tmp_path / 'high.npz', variability='high')
    with pytest.raises(SessionError, match="variability 'high'"):
        check_spec(SessionSpec('P01', 'low', tmp_path, gains=gains))


def test_cli_exit_code_2_starts_nothing(tmp_path, capsys):
    gains = write_test_gains(tmp_path / 'other.npz', subject=other_subject())
    code = run(
        parse(
            '--participant',
            'P01',
            '--condition',
            'low',
            '--gains',
            str(gains),
            '--sim-human',
            '--out',
            str(tmp_path / 'out'),
        )
    )
    assert code == 2
    assert 'hvroc session: error:' in capsys.readouterr().err
    assert not (tmp_path / 'out').exists()


def test_run_parameters_take_the_model_from_the_subject(tmp_path):
    subject = paper_subject()
    spec = SessionSpec(
        'P01',
        'human',
        tmp_path,
        trials=12,
        seed=7,
        overrides={'task_scheduler': {'hold_time': 0.1}},
    )
    params = run_parameters(spec, load_inputs(spec), tmp_path / 'bag', tmp_path / 'r.json')
    shared = params['/**']['ros__parameters']
    sim = params['/**/mass_damper_sim']['ros__parameters']
    scheduler = params['/**/task_scheduler']['ros__parameters']
    assert shared == {
        'dt': subject.dt, 'seed': 7, 'condition': 'human',
        'graph_nodes': ['recorder', 'task_scheduler', 'hvroc_automation', 'sim_human', 'iiwa_sim',
                        'iiwa_admittance_bridge', 'mass_damper_sim'],
    }
    assert (sim['noise_p'], sim['noise_v']) == (subject.sigma[0], subject.sigma[1])
    # The recorder, the scheduler, the participant, the automation and, with the robot in the
    # loop (the default), the admittance bridge follow the state.
    assert sim['reset_at_trial_start'] and sim['lockstep'] and sim['min_subscribers'] == 5
    direct = run_parameters(
        replace(spec, robot=False), load_inputs(spec), tmp_path / 'bag', tmp_path / 'r.json'
    )
    assert direct['/**/mass_damper_sim']['ros__parameters']['min_subscribers'] == 4
    assert params['/**/sim_human']['ros__parameters']['wrench_topic'] == '/iiwa/ee_wrench_applied'
    assert '/iiwa/joint_states' in params['/**/recorder']['ros__parameters']['extra_topics']
    assert scheduler == {
        'trial_samples': subject.horizon,
        'min_subscribers': 4,
        'trials': 12,
        'hold_time': 0.1,
    }
    person_spec = SessionSpec('P01', 'human', tmp_path, sim_human=False, lockstep=False)
    person = run_parameters(
        person_spec,
        load_inputs(person_spec),
        tmp_path,
        tmp_path,
    )
    person_sim = person['/**/mass_damper_sim']['ros__parameters']
    assert (person_sim['noise_p'], person_sim['reset_at_trial_start']) == (0.0, False)


def test_discovery_range(tmp_path, monkeypatch):
    monkeypatch.delenv('HVROC_DISCOVERY_RANGE', raising=False)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    sim = SessionSpec('P01', 'human', tmp_path)
    # Localhost through the loopback-only Fast DDS profile: with LOCALHOST the rmw would add a
    # transport of its own on every interface (test/run/test_sockets.py).
    local = node_environment(sim)
    assert local['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert local['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds_loopback.xml')
    person = SessionSpec('P01', 'human', tmp_path, sim_human=False, lockstep=False)
    assert node_environment(person)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'  # inherited
    lab = SessionSpec('P01', 'human', tmp_path, discovery='subnet')
    assert node_environment(lab)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    monkeypatch.setenv('HVROC_DISCOVERY_RANGE', 'subnet')
    assert node_environment(sim)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'


def test_a_node_that_fails_while_it_is_built_is_named_by_its_exception(tmp_path):
    # A windowed display without a screen to reach fails in its constructor, before it can log.
    env = screen_env(NO_X_SERVER, PYTHONPATH=str(REPO))
    log = tmp_path / 'display.log'
    with log.open('w') as out:
        code = subprocess.run(
            [sys.executable, '-m', 'hvroc_ros.display.node', '--ros-args', '-p',
             'mode:=windowed'], env=env, stdout=out, stderr=subprocess.STDOUT, timeout=120,
        ).returncode
    assert code == 1
    assert last_error(log).startswith(
        "hvroc_ros.display.render.RenderError: no display available for a window: SDL gave its "
        "'offscreen' video driver"
    )
    log.write_text(log.read_text() + '[ERROR] [1.0] [display]: a later logged error\n')
    assert last_error(log) == 'a later logged error'
