"""One QoS mapping for recorder and replay: rclpy profiles <-> rosbag2 ``offered_qos_profiles``.

The canonical in-memory form is the rosbags :class:`~rosbags.interfaces.Qos` named tuple, which is
also what ``rosbags`` returns when it reads a bag. On disk, Jazzy's rosbag2 (metadata version 9)
writes each offered profile as a mapping with string enums and ``{sec, nsec}`` durations, both in
``metadata.yaml`` and, as a YAML string of the list, in the MCAP channel metadata
(``rosbag2_storage/src/rosbag2_storage/qos.cpp``, ``serialize_rclcpp_qos_vector``)::

    - history: unknown        # what discovery reports for a remote publisher
      depth: 0
      reliability: best_effort
      durability: volatile
      deadline: {sec: 9223372036, nsec: 854775807}   # RMW_DURATION_INFINITE
      lifespan: {sec: 9223372036, nsec: 854775807}
      liveliness: automatic
      liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
      avoid_ros_namespace_conventions: false

No rclpy here: :func:`hvroc_ros.ros.messages.qos_to_rclpy` makes the rclpy profile.
"""

from collections.abc import Mapping, Sequence
from typing import Any

import yaml
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from hvroc_ros.core.exceptions import HvrocError

NS_PER_S = 1_000_000_000
DURATION_INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE = {sec 9223372036, nsec 854775807}
DEFAULT_DEPTH = 10  # rosbag2 Rosbag2QoS default: KEEP_LAST 10, reliable, volatile

_ENUMS = {
    'history': QosHistory,
    'reliability': QosReliability,
    'durability': QosDurability,
    'liveliness': QosLiveliness,
}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')


class QosError(HvrocError, ValueError):
    """A QoS entry cannot be converted (unknown policy name, missing key, bad duration)."""


def _time_from_ns(nanoseconds: int) -> QosTime:
    if nanoseconds < 0:
        raise QosError(f'QoS duration must be >= 0 ns, got {nanoseconds}')
    sec, nsec = divmod(int(nanoseconds), NS_PER_S)
    return QosTime(sec, nsec)


def time_to_ns(value: QosTime) -> int:
    """Return a rosbag2 duration in nanoseconds, infinite capped as rosbag2 writes it."""
    return min(value.sec * NS_PER_S + value.nsec, DURATION_INFINITE_NS)


def qos_to_dict(qos: Qos) -> dict[str, Any]:
    """Return one offered profile as rosbag2 metadata version 9 writes it.

    Parameters
    ----------
    qos : rosbags.interfaces.Qos
        The profile.

    Returns
    -------
    dict
        Keys in rosbag2's order: history, depth, reliability, durability, deadline, lifespan,
        liveliness, liveliness_lease_duration, avoid_ros_namespace_conventions; enums as lower-case
        strings, durations as ``{'sec': int, 'nsec': int}``.
    """
    return {
        'history': qos.history.name.lower(),
        'depth': int(qos.depth),
        'reliability': qos.reliability.name.lower(),
        'durability': qos.durability.name.lower(),
        'deadline': {'sec': qos.deadline.sec, 'nsec': qos.deadline.nsec},
        'lifespan': {'sec': qos.lifespan.sec, 'nsec': qos.lifespan.nsec},
        'liveliness': qos.liveliness.name.lower(),
        'liveliness_lease_duration': {
            'sec': qos.liveliness_lease_duration.sec,
            'nsec': qos.liveliness_lease_duration.nsec,
        },
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def qos_from_dict(entry: Mapping[str, Any]) -> Qos:
    """Parse one offered profile from metadata version 9 (string enums) or 8 (integer enums).

    Raises
    ------
    QosError
        If a key is missing or a policy name or value is unknown.
    """
    try:
        policies = {}
        for key, enum in _ENUMS.items():
            value = entry[key]
            policies[key] = enum(value) if isinstance(value, int) else enum[str(value).upper()]
        times = {
            key: QosTime(int(entry[key]['sec']), int(entry[key]['nsec'])) for key in _DURATIONS
        }
        return Qos(
            history=policies['history'],
            depth=int(entry['depth']),
            reliability=policies['reliability'],
            durability=policies['durability'],
            deadline=times['deadline'],
            lifespan=times['lifespan'],
            liveliness=policies['liveliness'],
            liveliness_lease_duration=times['liveliness_lease_duration'],
            avoid_ros_namespace_conventions=bool(entry['avoid_ros_namespace_conventions']),
        )
    except (KeyError, ValueError, TypeError) as exc:
        raise QosError(f'invalid offered QoS entry {dict(entry)!r}: {exc!r}') from None


def dump_offered_qos(profiles: Sequence[Qos]) -> str:
    """Serialise a list of offered profiles to the YAML string of MCAP channel metadata.

    An empty list gives ``'[]'``, as yaml-cpp's ``YAML::Dump`` of an empty sequence does.
    """
    entries = [qos_to_dict(qos) for qos in profiles]
    return yaml.safe_dump(entries, sort_keys=False, default_flow_style=False).strip()


def load_offered_qos(text: str | Sequence[Mapping[str, Any]] | None) -> list[Qos]:
    """Parse ``offered_qos_profiles`` given as a YAML string (channel metadata, v8) or a list (v9).

    Raises
    ------
    QosError
        If the YAML is malformed or an entry is invalid.
    """
    if not text:
        return []
    if isinstance(text, str):
        try:
            entries = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise QosError(f'offered_qos_profiles is not valid YAML: {exc}') from None
        if not entries:
            return []
    else:
        entries = text
    if not isinstance(entries, list):
        raise QosError(f'offered_qos_profiles must be a list, got {type(entries).__name__}')
    return [qos_from_dict(entry) for entry in entries]


def qos_from_rclpy(profile: Any) -> Qos:
    """Convert an ``rclpy.qos.QoSProfile`` (e.g. ``TopicEndpointInfo.qos_profile``) to ``Qos``.

    Duck-typed: any object with rclpy's attribute names works, so rclpy is not imported. Infinite
    durations (``Duration.Infinite``, 2**63 - 1 ns) become ``{sec: 9223372036, nsec: 854775807}``.
    """
    try:
        return Qos(
            history=QosHistory(int(profile.history)),
            depth=int(profile.depth),
            reliability=QosReliability(int(profile.reliability)),
            durability=QosDurability(int(profile.durability)),
            deadline=_time_from_ns(profile.deadline.nanoseconds),
            lifespan=_time_from_ns(profile.lifespan.nanoseconds),
            liveliness=QosLiveliness(int(profile.liveliness)),
            liveliness_lease_duration=_time_from_ns(profile.liveliness_lease_duration.nanoseconds),
            avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
        )
    except (AttributeError, ValueError, TypeError) as exc:
        raise QosError(f'cannot convert {profile!r} to a rosbag2 QoS entry: {exc!r}') from None


def default_qos() -> Qos:
    """Return rosbag2's fallback profile: KEEP_LAST 10, reliable, volatile, default durations."""
    zero = QosTime(0, 0)
    return Qos(
        QosHistory.KEEP_LAST,
        DEFAULT_DEPTH,
        QosReliability.RELIABLE,
        QosDurability.VOLATILE,
        zero,
        zero,
        QosLiveliness.SYSTEM_DEFAULT,
        zero,
        False,
    )


def subscription_qos(offers: Sequence[Qos]) -> Qos:
    """Return the QoS a recorder should request so that it connects to every offering publisher.

    Mirrors rosbag2's ``Rosbag2QoS::adapt_request_to_offers``: reliable only if all publishers are
    reliable, transient_local only if all are; otherwise best_effort / volatile. No offers gives
    :func:`default_qos`.
    """
    request = default_qos()
    if not offers:
        return request
    reliable = all(qos.reliability == QosReliability.RELIABLE for qos in offers)
    latched = all(qos.durability == QosDurability.TRANSIENT_LOCAL for qos in offers)
    return request._replace(
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
    )


def playback_qos(offers: Sequence[Qos]) -> Qos:
    """Return the QoS a replay publisher should offer for a topic recorded with ``offers``.

    Mirrors rosbag2's ``Rosbag2QoS::adapt_offer_to_recorded_offers``: if all recorded offers agree
    on reliability, durability, deadline, liveliness and lease duration, the first one with
    KEEP_LAST 10 history; otherwise (or with no offers) :func:`default_qos`.
    """
    if not offers:
        return default_qos()
    first = offers[0]

    def key(qos: Qos) -> tuple:
        return (
            qos.reliability,
            qos.durability,
            qos.deadline,
            qos.liveliness,
            qos.liveliness_lease_duration,
        )

    if all(key(qos) == key(first) for qos in offers):
        return first._replace(history=QosHistory.KEEP_LAST, depth=DEFAULT_DEPTH)
    return default_qos()
