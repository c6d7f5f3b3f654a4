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
The ground: an inclined plane, and its geometry in one place (REP 103/105).

`Terrain` holds the settings ``terrain.slope`` (the plane's inclination alpha, rad) and
``terrain.slope_direction`` (beta, the azimuth in ``odom`` of the steepest ascent, rad).
`Plane` is the same ground as the sines and cosines the model and the sensors use, for one
robot (floats) or many (arrays of shape (N,)).

The plane's frame {P} is ``odom`` turned by ``R_P = Rz(beta) Ry(-alpha) Rz(-beta)``: a
rotation by alpha about the horizontal axis across the fall line, so a direction in the
plane of azimuth beta (in {P}) points up the fall line and its horizontal projection keeps
the azimuth beta in ``odom``.  The robot lives in {P}: the paper's {N} is {P}, the state's
``x_c, y_c`` and ``yaw`` are measured in it, and ``odom`` (gravity-aligned, z up) sees the
axle centre at ``R_P (x_c, y_c, 0)``, whose z is the height on the plane.  Gravity in {P} is
``-g (sin(alpha) cos(beta), sin(alpha) sin(beta), cos(alpha))``; in the chassis frame {C}
of yaw psi it is `gravity_in_chassis`.  Slope 0 is the paper's flat floor, {P} = ``odom``.

All functions are pure; ``xp`` is the namespace of the values (`twbmr_ros.core.xp`).
"""

from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np

from ..settings import (ANY_FINITE, InconsistentParametersError, Rule, setting,
                        validate_fields)
from ..xp import SCALAR

SLOPE_RANGE = Rule('>= 0 and < pi/2 (a plane the robot can stand on)',
                   lambda value: 0.0 <= value < 0.5 * math.pi, low=0.0, high=0.5 * math.pi)
"""The values of ``terrain.slope``: 0 (flat) up to, not including, a vertical wall."""

FRICTION_RANGE = Rule('> 0, or .inf; NaN refused', lambda value: value > 0.0,
                      infinite=True)
"""The values of ``terrain.friction`` and ``terrain.kinetic_friction``: no descriptor range
(a ROS range cannot hold ``inf``); the predicate decides."""


@dataclass(frozen=True)
class Terrain:
    """The ground of one robot: an inclined plane (SI units)."""

    slope: float = setting(0.0, 'rad', "the ground plane's inclination (0: the paper's flat "
                           'floor); applies at the next publish period with the robot at '
                           'its place on the plane, a reset starts it afresh on it',
                           SLOPE_RANGE, name='terrain.slope')
    """Inclination alpha of the plane (rad), 0 <= alpha < pi/2."""
    slope_direction: float = setting(0.0, 'rad', 'azimuth in odom of the steepest ascent '
                                     '(0: uphill along +x, pi/2: along +y); applies as '
                                     'terrain.slope does', ANY_FINITE,
                                     name='terrain.slope_direction')
    """Azimuth beta of the fall line's upward direction in odom (rad)."""
    friction: float = setting(math.inf, '', 'static friction coefficient mu between each '
                              'wheel and the ground: a wheel slips when it needs more than mu '
                              'times its normal force; .inf (the default, written .inf in a '
                              "YAML file and on a command line): no slip, the paper's model "
                              'exactly; applies as terrain.slope does', FRICTION_RANGE,
                              name='terrain.friction')
    """Static friction coefficient mu (1), > 0; ``inf``: the wheels never slip."""
    kinetic_friction: float = setting(math.inf, '', 'kinetic friction coefficient mu_k of a '
                                      'slipping wheel, <= terrain.friction; .inf (the '
                                      'default): equal to terrain.friction',
                                      FRICTION_RANGE, name='terrain.kinetic_friction')
    """Kinetic friction coefficient mu_k (1); ``inf``: equal to ``friction`` (see `kinetic`)."""

    def __post_init__(self):
        validate_fields(self)
        if math.isfinite(self.kinetic_friction) and self.kinetic_friction > self.friction:
            raise InconsistentParametersError(
                f'terrain.kinetic_friction ({self.kinetic_friction:g}) must not exceed '
                f'terrain.friction ({self.friction:g}): a slipping wheel cannot grip more than '
                'a rolling one; lower terrain.kinetic_friction or leave it .inf (= '
                'terrain.friction)')

    @property
    def kinetic(self) -> float:
        """Return mu_k in force: ``kinetic_friction``, or ``friction`` where it is ``inf``."""
        return min(self.kinetic_friction, self.friction)

    @property
    def slips(self) -> bool:
        """Return True if a wheel can slip on this ground (a finite ``friction``)."""
        return math.isfinite(self.friction)


class Plane(NamedTuple):
    """The ground as sines and cosines: floats for one robot, arrays (N,) for many."""

    sin_slope: object = 0.0
    """sin(alpha)."""
    cos_slope: object = 1.0
    """cos(alpha)."""
    cos_direction: object = 1.0
    """cos(beta)."""
    sin_direction: object = 0.0
    """sin(beta)."""


FLAT = Plane()
"""The paper's flat floor."""


def plane(terrain: Terrain) -> Plane:
    """Return the `Plane` of a `Terrain` (exactly `FLAT`'s numbers at slope 0, direction 0)."""
    alpha, beta = terrain.slope, terrain.slope_direction
    return Plane(math.sin(alpha), math.cos(alpha), math.cos(beta), math.sin(beta))


def is_flat(ground: Plane) -> bool:
    """
    Return whether the plane is level (slope 0) for every robot: floats or arrays (N,).

    The guard of the work only a slope needs (the flat floor skips it); cheap on a float, as
    it is asked at every sample.
    """
    slope = ground.sin_slope
    return not (slope.any() if isinstance(slope, np.ndarray) else slope)


def stack_planes(planes) -> Plane:
    """Return the `Plane` of N robots (a sequence of `Plane`) as one of arrays (N,)."""
    return Plane(*np.array(planes, dtype=float).T.copy())


def heading_terms(ground: Plane, sin_yaw, cos_yaw):
    """
    Return ``(cos(psi - beta), sin(psi - beta))``: the heading relative to the ascent.

    Parameters
    ----------
    ground : Plane
        The plane.
    sin_yaw, cos_yaw : float or ndarray
        sin(psi), cos(psi) of the chassis yaw psi in {P}.

    """
    return (cos_yaw * ground.cos_direction + sin_yaw * ground.sin_direction,
            sin_yaw * ground.cos_direction - cos_yaw * ground.sin_direction)


def gravity_in_chassis(ground: Plane, yaw, gravity, xp=SCALAR):
    """
    Return gravity's acceleration in the chassis frame {C} of yaw ``psi`` (m/s^2).

    Parameters
    ----------
    ground : Plane
        The plane.
    yaw : float or ndarray
        Chassis yaw psi in {P} (rad).
    gravity : float or ndarray
        g (m/s^2).
    xp : ScalarMath or ArrayMath
        The namespace of the values.

    Returns
    -------
    tuple
        ``(-g sin(alpha) cos(psi - beta), g sin(alpha) sin(psi - beta), -g cos(alpha))``
        along (c1 forward, c2 left, c3 the plane's normal).

    """
    along, across = heading_terms(ground, xp.sin(yaw), xp.cos(yaw))
    g_sin = gravity * ground.sin_slope
    return (-g_sin * along, g_sin * across, -gravity * ground.cos_slope)


def orientation(ground: Plane, xp=SCALAR):
    """
    Return the plane's orientation in ``odom``, ``R_P``, as a quaternion ``(x, y, z, w)``.

    A rotation by alpha about the axis ``(sin beta, -cos beta, 0)``; `FLAT` gives the
    identity ``(0, 0, 0, 1)`` exactly.
    """
    # the half angle's sine and cosine from cos(alpha) (alpha in [0, pi/2): both >= 0)
    half_sin = xp.sqrt(0.5 * (1.0 - ground.cos_slope))
    half_cos = xp.sqrt(0.5 * (1.0 + ground.cos_slope))
    return (ground.sin_direction * half_sin, -ground.cos_direction * half_sin, 0.0, half_cos)


def normal(ground: Plane):
    """Return the plane's unit normal in ``odom``: ``(-sin a cos b, -sin a sin b, cos a)``."""
    return (-ground.sin_slope * ground.cos_direction, -ground.sin_slope * ground.sin_direction,
            ground.cos_slope)


def to_odom(ground: Plane, x_p, y_p):
    """
    Return a point ``(x_p, y_p)`` of the plane (in {P}) in ``odom`` (m).

    Returns
    -------
    tuple
        ``(x, y, z)``; ``z`` is its height, ``sin(alpha) (x_p cos beta + y_p sin beta)``.

    """
    if is_flat(ground):                                   # {P} is odom
        return (x_p, y_p, 0.0 * x_p + 0.0)
    up = x_p * ground.cos_direction + y_p * ground.sin_direction       # along the ascent
    side = y_p * ground.cos_direction - x_p * ground.sin_direction     # across it
    level = up * ground.cos_slope
    return (level * ground.cos_direction - side * ground.sin_direction,
            level * ground.sin_direction + side * ground.cos_direction,
            up * ground.sin_slope)


def from_odom(ground: Plane, x, y):
    """
    Return the point of the plane above or below ``odom``'s ``(x, y)``, in {P} and its height.

    The inverse of `to_odom` for the horizontal position.  (A plane's point at odom's
    ``(x, y)``: every point has one, the slope being below pi/2.)

    Returns
    -------
    tuple
        ``(x_p, y_p, z)`` (m): the plane's coordinates and the height of the plane there.

    """
    if is_flat(ground):                                   # {P} is odom
        return (x, y, 0.0 * x + 0.0)
    level = x * ground.cos_direction + y * ground.sin_direction
    side = y * ground.cos_direction - x * ground.sin_direction
    up = level / ground.cos_slope
    return (up * ground.cos_direction - side * ground.sin_direction,
            up * ground.sin_direction + side * ground.cos_direction,
            up * ground.sin_slope)


def off_plane(ground: Plane, quaternion):
    """Return ``R_P^T q``: a quaternion ``(x, y, z, w)`` given in ``odom``, in {P} (floats)."""
    if is_flat(ground):
        return tuple(quaternion)
    inverse = tuple(-v for v in orientation(ground)[:3]) + (orientation(ground)[3],)
    return quaternion_product(inverse, quaternion)


def quaternion_product(a, b):
    """Return the quaternion product ``a b`` (both ``(x, y, z, w)``; floats or arrays)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def on_plane(ground: Plane, quaternion, xp=SCALAR):
    """
    Return ``R_P q``: a quaternion ``(x, y, z, w)`` given in {P}, in ``odom``.

    On a flat ground (every robot's slope 0) ``quaternion`` itself, unchanged.
    """
    if is_flat(ground):
        return tuple(quaternion)
    return quaternion_product(orientation(ground, xp), quaternion)
