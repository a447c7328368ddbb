"""``--params-file``: a lab's ROS 2 parameter file, checked against the nodes' tables, recorded.

Bad files are refused by ``hvroc session`` and ``hvroc study`` with exit code 2 and one line
that names the file and the parameter, before any folder is made; a good one reaches the nodes
(their own start-up log says the value they declared) and ``session.json``.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from hvroc_ros.io.session_layout import run_paths
from hvroc_ros.run.params_file import ParamsFileError, load_params_file
from hvroc_ros.run.run_file import PERSON_STARTUP_TIMEOUT_S, run_parameters
from hvroc_ros.run.spec import SessionSpec, load_inputs
from hvroc_ros.study.procedure import STATE_FILE, Study, StudyError, StudySpec
from test.cli_fork import REPO, run_case, start_driver


def _write(path: Path, document: object) -> Path:
    path.write_text(document if isinstance(document, str) else yaml.safe_dump(document))
    return path


def _block(node: str, **values: object) -> dict:
    return {f'/**/{node}': {'ros__parameters': values}}


GOOD = {
    **_block('mass_damper_sim', input_timeout=1, max_automation_force=80.0),
    'driver_emulator': {'ros__parameters': {'torque_bias': [5, 5, 5, 5, 5, 5, 5]}},
    '/**': {'ros__parameters': {'startup_timeout': 30.0}},
}


def test_a_good_file_is_read_per_node_with_shared_values_and_doubles_as_declared(tmp_path):
    loaded = load_params_file(_write(tmp_path / 'lab.yaml', GOOD))
    assert loaded['mass_damper_sim'] == {
        'startup_timeout': 30.0, 'input_timeout': 1.0, 'max_automation_force': 80.0,
    }
    assert type(loaded['mass_damper_sim']['input_timeout']) is float  # an integer in the YAML
    assert loaded['driver_emulator']['torque_bias'] == [5.0] * 7
    # /** goes to every node that declares the parameter, and to no other.
    declaring = {'mass_damper_sim', 'sim_human', 'hvroc_automation', 'task_scheduler',
                 'iiwa_sim', 'iiwa_admittance_bridge', 'driver_emulator'}
    assert {node for node, values in loaded.items() if 'startup_timeout' in values} == declaring
    assert 'recorder' not in loaded and 'display' not in loaded


def test_a_node_value_wins_over_the_shared_one(tmp_path):
    document = {**_block('sim_human', startup_timeout=5.0),
                '/**': {'ros__parameters': {'startup_timeout': 30.0}}}
    loaded = load_params_file(_write(tmp_path / 'lab.yaml', document))
    assert loaded['sim_human']['startup_timeout'] == 5.0
    assert loaded['task_scheduler']['startup_timeout'] == 30.0


# (case, file content, what the one line must name besides the file, the problem's words)
BAD = [
    ('missing', None, '', 'no such parameter file'),
    ('not YAML', '/**/mass_damper_sim: [\n', '', 'not YAML (line 2'),
    ('not a mapping', '- mass_damper_sim\n', '', 'expected a mapping of node names'),
    ('no ros__parameters', {'/**/mass_damper_sim': {'max_speed': 1.0}}, '/**/mass_damper_sim',
     'expected {ros__parameters'),
    ('unknown node', _block('mass_damper', max_speed=1.0), "'mass_damper'", 'unknown node'),
    ('unknown parameter', _block('mass_damper_sim', max_sped=1.0),
     'mass_damper_sim.max_sped', 'unknown parameter'),
    ('unknown shared parameter', {'/**': {'ros__parameters': {'nope': 1}}}, '/**.nope',
     'no node declares'),
    ('wrong type', _block('mass_damper_sim', max_speed='fast'), 'mass_damper_sim.max_speed',
     'expected a number, got a string'),
    ('boolean for a number', _block('task_scheduler', trials=True), 'task_scheduler.trials',
     'expected an integer, got a boolean'),
    ('double for an integer', _block('task_scheduler', trials=12.5), 'task_scheduler.trials',
     'expected an integer, got a number'),
    ('out of range', _block('mass_damper_sim', max_automation_force=1e6),
     'mass_damper_sim.max_automation_force', 'outside its range 1.0 .. 10000.0'),
    ('shared out of range', {'/**': {'ros__parameters': {'startup_timeout': 0.0}}},
     '/**.startup_timeout', 'outside its range'),
    ('not a choice', _block('task_scheduler', sequence_mode='random'),
     'task_scheduler.sequence_mode', 'expected one of alternate, paper, explicit'),
    ('list of the wrong items', _block('driver_emulator', torque_bias=['a']),
     'driver_emulator.torque_bias', 'expected a list of numbers'),
]


@pytest.fixture(scope='module')
def bad_files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp('bad_params')
    files = {}
    for case, content, _, _ in BAD:
        path = folder / f'{case.replace(" ", "_")}.yaml'
        if content is not None:
            _write(path, content)
        files[case] = path
    return files


@pytest.mark.parametrize(('case', 'names', 'problem'), [(c, n, p) for c, _, n, p in BAD])
def test_a_bad_file_is_refused_with_one_line_naming_it(bad_files, case, names, problem):
    with pytest.raises(ParamsFileError) as error:
        load_params_file(bad_files[case])
    message = str(error.value)
    assert '\n' not in message
    assert message.startswith(f'{bad_files[case]}: ') and names in message and problem in message


@pytest.fixture(scope='module')
def driver():
    process = start_driver()
    yield process
    process.stdin.close()
    process.wait(timeout=30)


SESSION = ('session', '--participant', 'P01', '--condition', 'human', '--sim-human',
           '--trials', '2', '--transport', 'inprocess')
STUDY = ('study', '--participant', 'P01', '--sim-human', '--transport', 'inprocess')


@pytest.mark.parametrize('command', [SESSION, STUDY], ids=['session', 'study'])
@pytest.mark.parametrize(('case', 'names', 'problem'), [(c, n, p) for c, _, n, p in BAD])
def test_session_and_study_refuse_a_bad_file_before_anything_is_written(
    driver, bad_files, tmp_path, command, case, names, problem
):
    out = tmp_path / 'data'
    code, stdout, stderr, _ = run_case(
        driver, [*command, '--out', str(out), '--params-file', str(bad_files[case])], REPO,
        tmp_path / 'logs',
    )
    lines = stderr.splitlines()
    assert code == 2 and stdout == '', (code, stderr)
    assert len(lines) == 1 and lines[0].startswith(f'hvroc {command[0]}: error: '), stderr
    assert str(bad_files[case]) in lines[0] and names in lines[0] and problem in lines[0]
    assert not out.exists()


@pytest.mark.parametrize('command', [SESSION, STUDY], ids=['session', 'study'])
def test_a_file_may_not_set_what_the_session_sets_itself(driver, tmp_path, command):
    # The plant comes from the subject file, which the automation's gains were made for.
    lab = _write(tmp_path / 'lab.yaml', _block('mass_damper_sim', mass=20.0))
    out = tmp_path / 'data'
    code, stdout, stderr, _ = run_case(
        driver, [*command, '--out', str(out), '--params-file', str(lab)], REPO, tmp_path / 'logs'
    )
    lines = stderr.splitlines()
    assert code == 2 and stdout == '' and len(lines) == 1, (code, stderr)
    assert f'{lab}: mass_damper_sim.mass: set by the session itself (to 50.0' in lines[0]
    assert not out.exists()


def test_a_good_file_reaches_the_nodes_the_run_file_and_session_json(tmp_path):
    lab = _write(tmp_path / 'lab.yaml', {
        **_block('task_scheduler', hold_time=0.4),
        **_block('mass_damper_sim', lockstep_timeout=3),
        **_block('display', rate_hz=30.0),  # a node this session does not start: left out
    })
    out = tmp_path / 'data'
    result = subprocess.run(
        [sys.executable, '-m', 'hvroc_ros.cli', *SESSION, '--out', str(out), '--quiet',
         '--params-file', str(lab)],
        capture_output=True, text=True, timeout=120, cwd=REPO,
    )
    assert result.returncode == 0, result.stderr
    session_dir = out / 'sub-P01' / 'ses-01'
    paths = run_paths(session_dir, 1)
    run_file = yaml.safe_load(paths.params.read_text())
    scheduler = run_file['/**/task_scheduler']['ros__parameters']
    assert scheduler['hold_time'] == 0.4 and scheduler['trials'] == 2  # the option's, kept
    assert run_file['/**/mass_damper_sim']['ros__parameters']['lockstep_timeout'] == 3.0
    assert '/**/display' not in run_file
    # The nodes declared the file's values (each logs its parameters at start-up).
    log = (paths.logs / 'inprocess.log').read_text()
    assert 'hold_time = 0.4  (' in log and 'lockstep_timeout = 3.0  (' in log
    run = json.loads((session_dir / 'session.json').read_text())['runs'][0]
    assert run['params_file'] == {'path': str(lab.resolve()), 'content': lab.read_text()}
    assert run['safety_limits']['profile'] == 'simulation'


def test_a_study_records_its_file_and_keeps_it_for_the_blocks_that_used_it(tmp_path):
    lab = _write(tmp_path / 'lab.yaml', _block('task_scheduler', hold_time=0.4))
    other = _write(tmp_path / 'other.yaml', _block('task_scheduler', hold_time=0.3))
    study = Study(StudySpec(participant='P07', out=tmp_path, params_file=lab), report=print)
    assert study.spec.block_spec('human').params_file == lab
    path = study.root / STATE_FILE
    state = json.loads(path.read_text())
    assert state['settings']['params_file'] == str(lab)
    state['steps']['human_block'] = {'done': True}
    path.write_text(json.dumps(state))
    with pytest.raises(StudyError, match='was started with other settings'):
        Study(StudySpec(participant='P07', out=tmp_path, params_file=other), report=print)


def test_a_shared_value_gives_way_where_the_session_sets_one_node_but_never_for_all(tmp_path):
    def sim_and_scheduler(document: dict) -> tuple[dict, dict]:
        lab = _write(tmp_path / 'lab.yaml', document)
        # A person at the screen: the session gives the sim time to read the instructions.
        spec = SessionSpec('P01', 'human', tmp_path, sim_human=False, lockstep=False,
                           display='headless', params_file=lab)
        run_file = run_parameters(spec, load_inputs(spec), tmp_path / 'bag', tmp_path / 'r')
        return tuple(run_file[f'/**/{node}']['ros__parameters']
                     for node in ('mass_damper_sim', 'task_scheduler'))

    sim, scheduler = sim_and_scheduler({'/**': {'ros__parameters': {'startup_timeout': 30.0}}})
    assert sim['startup_timeout'] == PERSON_STARTUP_TIMEOUT_S
    assert scheduler['startup_timeout'] == 30.0
    with pytest.raises(ParamsFileError, match=r'mass_damper_sim\.startup_timeout: set by the '):
        sim_and_scheduler(_block('mass_damper_sim', startup_timeout=30.0))
    with pytest.raises(ParamsFileError, match=r'lab\.yaml: /\*\*\.seed: set by the session'):
        sim_and_scheduler({'/**': {'ros__parameters': {'seed': 4}}})
    with pytest.raises(ParamsFileError, match=r'lab\.yaml: mass_damper_sim\.seed: set by the '):
        sim_and_scheduler(_block('mass_damper_sim', seed=4))
