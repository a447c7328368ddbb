"""The test groups of test/conftest.py are the work units pytest-xdist schedules.

A group shares its module- and session-scoped fixtures, so it must reach one worker whole: split,
each part sets the fixtures up again. (A parametrised module fixture's sessions ran twice when
its group's name ended in a bracket, which xdist reads as part of a test's id.)
"""

from collections import Counter

import pytest
from xdist.scheduler.loadgroup import LoadGroupScheduling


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
