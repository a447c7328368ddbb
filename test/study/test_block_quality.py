"""A block's spoiled trials do not lose the study: a refused block is redone alone, and a study
through the emulated KUKA driver on a loaded machine completes with its invalid trials listed.

Real processes throughout: the study command, the nodes, bags, identification, synthesis and the
report.
"""

import json
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow


def simulated(trials: int = 20) -> list[str]:
    """Return the simulated study's options with ``trials`` human-only reaches.

    20 reaches (10 analysed) are enough for the identification to settle. The assisted blocks
    are not under test here: 4 reaches each are the shortest that are accepted.
    """
    return ['--sim-human', '--trials', str(trials), '--seed', '3', '--assisted-trials', '4']


def study(out: Path, *extra: str, timeout: float = 900) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-m', 'hvroc_ros.cli', 'study', '--participant', 'P01', '--out',
         str(out), '--quiet', *simulated(), *extra],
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
    """``count`` processes that spin a plain Python loop, stopped (SIGSTOP) until resumed."""
    loops = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(count)]
    try:
        for loop in loops:
            loop.send_signal(signal.SIGSTOP)
        yield loops
    finally:
        for loop in loops:
            loop.kill()
            loop.wait()


def running_step(state_file: Path) -> str | None:
    """The study step that has started and is not done yet, if any."""
    try:
        steps = json.loads(state_file.read_text())['steps']
    except (OSError, ValueError, KeyError):
        return None
    return next((name for name, step in steps.items()
                 if step.get('started') and not step.get('done')), None)


@pytest.mark.ros
def test_a_robot_study_on_a_loaded_machine_completes_and_reports_its_invalid_trials(tmp_path):
    # Every block runs on the driver's wall clock, so each reach costs its 2 s. The human-only
    # block has the 20 reaches the identification needs to settle: from the 5 analysed ones of
    # 10, a load-shaken block once gave a model whose low gains fought the participant, and
    # the safety envelope refused the block. 4 reaches per assisted block are enough for the
    # load to hit them.
    command = [sys.executable, '-m', 'hvroc_ros.cli', 'study', '--participant', 'P01', '--out',
               str(tmp_path / 'data'), '--quiet', *simulated(),
               '--robot-driver', 'kuka_drivers', '--emulate-driver']
    log = tmp_path / 'study.log'
    with open(log, 'w') as stream:
        process = subprocess.Popen(command, stdout=stream, stderr=subprocess.STDOUT, text=True)
    state_file = tmp_path / 'data' / 'sub-P01' / 'study.json'
    # A busy loop spins one core while a block runs, leaving the block's own processes the
    # other, so the machine is over-committed. Only then: the study's own preflight would rightly
    # say NO-GO on a machine loaded on purpose, and identification, synthesis and the report run
    # on no clock, so the load would only make them slower.
    loaded = False
    with busy_loops(1) as loops:
        deadline = time.monotonic() + 1500
        while process.poll() is None and time.monotonic() < deadline:
            block = 'block' in (running_step(state_file) or '')
            if block != loaded:
                for loop in loops:
                    loop.send_signal(signal.SIGCONT if block else signal.SIGSTOP)
                loaded = block
            time.sleep(0.1)
        process.wait(timeout=60)
    output = log.read_text()
    assert process.returncode == 0, output
    state = json.loads(state_file.read_text())
    assert all(step.get('done') for step in state['steps'].values())
    assert state['preflight'][0]['verdict'] == 'preflight: GO', state['preflight']
    html = Path(state['steps']['report']['report']).read_text()
    assert '<h2>Data quality</h2>' in html
    for block in ('human_block', 'block_1', 'block_2'):
        bag = Path(state['steps'][block]['bag'])
        entry = next(r for r in runs(tmp_path / 'data', int(bag.parent.name[4:]))
                     if r['run'] == state['steps'][block]['run'])
        assert entry['accepted'] and entry['quality'] in ('ok', 'degraded'), entry
        assert entry['valid_analysed'] >= entry['min_valid_analysed'], entry
        # The report lists every invalid trial of the block with its reason.
        for fault in entry['invalid']:
            assert f'trial {fault["trial"]} ({fault["node"]})' in html, fault
