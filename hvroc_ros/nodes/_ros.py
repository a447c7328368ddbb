"""rclpy side of the contract (:mod:`hvroc_ros.contract`): QoS profiles, messages, spinning.

Executor: ``rclpy.experimental.EventsExecutor`` when importable, else the single-threaded one,
always driven by ``spin_once`` loops (:func:`spin_until`): with rclpy 7.1.6 from PyPI,
``EventsExecutor.spin()`` ran neither timers nor subscriptions and did not return on shutdown,
while ``spin_once`` works.
"""

import os
import signal
import struct
import time
from collections.abc import Callable, Iterable, Sequence

import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (
    QoSDurabilityPolicy,
    QoSHistoryPolicy,
    QoSProfile,
    QoSReliabilityPolicy,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from hvroc_ros import contract, graph
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.session.events import InvalidTrials, TrialClock, take_event

STATE_TOPIC = contract.STATE.name
HUMAN_WRENCH_TOPIC = contract.HUMAN_WRENCH.name
AUTOMATION_WRENCH_TOPIC = contract.AUTOMATION_WRENCH.name
TARGET_TOPIC = contract.TARGET.name
EVENTS_TOPIC = contract.EVENTS.name
PROGRESS_TOPIC = contract.PROGRESS.name
JOINT_NAME = contract.JOINT_NAME
WORLD_FRAME = contract.WORLD_FRAME
NS_PER_S = contract.NS_PER_S
EXECUTOR_ENV = 'HVROC_EXECUTOR'

CONTRACT_TYPES = {topic.name: topic.type for topic in contract.SESSION_TOPICS}


def qos_profile(qos: contract.Qos) -> QoSProfile:
    """Return the rclpy profile of a contract QoS (KEEP_LAST)."""
    return QoSProfile(
        history=QoSHistoryPolicy.KEEP_LAST,
        depth=qos.depth,
        reliability=QoSReliabilityPolicy[qos.reliability.upper()],
        durability=QoSDurabilityPolicy[qos.durability.upper()],
    )


STREAM_QOS = qos_profile(contract.STREAM_QOS)
EVENTS_QOS = qos_profile(contract.EVENTS_QOS)
LATCHED_QOS = qos_profile(contract.LATCHED_QOS)


class InvalidTrialReporter:
    """Publishes a node's own events: ``invalid`` ones, and the sim's ``safety`` ones.

    ``invalid`` events come from :class:`hvroc_ros.session.events.InvalidTrials`.

    The publisher is created at the first event, not before: the node's own events subscription
    would otherwise count it as the scheduler in the start-up wait. Events are latched, so the
    recorder gets one published before it has matched the new publisher.
    """

    def __init__(self, node: Node) -> None:
        self.node = node
        self.trials = InvalidTrials(node.get_name())
        self.pub = None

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


def make_executor() -> Executor:
    """Return an EventsExecutor if this rclpy has one, else a SingleThreadedExecutor.

    ``HVROC_EXECUTOR=single`` in the environment forces the single-threaded one (benchmarks).
    """
    if os.environ.get(EXECUTOR_ENV, 'events') == 'single':
        return SingleThreadedExecutor()
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor()
    return EventsExecutor()


def spin_until(
    executor: Executor,
    done: Callable[[], bool],
    *,
    timeout_s: float | None = None,
    poll_s: float = 0.1,
) -> bool:
    """Spin ``executor`` until ``done()`` or shutdown or the timeout; return ``done()``."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while rclpy.ok() and not done():
        remaining = poll_s if deadline is None else min(poll_s, deadline - time.monotonic())
        if remaining <= 0:
            break
        executor.spin_once(timeout_sec=remaining)
    return done()


def matched(publishers: Iterable[tuple[object, int]], subscriptions: Iterable[object]) -> bool:
    """Return whether each publisher has its minimum of subscribers and each subscription one."""
    return all(pub.get_subscription_count() >= n for pub, n in publishers) and all(
        sub.get_publisher_count() >= 1 for sub in subscriptions
    )


def wait_for_subscribers(
    executor: Executor,
    outputs: Iterable[tuple[object, int, str]],
    timeout_s: float,
    inputs: Iterable[tuple[object, str]] = (),
) -> str | None:
    """Spin until every output has its minimum of subscribers (the start-up order).

    Parameters
    ----------
    executor : Executor
    outputs : iterable of (publisher, minimum, topic name)
    timeout_s : float
    inputs : iterable of (subscription, topic name)
        Subscriptions that must also have matched a publisher. Matching is discovered on each
        side on its own: a publisher can see this subscription (and send it the trial
        announcements) seconds before the subscription sees the publisher and takes them.

    Returns
    -------
    str or None
        None once matched; on timeout, what is missing, for the caller to log.
    """
    outputs, inputs = list(outputs), list(inputs)
    publishers = [(publisher, minimum) for publisher, minimum, _ in outputs]
    subscriptions = [subscription for subscription, _ in inputs]
    if spin_until(executor, lambda: matched(publishers, subscriptions), timeout_s=timeout_s):
        return None
    counts = [
        f'{publisher.get_subscription_count()} subscribers of {topic} (need {minimum})'
        for publisher, minimum, topic in outputs
    ]
    counts += [
        f'{subscription.get_publisher_count()} publishers of {topic} (need 1)'
        for subscription, topic in inputs
    ]
    return f'{", ".join(counts)} after {timeout_s} s'


class ForeignGraphError(HvrocError, RuntimeError):
    """Another graph's endpoints are on the session's contract topics; the node must not join."""


# The session's own nodes were matched a moment ago; their names follow within about a second.
NAME_DISCOVERY_TIMEOUT_S = 5.0


def foreign_endpoints_seen(
    node: Node, executor: Executor, graph_nodes: Sequence[str]
) -> list[str]:
    """Return the live graph's endpoints on contract topics that the node table does not allow.

    ``graph_nodes`` names the session's nodes (the run file's ``graph_nodes``); empty means no
    check (a node started on its own with ``ros2 run``).
    """
    if not graph_nodes:
        return []
    observed, unnamed = observe_named_endpoints(
        node, executor, contract.TOPICS, NAME_DISCOVERY_TIMEOUT_S
    )
    if unnamed:
        node.get_logger().warning(
            f'{unnamed} endpoints on contract topics still have no node name after '
            f'{NAME_DISCOVERY_TIMEOUT_S} s; checking the others'
        )
    return graph.foreign_endpoints(graph.mode_from_nodes(graph_nodes), observed)


def refuse_foreign(node: Node, executor: Executor, graph_nodes: Sequence[str]) -> None:
    """Raise ForeignGraphError if another graph shares the domain, before the node subscribes.

    A second session's nodes would otherwise answer the first session's states and announce
    trials into its bag; each node checks for itself, so none of them joins.
    """
    foreign = foreign_endpoints_seen(node, executor, graph_nodes)
    if foreign:
        raise ForeignGraphError(
            f'another graph on this DDS domain: {graph.problem_summary(foreign)}'
        )


def connect_when_matched(
    executor: Executor,
    outputs: Iterable[tuple[object, int, str]],
    timeout_s: float,
    subscribe: Callable[[], None],
    complain: Callable[[str], None],
    *,
    inputs: Iterable[tuple[object, str]] = (),
    graph_nodes: Sequence[str] = (),
    node: Node | None = None,
) -> bool:
    """Call ``subscribe`` once the outputs (and inputs) have matched, or after the timeout.

    A node's inputs wait for its outputs so that nothing it answers is lost (docs/architecture.md,
    'Lockstep and realtime'); on timeout ``complain`` gets what is missing and the
    node goes on. Before it subscribes, ``node`` checks the live graph against ``graph_nodes``
    (:func:`refuse_foreign`). Returns whether everything matched.
    """
    problem = wait_for_subscribers(executor, outputs, timeout_s, inputs)
    if problem:
        complain(problem)
    if node is not None:
        refuse_foreign(node, executor, graph_nodes)
    subscribe()
    return problem is None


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


def request_realtime_priority(node: Node, priority: int) -> bool:
    """Ask the kernel to run this process SCHED_FIFO at ``priority`` (1-99; 0: do not ask).

    As lbr_fri_ros2_stack's ``rt_prio``: a realtime loop that other processes cannot preempt
    misses fewer deadlines on a loaded machine. Where the system refuses (no privilege, no
    realtime scheduler), the node says so once and runs at normal priority. Only a node's own
    process asks (its ``main``), never a process that hosts other work; and what it starts
    afterwards runs at normal priority again (``SCHED_RESET_ON_FORK``).
    """
    if priority <= 0:
        return False
    try:
        os.sched_setscheduler(
            0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority)
        )
    except (OSError, AttributeError) as error:
        node.get_logger().warning(
            f'realtime priority SCHED_FIFO {priority} refused ({error}); running at normal '
            'priority, so a loaded machine may spoil more trials'
        )
        return False
    node.get_logger().info(f'running at realtime priority SCHED_FIFO {priority}')
    return True


def stop_on_signals() -> Callable[[], bool]:
    """Replace rclpy's SIGINT and SIGTERM handlers: the first signal asks, a second interrupts.

    Returns whether a stop was asked. rclpy's handler raises KeyboardInterrupt wherever the node
    is, also inside a callback, where the executor logs it as an error (an "Exception in
    'subscriptions' callback" line that reaches /rosout and the bag), and shuts the context
    down before the node's last log lines. The display node uses it between frames too.
    """
    asked: list[int] = []

    def handler(signum: int, frame: object) -> None:
        if asked:
            raise KeyboardInterrupt
        asked.append(signum)

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return lambda: bool(asked)


def spin_forever(node: Node, executor: Executor) -> bool:
    """Drive a node until SIGINT, SIGTERM or shutdown, ending between callbacks."""
    spin_until(executor, stop_on_signals())
    return True


def spin_connected(node: Node, executor: Executor) -> bool:
    """Let a session node subscribe once its outputs are matched (``node.connect``), then spin."""
    node.connect(executor)  # type: ignore[attr-defined]
    return spin_forever(node, executor)


def run_node(
    factory: Callable[[], Node],
    args: list[str] | None = None,
    drive: Callable[[Node, Executor], bool] = spin_connected,
) -> bool:
    """Run one node in the ros2/demos Jazzy form: init, build, drive, destroy, try_shutdown.

    Returns what ``drive`` returned (False if interrupted before it did).
    """
    rclpy.init(args=args)
    node = None
    result = False
    try:
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        result = drive(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ForeignGraphError as error:
        if node is not None:
            node.get_logger().error(f'{error}; not joining')
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return result


UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'  # what rmw reports before a node's name is discovered


def observe_endpoints(node: Node, topics: Iterable[str]) -> dict[str, tuple[list, list]]:
    """Return, per topic, the node names of its publishers and subscribers in the live graph."""
    return {
        topic: (
            [info.node_name for info in node.get_publishers_info_by_topic(topic)],
            [info.node_name for info in node.get_subscriptions_info_by_topic(topic)],
        )
        for topic in topics
    }


def observe_named_endpoints(
    node: Node, executor: Executor, topics: Iterable[str], timeout_s: float
) -> tuple[dict[str, tuple[list, list]], int]:
    """Like :func:`observe_endpoints`, once every endpoint's node name is known.

    Endpoints are discovered before the names of their nodes (Fast DDS sends those on a topic
    of their own), so a node that has just started shows as ``_NODE_NAME_UNKNOWN_`` for a while.
    Returns the endpoints with known names and how many were still unnamed after ``timeout_s``.
    """
    topics = list(topics)

    def unnamed(observed: dict[str, tuple[list, list]]) -> int:
        return sum(ends.count(UNKNOWN_NODE) for pair in observed.values() for ends in pair)

    deadline = time.monotonic() + timeout_s
    observed = observe_endpoints(node, topics)
    while unnamed(observed) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        observed = observe_endpoints(node, topics)
    named = {
        topic: tuple([name for name in ends if name != UNKNOWN_NODE] for ends in pair)
        for topic, pair in observed.items()
    }
    return named, unnamed(observed)
