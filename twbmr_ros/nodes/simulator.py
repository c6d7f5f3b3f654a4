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
The ``twbmr_simulator`` node: the core's `Engine`, paced, wired to topics and services.

Everything the simulation does (robots, sensors, motors, the answer rule of lockstep,
resets, pause and step) is the engine's (`twbmr_ros.core.engine`).  This node paces it
against the wall clock (or not), takes the controllers' ``wheel_torques`` from a wait set
(`twbmr_ros.ros.fastpath`), waits for them in lockstep, publishes what each sample measured
(through `twbmr_ros.ros.conversions`) and ``/clock``, and maps its services to engine calls.
A physics thread runs the engine; a multi-threaded executor serves parameters, services,
``disturbance_torques`` and the timers (a step, which waits for the physics, blocks none of
the others).

The simulation control is one set of methods (`simulation_state`, `set_simulation_state`,
`run_steps`, `request_reset`, `place`), which both the ``std_srvs`` services (``~/pause``,
``~/step``, ``~/reset``) and the ROS 2 simulation standard's services and action
(`twbmr_ros.nodes.standard_services`, where simulation_interfaces is installed) call.

Several robots (parameter ``robots``) share one simulation time and one ``/clock``; each has
its own namespace ``<name>/`` for topics and services and its own frames ``<name>/...``.
"""

import importlib.metadata
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from .simulator_topics import ClockOwner, NODE_NAME, RELIABLE, RobotTopics, SENSOR_QOS
from ..core.engine import (ask_placement, ask_reset, ask_step, change_state, edits_waiting,
                           Engine, INCORRECT, OK, PAUSED, PLACED, PLAYING, realism, Requests,
                           RESET, simulation_state, simulation_status, step_refusal,
                           StepOutcome, unanswered_note)
from ..core.physics.simulation import (robot_configs, ROBOT_SETTINGS,
                                       simulator_config_from_mapping, SIMULATOR_SETTINGS)
from ..ros.conversions import (diagnostics_msg, MessageError, paused_msg, reset_event_msg,
                               SIMULATION_HARDWARE_ID, tf_message_type, TransformEncoder,
                               wheel_torques_sample)
from ..ros.fastpath import HotWait, NeverExecute
from ..ros.node_main import LogThrottle, run_node, STOPPING
from ..ros.parameter_table import ParameterTable
from ..ros.standard import standard_types

RESEND_PERIOD = 0.25     # s of wall time before an unanswered sample is published again
RESYNC_LAG = 0.25        # s of wall time behind schedule after which pacing starts afresh
IDLE_WAIT = 0.1          # s of wall time: the longest sleep, so that a stop is seen soon
STEP_WAIT = 10.0         # s of wall time a step (or a reset) may take before it is given up
FAILED = 'failed'         # a transition that was allowed but did not complete
QUIT_GRACE = 0.5         # s of wall time between a quit request and the end (its answer goes out)
EXECUTOR_THREADS = 4     # the executor's threads: steps and resets waiting block none of the rest
PAUSED_REPUBLISH = 0.5   # s of wall time between two publications of the paused state


def package_version() -> str:
    """Return the installed twbmr_ros's version ('unknown' where it is not installed)."""
    try:
        return importlib.metadata.version('twbmr_ros')
    except importlib.metadata.PackageNotFoundError:
        return 'unknown'


class SimulatorNode(Node):
    """Simulate the robots; see the module docstring."""

    def __init__(self):
        super().__init__(NODE_NAME)
        self.hot_group = NeverExecute()
        self._throttle = LogThrottle()
        self._params = ParameterTable(self, SIMULATOR_SETTINGS, self._build, self._on_config)
        self._config, configs = self._params.config
        if self._config.robots:
            for spec in ROBOT_SETTINGS:         # each robot's own <name>.<setting>
                for name in self._config.robots:
                    self._params.declare(spec.with_prefix(
                        f'{name}.', default=self._params.values()[spec.name]
                        if spec.name != 'frame_prefix' else
                        self._params.values()['frame_prefix'] + f'{name}/'))
            self._config, configs = self._params.rebuild()
        self.engine = Engine(self._config, configs)
        self.state = self.engine.start()
        self.robots = [RobotTopics(self, i, name, config)
                       for i, (name, config) in enumerate(configs)]
        self._pending_configs = None
        self._requests = threading.Condition()  # guards the two below (executor threads)
        self._disturbances = []
        # The simulation control's requests (the engine's `Requests`), handed to the engine
        # at publish periods (physics thread); the services wait for theirs to be done.
        self._asked = Requests(paused=self._config.start_paused)
        self._step_lock = threading.Lock()      # one stepping request at a time
        self.blocking_group = ReentrantCallbackGroup()  # services that wait for the physics
        self._stop = threading.Event()
        self._stats = {'overruns': 0, 'resyncs': 0, 'lockstep_waits': 0, 'resends': 0}
        self._diag_mark = (time.monotonic(), 0)
        self._falls = set()
        self._clock_owner = ClockOwner(self, self._config.publish_clock)
        self._tf_pub = None
        tf_message = tf_message_type()      # None: no tf2_msgs, the simulator runs without /tf
        if self._config.publish_tf and tf_message is not None:
            self._tf_pub = self.create_publisher(tf_message, '/tf', SENSOR_QOS)
            self._tf_encoder = TransformEncoder(tf_message, [c.frames for _, c in configs])
        elif self._config.publish_tf:
            self.get_logger().warning('/tf is off: tf2_msgs is not installed here (install '
                                      'ros-jazzy-tf2-msgs); the simulator runs on without it')
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.create_service(Trigger, '~/reset', self.on_reset)
        self.create_service(SetBool, '~/pause', self._on_pause)
        self.create_service(Trigger, '~/step', self._on_step, callback_group=self.blocking_group)
        self.standard = None
        self.version = package_version()
        types, why = standard_types()
        if types is None:
            self.get_logger().warning(
                'the services of the ROS 2 simulation standard (simulation_interfaces) are off: '
                f'{why} (install ros-jazzy-simulation-interfaces); the simulator runs on with '
                '~/pause, ~/step and ~/reset')
        else:
            from .standard_services import StandardServices
            self.standard = StandardServices(self, types)
        self._hot = HotWait(self, [robot.torques for robot in self.robots])
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(1.0, lambda: self._clock_owner.check(self._config.publish_clock))
        self._thread = threading.Thread(target=self._run, name='physics', daemon=True)
        self._log_start(configs)

    # ---- configuration and the start-up line (executor thread) --------------------------
    def _build(self, values):
        config = simulator_config_from_mapping(values)
        return config, robot_configs(config, values)

    def _on_config(self, built):
        self._config, self._pending_configs = built
        self._hot.wake()
        self.get_logger().info('parameters updated')

    def _log_start(self, configs):
        config = self._config
        files = [sys.argv[i + 1] for i, arg in enumerate(sys.argv[:-1])
                 if arg == '--params-file']
        pacing = 'lockstep' if config.lockstep else 'free running'
        speed = ('as fast as possible' if config.real_time_factor <= 0.0
                 else f'real_time_factor {config.real_time_factor:g}')
        names = ', '.join(name for name, _ in configs if name) or 'one robot'
        imu_rate = config.physics_rate / config.steps_per_imu
        imu = f', imu at {imu_rate:g} Hz' if config.imu_per_publish > 1 else ''
        self.get_logger().info(
            f'simulating {names} ({", ".join(sorted({c.model for _, c in configs}))} '
            f'model) at {config.physics_rate:g} Hz, sensors at {config.publish_rate:g} Hz'
            f'{imu}, {pacing}, {speed}; sensors and motors: {realism(config)}; robot '
            f'parameters from {", ".join(files) if files else "the defaults"}'
            + ('; starting paused' if config.start_paused else ''))

    def warn_throttled(self, key, text):
        """Warn about a problem, at most once per WARN_PERIOD for the same problem."""
        if self._throttle.due((key, text)):     # another problem is reported at once
            self.get_logger().warning(text)

    # ---- services and disturbances (executor thread) -----------------------------------
    def on_reset(self, request, response, index=None):
        """Reset every robot (~/reset) or one (/<robot>/reset) at the next publish period."""
        self.request_reset(range(len(self.robots)) if index is None else (index,))
        response.success = True
        response.message = 'reset to the initial state at the next sample'
        return response

    def _on_pause(self, request, response):
        change = self.set_simulation_state(PAUSED if request.data else PLAYING)
        response.success = change.outcome != INCORRECT or bool(request.data)
        response.message = ('paused' if request.data else 'running') + (
            '' if change.outcome == OK else f' ({change.message})')
        return response

    def _on_step(self, request, response):
        outcome = self.run_steps(1)
        response.success = outcome.kind == 'ok'
        response.message = (f'stepped {1.0 / self._config.publish_rate:g} s to t = '
                            f'{self.state.step / self._config.physics_rate:.3f} s'
                            + unanswered_note(outcome.unanswered,
                                              self._config.lockstep_timeout)
                            if response.success else outcome.message)
        return response

    # ---- the simulation control: one place for the std_srvs and the standard's services ---
    def simulation_state(self):
        """Return the simulation's state: PLAYING, PAUSED, STOPPED or QUITTING (engine's)."""
        return simulation_state(self._asked)

    def set_simulation_state(self, target):
        """
        Change the simulation's state (`twbmr_ros.core.engine.change_state`); return the change.

        Stopping pauses and resets everything (the robots and the time) and returns once the
        reset is done; quitting stops the physics and ends the node (exit 0) after
        `QUIT_GRACE`, in which the answer goes out.
        """
        with self._requests:
            self._asked, change = change_state(self._asked, target, self.state.steps_done)
            if change.outcome != OK:
                return change
            if change.quits:
                self._stop.set()
                # The answer goes out meanwhile; then the context's shutdown ends the spin
                # (as a signal does), and run_node stops the node and exits with 0.
                quit_timer = threading.Timer(QUIT_GRACE, self.context.try_shutdown)
                quit_timer.daemon = True
                quit_timer.start()
            self._requests.notify_all()
        self._hot.wake()
        if change.quits:
            self.get_logger().info('quitting (SetSimulationState STATE_QUITTING): the '
                                   'simulation stops and the simulator ends')
        elif change.reset and not self.request_reset(None, time=True, wait=True):
            return change._replace(outcome=FAILED, message='stopping: the reset did not '
                                   f'complete within {STEP_WAIT:g} s')
        else:
            self.get_logger().info(f'simulation {change.message}')
        return change

    def stopping(self):
        """Whether the node is being stopped (a signal, a quit, or `stop`)."""
        return self._stop.is_set() or STOPPING.is_set() or not self.context.ok()

    def run_steps(self, count, on_step=None, cancelled=None):
        """
        Step a paused simulation ``count`` publish periods; return a `StepOutcome`.

        One step is one publish period (``1 / publish_rate`` of simulation time, the physics
        steps and IMU samples in it; in lockstep every sample's answer is awaited as when
        running, and a positive ``lockstep_timeout`` bounds each wait: the step goes on with
        the last command and the outcome counts the samples not answered).  Each step is
        asked for once the one before is done, so that ``on_step(n)`` (called after step n)
        and ``cancelled()`` (checked before each step) see every step.  Refused while
        running ('running'); a stopped simulation is stepped and left paused.
        """
        with self._step_lock:
            done, unanswered = 0, self.state.unanswered
            while done < count:
                if cancelled is not None and cancelled():
                    return self._stepped('cancelled', done, unanswered,
                                         f'cancelled after {done} steps')
                with self._requests:
                    if self._stop.is_set() and not self._asked.quitting:
                        return StepOutcome('failed', done, 'the simulator is stopping')
                    refusal = step_refusal(self._asked, done)
                    if refusal is not None:
                        return refusal
                    self._asked, target = ask_step(self._asked)
                    self._hot.wake()
                    wait = self._step_wait()
                    self._requests.wait_for(
                        lambda: self.state.steps_done >= target or not self._asked.paused
                        or self._stop.is_set(), wait)
                    if self.state.steps_done < target:
                        return self._stepped('failed', done, unanswered, (
                            f'step {done + 1} did not complete within {wait:g} s (in lockstep '
                            'it waits for the answers of the controllers there, with '
                            f'lockstep_timeout {self._config.lockstep_timeout:g} s: 0 waits '
                            'as long as a controller is there)'
                            if self._asked.paused and not self._stop.is_set() else
                            f'the simulation left the pause after {done} steps'))
                done += 1
                if on_step is not None:
                    on_step(done)
            return self._stepped('ok', done, unanswered, (
                f'{done} steps of {1.0 / self._config.publish_rate:g} s to t = '
                f'{self.state.step / self._config.physics_rate:.3f} s'))

    def _stepped(self, kind, done, unanswered_before, message):
        """Return the `StepOutcome` of a run, with the lockstep answers it went on without."""
        unanswered = self.state.unanswered - unanswered_before
        return StepOutcome(kind, done, message + unanswered_note(
            unanswered, self._config.lockstep_timeout), unanswered)

    def _step_wait(self):
        """Return how long a step may take (wall s): `STEP_WAIT`, and its lockstep waits."""
        config = self._config
        return STEP_WAIT + (config.imu_per_publish * config.lockstep_timeout
                            if config.lockstep else 0.0)

    def request_reset(self, indices=None, time=False, wait=False):
        """
        Reset robots (``indices``, None for all; empty for none) and or the time to 0.

        Done at the next publish period (at once while paused).  With ``wait``, return
        whether it was done within `STEP_WAIT`; otherwise True.
        """
        with self._requests:
            self._asked = ask_reset(self._asked, range(len(self.robots)) if indices is None
                                    else indices, time)
            return self._edit(wait)

    def place(self, index, placement):
        """Set robot ``index``'s pose and velocities (`Placement`); True once it is done."""
        with self._requests:
            self._asked = ask_placement(self._asked, index, placement)
            return self._edit(True)

    def _edit(self, wait):
        """Wait for the reset or placement just asked for (lock held) if ``wait``."""
        mine = self._asked.edits
        if self._stop.is_set():
            return False                # the physics has stopped: nothing will do it
        self._hot.wake()
        if not wait:
            return True
        return self._requests.wait_for(
            lambda: self.state.edits_done >= mine or self._stop.is_set(),
            STEP_WAIT) and self.state.edits_done >= mine

    def step_period(self):
        """Return one step's simulation time: a publish period (s)."""
        return 1.0 / self._config.publish_rate

    def stamp(self, step):
        """Return the stamp of physics step ``step`` (ns)."""
        return self._stamp(step)

    def make_executor(self):
        """Return the executor `run_node` spins this node with (several threads)."""
        return MultiThreadedExecutor(num_threads=EXECUTOR_THREADS)

    def on_disturbance(self, index, data):
        """Take a disturbance_torques message of robot ``index`` (executor thread)."""
        try:
            _, torques = wheel_torques_sample(data, 'disturbance_torques')
        except MessageError as err:
            self.warn_throttled('disturbance', f'dropped a disturbance_torques message: {err}')
            return
        with self._requests:
            self._disturbances.append((time.monotonic(), index, None, torques))

    def _publish_diagnostics(self):
        config, state, now = self._config, self.state, time.monotonic()
        (wall0, step0), self._diag_mark = self._diag_mark, (now, state.step)
        measured = (state.step - step0) / config.physics_rate / max(now - wall0, 1e-9)
        statuses = []
        for robot in self.robots:
            level, message, values, robot.saturation_mark = simulation_status(
                config, robot.config, state, robot.index, measured, robot.saturation_mark,
                self._stats, robot.has_controller())
            statuses.append((f'{robot.label}: simulation', SIMULATION_HARDWARE_ID, level,
                             message, values))
        self._diag_pub.publish(diagnostics_msg(self._stamp(state.step), statuses))

    # ---- the physics thread -------------------------------------------------------------
    def start(self):
        """Start the physics thread."""
        self._thread.start()

    def stop(self):
        """Stop the physics thread (waiting on the wait set or on a request) and wait for it."""
        self._stop.set()
        with self._requests:
            self._requests.notify_all()
        self._hot.stop_thread(self._thread, self._stop)

    def _run(self):
        try:
            self._loop()
        except Exception as err:    # noqa: B902 - the context may go away under us at exit
            if not self._stop.is_set() and not STOPPING.is_set() and self.context.ok():
                self.get_logger().fatal(f'physics thread stopped: {err!r}')
                raise

    def _send_clock(self, step):
        self._clock_owner.send(self._stamp(step), self._config.publish_clock)

    def _stamp(self, step):
        return self._config.step_nanoseconds(step)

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
            self.engine = self.engine.reconfigured(configs, self._config)
            for robot, (_, config) in zip(self.robots, configs):
                robot.configure(config)

    def _sample(self, clock=True):
        """Measure the sample at the current step and publish it (and /clock); return it."""
        done = self.state.edits_done
        self.state, sample = self.engine.sample(self.state)
        if self.state.edits_done != done:
            with self._requests:
                self._requests.notify_all()
        for robot, cause in zip(self.robots, sample.causes):
            if cause:
                self._falls.discard(robot.index)
                robot.reset.publish(reset_event_msg(self._stamp(sample.step),
                                                    robot.config.frames.odom))
                self._log_reset(robot, cause, sample.step)
        step = sample.step
        if sample.restarted:
            self.get_logger().info('simulation time reset to t = 0')
        if clock and self.engine.clock_due(step):
            self._send_clock(step)
        for robot, imu, wheels in zip(self.robots, sample.imu, sample.wheels):
            if sample.full:
                self._publish_wheels(robot, wheels)
            robot.imu.publish(robot.encoder.imu_measured(imu, self._stamp(imu.step)))
        if sample.full and self._tf_pub is not None:
            self._tf_pub.publish(self._tf_encoder.transforms(
                [w.truth for w in sample.wheels], self._stamp(sample.wheels[0].step)))
        return sample

    def _log_reset(self, robot, cause, step):
        what = {RESET: 'reset to the initial state', PLACED: 'placed (SetEntityState)'}.get(
            cause, 'started afresh at the time reset')
        self.get_logger().info(f'{robot.name or "the robot"}: {what} at t = '
                               f'{step / self._config.physics_rate:.3f} s')

    def _publish_wheels(self, robot, wheels):
        """Publish odom, joint_states and wheel_odom of one (delayed) wheel sample."""
        stamp = self._stamp(wheels.step)
        robot.odom.publish(robot.encoder.odom(wheels.truth, stamp))
        robot.joints.publish(robot.encoder.joint_states_measured(wheels, stamp))
        robot.wheel_odom.publish(robot.encoder.wheel_odom(wheels, stamp))

    def _republish(self):
        """Publish the last sample of every robot again (its imu, and odom with it)."""
        sample = self.engine.last_sample(self.state)
        for robot, imu, wheels in zip(self.robots, sample.imu, sample.wheels):
            self._publish_wheels(robot, wheels)
            robot.imu.publish(robot.encoder.imu_measured(imu, self._stamp(imu.step)))

    def _integrate(self, count):
        """Take ``count`` physics steps; /clock between samples; log new falls."""
        engine = self.engine
        while count > 0:
            step = self.state.step
            chunk = min(count, engine.steps_per_clock - step % engine.steps_per_clock)
            self.state = engine.integrate(self.state, chunk)
            count -= chunk
            if engine.clock_due(self.state.step) and self.state.step % engine.steps_per_imu:
                self._send_clock(self.state.step)
        for robot, robot_state in zip(self.robots, self.state.robots):
            sim = robot_state.sim
            if sim.fallen and robot.index not in self._falls:
                self._falls.add(robot.index)
                self.get_logger().error(
                    f'{robot.name or "the robot"} fell at t = '
                    f'{sim.step / self._config.physics_rate:.3f} s (pitch '
                    f'{sim.state.pitch:+.3f} rad): it lies on the ground until ~/reset')

    def _take_arrivals(self, ready):
        """Return ``(received [monotonic s], robot, (torques, stamp) or None, disturbance)``."""
        arrivals = []
        for index in ready:
            while True:
                taken = self._hot.take_timed(index)
                if taken is None:
                    break
                try:
                    stamp_ns, torques = wheel_torques_sample(taken[0])
                except MessageError as err:
                    self.warn_throttled('torques', f'dropped a wheel_torques message: {err}; '
                                        'the last good command stays in force')
                    continue
                arrivals.append((taken[1], index, (torques, stamp_ns), None))
        with self._requests:
            arrivals += self._disturbances
            self._disturbances = []
        arrivals.sort(key=lambda arrival: arrival[0])
        return arrivals

    def _apply(self, arrival, step):
        """Put a command or disturbance in force from ``step`` (lockstep: hold answers)."""
        _, index, answer, disturbance = arrival
        if answer is not None:
            self.state = self.engine.take_torques(self.state, index, answer[0], answer[1],
                                                  step)
        if disturbance is not None:
            self.state = self.engine.take_disturbance(self.state, index, disturbance, step)

    def _poll(self, step, ready=None):
        for arrival in self._take_arrivals(range(len(self.robots)) if ready is None
                                           else ready):
            self._apply(arrival, step)

    def _await_answers(self, deadline=None, everyone=False):
        """
        Wait until the robots answered the sample published last; True if all did.

        Only robots with a controller (a wheel_torques publisher) are waited for, or all of
        them with ``everyone``.  While it waits, the sample is published again every
        `RESEND_PERIOD` to every robot: a controller that just appeared may have missed it,
        and one that answered sees that the simulator is alive (waiting for another robot's
        controller is no stall).  ``deadline`` (monotonic s) bounds the wait; without it
        ``lockstep_timeout`` does, if it is set.
        """
        config = self._config
        if deadline is None and config.lockstep_timeout > 0.0:
            deadline = time.monotonic() + config.lockstep_timeout
        resend = time.monotonic() + RESEND_PERIOD
        while not self._stop.is_set():
            waiting = [r for r in self.robots if self.engine.waiting(self.state, r.index)
                       and (everyone or r.has_controller())]
            if not waiting or edits_waiting(self.state, self._asked):
                return True
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                return False
            if now >= resend:
                self._stats['resends'] += 1
                self._republish()
                resend = now + RESEND_PERIOD
            until = min(resend, deadline if deadline is not None else resend)
            self._poll(self.state.step + 1, self._hot.wait(min(until - now, IDLE_WAIT)))
        return False

    def _start_up(self):
        """
        Publish the first sample and wait for the controllers to answer it (bounded).

        /clock comes once the wait is over, from a simulator that found no other /clock
        publisher in its domain by then.
        """
        self._sample(clock=False)
        self._publish_paused(self.state.paused)
        timeout = self._config.startup_timeout
        try:
            if timeout <= 0.0:
                self.get_logger().info('starting at once (startup_timeout 0)')
            else:
                started = time.monotonic()
                if self._await_answers(started + timeout, everyone=True):
                    self.get_logger().info(
                        "every robot's controller answered the first sample after "
                        f'{time.monotonic() - started:.2f} s: starting')
                elif not self._stop.is_set():
                    missing = [r.name or 'the robot' for r in self.robots
                               if self.state.robots[r.index].answered_ns < 0]
                    self.get_logger().warning(
                        f'no controller answered the first sample of {", ".join(missing)} '
                        f'within startup_timeout {timeout:g} s: starting without')
        finally:
            self._clock_owner.claim(self._config.publish_clock)
            self._send_clock(0)

    def _publish_paused(self, paused):
        for robot in self.robots:
            robot.paused.publish(paused_msg(paused))

    def _hold(self):
        """
        Wait while paused (until resumed or a step is asked for).

        The paused sample (and /clock, unchanged) is published again every
        `PAUSED_REPUBLISH`, so that a tool that joins while paused sees the robot; a reset
        while paused is published at once.
        """
        self._publish_paused(True)
        republish = time.monotonic() + PAUSED_REPUBLISH
        while not self._stop.is_set():
            self._sync()
            self._begin_period()
            if not self.engine.held(self.state):
                if not self.state.paused:
                    self._publish_paused(False)
                return
            now = time.monotonic()
            if (edits_waiting(self.state, self._asked) or self._pending_configs is not None
                    or now >= republish):
                republish = now + PAUSED_REPUBLISH
                self._reconfigure()
                self._sample()
            self._poll(self.state.step)
            self._hot.wait(IDLE_WAIT)

    def _loop(self):
        self._start_up()
        anchor = None
        while not self._stop.is_set():
            config = self._config
            # The sample at the current step is published; in lockstep its answers are awaited.
            if self.engine.lockstep:
                self._stats['lockstep_waits'] += 1
                if not self._await_answers() and not self._stop.is_set():
                    self.state = self.engine.go_on(self.state)
                    if self.state.unanswered == 1:
                        self.get_logger().warning(
                            f'lockstep: no wheel_torques answering t = '
                            f'{self._stamp(self.state.step) * 1e-9:.3f} s within '
                            f'lockstep_timeout {config.lockstep_timeout} s; going on with the '
                            'last command: this run is no longer reproducible (warned once; '
                            'counted in /diagnostics as lockstep_timeouts)')
            else:
                self._poll(self.state.step)
            if self.state.step % self.engine.steps_per_publish == 0:
                self._sync()
                self._begin_period()
                if self.state.paused:
                    anchor = None
                if self.engine.held(self.state):
                    self._hold()
            if self._stop.is_set():
                break
            anchor = self._period(anchor, config)
            if self.state.step % self.engine.steps_per_publish == 0:
                self._sync()                # resets and new parameters: at publish periods
                self._reconfigure()
            if self._sample().restarted:
                anchor = None               # the time went back to 0: pace afresh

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
        if anchor is None:
            anchor = (now - (k - step) * step_wall, step)
        due_end = anchor[0] + (end - anchor[1]) * step_wall
        if now - due_end > RESYNC_LAG:
            self._stats['resyncs'] += 1
            self.get_logger().warning(
                f'{now - due_end:.3f} s behind real_time_factor {rtf:g} (the machine is too '
                'slow or was stalled): pacing starts afresh from now', throttle_duration_sec=5.0)
            anchor = (now - (k - step) * step_wall, step)
            due_end = anchor[0] + count * step_wall
        # Sleep until the next sample is due; then run the steps of the period, each command
        # in force from the first step that starts after it was received (what a motor drive
        # polling its command once per physics step does): one wake-up per sample.
        while now < due_end and not self._stop.is_set():
            self._stop.wait(min(due_end - now, IDLE_WAIT))
            now = time.monotonic()
        arrivals = self._take_arrivals(range(len(self.robots)))
        for k in range(k, end):
            starts = anchor[0] + (k - anchor[1]) * step_wall
            while arrivals and arrivals[0][0] < starts:
                self._apply(arrivals.pop(0), k)
            self._integrate(1)
        for arrival in arrivals:
            self._apply(arrival, end)
        if now - due_end > step_wall:
            self._stats['overruns'] += 1
        return anchor


def main(args=None):
    """Run the simulator node until SIGINT/SIGTERM or a quit request; return the exit status."""
    return run_node(SimulatorNode, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
