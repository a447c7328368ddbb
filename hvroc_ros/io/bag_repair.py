"""Make a bag whose writer was killed readable again, keeping the original bytes.

A killed :class:`~hvroc_ros.io.bag_writer.BagWriter` leaves an MCAP file without summary and
footer, usually ending in a torn chunk, plus a provisional ``metadata.yaml``. :func:`repair_bag`
scans the file record by record (a record counts only if all its bytes are present; a chunk only
if it also decompresses and, when it carries one, matches its CRC), rewrites every recovered
schema, channel and message into a fresh MCAP with summary and indexes, renames the original to
``<name>.orig`` and regenerates ``metadata.yaml`` (old one kept as ``metadata.yaml.orig``).
A bag that is already complete is left alone; only a missing or provisional ``metadata.yaml`` is
regenerated. A torn bag without a single complete message is refused and left untouched: a
rewrite would only replace its bytes with an empty bag. Nothing is ever overwritten.

:func:`needs_repair` tells such a bag from a closed one, :func:`require_closed` refuses it with the
command that repairs it (readers call it before any work), and :func:`repair_if_needed` is what the
session runner calls after a recorder died.
"""

import os
import struct
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, replace
from io import BytesIO
from pathlib import Path
from typing import Any

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from hvroc_ros.io.bag_mcap import (
    ROS_DISTRO,
    STATE_KEY,
    BagError,
    BagFileStats,
    BagTopic,
    McapBagFile,
    build_metadata,
    dump_yaml,
)
from hvroc_ros.io.bag_reader import BagInfo, bag_info, load_metadata
from hvroc_ros.io.files import atomic_writer, write_text
from hvroc_ros.io.qos import QosError, load_offered_qos

_MAGIC = b'\x89MCAP0\r\n'
_FOOTER_RECORD = 1 + 8 + 20  # opcode, length, summary_start, summary_offset_start, summary_crc
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_METADATA, _OP_DATA_END = 12, 15


@dataclass(frozen=True)
class RepairSummary:
    """Outcome of :func:`repair_bag`.

    Attributes
    ----------
    path : pathlib.Path
        Bag directory.
    repaired : bool
        False if the bag was complete and its metadata final (nothing was touched).
    info : BagInfo
        The bag as its (new) ``metadata.yaml`` describes it.
    rewritten : tuple of str
        MCAP files that were rewritten.
    originals : tuple of pathlib.Path
        Kept originals (``*.mcap.orig``, ``metadata.yaml.orig``).
    dropped_bytes : int
        Bytes after the last complete record (the torn tail that could not be used).
    skipped_chunks : int
        Complete chunks that failed to decompress or their CRC check.
    orphan_messages : int
        Messages whose channel or schema record was not recoverable.
    """

    path: Path
    repaired: bool
    info: BagInfo
    rewritten: tuple[str, ...] = ()
    originals: tuple[Path, ...] = ()
    dropped_bytes: int = 0
    skipped_chunks: int = 0
    orphan_messages: int = 0


class _Scanner:
    """Lenient sequential reader of an MCAP data section; stops at the first torn record."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.size = path.stat().st_size
        self.good_end = 0
        self.skipped_chunks = 0
        self.compression = ''

    def records(self) -> Iterator[McapRecord]:
        with self.path.open('rb') as stream:
            magic = stream.read(len(_MAGIC))
            if not magic:
                return  # killed before the header reached the disk
            if magic != _MAGIC[: len(magic)]:
                raise BagError(f'{self.path} is not an MCAP file (bad magic {magic!r})')
            if len(magic) < len(_MAGIC):
                return
            self.good_end = stream.tell()
            while True:
                head = stream.read(9)
                if len(head) < 9:
                    return
                opcode, length = struct.unpack('<BQ', head)
                if opcode in (_OP_DATA_END, _OP_FOOTER) or length > self.size - stream.tell():
                    return  # end of the data section, or a torn record
                body = stream.read(length)
                records = self._parse(opcode, body)
                if records is None:
                    return  # a complete but unreadable record: keep what came before it
                self.good_end = stream.tell()
                yield from records

    def _parse(self, opcode: int, body: bytes) -> list[McapRecord] | None:
        data = ReadDataStream(BytesIO(body))
        if opcode == _OP_CHUNK:
            try:
                chunk = Chunk.read(data)
                records = breakup_chunk(chunk, validate_crc=True)
            except Exception:  # untrusted bytes: zstd/lz4/CRC/struct errors all mean "bad chunk"
                self.skipped_chunks += 1
                return []
            self.compression = self.compression or chunk.compression or 'none'
            return records
        try:
            if opcode == _OP_MESSAGE:
                return [Message.read(data, len(body))]
            reader = {
                _OP_HEADER: Header,
                _OP_SCHEMA: Schema,
                _OP_CHANNEL: Channel,
                _OP_METADATA: Metadata,
            }.get(opcode)
            return [reader.read(data)] if reader else []
        except (McapError, struct.error, UnicodeDecodeError):
            return None


def _is_complete(path: Path) -> bool:
    size = path.stat().st_size
    if size < 2 * len(_MAGIC) + _FOOTER_RECORD:
        return False
    with path.open('rb') as stream:
        stream.seek(size - len(_MAGIC) - _FOOTER_RECORD)
        tail = stream.read()
    return tail[0] == _OP_FOOTER and tail.endswith(_MAGIC)


def free_name(path: Path) -> Path:
    """Return ``path`` or the first free ``path.1``, ``path.2``, ...: nothing is overwritten."""
    candidate, index = path, 0
    while candidate.exists():
        index += 1
        candidate = path.with_name(f'{path.name}.{index}')
    return candidate


def _topic(channel: Channel, schema: Schema) -> BagTopic:
    try:
        qos = tuple(load_offered_qos(channel.metadata.get('offered_qos_profiles')))
    except QosError:
        qos = ()
    return BagTopic(
        name=channel.topic,
        msgtype=schema.name,
        offered_qos=qos,
        type_description_hash=channel.metadata.get('topic_type_hash', ''),
        serialization_format=channel.message_encoding,
    )


def _rosbag2_record(record: Metadata) -> dict[str, Any] | None:
    if record.name != 'rosbag2' or 'serialized_metadata' not in record.metadata:
        return None
    try:
        content = yaml.safe_load(record.metadata['serialized_metadata'])
    except yaml.YAMLError:
        return None
    return content if isinstance(content, dict) else None


@dataclass
class _FileResult:
    stats: BagFileStats
    topics: list[BagTopic]
    embedded: dict[str, Any] | None
    rewritten: bool = False
    original: Path | None = None
    dropped_bytes: int = 0
    skipped_chunks: int = 0
    orphans: int = 0


def _summarise_complete(path: Path) -> _FileResult | None:
    """Topics and counts from the summary of a complete file; None if it has no statistics."""
    with path.open('rb') as stream:
        reader = make_reader(stream)
        try:
            summary = reader.get_summary()
            embedded = [m for r in reader.iter_metadata() if (m := _rosbag2_record(r))]
        except (McapError, struct.error, ValueError):
            return None
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    topics = []
    for channel_id, channel in summary.channels.items():
        schema = summary.schemas.get(channel.schema_id)
        if schema is not None:
            count = stats.channel_message_counts.get(channel_id, 0)
            topics.append(replace(_topic(channel, schema), message_count=count))
    count = stats.message_count
    file_stats = BagFileStats(path.name, stats.message_start_time, stats.message_end_time, count)
    return _FileResult(file_stats, topics, embedded[-1] if embedded else None)


def _rewrite(path: Path, custom_data: Mapping[str, str], ros_distro: str) -> _FileResult:
    scanner = _Scanner(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, str] = {}
    embedded = None
    orphans = 0
    out: McapBagFile | None = None
    with atomic_writer(path) as stream:  # the original is renamed away just before the replace
        for record in scanner.records():
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel) and record.id not in channels:
                schema = schemas.get(record.schema_id)
                if schema is None:
                    continue
                out = out or McapBagFile(
                    path, compression=scanner.compression or 'zstd', stream=stream
                )
                out.add_topic(_topic(record, schema), schema.encoding, schema.data)
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                topic = channels.get(record.channel_id)
                if topic is None:
                    orphans += 1
                    continue
                out.write(
                    topic, record.log_time, record.data, record.publish_time, record.sequence
                )
            elif isinstance(record, Metadata):
                embedded = _rosbag2_record(record) or embedded
        out = out or McapBagFile(path, compression=scanner.compression or 'zstd', stream=stream)
        original = free_name(path.with_name(f'{path.name}.orig'))
        custom = {**custom_data, STATE_KEY: 'repaired', 'hvroc_repaired_from': original.name}
        stats = out.stats()._replace(path=path.name)
        metadata = build_metadata(
            topics=out.topic_list(), files=[stats], custom_data=custom, ros_distro=ros_distro
        )
        out.finish(metadata, fsync=False)  # atomic_writer syncs the file and the folder
        os.rename(path, original)
    return _FileResult(
        stats=stats,
        topics=out.topic_list(),
        embedded=embedded,
        rewritten=True,
        original=original,
        dropped_bytes=scanner.size - scanner.good_end,
        skipped_chunks=scanner.skipped_chunks,
        orphans=orphans,
    )


def _mcap_files(bag: Path, meta: Mapping[str, Any] | None) -> list[Path]:
    names = list((meta or {}).get('relative_file_paths') or [])
    files = [bag / Path(name).name for name in names if (bag / Path(name).name).is_file()]
    return files or sorted(bag.glob('*.mcap'))


def _bag_files(path: str | os.PathLike) -> tuple[Path, dict[str, Any] | None, list[Path]]:
    """Return a bag directory, its metadata (None if missing or unreadable) and MCAP files."""
    bag = Path(path)
    if not bag.is_dir():
        raise BagError(f'{bag} is not a bag directory')
    try:
        meta = load_metadata(bag)
    except BagError:
        meta = None
    return bag, meta, _mcap_files(bag, meta)


def _merge_topics(results: list[_FileResult]) -> list[BagTopic]:
    merged: dict[str, BagTopic] = {}
    for result in results:
        for topic in result.topics:
            if topic.name in merged:
                old = merged[topic.name]
                topic = replace(old, message_count=old.message_count + topic.message_count)
            merged[topic.name] = topic
    return list(merged.values())


def repair_bag(path: str | os.PathLike) -> RepairSummary:
    """Recover every complete chunk of a bag whose writer was killed; regenerate its metadata.

    Parameters
    ----------
    path : str or os.PathLike
        Bag directory (with one or more ``*.mcap`` files; ``metadata.yaml`` may be missing).

    Returns
    -------
    RepairSummary
        What was done, what was kept, how much was lost, and the resulting :class:`BagInfo`.

    Raises
    ------
    BagError
        If ``path`` is not a directory with an MCAP file, a file is not MCAP, or a torn bag holds
        no complete message (nothing is touched then).
    """
    bag, old_meta, files = _bag_files(path)
    if not files:
        raise BagError(
            f'no .mcap file in {bag}; nothing to repair (sqlite3 bags: ros2 bag reindex)'
        )

    complete = {p: _summarise_complete(p) if _is_complete(p) else None for p in files}
    torn = [p for p, result in complete.items() if result is None]
    if torn and not any(r.stats.message_count for r in complete.values() if r) and not any(
        _recovers_a_message(p) for p in torn
    ):
        # Rewriting would replace the bytes with an empty bag and call it repaired.
        names = ', '.join(f'{p.name} ({p.stat().st_size:,} bytes)' for p in torn)
        raise BagError(
            f'{bag}: nothing recoverable, no complete message in {names}; left untouched'
        )

    custom = dict((old_meta or {}).get('custom_data') or {})
    distro = (old_meta or {}).get('ros_distro') or ''
    results = []
    for mcap_path, result in complete.items():
        if result is None:
            embedded = _embedded_of_torn(mcap_path) if old_meta is None else None
            base = custom or dict((embedded or {}).get('custom_data') or {})
            base_distro = distro or (embedded or {}).get('ros_distro') or ROS_DISTRO
            result = _rewrite(mcap_path, base, base_distro)
        results.append(result)
        embedded = result.embedded or {}
        custom = custom or dict(embedded.get('custom_data') or {})
        distro = distro or embedded.get('ros_distro') or ''

    rewritten = any(r.rewritten for r in results)
    provisional = old_meta is None or custom.get(STATE_KEY) == 'recording'
    if not rewritten and not provisional:
        return RepairSummary(bag, repaired=False, info=bag_info(bag))

    custom[STATE_KEY] = 'repaired'
    originals = [r.original for r in results if r.original is not None]
    if originals:
        custom['hvroc_repaired_from'] = ', '.join(p.name for p in originals)
    meta_path = bag / 'metadata.yaml'
    if meta_path.exists():
        kept = free_name(meta_path.with_name('metadata.yaml.orig'))
        os.rename(meta_path, kept)
        originals.append(kept)
    metadata = build_metadata(
        topics=_merge_topics(results),
        files=[r.stats for r in results],
        custom_data=custom,
        ros_distro=distro or ROS_DISTRO,
    )
    write_text(meta_path, dump_yaml(metadata))
    return RepairSummary(
        path=bag,
        repaired=True,
        info=bag_info(bag),
        rewritten=tuple(r.stats.path for r in results if r.rewritten),
        originals=tuple(originals),
        dropped_bytes=sum(r.dropped_bytes for r in results),
        skipped_chunks=sum(r.skipped_chunks for r in results),
        orphan_messages=sum(r.orphans for r in results),
    )


def _recovers_a_message(path: Path) -> bool:
    """Tell whether a torn file holds a message that :func:`_rewrite` would keep.

    The scan stops at the first such message, so a bag worth repairing is read only that far.
    """
    schemas: set[int] = set()
    channels: set[int] = set()
    for record in _Scanner(path).records():
        if isinstance(record, Schema):
            schemas.add(record.id)
        elif isinstance(record, Channel) and record.schema_id in schemas:
            channels.add(record.id)
        elif isinstance(record, Message) and record.channel_id in channels:
            return True
    return False


def _embedded_of_torn(path: Path) -> dict[str, Any] | None:
    """Return the first ``rosbag2`` metadata record of a torn file (written before any chunk)."""
    try:
        for record in _Scanner(path).records():
            if isinstance(record, Metadata):
                return _rosbag2_record(record)
            if isinstance(record, Message):
                return None
    except BagError:
        return None
    return None


class UnclosedBagError(BagError):
    """A bag whose writer did not close it (killed, or still recording): repair it first."""


def needs_repair(path: str | os.PathLike) -> bool:
    """Tell whether a bag's writer did not close it (readers can neither trust nor open it).

    That is: provisional or missing ``metadata.yaml`` next to an MCAP file, or an MCAP file
    without footer (the summary a reader needs is written last).

    Raises
    ------
    BagError
        If ``path`` is not a bag directory with an MCAP file.
    """
    bag, meta, files = _bag_files(path)
    if not files:
        if meta is None:
            raise BagError(f'{bag} is not a bag: no metadata.yaml and no .mcap file')
        return False  # another storage (sqlite3): not ours to judge
    if meta is None or (meta.get('custom_data') or {}).get(STATE_KEY) == 'recording':
        return True
    return not all(_is_complete(mcap) for mcap in files)


def require_closed(path: str | os.PathLike) -> None:
    """Refuse a bag that :func:`needs_repair`, with the command that repairs it.

    Readers call this up front, so that a killed recording ends in one line instead of an
    exception deep in the reader (or, worse, a silently short analysis).

    Raises
    ------
    UnclosedBagError
        If the bag needs repair; BagError if it is not a bag.
    """
    if needs_repair(path):
        raise UnclosedBagError(
            f'{path} was not closed by its recorder (killed, or still recording); '
            f'repair it with: hvroc bag repair {path}'
        )


def describe_repair(result: RepairSummary) -> str:
    """Return one line saying what :func:`repair_bag` recovered and where the originals are."""
    if not result.repaired:
        return f'{result.path}: already closed, nothing to repair'
    info = result.info
    kept = ', '.join(path.name for path in result.originals) or 'nothing'
    lost = [
        text
        for count, text in (
            (result.dropped_bytes, f'{result.dropped_bytes:,} torn bytes dropped'),
            (result.skipped_chunks, f'{result.skipped_chunks} bad chunks skipped'),
            (result.orphan_messages, f'{result.orphan_messages} messages without channel'),
        )
        if count
    ]
    return (
        f'{result.path}: repaired, {info.message_count:,} messages on {len(info.topics)} '
        f'topic{"" if len(info.topics) == 1 else "s"} '
        f'recovered ({info.duration_ns / 1e9:.2f} s), '
        + (', '.join(lost) + ', ' if lost else '')
        + f'originals kept: {kept}'
    )


def repair_if_needed(path: str | os.PathLike) -> str | None:
    """Repair a bag that :func:`needs_repair` and return the one-line note; None if it was closed.

    For the runner after a recorder exited non-zero: the summary is then read from the repaired
    bag instead of failing as unreadable, and nobody has to repair it by hand. It never raises
    (the runner still has a run to close): what cannot be repaired is said in the note.
    """
    try:
        return describe_repair(repair_bag(path)) if needs_repair(path) else None
    except BagError as error:
        return f'not repaired: {error}'
