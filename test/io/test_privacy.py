"""Participant data is owner-only: a real session and a real study leave no group/other bits.

Both run the ``hvroc`` command as a process (every node over DDS, the bag, the logs, the
identified model, the gains, the questionnaires, the report) under the permissive umask 0o022,
so that the modes checked are the ones the package sets, not the ones the environment imposes.
"""

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow


@pytest.fixture
def permissive_umask():
    previous = os.umask(0o022)  # inherited by the command and every node it starts
    yield
    os.umask(previous)


def hvroc(*args, timeout):
    result = subprocess.run([sys.executable, '-m', 'hvroc_ros.cli', *map(str, args)],
                            capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, result.stdout + result.stderr


def offenders(root: Path) -> list[str]:
    """Every folder and file under ``root`` (itself included) with a group or other bit."""
    paths = [root, *root.rglob('*')]
    found = [
        f'{stat.S_IMODE(mode):04o} {path.relative_to(root.parent)}'
        for path in paths
        if (mode := path.lstat().st_mode) & 0o077 and not stat.S_ISLNK(mode)
    ]
    assert len(paths) > 5, paths  # the command wrote its tree
    return found


@pytest.mark.ros
def test_a_session_is_private(tmp_path, permissive_umask):
    out = tmp_path / 'data'
    hvroc('session', '--participant', 'P05', '--condition', 'human', '--sim-human',
          '--no-robot', '--trials', '2', '--out', out, timeout=300)
    assert offenders(out) == []


def test_a_study_is_private(finished_study):
    out, _ = finished_study  # run under a permissive umask
    root = out / 'sub-P03'
    assert (root / 'report' / 'sub-P03_report.html').is_file()
    assert offenders(out) == []
