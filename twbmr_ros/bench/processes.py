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
The benchmark's processes, its own node and the ping-pong.

The installed executables are started as ``ros2 run`` starts them, each group of processes
in its own ROS domain with localhost discovery, and stopped by process id; the benchmark's
own subscriptions are never executed by an executor: their serialized messages are taken
directly, with the middleware's timestamps.  `EchoNode` is the far end of the ping-pong.
"""

import math
import os
import shutil
import sys
import threading
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from .harness import executable, RosProcess
from ..core.simulator.simulation import SimulatorConfig
from ..ros.cdr import first_stamp_ns
from ..ros.conversions import tf_message_type, wheel_torques_bytes
from ..ros.fastpath import HotWait, NeverExecute
from ..ros.node_main import STOPPING
from ..ros.standard import standard_types

PUBLISH_RATE = SimulatorConfig.publish_rate
"""Hz: samples (odom, imu, joint_states, /tf) and /clock per simulated second: the default,
which the benchmark's simulators run at."""
RECORDED_TOPICS = ('/odom', '/imu', '/joint_states', '/clock', '/tf')
"""What the recorder records in the figures "with a recorder" (of these, what the simulator
publishes here: `recorded_topics`)."""
NO_TF = 'no /tf: tf2_msgs is not installed here, so the simulator publishes none'
PING, PONG = 'twbmr_bench_ping', 'twbmr_bench_pong'
POLL = 0.02
"""s of wall time between two takes of the benchmark's own subscriptions."""
STARTUP_TIMEOUT = 40.0
"""s: the longest wait for a process to be discovered and publishing."""


class BenchmarkError(RuntimeError):
    """Something broke: a process did not start, run or stop as it should."""


# --------------------------------------------------------------------------------------------
# Processes and the benchmark's own node
# --------------------------------------------------------------------------------------------

def thread_seconds(pid: int) -> dict:
    """
    Return the CPU time of each thread of a process so far, by a readable name (s).

    The times are psutil's (``Process.threads``); psutil has no thread names, so the name is
    the thread's ``/proc/<pid>/task/<tid>/comm``.
    """
    import psutil
    try:
        threads = sorted(psutil.Process(pid).threads())
    except psutil.Error:
        return {}
    times = {}
    for index, thread in enumerate(threads):
        try:
            with open(f'/proc/{pid}/task/{thread.id}/comm') as handle:
                name = handle.read().strip()
        except OSError:
            continue            # the thread ended
        name = 'main thread' if thread.id == pid else f'{name} {index}'
        times[name] = thread.user_time + thread.system_time
    return times


class Group:
    """The processes and the benchmark node of one group, in one ROS domain."""

    def __init__(self, domain, logdir, node_name):
        self.domain = domain
        self.logdir = logdir
        self.processes = []
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(node_name, context=self.context)
        self.never = NeverExecute()

    def start(self, name, **kwargs) -> RosProcess:
        """Start a process of this group (`RosProcess`'s arguments)."""
        process = RosProcess(name, self.domain, log_dir=self.logdir, **kwargs)
        self.processes.append(process)
        return process

    def subscribe(self, msg_type, topic, qos):
        """Subscribe raw; the messages are taken with `take`, never executed."""
        return self.node.create_subscription(msg_type, topic, lambda data: None, qos, raw=True,
                                             callback_group=self.never)

    @staticmethod
    def take(subscription):
        """Return every waiting ``(bytes, info)`` of a subscription."""
        taken = []
        with subscription.handle:
            while True:
                message = subscription.handle.take_message(subscription.msg_type, True)
                if message is None:
                    return taken
                taken.append(message)

    def newest(self, subscription):
        """Return the newest waiting ``(bytes, info)``, or None."""
        taken = self.take(subscription)
        return taken[-1] if taken else None

    def wait_for(self, predicate, what, timeout=STARTUP_TIMEOUT):
        """Poll ``predicate`` until true; raise `BenchmarkError` naming ``what`` if not."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return
            self.check()
            time.sleep(POLL)
        raise BenchmarkError(f'no {what} within {timeout:g} s:\n' + '\n'.join(
            f'--- {p.name}:\n{p.output(3000)}' for p in self.processes))

    def check(self):
        """Raise `BenchmarkError` if a process of the group has ended."""
        for process in self.processes:
            if process.ended():
                raise BenchmarkError(f'{process.name} exited with status '
                                     f'{process.proc.returncode}:\n{process.output(3000)}')

    def stop(self, process) -> int:
        """Stop one process; raise `BenchmarkError` if it does not exit cleanly with 0."""
        status = process.stop()
        if status != 0:
            raise BenchmarkError(f'{process.name} exited with status {status} after SIGINT:\n'
                                 f'{process.output(3000)}')
        return status

    def close(self):
        """
        Stop every process (by pid, SIGINT first) and destroy the benchmark node and context.

        The context's DDS participant goes now, not whenever the garbage collector reaches it
        during a later group.
        """
        statuses = {}
        for process in reversed(self.processes):
            statuses[process.name] = process.stop()
        self.node.destroy_node()
        self.context.try_shutdown()
        self.context.destroy()
        return statuses


def qos(depth, reliable=True):
    """Return a QoS profile of the given depth and reliability."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT)


def clock_subscription(group):
    """Subscribe to /clock as rclpy's time source does: best effort, depth 1."""
    return group.subscribe(Clock, '/clock', qos(1, reliable=False))


def newest_clock(group, clock):
    """Return ``(received ns, simulation ns)`` of the newest /clock waiting, or None."""
    taken = group.newest(clock)
    if taken is None:
        return None
    return taken[1]['received_timestamp'], first_stamp_ns(taken[0])


def wait_clock(group, clock):
    """Wait for /clock; return its first ``(received ns, simulation ns)``."""
    first = []

    def arrived():
        sample = newest_clock(group, clock)
        if sample is not None:
            first.append(sample)
        return bool(first)

    group.wait_for(arrived, '/clock from the simulator')
    return first[0]


def measure_rtf(group, clock, seconds, watched=()):
    """
    Return the real-time factor from /clock over ``seconds`` of wall time, and CPU use.

    Simulated time is the stamp of the newest /clock message, wall time the middleware's
    reception time of that message; the factor is their ratio between the first and the last
    message of the window.  ``watched`` processes get their CPU use over the window
    (% of one core).
    """
    group.newest(clock)                          # drop what came before the window
    samples = []
    cpu0 = {p.name: p.cpu() for p in watched}
    wall0 = time.monotonic()
    end = wall0 + seconds
    while time.monotonic() < end:
        time.sleep(POLL)
        sample = newest_clock(group, clock)
        if sample is not None:
            samples.append(sample)
    wall = time.monotonic() - wall0
    cpu = {p.name: 100.0 * (p.cpu() - cpu0[p.name]) / wall for p in watched}
    group.check()
    if len(samples) < 2 or samples[-1][1] <= samples[0][1]:
        raise BenchmarkError(f'simulation time did not advance over {seconds:g} s '
                             f'({len(samples)} /clock messages)')
    (w0, s0), (w1, s1) = samples[0], samples[-1]
    return {'rtf': (s1 - s0) / (w1 - w0), 'sim_seconds': (s1 - s0) * 1e-9,
            'wall_seconds': (w1 - w0) * 1e-9, 'clock_samples': len(samples), 'cpu': cpu}


def combine(first, second):
    """Return two `measure_rtf` windows as one (their CPU averaged over the wall time)."""
    wall = first['wall_seconds'] + second['wall_seconds']
    sim = first['sim_seconds'] + second['sim_seconds']
    return {'rtf': sim / wall, 'sim_seconds': sim, 'wall_seconds': wall,
            'clock_samples': first['clock_samples'] + second['clock_samples'],
            'cpu': {name: (first['cpu'][name] * first['wall_seconds']
                           + second['cpu'][name] * second['wall_seconds']) / wall
                    for name in first['cpu']},
            'windows': [first['rtf'], second['rtf']]}


def recorded_topics() -> tuple:
    """
    Return the topics of `RECORDED_TOPICS` the simulator publishes here.

    /tf only where tf2_msgs is installed (the simulator and this benchmark run in the same
    environment, and decide it by the same import, `tf_message_type`).
    """
    if tf_message_type() is None:
        return tuple(topic for topic in RECORDED_TOPICS if topic != '/tf')
    return RECORDED_TOPICS


def recorder_ready(group, topics):
    """Return True once the recorder subscribes to every one of ``topics``."""
    return all(any(info.node_name == 'twbmr_record'
                   for info in group.node.get_subscriptions_info_by_topic(topic))
               for topic in topics)


def bag_summary(bag: str) -> dict:
    """
    Return what a closed bag holds: counts, duration, and the samples missing in it.

    Every message of odom, imu, joint_states and /clock carries a stamp on the 5 ms grid of
    the samples, so the samples missing between the first and the last stamp of each of
    these topics are the messages the recorder lost.
    """
    import yaml
    from rosbags.rosbag2 import Reader
    path = os.path.join(bag, 'metadata.yaml')
    if not os.path.exists(path):
        raise BenchmarkError(f'the recorder left no {path}: the bag was not closed')
    with open(path) as handle:
        info = yaml.safe_load(handle)['rosbag2_bagfile_information']
    counts = {entry['topic_metadata']['name']: entry['message_count']
              for entry in info['topics_with_message_count']}
    stamped = ('/odom', '/imu', '/joint_states', '/clock')
    stamps = {topic: set() for topic in stamped}
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic in stamps]
        for connection, _, data in reader.messages(connections=connections):
            stamps[connection.topic].add(first_stamp_ns(data))
    period = int(1e9 / PUBLISH_RATE)
    expected = sum((max(s) - min(s)) // period + 1 for s in stamps.values() if s)
    found = sum(len(s) for s in stamps.values())
    size = sum(os.path.getsize(os.path.join(bag, name)) for name in os.listdir(bag))
    return {'messages': sum(counts.values()), 'counts': counts,
            'sim_seconds': info['duration']['nanoseconds'] * 1e-9,
            'missing_samples': expected - found,
            'complete': found / expected if expected else math.nan, 'bytes': size}


def with_recorder(group, clock, seconds, watched, bag):
    """
    Start the recorder, wait until it records every topic, measure; return the figures.

    The figures' ``topics`` are what it recorded (`recorded_topics`), ``conditions`` says
    what it left out and why.
    """
    topics = recorded_topics()
    recorder = group.start('record', command=[
        executable('record'), '--output', bag, '--topics'] + list(topics))
    try:
        group.wait_for(lambda: recorder_ready(group, topics),
                       'recorder subscribed to ' + ' '.join(topics))
        time.sleep(0.5)
        measured = measure_rtf(group, clock, seconds, list(watched) + [recorder])
        group.stop(recorder)
        measured['bag'] = bag_summary(bag)
        measured['topics'] = topics
        measured['conditions'] = {'recorded': ' '.join(topics)}
        if '/tf' not in topics:
            measured['conditions']['tf'] = NO_TF
        time.sleep(0.5)
    finally:
        recorder.stop()
        shutil.rmtree(bag, ignore_errors=True)
    return measured


def around_recorder(group, clock, seconds, watched, bag):
    """
    Measure a window without the recorder, one with it (`with_recorder`), one without again.

    Returns
    -------
    alone, recorded : dict
        The two windows without the recorder as one (`combine`), and the window with it.

    """
    before = measure_rtf(group, clock, seconds, watched)
    recorded = with_recorder(group, clock, seconds, watched, bag)
    after = measure_rtf(group, clock, seconds, watched)
    return combine(before, after), recorded


# --------------------------------------------------------------------------------------------
# Ping-pong: the ceiling of a round trip between two Python processes
# --------------------------------------------------------------------------------------------

def benchmark_command():
    """Return the command that runs this program (installed, or as a module)."""
    installed = executable('benchmark')
    if os.access(installed, os.X_OK):
        return [installed]
    return [sys.executable, '-m', 'twbmr_ros.apps.benchmark']


class EchoNode(Node):
    """The far end of the ping-pong: answers each ping with the same message."""

    def __init__(self, mode):
        super().__init__('twbmr_bench_echo')
        self._pub = self.create_publisher(JointState, PONG, qos(10))
        self._stop = threading.Event()
        self._thread = None
        if mode == 'executor':          # a plain node: a callback, a deserialized message
            self.create_subscription(JointState, PING, self._pub.publish, qos(10))
            return
        sub = self.create_subscription(JointState, PING, lambda data: None, qos(10),
                                       raw=True, callback_group=NeverExecute())
        self._hot = HotWait(self, [sub])
        self._thread = threading.Thread(target=self._run, name='echo', daemon=True)

    def start(self):
        """Start the thread that answers (HotWait mode)."""
        if self._thread is not None:
            self._thread.start()

    def stop(self):
        """Stop that thread."""
        self._stop.set()
        if self._thread is not None:
            self._hot.stop_thread(self._thread, self._stop)

    def _run(self):
        hot, publish = self._hot, self._pub.publish
        try:
            while not self._stop.is_set():
                hot.wait(0.1)
                while True:
                    data = hot.take(0)
                    if data is None:
                        break
                    publish(data)
        except Exception:       # noqa: B902 - the context goes away under us at a stop
            if not self._stop.is_set() and not STOPPING.is_set() and self.context.ok():
                raise


def ping_hotwait(group, seconds):
    """Ping-pong with serialized messages taken from a wait set; return the round trips."""
    pub = group.node.create_publisher(JointState, PING, qos(10))
    sub = group.subscribe(JointState, PONG, qos(10))
    group.wait_for(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0,
                   'echo process matched')
    hot = HotWait(group.node, [sub])
    try:
        data = wheel_torques_bytes((0.0, 0.0), 0)

        def answered():
            pub.publish(data)
            hot.wait(0.1)
            return bool(group.take(sub))

        group.wait_for(answered, 'answer from the echo process')
        time.sleep(0.2)
        group.take(sub)
        times, lost = [], 0
        clock = time.perf_counter
        end = clock() + seconds
        while True:
            sent = clock()
            pub.publish(data)
            while hot.take(0) is None:
                hot.wait(1.0)
                if clock() - sent > 1.0:
                    lost += 1
                    break
            now = clock()
            times.append(now - sent)
            if now >= end:
                break
    finally:
        hot.close()
        group.node.destroy_subscription(sub)
        group.node.destroy_publisher(pub)
    return times, lost


def ping_executor(group, seconds):
    """Ping-pong with callbacks of rclpy's SingleThreadedExecutor and deserialized messages."""
    pub = group.node.create_publisher(JointState, PING, qos(10))
    msg = JointState(name=['left_wheel_joint', 'right_wheel_joint'], effort=[0.0, 0.0])
    state = {'measuring': False, 'sent': 0.0, 'end': math.inf, 'times': [], 'answers': 0}
    clock = time.perf_counter

    def on_pong(_):
        now = clock()
        state['answers'] += 1
        if not state['measuring']:
            return
        state['times'].append(now - state['sent'])
        if now < state['end']:
            state['sent'] = clock()
            pub.publish(msg)

    sub = group.node.create_subscription(JointState, PONG, on_pong, qos(10))
    executor = SingleThreadedExecutor(context=group.context)
    executor.add_node(group.node)
    try:
        group.wait_for(lambda: pub.get_subscription_count() > 0
                       and sub.get_publisher_count() > 0, 'echo process matched')

        def answered():
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.1)
            return state['answers'] > 0

        group.wait_for(answered, 'answer from the echo process')
        deadline = clock() + 0.2
        while clock() < deadline:
            executor.spin_once(timeout_sec=0.05)
        state.update(measuring=True, end=clock() + seconds, sent=clock())
        pub.publish(msg)
        while clock() < state['end'] + 1.0 and (not state['times'] or clock() < state['end']):
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.remove_node(group.node)
        executor.shutdown()
        group.node.destroy_subscription(sub)
        group.node.destroy_publisher(pub)
    return state['times'], 0


# --------------------------------------------------------------------------------------------
# Steps of a paused simulation: one SimulateSteps goal, as ros2 action send_goal sends it
# --------------------------------------------------------------------------------------------

def step_paused(group, steps: int, timeout: float = STARTUP_TIMEOUT):
    """
    Pause the group's simulator, step it by one SimulateSteps goal, play it again.

    Returns
    -------
    float or None
        The wall time (s) from sending the goal to its result, as ``ros2 action send_goal``
        waits for it; None where simulation_interfaces is not installed.

    """
    types, _ = standard_types()
    if types is None:
        return None
    from rclpy.action import ActionClient
    executor = SingleThreadedExecutor(context=group.context)
    executor.add_node(group.node)
    state = group.node.create_client(types.srv.SetSimulationState,
                                     '/twbmr_simulator/set_simulation_state')
    action = ActionClient(group.node, types.action.SimulateSteps,
                          '/twbmr_simulator/simulate_steps')
    ok = types.msg.Result.RESULT_OK

    def wait(future, what):
        end = time.monotonic() + timeout
        while not future.done() and time.monotonic() < end:
            executor.spin_once(timeout_sec=POLL)
            group.check()
        if not future.done():
            raise BenchmarkError(f'no {what} within {timeout:g} s')
        return future.result()

    def set_state(value):
        request = types.srv.SetSimulationState.Request()
        request.state.state = value
        result = wait(state.call_async(request), 'answer of set_simulation_state').result
        if result.result != ok:
            raise BenchmarkError(f'set_simulation_state {value}: {result.error_message}')

    try:
        if not (state.wait_for_service(timeout_sec=timeout)
                and action.wait_for_server(timeout_sec=timeout)):
            raise BenchmarkError("no simulator's set_simulation_state and simulate_steps")
        set_state(types.msg.SimulationState.STATE_PAUSED)
        started = time.monotonic()
        handle = wait(action.send_goal_async(types.action.SimulateSteps.Goal(steps=steps)),
                      'answer to the SimulateSteps goal')
        result = wait(handle.get_result_async(), 'SimulateSteps result').result.result
        wall = time.monotonic() - started
        if result.result != ok:
            raise BenchmarkError(f'SimulateSteps of {steps} steps: {result.error_message}')
        set_state(types.msg.SimulationState.STATE_PLAYING)
        return wall
    finally:
        action.destroy()
        group.node.destroy_client(state)
        executor.remove_node(group.node)
        executor.shutdown()
