"""The part of rclpy's node API that the nodes use, named once, for both transports.

A session's nodes run over DDS, each an rclpy ``Node``, or all in one process on the in-memory
bus of :mod:`hvroc_ros.ros.inprocess`, whose :class:`~hvroc_ros.ros.inprocess.BusEndpoints`
replace the calls that reach the middleware. :class:`Transport` is that set of calls, and
:class:`BusNode` adds what rclpy's ``Node`` provides identically on both transports (its name,
clock, timers and parameters).

Every node class derives from :data:`NodeBase`: rclpy's ``Node`` when the program runs, and
:class:`BusNode` to a type checker. So a node that calls a method outside this interface fails
the static check of the test suite (mypy, ``test/ros/test_bus.py``) at review, instead of
breaking the in-process transport when it runs. The same test checks that the bus implements
every :class:`Transport` call itself and that rclpy's ``Node`` has every :class:`BusNode` one.
"""

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

from rclpy.clock import Clock
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.timer import Timer
from rclpy.topic_endpoint_info import TopicEndpointInfo


class PublisherPort(Protocol):
    """What the nodes call on a publisher."""

    topic_name: Any

    def publish(self, msg: Any) -> None:
        """Send ``msg`` to the topic's subscriptions."""

    def get_subscription_count(self) -> int:
        """Return the number of matched subscriptions."""

    def wait_for_all_acked(self, timeout: Any = ...) -> bool:
        """Wait until every reliable subscription has acknowledged what was sent."""


class SubscriptionPort(Protocol):
    """What the nodes call on a subscription."""

    topic_name: Any

    def get_publisher_count(self) -> int:
        """Return the number of matched publishers."""


class LoggerPort(Protocol):
    """A node's logger: one method per severity."""

    def debug(self, message: str, **kwargs: Any) -> bool:
        """Log at DEBUG."""

    def info(self, message: str, **kwargs: Any) -> bool:
        """Log at INFO."""

    def warning(self, message: str, **kwargs: Any) -> bool:
        """Log at WARN."""

    def error(self, message: str, **kwargs: Any) -> bool:
        """Log at ERROR."""

    def fatal(self, message: str, **kwargs: Any) -> bool:
        """Log at FATAL."""


class Transport(Protocol):
    """The calls that reach the middleware: the in-process bus implements each one itself."""

    def create_publisher(
        self, msg_type: Any, topic: str, qos_profile: Any, **kwargs: Any
    ) -> PublisherPort:
        """Return a publisher of ``msg_type`` on ``topic``."""

    def create_subscription(
        self,
        msg_type: Any,
        topic: str,
        callback: Callable[[Any], None],
        qos_profile: Any,
        **kwargs: Any,
    ) -> SubscriptionPort:
        """Return a subscription to ``topic`` (``raw=True``: the callback gets CDR bytes)."""

    def destroy_subscription(self, subscription: Any) -> bool:
        """Remove a subscription from the graph."""

    def get_publishers_info_by_topic(
        self, topic_name: str, no_mangle: bool = ...
    ) -> list[TopicEndpointInfo]:
        """Return the graph's publishers of a topic."""

    def get_subscriptions_info_by_topic(
        self, topic_name: str, no_mangle: bool = ...
    ) -> list[TopicEndpointInfo]:
        """Return the graph's subscriptions of a topic."""

    def get_logger(self) -> LoggerPort:
        """Return the node's logger (on the bus it also publishes on ``/rosout``)."""

    def destroy_node(self) -> None:
        """Take the node and its endpoints out of the graph."""


class BusNode(Transport, Protocol):
    """Everything a node may call on itself: :class:`Transport` and rclpy's node-local calls."""

    @property
    def context(self) -> Context:
        """The rclpy context the node belongs to."""

    def get_name(self) -> str:
        """Return the node's name."""

    def get_clock(self) -> Clock:
        """Return the node's ROS clock."""

    def create_timer(self, timer_period_sec: float, callback: Callable[[], Any]) -> Timer:
        """Call ``callback`` every period while the executor spins."""

    def declare_parameter(self, name: str, value: Any = ..., descriptor: Any = ...) -> Parameter:
        """Declare one parameter (from the node's table)."""

    def get_parameter(self, name: str) -> Parameter:
        """Return a declared parameter."""


if TYPE_CHECKING:

    class NodeBase(BusNode):
        """The type checker's view of a node: only the calls of :class:`BusNode`."""

        def __init__(self, node_name: str, **kwargs: Any) -> None: ...

else:
    from rclpy.node import Node as NodeBase

__all__ = ['BusNode', 'LoggerPort', 'NodeBase', 'PublisherPort', 'SubscriptionPort', 'Transport']
