"""The bag side and the command's refusals, without a ROS graph (no rclpy.init anywhere here)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from sensor_msgs.msg import JointState

from hvroc_ros.cli import main as hvroc
from hvroc_ros.io.bag import BagError, BagWriter
from hvroc_ros.replay import BagSource, ReplayError
from hvroc_ros.ros.messages import qos_to_rclpy
from test.replay.bags import EVENTS, N_STATE, STATE, T0, WRENCH

REPO = Path(__file__).resolve().parents[2]


def test_source_streams_the_recorded_bytes_in_log_time_order(session_bag):
    source = BagSource(session_bag.path)
    assert [t.name for t in source.topics] == [WRENCH, STATE, EVENTS]
    assert source.start_ns == T0 and source.skipped == ()
    items = list(source.messages())
    assert [t for _, t, _ in items] == sorted(t for _, t, _ in items)
    assert len(items) == sum(len(v) for v in session_bag.written.values())
    states = [deserialize_message(data, JointState) for topic, _, data in items if topic == STATE]
    assert states == [msg for _, msg in session_bag.written[STATE]]
    later = list(source.messages(start_ns=T0 + 1_000_000_000))
    assert later[0][1] == T0 + 1_000_000_000 and len(later) == len(items) // 2


def test_source_offers_the_qos_ros2_bag_play_would(session_bag):
    topics = {t.name: t for t in BagSource(session_bag.path).topics}
    events = topics[EVENTS].qos
    assert (events.reliability, events.durability) == (
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL,
    )
    assert (events.history, events.depth) == (QosHistory.KEEP_LAST, 10)  # not the recorded 1000
    wrench = qos_to_rclpy(topics[WRENCH].qos)
    assert wrench.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos_to_rclpy(topics[STATE].qos).durability == DurabilityPolicy.VOLATILE
    assert topics[STATE].message_count == N_STATE


def test_topic_selection_and_unknown_topics(session_bag):
    source = BagSource(session_bag.path, topics=[STATE, EVENTS])
    assert {topic for topic, _, _ in source.messages()} == {STATE, EVENTS}
    with pytest.raises(ReplayError, match=rf'topic /hvroc/nope not in the bag; it has {WRENCH}, '
                       rf'{STATE}, {EVENTS}'):
        BagSource(session_bag.path, topics=[STATE, '/hvroc/nope'])


def test_bad_paths_are_refused_with_a_reason(tmp_path, session_bag):
    with pytest.raises(BagError, match='no such bag'):
        BagSource(tmp_path / 'missing')
    with pytest.raises(BagError, match=r'metadata\.yaml does not exist: not a rosbag2 bag'):
        BagSource(tmp_path)
    mcap = next(Path(session_bag.path).glob('*.mcap'))
    with pytest.raises(BagError, match=rf'is a file, not a rosbag2 bag directory \(pass the bag '
                       rf'directory {session_bag.path}\)'):
        BagSource(mcap)


def test_a_bag_still_being_recorded_is_refused(tmp_path):
    writer = BagWriter(tmp_path / 'live', fsync=False)
    writer.open()
    try:
        writer.add_connection(STATE, 'sensor_msgs/msg/JointState')
        with pytest.raises(BagError, match='not closed by its writer'):
            BagSource(tmp_path / 'live')
    finally:
        writer.close()
    assert BagSource(tmp_path / 'live').topics[0].name == STATE


def test_topics_of_unimportable_types_are_skipped_unless_asked_for(tmp_path):
    path = tmp_path / 'custom'
    with BagWriter(path, fsync=False) as writer:
        writer.add_connection('/lbr/state', 'hvroc_nonexistent_msgs/msg/State', msgdef='float64 x')
        writer.add_connection(STATE, 'sensor_msgs/msg/JointState')
        writer.write('/lbr/state', T0, b'\x00\x01\x00\x00' + bytes(8))
    source = BagSource(path)
    assert [t.name for t in source.topics] == [STATE] and source.skipped == ('/lbr/state',)
    with pytest.raises(ReplayError, match=r'cannot replay /lbr/state: message type '
                       r'hvroc_nonexistent_msgs/msg/State is not importable'):
        BagSource(path, topics=['/lbr/state'])
    only_custom = tmp_path / 'only-custom'
    with BagWriter(only_custom, fsync=False) as writer:
        writer.add_connection('/lbr/state', 'hvroc_nonexistent_msgs/msg/State', msgdef='float64 x')
    with pytest.raises(ReplayError, match=r'nothing to replay .* \(skipped /lbr/state\)'):
        BagSource(only_custom)


# -- the command's refusals: exit code 2 and one line -------------------------------------------


@pytest.mark.parametrize(
    ('argv', 'message'),
    [
        (['--rate', '0'], r'rate must be finite and > 0 \(2 plays twice as fast\), got 0.0'),
        (['--rate', '-2'], r'rate must be finite and > 0'),
        (['--rate', 'inf'], r'rate must be finite and > 0'),
        (['--topics', '/hvroc/stat'], rf'topic /hvroc/stat not in the bag; it has {WRENCH}, '),
        (['--start-offset', '5'], r'start offset 5 s is past the end of the bag'),
        (['--delay', '-1'], r'delay must be finite and >= 0 s'),
    ],
)
def test_command_refuses_bad_input_with_exit_code_2(session_bag, capsys, argv, message):
    assert hvroc(['replay', str(session_bag.path), *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('hvroc replay: error: '), captured.err
    assert re.search(message, lines[0]), lines[0]


def test_command_refuses_a_missing_bag_and_a_directory_that_is_not_one(tmp_path, capsys):
    assert hvroc(['replay', str(tmp_path / 'nope')]) == 2
    assert capsys.readouterr().err == f'hvroc replay: error: no such bag: {tmp_path / "nope"}\n'
    assert hvroc(['replay', str(tmp_path)]) == 2
    assert 'not a rosbag2 bag' in capsys.readouterr().err


def test_the_module_entry_point_exits_2_for_an_unknown_topic_and_a_bad_rate(session_bag):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    for argv, expected in (
        (['--topics', STATE, '/hvroc/nope'], f'topic /hvroc/nope not in the bag; it has {WRENCH}'),
        (['--rate', '-1'], 'rate must be finite and > 0'),
    ):
        done = subprocess.run(
            [sys.executable, '-m', 'hvroc_ros', 'replay', str(session_bag.path), *argv],
            capture_output=True,
            text=True,
            env=env,
            cwd=REPO,
            timeout=60,
        )
        assert done.returncode == 2, done
        assert done.stdout == ''
        assert done.stderr.startswith('hvroc replay: error: '), done.stderr
        assert expected in done.stderr, done.stderr
        assert done.stderr.count('\n') == 1
