"""rosbag2-on-MCAP conventions of Jazzy: metadata.yaml (v9), channel metadata, one MCAP file.

The format layer shared by :class:`~hvroc_ros.io.bag_writer.BagWriter` (live recording) and
:func:`~hvroc_ros.io.bag_repair.repair_bag` (rewriting a torn file). Written with
``mcap.writer.Writer`` (see :mod:`hvroc_ros.io.bag_writer` for why not rosbags' writer).

What Jazzy's rosbag2 writes and this module reproduces (ros2/rosbag2, branch jazzy:
rosbag2_storage/bag_metadata.hpp and rosbag2_storage_mcap/src/mcap_storage.cpp):

- ``metadata.yaml`` with ``rosbag2_bagfile_information``: version 9, ``storage_identifier: mcap``,
  duration / starting_time in ns, message_count, topics_with_message_count (name, type, cdr,
  offered_qos_profiles as a v9 list, type_description_hash), empty compression fields,
  relative_file_paths, files, custom_data, ros_distro; sequences indented like yaml-cpp.
- MCAP: header profile ``ros2``; ``ros2msg`` schema per type; ``cdr`` channel per topic with
  metadata ``offered_qos_profiles`` (YAML string) and ``topic_type_hash``; a ``rosbag2`` metadata
  record with ``serialized_metadata``; chunks with CRC, message indexes, summary and statistics.
"""

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from errno import EEXIST
from pathlib import Path
from typing import IO, Any, NamedTuple

import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Qos

from hvroc_ros import __version__
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.files import FileError, open_private
from hvroc_ros.io.qos import dump_offered_qos, qos_to_dict

METADATA_VERSION = 9
STORAGE_IDENTIFIER = 'mcap'
ROS_DISTRO = 'jazzy'
STATE_KEY = 'hvroc_recording_state'  # custom_data key: 'recording', 'closed' or 'repaired'
COMPRESSION = {
    'none': CompressionType.NONE,
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
}


class BagError(HvrocError, RuntimeError):
    """A bag cannot be created, written, read or repaired; the message says which and why."""


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag as ``metadata.yaml`` lists it.

    Attributes
    ----------
    name : str
        Absolute topic name, e.g. ``/hvroc/state``.
    msgtype : str
        ``pkg/msg/Type``.
    offered_qos : tuple of rosbags.interfaces.Qos
        The publishers' offered profiles.
    type_description_hash : str
        REP-2011 ``RIHS01_<hex>``, or empty.
    message_count : int
        Messages on this topic.
    serialization_format : str
        Always ``cdr`` here.
    """

    name: str
    msgtype: str
    offered_qos: tuple[Qos, ...] = ()
    type_description_hash: str = ''
    message_count: int = 0
    serialization_format: str = 'cdr'


class BagFileStats(NamedTuple):
    """Per-file entry of ``metadata.yaml`` ``files``: name, first and last log time [ns], count."""

    path: str
    start_ns: int
    end_ns: int
    message_count: int


class _IndentedDumper(yaml.SafeDumper):
    """Indent block sequences under their key, as yaml-cpp (rosbag2) does."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)


def build_metadata(
    *,
    topics: Sequence[BagTopic],
    files: Sequence[BagFileStats],
    custom_data: Mapping[str, str] | None = None,
    ros_distro: str = ROS_DISTRO,
) -> dict[str, Any]:
    """Return the content of ``metadata.yaml`` (key ``rosbag2_bagfile_information``), version 9.

    ``starting_time`` is the first log time, ``duration`` last minus first (0 for an empty bag).
    """
    counted = [f for f in files if f.message_count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    info = {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.message_count for f in files),
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.msgtype,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': [qos_to_dict(q) for q in t.offered_qos],
                    'type_description_hash': t.type_description_hash,
                },
                'message_count': t.message_count,
            }
            for t in topics
        ],
        'compression_format': '',  # MCAP chunk compression is internal to the storage plugin
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [
            {
                'path': f.path,
                'starting_time': {'nanoseconds_since_epoch': f.start_ns if f.message_count else 0},
                'duration': {'nanoseconds': f.end_ns - f.start_ns if f.message_count else 0},
                'message_count': f.message_count,
            }
            for f in files
        ],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ros_distro,
    }
    return {'rosbag2_bagfile_information': info}


def dump_yaml(data: object) -> str:
    """Dump ``data`` in block style, keys in insertion order, sequences indented like rosbag2."""
    return yaml.dump(data, Dumper=_IndentedDumper, sort_keys=False, default_flow_style=False)


class McapBagFile:
    """One MCAP file of a bag with rosbag2 conventions; not thread-safe (see :class:`BagWriter`).

    Creates ``path`` exclusively (mode 0o600) and never overwrites, unless given ``stream``: the
    repair tool writes into :func:`~hvroc_ros.io.files.atomic_writer`'s stream, which it then owns
    (:meth:`finish` leaves it open).
    """

    def __init__(
        self,
        path: Path,
        *,
        compression: str = 'zstd',
        chunk_size: int = 1 << 20,
        stream: IO[bytes] | None = None,
    ) -> None:
        if compression not in COMPRESSION:
            raise BagError(
                f'compression must be one of {sorted(COMPRESSION)}, got {compression!r}'
            )
        self.path = path
        self._owns_stream = stream is None
        if stream is None:
            try:
                stream = open_private(path, 'xb')
            except FileError as error:
                if error.errno == EEXIST:
                    raise BagError(f'{path} exists already, not overwriting') from None
                raise
        self.stream = stream
        self._writer = McapWriter(
            self.stream, chunk_size=chunk_size, compression=COMPRESSION[compression]
        )
        self._writer.start(profile='ros2', library=f'hvroc_ros/{__version__} mcap-python')
        self._schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.topics: dict[str, BagTopic] = {}
        self.counts: dict[str, int] = {}
        self.start_ns = 2**63 - 1
        self.end_ns = 0
        self.message_count = 0

    def add_topic(self, topic: BagTopic, schema_encoding: str, schema_data: bytes) -> int:
        """Register schema (once per type) and channel; return the channel id."""
        if topic.name in self.channels:
            raise BagError(f'topic {topic.name!r} is already registered in {self.path.name}')
        schema_id = self._schemas.get(topic.msgtype)
        if schema_id is None:
            schema_id = self._writer.register_schema(topic.msgtype, schema_encoding, schema_data)
            self._schemas[topic.msgtype] = schema_id
        metadata = {
            'offered_qos_profiles': dump_offered_qos(topic.offered_qos),
            'topic_type_hash': topic.type_description_hash,
        }
        channel_id = self._writer.register_channel(
            topic.name, topic.serialization_format, schema_id, metadata
        )
        self.channels[topic.name] = channel_id
        self.topics[topic.name] = topic
        self.counts[topic.name] = 0
        return channel_id

    def write(
        self, topic: str, log_time: int, data: bytes, publish_time: int, seq: int = 0
    ) -> None:
        """Append one message (the chunk is closed by size or by :meth:`flush`)."""
        self._writer.add_message(self.channels[topic], log_time, data, publish_time, seq)
        self.counts[topic] += 1
        self.message_count += 1
        if log_time < self.start_ns:
            self.start_ns = log_time
        if log_time > self.end_ns:
            self.end_ns = log_time

    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the OS (no fsync)."""
        self._writer.flush()

    def add_rosbag2_metadata(self, metadata: Mapping[str, Any]) -> None:
        """Write a ``rosbag2`` metadata record (``serialized_metadata``, as rosbag2 does)."""
        text = dump_yaml(metadata['rosbag2_bagfile_information'])
        self._writer.add_metadata('rosbag2', {'serialized_metadata': text})

    def stats(self) -> BagFileStats:
        """Name, first/last log time and message count so far."""
        return BagFileStats(self.path.name, self.start_ns, self.end_ns, self.message_count)

    def topic_list(self) -> list[BagTopic]:
        """Return the registered topics with their current message counts."""
        return [replace(t, message_count=self.counts[n]) for n, t in self.topics.items()]

    def finish(self, metadata: Mapping[str, Any], *, fsync: bool = True) -> None:
        """Write the final ``rosbag2`` record, summary and footer; close the file if it owns it."""
        self.add_rosbag2_metadata(metadata)
        self._writer.finish()
        self.stream.flush()
        if fsync:
            os.fsync(self.stream.fileno())
        if self._owns_stream:
            self.stream.close()
