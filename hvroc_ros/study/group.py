"""The group analysis of a study root: per-participant table, paired statistics, figures, report.

Reads each participant's ``report/metrics.json`` (the objective metrics per condition, as the
study procedure or ``hvroc cohort`` wrote them) and the questionnaire answers after each assisted
block; a participant counts once all three conditions and both questionnaires are there. The
statistics are :func:`hvroc_ros.core.group_stats.group_statistics` over the four findings and the
five questionnaire scales. Writes ``group_table.tsv``, ``group_stats.json``, one figure per
compared metric and scale (``group_<metric>.png``: a line per participant, the group mean in
black) and ``group_report.html`` (self-contained), and refreshes the root's dataset files.
"""

import html
import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hvroc_ros.analysis.figures import plot_paired
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.group_stats import (
    FINDINGS,
    MIN_PARTICIPANTS,
    SCALES,
    column,
    group_statistics,
    scale_comparisons,
)
from hvroc_ros.io.dataset_files import write_dataset_files, write_tsv
from hvroc_ros.io.files import private_dir, write_json, write_text
from hvroc_ros.io.session_layout import LayoutError, StudyPaths, validate_pseudonym
from hvroc_ros.study.answers import AnswersFileError, answers_filename, read_answers
from hvroc_ros.study.procedure import ASSISTED, HUMAN_SESSION
from hvroc_ros.study.report import figure_html, format_number, metric_spec

CONDITIONS = ('human', *ASSISTED)
TABLE_METRICS = ('peak_var_p', 'peak_var_time', 'end_var_p', 'time_to_target', 'movement_time',
                 'end_error', 'effort')
GROUP_SEED = 0  # the bootstrap's seed: the same root gives the same intervals


class GroupError(HvrocError, ValueError):
    """The study root has too few completed participants, or a participant's file is broken."""


def participant_labels(root: Path) -> list[str]:
    """Return the pseudonyms of the ``sub-*`` folders of a study root, sorted."""
    labels = []
    for folder in sorted(Path(root).glob('sub-*')):
        try:
            labels.append(validate_pseudonym(folder.name[4:]))
        except LayoutError:
            continue
    return labels


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError) as error:
        raise GroupError(f'{path}: cannot be read ({type(error).__name__}: {error})') from None


def load_participant(root: Path, participant: str) -> dict[str, Any] | None:
    """Return the metrics and scores of a completed participant, or None.

    ``{'metrics': condition -> metrics, 'scores': condition -> scores}``; None if a condition
    or a questionnaire is missing.

    Raises
    ------
    GroupError
        A metrics or answers file that exists but cannot be read.
    """
    paths = StudyPaths(root, participant)
    if not paths.metrics.is_file():
        return None
    analysis = _read_json(paths.metrics)
    try:
        metrics = {name: next(iter(by.values())) for name, by in analysis['conditions'].items()}
    except (KeyError, TypeError, AttributeError, StopIteration):
        raise GroupError(f'{paths.metrics}: not a metrics document (conditions)') from None
    scores = {}
    for condition in ASSISTED:
        for session in (HUMAN_SESSION + 1, HUMAN_SESSION + 2):
            answers = paths.questionnaire_dir(session) / answers_filename(participant, condition,
                                                                          session)
            if answers.is_file():
                try:
                    scores[condition] = read_answers(answers).scores
                except AnswersFileError as error:
                    raise GroupError(str(error)) from None
    if not set(CONDITIONS) <= set(metrics) or set(scores) != set(ASSISTED):
        return None
    return {'metrics': metrics, 'scores': scores}


def participant_row(root: Path, participant: str, completed: bool) -> dict[str, Any]:
    """Return the participants.tsv row of one participant.

    Order, pilot flag and simulated come from its study.json or virtual_participant.json.
    """
    paths = StudyPaths(root, participant)
    row: dict[str, Any] = {'participant_id': f'sub-{participant}', 'order': None, 'pilot': False,
                           'completed': completed, 'simulated': None}
    for path, simulated in ((paths.virtual_participant, True), (paths.state, None)):
        if path.is_file():
            try:
                document = json.loads(path.read_text(encoding='utf-8'))
            except (OSError, ValueError):
                continue
            settings = document.get('settings', {}) if isinstance(document, dict) else {}
            order = document.get('order') if isinstance(document, dict) else None
            row['order'] = '-'.join(order) if isinstance(order, list) else None
            row['pilot'] = bool(settings.get('pilot', False))
            row['simulated'] = simulated if simulated else bool(settings.get('sim_human', False))
            break
    return row


def _participants(root: Path) -> tuple[dict[str, dict[str, Any]], list[dict[str, Any]]]:
    data, rows = {}, []
    for participant in participant_labels(root):
        loaded = load_participant(root, participant)
        if loaded is not None:
            data[participant] = loaded
        rows.append(participant_row(root, participant, loaded is not None))
    return data, rows


def refresh_dataset_files(root: Path) -> list[Path]:
    """Rewrite the study root's dataset-level files for every participant there (``hvroc study``).

    Unlike :func:`load_group` it needs no minimum of completed participants.
    """
    return write_dataset_files(Path(root), _participants(Path(root))[1])


def load_group(root: Path) -> tuple[dict[str, dict[str, Any]], list[dict[str, Any]]]:
    """Return the completed participants' data and every participant's dataset row.

    Raises
    ------
    GroupError
        Fewer than MIN_PARTICIPANTS completed participants (naming the root).
    """
    root = Path(root)
    if not root.is_dir():
        raise GroupError(f'{root}: no such study root (a folder)')
    data, rows = _participants(root)
    if len(data) < MIN_PARTICIPANTS:
        raise GroupError(
            f'{root}: {len(data)} completed participant(s) (all three blocks and both '
            f'questionnaires); paired statistics need at least {MIN_PARTICIPANTS}')
    return data, rows


def group_table(data: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """Return participant -> condition -> metric/scale -> value (scales on the assisted ones)."""
    table = {}
    for participant, entry in data.items():
        table[participant] = {
            condition: {
                **{k: v for k, v in entry['metrics'][condition].items()
                   if isinstance(v, int | float) and not isinstance(v, bool)},
                **entry['scores'].get(condition, {}),
            }
            for condition in CONDITIONS
        }
    return table


def table_rows(table: Mapping[str, Mapping[str, Mapping[str, float]]]) -> tuple[list[str],
                                                                                list[dict]]:
    """Return the TSV columns and rows: one row per participant, ``<condition>_<metric>``."""
    columns = ['participant_id']
    columns += [f'{c}_{m}' for c in CONDITIONS for m in TABLE_METRICS]
    columns += [f'{c}_{s}' for c in ASSISTED for s in SCALES]
    rows = []
    for participant, by_condition in table.items():
        row: dict[str, Any] = {'participant_id': f'sub-{participant}'}
        for name in columns[1:]:
            condition, _, key = name.partition('_')
            value = by_condition.get(condition, {}).get(key)
            row[name] = None if value is None or not np.isfinite(value) else repr(float(value))
        rows.append(row)
    return columns, rows


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _tests_html(stats: Mapping[str, Any]) -> str:
    head = ('<tr><th>comparison</th><th>n</th><th>mean difference (ratio)</th><th>Wilcoxon W+'
            '</th><th>p</th><th>p Holm</th><th>t</th><th>p</th><th>p Holm</th><th>d_z [95 % CI]'
            '</th><th>rank-biserial [95 % CI]</th></tr>')
    rows = []
    for test in stats['tests']:
        ratio = f' ({format_number(test["ratio"], digits=3)})' if test['ratio'] else ''

        def ci(name: str, test: Mapping[str, Any] = test) -> str:
            low, high = test[f'{name}_ci']
            return (f'{format_number(test[name], digits=3)} [{format_number(low, digits=3)}, '
                    f'{format_number(high, digits=3)}]')

        cells = [test['key'], test['n'], format_number(test['mean_difference'], digits=3) + ratio,
                 format_number(test['wilcoxon_W'], digits=4),
                 format_number(test['wilcoxon_p'], digits=3),
                 format_number(test['wilcoxon_p_holm'], digits=3),
                 format_number(test['t'], digits=3), format_number(test['t_p'], digits=3),
                 format_number(test['t_p_holm'], digits=3), ci('cohen_dz'), ci('rank_biserial')]
        rows.append('<tr>' + ''.join(f'<td>{_e(c)}</td>' for c in cells) + '</tr>')
    return f'<table id="tests">{head}{"".join(rows)}</table>'


def _findings_html(stats: Mapping[str, Any]) -> str:
    rows = ''.join(
        f'<tr><th>{_e(key)}</th><td>{_e(f["name"])}</td>'
        f'<td>{"yes" if f["detected_wilcoxon"] else "no"}</td>'
        f'<td>{"yes" if f["detected_t"] else "no"}</td></tr>'
        for key, f in stats['findings'].items())
    return ('<table id="findings"><tr><th></th><th>finding</th><th>detected (Wilcoxon, Holm)'
            f'</th><th>detected (t-test, Holm)</th></tr>{rows}</table>')


def _table_html(columns: list[str], rows: list[dict]) -> str:
    head = ''.join(f'<th>{_e(c)}</th>' for c in columns)
    body = ''.join('<tr>' + ''.join(
        f'<td>{_e(format_number(float(row[c]), digits=4) if row[c] and c != "participant_id" else (row[c] or "n/a"))}</td>'  # noqa: E501
        for c in columns) + '</tr>' for row in rows)
    return f'<div style="overflow-x:auto"><table id="participants"><tr>{head}</tr>{body}</table></div>'  # noqa: E501


def render_group_report(stats: Mapping[str, Any], columns: list[str], rows: list[dict],
                        figures: Mapping[str, Path], extra_html: str = '') -> str:
    """Return the self-contained HTML group report."""
    figures_html = ''.join(figure_html(key, path) for key, path in figures.items())
    n = len(stats['participants'])
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>HVROC group '
        'report</title><style>body{font-family:sans-serif;margin:2em auto;max-width:75em}'
        'table{border-collapse:collapse;margin:.5em 0 1.5em}th,td{border:1px solid #bbb;'
        'padding:.2em .5em;font-size:.9em}figure{display:inline-block;margin:.5em}'
        'figure img{max-width:24em}</style></head><body>'
        f'<h1>HVROC group report: {n} participants</h1>'
        f'<p>Paired tests across participants at alpha = {stats["alpha"]}, Holm-corrected over '
        'the family below per test kind; variances compared on log scale (ratio = exp of the '
        'mean log difference); F4 is an equivalence test (TOST, ratio within 1/1.5 .. 1.5); '
        'intervals are 95 % percentile bootstraps over participants.</p>'
        f'<h2>Findings</h2>{_findings_html(stats)}<h2>Tests</h2>{_tests_html(stats)}'
        f'{extra_html}<h2>Figures</h2>{figures_html}'
        f'<h2>Participants</h2>{_table_html(columns, rows)}</body></html>\n'
    )


def write_group(root: Path, out: Path, *, json_path: Path | None = None,
                extra_html: Callable[[list[str]], str] | None = None,
                report: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the group analysis of ``root`` into ``out``; return the statistics document.

    Raises
    ------
    GroupError
        Before anything is written, if fewer than two participants are complete.
    """
    data, rows = load_group(root)
    table = group_table(data)
    stats = group_statistics(table, FINDINGS + scale_comparisons(),
                             np.random.default_rng(GROUP_SEED))
    private_dir(out)
    write_dataset_files(Path(root), rows)
    columns, table_lines = table_rows(table)
    write_tsv(out / 'group_table.tsv', columns, table_lines)
    figures = {}
    for metric in dict.fromkeys([c.metric for c in FINDINGS] + list(SCALES)):
        conditions = CONDITIONS if metric not in SCALES else ASSISTED
        label, unit, scale = metric_spec(metric)
        path = out / f'group_{metric}.png'
        plot_paired(path, {c: column(table, metric, c) * scale for c in conditions},
                    title=f'{label} per participant', ylabel=f'{label} [{unit}]' if unit
                    else label, log=metric.endswith('var_p'))
        figures[f'{label} ({metric})'] = path
    document = {**stats, 'table': table}
    write_json(json_path or out / 'group_stats.json', document, indent=2)
    extra = extra_html(list(data)) if extra_html else ''
    path = write_text(out / 'group_report.html',
                      render_group_report(stats, columns, table_lines, figures, extra))
    detected = ', '.join(f'{k} {"yes" if v["detected_wilcoxon"] else "no"}'
                         for k, v in stats['findings'].items())
    report(f'group of {len(data)} participants: findings detected (Wilcoxon, Holm) {detected}; '
           f'wrote {path}')
    return document

