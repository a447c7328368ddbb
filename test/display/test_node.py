"""DisplayNode over real DDS: its own process, headless, fed a state and an announce event.

The node runs as ``python -m hvroc_ros.display.node`` (as in the study); this process publishes
``/hvroc/state`` at 200 Hz and task events, and records ``/hvroc/display/flip``. A display started
in-process after the announcements checks the latched events QoS.
"""

import json
import os
import re
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ['SDL_VIDEODRIVER'] = 'dummy'
os.environ.setdefault('SDL_AUDIODRIVER', 'disk')

import rclpy
from PIL import Image
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from hvroc_ros import contract
from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.display.node import NODE_NAME, PARAMETERS, SCENE_PARAMETERS, DisplayNode
from hvroc_ros.display.scene import Block, SceneConfig, SceneError, world_to_px_x
from hvroc_ros.ros.messages import EVENTS_QOS, qos_profile
from hvroc_ros.ros.params import node_defaults

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
SHIPPED = node_defaults(NODE_NAME)
CONFIG = SceneConfig(
    **{spec.name: SHIPPED[spec.name] for spec in SCENE_PARAMETERS}
    | {'width_px': 480, 'height_px': 360, 'fall_time_s': 2.0, 'linger_s': 5.0}
)
STATE_TOPIC = contract.STATE.name
EVENTS_TOPIC = contract.EVENTS.name
FLIP_TOPIC = contract.DISPLAY_FLIP.name
CURSOR_M = -0.06
TARGET_M = 0.12
STATE_PERIOD_S = 0.005
MEASURE_S = 1.2


def _spin_until(executor, condition, timeout_s):
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
    return condition()


def _stamp_s(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def _start_display(png_dir):
    env = dict(os.environ, PYTHONUNBUFFERED='1', PYTHONPATH=str(REPO))
    overrides = {
        'width_px': CONFIG.width_px,
        'height_px': CONFIG.height_px,
        'fall_time_s': CONFIG.fall_time_s,
        'linger_s': CONFIG.linger_s,
        'png_dir': png_dir,
        'png_every': 6,
    }
    command = [sys.executable, '-m', 'hvroc_ros.display.node', '--ros-args']
    for name, value in overrides.items():
        command += ['-p', f'{name}:={value}']
    return subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=REPO
    )


def _trial(index, target_m, *, due_s):
    due_ns = round(due_s * contract.NS_PER_S)
    return {
        'trial': index,
        'start': -target_m,
        'target': target_m,
        'condition': 'human',
        'step': index * 150,
        'due': due_ns / contract.NS_PER_S,
        'due_ns': due_ns,
        'samples': 100,
        'dt': 0.01,
        'analysed': False,
    }


def test_display_node_flips_at_60_hz_and_draws_the_block(tmp_path):
    png_dir = tmp_path / 'frames'
    process = _start_display(png_dir)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('display_test_feeder', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    flips = []  # (stamp s, frame)
    states = []  # publish time (ROS time s)
    output = ''
    try:
        node.create_subscription(
            Header,
            FLIP_TOPIC,
            lambda m: flips.append((_stamp_s(m.stamp), int(m.frame_id))),
            qos_profile(contract.FLIP_QOS),
        )
        state_pub = node.create_publisher(JointState, STATE_TOPIC, qos_profile(contract.DRAW_QOS))
        event_pub = node.create_publisher(String, EVENTS_TOPIC, EVENTS_QOS)

        def publish_state():
            stamp = node.get_clock().now()
            state_pub.publish(
                JointState(header=Header(stamp=stamp.to_msg()), name=['p'], position=[CURSOR_M])
            )
            states.append(stamp.nanoseconds * 1e-9)

        assert _spin_until(
            executor,
            lambda: (
                flips and event_pub.get_subscription_count() and state_pub.get_subscription_count()
            ),
            20.0,
        ), 'display node did not come up'

        now_s = node.get_clock().now().nanoseconds * 1e-9
        event_pub.publish(String(data='{not json'))
        event_pub.publish(String(data='[also not an event'))
        event_pub.publish(String(data=json.dumps({'phase': 'reached', 'trial': 2})))
        announce = _trial(3, TARGET_M, due_s=now_s + 1.8)
        event_pub.publish(String(data=contract.encode_event('announce', announce)))
        node.create_timer(STATE_PERIOD_S, publish_state)
        first_new = len(flips)
        start = time.monotonic()
        while time.monotonic() - start < MEASURE_S:
            executor.spin_once(timeout_sec=0.01)
        window = flips[first_new:]
    finally:
        process.send_signal(signal.SIGINT)
        try:
            output, _ = process.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            output, _ = process.communicate()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)

    assert process.returncode == 0, output

    # Frame rate from the flip stamps over about one second: 60 Hz within 20 %.
    stamps = [stamp for stamp, _ in window]
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    frames = [frame for _, frame in window]
    assert frames == list(range(frames[0], frames[0] + len(frames))), 'flip messages lost'
    assert 48.0 <= rate <= 72.0, f'{rate:.1f} Hz'

    # Data age end to end (state published -> frame flipped), from the stamps alone.
    ages = []
    for stamp in stamps:
        published = [t for t in states if t <= stamp]
        if published:
            ages.append(stamp - published[-1])
    assert len(ages) > 0.8 * len(stamps)
    median_age = statistics.median(ages)
    print(
        f'flip rate {rate:.2f} Hz over {len(stamps)} frames; end-to-end state age median '
        f'{1e3 * median_age:.2f} ms, max {1e3 * max(ages):.2f} ms'
    )
    assert median_age < 1.0 / 60.0

    # The node's own summary (receipt -> flip) and the tolerant event parsing.
    summary = re.search(
        r'display summary: (\d+) frames, ([\d.]+) Hz, max data age ([\d.]+) ms, '
        r'(\d+) stale, (\d+) skipped, (\d+) task events ignored',
        output,
    )
    assert summary, output
    print(f'node summary: {summary.group(0)}')
    assert int(summary.group(6)) == 3
    assert int(summary.group(4)) <= 0.1 * int(summary.group(1)), 'too many stale frames'
    assert output.count('ignoring task event: not JSON') == 1
    assert output.count('ignoring task event') == 1

    # The newest dumped frame shows the block above its column and the cursor on the axis.
    dumps = sorted(png_dir.glob('frame_*.png'))
    assert dumps, 'no PNG dumped'
    with Image.open(dumps[-1]) as image:
        pixels = image.convert('RGB').load()
        assert image.size == (CONFIG.width_px, CONFIG.height_px)
    column = round(world_to_px_x(CONFIG, TARGET_M))
    block_rows = [y for y in range(CONFIG.height_px) if pixels[column, y] == CONFIG.palette.block]
    assert block_rows, 'block not drawn in its column'
    assert CONFIG.top_margin_px <= min(block_rows) and max(block_rows) < CONFIG.axis_y_px
    assert len(block_rows) == CONFIG.block_height_px
    cursor = (round(world_to_px_x(CONFIG, CURSOR_M)), CONFIG.axis_y_px)
    assert pixels[cursor] == CONFIG.palette.cursor


@pytest.fixture
def context():
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.shutdown(context=context)


def test_parameters_have_descriptors_with_units_and_shipped_defaults(context):
    node = DisplayNode(context=context)
    try:
        assert node.get_name() == NODE_NAME == 'display'
        for spec in PARAMETERS:
            assert node.get_parameter(spec.name).value == SHIPPED[spec.name], spec.name
        for name, unit in [
            ('width_px', '[px]'),
            ('span_m', '[m]'),
            ('fall_time_s', '[s]'),
            ('linger_s', '[s]'),
            ('rate_hz', '[Hz]'),
            ('png_every', '[frames]'),
        ]:
            descriptor = node.describe_parameter(name)
            assert unit in descriptor.description, name
            assert descriptor.read_only
        assert 'headless' in node.describe_parameter('mode').additional_constraints
        assert node.summary()['frames'] == 0
    finally:
        node.destroy_node()


def test_bad_parameters_refused(context):
    with pytest.raises(InvalidParameterValueException, match='width_px out of range'):
        DisplayNode(context=context, parameter_overrides=[Parameter('width_px', value=32)])
    with pytest.raises(SceneError, match='no room to fall'):
        DisplayNode(context=context, parameter_overrides=[Parameter('height_px', value=130)])
    with pytest.raises(ParameterError, match=r"display\.mode: expected one of .* got 'vr'"):
        DisplayNode(context=context, parameter_overrides=[Parameter('mode', value='vr')])


def test_display_started_after_the_announcements_still_gets_them(context):
    """The scheduler's events are latched: a late display draws the blocks announced before it."""
    scheduler = rclpy.create_node('late_display_test_scheduler', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(scheduler)
    display = None
    try:
        events = scheduler.create_publisher(String, EVENTS_TOPIC, EVENTS_QOS)
        now_s = scheduler.get_clock().now().nanoseconds / contract.NS_PER_S
        targets = (-0.12, 0.12, 0.0)
        for index, target in enumerate(targets):
            fields = _trial(index, target, due_s=now_s + 30.0 + index)
            events.publish(String(data=contract.encode_event('announce', fields)))
        executor.spin_once(timeout_sec=0.2)
        assert events.get_subscription_count() == 0, 'the display must start after the events'

        display = DisplayNode(context=context)
        executor.add_node(display)
        assert _spin_until(executor, lambda: len(display.blocks) == len(targets), 20.0), (
            display.blocks
        )
        assert display.blocks == tuple(
            Block(i, target, _trial(i, target, due_s=now_s + 30.0 + i)['due'])
            for i, target in enumerate(targets)
        )
        assert display.summary()['ignored_events'] == 0
    finally:
        executor.shutdown()
        if display is not None:
            display.destroy_node()
        scheduler.destroy_node()
