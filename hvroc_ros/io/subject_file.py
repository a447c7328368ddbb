"""Subject parameter files: hand-editable YAML, validated on load, with a content hash.

Keys every tool reads and writes: ``dt``, ``horizon``, ``reach``, ``plant.{mass, damping, tau1,
tau2}``, ``cost.R``, ``cost.Q_N`` (5 weights, error coordinates), ``noise.sigma`` (9 values). Any
other top-level block (e.g. ``identification``) is kept as metadata.

Every way a file can be wrong (not a regular file, not UTF-8, not YAML, not a mapping, a missing
key, a wrong type or shape) ends as :class:`SubjectFileError` naming the file and the key, so that
the commands refuse it in one line. :func:`read_yaml` is the reading half the other YAML inputs
(the HVROC settings) share.
"""

import hashlib
import json
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import yaml

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.human import SubjectParameters
from hvroc_ros.core.plant import STATE_NAMES, PlantParameters
from hvroc_ros.io.files import write_text

_MODEL_KEYS = ('dt', 'horizon', 'reach', 'plant', 'cost', 'noise')
_PLANT_DEFAULTS = PlantParameters()
# Longest horizon any command accepts (a subject file's or --horizon): the exact moments alone
# take N x 5 x 5 doubles (100000 samples: 20 MB); a typo of 50000000 would ask for 9.3 GiB.
MAX_HORIZON = 100_000

E = TypeVar('E', bound=Exception)


class SubjectFileError(HvrocError, ValueError):
    """A subject file is missing, malformed or holds invalid values; the message names the key."""


@dataclass(frozen=True)
class SubjectFile:
    """A loaded subject file.

    Attributes
    ----------
    subject : SubjectParameters
    metadata : dict
        Top-level blocks other than the model keys, as read.
    path : Path or None
    """

    subject: SubjectParameters
    metadata: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None


def horizon_bytes(horizon: int) -> int:
    """Bytes of the state covariance over ``horizon`` samples, for the too-long message."""
    return horizon * len(STATE_NAMES) ** 2 * np.dtype(float).itemsize


def check_horizon(horizon: int) -> str | None:
    """Return why ``horizon`` state samples cannot be used (2 .. MAX_HORIZON), or None."""
    if horizon < 2:
        return f'a horizon needs at least 2 samples, got {horizon}'
    if horizon > MAX_HORIZON:
        return (
            f'at most {MAX_HORIZON} samples, got {horizon} (its moments alone would take '
            f'{horizon_bytes(horizon) / 2**30:.1f} GiB)'
        )
    return None


def check_regular_file(path: Path, error: type[E], what: str) -> None:
    """Raise ``error`` unless ``path`` is a regular file (not a folder, FIFO or device).

    A FIFO or ``/dev/zero`` given as an input would block or never end instead of failing.
    """
    try:
        mode = path.stat().st_mode
    except OSError as problem:
        raise error(f'{path}: cannot read {what} ({problem.strerror})') from None
    if stat.S_ISDIR(mode):
        raise error(f'{path}: cannot read {what}: it is a folder')
    if not stat.S_ISREG(mode):
        raise error(f'{path}: cannot read {what}: not a regular file')


def read_yaml(path: Path, error: type[E], what: str) -> object:
    """Return the parsed YAML document of the regular UTF-8 file ``path``.

    Raises ``error`` naming the file and the problem (where: the line, the byte offset).
    """
    check_regular_file(path, error, what)
    try:
        text = path.read_bytes().decode('utf-8')
    except OSError as problem:
        raise error(f'{path}: cannot read {what} ({problem.strerror})') from None
    except UnicodeDecodeError as problem:
        raise error(f'{path}: {what} is not UTF-8 text (byte {problem.start})') from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as problem:
        mark = getattr(problem, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        raise error(f'{path}: malformed YAML{where}') from None


def _number(value: object, key: str) -> float:
    # PyYAML reads '1e-5' (no dot) as a string; accept it as the number a person meant.
    if isinstance(value, bool):
        raise SubjectFileError(f'{key}: expected a number, got {value!r}')
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise SubjectFileError(f'{key}: expected a number, got {value!r}') from None
    if not np.isfinite(number):
        raise SubjectFileError(f'{key}: must be finite, got {value!r}')
    return number


def _vector(value: object, length: int, key: str) -> np.ndarray:
    if not isinstance(value, list | tuple):
        raise SubjectFileError(f'{key}: expected a list of {length} numbers, got {value!r}')
    if len(value) != length:
        raise SubjectFileError(f'{key}: expected {length} values, got {len(value)}')
    return np.array([_number(item, f'{key}[{i}]') for i, item in enumerate(value)])


def _section(document: dict, key: str) -> dict:
    section = document.get(key)
    if not isinstance(section, dict):
        raise SubjectFileError(f'{key}: missing or not a mapping')
    return section


def subject_from_dict(document: object) -> SubjectFile:
    """Validate a parsed subject document and build the parameters.

    Raises
    ------
    SubjectFileError
        Naming the offending key.
    """
    if not isinstance(document, dict):
        raise SubjectFileError('subject file: top level must be a mapping')
    for key in ('dt', 'horizon', 'cost', 'noise'):
        if key not in document:
            raise SubjectFileError(f'{key}: missing')
    horizon = _number(document['horizon'], 'horizon')
    if horizon != int(horizon):
        raise SubjectFileError(f'horizon: must be an integer, got {document["horizon"]!r}')
    if (problem := check_horizon(int(horizon))) is not None:
        raise SubjectFileError(f'horizon: {problem}')
    dt = _number(document['dt'], 'dt')
    if dt <= 0:
        raise SubjectFileError(f'dt: must be > 0, got {document["dt"]!r}')
    plant_doc = document.get('plant') or {}
    if not isinstance(plant_doc, dict):
        raise SubjectFileError('plant: not a mapping')
    plant_values = {}
    for key in ('mass', 'damping', 'tau1', 'tau2'):
        value = _number(plant_doc.get(key, getattr(_PLANT_DEFAULTS, key)), f'plant.{key}')
        if value < 0 or (value == 0 and key != 'damping'):
            raise SubjectFileError(f'plant.{key}: must be > 0, got {value!r}')
        plant_values[key] = value
    cost, noise = _section(document, 'cost'), _section(document, 'noise')
    R = _number(cost.get('R'), 'cost.R')
    if R <= 0:
        raise SubjectFileError(f'cost.R: must be > 0, got {R!r}')
    Q_N = _vector(cost.get('Q_N'), 5, 'cost.Q_N')
    if np.any(Q_N < 0):
        raise SubjectFileError(f'cost.Q_N: weights must be >= 0, got {Q_N.tolist()}')
    sigma = _vector(noise.get('sigma'), 9, 'noise.sigma')
    if np.any(sigma < 0):
        bad = int(np.flatnonzero(sigma < 0)[0])
        raise SubjectFileError(f'noise.sigma[{bad}]: standard deviation must be >= 0')
    try:
        subject = SubjectParameters(
            R=R,
            Q_N=Q_N,
            sigma=sigma,
            horizon=int(horizon),
            reach=_number(document.get('reach', 0.24), 'reach'),
            plant=PlantParameters(dt=dt, **plant_values),
        )
    except HvrocError as error:  # a check of the model itself; its message names the key
        raise SubjectFileError(str(error)) from None
    metadata = {k: v for k, v in document.items() if k not in _MODEL_KEYS}
    return SubjectFile(subject, metadata)


def load_subject(path: str | Path) -> SubjectFile:
    """Load and validate a subject YAML file.

    Raises
    ------
    SubjectFileError
        If the file is missing, not a regular UTF-8 file, not YAML, or a value is invalid (the
        message names the file and the key).
    """
    path = Path(path)
    document = read_yaml(path, SubjectFileError, 'subject file')
    try:
        loaded = subject_from_dict(document)
    except SubjectFileError as error:
        raise SubjectFileError(f'{path}: {error}') from None
    return SubjectFile(loaded.subject, loaded.metadata, path)


def subject_text(subject: SubjectParameters) -> str:
    """Return the model keys of a subject as YAML text (what the run file hands the nodes)."""
    return yaml.safe_dump(
        subject_to_dict(subject), sort_keys=False, default_flow_style=True, width=10**6
    ).strip()


def subject_from_text(text: str, source: str) -> SubjectParameters:
    """Parse and validate :func:`subject_text`'s YAML; errors name ``source``."""
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise SubjectFileError(f'{source}: not YAML: {error}') from None
    if not isinstance(document, dict):
        raise SubjectFileError(f'{source}: expected a mapping of the model keys')
    try:
        return subject_from_dict(document).subject
    except SubjectFileError as error:
        raise SubjectFileError(f'{source}: {error}') from None


def subject_to_dict(subject: SubjectParameters) -> dict[str, Any]:
    """Return the model keys of a subject as plain YAML-ready types."""
    plant = subject.plant
    return {
        'dt': plant.dt,
        'horizon': subject.horizon,
        'reach': subject.reach,
        'plant': {
            'mass': plant.mass,
            'damping': plant.damping,
            'tau1': plant.tau1,
            'tau2': plant.tau2,
        },
        'cost': {'R': subject.R, 'Q_N': [float(q) for q in subject.Q_N]},
        'noise': {'sigma': [float(s) for s in subject.sigma]},
    }


def save_subject(
    path: str | Path, subject: SubjectParameters, metadata: dict[str, Any] | None = None
) -> None:
    """Write a subject file (model keys first, then ``metadata`` blocks), atomically, 0o600."""
    path = Path(path)
    document = subject_to_dict(subject) | (metadata or {})
    header = '# hvroc_ros subject file: cost.Q_N on [p - p_ref, v, f, g, p_ref]; SI units.\n'
    write_text(path, header + yaml.safe_dump(document, sort_keys=False))


def subject_hash(subject: SubjectParameters) -> str:
    """SHA-256 of the model content (not of comments or metadata), as hex."""
    canonical = json.dumps(subject_to_dict(subject), sort_keys=True, separators=(',', ':'))
    return hashlib.sha256(canonical.encode()).hexdigest()
