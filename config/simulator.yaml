# Parameters of the twbmr_simulator node (use together with robot.yaml).
# The settings one usually changes, each at its default (test/test_docs.py checks that every
# value here is its default, or marked "# override: <why>"). Every other parameter (frames,
# /clock, timeouts, per-robot overrides) takes the default of the README's tables. The sensor
# and motor models are off by default; config/realistic.yaml turns them all on.
/**:  # keyed by wildcard so that `-p name:=value` on the command line overrides this file
  ros__parameters:
    model: exact                # dynamics: exact | inertia_neglected | fixed_frame_pitch_rate | no_yaw_coriolis
    physics_rate: 1000.0        # Hz: fixed-step RK4 integration; a whole multiple of publish_rate
    publish_rate: 200.0         # Hz: odom, imu and joint_states (the controller's sample_period is 1 / this)
    real_time_factor: 1.0       # 1.0 = paced to the wall clock, 5.0 = five times faster, 0.0 = as fast as possible
    lockstep: false             # wait for the wheel_torques answering each sample before going on
    start_paused: false         # publish the initial state and wait for ~/pause false or ~/step
    max_wheel_torque: 20.0      # N m: each wheel's command is clipped to +- this
    disturbance_duration: 0.01  # s (simulation time): a disturbance_torques message lasts this long; 0 = until the next one
    initial_state.pitch: 0.0    # rad: body pitch theta, positive leaning forward; |pitch| < pi/2
    # (likewise initial_state.x, .y, .yaw, .velocity, .pitch_rate, .yaw_rate, all 0.0)
    terrain.slope: 0.0          # rad: the ground's inclination, 0 <= slope < pi/2 (config/slope.yaml: a ramp)
    terrain.slope_direction: 0.0  # rad: azimuth in odom of the steepest ascent (0: uphill along +x)
    # robots: [robot1, robot2]  # several robots, each in its namespace /<name>/ (default: one robot)
