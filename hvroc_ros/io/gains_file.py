"""Automation gains files (.npz): time-indexed L_A, K_A, L_H plus what is needed to check them.

The file holds the arrays and one JSON metadata string with at least ``dt``, ``horizon``,
``subject_hash`` (of the subject the gains were synthesised for), ``variability`` and the
synthesis results. Loading against a subject refuses a file made for another subject or grid.
Any file that is not such an archive (empty, truncated, not a zip, another .npy, metadata that is
not a mapping, arrays of another type or shape) ends as :class:`GainsFileError` naming the file
and the key, never as numpy's or zipfile's own exception.
"""

import json
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hvroc_ros.core.automation import AutomationGains
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.human import SubjectParameters
from hvroc_ros.io.files import atomic_writer
from hvroc_ros.io.subject_file import check_regular_file, subject_hash

FORMAT_VERSION = 1
ARRAYS = ('L_A', 'K_A', 'L_H')
# Metadata keys every check needs, with the JSON types they must have.
_REQUIRED = {
    'dt': ((int, float), 'a number'),
    'horizon': ((int,), 'an integer'),
    'subject_hash': ((str,), 'a string'),
}
# What numpy and zipfile raise for a file that is not a readable .npz archive.
_UNREADABLE = (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile, zlib.error,
               NotImplementedError, RuntimeError)


class GainsFileError(HvrocError, ValueError):
    """A gains file is unreadable or does not belong to the subject it is used with."""


@dataclass(frozen=True)
class GainsFile:
    """A loaded gains file: the gains and their metadata."""

    gains: AutomationGains
    metadata: dict[str, Any] = field(default_factory=dict)


def save_gains(
    path: str | Path,
    gains: AutomationGains,
    subject: SubjectParameters,
    metadata: dict[str, Any] | None = None,
) -> None:
    """Write gains for ``subject`` to ``path`` (.npz), atomically and owner-only (0o600)."""
    path = Path(path)
    header = {
        'format_version': FORMAT_VERSION,
        'dt': subject.dt,
        'horizon': gains.horizon,
        'subject_hash': subject_hash(subject),
        **(metadata or {}),
    }
    with atomic_writer(path) as stream:
        np.savez(
            stream,
            L_A=gains.L_A,
            K_A=gains.K_A,
            L_H=gains.L_H,
            metadata=np.array(json.dumps(header)),
        )


def load_gains(path: str | Path, subject: SubjectParameters | None = None) -> GainsFile:
    """Load a gains file; with ``subject``, refuse it unless hash, dt and horizon match.

    Raises
    ------
    GainsFileError
        If the file cannot be read, or it was made for another subject, dt or horizon.
    """
    path = Path(path)
    check_regular_file(path, GainsFileError, 'gains file')
    try:
        archive = np.load(path, allow_pickle=False)
        if not isinstance(archive, np.lib.npyio.NpzFile):  # a .npy: one array, no context manager
            raise GainsFileError(f'{path}: not a gains file (a single array, not an .npz)')
        with archive:
            missing = [key for key in ('metadata', *ARRAYS) if key not in archive.files]
            if missing:
                raise GainsFileError(f'{path}: not a gains file ({", ".join(missing)} missing)')
            metadata = _metadata(path, archive['metadata'])
            arrays = {key: _array(path, archive[key], key) for key in ARRAYS}
    except GainsFileError:  # a ValueError too: already says what is wrong
        raise
    except _UNREADABLE as error:
        raise GainsFileError(f'{path}: not a readable gains file ({error or type(error).__name__})'
                             ) from None
    try:
        gains = AutomationGains(**arrays)
    except HvrocError as error:
        raise GainsFileError(f'{path}: {error}') from None
    if metadata['horizon'] != gains.horizon:
        raise GainsFileError(f'{path}: metadata.horizon {metadata["horizon"]} but the arrays '
                             f'hold a horizon of {gains.horizon}')
    if subject is not None:
        checks = (
            ('subject hash', metadata.get('subject_hash'), subject_hash(subject)),
            ('dt', metadata.get('dt'), subject.dt),
            ('horizon', gains.horizon, subject.horizon),
        )
        for name, found, expected in checks:
            if found != expected:
                raise GainsFileError(
                    f'{path}: gains were made for another subject model '
                    f'({name} {found!r}, subject has {expected!r})'
                )
    return GainsFile(gains, metadata)


def _metadata(path: Path, stored: np.ndarray) -> dict[str, Any]:
    """Return the metadata JSON object, with the keys the checks need of the right type."""
    if stored.dtype.kind != 'U' or stored.shape != ():
        raise GainsFileError(f'{path}: metadata: expected one JSON string, got a {stored.dtype} '
                             f'array of shape {stored.shape}')
    try:
        metadata = json.loads(str(stored))
    except ValueError:
        raise GainsFileError(f'{path}: metadata: not JSON') from None
    if not isinstance(metadata, dict):
        raise GainsFileError(f'{path}: metadata: expected a JSON object, got '
                             f'{type(metadata).__name__}')
    for key, (types, expected) in _REQUIRED.items():
        value = metadata.get(key)
        if isinstance(value, bool) or not isinstance(value, types):
            raise GainsFileError(f'{path}: metadata.{key}: expected {expected}, got {value!r}')
    return metadata


def _array(path: Path, stored: np.ndarray, key: str) -> np.ndarray:
    """Return gain array ``key`` if it is real and finite (NaN gains would poison every step)."""
    if stored.dtype.kind not in 'fi':
        raise GainsFileError(f'{path}: {key}: expected real numbers, got dtype {stored.dtype}')
    if not np.all(np.isfinite(stored)):
        raise GainsFileError(f'{path}: {key}: holds non-finite values')
    return stored.astype(float)
