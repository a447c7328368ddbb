"""A lab's parameter file (``--params-file FILE``), checked against the nodes' parameter tables.

The file is a ROS 2 parameter YAML in the format of ``config/*.yaml``: ``/**/<node>:``,
``<node>:`` or the shared ``/**:`` block, each holding ``ros__parameters``. A shared parameter
applies to every node that declares it. Every value is checked against the node's
:class:`~hvroc_ros.ros.params.Param` table (its range, its choices, the item type of a list)
and against the type of its shipped default, so that a bad file is refused with one line before
a session starts, instead of by a node half-way through its start-up.

The tables live in the node modules, which import rclpy; they are imported only when a file is
loaded, so that ``hvroc --help`` stays fast.
"""

import importlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.node_config import SESSION_CONFIG, SHARED_KEY, node_defaults
from hvroc_ros.io.paths import config_file

ROBOT_CONFIG = 'robot.yaml'
PARAMETERS_KEY = 'ros__parameters'
_ITEM_NAMES = {float: 'numbers', str: 'strings', int: 'integers', bool: 'booleans'}


class ParamsFileError(HvrocError, ValueError):
    """A parameter file that cannot be used; the one-line message names the file and the value."""


@dataclass(frozen=True)
class Table:
    """Where a node's parameter table and its shipped defaults are.

    Attributes
    ----------
    module : str
        Module holding ``PARAMETERS``, a sequence of :class:`~hvroc_ros.ros.params.Param`.
    configs : tuple of str
        Shipped config files (``config/``) holding the defaults, later ones over earlier ones.
    """

    module: str
    configs: tuple[str, ...] = (SESSION_CONFIG, ROBOT_CONFIG)


# Tables of nodes that are not in the session graph (``hvroc preflight``'s thresholds, under its
# node name); a command with such a table adds its entry here.
EXTRA_TABLES: dict[str, Table] = {
    'preflight': Table('hvroc_ros.run.preflight', ('preflight.yaml',)),
}


def _tables() -> dict[str, Table]:
    from hvroc_ros import graph  # the graph module is light, but only needed here

    return {**{spec.name: Table(spec.module) for spec in graph.NODES}, **EXTRA_TABLES}


def _declared(table: Table, node: str) -> tuple[Sequence[Any], dict[str, Any]]:
    """Return a node's parameter specs and their shipped defaults."""
    specs = importlib.import_module(table.module).PARAMETERS
    defaults: dict[str, Any] = {}
    for name in table.configs:
        defaults.update(node_defaults(node, str(config_file(name))))
    return specs, defaults


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return 'a boolean'
    if isinstance(value, int):
        return 'an integer'
    if isinstance(value, float):
        return 'a number'
    if isinstance(value, str):
        return 'a string'
    if isinstance(value, list):
        return 'a list'
    return f'a {type(value).__name__}'


def _item_type(spec: Any, default: list) -> type | None:
    if spec.item_type is not None:
        return spec.item_type
    return type(default[0]) if default else None


def _check_value(spec: Any, default: Any, value: Any) -> Any:
    """Return ``value`` as the node declares it (an integer where a double is due: a double).

    Raises
    ------
    ValueError
        With the problem, e.g. ``expected a number, got a string ('fast')``.
    """
    if isinstance(default, bool) or isinstance(value, bool):
        if not (isinstance(default, bool) and isinstance(value, bool)):
            raise ValueError(f'expected {_kind(default)}, got {_kind(value)} ({value!r})')
    elif isinstance(default, float) and isinstance(value, int):
        value = float(value)  # ROS 2 YAML reads 1 as an integer; the node declares a double
    elif isinstance(default, list):
        if not isinstance(value, list):
            raise ValueError(f'expected a list, got {_kind(value)} ({value!r})')
        item = _item_type(spec, default)
        if item is float:
            value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                     for v in value]
        if item is not None and not all(type(v) is item for v in value):
            raise ValueError(f'expected a list of {_ITEM_NAMES[item]}, got {value!r}')
        return value
    if type(value) is not type(default):
        raise ValueError(f'expected {_kind(default)}, got {_kind(value)} ({value!r})')
    if spec.choices and value not in spec.choices:
        raise ValueError(f'expected one of {", ".join(spec.choices)}, got {value!r}')
    low = -float('inf') if spec.low is None else spec.low
    high = float('inf') if spec.high is None else spec.high
    if isinstance(value, int | float) and not low <= value <= high:
        raise ValueError(f'{value!r} is outside its range {spec.low} .. {spec.high}')
    return value


def _node_name(key: Any) -> str:
    if not isinstance(key, str):
        return repr(key)
    return key.removeprefix('/**/')


def _read(source: Path) -> dict[Any, Any]:
    try:
        text = source.read_text(encoding='utf-8')
    except FileNotFoundError:
        raise ParamsFileError(f'{source}: no such parameter file') from None
    except (OSError, UnicodeDecodeError) as error:
        raise ParamsFileError(f'{source}: cannot read the parameter file ({error})') from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f'line {mark.line + 1}: ' if mark is not None else ''
        problem = getattr(error, 'problem', None) or ' '.join(str(error).split())
        raise ParamsFileError(f'{source}: not YAML ({where}{problem})') from None
    if not isinstance(document, dict) or not document:
        raise ParamsFileError(
            f'{source}: expected a mapping of node names to {{{PARAMETERS_KEY}: ...}}'
        )
    return document


def _blocks(source: Path, document: Mapping[Any, Any]) -> dict[str, dict[str, Any]]:
    """Return the file's parameters per key (node name or ``/**``), each block checked in form."""
    blocks: dict[str, dict[str, Any]] = {}
    for key, block in document.items():
        node = SHARED_KEY if key == SHARED_KEY else _node_name(key)
        if not isinstance(block, dict) or set(block) != {PARAMETERS_KEY}:
            raise ParamsFileError(f'{source}: {key}: expected {{{PARAMETERS_KEY}: {{...}}}}')
        values = block[PARAMETERS_KEY] or {}
        if not isinstance(values, dict):
            raise ParamsFileError(f'{source}: {key}.{PARAMETERS_KEY}: expected a mapping')
        blocks.setdefault(node, {}).update(values)
    return blocks


def file_blocks(path: str | Path) -> dict[str, dict[str, Any]]:
    """Return a parameter file's blocks as written: node name (or ``/**``) -> parameters.

    Where a value comes from (its node's block or the shared one) is needed to say which a
    session overrides; the values are checked by :func:`load_params_file`.
    """
    source = Path(path)
    return _blocks(source, _read(source))


def load_params_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a parameter file and check it against the nodes' parameter tables.

    Parameters
    ----------
    path : str or Path
        A ROS 2 parameter YAML (``/**/<node>:``, ``<node>:`` or ``/**:`` blocks).

    Returns
    -------
    dict
        Node name -> {parameter: value}; a shared (``/**``) parameter is in the dict of every
        node that declares it, a node's own value over the shared one. Integers given for
        double parameters are doubles.

    Raises
    ------
    ParamsFileError
        A missing or unreadable file, not YAML, not a mapping of node blocks, an unknown node
        or parameter, a value of the wrong type, outside its range or not one of its choices.
    """
    source = Path(path)
    blocks = _blocks(source, _read(source))
    tables = _tables()
    for node in blocks:
        if node != SHARED_KEY and node not in tables:
            raise ParamsFileError(
                f'{source}: unknown node {node!r} (one of {", ".join(sorted(tables))})'
            )
    declared = {node: _declared(tables[node], node) for node in tables}
    shared = blocks.get(SHARED_KEY, {})
    for name in shared:
        if not any(name in {s.name for s in specs} for specs, _ in declared.values()):
            raise ParamsFileError(f'{source}: /**.{name}: no node declares this parameter')
    loaded: dict[str, dict[str, Any]] = {}
    for node, (specs, defaults) in declared.items():
        by_name = {spec.name: spec for spec in specs}
        own = blocks.get(node, {})
        for name in own:
            if name not in by_name:
                raise ParamsFileError(f'{source}: {node}.{name}: unknown parameter of {node}')
        values = {name: value for name, value in shared.items() if name in by_name} | own
        for name, value in values.items():
            where = f'{node}.{name}' if name in own else f'/**.{name} (for {node})'
            try:
                checked = _check_value(by_name[name], defaults.get(name), value)
            except ValueError as error:
                raise ParamsFileError(f'{source}: {where}: {error}') from None
            loaded.setdefault(node, {})[name] = checked
    return loaded
