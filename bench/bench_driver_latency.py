"""Latency the emulated driver path adds to the human force, against a direct hop, one session.

Runs one realtime emulated-driver session (``--robot-driver kuka_drivers --emulate-driver``) and
reads its bag, where the recorder's receive times put every topic on one clock:

- direct hop: ``/hvroc/state`` k received -> sim_human's answer for k (``/iiwa/ee_wrench_applied``,
  stamped k) received: one DDS hop to sim_human, its answer, one hop back, what the sim waits
  for on the direct path;
- emulated path, added to the direct hop: the applied force received -> the bridge's force
  received, the lag of their cross-correlation on a 0.1 ms grid (the emulator samples the
  held force each 5 ms cycle, then emulator -> bridge -> recorder), with the emulator's
  filter off (``--cutoff 0``) and on;
- input age: receive time - the driver's measurement stamp of the bridge's force.

Usage: .venv/bin/python bench/bench_driver_latency.py [--trials 8] [--cutoff 0 10]
"""

import argparse
import os
import random
import tempfile
from pathlib import Path

# Own DDS domain, localhost only, set before rclpy is imported (children inherit it).
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import numpy as np

from hvroc_ros import contract
from hvroc_ros.analysis.parity import ForceSeries, estimate_lag, read_parity
from hvroc_ros.io.bag import read_messages
from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec


def direct_hop_ms(bag: Path) -> np.ndarray:
    """Receive(applied answer of state k) - receive(state k) [ms], per state."""
    topics = (contract.STATE.name, contract.APPLIED_WRENCH.name)
    received: dict[str, dict[int, int]] = {topic: {} for topic in topics}
    for topic, when, msg in read_messages(bag, list(received)):
        stamp = msg.header.stamp.sec * contract.NS_PER_S + msg.header.stamp.nanosec
        received[topic].setdefault(stamp, when)
    states, answers = received[contract.STATE.name], received[contract.APPLIED_WRENCH.name]
    return np.array([(answers[k] - states[k]) * 1e-6 for k in states if k in answers])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--trials', type=int, default=8)
    parser.add_argument('--cutoff', type=float, nargs='+', default=[0.0, 10.0])
    args = parser.parse_args()
    for cutoff in args.cutoff:
        with tempfile.TemporaryDirectory() as root:
            result = run_session(SessionSpec(
                'P01', 'human', Path(root), trials=args.trials, lockstep=False,
                robot_driver='kuka_drivers', emulate_driver=True, timeout_s=300,
                overrides={'driver_emulator': {'torque_cutoff_frequency': cutoff,
                                               'torque_noise_std': 0.0}},
            ))
            print(result.summary)
            hop = direct_hop_ms(result.bag)
            recording = read_parity(result.bag)
            # Both at their receive times here: the whole path as the recorder sees it.
            published = recording.published
            when = published.time_ns + published.age_ns
            order = np.argsort(when, kind='stable')
            received = ForceSeries(when[order], published.force[order], published.age_ns[order])
            start = int(max(recording.applied.time_ns[0], received.time_ns[0]))
            stop = int(min(recording.applied.time_ns[-1], received.time_ns[-1]))
            lag = estimate_lag(recording.applied, received, start, stop, max_lag_s=0.05,
                               grid_s=1e-4)
            age = published.age_ns * 1e-6
            print(f'cutoff {cutoff:g} Hz: direct hop median {np.median(hop):.2f} ms, p99 '
                  f'{np.percentile(hop, 99):.2f} ms; the emulated path adds {1e3 * lag:.1f} ms '
                  f'(applied -> bridge force, cross-correlation); input '
                  f'age median {np.median(age):.2f} ms, p99 {np.percentile(age, 99):.2f} ms')


if __name__ == '__main__':
    main()
