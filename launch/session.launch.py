"""Launch the session graph on a ROS 2 Jazzy install: ``ros2 launch hvroc_ros session.launch.py``.

One process per node, as ``hvroc session`` starts them. The run's parameters come from
:func:`hvroc_ros.session.runner.write_run_parameters` (the same function the CLI uses), written
next to the bag as ``<bag>_params.yaml``; the shipped config/session.yaml holds every default.
When the sim has finished the schedule, the whole launch shuts down (the recorder finishes the
bag on SIGINT).

Examples::

    ros2 launch hvroc_ros session.launch.py bag:=/data/sub-P07/ses-01/run-01 \\
        condition:=low gains:=/data/gains/P07_low.npz subject:=/data/subjects/P07.yaml
    ros2 launch hvroc_ros session.launch.py bag:=/tmp/sim_run sim_human:=true lockstep:=true

Discovery range and domain are the environment's (``ROS_AUTOMATIC_DISCOVERY_RANGE``,
``ROS_DOMAIN_ID``); set them before launching.
"""

from pathlib import Path  # noqa: I001 (ruff takes the launch/ folder for the launch package)

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch_ros.actions import Node

from hvroc_ros.session.runner import SessionSpec, write_run_parameters

ARGUMENTS = {
    'bag': ('', 'bag directory to create (required; must not exist)'),
    'participant': ('P00', 'pseudonym written into the bag custom_data'),
    'condition': ('human', 'human, high or low'),
    'gains': ('', 'gains file (.npz), required for high / low'),
    'subject': ('', 'subject YAML (default: the paper subject)'),
    'sim_human': ('false', 'start the simulated participant'),
    'lockstep': ('false', 'lockstep (needs sim_human) instead of the wall clock'),
    'trials': ('', 'reaches of the alternating sequence (default: config/session.yaml)'),
    'seed': ('0', 'seed of the simulated participant and plant noise'),
}


def _true(text: str) -> bool:
    return text.strip().lower() in ('1', 'true', 'yes')


def _graph(context, *args, **kwargs):
    value = {name: context.launch_configurations[name] for name in ARGUMENTS}
    if not value['bag']:
        raise RuntimeError('bag:=DIR is required')
    bag = Path(value['bag']).resolve()
    spec = SessionSpec(
        participant=value['participant'],
        condition=value['condition'],
        out=bag.parent,
        gains=Path(value['gains']) if value['gains'] else None,
        subject=Path(value['subject']) if value['subject'] else None,
        sim_human=_true(value['sim_human']),
        lockstep=_true(value['lockstep']),
        trials=int(value['trials']) if value['trials'] else None,
        seed=int(value['seed']),
    )
    params = write_run_parameters(
        spec, Path(f'{bag}_params.yaml'), bag, Path(f'{bag}_report.json')
    )
    names = ['recorder', 'task_scheduler', 'hvroc_automation']
    names += ['sim_human'] if spec.sim_human else []
    nodes = {
        name: Node(
            package='hvroc_ros',
            executable=name,
            name=name,
            parameters=[str(params)],
            output='screen',
        )
        for name in [*names, 'mass_damper_sim']
    }
    done = RegisterEventHandler(
        OnProcessExit(
            target_action=nodes['mass_damper_sim'],
            on_exit=[EmitEvent(event=Shutdown(reason='session finished'))],
        )
    )
    return [*nodes.values(), done]


def generate_launch_description():
    return LaunchDescription(
        [
            *(
                DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in ARGUMENTS.items()
            ),
            OpaqueFunction(function=_graph),
        ]
    )
