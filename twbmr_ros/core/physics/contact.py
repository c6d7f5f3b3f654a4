# Copyright 2026 The twbmr_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The wheels' contact forces of the rolling model (Newton-Euler on the same bodies).

While both wheels roll, the model (`twbmr_ros.core.physics.model`) gives the accelerations;
the ground's force on each wheel then follows from the bodies' Newton-Euler equations, in the
chassis frame {C} (c1 forward, c2 left, c3 the plane's normal; see `terrain`):

* the traction ``F_i`` (along c1) from wheel i's spin about its axle,
  ``J phi_i'' = T_i - c_alpha (phi_i' - theta') - r F_i``;
* the normal forces from the translation along c3 and the roll moment about c1 taken at the
  contact midpoint (the lateral forces act through it), so ``N_L - N_R`` carries the load
  transfer of a turn (centripetal and the spinning wheels' gyroscopic moment) and of a side
  slope;
* the total lateral force (along c2) that keeps the wheels from skidding sideways (its split
  between the wheels is statically indeterminate).

The derivation is in the docs (Model, "Contact forces").  All functions are pure and work on
floats (one robot) or arrays of shape (N,) (``xp``, `twbmr_ros.core.xp`).
"""

import math
from typing import NamedTuple

from .robot import RobotParams
from .terrain import gravity_in_chassis, Plane
from ..xp import SCALAR

__all__ = ['ContactForces', 'contact_forces', 'traction_demand']


class ContactForces(NamedTuple):
    """The ground's force on each wheel in {C} (N): floats, or arrays of shape (N,)."""

    normal_left: object
    """N_L, along the plane's normal c3 (a negative value: the wheel would lift off)."""
    normal_right: object
    """N_R."""
    traction_left: object
    """F_L, along the heading c1 (positive forward)."""
    traction_right: object
    """F_R."""
    lateral: object
    """F_y = F_yL + F_yR, along c2 (left): what keeps the wheels from skidding sideways."""


def contact_forces(params: RobotParams, ground: Plane, state, accelerations, torques,
                   xp=SCALAR) -> ContactForces:
    """
    Return the contact forces of both wheels while they roll.

    Parameters
    ----------
    params : RobotParams
        The robot (or `twbmr_ros.core.physics.robot.RobotArrays`-like fields of arrays).
    ground : Plane
        The plane (`twbmr_ros.core.physics.terrain.plane`).
    state : State or sequence of 8
        ``(x_c, y_c, x, theta, psi, v, theta', psi')`` (SI units).
    accelerations : tuple
        ``(x'', theta'', psi'')`` (m/s^2, rad/s^2, rad/s^2) of the model at ``state`` and
        ``torques`` (`twbmr_ros.core.physics.model.Dynamics.accelerations`).
    torques : tuple
        ``(T_L, T_R)`` (N m), the motors' torques on the wheels.
    xp : ScalarMath or ArrayMath
        The namespace of the values.

    Returns
    -------
    ContactForces
        The normal, traction and lateral forces (N).

    """
    m_b, m_w = params.body_mass, params.wheel_mass
    l_, r, d = params.pendulum_length, params.wheel_radius, params.wheel_distance
    j, c_a = params.wheel_inertia_axle, params.axle_damping
    i1, i2, i3 = params.body_inertia
    th, psi, v, p, w = state[3], state[4], state[5], state[6], state[7]
    x_dd, th_dd, psi_dd = accelerations
    s, c = xp.sin(th), xp.cos(th)
    g1, g2, g3 = gravity_in_chassis(ground, psi, params.gravity, xp)
    half_d = 0.5 * d
    # The wheels roll: their spin rates and accelerations about the axle (eq. (6)).
    rate_l, rate_r = (v - half_d * w) / r, (v + half_d * w) / r
    acc_l, acc_r = (x_dd - half_d * psi_dd) / r, (x_dd + half_d * psi_dd) / r
    traction_l = (torques[0] - c_a * (rate_l - p) - j * acc_l) / r
    traction_r = (torques[1] - c_a * (rate_r - p) - j * acc_r) / r
    # The body's centre of mass: its height above the ground and its acceleration in {C}.
    height = r + l_ * c
    a_body2 = v * w + 2.0 * w * p * l_ * c + psi_dd * l_ * s
    a_body3 = -l_ * (s * th_dd + c * p * p)
    normal_sum = m_b * a_body3 - (m_b + 2.0 * m_w) * g3
    # Roll (about c1) at the contact midpoint: the bodies' moments of m a, their angular
    # momenta's rates (the body's and the wheels' gyroscopic one), gravity's moment.
    body_spin = (i3 - i1) * ((c * c - s * s) * p * w + s * c * psi_dd) - i2 * p * w
    wheels_spin = -j * w * (rate_l + rate_r)
    roll = (-m_b * height * a_body2 - 2.0 * m_w * r * v * w + body_spin + wheels_spin
            + (m_b * height + 2.0 * m_w * r) * g2)
    normal_difference = roll / half_d
    lateral = m_b * a_body2 + 2.0 * m_w * v * w - (m_b + 2.0 * m_w) * g2
    return ContactForces(0.5 * (normal_sum + normal_difference),
                         0.5 * (normal_sum - normal_difference),
                         traction_l, traction_r, lateral)


def traction_demand(forces: ContactForces, xp=SCALAR):
    """
    Return each wheel's friction demand ``|F_i| / N_i`` (1): it slips above mu.

    Returns
    -------
    tuple
        ``(left, right)``; ``inf`` for a wheel that carries no load (``N_i <= 0``).

    """
    def ratio(traction, normal):
        return xp.where(normal > 0.0, abs(traction) / xp.where(normal > 0.0, normal, 1.0),
                        math.inf)
    return (ratio(forces.traction_left, forces.normal_left),
            ratio(forces.traction_right, forces.normal_right))
