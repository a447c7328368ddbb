"""Time one admittance-bridge cycle: wrench estimate + one warm-started IK update.

The bridge runs this at up to 1 kHz: estimate the flange wrench from the external joint torques at
the measured q, then move the IK solution from the previous cycle to the mass's new position s.
Here s follows a fixed sinusoid (amplitude 0.15 m, 0.5 Hz, so up to 0.47 m/s = 0.47 mm per 1 ms
cycle) and the torques come from a fixed wrench plus 0.5 Nm noise with a fixed seed.

Baseline in the same run, interleaved cycle by cycle with the bridge so that both see the same
machine load: the least a wrench estimate needs, a bare ``pinocchio.computeJointJacobians`` +
``getFrameJacobian`` + ``np.linalg.lstsq``.

Usage: .venv/bin/python bench/bench_bridge.py [--cycles 5000] [--robot iiwa14|panda]
"""

import argparse
import os
import time

import numpy as np
import pinocchio as pin

from hvroc_ros.robot.model import ROBOT_CHOICES, load_robot
from hvroc_ros.robot.tracking import horizontal_task_axis, track_axis
from hvroc_ros.robot.wrench import estimate_wrench, joint_torques_from_wrench

PERIOD = 1e-3  # s, the 1 kHz target
AMPLITUDE = 0.15  # m
FREQUENCY = 0.5  # Hz
WRENCH = np.array([5.0, -3.0, 10.0, 0.2, 0.0, -0.1])  # N, Nm
TORQUE_NOISE = 0.5  # Nm
WARM_UP = 200
SEED = 12345


def stats(samples_ns):
    us = np.asarray(samples_ns) / 1e3
    return np.median(us), np.percentile(us, 99), us.max()


def time_interleaved(functions, n):
    """Call each function once per cycle, in turn, so that load bursts hit all of them alike."""
    samples = np.empty((len(functions), n))
    for i in range(n):
        for k, function in enumerate(functions):
            start = time.perf_counter_ns()
            function(i)
            samples[k, i] = time.perf_counter_ns() - start
    return samples


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cycles', type=int, default=5000, help='timed cycles (default 5000)')
    parser.add_argument('--robot', choices=ROBOT_CHOICES, default=ROBOT_CHOICES[0])
    args = parser.parse_args()

    robot = load_robot(args.robot)
    data = robot.create_data()
    axis = horizontal_task_axis(robot, data)
    rng = np.random.default_rng(SEED)
    n = WARM_UP + args.cycles
    s_path = AMPLITUDE * np.sin(2 * np.pi * FREQUENCY * PERIOD * np.arange(1, n + 1))
    tau_path = np.array(
        [
            joint_torques_from_wrench(
                robot, data, robot.q_start, WRENCH, noise_std=TORQUE_NOISE, rng=rng
            )
            for _ in range(n)
        ]
    )

    state = {'q': robot.q_start.copy()}
    iterations = np.empty(n, dtype=int)
    valid = np.empty(n, dtype=bool)

    def bridge_cycle(i):
        estimate = estimate_wrench(robot, data, state['q'], tau_path[i])
        result = track_axis(robot, data, state['q'], axis, s_path[i])
        state['q'] = result.q
        iterations[i] = result.iterations
        valid[i] = estimate.valid and result.converged

    def wrench_only(i):
        estimate_wrench(robot, data, robot.q_start, tau_path[i])

    def baseline(i):
        pin.computeJointJacobians(robot.model, data, robot.q_start)
        jacobian = pin.getFrameJacobian(
            robot.model, data, robot.ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        np.linalg.lstsq(jacobian.T, tau_path[i], rcond=None)

    names = (
        'baseline (computeJointJacobians + lstsq)',
        'wrench estimate only',
        'bridge cycle (wrench + IK update)',
    )
    samples = time_interleaved((baseline, wrench_only, bridge_cycle), n)[:, WARM_UP:]
    results = {name: stats(row) for name, row in zip(names, samples, strict=True)}

    load = ', '.join(f'{x:.2f}' for x in os.getloadavg())
    print(
        f'robot {robot.name}, {args.cycles} cycles after {WARM_UP} warm-up, '
        f'numpy {np.__version__}, pinocchio {pin.__version__}'
    )
    print(f'{os.cpu_count()} CPUs, load average {load} (a loaded machine inflates p99 and max)')
    print(f'{"":42s} {"median":>9s} {"p99":>9s} {"max":>9s}   [us]')
    for name, (median, p99, largest) in results.items():
        print(f'{name:42s} {median:9.1f} {p99:9.1f} {largest:9.1f}')
    median, p99, _ = results[names[2]]
    base_median, base_p99, _ = results[names[0]]
    budget = PERIOD * 1e6  # us
    misses = int(np.sum(samples[2] / 1e3 > budget))
    steps = iterations[WARM_UP:]
    print(
        f'ratio bridge / baseline: median {median / base_median:.1f}x, p99 {p99 / base_p99:.1f}x'
    )
    print(
        f'IK Newton steps per cycle: median {np.median(steps):.0f}, max {steps.max()}; '
        f'all cycles valid and converged: {bool(valid[WARM_UP:].all())}'
    )
    print(
        f'achievable rate: {1e6 / median:.0f} Hz at the median, {1e6 / p99:.0f} Hz at p99; '
        f'cycles over {budget:.0f} us: {misses} of {args.cycles} '
        f'({100 * misses / args.cycles:.2f} %)'
    )
    feasible = p99 < 0.5 * budget
    print(
        f'1 kHz: {"feasible" if feasible else "NOT feasible"} for the computation '
        f'(p99 {p99:.0f} us = {100 * p99 / budget:.0f} % of the {budget:.0f} us period; '
        'criterion p99 < 50 %). Not included: rclpy timer jitter and message handling.'
    )


if __name__ == '__main__':
    main()
