"""Throughput of BagWriter for the study's topic mix, against plain file writes of the same bytes.

A stress mix of the study's topics, its states, wrenches and commands at 1 kHz (ten times the
study's rate; rates per second of recording): /hvroc/state JointState (1 joint) 1 kHz,
/iiwa/joint_states JointState (7 joints) 1 kHz, /hvroc/human/wrench and /hvroc/automation/wrench
WrenchStamped 1 kHz each, /iiwa/forward_position_controller/commands Float64MultiArray (7) 1 kHz,
/hvroc/task/target PointStamped 100 Hz, /hvroc/task/events String (JSON) 2 Hz: 5102 messages/s.
Messages are serialised once with rclpy beforehand (a raw subscription hands over bytes), so only
the io layer is timed: open, add_connection, write every message, close (summary, fsync).

Variants: the default writer (zstd chunks, closed by size, because the bench writes much faster
than real time), the same with an explicit flush + fsync every 0.5 s of simulated data (the chunk
cadence of a real recording), and uncompressed chunks. Baseline in the same run: ``open()`` +
``write()`` of the same byte strings to a plain file, then ``close()``. Best of ``--repeat`` runs.

Usage: .venv/bin/python bench/bench_recorder_io.py [--seconds 30] [--repeat 3]
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from hvroc_ros.io.bag import BagWriter
from hvroc_ros.io.qos import qos_from_rclpy

T0 = 1_700_000_000_000_000_000  # ns
POOL = 100  # distinct messages per topic


def joint_state(i, joints):
    msg = JointState(name=[f'iiwa_joint_{k + 1}' for k in range(joints)])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(T0 + i * 1_000_000, 10**9)
    msg.position = [0.001 * i + 0.1 * k for k in range(joints)]
    msg.velocity = [0.01 * k - 0.002 * i for k in range(joints)]
    msg.effort = [1.5 * k + 1e-3 * i for k in range(joints)]
    return msg


def wrench(i):
    msg = WrenchStamped()
    msg.header.frame_id = 'flange'
    msg.wrench.force.x = 5.0 + 1e-3 * i
    msg.wrench.force.z = -9.81
    msg.wrench.torque.y = 0.1 * (i % 7)
    return msg


def target(i):
    msg = PointStamped()
    msg.header.frame_id = 'task'
    msg.point.x = 0.24 * (i % 2)
    return msg


def command(i):
    return Float64MultiArray(data=[0.001 * i + 0.1 * k for k in range(7)])


def event(i):
    return String(data=json.dumps({'event': 'target_shown', 'trial': i, 'target': 0.24}))


# topic, type, rate [Hz], factory
MIX = [
    ('/hvroc/state', 'sensor_msgs/msg/JointState', 1000, lambda i: joint_state(i, 1)),
    ('/iiwa/joint_states', 'sensor_msgs/msg/JointState', 1000, lambda i: joint_state(i, 7)),
    ('/hvroc/human/wrench', 'geometry_msgs/msg/WrenchStamped', 1000, wrench),
    ('/hvroc/automation/wrench', 'geometry_msgs/msg/WrenchStamped', 1000, wrench),
    (
        '/iiwa/forward_position_controller/commands',
        'std_msgs/msg/Float64MultiArray',
        1000,
        command,
    ),
    ('/hvroc/task/target', 'geometry_msgs/msg/PointStamped', 100, target),
    ('/hvroc/task/events', 'std_msgs/msg/String', 2, event),
]


def build_stream(seconds):
    """Return [(topic, t_ns, bytes)] in time order for `seconds` of simulated recording."""
    pools = {topic: [serialize_message(make(i)) for i in range(POOL)] for topic, _, _, make in MIX}
    stream = []
    for ms in range(int(seconds * 1000)):
        for topic, _, rate, _ in MIX:
            every = 1000 // rate
            if ms % every == 0:
                stream.append((topic, T0 + ms * 1_000_000, pools[topic][(ms // every) % POOL]))
    return stream


def run_writer(path, stream, *, compression, flush_every):
    qos = [qos_from_rclpy(qos_profile_sensor_data)]
    start = time.perf_counter()
    with BagWriter(path, compression=compression) as bag:
        for topic, msgtype, _, _ in MIX:
            bag.add_connection(topic, msgtype, offered_qos=qos)
        for k, (topic, t, data) in enumerate(stream):
            bag.write(topic, t, data)
            if flush_every and k % flush_every == flush_every - 1:
                bag.flush()
    return time.perf_counter() - start, (path / f'{path.name}_0.mcap').stat().st_size


def run_baseline(path, stream):
    start = time.perf_counter()
    with open(path, 'wb') as out:
        for _, _, data in stream:
            out.write(data)
    return time.perf_counter() - start, path.stat().st_size


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=30.0, help='simulated recording [s]')
    parser.add_argument('--repeat', type=int, default=3, help='runs per variant (best counts)')
    args = parser.parse_args()

    stream = build_stream(args.seconds)
    per_second = len(stream) / args.seconds
    flush_every = round(per_second * 0.5)  # messages in 0.5 s of recording
    payload = sum(len(d) for _, _, d in stream)
    print(f'{len(stream)} messages ({per_second:.0f}/s of recording), {payload / 1e6:.1f} MB CDR')

    variants = {
        'BagWriter zstd (default)': dict(compression='zstd', flush_every=0),
        'BagWriter zstd, flush+fsync every 0.5 s of data': dict(
            compression='zstd', flush_every=flush_every
        ),
        'BagWriter no compression': dict(compression='none', flush_every=0),
    }
    best = {name: (float('inf'), 0) for name in ['baseline open().write()', *variants]}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeat):
            for k, (name, options) in enumerate(variants.items()):
                result = run_writer(Path(tmp, f'bag{rep}_{k}'), stream, **options)
                best[name] = min(best[name], result)
            result = run_baseline(Path(tmp, f'plain{rep}.bin'), stream)
            best['baseline open().write()'] = min(best['baseline open().write()'], result)

    base_rate = len(stream) / best['baseline open().write()'][0]
    print(f'{"variant":50s} {"msg/s":>10s} {"MB/s":>7s} {"file MB":>8s} {"base/this":>9s} '
          f'{"x needed":>8s}')  # fmt: skip
    for name, (seconds, size) in best.items():
        rate = len(stream) / seconds
        print(
            f'{name:50s} {rate:10.0f} {payload / seconds / 1e6:7.1f} {size / 1e6:8.2f} '
            f'{base_rate / rate:9.1f} {rate / per_second:8.1f}'
        )
    print('base/this: baseline throughput / this throughput (slowdown); '
          'x needed: throughput / the 5102 msg/s this mix produces')  # fmt: skip


if __name__ == '__main__':
    main()
