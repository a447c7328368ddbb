# Thresholds of `hvroc preflight` (hvroc_ros.run.preflight): the ONE place their defaults live. A
# lab's parameter file overrides them (`hvroc preflight --params-file FILE`, a `preflight:` or
# `/**/preflight:` block); each is checked against its range in hvroc_ros.run.preflight.PARAMETERS
# before anything starts. Write doubles with a decimal point (1.0, not 1).
/**/preflight:
  ros__parameters:
    measure_duration: 3.0         # s, the driver's topics and the rest bias are measured this long
    driver_timeout: 15.0          # s, longest wait for the driver's first messages
    rate_tolerance: 0.1           # -, a topic's rate (and the display's) within +-10 % of the profile's
    # -, p99 of |period - profile period|, as a fraction of the period: loose enough for the
    # emulator, a Python timer on a shared machine; a lab with a hard-realtime driver tightens it
    jitter_p99_max: 2.0
    force_bias_max: 10.0          # N, |rest bias| at the flange (before zeroing)
    force_noise_max: 5.0          # N, |standard deviation| of the flange force at rest
    start_pose_max: 0.05          # rad, largest joint distance to the bridge's start pose
    display_duration: 2.0         # s, the display is watched this long once open
    display_timeout: 15.0         # s, longest wait for the display to open
    disk_margin: 2.0              # -, free space must exceed this times the planned study's bags
    loop_baseline_max: 3.0        # s, a plain Python loop of 10M additions at most
    min_cpus: 2                   # -, CPUs this process may run on, at least
