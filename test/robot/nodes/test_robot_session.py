"""A lockstep session graph with the robot in the loop equals the same session without it.

The session nodes (task_scheduler, hvroc_automation, sim_human, mass_damper_sim) and the robot
nodes run one process each, with the parameters the runner would set for a robot session
(sim_human's ``wrench_topic`` = ``/iiwa/ee_wrench_applied``, one more ``/hvroc/state``
subscriber for the mass sim). The same seeded session without the robot is the reference: the
states and human forces must agree to 1e-9, i.e. the bridge passes the participant's force with
no added step of delay and no distortion. No recorder here (it is the runner's); this process
records ``/hvroc/state`` and ``/hvroc/human/wrench`` itself.
"""

import json

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from hvroc_ros import contract
from hvroc_ros.ros.messages import (
    HUMAN_WRENCH_TOPIC,
    PROGRESS_TOPIC,
    STATE_TOPIC,
    STREAM_QOS,
    progress_message,
    read_state,
    read_wrench,
)
from hvroc_ros.ros.spin import make_executor, spin_until
from test.robot.nodes.conftest import NodeProcesses

pytestmark = [pytest.mark.ros, pytest.mark.slow]
TRIALS = 4
SESSION_TIMEOUT_S = 60.0
TOLERANCE = 1e-9  # m, m/s, N
PROBE = 'test_session_probe'


class SessionProbe(Node):
    """Records the states and human forces; a lockstep follower, as the recorder is.

    Without the progress reports the sim would not wait for it, and on a loaded machine the
    state stream's history could drop states it had not taken yet.
    """

    def __init__(self) -> None:
        super().__init__(PROBE)
        self.states: dict[int, tuple[float, float, float]] = {}
        self.forces: dict[int, float] = {}
        self.progress_pub = self.create_publisher(Header, PROGRESS_TOPIC, STREAM_QOS)
        self.create_subscription(JointState, STATE_TOPIC, self._on_state, STREAM_QOS)
        self.force_sub = self.create_subscription(
            WrenchStamped, HUMAN_WRENCH_TOPIC, self._on_force, STREAM_QOS
        )

    def _on_state(self, msg: JointState) -> None:
        stamp, *values = read_state(msg)
        self.states[stamp] = tuple(values)
        self.progress_pub.publish(progress_message(stamp, PROBE))

    def _on_force(self, msg: WrenchStamped) -> None:
        stamp, force = read_wrench(msg)
        self.forces[stamp] = force


def session_parameters(report: str, robot: bool) -> dict[str, dict]:
    """The run file of a short lockstep session (what the runner writes, minus the recorder)."""
    params = {
        '/**': {'dt': 0.01, 'seed': 3, 'condition': 'human'},
        '/**/mass_damper_sim': {
            'lockstep': True,
            'lockstep_followers': ['task_scheduler', PROBE],
            'reset_at_trial_start': True,
            'noise_p': 1e-4,
            'noise_v': 1e-3,
            # sim_human, hvroc_automation, task_scheduler, this probe (+ the bridge)
            'min_subscribers': 4 + robot,
            'report_file': report,
            'startup_timeout': 30.0,
        },
        '/**/task_scheduler': {
            'trials': TRIALS,
            'hold_time': 0.05,
            'start_delay': 0.5,
            'min_subscribers': 3,
            'startup_timeout': 30.0,
        },
        '/**/hvroc_automation': {'min_subscribers': 1, 'startup_timeout': 30.0},
        '/**/sim_human': {'min_subscribers': 1, 'startup_timeout': 30.0},
    }
    if robot:
        params['/**/sim_human']['wrench_topic'] = contract.APPLIED_WRENCH.name
        params['/**/iiwa_sim'] = {'min_subscribers': 1, 'startup_timeout': 30.0}
        params['/**/iiwa_admittance_bridge'] = {
            'min_wrench_subscribers': 2,  # mass_damper_sim, this probe
            'min_command_subscribers': 1,
            'startup_timeout': 30.0,
        }
    return params


def run_session(directory, robot: bool) -> dict:
    directory.mkdir()
    procs = NodeProcesses(directory)
    report = directory / 'sim_report.json'
    params = session_parameters(str(report), robot)
    nodes = ['task_scheduler', 'hvroc_automation', 'sim_human', 'mass_damper_sim']
    if robot:
        nodes[2:2] = ['iiwa_sim', 'iiwa_admittance_bridge']
    rclpy.init()
    probe = SessionProbe()
    executor = make_executor()
    executor.add_node(probe)
    try:
        for name in nodes[:-1]:
            procs.start(name, params)
        # The sim last, once this probe has matched the force's publisher (sim_human or the
        # bridge): on a loaded machine discovery can take seconds.
        spin_until(
            executor,
            lambda: probe.force_sub.get_publisher_count() >= 1 or not procs.alive(),
            timeout_s=SESSION_TIMEOUT_S,
        )
        assert procs.alive(), '\n'.join(procs.log(name)[-3000:] for name in nodes[:-1])
        procs.start('mass_damper_sim', params)
        finished = spin_until(executor, lambda: not procs.alive(), timeout_s=SESSION_TIMEOUT_S)
        spin_until(executor, lambda: False, timeout_s=0.3, poll_s=0.02)
    finally:
        executor.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown()
        codes = procs.stop()
    logs = '\n'.join(f'== {name} ({codes[name]})\n{procs.log(name)[-3000:]}' for name in nodes)
    assert finished and codes['mass_damper_sim'] == 0, logs
    return {
        'states': probe.states,
        'forces': probe.forces,
        'report': json.loads(report.read_text()),
        'codes': codes,
        'logs': logs,
    }


def complete(run: dict) -> bool:
    """Whether this probe saw every state from the first on, and a force for each."""
    return (
        bool(run['states'])
        and min(run['states']) == 0
        and set(run['forces']) == set(run['states'])
    )


def test_the_robot_in_the_loop_passes_the_participant_unchanged(tmp_path):
    # A follower can miss the first states when the machine is loaded: the sim's publisher
    # counts a subscriber before that subscriber has matched the publisher (DDS discovery is
    # not symmetric), and volatile messages sent in between are lost.
    # That is the session graph's startup, not the robot chain; such a pair of runs is
    # repeated once.
    for attempt in range(2):
        direct = run_session(tmp_path / f'direct{attempt}', robot=False)
        robot = run_session(tmp_path / f'robot{attempt}', robot=True)
        if (
            complete(direct)
            and complete(robot)
            and sorted(robot['states']) == sorted(direct['states'])
        ):
            break
        print(f'\nattempt {attempt}: a run missed its first states (discovery), repeating')
    for run in (direct, robot):
        assert run['report']['finished'] and run['report']['errors'] == 0, run['logs']
        # A string, so that pytest prints every code and the logs in full.
        assert all(code == 0 for code in run['codes'].values()), f"{run['codes']}\n{run['logs']}"
    assert sorted(robot['states']) == sorted(direct['states'])
    assert sorted(robot['forces']) == sorted(direct['forces'])
    states = np.array([robot['states'][s] for s in sorted(direct['states'])])
    reference = np.array([direct['states'][s] for s in sorted(direct['states'])])
    forces = np.array([robot['forces'][s] - direct['forces'][s] for s in sorted(direct['forces'])])
    deviation = np.abs(states - reference).max(axis=0)
    print(
        f'\n{len(states)} lockstep steps ({TRIALS} reaches): robot vs direct session, max '
        f'|difference| p {deviation[0]:.1e} m, v {deviation[1]:.1e} m/s, f {deviation[2]:.1e} '
        f'N, human force {np.abs(forces).max():.1e} N; wall {robot["report"]["wall_s"]:.2f} s '
        f'vs {direct["report"]["wall_s"]:.2f} s '
        f'({robot["report"]["steps_per_s"]:.0f} vs {direct["report"]["steps_per_s"]:.0f} '
        'steps/s)'
    )
    assert np.all(deviation < TOLERANCE)
    assert np.abs(forces).max() < TOLERANCE
    assert np.ptp(reference[:, 0]) > 0.2  # the reaches did happen
