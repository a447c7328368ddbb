"""A small session bag for the replay tests: what was written, to compare against."""

import json
from dataclasses import dataclass, field

from geometry_msgs.msg import WrenchStamped
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hvroc_ros.io.bag import BagWriter

T0 = 1_700_000_000_000_000_000  # ns
STATE = '/hvroc/state'
EVENTS = '/hvroc/task/events'
WRENCH = '/hvroc/automation/wrench'
N_STATE = 200
STATE_PERIOD_NS = 10_000_000  # 100 Hz
EVENT_EVERY = 50  # one event per 50 states: at 0, 0.5, 1.0, 1.5 s
WRENCH_LAG_NS = 5_000_000  # each automation wrench 5 ms after its state

STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE
)
EVENTS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
WRENCH_QOS = qos_profile_sensor_data  # best effort, as a discovered sensor stream


def state(i):
    msg = JointState(name=['x'], position=[0.001 * i], velocity=[0.1 - 0.002 * i])
    msg.effort = [float(i % 7) - 3.0]
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(T0 + i * STATE_PERIOD_NS, 10**9)
    msg.header.frame_id = 'world'
    return msg


def event(i):
    return String(data=json.dumps({'phase': 'announce', 'trial': i // EVENT_EVERY, 'ä': '✓'}))


def wrench(i):
    msg = WrenchStamped()
    msg.header.frame_id = 'world'
    msg.wrench.force.x = -0.25 * i
    return msg


@dataclass
class SessionBag:
    """Bag path and, per topic, the (log time [ns], message) pairs written in order."""

    path: object
    written: dict = field(default_factory=dict)

    def log_times(self, topic):
        return [t for t, _ in self.written[topic]]


def write_session_bag(path):
    """200 JointState at 100 Hz, 4 String events, 200 best-effort wrenches 5 ms after states."""
    bag = SessionBag(path, {STATE: [], EVENTS: [], WRENCH: []})
    with BagWriter(path, fsync=False, custom_data={'sub': 'P00'}) as writer:
        writer.add_connection(STATE, 'sensor_msgs/msg/JointState', offered_qos=[STATE_QOS])
        writer.add_connection(EVENTS, 'std_msgs/msg/String', offered_qos=[EVENTS_QOS])
        writer.add_connection(WRENCH, 'geometry_msgs/msg/WrenchStamped', offered_qos=[WRENCH_QOS])
        for i in range(N_STATE):
            t = T0 + i * STATE_PERIOD_NS
            items = [(STATE, t, state(i))]
            if i % EVENT_EVERY == 0:
                items.append((EVENTS, t + 1, event(i)))
            items.append((WRENCH, t + WRENCH_LAG_NS, wrench(i)))
            for topic, stamp, msg in items:
                writer.write(topic, stamp, serialize_message(msg))
                bag.written[topic].append((stamp, msg))
    return bag
