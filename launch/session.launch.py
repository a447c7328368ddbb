"""Launch the session graph on a ROS 2 Jazzy install: ``ros2 launch hvroc_ros session.launch.py``.

A thin shell over :func:`hvroc_ros.run.launch.launch_plan`, which checks the arguments, writes
the run file next to the bag and returns the node table's nodes for the mode, the same as
``hvroc session`` starts. When the sim has finished the schedule, the whole launch shuts down
(the recorder finishes the bag on SIGINT).

Examples::

    ros2 launch hvroc_ros session.launch.py bag:=/data/sub-P07/ses-01/run-01 \\
        condition:=low gains:=/data/gains/P07_low.npz subject:=/data/subjects/P07.yaml \\
        robot_driver:=kuka_drivers
    ros2 launch hvroc_ros session.launch.py bag:=/tmp/sim_run sim_human:=true

Discovery range and domain are the environment's (``ROS_AUTOMATIC_DISCOVERY_RANGE``,
``ROS_DOMAIN_ID``); set them before launching.
"""

from launch import LaunchDescription  # noqa: I001 (ruff takes the launch/ folder for launch)
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch_ros.actions import Node

from hvroc_ros.graph import SIM
from hvroc_ros.run.launch import ARGUMENTS, launch_plan


def _graph(context, *args, **kwargs):
    plan = launch_plan({name: context.launch_configurations[name] for name in ARGUMENTS})
    nodes = {
        node.name: Node(
            package='hvroc_ros',
            executable=node.executable,
            name=node.name,
            parameters=[str(node.params_file)],
            output='screen',
        )
        for node in plan
    }
    done = RegisterEventHandler(
        OnProcessExit(
            target_action=nodes[SIM],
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
