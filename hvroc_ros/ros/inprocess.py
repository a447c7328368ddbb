"""The in-process transport: a lockstep session's nodes in one process, without DDS.

``python -m hvroc_ros.ros.inprocess NODE... --ros-args --params-file RUN_FILE`` builds every
named node of the table from the same class and the same run file as the DDS graph does, but
each publisher and subscription it creates is an endpoint of one in-memory :class:`Bus`, and its
logger also publishes on the bus's ``/rosout`` (so the recorder records its errors as over DDS).
A published message is queued, first in first out, for each subscription of its topic (the
recorder's raw subscriptions get its CDR bytes, from ``rclpy.serialization``); the queue is
delivered whenever a node spins its executor (:class:`BusExecutor`). So every node handles its
inputs in causal order, as each DDS process does, and the lockstep protocol gives the same
numbers: the bag holds the same topics, types, stamps and values (test/run/test_inprocess.py).

What differs from DDS: nothing is lost or late, so QoS depth and durability do not matter;
receive times are those of one process; the nodes' timers never fire (the recorder flushes on
writes and at the end; extra topics other than ``/rosout`` are not recorded); all nodes log to
one stream. Lockstep only: a realtime loop, a display or a robot driver need the real graph.

The nodes connect in the reverse of the table's start order (each one's outputs are then
subscribed by the nodes downstream of it) and the sim runs last, as :func:`run_graph` does.
"""

import importlib
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import Log
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.topic_endpoint_info import TopicEndpointInfo, TopicEndpointTypeEnum

from hvroc_ros import graph
from hvroc_ros.contract import NS_PER_S

ROSOUT_TOPIC = '/rosout'
ROSOUT_TYPE = 'rcl_interfaces/msg/Log'
# What rcl's rosout publishers offer (rcl/logging_rosout.c).
ROSOUT_QOS = QoSProfile(
    depth=1000,
    reliability=QoSReliabilityPolicy.RELIABLE,
    durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
    lifespan=Duration(seconds=10),
)


def type_name(msg_type: type) -> str:
    """Return ``pkg/msg/Type`` of a message class."""
    package = msg_type.__module__.split('.')[0]
    return f'{package}/msg/{msg_type.__name__}'


class BusPublisher:
    """A publisher on the bus (the parts of rclpy's Publisher that the nodes use)."""

    def __init__(self, bus: 'Bus', node_name: str, topic: str, msg_type: type, qos: Any) -> None:
        self.bus, self.node_name, self.topic_name = bus, node_name, topic
        self.msg_type, self.qos_profile = msg_type, qos

    def publish(self, msg: Any) -> None:
        """Queue ``msg`` for every subscription of the topic."""
        self.bus.publish(self.topic_name, msg)

    def get_subscription_count(self) -> int:
        """Return the number of subscriptions on the topic."""
        return len(self.bus.subscriptions.get(self.topic_name, ()))

    def wait_for_all_acked(self, timeout: Any = None) -> bool:
        """Deliver what is queued; on the bus a delivered message is acknowledged."""
        self.bus.drain()
        return True


class BusSubscription:
    """A subscription on the bus; ``raw`` ones get the message's CDR bytes."""

    def __init__(
        self,
        bus: 'Bus',
        node_name: str,
        topic: str,
        msg_type: type,
        qos: Any,
        callback: Callable[[Any], None],
        raw: bool,
    ) -> None:
        self.bus, self.node_name, self.topic_name = bus, node_name, topic
        self.msg_type, self.qos_profile = msg_type, qos
        self.callback, self.raw = callback, raw

    def get_publisher_count(self) -> int:
        """Return the number of publishers on the topic."""
        return len(self.bus.publishers.get(self.topic_name, ()))


class Bus:
    """The in-memory graph: endpoints by topic and one first-in-first-out delivery queue."""

    def __init__(self) -> None:
        self.publishers: dict[str, list[BusPublisher]] = {}
        self.subscriptions: dict[str, list[BusSubscription]] = {}
        self.queue: deque[tuple[BusSubscription, Any]] = deque()

    def add(self, endpoint: BusPublisher | BusSubscription) -> None:
        """Put an endpoint into the graph."""
        table = self.publishers if isinstance(endpoint, BusPublisher) else self.subscriptions
        table.setdefault(endpoint.topic_name, []).append(endpoint)

    def remove_node(self, node_name: str) -> None:
        """Take a node's endpoints out of the graph (and what is queued for it)."""
        for table in (self.publishers, self.subscriptions):
            for topic, endpoints in table.items():
                table[topic] = [e for e in endpoints if e.node_name != node_name]  # type: ignore[misc]
        self.queue = deque((sub, msg) for sub, msg in self.queue if sub.node_name != node_name)

    def remove_subscription(self, subscription: 'BusSubscription') -> bool:
        """Take one subscription out of the graph (and what is queued for it); False if absent."""
        endpoints = self.subscriptions.get(subscription.topic_name, [])
        if subscription not in endpoints:
            return False
        endpoints.remove(subscription)
        self.queue = deque((sub, msg) for sub, msg in self.queue if sub is not subscription)
        return True

    def publish(self, topic: str, msg: Any) -> None:
        """Queue ``msg`` for each subscription of ``topic``, serialised once for raw ones."""
        data = None
        for sub in self.subscriptions.get(topic, ()):
            if sub.raw:
                data = serialize_message(msg) if data is None else data
                self.queue.append((sub, data))
            else:
                self.queue.append((sub, msg))

    def drain(self) -> int:
        """Deliver the queue, including what the callbacks publish meanwhile; return how many."""
        count = 0
        while self.queue:
            sub, msg = self.queue.popleft()
            sub.callback(msg)
            count += 1
        return count

    def endpoint_info(self, topic: str, *, publishers: bool) -> list[TopicEndpointInfo]:
        """Return rclpy's graph description of a topic's endpoints."""
        endpoints = (self.publishers if publishers else self.subscriptions).get(topic, ())
        kind = (
            TopicEndpointTypeEnum.PUBLISHER if publishers else TopicEndpointTypeEnum.SUBSCRIPTION
        )
        return [
            TopicEndpointInfo(
                node_name=e.node_name,
                node_namespace='/',
                topic_type=type_name(e.msg_type),
                endpoint_type=kind,
                qos_profile=e.qos_profile,
            )
            for e in endpoints
        ]


class BusLogger:
    """A node's logger that also publishes each message it lets through on the bus's /rosout.

    One method per level: rclpy keys a log call's settings by its call site, and a call site
    must keep its severity.
    """

    def __init__(self, logger: Any, rosout: BusPublisher) -> None:
        self.logger, self.rosout = logger, rosout

    def debug(self, message: str, **kwargs: Any) -> bool:
        """Log at DEBUG."""
        return self._published(self.logger.debug(message, **kwargs), Log.DEBUG, message)

    def info(self, message: str, **kwargs: Any) -> bool:
        """Log at INFO."""
        return self._published(self.logger.info(message, **kwargs), Log.INFO, message)

    def warning(self, message: str, **kwargs: Any) -> bool:
        """Log at WARN."""
        return self._published(self.logger.warning(message, **kwargs), Log.WARN, message)

    def error(self, message: str, **kwargs: Any) -> bool:
        """Log at ERROR."""
        return self._published(self.logger.error(message, **kwargs), Log.ERROR, message)

    def fatal(self, message: str, **kwargs: Any) -> bool:
        """Log at FATAL."""
        return self._published(self.logger.fatal(message, **kwargs), Log.FATAL, message)

    def _published(self, logged: bool, level: int, message: str) -> bool:
        if logged:
            caller = sys._getframe(2)
            now = time.time_ns()
            self.rosout.publish(
                Log(
                    stamp=Time(sec=now // NS_PER_S, nanosec=now % NS_PER_S),
                    level=level,
                    name=self.logger.name,
                    msg=message,
                    file=caller.f_code.co_filename,
                    function=caller.f_code.co_name,
                    line=caller.f_lineno,
                )
            )
        return logged


def _qos(qos_profile: Any) -> QoSProfile:
    """Return a profile as rclpy's ``Node`` takes it: a QoSProfile, or a history depth."""
    return QoSProfile(depth=qos_profile) if isinstance(qos_profile, int) else qos_profile


if TYPE_CHECKING:  # to a type checker the mixin is an rclpy Node: super() and get_name resolve
    _MixinBase = Node
else:
    _MixinBase = object


class BusEndpoints(_MixinBase):
    """Mixin before a node class: its endpoints and logs go to ``bus`` instead of DDS.

    It implements every call of :class:`hvroc_ros.ros.bus.Transport` itself.
    """

    bus: Bus

    def create_publisher(self, msg_type: type, topic: str, qos_profile: Any, **_: Any) -> Any:
        """Return a bus publisher (``Node.create_publisher``)."""
        publisher = BusPublisher(self.bus, self.get_name(), topic, msg_type, _qos(qos_profile))
        self.bus.add(publisher)
        return publisher

    def create_subscription(
        self,
        msg_type: type,
        topic: str,
        callback: Callable[[Any], None],
        qos_profile: Any,
        *,
        raw: bool = False,
        **_: Any,
    ) -> Any:
        """Return a bus subscription (``Node.create_subscription``)."""
        subscription = BusSubscription(
            self.bus, self.get_name(), topic, msg_type, _qos(qos_profile), callback, raw
        )
        self.bus.add(subscription)
        return subscription

    def destroy_subscription(self, subscription: Any) -> bool:
        """Take one subscription off the bus (``Node.destroy_subscription``)."""
        return self.bus.remove_subscription(subscription)

    def get_publishers_info_by_topic(self, topic: str, no_mangle: bool = False) -> list:
        """Return the bus's publishers of ``topic``."""
        return self.bus.endpoint_info(topic, publishers=True)

    def get_subscriptions_info_by_topic(self, topic: str, no_mangle: bool = False) -> list:
        """Return the bus's subscriptions of ``topic``."""
        return self.bus.endpoint_info(topic, publishers=False)

    def get_logger(self) -> Any:
        """Return the node's logger, which also publishes on the bus's /rosout."""
        logger = self.__dict__.get('_bus_logger')
        if logger is None:
            rosout = self.create_publisher(Log, ROSOUT_TOPIC, ROSOUT_QOS)
            logger = self.__dict__['_bus_logger'] = BusLogger(super().get_logger(), rosout)
        return logger

    def destroy_node(self) -> None:
        """Take the node's endpoints off the bus, then destroy it."""
        self.bus.remove_node(self.get_name())
        super().destroy_node()


class BusExecutor:
    """What the nodes spin in-process: :meth:`spin_once` delivers the bus's queue.

    Only when nothing is queued does it spin the nodes' rclpy timers (e.g. the recorder's
    look for extra topics), for at most the timeout: with nothing queued and no timer due
    nothing can change in-process, so a wait that cannot be met ends at its deadline, as over
    DDS. During the lockstep run the queue is never empty when the sim spins.
    """

    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self.timers = SingleThreadedExecutor()

    def add_node(self, node: Node) -> None:
        """Let the node's timers run when the bus is idle."""
        self.timers.add_node(node)

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Deliver the queue, or run a due timer (waiting ``timeout_sec``) if it is empty."""
        if not self.bus.drain():
            self.timers.spin_once(timeout_sec=timeout_sec)


def node_class(spec: graph.NodeSpec) -> type[Any]:
    """Return the node class of a table entry, with the bus endpoints mixed in."""
    module = importlib.import_module(spec.module)
    cls = getattr(module, spec.node_class)
    return type(f'InProcess{cls.__name__}', (BusEndpoints, cls), {})


def run_graph(names: Sequence[str]) -> bool:
    """Build the named nodes on one bus, connect them, run the sim; True if it finished.

    rclpy must be initialised (with the run file's ``--params-file``). Nodes are destroyed in
    the table's stop order, the recorder last (which closes the bag).
    """
    mode = graph.mode_from_nodes(names)
    if mode.display or mode.robot == 'driver':
        raise graph.GraphError('the in-process transport runs no display and no robot driver')
    bus = Bus()
    executor = BusExecutor(bus)
    built: dict[str, Any] = {}
    finished = False
    try:
        for spec in graph.nodes(mode):
            cls = node_class(spec)
            cls.bus = bus
            built[spec.name] = cls(enable_rosout=False, start_parameter_services=False)
            executor.add_node(built[spec.name])
        for spec in reversed(graph.nodes(mode)):
            connect = getattr(built[spec.name], 'connect', None)
            if spec.name != graph.SIM and connect is not None:
                connect(executor)
        finished = built[graph.SIM].run(executor)  # it drains the bus before it returns
    finally:
        for name in [graph.SIM, *graph.stop_order(mode)]:
            if name in built:
                built.pop(name).destroy_node()
    return finished


def main(args: list[str] | None = None) -> None:
    """``python -m hvroc_ros.ros.inprocess NODE... --ros-args ...``; exit 1 if not finished."""
    argv = sys.argv[1:] if args is None else list(args)
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    names, ros_args = argv[:split], argv[split:]
    rclpy.init(args=[sys.argv[0], *ros_args])
    finished = False
    try:
        finished = run_graph(names)
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown()
    if not finished:
        sys.exit(1)


if __name__ == '__main__':
    main()
