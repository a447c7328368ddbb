"""The nodes of one rclpy context leave the graph with it, latched messages included.

The node tests of a worker run one after another on its DDS domain, each in a context of its
own. An EventsExecutor that is not shut down keeps its nodes' publishers alive after the nodes
are destroyed, and the next test's sim then took an earlier session's ``finished`` event for
its own: it waited for a step it would never reach.
"""

import pytest
import rclpy
from std_msgs.msg import String

from hvroc_ros.ros.messages import EVENTS_QOS, EVENTS_TOPIC
from hvroc_ros.ros.spin import spin_until
from test.ros_fixtures import ros_context

pytestmark = pytest.mark.ros
WAIT_S = 3.0  # discovery within one process on the loopback takes well under a second


def test_a_later_context_takes_the_latched_events_of_its_own_nodes_only():
    # Held past the end, as pytest holds a finished test's fixture values.
    with ros_context() as earlier_context:
        executor, add = earlier_context
        earlier = add(rclpy.create_node('earlier_session'))
        earlier.create_publisher(String, EVENTS_TOPIC, EVENTS_QOS).publish(String(data='stale'))
        spin_until(executor, lambda: False, timeout_s=0.2, poll_s=0.02)

    with ros_context() as (executor, add):
        later = add(rclpy.create_node('later_session'))
        received: list[str] = []
        later.create_subscription(String, EVENTS_TOPIC, lambda m: received.append(m.data),
                                  EVENTS_QOS)
        # The control: a latched event of this context arrives, so discovery had its time.
        later.create_publisher(String, EVENTS_TOPIC, EVENTS_QOS).publish(String(data='fresh'))
        spin_until(executor, lambda: 'fresh' in received, timeout_s=WAIT_S, poll_s=0.02)
        spin_until(executor, lambda: False, timeout_s=0.5, poll_s=0.02)

    assert received == ['fresh']
