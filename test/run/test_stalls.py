"""Stalled nodes (SIGSTOP) on real sessions: nothing lost in lockstep; in realtime the spoiled
trials are marked, topped up and left out, and the block goes on."""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hvroc_ros.analysis.recording import load_recording, trial_positions
from test.helpers import node_processes, stepping_session, stopped

pytestmark = [pytest.mark.ros, pytest.mark.slow]
STALL_S = 2.5


def stalled_session(out: Path, node: str, *mode: str, trials: int):
    """Run a session, stop ``node`` for STALL_S once it steps; return the result."""
    session, logs = stepping_session(out, trials, *mode)
    time.sleep(2.0)  # inside the first trials
    pid = node_processes(logs).get(node)
    assert pid is not None, f'no {node} process'
    with stopped(pid):
        time.sleep(STALL_S)
    output, _ = session.communicate(timeout=300)
    report = json.loads((out / 'sub-P01' / 'ses-01' / 'run-01_report.json').read_text())
    bag = out / 'sub-P01' / 'ses-01' / 'run-01'
    return session.returncode, output, report, load_recording(bag)


def test_a_stalled_recorder_loses_nothing_in_lockstep(tmp_path):
    code, output, report, recording = stalled_session(
        tmp_path, 'recorder', trials=30  # 4,500 steps: still stepping at 4.5 s
    )
    assert code == 0, output
    assert report['follower_stalls'] >= 1  # the sim waited for it
    assert len(recording.states) == report['steps'] + 1  # every published state is in the bag
    assert ' ok, ' in output


def test_a_stalled_recorder_in_realtime_marks_the_trials_it_lost(tmp_path):
    code, output, report, recording = stalled_session(
        tmp_path, 'recorder', '--realtime', trials=6
    )
    lost = report['steps'] + 1 - len(recording.states)
    run = json.loads((tmp_path / 'sub-P01' / 'ses-01' / 'session.json').read_text())['runs'][0]
    # session.json, the summary line and the exit code tell one story.
    assert run['lost_states'] == lost, run
    if not lost:  # the reliable stream's history carried the stall: then nothing may be missing
        assert code == 0 and ' ok, ' in output and run['quality'] == 'ok', output
        return
    assert f'{lost:,} states lost' in output, output
    assert run['status'] in ('complete', 'refused') and run['quality'] == 'degraded', run
    spoiled = {fault['trial'] for fault in run['invalid']}
    gaps = {t.index for t in recording.trials
            if any(t.due_ns + k * round(t.dt * 1e9) not in recording.states
                   for k in range(t.samples))}
    assert gaps <= spoiled, (gaps, run['invalid'])
    # The recorder saw the gap itself and said so in the bag, for the scheduler to top up.
    marked = {e['trial'] for e in recording.events
              if e['phase'] == 'invalid' and e['node'] == 'recorder'}
    assert marked & gaps and all(
        e['reason'].startswith('states missing from the bag') for e in recording.events
        if e['phase'] == 'invalid' and e['node'] == 'recorder'), recording.events
    assert code == (0 if run['accepted'] else 1), output


def test_a_stalled_participant_spoils_trials_not_the_block(tmp_path):
    """A 2.5 s stop of the participant mid-block: its trials are marked, topped up, left out."""
    code, output, report, recording = stalled_session(
        tmp_path, 'sim_human', '--realtime', trials=8
    )
    invalid = recording.invalid
    assert report['finished'] and invalid, 'the stall hit no trial'
    assert code == 0 and ': degraded, ' in output, output
    # Every invalid event says who and why; the summary names the reasons.
    marks = [e for e in recording.events if e['phase'] == 'invalid']
    assert all(e['node'] and e['reason'] for e in marks), marks
    assert 'stale human force' in output, output
    # The top-up trials restore the planned 4 valid analysed reaches (8 reaches planned).
    finished = next(e for e in recording.events if e['phase'] == 'finished')
    assert finished['planned'] == 8 and finished['planned_analysed'] == 4, finished
    kept, p = trial_positions(recording)
    spoiled_analysed = sum(t.analysed for t in recording.trials if t.index in invalid)
    assert finished['top_up'] >= 1 if spoiled_analysed else finished['top_up'] == 0
    assert len(kept) >= 4, (len(kept), finished)
    assert f'{len(kept)}/4 valid analysed reaches' in output, output
    # The sim's telemetry shows the silent input aging over the stall, and the other one not.
    ages = report['inputs']
    assert ages['human']['max_ms'] > 0.5 * STALL_S * 1e3 > ages['automation']['max_ms'], ages
    assert not {trial.index for trial in kept} & invalid
    # The safety envelope's watchdog faded the participant's last force to 0 N, not a step.
    faded = [e for e in recording.events if e['phase'] == 'safety' and e['limit'] == 'watchdog']
    assert faded and report['safety']['episodes']['watchdog'] == len(faded), report['safety']
    # Every analysed trial kept is a real reach of about 0.24 m, none a participant standing still.
    assert np.all(p[:, -1] > 0.15), p[:, -1]
    # hvroc analyze leaves them out too, and says how many.
    analysed = subprocess.run(
        [sys.executable, '-m', 'hvroc_ros.cli', 'analyze', str(tmp_path / 'sub-P01' / 'ses-01' /
         'run-01'), '--out', str(tmp_path / 'analysis')],
        capture_output=True, text=True, timeout=120, check=False,
    )
    assert analysed.returncode == 0, analysed.stderr
    said = [int(line.split(': ')[1].split()[0]) for line in analysed.stdout.splitlines()
            if 'marked invalid left out' in line]
    complete_invalid = [
        t for t in recording.trials if t.index in invalid
        and all(t.due_ns + k * round(t.dt * 1e9) in recording.states for k in range(t.samples))
    ]
    assert sum(said) == len(complete_invalid)


def test_a_stalled_sim_in_realtime_ends_with_a_timing_warning_and_its_telemetry(tmp_path):
    code, output, report, _ = stalled_session(
        tmp_path, 'mass_damper_sim', '--realtime', trials=6
    )
    timing, steps = report['timing'], report['steps']
    period_ms = report['dt'] * 1e3
    # The stopped loop released the stalled steps back to back: about STALL_S / dt misses.
    assert timing['misses'] >= 0.5 * STALL_S / report['dt'] > 0.01 * steps
    assert timing['period_max_ms'] > 0.5 * STALL_S * 1e3
    assert f'{timing["misses"]} of {steps} deadlines missed' in report['timing_warning']
    assert 'timing warning: ' in output, output
    assert report['baseline']['steps'] == 100 and report['baseline']['period_ms'] == period_ms
    # Every step's input ages are there. How old the held values got is not fixed: an age runs
    # from the sim's own receipt, and an answer in flight at the stop is received at the resume;
    # the stalled participant's test above checks an input aging over a stall.
    for name in ('human', 'automation'):
        age = report['inputs'][name]
        assert age['kind'] == 'age' and age['count'] >= steps - 1
    session = json.loads((tmp_path / 'sub-P01' / 'ses-01' / 'session.json').read_text())
    telemetry = session['runs'][0]['telemetry']
    assert telemetry['timing'] == timing and telemetry['inputs'] == report['inputs']
    assert telemetry['timing_warning'] == report['timing_warning']
    # The trials the stall hit are marked, not the block: it ends degraded or refused. Where the
    # stop lands is up to the machine's load. Inside a trial, the catch-up ticks are late; between
    # two trials, the catch-up carries the sim past the next trial's start before its announcement
    # arrives, and the sim refuses that trial rather than start the reach mid-way.
    reasons = [fault['reason'] for fault in session['runs'][0]['invalid']]
    assert any(reason.startswith('deadline misses') or 'announced too late' in reason
               for reason in reasons), reasons
    assert code == (0 if session['runs'][0]['accepted'] else 1), output
