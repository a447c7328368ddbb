"""``hvroc replay`` over real DDS: a child process replays a bag, this process subscribes.

The child is ``python -m hvroc_ros replay``. It inherits this session's ROS_DOMAIN_ID and
localhost-only discovery from ``test/conftest.py``. Receive times are the middleware's reception
timestamps (``MessageInfo['received_timestamp']``), so a late executor in this process does not
count.

Timing is judged by medians and shares, never by the maximum (the VM stalls for tens of ms now
and then, and other engineers' processes share its two cores). Asserted: the median ratio of
received to scheduled (recorded / R) intervals over 10 messages within 5 % (a stall followed by
a burst lengthens as many of those as it shortens, so their median is unbiased; the median of
single intervals is not), the time scale (median slope over half-run baselines) within 2 %,
and most (50 %) single intervals within +-(3 ms + 10 %). Printed as well: the single-interval
median and the share of messages within 3 ms of the fitted time scale. The bounds hold with one
or both cores saturated by other processes; judged by callback times instead of reception
timestamps, one stall of this process would break them.
"""

import itertools
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from test.replay.bags import EVENTS, EVENTS_QOS, STATE, STATE_QOS, WRENCH, WRENCH_QOS

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
DELAY_S = 10.0  # longest wait of the child for our subscriptions (it starts once matched)
SETTLE_S = 1.0  # how long to keep receiving after the child exited
SUMMARY = re.compile(
    r'replayed (\d+) messages \((.*)\) in ([\d.]+) s at ([\d.]+)x \(requested ([\d.]+)x\)'
    r'(?:, (\d+) loops)?; late > 1 ms: (\d+) of (\d+), median ([\d.]+) ms, '
    r'p99 ([\d.]+) ms, max ([\d.]+) ms'
)
CLOCK_TICKS = re.compile(r'; /clock (\d+) ticks')
# Deep subscriber queues, so that nothing is dropped on our side when a callback runs late.
RECEIVE_DEPTH = 1000
SPAN_MESSAGES = 10  # intervals over this many messages: unbiased by bursts after a stall
TOPIC_TYPES = {
    STATE: (JointState, STATE_QOS),
    EVENTS: (String, EVENTS_QOS),
    WRENCH: (WrenchStamped, WRENCH_QOS),
}


def _subscription_qos(recorded):
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=RECEIVE_DEPTH,
        reliability=recorded.reliability,
        durability=recorded.durability,
    )


class Receiver:
    """A node in its own context that records (receive time [ns], message) per topic.

    The receive time is the middleware's reception timestamp (system clock), taken when the
    sample arrived, not when this process's executor got round to the callback.
    """

    def __init__(self, topics=(STATE, EVENTS, WRENCH)):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('replay_test_receiver', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.got = {topic: [] for topic in topics}
        for topic in topics:
            msg_type, recorded = TOPIC_TYPES[topic]
            self.node.create_subscription(
                msg_type,
                topic,
                lambda msg, info, topic=topic: self.got[topic].append(
                    (info['received_timestamp'], msg)
                ),
                _subscription_qos(recorded),
            )

    def spin_while(self, condition, timeout_s):
        deadline = time.monotonic() + timeout_s
        while condition() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.002)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def receiver():
    made = []

    def make(*args, **kwargs):
        made.append(Receiver(*args, **kwargs))
        return made[-1]

    yield make
    for item in made:
        item.close()


def start_replay(bag, *argv):
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED='1')
    command = [sys.executable, '-m', 'hvroc_ros', 'replay', str(bag), *argv]
    return subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO
    )


def run_replay(receiver, bag, *argv, expected=None, timeout_s=30.0, probe=None):
    """Run the child to its end while spinning; then receive until ``expected`` counts are in."""
    child = start_replay(bag, '--delay', str(DELAY_S), *argv)
    try:
        receiver.spin_while(lambda: child.poll() is None and not (probe and probe()), timeout_s)
        receiver.spin_while(lambda: child.poll() is None, timeout_s)
        out, err = child.communicate(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    assert child.returncode == 0, f'exit {child.returncode}\n{out}\n{err}'
    complete = (
        (lambda: any(len(receiver.got[t]) < n for t, n in expected.items()))
        if expected
        else (lambda: True)
    )
    receiver.spin_while(complete, SETTLE_S)
    match = SUMMARY.search(out)
    assert match, out + err
    return match, out


def intervals_ms(stamps_ns):
    return [(b - a) / 1e6 for a, b in itertools.pairwise(stamps_ns)]


def check_timing(recorded_ns, received_ns, rate, label, *, k=SPAN_MESSAGES):
    """Receive times against the recorded ones scaled by 1/rate (see the module docstring)."""
    expected = [(t - recorded_ns[0]) / rate / 1e6 for t in recorded_ns]  # ms after the first
    actual = [(t - received_ns[0]) / 1e6 for t in received_ns]
    single = [
        (a1 - a0, e1 - e0)
        for (a0, a1), (e0, e1) in zip(
            itertools.pairwise(actual), itertools.pairwise(expected), strict=True
        )
    ]
    ratio_1 = statistics.median(a / e for a, e in single)
    ratio_k = statistics.median(
        (actual[i + k] - actual[i]) / (expected[i + k] - expected[i])
        for i in range(len(actual) - k)
    )
    within = sum(abs(a - e) <= 3.0 + 0.1 * e for a, e in single) / len(single)
    half = len(actual) // 2
    slope = statistics.median(
        (actual[i + half] - actual[i]) / (expected[i + half] - expected[i]) for i in range(half)
    )
    offset = statistics.median(a - slope * e for a, e in zip(actual, expected, strict=True))
    residuals = [a - slope * e - offset for a, e in zip(actual, expected, strict=True)]
    on_time = sum(abs(r) <= 3.0 for r in residuals) / len(residuals)
    print(
        f'{label}: median ratio of intervals {ratio_1:.4f}, of {k}-message intervals '
        f'{ratio_k:.4f}; {100 * within:.1f} % of intervals within 3 ms + 10 %; time scale '
        f'{slope:.4f}; {100 * on_time:.1f} % of messages within 3 ms of it; max interval '
        f'{max(a for a, _ in single):.2f} ms (scheduled {max(e for _, e in single):.2f} ms)'
    )
    assert abs(ratio_k - 1.0) <= 0.05, f'{label}: {k}-message intervals not scaled by 1/{rate}'
    assert abs(slope - 1.0) <= 0.02, f'{label}: time scale'
    assert within >= 0.5, f'{label}: most single intervals off schedule'


def values(items):
    return [msg for _, msg in items]


@pytest.mark.parametrize('rate', [1.0, 4.0])
def test_replay_re_emits_every_message_in_order_on_the_scaled_timing(
    session_bag, receiver, rate
):
    rx = receiver()
    qos_seen = {}

    def probe():
        # once data flows, read the replay publishers' offered QoS from the graph
        if rx.got[STATE] and not qos_seen:
            for topic in (STATE, EVENTS, WRENCH):
                infos = rx.node.get_publishers_info_by_topic(topic)
                qos_seen[topic] = [(i.qos_profile.reliability, i.qos_profile.durability)
                                   for i in infos]
        return False

    written = session_bag.written
    expected = {STATE: len(written[STATE]), EVENTS: len(written[EVENTS])}
    match, out = run_replay(rx, session_bag.path, '--rate', str(rate), expected=expected,
                            probe=probe)

    # every message, in order, with the values that were written
    assert values(rx.got[STATE]) == values(written[STATE])
    assert values(rx.got[EVENTS]) == values(written[EVENTS])
    assert [json.loads(m.data)['trial'] for m in values(rx.got[EVENTS])] == [0, 1, 2, 3]
    # best effort: equal values in order; at most a stray loss over localhost
    wrenches = values(rx.got[WRENCH])
    assert len(wrenches) >= 0.98 * len(written[WRENCH])
    assert all(w in values(written[WRENCH]) for w in wrenches)
    assert [w.wrench.force.x for w in wrenches] == sorted(
        (w.wrench.force.x for w in wrenches), reverse=True
    )

    # the QoS ros2 bag play would offer: recorded reliability and durability
    assert qos_seen == {
        STATE: [(ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)],
        EVENTS: [(ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)],
        WRENCH: [(ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)],
    }

    # inter-message times scaled by 1/rate, as received
    check_timing(
        session_bag.log_times(STATE), [t for t, _ in rx.got[STATE]], rate, f'state R={rate:g}'
    )
    # the child's own account: counts, achieved rate, lateness at the publisher
    total, _, _, achieved, _, _, late, count, median, *_ = match.groups()
    print(f'child R={rate:g}: {out.strip()}')
    assert int(total) == int(count) == sum(len(v) for v in written.values())
    assert f'{STATE} 200' in match.group(2) and f'{EVENTS} 4' in match.group(2)
    assert abs(float(achieved) / rate - 1.0) <= 0.02
    # Idle, the child is late (> 1 ms) for a few of them at most; with other processes busy on
    # one or both cores, for many more (wake-up latency), but with a median well below 2 ms.
    # Only a systematically late loop fails this.
    assert float(median) < 2.0, f'{late} of {count} late'


def test_topics_and_start_offset_select_what_is_replayed(session_bag, receiver):
    rx = receiver()
    wrench_publishers = []

    def probe():
        wrench_publishers.append(rx.node.count_publishers(WRENCH))
        return False

    # human topics only, from 0.5 s of bag time on
    expected = {STATE: 150, EVENTS: 3}
    match, out = run_replay(
        rx,
        session_bag.path,
        '--rate', '4',
        '--topics', STATE, EVENTS,
        '--start-offset', '0.5',
        expected=expected,
        probe=probe,
    )
    print(out.strip())
    assert rx.got[WRENCH] == [] and max(wrench_publishers) == 0
    assert values(rx.got[STATE]) == values(session_bag.written[STATE][50:])
    assert values(rx.got[EVENTS]) == values(session_bag.written[EVENTS][1:])
    assert match.group(1) == '153' and WRENCH not in match.group(2)
    check_timing(
        session_bag.log_times(STATE)[50:], [t for t, _ in rx.got[STATE]], 4.0, 'offset R=4'
    )


def test_loop_repeats_until_interrupted_and_reports(session_bag, receiver):
    rx = receiver(topics=(EVENTS,))
    child = start_replay(
        session_bag.path, '--loop', '--rate', '8', '--topics', EVENTS, '--delay', str(DELAY_S)
    )
    try:
        rx.spin_while(lambda: child.poll() is None and len(rx.got[EVENTS]) < 12, 30.0)
        assert child.poll() is None, child.communicate()
        child.send_signal(signal.SIGINT)
        out, err = child.communicate(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    assert child.returncode == 0, err
    print(out.strip())
    match = SUMMARY.search(out)
    assert match and out.rstrip().endswith('; interrupted'), out
    published = int(match.group(1))
    # what arrived was counted as published (SIGINT stops the loop, it does not interrupt it)
    rx.spin_while(lambda: len(rx.got[EVENTS]) < published, SETTLE_S)
    assert published - 1 <= len(rx.got[EVENTS]) <= published
    trials = [json.loads(m.data)['trial'] for m in values(rx.got[EVENTS])]
    assert trials == [0, 1, 2, 3] * (len(trials) // 4) + [0, 1, 2, 3][: len(trials) % 4]
    assert int(match.group(6)) >= 2  # completed passes
    # one pass spans the events' 1.5 s of bag time at 8x; the next starts where it ended
    starts = [t for (t, m) in rx.got[EVENTS] if json.loads(m.data)['trial'] == 0]
    periods = [(b - a) / 1e6 for a, b in itertools.pairwise(starts)]
    assert abs(statistics.median(periods) - 1500.0 / 8) <= 0.1 * 1500.0 / 8, periods


def test_clock_publishes_the_bag_time_for_sim_time_nodes(session_bag, receiver):
    rx = receiver(topics=(STATE,))
    ticks = []
    # rclpy's time source subscribes /clock best effort, depth 1; deeper here to count them all.
    rx.node.create_subscription(
        Clock,
        '/clock',
        lambda msg, info: ticks.append((info['received_timestamp'], msg.clock)),
        QoSProfile(depth=RECEIVE_DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT),
    )
    sim_time_node = rclpy.create_node(
        'sim_time_node', context=rx.context,
        parameter_overrides=[Parameter('use_sim_time', value=True)],
    )
    rx.executor.add_node(sim_time_node)
    rate, clock_hz = 2.0, 100.0
    match, out = run_replay(
        rx, session_bag.path, '--topics', STATE, '--rate', str(rate), '--clock', str(clock_hz),
        expected={STATE: len(session_bag.written[STATE])},
    )
    print(out.strip())
    published = int(CLOCK_TICKS.search(out).group(1))
    states = session_bag.log_times(STATE)
    # Ticks every 10 ms of wall time from the first state's deadline to the last one's.
    span_ns = (states[-1] - states[0]) / rate
    assert published == int(span_ns // (1e9 / clock_hz)) + 1
    assert match.group(1) == str(len(states)), 'ticks are not counted as replayed messages'
    assert len(ticks) >= 0.9 * published  # best effort over localhost
    bag_ns = [stamp.sec * 1_000_000_000 + stamp.nanosec for _, stamp in ticks]
    assert states[0] <= bag_ns[0] and bag_ns[-1] <= states[-1]
    steps = [b - a for a, b in itertools.pairwise(bag_ns)]
    # Bag time advances rate / clock_hz = 20 ms per tick (a lost tick doubles one step).
    assert statistics.median(steps) == pytest.approx(rate / clock_hz * 1e9, abs=10)
    assert all(step > 0 for step in steps)
    received_ms = statistics.median(intervals_ms([t for t, _ in ticks]))
    assert received_ms == pytest.approx(1e3 / clock_hz, rel=0.2)
    # A node with use_sim_time ends on the bag's time (its last tick, give or take a lost one).
    now_ns = sim_time_node.get_clock().now().nanoseconds
    sim_time_node.destroy_node()
    assert bag_ns[-1] - 3 * rate / clock_hz * 1e9 <= now_ns <= states[-1]


def test_a_negative_clock_rate_is_refused_before_anything_is_published(session_bag):
    child = start_replay(session_bag.path, '--clock', '-1')
    out, err = child.communicate(timeout=60)
    assert child.returncode == 2, out + err
    assert 'clock rate must be finite and >= 0 Hz' in err and out == ''
