"""The simulated arm of ``iiwa_sim``: a position-controlled robot the participant pushes on.

It stands in for a driver with the ros2_control forward command convention, so the bridge can
face it or a real arm alike. Each joint position command is one control cycle ``dt``: the arm
moves towards it no faster than its joint velocity limits (`clip_joint_step`) and holds there
(zero-order hold). Its external joint torques, what FRI reports as ``external_torque``
(KUKA's model-based estimate, lbr_fri_idl's LBRState), are tau = J(q)^T F for the wrench F the
person applies to the flange, plus optional seeded noise.

Frames: F is in the robot's base frame (`hvroc_ros.robot.model.base_frame`), moment about the
flange origin. The participant's force arrives in the 1-D hvroc task frame instead, force.x along
the task axis; `applied_wrench` turns either into F.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hvroc_ros.core._validate import check_positive
from hvroc_ros.robot.model import RobotModel
from hvroc_ros.robot.tracking import clip_joint_step
from hvroc_ros.robot.wrench import WRENCH_SIZE, check_torque_noise, joint_torques_from_wrench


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
    """Read a WrenchStamped's content (force [N], torque [Nm]) into a base-frame wrench.

    Frame ``task_frame``: the hvroc 1-D convention, force.x along the unit task axis
    ``direction`` (what sim_human publishes), every other component 0. Frame ``base``: a full
    wrench in base axes. Anything else counts as no wrench (zeros with a ``problem``), so a
    lockstep sim is still answered and keeps stepping.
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


class RobotSim:
    """A position-controlled arm with external joint torques, stepped by its commands.

    ``dt`` (> 0) [s] is the control cycle one command is executed for; ``q0`` [rad] defaults to
    ``robot.q_start``; ``torque_noise_std`` [Nm] (scalar or (nv,)) > 0 needs ``rng``.

    Raises
    ------
    DimensionError, ParameterError
        Bad ``dt``, ``q0`` or noise (checked here, not at the first joint state).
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
        self.noise_std = check_torque_noise(robot, torque_noise_std, rng)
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
        DimensionError, ParameterError
            If the command has the wrong length or is not finite (the arm does not move).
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
