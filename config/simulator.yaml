# Parameters of the twbmr_simulator node (use together with robot.yaml).
/**:  # keyed by wildcard so that `-p name:=value` on the command line overrides this file
  ros__parameters:
    physics_rate: 1000.0        # Hz: fixed-step RK4 integration; a whole multiple of the rates below
    publish_rate: 200.0         # Hz: odom, imu and joint_states
    clock_rate: 200.0           # Hz: /clock (when publish_clock); never faster than physics_rate
    publish_clock: true         # publish simulation time on /clock (nodes use use_sim_time: true)
    model: exact                # dynamics: exact | inertia_neglected | fixed_frame_pitch_rate | no_yaw_coriolis
    initial_state.x: 0.0        # m: axle centre x_C in odom
    initial_state.y: 0.0        # m: axle centre y_C in odom
    initial_state.yaw: 0.0      # rad: yaw psi, counter-clockwise from above
    initial_state.pitch: 0.0    # rad: body pitch theta, positive leaning forward; |pitch| < pi/2
    initial_state.velocity: 0.0 # m/s: forward speed
    initial_state.pitch_rate: 0.0 # rad/s: pitch rate
    initial_state.yaw_rate: 0.0 # rad/s: yaw rate
    max_wheel_torque: 20.0      # N m: each wheel's command is clipped to +- this
    torque_timeout: 0.5         # s (simulation time): no fresh command for this long -> zero torque
    real_time_factor: 1.0       # 1.0 = paced to the wall clock, 5.0 = five times faster, 0.0 = as fast as possible
    lockstep: false             # wait for the wheel_torques answering each sample before going on
    lockstep_timeout: 1.0       # s (wall time): longest such wait, then go on with the last command
    disturbance_duration: 0.01  # s (simulation time): a disturbance_torques message lasts this long; 0 = until the next one
