"""Questionnaire tables, scoring against hand-computed values, forms, simulated answers, files."""

import io
import json
import math
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hvroc_ros import cli
from hvroc_ros.cli import main as hvroc
from hvroc_ros.io.session_layout import LayoutError
from hvroc_ros.study.answers import (
    AnswersFileError,
    answers_filename,
    read_answers,
    write_answers,
)
from hvroc_ros.study.forms import FormAbortedError, administer, run_form
from hvroc_ros.study.questionnaires import (
    JIAN_TRUST,
    QUESTIONNAIRES,
    RAW_TLX,
    SCORE_NAMES,
    VAN_DER_LAAN,
    QuestionnaireError,
    coded_value,
    get_questionnaire,
    parse_answer,
    score_answers,
    validate_answers,
)
from hvroc_ros.study.simulated_answers import simulate_answers, simulate_condition

REPO = Path(__file__).resolve().parents[2]


def _by_number(questionnaire, values):
    """Answers given as a list in item order (item 1 first)."""
    assert len(values) == len(questionnaire.items)
    return {item.key: value for item, value in zip(questionnaire.items, values, strict=True)}


def _fixed_clock():
    return '2025-01-01T10:00:00Z'


# --- tables -------------------------------------------------------------------------------------


def test_tables_have_the_documented_shape():
    assert [q.name for q in QUESTIONNAIRES] == ['rtlx', 'vdl', 'jian']
    assert len(RAW_TLX.items) == 6
    assert len(VAN_DER_LAAN.items) == 9
    assert len(JIAN_TRUST.items) == 12
    for questionnaire in QUESTIONNAIRES:
        assert [item.number for item in questionnaire.items] == list(
            range(1, len(questionnaire.items) + 1)
        )
        assert len({item.key for item in questionnaire.items}) == len(questionnaire.items)
        assert questionnaire.source and questionnaire.version
    assert sorted(s for q in QUESTIONNAIRES for s in q.scales) == sorted(SCORE_NAMES)


def test_tlx_range_step_and_performance_anchor():
    for item in RAW_TLX.items:
        assert (item.minimum, item.maximum, item.step) == (0, 100, 5)
        assert len(item.allowed) == 21
        assert not item.reverse
    # Performance runs from "perfect" (0) to "failure" (100): high is bad, as on every subscale.
    assert RAW_TLX.item('performance').anchors == ('perfect', 'failure')


def test_van_der_laan_mirrored_items_and_subscales():
    assert [item.number for item in VAN_DER_LAAN.items if item.reverse] == [3, 6, 8]
    usefulness = [i.number for i in VAN_DER_LAAN.items if i.subscale == 'usefulness']
    satisfying = [i.number for i in VAN_DER_LAAN.items if i.subscale == 'satisfying']
    assert usefulness == [1, 3, 5, 7, 9]
    assert satisfying == [2, 4, 6, 8]
    for item in VAN_DER_LAAN.items:
        assert item.allowed == (-2, -1, 0, 1, 2)
    # Item 3 is printed "bad / good": the left box (+2) is "bad", scoring -2.
    bad_good = VAN_DER_LAAN.items[2]
    assert bad_good.text == 'bad / good'
    assert bad_good.anchors == ('good', 'bad')
    assert coded_value(bad_good, 2) == -2
    assert coded_value(bad_good, -1) == 1
    assert coded_value(VAN_DER_LAAN.items[0], 2) == 2


def test_jian_distrust_and_trust_items():
    assert [i.number for i in JIAN_TRUST.items if i.subscale == 'distrust'] == [1, 2, 3, 4, 5]
    assert [i.number for i in JIAN_TRUST.items if i.subscale == 'trust'] == list(range(6, 13))
    assert all((i.minimum, i.maximum) == (1, 7) and not i.reverse for i in JIAN_TRUST.items)


def test_unknown_questionnaire_refused():
    assert get_questionnaire('vdl') is VAN_DER_LAAN
    with pytest.raises(QuestionnaireError, match="unknown questionnaire 'sus'"):
        get_questionnaire('sus')


# --- scoring against hand-computed values --------------------------------------------------------


def test_tlx_all_max_all_min_and_mixed():
    assert score_answers(RAW_TLX, _by_number(RAW_TLX, [100] * 6)) == {'tlx': 100.0}
    assert score_answers(RAW_TLX, _by_number(RAW_TLX, [0] * 6)) == {'tlx': 0.0}
    # (35 + 60 + 20 + 75 + 50 + 10) / 6 = 250 / 6
    mixed = score_answers(RAW_TLX, _by_number(RAW_TLX, [35, 60, 20, 75, 50, 10]))
    assert mixed['tlx'] == pytest.approx(41.666666666666664, abs=1e-12)


def test_van_der_laan_all_max_all_min_most_positive_and_mixed():
    # All boxes at +2 (the left word): items 3, 6, 8 then score -2.
    # usefulness = (2 - 2 + 2 + 2 + 2) / 5 = 1.2 ; satisfying = (2 + 2 - 2 - 2) / 4 = 0
    all_left = score_answers(VAN_DER_LAAN, _by_number(VAN_DER_LAAN, [2] * 9))
    assert all_left == pytest.approx({'usefulness': 1.2, 'satisfying': 0.0}, abs=1e-12)
    all_right = score_answers(VAN_DER_LAAN, _by_number(VAN_DER_LAAN, [-2] * 9))
    assert all_right == pytest.approx({'usefulness': -1.2, 'satisfying': 0.0}, abs=1e-12)
    # Ticking the positive word everywhere gives the maximum +2 on both scales.
    positive = [2, 2, -2, 2, 2, -2, 2, -2, 2]
    assert score_answers(VAN_DER_LAAN, _by_number(VAN_DER_LAAN, positive)) == {
        'usefulness': 2.0,
        'satisfying': 2.0,
    }
    negative = [-v for v in positive]
    assert score_answers(VAN_DER_LAAN, _by_number(VAN_DER_LAAN, negative)) == {
        'usefulness': -2.0,
        'satisfying': -2.0,
    }
    # raw   1:+2 2:+1 3:-1 4:0 5:+1 6:-2 7:+2 8:-1 9:0
    # coded 1:+2 2:+1 3:+1 4:0 5:+1 6:+2 7:+2 8:+1 9:0
    # usefulness = (2 + 1 + 1 + 2 + 0) / 5 = 1.2 ; satisfying = (1 + 0 + 2 + 1) / 4 = 1.0
    mixed = score_answers(VAN_DER_LAAN, _by_number(VAN_DER_LAAN, [2, 1, -1, 0, 1, -2, 2, -1, 0]))
    assert mixed == pytest.approx({'usefulness': 1.2, 'satisfying': 1.0}, abs=1e-12)


def test_jian_all_max_all_min_and_mixed_reported_apart():
    assert score_answers(JIAN_TRUST, _by_number(JIAN_TRUST, [7] * 12)) == {
        'trust': 7.0,
        'distrust': 7.0,
    }
    assert score_answers(JIAN_TRUST, _by_number(JIAN_TRUST, [1] * 12)) == {
        'trust': 1.0,
        'distrust': 1.0,
    }
    # distrust = (2 + 1 + 3 + 2 + 1) / 5 = 1.8 ; trust = (6 + 5 + 5 + 6 + 6 + 7 + 4) / 7 = 39 / 7
    mixed = score_answers(JIAN_TRUST, _by_number(JIAN_TRUST, [2, 1, 3, 2, 1, 6, 5, 5, 6, 6, 7, 4]))
    assert mixed['distrust'] == pytest.approx(1.8, abs=1e-12)
    assert mixed['trust'] == pytest.approx(39 / 7, abs=1e-12)
    assert set(mixed) == {'trust', 'distrust'}


# --- validation ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ('value', 'message'),
    [
        (101, r'rtlx item 1 \(mental\): 101 is out of range 0\.\.100'),
        (-5, r'rtlx item 1 \(mental\): -5 is out of range'),
        (37, r'rtlx item 1 \(mental\): 37 is not a multiple of 5'),
        ('50', r"rtlx item 1 \(mental\): '50' is not a number"),
        ('abc', r"rtlx item 1 \(mental\): 'abc' is not a number"),
        (None, r'rtlx item 1 \(mental\): no answer'),
        (True, r'rtlx item 1 \(mental\): True is not a number'),
        (float('nan'), r'rtlx item 1 \(mental\): nan is not a whole number'),
        (52.5, r'rtlx item 1 \(mental\): 52\.5 is not a whole number'),
    ],
)
def test_bad_tlx_value_refused_naming_the_item(value, message):
    answers = _by_number(RAW_TLX, [50] * 6)
    answers['mental'] = value
    with pytest.raises(QuestionnaireError, match=message):
        score_answers(RAW_TLX, answers)


def test_missing_and_unknown_items_refused():
    answers = _by_number(JIAN_TRUST, [4] * 12)
    del answers['reliable']
    with pytest.raises(QuestionnaireError, match=r'jian item 10 \(reliable\): missing answer'):
        validate_answers(JIAN_TRUST, answers)
    answers = _by_number(JIAN_TRUST, [4] * 12) | {'extra': 3}
    with pytest.raises(QuestionnaireError, match=r'jian: unknown item\(s\) extra'):
        validate_answers(JIAN_TRUST, answers)
    with pytest.raises(QuestionnaireError, match='answers must be a mapping'):
        validate_answers(JIAN_TRUST, [4] * 12)
    with pytest.raises(QuestionnaireError, match=r'vdl item 3 \(bad_good\): 3 is out of range -2'):
        validate_answers(VAN_DER_LAAN, _by_number(VAN_DER_LAAN, [0, 0, 3, 0, 0, 0, 0, 0, 0]))
    with pytest.raises(QuestionnaireError, match=r'jian item 1 \(deceptive\): 0 is out of range'):
        validate_answers(JIAN_TRUST, _by_number(JIAN_TRUST, [0] + [4] * 11))


def test_integral_floats_accepted_and_returned_as_int():
    checked = validate_answers(RAW_TLX, _by_number(RAW_TLX, [50.0, 5, 10, 15, 20, 25]))
    assert checked['mental'] == 50 and isinstance(checked['mental'], int)


def test_parse_answer():
    item = VAN_DER_LAAN.items[0]
    assert parse_answer(item, ' +2\n') == 2
    assert parse_answer(item, '-1') == -1
    for text, message in [
        ('', 'no answer'),
        ('x', "'x' is not a whole number"),
        ('1.5', "'1.5' is not a whole number"),
        ('3', 'out of range'),
    ]:
        with pytest.raises(QuestionnaireError, match=message):
            parse_answer(item, text)


# --- terminal form ------------------------------------------------------------------------------


def test_form_reasks_after_bad_answers():
    lines = ['abc', '101', '37', '', '35', '60', '20', '75', '50', '10']
    stdout = io.StringIO()
    response = run_form(
        RAW_TLX, stdin=io.StringIO('\n'.join(lines) + '\n'), stdout=stdout, now=_fixed_clock
    )
    assert response.answers == _by_number(RAW_TLX, [35, 60, 20, 75, 50, 10])
    assert response.scores['tlx'] == pytest.approx(250 / 6)
    assert (response.started, response.completed) == (_fixed_clock(), _fixed_clock())
    text = stdout.getvalue()
    assert "rtlx item 1 (mental): 'abc' is not a whole number; please answer again." in text
    assert 'rtlx item 1 (mental): 101 is out of range 0..100' in text
    assert 'rtlx item 1 (mental): 37 is not a multiple of 5' in text
    assert 'rtlx item 1 (mental): no answer' in text
    assert text.count('[rtlx 1/6]') == 5  # asked once, re-asked four times
    assert text.count('[rtlx 2/6]') == 1
    assert '  perfect [0, 5, ..., 100] failure' in text


def test_form_prompt_shows_anchors_as_printed():
    stdout = io.StringIO()
    run_form(VAN_DER_LAAN, stdin=io.StringIO('0\n' * 9), stdout=stdout)
    assert '  useful [+2 +1 0 -1 -2] useless' in stdout.getvalue()
    assert '  bad [+2 +1 0 -1 -2] good' in stdout.getvalue()
    stdout = io.StringIO()
    run_form(JIAN_TRUST, stdin=io.StringIO('4\n' * 12), stdout=stdout)
    assert '  not at all [1 2 3 4 5 6 7] extremely' in stdout.getvalue()


def test_form_aborts_on_end_of_input():
    with pytest.raises(FormAbortedError, match=r'jian item 4 \(wary\): input ended'):
        run_form(JIAN_TRUST, stdin=io.StringIO('1\n2\n3\n'), stdout=io.StringIO())


def test_administer_runs_all_three_in_order():
    stdin = io.StringIO('50\n' * 6 + '1\n' * 9 + '4\n' * 12)
    record = administer(
        participant='P07', condition='high', stdin=stdin, stdout=io.StringIO(), now=_fixed_clock
    )
    assert [r.name for r in record.responses] == ['rtlx', 'vdl', 'jian']
    assert not record.simulated
    # all raw +1: usefulness (1 - 1 + 1 + 1 + 1) / 5 = 0.6 ; satisfying (1 + 1 - 1 - 1) / 4 = 0
    assert record.scores == pytest.approx(
        {'tlx': 50.0, 'usefulness': 0.6, 'satisfying': 0.0, 'trust': 4.0, 'distrust': 4.0}
    )


def test_administer_refuses_bad_labels():
    with pytest.raises(LayoutError, match='pseudonym'):
        administer(
            participant='Jane Doe', condition='high', stdin=io.StringIO(), stdout=io.StringIO()
        )
    with pytest.raises(QuestionnaireError, match='condition label'):
        administer(participant='P07', condition='../x', stdin=io.StringIO(), stdout=io.StringIO())


# --- simulated answers --------------------------------------------------------------------------


def test_simulated_answers_reproducible_and_in_range():
    first = simulate_condition(
        participant='P07', condition='low', rng=np.random.default_rng(3), now=_fixed_clock
    )
    again = simulate_condition(
        participant='P07', condition='low', rng=np.random.default_rng(3), now=_fixed_clock
    )
    other = simulate_condition(
        participant='P07', condition='low', rng=np.random.default_rng(4), now=_fixed_clock
    )
    assert first == again
    assert [r.answers for r in first.responses] != [r.answers for r in other.responses]
    assert first.simulated
    for questionnaire, response in zip(QUESTIONNAIRES, first.responses, strict=True):
        for item in questionnaire.items:
            assert response.answers[item.key] in item.allowed
        assert response.scores == score_answers(questionnaire, response.answers)


def test_simulated_answers_cover_the_scale():
    rng = np.random.default_rng(0)
    seen = {simulate_answers(VAN_DER_LAAN, rng)['useful_useless'] for _ in range(200)}
    assert seen == {-2, -1, 0, 1, 2}


# --- files --------------------------------------------------------------------------------------


def test_write_read_round_trip_mode_and_no_overwrite(tmp_path):
    record = simulate_condition(
        participant='P07',
        condition='high',
        session=2,
        rng=np.random.default_rng(1),
        now=_fixed_clock,
    )
    path = write_answers(tmp_path / 'beh', record)
    assert path.name == 'sub-P07_ses-02_task-questionnaire_cond-high_beh.json'
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]  # no temporary left
    data = json.loads(path.read_text())
    assert data['simulated'] is True
    assert data['condition'] == 'high' and data['participant'] == 'P07' and data['session'] == 2
    assert {name: entry['version'] for name, entry in data['questionnaires'].items()} == {
        'rtlx': '1',
        'vdl': '1',
        'jian': '1',
    }
    assert data['questionnaires']['vdl']['started'] == _fixed_clock()
    assert read_answers(path) == record
    before = path.read_bytes()
    with pytest.raises(AnswersFileError, match='exists already'):
        write_answers(tmp_path / 'beh', record)
    assert path.read_bytes() == before


def test_read_answers_rescores_and_refuses_tampering(tmp_path):
    record = simulate_condition(participant='P07', condition='low', rng=np.random.default_rng(1))
    path = write_answers(tmp_path, record)
    data = json.loads(path.read_text())
    data['questionnaires']['jian']['answers']['wary'] = 9
    bad = tmp_path / 'bad.json'
    bad.write_text(json.dumps(data))
    with pytest.raises(QuestionnaireError, match=r'jian item 4 \(wary\): 9 is out of range'):
        read_answers(bad)
    data['questionnaires']['jian']['version'] = '0'
    bad.write_text(json.dumps(data))
    with pytest.raises(AnswersFileError, match="table version '0'"):
        read_answers(bad)
    bad.write_text('{"format": 1}')
    with pytest.raises(AnswersFileError, match='malformed'):
        read_answers(bad)
    bad.write_text('not json')
    with pytest.raises(AnswersFileError, match='cannot read'):
        read_answers(bad)


def test_answers_filename_refuses_identifying_labels():
    assert answers_filename('P07', 'low') == 'sub-P07_ses-01_task-questionnaire_cond-low_beh.json'
    with pytest.raises(LayoutError):
        answers_filename('19900101', 'low')


def test_main_sim_human_reproducible(tmp_path):
    for out in ('a', 'b'):
        assert (
            hvroc(
                [
                    'questionnaire',
                    '--participant',
                    'P07',
                    '--condition',
                    'low',
                    '--sim-human',
                    '--seed',
                    '5',
                    '--out',
                    str(tmp_path / out),
                ]
            )
            == 0
        )
    name = answers_filename('P07', 'low')
    first, second = read_answers(tmp_path / 'a' / name), read_answers(tmp_path / 'b' / name)
    assert [r.answers for r in first.responses] == [r.answers for r in second.responses]
    assert first.simulated


def test_hvroc_questionnaire_subcommand(tmp_path, capsys):
    args = ['--participant', 'P07', '--condition', 'low', '--sim-human', '--seed', '5']
    assert cli.main(['questionnaire', *args, '--out', str(tmp_path / 'a')]) == 0
    assert hvroc(['questionnaire', *args, '--out', str(tmp_path / 'b')]) == 0
    name = answers_filename('P07', 'low')
    first, second = read_answers(tmp_path / 'a' / name), read_answers(tmp_path / 'b' / name)
    assert [r.answers for r in first.responses] == [r.answers for r in second.responses]
    capsys.readouterr()
    assert cli.main(['questionnaire', *args, '--out', str(tmp_path / 'a')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('hvroc questionnaire: error:') and 'exists already' in err


# --- the real terminal: a subprocess fed through a stdin pipe ---------------------------------


def _run_forms(args, stdin_text):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run(
        [sys.executable, '-m', 'hvroc_ros', 'questionnaire', *args],
        input=stdin_text,
        capture_output=True,
        text=True,
        timeout=30,
        env=env,
        cwd=REPO,
    )


def test_subprocess_form_through_stdin_pipe(tmp_path):
    tlx = ['35', 'oops', '60', '20', '75', '50', '10']  # 'oops' is re-asked for item 2
    vdl = ['2', '1', '-1', '0', '1', '-2', '2', '-1', '0']
    jian = ['2', '1', '3', '2', '1', '6', '5', '5', '6', '6', '9', '7', '4']  # 9 is re-asked
    result = _run_forms(
        ['--participant', 'P07', '--condition', 'high', '--out', str(tmp_path)],
        '\n'.join(tlx + vdl + jian) + '\n',
    )
    assert result.returncode == 0, result.stderr
    assert "rtlx item 2 (physical): 'oops' is not a whole number" in result.stdout
    assert 'jian item 11 (trust): 9 is out of range 1..7' in result.stdout
    path = tmp_path / answers_filename('P07', 'high')
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    data = json.loads(path.read_text())
    assert data['simulated'] is False
    scores = {k: v for e in data['questionnaires'].values() for k, v in e['scores'].items()}
    assert scores == pytest.approx(
        {'tlx': 250 / 6, 'usefulness': 1.2, 'satisfying': 1.0, 'distrust': 1.8, 'trust': 39 / 7},
        abs=1e-12,
    )
    assert math.isclose(read_answers(path).scores['trust'], 39 / 7)


def test_subprocess_closed_stdin_writes_nothing(tmp_path):
    result = _run_forms(
        ['--participant', 'P07', '--condition', 'high', '--out', str(tmp_path / 'beh')], '50\n'
    )
    assert result.returncode == 2
    assert result.stderr.startswith('hvroc questionnaire: error: rtlx item 2 (physical): input ')
    assert not (tmp_path / 'beh').exists() or list((tmp_path / 'beh').iterdir()) == []
