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
Physical parameters of the robot: `RobotParams`, the one table of their names and rules.

`RobotParams` is the single, validated, immutable description of a robot (Table 1 of
Kim & Kwon 2015).  Each field is a setting (`twbmr_ros.core.settings.setting`): the ROS
parameter name, the unit, the rule and the default (Table 2 of the paper; the paper gives no
body inertia or damping, so those defaults are ours) are declared on the field.  The nodes
declare their ``robot.*`` parameters from `ROBOT_PARAMETERS` and build a `RobotParams` from
the values; tests build `RobotParams` directly.
"""

from dataclasses import dataclass, replace
from typing import NamedTuple, Sequence, Tuple

import numpy as np

from ..settings import (build, InconsistentParametersError, NON_NEGATIVE,
                        NonFiniteParameterError, OutOfRangeParameterError, ParameterError,
                        POSITIVE, setting, specs, validate_fields)

__all__ = ['InconsistentParametersError', 'NonFiniteParameterError', 'OutOfRangeParameterError',
           'ParameterError', 'ROBOT_PARAMETERS', 'robot_params_from_mapping', 'RobotArrays',
           'RobotParams', 'stack_robot_params']


@dataclass(frozen=True)
class RobotParams:
    """
    Physical parameters of a two-wheeled inverted-pendulum robot (SI units).

    Construction validates every value; an invalid set raises a `ParameterError`
    subclass naming the parameter and the rule.  Instances are immutable.
    """

    wheel_distance: float = setting(0.59, 'm', 'distance d between the two wheels', POSITIVE,
                                    name='robot.wheel_distance')
    """Distance d between the two wheels along the axle (m)."""

    pendulum_length: float = setting(0.14, 'm', 'distance l from the axle to the body centre '
                                     'of mass', POSITIVE, name='robot.pendulum_length')
    """Distance l from the axle to the body's centre of mass (m)."""

    wheel_radius: float = setting(0.2, 'm', 'wheel radius r', POSITIVE,
                                  name='robot.wheel_radius')
    """Wheel radius r (m)."""

    body_mass: float = setting(41.0, 'kg', 'mass m_B of the pendulum body (wheels excluded)',
                               POSITIVE, name='robot.body_mass')
    """Mass m_B of the pendulum body, wheels excluded (kg)."""

    wheel_mass: float = setting(2.0, 'kg', 'mass m_W of each wheel', POSITIVE,
                                name='robot.wheel_mass')
    """Mass m_W of each wheel (kg)."""

    wheel_inertia_axle: float = setting(0.04, 'kg m^2', 'moment of inertia J of each wheel '
                                        'about its axle', POSITIVE,
                                        name='robot.wheel_inertia_axle')
    """Moment of inertia J of each wheel about its axle (kg m^2)."""

    wheel_inertia_vertical: float = setting(0.02, 'kg m^2', 'moment of inertia K of each '
                                            'wheel about a vertical diameter', POSITIVE,
                                            name='robot.wheel_inertia_vertical')
    """Moment of inertia K of each wheel about a vertical diameter (kg m^2)."""

    body_inertia: Tuple[float, float, float] = setting(
        (1.2, 1.4, 2.5), 'kg m^2', 'principal moments of inertia [I1, I2, I3] of the body '
        'about the body frame {B} axes; each > 0 and obeying the triangle inequality',
        POSITIVE, name='robot.body_inertia', length=3, element_names=('I1', 'I2', 'I3'))
    """Principal moments of inertia (I1, I2, I3) of the body about {B}'s axes (kg m^2)."""

    axle_damping: float = setting(0.05, 'N m s/rad', 'viscous friction coefficient c_alpha '
                                  'of each wheel axle', NON_NEGATIVE, name='robot.axle_damping')
    """Viscous friction coefficient c_alpha of each wheel axle (N m s/rad)."""

    gravity: float = setting(9.81, 'm/s^2', 'gravitational acceleration g', POSITIVE,
                             name='robot.gravity')
    """Gravitational acceleration g (m/s^2)."""

    def __post_init__(self):
        validate_fields(self)
        i1, i2, i3 = self.body_inertia
        # Principal moments of a rigid body obey the triangle inequality; a tolerance of
        # 1e-12 relative lets flat (planar) bodies through.
        tol = 1e-12 * (i1 + i2 + i3)
        for a, b, c, names in ((i1, i2, i3, 'I1 + I2 >= I3'), (i2, i3, i1, 'I2 + I3 >= I1'),
                               (i3, i1, i2, 'I3 + I1 >= I2')):
            if a + b < c - tol:
                raise InconsistentParametersError(
                    f'robot.body_inertia {list(self.body_inertia)} is physically impossible: '
                    f'principal moments of inertia must satisfy {names} (triangle '
                    'inequality)')

    @property
    def inertia_difference(self) -> float:
        """Return ``k = I3 - I1 - m_B l^2`` of Appendix A (kg m^2); its sign is Case 1/2."""
        i1, _, i3 = self.body_inertia
        return i3 - i1 - self.body_mass * self.pendulum_length * self.pendulum_length

    def replace(self, **changes) -> 'RobotParams':
        """Return a copy with some fields changed (validated again)."""
        return replace(self, **changes)


ROBOT_PARAMETERS = specs(RobotParams)
"""The ``robot.*`` parameters shared by both nodes, in the order of the interface table."""


def robot_params_from_mapping(values) -> RobotParams:
    """
    Build `RobotParams` from a mapping of ROS parameter names to values.

    Parameters
    ----------
    values : Mapping[str, object]
        ``{'robot.wheel_radius': 0.2, ...}``; missing names take their defaults.

    Returns
    -------
    RobotParams
        The validated parameters.

    """
    return build(RobotParams, values)


class RobotArrays(NamedTuple):
    """
    The parameters the sensors and the estimator read, of N robots at once (`ARRAY`).

    Each field an array of shape (N,), in the units of the `RobotParams` field of its name.
    """

    wheel_radius: np.ndarray
    """r (m)."""
    wheel_distance: np.ndarray
    """d (m)."""
    pendulum_length: np.ndarray
    """l (m)."""
    gravity: np.ndarray
    """g (m/s^2)."""


def stack_robot_params(robots: Sequence[RobotParams]) -> RobotArrays:
    """Return the `RobotArrays` of N robots, robot i in element i."""
    return RobotArrays(*(np.array([float(getattr(robot, name)) for robot in robots])
                         for name in RobotArrays._fields))
