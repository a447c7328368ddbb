# Parameters of the live session graph (one block per node of hvroc_ros.graph.NODES): the ONE place their defaults live.
# Each node declares these with a ParameterDescriptor (meaning, unit, range) and logs them at
# startup; `hvroc session` writes a run file with the per-run values (subject, gains, seed, mode,
# bag path) that is loaded after this one. Write doubles with a decimal point (1.0, not 1).
/**:
  ros__parameters:
    dt: 0.01                      # s, sample time of plant and task (must equal the subject's)
    seed: 0                       # -, seed of the simulated participant's and the sim's noise
    condition: human              # human | high | low
    initial_position: -0.12       # m, where the mass and the first trial start
    graph_nodes: []               # the session's nodes (run file); an endpoint beyond them stops a node at start
    rt_prio: 50                   # -, SCHED_FIFO priority where the system allows it, for the realtime sim and, facing a driver, the bridge and the emulator; 0: normal

/**/mass_damper_sim:
  ros__parameters:
    mass: 50.0                    # kg, simulated mass m (paper: 50 kg)
    damping: 75.0                 # kg/s, viscous damping d (paper: 75 kg/s)
    tau2: 0.04                    # s, force filter of the automation share f_A (seed: tau2)
    noise_p: 0.0                  # m, sigma_1 per step; set from the subject in --sim-human runs
    noise_v: 0.0                  # m/s, sigma_2 per step; idem
    reset_at_trial_start: false   # true in --sim-human runs: each reach starts at rest
    lockstep: false               # false: wall clock at dt with zero-order hold (a person)
    lockstep_inputs: [human, automation]
    lockstep_followers: [task_scheduler, recorder]
    follower_window: 20           # steps, lockstep lead over a follower (< announce_lead / dt)
    human_wrench_topic: /hvroc/human/wrench
    input_timeout: 0.1            # s, realtime: older input = stale = 0 N
    lockstep_timeout: 2.0         # s, lockstep: longest wait for an answer, then 0 N
    startup_timeout: 60.0         # s
    ack_timeout: 10.0             # s, at the end: longest wait for the last states to be taken
    min_subscribers: 4            # subscribers of /hvroc/state; a session's run file counts them from the node table
    report_file: ''               # JSON run report; empty: none
    status_file: ''               # JSON live status for the operator console, every 0.5 s; empty: none
    # Safety envelope (hvroc_ros.sim.safety): clamps and logs, never disconnects. The paper's
    # simulated participant pushes up to about 250 N on the 50 kg mass, so 300 N, not less.
    max_human_force: 300.0        # N, largest |f_H| on the mass
    max_automation_force: 2000.0  # N, largest |f_A| on the mass (hvroc_automation's force_limit of 500 N on u_A gives at most 2000 N; lower it for a person)
    max_speed: 1.5                # m/s, no force pushes the mass faster (the bridge's max_axis_speed)
    workspace_limit: 0.3          # m, no force pushes the mass beyond |p| (the bridge's axis_limit)
    watchdog_ramp: 0.1            # s, realtime: a stale or non-finite input fades to 0 N over this
    safety_log_throttle: 1.0      # s, a repeated safety message is logged at most once per period
    # Per-trial data quality, realtime: a trial is marked invalid when more than this share of
    # its ticks start a period or more late, or when two ticks lie further apart than the gap.
    deadline_miss_budget: 0.02    # -, share of a trial's ticks
    deadline_gap_max: 0.05        # s

/**/sim_human:
  ros__parameters:
    subject_file: ''              # empty: config/subject_paper.yaml
    subject_model: ''             # the run file's copy of the model (empty: read subject_file)
    wrench_topic: /hvroc/human/wrench
    reset_at_trial_start: true    # relax the muscle filter for each trial's first sample
    min_subscribers: 2            # subscribers of the output (run file: from the node table)
    startup_timeout: 60.0         # s

/**/hvroc_automation:
  ros__parameters:
    subject_file: ''              # empty: config/subject_paper.yaml
    subject_model: ''             # the run file's copy of the model (empty: read subject_file)
    gains_file: ''                # empty: zero output (condition human)
    force_limit: 500.0            # N, saturation of u_A (u_A enters f_A; steady f_A = u_A tau2/dt)
    min_subscribers: 2            # subscribers of the output (run file: from the node table)
    startup_timeout: 60.0         # s

/**/task_scheduler:
  ros__parameters:
    sequence_mode: alternate      # alternate (-0.12 <-> +0.12) | paper (75, 17 analysed) | explicit
    sequence: [0.12, -0.12]       # m, world targets of sequence_mode explicit
    trials: 150                   # -, reaches in mode alternate (75 analysed)
    paper_seed: 0                 # -, fixed order of mode paper
    trial_samples: 100            # -, N of the subject model
    start_delay: 1.0              # s, first state -> first trial start
    hold_time: 0.5                # s, a trial's last sample -> next start
    announce_lead: 0.5            # s, announcement (block starts falling) -> start
    progress_every: 5             # states between progress reports to a lockstep sim
    analysed_start: -0.12         # m
    analysed_target: 0.12         # m
    min_subscribers: 4            # subscribers of the events (run file: from the node table)
    startup_timeout: 60.0         # s
    top_up_fraction: 0.2          # -, at most this share of the planned analysed reaches is appended for invalid ones
    min_valid_fraction: 0.8       # -, a block with fewer valid analysed reaches than this share of the planned is refused

/**/recorder:
  ros__parameters:
    bag_path: ''                  # bag directory to create; must be set
    extra_topics: [/rosout, /diagnostics, /hvroc/display/flip]
    custom_data: ''               # key=value;key=value (rosbag2 custom_data)
    flush_interval: 0.5           # s
    fsync: true
    compression: zstd             # zstd | lz4 | none
    discovery_period: 0.5         # s
    progress_every: 5             # states between progress reports to a lockstep sim
    status_file: ''               # JSON live status (messages, bytes) for the operator console; empty: none

/**/display:
  ros__parameters:
    width_px: 1280                # px
    height_px: 720                # px
    span_m: 0.36                  # m, world width shown across the screen (targets at +-0.12)
    fall_time_s: 2.0              # s, a block is visible this long before it is due
    linger_s: 0.5                 # s, a landed block stays this long on the axis
    block_width_m: 0.03           # m
    rate_hz: 60.0                 # Hz, frame rate
    mode: headless                # headless | windowed | fullscreen
    vsync: false                  # wait for the vertical blank on flip (windowed/fullscreen)
    png_dir: ''                   # directory for PNG frame dumps; empty: none
    png_every: 0                  # frames, dump every k-th frame; 0: none
    report_file: ''               # JSON flip-timing report written when it stops; empty: none
    instructions_file: ''         # the block's instructions before it starts; empty: config/instructions.yaml
    start_on_key: false           # a person at the screen: the block starts when a key is pressed on its instructions
    pilot_input: none             # none | mouse | gamepad | keyboard: the pilot's force (hvroc_ros/display/pilot_input.py)
    mouse_stiffness: 1000.0       # N/m, mouse: F = k (x_pointer - p) - b v
    mouse_damping: 200.0          # N s/m, b (with the plant's 75 kg/s: damping ratio 0.62 at k = 1000 N/m, 50 kg)
    gamepad_force: 80.0           # N, at full deflection of the first axis
    gamepad_deadzone: 0.05        # -, |axis| below this is 0 N
    key_force: 60.0               # N, with an arrow key held
    key_ramp_s: 0.3               # s, 0 to key_force (and back on release)
