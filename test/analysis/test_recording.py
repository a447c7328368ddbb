"""Reading a session bag back: a bag read again unchanged is not decoded twice.

A study reads its human-only block's bag for the run's summary and then to identify the
participant, who waits for both; the second read must still see any change to the bag.
"""

import shutil

from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from hvroc_ros import contract
from hvroc_ros.analysis.recording import load_recording
from hvroc_ros.io.bag import BagWriter

T0 = 1_700_000_000_000_000_000  # ns
PERIOD_NS = 10_000_000


def write_states(path, positions):
    with BagWriter(path, fsync=False) as writer:
        writer.add_connection(contract.STATE.name, 'sensor_msgs/msg/JointState')
        for i, position in enumerate(positions):
            msg = JointState(name=['x'], position=[position], velocity=[0.0], effort=[0.0])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(T0 + i * PERIOD_NS, 10**9)
            writer.write(contract.STATE.name, T0 + i * PERIOD_NS, serialize_message(msg))


def positions(recording):
    return [recording.states[stamp][0] for stamp in sorted(recording.states)]


def test_an_unchanged_bag_is_decoded_once_and_a_changed_one_again(tmp_path):
    bag, other = tmp_path / 'run-01', tmp_path / 'run-02'
    write_states(bag, [0.1, 0.2])
    write_states(other, [0.7])
    first = load_recording(bag)
    assert positions(first) == [0.1, 0.2]
    assert load_recording(bag) is first
    # Another bag read in between takes its place.
    assert positions(load_recording(other)) == [0.7]
    assert load_recording(bag) is not first and positions(load_recording(bag)) == [0.1, 0.2]
    # The same path written again with other values is read anew.
    shutil.rmtree(bag)
    write_states(bag, [0.3, 0.4, 0.5])
    assert positions(load_recording(bag)) == [0.3, 0.4, 0.5]
