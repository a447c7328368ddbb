"""One virtual participant through the study procedure (a Dask task), recorded or sampled.

Recorded blocks (:func:`run_recorded_participant`, ``hvroc cohort``'s default): the participant
runs :class:`hvroc_ros.study.procedure.Study` itself, its true parameters as the simulated
participant, every block a lockstep session of the node graph on the in-process transport (the
DDS graph's bags, test/run/test_inprocess.py), so the cohort is a study root of real bags, models,
answers and reports.

Sampled blocks (:func:`run_participant`, ``hvroc power``'s, many times faster): the procedure of
:mod:`hvroc_ros.study.procedure` with each block simulated by the batched Monte Carlo of
:mod:`hvroc_ros.core.montecarlo` instead of a session: the same LQS human (the simulated
participant's model and sampling equations, which :mod:`hvroc_ros.human` runs step by step and the
tests show equal to the recorded sessions) and the same automation agent, but no nodes, no bag, no
robot chain, no saturation of u_A and no trial-start reset (every reach starts exactly at rest).

Steps: the participant's true parameters drawn from the population; a human-only block;
identification from it (:func:`hvroc_ros.core.isoc.identify`, started at the population median);
synthesis of "high" and "low" for the identified model; the two assisted blocks in the order
counterbalanced from the pseudonym; the questionnaire stand-in after each. Everything random comes
from one ``SeedSequence([seed, index])``, so the result does not depend on where or when the task
runs.
"""

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hvroc_ros.core.automation import AutomationGains
from hvroc_ros.core.group_stats import effect_gap
from hvroc_ros.core.human import HumanModel, SubjectParameters, solve_human
from hvroc_ros.core.hvroc import HvrocSettings, ratios_with_gains, synthesize
from hvroc_ros.core.isoc import IdentificationSettings, identify, trial_moments
from hvroc_ros.core.metrics import reach_metrics
from hvroc_ros.core.montecarlo import Trajectories, sample_coupled_trials, sample_human_trials
from hvroc_ros.core.plant import F, P, V
from hvroc_ros.core.population import Population, draw_subject
from hvroc_ros.io.files import private_dir
from hvroc_ros.io.session_layout import StudyPaths
from hvroc_ros.io.subject_file import load_subject, save_subject, subject_to_dict
from hvroc_ros.study.answers import answers_to_dict, read_answers
from hvroc_ros.study.procedure import ASSISTED, HUMAN_SESSION, Study, StudySpec, condition_order
from hvroc_ros.study.simulated_answers import simulate_condition

# Independent random streams of one participant, in SeedSequence.spawn order.
STREAMS = ('population', 'human', 'high', 'low', 'questionnaires', 'bootstrap')
BOOTSTRAP_RESAMPLES = 1000


@dataclass(frozen=True)
class ParticipantTask:
    """Everything one virtual participant needs (picklable, sent to a Dask worker).

    Attributes
    ----------
    index : int
        1-based; the pseudonym is ``P<index:02d>`` (its parity sets the order).
    seed : int
        Cohort seed.
    population : Population
    reaches, assisted_reaches : int
        Analysed reaches of the human-only block and of each assisted block.
    settings : dict of str to HvrocSettings
        ``high`` and ``low``.
    identification : IdentificationSettings
    synthesis : dict
        The overrides of config/hvroc.yaml behind ``settings`` (recorded blocks pass them on).
    out : str
        Study data root (recorded blocks write the participant there; sampled blocks write
        nothing, the client does).
    """

    index: int
    seed: int
    population: Population
    reaches: int
    assisted_reaches: int
    settings: dict[str, HvrocSettings]
    identification: IdentificationSettings = field(default_factory=IdentificationSettings)
    synthesis: dict[str, Any] = field(default_factory=dict)
    out: str = ''

    @property
    def participant(self) -> str:
        """The pseudonym."""
        return pseudonym(self.index)


def pseudonym(index: int) -> str:
    """Return the pseudonym of the ``index``-th virtual participant, ``P01``, ``P02``, ..."""
    return f'P{index:02d}'


def streams(seed: int, index: int) -> dict[str, np.random.Generator]:
    """Return the participant's independent generators by name (see STREAMS)."""
    children = np.random.SeedSequence([seed, index]).spawn(len(STREAMS))
    return {name: np.random.default_rng(child) for name, child in zip(STREAMS, children,
                                                                        strict=True)}


def trial_array(trajectories: Trajectories) -> np.ndarray:
    """Return p, v, f of sampled trials as (M, N, 3), the layout of a recorded trial set."""
    return np.transpose(trajectories.x[:, [P, V, F], :], (2, 0, 1))


def block_metrics(trials: np.ndarray, subject: SubjectParameters) -> dict[str, Any]:
    """Scalar objective metrics of one block (trials (M, N, 3)), as ``hvroc analyze`` has them."""
    metrics = reach_metrics(trials[:, :, 0], trials[:, :, 1], subject.reach, subject.dt,
                            f=trials[:, :, 2])
    return {key: value for key, value in metrics.items() if not isinstance(value, list)}


def simulate_block(model: HumanModel, gains: AutomationGains | None, reaches: int,
                   rng: np.random.Generator) -> np.ndarray:
    """Sample a block of ``reaches`` trials (M, N, 3) of the true model, with or without gains."""
    solution = model.solution
    if gains is None:
        trajectories = sample_human_trials(model.problem, solution.L, solution.K, reaches, rng)
    else:
        trajectories = sample_coupled_trials(model.plant, model.problem, solution.L, solution.K,
                                             gains, reaches, rng)
    return trial_array(trajectories)


def gains_to_dict(gains: AutomationGains) -> dict[str, list]:
    """Return the gain arrays as nested lists (JSON)."""
    return {'L_A': gains.L_A.tolist(), 'K_A': gains.K_A.tolist(), 'L_H': gains.L_H.tolist()}


def gains_from_dict(values: dict[str, list]) -> AutomationGains:
    """Inverse of :func:`gains_to_dict`."""
    return AutomationGains(*(np.asarray(values[key], dtype=float) for key in ('L_A', 'K_A',
                                                                              'L_H')))


def run_blocks(
    participant: str, model: HumanModel, gains: dict[str, AutomationGains], human: np.ndarray,
    assisted_reaches: int, rngs: dict[str, np.random.Generator],
) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]], dict[str, dict[str, float]],
           list[dict[str, Any]]]:
    """Run the assisted blocks in the participant's order, with the answers after each.

    Parameters
    ----------
    participant : str
    model : HumanModel
        The participant's true model.
    gains : dict condition -> AutomationGains
    human : (M, N, 3) ndarray
        The human-only block, already sampled.
    assisted_reaches : int
    rngs : dict name -> Generator
        ``high``, ``low`` and ``questionnaires`` are used.

    Returns
    -------
    trials : dict condition -> (M, N, 3) ndarray
    metrics : dict condition -> scalar metrics
    scores : dict condition -> questionnaire scores
    answers : list of answer records (``answers_to_dict``), one per assisted block
    """
    trials, scores, answers = {'human': human}, {}, []
    for offset, condition in enumerate(condition_order(participant), start=1):
        trials[condition] = simulate_block(model, gains[condition], assisted_reaches,
                                           rngs[condition])
        record = simulate_condition(participant=participant, condition=condition,
                                    session=HUMAN_SESSION + offset, rng=rngs['questionnaires'])
        scores[condition] = record.scores
        answers.append(answers_to_dict(record))
    metrics = {name: block_metrics(block, model.subject) for name, block in trials.items()}
    return trials, metrics, scores, answers


def run_participant(task: ParticipantTask) -> dict[str, Any]:
    """Run one virtual participant; return a JSON-serialisable result.

    Returns
    -------
    dict
        ``participant, index, order, true_subject, identified_subject, identification`` (fit),
        ``metrics`` (condition -> scalar metrics), ``scores`` (condition -> questionnaire
        scores), ``answers`` (records to write), ``effects`` (per assisted condition the
        peak-variance ratio to human-only predicted for the identified model, predicted for the
        true model, recorded with a 95 % bootstrap interval over trials, and the gap split into
        identification error = predicted true - predicted identified and sampling error =
        recorded - predicted true), ``gains`` (condition -> arrays), ``seconds``.
    """
    import time

    started = time.perf_counter()
    rngs = streams(task.seed, task.index)
    median = task.population.median
    true_subject = draw_subject(task.population, rngs['population'])
    true_model = solve_human(true_subject)
    human = simulate_block(true_model, None, task.reaches, rngs['human'])
    identification = identify(trial_moments(human), replace(median, reach=true_subject.reach),
                              task.identification)
    identified_model = solve_human(identification.subject)
    gains, predicted = {}, {}
    for variability in ASSISTED:
        result = synthesize(identified_model, task.settings[variability])
        gains[variability] = result.gains
        predicted[variability] = {
            'identified': result.ratios.peak_var,
            'true': ratios_with_gains(true_model, task.settings[variability],
                                      result.gains).peak_var,
        }
    trials, metrics, scores, answers = run_blocks(
        task.participant, true_model, gains, human, task.assisted_reaches, rngs)
    effects = {
        variability: effect_gap(
            predicted[variability]['identified'], predicted[variability]['true'],
            trials[variability][:, :, 0], trials['human'][:, :, 0], rngs['bootstrap'],
            resamples=BOOTSTRAP_RESAMPLES,
        )
        for variability in ASSISTED
    }
    return {
        'participant': task.participant,
        'index': task.index,
        'order': list(condition_order(task.participant)),
        'true_subject': subject_to_dict(true_subject),
        'identified_subject': subject_to_dict(identification.subject),
        'identification': {'mean_rmse': identification.mean_rmse,
                           'var_relative_rmse': identification.var_relative_rmse,
                           'poorly_identifiable': identification.poorly_identifiable},
        'metrics': metrics,
        'scores': scores,
        'answers': answers,
        'effects': effects,
        'gains': {name: gains_to_dict(value) for name, value in gains.items()},
        'seconds': time.perf_counter() - started,
    }


def study_seed(seed: int, index: int) -> int:
    """Return the seed of the ``index``-th participant's study (its blocks add their session)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0] % 2**30)


def run_recorded_participant(task: ParticipantTask) -> dict[str, Any]:
    """Run one virtual participant through :class:`Study` with recorded blocks.

    The true parameters are drawn as in :func:`run_participant` (the same participant for the
    same seed) and written to the participant's ``model/subject_true.yaml``; the study then
    records the blocks (2 trials per analysed reach, the sequence alternates), identifies with
    ``task.identification``, synthesises with ``task.synthesis`` and reports the effects.

    Returns
    -------
    dict
        As :func:`run_participant` without ``answers`` and ``gains`` (they are files of the
        study), with ``bags`` (the three blocks' bag directories).
    """
    import time

    started = time.perf_counter()
    true_subject = draw_subject(task.population, streams(task.seed, task.index)['population'])
    paths = StudyPaths(Path(task.out), task.participant)
    private_dir(paths.model_dir)
    save_subject(paths.true_subject, true_subject,
                 {'virtual participant': f'hvroc cohort, seed {task.seed}, index {task.index}'})
    study = Study(StudySpec(
        task.participant, Path(task.out), human_trials=2 * task.reaches,
        assisted_trials=2 * task.assisted_reaches, seed=study_seed(task.seed, task.index),
        subject=paths.true_subject, transport='inprocess', identification=task.identification,
        synthesis=task.synthesis,
    ), report=lambda line: None)
    study.run()
    steps = study.state['steps']
    analysis = json.loads(paths.metrics.read_text(encoding='utf-8'))
    identified = load_subject(steps['identification']['subject'])
    fit = identified.metadata.get('identification', {})
    order = list(condition_order(task.participant))
    return {
        'participant': task.participant,
        'index': task.index,
        'order': order,
        'true_subject': subject_to_dict(true_subject),
        'identified_subject': subject_to_dict(identified.subject),
        'identification': {key: fit.get(key) for key in
                           ('mean_rmse', 'var_relative_rmse', 'poorly_identifiable')},
        'metrics': {name: {key: value for key, value in next(iter(by.values())).items()
                           if not isinstance(value, list)}
                    for name, by in analysis['conditions'].items()},
        'scores': {condition: read_answers(steps[f'questionnaire_{i}']['answers']).scores
                   for i, condition in enumerate(order, start=1)},
        'effects': analysis['effects'],
        'bags': [steps[name]['bag'] for name in ('human_block', 'block_1', 'block_2')],
        'seconds': time.perf_counter() - started,
    }
