"""The study's checkpoint: a corrupt ``study.json`` is refused and rebuilt, settings on resume.

The shared tiny study (test/shared_study.py) is run once; every test works on a copy of it, through
the command line where the exit code matters and through :class:`Study` (no graph started)
where only the resume check does.
"""

import json
import shutil
from pathlib import Path

import pytest

from hvroc_ros.study.procedure import Study, StudyError, StudySpec
from test.shared_study import ASSISTED_TRIALS, HUMAN_TRIALS, PARTICIPANT, SEED, study

pytestmark = pytest.mark.slow
STEPS = ['human_block', 'identification', 'synthesis_high', 'synthesis_low', 'block_1',
         'questionnaire_1', 'block_2', 'questionnaire_2', 'report']


def spec(**settings) -> StudySpec:
    """The shared study's settings (test/shared_study.py) with some changed."""
    return StudySpec(PARTICIPANT, settings.pop('out'), transport='inprocess', **settings)


@pytest.fixture
def finished(finished_study) -> Path:
    return finished_study[0]


def copy_of(finished: Path, tmp_path: Path) -> tuple[Path, Path, dict]:
    """Copy the study folder; return the copy's root, its study.json and the expected state."""
    out = tmp_path / 'out'
    shutil.copytree(finished, out)
    state = out / f'sub-{PARTICIPANT}' / 'study.json'
    expected = json.loads(state.read_text().replace(str(finished), str(out)))
    return out, state, expected


def outputs(steps: dict) -> dict:
    """Return the steps without their start and end times.

    When a step ran is the checkpoint's alone: no file on disk keeps it, so a repaired checkpoint
    has every step's outputs but not its times.
    """
    return {name: {k: v for k, v in step.items() if k not in ('start_time', 'end_time')}
            for name, step in steps.items()}


@pytest.mark.parametrize('corruption', [b'{"participant": "P03", "sett', b'', b'[1, 2]'])
def test_a_corrupt_checkpoint_is_refused_named_and_left_as_it_is(finished, tmp_path, corruption):
    out, state, _ = copy_of(finished, tmp_path)
    state.write_bytes(corruption)
    result = study(out)
    assert result.returncode == 2 and result.stdout == ''
    assert len(result.stderr.splitlines()) == 1, result.stderr
    assert result.stderr.startswith(f'hvroc study: error: {state} cannot be read (')
    assert 'last step the files on disk show done is report' in result.stderr
    assert '--repair-checkpoint' in result.stderr
    assert state.read_bytes() == corruption


def test_repair_checkpoint_rebuilds_the_same_steps_and_keeps_the_old_file(finished, tmp_path):
    out, state, expected = copy_of(finished, tmp_path)
    state.write_bytes(b'{"truncated')
    result = study(out, '--repair-checkpoint')
    assert result.returncode == 0, result.stdout + result.stderr
    assert f'rebuilt {state} from the files on disk: done {", ".join(STEPS)}' in result.stdout
    rebuilt = json.loads(state.read_text())
    assert list(rebuilt['steps']) == STEPS
    assert rebuilt['steps'] == outputs(expected['steps'])
    for key in ('participant', 'settings', 'order', 'hashes'):
        assert rebuilt[key] == expected[key]
    assert (state.parent / 'study.json.orig').read_bytes() == b'{"truncated'
    assert 'study of P03 complete' in result.stdout  # nothing left to do


def test_repair_counts_a_step_only_with_its_outputs_and_every_earlier_step(finished, tmp_path):
    out, state, expected = copy_of(finished, tmp_path)
    root = state.parent
    (root / 'report' / 'metrics.json').unlink()
    for answers in (root / 'ses-02' / 'beh').iterdir():  # the first questionnaire's answers
        answers.unlink()
    state.unlink()
    settings = spec(out=out, human_trials=HUMAN_TRIALS, assisted_trials=ASSISTED_TRIALS, seed=SEED)
    study_ = Study(settings, report=lambda line: None, repair_checkpoint=True)
    assert list(study_.state['steps']) == STEPS[:5]  # block_2 is on disk, but after a gap
    assert study_.state['steps'] == outputs({name: expected['steps'][name] for name in STEPS[:5]})
    assert json.loads(state.read_text()) == study_.state


def test_a_setting_no_completed_step_used_may_change_on_resume(finished, tmp_path):
    out, state, expected = copy_of(finished, tmp_path)
    partial = {**expected, 'steps': {name: expected['steps'][name] for name in STEPS[:4]}}
    state.write_text(json.dumps(partial))
    said = []
    resumed = Study(spec(out=out, human_trials=HUMAN_TRIALS, assisted_trials=8, seed=SEED),
                    report=said.append)
    assert said[0] == (
        f'changed settings no completed step used: assisted_trials {ASSISTED_TRIALS} -> 8')
    assert resumed.state['settings']['assisted_trials'] == 8
    assert json.loads(state.read_text())['settings']['assisted_trials'] == 8
    assert resumed.state['steps'] == partial['steps']

    before = state.read_bytes()
    with pytest.raises(StudyError, match=rf'human_trials {HUMAN_TRIALS} -> 13 \(used by human_b'):
        Study(spec(out=out, human_trials=13, assisted_trials=8, seed=SEED),
              report=said.append)
    result = study(out, '--trials', '13')  # the last --trials wins: the human block's count
    assert result.returncode == 2 and 'used by human_block' in result.stderr
    with pytest.raises(StudyError, match=rf'seed {SEED} -> 5 \(used by human_block, synthesis_h'):
        Study(spec(out=out, human_trials=HUMAN_TRIALS, assisted_trials=8, seed=5),
              report=said.append)
    assert state.read_bytes() == before  # a refused resume writes nothing
