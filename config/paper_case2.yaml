# Kim & Kwon (2015), sec. 5.1, Case 2: I3 < I1, a body of high slenderness.
# Table 2 of the paper plus a body inertia of ours; the same format as robot.yaml, so it can be
# given to both nodes (--params-file config/paper_case2.yaml) instead of robot.yaml.
#
# Inertia [I1, I2, I3] = [2.0, 1.9, 0.4] kg m^2 about the body's centre of mass, axes of {B}
# (b1 forward = roll axis, b2 along the axle = pitch axis, b3 up the pendulum = yaw axis):
#   * I3 = 0.4 < I1 = 2.0 (Case 2); I3 - I1 - m_B l^2 = 0.4 - 2.0 - 0.8036 = -2.4036, so C23
#     of eq. (45) is m_B^2 l^2 - 2.4036 * a11 = -80.0 kg^2 m^2 < 0: spinning softens the pitch
#     (the centrifugal term adds to gravity) and the balance gets harder.
#   * physically possible: I1 + I2 = 3.9 >= I3, I2 + I3 = 2.3 >= I1, I3 + I1 = 2.4 >= I2.
#   * the second moments of the mass are (fore-aft, lateral, vertical) = ((I2 + I3 - I1)/2,
#     (I3 + I1 - I2)/2, (I1 + I2 - I3)/2) = (0.15, 0.25, 1.75) kg m^2: a column 0.21 m x 0.27 m
#     as a uniform box 0.72 m tall; with its centre of mass 0.14 m above the axle such a box
#     would touch the ground, so read it as a tall body with mass at both ends (a battery low
#     and a head about 0.4 m above it: two 20.5 kg lumps 0.41 m apart give 1.72 kg m^2).
#   * I2 = 1.9 is the same as in paper_case1.yaml (see there).
/**:
  ros__parameters:
    robot.wheel_distance: 0.59          # d (m), Table 2
    robot.pendulum_length: 0.14         # l (m), Table 2
    robot.wheel_radius: 0.2             # r (m), Table 2
    robot.body_mass: 41.0               # m_B (kg), Table 2
    robot.wheel_mass: 2.0               # m_W (kg), Table 2
    robot.wheel_inertia_axle: 0.04      # J (kg m^2), Table 2
    robot.wheel_inertia_vertical: 0.02  # K (kg m^2), Table 2
    robot.body_inertia: [2.0, 1.9, 0.4] # [I1, I2, I3] (kg m^2): Case 2, see above
    robot.axle_damping: 0.05            # c_alpha (N m s/rad): ours, as robot.yaml
    robot.gravity: 9.81                 # g (m/s^2)
