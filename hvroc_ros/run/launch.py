"""What ``ros2 launch hvroc_ros session.launch.py`` starts, as a plain function.

The launch file is a thin shell over :func:`launch_plan` (``launch`` is not on PyPI, so the
plan is what the tests check): the same spec checks, run file and node table as ``hvroc
session``.
"""

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from hvroc_ros import graph
from hvroc_ros.io.files import private_dir
from hvroc_ros.run.run_file import write_run_parameters
from hvroc_ros.run.spec import SessionError, SessionSpec, check_spec

# name: (default, description), as DeclareLaunchArgument takes them.
ARGUMENTS = {
    'bag': ('', 'bag directory to create (required; must not exist)'),
    'participant': ('P00', 'pseudonym written into the bag custom_data'),
    'condition': ('human', 'human, high or low'),
    'gains': ('', 'gains file (.npz), required for high / low'),
    'subject': ('', 'subject YAML (default: the paper subject)'),
    'sim_human': ('false', 'start the simulated participant'),
    'robot': ('true', 'with sim_human: through the simulated iiwa and the bridge'),
    'robot_driver': ('', 'driver profile of config/drivers.yaml: the bridge faces that driver '
                     '(empty: none)'),
    'emulate_driver': ('false', 'with robot_driver and sim_human: the driver emulator stands in'),
    'display': ('', 'headless, windowed or fullscreen (empty: no display)'),
    'input': ('', 'pilot input mouse, gamepad or keyboard (empty: none; needs a window)'),
    'lockstep': ('', 'true: lockstep (needs sim_human), false: the wall clock (empty: lockstep '
                 'with sim_human, as hvroc session)'),
    'trials': ('', 'reaches of the alternating sequence (default: config/session.yaml)'),
    'seed': ('0', 'seed of the simulated participant and plant noise'),
}


@dataclass(frozen=True)
class LaunchNode:
    """One node for ``launch_ros.actions.Node``."""

    name: str
    executable: str
    params_file: Path


def _flag(name: str, text: str) -> bool:
    value = text.strip().lower()
    if value not in ('true', 'false', '1', '0', 'yes', 'no'):
        raise SessionError(f'{name}:={text!r}: expected true or false')
    return value in ('true', '1', 'yes')


def _integer(name: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise SessionError(f'{name}:={text!r}: expected an integer') from None


def spec_from_arguments(values: Mapping[str, str]) -> SessionSpec:
    """Return the session spec of the launch arguments (defaults from :data:`ARGUMENTS`)."""
    unknown = sorted(set(values) - set(ARGUMENTS))
    if unknown:
        raise SessionError(f'unknown launch arguments {unknown}')
    value = {name: values.get(name, default) for name, (default, _) in ARGUMENTS.items()}
    if not value['bag']:
        raise SessionError('bag:=DIR is required')
    bag = Path(value['bag']).resolve()
    sim_human = _flag('sim_human', value['sim_human'])
    return SessionSpec(
        participant=value['participant'],
        condition=value['condition'],
        out=bag.parent,
        gains=Path(value['gains']) if value['gains'] else None,
        subject=Path(value['subject']) if value['subject'] else None,
        sim_human=sim_human,
        robot=_flag('robot', value['robot']),
        robot_driver=value['robot_driver'] or None,
        emulate_driver=_flag('emulate_driver', value['emulate_driver']),
        display=graph.default_display(value['display'] or None, value['input'] or None),
        pilot_input=value['input'] or None,
        lockstep=_flag('lockstep', value['lockstep']) if value['lockstep'] else sim_human,
        trials=_integer('trials', value['trials']) if value['trials'] else None,
        seed=_integer('seed', value['seed']),
    )


def launch_plan(values: Mapping[str, str]) -> list[LaunchNode]:
    """Check the launch arguments, write the run file next to the bag, return the nodes.

    The run file is ``<bag>_params.yaml`` and the sim's report ``<bag>_report.json``; the bag's
    missing parent folders are created owner-only; the nodes come in the node table's start
    order, the sim last.
    """
    spec = spec_from_arguments(values)
    inputs = check_spec(spec)
    bag = Path(values['bag']).resolve()
    private_dir(bag.parent)
    params = Path(f'{bag}_params.yaml')
    write_run_parameters(spec, inputs, params, bag, Path(f'{bag}_report.json'))
    return [LaunchNode(node.name, node.executable, params) for node in graph.nodes(spec.mode)]
