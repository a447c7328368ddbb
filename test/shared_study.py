"""One simulated study shared by the test modules that read a finished study.

Identification and synthesis take most of a study's time, so the checkpoint, privacy and
end-to-end tests read one study (run once per test session, on the in-process transport, under
a permissive umask so that privacy is the package's doing) instead of running three. A test that
changes it works on a copy.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

PARTICIPANT = 'P03'  # odd: high, then low
# 40 reaches (20 analysed) identify faster than 12: the fit of a few noisy reaches wanders.
HUMAN_TRIALS, ASSISTED_TRIALS, SEED = 40, 6, 2
OPTIONS = ('--sim-human', '--trials', str(HUMAN_TRIALS), '--assisted-trials',
           str(ASSISTED_TRIALS), '--seed', str(SEED), '--transport', 'inprocess')


def study(out: Path, *extra: str) -> subprocess.CompletedProcess:
    """Run (or resume) the shared study's command in ``out``."""
    return subprocess.run(
        [sys.executable, '-m', 'hvroc_ros.cli', 'study', '--participant', PARTICIPANT,
         '--out', str(out), *OPTIONS, *extra],
        capture_output=True, text=True, timeout=900,
    )


@pytest.fixture(scope='session')
def finished_study(tmp_path_factory) -> tuple[Path, str]:
    """Return the study root of a finished study and what its command printed."""
    out = tmp_path_factory.mktemp('shared_study') / 'data'
    previous = os.umask(0o022)  # inherited by the command and every node it starts
    try:
        result = study(out)
    finally:
        os.umask(previous)
    assert result.returncode == 0, result.stdout + result.stderr
    return out, result.stdout
