"""display: the participant's falling blocks and cursor, drawn with pygame-ce.

Topics (names and QoS from :mod:`hvroc_ros.contract`)
------------------------------------------------------
``/hvroc/state`` (subscribed, ``contract.DRAW_QOS``)
    ``position[0]`` is the mass position p (world) [m]; a drawing needs only the newest.
``/hvroc/task/events`` (subscribed, ``contract.EVENTS`` QoS: latched)
    Decoded by :func:`hvroc_ros.contract.decode_event`; an ``announce`` adds (or replaces) the
    block of its trial, other phases are ignored. The latched QoS hands a display that starts
    after the scheduler the announcements it missed. An invalid event is counted and logged
    once.
``/hvroc/display/flip`` (published after every flip, ``contract.FLIP_QOS``)
    ``stamp`` = ROS time right after ``flip()`` returned, ``frame_id`` = frame number (from 0),
    so display pacing and latency can be computed from the bag.
``/hvroc/human/wrench`` (published every ``dt`` in a pilot session, ``pilot_input`` not ``none``)
    The pilot's force on the handle, stamped with the ROS time of the reading: the window owns
    the pointer, keys and gamepad events, so the display is the input node too. The mappings
    (mouse spring-damper, gamepad axis, key ramp) are :mod:`hvroc_ros.display.pilot_input`; the
    handle's p and v are the newest state's (``initial_position`` and 0 before the first), and
    the force is published from the start so that the sim's first step already has an input.

Before the first state the display shows the block's instructions (``instructions_file``, by
``condition``; :func:`~hvroc_ros.display.scene.instructions_for`). With a person at the screen
(a pilot, or a participant at the robot: ``start_on_key``) the display subscribes to
``/hvroc/state`` only once a key is pressed: the sim waits for that subscription (the node
table waits for the display when no simulated participant runs), so the block starts when the
person is ready. With the simulated participant the display subscribes at once and the
instructions pass by themselves.

Parameters are declared from :data:`PARAMETERS` with their defaults in the ``/**/display`` block
of ``config/session.yaml``, as for every node. The node runs its own loop
(:meth:`DisplayNode.run`): it services ROS callbacks with ``spin_once`` until the next frame
deadline of a :class:`~hvroc_ros.display.scene.FramePacer`, then draws, flips, publishes the
flip stamp and optionally dumps a PNG. The geometry is in :mod:`hvroc_ros.display.scene`.

Run with ``ros2 run hvroc_ros hvroc_display --ros-args -p mode:=windowed`` (or
``python -m hvroc_ros.display.node``).
"""

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.executors import Executor
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from hvroc_ros import contract
from hvroc_ros.display.pilot_input import INPUTS, PilotInput
from hvroc_ros.display.render import MODES, Renderer
from hvroc_ros.display.scene import (
    Block,
    FramePacer,
    SceneConfig,
    block_from_event,
    build_scene,
    instructions_for,
    instructions_scene,
    prune_blocks,
)
from hvroc_ros.io.files import private_dir, write_json
from hvroc_ros.io.node_config import read_instructions
from hvroc_ros.ros.bus import BusNode, NodeBase
from hvroc_ros.ros.messages import EVENTS_QOS, qos_profile, wrench_message
from hvroc_ros.ros.params import Param, declare_parameters, log_parameters
from hvroc_ros.ros.spin import run_node, stop_on_signals
from hvroc_ros.trial.timing import DurationRecorder, LoopTimer

NODE_NAME = 'display'
SCENE_PARAMETERS = (
    Param('width_px', 'Display width [px]', 64, 7680),
    Param('height_px', 'Display height [px]', 64, 4320),
    Param('span_m', 'World width shown across the screen [m]', 0.01, 10.0),
    Param('fall_time_s', 'Time a block is visible before it is due [s]', 0.05, 60.0),
    Param('linger_s', 'Time a landed block stays on the axis [s]', 0.0, 60.0),
    Param('block_width_m', 'Block width in world units [m]', 0.001, 1.0),
)
PARAMETERS = (
    *SCENE_PARAMETERS,
    Param('rate_hz', 'Target frame rate [Hz]', 1.0, 240.0),
    Param('mode', 'Display mode', choices=MODES),
    Param('vsync', 'Wait for the vertical blank on flip (windowed/fullscreen only)'),
    Param('png_dir', 'Directory for PNG frame dumps (empty: no dumps)'),
    Param('png_every', 'Dump every k-th frame as PNG (0: none) [frames]', 0, 1_000_000),
    Param('report_file', 'JSON flip-timing report written when the node stops (empty: none)'),
    Param('condition', 'Condition of the block (its instructions)', choices=contract.CONDITIONS),
    Param('instructions_file', 'Instructions YAML (empty: config/instructions.yaml)'),
    Param('start_on_key', 'Hold the instructions until a key is pressed (a person is there)'),
    Param('dt', 'Sample time of the pilot input, the study rate [s]', 1e-4, 1.0),
    Param('initial_position', 'Handle position before the first state [m]', -10.0, 10.0),
    Param('pilot_input', 'Pilot input device (none: no force published)',
          choices=('none', *INPUTS)),
    *(Param(name, description, low, high) for name, description, low, high in (
        ('mouse_stiffness', 'Mouse coupling stiffness k, pointer to handle [N/m]', 1.0, 1e5),
        ('mouse_damping', 'Mouse coupling damping b on the handle velocity [N s/m]', 0.0, 1e4),
        ('gamepad_force', 'Force at full gamepad axis deflection [N]', 1.0, 1e4),
        ('gamepad_deadzone', 'Gamepad axis dead zone (|axis| below: 0 N) [-]', 0.0, 0.9),
        ('key_force', 'Force with an arrow key held [N]', 1.0, 1e4),
        ('key_ramp_s', 'Arrow key force ramp time, 0 to key_force [s]', 0.001, 10.0),
    )),
)


class DisplayNode(NodeBase):
    """Falling-block participant display (see the module docstring for its topics).

    Raises
    ------
    ParameterError, SceneError, RenderError
        If a parameter is outside its choices or inconsistent, or the display cannot be opened.
    """

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        try:
            self._setup()
        except Exception:
            NodeBase.destroy_node(self)  # no display yet; free the node's handles, then re-raise
            raise

    def _setup(self) -> None:
        params = declare_parameters(self, PARAMETERS)
        log_parameters(self, PARAMETERS, params)
        self._config = SceneConfig(**{spec.name: params[spec.name] for spec in SCENE_PARAMETERS})
        self._png_every = params['png_every']
        png_dir = params['png_dir']
        self._png_dir = Path(png_dir) if png_dir and self._png_every else None
        if self._png_dir is not None:
            private_dir(self._png_dir)

        self._pacer = FramePacer(params['rate_hz'])
        self._report_file = params['report_file']
        # Flip times against their deadlines (a frame a period late is a late frame, as a
        # deadline miss of the sim's loop) and the age of the state each flip showed.
        self._flips = LoopTimer(round(self._pacer.period_s * 1e9))
        self._data_age = DurationRecorder()
        kind = None if params['pilot_input'] == 'none' else params['pilot_input']
        self._renderer = Renderer(
            self._config,
            mode=params['mode'],
            vsync=params['vsync'],
            caption='hvroc participant display',
            pilot_input=kind,
        )
        self.get_logger().info(
            f'display open: {params["mode"]} on SDL\'s {self._renderer.driver} video driver'
        )
        self._blocks: dict[int, Block] = {}
        self._cursor_m: float | None = None
        self._handle = (params['initial_position'], 0.0)  # p [m], v [m/s] the pilot pushes
        self._state_received_s: float | None = None  # time.monotonic() of the newest state
        self._warned: set[str] = set()
        self._ignored_events = 0
        self._closed = False  # the participant closed the window
        self._instructions = instructions_for(
            read_instructions(params['instructions_file'] or None), params['condition']
        )
        self._state_sub = None
        if not params['start_on_key']:
            self._subscribe_state()
        self.create_subscription(String, contract.EVENTS.name, self._on_event, EVENTS_QOS)
        self._flip_pub = self.create_publisher(
            Header, contract.DISPLAY_FLIP.name, qos_profile(contract.DISPLAY_FLIP.qos)
        )
        self._pilot = None if kind is None else PilotInput(
            kind, **{name: params[name] for name in (
                'mouse_stiffness', 'mouse_damping', 'gamepad_force', 'gamepad_deadzone',
                'key_force', 'key_ramp_s',
            )}, width_px=self._config.width_px, span_m=self._config.span_m,
        )
        if self._pilot is not None:
            self._force = 0.0
            self._wrench_pub = self.create_publisher(
                WrenchStamped, contract.HUMAN_WRENCH.name, qos_profile(contract.HUMAN_WRENCH.qos)
            )
            self._input_period_s = params['dt']
            self.create_timer(self._input_period_s, self._publish_force)

    def _subscribe_state(self) -> None:
        self._state_sub = self.create_subscription(
            JointState, contract.STATE.name, self._on_state, qos_profile(contract.DRAW_QOS)
        )

    def _warn_once(self, key: str, message: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(f'{message} (further ones are ignored silently)')

    def _on_state(self, msg: JointState) -> None:
        if not msg.position or not math.isfinite(msg.position[0]):
            self._warn_once(
                'state', f'ignoring {contract.STATE.name} without a finite position[0]'
            )
            return
        self._cursor_m = float(msg.position[0])
        self._state_received_s = time.monotonic()
        if msg.velocity and math.isfinite(msg.velocity[0]):
            self._handle = (self._cursor_m, float(msg.velocity[0]))

    def _publish_force(self) -> None:
        """Read the pilot's input, map it to a force and publish it (the timer, every dt)."""
        assert self._pilot is not None
        self._force = self._pilot.force(
            self._renderer.read_input(), self._force, *self._handle, self._input_period_s
        )
        self._wrench_pub.publish(wrench_message(self.get_clock().now().nanoseconds, self._force))

    def _on_event(self, msg: String) -> None:
        try:
            event = contract.decode_event(msg.data)
        except contract.EventError as exc:
            self._ignored_events += 1
            self._warn_once('event', f'ignoring task event: {exc}: {msg.data[:80]!r}')
            return
        block = block_from_event(event)
        if block is not None:
            self._blocks[block.trial] = block

    @property
    def blocks(self) -> tuple[Block, ...]:
        """The announced blocks not yet pruned, by trial."""
        return tuple(self._blocks[trial] for trial in sorted(self._blocks))

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds / contract.NS_PER_S

    def render_frame(self) -> None:
        """Draw the newest state and blocks, flip, publish the flip stamp, dump a PNG if due."""
        now_s = self._now_s()
        kept = prune_blocks(self._config, list(self._blocks.values()), now_s)
        self._blocks = {b.trial: b for b in kept}
        pilot = self._pilot is not None
        if self._cursor_m is None:  # the block has not started: its instructions
            scene = instructions_scene(self._config, self._instructions, now_s=now_s, pilot=pilot)
        else:
            scene = build_scene(
                self._config, cursor_m=self._cursor_m, blocks=kept, now_s=now_s, pilot=pilot
            )
        self._renderer.draw(scene)
        deadline_s = self._pacer.deadline_s
        self._renderer.flip()
        flip_s = time.monotonic()
        stamp = self.get_clock().now().to_msg()
        timing = self._pacer.frame_done(flip_s=flip_s, data_stamp_s=self._state_received_s)
        self._flips.record(round(flip_s * 1e9), round(deadline_s * 1e9))
        if not math.isnan(timing.data_age_s):
            self._data_age.record(round(timing.data_age_s * 1e9))
        self._flip_pub.publish(Header(stamp=stamp, frame_id=str(timing.frame)))
        if self._png_dir is not None and timing.frame % self._png_every == 0:
            self._renderer.save_png(self._png_dir / f'frame_{timing.frame:06d}.png')
        if self._renderer.quit_requested():
            self.get_logger().info('display window closed')
            self._closed = True
        if self._state_sub is None and self._renderer.key_pressed:
            self.get_logger().info('key pressed on the instructions screen: starting the block')
            self._subscribe_state()

    def run(self, executor: Executor, stop_asked: Callable[[], bool] = lambda: False) -> None:
        """Render until the context shuts down, the window closes or ``stop_asked()`` is true.

        Logs the frame summary and writes the flip report either way.
        """
        try:
            self._pacer.start(time.monotonic())
            while self.context.ok() and not self._closed and not stop_asked():
                wait_s = self._pacer.wait_time(time.monotonic())
                if wait_s > 0.0:
                    executor.spin_once(timeout_sec=wait_s)
                    continue
                executor.spin_once(timeout_sec=0.0)
                self.render_frame()
        finally:
            self.log_summary()
            if self._report_file:
                write_json(self._report_file, self.flip_report(), indent=2)

    def summary(self) -> dict[str, float]:
        """Frame statistics so far (see :meth:`FramePacer.summary`) plus ignored events."""
        return self._pacer.summary() | {'ignored_events': self._ignored_events}

    def flip_report(self) -> dict[str, Any]:
        """Return the flip timing for the run report (``session.json`` telemetry ``display``).

        ``frames`` and the measured ``rate_hz``; ``flips``: the intervals between flips and each
        flip's lateness after its frame deadline (median / p99 / max [ms]) with ``misses``, the
        late frames (a period or more late); ``data_age``: at each flip, the age of the newest
        state drawn (count, median / p99 / max [ms]); ``stale`` frames (data older than a
        period), ``ignored_events``.
        """
        summary = self.summary()
        return {
            'frames': summary['frames'],
            'rate_hz': summary['rate_hz'] if math.isfinite(summary['rate_hz']) else None,
            'flips': self._flips.stats().as_dict(),
            'data_age': self._data_age.stats('ms'),
            'stale': summary['stale'],
            'ignored_events': summary['ignored_events'],
        }

    def log_summary(self) -> None:
        """Log the frame statistics: frames, rate, data age, stale frames, ignored events."""
        s = self.summary()
        self.get_logger().info(
            f'display summary: {s["frames"]} frames, {s["rate_hz"]:.2f} Hz, max data age '
            f'{1e3 * s["max_data_age_s"]:.2f} ms, {s["stale"]} stale, {s["skipped"]} skipped, '
            f'{s["ignored_events"]} task events ignored'
        )

    def destroy_node(self) -> None:
        """Close the display, then destroy the node."""
        self._renderer.close()
        super().destroy_node()


def _render(node: BusNode, executor: Executor) -> bool:
    """Drive the display: SIGINT/SIGTERM end the loop between frames; a second one interrupts.

    :func:`~hvroc_ros.ros.spin.stop_on_signals` replaces rclpy's handlers, so the context is
    still valid when the frame summary is logged and no ``KeyboardInterrupt`` lands inside
    rclpy's message conversion.
    """
    assert isinstance(node, DisplayNode)
    node.run(executor, stop_on_signals())
    return True


def main(args: list[str] | None = None) -> None:
    """Run the node (``ros2 run hvroc_ros hvroc_display``)."""
    run_node(DisplayNode, args, _render)


if __name__ == '__main__':
    main()
