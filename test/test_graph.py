"""The node table: derived counts, modes, the foreign-endpoint check, and `hvroc graph`."""

import ast
import importlib
import itertools
import json
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from hvroc_ros import contract, graph
from hvroc_ros.driver_profiles import load_profile

ROOT = Path(__file__).resolve().parents[1]
MODES = [
    graph.Mode(sim_human=True, robot='sim', display=None),
    graph.Mode(sim_human=True, robot='sim', display='headless'),
    graph.Mode(sim_human=True, robot='none', display=None),
    graph.Mode(sim_human=True, robot='none', display='windowed'),
    graph.Mode(sim_human=False, robot='none', display=None),
    graph.Mode(sim_human=False, robot='driver', display='fullscreen'),
    graph.Mode(sim_human=False, robot='none', display='windowed', pilot_input='mouse'),
]


def names(mode):
    return [node.name for node in graph.nodes(mode)]


def test_each_mode_starts_its_nodes_recorder_first_sim_last():
    assert names(MODES[0]) == [
        'recorder', 'task_scheduler', 'hvroc_automation', 'sim_human', 'iiwa_sim',
        'iiwa_admittance_bridge', 'mass_damper_sim',
    ]
    assert names(MODES[3]) == [
        'recorder', 'task_scheduler', 'hvroc_automation', 'sim_human', 'display',
        'mass_damper_sim',
    ]
    assert names(MODES[4]) == ['recorder', 'task_scheduler', 'hvroc_automation', 'mass_damper_sim']
    assert 'iiwa_sim' not in names(MODES[5]) and 'iiwa_admittance_bridge' in names(MODES[5])
    for mode in MODES:
        assert graph.stop_order(mode)[-1] == 'recorder'
        assert graph.stop_groups(mode)[-1] == ('recorder',)
        assert graph.SIM not in graph.stop_order(mode)
    # Those that only answer the sim or announce trials stop together; the bridge before the arm.
    robot = MODES[0]
    assert graph.stop_groups(robot) == [
        ('task_scheduler', 'hvroc_automation', 'sim_human'), ('iiwa_admittance_bridge',),
        ('iiwa_sim',), ('recorder',),
    ]


# The counts the session config held by hand before they were derived (config/session.yaml and
# config/robot.yaml of the previous release): who waits for how many subscribers.
HAND_COUNTED = {
    (True, 'sim'): {
        ('mass_damper_sim', '/hvroc/state'): 5, ('sim_human', '/iiwa/ee_wrench_applied'): 2,
        ('hvroc_automation', '/hvroc/automation/wrench'): 2,
        ('task_scheduler', '/hvroc/task/events'): 4, ('iiwa_sim', '/iiwa/joint_states'): 2,
        ('iiwa_admittance_bridge', '/hvroc/human/wrench'): 2,
        ('iiwa_admittance_bridge', '/iiwa/forward_position_controller/commands'): 2,
    },
    (True, 'none'): {
        ('mass_damper_sim', '/hvroc/state'): 4, ('sim_human', '/hvroc/human/wrench'): 2,
        ('hvroc_automation', '/hvroc/automation/wrench'): 2,
        ('task_scheduler', '/hvroc/task/events'): 4,
    },
    (False, 'none'): {
        ('mass_damper_sim', '/hvroc/state'): 3,
        ('hvroc_automation', '/hvroc/automation/wrench'): 2,
        ('task_scheduler', '/hvroc/task/events'): 3,
    },
}


@pytest.mark.parametrize('key', HAND_COUNTED)
@pytest.mark.parametrize('display', [None, 'headless'])
def test_derived_counts_equal_the_former_hand_counts(key, display):
    mode = graph.Mode(sim_human=key[0], robot=key[1], display=display)
    # A display is waited for (on the state and the events it subscribes) only where a person
    # is at the screen, to start the block from its instructions: no simulated participant.
    person_display = {('mass_damper_sim', contract.STATE.name),
                      ('task_scheduler', contract.EVENTS.name)}
    for (node, topic), count in HAND_COUNTED[key].items():
        waited = display is not None and not key[0] and (node, topic) in person_display
        assert graph.wait_counts(mode, node)[topic] == count + waited, (node, topic)


def test_contradictory_options_are_refused():
    driver = load_profile('kuka_drivers')
    with pytest.raises(graph.GraphError, match='--no-robot contradicts --robot-driver'):
        graph.mode_from_options(sim_human=False, no_robot=True, robot_driver=driver)
    with pytest.raises(graph.GraphError, match='drop --sim-human or --robot-driver'):
        graph.mode_from_options(sim_human=True, robot_driver=driver)
    with pytest.raises(graph.GraphError, match='--emulate-driver needs --robot-driver'):
        graph.mode_from_options(sim_human=True, emulate_driver=True)
    with pytest.raises(graph.GraphError, match='display'):
        graph.mode_from_options(sim_human=True, display='3d')
    # Without the simulated participant --no-robot changes nothing: there is no simulated arm.
    assert graph.mode_from_options(sim_human=False, no_robot=True).robot == 'none'


@pytest.mark.parametrize('mode', MODES)
def test_the_run_file_names_its_mode(mode):
    back = graph.mode_from_nodes(names(mode))
    assert (back.sim_human, back.robot, back.display is None) == (
        mode.sim_human, mode.robot, mode.display is None
    )


def test_every_executable_is_a_console_script_with_a_main():
    scripts = dict(
        re.findall(r"'(\w+) = ([\w.]+):main'", (ROOT / 'setup.py').read_text())
    )
    for node in graph.NODES:
        assert scripts[node.executable] == node.module
        assert callable(importlib.import_module(node.module).main)


def own_graph(mode):
    return {
        topic: (list(pubs.elements()), list(subs.elements()))
        for topic, (pubs, subs) in graph.endpoints(mode).items()
    }


@pytest.mark.parametrize('mode', MODES)
def test_the_own_graph_is_not_foreign_and_a_second_session_is(mode):
    observed = own_graph(mode)
    assert graph.foreign_endpoints(mode, observed) == []
    doubled = {t: (p * 2, s * 2) for t, (p, s) in observed.items()}
    problems = graph.foreign_endpoints(mode, doubled)
    external = {t.name for t in graph.external_topics(mode)}
    expected = sum(
        len(p) + len(s) for t, (p, s) in observed.items() if t not in external
    )
    assert len(problems) == expected
    state = "/hvroc/state: 1 foreign node 'mass_damper_sim' publishes it (this session has 1)"
    assert state in problems
    # Before the session starts, every endpoint on a contract topic is foreign.
    assert len(graph.foreign_endpoints(mode, observed, ours=())) == expected


@pytest.mark.parametrize('mode', MODES)
def test_the_sim_waits_for_every_subscription_of_the_chain_but_not_the_display(mode):
    observed = own_graph(mode)
    assert graph.missing_subscriptions(mode, observed) == []
    assert graph.missing_subscriptions(mode, {}) == []  # nodes not there yet are not checked
    publishers_only = {t: (p, []) for t, (p, _) in observed.items()}
    waited = {spec.name for spec in graph.nodes(mode) if spec.waited_for(mode)}
    publishing = {name for p, _ in observed.values() for name in p}
    assert len(graph.missing_subscriptions(mode, publishers_only)) == sum(
        1 for _, subs in observed.values() for name in subs
        if name in waited and name in publishing
    )
    no_publishers = {t: ([], s) for t, (_, s) in observed.items()}
    assert graph.missing_subscriptions(mode, no_publishers) == []
    if mode.display:
        without_display = {
            t: ([n for n in p if n != 'display'], [n for n in s if n != 'display'])
            for t, (p, s) in observed.items()
        }
        assert graph.missing_subscriptions(mode, without_display) == []


def test_a_pilot_display_publishes_the_force_and_the_sim_waits_for_it():
    pilot = graph.Mode(sim_human=False, robot='none', display='windowed', pilot_input='mouse')
    plain = graph.Mode(sim_human=False, robot='none', display='windowed')
    display = graph.node('display')
    assert display.publishes(pilot)[0] == contract.HUMAN_WRENCH
    assert contract.HUMAN_WRENCH not in display.publishes(plain)
    # With a person at the screen the sim waits for the display (its key press starts the
    # block), whether or not the display carries the person's force.
    alone = graph.Mode(sim_human=False, robot='none')
    assert graph.wait_counts(pilot, graph.SIM)[contract.STATE.name] == (
        graph.wait_counts(plain, graph.SIM)[contract.STATE.name]
    ) == graph.wait_counts(alone, graph.SIM)[contract.STATE.name] + 1
    assert graph.describe(pilot)['mode']['pilot_input'] == 'mouse'


@pytest.mark.parametrize('options, names', [
    ({'sim_human': True, 'pilot_input': 'mouse', 'display': 'windowed'}, '--sim-human'),
    ({'sim_human': False, 'robot_driver': load_profile('kuka_drivers'), 'pilot_input': 'mouse',
      'display': 'windowed'}, '--robot-driver'),
    ({'sim_human': False, 'pilot_input': 'mouse', 'display': 'headless'}, '--display windowed'),
    ({'sim_human': False, 'pilot_input': 'pen', 'display': 'windowed'}, 'input'),
])
def test_contradictory_pilot_options_name_the_option(options, names):
    with pytest.raises(graph.GraphError, match=names):
        graph.mode_from_options(**options)


def test_the_last_link_of_the_robot_chain_is_missing_until_it_subscribes():
    mode = graph.Mode(sim_human=True, robot='sim')
    observed = own_graph(mode)
    publishers, subscribers = observed['/iiwa/ee_wrench_applied']
    assert subscribers == ['recorder', 'iiwa_sim']
    observed['/iiwa/ee_wrench_applied'] = (publishers, ['recorder', '_NODE_NAME_UNKNOWN_'])
    assert graph.missing_subscriptions(mode, observed) == [
        '/iiwa/ee_wrench_applied: iiwa_sim has not subscribed yet'
    ]


def test_external_endpoints_observers_and_other_topics_are_not_foreign():
    person = graph.Mode(sim_human=False, robot='none')
    observed = {
        '/hvroc/human/wrench': (['some_driver_bridge'], ['recorder', 'mass_damper_sim']),
        '/hvroc/state': (['mass_damper_sim'], ['recorder', '_ros2cli_4242', 'task_scheduler',
                                               'hvroc_automation']),
        '/chatter': (['talker'], ['listener']),
    }
    assert graph.foreign_endpoints(person, observed) == []
    simulated = graph.Mode(sim_human=True, robot='none')
    assert graph.foreign_endpoints(simulated, observed) == [
        "/hvroc/human/wrench: 1 foreign node 'some_driver_bridge' publishes it "
        '(this session has 0)'
    ]


def test_every_contract_topic_a_node_uses_is_in_the_contract():
    for mode, node in itertools.product(MODES, graph.NODES):
        if node.runs_in(mode):
            for topic in (*node.publishes(mode), *node.subscribes(mode)):
                assert contract.TOPICS[topic.name] == topic


def hvroc(*argv):
    return subprocess.run(
        [sys.executable, '-m', 'hvroc_ros.cli', *argv], capture_output=True, text=True,
        cwd=ROOT, check=False,
    )


def test_hvroc_graph_json_lists_nodes_and_edges():
    done = hvroc('graph', '--sim-human', '--display', 'headless', '--json')
    assert done.returncode == 0, done.stderr
    described = json.loads(done.stdout)
    by_name = {node['name']: node for node in described['nodes']}
    assert list(by_name) == names(MODES[1])
    assert by_name['display']['executable'] == 'hvroc_display'
    assert by_name['sim_human']['publishes'] == ['/iiwa/ee_wrench_applied', '/hvroc/task/events']
    assert set(by_name['mass_damper_sim']['subscribes']) == {
        '/hvroc/human/wrench', '/hvroc/automation/wrench', '/hvroc/task/events',
        '/hvroc/session/progress',
    }
    edges = Counter(t for node in described['nodes'] for t in node['publishes'])
    assert edges['/hvroc/human/wrench'] == 1  # only the bridge: sim_human pushes the arm
    text = hvroc('graph', '--no-robot', '--sim-human')
    assert text.returncode == 0 and 'iiwa' not in text.stdout
    assert 'sim_human (sim_human)\n  publishes  /hvroc/human/wrench' in text.stdout


@pytest.mark.parametrize(
    'argv, words',
    [
        (['--no-robot', '--robot-driver', 'kuka_drivers'],
         '--no-robot contradicts --robot-driver'),
        (['--sim-human', '--robot-driver', 'kuka_drivers'], 'drop --sim-human or --robot-driver'),
        (['--robot-driver', 'kuka'], "unknown robot driver profile 'kuka'"),
        (['--display', 'holo'], '--display'),
    ],
)
def test_hvroc_graph_refuses_contradictions_in_one_line(argv, words):
    done = hvroc('graph', *argv)
    assert done.returncode == 2 and done.stdout == ''
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], done.stderr


def test_the_launch_file_is_a_thin_shell_over_the_plan():
    tree = ast.parse((ROOT / 'launch' / 'session.launch.py').read_text())
    imported = {
        alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
        for alias in node.names if node.module and node.module.startswith('hvroc_ros')
    }
    assert imported == {'launch_plan', 'ARGUMENTS', 'SIM'}
    literals = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)}
    assert not literals & {node.name for node in graph.NODES} - {'display'}
