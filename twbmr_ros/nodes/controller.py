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
The ``twbmr_controller`` node: balances the robot with an LQR and tracks cmd_vel.

Thin wiring: messages become core values (`twbmr_ros.ros.conversions`), every decision is the
core supervisor's (`twbmr_ros.core.control.supervisor.supervise`), the node only logs what
it decided and publishes the torques.  The gains come from the core's `design_lqr` applied
to the ``robot.*`` parameters at start-up.

The node answers every IMU sample (paired with the odom sample of the same stamp) with a
``wheel_torques`` message stamped with that sample's stamp; a sample it has answered before
(the simulator publishes an unanswered sample again) gets the same answer.  Every decision
(cmd_vel timeout, ramps, stale sensors) reads sample stamps or the node clock, which is
simulation time with ``use_sim_time: true``.  When the simulator says it was reset
(``sim_reset``) or time goes backwards (a new simulator), the controller starts afresh; while
the simulator says it is paused (``sim_paused``) stopped sensors are no fault.

One thread takes imu, odom, cmd_vel, the simulator's events and ``/clock`` straight from a
wait set (`twbmr_ros.ros.fastpath`); the executor in the main thread serves parameters,
``~/enable`` and the watchdog.  The watchdog runs on the steady (wall) clock: with
``use_sim_time`` the node clock is the simulator's ``/clock``, which stops when the
simulator stops.  It flags no imu for ``sensor_timeout`` of node-clock time (the clock runs,
the sensors do not), and no imu for ``sensor_stall_timeout`` of wall time while the
simulator is not paused (the clock stopped too, e.g. the simulator died).
"""

import math
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool, Header
from std_srvs.srv import SetBool

from ..core.control.estimation import estimate, initial_estimator_state
from ..core.control.supervisor import (add_command, CONTROLLER_NODE_SETTINGS,
                                       ControllerNodeConfig, enable, initial_state, mark_stale,
                                       note_reset, restarts, supervise)
from ..core.settings import build
from ..ros.cdr import CdrReader
from ..ros.conversions import (imu_sample, MessageError, odometry_sample, twist_command,
                               wheel_rates_sample, wheel_torques_bytes)
from ..ros.fastpath import HotWait, NeverExecute
from ..ros.node_main import run_node, STOPPING
from ..ros.parameters import ParameterTable

NODE_NAME = 'twbmr_controller'
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
COMMAND_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
"""cmd_vel: stamped commands may come in a burst, ahead of time (none may be lost)."""
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
WARN_PERIOD = 2.0        # s of wall time between two log lines about the same problem
IDLE_WAIT = 0.1          # s of wall time: the longest wait, so that a stop is seen soon
PAIRING_WAIT = 0.02      # s of wall time an imu waits for a companion of unknown period
SCHEDULE_HORIZON = 60.0  # s: a stamped cmd_vel may be sent this far ahead of its time
ZERO = (0.0, 0.0)


def controller_node_config(values) -> ControllerNodeConfig:
    """Build the controller's configuration from its ROS parameter values by name."""
    return build(ControllerNodeConfig, values)


class ControllerNode(Node):
    """Balance the robot and track cmd_vel; see the module docstring."""

    def __init__(self):
        super().__init__(NODE_NAME)
        started = time.perf_counter()
        self._params = ParameterTable(self, CONTROLLER_NODE_SETTINGS, controller_node_config,
                                      self._on_config)
        config = self._params.config
        self._config = config
        self.get_logger().info(
            f'LQR designed in {1e3 * (time.perf_counter() - started):.1f} ms for a '
            f'{config.control.period * 1e3:g} ms sample period; largest closed-loop '
            f'|eigenvalue| {max(abs(config.gains.closed_loop_eigenvalues)):.4f}')
        self._lock = threading.Lock()            # the state is the hot thread's and ~/enable's
        self._state = initial_state(config.start_enabled)   # replaced, never mutated
        self._pending_imu = None     # ImuSample waiting for its odom (or joint_states)
        self._pending_until = 0.0    # time.monotonic() until which it waits (period unknown)
        self._odom = None            # OdometrySample, the latest
        self._odom_period = 0        # ns between the last two odom samples (0: unknown)
        self._wheels = None          # WheelRatesSample (joint_states), the latest
        self._wheels_period = 0
        self._joints_index = None    # of the joint_states subscription, once it exists
        self._estimator = initial_estimator_state()     # replaced, never mutated
        self._estimated_ns = None    # stamp of the last sample the estimator took
        self._odom_missing = False   # an imu was answered without its odom (and logged)
        self._paused = False         # the simulator says it is paused
        self._last_sample_wall = None  # time.monotonic() of the last answered sample
        self._stalled = False           # no sample for sensor_stall_timeout of wall time
        self._last_log = {}
        self._compute = (0, 0.0, 0.0, 0.0)  # samples, control work total/worst, answer total (s)
        self._stop = threading.Event()
        self._rebuild = False

        self.hot_group = NeverExecute()
        self._torque_pub = self.create_publisher(JointState, 'wheel_torques', RELIABLE)
        self._handlers = []

        def hot(msg_type, topic, handler, qos=RELIABLE, raw=True):
            self._handlers.append(handler)
            return self.create_subscription(msg_type, topic, lambda msg: None, qos, raw=raw,
                                            callback_group=self.hot_group)

        # Woken by imu, commands and events; at each wake every one is read, in this order,
        # so that a reset published before a sample is seen before it, and the odom of a
        # sample (published just before its imu) is there when the imu is answered.
        self._subscriptions_hot = [
            hot(Header, 'sim_reset', self._on_reset),
            hot(Bool, 'sim_paused', self._on_paused, LATCHED),
            hot(TwistStamped if config.cmd_vel_stamped else Twist, 'cmd_vel',
                self._on_cmd_vel, COMMAND_QOS),
            hot(Odometry, 'odom', self._on_odom),
            hot(Imu, 'imu', self._on_imu)]
        self._hot_subscription = hot
        self._waited = (0, 1, 2, 4)         # all but odom, which comes with its imu
        if config.estimation.kind == 'filter':
            self._subscribe_joint_states()
        self.create_service(SetBool, '~/enable', self._on_enable)
        # Wall-clock timers: they must keep running when /clock stops (module docstring).
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.05, self._watchdog, clock=steady)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.add_post_set_parameters_callback(self._on_use_sim_time)
        self._hot = self._hot_wait()
        self._thread = threading.Thread(target=self._run, name='control', daemon=True)

    def _hot_wait(self):
        """Return the wait set over the hot subscriptions, polling rclpy's /clock one."""
        polled, self._clock_sub = [], None
        for sub in self.subscriptions:
            if sub.topic_name == '/clock':
                # rclpy's time source: taken here (its callback sets the node clock) rather
                # than by the executor, which is slow at hundreds of messages per second;
                # /clock comes with every sample, so it is read when a sample wakes us.
                sub.callback_group = self.hot_group
                for handler in sub.event_handlers:   # they wake on every /clock message too
                    handler.callback_group = self.hot_group
                self._clock_sub = sub
                polled.append(sub)
        return HotWait(self, self._subscriptions_hot, polled)

    def _subscribe_joint_states(self):
        """
        Take joint_states too (the encoders the estimator needs), from the next wake.

        It is read before the imu at each wake (it is published before it), so it goes in
        before the imu's subscription, which stays last.
        """
        if self._joints_index is None:
            imu = len(self._subscriptions_hot) - 1
            self._handlers.insert(imu, self._on_joint_states)
            self._subscriptions_hot.insert(imu, self._hot_subscription(
                JointState, 'joint_states', None))
            self._handlers.pop()            # hot() appended it: it is in place already
            self._joints_index = imu
            self._waited = self._waited[:-1] + (imu + 1,)
            self._rebuild = True

    def _on_use_sim_time(self, parameters):
        if any(p.name == 'use_sim_time' for p in parameters):
            self._rebuild = True      # the time source made a new /clock subscription
            self._hot.wake()

    def _on_config(self, config):
        with self._lock:
            self._config = config

    def _log_throttled(self, key, level, text):
        now = time.monotonic()
        if now - self._last_log.get(key, -math.inf) >= WARN_PERIOD:
            self._last_log[key] = now
            # One call site per severity: rclpy refuses a call site whose severity changes.
            logger = self.get_logger()
            if level == 'error':
                logger.error(text)
            elif level == 'warning':
                logger.warning(text)
            else:
                logger.info(text)

    def _now_ns(self):
        """Return the node clock, and at least the stamp of the last sample (ns)."""
        last = self._state.last_stamp_ns
        now = self.get_clock().now().nanoseconds
        return now if last is None or now >= last else last

    # ---- the hot thread ------------------------------------------------------------------
    def start(self):
        """Start the thread that takes the sensor messages."""
        self._thread.start()

    def stop(self):
        """Stop that thread and wait for it."""
        self._hot.stop_thread(self._thread, self._stop)

    def _run(self):
        try:
            while not self._stop.is_set():
                if self._rebuild:
                    self._rebuild = False
                    self._hot.close()
                    self._hot = self._hot_wait()
                if self._pending_imu is None:
                    self._hot.wait(IDLE_WAIT, self._waited)
                else:       # an imu waits for its odom: wake for that too
                    left = self._pending_until - time.monotonic()
                    self._hot.wait(min(IDLE_WAIT, left + 1e-3) if left > 0.0 else IDLE_WAIT)
                if self._clock_sub is not None:
                    self._read_clock()
                for index in range(len(self._handlers)):
                    self._drain(index)
                if self._pending_imu is not None and time.monotonic() >= self._pending_until:
                    self._try_answer(waited=True)   # no newer companion came: none is due
        except Exception as err:    # noqa: B902 - the context may go away under us at exit
            if not self._stop.is_set() and not STOPPING.is_set() and self.context.ok():
                self.get_logger().fatal(f'control thread stopped: {err!r}')
                raise

    def _read_clock(self):
        """Set the node clock to the newest /clock message (if one came)."""
        newest, index = None, len(self._subscriptions_hot)
        while True:
            msg = self._hot.take(index)
            if msg is None:
                break
            newest = msg
        if newest is not None:
            self._clock_sub.callback(newest)

    def _drain(self, index):
        handler = self._handlers[index]
        while True:
            msg = self._hot.take(index)
            if msg is None:
                return
            handler(msg)

    def _on_cmd_vel(self, data):
        try:
            stamp_ns, v, w = twist_command(data, self._config.cmd_vel_stamped)
        except MessageError as err:
            self._log_throttled('cmd_vel', 'warning', f'ignored a cmd_vel: {err}')
            return
        now_ns = self._now_ns()
        wall_s = None
        if stamp_ns is None or stamp_ns <= 0:
            stamp_ns = now_ns       # a Twist, or an unstamped TwistStamped: from its arrival
            wall_s = time.monotonic()           # and fresh on the wall clock too
        elif now_ns > 0:
            offset = (stamp_ns - now_ns) * 1e-9
            timeout = self._config.control.command_timeout
            if offset < -timeout or offset > SCHEDULE_HORIZON:
                # Without this a command stamped on another clock (wall time against
                # simulation time) would never become active, silently.  Commands stamped
                # ahead of time wait in the schedule (drive --lookahead).
                self._log_throttled(
                    'cmd_vel_stamp', 'warning',
                    f'ignored a cmd_vel: its stamp {stamp_ns * 1e-9:.3f} s is {offset:+.3f} s '
                    f'from the node clock ({now_ns * 1e-9:.3f} s): older than cmd_vel_timeout '
                    f'{timeout} s or more than {SCHEDULE_HORIZON:g} s ahead; stamp it with the '
                    'clock of this node (use_sim_time '
                    f'{self.get_parameter("use_sim_time").value}) or leave it zero')
                return
        with self._lock:
            self._state = add_command(self._state, stamp_ns, v, w, wall_s)

    def _on_odom(self, data):
        try:
            odom = odometry_sample(data)
        except MessageError as err:
            self._log_throttled('odom', 'warning', f'ignored an odom: {err}')
            return
        if self._odom is not None and odom.stamp_ns > self._odom.stamp_ns:
            self._odom_period = odom.stamp_ns - self._odom.stamp_ns
        self._odom = odom
        self._try_answer()

    def _on_joint_states(self, data):
        try:
            wheels = wheel_rates_sample(data)
        except MessageError as err:
            self._log_throttled('joint_states', 'warning', f'ignored a joint_states: {err}')
            return
        if self._wheels is not None and wheels.stamp_ns > self._wheels.stamp_ns:
            self._wheels_period = wheels.stamp_ns - self._wheels.stamp_ns
        self._wheels = wheels
        self._try_answer()

    def _on_imu(self, data):
        try:
            sample = imu_sample(data)
        except MessageError as err:
            self._log_throttled('imu', 'warning', f'ignored an imu sample: {err}')
            return
        if self._pending_imu is not None and self._pending_imu.stamp_ns != sample.stamp_ns:
            self._answer(self._pending_imu)      # its odom never came: use the latest one
        if self._pending_imu is None or self._pending_imu.stamp_ns != sample.stamp_ns:
            self._pending_until = time.monotonic() + PAIRING_WAIT
        self._pending_imu = sample
        self._try_answer()

    def _on_reset(self, data):
        stamp_ns, _ = CdrReader(data).header()
        with self._lock:
            self._state = note_reset(self._state, stamp_ns)
        self.get_logger().info(f'the simulator was reset at t = {stamp_ns * 1e-9:.3f} s: '
                               'starting afresh from there')

    def _on_paused(self, data):
        paused = bool(data[4]) if len(data) > 4 else False
        if paused != self._paused:
            self._paused = paused
            self._last_sample_wall = time.monotonic()     # a pause is not a stall
            self.get_logger().info('the simulator is paused' if paused
                                   else 'the simulator runs again')

    def _filtered(self, imu) -> bool:
        """Whether this imu sample goes through the estimator (else: direct)."""
        kind = self._config.estimation.kind
        return kind == 'filter' or (kind == 'auto' and not imu.orientation_known)

    def _companion(self, imu):
        """Return the newest sample this imu pairs with, and that topic's period (ns)."""
        if self._filtered(imu):
            return self._wheels, self._wheels_period
        return self._odom, self._odom_period

    def _try_answer(self, waited=False):
        """
        Answer the pending imu once its companion is here.

        The companion (odom, or joint_states for the estimator) of the same stamp comes just
        before the imu; an IMU faster than the wheel sensors is answered with the newest one
        when no newer one is due before the imu's stamp (by the companion's period, learned
        from its stamps; until it is known, after `PAIRING_WAIT` with the newest one).
        """
        imu = self._pending_imu
        if imu is None:
            return
        if self._filtered(imu) and self._joints_index is None:
            self._subscribe_joint_states()      # 'auto' and an imu without orientation
            return
        companion, period = self._companion(imu)
        if companion is not None and (companion.stamp_ns >= imu.stamp_ns or (
                period and imu.stamp_ns < companion.stamp_ns + period) or (
                waited and not period)):
            self._answer(imu)

    def _answer(self, imu):
        started = time.perf_counter()
        self._pending_imu = None
        config, stamp_ns = self._config, imu.stamp_ns
        companion, _ = self._companion(imu)
        paired = companion is not None and abs(stamp_ns - companion.stamp_ns) <= int(
            config.sensor_timeout * 1e9)
        if self._filtered(imu):
            values = self._estimate(imu, companion.velocities if paired else (0.0, 0.0))
        elif not imu.orientation_known:
            self._log_throttled('no_orientation', 'error', 'the imu carries no orientation '
                                '(orientation_covariance[0] = -1) and estimator is direct: '
                                'zero torque; set estimator: auto or filter')
            self._torque_pub.publish(wheel_torques_bytes(ZERO, stamp_ns))
            return
        else:
            measurement = imu.measurement
            values = (measurement.pitch, companion.velocity if paired else 0.0,
                      measurement.pitch_rate, companion.yaw_rate if paired else 0.0)
        with self._lock:
            state, torques, decision = supervise(config.gains, config.control, self._state,
                                                 stamp_ns, values, sensors_ok=paired,
                                                 wall_s=time.monotonic())
            self._state = state
        computed = time.perf_counter()
        self._torque_pub.publish(wheel_torques_bytes(torques, stamp_ns))
        if paired:
            now = time.monotonic()
            if self._stalled:
                self._stalled = False
                self.get_logger().info(
                    f'imu is back after {now - self._last_sample_wall:.3f} s of wall time '
                    'without it: the simulator runs again')
            self._last_sample_wall = now
        self._log_events(decision.events, values[0], companion is None)
        if decision.info is not None:
            # The control work (from the sample to the torques) and the whole answer (with
            # the message and publish()), both in wall seconds.
            count, total, worst, total_answer = self._compute
            self._compute = (count + 1, total + computed - started,
                             max(worst, computed - started),
                             total_answer + time.perf_counter() - started)

    def _estimate(self, imu, wheel_velocities):
        """Run the estimator on one imu sample; return the measurement the law takes."""
        stamp_ns = imu.stamp_ns
        if self._estimated_ns is None or restarts(self._state, stamp_ns) \
                or stamp_ns < self._estimated_ns:
            self._estimator, self._estimated_ns = initial_estimator_state(), None
        dt = 0.0 if self._estimated_ns is None else (stamp_ns - self._estimated_ns) * 1e-9
        self._estimator, values = estimate(
            self._config.filter_gains, self._config.robot, self._estimator,
            imu.angular_velocity, imu.linear_acceleration, wheel_velocities, dt)
        self._estimated_ns = stamp_ns
        return values

    def _log_events(self, events, pitch, no_odom_yet):
        if 'no_odom' not in events and self._odom_missing:
            self._odom_missing = False
            self.get_logger().info('odom is back: balancing again')
        for event in events:
            if event == 'no_odom':
                if no_odom_yet:       # start-up: imu before the first odom is no fault
                    self._log_throttled('odom_first', 'info', 'waiting for the first odom')
                else:
                    self._odom_missing = True
                    self._log_throttled('odom_stale', 'error', 'no odom within '
                                        'sensor_timeout of the imu sample: zero torque')
            elif event == 'sensors_back':
                self.get_logger().info('sensors are back: balancing again')
            elif event == 'fell':
                fall_angle = self._config.control.fall_angle
                self.get_logger().error(
                    f'fallen: |pitch| = {abs(pitch):.3f} rad > fall_angle {fall_angle} rad; '
                    'motors off until the pitch is back and ~/enable is called with true')
            elif event == 'time_backwards':
                self.get_logger().info('simulation time went backwards (a new simulation): '
                                       'starting afresh')
            elif event == 'reset':
                self.get_logger().info('reset: balancing from the initial state')

    # ---- the executor thread ---------------------------------------------------------------
    def _on_enable(self, request, response):
        with self._lock:
            self._state, response.success, response.message = enable(
                self._state, request.data, self._config.control)
        if response.success:
            self.get_logger().info(response.message)
        else:
            self.get_logger().warning(response.message)
        return response

    def _publish_diagnostics(self):
        count, total, worst, total_answer = self._compute
        state = self._state
        status = DiagnosticStatus(name=f'{self.get_fully_qualified_name()[1:]}: control',
                                  hardware_id='twbmr_controller')
        if state.fallen or state.stale or self._stalled:
            status.level = DiagnosticStatus.ERROR
            status.message = ('fallen' if state.fallen else 'sensors stale' if state.stale
                              else 'sensors stale: no data in wall time, the clock stands '
                              'still')
        else:
            status.level = DiagnosticStatus.OK if state.enabled else DiagnosticStatus.WARN
            status.message = 'balancing' if state.enabled else 'disabled'
        values = {'enabled': str(state.enabled).lower(), 'fallen': str(state.fallen).lower(),
                  'samples': str(count), 'simulator_paused': str(self._paused).lower(),
                  'compute_time_mean_us': f'{1e6 * total / count:.1f}' if count else 'n/a',
                  'compute_time_max_us': f'{1e6 * worst:.1f}' if count else 'n/a',
                  'answer_time_mean_us': f'{1e6 * total_answer / count:.1f}' if count
                  else 'n/a',
                  'v_ref': f'{state.law.v_ref:+.3f}', 'w_ref': f'{state.law.w_ref:+.3f}'}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def _watchdog(self):
        """Steady-clock timer: flag stale sensors on the node clock or on the wall clock."""
        last, wall = self._state.last_stamp_ns, self._last_sample_wall
        if last is None or wall is None or self._paused:
            return                  # nothing received yet, or paused: nothing to watch
        config = self._config
        now_ns = self._now_ns()
        clock_age = (now_ns - last) * 1e-9
        wall_age = time.monotonic() - wall
        if now_ns > 0 and clock_age > config.sensor_timeout:
            text = (f'no imu for {clock_age:.3f} s (sensor_timeout {config.sensor_timeout} s): '
                    'zero torque')
        elif wall_age > config.sensor_stall_timeout:
            # The clock stands still, so does the simulated robot: report, but send nothing
            # and keep the law as it is.  A lockstep simulator waiting for another robot's
            # controller would take a torque message as this robot's answer.
            self._stalled = True
            self._log_throttled(
                'imu_stall', 'error',
                f'no imu for {wall_age:.3f} s of wall time (sensor_stall_timeout '
                f'{config.sensor_stall_timeout} s) while the node clock moved only '
                f'{max(clock_age, 0.0):.3f} s: is the simulator (the source of imu and '
                '/clock) running?')
            return
        else:
            return
        with self._lock:
            self._state = mark_stale(self._state)
        self._log_throttled('imu_stale', 'error', text)
        self._torque_pub.publish(wheel_torques_bytes(ZERO, max(now_ns, 0)))


def main(args=None):
    """Run the controller node until SIGINT/SIGTERM; return the exit status."""
    return run_node(ControllerNode, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
