"""Read rosbag2 bags (any rosbag2 bag rosbags accepts, ours included) without a ROS install.

Messages are decoded by ``rosbags`` (``AnyReader``, from the bag's own message definitions, or
from the Jazzy typestore for a bag that has none). rclpy and rosbags serialise with different
CDR padding, so compare decoded values, never bytes.

Padding pitfall [checked here]: Fast-CDR (rclpy, i.e. what the ROS graph sends) aligns an EMPTY
sequence of 8-byte elements (``JointState.velocity = []``, ``Float64MultiArray.data = []``) after
its length field; rosbags 0.11.9 does not, so ``deserialize_cdr`` fails with "CDR message size
mismatch". ``mcap_ros2`` and rclpy read both forms. :func:`read_messages` therefore decodes such a
message with ``mcap_ros2``'s public decoder and gives it the rosbags message type, so every
message of a topic has the same class whatever its bytes.
"""

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rosbags.interfaces import Nodetype

from hvroc_ros.io.bag_mcap import STATE_KEY, BagError, BagTopic
from hvroc_ros.io.qos import QosError, load_offered_qos


@dataclass(frozen=True)
class BagInfo:
    """What ``metadata.yaml`` says about a bag (``ros2 bag info`` in a dataclass).

    Attributes
    ----------
    path : pathlib.Path
        Bag directory.
    version : int
        Metadata version (9 for Jazzy).
    storage_identifier : str
        ``mcap`` or ``sqlite3``.
    message_count : int
        Total messages.
    start_ns, end_ns, duration_ns : int
        First and last receive time [ns] and their difference.
    topics : dict of str to BagTopic
        Per topic: type, count, offered QoS, type hash.
    files : tuple of str
        ``relative_file_paths``.
    custom_data : dict of str to str
        rosbag2 ``custom_data``.
    ros_distro : str
        Distro that wrote the bag.
    """

    path: Path
    version: int
    storage_identifier: str
    message_count: int
    start_ns: int
    end_ns: int
    duration_ns: int
    topics: dict[str, BagTopic]
    files: tuple[str, ...]
    custom_data: dict[str, str] = field(default_factory=dict)
    ros_distro: str = ''

    @property
    def needs_repair(self) -> bool:
        """True if our writer did not close this bag (``custom_data`` still says ``recording``)."""
        return self.custom_data.get(STATE_KEY) == 'recording'


def load_metadata(path: str | Path) -> dict[str, Any]:
    """Return the ``rosbag2_bagfile_information`` mapping of ``<path>/metadata.yaml``.

    Raises
    ------
    BagError
        If the file is missing or is not rosbag2 metadata.
    """
    meta_path = Path(path) / 'metadata.yaml'
    try:
        content = yaml.safe_load(meta_path.read_text(encoding='utf-8'))
    except FileNotFoundError:
        raise BagError(
            f'{meta_path} does not exist: not a rosbag2 bag, or its writer was killed before '
            'writing it (run repair_bag on the directory)'
        ) from None
    except (OSError, yaml.YAMLError) as exc:
        raise BagError(f'cannot read {meta_path}: {exc}') from None
    if not isinstance(content, Mapping) or 'rosbag2_bagfile_information' not in content:
        raise BagError(f'{meta_path} has no rosbag2_bagfile_information section')
    return dict(content['rosbag2_bagfile_information'])


def bag_info(path: str | Path) -> BagInfo:
    """Summarise a bag from its ``metadata.yaml`` (works on a provisional one too).

    Raises
    ------
    BagError
        If the metadata is missing or malformed.
    """
    meta = load_metadata(path)
    try:
        topics = {}
        for entry in meta.get('topics_with_message_count') or []:
            tm = entry['topic_metadata']
            topics[tm['name']] = BagTopic(
                name=tm['name'],
                msgtype=tm['type'],
                offered_qos=tuple(load_offered_qos(tm.get('offered_qos_profiles'))),
                type_description_hash=tm.get('type_description_hash') or '',
                message_count=int(entry['message_count']),
                serialization_format=tm.get('serialization_format', 'cdr'),
            )
        start = int(meta['starting_time']['nanoseconds_since_epoch'])
        duration = int(meta['duration']['nanoseconds'])
        return BagInfo(
            path=Path(path),
            version=int(meta['version']),
            storage_identifier=str(meta.get('storage_identifier') or ''),
            message_count=int(meta['message_count']),
            start_ns=start,
            end_ns=start + duration,
            duration_ns=duration,
            topics=topics,
            files=tuple(meta.get('relative_file_paths') or ()),
            custom_data=dict(meta.get('custom_data') or {}),
            ros_distro=str(meta.get('ros_distro') or ''),
        )
    except (KeyError, TypeError, ValueError, QosError) as exc:
        raise BagError(f'{Path(path) / "metadata.yaml"} is malformed: {exc!r}') from None


# rosbags' numeric arrays are numpy arrays of these; strings and messages stay lists.
_NUMPY_TYPES = {
    'bool': np.bool_, 'byte': np.uint8, 'char': np.uint8, 'int8': np.int8, 'uint8': np.uint8,
    'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32, 'uint32': np.uint32,
    'int64': np.int64, 'uint64': np.uint64, 'float32': np.float32, 'float64': np.float64,
}


class _PaddingFallback:
    """Decode Fast-CDR bytes that rosbags rejects with ``mcap_ros2``, as rosbags messages."""

    def __init__(self, typestore: Any) -> None:  # rosbags Typestore
        self._typestore = typestore
        self._factory = DecoderFactory()
        self._decoders: dict[str, Any] = {}

    def deserialize(self, raw: bytes, msgtype: str, msgdef: str) -> object:
        if msgtype not in self._decoders:
            text = msgdef or self._typestore.generate_msgdef(msgtype, ros_version=2)[0]
            # the factory caches its decoders by schema id: one id per type
            schema_id = len(self._decoders) + 1
            schema = Schema(id=schema_id, name=msgtype, encoding='ros2msg', data=text.encode())
            self._decoders[msgtype] = self._factory.decoder_for('cdr', schema)
        return self._message(self._decoders[msgtype](raw), msgtype)

    def _message(self, decoded: Any, msgtype: str) -> object:
        _, fields = self._typestore.fielddefs[msgtype]
        values = {name: self._value(getattr(decoded, name), kind) for name, kind in fields}
        return self._typestore.types[msgtype](**values)

    def _value(self, value: Any, kind: tuple) -> Any:
        nodetype, details = kind
        if nodetype == Nodetype.NAME:
            return self._message(value, details)
        if nodetype in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            (item_type, item_details), _ = details
            if item_type == Nodetype.BASE and item_details[0] in _NUMPY_TYPES:
                return np.array(value, dtype=_NUMPY_TYPES[item_details[0]])
            return [self._value(item, (item_type, item_details)) for item in value]
        return value


def read_messages(
    path: str | Path, topics: Iterable[str] | None = None, *, require: bool = True
) -> Iterator[tuple[str, int, Any]]:
    """Yield ``(topic, receive time [ns], decoded message)`` in receive-time order.

    Parameters
    ----------
    path : str or pathlib.Path
        Bag directory.
    topics : iterable of str, optional
        Only these topics; all if None. Reading fewer topics decodes fewer messages.
    require : bool
        A requested topic the bag lacks is an error; with False it is left out.

    Yields
    ------
    tuple
        Topic name, log time [ns] and the message as a rosbags dataclass (numeric arrays are
        numpy arrays).

    Raises
    ------
    BagError
        If the bag cannot be opened (e.g. a killed writer: run ``repair_bag``) or, with
        ``require``, a requested topic is not in the bag.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError
    from rosbags.typesys import Stores, get_typestore

    bag = Path(path)
    wanted = None if topics is None else set(topics)
    try:
        try:
            reader = AnyReader([bag])
            reader.open()
        except AnyReaderError:
            # A bag without message definitions (another recorder's) is read with Jazzy's
            # types; loading them costs more than reading a session's bag, which has its own.
            reader = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY))
            reader.open()
    except (AnyReaderError, ReaderError, FileNotFoundError) as exc:
        raise BagError(
            f'cannot open bag {bag}: {exc} (for a crashed recording: repair_bag)'
        ) from exc
    try:
        if require and wanted is not None and (missing := wanted - set(reader.topics)):
            raise BagError(
                f'topics {sorted(missing)} are not in {bag}; it has {sorted(reader.topics)}'
            )
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        fallback = _PaddingFallback(reader.typestore)
        for connection, timestamp, raw in reader.messages(connections=connections):
            try:
                message = reader.deserialize(raw, connection.msgtype)
            except AnyReaderError as exc:
                try:
                    message = fallback.deserialize(raw, connection.msgtype, connection.msgdef.data)
                except Exception:  # report rosbags' own error instead
                    raise BagError(
                        f'cannot decode a {connection.msgtype} message on {connection.topic} '
                        f'at {timestamp} ns: {exc}'
                    ) from exc
            yield connection.topic, timestamp, message
    finally:
        reader.close()
