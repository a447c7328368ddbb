# The person profile: the safety envelope of every --robot-driver session (a person at the
# robot, or the driver emulator standing in for the driver) instead of config/session.yaml's
# simulation caps. A ROS 2 parameter file, laid over the shipped defaults and under a lab's
# --params-file (hvroc_ros/run/run_file.py), checked against the nodes' parameter ranges like one.
#
# These clamps are the package's own, in software. They never replace KUKA's: the controller's
# safety configuration (force, Cartesian speed and workspace monitoring), the enabling switch and
# the emergency stop must be set to hold the same limits.
#
# Force. ISO/TS 15066:2016, Annex A, Table A.2 (biomechanical limits of the body model): hands
# and fingers, maximum permissible force 140 N in quasi-static contact, twice that in transient
# contact (the table's multiplier 2: 280 N). The handle is in the participant's hand, so what
# the robot presses into it is quasi-static: with the hand held still, the admittance moves the
# flange until the person's force balances the automation's share f_A. f_A is held 40 N under
# the quasi-static hand limit, above what the study's synthesised automation asks for its
# simulated participant, so that the clamp guards against a fault and does not shape the help.
#
# Speed. ISO 10218-1:2011, 5.6 (reduced speed control): at most 250 mm/s at the tool centre
# point in manual reduced-speed mode (T1, the robot moved from its pendant). Hand guiding
# (5.10.3) runs at a monitored speed that the risk assessment sets, and the paper's reach of
# 0.24 m in its 1 s trial peaks at 0.45 m/s even as a minimum-jerk profile: a 250 mm/s cap would
# clamp every reach. The flange is held to the bridge's speed facing a driver, which a driver's
# joint velocity limits set; a lab that needs 250 mm/s sets it in its --params-file (with a
# slower task). The mass, which the flange follows at most at that speed, is held below the
# speed at which a transient contact of the handle with a free hand stays within Table A.2's
# 280 N: v = F / sqrt(m k) = 280 N / sqrt(0.6 kg * 75 N/mm) = 1.3 m/s (ISO/TS 15066, Annex A,
# its transient-contact relation with the body model's effective mass and spring constant of
# the hand).
# Write doubles with a decimal point (1.0, not 1).

/**/mass_damper_sim:
  ros__parameters:
    max_automation_force: 100.0   # N, |f_A| at most: under Table A.2's 140 N for the hand
    max_human_force: 300.0        # N, |f_H| at most (the simulation's cap): bounds what a faulty
                                  # force estimate can do to the 50 kg mass, 6 m/s^2
    max_speed: 1.0                # m/s, the mass: under the 1.3 m/s of a transient hand contact
    workspace_limit: 0.3          # m, |p| at most: the bridge's axis_limit

/**/hvroc_automation:
  ros__parameters:
    # N, the automation's own saturation of u_A. u_A enters the force filter, whose steady state
    # is f_A = u_A tau2 / dt (tau2 0.04 s, dt 0.01 s), and |f_A| never exceeds that bound: so
    # the automation bounds its own command to the envelope's 100 N, and the envelope's clamp,
    # which marks the trial invalid, stays a guard against a fault.
    force_limit: 25.0

/**/iiwa_admittance_bridge:
  ros__parameters:
    driver_max_axis_speed: 0.5    # m/s, commanded flange speed along the axis facing a driver
    axis_limit: 0.3               # m, largest |s| the flange is sent to
