"""Crash-safe rosbag2 (Jazzy, metadata v9, MCAP storage) writer for raw CDR messages.

Written with ``mcap.writer.Writer`` directly (format layer: :mod:`hvroc_ros.io.bag_mcap`), not
with ``rosbags``' writer: rosbags 0.11.9 closes a chunk only when it exceeds 1 MiB, keeps it in a
buffered file without a public flush, writes no chunk CRC and writes ``metadata.yaml`` only at
close [checked here: killed after 5 s at 1 kHz, its bag held a 0-byte MCAP and no metadata.yaml].
``mcap`` 1.6.0 has a public ``flush()`` that finishes the chunk in progress and flushes the stream,
and writes a CRC per chunk, which lets :func:`hvroc_ros.io.bag_repair.repair_bag` tell a complete
chunk from a torn one.

On disk (as ``ros2 bag record`` on Jazzy writes it):

- ``<bag>/metadata.yaml``: written provisionally at open, after every ``add_connection`` and every
  ``metadata_interval`` seconds (counts then match what is already on disk), finally at close.
  ``custom_data['hvroc_recording_state']`` is ``recording`` until a clean close, then ``closed``.
- ``<bag>/<bag>_0.mcap``: profile ``ros2``, ``ros2msg`` schemas, ``cdr`` channels with metadata
  ``offered_qos_profiles`` and ``topic_type_hash``, a ``rosbag2`` metadata record with
  ``serialized_metadata`` at open and at close, chunked, with message indexes and a summary.

Crash safety: the chunk in progress is closed and handed to the OS at least every
``flush_interval`` seconds, on the writing thread when messages arrive and by a background thread
when they stop, so a SIGKILL loses at most about ``flush_interval`` seconds of messages. With
``fsync=True`` the background thread also calls ``os.fsync`` after each flush (power loss).
"""

import errno
import os
import re
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.interfaces import Qos

from hvroc_ros.io.bag_mcap import (
    COMPRESSION,
    STATE_KEY,
    BagError,
    BagTopic,
    McapBagFile,
    build_metadata,
    dump_yaml,
)
from hvroc_ros.io.files import FileError, private_dir, write_text
from hvroc_ros.io.qos import qos_from_dict, qos_from_rclpy

_TOPIC_RE = re.compile(r'^(/[A-Za-z0-9_~{}]+)+$')
_MSGTYPE_RE = re.compile(r'^[A-Za-z][A-Za-z0-9_]*/msg/[A-Za-z][A-Za-z0-9_]*$')


def _as_qos(value: object) -> Qos:
    if isinstance(value, Qos):
        return value
    if isinstance(value, Mapping):
        return qos_from_dict(value)
    return qos_from_rclpy(value)


@dataclass
class _FlushState:
    last_flush: float = field(default_factory=time.monotonic)
    pending: int = 0
    dirty: bool = False
    last_metadata: float = field(default_factory=time.monotonic)
    metadata_count: int = 0
    error: BaseException | None = None


class BagWriter:
    """Write a NEW rosbag2 bag directory (MCAP) from raw CDR bytes; thread-safe; context manager.

    Parameters
    ----------
    path : str or os.PathLike
        Bag directory to create; it must not exist (its parent is created if needed).
    flush_interval : float
        Period [s] after which the chunk in progress is closed and handed to the OS (checked at
        every write and, when writes stop, every <= 0.1 s by the background thread).
    fsync : bool
        Also ``os.fsync`` after each timed flush (protects against power loss, not only kills).
    compression : {'zstd', 'lz4', 'none'}
        MCAP chunk compression (transparent to ``ros2 bag``, rosbags, mcap and Foxglove).
    chunk_size : int
        Size [bytes] at which a chunk is closed even before ``flush_interval``.
    custom_data : mapping of str to str, optional
        rosbag2 ``custom_data`` (e.g. sub, ses, run, condition; never names).
    typestore : rosbags Typestore, optional
        Source of message definitions and type hashes; default ``Stores.ROS2_JAZZY``.
    metadata_interval : float
        Period [s] of the provisional ``metadata.yaml`` refresh while recording.

    Examples
    --------
    >>> with BagWriter(run_dir) as bag:                                    # doctest: +SKIP
    ...     bag.add_connection('/hvroc/state', 'sensor_msgs/msg/JointState', offered_qos=[qos])
    ...     bag.write('/hvroc/state', time.time_ns(), cdr_bytes)
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        flush_interval: float = 0.5,
        fsync: bool = True,
        compression: str = 'zstd',
        chunk_size: int = 1 << 20,
        custom_data: Mapping[str, str] | None = None,
        typestore: Any = None,  # rosbags Typestore, imported lazily
        metadata_interval: float = 5.0,
    ) -> None:
        if not flush_interval > 0:
            raise BagError(f'flush_interval must be > 0 s, got {flush_interval!r}')
        if compression not in COMPRESSION:
            raise BagError(
                f'compression must be one of {sorted(COMPRESSION)}, got {compression!r}'
            )
        for key, value in (custom_data or {}).items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise BagError(f'custom_data must map str to str, got {key!r}: {value!r}')
        self.path = Path(path)
        self.mcap_path = self.path / f'{self.path.name}_0.mcap'
        self._flush_interval = float(flush_interval)
        self._fsync = fsync
        self._compression = compression
        self._chunk_size = chunk_size
        self._custom = {**(custom_data or {}), STATE_KEY: 'recording'}
        self._typestore = typestore
        self._metadata_interval = float(metadata_interval)
        self._lock = threading.Lock()
        self._meta_lock = threading.Lock()
        self._stop = threading.Event()
        self._state = _FlushState()
        self._file: McapBagFile | None = None
        self._thread: threading.Thread | None = None
        self._closed = False

    # -- lifecycle ---------------------------------------------------------------------------

    def open(self) -> None:
        """Create the directory (0o700), the MCAP file and a provisional ``metadata.yaml``.

        Raises
        ------
        BagError
            If the directory exists already (a bag is never overwritten) or was opened before.
        """
        if self._file is not None or self._closed:
            raise BagError(f'bag {self.path} was already opened')
        try:
            private_dir(self.path, exist_ok=False)
        except FileError as error:
            if error.errno != errno.EEXIST:
                raise BagError(str(error)) from None
            raise BagError(
                f'bag directory {self.path} exists already; not overwriting '
                '(allocate a new run directory instead)'
            ) from None
        self._file = McapBagFile(
            self.mcap_path, compression=self._compression, chunk_size=self._chunk_size
        )
        self._file.add_rosbag2_metadata(self._metadata_locked())
        self._file.flush()
        self._state.dirty = True
        self._write_metadata(self._metadata_locked())  # also fsyncs the bag directory
        self._thread = threading.Thread(
            target=self._flush_loop, name='hvroc-bag-flush', daemon=True
        )
        self._thread.start()

    def close(self) -> None:
        """Flush, write summary and index, close the file and write the final ``metadata.yaml``.

        Safe to call twice. Re-raises (as :class:`BagError`) an error of the background flusher.
        """
        if self._file is None or self._closed:
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        with self._lock:
            self._closed = True
            self._custom[STATE_KEY] = 'closed'
            metadata = self._metadata_locked()
            try:
                self._file.finish(metadata, fsync=self._fsync)
            except OSError as exc:
                raise BagError(f'could not finish {self.mcap_path}: {exc}') from exc
        self._write_metadata(metadata)
        if self._state.error is not None:
            raise BagError(f'background flush of {self.mcap_path} failed') from self._state.error

    def __enter__(self) -> 'BagWriter':
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()  # finish the file also on errors: what was recorded stays readable

    # -- writing -----------------------------------------------------------------------------

    def add_connection(
        self,
        topic: str,
        msgtype: str,
        *,
        offered_qos: Sequence[object] = (),
        msgdef: str | None = None,
        rihs01: str | None = None,
    ) -> None:
        """Register a topic (before writing to it).

        Parameters
        ----------
        topic : str
            Absolute topic name.
        msgtype : str
            ``pkg/msg/Type``.
        offered_qos : sequence
            Offered profiles as rosbags ``Qos``, v9 mappings or rclpy ``QoSProfile`` objects.
        msgdef : str, optional
            Full ``ros2msg`` definition with dependencies; default from the typestore.
        rihs01 : str, optional
            Type hash, e.g. ``TopicEndpointInfo.topic_type_hash``; default from the typestore.

        Raises
        ------
        BagError
            Invalid names, unknown type, a hash that disagrees with the typestore's, or a topic
            registered twice.
        """
        if not _TOPIC_RE.match(topic):
            raise BagError(f'topic must be an absolute ROS name like /hvroc/state, got {topic!r}')
        if not _MSGTYPE_RE.match(msgtype):
            raise BagError(f'msgtype must look like pkg/msg/Type, got {msgtype!r}')
        profiles = tuple(_as_qos(q) for q in offered_qos)
        if msgdef is None:
            store = self._get_typestore()
            if msgtype not in store.types:
                raise BagError(f'unknown message type {msgtype!r}: pass msgdef= and rihs01=')
            msgdef = store.generate_msgdef(msgtype, ros_version=2)[0]
            own_hash = store.hash_rihs01(msgtype)
            if rihs01 and rihs01 != own_hash:
                raise BagError(
                    f'{topic}: the graph reports type hash {rihs01} for {msgtype}, the typestore '
                    f'{own_hash}; the definitions differ, pass msgdef= for this type'
                )
            rihs01 = own_hash
        encoding = 'ros2idl' if msgdef.startswith('=' * 80 + '\nIDL: ') else 'ros2msg'
        entry = BagTopic(topic, msgtype, profiles, rihs01 or '')
        with self._lock:
            self._check_open()
            self._file.add_topic(entry, encoding, msgdef.encode())
            metadata = self._metadata_locked()
        self._write_metadata(metadata)

    def write(
        self, topic: str, timestamp_ns: int, data: bytes, *, publish_time_ns: int | None = None
    ) -> None:
        """Append one serialised (CDR) message.

        Parameters
        ----------
        topic : str
            A topic registered with :meth:`add_connection`.
        timestamp_ns : int
            Receive time [ns] (MCAP ``log_time``, what ``ros2 bag play`` schedules by).
        data : bytes
            CDR bytes as received (e.g. an rclpy ``raw=True`` subscription).
        publish_time_ns : int, optional
            Send time [ns]; defaults to ``timestamp_ns``.
        """
        if not isinstance(timestamp_ns, int) or timestamp_ns < 0:
            raise BagError(f'timestamp_ns must be an int >= 0, got {timestamp_ns!r}')
        publish = timestamp_ns if publish_time_ns is None else publish_time_ns
        with self._lock:
            self._check_open()
            if topic not in self._file.channels:
                raise BagError(f'topic {topic!r} is not registered; call add_connection()')
            try:
                self._file.write(topic, timestamp_ns, data, publish)
                state = self._state
                state.pending += 1
                if time.monotonic() - state.last_flush >= self._flush_interval:
                    self._flush_locked()
            except OSError as exc:
                raise BagError(f'could not write to {self.mcap_path}: {exc}') from exc

    def flush(self) -> None:
        """Close the chunk in progress, hand it to the OS and (if ``fsync``) sync it now."""
        with self._lock:
            self._check_open()
            try:
                self._flush_locked()
                if self._fsync:
                    os.fsync(self._file.stream.fileno())
            except OSError as exc:
                raise BagError(f'could not flush {self.mcap_path}: {exc}') from exc

    # -- introspection -----------------------------------------------------------------------

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._file.message_count if self._file else 0

    @property
    def topics(self) -> list[BagTopic]:
        """Registered topics with their current counts."""
        with self._lock:
            return self._file.topic_list() if self._file else []

    # -- internals ---------------------------------------------------------------------------

    def _get_typestore(self) -> Any:
        if self._typestore is None:
            from rosbags.typesys import Stores, get_typestore

            self._typestore = get_typestore(Stores.ROS2_JAZZY)
        return self._typestore

    def _check_open(self) -> None:
        if self._file is None:
            raise BagError(f'bag {self.path} is not open; call open() or use "with"')
        if self._closed:
            raise BagError(f'bag {self.path} is closed')
        if self._state.error is not None:
            raise BagError(f'writing {self.mcap_path} failed earlier') from self._state.error

    def _flush_locked(self) -> None:
        self._file.flush()
        self._state.last_flush = time.monotonic()
        self._state.pending = 0
        self._state.dirty = True

    def _metadata_locked(self) -> dict[str, Any]:
        return build_metadata(
            topics=self._file.topic_list(), files=[self._file.stats()], custom_data=self._custom
        )

    def _write_metadata(self, metadata: Mapping[str, Any]) -> None:
        with self._meta_lock:
            write_text(self.path / 'metadata.yaml', dump_yaml(metadata))

    def _flush_loop(self) -> None:
        state = self._state
        period = min(self._flush_interval / 5.0, 0.1)
        try:
            while not self._stop.wait(period):
                metadata = None
                with self._lock:
                    now = time.monotonic()
                    if state.pending and now - state.last_flush >= self._flush_interval:
                        self._flush_locked()
                    count = self._file.message_count
                    if now - state.last_metadata >= self._metadata_interval and (
                        count != state.metadata_count
                    ):
                        if state.pending:
                            self._flush_locked()  # so that the counts match what is on disk
                        state.last_metadata, state.metadata_count = now, count
                        metadata = self._metadata_locked()
                    dirty, state.dirty = state.dirty, False
                    fd = self._file.stream.fileno()
                if dirty and self._fsync:
                    os.fsync(fd)
                if metadata is not None:
                    self._write_metadata(metadata)
        except Exception as exc:  # reported by the next write() or close()
            state.error = exc
