# The demo on a ramp: the ground inclined by 0.1 rad (5.7 deg), uphill along odom's +x, so
# the demo drive (config/demo_drive.yaml) climbs, turns on the slope and comes back down:
#   make demo CONFIG=slope
# or give it last to both nodes (the controller is not told the grade: it reads only
# odom_frame_integral here):
#   simulator --ros-args --params-file robot.yaml --params-file simulator.yaml \
#       --params-file slope.yaml
# odom stays gravity-aligned: odom's z is the height on the plane, /tf and RViz show the
# robot tilted with the ground (doc/model.md, "On a slope").
/**:
  ros__parameters:
    terrain.slope: 0.1                # override: rad, the ramp's inclination (5.7 deg)
    terrain.slope_direction: 0.0      # rad: azimuth in odom of the steepest ascent (+x)
    # The controller is not told the grade; its integral learns it, kept on the ground so that
    # what it learned turns with the heading (doc/control.md, "On a slope it is not told of").
    odom_frame_integral: true         # override: hold the grade while turning on the ramp
    # With the estimator (estimator: filter, config/realistic.yaml), the pitch from the vertical
    # follows the roll a turn across the ramp gives the body (doc/control.md).
    estimator_side_slope: true        # override: the pitch axis tilts when turning on the ramp
