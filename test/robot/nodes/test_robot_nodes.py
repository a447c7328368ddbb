"""The robot nodes in-process over real DDS: contract, bad input, startup checks, defaults.

Each bad input gives a logged error and a safe output, never a crash: a refused wrench (near a
singularity) or an unreadable joint state -> 0 N stamped like the joint state; a wrench in an
unknown frame -> zero torques, still answered; a command of the wrong length -> ignored.
"""

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hvroc_ros import contract
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.io.paths import config_file
from hvroc_ros.robot import bridge_node, emulator_node, iiwa_sim_node
from hvroc_ros.robot.bridge_node import IiwaAdmittanceBridge
from hvroc_ros.robot.iiwa_sim_node import IiwaSim
from hvroc_ros.robot.model import flange_jacobian, load_robot
from hvroc_ros.robot.node_base import DRIVER_PARAMETERS, robot_defaults
from hvroc_ros.robot.wrench import DEFAULT_SIGMA_MIN
from hvroc_ros.ros.messages import (
    HUMAN_WRENCH_TOPIC,
    STATE_TOPIC,
    STREAM_QOS,
    ns_to_stamp,
    read_wrench,
    stamp_to_ns,
    state_message,
    wrench_message,
)
from hvroc_ros.ros.params import node_defaults
from hvroc_ros.ros.spin import matched, spin_until
from test.robot.nodes.conftest import LogProbe, overrides, settle

pytestmark = pytest.mark.ros
JOINT_STATES = contract.JOINT_STATES.name
COMMANDS = contract.JOINT_COMMANDS.name
APPLIED = contract.APPLIED_WRENCH.name
TIMEOUT = 10.0  # s


class RobotProbe(Node):
    """Plays both neighbours of a robot node: publishes and records its topics."""

    def __init__(self) -> None:
        super().__init__('test_robot_probe')
        self.forces: list[tuple[int, float]] = []
        self.joint_states: list[JointState] = []
        self.commands: list[list[float]] = []
        self.joint_states_pub = self.create_publisher(JointState, JOINT_STATES, STREAM_QOS)
        self.applied_pub = self.create_publisher(WrenchStamped, APPLIED, STREAM_QOS)
        self.command_pub = self.create_publisher(Float64MultiArray, COMMANDS, STREAM_QOS)
        self.state_pub = self.create_publisher(JointState, STATE_TOPIC, STREAM_QOS)
        self.create_subscription(
            WrenchStamped,
            HUMAN_WRENCH_TOPIC,
            lambda m: self.forces.append(read_wrench(m)),
            STREAM_QOS,
        )
        self.create_subscription(JointState, JOINT_STATES, self.joint_states.append, STREAM_QOS)
        self.create_subscription(
            Float64MultiArray, COMMANDS, lambda m: self.commands.append(list(m.data)), STREAM_QOS
        )

    def publish_joint_state(self, stamp_ns: int, names, q, tau) -> None:
        msg = JointState(
            name=list(names), position=[float(x) for x in q], effort=[float(x) for x in tau]
        )
        msg.header.stamp = ns_to_stamp(stamp_ns)
        self.joint_states_pub.publish(msg)


def wait(executor, done, what: str) -> None:
    assert spin_until(executor, done, timeout_s=TIMEOUT, poll_s=0.01), f'timed out: {what}'


@pytest.fixture
def bridge_graph(ros):
    executor, add = ros
    logs = add(LogProbe())
    bridge = add(
        IiwaAdmittanceBridge(
            parameter_overrides=overrides(
                min_wrench_subscribers=1, min_command_subscribers=1, startup_timeout=TIMEOUT
            )
        )
    )
    probe = add(RobotProbe())
    assert bridge.connect(executor)
    wait(
        executor,
        lambda: matched(
            [(probe.joint_states_pub, 1), (probe.state_pub, 1)], [bridge.joint_states_sub]
        ),
        'bridge graph',
    )
    return executor, bridge, probe, logs


def test_the_bridge_refuses_near_a_singularity_publishes_zero_and_recovers(bridge_graph):
    executor, bridge, probe, logs = bridge_graph
    robot = bridge.bridge.robot
    names = robot.joint_names
    q = robot.q_start
    tau = flange_jacobian(robot, robot.create_data(), q).T @ np.r_[0, 12.0, 0, 0, 0, 0]
    probe.publish_joint_state(1, names, np.zeros(7), np.ones(7))  # straight arm: singular
    probe.publish_joint_state(2, names, q, tau)
    probe.publish_joint_state(3, names, np.full(7, np.nan), tau)  # unreadable
    probe.publish_joint_state(4, names[::-1], q[::-1], tau[::-1])  # a driver's joint order
    probe.publish_joint_state(5, names[:6], q[:6], tau[:6])  # a joint missing
    wait(executor, lambda: len(probe.forces) == 5, 'five forces')
    stamps, forces = zip(*probe.forces, strict=True)
    assert stamps == (1, 2, 3, 4, 5)
    np.testing.assert_allclose(forces, [0.0, 12.0, 0.0, 12.0, 0.0], rtol=0, atol=1e-9)
    settle(executor, 0.3)
    errors = logs.messages(bridge.get_name())
    assert any(
        e.startswith('wrench refused: singular') and 'publishing 0 N' in e for e in errors
    ), errors
    assert any('unusable' in e and 'NaN' in e for e in errors), errors
    infos = logs.messages(bridge.get_name(), level=20)
    assert any('valid again' in m for m in infos)
    assert bridge.bridge.refusals == 1
    assert bridge.forces == 5


def test_the_bridge_commands_on_joint_states_by_default(bridge_graph):
    executor, bridge, probe, _ = bridge_graph
    robot = bridge.bridge.robot
    probe.publish_joint_state(1, robot.joint_names, robot.q_start, np.zeros(7))
    wait(executor, lambda: len(probe.forces) == 1, 'first force')
    settle(executor, 0.1)
    assert probe.commands == []  # no state yet: nothing to command
    probe.state_pub.publish(state_message(2, 0.01, 0.0, 0.0))
    settle(executor, 0.2)
    assert probe.commands == []  # command_on joint_states: waits for the next joint state
    probe.publish_joint_state(2, robot.joint_names, robot.q_start, np.zeros(7))
    wait(executor, lambda: len(probe.commands) == 1, 'command')
    np.testing.assert_allclose(probe.commands[0], bridge.bridge.latest.q, rtol=0, atol=0)
    assert bridge.bridge.latest.s == 0.01


def test_the_bridge_follows_a_jump_of_the_mass_at_max_axis_speed(bridge_graph):
    executor, bridge, probe, _ = bridge_graph
    probe.state_pub.publish(state_message(1, 0.05, 0.0, 0.0))
    wait(executor, lambda: bridge.bridge.latest is not None, 'command')
    # robot.yaml's 1.5 m/s at session.yaml's dt of 0.01 s: 15 mm of the 50 mm jump.
    assert bridge.bridge.latest.s == pytest.approx(0.015, abs=1e-15)
    assert bridge.bridge.latest.slewed and bridge.report()['slewed'] == 1


def test_the_bridge_can_command_on_each_state(ros):
    executor, add = ros
    bridge = add(
        IiwaAdmittanceBridge(
            parameter_overrides=overrides(
                command_on='state',
                robot='panda',
                max_axis_speed=10.0,  # 0.1 m per 10 ms state: the steps below are not slewed
                min_wrench_subscribers=0,
                min_command_subscribers=1,
            )
        )
    )
    probe = add(RobotProbe())
    bridge.connect(executor)
    wait(executor, lambda: matched([(probe.state_pub, 1)], []), 'state subscriber')
    for k, p in enumerate((0.0, 0.1, float('nan'), 0.2)):
        probe.state_pub.publish(state_message(k, p, 0.0, 0.0))
    wait(executor, lambda: len(probe.commands) == 3, 'three commands')
    settle(executor, 0.1)
    assert len(probe.commands) == 3  # the NaN state is not followed
    assert bridge.errors == 1
    assert bridge.bridge.latest.s == 0.2


def test_iiwa_sim_answers_every_wrench_and_survives_bad_input(ros):
    executor, add = ros
    logs = add(LogProbe())
    sim = add(IiwaSim(parameter_overrides=overrides(min_subscribers=1)))
    probe = add(RobotProbe())
    assert sim.connect(executor)
    wait(
        executor,
        lambda: matched([(probe.applied_pub, 1), (probe.command_pub, 1)], []),
        'sim graph',
    )
    robot = sim.sim.robot
    q_target = robot.q_start + 0.001  # within one step of the velocity limits
    bad_frame = wrench_message(2, 7.0)
    bad_frame.header.frame_id = 'tool0'
    # One at a time: with a backlog the sim takes commands before wrenches (creation order).
    probe.applied_pub.publish(wrench_message(1, 7.0))
    wait(executor, lambda: len(probe.joint_states) == 1, 'first joint state')
    probe.command_pub.publish(Float64MultiArray(data=[0.0, 1.0]))  # wrong length
    wait(executor, lambda: sim.errors == 1, 'command refused')
    probe.applied_pub.publish(bad_frame)
    wait(executor, lambda: len(probe.joint_states) == 2, 'second joint state')
    probe.command_pub.publish(Float64MultiArray(data=q_target.tolist()))
    wait(executor, lambda: sim.sim.commands == 1, 'command executed')
    probe.applied_pub.publish(wrench_message(3, 7.0))
    wait(executor, lambda: len(probe.joint_states) == 3, 'third joint state')
    first, second, third = probe.joint_states
    assert [stamp_to_ns(m.header.stamp) for m in probe.joint_states] == [1, 2, 3]
    assert list(first.name) == list(robot.joint_names)
    np.testing.assert_allclose(first.position, robot.q_start, rtol=0, atol=0)
    expected = (
        flange_jacobian(robot, robot.create_data(), robot.q_start).T @ np.r_[0, 7.0, 0, 0, 0, 0]
    )
    np.testing.assert_allclose(first.effort, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(second.effort, 0.0)  # unknown frame: no wrench
    np.testing.assert_array_equal(second.position, robot.q_start)  # bad command ignored
    np.testing.assert_allclose(third.position, q_target, rtol=0, atol=1e-15)
    np.testing.assert_allclose(third.velocity, 0.1, rtol=1e-9)  # 1 mrad in dt = 10 ms
    settle(executor, 0.2)
    errors = logs.messages(sim.get_name())
    assert any('command ignored (2 values for 7 joints)' in e for e in errors), errors
    assert any("unknown frame 'tool0'" in e for e in errors), errors
    assert sim.answered == 3


def test_a_singular_start_pose_is_refused_at_startup(ros):
    with pytest.raises(ParameterError, match='singular start pose'):
        IiwaSim(parameter_overrides=overrides(start_positions=[0.0] * 7))
    with pytest.raises(ParameterError, match='singular start pose'):
        IiwaAdmittanceBridge(parameter_overrides=overrides(start_positions=[0.0] * 7))


def test_the_robot_defaults_are_written_once():
    with open(config_file('robot.yaml')) as stream:
        robot_yaml = yaml.safe_load(stream)
    session_shared = set(node_defaults('nobody'))  # the /** block of session.yaml
    for module in (iiwa_sim_node, bridge_node, emulator_node):
        specs = {spec.name for spec in module.PARAMETERS}
        defaults = robot_defaults(module.NODE_NAME)
        assert specs <= set(defaults), specs - set(defaults)
        own = set(robot_yaml[f'/**/{module.NODE_NAME}']['ros__parameters'])
        assert own <= specs, f'stale keys in robot.yaml: {own - specs}'
        assert not own & session_shared
    shared = set(robot_yaml['/**']['ros__parameters'])
    with open(config_file('session.yaml')) as stream:
        session_yaml = yaml.safe_load(stream)
    session_keys = {key for block in session_yaml.values() for key in block['ros__parameters']}
    assert not shared & session_keys, shared & session_keys  # harmless if loaded for all nodes
    # graph_nodes is every session node's, in session.yaml's /** block.
    robot = {spec.name for spec in (*iiwa_sim_node.ROBOT_PARAMETERS, *DRIVER_PARAMETERS)}
    assert shared == robot - session_shared
    bridge_defaults = robot_defaults(bridge_node.NODE_NAME)
    assert bridge_defaults['sigma_min_threshold'] == DEFAULT_SIGMA_MIN
    assert load_robot(bridge_defaults['robot']).name == 'iiwa14'
