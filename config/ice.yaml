# The demo on ice: static friction mu = 0.15 between the wheels and the ground (kinetic the
# same): a hard start or stop makes the wheels slip and the encoders run ahead of (or behind)
# the ground; the demo drive's shaped commands stay within this grip (it does not slip and
# stays upright; lower terrain.friction to see it slip):
#   make demo CONFIG=ice
# or give it last to the simulator (the controller is not told the ground's grip):
#   simulator --ros-args --params-file robot.yaml --params-file simulator.yaml \
#       --params-file ice.yaml
# The simulator says each slip ("wheel slip: ...", throttled) and counts it in /diagnostics
# (wheel_slipping, wheel_slips; a turn past the friction circle: lateral_skids); the batch
# engine and the vector environment slip each robot as the simulator does
# (doc/model.md, "Slipping"; doc/troubleshooting.md, "Friction").
/**:
  ros__parameters:
    terrain.friction: 0.15            # override: ice (rubber on concrete is about 0.8)
