"""Driver profiles as data: the shipped ones against the drivers' sources, the graph they make."""

import pytest

from hvroc_ros import graph
from hvroc_ros.driver_profiles import DriverProfileError, load_profile, parse_profile
from hvroc_ros.run.spec import SessionError, SessionSpec, check_spec

# What the drivers' public sources say (read at kroshu/kuka_drivers and
# lbr-stack/lbr_fri_ros2_stack):
# kuka_sunrise_fri_driver/config/external_torque_broadcaster_config.yaml (use_local_topics,
# joints joint_1..7); lbr_ros2_control/config/lbr_controllers.yaml (force_torque_broadcaster
# frame_id lbr_link_ee, forward_position_controller), lbr_state_broadcaster.cpp ("state").
SOURCES = {
    'kuka_drivers': {
        'joint_states_topic': '/joint_states',
        'input_topic': '/external_torque_broadcaster/joint_states',
        'command_topic': '/forward_position_controller/commands',
        'joint_names': tuple(f'joint_{i}' for i in range(1, 8)),
        'input': 'joint_torques',
    },
    'lbr_wrench': {
        'joint_states_topic': '/lbr/joint_states',
        'input_topic': '/lbr/force_torque_broadcaster/wrench',
        'command_topic': '/lbr/forward_position_controller/commands',
        'joint_names': tuple(f'lbr_A{i}' for i in range(1, 8)),
        'input': 'wrench',
        'wrench_frame': 'lbr_link_ee',
    },
    'lbr_state': {
        'joint_states_topic': '/lbr/joint_states',
        'input_topic': '/lbr/state',
        'command_topic': '/lbr/forward_position_controller/commands',
        'input': 'lbr_state',
    },
}


@pytest.mark.parametrize('name', sorted(SOURCES))
def test_shipped_profiles_name_the_drivers_topics(name):
    profile = load_profile(name)
    for key, value in SOURCES[name].items():
        assert getattr(profile, key) == value, (name, key)


def test_a_profile_names_what_is_wrong():
    good = {'joint_states_topic': '/j', 'joint_names': ['a'], 'input': 'wrench',
            'input_topic': '/w', 'command_topic': '/c', 'period': 0.005, 'wrench_frame': 'f'}
    for change, words in (
        ({'input_topic': ''}, 'missing input_topic'),
        ({'input': 'force'}, "input 'force'"),
        ({'wrench_frame': ''}, 'needs wrench_frame'),
        ({'period': 1.0}, 'period'),
        ({'command_topic': 'relative'}, 'command_topic must be an absolute topic'),
    ):
        with pytest.raises(DriverProfileError, match=words):
            parse_profile('x', {**good, **change}, 'drivers.yaml')
    with pytest.raises(DriverProfileError, match="unknown robot driver profile 'nope'"):
        load_profile('nope')


def test_the_emulated_graph_speaks_the_profile_topics():
    profile = load_profile('kuka_drivers')
    mode = graph.mode_from_options(sim_human=True, robot_driver=profile, emulate_driver=True)
    names = [node.name for node in graph.nodes(mode)]
    assert 'driver_emulator' in names and 'iiwa_sim' not in names
    emulator = graph.node('driver_emulator')
    assert [t.name for t in emulator.publishes(mode)] == [
        '/joint_states', '/external_torque_broadcaster/joint_states'
    ]
    assert graph.wait_counts(mode, 'driver_emulator') == {
        '/joint_states': 2, '/external_torque_broadcaster/joint_states': 2
    }
    assert graph.wait_counts(mode, 'iiwa_admittance_bridge')[
        '/forward_position_controller/commands'
    ] == 2  # the emulator and the recorder
    real = graph.mode_from_options(sim_human=False, robot_driver=profile)
    assert 'driver_emulator' not in [node.name for node in graph.nodes(real)]
    assert {t.name for t in graph.external_topics(real)} == {
        '/joint_states', '/external_torque_broadcaster/joint_states',
        '/forward_position_controller/commands',
    }


def test_the_spec_refuses_contradictions(tmp_path):
    def spec(**values):
        return SessionSpec('P01', 'human', tmp_path, **values)

    for values, words in (
        ({'emulate_driver': True, 'lockstep': False}, '--emulate-driver needs --robot-driver'),
        ({'robot_driver': 'kuka_drivers', 'emulate_driver': True}, 'add --realtime'),
        ({'robot_driver': 'kuka_drivers', 'lockstep': False}, 'add --emulate-driver'),
        ({'robot_driver': 'kuka_drivers', 'emulate_driver': True, 'sim_human': False,
          'lockstep': False}, 'needs --sim-human'),
    ):
        with pytest.raises(SessionError, match=words):
            check_spec(spec(**values))
    drivers = tmp_path / 'drivers.yaml'
    drivers.write_text(
        'tool:\n  joint_states_topic: /j\n  joint_names: [a, b, c, d, e, f, g]\n'
        '  input: wrench\n  input_topic: /w\n  wrench_frame: tool0\n  command_topic: /c\n'
        '  period: 0.01\n'
    )
    with pytest.raises(SessionError, match="wrench_frame 'tool0' is not a frame"):
        check_spec(spec(robot_driver='tool', driver_profiles=drivers, sim_human=False,
                        lockstep=False))
