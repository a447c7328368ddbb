"""Participant display node: falling blocks and the cursor, rendered at 60 Hz with pygame-ce.

Topics
------
``/hvroc/state`` (sensor_msgs/JointState, subscribed, best effort, depth 1)
    ``position[0]`` is the mass position p (world) [m]; only the newest is drawn.
``/hvroc/task/events`` (std_msgs/String, subscribed, reliable)
    JSON events of the task scheduler. ``{"phase": "announce", "trial": 3, "target": 0.12,
    "due": <ROS time s>, ...}`` adds (or replaces) the block of that trial. Other phases are
    ignored; malformed JSON or a malformed announce is logged once and ignored.
``/hvroc/display/flip`` (std_msgs/Header, published after every flip)
    ``stamp`` = ROS time right after ``flip()`` returned, ``frame_id`` = frame number (from 0),
    so display pacing and latency can be computed from the bag.

The node runs its own loop (:meth:`DisplayNode.run`): it services ROS callbacks with
``spin_once`` until the next frame deadline of a :class:`~hvroc_ros.display.scene.FramePacer`,
then draws the newest state, flips, publishes the flip stamp and optionally dumps a PNG. No
geometry lives here; it is all in :mod:`hvroc_ros.display.scene`.

Run with ``python -m hvroc_ros.display.node --ros-args -p mode:=windowed``.
"""

import json
import math
import signal
import time
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from hvroc_ros.display.render import MODES, Renderer
from hvroc_ros.display.scene import (
    DEFAULT_RATE_HZ,
    Block,
    FramePacer,
    SceneConfig,
    SceneError,
    block_from_event,
    build_scene,
    prune_blocks,
)
from hvroc_ros.nodes._ros import EVENTS_TOPIC, STATE_TOPIC

FLIP_TOPIC = '/hvroc/display/flip'

# Only the newest state matters for drawing (docs/study_notes.md §3.2).
STATE_QOS = QoSProfile(
    history=QoSHistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=QoSReliabilityPolicy.BEST_EFFORT,
    durability=QoSDurabilityPolicy.VOLATILE,
)
# Announcements must not be lost; 100 covers any burst the scheduler sends.
EVENTS_QOS = QoSProfile(
    history=QoSHistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=QoSReliabilityPolicy.RELIABLE,
    durability=QoSDurabilityPolicy.VOLATILE,
)
# One second of flips at 60 Hz.
FLIP_QOS = QoSProfile(
    history=QoSHistoryPolicy.KEEP_LAST,
    depth=60,
    reliability=QoSReliabilityPolicy.RELIABLE,
    durability=QoSDurabilityPolicy.VOLATILE,
)


def _float_descriptor(description: str, low: float, high: float) -> ParameterDescriptor:
    return ParameterDescriptor(
        description=description,
        read_only=True,
        floating_point_range=[FloatingPointRange(from_value=low, to_value=high)],
    )


def _int_descriptor(description: str, low: int, high: int) -> ParameterDescriptor:
    return ParameterDescriptor(
        description=description,
        read_only=True,
        integer_range=[IntegerRange(from_value=low, to_value=high, step=1)],
    )


class DisplayNode(Node):
    """Falling-block participant display (see the module docstring for its topics).

    Parameters are read-only (set at launch): ``width_px``, ``height_px`` [px], ``span_m`` [m],
    ``fall_time_s``, ``linger_s`` [s], ``block_width_m`` [m], ``rate_hz`` [Hz], ``mode``
    (headless/windowed/fullscreen), ``vsync``, ``png_dir`` (empty: no dumps) and ``png_every``
    (dump every k-th frame; 0: none).

    Raises
    ------
    SceneError, RenderError
        If a parameter is inconsistent or the display cannot be opened.
    """

    def __init__(self, *, node_name: str = 'display', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        try:
            self._setup()
        except Exception:
            Node.destroy_node(self)  # no display yet; free the node's handles, then re-raise
            raise

    def _setup(self) -> None:
        defaults = SceneConfig()
        self._config = SceneConfig(
            width_px=self._declare(
                'width_px', defaults.width_px, _int_descriptor('Display width [px]', 64, 7680)
            ),
            height_px=self._declare(
                'height_px', defaults.height_px, _int_descriptor('Display height [px]', 64, 4320)
            ),
            span_m=self._declare(
                'span_m',
                defaults.span_m,
                _float_descriptor('World width shown across the screen [m]', 0.01, 10.0),
            ),
            fall_time_s=self._declare(
                'fall_time_s',
                defaults.fall_time_s,
                _float_descriptor('Time a block is visible before it is due [s]', 0.05, 60.0),
            ),
            linger_s=self._declare(
                'linger_s',
                defaults.linger_s,
                _float_descriptor('Time a landed block stays on the axis [s]', 0.0, 60.0),
            ),
            block_width_m=self._declare(
                'block_width_m',
                defaults.block_width_m,
                _float_descriptor('Block width in world units [m]', 0.001, 1.0),
            ),
        )
        rate_hz = self._declare(
            'rate_hz', DEFAULT_RATE_HZ, _float_descriptor('Target frame rate [Hz]', 1.0, 240.0)
        )
        mode = self._declare(
            'mode',
            'headless',
            ParameterDescriptor(
                description='Display mode',
                read_only=True,
                additional_constraints=f'one of: {", ".join(MODES)}',
            ),
        )
        vsync = self._declare(
            'vsync',
            False,
            ParameterDescriptor(
                description='Wait for the vertical blank on flip (windowed/fullscreen only)',
                read_only=True,
            ),
        )
        png_dir = self._declare(
            'png_dir',
            '',
            ParameterDescriptor(
                description='Directory for PNG frame dumps (empty: no dumps)', read_only=True
            ),
        )
        self._png_every = self._declare(
            'png_every',
            0,
            _int_descriptor('Dump every k-th frame as PNG (0: none) [frames]', 0, 1_000_000),
        )
        self._png_dir = Path(png_dir) if png_dir and self._png_every else None
        if self._png_dir is not None:
            self._png_dir.mkdir(parents=True, exist_ok=True)

        self._pacer = FramePacer(rate_hz)
        self._renderer = Renderer(
            self._config, mode=mode, vsync=vsync, caption='hvroc participant display'
        )
        self._blocks: dict[int, Block] = {}
        self._cursor_m: float | None = None
        self._state_received_s: float | None = None  # time.monotonic() of the newest state
        self._warned: set[str] = set()
        self._ignored_events = 0
        self._stop = False

        self.create_subscription(JointState, STATE_TOPIC, self._on_state, STATE_QOS)
        self.create_subscription(String, EVENTS_TOPIC, self._on_event, EVENTS_QOS)
        self._flip_pub = self.create_publisher(Header, FLIP_TOPIC, FLIP_QOS)
        self.get_logger().info(
            f'display: {self._config.width_px}x{self._config.height_px} px {mode}, '
            f'vsync {vsync}, {rate_hz:g} Hz, span {self._config.span_m:g} m, fall '
            f'{self._config.fall_time_s:g} s, linger {self._config.linger_s:g} s, png '
            f'{self._png_dir or "off"} every {self._png_every}'
        )

    def _declare(self, name: str, default: Any, descriptor: ParameterDescriptor) -> Any:
        return self.declare_parameter(name, default, descriptor).value

    def _warn_once(self, key: str, message: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(f'{message} (further ones are ignored silently)')

    def _on_state(self, msg: JointState) -> None:
        if not msg.position or not math.isfinite(msg.position[0]):
            self._warn_once('state', f'ignoring {STATE_TOPIC} without a finite position[0]')
            return
        self._cursor_m = float(msg.position[0])
        self._state_received_s = time.monotonic()

    def _on_event(self, msg: String) -> None:
        try:
            event = json.loads(msg.data)
        except json.JSONDecodeError as exc:
            self._ignored_events += 1
            self._warn_once(
                'json', f'ignoring malformed task event JSON ({exc}): {msg.data[:80]!r}'
            )
            return
        try:
            block = block_from_event(event)
        except SceneError as exc:
            self._ignored_events += 1
            self._warn_once('event', f'ignoring task event: {exc}')
            return
        if block is not None:
            self._blocks[block.trial] = block

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def render_frame(self) -> None:
        """Draw the newest state and blocks, flip, publish the flip stamp, dump a PNG if due."""
        now_s = self._now_s()
        kept = prune_blocks(self._config, list(self._blocks.values()), now_s)
        self._blocks = {b.trial: b for b in kept}
        scene = build_scene(self._config, cursor_m=self._cursor_m, blocks=kept, now_s=now_s)
        self._renderer.draw(scene)
        self._renderer.flip()
        flip_s = time.monotonic()
        stamp = self.get_clock().now().to_msg()
        timing = self._pacer.frame_done(flip_s=flip_s, data_stamp_s=self._state_received_s)
        self._flip_pub.publish(Header(stamp=stamp, frame_id=str(timing.frame)))
        if self._png_dir is not None and timing.frame % self._png_every == 0:
            self._renderer.save_png(self._png_dir / f'frame_{timing.frame:06d}.png')
        if self._renderer.quit_requested():
            self.get_logger().info('display window closed')
            self._stop = True

    def run(self) -> None:
        """Render until the context shuts down or the window is closed."""
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        try:
            self._pacer.start(time.monotonic())
            while self.context.ok() and not self._stop:
                wait_s = self._pacer.wait_time(time.monotonic())
                if wait_s > 0.0:
                    executor.spin_once(timeout_sec=wait_s)
                    continue
                executor.spin_once(timeout_sec=0.0)
                self.render_frame()
        finally:
            self.log_summary()
            executor.remove_node(self)
            executor.shutdown()

    @property
    def stop_requested(self) -> bool:
        """Whether :meth:`request_stop` was called or the window was closed."""
        return self._stop

    def request_stop(self) -> None:
        """Ask :meth:`run` to return after the current frame (safe from a signal handler)."""
        self._stop = True

    def summary(self) -> dict[str, float]:
        """Frame statistics so far (see :meth:`FramePacer.summary`) plus ignored events."""
        return self._pacer.summary() | {'ignored_events': self._ignored_events}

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


def _stop_on_signals(node: DisplayNode) -> None:
    """Make SIGINT/SIGTERM end the render loop between frames; a second one interrupts."""

    def handler(signum: int, frame: Any) -> None:
        if node.stop_requested:
            raise KeyboardInterrupt
        node.request_stop()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def main(args: list[str] | None = None) -> None:
    """Entry point: ``rclpy.init``, run the display, clean up (the Jazzy demos' form).

    rclpy's own signal handlers are not installed. Instead SIGINT (what ``ros2 launch`` and
    Ctrl-C send) and SIGTERM only ask the loop to stop after the current frame, so the context
    is still valid when the frame summary is logged, and no ``KeyboardInterrupt`` can land inside
    rclpy's message conversion.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = DisplayNode()
        _stop_on_signals(node)
        node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
