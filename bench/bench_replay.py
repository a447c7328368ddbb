"""Timing of ``hvroc replay`` against a bare timing loop over the same deadlines, in one run.

Bags (written with BagWriter into a temp dir, chunks closed every 0.5 s of bag time as a real
recording does):

- ``test``: the test bag: /hvroc/state JointState 100 Hz + /hvroc/automation/wrench 100 Hz
  (best effort) + 4 String events, 2 s.
- ``1khz``: /hvroc/state, /hvroc/human/wrench, /hvroc/automation/wrench at 1 kHz each + events
  at 2 Hz, 3 s (3006 messages).

Per bag and rate, three child processes, each from a cold start:

- ``bare``: ``wait_until`` over the precomputed deadlines (no ROS, no bag reading);
- ``read``: the same loop fed by ``BagSource.messages`` (bag reading, no ROS);
- ``replay``: ``python -m hvroc_ros replay`` with this process subscribed to
  /hvroc/state (publisher-side lateness from its summary line, plus receive intervals here).

Lateness = time the loop reached the deadline minus the deadline. Receive intervals (from the
middleware's reception timestamps) are compared with the recorded ones divided by R (median ratio
of single and of 10-message intervals; share within +-(3 ms + 10 %)).

Usage: .venv/bin/python bench/bench_replay.py [--rates 1 4] [--bags test 1khz]
"""

import argparse
import itertools
import json
import os
import random
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(101, 200)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000  # ns
MS = 1_000_000
STATE = '/hvroc/state'


def write_bag(path, kind):
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from hvroc_ros.io.bag import BagWriter

    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    if kind == 'test':
        period, seconds, wrenches = 10 * MS, 2.0, ['/hvroc/automation/wrench']
    else:
        period, seconds = MS, 3.0
        wrenches = ['/hvroc/human/wrench', '/hvroc/automation/wrench']
    n = round(seconds * 1e9 / period)
    with BagWriter(path, fsync=False, flush_interval=3600) as bag:
        bag.add_connection(STATE, 'sensor_msgs/msg/JointState', offered_qos=[reliable])
        bag.add_connection('/hvroc/task/events', 'std_msgs/msg/String', offered_qos=[reliable])
        for topic in wrenches:
            bag.add_connection(
                topic, 'geometry_msgs/msg/WrenchStamped', offered_qos=[qos_profile_sensor_data]
            )
        next_flush = T0 + 500 * MS
        for i in range(n):
            t = T0 + i * period
            if t >= next_flush:
                bag.flush()  # the chunk cadence of a live recording
                next_flush += 500 * MS
            state = JointState(name=['x'], position=[1e-3 * i], velocity=[0.1], effort=[0.0])
            bag.write(STATE, t, serialize_message(state))
            if i % round(500 * MS / period) == 0:
                bag.write('/hvroc/task/events', t + 1, serialize_message(String(data=f'{i}')))
            for k, topic in enumerate(wrenches):
                wrench = WrenchStamped()
                wrench.wrench.force.x = float(i)
                bag.write(topic, t + (k + 1) * period // 4, serialize_message(wrench))


def child(mode, bag, rate):
    """A ROS-free loop: ``bare`` over the deadlines, ``read`` fed by the bag reader."""
    from hvroc_ros.replay import BagSource, LateStats, Schedule, timeline, wait_until

    source = BagSource(bag)
    schedule = Schedule.for_bag(source.start_ns, rate)
    items = list(source.messages()) if mode == 'bare' else None
    with source.open() as opened:
        read = (lambda: items) if mode == 'bare' else (lambda: opened.messages())
        messages = timeline(read, schedule)
        lateness = []
        upcoming = next(messages, None)
        start = time.monotonic_ns()
        while upcoming is not None:
            due = upcoming[0]
            upcoming = next(messages, None)
            deadline = start + due
            lateness.append(wait_until(deadline) - deadline)
    print(json.dumps(LateStats.from_lateness(lateness).__dict__))


def run_child(mode, bag, rate):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    out = subprocess.run(
        [sys.executable, __file__, '--child', mode, str(bag), str(rate)],
        capture_output=True, text=True, env=env, check=True,
    ).stdout
    return json.loads(out)


def run_replay(bag, rate):
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bench_replay_rx', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stamps = []
    node.create_subscription(
        JointState, STATE, lambda _, info: stamps.append(info['received_timestamp']),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
    )
    node.create_subscription(
        String, '/hvroc/task/events', lambda _: None,
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
    )
    for topic in ('/hvroc/human/wrench', '/hvroc/automation/wrench'):
        node.create_subscription(
            WrenchStamped, topic, lambda _: None,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True,
        )
    env = dict(os.environ, PYTHONPATH=str(REPO))
    child_process = subprocess.Popen(
        [sys.executable, '-m', 'hvroc_ros', 'replay', str(bag), '--rate', str(rate),
         '--delay', '10'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    try:
        while child_process.poll() is None:
            executor.spin_once(timeout_sec=0.002)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.002)
        out, err = child_process.communicate()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    match = re.search(
        r'late > 1 ms: (\d+) of (\d+), median ([\d.]+) ms, p99 ([\d.]+) ms, max ([\d.]+) ms', out
    )
    if not match:
        raise RuntimeError(out + err)
    late, count, median, p99, worst = match.groups()
    return {
        'count': int(count), 'late': int(late), 'median_ns': float(median) * MS,
        'p99_ns': float(p99) * MS, 'max_ns': float(worst) * MS,
    }, stamps, out.strip()


def receive_figures(bag, stamps, rate):
    from hvroc_ros.replay import BagSource

    recorded = [t for _, t, _ in BagSource(bag, topics=[STATE]).messages()]
    expected = [(b - a) / rate / MS for a, b in itertools.pairwise(recorded)]
    actual = [(b - a) / MS for a, b in itertools.pairwise(stamps)]
    if len(actual) != len(expected):
        return f'received {len(stamps)} of {len(recorded)}'
    ratio = statistics.median(a / e for a, e in zip(actual, expected, strict=True))
    ratio_10 = statistics.median(
        (stamps[i + 10] - stamps[i]) / ((recorded[i + 10] - recorded[i]) / rate)
        for i in range(len(stamps) - 10)
    )
    within = sum(abs(a - e) <= 3 + 0.1 * e for a, e in zip(actual, expected, strict=True))
    errors = sorted(abs(a - e) for a, e in zip(actual, expected, strict=True))
    return (
        f'received {len(stamps)}/{len(recorded)}, median interval ratio {ratio:.4f} '
        f'(10-message {ratio_10:.4f}), '
        f'{100 * within / len(expected):.1f} % within 3 ms + 10 %, interval error p90 '
        f'{errors[int(0.9 * len(errors))]:.3f} ms, max {errors[-1]:.2f} ms'
    )


def fmt(stats):
    return (
        f'late>1ms {stats["late"]:4d}/{stats["count"]:<5d} median {stats["median_ns"] / MS:6.3f} '
        f'p99 {stats["p99_ns"] / MS:6.3f} max {stats["max_ns"] / MS:7.3f} ms'
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[1.0, 4.0])
    parser.add_argument('--bags', nargs='+', default=['test', '1khz'], choices=['test', '1khz'])
    parser.add_argument('--child', nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        mode, bag, rate = args.child
        child(mode, bag, float(rate))
        return
    with tempfile.TemporaryDirectory() as tmp:
        for kind in args.bags:
            bag = Path(tmp) / kind
            write_bag(bag, kind)
            for rate in args.rates:
                print(f'== bag {kind}, R = {rate:g}')
                print(f'  bare loop   {fmt(run_child("bare", bag, rate))}')
                print(f'  + reading   {fmt(run_child("read", bag, rate))}')
                stats, stamps, _ = run_replay(bag, rate)
                print(f'  replay      {fmt(stats)}')
                print(f'  receiver    {receive_figures(bag, stamps, rate)}')


if __name__ == '__main__':
    main()
