"""recorder: records the session as a rosbag2 bag (Jazzy metadata v9, MCAP) of raw CDR bytes.

Subscribes with ``raw=True`` to every contract topic
(:data:`hvroc_ros.ros.messages.CONTRACT_TYPES`) from startup, and to each of ``extra_topics`` (e.g.
``/rosout``, so that logged errors are in the bag) as soon as the graph shows a publisher for it. A
topic is registered in the bag with the QoS its publishers offer (read from the graph at its first
message) and every message is handed to :class:`hvroc_ros.io.bag.BagWriter` as (topic, receive time
[ns], bytes); the writer closes a chunk at least every ``flush_interval`` so a crash loses little.
The bag is finished on shutdown.

Every ``progress_every`` states it reports the newest recorded state stamp on
``/hvroc/session/progress`` so that a lockstep sim never runs far ahead of it. A gap between two
recorded states (a stall the stream's history could not hold) marks the trials it spans invalid
(``states missing from the bag``), in the bag itself.

Subscriptions ask for reliable delivery with a deep history (``RECORD_DEPTH``) so a short stall
of this process drops nothing; latched topics (events, target, rosout) also get their history.
"""

import sys
import time
from typing import Any

import rclpy
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import Header, String

from hvroc_ros.contract import dt_to_ns
from hvroc_ros.io.bag import BagError, BagWriter
from hvroc_ros.io.qos import qos_from_rclpy, subscription_qos
from hvroc_ros.io.status_file import StatusFile
from hvroc_ros.ros.bus import NodeBase
from hvroc_ros.ros.messages import (
    CONTRACT_TYPES,
    EVENTS_TOPIC,
    PROGRESS_TOPIC,
    STATE_TOPIC,
    STREAM_QOS,
    TARGET_TOPIC,
    InvalidTrialReporter,
    cdr_header_stamp_ns,
    message_class,
    progress_message,
    qos_to_rclpy,
)
from hvroc_ros.ros.params import Param, declare_parameters, log_parameters
from hvroc_ros.ros.spin import run_node, spin_forever
from hvroc_ros.trial.events import TrialClock, take_event
from hvroc_ros.trial.quality import STATES_MISSING

NODE_NAME = 'recorder'
RECORD_DEPTH = 1000
COMPRESSIONS = ('zstd', 'lz4', 'none')
LATCHED_TOPICS = (EVENTS_TOPIC, TARGET_TOPIC, '/rosout')
PARAMETERS = (
    Param('dt', 'Sample time of the plant [s]: a longer gap between two states lost some', 1e-4,
          0.1),
    Param('bag_path', 'Bag directory to create (must not exist)'),
    Param('extra_topics', 'Topics recorded in addition to the contract topics', item_type=str),
    Param('custom_data', 'key=value pairs separated by ; stored as rosbag2 custom_data'),
    Param('flush_interval', 'Close the chunk in progress at least this often [s]', 0.01, 60.0),
    Param('fsync', 'fsync the bag after each timed flush (power-loss safety)'),
    Param('compression', 'MCAP chunk compression', choices=COMPRESSIONS),
    Param(
        'progress_every', 'Report progress to a lockstep sim every this many states [-]', 1, 100000
    ),
    Param(
        'status_file',
        'Replace this JSON live status (messages, bytes recorded) at most every 0.5 s for the '
        'operator console; empty: none',
    ),
    Param(
        'discovery_period', 'Look for publishers of the extra topics this often [s]', 0.01, 60.0
    ),
)



def record_qos(*, latched: bool) -> QoSProfile:
    """Return the recorder's request for a contract topic."""
    return QoSProfile(
        history=QoSHistoryPolicy.KEEP_LAST,
        depth=RECORD_DEPTH,
        reliability=QoSReliabilityPolicy.RELIABLE,
        durability=(
            QoSDurabilityPolicy.TRANSIENT_LOCAL if latched else QoSDurabilityPolicy.VOLATILE
        ),
    )


def _custom_data(text: str) -> dict[str, str]:
    out = {}
    for pair in filter(None, text.split(';')):
        key, sep, value = pair.partition('=')
        if not sep or not key:
            raise ValueError(f'custom_data: expected key=value, got {pair!r}')
        out[key] = value
    return out


class Recorder(NodeBase):
    """The recorder node; the bag is open from construction until :meth:`destroy_node`."""

    def __init__(self, **node_kwargs: object) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params = declare_parameters(self, PARAMETERS)
        log_parameters(self, PARAMETERS, self.params)
        if not self.params['bag_path']:
            raise BagError('bag_path: not set')
        self.writer = BagWriter(
            self.params['bag_path'],
            flush_interval=self.params['flush_interval'],
            fsync=self.params['fsync'],
            compression=self.params['compression'],
            custom_data=_custom_data(self.params['custom_data']),
        )
        self.writer.open()
        self.types: dict[str, str] = {}
        self._registered: set[str] = set()
        self._record_subs: list[Any] = []
        self.errors = 0
        self._states = 0
        self.recorded_bytes = 0
        self.status = StatusFile(self.params['status_file'])
        # Gap detection: the trials announced so far, and the newest state recorded.
        self.trial_clock = TrialClock(self.params['dt'])
        self.dt_ns = dt_to_ns(self.params['dt'])
        self.invalid = InvalidTrialReporter(self)
        self._newest_state_ns: int | None = None
        self.progress_pub = self.create_publisher(Header, PROGRESS_TOPIC, STREAM_QOS)
        for topic, msgtype in CONTRACT_TYPES.items():
            self._subscribe(topic, msgtype, record_qos(latched=topic in LATCHED_TOPICS))
        self._pending = [t for t in self.params['extra_topics'] if t not in CONTRACT_TYPES]
        self._discovery = self.create_timer(self.params['discovery_period'], self._discover)
        self._discover()

    def _subscribe(self, topic: str, msgtype: str, qos: QoSProfile) -> None:
        self.types[topic] = msgtype
        self._record_subs.append(
            self.create_subscription(
                message_class(msgtype),
                topic,
                lambda data: self._on_message(topic, data),
                qos,
                raw=True,
            )
        )
        self.get_logger().info(f'recording {topic} [{msgtype}]')

    def _discover(self) -> None:
        for topic in list(self._pending):
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            self._pending.remove(topic)
            offers = [qos_from_rclpy(info.qos_profile) for info in infos]
            request = qos_to_rclpy(subscription_qos(offers))
            request.depth = RECORD_DEPTH
            self._subscribe(topic, infos[0].topic_type, request)
        if not self._pending:
            self._discovery.cancel()

    def _on_message(self, topic: str, data: bytes) -> None:
        received = time.time_ns()
        try:
            if topic not in self._registered:
                offers = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
                self.writer.add_connection(topic, self.types[topic], offered_qos=offers)
                self._registered.add(topic)
            self.writer.write(topic, received, data)
            self.recorded_bytes += len(data)
            if topic == STATE_TOPIC:
                stamp_ns = cdr_header_stamp_ns(data)
                self._mark_gap(stamp_ns)
                self._report_progress(stamp_ns)
            elif topic == EVENTS_TOPIC:  # what it says is the other nodes' to log
                take_event(self.trial_clock, deserialize_message(data, String).data)
            # Written from the message callback, not a timer: the in-process transport runs
            # the nodes' timers only when its bus is idle, which a lockstep run seldom is.
            if self.status.due():
                self._write_status(closed=False)
        except BagError as error:
            self.errors += 1
            self.get_logger().error(f'{topic}: not recorded: {error}', throttle_duration_sec=1.0)

    def _mark_gap(self, stamp_ns: int) -> None:
        """Mark the trials whose states between the newest recorded one and this never came.

        A recorder stalled in realtime loses what the stream's history could not hold; the
        trials it spans are announced invalid, so the scheduler can top them up.
        """
        newest, self._newest_state_ns = self._newest_state_ns, stamp_ns
        if newest is not None and stamp_ns - newest > self.dt_ns:
            first, last = newest + self.dt_ns, stamp_ns - self.dt_ns
            for trial in self.trial_clock.overlapping(first, last):
                missing = (min(last, trial.end_ns) - max(first, trial.due_ns)) // self.dt_ns + 1
                self.invalid.mark(
                    trial.index,
                    f'{STATES_MISSING}: {missing} of {trial.samples} (the recorder fell behind '
                    'the stream)',
                )
        self.trial_clock.observe(stamp_ns)

    def _report_progress(self, stamp_ns: int) -> None:
        self._states += 1
        if self._states % self.params['progress_every'] == 0:
            self.progress_pub.publish(progress_message(stamp_ns, NODE_NAME))

    def _write_status(self, *, closed: bool) -> None:
        self.status.write({
            'messages': self.writer.message_count, 'bytes': self.recorded_bytes,
            'closed': closed,
        })

    def destroy_node(self) -> None:
        """Finish the bag, then destroy the node."""
        try:
            self.writer.close()
            self._write_status(closed=True)
            line = f'bag {self.params["bag_path"]}: {self.writer.message_count} messages'
            if rclpy.ok():
                self.get_logger().info(line)
            else:  # after shutdown the logger cannot reach /rosout any more
                print(f'[recorder] {line}', file=sys.stderr)
        finally:
            super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run the node (``ros2 run hvroc_ros recorder --ros-args -p bag_path:=DIR``)."""
    run_node(Recorder, args, spin_forever)


if __name__ == '__main__':
    main()
