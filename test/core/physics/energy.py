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
Energies and powers of the robot, computed from the bodies' velocities (eqs. (7)-(14)).

Nothing here uses the matrices of eq. (28): these functions are an independent account of
the same mechanics: the tests' oracle for the dynamics (energy balance, test_model.py).
"""

import math

from twbmr_ros.core.physics.model import State, wheel_angles
from twbmr_ros.core.physics.robot import RobotParams


def body_velocities(params: RobotParams, state: State):
    """
    Linear velocities in {N} (eq. (7)) and angular velocities (eq. (8)) of the three bodies.

    Returns
    -------
    dict
        ``v_left, v_right, v_body``: 3-tuples in {N} (m/s); ``w_left, w_right``: 3-tuples in
        {C} (rad/s); ``w_body``: 3-tuple in {B} (rad/s).

    """
    half_d, l_ = 0.5 * params.wheel_distance, params.pendulum_length
    th, psi = state.pitch, state.yaw
    th_d, psi_d = state.pitch_rate, state.yaw_rate
    s_th, c_th, s_psi, c_psi = math.sin(th), math.cos(th), math.sin(psi), math.cos(psi)
    xc_d, yc_d = state.velocity * c_psi, state.velocity * s_psi      # eq. (5), no side slip
    (_, _), (gl_d, gr_d) = wheel_angles(params, state)
    return {
        'v_left': (xc_d - half_d * psi_d * c_psi, yc_d - half_d * psi_d * s_psi, 0.0),
        'v_right': (xc_d + half_d * psi_d * c_psi, yc_d + half_d * psi_d * s_psi, 0.0),
        'v_body': (xc_d + l_ * th_d * c_th * c_psi - l_ * psi_d * s_th * s_psi,
                   yc_d + l_ * th_d * c_th * s_psi + l_ * psi_d * s_th * c_psi,
                   -l_ * th_d * s_th),
        'w_left': (0.0, gl_d, psi_d),
        'w_right': (0.0, gr_d, psi_d),
        'w_body': (-psi_d * s_th, th_d, psi_d * c_th),
    }


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _quadratic(inertia, w):
    return inertia[0] * w[0] ** 2 + inertia[1] * w[1] ** 2 + inertia[2] * w[2] ** 2


def kinetic_energy(params: RobotParams, state: State) -> float:
    """Kinetic energy T = T_trans + T_rot of eqs. (10)-(12) (J)."""
    vel = body_velocities(params, state)
    m_w, m_b = params.wheel_mass, params.body_mass
    wheel = (params.wheel_inertia_vertical, params.wheel_inertia_axle,
             params.wheel_inertia_vertical)                         # diag{K, J, K}, eq. (12)
    t_trans = 0.5 * (m_w * _dot(vel['v_left'], vel['v_left'])
                     + m_w * _dot(vel['v_right'], vel['v_right'])
                     + m_b * _dot(vel['v_body'], vel['v_body']))
    t_rot = 0.5 * (_quadratic(wheel, vel['w_left']) + _quadratic(wheel, vel['w_right'])
                   + _quadratic(params.body_inertia, vel['w_body']))
    return t_trans + t_rot


def potential_energy(params: RobotParams, state: State) -> float:
    """Potential energy V = m_B g l cos(theta) of eq. (14) (J)."""
    return params.body_mass * params.gravity * params.pendulum_length * math.cos(state.pitch)


def total_energy(params: RobotParams, state: State) -> float:
    """T + V (J)."""
    return kinetic_energy(params, state) + potential_energy(params, state)


def dissipated_power(params: RobotParams, state: State) -> float:
    """Power lost in the axle dampers, c_alpha sum (gamma_i' - theta')^2 (W), eq. (19)."""
    (_, _), (gl_d, gr_d) = wheel_angles(params, state)
    p = state.pitch_rate
    return params.axle_damping * ((gl_d - p) ** 2 + (gr_d - p) ** 2)


def motor_power(params: RobotParams, state: State, torques) -> float:
    """
    Mechanical power of the motors, sum T_i (gamma_i' - theta') (W).

    Each torque acts on its wheel and reacts on the body (eq. (19)), so its power is the
    torque times the wheel's rate relative to the body.
    """
    (_, _), (gl_d, gr_d) = wheel_angles(params, state)
    p = state.pitch_rate
    return torques[0] * (gl_d - p) + torques[1] * (gr_d - p)
