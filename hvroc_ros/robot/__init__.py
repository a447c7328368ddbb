"""Pure robot layer (Pinocchio and numpy, no ROS), so that it runs the same in a node and a test.

``model`` (loading an arm, flange kinematics, the start pose), ``wrench`` (wrench from joint
torques and back), ``tracking`` (task axis, IK, velocity-limited steps, tracking error),
``arm_sim`` (the simulated arm of iiwa_sim) and ``bridge`` (the admittance bridge). The code is
robot-agnostic: any fixed-base arm loaded into a `RobotModel` works the same way.
"""
