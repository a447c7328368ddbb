"""Participant report: self-contained HTML, embedded figures, every metric and score, escaping."""

import base64
import re
import stat
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hvroc_ros.study.report import ReportError, format_number, report_filename, write_report
from hvroc_ros.study.simulated_answers import simulate_condition

METRICS = {
    'high': {
        'n_trials': 17,
        'mean_p': [0.0, 0.1, 0.24],
        'var_p': [0.0, 1e-4, 2e-6],
        'peak_var_p': 1.5e-4,
        'peak_var_time': 0.45,
        'end_var_p': 2.0e-6,
        'time_to_target': 0.62,
        'movement_time': 0.81,
        'movement_time_trials': 16,
        'timeouts': 1,
        'end_error': 0.0023,
        'jerk_cost_s': 12.5,
    },
    'low': {
        'n_trials': 17,
        'peak_var_p': 0.6e-4,
        'peak_var_time': 0.4,
        'end_var_p': 1.0e-6,
        'time_to_target': float('nan'),
        'movement_time': 0.77,
        'movement_time_trials': 17,
        'timeouts': 0,
        'end_error': 0.0011,
    },
}
# (label, unit, high value as shown, low value as shown)
EXPECTED_METRIC_ROWS = [
    ('Trials', '', '17', '17'),
    ('Peak variance of p', 'cm²', '1.5', '0.6'),
    ('Time of peak variance', 's', '0.45', '0.4'),
    ('Endpoint variance of p', 'cm²', '0.02', '0.01'),
    ('Time to target', 's', '0.62', 'n/a'),
    ('Movement time', 's', '0.81', '0.77'),
    ('Trials with a movement time', '', '16', '17'),
    ('Timeouts', '', '1', '0'),
    ('End error', 'mm', '2.3', '1.1'),
    ('jerk_cost_s', 's', '12.5', '—'),
]
REPRODUCIBILITY = {
    'hashes': {
        'config': 'a' * 64,
        'gains_high': 'b' * 64,
        'gains_low': 'c' * 64,
        'subject': 'd' * 64,
        'bag_run-01': 'e' * 64,
    },
    'software_version': '0.1.0+g815e6aa',
    'seed': 12345,
    'order': ['high', 'low'],
}


def _png(path, colour):
    Image.new('RGB', (40, 30), colour).save(path)
    return path


@pytest.fixture
def figures(tmp_path):
    return {
        'conditions': _png(tmp_path / 'fig2b.png', (0, 0, 255)),
        'model_vs_data': _png(tmp_path / 'fig2a.png', (255, 0, 0)),
        'extra <b>': _png(tmp_path / 'extra.png', (0, 255, 0)),
    }


def _questionnaires():
    simulated = simulate_condition(
        participant='P07', condition='low', rng=np.random.default_rng(2)
    )
    given = {'tlx': 41.6667, 'usefulness': 1.2, 'satisfying': 1.0, 'trust': 5.571, 'distrust': 1.8}
    return {'high': given, 'low': simulated}, simulated


def _write(tmp_path, figures, participant='P07', **more):
    questionnaires, simulated = _questionnaires()
    path = write_report(
        tmp_path / 'report',
        participant=participant,
        figures=figures,
        metrics=METRICS,
        questionnaires=questionnaires,
        reproducibility=REPRODUCIBILITY,
        **more,
    )
    return path, path.read_text(encoding='utf-8'), simulated


def test_report_is_one_self_contained_file(tmp_path, figures):
    path, text, _ = _write(tmp_path, figures)
    assert path == tmp_path / 'report' / 'sub-P07_report.html'
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]
    assert text.startswith('<!DOCTYPE html>')
    for forbidden in ('http://', 'https://', 'src="/', '<link', '<script', 'url(', '@import'):
        assert forbidden not in text
    assert all(
        src.startswith('data:image/png;base64,') for src in re.findall(r'src="([^"]*)"', text)
    )
    assert '<style>' in text
    assert '<title>HVROC study report: participant P07</title>' in text


def test_a_pilot_report_says_pilot_in_its_title_and_a_banner(tmp_path, figures):
    _, text, _ = _write(tmp_path, figures, pilot_input='mouse')
    assert '<title>PILOT HVROC study report: participant P07</title>' in text
    assert 'PILOT: a person drove the simulated mass with the mouse' in text
    _, plain, _ = _write(tmp_path, figures)
    assert 'PILOT' not in plain


def test_the_timing_table_shows_the_display_flips(tmp_path, figures):
    display = {'frames': 460, 'rate_hz': 50.02, 'flips': {'misses': 83},
               'data_age': {'count': 382, 'median_ms': 15.94, 'p99_ms': 701.7, 'max_ms': 771.5}}
    _, text, _ = _write(tmp_path, figures, timing={'human_block': {'display': display}})
    assert '<th>display flips; data age median / p99 / max</th>' in text
    assert '460 frames at 50.02 Hz, 83 late; 15.9 / 701.7 / 771.5 ms' in text


def test_figures_embedded_byte_for_byte_in_paper_order(tmp_path, figures):
    _, text, _ = _write(tmp_path, figures)
    embedded = [base64.b64decode(b) for b in re.findall(r'data:image/png;base64,([^"]+)"', text)]
    expected = [
        Path(figures[k]).read_bytes() for k in ('model_vs_data', 'conditions', 'extra <b>')
    ]
    assert embedded == expected
    assert text.index('Fig. 2a') < text.index('Fig. 2b')
    assert 'extra &lt;b&gt;' in text and 'extra <b>' not in text


def test_every_metric_listed_with_unit_and_value(tmp_path, figures):
    _, text, _ = _write(tmp_path, figures)
    table = re.search(r'<table id="metrics">.*?</table>', text).group(0)
    for label, unit, high, low in EXPECTED_METRIC_ROWS:
        heading = f'{label} [{unit}]' if unit else label
        row = re.search(rf'<tr><th>{re.escape(heading)} <code>[^<]*</code></th>(.*?)</tr>', table)
        assert row, heading
        assert re.findall(r'<td class="num">([^<]*)</td>', row.group(1)) == [high, low], heading
    assert 'Not tabulated (trajectories, see the figures): mean_p, var_p.' in text


def test_every_score_listed_and_simulated_marked(tmp_path, figures):
    _, text, simulated = _write(tmp_path, figures)
    table = re.search(r'<table id="questionnaires">.*?</table>', text).group(0)
    assert '<th>high</th>' in table
    assert '<th>low <span class="sim">(simulated)</span></th>' in table
    for key, high in [
        ('tlx', '41.7'),
        ('usefulness', '1.2'),
        ('satisfying', '1'),
        ('trust', '5.57'),
        ('distrust', '1.8'),
    ]:
        row = re.search(rf'<tr><th>[^<]*<code>{key}</code></th>(.*?)</tr>', table)
        assert row, key
        cells = re.findall(r'<td class="num">([^<]*)</td>', row.group(1))
        assert cells == [high, format_number(simulated.scores[key], digits=3)], key


def test_reproducibility_section(tmp_path, figures):
    _, text, _ = _write(tmp_path, figures)
    table = re.search(r'<table id="reproducibility">.*?</table>', text).group(0)
    for key, value in [
        ('hashes.config', 'a' * 64),
        ('hashes.gains_high', 'b' * 64),
        ('hashes.gains_low', 'c' * 64),
        ('hashes.subject', 'd' * 64),
        ('hashes.bag_run-01', 'e' * 64),
        ('software_version', '0.1.0+g815e6aa'),
        ('seed', '12345'),
        ('order', 'high, low'),
    ]:
        assert f'<tr><th>{key}</th><td><code>{value}</code></td></tr>' in table


def test_hostile_strings_escaped(tmp_path, figures):
    hostile = '<script>alert("x")</script>&\'<img src=x onerror=1>'
    path = write_report(
        tmp_path,
        participant=hostile,
        figures=figures,
        metrics={'<i>cond</i>': {'n_trials': 3, '<b>key</b>': 'a"b'}},
        questionnaires={'<u>q</u>': {'tlx': 10.0, 'simulated': True}},
        reproducibility={'note': '</code></td><script>x</script>'},
    )
    text = path.read_text(encoding='utf-8')
    assert '<script' not in text and '<img src=x' not in text and '<i>' not in text
    assert '<b>key</b>' not in text and '<u>' not in text
    escaped = (
        '&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt;&amp;&#x27;&lt;img src=x onerror=1&gt;'
    )
    assert f'<h1>HVROC study report: participant {escaped}</h1>' in text
    assert '&lt;i&gt;cond&lt;/i&gt;' in text and 'a&quot;b' in text
    assert path.parent == tmp_path and re.fullmatch(r'sub-[A-Za-z0-9_-]+_report\.html', path.name)
    assert report_filename('P07') == 'sub-P07_report.html'


def test_bad_figures_refused(tmp_path, figures):
    not_png = tmp_path / 'fig.png'
    not_png.write_bytes(b'GIF89a....')
    questionnaires, _ = _questionnaires()
    arguments = dict(
        participant='P07',
        metrics=METRICS,
        questionnaires=questionnaires,
        reproducibility=REPRODUCIBILITY,
    )
    with pytest.raises(ReportError, match=r"figure 'conditions': .* is not a PNG"):
        write_report(tmp_path / 'r', figures={'conditions': not_png}, **arguments)
    with pytest.raises(ReportError, match="figure 'model_vs_data': cannot read"):
        write_report(tmp_path / 'r', figures={'model_vs_data': tmp_path / 'no.png'}, **arguments)
    assert not (tmp_path / 'r').exists()


def test_rewrite_replaces_the_report(tmp_path, figures):
    first, _, _ = _write(tmp_path, figures)
    second, _, _ = _write(tmp_path, figures)
    assert first == second and second.exists()


def test_format_number():
    assert format_number(float('nan')) == 'n/a'
    assert format_number(None) == '—'
    assert format_number(True) == 'yes'
    assert format_number(np.int64(3)) == '3'
    assert format_number(1.5e-4, scale=1e4) == '1.5'
    assert format_number(np.float64(0.123456789)) == '0.1235'
