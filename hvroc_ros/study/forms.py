"""The terminal form: the questionnaires after a condition, asked item by item on a text stream.

Invalid input is re-asked rather than refused, so a typo never loses the answers given so far;
the answers are returned only when every questionnaire is complete (and then written by
:func:`hvroc_ros.study.answers.write_answers`), so an aborted form leaves nothing behind.
"""

from collections.abc import Callable, Sequence
from typing import TextIO

from hvroc_ros.io.session_layout import utc_now
from hvroc_ros.study.answers import (
    ConditionAnswers,
    QuestionnaireResponse,
    check_labels,
    make_response,
)
from hvroc_ros.study.questionnaires import (
    QUESTIONNAIRES,
    Item,
    Questionnaire,
    QuestionnaireError,
    parse_answer,
)

_MAX_LISTED_VALUES = 9  # longer scales are shown as a range


class FormAbortedError(QuestionnaireError):
    """The input ended before the form was complete; nothing was stored."""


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
    return make_response(questionnaire, answers, started, now())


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
    check_labels(participant, condition, session)
    stdout.write(f'Questionnaires for participant {participant}, condition {condition}\n')
    responses = tuple(run_form(q, stdin=stdin, stdout=stdout, now=now) for q in questionnaires)
    return ConditionAnswers(participant, session, condition, False, responses)
