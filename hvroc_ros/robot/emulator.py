"""The driver emulator's arm: a position-controlled robot that behaves like a real KUKA driver.

Not an ideal stand-in like `hvroc_ros.robot.arm_sim.RobotSim`: one `EmulatedArm.cycle` per
driver period (its own clock, asynchronous to the session's sim) does what kuka_drivers and
lbr_fri_ros2_stack do to the data (from their sources; docs/real_robot.md, 'The driver emulator'):

- the position command is smoothed by a first-order filter (time constant
  ``command_time_constant``; lbr's command EMA);
- a joint faster than ``velocity_limit_scale`` times its velocity limit cuts the connection, as
  FRI's command guard does: the cycle returns the reason and the emulator answers no more;
- the external joint torques are a model-based estimate: tau = J^T F plus a constant bias (an
  uncalibrated load) plus white noise, then a first-order low-pass (lbr's
  ``external_torque_cutoff_frequency``, 10 Hz);
- for a wrench driver, lbr's estimated F/T sensor: the damped pseudo-inverse (lambda) of the
  flange Jacobian, the per-component dead band, then into the flange frame;
- a transport delay of whole cycles between measurement and publication.

Pure: the node (:mod:`hvroc_ros.robot.emulator_node`) only translates messages.
"""

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hvroc_ros.core._validate import check_positive
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.robot.model import RobotModel
from hvroc_ros.robot.wrench import (
    apply_dead_band,
    check_torque_noise,
    damped_flange_wrench,
    frame_rotation,
    joint_torques_from_wrench,
)

OUTPUTS = ('joint_torques', 'wrench')


@dataclass(frozen=True)
class EmulatorSettings:
    """Settings of :class:`EmulatedArm` (the node's parameters).

    Attributes
    ----------
    period : float
        Driver cycle [s].
    command_time_constant : float
        First-order smoothing of the commands [s] (0: none).
    velocity_limit_scale : float
        Fraction (0, 1] of the model's joint velocity limits above which the connection is cut.
    torque_noise_std : float
        White noise on each external torque [Nm].
    torque_bias : tuple of float
        Constant bias per joint [Nm]; one value: on every joint; empty: none.
    torque_cutoff_frequency : float
        First-order low-pass of the external torques [Hz] (0: none).
    output : str
        ``joint_torques`` or ``wrench`` (lbr's estimated F/T sensor).
    wrench_frame : str
        Frame of the wrench output, a frame of the model.
    wrench_damping : float
        lambda of the damped pseudo-inverse [-].
    force_dead_band, torque_dead_band : float
        Dead band per component [N], [Nm].
    delay_cycles : int
        Transport delay in whole cycles (>= 0).
    """

    period: float = 0.005
    command_time_constant: float = 0.02
    velocity_limit_scale: float = 1.0
    torque_noise_std: float = 1.0
    torque_bias: tuple[float, ...] = ()
    torque_cutoff_frequency: float = 10.0
    output: str = 'joint_torques'
    wrench_frame: str = ''
    wrench_damping: float = 0.2
    force_dead_band: float = 2.0
    torque_dead_band: float = 0.5
    delay_cycles: int = 0

    def __post_init__(self) -> None:
        check_positive(self.period, 'period')
        if not 0 < self.velocity_limit_scale <= 1:
            raise ParameterError(
                f'velocity_limit_scale: must be in (0, 1], got {self.velocity_limit_scale!r}'
            )
        if self.output not in OUTPUTS:
            raise ParameterError(f'output: expected one of {OUTPUTS}, got {self.output!r}')
        if self.output == 'wrench' and not self.wrench_frame:
            raise ParameterError('wrench_frame: needed for the wrench output')
        for name in ('command_time_constant', 'torque_cutoff_frequency', 'wrench_damping'):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ParameterError(f'{name}: must be finite and >= 0, got {value!r}')
        if self.delay_cycles < 0:
            raise ParameterError(f'delay_cycles: must be >= 0, got {self.delay_cycles!r}')

    def command_gain(self, elapsed: float) -> float:
        """Gain of the command smoothing over ``elapsed`` [s], 1 - exp(-elapsed / constant)."""
        if self.command_time_constant == 0:
            return 1.0
        return 1.0 - math.exp(-elapsed / self.command_time_constant)

    @property
    def torque_filter_gain(self) -> float:
        """Per-cycle gain of the torque low-pass, 1 - exp(-2 pi f_c period) (1: none)."""
        if self.torque_cutoff_frequency == 0:
            return 1.0
        return 1.0 - math.exp(-2 * math.pi * self.torque_cutoff_frequency * self.period)


@dataclass(frozen=True, eq=False)
class DriverSample:
    """What the driver publishes after one cycle.

    Attributes
    ----------
    q, v : (nq,) ndarray
        Joint positions [rad] and velocities [rad/s] at the measurement.
    torques : (nv,) ndarray
        The filtered external torque estimate [Nm] (``joint_torques`` output).
    wrench : (6,) ndarray or None
        The estimated wrench in ``wrench_frame`` axes [N, Nm] (``wrench`` output).
    measured_cycle : int
        The cycle it was measured in (older than the current one by the delay).
    """

    q: np.ndarray
    v: np.ndarray
    torques: np.ndarray
    wrench: np.ndarray | None
    measured_cycle: int


class EmulatedArm:
    """A driver's arm and estimate, one :meth:`cycle` per period; see the module docstring.

    ``q0`` [rad] is where the arm starts (it holds there until the first command); noise > 0
    needs ``rng``.

    Raises
    ------
    DimensionError, ParameterError
        Bad settings, ``q0``, bias or noise.
    """

    def __init__(
        self,
        robot: RobotModel,
        settings: EmulatorSettings,
        *,
        q0: object,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.robot = robot
        self.settings = settings
        self.data = robot.create_data()
        self._q = robot.check_configuration(q0, 'q0').copy()
        self._target = self._q.copy()
        self._v = np.zeros(robot.nv)
        bias = np.asarray(settings.torque_bias or np.zeros(robot.nv), dtype=float)
        if bias.shape == (1,):  # one value: the same on every joint
            bias = np.full(robot.nv, bias[0])
        if bias.shape != (robot.nv,) or not np.all(np.isfinite(bias)):
            raise ParameterError(
                f'torque_bias: expected {robot.nv} finite values or one for every joint (or '
                f'none), got {bias.tolist()}'
            )
        self.bias = bias
        self.noise_std = check_torque_noise(robot, settings.torque_noise_std, rng)
        self.rng = rng
        if settings.output == 'wrench':
            frame_rotation(robot, self.data, self._q, settings.wrench_frame)  # checks the frame
        self._filtered: np.ndarray | None = None
        self._queue: deque[DriverSample] = deque()
        self.cycles = 0
        self.cut = ''
        self.peak_velocity_ratio = 0.0  # largest |v| / cut limit so far [-]

    def command(self, q_command: object) -> None:
        """Take a joint position command (nq,) [rad]; it is followed from the next cycle.

        Raises
        ------
        DimensionError, ParameterError
            Wrong length or not finite (the previous command is kept).
        """
        self._target = self.robot.check_configuration(q_command, 'q_command').copy()

    def cycle(self, applied_wrench: object, elapsed: float | None = None) -> DriverSample | None:
        """Run one driver cycle with the person's flange wrench (6,) [N, Nm] in base axes.

        ``elapsed`` [s] is the time since the previous cycle (default: the period). A real
        driver's cycle is hard realtime; a late timer here must not look like a fast arm, so the
        node passes the wall time it actually took.

        Returns the sample to publish now (None while the transport delay fills, and once the
        connection is cut: then ``cut`` says why).
        """
        if self.cut:
            return None
        settings, robot = self.settings, self.robot
        elapsed = settings.period if elapsed is None else check_positive(elapsed, 'elapsed')
        step = settings.command_gain(elapsed) * pin.difference(robot.model, self._q, self._target)
        velocity = step / elapsed
        limit = settings.velocity_limit_scale * robot.v_max
        ratio = np.abs(velocity) / limit
        self.peak_velocity_ratio = max(self.peak_velocity_ratio, float(ratio.max()))
        over = np.flatnonzero(ratio > 1)
        if over.size:
            joint = int(over[0])
            self.cut = (
                f'joint {robot.joint_names[joint]} commanded at {abs(velocity[joint]):.3f} rad/s '
                f'> its limit {limit[joint]:.3f} rad/s (velocity_limit_scale '
                f'{settings.velocity_limit_scale}) in cycle {self.cycles}: connection cut'
            )
            return None
        self._q = pin.integrate(robot.model, self._q, step)
        self._v = velocity
        raw = joint_torques_from_wrench(
            robot, self.data, self._q, applied_wrench, noise_std=self.noise_std, rng=self.rng
        ) + self.bias
        alpha = settings.torque_filter_gain
        self._filtered = raw if self._filtered is None else self._filtered + alpha * (
            raw - self._filtered
        )
        wrench = None
        if settings.output == 'wrench':
            in_base = apply_dead_band(
                damped_flange_wrench(
                    robot, self.data, self._q, self._filtered, settings.wrench_damping
                ),
                np.repeat([settings.force_dead_band, settings.torque_dead_band], 3),
            )
            rotation = frame_rotation(robot, self.data, self._q, settings.wrench_frame)
            wrench = np.concatenate([rotation.T @ in_base[:3], rotation.T @ in_base[3:]])
        sample = DriverSample(
            self._q.copy(), self._v.copy(), self._filtered.copy(), wrench, self.cycles
        )
        self._queue.append(sample)
        self.cycles += 1
        if len(self._queue) <= settings.delay_cycles:
            return None
        return self._queue.popleft()

