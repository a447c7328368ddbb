"""Robot driver profiles as data: the topics, message kinds, joint names and cycle of a driver.

A profile (``config/drivers.yaml``, one block per driver) tells the admittance bridge where a
real driver publishes the arm's joint states and the person's force, and where it takes joint
position commands; the driver emulator speaks the same topics. No rclpy here: the node table
(:mod:`hvroc_ros.graph`) builds its topic edges from :meth:`DriverProfile.topics`.
"""

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import yaml

from hvroc_ros import contract
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.paths import config_file

DRIVERS_FILE = 'drivers.yaml'
# What carries the person's force -> its message type.
INPUT_TYPES = {
    'joint_torques': 'sensor_msgs/msg/JointState',
    'wrench': 'geometry_msgs/msg/WrenchStamped',
    'lbr_state': 'lbr_fri_idl/msg/LBRState',
}
REQUIRED_KEYS = (
    'joint_states_topic', 'joint_names', 'input', 'input_topic', 'command_topic', 'period'
)
# ros2_control's broadcasters publish and its forward command controllers subscribe with
# rclcpp's SystemDefaultsQoS (reliable, volatile); a transient-local subscription would not
# match them.
DRIVER_QOS = contract.Qos(depth=10)


class DriverProfileError(HvrocError, ValueError):
    """An unknown or malformed driver profile; the message names the profile and the key."""


@dataclass(frozen=True)
class DriverProfile:
    """One driver's topics.

    Attributes
    ----------
    name : str
    joint_states_topic : str
        sensor_msgs/JointState with the joint positions [rad].
    joint_names : tuple of str
        The driver's joint names in the model's joint order.
    input : str
        A key of :data:`INPUT_TYPES`.
    input_topic : str
    command_topic : str
        std_msgs/Float64MultiArray joint positions [rad], ``joint_names`` order.
    period : float
        The driver's cycle [s].
    wrench_frame : str
        Frame of the wrench (``input: wrench`` only), a frame of the robot model.
    """

    name: str
    joint_states_topic: str
    joint_names: tuple[str, ...]
    input: str
    input_topic: str
    command_topic: str
    period: float
    wrench_frame: str = ''

    @property
    def joint_states(self) -> contract.Topic:
        """The joint states topic."""
        return contract.Topic(self.joint_states_topic, 'sensor_msgs/msg/JointState', DRIVER_QOS)

    @property
    def force_input(self) -> contract.Topic:
        """The topic carrying the person's force."""
        return contract.Topic(self.input_topic, INPUT_TYPES[self.input], DRIVER_QOS)

    @property
    def commands(self) -> contract.Topic:
        """The joint position command topic."""
        return contract.Topic(self.command_topic, 'std_msgs/msg/Float64MultiArray', DRIVER_QOS)

    def as_record(self) -> dict[str, Any]:
        """Return the profile as plain data (for session.json)."""
        record = asdict(self)
        record['joint_names'] = list(self.joint_names)
        return record


def parse_profile(name: str, block: object, source: str) -> DriverProfile:
    """Return the profile ``name`` of a YAML block, checked.

    Raises
    ------
    DriverProfileError
        A missing or empty key, an unknown input kind, a wrench profile without its frame, a
        period outside 0.5 .. 100 ms.
    """
    where = f'{source}: profile {name!r}'
    if not isinstance(block, Mapping):
        raise DriverProfileError(f'{where}: expected a mapping of keys')
    for key in REQUIRED_KEYS:
        if block.get(key) in (None, '', []):
            raise DriverProfileError(f'{where}: missing {key}')
    names = block['joint_names']
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        raise DriverProfileError(f'{where}: joint_names must be a list of names')
    if block['input'] not in INPUT_TYPES:
        raise DriverProfileError(
            f'{where}: input {block["input"]!r} is not one of {sorted(INPUT_TYPES)}'
        )
    frame = block.get('wrench_frame') or ''
    if block['input'] == 'wrench' and not frame:
        raise DriverProfileError(f'{where}: input wrench needs wrench_frame')
    period = block['period']
    if isinstance(period, bool) or not isinstance(period, int | float) or not (
        5e-4 <= period <= 0.1
    ):
        raise DriverProfileError(f'{where}: period must be 0.0005 .. 0.1 s, got {period!r}')
    topics = {key: block[key] for key in ('joint_states_topic', 'input_topic', 'command_topic')}
    for key, topic in topics.items():
        if not isinstance(topic, str) or not topic.startswith('/'):
            raise DriverProfileError(f'{where}: {key} must be an absolute topic, got {topic!r}')
    return DriverProfile(
        name=name,
        joint_states_topic=topics['joint_states_topic'],
        joint_names=tuple(names),
        input=block['input'],
        input_topic=topics['input_topic'],
        command_topic=topics['command_topic'],
        period=float(period),
        wrench_frame=frame,
    )


def load_profile(name: str, path: str | Path | None = None) -> DriverProfile:
    """Return profile ``name`` of a drivers file (default: the shipped ``config/drivers.yaml``).

    Raises
    ------
    DriverProfileError
        An unknown profile (the message lists the known ones), or a malformed one or file.
    """
    path = Path(path) if path else config_file(DRIVERS_FILE)
    try:
        document = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise DriverProfileError(f'{path}: cannot read driver profiles ({error})') from None
    if not isinstance(document, dict):
        raise DriverProfileError(f'{path}: top level must be a mapping of profile names')
    if name not in document:
        raise DriverProfileError(
            f'unknown robot driver profile {name!r} ({path} has {", ".join(sorted(document))})'
        )
    return parse_profile(name, document[name], str(path))
