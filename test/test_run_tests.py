"""tools/run_tests.sh, the README's test command, stopped as a user stops it: with Ctrl-C.

The compute-only tests run in the background from the start, and a script's background job
ignores SIGINT: the script must end them with itself, and not go on to its next run.
"""

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from test.helpers import child_processes

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
# A beside test that runs for many seconds, and a serial one that runs for few.
BESIDE = 'test/cohort/test_cohort.py::test_power_over_a_tiny_grid_through_the_command_line'
SERIAL = 'test/trial/test_timing.py'


NO_CGROUP = 'run_tests: no idle CPU cgroup could be made'


def idle_cgroup_of(pid: int) -> Path | None:
    """The directory of the run_tests.sh cgroup ``pid`` is in (cgroup v1 cpu or v2), if any."""
    for line in Path(f'/proc/{pid}/cgroup').read_text().splitlines():
        _, controllers, path = line.split(':', 2)
        if 'hvroc-beside-' in path:
            base = '/sys/fs/cgroup/cpu' if 'cpu' in controllers.split(',') else '/sys/fs/cgroup'
            return Path(base + path)
    return None


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def test_ctrl_c_ends_the_run_and_the_tests_beside_it(tmp_path):
    # A nested run of its own, not one of this run's workers (conftest reads these variables).
    env = {k: v for k, v in os.environ.items() if not k.startswith('PYTEST_')}
    output = tmp_path / 'run_tests.log'
    with open(output, 'w') as stream:
        # Its own process group, as a terminal's foreground job: Ctrl-C signals the whole group.
        script = subprocess.Popen(
            ['bash', 'tools/run_tests.sh', '-q', '-p', 'no:cacheprovider', BESIDE, SERIAL],
            cwd=REPO, env=env, stdout=stream, stderr=subprocess.STDOUT, start_new_session=True,
        )
    try:
        beside = None
        deadline = time.monotonic() + 120
        while beside is None and script.poll() is None and time.monotonic() < deadline:
            beside = next((pid for pid, argv in child_processes(script.pid).items()
                           if b'beside' in argv), None)
            time.sleep(0.1)
        assert beside is not None, output.read_text()
        # Without an idle cgroup (not root) the beside tests run in the foreground, after the
        # serial ones; with one, in the background, in their own process group, in that cgroup.
        background = NO_CGROUP not in output.read_text()
        if background:
            group = idle_cgroup_of(beside)
            assert group is not None and (group / 'cpu.idle').read_text().strip() == '1'
        time.sleep(2.0)  # inside the beside run, which lasts far longer
        assert not background or _group_alive(beside), output.read_text()
        os.killpg(script.pid, signal.SIGINT)
        assert script.wait(timeout=60) == 130, output.read_text()
    finally:
        if script.poll() is None:
            os.killpg(script.pid, signal.SIGKILL)
            script.wait()
    text = output.read_text()
    if background:
        deadline = time.monotonic() + 30
        while _group_alive(beside) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _group_alive(beside), text  # the beside run and what it started
        assert not group.exists(), text  # and its cgroup, once empty
    assert 'run_tests: serial phase' not in text and 'run_tests: exits' not in text, text
