import numpy as np
import pytest

from hvroc_ros.core.metrics import onset_time, peak, reach_metrics, settling_time, time_to_target


def test_time_to_target_first_entry_into_the_band():
    mean = np.array([0.0, 0.1, 0.2, 0.229, 0.2281, 0.24])
    # Band: |p - 0.24| <= 0.012, first met by 0.229 at sample 3.
    assert time_to_target(mean, 0.24, 0.01) == pytest.approx(0.03)
    assert np.isnan(time_to_target(np.zeros(5), 0.24, 0.01))


def test_settling_needs_the_whole_dwell_inside():
    p = np.array([0.0, 0.235, 0.2, 0.235, 0.236, 0.237, 0.238, 0.1])
    assert settling_time(p, 0.24, 0.1, fraction=0.05, dwell=0.3) == pytest.approx(0.3)
    assert np.isnan(settling_time(p, 0.24, 0.1, fraction=0.05, dwell=0.5))


def test_onset_and_peak():
    v = np.array([0.0, 0.001, 0.021, 0.4, 0.2, 0.0])
    assert onset_time(v, 0.01, 0.05) == pytest.approx(0.02)  # 0.021 > 0.05 * 0.4
    assert peak(np.array([1.0, 3.0, 2.0]), 0.5) == (3.0, 0.5)


def test_reach_metrics_on_two_hand_made_trials():
    dt = 0.1
    p = np.array([[0.0, 0.1, 0.23, 0.24, 0.24], [0.0, 0.14, 0.25, 0.24, 0.22]])
    v = np.gradient(p, dt, axis=1)
    metrics = reach_metrics(p, v, 0.24, dt, tolerance=0.05, dwell=0.2)
    assert metrics['n_trials'] == 2
    np.testing.assert_allclose(metrics['mean_p'], [0.0, 0.12, 0.24, 0.24, 0.23])
    # ddof = 1 variance of the pairs, e.g. (0.1, 0.14) -> 0.0008.
    np.testing.assert_allclose(metrics['var_p'], [0.0, 0.0008, 0.0002, 0.0, 0.0002], atol=1e-15)
    assert metrics['peak_var_p'] == pytest.approx(0.0008) and metrics['peak_var_time'] == 0.1
    assert metrics['end_var_p'] == pytest.approx(0.0002)
    assert metrics['time_to_target'] == pytest.approx(0.2)
    assert metrics['end_error'] == pytest.approx(0.01)
    # Trial 2 leaves the band at its last sample (0.22 < 0.228) but settled earlier for 0.2 s.
    assert metrics['timeouts'] == 0 and metrics['movement_time_trials'] == 2
