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

Startup order (docs/session.md, "Lockstep protocol"): the command subscription exists from the
start; the applied wrench is subscribed to only once ``joint_states_topic`` has
``min_subscribers`` (the bridge and the recorder), so no joint state is lost. Creating the
command subscription first also makes a backlog of callbacks run commands before wrenches
(rclpy takes ready subscriptions in creation order), so the command a joint state answered is
executed before the next wrench.

What both robot nodes share is here: :data:`ROBOT_PARAMETERS`, :func:`robot_defaults` (from
``config/robot.yaml`` and the ``/**`` block of ``config/session.yaml``) and
:class:`RobotNode`.
"""

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.node_config import node_defaults
from hvroc_ros.io.paths import config_file
from hvroc_ros.nodes._params import Param, declare_parameters, log_parameters
from hvroc_ros.nodes._ros import STREAM_QOS, run_node, wait_for_subscribers
from hvroc_ros.robot.arm_sim import RobotSim, applied_wrench
from hvroc_ros.robot.model import ROBOT_CHOICES, base_frame, load_robot, start_configuration
from hvroc_ros.robot.tracking import unit_direction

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


class LogThrottle:
    """At most one log per kind of problem and period; counts what it held back.

    rclpy's ``throttle_duration_sec`` keys on the calling line, so problems reported through one
    helper would hide each other; this keys on a name. A period of 0 [s] logs everything.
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


class RobotNode(Node):
    """Base of both robot nodes: parameters, the arm, throttled errors, the start-up wait.

    A subclass declares ``startup_timeout`` among its ``parameters`` (after
    :data:`ROBOT_PARAMETERS`), creates its publishers, and implements ``_outputs`` and
    ``_subscribe_inputs`` for :meth:`connect`; ``GOING_ON`` says what it does if the wait
    times out.
    """

    GOING_ON = 'going on'

    def __init__(self, node_name: str, parameters: Sequence[Param], **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self.params = declare_parameters(self, parameters, defaults=robot_defaults(node_name))
        log_parameters(self, parameters, self.params)
        self.robot = load_robot(self.params['robot'], self.params['urdf_file'])
        self.errors = 0
        self.throttle = LogThrottle(self.params['log_throttle'])

    def admit(self, kind: str) -> int | None:
        """Return None to hold back a log of this ``kind`` now, else how many were held back."""
        return self.throttle.admit(kind, time.monotonic())

    def _error(self, text: str, *, kind: str = '') -> None:
        """Count and log an error; errors of one ``kind`` at most once per ``log_throttle``."""
        self.errors += 1
        held = self.admit(kind) if kind else 0
        if held is not None:
            self.get_logger().error(
                text + (f' ({held} more since the last report)' if held else '')
            )

    def connect(self, executor: Executor) -> bool:
        """Subscribe to the inputs once every output has its subscribers (or after the timeout).

        Inputs wait for the outputs so that nothing this node answers is lost (docs/session.md,
        "Lockstep protocol", start-up order); on timeout it logs what is missing and goes on.
        Returns whether everything matched.
        """
        problem = wait_for_subscribers(executor, self._outputs(), self.params['startup_timeout'])
        if problem:
            self._error(f'{problem}; {self.GOING_ON} anyway')
        self._subscribe_inputs()
        return problem is None

    def _stream_publisher(self, msg_type: type, topic_parameter: str) -> Publisher:
        """Return a publisher on the topic a parameter names, with the contract's stream QoS."""
        return self.create_publisher(msg_type, self.params[topic_parameter], STREAM_QOS)

    def _stream_subscription(
        self, msg_type: type, topic_parameter: str, callback: Callable[[Any], None]
    ) -> Subscription:
        """Return a subscription to the topic a parameter names, with the stream QoS."""
        return self.create_subscription(
            msg_type, self.params[topic_parameter], callback, STREAM_QOS
        )

    def _outputs(self) -> list[tuple[Publisher, int, str]]:
        """Return (publisher, minimum of subscribers, topic) of each output to wait for."""
        raise NotImplementedError

    def _subscribe_inputs(self) -> None:
        raise NotImplementedError


class IiwaSim(RobotNode):
    """The simulated arm node; call :meth:`connect` with its executor, then spin."""

    GOING_ON = 'answering'

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, PARAMETERS, **node_kwargs)
        prm, robot = self.params, self.robot
        q0 = start_configuration(robot, prm['start_positions'])
        noisy = prm['torque_noise_std'] > 0
        rng = np.random.default_rng([prm['seed'], RNG_STREAM]) if noisy else None
        self.sim = RobotSim(
            robot, prm['dt'], q0=q0, torque_noise_std=prm['torque_noise_std'], rng=rng
        )
        self.direction = unit_direction(prm['task_direction'], 'task_direction')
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

    def _outputs(self) -> list[tuple[Publisher, int, str]]:
        prm = self.params
        return [(self.joint_states_pub, prm['min_subscribers'], prm['joint_states_topic'])]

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
