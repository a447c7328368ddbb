"""The bag side of ``hvroc replay``: check the bag, pick its topics, stream raw CDR messages.

No rclpy here: a bad request fails before any node or DDS participant exists. Messages are read
with ``rosbags`` (split files and both storage plugins work) as the bytes that were recorded,
and are never decoded.
"""

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import Qos

from hvroc_ros.io.bag import BagError, BagInfo, bag_info
from hvroc_ros.io.qos import playback_qos
from hvroc_ros.replay.schedule import ReplayError, select_topics
from hvroc_ros.ros.messages import MessageTypeError, message_class


@dataclass(frozen=True)
class ReplayTopic:
    """One topic to replay.

    Attributes
    ----------
    name : str
        Absolute topic name.
    msgtype : str
        ``pkg/msg/Type``.
    msg_class : type
        Generated message class (the publisher's type; data is published as raw CDR).
    qos : rosbags.interfaces.Qos
        Publisher QoS: :func:`hvroc_ros.io.qos.playback_qos` of the recorded offers.
    message_count : int
        Messages of this topic in the bag (before any start offset).
    """

    name: str
    msgtype: str
    msg_class: type
    qos: Qos
    message_count: int


class BagSource:
    """A checked bag and the topics to replay from it.

    Parameters
    ----------
    path : str or os.PathLike
        Bag directory (``metadata.yaml`` plus its MCAP or sqlite3 files).
    topics : iterable of str, optional
        Topics to replay; default all topics whose message type is importable (the others are
        listed in :attr:`skipped`, as ``ros2 bag play`` skips unknown types).

    Raises
    ------
    BagError
        If the path does not exist, is not a bag, or the bag was not closed by its writer.
    ReplayError
        If a requested topic is not in the bag (the message lists the bag's topics), a requested
        topic's type is not importable, or no topic is left to replay.
    """

    def __init__(self, path: str | Path, topics: Iterable[str] | None = None) -> None:
        bag = Path(path)
        if not bag.exists():
            raise BagError(f'no such bag: {bag}')
        if bag.is_file():
            hint = f' (pass the bag directory {bag.parent})' if bag.suffix == '.mcap' else ''
            raise BagError(f'{bag} is a file, not a rosbag2 bag directory{hint}')
        self.path = bag
        self.info: BagInfo = bag_info(bag)
        if self.info.needs_repair:
            raise BagError(
                f'{bag} was not closed by its writer (still marked recording): it is being '
                'recorded, or the recorder crashed; repair it first (hvroc_ros.io.bag.repair_bag)'
            )
        requested = None if topics is None else list(topics)
        selected = select_topics(self.info.topics, requested)
        chosen: list[ReplayTopic] = []
        skipped: list[str] = []
        for name in selected:
            entry = self.info.topics[name]
            try:
                cls = message_class(entry.msgtype)
            except MessageTypeError as exc:
                if requested is not None:
                    raise ReplayError(f'cannot replay {name}: {exc}') from None
                skipped.append(name)
                continue
            qos = playback_qos(entry.offered_qos)
            chosen.append(ReplayTopic(name, entry.msgtype, cls, qos, entry.message_count))
        if not chosen:
            raise ReplayError(
                f'nothing to replay in {bag}: no topic with an importable message type '
                f'(skipped {", ".join(skipped) or "none"})'
            )
        self.topics: tuple[ReplayTopic, ...] = tuple(chosen)
        self.skipped: tuple[str, ...] = tuple(skipped)
        self._check_readable()

    @property
    def start_ns(self) -> int:
        """Log time [ns] of the bag's first message (all topics), the replay clock's zero."""
        return self.info.start_ns

    @property
    def duration_ns(self) -> int:
        """Last minus first log time [ns] of the bag (all topics)."""
        return self.info.duration_ns

    def open(self) -> 'OpenBag':
        """Open the storage for reading; close it with ``close()`` or a ``with`` block.

        Raises
        ------
        BagError
            If the storage cannot be opened.
        """
        return OpenBag(self)

    def messages(self, start_ns: int | None = None) -> Iterator[tuple[str, int, bytes]]:
        """Yield ``(topic, log time [ns], CDR bytes)`` of the selected topics in log-time order.

        Opens the storage for this one pass; see :meth:`OpenBag.messages`.
        """
        with self.open() as bag:
            yield from bag.messages(start_ns)

    def _check_readable(self) -> None:
        with self.open() as bag:
            missing = sorted({topic.name for topic in self.topics} - bag.topics)
        if missing:
            raise BagError(f'{self.path}: metadata lists {missing}, the storage does not')


class OpenBag:
    """The open storage of a :class:`BagSource`, for one or more passes over its messages.

    Parameters
    ----------
    source : BagSource
        The checked bag; only its selected topics are read.

    Raises
    ------
    BagError
        If the storage cannot be opened.
    """

    def __init__(self, source: BagSource) -> None:
        from rosbags.rosbag2 import Reader, ReaderError

        self.path = source.path
        try:
            self._reader = Reader(source.path)
            self._reader.open()
        except (ReaderError, OSError) as exc:
            raise BagError(f'cannot open bag {source.path}: {exc}') from None
        wanted = {topic.name for topic in source.topics}
        connections = self._reader.connections
        self.topics: set[str] = {connection.topic for connection in connections}
        self._connections = [c for c in connections if c.topic in wanted]

    def messages(self, start_ns: int | None = None) -> Iterator[tuple[str, int, bytes]]:
        """Yield ``(topic, log time [ns], CDR bytes)`` of the selected topics in log-time order.

        Parameters
        ----------
        start_ns : int, optional
            Only messages logged at or after this time [ns].

        Raises
        ------
        BagError
            If the storage cannot be read.
        """
        from rosbags.rosbag2 import ReaderError

        if not self._connections:
            return
        try:
            for connection, log_time, data in self._reader.messages(
                self._connections, start=start_ns
            ):
                yield connection.topic, log_time, data if isinstance(data, bytes) else bytes(data)
        except ReaderError as exc:
            raise BagError(f'cannot read {self.path}: {exc}') from None

    def close(self) -> None:
        """Close the storage (safe to call twice)."""
        if self._reader.is_open:
            self._reader.close()

    def __enter__(self) -> 'OpenBag':
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
