"""Test-session isolation and the two phases of tools/run_tests.sh.

Every run gets its own DDS domain and localhost-only discovery; under ``pytest -n`` (xdist) each
worker takes the next domain, so two workers never hear each other's graph, and the tests that
share an expensive fixture share a worker (``--dist loadgroup``, :func:`_groups`).

Tests that run on the wall clock wait more than they compute, so they take turns on one worker
while the other worker computes: the :data:`WALL_CLOCK` tests are one group, scheduled first.
They judge what the software does with the faults it meets (stalls, kills, late inputs), not how
punctual the machine is. Tests in :data:`SERIAL` judge the timing itself against a threshold
(deadlines, rates, a preflight verdict); they are marked ``serial``, and tools/run_tests.sh runs
them after the others. The :data:`BESIDE` tests (marked ``beside``) only compute:
tools/run_tests.sh runs them through both phases on the CPU time the others leave idle.
Each process holds its domain's lock (:func:`hvroc_ros.run.domain.hold_domain`), so that the
sessions that choose a free domain never take a worker's.
"""

import os
import random

import pytest

# Set before rclpy is imported anywhere, so that child processes inherit them too.
_base = int(os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100))))
_worker = os.environ.get('PYTEST_XDIST_WORKER', '')  # gw0, gw1, ... under pytest -n
if _worker.startswith('gw'):
    os.environ['ROS_DOMAIN_ID'] = str((_base - 1 + int(_worker[2:])) % 100 + 1)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
# rclpy otherwise serialises an int assigned to a float64 field as garbage, without an error.
os.environ.setdefault('ROS_PYTHON_CHECK_FIELDS', '1')

from hvroc_ros.run.domain import hold_domain  # noqa: E402
from test.shared_study import finished_study  # noqa: E402, F401 (a fixture for every module)

# Held for the run: a session that chooses its own domain (test/run/test_domain.py) skips this
# one, which the other tests of this process use without choosing it.
_DOMAIN_LOCK = hold_domain(int(os.environ['ROS_DOMAIN_ID']))

# Node ids (or their prefixes) that judge timing against a threshold: run after the others, with
# nothing beside them but the BESIDE tests, which take only idle CPU time.
SERIAL = (
    'test/run/test_preflight.py',
    'test/replay/test_replay.py::test_replay_re_emits_every_message_in_order_on_the_scaled',
    'test/replay/test_replay.py::test_clock_publishes_the_bag_time',
    'test/replay/test_schedule.py::test_the_real_wait_is_accurate_on_this_machine',
    'test/display/test_node.py::test_display_node_flips_at_60_hz',
    # A pilot's session must be ok, its mouse moved by xdotool at 100 Hz keeping the force fresh.
    'test/display/test_window_pilot.py',
    'test/display/test_window_manager.py',
    'test/trial/test_timing.py',
    'test/run/test_session_e2e.py::test_realtime_session_runs_on_the_wall_clock',
    # A driver's cut must end the session without a kill, which on a loaded machine is not yet
    # assured (README, status): their realtime-priority nodes get the machine to themselves.
    'test/robot/nodes/test_driver_sessions.py',
)
# Node ids (or their prefixes) of tests that only compute (the in-process transport, no DDS, no
# wall-clock wait, no realtime priority) and share no fixture with another phase's tests.
# tools/run_tests.sh runs them in an idle CPU cgroup from the start of the parallel phase until
# they are done: they get a CPU only while no other test's process wants it (not the memory and
# disk they share). What does not fit in the two phases' idle time lengthens the serial phase.
BESIDE = (
    # The shared study, the tests that read it, and the offline pipeline beside it.
    'test/analysis/test_pipeline.py',
    'test/study/test_checkpoint.py',
    'test/io/test_privacy.py::test_a_study_is_private',
    'test/study/test_study_e2e.py::test_study_completes_with_every_output',
    'test/study/test_study_e2e.py::test_the_report_splits_the_gap',
    'test/study/test_block_quality.py::test_a_refused_block_stops_the_study',
    'test/test_node_logic.py',
    'test/cohort/test_cohort.py::test_recorded_blocks_make_a_study_root_of_real_sessions',
    'test/cohort/test_cohort.py::test_power_over_a_tiny_grid_through_the_command_line',
    'test/cohort/test_cohort.py::test_group_finds_a_known_effect_and_no_more_than_alpha',
    # The core's identification against exact theory.
    'test/core/test_isoc.py',
)
# Node ids (or their prefixes) that run on the wall clock and judge the faults they meet: one
# group, on one worker, beside the other worker's tests.
WALL_CLOCK = (
    # Its second session must see the first's graph within the domain probe's few periods.
    'test/run/test_domain.py::test_a_second_session_on_the_same_domain',
    # The realtime stalls (the lockstep one runs anywhere: the sim waits for its recorder).
    'test/run/test_stalls.py::test_a_stalled_recorder_in_realtime',
    'test/run/test_stalls.py::test_a_stalled_participant',
    'test/run/test_stalls.py::test_a_stalled_sim_in_realtime',
    'test/run/test_console.py',
    'test/run/test_kills.py::test_sigkill_of_a_node_ends_the_run_interrupted_with_the_bags_counts',
    'test/run/test_kills.py::test_a_sim_killed_while_its_last_states_wait_for_acknowledgement',
    'test/run/test_kills.py::test_last_states_never_acknowledged_count_as_an_error',
    'test/replay/test_replay.py',
    'test/display/test_node.py',
    'test/robot/nodes/test_bridge_zeroing.py',
    'test/run/test_display_in_session.py',
    'test/ros/test_bad_input.py',
    # The recorder's flush timer and a 1 kHz writer killed after a wall-clock wait.
    'test/io/test_bag.py::test_chunks_reach_the_disk_by_time_and_provisional_metadata_follows',
    'test/io/test_bag.py::test_sigkill_loses_at_most_the_last_second_and_repair_recovers_the_rest',
    # It loads a core on purpose, and its blocks run on the emulated driver's wall clock.
    'test/study/test_block_quality.py::test_a_robot_study_on_a_loaded_machine',
)
WALL_CLOCK_GROUP = 'wall_clock'
# The groups that take minutes, longest first (by their measured durations): the workers take them
# first, so the two finish together (tools/run_tests.sh keeps this order: --no-loadscope-reorder).
# A group is the tests that share a module- or session-scoped fixture of test/ (one per fixture
# parameter), named by that module (with the fixture and its parameter) or that session fixture;
# any other test is a group of its own, named by its node id.
LONGEST_GROUPS = (
    WALL_CLOCK_GROUP,
    'test/study/test_study_e2e.py::test_study_killed_mid_way_resumes_without_loss_or_duplication',
    'test/cohort/test_cohort.py',
    'test/run/test_domain.py::test_two_sessions_without_a_domain_take_one_each',
    'test/test_bad_input_table.py',
    'test/run/test_session_e2e.py',
    'test/run/test_stalls.py::test_a_stalled_recorder_loses_nothing_in_lockstep',
    'test/run/test_inprocess.py::both_transports=robot',
    'test/run/test_session_robot_e2e.py',
    'test/core/test_hvroc.py',
    'test/study/test_study_e2e.py::test_resume_with_a_setting_a_done_step_used_is_refused',
)


def _shared_fixtures(item: pytest.Item) -> list[str]:
    """Name the instances of the module- and session-scoped fixtures of test/ that ``item`` uses
    (pytest's own, such as tmp_path_factory, cost nothing to set up twice)."""
    info = getattr(item, '_fixtureinfo', None)
    if info is None:
        return []
    module = item.nodeid.split('::')[0]
    params = getattr(getattr(item, 'callspec', None), 'params', {})
    names = []
    for name in info.names_closure:
        definitions = info.name2fixturedefs.get(name)
        if not definitions or definitions[-1].scope == 'function':
            continue
        if not definitions[-1].func.__module__.startswith('test.'):
            continue
        if definitions[-1].scope == 'session':
            names.append(name)
        elif name in params:
            # xdist reads the group after the last '@' only if no ']' follows it, so a
            # parameter's group must not end in a bracket (test/test_groups.py).
            names.append(f'{module}::{name}={params[name]}'.replace('[', '(').replace(']', ')'))
        else:
            names.append(module)
    return names


def _groups(items: list[pytest.Item]) -> dict[str, str]:
    """Map each node id to its group: tests that share a fixture instance (transitively) are one
    group, named by a session fixture it holds, else by the first of its modules; any other test
    is alone."""
    parent: dict[str, str] = {}

    def root(key: str) -> str:
        while parent[key] != key:
            key = parent[key]
        return key

    shared = {item.nodeid: _shared_fixtures(item) for item in items}
    for keys in shared.values():
        for key in keys:
            parent.setdefault(key, key)
        for key in keys[1:]:
            parent[root(key)] = root(keys[0])
    members: dict[str, list[str]] = {}
    for key in parent:
        members.setdefault(root(key), []).append(key)
    # Module keys hold '/', session fixture names do not: prefer the latter, then the first.
    name = {top: sorted(keys, key=lambda k: ('/' in k, k))[0] for top, keys in members.items()}
    return {nodeid: name[root(keys[0])] if keys else nodeid for nodeid, keys in shared.items()}


def pytest_itemcollected(item: pytest.Item) -> None:
    """Mark the SERIAL and BESIDE tests (as collected: ``-m`` selects on the marks
    before any reordering)."""
    if item.nodeid.startswith(SERIAL):
        item.add_marker(pytest.mark.serial)
    elif item.nodeid.startswith(BESIDE):
        item.add_marker(pytest.mark.beside)


# The tests ``-m`` deselected (test/test_groups.py checks the phases on the whole collection).
DESELECTED = pytest.StashKey[list[pytest.Item]]()


def pytest_deselected(items: list[pytest.Item]) -> None:
    """Keep the deselected tests in the session's stash (:data:`DESELECTED`)."""
    if items:
        items[0].session.stash.setdefault(DESELECTED, []).extend(items)


@pytest.hookimpl(trylast=True)  # after pytest's own reordering by fixture parameter
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Put each group (:func:`_groups`) on one worker, so that its fixtures are set up once,
    with its tests in a row; the wall-clock group and then the LONGEST_GROUPS first."""
    groups = _groups(items)
    # A group with a wall-clock test goes whole into the wall-clock group (its fixtures once).
    wall = {groups[item.nodeid] for item in items
            if item.nodeid.startswith(WALL_CLOCK) and not item.get_closest_marker('serial')}
    groups = {nodeid: WALL_CLOCK_GROUP if group in wall else group
              for nodeid, group in groups.items()}
    first: dict[str, int] = {}
    for index, item in enumerate(items):
        first.setdefault(groups[item.nodeid], index)
        item.add_marker(pytest.mark.xdist_group(groups[item.nodeid]))
    rank = {group: index for index, group in enumerate(LONGEST_GROUPS)}
    items.sort(key=lambda item: (rank.get(groups[item.nodeid], len(rank)),
                                 first[groups[item.nodeid]]))
