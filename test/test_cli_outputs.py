"""Output paths of every writing subcommand are checked before any work.

Bad output paths end with exit code 2, one stderr line naming the option and the path, and no
new file. Each case runs ``python -m hvroc_ros.cli`` in a process forked from a driver that
imported the package once (test/cli_fork.py). The tests run as root, for whom chmod does not
make a folder read-only, so the "folder not writable" case uses /proc, where nobody can create
files.
"""

import itertools
import os
import stat
import subprocess
from pathlib import Path

import pytest

from hvroc_ros.cli import SUBCOMMANDS, build_parser
from hvroc_ros.commands._run import output_root
from hvroc_ros.io.paths import config_file
from test.cli_fork import REPO, run_case, start_driver

PAPER = str(config_file('subject_paper.yaml'))

# (subcommand, output option, FILE or DIR, the other arguments; {tmp} is the test's folder)
WRITERS = [
    ('simulate', '--json', 'file', []),
    ('simulate', '--plot', 'file', []),
    ('synthesize', '--out', 'file', ['--subject', PAPER, '--variability', 'low']),
    ('identify', '--out', 'file', ['no-such-bag']),
    ('identify', '--plot', 'file', ['no-such-bag', '--out', '{tmp}/subject.yaml']),
    ('analyze', '--out', 'dir', ['no-such-bag']),
    ('session', '--out', 'dir', ['--participant', 'P01', '--condition', 'human', '--sim-human']),
    ('study', '--out', 'dir', ['--participant', 'P01', '--sim-human']),
]

# case -> (path for a FILE option, path for a DIR option, what the line says); None: no such case
CASES = {
    'missing parent': ('{tmp}/nope/out', None, 'no such folder {tmp}/nope'),  # DIR: created
    'parent is a file': ('{tmp}/a_file/out', '{tmp}/a_file/out', '{tmp}/a_file is a file'),
    'target is a folder': ('{tmp}/a_folder', None, 'it is a folder'),
    'target is a file': (None, '{tmp}/a_file', 'it is a file, not a folder'),
    'folder not writable': ('/proc/hvroc-test', '/proc/hvroc-test/out', 'files in /proc'),
}


@pytest.fixture(scope='module')
def hvroc(tmp_path_factory):
    """Return a function running ``hvroc ARGS...`` as its own process; the logs live apart."""
    driver = start_driver()
    logs = tmp_path_factory.mktemp('cli_logs')
    cases = itertools.count()

    def run(*args: str) -> subprocess.CompletedProcess:
        code, out, err, _ = run_case(driver, list(args), REPO, logs / str(next(cases)))
        return subprocess.CompletedProcess(args, code, out, err)

    yield run
    driver.stdin.close()
    assert driver.wait(timeout=30) == 0


def tree(root: Path) -> set[tuple[str, int]]:
    return {(str(path.relative_to(root)), path.stat().st_mode) for path in root.rglob('*')}


def output_cases():
    for command, option, kind, others in WRITERS:
        for case, (file_path, dir_path, reason) in CASES.items():
            path = file_path if kind == 'file' else dir_path
            if path is not None:
                yield pytest.param(
                    command, option, others, path, reason, id=f'{command} {option} {case}'
                )


@pytest.mark.parametrize(('command', 'option', 'others', 'path', 'reason'), list(output_cases()))
def test_bad_output_path_is_refused_before_any_work(hvroc, tmp_path, command, option, others,
                                                    path, reason):
    (tmp_path / 'a_file').write_text('x')
    (tmp_path / 'a_folder').mkdir()
    before = tree(tmp_path)
    path, reason = path.format(tmp=tmp_path), reason.format(tmp=tmp_path)
    result = hvroc(command, *(word.format(tmp=tmp_path) for word in others), option, path)
    assert result.returncode == 2, result
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f'hvroc {command}: error: argument {option}: cannot write'), lines
    assert path in lines[0] and reason in lines[0], lines[0]
    assert result.stdout == ''
    assert tree(tmp_path) == before


def test_bad_input_after_the_root_check_leaves_no_folder(hvroc, tmp_path):
    out = tmp_path / 'new' / 'root'
    result = hvroc(
        'session', '--participant', 'P01', '--condition', 'low', '--sim-human', '--out', str(out)
    )
    assert result.returncode == 2, result
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith('hvroc session: error: '), result.stderr
    assert 'needs --gains' in lines[0]
    assert list(tmp_path.iterdir()) == []


def test_output_root_creates_private_parents_and_removes_them_on_failure(tmp_path):
    root = tmp_path / 'a' / 'b' / 'c'
    with pytest.raises(RuntimeError), output_root(root):
        assert all(stat.S_IMODE(os.stat(p).st_mode) == 0o700 for p in root.parents[:3])
        assert stat.S_IMODE(root.stat().st_mode) == 0o700
        raise RuntimeError('refused')
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RuntimeError), output_root(root):
        (root.parent / 'written').write_text('x')
        raise RuntimeError('failed late')
    assert not root.exists() and (root.parent / 'written').exists()


@pytest.mark.parametrize('command', ['session', 'study', 'analyze'])
def test_data_root_help_says_it_is_created_owner_only(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args([command, '--help'])
    assert exit_.value.code == 0
    assert 'owner-only (0700)' in ' '.join(capsys.readouterr().out.split())


@pytest.mark.parametrize('command', ['identify', 'analyze'])
def test_transition_starting_with_a_minus_as_the_readme_writes_it(tmp_path, command):
    args = build_parser().parse_args(
        [command, 'bag', '--transition', '-0.12:0.12', '--out', str(tmp_path / 'o')]
    )
    assert args.transition == (-0.12, 0.12)
    args = build_parser().parse_args(
        [command, 'bag', '--transition', '0.12:-0.12', '--out', str(tmp_path / 'o')]
    )
    assert args.transition == (0.12, -0.12)


def test_transition_starting_with_a_minus_through_the_entry_point(hvroc, tmp_path):
    result = hvroc('identify', str(tmp_path / 'no-bag'), '--transition', '-0.12:0.12',
                   '--out', str(tmp_path / 'subject.yaml'))
    assert result.returncode == 2
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith('hvroc identify: error: '), result.stderr
    assert 'no-bag' in lines[0] and 'expected one argument' not in lines[0]


@pytest.mark.parametrize('name', SUBCOMMANDS)
def test_every_table_entry_is_registered_under_its_name(name, capsys):
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args([name, '--help'])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.startswith(f'usage: hvroc {name} ')
