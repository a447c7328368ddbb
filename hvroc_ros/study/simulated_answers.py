"""The simulated participant's questionnaire answers: a ``--sim-human`` study runs headless.

The answers are uniform over each item's scale: they exercise scoring, files and the report, and
say nothing about how a person would rate the automation. The same seed gives the same answers.
"""

from collections.abc import Callable, Sequence

import numpy as np

from hvroc_ros.io.session_layout import utc_now
from hvroc_ros.study.answers import ConditionAnswers, check_labels, make_response
from hvroc_ros.study.questionnaires import QUESTIONNAIRES, Questionnaire


def simulate_answers(questionnaire: Questionnaire, rng: np.random.Generator) -> dict[str, int]:
    """Draw one allowed raw response per item, uniformly."""
    return {
        item.key: int(item.allowed[int(rng.integers(len(item.allowed)))])
        for item in questionnaire.items
    }


def simulate_condition(
    *,
    participant: str,
    condition: str,
    rng: np.random.Generator,
    session: int = 1,
    questionnaires: Sequence[Questionnaire] = QUESTIONNAIRES,
    now: Callable[[], str] = utc_now,
) -> ConditionAnswers:
    """Stand-in for :func:`hvroc_ros.study.forms.administer`; the result is marked ``simulated``.

    Raises
    ------
    QuestionnaireError, LayoutError
        If the condition label, session or participant pseudonym is invalid.
    """
    check_labels(participant, condition, session)
    responses = []
    for questionnaire in questionnaires:
        started = now()
        answers = simulate_answers(questionnaire, rng)
        responses.append(make_response(questionnaire, answers, started, now()))
    return ConditionAnswers(participant, session, condition, True, tuple(responses))
