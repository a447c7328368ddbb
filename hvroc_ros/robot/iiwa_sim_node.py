"""iiwa_sim: the simulated arm (KUKA LBR iiwa 14 R820 by default) that the participant holds.

It stands in for a position-controlled robot driver with the ros2_control forward command
convention (:class:`hvroc_ros.robot.arm_sim.RobotSim` holds the logic):

- subscribes to ``command_topic`` (std_msgs/Float64MultiArray, joint positions [rad] in model
  joint order). Each command is one control cycle of ``dt`` (the session dt): the arm moves
  towards it no faster than its joint velocity limits and holds there until the next one;
- subscribes to ``applied_wrench_topic`` (geometry_msgs/WrenchStamped): the wrench the person
  applies to the flange, in frame ``task_frame`` (force.x along ``task_direction``, what
  sim_human publishes) or in the robot's base link (a full wrench);
- answers every applied wrench with one ``joint_states_topic`` message (sensor_msgs/JointState)
  stamped with the wrench's stamp: name, position and velocity of the arm, effort = external
  joint torques tau = J(q)^T F, plus seeded noise (``torque_noise_std``). It publishes nothing
  else, so in lockstep the bridge answers each state exactly once.

A bad command (wrong length, not finite) is ignored; a bad wrench (unknown frame, off-axis
components in the task frame, not finite) counts as no wrench (zero torques) but is still
answered, so a lockstep sim keeps stepping; both are logged (throttled), never a crash. A
singular start pose is refused at startup.

Startup order (docs/architecture.md, 'Lockstep and realtime'): the command subscription
exists from the start; the applied wrench is subscribed to only once ``joint_states_topic`` has
``min_subscribers`` (the bridge and the recorder), so no joint state is lost. Creating the
command subscription first also makes a backlog of callbacks run commands before wrenches
(rclpy takes ready subscriptions in creation order), so the command a joint state answered is
executed before the next wrench.
"""

from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.robot.arm_sim import RobotSim
from hvroc_ros.robot.model import base_frame, start_configuration
from hvroc_ros.robot.node_base import (
    APPLIED_WRENCH_PARAMETERS,
    DT_PARAMETER,
    ROBOT_PARAMETERS,
    RobotNode,
)
from hvroc_ros.robot.tracking import unit_direction
from hvroc_ros.ros.bus import PublisherPort
from hvroc_ros.ros.params import Param
from hvroc_ros.ros.spin import run_node

NODE_NAME = 'iiwa_sim'
RNG_STREAM = 3  # np.random.default_rng([seed, RNG_STREAM]); mass_damper_sim 1, sim_human 2
PARAMETERS = (
    *ROBOT_PARAMETERS,
    DT_PARAMETER,
    Param('seed', 'Seed of the torque noise generator [-]', 0, 2**31 - 1),
    *APPLIED_WRENCH_PARAMETERS,
    Param(
        'torque_noise_std', 'Std of the white noise on each external joint torque [Nm]', 0.0, 100.0
    ),
    Param(
        'min_subscribers', 'Subscribers of the joint states needed before answering [-]', 0, 100
    ),
    Param('startup_timeout', 'Wait at most this long for the subscribers [s]', 0.1, 600.0),
)


class IiwaSim(RobotNode):
    """The simulated arm node; call :meth:`connect` with its executor, then spin."""

    ON_STARTUP_TIMEOUT = 'answering'

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, PARAMETERS, **node_kwargs)
        params, robot = self.params, self.robot
        q0 = start_configuration(robot, params['start_positions'])
        noisy = params['torque_noise_std'] > 0
        rng = np.random.default_rng([params['seed'], RNG_STREAM]) if noisy else None
        self.sim = RobotSim(
            robot, params['dt'], q0=q0, torque_noise_std=params['torque_noise_std'], rng=rng
        )
        self.direction = unit_direction(params['task_direction'], 'task_direction')
        self.base_frame = base_frame(robot)
        self.joint_names = list(robot.joint_names)
        self.answered = 0
        self.get_logger().info(
            f'{robot.name}: {robot.nq} joints {self.joint_names}, flange {robot.ee_frame}, base '
            f'{self.base_frame}, start q = {np.round(q0, 6).tolist()} rad, task axis '
            f'{self.direction.tolist()}'
        )
        self.joint_states_pub = self._stream_publisher(JointState, 'joint_states_topic')
        self.command_sub = self._stream_subscription(
            Float64MultiArray, 'command_topic', self._on_command
        )
        self.wrench_sub = None

    def _outputs(self) -> list[tuple[PublisherPort, int, str]]:
        params = self.params
        return [(self.joint_states_pub, params['min_subscribers'], params['joint_states_topic'])]

    def _subscribe_inputs(self) -> None:
        self.wrench_sub = self._stream_subscription(
            WrenchStamped, 'applied_wrench_topic', self._on_wrench
        )

    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            self.sim.follow(msg.data)
        except HvrocError as error:
            self._error(
                f'command ignored ({len(msg.data)} values for {len(self.joint_names)} '
                f'joints): {error}',
                kind='command',
            )

    def _on_wrench(self, msg: WrenchStamped) -> None:
        wrench = self._applied_wrench(msg)
        state = JointState()
        state.header.stamp = msg.header.stamp
        state.name = self.joint_names
        state.position = self.sim.q.tolist()
        state.velocity = self.sim.v.tolist()
        state.effort = self.sim.external_torques(wrench).tolist()
        self.joint_states_pub.publish(state)
        self.answered += 1


def main(args: list[str] | None = None) -> None:
    """Run the node (``ros2 run hvroc_ros iiwa_sim``)."""
    run_node(IiwaSim, args)


if __name__ == '__main__':
    main()
