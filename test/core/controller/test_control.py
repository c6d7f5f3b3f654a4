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
Tests of the pure control design and controller update (no ROS).

The closed-loop cases run the one closed loop (`twbmr_ros.core.simulator.scenario.simulate`):
physics at 1 kHz, the controller at 200 Hz, the command computed from the sample at t_k
applied from t_k + 1 ms (one physics step of delay) and clipped to the motor limit, as the
two nodes run it in lockstep.
"""

from dataclasses import fields
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg

from twbmr_ros.core.controller.commands import command_target, is_stale, shape_reference
from twbmr_ros.core.controller.config import (controller_config_from_mapping, CONTROLLER_SETTINGS,
                                              ControllerConfig, ControllerConfigError,
                                              NonFiniteConfigError, OutOfRangeConfigError)
from twbmr_ros.core.controller.law import ControllerState, law
from twbmr_ros.core.controller.lqr import (ControlDesignError, design_lqr, discretize_zoh, dlqr,
                                           linearize, NotStabilisableError,
                                           UnstableClosedLoopError)
from twbmr_ros.core.physics.ideal_sensors import (body_orientation, body_rates,
                                                  InvalidImuError, measurement_from_imu)
from twbmr_ros.core.physics.model import State
from twbmr_ros.core.physics.robot import ParameterError, RobotParams
from twbmr_ros.core.simulator import scenario
from twbmr_ros.core.simulator.closed_loop import exact_measurement, imu_measurement
from twbmr_ros.core.simulator.scenario import Manoeuvre

PHYSICS_STEP = 0.001
"""Simulation step (s): 1 kHz."""

CONFIG = ControllerConfig()
PARAMS = RobotParams()


@pytest.fixture(scope='module')
def gains():
    return design_lqr(PARAMS, CONFIG)


# --------------------------------------------------------------------------------------------
# In-process closed loop
# --------------------------------------------------------------------------------------------

def simulate(gains, commands, duration, config=CONFIG, params=PARAMS, disturbance=None,
             use_imu=False, initial_state=State()):
    """
    Run the robot and the controller together; return a dict of time series (SI units).

    The one closed loop (`twbmr_ros.core.simulator.scenario.simulate`): ``commands`` are rows
    ``(t_from, v, w)``; ``disturbance = (start, stop, torque)`` adds ``torque`` (N m) to both
    wheels for ``start <= t < stop``, unknown to the controller.  With ``use_imu`` the pitch
    and pitch rate come through the IMU model and `measurement_from_imu`, as in the node.
    """
    extra = {}
    if disturbance is not None:
        extra = {'disturbance_time': disturbance[0], 'disturbance_torques': (disturbance[2],) * 2,
                 'disturbance_duration': disturbance[1] - disturbance[0]}
    manoeuvre = Manoeuvre(duration=duration, commands=commands, initial_state=initial_state,
                          **extra)
    trace = scenario.simulate(params, manoeuvre, config=config, gains=gains,
                              measure=imu_measurement if use_imu else exact_measurement)
    assert trace.t[1] == PHYSICS_STEP
    return {'t': trace.t[1:], 'pitch': trace.column('pitch')[1:],
            'velocity': trace.column('velocity')[1:], 'yaw_rate': trace.column('yaw_rate')[1:],
            'torque': trace.motor[1:]}


def mean_over(run, key, start, stop):
    selected = (run['t'] > start) & (run['t'] <= stop)
    return float(np.mean(run[key][selected]))


def relative_error(measured, reference):
    return abs(measured - reference) / abs(reference)


def settling_time(run, key, start, threshold):
    """Time after ``start`` from which ``|run[key]| < threshold`` for good (s)."""
    after = run['t'] > start
    outside = np.nonzero(np.abs(run[key][after]) >= threshold)[0]
    if outside.size == 0:
        return 0.0
    return float(run['t'][after][outside[-1]] - start)


@pytest.mark.parametrize('target', [(0.5, 0.5), (0.0, math.pi), (2.0, 0.0)],
                         ids=['step', 'spin', 'straight'])
def test_closed_loop_tracks_within_5_percent(gains, target):
    run = simulate(gains, ((0.0,) + target,), 8.0)
    for key, reference in zip(('velocity', 'yaw_rate'), target):
        mean = mean_over(run, key, 5.0, 8.0)
        if reference == 0.0:
            assert abs(mean) < 0.01, key
        else:
            assert relative_error(mean, reference) < 0.05, key
    assert np.max(np.abs(run['pitch'])) < 0.3
    assert np.max(np.abs(run['torque'])) <= CONFIG.max_wheel_torque


@pytest.mark.parametrize('target', [(0.5, 0.5), (2.0, 0.0)], ids=['step', 'straight'])
def test_closed_loop_stops_within_5_s_of_a_zero_command(gains, target):
    run = simulate(gains, ((0.0,) + target, (8.0, 0.0, 0.0)), 13.0)
    assert settling_time(run, 'velocity', 8.0, 0.05) < 5.0
    assert abs(run['velocity'][-1]) < 0.05
    assert abs(run['yaw_rate'][-1]) < 0.05
    assert np.max(np.abs(run['pitch'])) < 0.3
    assert abs(run['pitch'][-1]) < 0.1                     # upright


def test_closed_loop_recovers_from_a_torque_impulse_while_spinning(gains):
    run = simulate(gains, ((0.0, 0.0, math.pi),), 10.0, disturbance=(5.0, 5.01, 10.0),
                   use_imu=True)
    after = run['t'] > 5.0
    assert np.max(np.abs(run['pitch'][after])) > 1e-3      # the impulse did something
    assert np.max(np.abs(run['pitch'])) < 0.3
    assert abs(run['pitch'][-1]) < 0.01
    assert relative_error(mean_over(run, 'yaw_rate', 8.0, 10.0), math.pi) < 0.05
    assert abs(mean_over(run, 'velocity', 8.0, 10.0)) < 0.05


def test_closed_loop_rights_itself_from_an_initial_lean(gains):
    run = simulate(gains, ((0.0, 0.0, 0.0),), 6.0, initial_state=State(pitch=0.2))
    assert np.max(np.abs(run['pitch'])) < CONFIG.fall_angle
    assert abs(run['pitch'][-1]) < 0.01
    assert abs(run['velocity'][-1]) < 0.05


def test_closed_loop_gives_up_beyond_the_fall_angle(gains):
    run = simulate(gains, ((0.0, 0.0, 0.0),), 0.05,
                   initial_state=State(pitch=CONFIG.fall_angle + 0.05))
    assert np.all(run['torque'] == 0.0)


# --------------------------------------------------------------------------------------------
# Linearisation and design
# --------------------------------------------------------------------------------------------

def analytic_linearization(params):
    """Appendix A at theta = 0: M0 q'' + D q' + dG/dtheta theta = B tau, and the yaw line."""
    i1, i2, i3 = params.body_inertia
    m_b, m_w, l_ = params.body_mass, params.wheel_mass, params.pendulum_length
    r, d, g = params.wheel_radius, params.wheel_distance, params.gravity
    j, k, c_a = params.wheel_inertia_axle, params.wheel_inertia_vertical, params.axle_damping
    a11 = m_b + 2.0 * m_w + 2.0 * j / r ** 2
    a22 = i2 + m_b * l_ ** 2
    mass = np.array([[a11, m_b * l_], [m_b * l_, a22]])
    damping = np.array([[2.0 * c_a / r ** 2, -2.0 * c_a / r], [-2.0 * c_a / r, 2.0 * c_a]])
    gravity_gradient = np.array([0.0, -m_b * l_ * g])
    inputs = np.array([[1.0 / r, 1.0 / r], [-1.0, -1.0]])
    inverse = np.linalg.inv(mass)
    a33 = i3 + 2.0 * k + (m_w + j / r ** 2) * d ** 2 / 2.0
    d33 = d ** 2 / (2.0 * r ** 2) * c_a
    state_matrix = np.zeros((4, 4))
    input_matrix = np.zeros((4, 2))
    state_matrix[0, 2] = 1.0                                   # theta' = theta'
    state_matrix[1:3, 0] = -inverse @ gravity_gradient         # (x'', theta'') by theta
    state_matrix[1:3, 1] = -inverse @ damping[:, 0]            # ... by v = x'
    state_matrix[1:3, 2] = -inverse @ damping[:, 1]            # ... by theta'
    input_matrix[1:3, :] = inverse @ inputs
    state_matrix[3, 3] = -d33 / a33                            # a33 psi'' + d33 psi' = ...
    input_matrix[3, :] = np.array([-1.0, 1.0]) * d / (2.0 * r) / a33
    return state_matrix, input_matrix


@pytest.mark.parametrize('params', [
    PARAMS,
    RobotParams(wheel_distance=0.4, pendulum_length=0.3, wheel_radius=0.1, body_mass=12.0,
                wheel_mass=0.8, wheel_inertia_axle=0.01, wheel_inertia_vertical=0.006,
                body_inertia=(0.5, 0.6, 0.3), axle_damping=0.3, gravity=9.8),
], ids=['table2', 'other'])
def test_finite_difference_linearization_matches_appendix_a(params):
    state_matrix, input_matrix = linearize(params)
    expected_a, expected_b = analytic_linearization(params)
    assert state_matrix.shape == (4, 4) and input_matrix.shape == (4, 2)
    np.testing.assert_allclose(state_matrix, expected_a, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(input_matrix, expected_b, rtol=1e-6, atol=1e-8)


def test_upright_is_unstable_open_loop():
    state_matrix, _ = linearize(PARAMS)
    assert np.max(np.linalg.eigvals(state_matrix).real) > 1.0     # falls in about a second


def test_zero_order_hold_of_a_scalar_system():
    a, b, period = -2.0, 3.0, 0.1
    ad, bd = discretize_zoh(np.array([[a]]), np.array([[b]]), period)
    assert ad[0, 0] == pytest.approx(math.exp(a * period), rel=1e-12)
    assert bd[0, 0] == pytest.approx(b * (math.exp(a * period) - 1.0) / a, rel=1e-12)


def test_dlqr_scalar_golden_ratio():
    # x+ = x + u, cost x^2 + u^2: p = 1 + p - p^2 / (1 + p) gives p^2 = p + 1, p = phi.
    phi = (1.0 + math.sqrt(5.0)) / 2.0
    gain, riccati, eigenvalues = dlqr(np.eye(1), np.eye(1), np.eye(1), np.eye(1))
    assert riccati[0, 0] == pytest.approx(phi, rel=1e-12)
    assert gain[0, 0] == pytest.approx(phi / (1.0 + phi), rel=1e-12)   # = 1 / phi
    assert eigenvalues[0] == pytest.approx(1.0 - 1.0 / phi, rel=1e-12)


@pytest.mark.parametrize('a, b, q, r', [(1.2, 0.5, 2.0, 0.7), (0.9, -2.0, 0.3, 5.0)])
def test_dlqr_scalar_closed_form(a, b, q, r):
    # b^2 p^2 + (r (1 - a^2) - q b^2) p - q r = 0, positive root; K = a b p / (r + b^2 p).
    linear = r * (1.0 - a * a) - q * b * b
    p = (-linear + math.sqrt(linear ** 2 + 4.0 * b * b * q * r)) / (2.0 * b * b)
    gain, riccati, _ = dlqr(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    assert riccati[0, 0] == pytest.approx(p, rel=1e-10)
    assert gain[0, 0] == pytest.approx(a * b * p / (r + b * b * p), rel=1e-10)


def test_design_uses_zoh_forward_euler_integrals_and_dlqr(gains):
    period = CONFIG.sample_period
    ad, bd = discretize_zoh(gains.continuous_a, gains.continuous_b, period)
    block = scipy.linalg.expm(np.block([[gains.continuous_a, gains.continuous_b],
                                        [np.zeros((2, 6))]]) * period)
    np.testing.assert_allclose(gains.discrete_a[:4, :4], block[:4, :4], rtol=1e-12)
    np.testing.assert_allclose(gains.discrete_b[:4], block[:4, 4:], rtol=1e-12)
    np.testing.assert_allclose(gains.discrete_a[:4, :4], ad)
    # Forward Euler: xi_v[k+1] = xi_v[k] + T v[k], xi_w[k+1] = xi_w[k] + T psi'[k].
    np.testing.assert_array_equal(gains.discrete_a[4:], [[0, period, 0, 0, 1, 0],
                                                         [0, 0, 0, period, 0, 1]])
    np.testing.assert_array_equal(gains.discrete_b[4:], np.zeros((2, 2)))
    weights = np.diag([CONFIG.q_pitch, CONFIG.q_velocity, CONFIG.q_pitch_rate,
                       CONFIG.q_yaw_rate, CONFIG.q_velocity_integral,
                       CONFIG.q_yaw_rate_integral])
    gain, _, _ = dlqr(gains.discrete_a, gains.discrete_b, weights,
                      CONFIG.r_torque * np.eye(2))
    np.testing.assert_allclose(gains.gain, gain, rtol=1e-12)
    assert gains.gain.shape == (2, 6)
    assert gains.period == CONFIG.sample_period


def test_linearised_discrete_closed_loop_is_stable(gains):
    closed_loop = gains.discrete_a - gains.discrete_b @ gains.gain
    eigenvalues = np.linalg.eigvals(closed_loop)
    assert np.max(np.abs(eigenvalues)) < 1.0
    np.testing.assert_allclose(np.sort_complex(eigenvalues),
                               np.sort_complex(gains.closed_loop_eigenvalues), atol=1e-12)


def test_linearised_closed_loop_with_one_millisecond_delay_is_stable(gains):
    # The command of sample k acts from t_k + delay; before that the previous one holds.
    period, delay = CONFIG.sample_period, PHYSICS_STEP
    early_a, early_b = discretize_zoh(gains.continuous_a, gains.continuous_b, delay)
    late_a, late_b = discretize_zoh(gains.continuous_a, gains.continuous_b, period - delay)
    # State (z, xi, u[k-1]); u[k] = -K (z, xi).
    loop = np.zeros((8, 8))
    gain = gains.gain
    loop[:4, :4] = late_a @ early_a - late_b @ gain[:, :4]
    loop[:4, 4:6] = -late_b @ gain[:, 4:]
    loop[:4, 6:] = late_a @ early_b
    loop[4:6, :6] = gains.discrete_a[4:, :6]
    loop[6:, :6] = -gain
    assert np.max(np.abs(np.linalg.eigvals(loop))) < 1.0


def test_gain_signs_make_physical_sense(gains):
    # Leaning forward -> drive the wheels forward (u = -K z with K[:, pitch] < 0).
    assert np.all(gains.gain[:, 0] < 0.0)
    # Turning too fast counter-clockwise -> push the left wheel forward, the right back.
    assert gains.gain[0, 3] < 0.0 < gains.gain[1, 3]


def test_gains_are_read_only(gains):
    with pytest.raises(ValueError):
        gains.gain[0, 0] = 1.0
    with pytest.raises(AttributeError):
        gains.period = 1.0


def test_not_stabilisable_pair_is_refused():
    # The unstable mode 1.1 cannot be reached by the input.
    with pytest.raises(NotStabilisableError, match='not stabilisable'):
        dlqr(np.diag([1.1, 0.5]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1))


def test_unweighted_integral_is_refused():
    with pytest.raises(UnstableClosedLoopError, match='not stable'):
        design_lqr(PARAMS, CONFIG.replace(q_velocity_integral=0.0))
    assert issubclass(UnstableClosedLoopError, ControlDesignError)


def test_design_of_another_robot_and_period_is_stable():
    params = PARAMS.replace(body_mass=20.0, pendulum_length=0.4, wheel_radius=0.1)
    designed = design_lqr(params, CONFIG.replace(sample_period=0.01))
    assert np.max(np.abs(designed.closed_loop_eigenvalues)) < 1.0


# --------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------

def test_default_config_is_valid_and_has_the_20_nm_limit():
    assert CONFIG.max_wheel_torque == 20.0
    assert CONFIG.sample_period == 0.005
    assert isinstance(CONFIG.q_pitch, float)


@pytest.mark.parametrize('field, value, error, message', [
    ('q_pitch', float('nan'), NonFiniteConfigError, 'q_pitch must be finite'),
    ('max_speed', float('inf'), NonFiniteConfigError, 'max_speed must be finite'),
    ('q_velocity', -1.0, OutOfRangeConfigError, r'q_velocity must be >= 0'),
    ('q_yaw_rate_integral', -0.1, OutOfRangeConfigError, r'q_yaw_rate_integral must be >= 0'),
    ('r_torque', 0.0, OutOfRangeConfigError, r'r_torque must be > 0'),
    ('sample_period', -0.005, OutOfRangeConfigError, r'sample_period must be > 0'),
    ('max_wheel_torque', 0.0, OutOfRangeConfigError, r'max_wheel_torque must be > 0'),
    ('max_acceleration', -1.0, OutOfRangeConfigError, r'max_acceleration must be > 0'),
    ('max_yaw_acceleration', 0.0, OutOfRangeConfigError, r'max_yaw_acceleration must be > 0'),
    ('max_yaw_rate', 0.0, OutOfRangeConfigError, r'max_yaw_rate must be > 0'),
    ('cmd_vel_timeout', 0.0, OutOfRangeConfigError, r'cmd_vel_timeout must be > 0'),
    ('fall_angle', 0.0, OutOfRangeConfigError, r'fall_angle must be > 0 and < pi/2'),
    ('fall_angle', math.pi / 2, OutOfRangeConfigError, r'fall_angle must be > 0 and < pi/2'),
    ('q_pitch', 'abc', ControllerConfigError, 'q_pitch must be a number'),
    ('q_pitch', True, ControllerConfigError, 'q_pitch must be a number'),
])
def test_config_validation(field, value, error, message):
    with pytest.raises(error, match=message):
        ControllerConfig(**{field: value})
    assert issubclass(error, ParameterError) and issubclass(error, ValueError)


def test_zero_weights_are_allowed():
    assert ControllerConfig(q_pitch=0.0, q_pitch_rate=0.0).q_pitch == 0.0


def test_config_replace_validates():
    assert CONFIG.replace(max_speed=1.0).max_speed == 1.0
    with pytest.raises(OutOfRangeConfigError, match='max_speed'):
        CONFIG.replace(max_speed=-1.0)


# --------------------------------------------------------------------------------------------
# Reference shaping and timeouts
# --------------------------------------------------------------------------------------------

def test_shape_reference_ramps_at_the_acceleration_limits():
    config = CONFIG.replace(max_acceleration=0.5, max_yaw_acceleration=2.0)
    v_ref, w_ref = shape_reference((0.0, 0.0), (1.0, 1.0), 0.1, config)
    assert v_ref == pytest.approx(0.05) and w_ref == pytest.approx(0.2)
    v_ref, w_ref = shape_reference((0.0, 0.0), (-1.0, -1.0), 0.1, config)
    assert v_ref == pytest.approx(-0.05) and w_ref == pytest.approx(-0.2)
    v_ref, w_ref = shape_reference((0.3, -0.1), (0.0, 0.0), 0.2, config)
    assert v_ref == pytest.approx(0.2) and w_ref == pytest.approx(0.0)   # no overshoot


def test_shape_reference_reaches_the_target_without_overshoot():
    reference = (0.0, 0.0)
    for _ in range(1000):
        reference = shape_reference(reference, (0.5, -1.0), 0.005, CONFIG)
    assert reference == (0.5, -1.0)


def test_shape_reference_clips_to_the_speed_limits():
    config = CONFIG.replace(max_speed=1.5, max_yaw_rate=2.0)
    assert shape_reference((0.0, 0.0), (10.0, -10.0), 100.0, config) == (1.5, -2.0)
    assert shape_reference((1.5, 2.0), (-10.0, 10.0), 0.0, config) == (1.5, 2.0)   # dt = 0


def test_shape_reference_treats_non_finite_targets_as_zero():
    assert shape_reference((0.0, 0.0), (float('nan'), float('inf')), 1.0, CONFIG) == (0.0, 0.0)


def test_command_target_and_timeouts():
    command = (0.4, -0.2)
    assert command_target(command, 10.0, 10.3, 0.5) == command
    assert command_target(command, 10.0, 10.5, 0.5) == command        # age == timeout: fresh
    assert command_target(command, 10.0, 10.6, 0.5) == (0.0, 0.0)
    assert command_target(None, None, 1.0, 0.5) == (0.0, 0.0)
    assert command_target(command, None, 1.0, 0.5) == (0.0, 0.0)
    assert command_target(command, 10.0, 9.0, 0.5) == (0.0, 0.0)      # clock went backwards
    assert command_target((float('nan'), 0.0), 10.0, 10.1, 0.5) == (0.0, 0.0)
    assert not is_stale(1.0, 1.05, 0.1)
    assert is_stale(1.0, 1.2, 0.1)


# --------------------------------------------------------------------------------------------
# The controller update
# --------------------------------------------------------------------------------------------

UPRIGHT = (0.0, 0.0, 0.0, 0.0)


def test_the_law_at_rest_gives_zero_torque(gains):
    state, torques, info = law(gains, CONFIG, ControllerState(), UPRIGHT, (0.0, 0.0),
                               CONFIG.sample_period)
    assert torques == (0.0, 0.0)
    assert state == ControllerState()
    assert not info['fallen'] and not info['invalid_measurement']


def test_the_law_matches_the_gain_formula(gains):
    ctrl_state = ControllerState(v_ref=0.3, w_ref=0.2, integral_v=0.01, integral_w=-0.02)
    measurement = [0.05, 0.2, -0.1, 0.25]
    target = (0.3, 0.2)
    new_state, torques, info = law(gains, CONFIG, ctrl_state, measurement, target,
                                   CONFIG.sample_period)
    feedforward = gains.feedforward @ np.array(target)
    error = np.array([0.05 - feedforward[0], 0.2 - 0.3, -0.1, 0.25 - 0.2, 0.01, -0.02])
    expected = feedforward[1:] - gains.gain @ error
    np.testing.assert_allclose(torques, expected, rtol=1e-12)
    assert new_state.integral_v == pytest.approx(0.01 + CONFIG.sample_period * (0.2 - 0.3))
    assert new_state.integral_w == pytest.approx(-0.02 + CONFIG.sample_period * (0.25 - 0.2))
    assert measurement == [0.05, 0.2, -0.1, 0.25]                  # inputs untouched
    assert ctrl_state.integral_v == 0.01
    assert info['reference'] == (0.3, 0.2)


def test_leaning_forward_drives_forward_and_turning_left_is_right_wheel_forward(gains):
    _, torques, _ = law(gains, CONFIG, ControllerState(), (0.05, 0.0, 0.0, 0.0),
                        (0.0, 0.0), CONFIG.sample_period)
    assert torques[0] > 0.0 and torques[1] > 0.0
    state = ControllerState(w_ref=1.0)
    _, torques, _ = law(gains, CONFIG, state, UPRIGHT, (0.0, 1.0), CONFIG.sample_period)
    assert torques[1] > 0.0 > torques[0]


def test_torques_are_clipped(gains):
    _, torques, info = law(gains, CONFIG, ControllerState(), (0.6, 0.0, 2.0, 0.0),
                           (0.0, 0.0), CONFIG.sample_period)
    assert torques == (CONFIG.max_wheel_torque, CONFIG.max_wheel_torque)
    assert info['saturated'] == (True, True)
    assert info['unclipped_torques'][0] > CONFIG.max_wheel_torque


def test_anti_windup_stops_the_integral_while_saturated(gains):
    config = CONFIG.replace(max_wheel_torque=0.5)
    state = ControllerState(v_ref=0.5)
    for _ in range(200):
        state, torques, info = law(gains, config, state, UPRIGHT, (0.5, 0.0),
                                   config.sample_period)
        assert info['saturated'] == (True, True)
        assert abs(torques[0]) == 0.5
    assert state.integral_v == 0.0
    # The same without saturation integrates: 10 samples of -0.5 m/s.
    free = ControllerState(v_ref=0.5)
    for _ in range(10):
        free, _, info = law(gains, CONFIG, free, UPRIGHT, (0.5, 0.0), CONFIG.sample_period)
        assert info['saturated'] == (False, False)
    assert free.integral_v == pytest.approx(-0.5 * 10 * CONFIG.sample_period)


def test_anti_windup_lets_the_integral_unwind(gains):
    # A large negative travel error saturates the wheels backwards; moving forward faster
    # than the reference shrinks the integral's push, so it is allowed.
    config = CONFIG.replace(max_wheel_torque=1.0)
    state = ControllerState(integral_v=-1.0)
    new_state, _, info = law(gains, config, state, (0.0, 0.3, 0.0, 0.0), (0.0, 0.0),
                             config.sample_period)
    assert info['unclipped_torques'][0] < -config.max_wheel_torque
    assert new_state.integral_v == pytest.approx(-1.0 + config.sample_period * 0.3)


@pytest.mark.parametrize('pitch', [0.71, -0.71, 3.0])
def test_fallen_robot_gets_zero_torque_and_a_reset(gains, pitch):
    state = ControllerState(v_ref=1.0, w_ref=0.5, integral_v=0.3, integral_w=0.1)
    new_state, torques, info = law(gains, CONFIG, state, (pitch, 1.0, 0.0, 0.0),
                                   (1.0, 0.5), CONFIG.sample_period)
    assert torques == (0.0, 0.0)
    assert info['fallen']
    assert new_state == ControllerState(fallen=True)
    # Just inside the fall angle the controller acts.
    _, torques, info = law(gains, CONFIG, new_state, (0.69, 0.0, 0.0, 0.0),
                           (0.0, 0.0), CONFIG.sample_period)
    assert not info['fallen'] and torques[0] > 0.0


@pytest.mark.parametrize('index', range(4))
def test_non_finite_measurement_gives_zero_torque_and_keeps_the_state(gains, index):
    measurement = [0.01, 0.1, 0.0, 0.0]
    measurement[index] = float('nan')
    state = ControllerState(v_ref=0.2, integral_v=0.1)
    new_state, torques, info = law(gains, CONFIG, state, measurement, (0.2, 0.0),
                                   CONFIG.sample_period)
    assert torques == (0.0, 0.0)
    assert info['invalid_measurement']
    assert new_state is state


def test_zero_time_step_integrates_nothing(gains):
    state = ControllerState(integral_v=0.1)
    new_state, _, _ = law(gains, CONFIG, state, (0.0, 0.5, 0.0, 0.0), (1.0, 0.0), 0.0)
    assert new_state.integral_v == 0.1 and new_state.v_ref == 0.0


# --------------------------------------------------------------------------------------------
# IMU
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize('pitch', [-3.0, -2.0, -1.2, -0.3, 0.0, 0.1, 0.7, 1.5, 2.5, 3.1])
@pytest.mark.parametrize('yaw', [-2.5, 0.0, 0.4, 3.0])
def test_measurement_from_imu_inverts_the_sensor_model(pitch, yaw):
    state = State(pitch=pitch, yaw=yaw, pitch_rate=0.7, yaw_rate=-1.3)
    quaternion = body_orientation(state)
    imu = measurement_from_imu(quaternion, body_rates(state))
    assert imu.pitch == pytest.approx(pitch, abs=1e-12)
    assert imu.pitch_rate == pytest.approx(0.7, abs=1e-12)
    assert imu.yaw_rate == pytest.approx(-1.3, abs=1e-12)
    x, y, z, w = quaternion
    if abs(pitch) <= math.pi / 2:     # the textbook formula agrees where it is valid
        assert math.asin(2.0 * (w * y - x * z)) == pytest.approx(pitch, abs=1e-9)
    scaled = measurement_from_imu([2.0 * value for value in quaternion], body_rates(state))
    assert scaled.pitch == pytest.approx(pitch, abs=1e-12)


@pytest.mark.parametrize('quaternion, rates', [
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.0, 1.0), (0.0, 0.0)),
    ((0.0, float('nan'), 0.0, 1.0), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.0, 1.0), (0.0, float('inf'), 0.0)),
    ((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    (None, (0.0, 0.0, 0.0)),
])
def test_invalid_imu_samples_are_refused(quaternion, rates):
    with pytest.raises(InvalidImuError):
        measurement_from_imu(quaternion, rates)


def test_module_does_not_import_ros():
    code = 'import sys, twbmr_ros.core.controller; sys.exit("rclpy" in sys.modules)'
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))
    assert subprocess.run([sys.executable, '-c', code], cwd=root).returncode == 0


def test_controller_settings_cover_every_field():
    settings = CONTROLLER_SETTINGS
    assert [s.field for s in settings] == [f.name for f in fields(ControllerConfig)]
    assert all(s.default == getattr(CONFIG, s.field) and s.unit and s.rule.text
               for s in settings)
    config = controller_config_from_mapping({'max_speed': 1.0, 'robot.wheel_radius': 0.3})
    assert config == CONFIG.replace(max_speed=1.0)
    with pytest.raises(OutOfRangeConfigError, match='fall_angle'):
        controller_config_from_mapping({'fall_angle': 2.0})


def test_command_schedule_applies_stamped_commands_from_their_stamp():
    from twbmr_ros.core.controller.commands import schedule_command, select_command
    schedule = ()
    for when, v in ((300, 3.0), (100, 1.0), (200, 2.0)):     # arrival order is irrelevant
        schedule = schedule_command(schedule, when, v, -v)
    assert [entry[0] for entry in schedule] == [100, 200, 300]
    assert select_command(schedule, 50) == (None, schedule)
    active, rest = select_command(schedule, 250)
    assert active == (200, 2.0, -2.0) and rest == ((200, 2.0, -2.0), (300, 3.0, -3.0))
    assert select_command(rest, 10_000)[0] == (300, 3.0, -3.0)
    assert schedule == ((100, 1.0, -1.0), (200, 2.0, -2.0), (300, 3.0, -3.0))   # unchanged
    full = ()
    for when in range(100):
        full = schedule_command(full, when, 0.0, 0.0, capacity=8)
    assert [entry[0] for entry in full] == list(range(92, 100))
