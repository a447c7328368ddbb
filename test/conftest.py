"""Test-session isolation and the two phases of tools/run_tests.sh.

Every run gets its own DDS domain and localhost-only discovery; under ``pytest -n`` (xdist) each
worker takes the next domain, so two workers never hear each other's graph, and each module's
tests share a worker (``--dist loadgroup``). Tests in
:data:`SERIAL` are marked ``serial``: tools/run_tests.sh runs them alone, after the others ran
on two workers, because they measure the wall clock or pick domains themselves.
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

from test.shared_study import finished_study  # noqa: E402, F401 (a fixture for every module)

# Node ids (or their prefixes) run alone: realtime loops and stalls, timed replays and waits,
# kills whose timing matters, concurrent processes, sessions that pick their own DDS domain.
# (The killed study runs on a worker: it kills whenever its block is recording, and resumes.)
SERIAL = (
    'test/run/test_domain.py',
    'test/run/test_preflight.py',
    'test/run/test_stalls.py',
    'test/run/test_console.py',
    'test/run/test_kills.py',
    'test/replay/',
    'test/display/test_node.py',
    'test/display/test_window_pilot.py',
    'test/display/test_window_manager.py',
    'test/robot_nodes/test_driver_sessions.py',
    'test/robot_nodes/test_bridge_zeroing.py',
    'test/session/test_display_in_session.py',
    'test/session/test_timing.py',
    'test/session/test_session_e2e.py::test_realtime_session_runs_on_the_wall_clock',
    # It compares the two transports' round trips, wall-clock medians: on a loaded worker the
    # in-process one can come out slower than the DDS one.
    'test/run/test_inprocess.py::test_metadata_sidecars_and_session_file_match',
    'test/nodes/test_bad_input.py',
    'test/io/test_bag.py',
    'test/io/test_session_layout.py',
    # It loads both cores on purpose, and its blocks run on the emulated driver's wall clock.
    'test/study/test_block_quality.py::test_a_robot_study_on_a_loaded_machine',
)
# Tests that read the one shared study (test/shared_study.py) go to one worker, so it runs once.
SHARED_STUDY_GROUP = 'shared_study'
# The groups that take minutes, longest first (by their measured durations): the workers take them
# first, so the two finish together (tools/run_tests.sh keeps this order: --no-loadscope-reorder).
LONGEST_GROUPS = (
    SHARED_STUDY_GROUP,
    'test/cohort/test_cohort.py',
    'test/study/test_study_e2e.py',
    'test/core/test_isoc.py',
    'test/session/test_session_e2e.py',
    'test/session/test_session_robot_e2e.py',
    'test/run/test_inprocess.py',
    'test/test_cli.py',
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark the SERIAL tests; put each module's tests on one worker (its module-scoped
    sessions then run once), every reader of the shared study on one worker, and the
    LONGEST_GROUPS first."""
    groups = {}
    for item in items:
        if item.nodeid.startswith(SERIAL):
            item.add_marker(pytest.mark.serial)
        shared = 'finished_study' in getattr(item, 'fixturenames', ())
        groups[item.nodeid] = SHARED_STUDY_GROUP if shared else item.nodeid.split('::')[0]
        item.add_marker(pytest.mark.xdist_group(groups[item.nodeid]))
    rank = {group: index for index, group in enumerate(LONGEST_GROUPS)}
    items.sort(key=lambda item: rank.get(groups[item.nodeid], len(rank)))
