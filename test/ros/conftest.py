"""Fixtures for node tests: real rclpy nodes over real DDS in this process, no mocks.

All nodes of a test share one executor driven from the test thread (no spinning thread), so
callbacks run inside the node under test's own ``spin_once`` calls. ``ROS_DOMAIN_ID`` and
localhost discovery come from test/conftest.py.
"""

import json
import math
from collections.abc import Callable

from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hvroc_ros.ros.messages import (
    AUTOMATION_WRENCH_TOPIC,
    EVENTS_QOS,
    EVENTS_TOPIC,
    HUMAN_WRENCH_TOPIC,
    STATE_TOPIC,
    STREAM_QOS,
    read_state,
    read_wrench,
    state_message,
    wrench_message,
)
from test.ros_fixtures import ros, settle  # noqa: F401 (fixtures for this folder)

ROSOUT_QOS = QoSProfile(
    depth=1000,
    reliability=QoSReliabilityPolicy.RELIABLE,
    durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
)
WARN, ERROR = 30, 40


def overrides(**values: object) -> list[Parameter]:
    """Parameter overrides for a node under test."""
    return [Parameter(name, value=value) for name, value in values.items()]


class Probe(Node):
    """Records the session topics and /rosout; can publish states, forces and events.

    ``answer(step)`` (if given) answers each state on the human force topic with its value; None
    means no answer. The automation input is answered with 0 N when ``answer_automation``.
    """

    def __init__(
        self,
        *,
        answer: Callable[[int], float | None] | None = None,
        answer_automation: bool = False,
        dt_ns: int = 10_000_000,
    ) -> None:
        super().__init__('test_probe')
        self.answer = answer
        self.answer_automation = answer_automation
        self.dt_ns = dt_ns
        self.states: list[tuple[int, float, float, float]] = []
        self.forces: dict[str, list[tuple[int, float]]] = {'human': [], 'automation': []}
        self.logs: list[tuple[str, int, str]] = []
        self.events: list[dict] = []
        self.state_pub = self.create_publisher(JointState, STATE_TOPIC, STREAM_QOS)
        self.human_pub = self.create_publisher(WrenchStamped, HUMAN_WRENCH_TOPIC, STREAM_QOS)
        self.automation_pub = self.create_publisher(
            WrenchStamped, AUTOMATION_WRENCH_TOPIC, STREAM_QOS
        )
        self.events_pub = self.create_publisher(String, EVENTS_TOPIC, EVENTS_QOS)
        self.create_subscription(JointState, STATE_TOPIC, self._on_state, STREAM_QOS)
        self.create_subscription(
            WrenchStamped,
            HUMAN_WRENCH_TOPIC,
            lambda m: self.forces['human'].append(read_wrench(m)),
            STREAM_QOS,
        )
        self.create_subscription(
            WrenchStamped,
            AUTOMATION_WRENCH_TOPIC,
            lambda m: self.forces['automation'].append(read_wrench(m)),
            STREAM_QOS,
        )
        self.create_subscription(
            Log, '/rosout', lambda m: self.logs.append((m.name, m.level, m.msg)), ROSOUT_QOS
        )
        self.create_subscription(
            String, EVENTS_TOPIC, lambda m: self.events.append(json.loads(m.data)), EVENTS_QOS
        )

    def _on_state(self, msg: JointState) -> None:
        stamp, p, v, f = read_state(msg)
        self.states.append((stamp, p, v, f))
        step = (stamp - self.states[0][0]) // self.dt_ns  # realtime stamps start at an epoch
        if self.answer is not None:
            value = self.answer(step)
            if value is not None:
                self.human_pub.publish(wrench_message(stamp, value))
        if self.answer_automation:
            self.automation_pub.publish(wrench_message(stamp, 0.0))

    def publish_state(self, stamp_ns: int, p: float, v: float = 0.0, f: float = 0.0) -> None:
        self.state_pub.publish(state_message(stamp_ns, p, v, f))

    def errors(self, node: str) -> list[str]:
        return [msg for name, level, msg in self.logs if name == node and level >= ERROR]

    def warnings(self, node: str) -> list[str]:
        return [msg for name, level, msg in self.logs if name == node and level == WARN]

    def invalid(self, node: str) -> list[str]:
        """Return the reason categories of the trials ``node`` marked invalid."""
        return [e['reason'].split(':')[0] for e in self.events
                if e['phase'] == 'invalid' and e['node'] == node]


NAN, INF = math.nan, math.inf
