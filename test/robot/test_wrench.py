"""Wrench estimation from external joint torques and the forward map tau = J^T F (iiwa14)."""

import numpy as np
import pytest

from hvroc_ros.core.exceptions import DimensionError, ParameterError
from hvroc_ros.robot.model import flange_jacobian, load_iiwa14
from hvroc_ros.robot.wrench import (
    DEFAULT_SIGMA_MIN,
    NEAR_SINGULAR_FACTOR,
    REASON_SINGULAR,
    WrenchQuality,
    apply_dead_band,
    estimate_wrench,
    joint_torques_from_wrench,
)

# Bent poses [deg]: the study's start pose, the Pinocchio reference pose of test/robot/test_urdf.py
# and two arbitrary ones.
WELL_CONDITIONED_POSES_DEG = (
    (0, 45, 0, -90, 0, 45, 0),
    (0, 30, 0, -60, 0, 90, 0),
    (20, 40, -30, -70, 15, 50, -40),
    (-60, -35, 45, 80, -30, -60, 120),
)
NOTES_WRENCH = (5.0, -3.0, 10.0, 0.2, 0.0, -0.1)  # N, Nm, the wrench of the Pinocchio reference
LBR_DEAD_BAND = (2.0, 2.0, 2.0, 0.5, 0.5, 0.5)  # N, Nm (lbr FTEstimator defaults)


@pytest.fixture(scope='module')
def robot():
    return load_iiwa14()


@pytest.fixture
def data(robot):
    return robot.create_data()


@pytest.mark.parametrize('q_deg', WELL_CONDITIONED_POSES_DEG)
def test_wrench_is_recovered_from_its_torques(robot, data, q_deg):
    q = np.radians(q_deg)
    rng = np.random.default_rng(20240605)
    for wrench in rng.normal(0.0, [20, 20, 20, 2, 2, 2], size=(5, 6)):
        tau = joint_torques_from_wrench(robot, data, q, wrench)
        estimate = estimate_wrench(robot, data, q, tau)
        assert estimate.valid, estimate.reason
        assert estimate.reason == ''
        assert estimate.sigma_min > 0.1
        np.testing.assert_allclose(estimate.wrench, wrench, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(estimate.raw_wrench, estimate.wrench)  # dead band 0
        assert estimate.residual < 1e-9


def test_least_squares_is_unbiased_where_lbr_damping_is_not(robot, data):
    q = np.radians(WELL_CONDITIONED_POSES_DEG[1])
    tau = joint_torques_from_wrench(robot, data, q, NOTES_WRENCH)
    np.testing.assert_allclose(
        estimate_wrench(robot, data, q, tau).wrench, NOTES_WRENCH, rtol=0, atol=1e-9
    )
    # lbr_fri_ros2's damped inverse, lambda = 0.2: the biased estimate Pinocchio gives there.
    jacobian = flange_jacobian(robot, data, q)
    u, sigma, vt = np.linalg.svd(jacobian, full_matrices=False)
    damped = u @ ((sigma / (sigma**2 + 0.2**2)) * (vt @ tau))
    np.testing.assert_allclose(damped, (0.74, -2.49, 6.52, 0.12, -1.18, -0.26), atol=0.006)


def test_torques_outside_the_wrench_range_show_as_residual(robot, data):
    q = np.radians(WELL_CONDITIONED_POSES_DEG[0])
    jacobian = flange_jacobian(robot, data, q)
    null = np.linalg.svd(jacobian)[2][-1]  # J null = 0: no flange wrench causes these torques
    tau = joint_torques_from_wrench(robot, data, q, NOTES_WRENCH) + 3.0 * null
    estimate = estimate_wrench(robot, data, q, tau)
    np.testing.assert_allclose(estimate.wrench, NOTES_WRENCH, rtol=0, atol=1e-9)
    assert estimate.residual == pytest.approx(3.0, abs=1e-9)


def test_stretched_pose_is_refused(robot, data):
    tau = np.array([0.0, 10.0, 0.0, -5.0, 0.0, 1.0, 0.0])
    estimate = estimate_wrench(robot, data, np.zeros(7), tau)
    assert not estimate.valid
    assert estimate.reason.startswith(REASON_SINGULAR)
    assert 'smallest singular value' in estimate.reason
    assert f'threshold {DEFAULT_SIGMA_MIN:.3g}' in estimate.reason
    assert estimate.sigma_min < 1e-9
    np.testing.assert_array_equal(estimate.wrench, np.zeros(6))
    np.testing.assert_array_equal(estimate.raw_wrench, np.zeros(6))
    assert np.isnan(estimate.residual)


def test_near_singular_pose_is_refused_and_exact_singularity_even_without_guard(robot, data):
    tau = np.ones(7)
    near = estimate_wrench(robot, data, np.full(7, 1e-3), tau)  # sigma_min 1.3e-4
    assert not near.valid
    assert near.reason.startswith(REASON_SINGULAR)
    assert 0 < near.sigma_min < DEFAULT_SIGMA_MIN
    assert estimate_wrench(robot, data, np.full(7, 1e-3), tau, sigma_min_threshold=1e-5).valid
    exact = estimate_wrench(robot, data, np.zeros(7), tau, sigma_min_threshold=0.0)
    assert not exact.valid
    assert exact.reason.startswith(REASON_SINGULAR)


def test_threshold_is_configurable(robot, data):
    q = np.radians(WELL_CONDITIONED_POSES_DEG[0])  # sigma_min 0.230
    tau = joint_torques_from_wrench(robot, data, q, NOTES_WRENCH)
    assert estimate_wrench(robot, data, q, tau, sigma_min_threshold=0.2).valid
    refused = estimate_wrench(robot, data, q, tau, sigma_min_threshold=0.3)
    assert not refused.valid
    assert 'threshold 0.3' in refused.reason


def test_dead_band_shrinks_each_component_by_its_threshold(robot, data):
    q = np.radians(WELL_CONDITIONED_POSES_DEG[0])
    wrench = np.array([1.5, -2.5, 10.0, 0.4, -0.7, 0.0])
    tau = joint_torques_from_wrench(robot, data, q, wrench)
    estimate = estimate_wrench(robot, data, q, tau, dead_band=LBR_DEAD_BAND)
    np.testing.assert_allclose(estimate.raw_wrench, wrench, rtol=0, atol=1e-9)
    np.testing.assert_allclose(estimate.wrench, (0.0, -0.5, 8.0, 0.0, -0.2, 0.0), atol=1e-9)
    scalar = estimate_wrench(robot, data, q, tau, dead_band=2.0)
    np.testing.assert_allclose(scalar.wrench, (0.0, -0.5, 8.0, 0.0, 0.0, 0.0), atol=1e-9)


def test_dead_band_is_continuous_and_zero_means_identity():
    threshold = np.array(LBR_DEAD_BAND)
    np.testing.assert_array_equal(apply_dead_band(threshold, threshold), np.zeros(6))
    np.testing.assert_array_equal(apply_dead_band(-threshold, threshold), np.zeros(6))
    np.testing.assert_allclose(apply_dead_band(threshold + 1e-3, threshold), np.full(6, 1e-3))
    wrench = np.array([0.1, -0.2, 3.0, -4.0, 5e-12, 0.0])
    np.testing.assert_array_equal(apply_dead_band(wrench, 0.0), wrench)


def test_dead_band_rejects_bad_thresholds():
    with pytest.raises(ParameterError, match='dead_band: must be finite and >= 0'):
        apply_dead_band(np.zeros(6), -1.0)
    with pytest.raises(DimensionError, match=r'dead_band: expected shape \(6\) but found \(3,\)'):
        apply_dead_band(np.zeros(6), (1.0, 1.0, 1.0))


def test_noise_is_drawn_from_the_given_generator(robot, data):
    q = np.radians(WELL_CONDITIONED_POSES_DEG[0])
    clean = joint_torques_from_wrench(robot, data, q, NOTES_WRENCH)
    first = joint_torques_from_wrench(
        robot, data, q, NOTES_WRENCH, noise_std=0.5, rng=np.random.default_rng(7)
    )
    second = joint_torques_from_wrench(
        robot, data, q, NOTES_WRENCH, noise_std=0.5, rng=np.random.default_rng(7)
    )
    np.testing.assert_array_equal(first, second)
    assert not np.allclose(first, clean)
    rng = np.random.default_rng(8)
    std = np.linspace(0.1, 0.7, 7)
    samples = np.array(
        [
            joint_torques_from_wrench(robot, data, q, NOTES_WRENCH, noise_std=std, rng=rng) - clean
            for _ in range(4000)
        ]
    )
    np.testing.assert_allclose(samples.mean(axis=0), 0.0, atol=4 * 0.7 / np.sqrt(4000))
    np.testing.assert_allclose(samples.std(axis=0), std, rtol=0.05)


def test_noise_without_generator_is_refused(robot, data):
    q = np.radians(WELL_CONDITIONED_POSES_DEG[0])
    with pytest.raises(ParameterError, match=r'rng: a numpy\.random\.Generator is required'):
        joint_torques_from_wrench(robot, data, q, NOTES_WRENCH, noise_std=0.5)
    with pytest.raises(ParameterError, match='rng'):
        joint_torques_from_wrench(robot, data, q, NOTES_WRENCH, noise_std=0.5, rng=np.random)
    with pytest.raises(ParameterError, match='noise_std: must be finite and >= 0'):
        joint_torques_from_wrench(robot, data, q, NOTES_WRENCH, noise_std=-0.1)
    with pytest.raises(DimensionError, match='noise_std'):
        joint_torques_from_wrench(robot, data, q, NOTES_WRENCH, noise_std=np.ones(6))


@pytest.mark.parametrize(
    ('q', 'tau', 'error', 'match'),
    [
        (np.zeros(6), np.zeros(7), DimensionError, r'q: expected shape \(7\) but found \(6,\)'),
        (np.zeros((7, 1)), np.zeros(7), DimensionError, r'q: expected shape \(7\)'),
        (
            np.radians(WELL_CONDITIONED_POSES_DEG[0]),
            np.zeros(8),
            DimensionError,
            r'tau_ext: expected shape \(7\) but found \(8,\)',
        ),
        (np.full(7, np.nan), np.zeros(7), ParameterError, 'q: contains NaN'),
        (
            np.radians(WELL_CONDITIONED_POSES_DEG[0]),
            [0, 0, np.nan, 0, 0, 0, 0],
            ParameterError,
            'tau_ext: contains NaN',
        ),
        (
            np.radians(WELL_CONDITIONED_POSES_DEG[0]),
            [0, 0, np.inf, 0, 0, 0, 0],
            ParameterError,
            'tau_ext: contains NaN or infinite',
        ),
    ],
)
def test_bad_input_to_estimate_is_rejected(robot, data, q, tau, error, match):
    with pytest.raises(error, match=match):
        estimate_wrench(robot, data, q, tau)


def test_bad_input_to_forward_map_and_threshold_is_rejected(robot, data):
    q = np.radians(WELL_CONDITIONED_POSES_DEG[0])
    with pytest.raises(DimensionError, match=r'wrench: expected shape \(6\) but found \(3,\)'):
        joint_torques_from_wrench(robot, data, q, (1.0, 2.0, 3.0))
    with pytest.raises(ParameterError, match='wrench: contains NaN'):
        joint_torques_from_wrench(robot, data, q, (np.nan, 0, 0, 0, 0, 0))
    with pytest.raises(ParameterError, match='sigma_min_threshold'):
        estimate_wrench(robot, data, q, np.zeros(7), sigma_min_threshold=-1.0)
    with pytest.raises(ValueError):  # DimensionError and ParameterError are ValueErrors
        estimate_wrench(robot, data, q[:3], np.zeros(7))


def test_wrench_quality_counts_refused_and_near_singular_estimates(robot, data):
    quality = WrenchQuality(DEFAULT_SIGMA_MIN)
    start = np.radians(WELL_CONDITIONED_POSES_DEG[0])
    singular_values = np.linalg.svd(flange_jacobian(robot, data, start), compute_uv=False)
    good = estimate_wrench(robot, data, start, np.ones(7))
    quality.observe(good)
    assert good.condition == pytest.approx(singular_values.max() / singular_values.min())
    assert (quality.sigma_min, quality.condition) == (good.sigma_min, good.condition)
    near = estimate_wrench(robot, data, np.full(7, 1e-3), np.ones(7))  # sigma_min 1.3e-4
    quality.observe(near)
    assert near.sigma_min < NEAR_SINGULAR_FACTOR * DEFAULT_SIGMA_MIN
    assert quality.summary() == {
        'estimates': 2, 'refused': 1, 'near_singular': 1, 'lowest_sigma_min': near.sigma_min,
        'highest_condition': near.condition}
    assert WrenchQuality(DEFAULT_SIGMA_MIN).summary()['lowest_sigma_min'] is None
