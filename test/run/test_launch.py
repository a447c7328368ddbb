"""The launch file's plan against what the runner starts, for every mode."""

import itertools
from pathlib import Path

import pytest
import yaml

from hvroc_ros import graph
from hvroc_ros.cli import build_parser
from hvroc_ros.commands.session import spec_from_args as session_spec
from hvroc_ros.run.launch import ARGUMENTS, launch_plan, spec_from_arguments
from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionError, SessionSpec

MODES = [
    {'sim_human': sim, 'robot': robot, 'robot_driver': driver, 'display': display}
    for sim, robot, driver, display in itertools.product(
        ('true', 'false'), ('true', 'false'), ('', 'kuka_drivers'), ('', 'headless')
    )
    if driver == '' or (sim, robot) == ('false', 'true')
]


@pytest.mark.parametrize('values', MODES, ids=lambda v: '-'.join(f'{k}={x}' for k, x in v.items()))
def test_launch_plan_starts_the_runners_nodes(tmp_path, values):
    bag = tmp_path / 'run-01'
    plan = launch_plan({'bag': str(bag), 'lockstep': values['sim_human'], **values})
    spec = spec_from_arguments({'bag': str(bag), **values})
    assert [node.name for node in plan] == [node.name for node in graph.nodes(spec.mode)]
    params = yaml.safe_load(Path(f'{bag}_params.yaml').read_text())
    assert all(node.params_file == Path(f'{bag}_params.yaml') for node in plan)
    assert params['/**']['ros__parameters']['graph_nodes'] == [node.name for node in plan]
    for node in plan:  # every node's own block exists, except the recorder-less defaults
        assert f'/**/{node.name}' in params or node.name == 'display'


@pytest.mark.parametrize(
    'values, words',
    [
        ({}, 'bag:=DIR is required'),
        ({'bag': 'x', 'lockstep': 'maybe'}, "lockstep:='maybe'"),
        ({'bag': 'x', 'sim_human': 'true', 'robot_driver': 'kuka_drivers'}, 'drop --sim-human'),
        ({'bag': 'x', 'robot': 'false', 'robot_driver': 'kuka_drivers'},
         '--no-robot contradicts'),
        ({'bag': 'x', 'robot_driver': 'ur5'}, "unknown robot driver profile 'ur5'"),
        ({'bag': 'x', 'trials': 'ten'}, "trials:='ten'"),
        ({'bag': 'x', 'colour': 'red'}, "unknown launch arguments ['colour']"),
    ],
)
def test_launch_plan_refuses_bad_arguments_and_writes_nothing(tmp_path, values, words):
    if 'bag' in values:
        values = {**values, 'bag': str(tmp_path / values['bag'])}
    with pytest.raises(SessionError, match=words.replace('[', r'\[').replace(']', r'\]')):
        launch_plan(values)
    assert list(tmp_path.iterdir()) == []


def test_every_argument_has_a_default_and_a_description():
    assert all(isinstance(default, str) and text for default, text in ARGUMENTS.values())


@pytest.mark.parametrize('flags', [(), ('--sim-human',), ('--sim-human', '--realtime')])
def test_lockstep_defaults_as_in_hvroc_session(tmp_path, flags):
    # The launch file and `hvroc session` must start the same clock for the same choices.
    args = build_parser().parse_args(
        ['session', '--participant', 'P01', '--condition', 'human', '--out', str(tmp_path), *flags]
    )
    values = {'bag': str(tmp_path / 'run-01'), 'sim_human': str('--sim-human' in flags).lower()}
    if '--realtime' in flags:
        values['lockstep'] = 'false'
    assert spec_from_arguments(values).lockstep == session_spec(args).lockstep
    assert session_spec(args).lockstep == (flags == ('--sim-human',))


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize('robot', [True, False], ids=['robot', 'no-robot'])
def test_the_runner_starts_exactly_the_launch_plans_nodes(tmp_path, robot):
    result = run_session(
        SessionSpec('P01', 'human', tmp_path / 'out', trials=2, robot=robot, timeout_s=120)
    )
    assert result.ok, result.summary
    logs = Path(f'{result.session_dir / "run-01"}_logs')
    started = sorted(path.stem for path in logs.glob('*.log'))
    plan = launch_plan({
        'bag': str(tmp_path / 'plan' / 'run-01'), 'sim_human': 'true', 'lockstep': 'true',
        'robot': str(robot).lower(),
    })
    assert started == sorted(node.name for node in plan)
