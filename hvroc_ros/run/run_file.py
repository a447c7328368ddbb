"""The run file: the per-run node parameters, loaded on top of ``config/session.yaml``.

Every count a node waits for and every topic the recorder records beyond the contract's comes
from the node table (:mod:`hvroc_ros.graph`), so adding a node or a topic is one edit there.
"""

from pathlib import Path
from typing import Any

import yaml

from hvroc_ros import contract, graph
from hvroc_ros.driver_profiles import DriverProfile
from hvroc_ros.io.files import write_text
from hvroc_ros.io.node_config import node_defaults
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import load_subject
from hvroc_ros.run.spec import ROBOT_CONFIG, SessionSpec, model_path

PERSON_STARTUP_TIMEOUT_S = 600.0  # a person reads the instructions before pressing a key


def node_report_path(report: Path, node: str) -> Path:
    """Return where another node writes its report, next to the sim's (``run-NN_<node>.json``)."""
    return report.with_name(report.name.replace('_report.json', f'_{node}.json'))


def bridge_report_path(report: Path) -> Path:
    """Return where the bridge writes its report, next to the sim's."""
    return node_report_path(report, 'bridge')


def display_report_path(report: Path) -> Path:
    """Return where the display writes its flip timing, next to the sim's report."""
    return node_report_path(report, 'display')


def status_path(report: Path, node: str) -> Path:
    """Return where ``node`` writes its live status for the operator console."""
    return node_report_path(report, f'{node}_status')


def driver_parameters(profile: DriverProfile) -> dict[str, Any]:
    """Return the robot nodes' parameters that a driver profile sets (bridge and emulator)."""
    return {
        'joint_states_topic': profile.joint_states_topic,
        'command_topic': profile.command_topic,
        'input_kind': profile.input,
        'input_topic': profile.input_topic,
        'wrench_frame': profile.wrench_frame,
        'driver_joint_names': list(profile.joint_names),
        'driver_qos': True,
    }


def run_parameters(spec: SessionSpec, subject_path: Path, bag: Path, report: Path) -> dict:
    """Return the run's parameter file content (``{"/**/<node>": {"ros__parameters": ...}}``)."""
    subject = load_subject(subject_path).subject
    plant = subject.plant
    mode = spec.mode
    names = [node.name for node in graph.nodes(mode)]

    def waits(node: str, topic: contract.Topic) -> int:
        return graph.wait_counts(mode, node)[topic.name]

    recorded = [t.name for t in graph.node(graph.RECORDER).subscribes(mode)]
    extra = [t for t in recorded if t not in {s.name for s in contract.SESSION_TOPICS}]
    sigma = subject.sigma if spec.sim_human else (0.0, 0.0)
    params: dict[str, dict[str, Any]] = {
        '/**': {
            'dt': plant.dt, 'seed': spec.seed, 'condition': spec.condition, 'graph_nodes': names,
        },
        '/**/mass_damper_sim': {
            'mass': plant.mass,
            'damping': plant.damping,
            'tau2': plant.tau2,
            'lockstep': spec.lockstep,
            # The model's reaches start at rest. A pilot's mass is put there too (the pointer
            # holds it within a centimetre or so): with v and f at rest a pointer-driven reach
            # is a valid human-only trial (the model's first sample has no variance either).
            'reset_at_trial_start': spec.sim_human or spec.pilot,
            'noise_p': float(sigma[0]),
            'noise_v': float(sigma[1]),
            'min_subscribers': waits(graph.SIM, contract.STATE),
            'report_file': str(report),
            'status_file': str(status_path(report, graph.SIM)),
        },
        '/**/hvroc_automation': {
            'subject_file': str(model_path(spec)),
            'gains_file': str(spec.gains.resolve()) if spec.gains else '',
            'min_subscribers': waits('hvroc_automation', contract.AUTOMATION_WRENCH),
        },
        '/**/task_scheduler': {
            'trial_samples': subject.horizon,
            'min_subscribers': waits('task_scheduler', contract.EVENTS),
        },
        '/**/recorder': {
            'bag_path': str(bag),
            'status_file': str(status_path(report, graph.RECORDER)),
            'custom_data': f'participant={spec.participant};condition={spec.condition};'
            f'session={spec.session};seed={spec.seed};'
            f'mode={"lockstep" if spec.lockstep else "realtime"};'
            f'pilot={str(spec.pilot).lower()}'
            + (f';pilot_input={spec.pilot_input}' if spec.pilot else ''),
            'extra_topics': list(
                dict.fromkeys([*node_defaults(graph.RECORDER)['extra_topics'], *extra])
            ),
        },
    }
    if spec.trials is not None:
        params['/**/task_scheduler']['trials'] = spec.trials
    person_at_screen = 'display' in names and not spec.sim_human
    if person_at_screen:  # the sim waits for their key press on the instructions screen
        params['/**/mass_damper_sim']['startup_timeout'] = PERSON_STARTUP_TIMEOUT_S
    if 'sim_human' in names:
        force = graph.node('sim_human').publishes(mode)[0]
        params['/**/sim_human'] = {
            'subject_file': str(subject_path),
            'wrench_topic': force.name,
            'min_subscribers': waits('sim_human', force),
        }
    if 'display' in names:
        params['/**/display'] = {
            'mode': spec.display,
            'pilot_input': spec.pilot_input or 'none',
            'report_file': str(display_report_path(report)),
            'start_on_key': person_at_screen,
        }
    if 'iiwa_sim' in names:
        params['/**/iiwa_sim'] = {
            'min_subscribers': waits('iiwa_sim', contract.JOINT_STATES)
        }
    driver = mode.driver
    commands = driver.commands if driver else contract.JOINT_COMMANDS
    if 'iiwa_admittance_bridge' in names:
        params['/**/iiwa_admittance_bridge'] = {
            'report_file': str(bridge_report_path(report)),
            'min_wrench_subscribers': waits('iiwa_admittance_bridge', contract.HUMAN_WRENCH),
            'min_command_subscribers': waits('iiwa_admittance_bridge', commands),
        }
    if driver is not None:
        # A driver runs on its own clock: the command goes out on each state, the least
        # latency (the bridge's docstring, "When the command is sent").
        params['/**/iiwa_admittance_bridge'].update(
            driver_parameters(driver), command_on='state'
        )
    if graph.EMULATOR in names:
        # Every emulator parameter, so that the run file (and session.json) records them all.
        params[f'/**/{graph.EMULATOR}'] = {
            **node_defaults(graph.EMULATOR, str(config_file(ROBOT_CONFIG))),
            **driver_parameters(driver),
            'period': driver.period,
            'min_joint_state_subscribers': waits(graph.EMULATOR, driver.joint_states),
            'min_input_subscribers': waits(graph.EMULATOR, driver.force_input),
        }
    for node, values in spec.overrides.items():
        key = node if node.startswith('/') else f'/**/{node}'
        params.setdefault(key, {}).update(values)
    return {key: {'ros__parameters': values} for key, values in params.items()}


def driver_record(spec: SessionSpec, parameters: dict) -> dict[str, Any] | None:
    """Return what ``session.json`` records of the driver: profile, emulated, emulator settings.

    ``parameters`` is :func:`run_parameters`' result; None without a driver.
    """
    driver = spec.driver
    if driver is None:
        return None
    emulator = parameters.get(f'/**/{graph.EMULATOR}', {}).get('ros__parameters')
    return {'profile': driver.as_record(), 'emulated': spec.emulate_driver, 'emulator': emulator}


def write_run_parameters(
    spec: SessionSpec, subject_path: Path, path: Path, bag: Path, report: Path
) -> dict:
    """Write the run file of ``spec`` to ``path`` and return its content.

    ``subject_path`` is :func:`check_spec`'s.
    """
    parameters = run_parameters(spec, subject_path, bag, report)
    write_text(path, yaml.safe_dump(parameters, sort_keys=False))
    return parameters
