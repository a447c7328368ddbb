import multiprocessing
from dataclasses import replace

import numpy as np
import pytest

from hvroc_ros.core.automation import (
    AutomationGains,
    automation_estimator,
    automation_lqr,
    coupled_loop,
)
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.core.human import solve_human
from hvroc_ros.core.hvroc import (
    HvrocSettings,
    end_variance_floor,
    evaluate,
    human_reference,
    synthesize,
    synthesize_variants,
)
from hvroc_ros.core.metrics import time_to_target
from hvroc_ros.core.moments import propagate_moments
from hvroc_ros.core.montecarlo import sample_coupled_trials
from hvroc_ros.io.hvroc_config import HvrocConfigError, load_hvroc_settings, load_hvroc_variants
from hvroc_ros.io.paths import config_file
from test.core.reference import PAPER_SUBJECT, SUBJECT_N100

# s, the human-alone model's time to target (N = 100), the bar both variants must beat.
HUMAN_TIME_TO_TARGET = 0.97


@pytest.fixture(scope='module')
def model():
    return solve_human(PAPER_SUBJECT)


def _fixed_gains(model, running=(1e5, 0.0), terminal=(1e7, 1e4)):
    K_A = automation_estimator(
        model.plant, model.problem, model.solution.L, model.moments, np.array([1e-4, 1e-3])
    )
    L_A = automation_lqr(model.plant, np.array(running), np.array(terminal), 100)
    return AutomationGains(L_A, K_A, model.solution.L)


def test_zero_automation_reproduces_human_alone_moments_exactly(model):
    gains = _fixed_gains(model)
    gains = AutomationGains(np.zeros_like(gains.L_A), gains.K_A, gains.L_H)
    coupled = propagate_moments(
        coupled_loop(model.plant, model.problem, model.solution.L, model.solution.K, gains)
    )
    # Equal to round-off: the 15 x 15 products sum in another order than the 10 x 10 ones, so an
    # entry that is a difference of larger ones keeps the round-off of those (about 1e-12 of an
    # entry near 1e-3 at sample 61), not of itself: the bound is relative to each sample's largest.
    np.testing.assert_allclose(coupled.mean[:, :10], model.moments.mean, rtol=1e-12, atol=1e-15)
    scale = np.abs(model.moments.cov).max(axis=(1, 2))[:, np.newaxis, np.newaxis]
    assert np.all(np.abs(coupled.cov[:, :10, :10] - model.moments.cov) <= 1e-12 * scale)


def test_human_reference_values(model):
    reference = human_reference(model)
    assert reference.var_mid == pytest.approx(SUBJECT_N100['var_p_mid'], rel=1e-4)
    assert reference.var_end == pytest.approx(SUBJECT_N100['var_p_end'], rel=1e-4)
    assert reference.end_error == pytest.approx(SUBJECT_N100['end_error'], rel=1e-4)
    assert reference.effort == pytest.approx(SUBJECT_N100['sum_E_uH2'], rel=1e-3)


def test_coupled_moments_match_coupled_monte_carlo(model):
    gains = _fixed_gains(model)
    exact = propagate_moments(
        coupled_loop(model.plant, model.problem, model.solution.L, model.solution.K, gains)
    )
    n_trials = 20_000
    trials = sample_coupled_trials(
        model.plant, model.problem, model.solution.L, model.solution.K, gains, n_trials,
        np.random.default_rng(11),
    )
    # The automation must change the loop, or the test would not test the coupling.
    assert exact.cov[50, 0, 0] < 0.8 * model.moments.cov[50, 0, 0]
    for index, name in enumerate(('p', 'v', 'f')):
        samples = trials.x[1:, index]
        variance = exact.cov[1:, index, index]
        z = np.abs(samples.mean(axis=1) - exact.mean[1:, index]) / np.sqrt(variance / n_trials)
        assert z.max() < 4.5, f'{name}: mean off by {z.max():.2f} standard errors'
        ratio = samples.var(axis=1, ddof=1) / variance
        assert np.max(np.abs(ratio - 1)) < 0.05, f'{name}: variance ratio off by {ratio}'


def test_lqr_weight_scaling_leaves_gains_unchanged(model):
    base = automation_lqr(model.plant, np.array([1e5, 1.0]), np.array([1e7, 1e4]), 100)
    scaled = automation_lqr(
        model.plant, np.array([1e8, 1e3]), np.array([1e10, 1e7]), 100, r_A=1e3
    )
    np.testing.assert_allclose(scaled, base, rtol=1e-9)


def test_end_variance_floor_for_force_input_and_for_mass_input(model):
    sigma = PAPER_SUBJECT.sigma
    dt, mass = 0.01, 50.0
    # B_A = e_f: three transitions (f -> v -> p); noise on p, v (through dt) and f (dt^2 / m).
    expected = (
        3 * sigma[0] ** 2 + (dt**2 + (2 * dt) ** 2) * sigma[1] ** 2
        + (dt * dt / mass) ** 2 * sigma[2] ** 2
    )
    # Third term: f noise two transitions before the end reaches p through v.
    assert end_variance_floor(model.plant, model.problem.Omega_xi) == pytest.approx(
        expected, rel=1e-9
    )
    B_A = np.zeros((5, 1))
    B_A[1, 0] = dt / mass
    on_mass = replace(model.plant, B_A=B_A)
    floor = end_variance_floor(on_mass, model.problem.Omega_xi)
    # For the paper's subject, 2 sigma_1^2 / Omega_N,human = 0.0263 (docs/science.md,
    # 'HVROC synthesis').
    assert floor / SUBJECT_N100['var_p_end'] == pytest.approx(0.0263, abs=5e-4)


def test_no_automation_gets_below_the_end_variance_floor(model):
    floor = end_variance_floor(model.plant, model.problem.Omega_xi)
    settings = HvrocSettings(s=np.array([0, 1, 1, 1]), rho_end=0.0)
    for log10_weights in ([14, 0, 14, 14], [10, 5, 14, 0], [6, -6, 12, 12]):
        result = evaluate(model, settings, np.array(log10_weights, dtype=float))
        end_var = result.moments.cov[-1, 0, 0]
        assert end_var >= floor * (1 - 1e-9), f'{log10_weights}: {end_var:.3e} < floor {floor:.3e}'


@pytest.fixture(scope='module')
def shipped(model):
    results = {}
    for variant in ('high', 'low'):
        settings = load_hvroc_settings(config_file('hvroc.yaml'), variant)
        results[variant] = synthesize(model, settings)
    return results


def test_shipped_defaults_reproduce_the_papers_four_findings(model, shipped):
    human_peak = model.moments.cov[:, 0, 0].max()
    floor = end_variance_floor(model.plant, model.problem.Omega_xi)
    peaks = {}
    for variant, result in shipped.items():
        var_p = result.moments.cov[:, 0, 0]
        peaks[variant] = var_p.max()
        # 1. both lower the peak position variance below human-only
        assert var_p.max() < human_peak, variant
        # 3. both reach p_ref sooner than human-only
        reached = time_to_target(result.moments.mean[:, 0], 0.24, 0.01)
        assert reached < HUMAN_TIME_TO_TARGET, f'{variant}: time to target {reached} s'
        # 4. both keep the endpoint variance similar to human-only (within +-30 %)
        assert 0.7 <= result.ratios.end_var <= 1.3, f'{variant}: {result.ratios.end_var:.3f}'
        assert var_p[-1] >= floor
    # 2. "low" has a peak variance about 20 % below "high"
    assert 0.7 <= peaks['low'] / peaks['high'] <= 0.9, peaks['low'] / peaks['high']


def test_synthesis_is_reproducible_with_a_seed(model, shipped):
    settings = load_hvroc_settings(config_file('hvroc.yaml'), 'high')
    again = synthesize(model, settings)
    np.testing.assert_array_equal(again.log10_weights, shipped['high'].log10_weights)


def test_synthesis_is_the_same_in_one_batch_and_in_worker_processes(model):
    settings = replace(load_hvroc_settings(config_file('hvroc.yaml'), 'low'), popsize=3, maxiter=4)
    batch = synthesize(model, settings)
    pooled = synthesize(model, replace(settings, workers=2))
    np.testing.assert_array_equal(pooled.log10_weights, batch.log10_weights)
    # Every weight vector counts: 12 per generation (popsize 3 x 4 weights), the first
    # population included, and the polish's.
    assert pooled.evaluations == batch.evaluations > 12 * 5


def test_variants_side_by_side_equal_them_one_after_the_other(model):
    settings = {
        variant: replace(load_hvroc_settings(config_file('hvroc.yaml'), variant), popsize=3,
                         maxiter=4)
        for variant in ('high', 'low')
    }
    steps = {1: [], 2: []}
    results = {
        workers: synthesize_variants(model, settings, workers=workers,
                                     progress=steps[workers].append)
        for workers in (1, 2)
    }
    assert list(results[2]) == ['high', 'low']
    for variant in settings:
        serial, forked = results[1][variant], results[2][variant]
        np.testing.assert_array_equal(forked.gains.L_A, serial.gains.L_A)
        np.testing.assert_array_equal(forked.moments.cov, serial.moments.cov)
        assert (forked.objective, forked.evaluations) == (serial.objective, serial.evaluations)
    # Both variants' generations and polish, told as they come, the forked one's included.
    for told in steps.values():
        assert told == sorted(told) and told[-1] == 2 * (4 + 1), told
    assert len(steps[2]) == len(steps[1])
    # In a pool's worker, which may have no children, they run one after the other.
    with multiprocessing.get_context('fork').Pool(1) as pool:
        pooled = pool.apply(synthesize_variants, (model, settings), {'workers': 2})
    for variant in settings:
        np.testing.assert_array_equal(pooled[variant].gains.L_A, results[1][variant].gains.L_A)
    # An error in the forked process is raised here, as one after the other.
    settings['low'] = replace(settings['low'], seed=-1)
    with pytest.raises(ValueError, match='Seed must be between'):
        synthesize_variants(model, settings, workers=2)


def test_settings_are_validated():
    with pytest.raises(ParameterError, match='only one of s_highMidVar and s_lowMidVar'):
        HvrocSettings(s=np.array([1.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ParameterError, match='s: weights must be >= 0'):
        HvrocSettings(s=np.array([1.0, 0.0, -1.0, 1.0]))
    with pytest.raises(ParameterError, match='bounds_log10: lower bound'):
        HvrocSettings(s=np.array([1.0, 0.0, 1.0, 1.0]), bounds_log10=np.array([3.0, 1.0]))


def test_both_variants_from_one_reading_equal_each_read_alone(tmp_path):
    # The cohort and the synthesis of both gains read the file once, so that an edit between
    # two readings cannot give the variants different common settings.
    path = config_file('hvroc.yaml')
    overrides = {'popsize': 3, 'seed': 7}
    both = load_hvroc_variants(path, ('high', 'low'), overrides)
    for variant in ('high', 'low'):
        alone = load_hvroc_settings(path, variant, overrides)
        assert repr(both[variant]) == repr(alone)
        assert (both[variant].popsize, both[variant].seed) == (3, 7)
    assert repr(both['high'].s) != repr(both['low'].s)
    with pytest.raises(HvrocConfigError, match=r"expected one of .*got 'medium'"):
        load_hvroc_variants(path, ('high', 'medium'))
    missing = tmp_path / 'hvroc.yaml'
    missing.write_text('common: {popsize: 3}\nhigh: {s: [1.0, 0.0, 1.0, 0.5]}\n')
    with pytest.raises(HvrocConfigError, match='low: missing or not a mapping'):
        load_hvroc_variants(missing)
