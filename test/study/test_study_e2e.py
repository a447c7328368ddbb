"""`hvroc study --sim-human` end to end, and killed mid-way then resumed.

Real processes throughout: the study command, one process per node over DDS, bags, the
identification, the synthesis, the questionnaires and the report.
"""

import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from hvroc_ros.io.bag import bag_info
from hvroc_ros.study.answers import read_answers

pytestmark = pytest.mark.slow
# The procedure is under test, not the fit: 20 reaches (10 analysed) identify a model. The
# assisted blocks need only be long enough for the kill to land in one.
ARGS = ['--sim-human', '--trials', '20', '--assisted-trials', '6', '--seed', '3']


def study_command(out, participant, transport='inprocess'):
    # The procedure, not the graph, is under test: the in-process transport records the same
    # bags (test/run/test_inprocess.py); the kill test keeps the DDS graph's processes.
    return [sys.executable, '-m', 'hvroc_ros.cli', 'study', '--participant', participant,
            '--out', str(out), *ARGS, '--transport', transport]


def state(out, participant):
    path = Path(out) / f'sub-{participant}' / 'study.json'
    return json.loads(path.read_text()) if path.is_file() else None


def sha(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_complete(root, order):
    steps = state(root.parent, root.name[4:])['steps']
    assert all(step.get('done') for step in steps.values())
    assert len(steps) == 9
    report = Path(steps['report']['report'])
    html = report.read_text()
    for text in ('Fig. 2a', 'Fig. 2b', 'Peak variance', 'Raw NASA-TLX', 'simulated'):
        assert text in html
    for condition in order:
        answers = sorted(root.glob(f'ses-*/beh/*cond-{condition}_beh.json'))
        assert len(answers) == 1, answers
        assert read_answers(answers[0]).simulated
    assert (root / 'model' / 'subject_identified.yaml').is_file()
    assert {p.name for p in (root / 'model').glob('gains_*.npz')} == {
        'gains_high.npz', 'gains_low.npz'}
    return steps


def test_study_completes_with_every_output(finished_study):
    out, printed = finished_study  # test/shared_study.py: P03, in-process
    assert 'assisted order high then low' in printed
    root = out / 'sub-P03'
    steps = check_complete(root, ('high', 'low'))
    assert Path(steps['block_1']['bag']).parent.name == 'ses-02'
    for name in ('human_block', 'block_1', 'block_2'):
        info = bag_info(steps[name]['bag'])
        assert not info.needs_repair and info.message_count > 1000
    assert os.stat(root).st_mode & 0o777 == 0o700
    # Every step is timed, and the report says how long the participant waited between the
    # human-only block's end and the first assisted block's start (UTC, to the millisecond: the
    # wait is a few seconds).
    times = [(steps[name]['start_time'], steps[name]['end_time']) for name in steps]
    stamp = re.compile(r'\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z')
    assert all(stamp.fullmatch(value) for pair in times for value in pair), times
    assert all(start <= end for start, end in times)
    assert [start for start, _ in times] == sorted(start for start, _ in times)
    waited = (datetime.fromisoformat(steps['block_1']['start_time'])
              - datetime.fromisoformat(steps['human_block']['end_time'])).total_seconds()
    html = Path(steps['report']['report']).read_text()
    assert f'The participant waited {waited:.1f} s between' in html
    assert 'the participant waited' in printed
    # The study refreshed the dataset-level files at the root.
    table = (out / 'participants.tsv').read_text().splitlines()
    assert table[0].split('\t')[0] == 'participant_id'
    assert [line.split('\t')[0] for line in table[1:]] == ['sub-P03']
    assert json.loads((out / 'dataset_description.json').read_text())['BIDSVersion']


def test_the_report_splits_the_gap_between_predicted_and_recorded_effects(finished_study):
    out, _ = finished_study
    root = out / 'sub-P03'
    metrics = json.loads((root / 'report' / 'metrics.json').read_text())
    peak = {c: next(iter(by.values()))['peak_var_p'] for c, by in metrics['conditions'].items()}
    for condition in ('high', 'low'):
        effect = metrics['effects'][condition]
        # Recorded: the analysis's own peak variances of the two blocks (another code path).
        assert effect['recorded'] == pytest.approx(peak[condition] / peak['human'], rel=1e-12)
        low, high = effect['recorded_ci']
        assert low < effect['recorded'] < high
        # Predicted for the identified model: what the synthesis optimised and wrote.
        with np.load(root / 'model' / f'gains_{condition}.npz') as archive:
            written = json.loads(str(archive['metadata']))['ratios']['peak_var']
        assert effect['predicted_identified'] == pytest.approx(written, rel=1e-9)
        assert 0 < effect['predicted_true'] < 2
        gap = effect['recorded'] - effect['predicted_identified']
        assert effect['identification_error'] + effect['sampling_error'] == pytest.approx(gap)
    html = (root / 'report' / 'sub-P03_report.html').read_text()
    assert 'id="effects"' in html and 'identification error' in html


def recording(out: Path, participant: str) -> bool:
    """Whether the first assisted block (ses-02) has a run being recorded."""
    sidecar = out / f'sub-{participant}' / 'ses-02' / 'session.json'
    try:
        runs = json.loads(sidecar.read_text())['runs']
    except (OSError, ValueError):
        return False
    return any(run.get('status') == 'recording' for run in runs)


@pytest.mark.ros
def test_study_killed_mid_way_resumes_without_loss_or_duplication(tmp_path):
    process = subprocess.Popen(study_command(tmp_path, 'P04', 'dds'), stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 600
    killed_in = None
    while time.monotonic() < deadline and process.poll() is None:
        current = state(tmp_path, 'P04')
        block = (current or {}).get('steps', {}).get('block_1', {})
        if block.get('started') and not block.get('done') and recording(tmp_path, 'P04'):
            time.sleep(1.0)  # inside the first assisted block's recording
            killed_in = [name for name, s in state(tmp_path, 'P04')['steps'].items()
                         if not s.get('done')]
            process.send_signal(signal.SIGKILL)
            break
        time.sleep(0.05)
    process.wait(timeout=30)
    assert killed_in, 'the study finished before it could be killed'
    before = state(tmp_path, 'P04')
    assert before['order'] == ['low', 'high']
    root = tmp_path / 'sub-P04'
    human_bag = Path(before['steps']['human_block']['bag'])
    human_hash = sha(next(human_bag.glob('*.mcap')))
    runs_before = sorted(p.name for p in root.glob('ses-*/run-*') if p.is_dir())
    time.sleep(1.0)  # the orphaned nodes get SIGTERM from the kernel and exit

    resumed = subprocess.run(study_command(tmp_path, 'P04', 'dds'), capture_output=True, text=True,
                             timeout=900)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert 'resuming the study of P04: done human_block, identification' in resumed.stdout
    assert 'was interrupted; doing it again' in resumed.stdout
    after = state(tmp_path, 'P04')
    assert after['order'] == before['order'] and after['hashes'] == before['hashes']
    steps = check_complete(root, ('low', 'high'))
    # Nothing done before the kill was redone or overwritten.
    assert sha(next(human_bag.glob('*.mcap'))) == human_hash
    assert steps['human_block'] == before['steps']['human_block']
    assert steps['identification'] == before['steps']['identification']
    # The interrupted block's run is kept; the block was recorded again as the next run.
    runs_after = sorted(p.name for p in root.glob('ses-*/run-*') if p.is_dir())
    assert set(runs_before) <= set(runs_after)
    session_2 = json.loads((root / 'ses-02' / 'session.json').read_text())
    statuses = [run.get('status') for run in session_2['runs']]
    assert Path(steps['block_1']['bag']).name == 'run-02', statuses
    assert 'interrupted' in statuses


def test_resume_with_a_setting_a_done_step_used_is_refused(tmp_path):
    first = subprocess.Popen(study_command(tmp_path, 'P05'), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and first.poll() is None:
        done = (state(tmp_path, 'P05') or {}).get('steps', {}).get('human_block', {})
        if done.get('done'):
            break
        time.sleep(0.05)
    first.send_signal(signal.SIGKILL)
    first.wait(timeout=30)
    # another seed; the human block used it
    other = [*study_command(tmp_path, 'P05')[:-3], '4', '--transport', 'inprocess']
    result = subprocess.run(other, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'was started with other settings' in result.stderr
