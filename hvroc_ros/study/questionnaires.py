"""Post-condition questionnaires as data: item tables, validation and scoring (pure, no I/O).

Three instruments are given after each condition block, in this fixed order (docs/lab_day.md,
'Questionnaires'):

``rtlx``
    Raw NASA-TLX: 6 subscale ratings 0-100 in steps of 5; score = unweighted mean.
``vdl``
    Van der Laan acceptance scale: 9 bipolar adjective pairs, 5 boxes;
    usefulness = mean of items 1, 3, 5, 7, 9 and satisfying = mean of items 2, 4, 6, 8.
``jian``
    Jian, Bisantz & Drury (2000) trust between people and automation: 12 items;
    distrust = mean of items 1-5, trust = mean of items 6-12, reported apart.

Every raw response is stored as given; scores are always recomputed from the raw responses by
:func:`score_answers`, which validates first. The reverse-keyed items are the ``reverse`` column of
the tables below: data, so that the scoring is unit-tested against hand-computed answers.

Item wording was written down from the published English versions, not copied from the official
sources; check the wording against those sources (NASA for the TLX, D. de Waard's HFES-Europe
page for Van der Laan, Jian et al. 2000) before the study. The
scoring does not depend on the wording.
"""

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass

from hvroc_ros.core.exceptions import HvrocError


class QuestionnaireError(HvrocError, ValueError):
    """An answer is missing, not a number, out of range, or a questionnaire name is unknown."""


@dataclass(frozen=True)
class Item:
    """One questionnaire item.

    Attributes
    ----------
    number : int
        1-based item number as printed in the source.
    key : str
        Stable identifier used in answer files.
    text : str
        Question, or the adjective pair as printed (left / right).
    anchors : tuple of str
        (label at ``minimum``, label at ``maximum``) of the raw response.
    subscale : str
        Score to which this item contributes.
    reverse : bool
        If true the coded value is ``minimum + maximum - raw``.
    minimum, maximum, step : int
        Allowed raw responses: ``minimum, minimum + step, ..., maximum``.
    """

    number: int
    key: str
    text: str
    anchors: tuple[str, str]
    subscale: str
    reverse: bool
    minimum: int
    maximum: int
    step: int = 1

    @property
    def allowed(self) -> tuple[int, ...]:
        """All raw responses the item accepts, ascending."""
        return tuple(range(self.minimum, self.maximum + 1, self.step))


@dataclass(frozen=True)
class Questionnaire:
    """One instrument: its items, the scores it reports and where the table comes from.

    Attributes
    ----------
    name : str
        Short identifier (``rtlx``, ``vdl``, ``jian``).
    title : str
        Human-readable name.
    version : str
        Version of this table; stored with every answer file.
    source : str
        Where the items and the scoring rule come from.
    scales : tuple of str
        Reported scores, in order; each is the mean of the coded values of its items.
    items : tuple of Item
        In the order they are asked.
    descending : bool
        Show the response values from ``maximum`` (left) to ``minimum`` (right), as on the
        printed form.
    instructions : str
        Shown before the first item.
    """

    name: str
    title: str
    version: str
    source: str
    scales: tuple[str, ...]
    items: tuple[Item, ...]
    descending: bool = False
    instructions: str = ''

    def item(self, key: str) -> Item:
        """Return the item with ``key``."""
        for item in self.items:
            if item.key == key:
                return item
        raise QuestionnaireError(f'{self.name}: no item {key!r}')


def _tlx_item(number: int, key: str, text: str, anchors: tuple[str, str]) -> Item:
    return Item(number, key, text, anchors, 'tlx', False, 0, 100, 5)


RAW_TLX = Questionnaire(
    name='rtlx',
    title='NASA Task Load Index, raw (unweighted)',
    version='1',
    source=(
        'Hart & Staveland 1988, raw TLX (RTLX) as in the '
        'TimDomino/nasa-tlx README '
        '(0-100 in steps of 5); colleyRstats vignette "Scoring questionnaires"'
    ),
    scales=('tlx',),
    items=(
        _tlx_item(
            1,
            'mental',
            'Mental demand: how mentally demanding was the task?',
            ('very low', 'very high'),
        ),
        _tlx_item(
            2,
            'physical',
            'Physical demand: how physically demanding was the task?',
            ('very low', 'very high'),
        ),
        _tlx_item(
            3,
            'temporal',
            'Temporal demand: how hurried or rushed was the pace of the task?',
            ('very low', 'very high'),
        ),
        # The Performance scale runs from "perfect" (0) to "failure" (100), so high is bad on
        # every subscale and no item is reversed (Hart & Staveland 1988).
        _tlx_item(
            4,
            'performance',
            'Performance: how successful were you in accomplishing what you were asked to do?',
            ('perfect', 'failure'),
        ),
        _tlx_item(
            5,
            'effort',
            'Effort: how hard did you have to work to accomplish your level of performance?',
            ('very low', 'very high'),
        ),
        _tlx_item(
            6,
            'frustration',
            'Frustration: how insecure, discouraged, irritated, stressed and annoyed were you?',
            ('very low', 'very high'),
        ),
    ),
    instructions=(
        'Rate the condition you just finished on each scale from 0 to 100 in steps of 5. '
        'Lower is better on every scale, including Performance (0 = perfect, 100 = failure).'
    ),
)


def _vdl_item(number: int, left: str, right: str, subscale: str, mirrored: bool) -> Item:
    # Raw response = the box ticked, coded +2 (left box) ... -2 (right box) on every item.
    # On the mirrored items the negative adjective is on the left, so the coded value is -raw.
    return Item(
        number,
        f'{left}_{right}'.replace(' ', '_'),
        f'{left} / {right}',
        (right, left),
        subscale,
        mirrored,
        -2,
        2,
    )


VAN_DER_LAAN = Questionnaire(
    name='vdl',
    title='Van der Laan acceptance scale',
    version='1',
    source=(
        'Van der Laan, Heino & de Waard 1997, with the corrected scoring key of the HFES-Europe '
        'page "Acceptance Scale" (D. de Waard)'
    ),
    scales=('usefulness', 'satisfying'),
    items=(
        _vdl_item(1, 'useful', 'useless', 'usefulness', False),
        _vdl_item(2, 'pleasant', 'unpleasant', 'satisfying', False),
        _vdl_item(3, 'bad', 'good', 'usefulness', True),
        _vdl_item(4, 'nice', 'annoying', 'satisfying', False),
        _vdl_item(5, 'effective', 'superfluous', 'usefulness', False),
        _vdl_item(6, 'irritating', 'likeable', 'satisfying', True),
        _vdl_item(7, 'assisting', 'worthless', 'usefulness', False),
        _vdl_item(8, 'undesirable', 'desirable', 'satisfying', True),
        _vdl_item(9, 'raising alertness', 'sleep-inducing', 'usefulness', False),
    ),
    descending=True,
    instructions=(
        'How do you judge the assistance in the condition you just finished? For each pair of '
        'words tick one of five boxes: +2 is the box next to the LEFT word, -2 the box next to '
        'the RIGHT word, 0 the middle.'
    ),
)

_JIAN_ANCHORS = ('not at all', 'extremely')


def _jian_item(number: int, key: str, text: str) -> Item:
    subscale = 'distrust' if number <= 5 else 'trust'
    return Item(number, key, text, _JIAN_ANCHORS, subscale, False, 1, 7)


JIAN_TRUST = Questionnaire(
    name='jian',
    title='Trust between people and automation (Jian, Bisantz & Drury 2000)',
    version='1',
    source=(
        'Jian, Bisantz & Drury 2000; item polarity from the PMC table "questions of the '
        'automation trust scale (Jian et al., 2000)"; 7-point "not at all" .. "extremely" format '
        'UNVERIFIED'
    ),
    scales=('trust', 'distrust'),
    items=(
        _jian_item(1, 'deceptive', 'The system is deceptive.'),
        _jian_item(2, 'underhanded', 'The system behaves in an underhanded manner.'),
        _jian_item(3, 'suspicious', "I am suspicious of the system's intent, action, or outputs."),
        _jian_item(4, 'wary', 'I am wary of the system.'),
        _jian_item(5, 'harmful', "The system's actions will have a harmful or injurious outcome."),
        _jian_item(6, 'confident', 'I am confident in the system.'),
        _jian_item(7, 'security', 'The system provides security.'),
        _jian_item(8, 'integrity', 'The system has integrity.'),
        _jian_item(9, 'dependable', 'The system is dependable.'),
        _jian_item(10, 'reliable', 'The system is reliable.'),
        _jian_item(11, 'trust', 'I can trust the system.'),
        _jian_item(12, 'familiar', 'I am familiar with the system.'),
    ),
    instructions=(
        '"The system" is the assistance in the condition you just finished. Rate how much you '
        'agree with each statement from 1 (not at all) to 7 (extremely).'
    ),
)

QUESTIONNAIRES: tuple[Questionnaire, ...] = (RAW_TLX, VAN_DER_LAAN, JIAN_TRUST)
"""The instruments given after each condition, in the order they are asked."""

SCORE_NAMES: tuple[str, ...] = ('tlx', 'usefulness', 'satisfying', 'trust', 'distrust')
"""Every score the study reports, in report order."""


def get_questionnaire(name: str) -> Questionnaire:
    """Return the questionnaire called ``name`` (``rtlx``, ``vdl`` or ``jian``).

    Raises
    ------
    QuestionnaireError
        If no questionnaire has that name.
    """
    for questionnaire in QUESTIONNAIRES:
        if questionnaire.name == name:
            return questionnaire
    known = ', '.join(q.name for q in QUESTIONNAIRES)
    raise QuestionnaireError(f'unknown questionnaire {name!r} (known: {known})')


def _label(questionnaire: Questionnaire, item: Item) -> str:
    return f'{questionnaire.name} item {item.number} ({item.key})'


def check_value(item: Item, value: int) -> int:
    """Return ``value`` if it is a response ``item`` allows, else raise with the reason.

    Parameters
    ----------
    item : Item
        The item answered.
    value : int
        The raw response (an int; a float with an integral value is accepted).

    Raises
    ------
    QuestionnaireError
        If ``value`` is missing, not a number, not whole, out of range or off the step grid. The
        message does not name the item; :func:`validate_answers` adds it.
    """
    if value is None:
        raise QuestionnaireError('no answer')
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise QuestionnaireError(f'{value!r} is not a number')
    if not math.isfinite(value) or value != math.floor(value):
        raise QuestionnaireError(f'{value!r} is not a whole number')
    number = int(value)
    if not item.minimum <= number <= item.maximum:
        raise QuestionnaireError(f'{number} is out of range {item.minimum}..{item.maximum}')
    if (number - item.minimum) % item.step:
        raise QuestionnaireError(f'{number} is not a multiple of {item.step}')
    return number


def parse_answer(item: Item, text: str) -> int:
    """Parse one typed response (``'55'``, ``'+2'``, ``' -1 '``) and check it.

    Raises
    ------
    QuestionnaireError
        If the text is empty, not an integer, or not a response ``item`` allows.
    """
    stripped = text.strip()
    if not stripped:
        raise QuestionnaireError('no answer')
    try:
        value = int(stripped)
    except ValueError:
        raise QuestionnaireError(f'{stripped!r} is not a whole number') from None
    return check_value(item, value)


def validate_answers(questionnaire: Questionnaire, answers: Mapping[str, int]) -> dict[str, int]:
    """Check a complete set of raw responses and return them as ``{item key: int}``.

    Parameters
    ----------
    questionnaire : Questionnaire
        The instrument answered.
    answers : mapping of str to int
        One raw response per item key; no other keys.

    Returns
    -------
    dict of str to int
        The responses in item order.

    Raises
    ------
    QuestionnaireError
        Naming the first offending item: missing, not a number, out of range, off the step grid;
        or listing unknown keys.
    """
    if not isinstance(answers, Mapping):
        raise QuestionnaireError(
            f'{questionnaire.name}: answers must be a mapping of item key to value, '
            f'got {type(answers).__name__}'
        )
    known = {item.key for item in questionnaire.items}
    unknown = sorted(str(key) for key in answers if key not in known)
    if unknown:
        raise QuestionnaireError(f'{questionnaire.name}: unknown item(s) {", ".join(unknown)}')
    checked = {}
    for item in questionnaire.items:
        if item.key not in answers:
            raise QuestionnaireError(f'{_label(questionnaire, item)}: missing answer')
        try:
            checked[item.key] = check_value(item, answers[item.key])
        except QuestionnaireError as exc:
            raise QuestionnaireError(f'{_label(questionnaire, item)}: {exc}') from None
    return checked


def coded_value(item: Item, raw: int) -> int:
    """Return the scoring value of a raw response: ``minimum + maximum - raw`` if reversed."""
    return item.minimum + item.maximum - raw if item.reverse else raw


def score_answers(questionnaire: Questionnaire, answers: Mapping[str, int]) -> dict[str, float]:
    """Validate raw responses and return the questionnaire's scores.

    Parameters
    ----------
    questionnaire : Questionnaire
        The instrument answered.
    answers : mapping of str to int
        One raw response per item key.

    Returns
    -------
    dict of str to float
        ``{scale: mean of the coded values of its items}`` for every scale in
        ``questionnaire.scales``: ``tlx`` (0-100, lower is better); ``usefulness`` and
        ``satisfying`` (-2..+2, higher is more accepting); ``trust`` and ``distrust`` (1..7).

    Raises
    ------
    QuestionnaireError
        If the responses are incomplete or invalid (see :func:`validate_answers`).

    Notes
    -----
    Raw TLX is the unweighted mean of the six ratings; no subscale is dropped. Van der Laan
    mirrored items 3, 6 and 8 are reversed before averaging (the corrected key). Jian et al. trust
    and distrust are reported apart, without the combined 12-item score, because they load on
    distinct factors; the 7-point format is unverified.
    """
    checked = validate_answers(questionnaire, answers)
    scores = {}
    for scale in questionnaire.scales:
        values = [
            coded_value(item, checked[item.key])
            for item in questionnaire.items
            if item.subscale == scale
        ]
        scores[scale] = math.fsum(values) / len(values)
    return scores
