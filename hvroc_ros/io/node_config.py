"""The shipped node parameter defaults (``config/session.yaml``, ``config/robot.yaml``).

Read here, without rclpy, so that the runner and the nodes take their defaults from one reader.
"""

from functools import cache
from typing import Any

import yaml

from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.io.paths import config_file

SESSION_CONFIG = 'session.yaml'
SHARED_KEY = '/**'


@cache
def _load_config(path: str) -> dict[str, Any]:
    with open(path, encoding='utf-8') as stream:
        document = yaml.safe_load(stream) or {}
    if not isinstance(document, dict):
        raise ParameterError(f'{path}: top level must be a mapping of node names')
    return document


def node_defaults(node_name: str, path: str | None = None) -> dict[str, Any]:
    """Return the YAML defaults of a node: the shared ``/**`` block, then its own block."""
    document = _load_config(str(path or config_file(SESSION_CONFIG)))
    values: dict[str, Any] = {}
    for key in (SHARED_KEY, f'/**/{node_name}', node_name):
        block = document.get(key) or {}
        values.update(block.get('ros__parameters') or {})
    return values


INSTRUCTIONS = 'instructions.yaml'


def read_instructions(path: str | None = None) -> dict[str, Any]:
    """Return the display's instructions file (default: the shipped ``config/instructions.yaml``).

    Raises
    ------
    ParameterError
        If the file is missing, not UTF-8, not YAML or not a mapping.
    """
    source = str(path or config_file(INSTRUCTIONS))
    try:
        with open(source, encoding='utf-8') as stream:
            document = yaml.safe_load(stream)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise ParameterError(f'{source}: cannot read the instructions ({error})') from None
    if not isinstance(document, dict):
        raise ParameterError(f'{source}: top level must be a mapping')
    return document
