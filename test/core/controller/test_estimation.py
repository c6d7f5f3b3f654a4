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
Tests of the pure state estimator (no ROS): pitch, speed and rates from raw sensors.

The sensors are synthesised here, independently of the estimator: the gyro is the body rates
of eq. (8), the accelerometer the specific force of `specific_force` moved to the IMU's
mounting point by rigid-body kinematics, both with white noise at the densities of a
BMI088-class MEMS IMU, a turn-on gyro bias of 0.5 deg/s and a bias random walk; the encoders
count 4096 per revolution and their speed is a difference of counts over the sample period.
"""

from dataclasses import fields
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from twbmr_ros.core.config_files import node_configs
from twbmr_ros.core.controller.config import ControllerConfig
from twbmr_ros.core.controller.estimation import (design_filter, direct_measurement, estimate,
                                                  estimator_config_from_mapping,
                                                  ESTIMATOR_SETTINGS, EstimatorConfig,
                                                  EstimatorConfigError, EstimatorDesignError,
                                                  fall_check_pitch, initial_estimator_state,
                                                  InvalidSensorSampleError, NoiseFigures,
                                                  stack_filter_gains)
from twbmr_ros.core.physics.ideal_sensors import (body_orientation, body_rates, measured_pitch,
                                                  specific_force)
from twbmr_ros.core.physics.model import Dynamics, State, wheel_angles
from twbmr_ros.core.physics.robot import RobotParams, stack_robot_params
from twbmr_ros.core.physics.terrain import FLAT, plane, Terrain
from twbmr_ros.core.simulator import scenario
from twbmr_ros.core.simulator.closed_loop import _run_nodes, imu_measurement
from twbmr_ros.core.simulator.scenario import Manoeuvre
from twbmr_ros.core.xp import ARRAY

PARAMS = RobotParams()
DEG = math.pi / 180.0
GYRO_DENSITY = 0.014 * DEG              # rad/s/sqrt(Hz)
ACCEL_DENSITY = 175e-6 * 9.80665        # m/s^2/sqrt(Hz)
BIAS_WALK = 4e-5                        # rad/s/sqrt(s)
TURN_ON_BIAS = np.array([0.5, -0.5, 0.5]) * DEG     # rad/s
RATE = 200.0                            # Hz
PERIOD = 1.0 / RATE
COUNTS = 4096
COUNT_ANGLE = 2.0 * math.pi / COUNTS    # rad
SPEED_QUANTUM = PARAMS.wheel_radius * COUNT_ANGLE / PERIOD   # one count in one sample (m/s)
OFFSET = (0.03, 0.02, 0.05)             # IMU from the centre of mass, in {B} (m)
FIGURES = NoiseFigures(gyro_noise_density=GYRO_DENSITY, accel_noise_density=ACCEL_DENSITY,
                       gyro_bias_random_walk=BIAS_WALK, rate=RATE,
                       encoder_counts_per_revolution=COUNTS)


def filter_config(**changes):
    return EstimatorConfig(estimator='filter', noise=FIGURES, **changes)


def imu_reading(state, accelerations, offset=(0.0, 0.0, 0.0), ground=FLAT):
    """
    Return the exact ``(gyro, accel)`` of an IMU at ``offset`` from the centre of mass.

    Rigid body: ``f_P = f_G + alpha x o + omega x (omega x o)``, with ``omega`` of eq. (8) and
    ``alpha`` its derivative ``(-psi'' s - psi' theta' c, theta'', psi'' c - psi' theta' s)``
    (on a plane too: its frame is inertial; only gravity in {B} changes).
    """
    _, th_dd, psi_dd = accelerations
    s, c = math.sin(state.pitch), math.cos(state.pitch)
    p, w = state.pitch_rate, state.yaw_rate
    omega = np.array(body_rates(state))
    alpha = np.array([-psi_dd * s - w * p * c, th_dd, psi_dd * c - w * p * s])
    o = np.array(offset)
    force = (np.array(specific_force(PARAMS, state, accelerations, ground=ground))
             + np.cross(alpha, o)
             + np.cross(omega, np.cross(omega, o)))
    return omega, force


def encoder_angles(state, reference='chassis'):
    """Return the wheel angles ``(gamma_L, gamma_R)`` as the encoders see them (rad)."""
    angles = np.array(wheel_angles(PARAMS, state)[0])
    return angles - state.pitch if reference == 'body' else angles


class NoisySensors:
    """Gyro, accelerometer and encoders with MEMS noise, bias walk and count quantisation."""

    def __init__(self, seed, gyro_scale=1.0, offset=OFFSET):
        self.rng = np.random.default_rng(seed)
        self.bias = TURN_ON_BIAS.copy()
        self.gyro_sigma = gyro_scale * GYRO_DENSITY * math.sqrt(RATE)
        self.accel_sigma = ACCEL_DENSITY * math.sqrt(RATE)
        self.phase = self.rng.uniform(0.0, 1.0, 2)
        self.counts = None
        self.offset = offset

    def read(self, omega, force, state):
        """Return ``(gyro, accel, wheel_velocities, true gyro bias)`` for one sample."""
        bias = self.bias
        gyro = omega + bias + self.rng.normal(0.0, self.gyro_sigma, 3)
        accel = force + self.rng.normal(0.0, self.accel_sigma, 3)
        self.bias = bias + self.rng.normal(0.0, BIAS_WALK * math.sqrt(PERIOD), 3)
        counts = np.floor(encoder_angles(state) / COUNT_ANGLE + self.phase)
        wheels = np.zeros(2) if self.counts is None else (counts - self.counts) * (
            COUNT_ANGLE / PERIOD)
        self.counts = counts
        return gyro, accel, wheels, bias


def run_estimator(gains, samples):
    """Run `estimate` over ``samples`` of ``(gyro, accel, wheels)``; return the outputs."""
    state = initial_estimator_state()
    outputs, states = [], []
    for gyro, accel, wheels in samples:
        state, measurement = estimate(gains, PARAMS, state, gyro, accel, wheels, PERIOD)
        outputs.append(measurement)
        states.append(state)
    return np.array(outputs), states


def rms(values):
    return float(np.sqrt(np.mean(np.square(values))))


# --------------------------------------------------------------------------------------------
# Settings and design
# --------------------------------------------------------------------------------------------

def test_settings_have_units_rules_descriptions_and_mems_defaults():
    names = [spec.name for spec in ESTIMATOR_SETTINGS]
    for name in ('estimator', 'imu_gyro_noise_density', 'imu_accel_noise_density',
                 'imu_gyro_bias_random_walk', 'imu_rate', 'encoder_counts_per_revolution'):
        assert name in names
    assert len(set(names)) == len(names)
    assert all(spec.description and spec.rule.text and spec.read_only
               for spec in ESTIMATOR_SETTINGS)
    assert all(spec.unit for spec in ESTIMATOR_SETTINGS
               if isinstance(spec.default, float) and spec.default)
    assert EstimatorConfig().estimator == 'auto'  # direct while the imu has an orientation
    figures = NoiseFigures()
    assert figures.gyro_noise_density == pytest.approx(GYRO_DENSITY)
    assert figures.accel_noise_density == pytest.approx(ACCEL_DENSITY)
    assert figures.encoder_counts_per_revolution == COUNTS and figures.rate == RATE
    config = estimator_config_from_mapping({'estimator': 'filter', 'imu_rate': 400.0,
                                            'imu_position': [0.0, 0.0, 0.05]})
    assert config == EstimatorConfig(estimator='filter', imu_position=(0.0, 0.0, 0.05),
                                     noise=NoiseFigures(rate=400.0))
    assert [f.name for f in fields(NoiseFigures)] == [
        'gyro_noise_density', 'accel_noise_density', 'gyro_bias_random_walk', 'rate',
        'encoder_counts_per_revolution']


@pytest.mark.parametrize('name, value', [
    ('estimator', 'kalman'),
    ('estimator', 3),
    ('imu_position', [0.0, 0.0]),
    ('imu_position', [0.0, 0.0, 2.0]),
    ('imu_position', [0.0, float('nan'), 0.0]),
    ('estimator_encoder_reference', 'wheel'),
    ('estimator_wheel_travel_noise', -1e-3),
    ('estimator_initial_pitch_std', 0.0),
    ('estimator_initial_bias_std', float('inf')),
    ('imu_gyro_noise_density', 0.0),
    ('imu_accel_noise_density', -1.0),
    ('imu_gyro_bias_random_walk', 0.0),
    ('imu_rate', float('nan')),
    ('encoder_counts_per_revolution', 0),
    ('encoder_counts_per_revolution', 4096.0),
])
def test_bad_settings_are_refused_naming_the_setting(name, value):
    with pytest.raises(EstimatorConfigError, match=re.escape(name)):
        estimator_config_from_mapping({name: value})


def test_bad_settings_are_refused_when_built_in_python():
    with pytest.raises(EstimatorConfigError, match='imu_rate must be > 0'):
        NoiseFigures(rate=-200.0)
    with pytest.raises(EstimatorConfigError,
                       match='estimator must be one of auto, direct, filter'):
        EstimatorConfig(estimator='ekf')


@pytest.mark.parametrize('period', [0.0, -0.005, float('nan'), float('inf'), None, 'x', True])
def test_design_refuses_a_bad_sample_period(period):
    with pytest.raises(EstimatorDesignError, match='sample_period'):
        design_filter(FIGURES, period, PARAMS)


@pytest.mark.parametrize('gyro, accel, wheels, dt, match', [
    ((0.0, 0.0), (0.0, 0.0, 9.81), (0.0, 0.0), PERIOD, 'gyro must be 3'),
    ((0.0, 0.0, 0.0), (0.0, float('nan'), 9.81), (0.0, 0.0), PERIOD, 'accel must be finite'),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 9.81), None, PERIOD, 'wheel_velocities must be 2'),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 9.81), (0.0, 0.0), -PERIOD, 'dt must be'),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 9.81), (0.0, 0.0), float('nan'), 'dt must be'),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 9.81), (0.0, 0.0), None, 'dt must be'),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 9.81), (0.0, 0.0), True, 'dt must be'),
])
def test_invalid_sensor_samples_are_refused(gyro, accel, wheels, dt, match):
    gains = design_filter(FIGURES, PERIOD, PARAMS)
    with pytest.raises(InvalidSensorSampleError, match=match):
        estimate(gains, PARAMS, initial_estimator_state(), gyro, accel, wheels, dt)


def steady_pitch_response(figures, tilt=0.01, duration=0.5):
    """
    Return how far the estimate follows a tilted accelerometer in ``duration`` (fraction).

    A robot at rest, the gyro reading no rotation, the encoders no motion, in steady state:
    from t = 0 the accelerometer reads a tilt of ``tilt`` rad.  Only the accelerometer says
    so; the fraction of the tilt the estimate takes up is the accelerometer's weight.
    """
    gains = design_filter(figures, PERIOD, PARAMS)
    state, _ = estimate(gains, PARAMS, initial_estimator_state(), (0.0, 0.0, 0.0),
                        (0.0, 0.0, PARAMS.gravity), (0.0, 0.0), PERIOD)
    state = state._replace(pitch_covariance=None, yaw_covariance=None)   # steady gains
    tilted = (-PARAMS.gravity * math.sin(tilt), 0.0, PARAMS.gravity * math.cos(tilt))
    for _ in range(int(round(duration / PERIOD))):
        state, measurement = estimate(gains, PARAMS, state, (0.0, 0.0, 0.0), tilted,
                                      (0.0, 0.0), PERIOD)
    return measurement[0] / tilt


def test_the_design_follows_the_noise_figures():
    base = design_filter(FIGURES, PERIOD, PARAMS)
    noisy_gyro = design_filter(FIGURES.replace(gyro_noise_density=10 * GYRO_DENSITY), PERIOD,
                               PARAMS)
    noisy_accel = design_filter(FIGURES.replace(accel_noise_density=10 * ACCEL_DENSITY),
                                PERIOD, PARAMS)
    # More gyro noise: more weight on the accelerometer; more accelerometer noise: less.
    weight = steady_pitch_response(FIGURES)
    more = steady_pitch_response(FIGURES.replace(gyro_noise_density=10 * GYRO_DENSITY))
    less = steady_pitch_response(FIGURES.replace(accel_noise_density=10 * ACCEL_DENSITY))
    assert 0.0 < less < weight < more <= 1.05
    assert noisy_gyro.pitch.gain[0] > base.pitch.gain[0]
    # ... and the steady-state uncertainty is what the figures allow: the pitch error is at
    # least the accelerometer's tilt noise over the filter's time constant, and grows with
    # either noise; coarser encoders make the speed less certain.
    assert base.pitch.std[0] < noisy_gyro.pitch.std[0]
    assert base.pitch.std[0] < noisy_accel.pitch.std[0]
    coarse = design_filter(FIGURES.replace(encoder_counts_per_revolution=256), PERIOD, PARAMS)
    assert coarse.pitch.std[3] > base.pitch.std[3]
    assert coarse.yaw.measurement_noise == pytest.approx((COUNTS / 256) ** 2
                                                         * base.yaw.measurement_noise)


# --------------------------------------------------------------------------------------------
# Exact sensors: convergence to the truth
# --------------------------------------------------------------------------------------------

def kinematic_state(t):
    """
    Return a smooth trajectory of the body (not a dynamic one: the estimator is kinematic).

    It starts accelerating at 2 m/s^2 while pitched and turning, so the first accelerometer
    pitch is off by about ``a / g``: ``(state, (x'', theta'', psi''))`` at ``t`` (s).
    """
    x = 0.4 * t + 0.5 * (1.0 - math.cos(2.0 * t))
    v, x_dd = 0.4 + math.sin(2.0 * t), 2.0 * math.cos(2.0 * t)
    pitch = 0.05 + 0.1 * math.sin(1.7 * t)
    pitch_rate, pitch_dd = 0.17 * math.cos(1.7 * t), -0.289 * math.sin(1.7 * t)
    yaw = 0.6 * t + 0.5 * math.sin(0.9 * t)
    yaw_rate, yaw_dd = 0.6 + 0.45 * math.cos(0.9 * t), -0.405 * math.sin(0.9 * t)
    state = State(x=x, pitch=pitch, yaw=yaw, velocity=v, pitch_rate=pitch_rate,
                  yaw_rate=yaw_rate)
    return state, (x_dd, pitch_dd, yaw_dd)


@pytest.mark.parametrize('offset, reference', [
    ((0.0, 0.0, 0.0), 'chassis'), (OFFSET, 'chassis'), ((-0.04, -0.03, 0.1), 'body')])
def test_with_exact_sensors_the_estimate_converges_to_the_truth(offset, reference):
    gains = design_filter(FIGURES, PERIOD, PARAMS,
                          filter_config(imu_position=offset, encoder_reference=reference))
    samples, truth = [], []
    previous = None
    for k in range(int(30.0 * RATE)):
        state, accelerations = kinematic_state(k * PERIOD)
        omega, force = imu_reading(state, accelerations, offset)
        angles = encoder_angles(state, reference)
        wheels = np.zeros(2) if previous is None else (angles - previous) / PERIOD
        previous = angles
        samples.append((omega + TURN_ON_BIAS, force, wheels))   # exact apart from the bias
        truth.append((state.pitch, state.velocity, state.pitch_rate, state.yaw_rate))
    outputs, states = run_estimator(gains, samples)
    truth = np.array(truth)
    error = outputs - truth
    first_force = samples[0][1]
    assert abs(math.atan2(-first_force[0], first_force[2]) - truth[0, 0]) > 0.15
    assert abs(error[0, 0]) > 0.15                     # starts from the accelerometer pitch
    late = slice(int(20.0 * RATE), None)
    assert np.max(np.abs(error[late, 0])) < 1e-4       # pitch (rad)
    assert np.max(np.abs(error[late, 1])) < 1e-4       # speed (m/s)
    assert np.max(np.abs(error[late, 2])) < 1e-5       # pitch rate (rad/s)
    assert np.max(np.abs(error[late, 3])) < 1e-5       # yaw rate (rad/s)
    np.testing.assert_allclose(states[-1].gyro_bias, TURN_ON_BIAS, atol=1e-5)
    assert states[-1].pitch_covariance is None         # steady-state gains by now
    assert states[-1].yaw_covariance is None and states[-1].roll_covariance is None


def side_slope_run(ground, offset, side_slope):
    """Run the filter on `kinematic_state` on ``ground``; return its pitch and the truth's."""
    gains = design_filter(FIGURES, PERIOD, PARAMS,
                          filter_config(imu_position=offset, side_slope=side_slope))
    samples, truth = [], []
    previous = None
    for k in range(int(30.0 * RATE)):
        state, accelerations = kinematic_state(k * PERIOD)
        omega, force = imu_reading(state, accelerations, offset, ground)
        angles = encoder_angles(state)
        wheels = np.zeros(2) if previous is None else (angles - previous) / PERIOD
        previous = angles
        samples.append((omega + TURN_ON_BIAS, force, wheels))
        truth.append(measured_pitch(state.pitch, state.yaw, ground=ground))
    outputs, _ = run_estimator(gains, samples)
    late = slice(int(20.0 * RATE), None)
    return outputs[late, 0], np.array(truth)[late]


@pytest.mark.parametrize('offset', [(0.0, 0.0, 0.0), OFFSET])
def test_on_a_side_slope_the_pitch_from_the_vertical_follows_the_roll(offset):
    # On a plane the gyro's y axis is the pitch rate from the plane's normal; the pitch the
    # accelerometer reads, from the vertical, changes with the grade along the heading too,
    # which a turn changes at psi' tan(roll) (the body's roll: the grade across it).  With
    # estimator_side_slope the filter takes that from the accelerometer's lateral reading
    # and stays on the truth, driving and turning on a 0.15 rad plane; without it the
    # filter learns the missing rate as a gyro bias and is off by a sizeable part of the
    # grade.  (Within a few per cent of the grade, not exactly: the yaw channel's no-roll
    # constraint and the travel along the plane taken as horizontal, 1 - cos(0.15) = 1.1 % of
    # the 2 m/s^2 here, are level-ground models.)
    ground = plane(Terrain(slope=0.15, slope_direction=0.4))
    estimate_on, truth = side_slope_run(ground, offset, True)
    estimate_off, _ = side_slope_run(ground, offset, False)
    assert np.max(np.abs(estimate_on - truth)) < 0.1 * np.max(np.abs(estimate_off - truth))
    assert np.max(np.abs(estimate_off - truth)) > 0.3 * 0.15
    assert np.max(np.abs(estimate_on - truth)) < 0.05 * 0.15
    # On level ground the switch changes nothing the exact sensors can tell.
    level_on, level_truth = side_slope_run(FLAT, offset, True)
    np.testing.assert_allclose(level_on, level_truth, rtol=0, atol=1e-4)


def test_start_up_and_a_zero_time_step():
    gains = design_filter(FIGURES, PERIOD, PARAMS)
    tilt = 0.2
    accel = (-PARAMS.gravity * math.sin(tilt), 0.0, PARAMS.gravity * math.cos(tilt))
    state, measurement = estimate(gains, PARAMS, initial_estimator_state(),
                                  (0.0, 0.1, 0.0), accel, (1.0, 1.0), PERIOD)
    assert measurement[0] == pytest.approx(tilt, abs=1e-12)      # the accelerometer pitch
    assert measurement[1] == pytest.approx(PARAMS.wheel_radius)  # r (w_L + w_R) / 2
    assert measurement[2] == 0.1 and state.started
    again, repeated = estimate(gains, PARAMS, state, (0.0, 0.1, 0.0), accel, (1.0, 1.0), 0.0)
    assert repeated == pytest.approx(measurement, abs=1e-12)     # dt = 0: nothing moves
    assert again.pitch_covariance is state.pitch_covariance


def test_a_fall_is_checked_on_the_gyro_s_pitch_until_the_filter_has_converged():
    # Start-up: the gyro's pitch is the first accelerometer pitch plus the gyro's integral,
    # whatever the encoders make of the estimate (here a wheel speed of 2 m/s that the
    # accelerometer does not see drags it away).  In steady state: the estimate.
    gains = design_filter(FIGURES.replace(gyro_bias_random_walk=2e-3), PERIOD, PARAMS)
    tilt, rate = 0.1, 0.05
    accel = (-PARAMS.gravity * math.sin(tilt), 0.0, PARAMS.gravity * math.cos(tilt))
    wheels = (2.0 / PARAMS.wheel_radius,) * 2
    state, _ = estimate(gains, PARAMS, initial_estimator_state(), (0.0, rate, 0.0), accel,
                        wheels, 0.0)
    assert fall_check_pitch(gains, state) == pytest.approx(tilt, abs=1e-12)
    for k in range(1, 11):
        state, _ = estimate(gains, PARAMS, state, (0.0, rate, 0.0), accel, (0.0, 0.0), PERIOD)
        assert state.pitch_covariance is not None
        assert fall_check_pitch(gains, state) == pytest.approx(tilt + rate * k * PERIOD,
                                                               abs=1e-12)
    assert abs(state.pitch - state.gyro_pitch) > 0.01       # the estimate went its own way
    while state.pitch_covariance is not None:
        state, _ = estimate(gains, PARAMS, state, (0.0, 0.0, 0.0), accel, (0.0, 0.0), PERIOD)
    assert fall_check_pitch(gains, state) == state.pitch


def test_direct_measurement_is_todays_behaviour():
    state = State(pitch=0.12, yaw=1.0, velocity=0.4, pitch_rate=-0.3, yaw_rate=0.7)
    measured = direct_measurement(body_orientation(state), body_rates(state), state.velocity,
                                  state.yaw_rate)
    assert measured == pytest.approx(imu_measurement(state), abs=1e-12)


# --------------------------------------------------------------------------------------------
# Noisy sensors on the model, open loop
# --------------------------------------------------------------------------------------------

MANOEUVRE = Manoeuvre(duration=20.0, commands=((0.0, 0.0, 0.0), (1.0, 0.5, 0.0),
                                               (6.0, 0.5, 1.0), (10.0, -0.3, 0.0),
                                               (14.0, 0.0, 0.0)),
                      disturbance_time=16.0, disturbance_torques=(5.0, 5.0))


@pytest.fixture(scope='module')
def recording():
    """
    Sensor samples of the model driven open loop by recorded torques.

    The torques are those of a balanced run (`scenario.simulate`, exact measurement): start,
    0.5 m/s, a turn at 1 rad/s, reverse, stop and a 5 N m kick; `Dynamics.step` integrates
    the model with them at 1 kHz, and every 5 ms the noisy sensors read the state and the
    accelerations of the torques in force.
    """
    trace = scenario.simulate(PARAMS, MANOEUVRE)
    assert not trace.fallen
    dynamics = Dynamics(PARAMS)
    sensors = NoisySensors(seed=7)
    state = State(*trace.states[0])
    samples, truth, biases = [], [], []
    steps_per_sample = int(round(PERIOD / trace.t[1]))
    for n in range(len(trace.t) - 1):
        torques = trace.motor[n + 1] + trace.disturbance[n + 1]
        if n % steps_per_sample == 0:
            omega, force = imu_reading(state, dynamics.accelerations(state, torques), OFFSET)
            gyro, accel, wheels, bias = sensors.read(omega, force, state)
            samples.append((gyro, accel, wheels))
            truth.append((state.pitch, state.velocity, state.pitch_rate, state.yaw_rate))
            biases.append(bias)
        state = dynamics.step(state, torques, trace.t[1])
    np.testing.assert_allclose(state, trace.states[-1], atol=1e-9)   # the same run
    return {'samples': samples, 'truth': np.array(truth), 'biases': np.array(biases),
            't': np.arange(len(samples)) * PERIOD}


@pytest.fixture(scope='module')
def noisy_run(recording):
    gains = design_filter(FIGURES, PERIOD, PARAMS, filter_config(imu_position=OFFSET))
    outputs, states = run_estimator(gains, recording['samples'])
    return {'gains': gains, 'error': outputs - recording['truth'], 'states': states}


def test_noisy_pitch_error_is_small_and_unbiased(recording, noisy_run):
    # The steady-state Kalman filter predicts the pitch error's standard deviation from the
    # noise figures alone (0.23 mrad here); allow twice that through the manoeuvres, after
    # the 2 s start-up, and a mean within one standard deviation of zero.
    sigma = noisy_run['gains'].pitch.std[0]
    assert 1e-4 < sigma < 5e-4
    after = recording['t'] >= 2.0
    error = noisy_run['error'][after, 0]
    assert rms(error) < 2.0 * sigma
    assert abs(np.mean(error)) < sigma
    assert np.max(np.abs(noisy_run['error'][:, 0])) < 5e-3       # start-up included
    # The naive accelerometer pitch is far worse during the manoeuvres (the robot's
    # acceleration reads as a tilt).
    naive = np.array([math.atan2(-f[0], f[2]) for _, f, _ in recording['samples']])
    assert rms(naive[after] - recording['truth'][after, 0]) > 10.0 * rms(error)


def test_the_start_up_gains_are_remembered_and_the_same(recording):
    """The start-up updates of a design are computed once; a run with them is the same."""
    from twbmr_ros.core.controller import estimation
    gains = design_filter(FIGURES, PERIOD, PARAMS, filter_config(imu_position=OFFSET))
    estimation._START_UP_MEMO.clear()
    first, first_states = run_estimator(gains, recording['samples'])
    remembered = len(estimation._START_UP_MEMO[id(gains.pitch)][1])
    assert remembered > 100            # the pitch filter starts up for a while
    second, second_states = run_estimator(gains, recording['samples'])
    assert np.array_equal(first, second)
    assert len(estimation._START_UP_MEMO[id(gains.pitch)][1]) == remembered
    # The same covariance objects, found again, not computed anew.
    assert all(a.pitch_covariance is b.pitch_covariance
               for a, b in zip(first_states, second_states))
    # ... and the numbers of a computation without the memo.
    estimation._START_UP_MEMO.clear()
    old = estimation.START_UP_MEMO_UPDATES
    estimation.START_UP_MEMO_UPDATES = 0
    try:
        computed, _ = run_estimator(gains, recording['samples'])
    finally:
        estimation.START_UP_MEMO_UPDATES = old
    assert np.array_equal(first, computed)


def test_noisy_gyro_biases_converge_to_the_true_biases(recording, noisy_run):
    states, biases, t = noisy_run['states'], recording['biases'], recording['t']
    error = np.array([s.gyro_bias for s in states]) - biases
    late = t >= 5.0
    sigma = noisy_run['gains'].pitch.std[1]        # 1e-4 rad/s, from the figures
    np.testing.assert_allclose(np.abs(error[0]), 0.5 * DEG, rtol=0.1)   # starts at zero
    assert rms(error[late, 1]) < 2.5 * sigma
    for axis in (0, 2):                            # roll and yaw axes: 5 % of the bias
        assert rms(error[t >= 10.0, axis]) < 0.05 * 0.5 * DEG
    # With the biases removed the rates are unbiased; their noise is the gyro's own.
    rate_error = noisy_run['error'][late, 2]
    assert abs(np.mean(rate_error)) < 3.0 * sigma
    assert rms(rate_error) < 1.2 * GYRO_DENSITY * math.sqrt(RATE)
    assert abs(np.mean(noisy_run['error'][late, 3])) < 0.05 * 0.5 * DEG


def test_noisy_speed_error_is_far_inside_the_quantisation_bound(recording, noisy_run):
    # A speed from counts differenced over 5 ms is off by up to one count per sample,
    # r 2 pi / 4096 / 5 ms = 61 mm/s; the filter fuses it with the accelerometer.
    raw = np.array([0.5 * PARAMS.wheel_radius * (w[0] + w[1])
                    for _, _, w in recording['samples']]) - recording['truth'][:, 1]
    assert np.max(np.abs(raw[1:])) <= SPEED_QUANTUM
    error = noisy_run['error'][recording['t'] >= 2.0, 1]
    assert np.max(np.abs(error)) < 0.1 * SPEED_QUANTUM
    assert rms(error) < 0.15 * rms(raw)
    assert abs(np.mean(error)) < 1e-3


def test_the_imu_lever_arm_is_compensated(recording, noisy_run):
    # The same samples, the estimator not told that the IMU is 3, 2, 5 cm off the centre of
    # mass: the IMU's own acceleration about the centre of mass reads as tilt.
    gains = design_filter(FIGURES, PERIOD, PARAMS, filter_config())
    outputs, _ = run_estimator(gains, recording['samples'])
    after = recording['t'] >= 2.0
    told = rms(noisy_run['error'][after, 0])
    untold = rms(outputs[after, 0] - recording['truth'][after, 0])
    assert untold > 3.0 * told


@pytest.mark.parametrize('tilt, offset, reference', [
    (0.3, (0.1, 0.0, 0.05), 'chassis'), (-0.3, (-0.1, 0.05, 0.05), 'chassis'),
    (0.2, (0.03, -0.02, 0.05), 'body')])
def test_a_tilted_start_follows_the_linear_error_model(tilt, offset, reference):
    # A robot held still at a tilt, exact sensors, the first accelerometer sample off by
    # delta: the pitch error must decay as the designed (linear, upright) Kalman filter's
    # error, e_k+1 = (I - K_k H) A e_k with the Riccati recursion's start-up gains K_k,
    # whatever the tilt and the IMU's offset from the axis: the encoder travel's lever arm
    # at the tilt is p_z cos(theta) - p_x sin(theta), not the design's l + p_z, and the
    # start-up gain (2e3 rad/m) must not see the difference.  Before the fix: 1e15 rad.
    gains = design_filter(FIGURES, PERIOD, PARAMS,
                          filter_config(imu_position=offset, encoder_reference=reference))
    delta, steps, g = 1e-3, 60, PARAMS.gravity

    def accel(pitch):
        return (-g * math.sin(pitch), 0.0, g * math.cos(pitch))

    state, _ = estimate(gains, PARAMS, initial_estimator_state(), (0.0, 0.0, 0.0),
                        accel(tilt + delta), (0.0, 0.0), PERIOD)
    errors = [state.pitch - tilt]
    for _ in range(steps):
        state, _ = estimate(gains, PARAMS, state, (0.0, 0.0, 0.0), accel(tilt), (0.0, 0.0),
                            PERIOD)
        errors.append(state.pitch - tilt)
    design = gains.pitch
    a, h = design.transition, design.observation
    lever = PARAMS.pendulum_length + offset[2] + (
        PARAMS.wheel_radius if reference == 'body' else 0.0)
    error, covariance = np.array([delta, 0.0, lever * delta, 0.0]), design.initial_covariance
    linear = [delta]
    for _ in range(steps):
        prior = a @ covariance @ a.T + design.process_noise
        gain = prior @ h / (h @ prior @ h + design.measurement_noise)
        covariance = prior - np.outer(gain, h @ prior)
        error = a @ error
        error = error - gain * (h @ error)
        linear.append(error[0])
    errors, linear = np.array(errors), np.array(linear)
    assert errors[0] == pytest.approx(delta, rel=1e-9)
    assert abs(errors[-1]) < 0.01 * delta                      # converged
    # (the estimator integrates by the trapezoidal rule, the design by expm: 5 %)
    assert np.max(np.abs(errors - linear)) < 0.05 * delta


# --------------------------------------------------------------------------------------------
# Closed loop on the estimate
# --------------------------------------------------------------------------------------------

def lockstep_start(initial_pitch, imu_position, seconds):
    """
    Run realistic.yaml in lockstep from a tilt at rest (`_run_nodes`).

    Return the engine, the controller, ``{stamp: true pitch}`` at every physics step and
    ``[(stamp, estimated pitch)]`` at every sample the filter took.
    """
    overrides = {} if imu_position is None else {'imu_position': list(imu_position)}
    engine, controllers = node_configs(
        ['realistic.yaml'], simulator=dict(overrides, **{'lockstep': True,
                                                         'initial_state.pitch': initial_pitch}),
        controller=overrides)
    step_ns = engine.config.step_nanoseconds(1)
    truth = {0: engine.start().robots[0].sim.state.pitch}
    estimates = []

    def observe(record):
        controller = record.controllers[0]
        estimator = controller.estimator
        if estimator is not None:
            estimates.append((controller.estimated_ns, estimator.pitch))

    def observe_step(state):
        truth[state.step * step_ns] = state.robots[0].sim.state.pitch

    _run_nodes(engine, controllers, int(seconds * engine.config.physics_rate),
               observe=observe, observe_step=observe_step)
    return engine, controllers[0], truth, estimates


@pytest.mark.parametrize('initial_pitch, imu_position', [
    (0.15, None), (0.15, (0.0, 0.0, 0.0)), (0.3, (0.1, 0.05, -0.1)),
    (-0.3, (-0.1, 0.0, 0.2))])
def test_realistic_yaml_recovers_from_a_tilted_start(initial_pitch, imu_position):
    # The run (None: realistic.yaml's own imu_position, 3 cm ahead): the filter
    # diverged within 40 ms (-5.9e8 rad) and the robot fell.  Now it stands up, and after
    # the start-up transient the estimate is the truth plus the pitch the accelerometer's
    # bias reads as a tilt, atan2(-(f_x + b_x), f_z + b_z) upright at rest, within the
    # sensor's noise: that of the pitch of one accelerometer sample, N_a sqrt(rate) / g.
    engine, controller, truth, estimates = lockstep_start(initial_pitch, imu_position, 3.0)
    assert truth[0] == initial_pitch
    final = [pitch for stamp, pitch in truth.items() if stamp >= 2.5e9]
    assert np.max(np.abs(final)) < 0.01                      # upright again
    assert np.max(np.abs(list(truth.values()))) < abs(initial_pitch) + 0.05   # never fell
    bias = engine.configs[0].sensors.imu.accel_bias
    gravity, noise = controller.robot.gravity, controller.estimation.noise
    bias_pitch = -math.atan2(bias[0], gravity + bias[2])
    sample_noise = noise.accel_noise_density * math.sqrt(noise.rate) / gravity
    late = np.array([pitch - truth[stamp] - bias_pitch for stamp, pitch in estimates
                     if stamp >= 2.0e9])
    assert len(late) >= 0.9 * noise.rate
    assert np.max(np.abs(late)) < sample_noise
    # Nor did it run off during the start-up (it was at 1e8 rad): its error stays within the
    # first accelerometer pitch's, which reads less than the tilt of a robot starting to fall.
    errors = [pitch - truth[stamp] for stamp, pitch in estimates]
    assert np.max(np.abs(errors)) < abs(initial_pitch) + 0.05


def com_velocity(state):
    """Return the velocity of the body's centre of mass in the world frame (m/s)."""
    s, c = math.sin(state.pitch), math.cos(state.pitch)
    l_ = PARAMS.pendulum_length
    forward = state.velocity + l_ * c * state.pitch_rate
    lateral = state.yaw_rate * l_ * s
    cy, sy = math.cos(state.yaw), math.sin(state.yaw)
    return np.array([cy * forward - sy * lateral, sy * forward + cy * lateral,
                     -l_ * s * state.pitch_rate])


def averaging_imu(state, previous):
    """
    Return ``(gyro, accel)`` of an IMU at the centre of mass averaging over the sample period.

    ``measure`` sees the state only, not the torques, so the accelerometer reads what an IMU
    with a sample-period output filter reads: the change of the centre of mass's velocity
    over the period, plus gravity, in {B} at mid-period; the gyro reads the mean pitch rate
    ``(theta_k - theta_k-1) / T`` and the mean of the other body rates.  The estimator
    assumes instantaneous samples: this model is half a sample late, a test of robustness.
    """
    if previous is None:            # at rest at t = 0 with zero torque
        return imu_reading(state, Dynamics(PARAMS).accelerations(state, (0.0, 0.0)))
    a = (com_velocity(state) - com_velocity(previous)) / PERIOD + np.array(
        [0.0, 0.0, PARAMS.gravity])
    pitch, yaw = 0.5 * (state.pitch + previous.pitch), 0.5 * (state.yaw + previous.yaw)
    cy, sy, c, s = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    in_c = (cy * a[0] + sy * a[1], -sy * a[0] + cy * a[1], a[2])
    force = np.array([c * in_c[0] - s * in_c[2], in_c[1], s * in_c[0] + c * in_c[2]])
    omega = 0.5 * (np.array(body_rates(state)) + np.array(body_rates(previous)))
    omega[1] = (state.pitch - previous.pitch) / PERIOD
    return omega, force


def test_closed_loop_balances_and_tracks_on_the_estimate():
    gains = design_filter(FIGURES, PERIOD, PARAMS, filter_config())
    sensors = NoisySensors(seed=11, offset=(0.0, 0.0, 0.0))
    memory = {'previous': None, 'estimator': initial_estimator_state(), 'log': []}

    def measure(state, ground, xp):
        state = State(*state)
        omega, force = averaging_imu(state, memory['previous'])
        memory['previous'] = state
        gyro, accel, wheels, _ = sensors.read(omega, force, state)
        memory['estimator'], measurement = estimate(gains, PARAMS, memory['estimator'],
                                                    gyro, accel, wheels, PERIOD)
        memory['log'].append((measurement[0] - state.pitch, measurement[1] - state.velocity))
        return measurement

    # A 0.2 m/s^2 ramp keeps the lean of the start below 0.1 rad (0.27 rad per m/s^2).
    config = ControllerConfig(max_acceleration=0.2)
    manoeuvre = Manoeuvre(duration=14.0, commands=((0.0, 0.5, 0.0),))
    trace = scenario.simulate(PARAMS, manoeuvre, config=config, measure=measure)
    assert not trace.fallen
    assert np.max(np.abs(trace.column('pitch'))) < 0.1
    tracking = trace.t >= 4.0                           # 10 s after the 2.5 s ramp
    assert np.max(np.abs(trace.column('velocity')[tracking] - 0.5)) < 0.05 * 0.5
    assert abs(trace.column('yaw')[-1]) < 0.5 * DEG     # no heading drift from the gyro bias
    log = np.array(memory['log'])
    assert rms(log[int(2.0 * RATE):, 0]) < 1e-3         # pitch estimate (rad) in the loop
    assert rms(log[int(2.0 * RATE):, 1]) < 0.1 * SPEED_QUANTUM


def test_module_does_not_import_ros():
    code = 'import sys, twbmr_ros.core.controller.estimation; sys.exit("rclpy" in sys.modules)'
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))
    assert subprocess.run([sys.executable, '-c', code], cwd=root).returncode == 0


# ---- N robots at once (xp = ARRAY) ---------------------------------------------------------
@pytest.mark.parametrize('side_slope', [False, True])
def test_the_estimator_of_n_robots_is_each_robot_s_estimator(side_slope):
    # Two designs (two wheel radii and pendulum lengths) over four robots, through the
    # start-up and into the pitch filter's steady state, with samples read again (dt = 0)
    # and a yaw rate (the roll filter's data-dependent noise; with estimator_side_slope the
    # roll of the lateral readings): robot i gets what it gets alone.
    config = EstimatorConfig(imu_position=(0.03, -0.02, 0.05), side_slope=side_slope)
    robots = [RobotParams(wheel_radius=r, pendulum_length=l)
              for r, l in ((0.2, 0.14), (0.15, 0.3), (0.2, 0.14), (0.15, 0.3))]
    figures = FIGURES.replace(gyro_bias_random_walk=2e-3)       # a start-up of a second
    per_robot = [design_filter(figures, PERIOD, robot, config) for robot in robots]
    gains = stack_filter_gains(per_robot)
    assert len(gains.designs) == 2 and list(gains.which) == [0, 1, 0, 1]
    arrays = stack_robot_params(robots)
    rng = np.random.default_rng(4)
    count = len(robots)
    batch, alone = initial_estimator_state(), [initial_estimator_state()] * count
    for sample in range(400):
        t = sample * PERIOD
        gyro = np.array([rng.normal(0.01, 0.01, count), rng.normal(0.0, 0.2, count),
                         np.full(count, math.pi) + rng.normal(0.0, 0.01, count)])
        accel = np.array([rng.normal(0.3 * math.sin(t), 0.05, count),
                          rng.normal(0.0, 0.05, count), rng.normal(9.81, 0.05, count)])
        wheels = np.array([rng.normal(-3.0, 0.5, count), rng.normal(3.0, 0.5, count)])
        dt = 0.0 if sample % 97 == 1 else PERIOD
        batch, values = estimate(gains, arrays, batch, tuple(gyro), tuple(accel),
                                 tuple(wheels), dt, ARRAY)
        for i in range(count):
            alone[i], own = estimate(per_robot[i], robots[i], alone[i], gyro[:, i].tolist(),
                                     accel[:, i].tolist(), wheels[:, i].tolist(), dt)
            # numpy's sin/cos and atan2 against libm's: to rounding.
            assert np.allclose([np.broadcast_to(v, (count,))[i] for v in values], own,
                               rtol=1e-12, atol=1e-12), (sample, i)
            roll = batch.roll_covariance[i]
            assert (alone[i].roll_covariance is None) == bool(np.isnan(roll))
            if alone[i].roll_covariance is not None:
                assert roll == pytest.approx(alone[i].roll_covariance[0, 0], rel=1e-9)
            checked = np.broadcast_to(fall_check_pitch(gains, batch, ARRAY), (count,))[i]
            assert checked == pytest.approx(fall_check_pitch(per_robot[i], alone[i]),
                                            rel=1e-12, abs=1e-12), (sample, i)
            design = gains.which[i]
            ours = batch.pitch_covariance[design]
            assert (ours is None) == (alone[i].pitch_covariance is None)
            if ours is not None:
                assert np.array_equal(ours, alone[i].pitch_covariance)
    # The pitch filters reached their steady state, the roll filters of some robots only
    # (each on its own data; the other pitch of estimator_side_slope leaves all starting).
    assert all(covariance is None for covariance in batch.pitch_covariance)
    assert np.isnan(batch.roll_covariance).sum() < count
    assert side_slope or np.isnan(batch.roll_covariance).sum() > 0
