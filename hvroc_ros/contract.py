"""The session graph's contract as data: topics, message types, QoS, frames, units, events.

No rclpy here, so that the core-adjacent layers (analysis, replay, the display's scene, the
runner and the node table) use the same names and values as the nodes. ``hvroc_ros.ros.messages``
turns the QoS data into rclpy profiles.

Topics (world coordinates, SI units; stamps are the nominal step times, see
:mod:`hvroc_ros.trial.events` and docs/architecture.md, 'The time base'):

``/hvroc/state`` sensor_msgs/JointState
    name ['x'], position [p], velocity [v], effort [f = f_H + f_A]; one per step.
``/hvroc/human/wrench``, ``/hvroc/automation/wrench`` geometry_msgs/WrenchStamped
    force.x; stamped with the stamp of the state they answer.
``/hvroc/task/target`` geometry_msgs/PointStamped
    point.x = active target, on every change (latched).
``/hvroc/task/events`` std_msgs/String
    one JSON event per message (latched history), see :func:`encode_event`.
``/hvroc/session/progress`` std_msgs/Header (lockstep flow control, not recorded)
    stamp = newest state a follower has processed, frame_id = its node name.
``/hvroc/display/flip`` std_msgs/Header
    one per drawn frame, stamped with the flip time.
"""

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hvroc_ros.core.exceptions import HvrocError

NS_PER_S = 1_000_000_000
WORLD_FRAME = 'world'
JOINT_NAME = 'x'
CONDITIONS = ('human', 'high', 'low')
VARIABILITIES = ('high', 'low')
TARGETS_M = (-0.12, 0.0, 0.12)  # the study's block positions, world frame (paper)
ANALYSED_TRANSITION_M = (-0.12, 0.12)  # start and target of the analysed reaches
DEFAULT_SUBJECT_FILE = 'subject_paper.yaml'  # shipped in config/: the paper's subject


@dataclass(frozen=True)
class Qos:
    """A QoS profile as data (the names of rclpy's and rosbag2's policies, lower case).

    Attributes
    ----------
    depth : int
        KEEP_LAST depth.
    reliability : str
        ``reliable`` or ``best_effort``.
    durability : str
        ``volatile`` or ``transient_local`` (latched).
    """

    depth: int
    reliability: str = 'reliable'
    durability: str = 'volatile'

    @property
    def latched(self) -> bool:
        """Whether a late subscriber gets what was published before it joined."""
        return self.durability == 'transient_local'


# One message per step. Reliable, because a lockstep sim waits for every answer and the
# estimators need every step; the depth (1 s at 100 Hz) exceeds the lead a lockstep sim may take
# over a follower, so a follower that falls behind catches up without losing a state. Kept for
# late joiners (transient local) because discovery is not symmetric: a publisher can count a
# subscription, and the session start, before that subscription has matched the publisher, and
# a volatile message sent in between would be lost for good (the first answer of a robot-chain
# session with the display was, every time).
STREAM_QOS = Qos(depth=100, durability='transient_local')
# Every announcement must reach a node that starts late (display, recorder).
EVENTS_QOS = Qos(depth=1000, durability='transient_local')
# The newest value, latched.
LATCHED_QOS = Qos(depth=1, durability='transient_local')
# A drawing only needs the newest state.
DRAW_QOS = Qos(depth=1, reliability='best_effort')
# One second of flips at 60 Hz.
FLIP_QOS = Qos(depth=60)


@dataclass(frozen=True)
class Topic:
    """One topic of the contract.

    Attributes
    ----------
    name : str
    type : str
        ``package/msg/Type``.
    qos : Qos
        What its publisher offers.
    recorded : bool
        Whether the recorder records it.
    """

    name: str
    type: str
    qos: Qos
    recorded: bool = True


STATE = Topic('/hvroc/state', 'sensor_msgs/msg/JointState', STREAM_QOS)
HUMAN_WRENCH = Topic('/hvroc/human/wrench', 'geometry_msgs/msg/WrenchStamped', STREAM_QOS)
AUTOMATION_WRENCH = Topic(
    '/hvroc/automation/wrench', 'geometry_msgs/msg/WrenchStamped', STREAM_QOS
)
TARGET = Topic('/hvroc/task/target', 'geometry_msgs/msg/PointStamped', LATCHED_QOS)
EVENTS = Topic('/hvroc/task/events', 'std_msgs/msg/String', EVENTS_QOS)
PROGRESS = Topic('/hvroc/session/progress', 'std_msgs/msg/Header', STREAM_QOS, recorded=False)
DISPLAY_FLIP = Topic('/hvroc/display/flip', 'std_msgs/msg/Header', FLIP_QOS)
# The robot chain's default topics (config/robot.yaml may rename them for a real driver).
JOINT_STATES = Topic('/iiwa/joint_states', 'sensor_msgs/msg/JointState', STREAM_QOS)
JOINT_COMMANDS = Topic(
    '/iiwa/forward_position_controller/commands', 'std_msgs/msg/Float64MultiArray', STREAM_QOS
)
APPLIED_WRENCH = Topic('/iiwa/ee_wrench_applied', 'geometry_msgs/msg/WrenchStamped', STREAM_QOS)

# The topics every session records, besides the recorder's extra topics.
SESSION_TOPICS = (STATE, HUMAN_WRENCH, AUTOMATION_WRENCH, TARGET, EVENTS)
ROBOT_TOPICS = (JOINT_STATES, JOINT_COMMANDS, APPLIED_WRENCH)
TOPICS = {
    topic.name: topic for topic in (*SESSION_TOPICS, PROGRESS, DISPLAY_FLIP, *ROBOT_TOPICS)
}


def dt_to_ns(dt: float) -> int:
    """Return a sample time [s] as integer nanoseconds (the grid of all stamps)."""
    return round(dt * NS_PER_S)


def finite_or_none(value: object) -> float | None:
    """Return ``value`` as a float if it is a finite real number (not a bool), else None."""
    if isinstance(value, bool):
        return None
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


# Task events: one JSON object per message. ``announce`` / ``start`` / ``end`` carry a trial's
# fields (TRIAL_FIELDS, plus ``due`` [s] and ``analysed``; start / end also ``position`` and
# ``stamp``); ``finished`` names the session's last step; ``invalid`` says that a node could not
# act on a trial as the model assumes (a refused announcement, an input missing or stale during
# it), so analysis and identification leave the trial out instead of fitting a corrupted reach.
PHASES = ('announce', 'start', 'end', 'finished', 'invalid', 'safety')
TRIAL_FIELDS = ('trial', 'start', 'target', 'condition', 'step', 'due_ns', 'samples', 'dt')
FINISHED_FIELDS = ('trial', 'step', 'due_ns')
INVALID_FIELDS = ('trial', 'node', 'reason')
# The sim's safety envelope held a quantity to a bound (hvroc_ros.sim.safety).
SAFETY_FIELDS = ('node', 'limit', 'stamp_ns', 'value', 'bound')
_TEXT_FIELDS = ('condition', 'node', 'reason', 'limit')
_REQUIRED = {'finished': FINISHED_FIELDS, 'invalid': INVALID_FIELDS, 'safety': SAFETY_FIELDS}


class EventError(HvrocError, ValueError):
    """A task event is not valid JSON or misses a field; the message names it."""


def encode_event(phase: str, fields: Mapping[str, Any]) -> str:
    """Return the JSON text of one event (``phase`` first)."""
    if phase not in PHASES:
        raise EventError(f'phase: expected one of {PHASES}, got {phase!r}')
    return json.dumps({'phase': phase, **fields}, separators=(',', ':'))


def decode_event(text: str) -> dict[str, Any]:
    """Parse and check one event.

    Raises
    ------
    EventError
        Not a JSON object, unknown phase, or a missing / non-numeric field of its phase.
    """
    try:
        event = json.loads(text)
    except (TypeError, ValueError) as error:
        raise EventError(f'not JSON ({error})') from None
    if not isinstance(event, dict):
        raise EventError('not a JSON object')
    phase = event.get('phase')
    if phase not in PHASES:
        raise EventError(f'phase: expected one of {PHASES}, got {phase!r}')
    required = _REQUIRED.get(phase, TRIAL_FIELDS)
    for key in required:
        if key not in event:
            raise EventError(f'{phase} event: missing {key!r}')
    for key in required:
        if key not in _TEXT_FIELDS and finite_or_none(event[key]) is None:
            raise EventError(f'{phase} event: {key} must be a finite number, got {event[key]!r}')
    return event
