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
core controller's (`twbmr_ros.core.controller.supervisor`: pairing, the cmd_vel window, the
estimator, the watchdog, around the supervisor and the law), and the node publishes the
torques it returns and logs what it says.  The gains come from the core's `design_lqr`
applied to the ``robot.*`` parameters at start-up.

The node answers every IMU sample (paired with the odom sample of the same stamp) with a
``wheel_torques`` message stamped with that sample's stamp; a sample it has answered before
(the simulator publishes an unanswered sample again) gets the same answer.  Every decision
reads sample stamps or the node clock, which is simulation time with ``use_sim_time: true``;
only a cmd_vel without a stamp and the stall watchdog also read the wall clock.

One thread takes imu, odom, cmd_vel, the simulator's events and ``/clock`` straight from a
wait set (`twbmr_ros.ros.fastpath`); the executor in the main thread serves parameters,
``~/enable`` and the watchdog, which runs on the steady (wall) clock: with ``use_sim_time``
the node clock is the simulator's ``/clock``, which stops when the simulator stops.
"""

import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool, Header
from std_srvs.srv import SetBool

from ..core.controller import supervisor as core
from ..core.controller.supervisor import CONTROLLER_NODE_SETTINGS, ControllerNodeConfig
from ..core.settings import build
from ..ros.conversions import (diagnostics_msg, imu_sample, MessageError, odometry_sample,
                               paused_state, reset_event_stamp, twist_command,
                               wheel_rates_sample, wheel_torques_bytes)
from ..ros.descriptors import ParameterTable
from ..ros.fastpath import HotWait, NeverExecute
from ..ros.node_main import LogThrottle, run_node, STOPPING

NODE_NAME = 'twbmr_controller'
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
COMMAND_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
"""cmd_vel: stamped commands may come in a burst, ahead of time (none may be lost)."""
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
IDLE_WAIT = 0.1          # s of wall time: the longest wait, so that a stop is seen soon


def controller_node_config(values) -> ControllerNodeConfig:
    """Build the controller's configuration from its ROS parameter values by name."""
    return build(ControllerNodeConfig, values)


class ControllerNode(Node):
    """Balance the robot and track cmd_vel; see the module docstring."""

    def __init__(self):
        super().__init__(NODE_NAME)
        # First, so that a simulator sees this controller while its law loads (which may
        # take seconds: a law that imports torch).
        self._torque_pub = self.create_publisher(JointState, 'wheel_torques', RELIABLE)
        self._params = ParameterTable(self, CONTROLLER_NODE_SETTINGS, controller_node_config,
                                      self._on_config)
        # Designed and loaded once: the settings that shape it are read-only.
        self._controller = config = core.build_controller(self._params.config)
        self._params.report_unknown()
        for line in core.start_up_lines(config):
            self.get_logger().info(line)
        self._lock = threading.Lock()        # the state is the hot thread's and the executor's
        self._state = core.initial_controller(config)   # replaced, never mutated
        self._throttle = LogThrottle(self.get_logger())
        self._compute = (0, 0.0, 0.0, 0.0)  # samples, control work total/worst, answer total (s)
        self._stop = threading.Event()
        self.hot_group = NeverExecute()
        # Woken by imu, commands and events; at each wake every one is read, in this order,
        # so that a reset published before a sample is seen before it, and the odom of a
        # sample (published just before its imu) is there when the imu is answered.
        self._topics = [
            (Header, 'sim_reset', self._receiving(reset_event_stamp, 'sim_reset',
                                                  self._on_reset), RELIABLE),
            (Bool, 'sim_paused', self._receiving(paused_state, 'sim_paused', self._on_paused),
             LATCHED),
            (TwistStamped if config.cmd_vel_stamped else Twist, 'cmd_vel', self._receiving(
                lambda data: twist_command(data, self._controller.cmd_vel_stamped), 'cmd_vel',
                self._on_cmd_vel), COMMAND_QOS),
            (Odometry, 'odom', self._receiving(odometry_sample, 'odom', core.receive_odometry),
             RELIABLE),
            (Imu, 'imu', self._receiving(imu_sample, 'imu', self._on_imu), RELIABLE)]
        self._subscriptions_hot = [self._subscribe(*topic) for topic in self._topics]
        self._waited = (0, 1, 2, 4)         # all but odom, which comes with its imu
        if self._state.wants_wheels:
            self._subscribe_joint_states()
        self.create_service(SetBool, '~/enable', self._on_enable)
        # Wall-clock timers: they must keep running when /clock stops (module docstring).
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.05, self._watchdog, clock=steady)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.create_timer(1.0, lambda: self._throttle.flush(time.monotonic()), clock=steady)
        self._hot = self._hot_wait()
        self._thread = threading.Thread(target=self._run, name='control', daemon=True)

    def _subscribe(self, msg_type, topic, handler, qos):
        return self.create_subscription(msg_type, topic, lambda msg: None, qos, raw=True,
                                        callback_group=self.hot_group)

    def _subscribe_joint_states(self):
        """
        Take joint_states too (the encoders the estimator needs).

        It is read before the imu at each wake (it is published before it), so it goes in
        before the imu's subscription, which stays last.  Called before the wait set over
        the subscriptions is made (at start-up, or by the hot thread as it makes it again).
        """
        topic = (JointState, 'joint_states', self._receiving(
            wheel_rates_sample, 'joint_states', core.receive_wheels), RELIABLE)
        self._topics.insert(4, topic)
        self._subscriptions_hot.insert(4, self._subscribe(*topic))
        self._waited = (0, 1, 2, 5)         # joint_states, like odom, comes with its imu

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

    def _on_config(self, config):
        with self._lock:
            self._controller = core.with_settings(self._controller, config)

    def _log(self, level, key, text):
        """Log a line through the throttle: a repeated one at most once per WARN_PERIOD."""
        self._throttle.log(level, key, text, time.monotonic())

    def _call(self, function, *args, **kwargs):
        """Run a core function on the state (under the lock); publish and log its output."""
        started = time.perf_counter()
        with self._lock:
            self._state, output = function(self._controller, self._state, *args, **kwargs)
        computed = time.perf_counter()
        for stamp_ns, torques in output.answers:
            self._torque_pub.publish(wheel_torques_bytes(torques, stamp_ns))
        if output.infos:
            # The control work (from the sample to the torques) and the whole answer (with
            # the message and publish()), both in wall seconds.
            count, total, worst, total_answer = self._compute
            self._compute = (count + 1, total + computed - started,
                             max(worst, computed - started),
                             total_answer + time.perf_counter() - started)
        for level, key, text in output.logs:
            self._log(level, key, text)

    def _now_ns(self):
        return core.node_time(self._state, self.get_clock().now().nanoseconds)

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
                if self._state.wants_wheels and len(self._topics) == 5:
                    # (the topics and the wait set over them change together, between wakes:
                    # the messages of each slot are the types its handler decodes)
                    self._subscribe_joint_states()
                    self._hot.close()
                    self._hot = self._hot_wait()
                until = self._state.pending_until
                if until is None:
                    self._hot.wait(IDLE_WAIT, self._waited)
                else:       # an imu waits for its odom: wake for that too
                    left = until - time.monotonic()
                    self._hot.wait(min(IDLE_WAIT, left + 1e-3) if left > 0.0 else IDLE_WAIT)
                if self._clock_sub is not None:
                    self._read_clock()
                for index, topic in enumerate(self._topics):
                    self._drain(index, topic[2])
                self._call(core.poll, time.monotonic())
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

    def _drain(self, index, handler):
        while True:
            msg = self._hot.take(index)
            if msg is None:
                return
            handler(msg)

    def _receiving(self, decode, what, receive):
        """
        Return the handler of a topic: decode a message, then run ``receive`` on it.

        A message that cannot be decoded is dropped with a throttled warning naming what was
        wrong.  ``receive(config, state, value)`` is the core's function for the topic.
        """
        def handler(data):
            try:
                value = decode(data)
            except MessageError as err:
                self._log('warning', what, f'ignored a {what}: {err}')
                return
            self._call(receive, value)
        return handler

    def _on_cmd_vel(self, config, state, data):
        return core.receive_command(config, state, *data, self._now_ns(), time.monotonic())

    @staticmethod
    def _on_imu(config, state, imu):
        return core.receive_imu(config, state, imu, time.monotonic())

    @staticmethod
    def _on_reset(config, state, stamp_ns):
        return core.receive_reset(state, stamp_ns)

    @staticmethod
    def _on_paused(config, state, paused):
        return core.receive_paused(state, paused, time.monotonic())

    # ---- the executor thread ---------------------------------------------------------------
    def _on_enable(self, request, response):
        with self._lock:
            self._state, response.success, response.message = core.switch(
                self._controller, self._state, request.data)
        self._log('info' if response.success else 'warning', 'enable', response.message)
        return response

    def _watchdog(self):
        """Steady-clock timer: stale sensors on the node clock, a stall on the wall clock."""
        self._call(core.watchdog, self._now_ns(), time.monotonic())

    def _publish_diagnostics(self):
        state = self._state
        level, message = core.status(state)
        self._diag_pub.publish(diagnostics_msg(self.get_clock().now().nanoseconds, [(
            f'{self.get_fully_qualified_name()[1:]}: control', NODE_NAME, level, message,
            dict(core.status_values(state, self._compute),
                 log_lines_suppressed=str(self._throttle.suppressed))),
            (f'{self.get_fully_qualified_name()[1:]}: parameters', NODE_NAME,
             *self._params.diagnostic())]))


def main(args=None):
    """Run the controller node until SIGINT/SIGTERM; return the exit status."""
    return run_node(ControllerNode, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
