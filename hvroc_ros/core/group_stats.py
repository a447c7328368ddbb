"""Paired statistics across participants: the paper's four findings and the questionnaire scales.

Pure numpy/scipy. Each comparison is paired (one value per participant and condition): the
Wilcoxon signed-rank test and the paired t-test on the differences d = transform(a) - transform(b)
(variances on log scale, so that a ratio is a difference), with the effect sizes Cohen's d_z
(mean / sd of d) and the matched-pairs rank-biserial correlation, each with a percentile bootstrap
confidence interval over participants. p-values of a family are Holm-corrected per test kind.

The findings (paper, Discussion; docs/science.md, 'Group statistics') as paired comparisons:

1. both assisted conditions lower the peak position variance below human-only
   (high < human, low < human; one-sided);
2. "low" has a lower peak variance than "high" (low < high; one-sided);
3. both reach the target sooner than human-only (time to target high < human, low < human);
4. both keep an endpoint variance similar to human-only: an equivalence claim, tested by two
   one-sided tests (TOST) on the log ratio with the margin ``ln EQUIVALENCE_RATIO`` (an assumption:
   a ratio within 1/1.5 .. 1.5; with 75 reaches per block one block's variance alone is
   uncertain by about +-16 %, so a margin of 1.25 could hardly ever be shown).

A finding is detected when every one of its comparisons is significant after Holm correction.
"""

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy  # its subpackages load on first use: the CLI starts without them

from hvroc_ros.core.exceptions import ParameterError

ALPHA = 0.05
EQUIVALENCE_RATIO = 1.5
BOOTSTRAP_RESAMPLES = 2000
MIN_PARTICIPANTS = 2
ALTERNATIVES = ('less', 'greater', 'two-sided', 'equivalent')


@dataclass(frozen=True)
class Comparison:
    """One paired comparison of a metric between two conditions.

    Attributes
    ----------
    key : str
        Identifier, e.g. ``F1 peak_var_p high<human``.
    finding : str
        ``F1`` .. ``F4``, or ``scale`` for a questionnaire scale.
    metric : str
    condition, reference : str
        d = transform(condition) - transform(reference).
    log : bool
        Compare on log scale (variances).
    alternative : str
        ``less`` (d < 0), ``greater``, ``two-sided`` or ``equivalent`` (|d| < margin, TOST).
    """

    key: str
    finding: str
    metric: str
    condition: str
    reference: str
    log: bool
    alternative: str


def _comparison(finding: str, metric: str, condition: str, reference: str, log: bool,
                alternative: str) -> Comparison:
    sign = {'less': '<', 'greater': '>', 'two-sided': 'vs', 'equivalent': '~'}[alternative]
    key = f'{finding} {metric} {condition}{sign}{reference}'
    return Comparison(key, finding, metric, condition, reference, log, alternative)


FINDINGS: tuple[Comparison, ...] = (
    _comparison('F1', 'peak_var_p', 'high', 'human', True, 'less'),
    _comparison('F1', 'peak_var_p', 'low', 'human', True, 'less'),
    _comparison('F2', 'peak_var_p', 'low', 'high', True, 'less'),
    _comparison('F3', 'time_to_target', 'high', 'human', False, 'less'),
    _comparison('F3', 'time_to_target', 'low', 'human', False, 'less'),
    _comparison('F4', 'end_var_p', 'high', 'human', True, 'equivalent'),
    _comparison('F4', 'end_var_p', 'low', 'human', True, 'equivalent'),
)
FINDING_NAMES = {
    'F1': 'both assisted conditions lower the peak position variance below human-only',
    'F2': '"low" has a lower peak position variance than "high"',
    'F3': 'both assisted conditions reach the target sooner than human-only',
    'F4': 'both keep an endpoint variance similar to human-only (TOST, ratio within 1/1.5..1.5)',
}
SCALES = ('tlx', 'usefulness', 'satisfying', 'trust', 'distrust')


def scale_comparisons(scales: Sequence[str] = SCALES) -> tuple[Comparison, ...]:
    """Return the two-sided high-vs-low comparison of each questionnaire scale."""
    return tuple(_comparison('scale', name, 'high', 'low', False, 'two-sided') for name in scales)


def holm(p_values: Sequence[float]) -> np.ndarray:
    """Holm step-down adjusted p-values (same order as given; NaN stays NaN, not counted).

    Parameters
    ----------
    p_values : (K,) sequence of float

    Returns
    -------
    (K,) ndarray
        min(1, max over j <= i of (m - j) p_(j)) for the i-th smallest p, m finite p-values.
    """
    p = np.asarray(p_values, dtype=float)
    adjusted = np.full(p.shape, np.nan)
    finite = np.flatnonzero(np.isfinite(p))
    order = finite[np.argsort(p[finite], kind='stable')]
    m = order.size
    running = 0.0
    for rank, index in enumerate(order):
        running = max(running, (m - rank) * p[index])
        adjusted[index] = min(1.0, running)
    return adjusted


def rank_biserial(d: np.ndarray) -> float:
    """Matched-pairs rank-biserial correlation (W+ - W-) / (W+ + W-) of differences d (P,).

    Zero differences are dropped (Wilcoxon's convention); ties get average ranks. NaN if all zero.
    """
    d = np.asarray(d, dtype=float)
    d = d[d != 0]
    if d.size == 0:
        return float('nan')
    ranks = scipy.stats.rankdata(np.abs(d))
    positive, negative = ranks[d > 0].sum(), ranks[d < 0].sum()
    return float((positive - negative) / (positive + negative))


def cohen_dz(d: np.ndarray) -> float:
    """Cohen's d_z = mean(d) / sd(d) (ddof 1) of paired differences d (P,); NaN if sd is 0."""
    d = np.asarray(d, dtype=float)
    sd = d.std(ddof=1)
    return float(d.mean() / sd) if sd > 0 else float('nan')


def bootstrap_ci(
    d: np.ndarray, statistic: Callable[[np.ndarray], float], rng: np.random.Generator, *,
    resamples: int = BOOTSTRAP_RESAMPLES, level: float = 0.95,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic(d)`` over participants.

    Participants are resampled with replacement; resamples where the statistic is NaN are left
    out.

    Parameters
    ----------
    d : (P,) ndarray
    statistic : callable of a (P,) ndarray to float
    rng : numpy.random.Generator
    resamples : int
    level : float

    Returns
    -------
    (low, high) : tuple of float
        NaN, NaN when no resample gives a finite value.
    """
    d = np.asarray(d, dtype=float)
    indices = rng.integers(0, d.size, size=(resamples, d.size))
    values = np.array([statistic(d[row]) for row in indices])
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float('nan'), float('nan')
    return percentile_interval(values, level)


def percentile_interval(values: np.ndarray, level: float) -> tuple[float, float]:
    """Return the central ``level`` interval of bootstrap ``values`` (K,) by percentiles."""
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(values, [tail, 100 - tail])
    return float(low), float(high)


def _wilcoxon(d: np.ndarray, alternative: str) -> tuple[float, float]:
    """Return (W+, p) of the signed-rank test of d; (nan, nan) if every d is zero."""
    if not np.any(d != 0):
        return float('nan'), float('nan')
    result = scipy.stats.wilcoxon(d, alternative=alternative, zero_method='wilcox')
    positive = float(scipy.stats.rankdata(np.abs(d[d != 0]))[d[d != 0] > 0].sum())
    return positive, float(result.pvalue)


def _ttest(d: np.ndarray, alternative: str) -> tuple[float, float]:
    """Return (t, p) of the one-sample t-test of d against 0; (nan, nan) if sd is 0."""
    if d.std(ddof=1) == 0:
        return float('nan'), float('nan')
    result = scipy.stats.ttest_1samp(d, 0.0, alternative=alternative)
    return float(result.statistic), float(result.pvalue)


def paired_test(
    a: np.ndarray, b: np.ndarray, comparison: Comparison, rng: np.random.Generator,
    *, margin: float = float(np.log(EQUIVALENCE_RATIO)), resamples: int = BOOTSTRAP_RESAMPLES,
) -> dict:
    """Wilcoxon signed-rank and paired t-test of a (P,) against b (P,), with effect sizes.

    For ``equivalent`` both tests are TOST: p = max(p of d + margin > 0, p of d - margin < 0).

    Returns
    -------
    dict
        ``key, finding, metric, condition, reference, alternative, log, n, mean_difference,
        ratio`` (exp of the mean log difference, log comparisons only), ``wilcoxon_W`` (W+ of d),
        ``wilcoxon_p``, ``t``, ``df``, ``t_p``, ``cohen_dz`` with ``cohen_dz_ci``,
        ``rank_biserial`` with ``rank_biserial_ci`` (95 % percentile bootstrap).

    With fewer than MIN_PARTICIPANTS pairs with values every statistic is NaN (not significant).

    Raises
    ------
    ParameterError
        Lengths that differ.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ParameterError(f'{comparison.key}: paired values must be two (P,) arrays')
    keep = np.isfinite(a) & np.isfinite(b)
    if comparison.log:
        keep &= (a > 0) & (b > 0)
    a, b = a[keep], b[keep]
    d = np.log(a) - np.log(b) if comparison.log else a - b
    if d.size < MIN_PARTICIPANTS:  # e.g. a time to target that no participant's mean reached
        return _untestable(comparison, d)
    if comparison.alternative == 'equivalent':
        (w_low, p_low), (t_low, tp_low) = _wilcoxon(d + margin, 'greater'), _ttest(d + margin,
                                                                                  'greater')
        (w_high, p_high), (t_high, tp_high) = _wilcoxon(d - margin, 'less'), _ttest(d - margin,
                                                                                   'less')
        wilcoxon = (min(w_low, w_high), max(p_low, p_high))
        ttest = (t_low if tp_low >= tp_high else t_high, max(tp_low, tp_high))
    else:
        wilcoxon, ttest = _wilcoxon(d, comparison.alternative), _ttest(d, comparison.alternative)
    return {
        'key': comparison.key,
        'finding': comparison.finding,
        'metric': comparison.metric,
        'condition': comparison.condition,
        'reference': comparison.reference,
        'alternative': comparison.alternative,
        'log': comparison.log,
        'n': int(d.size),
        'mean_difference': float(d.mean()),
        'ratio': float(np.exp(d.mean())) if comparison.log else None,
        'wilcoxon_W': wilcoxon[0],
        'wilcoxon_p': wilcoxon[1],
        't': ttest[0],
        'df': int(d.size - 1),
        't_p': ttest[1],
        'cohen_dz': cohen_dz(d),
        'cohen_dz_ci': bootstrap_ci(d, cohen_dz, rng, resamples=resamples),
        'rank_biserial': rank_biserial(d),
        'rank_biserial_ci': bootstrap_ci(d, rank_biserial, rng, resamples=resamples),
    }


def _untestable(comparison: Comparison, d: np.ndarray) -> dict:
    nan = float('nan')
    return {
        'key': comparison.key, 'finding': comparison.finding, 'metric': comparison.metric,
        'condition': comparison.condition, 'reference': comparison.reference,
        'alternative': comparison.alternative, 'log': comparison.log, 'n': int(d.size),
        'mean_difference': float(d.mean()) if d.size else nan, 'ratio': None,
        'wilcoxon_W': nan, 'wilcoxon_p': nan, 't': nan, 'df': max(int(d.size) - 1, 0),
        't_p': nan, 'cohen_dz': nan, 'cohen_dz_ci': (nan, nan), 'rank_biserial': nan,
        'rank_biserial_ci': (nan, nan),
    }


def column(table: Mapping[str, Mapping[str, Mapping[str, float]]], metric: str,
           condition: str) -> np.ndarray:
    """Return ``table[participant][condition][metric]`` per participant (P,), NaN if missing."""
    return np.array([
        float(by_condition.get(condition, {}).get(metric, np.nan))
        for by_condition in table.values()
    ])


def group_statistics(
    table: Mapping[str, Mapping[str, Mapping[str, float]]],
    comparisons: Sequence[Comparison],
    rng: np.random.Generator,
    *, alpha: float = ALPHA, resamples: int = BOOTSTRAP_RESAMPLES,
) -> dict:
    """Every comparison across participants, Holm-corrected over the family, and the findings.

    Parameters
    ----------
    table : mapping participant -> condition -> metric -> value
    comparisons : sequence of Comparison
        The family (e.g. FINDINGS + scale_comparisons()).
    rng : numpy.random.Generator
        For the bootstrap intervals.
    alpha : float

    Returns
    -------
    dict
        ``tests`` (list of :func:`paired_test` dicts plus ``wilcoxon_p_holm``, ``t_p_holm``,
        ``significant_wilcoxon``, ``significant_t``), ``findings`` (id -> ``{name,
        detected_wilcoxon, detected_t}``), ``alpha``, ``participants``.
    """
    tests = [
        paired_test(column(table, c.metric, c.condition), column(table, c.metric, c.reference),
                    c, rng, resamples=resamples)
        for c in comparisons
    ]
    for kind in ('wilcoxon', 't'):
        adjusted = holm([test[f'{kind}_p'] for test in tests])
        for test, value in zip(tests, adjusted, strict=True):
            test[f'{kind}_p_holm'] = float(value)
            test[f'significant_{kind}'] = bool(value < alpha)
    findings = {}
    for finding in dict.fromkeys(c.finding for c in comparisons if c.finding != 'scale'):
        members = [test for test in tests if test['finding'] == finding]
        findings[finding] = {
            'name': FINDING_NAMES.get(finding, finding),
            'detected_wilcoxon': all(test['significant_wilcoxon'] for test in members),
            'detected_t': all(test['significant_t'] for test in members),
        }
    return {'alpha': alpha, 'participants': list(table), 'tests': tests, 'findings': findings}


def ratio_ci(
    trials: np.ndarray, reference: np.ndarray, rng: np.random.Generator,
    *, resamples: int = BOOTSTRAP_RESAMPLES, level: float = 0.95,
) -> tuple[float, float, float]:
    """Return the recorded peak-variance ratio of two blocks with a bootstrap interval.

    Parameters
    ----------
    trials, reference : (M, N) and (M', N) ndarray
        Positions of the trials of the condition and of the reference (human-only) block.
    rng : numpy.random.Generator

    Returns
    -------
    (ratio, low, high) : tuple of float
        max_t var(trials) / max_t var(reference) and its percentile interval (trials of each
        block resampled with replacement, independently).
    """
    def peak(p: np.ndarray) -> float:
        return float(p.var(axis=0, ddof=1).max())

    ratio = peak(trials) / peak(reference)
    values = np.empty(resamples)
    for index in range(resamples):
        a = trials[rng.integers(0, trials.shape[0], trials.shape[0])]
        b = reference[rng.integers(0, reference.shape[0], reference.shape[0])]
        values[index] = peak(a) / peak(b)
    return (float(ratio), *percentile_interval(values, level))


def effect_gap(
    predicted_identified: float, predicted_true: float, trials: np.ndarray,
    reference: np.ndarray, rng: np.random.Generator, *, resamples: int = BOOTSTRAP_RESAMPLES,
) -> dict[str, Any]:
    """Return a block's recorded peak-variance ratio beside its two predictions, gap split.

    Parameters
    ----------
    predicted_identified, predicted_true : float
        The ratio the gains give with the identified model (what the synthesis optimised) and
        with the true (simulated) model, from the exact coupled moments.
    trials, reference : (M, N) and (M', N) ndarray
        Positions of the block's trials and of the human-only block's.
    rng : numpy.random.Generator
        Drives the bootstrap of :func:`ratio_ci`.

    Returns
    -------
    dict
        ``predicted_identified``, ``predicted_true``, ``recorded``, ``recorded_ci`` (95 %),
        ``identification_error`` = predicted_true - predicted_identified and
        ``sampling_error`` = recorded - predicted_true (their sum is the whole gap).
    """
    ratio, low, high = ratio_ci(trials, reference, rng, resamples=resamples)
    return {
        'predicted_identified': predicted_identified, 'predicted_true': predicted_true,
        'recorded': ratio, 'recorded_ci': [low, high],
        'identification_error': predicted_true - predicted_identified,
        'sampling_error': ratio - predicted_true,
    }
