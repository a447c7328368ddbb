"""Spinning the nodes, and the start-up wait: subscribers matched, no foreign endpoint.

Executor: ``rclpy.experimental.EventsExecutor`` when importable, else the single-threaded one,
always driven by ``spin_once`` loops (:func:`spin_until`): with rclpy 7.1.6 from PyPI,
``EventsExecutor.spin()`` ran neither timers nor subscriptions and did not return on shutdown,
while ``spin_once`` works.
"""

import os
import signal
import time
from collections.abc import Callable, Iterable, Sequence

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor

from hvroc_ros import contract, graph
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.ros.bus import BusNode, PublisherPort, SubscriptionPort

EXECUTOR_ENV = 'HVROC_EXECUTOR'
# The session's own nodes were matched a moment ago; their names follow within about a second.
NAME_DISCOVERY_TIMEOUT_S = 5.0
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'  # what rmw reports before a node's name is discovered


def make_executor() -> Executor:
    """Return an EventsExecutor if this rclpy has one, else a SingleThreadedExecutor.

    ``HVROC_EXECUTOR=single`` in the environment forces the single-threaded one (benchmarks).
    Where another rclpy context follows in the same process, shut it down before destroying
    its nodes: an EventsExecutor holds their publishers and subscriptions until then, and the
    later context would still match them and take their latched messages.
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


def request_realtime_priority(node: BusNode, priority: int) -> bool:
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
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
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


def spin_forever(node: BusNode, executor: Executor) -> bool:
    """Drive a node until SIGINT, SIGTERM or shutdown, ending between callbacks."""
    spin_until(executor, stop_on_signals())
    return True


def spin_connected(node: BusNode, executor: Executor) -> bool:
    """Let a session node subscribe once its outputs are matched (``node.connect``), then spin."""
    node.connect(executor)  # type: ignore[attr-defined]
    return spin_forever(node, executor)


def run_node(
    factory: Callable[[], BusNode],
    args: list[str] | None = None,
    drive: Callable[[BusNode, Executor], bool] = spin_connected,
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


def matched(
    publishers: Iterable[tuple[PublisherPort, int]], subscriptions: Iterable[SubscriptionPort]
) -> bool:
    """Return whether each publisher has its minimum of subscribers and each subscription one."""
    return all(pub.get_subscription_count() >= n for pub, n in publishers) and all(
        sub.get_publisher_count() >= 1 for sub in subscriptions
    )


def wait_for_subscribers(
    executor: Executor,
    outputs: Iterable[tuple[PublisherPort, int, str]],
    timeout_s: float,
    inputs: Iterable[tuple[SubscriptionPort, str]] = (),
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


def foreign_endpoints_seen(
    node: BusNode, executor: Executor, graph_nodes: Sequence[str]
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


def refuse_foreign(node: BusNode, executor: Executor, graph_nodes: Sequence[str]) -> None:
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
    node: BusNode | None = None,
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


def observe_endpoints(node: BusNode, topics: Iterable[str]) -> dict[str, tuple[list, list]]:
    """Return, per topic, the node names of its publishers and subscribers in the live graph."""
    return {
        topic: (
            [info.node_name for info in node.get_publishers_info_by_topic(topic)],
            [info.node_name for info in node.get_subscriptions_info_by_topic(topic)],
        )
        for topic in topics
    }


def observe_named_endpoints(
    node: BusNode, executor: Executor, topics: Iterable[str], timeout_s: float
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
