"""The run file: the per-run node parameters, loaded on top of ``config/session.yaml``.

Every count a node waits for and every topic the recorder records beyond the contract's comes
from the node table (:mod:`hvroc_ros.graph`), so adding a node or a topic is one edit there.

The layers, each over the ones before: the shipped defaults (``config/*.yaml``, which the
nodes load themselves; the emulator's and its driver cycle are written out), the person profile
``config/person_safety.yaml`` in every robot-driver session, a lab's ``--params-file``, then
what the session sets itself (the subject, the options, the wiring of the graph), then the
spec's ``overrides``. A parameter file may not set what the session sets: that is refused
before anything starts rather than silently overwritten.
"""

from pathlib import Path
from typing import Any

import yaml

from hvroc_ros import contract, graph
from hvroc_ros.driver_profiles import DriverProfile
from hvroc_ros.io.files import write_text
from hvroc_ros.io.node_config import SHARED_KEY, node_defaults
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import subject_text
from hvroc_ros.run.params_file import ParamsFileError, file_blocks, load_params_file
from hvroc_ros.run.spec import ROBOT_CONFIG, SessionInputs, SessionSpec

PERSON_STARTUP_TIMEOUT_S = 600.0  # a person reads the instructions before pressing a key
PERSON_SAFETY = 'person_safety.yaml'
# The sim's envelope (hvroc_ros.sim.safety.SafetyLimits), the automation's own saturation
# of its command and the bridge's flange limits.
SAFETY_PARAMETERS = {
    graph.SIM: ('max_human_force', 'max_automation_force', 'max_speed', 'workspace_limit',
                'watchdog_ramp'),
    'hvroc_automation': ('force_limit',),
    'iiwa_admittance_bridge': ('max_axis_speed', 'driver_max_axis_speed', 'axis_limit'),
}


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


def person_safety_path(spec: SessionSpec) -> Path | None:
    """Return the person profile a session's envelope takes, or None (the simulation's caps)."""
    return config_file(PERSON_SAFETY) if spec.robot_driver is not None else None


def _laid_under(spec: SessionSpec, names: list[str]) -> dict[str, dict[str, Any]]:
    """Return the layers under the session's own values: the person profile, the params file.

    Only for the session's nodes ``names`` (a lab's file may hold blocks of nodes it does not
    start, such as the display's or preflight's).
    """
    layers: dict[str, dict[str, Any]] = {}
    for path in (person_safety_path(spec), spec.params_file):
        if path is not None:
            for node, values in load_params_file(path).items():
                if node in names:
                    layers.setdefault(f'/**/{node}', {}).update(values)
    return layers


def _refuse_set_twice(
    spec: SessionSpec, names: list[str], session: dict[str, dict[str, Any]]
) -> None:
    """Raise ParamsFileError for a params file value the session sets itself.

    A value of the file's shared block gives way, as in ROS, where the session sets the
    parameter for one node (a person's start-up timeout of the sim); never where the session
    sets it for all (dt, seed, condition, the graph's nodes).
    """
    if spec.params_file is None:
        return
    blocks = file_blocks(spec.params_file)
    refused = [(SHARED_KEY, name, session[SHARED_KEY][name])
               for name in blocks.get(SHARED_KEY, {}) if name in session[SHARED_KEY]]
    for node in names:
        ours = {**session[SHARED_KEY], **session.get(f'/**/{node}', {})}
        refused += [(node, name, ours[name]) for name in blocks.get(node, {}) if name in ours]
    if refused:
        node, name, value = refused[0]
        raise ParamsFileError(
            f'{spec.params_file}: {node}.{name}: set by the session itself (to {value!r}, from '
            'its options, subject and graph); drop it from the file'
        )


def run_parameters(spec: SessionSpec, inputs: SessionInputs, bag: Path, report: Path) -> dict:
    """Return the run's parameter file content (``{"/**/<node>": {"ros__parameters": ...}}``).

    Raises
    ------
    ParamsFileError
        The params file is bad, or sets a parameter the session sets itself.
    """
    subject = inputs.subject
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
            'subject_file': str(inputs.model_path),
            'subject_model': subject_text(inputs.model),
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
            'subject_file': str(inputs.subject_path),
            'subject_model': subject_text(inputs.subject),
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
    shipped: dict[str, dict[str, Any]] = {}
    if graph.EMULATOR in names:
        # Every emulator parameter, so that the run file (and session.json) records them all;
        # the profile's cycle is a default a params file may change (a slow driver's fault).
        shipped[f'/**/{graph.EMULATOR}'] = {
            **node_defaults(graph.EMULATOR, str(config_file(ROBOT_CONFIG))),
            'period': driver.period,
        }
        params[f'/**/{graph.EMULATOR}'] = {
            **driver_parameters(driver),
            'min_joint_state_subscribers': waits(graph.EMULATOR, driver.joint_states),
            'min_input_subscribers': waits(graph.EMULATOR, driver.force_input),
        }
    _refuse_set_twice(spec, names, params)
    laid = _laid_under(spec, names)
    for key in [*params, *(key for key in [*shipped, *laid] if key not in params)]:
        params[key] = {**shipped.get(key, {}), **laid.get(key, {}), **params.get(key, {})}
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


def safety_limits(spec: SessionSpec, parameters: dict) -> dict[str, Any]:
    """Return the safety limits in force: the profile they come from and each node's values.

    ``profile`` is the person profile's path in a robot-driver session, else ``simulation``
    (config/session.yaml's caps); a params file or the overrides may have changed values.
    """
    shipped = {graph.SIM: node_defaults(graph.SIM),
               'hvroc_automation': node_defaults('hvroc_automation'),
               'iiwa_admittance_bridge': node_defaults(
                   'iiwa_admittance_bridge', str(config_file(ROBOT_CONFIG)))}
    profile = person_safety_path(spec)
    limits: dict[str, Any] = {'profile': str(profile) if profile else 'simulation'}
    for node, names in SAFETY_PARAMETERS.items():
        key = f'/**/{node}'
        if key in parameters:
            laid = {**shipped[node], **parameters[key]['ros__parameters']}
            limits[node] = {name: laid[name] for name in names}
    bridge = limits.get('iiwa_admittance_bridge')
    if bridge is not None:
        # The bridge's own choice (hvroc_ros/robot/bridge_node.py): a driver with a
        # force input of its own gets driver_max_axis_speed.
        input_kind = parameters['/**/iiwa_admittance_bridge']['ros__parameters'].get(
            'input_kind', shipped['iiwa_admittance_bridge']['input_kind'])
        bridge['flange_speed'] = bridge[
            'max_axis_speed' if input_kind == 'joint_states' else 'driver_max_axis_speed']
    return limits


def safety_line(limits: dict[str, Any]) -> str:
    """Return the one line that says the limits in force (the session's first line)."""
    sim = limits[graph.SIM]
    line = (
        f'safety limits ({limits["profile"]}): automation force {sim["max_automation_force"]:g} '
        f'N, human force {sim["max_human_force"]:g} N, mass speed {sim["max_speed"]:g} m/s, '
        f'workspace {sim["workspace_limit"]:g} m'
    )
    bridge = limits.get('iiwa_admittance_bridge')
    if bridge is not None:
        line += (f', flange speed {bridge["flange_speed"]:g} m/s, '
                 f'axis limit {bridge["axis_limit"]:g} m')
    return line


def params_file_record(spec: SessionSpec) -> dict[str, Any] | None:
    """Return what ``session.json`` records of the params file: its path and content, or None."""
    if spec.params_file is None:
        return None
    path = Path(spec.params_file).resolve()
    return {'path': str(path), 'content': path.read_text(encoding='utf-8')}


def run_record(spec: SessionSpec, parameters: dict) -> dict[str, Any]:
    """Return what ``session.json`` records of a run's set-up (``parameters``: the run file's).

    ``safety_limits`` always; ``robot_driver`` and ``params_file`` where the run has them.
    """
    record: dict[str, Any] = {'safety_limits': safety_limits(spec, parameters)}
    driver = driver_record(spec, parameters)
    if driver is not None:
        record['robot_driver'] = driver
    params_file = params_file_record(spec)
    if params_file is not None:
        record['params_file'] = params_file
    return record


def write_run_parameters(
    spec: SessionSpec, inputs: SessionInputs, path: Path, bag: Path, report: Path
) -> dict:
    """Write the run file of ``spec`` to ``path`` and return its content.

    ``inputs`` are :func:`check_spec`'s.
    """
    parameters = run_parameters(spec, inputs, bag, report)
    write_text(path, yaml.safe_dump(parameters, sort_keys=False))
    return parameters
