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
The URDF of the robot, built from `RobotParams` so that it never disagrees with the dynamics.

The tree (every link name carries ``frame_prefix``; joint names do not)::

    base_link                  on the ground under the axle centre, x forward, y left, z up
    |- body_pitch_joint        revolute about y at the axle (0, 0, r); position = pitch theta
    |  `- body_link            the pendulum body {B}; centre of mass at (0, 0, l)
    |     `- imu_joint         fixed at (0, 0, l), rpy 0
    |        `- imu_link       {B} at the centre of mass: the frame of the ``imu`` topic
    |- left_wheel_joint        continuous about y at (0, +d/2, r)
    |  `- left_wheel_link
    `- right_wheel_joint       continuous about y at (0, -d/2, r)
       `- right_wheel_link

base_link is the chassis frame {C} of the paper: the odometry publishes it at z = 0 with the
yaw psi only.  The wheel joints hang from it, not from the pitching body, because the wheel
angles of eq. (6) (``joint_states``) are measured relative to {C}.  A positive pitch leans
the body forward (+x), a positive wheel angle rolls the robot forward: both joints turn
about +y, so the orientation of imu_link in the world is Rz(psi) Ry(theta), as
`twbmr_ros.core.physics.ideal_sensors.body_orientation`.

Masses and inertias are exactly those of `RobotParams`; the axle damping c_alpha acts on the
wheel rate relative to the pitching body, which is the rate of no joint of this tree, so it
is not written as a joint ``<dynamics>`` (it would be applied to the wrong rate); gravity is
not part of a URDF.  The geometry (a box for the body, two cylinders for the wheels) is only
for display and simple collision checks; see `BODY_BOX_DEPTH_PER_RADIUS` and the other
constants for the sizes.

This module never imports rclpy.
"""

import math
from typing import Sequence
import xml.etree.ElementTree as ET

from .robot import RobotParams

BODY_LINK = 'body_link'
"""Name (before ``frame_prefix``) of the pendulum body's link, {B} with origin at the axle."""
LEFT_WHEEL_LINK = 'left_wheel_link'
"""Name (before ``frame_prefix``) of the left wheel's link."""
RIGHT_WHEEL_LINK = 'right_wheel_link'
"""Name (before ``frame_prefix``) of the right wheel's link."""
BODY_PITCH_JOINT = 'body_pitch_joint'
"""Revolute joint base_link -> body_link; its position is the pitch theta (rad)."""
LEFT_WHEEL_JOINT = 'left_wheel_joint'
"""Continuous joint base_link -> left_wheel_link; position gamma_L of eq. (6) (rad)."""
RIGHT_WHEEL_JOINT = 'right_wheel_joint'
"""Continuous joint base_link -> right_wheel_link; position gamma_R of eq. (6) (rad)."""
IMU_JOINT = 'imu_joint'
"""Fixed joint body_link -> imu_link at the body's centre of mass."""

PITCH_LIMIT = 0.5 * math.pi
"""Limit of body_pitch_joint (rad), +-: the body lies on the ground there."""
JOINT_VELOCITY_LIMIT = 100.0
"""
``velocity`` of the ``<limit>`` of every moving joint (rad/s).

URDF requires it in a ``<limit>``; the simulator enforces no speed limit, so it is a generous
bound (20 m/s on wheels of 0.2 m) far above anything the controller commands (its default
``max_speed`` 2.5 m/s is 12.5 rad/s of the wheels), which no tool reading it should clip.
"""
BODY_BOX_DEPTH_PER_RADIUS = 1.0
"""Body box depth along x, per wheel radius r: depth = r (m)."""
BODY_BOX_WIDTH_PER_DISTANCE = 0.6
"""Body box width along y, per wheel distance d: width = 0.6 d (m), clear of the wheels."""
BODY_BOX_HEIGHT_PER_LENGTH = 2.0
"""Body box height along z, per pendulum length l: from the axle to 2 l (m)."""
WHEEL_WIDTH_PER_DISTANCE = 0.1
"""Wheel cylinder width per wheel distance d (the wheel width is min(0.06 m, 0.1 d))."""
MAX_WHEEL_WIDTH = 0.06
"""Largest wheel cylinder width (m)."""

BODY_MATERIAL = ('twbmr_body', (0.25, 0.45, 0.75, 1.0))
"""Name and RGBA colour of the body's visual."""
WHEEL_MATERIAL = ('twbmr_wheel', (0.1, 0.1, 0.1, 1.0))
"""Name and RGBA colour of the wheels' visuals."""


class DescriptionError(ValueError):
    """An argument of `robot_description` is invalid; the message names the argument."""


class InvalidRobotParamsError(DescriptionError, TypeError):
    """``params`` is not a `RobotParams`."""


class InvalidFrameNameError(DescriptionError):
    """A frame name or the frame prefix is not a usable tf2 frame id."""


class FrameNameClashError(DescriptionError):
    """Two links of the description would get the same name."""


class InvalidRobotNameError(DescriptionError):
    """The robot name is empty or not a plain name."""


class InvalidTorqueLimitError(DescriptionError):
    """``max_wheel_torque`` is not a finite number > 0."""


def _check_name_text(argument: str, value, error, allow_empty: bool, allow_slash: bool) -> str:
    """Return ``value`` if it is a printable string without white space (and leading '/')."""
    if not isinstance(value, str):
        raise error(f'{argument} must be a string, got {value!r}')
    if not value and not allow_empty:
        raise error(f'{argument} must not be empty')
    if not allow_slash and value.startswith('/'):
        raise error(f'{argument} must not start with "/" (tf2 frame ids have no leading '
                    f'slash), got {value!r}')
    if any(c.isspace() or not c.isprintable() for c in value):
        raise error(f'{argument} must not contain white space or control characters, '
                    f'got {value!r}')
    return value


def _check_torque(value) -> float:
    """Return ``max_wheel_torque`` as a float if it is a finite number > 0 (N m)."""
    if isinstance(value, bool):
        raise InvalidTorqueLimitError(f'max_wheel_torque must be a number, got {value!r}')
    try:
        torque = float(value)
    except (TypeError, ValueError):
        raise InvalidTorqueLimitError(
            f'max_wheel_torque must be a number, got {value!r}') from None
    if not math.isfinite(torque):
        raise InvalidTorqueLimitError(f'max_wheel_torque must be finite, got {torque}')
    if torque <= 0.0:
        raise InvalidTorqueLimitError(f'max_wheel_torque must be > 0, got {torque}')
    return torque


def _num(value: float) -> str:
    """Format a number with repr(), which round-trips a float exactly."""
    return repr(float(value))


def _vec(values: Sequence[float]) -> str:
    """Format a vector as space-separated repr() floats."""
    return ' '.join(_num(v) for v in values)


def _origin(parent: ET.Element, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> ET.Element:
    """Append ``<origin xyz rpy>`` (m, rad) to ``parent``."""
    return ET.SubElement(parent, 'origin', xyz=_vec(xyz), rpy=_vec(rpy))


def _inertial(link: ET.Element, mass: float, diagonal, xyz) -> None:
    """Append an ``<inertial>`` with principal moments ``diagonal`` (kg m^2) at ``xyz`` (m)."""
    inertial = ET.SubElement(link, 'inertial')
    _origin(inertial, xyz)
    ET.SubElement(inertial, 'mass', value=_num(mass))
    ixx, iyy, izz = diagonal
    ET.SubElement(inertial, 'inertia', ixx=_num(ixx), ixy=_num(0.0), ixz=_num(0.0),
                  iyy=_num(iyy), iyz=_num(0.0), izz=_num(izz))


def _shape(link: ET.Element, tag: str, shape: str, attributes, xyz, rpy,
           material: str = '') -> None:
    """Append a ``<visual>`` or ``<collision>`` with one geometric primitive."""
    element = ET.SubElement(link, tag)
    _origin(element, xyz, rpy)
    geometry = ET.SubElement(element, 'geometry')
    ET.SubElement(geometry, shape, attributes)
    if material:
        ET.SubElement(element, 'material', name=material)


def _joint(robot: ET.Element, name: str, joint_type: str, parent: str, child: str, xyz,
           axis=None, limit=None) -> None:
    """Append a ``<joint>``; ``limit`` is a mapping of the ``<limit>`` attributes."""
    joint = ET.SubElement(robot, 'joint', name=name, type=joint_type)
    ET.SubElement(joint, 'parent', link=parent)
    ET.SubElement(joint, 'child', link=child)
    _origin(joint, xyz)
    if axis is not None:
        ET.SubElement(joint, 'axis', xyz=_vec(axis))
    if limit is not None:
        ET.SubElement(joint, 'limit', {key: _num(value) for key, value in limit.items()})


def robot_description(params: RobotParams, frame_prefix: str = '',
                      base_frame: str = 'base_link', imu_frame: str = 'imu_link',
                      max_wheel_torque: float = 20.0, name: str = 'twbmr') -> str:
    """
    Build the URDF of the robot from its parameters.

    Parameters
    ----------
    params : RobotParams
        The robot (SI units).  Lengths d, l, r (m), masses m_B, m_W (kg), inertias J, K and
        (I1, I2, I3) (kg m^2) go into the URDF unchanged; damping and gravity do not.
    frame_prefix : str
        Prepended to every link name (for example ``'robot1/'``); may be empty.  Joint names
        are not prefixed.
    base_frame : str
        Name of the root link (before the prefix): the chassis frame on the ground under the
        axle centre, as the odometry publishes it.
    imu_frame : str
        Name of the IMU link (before the prefix), fixed at the body's centre of mass.
    max_wheel_torque : float
        Motor torque limit (N m): the ``effort`` of each wheel joint; the body pitch joint
        gets twice this (both motors react on the body).
    name : str
        The ``<robot name>``.

    Returns
    -------
    str
        The URDF XML text, pretty-printed, every number written with repr() so that it
        parses back to the identical float.

    Raises
    ------
    InvalidRobotParamsError
        If ``params`` is not a `RobotParams`.
    InvalidFrameNameError
        If a frame name is empty, not a string, starts with '/' or holds white space (the
        prefix may be empty).
    FrameNameClashError
        If ``base_frame`` or ``imu_frame`` equals another link's name.
    InvalidRobotNameError
        If ``name`` is empty, not a string or holds white space.
    InvalidTorqueLimitError
        If ``max_wheel_torque`` is not a finite number > 0.

    """
    if not isinstance(params, RobotParams):
        raise InvalidRobotParamsError(
            f'params must be a RobotParams, got {type(params).__name__}')
    prefix = _check_name_text('frame_prefix', frame_prefix, InvalidFrameNameError,
                              allow_empty=True, allow_slash=False)
    base = _check_name_text('base_frame', base_frame, InvalidFrameNameError,
                            allow_empty=False, allow_slash=False)
    imu = _check_name_text('imu_frame', imu_frame, InvalidFrameNameError,
                           allow_empty=False, allow_slash=False)
    fixed_links = (BODY_LINK, LEFT_WHEEL_LINK, RIGHT_WHEEL_LINK)
    for argument, value in (('base_frame', base), ('imu_frame', imu)):
        if value in fixed_links:
            raise FrameNameClashError(
                f'{argument} {value!r} is the name of another link of the robot '
                f'({", ".join(fixed_links)})')
    if base == imu:
        raise FrameNameClashError(f'base_frame and imu_frame must differ, both are {base!r}')
    robot_name = _check_name_text('name', name, InvalidRobotNameError,
                                  allow_empty=False, allow_slash=True)
    torque = _check_torque(max_wheel_torque)

    d, l_, r = params.wheel_distance, params.pendulum_length, params.wheel_radius
    i1, i2, i3 = params.body_inertia
    j, k = params.wheel_inertia_axle, params.wheel_inertia_vertical
    box = (BODY_BOX_DEPTH_PER_RADIUS * r, BODY_BOX_WIDTH_PER_DISTANCE * d,
           BODY_BOX_HEIGHT_PER_LENGTH * l_)
    wheel_width = min(MAX_WHEEL_WIDTH, WHEEL_WIDTH_PER_DISTANCE * d)
    base_link, body_link, imu_link = prefix + base, prefix + BODY_LINK, prefix + imu

    robot = ET.Element('robot', name=robot_name)
    robot.append(ET.Comment(
        ' Generated by twbmr_ros.core.physics.description from the robot parameters; '
        'do not edit. '))
    for material, rgba in (BODY_MATERIAL, WHEEL_MATERIAL):
        ET.SubElement(ET.SubElement(robot, 'material', name=material), 'color',
                      rgba=_vec(rgba))

    # The root: no inertial (KDL ignores, and warns about, an inertia on the root link).
    ET.SubElement(robot, 'link', name=base_link)

    body = ET.SubElement(robot, 'link', name=body_link)
    _inertial(body, params.body_mass, (i1, i2, i3), (0.0, 0.0, l_))
    box_size = {'size': _vec(box)}
    _shape(body, 'visual', 'box', box_size, (0.0, 0.0, l_), (0.0, 0.0, 0.0), BODY_MATERIAL[0])
    _shape(body, 'collision', 'box', box_size, (0.0, 0.0, l_), (0.0, 0.0, 0.0))
    _joint(robot, BODY_PITCH_JOINT, 'revolute', base_link, body_link, (0.0, 0.0, r),
           axis=(0.0, 1.0, 0.0),
           limit={'lower': -PITCH_LIMIT, 'upper': PITCH_LIMIT, 'effort': 2.0 * torque,
                  'velocity': JOINT_VELOCITY_LIMIT})

    cylinder = {'radius': _num(r), 'length': _num(wheel_width)}
    for link_name, joint_name, side in ((LEFT_WHEEL_LINK, LEFT_WHEEL_JOINT, 1.0),
                                        (RIGHT_WHEEL_LINK, RIGHT_WHEEL_JOINT, -1.0)):
        wheel = ET.SubElement(robot, 'link', name=prefix + link_name)
        _inertial(wheel, params.wheel_mass, (k, j, k), (0.0, 0.0, 0.0))
        # A URDF cylinder's axis is z; rotated by roll pi/2 it lies along the axle, y.
        _shape(wheel, 'visual', 'cylinder', cylinder, (0.0, 0.0, 0.0),
               (0.5 * math.pi, 0.0, 0.0), WHEEL_MATERIAL[0])
        _shape(wheel, 'collision', 'cylinder', cylinder, (0.0, 0.0, 0.0),
               (0.5 * math.pi, 0.0, 0.0))
        _joint(robot, joint_name, 'continuous', base_link, prefix + link_name,
               (0.0, side * 0.5 * d, r), axis=(0.0, 1.0, 0.0),
               limit={'effort': torque, 'velocity': JOINT_VELOCITY_LIMIT})

    ET.SubElement(robot, 'link', name=imu_link)
    _joint(robot, IMU_JOINT, 'fixed', body_link, imu_link, (0.0, 0.0, l_))

    ET.indent(robot, space='  ')
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding='unicode') + '\n'
