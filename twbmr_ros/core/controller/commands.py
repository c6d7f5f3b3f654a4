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
From speed commands to the reference the law tracks, as pure functions.

The command schedule, the command timeout and reference shaping (clipping, acceleration and
jerk limits).

Commands arrive with a time (their stamp, or their arrival time): `schedule_command` keeps
them sorted, `select_command` finds the one in force at a sample, `command_target` turns it
into a target (zero once stale) and `shape_profile` moves the reference towards the target
within the speed, acceleration and jerk limits.

Two shapings, per axis (forward speed, yaw rate):

* the ramp (`ramp`, `shape_reference`): the reference moves towards the target at most at the
  acceleration limit; its acceleration jumps between 0 and the limit;
* the S-curve (`s_curve`, with ``max_jerk`` / ``max_yaw_jerk`` > 0): the acceleration of the
  reference itself ramps at the jerk limit, up to the acceleration limit and down again, so
  that the reference arrives at the target with zero acceleration and never passes it (for a
  target that does not change faster than the limits allow).  A continuous acceleration
  reference is what lets the model-based feedforward of the law
  (`twbmr_ros.core.controller.lqr.acceleration_feedforward`) ask for a continuous lean.
"""

import math
from typing import NamedTuple, Optional, Sequence, Tuple

from .config import ControllerConfig
from ..xp import SCALAR

HUGE = 1e300
"""Cap of the ratio ``|error| / (J dt^2)`` in `s_curve`, so that it stays finite."""
ROUNDING = 1e-9
"""Relative tolerance of `s_curve`'s landing test (the last step is computed to rounding)."""


class Profile(NamedTuple):
    """A shaped reference of both axes and its time derivatives (SI units)."""

    v: object
    """Forward-speed reference (m/s)."""
    w: object
    """Yaw-rate reference (rad/s)."""
    a: object
    """Its acceleration ``dv/dt`` (m/s^2) over the last sample."""
    alpha: object
    """The yaw acceleration ``dw/dt`` (rad/s^2) over the last sample."""
    jerk: object
    """``da/dt`` over the last sample (m/s^3); 0 for the ramp, whose ``a`` is not continuous."""
    yaw_jerk: object
    """``d alpha/dt`` over the last sample (rad/s^3); 0 for the ramp."""


def ramp(prev, target, dt, max_rate, xp=SCALAR):
    """
    Move ``prev`` towards ``target`` by at most ``max_rate dt`` (the rate limit).

    Parameters
    ----------
    prev, target : float or ndarray
        Previous reference and (clipped, finite) target, in the unit of the axis (m/s or
        rad/s).
    dt : float
        Time step (s), >= 0.
    max_rate : float
        Acceleration limit (m/s^2 or rad/s^2), > 0.
    xp : ScalarMath or ArrayMath
        See `twbmr_ros.core.xp`.

    Returns
    -------
    float or ndarray
        The new reference.

    """
    return prev + xp.clip(target - prev, max_rate * dt)


def s_curve(prev, prev_rate, target, dt, max_rate, max_jerk, approach_time=0.0, xp=SCALAR):
    """
    One sample of the jerk-limited reference (S-curve) towards ``target``.

    The rate ``a`` (acceleration of the reference) moves by at most ``J dt`` per sample and
    stays within ``+-A``; the reference moves by ``a dt``.  Of the allowed rates the one
    closest to the *desired rate* is taken, the smaller of

    * the braking rate ``a*``: the largest rate from which ramping down at ``J`` (``a*,
      a* - J dt, a* - 2 J dt, ...`` until <= 0) adds exactly the remaining error
      ``e = target - prev``.  With ``n`` the number of whole steps ``J dt`` in ``a*`` that
      sum is ``dt ((n + 1) a* - J dt n (n + 1) / 2)``, so
      ``n = floor((sqrt(1 + 8 |e| / (J dt^2)) - 1) / 2)`` and
      ``a* = (|e| / dt + J dt n (n + 1) / 2) / (n + 1)`` (piecewise linear, continuous);
    * with an ``approach_time`` ``tau`` > 0, ``|e| / tau``: near the target the reference
      approaches it exponentially with time constant ``tau``, and the jerk fades with the
      error instead of stopping at ``-J`` (`twbmr_ros.core.controller.lqr.nmp_time` says
      why the forward speed wants that);

    with the sign of ``e``.  Along a braking curve the next ``a*`` is exactly ``a* - J dt``
    and the last step lands on the target (``a = e / dt``, then ``a = 0``): for a constant
    target and a constant ``dt`` the reference reaches the target without passing it,
    whatever the limits.  (A target that changes faster than the limits allow can make the
    reference pass it: with ``a`` bounded in slope there is no other way.)

    Parameters
    ----------
    prev, prev_rate : float or ndarray
        Previous reference (m/s or rad/s) and its rate (m/s^2 or rad/s^2).
    target : float or ndarray
        Clipped, finite target.
    dt : float
        Time step (s), >= 0; at 0 nothing moves.
    max_rate : float
        Acceleration limit A (m/s^2 or rad/s^2), > 0.
    max_jerk : float
        Jerk limit J (m/s^3 or rad/s^3), > 0.
    approach_time : float or ndarray
        Time constant ``tau`` (s) of the final approach; 0: none (braking at ``J`` to the
        end).
    xp : ScalarMath or ArrayMath
        See `twbmr_ros.core.xp`.

    Returns
    -------
    value, rate, jerk
        The new reference, its rate and ``(rate - prev_rate) / dt`` (0 at ``dt = 0``).

    """
    if not dt > 0.0:
        return prev, prev_rate, 0.0 * prev_rate
    step = max_jerk * dt
    error = target - prev
    size = xp.absolute(error)
    ratio = xp.clip(size / (step * dt), HUGE)
    whole = xp.floor(0.5 * (xp.sqrt(1.0 + 8.0 * ratio) - 1.0))
    braking = (size / dt + 0.5 * step * whole * (whole + 1.0)) / (whole + 1.0)
    approach = approach_time > 0.0
    exponential = size / xp.where(approach, approach_time, 1.0)
    desired = xp.where(approach & (exponential < braking), exponential, braking)
    desired = xp.copysign(desired, error)
    rate = xp.clip(prev_rate + xp.clip(desired - prev_rate, step), max_rate)
    # The last step of a braking curve lands on the target exactly (not just to rounding).
    landing = error / dt
    lands = ((rate * error > 0.0) & (xp.absolute(rate) * dt * (1.0 + ROUNDING) >= size)
             & (xp.absolute(landing - prev_rate) <= step * (1.0 + ROUNDING)))
    rate = xp.where(lands, landing, rate)
    value = xp.where(lands, target, prev + rate * dt)
    return value, rate, (rate - prev_rate) / dt


def shape(prev_v, prev_w, v_target, w_target, dt, config: ControllerConfig, xp=SCALAR):
    """
    Clip finite targets to the limits and ramp the references towards them.

    The arithmetic of `shape_reference` for one robot (`SCALAR`) or N (`ARRAY`): the
    shaping without jerk limit.

    Returns
    -------
    tuple
        ``(v_ref [m/s], w_ref [rad/s])``.

    """
    v_target = xp.clip(v_target, config.max_speed)
    w_target = xp.clip(w_target, config.max_yaw_rate)
    return (ramp(prev_v, v_target, dt, config.max_acceleration, xp),
            ramp(prev_w, w_target, dt, config.max_yaw_acceleration, xp))


def _axis(prev, prev_rate, target, dt, limit, max_rate, max_jerk, approach_time, xp):
    target = xp.clip(target, limit)
    if max_jerk > 0.0:
        value, rate, jerk = s_curve(prev, prev_rate, target, dt, max_rate, max_jerk,
                                    approach_time, xp)
        # A target that drops while the reference brakes towards +-limit can leave it at
        # the limit plus rounding: clip that.
        return xp.clip(value, limit), rate, jerk
    value = ramp(prev, target, dt, max_rate, xp)
    if not dt > 0.0:
        return value, prev_rate, 0.0 * prev_rate
    return value, (value - prev) / dt, 0.0 * prev_rate


def shape_profile(prev: Profile, v_target, w_target, dt, config: ControllerConfig,
                  approach_time=0.0, xp=SCALAR) -> Profile:
    """
    Clip finite targets to the limits and shape the references towards them, per axis.

    The forward speed takes an S-curve (`s_curve`, with ``approach_time``) when
    ``config.max_jerk`` > 0, else the ramp (`ramp`, bit for bit the shaping without jerk
    limit); the yaw rate likewise with ``max_yaw_jerk`` (and no approach time: the yaw
    dynamics have no non-minimum-phase zero).

    Parameters
    ----------
    prev : Profile
        The previous sample's (its ``jerk`` fields are not read).
    v_target, w_target : float or ndarray
        Finite targets (m/s, rad/s); they are clipped to ``max_speed`` / ``max_yaw_rate``.
    dt : float
        Time since the previous sample (s), >= 0.
    config : ControllerConfig
        The limits.
    approach_time : float or ndarray
        Time constant (s) of the final approach of the speed reference (see `s_curve`);
        0: none.
    xp : ScalarMath or ArrayMath
        See `twbmr_ros.core.xp`.

    Returns
    -------
    Profile
        References, their rates (for the ramp: the change over ``dt``) and jerks.

    """
    v, a, jerk = _axis(prev.v, prev.a, v_target, dt, config.max_speed,
                       config.max_acceleration, config.max_jerk, approach_time, xp)
    w, alpha, yaw_jerk = _axis(prev.w, prev.alpha, w_target, dt, config.max_yaw_rate,
                               config.max_yaw_acceleration, config.max_yaw_jerk, 0.0, xp)
    return Profile(v, w, a, alpha, jerk, yaw_jerk)


def finite_target(target, xp=SCALAR):
    """Return a commanded ``(v, w)`` with non-finite values replaced by 0."""
    v, w = target
    return (xp.where(xp.isfinite(v), v, 0.0), xp.where(xp.isfinite(w), w, 0.0))


def shape_reference(prev_ref: Sequence[float], target: Sequence[float], dt: float,
                    config: ControllerConfig) -> Tuple[float, float]:
    """
    Clip a velocity target to the limits and ramp the reference towards it (no jerk limit).

    The shaping of a config with ``max_jerk = max_yaw_jerk = 0``; `shape_profile_of` is the
    shaping of any config.

    Parameters
    ----------
    prev_ref : sequence of 2 floats
        Previous reference ``(v_ref [m/s], w_ref [rad/s])``.
    target : sequence of 2 floats
        Commanded ``(v [m/s], w [rad/s])``; non-finite values count as 0.
    dt : float
        Time since the previous reference (s), >= 0.
    config : ControllerConfig
        ``max_speed``, ``max_yaw_rate``, ``max_acceleration``, ``max_yaw_acceleration``.

    Returns
    -------
    tuple of float
        New ``(v_ref, w_ref)``: it moves towards the clipped target by at most
        ``max_acceleration dt`` and ``max_yaw_acceleration dt``.

    """
    v_target, w_target = finite_target(tuple(float(value) for value in target))
    return shape(float(prev_ref[0]), float(prev_ref[1]), v_target, w_target,
                 max(0.0, float(dt)), config)


def shape_profile_of(prev: Optional[Profile], target: Sequence[float], dt: float,
                     config: ControllerConfig, approach_time: float = 0.0) -> Profile:
    """
    Shape the reference of one robot as the law does, for any config (validated inputs).

    Parameters
    ----------
    prev : Profile or None
        The previous sample's profile; None: at rest (all zero).
    target : sequence of 2 floats
        Commanded ``(v [m/s], w [rad/s])``; non-finite values count as 0.
    dt : float
        Time since the previous sample (s); negative counts as 0.
    config : ControllerConfig
        Speed, acceleration and jerk limits.
    approach_time : float
        Time constant (s) of the final approach of the speed reference, >= 0; the law uses
        ``config.approach_factor * gains.nmp_time`` (see `shape_profile`).

    Returns
    -------
    Profile
        See `shape_profile`.

    """
    prev = Profile(0.0, 0.0, 0.0, 0.0, 0.0, 0.0) if prev is None else Profile(
        *(float(value) for value in prev))
    v_target, w_target = finite_target(tuple(float(value) for value in target))
    return shape_profile(prev, v_target, w_target, max(0.0, float(dt)), config,
                         max(0.0, float(approach_time)))


def is_stale(stamp: Optional[float], now: float, timeout: float) -> bool:
    """
    Return whether a sample taken at ``stamp`` is too old at time ``now``.

    Parameters
    ----------
    stamp : float or None
        Time of the sample (s); None means never received.
    now : float
        Current time (s), same clock.
    timeout : float
        Largest allowed age (s).

    Returns
    -------
    bool
        True if there is no sample, its age exceeds ``timeout``, or the clock went backwards
        (``now < stamp``, e.g. a simulation restart): a sample from the future is not trusted.

    """
    if stamp is None:
        return True
    age = now - stamp
    return not 0.0 <= age <= timeout


def command_target(last_cmd: Optional[Sequence[float]], last_cmd_time: Optional[float],
                   now: float, timeout: float) -> Tuple[float, float]:
    """
    Return the velocity target to track: the last command while fresh, else zero.

    Parameters
    ----------
    last_cmd : sequence of 2 floats or None
        Last received ``(v [m/s], w [rad/s])``, None if none yet.
    last_cmd_time : float or None
        When it was received (s).
    now : float
        Current time (s).
    timeout : float
        Command timeout (s).

    Returns
    -------
    tuple of float
        ``(v, w)``, or ``(0.0, 0.0)`` when the command is missing, stale (see `is_stale`) or
        not finite.

    """
    if last_cmd is None or is_stale(last_cmd_time, now, timeout):
        return (0.0, 0.0)
    v, w = float(last_cmd[0]), float(last_cmd[1])
    if not (math.isfinite(v) and math.isfinite(w)):
        return (0.0, 0.0)
    return (v, w)


def schedule_command(schedule: Sequence[Tuple[int, float, float]], when: int, v: float,
                     w: float, capacity: int = 1024) -> Tuple[Tuple[int, float, float], ...]:
    """
    Return a new command schedule with ``(when, v, w)`` added, sorted by time.

    Parameters
    ----------
    schedule : sequence of (int, float, float)
        ``(time [ns], v [m/s], w [rad/s])`` entries, sorted by time.
    when : int
        Time (ns) from which the command applies: its stamp, or its arrival time.
    v, w : float
        The command (m/s, rad/s).
    capacity : int
        Most entries kept; the earliest are dropped first.

    Notes
    -----
    Commands stamped ahead of time (``drive --lookahead``) wait in the schedule until a
    sample reaches their stamp, so a scripted run does not depend on when they arrived.

    """
    entry = (int(when), float(v), float(w))
    schedule = tuple(schedule)
    if not schedule or entry[0] >= schedule[-1][0]:
        entries = schedule + (entry,)       # the usual case: the newest command is the latest
    else:
        entries = tuple(sorted(schedule + (entry,), key=_entry_time))
    return entries[-capacity:]


def _entry_time(entry):
    return entry[0]


def select_command(schedule: Sequence[Tuple[int, float, float]], stamp: int):
    """
    Return the command in force at ``stamp`` (ns) and the schedule without older entries.

    Returns
    -------
    active : tuple or None
        The latest ``(time, v, w)`` with ``time <= stamp``, None if there is none.
    remaining : tuple
        ``active`` and every later entry (what can still matter for later samples).

    """
    active_index = None
    for index, entry in enumerate(schedule):
        if entry[0] <= stamp:
            active_index = index
        else:
            break
    if active_index is None:
        return None, tuple(schedule)
    return schedule[active_index], tuple(schedule[active_index:])
