"""Task-axis tracking by iterative inverse kinematics, and the velocity-limited step of the sim.

The admittance bridge simulates a 1-D point mass at position s [m] along a horizontal task axis and
makes the flange follow it: flange origin at ``origin + s * direction`` with the fixed orientation
of the start pose (`track_axis`). The simulated robot follows joint position commands no faster
than its joint velocity limits (`clip_joint_step`). `tracking_error` measures where the flange
is against where it was sent.

IK failures are operating conditions, not programming errors: `track_axis` returns an `IKResult`
with ``converged = False`` and the best iterate, and the caller holds its previous command.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hvroc_ros.core._validate import as_array, check_positive
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.robot.model import RobotModel, flange_jacobian, flange_pose, read_only

# |direction_z| above this (after normalising) is not a horizontal axis.
HORIZONTAL_TOLERANCE = 1e-9


def unit_direction(direction: object, name: str = 'direction') -> np.ndarray:
    """Return the 3-vector ``direction`` normalised to unit length (``name`` for the errors).

    Raises
    ------
    DimensionError
        If it is not a 3-vector.
    ParameterError
        If it is zero or not finite.
    """
    direction = as_array(direction, (3,), name)
    norm = float(np.linalg.norm(direction))
    if norm == 0:
        raise ParameterError(f'{name}: must not be zero')
    return direction / norm


@dataclass(frozen=True, eq=False)
class TaskAxis:
    """A straight line for the flange origin with a fixed flange orientation.

    Attributes
    ----------
    origin : (3,) ndarray
        Flange position at s = 0 [m], world frame.
    direction : (3,) ndarray
        Unit direction of the axis, world frame (norm 1 within 1e-9).
    rotation : (3, 3) ndarray
        Fixed flange orientation, world frame (orthonormal, det +1, within 1e-9).
    """

    origin: np.ndarray
    direction: np.ndarray
    rotation: np.ndarray

    def __post_init__(self) -> None:
        origin = as_array(self.origin, (3,), 'origin')
        direction = as_array(self.direction, (3,), 'direction')
        rotation = as_array(self.rotation, (3, 3), 'rotation')
        if abs(np.linalg.norm(direction) - 1.0) > 1e-9:
            raise ParameterError(f'direction: must have norm 1, got {np.linalg.norm(direction)}')
        if np.max(np.abs(rotation.T @ rotation - np.eye(3))) > 1e-9 or np.linalg.det(rotation) < 0:
            raise ParameterError('rotation: must be a rotation matrix (orthonormal, det +1)')
        object.__setattr__(self, 'origin', read_only(origin))
        object.__setattr__(self, 'direction', read_only(direction))
        object.__setattr__(self, 'rotation', read_only(rotation))

    def position(self, s: float) -> np.ndarray:
        """Return the point at ``s`` [m] along the axis, (3,) [m]."""
        return self.origin + float(s) * self.direction

    def placement(self, s: float) -> pin.SE3:
        """Return the flange target at ``s`` [m] along the axis as a Pinocchio SE3."""
        return pin.SE3(np.array(self.rotation), self.position(s))


def horizontal_task_axis(
    robot: RobotModel,
    data: pin.Data,
    q: object = None,
    direction: object = (0.0, 1.0, 0.0),
) -> TaskAxis:
    """Build the horizontal task axis through the flange at a start pose (``robot.q_start``).

    The flange's position there is s = 0 and its orientation the one held along the axis.
    ``direction`` (world frame, normalised here) must be horizontal; the default, world y, runs
    across the front of the iiwa in its start pose. ``data`` is overwritten.

    Raises
    ------
    DimensionError
        If q or direction has the wrong shape.
    ParameterError
        If direction is zero or not horizontal, or an input is not finite.
    """
    q = robot.q_start if q is None else robot.check_configuration(q)
    direction = unit_direction(direction)
    if abs(direction[2]) > HORIZONTAL_TOLERANCE:
        raise ParameterError(f'direction: must be horizontal (z = 0), got {direction}')
    placement = flange_pose(robot, data, q)
    return TaskAxis(
        origin=placement.translation.copy(),
        direction=direction,
        rotation=placement.rotation.copy(),
    )


@dataclass(frozen=True)
class IKSettings:
    """Settings of `track_axis`.

    Attributes
    ----------
    max_iterations : int
        Largest number of Newton steps per call (>= 1).
    position_tolerance : float
        Converged when the flange position error is <= this [m].
    orientation_tolerance : float
        ... and the flange orientation error (rotation angle) is <= this [rad].
    damping : float
        Damped least squares lambda (>= 0), same units as the Jacobian's singular values. Small,
        so that it only matters near a singularity; it slows convergence by lambda^2 / sigma^2.
    nullspace_gain : float
        Fraction in [0, 1] of the joint-space distance to the posture removed per step inside the
        task nullspace (the iiwa's elbow self-motion). 0 lets the self-motion drift.
    max_step : float
        Largest change of any joint per step [rad]; larger steps are scaled down.
    """

    max_iterations: int = 20
    position_tolerance: float = 1e-10
    orientation_tolerance: float = 1e-10
    damping: float = 1e-4
    nullspace_gain: float = 0.5
    max_step: float = 0.2

    def __post_init__(self) -> None:
        if int(self.max_iterations) != self.max_iterations or self.max_iterations < 1:
            raise ParameterError(
                f'max_iterations: must be an integer >= 1, got {self.max_iterations!r}'
            )
        for name in ('position_tolerance', 'orientation_tolerance', 'max_step'):
            check_positive(getattr(self, name), name)
        if not np.isfinite(self.damping) or self.damping < 0:
            raise ParameterError(f'damping: must be finite and >= 0, got {self.damping!r}')
        if not 0 <= self.nullspace_gain <= 1:
            raise ParameterError(f'nullspace_gain: must be in [0, 1], got {self.nullspace_gain!r}')


@dataclass(frozen=True, eq=False)
class IKResult:
    """Result of `track_axis`.

    Attributes
    ----------
    q : (nq,) ndarray
        Joint positions [rad], inside the position limits; the last iterate if not converged.
    converged : bool
        Both errors are within the tolerances of the settings.
    iterations : int
        Newton steps taken.
    position_error : float
        Distance of the flange origin from the target at ``q`` [m].
    orientation_error : float
        Angle of the rotation from the flange orientation at ``q`` to the target [rad].
    """

    q: np.ndarray
    converged: bool
    iterations: int
    position_error: float
    orientation_error: float


def _damped_step(
    jacobian: np.ndarray,
    error: np.ndarray,
    posture_step: np.ndarray,
    blocked: np.ndarray,
    lambda_squared: float,
) -> np.ndarray:
    """One damped least-squares step (nv,) with the ``blocked`` joints held still."""
    if blocked.any():
        jacobian = jacobian.copy()
        jacobian[:, blocked] = 0.0
        posture_step = np.where(blocked, 0.0, posture_step)
    u, sigma, vt = np.linalg.svd(jacobian, full_matrices=False)
    step = vt.T @ ((sigma / (sigma**2 + lambda_squared)) * (u.T @ error))
    return step + posture_step - vt.T @ (vt @ posture_step)


def track_axis(
    robot: RobotModel,
    data: pin.Data,
    q: object,
    axis: TaskAxis,
    s: float,
    *,
    q_posture: object = None,
    settings: IKSettings | None = None,
) -> IKResult:
    """Joint positions that put the flange at ``axis.position(s)`` with ``axis.rotation``.

    Damped least-squares Newton iterations from ``q`` (the previous solution when tracking) on the
    6-D error e = [p* - p, log3(R* R^T)] (world axes, LOCAL_WORLD_ALIGNED Jacobian J):

        dq = V diag(sigma / (sigma^2 + lambda^2)) U^T e + k (I - V V^T) (q_posture - q),

    with J = U diag(sigma) V^T. The second term moves only inside the exact nullspace of J (so it
    does not bias the converged pose) and pulls the redundant self-motion towards the posture.
    Joint limits: a joint on a limit whose step points outwards is clamped (its column of J and
    its posture term are zeroed and the step recomputed), so the other joints take over the task;
    each step is then scaled to ``max_step`` and the result clipped to the position limits.
    The posture only acts while the task is not yet converged: a call that starts converged
    returns ``q`` unchanged.

    ``q_posture`` defaults to ``robot.q_start``, ``settings`` to ``IKSettings()``; ``data`` is
    overwritten. Not converging is returned, not raised (see the module docstring).

    Raises
    ------
    DimensionError
        If q or q_posture has the wrong shape.
    ParameterError
        If an input is NaN or infinite.
    """
    settings = IKSettings() if settings is None else settings
    q = robot.check_configuration(q).copy()
    q_posture = (
        robot.q_start if q_posture is None else robot.check_configuration(q_posture, 'q_posture')
    )
    s = float(s)
    if not np.isfinite(s):
        raise ParameterError(f's: must be finite, got {s!r}')
    model = robot.model
    target_position = axis.position(s)
    target_rotation = axis.rotation
    lambda_squared = settings.damping**2
    clamp_joints = robot.nq == robot.nv  # joint i of q is joint i of the step
    error = np.empty(6)
    iterations = 0
    while True:
        jacobian = flange_jacobian(robot, data, q)
        placement = data.oMf[robot.ee_frame_id]
        error[:3] = target_position - placement.translation
        error[3:] = pin.log3(target_rotation @ placement.rotation.T)
        position_error = float(np.linalg.norm(error[:3]))
        orientation_error = float(np.linalg.norm(error[3:]))
        converged = (
            position_error <= settings.position_tolerance
            and orientation_error <= settings.orientation_tolerance
        )
        if converged or iterations == settings.max_iterations:
            break
        posture_step = settings.nullspace_gain * pin.difference(model, q, q_posture)
        blocked = np.zeros(robot.nv, dtype=bool)
        while True:  # at most nv passes; one unless a joint sits on a limit
            step = _damped_step(jacobian, error, posture_step, blocked, lambda_squared)
            if not clamp_joints:
                break
            pushing = ~blocked & (
                ((q <= robot.q_min) & (step < 0)) | ((q >= robot.q_max) & (step > 0))
            )
            if not pushing.any():
                break
            blocked |= pushing
        largest = np.max(np.abs(step))
        if largest > settings.max_step:
            step *= settings.max_step / largest
        q = np.clip(pin.integrate(model, q, step), robot.q_min, robot.q_max)
        iterations += 1
    return IKResult(
        q=q,
        converged=converged,
        iterations=iterations,
        position_error=position_error,
        orientation_error=orientation_error,
    )


def clip_joint_step(
    robot: RobotModel,
    q: object,
    q_command: object,
    dt: float,
) -> np.ndarray:
    """Move from ``q`` towards ``q_command`` as far as the joint velocity limits allow in ``dt``.

    Each joint is limited on its own (independent drives): |q_next - q| <= v_max dt per joint,
    so a saturated move may leave the straight joint-space line. The result is also clipped to
    the joint position limits.

    ``q`` and ``q_command`` are (nq,) [rad], ``dt`` > 0 [s]; returns the joint positions after
    ``dt``.

    Raises
    ------
    DimensionError
        If q or q_command has the wrong shape.
    ParameterError
        If an input is NaN or infinite, or dt is not > 0.
    """
    q = robot.check_configuration(q)
    q_command = robot.check_configuration(q_command, 'q_command')
    dt = check_positive(dt, 'dt')
    limit = robot.v_max * dt
    step = np.clip(pin.difference(robot.model, q, q_command), -limit, limit)
    return np.clip(pin.integrate(robot.model, q, step), robot.q_min, robot.q_max)


@dataclass(frozen=True)
class TrackingError:
    """Measured flange pose against a target on the axis.

    Attributes
    ----------
    s_target : float
        Target position along the axis [m].
    along : float
        (flange - target) . direction [m].
    orthogonal : float
        Norm of the flange position error across the axis [m].
    orientation : float
        Rotation angle from the flange orientation to the held one [rad].
    """

    s_target: float
    along: float
    orthogonal: float
    orientation: float


def tracking_error(
    robot: RobotModel, data: pin.Data, q: np.ndarray, axis: TaskAxis, s: float
) -> TrackingError:
    """Return the flange's `TrackingError` at ``q`` (validated by the caller) against ``s``."""
    placement = flange_pose(robot, data, q)
    error = placement.translation - axis.position(s)
    along = float(error @ axis.direction)
    return TrackingError(
        s_target=float(s),
        along=along,
        orthogonal=float(np.linalg.norm(error - along * axis.direction)),
        orientation=float(np.linalg.norm(pin.log3(axis.rotation @ placement.rotation.T))),
    )
