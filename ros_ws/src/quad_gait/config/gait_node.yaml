# Parameter defaults of the gait nodes (quad_gait/nodes/gait_node.py: executables gait, trot,
# pace, bound, amble, walk), in the ROS 2 parameter-file layout (usable as --params-file too).
# The executables named after a gait replace `gait` with their own; `-p name:=value` overrides
# any of them. Every parameter is described (with its range) in its ParameterDescriptor and
# listed by `gait --help`. Marked (run time): `ros2 param set /gait NAME VALUE` changes it while
# the node runs (a gain or limit then needs a value, not 0); the others are read-only. The
# placeholders ('' and 0) are declared resolved: `ros2 param dump /gait` shows what runs.
gait:
  ros__parameters:
    # Gait name from config/gaits.yaml (swing, walk, trot, pace, bound, amble).
    gait: trot
    # Model id the simulator runs; '' = the first model the gait lists in gaits.yaml
    # (swing: leg, walk: biped_single, trot/pace/bound/amble: quad).
    model: ''
    # (run time) Servo gains, rad/s and -; 0 = config/servo.yaml's value (and its per-model
    # overrides).
    natural_frequency: 0.0
    damping_ratio: 0.0
    # (run time) A, magnitude limit of every command; 0 = config/servo.yaml's value.
    current_limit: 0.0
    # s, duration of one step (one slot of the gait cycle); 0 = the knot table's (1 s). The
    # schedules are stretched in time: knots at the same fractions of the step.
    step_period: 0.0
    # s. The schedule is evaluated at (stamp of the state answered) - start_delay; before that
    # the joints hold the gait's starting pose.
    start_delay: 0.0
    # Exchange left and right legs (as `simulate --mirrored`).
    mirrored: false
    # Data files; '' = the package's config/gaits.yaml and config/servo.yaml.
    gait_file: ''
    servo_file: ''
    # (run time) Steering (quad_gait/steering.py, docs/model.md §10). 'auto': the heading loop
    # closes with the first cmd_vel (or the profile's first segment); 'on': from the start, at the
    # thesis stride until a command comes; 'off': never (the yaw rate is still fed back).
    heading_hold: auto
    # (run time) s of wall-clock time: a cmd_vel older than this brings the robot to rest; 0 =
    # never.
    cmd_vel_timeout: 0.5
    # Take cmd_vel as geometry_msgs/TwistStamped instead of geometry_msgs/Twist.
    cmd_vel_stamped: false
    # A velocity profile (segments {t, vx, wz}, config/cmd_vel_*.yaml) played on the
    # simulation clock instead of cmd_vel; '' = none. A lockstep run then repeats exactly.
    cmd_vel_profile: ''
