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
Unit tests of `RobotParams`: validation, defaults (the interface table) and ROS names.

The expected defaults are typed in from the interface contract's table, not read
back from the code.
"""

import dataclasses
import math
import os

import pytest

from twbmr_ros.core.physics.robot import (InconsistentParametersError, NonFiniteParameterError,
                                          OutOfRangeParameterError, ParameterError,
                                          ROBOT_PARAMETERS, robot_params_from_mapping, RobotParams)

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))

# The interface contract, "Robot parameters" table: ROS name -> default (SI units), in table order.
INTERFACE_DEFAULTS = {
    'robot.wheel_distance': 0.59,
    'robot.pendulum_length': 0.14,
    'robot.wheel_radius': 0.2,
    'robot.body_mass': 41.0,
    'robot.wheel_mass': 2.0,
    'robot.wheel_inertia_axle': 0.04,
    'robot.wheel_inertia_vertical': 0.02,
    'robot.body_inertia': [1.2, 1.4, 2.5],
    'robot.axle_damping': 0.05,
    'robot.gravity': 9.81,
}

# Dataclass field -> ROS name, as the interface contract spells them.
FIELD_OF = {
    'robot.wheel_distance': 'wheel_distance',
    'robot.pendulum_length': 'pendulum_length',
    'robot.wheel_radius': 'wheel_radius',
    'robot.body_mass': 'body_mass',
    'robot.wheel_mass': 'wheel_mass',
    'robot.wheel_inertia_axle': 'wheel_inertia_axle',
    'robot.wheel_inertia_vertical': 'wheel_inertia_vertical',
    'robot.body_inertia': 'body_inertia',
    'robot.axle_damping': 'axle_damping',
    'robot.gravity': 'gravity',
}

SCALARS = [name for name in FIELD_OF if name != 'robot.body_inertia']
STRICTLY_POSITIVE = [name for name in SCALARS if name != 'robot.axle_damping']


def _kwargs(ros_name, value):
    return {FIELD_OF[ros_name]: value}


# --- defaults and names -------------------------------------------------------------------


def test_defaults_equal_interface_table():
    params = RobotParams()
    for ros_name, expected in INTERFACE_DEFAULTS.items():
        value = getattr(params, FIELD_OF[ros_name])
        if isinstance(expected, list):
            assert tuple(value) == tuple(expected), ros_name
        else:
            assert value == expected, ros_name


def test_parameter_table_names_order_and_defaults():
    assert [spec.name for spec in ROBOT_PARAMETERS] == list(INTERFACE_DEFAULTS)
    for spec in ROBOT_PARAMETERS:
        assert spec.field == FIELD_OF[spec.name]
        assert spec.default == INTERFACE_DEFAULTS[spec.name], spec.name
        assert spec.unit and spec.description


def test_config_robot_yaml_matches_defaults():
    yaml = pytest.importorskip('yaml')
    with open(os.path.join(ROOT, 'config', 'robot.yaml')) as stream:
        values = yaml.safe_load(stream)['/**']['ros__parameters']
    assert values == INTERFACE_DEFAULTS
    assert robot_params_from_mapping(values) == RobotParams()


def test_all_fields_are_in_the_table():
    assert {f.name for f in dataclasses.fields(RobotParams)} == set(FIELD_OF.values())


# --- scalar validation --------------------------------------------------------------------


@pytest.mark.parametrize('ros_name', SCALARS)
@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_scalar_refused(ros_name, bad):
    with pytest.raises(NonFiniteParameterError, match=f'{ros_name} must be finite'):
        RobotParams(**_kwargs(ros_name, bad))


@pytest.mark.parametrize('ros_name', STRICTLY_POSITIVE)
@pytest.mark.parametrize('bad', [0.0, -0.0, -1e-9, -3.0])
def test_non_positive_scalar_refused(ros_name, bad):
    with pytest.raises(OutOfRangeParameterError, match=f'{ros_name} must be > 0'):
        RobotParams(**_kwargs(ros_name, bad))


@pytest.mark.parametrize('bad', [-1e-12, -0.05])
def test_negative_damping_refused(bad):
    with pytest.raises(OutOfRangeParameterError, match=r'robot.axle_damping must be >= 0'):
        RobotParams(axle_damping=bad)


def test_zero_damping_allowed():
    assert RobotParams(axle_damping=0.0).axle_damping == 0.0


@pytest.mark.parametrize('bad', [0.0, -9.81])
def test_gravity_must_be_positive(bad):
    with pytest.raises(OutOfRangeParameterError, match='robot.gravity must be > 0'):
        RobotParams(gravity=bad)


@pytest.mark.parametrize('bad', ['heavy', None, [1.0]])
def test_non_number_refused(bad):
    with pytest.raises(ParameterError, match='robot.body_mass must be a number'):
        RobotParams(body_mass=bad)


def test_error_classes_are_value_errors():
    for cls in (NonFiniteParameterError, OutOfRangeParameterError,
                InconsistentParametersError):
        assert issubclass(cls, ParameterError)
    assert issubclass(ParameterError, ValueError)


def test_integers_and_strings_of_numbers_become_floats():
    params = RobotParams(body_mass=40, wheel_radius='0.25')
    assert isinstance(params.body_mass, float) and params.body_mass == 40.0
    assert isinstance(params.wheel_radius, float) and params.wheel_radius == 0.25


# --- body inertia -------------------------------------------------------------------------


@pytest.mark.parametrize('inertia', [(1.0, 1.0), (1.0, 1.0, 1.0, 1.0), ()])
def test_body_inertia_wrong_length(inertia):
    with pytest.raises(ParameterError, match='robot.body_inertia must have 3 elements'):
        RobotParams(body_inertia=inertia)


def test_body_inertia_not_a_sequence():
    with pytest.raises(ParameterError, match=r'robot.body_inertia must be a list of 3'):
        RobotParams(body_inertia=1.5)


@pytest.mark.parametrize('index', [0, 1, 2])
@pytest.mark.parametrize('bad', [math.nan, math.inf])
def test_body_inertia_non_finite(index, bad):
    inertia = [1.2, 1.4, 2.5]
    inertia[index] = bad
    with pytest.raises(NonFiniteParameterError,
                       match=rf'robot.body_inertia\[{index}\] \(I{index + 1}\) must be finite'):
        RobotParams(body_inertia=inertia)


@pytest.mark.parametrize('index', [0, 1, 2])
@pytest.mark.parametrize('bad', [0.0, -1.0])
def test_body_inertia_non_positive(index, bad):
    inertia = [1.2, 1.4, 2.5]
    inertia[index] = bad
    with pytest.raises(OutOfRangeParameterError,
                       match=rf'robot.body_inertia\[{index}\] \(I{index + 1}\) must be > 0'):
        RobotParams(body_inertia=inertia)


@pytest.mark.parametrize('inertia, rule', [
    ((1.0, 1.0, 2.5), 'I1 \\+ I2 >= I3'),
    ((2.5, 1.0, 1.0), 'I2 \\+ I3 >= I1'),
    ((1.0, 2.5, 1.0), 'I3 \\+ I1 >= I2'),
])
def test_triangle_inequality_each_permutation(inertia, rule):
    with pytest.raises(InconsistentParametersError, match=rf'physically impossible.*{rule}'):
        RobotParams(body_inertia=inertia)


@pytest.mark.parametrize('inertia', [(1.0, 2.0, 3.0), (3.0, 1.0, 2.0), (2.0, 3.0, 1.0)])
def test_flat_body_is_allowed(inertia):
    # A planar lamina has I_a + I_b = I_c exactly (perpendicular-axis theorem).
    assert RobotParams(body_inertia=inertia).body_inertia == inertia


def test_just_beyond_flat_is_refused():
    with pytest.raises(InconsistentParametersError):
        RobotParams(body_inertia=(1.0, 2.0, 3.0 * (1.0 + 1e-9)))


def test_body_inertia_list_becomes_tuple_of_floats():
    params = RobotParams(body_inertia=[1, 2, 2.5])
    assert params.body_inertia == (1.0, 2.0, 2.5)
    assert isinstance(params.body_inertia, tuple)
    assert all(isinstance(v, float) for v in params.body_inertia)


# --- immutability and replace() -----------------------------------------------------------


def test_frozen():
    params = RobotParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.body_mass = 1.0


def test_replace_changes_only_named_fields():
    base = RobotParams()
    changed = base.replace(body_mass=50.0, body_inertia=[1.0, 1.0, 1.5])
    assert changed.body_mass == 50.0 and changed.body_inertia == (1.0, 1.0, 1.5)
    assert base.body_mass == 41.0 and base.body_inertia == (1.2, 1.4, 2.5)
    for field in dataclasses.fields(RobotParams):
        if field.name not in ('body_mass', 'body_inertia'):
            assert getattr(changed, field.name) == getattr(base, field.name)


@pytest.mark.parametrize('changes, error, text', [
    ({'wheel_radius': -0.2}, OutOfRangeParameterError, 'robot.wheel_radius must be > 0'),
    ({'gravity': math.nan}, NonFiniteParameterError, 'robot.gravity must be finite'),
    ({'body_inertia': (1.0, 1.0, 3.0)}, InconsistentParametersError, 'I1 \\+ I2 >= I3'),
    ({'axle_damping': -1.0}, OutOfRangeParameterError, 'robot.axle_damping must be >= 0'),
])
def test_replace_validates(changes, error, text):
    with pytest.raises(error, match=text):
        RobotParams().replace(**changes)


def test_replace_unknown_field():
    with pytest.raises(TypeError):
        RobotParams().replace(wheel_count=3)


# --- ROS names ----------------------------------------------------------------------------


def test_from_mapping_uses_ros_names():
    values = {
        'robot.wheel_distance': 0.5, 'robot.pendulum_length': 0.3, 'robot.wheel_radius': 0.1,
        'robot.body_mass': 20.0, 'robot.wheel_mass': 1.5, 'robot.wheel_inertia_axle': 0.01,
        'robot.wheel_inertia_vertical': 0.005, 'robot.body_inertia': [0.5, 0.6, 0.7],
        'robot.axle_damping': 0.0, 'robot.gravity': 1.62,
    }
    params = robot_params_from_mapping(values)
    assert params == RobotParams(
        wheel_distance=0.5, pendulum_length=0.3, wheel_radius=0.1, body_mass=20.0,
        wheel_mass=1.5, wheel_inertia_axle=0.01, wheel_inertia_vertical=0.005,
        body_inertia=(0.5, 0.6, 0.7), axle_damping=0.0, gravity=1.62)


def test_from_mapping_missing_names_take_defaults():
    params = robot_params_from_mapping({'robot.body_mass': 30.0})
    assert params == RobotParams(body_mass=30.0)
    assert robot_params_from_mapping({}) == RobotParams()


def test_from_mapping_ignores_field_names():
    # Only the ROS names count: a bare field name is not a robot.* parameter.
    assert robot_params_from_mapping({'body_mass': 1.0}) == RobotParams()


@pytest.mark.parametrize('values, error, text', [
    ({'robot.wheel_radius': 0.0}, OutOfRangeParameterError, 'robot.wheel_radius must be > 0'),
    ({'robot.body_mass': math.inf}, NonFiniteParameterError, 'robot.body_mass must be finite'),
    ({'robot.body_inertia': [1.0, 2.0]}, ParameterError, 'must have 3 elements'),
    ({'robot.body_inertia': [1.0, 5.0, 1.0]}, InconsistentParametersError,
     'I3 \\+ I1 >= I2'),
])
def test_from_mapping_validates(values, error, text):
    with pytest.raises(error, match=text):
        robot_params_from_mapping(values)
