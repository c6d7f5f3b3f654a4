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
Tests of the URDF built from the robot parameters (no ROS).

The URDF is parsed with urdf_parser_py (the parser ROS 1/2 tools use in Python), strictly: any
warning of the parser (an unknown tag or attribute) fails the test.  Expectations are written
from the parameters and the model's coefficients, never from the URDF text; the kinematics
are composed here from the parsed joint origins and axes.
"""

from dataclasses import fields
import math
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

from helpers import rot_x, rot_y, rot_z
import numpy as np
import pytest

from twbmr_ros.core.physics.description import (DescriptionError, FrameNameClashError,
                                                InvalidFrameNameError, InvalidRobotNameError,
                                                InvalidRobotParamsError, InvalidTorqueLimitError,
                                                robot_description)
from twbmr_ros.core.physics.ideal_sensors import body_orientation
from twbmr_ros.core.physics.model import coefficients, State, wheel_angles
from twbmr_ros.core.physics.robot import RobotParams
from urdf_parser_py import urdf as urdf_parser
from urdf_parser_py.xml_reflection import core as xml_reflection

DEFAULT = RobotParams()
CHANGED = RobotParams(wheel_distance=0.47, pendulum_length=0.31, wheel_radius=0.125,
                      body_mass=23.5, wheel_mass=1.3, wheel_inertia_axle=0.011,
                      wheel_inertia_vertical=0.0067, body_inertia=(0.9, 0.7, 0.5),
                      axle_damping=0.2, gravity=9.7)
"""Every parameter different from the defaults."""


def random_params(seed):
    """Random valid robots; body inertias of a random uniform box (triangle inequality)."""
    rng = np.random.default_rng(seed)
    m_b = rng.uniform(5.0, 80.0)
    a, b, c = rng.uniform(0.1, 0.8, 3)
    return RobotParams(
        wheel_distance=rng.uniform(0.2, 1.0), pendulum_length=rng.uniform(0.05, 0.8),
        wheel_radius=rng.uniform(0.05, 0.4), body_mass=m_b, wheel_mass=rng.uniform(0.2, 5.0),
        wheel_inertia_axle=rng.uniform(0.001, 0.1),
        wheel_inertia_vertical=rng.uniform(0.001, 0.05),
        body_inertia=(m_b * (b * b + c * c) / 12.0, m_b * (a * a + c * c) / 12.0,
                      m_b * (a * a + b * b) / 12.0))


PARAM_SETS = [DEFAULT, CHANGED] + [random_params(seed) for seed in range(3)]
PARAM_IDS = ['default', 'changed'] + [f'random{seed}' for seed in range(3)]
FRAME_SETS = [
    {},
    {'frame_prefix': 'robot1/'},
    {'frame_prefix': 'r2_', 'base_frame': 'chassis', 'imu_frame': 'imu'},
]
FRAME_IDS = ['default_frames', 'prefix', 'prefix_and_names']


@pytest.fixture
def parse(monkeypatch):
    """Return a strict parser: any warning of urdf_parser_py fails the test."""
    def fail(message):
        raise AssertionError(f'urdf_parser_py: {message}')

    monkeypatch.setattr(xml_reflection, 'on_error', fail)
    return urdf_parser.URDF.from_xml_string


def frames(options):
    prefix = options.get('frame_prefix', '')
    return (prefix, prefix + options.get('base_frame', 'base_link'),
            prefix + options.get('imu_frame', 'imu_link'))


# --------------------------------------------------------------------------------------------
# Kinematics composed from the parsed joints
# --------------------------------------------------------------------------------------------

def pose_matrix(origin):
    """4x4 transform of a URDF <origin> (rpy: fixed-axis roll, pitch, yaw = Rz Ry Rx)."""
    t = np.eye(4)
    if origin is not None:
        roll, pitch, yaw = origin.rpy
        t[:3, :3] = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
        t[:3, 3] = origin.xyz
    return t


def axis_rotation(axis, angle):
    """4x4 rotation by ``angle`` about the unit ``axis`` (Rodrigues)."""
    u = np.asarray(axis, dtype=float)
    assert np.linalg.norm(u) == pytest.approx(1.0, abs=1e-15)
    skew = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    t = np.eye(4)
    t[:3, :3] = np.eye(3) + math.sin(angle) * skew + (1.0 - math.cos(angle)) * skew @ skew
    return t


def forward_kinematics(robot, positions):
    """Return every link's transform in the root link's frame at ``positions`` (rad)."""
    result = {robot.get_root(): np.eye(4)}

    def visit(link):
        for joint_name, child in robot.child_map.get(link, []):
            joint = robot.joint_map[joint_name]
            t = result[link] @ pose_matrix(joint.origin)
            if joint.type in ('revolute', 'continuous'):
                t = t @ axis_rotation(joint.axis, positions.get(joint_name, 0.0))
            else:
                assert joint.type == 'fixed' and joint_name not in positions
            result[child] = t
            visit(child)

    visit(robot.get_root())
    return result


def inertia_about(robot, positions, point):
    """Inertia tensor (kg m^2) of the whole robot about ``point`` of the root frame."""
    total = np.zeros((3, 3))
    fk = forward_kinematics(robot, positions)
    for link in robot.links:
        if link.inertial is None:
            continue
        com = fk[link.name] @ pose_matrix(link.inertial.origin)
        rot, p = com[:3, :3], com[:3, 3] - point
        m = link.inertial.mass
        total += (rot @ link.inertial.inertia.to_matrix() @ rot.T
                  + m * (p @ p * np.eye(3) - np.outer(p, p)))
    return total


def quaternion_matrix(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


# --------------------------------------------------------------------------------------------
# Structure: links, joints, origins, axes, limits and inertials equal the parameters
# --------------------------------------------------------------------------------------------

def expected_joints(params, prefix, base, imu, torque):
    d, l_, r = params.wheel_distance, params.pendulum_length, params.wheel_radius
    half_pi = math.pi / 2
    return {
        'body_pitch_joint': ('revolute', base, prefix + 'body_link', [0.0, 0.0, r],
                             [0.0, 1.0, 0.0], (-half_pi, half_pi, 2 * torque, 100.0)),
        'left_wheel_joint': ('continuous', base, prefix + 'left_wheel_link', [0.0, d / 2, r],
                             [0.0, 1.0, 0.0], (None, None, torque, 100.0)),
        'right_wheel_joint': ('continuous', base, prefix + 'right_wheel_link',
                              [0.0, -d / 2, r], [0.0, 1.0, 0.0], (None, None, torque, 100.0)),
        'imu_joint': ('fixed', prefix + 'body_link', imu, [0.0, 0.0, l_], None, None),
    }


def principal(ixx, iyy, izz):
    return {'ixx': ixx, 'iyy': iyy, 'izz': izz, 'ixy': 0.0, 'ixz': 0.0, 'iyz': 0.0}


def expected_inertials(params, prefix):
    i1, i2, i3 = params.body_inertia
    j, k = params.wheel_inertia_axle, params.wheel_inertia_vertical
    wheel = (params.wheel_mass, [0.0, 0.0, 0.0], principal(k, j, k))
    return {
        prefix + 'body_link': (params.body_mass, [0.0, 0.0, params.pendulum_length],
                               principal(i1, i2, i3)),
        prefix + 'left_wheel_link': wheel,
        prefix + 'right_wheel_link': wheel,
    }


def check_matches(robot, params, options, torque=20.0):
    """Assert that the parsed ``robot`` is exactly the one of ``params`` (exact floats)."""
    prefix, base, imu = frames(options)
    joints = expected_joints(params, prefix, base, imu, torque)
    inertials = expected_inertials(params, prefix)

    assert sorted(link.name for link in robot.links) == sorted(
        [base, imu] + [prefix + n for n in ('body_link', 'left_wheel_link', 'right_wheel_link')])
    assert robot.get_root() == base
    assert sorted(joint.name for joint in robot.joints) == sorted(joints)

    for joint in robot.joints:
        joint_type, parent, child, xyz, axis, limit = joints[joint.name]
        assert (joint.type, joint.parent, joint.child) == (joint_type, parent, child), joint.name
        assert joint.origin.xyz == xyz and joint.origin.rpy == [0.0, 0.0, 0.0], joint.name
        assert joint.axis == axis, joint.name
        if limit is None:
            assert joint.limit is None, joint.name
        else:
            lower, upper, effort, velocity = limit
            assert (joint.limit.effort, joint.limit.velocity) == (effort, velocity), joint.name
            if lower is not None:
                assert (joint.limit.lower, joint.limit.upper) == (lower, upper), joint.name
        assert joint.dynamics is None and joint.mimic is None, joint.name

    for link in robot.links:
        if link.name not in inertials:
            assert link.inertial is None, link.name     # base_link (root, KDL) and imu_link
            assert not link.visuals and not link.collisions, link.name
            continue
        mass, xyz, inertia = inertials[link.name]
        assert link.inertial.mass == mass, link.name
        assert link.inertial.origin.xyz == xyz, link.name
        assert link.inertial.origin.rpy == [0.0, 0.0, 0.0], link.name
        assert {key: getattr(link.inertial.inertia, key) for key in inertia} == inertia, \
            link.name


@pytest.mark.parametrize('params', PARAM_SETS, ids=PARAM_IDS)
@pytest.mark.parametrize('options', FRAME_SETS, ids=FRAME_IDS)
def test_links_joints_and_inertials_equal_the_parameters(parse, params, options):
    check_matches(parse(robot_description(params, **options)), params, options)


def test_max_wheel_torque_sets_the_effort_limits(parse):
    robot = parse(robot_description(DEFAULT, max_wheel_torque=7.25))
    check_matches(robot, DEFAULT, {}, torque=7.25)
    assert robot.joint_map['body_pitch_joint'].limit.effort == 14.5
    assert robot.joint_map['left_wheel_joint'].limit.effort == 7.25


def test_robot_name(parse):
    assert parse(robot_description(DEFAULT)).name == 'twbmr'
    assert parse(robot_description(DEFAULT, name='robot_7')).name == 'robot_7'


CHANGES = [(f.name, getattr(CHANGED, f.name)) for f in fields(RobotParams)]


@pytest.mark.parametrize('field, value', CHANGES, ids=[c[0] for c in CHANGES])
def test_each_parameter_changes_the_urdf_accordingly(parse, field, value):
    params = DEFAULT.replace(**{field: value})
    text = robot_description(params)
    check_matches(parse(text), params, {})
    if field in ('axle_damping', 'gravity'):
        # Not part of a URDF: the damping acts on the wheel rate relative to the pitching
        # body, which is no joint's rate; gravity belongs to the world.
        assert text == robot_description(DEFAULT)
    else:
        assert text != robot_description(DEFAULT)


def test_floats_round_trip_exactly(parse):
    params = RobotParams(wheel_distance=0.1 + 0.2, pendulum_length=1.0 / 3.0,
                         wheel_radius=math.pi / 17.0, body_mass=math.e * 10.0,
                         wheel_mass=2.0 / 7.0, wheel_inertia_axle=1e-3 / 3.0,
                         wheel_inertia_vertical=1.0 / 3e5, body_inertia=(0.7, 0.8, 1.0 / 0.9))
    robot = parse(robot_description(params, max_wheel_torque=1.0 / 3.0))
    check_matches(robot, params, {}, torque=1.0 / 3.0)
    assert robot.joint_map['left_wheel_joint'].origin.xyz[1] == 0.30000000000000004 / 2


@pytest.mark.parametrize('options', FRAME_SETS, ids=FRAME_IDS)
def test_tree_is_valid(parse, options):
    text = robot_description(CHANGED, **options)
    robot = parse(text)
    prefix, base, imu = frames(options)
    names = [link.name for link in robot.links]
    assert len(names) == len(set(names)) == 5
    assert len({joint.name for joint in robot.joints}) == len(robot.joints) == 4
    children = [joint.child for joint in robot.joints]
    assert sorted(children) == sorted(n for n in names if n != base)   # one parent each
    assert all(joint.parent in names for joint in robot.joints)
    assert robot.get_chain(base, imu) == [
        base, 'body_pitch_joint', prefix + 'body_link', 'imu_joint', imu]
    assert {m.name for m in robot.materials} == {'twbmr_body', 'twbmr_wheel'}
    for link in robot.links:
        for visual in link.visuals:
            assert visual.material.name in {'twbmr_body', 'twbmr_wheel'}
    # Pretty-printed XML with a declaration, one element per line.
    assert text.startswith('<?xml version="1.0"?>\n<robot ')
    assert ET.fromstring(text).tag == 'robot'
    lines = text.splitlines()
    assert all(len(line) - len(line.lstrip(' ')) in range(0, 20, 2) for line in lines)
    assert sum('<link ' in line for line in lines) == 5


def test_is_deterministic():
    assert robot_description(CHANGED, frame_prefix='a/') == \
        robot_description(CHANGED, frame_prefix='a/')


@pytest.mark.parametrize('params', PARAM_SETS, ids=PARAM_IDS)
def test_geometry(parse, params):
    d, l_, r = params.wheel_distance, params.pendulum_length, params.wheel_radius
    robot = parse(robot_description(params))
    body = robot.link_map['body_link']
    for shape in (body.visual, body.collision):
        assert isinstance(shape.geometry, urdf_parser.Box)
        assert shape.geometry.size == [r, 0.6 * d, 2 * l_]
        assert shape.origin.xyz == [0.0, 0.0, l_] and shape.origin.rpy == [0.0, 0.0, 0.0]
    assert body.visual.material.name == 'twbmr_body'
    for name in ('left_wheel_link', 'right_wheel_link'):
        wheel = robot.link_map[name]
        for shape in (wheel.visual, wheel.collision):
            assert isinstance(shape.geometry, urdf_parser.Cylinder)
            assert shape.geometry.radius == r
            assert shape.geometry.length == min(0.06, 0.1 * d)
            assert shape.origin.xyz == [0.0, 0.0, 0.0]
            assert shape.origin.rpy == [math.pi / 2, 0.0, 0.0]
            # The cylinder's own axis (z) lies along the axle (y) of the link.
            cylinder_axis = pose_matrix(shape.origin)[:3, 2]
            assert cylinder_axis == pytest.approx([0.0, -1.0, 0.0], abs=1e-15)
        assert wheel.visual.material.name == 'twbmr_wheel'
    # The body box stays clear of the wheels: half its width < the wheels' inner faces.
    assert 0.3 * d < d / 2 - min(0.06, 0.1 * d) / 2


# --------------------------------------------------------------------------------------------
# Physics, from the parsed inertials and the model's coefficients
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize('params', PARAM_SETS, ids=PARAM_IDS)
def test_total_mass(parse, params):
    robot = parse(robot_description(params))
    total = sum(link.inertial.mass for link in robot.links if link.inertial is not None)
    assert total == pytest.approx(params.body_mass + 2 * params.wheel_mass, rel=1e-15)


@pytest.mark.parametrize('params', PARAM_SETS, ids=PARAM_IDS)
def test_inertia_about_the_axle_centre_equals_the_model(parse, params):
    d, l_, r = params.wheel_distance, params.pendulum_length, params.wheel_radius
    i1, i2, i3 = params.body_inertia
    j, k, m_w = params.wheel_inertia_axle, params.wheel_inertia_vertical, params.wheel_mass
    co = coefficients(params)
    robot = parse(robot_description(params))
    axle_centre = np.array([0.0, 0.0, r])
    rolling = j * d * d / (2 * r * r)   # the wheels' rolling about their axles while turning

    upright = inertia_about(robot, {}, axle_centre)
    assert upright[2, 2] == pytest.approx(i3 + 2 * k + m_w * d * d / 2, rel=1e-13)
    assert upright[2, 2] == pytest.approx(co.a33_0 - rolling, rel=1e-13)
    assert upright[1, 1] == pytest.approx(i2 + params.body_mass * l_ * l_ + 2 * j, rel=1e-13)
    assert upright[1, 1] == pytest.approx(co.a22 + 2 * j, rel=1e-13)

    # At any pitch: about the axle unchanged, about the vertical a33(theta) of Appendix A
    # (a33_0 - k sin^2 theta, k = I3 - I1 - m_B l^2) without the rolling term.
    for theta in np.random.default_rng(1).uniform(-math.pi / 2, math.pi / 2, 20):
        tilted = inertia_about(robot, {'body_pitch_joint': theta}, axle_centre)
        assert tilted[1, 1] == pytest.approx(co.a22 + 2 * j, rel=1e-13)
        a33 = co.a33_0 - co.k * math.sin(theta) ** 2
        assert tilted[2, 2] == pytest.approx(a33 - rolling, rel=1e-13)
        # The wheels' angles change nothing (they are symmetric about their axles).
        turned = inertia_about(robot, {'body_pitch_joint': theta, 'left_wheel_joint': 1.0,
                                       'right_wheel_joint': -2.0}, axle_centre)
        assert turned == pytest.approx(tilted, abs=1e-12)


# --------------------------------------------------------------------------------------------
# Forward kinematics: imu_link is {B} at the centre of mass, the wheels follow eq. (6)
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize('params', [DEFAULT, CHANGED], ids=['default', 'changed'])
@pytest.mark.parametrize('options', FRAME_SETS, ids=FRAME_IDS)
def test_imu_link_is_the_body_frame_at_the_centre_of_mass(parse, params, options):
    l_, r = params.pendulum_length, params.wheel_radius
    _, base, imu = frames(options)
    robot = parse(robot_description(params, **options))
    rng = np.random.default_rng(2)
    for theta, psi in zip(rng.uniform(-math.pi / 2, math.pi / 2, 200),
                          rng.uniform(-math.pi, math.pi, 200)):
        t = forward_kinematics(robot, {'body_pitch_joint': theta})[imu]
        np.testing.assert_allclose(t[:3, :3], rot_y(theta), rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            t[:3, 3], [l_ * math.sin(theta), 0.0, r + l_ * math.cos(theta)], rtol=0, atol=1e-12)
        world = rot_z(psi) @ t[:3, :3]
        np.testing.assert_allclose(
            world, quaternion_matrix(body_orientation(State(pitch=theta, yaw=psi))),
            rtol=0, atol=1e-12)
    # Positive pitch leans the body forward; base_link is on the ground under the axle.
    fk = forward_kinematics(robot, {'body_pitch_joint': 0.3})
    assert fk[imu][0, 3] > 0.0 and fk[base][2, 3] == 0.0


@pytest.mark.parametrize('params', [DEFAULT, CHANGED], ids=['default', 'changed'])
def test_wheels_roll_without_slipping_with_the_angles_of_eq_6(parse, params):
    """The wheel contact points are at rest for the joint positions of eq. (6)."""
    d, r = params.wheel_distance, params.wheel_radius
    robot = parse(robot_description(params))
    h = 1e-6
    for v, w, theta in ((1.0, 0.0, 0.0), (0.0, 2.0, 0.4), (-0.7, -1.3, -0.9)):
        def odom_links(t):
            # Exact planar motion at constant v and psi' from the origin, yaw 0.
            psi = w * t
            if w == 0.0:
                x_c, y_c = v * t, 0.0
            else:
                x_c, y_c = v / w * math.sin(psi), v / w * (1.0 - math.cos(psi))
            state = State(x_c=x_c, y_c=y_c, x=v * t, pitch=theta, yaw=psi)
            (left, right), _ = wheel_angles(params, state)
            base = np.eye(4)
            base[:3, :3], base[:3, 3] = rot_z(psi), (x_c, y_c, 0.0)
            fk = forward_kinematics(robot, {'body_pitch_joint': theta,
                                            'left_wheel_joint': left,
                                            'right_wheel_joint': right})
            return {name: base @ fk[name] for name in fk}

        now = odom_links(0.0)
        for name, side in (('left_wheel_link', 1.0), ('right_wheel_link', -1.0)):
            assert now[name][:3, 3] == pytest.approx([0.0, side * d / 2, r], abs=1e-15)
            # The wheel's material point that touches the ground now.
            contact = np.linalg.inv(now[name]) @ np.array([0.0, side * d / 2, 0.0, 1.0])
            assert np.linalg.norm(contact[:3]) == pytest.approx(r, rel=1e-14)
            speed = (odom_links(h)[name] - odom_links(-h)[name]) @ contact / (2 * h)
            assert np.abs(speed[:3]).max() < 1e-8, (name, v, w, speed)
            # ... while the wheel centre moves with the chassis.
            centre = (odom_links(h)[name][:3, 3] - odom_links(-h)[name][:3, 3]) / (2 * h)
            assert centre == pytest.approx([v - side * w * d / 2, 0.0, 0.0], abs=1e-8)


# --------------------------------------------------------------------------------------------
# Bad arguments
# --------------------------------------------------------------------------------------------

BAD_ARGUMENTS = [
    ({'params': None}, InvalidRobotParamsError, 'params must be a RobotParams, got NoneType'),
    ({'params': {'wheel_radius': 0.2}}, InvalidRobotParamsError, 'params must be a RobotParams'),
    ({'frame_prefix': '/robot1/'}, InvalidFrameNameError, 'frame_prefix must not start with "/"'),
    ({'frame_prefix': 'my robot/'}, InvalidFrameNameError,
     'frame_prefix must not contain white space'),
    ({'frame_prefix': None}, InvalidFrameNameError, 'frame_prefix must be a string'),
    ({'base_frame': ''}, InvalidFrameNameError, 'base_frame must not be empty'),
    ({'base_frame': '/base_link'}, InvalidFrameNameError, 'base_frame must not start with "/"'),
    ({'base_frame': 'base\tlink'}, InvalidFrameNameError,
     'base_frame must not contain white space or control characters'),
    ({'imu_frame': ''}, InvalidFrameNameError, 'imu_frame must not be empty'),
    ({'imu_frame': '/imu_link'}, InvalidFrameNameError, 'imu_frame must not start with "/"'),
    ({'imu_frame': 'imu\x00'}, InvalidFrameNameError,
     'imu_frame must not contain white space or control characters'),
    ({'imu_frame': b'imu_link'}, InvalidFrameNameError, 'imu_frame must be a string'),
    ({'base_frame': 'body_link'}, FrameNameClashError,
     "base_frame 'body_link' is the name of another link"),
    ({'imu_frame': 'left_wheel_link'}, FrameNameClashError,
     "imu_frame 'left_wheel_link' is the name of another link"),
    ({'base_frame': 'x', 'imu_frame': 'x'}, FrameNameClashError,
     "base_frame and imu_frame must differ, both are 'x'"),
    ({'name': ''}, InvalidRobotNameError, 'name must not be empty'),
    ({'name': 'my robot'}, InvalidRobotNameError, 'name must not contain white space'),
    ({'name': 7}, InvalidRobotNameError, 'name must be a string'),
    ({'max_wheel_torque': 0.0}, InvalidTorqueLimitError,
     r'max_wheel_torque must be > 0, got 0\.0'),
    ({'max_wheel_torque': -5.0}, InvalidTorqueLimitError, 'max_wheel_torque must be > 0'),
    ({'max_wheel_torque': math.nan}, InvalidTorqueLimitError,
     'max_wheel_torque must be finite, got nan'),
    ({'max_wheel_torque': math.inf}, InvalidTorqueLimitError,
     'max_wheel_torque must be finite, got inf'),
    ({'max_wheel_torque': 'a lot'}, InvalidTorqueLimitError, 'max_wheel_torque must be a number'),
    ({'max_wheel_torque': None}, InvalidTorqueLimitError, 'max_wheel_torque must be a number'),
    ({'max_wheel_torque': True}, InvalidTorqueLimitError, 'max_wheel_torque must be a number'),
]


@pytest.mark.parametrize('kwargs, error, match', BAD_ARGUMENTS,
                         ids=[str(i) for i in range(len(BAD_ARGUMENTS))])
def test_bad_arguments_are_refused(kwargs, error, match):
    kwargs = {'params': DEFAULT, **kwargs}
    with pytest.raises(error, match=match) as info:
        robot_description(**kwargs)
    assert isinstance(info.value, DescriptionError) and isinstance(info.value, ValueError)


def test_good_unusual_arguments_are_accepted(parse):
    robot = parse(robot_description(DEFAULT, frame_prefix='fleet/a-1/', base_frame='base',
                                    imu_frame='sensors/imu', max_wheel_torque=3))
    assert {'fleet/a-1/base', 'fleet/a-1/sensors/imu'} <= set(robot.link_map)
    assert robot.joint_map['left_wheel_joint'].limit.effort == 3.0


# --------------------------------------------------------------------------------------------
# The module is pure, and the real URDF parser of ROS agrees where it is installed
# --------------------------------------------------------------------------------------------

def test_module_does_not_import_ros():
    code = 'import sys, twbmr_ros.core.physics.description; sys.exit("rclpy" in sys.modules)'
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))
    assert subprocess.run([sys.executable, '-c', code], cwd=root).returncode == 0


@pytest.mark.skipif(shutil.which('check_urdf') is None,
                    reason='check_urdf (urdfdom, liburdfdom-tools) is not installed')
def test_urdfdom_accepts_it(tmp_path):
    path = tmp_path / 'twbmr.urdf'
    path.write_text(robot_description(CHANGED, frame_prefix='robot1/'))
    result = subprocess.run(['check_urdf', str(path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'root Link: robot1/base_link has 3 child(ren)' in result.stdout
