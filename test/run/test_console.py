"""The operator console: the live panel in a real terminal (tmux), plain lines, --quiet.

Every session here is a real ``hvroc session`` process; the totals the console ends with are
checked against the bag read back independently (``mcap``'s reader and :func:`bag_info`).
"""

import io
import itertools
import json
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from hvroc_ros import graph
from hvroc_ros.core.isoc import IdentificationSettings
from hvroc_ros.io.bag import bag_info
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.session_layout import run_paths
from hvroc_ros.offline import (
    identification_steps,
    identify_from_bags,
    synthesis_steps,
    synthesize_to_file,
)
from hvroc_ros.run.console import PLAIN_PERIOD_S, OperatorConsole
from hvroc_ros.run.run_file import status_path

PANE = (120, 40)  # columns, rows of the tmux window: the panel is drawn for this width
TRIALS = 100  # in-process lockstep: 15,000 steps, a few seconds, so several panel updates
SUMMARY = re.compile(
    r'^hvroc session: sub-P01/ses-01/run-01 human (lockstep in-process|realtime): '
    r'(ok|finished with errors), '
    r'(\d+)/(\d+) trials recorded .* ([\d,]+) messages in (\S+), (\d+) errors logged'
    # A loaded machine's realtime loop may miss deadlines or let an input go stale; not the
    # console's concern, but its error count must then be the summary's.
    r'( \(.*\))?(, timing warning: .*)?$'
)
TRIAL = re.compile(r'trial (\d+) of (\d+)')
RECORDER = re.compile(r'recorder\s+([\d,]+) messages')


def session_args(out: Path, trials: int, *extra: str) -> list[str]:
    return [
        sys.executable, '-m', 'hvroc_ros.cli', 'session', '--participant', 'P01',
        '--condition', 'human', '--sim-human', '--no-robot', '--trials', str(trials),
        '--out', str(out), *extra,
    ]


def mcap_totals(bag: Path) -> tuple[int, int]:
    """Count the bag's messages and their bytes with the mcap library (not the package's code)."""
    count = size = 0
    for path in bag.glob('*.mcap'):
        with path.open('rb') as stream:
            for _, _, message in make_reader(stream).iter_messages():
                count += 1
                size += len(message.data)
    return count, size


def recorder_status(out: Path) -> dict:
    report = run_paths(out / 'sub-P01' / 'ses-01', 1).report
    return json.loads(status_path(report, graph.RECORDER).read_text())


class Tmux:
    """A tmux server of the test's own (its own socket), killed at the end."""

    def __init__(self, name: str) -> None:
        self.socket = name

    def __call__(self, *args: str) -> str:
        return subprocess.run(
            ['tmux', '-L', self.socket, *args], capture_output=True, text=True, check=True,
            timeout=10,
        ).stdout

    def kill(self) -> None:
        subprocess.run(['tmux', '-L', self.socket, 'kill-server'], capture_output=True)


@pytest.fixture
def tmux():
    if shutil.which('tmux') is None:
        pytest.skip('tmux is not installed (.ci/run installs it with apt-get)')
    server = Tmux(f'hvroc-console-{time.monotonic_ns()}')
    yield server
    server.kill()


def test_the_live_panel_moves_and_ends_at_the_bags_totals(tmux, tmp_path):
    out = tmp_path / 'data'
    command = shlex.join(session_args(out, TRIALS, '--transport', 'inprocess'))
    # The pane stays after the command so that its last screen can be read.
    tmux('new-session', '-d', '-s', 'console', '-x', str(PANE[0]), '-y', str(PANE[1]),
         f'{command}; echo CONSOLE-EXIT $?; sleep 600')
    captures, deadline = [], time.monotonic() + 120
    while time.monotonic() < deadline:
        pane = tmux('capture-pane', '-p', '-J', '-t', 'console')
        captures.append(pane)
        if 'CONSOLE-EXIT' in pane:
            break
        time.sleep(0.1)
    final = captures[-1]
    assert 'CONSOLE-EXIT 0' in final, final
    trials = [(int(m[1]), int(m[2])) for pane in captures for m in [TRIAL.search(pane)] if m]
    assert {n for _, n in trials} == {TRIALS}
    ks = [k for k, _ in trials]
    assert ks == sorted(ks), 'trial k never goes back'
    moving = sorted({k for k in ks if 0 < k < TRIALS})
    assert len(moving) >= 2, f'the panel showed too few intermediate trials: {moving}'
    assert ks[-1] == TRIALS
    counts = [int(m[1].replace(',', '')) for pane in captures for m in [RECORDER.search(pane)]
              if m]
    assert counts == sorted(counts) and len(set(counts)) >= 3, 'the message count moves'
    summary = next(line for line in final.splitlines() if SUMMARY.match(line))
    match = SUMMARY.match(summary)
    assert match.group(1, 2, 3, 4) == ('lockstep in-process', 'ok', str(TRIALS), str(TRIALS))
    bag = Path(match[6])
    recorded, recorded_bytes = mcap_totals(bag)
    assert counts[-1] == recorded == bag_info(bag).message_count
    assert int(match[5].replace(',', '')) == recorded and match[7] == '0'
    assert recorder_status(out) == {'messages': recorded, 'bytes': recorded_bytes,
                                    'closed': True}
    panel = final[: final.index(summary)]
    assert f'{recorded:,} messages' in panel and '(bag closed)' in panel
    for figure in ('participant  P01', 'block ses-01/run-01', 'condition human', 'steps/s',
                   'round trip human', '0   safety events 0', '100%'):
        assert figure in panel, figure


def test_a_pipe_gets_plain_lines_at_most_every_few_seconds(tmp_path):
    """Realtime over DDS, stdout a pipe: plain lines PLAIN_PERIOD_S apart on standard error, the
    summary alone on standard output."""
    out = tmp_path / 'data'
    started = time.monotonic()
    process = subprocess.Popen(
        session_args(out, 3, '--realtime'), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True,
    )
    plain = [(time.monotonic(), line.rstrip('\n')) for line in process.stderr
             if line.startswith('hvroc session: P01 ')]
    summary = process.stdout.read().rstrip('\n')
    lines = [*plain, (time.monotonic(), summary)]
    match = SUMMARY.match(summary)
    assert match, lines
    assert process.wait(timeout=120) == (0 if match[2] == 'ok' else 1), lines
    assert all(text.startswith('hvroc session: P01 ses-01/run-01 human realtime: trial ')
               for _, text in plain)
    assert len(plain) >= 2, 'an intermediate line and the final one (the session runs > 5 s)'
    # The final plain line comes when the run ends; the ones before it are PLAIN_PERIOD_S apart
    # (as this process reads them: a late read of one line shortens the next gap, hence 0.6).
    gaps = [b - a for (a, _), (b, _) in itertools.pairwise(plain[:-1])]
    assert all(gap > 0.6 * PLAIN_PERIOD_S for gap in gaps), gaps
    assert len(plain) <= (lines[-1][0] - started) / PLAIN_PERIOD_S + 2
    last = plain[-1][1]
    recorded, _ = mcap_totals(Path(match[6]))
    assert 'trial 3 of 3 (100%' in last and f'recorder {recorded:,} messages' in last
    assert 'input age human' in last and f', {match[7]} errors, ' in last, (last, summary)
    report = json.loads(run_paths(out / 'sub-P01' / 'ses-01', 1).report.read_text())
    assert f'p99 period {report["timing"]["period_p99_ms"]:.2f} ms' in last, 'the whole run\'s'


def test_quiet_prints_only_the_summary_and_the_progress_reaches_the_end(tmp_path):
    out = tmp_path / 'data'
    done = subprocess.run(
        session_args(out, 12, '--transport', 'inprocess', '--quiet'), capture_output=True,
        text=True, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == 1 and SUMMARY.match(lines[0])[2] == 'ok', lines
    bag = Path(SUMMARY.match(lines[0])[6])

    # Identification's progress: a real (short) fit of this bag, on a plain console.
    stream = io.StringIO()
    console = OperatorConsole('plain', stream)
    settings = IdentificationSettings(max_outer=1, global_points=2, local_iterations=2)
    told = []
    total = identification_steps(settings)
    with console.task('identification', total) as advance:
        identify_from_bags([bag], tmp_path / 'subject.yaml', settings=settings, horizon=30,
                           report=lambda _: None, progress=lambda n: (told.append(n), advance(n)))
    assert told == [1, 2, 3] and total == 3
    assert stream.getvalue().splitlines()[-1] == 'identification: 3 of 3 steps, done'

    # Synthesis's progress, in a live bar (a terminal's output, written to a string).
    stream = io.StringIO()
    overrides = {'maxiter': 2, 'popsize': 2}
    told = []
    with OperatorConsole('live', stream).task(
        'synthesis high', synthesis_steps('high', overrides=overrides)
    ) as advance:
        synthesize_to_file(config_file('subject_paper.yaml'), 'high', tmp_path / 'gains.npz',
                           overrides=overrides, progress=lambda n: (told.append(n), advance(n)))
    assert told == [1, 2, 3]
    assert 'synthesis high' in stream.getvalue() and '3 of 3 steps' in stream.getvalue()
