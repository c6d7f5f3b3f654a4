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
The wheel drives: a brushed DC motor with a gearhead on each wheel, as pure functions.

Each motor sits on the body and turns its wheel through a gearhead of ratio G, so the motor
turns at ``G omega_rel`` with ``omega_rel = gamma' - theta'`` the wheel's rate relative to the
body (`relative_wheel_rates`).  Its current i is what the supply allows,
``(-V - k_e G omega_rel) / R <= i <= (V - k_e G omega_rel) / R``, and what the drive allows,
``|i| <= I_max``; the torque at the wheel is ``eta G k_t i``.  That gives the torque-speed
envelope of `envelope`: the stall torque ``eta G k_t min(I_max, V / R)`` at rest, falling
linearly (once the supply, not the drive, limits the current) to zero at the no-load speed
``V / (k_e G)``.

What reaches the wheel (`drive`): the command (clipped to ``max_wheel_torque`` by the
caller) limited to the envelope at the present speed, then a first-order lag (the current
loop; exact discretisation ``y <- a y + (1 - a) u``, ``a = exp(-dt / time_constant)``), then
a delay of ``delay_steps`` whole physics steps.  With ``motor_enabled`` false `drive` is the
identity, so the simulation can call it always.

The arithmetic is written once against an ``xp`` namespace (`twbmr_ros.core.xp`): floats
for one robot, arrays of shape (N,) for N robots, bit for bit alike.  In the N-robot case the
`MotorConfig` is shared by all robots (as `StepLimits` is); `envelope` and `limit` also take a
configuration whose numeric fields are arrays of shape (N,).
"""

from dataclasses import dataclass
import math
from typing import NamedTuple, Tuple

from ..settings import (between, InconsistentParametersError, NON_NEGATIVE, POSITIVE,
                        setting, specs, validate_fields)
from ..xp import SCALAR


@dataclass(frozen=True)
class MotorConfig:
    """
    The DC motor, gearhead and drive of each wheel (SI units).

    The defaults are a maxon RE 50 (200 W, graphite brushes, 24 V winding, order number
    370354) with a maxon GP 52 C planetary gearhead of nominal ratio 26:1 and a maxon ESCON
    70/10 servo controller (30 A peak), figures of the maxon catalogue data sheets.  With
    r = 0.2 m wheels this gives 24.9 N m stall torque and 4.8 m/s no-load speed per wheel.
    """

    enabled: bool = setting(False, '', 'model the DC motors: torque-speed envelope, current '
                            'lag and command delay (false: the commanded torque reaches the '
                            'wheel)', name='motor_enabled', per_robot=True)
    """Whether the motor model is on (False: the command reaches the wheel unchanged)."""

    torque_constant: float = setting(0.0385, 'N m/A', 'torque constant k_t of the motor',
                                     POSITIVE, name='motor_torque_constant', per_robot=True)
    """Torque constant k_t (N m/A); RE 50 370354 data sheet: 38.5 mNm/A."""

    back_emf_constant: float = setting(0.0385, 'V s/rad', 'back-EMF constant k_e of the motor '
                                       '(equal to k_t in SI units)', POSITIVE,
                                       name='motor_back_emf_constant', per_robot=True)
    """Back-EMF constant k_e (V s/rad); data sheet speed constant 248 rpm/V = 1/0.0385."""

    resistance: float = setting(0.103, 'ohm', 'terminal resistance R of the motor', POSITIVE,
                                name='motor_resistance', per_robot=True)
    """Terminal resistance R (ohm); RE 50 370354 data sheet: 0.103 ohm (stall current 232 A)."""

    gear_ratio: float = setting(26.0, '', 'gear ratio G: motor turns per wheel turn', POSITIVE,
                                name='motor_gear_ratio', per_robot=True)
    """Gear ratio G (motor turns per wheel turn); maxon GP 52 C, 2 stages, nominal 26:1."""

    efficiency: float = setting(0.83, '', 'efficiency eta of the gearhead: wheel torque = eta '
                                'G k_t i', between(0.0, 1.0, '> 0 and <= 1', low_open=True),
                                name='motor_efficiency', per_robot=True)
    """Gearhead efficiency eta in (0, 1]; GP 52 C data sheet, 2 stages: max. 83 %."""

    supply_voltage: float = setting(24.0, 'V', 'supply voltage V of the drive', POSITIVE,
                                    name='motor_supply_voltage', per_robot=True)
    """Supply voltage V (V); the RE 50 370354 nominal voltage, 24 V."""

    current_limit: float = setting(30.0, 'A', 'current limit I_max of the drive', POSITIVE,
                                   name='motor_current_limit', per_robot=True)
    """Current limit I_max (A); maxon ESCON 70/10 peak output current, 30 A (10 A continuous)."""

    time_constant: float = setting(0.0007, 's', 'first-order lag of the motor torque (0: '
                                   'none)', NON_NEGATIVE, name='motor_time_constant',
                                   per_robot=True)
    """Torque lag (s); RE 50 electrical time constant L/R = 0.072 mH / 0.103 ohm = 0.7 ms."""

    delay_steps: int = setting(0, 'physics steps', 'delay of the torque command in whole '
                               'physics steps (0: none)', NON_NEGATIVE, read_only=True,
                               name='motor_delay_steps', per_robot=True)
    """Command delay in whole physics steps (0 = none)."""

    def __post_init__(self):
        validate_fields(self)

    @property
    def stall_torque(self) -> float:
        """Return the torque at the wheel at rest, ``eta G k_t min(I_max, V / R)`` (N m)."""
        current = min(self.current_limit, self.supply_voltage / self.resistance)
        return self.efficiency * self.gear_ratio * self.torque_constant * current

    @property
    def no_load_speed(self) -> float:
        """Return the wheel speed relative to the body at zero torque, V / (k_e G) (rad/s)."""
        return self.supply_voltage / (self.back_emf_constant * self.gear_ratio)


MOTOR_SETTINGS = specs(MotorConfig)
"""The ``motor_*`` parameters of one robot."""


def check_motor_delay(config: MotorConfig, physics_rate: float, longest: float = 1.0) -> None:
    """
    Refuse a command delay longer than ``longest`` seconds at ``physics_rate``.

    Raises
    ------
    InconsistentParametersError
        Naming ``motor_delay_steps``.

    """
    if config.delay_steps > longest * physics_rate:
        raise InconsistentParametersError(
            f'motor_delay_steps ({config.delay_steps}) must not exceed {longest:g} s, '
            f'{longest * physics_rate:g} steps at physics_rate {physics_rate:g} Hz')


def relative_wheel_rates(params, state):
    """
    Return the wheel rates relative to the body, ``gamma' - theta'`` (rad/s), left and right.

    Parameters
    ----------
    params : RobotParams
        The robot (``wheel_radius``, ``wheel_distance``).
    state : State or sequence of 8
        The state (floats, or rows of shape (N,) for N robots sharing ``params``).

    Returns
    -------
    tuple
        ``(omega_L, omega_R)``: the rates of eq. (6) (relative to the chassis {C}) minus the
        pitch rate, because the motors turn with the body.

    """
    v, p, w = state[5], state[6], state[7]
    r, half_d = params.wheel_radius, 0.5 * params.wheel_distance
    return ((v - half_d * w) / r - p, (v + half_d * w) / r - p)


def _smaller(xp, a, b):
    return xp.where(b < a, b, a)


def _larger(xp, a, b):
    return xp.where(b > a, b, a)


def envelope(config: MotorConfig, omega_rel, xp=SCALAR):
    """
    Return the torques the motor can apply at the wheel at a speed (N m).

    Parameters
    ----------
    config : MotorConfig
        The motor (its numeric fields floats, or arrays of shape (N,)).
    omega_rel : float or ndarray, shape (N,)
        The wheel's rate relative to the body (rad/s); the motor turns at G times it.
    xp : ScalarMath or ArrayMath
        `SCALAR` or `ARRAY`.

    Returns
    -------
    tuple
        ``(tau_min, tau_max)`` (N m), ``tau_min <= tau_max``: ``eta G k_t i`` for the current
        limits ``min(I_max, (V - k_e G omega_rel) / R)`` and
        ``max(-I_max, (-V - k_e G omega_rel) / R)``.  Beyond the speed at which the supply
        cannot keep the current within ``+-I_max`` the envelope shrinks to the one current
        the supply reaches nearest to that range.  ``envelope(-w) == (-tau_max, -tau_min)``
        of ``envelope(w)``, exactly.

    """
    g = config.gear_ratio
    emf = (config.back_emf_constant * g) * omega_rel          # back EMF (V)
    voltage, resistance = config.supply_voltage, config.resistance
    current_max = config.current_limit
    upper = (voltage - emf) / resistance                     # supply limits of the current (A)
    lower = (-voltage - emf) / resistance
    high = _larger(xp, _smaller(xp, current_max, upper), lower)
    low = _smaller(xp, _larger(xp, -current_max, lower), upper)
    gain = config.efficiency * g * config.torque_constant      # N m at the wheel per A
    return gain * low, gain * high


def limit(config: MotorConfig, commanded, omega_rel, xp=SCALAR):
    """
    Return a commanded wheel torque limited to the envelope, and whether it was.

    Parameters
    ----------
    config : MotorConfig
        The motor.
    commanded : float or ndarray, shape (N,)
        Torque asked for (N m).
    omega_rel : float or ndarray, shape (N,)
        The wheel's rate relative to the body (rad/s).
    xp : ScalarMath or ArrayMath
        `SCALAR` or `ARRAY`.

    Returns
    -------
    tuple
        ``(torque [N m], saturated [bool])``: the command clipped to ``envelope``, and
        whether it lay outside.

    """
    low, high = envelope(config, omega_rel, xp)
    torque = _smaller(xp, _larger(xp, commanded, low), high)
    return torque, (commanded > high) | (commanded < low)


class MotorState(NamedTuple):
    """What the two motors carry from one physics step to the next."""

    lag: Tuple[float, float] = (0.0, 0.0)
    """The output of each motor's torque lag, ``(left, right)`` (N m)."""
    line: Tuple[Tuple[float, float], ...] = ()
    """The delay line: the ``delay_steps`` last lag outputs, oldest first."""


def initial_motor_state(config: MotorConfig, xp=SCALAR, like=0.0) -> MotorState:
    """
    Return the motors at rest: zero torque in the lag and along the delay line.

    ``like`` (an array of shape (N,) with `ARRAY`) gives the zeros their shape.
    """
    zero = xp.full(0.0, like)
    return MotorState(lag=(zero, zero), line=((zero, zero),) * config.delay_steps)


def lag_factor(config: MotorConfig, dt: float) -> float:
    """Return ``a = exp(-dt / time_constant)`` of the torque lag (0 without a lag)."""
    if config.time_constant == 0.0:
        return 0.0
    return math.exp(-dt / config.time_constant)


def drive(config: MotorConfig, state: MotorState, commanded, omega_rel, dt: float,
          xp=SCALAR):
    """
    One physics step of the two motors: the torques that reach the wheels.

    Parameters
    ----------
    config : MotorConfig
        The motor (shared by all robots with `ARRAY`).
    state : MotorState
        The motors before the step (`initial_motor_state` at the start).
    commanded : tuple
        ``(left, right)`` commanded torques (N m), floats or arrays of shape (N,), already
        clipped to ``max_wheel_torque``.
    omega_rel : tuple
        ``(left, right)`` wheel rates relative to the body at the start of the step (rad/s),
        see `relative_wheel_rates`.
    dt : float
        The physics step (s).
    xp : ScalarMath or ArrayMath
        `SCALAR` or `ARRAY`.

    Returns
    -------
    tuple
        ``(new_state, applied, saturated)``: the `MotorState` after the step, the
        ``(left, right)`` torques at the wheels over the step (N m) and ``(left, right)``
        whether the command lay outside the envelope at the present speed.  The command is
        limited, then lagged (the applied torque is the lag's output at the end of the step,
        so a unit step gives ``1 - exp(-(k + 1) dt / time_constant)`` over step k), then
        delayed by ``delay_steps`` steps.  With ``enabled`` false: ``state`` and
        ``commanded`` unchanged and no saturation.

    """
    if not config.enabled:
        off = xp.full(False, commanded[0])
        return state, commanded, (off, off)
    left, left_saturated = limit(config, commanded[0], omega_rel[0], xp)
    right, right_saturated = limit(config, commanded[1], omega_rel[1], xp)
    a = lag_factor(config, dt)
    if a != 0.0:
        b = 1.0 - a
        left = a * state.lag[0] + b * left
        right = a * state.lag[1] + b * right
    queue = state.line + ((left, right),)
    return (MotorState(lag=(left, right), line=queue[1:]), queue[0],
            (left_saturated, right_saturated))
