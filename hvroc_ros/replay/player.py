"""The rclpy side of ``hvroc replay``: a node that republishes a bag's raw CDR on its timing.

The node only publishes, so nothing spins it: the timing loop runs in the calling thread, with
no executor thread competing for the GIL, and publishes from the loop itself. Each topic gets
the QoS ``ros2 bag play`` would offer (:func:`hvroc_ros.io.qos.playback_qos` of the recorded
offers) and the recorded bytes are published unchanged (``Publisher.publish(bytes)``).

Reading happens in the same loop, one message ahead: the next message (and, at the end of a
pass, the start of the next pass) is fetched in the slack before the current one is due. rosbags
decompresses and parses a whole MCAP chunk when the replay reaches it (bench/bench_replay.py
measures how long); when messages are denser than that, the one after a chunk boundary is late,
and the report counts it.

With a clock rate, the same loop publishes the bag time on ``/clock`` between the messages, with
rclcpp's ``ClockQoS`` (best effort, depth 1), which rclpy's time source subscribes with.
"""

import signal
import threading
import time
from array import array
from collections.abc import Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock

from hvroc_ros.contract import NS_PER_S
from hvroc_ros.replay.schedule import (
    CLOCK_TOPIC,
    LATE_THRESHOLD_NS,
    SPIN_WINDOW_NS,
    LateStats,
    ReplayError,
    ReplayOptions,
    ReplayReport,
    Schedule,
    check_start_offset,
    timeline,
    wait_until,
    with_clock,
)
from hvroc_ros.replay.source import BagSource
from hvroc_ros.ros.messages import qos_to_rclpy

MATCH_POLL_S = 0.01  # period [s] of the matched-subscription check during the delay
# Fast DDS matches the two ends of a topic one at a time: a subscriber can still be matching the
# player for a while after the player's publisher matched it, and what is sent meanwhile arrives
# later in one burst (reliable) or never (best effort); on a loaded machine a whole short replay
# can arrive in bursts. So the replay starts this long after the last match.
MATCH_SETTLE_S = 1.0
ACK_TIMEOUT_S = 1.0  # longest wait [s] at the end for reliable subscribers to acknowledge
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)


class BagPlayer(Node):
    """Node that republishes the selected topics of a bag with their recorded timing.

    Parameters
    ----------
    source : BagSource
        The checked bag and its topics.
    options : ReplayOptions
        Rate, start offset, loop, delay.
    node_name : str
        Node name.
    spin_ns : int
        Final stretch [ns] before each deadline that is busy-waited instead of slept.
    late_threshold_ns : int
        Lateness [ns] from which a message counts as late in the report.
    **node_kwargs
        Passed to :class:`rclpy.node.Node` (``namespace``, ``context``, ...).

    Raises
    ------
    ReplayError
        If the start offset is past the end of the bag, or a clock is asked for a bag that
        has its own ``/clock``.
    """

    def __init__(
        self,
        source: BagSource,
        options: ReplayOptions | None = None,
        *,
        node_name: str = 'hvroc_replay',
        spin_ns: int = SPIN_WINDOW_NS,
        late_threshold_ns: int = LATE_THRESHOLD_NS,
        **node_kwargs: object,
    ) -> None:
        options = options or ReplayOptions()
        check_start_offset(options.start_offset_s, source.duration_ns)
        if options.clock_hz and any(topic.name == CLOCK_TOPIC for topic in source.topics):
            raise ReplayError(
                f'{source.path} has its own {CLOCK_TOPIC}: replay it without --clock, or leave '
                f'it out with --topics'
            )
        node_kwargs.setdefault('start_parameter_services', False)
        super().__init__(node_name, **node_kwargs)
        self._source = source
        self._options = options
        self._schedule = Schedule.for_bag(source.start_ns, options.rate, options.start_offset_s)
        self._spin_ns = int(spin_ns)
        self._late_threshold_ns = int(late_threshold_ns)
        self._stop_requested = False
        self._replay_publishers = {
            topic.name: self.create_publisher(topic.msg_class, topic.name, qos_to_rclpy(topic.qos))
            for topic in source.topics
        }
        self._clock_publisher = (
            self.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS) if options.clock_hz else None
        )
        described = ', '.join(
            f'{topic.name} [{topic.msgtype}, {topic.qos.reliability.name.lower()}, '
            f'{topic.qos.durability.name.lower()}]'
            for topic in source.topics
        )
        self.get_logger().debug(f'replaying {source.path} at {options.rate:g}x: {described}')

    @property
    def topics(self) -> tuple[str, ...]:
        """Topics this node publishes."""
        return tuple(self._replay_publishers)

    def request_stop(self) -> None:
        """Ask :meth:`play` to stop before its next message (safe from a signal handler)."""
        self._stop_requested = True

    def _keep_going(self) -> bool:
        return not self._stop_requested and self.context.ok()

    def wait_for_subscribers(self, timeout_s: float) -> bool:
        """Wait until every publisher has a matched subscription, at most ``timeout_s`` [s].

        Then wait :data:`MATCH_SETTLE_S` more, for the subscribers' side of the match.

        Returns
        -------
        bool
            True if all publishers are matched; False on timeout or ROS shutdown.
        """
        deadline = time.monotonic() + timeout_s
        while self._keep_going():
            if all(pub.get_subscription_count() > 0 for pub in self._replay_publishers.values()):
                time.sleep(MATCH_SETTLE_S)
                return self._keep_going()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            time.sleep(min(MATCH_POLL_S, remaining))
        return False

    def play(self) -> ReplayReport:
        """Replay the bag (once, or until stopped with ``loop``); block; return the report.

        Deadlines are absolute (replay start plus scaled bag time), so a late message does not
        delay the ones after it. :meth:`request_stop`, a ROS shutdown (rclpy's SIGINT and
        SIGTERM handlers) or a KeyboardInterrupt ends the replay early, and the report then
        says ``interrupted``. A KeyboardInterrupt raised just after a publish leaves that
        message out of the counts; :func:`replay_bag` turns SIGINT into :meth:`request_stop`.
        """
        keep_going = self._keep_going
        options, schedule = self._options, self._schedule
        publishers = self._replay_publishers
        counts = dict.fromkeys(publishers, 0)
        lateness = array('q')
        first = last = None  # (deadline, sent) of the first and last message [ns]
        passes, clock_ticks, interrupted = 0, 0, False
        try:
            if options.delay_s > 0:
                self.wait_for_subscribers(options.delay_s)
            with self._source.open() as bag:
                messages = timeline(
                    lambda: (
                        (topic, log_time, (log_time, data))
                        for topic, log_time, data in bag.messages(schedule.origin_ns)
                    ),
                    schedule,
                    loop=options.loop,
                )
                if self._clock_publisher is not None:
                    period_ns = round(NS_PER_S / options.clock_hz)
                    messages = with_clock(messages, period_ns, options.rate)
                # Open the bag and decode its first chunk before the clock starts.
                upcoming = next(messages, None) if keep_going() else None
                start = time.monotonic_ns()
                while upcoming is not None:
                    due, pass_index, topic, (log_time, data) = upcoming
                    # Read one message ahead, in the slack before this deadline; so the next
                    # pass is opened before the last message of this one is due.
                    upcoming = next(messages, None)
                    deadline = start + due
                    sent = wait_until(deadline, spin_ns=self._spin_ns, keep_going=keep_going)
                    if sent is None:
                        break
                    if topic == CLOCK_TOPIC:
                        self._clock_publisher.publish(
                            Clock(clock=Time(nanoseconds=log_time).to_msg())
                        )
                        clock_ticks += 1
                        continue
                    publishers[topic].publish(data)
                    counts[topic] += 1
                    lateness.append(sent - deadline)
                    last = (deadline, sent)
                    if first is None:
                        first = last
                    if upcoming is None or upcoming[1] != pass_index:
                        passes += 1
            interrupted = not keep_going()
        except KeyboardInterrupt:
            interrupted = True
        except Exception:
            if keep_going():
                raise
            interrupted = True  # publishing raced a ROS shutdown
        if keep_going():
            self._wait_for_acks()
        return ReplayReport(
            counts=counts,
            rate=options.rate,
            scheduled_ns=0 if first is None else last[0] - first[0],
            wall_ns=0 if first is None else last[1] - first[1],
            late=LateStats.from_lateness(lateness, self._late_threshold_ns),
            loops=passes,
            interrupted=interrupted,
            skipped_topics=self._source.skipped,
            clock_ticks=clock_ticks,
        )

    def _wait_for_acks(self) -> None:
        """Give reliable subscribers up to ``ACK_TIMEOUT_S`` to acknowledge the last messages."""
        deadline = time.monotonic() + ACK_TIMEOUT_S
        for pub in self._replay_publishers.values():
            if pub.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                continue
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not pub.wait_for_all_acked(Duration(seconds=remaining)):
                self.get_logger().warning(f'{pub.topic_name}: not all messages acknowledged')


def replay_bag(
    source: BagSource,
    options: ReplayOptions | None = None,
    *,
    args: Sequence[str] | None = None,
    **player_kwargs: object,
) -> ReplayReport:
    """Initialise rclpy, replay ``source`` with a :class:`BagPlayer`, shut down; return the report.

    Parameters
    ----------
    source : BagSource
        The checked bag.
    options : ReplayOptions, optional
        Rate, start offset, loop, delay; defaults as ``ros2 bag play``.
    args : sequence of str, optional
        Command-line arguments for ``rclpy.init`` (``--ros-args`` remappings and the like).
    **player_kwargs
        Passed to :class:`BagPlayer`.
    """
    players: list[BagPlayer] = []
    stop = threading.Event()

    def on_sigint(signum: int, frame: object) -> None:
        stop.set()  # instead of a KeyboardInterrupt at an arbitrary point
        for player in players:
            player.request_stop()

    # Installed before rclpy.init, whose SIGINT handler shuts the context down and chains here.
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, on_sigint) if in_main_thread else None
    rclpy.init(args=args)
    player = None
    try:
        player = BagPlayer(source, options, **player_kwargs)
        players.append(player)
        if stop.is_set():
            player.request_stop()
        return player.play()
    except (KeyboardInterrupt, ExternalShutdownException):
        return ReplayReport(
            counts=dict.fromkeys((topic.name for topic in source.topics), 0),
            rate=(options or ReplayOptions()).rate,
            scheduled_ns=0,
            wall_ns=0,
            late=LateStats.from_lateness([]),
            loops=0,
            interrupted=True,
            skipped_topics=source.skipped,
        )
    finally:
        if player is not None:
            player.destroy_node()
        rclpy.try_shutdown()
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
