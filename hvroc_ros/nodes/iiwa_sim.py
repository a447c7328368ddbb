"""iiwa_sim: the simulated arm (KUKA LBR iiwa 14 R820 by default) that the participant holds.

It stands in for a position-controlled robot driver with the ros2_control forward command
convention (:class:`hvroc_ros.session.robot_side.RobotSim` holds the logic):

- subscribes to ``command_topic`` (std_msgs/Float64MultiArray, joint positions [rad] in model
  joint order, default ``/iiwa/forward_position_controller/commands``). Each command is one
  control cycle of ``dt`` (the session dt): the arm moves towards it no faster than its joint
  velocity limits and holds there until the next one (zero-order hold);
- subscribes to ``applied_wrench_topic`` (geometry_msgs/WrenchStamped, default
  ``/iiwa/ee_wrench_applied``): the wrench the person applies to the flange. Frame
  ``task_frame`` (``world``, what sim_human publishes): force.x [N] along the task axis
  ``task_direction``; frame = the robot's base link (``lbr_link_0``): a full wrench in base
  axes, moment about the flange origin;
- answers every applied wrench with one ``joint_states_topic`` message (sensor_msgs/JointState,
  default ``/iiwa/joint_states``) stamped with the wrench's stamp: name, position and velocity
  of the arm, effort = external joint torques tau = J(q)^T F at the current q, plus seeded
  Gaussian noise (``torque_noise_std``). It publishes nothing else, so in lockstep the bridge
  answers each state exactly once.

A bad command (wrong length, not finite) is ignored; a bad wrench (unknown frame, off-axis
components in the task frame, not finite) counts as no wrench (zero torques) but is still
answered, so a lockstep sim keeps stepping; both are logged (throttled), never a crash. The start
pose must not be singular (it is refused at startup).

Startup order (docs/session.md): the command subscription exists from the start; the applied
wrench is subscribed to only once ``joint_states_topic`` has ``min_subscribers`` (the bridge and
the recorder), so no joint state is lost. Creating the command subscription first also makes a
backlog of callbacks run commands before wrenches (rclpy takes ready subscriptions in creation
order), so the command a joint state answered is executed before the next wrench.

Parameter defaults live in ``config/robot.yaml`` (and ``dt`` / ``seed`` in the ``/**`` block of
``config/session.yaml``); :func:`robot_defaults` merges them. The specs shared with the bridge
are :data:`ROBOT_PARAMETERS`.
"""

import time
from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import Executor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.paths import config_file
from hvroc_ros.nodes._params import Param, declare_parameters, log_parameters, node_defaults
from hvroc_ros.nodes._ros import (
    STREAM_QOS,
    run_node,
    wait_for_subscribers,
)
from hvroc_ros.session.robot_side import (
    ROBOT_CHOICES,
    LogThrottle,
    RobotSim,
    applied_wrench,
    base_frame,
    load_robot,
    start_configuration,
    unit_direction,
)

NODE_NAME = 'iiwa_sim'
ROBOT_CONFIG = 'robot.yaml'
RNG_STREAM = 3  # np.random.default_rng([seed, RNG_STREAM]); mass_damper_sim 1, sim_human 2

# Parameters both robot nodes declare (one value in the /** block of config/robot.yaml).
ROBOT_PARAMETERS = (
    Param(
        'robot',
        'Arm model: iiwa14 (shipped KUKA LBR iiwa 14 R820) or an arm of example-robot-data',
        choices=ROBOT_CHOICES,
    ),
    Param(
        'urdf_file',
        'iiwa14 only: URDF loaded instead of the shipped urdf/iiwa14.urdf (empty: shipped)',
    ),
    Param(
        'start_positions',
        "Start pose, model joint order [rad] (empty: the robot's bent "
        'start pose); a singular pose is refused',
        item_type=float,
    ),
    Param(
        'task_direction',
        'Task axis in the robot base frame, horizontal (normalised) [-]',
        item_type=float,
    ),
    Param(
        'joint_states_topic',
        'Joint states of the arm (sensor_msgs/JointState, effort = external joint torques [Nm])',
    ),
    Param('command_topic', 'Joint position commands [rad] (std_msgs/Float64MultiArray)'),
    Param(
        'log_throttle', 'A repeated error is logged at most once per this period [s]', 0.0, 3600.0
    ),
)
# The session dt, from config/session.yaml like every node's; both robot nodes declare it.
DT_PARAMETER = Param(
    'dt',
    'Control cycle, the session dt: iiwa_sim executes each command for this long, the bridge '
    'moves the flange at most max_axis_speed * dt per command [s]',
    1e-4,
    0.1,
)
PARAMETERS = (
    *ROBOT_PARAMETERS,
    DT_PARAMETER,
    Param('seed', 'Seed of the torque noise generator [-]', 0, 2**31 - 1),
    Param('applied_wrench_topic', 'Wrench the person applies to the flange (WrenchStamped)'),
    Param('task_frame', 'frame_id of 1-D wrenches: force.x along the task axis [N]'),
    Param(
        'torque_noise_std', 'Std of the white noise on each external joint torque [Nm]', 0.0, 100.0
    ),
    Param(
        'min_subscribers', 'Subscribers of the joint states needed before answering [-]', 0, 100
    ),
    Param('startup_timeout', 'Wait at most this long for the subscribers [s]', 0.1, 600.0),
)


def robot_defaults(node_name: str) -> dict[str, Any]:
    """Return the shipped defaults of a robot node.

    The ``/**`` block of ``config/session.yaml`` (dt, seed, ...), then the ``/**`` and
    ``/**/<node_name>`` blocks of ``config/robot.yaml``.
    """
    return {**node_defaults(node_name), **node_defaults(node_name, str(config_file(ROBOT_CONFIG)))}


class IiwaSim(Node):
    """The simulated arm node; call :meth:`connect` with its executor, then spin."""

    def __init__(self, **node_kwargs: object) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params = declare_parameters(self, PARAMETERS, defaults=robot_defaults(NODE_NAME))
        log_parameters(self, PARAMETERS, self.params)
        prm = self.params
        robot = load_robot(prm['robot'], prm['urdf_file'])
        q0 = start_configuration(robot, prm['start_positions'])
        noisy = prm['torque_noise_std'] > 0
        rng = np.random.default_rng([prm['seed'], RNG_STREAM]) if noisy else None
        self.sim = RobotSim(
            robot, prm['dt'], q0=q0, torque_noise_std=prm['torque_noise_std'], rng=rng
        )
        self.direction = unit_direction(prm['task_direction'])
        self.base_frame = base_frame(robot)
        self.joint_names = list(robot.joint_names)
        self.errors = 0
        self.throttle = LogThrottle(prm['log_throttle'])
        self.answered = 0
        self.get_logger().info(
            f'{robot.name}: {robot.nq} joints {self.joint_names}, flange {robot.ee_frame}, base '
            f'{self.base_frame}, start q = {np.round(q0, 6).tolist()} rad, task axis '
            f'{self.direction.tolist()}'
        )
        self.joint_states_pub = self.create_publisher(
            JointState, prm['joint_states_topic'], STREAM_QOS
        )
        self.command_sub = self.create_subscription(
            Float64MultiArray, prm['command_topic'], self._on_command, STREAM_QOS
        )
        self.wrench_sub = None

    def connect(self, executor: Executor) -> bool:
        """Subscribe to the applied wrench once the joint states have their subscribers."""
        problem = wait_for_subscribers(
            executor,
            [(self.joint_states_pub, self.params['min_subscribers'],
              self.params['joint_states_topic'])],
            self.params['startup_timeout'],
        )
        if problem:
            self._error(f'{problem}; answering anyway')
        self.wrench_sub = self.create_subscription(
            WrenchStamped, self.params['applied_wrench_topic'], self._on_wrench, STREAM_QOS
        )
        return problem is None

    def _error(self, text: str, *, kind: str = '') -> None:
        """Log an error; errors of one ``kind`` at most once per ``log_throttle``."""
        self.errors += 1
        held = self.throttle.admit(kind, time.monotonic()) if kind else 0
        if held is not None:
            self.get_logger().error(
                text + (f' ({held} more since the last report)' if held else '')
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
        force, torque = msg.wrench.force, msg.wrench.torque
        applied = applied_wrench(
            msg.header.frame_id,
            (force.x, force.y, force.z),
            (torque.x, torque.y, torque.z),
            task_frame=self.params['task_frame'],
            base=self.base_frame,
            direction=self.direction,
        )
        if applied.problem:
            self._error(f'applied wrench counts as none: {applied.problem}', kind='wrench')
        state = JointState()
        state.header.stamp = msg.header.stamp
        state.name = self.joint_names
        state.position = self.sim.q.tolist()
        state.velocity = self.sim.v.tolist()
        state.effort = self.sim.external_torques(applied.wrench).tolist()
        self.joint_states_pub.publish(state)
        self.answered += 1


def main(args: list[str] | None = None) -> None:
    """Run the node (``ros2 run hvroc_ros iiwa_sim``)."""
    run_node(IiwaSim, args)


if __name__ == '__main__':
    main()
