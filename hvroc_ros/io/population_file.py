"""The population file (``config/population.yaml``): median subject, spreads, procedure settings.

::

    median: subject_paper.yaml      # a subject file, relative to this file's folder
    spread:                         # sd of ln(parameter) across participants, each >= 0
      Q_N[v]: 0.3                   # every one of the 12 identified parameters
      ...
    procedure:                      # optional: how each virtual participant is processed
      identification: {max_outer: 2, global_points: 8, local_iterations: 10}
      synthesis: {popsize: 6, maxiter: 25}   # overrides of config/hvroc.yaml (both variants)

Every problem is one :class:`PopulationFileError` naming the file and the key.
"""

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.isoc import IdentificationSettings
from hvroc_ros.core.population import Population, spread_from_mapping
from hvroc_ros.io.subject_file import load_subject, read_yaml


class PopulationFileError(HvrocError, ValueError):
    """The population file is unreadable or a value is invalid; the message names the key."""


@dataclass(frozen=True)
class PopulationFile:
    """A loaded population file.

    Attributes
    ----------
    population : Population
    identification : IdentificationSettings
    synthesis : dict
        Overrides of the HVROC settings (both variants).
    median_file : Path
    """

    population: Population
    identification: IdentificationSettings
    synthesis: dict[str, Any]
    median_file: Path


def _mapping(document: dict, key: str, path: Path, *, required: bool = True) -> dict:
    value = document.get(key, None if required else {})
    if not isinstance(value, dict):
        raise PopulationFileError(f'{path}: {key}: missing or not a mapping')
    return value


def _identification(values: dict, path: Path) -> IdentificationSettings:
    known = {item.name: item.type for item in fields(IdentificationSettings)}
    for name, value in values.items():
        if name not in known:
            raise PopulationFileError(f'{path}: procedure.identification.{name}: unknown key; '
                                      f'known: {sorted(known)}')
        number_ok = isinstance(value, int | float) and not isinstance(value, bool)
        if not number_ok or value < 0 or (known[name] is int and not isinstance(value, int)):
            raise PopulationFileError(
                f'{path}: procedure.identification.{name}: expected a '
                f'{"non-negative integer" if known[name] is int else "number >= 0"}, '
                f'got {value!r}')
    return IdentificationSettings(**values)


def load_population(path: str | Path) -> PopulationFile:
    """Read and check a population file.

    Raises
    ------
    PopulationFileError
        A missing or negative spread, a missing median, malformed YAML, ... (naming the key).
    """
    path = Path(path)
    document = read_yaml(path, PopulationFileError, 'population file')
    if not isinstance(document, dict):
        raise PopulationFileError(f'{path}: top level must be a mapping')
    median = document.get('median')
    if not isinstance(median, str) or not median:
        raise PopulationFileError(f'{path}: median: missing (a subject file name)')
    median_file = (path.parent / median) if not Path(median).is_absolute() else Path(median)
    try:
        subject = load_subject(median_file).subject
    except HvrocError as error:
        raise PopulationFileError(f'{path}: median: {error}') from None
    spread = _mapping(document, 'spread', path)
    for name, value in spread.items():
        if isinstance(value, bool) or not isinstance(value, int | float) or not value >= 0:
            raise PopulationFileError(
                f'{path}: spread.{name}: must be a number >= 0 (sd of the log), got {value!r}')
    procedure = _mapping(document, 'procedure', path, required=False)
    unknown = sorted(set(procedure) - {'identification', 'synthesis'})
    if unknown:
        raise PopulationFileError(f'{path}: procedure: unknown key(s) {unknown}')
    identification = _identification(_mapping(procedure, 'identification', path,
                                               required=False), path)
    synthesis = _mapping(procedure, 'synthesis', path, required=False)
    try:
        population = Population(subject, spread_from_mapping(spread))
    except HvrocError as error:
        raise PopulationFileError(f'{path}: {error}') from None
    return PopulationFile(population, identification, dict(synthesis), median_file)
