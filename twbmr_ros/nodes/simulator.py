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
from ..core.engine import (Engine, INCORRECT, OK, PAUSED, PLAYING, realism, simulation_status,
                           unanswered_note)
from ..core.physics.simulation import (robot_configs, ROBOT_SETTINGS,
                                       simulator_config_from_mapping, SIMULATOR_SETTINGS)
from ..core.simulation_loop import SimulationLoop
from ..ros.conversions import (diagnostics_msg, MessageError, paused_msg, reset_event_msg,
                               SIMULATION_HARDWARE_ID, tf_message_type, TransformEncoder,
                               wheel_torques_sample)
from ..ros.fastpath import HotWait, NeverExecute
from ..ros.node_main import LogThrottle, run_node, STOPPING
from ..ros.parameter_table import ParameterTable
from ..ros.standard import standard_types

QUIT_GRACE = 0.5         # s of wall time between a quit request and the end (its answer goes out)
EXECUTOR_THREADS = 4     # the executor's threads: steps and resets waiting block none of the rest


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
        self.robots = [RobotTopics(self, i, name, config)
                       for i, (name, config) in enumerate(configs)]
        self.loop = SimulationLoop(Engine(self._config, configs), self,
                                   [name for name, _ in configs])
        self.blocking_group = ReentrantCallbackGroup()  # services that wait for the physics
        self._diag_mark = (time.monotonic(), 0)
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
        self._config = built[0]
        self.loop.reconfigure(*built)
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
                            f'{self.loop.state.step / self._config.physics_rate:.3f} s'
                            + unanswered_note(outcome.unanswered,
                                              self._config.lockstep_timeout)
                            if response.success else outcome.message)
        return response

    # ---- the simulation control: `SimulationLoop`'s, for these and the standard's services
    def simulation_state(self):
        """Return the simulation's state: PLAYING, PAUSED, STOPPED or QUITTING."""
        return self.loop.simulation_state()

    def set_simulation_state(self, target):
        """
        Change the simulation's state (`SimulationLoop.set_simulation_state`).

        Quitting ends the node (exit 0) after `QUIT_GRACE`, in which the answer goes out.
        """
        change = self.loop.set_simulation_state(target)
        if change.quits:
            # The answer goes out meanwhile; then the context's shutdown ends the spin (as a
            # signal does), and run_node stops the node and exits with 0.
            quit_timer = threading.Timer(QUIT_GRACE, self.context.try_shutdown)
            quit_timer.daemon = True
            quit_timer.start()
        return change

    def run_steps(self, count, on_step=None, cancelled=None):
        """Step a paused simulation ``count`` publish periods (`SimulationLoop.run_steps`)."""
        return self.loop.run_steps(count, on_step, cancelled)

    def request_reset(self, indices=None, time=False, wait=False):
        """Reset robots and or the time (`SimulationLoop.request_reset`)."""
        return self.loop.request_reset(indices, time, wait)

    def place(self, index, placement):
        """Set robot ``index``'s pose and velocities (`SimulationLoop.place`)."""
        return self.loop.place(index, placement)

    def stopping(self):
        """Whether the node is being stopped (a signal, a quit, or `stop`)."""
        return self.loop.stopped or STOPPING.is_set() or not self.context.ok()

    def step_period(self):
        """Return one step's simulation time: a publish period (s)."""
        return 1.0 / self._config.publish_rate

    def stamp(self, step):
        """Return the stamp of physics step ``step`` (ns)."""
        return self._config.step_nanoseconds(step)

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
        self.loop.disturb(index, torques)

    def _publish_diagnostics(self):
        config, state, now = self._config, self.loop.state, time.monotonic()
        (wall0, step0), self._diag_mark = self._diag_mark, (now, state.step)
        measured = (state.step - step0) / config.physics_rate / max(now - wall0, 1e-9)
        statuses = []
        for robot in self.robots:
            level, message, values, robot.saturation_mark = simulation_status(
                config, robot.config, state, robot.index, measured, robot.saturation_mark,
                self.loop.stats, robot.has_controller())
            statuses.append((f'{robot.label}: simulation', SIMULATION_HARDWARE_ID, level,
                             message, values))
        self._diag_pub.publish(diagnostics_msg(self.stamp(state.step), statuses))

    # ---- the physics thread: the loop, and its ports (`Ports`) --------------------------
    def start(self):
        """Start the physics thread."""
        self._thread.start()

    def stop(self):
        """Stop the physics thread (waiting on the wait set or on a request) and wait for it."""
        self.loop.stop()
        self._hot.stop_thread(self._thread, self.loop.stop_event)

    def _run(self):
        try:
            self.loop.run()
        except Exception as err:    # noqa: B902 - the context may go away under us at exit
            if not self.stopping():
                self.get_logger().fatal(f'physics thread stopped: {err!r}')
                raise

    def wait(self, timeout):
        """Wait up to ``timeout`` s for wheel_torques; return the robots that have some."""
        return self._hot.wait(timeout)

    def wake(self):
        """End a `wait` under way at once."""
        self._hot.wake()

    def torques(self, index):
        """Return robot ``index``'s torque commands received (bad ones warned and dropped)."""
        commands = []
        while True:
            taken = self._hot.take_timed(index)
            if taken is None:
                return commands
            try:
                stamp_ns, torques = wheel_torques_sample(taken[0])
            except MessageError as err:
                self.warn_throttled('torques', f'dropped a wheel_torques message: {err}; '
                                    'the last good command stays in force')
                continue
            commands.append((taken[1], torques, stamp_ns))

    def controlled(self, index):
        """Return whether a controller publishes robot ``index``'s wheel_torques."""
        return self.robots[index].has_controller()

    def publish(self, sample, again=False):
        """Publish a sample: odom, joint_states, wheel_odom (full), imu, and /tf (full)."""
        for robot, imu, wheels in zip(self.robots, sample.imu, sample.wheels):
            if sample.full or again:
                stamp = self.stamp(wheels.step)
                robot.odom.publish(robot.encoder.odom(wheels.truth, stamp))
                robot.joints.publish(robot.encoder.joint_states_measured(wheels, stamp))
                robot.wheel_odom.publish(robot.encoder.wheel_odom(wheels, stamp))
            robot.imu.publish(robot.encoder.imu_measured(imu, self.stamp(imu.step)))
        if sample.full and not again and self._tf_pub is not None:
            self._tf_pub.publish(self._tf_encoder.transforms(
                [w.truth for w in sample.wheels], self.stamp(sample.wheels[0].step)))

    def clock(self, step):
        """Publish /clock at ``step`` (if this simulator owns it)."""
        self._clock_owner.send(self.stamp(step), self._config.publish_clock)

    def claim_clock(self):
        """Take /clock at the start, or leave it to another simulator already there."""
        self._clock_owner.claim(self._config.publish_clock)

    def paused(self, paused):
        """Publish on every sim_paused topic, latched, whether the simulation is paused."""
        for robot in self.robots:
            robot.paused.publish(paused_msg(paused))

    def started_afresh(self, index, step):
        """Publish robot ``index``'s reset event (sim_reset) stamped ``step``."""
        robot = self.robots[index]
        robot.reset.publish(reset_event_msg(self.stamp(step), robot.config.frames.odom))

    def reconfigured(self, configs):
        """Take the robots' new configurations: message templates and URDFs."""
        for robot, (_, config) in zip(self.robots, configs):
            robot.configure(config)

    def log(self, level, text, key=None):
        """Log ``text`` at ``level``; with ``key``, at most once per WARN_PERIOD."""
        if key is not None and not self._throttle.due(key):
            return
        logger = self.get_logger()      # (rclpy: one severity per line that logs)
        if level == 'error':
            logger.error(text)
        elif level == 'warning':
            logger.warning(text)
        else:
            logger.info(text)


def main(args=None):
    """Run the simulator node until SIGINT/SIGTERM or a quit request; return the exit status."""
    return run_node(SimulatorNode, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
