# Realistic sensors and actuators: every sensor and motor model on, with data sheet figures.
# Give it last to both nodes (later files win):
#   simulator --ros-args --params-file robot.yaml --params-file simulator.yaml \
#       --params-file realistic.yaml
#   controller --ros-args --params-file robot.yaml --params-file controller.yaml \
#       --params-file realistic.yaml
# Keyed by wildcard, valid for both nodes: the controller reads the IMU's noise figures,
# imu_rate, imu_position and the encoder resolution to design its estimator.
# SI units; floats written as floats.
# override-all: every value differs from the default of a node that reads it, on purpose
# (test/test_docs.py checks that none is a default).
/**:
  ros__parameters:
    # --- Motors: the motor_* defaults are already a real drive, maxon RE 50 (200 W, 24 V,
    # order no. 370354) with a GP 52 C 26:1 gearhead and an ESCON 70/10 (30 A peak): 24.9 N m
    # stall torque and 24.0 rad/s no-load speed at the wheel (the data sheet figures are in
    # core/physics/actuators.py).  Here the model is switched on, with a command delay.
    motor_enabled: true
    motor_delay_steps: 2              # physics steps (2 ms): assumed bus round trip to the drive

    # --- IMU: TDK InvenSense ICM-42688-P, data sheet DS-000347 (low-noise mode).
    imu_gyro_noise_density: 4.887e-05 # rad/s/sqrt(Hz): 0.0028 dps/sqrt(Hz) * pi/180
    imu_accel_noise_density: 6.865e-04 # m/s^2/sqrt(Hz): 70 ug/sqrt(Hz) * 9.80665e-6
    # Initial biases: samples within the data sheet's board-level tolerances, gyroscope
    # zero-rate output +-0.5 dps (+-8.7e-3 rad/s) and accelerometer zero-g offset +-20 mg
    # (+-0.196 m/s^2); a start-up calibration leaves less.  Not data sheet figures.
    imu_gyro_bias: [0.004, -0.0025, 0.003]  # rad/s (0.23, -0.14, 0.17 dps)
    imu_accel_bias: [0.08, -0.05, 0.12]     # m/s^2 (8, -5, 12 mg)
    # Bias random walk: DS-000347 gives no in-run bias stability; assumed values of the order
    # used for consumer MEMS IMUs in visual-inertial estimators (Kalibr's IMU noise model).
    imu_gyro_bias_random_walk: 3.5e-06      # rad/s/sqrt(s) (= rad/s^2/sqrt(Hz))
    imu_accel_bias_random_walk: 2.0e-04     # m/s^2/sqrt(s) (= m/s^3/sqrt(Hz))
    imu_position: [0.03, -0.02, 0.05]       # m: in {B} from the body's centre of mass (assumed)
    # A bare ICM-42688-P reports no orientation (no on-board fusion): orientation_covariance[0]
    # is -1 and the controller estimates the pitch itself (estimator below).
    publish_orientation: false
    imu_rate: 200.0                   # Hz: an ICM-42688-P ODR; a whole multiple of publish_rate
                                      # (200 Hz) dividing physics_rate (1000 Hz); the controller's
                                      # sample_period (0.005 s) is its period (400.0 needs 0.0025)

    # --- The controller's estimator: pitch, speed and rates from the gyro, the accelerometer
    # and the encoders, designed from the noise figures above (the same parameter names, read
    # by the controller too: this file is keyed by wildcard).
    estimator: filter

    # --- Encoders: maxon Encoder HEDL 5540, 500 counts per turn (lines), 3 channels, on the
    # motor shaft: 4 quadrature edges * 500 * 26 (gear ratio) = 52000 counts per wheel turn.
    encoder_counts_per_revolution: 52000

    # --- Wheel odometry: what it believes (robot.yaml has r = 0.2 m, d = 0.59 m).
    odometry_wheel_radius: 0.201      # m: 0.5 % too large (tyre compression; assumed)
    odometry_wheel_distance: 0.595    # m: effective track of the contact patches (assumed)
    odometry_variance_per_meter: 1.0e-04  # m^2/m: 1 cm standard deviation after 1 m (assumed)

    # --- Latency and noise.
    sensor_delay: 1                   # publish periods: 5 ms at 200 Hz (filter and bus; assumed)
    noise_seed: 1                     # each robot draws from SeedSequence(1).spawn(...)
