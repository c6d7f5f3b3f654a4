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
The ``twbmr_simulator`` node: integrates one or several robots and publishes what they sense.

A physics thread runs the core's `physics_step` for every robot at ``physics_rate`` and, at
every sample, publishes ``/clock``, each robot's ``odom``, ``imu``, ``joint_states`` and one
``/tf`` message, all stamped with the simulation time of the state they carry (serialized
once per message from templates, `twbmr_ros.ros.conversions`).  It takes the controllers'
``wheel_torques`` itself from a wait set (`twbmr_ros.ros.fastpath`): in lockstep it waits for
every robot's answer to a sample, in real time it sleeps until the next sample is due and
wakes for each command, which takes effect from the next physics step.  The executor in the
main thread serves parameters, services and the other subscriptions.

Several robots (parameter ``robots``) share one simulation time and one ``/clock``; each has
its own namespace ``<name>/`` for topics and services and its own frames ``<name>/...``.
"""

import math
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool, Header, String
from std_srvs.srv import SetBool, Trigger

from ..core.physics.description import robot_description
from ..core.physics.model import Dynamics
from ..core.physics.sensing import (imu_covariances, initial_sensor_state, robot_generators,
                                    sample_imu, sample_wheels)
from ..core.physics.simulation import (initial_simulation, physics_step, robot_configs,
                                       ROBOT_SETTINGS, sensor_reading,
                                       simulator_config_from_mapping, SIMULATOR_SETTINGS,
                                       TimedInput)
from ..ros.conversions import (clock_bytes, description_msg, MessageError, paused_msg,
                               reset_event_msg, SensorEncoder, tf_message_type,
                               TransformEncoder, wheel_torques_sample)
from ..ros.fastpath import HotWait, NeverExecute
from ..ros.node_main import run_node, STOPPING
from ..ros.parameters import ParameterTable

NODE_NAME = 'twbmr_simulator'
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Sensors: reliable, and a history deep enough that a subscriber (a recorder) falling behind
# for a moment at several times real time loses nothing.
SENSOR_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # as TimeSource
WARN_PERIOD = 2.0        # s of wall time between two warnings about the same problem
RESEND_PERIOD = 0.25     # s of wall time before an unanswered sample is published again
RESYNC_LAG = 0.25        # s of wall time behind schedule after which pacing starts afresh
IDLE_WAIT = 0.1          # s of wall time: the longest sleep, so that a stop is seen soon
STEP_WAIT = 10.0         # s of wall time ~/step waits for the step to be done
PAUSED_REPUBLISH = 0.5   # s of wall time between two publications of the paused state


def realism(config) -> str:
    """Return which sensor and motor models are on, for the start-up line."""
    imu, sensors = config.sensors.imu, config.sensors
    models = [name for name, on in (
        ('IMU noise', imu.noisy), ('IMU bias', any(imu.gyro_bias) or any(imu.accel_bias)),
        ('IMU lever arm', any(imu.position)),
        ('no IMU orientation', not imu.publish_orientation),
        (f'{sensors.encoder.counts_per_revolution}-count encoders',
         sensors.encoder.counts_per_revolution),
        (f'sensor delay {sensors.latency.sensor_delay} periods', sensors.latency.sensor_delay),
        ('DC motors', config.motor.enabled)) if on]
    if models:
        models.append(f'noise_seed {sensors.noise_seed}')
    return ', '.join(models) or 'exact sensors, ideal torque'


class Robot:
    """One simulated robot: its configuration, ROS endpoints and the physics thread's state."""

    def __init__(self, node, name, config, rng):
        self.name = name
        self.prefix = f'{name}/' if name else ''
        self.label = f'{name}/{NODE_NAME}' if name else node.get_fully_qualified_name()[1:]
        self.rng = rng                       # this robot's own random stream (noise_seed)
        self.configure(config)
        self.sim = initial_simulation(config)
        self.sensing = self.initial_sensing()
        self.awaited_ns = -1                 # stamp of the last imu published (lockstep)
        self.saturation = (0, 0)             # physics steps with a saturated motor, all steps
        self.saturation_mark = (0, 0)        # the same at the last diagnostics
        self.command = TimedInput()          # in force over the physics steps
        self.answer = None                   # (torques, stamp ns) newest taken, not yet used
        self.answered_ns = -1                # stamp of the newest command taken
        self.disturbance = TimedInput()
        self.pending_disturbance = None      # set by the executor thread, taken by physics
        self.fall_logged = False
        self.reading = None                  # the last published SensorReading
        topic = self.prefix
        self.odom_pub = node.create_publisher(Odometry, topic + 'odom', SENSOR_QOS)
        self.imu_pub = node.create_publisher(Imu, topic + 'imu', SENSOR_QOS)
        self.joint_pub = node.create_publisher(JointState, topic + 'joint_states', SENSOR_QOS)
        self.reset_pub = node.create_publisher(Header, topic + 'sim_reset', RELIABLE)
        self.paused_pub = node.create_publisher(Bool, topic + 'sim_paused', LATCHED)
        self.description_pub = node.create_publisher(String, topic + 'robot_description',
                                                     LATCHED)
        self.torque_sub = node.create_subscription(
            JointState, topic + 'wheel_torques', lambda data: None, RELIABLE, raw=True,
            callback_group=node.hot_group)
        node.create_subscription(JointState, topic + 'disturbance_torques', self.on_disturbance,
                                 RELIABLE, raw=True)
        self.wheel_odom_pub = node.create_publisher(Odometry, topic + 'wheel_odom', SENSOR_QOS)
        self._node = node

    def configure(self, config):
        """Take a (new) configuration: dynamics and the message templates follow it."""
        self.config = config
        self.dynamics = Dynamics(config.robot, config.model)
        self.encoder = SensorEncoder(config.frames, imu_covariances(
            config.sensors.imu, config.physics_rate / config.steps_per_imu))

    def initial_sensing(self):
        """Return the sensors at the initial state (at start-up and after a reset)."""
        start = self.config.start
        return initial_sensor_state(self.config.sensors, self.rng, self.config.imu_per_publish,
                                    (start.x, start.y, start.yaw))

    def on_disturbance(self, data):
        try:
            _, torques = wheel_torques_sample(data, 'disturbance_torques')
        except MessageError as err:
            self._node.warn_throttled('disturbance', f'dropped a disturbance_torques message: '
                                      f'{err}')
            return
        self.pending_disturbance = (torques, time.monotonic())

    def publish_description(self):
        config, frames = self.config, self.config.frames
        self.description_pub.publish(description_msg(robot_description(
            config.robot, frame_prefix=frames.frame_prefix, base_frame=frames.base_frame,
            imu_frame=frames.imu_frame, max_wheel_torque=config.max_wheel_torque)))

    def has_controller(self):
        return self.torque_sub.get_publisher_count() > 0


class SimulatorNode(Node):
    """Simulate the robots; see the module docstring."""

    def __init__(self):
        super().__init__(NODE_NAME)
        self.hot_group = NeverExecute()
        self._last_warning = {}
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
        generators = robot_generators(self._config.sensors.noise_seed, len(configs))
        self.robots = [Robot(self, name, config, rng)
                       for (name, config), rng in zip(configs, generators)]
        self._pending_configs = None
        self._requests = threading.Condition()  # guards the fields below (executor thread)
        self._reset_requested = set()
        self._paused = self._config.start_paused
        self._steps_requested = 0
        self._steps_done = 0
        self._stop = threading.Event()
        self._stats = {'overruns': 0, 'resyncs': 0, 'lockstep_waits': 0,
                       'lockstep_timeouts': 0, 'resends': 0}
        self._step = 0
        self._diag_mark = (time.monotonic(), 0)
        self._clock_yielded = False     # another simulator owns /clock (set once, kept)
        self._clock_pub = None
        if self._config.publish_clock:
            self._clock_pub = self.create_publisher(Clock, '/clock', CLOCK_QOS)
        self._tf_pub = None
        tf_message = tf_message_type()      # None: no tf2_msgs, the simulator runs without /tf
        if self._config.publish_tf and tf_message is not None:
            self._tf_pub = self.create_publisher(tf_message, '/tf', SENSOR_QOS)
            self._tf_encoder = TransformEncoder(tf_message,
                                                [r.config.frames for r in self.robots])
        elif self._config.publish_tf:
            self.get_logger().warning('/tf is off: tf2_msgs is not installed here (install '
                                      'ros-jazzy-tf2-msgs); the simulator runs on without it')
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/pause', self._on_pause)
        self.create_service(Trigger, '~/step', self._on_step)
        for robot in self.robots:
            if robot.name:
                self.create_service(Trigger, f'{robot.prefix}reset',
                                    lambda request, response, name=robot.name:
                                    self._on_reset(request, response, name))
            robot.publish_description()
        self._hot = HotWait(self, [robot.torque_sub for robot in self.robots])
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(1.0, self._check_clock)
        self._thread = threading.Thread(target=self._run, name='physics', daemon=True)
        self._log_start()

    # ---- configuration (executor thread) ----------------------------------------------
    def _build(self, values):
        config = simulator_config_from_mapping(values)
        return config, robot_configs(config, values)

    def _on_config(self, built):
        config, configs = built
        self._config = config
        self._pending_configs = configs
        self._hot.wake()
        self.get_logger().info('parameters updated')

    def _log_start(self):
        config = self._config
        files = [sys.argv[i + 1] for i, arg in enumerate(sys.argv[:-1])
                 if arg == '--params-file']
        pacing = 'lockstep' if config.lockstep else 'free running'
        speed = ('as fast as possible' if config.real_time_factor <= 0.0
                 else f'real_time_factor {config.real_time_factor:g}')
        names = ', '.join(r.name for r in self.robots if r.name) or 'one robot'
        imu_rate = config.physics_rate / config.steps_per_imu
        imu = f', imu at {imu_rate:g} Hz' if config.imu_per_publish > 1 else ''
        self.get_logger().info(
            f'simulating {names} ({", ".join(sorted({r.config.model for r in self.robots}))} '
            f'model) at {config.physics_rate:g} Hz, sensors at {config.publish_rate:g} Hz'
            f'{imu}, {pacing}, {speed}; sensors and motors: {realism(config)}; robot '
            f'parameters from {", ".join(files) if files else "the defaults"}'
            + ('; starting paused' if config.start_paused else ''))

    def warn_throttled(self, key, text):
        """Warn about a problem, at most once per WARN_PERIOD for the same problem."""
        now = time.monotonic()
        key = (key, text)       # a different problem is reported at once, a repeat is not
        if now - self._last_warning.get(key, -math.inf) >= WARN_PERIOD:
            if len(self._last_warning) >= 64:
                self._last_warning = {k: t for k, t in self._last_warning.items()
                                      if now - t < WARN_PERIOD}
            self._last_warning[key] = now
            self.get_logger().warning(text)

    def _other_clocks(self):
        """Return the other nodes that publish /clock in this domain, as 'namespace/name'."""
        me = (self.get_namespace(), self.get_name())
        return sorted({(info.node_namespace, info.node_name)
                       for info in self.get_publishers_info_by_topic('/clock')} - {me})

    def _clock_conflict_text(self, others):
        names = ', '.join(f'{ns.rstrip("/")}/{name}' for ns, name in others)
        return (f'another node publishes /clock in this ROS domain ({names}); two '
                'simulation times would corrupt the time of every node: this simulator '
                'does not publish /clock.  To simulate several robots with one simulation '
                'time, run one simulator with the robots parameter (robots: [robot1, '
                'robot2]); else give this simulator its own ROS_DOMAIN_ID, or set '
                'publish_clock: false')

    def _check_clock(self):
        """Timer: with two /clock publishers, the one later by (namespace, name) yields."""
        if self._clock_yielded or not self._config.publish_clock:
            return
        others = self._other_clocks()
        if others and min(others) < (self.get_namespace(), self.get_name()):
            self._yield_clock(others)
        elif others:
            self.warn_throttled('clock', f'another node publishes /clock as well: '
                                f'{others}; it should stop (it is told why in its log)')

    # ---- services (executor thread) -----------------------------------------------------
    def _on_reset(self, request, response, name=None):
        with self._requests:
            self._reset_requested.update(
                r.name for r in self.robots if name is None or r.name == name)
        self._hot.wake()
        response.success = True
        response.message = 'reset to the initial state at the next sample'
        return response

    def _on_pause(self, request, response):
        with self._requests:
            self._paused = bool(request.data)
            if not self._paused:
                self._steps_requested = self._steps_done
            self._requests.notify_all()
        self._hot.wake()
        response.success = True
        response.message = 'paused' if request.data else 'running'
        return response

    def _on_step(self, request, response):
        with self._requests:
            if not self._paused:
                response.success = False
                response.message = ('the simulation is running: pause it first '
                                    '(~/pause true); ~/step advances a paused simulation')
                return response
            self._steps_requested += 1
            target = self._steps_requested
            self._hot.wake()
            done = self._requests.wait_for(
                lambda: self._steps_done >= target or not self._paused
                or self._stop.is_set(), STEP_WAIT)
        period = 1.0 / self._config.publish_rate
        now = self._step / self._config.physics_rate
        response.success = bool(done) and self._steps_done >= target
        response.message = (f'stepped {period:g} s to t = {now:.3f} s' if response.success
                            else 'the step did not complete')
        return response

    def _publish_diagnostics(self):
        config = self._config
        now = time.monotonic()
        wall0, step0 = self._diag_mark
        step = self._step
        self._diag_mark = (now, step)
        measured = (step - step0) / config.physics_rate / max(now - wall0, 1e-9)
        statuses = []
        for robot in self.robots:
            sim = robot.sim
            status = DiagnosticStatus(name=f'{robot.label}: simulation',
                                      hardware_id='twbmr_sim')
            status.level = DiagnosticStatus.ERROR if sim.fallen else DiagnosticStatus.OK
            status.message = 'fallen: lying on the ground' if sim.fallen else 'upright'
            values = {
                'simulation_time': f'{step / config.physics_rate:.3f}',
                'real_time_factor_target': f'{config.real_time_factor:g}',
                'real_time_factor_measured': f'{measured:.3f}',
                'model': robot.config.model, 'lockstep': str(config.lockstep).lower(),
                'paused': str(self._paused).lower(), 'pitch': f'{sim.state.pitch:+.4f}',
                'fallen': str(sim.fallen).lower(),
                'controller': str(robot.has_controller()).lower()}
            if robot.config.motor.enabled:
                (saturated, steps), (saturated0, steps0) = robot.saturation, robot.saturation_mark
                robot.saturation_mark = robot.saturation
                window = steps - steps0
                values['motor_saturated_share'] = (
                    f'{(saturated - saturated0) / window:.4f}' if window else 'n/a')
                values['motor_saturated_share_total'] = (f'{saturated / steps:.4f}' if steps
                                                         else 'n/a')
            values.update({k: str(v) for k, v in self._stats.items()})
            status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
            statuses.append(status)
        msg = DiagnosticArray(status=statuses)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
            config.step_nanoseconds(step), 1_000_000_000)
        self._diag_pub.publish(msg)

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

    def _stamp(self, step):
        return self._config.step_nanoseconds(step)

    def _take_messages(self, ready, next_step):
        """Take the commands that arrived; each is in force from physics step ``next_step``."""
        for arrival in self._take_arrivals(ready):
            self._apply(arrival, next_step)

    def _take_arrivals(self, ready):
        """Return ``(received [monotonic s], robot, torques or None, disturbance or None)``."""
        arrivals = []
        for index in ready:
            robot = self.robots[index]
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
                robot.answered_ns = max(robot.answered_ns, stamp_ns)
                arrivals.append((taken[1], index, (torques, stamp_ns), None))
        for index, robot in enumerate(self.robots):
            pending = robot.pending_disturbance
            if pending is not None:
                robot.pending_disturbance = None
                arrivals.append((pending[1], index, None, pending[0]))
        arrivals.sort(key=lambda arrival: arrival[0])
        return arrivals

    def _apply(self, arrival, next_step):
        """Put a command or disturbance in force from ``next_step`` (lockstep: hold answers)."""
        _, index, answer, disturbance = arrival
        robot = self.robots[index]
        if answer is not None:
            if self._config.lockstep:
                if robot.answer is None or answer[1] >= robot.answer[1]:
                    robot.answer = answer       # an answer to an older sample comes too late
            else:
                robot.command = TimedInput(answer[0], next_step)
        if disturbance is not None:
            robot.disturbance = TimedInput(disturbance, next_step)

    def _poll(self, next_step):
        self._take_messages(range(len(self.robots)), next_step)

    def _yield_clock(self, others):
        """Stop publishing /clock for good: another simulator in the domain owns it."""
        self._clock_yielded = True
        self.get_logger().error(self._clock_conflict_text(others))

    def _send_clock(self, stamp):
        """
        Publish /clock ``stamp`` if this simulator publishes it (physics thread).

        The publisher follows ``publish_clock`` and is destroyed once the simulator yielded,
        so that tools see one /clock publisher in the domain.
        """
        wanted = self._config.publish_clock and not self._clock_yielded
        if wanted and self._clock_pub is None:
            self._clock_pub = self.create_publisher(Clock, '/clock', CLOCK_QOS)
        elif not wanted and self._clock_pub is not None:
            self.destroy_publisher(self._clock_pub)
            self._clock_pub = None
        if self._clock_pub is not None:
            self._clock_pub.publish(clock_bytes(stamp))

    def _publish_sample(self, step, clock=True):
        """
        Measure and publish the sample of physics step ``step`` (an IMU sample boundary).

        Every IMU sample: imu.  Every publish period also odom and /tf (the exact state),
        joint_states and wheel_odom (measured), all late by ``sensor_delay`` publish periods
        and stamped with the instant they describe.  Odometry goes out before the imu of the
        same stamp: a controller that pairs them finds it there.  A sample already measured
        (a pause) is published again unchanged.
        """
        config = self._config
        stamp = self._stamp(step)
        if clock and step % config.steps_per_clock == 0:
            self._send_clock(stamp)
        full = step % config.steps_per_publish == 0
        for robot in self.robots:
            if robot.reading is None or robot.reading[0] != step:
                self._measure(robot, step, full)
            _, imu, wheels = robot.reading
            if full:
                self._publish_wheels(robot, wheels)
            robot.awaited_ns = self._stamp(imu.step)
            robot.imu_pub.publish(robot.encoder.imu_measured(imu, robot.awaited_ns))
        if full and self._tf_pub is not None:
            self._tf_pub.publish(self._tf_encoder.transforms(
                [r.reading[2].truth for r in self.robots], self._stamp(
                    self.robots[0].reading[2].step)))

    def _publish_wheels(self, robot, wheels):
        """Publish odom, joint_states and wheel_odom of one (delayed) wheel sample."""
        stamp = self._stamp(wheels.step)
        robot.odom_pub.publish(robot.encoder.odom(wheels.truth, stamp))
        robot.joint_pub.publish(robot.encoder.joint_states_measured(wheels, stamp))
        robot.wheel_odom_pub.publish(robot.encoder.wheel_odom(wheels, stamp))

    def _measure(self, robot, step, full):
        """Run the sensor models of ``robot`` at ``step``: ``robot.reading`` is the result."""
        config = robot.config
        reading = sensor_reading(robot.dynamics, robot.sim)
        robot.sensing, imu = sample_imu(config.sensors, robot.sensing, reading, step,
                                        config.steps_per_imu / config.physics_rate)
        wheels = robot.reading[2] if robot.reading is not None else None
        if full:
            robot.sensing, wheels = sample_wheels(config.sensors, config.robot, robot.sensing,
                                                  reading, step, 1.0 / config.publish_rate)
        robot.reading = (step, imu, wheels)

    def _republish(self, robots):
        """Publish the current sample of ``robots`` again (its imu, and odom with it)."""
        for robot in robots:
            _, imu, wheels = robot.reading
            self._publish_wheels(robot, wheels)
            robot.imu_pub.publish(robot.encoder.imu_measured(imu, self._stamp(imu.step)))

    def _integrate(self, step):
        """Take physics step ``step`` -> ``step + 1`` for every robot; log new falls."""
        for robot in self.robots:
            sim = physics_step(robot.dynamics.co, robot.config.step_limits, robot.sim,
                               robot.command, robot.disturbance)
            robot.sim = sim
            if robot.config.motor.enabled:
                saturated, steps = robot.saturation
                robot.saturation = (saturated + bool(sim.saturated[0] or sim.saturated[1]),
                                    steps + 1)
            if sim.fallen and not robot.fall_logged:
                robot.fall_logged = True
                self.get_logger().error(
                    f'{robot.name or "the robot"} fell at t = '
                    f'{sim.step / self._config.physics_rate:.3f} s (pitch '
                    f'{sim.state.pitch:+.3f} rad): it lies on the ground until ~/reset')
        self._step = step + 1
        config = self._config
        if (step + 1) % config.steps_per_clock == 0 and (
                step + 1) % config.steps_per_publish != 0:
            self._send_clock(self._stamp(step + 1))

    def _await_answers(self, step, deadline=None, everyone=False):
        """
        Wait until the robots answered sample ``step``; True if all did.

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
            # Each robot's controller answers the imu it was sent (sensor_delay: older).
            waiting = [r for r in self.robots if r.answered_ns < r.awaited_ns
                       and (everyone or r.has_controller())]
            if not waiting or self._reset_requested:
                return True
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                return False
            if now >= resend:
                self._stats['resends'] += 1
                self._republish(self.robots)
                resend = now + RESEND_PERIOD
            until = min(resend, deadline if deadline is not None else resend)
            self._take_messages(self._hot.wait(min(until - now, IDLE_WAIT)), step + 1)
        return False

    def _start_up(self):
        """
        Publish the first sample and wait for the controllers to answer it (bounded).

        /clock comes once the wait is over, from a simulator that found no other /clock
        publisher in its domain by then.
        """
        self._publish_sample(0, clock=False)
        self._publish_paused(self._paused)
        timeout = self._config.startup_timeout
        try:
            if timeout <= 0.0:
                self.get_logger().info('starting at once (startup_timeout 0)')
            else:
                self._await_controllers(timeout)
        finally:
            others = self._other_clocks()
            if self._config.publish_clock and others and not self._clock_yielded:
                self._yield_clock(others)
            self._send_clock(0)

    def _await_controllers(self, timeout):
        started = time.monotonic()
        if self._await_answers(0, started + timeout, everyone=True):
            self.get_logger().info(
                "every robot's controller answered the first sample after "
                f'{time.monotonic() - started:.2f} s: starting')
        elif not self._stop.is_set():
            missing = [r.name or 'the robot' for r in self.robots if r.answered_ns < 0]
            self.get_logger().warning(
                f'no controller answered the first sample of {", ".join(missing)} within '
                f'startup_timeout {timeout:g} s: starting without')

    def _publish_paused(self, paused):
        for robot in self.robots:
            robot.paused_pub.publish(paused_msg(paused))

    def _boundary(self, step):
        """At a sample boundary: new parameters and resets, before the sample is published."""
        configs, self._pending_configs = self._pending_configs, None
        if configs is not None:
            for robot, (_, config) in zip(self.robots, configs):
                robot.configure(config)
                robot.publish_description()
        with self._requests:
            names, self._reset_requested = self._reset_requested, set()
        for robot in self.robots:
            if robot.name in names:
                robot.sim = initial_simulation(robot.config, step)
                robot.sensing = robot.initial_sensing()
                robot.reading = None            # measured again from the reset state
                robot.command, robot.disturbance = TimedInput(), TimedInput()
                robot.answer = None
                robot.pending_disturbance = None
                robot.fall_logged = False
                robot.reset_pub.publish(reset_event_msg(self._stamp(step),
                                                        robot.config.frames.odom))
                self.get_logger().info(f'{robot.name or "the robot"}: reset to the initial '
                                       f'state at t = {step / self._config.physics_rate:.3f} s')
        return bool(names)

    def _hold(self, step):
        """
        While paused (and no ~/step is due), wait; True when a step was requested.

        The paused sample (and /clock, unchanged) is published again every
        `PAUSED_REPUBLISH`, so that a tool that joins while paused sees the robot.
        """
        announced = False
        republish = time.monotonic() + PAUSED_REPUBLISH
        while not self._stop.is_set():
            with self._requests:
                if not self._paused:
                    if announced:
                        self._publish_paused(False)
                    return False
                if self._steps_requested > self._steps_done:
                    return True
            if not announced:
                announced = True
                self._publish_paused(True)
            now = time.monotonic()
            if self._boundary(step) or now >= republish:
                republish = now + PAUSED_REPUBLISH
                self._publish_sample(step)
            self._poll(step)
            self._hot.wait(IDLE_WAIT)
        return False

    def _loop(self):
        self._start_up()
        step, anchor, stepping = 0, None, False
        while not self._stop.is_set():
            config = self._config
            # Sample `step` is published; in lockstep its answers are awaited.
            if config.lockstep:
                self._stats['lockstep_waits'] += 1
                if not self._await_answers(step) and not self._stop.is_set():
                    self._stats['lockstep_timeouts'] += 1
                    if self._stats['lockstep_timeouts'] == 1:
                        self.get_logger().warning(
                            f'lockstep: no wheel_torques answering t = '
                            f'{self._stamp(step) * 1e-9:.3f} s within lockstep_timeout '
                            f'{config.lockstep_timeout} s; going on with the last command: '
                            'this run is no longer reproducible (warned once; counted in '
                            '/diagnostics as lockstep_timeouts)')
            else:
                self._poll(step)
            if step % config.steps_per_publish == 0:
                # Pause and ~/step act on publish periods (of one or several IMU samples).
                if stepping:
                    stepping = False
                    with self._requests:
                        self._steps_done += 1
                        self._requests.notify_all()
                with self._requests:
                    paused = self._paused
                stepping = paused and self._hold(step)
                if paused:
                    anchor = None
            if self._stop.is_set():
                break
            anchor = self._period(step, config.steps_per_imu, anchor, config)
            step += config.steps_per_imu
            if step % config.steps_per_publish == 0:
                self._boundary(step)        # resets and new parameters: at publish periods
            self._publish_sample(step)

    def _period(self, step, count, anchor, config):
        """Integrate ``count`` physics steps from ``step``, paced; return the pacing anchor."""
        end, k = step + count, step
        if config.lockstep:
            self._integrate(k)          # the answer to sample `step` acts from step + 1 on
            for robot in self.robots:
                if robot.answer is not None:
                    robot.command = TimedInput(robot.answer[0], k + 1)
                    robot.answer = None
            k += 1
        rtf = config.real_time_factor
        if rtf <= 0.0:
            while k < end:
                self._integrate(k)
                k += 1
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
            self._integrate(k)
        for arrival in arrivals:
            self._apply(arrival, end)
        if now - due_end > step_wall:
            self._stats['overruns'] += 1
        return anchor


def main(args=None):
    """Run the simulator node until SIGINT/SIGTERM; return the exit status."""
    return run_node(SimulatorNode, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
