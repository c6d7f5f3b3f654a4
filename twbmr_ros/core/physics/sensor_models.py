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
What a real IMU and real wheel encoders report, from the exact values of `ideal_sensors`.

* IMU (`imu_reading`): white noise of a given density, a bias that is constant plus a random
  walk, and the lever arm of an IMU mounted away from the body's centre of mass
  (`lever_arm_force`, with the angular acceleration of `body_angular_acceleration`).
* Encoders (`encoder_reading`): angles floored to whole counts (`quantise`) and the rates a
  driver computes from them.
* Wheel odometry (`wheel_odometry`): dead reckoning from the encoder angles with the radius
  and track the odometry believes in, its pose variance growing with the distance.
* Latency (`DelayLine`): a delay of whole publish periods.
* Covariances to publish (`imu_covariances`, `odometry_pose_variance`).

Every model is off by default, and then returns the exact values it is given, bit for bit.
The functions are pure; the randomness comes from a numpy ``Generator`` passed in, one per
robot (`robot_generators`, from the ``noise_seed`` setting).  Nothing here imports rclpy.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple, Optional, Tuple

import numpy as np

from ..settings import (ANY_FINITE, nested, NON_NEGATIVE, Rule, setting, specs, steps_between,
                        validate_fields)
from ..xp import SCALAR

TWO_PI = 2.0 * math.pi

# Variances on the diagonals of the published messages for exact sensors (REP 145,
# nav_msgs): an all-zero matrix means "unknown" to some filters and makes others singular,
# so each measured quantity carries a small, honest variance (twbmr_ros.ros.conversions
# publishes these).
POSE_VARIANCE = 1e-6                   # m^2 and rad^2
TWIST_VARIANCE = 1e-6                  # (m/s)^2 and (rad/s)^2
ORIENTATION_VARIANCE = 1e-6            # rad^2
ANGULAR_VELOCITY_VARIANCE = 1e-6       # (rad/s)^2
LINEAR_ACCELERATION_VARIANCE = 1e-4    # (m/s^2)^2

_XYZ = ('x', 'y', 'z')


@dataclass(frozen=True)
class ImuConfig:
    """
    The IMU's errors and mounting (SI units); all zero (exact) by default.

    Data sheet figures of a real MEMS IMU (TDK ICM-42688-P) are in config/realistic.yaml.
    """

    gyro_noise_density: float = setting(
        0.0, 'rad/s/sqrt(Hz)', 'white-noise density of the gyroscope (0: none); per sample '
        'the standard deviation is density * sqrt(rate)', NON_NEGATIVE,
        name='imu_gyro_noise_density', per_robot=True)
    """Gyroscope rate noise density (rad/s/sqrt(Hz))."""

    accel_noise_density: float = setting(
        0.0, 'm/s^2/sqrt(Hz)', 'white-noise density of the accelerometer (0: none)',
        NON_NEGATIVE, name='imu_accel_noise_density', per_robot=True)
    """Accelerometer noise density (m/s^2/sqrt(Hz))."""

    gyro_bias: Tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), 'rad/s', 'initial gyroscope bias [x, y, z] in {B}', ANY_FINITE,
        name='imu_gyro_bias', length=3, element_names=_XYZ, per_robot=True)
    """Gyroscope bias at the start (rad/s), in {B}."""

    accel_bias: Tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), 'm/s^2', 'initial accelerometer bias [x, y, z] in {B}', ANY_FINITE,
        name='imu_accel_bias', length=3, element_names=_XYZ, per_robot=True)
    """Accelerometer bias at the start (m/s^2), in {B}."""

    gyro_bias_random_walk: float = setting(
        0.0, 'rad/s/sqrt(s)', 'random walk of the gyroscope bias: b += sigma sqrt(dt) N(0, 1) '
        'per sample (0: constant bias)', NON_NEGATIVE, name='imu_gyro_bias_random_walk',
        per_robot=True)
    """Gyroscope bias random walk sigma (rad/s/sqrt(s))."""

    accel_bias_random_walk: float = setting(
        0.0, 'm/s^2/sqrt(s)', 'random walk of the accelerometer bias (0: constant bias)',
        NON_NEGATIVE, name='imu_accel_bias_random_walk', per_robot=True)
    """Accelerometer bias random walk sigma (m/s^2/sqrt(s))."""

    position: Tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), 'm', "the IMU's position [x, y, z] in the body frame {B} relative to "
        "the body's centre of mass (its axes stay along {B})", ANY_FINITE,
        name='imu_position', length=3, element_names=_XYZ, per_robot=True)
    """Mounting position r in {B} relative to the centre of mass (m)."""

    publish_orientation: bool = setting(
        True, '', 'publish the orientation (false: orientation_covariance[0] = -1, REP 145)',
        name='publish_orientation', per_robot=True)
    """Whether the imu message carries an orientation."""

    rate: float = setting(0.0, 'Hz', 'IMU sample rate, dividing physics_rate (0: '
                          'publish_rate)', NON_NEGATIVE, read_only=True, name='imu_rate')
    """Sample rate (Hz); 0 = the simulator's publish_rate."""

    def __post_init__(self):
        validate_fields(self)

    @property
    def noisy(self) -> bool:
        """Return whether any random term (white noise or bias random walk) is on."""
        return (self.gyro_noise_density > 0.0 or self.accel_noise_density > 0.0
                or self.gyro_bias_random_walk > 0.0 or self.accel_bias_random_walk > 0.0)


@dataclass(frozen=True)
class EncoderConfig:
    """The wheel encoders."""

    counts_per_revolution: Optional[int] = setting(
        None, 'counts', 'encoder counts per wheel revolution (quadrature edges times the gear '
        'ratio for an encoder on the motor shaft); unset: exact angles and rates',
        Rule('>= 1 (leave it unset for exact encoders)', lambda v: v >= 1, low=1),
        name='encoder_counts_per_revolution', per_robot=True, unset_kind='integer',
        read_only=True)
    """Counts per wheel revolution; None = exact, not quantised."""

    def __post_init__(self):
        validate_fields(self)


@dataclass(frozen=True)
class OdometryConfig:
    """What the wheel odometry believes about the robot, and how it reports its uncertainty."""

    wheel_radius: float = setting(0.0, 'm', 'wheel radius the wheel odometry uses (0: the '
                                  "robot's robot.wheel_radius)", NON_NEGATIVE,
                                  name='odometry_wheel_radius', per_robot=True)
    """Odometry wheel radius (m); 0 = the true r."""

    wheel_distance: float = setting(0.0, 'm', 'track the wheel odometry uses (0: the '
                                    "robot's robot.wheel_distance)", NON_NEGATIVE,
                                    name='odometry_wheel_distance', per_robot=True)
    """Odometry track (m); 0 = the true d."""

    variance_per_meter: float = setting(0.0, 'm^2/m', 'growth of the wheel odometry pose '
                                        'variance (x, y and yaw) with the distance the wheels '
                                        'travelled', NON_NEGATIVE,
                                        name='odometry_variance_per_meter', per_robot=True)
    """Pose variance added per metre of wheel travel (m^2/m, and rad^2/m for the yaw)."""

    def __post_init__(self):
        validate_fields(self)


@dataclass(frozen=True)
class LatencyConfig:
    """How late the sensor messages are."""

    sensor_delay: int = setting(0, 'publish periods', 'delay of the sensor messages in whole '
                                'publish periods (0: none)', NON_NEGATIVE, read_only=True,
                                name='sensor_delay')
    """Delay of the sensor messages (whole publish periods)."""

    def __post_init__(self):
        validate_fields(self)


@dataclass(frozen=True)
class SensingConfig:
    """Every sensor model of one robot, and the seed of the noise."""

    imu: ImuConfig = nested(ImuConfig)
    """The IMU."""
    encoder: EncoderConfig = nested(EncoderConfig, per_robot=True)
    """The wheel encoders."""
    odometry: OdometryConfig = nested(OdometryConfig, per_robot=True)
    """The wheel odometry."""
    latency: LatencyConfig = nested(LatencyConfig)
    """The sensor latency."""
    noise_seed: int = setting(0, '', 'seed of the sensor noise; each robot draws from its own '
                              'stream (numpy SeedSequence(noise_seed).spawn)', NON_NEGATIVE,
                              read_only=True)
    """Seed of the random streams."""

    def __post_init__(self):
        validate_fields(self)


SENSING_SETTINGS = specs(SensingConfig)
"""The ``imu_*``, ``encoder_*``, ``odometry_*``, ``sensor_delay`` and ``noise_seed`` settings."""


def robot_generators(seed: int, count: int):
    """
    Return ``count`` independent random generators, one per robot.

    Robot i's stream depends only on ``seed`` and i (the children of
    ``numpy.random.SeedSequence(seed).spawn``), not on how many robots there are.
    """
    return [np.random.default_rng(child) for child in np.random.SeedSequence(seed).spawn(count)]


STREAM_BLOCK = 256
"""Samples of 12 normal numbers `RobotStreams` draws from each generator at once."""


class RobotStreams:
    """
    The random streams of N robots, drawn from each robot's generator in blocks.

    ``standard_normal(count)`` returns an array of shape (count, N) whose column i is what
    ``generators[i].standard_normal(count)`` would return: each generator is drawn
    ``count * block`` numbers at a time (numpy's Generator gives the same numbers in one call
    as in several) and a cursor walks the block, so that robot i's stream is the one it has
    on its own (`imu_reading` of one robot) while the cost of a sample is vectorised.  Like
    a generator it advances as it is drawn from; a reset keeps it (the streams continue).

    Parameters
    ----------
    generators : sequence of numpy.random.Generator
        One per robot (`robot_generators`).
    block : int
        Calls of ``standard_normal(count)`` served by one draw of each generator.

    """

    def __init__(self, generators, block: int = STREAM_BLOCK):
        self.generators = tuple(generators)
        self.block = int(block)
        self._numbers = np.empty((len(self.generators), 0))
        self._cursor = 0

    def standard_normal(self, count: int) -> np.ndarray:
        """Return the next ``count`` standard normal numbers of every robot, shape (count, N)."""
        if self._cursor + count > self._numbers.shape[1]:
            fresh = np.array([rng.standard_normal(count * self.block)
                              for rng in self.generators]).reshape(len(self.generators), -1)
            self._numbers = np.concatenate([self._numbers[:, self._cursor:], fresh], axis=1)
            self._cursor = 0
        start, self._cursor = self._cursor, self._cursor + count
        return np.ascontiguousarray(self._numbers[:, start:self._cursor].T)


def imu_rate(config: ImuConfig, publish_rate: float) -> float:
    """Return the IMU's sample rate (Hz): ``imu_rate``, or ``publish_rate`` for 0."""
    return config.rate if config.rate > 0.0 else publish_rate


def imu_steps(config: ImuConfig, physics_rate: float, publish_rate: float) -> int:
    """
    Return the number of physics steps between two IMU samples.

    Raises
    ------
    InconsistentParametersError
        Naming ``imu_rate`` if it does not divide ``physics_rate`` a whole number of times.

    """
    return steps_between('imu_rate', imu_rate(config, publish_rate), physics_rate)


# --- IMU --------------------------------------------------------------------------------


def body_angular_acceleration(state, accelerations, xp=SCALAR):
    """
    Return the body's angular acceleration in {B} (rad/s^2).

    Parameters
    ----------
    state : State
        The state (pitch theta, pitch rate theta', yaw rate psi').
    accelerations : tuple
        ``(x'', theta'', psi'')`` (from `Dynamics.accelerations`).
    xp : ScalarMath or ArrayMath
        `SCALAR` for floats, `ARRAY` for arrays of shape (N,).

    Returns
    -------
    tuple
        ``(-psi'' s - psi' theta' c, theta'', psi'' c - psi' theta' s)``: the time
        derivative of the body rates of eq. (8) (in {B} the derivative of the components
        is the angular acceleration, since omega x omega = 0).

    """
    _, th_dd, psi_dd = accelerations
    s, c = xp.sin(state.pitch), xp.cos(state.pitch)
    p, w = state.pitch_rate, state.yaw_rate
    return (-psi_dd * s - w * p * c, th_dd, psi_dd * c - w * p * s)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def lever_arm_force(specific_force, rates, alpha, position):
    """
    Return the specific force at a point of the body from that at the centre of mass.

    Parameters
    ----------
    specific_force : sequence of 3 floats
        At the centre of mass, in {B} (m/s^2).
    rates : sequence of 3 floats
        The body's angular velocity omega in {B} (rad/s).
    alpha : sequence of 3 floats
        Its angular acceleration in {B} (rad/s^2), see `body_angular_acceleration`.
    position : sequence of 3 floats
        The point r in {B} relative to the centre of mass (m).

    Returns
    -------
    tuple
        ``f + alpha x r + omega x (omega x r)`` in {B} (m/s^2).

    """
    tangential = _cross(alpha, position)
    centripetal = _cross(rates, _cross(rates, position))
    return tuple(f + t + n for f, t, n in zip(specific_force, tangential, centripetal))


class ImuState(NamedTuple):
    """The IMU's biases now, in {B}."""

    gyro_bias: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Gyroscope bias (rad/s)."""
    accel_bias: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Accelerometer bias (m/s^2)."""


def initial_imu_state(config: ImuConfig) -> ImuState:
    """Return the IMU at the start: the configured biases."""
    return ImuState(gyro_bias=tuple(config.gyro_bias), accel_bias=tuple(config.accel_bias))


def _nonzero(values, xp) -> bool:
    """Return whether some value is not zero (for N robots: of some robot)."""
    if xp is SCALAR:
        return any(values)
    return any(xp.any_of(value != 0.0) for value in values)


def imu_reading(config: ImuConfig, state: ImuState, rng, true_rates, true_specific_force,
                angular_acceleration, dt_since_last: float, xp=SCALAR):
    """
    Return what the IMU reports at a sample.

    Parameters
    ----------
    config : ImuConfig
        The IMU.
    state : ImuState
        Its biases before the sample (`initial_imu_state` at the start).
    rng : numpy.random.Generator or RobotStreams
        The robot's random stream; 12 standard normal numbers are drawn per sample when any
        random term is on (gyroscope white noise, accelerometer white noise, gyroscope and
        accelerometer bias steps, 3 each, in this order), none otherwise.  For N robots
        the `RobotStreams` of their generators: robot i draws what it draws alone.
    true_rates : sequence of 3 floats
        The body rates in {B} (rad/s), `body_rates`.
    true_specific_force : sequence of 3 floats
        The specific force at the centre of mass in {B} (m/s^2), `specific_force`.
    angular_acceleration : sequence of 3 floats
        The body's angular acceleration in {B} (rad/s^2), `body_angular_acceleration`; used
        only for a mounting position away from the centre of mass.
    dt_since_last : float
        Time since the previous sample (s), > 0 when a random term is on: 1 / the IMU's
        sample rate.
    xp : ScalarMath or ArrayMath
        `SCALAR` for floats, `ARRAY` for N robots: every value (state, true values) an array
        of shape (N,); the configuration is the same for all.

    Returns
    -------
    tuple
        ``(new_state, rates, specific_force)``: the biases after the sample and the two
        3-vectors reported (rad/s, m/s^2), each the true value (the specific force moved to
        ``imu_position`` by `lever_arm_force`) plus the bias (after its random-walk step
        ``sigma_rw sqrt(dt) N(0, 1)``) plus white noise of standard deviation
        ``density / sqrt(dt)`` (= density sqrt(rate)).  With every model off the inputs are
        returned unchanged.

    Raises
    ------
    ValueError
        If a random term is on and ``dt_since_last`` is not > 0.

    """
    rates, force = tuple(true_rates), tuple(true_specific_force)
    if any(config.position):
        force = lever_arm_force(force, rates, angular_acceleration, config.position)
    gyro_bias, accel_bias = state
    gyro_sigma = accel_sigma = 0.0
    if config.noisy:
        if not dt_since_last > 0.0:
            raise ValueError(f'the time since the last IMU sample must be > 0 s, got '
                             f'{dt_since_last}')
        z = rng.standard_normal(12)
        z = z.tolist() if xp is SCALAR else z          # (12, N) for N robots
        root_dt = math.sqrt(dt_since_last)
        if config.gyro_bias_random_walk > 0.0:
            step = config.gyro_bias_random_walk * root_dt
            gyro_bias = tuple(b + step * n for b, n in zip(gyro_bias, z[6:9]))
        if config.accel_bias_random_walk > 0.0:
            step = config.accel_bias_random_walk * root_dt
            accel_bias = tuple(b + step * n for b, n in zip(accel_bias, z[9:12]))
        gyro_sigma = config.gyro_noise_density / root_dt
        accel_sigma = config.accel_noise_density / root_dt
    if _nonzero(gyro_bias, xp):
        rates = tuple(x + b for x, b in zip(rates, gyro_bias))
    if _nonzero(accel_bias, xp):
        force = tuple(x + b for x, b in zip(force, accel_bias))
    if gyro_sigma > 0.0:
        rates = tuple(x + gyro_sigma * n for x, n in zip(rates, z[0:3]))
    if accel_sigma > 0.0:
        force = tuple(x + accel_sigma * n for x, n in zip(force, z[3:6]))
    return ImuState(gyro_bias=gyro_bias, accel_bias=accel_bias), rates, force


class ImuCovariances(NamedTuple):
    """The covariance matrices of an imu message, row major 3 x 3 (sensor_msgs/Imu)."""

    orientation: Tuple[float, ...]
    """Orientation (rad^2); ``[-1, 0, ...]`` when the orientation is not published."""
    angular_velocity: Tuple[float, ...]
    """Angular velocity ((rad/s)^2)."""
    linear_acceleration: Tuple[float, ...]
    """Linear acceleration ((m/s^2)^2)."""


def _diagonal(variance: float) -> Tuple[float, ...]:
    return tuple(variance if i % 4 == 0 else 0.0 for i in range(9))


def imu_covariances(config: ImuConfig, rate: float) -> ImuCovariances:
    """
    Return the covariances to publish with the IMU's samples.

    Parameters
    ----------
    config : ImuConfig
        The IMU.
    rate : float
        Its sample rate (Hz), see `imu_rate`.

    Returns
    -------
    ImuCovariances
        Diagonal: the white-noise variance ``density^2 rate`` where that noise is on, else
        the small variances published for exact sensors (1e-6 rad^2, 1e-6 (rad/s)^2,
        1e-4 (m/s^2)^2); ``orientation[0] = -1`` (REP 145: no estimate) when
        ``publish_orientation`` is false.

    """
    gyro = config.gyro_noise_density
    accel = config.accel_noise_density
    return ImuCovariances(
        orientation=(_diagonal(ORIENTATION_VARIANCE) if config.publish_orientation
                     else (-1.0,) + (0.0,) * 8),
        angular_velocity=_diagonal(gyro * gyro * rate if gyro > 0.0
                                   else ANGULAR_VELOCITY_VARIANCE),
        linear_acceleration=_diagonal(accel * accel * rate if accel > 0.0
                                      else LINEAR_ACCELERATION_VARIANCE))


# --- encoders -----------------------------------------------------------------------------


def quantise(angle: float, counts_per_revolution: int, xp=SCALAR) -> float:
    """
    Return an angle floored to whole encoder counts (rad); the angle itself for None.

    One count is ``2 pi / counts_per_revolution``; the result is ``floor(angle / count)``
    counts (``xp`` `ARRAY`: elementwise, for angles of shape (N,)).
    """
    if not counts_per_revolution:
        return angle
    count = TWO_PI / counts_per_revolution
    return xp.floor(angle / count) * count


class EncoderState(NamedTuple):
    """The encoders' last reported angles (None before the first sample)."""

    positions: Optional[Tuple[float, float]] = None
    """``(left, right)`` (rad)."""


def encoder_reading(config: EncoderConfig, state: EncoderState, true_angles, true_rates,
                    dt: float, xp=SCALAR):
    """
    Return what the wheel encoders report at a sample.

    Parameters
    ----------
    config : EncoderConfig
        The encoders.
    state : EncoderState
        The previous sample's angles (``EncoderState()`` at the start).
    true_angles : sequence of 2 floats
        Wheel angles ``(left, right)`` of eq. (6) (rad).
    true_rates : sequence of 2 floats
        Wheel rates (rad/s): reported as they are when the encoders are exact.
    dt : float
        Time since the previous sample (s).
    xp : ScalarMath or ArrayMath
        `SCALAR` for floats, `ARRAY` for arrays of shape (N,).

    Returns
    -------
    tuple
        ``(new_state, positions, velocities)``: the angles floored to whole counts and, as a
        driver computes them, the difference of the counted angles over ``dt`` (zero at the
        first sample); with ``counts_per_revolution`` unset the true angles and rates.

    """
    counts = config.counts_per_revolution
    if not counts:
        positions = tuple(true_angles)
        return EncoderState(positions), positions, tuple(true_rates)
    positions = (quantise(true_angles[0], counts, xp), quantise(true_angles[1], counts, xp))
    if state.positions is None:
        velocities = (0.0, 0.0)
    else:
        velocities = ((positions[0] - state.positions[0]) / dt,
                      (positions[1] - state.positions[1]) / dt)
    return EncoderState(positions), positions, velocities


# --- wheel odometry -----------------------------------------------------------------------


class WheelOdometryState(NamedTuple):
    """The dead-reckoned pose and what it needs of the last sample."""

    x: float = 0.0
    """Axle centre x in odom (m)."""
    y: float = 0.0
    """Axle centre y in odom (m)."""
    yaw: float = 0.0
    """Yaw (rad)."""
    distance: float = 0.0
    """Distance travelled: the sum of the mean absolute wheel travel (m)."""
    positions: Optional[Tuple[float, float]] = None
    """The last encoder angles ``(left, right)`` (rad); None before the first sample."""


def odometry_geometry(config: OdometryConfig, params) -> Tuple[float, float]:
    """Return the ``(wheel radius, track)`` (m) the odometry uses (0: the robot's own)."""
    radius = config.wheel_radius if config.wheel_radius > 0.0 else params.wheel_radius
    track = config.wheel_distance if config.wheel_distance > 0.0 else params.wheel_distance
    return radius, track


def odometry_pose_variance(config: OdometryConfig, distance: float) -> float:
    """Return the pose variance to publish after ``distance`` (m) of travel (m^2, rad^2)."""
    return POSE_VARIANCE + config.variance_per_meter * distance


def _sinc(x: float, xp=SCALAR) -> float:
    if xp is not SCALAR:
        x2 = x * x
        small = xp.absolute(x) < 1e-4
        with np.errstate(invalid='ignore', divide='ignore'):
            return xp.where(small, 1.0 - x2 / 6.0 + x2 * x2 / 120.0,
                            xp.sin(x) / xp.where(small, 1.0, x))
    if abs(x) < 1e-4:
        x2 = x * x
        return 1.0 - x2 / 6.0 + x2 * x2 / 120.0
    return math.sin(x) / x


def wheel_odometry(config: OdometryConfig, robot_params, state: WheelOdometryState,
                   positions, dt: float, xp=SCALAR):
    """
    Dead reckoning from the encoder angles: one sample.

    Parameters
    ----------
    config : OdometryConfig
        The radius and track the odometry uses (`odometry_geometry`).
    robot_params : RobotParams
        The robot (its r and d where the configuration gives 0).
    state : WheelOdometryState
        The odometry before the sample (``WheelOdometryState(x, y, yaw)`` at the start).
    positions : sequence of 2 floats
        Encoder angles ``(left, right)`` (rad), e.g. from `encoder_reading`.
    dt : float
        Time since the previous sample (s).
    xp : ScalarMath or ArrayMath
        `SCALAR` for floats, `ARRAY` for arrays of shape (N,) (``robot_params`` then a
        `twbmr_ros.core.physics.robot.RobotArrays`).

    Returns
    -------
    tuple
        ``(new_state, pose, twist, pose_variance)``: ``(x, y, yaw)`` (m, m, rad),
        ``(v, w)`` (m/s, rad/s; zero at the first sample) and the variance of each pose
        component (`odometry_pose_variance`).  Each sample moves by the arc its wheels
        travelled, ``ds = r (dL + dR) / 2``, ``dpsi = r (dR - dL) / d``: along the chord of
        that arc (length ``ds sin(dpsi/2) / (dpsi/2)``) at the midpoint heading
        ``yaw + dpsi/2``, so a path of constant curvature is integrated exactly.

    """
    if state.positions is None:
        new = state._replace(positions=(positions[0], positions[1]))
        return (new, (state.x, state.y, state.yaw), (0.0, 0.0),
                odometry_pose_variance(config, state.distance))
    radius, track = odometry_geometry(config, robot_params)
    left = radius * (positions[0] - state.positions[0])
    right = radius * (positions[1] - state.positions[1])
    ds = 0.5 * (left + right)
    dpsi = (right - left) / track
    half = 0.5 * dpsi
    chord = ds * _sinc(half, xp)
    heading = state.yaw + half
    distance = state.distance + 0.5 * (abs(left) + abs(right))
    new = WheelOdometryState(x=state.x + chord * xp.cos(heading),
                             y=state.y + chord * xp.sin(heading), yaw=state.yaw + dpsi,
                             distance=distance, positions=(positions[0], positions[1]))
    return (new, (new.x, new.y, new.yaw), (ds / dt, dpsi / dt),
            odometry_pose_variance(config, distance))


# --- latency ------------------------------------------------------------------------------


class DelayLine(NamedTuple):
    """A delay of whole periods: `push` a value each period, get the one ``periods`` ago."""

    periods: int = 0
    """The delay (whole periods)."""
    queue: Tuple[object, ...] = ()
    """The values pushed and not yet delivered, oldest first."""


_SENSOR_DELAY = specs(LatencyConfig)[0]
"""The rule of ``sensor_delay``, which a delay line checks its length against."""


def delay_line(periods: int) -> DelayLine:
    """
    Return an empty `DelayLine` of ``periods`` whole periods.

    Raises
    ------
    ParameterError
        Naming ``sensor_delay`` if ``periods`` is negative or not an integer.

    """
    return DelayLine(periods=_SENSOR_DELAY.check(periods))


def push(line: DelayLine, value):
    """
    Push this period's value; return the new line and the value due now.

    Returns
    -------
    tuple
        ``(new_line, delayed)``: ``delayed`` is the value pushed ``periods`` pushes ago, or
        None while the line is filling (the first ``periods`` pushes).

    """
    queue = line.queue + (value,)
    if len(queue) > line.periods:
        return line._replace(queue=queue[1:]), queue[0]
    return line._replace(queue=queue), None


# --- the sensors of one robot, sample by sample --------------------------------------------


class SensorState(NamedTuple):
    """Everything the sensor models of one robot carry from one sample to the next."""

    rng: object
    """The robot's ``numpy.random.Generator`` (advanced by each noisy IMU sample)."""
    imu: ImuState
    """The IMU's biases."""
    encoder: EncoderState
    """The encoders' last counted angles."""
    odometry: WheelOdometryState
    """The dead-reckoned pose."""
    imu_line: DelayLine
    """The IMU samples on their way (``sensor_delay`` publish periods)."""
    wheel_line: DelayLine
    """The wheel samples on their way."""


class ImuMeasured(NamedTuple):
    """One IMU sample as published (SI units, in {B})."""

    step: int
    """Physics step at which it was measured: its stamp."""
    orientation: Optional[Tuple[float, float, float, float]]
    """Body orientation quaternion (x, y, z, w), None when not published."""
    angular_velocity: Tuple[float, float, float]
    """Measured rates (rad/s)."""
    linear_acceleration: Tuple[float, float, float]
    """Measured specific force (m/s^2)."""


class WheelMeasured(NamedTuple):
    """One sample of the wheel encoders, the joints and the wheel odometry as published."""

    step: int
    """Physics step at which it was measured: its stamp."""
    positions: Tuple[float, float]
    """Encoder angles (rad)."""
    velocities: Tuple[float, float]
    """Wheel rates computed from the counts (rad/s)."""
    efforts: Tuple[float, float]
    """Torques applied at the wheels (N m)."""
    pitch: float
    """Body pitch (rad): the body_pitch_joint (for the robot model, not a sensor)."""
    pitch_rate: float
    """Pitch rate (rad/s)."""
    pose: Tuple[float, float, float]
    """Wheel odometry (x [m], y [m], yaw [rad])."""
    twist: Tuple[float, float]
    """Wheel odometry (v [m/s], w [rad/s])."""
    pose_variance: float
    """Variance of each pose component of the wheel odometry (m^2, rad^2)."""
    truth: object = None
    """The exact `SensorReading` of the same instant (what odom and /tf publish)."""


def initial_sensor_state(config: SensingConfig, rng, imu_per_publish: int,
                         pose=(0.0, 0.0, 0.0)) -> SensorState:
    """
    Return the sensors at the start (or after a reset) of a robot at ``pose``.

    Parameters
    ----------
    config : SensingConfig
        The sensor models.
    rng : numpy.random.Generator
        The robot's random stream (`robot_generators`).
    imu_per_publish : int
        IMU samples per publish period (the IMU's delay line is that many times longer).
    pose : tuple
        ``(x, y, yaw)`` where the wheel odometry starts (m, m, rad).

    """
    delay = config.latency.sensor_delay
    return SensorState(rng=rng, imu=initial_imu_state(config.imu), encoder=EncoderState(),
                       odometry=WheelOdometryState(x=pose[0], y=pose[1], yaw=pose[2]),
                       imu_line=delay_line(delay * imu_per_publish),
                       wheel_line=delay_line(delay))


def _primed(line: DelayLine, first) -> DelayLine:
    """
    Return the line filled with copies of the first sample (before the first push).

    Until the first measurement comes through, the sensors report the initial state: the
    first ``periods`` samples are the first one again, with its stamp.
    """
    if line.queue or not line.periods:
        return line
    return line._replace(queue=(first,) * line.periods)


def sample_imu(config: SensingConfig, state: SensorState, reading, step: int, dt: float,
               xp=SCALAR):
    """
    Measure one IMU sample; return ``(state, sample due now or None)``.

    ``reading`` is the exact `SensorReading` at physics step ``step``, ``dt`` the IMU's
    sample period (s).  The sample due now is the one measured ``sensor_delay`` publish
    periods ago (None while the delay line fills).  For N robots (``xp`` `ARRAY`) every value
    is an array of shape (N,).
    """
    imu, rates, force = imu_reading(config.imu, state.imu, state.rng, reading.angular_velocity,
                                    reading.linear_acceleration, reading.angular_acceleration,
                                    dt, xp)
    sample = ImuMeasured(step, reading.orientation if config.imu.publish_orientation else None,
                         rates, force)
    line, due = push(_primed(state.imu_line, sample), sample)
    return state._replace(imu=imu, imu_line=line), due


def sample_wheels(config: SensingConfig, robot_params, state: SensorState, reading, step: int,
                  dt: float, xp=SCALAR):
    """
    Measure one sample of the encoders and the wheel odometry; return ``(state, due)``.

    ``reading`` is the exact `SensorReading` at physics step ``step``, ``dt`` the publish
    period (s); ``due`` is the sample measured ``sensor_delay`` periods ago (the first one
    while the line fills; for N robots, ``xp`` `ARRAY`, of arrays of shape (N,)).
    """
    encoder, positions, velocities = encoder_reading(
        config.encoder, state.encoder, reading.wheel_positions, reading.wheel_velocities, dt,
        xp)
    odometry, pose, twist, variance = wheel_odometry(config.odometry, robot_params,
                                                     state.odometry, positions, dt, xp)
    sample = WheelMeasured(step, positions, velocities, reading.wheel_efforts, reading.pitch,
                           reading.pitch_rate, pose, twist, variance, reading)
    line, due = push(_primed(state.wheel_line, sample), sample)
    return state._replace(encoder=encoder, odometry=odometry, wheel_line=line), due
