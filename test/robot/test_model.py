"""Model set-up of the robot nodes: the arm, its base frame, a start pose that is not singular."""

import numpy as np
import pytest

from hvroc_ros.core.exceptions import DimensionError, ParameterError
from hvroc_ros.robot.model import base_frame, load_robot, start_configuration


def test_start_pose_is_bent_and_singular_poses_are_refused(robot):
    q = start_configuration(robot)
    np.testing.assert_array_equal(q, robot.q_start)
    stretched = np.clip(np.zeros(robot.nq), robot.q_min, robot.q_max)  # panda: A4 <= -0.07
    with pytest.raises(ParameterError, match='singular start pose'):
        start_configuration(robot, stretched)
    with pytest.raises(DimensionError, match='start_positions'):
        start_configuration(robot, [0.1, 0.2])
    with pytest.raises(ParameterError, match='outside the joint limits'):
        start_configuration(robot, robot.q_max + 0.1)


def test_unknown_robot_and_misplaced_urdf_are_refused():
    with pytest.raises(ParameterError, match=r"expected one of .*got 'ur5'"):
        load_robot('ur5')
    with pytest.raises(ParameterError, match='only for iiwa14'):
        load_robot('panda', '/tmp/x.urdf')


def test_the_base_frame_is_the_urdf_root_link(robot):
    assert base_frame(robot) in ('lbr_link_0', 'panda_link0')
