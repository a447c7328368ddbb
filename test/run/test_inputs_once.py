"""A session reads its subject file once: checked, then handed to every node by the run file.

Counted with ``strace -f -e trace=openat`` over the whole session, every process included (the
command and the in-process graph it starts). A second read would let a file edited during a
run give the check and the nodes different models.
"""

import shutil
import subprocess
import sys

import pytest

from hvroc_ros.io.paths import config_file


def opens_of(path, trace) -> list[str]:
    return [
        line
        for line in trace.read_text().splitlines()
        if str(path) in line and 'ENOENT' not in line
    ]


@pytest.mark.parametrize('transport', ['inprocess', 'dds'])
def test_a_session_opens_the_subject_file_once(tmp_path, transport):
    assert shutil.which('strace'), 'this test needs strace (apt-get install strace)'
    subject = tmp_path / 'subject.yaml'
    shutil.copy(config_file('subject_paper.yaml'), subject)
    trace = tmp_path / 'openat.trace'
    command = [
        'strace',
        '-f',
        '-qq',
        '-e',
        'trace=openat',
        '-o',
        str(trace),
        sys.executable,
        '-m',
        'hvroc_ros',
        'session',
        '--participant',
        'P01',
        '--condition',
        'human',
        '--sim-human',
        '--no-robot',
        '--subject',
        str(subject),
        '--trials',
        '2',
        '--transport',
        transport,
        '--out',
        str(tmp_path / 'out'),
        '--quiet',
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert '2/2 trials recorded' in done.stdout
    opens = opens_of(subject, trace)
    assert len(opens) == 1, opens
    # The trace followed the node processes: they read the run file, so the count is not low
    # for want of seeing them.
    lines = trace.read_text().splitlines()
    command_pid = lines[0].split()[0]
    readers = {
        line.split()[0]
        for line in lines
        if '_params.yaml' in line and 'O_RDONLY' in line and 'ENOENT' not in line
    }
    assert readers - {command_pid}, 'no node process was traced'
