"""Figures like the paper's Fig. 2: mean and variance of the position over one reach."""

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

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
    figure.savefig(path, dpi=120)
    plt.close(figure)
