"""The ``hvroc`` command line, run as a real process."""

import json
import re
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest

import hvroc_ros
from hvroc_ros.io.paths import config_file
from test.core.reference import SUBJECT_N100, SUBJECT_TABLE

PAPER_YAML = config_file('subject_paper.yaml').read_text()


def hvroc(*args, check=True):
    result = subprocess.run(
        [sys.executable, '-m', 'hvroc_ros.cli', *args], capture_output=True, text=True, timeout=300
    )
    if check:
        assert result.returncode == 0, result.stderr
    return result


def test_version_is_the_packages_in_every_place_that_states_it():
    result = hvroc('--version')
    assert result.stdout == f'hvroc {hvroc_ros.__version__}\n'
    repo = Path(__file__).resolve().parents[1]
    assert ElementTree.parse(repo / 'package.xml').findtext('version') == hvroc_ros.__version__
    setup = re.search(r"version='([^']+)'", (repo / 'setup.py').read_text())
    assert setup is not None and setup.group(1) == hvroc_ros.__version__


@pytest.mark.parametrize(
    ('command', 'usage'),
    [
        ([sys.executable, '-m', 'hvroc_ros', 'questionnaire', '--help'], 'hvroc questionnaire'),
        ([str(Path(sys.executable).parent / 'hvroc_questionnaire'), '--help'],
         'hvroc questionnaire'),
    ],
    ids=['python -m hvroc_ros', 'hvroc_questionnaire'],
)
def test_the_module_entry_and_the_questionnaire_script_run_the_cli(command, usage):
    """``python -m hvroc_ros COMMAND`` and the participant's console script are ``hvroc``."""
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f'usage: {usage} ')


def test_simulate_json_contract():
    document = json.loads(hvroc('simulate', '--json', '-').stdout)
    assert document['dt'] == 0.01
    assert len(document['t']) == 100 and document['t'][-1] == pytest.approx(0.99)
    for block in ('mean', 'var'):
        assert set(document[block]) >= {'p', 'v', 'f'}
        assert all(len(values) == 100 for values in document[block].values())
    assert document['mean']['p'][-1] == pytest.approx(0.24 - SUBJECT_N100['end_error'], rel=1e-4)
    assert document['var']['p'][50] == pytest.approx(SUBJECT_N100['var_p_mid'], rel=1e-4)
    assert document['expected_cost'] == pytest.approx(float(SUBJECT_TABLE[100]['E_J']), abs=5e-7)
    assert document['iterations'] >= 2
    assert document['time_to_target'] == pytest.approx(0.97)


def test_simulate_horizon_and_summary(tmp_path):
    out = tmp_path / 'sim.json'
    hvroc('simulate', '--horizon', '150', '--json', str(out))
    document = json.loads(out.read_text())
    assert out.stat().st_mode & 0o777 == 0o600  # written through io/files, owner-only
    assert document['mean']['p'][-1] == pytest.approx(float(SUBJECT_TABLE[150]['E_pN']), abs=5e-5)
    summary = hvroc('simulate').stdout
    assert 'end mean p 0.2291 m' in summary and 'peak SD p 1.823 cm' in summary


@pytest.mark.parametrize(
    ('old', 'new', 'message'),
    [
        ('sigma: [1.8e-3,', 'sigma: [-1.8e-3,', 'noise.sigma[0]: standard deviation must be'),
        ('Q_N: [1.0, 0.253, 34.2, 0.0, 0.0]', 'Q_N: [1.0, 0.253]', 'cost.Q_N: expected 5 values'),
        ('horizon: 100', 'horizon: [100', 'malformed YAML at line'),
    ],
)
def test_bad_subject_file_gives_one_clear_line(tmp_path, old, new, message):
    path = tmp_path / 'subject.yaml'
    path.write_text(PAPER_YAML.replace(old, new, 1))
    result = hvroc('simulate', '--subject', str(path), check=False)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert lines[0].startswith('hvroc simulate: error: '), lines[0]


def test_missing_subject_file():
    result = hvroc('simulate', '--subject', '/nonexistent/subject.yaml', check=False)
    assert result.returncode == 2
    assert result.stderr == (
        'hvroc simulate: error: argument --subject: no such file: /nonexistent/subject.yaml\n'
    )


@pytest.fixture(scope='module')
def low_gains(tmp_path_factory):
    out = tmp_path_factory.mktemp('gains') / 'low.npz'
    result = hvroc(
        'synthesize', '--subject', str(config_file('subject_paper.yaml')),
        '--variability', 'low', '--out', str(out), '--seed', '1',
    )
    assert 'mid-variance ratio' in result.stdout and 'effort ratio' in result.stdout
    return out


def test_synthesize_then_simulate_with_gains(low_gains, tmp_path):
    assisted = json.loads(hvroc('simulate', '--gains', str(low_gains), '--json', '-').stdout)
    human = json.loads(hvroc('simulate', '--json', '-').stdout)
    assert assisted['condition'] == 'low'
    assert assisted['peak_var_p'] < human['peak_var_p']
    assert assisted['time_to_target'] < human['time_to_target']
    assert np.max(assisted['var']['p']) == pytest.approx(assisted['peak_var_p'])
    plot = tmp_path / 'fig.png'
    hvroc('simulate', '--gains', str(low_gains), '--plot', str(plot))
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_gains_for_another_subject_are_refused(low_gains, tmp_path):
    path = tmp_path / 'other.yaml'
    path.write_text(PAPER_YAML.replace('R: 3.43e-9', 'R: 5.0e-9'))
    result = hvroc('simulate', '--subject', str(path), '--gains', str(low_gains), check=False)
    assert result.returncode != 0
    assert 'gains were made for another subject model (subject hash' in result.stderr


def test_a_study_loads_the_waits_libraries_that_its_command_line_starts_without():
    # The identification and the synthesis load scipy.linalg and scipy.optimize on first use; a
    # study loads them before its human-only block, or the participant would wait for the
    # imports between the blocks.
    libraries = ('scipy.linalg', 'scipy.optimize', 'threadpoolctl')
    code = (
        'import sys\n'
        'import hvroc_ros.cli, hvroc_ros.study.procedure\n'
        'from hvroc_ros.offline import load_wait_libraries\n'
        f'libraries = {libraries!r}\n'
        'print(*[name in sys.modules for name in libraries])\n'
        'load_wait_libraries()\n'
        'print(*[name in sys.modules for name in libraries])\n'
    )
    printed = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                             check=True).stdout.splitlines()
    assert printed == ['False False False', 'True True True']
