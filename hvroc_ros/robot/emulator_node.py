"""driver_emulator: a robot driver that behaves like a real one, for the real-robot path in CI.

It speaks a driver profile's exact topics and types (``config/drivers.yaml``; the run file sets
``joint_states_topic``, ``input_kind``, ``input_topic``, ``wrench_frame``, ``command_topic``,
``driver_joint_names`` and ``period``), with ros2_control's QoS, on its own timer at the driver
period, asynchronous to the session's sim (:class:`hvroc_ros.robot.emulator.EmulatedArm`
holds the logic: command smoothing, the velocity-limit cut, the noisy, biased, low-passed
torque estimate, lbr's wrench pipeline, the transport delay):

- subscribes to ``command_topic`` (std_msgs/Float64MultiArray, driver joint order) and to
  ``applied_wrench_topic`` (what sim_human applies to the flange, as for iiwa_sim);
- each cycle publishes ``joint_states_topic`` (sensor_msgs/JointState: names, positions,
  velocities; no effort, a driver's effort there is not the external torque) and the force
  input on ``input_topic``: JointState effort = external torques (``joint_torques``) or
  WrenchStamped in ``wrench_frame`` (``wrench``), both stamped with the measurement time.

When a joint would exceed ``velocity_limit_scale`` of its limit, the connection is cut as FRI
cuts it: one error naming the joint, nothing published any more, and the node exits with
:data:`CONNECTION_CUT_EXIT`, which ends the session (the runner says why; the bag holds
everything up to the cut). Bad commands are ignored and bad wrenches count as none (throttled
errors).

Startup: the publishers and the command subscription first (as a driver's controller, which the
bridge waits for); the applied wrench and the timer once both outputs have their subscribers
(the bridge and the recorder).
"""

import sys
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import Executor
from rclpy.timer import Timer
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.robot.emulator import DriverSample, EmulatedArm, EmulatorSettings
from hvroc_ros.robot.model import base_frame, start_configuration
from hvroc_ros.robot.node_base import (
    APPLIED_WRENCH_PARAMETERS,
    DRIVER_PARAMETERS,
    ROBOT_PARAMETERS,
    RobotNode,
)
from hvroc_ros.robot.tracking import unit_direction
from hvroc_ros.robot.wrench import WRENCH_SIZE
from hvroc_ros.ros.bus import PublisherPort
from hvroc_ros.ros.messages import ns_to_stamp
from hvroc_ros.ros.params import RT_PRIO, Param
from hvroc_ros.ros.spin import request_realtime_priority, run_node, spin_until, stop_on_signals

NODE_NAME = 'driver_emulator'
RNG_STREAM = 4  # np.random.default_rng([seed, RNG_STREAM]); iiwa_sim 3
CONNECTION_CUT_EXIT = 4
PARAMETERS = (
    *ROBOT_PARAMETERS,
    *DRIVER_PARAMETERS,
    Param('seed', 'Seed of the torque noise generator [-]', 0, 2**31 - 1),
    *APPLIED_WRENCH_PARAMETERS,
    Param('period', 'Driver cycle, its own timer [s]', 5e-4, 0.1),
    Param(
        'command_time_constant', 'First-order smoothing of the commands [s] (0: none)', 0.0, 10.0
    ),
    Param(
        'velocity_limit_scale',
        "Fraction of the model's joint velocity limits above which the connection is cut [-]",
        1e-3,
        1.0,
    ),
    Param('torque_noise_std', 'White noise on each external torque [Nm]', 0.0, 100.0),
    Param(
        'torque_bias',
        'Constant bias of each external torque [Nm] (one value: on every joint; empty: none)',
        item_type=float,
    ),
    Param(
        'torque_cutoff_frequency', 'First-order low-pass of the external torques [Hz] (0: none)',
        0.0, 1000.0,
    ),
    Param('wrench_damping', 'lambda of the damped pseudo-inverse (wrench input) [-]', 0.0, 10.0),
    Param('force_dead_band', 'Dead band of each force component (wrench input) [N]', 0.0, 100.0),
    Param(
        'torque_dead_band', 'Dead band of each moment component (wrench input) [Nm]', 0.0, 100.0
    ),
    Param('transport_delay', 'From measurement to publication, whole cycles [s]', 0.0, 1.0),
    Param(
        'min_joint_state_subscribers', 'Subscribers of the joint states to wait for [-]', 0, 100
    ),
    Param('min_input_subscribers', 'Subscribers of the force input to wait for [-]', 0, 100),
    Param('startup_timeout', 'Wait at most this long for the subscribers [s]', 0.1, 600.0),
    RT_PRIO,
)


class DriverEmulator(RobotNode):
    """The driver emulator node; call :meth:`connect` with its executor, then spin."""

    ON_STARTUP_TIMEOUT = 'driving'

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, PARAMETERS, **node_kwargs)
        params, robot = self.params, self.robot
        if params['input_kind'] not in ('joint_torques', 'wrench'):
            raise HvrocError(
                f'input_kind {params["input_kind"]!r}: emulated are joint_torques and wrench'
            )
        settings = EmulatorSettings(
            period=params['period'],
            command_time_constant=params['command_time_constant'],
            velocity_limit_scale=params['velocity_limit_scale'],
            torque_noise_std=params['torque_noise_std'],
            torque_bias=tuple(params['torque_bias']),
            torque_cutoff_frequency=params['torque_cutoff_frequency'],
            output=params['input_kind'],
            wrench_frame=params['wrench_frame'],
            wrench_damping=params['wrench_damping'],
            force_dead_band=params['force_dead_band'],
            torque_dead_band=params['torque_dead_band'],
            delay_cycles=round(params['transport_delay'] / params['period']),
        )
        noisy = params['torque_noise_std'] > 0
        self.arm = EmulatedArm(
            robot,
            settings,
            q0=start_configuration(robot, params['start_positions']),
            rng=np.random.default_rng([params['seed'], RNG_STREAM]) if noisy else None,
        )
        self.joint_names = list(params['driver_joint_names'] or robot.joint_names)
        self.direction = unit_direction(params['task_direction'], 'task_direction')
        self.base_frame = base_frame(robot)
        self.applied = np.zeros(WRENCH_SIZE)
        self.published = 0
        self.joint_states_pub = self._arm_publisher(JointState, 'joint_states_topic')
        input_type = JointState if params['input_kind'] == 'joint_torques' else WrenchStamped
        self.input_pub = self._arm_publisher(input_type, 'input_topic')
        # From the start, as a driver's controller: the bridge waits for this subscription
        # before it takes the joint states that this node waits for.
        self.command_sub = self._arm_subscription(
            Float64MultiArray, 'command_topic', self._on_command
        )
        self.wrench_sub = None
        self.timer: Timer | None = None
        self.last_cycle_ns: int | None = None

    def _outputs(self) -> list[tuple[PublisherPort, int, str]]:
        params = self.params
        return [
            (
                self.joint_states_pub,
                params['min_joint_state_subscribers'],
                params['joint_states_topic'],
            ),
            (self.input_pub, params['min_input_subscribers'], params['input_topic']),
        ]

    def _subscribe_inputs(self) -> None:
        self.wrench_sub = self._stream_subscription(
            WrenchStamped, 'applied_wrench_topic', self._on_wrench
        )
        self.timer = self.create_timer(self.params['period'], self._cycle)

    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            self.arm.command(msg.data)
        except HvrocError as error:
            self._error(f'command ignored ({len(msg.data)} values): {error}', kind='command')

    def _on_wrench(self, msg: WrenchStamped) -> None:
        self.applied = self._applied_wrench(msg)

    def _cycle(self) -> None:
        now_ns = time.monotonic_ns()
        elapsed = None if self.last_cycle_ns is None else (now_ns - self.last_cycle_ns) * 1e-9
        self.last_cycle_ns = now_ns
        sample = self.arm.cycle(self.applied, elapsed or None)
        if self.arm.cut:
            self.timer.cancel()
            self._error(f'velocity limit exceeded: {self.arm.cut}')
        elif sample is not None:
            self._publish(sample)

    def _publish(self, sample: DriverSample) -> None:
        # Stamped with the measurement time: a delayed sample keeps the stamp it was measured at.
        age = self.arm.cycles - 1 - sample.measured_cycle
        delay_ns = round(age * self.params['period'] * 1e9)
        stamp = ns_to_stamp(self.get_clock().now().nanoseconds - delay_ns)
        state = JointState(name=self.joint_names)
        state.header.stamp = stamp
        state.position = sample.q.tolist()
        state.velocity = sample.v.tolist()
        self.joint_states_pub.publish(state)
        if sample.wrench is None:
            torques = JointState(name=self.joint_names, effort=sample.torques.tolist())
            torques.header.stamp = stamp
            self.input_pub.publish(torques)
        else:
            wrench = WrenchStamped()
            wrench.header.stamp = stamp
            wrench.header.frame_id = self.params['wrench_frame']
            f, m = sample.wrench[:3], sample.wrench[3:]
            wrench.wrench.force.x, wrench.wrench.force.y, wrench.wrench.force.z = f.tolist()
            wrench.wrench.torque.x, wrench.wrench.torque.y, wrench.wrench.torque.z = m.tolist()
            self.input_pub.publish(wrench)
        self.published += 1

    def destroy_node(self) -> None:
        """Log what the emulated driver did, then destroy the node."""
        self.get_logger().info(
            f'{self.arm.cycles} cycles, {self.published} published, peak joint velocity '
            f'{self.arm.peak_velocity_ratio:.3f} of the cut limit'
            + (f'; {self.arm.cut}' if self.arm.cut else '')
        )
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run the node (``ros2 run hvroc_ros driver_emulator``).

    Exits with :data:`CONNECTION_CUT_EXIT` after the velocity-limit cut.
    """
    cut: list[str] = []

    def drive(node: DriverEmulator, executor: Executor) -> bool:
        request_realtime_priority(node, node.params['rt_prio'])  # a driver keeps its own clock
        node.connect(executor)
        stopped = stop_on_signals()
        spin_until(executor, lambda: bool(node.arm.cut) or stopped())
        cut.append(node.arm.cut)
        return True

    run_node(DriverEmulator, args, drive)
    if any(cut):
        sys.exit(CONNECTION_CUT_EXIT)


if __name__ == '__main__':
    main()
