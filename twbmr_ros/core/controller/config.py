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
The settings of the balancing controller: `ControllerConfig`, one frozen dataclass.

Each field is a setting (`twbmr_ros.core.settings.setting`): ROS parameter name, default,
unit, rule, description and whether it may change at run time.  The LQR weights and the
sample period shape the gains, which are designed once at start-up, so they are read-only;
the limits and timeouts can change at run time.
"""

from dataclasses import dataclass, replace
import math

from ..settings import (between, build, ErrorFamily, NON_NEGATIVE, NonFiniteParameterError,
                        OutOfRangeParameterError, ParameterError, POSITIVE, Rule, setting,
                        specs, validate_fields)


class ControllerConfigError(ParameterError):
    """A controller setting breaks a rule; the message names the setting and the rule."""


class NonFiniteConfigError(ControllerConfigError, NonFiniteParameterError):
    """A controller setting is NaN or infinite."""


class OutOfRangeConfigError(ControllerConfigError, OutOfRangeParameterError):
    """A controller setting lies outside its allowed range."""


SWITCH = Rule('true or false', lambda value: True)
FALL_RANGE = between(0.0, 0.5 * math.pi, '> 0 and < pi/2', low_open=True, high_open=True)


@dataclass(frozen=True)
class ControllerConfig:
    """
    Settings of the balancing controller (SI units); validated and immutable.

    The LQR weights are those of the discrete cost
    ``sum_k z_aug[k]' Q z_aug[k] + u[k]' R u[k]`` with ``Q = diag(q_pitch, q_velocity,
    q_pitch_rate, q_yaw_rate, q_velocity_integral, q_yaw_rate_integral)`` and
    ``R = r_torque I``.  Construction raises a `ControllerConfigError` subclass naming the
    setting and the rule it breaks.
    """

    errors = ErrorFamily(ControllerConfigError, NonFiniteConfigError, OutOfRangeConfigError)

    q_pitch: float = setting(100.0, '1/rad^2', 'LQR weight on the pitch error', NON_NEGATIVE,
                             read_only=True)
    """Weight on the pitch error (1/rad^2)."""

    q_velocity: float = setting(100.0, 's^2/m^2', 'LQR weight on the forward-speed error',
                                NON_NEGATIVE, read_only=True)
    """Weight on the forward-speed error (s^2/m^2)."""

    q_pitch_rate: float = setting(1.0, 's^2/rad^2', 'LQR weight on the pitch rate',
                                  NON_NEGATIVE, read_only=True)
    """Weight on the pitch rate (s^2/rad^2)."""

    q_yaw_rate: float = setting(10.0, 's^2/rad^2', 'LQR weight on the yaw-rate error',
                                NON_NEGATIVE, read_only=True)
    """Weight on the yaw-rate error (s^2/rad^2)."""

    q_velocity_integral: float = setting(3000.0, '1/m^2', 'LQR weight on the integral of the '
                                         'speed error', NON_NEGATIVE, read_only=True)
    """Weight on the integral of the forward-speed error, i.e. the travel error (1/m^2)."""

    q_yaw_rate_integral: float = setting(100.0, '1/rad^2', 'LQR weight on the integral of the '
                                         'yaw-rate error', NON_NEGATIVE, read_only=True)
    """Weight on the integral of the yaw-rate error, i.e. the heading error (1/rad^2)."""

    r_torque: float = setting(1.0, '1/(N m)^2', 'LQR weight on each wheel torque', POSITIVE,
                              read_only=True)
    """Weight on each wheel torque (1/(N m)^2); must be > 0."""

    sample_period: float = setting(0.005, 's', 'control period the gains are designed for',
                                   POSITIVE, read_only=True)
    """Control period T (s) the gains are designed for."""

    max_speed: float = setting(2.5, 'm/s', 'forward-speed targets are clipped to +- this',
                               POSITIVE)
    """Largest forward-speed reference magnitude (m/s); targets are clipped to it."""

    max_yaw_rate: float = setting(4.0, 'rad/s', 'yaw-rate targets are clipped to +- this',
                                  POSITIVE)
    """Largest yaw-rate reference magnitude (rad/s); targets are clipped to it."""

    max_acceleration: float = setting(0.6, 'm/s^2', 'rate limit of the forward-speed '
                                      'reference', POSITIVE)
    """
    Rate limit of the forward-speed reference (m/s^2).

    It sets the lean: accelerating at ``a`` needs a pitch of about ``a (m_B l + a11 r) /
    (m_B l g)``, 0.27 rad per m/s^2 for the default robot, so 0.6 m/s^2 keeps ``|pitch|``
    near 0.22 rad including the transient.  With these gains a 2 m/s step without the ramp
    asks for about 70 N m per wheel and leans past 1.3 rad; at the 20 N m limit it falls.
    """

    max_yaw_acceleration: float = setting(3.0, 'rad/s^2', 'rate limit of the yaw-rate '
                                          'reference', POSITIVE)
    """Rate limit of the yaw-rate reference (rad/s^2)."""

    max_jerk: float = setting(1.0, 'm/s^3', 'jerk limit of the forward-speed reference (its '
                              'acceleration ramps at this; 0: no jerk limit, the acceleration '
                              'jumps)', NON_NEGATIVE)
    """
    Jerk limit of the forward-speed reference (m/s^3); 0 turns the limit off.

    With a limit the reference is an S-curve (`twbmr_ros.core.controller.commands.s_curve`):
    its acceleration ramps from 0 to ``max_acceleration`` in ``max_acceleration / max_jerk``
    (0.6 s by default) and back to 0 as it arrives (see `approach_factor`), so the lean the
    acceleration needs is built up and taken back smoothly.  The jerk also sets the
    non-minimum-phase dip: to lean into an acceleration the wheels first roll back, at
    about ``max_jerk / omega_z^2`` (0.06 m/s by default, about what the ramp without jerk
    limit rolls back).  Without a limit (0) the reference ramps at ``max_acceleration``
    with steps of acceleration, the behaviour before this setting.
    """

    approach_factor: float = setting(1.7, '1', 'with max_jerk > 0 and '
                                     'acceleration_feedforward the speed reference '
                                     'approaches its target exponentially, with the time '
                                     'constant approach_factor / omega_z (omega_z: the '
                                     'non-minimum-phase zero of the linear model; 0: S-curve '
                                     'to the end)', NON_NEGATIVE)
    """
    Final approach of the jerk-limited speed reference, in units of ``1 / omega_z``.

    ``omega_z = 1 / twbmr_ros.core.controller.lqr.nmp_time`` is the non-minimum-phase zero
    from torque to speed (4.1 rad/s for the default robot).  Along the model-consistent
    reference the speed is ``v_ref - j / omega_z^2`` (`twbmr_ros.core.controller.lqr.
    speed_per_jerk`): braking the acceleration at a constant jerk ``-J`` to the end passes
    the target by about ``J / omega_z^2``; an exponential approach with time constant
    ``tau`` does not pass it when ``tau omega_z > 1``.  The default 1.7 (0.41 s for the
    default robot) leaves a margin for what the linear model and the feedback miss (below
    about 1.6 some robots overshoot by a few per cent); larger is slower.  Only with
    ``acceleration_feedforward``: without it the reference is a plain S-curve.
    """

    max_yaw_jerk: float = setting(15.0, 'rad/s^3', 'jerk limit of the yaw-rate reference (0: '
                                  'no jerk limit)', NON_NEGATIVE)
    """Jerk limit of the yaw-rate reference (rad/s^3); 0 turns the limit off."""

    acceleration_feedforward: bool = setting(True, 'bool', 'feed forward the lean and torques '
                                             'the linear model needs for the reference '
                                             'acceleration (false: only those of the '
                                             'reference speed)', SWITCH)
    """
    Whether the law feeds the reference acceleration forward.

    On: for a reference accelerating at ``a`` and ``alpha`` the pitch reference is the
    equilibrium lean of the linear model, the pitch-rate reference its rate, the torques
    those of that equilibrium (`twbmr_ros.core.controller.lqr.acceleration_feedforward`) and
    the tracked speed the one the model has along the reference, ``v_ref + mu j``
    (`twbmr_ros.core.controller.lqr.speed_per_jerk`), so that along the reference the error
    states stay near zero and the integrators do not wind up (see
    `twbmr_ros.core.controller.law`).  Off: pitch and torque references only balance the
    friction at the reference speed (`twbmr_ros.core.controller.lqr.steady_state_feedforward`),
    the law before this setting.
    """

    odom_frame_integral: bool = setting(False, 'bool', 'integrate the travel error as a vector '
                                        'on the ground (along and across the heading, turned '
                                        'with the measured yaw rate), so that what the '
                                        'integral learned of a grade follows the heading '
                                        'when the robot turns on a slope (false: along the '
                                        'heading only)', SWITCH)
    """
    Whether the travel-error integral is a vector on the ground instead of a scalar.

    The integral ``xi_v`` of ``v - v_ff`` is what holds the robot on a slope it is not told
    of: at rest on a grade its steady value sets the torque that balances the weight's
    component along the heading.  That component is ``g_w . h(psi)`` for a grade vector
    ``g_w`` fixed on the ground, so when the robot turns the compensation must turn with
    it.  On: the law keeps ``(xi_v, xi_c)``, the integral of the travel error as a vector on
    the ground in the heading's frame (``xi_c`` across it, to the left), turns it by
    ``-T psi'`` every sample (``psi'`` the measured yaw rate) and integrates ``v - v_ff``
    into ``xi_v``: the integral of the position error on the ground.  The lean the integral
    stands for on a grade, ``c xi_v`` (``c`` = `twbmr_ros.core.controller.lqr.grade_lean`),
    turns with it, and its rate ``c psi' xi_c`` is added to the pitch-rate reference.
    Turning on the spot on a slope then keeps the robot near its place.  Off: ``xi_v``
    alone, the law before this setting (bit for bit, also with it on as long as the yaw rate
    is exactly zero).
    """

    traction_control: bool = setting(False, 'bool', 'detect wheel slip from the wheel '
                                     'encoders against the IMU (estimator filter, or auto '
                                     'with an imu without orientation); while a wheel slips '
                                     'trust the IMU-propagated speed instead of the encoders '
                                     'and limit the wheel torques to what the ground held '
                                     '(false: the encoders are always trusted)', SWITCH,
                                     read_only=True)
    """
    Whether the controller is traction-aware (`twbmr_ros.core.controller.traction`).

    On: the estimator compares each wheel's encoder speed with the speed the IMU's
    propagation gives its contact point (`twbmr_ros.core.controller.estimation.estimate`'s
    ``slip_speed``); beyond `twbmr_ros.core.controller.estimation.slip_threshold` the wheel
    slips, the encoders are not trusted until it grips again (the law gets the
    IMU-propagated speed), and the wheel torques are limited to a share of the torque at
    which the ground let go, lowered while a wheel spins away and raised again once both
    grip (`twbmr_ros.core.controller.traction.torque_limit`).  It needs the encoders: with
    ``estimator: direct`` (odom's exact twist) it is refused.  Off: the controller before
    this setting, bit for bit.
    """

    max_wheel_torque: float = setting(20.0, 'N m', 'wheel torque commands are clipped to +- '
                                      'this', POSITIVE)
    """Limit of each wheel torque command (N m); commands are clipped to +- this."""

    fall_angle: float = setting(0.7, 'rad', 'beyond this |pitch| the robot has fallen and '
                                'gets zero torque', FALL_RANGE)
    """Pitch magnitude (rad) beyond which the robot counts as fallen and gets zero torque."""

    cmd_vel_timeout: float = setting(0.5, 's', 'a speed command older than this counts as '
                                     'zero: simulation time from its stamp; a cmd_vel '
                                     'without a stamp goes stale once this passed since it '
                                     'arrived on the node clock and on the wall clock',
                                     POSITIVE)
    """Age (s) after which a speed command is stale and the target becomes zero."""

    def __post_init__(self):
        validate_fields(self)

    def replace(self, **changes) -> 'ControllerConfig':
        """Return a copy with some fields changed (validated again)."""
        return replace(self, **changes)


CONTROLLER_SETTINGS = specs(ControllerConfig)
"""The settings of `ControllerConfig`, in field order."""

DESIGN_FIELDS = tuple(spec.field for spec in CONTROLLER_SETTINGS if spec.read_only)
"""Fields that determine the LQR gains (read-only at run time)."""


def controller_config_from_mapping(values) -> ControllerConfig:
    """
    Build a `ControllerConfig` from a mapping of ROS parameter names to values.

    Parameters
    ----------
    values : Mapping[str, object]
        ``{'max_speed': 1.5, 'sample_period': 0.005, ...}``; missing names take their
        defaults, other keys are ignored.

    Returns
    -------
    ControllerConfig
        The validated configuration.

    Raises
    ------
    ControllerConfigError
        A subclass naming the setting and the rule it breaks.

    """
    return build(ControllerConfig, values)
