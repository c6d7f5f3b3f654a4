# The demo on a ramp: the ground inclined by 0.1 rad (5.7 deg), uphill along odom's +x, so
# the demo drive (config/demo_drive.yaml) climbs, turns on the slope and comes back down:
#   make demo CONFIG=slope
# or give it last to the simulator (the controller is not told the grade; it ignores these):
#   simulator --ros-args --params-file robot.yaml --params-file simulator.yaml \
#       --params-file slope.yaml
# odom stays gravity-aligned: odom's z is the height on the plane, /tf and RViz show the
# robot tilted with the ground (doc/model.md, "On a slope").
/**:
  ros__parameters:
    terrain.slope: 0.1                # override: rad, the ramp's inclination (5.7 deg)
    terrain.slope_direction: 0.0      # rad: azimuth in odom of the steepest ascent (+x)
