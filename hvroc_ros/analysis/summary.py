"""Per-condition objective metrics of segmented trials, and the figures of a session."""

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hvroc_ros.analysis.figures import plot_conditions, plot_trials
from hvroc_ros.analysis.segment import TrialSet
from hvroc_ros.core.human import SubjectParameters, solve_human
from hvroc_ros.core.metrics import reach_metrics
from hvroc_ros.io.files import private_dir


def transition_label(trial_set: TrialSet) -> str:
    """Return e.g. ``-0.12->+0.12`` for a trial set's transition."""
    return f'{trial_set.start:+.2f}->{trial_set.target:+.2f}'


def set_metrics(trial_set: TrialSet) -> dict[str, Any]:
    """Metrics of one trial set (see :func:`hvroc_ros.core.metrics.reach_metrics`), plus t."""
    p, v, f = (trial_set.data[:, :, channel] for channel in range(3))
    metrics = reach_metrics(p, v, trial_set.reach, trial_set.dt, f=f)
    N = trial_set.data.shape[1]
    return {
        'transition': transition_label(trial_set),
        'start': trial_set.start,
        'target': trial_set.target,
        'dt': trial_set.dt,
        't': np.round(np.arange(N) * trial_set.dt, 12).tolist(),
        **metrics,
        'trials': list(trial_set.trials),
        'sources': list(trial_set.sources),
    }


def model_curve(subject: SubjectParameters, trial_set: TrialSet) -> dict[str, Any]:
    """Human-only model moments of ``subject`` on a trial set's grid and reach."""
    N = trial_set.data.shape[1]
    model = solve_human(replace(subject, reach=trial_set.reach, horizon=N))
    moments = model.moments
    return {
        'condition': 'model',
        't': (np.arange(N) * trial_set.dt).tolist(),
        'mean': {'p': moments.mean[:, 0].tolist()},
        'var': {'p': moments.cov[:, 0, 0].tolist()},
    }


def write_session_analysis(
    sets: list[TrialSet], out: Path, subject: SubjectParameters | None = None
) -> dict[str, Any]:
    """Write the figures of every trial set and return the metrics document.

    Figures: ``fig2a_<condition>_<transition>.png`` (trials in gray, mean and variance dashed,
    the human-only model of ``subject`` in red for the human condition) and
    ``fig2b_<transition>.png`` (conditions compared, when a transition has several).
    """
    private_dir(out)
    document: dict[str, Any] = {'conditions': {}, 'figures': []}
    by_transition: dict[str, list[dict[str, Any]]] = {}
    for trial_set in sets:
        metrics = set_metrics(trial_set)
        label = metrics['transition']
        document['conditions'].setdefault(trial_set.condition, {})[label] = metrics
        model = None
        if subject is not None and trial_set.condition == 'human':
            model = model_curve(subject, trial_set)
        name = f'fig2a_{trial_set.condition}_{label.replace(">", "")}.png'
        plot_trials(
            out / name,
            np.asarray(metrics['t']),
            trial_set.data[:, :, 0],
            title=f'{trial_set.condition}, {label} m ({len(trial_set.trials)} trials)',
            model=model,
        )
        document['figures'].append(name)
        by_transition.setdefault(label, []).append({
            'condition': trial_set.condition,
            't': metrics['t'],
            'mean': {'p': metrics['mean_p']},
            'var': {'p': metrics['var_p']},
        })
    for label, curves in by_transition.items():
        if len(curves) > 1:
            name = f'fig2b_{label.replace(">", "")}.png'
            plot_conditions(out / name, curves)
            document['figures'].append(name)
    return document
