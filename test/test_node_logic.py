"""The node-side logic without ROS: split force plant, participant, automation, one pure loop.

The live graph runs exactly this logic over DDS (test_session_e2e.py); here it is checked
against the core directly, so a failure there points at the transport, not the model.
"""

import numpy as np
import pytest
from scipy import stats

from hvroc_ros.automation.controller import TrialAutomation
from hvroc_ros.contract import decode_event, encode_event
from hvroc_ros.core.automation import coupled_loop
from hvroc_ros.core.human import solve_human
from hvroc_ros.core.moments import propagate_moments
from hvroc_ros.core.plant import F, P, V, build_plant
from hvroc_ros.sim.plant import SplitForcePlant
from hvroc_ros.task.schedule import ScheduleConfig, TaskSchedule
from hvroc_ros.trial.events import TrialClock
from test.helpers import fixed_weight_gains, paper_subject, pure_session

ALPHA = 1e-4  # per check; the runs are seeded, so the outcome is fixed


@pytest.fixture(scope='module')
def model():
    return solve_human(paper_subject())


def test_split_force_equals_the_seed_force_row():
    plant = build_plant()
    sim = SplitForcePlant(plant, position=0.0)
    rng = np.random.default_rng(0)
    x = np.zeros(5)
    f_H, g = 0.0, 0.0
    for _ in range(50):
        u_A, u_H = rng.normal(size=2) * 10
        f_H_next = plant.A[F, F] * f_H + plant.A[F, 3] * g
        g = plant.A[3, 3] * g + plant.B_H[3, 0] * u_H
        x = plant.A @ x + plant.B_A[:, 0] * u_A + plant.B_H[:, 0] * u_H
        sim.step(u_A, f_H_next)
        f_H = f_H_next
        assert sim.p == pytest.approx(x[P], abs=1e-12)
        assert sim.v == pytest.approx(x[V], abs=1e-12)
        assert sim.effort == pytest.approx(x[F], rel=1e-12)


def test_plant_noise_has_the_model_std():
    plant = build_plant()
    sim = SplitForcePlant(plant, 0.0, (1.8e-3, 1e-5), np.random.default_rng(1))
    jumps = []
    for _ in range(4000):
        before = sim.p
        sim.step(0.0, 0.0, noisy=True)
        jumps.append(sim.p - before)
    assert np.std(jumps) == pytest.approx(1.8e-3, rel=0.05)
    with pytest.raises(ValueError, match='rng'):
        SplitForcePlant(plant, 0.0, (1e-3, 0.0))


def _chi2_bounds(n):
    return tuple(stats.chi2.ppf(q, n - 1) / (n - 1) for q in (ALPHA / 2, 1 - ALPHA / 2))


def _check_moments(p, mean, var):
    n = p.shape[0]
    z = (p.mean(0) - mean)[1:] / np.sqrt(var[1:] / n)
    assert np.abs(z).max() < 4.5, f'mean off the model: max |z| = {np.abs(z).max():.2f}'
    low, high = _chi2_bounds(n)
    ratio = p.var(0, ddof=1)[1:] / var[1:]
    for t in (25, 50, 75, 98):
        assert low < ratio[t] < high, f'variance ratio {ratio[t]:.3f} at t = {t + 1}'
    peak_ratio = p.var(0, ddof=1).max() / var.max()
    assert low < peak_ratio < high, f'peak variance ratio {peak_ratio:.3f}'
    return np.abs(z).max(), ratio


@pytest.fixture(scope='module')
def coupled(model):
    """The coupled loop's moments under the fixed-weight gains."""
    return propagate_moments(coupled_loop(model.plant, model.problem, model.solution.L,
                                          model.solution.K, fixed_weight_gains(model)))


@pytest.fixture(scope='module')
def human_positions(model):
    return pure_session(model, None, n_trials=400, seed=11)[1]


@pytest.fixture(scope='module')
def low_positions(model):
    return pure_session(model, fixed_weight_gains(model), n_trials=400, seed=12)[1]


def test_pure_loop_reproduces_the_human_only_moments(model, human_positions):
    _check_moments(human_positions, model.moments.mean[:, 0], model.moments.cov[:, 0, 0])


def test_pure_loop_reproduces_the_coupled_moments(coupled, low_positions):
    _check_moments(low_positions, coupled.mean[:, 0], coupled.cov[:, 0, 0])


def test_low_gains_lower_the_peak_variance_as_predicted(model, coupled, human_positions,
                                                         low_positions):
    """The ratio of the two runs' peak variances is the core's, within F bounds."""
    recorded = low_positions.var(0, ddof=1).max() / human_positions.var(0, ddof=1).max()
    predicted = coupled.cov[:, 0, 0].max() / model.moments.cov[:, 0, 0].max()
    n_low, n_human = low_positions.shape[0] - 1, human_positions.shape[0] - 1
    low, high = (stats.f.ppf(q, n_low, n_human) for q in (ALPHA / 2, 1 - ALPHA / 2))
    print(f'\npeak variance low / human: {recorded:.3f}, core {predicted:.3f} '
          f'(F bounds x{low:.2f}..x{high:.2f})')
    assert predicted * low < recorded < predicted * high
    assert recorded < 0.5


def _clock_with_trial(dt=0.01):
    schedule = TaskSchedule(ScheduleConfig([0.12], -0.12, 100, dt, start_delay=0.0))
    clock = TrialClock(dt)
    clock.add(decode_event(encode_event('announce', schedule.trials()[0].fields())))
    return clock


def test_automation_saturates_and_estimates_with_the_applied_input(model):
    automation = TrialAutomation(model.plant, fixed_weight_gains(model), _clock_with_trial(), 5.0)
    outputs = [automation.on_state(t * 10_000_000, -0.12, 0.0) for t in range(100)]
    assert max(abs(u) for u in outputs) == 5.0
    assert automation.saturated > 0
    assert outputs[-1] == 0.0  # t = N-1: no command


def test_automation_without_gains_is_zero(model):
    automation = TrialAutomation(model.plant, None, _clock_with_trial(), 5.0)
    assert {automation.on_state(t * 10_000_000, -0.12, 0.0) for t in range(100)} == {0.0}


def test_automation_skips_a_trial_whose_start_it_missed(model):
    automation = TrialAutomation(
        model.plant, fixed_weight_gains(model), _clock_with_trial(), 500.0
    )
    assert automation.on_state(5 * 10_000_000, -0.12, 0.0) == 0.0
    # A trial-bound fault: the trial is spoiled (the node marks it invalid), no error is logged.
    assert automation.spoiled == [
        (0, 'first state not seen: first at t = 5; no assistance in this trial')
    ]
    assert automation.issues == []
