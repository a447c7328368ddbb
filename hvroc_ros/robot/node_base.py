"""What both robot nodes (iiwa_sim, iiwa_admittance_bridge) share: parameters, the arm, errors.

:data:`ROBOT_PARAMETERS` and :func:`robot_defaults` (from ``config/robot.yaml`` and the ``/**``
block of ``config/session.yaml``), throttled error logs and the start-up wait of
:class:`RobotNode`.
"""

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import Executor

from hvroc_ros.driver_profiles import DRIVER_QOS
from hvroc_ros.io.node_config import node_defaults
from hvroc_ros.io.paths import config_file
from hvroc_ros.robot.arm_sim import applied_wrench
from hvroc_ros.robot.model import ROBOT_CHOICES, load_robot
from hvroc_ros.ros.bus import NodeBase, PublisherPort, SubscriptionPort
from hvroc_ros.ros.messages import STREAM_QOS, qos_profile
from hvroc_ros.ros.params import GRAPH_NODES, Param, declare_parameters, log_parameters
from hvroc_ros.ros.spin import connect_when_matched

ROBOT_CONFIG = 'robot.yaml'
ARM_DRIVER_QOS = qos_profile(DRIVER_QOS)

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
    GRAPH_NODES,
)
INPUT_KINDS = ('joint_states', 'joint_torques', 'wrench', 'lbr_state')
# What the bridge and the driver emulator share about the arm's force input
# (config/drivers.yaml; the run file sets them from the driver profile).
DRIVER_PARAMETERS = (
    Param(
        'input_kind',
        "What carries the person's force: joint_states (effort of joint_states_topic), "
        'joint_torques (JointState effort on input_topic), wrench (WrenchStamped on input_topic '
        'in wrench_frame) or lbr_state (lbr_fri_idl/LBRState.external_torque on input_topic)',
        choices=INPUT_KINDS,
    ),
    Param('input_topic', 'Topic of the force input (every input_kind but joint_states)'),
    Param('wrench_frame', 'Frame of a wrench input, a frame of the robot model'),
    Param(
        'driver_joint_names',
        "The driver's joint names in the model's joint order (empty: the model's names)",
        item_type=str,
    ),
    Param(
        'driver_qos',
        "The arm's topics with ros2_control's QoS (reliable, volatile) instead of the "
        "session's stream QoS (transient local)",
    ),
)
# What the arms the person pushes on (iiwa_sim, driver_emulator) declare about that push.
APPLIED_WRENCH_PARAMETERS = (
    Param('applied_wrench_topic', 'Wrench the person applies to the flange (WrenchStamped)'),
    Param('task_frame', 'frame_id of 1-D wrenches: force.x along the task axis [N]'),
)
# The session dt, from config/session.yaml like every node's; both robot nodes declare it.
DT_PARAMETER = Param(
    'dt',
    'Control cycle, the session dt: iiwa_sim executes each command for this long, the bridge '
    'moves the flange at most max_axis_speed * dt per command [s]',
    1e-4,
    0.1,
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


class RobotNode(NodeBase):
    """Base of both robot nodes: parameters, the arm, throttled errors, the start-up wait.

    A subclass declares ``startup_timeout`` among its ``parameters`` (after
    :data:`ROBOT_PARAMETERS`), creates its publishers, and implements ``_outputs`` and
    ``_subscribe_inputs`` for :meth:`connect`; ``ON_STARTUP_TIMEOUT`` says what it does if the wait
    times out.
    """

    ON_STARTUP_TIMEOUT = 'going on'
    # Set by each subclass from its parameters: the task axis in the robot's base frame.
    base_frame: np.ndarray
    direction: np.ndarray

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

        Returns whether everything matched; on timeout it logs what is missing and goes on.
        """
        return connect_when_matched(
            executor,
            self._outputs(),
            self.params['startup_timeout'],
            self._subscribe_inputs,
            lambda problem: self._error(f'{problem}; {self.ON_STARTUP_TIMEOUT} anyway'),
            graph_nodes=self.params['graph_nodes'],
            node=self,
        )

    def _stream_publisher(self, msg_type: type, topic_parameter: str) -> PublisherPort:
        """Return a publisher on the topic a parameter names, with the contract's stream QoS."""
        return self.create_publisher(msg_type, self.params[topic_parameter], STREAM_QOS)

    def _stream_subscription(
        self, msg_type: type, topic_parameter: str, callback: Callable[[Any], None]
    ) -> SubscriptionPort:
        """Return a subscription to the topic a parameter names, with the stream QoS."""
        return self.create_subscription(
            msg_type, self.params[topic_parameter], callback, STREAM_QOS
        )

    def _applied_wrench(self, msg: WrenchStamped) -> np.ndarray:
        """Return the (6,) base-frame wrench a person applies (zeros if unusable, logged).

        Needs ``task_frame`` (:data:`APPLIED_WRENCH_PARAMETERS`) and the node's ``base_frame``
        and unit ``direction`` (the task axis).
        """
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
        return applied.wrench

    def _arm_qos(self) -> object:
        """Return the QoS of the arm's topics: a driver's (``driver_qos``) or the stream's."""
        return ARM_DRIVER_QOS if self.params.get('driver_qos') else STREAM_QOS

    def _arm_publisher(self, msg_type: type, topic_parameter: str) -> PublisherPort:
        """Return a publisher on one of the arm's topics (joint states, commands, input)."""
        return self.create_publisher(msg_type, self.params[topic_parameter], self._arm_qos())

    def _arm_subscription(
        self, msg_type: type, topic_parameter: str, callback: Callable[[Any], None]
    ) -> SubscriptionPort:
        """Return a subscription to one of the arm's topics."""
        return self.create_subscription(
            msg_type, self.params[topic_parameter], callback, self._arm_qos()
        )

    def _outputs(self) -> list[tuple[PublisherPort, int, str]]:
        """Return (publisher, minimum of subscribers, topic) of each output to wait for."""
        raise NotImplementedError

    def _subscribe_inputs(self) -> None:
        raise NotImplementedError
