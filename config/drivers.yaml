# Robot driver profiles: how the admittance bridge meets a real driver (hvroc session
# --robot-driver PROFILE). A profile is data; a new driver is a new block. Every key is required
# except wrench_frame (only for input: wrench). Read by hvroc_ros/driver_profiles.py.
#
#   joint_states_topic  sensor_msgs/JointState with the arm's joint positions
#   joint_names         the driver's joint names, in the model's joint order (lbr_A1..lbr_A7)
#   input               what carries the person's force: joint_torques (sensor_msgs/JointState,
#                       effort = external joint torques [Nm]), wrench (geometry_msgs/WrenchStamped
#                       in wrench_frame, a frame of the robot model) or lbr_state
#                       (lbr_fri_idl/LBRState.external_torque; needs lbr_fri_idl installed)
#   input_topic         the topic of that input
#   command_topic       joint position commands, std_msgs/Float64MultiArray (a ros2_control
#                       forward command controller), driver joint order = joint_names
#   period              s, the driver's cycle (the emulator's timer; FRI send period 1..10 ms)

# kroshu/kuka_drivers, kuka_sunrise_fri_driver (startup.launch.py, no namespace):
# config/external_torque_broadcaster_config.yaml is a JointStateBroadcaster mapping effort to
# external_torque with use_local_topics, joints joint_1..joint_7; the shipped position
# controller is joint_trajectory_controller, so add a
# forward_command_controller/ForwardCommandController named forward_position_controller
# (interface position, the same joints); mock mode's roundtrip_time is 5000 us.
kuka_drivers:
  joint_states_topic: /joint_states
  joint_names: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6, joint_7]
  input: joint_torques
  input_topic: /external_torque_broadcaster/joint_states
  command_topic: /forward_position_controller/commands
  period: 0.005

# lbr-stack/lbr_fri_ros2_stack (namespace /lbr): lbr_ros2_control/config/lbr_controllers.yaml
# has force_torque_broadcaster (ForceTorqueSensorBroadcaster, frame_id lbr_link_ee, sensor
# estimated_ft_sensor) and forward_position_controller (JointGroupPositionController);
# lbr_description/ros2_control/lbr_system_config.yaml: estimated_ft_sensor damping 0.2,
# force_*_th 2.0 N, torque_*_th 0.5 Nm, external_torque_cutoff_frequency 10 Hz.
lbr_wrench:
  joint_states_topic: /lbr/joint_states
  joint_names: [lbr_A1, lbr_A2, lbr_A3, lbr_A4, lbr_A5, lbr_A6, lbr_A7]
  input: wrench
  input_topic: /lbr/force_torque_broadcaster/wrench
  wrench_frame: lbr_link_ee
  command_topic: /lbr/forward_position_controller/commands
  period: 0.01

# The same stack without its wrench estimate: LBRState.external_torque (KUKA's model-based
# estimate) on the lbr_state_broadcaster's topic, joint order A1..A7. Untested here: lbr_fri_idl
# is not on PyPI; the bridge imports it only for this profile.
lbr_state:
  joint_states_topic: /lbr/joint_states
  joint_names: [lbr_A1, lbr_A2, lbr_A3, lbr_A4, lbr_A5, lbr_A6, lbr_A7]
  input: lbr_state
  input_topic: /lbr/state
  command_topic: /lbr/forward_position_controller/commands
  period: 0.01
