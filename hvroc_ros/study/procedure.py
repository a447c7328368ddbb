"""The study procedure of one participant, with checkpoints (paper, "Study Procedure").

1. a human-only block, recorded; 2. identification of the participant's model from it;
3. synthesis of the "high" and "low" gains; 4. two assisted blocks in the order counterbalanced
from the participant index (odd: high first, even: low first), each recorded and 5. followed by
the questionnaires; 6. the report.

State lives in ``OUT/sub-<ID>/study.json``, written atomically: the settings, the order and the
configuration hashes are fixed before the first trial and never re-drawn; each step is marked
done with its outputs. Running the same command again skips what is done and redoes the step
that was interrupted; an interrupted block is recorded again as the next run of its session
(the layout never overwrites a run), and its unfinished run is marked ``interrupted``.
"""

import json
import re
from collections.abc import Callable
from dataclasses import MISSING, asdict, dataclass, fields
from pathlib import Path
from typing import Any, TextIO

import numpy as np

import hvroc_ros
from hvroc_ros.analysis.segment import segment
from hvroc_ros.analysis.summary import write_session_analysis
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.files import private_dir, write_json
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.session_layout import (
    STUDY_STATE,
    StudyPaths,
    sha256_file,
    validate_pseudonym,
)
from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec
from hvroc_ros.study.answers import answers_filename, read_answers, write_answers
from hvroc_ros.study.forms import administer
from hvroc_ros.study.report import write_report
from hvroc_ros.study.simulated_answers import simulate_condition
from hvroc_ros.workflow import PAPER_TRANSITION, identify_from_bags, synthesize_to_file

STATE_FILE = STUDY_STATE
ASSISTED = ('high', 'low')
HUMAN_SESSION = 1


class StudyError(HvrocError, RuntimeError):
    """The study cannot go on (changed settings on resume, a failed block, ...)."""


@dataclass(frozen=True)
class StudySpec:
    """Settings of one participant's study; fixed once the study has started.

    Attributes
    ----------
    participant : str
        Pseudonym with a digit (its number sets the condition order).
    out : Path
        Study data root.
    sim_human : bool
        Simulated participant (lockstep, seeded questionnaire answers).
    human_trials, assisted_trials : int, optional
        Reaches per block (default: config/session.yaml).
    seed : int
    subject : Path, optional
        The simulated participant's parameters (default: the paper's subject).
    display : str, optional
        Start the falling-block display in every block (``windowed`` or ``fullscreen`` with a
        person, ``headless`` to record its frame flips without a screen).
    """

    participant: str
    out: Path
    sim_human: bool = True
    human_trials: int | None = None
    assisted_trials: int | None = None
    seed: int = 0
    subject: Path | None = None
    display: str | None = None


def condition_order(participant: str) -> tuple[str, str]:
    """AB/BA from the participant's number: odd -> (high, low), even -> (low, high)."""
    digits = re.findall(r'\d+', validate_pseudonym(participant))
    index = int(digits[-1])
    return ASSISTED if index % 2 else ASSISTED[::-1]


def _with_defaults(settings: dict[str, Any]) -> dict[str, Any]:
    """Return recorded settings with the default of any setting added since they were written."""
    defaults = {
        item.name: item.default for item in fields(StudySpec) if item.default is not MISSING
    }
    return {**defaults, **settings}


def _hashes(spec: StudySpec) -> dict[str, str]:
    files = {
        'config/session.yaml': config_file('session.yaml'),
        'config/hvroc.yaml': config_file('hvroc.yaml'),
        'simulated participant': spec.subject or config_file('subject_paper.yaml'),
    }
    return {name: sha256_file(path) for name, path in files.items()}


class Study:
    """One participant's study on disk; :meth:`run` does what is left to do."""

    def __init__(
        self,
        spec: StudySpec,
        *,
        stdin: TextIO | None = None,
        stdout: TextIO | None = None,
        report: Callable[[str], None] = print,
    ) -> None:
        self.spec = spec
        self.stdin, self.stdout, self.say = stdin, stdout, report
        self.paths = StudyPaths(Path(spec.out), spec.participant)
        self.root = self.paths.participant_dir
        self.state = self._open()

    def _settings(self) -> dict[str, Any]:
        settings = asdict(self.spec)
        settings['out'] = str(self.spec.out)
        settings['subject'] = None if self.spec.subject is None else str(self.spec.subject)
        return settings

    def _open(self) -> dict[str, Any]:
        path = self.paths.state
        if path.is_file():
            state = json.loads(path.read_text())
            if _with_defaults(state['settings']) != self._settings():
                raise StudyError(
                    f'{path} was started with other settings {state["settings"]}; a study is '
                    f'resumed with the same command (refusing {self._settings()})'
                )
            done = [name for name, step in state['steps'].items() if step.get('done')]
            self.say(f'resuming the study of {self.spec.participant}: done {", ".join(done)}'
                     if done else f'resuming the study of {self.spec.participant}: nothing done')
            return state
        private_dir(self.paths.participant_dir)
        state = {
            'participant': self.spec.participant,
            'settings': self._settings(),
            'order': list(condition_order(self.spec.participant)),
            'hashes': _hashes(self.spec),
            'software_version': hvroc_ros.__version__,
            'steps': {},
        }
        self._write_state(state)
        order = ' then '.join(state['order'])
        self.say(f'study of {self.spec.participant}: assisted order {order}')
        return state

    def _write_state(self, state: dict[str, Any]) -> None:
        write_json(self.paths.state, state, indent=2, ensure_ascii=False)

    def _save(self) -> None:
        self._write_state(self.state)

    def _step(self, name: str, action: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        step = self.state['steps'].get(name, {})
        if step.get('done'):
            return step
        if step.get('started'):
            self.say(f'{name}: was interrupted; doing it again')
        self.state['steps'][name] = {'started': True}
        self._save()
        outputs = action()
        self.state['steps'][name] = {'started': True, 'done': True, **outputs}
        self._save()
        return self.state['steps'][name]

    def _block(self, session: int, condition: str, gains: Path | None) -> dict[str, Any]:
        trials = self.spec.human_trials if condition == 'human' else self.spec.assisted_trials
        model = None if gains is None else self.paths.identified_subject
        result = run_session(SessionSpec(
            participant=self.spec.participant,
            condition=condition,
            out=Path(self.spec.out),
            session=session,
            order='-'.join(['human', *self.state['order']]),
            gains=gains,
            subject=self.spec.subject,
            model=model,
            sim_human=self.spec.sim_human,
            trials=trials,
            seed=self.spec.seed + session,
            lockstep=self.spec.sim_human,
            display=self.spec.display,
        ))
        self.say(result.summary)
        if not result.ok:
            raise StudyError(f'the {condition} block did not finish: {result.summary}')
        return {'bag': str(result.bag), 'run': result.run}

    def _identify(self) -> dict[str, Any]:
        out, figure = self.paths.identified_subject, self.paths.identified_figure
        private_dir(self.paths.model_dir)
        identify_from_bags([Path(self.state['steps']['human_block']['bag'])], out,
                           plot=figure, report=self.say)
        return {'subject': str(out), 'figure': str(figure)}

    def _synthesize(self, variability: str) -> dict[str, Any]:
        out = self.paths.gains(variability)
        subject = Path(self.state['steps']['identification']['subject'])
        result, _ = synthesize_to_file(
            subject, variability, out, overrides={'seed': self.spec.seed + 1}
        )
        ratios = result.ratios
        self.say(f'{variability}: peak-variance ratio {ratios.peak_var:.3f}, end-variance ratio '
                 f'{ratios.end_var:.3f} (model); wrote {out}')
        return {'gains': str(out), 'gains_sha256': sha256_file(out)}

    def _questionnaires(self, session: int, condition: str) -> dict[str, Any]:
        directory = self.paths.questionnaire_dir(session)
        path = directory / answers_filename(self.spec.participant, condition, session)
        if not path.exists():  # written before an interruption: keep it, never ask twice
            if self.spec.sim_human:
                record = simulate_condition(
                    participant=self.spec.participant, condition=condition, session=session,
                    rng=np.random.default_rng([self.spec.seed, session]),
                )
            else:
                record = administer(participant=self.spec.participant, condition=condition,
                                    session=session, stdin=self.stdin, stdout=self.stdout)
            path = write_answers(directory, record)
        return {'answers': str(path)}

    def _report(self) -> dict[str, Any]:
        steps = self.state['steps']
        bags = [Path(steps['human_block']['bag'])]
        bags += [Path(steps[f'block_{i}']['bag']) for i in (1, 2)]
        sets = segment(bags, transition=PAPER_TRANSITION)
        report_dir = private_dir(self.paths.report_dir)
        analysis = write_session_analysis(sets, report_dir)
        write_json(self.paths.metrics, analysis, indent=2, ensure_ascii=False)
        metrics = {name: next(iter(by.values())) for name, by in analysis['conditions'].items()}
        comparison = next(name for name in analysis['figures'] if name.startswith('fig2b'))
        questionnaires = {
            condition: read_answers(steps[f'questionnaire_{i}']['answers'])
            for i, condition in enumerate(self.state['order'], start=1)
        }
        reproducibility = {
            'participant': self.spec.participant,
            'order': ' then '.join(self.state['order']),
            'seed': self.spec.seed,
            'software version': hvroc_ros.__version__,
            **{f'config {name}': value for name, value in self.state['hashes'].items()},
            'identified subject': sha256_file(steps['identification']['subject']),
            **{f'gains {v}': steps[f'synthesis_{v}']['gains_sha256'] for v in ASSISTED},
            **{
                f'bag {bag.parent.name}/{bag.name}': sha256_file(next(bag.glob('*.mcap')))
                for bag in bags
            },
        }
        path = write_report(
            report_dir,
            participant=self.spec.participant,
            figures={
                'model_vs_data': Path(steps['identification']['figure']),
                'conditions': report_dir / comparison,
            },
            metrics={name: {k: v for k, v in m.items() if not isinstance(v, list)}
                     for name, m in metrics.items()},
            questionnaires=questionnaires,
            reproducibility=reproducibility,
        )
        return {'report': str(path), 'metrics': str(self.paths.metrics)}

    def run(self) -> Path:
        """Do every step not done yet; return the report's path."""
        order = self.state['order']
        self._step('human_block', lambda: self._block(HUMAN_SESSION, 'human', None))
        self._step('identification', self._identify)
        for variability in ASSISTED:
            self._step(f'synthesis_{variability}', lambda v=variability: self._synthesize(v))
        for index, condition in enumerate(order, start=1):
            gains = Path(self.state['steps'][f'synthesis_{condition}']['gains'])
            self._step(f'block_{index}',
                       lambda s=index + 1, c=condition, g=gains: self._block(s, c, g))
            self._step(f'questionnaire_{index}',
                       lambda s=index + 1, c=condition: self._questionnaires(s, c))
        report = self._step('report', self._report)
        return Path(report['report'])
