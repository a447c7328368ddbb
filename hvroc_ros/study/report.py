"""The participant report: one self-contained HTML file (figures inline, CSS inline, no links).

:func:`write_report` lays out, in order: the title with the participant's pseudonym; the figures
(Fig. 2a identified model vs data, Fig. 2b the conditions compared, then any others); the
objective metrics per condition; the questionnaire scores per condition; the reproducibility
facts (hashes, software version, seed, condition order). Every string that comes from the caller
is HTML-escaped; PNG figures are embedded as ``data:image/png;base64`` URIs, so the file opens
anywhere, offline, and references nothing outside itself.
"""

import base64
import datetime as dt
import html
import math
import numbers
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from hvroc_ros import __version__
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.files import FileError, private_dir, write_text
from hvroc_ros.io.session_layout import report_filename

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'

# Known figures: key -> caption (paper Fig. 2). Others are shown after these, captioned by key.
FIGURE_CAPTIONS = {
    'model_vs_data': (
        'Fig. 2a. Measured reaches and the identified LQS model: mean and variance of the '
        'position p.'
    ),
    'conditions': (
        'Fig. 2b. The conditions compared: HVROC high and low variability with the simulated '
        'human, and the human alone.'
    ),
}

# Known metrics (keys of hvroc_ros.core.metrics.reach_metrics): key -> (label, unit, scale).
METRIC_SPECS: dict[str, tuple[str, str, float]] = {
    'n_trials': ('Trials', '', 1.0),
    'trials': ('Trials', '', 1.0),
    'peak_var_p': ('Peak variance of p', 'cm²', 1e4),
    'peak_var_time': ('Time of peak variance', 's', 1.0),
    'end_var_p': ('Endpoint variance of p', 'cm²', 1e4),
    'time_to_target': ('Time to target', 's', 1.0),
    'movement_time': ('Movement time', 's', 1.0),
    'movement_time_trials': ('Trials with a movement time', '', 1.0),
    'timeouts': ('Timeouts', '', 1.0),
    'end_error': ('End error', 'mm', 1e3),
    'effort': ('Force effort, mean of Σ f² Δt', 'N² s', 1.0),
}
_SUFFIX_UNITS = (('_m2', 'm²'), ('_hz', 'Hz'), ('_ms', 'ms'), ('_s', 's'), ('_m', 'm'))

# Questionnaire scores: key -> label with range and direction.
SCORE_LABELS = {
    'tlx': 'Raw NASA-TLX (0–100, lower = less workload)',
    'usefulness': 'Van der Laan usefulness (−2…+2)',
    'satisfying': 'Van der Laan satisfying (−2…+2)',
    'trust': 'Jian et al. trust (1–7)',
    'distrust': 'Jian et al. distrust (1–7)',
}

_CSS = """
body { font-family: sans-serif; margin: 2em auto; max-width: 60em; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
.sim { color: #a40; font-weight: bold; } .note { color: #666; font-size: 0.9em; }
code { font-size: 0.9em; word-break: break-all; }
"""


class ReportError(HvrocError, ValueError):
    """A figure is missing or not a PNG, or the report cannot be written."""


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def format_number(value: Any, *, scale: float = 1.0, digits: int = 4) -> str:
    """Format a table value: ints as is, floats to ``digits`` significant digits, NaN as n/a.

    The result is not yet HTML-escaped.
    """
    if value is None:
        return '—'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, numbers.Integral) and scale == 1.0:
        return str(int(value))
    if _is_number(value):
        number = float(value) * scale
        return 'n/a' if not math.isfinite(number) else f'{number:.{digits}g}'
    return str(value)


def metric_spec(key: str) -> tuple[str, str, float]:
    """Return (label, unit, display scale) of a metric key; unknown keys get a unit by suffix."""
    if key in METRIC_SPECS:
        return METRIC_SPECS[key]
    for suffix, unit in _SUFFIX_UNITS:
        if key.endswith(suffix):
            return key, unit, 1.0
    return key, '', 1.0


def figure_html(key: str, path: Path) -> str:
    """Return a figure (PNG file) as an embedded <figure> with its caption for ``key``."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ReportError(f'figure {key!r}: cannot read {path}: {exc}') from None
    if not data.startswith(PNG_SIGNATURE):
        raise ReportError(f'figure {key!r}: {path} is not a PNG file')
    encoded = base64.b64encode(data).decode('ascii')
    caption = FIGURE_CAPTIONS.get(key, key)
    return (
        f'<figure id="fig-{_e(key)}"><img alt="{_e(caption)}" '
        f'src="data:image/png;base64,{encoded}">'
        f'<figcaption>{_e(caption)}</figcaption></figure>'
    )


def _ordered_keys(known: Iterable[str], rows: Iterable[Mapping[str, Any]]) -> list[str]:
    present: list[str] = []
    for row in rows:
        for key in row:
            if key not in present:
                present.append(key)
    return [k for k in known if k in present] + [k for k in present if k not in known]


def _metrics_html(metrics: Mapping[str, Mapping[str, Any]]) -> str:
    if not metrics:
        return '<p class="note">No objective metrics given.</p>'
    conditions = list(metrics)
    keys = _ordered_keys(METRIC_SPECS, metrics.values())
    shown, skipped = [], []
    for key in keys:
        values = [metrics[c].get(key) for c in conditions]
        scalar = all(v is None or _is_number(v) or isinstance(v, str) for v in values)
        (shown if scalar else skipped).append(key)
    head = ''.join(f'<th>{_e(c)}</th>' for c in conditions)
    rows = []
    for key in shown:
        label, unit, scale = metric_spec(key)
        unit_text = f' [{unit}]' if unit else ''
        cells = ''.join(
            f'<td class="num">{_e(format_number(metrics[c].get(key), scale=scale))}</td>'
            for c in conditions
        )
        rows.append(f'<tr><th>{_e(label)}{_e(unit_text)} <code>{_e(key)}</code></th>{cells}</tr>')
    note = ''
    if skipped:
        names = ', '.join(_e(k) for k in skipped)
        note = f'<p class="note">Not tabulated (trajectories, see the figures): {names}.</p>'
    return f'<table id="metrics"><tr><th>metric</th>{head}</tr>{"".join(rows)}</table>{note}'


def _scores_of(entry: Any) -> tuple[dict[str, Any], bool]:
    if hasattr(entry, 'scores') and hasattr(entry, 'simulated'):  # forms.ConditionAnswers
        return dict(entry.scores), bool(entry.simulated)
    if not isinstance(entry, Mapping):
        raise ReportError(
            f'questionnaire scores must be a mapping or ConditionAnswers, got '
            f'{type(entry).__name__}'
        )
    scores = {k: v for k, v in entry.items() if k != 'simulated'}
    return scores, bool(entry.get('simulated', False))


def _questionnaires_html(questionnaires: Mapping[str, Any]) -> str:
    if not questionnaires:
        return '<p class="note">No questionnaire answers given.</p>'
    conditions = list(questionnaires)
    parsed = {c: _scores_of(questionnaires[c]) for c in conditions}
    keys = _ordered_keys(SCORE_LABELS, (scores for scores, _ in parsed.values()))
    head = ''.join(
        f'<th>{_e(c)}'
        + (' <span class="sim">(simulated)</span>' if parsed[c][1] else '')
        + '</th>'
        for c in conditions
    )
    rows = []
    for key in keys:
        cells = ''.join(
            f'<td class="num">{_e(format_number(parsed[c][0].get(key), digits=3))}</td>'
            for c in conditions
        )
        rows.append(
            f'<tr><th>{_e(SCORE_LABELS.get(key, key))} <code>{_e(key)}</code></th>{cells}</tr>'
        )
    note = ''
    if any(simulated for _, simulated in parsed.values()):
        note = (
            '<p class="note"><span class="sim">simulated</span>: answers drawn by the '
            'seeded stand-in (<code>--sim-human</code>), not given by a person.</p>'
        )
    return f'<table id="questionnaires"><tr><th>score</th>{head}</tr>{"".join(rows)}</table>{note}'


def _flatten(prefix: str, value: Any) -> list[tuple[str, str]]:
    if isinstance(value, Mapping):
        pairs = []
        for key, inner in value.items():
            pairs.extend(_flatten(f'{prefix}.{key}' if prefix else str(key), inner))
        return pairs
    if isinstance(value, (list, tuple)):
        return [(prefix, ', '.join(format_number(v, digits=12) for v in value))]
    return [(prefix, format_number(value, digits=12))]


def _reproducibility_html(reproducibility: Mapping[str, Any]) -> str:
    pairs = _flatten('', reproducibility)
    pairs.append(('report written by hvroc_ros', __version__))
    rows = ''.join(f'<tr><th>{_e(k)}</th><td><code>{_e(v)}</code></td></tr>' for k, v in pairs)
    return f'<table id="reproducibility">{rows}</table>'


def _effects_html(effects: Mapping[str, Mapping[str, Any]]) -> str:
    if not effects:
        return ''
    head = ('<tr><th>condition</th><th>predicted, identified model</th>'
            '<th>predicted, true model</th><th>recorded [95 % CI]</th>'
            '<th>identification error</th><th>sampling error</th></tr>')
    rows = ''.join(
        f'<tr><th>{_e(condition)}</th><td>{e["predicted_identified"]:.3f}</td>'
        f'<td>{e["predicted_true"]:.3f}</td><td>{e["recorded"]:.3f} '
        f'[{e["recorded_ci"][0]:.3f}, {e["recorded_ci"][1]:.3f}]</td>'
        f'<td>{e["identification_error"]:+.3f}</td><td>{e["sampling_error"]:+.3f}</td></tr>'
        for condition, e in effects.items()
    )
    return (
        '<h2>Peak-variance ratio to human-only: predicted and recorded</h2>'
        '<p class="note">Simulated participant: the gains were synthesised for the identified '
        'model; the true model is the simulated one. The gap recorded - predicted (identified) '
        'splits into identification error (true - identified) and sampling error (recorded - '
        f'true).</p><table id="effects">{head}{rows}</table>'
    )


def _display_timing(display: Mapping[str, Any] | None) -> str:
    """One cell of the display's flip timing (:meth:`DisplayNode.flip_report`), or ''."""
    if not display:
        return ''
    age = display['data_age']
    return (f'{display["frames"]} frames at {format_number(display["rate_hz"], digits=4)} Hz, '
            f'{display["flips"]["misses"]} late; {age["median_ms"]:.1f} / {age["p99_ms"]:.1f} / '
            f'{age["max_ms"]:.1f} ms')


def _timing_html(timing: Mapping[str, Mapping[str, Any]]) -> str:
    if not timing:
        return ''
    rows = []
    for block, t in timing.items():
        loop, baseline = t.get('timing'), t.get('baseline')
        period = (f'{loop["period_median_ms"]:.3f} / {loop["period_p99_ms"]:.3f} / '
                  f'{loop["period_max_ms"]:.3f} ms, {loop["misses"]} misses' if loop else
                  'lockstep')
        bare = (f'{baseline["period_p99_ms"]:.3f} ms p99, {baseline["misses"]} misses'
                if baseline else '')
        inputs = '; '.join(
            f'{name} {d["kind"].replace("_", " ")} {d["median_ms"]:.3f} / {d["p99_ms"]:.3f} ms'
            for name, d in t.get('inputs', {}).items()
        )
        rate = t.get('steps_per_s')
        rows.append(
            f'<tr><th>{_e(block)}</th><td>{format_number(rate, digits=4)}</td>'
            f'<td>{_e(period)}</td><td>{_e(bare)}</td><td>{_e(inputs)}</td>'
            f'<td>{_e(_display_timing(t.get("display")))}</td>'
            f'<td>{_e(t.get("timing_warning") or "")}</td></tr>'
        )
    head = ('<tr><th>block</th><th>steps/s</th><th>period median / p99 / max</th>'
            '<th>bare loop (same process)</th><th>inputs: median / p99</th>'
            '<th>display flips; data age median / p99 / max</th><th>warning</th></tr>')
    return f'<h2>Timing</h2><table id="timing">{head}{"".join(rows)}</table>'


def _seconds_between(start: str, end: str) -> float:
    return (dt.datetime.fromisoformat(end) - dt.datetime.fromisoformat(start)).total_seconds()


def participant_wait_s(steps: Mapping[str, Mapping[str, Any]]) -> float | None:
    """Return how long the participant waited between the human-only and the first assisted block.

    From the human-only block's end to the first assisted block's start in ``study.json``: the
    identification and both syntheses, and the next block's start-up. None if either time is
    missing (a study recorded before the steps were timed, or a block done in another run).
    """
    end = steps.get('human_block', {}).get('end_time')
    start = steps.get('block_1', {}).get('start_time')
    return None if end is None or start is None else _seconds_between(end, start)


def _steps_html(steps: Mapping[str, Mapping[str, Any]]) -> str:
    """Return the study's steps with their start, end and duration, and the participant's wait."""
    timed = {name: step for name, step in steps.items() if step.get('end_time')}
    if not timed:
        return ''
    rows = ''.join(
        f'<tr><th>{_e(name)}</th><td>{_e(step["start_time"])}</td><td>{_e(step["end_time"])}'
        f'</td><td>{_seconds_between(step["start_time"], step["end_time"]):.1f} s</td></tr>'
        for name, step in timed.items()
    )
    wait = participant_wait_s(steps)
    said = ('' if wait is None else f'<p id="wait">The participant waited {wait:.1f} s between '
            'the human-only block and the first assisted block.</p>')
    head = '<tr><th>step</th><th>start (UTC)</th><th>end (UTC)</th><th>duration</th></tr>'
    return f'<h2>Study steps</h2>{said}<table id="steps">{head}{rows}</table>'


def _quality_html(quality: Mapping[str, Mapping[str, Any]]) -> str:
    """Return the blocks' data quality: valid analysed reaches, top-up trials, invalid trials."""
    if not quality:
        return ''
    rows = []
    for block, q in quality.items():
        invalid = q.get('invalid', [])
        listed = '; '.join(
            f'trial {fault["trial"]} ({fault["node"]}): {fault["reason"]}' for fault in invalid
        )
        rows.append(
            f'<tr><th>{_e(block)}</th><td>{_e(q.get("quality", "not recorded"))}</td>'
            f'<td>{q.get("valid_analysed", "")}/{q.get("planned_analysed", "")}</td>'
            f'<td>{q.get("top_up", "")}</td><td>{len(invalid)}</td>'
            f'<td>{_e(listed or "none")}</td></tr>'
        )
    head = ('<tr><th>block</th><th>quality</th><th>valid analysed reaches</th>'
            '<th>top-up trials</th><th>invalid trials</th><th>which, marked by, why</th></tr>')
    note = ('<p class="note">Invalid trials are left out of the identification and of every '
            'metric.</p>')
    return f'<h2>Data quality</h2>{note}<table id="quality">{head}{"".join(rows)}</table>'


def render_report(
    *,
    participant: str,
    figures: Mapping[str, Path],
    metrics: Mapping[str, Mapping[str, Any]],
    questionnaires: Mapping[str, Any],
    reproducibility: Mapping[str, Any],
    generated: str | None = None,
    effects: Mapping[str, Mapping[str, Any]] | None = None,
    timing: Mapping[str, Mapping[str, Any]] | None = None,
    pilot_input: str | None = None,
    quality: Mapping[str, Mapping[str, Any]] | None = None,
    steps: Mapping[str, Mapping[str, Any]] | None = None,
) -> str:
    """Return the report as an HTML string (see :func:`write_report` for the arguments)."""
    ordered = [k for k in FIGURE_CAPTIONS if k in figures] + [
        k for k in figures if k not in FIGURE_CAPTIONS
    ]
    figures_html = ''.join(figure_html(k, Path(figures[k])) for k in ordered) or (
        '<p class="note">No figures given.</p>'
    )
    when = generated or dt.datetime.now(dt.UTC).isoformat(timespec='seconds')
    title = f'HVROC study report: participant {participant}'
    pilot = ''
    if pilot_input:
        title = f'PILOT {title}'
        pilot = (
            f'<p class="sim">PILOT: a person drove the simulated mass with the {_e(pilot_input)} '
            'at the screen, without a robot. These are not study data.</p>'
        )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<title>{_e(title)}</title><style>{_CSS}</style></head><body>'
        f'<h1>{_e(title)}</h1>{pilot}<p class="note">Generated {_e(when)}.</p>'
        f'<h2>Figures</h2>{figures_html}'
        f'<h2>Objective metrics per condition</h2>{_metrics_html(metrics)}'
        f'{_effects_html(effects or {})}'
        f'{_quality_html(quality or {})}'
        f'{_steps_html(steps or {})}'
        f'{_timing_html(timing or {})}'
        f'<h2>Questionnaires per condition</h2>{_questionnaires_html(questionnaires)}'
        f'<h2>Reproducibility</h2>{_reproducibility_html(reproducibility)}'
        '</body></html>\n'
    )


def write_report(
    out_dir: str | os.PathLike,
    *,
    participant: str,
    figures: Mapping[str, Path],
    metrics: Mapping[str, Mapping[str, Any]],
    questionnaires: Mapping[str, Any],
    reproducibility: Mapping[str, Any],
    effects: Mapping[str, Mapping[str, Any]] | None = None,
    timing: Mapping[str, Mapping[str, Any]] | None = None,
    pilot_input: str | None = None,
    quality: Mapping[str, Mapping[str, Any]] | None = None,
    steps: Mapping[str, Mapping[str, Any]] | None = None,
) -> Path:
    """Write one self-contained HTML report for a participant and return its path.

    Parameters
    ----------
    out_dir : path
        Directory of the report (created if missing).
    participant : str
        Pseudonym shown in the title (escaped; the file name keeps only ``[A-Za-z0-9-]``).
    figures : mapping of str to Path
        PNG files by key: ``model_vs_data`` (Fig. 2a) and ``conditions`` (Fig. 2b) first, any
        other key after them, captioned by the key.
    metrics : mapping of condition to mapping
        Objective metrics per condition, e.g. the output of
        :func:`hvroc_ros.core.metrics.reach_metrics`; every scalar key is tabulated with its unit
        (variances in cm², end error in mm, times in s), trajectories are listed as not tabulated.
    questionnaires : mapping of condition to scores
        Per condition either a :class:`~hvroc_ros.study.forms.ConditionAnswers` or a mapping
        ``{'tlx': ..., 'usefulness': ..., 'satisfying': ..., 'trust': ..., 'distrust': ...,
        'simulated': bool}``; simulated answers are marked.
    reproducibility : mapping
        Hashes (config, gains, subject, bags), software version, seed, condition order, ...;
        nested mappings are flattened to dotted keys.
    effects : mapping of condition to mapping, optional
        Per assisted condition :func:`hvroc_ros.core.group_stats.effect_gap`'s predicted and
        recorded peak-variance ratios (simulated participants, whose true model is known).
    timing : mapping of block to mapping, optional
        Each block's telemetry (:func:`hvroc_ros.run.summary.telemetry`, from ``session.json``).
    pilot_input : str, optional
        A pilot study's input device: the title and a banner say PILOT, not study data.
    quality : mapping of block to mapping, optional
        Each block's data quality (the run's entry of ``session.json``: ``quality``,
        ``valid_analysed``, ``planned_analysed``, ``top_up``, ``invalid``).
    steps : mapping of step to mapping, optional
        ``study.json``'s steps: those with a ``start_time`` and an ``end_time`` are tabulated,
        with the participant's wait between the human-only and the first assisted block.

    Returns
    -------
    Path
        ``out_dir / report_filename(participant)``, mode 0o600 in a 0o700 folder, written
        atomically; an existing report is replaced (it is derived data).

    Raises
    ------
    ReportError
        If a figure is missing or not a PNG, or the file cannot be written.
    """
    text = render_report(
        participant=participant,
        figures=figures,
        metrics=metrics,
        questionnaires=questionnaires,
        reproducibility=reproducibility,
        effects=effects,
        timing=timing,
        pilot_input=pilot_input,
        quality=quality,
        steps=steps,
    )
    folder = Path(out_dir)
    try:
        private_dir(folder)
        return write_text(folder / report_filename(participant), text)
    except FileError as exc:
        raise ReportError(str(exc)) from None
