"""BIDS-like layout of the study data: ``ROOT/sub-<ID>/ses-<NN>/`` with ``session.json``.

::

    ROOT/                         # 0o700
      sub-P07/                    # 0o700; the label is a pseudonym (study code), never a name
        ses-01/                   # 0o700
          session.json            # 0o600; sidecar, updated atomically (temp file + os.replace)
          run-01/                 # one rosbag2 bag directory per run (written by BagWriter)
          run-02/                 # a restarted session gets the next run; nothing is overwritten

``session.json`` holds the participant pseudonym, session number, condition, condition order,
SHA-256 of the configuration and gains files, ``hvroc_ros.__version__``, start and stop times (UTC,
ISO 8601) and the run list. Read-modify-write of the sidecar is serialised with ``flock`` on
``.session.lock`` so that two processes cannot allocate the same run.
"""

import copy
import datetime as dt
import fcntl
import hashlib
import json
import os
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from hvroc_ros import __version__
from hvroc_ros.core.exceptions import HvrocError

SIDECAR = 'session.json'
SIDECAR_FORMAT = 1
DIR_MODE = 0o700
FILE_MODE = 0o600
MAX_INDEX = 99  # ses-NN, run-NN
_LABEL_RE = re.compile(r'^[A-Za-z0-9]{1,16}$')
_RUN_RE = re.compile(r'^run-(\d+)')
_DIGIT_RUN_RE = re.compile(r'\d{6,}')
_DATE_FORMATS = ('%Y%m%d', '%d%m%Y', '%y%m%d', '%d%m%y')
RUN_STATES = ('allocated', 'recording', 'complete', 'interrupted', 'repaired')


class LayoutError(HvrocError, ValueError):
    """A label, index or directory of the study layout is invalid or would be overwritten."""


def _utc_now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec='seconds').replace('+00:00', 'Z')


def _looks_like_date(digits: str) -> bool:
    for start in range(len(digits) - 5):
        for fmt in _DATE_FORMATS:
            width = 8 if fmt.endswith('%Y') or fmt.startswith('%Y') else 6
            try:
                day = dt.datetime.strptime(digits[start : start + width], fmt)
            except ValueError:
                continue
            if 1900 <= day.year <= 2100:
                return True
    return False


def validate_pseudonym(participant_id: str) -> str:
    """Return ``participant_id`` if it is a study code usable as a BIDS ``sub-`` label.

    A pseudonym has 1-16 letters or digits, at least one digit (``P07``, ``07``, ``S012``), and no
    run of 6 or more digits that reads as a date (a birth date would identify a person).

    Raises
    ------
    LayoutError
        With the reason: spaces, punctuation, e-mail or name-like text, a date, a ``sub-`` prefix.
    """
    if not isinstance(participant_id, str):
        raise LayoutError(f'participant ID must be a str, got {type(participant_id).__name__}')
    hint = "use the study code only, e.g. 'P07' (names and birth dates are personal data)"
    if participant_id.startswith('sub-'):
        raise LayoutError(f"participant ID {participant_id!r}: give the label without 'sub-'")
    if not _LABEL_RE.match(participant_id):
        raise LayoutError(
            f'participant ID {participant_id!r} is not a pseudonym: only 1-16 letters and digits '
            f'are allowed (no spaces, dots, @, hyphens or underscores); {hint}'
        )
    if not any(c.isdigit() for c in participant_id):
        raise LayoutError(
            f'participant ID {participant_id!r} has no digit and looks like a name; {hint}'
        )
    if any(_looks_like_date(run) for run in _DIGIT_RUN_RE.findall(participant_id)):
        raise LayoutError(
            f'participant ID {participant_id!r} contains what looks like a date; {hint}'
        )
    return participant_id


def _check_index(value: int, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_INDEX:
        raise LayoutError(f'{name} must be an int in 1..{MAX_INDEX}, got {value!r}')
    return value


def make_private_dir(path: Path) -> None:
    """Create ``path`` (its parent must exist) readable by its owner only; accept it if present."""
    try:
        path.mkdir(mode=DIR_MODE)
    except FileExistsError:
        if not path.is_dir():
            raise LayoutError(f'{path} exists and is not a directory') from None
        return
    os.chmod(path, DIR_MODE)  # mkdir's mode is filtered by the umask; be explicit


def session_dir(root: str | os.PathLike, participant_id: str, session: int) -> Path:
    """Return ``root/sub-<ID>/ses-<NN>`` (validated, not created)."""
    label = validate_pseudonym(participant_id)
    return Path(root) / f'sub-{label}' / f'ses-{_check_index(session, "session"):02d}'


def sha256_file(path: str | os.PathLike, *, block_size: int = 1 << 20) -> str:
    """Return the hex SHA-256 of a file's bytes, read in blocks.

    Raises
    ------
    LayoutError
        If the file cannot be read.
    """
    digest = hashlib.sha256()
    try:
        with open(path, 'rb') as stream:
            while block := stream.read(block_size):
                digest.update(block)
    except OSError as exc:
        raise LayoutError(f'cannot hash {path}: {exc}') from None
    return digest.hexdigest()


def write_json_atomic(path: Path, content: Mapping[str, Any]) -> None:
    """Write ``content`` as JSON to ``path`` (mode 0o600) via a synced temporary file."""
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, FILE_MODE)
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as stream:
            json.dump(content, stream, indent=2, ensure_ascii=False)
            stream.write('\n')
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


@contextmanager
def _locked(directory: Path) -> Iterator[None]:
    fd = os.open(directory / '.session.lock', os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, FILE_MODE)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def read_session(directory: str | os.PathLike) -> dict[str, Any]:
    """Return the parsed ``session.json`` of a session directory.

    Raises
    ------
    LayoutError
        If it is missing or not valid JSON.
    """
    path = Path(directory) / SIDECAR
    try:
        return json.loads(path.read_text(encoding='utf-8'))
    except FileNotFoundError:
        raise LayoutError(
            f'{path} does not exist; create the session with open_session()'
        ) from None
    except (OSError, json.JSONDecodeError) as exc:
        raise LayoutError(f'cannot read {path}: {exc}') from None


def update_session(
    directory: str | os.PathLike, change: Callable[[dict[str, Any]], None]
) -> dict[str, Any]:
    """Apply ``change`` to the sidecar in place and write it atomically; return the new content.

    Read-modify-write runs under an exclusive lock; if ``change`` raises, the file is untouched.
    """
    directory = Path(directory)
    with _locked(directory):
        content = read_session(directory)
        updated = copy.deepcopy(content)
        change(updated)
        write_json_atomic(directory / SIDECAR, updated)
    return updated


def open_session(
    root: str | os.PathLike,
    participant_id: str,
    session: int,
    *,
    condition: str,
    order: str | Sequence[str],
    config_path: str | os.PathLike | None = None,
    gains_path: str | os.PathLike | None = None,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Create (or reopen after a restart) a session directory with its ``session.json``.

    Parameters
    ----------
    root : str or os.PathLike
        Study data root; created with mode 0o700 if missing.
    participant_id : str
        Pseudonym, see :func:`validate_pseudonym`.
    session : int
        Session number 1..99.
    condition : str
        Condition of this session (e.g. ``'A'``).
    order : str or sequence of str
        Counterbalanced condition order (e.g. ``'AB'``).
    config_path, gains_path : path, optional
        Files whose SHA-256 is recorded (``config_sha256``, ``gains_sha256``).
    extra : mapping, optional
        More JSON-serialisable fields (never personal data).

    Returns
    -------
    pathlib.Path
        The session directory.

    Raises
    ------
    LayoutError
        Bad pseudonym or index, or a reopened session whose condition, order or hashes differ.
    """
    directory = session_dir(root, participant_id, session)
    if not condition or not isinstance(condition, str):
        raise LayoutError(f'condition must be a non-empty str, got {condition!r}')
    fields = {
        'participant_id': participant_id,
        'session': session,
        'condition': condition,
        'order': order if isinstance(order, str) else list(order),
        'config_sha256': sha256_file(config_path) if config_path is not None else None,
        'gains_sha256': sha256_file(gains_path) if gains_path is not None else None,
    }
    for path in (Path(root), directory.parent, directory):
        make_private_dir(path)
    with _locked(directory):
        if (directory / SIDECAR).exists():
            existing = read_session(directory)
            changed = {k: (existing.get(k), v) for k, v in fields.items() if existing.get(k) != v}
            if changed:
                raise LayoutError(
                    f'{directory / SIDECAR} exists with different values {changed} '
                    '(stored, given); use a new session number instead of mixing settings'
                )
            return directory
        content = {
            'format_version': SIDECAR_FORMAT,
            **fields,
            'software_version': __version__,
            'start_time': _utc_now(),
            'stop_time': None,
            'runs': [],
            **dict(extra or {}),
        }
        write_json_atomic(directory / SIDECAR, content)
    return directory


def _existing_runs(directory: Path, content: Mapping[str, Any]) -> set[int]:
    numbers = {int(run['run']) for run in content.get('runs', [])}
    for entry in directory.iterdir():
        if match := _RUN_RE.match(entry.name):
            numbers.add(int(match.group(1)))
    return numbers


def allocate_run(directory: str | os.PathLike) -> tuple[int, Path]:
    """Reserve the next run number of a session and return it with its bag directory path.

    The number is one above every run in the sidecar and every ``run-NN*`` entry on disk, so a
    restarted session never reuses or overwrites a run. Earlier runs still marked ``allocated`` or
    ``recording`` become ``interrupted``. The bag directory itself is NOT created (``BagWriter``
    creates it and refuses an existing one).

    Raises
    ------
    LayoutError
        If the session has no sidecar or all run numbers are used.
    """
    directory = Path(directory)
    allocated: list[int] = []

    def change(content: dict[str, Any]) -> None:
        number = max(_existing_runs(directory, content), default=0) + 1
        if number > MAX_INDEX:
            raise LayoutError(f'{directory}: no run number left (max {MAX_INDEX})')
        for run in content['runs']:
            if run.get('status') in ('allocated', 'recording'):
                run['status'] = 'interrupted'
        content['runs'].append(
            {
                'run': number,
                'bag': f'run-{number:02d}',
                'status': 'allocated',
                'start_time': _utc_now(),
                'stop_time': None,
            }
        )
        allocated.append(number)

    update_session(directory, change)
    return allocated[0], directory / f'run-{allocated[0]:02d}'


def update_run(directory: str | os.PathLike, run: int, **fields: Any) -> dict[str, Any]:
    """Set fields of one run entry (e.g. ``status='complete'``, ``message_count=...``).

    ``status`` must be one of :data:`RUN_STATES`; ``status='complete'`` also sets ``stop_time``.

    Raises
    ------
    LayoutError
        Unknown run or status.
    """
    if 'status' in fields and fields['status'] not in RUN_STATES:
        raise LayoutError(f'run status must be one of {RUN_STATES}, got {fields["status"]!r}')

    def change(content: dict[str, Any]) -> None:
        entry = next((r for r in content['runs'] if r['run'] == run), None)
        if entry is None:
            raise LayoutError(f'{directory}: run {run} was never allocated')
        entry.update(fields)
        if fields.get('status') == 'complete' and 'stop_time' not in fields:
            entry['stop_time'] = _utc_now()

    return update_session(directory, change)


def close_session(directory: str | os.PathLike) -> dict[str, Any]:
    """Record the session's stop time; return the sidecar content."""

    def change(content: dict[str, Any]) -> None:
        content['stop_time'] = _utc_now()

    return update_session(directory, change)
