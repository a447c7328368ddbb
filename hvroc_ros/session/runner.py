"""The session runner: starts the node graph, one process per node, records it, stops it cleanly.

Why one process per node. The realtime sim loop must be the only Python thread in its process: a
spinning executor thread next to a timing loop fights it for the GIL (p99 lateness of tens of ms
was seen). With one node per process each loop owns its interpreter, the two cores run the sim,
the participant, the automation and the recorder in parallel, the graph is the one ``ros2
launch`` starts on a real install, and a crash of one node cannot take the recording with it.
The price is a cross-process round trip per lockstep step, about 0.1 ms with rclpy's
EventsExecutor (0.4 ms with the single-threaded executor), and about 2 s of start-up.

Order. The recorder starts first (it subscribes to everything). Each other node subscribes to its
inputs only once its own outputs have their expected subscribers (``min_subscribers``), and the
sim takes its first step only once ``/hvroc/state`` has all of its subscribers; so readiness
propagates through the graph and nothing published is missed by the recorder. The sim exits
after the step the scheduler announced as ``finished``; then the runner stops the others with
SIGINT (the recorder last, after a short drain), escalating to SIGTERM / SIGKILL by pid only.

Output: the study layout of :mod:`hvroc_ros.io.session_layout`, ``OUT/sub-<ID>/ses-<NN>/`` with
``session.json``, the bag ``run-<NN>/`` and, next to it, ``run-<NN>_params.yaml`` (the run's
parameters), ``run-<NN>_report.json`` (the sim's report) and ``run-<NN>_logs/<node>.log``.

Discovery: simulated sessions run with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless
told otherwise (``discovery``, or the ``HVROC_DISCOVERY_RANGE`` environment variable);
``ROS_DOMAIN_ID`` is taken from the environment.
"""

import ctypes
import functools
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.bag import BagError, bag_info
from hvroc_ros.io.gains_file import load_gains
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.session_layout import allocate_run, open_session, update_run
from hvroc_ros.io.subject_file import load_subject
from hvroc_ros.session.analysis import load_recording, trial_positions

CONDITIONS = ('human', 'high', 'low')
DISCOVERY_RANGES = {
    'localhost': 'LOCALHOST',
    'subnet': 'SUBNET',
    'system_default': 'SYSTEM_DEFAULT',
    'off': 'OFF',
}
DISCOVERY_ENV = 'HVROC_DISCOVERY_RANGE'
DEFAULT_SUBJECT = 'subject_paper.yaml'
STOP_ORDER = (
    'display', 'sim_human', 'hvroc_automation', 'task_scheduler', 'iiwa_admittance_bridge',
    'iiwa_sim',
)
ROBOT_NODES = ('iiwa_sim', 'iiwa_admittance_bridge')
# Topics of the robot chain, recorded besides the contract topics in a robot session.
ROBOT_TOPICS = (
    '/iiwa/joint_states', '/iiwa/forward_position_controller/commands', '/iiwa/ee_wrench_applied',
)
DISPLAY_MODES = ('headless', 'windowed', 'fullscreen')
# Nodes whose module is not hvroc_ros.nodes.<name>.
NODE_MODULES = {'display': 'hvroc_ros.display.node'}
DRAIN_S = 0.5  # after the sim's last step, before the recorder is stopped
STOP_TIMEOUT_S = 10.0
POLL_S = 0.05
PR_SET_PDEATHSIG = 1  # linux/prctl.h


class SessionError(HvrocError, RuntimeError):
    """The session could not be run (bad arguments, a node failed, a timeout)."""


@dataclass(frozen=True)
class SessionSpec:
    """Everything a session run needs.

    Attributes
    ----------
    participant : str
        Pseudonym (study code).
    condition : str
        ``human``, ``high`` or ``low``.
    out : Path
        Study data root.
    session : int
        Session number (one condition per session directory).
    order : str, optional
        Condition order recorded in ``session.json`` (default: the condition).
    gains : Path, optional
        Gains file; required for high / low, refused for human.
    subject : Path, optional
        Subject file of the simulated participant and the grid (default: the paper's subject).
    model : Path, optional
        Subject file the automation's gains were synthesised for, e.g. a participant's
        identified model while the simulated participant is the true one (default: ``subject``).
    sim_human : bool
        Start the simulated participant (else an external node publishes the human force).
    trials : int, optional
        Reaches of the alternating sequence (default: config/session.yaml).
    seed : int
    lockstep : bool
    discovery : str, optional
        Key of :data:`DISCOVERY_RANGES`, ``inherit`` (leave the environment alone), or None for
        the default (``$HVROC_DISCOVERY_RANGE``, else localhost for simulated sessions).
    overrides : mapping
        More node parameters, ``{node: {name: value}}`` (``'/**'`` for all nodes).
    timeout_s : float, optional
        Give up after this long (wall clock).
    robot : bool
        With the simulated participant: route its force through the simulated iiwa and the
        Pinocchio admittance bridge (``iiwa_sim``, ``iiwa_admittance_bridge``); False keeps the
        direct path (``--no-robot``, for debugging).
    display : str, optional
        Also start the falling-block display in this mode (``headless``, ``windowed``,
        ``fullscreen``); its frame flips are recorded on ``/hvroc/display/flip``.
    """

    participant: str
    condition: str
    out: Path
    session: int = 1
    order: str | None = None
    gains: Path | None = None
    subject: Path | None = None
    model: Path | None = None
    sim_human: bool = True
    trials: int | None = None
    seed: int = 0
    lockstep: bool = True
    discovery: str | None = None
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    timeout_s: float | None = None
    robot: bool = True
    display: str | None = None


@dataclass(frozen=True)
class SessionResult:
    """Outcome of :func:`run_session`.

    Attributes
    ----------
    ok : bool
        The sim finished the schedule and the bag was closed.
    bag : Path
    session_dir : Path
    run : int
    report : dict
        The sim's run report (steps, rate, timing in realtime).
    summary : str
        The one-line summary.
    exit_codes : dict of str to int
    """

    ok: bool
    bag: Path
    session_dir: Path
    run: int
    report: dict
    summary: str
    exit_codes: dict[str, int]


def uses_robot(spec: SessionSpec) -> bool:
    """Whether the simulated participant's force goes through the simulated robot and bridge."""
    return spec.sim_human and spec.robot


def _node_defaults(node: str) -> dict[str, Any]:
    """Return a node's parameter defaults from the shipped ``config/session.yaml``."""
    document = yaml.safe_load(config_file('session.yaml').read_text())
    return document[f'/**/{node}']['ros__parameters']


def model_path(spec: SessionSpec) -> Path:
    """Return the subject file the automation loads (``spec.model``, else the subject)."""
    return (spec.model or spec.subject or config_file(DEFAULT_SUBJECT)).resolve()


def check_spec(spec: SessionSpec) -> Path:
    """Validate a spec before anything is started; return the subject file path.

    Raises
    ------
    SessionError
        Unknown condition, missing or superfluous gains, a gains file made for another subject,
        lockstep without the simulated participant.
    """
    if spec.condition not in CONDITIONS:
        raise SessionError(f'condition: expected one of {CONDITIONS}, got {spec.condition!r}')
    if spec.condition == 'human' and spec.gains is not None:
        raise SessionError('condition human runs without automation: drop --gains')
    if spec.condition != 'human' and spec.gains is None:
        raise SessionError(f'condition {spec.condition} needs --gains FILE')
    if spec.lockstep and not spec.sim_human:
        raise SessionError('--lockstep needs --sim-human (a person cannot wait for the sim)')
    if spec.display not in (None, *DISPLAY_MODES):
        raise SessionError(f'display: expected one of {DISPLAY_MODES}, got {spec.display!r}')
    if spec.discovery not in (None, 'inherit', *DISCOVERY_RANGES):
        raise SessionError(f'discovery: expected one of {sorted(DISCOVERY_RANGES)} or inherit')
    subject_path = (spec.subject or config_file(DEFAULT_SUBJECT)).resolve()
    subject = load_subject(subject_path).subject
    model = load_subject(model_path(spec)).subject
    if (model.dt, model.horizon) != (subject.dt, subject.horizon):
        raise SessionError(
            f'the automation model runs at dt {model.dt} s, N {model.horizon} but the session '
            f'at dt {subject.dt} s, N {subject.horizon}'
        )
    if spec.gains is not None:
        loaded = load_gains(spec.gains, model)  # GainsFileError names the mismatch
        variability = loaded.metadata.get('variability')
        if variability is not None and variability != spec.condition:
            raise SessionError(
                f'{spec.gains}: made for variability {variability!r}, not {spec.condition!r}'
            )
    return subject_path


def run_parameters(spec: SessionSpec, subject_path: Path, bag: Path, report: Path) -> dict:
    """Return the run's parameter file content (loaded on top of config/session.yaml)."""
    subject = load_subject(subject_path).subject
    plant = subject.plant
    human = 1 if spec.sim_human else 0
    params: dict[str, dict[str, Any]] = {
        '/**': {'dt': plant.dt, 'seed': spec.seed, 'condition': spec.condition},
        '/**/mass_damper_sim': {
            'mass': plant.mass,
            'damping': plant.damping,
            'tau2': plant.tau2,
            'lockstep': spec.lockstep,
            'reset_at_trial_start': spec.sim_human,
            'noise_p': float(subject.sigma[0]) if spec.sim_human else 0.0,
            'noise_v': float(subject.sigma[1]) if spec.sim_human else 0.0,
            'min_subscribers': 3 + human,
            'report_file': str(report),
        },
        '/**/sim_human': {'subject_file': str(subject_path)},
        '/**/hvroc_automation': {
            'subject_file': str(model_path(spec)),
            'gains_file': str(spec.gains.resolve()) if spec.gains else '',
        },
        '/**/task_scheduler': {'trial_samples': subject.horizon, 'min_subscribers': 3 + human},
        '/**/recorder': {
            'bag_path': str(bag),
            'custom_data': f'participant={spec.participant};condition={spec.condition};'
            f'session={spec.session};seed={spec.seed};'
            f'mode={"lockstep" if spec.lockstep else "realtime"}',
        },
    }
    if spec.trials is not None:
        params['/**/task_scheduler']['trials'] = spec.trials
    if spec.display is not None:
        params['/**/display'] = {'mode': spec.display}
    if uses_robot(spec):
        params['/**/sim_human']['wrench_topic'] = '/iiwa/ee_wrench_applied'
        params['/**/mass_damper_sim']['min_subscribers'] += 1  # the bridge follows the state
        recorder_defaults = _node_defaults('recorder')
        params['/**/recorder']['extra_topics'] = [
            *recorder_defaults['extra_topics'], *ROBOT_TOPICS
        ]
        params['/**/iiwa_admittance_bridge'] = {'report_file': str(report.with_name(
            report.name.replace('_report.json', '_bridge.json')))}
    for node, values in spec.overrides.items():
        key = node if node.startswith('/') else f'/**/{node}'
        params.setdefault(key, {}).update(values)
    return {key: {'ros__parameters': values} for key, values in params.items()}


def write_run_parameters(spec: SessionSpec, path: Path, bag: Path, report: Path) -> Path:
    """Check ``spec`` and write its parameter file to ``path`` (used by the launch file too)."""
    subject_path = check_spec(spec)
    path.write_text(
        yaml.safe_dump(run_parameters(spec, subject_path, bag, report), sort_keys=False)
    )
    return path


def _environment(spec: SessionSpec) -> dict[str, str]:
    env = dict(os.environ)
    choice = (
        spec.discovery or env.get(DISCOVERY_ENV) or ('localhost' if spec.sim_human else 'inherit')
    )
    if choice != 'inherit':
        if choice not in DISCOVERY_RANGES:
            raise SessionError(
                f'{DISCOVERY_ENV}={choice!r}: expected one of '
                f'{sorted(DISCOVERY_RANGES)} or inherit'
            )
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DISCOVERY_RANGES[choice]
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    return env


def _die_with_parent(parent_pid: int) -> None:
    """In a node process before exec: get SIGTERM when the runner dies (Linux prctl).

    The nodes run in sessions of their own (so a terminal's Ctrl-C reaches the runner only, which
    stops them in order); without this, a runner killed with SIGKILL would leave them running.
    A runner that died between the fork and the prctl sends no signal any more, so the node
    then ends here (an orphaned bridge from exactly that race kept running until killed).
    """
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() != parent_pid:
        os._exit(1)


class _Graph:
    """The node processes of one run, started and stopped by pid."""

    def __init__(self, params_file: Path, log_dir: Path, env: dict[str, str]) -> None:
        self.params_file = params_file
        self.log_dir = log_dir
        self.env = env
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs: list[Any] = []

    def start(self, name: str) -> None:
        log = open(self.log_dir / f'{name}.log', 'w')  # closed in close()
        self._logs.append(log)
        self.procs[name] = subprocess.Popen(
            [
                sys.executable,
                '-m',
                NODE_MODULES.get(name, f'hvroc_ros.nodes.{name}'),
                '--ros-args',
                '--params-file',
                str(self.params_file),
            ],
            stdout=log,
            stderr=subprocess.STDOUT,
            env=self.env,
            start_new_session=True,
            preexec_fn=(
                functools.partial(_die_with_parent, os.getpid())
                if sys.platform == 'linux'
                else None
            ),
        )

    def exited(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def stop(self, names: list[str]) -> None:
        """SIGINT, then SIGTERM, then SIGKILL, each to the given pids only."""
        alive = [self.procs[n] for n in names if n in self.procs and self.procs[n].poll() is None]
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            for proc in alive:
                if proc.poll() is None:
                    proc.send_signal(sig)
            deadline = time.monotonic() + STOP_TIMEOUT_S
            while any(p.poll() is None for p in alive) and time.monotonic() < deadline:
                time.sleep(POLL_S)
            alive = [p for p in alive if p.poll() is None]
            if not alive:
                return

    def close(self) -> None:
        for log in self._logs:
            log.close()


def _summary(spec: SessionSpec, bag: Path, label: str, report: dict, ok: bool) -> str:
    mode = 'lockstep' if spec.lockstep else 'realtime'
    head = f'hvroc session: {label} {spec.condition} {mode}'
    try:
        info = bag_info(bag)
        recording = load_recording(bag)
    except BagError as error:
        return f'{head}: FAILED, bag unreadable ({error})'
    complete, _ = trial_positions(recording, analysed_only=False)
    analysed = sum(trial.analysed for trial in complete)
    steps, wall = report.get('steps', 0), report.get('wall_s', 0.0)
    rate = f'{steps / wall:,.0f} steps/s' if wall else 'no steps'
    status = 'ok' if ok else 'FAILED'
    timing = report.get('timing')
    late = (
        f', p99 lateness {timing["lateness_p99_ms"]:.2f} ms, {timing["misses"]} misses'
        if timing
        else ''
    )
    return (
        f'{head}: {status}, {len(complete)}/{len(recording.trials)} trials recorded '
        f'({analysed} analysed), {steps:,} steps in {wall:.1f} s ({rate}{late}), '
        f'{info.message_count:,} messages in {bag}, {len(recording.errors)} errors logged'
    )


def run_session(spec: SessionSpec) -> SessionResult:
    """Run one session: start the graph, wait for the sim to finish, stop, summarise.

    Raises
    ------
    SessionError, HvrocError
        Invalid spec or layout (before anything is started).
    """
    subject_path = check_spec(spec)
    env = _environment(spec)
    session_dir = open_session(
        spec.out,
        spec.participant,
        spec.session,
        condition=spec.condition,
        order=spec.order or spec.condition,
        gains_path=spec.gains,
        extra={'simulated_participant': spec.sim_human},
    )
    run, bag = allocate_run(session_dir)
    stem = session_dir / f'run-{run:02d}'
    params_file, report_file = Path(f'{stem}_params.yaml'), Path(f'{stem}_report.json')
    log_dir = Path(f'{stem}_logs')
    log_dir.mkdir(mode=0o700)
    params_file.write_text(
        yaml.safe_dump(run_parameters(spec, subject_path, bag, report_file), sort_keys=False)
    )
    params_file.chmod(0o600)
    graph = _Graph(params_file, log_dir, env)
    interrupted: list[int] = []
    previous = {
        sig: signal.signal(sig, lambda s, _: interrupted.append(s))
        for sig in (signal.SIGINT, signal.SIGTERM)
    }
    nodes = ['recorder', 'task_scheduler', 'hvroc_automation']
    nodes += ['sim_human'] if spec.sim_human else []
    nodes += list(ROBOT_NODES) if uses_robot(spec) else []
    nodes += ['display'] if spec.display else []
    nodes += ['mass_damper_sim']
    failure = ''
    try:
        update_run(session_dir, run, status='recording')
        for name in nodes:
            graph.start(name)
        started = time.monotonic()
        while 'mass_damper_sim' not in graph.exited():
            early = {n: c for n, c in graph.exited().items()}
            if early:
                failure = f'{", ".join(early)} exited early ({early})'
                break
            if interrupted:
                failure = 'interrupted'
                break
            if spec.timeout_s is not None and time.monotonic() - started > spec.timeout_s:
                failure = f'timeout after {spec.timeout_s} s'
                break
            time.sleep(POLL_S)
        if not failure and graph.procs['mass_damper_sim'].returncode != 0:
            failure = 'the sim did not finish (see its log)'
        graph.stop(['mass_damper_sim'])
        time.sleep(0 if failure else DRAIN_S)
        graph.stop([n for n in STOP_ORDER if n in graph.procs])
        graph.stop(['recorder'])
    finally:
        graph.stop(list(graph.procs))
        graph.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    codes = {name: proc.returncode for name, proc in graph.procs.items()}
    if not failure and codes.get('recorder') != 0:
        failure = f'the recorder exited with {codes.get("recorder")} (see its log)'
    report = json.loads(report_file.read_text()) if report_file.exists() else {}
    ok = not failure and bool(report.get('finished'))
    summary = _summary(
        spec, bag, f'{session_dir.parent.name}/{session_dir.name}/run-{run:02d}', report, ok
    )
    if failure:
        summary += f' ({failure})'
    try:
        info = bag_info(bag)
        count = info.message_count
    except BagError:
        count = 0
    update_run(
        session_dir,
        run,
        status='complete' if ok else 'interrupted',
        message_count=count,
        summary=summary,
    )
    return SessionResult(ok, bag, session_dir, run, report, summary, codes)
