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
ROS parameters from the core's specs (`twbmr_ros.ros.descriptors`), on a real in-process node.

Descriptors carry the unit, the rule and its numeric range; a start-up value that breaks a
rule is refused naming the parameter and the rule; a run-time change is validated as a whole
and builds the configuration once.
"""

import math
import re
import sys

import pytest
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from ros_harness import next_domain_id

from twbmr_ros.core.controller.supervisor import CONTROLLER_NODE_SETTINGS
from twbmr_ros.core.settings import between, ParameterError, POSITIVE, setting, Spec, specs
from twbmr_ros.core.simulator.simulation import (simulator_config_from_mapping, SIMULATOR_SETTINGS,
                                                 SimulatorConfig)
from twbmr_ros.ros.descriptors import descriptor, ParameterTable

SPECS = {spec.name: spec for spec in SIMULATOR_SETTINGS}


@pytest.fixture
def context():
    context = Context()
    rclpy.init(context=context, domain_id=next_domain_id())
    yield context
    context.try_shutdown()
    context.destroy()           # its participant now, not when the garbage collector runs


def make_node(context, overrides=()):
    return rclpy.create_node('parameters_test', context=context,
                             parameter_overrides=list(overrides))


def test_descriptors_carry_type_unit_rule_range_and_read_only():
    radius = descriptor(SPECS['robot.wheel_radius'])
    assert radius.type == ParameterType.PARAMETER_DOUBLE and not radius.read_only
    assert '[m]' in radius.description and radius.additional_constraints == '> 0'
    (bounds,) = radius.floating_point_range
    assert bounds.from_value == 0.0 and bounds.to_value == sys.float_info.max
    pitch = descriptor(SPECS['initial_state.pitch'])
    assert pitch.floating_point_range[0].from_value == -0.5 * math.pi
    assert pitch.floating_point_range[0].to_value == 0.5 * math.pi
    rate = descriptor(SPECS['physics_rate'])
    assert rate.read_only and 'read-only' in rate.description
    assert (rate.floating_point_range[0].from_value, rate.floating_point_range[0].to_value) == (
        0.001, 1e6)
    assert not descriptor(SPECS['model']).floating_point_range
    assert descriptor(SPECS['model']).type == ParameterType.PARAMETER_STRING
    assert descriptor(SPECS['lockstep']).type == ParameterType.PARAMETER_BOOL
    inertia = descriptor(SPECS['robot.body_inertia'])
    assert inertia.type == ParameterType.PARAMETER_DOUBLE_ARRAY


def test_integer_settings_get_an_integer_range():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Counts:
        counts: int = setting(4096, 'counts/rev', 'encoder resolution',
                              between(1, 1 << 30, '>= 1'))

    (spec,) = specs(Counts)
    desc = descriptor(spec)
    assert desc.type == ParameterType.PARAMETER_INTEGER
    assert (desc.integer_range[0].from_value, desc.integer_range[0].to_value) == (1, 1 << 30)
    assert spec.check(7) == 7
    with pytest.raises(ValueError, match='counts must be an integer'):
        spec.check(7.5)


def test_declared_with_defaults_and_built_once_per_change(context):
    node = make_node(context)
    builds, applied = [], []

    def build(values):
        builds.append(values)
        return simulator_config_from_mapping(values)

    table = ParameterTable(node, SIMULATOR_SETTINGS, build, applied.append)
    assert table.config == SimulatorConfig()
    assert len(builds) == 1
    assert node.get_parameter('robot.wheel_radius').value == 0.2
    result = node.set_parameters([Parameter('robot.gravity', value=5.0)])[0]
    assert result.successful
    assert len(builds) == 2 and len(applied) == 1 and applied[0].robot.gravity == 5.0
    assert table.config is applied[0]
    node.destroy_node()


def test_run_time_changes_are_validated_as_a_whole(context):
    node = make_node(context)
    applied = []
    ParameterTable(node, SIMULATOR_SETTINGS, simulator_config_from_mapping, applied.append)

    def set_one(name, value):
        return node.set_parameters([Parameter(name, value=value)])[0]

    result = set_one('robot.wheel_radius', -1.0)
    assert not result.successful and 'robot.wheel_radius' in result.reason
    result = set_one('robot.body_inertia', [1.0, 1.0, 5.0])
    assert not result.successful and 'triangle' in result.reason
    result = set_one('model', 'bogus')
    assert not result.successful and 'model must be one of' in result.reason
    result = set_one('physics_rate', 500.0)
    assert not result.successful and 'read-only' in result.reason
    result = set_one('max_wheel_torque', 3)
    assert not result.successful
    assert applied == []
    node.destroy_node()


@pytest.mark.parametrize('start', [False, True])
def test_use_sim_time_is_refused_at_run_time_with_the_reason(context, start):
    # Set false on a controller that runs on /clock, or true on the simulator: its clock,
    # timers and /clock subscription were made at start, so a change would half apply.
    node = make_node(context, [Parameter('use_sim_time', value=start)])
    ParameterTable(node, SIMULATOR_SETTINGS, simulator_config_from_mapping, print)
    result = node.set_parameters([Parameter('use_sim_time', value=not start)])[0]
    assert not result.successful
    assert 'use_sim_time cannot change at run time' in result.reason
    assert '-p use_sim_time:=' in result.reason
    assert node.get_parameter('use_sim_time').value is start
    assert node.get_clock().ros_time_is_active is start
    node.destroy_node()


@pytest.mark.parametrize('name, value, text', [
    ('robot.gravity', math.nan, 'robot.gravity must be finite'),
    ('robot.wheel_radius', -0.2, 'robot.wheel_radius must be > 0'),
    ('initial_state.pitch', 2.0, 'initial_state.pitch must be |pitch| < pi/2'),
    ('robot.body_mass', 41, 'robot.body_mass must be a floating-point number'),
    ('publish_clock', 1, 'publish_clock must be true or false'),
    ('publish_rate', 300.0, 'publish_rate (300.0 Hz) must divide physics_rate'),
])
def test_start_up_values_that_break_a_rule_are_refused(context, name, value, text):
    node = make_node(context, [Parameter(name, value=value)])
    with pytest.raises(ParameterError, match=re.escape(text)):
        ParameterTable(node, SIMULATOR_SETTINGS, simulator_config_from_mapping, print)
    node.destroy_node()


@pytest.mark.parametrize('specs, name, value, text', [
    (CONTROLLER_NODE_SETTINGS, 'max_speed', 'fast',
     "max_speed must be a floating-point number (write 1.0, not 1), got 'fast' (a string)"),
    (CONTROLLER_NODE_SETTINGS, 'start_enabled', 'maybe',
     "start_enabled must be true or false, got 'maybe' (a string)"),
    (SIMULATOR_SETTINGS, 'lockstep', 'yes',
     "lockstep must be true or false, got 'yes' (a string)"),
    (SIMULATOR_SETTINGS, 'robots', 'r1', "robots must be a list of strings, got 'r1' (a string)"),
    (SIMULATOR_SETTINGS, 'robot.body_inertia', [1, 2, 3],
     'robot.body_inertia must be a list of floating-point numbers (write [1.0, 2.0], not [1, '
     '2]), got [1, 2, 3] (a list of integers)'),
])
def test_a_value_of_the_wrong_type_at_start_names_the_value_and_the_type(
        context, specs, name, value, text):
    # As from ``-p max_speed:=fast`` or ``lockstep: "yes"`` in a file: refused, not the
    # default kept.
    node = make_node(context, [Parameter(name, value=value)])
    with pytest.raises(ParameterError, match=re.escape(text)):
        ParameterTable(node, specs, lambda values: values, print)
    node.destroy_node()


def test_unknown_parameters_are_said_once_with_the_closest_name(context, monkeypatch):
    given = {'max_sped': 3.0, 'real_time_factr': 2.0, 'robot.body_mas': 40.0,
             'lockstep': True, 'r2.initial_state.y': 1.0}
    node = make_node(context, [Parameter(name, value=value) for name, value in given.items()])
    # From a file for both nodes the simulator's lockstep and r2.* are no typos; by -p
    # they are the wrong node's.
    monkeypatch.setattr(sys, 'argv', ['controller', '--ros-args', '-p', 'lockstep:=true'])
    table = ParameterTable(node, CONTROLLER_NODE_SETTINGS, lambda values: values, print)
    assert table.diagnostic()[0] == 'ok'
    table.report_unknown()
    notes = dict(table.unknown)
    assert list(notes) == ['max_sped', 'real_time_factr', 'robot.body_mas', 'lockstep']
    assert 'did you mean max_speed?' in notes['max_sped']
    assert 'did you mean real_time_factor?' in notes['real_time_factr']
    assert 'did you mean robot.body_mass?' in notes['robot.body_mas']
    assert 'parameters_test has no such parameter' in notes['lockstep']
    level, message, values = table.diagnostic()
    assert level == 'warn' and 'ignored 4 unknown parameters' in message
    assert values['unknown_parameters'] == '4'
    assert values['unknown_parameter_names'].split() == list(notes)
    node.destroy_node()


def test_spec_check_messages_name_the_parameter():
    spec = Spec('speed', 1.0, 'm/s', 'a speed', POSITIVE)
    assert spec.check('2.5') == 2.5
    for value, text in ((0.0, 'speed must be > 0'), (math.inf, 'speed must be finite'),
                        (True, 'speed must be a number'), ('fast', 'speed must be a number')):
        with pytest.raises(ValueError, match=text):
            spec.check(value)
