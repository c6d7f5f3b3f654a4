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
The controller's decisions around the law, as pure functions: the one home of all of them.

The supervisor part runs once for every loop.  At each sensor sample `supervise` computes the
time step from the sample stamps, latches a fall (zero torque until `enable` is called with
true), honours enable/disable and stale sensors, picks the command in force from the schedule
of received commands, and runs the law (`twbmr_ros.core.controller.law.law`).  The controller
node, the in-process scenario and the batch of many robots all call it; for N robots (`ARRAY`)
the law's memory and the fall latch are arrays, the clock, the commands and the enable switch
are shared.

`ControllerNodeConfig` is the whole configuration of the controller (robot, law settings,
supervision settings), plain data; `build_controller` designs the gains and loads the law from
it, the `Controller` the functions below run.

Around `supervise`, the node's part decides what the ``controller`` node does with what it
receives.  The node decodes its messages into the sample types (`ImuSample`,
`OdometrySample`, `WheelRatesSample`), passes them in with the clocks it has (the node clock
and, for what only wall time can tell, the wall clock), and publishes what comes back:
`Output` holds the answers (a ``wheel_torques`` per answered imu sample, stamped with it) and
the log lines.  This part owns:

* the cmd_vel window: a stamped command from far off the node clock is refused;
* the pairing of each imu sample with the odom (or, for the estimator, the joint_states)
  sample of the same stamp, or the newest one when none of that stamp is due;
* the estimator's life cycle (it starts at the controller's first sample; a fresh start on a
  reset or when time goes backwards, from the sample after the first, whose encoder rate has
  nothing before it: that one gets zero torque), and its start-up pitch not trusted alone
  for a fall (`fall_check_pitch`);
* the watchdog: stale sensors on the node clock (zero torque), a stall on the wall clock.

The in-process closed loop (`twbmr_ros.core.simulator.closed_loop`) feeds it what the engine
measured, without a wall clock, so that it decides what the node decides; for N robots at once
(the `Controller` of `twbmr_ros.core.simulator.batch.stack_controllers`, ``xp = ARRAY``) the
samples' values are arrays of shape (N,), their stamps shared.  Every function is pure: it
returns a new `SupervisorState` or `ControllerNodeState` and never changes its arguments.
"""

from dataclasses import dataclass
import time
from typing import NamedTuple, Optional, Tuple

import numpy as np

from .commands import command_target, schedule_command, select_command
from .config import ControllerConfig
from .estimation import (design_filter, estimate, EstimatorConfig, EstimatorDesignError,
                         fall_check_pitch, initial_estimator_state, slip_threshold)
from .law import ControllerState, law
from .law_protocol import LawError, load_law
from .lqr import ControlDesignError, design_lqr, Gains
from .samples import ImuSample, OdometrySample, WheelRatesSample
from .traction import torque_limit, TractionState
from ..physics.ideal_sensors import measurement_from_imu
from ..physics.robot import RobotParams
from ..settings import nested, ParameterError, POSITIVE, setting, specs, validate_fields
from ..xp import SCALAR


@dataclass(frozen=True)
class ControllerNodeConfig:
    """
    The configuration of the controller: robot, law settings and supervision; plain data.

    Construction only validates the settings.  What is designed and loaded from them (the
    gains, the estimator's gains, the law) is built by `build_controller`, which gives the
    `Controller` the controller core runs.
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
    """Where the control law is (empty: the built-in LQR); loaded by `build_controller`."""

    def __post_init__(self):
        validate_fields(self)


CONTROLLER_NODE_SETTINGS = specs(ControllerNodeConfig)
"""Every parameter of the controller node."""


class Controller(NamedTuple):
    """
    A controller ready to run: its settings and what is designed and loaded from them.

    `build_controller` makes one of a `ControllerNodeConfig` (on floats, ``xp = SCALAR``);
    `twbmr_ros.core.simulator.batch.stack_controllers` makes the controllers of N robots one
    (``xp = ARRAY``: the robot, the gains and the estimator's gains stacked, the other
    settings shared).  The settings are those of `ControllerNodeConfig` by the same names.
    """

    robot: object
    """The robot the gains are designed for (`RobotParams`; N robots: `RobotArrays`)."""
    control: ControllerConfig
    """Weights, period and limits of the law."""
    estimation: EstimatorConfig
    """How pitch, speed and rates are obtained from the sensors."""
    sensor_timeout: float
    """See `ControllerNodeConfig.sensor_timeout`."""
    sensor_stall_timeout: float
    """See `ControllerNodeConfig.sensor_stall_timeout`."""
    start_enabled: bool
    """See `ControllerNodeConfig.start_enabled`."""
    cmd_vel_stamped: bool
    """See `ControllerNodeConfig.cmd_vel_stamped`."""
    law: str
    """See `ControllerNodeConfig.law` (empty: the built-in LQR)."""
    gains: object
    """The LQR (`Gains`; N robots: `twbmr_ros.core.simulator.batch.BatchGains`)."""
    filter_gains: object
    """The estimator (`FilterGains`; N robots: `BatchFilterGains`), or None (direct)."""
    custom_law: object = None
    """The law object ``law`` names, loaded; None: the built-in LQR (always for N robots)."""
    timings: Tuple[Tuple[str, float], ...] = (('lqr', 0.0), ('law', 0.0))
    """How long the LQR's design and the law's import and construction took (wall s)."""
    xp: object = SCALAR
    """The math namespace: floats (`SCALAR`) or arrays of N robots (`ARRAY`)."""


SETTINGS = ('robot', 'control', 'estimation', 'sensor_timeout', 'sensor_stall_timeout',
            'start_enabled', 'cmd_vel_stamped', 'law')
"""The fields of a `Controller` that are the settings of its `ControllerNodeConfig`."""


def build_controller(config: ControllerNodeConfig) -> Controller:
    """
    Design the gains and the estimator of a configuration, and load its law.

    Parameters
    ----------
    config : ControllerNodeConfig
        The settings; its ``law`` (when not empty) is imported and, if it names a factory,
        called with ``config``
        (`twbmr_ros.core.controller.law_protocol.load_law`).

    Returns
    -------
    Controller
        On floats, with the time the design and the law took (``timings``).

    Raises
    ------
    ParameterError
        The robot and weights have no stabilising LQR (`design_lqr`), the noise figures no
        estimator, or the law cannot be loaded.

    """
    if config.control.traction_control and config.estimation.estimator == 'direct':
        raise ParameterError('traction_control needs the wheel encoders against the IMU, '
                             "and estimator is direct (odom's twist): set estimator: filter "
                             '(or auto with an imu without orientation), or traction_control: '
                             'false')
    started = time.perf_counter()
    try:
        gains = design_lqr(config.robot, config.control)
    except ControlDesignError as err:
        raise ParameterError(f'no stabilising LQR for these parameters: {err}') from None
    designed = time.perf_counter()
    filter_gains = None
    if config.estimation.estimator != 'direct':
        noise = config.estimation.noise
        try:
            filter_gains = design_filter(noise, 1.0 / noise.rate, config.robot,
                                         config.estimation)
        except EstimatorDesignError as err:
            raise ParameterError(f'no estimator for these noise figures: {err}') from None
    loading = time.perf_counter()
    custom = None
    if config.law:
        try:
            custom = load_law(config.law, config)
        except LawError as err:
            raise ParameterError(str(err)) from None
    timings = (('lqr', designed - started),
               ('law', time.perf_counter() - loading if custom is not None else 0.0))
    return Controller(**{name: getattr(config, name) for name in SETTINGS}, gains=gains,
                      filter_gains=filter_gains, custom_law=custom, timings=timings)


def with_settings(controller: Controller, config: ControllerNodeConfig) -> Controller:
    """
    Return ``controller`` with the settings of ``config``, keeping what was built.

    For a run-time change of parameters: the settings that shape the gains, the estimator
    and the law are read-only, so ``config`` has the controller's own.
    """
    return controller._replace(**{name: getattr(config, name) for name in SETTINGS})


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
    return ControllerState(zero, zero, zero, zero, xp.full(False, like), zero, zero, zero)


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
                           zero, zero)


def supervise(gains: Gains, config: ControllerConfig, state: SupervisorState, stamp_ns: int,
              measurement, sensors_ok: bool = True, xp=SCALAR,
              wall_s: Optional[float] = None,
              custom=None, starting: bool = False,
              fall_check=None, torque_limit=None) -> Tuple[SupervisorState, tuple, Decision]:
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
        A control law object (`twbmr_ros.core.controller.law_protocol`) run instead of the built-in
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
        (`twbmr_ros.core.controller.estimation.fall_check_pitch`).  None: the measured pitch
        alone.  (The law gives zero torque at any sample whose pitch is beyond it.)
    torque_limit : float or ndarray, optional
        Traction control's limit of the torques at this sample (N m,
        `twbmr_ros.core.controller.traction.torque_limit`); None: ``max_wheel_torque``.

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
    dt = sample_dt(config.sample_period, state.last_stamp_ns, stamp_ns)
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
            config.cmd_vel_timeout)
        if custom is None:
            law_state, torques, info = law(gains, config, law_state, measurement, target, dt,
                                           xp, torque_limit)
        else:
            law_state, torques, info, failure = _run_custom(custom, config, law_state,
                                                            measurement, target, stamp_ns)
            events += failure
            if torque_limit is not None:
                torques = (xp.clip(torques[0], torque_limit), xp.clip(torques[1], torque_limit))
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


PAIRING_WAIT = 0.5
"""s of wall time an imu sample waits for a companion whose period is not known yet (at
start-up: until two of its stamps came).  In real time the next imu sample ends the wait
sooner; in lockstep the simulator's resend of the same sample does (after 0.25 s of wall
time), so that however loaded the machine is, the answer does not depend on the wait."""
SCHEDULE_HORIZON = 60.0
"""s: a stamped cmd_vel may be sent this far ahead of its time."""
OWN_STALL = (0.5, 0.25)
"""(share of ``sensor_stall_timeout``, s at least): a gap this long between two looks of
the watchdog (which looks every 50 ms) is the controller's own stall, not its sensors'
(`watchdog`)."""
ZERO = (0.0, 0.0)


class ControllerNodeState(NamedTuple):
    """Everything the controller carries from one message to the next."""

    supervisor: SupervisorState
    """The supervisor (the law, the commands, the latch)."""
    pending_imu: Optional[ImuSample] = None
    """An imu sample waiting for its companion (odom, or joint_states)."""
    pending_until: Optional[float] = None
    """Wall time (s) until which it waits for one of unknown period (None: no wall clock)."""
    odom: Optional[OdometrySample] = None
    """The newest odom sample."""
    odom_period: int = 0
    """ns between its last two stamps (0: not known yet)."""
    wheels: Optional[WheelRatesSample] = None
    """The newest joint_states sample."""
    wheels_period: int = 0
    """ns between its last two stamps."""
    wants_wheels: bool = False
    """The estimator needs joint_states (the node subscribes to it)."""
    estimator: object = None
    """The estimator's state (None: not started; it starts at the controller's first sample,
    and after a restart at the sample after the first, whose encoder rate is no measurement
    yet)."""
    estimated_ns: Optional[int] = None
    """Stamp of the last sample the estimator took (while it is None: of that first one)."""
    odom_missing: bool = False
    """An imu was answered without its odom (and logged)."""
    paused: bool = False
    """The simulator says it is paused."""
    last_sample_wall: Optional[float] = None
    """Wall time (s) of the last answered sample."""
    stalled: bool = False
    """No sample for sensor_stall_timeout of wall time."""
    watchdog_wall: Optional[float] = None
    """Wall time (s) of the watchdog's previous look (`watchdog`)."""
    resumed_wall: Optional[float] = None
    """Wall time (s) at which the controller last came back from a stall of its own."""
    traction: Optional[TractionState] = None
    """Traction control's state (`twbmr_ros.core.controller.traction`); None: off."""


class Output(NamedTuple):
    """What to publish and to log after a message."""

    answers: Tuple[Tuple[int, Tuple[float, float]], ...] = ()
    """``(stamp [ns], (T_L, T_R))``: one wheel_torques per answered sample."""
    logs: Tuple[Tuple[str, str, str], ...] = ()
    """``(level, key, text)``: level 'info', 'warning' or 'error'; the node throttles lines
    of the same key."""
    infos: Tuple[dict, ...] = ()
    """The law's info of each answer that ran the law (for the compute time)."""


NOTHING = Output()


def initial_controller(config: Controller) -> ControllerNodeState:
    """Return the controller at start-up."""
    return ControllerNodeState(supervisor=initial_state(config.start_enabled),
                               wants_wheels=config.estimation.estimator == 'filter',
                               traction=TractionState() if config.control.traction_control
                               else None)


def start_up_lines(config: Controller) -> Tuple[str, ...]:
    """
    Return what the node says at start-up: its LQR design and its law.

    Each with the time it took (``config.timings``): a law's import and construction apart
    from the design.
    """
    took = {part: f'{1e3 * seconds:.1f} ms' for part, seconds in config.timings}
    lines = (f'LQR designed in {took["lqr"]} for a '
             f'{config.control.sample_period * 1e3:g} ms sample period; largest closed-loop '
             f'|eigenvalue| {max(abs(config.gains.closed_loop_eigenvalues)):.4f}',)
    if config.custom_law is not None:
        lines += (f'law {config.law!r} loaded (imported and constructed) in {took["law"]}: '
                  f'{type(config.custom_law).__name__} every '
                  f'{config.custom_law.period:g} s, inside the supervisor (fall latch, enable, '
                  'stale sensors, torque limit)',)
    if config.control.traction_control:
        noise = config.estimation.noise
        threshold = slip_threshold(noise, 1.0 / noise.rate, config.robot)
        lines += ('traction_control on: wheel slip detected from the encoders against the IMU '
                  f'(beyond {threshold:.3f} m/s)'
                  + (' on the imu samples the estimator takes (estimator auto: those without '
                     "an orientation; with one the speed is odom's and no slip is detected)"
                     if config.estimation.estimator == 'auto' else ''),)
    return lines


def _merge(first: Output, second: Output) -> Output:
    return Output(first.answers + second.answers, first.logs + second.logs,
                  first.infos + second.infos)


def receive_command(config: Controller, state: ControllerNodeState,
                    stamp_ns: Optional[int], v: float, w: float, now_ns: int,
                    wall: Optional[float] = None) -> Tuple[ControllerNodeState, Output]:
    """
    Take a cmd_vel ``(v [m/s], w [rad/s])``.

    Without a stamp (None or 0) it holds from its arrival ``now_ns`` and ages on the node
    clock and on the wall clock (``wall``, s).  A stamp more than ``cmd_vel_timeout`` before
    the node clock or more than `SCHEDULE_HORIZON` after it is refused: it is on another
    clock and would never act.
    """
    live = None
    if stamp_ns is None or stamp_ns <= 0:
        stamp_ns, live = now_ns, wall
    elif now_ns > 0:
        offset = (stamp_ns - now_ns) * 1e-9
        timeout = config.control.cmd_vel_timeout
        if offset < -timeout or offset > SCHEDULE_HORIZON:
            return state, Output(logs=(('warning', 'cmd_vel_stamp', (
                f'ignored a cmd_vel: its stamp {stamp_ns * 1e-9:.3f} s is {offset:+.3f} s '
                f'from the node clock ({now_ns * 1e-9:.3f} s): older than cmd_vel_timeout '
                f'{timeout} s or more than {SCHEDULE_HORIZON:g} s ahead; stamp it with the '
                'clock of this node, or leave it zero')),))
    return state._replace(supervisor=add_command(state.supervisor, stamp_ns, v, w, live)), \
        NOTHING


def _period(previous, sample, period: int) -> int:
    """Return a companion's period (ns): the step between its last two stamps, once known."""
    if previous is not None and sample.stamp_ns > previous.stamp_ns:
        return sample.stamp_ns - previous.stamp_ns
    return period


def receive_odometry(config: Controller, state: ControllerNodeState,
                     odom: OdometrySample) -> Tuple[ControllerNodeState, Output]:
    """Take an odom sample; answer the imu sample waiting for it."""
    period = _period(state.odom, odom, state.odom_period)
    return _try_answer(config, state._replace(odom=odom, odom_period=period))


def receive_wheels(config: Controller, state: ControllerNodeState,
                   wheels: WheelRatesSample) -> Tuple[ControllerNodeState, Output]:
    """Take a joint_states sample (the encoders); answer the imu sample waiting for it."""
    period = _period(state.wheels, wheels, state.wheels_period)
    return _try_answer(config, state._replace(wheels=wheels, wheels_period=period))


def receive_imu(config: Controller, state: ControllerNodeState, imu: ImuSample,
                wall: Optional[float] = None) -> Tuple[ControllerNodeState, Output]:
    """
    Take an imu sample: answer it once its companion is here.

    A sample still waiting for its companion is answered first, with the newest one (its
    own never came).  ``wall`` (s) starts the wait for a companion of unknown period
    (`PAIRING_WAIT`); without a wall clock, `poll` with ``waited`` ends it, and so does the
    same sample received again.
    """
    output = NOTHING
    pending = state.pending_imu
    if pending is not None and pending.stamp_ns != imu.stamp_ns:
        state, output = _answer(config, state, pending, wall)
    if pending is None or pending.stamp_ns != imu.stamp_ns:
        state = state._replace(pending_until=None if wall is None else wall + PAIRING_WAIT)
    # The waiting sample published again: a lockstep simulator waits for its answer, so
    # every companion of it has been published: the wait is over.
    repeated = pending is not None and pending.stamp_ns == imu.stamp_ns
    state, more = _try_answer(config, state._replace(pending_imu=imu), waited=repeated,
                              wall=wall)
    return state, _merge(output, more)


def poll(config: Controller, state: ControllerNodeState, wall: Optional[float] = None,
         waited: bool = False) -> Tuple[ControllerNodeState, Output]:
    """
    Answer a waiting imu sample once no newer companion is due (its wait is over).

    ``waited`` says so without a wall clock (in-process: nothing more comes before the
    answer); else the wait ends `PAIRING_WAIT` after the sample at ``wall``.
    """
    if state.pending_imu is None:
        return state, NOTHING
    if waited or (wall is not None and state.pending_until is not None
                  and wall >= state.pending_until):
        return _try_answer(config, state, waited=True, wall=wall)
    return state, NOTHING


def _filtered(config: Controller, imu: ImuSample) -> bool:
    """Whether this imu sample goes through the estimator (else: direct)."""
    kind = config.estimation.estimator
    return kind == 'filter' or (kind == 'auto' and not imu.orientation_known)


def _companion(config, state, imu):
    if _filtered(config, imu):
        return state.wheels, state.wheels_period
    return state.odom, state.odom_period


def _try_answer(config, state, waited=False, wall=None):
    """
    Answer the pending imu once its companion is here.

    The companion (odom, or joint_states for the estimator) of the same stamp comes just
    before the imu; an IMU faster than the wheel sensors is answered with the newest one
    when no newer one is due before the imu's stamp (by the companion's period, learned
    from its stamps; until it is known, once the wait is over).
    """
    imu = state.pending_imu
    if imu is None:
        return state, NOTHING
    if _filtered(config, imu) and not state.wants_wheels:
        return state._replace(wants_wheels=True), NOTHING     # 'auto', no orientation
    companion, period = _companion(config, state, imu)
    if companion is not None and (companion.stamp_ns >= imu.stamp_ns or (
            period and imu.stamp_ns < companion.stamp_ns + period) or (
            waited and not period)):
        return _answer(config, state, imu, wall)
    return state, NOTHING


def measure(config: Controller, state: ControllerNodeState,
            imu: ImuSample) -> Tuple[ControllerNodeState, Optional[tuple], bool]:
    """
    Return what the law measures at one imu sample, with the companion received before it.

    Returns
    -------
    state : ControllerNodeState
        With the estimator moved on (``estimator`` filter, or auto without orientation).
    values : tuple or None
        ``(pitch [rad], velocity [m/s], pitch_rate [rad/s], yaw_rate [rad/s])``: from the
        imu's orientation and rates and the odom's twist (direct), or the estimator's; None
        where the imu has no orientation and the estimator is direct.
    paired : bool
        A companion (odom, or joint_states for the estimator) within ``sensor_timeout`` of
        the sample was there (else its values count as zero).

    """
    stamp_ns = imu.stamp_ns
    companion, _ = _companion(config, state, imu)
    paired = companion is not None and abs(stamp_ns - companion.stamp_ns) <= int(
        config.sensor_timeout * 1e9)
    if _filtered(config, imu):
        state, values = _estimate(config, state, imu,
                                  companion.velocities if paired else ZERO, paired)
    elif not imu.orientation_known:
        return state, None, paired
    else:
        measurement = measurement_from_imu(imu.orientation, imu.angular_velocity, config.xp)
        values = (measurement.pitch, companion.velocity if paired else 0.0,
                  measurement.pitch_rate, companion.yaw_rate if paired else 0.0)
    return state, values, paired


def _answer(config, state, imu, wall):
    """Run the supervisor on one imu sample and its companion; return the answer."""
    state = state._replace(pending_imu=None)
    stamp_ns = imu.stamp_ns
    companion, _ = _companion(config, state, imu)
    state, values, paired = measure(config, state, imu)
    if values is None:
        return state, Output(answers=((stamp_ns, ZERO),), logs=(('error', 'no_orientation', (
            'the imu carries no orientation (orientation_covariance[0] = -1) and estimator '
            'is direct: zero torque; set estimator: auto or filter')),))
    filtered = _filtered(config, imu)
    starting = filtered and state.estimator is None
    check = fall_check_pitch(config.filter_gains, state.estimator, config.xp) \
        if filtered and not starting else None
    limit, logs = None, ()
    if state.traction is not None and filtered and not starting:
        state, limit, logs = _traction(config, state, stamp_ns)
    supervisor, torques, decision = supervise(config.gains, config.control, state.supervisor,
                                              stamp_ns, values, sensors_ok=paired,
                                              xp=config.xp, wall_s=wall,
                                              custom=config.custom_law, starting=starting,
                                              fall_check=check, torque_limit=limit)
    state = state._replace(supervisor=supervisor)
    if paired and wall is not None:
        if state.stalled:
            logs += (('info', 'stall_over', (
                f'imu is back after {wall - state.last_sample_wall:.3f} s of wall time '
                'without it' + (', a silence that began as this controller came back from '
                                'its own stall' if _own_silence(config, state) else
                                ': the simulator runs again'))),)
        state = state._replace(last_sample_wall=wall, stalled=False)
    state, events = _events(config, state, decision.events, values[0], companion is None,
                            decision.info)
    return state, Output(answers=((stamp_ns, torques),), logs=logs + events,
                         infos=() if decision.info is None else (decision.info,))


def _traction(config, state, stamp_ns):
    """Return traction control's state after this sample, its torque limit and its logs."""
    before, estimator, xp = state.traction, state.estimator, config.xp
    last = state.supervisor.last_answer
    dt = sample_dt(config.control.sample_period, state.supervisor.last_stamp_ns, stamp_ns)
    traction = torque_limit(before, estimator.slipping, estimator.wheel_slip,
                            ZERO if last is None else last[1],
                            config.control.max_wheel_torque, dt, xp)
    logs = ()
    if xp.any_of(traction.slipping & xp.not_(before.slipping)):
        worst = float(np.max(traction.worst_slip))
        logs = (('warning', 'traction_slip', (
            f'wheel slip detected at t = {stamp_ns * 1e-9:.3f} s: a wheel encoder speed is '
            f'{worst:.3f} m/s off the IMU speed; the encoders are not trusted until it grips, '
            f'the torques limited to {float(np.max(traction.limit)):.2f} N m (traction_control;'
            ' /diagnostics traction, traction_slips)')),)
    limited = xp.any_of(traction.limit < config.control.max_wheel_torque)
    return state._replace(traction=traction), traction.limit if limited else None, logs


def _estimate(config, state, imu, wheel_velocities, paired=True):
    """
    Run the estimator on one imu sample; return the state and the law's measurement.

    Traction control's slip check runs where the encoders are there (``paired``): wheels
    that did not report are no sign of slip.
    """
    stamp_ns = imu.stamp_ns
    estimator, estimated = state.estimator, state.estimated_ns
    if restarts(state.supervisor, stamp_ns) or (estimated is not None and stamp_ns < estimated):
        estimator, estimated = None, None
    elif estimator is None and estimated is None and state.supervisor.last_stamp_ns is None:
        # The controller's first sample: the robot stands in its initial state, the filter
        # starts here (from a sample taken later, a tilted robot would already be falling
        # under zero torque, and its accelerometer would read less than its tilt).
        estimator, estimated = initial_estimator_state(), stamp_ns
    if estimator is None and (estimated is None or stamp_ns <= estimated):
        # The first sample of a restart, or that sample again: its encoder rate is a count
        # difference with nothing before it (zero), not the speed of a robot that may be
        # moving.  The filter starts at the next sample; this one is not answered by the
        # law (`_answer`).
        _, values = estimate(config.filter_gains, config.robot, initial_estimator_state(),
                             imu.angular_velocity, imu.linear_acceleration,
                             wheel_velocities, 0.0, config.xp)
        return state._replace(estimator=None, estimated_ns=stamp_ns), values
    if estimator is None:
        estimator, estimated = initial_estimator_state(), stamp_ns
    dt = (stamp_ns - estimated) * 1e-9
    slip_speed = None
    if state.traction is not None and paired:
        noise = config.estimation.noise
        slip_speed = slip_threshold(noise, 1.0 / noise.rate, config.robot)
    estimator, values = estimate(config.filter_gains, config.robot, estimator,
                                 imu.angular_velocity, imu.linear_acceleration,
                                 wheel_velocities, dt, config.xp, slip_speed)
    return state._replace(estimator=estimator, estimated_ns=stamp_ns), values


def _events(config, state, events, pitch, no_odom_yet, info=None):
    """Return the state and the log lines of the supervisor's events."""
    logs = []
    if 'law_error' in events:
        logs.append(('error', 'law_error', (
            f'law {config.law} failed at the sample of t = {info["stamp_ns"] * 1e-9:.3f} s '
            f'(stamp {info["stamp_ns"]} ns): {info["law_error"]}; zero torque, the law is '
            'reset and called again at the next sample')))
    elif 'law_back' in events:
        logs.append(('info', 'law_back', f'law {config.law} answers again: balancing'))
    if 'no_odom' not in events and state.odom_missing:
        state = state._replace(odom_missing=False)
        logs.append(('info', 'odom_back', 'odom is back: balancing again'))
    for event in events:
        if event == 'no_odom':
            if no_odom_yet:       # start-up: imu before the first odom is no fault
                logs.append(('info', 'odom_first', 'waiting for the first odom'))
            else:
                state = state._replace(odom_missing=True)
                logs.append(('error', 'odom_stale', 'no odom within sensor_timeout of the '
                             'imu sample: zero torque'))
        elif event == 'sensors_back':
            logs.append(('info', 'sensors_back', 'sensors are back: balancing again'))
        elif event == 'fell':
            fall_angle = config.control.fall_angle
            logs.append(('error', 'fell', (
                f'fallen: |pitch| = {float(np.max(np.abs(pitch))):.3f} rad > fall_angle '
                f'{fall_angle} rad; '
                'motors off until the pitch is back and ~/enable is called with true')))
        elif event == 'time_backwards':
            logs.append(('info', 'time_backwards', 'simulation time went backwards (a new '
                         'simulation): starting afresh'))
        elif event == 'reset':
            logs.append(('info', 'reset', 'reset: balancing from the initial state'))
    return state, tuple(logs)


def receive_reset(state: ControllerNodeState, stamp_ns: int) -> Tuple[ControllerNodeState,
                                                                      Output]:
    """Take a reset event of the simulator: start afresh from ``stamp_ns``."""
    return state._replace(supervisor=note_reset(state.supervisor, stamp_ns)), Output(
        logs=(('info', 'reset_event', f'the simulator was reset at t = {stamp_ns * 1e-9:.3f} '
               's: starting afresh from there'),))


def receive_paused(state: ControllerNodeState, paused: bool,
                   wall: Optional[float] = None) -> Tuple[ControllerNodeState, Output]:
    """Take the simulator's paused state (a pause is not a stall)."""
    if paused == state.paused:
        return state, NOTHING
    return state._replace(paused=paused, last_sample_wall=wall), Output(logs=(
        ('info', 'paused', 'the simulator is paused' if paused else 'the simulator runs again'),))


def switch(config: Controller, state: ControllerNodeState,
           on: bool) -> Tuple[ControllerNodeState, bool, str]:
    """Switch the motors on or off (``~/enable``); return the state, accepted, the reason."""
    supervisor, accepted, message = enable(state.supervisor, on, config.control)
    return state._replace(supervisor=supervisor), accepted, message


def node_time(state: ControllerNodeState, clock_ns: int) -> int:
    """Return the node clock, and at least the stamp of the last sample (ns)."""
    last = state.supervisor.last_stamp_ns
    return clock_ns if last is None or clock_ns >= last else last


def watchdog(config: Controller, state: ControllerNodeState, now_ns: int,
             wall: float) -> Tuple[ControllerNodeState, Output]:
    """
    Look for stopped sensors, on the node clock (``now_ns``) and on the wall clock (s).

    No imu for ``sensor_timeout`` of node-clock time (the clock runs, the sensors do not):
    stale, zero torque (one answer stamped ``now_ns``) and an error.  No imu for
    ``sensor_stall_timeout`` of wall time while not paused (the clock stopped too): a stall,
    an error and nothing sent (the frozen robot needs no torque; a lockstep simulator
    waiting for another robot's controller would take one as this robot's answer).

    A look that comes more than `OWN_STALL` (half ``sensor_stall_timeout``, 0.25 s at least)
    after the previous one finds the controller itself stalled (its process stopped, e.g. by
    ``kill -STOP``, starved of CPU, or busy that long: its state held by a call of the law,
    its executor by a parameter change that loaded the law again): it says so, and the
    silence of the sensors is measured afresh from then on, since nothing listened to them
    meanwhile (they are answered from their queues now).  A silence that begins within
    ``sensor_stall_timeout`` of that is said as what it is, one that began as the controller
    came back (the middleware may take a second or two to deliver again to a reader that
    stopped, and the simulator may have stopped meanwhile), not as the simulator's.
    """
    previous, state = state.watchdog_wall, state._replace(watchdog_wall=wall)
    share, least = OWN_STALL
    if previous is not None and wall - previous > max(share * config.sensor_stall_timeout,
                                                      least):
        if not state.stalled:       # (else the simulator's stall came first: it goes on)
            state = state._replace(resumed_wall=wall, last_sample_wall=None
                                   if state.last_sample_wall is None else wall)
        return state, Output(logs=(('warning', 'own_stall', (
            f'this controller did not run for {wall - previous:.3f} s of wall time (its '
            'process was stopped, e.g. by kill -STOP, or starved of CPU, or busy that long in '
            'a call of the law or a parameter change): no sample was answered meanwhile; the '
            "stall was this controller's, not the simulator's")),))
    last, seen = state.supervisor.last_stamp_ns, state.last_sample_wall
    if last is None or seen is None or state.paused:
        return state, NOTHING
    clock_age = (now_ns - last) * 1e-9
    wall_age = wall - seen
    if now_ns > 0 and clock_age > config.sensor_timeout:
        return state._replace(supervisor=mark_stale(state.supervisor)), Output(
            answers=((max(now_ns, 0), ZERO),), logs=(('error', 'imu_stale', (
                f'no imu for {clock_age:.3f} s (sensor_timeout {config.sensor_timeout} s): '
                'zero torque')),))
    if wall_age > config.sensor_stall_timeout and _own_silence(config, state):
        return state._replace(stalled=True), Output(logs=(('error', 'imu_stall', (
            f'no imu for {wall_age:.3f} s of wall time (sensor_stall_timeout '
            f'{config.sensor_stall_timeout} s), a silence that began as this controller came '
            'back from its own stall: the middleware may still be catching up with a reader '
            'that stopped, or the simulator stopped meanwhile')),))
    if wall_age > config.sensor_stall_timeout:
        return state._replace(stalled=True), Output(logs=(('error', 'imu_stall', (
            f'no imu for {wall_age:.3f} s of wall time (sensor_stall_timeout '
            f'{config.sensor_stall_timeout} s) while the node clock moved only '
            f'{max(clock_age, 0.0):.3f} s: is the simulator (the source of imu and /clock) '
            'running?')),))
    return state, NOTHING


def _own_silence(config, state) -> bool:
    """Whether the sensors' silence began as the controller came back from its own stall."""
    resumed, seen = state.resumed_wall, state.last_sample_wall
    return resumed is not None and seen is not None and \
        seen - resumed <= config.sensor_stall_timeout


def status(state: ControllerNodeState) -> Tuple[str, str]:
    """Return the diagnostic level ('ok', 'warn', 'error') and message of the controller."""
    supervisor = state.supervisor
    if supervisor.fallen or supervisor.stale or state.stalled:
        return 'error', ('fallen' if supervisor.fallen else 'sensors stale' if supervisor.stale
                         else 'sensors stale: no data in wall time, the clock stands still')
    return ('ok', 'balancing') if supervisor.enabled else ('warn', 'disabled')


def status_values(state: ControllerNodeState, compute: Tuple[int, float, float, float]) -> dict:
    """
    Return the key-value pairs of the controller's diagnostic status, as text.

    ``compute`` is ``(samples answered, control work total, control work worst, whole answer
    total)`` (wall s), what the node measured around the core's calls.
    """
    count, total, worst, total_answer = compute
    supervisor = state.supervisor

    def micro(seconds):
        return f'{1e6 * seconds:.1f}' if count else 'n/a'

    return {'enabled': str(supervisor.enabled).lower(),
            'fallen': str(supervisor.fallen).lower(), 'samples': str(count),
            'simulator_paused': str(state.paused).lower(),
            'compute_time_mean_us': micro(total / count if count else 0.0),
            'compute_time_max_us': micro(worst),
            'answer_time_mean_us': micro(total_answer / count if count else 0.0),
            'v_ref': f'{supervisor.law.v_ref:+.3f}', 'w_ref': f'{supervisor.law.w_ref:+.3f}',
            **_traction_values(state.traction)}


def _traction_values(traction: Optional[TractionState]) -> dict:
    """Return traction control's diagnostic values: ``traction`` and its counts."""
    if traction is None:
        return {'traction': 'off'}
    return {'traction': 'slipping' if traction.slipping else 'gripping',
            'traction_slips': str(traction.slips),
            'traction_slip_samples': str(traction.slip_samples),
            'traction_torque_limit': ('none' if traction.limit == float('inf')
                                      else f'{traction.limit:.2f}')}
