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
Unit tests of the sensor models: statistics, kinematics and dead reckoning.

The noise is checked by its sample statistics (standard deviation, Allan deviation, the
variance of many independent bias walks), the lever arm against the second difference of
the position of a point of the body along trajectories of the model, and the wheel odometry
against circles driven in closed form.
"""

import math
import os
import struct

from helpers import random_states, rot_y, rot_z
import numpy as np
import pytest

from twbmr_ros.core.config_files import read_parameters
from twbmr_ros.core.controller.supervisor import CONTROLLER_NODE_SETTINGS
from twbmr_ros.core.physics.actuators import check_motor_delay, MOTOR_SETTINGS, MotorConfig
from twbmr_ros.core.physics.ideal_sensors import body_rates, specific_force
from twbmr_ros.core.physics.model import Dynamics, State, wheel_angles
from twbmr_ros.core.physics.robot import RobotParams, stack_robot_params
from twbmr_ros.core.physics.sensor_models import (body_angular_acceleration, delay_line,
                                                  encoder_reading, EncoderConfig, EncoderState,
                                                  imu_covariances, imu_reading, imu_steps,
                                                  ImuConfig, ImuState, initial_imu_state,
                                                  LatencyConfig, OdometryConfig, push, quantise,
                                                  robot_generators, RobotStreams, SENSING_SETTINGS,
                                                  SensingConfig, wheel_odometry,
                                                  WheelOdometryState)
from twbmr_ros.core.settings import (build, InconsistentParametersError,
                                     OutOfRangeParameterError, ParameterError)
from twbmr_ros.core.simulator.simulation import simulator_config_from_mapping, SIMULATOR_SETTINGS
from twbmr_ros.core.xp import ARRAY
import yaml

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))
PARAMS = RobotParams()
RATE = 200.0
DT = 1.0 / RATE
TRUE_RATES = (-0.0, 0.7, 0.0)
TRUE_FORCE = (0.25, -0.0, 9.81)
ALPHA = (0.3, -1.2, 0.8)


def _bits(values):
    return [struct.pack('<d', value) for value in values]


def _noise(config, samples, seed=5):
    """Return the readings minus the truth over ``samples`` samples at RATE, each (n, 3)."""
    rng, state = np.random.default_rng(seed), initial_imu_state(config)
    gyro, accel = np.empty((samples, 3)), np.empty((samples, 3))
    for k in range(samples):
        state, gyro[k], accel[k] = imu_reading(config, state, rng, (0.0, 0.0, 0.0),
                                               (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), DT)
    return gyro, accel


# --- everything off -------------------------------------------------------------------------


def test_defaults_return_the_exact_values_bit_for_bit():
    config = SensingConfig()
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    state = initial_imu_state(config.imu)
    new, rates, force = imu_reading(config.imu, state, rng, TRUE_RATES, TRUE_FORCE, ALPHA, DT)
    assert _bits(rates) == _bits(TRUE_RATES) and _bits(force) == _bits(TRUE_FORCE)
    assert new == state and rng.bit_generator.state == before      # nothing drawn
    angles, speeds = (1.25, -0.0), (-3.5, 0.0)
    _, positions, velocities = encoder_reading(config.encoder, EncoderState(), angles, speeds,
                                               DT)
    assert _bits(positions) == _bits(angles) and _bits(velocities) == _bits(speeds)
    line = delay_line(config.latency.sensor_delay)
    assert push(line, 'sample')[1] == 'sample'
    assert config.noise_seed == 0


def test_default_covariances_are_the_published_ones():
    from twbmr_ros.ros import conversions
    covariances = imu_covariances(ImuConfig(), RATE)
    assert list(covariances.orientation) == conversions._diagonal(
        3, conversions.ORIENTATION_VARIANCE)
    assert list(covariances.angular_velocity) == conversions._diagonal(
        3, conversions.ANGULAR_VELOCITY_VARIANCE)
    assert list(covariances.linear_acceleration) == conversions._diagonal(
        3, conversions.LINEAR_ACCELERATION_VARIANCE)
    _, _, _, variance = wheel_odometry(OdometryConfig(), PARAMS, WheelOdometryState(),
                                       (0.0, 0.0), DT)
    assert variance == conversions.POSE_VARIANCE


def test_covariances_with_noise():
    config = ImuConfig(gyro_noise_density=2e-4, accel_noise_density=3e-3,
                       publish_orientation=False)
    covariances = imu_covariances(config, 500.0)
    assert covariances.orientation == (-1.0,) + (0.0,) * 8
    np.testing.assert_allclose(np.reshape(covariances.angular_velocity, (3, 3)),
                               np.eye(3) * 4e-8 * 500.0, rtol=1e-12)
    np.testing.assert_allclose(np.reshape(covariances.linear_acceleration, (3, 3)),
                               np.eye(3) * 9e-6 * 500.0, rtol=1e-12)


# --- noise statistics -----------------------------------------------------------------------


def test_white_noise_standard_deviation():
    config = ImuConfig(gyro_noise_density=5e-4, accel_noise_density=2e-3)
    samples = 120_000
    gyro, accel = _noise(config, samples)
    for data, density in ((gyro, 5e-4), (accel, 2e-3)):
        sigma = density * math.sqrt(RATE)
        for axis in range(3):
            assert np.std(data[:, axis]) == pytest.approx(sigma, rel=0.03), axis
            assert abs(np.mean(data[:, axis])) < 5.0 * sigma / math.sqrt(samples)
        correlation = np.corrcoef(data.T)
        assert np.all(np.abs(correlation - np.eye(3)) < 0.02)
    assert abs(np.corrcoef(gyro[:, 0], accel[:, 0])[0, 1]) < 0.02


def test_white_noise_allan_deviation():
    density = 5e-4
    gyro, _ = _noise(ImuConfig(gyro_noise_density=density), 131_072, seed=9)
    taus, deviations = [], []
    for m in (1, 4, 16, 64, 256):
        averages = gyro[:len(gyro) // m * m, 1].reshape(-1, m).mean(axis=1)
        deviation = math.sqrt(0.5 * np.mean(np.diff(averages) ** 2))
        tau = m * DT
        # White rate noise of density N: sigma(tau) = N / sqrt(tau).
        assert deviation == pytest.approx(density / math.sqrt(tau), rel=0.1), m
        taus.append(tau)
        deviations.append(deviation)
    slope = np.polyfit(np.log(taus), np.log(deviations), 1)[0]
    assert slope == pytest.approx(-0.5, abs=0.03)


def test_bias_random_walk_variance_grows_linearly():
    sigma_g, sigma_a, dt, steps, walks = 0.02, 0.3, 0.01, 100, 1000
    config = ImuConfig(gyro_bias_random_walk=sigma_g, accel_bias_random_walk=sigma_a)
    checks = (10, 25, 50, 100)
    gyro = np.empty((len(checks), walks, 3))
    accel = np.empty((len(checks), walks, 3))
    for w, rng in enumerate(robot_generators(123, walks)):
        state = initial_imu_state(config)
        for k in range(1, steps + 1):
            state, rates, force = imu_reading(config, state, rng, (0.0, 0.0, 0.0),
                                              (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), dt)
            if k in checks:
                index = checks.index(k)
                gyro[index, w], accel[index, w] = rates, force
                assert rates == state.gyro_bias and force == state.accel_bias
    for index, k in enumerate(checks):
        t = k * dt
        for data, sigma in ((gyro[index], sigma_g), (accel[index], sigma_a)):
            assert np.var(data) == pytest.approx(sigma * sigma * t, rel=0.1), (k, sigma)
            assert abs(np.mean(data)) < 5.0 * sigma * math.sqrt(t / data.size)


def test_constant_bias_is_added():
    config = ImuConfig(gyro_bias=(0.01, -0.02, 0.03), accel_bias=(0.1, 0.2, -0.3))
    state = initial_imu_state(config)
    new, rates, force = imu_reading(config, state, None, TRUE_RATES, TRUE_FORCE, ALPHA, DT)
    assert new == state
    np.testing.assert_allclose(rates, np.add(TRUE_RATES, (0.01, -0.02, 0.03)), rtol=1e-15)
    np.testing.assert_allclose(force, np.add(TRUE_FORCE, (0.1, 0.2, -0.3)), rtol=1e-15)


def test_random_terms_need_a_positive_interval():
    with pytest.raises(ValueError, match='since the last IMU sample'):
        imu_reading(ImuConfig(gyro_noise_density=1e-4), initial_imu_state(ImuConfig()),
                    np.random.default_rng(0), TRUE_RATES, TRUE_FORCE, ALPHA, 0.0)


# --- seeds ----------------------------------------------------------------------------------


def _sequence(rng, samples=500):
    config = ImuConfig(gyro_noise_density=1e-3, accel_noise_density=1e-2,
                       gyro_bias_random_walk=1e-3, accel_bias_random_walk=1e-2)
    state, out = initial_imu_state(config), []
    for _ in range(samples):
        state, rates, force = imu_reading(config, state, rng, TRUE_RATES, TRUE_FORCE, ALPHA,
                                          DT)
        out.append(rates + force)
    return out


def test_seeded_determinism():
    first = _sequence(robot_generators(7, 1)[0])
    assert first == _sequence(robot_generators(7, 1)[0])
    assert first != _sequence(robot_generators(8, 1)[0])
    three, five = robot_generators(7, 3), robot_generators(7, 5)
    runs = [_sequence(rng) for rng in three]
    # A robot's stream depends on the seed and its index only, and robots differ.
    assert runs[0] == first and runs[2] == _sequence(five[2])
    assert runs[0] != runs[1] and runs[1] != runs[2]


# --- lever arm ------------------------------------------------------------------------------


def _rotation(state):
    return rot_z(state.yaw) @ rot_y(state.pitch)


def _point(params, state, r):
    """Eq. (2) plus R r: the world position of the point r (in {B}) of the body."""
    l_ = params.pendulum_length
    com = np.array([state.x_c + l_ * math.sin(state.pitch) * math.cos(state.yaw),
                    state.y_c + l_ * math.sin(state.pitch) * math.sin(state.yaw),
                    l_ * math.cos(state.pitch)])
    return com + _rotation(state) @ np.asarray(r)


@pytest.mark.parametrize('params', [PARAMS, RobotParams(pendulum_length=0.3, gravity=3.7,
                                                        body_inertia=(0.9, 0.7, 0.4))])
def test_lever_arm_equals_the_acceleration_of_the_point(params):
    dyn = Dynamics(params)
    h = 1e-4
    rng = np.random.default_rng(12)
    gravity = np.array([0.0, 0.0, params.gravity])
    for state in random_states(40, 13, pitch_max=1.4):
        r = tuple(rng.uniform(-0.3, 0.3, 3))
        tau = tuple(rng.uniform(-10.0, 10.0, 2))
        before, after = dyn.step(state, tau, -h), dyn.step(state, tau, h)
        a_point = (_point(params, after, r) - 2.0 * _point(params, state, r)
                   + _point(params, before, r)) / h ** 2
        expected = _rotation(state).T @ (a_point + gravity)
        acc = dyn.accelerations(state, tau)
        config = ImuConfig(position=r)
        _, rates, force = imu_reading(config, initial_imu_state(config), None,
                                      body_rates(state), specific_force(params, state, acc),
                                      body_angular_acceleration(state, acc), DT)
        assert rates == body_rates(state)
        np.testing.assert_allclose(force, expected, atol=2e-5 * max(1.0, np.abs(a_point).max()))


def test_angular_acceleration_is_the_derivative_of_the_body_rates():
    dyn = Dynamics(PARAMS)
    h = 1e-5
    for state in random_states(40, 14, pitch_max=1.4):
        tau = (2.0, -5.0)
        rate_dot = (np.array(body_rates(dyn.step(state, tau, h)))
                    - np.array(body_rates(dyn.step(state, tau, -h)))) / (2.0 * h)
        np.testing.assert_allclose(body_angular_acceleration(state, dyn.accelerations(state,
                                                                                      tau)),
                                   rate_dot, atol=1e-6 * max(1.0, np.abs(rate_dot).max()))


# --- encoders -------------------------------------------------------------------------------


def test_quantise_floors_to_whole_counts():
    counts = 4096
    step = 2.0 * math.pi / counts
    for k in (-5000, -1, 0, 1, 7, 4095, 123456):
        for fraction in (0.01, 0.5, 0.99):
            assert quantise((k + fraction) * step, counts) == pytest.approx(k * step,
                                                                            abs=1e-12)
    assert quantise(-0.5 * step, counts) == pytest.approx(-step)
    values = {quantise(a, counts) for a in np.linspace(0.0, 10 * step, 1001)}
    assert len(values) == 11
    angle = 0.123456789
    assert quantise(angle, 0) is angle


def test_velocity_from_counts():
    config = EncoderConfig(counts_per_revolution=2000)
    step = 2.0 * math.pi / 2000
    omega = 1.7                                   # rad/s: 2.7 counts per sample at 200 Hz
    state = EncoderState()
    reported = []
    for k in range(400):
        angles = (omega * k * DT, -omega * k * DT + 0.3)
        state, positions, velocities = encoder_reading(config, state, angles,
                                                       (omega, -omega), DT)
        assert positions == (quantise(angles[0], 2000), quantise(angles[1], 2000))
        if k == 0:
            assert velocities == (0.0, 0.0)
        else:
            reported.append(velocities)
            for v in velocities:                  # whole counts per sample
                assert v * DT / step == pytest.approx(round(v * DT / step), abs=1e-9)
    reported = np.array(reported)
    # Summed over the run the counted angles telescope: within one count of the truth.
    assert abs(reported[:, 0].sum() * DT - omega * 399 * DT) <= step
    assert reported[:, 0].mean() == pytest.approx(omega, abs=step / (399 * DT))
    assert set(np.round(reported[:, 0] * DT / step).astype(int)) == {2, 3}


# --- wheel odometry -------------------------------------------------------------------------


def _circle(v, w, duration, config, params=PARAMS):
    """Odometry along a circle of radius v / w from the origin; returns times, poses, twists."""
    state = WheelOdometryState()
    times, poses, twists, variances = [], [], [], []
    for k in range(int(round(duration * RATE)) + 1):
        t = k * DT
        positions, _ = wheel_angles(params, State(x=v * t, yaw=w * t))
        state, pose, twist, variance = wheel_odometry(config, params, state, positions, DT)
        times.append(t)
        poses.append(pose)
        twists.append(twist)
        variances.append(variance)
    return np.array(times), np.array(poses), np.array(twists), np.array(variances), state


def _on_circle(radius, angle):
    return np.column_stack([radius * np.sin(angle), radius * (1.0 - np.cos(angle)), angle])


def test_odometry_integrates_a_circle_exactly():
    v, w = 0.8, 0.5
    times, poses, twists, _, state = _circle(v, w, 20.0, OdometryConfig())
    np.testing.assert_allclose(poses, _on_circle(v / w, w * times), atol=1e-9)
    np.testing.assert_allclose(twists[1:], np.tile((v, w), (len(times) - 1, 1)), rtol=1e-9)
    assert state.distance == pytest.approx(v * 20.0, rel=1e-12)


def test_odometry_straight_and_on_the_spot():
    _, poses, _, _, _ = _circle(1.2, 0.0, 5.0, OdometryConfig())
    np.testing.assert_allclose(poses[-1], (6.0, 0.0, 0.0), atol=1e-12)
    _, poses, twists, _, state = _circle(0.0, -1.5, 4.0, OdometryConfig())
    np.testing.assert_allclose(poses[-1], (0.0, 0.0, -6.0), atol=1e-12)
    assert twists[-1] == pytest.approx((0.0, -1.5))
    # Turning on the spot the wheels travel d/2 |psi| each.
    assert state.distance == pytest.approx(0.5 * PARAMS.wheel_distance * 6.0, rel=1e-12)


def test_odometry_drift_with_a_radius_error():
    v, w, eps = 0.8, 0.5, 0.01
    config = OdometryConfig(wheel_radius=PARAMS.wheel_radius * (1.0 + eps))
    times, poses, _, _, _ = _circle(v, w, 20.0, config)
    # Every arc is (1 + eps) longer and turns (1 + eps) more: the same circle, run ahead.
    np.testing.assert_allclose(poses, _on_circle(v / w, (1.0 + eps) * w * times), atol=1e-9)
    final = _on_circle(v / w, np.array([w * 20.0]))[0]
    assert np.hypot(*(poses[-1, :2] - final[:2])) > 0.05


def test_odometry_drift_with_a_track_error():
    v, w, delta = 0.8, 0.5, 0.02
    config = OdometryConfig(wheel_distance=PARAMS.wheel_distance * (1.0 + delta))
    times, poses, _, _, _ = _circle(v, w, 20.0, config)
    # The same arc lengths, (1 + delta) less turning: a circle of (1 + delta) the radius.
    np.testing.assert_allclose(poses, _on_circle((1.0 + delta) * v / w,
                                                 w * times / (1.0 + delta)), atol=1e-9)


def test_odometry_variance_grows_with_distance():
    config = OdometryConfig(variance_per_meter=2e-4)
    _, _, _, variances, state = _circle(0.8, 0.5, 10.0, config)
    assert variances[0] == 1e-6
    assert variances[-1] == pytest.approx(1e-6 + 2e-4 * 8.0, rel=1e-9)
    assert np.all(np.diff(variances) > 0.0)


def test_odometry_with_counting_encoders_stays_within_a_count():
    encoder = EncoderConfig(counts_per_revolution=4096)
    step = 2.0 * math.pi / 4096
    odometry, counts = WheelOdometryState(), EncoderState()
    for k in range(2001):
        angles, rates = wheel_angles(PARAMS, State(x=0.5 * k * DT))
        counts, positions, _ = encoder_reading(encoder, counts, angles, rates, DT)
        odometry, pose, _, _ = wheel_odometry(OdometryConfig(), PARAMS, odometry, positions,
                                              DT)
    assert abs(pose[0] - 5.0) <= PARAMS.wheel_radius * step
    assert pose[1] == 0.0 and pose[2] == 0.0


# --- latency --------------------------------------------------------------------------------


@pytest.mark.parametrize('periods', [0, 1, 4])
def test_delay_line(periods):
    line = delay_line(periods)
    out = []
    for k in range(10):
        line, delayed = push(line, k)
        out.append(delayed)
    assert out == [None] * periods + list(range(10 - periods))


# --- settings -------------------------------------------------------------------------------


def test_settings_table():
    names = [spec.name for spec in SENSING_SETTINGS]
    assert names == ['imu_gyro_noise_density', 'imu_accel_noise_density', 'imu_gyro_bias',
                     'imu_accel_bias', 'imu_gyro_bias_random_walk',
                     'imu_accel_bias_random_walk', 'imu_position', 'publish_orientation',
                     'imu_rate', 'encoder_counts_per_revolution', 'odometry_wheel_radius',
                     'odometry_wheel_distance', 'odometry_variance_per_meter', 'sensor_delay',
                     'noise_seed']
    for spec in SENSING_SETTINGS:
        assert spec.per_robot == (spec.name not in ('noise_seed', 'imu_rate', 'sensor_delay')), \
            spec.name
        assert spec.description, spec.name
    assert set(names) <= {spec.name for spec in SIMULATOR_SETTINGS}    # the simulator's


@pytest.mark.parametrize('cls, field, value, name', [
    (ImuConfig, 'gyro_noise_density', -1e-4, 'imu_gyro_noise_density'),
    (ImuConfig, 'accel_noise_density', -1e-3, 'imu_accel_noise_density'),
    (ImuConfig, 'gyro_bias_random_walk', -1e-6, 'imu_gyro_bias_random_walk'),
    (ImuConfig, 'accel_bias_random_walk', -1e-6, 'imu_accel_bias_random_walk'),
    (ImuConfig, 'rate', -200.0, 'imu_rate'),
    (EncoderConfig, 'counts_per_revolution', -1, 'encoder_counts_per_revolution'),
    (OdometryConfig, 'wheel_radius', -0.2, 'odometry_wheel_radius'),
    (OdometryConfig, 'variance_per_meter', -1e-4, 'odometry_variance_per_meter'),
    (LatencyConfig, 'sensor_delay', -1, 'sensor_delay'),
    (SensingConfig, 'noise_seed', -1, 'noise_seed'),
])
def test_bad_values_are_refused(cls, field, value, name):
    with pytest.raises(OutOfRangeParameterError, match=name):
        cls(**{field: value})


def test_bad_types_and_prefixed_names():
    with pytest.raises(ParameterError, match='encoder_counts_per_revolution must be an '
                                             'integer'):
        EncoderConfig(counts_per_revolution=4096.0)
    with pytest.raises(ParameterError, match=r'imu_gyro_bias must have 3 elements'):
        ImuConfig(gyro_bias=(0.0, 0.0))
    with pytest.raises(ParameterError, match=r'imu_position\[2\] \(z\) must be finite'):
        ImuConfig(position=(0.0, 0.0, math.nan))
    with pytest.raises(OutOfRangeParameterError, match='robot2.imu_accel_noise_density'):
        build(SensingConfig, {'robot2.imu_accel_noise_density': -1.0}, prefix='robot2.')
    with pytest.raises(ParameterError, match='sensor_delay'):
        delay_line(-2)


def test_imu_rate_must_divide_the_physics_rate():
    assert imu_steps(ImuConfig(), 1000.0, 200.0) == 5
    assert imu_steps(ImuConfig(rate=500.0), 1000.0, 200.0) == 2
    for rate in (400.0, 3000.0):
        with pytest.raises(InconsistentParametersError, match='imu_rate'):
            imu_steps(ImuConfig(rate=rate), 1000.0, 200.0)


# --- config/realistic.yaml ------------------------------------------------------------------


def test_realistic_yaml_turns_every_model_on():
    config_dir = os.path.join(ROOT, 'config')
    values = read_parameters(os.path.join(config_dir, 'realistic.yaml'))
    known = {spec.name: spec for spec in SENSING_SETTINGS + MOTOR_SETTINGS + SIMULATOR_SETTINGS
             + CONTROLLER_NODE_SETTINGS}
    for name, value in values.items():
        assert name in known, name
        kind = known[name].kind
        if kind == 'double':
            assert type(value) is float, name           # ROS refuses 1 for a double
            # rclpy's parameter_dict_from_yaml_file reads str(value) again: 4e-06 is a string.
            assert type(yaml.safe_load(str(value))) is float, name
        elif kind == 'double_array':
            assert all(type(v) is float for v in value), name
        elif kind == 'integer':
            assert type(value) is int, name
        elif kind == 'bool':
            assert type(value) is bool, name
    sensing, motor = build(SensingConfig, values), build(MotorConfig, values)
    everything = read_parameters(*(os.path.join(config_dir, name) for name in (
        'robot.yaml', 'simulator.yaml', 'realistic.yaml')))
    simulator = simulator_config_from_mapping(everything)
    assert motor.enabled and motor.time_constant > 0.0 and motor.delay_steps > 0
    check_motor_delay(motor, simulator.physics_rate)
    imu = sensing.imu
    assert min(imu.gyro_noise_density, imu.accel_noise_density, imu.gyro_bias_random_walk,
               imu.accel_bias_random_walk) > 0.0
    assert any(imu.gyro_bias) and any(imu.accel_bias)
    assert 0.01 < math.hypot(*imu.position) < 0.1                   # a few cm
    assert imu_steps(imu, simulator.physics_rate, simulator.publish_rate) >= 1
    assert sensing.encoder.counts_per_revolution == 4 * 500 * 26
    assert sensing.odometry.wheel_radius > 0.0 and sensing.odometry.variance_per_meter > 0.0
    assert sensing.latency.sensor_delay > 0
    # The data sheet conversions of the comments: ICM-42688-P 0.0028 dps/sqrt(Hz), 70 ug/sqrt(Hz).
    assert imu.gyro_noise_density == pytest.approx(0.0028 * math.pi / 180.0, rel=1e-3)
    assert imu.accel_noise_density == pytest.approx(70e-6 * 9.80665, rel=1e-3)


# ---- N robots at once (xp = ARRAY) ---------------------------------------------------------
def test_one_draw_of_a_block_is_the_draws_of_its_samples_one_by_one():
    # What RobotStreams rests on: numpy's Generator gives the same numbers in one call of
    # 12 B as in B calls of 12.
    block, single = np.random.default_rng(17), np.random.default_rng(17)
    ones = np.concatenate([single.standard_normal(12) for _ in range(37)])
    assert np.array_equal(block.standard_normal(12 * 37), ones)


def test_each_robot_of_the_streams_draws_its_own_generator_s_stream():
    seeds = (4, 9, 4, 123)                    # two robots of one seed: two equal streams
    streams = RobotStreams([robot_generators(seed, 1)[0] for seed in seeds], block=5)
    alone = [robot_generators(seed, 1)[0] for seed in seeds]
    for call in range(23):                    # more than 4 blocks, and a partial one
        count = 12 if call % 7 else 3         # a cursor that does not fall on a block edge
        drawn = streams.standard_normal(count)
        assert drawn.shape == (count, len(seeds))
        for i, rng in enumerate(alone):
            assert np.array_equal(drawn[:, i], rng.standard_normal(count))


def _realistic_imu():
    return ImuConfig(gyro_noise_density=4.9e-5, accel_noise_density=6.9e-4,
                     gyro_bias=(0.004, -0.0025, 0.003), accel_bias=(0.08, -0.05, 0.12),
                     gyro_bias_random_walk=3.5e-6, accel_bias_random_walk=2e-4,
                     position=(0.03, -0.02, 0.05))


def test_the_imu_of_n_robots_is_each_robot_s_imu():
    config, states = _realistic_imu(), random_states(6, seed=8)
    robots = [RobotParams(pendulum_length=0.1 + 0.05 * i) for i in range(len(states))]
    streams = RobotStreams([robot_generators(i, 1)[0] for i in range(len(states))])
    alone = [robot_generators(i, 1)[0] for i in range(len(states))]
    accelerations = [Dynamics(p).accelerations(s, (1.5, -0.5)) for p, s in
                     zip(robots, states)]
    columns = [np.array(values) for values in zip(*states)]
    state = State(*columns)
    acc = tuple(np.array(values) for values in zip(*accelerations))
    arrays = stack_robot_params(robots)
    array_imu = ImuState(tuple(np.full(6, b) for b in config.gyro_bias),
                         tuple(np.full(6, b) for b in config.accel_bias))
    scalar_imus = [initial_imu_state(config)] * len(states)
    for _ in range(3):                       # the biases walk on: a new state each sample
        rates = body_rates(state, ARRAY)
        force = specific_force(arrays, state, acc, ARRAY)
        alpha = body_angular_acceleration(state, acc, ARRAY)
        array_imu, array_rates, array_force = imu_reading(config, array_imu, streams, rates,
                                                          force, alpha, DT, ARRAY)
        for i, (params, s, a) in enumerate(zip(robots, states, accelerations)):
            scalar_imus[i], own_rates, own_force = imu_reading(
                config, scalar_imus[i], alone[i], body_rates(s), specific_force(params, s, a),
                body_angular_acceleration(s, a), DT)
            # sin and cos of numpy against libm: to rounding.
            assert np.allclose([r[i] for r in array_rates], own_rates, rtol=0, atol=1e-12)
            assert np.allclose([f[i] for f in array_force], own_force, rtol=0, atol=1e-12)
            assert [b[i] for b in array_imu.gyro_bias] == list(scalar_imus[i].gyro_bias)
            assert [b[i] for b in array_imu.accel_bias] == list(scalar_imus[i].accel_bias)


def test_encoders_and_odometry_of_n_robots_are_each_robot_s():
    encoder, odometry = EncoderConfig(counts_per_revolution=52000), OdometryConfig(
        wheel_radius=0.201, wheel_distance=0.595, variance_per_meter=1e-4)
    robots = [RobotParams(wheel_radius=0.15 + 0.02 * i) for i in range(5)]
    arrays = stack_robot_params(robots)
    rng = np.random.default_rng(2)
    array_encoder, array_odometry = EncoderState(), WheelOdometryState(x=0.5, y=-1.0, yaw=0.3)
    scalar = [(EncoderState(), WheelOdometryState(x=0.5, y=-1.0, yaw=0.3)) for _ in robots]
    angles = np.zeros((2, len(robots)))
    for sample in range(40):
        # Straight, turning and on the spot (dpsi of either sign, and below the series' 1e-4).
        angles = angles + rng.normal(0.05, 0.05, angles.shape) * (sample % 3)
        angles[1] += (sample % 4 == 0) * rng.normal(0.0, 1e-5, len(robots))
        rates = rng.normal(0.0, 1.0, angles.shape)
        array_encoder, positions, velocities = encoder_reading(
            encoder, array_encoder, tuple(angles), tuple(rates), DT, ARRAY)
        array_odometry, pose, twist, variance = wheel_odometry(
            odometry, arrays, array_odometry, positions, DT, ARRAY)
        for i, params in enumerate(robots):
            own_encoder, own_positions, own_velocities = encoder_reading(
                encoder, scalar[i][0], angles[:, i].tolist(), rates[:, i].tolist(), DT)
            own_odometry, own_pose, own_twist, own_variance = wheel_odometry(
                odometry, params, scalar[i][1], own_positions, DT)
            scalar[i] = (own_encoder, own_odometry)
            # Only +, -, *, / and floor: the same numbers.
            assert [p[i] for p in positions] == list(own_positions)
            assert [np.broadcast_to(v, (len(robots),))[i] for v in velocities] == \
                list(own_velocities)
            assert np.broadcast_to(variance, (len(robots),))[i] == own_variance
            assert [np.broadcast_to(t, (len(robots),))[i] for t in twist] == list(own_twist)
            assert np.allclose([np.broadcast_to(p, (len(robots),))[i] for p in pose],
                               own_pose, rtol=0, atol=1e-12)
