"""External flange wrench from external joint torques, and the forward map of the simulated robot.

Convention: a wrench is ``[Fx, Fy, Fz, Mx, My, Mz]`` [N, Nm], the force in world (base) axes
and the moment about the flange origin in world axes, i.e. the dual of the LOCAL_WORLD_ALIGNED
flange Jacobian J (6, nv): tau = J^T F.

A singular pose is an operating condition of the bridge, not a programming error, so
`estimate_wrench` never raises for it: it returns a `WrenchEstimate` with ``valid = False``, a
``reason`` and a zero wrench (the safe input for an admittance: the mass only coasts down under its
damping), and the caller decides whether to hold or zero its output. Malformed inputs (wrong
shapes, NaN, negative thresholds) do raise `DimensionError` or `ParameterError`.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hvroc_ros.core._validate import as_array
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.robot.model import RobotModel, flange_jacobian

WRENCH_SIZE = 6

# Smallest singular value of the flange Jacobian J (6, nv) below which the wrench is refused.
# J mixes units (m/rad in the linear rows, 1 in the angular rows), so the value is only meaningful
# for arms of the iiwa's size: the study's start pose has 0.16, q = 0 has 0
# (docs/ros_notes.md 1.5);
# libfranka reportedly zeroes its estimate at about 0.08.
DEFAULT_SIGMA_MIN = 0.05

REASON_SINGULAR = 'singular'


@dataclass(frozen=True, eq=False)
class WrenchEstimate:
    """Result of `estimate_wrench`.

    Attributes
    ----------
    wrench : (6,) ndarray
        Estimated wrench after the dead band [N, Nm]; zeros when ``valid`` is False.
    raw_wrench : (6,) ndarray
        Least-squares wrench before the dead band [N, Nm]; zeros when ``valid`` is False.
    valid : bool
        False if the pose is too close to a singularity to estimate a wrench.
    reason : str
        Empty when valid; otherwise starts with `REASON_SINGULAR` and states the figures.
    sigma_min : float
        Smallest singular value of J (0 for arms with fewer than 6 joints, always refused).
    residual : float
        Norm of the torque not explained by any flange wrench, ||J^T F_raw - tau|| [Nm]: model
        error, noise, or contact elsewhere on the arm. NaN when ``valid`` is False.
    """

    wrench: np.ndarray
    raw_wrench: np.ndarray
    valid: bool
    reason: str
    sigma_min: float
    residual: float


def apply_dead_band(wrench: np.ndarray, threshold: object) -> np.ndarray:
    """Shrink each component towards zero by its threshold (lbr FTEstimator style).

    f = 0 where |f_raw| <= th, else sign(f_raw) (|f_raw| - th), so the output is continuous.

    Parameters
    ----------
    wrench : (6,) array_like
        Wrench [N, Nm].
    threshold : float or (6,) array_like
        Dead band per component [N for 0-2, Nm for 3-5], >= 0; 0 leaves the wrench unchanged.

    Returns
    -------
    wrench : (6,) ndarray

    Raises
    ------
    DimensionError
        If wrench is not (6,) or threshold is neither a scalar nor (6,).
    ParameterError
        If an input is NaN or infinite, or a threshold is negative.
    """
    wrench = as_array(wrench, (WRENCH_SIZE,), 'wrench')
    threshold = _check_dead_band(threshold)
    return np.sign(wrench) * np.maximum(np.abs(wrench) - threshold, 0.0)


def _check_dead_band(threshold: object) -> np.ndarray:
    threshold = np.asarray(threshold, dtype=float)
    if threshold.ndim:
        threshold = as_array(threshold, (WRENCH_SIZE,), 'dead_band')
    if not np.all(np.isfinite(threshold)) or np.any(threshold < 0):
        raise ParameterError(f'dead_band: must be finite and >= 0, got {threshold}')
    return threshold


def estimate_wrench(
    robot: RobotModel,
    data: pin.Data,
    q: object,
    tau_ext: object,
    *,
    sigma_min_threshold: float = DEFAULT_SIGMA_MIN,
    dead_band: object = 0.0,
) -> WrenchEstimate:
    """Estimate the flange wrench from external joint torques by least squares.

    Solves F = argmin ||J^T F - tau_ext|| with J the LOCAL_WORLD_ALIGNED flange Jacobian at q,
    through the SVD J = U S V^T: F = U S^-1 V^T tau_ext. This is unbiased, unlike the damped
    inverse of lbr_fri_ros2 (lambda = 0.2), which shrinks the estimate by up to 50 % at the
    study's poses (docs/ros_notes.md 1.5).

    Parameters
    ----------
    robot : RobotModel
    data : pinocchio.Data
        Workspace of ``robot.model``; overwritten.
    q : (nq,) array_like
        Joint positions [rad].
    tau_ext : (nv,) array_like
        External joint torques [Nm] (measured minus model torques), sign as tau = J^T F.
    sigma_min_threshold : float
        Refuse when the smallest singular value of J is <= this (>= 0; with 0 only an exactly
        singular J is refused).
    dead_band : float or (6,) array_like
        Per-component dead band [N, Nm] applied after the estimate (`apply_dead_band`). The default
        0 keeps the estimate unbiased for identification; use e.g. 2 N / 0.5 Nm only for "feel".

    Returns
    -------
    estimate : WrenchEstimate
        ``valid`` is False (with a zero wrench and a ``reason``) if sigma_min <= threshold.

    Raises
    ------
    DimensionError
        If q is not (nq,), tau_ext is not (nv,), or dead_band is neither a scalar nor (6,).
    ParameterError
        If an input is NaN or infinite, or a threshold is negative.
    """
    q = robot.check_configuration(q)
    tau_ext = as_array(tau_ext, (robot.nv,), 'tau_ext')
    threshold = float(sigma_min_threshold)
    if not np.isfinite(threshold) or threshold < 0:
        raise ParameterError(f'sigma_min_threshold: must be finite and >= 0, got {threshold!r}')
    dead_band = _check_dead_band(dead_band)

    jacobian = flange_jacobian(robot, data, q)
    u, singular_values, vt = np.linalg.svd(jacobian, full_matrices=False)
    sigma_min = float(singular_values[-1]) if robot.nv >= WRENCH_SIZE else 0.0
    if sigma_min <= threshold:
        zeros = np.zeros(WRENCH_SIZE)
        return WrenchEstimate(
            wrench=zeros,
            raw_wrench=zeros.copy(),
            valid=False,
            reason=(
                f'{REASON_SINGULAR}: smallest singular value of the flange Jacobian '
                f'{sigma_min:.3g} <= threshold {threshold:.3g}'
            ),
            sigma_min=sigma_min,
            residual=float('nan'),
        )
    raw = u @ ((vt @ tau_ext) / singular_values)
    residual = float(np.linalg.norm(jacobian.T @ raw - tau_ext))
    wrench = np.sign(raw) * np.maximum(np.abs(raw) - dead_band, 0.0)
    return WrenchEstimate(
        wrench=wrench,
        raw_wrench=raw,
        valid=True,
        reason='',
        sigma_min=sigma_min,
        residual=residual,
    )


def joint_torques_from_wrench(
    robot: RobotModel,
    data: pin.Data,
    q: object,
    wrench: object,
    *,
    noise_std: object = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Joint torques caused by a flange wrench, tau = J^T F, with optional Gaussian noise.

    This is what the simulated robot publishes as external joint torques.

    Parameters
    ----------
    robot : RobotModel
    data : pinocchio.Data
        Workspace of ``robot.model``; overwritten.
    q : (nq,) array_like
        Joint positions [rad].
    wrench : (6,) array_like
        Flange wrench [N, Nm] (module convention: world axes, moment about the flange origin).
    noise_std : float or (nv,) array_like
        Standard deviation of white Gaussian noise added to each joint torque [Nm], >= 0.
    rng : numpy.random.Generator, optional
        Source of the noise; required when any ``noise_std`` > 0.

    Returns
    -------
    tau : (nv,) ndarray
        Joint torques [Nm].

    Raises
    ------
    DimensionError
        If q, wrench or noise_std has the wrong shape.
    ParameterError
        If an input is NaN or infinite, noise_std is negative, or noise is asked without ``rng``.
    """
    q = robot.check_configuration(q)
    wrench = as_array(wrench, (WRENCH_SIZE,), 'wrench')
    noise_std = np.asarray(noise_std, dtype=float)
    if noise_std.ndim:
        noise_std = as_array(noise_std, (robot.nv,), 'noise_std')
    if not np.all(np.isfinite(noise_std)) or np.any(noise_std < 0):
        raise ParameterError(f'noise_std: must be finite and >= 0, got {noise_std}')
    tau = flange_jacobian(robot, data, q).T @ wrench
    if np.any(noise_std > 0):
        if not isinstance(rng, np.random.Generator):
            raise ParameterError('rng: a numpy.random.Generator is required when noise_std > 0')
        tau = tau + noise_std * rng.standard_normal(robot.nv)
    return tau
