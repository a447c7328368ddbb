"""``hvroc cohort``: N virtual participants on Dask, written as a study root, then the group.

With recorded blocks (the default) each participant's task runs the study procedure itself and
writes its participant folder (:func:`hvroc_ros.cohort.participant.run_recorded_participant`); the
client then writes ``model/virtual_participant.json``, which marks it done. With sampled blocks
each finished participant is written at once (on the client): ``report/metrics.json`` in the
study's format, the answers after each assisted block in ``ses-NN/beh``, a participant report
(:func:`hvroc_ros.study.report.write_report`: metrics per condition with the effect predicted for
the identified model, predicted for the true model and recorded with its interval side by side),
and last ``model/virtual_participant.json``, which marks it done. A killed cohort run again with
the same settings skips the participants already done; other settings are refused.
"""

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hvroc_ros.cohort.cluster import run_tasks
from hvroc_ros.cohort.participant import (
    ParticipantTask,
    pseudonym,
    run_participant,
    run_recorded_participant,
)
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.group_stats import MIN_PARTICIPANTS
from hvroc_ros.io.files import private_dir, write_json
from hvroc_ros.io.hvroc_config import load_hvroc_variants
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.population_file import load_population
from hvroc_ros.io.session_layout import COHORT_STATE, StudyPaths, sha256_file
from hvroc_ros.offline import PAPER_TRANSITION
from hvroc_ros.study.answers import answers_from_dict, write_answers
from hvroc_ros.study.group import write_group
from hvroc_ros.study.procedure import ASSISTED
from hvroc_ros.study.report import write_report

TRANSITION_LABEL = f'{PAPER_TRANSITION[0]:+.2f}->{PAPER_TRANSITION[1]:+.2f}'


class CohortError(HvrocError, ValueError):
    """The cohort cannot run (too few participants, other settings on resume)."""


@dataclass(frozen=True)
class CohortSpec:
    """Settings of one virtual cohort (``hvroc cohort``'s options)."""

    participants: int
    population: Path
    out: Path
    reaches: int = 75
    assisted_reaches: int | None = None
    seed: int = 0
    blocks: str = 'recorded'


def check_participants(count: int) -> int:
    """Refuse fewer participants than paired statistics need (before anything is done)."""
    if count < MIN_PARTICIPANTS:
        raise CohortError(f'--participants {count}: paired statistics need at least '
                          f'{MIN_PARTICIPANTS} participants')
    return count


def cohort_tasks(spec: CohortSpec) -> list[ParticipantTask]:
    """Return one task per participant (the population file and HVROC settings read here)."""
    check_participants(spec.participants)
    loaded = load_population(spec.population)
    settings = load_hvroc_variants(config_file('hvroc.yaml'), ASSISTED, loaded.synthesis)
    return [
        ParticipantTask(index, spec.seed, loaded.population, spec.reaches,
                        spec.assisted_reaches or spec.reaches, settings, loaded.identification,
                        loaded.synthesis, str(Path(spec.out).resolve()))
        for index in range(1, spec.participants + 1)
    ]


def settings_record(spec: CohortSpec) -> dict[str, Any]:
    """Return what a resumed cohort must share with the first run (JSON)."""
    return {
        'population_sha256': sha256_file(spec.population),
        'hvroc_sha256': sha256_file(config_file('hvroc.yaml')),
        'reaches': spec.reaches,
        'assisted_reaches': spec.assisted_reaches or spec.reaches,
        'seed': spec.seed,
        'blocks': spec.blocks,
    }


def settings_key(record: dict[str, Any]) -> str:
    """Return a short hash of a settings record."""
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()[:16]


def done_participants(root: Path, key: str, count: int) -> set[int]:
    """Return the indices of participants already written with the settings ``key``."""
    done = set()
    for index in range(1, count + 1):
        path = StudyPaths(root, pseudonym(index)).virtual_participant
        try:
            if json.loads(path.read_text(encoding='utf-8')).get('settings_key') == key:
                done.add(index)
        except (OSError, ValueError, AttributeError):
            continue
    return done


def effects_metrics(result: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Return the report's metrics per condition with the side-by-side effects added."""
    metrics = {name: dict(values) for name, values in result['metrics'].items()}
    for condition, effect in result['effects'].items():
        metrics[condition].update({
            'peak_var_ratio_predicted_identified': effect['predicted_identified'],
            'peak_var_ratio_predicted_true': effect['predicted_true'],
            'peak_var_ratio_recorded': effect['recorded'],
            'peak_var_ratio_recorded_ci_low': effect['recorded_ci'][0],
            'peak_var_ratio_recorded_ci_high': effect['recorded_ci'][1],
            'gap_identification_error': effect['identification_error'],
            'gap_sampling_error': effect['sampling_error'],
        })
    return metrics


def write_participant(root: Path, result: dict[str, Any], key: str) -> Path:
    """Write one finished virtual participant's files; the last one marks it done."""
    paths = StudyPaths(root, result['participant'])
    private_dir(paths.report_dir)
    private_dir(paths.model_dir)
    write_json(paths.metrics, {
        'conditions': {name: {TRANSITION_LABEL: values}
                       for name, values in result['metrics'].items()},
        'figures': [],
    }, indent=2)
    records = [answers_from_dict(record) for record in result['answers']]
    for record in records:
        write_answers(paths.questionnaire_dir(record.session), record)
    write_report(paths.report_dir, participant=result['participant'], figures={},
                 metrics=effects_metrics(result),
                 questionnaires={record.condition: record for record in records},
                 reproducibility={'virtual participant': 'hvroc cohort (core-level blocks)',
                                  'order': ' then '.join(result['order']),
                                  'settings key': key})
    return mark_done(root, result, key)


def mark_done(root: Path, result: dict[str, Any], key: str) -> Path:
    """Write a finished participant's ``model/virtual_participant.json`` (the done mark)."""
    path = StudyPaths(root, result['participant']).virtual_participant
    return write_json(path, {**result, 'settings_key': key, 'settings': {'sim_human': True}},
                      indent=2)


def run_cohort(spec: CohortSpec, client: Any, say: Callable[[str], None] = print,
               tasks: list[ParticipantTask] | None = None) -> dict[str, Any]:
    """Run (or resume) a cohort into ``spec.out`` and its group analysis; return the statistics.

    Raises
    ------
    CohortError
        ``spec.out`` holds a cohort made with other settings.
    """
    tasks = tasks if tasks is not None else cohort_tasks(spec)
    record = settings_record(spec)
    key = settings_key(record)
    root = Path(spec.out)
    state = root / COHORT_STATE
    if state.is_file():
        previous = json.loads(state.read_text(encoding='utf-8'))
        if previous.get('settings') != record:
            raise CohortError(f'{state} was made with other settings {previous.get("settings")};'
                              ' resume with the same ones or choose another --out')
    private_dir(root)
    write_json(state, {'settings': record, 'participants': spec.participants}, indent=2)
    done = done_participants(root, key, len(tasks))
    if done:
        say(f'resuming the cohort: {len(done)} of {len(tasks)} participants done')
    pending = [task for task in tasks if task.index not in done]
    run, write = ((run_recorded_participant, mark_done) if spec.blocks == 'recorded'
                  else (run_participant, write_participant))
    run_tasks(client, run, pending, lambda _, result: write(root, result, key), say,
              label=lambda task: task.participant)
    return write_group(root, root / 'group', extra_html=lambda names: effects_html(root, names),
                       report=say)


def effects_html(root: Path, participants: list[str]) -> str:
    """Return the group report's table of predicted and recorded effects per participant."""
    from hvroc_ros.study.report import format_number

    rows = []
    for participant in participants:
        path = StudyPaths(root, participant).virtual_participant
        if not path.is_file():
            continue
        effects = json.loads(path.read_text(encoding='utf-8'))['effects']
        for condition, effect in effects.items():
            low, high = effect['recorded_ci']
            cells = [participant, condition, effect['predicted_identified'],
                     effect['predicted_true'], effect['recorded'], f'{low:.3g} .. {high:.3g}',
                     effect['identification_error'], effect['sampling_error']]
            rows.append('<tr>' + ''.join(
                f'<td>{format_number(c, digits=3) if isinstance(c, float) else c}</td>'
                for c in cells) + '</tr>')
    head = ('<tr><th>participant</th><th>condition</th><th>predicted, identified model</th>'
            '<th>predicted, true model</th><th>recorded</th><th>95 % CI (trials)</th>'
            '<th>identification error</th><th>sampling error</th></tr>')
    return ('<h2>Peak-variance ratio to human-only per virtual participant</h2><table>'
            f'{head}{"".join(rows)}</table>')
