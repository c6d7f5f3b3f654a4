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
The slipping equations: each wheel's spin a degree of freedom of its own (one robot, floats).

The rolling model (`twbmr_ros.core.physics.model`) eliminates the ground's forward force on
each wheel with the rolling constraint ``r phi_i' = x' -+ (d/2) psi'``.  Here it is kept: the
chassis coordinates ``q = (x, theta, psi)`` with the wheels' spins ``phi_L, phi_R`` and the
traction ``F_L, F_R`` obey

* the chassis equations with M', the mass matrix without the wheels' spin inertia
  (``a11' = m_B + 2 m_W``, ``a33' = a33 - J d^2 / (2 r^2)``), the same C and G, the
  tractions as generalized forces ``(F_L + F_R, 0, (d/2)(F_R - F_L))`` and the motors' and
  the axles' reactions on the body's pitch;
* each wheel's spin, ``J phi_i'' = T_i - c_alpha (phi_i' - theta') - r F_i``;
* per wheel, either rolling (``r phi_i'' = x'' -+ (d/2) psi''``, F_i a constraint force) or
  slipping (``F_i = s_i mu_k N_i``, s_i = +-1 the friction's direction, N_i the normal force
  of `twbmr_ros.core.physics.contact`, affine in the accelerations).

Seven linear equations in ``(x'', theta'', psi'', phi_L'', phi_R'', F_L, F_R)``, solved with
numpy.  With both wheels rolling they are the paper's equations.  A coordinate may be held
(a test stand: ``x``, ``pitch``, ``yaw``, or the wheels locked to the body): its acceleration
is zero and its equation gives the holding force instead.  Derived in the docs (Model,
"Slipping").
"""

from typing import NamedTuple, Tuple

import numpy as np

from .robot import RobotParams
from .terrain import gravity_in_chassis, Plane

__all__ = ['HOLDS', 'ROLLING', 'SlipAccelerations', 'slip_accelerations']

ROLLING = 0
"""A wheel's mode: rolling (the other modes, +1 and -1, are the friction's sign along c1)."""

HOLDS = ('x', 'pitch', 'yaw', 'wheels')
"""What a test stand may hold still: the travel, the pitch, the yaw, the wheels (to the body)."""


class SlipAccelerations(NamedTuple):
    """The accelerations and the contact forces of the slipping equations (SI units)."""

    x_dd: float
    """x'' (m/s^2)."""
    pitch_dd: float
    """theta'' (rad/s^2)."""
    yaw_dd: float
    """psi'' (rad/s^2)."""
    spin_dd: Tuple[float, float]
    """(phi_L'', phi_R'') (rad/s^2), the wheels' spin about the axle in {C}."""
    traction: Tuple[float, float]
    """(F_L, F_R) (N), the ground's forward force on each wheel."""
    normal: Tuple[float, float]
    """(N_L, N_R) (N)."""


def slip_accelerations(params: RobotParams, co, ground: Plane, state, spin_rates, modes,
                       torques, kinetic_friction: float, held=()) -> SlipAccelerations:
    """
    Solve the slipping equations at one instant.

    Parameters
    ----------
    params : RobotParams
        The robot.
    co : Coefficients
        The model's constants (`twbmr_ros.core.physics.model.coefficients`; its variant's C).
    ground : Plane
        The plane.
    state : State
        The chassis state (SI units).
    spin_rates : tuple of float
        (phi_L', phi_R') (rad/s); a rolling wheel's is ``(x' -+ (d/2) psi') / r``.
    modes : tuple of int
        Per wheel `ROLLING` (0) or the sign (+1, -1) of its kinetic friction force along c1
        (opposite to the contact point's slip velocity ``x' -+ (d/2) psi' - r phi_i'``).
    torques : tuple of float
        (T_L, T_R) (N m).
    kinetic_friction : float
        mu_k (1).
    held : tuple of str
        Any of `HOLDS`.

    Returns
    -------
    SlipAccelerations
        The accelerations, tractions and normal forces.

    """
    m_b, m_w = params.body_mass, params.wheel_mass
    l_, r, d = params.pendulum_length, params.wheel_radius, params.wheel_distance
    j, c_a = params.wheel_inertia_axle, params.axle_damping
    i1, i2, i3 = params.body_inertia
    th, psi, v, p, w = state.pitch, state.yaw, state.velocity, state.pitch_rate, state.yaw_rate
    s, c = np.sin(th), np.cos(th)
    g1, g2, g3 = gravity_in_chassis(ground, psi, params.gravity)
    half_d = 0.5 * d
    a12 = co.mbl * c
    along = np.cos(psi) * co.cos_direction + np.sin(psi) * co.sin_direction
    across = np.sin(psi) * co.cos_direction - np.cos(psi) * co.sin_direction
    rates_sum = spin_rates[0] + spin_rates[1]
    # The normal forces, affine in (theta'', psi''): N_i = n0_i + n_theta_i th'' + n_psi_i psi''
    height = r + l_ * c
    sum0, sum_th = -m_b * l_ * c * p * p - (m_b + 2.0 * m_w) * g3, -m_b * l_ * s
    roll0 = (-m_b * height * (v * w + 2.0 * w * p * l_ * c) - 2.0 * m_w * r * v * w
             + (i3 - i1) * (c * c - s * s) * p * w - i2 * p * w - j * w * rates_sum
             + (m_b * height + 2.0 * m_w * r) * g2)
    roll_psi = -m_b * height * l_ * s + (i3 - i1) * s * c
    normal0 = (0.5 * sum0 + roll0 / d, 0.5 * sum0 - roll0 / d)
    normal_th = 0.5 * sum_th
    normal_psi = (roll_psi / d, -roll_psi / d)
    # Unknowns z = (x'', th'', psi'', phi_L'', phi_R'', F_L, F_R).
    a = np.zeros((7, 7))
    b = np.zeros(7)
    a[0, :] = (co.a11 - 2.0 * j / (r * r), a12, 0.0, 0.0, 0.0, -1.0, -1.0)
    b[0] = co.mbl * s * (p * p + w * w) - co.mg_sin * along
    a[1, :2] = (a12, co.a22)
    b[1] = (-(torques[0] + torques[1]) + c_a * (rates_sum - 2.0 * p) + co.mblg * s
            - co.k23 * w * w * s * c - co.mblg_sin * along * c)
    a[2, 2], a[2, 5], a[2, 6] = co.a33_0 - j * d * d / (2.0 * r * r) - co.k * s * s, half_d, \
        -half_d
    b[2] = -co.c31 * w * s * v + co.k32_33 * p * w * s * c + co.mblg_sin * across * s
    for i in (0, 1):
        a[3 + i, 3 + i], a[3 + i, 5 + i] = j, r
        b[3 + i] = torques[i] - c_a * (spin_rates[i] - p)
        side = -1.0 if i == 0 else 1.0
        if modes[i] == ROLLING:
            a[5 + i, 0], a[5 + i, 2], a[5 + i, 3 + i] = 1.0, side * half_d, -r
        else:
            friction = modes[i] * kinetic_friction
            a[5 + i, 5 + i] = 1.0
            a[5 + i, 1], a[5 + i, 2] = -friction * normal_th, -friction * normal_psi[i]
            b[5 + i] = friction * normal0[i]
    for name, rows in (('x', (0,)), ('pitch', (1,)), ('yaw', (2,)), ('wheels', (3, 4))):
        if name in held:
            for row in rows:        # its acceleration 0 (relative to the body for the wheels)
                a[row, :], b[row] = 0.0, 0.0
                a[row, row] = 1.0
                if name == 'wheels':
                    a[row, 1] = -1.0
    z = np.linalg.solve(a, b)
    normal = tuple(normal0[i] + normal_th * z[1] + normal_psi[i] * z[2] for i in (0, 1))
    return SlipAccelerations(z[0], z[1], z[2], (z[3], z[4]), (z[5], z[6]), normal)
