"""Pure robot layer (Pinocchio and numpy, no ROS): model loading, wrench estimation, task tracking.

The simulated KUKA LBR iiwa 14 R820 of the study and the admittance bridge call these functions;
the code is robot-agnostic, so any fixed-base arm loaded into a `RobotModel` works the same way.
"""
