# Parameters of the twbmr_controller node (use together with robot.yaml).
# The LQR is designed at start-up from the robot.* parameters; these are its weights and limits.
# The settings one usually changes, each at its default unless marked "# override: <why>"
# (test/test_docs.py checks both). Every other parameter (reference shaping, sensor timeouts,
# the estimator's noise figures) takes the default of the README's tables; config/realistic.yaml
# sets the estimator for an IMU without orientation.
/**:  # keyed by wildcard so that `-p name:=value` on the command line overrides this file
  ros__parameters:
    use_sim_time: true          # override: follow the simulator's /clock (ROS default false)
    cmd_vel_stamped: false      # cmd_vel is geometry_msgs/Twist (true: TwistStamped)
    start_enabled: true         # motors on at start (false: wait for ~/enable true)
    # Discrete LQR cost sum z'Qz + u'Ru, z = (pitch, speed error, pitch rate, yaw-rate error,
    # integral of speed error, integral of yaw-rate error), u = (T_L, T_R) in N m
    q_pitch: 100.0              # 1/rad^2
    q_velocity: 100.0           # s^2/m^2
    q_pitch_rate: 1.0           # s^2/rad^2
    q_yaw_rate: 10.0            # s^2/rad^2
    q_velocity_integral: 3000.0 # 1/m^2: integral action on speed
    q_yaw_rate_integral: 100.0  # 1/rad^2: integral action on yaw rate
    r_torque: 1.0               # 1/(N m)^2, > 0
    sample_period: 0.005        # s: period of the imu samples (1 / the simulator's publish_rate)
    # Limits
    max_speed: 2.5              # m/s: |linear.x| references are clipped to this
    max_yaw_rate: 4.0           # rad/s: |angular.z| references are clipped to this
    max_acceleration: 0.6       # m/s^2: ramp of the speed reference (keeps the lean small)
    max_yaw_acceleration: 3.0   # rad/s^2: ramp of the yaw-rate reference
    max_wheel_torque: 20.0      # N m: each command clipped to +- this, with anti-windup
    fall_angle: 0.7             # rad: beyond this |pitch| -> zero torque until re-enabled
    cmd_vel_timeout: 0.5        # s: no fresh cmd_vel for this long -> ramp to a stop
    # Estimation: how pitch, speed and rates come from the sensors
    estimator: auto             # auto: direct for an imu with orientation, filter without; direct | filter
