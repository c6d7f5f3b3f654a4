# The demo on ice: static friction mu = 0.10 between the wheels and the ground (kinetic the
# same), an IMU without on-board fusion and fine encoders (the controller estimates the pitch
# and the speed from the gyro, the accelerometer and the wheel encoders, which count the
# wheel and not the ground) and the controller's traction control on:
#   make demo CONFIG=ice
# The start at 1 m/s asks for more grip than mu = 0.10 (the demo drive's friction demand
# peaks at 0.122): the wheels spin, the encoders run ahead of the ground, and traction
# control trusts the IMU's speed meanwhile and limits the torque to what the ground held;
# the plot shades the slip intervals.  Without traction control the controller falls at
# this mu (tools/traction_friction.py measures the lowest mu either way: doc/control.md,
# "Traction control").  Or give it last to both nodes:
#   simulator --ros-args --params-file robot.yaml --params-file simulator.yaml \
#       --params-file ice.yaml
#   controller --ros-args --params-file robot.yaml --params-file controller.yaml \
#       --params-file ice.yaml
# The simulator says each slip ("wheel slip: ...", throttled) and counts it in /diagnostics
# (wheel_slipping, wheel_slips; a turn past the friction circle: lateral_skids), the
# controller what it detected (traction, traction_slips); the batch engine and the vector
# environment slip each robot as the simulator does (doc/model.md, "Slipping";
# doc/troubleshooting.md, "Friction", "Traction control").
/**:
  ros__parameters:
    terrain.friction: 0.10            # override: ice, below the demo's peak demand 0.122 (rubber on concrete is about 0.8)
    publish_orientation: false        # override: a bare IMU: the controller's estimator on the gyro, the accelerometer and the encoders
    traction_control: true            # override: the controller detects slip and survives it
    encoder_counts_per_revolution: 52000  # override: realistic.yaml's encoders (maxon HEDL 5540 on a 26:1 gearhead): a fine one detects slip sooner
