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
The supervisor: everything the controller decides around the law, once for every loop.

At each sensor sample `supervise` computes the time step from the sample stamps, latches a
fall (zero torque until `enable` is called with true), honours enable/disable and stale
sensors, picks the command in force from the schedule of received commands, and runs the
law (`twbmr_ros.core.control.law.law`).  The controller node, the in-process scenario and the
batch of many robots all call it; for N robots (`ARRAY`) the law's memory and the fall latch
are arrays, the clock, the commands and the enable switch are shared.

`ControllerNodeConfig` is the whole configuration of the controller (robot, law settings,
supervision settings) with the gains designed from it.  Every function is pure: it returns a
new `SupervisorState` and never changes its arguments.
"""

from dataclasses import dataclass
import time
from typing import NamedTuple, Optional, Tuple

import numpy as np

from .commands import command_target, schedule_command, select_command
from .config import ControllerConfig
from .estimation import design_filter, EstimatorConfig, EstimatorDesignError
from .law import ControllerState, law
from .laws import LawError, load_law
from .lqr import ControlDesignError, design_lqr, Gains
from ..physics.robot_params import RobotParams
from ..settings import nested, ParameterError, POSITIVE, setting, specs, validate_fields
from ..xp import SCALAR


@dataclass(frozen=True)
class ControllerNodeConfig:
    """
    The configuration of the controller: robot, law settings, supervision, and the gains.

    The gains are designed on construction (`design_lqr`); a robot or weights without a
    stabilising LQR raise a `ParameterError`.  So does a ``law`` that cannot be loaded
    (`twbmr_ros.core.control.laws.load_law`); the one loaded is ``custom_law`` (None: the
    built-in LQR).  ``timings`` says how long the LQR's design and the law's import and
    construction took: ``(('lqr', s), ('law', s))``, wall seconds (the law's 0 for the
    built-in LQR).
    """

    robot: RobotParams = nested(RobotParams, read_only=True)
    """The robot the gains are designed for (read-only: designed once at start-up)."""
    control: ControllerConfig = nested(ControllerConfig)
    """Weights, period and limits of the law."""
    cmd_vel_stamped: bool = setting(False, '', 'subscribe cmd_vel as geometry_msgs/'
                                    'TwistStamped instead of geometry_msgs/Twist',
                                    read_only=True)
    """Whether cmd_vel is stamped (applied from its stamp)."""
    sensor_timeout: float = setting(0.1, 's', 'no imu (or no odom matching it) for this long: '
                                    'zero torque and an error until data returns', POSITIVE)
    """Largest age of the odom sample paired with an imu sample (s, simulation time)."""
    sensor_stall_timeout: float = setting(1.0, 's', 'no imu for this long of wall time '
                                          'while the node clock stands still (a stopped '
                                          'simulator also stops /clock): an error in the log '
                                          'and /diagnostics until data returns; no torque is '
                                          'sent, the frozen robot needs none', POSITIVE)
    """Longest wall-clock gap between imu samples (s)."""
    start_enabled: bool = setting(True, '', 'motors on at start (else wait for ~/enable)',
                                  read_only=True)
    """Whether the motors are on at start."""
    estimation: EstimatorConfig = nested(EstimatorConfig, read_only=True)
    """How pitch, speed and rates are obtained from the sensors."""
    law: str = setting('', '', 'the control law: package.module:attribute of a law object, '
                       'or of a factory called with this configuration that returns one '
                       '(docs: "Learning and your own controller"); empty: the built-in '
                       'LQR', read_only=True)
    """Where the control law is (empty: the built-in LQR); loaded on construction."""

    xp = SCALAR
    """The controller runs on floats (see `BatchControllerConfig` for N robots)."""

    def __post_init__(self):
        validate_fields(self)
        started = time.perf_counter()
        try:
            gains = design_lqr(self.robot, self.control)
        except ControlDesignError as err:
            raise ParameterError(f'no stabilising LQR for these parameters: {err}') from None
        object.__setattr__(self, 'gains', gains)
        designed = time.perf_counter()
        filter_gains = None
        if self.estimation.kind != 'direct':
            noise = self.estimation.noise
            try:
                filter_gains = design_filter(noise, 1.0 / noise.rate, self.robot,
                                             self.estimation)
            except EstimatorDesignError as err:
                raise ParameterError(f'no estimator for these noise figures: {err}') from None
        object.__setattr__(self, 'filter_gains', filter_gains)
        loading = time.perf_counter()
        custom = None
        if self.law:
            try:
                custom = load_law(self.law, self)
            except LawError as err:
                raise ParameterError(str(err)) from None
        object.__setattr__(self, 'custom_law', custom)
        object.__setattr__(self, 'timings', (('lqr', designed - started),
                                             ('law', time.perf_counter() - loading
                                              if custom is not None else 0.0)))


CONTROLLER_NODE_SETTINGS = specs(ControllerNodeConfig)
"""Every parameter of the controller node."""


class BatchControllerConfig(NamedTuple):
    """
    The controllers of N robots as one, for the controller core on arrays (``xp = ARRAY``).

    What `twbmr_ros.core.control.controller` reads of a `ControllerNodeConfig`, with the
    robot, the gains and the estimator's gains stacked (see
    `twbmr_ros.core.loops.batch.stack_controllers`); the other settings are shared.
    """

    robot: object
    """The robots' `twbmr_ros.core.physics.robot_params.RobotArrays`."""
    control: ControllerConfig
    """Limits, period, fall angle and command timeout, the same for all."""
    gains: object
    """The stacked LQR (`twbmr_ros.core.loops.batch.BatchGains`)."""
    filter_gains: object
    """The stacked estimator (`BatchFilterGains`), or None (direct)."""
    estimation: EstimatorConfig
    """The estimator's settings, the same for all."""
    sensor_timeout: float
    """See `ControllerNodeConfig.sensor_timeout`."""
    start_enabled: bool
    """See `ControllerNodeConfig.start_enabled`."""
    cmd_vel_stamped: bool
    """See `ControllerNodeConfig.cmd_vel_stamped`."""
    xp: object
    """The array namespace (`ARRAY`)."""
    law: str = ''
    """The built-in LQR."""
    custom_law: None = None
    """No law object: those run one robot at a time."""


class SupervisorState(NamedTuple):
    """
    What the supervisor carries from one sample to the next; start from `initial_state`.

    For N robots ``law``'s fields, ``fallen`` and ``last_pitch`` are arrays of shape (N,).
    """

    law: ControllerState = ControllerState()
    """Memory of the law (shaped references and their accelerations, integrals)."""
    commands: Tuple[Tuple[int, float, float], ...] = ()
    """Received ``(time [ns], v [m/s], w [rad/s])`` commands, sorted by time."""
    last_stamp_ns: Optional[int] = None
    """Stamp of the last sample the law ran on."""
    fallen: bool = False
    """Latched: the pitch went beyond fall_angle; zero torque until enabled again."""
    enabled: bool = True
    """Motors on."""
    stale: bool = False
    """The sensors stopped (set by the caller's watchdog); cleared by the next sample."""
    last_pitch: float = 0.0
    """Pitch of the last sample (rad), what `enable` checks."""
    last_answer: Optional[tuple] = None
    """``(stamp [ns], torques)`` of the last answered sample: a repeat gets the same answer."""
    restart_at: Optional[int] = None
    """The simulator was reset at this simulation time (ns): start afresh from there."""
    start_enabled: bool = True
    """Whether the motors are on after a (re)start."""
    live_command: Optional[Tuple[int, float]] = None
    """``(time [ns], wall [s])`` of the newest command received without a stamp: the
    schedule's entry it is and when it arrived on the wall clock (see `command_age`)."""


class Decision(NamedTuple):
    """What `supervise` decided besides the torques, for logs and diagnostics."""

    events: Tuple[str, ...] = ()
    """Things that happened at this sample: ``'no_odom'`` (the sample was not paired with
    a recent odom: zero torque), ``'sensors_back'`` (after stale sensors; the law starts
    afresh), ``'fell'`` (the fall latch closed), ``'repeat'`` (a sample answered before:
    the same answer again), ``'time_backwards'`` and ``'reset'`` (the simulation started
    again: so does the controller), ``'starting'`` (the estimator's first sample: zero
    torque)."""
    info: Optional[dict] = None
    """The law's info (None where the law did not run)."""


_COMMANDS = SupervisorState._fields.index('commands')


def initial_state(enabled: bool = True) -> SupervisorState:
    """Return the supervisor at start-up (motors on or off)."""
    return SupervisorState(enabled=enabled, start_enabled=enabled)


_RESTARTED = ControllerState()
"""The law's memory after `restart`: the next sample the law runs on starts it from the
measured state (`_measured_start`)."""


def restart(state: SupervisorState, keep_from: Optional[int] = None) -> SupervisorState:
    """
    Return the supervisor as at start-up: latch open, motors as configured.

    The law's memory starts again from the robot's measured state at the next sample it
    runs on (its speed and yaw rate: a robot still moving goes on as it was).  Commands are
    dropped, except those from ``keep_from`` (ns) on: after a reset the simulation time
    runs on and a command sent after the reset still counts; after time went backwards (a
    new simulation) every command belongs to the old one.
    """
    fresh = initial_state(state.start_enabled)._replace(law=_RESTARTED)
    if keep_from is None:
        return fresh
    live = state.live_command
    return fresh._replace(commands=tuple(c for c in state.commands if c[0] >= keep_from),
                          live_command=live if live is not None and live[0] >= keep_from
                          else None)


def restarts(state: SupervisorState, stamp_ns: int) -> bool:
    """Return whether `supervise` starts afresh at this sample (a reset, or time went back)."""
    last = state.last_stamp_ns
    if last is not None and stamp_ns < last:
        return True
    return (state.restart_at is not None and stamp_ns >= state.restart_at
            and last is not None)


def note_reset(state: SupervisorState, stamp_ns: int) -> SupervisorState:
    """Return the state told that the simulation was reset at ``stamp_ns`` (simulation time)."""
    return state._replace(restart_at=int(stamp_ns))


def sample_dt(period: float, previous_ns: Optional[int], stamp_ns: int) -> float:
    """
    Return the time step of a sample: the design period first, then the stamp difference.

    The difference of the integer-nanosecond stamps is limited to ``[0, 4 period]``.
    """
    if previous_ns is None:
        return period
    return min(max((stamp_ns - previous_ns) * 1e-9, 0.0), 4.0 * period)


def add_command(state: SupervisorState, when_ns: int, v: float, w: float,
                wall_s: Optional[float] = None) -> SupervisorState:
    """
    Return the state with a command ``(v [m/s], w [rad/s])`` in force from ``when_ns``.

    ``wall_s`` (s, any monotonic wall clock) is given for a command that came without a
    stamp (a plain Twist, in force from its arrival ``when_ns``): it then stays fresh while
    either clock says so (`command_age`).
    """
    commands = schedule_command(state.commands, when_ns, v, w)
    state = SupervisorState._make(state[:_COMMANDS] + (commands,) + state[_COMMANDS + 1:])
    if wall_s is None:
        return state
    return state._replace(live_command=(int(when_ns), float(wall_s)))


def command_age(state: SupervisorState, active: tuple, stamp_ns: int,
                wall_s: Optional[float]) -> float:
    """
    Return the age (s) that ``cmd_vel_timeout`` is checked against for the command in force.

    A stamped command (and every command of the in-process loops) ages on simulation time:
    the sample's stamp minus the command's.  A command without a stamp comes from a sender
    on the wall clock (teleop, ``ros2 topic pub -r``): it ages by the smaller of its age on
    the node clock (simulation time) and its age on the wall clock (``wall_s`` minus its
    arrival), so it goes stale once no fresh one came for ``cmd_vel_timeout`` on both.  A
    simulator running faster than real time does not make a steady sender's commands stale
    between two messages, a paused or slow one does not either, and a sender that stopped
    is noticed within ``cmd_vel_timeout`` of simulation time and of wall time.
    """
    age = stamp_ns * 1e-9 - active[0] * 1e-9
    live = state.live_command
    if wall_s is None or live is None or live[0] != active[0]:
        return age
    return min(age, max(wall_s - live[1], 0.0))


def mark_stale(state: SupervisorState) -> SupervisorState:
    """Return the state with the sensors flagged stale (the caller publishes zero torque)."""
    return state._replace(stale=True)


def enable(state: SupervisorState, on: bool,
           config: ControllerConfig) -> Tuple[SupervisorState, bool, str]:
    """
    Switch the motors on or off; return ``(state, accepted, message)``.

    Switching on is refused while the last pitch is beyond ``fall_angle`` (the robot may also
    have fallen while disabled); it opens the fall latch and starts the law afresh.  On
    while on (and not fallen) changes nothing: the law keeps its references and integrals.
    """
    if not on:
        return state._replace(enabled=False, last_answer=None), True, 'disabled: zero torque'
    if state.enabled and not np.any(state.fallen):
        return state, True, 'already enabled: balancing (nothing changed)'
    if abs(state.last_pitch) > config.fall_angle:
        return state, False, (f'not enabled: pitch {state.last_pitch:+.3f} rad is beyond '
                              f'fall_angle {config.fall_angle} rad; stand the robot up first')
    return (state._replace(fallen=False, enabled=True, law=ControllerState(), last_answer=None),
            True, 'enabled: balancing')


_CUSTOM_RUNNING = ControllerState()
"""The supervisor's law memory while a `Law` object runs (its memory is its own)."""
_CUSTOM_FAILED = ControllerState()
"""The same after the law failed at the previous sample."""


def _run_custom(custom, config: ControllerConfig, law_state, measurement, target,
                stamp_ns: int):
    """Run a `Law` object on one sample; return the memory marker, torques, info, events."""
    failed = law_state is _CUSTOM_FAILED
    try:
        if law_state is not _CUSTOM_RUNNING:
            custom.reset()        # a start, a fall, a reset, an enable, or after an error
        observation = (float(measurement[0]), float(measurement[1]), float(measurement[2]),
                       float(measurement[3]), float(target[0]), float(target[1]))
        answer = custom(observation)
        values = np.asarray(answer, dtype=float)
        if values.shape != (2,):
            raise ValueError(f'returned {answer!r}: not (T_L, T_R) (shape {values.shape})')
        if not np.all(np.isfinite(values)):
            raise ValueError(f'returned {answer!r}: not finite')
    except Exception as err:     # noqa: B902 - a foreign law's error is reported, not raised
        text = f'{type(err).__name__}: {err}' if not isinstance(err, ValueError) else str(err)
        info = {'law_error': text, 'stamp_ns': stamp_ns}
        return _CUSTOM_FAILED, (0.0, 0.0), info, ('law_error',)
    limit = config.max_wheel_torque
    torques = (SCALAR.clip(float(values[0]), limit), SCALAR.clip(float(values[1]), limit))
    return _CUSTOM_RUNNING, torques, {'saturated': (abs(values[0]) > limit,
                                                    abs(values[1]) > limit)}, \
        (('law_back',) if failed else ())


def _fresh(xp, like) -> ControllerState:
    zero = xp.full(0.0, like)
    return ControllerState(zero, zero, zero, zero, xp.full(False, like), zero, zero)


def _measured_start(xp, config: ControllerConfig, measurement) -> ControllerState:
    """
    Return the law's memory started from the measured state, after a restart.

    The shaped references are the measured speed and yaw rate (within the limits), their
    accelerations and the integrals zero: a robot driving on when the simulation is reset
    (time back to 0, or placed with its speed) goes on as it was, a robot at rest starts
    from rest.
    """
    pitch, velocity, _, yaw_rate = measurement
    zero = xp.full(0.0, pitch)
    finite = xp.isfinite(velocity) & xp.isfinite(yaw_rate)
    v_ref = xp.where(finite, xp.clip(velocity, config.max_speed), zero)
    w_ref = xp.where(finite, xp.clip(yaw_rate, config.max_yaw_rate), zero)
    return ControllerState(v_ref + zero, w_ref + zero, zero, zero, xp.full(False, pitch), zero,
                           zero)


def supervise(gains: Gains, config: ControllerConfig, state: SupervisorState, stamp_ns: int,
              measurement, sensors_ok: bool = True, xp=SCALAR,
              wall_s: Optional[float] = None,
              custom=None, starting: bool = False,
              fall_check=None) -> Tuple[SupervisorState, tuple, Decision]:
    """
    Answer one sensor sample: the torques to apply from it, and the new supervisor state.

    Parameters
    ----------
    gains : Gains or BatchGains
        The designed LQR (stacked for N robots).
    config : ControllerConfig
        Limits, period, fall angle and command timeout.
    state : SupervisorState
        From the previous sample (or `initial_state`).
    stamp_ns : int
        The sample's stamp (ns, simulation time).
    measurement : sequence of 4
        ``(pitch [rad], velocity [m/s], pitch_rate [rad/s], yaw_rate [rad/s])``, floats or
        arrays (N,).
    sensors_ok : bool
        False when the sample could not be paired with a recent odom sample: zero torque,
        nothing else changes.
    xp : ScalarMath or ArrayMath
        See `twbmr_ros.core.xp`.
    wall_s : float, optional
        The wall clock (s, monotonic) at this sample, for the age of a command received
        without a stamp (`command_age`); None: simulation time only.
    custom : Law, optional
        A control law object (`twbmr_ros.core.control.laws`) run instead of the built-in
        LQR, for one robot: called with ``measurement + target`` and reset wherever the
        built-in law starts afresh.  A call that raises or returns anything but two finite
        numbers gives zero torque and the event ``'law_error'`` (the info's
        ``'law_error'`` says what); the next sample resets the law and calls it again
        (``'law_back'`` once it answers).  Its torques are clipped to ``max_wheel_torque``.
    starting : bool
        The measurement is not one yet (the estimator's first sample after a start, whose
        encoder rate has nothing before it): zero torque and the event ``'starting'``; the
        law runs from the next sample (after a restart, from the state it measures).
    fall_check : float or ndarray, optional
        A second pitch (rad) that must be beyond ``fall_angle`` too for the fall latch to
        close: the gyro's while the estimator starts up
        (`twbmr_ros.core.control.estimation.fall_check_pitch`).  None: the measured pitch
        alone.  (The law gives zero torque at any sample whose pitch is beyond it.)

    Returns
    -------
    state : SupervisorState
    torques : tuple
        ``(T_L, T_R)`` (N m).
    decision : Decision

    """
    pitch = measurement[0]
    zero = xp.full(0.0, pitch)
    events = ()
    last = state.last_stamp_ns
    if last is not None and stamp_ns == last and state.last_answer is not None:
        return state, state.last_answer[1], Decision(('repeat',))
    if last is not None and stamp_ns < last:
        state, events = restart(state), ('time_backwards',)
    if state.restart_at is not None and stamp_ns >= state.restart_at:
        if state.last_stamp_ns is None:
            state = state._replace(restart_at=None)      # nothing ran before the reset
        else:
            state, events = restart(state, state.restart_at), events + ('reset',)
    if not sensors_ok:
        return state._replace(last_pitch=pitch), (zero, zero), Decision(events + ('no_odom',))
    if starting:
        return state._replace(last_pitch=pitch), (zero, zero), Decision(events + ('starting',))
    law_state = state.law
    if law_state is _RESTARTED:
        law_state = _measured_start(xp, config, measurement)
    if state.stale:
        law_state = _fresh(xp, pitch)
        events += ('sensors_back',)
    dt = sample_dt(config.period, state.last_stamp_ns, stamp_ns)
    newly = xp.absolute(pitch) > config.fall_angle
    if fall_check is not None:
        newly = newly & (xp.absolute(fall_check) > config.fall_angle)
    fallen = state.fallen | newly
    if xp.any_of(newly & xp.not_(state.fallen)):
        events += ('fell',)
    commands, info = state.commands, None
    if not state.enabled or xp.all_of(fallen):
        law_state, torques = _fresh(xp, pitch), (zero, zero)
    else:
        active, commands = select_command(commands, stamp_ns)
        target = (0.0, 0.0) if active is None else command_target(
            active[1:], 0.0, command_age(state, active, stamp_ns, wall_s),
            config.command_timeout)
        if custom is None:
            law_state, torques, info = law(gains, config, law_state, measurement, target, dt,
                                           xp)
        else:
            law_state, torques, info, failure = _run_custom(custom, config, law_state,
                                                            measurement, target, stamp_ns)
            events += failure
        if xp.any_of(fallen):
            fresh = _fresh(xp, pitch)
            law_state = ControllerState(*(xp.where(fallen, a, b)
                                          for a, b in zip(fresh, law_state)))
            torques = (xp.where(fallen, 0.0, torques[0]), xp.where(fallen, 0.0, torques[1]))
    # One new state per sample, built from its fields in order (law, commands, last_stamp_ns,
    # fallen, enabled, stale, last_pitch, last_answer, restart_at, start_enabled,
    # live_command): replacing fields one call at a time cost as much as the rest of the
    # supervisor.
    state = SupervisorState(law_state, commands, stamp_ns, fallen, state.enabled, False, pitch,
                            (stamp_ns, torques), state.restart_at, state.start_enabled,
                            state.live_command)
    return state, torques, Decision(events, info)
