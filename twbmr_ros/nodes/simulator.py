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
The ``twbmr_simulator`` node: the core's simulation run, wired to topics and services.

Everything the simulation does is the core's: the robots, sensors, motors, the answer rule
of lockstep, resets, pause and step are the engine's (`twbmr_ros.core.simulator.engine`), and its
run against the wall clock (the start-up wait, the lockstep waits and resends, the pacing, the
simulation control that services call from other threads) is `SimulationLoop`'s
(`twbmr_ros.core.simulator.run_loop`).  This node declares the parameters, gives the run its
ports (`twbmr_ros.nodes.simulator_topics.TopicPorts`: the wait set of the controllers'
``wheel_torques``, the publishers through `twbmr_ros.ros.conversions`, ``/clock``, the log),
runs it on a physics thread, and maps its services to the loop's calls; a multi-threaded
executor serves parameters, services, ``disturbance_torques`` and the timers (a step, which
waits for the physics, blocks none of the others).

The ``std_srvs`` services (``~/pause``, ``~/step``, ``~/reset``) and the ROS 2 simulation
standard's services and action (`twbmr_ros.nodes.standard_services`, where
simulation_interfaces is installed) call the same simulation control.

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

from .simulator_topics import GraphWatch, NODE_NAME, RELIABLE, RobotTopics, TopicPorts
from ..core.simulator.engine import (Engine, INCORRECT, OK, PAUSED, PLAYING, realism,
                                     simulation_status, unanswered_note)
from ..core.simulator.run_loop import SimulationLoop
from ..core.simulator.simulation import (robot_configs, ROBOT_SETTINGS,
                                         simulator_config_from_mapping, SIMULATOR_SETTINGS)
from ..ros.conversions import (diagnostics_msg, MessageError, SIMULATION_HARDWARE_ID,
                               wheel_torques_sample)
from ..ros.descriptors import ParameterTable
from ..ros.fastpath import NeverExecute
from ..ros.node_main import LogThrottle, run_node, STOPPING
from ..ros.standard import standard_types

QUIT_GRACE = 0.5         # s of wall time between a quit request and the end (its answer goes out)
EXECUTOR_THREADS = 4     # the executor's threads: steps and resets waiting block none of the rest
GRAPH_PERIOD = 1.0       # s of wall time between two looks at the graph (`GraphWatch`)
START_CHECK = 3.0        # s of wall time after the start-up in which another publisher ends it
CONFLICT_STATUS = 2      # the exit status of a simulator that found another one at its start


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
        self._throttle = LogThrottle(self.get_logger())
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
        self._params.report_unknown(self._config.robots)
        self.robots = [RobotTopics(self, i, name, config)
                       for i, (name, config) in enumerate(configs)]
        self.ports = TopicPorts(self, self.robots, self._config, self._throttle)
        self.loop = SimulationLoop(Engine(self._config, configs), self.ports,
                                   [name for name, _ in configs])
        self.blocking_group = ReentrantCallbackGroup()  # services that wait for the physics
        self._diag_mark = (time.monotonic(), 0)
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
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(1.0, lambda: self.ports.clock_owner.check(self.config.publish_clock))
        self.create_timer(1.0, lambda: self._throttle.flush(time.monotonic()))
        self.graph = GraphWatch(self, self.robots)
        self.exit_status = 0
        self._started = time.monotonic()
        self.create_timer(GRAPH_PERIOD, self._watch_graph)
        self._thread = threading.Thread(target=self._run, name='physics', daemon=True)
        self._log_start(configs)

    # ---- configuration and the start-up line (executor thread) --------------------------
    def _build(self, values):
        config = simulator_config_from_mapping(values)
        return config, robot_configs(config, values)

    def _on_config(self, built):
        self._config = built[0]
        self.loop.reconfigure(*built)
        self.ports.log('info', 'parameters updated')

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
        grips = sorted({f'{c.terrain.friction:g}' for _, c in configs if c.terrain.slips})
        slips = (f'; the wheels may slip (terrain.friction {", ".join(grips)})' if grips
                 else '')
        self.get_logger().info(
            f'simulating {names} ({", ".join(sorted({c.model for _, c in configs}))} '
            f'model) at {config.physics_rate:g} Hz, sensors at {config.publish_rate:g} Hz'
            f'{imu}, {pacing}, {speed}; sensors and motors: {realism(config)}; robot '
            f'parameters from {", ".join(files) if files else "the defaults"}' + slips
            + ('; starting paused' if config.start_paused else ''))

    def warn_throttled(self, key, text):
        """Warn about a problem, at most once per WARN_PERIOD for the same (`LogThrottle`)."""
        self._throttle.log('warning', key, text, time.monotonic())

    # ---- services and disturbances (executor thread) -----------------------------------
    def on_reset(self, request, response, index=None):
        """Reset every robot (~/reset) or one (/<robot>/reset) at the next publish period."""
        self.loop.request_reset(None if index is None else (index,))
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
        outcome = self.loop.run_steps(1)
        response.success = outcome.kind == 'ok'
        response.message = (f'stepped {1.0 / self._config.publish_rate:g} s to t = '
                            f'{self.loop.state.step / self._config.physics_rate:.3f} s'
                            + unanswered_note(outcome.unanswered,
                                              self._config.lockstep_timeout)
                            if response.success else outcome.message)
        return response

    # ---- the simulation control: `SimulationLoop`'s, for these and the standard's services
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

    def stopping(self):
        """Whether the node is being stopped (a signal, a quit, or `stop`)."""
        return self.loop.stopped or STOPPING.is_set() or not self.context.ok()

    def step_period(self):
        """Return one step's simulation time: a publish period (s)."""
        return 1.0 / self._config.publish_rate

    def stamp(self, step):
        """Return the stamp of physics step ``step`` (ns)."""
        return self._config.step_nanoseconds(step)

    @property
    def config(self):
        """Return the simulator's configuration now (`SimulatorConfig`)."""
        return self._config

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

    def _watch_graph(self):
        """
        Timer: other publishers of the robots' topics and wheel_torques (`GraphWatch`).

        Another simulator's found at the start (the start-up wait and `START_CHECK` after
        it) ends this one with `CONFLICT_STATUS` and one line; later it is said and reported.
        """
        if self.exit_status:
            return
        if self.loop.starting:
            self._started = time.monotonic()
        ending = self.graph.check(time.monotonic() - self._started < START_CHECK)
        if ending is not None:
            self.exit_status = CONFLICT_STATUS
            self.get_logger().fatal(ending)
            self.context.try_shutdown()

    def _publish_diagnostics(self):
        config, state, now = self._config, self.loop.state, time.monotonic()
        (wall0, step0), self._diag_mark = self._diag_mark, (now, state.step)
        measured = (state.step - step0) / config.physics_rate / max(now - wall0, 1e-9)
        statuses = []
        for robot in self.robots:
            level, message, values, robot.saturation_mark = simulation_status(
                config, robot.config, state, robot.index, measured, robot.saturation_mark,
                dict(self.loop.stats, **self.loop.robot_stats[robot.index]),
                robot.has_controller(), self.loop.waited(robot.index),
                self.graph.problem(robot.index))
            values = dict(values, log_lines_suppressed=str(self._throttle.suppressed))
            statuses.append((f'{robot.label}: simulation', SIMULATION_HARDWARE_ID, level,
                             message, values))
        statuses.append((f'{self.get_fully_qualified_name()[1:]}: parameters',
                         SIMULATION_HARDWARE_ID, *self._params.diagnostic()))
        self._diag_pub.publish(diagnostics_msg(self.stamp(state.step), statuses))

    # ---- the physics thread: the loop, and its ports (`Ports`) --------------------------
    def start(self):
        """Start the physics thread."""
        self._thread.start()

    def stop(self):
        """Stop the physics thread (waiting on the wait set or on a request) and wait for it."""
        self.loop.stop()
        self.ports.hot.stop_thread(self._thread, self.loop.stop_event)

    def _run(self):
        try:
            self.loop.run()
        except Exception as err:    # noqa: B902 - the context may go away under us at exit
            if not self.stopping():
                self.get_logger().fatal(f'physics thread stopped: {err!r}')
                raise


def main(args=None):
    """
    Run the simulator node until SIGINT/SIGTERM or a quit request; return the exit status.

    `CONFLICT_STATUS` if another simulator of its robots was found at its start.
    """
    nodes = []

    def create():
        nodes.append(SimulatorNode())
        return nodes[-1]

    status = run_node(create, NODE_NAME, args)
    return nodes[0].exit_status if nodes and nodes[0].exit_status else status


if __name__ == '__main__':
    sys.exit(main())
