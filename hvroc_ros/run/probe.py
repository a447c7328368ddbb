"""``python -m hvroc_ros.run.probe WAIT_S``: print what a DDS domain holds, as one JSON line.

Run as a process of its own on the domain to look at (``ROS_DOMAIN_ID`` in its environment), so
that the runner never joins a domain itself. Prints ``listening`` once it has joined, then
``{"nodes": [...], "topics": {topic: [[publisher nodes], [subscriber nodes]]}}`` for the
contract topics, after WAIT_S of discovery.
"""

import json
import os
import sys
import time

import rclpy

from hvroc_ros import contract
from hvroc_ros.ros.spin import observe_endpoints
from hvroc_ros.run.domain import LISTENING


def main(argv: list[str] | None = None) -> int:
    """Probe the domain of the environment; print the JSON line; return 0."""
    wait_s = float((argv if argv is not None else sys.argv[1:])[0])
    rclpy.init(args=[])
    node = rclpy.create_node(f'hvroc_probe_{os.getpid()}')
    print(LISTENING, flush=True)  # the runner starts its nodes now (hvroc_ros.run.domain.probe)
    try:
        time.sleep(wait_s)  # discovery runs in the middleware's threads
        own = node.get_name()
        names = [name for name, _ in node.get_node_names_and_namespaces() if name != own]
        print(json.dumps({'nodes': names, 'topics': observe_endpoints(node, contract.TOPICS)}))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
