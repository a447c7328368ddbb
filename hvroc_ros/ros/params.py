"""Parameter declaration for the session nodes: one spec table per node, defaults in one YAML.

Every default lives once, in the shipped ``config/session.yaml`` (``/**:`` for values several
nodes share, ``/**/<node>:`` for the rest, each with its unit in a comment). The node file only
says what a parameter means: :class:`Param` holds the description (with unit) and the range,
and :func:`declare_parameters` declares it with a ``ParameterDescriptor`` whose default is the
YAML value, so ``ros2 run`` works without a parameter file and ``--params-file`` / ``-p``
override as usual. Ranges are enforced by rclpy; string choices are checked here. A spec without
a YAML value is a packaging error and fails at startup.
"""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter

from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.io.node_config import SESSION_CONFIG, node_defaults
from hvroc_ros.ros.bus import BusNode

_ARRAY_TYPES = {float: Parameter.Type.DOUBLE_ARRAY, str: Parameter.Type.STRING_ARRAY}


@dataclass(frozen=True)
class Param:
    """What one parameter means.

    Attributes
    ----------
    name : str
    description : str
        Meaning and unit, e.g. ``'Sample time [s]'``.
    low, high : float or int, optional
        Inclusive range (numbers only).
    choices : tuple of str
        Allowed values of a string parameter.
    item_type : type, optional
        ``float`` or ``str`` for a list parameter (needed when its default is empty).
    """

    name: str
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    item_type: type | None = None


def _descriptor(spec: Param, default: Any) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=spec.description, read_only=True)
    if spec.choices:
        descriptor.additional_constraints = f'one of {", ".join(spec.choices)}'
    if spec.low is not None or spec.high is not None:
        low = spec.low if spec.low is not None else -1e308
        high = spec.high if spec.high is not None else 1e308
        if isinstance(default, bool) or not isinstance(default, int | float):
            raise ParameterError(f'{spec.name}: a range needs a numeric default')
        if isinstance(default, int):
            descriptor.integer_range = [
                IntegerRange(from_value=int(low), to_value=int(min(high, 2**63 - 1)), step=1)
            ]
        else:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
            ]
    return descriptor


def declare_parameters(
    node: BusNode, specs: Sequence[Param], *, defaults: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` with their shipped defaults and return the values.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : sequence of Param
    defaults : mapping, optional
        Instead of ``config/session.yaml`` (tests).

    Raises
    ------
    ParameterError
        A spec without a default, or a string outside its choices.
    """
    shipped = node_defaults(node.get_name()) if defaults is None else dict(defaults)
    values: dict[str, Any] = {}
    for spec in specs:
        if spec.name not in shipped:
            raise ParameterError(
                f'{node.get_name()}.{spec.name}: no default in {SESSION_CONFIG} (packaging error)'
            )
        default = shipped[spec.name]
        descriptor = _descriptor(spec, default)
        if isinstance(default, list) and not default:
            if spec.item_type is None:  # rclpy cannot tell the type of an empty list
                raise ParameterError(
                    f'{node.get_name()}.{spec.name}: an empty list default needs item_type'
                )
            node.declare_parameter(spec.name, _ARRAY_TYPES[spec.item_type], descriptor)
        else:
            node.declare_parameter(spec.name, default, descriptor)
        try:
            value = node.get_parameter(spec.name).value
        except ParameterUninitializedException:
            value = []
        if isinstance(value, tuple | list) or type(value).__name__ == 'array':
            value = list(value)
        if spec.choices and value not in spec.choices:
            raise ParameterError(
                f'{node.get_name()}.{spec.name}: expected one of {spec.choices}, got {value!r}'
            )
        values[spec.name] = value
    return values


def log_parameters(node: BusNode, specs: Sequence[Param], values: Mapping[str, Any]) -> None:
    """Log every parameter once at startup: ``name = value  (description)``."""
    lines = [f'{spec.name} = {values[spec.name]!r}  ({spec.description})' for spec in specs]
    node.get_logger().info('parameters:\n  ' + '\n  '.join(lines))


# Every node of a session declares it; the run file sets it for all (``/**``).
GRAPH_NODES = Param(
    'graph_nodes',
    "The session graph's node names (the run file's, from the node table); at start-up an "
    'endpoint on a contract topic beyond them stops the node; empty: no check',
    item_type=str,
)
RT_PRIO = Param(
    'rt_prio',
    'Realtime: ask for SCHED_FIFO at this priority for the loop (as lbr_fri_ros2_stack); '
    '0: normal priority [-]',
    0,
    99,
)
