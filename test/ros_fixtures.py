"""rclpy fixtures shared by the node test folders (imported by their conftest files)."""

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import pytest
import rclpy
from rclpy.executors import Executor
from rclpy.node import Node

from hvroc_ros.ros.spin import make_executor, spin_until


def settle(executor, seconds: float) -> None:
    """Spin for ``seconds`` (to let logs and late messages arrive)."""
    spin_until(executor, lambda: False, timeout_s=seconds, poll_s=0.02)


@contextmanager
def ros_context() -> Iterator[tuple[Executor, Callable[[Node], Node]]]:
    """rclpy initialised, and an executor to add nodes to; everything ends on leaving.

    The executor is shut down before its nodes are destroyed: an EventsExecutor keeps their
    publishers in the graph until then, and the next test's nodes would take their latched
    messages (a finished session's ``finished`` event, say).
    """
    rclpy.init()
    executor = make_executor()
    nodes: list[Node] = []

    def add(node: Node) -> Node:
        executor.add_node(node)
        nodes.append(node)
        return node

    try:
        yield executor, add
    finally:
        executor.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def ros():
    """rclpy initialised for one test, and an executor to add its nodes to."""
    with ros_context() as context:
        yield context
