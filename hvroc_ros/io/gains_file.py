"""Automation gains files (.npz): time-indexed L_A, K_A, L_H plus what is needed to check them.

The file holds the arrays and one JSON metadata string with at least ``dt``, ``horizon``,
``subject_hash`` (of the subject the gains were synthesised for), ``variability`` and the
synthesis results. Loading against a subject refuses a file made for another subject or grid.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hvroc_ros.core.automation import AutomationGains
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.human import SubjectParameters
from hvroc_ros.io.files import atomic_writer
from hvroc_ros.io.subject_file import subject_hash

FORMAT_VERSION = 1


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
    try:
        with np.load(path, allow_pickle=False) as archive:
            metadata = json.loads(str(archive['metadata']))
            gains = AutomationGains(archive['L_A'], archive['K_A'], archive['L_H'])
    except (OSError, KeyError, ValueError) as error:
        raise GainsFileError(f'{path}: not a readable gains file ({error})') from None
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
