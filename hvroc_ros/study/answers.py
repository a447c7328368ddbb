"""A condition's questionnaire answers and their file, one JSON file per condition.

The terminal form (:mod:`hvroc_ros.study.forms`) and the simulated participant
(:mod:`hvroc_ros.study.simulated_answers`) both produce a :class:`ConditionAnswers`; only complete,
validated answers exist as one, so a file is written once, when the last questionnaire is done::

    {"format": 1, "participant": "P07", "session": 1, "condition": "high", "simulated": false,
     "software_version": "0.1.0", "written": "2025-01-01T10:05:00Z",
     "questionnaires": {"rtlx": {"version": "1", "source": "...", "started": "...",
                                 "completed": "...", "answers": {"mental": 35, ...},
                                 "scores": {"tlx": 41.7}}, "vdl": {...}, "jian": {...}}}

Scores are stored for a reader's convenience but recomputed from the raw answers on reading, so
a file cannot carry a score its answers do not give.
"""

import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hvroc_ros import __version__
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.files import FileError, private_dir, write_json
from hvroc_ros.io.session_layout import utc_now, validate_pseudonym
from hvroc_ros.study.questionnaires import (
    Questionnaire,
    QuestionnaireError,
    get_questionnaire,
    score_answers,
    validate_answers,
)

ANSWERS_FORMAT = 1
_CONDITION_RE = re.compile(r'^[A-Za-z0-9]{1,16}$')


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


def check_labels(participant: str, condition: str, session: int) -> None:
    """Refuse labels that could not name an answers file, before anyone answers.

    Raises
    ------
    QuestionnaireError, LayoutError
        If the condition label, session or participant pseudonym is invalid.
    """
    validate_pseudonym(participant)
    _check_condition(condition)
    _check_session(session)


def make_response(
    questionnaire: Questionnaire, answers: Mapping[str, int], started: str, completed: str
) -> QuestionnaireResponse:
    """Validate and score one questionnaire's raw answers.

    Raises
    ------
    QuestionnaireError
        If an item is missing, unknown or out of range.
    """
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
                make_response(
                    questionnaire, entry['answers'], entry['started'], entry['completed']
                )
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


def write_answers(directory: str | os.PathLike, record: ConditionAnswers) -> Path:
    """Write one condition's answers into ``directory``; never overwrite a file.

    The file is written atomically and owner-only (:mod:`hvroc_ros.io.files`): answers are
    personal data, and a crash must not leave half a file that looks like the participant's.

    Parameters
    ----------
    directory : path
        Typically ``ses-NN/beh``; created owner-only if missing.
    record : ConditionAnswers
        Complete, validated answers (from the form or the simulated participant).

    Returns
    -------
    Path
        The file written, named by :func:`answers_filename`.

    Raises
    ------
    AnswersFileError
        If the file exists already or cannot be written.

    Notes
    -----
    The existence check and the atomic replace are two steps: two processes writing the same
    participant, session and condition at the same instant could both pass the check. The study
    runs one form per station, so this is accepted.
    """
    path = Path(directory) / answers_filename(
        record.participant, record.condition, record.session
    )
    if path.exists():
        raise AnswersFileError(f'{path} exists already; answers are never overwritten')
    try:
        private_dir(path.parent)
        write_json(path, answers_to_dict(record), indent=2)
    except FileError as exc:
        raise AnswersFileError(str(exc)) from None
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
