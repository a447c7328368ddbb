"""Shared by the robot tests: every arm of `ROBOT_CHOICES`, the same code on each."""

import numpy as np
import pytest

from hvroc_ros.robot.model import ROBOT_CHOICES, load_robot
from hvroc_ros.robot.tracking import horizontal_task_axis

DT = 0.01  # s
SWEEP = np.round(np.linspace(-0.2, 0.2, 41), 12)  # m, in 1 cm steps
FORCE_TOL = 1e-9  # N
POSE_TOL = 1e-9  # m, rad (the IK converges to 1e-10)


@pytest.fixture(scope='module', params=ROBOT_CHOICES)
def robot(request):
    """Each arm in turn (a module's own ``robot`` fixture overrides this one)."""
    return load_robot(request.param)


@pytest.fixture
def axis(robot):
    return horizontal_task_axis(robot, robot.create_data())


def reach(n: int = 101, start: float = -0.12, distance: float = 0.24) -> np.ndarray:
    """A minimum-jerk reach of ``distance`` m sampled at n points (1 s at 100 Hz for 101)."""
    tau = np.linspace(0.0, 1.0, n)
    return start + distance * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
