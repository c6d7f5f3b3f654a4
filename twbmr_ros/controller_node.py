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

The gains come from the core's `design_lqr` applied to the ``robot.*`` parameters at
start-up.  The node answers every IMU sample (event driven, paired with the odom sample of
the same stamp) with a ``wheel_torques`` message stamped with that sample's stamp.  Every
decision (cmd_vel timeout, ramps, stale sensors) reads sample stamps or the node clock, which
is simulation time with ``use_sim_time: true``.

The sensor watchdog and the diagnostics run on the steady (wall) clock, not the node clock:
with ``use_sim_time`` the node clock is the simulator's ``/clock``, which stops when the
simulator stops, and a timer on that clock would stop with it.  So the watchdog flags two
cases: no imu for ``sensor_timeout`` of node-clock time (the clock runs, the sensors do not),
and no imu for ``sensor_stall_timeout`` of wall time (the clock stopped too, e.g. the simulator
died; simulation time alone cannot see that).
"""

import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import SetBool

from .conversions import (MessageError, nanoseconds_from_stamp, stamp_from_nanoseconds,
                          twist_command, wheel_torques_msg)
from .core.control import (command_target, control_step, ControlDesignError,
                           controller_config_from_mapping, controller_settings,
                           ControllerState, design_lqr, InvalidImuError, measurement_from_imu,
                           schedule_command, select_command, ZERO_TORQUES)
from .core.params import (check_scalar, ParameterError, POSITIVE, robot_params_from_mapping,
                          robot_settings, Setting)
from .node_main import run_node
from .ros_params import ParameterTable

NODE_NAME = 'twbmr_controller'
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
WARN_PERIOD = 2.0        # s of wall time between two log lines about the same problem
ROS_NAMES = {'period': 'sample_period', 'command_timeout': 'cmd_vel_timeout'}
"""ROS parameter names of `ControllerConfig` fields where they differ from the field."""
DESIGN_FIELDS = ('q_pitch', 'q_velocity', 'q_pitch_rate', 'q_yaw_rate', 'q_velocity_integral',
                 'q_yaw_rate_integral', 'r_torque', 'period')
"""`ControllerConfig` fields that determine the LQR gains (read-only at run time)."""


def _controller_node_settings():
    # The weights and the period shape the gains, designed once at start-up; limits and
    # timeouts can change at run time.
    core = tuple(Setting(ROS_NAMES.get(s.name, s.name), s.default, s.unit, s.description,
                         s.rule, read_only=s.name in DESIGN_FIELDS)
                 for s in controller_settings())
    return robot_settings(read_only=True) + core + (
        Setting('cmd_vel_stamped', False, '', 'subscribe cmd_vel as geometry_msgs/'
                'TwistStamped instead of geometry_msgs/Twist', read_only=True),
        Setting('sensor_timeout', 0.1, 's', 'no imu (or no odom matching it) for this long: '
                'zero torque and an error until data returns', '> 0'),
        Setting('sensor_stall_timeout', 1.0, 's', 'no imu for this long of wall time, whatever '
                'the node clock says (with use_sim_time a stopped simulator also stops '
                '/clock): zero torque and an error until data returns', '> 0'),
        Setting('start_enabled', True, '', 'motors on at start (else wait for ~/enable)',
                read_only=True),
    )


CONTROLLER_NODE_SETTINGS = _controller_node_settings()
"""Every parameter of the controller node."""


class ControllerNodeConfig:
    """Validated node configuration: robot, controller config, gains and node options."""

    def __init__(self, values):
        self.robot = robot_params_from_mapping(values)
        self.control = controller_config_from_mapping(
            {field: values[ROS_NAMES.get(field, field)] for field in
             (s.name for s in controller_settings())})
        self.cmd_vel_stamped = bool(values['cmd_vel_stamped'])
        self.sensor_timeout = check_scalar('sensor_timeout', values['sensor_timeout'], POSITIVE)
        self.sensor_stall_timeout = check_scalar('sensor_stall_timeout',
                                                 values['sensor_stall_timeout'], POSITIVE)
        self.start_enabled = bool(values['start_enabled'])
        try:
            self.gains = design_lqr(self.robot, self.control)
        except ControlDesignError as err:
            raise ParameterError(f'no stabilising LQR for these parameters: {err}') from None


class ControllerNode(Node):
    """Balance the robot and track cmd_vel; see the module docstring and INTERFACE.md."""

    def __init__(self):
        super().__init__(NODE_NAME)
        started = time.perf_counter()
        self._params = ParameterTable(self, CONTROLLER_NODE_SETTINGS, ControllerNodeConfig,
                                      self._on_config)
        config = self._params.config
        self._config = config
        self.get_logger().info(
            f'LQR designed in {1e3 * (time.perf_counter() - started):.1f} ms for a '
            f'{config.control.period * 1e3:g} ms sample period; largest closed-loop '
            f'|eigenvalue| {max(abs(config.gains.closed_loop_eigenvalues)):.4f}')
        self._state = ControllerState()
        self._enabled = config.start_enabled
        self._fallen = False
        self._commands = ()          # ((time_ns, v, w), ...) newest last, replaced not mutated
        self._pending_imu = None     # (stamp_ns, ImuMeasurement) waiting for its odom
        self._odom = None            # (stamp_ns, velocity, yaw_rate)
        self._last_sample_ns = None
        self._last_sample_wall = None  # time.monotonic() of the last answered sample
        self._stale = False
        self._last_log = {}
        self._last_pitch = 0.0
        self._compute = (0, 0.0, 0.0, 0.0)  # samples, control work total/worst, answer total (s)

        self._torque_pub = self.create_publisher(JointState, 'wheel_torques', RELIABLE)
        self.create_subscription(Imu, 'imu', self._on_imu, RELIABLE)
        self.create_subscription(Odometry, 'odom', self._on_odom, RELIABLE)
        if config.cmd_vel_stamped:
            self.create_subscription(TwistStamped, 'cmd_vel', self._on_cmd_vel_stamped,
                                     RELIABLE)
        else:
            self.create_subscription(Twist, 'cmd_vel', self._on_cmd_vel, RELIABLE)
        self.create_service(SetBool, '~/enable', self._on_enable)
        # Wall-clock timers: they must keep running when /clock stops (module docstring).
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.02, self._watchdog, clock=steady)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)

    def _on_config(self, config):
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
        return self.get_clock().now().nanoseconds

    # ---- inputs ------------------------------------------------------------------------
    def _store_command(self, twist, stamp_ns):
        try:
            v, w = twist_command(twist)
        except MessageError as err:
            self._log_throttled('cmd_vel', 'warning', f'ignored a cmd_vel: {err}')
            return
        self._commands = schedule_command(self._commands, stamp_ns, v, w)

    def _on_cmd_vel(self, msg):
        self._store_command(msg, self._now_ns())

    def _on_cmd_vel_stamped(self, msg):
        stamp_ns = nanoseconds_from_stamp(msg.header.stamp)
        now_ns = self._now_ns()
        if stamp_ns <= 0:
            stamp_ns = now_ns       # an unstamped TwistStamped counts from its arrival
        elif now_ns > 0:
            offset = (stamp_ns - now_ns) * 1e-9
            timeout = self._config.control.command_timeout
            if abs(offset) > timeout:
                # Without this a command stamped on another clock (wall time against
                # simulation time) would never become active, silently.
                self._log_throttled(
                    'cmd_vel_stamp', 'warning',
                    f'ignored a cmd_vel: its stamp {stamp_ns * 1e-9:.3f} s is {offset:+.3f} s '
                    f'from the node clock ({now_ns * 1e-9:.3f} s), more than cmd_vel_timeout '
                    f'{timeout} s; stamp it with the clock of this node (use_sim_time '
                    f'{self.get_parameter("use_sim_time").value}) or leave it zero')
                return
        self._store_command(msg.twist, stamp_ns)

    def _on_odom(self, msg):
        twist = msg.twist.twist
        v, w = twist.linear.x, twist.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self._log_throttled('odom', 'warning', f'ignored an odom with non-finite twist '
                                f'(linear.x = {v}, angular.z = {w})')
            return
        self._odom = (nanoseconds_from_stamp(msg.header.stamp), v, w)
        self._try_answer()

    def _on_imu(self, msg):
        q, w = msg.orientation, msg.angular_velocity
        try:
            measurement = measurement_from_imu((q.x, q.y, q.z, q.w), (w.x, w.y, w.z))
        except InvalidImuError as err:
            self._log_throttled('imu', 'warning', f'ignored an imu sample: {err}')
            return
        if self._pending_imu is not None:
            self._answer(*self._pending_imu)      # its odom never came: use the latest one
        self._pending_imu = (nanoseconds_from_stamp(msg.header.stamp), measurement)
        self._try_answer()

    def _try_answer(self):
        if self._pending_imu is not None and self._odom is not None \
                and self._odom[0] >= self._pending_imu[0]:
            self._answer(*self._pending_imu)

    def _on_enable(self, request, response):
        if request.data:
            # Refused whenever the last pitch is beyond fall_angle, latched or not: the robot
            # may also have fallen while disabled.
            pitch = self._last_pitch
            if abs(pitch) > self._config.control.fall_angle:
                response.success = False
                response.message = (f'not enabled: pitch {pitch:+.3f} rad is beyond '
                                    f'fall_angle {self._config.control.fall_angle} rad; '
                                    'stand the robot up first')
                self.get_logger().warning(response.message)
                return response
            self._fallen = False
            self._enabled = True
            self._state = ControllerState()
            response.message = 'enabled: balancing'
        else:
            self._enabled = False
            response.message = 'disabled: zero torque'
        self.get_logger().info(response.message)
        response.success = True
        return response

    # ---- the control law -------------------------------------------------------------
    def _publish(self, torques, stamp_ns):
        self._torque_pub.publish(wheel_torques_msg(torques, stamp_from_nanoseconds(stamp_ns)))

    def _answer(self, stamp_ns, imu):
        started = time.perf_counter()
        self._pending_imu = None
        config = self._config
        control = config.control
        self._last_pitch = imu.pitch
        odom = self._odom
        timeout_ns = int(config.sensor_timeout * 1e9)
        if odom is None or abs(stamp_ns - odom[0]) > timeout_ns:
            self._log_throttled('odom_stale', 'error', 'no odom within sensor_timeout of the '
                                'imu sample: zero torque')
            self._publish(ZERO_TORQUES, stamp_ns)
            return
        if self._stale:
            self._stale = False
            self._state = ControllerState()
            self.get_logger().info('sensors are back: balancing again')
        previous = self._last_sample_ns
        self._last_sample_ns = stamp_ns
        self._last_sample_wall = time.monotonic()
        dt = control.period if previous is None else (stamp_ns - previous) * 1e-9
        dt = min(max(dt, 0.0), 4.0 * control.period)
        if abs(imu.pitch) > control.fall_angle and not self._fallen:
            self._fallen = True     # latched, enabled or not, until ~/enable true
            self.get_logger().error(
                f'fallen: |pitch| = {abs(imu.pitch):.3f} rad > fall_angle '
                f'{control.fall_angle} rad; motors off until the pitch is back and ~/enable '
                'is called with true')
        if not self._enabled or self._fallen:
            self._state = ControllerState()
            self._publish(ZERO_TORQUES, stamp_ns)
            return
        measurement = (imu.pitch, odom[1], imu.pitch_rate, odom[2])
        target = self._target(stamp_ns, control.command_timeout)
        state, torques, _ = control_step(config.gains, control, self._state, measurement,
                                         target, dt)
        computed = time.perf_counter()
        self._state = state
        self._publish(torques, stamp_ns)
        # The control work (from the sample to the torques) and the whole answer (with the
        # message and publish()), both in wall seconds.
        count, total, worst, total_answer = self._compute
        self._compute = (count + 1, total + computed - started, max(worst, computed - started),
                         total_answer + time.perf_counter() - started)

    def _target(self, stamp_ns, timeout):
        active, self._commands = select_command(self._commands, stamp_ns)
        if active is None:
            return (0.0, 0.0)
        return command_target(active[1:], active[0] * 1e-9, stamp_ns * 1e-9, timeout)

    def _publish_diagnostics(self):
        count, total, worst, total_answer = self._compute
        status = DiagnosticStatus(name=f'{NODE_NAME}: control', hardware_id='twbmr_controller')
        if self._fallen or self._stale:
            status.level = DiagnosticStatus.ERROR
            status.message = 'fallen' if self._fallen else 'sensors stale'
        else:
            status.level = DiagnosticStatus.OK if self._enabled else DiagnosticStatus.WARN
            status.message = 'balancing' if self._enabled else 'disabled'
        values = {'enabled': str(self._enabled).lower(), 'fallen': str(self._fallen).lower(),
                  'samples': str(count),
                  'compute_time_mean_us': f'{1e6 * total / count:.1f}' if count else 'n/a',
                  'compute_time_max_us': f'{1e6 * worst:.1f}' if count else 'n/a',
                  'answer_time_mean_us': f'{1e6 * total_answer / count:.1f}' if count
                  else 'n/a',
                  'v_ref': f'{self._state.v_ref:+.3f}', 'w_ref': f'{self._state.w_ref:+.3f}'}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def _watchdog(self):
        """Steady-clock timer: flag stale sensors on the node clock or on the wall clock."""
        last = self._last_sample_ns
        if last is None:
            return                  # nothing received yet: nothing to watch
        config = self._config
        now_ns = self._now_ns()
        clock_age = (now_ns - last) * 1e-9
        wall_age = time.monotonic() - self._last_sample_wall
        if now_ns > 0 and clock_age > config.sensor_timeout:
            text = (f'no imu for {clock_age:.3f} s (sensor_timeout {config.sensor_timeout} s): '
                    'zero torque')
        elif wall_age > config.sensor_stall_timeout:
            text = (f'no imu for {wall_age:.3f} s of wall time (sensor_stall_timeout '
                    f'{config.sensor_stall_timeout} s) while the node clock moved only '
                    f'{max(clock_age, 0.0):.3f} s: is the simulator (the source of imu and '
                    '/clock) running? zero torque')
        else:
            return
        self._stale = True
        self._log_throttled('imu_stale', 'error', text)
        self._publish(ZERO_TORQUES, max(now_ns, 0))


def main(args=None):
    """Run the controller node until SIGINT/SIGTERM; return the exit status."""
    return run_node(ControllerNode, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
