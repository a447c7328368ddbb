"""Input guards shared by every node: finite check, staleness, saturation (pure, no ROS).

One rule for all inputs of the live graph: a value that is not a finite number, or that is older
than its timeout, is never used. It is replaced by zero (no force) and reported once when the
input turns bad and once when it recovers, so a node logs an error instead of taking a silent
wrong step and never crashes on bad data.

Two ways to read an input:

- zero-order hold (:meth:`InputGuard.hold`): the newest valid value while it is younger than the
  timeout, as a plant on the wall clock uses a person's force (``--realtime``);
- exact match (:meth:`InputGuard.matching`): only the answer stamped for the current step
  (``--lockstep``); anything else counts as missing.

:class:`FollowerWindow` is the lockstep flow control for nodes that follow the steps without
answering each one (task scheduler, recorder).
"""

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

from hvroc_ros.contract import finite_or_none


class InputStatus(Enum):
    """Why an input was (not) used."""

    OK = 'ok'
    MISSING = 'missing'  # nothing received yet, or no answer for this step (lockstep)
    STALE = 'stale'  # newest value older than the timeout (zero-order hold)
    NOT_FINITE = 'not finite'  # the newest message held NaN or an infinity


def all_finite(*values: float) -> bool:
    """Return whether every value is a finite real number."""
    return all(finite_or_none(value) is not None for value in values)


def saturate(value: float, limit: float) -> tuple[float, bool]:
    """Clip ``value`` to [-limit, limit]; return the result and whether it was clipped."""
    if value > limit:
        return limit, True
    if value < -limit:
        return -limit, True
    return value, False


@dataclass(frozen=True)
class Reading:
    """What an input guard handed out for one step."""

    value: float
    status: InputStatus

    @property
    def ok(self) -> bool:
        """True if the value is a fresh, finite input."""
        return self.status is InputStatus.OK


@dataclass
class InputGuard:
    """The newest value of one scalar input with its stamp and receive time.

    Parameters
    ----------
    name : str
        Used in reports, e.g. ``'human force'``.
    timeout_ns : int
        Age [ns] after which a held value is stale (zero-order hold only).
    started_ns : int, optional
        When the hold began (:meth:`start`): an input that has not spoken yet is missing only
        once the timeout has passed since then, as a silent one is stale.
    """

    name: str
    timeout_ns: int
    value: float = 0.0
    stamp_ns: int | None = None
    received_ns: int | None = None
    finite: bool = True
    started_ns: int | None = None
    _reported: InputStatus = InputStatus.OK

    def start(self, now_ns: int) -> None:
        """Begin the zero-order hold at ``now_ns`` (the first realtime step's time)."""
        self.started_ns = int(now_ns)

    def receive(self, value: object, stamp_ns: int, received_ns: int) -> bool:
        """Latch a new message; a non-finite value is latched as 0 and flagged. Returns finite."""
        number = finite_or_none(value)
        self.finite = number is not None
        self.value = 0.0 if number is None else number
        self.stamp_ns = int(stamp_ns)
        self.received_ns = int(received_ns)
        return self.finite

    def hold(self, now_ns: int) -> Reading:
        """Zero-order hold: the newest value if finite and younger than the timeout, else 0."""
        if self.received_ns is None:
            # The first answer crosses each link for the first time; 0 N until then, as if stale.
            waiting = self.started_ns is not None and now_ns - self.started_ns <= self.timeout_ns
            return Reading(0.0, InputStatus.OK if waiting else InputStatus.MISSING)
        if now_ns - self.received_ns > self.timeout_ns:
            return Reading(0.0, InputStatus.STALE)
        if not self.finite:
            return Reading(0.0, InputStatus.NOT_FINITE)
        return Reading(self.value, InputStatus.OK)

    def matching(self, stamp_ns: int) -> Reading:
        """Lockstep: the value answering the step stamped ``stamp_ns``, else 0 (missing)."""
        if self.stamp_ns != stamp_ns:
            return Reading(0.0, InputStatus.MISSING)
        if not self.finite:
            return Reading(0.0, InputStatus.NOT_FINITE)
        return Reading(self.value, InputStatus.OK)

    def has_answer(self, stamp_ns: int) -> bool:
        """Return whether a message (finite or not) stamped ``stamp_ns`` has arrived."""
        return self.stamp_ns == stamp_ns

    def report(self, reading: Reading) -> str | None:
        """Return a message when the input turns bad or recovers, else None (no log flood)."""
        if reading.status is self._reported:
            return None
        previous, self._reported = self._reported, reading.status
        if reading.ok:
            return f'{self.name}: recovered (was {previous.value})'
        return f'{self.name}: {reading.status.value}; using 0 N until it recovers'


class FollowerWindow:
    """Lockstep flow control: how far behind the sim each follower (scheduler, recorder) is.

    Followers do not answer every step; they report the stamp of the newest state they have
    processed. The sim does not publish the state stamped ``stamp`` while a follower's report
    is older than ``stamp - window_ns``, so the scheduler's announcements stay ahead of the
    steps they refer to and the recorder's queue stays short. A follower that stays behind for
    the lockstep timeout is dropped (and the caller logs it).

    Parameters
    ----------
    names : sequence of str
        Node names of the followers.
    window_ns : int
        Largest lead of the sim over a follower [ns].
    """

    def __init__(self, names: Sequence[str], window_ns: int) -> None:
        self.window_ns = int(window_ns)
        self.progress: dict[str, int | None] = dict.fromkeys(names)
        self.dropped: set[str] = set()

    def report(self, name: str, stamp_ns: int) -> None:
        """Record a follower's progress report (ignored for unknown names)."""
        if name in self.progress:
            previous = self.progress[name]
            self.progress[name] = stamp_ns if previous is None else max(previous, stamp_ns)

    def lagging(self, stamp_ns: int, origin_ns: int = 0) -> list[str]:
        """Return the followers too far behind to publish the state stamped ``stamp_ns``."""
        oldest = stamp_ns - self.window_ns
        if oldest < origin_ns:
            return []
        return [
            name
            for name, seen in self.progress.items()
            if name not in self.dropped and (seen is None or seen < oldest)
        ]

    def drop(self, names: Sequence[str]) -> None:
        """Stop waiting for these followers."""
        self.dropped.update(names)
