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

On resume a setting may differ from the recorded one only if no completed step used it
(:data:`SETTING_USERS`). A ``study.json`` that cannot be read is never overwritten: the study
refuses to go on, naming the file and the last step the files on disk show done, and
``--repair-checkpoint`` rebuilds it from those files (the sessions' sidecars and bags, the model
files, the answers, the report), keeping the unreadable one as ``study.json.orig``.
"""

import json
import os
import re
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import MISSING, asdict, dataclass, fields
from pathlib import Path
from typing import Any, TextIO

import numpy as np

import hvroc_ros
from hvroc_ros.analysis.segment import segment
from hvroc_ros.analysis.summary import write_session_analysis
from hvroc_ros.contract import DEFAULT_SUBJECT_FILE
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.group_stats import effect_gap
from hvroc_ros.core.isoc import MIN_TRIALS, IdentificationSettings
from hvroc_ros.display.break_screen import break_screen
from hvroc_ros.graph import default_display
from hvroc_ros.io.bag_repair import free_name
from hvroc_ros.io.files import private_dir, write_json
from hvroc_ros.io.hvroc_config import MAX_SEED
from hvroc_ros.io.node_config import node_defaults
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.session_layout import (
    SIDECAR,
    STUDY_STATE,
    LayoutError,
    StudyPaths,
    participant_dir,
    read_session,
    run_paths,
    sha256_file,
    utc_now,
    validate_pseudonym,
)
from hvroc_ros.io.subject_file import load_subject
from hvroc_ros.offline import (
    PAPER_TRANSITION,
    identification_steps,
    identify_from_bags,
    load_wait_libraries,
    plot_identification,
    predicted_peak_ratios,
    synthesis_steps,
    synthesize_to_files,
)
from hvroc_ros.run.console import OperatorConsole
from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec, check_spec
from hvroc_ros.study.answers import answers_filename, read_answers, write_answers
from hvroc_ros.study.forms import administer
from hvroc_ros.study.report import write_report
from hvroc_ros.study.simulated_answers import simulate_condition

STATE_FILE = STUDY_STATE
ASSISTED = ('high', 'low')
HUMAN_SESSION = 1
# Processes while the participant waits: the identification's last step taken ahead, the
# syntheses side by side (the same results as in one).
WAIT_PROCESSES = 2
EFFECTS_STREAM = 100  # np.random.default_rng([seed, EFFECTS_STREAM]): the effects' bootstrap
_BLOCKS = ('human_block', 'block_1', 'block_2')
SCREEN_MODES = ('windowed', 'fullscreen')  # a display a person sees: breaks are shown there
_QUESTIONNAIRES = ('questionnaire_1', 'questionnaire_2')
# The steps each setting goes into; on resume a setting may change while none of them is done.
# A setting missing here (participant, out) is taken as used by every step.
SETTING_USERS: dict[str, tuple[str, ...]] = {
    'human_trials': ('human_block',),
    'assisted_trials': ('block_1', 'block_2'),
    'sim_human': _BLOCKS + _QUESTIONNAIRES,
    'seed': (*_BLOCKS, 'synthesis_high', 'synthesis_low', *_QUESTIONNAIRES, 'report'),
    'subject': _BLOCKS,
    'display': _BLOCKS,
    'transport': _BLOCKS,
    'identification': ('identification',),
    'synthesis': ('synthesis_high', 'synthesis_low'),
    'robot_driver': _BLOCKS,
    'emulate_driver': _BLOCKS,
    'driver_profiles': _BLOCKS,
    'pilot_input': _BLOCKS,
    'params_file': _BLOCKS,
    'allow_pilot_mix': (),  # only checked before a block starts
}


class StudyError(HvrocError, RuntimeError):
    """The study cannot go on (changed settings on resume, a failed block, ...)."""


class StudyStoppedError(StudyError):
    """The study stopped for a reason that is not bad input; running it again goes on."""


class BlockError(StudyStoppedError):
    """A block was recorded but does not serve: it failed, or too few valid reaches are left.

    Running the study again records the block again.
    """


class NoGoError(StudyStoppedError):
    """The preflight before the first block found the robot, the driver or the machine unfit."""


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
    transport : str
        ``dds`` or ``inprocess`` (simulated participant only, no display), see
        :class:`hvroc_ros.run.spec.SessionSpec`.
    identification : IdentificationSettings, optional
        The fit's upper level (default: ``hvroc identify``'s; a virtual cohort's are cheaper).
    synthesis : dict, optional
        Overrides of config/hvroc.yaml for both variants (a virtual cohort's smaller search).
    robot_driver, emulate_driver, driver_profiles
        Every block through this robot driver profile (or its emulator, whose blocks run in
        realtime), as :class:`hvroc_ros.run.spec.SessionSpec` takes them.
    pilot_input : str, optional
        A pilot study: a person drives every block with this device at the screen (realtime,
        no robot; :class:`hvroc_ros.run.spec.SessionSpec`); the report says PILOT.
    allow_pilot_mix : bool
        Let this study add blocks to a participant whose sessions are pilot when it is not, or
        the other way round (refused otherwise, so pilot data never joins real data unasked).
    params_file : Path, optional
        A lab's ROS 2 parameter file for every block (``--params-file``), as
        :class:`hvroc_ros.run.spec.SessionSpec` takes it.
    """

    participant: str
    out: Path
    sim_human: bool = True
    human_trials: int | None = None
    assisted_trials: int | None = None
    seed: int = 0
    subject: Path | None = None
    display: str | None = None
    transport: str = 'dds'
    identification: IdentificationSettings | None = None
    synthesis: dict[str, Any] | None = None
    robot_driver: str | None = None
    emulate_driver: bool = False
    driver_profiles: Path | None = None
    pilot_input: str | None = None
    allow_pilot_mix: bool = False
    params_file: Path | None = None

    @property
    def lockstep(self) -> bool:
        """Whether the blocks run lockstep: simulated, and not against an emulated driver."""
        return self.sim_human and not self.emulate_driver

    def block_spec(self, condition: str, **values: Any) -> SessionSpec:
        """Return the session spec of one block (``values``: what differs per block).

        A pilot's blocks get a window unless ``display`` says which.
        """
        return SessionSpec(
            participant=self.participant,
            condition=condition,
            out=Path(self.out),
            subject=self.subject,
            sim_human=self.sim_human,
            lockstep=self.lockstep,
            display=default_display(self.display, self.pilot_input),
            transport=self.transport,
            robot_driver=self.robot_driver,
            emulate_driver=self.emulate_driver,
            driver_profiles=self.driver_profiles,
            pilot_input=self.pilot_input,
            params_file=self.params_file,
            **values,
        )


def simulated_subject_file(spec: StudySpec) -> Path:
    """Return the simulated participant's subject file (``spec.subject``, else the paper's)."""
    return Path(spec.subject or config_file(DEFAULT_SUBJECT_FILE))


def synthesis_overrides(spec: StudySpec) -> dict[str, Any]:
    """Return the synthesis settings the study changes (the spec's, and the optimiser's seed)."""
    return {**(spec.synthesis or {}), 'seed': spec.seed + 1}


def condition_order(participant: str) -> tuple[str, str]:
    """AB/BA from the participant's number: odd -> (high, low), even -> (low, high)."""
    digits = re.findall(r'\d+', validate_pseudonym(participant))
    index = int(digits[-1])
    return ASSISTED if index % 2 else ASSISTED[::-1]


def check_study_spec(spec: StudySpec) -> None:
    """Refuse settings that cannot work before anything is written or the first trial starts.

    A malformed subject file, a seed whose per-block seeds (seed + session) leave the nodes'
    range, or a human-only block with fewer analysed reaches of the identified transition than
    the identification needs would otherwise stop the study after a whole recorded block.

    Raises
    ------
    SubjectFileError, StudyError
    """
    from hvroc_ros.task.node import build_schedule  # the node's own sequence rule

    if spec.transport == 'inprocess' and (not spec.sim_human or spec.display):
        raise StudyError(
            '--transport inprocess needs --sim-human and runs no display (a person and a '
            'screen need the DDS graph)'
        )
    if (spec.robot_driver is not None or spec.emulate_driver or spec.pilot_input is not None
            or spec.params_file is not None):
        # The blocks' own check (driver options, graph options, a screen, a gamepad, a params
        # file setting what a block sets itself).
        check_spec(spec.block_spec('human'))
    if not spec.allow_pilot_mix:
        _refuse_pilot_mix(spec)
    subject = load_subject(simulated_subject_file(spec)).subject
    last_session = HUMAN_SESSION + len(ASSISTED)
    if spec.seed + last_session > MAX_SEED:
        raise StudyError(f'--seed {spec.seed}: block seeds are seed + session (up to '
                         f'{spec.seed + last_session}), which must stay <= {MAX_SEED}')
    params = {**node_defaults('task_scheduler'), 'dt': subject.dt, 'condition': 'human',
              'trial_samples': subject.horizon}
    if spec.human_trials is not None:
        params['trials'] = spec.human_trials
    reaches = sum(
        bool(np.isclose(trial.start, PAPER_TRANSITION[0])
             and np.isclose(trial.target, PAPER_TRANSITION[1]))
        for trial in build_schedule(params).trials()
    )
    if reaches < MIN_TRIALS:
        start, target = PAPER_TRANSITION
        raise StudyError(
            f'--trials {params["trials"]}: the human-only block would have {reaches} reaches '
            f'{start:+.2f} -> {target:+.2f} m; the identification needs at least {MIN_TRIALS}'
        )


def _refuse_pilot_mix(spec: StudySpec) -> None:
    """Raise StudyError if the participant has sessions of the other kind (pilot or not)."""
    pilot = spec.pilot_input is not None
    other = sorted(
        sidecar.parent.name
        for sidecar in participant_dir(spec.out, spec.participant).glob(f'ses-*/{SIDECAR}')
        if bool(read_session(sidecar.parent).get('pilot')) != pilot
    )
    if other:
        kind = 'non-pilot' if pilot else 'pilot'
        raise StudyError(
            f'{spec.participant} already has {kind} sessions ({", ".join(other)}) and this '
            f'study is {"a pilot" if pilot else "not a pilot"}: use another participant code, '
            'or --allow-pilot-mix'
        )


def _accepted(run: dict[str, Any]) -> bool:
    """Return whether a run of ``session.json`` serves its block (complete, maybe degraded).

    A run written before the per-trial quality was recorded is accepted only without errors.
    """
    return run.get('status') == 'complete' and run.get('accepted', not run.get('errors'))


def _with_defaults(settings: dict[str, Any]) -> dict[str, Any]:
    """Return recorded settings with the default of any setting added since they were written."""
    defaults = {
        item.name: item.default for item in fields(StudySpec) if item.default is not MISSING
    }
    return {**defaults, **settings}


def _is_checkpoint(state: Any) -> bool:
    """Tell whether parsed JSON has the shape of a checkpoint :class:`Study` writes."""
    return (
        isinstance(state, dict)
        and isinstance(state.get('settings'), dict)
        and isinstance(state.get('steps'), dict)
        and all(isinstance(step, dict) for step in state['steps'].values())
        and isinstance(state.get('order'), list)
        and isinstance(state.get('hashes'), dict)
    )


def _hashes(spec: StudySpec) -> dict[str, str]:
    files = {
        'config/session.yaml': config_file('session.yaml'),
        'config/hvroc.yaml': config_file('hvroc.yaml'),
        'simulated participant': simulated_subject_file(spec),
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
        repair_checkpoint: bool = False,
        console: OperatorConsole | None = None,
    ) -> None:
        check_study_spec(spec)
        self.spec = spec
        self.stdin, self.stdout, self.say = stdin, stdout, report
        self.console = console or OperatorConsole('quiet')
        self.paths = StudyPaths(Path(spec.out), spec.participant)
        self.root = self.paths.participant_dir
        self.state = self._repair() if repair_checkpoint else self._open()
        self.reference_bias: list[float] | None = None  # the preflight's rest bias [N]

    def _settings(self) -> dict[str, Any]:
        settings = asdict(self.spec)
        settings['out'] = str(self.spec.out)
        for name in ('subject', 'driver_profiles', 'params_file'):
            value = getattr(self.spec, name)
            settings[name] = None if value is None else str(value)
        return settings

    def _open(self) -> dict[str, Any]:
        path = self.paths.state
        if path.exists():
            state = self._read_state()
            self._resume_settings(state)
            done = [name for name, step in state['steps'].items() if step.get('done')]
            self.say(f'resuming the study of {self.spec.participant}: done {", ".join(done)}'
                     if done else f'resuming the study of {self.spec.participant}: nothing done')
            return state
        return self._new_state({})

    def _read_state(self) -> dict[str, Any]:
        """Return the checkpoint; refuse (never overwrite) one that cannot be read."""
        path = self.paths.state
        try:
            state = json.loads(path.read_text(encoding='utf-8'))
            problem = '' if _is_checkpoint(state) else 'not a study checkpoint'
        except (OSError, ValueError) as error:  # JSONDecodeError, UnicodeDecodeError
            problem = f'{type(error).__name__}: {error}'
        if problem:
            done = list(self._steps_on_disk())
            raise StudyError(
                f'{path} cannot be read ({problem}); it was left as it is. The last step the '
                f'files on disk show done is {done[-1] if done else "none"}; rebuild the '
                'checkpoint from them with the same command and --repair-checkpoint'
            )
        return state

    def _resume_settings(self, state: dict[str, Any]) -> None:
        """Accept changed settings that no completed step used; refuse the others."""
        recorded, given = _with_defaults(state['settings']), self._settings()
        changed = {k: (recorded.get(k), v) for k, v in given.items() if recorded.get(k) != v}
        done = {name for name, step in state['steps'].items() if step.get('done')}
        used = {
            name: sorted(done & set(SETTING_USERS.get(name, state['steps'])))
            for name in changed
        }
        refused = {name: steps for name, steps in used.items() if steps}
        if refused:
            raise StudyError(
                f'{self.paths.state} was started with other settings {state["settings"]}; a '
                'study is resumed with the settings its completed steps used: '
                + '; '.join(f'{name} {changed[name][0]!r} -> {changed[name][1]!r} (used by '
                            f'{", ".join(steps)})' for name, steps in refused.items())
            )
        if changed:
            state['settings'] = given
            if 'subject' in changed:
                hashes = _hashes(self.spec)
                state['hashes']['simulated participant'] = hashes['simulated participant']
            self._write_state(state)
            self.say('changed settings no completed step used: ' + ', '.join(
                f'{name} {old!r} -> {new!r}' for name, (old, new) in changed.items()))

    def _new_state(self, steps: dict[str, dict[str, Any]]) -> dict[str, Any]:
        private_dir(self.paths.participant_dir)
        state = {
            'participant': self.spec.participant,
            'settings': self._settings(),
            'order': list(condition_order(self.spec.participant)),
            'hashes': _hashes(self.spec),
            'software_version': hvroc_ros.__version__,
            'steps': steps,
        }
        self._write_state(state)
        order = ' then '.join(state['order'])
        self.say(f'study of {self.spec.participant}: assisted order {order}')
        return state

    def _repair(self) -> dict[str, Any]:
        """Rebuild the checkpoint from the files on disk; keep the old one as ``.orig``."""
        path = self.paths.state
        kept = free_name(path.with_name(f'{path.name}.orig')) if path.exists() else None
        steps = self._steps_on_disk()
        if kept is not None:
            os.rename(path, kept)
        self.say(f'rebuilt {path} from the files on disk: done {", ".join(steps) or "nothing"}'
                 + (f'; the old checkpoint is kept as {kept.name}' if kept else ''))
        return self._new_state(steps)

    def _steps_on_disk(self) -> dict[str, dict[str, Any]]:
        """Return the done steps, in order, with the outputs the files on disk show.

        A step counts only if every earlier one does and its outputs are there: a block needs a
        run its session's sidecar marks complete and accepted (an assisted one with the gains
        the synthesis wrote), the other steps their files (all written atomically).
        """
        steps: dict[str, dict[str, Any]] = {}
        paths, participant = self.paths, self.spec.participant

        def done(name: str, outputs: dict[str, Any] | None) -> bool:
            if outputs is not None:
                steps[name] = {'started': True, 'done': True, **outputs}
            return outputs is not None

        def files(**named: Path) -> dict[str, Any] | None:
            return {k: str(v) for k, v in named.items()} if all(
                v.is_file() for v in named.values()) else None

        if not done('human_block', self._recorded_block(HUMAN_SESSION, 'human', None)):
            return steps
        if not done('identification', files(subject=paths.identified_subject)):
            return steps
        for variability in ASSISTED:
            gains = paths.gains(variability)
            made = files(gains=gains)
            if made is not None:
                made['gains_sha256'] = sha256_file(gains)
            if not done(f'synthesis_{variability}', made):
                return steps
        for index, condition in enumerate(condition_order(participant), start=1):
            session = index + 1
            gains_sha = steps[f'synthesis_{condition}']['gains_sha256']
            if not done(f'block_{index}', self._recorded_block(session, condition, gains_sha)):
                return steps
            answers = paths.questionnaire_dir(session) / answers_filename(
                participant, condition, session)
            if not done(f'questionnaire_{index}', files(answers=answers)):
                return steps
        done('report', files(report=paths.report, metrics=paths.metrics))
        return steps

    def _recorded_block(
        self, session: int, condition: str, gains_sha256: str | None
    ) -> dict[str, Any] | None:
        """Return the outputs of a block as ``_block`` gives them, from its session's sidecar."""
        directory = self.paths.session(session)
        try:
            content = read_session(directory)
        except LayoutError:
            return None
        if (content.get('condition'), content.get('gains_sha256')) != (condition, gains_sha256):
            return None
        good = [run['run'] for run in content.get('runs', []) if _accepted(run)]
        if not good:
            return None
        return {'bag': str(run_paths(directory, good[-1]).bag), 'run': good[-1]}

    def _write_state(self, state: dict[str, Any]) -> None:
        write_json(self.paths.state, state, indent=2, ensure_ascii=False)

    def _save(self) -> None:
        self._write_state(self.state)

    def _step(self, name: str, action: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        return self._steps((name,), lambda _: {name: action()})[name]

    def _steps(
        self, names: tuple[str, ...],
        action: Callable[[list[str]], dict[str, dict[str, Any]]],
    ) -> dict[str, dict[str, Any]]:
        """Do the steps of ``names`` not done yet together: ``action(todo)`` gives each output."""
        steps = self.state['steps']
        todo = [name for name in names if not steps.get(name, {}).get('done')]
        if todo:
            for name in todo:
                if steps.get(name, {}).get('started'):
                    self.say(f'{name}: was interrupted; doing it again')
            # To the millisecond: the participant's wait between the blocks is a few seconds.
            start_time = utc_now('milliseconds')
            for name in todo:
                steps[name] = {'started': True, 'start_time': start_time}
            self._save()
            outputs = action(todo)
            end_time = utc_now('milliseconds')
            for name in todo:
                steps[name] = {'started': True, 'done': True, **outputs[name],
                               'start_time': start_time, 'end_time': end_time}
            self._save()
        return {name: steps[name] for name in names}

    def _preflight(self) -> None:
        """With a robot driver, check that it is fit before the first block left to record.

        The record's rest bias is each block's reference: the bridge warns when the bias it
        zeroes at a block's start has drifted from it (``bias_drift_max``).
        """
        if self.spec.robot_driver is None or all(
                self.state['steps'].get(block, {}).get('done') for block in _BLOCKS):
            return
        from hvroc_ros.run.preflight import PreflightSpec, run_preflight  # starts ROS nodes

        result = run_preflight(PreflightSpec(
            out=Path(self.spec.out), robot_driver=self.spec.robot_driver,
            emulate_driver=self.spec.emulate_driver, driver_profiles=self.spec.driver_profiles,
            display=self.spec.display, params_file=self.spec.params_file,
            trials=self.spec.human_trials,
        ), self.say)
        self.state.setdefault('preflight', []).append(
            {'record': str(result.record), 'verdict': result.verdict, 'time': utc_now()})
        self._save()
        if not result.go:
            raise NoGoError(f'{result.verdict}: no block was started; mend what failed and '
                            'run the study again')
        bias = json.loads(result.record.read_text()).get('force_bias') or {}
        if bias.get('force') is not None:
            self.reference_bias = list(bias['force'])

    def _block(self, session: int, condition: str, gains: Path | None) -> dict[str, Any]:
        trials = self.spec.human_trials if condition == 'human' else self.spec.assisted_trials
        model = None if gains is None else self.paths.identified_subject
        overrides = ({'iiwa_admittance_bridge': {'reference_bias': self.reference_bias}}
                     if self.reference_bias is not None else {})
        result = run_session(self.spec.block_spec(
            condition,
            session=session,
            order='-'.join(['human', *self.state['order']]),
            gains=gains,
            model=model,
            trials=trials,
            seed=self.spec.seed + session,
            overrides=overrides,
        ), self.console)
        self.say(result.summary)
        quality = result.quality
        if result.status == 'refused' and quality is not None:
            raise BlockError(
                f'the {condition} block was refused: {quality.valid_analysed}/'
                f'{quality.planned_analysed} valid analysed reaches, at least '
                f'{quality.min_valid_analysed} needed, after {quality.top_up} top-up trials '
                f'({len(quality.invalid)} invalid: {quality.reason_phrase(3)}); running the '
                'study again records this block again'
            )
        if not result.ok:
            raise BlockError(f'the {condition} block did not finish: {result.summary}')
        return {'bag': str(result.bag), 'run': result.run}

    def _identify(self) -> dict[str, Any]:
        out = self.paths.identified_subject
        private_dir(self.paths.model_dir)
        settings = self.spec.identification or IdentificationSettings()
        # The participant waits for the model and the gains, not for the figure of the fit: the
        # report draws it.
        with self.console.task('identification', identification_steps(settings)) as advance:
            identify_from_bags([Path(self.state['steps']['human_block']['bag'])], out,
                               figure=False, report=self.say, settings=settings,
                               progress=advance, workers=WAIT_PROCESSES)
        return {'subject': str(out)}

    def _synthesize(self, steps: list[str]) -> dict[str, dict[str, Any]]:
        """Synthesise the gains of the synthesis ``steps``, side by side: the participant waits."""
        variabilities = [step.removeprefix('synthesis_') for step in steps]
        outs = {variability: self.paths.gains(variability) for variability in variabilities}
        subject = Path(self.state['steps']['identification']['subject'])
        overrides = synthesis_overrides(self.spec)
        total = sum(synthesis_steps(v, overrides=overrides) for v in variabilities)
        with self.console.task(f'synthesis {" and ".join(variabilities)}', total) as advance:
            made = synthesize_to_files(subject, outs, overrides=overrides,
                                       workers=WAIT_PROCESSES, progress=advance)
        for variability, (result, _) in made.items():
            ratios = result.ratios
            self.say(f'{variability}: peak-variance ratio {ratios.peak_var:.3f}, end-variance '
                     f'ratio {ratios.end_var:.3f} (model); wrote {outs[variability]}')
        return {f'synthesis_{v}': {'gains': str(out), 'gains_sha256': sha256_file(out)}
                for v, out in outs.items()}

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
        # The identification's figure, drawn here from the same reading of the human-only block.
        human = next(trials for trials in sets if trials.condition == 'human')
        plot_identification(self.paths.identified_figure, human,
                            load_subject(Path(steps['identification']['subject'])).subject)
        analysis = write_session_analysis(sets, report_dir)
        effects = self._effects(sets) if self.spec.sim_human else {}
        if effects:
            analysis['effects'] = effects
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
                'model_vs_data': self.paths.identified_figure,
                'conditions': report_dir / comparison,
            },
            metrics={name: {k: v for k, v in m.items() if not isinstance(v, list)}
                     for name, m in metrics.items()},
            questionnaires=questionnaires,
            reproducibility=reproducibility,
            effects=effects,
            timing={name: self._run_entry(name).get('telemetry', {}) for name in _BLOCKS},
            pilot_input=self.spec.pilot_input,
            quality={name: self._run_entry(name) for name in _BLOCKS},
            steps=steps,
        )
        return {'report': str(path), 'metrics': str(self.paths.metrics)}

    def _run_entry(self, block: str) -> dict[str, Any]:
        """Return the entry ``session.json`` holds for a block's run (telemetry, quality)."""
        step = self.state['steps'][block]
        runs = read_session(Path(step['bag']).parent)['runs']
        return next((r for r in runs if r['run'] == step['run']), {})

    def _effects(self, sets: list) -> dict[str, dict[str, Any]]:
        """Predicted (identified and true model) against recorded peak-variance ratios.

        A simulated participant's true model is its subject file, so the gap between what the
        synthesis predicted and what the blocks recorded splits into identification and
        sampling error (:func:`hvroc_ros.core.group_stats.effect_gap`).
        """
        steps = self.state['steps']
        positions = {s.condition: s.data[:, :, 0] for s in sets}
        rng = np.random.default_rng([self.spec.seed, EFFECTS_STREAM])
        effects = {}
        for variability in ASSISTED:
            predicted = predicted_peak_ratios(
                Path(steps[f'synthesis_{variability}']['gains']), variability,
                Path(steps['identification']['subject']), simulated_subject_file(self.spec),
                overrides=synthesis_overrides(self.spec),
            )
            effects[variability] = effect_gap(
                predicted['identified'], predicted['true'], positions[variability],
                positions['human'], rng,
            )
        return effects

    def _break(self, stage: str, *steps: str) -> AbstractContextManager:
        """Return the participant's break screen for while ``steps`` run.

        It shows where a person sees the display, if any of the steps is left to do
        (:mod:`hvroc_ros.display.break_screen`).
        """
        mode = default_display(self.spec.display, self.spec.pilot_input)
        steps_done = self.state['steps']
        if mode not in SCREEN_MODES or all(steps_done.get(s, {}).get('done') for s in steps):
            return nullcontext()
        self.say(f'break screen: {stage}')
        return break_screen(stage, mode=mode, pilot=self.spec.pilot_input is not None,
                            say=self.say)

    def run(self) -> Path:
        """Do every step not done yet; return the report's path.

        Between the blocks the participant's screen shows a break (the next block being
        prepared, the questionnaires handed over, the end), until the next block's display
        opens with its instructions.
        """
        order = self.state['order']
        waiting = not self.state['steps'].get('block_1', {}).get('done')
        if waiting:
            load_wait_libraries()
        self._preflight()
        self._step('human_block', lambda: self._block(HUMAN_SESSION, 'human', None))
        syntheses = [f'synthesis_{variability}' for variability in ASSISTED]
        if waiting:
            self.say('the participant waits: identification and synthesis')
        waited = time.monotonic()
        with self._break('prepare', 'identification', *syntheses):
            self._step('identification', self._identify)
            self._steps(tuple(syntheses), self._synthesize)
        if waiting:
            self.say(f'the participant waited {time.monotonic() - waited:.0f} s for the '
                     'identification and synthesis; the assisted blocks start')
        for index, condition in enumerate(order, start=1):
            gains = Path(self.state['steps'][f'synthesis_{condition}']['gains'])
            self._step(f'block_{index}',
                       lambda s=index + 1, c=condition, g=gains: self._block(s, c, g))
            with self._break('questionnaires', f'questionnaire_{index}'):
                self._step(f'questionnaire_{index}',
                           lambda s=index + 1, c=condition: self._questionnaires(s, c))
        with self._break('end', 'report'):
            report = self._step('report', self._report)
        return Path(report['report'])
