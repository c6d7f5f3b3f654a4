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
What the robot's sensors measure, as pure functions of the state (INTERFACE.md, REP 145).

The IMU sits at the body's centre of mass with its axes along {B}.
"""

import math

from .model import State
from .params import RobotParams


def body_orientation(state: State):
    """
    Orientation of {B} in the world, Rz(psi) Ry(theta), as a unit quaternion.

    Returns
    -------
    tuple
        ``(x, y, z, w)`` (the ROS order).

    """
    ch, sh = math.cos(0.5 * state.pitch), math.sin(0.5 * state.pitch)
    cy, sy = math.cos(0.5 * state.yaw), math.sin(0.5 * state.yaw)
    # q_z(psi) * q_y(theta)
    return (-sy * sh, cy * sh, sy * ch, cy * ch)


def yaw_orientation(yaw: float):
    """Quaternion ``(x, y, z, w)`` of a rotation by ``yaw`` (rad) about z."""
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def body_rates(state: State):
    """Angular velocity of the body in {B}, eq. (8): ``(-psi' s, theta', psi' c)`` (rad/s)."""
    s, c = math.sin(state.pitch), math.cos(state.pitch)
    return (-state.yaw_rate * s, state.pitch_rate, state.yaw_rate * c)


def specific_force(params: RobotParams, state: State, accelerations):
    """
    Specific force at the body's centre of mass in {B} (m/s^2): what an accelerometer reads.

    Parameters
    ----------
    params : RobotParams
        The robot.
    state : State
        The state at the sample instant.
    accelerations : tuple of float
        ``(x'', theta'', psi'')`` at that instant (from `Dynamics.accelerations`).

    Returns
    -------
    tuple
        ``(f_x, f_y, f_z)`` in {B}; ``(0, 0, g)`` upright at rest.

    """
    x_dd, th_dd, psi_dd = accelerations
    l_ = params.pendulum_length
    s, c = math.sin(state.pitch), math.cos(state.pitch)
    v, p, w = state.velocity, state.pitch_rate, state.yaw_rate
    # Acceleration of the centre of mass in {C}: d/dt of eq. (9) plus omega_C x v.
    a1 = x_dd + l_ * th_dd * c - l_ * (p * p + w * w) * s
    a2 = l_ * psi_dd * s + 2.0 * l_ * p * w * c + w * v
    a3 = -l_ * th_dd * s - l_ * p * p * c
    f3 = a3 + params.gravity                    # specific force = a - g, g = (0, 0, -g)
    return (c * a1 - s * f3, a2, s * a1 + c * f3)   # R_y(theta)^T applied
