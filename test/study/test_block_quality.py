"""A block's spoiled trials do not lose the study: a refused block is redone alone, and a study
through the emulated KUKA driver on a loaded machine completes with its invalid trials listed.

Real processes throughout: the study command, the nodes, bags, identification, synthesis and the
report.
"""

import json
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]
# 20 reaches (10 analysed): enough for the identification to settle.
SIMULATED = ['--sim-human', '--trials', '20', '--seed', '3']
ARGS = [*SIMULATED, '--assisted-trials', '8']


def study(out: Path, *extra: str, timeout: float = 900) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-m', 'hvroc_ros.cli', 'study', '--participant', 'P01', '--out',
         str(out), '--quiet', *ARGS, *extra],
        capture_output=True, text=True, timeout=timeout, check=False,
    )


def runs(out: Path, session: int) -> list[dict]:
    path = out / 'sub-P01' / f'ses-{session:02d}' / 'session.json'
    return json.loads(path.read_text())['runs']


def test_a_refused_block_stops_the_study_with_one_line_and_is_redone_alone(tmp_path):
    # Every reach crosses a human force of 20 N: every trial is clamped, none is valid.
    clamp = tmp_path / 'clamp.yaml'
    clamp.write_text('/**/mass_damper_sim:\n  ros__parameters:\n    max_human_force: 20.0\n')
    refused = study(tmp_path / 'data', '--transport', 'inprocess', '--params-file', str(clamp))
    assert refused.returncode == 1, refused.stdout + refused.stderr
    line = refused.stderr.strip()
    assert '\n' not in line and line.startswith('hvroc study: the human block was refused: '), line
    assert '0/10 valid analysed reaches, at least 8 needed' in line, line
    assert 'safety clamp' in line, line
    first = runs(tmp_path / 'data', 1)
    assert [(r['status'], r['accepted'], r['quality']) for r in first] == [
        ('refused', False, 'degraded')]
    state = json.loads((tmp_path / 'data' / 'sub-P01' / 'study.json').read_text())
    assert not state['steps']['human_block'].get('done')

    # The same study without the lab's clamp: the parameter file was used by no completed step,
    # so it may change, and only the refused block is recorded again, as the next run.
    resumed = study(tmp_path / 'data', '--transport', 'inprocess')
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert 'human_block: was interrupted; doing it again' in resumed.stdout, resumed.stdout
    again = runs(tmp_path / 'data', 1)
    assert [r['status'] for r in again] == ['refused', 'complete'], again
    assert again[1]['accepted'] and again[1]['valid_analysed'] == 10
    state = json.loads((tmp_path / 'data' / 'sub-P01' / 'study.json').read_text())
    assert Path(state['steps']['human_block']['bag']).name == 'run-02'
    assert all(step.get('done') for step in state['steps'].values())


@contextmanager
def busy_loops(count: int):
    """Load the machine: ``count`` processes that spin a plain Python loop."""
    loops = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(count)]
    try:
        yield
    finally:
        for loop in loops:
            loop.kill()
            loop.wait()


def test_a_robot_study_on_a_loaded_machine_completes_and_reports_its_invalid_trials(tmp_path):
    # Every block runs on the driver's wall clock: 4 reaches per assisted block are enough for
    # the load to hit them.
    command = [sys.executable, '-m', 'hvroc_ros.cli', 'study', '--participant', 'P01', '--out',
               str(tmp_path), '--quiet', *SIMULATED, '--assisted-trials', '4',
               '--robot-driver', 'kuka_drivers', '--emulate-driver']
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True)
    state_file = tmp_path / 'sub-P01' / 'study.json'
    # The study's own preflight runs first and would rightly say NO-GO on a machine loaded on
    # purpose: the load comes once the human-only block has started, and stays to the end.
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and process.poll() is None:
        state = json.loads(state_file.read_text()) if state_file.is_file() else {}
        if state.get('steps', {}).get('human_block', {}).get('started'):
            break
        time.sleep(0.1)
    with busy_loops(2):  # both cores
        output, _ = process.communicate(timeout=1500)
    assert process.returncode == 0, output
    state = json.loads(state_file.read_text())
    assert all(step.get('done') for step in state['steps'].values())
    assert state['preflight'][0]['verdict'] == 'preflight: GO', state['preflight']
    html = Path(state['steps']['report']['report']).read_text()
    assert '<h2>Data quality</h2>' in html
    for block in ('human_block', 'block_1', 'block_2'):
        bag = Path(state['steps'][block]['bag'])
        entry = next(r for r in runs(tmp_path, int(bag.parent.name[4:]))
                     if r['run'] == state['steps'][block]['run'])
        assert entry['accepted'] and entry['quality'] in ('ok', 'degraded'), entry
        assert entry['valid_analysed'] >= entry['min_valid_analysed'], entry
        # The report lists every invalid trial of the block with its reason.
        for fault in entry['invalid']:
            assert f'trial {fault["trial"]} ({fault["node"]})' in html, fault
