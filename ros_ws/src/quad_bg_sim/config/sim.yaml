# Parameter defaults of the simulator node `sim` (quad_bg_sim/nodes/sim_node.py), in the ROS 2
# parameter-file layout, so the same file also works as `--ros-args --params-file sim.yaml`.
# The node reads this file for its defaults; `-p name:=value` overrides one. Every parameter is
# described (with its range) in the node's ParameterDescriptor and listed by `sim --help`.
# Marked (run time): `ros2 param set /sim NAME VALUE` changes it while the node runs; the
# others are read-only (fixed at start-up).
sim:
  ros__parameters:
    # Model id: leg, biped_single, biped, quad, quad3d or quad3d_held (docs/model.md).
    model: quad
    # Parameter tables replacing the model's own (['table.yaml', ...]); [] = the model's.
    params_files: []
    # Single parameter values, NAME=VALUE (['mu_f=0.5', ...]); [] = none.
    parameter_overrides: []
    # rad, joint order ([0.1, ...]); replaces initial_gait's pose; [] = initial_gait's.
    initial_angles: []
    # Integrator (a key of quad_bg_sim.bondgraph.integrate.METHODS).
    method: ros2
    # s. The offline runner's step, so a lockstep run reproduces it exactly.
    physics_step: 0.001
    # Hz of joint_states, odom, clock, foot_contacts, motor_power and energy; the period must be a
    # whole number of physics steps. 500 Hz = the offline runner's 2 ms control period.
    publish_rate: 500.0
    # (run time) Hz (wall clock) of robot_markers; 0 = no markers.
    marker_rate: 30.0
    # (run time) 1.0 = wall clock; > 1 faster, < 1 slower; 0 = lockstep (publish a state, wait
    # for the motor_currents that answers it, step). Switching at run time re-anchors the pace.
    real_time_factor: 1.0
    # Gait whose starting pose the joints start in ('' = the model's default gait).
    initial_gait: ''
    # Hold the clock at t = 0 (re-publishing the initial state at 10 Hz) until the first valid
    # motor_currents arrives, so the gait starts at its t = 0 as in the offline runner.
    wait_for_commands: true
    # ... and until joint_states has at least this many subscribers (the gait node, a probe, a
    # recorder: bringup --record sets 2) ...
    wait_for_subscribers: 0
    # ... and, when true, until every state topic (clock, joint_states, odom, foot_contacts,
    # motor_power, energy) has a subscriber, odom one more per gait node (a publisher of
    # motor_currents: it reads odom for its steering): bringup --record sets it, so that the
    # bag holds every topic from the run's first state.
    wait_for_all_topics: false
    # (run time) s. No valid motor_currents for this long (wall or simulation time, whichever
    # first) -> currents zero (one warning), back to normal (one info) when commands resume.
    watchdog_timeout: 0.2
    # (run time) A. Commands beyond it are clamped (with a throttled warning). The servo's own
    # limit (quad_gait config/servo.yaml) is the same, so a healthy gait node is never clamped.
    current_limit: 40000.0
    # (run time) Fraction of a publish period a tick waits for the answer to the latest state when
    # it is late, before applying the command held (real-time modes; lockstep always waits). On
    # time it waits only the slack the tick does not need; behind, the whole grace (a burst of
    # ticks on held commands would run the servo open loop). The publish instants may slip by up to
    # this much; the deadlines themselves do not drift.
    command_grace: 0.5
    # (run time) s of simulation time. A command answering a state older than this (by its stamp
    # label) is stale and rejected.
    command_max_age: 0.02
    # s of simulation time to run, then write the files and exit; 0 = until stopped.
    duration: 0.0
    # Files written on shutdown ('' = not written): the run metrics (the JSON object of
    # `simulate --json`) and the run record (.npz, read by
    # quad_bg_sim.analysis.run_record.load_record).
    metrics_file: ''
    record_file: ''
    # s of simulation time kept in the run record (500 samples/s); later samples are dropped.
    record_duration: 600.0
    # TF on the global /tf and /tf_static: 'all' = odom -> base_link and every link frame (the
    # URDF's), 'odom' = odom -> base_link only (a robot_state_publisher draws the links from
    # joint_states and robot_description), 'none'.
    publish_tf: all
    # Hz of simulation time of /tf (and one with every robot_markers); 0 = with every state.
    tf_rate: 100.0
    # Prepended to every TF frame and URDF link name; 'auto' = from the namespace (/robot1 ->
    # 'robot1/', the root namespace -> ''), '' = no prefix.
    frame_prefix: auto
    # Publish the global /clock. With several simulators on one domain exactly one publishes it
    # (the others get publish_clock:=false).
    publish_clock: true
