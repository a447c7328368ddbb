"""Group statistics against values computed by hand."""

import math

import numpy as np
import pytest

from hvroc_ros.core.group_stats import (
    Comparison,
    bootstrap_ci,
    cohen_dz,
    effect_gap,
    group_statistics,
    holm,
    paired_test,
    rank_biserial,
)

# d = a - b = [1, 2, -0.5, 3, 1.5]: ranks of |d| are 2, 4, 1, 5, 3.
A = np.array([11.0, 12.0, 9.5, 13.0, 11.5])
B = np.full(5, 10.0)
TWO_SIDED = Comparison('x', 'F9', 'm', 'a', 'b', False, 'two-sided')


def t_cdf_4(t: float) -> float:
    """Student t CDF with 4 degrees of freedom (closed form)."""
    x = t / math.sqrt(4 + t * t)
    return 0.5 + 0.75 * x * (1 - x * x / 3)


def test_wilcoxon_and_t_equal_the_hand_computed_values():
    result = paired_test(A, B, TWO_SIDED, np.random.default_rng(0), resamples=50)
    # W+ = 2 + 4 + 5 + 3 = 14, W- = 1; exact P(W+ >= 14) = 2 / 32 (subsets summing to 0 or 1).
    assert result['wilcoxon_W'] == 14
    assert result['wilcoxon_p'] == pytest.approx(2 * 2 / 32)
    # mean 1.4, sd sqrt(6.7 / 4), t = 1.4 / (sd / sqrt 5)
    t = 1.4 / (math.sqrt(6.7 / 4) / math.sqrt(5))
    assert result['t'] == pytest.approx(t, rel=1e-12)
    assert result['t_p'] == pytest.approx(2 * (1 - t_cdf_4(t)), rel=1e-9)
    assert result['cohen_dz'] == pytest.approx(1.4 / math.sqrt(6.7 / 4))
    assert result['rank_biserial'] == pytest.approx((14 - 1) / 15)
    one_sided = paired_test(A, B, Comparison('y', 'F9', 'm', 'a', 'b', False, 'greater'),
                            np.random.default_rng(0), resamples=10)
    assert one_sided['wilcoxon_p'] == pytest.approx(2 / 32)
    assert one_sided['t_p'] == pytest.approx(1 - t_cdf_4(t), rel=1e-9)


def test_log_comparison_is_a_ratio_and_tost_takes_the_larger_one_sided_p():
    a, b = np.array([2.0, 4.0, 1.0, 3.0]), np.array([1.0, 2.0, 1.0, 2.0])
    less = paired_test(a, b, Comparison('r', 'F9', 'v', 'a', 'b', True, 'less'),
                       np.random.default_rng(0), resamples=10)
    d = np.log(a / b)
    assert less['ratio'] == pytest.approx(math.exp(d.mean()))
    # TOST with margin ln 1.5 on d: max of the p of d + m > 0 and of d - m < 0.
    m = math.log(1.5)
    tost = paired_test(a, b, Comparison('e', 'F9', 'v', 'a', 'b', True, 'equivalent'),
                       np.random.default_rng(0), resamples=10)
    se = d.std(ddof=1) / 2
    import scipy.stats

    p_low = scipy.stats.t.sf((d.mean() + m) / se, 3)
    p_high = scipy.stats.t.cdf((d.mean() - m) / se, 3)
    assert tost['t_p'] == pytest.approx(max(p_low, p_high), rel=1e-9)


def test_holm_equals_the_hand_computed_step_down():
    assert holm([0.01, 0.04, 0.03, 0.20]).tolist() == pytest.approx([0.04, 0.09, 0.09, 0.20])
    adjusted = holm([0.5, float('nan'), 0.01])
    assert adjusted[0] == pytest.approx(0.5) and math.isnan(adjusted[1])
    assert adjusted[2] == pytest.approx(0.02)


def test_effect_sizes_and_bootstrap_interval():
    d = A - B
    assert rank_biserial(np.array([0.0, 1.0, -2.0])) == pytest.approx((1 - 2) / 3)
    assert cohen_dz(np.array([1.0, 1.0])) != cohen_dz(np.array([1.0, 1.0]))  # NaN: sd 0
    low, high = bootstrap_ci(d, cohen_dz, np.random.default_rng(1), resamples=500)
    assert low < cohen_dz(d) < high
    assert bootstrap_ci(d, cohen_dz, np.random.default_rng(1), resamples=500) == (low, high)


def test_group_statistics_correct_the_family_and_decide_the_findings():
    table = {f'P{i}': {'a': {'m': 11.0 + i}, 'b': {'m': 10.0 + 0.01 * i}} for i in range(8)}
    comparisons = (Comparison('k1', 'F1', 'm', 'a', 'b', False, 'greater'),
                   Comparison('k2', 'F1', 'm', 'b', 'a', False, 'greater'))
    stats = group_statistics(table, comparisons, np.random.default_rng(0), resamples=20)
    first, second = stats['tests']
    assert first['wilcoxon_p'] == pytest.approx(1 / 256)  # all 8 differences positive
    assert first['wilcoxon_p_holm'] == pytest.approx(2 / 256)
    assert first['significant_wilcoxon'] and not second['significant_wilcoxon']
    assert stats['findings']['F1']['detected_wilcoxon'] is False  # needs both comparisons


def test_the_effect_gap_adds_up_to_recorded_minus_predicted():
    rng = np.random.default_rng(4)
    reference = rng.normal(0.0, [0.0, 2.0, 1.0], size=(60, 3))  # peak variance about 4
    trials = rng.normal(0.0, [0.0, 1.0, 0.5], size=(60, 3))  # about 1
    recorded = trials[:, 1].var(ddof=1) / reference[:, 1].var(ddof=1)
    gap = effect_gap(0.6, 0.4, trials, reference, np.random.default_rng(0), resamples=200)
    assert gap['recorded'] == pytest.approx(recorded)
    assert gap['recorded_ci'][0] < recorded < gap['recorded_ci'][1]
    assert gap['identification_error'] == pytest.approx(-0.2)
    assert gap['sampling_error'] == pytest.approx(recorded - 0.4)
    assert gap['identification_error'] + gap['sampling_error'] == pytest.approx(recorded - 0.6)
