"""`hvroc session --display headless` starts the display node and records its frame flips."""

import subprocess
import sys

import pytest
from mcap_ros2.reader import read_ros2_messages

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_display_flips_are_recorded(tmp_path):
    result = subprocess.run(
        [sys.executable, '-m', 'hvroc_ros.cli', 'session', '--participant', 'P03',
         '--condition', 'human', '--sim-human', '--trials', '4', '--display', 'headless',
         '--out', str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    (mcap,) = tmp_path.glob('sub-P03/ses-01/run-01/*.mcap')
    frames = [
        int(m.ros_msg.frame_id)
        for m in read_ros2_messages(str(mcap))
        if m.channel.topic == '/hvroc/display/flip'
    ]
    assert len(frames) > 10
    assert frames == sorted(frames), 'frame numbers must increase'
