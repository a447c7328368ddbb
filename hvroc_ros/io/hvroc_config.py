"""HVROC synthesis settings (``config/hvroc.yaml``): a ``common`` block and one per variant.

The file is read like a subject file (a regular UTF-8 YAML file) and each value is checked for
the type its field has, so that a wrong file ends as :class:`HvrocConfigError` naming the key
instead of an optimiser's exception minutes later.
"""

from collections.abc import Iterable
from dataclasses import fields
from pathlib import Path
from typing import Any

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.hvroc import HvrocSettings
from hvroc_ros.io.subject_file import read_yaml

VARIANTS = ('high', 'low')
_FIELDS = tuple(HvrocSettings.__dataclass_fields__)
# The optimiser's counts: integers >= this (seed: the range of the commands' --seed, 0 .. 2**31-1).
_INTEGER_MINIMUM = {'popsize': 1, 'maxiter': 1, 'workers': 1, 'seed': 0}
MAX_SEED = 2**31 - 1  # the nodes' seed parameter range, which every command's seed must fit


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
    return load_hvroc_variants(path, (variant,), overrides)[variant]


def load_hvroc_variants(
    path: str | Path, variants: Iterable[str] = VARIANTS, overrides: dict[str, Any] | None = None
) -> dict[str, HvrocSettings]:
    """Return the settings of each of ``variants`` from one reading of the file.

    As :func:`load_hvroc_settings`, variant by variant.
    """
    variants = tuple(variants)
    if unknown := [v for v in variants if v not in VARIANTS]:
        raise HvrocConfigError(f'variant: expected one of {VARIANTS}, got {unknown[0]!r}')
    document = read_yaml(Path(path), HvrocConfigError, 'HVROC settings')
    if not isinstance(document, dict):
        raise HvrocConfigError(f'{path}: top level must be a mapping')
    common = document.get('common') or {}
    if not isinstance(common, dict):
        raise HvrocConfigError(f'{path}: common: not a mapping')
    return {v: _variant_settings(path, document, common, v, overrides) for v in variants}


def _variant_settings(
    path: str | Path, document: dict, common: dict, variant: str,
    overrides: dict[str, Any] | None,
) -> HvrocSettings:
    if not isinstance(document.get(variant), dict):
        raise HvrocConfigError(f'{path}: {variant}: missing or not a mapping')
    values = {**common, **document[variant], **(overrides or {})}
    unknown = sorted(map(str, set(values) - set(_FIELDS)))
    if unknown:
        raise HvrocConfigError(f'{path}: unknown key(s) {unknown}; known: {list(_FIELDS)}')
    for name, value in values.items():
        if (problem := _type_problem(name, value)) is not None:
            raise HvrocConfigError(f'{path}: {variant}: {name}: {problem}')
    try:
        return HvrocSettings(**values)
    except (ValueError, TypeError) as error:
        raise HvrocConfigError(f'{path}: {variant}: {error}') from None


def _type_problem(name: str, value: object) -> str | None:
    """Return why ``value`` does not fit field ``name`` (its annotated type, its range), or None.

    HvrocSettings checks the weights' values; the counts and flags it takes as given.
    """
    kind = {item.name: item.type for item in fields(HvrocSettings)}[name]
    if kind is bool:
        return None if isinstance(value, bool) else f'expected true or false, got {value!r}'
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            return f'expected an integer, got {value!r}'
        upper = MAX_SEED if name == 'seed' else None
        if value < _INTEGER_MINIMUM[name] or (upper is not None and value > upper):
            bound = f' .. {upper}' if upper is not None else ' or more'
            return f'must be {_INTEGER_MINIMUM[name]}{bound}, got {value}'
        return None
    if kind is float and (isinstance(value, bool) or not isinstance(value, int | float)):
        return f'expected a number, got {value!r}'
    return None
