# Parameters of the robot nodes (hvroc_ros.robot.iiwa_sim_node, hvroc_ros.robot.bridge_node):
# the ONE place their defaults live. dt and seed come from the /** block of config/session.yaml
# (the session's values; a run file's /** overrides them as for every node). Each node declares
# these with a ParameterDescriptor (meaning, unit, range) and logs them at startup.
# Write doubles with a decimal point (1.0, not 1).
#
# A real driver instead of iiwa_sim: config/drivers.yaml holds its topics as a profile
# (hvroc session --robot-driver PROFILE); the run file sets the driver keys below from it.

# Shared by both robot nodes (they must agree on the arm, its start pose and the topics). No
# session node declares these names, so this block is harmless if the file is loaded for all.
/**:
  ros__parameters:
    robot: iiwa14                 # iiwa14 | panda (example-robot-data)
    urdf_file: ''                 # iiwa14 only; empty: the shipped urdf/iiwa14.urdf
    start_positions: []           # rad, model joint order; empty: the bent start pose
                                  # (iiwa14: A2 45, A4 -90, A6 45 deg; never the straight q = 0)
    task_direction: [0.0, 1.0, 0.0]  # -, task axis in the robot base frame (horizontal)
    joint_states_topic: /iiwa/joint_states
    command_topic: /iiwa/forward_position_controller/commands
    log_throttle: 1.0             # s, a repeated error is logged at most once per period
    # The arm's force input (the bridge and driver_emulator): joint_states (effort of
    # joint_states_topic, iiwa_sim's convention) | joint_torques | wrench | lbr_state
    # (config/drivers.yaml says which topic and message carries it).
    input_kind: joint_states
    input_topic: ''               # the force input's own topic (every kind but joint_states)
    wrench_frame: ''              # frame of a wrench input, a frame of the model
    driver_joint_names: []        # the driver's joint names in model joint order; empty: the model's
    driver_qos: false             # true: the arm's topics with ros2_control's QoS (reliable, volatile)

/**/iiwa_sim:
  ros__parameters:
    applied_wrench_topic: /iiwa/ee_wrench_applied
    task_frame: world             # frame_id of 1-D wrenches (force.x along the task axis)
    torque_noise_std: 0.0         # Nm, white noise on each external joint torque (0: none)
    min_subscribers: 2            # iiwa_admittance_bridge, recorder
    startup_timeout: 60.0         # s

/**/iiwa_admittance_bridge:
  ros__parameters:
    state_topic: /hvroc/state
    human_wrench_topic: /hvroc/human/wrench
    command_on: joint_states      # joint_states: deterministic lockstep | state: least latency
    sigma_min_threshold: 0.05     # -, = hvroc_ros.robot.wrench.DEFAULT_SIGMA_MIN
    force_dead_band: 0.0          # N, per component (0: unbiased; 2.0 for "feel" only)
    torque_dead_band: 0.0         # Nm, per component (0: unbiased; 0.5 for "feel" only)
    axis_limit: 0.3               # m, largest |s| the flange is sent to
    max_axis_speed: 1.5           # m/s, commanded flange speed along the axis at most (the
                                  # simulated participant's mass stays below 1.3 m/s)
    driver_max_axis_speed: 0.5    # m/s, max_axis_speed facing a driver (input_kind not joint_states):
                                  # at the start pose 1 m/s along the axis needs 1.74 rad/s on
                                  # A1 (limit 1.48 rad/s), and a real driver cuts the connection
                                  # beyond the limit; 0.5 m/s needs 0.87 rad/s, and the
                                  # emulated command smoothing ripples about 30 % above it
    ik_max_iterations: 20         # -, Newton steps per state
    ik_tolerance: 1.0e-10         # m and rad
    min_wrench_subscribers: 2     # mass_damper_sim, recorder
    min_command_subscribers: 2    # iiwa_sim, recorder
    startup_timeout: 60.0         # s
    report_file: ''               # JSON report at shutdown; empty: none
    diagnostics_period: 0.1       # s, the wrench estimate's quality on /diagnostics (0: never)
    # Zeroing facing a driver (docs/real_robot.md, 'Zeroing the force estimate'): hands off for
    # zero_duration before the first state, the rest bias is measured and subtracted. 0 here, for
    # simulation; a lab's parameter file (--params-file) or the study sets it.
    zero_duration: 0.0            # s, 0: no zeroing
    reference_bias: []            # N, flange force of an earlier rest bias (base axes); empty: none
    bias_drift_max: 2.0           # N, a rest bias this far from reference_bias is warned about

# The driver emulator (hvroc session --robot-driver PROFILE --emulate-driver): a driver that
# behaves like a real one, on its own timer. The run file sets the profile's keys (topics,
# input_kind, period) and the subscriber counts.
/**/driver_emulator:
  ros__parameters:
    applied_wrench_topic: /iiwa/ee_wrench_applied
    task_frame: world             # frame_id of 1-D wrenches (force.x along the task axis)
    period: 0.005                 # s, the driver cycle (kuka_drivers' mock round trip: 5 ms)
    command_time_constant: 0.05   # s, first-order smoothing of the position commands (0: none)
    velocity_limit_scale: 1.0     # -, fraction of the model's joint velocity limits whose
                                  # excess cuts the connection (FRI's command guard)
    torque_noise_std: 1.0         # Nm, white noise on each external torque estimate
    torque_bias: []               # Nm per joint, constant (an uncalibrated load); one value: on
                                  # every joint; empty: none
    torque_cutoff_frequency: 10.0 # Hz, first-order low-pass of the external torques (0: none)
    wrench_damping: 0.2           # -, lambda of the damped pseudo-inverse (input_kind wrench)
    force_dead_band: 2.0          # N, per component (input_kind wrench)
    torque_dead_band: 0.5         # Nm, per component (input_kind wrench)
    transport_delay: 0.0          # s, from measurement to publication (whole cycles)
    min_joint_state_subscribers: 2  # iiwa_admittance_bridge, recorder
    min_input_subscribers: 2      # iiwa_admittance_bridge, recorder
    startup_timeout: 60.0         # s
