"""Figures like the paper's Fig. 2: mean and variance of the position over one reach."""

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hvroc_ros.io.files import atomic_writer

_STYLES = {
    'human': {'color': 'tab:red', 'linestyle': '-'},
    'high': {'color': 'tab:blue', 'linestyle': '-'},
    'low': {'color': 'tab:blue', 'linestyle': ':'},
    'assisted': {'color': 'tab:blue', 'linestyle': '--'},
}


def _pyplot():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _save(figure: Any, path: str | Path) -> None:
    """Write ``figure`` as PNG through the private atomic writer, then free it."""
    try:
        with atomic_writer(path) as stream:
            figure.savefig(stream, dpi=120, format='png')
    finally:
        _pyplot().close(figure)


def plot_conditions(path: str | Path, curves: Sequence[dict[str, Any]]) -> None:
    """Write a PNG of mean and variance of p for several conditions (paper Fig. 2b).

    Parameters
    ----------
    path : str or Path
        PNG to write.
    curves : sequence of dict
        Each with ``condition``, ``t`` (s), ``mean['p']`` (m) and ``var['p']`` (m^2), as written
        by ``hvroc simulate --json``.
    """
    plt = _pyplot()
    figure, (mean_axis, var_axis) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    for curve in curves:
        style = _STYLES.get(curve['condition'], {'color': 'black', 'linestyle': '-'})
        t = np.asarray(curve['t'])
        mean_axis.plot(t, 100 * np.asarray(curve['mean']['p']), label=curve['condition'], **style)
        var_axis.plot(t, 1e4 * np.asarray(curve['var']['p']), label=curve['condition'], **style)
    mean_axis.set_ylabel('mean of p [cm]')
    var_axis.set_ylabel('variance of p [cm²]')
    var_axis.set_xlabel('time since reach start [s]')
    mean_axis.set_title('Position over one reach (displacement frame)')
    mean_axis.legend(loc='lower right')
    for axis in (mean_axis, var_axis):
        axis.grid(alpha=0.3)
    figure.tight_layout()
    _save(figure, path)


def plot_trials(
    path: str | Path,
    t: np.ndarray,
    trials_p: np.ndarray,
    *,
    title: str,
    model: dict[str, Any] | None = None,
) -> None:
    """Write a PNG like the paper's Fig. 2a: trials, their mean and variance, a model overlay.

    Parameters
    ----------
    path : str or Path
    t : (N,) ndarray
        Time since the trial's start [s].
    trials_p : (M, N) ndarray
        Positions [m], each re-referenced to its trial's start.
    title : str
    model : dict, optional
        ``mean['p']`` and ``var['p']`` of a model on the same grid (``hvroc simulate --json``),
        drawn in red.
    """
    plt = _pyplot()
    figure, (mean_axis, var_axis) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    for trial in trials_p:
        mean_axis.plot(t, 100 * trial, color='0.75', linewidth=0.8)
    mean_axis.plot(t, 100 * trials_p.mean(axis=0), 'k--', label=f'data mean ({len(trials_p)})')
    var_axis.plot(t, 1e4 * trials_p.var(axis=0, ddof=1), 'k--', label='data variance')
    if model is not None:
        mean_axis.plot(t, 100 * np.asarray(model['mean']['p']), color='tab:red', label='model')
        var_axis.plot(t, 1e4 * np.asarray(model['var']['p']), color='tab:red', label='model')
    mean_axis.set_ylabel('p [cm]')
    var_axis.set_ylabel('variance of p [cm²]')
    var_axis.set_xlabel('time since trial start [s]')
    mean_axis.set_title(title)
    for axis in (mean_axis, var_axis):
        axis.legend(loc='best')
        axis.grid(alpha=0.3)
    figure.tight_layout()
    _save(figure, path)


def plot_paired(
    path: str | Path, values: dict[str, np.ndarray], *, title: str, ylabel: str,
    log: bool = False,
) -> None:
    """Write a PNG of one metric per participant across conditions.

    A gray line per participant, the group mean in black.

    Parameters
    ----------
    path : str or Path
    values : dict condition -> (P,) ndarray
        The same participants in the same order under every condition (NaN: not drawn).
    title, ylabel : str
    log : bool
        Logarithmic y axis (variances).
    """
    plt = _pyplot()
    names = list(values)
    table = np.column_stack([np.asarray(values[name], dtype=float) for name in names])
    figure, axis = plt.subplots(figsize=(4.8, 3.8))
    x = np.arange(len(names))
    for row in table:
        axis.plot(x, row, color='0.6', marker='o', markersize=3, linewidth=1)
    axis.plot(x, np.nanmean(table, axis=0), color='black', marker='s', linewidth=2.5,
              label=f'mean of {table.shape[0]} participants')
    axis.set_xticks(x, names)
    axis.set_title(title, fontsize=10)
    axis.set_ylabel(ylabel)
    if log:
        axis.set_yscale('log')
    axis.legend(fontsize=8)
    figure.tight_layout()
    _save(figure, path)


def plot_power(path: str | Path, rows: Sequence[dict[str, Any]]) -> None:
    """Write a PNG of power against participants, one panel per finding, a line per reach count.

    Parameters
    ----------
    path : str or Path
    rows : sequence of dict
        ``participants, reaches, finding, test, power, ci`` (the Wilcoxon rows are drawn).
    """
    plt = _pyplot()
    findings = sorted({row['finding'] for row in rows})
    figure, axes = plt.subplots(1, len(findings), figsize=(3.2 * len(findings), 3.2),
                                sharey=True, squeeze=False)
    for axis, finding in zip(axes[0], findings, strict=True):
        for reaches in sorted({row['reaches'] for row in rows}):
            chosen = sorted((r for r in rows if r['finding'] == finding and r['reaches'] == reaches
                             and r['test'] == 'wilcoxon'), key=lambda r: r['participants'])
            x = [r['participants'] for r in chosen]
            y = np.array([r['power'] for r in chosen])
            low = np.array([r['ci'][0] for r in chosen])
            high = np.array([r['ci'][1] for r in chosen])
            axis.errorbar(x, y, yerr=[y - low, high - y], marker='o', capsize=3,
                          label=f'{reaches} reaches')
        axis.axhline(0.8, color='0.7', linestyle='--', linewidth=1)
        axis.set_title(finding)
        axis.set_xlabel('participants')
        axis.set_ylim(-0.02, 1.02)
    axes[0][0].set_ylabel('power (Wilcoxon, Holm, alpha 0.05)')
    axes[0][-1].legend(fontsize=8)
    figure.tight_layout()
    _save(figure, path)


def plot_parity(path: str | Path, bag: str | Path, document: dict[str, Any]) -> None:
    """Write a PNG of parity: applied and published force over time, and their scatter.

    ``document`` is :func:`hvroc_ros.analysis.parity.bag_parity` of ``bag``; the left panel
    shows two seconds of the session's middle, the right one published against the applied
    force shifted by the lag, with the fitted line.
    """
    from hvroc_ros.analysis.parity import read_parity

    recording = read_parity(bag)
    applied, published = recording.applied, recording.published
    figures = document['session']
    lag_ns = round(figures['lag_s'] * 1e9)
    middle = (published.time_ns[0] + published.time_ns[-1]) // 2
    shown = (published.time_ns >= middle - 1_000_000_000) & (published.time_ns < middle + 10**9)
    times = published.time_ns[shown]
    grid = np.arange(times[0], times[-1], 1_000_000)
    plt = _pyplot()
    figure, (series_axis, scatter_axis) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    series_axis.plot((grid - grid[0]) * 1e-9, applied.held(grid), color='tab:red',
                     label='applied at the flange')
    series_axis.plot((times - grid[0]) * 1e-9, published.force[shown], color='tab:blue',
                     linewidth=0.8, label='published by the bridge')
    series_axis.set_xlabel('time [s]')
    series_axis.set_ylabel('force along the task axis [N]')
    series_axis.legend(loc='best')
    aligned = applied.held(published.time_ns - lag_ns)
    scatter_axis.plot(aligned, published.force, '.', markersize=1.5, color='tab:blue')
    limits = np.array([np.nanmin(aligned), np.nanmax(aligned)])
    scatter_axis.plot(limits, figures['gain'] * limits + figures['bias_n'], color='black',
                      label=f'gain {figures["gain"]:.3f}, bias {figures["bias_n"]:+.2f} N')
    scatter_axis.plot(limits, limits, ':', color='grey', label='ideal')
    scatter_axis.set_xlabel(f'applied, {1e3 * figures["lag_s"]:.0f} ms earlier [N]')
    scatter_axis.set_ylabel('published [N]')
    scatter_axis.legend(loc='upper left')
    for axis in (series_axis, scatter_axis):
        axis.grid(alpha=0.3)
    figure.suptitle(f'Parity: {Path(bag).name}')
    figure.tight_layout()
    _save(figure, path)
