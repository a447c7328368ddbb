"""HVROC synthesis settings (``config/hvroc.yaml``): a ``common`` block and one per variant."""

from pathlib import Path
from typing import Any

import yaml

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.hvroc import HvrocSettings

VARIANTS = ('high', 'low')
_FIELDS = tuple(HvrocSettings.__dataclass_fields__)


class HvrocConfigError(HvrocError, ValueError):
    """The settings file is unreadable or a value is invalid; the message names the key."""


def load_hvroc_settings(
    path: str | Path, variant: str, overrides: dict[str, Any] | None = None
) -> HvrocSettings:
    """Return the settings of ``variant`` ('high' or 'low'): ``common``, then the variant's keys.

    Parameters
    ----------
    path : str or Path
    variant : str
    overrides : dict, optional
        Values that win over the file (e.g. a seed from the command line).

    Raises
    ------
    HvrocConfigError
    """
    if variant not in VARIANTS:
        raise HvrocConfigError(f'variant: expected one of {VARIANTS}, got {variant!r}')
    try:
        document = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise HvrocConfigError(f'{path}: cannot read HVROC settings ({error})') from None
    if not isinstance(document, dict) or not isinstance(document.get(variant), dict):
        raise HvrocConfigError(f'{path}: {variant}: missing or not a mapping')
    values = {**(document.get('common') or {}), **document[variant], **(overrides or {})}
    unknown = sorted(set(values) - set(_FIELDS))
    if unknown:
        raise HvrocConfigError(f'{path}: unknown key(s) {unknown}; known: {list(_FIELDS)}')
    try:
        return HvrocSettings(**values)
    except (ValueError, TypeError) as error:
        raise HvrocConfigError(f'{path}: {variant}: {error}') from None
