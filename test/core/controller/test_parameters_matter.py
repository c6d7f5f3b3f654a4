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

"""Every controller parameter changes what the controller does (no declared-but-dead ones)."""

import math

import pytest

from twbmr_ros.core.controller.commands import command_target
from twbmr_ros.core.controller.config import CONTROLLER_SETTINGS, ControllerConfig
from twbmr_ros.core.controller.law import ControllerState, law
from twbmr_ros.core.controller.law_protocol import LqrLaw
from twbmr_ros.core.controller.lqr import design_lqr
from twbmr_ros.core.controller.supervisor import (build_controller, CONTROLLER_NODE_SETTINGS,
                                                  ControllerNodeConfig, initial_state,
                                                  supervise)
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.settings import build

ROS_NAMES = {s.field: s.name for s in CONTROLLER_SETTINGS if s.field != s.name}

DEFAULTS = {s.name: s.default for s in CONTROLLER_NODE_SETTINGS}


def node_config(**changes):
    values = dict(DEFAULTS)
    values.update(changes)
    return build_controller(build(ControllerNodeConfig, values))


def response(config, measurement=(0.05, 0.2, 0.1, 0.3), target=(1.0, 1.0), steps=40):
    """Torques and references after ``steps`` samples with a fixed measurement."""
    gains = design_lqr(RobotParams(), config)
    state, torques = ControllerState(), None
    for _ in range(steps):
        state, torques, _ = law(gains, config, state, measurement, target, config.sample_period)
    return torques, (state.v_ref, state.w_ref)


@pytest.mark.parametrize('name', ['q_pitch', 'q_velocity', 'q_pitch_rate', 'q_yaw_rate',
                                  'q_velocity_integral', 'q_yaw_rate_integral', 'r_torque',
                                  'sample_period'])
def test_each_design_parameter_changes_the_gains(name):
    base = node_config()
    changed = node_config(**{name: DEFAULTS[name] * 1.5})
    assert not (base.gains.gain == changed.gains.gain).all(), name


@pytest.mark.parametrize('name, value, measurement, target', [
    ('max_speed', 0.3, (0.0, 0.0, 0.0, 0.0), (1.0, 0.0)),
    ('max_yaw_rate', 0.3, (0.0, 0.0, 0.0, 0.0), (0.0, 1.0)),
    ('max_acceleration', 0.2, (0.0, 0.0, 0.0, 0.0), (1.0, 0.0)),
    ('max_yaw_acceleration', 1.0, (0.0, 0.0, 0.0, 0.0), (0.0, 1.0)),
    ('max_jerk', 0.4, (0.0, 0.0, 0.0, 0.0), (1.0, 0.0)),
    ('max_jerk', 0.0, (0.0, 0.0, 0.0, 0.0), (1.0, 0.0)),
    ('max_yaw_jerk', 4.0, (0.0, 0.0, 0.0, 0.0), (0.0, 1.0)),
    ('max_yaw_jerk', 0.0, (0.0, 0.0, 0.0, 0.0), (0.0, 1.0)),
    ('approach_factor', 5.0, (0.0, 0.0, 0.0, 0.0), (0.3, 0.0)),
    ('approach_factor', 0.0, (0.0, 0.0, 0.0, 0.0), (0.3, 0.0)),
    ('acceleration_feedforward', False, (0.0, 0.0, 0.0, 0.0), (1.0, 1.0)),
    ('odom_frame_integral', True, (0.0, 0.2, 0.0, 1.0), (0.0, 1.0)),
    ('max_wheel_torque', 2.0, (0.3, 0.0, 0.0, 0.0), (0.0, 0.0)),
    ('fall_angle', 0.25, (0.3, 0.0, 0.0, 0.0), (0.0, 0.0)),
])
def test_each_limit_changes_the_response(name, value, measurement, target):
    base = node_config().control
    changed = node_config(**{name: value}).control
    assert getattr(changed, {v: k for k, v in ROS_NAMES.items()}.get(name, name)) == value
    assert response(base, measurement, target, 200) != response(changed, measurement, target,
                                                                200), name


def test_cmd_vel_timeout_changes_when_a_command_goes_stale():
    short = node_config(cmd_vel_timeout=0.2).control
    long = node_config(cmd_vel_timeout=1.0).control
    assert command_target((0.5, 0.1), 10.0, 10.5, short.cmd_vel_timeout) == (0.0, 0.0)
    assert command_target((0.5, 0.1), 10.0, 10.5, long.cmd_vel_timeout) == (0.5, 0.1)


def test_node_options_are_read():
    assert node_config(sensor_timeout=0.3).sensor_timeout == 0.3
    assert node_config(sensor_stall_timeout=2.5).sensor_stall_timeout == 2.5
    assert node_config(start_enabled=False).start_enabled is False
    assert node_config(cmd_vel_stamped=True).cmd_vel_stamped is True
    assert not math.isclose(node_config(**{'robot.body_mass': 60.0}).gains.gain[0][0],
                            node_config().gains.gain[0][0])


def _flat(value):
    """Return every number of a nested structure of tuples and arrays, as one list."""
    if hasattr(value, 'ravel'):
        return [float(x) for x in value.ravel()]
    if isinstance(value, (tuple, list)):
        return [x for item in value for x in _flat(item)]
    return [float(value)] if isinstance(value, (int, float)) else []


@pytest.mark.parametrize('name, value', [
    ('imu_gyro_noise_density', 1e-3), ('imu_accel_noise_density', 1e-2),
    ('imu_gyro_bias_random_walk', 1e-3), ('imu_rate', 400.0),
    ('encoder_counts_per_revolution', 100), ('imu_position', [0.05, 0.0, 0.1]),
    ('estimator_encoder_reference', 'body'), ('estimator_wheel_travel_noise', 0.01),
    ('estimator_initial_pitch_std', 0.2), ('estimator_initial_bias_std', 0.1),
    ('estimator_side_slope', True)])
def test_each_estimator_parameter_changes_the_filter(name, value):
    base = node_config(estimator='filter').filter_gains
    changed = node_config(estimator='filter', **{name: value}).filter_gains
    assert _flat(base) != _flat(changed), name


def test_the_estimator_kind_decides_whether_a_filter_is_designed():
    assert node_config(estimator='direct').filter_gains is None
    assert node_config(estimator='auto').filter_gains is not None
    assert node_config(estimator='filter').filter_gains is not None


def test_the_law_parameter_selects_the_law_the_supervisor_runs():
    assert node_config().custom_law is None          # the built-in LQR
    config = node_config(law='twbmr_ros.core.controller.law_protocol:lqr', max_wheel_torque=3.0)
    law_ = config.custom_law
    assert isinstance(law_, LqrLaw) and law_.period == config.control.sample_period
    # Run by the supervisor in place of the built-in law, and clipped by it.
    state = initial_state()
    state, torques, _ = supervise(config.gains, config.control, state, 0, (0.3, 0.0, 0.0, 0.0),
                                  custom=law_)
    assert torques == (3.0, 3.0)      # leaning forward: drive the wheels forward, clipped


def test_every_ros_parameter_is_covered_here():
    covered = {'q_pitch', 'q_velocity', 'q_pitch_rate', 'q_yaw_rate', 'q_velocity_integral',
               'q_yaw_rate_integral', 'r_torque', 'sample_period', 'max_speed',
               'max_yaw_rate', 'max_acceleration', 'max_yaw_acceleration', 'max_jerk',
               'approach_factor', 'max_yaw_jerk', 'acceleration_feedforward',
               'odom_frame_integral', 'traction_control', 'max_wheel_torque', 'fall_angle',
               'cmd_vel_timeout',
               'sensor_timeout',
               'sensor_stall_timeout', 'start_enabled', 'cmd_vel_stamped',
               'imu_gyro_noise_density', 'imu_accel_noise_density', 'imu_gyro_bias_random_walk',
               'imu_rate', 'encoder_counts_per_revolution', 'imu_position',
               'estimator_encoder_reference', 'estimator_wheel_travel_noise',
               'estimator_initial_pitch_std', 'estimator_initial_bias_std', 'estimator',
               'estimator_side_slope', 'law'}
    own = {s.name for s in CONTROLLER_NODE_SETTINGS if not s.name.startswith('robot.')}
    assert own == covered
    assert ControllerConfig().sample_period == DEFAULTS['sample_period']
