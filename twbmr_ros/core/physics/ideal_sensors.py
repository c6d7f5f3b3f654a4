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
What the robot's sensors measure, and what a controller recovers from it (REP 145).

The forward model: `body_orientation`, `body_rates` and `specific_force` are what an IMU at
the body's centre of mass with its axes along {B} reads; `yaw_orientation` is the pose of
the chassis.  The inverse: `measurement_from_imu` recovers pitch, pitch rate and yaw rate
from the orientation and the body rates, as the controller does with each imu message.
Pure functions of plain values.
"""

import math
from typing import NamedTuple, Sequence

from .model import State
from .robot import RobotParams
from .terrain import FLAT, gravity_in_chassis, is_flat, on_plane, Plane
from ..xp import SCALAR


class InvalidImuError(ValueError):
    """An IMU sample that cannot be turned into a measurement (wrong length, non-finite, zero)."""


def body_orientation(state: State, xp=SCALAR, ground: Plane = FLAT):
    """
    Orientation of {B} in the world, ``R_P Rz(psi) Ry(theta)``, as a unit quaternion.

    ``xp`` is the namespace of the state's values (`SCALAR` floats, `ARRAY` arrays (N,));
    ``ground`` the plane the robot stands on (its tilt ``R_P``, the identity when flat).

    Returns
    -------
    tuple
        ``(x, y, z, w)`` (the ROS order).

    """
    return _orientation(state.pitch, state.yaw, xp, ground)


def _orientation(pitch, yaw, xp, ground: Plane):
    """Return ``R_P Rz(yaw) Ry(pitch)`` as a quaternion ``(x, y, z, w)``."""
    ch, sh = xp.cos(0.5 * pitch), xp.sin(0.5 * pitch)
    cy, sy = xp.cos(0.5 * yaw), xp.sin(0.5 * yaw)
    # q_z(psi) * q_y(theta)
    return on_plane(ground, (-sy * sh, cy * sh, sy * ch, cy * ch), xp)


def _pitch_of(qx, qy, qz, qw, norm_squared, xp):
    """Return the pitch ``atan2(-R[2, 0], R[2, 2])`` of a quaternion (`measurement_from_imu`)."""
    sin_pitch = 2.0 * (qw * qy - qx * qz) / norm_squared
    cos_pitch = 1.0 - 2.0 * (qx * qx + qy * qy) / norm_squared
    return xp.atan2(sin_pitch, cos_pitch)


def measured_pitch(pitch, yaw, xp=SCALAR, ground: Plane = FLAT):
    """
    Return the pitch the controller reads of the IMU's orientation: from the vertical (rad).

    `measurement_from_imu` of `body_orientation`, the same operations as the controller
    node's on the simulator's imu message, on the values of the state.  On a slope the body
    pitch ``theta`` is measured from the plane's normal and the IMU's from gravity: facing
    the azimuth ``psi`` on a plane inclined by ``alpha`` rising along ``beta`` it reads
    ``theta - atan(tan(alpha) cos(psi - beta))`` (to rounding, wrapped into (-pi, pi]); on
    the flat floor ``atan2(sin theta, cos theta)``, theta to rounding.

    Parameters
    ----------
    pitch, yaw : float or ndarray
        The state's pitch theta (from the plane's normal) and yaw psi (in {P}) (rad);
        arrays of shape (N,) with ``xp`` `ARRAY`.
    xp : ScalarMath or ArrayMath
        The namespace of the values.
    ground : Plane
        The plane (floats, or arrays (N,) for N robots).

    Returns
    -------
    float or ndarray
        The pitch from the vertical (rad), in (-pi, pi].

    """
    qx, qy, qz, qw = _orientation(pitch, yaw, xp, ground)
    return _pitch_of(qx, qy, qz, qw, qx * qx + qy * qy + qz * qz + qw * qw, xp)


def yaw_orientation(yaw: float, xp=SCALAR, ground: Plane = FLAT):
    """
    Quaternion ``(x, y, z, w)`` of the chassis {C}: ``R_P Rz(yaw)``, by ``yaw`` (rad) about z.

    On a slope the rotation about the plane's normal, in odom (the pose of base_link).
    """
    return on_plane(ground, (0.0, 0.0, xp.sin(0.5 * yaw), xp.cos(0.5 * yaw)), xp)


def body_rates(state: State, xp=SCALAR):
    """Angular velocity of the body in {B}, eq. (8): ``(-psi' s, theta', psi' c)`` (rad/s)."""
    s, c = xp.sin(state.pitch), xp.cos(state.pitch)
    return (-state.yaw_rate * s, state.pitch_rate, state.yaw_rate * c)


def specific_force(params: RobotParams, state: State, accelerations, xp=SCALAR,
                   ground: Plane = FLAT):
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
    xp : ScalarMath or ArrayMath
        `SCALAR` for floats, `ARRAY` for arrays of shape (N,) (``params`` then has array
        fields, `twbmr_ros.core.physics.robot.RobotArrays`).
    ground : Plane
        The plane: gravity in {C} is `twbmr_ros.core.physics.terrain.gravity_in_chassis`.

    Returns
    -------
    tuple
        ``(f_x, f_y, f_z)`` in {B}; ``(0, 0, g)`` upright at rest on the flat floor; at rest
        on a slope ``-g`` in {B}, which reads the grade.

    """
    x_dd, th_dd, psi_dd = accelerations
    l_ = params.pendulum_length
    s, c = xp.sin(state.pitch), xp.cos(state.pitch)
    v, p, w = state.velocity, state.pitch_rate, state.yaw_rate
    # Acceleration of the centre of mass in {C}: d/dt of eq. (9) plus omega_C x v.
    a1 = x_dd + l_ * th_dd * c - l_ * (p * p + w * w) * s
    a2 = l_ * psi_dd * s + 2.0 * l_ * p * w * c + w * v
    a3 = -l_ * th_dd * s - l_ * p * p * c
    f3 = a3 + params.gravity                    # specific force = a - g, g = (0, 0, -g)
    if not is_flat(ground):                     # the plane's g_C (flat: exactly the above)
        g1, g2, g3 = gravity_in_chassis(ground, state.yaw, params.gravity, xp)
        a1, a2, f3 = a1 - g1, a2 - g2, a3 - g3
    return (c * a1 - s * f3, a2, s * a1 + c * f3)   # R_y(theta)^T applied


class ImuMeasurement(NamedTuple):
    """Pitch and rates derived from one IMU sample."""

    pitch: float
    """Body pitch theta (rad), in (-pi, pi]."""
    pitch_rate: float
    """Pitch rate theta' (rad/s)."""
    yaw_rate: float
    """Yaw rate psi' (rad/s), ``omega_z cos(theta) - omega_x sin(theta)``."""


def measurement_from_imu(quaternion_xyzw: Sequence[float],
                         angular_velocity_xyz: Sequence[float], xp=SCALAR) -> ImuMeasurement:
    """
    Pitch, pitch rate and yaw rate from an IMU sample of the body frame {B}.

    The inverse of `body_orientation` and `body_rates`.  The orientation is
    ``R = Rz(psi) Ry(theta)``, whose third row is ``(-sin theta, 0, cos theta)`` whatever psi,
    so ``theta = atan2(-R[2, 0], R[2, 2]) = atan2(2 (w y - x z), 1 - 2 (x^2 + y^2))``.  For
    ``|theta| <= pi/2`` this equals ``asin(2 (w y - x z))``; unlike the asin, the atan2 keeps
    a body beyond horizontal (``|theta| > pi/2``) from reading as nearly upright.  The
    body rates are eq. (8), ``(-psi' sin theta, theta', psi' cos theta)``.

    Parameters
    ----------
    quaternion_xyzw : sequence of 4 floats
        Orientation of {B} in the world, ROS order ``(x, y, z, w)``; normalised here.
    angular_velocity_xyz : sequence of 3 floats
        Angular velocity of the body in {B} (rad/s).
    xp : ScalarMath or ArrayMath
        `SCALAR` (floats, checked), or `ARRAY` (each value an array of shape (N,), as the
        engine of N robots measures them: not checked).

    Returns
    -------
    ImuMeasurement
        ``(pitch [rad], pitch_rate [rad/s], yaw_rate [rad/s])``.

    Raises
    ------
    InvalidImuError
        If an array has the wrong length or a non-finite value, or the quaternion is zero.

    """
    if xp is not SCALAR:
        (qx, qy, qz, qw), (wx, wy, wz) = quaternion_xyzw, angular_velocity_xyz
        norm_squared = qx * qx + qy * qy + qz * qz + qw * qw
    else:
        try:
            qx, qy, qz, qw = (float(value) for value in quaternion_xyzw)
            wx, wy, wz = (float(value) for value in angular_velocity_xyz)
        except (TypeError, ValueError):
            raise InvalidImuError(
                'IMU sample must have a 4-element orientation (x, y, z, w) and a 3-element '
                f'angular velocity, got {quaternion_xyzw!r} and {angular_velocity_xyz!r}'
            ) from None
        values = (qx, qy, qz, qw, wx, wy, wz)
        if not all(math.isfinite(value) for value in values):
            raise InvalidImuError(f'IMU sample has a non-finite value: {values}')
        norm_squared = qx * qx + qy * qy + qz * qz + qw * qw
        if not norm_squared > 1e-12:
            raise InvalidImuError('IMU orientation quaternion has zero length')
    pitch = _pitch_of(qx, qy, qz, qw, norm_squared, xp)
    s, c = xp.sin(pitch), xp.cos(pitch)
    return ImuMeasurement(pitch=pitch, pitch_rate=wy, yaw_rate=wz * c - wx * s)
