# The person profile: the safety envelope of every --robot-driver session (a person at the
# robot, or the driver emulator standing in for the driver), laid over config/session.yaml's
# simulation caps and under a --params-file. A ROS 2 parameter file, read by
# hvroc_ros/run/run_file.py and checked against the nodes' parameter tables like a lab's file.
#
# These clamps are the package's own, in software, behind KUKA's: they never replace the
# controller's safety configuration (force, Cartesian speed and workspace monitoring), the
# enabling switch and the emergency stop, which must be set to hold the same limits.
#
# ISO/TS 15066:2016, Annex A, Table A.2 (biomechanical limits of the body model): hands and
# fingers, maximum permissible force 140 N in quasi-static contact; in transient contact twice
# that (the table's multiplier 2: 280 N). The handle is in the participant's hand,
# so the force the robot presses into it is quasi-static: with the hand held still, the
# admittance moves the flange until the person's force balances the automation's share f_A.
# f_A is therefore held to half the quasi-static hand limit.
#
# ISO 10218-1:2011, 5.6 (reduced speed control): at most 250 mm/s at the tool centre point in
# manual reduced-speed mode (teach, T1). That figure is for a robot moved by its pendant;
# in hand guiding (5.10.3) the speed is a monitored speed that the risk assessment sets. The
# paper's reach of 0.24 m in the 1 s trial peaks at about 0.45 m/s even as a minimum-jerk
# profile, so a 250 mm/s cap would clamp every reach; the flange is held to the bridge's
# driver speed instead, and a lab that needs 250 mm/s sets it here or in its --params-file
# (and a slower task). A transient contact of the handle with a free hand stays within
# Table A.2's 280 N up to v = F / sqrt(m k) = 280 N / sqrt(0.6 kg * 75 N/mm) = 1.3 m/s
# (ISO/TS 15066 A.3.3, the hand's effective mass and spring constant of Table A.3).
# Write doubles with a decimal point (1.0, not 1).

/**/mass_damper_sim:
  ros__parameters:
    max_automation_force: 70.0    # N, |f_A| at most: half of Table A.2's 140 N for the hand
    max_human_force: 300.0        # N, |f_H| at most: bounds what a faulty force estimate can do
                                  # to the 50 kg mass (6 m/s^2); the simulation's own cap
    max_speed: 0.5                # m/s, the mass never outruns the flange (the bridge's below)
    workspace_limit: 0.3          # m, the bridge's axis_limit

/**/iiwa_admittance_bridge:
  ros__parameters:
    driver_max_axis_speed: 0.5    # m/s, commanded flange speed along the axis facing a driver
    axis_limit: 0.3               # m, largest |s| the flange is sent to
