"""Message classes are found from the type names bags and the graph use."""

import pytest
from sensor_msgs.msg import JointState

from hvroc_ros.ros.messages import MessageTypeError, message_class


def test_message_types_are_imported_from_their_bag_names():
    assert message_class('sensor_msgs/msg/JointState') is JointState
    with pytest.raises(MessageTypeError, match=r'no module hvroc_nonexistent_msgs\.msg'):
        message_class('hvroc_nonexistent_msgs/msg/Thing')
    with pytest.raises(MessageTypeError, match=r'has no message class JointStates'):
        message_class('sensor_msgs/msg/JointStates')
    with pytest.raises(MessageTypeError, match=r'must look like pkg/msg/Type'):
        message_class('sensor_msgs/JointState')
