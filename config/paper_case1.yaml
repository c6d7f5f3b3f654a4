# Kim & Kwon (2015), sec. 5.1, Case 1: I3 > I1 + m_B l^2, a body of low slenderness ("fat").
# Table 2 of the paper (the defaults, as in robot.yaml) plus a body inertia of ours, the only
# value set here; the same format as robot.yaml, so it can be given to both nodes
# (--params-file config/paper_case1.yaml) instead of robot.yaml or after it.
#
# Inertia [I1, I2, I3] = [0.6, 1.9, 2.0] kg m^2 about the body's centre of mass, axes of {B}
# (b1 forward = roll axis, b2 along the axle = pitch axis, b3 up the pendulum = yaw axis):
#   * I3 - I1 - m_B l^2 = 2.0 - 0.6 - 41 * 0.14^2 = 2.0 - 0.6 - 0.8036 = +0.5964 > 0 (Case 1),
#     so C23 of eq. (45) is m_B^2 l^2 + 0.5964 * a11 = +61.0 kg^2 m^2 > 0: spinning stiffens
#     the pitch (the centrifugal term opposes gravity, like a top).
#   * physically possible: I1 + I2 = 2.5 >= I3, I2 + I3 = 3.9 >= I1, I3 + I1 = 2.6 >= I2.
#   * the second moments of the mass are (fore-aft, lateral, vertical) = ((I2 + I3 - I1)/2,
#     (I3 + I1 - I2)/2, (I1 + I2 - I3)/2) = (1.65, 0.35, 0.25) kg m^2, a uniform box of
#     0.70 m x 0.32 m x 0.27 m: long fore-aft and low.  I3 - I1 = fore-aft minus vertical
#     second moment, so Case 1 needs a body longer than it is tall.
#   * I2 = 1.9 is the same as in paper_case2.yaml: the two cases differ only in I1 and I3, the
#     inertias the paper's Case 3 neglects, so the pitch inertia a22 = I2 + m_B l^2 is equal.
/**:
  ros__parameters:
    robot.body_inertia: [0.6, 1.9, 2.0] # override: [I1, I2, I3] (kg m^2) of Case 1, see above
