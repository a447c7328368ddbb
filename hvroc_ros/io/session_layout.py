"""Every path of a study folder (BIDS-like), and the ``session.json`` sidecar of a session.

::

    ROOT/                           # 0o700 (every folder; every file 0o600: hvroc_ros.io.files)
      dataset_description.json, participants.tsv, participants.json, README  # DATASET_FILES
      sub-P07/                      # participant; the label is a pseudonym (study code)
        study.json                  # the study procedure's state and checkpoints
        model/                      # subject_identified.yaml (+ .png), gains_<high|low>.npz
        report/                     # sub-P07_report.html, metrics.json, the figures
        ses-01/
          session.json              # sidecar, updated atomically (temp file + os.replace)
          beh/                      # questionnaire answers of the session
          run-01/                   # one rosbag2 bag directory per run (written by BagWriter)
          run-01_params.yaml        # the run's node parameters, _report.json, _logs/
          run-02/                   # a restarted session gets the next run; nothing is overwritten

``session.json`` holds the participant pseudonym, session number, condition, condition order,
SHA-256 of the configuration and gains files, ``hvroc_ros.__version__``, start and stop times (UTC,
ISO 8601) and the run list. Read-modify-write of the sidecar is serialised with ``flock`` on
``.session.lock`` so that two processes cannot allocate the same run. :class:`StudyPaths` names
the files of one participant, so that no other module builds a study path by hand.

A run being allocated or recorded carries the pid, its start time and the boot id of the process
recording it: a later allocation marks such a run ``interrupted`` only once that process is gone,
so a session still recording beside another one on the same ``--out`` is never shown as
interrupted.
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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from hvroc_ros import __version__
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.files import open_private, private_dir, write_json

SIDECAR = 'session.json'
SIDECAR_FORMAT = 1
STUDY_STATE = 'study.json'
# Dataset-level files at the study root (BIDS-like; hvroc_ros.io.dataset_files writes them).
DATASET_FILES = ('dataset_description.json', 'participants.tsv', 'participants.json', 'README')
COHORT_STATE = 'cohort.json'  # a virtual cohort's settings (hvroc cohort), at the root
MAX_INDEX = 99  # ses-NN, run-NN
_LABEL_RE = re.compile(r'[A-Za-z0-9]{1,16}')  # fullmatch: '$' would let a trailing newline in
_RUN_RE = re.compile(r'^run-(\d+)')
_DIGIT_RUN_RE = re.compile(r'\d{6,}')
_DATE_FORMATS = ('%Y%m%d', '%d%m%Y', '%y%m%d', '%d%m%y')
RUN_STATES = ('allocated', 'recording', 'complete', 'refused', 'interrupted', 'repaired')


class LayoutError(HvrocError, ValueError):
    """A label, index or directory of the study layout is invalid or would be overwritten."""


def utc_now(timespec: str = 'seconds') -> str:
    """Return the time now in UTC, ISO 8601 (``2026-01-31T09:00:00Z``).

    ``timespec`` as in :meth:`datetime.datetime.isoformat`: ``'milliseconds'`` for times that
    durations of a few seconds are taken from.
    """
    return dt.datetime.now(dt.UTC).isoformat(timespec=timespec).replace('+00:00', 'Z')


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
    if not _LABEL_RE.fullmatch(participant_id):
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


def participant_dir(root: str | os.PathLike, participant_id: str) -> Path:
    """Return ``root/sub-<ID>`` (validated, not created)."""
    return Path(root) / f'sub-{validate_pseudonym(participant_id)}'


def session_dir(root: str | os.PathLike, participant_id: str, session: int) -> Path:
    """Return ``root/sub-<ID>/ses-<NN>`` (validated, not created)."""
    return participant_dir(root, participant_id) / f'ses-{_check_index(session, "session"):02d}'


def report_filename(participant: str) -> str:
    """Return ``sub-<label>_report.html``, with every character but ``[A-Za-z0-9-]`` as ``_``."""
    return f'sub-{re.sub(r"[^A-Za-z0-9-]", "_", participant)[:32] or "_"}_report.html'


class RunPaths(NamedTuple):
    """The files of one run next to its bag, all named after ``run-<NN>``."""

    bag: Path
    params: Path
    report: Path
    logs: Path


def run_paths(session_directory: str | os.PathLike, run: int) -> RunPaths:
    """Return the bag directory, parameter file, node report and log folder of ``run``."""
    stem = Path(session_directory) / f'run-{_check_index(run, "run"):02d}'
    return RunPaths(
        stem, Path(f'{stem}_params.yaml'), Path(f'{stem}_report.json'), Path(f'{stem}_logs')
    )


@dataclass(frozen=True)
class StudyPaths:
    """Where the study procedure of one participant keeps its files (nothing is created).

    Attributes
    ----------
    root : pathlib.Path
        Study data root (``--out``).
    participant : str
        Pseudonym, validated on construction.
    """

    root: Path
    participant: str

    def __post_init__(self) -> None:
        object.__setattr__(self, 'root', Path(self.root))
        validate_pseudonym(self.participant)

    @property
    def participant_dir(self) -> Path:
        """``ROOT/sub-<ID>``."""
        return participant_dir(self.root, self.participant)

    @property
    def state(self) -> Path:
        """The procedure's state, ``sub-<ID>/study.json``."""
        return self.participant_dir / STUDY_STATE

    @property
    def model_dir(self) -> Path:
        """``sub-<ID>/model``: the identified model and the gains."""
        return self.participant_dir / 'model'

    @property
    def identified_subject(self) -> Path:
        """The subject file identified from the human-only block."""
        return self.model_dir / 'subject_identified.yaml'

    @property
    def identified_figure(self) -> Path:
        """Data vs identified model (Fig. 2a), next to the subject file."""
        return self.identified_subject.with_suffix('.png')

    def gains(self, variability: str) -> Path:
        """Return the gains file synthesised for ``variability`` (``high`` or ``low``)."""
        return self.model_dir / f'gains_{variability}.npz'

    @property
    def report_dir(self) -> Path:
        """``sub-<ID>/report``: the report, its metrics and figures."""
        return self.participant_dir / 'report'

    @property
    def report(self) -> Path:
        """The participant's HTML report."""
        return self.report_dir / report_filename(self.participant)

    @property
    def metrics(self) -> Path:
        """The objective metrics of every block, ``report/metrics.json``."""
        return self.report_dir / 'metrics.json'

    @property
    def true_subject(self) -> Path:
        """A virtual participant's true parameters (the simulated participant's subject file)."""
        return self.model_dir / 'subject_true.yaml'

    @property
    def virtual_participant(self) -> Path:
        """A virtual participant's true and identified model, effects and gains (hvroc cohort)."""
        return self.model_dir / 'virtual_participant.json'

    def session(self, session: int) -> Path:
        """Return ``sub-<ID>/ses-<NN>``."""
        return session_dir(self.root, self.participant, session)

    def questionnaire_dir(self, session: int) -> Path:
        """Return ``ses-<NN>/beh``, the answers given after that session's block."""
        return self.session(session) / 'beh'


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


def _write_sidecar(directory: Path, content: Mapping[str, Any]) -> None:
    write_json(directory / SIDECAR, content, indent=2, ensure_ascii=False)


@contextmanager
def _locked(directory: Path) -> Iterator[None]:
    with open_private(directory / '.session.lock', 'a') as lock:
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
        yield  # closing the file releases the lock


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
        _write_sidecar(directory, updated)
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
    private_dir(directory)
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
            'start_time': utc_now(),
            'stop_time': None,
            'runs': [],
            **dict(extra or {}),
        }
        _write_sidecar(directory, content)
    return directory


def _boot_id() -> str | None:
    try:
        return Path('/proc/sys/kernel/random/boot_id').read_text().strip()
    except OSError:
        return None


def _process_started(pid: int) -> int | None:
    """Return a process's start time [clock ticks after boot] (tells a reused pid apart)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rpartition(')')[2].split()
    except OSError:
        return None
    return int(fields[19])  # field 22, starttime; field 3 (state) is the first after the name


def _recording_process() -> dict[str, Any]:
    """Return the fields that name this process in a run entry it allocates or records."""
    pid = os.getpid()
    return {'pid': pid, 'pid_started': _process_started(pid), 'boot_id': _boot_id()}


def run_is_live(entry: Mapping[str, Any]) -> bool:
    """Tell whether a run entry is being allocated or recorded by another process that is alive.

    An entry without a pid (written before pids were recorded), of an earlier boot, or of this
    very process (which runs one session at a time, so its earlier run is over) is not live.
    """
    pid = entry.get('pid')
    if entry.get('status') not in ('allocated', 'recording') or not isinstance(pid, int):
        return False
    if pid == os.getpid() or entry.get('boot_id') != _boot_id():
        return False
    started = _process_started(pid)
    if started is not None or entry.get('pid_started') is not None:
        return started == entry.get('pid_started')
    try:  # no /proc: the pid alone
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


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
    ``recording`` become ``interrupted`` unless their process is alive (:func:`run_is_live`). The
    new entry records this process (pid, start time, boot id). The bag directory itself is NOT
    created (``BagWriter`` creates it and refuses an existing one).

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
            if run.get('status') in ('allocated', 'recording') and not run_is_live(run):
                run['status'] = 'interrupted'
        content['runs'].append(
            {
                'run': number,
                'bag': f'run-{number:02d}',
                'status': 'allocated',
                'start_time': utc_now(),
                'stop_time': None,
                **_recording_process(),
            }
        )
        allocated.append(number)

    update_session(directory, change)
    return allocated[0], run_paths(directory, allocated[0]).bag


def update_run(directory: str | os.PathLike, run: int, **fields: Any) -> dict[str, Any]:
    """Set fields of one run entry (e.g. ``status='complete'``, ``message_count=...``).

    ``status`` must be one of :data:`RUN_STATES`; ``status='complete'`` also sets ``stop_time``,
    ``status='recording'`` records the calling process (see :func:`run_is_live`).

    Raises
    ------
    LayoutError
        Unknown run or status.
    """
    if 'status' in fields and fields['status'] not in RUN_STATES:
        raise LayoutError(f'run status must be one of {RUN_STATES}, got {fields["status"]!r}')
    if fields.get('status') == 'recording':
        fields = {**_recording_process(), **fields}

    def change(content: dict[str, Any]) -> None:
        entry = next((r for r in content['runs'] if r['run'] == run), None)
        if entry is None:
            raise LayoutError(f'{directory}: run {run} was never allocated')
        entry.update(fields)
        if fields.get('status') in ('complete', 'refused') and 'stop_time' not in fields:
            entry['stop_time'] = utc_now()

    return update_session(directory, change)


def close_session(directory: str | os.PathLike) -> dict[str, Any]:
    """Record the session's stop time; return the sidecar content."""

    def change(content: dict[str, Any]) -> None:
        content['stop_time'] = utc_now()

    return update_session(directory, change)
