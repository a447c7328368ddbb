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

# DEFAULT_SIGMA_MIN, the estimate's refusal threshold, lives with the kinematics: the start pose
# is checked against it too.
from hvroc_ros.robot.model import DEFAULT_SIGMA_MIN, RobotModel, flange_jacobian, sigma_min

WRENCH_SIZE = 6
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
    condition : float
        Condition number of J, largest / smallest singular value (inf when sigma_min is 0).
    """

    wrench: np.ndarray
    raw_wrench: np.ndarray
    valid: bool
    reason: str
    sigma_min: float
    residual: float
    condition: float = float('nan')


def _shrink(wrench: np.ndarray, threshold: np.ndarray) -> np.ndarray:
    return np.sign(wrench) * np.maximum(np.abs(wrench) - threshold, 0.0)


def apply_dead_band(wrench: object, threshold: object) -> np.ndarray:
    """Shrink each component of a (6,) wrench towards zero by its threshold, continuously.

    f = 0 where |f_raw| <= th, else sign(f_raw) (|f_raw| - th): the dead band of lbr_fri_ros2's
    FTEstimator (lbr_fri_ros2/src/ft_estimator.cpp). ``threshold`` is a scalar or (6,)
    [N for 0-2, Nm for 3-5], >= 0; 0 leaves the wrench unchanged.

    Raises
    ------
    DimensionError
        If wrench is not (6,) or threshold is neither a scalar nor (6,).
    ParameterError
        If an input is NaN or infinite, or a threshold is negative.
    """
    return _shrink(as_array(wrench, (WRENCH_SIZE,), 'wrench'), _check_dead_band(threshold))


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
    """Estimate the flange wrench from the external joint torques (nv,) [Nm] at ``q`` (nq,).

    Plain least squares, F = argmin ||J^T F - tau_ext|| through the SVD of J, because it is
    unbiased: the damped inverse of lbr_fri_ros2 (lambda = 0.2) shrinks the estimate heavily at
    the study's poses (test/robot/test_wrench.py), which would bias identification. The
    singularity guard (``sigma_min_threshold``, >= 0) replaces the damping; the ``dead_band``
    (`apply_dead_band`) defaults to 0 for the same reason and is for "feel" only. ``data`` is
    overwritten.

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
    smallest = sigma_min(robot, singular_values)
    condition = float(singular_values.max() / smallest) if smallest > 0 else float('inf')
    if smallest <= threshold:
        zeros = np.zeros(WRENCH_SIZE)
        return WrenchEstimate(
            wrench=zeros,
            raw_wrench=zeros.copy(),
            valid=False,
            reason=(
                f'{REASON_SINGULAR}: smallest singular value of the flange Jacobian '
                f'{smallest:.3g} <= threshold {threshold:.3g}'
            ),
            sigma_min=smallest,
            residual=float('nan'),
            condition=condition,
        )
    raw = u @ ((vt @ tau_ext) / singular_values)
    residual = float(np.linalg.norm(jacobian.T @ raw - tau_ext))
    return WrenchEstimate(
        wrench=_shrink(raw, dead_band),
        raw_wrench=raw,
        valid=True,
        reason='',
        sigma_min=smallest,
        residual=residual,
        condition=condition,
    )


def check_torque_noise(
    robot: RobotModel, noise_std: object, rng: np.random.Generator | None
) -> np.ndarray:
    """Return the joint torque noise std (scalar or (nv,)) [Nm] as an array, with its source.

    Raises
    ------
    DimensionError
        If it is neither a scalar nor (nv,).
    ParameterError
        If it is not finite, negative, or > 0 without a numpy Generator ``rng``.
    """
    noise_std = np.asarray(noise_std, dtype=float)
    if noise_std.ndim:
        noise_std = as_array(noise_std, (robot.nv,), 'noise_std')
    if not np.all(np.isfinite(noise_std)) or np.any(noise_std < 0):
        raise ParameterError(f'noise_std: must be finite and >= 0, got {noise_std}')
    if np.any(noise_std > 0) and not isinstance(rng, np.random.Generator):
        raise ParameterError('rng: a numpy.random.Generator is required when noise_std > 0')
    return noise_std


def joint_torques_from_wrench(
    robot: RobotModel,
    data: pin.Data,
    q: object,
    wrench: object,
    *,
    noise_std: object = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Return the joint torques (nv,) [Nm] a flange wrench (6,) causes at ``q``: tau = J^T F.

    What the simulated robot publishes as external joint torques, plus white Gaussian noise of
    ``noise_std`` from ``rng`` (`check_torque_noise`). ``data`` is overwritten.

    Raises
    ------
    DimensionError, ParameterError
        If q, wrench or noise_std is malformed, or noise is asked without ``rng``.
    """
    q = robot.check_configuration(q)
    wrench = as_array(wrench, (WRENCH_SIZE,), 'wrench')
    noise_std = check_torque_noise(robot, noise_std, rng)
    tau = flange_jacobian(robot, data, q).T @ wrench
    if np.any(noise_std > 0):
        tau = tau + noise_std * rng.standard_normal(robot.nv)
    return tau


def frame_rotation(robot: RobotModel, data: pin.Data, q: object, frame: str) -> np.ndarray:
    """Return the rotation (3, 3) from the axes of model frame ``frame`` to base axes at ``q``.

    A wrench a driver gives in a frame of the arm (lbr's ``lbr_link_ee``) is R f in base axes;
    R^T f takes a base-axes wrench into that frame. ``data`` is overwritten.

    Raises
    ------
    ParameterError
        If the model has no frame ``frame``; DimensionError / ParameterError for a bad ``q``.
    """
    q = robot.check_configuration(q)
    if not robot.model.existFrame(frame):
        raise ParameterError(f'frame {frame!r} is not a frame of the {robot.name} model')
    pin.forwardKinematics(robot.model, data, q)
    placement = pin.updateFramePlacement(robot.model, data, robot.model.getFrameId(frame))
    return placement.rotation.copy()


def damped_flange_wrench(
    robot: RobotModel, data: pin.Data, q: object, tau_ext: object, damping: float
) -> np.ndarray:
    """Return lbr_fri_ros2's estimated flange wrench (6,) [N, Nm] in base axes, before dead band.

    F = (J_lambda^+)^T tau_ext with the damped pseudo-inverse J_lambda^+ = V diag(s / (s^2 +
    lambda^2)) U^T of the flange Jacobian (lbr_fri_ros2/pinv.hpp, ft_estimator.cpp; damping
    lambda = 0.2 there). Biased towards 0 where s is small compared with lambda, which is what
    the driver emulator reproduces; the bridge's own estimate (`estimate_wrench`) is unbiased.

    Raises
    ------
    DimensionError, ParameterError
        Malformed q or tau_ext, or a negative damping.
    """
    q = robot.check_configuration(q)
    tau_ext = as_array(tau_ext, (robot.nv,), 'tau_ext')
    if not np.isfinite(damping) or damping < 0:
        raise ParameterError(f'damping: must be finite and >= 0, got {damping!r}')
    u, singular_values, vt = np.linalg.svd(flange_jacobian(robot, data, q), full_matrices=False)
    return u @ (singular_values / (singular_values**2 + damping**2) * (vt @ tau_ext))


# A pose whose sigma_min is below this many times the refusal threshold is flagged near-singular.
NEAR_SINGULAR_FACTOR = 2.0


@dataclass
class WrenchQuality:
    """What the wrench estimates were like: the newest pose's figures and counts since start.

    Parameters
    ----------
    sigma_min_threshold : float
        The estimator's refusal threshold (near-singular below ``NEAR_SINGULAR_FACTOR`` times it).
    """

    sigma_min_threshold: float
    estimates: int = 0
    refused: int = 0
    near_singular: int = 0
    sigma_min: float = float('nan')
    condition: float = float('nan')
    lowest_sigma_min: float = float('inf')
    highest_condition: float = 0.0

    def observe(self, estimate: WrenchEstimate) -> None:
        """Count one estimate."""
        self.estimates += 1
        self.refused += not estimate.valid
        self.near_singular += self.is_near_singular(estimate.sigma_min)
        self.sigma_min, self.condition = estimate.sigma_min, estimate.condition
        self.lowest_sigma_min = min(self.lowest_sigma_min, estimate.sigma_min)
        self.highest_condition = max(self.highest_condition, estimate.condition)

    def is_near_singular(self, value: float) -> bool:
        """Return whether a sigma_min is within ``NEAR_SINGULAR_FACTOR`` of the threshold."""
        return value < NEAR_SINGULAR_FACTOR * self.sigma_min_threshold

    def summary(self) -> dict[str, float | int]:
        """Return the counts and the extremes (JSON)."""
        seen = self.estimates > 0
        return {'estimates': self.estimates, 'refused': self.refused,
                'near_singular': self.near_singular,
                'lowest_sigma_min': self.lowest_sigma_min if seen else None,
                'highest_condition': self.highest_condition if seen else None}
