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
The simulator's run: the engine paced against the wall clock, and the simulation control.

A `SimulationLoop` is what the ``simulator`` node runs on its physics thread (`run`), and what
its services call from other threads (`SimulationLoop.set_simulation_state`, `run_steps`,
`request_reset`, `place`, `disturb`, `reconfigure`).  It owns the `Engine` and its
`EngineState`, the control's `Requests` and the lock and condition that guard them; the
world around it (the topics, /clock, the log) is the `Ports` it is given, so nothing here
imports rclpy or knows a message field.

The run, sample by sample (the engine's schedule, `twbmr_ros.core.simulator.engine`):

* the start-up: the first sample is published and every robot's controller is waited for,
  up to ``startup_timeout``; a controller that is there (a wheel_torques publisher) and has
  not answered by then is waited for on, as lockstep waits;
* in lockstep each sample's answers are awaited (published again every `RESEND_PERIOD` while
  waited for, bounded by ``lockstep_timeout`` if it is set); a wait longer than `WAIT_NOTE`
  is said, with what the robot's controller sent meanwhile, and seen in `waited`; free
  running, the commands received act from the first physics step that starts after they
  arrived, whatever their stamps;
* at publish periods the requests are handed to the engine (resets, placements, pause and
  steps, new parameters); while paused the sample is published again every
  `PAUSED_REPUBLISH`;
* the physics steps of a period are paced to ``real_time_factor`` (0: as fast as possible),
  and pacing starts afresh when the run falls behind by more than `RESYNC_LAG`.
"""

import threading
import time
from typing import Callable, List, NamedTuple, Optional, Protocol, Sequence, Tuple

from .engine import (ask_placement, ask_reset, ask_step, change_state, edits_waiting, Engine,
                     lifting_wheels, OK, PLACED, Placement, Requests, RESET, retract_steps,
                     run_end, Sample, simulation_state, slipping_wheels, step_refusal,
                     StepOutcome, Transition, unanswered_note)

RESEND_PERIOD = 0.25     # s of wall time before an unanswered sample is published again
RESYNC_LAG = 0.25        # s of wall time behind schedule after which pacing starts afresh
IDLE_WAIT = 0.1          # s of wall time: the longest sleep, so that a stop is seen soon
STEP_WAIT = 10.0         # s of wall time a step (or a reset) may take before it is given up
PAUSED_REPUBLISH = 0.5   # s of wall time between two publications of the paused state
WAIT_NOTE = 1.0          # s of wall time waiting for a controller after which it is said
FAILED = 'failed'        # a transition that was allowed but did not complete


class Ports(Protocol):
    """What a `SimulationLoop` needs of the world around it (the node's topics and log)."""

    def wait(self, timeout: float) -> Sequence[int]:
        """Wait up to ``timeout`` s for wheel_torques; return the robots that have some."""

    def wake(self) -> None:
        """End a `wait` under way at once (a request came)."""

    def torques(self, index: int) -> List[Tuple[float, tuple, int]]:
        """
        Return robot ``index``'s torque commands received, oldest first.

        Each is ``(received [monotonic s], (T_L, T_R) [N m], stamp [ns])``; the messages
        that could not be read are reported and dropped.
        """

    def controlled(self, index: int) -> bool:
        """Return whether a controller publishes robot ``index``'s wheel_torques."""

    def publish(self, sample: Sample, again: bool = False) -> None:
        """Publish a sample (``again``: the last one once more: its imu and odom, no /tf)."""

    def clock(self, step: int) -> None:
        """Publish /clock at physics step ``step``."""

    def claim_clock(self) -> None:
        """At the start: take /clock, or leave it to another simulator already there."""

    def paused(self, paused: bool) -> None:
        """Publish whether the simulation is paused."""

    def started_afresh(self, index: int, step: int) -> None:
        """Publish that robot ``index`` was reset, placed or restarted at ``step``."""

    def reconfigured(self, configs) -> None:
        """Take the robots' new configurations (at a publish period)."""

    def log(self, level: str, text: str, key: Optional[str] = None) -> None:
        """Log ``text`` at ``level`` ('info', 'warning', 'error'), throttled (kind ``key``)."""


class Arrival(NamedTuple):
    """A command for a robot, as it arrived."""

    received: float
    """When (monotonic s)."""
    index: int
    """The robot."""
    torques: Optional[Tuple[tuple, int]] = None
    """``((T_L, T_R), stamp [ns])`` of a wheel_torques command."""
    disturbance: Optional[tuple] = None
    """``(T_L, T_R)`` (N m) of disturbance torques."""


class SimulationLoop:
    """
    The engine, run against the wall clock; the simulation control (see the module).

    Parameters
    ----------
    engine : Engine
        The robots and the schedule (its configuration gives the rates and the pacing).
    ports : Ports
        The topics, /clock and the log.
    names : sequence of str
        Each robot's name, for the log ('' for one robot).

    """

    def __init__(self, engine: Engine, ports: Ports, names: Sequence[str]):
        self.engine = engine
        self.config = engine.config
        self.ports = ports
        self.names = tuple(name or 'the robot' for name in names)
        self.state = engine.start()
        self.stats = {'overruns': 0, 'resyncs': 0, 'lockstep_waits': 0, 'resends': 0,
                      'steps_refused': 0}
        self.robot_stats = tuple({'torques_ahead': 0} for _ in self.names)
        """Each robot's counters: commands stamped ahead of the simulation time."""
        self._waiting = None    # (since [monotonic s], robots) of the wait under way
        self._strays = {}       # robot -> (count, newest stamp) of commands not answering
        self._long_wait = False  # the last wait was said (pacing starts afresh after it)
        self.starting = True    # the start-up (the wait for the first answers) is under way
        self._requests = threading.Condition()  # guards the three below (service threads)
        self._asked = Requests(paused=self.config.start_paused)
        self._disturbances = []
        self._pending_configs = None
        self._step_lock = threading.Lock()      # one run of steps at a time
        self._run_progress = (0, 0)             # its steps done and asked for
        self._stop = threading.Event()
        self._falls = set()
        self._slip_marks = [robot.slip for robot in self.state.robots]
        self._lift_marks = [robot.lift_off[0] for robot in self.state.robots]

    # ---- the simulation control (service threads) ---------------------------------------
    def simulation_state(self) -> str:
        """Return the simulation's state: PLAYING, PAUSED, STOPPED or QUITTING (engine's)."""
        return simulation_state(self._asked)

    def set_simulation_state(self, target: str) -> Transition:
        """
        Change the simulation's state (`engine.change_state`); return the change.

        Stopping pauses and resets everything (the robots and the time) and returns once the
        reset is done (else `FAILED`); quitting stops the run (the caller ends the process).
        """
        with self._requests:
            self._asked, change = change_state(self._asked, target, self.state.steps_done)
            if change.outcome != OK:
                return change
            if change.quits:
                self._stop.set()
            self._requests.notify_all()
        self.ports.wake()
        if change.quits:
            self.ports.log('info', 'quitting (SetSimulationState STATE_QUITTING): the '
                           'simulation stops and the simulator ends')
        elif change.reset and not self.request_reset(None, time=True, wait=True):
            return change._replace(outcome=FAILED, message='stopping: the reset did not '
                                   f'complete within {STEP_WAIT:g} s')
        else:
            self.ports.log('info', f'simulation {change.message}')
        return change

    def run_steps(self, count: int, on_step: Optional[Callable[[int], None]] = None,
                  cancelled: Optional[Callable[[], bool]] = None) -> StepOutcome:
        """
        Step a paused simulation ``count`` publish periods; return a `StepOutcome`.

        One step is one publish period (``1 / publish_rate`` of simulation time, the physics
        steps and IMU samples in it; in lockstep every sample's answer is awaited as when
        running, and a positive ``lockstep_timeout`` bounds each wait: the step goes on with
        the last command and the outcome counts the samples not answered).  The steps are
        asked for at once and run back to back, paced as when playing; ``on_step(n)`` is
        called after step n, and ``cancelled()`` is checked after each step and every
        `IDLE_WAIT` (a cancel finishes the step under way and retracts the others).  Refused
        while running ('running') and while another run is under way ('busy': one run at a
        time, and a refusal holds no thread); a stopped simulation is stepped and left
        paused.  Playing, stopping or quitting ends a run ('failed').
        """
        if not self._step_lock.acquire(blocking=False):
            done, asked = self._run_progress
            self.stats['steps_refused'] += 1
            return StepOutcome('busy', 0, (
                f'another run of steps is under way ({done} of {asked} done): wait for its '
                'end, cancel its SimulateSteps goal, or end it with SetSimulationState '
                'STATE_PLAYING (~/pause false) or STATE_STOPPED'))
        self._run_progress = (0, count)
        try:
            return self._run(count, on_step, cancelled)
        finally:
            self._step_lock.release()

    def _run(self, count, on_step, cancelled):
        """Run `run_steps` (its lock held)."""
        with self._requests:
            if self._stop.is_set() and not self._asked.quitting:
                return StepOutcome('failed', 0, 'the simulator is stopping')
            refusal = step_refusal(self._asked)
            if refusal is not None:
                self.stats['steps_refused'] += 1
                return refusal
            if cancelled is not None and cancelled():
                return StepOutcome('cancelled', 0, 'cancelled after 0 steps')
            unanswered = self.state.unanswered
            self._asked, last = ask_step(self._asked, count, self.state.steps_done)
            self.ports.wake()
        done, wait = 0, self._step_wait()
        deadline = time.monotonic() + wait
        while True:
            with self._requests:
                self._requests.wait_for(
                    lambda: self._reached(last, count) > done or self._stop.is_set()
                    or run_end(self._asked, done) is not None,
                    max(0.0, min(IDLE_WAIT, deadline - time.monotonic())))
                reached = self._reached(last, count)
                ended = run_end(self._asked, reached)
            for step in range(done + 1, reached + 1):
                self._run_progress = (step, count)
                if on_step is not None:
                    on_step(step)
            if reached > done:
                done, deadline = reached, time.monotonic() + wait
            if done >= count:
                return self._stepped('ok', done, unanswered, (
                    f'{done} steps of {1.0 / self.config.publish_rate:g} s to t = '
                    f'{self.state.step / self.config.physics_rate:.3f} s'))
            if self._stop.is_set():
                return self._stepped('failed', done, unanswered, 'the simulator is stopping')
            if ended is not None:
                self._retract()
                return self._stepped(ended.kind, done, unanswered, ended.message)
            if cancelled is not None and cancelled():
                self._retract(wait)
                done = self._reached(last, count)
                return self._stepped('cancelled', done, unanswered,
                                     f'cancelled after {done} steps')
            if time.monotonic() >= deadline:
                self._retract()
                return self._stepped('failed', done, unanswered, (
                    f'step {done + 1} did not complete within {wait:g} s (in lockstep it waits '
                    'for the answers of the controllers there, with lockstep_timeout '
                    f'{self.config.lockstep_timeout:g} s: 0 waits as long as a controller is '
                    'there); the steps after it were dropped'))

    def _reached(self, last, count):
        """Return how many of the run's steps (numbered up to ``last``) are done."""
        return min(max(self.state.steps_done - (last - count), 0), count)

    def _retract(self, wait=0.0):
        """
        Drop the steps asked for and not begun (the one under way is finished).

        With ``wait``, wait up to that long (wall s) for the physics to hold again.
        """
        with self._requests:
            self._asked = retract_steps(self._asked, self.state.steps_done)
            self.ports.wake()
            self._requests.wait_for(
                lambda: self.state.steps_done >= self.state.steps_requested
                or not self.state.paused or self._stop.is_set(), wait)

    def _stepped(self, kind, done, unanswered_before, message):
        """Return the `StepOutcome` of a run, with the lockstep answers it went on without."""
        unanswered = self.state.unanswered - unanswered_before
        return StepOutcome(kind, done, message + unanswered_note(
            unanswered, self.config.lockstep_timeout), unanswered)

    def _step_wait(self):
        """Return how long a step may take (wall s): `STEP_WAIT`, and its lockstep waits."""
        config = self.config
        return STEP_WAIT + (config.imu_per_publish * config.lockstep_timeout
                            if config.lockstep else 0.0)

    def request_reset(self, indices=None, time: bool = False, wait: bool = False) -> bool:
        """
        Reset robots (``indices``, None for all; empty for none) and or the time to 0.

        Done at the next publish period (at once while paused).  With ``wait``, return
        whether it was done within `STEP_WAIT`; otherwise True (False once stopped).
        """
        with self._requests:
            self._asked = ask_reset(self._asked, range(len(self.engine.configs))
                                    if indices is None else indices, time)
            return self._edit(wait)

    def place(self, index: int, placement: Placement) -> bool:
        """Set robot ``index``'s pose and velocities (`Placement`); True once it is done."""
        with self._requests:
            self._asked = ask_placement(self._asked, index, placement)
            return self._edit(True)

    def _edit(self, wait):
        """Wait for the reset or placement just asked for (lock held) if ``wait``."""
        mine = self._asked.edits
        if self._stop.is_set():
            return False                # the physics has stopped: nothing will do it
        self.ports.wake()
        if not wait:
            return True
        return self._requests.wait_for(
            lambda: self.state.edits_done >= mine or self._stop.is_set(),
            STEP_WAIT) and self.state.edits_done >= mine

    def disturb(self, index: int, torques: tuple) -> None:
        """Put disturbance torques ``(T_L, T_R)`` (N m) on robot ``index`` from now on."""
        with self._requests:
            self._disturbances.append(Arrival(time.monotonic(), index, disturbance=torques))

    def reconfigure(self, config, configs) -> None:
        """Take new parameters: the global ones now, the robots' at the next publish period."""
        self.config, self._pending_configs = config, configs
        self.ports.wake()

    def stop(self) -> None:
        """End the run (`run` returns soon) and every wait for it."""
        self._stop.set()
        with self._requests:
            self._requests.notify_all()

    @property
    def stopped(self) -> bool:
        """Whether the run was ended (`stop`, or a quit)."""
        return self._stop.is_set()

    def waited(self, index: int) -> float:
        """
        Return how long (wall s) the run has waited for robot ``index``'s controller.

        0 unless it waits for it now, and has for `WAIT_NOTE` at least (any thread).
        """
        waiting = self._waiting
        if waiting is None or index not in waiting[1]:
            return 0.0
        waited = time.monotonic() - waiting[0]
        return waited if waited >= WAIT_NOTE else 0.0

    @property
    def stop_event(self) -> threading.Event:
        """Return the flag `stop` sets (what a thread waiting for the run's end waits on)."""
        return self._stop

    # ---- the run (the physics thread) ---------------------------------------------------
    def run(self) -> None:
        """Run the simulation until `stop` (or a quit): the physics thread's whole work."""
        self._start_up()
        anchor = None
        while not self._stop.is_set():
            config = self.config
            # The sample at the current step is published; in lockstep its answers are awaited.
            if self.engine.lockstep:
                self.stats['lockstep_waits'] += 1
                if not self._await_answers() and not self._stop.is_set():
                    self.state = self.engine.go_on(self.state)
                    if self.state.unanswered == 1:
                        self.ports.log('warning', (
                            f'lockstep: no wheel_torques answering t = '
                            f'{self._stamp(self.state.step) * 1e-9:.3f} s within '
                            f'lockstep_timeout {config.lockstep_timeout} s; going on with the '
                            'last command: this run is no longer reproducible (warned once; '
                            'counted in /diagnostics as lockstep_timeouts)'
                            + ''.join(f'; {self._received(index)}' for index in self._strays)))
                if self._long_wait:
                    anchor = None           # the wait was said: pace afresh, no resync
            else:
                self._poll(self.state.step)
            if self.state.step % self.engine.steps_per_publish == 0:
                self._sync()
                self._begin_period()
                if self.engine.held(self.state):
                    anchor = None           # steps granted back to back are paced as playing
                    self._hold()
            if self._stop.is_set():
                break
            anchor = self._period(anchor, config)
            if self.state.step % self.engine.steps_per_publish == 0:
                self._sync()                # resets and new parameters: at publish periods
                self._reconfigure()
            if self._sample().restarted:
                anchor = None               # the time went back to 0: pace afresh

    def _stamp(self, step):
        return self.config.step_nanoseconds(step)

    def _sync(self):
        """Hand the services' requests (resets, placements, pause, steps) to the engine."""
        with self._requests:
            self.state, self._asked = self.engine.hand(self.state, self._asked)

    def _begin_period(self):
        """At a publish period: count the step done, grant the next one asked for."""
        self.state = self.engine.begin_period(self.state)
        with self._requests:
            self._requests.notify_all()

    def _reconfigure(self):
        """Take the new parameters, at a publish period."""
        configs, self._pending_configs = self._pending_configs, None
        if configs is not None:
            self.engine = self.engine.reconfigured(configs, self.config)
            self.ports.reconfigured(configs)

    def _sample(self, clock=True):
        """Measure the sample at the current step and publish it (and /clock); return it."""
        done = self.state.edits_done
        self.state, sample = self.engine.sample(self.state)
        if self.state.edits_done != done:
            with self._requests:
                self._requests.notify_all()
        for index, cause in enumerate(sample.causes):
            if cause:
                self._falls.discard(index)
                self.ports.started_afresh(index, sample.step)
                what = {RESET: 'reset to the initial state',
                        PLACED: 'placed (SetEntityState)'}.get(
                            cause, 'started afresh at the time reset')
                self.ports.log('info', f'{self.names[index]}: {what} at t = '
                               f'{sample.step / self.config.physics_rate:.3f} s')
        if sample.restarted:
            self.ports.log('info', 'simulation time reset to t = 0')
        for index, robot in enumerate(self.state.robots):
            if robot.lift_off[0] != self._lift_marks[index]:
                self._lift_marks[index] = robot.lift_off[0]
                which = lifting_wheels(self.engine.dynamics[index], robot.sim,
                                       self.engine.slip_models[index]) or 'a wheel'
                self.ports.log('warning', (
                    f'{self.names[index]}: wheel lift-off at t = '
                    f'{sample.step / self.config.physics_rate:.3f} s: {which} '
                    f'carries no load (its normal force is <= 0; {robot.lift_off[0]} lift-offs '
                    'so far): the model keeps both wheels on the ground, so the run is not '
                    'physical from here until it lands; turn or brake less hard'),
                    key=('lift', index))
        if clock and self.engine.clock_due(sample.step):
            self.ports.clock(sample.step)
        self.ports.publish(sample)
        return sample

    def _integrate(self, count):
        """Take ``count`` physics steps; /clock between samples; log new falls."""
        engine = self.engine
        while count > 0:
            step = self.state.step
            chunk = min(count, engine.steps_per_clock - step % engine.steps_per_clock)
            self.state = engine.integrate(self.state, chunk)
            count -= chunk
            if engine.clock_due(self.state.step) and self.state.step % engine.steps_per_imu:
                self.ports.clock(self.state.step)
        for index, robot in enumerate(self.state.robots):
            sim = robot.sim
            if sim.fallen and index not in self._falls:
                self._falls.add(index)
                self.ports.log('error', (
                    f'{self.names[index]} fell at t = '
                    f'{sim.step / self.config.physics_rate:.3f} s (pitch '
                    f'{sim.state.pitch:+.3f} rad): it lies on the ground until ~/reset'))
            if robot.slip != self._slip_marks[index]:
                self._say_slip(index, robot, self._slip_marks[index])
                self._slip_marks[index] = robot.slip

    def _say_slip(self, index, robot, mark):
        """Log the slips, skids and unlocated events begun since ``mark`` (throttled)."""
        (slips, skids, unresolved), terrain = robot.slip, self.engine.configs[index].terrain
        when = f't = {robot.sim.step / self.config.physics_rate:.3f} s'
        name = self.names[index]
        if slips > mark[0]:
            which = slipping_wheels(robot.sim) or 'a wheel'
            self.ports.log('warning', (
                f'{name}: wheel slip: {which} slipped at {when} (the traction it needs is '
                f'more than terrain.friction {terrain.friction:g} times its load; '
                f'{slips} slips so far): while it slips its encoders and the wheel odometry '
                'do not follow the ground (ahead of it driving, behind it braking); drive '
                'more gently, or raise terrain.friction if the ground grips better'),
                key=('slip', index))
        if skids > mark[1]:
            self.ports.log('warning', (
                f'{name}: lateral skid at {when}: the turn needs more side force than '
                f'terrain.friction {terrain.friction:g} gives ({skids} skids so far); a '
                'sideways skid is not modelled (the wheels keep their track), so the run '
                'is optimistic from here: turn slower'), key=('skid', index))
        if unresolved > mark[2]:
            self.ports.log('warning', (
                f'{name}: more stick-slip events than one physics step locates at {when} '
                f'({unresolved} steps so far): the wheel chatters between grip and slip; '
                'raise physics_rate'), key=('chatter', index))

    def _take_arrivals(self, ready):
        """Return the `Arrival` of the commands and disturbances received, oldest first."""
        arrivals = [Arrival(received, index, (torques, stamp_ns))
                    for index in ready
                    for received, torques, stamp_ns in self.ports.torques(index)]
        with self._requests:
            arrivals += self._disturbances
            self._disturbances = []
        arrivals.sort(key=lambda arrival: arrival.received)
        return arrivals

    def _apply(self, arrival, step):
        """Put a command or disturbance in force from ``step`` (lockstep: hold answers)."""
        if arrival.torques is not None:
            index, (torques, stamp_ns) = arrival.index, arrival.torques
            if self.engine.stamped_ahead(self.state, index, stamp_ns):
                self._ahead(index, stamp_ns)
            self.state = self.engine.take_torques(self.state, index, torques, stamp_ns, step)
            if self.engine.waiting(self.state, index):
                count, _ = self._strays.get(index, (0, 0))
                self._strays[index] = (count + 1, stamp_ns)
        if arrival.disturbance is not None:
            self.state = self.engine.take_disturbance(self.state, arrival.index,
                                                      arrival.disturbance, step)

    def _ahead(self, index, stamp_ns):
        """Count a command stamped ahead of the simulation time; say the first one."""
        stats = self.robot_stats[index]
        stats['torques_ahead'] += 1
        if stats['torques_ahead'] > 1:
            return
        said = (f'{self.names[index]}: wheel_torques stamped t = {stamp_ns * 1e-9:.3f} s, ahead '
                f'of the simulation time t = {self._stamp(self.state.step) * 1e-9:.3f} s: '
                'stamped on another clock (a node without use_sim_time stamps with the wall '
                'clock; an answer to another simulator of the robot with a time of its own)')
        if self.engine.lockstep:
            self.ports.log('warning', said + '; refused: in lockstep a command answers the '
                           'imu sample whose stamp it carries, and this one answers none.  Set '
                           'use_sim_time true on that node, or stamp each command with the '
                           'header.stamp of the imu message it answers (said once; counted in '
                           '/diagnostics as torques_ahead)')
        else:
            self.ports.log('info', said + '; applied as it arrives, as every command is when '
                           'free running (in lockstep it would be refused; said once, counted '
                           'in /diagnostics as torques_ahead)')

    def _received(self, index):
        """Return what robot ``index``'s controller sent in the wait that answered nothing."""
        count, stamp_ns = self._strays[index]
        return (f'{self.names[index]} sent {count} wheel_torques meanwhile, none of them an '
                f'answer (the newest stamped t = {stamp_ns * 1e-9:.3f} s): an answer carries the '
                'header.stamp of the imu sample it answers (on simulation time: a node that '
                'stamps with get_clock().now() needs use_sim_time true)')

    def _waiting_note(self, waiting, waited, startup):
        """Return what a wait of ``waited`` s for the robots ``waiting`` says."""
        config, parts = self.config, []
        for index in waiting:
            name = self.names[index]
            parts.append(f"{name}'s controller (its wheel_torques has a publisher)"
                         if self.ports.controlled(index) else
                         f'a controller of {name} (no wheel_torques publisher yet)')
        received = ''.join(f'; {self._received(index)}' for index in waiting
                           if index in self._strays)
        if startup:
            return (f'start-up: waited {waited:.1f} s for {", ".join(parts)} to answer the first '
                    f'sample{received}.  After startup_timeout {config.startup_timeout:g} s it '
                    'starts without the robots that have no controller; one whose controller is '
                    'there (a law that loads a large library takes seconds) is waited for as '
                    'lockstep waits')
        bound = (f'up to lockstep_timeout {config.lockstep_timeout:g} s'
                 if config.lockstep_timeout > 0.0 else
                 'as long as the controller is there (lockstep_timeout 0): one that hangs '
                 'holds the simulation, and one killed (kill -9) holds it until DDS drops its '
                 'publisher, about 20 s later')
        return (f'lockstep: waited {waited:.1f} s for {", ".join(parts)} to answer t = '
                f'{self._stamp(self.state.step) * 1e-9:.3f} s{received}; it waits {bound}')

    def _poll(self, step, ready=None):
        for arrival in self._take_arrivals(range(len(self.names)) if ready is None
                                           else ready):
            self._apply(arrival, step)

    def _await_answers(self, deadline=None, everyone=False, began=None, startup=False):
        """
        Wait until the robots answered the sample published last; True if all did.

        Only robots with a controller (a wheel_torques publisher) are waited for, or all of
        them with ``everyone``.  While it waits, the sample is published again every
        `RESEND_PERIOD` to every robot: a controller that just appeared may have missed it,
        and one that answered sees that the simulator is alive (waiting for another robot's
        controller is no stall).  ``deadline`` (monotonic s) bounds the wait; without it
        ``lockstep_timeout`` does, if it is set.  A wait (since ``began``, default now) longer
        than `WAIT_NOTE` is said once, and its end (`_waiting_note`; ``startup``: the
        start-up's wait, whose end its caller says).
        """
        config = self.config
        now = time.monotonic()
        if began is None:
            began, self._strays = now, {}
        if deadline is None and config.lockstep_timeout > 0.0:
            deadline = now + config.lockstep_timeout
        resend = now + RESEND_PERIOD
        noted, self._long_wait = (), False
        try:
            while not self._stop.is_set():
                waiting = [index for index in range(len(self.names))
                           if self.engine.waiting(self.state, index)
                           and (everyone or self.ports.controlled(index))]
                if not waiting or edits_waiting(self.state, self._asked):
                    if noted and not startup:
                        self._waited_out(noted, time.monotonic() - began)
                    return True
                now = time.monotonic()
                self._waiting = (began, tuple(waiting))
                if not noted and now - began >= WAIT_NOTE:
                    noted, self._long_wait = tuple(waiting), True
                    self.ports.log('info' if startup else 'warning',
                                   self._waiting_note(waiting, now - began, startup))
                if deadline is not None and now >= deadline:
                    return False
                if now >= resend:
                    self.stats['resends'] += 1
                    self.ports.publish(self.engine.last_sample(self.state), again=True)
                    resend = now + RESEND_PERIOD
                until = min(resend, deadline if deadline is not None else resend)
                self._poll(self.state.step + 1, self.ports.wait(min(until - now, IDLE_WAIT)))
            return False
        finally:
            self._waiting = None

    def _waited_out(self, noted, waited):
        """Say how a lockstep wait that was said ended: answered, or the controller gone."""
        gone = [self.names[index] for index in noted
                if self.engine.waiting(self.state, index) and not self.ports.controlled(index)]
        answered = [self.names[index] for index in noted
                    if not self.engine.waiting(self.state, index)]
        if gone:
            self.ports.log('warning', (
                f'lockstep: stopped waiting for {", ".join(gone)} after {waited:.1f} s: its '
                'wheel_torques has no publisher any more (its controller ended, or DDS dropped '
                'a killed one); going on with the last command, then zero torque after '
                'torque_timeout'))
        if answered:
            self.ports.log('info', f'lockstep: {", ".join(answered)} answered after '
                           f'{waited:.1f} s of waiting')

    def _start_up(self):
        """
        Publish the first sample and wait for the controllers to answer it (bounded).

        /clock comes once the wait is over, from a simulator that found no other /clock
        publisher in its domain by then.
        """
        self._sample(clock=False)
        self.ports.paused(self.state.paused)
        timeout = self.config.startup_timeout
        try:
            if timeout <= 0.0:
                self.ports.log('info', 'starting at once (startup_timeout 0)')
            else:
                started = time.monotonic()
                # A controller that is there (its wheel_torques publisher matched) but has not
                # answered by startup_timeout is waited for on, as lockstep waits.
                if not self._await_answers(started + timeout, everyone=True, startup=True):
                    self._await_answers(began=started, startup=True)
                if all(robot.answered_ns >= 0 for robot in self.state.robots):
                    self.ports.log('info', (
                        "every robot's controller answered the first sample after "
                        f'{time.monotonic() - started:.2f} s: starting'))
                elif not self._stop.is_set():
                    missing = [name for name, robot in zip(self.names, self.state.robots)
                               if robot.answered_ns < 0]
                    self.ports.log('warning', (
                        f'no controller answered the first sample of {", ".join(missing)} '
                        f'within startup_timeout {timeout:g} s: starting without'))
        finally:
            self.starting = False
            self.ports.claim_clock()
            self.ports.clock(0)

    def _hold(self):
        """
        Wait while paused (until resumed or a step is asked for).

        The paused sample (and /clock, unchanged) is published again every
        `PAUSED_REPUBLISH`, so that a tool that joins while paused sees the robot; a reset
        while paused is published at once.
        """
        self.ports.paused(True)
        republish = time.monotonic() + PAUSED_REPUBLISH
        while not self._stop.is_set():
            self._sync()
            self._begin_period()
            if not self.engine.held(self.state):
                if not self.state.paused:
                    self.ports.paused(False)
                return
            now = time.monotonic()
            if (edits_waiting(self.state, self._asked) or self._pending_configs is not None
                    or now >= republish):
                republish = now + PAUSED_REPUBLISH
                self._reconfigure()
                self._sample()
            self._poll(self.state.step)
            self.ports.wait(IDLE_WAIT)

    def _period(self, anchor, config):
        """Integrate the physics steps to the next sample, paced; return the pacing anchor."""
        step = self.state.step
        count = self.engine.steps_per_imu
        end, k = step + count, step
        if self.engine.lockstep:
            self._integrate(1)          # the answer to sample `step` acts from step + 1 on
            k += 1
        rtf = config.real_time_factor
        if rtf <= 0.0:
            self._integrate(end - k)
            return None
        step_wall = config.physics_period / rtf
        now = time.monotonic()
        if anchor is None or anchor[2] != rtf:     # a new real_time_factor: pace afresh
            anchor = (now - (k - step) * step_wall, step, rtf)
        due_end = anchor[0] + (end - anchor[1]) * step_wall
        if now - due_end > RESYNC_LAG:
            self.stats['resyncs'] += 1
            self.ports.log('warning', (
                f'{now - due_end:.3f} s behind real_time_factor {rtf:g} (the machine is too '
                'slow or was stalled): pacing starts afresh from now'), key='resync')
            anchor = (now - (k - step) * step_wall, step, rtf)
            due_end = anchor[0] + count * step_wall
        # Sleep until the next sample is due; then run the steps of the period, each command
        # in force from the first step that starts after it was received (what a motor drive
        # polling its command once per physics step does): one wake-up per sample.
        while now < due_end and not self._stop.is_set():
            self._stop.wait(min(due_end - now, IDLE_WAIT))
            now = time.monotonic()
        arrivals = self._take_arrivals(range(len(self.names)))
        for k in range(k, end):
            starts = anchor[0] + (k - anchor[1]) * step_wall
            while arrivals and arrivals[0].received < starts:
                self._apply(arrivals.pop(0), k)
            self._integrate(1)
        for arrival in arrivals:
            self._apply(arrival, end)
        if now - due_end > step_wall:
            self.stats['overruns'] += 1
        return anchor
