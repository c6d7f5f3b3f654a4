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
Helpers for tests that run the package's executables as real processes over real DDS.

Each test gets its own ROS domain (``ROS_DOMAIN_ID``) and discovery on localhost only, starts
the installed executables exactly as ``ros2 run`` would (``install/.../lib/twbmr_ros/<exe>
--ros-args --params-file ...``), talks to them with a probe node in its own rclpy context,
waits for discovery instead of sleeping, and kills what it started by process id.
"""

import inspect
import itertools
import os
import tempfile
import threading
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import QoSProfile, ReliabilityPolicy
# The one process harness of the tests and the benchmark (re-exported for the tests).
from twbmr_ros.bench.harness import config_file, executable, ros_env, RosProcess  # noqa: F401

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
BEST_EFFORT = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
LOCKSTEP_PACE = 2.0
"""x real time: the pace of the tests' lockstep runs.  Lockstep results do not depend on it
(a loaded machine that cannot keep it runs them slower), but the probe is an observer the
lockstep does not wait for: it must keep within the simulator's history of 1000 samples,
2.5 s of wall time at this pace.  (At 3x, 1.7 s, a probe lost samples of a realistic.yaml
run while a fresh venv was being built beside it.)"""
TAKE_WAIT = 0.005
"""s: the longest a probe's taking thread waits for a message before it lets the test go on."""
DOMAINS_PER_TEST = 5
"""The most ROS domains one test uses (the benchmark's groups run in domain d .. d + 4)."""


def _domain_block() -> range:
    """Return this pytest process's ROS domains: all of 1..225, or one slice per xdist worker."""
    workers = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))
    worker = int(os.environ.get('PYTEST_XDIST_WORKER', 'gw0')[2:])
    size = 225 // max(workers, 1)
    first = 1 + size * (worker % max(workers, 1))
    return range(first, first + size - DOMAINS_PER_TEST + 1)


_BLOCK = _domain_block()
_DOMAINS = itertools.count(os.getpid() * 7)


def next_domain_id() -> int:
    """
    Return a domain id for one test, different for each call and from other xdist workers.

    Domains d .. d + DOMAINS_PER_TEST - 1 are the test's own.
    """
    return _BLOCK[next(_DOMAINS) * DOMAINS_PER_TEST % len(_BLOCK)]


def hide_package(package: str) -> str:
    """
    Return a PYTHONPATH that hides ``package``: it comes first and its import fails.

    For starting an executable as on a machine where that package is not installed.
    """
    blocker = tempfile.mkdtemp(prefix=f'twbmr-no-{package}-')
    os.makedirs(os.path.join(blocker, package))
    with open(os.path.join(blocker, package, '__init__.py'), 'w') as handle:
        handle.write(f"raise ImportError('{package} hidden by the test')\n")
    previous = os.environ.get('PYTHONPATH', '')
    return blocker + (os.pathsep + previous if previous else '')


class Probe:
    """
    A test-side rclpy node in its own context and domain.

    Its subscriptions (`subscribe`, `collect`) are not served by the executor: a thread of
    the probe takes their messages from a wait set (`twbmr_ros.ros.fastpath`) and runs the
    callbacks.  rclpy's executor costs a tenth of a millisecond per message, so a probe that
    used it fell behind a simulator at twice real time on a busy machine and lost samples
    (writer history of 1000); taken like this it keeps up.  As with an executor, callbacks
    run only while the test spins (`spin_once`, `spin_until`, `spin_for`): between two spins
    what they filled does not change under the test.  The executor serves the rest
    (services, clients, timers) in the same calls.
    """

    def __init__(self, domain_id: int, name: str = 'probe'):
        from twbmr_ros.ros.fastpath import NeverExecute
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._taken = NeverExecute()
        self._callbacks = []            # (subscription, callback, with_info), in wait order
        self._wait = None               # the wait set over them (rebuilt by the test's thread)
        self._waited = 0                # how many of them it holds
        self.error = None               # an exception of a callback, raised in spin_once
        # The handshake with the taking thread: it takes only while the test spins, and the
        # test's thread changes the wait set (and the node's entities) only while it is idle.
        self._turn = threading.Condition()
        self._spinning = False
        self._busy = False
        self._stop = False
        self._thread = threading.Thread(target=self._take_loop, name='probe-take', daemon=True)
        self._thread.start()

    def subscribe(self, msg_type, topic: str, callback, qos=DEEP):
        """
        Subscribe; ``callback(msg)`` runs for every message, while the test spins.

        As with rclpy, a callback of two parameters gets ``(msg, info)``: the middleware's
        message info (``source_timestamp``, ``received_timestamp``, ns).  Returns the
        subscription.
        """
        subscription = self.node.create_subscription(msg_type, topic, lambda msg: None, qos,
                                                     callback_group=self._taken)
        with_info = len(inspect.signature(callback).parameters) == 2
        self._callbacks.append((subscription, callback, with_info))
        return subscription

    def _take_loop(self):
        while True:
            with self._turn:
                self._turn.wait_for(lambda: self._spinning or self._stop)
                if self._stop:
                    return
                self._busy = True
            try:
                if self._wait is not None and self.error is None:
                    self._take(self._wait.wait(TAKE_WAIT))
            except Exception as err:    # noqa: B902 - raised again in the test's thread
                self.error = err
            finally:
                with self._turn:
                    self._busy = False
                    self._turn.notify_all()

    def _take(self, ready):
        """
        Take every message waiting in the ready subscriptions; run their callbacks.

        In the order the messages were received, whatever their topics.
        """
        taken = []
        for index in ready:
            while True:
                message = self._wait.take_info(index)
                if message is None:
                    break
                taken.append((message[1]['received_timestamp'], len(taken), index, message))
        taken.sort()
        for _, _, index, (msg, info) in taken:
            _, callback, with_info = self._callbacks[index]
            if with_info:
                callback(msg, info)
            else:
                callback(msg)

    def spin_once(self, timeout: float):
        """Run the callbacks of what arrived, and the executor's work, for up to ``timeout`` s."""
        from twbmr_ros.ros.fastpath import HotWait
        if self.error is not None:
            raise self.error
        if self._waited != len(self._callbacks):        # new subscriptions: a new wait set
            if self._wait is not None:
                self._wait.close()
            self._wait = HotWait(self.node, [entry[0] for entry in self._callbacks])
            self._waited = len(self._callbacks)
        with self._turn:
            self._spinning = True
            self._turn.notify_all()
        try:
            self.executor.spin_once(timeout_sec=timeout)
        finally:
            with self._turn:
                self._spinning = False
                self._turn.wait_for(lambda: not self._busy)
        if self.error is not None:
            raise self.error

    def close(self):
        """
        Stop the taking thread, destroy the node, shut the context down and destroy it.

        The context (its DDS participant) is destroyed here, not when Python collects it: the
        callbacks of a test (a recorder that holds the probe) make reference cycles, which
        the cyclic garbage collector would free at any moment of a later test, in whatever
        thread allocated then, while that test's participant and processes run.
        """
        with self._turn:
            self._stop = True
            self._turn.notify_all()
        self._thread.join()
        if self._wait is not None:
            self._wait.close()
            self._wait = None
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
        self.context.destroy()
        self._callbacks = []

    def spin_for(self, seconds: float):
        """Process callbacks for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin_once(min(0.05, max(0.0, end - time.monotonic())))

    def spin_until(self, predicate, timeout: float = 20.0) -> bool:
        """Process callbacks until ``predicate()`` is true; return False on timeout."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.spin_once(0.05)
        return bool(predicate())

    def wait_for_publishers(self, timeout: float = 30.0) -> bool:
        """Wait until every subscription of the probe is matched by a publisher."""
        return self.spin_until(lambda: all(entry[0].get_publisher_count() > 0
                                           for entry in self._callbacks), timeout)

    def collect(self, msg_type, topic: str, qos=DEEP):
        """Subscribe and return the list that receives every message."""
        received = []
        self.subscribe(msg_type, topic, received.append, qos)
        return received

    def wait_for_node(self, name: str, timeout: float = 20.0) -> bool:
        """Wait until a node of that name is in the graph."""
        return self.spin_until(lambda: name in self.node.get_node_names(), timeout)

    def wait_for_subscriber(self, publisher, timeout: float = 20.0) -> bool:
        """Wait until ``publisher`` is matched by at least one subscription."""
        return self.spin_until(lambda: publisher.get_subscription_count() > 0, timeout)

    def call(self, client, request, timeout: float = 20.0):
        """Call a service and return the response (None on timeout)."""
        if not client.wait_for_service(timeout_sec=timeout):
            return None
        future = client.call_async(request)
        self.spin_until(future.done, timeout)
        return future.result() if future.done() else None

    def set_parameters(self, node_name: str, values: dict, timeout: float = 20.0):
        """Set parameters of another node; return the list of SetParametersResult."""
        from rcl_interfaces.srv import SetParameters
        client = self.node.create_client(SetParameters, f'/{node_name}/set_parameters')
        request = SetParameters.Request()
        request.parameters = [Parameter(k, value=v).to_parameter_msg()
                              for k, v in values.items()]
        response = self.call(client, request, timeout)
        return None if response is None else list(response.results)

    def get_parameters(self, node_name: str, names, timeout: float = 20.0):
        """Return the values of parameters of another node, by name."""
        from rcl_interfaces.srv import GetParameters
        client = self.node.create_client(GetParameters, f'/{node_name}/get_parameters')
        response = self.call(client, GetParameters.Request(names=list(names)), timeout)
        if response is None:
            return None
        return {name: parameter_value_to_python(value)
                for name, value in zip(names, response.values)}


DETERMINISTIC_SCRIPT = ('--stamped', '--lookahead', '10', '--start-at', '2.0', '--quiet',
                        '--step', '1.5', '0.6', '0.0', '--step', '1.5', '0.3', '1.5')
"""A drive script sent ahead of time: every command is in the controller before it is due."""


def script_commands(script=DETERMINISTIC_SCRIPT):
    """
    Return the stamped cmd_vel ``(stamp [ns], v, w)`` that ``drive`` sends for ``script``.

    For the in-process loop (`_run_nodes`): the arguments ``--start-at`` and ``--step`` of a
    ``--stamped --lookahead`` script, on drive's default grid of 20 Hz.
    """
    from twbmr_ros.core.drive_script import stamped_script
    args = list(script)
    start_ns = int(round(float(args[args.index('--start-at') + 1]) * 1e9))
    steps = tuple((float(args[i + 1]), float(args[i + 2]), float(args[i + 3]), f'step {i}')
                  for i, arg in enumerate(args) if arg == '--step')
    return [(stamp, v, w) for stamp, _, v, w in stamped_script(steps, start_ns, 50_000_000)]


def in_process_run(until_ns, controller_params=None, simulator_params=None,
                   script=DETERMINISTIC_SCRIPT, robots=('',), extra_files=()):
    """
    Run what `deterministic_run` runs, in one process (`_run_nodes`); return odom by stamp.

    Returns
    -------
    dict
        ``{stamp [ns]: (x, y, orientation z, orientation w, v, w)}`` of odom up to
        ``until_ns`` (one robot), or ``{robot: {...}}`` for named robots.

    """
    from twbmr_ros.core.config_files import node_configs
    from twbmr_ros.core.simulator.closed_loop import _run_nodes
    simulator = dict({'lockstep': True}, **(simulator_params or {}))
    if robots != ('',):
        simulator['robots'] = list(robots)
    controller = dict({'cmd_vel_stamped': True}, **(controller_params or {}))
    engine, controllers = node_configs(extra_files, simulator, controller)
    odom = {robot: {} for robot in robots}

    def observe(record):
        if record.sample.full:
            for robot, wheels in zip(robots, record.sample.wheels):
                stamp = engine.config.step_nanoseconds(wheels.step)
                truth = wheels.truth
                if stamp <= until_ns:
                    odom[robot][stamp] = (*truth.position, *truth.yaw_orientation[2:],
                                          truth.velocity, truth.yaw_rate)

    # (a second more: odom comes sensor_delay publish periods after its stamp)
    steps = int((until_ns + 1_000_000_000) * engine.config.physics_rate) // 1_000_000_000
    _run_nodes(engine, controllers, steps, {0: script_commands(script)}, observe)
    return odom[''] if robots == ('',) else odom


def odom_values(msg) -> tuple:
    """Return ``(x, y, orientation z, orientation w, v, w)`` of a nav_msgs/Odometry."""
    pose, twist = msg.pose.pose, msg.twist.twist
    return (pose.position.x, pose.position.y, pose.orientation.z, pose.orientation.w,
            twist.linear.x, twist.angular.z)


def deterministic_run(session, probe, until_ns, controller_params=None, simulator_params=None,
                      script=DETERMINISTIC_SCRIPT, robots=('',), extra_files=(), complete=()):
    """
    Run a reproducible lockstep closed loop of the real processes; return odom by stamp.

    The simulator starts paused; the probe, the controllers (one per robot, in the robot's
    namespace) and the drive script (to the first robot, sending everything ahead) connect;
    once the probe has the first sample and every subscription of the probe its publisher,
    the controllers have answered it and the script is acknowledged, the simulation resumes,
    paced at `LOCKSTEP_PACE` (lockstep results do not depend on the pace; a probe that keeps
    up loses nothing on a busy machine), until simulation time ``until_ns``.  ``extra_files``
    (names in config/ or paths) are given to both nodes after their default parameter files
    (e.g. ``('realistic.yaml',)``).  ``complete``: stores (``{stamp [ns]: msg}``) that the
    test's own subscriptions fill, which must reach ``until_ns`` too before the processes
    stop (the probe's readers are not in step with each other).

    Returns
    -------
    dict
        ``{stamp [ns]: nav_msgs/Odometry}`` of every sample up to ``until_ns`` (one robot),
        or ``{robot: {stamp: Odometry}}`` for named robots.

    """
    from nav_msgs.msg import Odometry
    from std_srvs.srv import SetBool
    params = {'lockstep': True, 'real_time_factor': LOCKSTEP_PACE, 'start_paused': True}
    if robots != ('',):
        params['robots'] = list(robots)
    sim = session.start('simulator', params=dict(params, **(simulator_params or {})),
                        param_files=['robot.yaml', 'simulator.yaml'] + list(extra_files))
    received = {robot: {} for robot in robots}

    def keep(store):
        return lambda msg: store.__setitem__(
            msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, msg)

    for robot in robots:
        probe.subscribe(Odometry, f'{robot}/odom' if robot else 'odom', keep(received[robot]),
                        DEEP)
    # The first sample is published again until the controllers answer it: once it is here,
    # the simulator's odom reaches the probe.
    assert probe.spin_until(lambda: all(0 in r for r in received.values()), 30.0), \
        sim.output()
    namespace = [] if robots == ('',) else None
    controllers = [session.start('controller', params=dict(
        {'cmd_vel_stamped': True}, **(controller_params or {})),
        param_files=['robot.yaml', 'controller.yaml'] + list(extra_files),
        extra_args=namespace if namespace is not None else ['--ros-args', '-r',
                                                            f'__ns:=/{robot}'])
        for robot in robots]
    drive = session.start('drive', param_files=[], extra_args=list(script) + (
        [] if robots == ('',) else ['--ros-args', '-r', f'__ns:=/{robots[0]}']))
    assert drive.wait_exit(60.0) == 0, drive.output()
    assert probe.spin_until(lambda: 'answered the first sample' in sim.output(), 30.0), \
        sim.output() + ''.join(c.output() for c in controllers)
    # Every subscription of the probe (the test's too) hears its publisher before time runs.
    assert probe.wait_for_publishers(), sim.output()
    resume = probe.node.create_client(SetBool, '/twbmr_simulator/pause')
    response = probe.call(resume, SetBool.Request(data=False))
    assert response is not None and response.success, response
    stores = list(received.values()) + list(complete)
    assert probe.spin_until(lambda: all(r and max(r) >= until_ns for r in stores), 120.0), \
        sim.output() + ''.join(c.output() for c in controllers)
    if os.environ.get('TWBMR_DEBUG_RUN'):
        print(sim.output(), ''.join(c.output() for c in controllers), drive.output())
    for process in [sim] + controllers:
        process.interrupt()
    for process in [sim] + controllers:
        process.kill()
    result = {robot: {stamp: msg for stamp, msg in store.items() if stamp <= until_ns}
              for robot, store in received.items()}
    return result[''] if robots == ('',) else result
