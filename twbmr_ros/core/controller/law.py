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
The control law run at every sample: ``u = u_ff - K (z_aug - z_ref)``, clipped, anti-windup.

``z_ref = (theta_ff, v_ff, theta'_ff, psi'_ref, 0, 0)``.  The shaped reference ``(v_ref,
psi'_ref)`` (`twbmr_ros.core.controller.commands.shape_profile`: a ramp, or with a jerk limit
an S-curve) comes with its accelerations ``(a_ref, alpha_ref)`` and jerks ``(j, j_w)``;
``(theta_ff, u_ff)`` is the equilibrium of the linear model along it
(`twbmr_ros.core.controller.lqr`):

* ``acceleration_feedforward`` on: the speed the model has along the reference
  ``v_ff = v_ref + mu j`` (``mu`` = `Gains.speed_per_jerk`), ``(theta_ff, u_ff) = F (v_ff,
  psi'_ref) + F_a (a_ref, alpha_ref)`` and ``theta'_ff = F_a[0] (j, j_w)``: the lean, its
  rate and the torques under which the linear model accelerates like the reference, so
  that the error states stay near zero and the integrators do not wind up; the speed
  reference approaches its target with the time constant ``approach_factor`` *
  `Gains.nmp_time`;
* off: ``v_ff = v_ref``, ``(theta_ff, u_ff) = F (v_ref, psi'_ref)``, ``theta'_ff = 0``: the
  steady state at the reference speed, which only balances the axle friction (the law
  before the option).

The integrals are those of ``v - v_ff`` and ``psi' - psi'_ref`` (with ``odom_frame_integral``
the first is the along-heading component of a vector on the ground that turns with the
measured yaw rate, and the pitch-rate reference gets the rate ``c psi' xi_c`` at which the
lean it stands for turns, see `ControllerConfig`).  Each torque is clipped to
the motor limit with conditional-integration anti-windup, and the torque is cut when the
pitch is beyond ``fall_angle``.

`law` is written once for one robot (`SCALAR`) and for N robots (`ARRAY`, gains stacked):
the supervisor (`twbmr_ros.core.controller.supervisor.supervise`) calls it at every sample of the
controller node and of the in-process loops.  Every function is pure.
"""

from typing import NamedTuple

from .commands import finite_target, Profile, shape_profile
from .config import ControllerConfig
from ..xp import SCALAR


class ControllerState(NamedTuple):
    """Memory of the controller between samples; start from ``ControllerState()``."""

    v_ref: float = 0.0
    """Shaped forward-speed reference (m/s)."""
    w_ref: float = 0.0
    """Shaped yaw-rate reference (rad/s)."""
    integral_v: float = 0.0
    """Integral xi_v of ``v - v_ff`` (m): the travel error against the tracked speed."""
    integral_w: float = 0.0
    """Integral xi_w of ``psi' - w_ref`` (rad)."""
    fallen: bool = False
    """Whether the previous sample found the robot fallen."""
    a_ref: float = 0.0
    """Acceleration of the forward-speed reference over the last sample (m/s^2)."""
    alpha_ref: float = 0.0
    """Acceleration of the yaw-rate reference over the last sample (rad/s^2)."""
    integral_across: float = 0.0
    """With ``odom_frame_integral``: xi_c, the integral of the travel error across the heading
    (m, to the left); 0 otherwise."""


ZERO_TORQUES = (0.0, 0.0)


def law(gains, config: ControllerConfig, ctrl: ControllerState, measurement, target, dt,
        xp=SCALAR, torque_limit=None):
    """
    One controller sample for one robot or N: shape the reference, torques, anti-windup.

    Parameters
    ----------
    gains : Gains or BatchGains
        ``k_rows[wheel][column]``, ``f_rows[row][column]``, ``a_rows[row][column]``,
        ``speed_per_jerk`` and ``nmp_time``: floats, or arrays (N,).
    config : ControllerConfig
        Limits (the same config the gains were designed with).
    ctrl : ControllerState
        Memory from the previous sample (fields floats, or arrays (N,)).
    measurement : sequence of 4
        ``(pitch [rad], velocity [m/s], pitch_rate [rad/s], yaw_rate [rad/s])``.
    target : sequence of 2
        Commanded ``(v [m/s], w [rad/s])``; non-finite values count as 0.
    dt : float
        Time since the previous sample (s), finite and >= 0 (the supervisor's `sample_dt`).
    xp : ScalarMath or ArrayMath
        See `twbmr_ros.core.xp`.
    torque_limit : float or ndarray, optional
        A limit of the torques below ``max_wheel_torque`` for this sample (N m; traction
        control, `twbmr_ros.core.controller.traction`), anti-windup included; None (or a
        larger one): ``max_wheel_torque``.

    Returns
    -------
    new_state : ControllerState
        Memory for the next sample.
    torques : tuple
        ``(T_L, T_R)`` in N m, each within ``+-config.max_wheel_torque`` (and the
        ``torque_limit``).
    info : dict
        ``'fallen'`` (bool): ``|pitch| > fall_angle``; torques are zero and the references
        and integrals are reset, so balancing resumes from rest if the robot is put upright
        again (the decision is per sample; the supervisor latches it).
        ``'invalid_measurement'`` (bool): some measurement is NaN or infinite; torques are
        zero and ``new_state`` is ``ctrl``.
        ``'saturated'`` (tuple of 2 bools): which wheel command was clipped.
        ``'unclipped_torques'`` (tuple of 2, N m), ``'reference'`` ``(v_ref, w_ref)`` (the
        shaped references), ``'speed_reference'`` (m/s, the speed the law tracks: ``v_ref``
        plus the non-minimum-phase correction), ``'pitch_reference'`` (rad) and
        ``'pitch_rate_reference'`` (rad/s).  For N robots each value is an array (N,) or a
        pair of them, or a scalar where it is the same for every robot.

    Notes
    -----
    Anti-windup by conditional integration: while a wheel is saturated, an integral does not
    move in the direction that would push that wheel's unclipped command further beyond the
    limit.  The arguments are never changed.

    """
    pitch, velocity, pitch_rate, yaw_rate = measurement
    isfinite, clip, absolute = xp.isfinite, xp.clip, xp.absolute
    valid = isfinite(pitch) & isfinite(velocity) & isfinite(pitch_rate) & isfinite(yaw_rate)
    zero, no = xp.full(0.0, pitch), xp.full(False, pitch)
    if not xp.any_of(valid):
        return ctrl, (zero, zero), _info(no, xp.not_(valid), (no, no), (zero, zero),
                                         (ctrl.v_ref, ctrl.w_ref), zero, zero, ctrl.v_ref)
    fallen = valid & (absolute(pitch) > config.fall_angle)
    active = valid & xp.not_(fallen)
    if xp.all_of(fallen):
        return (ControllerState(zero, zero, zero, zero, xp.full(True, pitch), zero, zero, zero),
                (zero, zero), _info(fallen, xp.not_(valid), (no, no), (zero, zero),
                                    (zero, zero), zero, zero, zero))

    v_target, w_target = finite_target(target, xp)
    approach = 0.0
    if config.acceleration_feedforward:
        approach = config.approach_factor * gains.nmp_time
    profile = shape_profile(Profile(ctrl.v_ref, ctrl.w_ref, ctrl.a_ref, ctrl.alpha_ref,
                                    zero, zero), v_target, w_target, dt, config, approach, xp)
    v_ref, w_ref = profile.v, profile.w
    k, f = gains.k_rows, gains.f_rows
    if config.acceleration_feedforward:
        fa, a_ref, alpha_ref = gains.a_rows, profile.a, profile.alpha
        v_ff = v_ref + gains.speed_per_jerk * profile.jerk
        reference = [0.0 + f[row][0] * v_ff + f[row][1] * w_ref + fa[row][0] * a_ref
                     + fa[row][1] * alpha_ref for row in range(3)]
        pitch_rate_ref = 0.0 + fa[0][0] * profile.jerk + fa[0][1] * profile.yaw_jerk
        pitch_rate_error = pitch_rate - pitch_rate_ref
    else:
        v_ff = v_ref
        reference = [0.0 + f[row][0] * v_ref + f[row][1] * w_ref for row in range(3)]
        pitch_rate_ref, pitch_rate_error = zero, pitch_rate
    pitch_ref = reference[0]
    if config.odom_frame_integral:
        # The lean c xi_v the integral stands for turns with the heading at c psi' xi_c.
        grade_lean_rate = gains.grade_lean * yaw_rate * ctrl.integral_across
        pitch_rate_ref = pitch_rate_ref + grade_lean_rate
        pitch_rate_error = pitch_rate_error - grade_lean_rate
    error = (pitch - pitch_ref, velocity - v_ff, pitch_rate_error, yaw_rate - w_ref,
             ctrl.integral_v, ctrl.integral_w)
    limit = config.max_wheel_torque
    if torque_limit is not None:
        limit = xp.where(torque_limit < limit, torque_limit, limit)
    e0, e1, e2, e3, e4, e5 = error
    unclipped = []
    for wheel in (0, 1):
        r0, r1, r2, r3, r4, r5 = k[wheel]
        # K z summed column by column, from 0.0.
        feedback = 0.0 + r0 * e0 + r1 * e1 + r2 * e2 + r3 * e3 + r4 * e4 + r5 * e5
        unclipped.append(reference[wheel + 1] - feedback)
    torques = (clip(unclipped[0], limit), clip(unclipped[1], limit))
    saturated = (absolute(unclipped[0]) > limit, absolute(unclipped[1]) > limit)

    # Anti-windup by conditional integration: while a wheel is saturated, an integral does
    # not move in the direction that pushes that wheel's command further beyond the limit.
    increments = [dt * error[1], dt * error[3]]
    if xp.any_of(saturated[0] | saturated[1]):
        for i, column in enumerate((4, 5)):
            stop = False
            for wheel in (0, 1):
                # The increment changes this wheel's command by -K[wheel, column] * increment.
                change = -k[wheel][column] * increments[i]
                stop = stop | (saturated[wheel] & (change * unclipped[wheel] > 0.0))
            increments[i] = xp.where(stop, 0.0, increments[i])
    integral_v, integral_across = ctrl.integral_v, ctrl.integral_across
    if config.odom_frame_integral:
        # The vector (xi_v, xi_c) is fixed on the ground: in the heading's frame it turns by
        # -T psi' when the robot turns by T psi'.
        turn = dt * yaw_rate
        cos_turn, sin_turn = xp.cos(turn), xp.sin(turn)
        integral_v, integral_across = (cos_turn * integral_v + sin_turn * integral_across,
                                       cos_turn * integral_across - sin_turn * integral_v)
    # (v_ref, w_ref, integral_v, integral_w, fallen, a_ref, alpha_ref, integral_across)
    new = ControllerState(v_ref, w_ref, integral_v + increments[0],
                          ctrl.integral_w + increments[1], False, profile.a, profile.alpha,
                          integral_across)
    if not xp.all_of(active):
        # Some robots of a batch: fallen ones start afresh, invalid ones keep their memory.
        def keep(computed, old):
            return xp.where(active, computed, xp.where(fallen, 0.0, old))
        new = ControllerState(v_ref=keep(v_ref, ctrl.v_ref), w_ref=keep(w_ref, ctrl.w_ref),
                              integral_v=keep(new.integral_v, ctrl.integral_v),
                              integral_w=keep(new.integral_w, ctrl.integral_w),
                              fallen=xp.where(active, False, xp.where(fallen, True,
                                                                      ctrl.fallen)),
                              a_ref=keep(new.a_ref, ctrl.a_ref),
                              alpha_ref=keep(new.alpha_ref, ctrl.alpha_ref),
                              integral_across=keep(new.integral_across,
                                                   ctrl.integral_across))
        torques = (xp.where(active, torques[0], 0.0), xp.where(active, torques[1], 0.0))
        saturated = (saturated[0] & active, saturated[1] & active)
        unclipped = [xp.where(active, value, 0.0) for value in unclipped]
        v_ref, w_ref = xp.where(active, v_ref, new.v_ref), xp.where(active, w_ref, new.w_ref)
        pitch_ref = xp.where(active, pitch_ref, 0.0)
        pitch_rate_ref = xp.where(active, pitch_rate_ref, 0.0)
        v_ff = xp.where(active, v_ff, new.v_ref)
    return new, torques, _info(fallen, xp.not_(valid), saturated, (unclipped[0], unclipped[1]),
                               (v_ref, w_ref), pitch_ref, pitch_rate_ref, v_ff)


def _info(fallen, invalid, saturated, unclipped, reference, pitch_reference,
          pitch_rate_reference, speed_reference) -> dict:
    """Return the law's ``info`` (see `law`)."""
    return {'fallen': fallen, 'invalid_measurement': invalid, 'saturated': saturated,
            'unclipped_torques': unclipped, 'reference': reference,
            'pitch_reference': pitch_reference, 'pitch_rate_reference': pitch_rate_reference,
            'speed_reference': speed_reference}
