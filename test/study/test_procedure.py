"""Opening a study's checkpoint file: resume with the settings its done steps used."""

import json

import pytest

from hvroc_ros.io.session_layout import open_session
from hvroc_ros.study.procedure import STATE_FILE, Study, StudyError, StudySpec


def _open(tmp_path, **settings):
    said = []
    study = Study(StudySpec(participant='P07', out=tmp_path, **settings), report=said.append)
    return study, said


def _mark_done(path, step):
    state = json.loads(path.read_text())
    state['steps'][step] = {**state['steps'].get(step, {}), 'done': True}
    path.write_text(json.dumps(state))


def test_a_checkpoint_from_before_a_setting_existed_resumes_with_its_default(tmp_path):
    study, _ = _open(tmp_path)
    path = study.root / STATE_FILE
    state = json.loads(path.read_text())
    del state['settings']['display']  # study.json as hvroc wrote it before --display existed
    path.write_text(json.dumps(state))
    _, said = _open(tmp_path)
    assert said == ['resuming the study of P07: nothing done']
    _mark_done(path, 'human_block')  # the block ran without a display
    with pytest.raises(StudyError, match='was started with other settings'):
        _open(tmp_path, display='headless')


def test_other_settings_are_refused_and_the_checkpoint_kept(tmp_path):
    study, _ = _open(tmp_path, seed=3)
    _mark_done(study.root / STATE_FILE, 'human_block')  # a step that used the seed
    before = (study.root / STATE_FILE).read_bytes()
    with pytest.raises(StudyError, match='was started with other settings'):
        _open(tmp_path, seed=4)
    assert (study.root / STATE_FILE).read_bytes() == before


def test_a_study_refuses_to_mix_pilot_and_real_sessions_unless_allowed(tmp_path):
    open_session(tmp_path, 'P07', 1, condition='human', order='human', extra={'pilot': True})
    with pytest.raises(StudyError, match=r'P07 already has pilot sessions \(ses-01\).*'
                       '--allow-pilot-mix'):
        _open(tmp_path)
    assert not (tmp_path / 'sub-P07' / STATE_FILE).exists()
    study, _ = _open(tmp_path, allow_pilot_mix=True)
    assert (study.root / STATE_FILE).exists()
