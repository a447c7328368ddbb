"""Latency the robot chain adds to the human force, over DDS between processes.

Without the robot, sim_human's force reaches mass_damper_sim in one hop. With it, the force goes
sim_human -> ``/iiwa/ee_wrench_applied`` -> iiwa_sim (tau = J^T F) -> ``/iiwa/joint_states`` ->
iiwa_admittance_bridge (least-squares wrench) -> ``/hvroc/human/wrench`` -> the sim. This script
starts iiwa_sim and the bridge as processes (as the runner does) plus a source process that plays
mass_damper_sim and sim_human at the session rate: per cycle a ``/hvroc/state`` (a 0.15 m, 0.5 Hz
sinusoid, so the bridge solves its IK as in a session) and, ``--state-lead-us`` later (default
200 us, about sim_human's hop and answer), the force, stamped with the CLOCK_MONOTONIC time just
before it is published. The stamp passes through the chain unchanged, so this process (the
sink, standing in for the sim) measures receive time minus stamp. With ``--state-lead-us 0``
the force arrives with the state and waits behind the bridge's IK (the worst case).

Baseline in the same run, interleaved half a period later: the source publishes the same
message type with the same QoS straight to the sink, one publisher -> subscriber hop between
processes. Added latency = robot path - direct hop (the direct hop is what the chain replaces).
Statistics are median and p99 (the VM stalls for tens of ms now and then; max is shown too).

The bridge's own callback times come from its report (wall clock and thread CPU time); the pure
cycle cost (wrench estimate + IK update, no ROS) is measured by bench/bench_bridge.py, run here.

Usage: .venv/bin/python bench/bench_bridge_latency.py [--cycles 1000] [--rate 100]
    [--command-on joint_states|state] [--robot iiwa14|panda] [--state-lead-us 200]
"""

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Own DDS domain, localhost only, set before rclpy is imported (children inherit it).
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')

import numpy as np
import rclpy
import yaml
from geometry_msgs.msg import WrenchStamped

from hvroc_ros import contract, graph
from hvroc_ros.robot.bridge_node import COMMAND_ON
from hvroc_ros.robot.model import ROBOT_CHOICES
from hvroc_ros.ros.messages import (
    HUMAN_WRENCH_TOPIC,
    STATE_TOPIC,
    STREAM_QOS,
    stamp_to_ns,
    state_message,
    wrench_message,
)
from hvroc_ros.ros.spin import make_executor, spin_until

APPLIED_TOPIC = contract.APPLIED_WRENCH.name
DIRECT_TOPIC = '/bench/direct_wrench'
WARM_UP = 100  # cycles not counted
AMPLITUDE = 0.15  # m
FREQUENCY = 0.5  # Hz
FORCE = 10.0  # N
STARTUP_S = 60.0
BENCH_DIR = Path(__file__).resolve().parent


def run_source(cycles: int, rate: float, lead_ns: int) -> None:
    """Child process: state + force on the robot path, then the direct message half a period on."""
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node('bench_source')
    executor = make_executor()
    executor.add_node(node)
    state_pub = node.create_publisher(JointState, STATE_TOPIC, STREAM_QOS)
    applied_pub = node.create_publisher(WrenchStamped, APPLIED_TOPIC, STREAM_QOS)
    direct_pub = node.create_publisher(WrenchStamped, DIRECT_TOPIC, STREAM_QOS)
    try:
        ready = spin_until(
            executor,
            lambda: all(
                pub.get_subscription_count() >= 1 for pub in (state_pub, applied_pub, direct_pub)
            ),
            timeout_s=STARTUP_S,
        )
        if not ready:
            raise SystemExit('source: the chain did not connect')
        spin_until(executor, lambda: False, timeout_s=0.5)  # let the last matches settle
        period_ns = round(1e9 / rate)
        deadline = time.monotonic_ns() + period_ns
        for k in range(WARM_UP + cycles):
            schedule = ((0, 'state'), (lead_ns, 'robot'), (period_ns // 2, 'direct'))
            for offset, publish in schedule:
                while (now := time.monotonic_ns()) < deadline + offset:
                    executor.spin_once(timeout_sec=(deadline + offset - now) / 1e9)
                if publish == 'state':
                    p = AMPLITUDE * np.sin(2 * np.pi * FREQUENCY * k / rate)
                    state_pub.publish(state_message(time.monotonic_ns(), p, 0.0, 0.0))
                elif publish == 'robot':
                    applied_pub.publish(wrench_message(time.monotonic_ns(), FORCE))
                else:
                    direct_pub.publish(wrench_message(time.monotonic_ns(), FORCE))
            deadline += period_ns
        spin_until(executor, lambda: False, timeout_s=0.5)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def start(command: list[str], log: Path) -> subprocess.Popen:
    with open(log, 'w') as stream:
        return subprocess.Popen(
            command, stdout=stream, stderr=subprocess.STDOUT, start_new_session=True
        )


def stop(proc: subprocess.Popen) -> int:
    """SIGINT, then SIGKILL after 10 s; by pid only."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def stats_us(latency_ns: list[int]) -> tuple[float, float, float]:
    us = np.asarray(latency_ns, dtype=float) / 1e3
    return float(np.median(us)), float(np.percentile(us, 99)), float(us.max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cycles', type=int, default=1000, help='timed cycles (default 1000)')
    parser.add_argument('--rate', type=float, default=100.0, help='cycles per s (default 100)')
    parser.add_argument('--command-on', choices=COMMAND_ON, default=COMMAND_ON[0])
    parser.add_argument('--robot', choices=ROBOT_CHOICES, default=ROBOT_CHOICES[0])
    parser.add_argument(
        '--state-lead-us',
        type=float,
        default=200.0,
        help='state published this long before the force (default 200 us)',
    )
    parser.add_argument(
        '--role', choices=('sink', 'source'), default='sink', help=argparse.SUPPRESS
    )
    args = parser.parse_args()
    if args.role == 'source':
        run_source(args.cycles, args.rate, round(args.state_lead_us * 1e3))
        return
    if not 0 <= args.state_lead_us < 0.5e6 / args.rate:
        parser.error('--state-lead-us must be in [0, half the period)')

    work = Path(tempfile.mkdtemp(prefix='bench_bridge_latency_'))
    report_file = work / 'bridge_report.json'
    params = work / 'params.yaml'
    params.write_text(
        yaml.safe_dump(
            {
                '/**': {'ros__parameters': {'robot': args.robot}},
                '/**/iiwa_sim': {'ros__parameters': {'min_subscribers': 1}},
                '/**/iiwa_admittance_bridge': {
                    'ros__parameters': {
                        'min_wrench_subscribers': 1,
                        'min_command_subscribers': 1,
                        'command_on': args.command_on,
                        'report_file': str(report_file),
                    }
                },
            }
        )
    )
    procs = {
        name: start(
            [
                sys.executable,
                '-m',
                graph.node(name).module,
                '--ros-args',
                '--params-file',
                str(params),
            ],
            work / f'{name}.log',
        )
        for name in ('iiwa_sim', 'iiwa_admittance_bridge')
    }

    rclpy.init()
    node = rclpy.create_node('bench_sink')
    executor = make_executor()
    executor.add_node(node)
    latency: dict[str, list[int]] = {'robot': [], 'direct': []}
    received = {'robot': 0, 'direct': 0}

    def receiver(path: str):
        def on_message(msg: WrenchStamped) -> None:
            now = time.monotonic_ns()
            received[path] += 1
            if received[path] > WARM_UP:
                latency[path].append(now - stamp_to_ns(msg.header.stamp))

        return on_message

    node.create_subscription(WrenchStamped, HUMAN_WRENCH_TOPIC, receiver('robot'), STREAM_QOS)
    node.create_subscription(WrenchStamped, DIRECT_TOPIC, receiver('direct'), STREAM_QOS)
    source = start(
        [
            sys.executable,
            __file__,
            '--role',
            'source',
            '--cycles',
            str(args.cycles),
            '--rate',
            str(args.rate),
            '--state-lead-us',
            str(args.state_lead_us),
        ],
        work / 'source.log',
    )
    expected = WARM_UP + args.cycles
    try:
        spin_until(
            executor,
            lambda: source.poll() is not None or min(received.values()) >= expected,
            timeout_s=STARTUP_S + 2 * expected / args.rate,
        )
        spin_until(executor, lambda: False, timeout_s=0.5)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        codes = {'source': stop(source)}
        codes.update({name: stop(proc) for name, proc in procs.items()})
    if min(received.values()) < expected:
        logs = {p.name: p.read_text()[-2000:] for p in work.glob('*.log')}
        raise SystemExit(
            f'incomplete: received {received} of {expected}; exit codes {codes}; '
            f'logs in {work}:\n{json.dumps(logs, indent=1)}'
        )

    robot, direct = stats_us(latency['robot']), stats_us(latency['direct'])
    load = ', '.join(f'{x:.2f}' for x in os.getloadavg())
    print(
        f'robot {args.robot}, command_on {args.command_on}, state {args.state_lead_us:.0f} us '
        f'before the force, {args.cycles} cycles at {args.rate:.0f} Hz after {WARM_UP} '
        'warm-up, executor '
        f'{type(make_executor()).__name__}, {os.cpu_count()} CPUs, load average {load}'
    )
    print(f'{"":52s} {"median":>8s} {"p99":>8s} {"max":>8s}   [us]')
    print(
        f'{"direct hop (baseline: publisher -> subscriber)":52s} '
        + ' '.join(f'{x:8.0f}' for x in direct)
    )
    print(
        f'{"robot path (ee_wrench_applied -> human/wrench)":52s} '
        + ' '.join(f'{x:8.0f}' for x in robot)
    )
    print(
        f'{"added by the robot chain (robot - direct)":52s} '
        f'{robot[0] - direct[0]:8.0f} {robot[1] - direct[1]:8.0f}'
    )
    print(
        f'ratio robot / direct: median {robot[0] / direct[0]:.1f}x, p99 '
        f'{robot[1] / direct[1]:.1f}x; received {received} (warm-up included); '
        f'period {1e6 / args.rate:.0f} us'
    )

    report = json.loads(report_file.read_text())
    shutil.rmtree(work)  # kept only when the run failed
    print(
        f'bridge report: {report["forces"]} forces, {report["refusals"]} refused, '
        f'{report["ik_failures"]} IK failures'
    )
    for name, what in (
        ('joint_state', 'joint state callback (wrench estimate + publish)'),
        ('state', 'state callback (IK update)'),
    ):
        times = report[f'{name}_callback']
        print(
            f'  {what:48s} median wall {times["wall"]["median_us"]:6.0f} us, cpu '
            f'{times["cpu"]["median_us"]:6.0f} us; p99 wall {times["wall"]["p99_us"]:6.0f} us'
        )
    cycle_cpu = sum(report[f'{n}_callback']['cpu']['median_us'] for n in ('joint_state', 'state'))
    print(
        f'  both callbacks per cycle: {cycle_cpu:.0f} us CPU at the median -> '
        f'{1e6 / cycle_cpu:.0f} cycles/s for one bridge process'
    )
    print('\npure bridge cycle (bench/bench_bridge.py, no ROS):', flush=True)
    subprocess.run(
        [
            sys.executable,
            str(BENCH_DIR / 'bench_bridge.py'),
            '--cycles',
            '3000',
            '--robot',
            args.robot,
        ],
        check=True,
    )


if __name__ == '__main__':
    main()
