# Parameters of the twbmr_controller node (use together with robot.yaml).
# The LQR is designed at start-up from the robot.* parameters; these are its weights and limits.
/**:  # keyed by wildcard so that `-p name:=value` on the command line overrides this file
  ros__parameters:
    use_sim_time: true          # override: follow the simulator's /clock (ROS default false)
    cmd_vel_stamped: false      # cmd_vel is geometry_msgs/Twist (true: TwistStamped)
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
    max_jerk: 1.0               # m/s^3: the speed reference's acceleration ramps at this (0: off)
    approach_factor: 1.7        # final approach of the speed reference, time constant in 1/omega_z
    max_yaw_jerk: 15.0          # rad/s^3: jerk limit of the yaw-rate reference (0: off)
    acceleration_feedforward: true  # lean, pitch rate and torques of the reference acceleration
    max_wheel_torque: 20.0      # N m: each command clipped to +- this, with anti-windup
    fall_angle: 0.7             # rad: beyond this |pitch| -> zero torque until re-enabled
    cmd_vel_timeout: 0.5        # s: no fresh cmd_vel for this long -> ramp to a stop
    sensor_timeout: 0.1         # s: no imu/odom for this long -> zero torque and an error
    sensor_stall_timeout: 1.0   # s of wall time: no imu for this long, even if /clock stopped too
    start_enabled: true         # motors on at start (false: wait for ~/enable true)
    # --- Estimation: how pitch, speed and rates come from the sensors
    estimator: auto             # auto: direct for an imu with orientation, filter without; direct | filter
    imu_position: [0.0, 0.0, 0.0]   # m: the IMU in the body frame from the body's centre of mass
    estimator_encoder_reference: chassis  # encoders measure the wheel against the chassis (or body)
    estimator_wheel_travel_noise: 0.0     # m: wheel travel error beyond the quantisation (slip)
    estimator_initial_pitch_std: 0.05     # rad: uncertainty of the first pitch
    estimator_initial_bias_std: 0.017453292519943295  # rad/s (1 deg/s): gyro turn-on bias
    # The noise figures the filter is designed for (same names as the simulator's noise model;
    # default a BMI088-class IMU and 4096-count encoders)
    imu_gyro_noise_density: 0.0002443460952792061  # rad/s/sqrt(Hz)
    imu_accel_noise_density: 0.00171616375         # m/s^2/sqrt(Hz)
    imu_gyro_bias_random_walk: 4.0e-05             # rad/s/sqrt(s), > 0
    imu_rate: 200.0             # Hz: the IMU's sample rate (the filter's period)
    encoder_counts_per_revolution: 4096            # counts per wheel turn
