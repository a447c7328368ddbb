"""iiwa_sim and iiwa_admittance_bridge in the loop, one process each (as the runner starts them).

The test process plays mass_damper_sim and sim_human in lockstep: for each step k it publishes
``/hvroc/state`` (p_k of a minimum-jerk 0.24 m reach in 1 s at 100 Hz, after 0.5 s at the start)
and the human's force on ``/iiwa/ee_wrench_applied`` (stamp k, force.x, frame world, exactly what
sim_human publishes), and waits for ``/hvroc/human/wrench`` stamped k before the next step. From
the recorded ``/iiwa/joint_states`` it computes the flange pose with Pinocchio itself.
The arm starts at s = 0 and first moves, velocity limited, to p_0 = -0.12 m; tracking is judged
on the reach that follows.

Asserted: the forces pass unchanged (1e-6 N, over DDS) with every stamp preserved; the flange at
joint state k sits where the command it executed put it (1e-8 m, rad), which in the default
``command_on: joint_states`` is p_(k-1), one step behind the mass (``pytest -s`` prints the
achieved figures).
"""

import json

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hvroc_ros import contract
from hvroc_ros.robot.model import load_robot
from hvroc_ros.robot.tracking import horizontal_task_axis
from hvroc_ros.ros.messages import (
    HUMAN_WRENCH_TOPIC,
    STATE_TOPIC,
    STREAM_QOS,
    read_wrench,
    stamp_to_ns,
    state_message,
    wrench_message,
)
from hvroc_ros.ros.spin import make_executor, matched, spin_until
from test.robot.nodes.conftest import NodeProcesses

pytestmark = [pytest.mark.ros, pytest.mark.slow]
JOINT_STATES = contract.JOINT_STATES.name
COMMANDS = contract.JOINT_COMMANDS.name
APPLIED = contract.APPLIED_WRENCH.name
DT_NS = 10_000_000
EPOCH_NS = 100 * 1_000_000_000  # stamp of the first step; handshake steps come before it
SETTLE_STEPS = 50  # at p_0 first: the arm moves from s = 0 to -0.12 m (a session's start delay)
REACH_STEPS = 101
STARTUP_S = 40.0
STEP_TIMEOUT_S = 5.0
FORCE_TOL = 1e-6  # N, over DDS
POSE_TOL = 1e-8  # m, rad


def reach_profile() -> tuple[np.ndarray, np.ndarray]:
    """p [m] and the human's force [N] at every step."""
    tau = np.linspace(0.0, 1.0, REACH_STEPS)
    p = -0.12 + 0.24 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    p = np.r_[np.full(SETTLE_STEPS, p[0]), p]
    k = np.arange(p.size)
    f = np.where(k < SETTLE_STEPS, 0.0, 40.0 * np.sin(2 * np.pi * (k - SETTLE_STEPS) / 100))
    return p, f + 0.5  # never exactly 0 N, so a refused estimate would show


class LoopProbe(Node):
    """Stands in for mass_damper_sim and sim_human; records the robot topics."""

    def __init__(self) -> None:
        super().__init__('test_loop_probe')
        self.forces: dict[int, float] = {}
        self.joint_states: list[JointState] = []
        self.commands: list[np.ndarray] = []
        self.state_pub = self.create_publisher(JointState, STATE_TOPIC, STREAM_QOS)
        self.applied_pub = self.create_publisher(WrenchStamped, APPLIED, STREAM_QOS)
        self.subs = [
            self.create_subscription(
                WrenchStamped, HUMAN_WRENCH_TOPIC, self._on_force, STREAM_QOS
            ),
            self.create_subscription(
                JointState, JOINT_STATES, self.joint_states.append, STREAM_QOS
            ),
            self.create_subscription(
                Float64MultiArray,
                COMMANDS,
                lambda m: self.commands.append(np.array(m.data)),
                STREAM_QOS,
            ),
        ]

    def _on_force(self, msg: WrenchStamped) -> None:
        stamp, force = read_wrench(msg)
        assert msg.header.frame_id == 'world'
        self.forces[stamp] = force

    def ready(self) -> bool:
        return matched([(self.state_pub, 1), (self.applied_pub, 1)], self.subs)


def run_loop(processes, tmp_path, *, robot: str, command_on: str) -> dict:
    report = processes.directory / 'bridge_report.json'
    shared = {'robot': robot, 'startup_timeout': STARTUP_S}
    processes.start('iiwa_sim', {'/**': shared, '/**/iiwa_sim': {'min_subscribers': 2}})
    processes.start(
        'iiwa_admittance_bridge',
        {
            '/**': shared,
            '/**/iiwa_admittance_bridge': {
                'min_wrench_subscribers': 1,
                'min_command_subscribers': 2,
                'command_on': command_on,
                'report_file': str(report),
            },
        },
    )
    p, f = reach_profile()
    rclpy.init()
    probe = LoopProbe()
    executor = make_executor()
    executor.add_node(probe)
    try:
        assert spin_until(executor, probe.ready, timeout_s=STARTUP_S), processes.log(
            'iiwa_sim'
        ) + processes.log('iiwa_admittance_bridge')
        warm_ups = handshake(probe, executor)
        for k in range(p.size):
            stamp = EPOCH_NS + k * DT_NS
            probe.state_pub.publish(state_message(stamp, p[k], 0.0, 0.0))
            probe.applied_pub.publish(wrench_message(stamp, f[k]))
            assert spin_until(
                executor, lambda s=stamp: s in probe.forces, timeout_s=STEP_TIMEOUT_S, poll_s=0.01
            ), f'no force for step {k}'
        spin_until(executor, lambda: False, timeout_s=0.2, poll_s=0.02)
    finally:
        executor.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown()
    codes = processes.stop()
    assert codes == {'iiwa_sim': 0, 'iiwa_admittance_bridge': 0}, codes
    return {
        'p': p,
        'f': f,
        'probe': probe,
        'report': json.loads(report.read_text()),
        'warm_ups': warm_ups,
    }


def handshake(probe: LoopProbe, executor) -> int:
    """Send s = 0 steps stamped before the run until one is answered; forget them.

    On a loaded machine a node may match the probe's publishers later than the probe matches
    its subscriptions (discovery is not symmetric), and a message sent in between is lost.
    """
    for attempt in range(1, int(STARTUP_S) + 1):
        stamp = attempt * 1_000_000  # 1 ms apart, all before EPOCH_NS
        probe.state_pub.publish(state_message(stamp, 0.0, 0.0, 0.0))
        probe.applied_pub.publish(wrench_message(stamp, 0.0))
        if spin_until(executor, lambda: bool(probe.forces), timeout_s=1.0, poll_s=0.01):
            spin_until(executor, lambda: False, timeout_s=0.2, poll_s=0.02)
            probe.forces.clear()
            probe.joint_states.clear()
            probe.commands.clear()
            return attempt
    raise AssertionError('the robot chain never answered')


def flange_along_axis(robot_name: str, joint_states: list[JointState]) -> dict:
    """Flange pose of each recorded joint state, computed here with Pinocchio."""
    robot = load_robot(robot_name)
    data = robot.create_data()
    axis = horizontal_task_axis(robot, data)
    s, across, angle = [], [], []
    for msg in joint_states:
        assert list(msg.name) == list(robot.joint_names)
        pin.forwardKinematics(robot.model, data, np.array(msg.position))
        placement = pin.updateFramePlacement(robot.model, data, robot.ee_frame_id)
        offset = placement.translation - axis.origin
        along = offset @ axis.direction
        s.append(along)
        across.append(np.linalg.norm(offset - along * axis.direction))
        angle.append(np.linalg.norm(pin.log3(axis.rotation @ placement.rotation.T)))
    return {'s': np.array(s), 'across': np.array(across), 'angle': np.array(angle)}


def check_forces_and_stamps(run: dict) -> None:
    probe, f = run['probe'], run['f']
    stamps = [EPOCH_NS + k * DT_NS for k in range(f.size)]
    assert sorted(probe.forces) == stamps
    errors = np.array([probe.forces[s] for s in stamps]) - f
    assert np.abs(errors).max() < FORCE_TOL
    assert [stamp_to_ns(m.header.stamp) for m in probe.joint_states] == stamps
    report = run['report']
    assert report['forces'] == f.size + run['warm_ups']
    assert (report['refusals'], report['ik_failures'], report['errors']) == (0, 0, 0)
    assert report['stale_targets'] == 0
    times = {name: report[f'{name}_callback'] for name in ('joint_state', 'state')}
    print(
        f'\nforce recovery over DDS: max |error| {np.abs(errors).max():.2e} N over '
        f'{f.size} steps; bridge callbacks (median wall / cpu): '
        + ', '.join(
            f'{name} {t["wall"]["median_us"]:.0f} / {t["cpu"]["median_us"]:.0f} us'
            for name, t in times.items()
        )
    )


def summary(label: str, error: np.ndarray) -> str:
    return f'{label} max {np.abs(error).max():.2e}, rms {np.sqrt(np.mean(error**2)):.2e}'


def test_the_chain_passes_the_force_unchanged_and_tracks_the_mass(processes, tmp_path):
    run = run_loop(processes, tmp_path, robot='iiwa14', command_on='joint_states')
    check_forces_and_stamps(run)
    p, probe = run['p'], run['probe']
    assert len(probe.commands) == p.size  # one command per joint state
    pose = flange_along_axis('iiwa14', probe.joint_states)
    # Joint state k shows the flange where command k-1 (for p_(k-1)) put it: compare there,
    # from the first step after the settling at p_0 (the arm needs ~14 steps to get there).
    executed = np.r_[0.0, p[:-1]]
    reach = slice(SETTLE_STEPS, None)
    along = (pose['s'] - executed)[reach]
    lag = (pose['s'] - p)[reach]
    print(
        f'iiwa14, command_on joint_states, {p.size - SETTLE_STEPS} reach steps: '
        f'{summary("along vs the executed command [m]", along)}; '
        f'{summary("across [m]", pose["across"][reach])}; '
        f'{summary("orientation [rad]", pose["angle"][reach])}; '
        f'{summary("behind the mass p_k [m]", lag)}'
    )
    assert np.abs(along).max() < POSE_TOL
    assert pose['across'][reach].max() < POSE_TOL
    assert pose['angle'][reach].max() < POSE_TOL
    print(
        f'  start: the velocity-limited move from s = 0 to p_0 = {p[0]} m left the axis by '
        f'up to {pose["across"][:SETTLE_STEPS].max() * 1e3:.1f} mm and '
        f'{pose["angle"][:SETTLE_STEPS].max():.3f} rad (joints saturate one by one)'
    )
    np.testing.assert_allclose(lag, (executed - p)[reach], rtol=0, atol=POSE_TOL)
    assert np.abs(lag).max() < 0.0046  # one step of the 0.45 m/s peak speed
    tracking = run['report']['tracking']  # the bridge's own bookkeeping, from the start
    assert tracking['count'] == p.size + run['warm_ups']
    assert tracking['orthogonal_max'] == pytest.approx(pose['across'].max(), abs=POSE_TOL)


def test_commands_on_each_state_with_the_panda(processes, tmp_path):
    """Same code, another arm; the command races sim_human's force, so lag is 0 or 1 step."""
    run = run_loop(processes, tmp_path, robot='panda', command_on='state')
    check_forces_and_stamps(run)
    p, probe = run['p'], run['probe']
    assert len(probe.commands) == p.size  # one command per state
    pose = flange_along_axis('panda', probe.joint_states)
    reach = slice(SETTLE_STEPS, None)
    now = np.abs(pose['s'] - p)[reach]
    before = np.abs(pose['s'] - np.r_[0.0, p[:-1]])[reach]
    error = np.minimum(now, before)
    print(
        f'panda, command_on state: joint state at p_k in {np.sum(now < POSE_TOL)}, at '
        f'p_(k-1) in {np.sum((before < POSE_TOL) & (now >= POSE_TOL))} of '
        f'{now.size} steps; {summary("along vs the nearer [m]", error)}; '
        f'{summary("across [m]", pose["across"][reach])}; '
        f'{summary("orientation [rad]", pose["angle"][reach])}'
    )
    assert error.max() < POSE_TOL
    assert pose['across'][reach].max() < POSE_TOL
    assert pose['angle'][reach].max() < POSE_TOL


def test_the_chain_is_reproducible_bit_for_bit(processes, tmp_path):
    """command_on joint_states: two runs record the same joint states and forces, bit for bit."""
    runs = [run_loop(processes, tmp_path, robot='iiwa14', command_on='joint_states')]
    (tmp_path / 'second').mkdir()
    second = NodeProcesses(tmp_path / 'second')
    try:
        runs.append(run_loop(second, tmp_path, robot='iiwa14', command_on='joint_states'))
    finally:
        second.stop()
    first, again = (
        [(list(m.position), list(m.effort)) for m in run['probe'].joint_states] for run in runs
    )
    assert first == again
    assert runs[0]['probe'].forces == runs[1]['probe'].forces
