"""The admittance bridge of ``iiwa_admittance_bridge``: the arm as the handle of a 1-D mass.

Two paths. Force: from a joint state (q, external torques tau) the flange wrench by least
squares with a singularity guard and a dead band (`estimate_wrench`); its component along the
task axis is the human force on the mass. Position: from a mass position p the joint command that
puts the flange at s = p on the task axis with the start pose's orientation (`track_axis`),
clamped to the axis limit and slewed so that an arm is never sent a jump. It also keeps what
the node reports: the tracking error of the measured flange against the command the robot was
sent, refusals, IK failures and callback times.

Zeroing (docs/real_robot.md, "Zeroing the force estimate"): a driver's torque or wrench
estimate has an offset at rest that depends on the pose and the tool. `BiasMeter` collects the
inputs of a hands-off phase and gives their `RestBias`; once set (`Bridge.set_bias`) it is
subtracted from every input, in the input's own terms (joint torques, or the driver's wrench in
its frame), before the estimate.

Pure: the node (:mod:`hvroc_ros.robot.bridge_node`) only translates messages.
"""

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hvroc_ros.core._validate import as_array, check_positive
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.robot.model import DEFAULT_SIGMA_MIN, RobotModel, start_configuration
from hvroc_ros.robot.tracking import (
    IKSettings,
    TaskAxis,
    TrackingError,
    horizontal_task_axis,
    track_axis,
    tracking_error,
    unit_direction,
)
from hvroc_ros.robot.wrench import WRENCH_SIZE, WrenchEstimate, estimate_wrench, frame_rotation

# What a rest bias is measured on: external joint torques (kuka_drivers, LBRState) or a driver's
# flange wrench in its frame (lbr's force_torque_broadcaster).
BIAS_INPUTS = ('joint_torques', 'wrench')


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


def _checked_wrench(force: Sequence[float], torque: Sequence[float]) -> np.ndarray:
    wrench = np.array([*force, *torque], dtype=float)
    if wrench.shape != (WRENCH_SIZE,) or not np.all(np.isfinite(wrench)):
        raise ParameterError(f'wrench: expected 6 finite values, got {wrench.tolist()}')
    return wrench


@dataclass(frozen=True, eq=False)
class RestBias:
    """The rest bias of a driver's force input, measured hands-off (:class:`BiasMeter`).

    Attributes
    ----------
    input : str
        One of :data:`BIAS_INPUTS`.
    offset : ndarray
        What is subtracted from each input: (nv,) joint torques [Nm], or (6,) the wrench in
        the driver's frame [N, Nm].
    force : (3,) ndarray
        The offset as a force at the flange, base axes [N].
    along : float
        Its component along the task axis [N]: what the mass would have felt.
    noise : (3,) ndarray
        Standard deviation of each component of the flange force over the samples [N].
    noise_along : float
        Standard deviation of the force along the task axis [N].
    samples : int
    q : (nq,) ndarray
        Mean joint positions over the phase [rad].
    """

    input: str
    offset: np.ndarray
    force: np.ndarray
    along: float
    noise: np.ndarray
    noise_along: float
    samples: int
    q: np.ndarray

    @property
    def magnitude(self) -> float:
        """|force| [N]."""
        return float(np.linalg.norm(self.force))

    @property
    def noise_magnitude(self) -> float:
        """|noise| [N], the flange force's scatter about its mean."""
        return float(np.linalg.norm(self.noise))

    def drift(self, reference: Sequence[float]) -> float:
        """Return |force - reference| [N] for another measurement's flange force (3,) [N]."""
        return float(np.linalg.norm(self.force - as_array(reference, (3,), 'reference_bias')))

    def as_record(self) -> dict[str, Any]:
        """Return the bias as plain data (the bridge's report, session.json, preflight)."""
        return {
            'input': self.input,
            'offset': self.offset.tolist(),
            'force': self.force.tolist(),
            'magnitude': self.magnitude,
            'along_axis': self.along,
            'noise': self.noise.tolist(),
            'noise_magnitude': self.noise_magnitude,
            'noise_along_axis': self.noise_along,
            'samples': self.samples,
            'q': self.q.tolist(),
        }


class Bridge:
    """The admittance bridge between a 1-D simulated mass and an arm.

    ``axis`` has s = 0 at the flange in the start pose ``q_start`` (``robot.q_start`` if
    omitted), which is also the first IK warm start and the IK posture, and the pose the slew
    starts from: a real arm must be there when the bridge starts.

    :meth:`on_state` computes the command for a mass position (warm-started from the previous
    solution; if the IK does not converge the previous command is held). :meth:`take_command`
    hands out the newest one and makes it the tracking reference, so :meth:`track` measures a
    joint state against the command the robot was last sent, not against the mass, which the
    arm follows one step behind. :meth:`on_joint_state` is the force path alone.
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
        self.bias: RestBias | None = None

    def set_bias(self, bias: RestBias | None) -> None:
        """Subtract ``bias`` from every force input from now on (None: no more)."""
        self.bias = bias

    def on_state(self, p: float, max_step: float = math.inf) -> Command:
        """Compute the joint command that puts the flange at s = p (clamped, slewed) on the axis.

        ``max_step`` [m] bounds this command's change below ``max_axis_step`` (facing a driver:
        the axis speed times the wall time since the previous command, so states that arrive
        back to back, as after a stall, never add up to a jump on the driver's clock).

        Raises
        ------
        ParameterError
            If ``p`` is not finite.
        """
        limit = self.settings.axis_limit
        step = min(self.settings.max_axis_step, max_step)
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
        """Estimate the human force along the axis from q (nq,) [rad] and tau (nv,) [Nm].

        Both in model joint order. A joint torque rest bias (:meth:`set_bias`) is subtracted
        first. A refused estimate (near a singularity) gives 0 N, the safe input for the mass:
        it coasts down under its damping.

        Raises
        ------
        DimensionError, ParameterError
            Wrong shapes or non-finite values.
        """
        q = self.robot.check_configuration(q)
        if self.bias is not None and self.bias.input == 'joint_torques':
            tau = as_array(tau, (self.robot.nv,), 'tau_ext') - self.bias.offset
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

    def on_wrench(
        self, q: object, force: Sequence[float], torque: Sequence[float], frame: str
    ) -> BridgeForce:
        """Project a driver's wrench, in the axes of model frame ``frame`` at q, onto the axis.

        For a driver that estimates the flange wrench itself (lbr's force_torque_broadcaster,
        frame ``lbr_link_ee``): rotated into base axes at the arm's newest joint positions q
        (nq,) [rad]; the force [N] along the task axis is the human force (the moment, about
        the frame's origin, adds nothing along a force axis). No singularity guard: the driver
        made the estimate. A wrench rest bias (:meth:`set_bias`) is subtracted first.

        Raises
        ------
        DimensionError, ParameterError
            A bad q, a frame the model does not have, non-finite values.
        """
        wrench = _checked_wrench(force, torque)
        if self.bias is not None and self.bias.input == 'wrench':
            wrench = wrench - self.bias.offset
        rotation = frame_rotation(self.robot, self.data, q, frame)
        in_base = np.concatenate([rotation @ wrench[:3], rotation @ wrench[3:]])
        estimate = WrenchEstimate(
            wrench=in_base, raw_wrench=in_base, valid=True, reason='',
            sigma_min=float('nan'), residual=float('nan'),
        )
        return BridgeForce(float(in_base[:3] @ self.axis.direction), estimate)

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


class BiasMeter:
    """Collects a driver's force inputs at rest; :meth:`result` gives their :class:`RestBias`.

    ``frame`` is the wrench input's frame (``input`` ``wrench``). The inputs are taken as they
    come, before any bias the bridge subtracts.
    """

    def __init__(self, bridge: Bridge, input: str, frame: str = '') -> None:
        if input not in BIAS_INPUTS:
            raise ParameterError(f'rest bias input: expected one of {BIAS_INPUTS}, got {input!r}')
        self.bridge = bridge
        self.input = input
        self.frame = frame
        self._q: list[np.ndarray] = []
        self._values: list[np.ndarray] = []

    @property
    def samples(self) -> int:
        """Inputs collected so far."""
        return len(self._values)

    def add_torques(self, q: object, tau: object) -> None:
        """Add external joint torques (nv,) [Nm] at q (nq,) [rad].

        Raises
        ------
        DimensionError, ParameterError
            Wrong shapes or non-finite values (nothing is added).
        """
        robot = self.bridge.robot
        q = robot.check_configuration(q)
        self._values.append(as_array(tau, (robot.nv,), 'tau_ext'))
        self._q.append(q)

    def add_wrench(self, q: object, force: Sequence[float], torque: Sequence[float]) -> None:
        """Add a driver's wrench [N, Nm] in ``frame`` axes at q (nq,) [rad].

        Raises
        ------
        DimensionError, ParameterError
            A bad q or non-finite values (nothing is added).
        """
        q = self.bridge.robot.check_configuration(q)
        self._values.append(_checked_wrench(force, torque))
        self._q.append(q)

    def _flange_force(self, q: np.ndarray, value: np.ndarray) -> np.ndarray:
        bridge = self.bridge
        if self.input == 'wrench':
            return frame_rotation(bridge.robot, bridge.data, q, self.frame) @ value[:3]
        estimate = estimate_wrench(
            bridge.robot, bridge.data, q, value,
            sigma_min_threshold=bridge.settings.sigma_min_threshold,
        )
        if not estimate.valid:
            raise ParameterError(f'rest bias: {estimate.reason}')
        return estimate.raw_wrench[:3]

    def result(self) -> RestBias:
        """Return the mean input as the bias, with its flange force and the force's scatter.

        Raises
        ------
        ParameterError
            Fewer than two samples, or a pose where no wrench can be estimated.
        """
        if self.samples < 2:
            raise ParameterError(f'rest bias: {self.samples} force inputs, need at least 2')
        values, qs = np.array(self._values), np.array(self._q)
        forces = np.array([self._flange_force(q, v) for q, v in zip(qs, values, strict=True)])
        direction = self.bridge.axis.direction
        q_mean, offset = qs.mean(axis=0), values.mean(axis=0)
        force = self._flange_force(q_mean, offset)
        return RestBias(
            input=self.input,
            offset=offset,
            force=force,
            along=float(force @ direction),
            noise=forces.std(axis=0),
            noise_along=float((forces @ direction).std()),
            samples=self.samples,
            q=q_mean,
        )


def axis_speed(params: Mapping[str, Any]) -> float:
    """Return the bridge's largest commanded flange speed [m/s]: a driver's is its own."""
    # A driver's joints are limited for real: config/robot.yaml says why 0.5 m/s.
    driver = params['input_kind'] != 'joint_states'
    return params['driver_max_axis_speed' if driver else 'max_axis_speed']


def bridge_from_parameters(robot: RobotModel, params: Mapping[str, Any]) -> Bridge:
    """Return the bridge that the ``iiwa_admittance_bridge`` parameters ``params`` describe.

    The node's and preflight's (which measures the rest bias and the start pose as the bridge
    will see them).

    Raises
    ------
    DimensionError, ParameterError
        A bad or singular start pose, a task direction that is not a horizontal 3-vector.
    """
    q0 = start_configuration(
        robot, params['start_positions'], sigma_min_threshold=params['sigma_min_threshold']
    )
    axis = horizontal_task_axis(
        robot, robot.create_data(), q0, unit_direction(params['task_direction'], 'task_direction')
    )
    tolerance = params['ik_tolerance']
    settings = BridgeSettings(
        sigma_min_threshold=params['sigma_min_threshold'],
        force_dead_band=params['force_dead_band'],
        torque_dead_band=params['torque_dead_band'],
        axis_limit=params['axis_limit'],
        max_axis_step=axis_speed(params) * params['dt'],
        ik=IKSettings(
            max_iterations=params['ik_max_iterations'],
            position_tolerance=tolerance,
            orientation_tolerance=tolerance,
        ),
    )
    return Bridge(robot, axis, q_start=q0, settings=settings)


class JointOrder:
    """Maps the joint names of a joint state message onto the model's configuration order.

    A driver's joint_state_broadcaster may order joints differently from the URDF, and add
    joints the model does not have (ignored); the mapping is cached per name tuple. The model
    has nq == nv, so one name per configuration entry.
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
