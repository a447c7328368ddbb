"""``hvroc preflight``: whether the robot, the driver and the machine are fit for a session.

Its first line says the safety limits a session with the same options runs with (the person
profile with a robot driver, as the session's first line says them).

docs/lab_day.md, 'Preflight'. Seven checks, each a line ``PASS <check>: <detail>`` or ``FAIL
<check>: <detail>``, then the verdict ``preflight: GO`` or ``preflight: NO-GO (<checks>)``:

``domain``
    The session's DDS domain holds no foreign endpoint on a contract topic
    (:func:`hvroc_ros.run.domain.check_domain_free`) and, with the emulated driver, nothing else
    publishes the driver's topics.
``driver rate``
    Every topic the driver profile names is published at the profile's rate within
    ``rate_tolerance``, with the p99 of the period's deviation from the profile's period.
``force bias``
    The force input at rest, hands off, as a flange force [N] (the bridge's own pipeline,
    :class:`hvroc_ros.robot.bridge.BiasMeter`): its bias and its noise under their thresholds.
``start pose``
    The arm's joint distance to the bridge's start pose, where a session starts.
``display``
    The display node opens in the asked mode and flips at its rate.
``disk``
    The free space at ``--out`` holds the planned study's bags ``disk_margin`` times, from the
    bag rate: the recorded topics' message sizes and rates times the study's steps.
``machine``
    A plain Python loop of 10 million additions (tools/run_tests.sh's baseline) and the CPUs.

Without ``--robot-driver`` the three robot checks say ``not asked`` (the simulated arm), as the
display does without ``--display``. With ``--emulate-driver`` preflight starts the driver
emulator for the measurement, on a free domain of its own and localhost only, as a simulated
session does; its faults come from the parameter file (``driver_emulator``: ``torque_bias``,
``period``). The thresholds are the parameters of the ``preflight`` table (:data:`PARAMETERS`,
defaults in ``config/preflight.yaml``).

The measurement runs in a process of its own on the domain (``python -m
hvroc_ros.run.preflight CONFIG_JSON``, :func:`listen`), so that the command never joins a
domain itself, as the session runner does not. The record goes to
``OUT/preflight/preflight-<UTC time>.json`` (:func:`newest_record` finds the latest), with the
processes' logs and parameter file next to it.
"""

import contextlib
import dataclasses
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hvroc_ros import contract, graph
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.human import SubjectParameters
from hvroc_ros.display.render import screen_problem
from hvroc_ros.driver_profiles import DriverProfile
from hvroc_ros.io.files import private_dir, write_json, write_text
from hvroc_ros.io.node_config import node_defaults
from hvroc_ros.io.paths import config_file
from hvroc_ros.ros.params import Param
from hvroc_ros.run.domain import (
    DOMAIN_ENV,
    DomainError,
    check_domain_free,
    probe,
    session_domain,
)
from hvroc_ros.run.params_file import load_params_file
from hvroc_ros.run.processes import NodeProcesses
from hvroc_ros.run.run_file import (
    SAFETY_PARAMETERS,
    driver_parameters,
    person_safety_path,
    safety_limits,
    safety_line,
)
from hvroc_ros.run.runner import last_error, node_environment
from hvroc_ros.run.spec import ROBOT_CONFIG, SessionSpec, check_spec
from hvroc_ros.trial.timing import plain_loop_s

NODE_NAME = 'preflight'
PREFLIGHT_CONFIG = 'preflight.yaml'
RECORD_DIR = 'preflight'
CHECKS = ('domain', 'driver rate', 'force bias', 'start pose', 'display', 'disk', 'machine')
ROBOT_CHECKS = CHECKS[1:4]
BRIDGE = 'iiwa_admittance_bridge'
DISPLAY = 'display'
PARAMETERS = (
    Param('measure_duration', "Measure the driver's topics and the rest bias this long [s]",
          0.5, 60.0),
    Param('driver_timeout', "Wait at most this long for the driver's first messages [s]",
          1.0, 120.0),
    Param('rate_tolerance', "A topic's rate (and the display's) within this fraction of the "
          "profile's [-]", 0.01, 0.5),
    Param('jitter_p99_max', "p99 of |period - the profile's period| at most, as a fraction of "
          'the period [-]', 0.01, 10.0),
    Param('force_bias_max', 'Largest |rest bias| at the flange, before zeroing [N]', 0.0, 1000.0),
    Param('force_noise_max', 'Largest |standard deviation| of the flange force at rest [N]',
          0.0, 1000.0),
    Param('start_pose_max', "Largest joint distance to the bridge's start pose [rad]", 0.0, 3.2),
    Param('display_duration', 'Watch the open display this long [s]', 0.5, 60.0),
    Param('display_timeout', 'Wait at most this long for the display to open [s]', 1.0, 120.0),
    Param('disk_margin', "Free space must exceed this times the planned study's bags [-]",
          1.0, 1000.0),
    Param('loop_baseline_max', 'A plain Python loop of 10M additions at most this long [s]',
          0.01, 600.0),
    Param('min_cpus', 'CPUs this process may run on, at least [-]', 1, 4096),
)
# A study: the human-only block and the two assisted ones (hvroc_ros.study.procedure).
STUDY_BLOCKS = 3
# MCAP's cost per message beyond its data: the Message record's header (opcode, length, channel,
# sequence, two times: 31 bytes) and its message index entry (16 bytes).
MCAP_MESSAGE_OVERHEAD = 47
DISPLAY_OPEN = 'display open'  # the display node's log line once its window is up
LISTEN_START_S = 60.0  # the measurement process: interpreter, rclpy and Pinocchio, then waits
POLL_S = 0.05


class PreflightError(HvrocError, ValueError):
    """Preflight cannot run as asked; the one-line message says why."""


@dataclass(frozen=True)
class Check:
    """One check's outcome.

    Attributes
    ----------
    name : str
        One of :data:`CHECKS`.
    ok : bool
    detail : str
        What was measured, against what.
    figures : dict
        The measured values, for the record.
    """

    name: str
    ok: bool
    detail: str
    figures: Mapping[str, Any] = field(default_factory=dict)

    @property
    def line(self) -> str:
        """``PASS <name>: <detail>`` or ``FAIL <name>: <detail>``."""
        return f'{"PASS" if self.ok else "FAIL"} {self.name}: {self.detail}'

    def as_record(self) -> dict[str, Any]:
        """Return the check as plain data."""
        return {'name': self.name, 'ok': self.ok, 'detail': self.detail, **self.figures}


def verdict(checks: Sequence[Check]) -> str:
    """Return ``preflight: GO``, or ``preflight: NO-GO (<failing checks>)``."""
    failed = [check.name for check in checks if not check.ok]
    return f'preflight: NO-GO ({", ".join(failed)})' if failed else 'preflight: GO'


def not_asked(name: str, why: str) -> Check:
    """Return the passing check of something the session will not use."""
    return Check(name, True, f'not asked ({why})')


# -- the pure checks ------------------------------------------------------------------------


def topic_timing(receive_s: Sequence[float], stamps_s: Sequence[float], period: float) -> dict:
    """Return a topic's rate [Hz] from its arrival times, and its period's p99 deviation [s].

    The rate is what a subscriber gets (drops count); the period's deviation is taken from the
    messages' stamps, the driver's own clock, where they increase (else the arrival times).
    """
    count = len(receive_s)
    if count < 2:
        return {'count': count, 'rate_hz': 0.0, 'jitter_p99_s': math.inf}
    span = receive_s[-1] - receive_s[0]
    stamps = np.asarray(stamps_s, dtype=float)
    times = stamps if np.all(np.diff(stamps) > 0) else np.asarray(receive_s, dtype=float)
    deviation = np.abs(np.diff(times) - period)
    return {
        'count': count,
        'rate_hz': (count - 1) / span if span > 0 else math.inf,
        'jitter_p99_s': float(np.percentile(deviation, 99)),
    }


def rate_check(
    timings: Mapping[str, Mapping[str, float]], period: float, tolerance: float,
    jitter_max: float,
) -> Check:
    """Check each driver topic's rate against 1 / ``period`` +- ``tolerance`` and its jitter.

    ``jitter_max`` is a fraction of the period.
    """
    nominal = 1.0 / period
    parts, bad = [], []
    for topic, timing in timings.items():
        rate, jitter = timing['rate_hz'], timing['jitter_p99_s']
        part = f'{topic} {rate:.1f} Hz, p99 jitter {jitter * 1e3:.2f} ms'
        wrong = [what for what, ok in (
            ('rate', abs(rate - nominal) <= tolerance * nominal),
            ('jitter', jitter <= jitter_max * period),
        ) if not ok]
        parts.append(part)
        if wrong:
            bad.append(f'{part} ({" and ".join(wrong)} out of bounds)')
    against = (
        f'profile {nominal:.0f} Hz +-{tolerance:.0%}, jitter <= {jitter_max * period * 1e3:.2f} ms'
    )
    return Check(
        'driver rate', not bad, f'{"; ".join(bad or parts)} ({against})', {'topics': dict(timings)}
    )


def force_bias_check(bias: Mapping[str, Any], bias_max: float, noise_max: float) -> Check:
    """Check a rest bias record (:meth:`RestBias.as_record`) against its two thresholds [N]."""
    magnitude, noise = bias['magnitude'], bias['noise_magnitude']
    bias_ok, noise_ok = magnitude <= bias_max, noise <= noise_max
    detail = (
        f'bias {magnitude:.2f} N at the flange ({bias["along_axis"]:+.2f} N along the task axis) '
        f'{"<=" if bias_ok else "> max"} {bias_max:g} N, noise {noise:.2f} N '
        f'{"<=" if noise_ok else "> max"} {noise_max:g} N, from {bias["samples"]} inputs at rest'
    )
    return Check('force bias', bias_ok and noise_ok, detail, {'force_bias': dict(bias)})


def start_pose_check(joint_rad: float, flange_m: float, worst_joint: str, most: float) -> Check:
    """Check the arm's largest joint distance [rad] to the start pose against ``most``."""
    detail = (
        f'{math.degrees(joint_rad):.2f} deg at {worst_joint} from the start pose (max '
        f'{math.degrees(most):.2f} deg), flange {flange_m * 1e3:.1f} mm away'
    )
    figures = {'joint_distance_rad': joint_rad, 'flange_distance_m': flange_m,
               'worst_joint': worst_joint}
    return Check('start pose', joint_rad <= most, detail, figures)


def display_check(report: Mapping[str, Any], mode: str, rate_hz: float, tolerance: float) -> Check:
    """Check the display node's flip report (rate and late frames) against its rate."""
    measured = report.get('rate_hz') or 0.0
    late = report.get('flips', {}).get('misses', 0)
    detail = (
        f'{mode} at {measured:.1f} Hz ({rate_hz:g} Hz +-{tolerance:.0%}), '
        f'{report.get("frames", 0)} frames, {late} late'
    )
    return Check('display', abs(measured - rate_hz) <= tolerance * rate_hz, detail,
                 {'display': dict(report)})


def disk_check(free_bytes: int, needed_bytes: float, margin: float, what: str) -> Check:
    """Check free space against ``margin`` times the planned bags' size."""
    detail = (
        f'{free_bytes / 1e9:.1f} GB free, the planned study needs about '
        f'{needed_bytes / 1e6:.1f} MB ({what}; margin {margin:g}x)'
    )
    figures = {'free_bytes': free_bytes, 'needed_bytes': needed_bytes}
    return Check('disk', free_bytes >= margin * needed_bytes, detail, figures)


def machine_check(loop_s: float, cpus: int, loop_max: float, cpus_min: int) -> Check:
    """Check the plain-loop baseline [s] and the CPU count against their thresholds."""
    detail = (
        f'a plain loop of 10M additions in {loop_s:.2f} s (max {loop_max:g} s), {cpus} CPUs '
        f'(min {cpus_min})'
    )
    ok = loop_s <= loop_max and cpus >= cpus_min
    return Check('machine', ok, detail, {'loop_s': loop_s, 'cpus': cpus})


def domain_check(
    mode: graph.Mode, seen: Mapping[str, Any], domain: str,
    driver_publishers: Mapping[str, Sequence[str]],
) -> Check:
    """Check a probe of the domain (before anything started) and the driver topics' publishers.

    ``driver_publishers``: per driver topic, the publishing node names seen during the
    measurement, which with the emulator may only be the emulator's.
    """
    try:
        check_domain_free(mode, seen, domain)
    except DomainError as error:
        return Check('domain', False, str(error))
    foreign = [
        f'{topic}: foreign node {name!r} publishes it'
        for topic, names in driver_publishers.items() for name in names
        if mode.emulate and name != graph.EMULATOR
    ]
    if foreign:
        return Check('domain', False, f'ROS_DOMAIN_ID={domain}: {"; ".join(foreign)}')
    nodes = len(seen['nodes'])
    return Check(
        'domain', True,
        f'ROS_DOMAIN_ID={domain} holds no foreign endpoint ({nodes} other nodes seen)',
    )


def usable_cpus() -> int:
    """Return the CPUs this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()


# -- the planned study's bags -----------------------------------------------------------------


def _message_bytes(message: Any) -> int:
    from rclpy.serialization import serialize_message

    return len(serialize_message(message)) + MCAP_MESSAGE_OVERHEAD


def recorded_rates(
    mode: graph.Mode, dt: float, display_hz: float, diagnostics_period: float
) -> dict[str, tuple[float, int]]:
    """Return, per recorded topic, its message rate [Hz] and bytes per message in the bag.

    A message like each topic's (names, frame ids and arrays of its real size), serialised as
    rclpy does, plus MCAP's per-message cost; bags are compressed, so this is an upper bound.
    Once-per-trial topics (events, the target) and the log are left out.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, Header

    from hvroc_ros.ros.messages import state_message, wrench_message

    driver = mode.driver
    names = list(driver.joint_names) if driver else [f'joint_{i}' for i in range(1, 8)]
    joints = [0.0] * len(names)
    wrench = wrench_message(0, 0.0)
    per_step = {
        contract.STATE.name: state_message(0, 0.0, 0.0, 0.0),
        contract.HUMAN_WRENCH.name: wrench,
        contract.AUTOMATION_WRENCH.name: wrench,
    }
    rates: dict[str, tuple[float, Any]] = {name: (1 / dt, msg) for name, msg in per_step.items()}
    arm_period = driver.period if driver else dt  # iiwa_sim answers every step
    if mode.robot != 'none':
        joint_state = JointState(name=names, position=joints, velocity=joints, effort=joints)
        command = Float64MultiArray(data=joints)
        states = driver.joint_states_topic if driver else contract.JOINT_STATES.name
        rates[states] = (1 / arm_period, joint_state)
        rates[driver.command_topic if driver else contract.JOINT_COMMANDS.name] = (1 / dt, command)
        if driver is not None:
            force = JointState(name=names, effort=joints)
            if driver.input == 'wrench':
                force = WrenchStamped()
                force.header.frame_id = driver.wrench_frame
            rates[driver.input_topic] = (1 / driver.period, force)
        if mode.robot == 'sim' or mode.emulate:
            rates[contract.APPLIED_WRENCH.name] = (1 / dt, wrench)
        if diagnostics_period > 0:
            # The bridge's wrench-quality status: a dozen key-value pairs.
            status = DiagnosticStatus(
                name=f'{BRIDGE}: wrench estimate', message='wrench estimate well conditioned',
                values=[KeyValue(key='near_singular_estimates', value='0.123456789')] * 12,
            )
            rates['/diagnostics'] = (1 / diagnostics_period, DiagnosticArray(status=[status]))
    if mode.display:
        rates[contract.DISPLAY_FLIP.name] = (display_hz, Header(frame_id='123456'))
    return {topic: (hz, _message_bytes(msg)) for topic, (hz, msg) in rates.items()}


def block_steps(scheduler: Mapping[str, Any]) -> int:
    """Return the steps of one block: its schedule's last step (the task_scheduler's)."""
    from hvroc_ros.task.node import build_schedule

    return build_schedule(dict(scheduler)).finished_step


# -- records ---------------------------------------------------------------------------------


def record_dir(out: Path) -> Path:
    """Return where preflight keeps its records under a study's data root."""
    return out / RECORD_DIR


def newest_record(out: Path) -> dict[str, Any] | None:
    """Return the newest preflight record under data root ``out`` (None if there is none)."""
    records = sorted(record_dir(out).glob('preflight-*.json'))
    return json.loads(records[-1].read_text()) if records else None


# -- the run ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class PreflightSpec:
    """What ``hvroc preflight`` is asked.

    Attributes
    ----------
    out : Path
        The study's data root; the record goes to ``out/preflight/``.
    robot_driver : str, optional
        Driver profile (``config/drivers.yaml``).
    emulate_driver : bool
        Start the driver emulator for the measurement.
    driver_profiles : Path, optional
    display : str, optional
        Display mode to open.
    params_file : Path, optional
        A lab's parameter file (thresholds, the emulator's faults, the bridge's start pose).
    trials : int, optional
        Reaches per block of the planned study (default: config/session.yaml's).
    """

    out: Path
    robot_driver: str | None = None
    emulate_driver: bool = False
    driver_profiles: Path | None = None
    display: str | None = None
    params_file: Path | None = None
    trials: int | None = None

    def session(self) -> SessionSpec:
        """Return the session this preflight is for (its mode, its environment)."""
        return SessionSpec(
            'preflight', 'human', self.out, sim_human=self.emulate_driver or not self.robot_driver,
            trials=self.trials, lockstep=False, robot_driver=self.robot_driver,
            emulate_driver=self.emulate_driver, driver_profiles=self.driver_profiles,
            display=self.display,
        )


@dataclass(frozen=True)
class PreflightResult:
    """What :func:`run_preflight` found.

    Attributes
    ----------
    checks : tuple of Check
    verdict : str
    record : Path
        The record file.
    go : bool
    """

    checks: tuple[Check, ...]
    verdict: str
    record: Path
    go: bool


def _robot_parameters(node: str, overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Return a robot node's parameters: the shipped defaults, then the parameter file's."""
    from hvroc_ros.robot.node_base import robot_defaults

    return {**robot_defaults(node), **overrides.get(node, {})}


def load_inputs(
    spec: PreflightSpec,
) -> tuple[dict[str, dict[str, Any]], dict[str, Any], SubjectParameters]:
    """Return the parameter file's values per node, preflight's thresholds and the subject.

    Each is read and checked once; the subject is the session check's.

    Raises
    ------
    ParamsFileError, SessionError, DriverProfileError
        A bad parameter file (a threshold out of its range among them), bad options.
    """
    overrides = load_params_file(spec.params_file) if spec.params_file else {}
    # A display that cannot open here is the display check's finding, not bad input.
    session = check_spec(dataclasses.replace(spec.session(), display=None))
    thresholds = {
        **node_defaults(NODE_NAME, str(config_file(PREFLIGHT_CONFIG))),
        **overrides.get(NODE_NAME, {}),
    }
    return overrides, thresholds, session.subject


@contextlib.contextmanager
def _domain(mode: graph.Mode, env: dict[str, str], choose: bool) -> Iterator[str]:
    """Hold the domain to look at: an explicit one, the default, or a free one (emulated)."""
    if env.get(DOMAIN_ENV) or not choose:
        yield env.get(DOMAIN_ENV) or '0'
        return
    with session_domain(mode, env, choose=True) as domain:
        yield domain


def _stamp() -> str:
    return datetime.now(UTC).strftime('%Y%m%dT%H%M%S.%fZ')


class _Run:
    """One preflight run: its files, its processes, its checks as they come."""

    def __init__(
        self, spec: PreflightSpec, overrides: Mapping[str, Mapping[str, Any]],
        thresholds: Mapping[str, Any], subject: SubjectParameters, say: Callable[[str], None],
    ) -> None:
        self.spec, self.overrides, self.thresholds, self.say = spec, overrides, thresholds, say
        self.subject = subject
        self.session = spec.session()
        self.mode = self.session.mode
        self.driver: DriverProfile | None = self.mode.driver
        folder = private_dir(record_dir(spec.out))
        self.name = f'preflight-{_stamp()}'
        self.record_path = folder / f'{self.name}.json'
        self.params_path = folder / f'{self.name}_params.yaml'
        self.log_dir = folder / f'{self.name}_logs'
        self.checks: list[Check] = []
        self.measured: dict[str, Any] = {}

    def limits(self) -> dict[str, Any]:
        """Return the safety limits a session with these options runs with.

        The person profile with a robot driver, the parameter file over it
        (:func:`hvroc_ros.run.run_file.safety_limits`, the session's own account).
        """
        profile = person_safety_path(self.session)
        person = load_params_file(profile) if profile else {}
        nodes = [node for node in SAFETY_PARAMETERS if node != BRIDGE or self.mode.robot != 'none']
        parameters = {}
        for node in nodes:
            values = {**person.get(node, {}), **self.overrides.get(node, {})}
            if node == BRIDGE and self.driver is not None:
                values.update(driver_parameters(self.driver))
            parameters[f'/**/{node}'] = {'ros__parameters': values}
        return safety_limits(self.session, parameters)

    def add(self, check: Check) -> None:
        self.checks.append(check)
        self.say(check.line)

    def node_parameters(self) -> dict[str, dict[str, Any]]:
        """Return the run file of the processes preflight starts (emulator, display)."""
        params: dict[str, dict[str, Any]] = {}
        if self.mode.emulate:
            driver = self.driver
            params[f'/**/{graph.EMULATOR}'] = {
                **node_defaults(graph.EMULATOR, str(config_file(ROBOT_CONFIG))),
                **driver_parameters(driver),
                'period': driver.period,
                'min_joint_state_subscribers': 1,  # the measurement
                'min_input_subscribers': 1,
                **self.overrides.get(graph.EMULATOR, {}),
            }
        if self.spec.display:
            params[f'/**/{DISPLAY}'] = {
                **self.overrides.get(DISPLAY, {}),
                'mode': self.spec.display,
                'report_file': str(self.log_dir / 'display_report.json'),
                'start_on_key': False,
            }
        return {key: {'ros__parameters': values} for key, values in params.items()}

    def listener_config(self) -> dict[str, Any]:
        driver = self.driver
        bridge = {**_robot_parameters(BRIDGE, self.overrides), **driver_parameters(driver)}
        return {
            'bridge': bridge,
            'period': driver.period,
            'joint_states_topic': driver.joint_states_topic,
            'input_topic': driver.input_topic,
            'measure_duration': self.thresholds['measure_duration'],
            'driver_timeout': self.thresholds['driver_timeout'],
        }

    def run(self, env: dict[str, str], domain: str) -> None:
        seen = probe(domain, env)
        processes = NodeProcesses(self.params_path, private_dir(self.log_dir), env)
        write_text(self.params_path, yaml.safe_dump(self.node_parameters(), sort_keys=False))
        try:
            publishers = self._robot_checks(processes, env, seen, domain)
            self.checks.insert(0, domain_check(self.mode, seen, domain, publishers))
            self.say(self.checks[0].line)
            for check in self.checks[1:]:
                self.say(check.line)
            self._display_check(processes)
        finally:
            processes.stop(list(processes.procs))
            processes.close()

    def _robot_checks(
        self, processes: NodeProcesses, env: dict[str, str], seen: Mapping[str, Any], domain: str
    ) -> dict[str, list[str]]:
        """Measure the driver (the emulator started first); return its topics' publishers.

        The checks are kept, not yet said: the domain's line comes first, and the domain's check
        needs the publishers seen here.
        """
        if self.driver is None:
            why = 'no --robot-driver: the simulated arm'
            self.checks += [not_asked(name, why) for name in ROBOT_CHECKS]
            return {}
        try:
            check_domain_free(self.mode, seen, domain)
        except DomainError:
            # Nothing of ours joins a domain that holds another graph: the emulator would feed it.
            why = 'not measured: the domain is not free'
            self.checks += [Check(name, False, why) for name in ROBOT_CHECKS]
            return {}
        if self.mode.emulate:
            processes.start(graph.node(graph.EMULATOR))
        try:
            result = self._listen(env)
        except (PreflightError, subprocess.TimeoutExpired) as error:
            result = {'failed': str(error)}
        self.measured = result
        missing = result.get('missing')
        if missing or 'failed' in result:
            exited = processes.exited()
            why = result.get('failed') or (
                f'no messages on {", ".join(missing)} after {self.thresholds["driver_timeout"]} s'
            )
            if graph.EMULATOR in exited:
                error = last_error(self.log_dir / f'{graph.EMULATOR}.log')
                why += f' (the emulator exited {exited[graph.EMULATOR]}: {error})'
            self.checks.append(Check('driver rate', False, why))
            self.checks += [Check(name, False, f'not measured ({why})')
                            for name in ROBOT_CHECKS[1:]]
            return result.get('publishers', {})
        th = self.thresholds
        self.checks.append(rate_check(
            result['timing'], self.driver.period, th['rate_tolerance'], th['jitter_p99_max']
        ))
        if result.get('bias_problem'):
            self.checks.append(Check('force bias', False, result['bias_problem']))
        else:
            self.checks.append(
                force_bias_check(result['bias'], th['force_bias_max'], th['force_noise_max'])
            )
        pose = result['start_pose']
        self.checks.append(start_pose_check(
            pose['joint_rad'], pose['flange_m'], pose['worst_joint'], th['start_pose_max']
        ))
        return result['publishers']

    def _listen(self, env: dict[str, str]) -> dict[str, Any]:
        done = subprocess.run(
            [sys.executable, '-m', 'hvroc_ros.run.preflight', json.dumps(self.listener_config())],
            env=env, capture_output=True, text=True, check=False,
            timeout=LISTEN_START_S + self.thresholds['driver_timeout']
            + self.thresholds['measure_duration'],
        )
        lines = done.stdout.strip().splitlines()
        if done.returncode != 0 or not lines:
            raise PreflightError(f'the measurement failed: {done.stderr.strip()[-300:]}')
        return json.loads(lines[-1])

    def _display_check(self, processes: NodeProcesses) -> None:
        if not self.spec.display:
            self.add(not_asked('display', 'no --display'))
            return
        problem = self.spec.display != 'headless' and screen_problem()
        if problem:
            self.add(Check('display', False, f'{self.spec.display}: {problem}'))
            return
        th = self.thresholds
        processes.start(graph.node(DISPLAY))
        log = self.log_dir / f'{DISPLAY}.log'
        deadline = time.monotonic() + th['display_timeout']
        while time.monotonic() < deadline and DISPLAY not in processes.exited():
            if log.exists() and DISPLAY_OPEN in log.read_text(errors='replace'):
                break
            time.sleep(POLL_S)
        else:
            code = processes.exited().get(DISPLAY)
            why = (f'exited {code}: {last_error(log)}' if code is not None
                   else f'not open after {th["display_timeout"]} s')
            self.add(Check('display', False, f'{self.spec.display}: {why}'))
            return
        time.sleep(th['display_duration'])
        processes.stop([DISPLAY])
        report_path = self.log_dir / 'display_report.json'
        if not report_path.exists():
            why = f'no flip report ({last_error(log)})'
            self.add(Check('display', False, f'{self.spec.display}: {why}'))
            return
        rate = {**node_defaults(DISPLAY), **self.overrides.get(DISPLAY, {})}['rate_hz']
        self.add(display_check(
            json.loads(report_path.read_text()), self.spec.display, rate, th['rate_tolerance']
        ))

    def disk(self) -> Check:
        subject = self.subject
        scheduler = {
            **node_defaults('task_scheduler'), **self.overrides.get('task_scheduler', {}),
            'dt': subject.dt, 'trial_samples': subject.horizon, 'condition': 'human',
        }
        if self.spec.trials is not None:
            scheduler['trials'] = self.spec.trials
        steps = block_steps(scheduler)
        display_hz = {**node_defaults(DISPLAY), **self.overrides.get(DISPLAY, {})}['rate_hz']
        diagnostics = _robot_parameters(BRIDGE, self.overrides)['diagnostics_period']
        rates = recorded_rates(self.mode, subject.dt, display_hz, diagnostics)
        bytes_per_s = sum(hz * size for hz, size in rates.values())
        seconds = STUDY_BLOCKS * steps * subject.dt
        folder = self.spec.out
        free = os.statvfs(folder).f_bavail * os.statvfs(folder).f_frsize
        what = (f'{STUDY_BLOCKS} blocks of {scheduler["trials"]} reaches, '
                f'{STUDY_BLOCKS} x {steps * subject.dt:.0f} s at {bytes_per_s / 1e3:.1f} kB/s')
        return disk_check(free, bytes_per_s * seconds, self.thresholds['disk_margin'], what)

    def record(self, params_file: Path | None, limits: Mapping[str, Any]) -> dict[str, Any]:
        return {
            'created': datetime.now(UTC).isoformat(),
            'safety_limits': dict(limits),
            'verdict': verdict(self.checks).removeprefix('preflight: '),
            'checks': [check.as_record() for check in self.checks],
            'force_bias': self.measured.get('bias'),
            'robot_driver': self.driver.as_record() if self.driver else None,
            'emulated': self.mode.emulate,
            'display': self.spec.display,
            'thresholds': dict(self.thresholds),
            'params_file': None if params_file is None else {
                'path': str(params_file.resolve()), 'content': params_file.read_text()
            },
        }


def run_preflight(spec: PreflightSpec, say: Callable[[str], None] = print) -> PreflightResult:
    """Run the checks, say each line as it comes, write the record; return the outcome.

    Raises
    ------
    HvrocError
        Bad input (checked before anything is written or started): a bad parameter file or
        threshold, bad options, an unknown driver profile.
    """
    overrides, thresholds, subject = load_inputs(spec)
    run = _Run(spec, overrides, thresholds, subject, say)
    limits = run.limits()
    say(safety_line(limits))
    env = node_environment(run.session)
    try:
        with _domain(run.mode, env, choose=run.session.on_this_machine) as domain:
            run.run(env, domain)
    except DomainError as error:  # no free domain to run the emulator on
        run.add(Check('domain', False, str(error)))
    run.add(run.disk())
    run.add(machine_check(plain_loop_s(), usable_cpus(), thresholds['loop_baseline_max'],
                          thresholds['min_cpus']))
    write_json(run.record_path, run.record(spec.params_file, limits), indent=2)
    line = verdict(run.checks)
    return PreflightResult(tuple(run.checks), line, run.record_path, line == 'preflight: GO')


# -- the measurement process ------------------------------------------------------------------


def start_pose_distance(robot: Any, q: np.ndarray, q_start: np.ndarray) -> dict[str, Any]:
    """Return the largest joint distance [rad] (and which joint) and the flange's distance [m]."""
    from hvroc_ros.robot.model import flange_placement

    data = robot.create_data()
    distance = np.abs(np.asarray(q) - q_start)
    worst = int(distance.argmax())
    flange = flange_placement(robot, data, q).translation - flange_placement(
        robot, data, q_start).translation
    return {'joint_rad': float(distance[worst]), 'worst_joint': robot.joint_names[worst],
            'flange_m': float(np.linalg.norm(flange))}


def listen(config: Mapping[str, Any]) -> dict[str, Any]:
    """Measure a driver's topics on this process's domain; return the figures as plain data.

    ``config``: the bridge's parameters (``bridge``, with the profile's), the profile's
    ``period`` and topics, ``measure_duration`` and ``driver_timeout`` [s]. Waits for a
    message on both topics, then collects for ``measure_duration``: arrival times and stamps,
    the newest joint positions and every force input into a
    :class:`~hvroc_ros.robot.bridge.BiasMeter`.
    """
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    from hvroc_ros.robot.bridge import BiasMeter, JointOrder, bridge_from_parameters
    from hvroc_ros.robot.bridge_node import lbr_state_type
    from hvroc_ros.robot.model import load_robot
    from hvroc_ros.robot.node_base import ARM_DRIVER_QOS
    from hvroc_ros.ros.messages import stamp_to_ns
    from hvroc_ros.ros.spin import (
        NAME_DISCOVERY_TIMEOUT_S,
        make_executor,
        observe_named_endpoints,
        spin_until,
    )

    params = config['bridge']
    robot = load_robot(params['robot'], params['urdf_file'])
    bridge = bridge_from_parameters(robot, params)
    order = JointOrder(params['driver_joint_names'] or robot.joint_names)
    kind = params['input_kind']
    meter = BiasMeter(bridge, 'wrench' if kind == 'wrench' else 'joint_torques',
                      params['wrench_frame'])
    states_topic, input_topic = config['joint_states_topic'], config['input_topic']
    arrivals: dict[str, list[float]] = {states_topic: [], input_topic: []}
    stamps: dict[str, list[float]] = {states_topic: [], input_topic: []}
    seen = dict.fromkeys(arrivals, 0)  # before the measurement: "the driver is there"
    newest_q: list[np.ndarray] = []
    measuring = [False]
    problems: list[str] = []

    def arrived(topic: str, stamp_ns: int) -> None:
        seen[topic] += 1
        if measuring[0]:
            arrivals[topic].append(time.monotonic())
            stamps[topic].append(stamp_ns * 1e-9)

    def on_states(msg: JointState) -> None:
        arrived(states_topic, stamp_to_ns(msg.header.stamp))
        try:
            positions = order.take(msg.name, msg.position, 'positions')
            newest_q[:] = [robot.check_configuration(positions)]
        except HvrocError as error:
            problems.append(f'joint state unusable: {error}')

    def measure(add: Callable[[], None]) -> None:
        if measuring[0] and newest_q:
            try:
                add()
            except HvrocError as error:
                problems.append(f'force input unusable: {error}')

    def on_torques(msg: JointState) -> None:
        arrived(input_topic, stamp_to_ns(msg.header.stamp))
        measure(lambda: meter.add_torques(
            newest_q[0], order.take(msg.name, msg.effort, 'efforts')
        ))

    def on_wrench(msg: WrenchStamped) -> None:
        arrived(input_topic, stamp_to_ns(msg.header.stamp))
        f, m = msg.wrench.force, msg.wrench.torque
        measure(lambda: meter.add_wrench(newest_q[0], (f.x, f.y, f.z), (m.x, m.y, m.z)))

    def on_lbr_state(msg: Any) -> None:
        arrived(input_topic, time.time_ns())  # LBRState has no header
        measure(lambda: meter.add_torques(msg.measured_joint_position, msg.external_torque))

    rclpy.init(args=[])
    node = rclpy.create_node(f'hvroc_preflight_{os.getpid()}')
    executor = make_executor()
    try:
        executor.add_node(node)
        node.create_subscription(JointState, states_topic, on_states, ARM_DRIVER_QOS)
        input_type, callback = {
            'joint_torques': (JointState, on_torques), 'wrench': (WrenchStamped, on_wrench),
            'lbr_state': (None, on_lbr_state),
        }[kind]
        node.create_subscription(input_type or lbr_state_type(), input_topic, callback,
                                 ARM_DRIVER_QOS)
        spin_until(executor, lambda: all(seen.values()), timeout_s=config['driver_timeout'],
                   poll_s=0.02)
        observed, _ = observe_named_endpoints(
            node, executor, (states_topic, input_topic), NAME_DISCOVERY_TIMEOUT_S
        )
        publishers = {topic: list(ends[0]) for topic, ends in observed.items()}
        missing = [topic for topic, count in seen.items() if not count]
        if missing:
            return {'missing': missing, 'publishers': publishers}
        measuring[0] = True
        started = time.monotonic()
        spin_until(executor, lambda: time.monotonic() - started >= config['measure_duration'],
                   poll_s=0.02)
        measuring[0] = False
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    result: dict[str, Any] = {
        'publishers': publishers,
        'timing': {topic: topic_timing(arrivals[topic], stamps[topic], config['period'])
                   for topic in arrivals},
        'problems': problems[:3],
    }
    try:
        bias = meter.result()
    except HvrocError as error:
        result['bias_problem'] = f'no rest bias: {error}'
    else:
        result['bias'] = bias.as_record()
    q = newest_q[0] if newest_q else bridge.q_start
    result['start_pose'] = start_pose_distance(robot, q, bridge.q_start)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hvroc_ros.run.preflight CONFIG_JSON``: print :func:`listen`'s JSON line."""
    args = list(sys.argv[1:] if argv is None else argv)
    print(json.dumps(listen(json.loads(args[0]))))
    return 0


if __name__ == '__main__':
    sys.exit(main())
