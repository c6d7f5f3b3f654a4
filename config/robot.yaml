# Physical parameters of the robot, read by both the simulator and the controller.
# SI units.  Defaults: Table 2 of Kim & Kwon (2015); body inertia and damping are ours.
/**:
  ros__parameters:
    robot.wheel_distance: 0.59          # d (m): distance between the two wheels
    robot.pendulum_length: 0.14         # l (m): axle to the body's centre of mass
    robot.wheel_radius: 0.2             # r (m): wheel radius
    robot.body_mass: 41.0               # m_B (kg): pendulum body, wheels excluded
    robot.wheel_mass: 2.0               # m_W (kg): each wheel
    robot.wheel_inertia_axle: 0.04      # J (kg m^2): each wheel about its axle
    robot.wheel_inertia_vertical: 0.02  # K (kg m^2): each wheel about a vertical diameter
    robot.body_inertia: [1.2, 1.4, 2.5] # [I1, I2, I3] (kg m^2): body about {B}; triangle inequality
    robot.axle_damping: 0.05            # c_alpha (N m s/rad): viscous friction of each axle
    robot.gravity: 9.81                 # g (m/s^2)
