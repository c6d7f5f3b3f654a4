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
Physical parameters of the robot and the one table of their names, defaults and ranges.

`RobotParams` is the single, validated, immutable description of a robot (Table 1 of
Kim & Kwon 2015).  `ROBOT_PARAMETERS` lists, for every field, the ROS parameter name, the
unit, the rule it must obey and its default (Table 2 of the paper; the paper gives no body
inertia or damping, so those defaults are ours).  The nodes declare their ``robot.*``
parameters from this table and build a `RobotParams` from the values; tests build
`RobotParams` directly.
"""

from dataclasses import dataclass, fields
import math
from typing import Callable, Optional, Tuple


class ParameterError(ValueError):
    """A parameter value breaks a rule; the message names the parameter and the rule."""


class NonFiniteParameterError(ParameterError):
    """A parameter is NaN or infinite."""


class OutOfRangeParameterError(ParameterError):
    """A parameter lies outside its allowed range."""


class InconsistentParametersError(ParameterError):
    """A combination of parameters is impossible (for example body inertias)."""


@dataclass(frozen=True)
class Rule:
    """The allowed range of one scalar parameter, as text and as a predicate."""

    text: str
    accepts: Callable[[float], bool]


POSITIVE = Rule('> 0', lambda v: v > 0.0)
NON_NEGATIVE = Rule('>= 0', lambda v: v >= 0.0)
ANY_FINITE = Rule('finite', lambda v: True)


def check_scalar(name: str, value: float, rule: Rule) -> float:
    """
    Return ``value`` as a float if it is finite and obeys ``rule``.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : float
        The value to check.
    rule : Rule
        The range rule.

    Returns
    -------
    float
        The checked value.

    Raises
    ------
    NonFiniteParameterError
        If the value is NaN or infinite.
    OutOfRangeParameterError
        If the value breaks the rule.

    """
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(value):
        raise NonFiniteParameterError(f'{name} must be finite, got {value}')
    if not rule.accepts(value):
        raise OutOfRangeParameterError(f'{name} must be {rule.text}, got {value}')
    return value


@dataclass(frozen=True)
class RobotParams:
    """
    Physical parameters of a two-wheeled inverted-pendulum robot (SI units).

    Construction validates every value; an invalid set raises a `ParameterError`
    subclass naming the parameter and the rule.  Instances are immutable.
    """

    wheel_distance: float = 0.59
    """Distance d between the two wheels along the axle (m)."""

    pendulum_length: float = 0.14
    """Distance l from the axle to the body's centre of mass (m)."""

    wheel_radius: float = 0.2
    """Wheel radius r (m)."""

    body_mass: float = 41.0
    """Mass m_B of the pendulum body, wheels excluded (kg)."""

    wheel_mass: float = 2.0
    """Mass m_W of each wheel (kg)."""

    wheel_inertia_axle: float = 0.04
    """Moment of inertia J of each wheel about its axle (kg m^2)."""

    wheel_inertia_vertical: float = 0.02
    """Moment of inertia K of each wheel about a vertical diameter (kg m^2)."""

    body_inertia: Tuple[float, float, float] = (1.2, 1.4, 2.5)
    """Principal moments of inertia (I1, I2, I3) of the body about {B}'s axes (kg m^2)."""

    axle_damping: float = 0.05
    """Viscous friction coefficient c_alpha of each wheel axle (N m s/rad)."""

    gravity: float = 9.81
    """Gravitational acceleration g (m/s^2)."""

    def __post_init__(self):
        for spec in ROBOT_PARAMETERS:
            if spec.field == 'body_inertia':
                continue
            object.__setattr__(self, spec.field,
                               check_scalar(spec.name, getattr(self, spec.field), spec.rule))
        inertia = self.body_inertia
        try:
            inertia = tuple(inertia)
        except TypeError:
            raise ParameterError(
                f'robot.body_inertia must be a list of 3 numbers [I1, I2, I3], got {inertia!r}'
            ) from None
        if len(inertia) != 3:
            raise ParameterError(
                f'robot.body_inertia must have 3 elements [I1, I2, I3], got {len(inertia)}')
        inertia = tuple(check_scalar(f'robot.body_inertia[{i}] (I{i + 1})', v, POSITIVE)
                        for i, v in enumerate(inertia))
        i1, i2, i3 = inertia
        # Principal moments of a rigid body obey the triangle inequality; a tolerance of
        # 1e-12 relative lets flat (planar) bodies through.
        tol = 1e-12 * (i1 + i2 + i3)
        for a, b, c, names in ((i1, i2, i3, 'I1 + I2 >= I3'), (i2, i3, i1, 'I2 + I3 >= I1'),
                               (i3, i1, i2, 'I3 + I1 >= I2')):
            if a + b < c - tol:
                raise InconsistentParametersError(
                    f'robot.body_inertia {list(inertia)} is physically impossible: principal '
                    f'moments of inertia must satisfy {names} (triangle inequality)')
        object.__setattr__(self, 'body_inertia', inertia)

    def replace(self, **changes) -> 'RobotParams':
        """Return a copy with some fields changed (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return RobotParams(**values)


@dataclass(frozen=True)
class ParameterSpec:
    """One ROS parameter: its name, the dataclass field, unit, rule and description."""

    name: str
    field: str
    unit: str
    rule: Rule
    description: str

    @property
    def default(self):
        """Return the default value, taken from the dataclass (one source of truth)."""
        value = getattr(RobotParams(), self.field)
        return list(value) if isinstance(value, tuple) else value


ROBOT_PARAMETERS = (
    ParameterSpec('robot.wheel_distance', 'wheel_distance', 'm', POSITIVE,
                  'distance d between the two wheels'),
    ParameterSpec('robot.pendulum_length', 'pendulum_length', 'm', POSITIVE,
                  'distance l from the axle to the body centre of mass'),
    ParameterSpec('robot.wheel_radius', 'wheel_radius', 'm', POSITIVE, 'wheel radius r'),
    ParameterSpec('robot.body_mass', 'body_mass', 'kg', POSITIVE,
                  'mass m_B of the pendulum body (wheels excluded)'),
    ParameterSpec('robot.wheel_mass', 'wheel_mass', 'kg', POSITIVE, 'mass m_W of each wheel'),
    ParameterSpec('robot.wheel_inertia_axle', 'wheel_inertia_axle', 'kg m^2', POSITIVE,
                  'moment of inertia J of each wheel about its axle'),
    ParameterSpec('robot.wheel_inertia_vertical', 'wheel_inertia_vertical', 'kg m^2', POSITIVE,
                  'moment of inertia K of each wheel about a vertical diameter'),
    ParameterSpec('robot.body_inertia', 'body_inertia', 'kg m^2', POSITIVE,
                  'principal moments of inertia [I1, I2, I3] of the body about the body frame '
                  '{B} axes; each > 0 and obeying the triangle inequality'),
    ParameterSpec('robot.axle_damping', 'axle_damping', 'N m s/rad', NON_NEGATIVE,
                  'viscous friction coefficient c_alpha of each wheel axle'),
    ParameterSpec('robot.gravity', 'gravity', 'm/s^2', POSITIVE,
                  'gravitational acceleration g'),
)
"""The ``robot.*`` parameters shared by both nodes, in the order of INTERFACE.md."""


@dataclass(frozen=True)
class Setting:
    """
    One configurable value of a node: the single place its name, default and rule live.

    The nodes turn these into ROS parameters with descriptors; the core's ``*_from_mapping``
    builders validate values by these names.
    """

    name: str
    default: object
    unit: str
    description: str
    rule: str = ''
    read_only: bool = False
    float_range: Optional[Tuple[float, float]] = None


def robot_settings(read_only: bool) -> Tuple[Setting, ...]:
    """Return the shared ``robot.*`` parameters as settings (from `ROBOT_PARAMETERS`)."""
    return tuple(Setting(spec.name, spec.default, spec.unit, spec.description,
                         rule=spec.rule.text, read_only=read_only)
                 for spec in ROBOT_PARAMETERS)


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
    kwargs = {}
    for spec in ROBOT_PARAMETERS:
        if spec.name in values:
            kwargs[spec.field] = values[spec.name]
    return RobotParams(**kwargs)
