"""The contract in rclpy terms.

Topic names, QoS profiles (and the conversion of a bag's QoS entry), stamps, the builders and
readers of the session's messages, message classes by type name, and the publisher of a node's
own ``invalid`` and ``safety`` events.
"""

import importlib
import struct
from collections.abc import Callable
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from hvroc_ros import contract
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.qos import DEFAULT_DEPTH, Qos, QosHistory, QosLiveliness, time_to_ns
from hvroc_ros.ros.bus import BusNode, PublisherPort
from hvroc_ros.trial.events import InvalidTrials, TrialClock, take_event

STATE_TOPIC = contract.STATE.name
HUMAN_WRENCH_TOPIC = contract.HUMAN_WRENCH.name
AUTOMATION_WRENCH_TOPIC = contract.AUTOMATION_WRENCH.name
TARGET_TOPIC = contract.TARGET.name
EVENTS_TOPIC = contract.EVENTS.name
PROGRESS_TOPIC = contract.PROGRESS.name
JOINT_NAME = contract.JOINT_NAME
WORLD_FRAME = contract.WORLD_FRAME
NS_PER_S = contract.NS_PER_S
CONTRACT_TYPES = {topic.name: topic.type for topic in contract.SESSION_TOPICS}


def qos_profile(qos: contract.Qos) -> QoSProfile:
    """Return the rclpy profile of a contract QoS (KEEP_LAST)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=qos.depth,
        reliability=ReliabilityPolicy[qos.reliability.upper()],
        durability=DurabilityPolicy[qos.durability.upper()],
    )


STREAM_QOS = qos_profile(contract.STREAM_QOS)

EVENTS_QOS = qos_profile(contract.EVENTS_QOS)

LATCHED_QOS = qos_profile(contract.LATCHED_QOS)


class InvalidTrialReporter:
    """Publishes a node's own events: ``invalid`` ones, and the sim's ``safety`` ones.

    ``invalid`` events come from :class:`hvroc_ros.trial.events.InvalidTrials`.

    The publisher is created at the first event, not before: the node's own events subscription
    would otherwise count it as the scheduler in the start-up wait. Events are latched, so the
    recorder gets one published before it has matched the new publisher.
    """

    def __init__(self, node: BusNode) -> None:
        self.node = node
        self.trials = InvalidTrials(node.get_name())
        self.pub: PublisherPort | None = None

    def take_event(self, clock: TrialClock, text: str, error: Callable[[str], None]) -> None:
        """Take one event message into ``clock``; mark the trials it refused.

        A refused announcement spoils its trial only: a warning and the trial marked invalid.
        Any other problem with the message is not trial-bound and goes to ``error``.
        """
        problem = take_event(clock, text)
        refused, clock.refused = clock.refused, []
        if problem and refused:
            self.node.get_logger().warning(problem)
        elif problem:
            error(problem)
        for trial in refused:
            self.mark(trial, f'announcement refused: {problem}')

    def mark(self, trial: int, reason: str) -> None:
        """Report ``trial`` as invalid, once."""
        text = self.trials.mark(trial, reason)
        if text is not None:
            self.publish(text)

    def publish(self, text: str) -> None:
        """Publish one event of this node (``invalid``, or the sim's ``safety``)."""
        if self.pub is None:
            self.pub = self.node.create_publisher(String, EVENTS_TOPIC, EVENTS_QOS)
        self.pub.publish(String(data=text))


def stamp_to_ns(stamp: Time) -> int:
    """Return a builtin_interfaces/Time as integer ns."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def cdr_header_stamp_ns(data: bytes) -> int:
    """Return header.stamp [ns] of a serialised message that starts with a std_msgs/Header.

    CDR: a 4-byte encapsulation header (byte 1: 0 big, 1 little endian), then int32 sec and
    uint32 nanosec.
    """
    sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return sec * NS_PER_S + nanosec


def ns_to_stamp(ns: int) -> Time:
    """Return integer ns as a builtin_interfaces/Time."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def state_message(stamp_ns: int, p: float, v: float, f: float) -> JointState:
    """Build the ``/hvroc/state`` message."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.name = [JOINT_NAME]
    msg.position = [float(p)]
    msg.velocity = [float(v)]
    msg.effort = [float(f)]
    return msg


def read_state(msg: JointState) -> tuple[int, float, float, float]:
    """Return (stamp ns, p, v, f) of a state message.

    Raises
    ------
    ValueError
        If position, velocity or effort does not hold exactly one value.
    """
    if not (len(msg.position) == len(msg.velocity) == len(msg.effort) == 1):
        raise ValueError(
            'state: expected one position, velocity and effort, got '
            f'{len(msg.position)}, {len(msg.velocity)}, {len(msg.effort)}'
        )
    return stamp_to_ns(msg.header.stamp), msg.position[0], msg.velocity[0], msg.effort[0]


def wrench_message(stamp_ns: int, force_x: float) -> WrenchStamped:
    """Build a force message (force.x [N], world frame)."""
    msg = WrenchStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.wrench.force.x = float(force_x)
    return msg


def read_wrench(msg: WrenchStamped) -> tuple[int, float]:
    """Return (stamp ns, force.x) of a force message."""
    return stamp_to_ns(msg.header.stamp), msg.wrench.force.x


def target_message(stamp_ns: int, target: float) -> PointStamped:
    """Build the active-target message (point.x [m])."""
    msg = PointStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.point.x = float(target)
    return msg


def progress_message(stamp_ns: int, node_name: str) -> Header:
    """Build a follower's progress report."""
    return Header(stamp=ns_to_stamp(stamp_ns), frame_id=node_name)


def event_message(text: str) -> String:
    """Wrap one JSON event."""
    return String(data=text)


def qos_to_rclpy(qos: Qos, *, default_depth: int = DEFAULT_DEPTH) -> Any:
    """Convert ``Qos`` to an ``rclpy.qos.QoSProfile`` (the rosbag2 entry as rclpy takes it).

    A history that discovery reported as ``unknown`` (with depth 0) or ``system_default`` becomes
    KEEP_LAST ``default_depth``, as rosbag2 playback does (``Rosbag2QoS::default_history``); an
    ``unknown`` liveliness becomes ``system_default``. Durations are copied, infinite included.
    """
    history, depth = HistoryPolicy(qos.history.value), int(qos.depth)
    if qos.history in (QosHistory.UNKNOWN, QosHistory.SYSTEM_DEFAULT) or (
        qos.history == QosHistory.KEEP_LAST and depth <= 0
    ):
        history, depth = HistoryPolicy.KEEP_LAST, default_depth
    liveliness = qos.liveliness
    if liveliness in (QosLiveliness.UNKNOWN, QosLiveliness.MANUAL_BY_NODE):
        liveliness = QosLiveliness.SYSTEM_DEFAULT
    return QoSProfile(
        history=history,
        depth=depth,
        reliability=ReliabilityPolicy(qos.reliability.value),
        durability=DurabilityPolicy(qos.durability.value),
        deadline=Duration(nanoseconds=time_to_ns(qos.deadline)),
        lifespan=Duration(nanoseconds=time_to_ns(qos.lifespan)),
        liveliness=LivelinessPolicy(liveliness.value),
        liveliness_lease_duration=Duration(nanoseconds=time_to_ns(qos.liveliness_lease_duration)),
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions),
    )


class MessageTypeError(HvrocError, ValueError):
    """A message type name that this environment cannot import."""


def message_class(msgtype: str) -> type:
    """Import the generated Python class of a ROS 2 message type.

    Parameters
    ----------
    msgtype : str
        ``pkg/msg/Type``, as a bag stores it (e.g. ``sensor_msgs/msg/JointState``).

    Returns
    -------
    type
        The class (e.g. ``sensor_msgs.msg.JointState``).

    Raises
    ------
    MessageTypeError
        If the name is malformed or the package is not importable in this environment.
    """
    parts = msgtype.split('/')
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        raise MessageTypeError(f'message type must look like pkg/msg/Type, got {msgtype!r}')
    package, _, name = parts
    try:
        module = importlib.import_module(f'{package}.msg')
    except ImportError:
        raise MessageTypeError(
            f'message type {msgtype} is not importable here (no module {package}.msg): '
            f'build or source the package that provides it'
        ) from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type) or not hasattr(cls, 'get_fields_and_field_types'):
        raise MessageTypeError(f'module {package}.msg has no message class {name}')
    return cls
