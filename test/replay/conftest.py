import pytest

from test.replay.bags import write_session_bag


@pytest.fixture(scope='session')
def session_bag(tmp_path_factory):
    return write_session_bag(tmp_path_factory.mktemp('replay') / 'run-01')
