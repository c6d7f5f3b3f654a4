# Kim & Kwon (2015), sec. 5.1, Case 2: I3 < I1, a body of high slenderness.
# Table 2 of the paper (the defaults, as in robot.yaml) plus a body inertia of ours, the only
# value set here; the same format as robot.yaml, so it can be given to both nodes
# (--params-file config/paper_case2.yaml) instead of robot.yaml or after it.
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
    robot.body_inertia: [2.0, 1.9, 0.4] # override: [I1, I2, I3] (kg m^2) of Case 2, see above
