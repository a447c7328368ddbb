"""Pure logic of the two robot nodes, ``iiwa_sim`` and ``iiwa_admittance_bridge`` (no ROS).

In a robot session the handle of the simulated 1-D mass is the flange of an arm (the KUKA LBR
iiwa 14 R820 by default, any fixed-base arm of :mod:`hvroc_ros.robot.model`). One lockstep
step k (every message stamped with the nominal time of step k):

1. mass_damper_sim publishes ``/hvroc/state`` (p_k); the bridge turns p_k into a joint command;
2. sim_human answers with its force f_k on ``/iiwa/ee_wrench_applied`` (instead of
   ``/hvroc/human/wrench``);
3. iiwa_sim answers with ``/iiwa/joint_states``: q, and tau = J(q)^T (f_k d) as effort;
4. the bridge sends its command on ``/iiwa/forward_position_controller/commands`` and answers
   with ``/hvroc/human/wrench``: the estimated force along the axis, = f_k;
5. mass_damper_sim integrates f_k and publishes state k+1.

(Step 4 is ``command_on: joint_states``; with ``command_on: state`` the command leaves in
step 1, see :mod:`hvroc_ros.nodes.iiwa_admittance_bridge`.)

- :class:`RobotSim` is the simulated arm: a position-controlled robot that moves towards each
  joint position command for one control cycle ``dt`` no faster than its joint velocity limits
  (:func:`hvroc_ros.robot.tracking.clip_joint_step`) and holds between commands (zero-order
  hold), and whose external joint torques are tau = J(q)^T F for the wrench F the person
  applies to the flange, plus optional seeded Gaussian noise.
- :class:`Bridge` is the admittance bridge: from a joint state (q, tau) it estimates the flange
  wrench by least squares with a singularity guard and a dead band
  (:func:`hvroc_ros.robot.wrench.estimate_wrench`) and returns its component along the task
  axis, the human force on the mass; from a mass position p it computes the joint command that
  puts the flange at s = p on the task axis with the start pose's orientation
  (:func:`hvroc_ros.robot.tracking.track_axis`); and it keeps the tracking error of the measured
  flange against the command the robot was sent.

Frames: the robot's base frame ("robot world", the URDF root link) carries the 6-D wrench
``[Fx, Fy, Fz, Mx, My, Mz]`` (force in base axes, moment about the flange origin). The hvroc
task frame (``world`` of :mod:`hvroc_ros.nodes._ros`) is 1-D: its force.x is the force along
the task axis, which is the unit vector ``direction`` of the base frame (world y by default).
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from hvroc_ros.core._validate import as_array, check_positive
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.robot.model import (
    EXAMPLE_ROBOT_ARMS,
    RobotModel,
    flange_jacobian,
    load_example_robot_arm,
    load_iiwa14,
)
from hvroc_ros.robot.tracking import IKSettings, TaskAxis, clip_joint_step, track_axis
from hvroc_ros.robot.wrench import (
    DEFAULT_SIGMA_MIN,
    WRENCH_SIZE,
    WrenchEstimate,
    estimate_wrench,
    joint_torques_from_wrench,
)

IIWA14 = 'iiwa14'
ROBOT_CHOICES = (IIWA14, *EXAMPLE_ROBOT_ARMS)


# -- models and start poses -------------------------------------------------------------------


def load_robot(name: str, urdf_file: str = '') -> RobotModel:
    """Load the arm named by the ``robot`` parameter of the robot nodes.

    Parameters
    ----------
    name : str
        One of `ROBOT_CHOICES`: ``'iiwa14'`` (the shipped KUKA LBR iiwa 14 R820) or an arm of
        example-robot-data (``'panda'``).
    urdf_file : str
        iiwa14 only: a URDF to load instead of the shipped one (same joint and frame names).

    Returns
    -------
    robot : RobotModel

    Raises
    ------
    ParameterError
        Unknown name, or ``urdf_file`` given for an example-robot-data arm.
    """
    if name == IIWA14:
        return load_iiwa14(urdf_file or None)
    if name not in EXAMPLE_ROBOT_ARMS:
        raise ParameterError(f'robot: expected one of {ROBOT_CHOICES}, got {name!r}')
    if urdf_file:
        raise ParameterError(f'urdf_file: only for {IIWA14}; {name} comes from example-robot-data')
    return load_example_robot_arm(name)


def base_frame(robot: RobotModel) -> str:
    """Return the name of the robot's base frame (the URDF root link, Pinocchio frame 1)."""
    return robot.model.frames[1].name


def flange_sigma_min(robot: RobotModel, data: pin.Data, q: np.ndarray) -> float:
    """Return the smallest singular value of the flange Jacobian at ``q`` (0 if nv < 6)."""
    if robot.nv < WRENCH_SIZE:
        return 0.0
    return float(np.linalg.svd(flange_jacobian(robot, data, q), compute_uv=False)[-1])


def start_configuration(
    robot: RobotModel,
    positions: Sequence[float] = (),
    *,
    sigma_min_threshold: float = DEFAULT_SIGMA_MIN,
) -> np.ndarray:
    """Return the start pose of a robot session, refusing singular poses.

    Parameters
    ----------
    robot : RobotModel
    positions : sequence of float
        Joint positions [rad]; empty for ``robot.q_start`` (the bent, well-conditioned pose,
        `hvroc_ros.robot.model.iiwa14_start_pose` for the iiwa).
    sigma_min_threshold : float
        Refuse a pose whose flange Jacobian has a smallest singular value <= this: no wrench
        could be estimated there (the straight iiwa, q = 0, has 0).

    Returns
    -------
    q : (nq,) ndarray

    Raises
    ------
    DimensionError
        Wrong number of positions.
    ParameterError
        Not finite, outside the joint limits, or singular.
    """
    q = (
        robot.q_start.copy()
        if len(positions) == 0
        else robot.check_configuration(positions, 'start_positions')
    )
    if np.any(q < robot.q_min) or np.any(q > robot.q_max):
        raise ParameterError(f'start_positions: outside the joint limits of {robot.name}: {q}')
    sigma = flange_sigma_min(robot, robot.create_data(), q)
    if sigma <= sigma_min_threshold:
        raise ParameterError(
            f'start_positions: singular start pose of {robot.name} (smallest singular value of '
            f'the flange Jacobian {sigma:.3g} <= {sigma_min_threshold:.3g}); use a bent pose'
        )
    return q


def unit_direction(direction: object) -> np.ndarray:
    """Return ``direction`` (3,) normalised to unit length.

    Raises
    ------
    DimensionError
        If it is not a 3-vector.
    ParameterError
        If it is zero or not finite.
    """
    direction = as_array(direction, (3,), 'task_direction')
    norm = float(np.linalg.norm(direction))
    if norm == 0:
        raise ParameterError('task_direction: must not be zero')
    return direction / norm


# -- the human's wrench on the flange ---------------------------------------------------------


@dataclass(frozen=True, eq=False)
class AppliedWrench:
    """A wrench message read into the base frame.

    Attributes
    ----------
    wrench : (6,) ndarray
        [N, Nm] in base axes, moment about the flange origin; zeros if ``problem``.
    problem : str
        Empty if the message was usable; else why it counts as no wrench.
    """

    wrench: np.ndarray
    problem: str = ''


def applied_wrench(
    frame_id: str,
    force: Sequence[float],
    torque: Sequence[float],
    *,
    task_frame: str,
    base: str,
    direction: np.ndarray,
) -> AppliedWrench:
    """Read a WrenchStamped's content into a base-frame wrench.

    Parameters
    ----------
    frame_id : str
        ``task_frame``: the hvroc 1-D convention, force.x [N] along the task axis (what
        sim_human publishes); the other components must be 0. ``base``: a full wrench in base
        axes (moment about the flange origin).
    force, torque : (3,) sequence of float
        [N], [Nm].
    task_frame, base : str
        Names of the two accepted frames.
    direction : (3,) ndarray
        Unit task axis in base axes.

    Returns
    -------
    applied : AppliedWrench
        Zero wrench with a ``problem`` for an unknown frame, non-finite values, or off-axis
        components in the task frame.
    """
    values = np.array([*force, *torque], dtype=float)
    if not np.all(np.isfinite(values)):
        return AppliedWrench(np.zeros(WRENCH_SIZE), f'not finite: {values.tolist()}')
    if frame_id == task_frame:
        if np.any(values[1:] != 0):
            return AppliedWrench(
                np.zeros(WRENCH_SIZE),
                f'frame {task_frame!r} carries force.x along the task axis only, got '
                f'{values.tolist()}',
            )
        return AppliedWrench(np.concatenate([values[0] * direction, np.zeros(3)]))
    if frame_id == base:
        return AppliedWrench(values)
    return AppliedWrench(
        np.zeros(WRENCH_SIZE), f'unknown frame {frame_id!r} (expected {task_frame!r} or {base!r})'
    )


# -- the simulated arm ------------------------------------------------------------------------


class RobotSim:
    """A position-controlled arm with external joint torques, stepped by its commands.

    Each joint position command is one control cycle of ``dt``: the arm moves towards it as far
    as the joint velocity limits allow (`clip_joint_step`, also clipped to the position limits)
    and then holds (zero-order hold) until the next command. Its external joint torques are
    tau = J(q)^T F at the current q, plus white Gaussian noise.

    Parameters
    ----------
    robot : RobotModel
    dt : float
        Control cycle [s] (> 0): the time one command is executed for.
    q0 : (nq,) array_like, optional
        Start configuration [rad]; ``robot.q_start`` if omitted.
    torque_noise_std : float or (nv,) array_like
        Std of the noise on each external joint torque [Nm], >= 0.
    rng : numpy.random.Generator, optional
        Required when ``torque_noise_std`` > 0.

    Raises
    ------
    ParameterError
        ``dt`` not > 0, noise without a generator, or ``q0`` not finite.
    """

    def __init__(
        self,
        robot: RobotModel,
        dt: float,
        *,
        q0: object = None,
        torque_noise_std: object = 0.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.robot = robot
        self.data = robot.create_data()
        self.dt = check_positive(dt, 'dt')
        self._q = robot.q_start.copy() if q0 is None else robot.check_configuration(q0).copy()
        self._v = np.zeros(robot.nv)
        self.noise_std = np.asarray(torque_noise_std, dtype=float)
        if np.any(self.noise_std > 0) and not isinstance(rng, np.random.Generator):
            raise ParameterError('rng: a numpy.random.Generator is required when noise > 0')
        self.rng = rng
        self.commands = 0

    @property
    def q(self) -> np.ndarray:
        """Joint positions (nq,) [rad] (a copy)."""
        return self._q.copy()

    @property
    def v(self) -> np.ndarray:
        """Joint velocities (nv,) [rad/s] of the last control cycle (a copy)."""
        return self._v.copy()

    def follow(self, q_command: object) -> np.ndarray:
        """Execute one command for one cycle ``dt``; return the new joint positions (nq,).

        Raises
        ------
        DimensionError
            If the command has the wrong length.
        ParameterError
            If it is not finite (the arm does not move).
        """
        q_next = clip_joint_step(self.robot, self._q, q_command, self.dt)
        self._v = pin.difference(self.robot.model, self._q, q_next) / self.dt
        self._q = q_next
        self.commands += 1
        return self._q.copy()

    def external_torques(self, wrench: object) -> np.ndarray:
        """Return the external joint torques (nv,) [Nm] of a flange wrench (6,) at the current q.

        Raises
        ------
        DimensionError, ParameterError
            If the wrench is not a finite (6,) vector.
        """
        return joint_torques_from_wrench(
            self.robot, self.data, self._q, wrench, noise_std=self.noise_std, rng=self.rng
        )


# -- joint state plumbing ---------------------------------------------------------------------


class JointOrder:
    """Maps the joint names of a joint state message onto the model's configuration order.

    A driver's joint_state_broadcaster may order joints differently from the URDF; the mapping
    is cached per name tuple. Joints the model does not have are ignored.

    Parameters
    ----------
    joint_names : sequence of str
        The model's joint names, in configuration order (nq == nv: revolute or prismatic).
    """

    def __init__(self, joint_names: Sequence[str]) -> None:
        self.joint_names = tuple(joint_names)
        self._cache: dict[tuple[str, ...], np.ndarray] = {}

    def indices(self, names: Sequence[str]) -> np.ndarray:
        """Return, for each model joint, its index in ``names``.

        Raises
        ------
        ParameterError
            If a model joint is missing or a name is repeated.
        """
        key = tuple(names)
        found = self._cache.get(key)
        if found is None:
            if len(set(key)) != len(key):
                raise ParameterError(f'joint state: repeated joint names {list(key)}')
            position = {name: i for i, name in enumerate(key)}
            missing = [n for n in self.joint_names if n not in position]
            if missing:
                raise ParameterError(f'joint state: missing joints {missing} (got {list(key)})')
            found = np.array([position[n] for n in self.joint_names], dtype=int)
            self._cache[key] = found
        return found

    def take(self, names: Sequence[str], values: Sequence[float], what: str) -> np.ndarray:
        """Return ``values`` (one per name) in model order.

        Raises
        ------
        ParameterError
            Missing or repeated joints, or not one value per name.
        """
        if len(values) != len(names):
            raise ParameterError(f'joint state: {len(values)} {what} for {len(names)} names')
        return np.asarray(values, dtype=float)[self.indices(names)]


# -- the admittance bridge --------------------------------------------------------------------


@dataclass(frozen=True)
class BridgeSettings:
    """Settings of :class:`Bridge`.

    Attributes
    ----------
    sigma_min_threshold : float
        Refuse the wrench estimate when the flange Jacobian's smallest singular value is <= this.
    force_dead_band, torque_dead_band : float
        Dead band per component [N], [Nm] (>= 0; 0: unbiased, for identification).
    axis_limit : float
        Largest |s| the flange is sent to [m]; a mass beyond it is followed to the limit only.
    max_axis_step : float
        Largest change of s from one command to the next [m] (inf: none). A mass that moves
        faster, or that starts away from where the arm is, is followed at that pace, so an arm
        is never sent a jump (the node sets it from ``max_axis_speed`` and dt).
    ik : IKSettings
    """

    sigma_min_threshold: float = DEFAULT_SIGMA_MIN
    force_dead_band: float = 0.0
    torque_dead_band: float = 0.0
    axis_limit: float = 0.3
    max_axis_step: float = math.inf
    ik: IKSettings = field(default_factory=IKSettings)

    def __post_init__(self) -> None:
        check_positive(self.axis_limit, 'axis_limit')
        if not self.max_axis_step > 0:
            raise ParameterError(
                f'max_axis_step: must be > 0 (inf: none), got {self.max_axis_step!r}'
            )

    @property
    def dead_band(self) -> np.ndarray:
        """The (6,) dead band [N, N, N, Nm, Nm, Nm]."""
        return np.repeat([self.force_dead_band, self.torque_dead_band], 3).astype(float)


@dataclass(frozen=True, eq=False)
class Command:
    """A joint position command of the bridge.

    Attributes
    ----------
    q : (nq,) ndarray
        Joint positions [rad].
    s : float
        Where it puts the flange along the task axis [m].
    p : float
        The mass position it answers [m] (s = p unless clamped, slewed or held).
    clamped : bool
        |p| exceeded ``axis_limit``.
    slewed : bool
        s is short of p (or of the limit) by more than ``max_axis_step`` allowed in one step.
    held : bool
        The IK did not converge; ``q`` is the previous command.
    iterations : int
        Newton steps of the IK.
    """

    q: np.ndarray
    s: float
    p: float
    clamped: bool
    slewed: bool
    held: bool
    iterations: int


@dataclass(frozen=True)
class TrackingError:
    """Measured flange pose against the target of the command the robot was sent.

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
    """Return the flange's :class:`TrackingError` at ``q`` against ``axis.position(s)``."""
    pin.forwardKinematics(robot.model, data, q)
    placement = pin.updateFramePlacement(robot.model, data, robot.ee_frame_id)
    error = placement.translation - axis.position(s)
    along = float(error @ axis.direction)
    return TrackingError(
        s_target=float(s),
        along=along,
        orthogonal=float(np.linalg.norm(error - along * axis.direction)),
        orientation=float(np.linalg.norm(pin.log3(axis.rotation @ placement.rotation.T))),
    )


class TrackingStats:
    """Running max and RMS of the tracking errors (no allocation per update)."""

    FIELDS = ('along', 'orthogonal', 'orientation')

    def __init__(self) -> None:
        self.count = 0
        self._max = dict.fromkeys(self.FIELDS, 0.0)
        self._sum_sq = dict.fromkeys(self.FIELDS, 0.0)

    def update(self, error: TrackingError) -> None:
        """Add one error."""
        self.count += 1
        for name in self.FIELDS:
            value = abs(getattr(error, name))
            self._max[name] = max(self._max[name], value)
            self._sum_sq[name] += value * value

    def summary(self) -> dict[str, float]:
        """Return ``{<field>_max, <field>_rms}`` [m, rad] and ``count``."""
        out: dict[str, float] = {'count': self.count}
        for name in self.FIELDS:
            out[f'{name}_max'] = self._max[name]
            out[f'{name}_rms'] = np.sqrt(self._sum_sq[name] / self.count) if self.count else 0.0
        return out


@dataclass(frozen=True, eq=False)
class BridgeForce:
    """What the bridge makes of one joint state.

    Attributes
    ----------
    force : float
        Force on the mass along the task axis [N]; 0 if the estimate was refused.
    estimate : WrenchEstimate
    """

    force: float
    estimate: WrenchEstimate


class Bridge:
    """The admittance bridge between a 1-D simulated mass and an arm (pure).

    Parameters
    ----------
    robot : RobotModel
    axis : TaskAxis
        Task axis; s = 0 is the flange at the start pose.
    q_start : (nq,) array_like, optional
        Start pose [rad]: first IK warm start and the IK posture; ``robot.q_start`` if omitted.
    settings : BridgeSettings, optional

    Notes
    -----
    Commands: :meth:`on_state` computes the command for a mass position (warm-started from the
    previous solution; if the IK does not converge the previous command is held), and
    :meth:`take_command` hands out the newest one and makes it the tracking reference, so
    :meth:`track` measures a joint state against the command the robot was last sent (s = 0,
    the start pose, before the first). :meth:`on_joint_state` is the force path alone.
    """

    def __init__(
        self,
        robot: RobotModel,
        axis: TaskAxis,
        *,
        q_start: object = None,
        settings: BridgeSettings | None = None,
    ) -> None:
        if robot.nq != robot.nv:
            raise ParameterError(f'{robot.name}: joints with nq != nv are not supported')
        self.robot = robot
        self.axis = axis
        self.settings = settings or BridgeSettings()
        self.q_start = (
            robot.q_start.copy()
            if q_start is None
            else robot.check_configuration(q_start, 'q_start').copy()
        )
        self.data = robot.create_data()
        dead_band = self.settings.dead_band
        self._dead_band = dead_band if np.any(dead_band > 0) else 0.0  # scalar: faster check
        self._q_ik = self.q_start.copy()
        self.latest: Command | None = None
        self.sent: Command | None = None
        self.stats = TrackingStats()
        self.refusals = 0
        self.ik_failures = 0
        self.clamped = 0
        self.slewed = 0

    def on_state(self, p: float) -> Command:
        """Compute the joint command that puts the flange at s = p (clamped, slewed) on the axis.

        Raises
        ------
        ParameterError
            If ``p`` is not finite.
        """
        limit, step = self.settings.axis_limit, self.settings.max_axis_step
        target = float(np.clip(p, -limit, limit))
        clamped = target != p
        previous_s = 0.0 if self.latest is None else self.latest.s  # s = 0: the start pose
        s = previous_s + float(np.clip(target - previous_s, -step, step))
        slewed = s != target
        self.clamped += clamped
        self.slewed += slewed
        result = track_axis(
            self.robot,
            self.data,
            self._q_ik,
            self.axis,
            s,
            q_posture=self.q_start,
            settings=self.settings.ik,
        )
        if result.converged:
            self._q_ik = result.q
            command = Command(
                result.q.copy(), s, float(p), clamped, slewed, False, result.iterations
            )
        else:
            self.ik_failures += 1
            command = Command(
                self._q_ik.copy(), previous_s, float(p), clamped, slewed, True, result.iterations
            )
        self.latest = command
        return command

    def take_command(self) -> Command | None:
        """Return the newest command (None before the first state) and mark it as sent."""
        if self.latest is not None:
            self.sent = self.latest
        return self.latest

    def on_joint_state(self, q: object, tau: object) -> BridgeForce:
        """Estimate the human force along the axis from external joint torques.

        Parameters
        ----------
        q : (nq,) array_like
            Measured joint positions [rad], model order.
        tau : (nv,) array_like
            External joint torques [Nm], model order.

        Returns
        -------
        result : BridgeForce
            ``force`` = 0 N when the estimate is refused (near a singularity).

        Raises
        ------
        DimensionError, ParameterError
            Wrong shapes or non-finite values.
        """
        q = self.robot.check_configuration(q)
        estimate = estimate_wrench(
            self.robot,
            self.data,
            q,
            tau,
            sigma_min_threshold=self.settings.sigma_min_threshold,
            dead_band=self._dead_band,
        )
        if estimate.valid:
            force = float(estimate.wrench[:3] @ self.axis.direction)
        else:
            force = 0.0
            self.refusals += 1
        return BridgeForce(force, estimate)

    def track(self, q: object) -> TrackingError:
        """Return (and add to ``stats``) the tracking error of the measured q (nq,) [rad].

        Measured against the target of the command last handed out by `take_command` (the
        start pose, s = 0, before the first).

        Raises
        ------
        DimensionError, ParameterError
            Wrong shape or non-finite values.
        """
        q = self.robot.check_configuration(q)
        s_target = 0.0 if self.sent is None else self.sent.s
        error = tracking_error(self.robot, self.data, q, self.axis, s_target)
        self.stats.update(error)
        return error


# -- logging and timing ---------------------------------------------------------------------


class LogThrottle:
    """At most one log per kind of problem and period; counts what it held back.

    rclpy's ``throttle_duration_sec`` keys on the calling line, so problems reported through one
    helper would hide each other; this keys on a name.

    Parameters
    ----------
    period_s : float
        Smallest time between two logs of one kind [s]; 0 logs everything.
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = float(period_s)
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def admit(self, key: str, now_s: float) -> int | None:
        """Return None to hold this one back, else how many of this kind were held back."""
        last = self._last.get(key)
        if last is not None and now_s - last < self.period_s:
            self._held[key] = self._held.get(key, 0) + 1
            return None
        self._last[key] = now_s
        return self._held.pop(key, 0)


class CycleTimes:
    """Durations of a callback [ns], preallocated (later ones are counted, not kept).

    Parameters
    ----------
    capacity : int
    """

    def __init__(self, capacity: int = 200_000) -> None:
        self._ns = np.zeros(int(capacity), dtype=np.int64)
        self.count = 0

    def record(self, duration_ns: int) -> None:
        """Note one duration."""
        if self.count < self._ns.shape[0]:
            self._ns[self.count] = duration_ns
        self.count += 1

    def summary(self) -> dict[str, float]:
        """Return count and median / p99 / max [us] (zeros if empty)."""
        kept = self._ns[: min(self.count, self._ns.shape[0])] / 1e3
        if kept.size == 0:
            return {'count': 0, 'median_us': 0.0, 'p99_us': 0.0, 'max_us': 0.0}
        return {
            'count': self.count,
            'median_us': float(np.median(kept)),
            'p99_us': float(np.percentile(kept, 99)),
            'max_us': float(kept.max()),
        }
