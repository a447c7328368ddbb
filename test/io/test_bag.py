"""Bag io: real rclpy-serialised messages in, decoded values out through rosbags AND mcap_ros2."""

import array
import json
import os
import random
import shutil
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PointStamped, WrenchStamped
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime as T
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from hvroc_ros.io.bag import BagError, BagWriter, bag_info, read_messages, repair_bag
from hvroc_ros.io.bag_mcap import STATE_KEY
from hvroc_ros.io.qos import (
    dump_offered_qos,
    load_offered_qos,
    playback_qos,
    qos_from_dict,
    qos_from_rclpy,
    qos_to_dict,
    subscription_qos,
)
from hvroc_ros.ros.messages import qos_to_rclpy

REPO = Path(__file__).resolve().parents[2]
T0 = 1_700_000_000_000_000_000  # ns
INF = T(9223372036, 854775807)
# What discovery reports for a best-effort publisher (history unknown, depth 0, infinite times).
DISCOVERED = Qos(
    QosHistory.UNKNOWN,
    0,
    QosReliability.BEST_EFFORT,
    QosDurability.VOLATILE,
    INF,
    INF,
    QosLiveliness.AUTOMATIC,
    INF,
    False,
)
EVENTS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def joint_state(i, joints):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(T0 + i * 1_000_000, 10**9)
    msg.header.frame_id = 'world'
    msg.name = [f'j{k}' for k in range(joints)]
    msg.position = [0.001 * i + k for k in range(joints)]
    msg.velocity = [-0.5 * i - k for k in range(joints)]
    msg.effort = [1e-3 * k - i for k in range(joints)]
    return msg


def wrench(i, sign):
    msg = WrenchStamped()
    msg.header.frame_id = 'flange'
    msg.header.stamp.nanosec = i
    # float() matters: with ROS_PYTHON_CHECK_FIELDS unset, rclpy serialises an int as garbage
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = float(sign * i), 0.25, -3.5
    msg.wrench.torque.z = 1.0 / (i + 1)
    return msg


def target(i):
    msg = PointStamped()
    msg.header.frame_id = 'task'
    msg.point.x = 0.24 * (i % 2)
    return msg


def event(i):
    return String(data=json.dumps({'event': 'target_shown', 'trial': i, 'note': 'ä ✓'}))


def command(i):
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='joints', size=7, stride=7)]
    msg.data = [0.1 * i + k for k in range(7)]
    return msg


# topic, type, offered QoS, factory: the contract topics of the graph
CONTRACT = [
    (
        '/hvroc/state',
        'sensor_msgs/msg/JointState',
        [qos_profile_sensor_data],
        lambda i: joint_state(i, 1),
    ),
    (
        '/hvroc/human/wrench',
        'geometry_msgs/msg/WrenchStamped',
        [DISCOVERED],
        lambda i: wrench(i, 1),
    ),
    (
        '/hvroc/automation/wrench',
        'geometry_msgs/msg/WrenchStamped',
        [DISCOVERED],
        lambda i: wrench(i, -1),
    ),
    ('/hvroc/task/target', 'geometry_msgs/msg/PointStamped', [LATCHED_QOS], target),
    ('/hvroc/task/events', 'std_msgs/msg/String', [EVENTS_QOS, EVENTS_QOS], event),
    (
        '/iiwa/joint_states',
        'sensor_msgs/msg/JointState',
        [DISCOVERED],
        lambda i: joint_state(i, 7),
    ),
    ('/iiwa/forward_position_controller/commands', 'std_msgs/msg/Float64MultiArray', [], command),
]


def assert_same(expected, actual, where='msg'):
    """Field-by-field equality of an rclpy message and a rosbags / mcap_ros2 decoded one."""
    if hasattr(expected, 'get_fields_and_field_types'):
        for name in expected.get_fields_and_field_types():
            assert_same(getattr(expected, name), getattr(actual, name), f'{where}.{name}')
    elif isinstance(expected, list | tuple | array.array | np.ndarray):
        assert len(expected) == len(actual), (
            f'{where}: wrote {len(expected)} items, read {len(actual)}'
        )
        for k, (e, a) in enumerate(zip(expected, actual, strict=True)):
            assert_same(e, a, f'{where}[{k}]')
    else:
        assert expected == actual, f'{where}: wrote {expected!r}, read {actual!r}'


def write_contract_bag(path, n=50, **kwargs):
    """Write n messages per contract topic, interleaved 1 ms apart; return {topic: [(t, msg)]}."""
    written = {topic: [] for topic, *_ in CONTRACT}
    with BagWriter(path, custom_data={'sub': 'P07', 'ses': '01', 'run': '01'}, **kwargs) as bag:
        for topic, msgtype, qos, _ in CONTRACT:
            bag.add_connection(topic, msgtype, offered_qos=qos)
        for i in range(n):
            for k, (topic, _, _, make) in enumerate(CONTRACT):
                msg = make(i)
                t = T0 + i * 1_000_000 + k
                bag.write(topic, t, serialize_message(msg))
                written[topic].append((t, msg))
    return written


@pytest.fixture(scope='module')
def contract_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'run-01'
    return path, write_contract_bag(path)


# -- round trip -------------------------------------------------------------------------------


def test_read_messages_through_anyreader_gives_back_every_written_value(contract_bag):
    path, written = contract_bag
    got = {topic: [] for topic in written}
    for topic, t, msg in read_messages(path):
        got[topic].append((t, msg))
    for topic, items in written.items():
        assert [t for t, _ in got[topic]] == [t for t, _ in items], topic
        for (_, expected), (_, actual) in zip(items, got[topic], strict=True):
            assert_same(expected, actual, topic)
    only = list(read_messages(path, topics=['/hvroc/task/events']))
    assert [json.loads(m.data)['trial'] for _, _, m in only] == list(range(50))


def test_mcap_reader_with_mcap_ros2_decoder_gives_back_every_written_value(contract_bag):
    path, written = contract_bag
    with open(path / 'run-01_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert {s.name for s in summary.schemas.values()} == {t for _, t, _, _ in CONTRACT}
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        got = {topic: [] for topic in written}
        for decoded in reader.iter_decoded_messages():
            got[decoded.channel.topic].append((decoded.message.log_time, decoded.decoded_message))
            assert decoded.message.publish_time == decoded.message.log_time
    for topic, items in written.items():
        assert [t for t, _ in got[topic]] == [t for t, _ in items], topic
        for (_, expected), (_, actual) in zip(items, got[topic], strict=True):
            assert_same(expected, actual, topic)


def test_channels_carry_offered_qos_and_type_hash_as_rosbag2_writes_them(contract_bag):
    path, _ = contract_bag
    store = get_typestore(Stores.ROS2_JAZZY)
    with open(path / 'run-01_0.mcap', 'rb') as stream:
        reader = make_reader(stream)
        channels = {c.topic: c for c in reader.get_summary().channels.values()}
        embedded = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
    for topic, msgtype, qos, _ in CONTRACT:
        meta = channels[topic].metadata
        assert load_offered_qos(meta['offered_qos_profiles']) == [
            qos_from_rclpy(q) if not isinstance(q, Qos) else q for q in qos
        ]
        assert meta['topic_type_hash'] == store.hash_rihs01(msgtype)
    assert (
        channels['/iiwa/forward_position_controller/commands'].metadata['offered_qos_profiles']
        == '[]'
    )
    # rosbag2 writes the metadata record at open (provisional) and at close (final)
    assert len(embedded) == 2
    final = yaml.safe_load(embedded[-1].metadata['serialized_metadata'])
    on_disk = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert final == on_disk


def test_metadata_yaml_has_the_fields_jazzy_writes(contract_bag):
    path, written = contract_bag
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert list(info) == [
        'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
        'topics_with_message_count', 'compression_format', 'compression_mode',
        'relative_file_paths', 'files', 'custom_data', 'ros_distro',
    ]  # fmt: skip
    times = [t for items in written.values() for t, _ in items]
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['starting_time'] == {'nanoseconds_since_epoch': min(times)}
    assert info['duration'] == {'nanoseconds': max(times) - min(times)}
    assert info['message_count'] == len(times) == 7 * 50
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['relative_file_paths'] == ['run-01_0.mcap']
    assert info['files'] == [
        {
            'path': 'run-01_0.mcap',
            'starting_time': {'nanoseconds_since_epoch': min(times)},
            'duration': {'nanoseconds': max(times) - min(times)},
            'message_count': len(times),
        }
    ]
    assert info['custom_data'] == {'sub': 'P07', 'ses': '01', 'run': '01', STATE_KEY: 'closed'}
    store = get_typestore(Stores.ROS2_JAZZY)
    entries = {e['topic_metadata']['name']: e for e in info['topics_with_message_count']}
    assert list(entries) == [topic for topic, *_ in CONTRACT]
    for topic, msgtype, qos, _ in CONTRACT:
        entry = entries[topic]
        assert entry['message_count'] == 50
        meta = entry['topic_metadata']
        assert list(meta) == [
            'name',
            'type',
            'serialization_format',
            'offered_qos_profiles',
            'type_description_hash',
        ]
        assert (meta['type'], meta['serialization_format']) == (msgtype, 'cdr')
        assert meta['type_description_hash'] == store.hash_rihs01(msgtype)
        assert meta['type_description_hash'].startswith('RIHS01_')
        assert len(meta['offered_qos_profiles']) == len(qos)
    state_qos = entries['/hvroc/state']['topic_metadata']['offered_qos_profiles'][0]
    assert state_qos == {
        'history': 'keep_last', 'depth': 5, 'reliability': 'best_effort', 'durability': 'volatile',
        'deadline': {'sec': 0, 'nsec': 0}, 'lifespan': {'sec': 0, 'nsec': 0},
        'liveliness': 'system_default', 'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
        'avoid_ros_namespace_conventions': False,
    }  # fmt: skip
    wrench_qos = entries['/hvroc/human/wrench']['topic_metadata']['offered_qos_profiles'][0]
    assert wrench_qos['history'] == 'unknown' and wrench_qos['depth'] == 0
    assert wrench_qos['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert wrench_qos['liveliness'] == 'automatic'


def test_rosbags_reads_counts_and_qos_and_bag_info_agrees(contract_bag):
    path, _ = contract_bag
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        assert reader.message_count == 7 * 50
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
    info = bag_info(path)
    assert info.message_count == 7 * 50 and not info.needs_repair
    assert (info.version, info.storage_identifier, info.ros_distro) == (9, 'mcap', 'jazzy')
    assert info.start_ns == T0 and info.end_ns == T0 + 49 * 1_000_000 + 6
    for topic, msgtype, offered, _ in CONTRACT:
        expected = [q if isinstance(q, Qos) else qos_from_rclpy(q) for q in offered]
        assert qos[topic] == expected == list(info.topics[topic].offered_qos)
        assert counts[topic] == info.topics[topic].message_count == 50
        assert info.topics[topic].msgtype == msgtype


def test_empty_float64_sequences_from_rclpy_decode_despite_rosbags_padding_mismatch(tmp_path):
    # Fast-CDR pads an empty float64[] after its length; rosbags 0.11.9 alone rejects that.
    store = get_typestore(Stores.ROS2_JAZZY)
    sparse = JointState(name=['p'], position=[0.5])  # velocity = effort = []
    empty = Float64MultiArray()
    with pytest.raises(Exception, match='size mismatch'):
        store.deserialize_cdr(serialize_message(sparse), 'sensor_msgs/msg/JointState')
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_connection('/hvroc/state', 'sensor_msgs/msg/JointState')
        bag.add_connection(
            '/iiwa/forward_position_controller/commands', 'std_msgs/msg/Float64MultiArray'
        )
        bag.write('/hvroc/state', T0, serialize_message(sparse))
        bag.write('/iiwa/forward_position_controller/commands', T0 + 1, serialize_message(empty))
    (_, _, state), (_, _, cmd) = read_messages(tmp_path / 'bag')
    assert_same(sparse, state)
    assert_same(empty, cmd)


def test_a_bag_without_message_definitions_is_decoded_with_jazzys_types(tmp_path):
    # Bags recorded before Iron (and by other tools) carry no definitions; our own carry them,
    # so the Jazzy types are loaded only for such a bag.
    store = get_typestore(Stores.ROS2_JAZZY)
    sent = JointState(name=['p'], position=[0.25], velocity=[-1.5], effort=[3.0])
    bag = tmp_path / 'humble'
    with Writer(bag, version=8, storage_plugin=StoragePlugin.SQLITE3) as writer:
        connection = writer.add_connection(
            '/hvroc/state', 'sensor_msgs/msg/JointState', typestore=store
        )
        writer.write(connection, T0, serialize_message(sent))
    with sqlite3.connect(bag / 'humble.db3') as db:
        db.execute('DELETE FROM message_definitions')
    with pytest.raises(AnyReaderError, match='no type definitions'):
        AnyReader([bag]).open()
    [(topic, t, state)] = read_messages(bag)
    assert (topic, t) == ('/hvroc/state', T0)
    assert_same(sent, state)


# -- writer contract --------------------------------------------------------------------------


def test_writer_refuses_an_existing_directory_and_leaves_it_alone(tmp_path):
    path = tmp_path / 'run-01'
    path.mkdir()
    (path / 'keep.txt').write_text('precious')
    with pytest.raises(BagError, match='exists already; not overwriting'):
        BagWriter(path).open()
    assert [p.name for p in path.iterdir()] == ['keep.txt']
    assert (path / 'keep.txt').read_text() == 'precious'


def test_writer_rejects_bad_names_unknown_topics_and_use_after_close(tmp_path):
    bag = BagWriter(tmp_path / 'bag')
    with pytest.raises(BagError, match='not open'):
        bag.write('/a', 1, b'')
    with bag:
        with pytest.raises(BagError, match='absolute ROS name'):
            bag.add_connection('hvroc/state', 'sensor_msgs/msg/JointState')
        with pytest.raises(BagError, match='pkg/msg/Type'):
            bag.add_connection('/hvroc/state', 'sensor_msgs/JointState')
        with pytest.raises(BagError, match='unknown message type'):
            bag.add_connection('/x', 'hvroc_msgs/msg/Nope')
        with pytest.raises(BagError, match='type hash'):
            bag.add_connection('/x', 'std_msgs/msg/String', rihs01='RIHS01_' + '0' * 64)
        bag.add_connection('/hvroc/state', 'sensor_msgs/msg/JointState')
        with pytest.raises(BagError, match='already registered'):
            bag.add_connection('/hvroc/state', 'sensor_msgs/msg/JointState')
        with pytest.raises(BagError, match='not registered'):
            bag.write('/hvroc/other', 1, b'\0\1\0\0')
        with pytest.raises(BagError, match='timestamp_ns'):
            bag.write('/hvroc/state', 1.5, b'\0\1\0\0')
    with pytest.raises(BagError, match='closed'):
        bag.write('/hvroc/state', 1, b'')
    with pytest.raises(BagError, match='already opened'):
        bag.open()


def test_chunks_reach_the_disk_by_time_and_provisional_metadata_follows(tmp_path):
    path = tmp_path / 'bag'
    bag = BagWriter(path, flush_interval=0.1, metadata_interval=0.2)
    bag.open()
    try:
        info = bag_info(path)  # recognisable from the start
        assert info.needs_repair and info.message_count == 0 and info.version == 9
        bag.add_connection('/hvroc/state', 'sensor_msgs/msg/JointState')
        assert list(bag_info(path).topics) == ['/hvroc/state']
        for i in range(5):  # far below the 1 MiB chunk size: only the timer can flush these
            bag.write('/hvroc/state', T0 + i, serialize_message(joint_state(i, 1)))
        time.sleep(0.6)
        on_disk = 0
        with open(bag.mcap_path, 'rb') as stream:
            try:
                for record in StreamReader(stream, validate_crcs=True).records:
                    on_disk += isinstance(record, Message)
            except EndOfFile:
                pass  # no footer yet: the file is being written
        assert on_disk == 5
        assert bag_info(path).message_count == 5
    finally:
        bag.close()
    assert not bag_info(path).needs_repair


# -- repair -----------------------------------------------------------------------------------


def chunked_bag(path, chunks=6, per_chunk=100):
    """A closed bag with one chunk per explicit flush; return {index: t} of /hvroc/state."""
    with BagWriter(path, custom_data={'sub': 'P07'}) as bag:
        bag.add_connection('/hvroc/state', 'sensor_msgs/msg/JointState', offered_qos=[DISCOVERED])
        bag.add_connection('/hvroc/task/events', 'std_msgs/msg/String')
        for i in range(chunks * per_chunk):
            bag.write('/hvroc/state', T0 + i * 1_000_000, serialize_message(joint_state(i, 7)))
            if i % per_chunk == per_chunk - 1:
                bag.write('/hvroc/task/events', T0 + i * 1_000_000, serialize_message(event(i)))
                bag.flush()


def chunk_offsets(mcap_path):
    with open(mcap_path, 'rb') as stream:
        indexes = make_reader(stream).get_summary().chunk_indexes
    return sorted((c.chunk_start_offset, c.chunk_length) for c in indexes)


@pytest.fixture(scope='module')
def closed_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('chunked') / 'run-01'
    chunked_bag(path)
    return path


def torn_copy(closed_bag, dst, cut, keep_metadata):
    dst.mkdir()
    data = (closed_bag / 'run-01_0.mcap').read_bytes()[:cut]
    (dst / 'run-01_0.mcap').write_bytes(data)
    if keep_metadata:
        shutil.copy(closed_bag / 'metadata.yaml', dst / 'metadata.yaml')
    return data


@pytest.mark.parametrize('keep_metadata', [True, False])
@pytest.mark.parametrize(
    ('where', 'complete_chunks'), [('inside', 3), ('boundary', 4), ('index', 4)]
)
def test_repair_recovers_exactly_the_complete_chunks(
    closed_bag, tmp_path, where, complete_chunks, keep_metadata
):
    offsets = chunk_offsets(closed_bag / 'run-01_0.mcap')
    assert len(offsets) == 6
    start, length = offsets[3]
    cut = {'inside': start + length // 2, 'boundary': offsets[4][0], 'index': start + length + 5}[
        where
    ]
    dst = tmp_path / 'run-01'
    original = torn_copy(closed_bag, dst, cut, keep_metadata)

    summary = repair_bag(dst)

    assert summary.repaired and summary.rewritten == ('run-01_0.mcap',)
    assert (dst / 'run-01_0.mcap.orig').read_bytes() == original  # nothing is lost
    assert summary.skipped_chunks == 0 and summary.orphan_messages == 0
    assert 0 <= summary.dropped_bytes < length + 200
    states = [m for _, _, m in read_messages(dst, topics=['/hvroc/state'])]
    assert [round(m.position[0] * 1000) for m in states] == list(range(100 * complete_chunks))
    for i, msg in enumerate(states):
        assert_same(joint_state(i, 7), msg)
    assert len(list(read_messages(dst, topics=['/hvroc/task/events']))) == complete_chunks
    info = summary.info
    assert info.message_count == 101 * complete_chunks
    assert info.start_ns == T0 and info.duration_ns == (100 * complete_chunks - 1) * 1_000_000
    assert info.topics['/hvroc/state'].offered_qos == (DISCOVERED,)
    assert info.custom_data['sub'] == 'P07'  # from metadata.yaml or the embedded rosbag2 record
    assert info.custom_data[STATE_KEY] == 'repaired'
    with open(dst / 'run-01_0.mcap', 'rb') as stream:  # a proper MCAP again: summary and index
        summary_section = make_reader(stream).get_summary()
        assert summary_section.statistics.message_count == info.message_count
        assert summary_section.chunk_indexes
    assert repair_bag(dst).repaired is False  # idempotent


@pytest.mark.parametrize('keep_metadata', [True, False])
@pytest.mark.parametrize('cut', [0, 5, 100, 300, 'first chunk torn'])
def test_repair_of_a_bag_killed_before_its_first_chunk_is_refused_and_left_untouched(
    closed_bag, tmp_path, cut, keep_metadata
):
    if cut == 'first chunk torn':
        start, length = chunk_offsets(closed_bag / 'run-01_0.mcap')[0]
        cut = start + length - 1
    dst = tmp_path / 'run-01'
    torn_copy(closed_bag, dst, cut, keep_metadata)
    before = {p.name: p.read_bytes() for p in dst.iterdir()}
    with pytest.raises(BagError, match=rf'nothing recoverable, no complete message in '
                       rf'run-01_0\.mcap \({cut:,} bytes\); left untouched'):
        repair_bag(dst)
    assert {p.name: p.read_bytes() for p in dst.iterdir()} == before


def test_repair_leaves_a_complete_bag_alone_but_regenerates_missing_metadata(closed_bag, tmp_path):
    dst = tmp_path / 'run-01'
    shutil.copytree(closed_bag, dst)
    before = {p.name: p.read_bytes() for p in dst.iterdir()}
    assert repair_bag(dst).repaired is False
    assert {p.name: p.read_bytes() for p in dst.iterdir()} == before

    (dst / 'metadata.yaml').unlink()
    summary = repair_bag(dst)
    assert summary.repaired and summary.rewritten == () and summary.info.message_count == 606
    assert (dst / 'run-01_0.mcap').read_bytes() == before['run-01_0.mcap']
    assert summary.info.topics['/hvroc/state'].message_count == 600


def test_repair_skips_a_chunk_that_fails_its_crc_and_keeps_the_others(closed_bag, tmp_path):
    offsets = chunk_offsets(closed_bag / 'run-01_0.mcap')
    dst = tmp_path / 'run-01'
    data = bytearray(torn_copy(closed_bag, dst, offsets[5][0] + 100, keep_metadata=True))
    start, length = offsets[2]
    data[start + length - 10] ^= 0xFF  # one flipped bit pattern inside chunk 2's compressed data
    (dst / 'run-01_0.mcap').write_bytes(bytes(data))
    summary = repair_bag(dst)
    assert summary.skipped_chunks == 1
    states = [m for _, _, m in read_messages(dst, topics=['/hvroc/state'])]
    indices = [round(m.position[0] * 1000) for m in states]
    assert indices == [*range(200), *range(300, 500)]


def test_repair_never_overwrites_an_earlier_original(closed_bag, tmp_path):
    dst = tmp_path / 'run-01'
    torn_copy(
        closed_bag, dst, chunk_offsets(closed_bag / 'run-01_0.mcap')[2][0], keep_metadata=True
    )
    (dst / 'run-01_0.mcap.orig').write_bytes(b'older original')
    (dst / 'metadata.yaml.orig').write_text('older metadata')
    summary = repair_bag(dst)
    assert (dst / 'run-01_0.mcap.orig').read_bytes() == b'older original'
    assert (dst / 'metadata.yaml.orig').read_text() == 'older metadata'
    assert {p.name for p in summary.originals} == {'run-01_0.mcap.orig.1', 'metadata.yaml.orig.1'}
    assert summary.info.message_count == 202


def test_repair_refuses_what_is_not_a_bag(tmp_path):
    with pytest.raises(BagError, match='not a bag directory'):
        repair_bag(tmp_path / 'missing')
    with pytest.raises(BagError, match=r'no \.mcap file'):
        repair_bag(tmp_path)
    (tmp_path / 'x.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='not an MCAP file'):
        repair_bag(tmp_path)


CHILD = textwrap.dedent(
    """
    import json, os, sys, time
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from hvroc_ros.io.bag import BagWriter

    bag_dir, log_path = sys.argv[1], sys.argv[2]
    log = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
    with BagWriter(bag_dir, custom_data={'sub': 'P07'}) as bag:
        bag.add_connection('/hvroc/state', 'sensor_msgs/msg/JointState')
        bag.add_connection('/hvroc/task/events', 'std_msgs/msg/String')
        os.write(log, b'ready\\n')
        next_tick, i = time.perf_counter(), 0
        while True:
            t = time.time_ns()
            msg = JointState(name=['p'], position=[float(i)], velocity=[0.5], effort=[-1.0])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 10**9)
            bag.write('/hvroc/state', t, serialize_message(msg))
            if i % 100 == 0:
                event = String(data=json.dumps({'i': i}))
                bag.write('/hvroc/task/events', t, serialize_message(event))
            os.write(log, f'{i} {t}\\n'.encode())  # after write() returned: one syscall each
            i += 1
            next_tick += 1e-3  # 1 kHz
            delay = next_tick - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
    """
)


@pytest.mark.slow
def test_sigkill_loses_at_most_the_last_second_and_repair_recovers_the_rest(tmp_path):
    bag_dir, log_path = tmp_path / 'run-01', tmp_path / 'written.log'
    (tmp_path / 'child.py').write_text(CHILD)
    env = {**os.environ, 'PYTHONPATH': str(REPO)}
    child = subprocess.Popen(
        [sys.executable, str(tmp_path / 'child.py'), str(bag_dir), str(log_path)], env=env
    )
    try:
        deadline = time.monotonic() + 30
        while not (log_path.exists() and log_path.read_bytes().startswith(b'ready\n')):
            assert child.poll() is None, 'child died before it was ready'
            assert time.monotonic() < deadline, 'child did not start in 30 s'
            time.sleep(0.05)
        time.sleep(3.0 + random.random() * 0.5)  # any phase relative to the 0.5 s flushes
        assert bag_info(bag_dir).needs_repair  # provisional metadata while recording
        os.kill(child.pid, signal.SIGKILL)
    finally:
        if child.poll() is None:
            child.kill()
        child.wait()
    assert child.returncode == -signal.SIGKILL
    lines = log_path.read_bytes().split(b'\n')[1:-1]  # drop 'ready' and the (partial) last line
    written = [tuple(map(int, line.split())) for line in lines]
    assert len(written) > 2500, f'child wrote only {len(written)} messages in 3 s'
    size = (bag_dir / 'run-01_0.mcap').stat().st_size

    summary = repair_bag(bag_dir)

    assert (bag_dir / 'run-01_0.mcap.orig').stat().st_size == size
    recovered = [
        (t, int(m.position[0])) for _, t, m in read_messages(bag_dir, topics=['/hvroc/state'])
    ]
    indices = [i for _, i in recovered]
    assert indices == list(range(len(indices))), 'recovered messages must be a gap-free prefix'
    assert len(indices) <= len(written) + 1  # +1: written to the bag but killed before logging
    assert [t for t, _ in recovered[: len(written)]] == [t for _, t in written[: len(recovered)]]
    lost = written[len(indices) :]
    lost_s = (written[-1][1] - lost[0][1]) / 1e9 if lost else 0.0
    print(
        f'\nSIGKILL after {len(written)} logged writes: recovered {len(indices)}, '
        f'lost {len(lost)} = the last {lost_s:.3f} s'
    )
    assert lost_s <= 1.0, f'lost the last {lost_s:.3f} s ({len(lost)} messages)'
    events = [
        json.loads(m.data)['i']
        for _, _, m in read_messages(bag_dir, topics=['/hvroc/task/events'])
    ]
    assert events == list(range(0, 100 * len(events), 100))
    assert summary.info.message_count == len(indices) + len(events)
    with AnyReader([bag_dir], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        assert reader.message_count == summary.info.message_count


# -- QoS mapping ------------------------------------------------------------------------------


def test_qos_round_trips_between_rclpy_rosbags_and_yaml():
    for profile in (qos_profile_sensor_data, EVENTS_QOS, LATCHED_QOS):
        qos = qos_from_rclpy(profile)
        assert qos_from_dict(qos_to_dict(qos)) == qos
        assert qos_to_rclpy(qos) == profile
    assert load_offered_qos(dump_offered_qos([DISCOVERED, DISCOVERED])) == [DISCOVERED] * 2
    assert dump_offered_qos([]) == '[]' and load_offered_qos('[]') == load_offered_qos('') == []
    v8 = {
        **qos_to_dict(DISCOVERED),
        'history': 3,
        'reliability': 2,
        'durability': 2,
        'liveliness': 1,
    }
    assert qos_from_dict(v8) == DISCOVERED


def test_qos_of_a_discovered_publisher_becomes_a_usable_rclpy_profile():
    profile = qos_to_rclpy(DISCOVERED)
    assert profile.history == HistoryPolicy.KEEP_LAST and profile.depth == 10
    assert profile.reliability == ReliabilityPolicy.BEST_EFFORT
    assert profile.deadline.nanoseconds == 2**63 - 1
    assert qos_from_rclpy(profile).deadline == INF


def test_subscription_and_playback_qos_follow_rosbag2_adaptation():
    reliable = qos_from_rclpy(EVENTS_QOS)
    latched = qos_from_rclpy(LATCHED_QOS)
    assert subscription_qos([reliable, latched]).reliability == QosReliability.RELIABLE
    assert subscription_qos([reliable, latched]).durability == QosDurability.VOLATILE
    assert subscription_qos([latched]).durability == QosDurability.TRANSIENT_LOCAL
    assert subscription_qos([reliable, DISCOVERED]).reliability == QosReliability.BEST_EFFORT
    assert subscription_qos([]).reliability == QosReliability.RELIABLE
    assert playback_qos([latched, latched]) == latched._replace(depth=10)
    mixed = playback_qos([latched, DISCOVERED])
    assert (mixed.history, mixed.depth, mixed.reliability) == (
        QosHistory.KEEP_LAST,
        10,
        QosReliability.RELIABLE,
    )
