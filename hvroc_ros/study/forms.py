"""Give the questionnaires after a condition: terminal form, seeded stand-in, answer files.

A condition's answers are kept in memory until every questionnaire is complete and valid, then
written once, as one JSON file per condition (:func:`write_answers`)::

    {"format": 1, "participant": "P07", "session": 1, "condition": "high", "simulated": false,
     "software_version": "0.1.0", "written": "2025-01-01T10:05:00Z",
     "questionnaires": {"rtlx": {"version": "1", "source": "...", "started": "...",
                                 "completed": "...", "answers": {"mental": 35, ...},
                                 "scores": {"tlx": 41.7}}, "vdl": {...}, "jian": {...}}}

The file is written atomically (temporary file, fsync, ``os.replace``) with mode 0o600 and never
overwrites an existing one. Run ``python -m hvroc_ros.study.forms --help`` for the command line.
"""

import argparse
import datetime as dt
import json
import os
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hvroc_ros import __version__
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.session_layout import validate_pseudonym
from hvroc_ros.study.questionnaires import (
    QUESTIONNAIRES,
    Item,
    Questionnaire,
    QuestionnaireError,
    get_questionnaire,
    parse_answer,
    score_answers,
    validate_answers,
)

ANSWERS_FORMAT = 1
FILE_MODE = 0o600
DIR_MODE = 0o700
_CONDITION_RE = re.compile(r'^[A-Za-z0-9]{1,16}$')
_MAX_LISTED_VALUES = 9  # longer scales are shown as a range


class FormAbortedError(QuestionnaireError):
    """The input ended before the form was complete; nothing was stored."""


class AnswersFileError(HvrocError, ValueError):
    """An answers file exists already, cannot be written, or is malformed."""


@dataclass(frozen=True)
class QuestionnaireResponse:
    """The validated answers to one questionnaire.

    Attributes
    ----------
    name, version, source : str
        Of the questionnaire table used.
    answers : dict of str to int
        Raw responses by item key.
    scores : dict of str to float
        Recomputed from ``answers`` by :func:`~hvroc_ros.study.questionnaires.score_answers`.
    started, completed : str
        UTC, ISO 8601.
    """

    name: str
    version: str
    source: str
    answers: dict[str, int]
    scores: dict[str, float]
    started: str
    completed: str


@dataclass(frozen=True)
class ConditionAnswers:
    """Everything a participant answered after one condition."""

    participant: str
    session: int
    condition: str
    simulated: bool
    responses: tuple[QuestionnaireResponse, ...]

    @property
    def scores(self) -> dict[str, float]:
        """All scores of all questionnaires in one mapping (``tlx``, ``usefulness``, ...)."""
        merged = {}
        for response in self.responses:
            merged.update(response.scores)
        return merged


def utc_now() -> str:
    """Return the current UTC time as ISO 8601 with second resolution (``...Z``)."""
    return dt.datetime.now(dt.UTC).isoformat(timespec='seconds').replace('+00:00', 'Z')


def _check_condition(condition: str) -> str:
    if not isinstance(condition, str) or not _CONDITION_RE.match(condition):
        raise QuestionnaireError(
            f'condition label {condition!r} must be 1-16 letters or digits (e.g. high, low)'
        )
    return condition


def _check_session(session: int) -> int:
    if isinstance(session, bool) or not isinstance(session, int) or not 1 <= session <= 99:
        raise QuestionnaireError(f'session must be an int in 1..99, got {session!r}')
    return session


def _response(
    questionnaire: Questionnaire, answers: Mapping[str, int], started: str, completed: str
) -> QuestionnaireResponse:
    checked = validate_answers(questionnaire, answers)
    return QuestionnaireResponse(
        name=questionnaire.name,
        version=questionnaire.version,
        source=questionnaire.source,
        answers=checked,
        scores=score_answers(questionnaire, checked),
        started=started,
        completed=completed,
    )


def scale_prompt(questionnaire: Questionnaire, item: Item) -> str:
    """Return the prompt of one item: its text and the response scale with its anchors.

    Examples
    --------
    ``  useful [+2 +1 0 -1 -2] useless`` for a Van der Laan item, ``  not at all [1 2 3 4 5 6
    7] extremely`` for a Jian et al. item, ``  very low [0, 5, ..., 100] very high`` for the TLX.
    """
    values = list(item.allowed)
    low, high = item.anchors
    if questionnaire.descending:
        values.reverse()
        left, right = high, low
    else:
        left, right = low, high
    signed = item.minimum < 0
    shown = [f'{v:+d}' if signed and v else str(v) for v in values]
    if len(shown) <= _MAX_LISTED_VALUES:
        scale = ' '.join(shown)
    else:
        scale = f'{shown[0]}, {shown[1]}, ..., {shown[-1]}'
    count = len(questionnaire.items)
    return (
        f'[{questionnaire.name} {item.number}/{count}] {item.text}\n  {left} [{scale}] {right}\n> '
    )


def ask_item(questionnaire: Questionnaire, item: Item, *, stdin: TextIO, stdout: TextIO) -> int:
    """Ask one item until a valid response is typed; return it.

    Raises
    ------
    FormAbortedError
        If ``stdin`` ends first.
    """
    while True:
        stdout.write(scale_prompt(questionnaire, item))
        stdout.flush()
        line = stdin.readline()
        if not line:
            raise FormAbortedError(
                f'{questionnaire.name} item {item.number} ({item.key}): input ended before the '
                'form was complete; nothing was stored'
            )
        try:
            return parse_answer(item, line)
        except QuestionnaireError as exc:
            stdout.write(
                f'  {questionnaire.name} item {item.number} ({item.key}): {exc}; '
                'please answer again.\n'
            )


def run_form(
    questionnaire: Questionnaire,
    *,
    stdin: TextIO,
    stdout: TextIO,
    now: Callable[[], str] = utc_now,
) -> QuestionnaireResponse:
    """Ask every item of one questionnaire in order, re-asking after invalid input.

    Parameters
    ----------
    questionnaire : Questionnaire
        The instrument.
    stdin, stdout : text streams
        Where answers are read (one per line) and prompts written; ``io.StringIO`` in tests.
    now : callable
        Returns the current UTC time as a string (for the ``started``/``completed`` stamps).

    Raises
    ------
    FormAbortedError
        If the input ends before the last item is answered.
    """
    started = now()
    stdout.write(f'\n{questionnaire.title}\n{questionnaire.instructions}\n')
    answers = {
        item.key: ask_item(questionnaire, item, stdin=stdin, stdout=stdout)
        for item in questionnaire.items
    }
    return _response(questionnaire, answers, started, now())


def simulate_answers(questionnaire: Questionnaire, rng: np.random.Generator) -> dict[str, int]:
    """Draw one allowed raw response per item, uniformly (the ``--sim-human`` stand-in).

    Parameters
    ----------
    questionnaire : Questionnaire
        The instrument.
    rng : numpy.random.Generator
        Source of randomness; the same seed gives the same answers.
    """
    return {
        item.key: int(item.allowed[int(rng.integers(len(item.allowed)))])
        for item in questionnaire.items
    }


def administer(
    *,
    participant: str,
    condition: str,
    session: int = 1,
    stdin: TextIO,
    stdout: TextIO,
    questionnaires: Sequence[Questionnaire] = QUESTIONNAIRES,
    now: Callable[[], str] = utc_now,
) -> ConditionAnswers:
    """Run the terminal forms of all questionnaires for one condition, in their fixed order.

    Raises
    ------
    FormAbortedError
        If the input ends early; nothing is returned and so nothing can be stored.
    QuestionnaireError, LayoutError
        If the condition label, session or participant pseudonym is invalid.
    """
    validate_pseudonym(participant)
    _check_condition(condition)
    _check_session(session)
    stdout.write(f'Questionnaires for participant {participant}, condition {condition}\n')
    responses = tuple(run_form(q, stdin=stdin, stdout=stdout, now=now) for q in questionnaires)
    return ConditionAnswers(participant, session, condition, False, responses)


def simulate_condition(
    *,
    participant: str,
    condition: str,
    rng: np.random.Generator,
    session: int = 1,
    questionnaires: Sequence[Questionnaire] = QUESTIONNAIRES,
    now: Callable[[], str] = utc_now,
) -> ConditionAnswers:
    """Seeded stand-in for :func:`administer`; the result is marked ``simulated``."""
    validate_pseudonym(participant)
    _check_condition(condition)
    _check_session(session)
    responses = []
    for questionnaire in questionnaires:
        started = now()
        answers = simulate_answers(questionnaire, rng)
        responses.append(_response(questionnaire, answers, started, now()))
    return ConditionAnswers(participant, session, condition, True, tuple(responses))


def answers_to_dict(record: ConditionAnswers, *, written: str | None = None) -> dict[str, Any]:
    """Return the JSON form of a condition's answers (see the module docstring)."""
    return {
        'format': ANSWERS_FORMAT,
        'participant': record.participant,
        'session': record.session,
        'condition': record.condition,
        'simulated': record.simulated,
        'software_version': __version__,
        'written': written or utc_now(),
        'questionnaires': {
            r.name: {
                'version': r.version,
                'source': r.source,
                'started': r.started,
                'completed': r.completed,
                'answers': dict(r.answers),
                'scores': dict(r.scores),
            }
            for r in record.responses
        },
    }


def answers_from_dict(data: Mapping[str, Any]) -> ConditionAnswers:
    """Rebuild a record from its JSON form; the raw answers are re-validated and re-scored.

    Raises
    ------
    AnswersFileError
        If a key is missing, the format is unknown, or a questionnaire version differs from
        the table in this package.
    QuestionnaireError
        If an answer is invalid.
    """
    try:
        if data['format'] != ANSWERS_FORMAT:
            raise AnswersFileError(f'unknown answers format {data["format"]!r}')
        responses = []
        for name, entry in data['questionnaires'].items():
            questionnaire = get_questionnaire(name)
            if entry['version'] != questionnaire.version:
                raise AnswersFileError(
                    f'{name}: answers use table version {entry["version"]!r}, this package has '
                    f'{questionnaire.version!r}'
                )
            responses.append(
                _response(questionnaire, entry['answers'], entry['started'], entry['completed'])
            )
        return ConditionAnswers(
            participant=validate_pseudonym(data['participant']),
            session=_check_session(data['session']),
            condition=_check_condition(data['condition']),
            simulated=bool(data['simulated']),
            responses=tuple(responses),
        )
    except (KeyError, TypeError, AttributeError) as exc:
        raise AnswersFileError(f'malformed answers data: missing or bad {exc}') from None


def answers_filename(participant: str, condition: str, session: int = 1) -> str:
    """Return ``sub-<ID>_ses-<NN>_task-questionnaire_cond-<condition>_beh.json``."""
    label = validate_pseudonym(participant)
    return (
        f'sub-{label}_ses-{_check_session(session):02d}_task-questionnaire_'
        f'cond-{_check_condition(condition)}_beh.json'
    )


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_answers(directory: str | os.PathLike, record: ConditionAnswers) -> Path:
    """Write one condition's answers to ``directory`` atomically, mode 0o600; never overwrite.

    Parameters
    ----------
    directory : path
        Typically ``ses-NN/beh``; created (mode 0o700) if missing.
    record : ConditionAnswers
        Complete, validated answers (from :func:`administer` or :func:`simulate_condition`).

    Returns
    -------
    Path
        The file written, named by :func:`answers_filename`.

    Raises
    ------
    AnswersFileError
        If the file exists already or cannot be written. A stale temporary file is removed.

    Notes
    -----
    The existence check and ``os.replace`` are two steps: two processes writing the same
    participant, session and condition at the same instant could both pass the check. The study
    runs one form per station, so this is accepted.
    """
    folder = Path(directory)
    folder.mkdir(mode=DIR_MODE, parents=True, exist_ok=True)
    path = folder / answers_filename(record.participant, record.condition, record.session)
    if path.exists():
        raise AnswersFileError(f'{path} exists already; answers are never overwritten')
    text = json.dumps(answers_to_dict(record), indent=2, sort_keys=False) + '\n'
    temporary = folder / f'.{path.name}.{os.getpid()}.tmp'
    try:
        fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE)
        with os.fdopen(fd, 'w', encoding='utf-8') as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temporary, FILE_MODE)  # os.open's mode is filtered by the umask
        if path.exists():
            raise AnswersFileError(f'{path} exists already; answers are never overwritten')
        os.replace(temporary, path)
    except OSError as exc:
        raise AnswersFileError(f'cannot write {path}: {exc}') from None
    finally:
        temporary.unlink(missing_ok=True)
    _fsync_dir(folder)
    return path


def read_answers(path: str | os.PathLike) -> ConditionAnswers:
    """Read an answers file back (re-validated and re-scored).

    Raises
    ------
    AnswersFileError
        If the file cannot be read or is not valid JSON of the expected form.
    """
    try:
        data = json.loads(Path(path).read_text(encoding='utf-8'))
    except (OSError, json.JSONDecodeError) as exc:
        raise AnswersFileError(f'cannot read {path}: {exc}') from None
    if not isinstance(data, Mapping):
        raise AnswersFileError(f'{path}: top level must be a JSON object')
    return answers_from_dict(data)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='python -m hvroc_ros.study.forms',
        description='Give the post-condition questionnaires (RTLX, Van der Laan, Jian et al.) '
        'in the terminal and write one answers file.',
    )
    parser.add_argument('--participant', required=True, help='pseudonym, e.g. P07')
    parser.add_argument('--condition', required=True, help='condition label, e.g. high or low')
    parser.add_argument('--session', type=int, default=1, help='session number (default 1)')
    parser.add_argument('--out', required=True, type=Path, help='directory of the answers file')
    parser.add_argument(
        '--sim-human', action='store_true', help='draw seeded answers instead of asking'
    )
    parser.add_argument('--seed', type=int, default=0, help='seed for --sim-human (default 0)')
    return parser


def main(
    argv: Sequence[str] | None = None, *, stdin: TextIO | None = None, stdout: TextIO | None = None
) -> int:
    """Command line: ask (or simulate) the questionnaires of one condition and store them.

    Returns
    -------
    int
        0 on success; 2 on invalid input, an aborted form or an existing answers file.
    """
    args = _parser().parse_args(argv)
    stdin = sys.stdin if stdin is None else stdin
    stdout = sys.stdout if stdout is None else stdout
    try:
        if args.sim_human:
            record = simulate_condition(
                participant=args.participant,
                condition=args.condition,
                session=args.session,
                rng=np.random.default_rng(args.seed),
            )
        else:
            record = administer(
                participant=args.participant,
                condition=args.condition,
                session=args.session,
                stdin=stdin,
                stdout=stdout,
            )
        path = write_answers(args.out, record)
    except HvrocError as exc:
        print(f'hvroc-questionnaire: error: {exc}', file=sys.stderr)
        return 2
    scores = ', '.join(f'{name} {value:.2f}' for name, value in record.scores.items())
    stdout.write(f'\nwrote {path}\nscores: {scores}\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
