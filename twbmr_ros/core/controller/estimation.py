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
What the controller measures on a real robot: pitch, speed and rates from raw sensors.

The controller needs ``(pitch, velocity, pitch_rate, yaw_rate)`` at every sample.  With
``estimator = 'direct'`` (today's behaviour) the pitch comes from the IMU's orientation
and the speed and yaw rate from odometry (`direct_measurement`).  A real IMU gives no
orientation, only a gyro and an accelerometer (white noise, a drifting gyro bias, perhaps
mounted away from the centre of mass), and real wheel encoders give counts: the speed is a
difference of counts over the sample period.  ``estimator = 'filter'`` estimates the
measurement from those sensors with `estimate`, a pure per-sample update whose gains
`design_filter` computes from the configured noise figures.

The pitch channel
-----------------
Gravity has no horizontal component, so the forward (horizontal, in the chassis frame {C})
acceleration of the IMU point P is the specific force rotated by the pitch alone,

    a_P = cos(theta) f_x + sin(theta) f_z,

whatever the robot does.  With ``p = (p_x, p_y, p_z)`` the position of P in {B} relative to
the axle centre (``p_z = l + offset_z``) and ``rho_x = p_x cos(theta) + p_z sin(theta)`` its
forward distance from the axle, the forward travel of P, ``X_P = x + rho_x``, obeys exactly
(rigid body in the frame {C} turning at psi')

    X_P'' = a_P + psi'^2 rho_x + p_y psi'',

the centripetal (``psi'^2 rho_x``) and yaw-acceleration (``p_y psi''``) terms of the turning
frame; the lateral centripetal acceleration ``v psi'`` is along y and does not enter.  The
encoders measure the travel of the axle centre,
``x_enc = r (gamma_L + gamma_R) / 2 = X_P - rho_x`` (wheel angles relative to the chassis; a
motor on the body measures ``gamma - theta``, so ``x_enc = X_P - rho_x - r theta``).  The filter
state is ``(theta, b, X_P, U = X_P')``, propagated with the gyro and the accelerometer as
inputs (trapezoidal rule)

    theta' = omega_y - b,   b' = 0,   X_P' = U,   U' = a_P + psi'^2 rho_x (+ p_y psi''),

and corrected with the encoder travel.  A pitch error ``dtheta`` shows up as a spurious
forward acceleration ``g dtheta`` that the encoders do not see, so this is the accelerometer
pitch ``atan2(-f_x, f_z)`` compensated for the robot's acceleration as measured by the
encoders, without differentiating the quantised encoder speed (one count in one 5 ms sample
is 0.06 m/s for the default robot, 12 m/s^2 after one more difference): the quantisation is
white noise on the travel, where it really is.  The linearised error model (upright, at rest)

    dtheta' = -db + n_g,   db' = n_b,   dX' = dU,   dU' = g dtheta + n_a,
    h(x_hat) - x_enc = dX - (p_z [+ r]) dtheta - e,

with the noise densities ``N_g`` (gyro), ``N_b`` (bias random walk), ``N_a`` (accelerometer)
and the travel quantisation variance ``E[e^2] = (r q)^2 / 24`` (``q = 2 pi / counts``, two
wheels averaged), is discretised for the sample period (Van Loan), and the steady-state
Kalman gain follows from `scipy.linalg.solve_discrete_are`.  The more the gyro noise, the
larger the gain from the accelerometer/encoder innovation to the pitch.

Away from upright
-----------------
The gains are those of the upright linearisation, whose measurement row takes the travel
offset's slope in the pitch as the lever arm ``p_z (+ r)``; at ``theta`` it is
``rho_x' (+ r) = p_z cos(theta) - p_x sin(theta) (+ r)``.  So a correction that turns the
pitch by ``dtheta`` moves the offset by its gain and by the exact change of the remainder
``rho_x - p_z theta = p_x cos(theta) + p_z (sin(theta) - theta)`` as well: the filter is
then the designed linear one on the offset less that remainder, whose measurement
``p_z theta (+ r theta) - (X_P - x_enc - remainder)`` is exactly linear, and the
prediction holds the rest of the nonlinearity (the remainder's slope, of order
``p_x theta + p_z theta^2 / 2``, times the bias error).  Without it, at the start-up
gains (about 2e3 rad per metre of travel for realistic.yaml's figures: the pitch is read
off the travel of one 5 ms sample) the slope error times the pitch error of the first
sample (0.05 rad for a robot released at 0.15 rad: falling, its accelerometer reads less
than its tilt) became a larger pitch error at every sample, and the estimate diverged.

On a side slope
---------------
The pitch is from the vertical (what the accelerometer reads and the law balances), the
gyro's y axis the rate about the body's pitch axis.  On level ground the two agree; on a
slope the body rolls by the grade across its heading, and a turn changes the grade along
the heading, which omega_y does not see: the pitch from the vertical turns at
``omega_y - tan(roll) psi'`` (`roll_tangent`; 0.15 rad/s turning at 1 rad/s on a 0.15 rad
slope).  The filter built for level ground learns that rate as a gyro bias, and a robot
turning on a slope leaned on a wrong pitch by most of the grade.  With
``estimator_side_slope`` the prediction takes the roll from the accelerometer's lateral
reading (its lateral acceleration taken out), and the pitch rate the law is given is that of
the pitch.  The price on level ground is an accelerometer's lateral bias ``b_y``: it reads
as a roll ``b_y / g`` and adds ``(b_y / g) psi'`` to the pitch rate while turning, which is
why the switch is off by default (config/slope.yaml turns it on).  The yaw channel below
keeps its level-ground constraint (no roll rate about the pitched forward axis), which a
turn across a slope breaks by ``psi' sin`` of the grade along the heading: it is learned as
a transient x bias while turning.

The yaw channel
---------------
Rotated into the chassis frame {C}, the body rates are ``(0, theta', psi')``: the body does
not roll, so the gyro's x and z axes give the yaw rate
``psi' = cos(theta) (omega_z - b_z) - sin(theta) (omega_x - b_x)`` and the constraint
``cos(theta) (omega_x - b_x) + sin(theta) (omega_z - b_z) = 0``.  A filter on
``(psi, b_z)`` integrates the yaw rate and corrects it with the encoder heading
``r (gamma_R - gamma_L) / d`` (quantisation variance ``(r q)^2 / (6 d^2)``); a scalar
filter on ``b_x`` takes the constraint as its measurement (noise: one gyro sample,
``N_g^2 imu_rate``, plus ``psi'^2 var(theta)`` while the pitch is still uncertain).  So no
turn-on bias makes the heading drift, whatever the pitch.

Start-up
--------
The pitch starts from the first accelerometer sample, ``atan2(-f_x, f_z)``, the biases at
zero.  The gains first follow the Riccati recursion from the initial uncertainties (a
time-varying Kalman filter: the turn-on bias is learned in a few seconds instead of the
steady state's time constant, about 6 s for the default figures), and switch to the
steady-state gains once they agree with them to 0.1 %.

Wheel slip
----------
A wheel that slips turns faster or slower than the ground under it, and the encoders count
the wheel.  With a ``slip_speed`` threshold (the controller's ``traction_control``),
`estimate` compares, per wheel, the speed the encoders give the contact point over the last
sample with the one the IMU's propagation gives it (the predicted axle speed
``U - (rho_x' [+ r]) theta'`` plus and minus ``d / 2`` times the gyro's yaw rate): beyond
the threshold the encoders are not trusted (`EstimatorState.slipping`), the travel and
heading offsets follow the prediction (a zero innovation: no correction from the encoders)
and the speed is the IMU-propagated one; once both wheels agree with the IMU within half the
threshold for `CALM_SAMPLES` samples the encoders are trusted again, from the offsets they
have then (the travel they gained while slipping is not the robot's).  Without a threshold
the encoders are always trusted, bit for bit the filter without this check.

Not estimated: an accelerometer bias (indistinguishable from a tilt: a forward bias ``b_a``
leaves a pitch error ``-b_a / g``), scale factors and misalignment.

Every function is pure: it returns new values and never changes its arguments.
"""

from dataclasses import dataclass, replace
import functools
import math
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np
import scipy.linalg

from .config import SWITCH
from ..physics.ideal_sensors import measurement_from_imu
from ..physics.robot import RobotParams
from ..settings import (at_least, between, build, ErrorFamily, nested, NON_NEGATIVE,
                        NonFiniteParameterError, one_of, OutOfRangeParameterError,
                        ParameterError, POSITIVE, setting, specs, validate_fields)
from ..xp import SCALAR

__all__ = ['BatchFilterGains', 'design_filter', 'direct_measurement', 'ENCODER_REFERENCES',
           'ESTIMATOR_KINDS', 'ESTIMATOR_SETTINGS', 'estimate', 'EstimatorConfig',
           'estimator_config_from_mapping', 'EstimatorConfigError', 'EstimatorDesignError',
           'EstimatorState', 'fall_check_pitch', 'FilterGains', 'initial_estimator_state',
           'InvalidSensorSampleError', 'LinearFilter', 'NoiseFigures', 'roll_tangent',
           'slip_threshold', 'stack_filter_gains']

ESTIMATOR_KINDS = ('auto', 'direct', 'filter')
"""``'direct'``: pitch from the IMU orientation, speed and yaw rate from odometry;
``'filter'``: `estimate` from the gyro, the accelerometer and the wheel encoders; ``'auto'``:
direct for an imu sample that carries an orientation, filter for one that does not."""

ENCODER_REFERENCES = ('chassis', 'body')
"""What the wheel encoders measure the wheel angle against."""

DEG = math.pi / 180.0
MICRO_G = 9.80665e-6


class EstimatorConfigError(ParameterError):
    """An estimator setting breaks a rule; the message names the setting and the rule."""


class NonFiniteEstimatorConfigError(EstimatorConfigError, NonFiniteParameterError):
    """An estimator setting is NaN or infinite."""


class OutOfRangeEstimatorConfigError(EstimatorConfigError, OutOfRangeParameterError):
    """An estimator setting lies outside its allowed range."""


class EstimatorDesignError(EstimatorConfigError):
    """The filter cannot be designed for these figures (e.g. a bad sample period)."""


class InvalidSensorSampleError(ValueError):
    """A sensor sample or time step that `estimate` cannot use (wrong length, non-finite)."""


_ERRORS = ErrorFamily(EstimatorConfigError, NonFiniteEstimatorConfigError,
                      OutOfRangeEstimatorConfigError)


@dataclass(frozen=True)
class NoiseFigures:
    """
    The sensors' noise figures, the same settings as the simulator's sensor model.

    Defaults: a Bosch BMI088-class MEMS IMU (gyro 0.014 deg/s/sqrt(Hz), accelerometer
    175 ug/sqrt(Hz)) at 200 Hz and 4096-count wheel encoders.  Densities are one-sided
    continuous-time figures: a sample at ``rate`` has the standard deviation
    ``density * sqrt(rate)``.
    """

    errors = _ERRORS

    gyro_noise_density: float = setting(
        0.014 * DEG, 'rad/s/sqrt(Hz)', 'white-noise density of each gyro axis (angle random '
        'walk)', POSITIVE, read_only=True, name='imu_gyro_noise_density')
    """Gyro white-noise density N_g (rad/s/sqrt(Hz))."""

    accel_noise_density: float = setting(
        175.0 * MICRO_G, 'm/s^2/sqrt(Hz)', 'white-noise density of each accelerometer axis '
        '(velocity random walk)', POSITIVE, read_only=True, name='imu_accel_noise_density')
    """Accelerometer white-noise density N_a (m/s^2/sqrt(Hz))."""

    gyro_bias_random_walk: float = setting(
        4.0e-5, 'rad/s/sqrt(s)', 'random-walk density of each gyro bias (> 0: a bias that '
        'never moves would never be learned)', POSITIVE, read_only=True,
        name='imu_gyro_bias_random_walk')
    """Gyro bias random walk N_b (rad/s/sqrt(s))."""

    rate: float = setting(200.0, 'Hz', 'IMU sample rate (a sample has the noise density '
                          'times sqrt(rate))', POSITIVE, read_only=True, name='imu_rate')
    """IMU sample rate (Hz); the estimator runs once per IMU sample."""

    encoder_counts_per_revolution: int = setting(4096, '', 'wheel encoder counts per wheel '
                                                 'revolution', at_least(1), read_only=True)
    """Encoder resolution (counts per wheel revolution)."""

    def __post_init__(self):
        validate_fields(self)

    def replace(self, **changes) -> 'NoiseFigures':
        """Return a copy with some fields changed (validated again)."""
        return replace(self, **changes)


OFFSET_RANGE = between(-1.0, 1.0)


@dataclass(frozen=True)
class EstimatorConfig:
    """
    Settings of the estimator (SI units); validated and immutable.

    The gains are designed from `noise` (`design_filter`); the other settings describe the
    robot's sensors and the start-up uncertainty, and default to what the figures imply:
    nothing beyond the quantisation and the noise densities.
    """

    errors = _ERRORS

    estimator: str = setting('auto', '', "'direct': pitch from the imu orientation, speed "
                             "and yaw rate from odom; 'filter': estimated from the gyro, the "
                             "accelerometer and the wheel encoders (joint_states); 'auto': "
                             'direct while the imu carries an orientation, filter for an imu '
                             'without (orientation_covariance[0] = -1)',
                             one_of(ESTIMATOR_KINDS), read_only=True)
    """Which estimator the controller uses, one of `ESTIMATOR_KINDS`."""

    imu_position: Tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), 'm', "position of the IMU relative to the body's centre of mass, "
        'in the body frame {B} (x forward, y left, z up the pendulum)', OFFSET_RANGE,
        read_only=True, length=3, element_names=('x', 'y', 'z'))
    """IMU position relative to the body's centre of mass in {B} (m)."""

    encoder_reference: str = setting(
        'chassis', '', "what the encoders measure the wheel angle against: 'chassis' (the "
        "rolling angle, v = r (w_L + w_R) / 2) or 'body' (motors on the pendulum, "
        "v = r ((w_L + w_R) / 2 + theta'))", one_of(ENCODER_REFERENCES), read_only=True,
        name='estimator_encoder_reference')
    """Reference of the wheel angles, one of `ENCODER_REFERENCES`."""

    wheel_travel_noise: float = setting(
        0.0, 'm', 'white error of each wheel travel beyond the count quantisation (slip, '
        'backlash), added to it in the design', NON_NEGATIVE, read_only=True,
        name='estimator_wheel_travel_noise')
    """Standard deviation of the unmodelled error of each wheel's travel (m)."""

    initial_pitch_std: float = setting(
        0.05, 'rad', 'uncertainty of the first accelerometer pitch (the robot may move at '
        'start-up)', POSITIVE, read_only=True, name='estimator_initial_pitch_std')
    """Standard deviation of the initial pitch (rad)."""

    initial_bias_std: float = setting(
        1.0 * DEG, 'rad/s', 'uncertainty of the gyro turn-on bias', POSITIVE, read_only=True,
        name='estimator_initial_bias_std')
    """Standard deviation of the gyro bias at start-up (rad/s)."""

    side_slope: bool = setting(
        False, 'bool', "take the body's roll into the pitch: on a side slope a turn tilts the "
        "pitch axis, and the pitch from the vertical changes at the gyro's y axis less the "
        "roll's tangent (the accelerometer's, its lateral acceleration taken out) times the "
        "yaw rate (false: the gyro's y axis, exact on level ground; true costs the "
        "accelerometer's lateral bias over g times the yaw rate there)", SWITCH,
        read_only=True, name='estimator_side_slope')
    """Whether the pitch channel takes the body's roll into account (`roll_tangent`)."""

    noise: NoiseFigures = nested(NoiseFigures, read_only=True)
    """The sensors' noise figures."""

    def __post_init__(self):
        validate_fields(self)

    def replace(self, **changes) -> 'EstimatorConfig':
        """Return a copy with some fields changed (validated again)."""
        return replace(self, **changes)


ESTIMATOR_SETTINGS = specs(EstimatorConfig)
"""Every setting of the estimator, its noise figures included."""


def estimator_config_from_mapping(values) -> EstimatorConfig:
    """
    Build an `EstimatorConfig` from ROS parameter values by name.

    Parameters
    ----------
    values : Mapping[str, object]
        ``{'estimator': 'filter', 'imu_rate': 400.0, ...}``; missing names take their
        defaults, other keys are ignored.

    Returns
    -------
    EstimatorConfig
        The validated configuration.

    Raises
    ------
    EstimatorConfigError
        A subclass naming the setting and the rule it breaks.

    """
    return build(EstimatorConfig, values)


class LinearFilter(NamedTuple):
    """A discrete linear Kalman filter with a scalar measurement, and its steady state."""

    transition: np.ndarray
    """State transition A over one sample period, shape (n, n)."""
    process_noise: np.ndarray
    """Process-noise covariance Q_d per sample period, shape (n, n)."""
    observation: np.ndarray
    """Measurement row H, shape (n,)."""
    measurement_noise: float
    """Measurement-noise variance R."""
    gain: np.ndarray
    """Steady-state Kalman gain K, shape (n,)."""
    covariance: np.ndarray
    """Steady-state covariance after the update, shape (n, n)."""
    initial_covariance: np.ndarray
    """Covariance at start-up, shape (n, n)."""

    @property
    def std(self) -> np.ndarray:
        """Return the steady-state standard deviations of the state, shape (n,)."""
        return np.sqrt(np.diag(self.covariance))


class FilterGains(NamedTuple):
    """What `estimate` needs besides the robot: the designed filters and the geometry."""

    period: float
    """Sample period the gains are designed for (s)."""
    pitch: LinearFilter
    """Filter on ``(theta [rad], b [rad/s], X_P [m], U [m/s])``."""
    yaw: LinearFilter
    """Filter on ``(psi [rad], b_z [rad/s])``."""
    roll: LinearFilter
    """Filter on ``b_x`` (rad/s), measured by the no-roll constraint."""
    imu_position: Tuple[float, float, float]
    """IMU position relative to the body's centre of mass in {B} (m)."""
    body_encoders: bool
    """Whether the encoders measure the wheels against the body (else the chassis)."""
    side_slope: bool = False
    """Whether the pitch channel takes the body's roll into account (`roll_tangent`)."""


def _van_loan(f, qc, period):
    """Return ``(A, Q_d)`` of ``e' = F e + w``, ``E[w w'] = Q_c delta``, over ``period``."""
    n = f.shape[0]
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n] = -f
    block[:n, n:] = qc
    block[n:, n:] = f.T
    expm = scipy.linalg.expm(block * period)
    a = expm[n:, n:].T
    qd = a @ expm[:n, n:]
    return a, 0.5 * (qd + qd.T)


def _kalman(f, qc, h, r, period, p0, what) -> LinearFilter:
    a, qd = _van_loan(f, qc, period)
    try:
        prior = scipy.linalg.solve_discrete_are(a.T, h[:, None], qd, np.array([[r]]))
    except (ValueError, np.linalg.LinAlgError) as error:
        raise EstimatorDesignError(f'no steady-state {what} filter: {error}') from None
    gain = prior @ h / (h @ prior @ h + r)
    posterior = prior - np.outer(gain, h @ prior)
    closed = (np.eye(len(h)) - np.outer(gain, h)) @ a
    if not (np.all(np.isfinite(gain))
            and np.max(np.abs(np.linalg.eigvals(closed))) < 1.0):
        raise EstimatorDesignError(f'the steady-state {what} filter is not stable')
    for m in (a, qd, gain, posterior, p0):
        m.setflags(write=False)
    return LinearFilter(a, qd, h, float(r), gain, 0.5 * (posterior + posterior.T), p0)


def design_filter(noise_figures: NoiseFigures, sample_period: float,
                  robot_params: RobotParams,
                  config: Optional[EstimatorConfig] = None) -> FilterGains:
    """
    Design the steady-state Kalman filters of `estimate` from the sensors' noise figures.

    Parameters
    ----------
    noise_figures : NoiseFigures
        Gyro, accelerometer and bias random-walk densities, encoder resolution.
    sample_period : float
        Period of the samples the filter runs on (s), normally ``1 / imu_rate``.
    robot_params : RobotParams
        The robot (wheel radius and distance, pendulum length, gravity).
    config : EstimatorConfig, optional
        IMU offset, encoder reference, extra travel noise and start-up uncertainty; default
        `EstimatorConfig()`.  Its own ``noise`` is ignored: ``noise_figures`` rules.

    Returns
    -------
    FilterGains
        Pitch filter on ``(theta, b, X_P, U)``, yaw filter on ``(psi, b_psi)``, geometry.

    Raises
    ------
    EstimatorDesignError
        For a sample period that is not finite and > 0, or figures without a stable filter.

    """
    config = EstimatorConfig() if config is None else config
    if not isinstance(noise_figures, NoiseFigures):
        raise EstimatorDesignError(f'noise_figures must be NoiseFigures, got {noise_figures!r}')
    try:
        period = float(sample_period)
    except (TypeError, ValueError):
        period = float('nan')
    if isinstance(sample_period, bool) or not (math.isfinite(period) and period > 0.0):
        raise EstimatorDesignError(f'sample_period must be finite and > 0 s, got '
                                   f'{sample_period!r}')
    return _designed(noise_figures, period, config, robot_params.wheel_radius,
                     robot_params.wheel_distance, robot_params.pendulum_length,
                     robot_params.gravity)


@functools.lru_cache(maxsize=64)
def _designed(noise_figures: NoiseFigures, period: float, config: EstimatorConfig, r: float,
              d: float, pendulum_length: float, gravity: float) -> FilterGains:
    """
    Return `design_filter`'s design, from the robot's parameters that enter it.

    Remembered: the robots of a sweep that differ only in what the estimator does not see
    (the inertias, the masses) share one design, designed once.
    """
    n_g = noise_figures.gyro_noise_density
    n_a = noise_figures.accel_noise_density
    n_b = noise_figures.gyro_bias_random_walk
    # Travel per count (m).
    quantum = r * 2.0 * math.pi / noise_figures.encoder_counts_per_revolution
    wheel_variance = quantum * quantum / 12.0 + config.wheel_travel_noise ** 2
    body = config.encoder_reference == 'body'
    lever = pendulum_length + config.imu_position[2] + (r if body else 0.0)

    f = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                  [gravity, 0.0, 0.0, 0.0]])
    qc = np.diag([n_g * n_g, n_b * n_b, 0.0, n_a * n_a])
    h = np.array([-lever, 0.0, 1.0, 0.0])
    travel_variance = wheel_variance / 2.0
    # Start: theta from the accelerometer; X_P - x_enc and U follow from it and the encoders.
    jacobian = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [lever, 0.0, 1.0, 0.0],
                         [0.0, -lever, 0.0, 1.0]])
    speed_variance = travel_variance * 2.0 / (period * period)
    p0 = jacobian @ np.diag([config.initial_pitch_std ** 2, config.initial_bias_std ** 2,
                             travel_variance, speed_variance]) @ jacobian.T
    pitch = _kalman(f, qc, h, travel_variance, period, p0, 'pitch')

    f_yaw = np.array([[0.0, -1.0], [0.0, 0.0]])
    qc_yaw = np.diag([n_g * n_g, n_b * n_b])
    heading_variance = 2.0 * wheel_variance / (d * d)
    p0_yaw = np.diag([heading_variance, config.initial_bias_std ** 2])
    yaw = _kalman(f_yaw, qc_yaw, np.array([1.0, 0.0]), heading_variance, period, p0_yaw,
                  'yaw')
    # b_x: a random walk seen through one gyro sample per period (variance N_g^2 imu_rate).
    roll = _kalman(np.zeros((1, 1)), np.array([[n_b * n_b]]), np.array([1.0]),
                   n_g * n_g * noise_figures.rate, period,
                   np.array([[config.initial_bias_std ** 2]]), 'roll-rate bias')
    return FilterGains(period=period, pitch=pitch, yaw=yaw, roll=roll,
                       imu_position=tuple(config.imu_position), body_encoders=body,
                       side_slope=config.side_slope)


class EstimatorState(NamedTuple):
    """
    What the estimator carries from one sample to the next (`initial_estimator_state`).

    The travel and the heading are kept as differences from the encoders' own sums, so
    nothing grows with the distance driven.
    """

    started: bool = False
    """Whether a sample has been seen (the first one initialises the filter)."""
    pitch: float = 0.0
    """Pitch estimate theta (rad)."""
    gyro_bias: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Estimated bias ``(b_x, b_y, b_z)`` of the gyro's axes (rad/s)."""
    travel_offset: float = 0.0
    """Estimated travel of the IMU point X_P minus the encoder travel x_enc (m)."""
    point_velocity: float = 0.0
    """Forward velocity U of the IMU point in {C} (m/s)."""
    heading_offset: float = 0.0
    """Estimated heading minus the encoder heading (rad)."""
    gyro_pitch_rate: float = 0.0
    """The gyro's y axis at the last sample (rad/s)."""
    roll_tangent: float = 0.0
    """Tangent of the body's roll from the vertical at the last sample (`roll_tangent`): 0 on
    level ground, the grade across the heading on a slope."""
    yaw_rate: float = 0.0
    """Yaw-rate estimate at the last sample (rad/s)."""
    forward_acceleration: float = 0.0
    """X_P'' at the last sample (m/s^2)."""
    pitch_covariance: Optional[np.ndarray] = None
    """Covariance of the pitch filter while it starts up, shape (4, 4); None in steady state.
    For N robots (`BatchFilterGains`) one such per design."""
    yaw_covariance: Optional[np.ndarray] = None
    """Covariance of the yaw filter while it starts up, shape (2, 2); None in steady state.
    For N robots one such per design."""
    roll_covariance: Optional[np.ndarray] = None
    """Variance of b_x while it starts up, shape (1, 1); None in steady state.  For N robots
    an array of shape (N,), NaN where in steady state."""
    gyro_pitch: float = 0.0
    """The pitch of the gyro alone (rad): the first accelerometer pitch plus the integral
    of the gyro's y axis, bias and all (`fall_check_pitch`)."""
    slipping: bool = False
    """With a ``slip_speed`` (`estimate`): a wheel slips, the encoders are not trusted."""
    calm_time: float = 0.0
    """While slipping: how long both wheels have been within half the threshold (s)."""
    slip_time: float = 0.0
    """While slipping: how long since the onset (s)."""
    imu_velocity: float = 0.0
    """With a ``slip_speed``: the IMU point's forward speed U propagated by the IMU alone
    since the last sample at which the encoders were beyond doubt (m/s)."""
    wheel_slip: Tuple[float, float] = (0.0, 0.0)
    """With a ``slip_speed``: each wheel's contact-point speed from the encoders less the one
    from the IMU's propagation, over the last sample ``(left, right)`` (m/s)."""


def initial_estimator_state() -> EstimatorState:
    """Return the estimator before its first sample."""
    return EstimatorState()


CALM_TIME = 0.02
"""s: both wheels within half the slip threshold this long: they grip again."""

MAX_SLIP_TIME = 0.5
"""s: the longest the encoders are not trusted in one slip (the IMU alone drifts)."""

SLIP_SPEED = 0.05
"""m/s: the least slip speed `slip_threshold` detects (beyond the encoders' resolution)."""


def slip_threshold(noise_figures: NoiseFigures, sample_period: float,
                   robot_params: RobotParams) -> float:
    """
    Return the slip speed beyond which `estimate` does not trust the encoders (m/s).

    `SLIP_SPEED` plus two encoder counts per sample at the wheel's rim: a wheel's speed of
    one sample is a count difference, in error by up to one count either way, so the
    threshold stays clear of the quantisation however coarse the encoders.

    Parameters
    ----------
    noise_figures : NoiseFigures
        The encoder resolution.
    sample_period : float
        The estimator's sample period (s).
    robot_params : RobotParams
        The wheel radius.

    Returns
    -------
    float
        The threshold (m/s).

    """
    count = robot_params.wheel_radius * 2.0 * math.pi / noise_figures.encoder_counts_per_revolution
    return SLIP_SPEED + 2.0 * count / sample_period


GAIN_TOLERANCE = 1e-3
"""Relative gap below which the start-up gains give way to the steady-state ones."""


START_UP_MEMO_UPDATES = 20_000
"""The most start-up updates of one design `_gain` remembers (then it computes them again)."""
_START_UP_MEMO = {}
"""``id(design) -> (design, {id(covariance): (covariance, result)})``: the start-up updates
done already.  Without extra noise an update depends on the covariance alone, so every robot
of a design (every run of a sweep) goes through the same covariances: the same objects, found
here instead of computed again (the same numbers: the memo holds what was computed)."""
_MEMO_DESIGNS = 16
"""The most designs remembered at once (the oldest is forgotten first)."""


def _gain(design: LinearFilter, covariance, extra_noise: float = 0.0):
    """
    Return ``(gain, covariance to carry)`` for one update (time-varying at start-up).

    ``extra_noise`` is added to the measurement-noise variance while starting up.  The
    updates without extra noise are remembered (`_START_UP_MEMO`).
    """
    if covariance is None:
        return design.gain, None
    if extra_noise != 0.0:
        return _start_up_gain(design, covariance, extra_noise)
    entry = _START_UP_MEMO.get(id(design))
    if entry is None or entry[0] is not design:
        if len(_START_UP_MEMO) >= _MEMO_DESIGNS:
            _START_UP_MEMO.pop(next(iter(_START_UP_MEMO)))
        entry = _START_UP_MEMO[id(design)] = (design, {})
    updates = entry[1]
    known = updates.get(id(covariance))
    if known is not None and known[0] is covariance:
        return known[1]
    result = _start_up_gain(design, covariance, 0.0)
    if len(updates) < START_UP_MEMO_UPDATES:
        # (the memo holds the covariance too, so that its id is not another's while here)
        updates[id(covariance)] = (covariance, result)
    return result


def _start_up_gain(design: LinearFilter, covariance, extra_noise: float):
    """Return `_gain`'s ``(gain, covariance to carry)``, computed."""
    a, h = design.transition, design.observation
    prior = a @ covariance @ a.T + design.process_noise
    ph = prior @ h
    gain = ph / (h @ ph + design.measurement_noise + extra_noise)
    if not np.all(np.isfinite(gain)):
        return design.gain, None
    gain.setflags(write=False)     # (remembered, and shared by every robot of the design)
    if np.max(np.abs(gain - design.gain)) <= GAIN_TOLERANCE * np.max(np.abs(design.gain)):
        return gain, None
    posterior = prior - np.outer(gain, ph)
    posterior = 0.5 * (posterior + posterior.T)
    posterior.setflags(write=False)
    return gain, posterior


def _larger(xp, first, second):
    """Return the larger of two values (elementwise for N robots)."""
    return xp.where(first > second, first, second)


def _floats(values, count: int, name: str):
    try:
        result = tuple(float(value) for value in values)
    except (TypeError, ValueError):
        result = ()
    if len(result) != count:
        raise InvalidSensorSampleError(f'{name} must be {count} numbers, got {values!r}')
    if not all(math.isfinite(value) for value in result):
        raise InvalidSensorSampleError(f'{name} must be finite, got {result}')
    return result


class BatchFilterGains(NamedTuple):
    """
    The `FilterGains` of N robots (`stack_filter_gains`), for `estimate` on arrays.

    The pitch and yaw filters start up on a chain of covariances that depends on the design
    alone: robots of one design share it (one update per design and sample, the gains
    gathered per robot).  The roll filter's start-up depends on each robot's data: its
    constants are arrays of shape (N,) and its 1 x 1 update is written elementwise.
    """

    designs: Tuple[FilterGains, ...]
    """The distinct designs."""
    which: np.ndarray
    """Each robot's design, an index into ``designs``, shape (N,)."""
    period: float
    """Sample period the gains are designed for (s), the same for all."""
    imu_position: Tuple[float, float, float]
    """IMU position relative to the body's centre of mass in {B} (m), the same for all."""
    body_encoders: bool
    """Whether the encoders measure the wheels against the body, the same for all."""
    side_slope: bool
    """Whether the pitch channel takes the body's roll into account, the same for all."""
    roll: Tuple[np.ndarray, ...]
    """The roll filter's ``(A, Q_d, R, steady gain, initial variance)``, each shape (N,)."""


def stack_filter_gains(per_robot: Sequence[FilterGains]) -> BatchFilterGains:
    """
    Return the gains of N robots as one `BatchFilterGains`; robot i's is ``per_robot[i]``.

    Designs of equal numbers are one design.

    Raises
    ------
    EstimatorDesignError
        If the robots' periods, IMU positions or encoder references differ.

    """
    per_robot = list(per_robot)
    shared = {(g.period, tuple(g.imu_position), g.body_encoders, g.side_slope)
              for g in per_robot}
    if len(shared) != 1:
        raise EstimatorDesignError('the estimators of a batch must share the sample period, '
                                   'the IMU position, the encoder reference and '
                                   f'estimator_side_slope; got {shared}')
    designs, keys, which = [], {}, []
    for gains in per_robot:
        key = tuple(array.tobytes() for design in (gains.pitch, gains.yaw)
                    for array in (design.transition, design.process_noise, design.observation,
                                  np.float64(design.measurement_noise), design.gain,
                                  design.covariance, design.initial_covariance))
        if key not in keys:
            keys[key] = len(designs)
            designs.append(gains)
        which.append(keys[key])
    roll = tuple(np.array([float(np.asarray(value(g.roll)).ravel()[0]) for g in per_robot])
                 for value in (lambda f: f.transition, lambda f: f.process_noise,
                               lambda f: f.measurement_noise, lambda f: f.gain,
                               lambda f: f.initial_covariance))
    period, offset, body, side_slope = shared.pop()
    return BatchFilterGains(designs=tuple(designs), which=np.array(which), period=period,
                            imu_position=offset, body_encoders=body, side_slope=side_slope,
                            roll=roll)


def _shared_gain(gains: BatchFilterGains, which: str, covariances):
    """
    Return one start-up update of the pitch or yaw filter of every design of a batch.

    ``covariances`` holds each design's covariance (None: steady state).  Return the gain's
    components (each a number, or an array of shape (N,) for several designs), each
    design's covariance to carry, and the pitch variance after the update (likewise).
    """
    updates = [_gain(getattr(design, which), covariance)
               for design, covariance in zip(gains.designs, covariances)]
    carried = tuple(covariance for _, covariance in updates)
    variance = [(getattr(design, which).covariance if covariance is None else covariance)[0, 0]
                for design, (_, covariance) in zip(gains.designs, updates)]
    if len(updates) == 1:
        return tuple(updates[0][0]), carried, variance[0]
    stacked = np.array([gain for gain, _ in updates])[gains.which]
    return tuple(stacked.T), carried, np.array(variance)[gains.which]


def _roll_gain(gains: BatchFilterGains, variance, extra_noise):
    """
    Return the roll filter's gain and variance to carry, robot by robot (`_gain` on 1 x 1).

    ``variance`` is each robot's, NaN in steady state; the 1 x 1 formulas of
    `_start_up_gain` written elementwise give its numbers.
    """
    a, q, noise, steady, _ = gains.roll
    starting = ~np.isnan(variance)
    prior = a * variance * a + q
    with np.errstate(invalid='ignore', divide='ignore', over='ignore'):
        gain = prior / (prior + noise + extra_noise)
    usable = starting & np.isfinite(gain)
    converged = np.abs(gain - steady) <= GAIN_TOLERANCE * np.abs(steady)
    posterior = prior - gain * prior
    posterior = 0.5 * (posterior + posterior)
    return (np.where(usable, gain, steady),
            np.where(usable & ~converged, posterior, np.nan))


def estimate(gains: FilterGains, robot_params: RobotParams, state: EstimatorState,
             gyro: Sequence[float], accel: Sequence[float],
             wheel_velocities: Sequence[float],
             dt: float, xp=SCALAR,
             slip_speed: Optional[float] = None) -> Tuple[EstimatorState,
                                                          Tuple[float, float, float, float]]:
    """
    Update the estimate with one sample of the gyro, the accelerometer and the encoders.

    Parameters
    ----------
    gains : FilterGains or BatchFilterGains
        From `design_filter` (for N robots, `stack_filter_gains`).
    robot_params : RobotParams or RobotArrays
        The robot (wheel radius r and distance d, pendulum length l).
    state : EstimatorState
        From the previous sample, or `initial_estimator_state` (the first sample
        initialises: pitch ``atan2(-f_x, f_z)``, zero biases).
    gyro : sequence of 3 floats
        Angular velocity of the body in {B}, ``(omega_x, omega_y, omega_z)`` (rad/s), bias
        and noise included.
    accel : sequence of 3 floats
        Specific force at the IMU in {B}, ``(f_x, f_y, f_z)`` (m/s^2); ``(0, 0, g)``
        upright at rest.
    wheel_velocities : sequence of 2 floats
        ``(w_L, w_R)`` (rad/s): each wheel's count difference over the last sample period
        times ``2 pi / counts``, divided by the period.
    dt : float
        Time since the previous sample (s), >= 0 (0: the estimate is only re-read).
    xp : ScalarMath or ArrayMath
        `SCALAR` for one robot; `ARRAY` for N at once: every sensor value an array of
        shape (N,) (not checked), the state that of `estimate` on arrays, ``dt`` shared.
        Robot i gets what `estimate` of one robot gives it, to rounding (numpy's sin and cos
        against libm's).
    slip_speed : float, optional
        Wheel slip detection ("Wheel slip" above): a wheel whose encoder speed leaves the
        IMU's by more than this (m/s, `slip_threshold`) is slipping, and the encoders are
        not trusted while it does.  None: always trusted (no check).

    Returns
    -------
    state : EstimatorState
        For the next sample (a new object).
    measurement : tuple of 4 floats
        ``(pitch [rad], velocity [m/s], pitch_rate [rad/s], yaw_rate [rad/s])``, what
        `twbmr_ros.core.controller.supervisor.supervise` takes.

    Raises
    ------
    InvalidSensorSampleError
        For an array of the wrong length, a non-finite value, or a negative or non-finite
        ``dt``.

    """
    if xp is SCALAR:
        wx, wy, wz = _floats(gyro, 3, 'gyro')
        fx, fy, fz = _floats(accel, 3, 'accel')
        w_left, w_right = _floats(wheel_velocities, 2, 'wheel_velocities')
    else:
        (wx, wy, wz), (fx, fy, fz), (w_left, w_right) = gyro, accel, wheel_velocities
    try:
        step = float(dt)
    except (TypeError, ValueError):
        step = float('nan')
    if isinstance(dt, bool) or not (math.isfinite(step) and step >= 0.0):
        raise InvalidSensorSampleError(f'dt must be a finite number >= 0 s, got {dt!r}')
    dt = step
    r, d = robot_params.wheel_radius, robot_params.wheel_distance
    px, py, oz = gains.imu_position
    pz = robot_params.pendulum_length + oz
    body = r if gains.body_encoders else 0.0
    travel_rate = 0.5 * r * (w_left + w_right)            # x_enc' (m/s)
    heading_rate = r * (w_right - w_left) / d             # psi_enc' (rad/s)

    if not state.started:
        theta = xp.atan2(-fx, fz)
        s, c = xp.sin(theta), xp.cos(theta)
        yaw_rate = wz * c - wx * s
        velocity = travel_rate + body * wy
        rho_x = px * c + pz * s
        lever = pz * c - px * s                           # rho_x' / theta'
        tangent = 0.0
        if gains.side_slope:
            tangent = roll_tangent(fx, fy, fz, s, c, yaw_rate * (velocity + 2.0 * wy * lever)
                                   - py * yaw_rate * yaw_rate, xp)
        state = EstimatorState(
            started=True, pitch=theta, travel_offset=rho_x + body * theta,
            point_velocity=velocity + wy * lever, gyro_pitch_rate=wy, roll_tangent=tangent,
            yaw_rate=yaw_rate,
            forward_acceleration=c * fx + s * fz + yaw_rate * yaw_rate * rho_x,
            pitch_covariance=_initial(gains, 'pitch', xp),
            yaw_covariance=_initial(gains, 'yaw', xp), roll_covariance=_initial(gains, 'roll', xp),
            gyro_pitch=theta, imu_velocity=velocity + wy * (pz * c - px * s))
        return state, (theta, velocity, wy, yaw_rate)

    # Predict: the gyro and the accelerometer integrated by the trapezoidal rule.
    bx, by, bz = state.gyro_bias
    # The pitch from the vertical turns at omega_y less the roll's share of the yaw rate
    # (`roll_tangent`: 0 on level ground); the roll of the last sample stands for this one's.
    if gains.side_slope:
        s, c = xp.sin(state.pitch), xp.cos(state.pitch)
        tilt = state.roll_tangent * (c * (wz - bz) - s * (wx - bx))
        theta = state.pitch + dt * (0.5 * (state.gyro_pitch_rate - state.roll_tangent
                                           * state.yaw_rate + wy - tilt) - by)
    else:
        theta = state.pitch + dt * (0.5 * (state.gyro_pitch_rate + wy) - by)
    s, c = xp.sin(theta), xp.cos(theta)
    yaw_rate = c * (wz - bz) - s * (wx - bx)
    rho_x = px * c + pz * s
    forward = c * fx + s * fz + yaw_rate * yaw_rate * rho_x
    velocity = (state.point_velocity + 0.5 * dt * (state.forward_acceleration + forward)
                + py * (yaw_rate - state.yaw_rate))
    offset = state.travel_offset + dt * (0.5 * (state.point_velocity + velocity) - travel_rate)
    heading = state.heading_offset + dt * (0.5 * (state.yaw_rate + yaw_rate) - heading_rate)
    covariances = (state.pitch_covariance, state.yaw_covariance, state.roll_covariance)
    slipping, calm, wheel_slip = state.slipping, state.calm_time, state.wheel_slip
    slip_time, ground = state.slip_time, state.imu_velocity
    if slip_speed is not None and dt > 0.0:
        # The IMU point's speed of the IMU alone since the encoders were last beyond doubt.
        ground = state.imu_velocity + velocity - state.point_velocity
        # Each wheel's contact point: the encoders' speed less the IMU's, over the sample.
        lever = pz * c - px * s + body
        axle = 0.5 * (state.imu_velocity + ground) - lever * (wy - by)
        along, turning = travel_rate - axle, 0.5 * d * (heading_rate - yaw_rate)
        wheel_slip = (along - turning, along + turning)
        worst = _larger(xp, xp.absolute(wheel_slip[0]), xp.absolute(wheel_slip[1]))
        # Both wheels back within half the threshold for CALM_TIME: they grip again; after
        # MAX_SLIP_TIME the IMU's own drift is not to be trusted further either.
        calm = xp.where(slipping & (worst < 0.5 * slip_speed), calm + dt, 0.0 * calm)
        slip_time = xp.where(slipping, slip_time + dt, 0.0 * slip_time)
        grips = slipping & ((calm >= CALM_TIME) | (slip_time >= MAX_SLIP_TIME))
        slipping = xp.where(slipping, xp.not_(grips), worst > slip_speed)
        # Not trusted: the offsets follow the prediction (a zero innovation below), the speed
        # is the IMU's alone (what the encoders put into it as the slip began taken back);
        # where the wheels grip again the IMU point's speed is the encoders' once more.
        untrusted = slipping | grips
        offset = xp.where(untrusted, rho_x + body * theta, offset)
        heading = xp.where(untrusted, 0.0 * heading, heading)
        velocity = xp.where(grips, travel_rate + lever * (wy - by),
                            xp.where(slipping, ground, velocity))
        # A sample beyond doubt (both wheels within half the threshold) brings the IMU's
        # speed to the filter's after the correction (below); a doubtful one does not.
        clean = xp.not_(slipping) & (grips | (worst < 0.5 * slip_speed))
    if dt > 0.0:
        # Correct: the encoder travel x_enc = X_P - rho_x (- r theta) ...
        if xp is SCALAR:
            k, pitch_covariance = _gain(gains.pitch, covariances[0])
        else:
            k, pitch_covariance, pitch_variance = _shared_gain(gains, 'pitch', covariances[0])
        innovation = rho_x + body * theta - offset
        turn = k[0] * innovation
        theta = theta + turn
        by += k[1] * innovation
        velocity += k[3] * innovation
        # The gains move the offset by the upright lever arm p_z (+ r) times the turn; the
        # remainder rho_x - p_z theta moves by its exact change ("Away from upright").
        s, c = xp.sin(theta), xp.cos(theta)
        offset += k[2] * innovation + px * c + pz * s - rho_x - pz * turn
        # ... the encoder heading ...
        if xp is SCALAR:
            k, yaw_covariance = _gain(gains.yaw, covariances[1])
        else:
            k, yaw_covariance, _ = _shared_gain(gains, 'yaw', covariances[1])
        innovation = -heading
        heading += k[0] * innovation
        bz += k[1] * innovation
        # ... and no roll: cos(theta) (omega_x - b_x) + sin(theta) (omega_z - b_z) = 0, less
        # certain by psi' dtheta while the pitch is uncertain (at start-up).
        if xp is SCALAR:
            pitch_variance = (gains.pitch.covariance if pitch_covariance is None
                              else pitch_covariance)[0, 0]
            k, roll_covariance = _gain(gains.roll, covariances[2],
                                       yaw_rate * yaw_rate * pitch_variance)
        else:
            k, roll_covariance = _roll_gain(gains, covariances[2],
                                            yaw_rate * yaw_rate * pitch_variance)
            k = (k,)
        bx += k[0] * (c * (wx - bx) + s * (wz - bz))
        covariances = (pitch_covariance, yaw_covariance, roll_covariance)

    # s, c are those of the final theta (the roll correction does not move it).
    yaw_rate = c * (wz - bz) - s * (wx - bx)
    rho_x = px * c + pz * s
    # The roll at the estimate: the lateral acceleration of P in the turning frame is
    # psi' (v + 2 rho_x') + psi'' rho_x - p_y psi'^2 (psi'' over the last sample).
    tangent = 0.0
    if gains.side_slope:
        lever = pz * c - px * s
        yaw_acceleration = (yaw_rate - state.yaw_rate) / dt if dt > 0.0 else 0.0
        # U is the rate of X_P along the pitch from the vertical, P's speed on the ground
        # v + rho_x' turns the lever at omega_y: they differ by the lever times the roll's
        # share of the yaw rate, tan(roll) psi' (`roll_tangent`'s lateral_per_roll).
        tangent = roll_tangent(fx, fy, fz, s, c,
                               yaw_rate * (velocity + (wy - by) * lever)
                               + yaw_acceleration * rho_x - py * yaw_rate * yaw_rate, xp,
                               lever * yaw_rate * yaw_rate)
        pitch_rate = wy - by - tangent * yaw_rate
    else:
        pitch_rate = wy - by
    state = EstimatorState(
        started=True, pitch=theta, gyro_bias=(bx, by, bz), travel_offset=offset,
        point_velocity=velocity, heading_offset=heading, gyro_pitch_rate=wy,
        roll_tangent=tangent, yaw_rate=yaw_rate,
        forward_acceleration=c * fx + s * fz + yaw_rate * yaw_rate * rho_x,
        pitch_covariance=covariances[0], yaw_covariance=covariances[1],
        roll_covariance=covariances[2],
        gyro_pitch=state.gyro_pitch + dt * 0.5 * (state.gyro_pitch_rate + wy),
        slipping=slipping, calm_time=calm, wheel_slip=wheel_slip, slip_time=slip_time,
        imu_velocity=ground)
    if slip_speed is not None and dt > 0.0:
        state = state._replace(imu_velocity=xp.where(clean, velocity, ground))
    speed = velocity - pitch_rate * (pz * c - px * s)      # v = U - rho_x'
    return state, (theta, speed, pitch_rate, yaw_rate)


def roll_tangent(fx, fy, fz, sin_pitch, cos_pitch, lateral, xp=SCALAR, lateral_per_roll=0.0):
    """
    Return the tangent of the body's roll from the vertical, from the accelerometer.

    The pitch from the vertical is ``theta = atan2(-n_x, n_z)`` of the up direction n in {B}
    (the accelerometer's at rest, ``f = g n``).  The up direction is fixed in the world, so
    in {B} it turns as ``n' = n x omega``, and

        theta' = omega_y - (n_y / rho) psi',   rho = sqrt(n_x^2 + n_z^2),

    with ``psi' = cos(theta) omega_z - sin(theta) omega_x`` the yaw rate about the up
    direction's projection: ``n_y / rho`` is the tangent of the body's roll from the
    vertical.  On level ground the body does not roll (``n_y = 0``): theta' is omega_y.  On
    a side slope a turn tilts the pitch axis, and omega_y alone misses the change of the
    grade along the heading (0.15 rad/s turning at 1 rad/s on a 0.15 rad slope).  The roll
    is read off the specific force, ``(f_y - a_y) / (cos(theta) f_z - sin(theta) f_x)``, the
    lateral acceleration ``a_y`` of the IMU point taken out; a specific force with no upward
    part (falling freely, upside down) gives no roll.

    Parameters
    ----------
    fx, fy, fz : float or ndarray
        The specific force at the IMU in {B} (m/s^2).
    sin_pitch, cos_pitch : float or ndarray
        Of the pitch from the vertical.
    lateral : float or ndarray
        The IMU point's acceleration along the body's y axis, a_y (m/s^2), or its part
        that does not depend on the roll.
    xp : ScalarMath or ArrayMath
        See `twbmr_ros.core.xp`.
    lateral_per_roll : float or ndarray
        The rest of a_y per unit of the roll's tangent (m/s^2): a_y is ``lateral +
        lateral_per_roll tan(roll)``.

    Returns
    -------
    float or ndarray
        ``n_y / rho`` (dimensionless).

    """
    upward = cos_pitch * fz - sin_pitch * fx + lateral_per_roll
    up = upward > 0.0
    return xp.where(up, (fy - lateral) / xp.where(up, upward, 1.0), 0.0)


def fall_check_pitch(gains, state: EstimatorState, xp=SCALAR):
    """
    Return the pitch that must also be beyond ``fall_angle`` for a fall to be latched (rad).

    In steady state the estimate itself.  While the filter starts up (its pitch gains still
    those of the start-up recursion) the estimate is not to be trusted on its own: there
    the start-up gain turns a single encoder count into hundredths of a radian, and under
    a stiff controller the estimate can run off to beyond ``fall_angle`` while the robot
    stands (issue 29: 0.82 rad against a true 0.003 rad after 35 ms).  A fall is a
    rotation, which the gyro measures without that gain: until the filter has converged
    the gyro's pitch (`EstimatorState.gyro_pitch`) must say so too.  Its drift is the gyro
    bias times the time since the start (0.5 deg/s, the data sheet's worst turn-on bias,
    is 0.19 rad after 22 s, the start-up of realistic.yaml's figures); a robot lying on the
    ground is at 1.57 rad.

    Parameters
    ----------
    gains : FilterGains or BatchFilterGains
        The estimator's design (for N robots, which design is whose).
    state : EstimatorState
        After `estimate`.
    xp : ScalarMath or ArrayMath
        See `twbmr_ros.core.xp`.

    Returns
    -------
    float or ndarray
        The estimate's pitch, or the gyro's where the filter still starts up.

    """
    if state.pitch_covariance is None:
        return state.pitch
    if xp is SCALAR:
        return state.gyro_pitch
    steady = np.array([covariance is None for covariance in state.pitch_covariance])
    return np.where(steady[gains.which], state.pitch, state.gyro_pitch)


def _initial(gains, which: str, xp):
    """Return a filter's covariance at start-up (for N robots, see `BatchFilterGains`)."""
    if xp is SCALAR:
        return getattr(gains, which).initial_covariance
    if which == 'roll':
        return gains.roll[4].copy()
    return tuple(getattr(design, which).initial_covariance for design in gains.designs)


def direct_measurement(quaternion_xyzw: Sequence[float], angular_velocity_xyz: Sequence[float],
                       odom_velocity: float, odom_yaw_rate: float):
    """
    Return today's measurement: pitch and its rate from the IMU, speed and yaw rate from odom.

    Parameters
    ----------
    quaternion_xyzw : sequence of 4 floats
        IMU orientation of {B}, ROS order.
    angular_velocity_xyz : sequence of 3 floats
        IMU angular velocity in {B} (rad/s).
    odom_velocity, odom_yaw_rate : float
        Forward speed (m/s) and yaw rate (rad/s) of odometry.

    Returns
    -------
    tuple of 4 floats
        ``(pitch [rad], velocity [m/s], pitch_rate [rad/s], yaw_rate [rad/s])``.

    """
    imu = measurement_from_imu(quaternion_xyzw, angular_velocity_xyz)
    return (imu.pitch, float(odom_velocity), imu.pitch_rate, float(odom_yaw_rate))
