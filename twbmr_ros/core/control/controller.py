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
The controller: what the ``controller`` node decides, from what it receives, as pure functions.

The node decodes its messages into the sample types here (`ImuSample`, `OdometrySample`,
`WheelRatesSample`), passes them in with the clocks it has (the node clock and, for what
only wall time can tell, the wall clock), and publishes what comes back: `Output` holds the
answers (a ``wheel_torques`` per answered imu sample, stamped with it) and the log lines.
Around the supervisor (`twbmr_ros.core.control.supervisor`), which runs the law, this owns:

* the cmd_vel window: a stamped command from far off the node clock is refused;
* the pairing of each imu sample with the odom (or, for the estimator, the joint_states)
  sample of the same stamp, or the newest one when none of that stamp is due;
* the estimator's life cycle (it starts at the controller's first sample; a fresh start on a
  reset or when time goes backwards, from the sample after the first, whose encoder rate has
  nothing before it: that one gets zero torque), and its start-up pitch not trusted alone
  for a fall (`fall_check_pitch`);
* the watchdog: stale sensors on the node clock (zero torque), a stall on the wall clock.

The in-process closed loop (`twbmr_ros.core.loops.closed_loop`) feeds it what the engine
measured, without a wall clock, so that it decides what the node decides; for N robots at once
(a `twbmr_ros.core.control.supervisor.BatchControllerConfig`, ``xp = ARRAY``) the samples'
values are arrays of shape (N,), their stamps shared.  Every function returns a new
`ControllerNodeState`.
"""

from typing import NamedTuple, Optional, Tuple

import numpy as np

from .estimation import estimate, fall_check_pitch, initial_estimator_state
from .samples import ImuSample, OdometrySample, WheelRatesSample
from .supervisor import (add_command, ControllerNodeConfig, enable, initial_state, mark_stale,
                         note_reset, restarts, supervise, SupervisorState)
from ..physics.ideal_sensors import measurement_from_imu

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


def initial_controller(config: ControllerNodeConfig) -> ControllerNodeState:
    """Return the controller at start-up."""
    return ControllerNodeState(supervisor=initial_state(config.start_enabled),
                               wants_wheels=config.estimation.kind == 'filter')


def start_up_lines(config: ControllerNodeConfig) -> Tuple[str, ...]:
    """
    Return what the node says at start-up: its LQR design and its law.

    Each with the time it took (``config.timings``): a law's import and construction apart
    from the design.
    """
    took = {part: f'{1e3 * seconds:.1f} ms' for part, seconds in config.timings}
    lines = (f'LQR designed in {took["lqr"]} for a '
             f'{config.control.period * 1e3:g} ms sample period; largest closed-loop '
             f'|eigenvalue| {max(abs(config.gains.closed_loop_eigenvalues)):.4f}',)
    if config.custom_law is not None:
        lines += (f'law {config.law!r} loaded (imported and constructed) in {took["law"]}: '
                  f'{type(config.custom_law).__name__} every '
                  f'{config.custom_law.period:g} s, inside the supervisor (fall latch, enable, '
                  'stale sensors, torque limit)',)
    return lines


def _merge(first: Output, second: Output) -> Output:
    return Output(first.answers + second.answers, first.logs + second.logs,
                  first.infos + second.infos)


def receive_command(config: ControllerNodeConfig, state: ControllerNodeState,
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
        timeout = config.control.command_timeout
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


def receive_odometry(config: ControllerNodeConfig, state: ControllerNodeState,
                     odom: OdometrySample) -> Tuple[ControllerNodeState, Output]:
    """Take an odom sample; answer the imu sample waiting for it."""
    period = _period(state.odom, odom, state.odom_period)
    return _try_answer(config, state._replace(odom=odom, odom_period=period))


def receive_wheels(config: ControllerNodeConfig, state: ControllerNodeState,
                   wheels: WheelRatesSample) -> Tuple[ControllerNodeState, Output]:
    """Take a joint_states sample (the encoders); answer the imu sample waiting for it."""
    period = _period(state.wheels, wheels, state.wheels_period)
    return _try_answer(config, state._replace(wheels=wheels, wheels_period=period))


def receive_imu(config: ControllerNodeConfig, state: ControllerNodeState, imu: ImuSample,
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


def poll(config: ControllerNodeConfig, state: ControllerNodeState, wall: Optional[float] = None,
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


def _filtered(config: ControllerNodeConfig, imu: ImuSample) -> bool:
    """Whether this imu sample goes through the estimator (else: direct)."""
    kind = config.estimation.kind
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


def measure(config: ControllerNodeConfig, state: ControllerNodeState,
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
                                  companion.velocities if paired else ZERO)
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
    supervisor, torques, decision = supervise(config.gains, config.control, state.supervisor,
                                              stamp_ns, values, sensors_ok=paired,
                                              xp=config.xp, wall_s=wall,
                                              custom=config.custom_law, starting=starting,
                                              fall_check=check)
    state = state._replace(supervisor=supervisor)
    logs = ()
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


def _estimate(config, state, imu, wheel_velocities):
    """Run the estimator on one imu sample; return the state and the law's measurement."""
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
    estimator, values = estimate(config.filter_gains, config.robot, estimator,
                                 imu.angular_velocity, imu.linear_acceleration,
                                 wheel_velocities, dt, config.xp)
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


def switch(config: ControllerNodeConfig, state: ControllerNodeState,
           on: bool) -> Tuple[ControllerNodeState, bool, str]:
    """Switch the motors on or off (``~/enable``); return the state, accepted, the reason."""
    supervisor, accepted, message = enable(state.supervisor, on, config.control)
    return state._replace(supervisor=supervisor), accepted, message


def node_time(state: ControllerNodeState, clock_ns: int) -> int:
    """Return the node clock, and at least the stamp of the last sample (ns)."""
    last = state.supervisor.last_stamp_ns
    return clock_ns if last is None or clock_ns >= last else last


def watchdog(config: ControllerNodeConfig, state: ControllerNodeState, now_ns: int,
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
            'v_ref': f'{supervisor.law.v_ref:+.3f}', 'w_ref': f'{supervisor.law.w_ref:+.3f}'}
