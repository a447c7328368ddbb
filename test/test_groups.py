"""The test groups of test/conftest.py are the work units pytest-xdist schedules.

A group shares its module- and session-scoped fixtures, so it must reach one worker whole: split,
each part sets the fixtures up again. (A parametrised module fixture's sessions ran twice when
its group's name ended in a bracket, which xdist reads as part of a test's id.)
"""

from collections import Counter

import pytest
from xdist.scheduler.loadgroup import LoadGroupScheduling

from test.conftest import BESIDE, DESELECTED, WALL_CLOCK, _groups


def _group(item: pytest.Item) -> str:
    (mark,) = item.iter_markers('xdist_group')
    return mark.args[0]


def test_every_shared_group_is_scheduled_whole(request):
    """Over the tests of this run: under tools/run_tests.sh, every test of its phase.

    A test that shares no fixture is a group of its own, whatever xdist makes of its name.
    """
    members = Counter(_group(item) for item in request.session.items)
    # xdist's own rule for the scope of 'nodeid@group' (it does not use its instance).
    split = LoadGroupScheduling._split_scope
    for item in request.session.items:
        if members[_group(item)] > 1:
            assert split(None, f'{item.nodeid}@{_group(item)}') == _group(item), item.nodeid


def test_the_tests_beside_the_phases_only_compute_and_share_no_fixture(request):
    """Over every test collected in this run, whatever ``-m`` selected.

    A beside test runs on the CPU time the others leave, and may wait for it for many seconds
    at a time: one that needs DDS or the wall clock could time out or judge the wait, and one
    that shares a fixture with a test of another phase would set it up twice. A prefix that
    names no test (a renamed test) would silently move nothing.
    """
    collected = [*request.session.items, *request.session.stash.get(DESELECTED, [])]
    groups = _groups(collected)
    members: dict[str, list[pytest.Item]] = {}
    for item in collected:
        members.setdefault(groups[item.nodeid], []).append(item)
    modules = {item.nodeid.split('::')[0] for item in collected}
    for prefix in BESIDE:
        if prefix.split('::')[0] in modules:
            assert any(item.nodeid.startswith(prefix) for item in collected), prefix
    for item in collected:
        if item.get_closest_marker('beside'):
            assert item.get_closest_marker('ros') is None, item.nodeid
            assert not item.get_closest_marker('serial'), item.nodeid
            assert not item.nodeid.startswith(WALL_CLOCK), item.nodeid
            assert all(other.get_closest_marker('beside')
                       for other in members[groups[item.nodeid]]), item.nodeid
