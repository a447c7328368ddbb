"""iiwa_admittance_bridge: the arm as the handle of the simulated mass (Pinocchio, least squares).

Two paths, each one callback (:class:`hvroc_ros.robot.bridge.Bridge` holds the logic):

force (``joint_states_topic`` -> ``human_wrench_topic``)
    Each joint state (q, effort = external joint torques tau) gives the flange wrench by least
    squares with a singularity guard (``sigma_min_threshold``) and a dead band (default 0:
    unbiased); its component along the task axis is published as the human force on the mass
    (WrenchStamped force.x [N], frame ``world``, what mass_damper_sim reads), **stamped with the
    joint state's stamp**, so the force adds no step of delay. A refused estimate or a joint
    state that cannot be read: 0 N with that stamp (the mass coasts down under its damping) and
    a throttled error; never a crash.
position (``state_topic`` -> ``command_topic``)
    Each ``/hvroc/state`` (position[0] = p) gives the IK target s = p (clamped to
    +-``axis_limit``, at most ``max_axis_speed`` * dt from the previous command) on the
    horizontal task axis through the flange at the start pose, with the start pose's
    orientation; the joint solution is the joint position command (Float64MultiArray, model
    joint order). If the IK does not converge the previous command is held (throttled error).

When the command is sent (``command_on``):

``joint_states`` (default)
    in reply to each joint state, just before the force, the newest command. This makes the
    chain with iiwa_sim deterministic in lockstep: for step k, sim_human's force (stamp k)
    reaches iiwa_sim, which answers at q_(k-1); the bridge sends the command for p_k and then
    the force stamped k; the arm executes that command before force k+1, which is only
    published once force k has made its round trip, and which iiwa_sim would take after the
    command even if both were queued (see "Ordering under load"). Sent after the force, the
    command could be overtaken by a harness that answers instantly. So the joint state of step
    k shows the flange where the previous command put it, exactly one step behind the mass, the
    same in every run (test/robot_nodes: bit for bit). With a real driver this adds up to one
    driver cycle of latency.
``state``
    on each ``/hvroc/state`` at once: the least latency (one hop plus the IK), the choice for a
    real driver. With iiwa_sim the command and sim_human's force for the same state race to the
    arm, so the joint state of step k shows the flange at p_k or p_(k-1) depending on the run.

What the robot chain costs in latency and lockstep speed is measured by bench/bench_bridge.py
and bench/bench_bridge_latency.py (figures on docs/performance.md); in realtime a
force that misses its step is held over to the next by the sim.

Facing a driver (``input_kind``, set from a profile of ``config/drivers.yaml``): the joint
states give q only, and the force comes from ``input_topic``, one force per message, stamped
with it and computed at the newest q: ``joint_torques`` (JointState effort, kuka_drivers'
external_torque_broadcaster), ``wrench`` (WrenchStamped in ``wrench_frame``, lbr's
force_torque_broadcaster, rotated into base axes and projected onto the axis) or
``lbr_state`` (``LBRState.external_torque``, imported only then: lbr_fri_idl is not on PyPI).
The driver's joint names (``driver_joint_names``) are mapped onto the model's. If the driver's
topics have no publisher after ``startup_timeout`` the bridge logs which and exits with
:data:`DRIVER_MISSING_EXIT`, which ends the session. Base ``lbr_link_0`` and flange
``lbr_link_ee`` are named as lbr_fri_ros2_stack's lbr_description names them. The slew starts
from s = 0, the start pose, so a real arm must be at the start pose when the bridge starts.

Zeroing, facing a driver (docs/real_robot.md, 'Zeroing the force estimate'): before the bridge
subscribes to ``/hvroc/state`` (so before the sim's first step, which waits for that
subscription), once the driver's topics are there, a hands-off phase of ``zero_duration`` s
measures the rest bias of the force input (:class:`hvroc_ros.robot.bridge.BiasMeter`; no force
is published meanwhile; after a stall it measures on until it has enough inputs, for at most
``startup_timeout``) and subtracts it from then on. The report's ``force_bias`` holds it
(the offset, its flange force in N, its noise); a flange force farther than ``bias_drift_max`` N
from ``reference_bias`` (preflight's, or an earlier block's) is logged as a warning. 0 s: no
zeroing (simulation: iiwa_sim's torques have no bias).

Startup order (docs/architecture.md, 'Lockstep and realtime'): ``/hvroc/state`` and then the joint
states are subscribed to only once the force has ``min_wrench_subscribers`` (mass_damper_sim,
recorder) and the command ``min_command_subscribers`` (iiwa_sim, recorder); iiwa_sim waits for
the bridge's joint state subscription before it takes forces, so nothing is lost and nothing
deadlocks.

Ordering under load. The lockstep determinism rests on message order, and DDS orders messages
per topic only. When callbacks queue up, rclpy 7.1.6's executors (EventsExecutor and
SingleThreadedExecutor) take the ready subscriptions in their creation order, not in arrival
order. So the bridge creates its state subscription before its joint state one (state k is
handled before joint state k), and iiwa_sim its command subscription before its wrench one. A
joint state stamped after the newest state is counted (``stale_targets`` in the report; 0 in
lockstep).

Parameter defaults: ``config/robot.yaml`` (see :func:`hvroc_ros.robot.node_base.robot_defaults`).
"""

import math
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.files import write_json
from hvroc_ros.robot.bridge import (
    BiasMeter,
    BridgeForce,
    Command,
    JointOrder,
    axis_speed,
    bridge_from_parameters,
)
from hvroc_ros.robot.node_base import DRIVER_PARAMETERS, DT_PARAMETER, ROBOT_PARAMETERS, RobotNode
from hvroc_ros.robot.wrench import WrenchQuality
from hvroc_ros.ros.bus import PublisherPort
from hvroc_ros.ros.messages import read_state, stamp_to_ns, wrench_message
from hvroc_ros.ros.params import RT_PRIO, Param
from hvroc_ros.ros.spin import (
    request_realtime_priority,
    run_node,
    spin_connected,
    spin_until,
    wait_for_subscribers,
)
from hvroc_ros.trial.timing import DurationRecorder

NODE_NAME = 'iiwa_admittance_bridge'
# ROS's diagnostics topic (diagnostic_aggregator, rqt_robot_monitor read it); the recorder
# records it as one of its extra topics.
DIAGNOSTICS_TOPIC = '/diagnostics'
DIAGNOSTICS_DEPTH = 10
DRIVER_MISSING_EXIT = 3  # the driver's topics never appeared
CALLBACK_CAPACITY = 200_000  # callback durations kept for the report (later ones counted)
COMMAND_ON = ('joint_states', 'state')
PARAMETERS = (
    *ROBOT_PARAMETERS,
    *DRIVER_PARAMETERS,
    DT_PARAMETER,
    Param(
        'state_topic', 'State of the simulated mass (sensor_msgs/JointState, position[0] = p [m])'
    ),
    Param('human_wrench_topic', 'Human force on the mass (WrenchStamped force.x [N])'),
    Param(
        'command_on',
        'Send the command in reply to each joint state (deterministic lockstep '
        'with iiwa_sim) or on each state (least latency, real driver)',
        choices=COMMAND_ON,
    ),
    Param(
        'sigma_min_threshold',
        'Refuse the wrench when the smallest singular value of the flange Jacobian is <= this [-]',
        0.0,
        10.0,
    ),
    Param('force_dead_band', 'Dead band of each force component [N] (0: unbiased)', 0.0, 100.0),
    Param('torque_dead_band', 'Dead band of each moment component [Nm] (0: unbiased)', 0.0, 100.0),
    Param('axis_limit', 'Largest |s| the flange is sent to along the task axis [m]', 1e-3, 2.0),
    Param(
        'max_axis_speed',
        'Largest speed of the commanded flange along the task axis [m/s]; a faster mass, or '
        'one away from the arm at the start, is followed at this speed',
        1e-3,
        10.0,
    ),
    Param(
        'driver_max_axis_speed',
        'max_axis_speed facing a driver (input_kind not joint_states), which cuts the connection '
        "when a joint exceeds its velocity limit [m/s]",
        1e-3,
        10.0,
    ),
    Param('ik_max_iterations', 'Newton steps of the IK per state, at most [-]', 1, 1000),
    Param(
        'ik_tolerance',
        'IK converged when position [m] and orientation [rad] errors are <= this',
        1e-14,
        1e-2,
    ),
    Param(
        'min_wrench_subscribers',
        'Subscribers of the human force needed before following the state [-]',
        0,
        100,
    ),
    Param(
        'min_command_subscribers',
        'Subscribers of the command needed before following the state [-]',
        0,
        100,
    ),
    Param('startup_timeout', 'Wait at most this long for the subscribers [s]', 0.1, 600.0),
    Param(
        'report_file',
        'Write a JSON report (tracking error, refusals, cycle times) here at '
        'shutdown; empty: none',
    ),
    Param(
        'diagnostics_period',
        'Publish the wrench estimate\'s quality on /diagnostics this often [s] (0: never)',
        0.0, 60.0,
    ),
    Param(
        'zero_duration',
        'Facing a driver: measure the rest bias of the force input for this long before the '
        'first state, hands off, and subtract it [s] (0: no zeroing)',
        0.0, 60.0,
    ),
    Param(
        'reference_bias',
        'An earlier rest bias as a flange force, base axes [N] (preflight\'s or an earlier '
        'block\'s; empty: none), to compare the zeroing with',
        item_type=float,
    ),
    Param(
        'bias_drift_max',
        'Warn when the rest bias lies farther than this from reference_bias [N]',
        0.0, 1000.0,
    ),
    RT_PRIO,
)
# Fewer force inputs than this in the zeroing phase: a silent driver, not a bias.
MIN_BIAS_SAMPLES = 10


class DriverMissingError(HvrocError, RuntimeError):
    """The robot driver's topics have no publisher after the start-up timeout."""


def lbr_state_type() -> type:
    """Return lbr_fri_idl's LBRState (a Jazzy workspace with lbr_fri_ros2_stack only)."""
    try:
        from lbr_fri_idl.msg import LBRState
    except ImportError:
        raise HvrocError(
            'input_kind lbr_state needs lbr_fri_idl (build lbr_fri_ros2_stack in the workspace)'
        ) from None
    return LBRState


class IiwaAdmittanceBridge(RobotNode):
    """The admittance bridge node; call :meth:`connect` with its executor, then spin."""

    ON_STARTUP_TIMEOUT = 'following'

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, PARAMETERS, **node_kwargs)
        params, robot = self.params, self.robot
        self.separate_input = params['input_kind'] != 'joint_states'
        self.axis_speed = axis_speed(params)
        self.last_command_ns: int | None = None  # when the newest command was computed
        self.bridge = bridge_from_parameters(robot, params)
        axis = self.bridge.axis
        self.order = JointOrder(params['driver_joint_names'] or robot.joint_names)
        self.on_joint_states = params['command_on'] == 'joint_states'
        # A driver's joint states give q only; the force comes on input_topic at the newest q.
        self.newest_q: np.ndarray | None = None
        self.input_sub = None
        self.forces = 0
        self.newest_state_ns: int | None = None
        self.stale_targets = 0  # joint states stamped after the newest state (lockstep: 0)
        self._refusing = False
        # Callback durations: wall clock, and CPU time of this thread (without preemption).
        self.times = {
            name: (DurationRecorder(CALLBACK_CAPACITY), DurationRecorder(CALLBACK_CAPACITY))
            for name in ('state', 'joint_state', 'input')
        }
        self.get_logger().info(
            f'{robot.name}: flange {robot.ee_frame}, task axis through '
            f'{np.round(axis.origin, 6).tolist()} m along {axis.direction.tolist()}, commands '
            f'on each {params["command_on"].replace("_", " ")}'
        )
        self.wrench_pub = self._stream_publisher(WrenchStamped, 'human_wrench_topic')
        self.command_pub = self._arm_publisher(Float64MultiArray, 'command_topic')
        self.quality = WrenchQuality(params['sigma_min_threshold'])
        if params['diagnostics_period'] > 0:
            self.diagnostics_pub = self.create_publisher(
                DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_DEPTH
            )
            self.create_timer(params['diagnostics_period'], self._publish_diagnostics)
        self.state_sub = None
        self.joint_states_sub = None
        self.meter: BiasMeter | None = None  # during the zeroing phase only
        self.force_bias: dict[str, Any] | None = None

    def _outputs(self) -> list[tuple[PublisherPort, int, str]]:
        params = self.params
        return [
            (self.wrench_pub, params['min_wrench_subscribers'], params['human_wrench_topic']),
            (self.command_pub, params['min_command_subscribers'], params['command_topic']),
        ]

    def _subscribe_input(self) -> Any:
        """Return a subscription to the driver's force input, by its kind."""
        kind = self.params['input_kind']
        if kind == 'joint_torques':
            return self._arm_subscription(JointState, 'input_topic', self._on_torques)
        if kind == 'wrench':
            return self._arm_subscription(WrenchStamped, 'input_topic', self._on_wrench)
        return self._arm_subscription(lbr_state_type(), 'input_topic', self._on_lbr_state)

    def _subscribe_inputs(self) -> None:
        # The state first: with a backlog, rclpy's executors take ready subscriptions in creation
        # order, so a state is handled before the joint state that answers it. Facing a driver
        # this keeps the commands (sent on each state) in time with the mass: behind the
        # driver's two faster topics, queued states would leave in bursts, each a slew step,
        # and the arm would be sent a jump.
        self.state_sub = self._stream_subscription(JointState, 'state_topic', self._on_state)
        self.joint_states_sub = self._arm_subscription(
            JointState, 'joint_states_topic', self._on_joint_state
        )
        if self.separate_input:
            self.input_sub = self._subscribe_input()

    def _wait_for_driver(self, executor: Any, inputs: list[tuple[Any, str]]) -> None:
        """Spin until each of the driver's topics has a publisher.

        Raises
        ------
        DriverMissingError
            If one has none after ``startup_timeout`` (logged first).
        """
        timeout = self.params['startup_timeout']
        if wait_for_subscribers(executor, [], timeout, inputs):
            missing = [topic for sub, topic in inputs if sub.get_publisher_count() == 0]
            text = (
                f'robot driver not found: no publisher of {", ".join(missing)} after '
                f'{timeout} s (is the driver running, with its controllers?)'
            )
            self._error(text)
            raise DriverMissingError(text)

    def connect(self, executor: Any) -> bool:
        """Zero facing a driver if asked, connect as every robot node, wait for the driver.

        Raises
        ------
        DriverMissingError
            If a driver topic has no publisher after ``startup_timeout`` (logged first).
        """
        if self.separate_input and self.params['zero_duration'] > 0:
            self._zero(executor)
        matched = super().connect(executor)
        if self.separate_input:
            params = self.params
            self._wait_for_driver(executor, [
                (self.joint_states_sub, params['joint_states_topic']),
                (self.input_sub, params['input_topic']),
            ])
        return matched

    def _zero(self, executor: Any) -> None:
        """Measure the rest bias for ``zero_duration`` s and subtract it from then on.

        On subscriptions of the phase's own, before any to the state exists: the sim, which
        waits for the bridge's, does not step meanwhile.
        """
        params = self.params
        joint_states = self._arm_subscription(
            JointState, 'joint_states_topic', self._on_rest_joint_state
        )
        forces = self._subscribe_input()
        self._wait_for_driver(
            executor,
            [(joint_states, params['joint_states_topic']), (forces, params['input_topic'])],
        )
        kind = 'wrench' if params['input_kind'] == 'wrench' else 'joint_torques'
        self.meter = BiasMeter(self.bridge, kind, params['wrench_frame'])
        started = time.monotonic()
        # A stall of the machine can leave the window short of inputs: measure on, up to
        # startup_timeout, until it holds enough of them, rather than not zeroing at all.
        spin_until(
            executor,
            lambda: time.monotonic() - started >= params['zero_duration']
            and self.meter.samples >= MIN_BIAS_SAMPLES,
            timeout_s=max(params['zero_duration'], params['startup_timeout']),
            poll_s=0.02,
        )
        meter, self.meter = self.meter, None
        self.destroy_subscription(joint_states)
        self.destroy_subscription(forces)
        if meter.samples < MIN_BIAS_SAMPLES:
            self._error(
                f'zeroing: {meter.samples} force inputs in {time.monotonic() - started:.1f} s '
                f'(need {MIN_BIAS_SAMPLES}); the force estimate is not zeroed'
            )
            return
        try:
            bias = meter.result()
        except HvrocError as error:
            self._error(f'zeroing: {error}; the force estimate is not zeroed')
            return
        self.bridge.set_bias(bias)
        self.force_bias = {**bias.as_record(), 'duration': params['zero_duration']}
        self.get_logger().info(
            f'zeroed: rest bias {bias.magnitude:.2f} N at the flange ({bias.along:+.2f} N along '
            f'the task axis, noise {bias.noise_along:.2f} N) from {bias.samples} inputs, '
            'subtracted from now on'
        )
        reference = params['reference_bias']
        if reference:
            drift = bias.drift(reference)
            self.force_bias.update(reference=list(reference), drift=drift)
            if drift > params['bias_drift_max']:
                self.get_logger().warning(
                    f'rest bias drifted {drift:.2f} N from the reference '
                    f'{np.round(reference, 2).tolist()} N (bias_drift_max '
                    f'{params["bias_drift_max"]} N): check the tool, the load data and the pose'
                )

    # -- callbacks ---------------------------------------------------------------------------

    def _send(self, command: Command | None) -> None:
        if command is not None:
            self.command_pub.publish(Float64MultiArray(data=command.q.tolist()))

    def _timed(self, name: str, wall_ns: int, cpu_ns: int) -> None:
        wall, cpu = self.times[name]
        wall.record(time.perf_counter_ns() - wall_ns)
        cpu.record(time.thread_time_ns() - cpu_ns)

    def _on_state(self, msg: JointState) -> None:
        wall_ns, cpu_ns = time.perf_counter_ns(), time.thread_time_ns()
        try:
            stamp_ns, p, _, _ = read_state(msg)
        except ValueError as error:
            self._error(f'state ignored: {error}', kind='state')
            return
        if not math.isfinite(p):
            self._error(
                f'state stamped {stamp_ns} ns: position {p} not finite; holding the command',
                kind='state',
            )
            return
        self.newest_state_ns = stamp_ns
        now_ns = time.monotonic_ns()
        if self.separate_input and self.last_command_ns is not None:
            # The driver checks joint velocities on its own clock: bound the step by wall time.
            elapsed_s = (now_ns - self.last_command_ns) / 1e9
            command = self.bridge.on_state(p, self.axis_speed * elapsed_s)
        else:
            command = self.bridge.on_state(p)
        self.last_command_ns = now_ns
        if command.held:
            self._error(
                f'IK did not converge for s = {p:.6f} m in {command.iterations} '
                'steps; holding the previous command',
                kind='ik',
            )
        elif command.clamped:
            if self.admit('clamped') is not None:
                self.get_logger().warning(
                    f'mass at p = {p:.4f} m beyond axis_limit {self.params["axis_limit"]} m; '
                    'flange held at the limit'
                )
        elif command.slewed:
            if self.admit('slewed') is not None:
                self.get_logger().warning(
                    f'mass at p = {p:.4f} m, flange sent to s = {command.s:.4f} m: following '
                    f'at {self.axis_speed} m/s'
                )
        if not self.on_joint_states:
            self._send(self.bridge.take_command())
        self._timed('state', wall_ns, cpu_ns)

    def _on_joint_state(self, msg: JointState) -> None:
        wall_ns, cpu_ns = time.perf_counter_ns(), time.thread_time_ns()
        stamp_ns = stamp_to_ns(msg.header.stamp)
        try:
            positions = self.order.take(msg.name, msg.position, 'positions')
            q, problem = self.robot.check_configuration(positions), ''
        except HvrocError as error:
            q, problem = None, str(error)
        if q is not None:
            self.newest_q = q
            self.bridge.track(q)  # against the command executed so far
        if self.on_joint_states:
            # Before the force: the next force follows it causally, so the arm gets the
            # command first even if the two sim steps in between were instantaneous.
            self._send(self.bridge.take_command())
        if not self.separate_input:

            def force() -> BridgeForce:
                if q is None:
                    raise HvrocError(problem)
                tau = self.order.take(msg.name, msg.effort, 'efforts')
                return self.bridge.on_joint_state(q, tau)

            self._publish_force(stamp_ns, force)
        elif problem:
            self._error(
                f'joint state stamped {stamp_ns} ns unusable ({problem})', kind='joint_state'
            )
        self._timed('joint_state', wall_ns, cpu_ns)

    def _at_newest_q(self) -> np.ndarray:
        if self.newest_q is None:
            raise HvrocError(f'no joint state on {self.params["joint_states_topic"]} yet')
        return self.newest_q

    def _on_rest_joint_state(self, msg: JointState) -> None:
        """Keep the newest q of a joint state in the zeroing phase (nothing else is done)."""
        self._measure(lambda: setattr(self, 'newest_q', self.robot.check_configuration(
            self.order.take(msg.name, msg.position, 'positions')
        )))

    def _measure(self, add: Callable[[], None]) -> None:
        """Add one input to the zeroing phase's meter; an unusable one is skipped, logged."""
        try:
            add()
        except HvrocError as error:
            self._error(f'zeroing: force input skipped ({error})', kind='zeroing')

    def _on_torques(self, msg: JointState) -> None:
        if self.meter is not None:
            meter = self.meter
            self._measure(lambda: meter.add_torques(
                self._at_newest_q(), self.order.take(msg.name, msg.effort, 'efforts')
            ))
            return
        self._publish_force(
            stamp_to_ns(msg.header.stamp),
            lambda: self.bridge.on_joint_state(
                self._at_newest_q(), self.order.take(msg.name, msg.effort, 'efforts')
            ),
        )

    def _on_wrench(self, msg: WrenchStamped) -> None:
        frame = self.params['wrench_frame']
        if self.meter is not None:
            meter = self.meter

            def add() -> None:
                if msg.header.frame_id != frame:
                    raise HvrocError(
                        f'wrench in frame {msg.header.frame_id!r}, expected {frame!r}'
                    )
                f, m = msg.wrench.force, msg.wrench.torque
                meter.add_wrench(self._at_newest_q(), (f.x, f.y, f.z), (m.x, m.y, m.z))

            self._measure(add)
            return

        def force() -> BridgeForce:
            if msg.header.frame_id != frame:
                raise HvrocError(f'wrench in frame {msg.header.frame_id!r}, expected {frame!r}')
            f, m = msg.wrench.force, msg.wrench.torque
            return self.bridge.on_wrench(
                self._at_newest_q(), (f.x, f.y, f.z), (m.x, m.y, m.z), frame
            )

        self._publish_force(stamp_to_ns(msg.header.stamp), force)

    def _on_lbr_state(self, msg: Any) -> None:
        # LBRState has no header; its arrays are in joint order A1..A7, the model's.
        if self.meter is not None:
            meter = self.meter
            self._measure(
                lambda: meter.add_torques(msg.measured_joint_position, msg.external_torque)
            )
            return
        self._publish_force(
            self.get_clock().now().nanoseconds,
            lambda: self.bridge.on_joint_state(
                msg.measured_joint_position, msg.external_torque
            ),
        )

    def _publish_force(self, stamp_ns: int, compute: Callable[[], BridgeForce]) -> None:
        """Publish the human force ``compute`` gives, stamped ``stamp_ns``; 0 N if it fails.

        Facing a driver this is the whole input callback, timed as ``input``.
        """
        wall_ns, cpu_ns = time.perf_counter_ns(), time.thread_time_ns()
        force, problem, estimate = 0.0, '', None
        try:
            result = compute()
        except HvrocError as error:
            source = 'force input' if self.separate_input else 'joint state'
            problem = f'{source} stamped {stamp_ns} ns unusable ({error})'
        else:
            force, estimate = result.force, result.estimate
            self.quality.observe(estimate)
        self.wrench_pub.publish(wrench_message(stamp_ns, force))
        self.forces += 1
        if self.newest_state_ns is not None and stamp_ns > self.newest_state_ns:
            self.stale_targets += 1
        if problem:
            self._error(f'{problem}; publishing 0 N', kind='joint_state')
        elif not estimate.valid:
            self._refusing = True
            self._error(f'wrench refused: {estimate.reason}; publishing 0 N', kind='refused')
        elif self._refusing:
            self._refusing = False
            self.get_logger().info(
                f'wrench estimate valid again (sigma_min {estimate.sigma_min:.3g})'
            )
        if self.separate_input:
            self._timed('input', wall_ns, cpu_ns)

    def _publish_diagnostics(self) -> None:
        """Say how good the newest wrench estimate's pose is (ROS diagnostics, one status)."""
        quality, params = self.quality, self.params
        near = quality.estimates > 0 and quality.is_near_singular(quality.sigma_min)
        if self._refusing:
            level, message = DiagnosticStatus.ERROR, 'near a singularity: estimates refused'
        elif near:
            level, message = DiagnosticStatus.WARN, 'near a singularity'
        else:
            level, message = DiagnosticStatus.OK, 'wrench estimate well conditioned'
        values = {
            'sigma_min': quality.sigma_min, 'condition_number': quality.condition,
            'near_singular': near, 'sigma_min_threshold': params['sigma_min_threshold'],
            'force_dead_band': params['force_dead_band'],
            'torque_dead_band': params['torque_dead_band'],
            'filter': 'none (the driver\'s, if any, comes before)', 'input': params['input_kind'],
            'estimates': quality.estimates, 'refused': quality.refused,
            'near_singular_estimates': quality.near_singular,
        }
        status = DiagnosticStatus(
            level=level, name=f'{NODE_NAME}: wrench estimate', message=message,
            hardware_id=self.robot.name,
            values=[KeyValue(key=key, value=str(value)) for key, value in values.items()],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_pub.publish(array)

    # -- report ------------------------------------------------------------------------------

    def report(self) -> dict:
        """Return the run report: counts, tracking error [m, rad], callback times [us].

        ``state_callback`` is the IK (and the command in ``command_on: state``),
        ``joint_state_callback`` the wrench estimate and the force (and the command in
        ``command_on: joint_states``), ``input_callback`` a driver's force input (empty
        otherwise), each as wall-clock and thread CPU time. ``force_bias``: the rest bias the
        zeroing measured and subtracts (:meth:`hvroc_ros.robot.bridge.RestBias.as_record`, with
        ``duration`` [s], and ``reference`` and ``drift`` [N] when ``reference_bias`` is set),
        None without zeroing.
        """
        bridge = self.bridge
        return {
            'forces': self.forces,
            'refusals': bridge.refusals,
            'ik_failures': bridge.ik_failures,
            'clamped': bridge.clamped,
            'slewed': bridge.slewed,
            'errors': self.errors,
            'stale_targets': self.stale_targets,
            'command_on': self.params['command_on'],
            'tracking': bridge.stats.summary(),
            'force_bias': self.force_bias,
            'wrench_quality': self.quality.summary(),
            **{
                f'{name}_callback': {'wall': wall.stats('us'), 'cpu': cpu.stats('us')}
                for name, (wall, cpu) in self.times.items()
            },
        }

    def destroy_node(self) -> None:
        """Write the run report (however the node stops), then destroy the node."""
        self.write_report()
        super().destroy_node()

    def write_report(self) -> None:
        """Log the report and write it to ``report_file`` if set."""
        report = self.report()
        tracking = report['tracking']
        self.get_logger().info(
            f'{report["forces"]} forces, {report["refusals"]} refused, {report["ik_failures"]} '
            f'IK failures; tracking along max {tracking["along_max"]:.3g} m, rms '
            f'{tracking["along_rms"]:.3g} m, across max {tracking["orthogonal_max"]:.3g} m, '
            f'orientation max {tracking["orientation_max"]:.3g} rad'
        )
        if self.params['report_file']:
            write_json(self.params['report_file'], report, indent=2)


def main(args: list[str] | None = None) -> None:
    """Run the node (``ros2 run hvroc_ros iiwa_admittance_bridge``).

    Exits with :data:`DRIVER_MISSING_EXIT` when the robot driver never appeared.
    """

    def drive(node: IiwaAdmittanceBridge, executor: Any) -> bool:
        if node.separate_input:  # a driver's clock: the loop asks not to be preempted
            request_realtime_priority(node, node.params['rt_prio'])
        return spin_connected(node, executor)

    try:
        run_node(IiwaAdmittanceBridge, args, drive)
    except DriverMissingError:
        sys.exit(DRIVER_MISSING_EXIT)


if __name__ == '__main__':
    main()
