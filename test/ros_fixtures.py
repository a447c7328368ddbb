"""rclpy fixtures shared by the node test folders (imported by their conftest files)."""

import pytest
import rclpy
from rclpy.node import Node

from hvroc_ros.ros.spin import make_executor, spin_until


def settle(executor, seconds: float) -> None:
    """Spin for ``seconds`` (to let logs and late messages arrive)."""
    spin_until(executor, lambda: False, timeout_s=seconds, poll_s=0.02)


@pytest.fixture
def ros():
    """rclpy initialised for one test, and an executor to add its nodes to."""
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
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
