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
``benchmark``: the package's performance figures in one run, each beside its reference.

It prints one progress line per figure as it is measured, then a table of every figure with
its reference, their ratio and its target where there is one (PASS or MISS; a miss
does not fail the run), and the conditions of each figure; ``--json FILE`` writes the same
with the machine it ran on.  The in-process figures run the core (no rclpy; ``--in-process``
measures them alone); the others (``--ros`` measures them alone) start
the installed executables as separate processes, the way ``ros2 run`` does
(``--ros-args --params-file config/robot.yaml --params-file config/<node>.yaml -p ...``), each
group of processes in its own ROS domain with localhost discovery, and stop them by process
id (SIGINT first).  The benchmark's own subscriptions are never executed by an executor: it
takes their serialized messages, with the middleware's timestamps, directly.

Exit status: 0 when every figure was measured (whatever the targets say), 1 when something
broke (a process failed to start, to run or to stop cleanly), 2 for a bad argument.
"""

import argparse
from dataclasses import dataclass
import datetime
import importlib.util
import json
import math
import os
import random
import shutil
import signal
import socket
import statistics
import sys
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, JointState

from ..bench.harness import config_file, executable
from ..bench.identify import identify_figures
from ..bench.in_process import core_figures, gym_figures, measure_bag_write, measure_supervise
from ..bench.processes import (around_recorder, benchmark_command, BenchmarkError,
                               clock_subscription, combine, EchoNode, Group, measure_rtf,
                               newest_clock, ping_executor, ping_hotwait, POLL, PUBLISH_RATE,
                               qos, STARTUP_TIMEOUT, step_paused, thread_seconds, wait_clock)
from ..bench.report import (clean, compare, fmt, machine_info, percentile, print_comparison,
                            print_table, Report, TARGETS)
from ..ros.cdr import first_stamp_ns
from ..ros.conversions import diagnostic_statuses, SIMULATION_HARDWARE_ID
from ..ros.node_main import run_node
from ..studies.runs import interrupt_once

GROUPS = ('pingpong', 'free', 'lockstep', 'realtime', 'fleet', 'view')
"""The groups of processes; group i runs in ROS domain base + i."""
MAX_DOMAIN = 232
"""The largest ROS domain id Fast DDS maps to ports."""


@dataclass(frozen=True)
class Durations:
    """Measurement lengths (s of wall time unless said otherwise)."""

    core: float
    """In-process integrators, interleaved, per integrator."""
    batch_sim: float
    """Simulated seconds of the batch manoeuvre."""
    pingpong: float
    """Each ping-pong."""
    free: float
    """Each free-running condition."""
    lockstep: float
    """Each lockstep condition."""
    realtime: float
    """The real-time run (drift, latency, CPU)."""
    fleet: float
    """Each window of each fleet size (real time, then lockstep)."""
    fleet_sizes: tuple
    """Numbers of robots in one simulator, each with its controller (besides one robot)."""
    paused_steps: int
    """Steps of the SimulateSteps goal that steps the paused real-time simulator (a count)."""
    view: float
    """Each window of the view group (free running without and with the page, real time)."""


FULL = Durations(core=2.0, batch_sim=2.0, pingpong=4.0, free=6.0, lockstep=6.0,
                 realtime=60.0, fleet=4.0, fleet_sizes=(2, 4, 8), paused_steps=1000,
                 view=6.0)
QUICK = Durations(core=0.3, batch_sim=0.4, pingpong=0.5, free=0.5, lockstep=0.5, realtime=2.0,
                  fleet=0.5, fleet_sizes=(2,), paused_steps=100, view=1.0)


def pingpong_figures(report, durations, domain, logdir):
    """Measure both ping-pongs in one domain (one echo process after the other)."""
    group = Group(domain, logdir, 'twbmr_bench_ping')
    results = {}
    try:
        for mode, run in (('hotwait', ping_hotwait), ('executor', ping_executor)):
            echo = group.start('benchmark-echo', command=benchmark_command() + [
                '--echo', mode])
            times, lost = run(group, durations.pingpong)
            group.stop(echo)
            results[mode] = {'round_trips_per_s': len(times) / sum(times),
                             'p50_us': 1e6 * percentile(times, 0.5),
                             'p99_us': 1e6 * percentile(times, 0.99),
                             'round_trips': len(times), 'lost': lost}
    finally:
        group.close()
    hot, plain = results['hotwait'], results['executor']
    setup = report.setup('ping-pong', {
        'processes': 'this benchmark and one echo process (benchmark --echo), '
                     f'ROS domain {domain}',
        'message': 'sensor_msgs/JointState with 2 named efforts (a wheel_torques message), '
                   'reliable, depth 10, one in flight at a time',
        'wall_seconds': durations.pingpong})
    report.add('pingpong_hotwait', 'round trips/s between two Python processes, serialized '
               "messages taken from a wait set (the nodes' HotWait technique)",
               hot['round_trips_per_s'], 'round trips/s',
               {'this_side': 'publish the bytes, HotWait.wait/take the answer',
                'echo_side': 'a HotWait thread takes the bytes and publishes them back'},
               ('executor ping-pong', plain['round_trips_per_s'], 'round trips/s',
                'the same with plain rclpy: SingleThreadedExecutor callbacks and '
                'deserialized messages on both sides'),
               extra={'hotwait': hot, 'executor': plain}, setup=setup)
    return results


# --------------------------------------------------------------------------------------------
# Free running and lockstep
# --------------------------------------------------------------------------------------------

def start_free_running(group):
    """
    Start a free-running simulator (real_time_factor 0, no controller); return it and /clock.

    Its /clock is flowing when this returns (and half a second past its start-up).
    """
    sim = group.start('simulator', params={'real_time_factor': 0.0, 'lockstep': False,
                                           'startup_timeout': 0.0})
    clock = clock_subscription(group)
    wait_clock(group, clock)
    time.sleep(0.5)
    return sim, clock


def free_figures(report, durations, domain, logdir, physics_steps_per_s):
    """Free running (real_time_factor 0, no controller): /clock only, then with a recorder."""
    group = Group(domain, logdir, 'twbmr_bench_free')
    try:
        sim, clock = start_free_running(group)
        alone, recorded = around_recorder(group, clock, durations.free, [sim],
                                          os.path.join(logdir, f'bag_free_{domain}'))
        group.stop(sim)
    finally:
        group.close()
    setup = report.setup('free running', {
        'simulator': 'real_time_factor 0.0, lockstep false, startup_timeout 0, physics '
                     '1000 Hz, odom/imu/joint_states//tf and /clock at 200 Hz of simulated '
                     'time; no controller (zero torque: the robot stays upright)',
        'measured': 'real-time factor = simulated / wall time between the first and the last '
                    '/clock of the window: stamp of the newest message against its DDS '
                    'reception time (taken every 20 ms, best effort depth 1)',
        'windows': f'{durations.free:g} s of wall time each: without the recorder, with it '
                   '(once it subscribed to every topic, plus 0.5 s), without it again; the '
                   'figure without is the two windows together',
        'ros_domain_id': domain})
    ceiling = physics_steps_per_s / 1000.0 if physics_steps_per_s else None
    report.add('free_rtf_clock', 'free-running real-time factor, only a /clock subscriber',
               alone['rtf'], 'x real time',
               {'subscribers': 'this benchmark on /clock', 'sim_seconds': alone['sim_seconds']},
               ('physics_step ceiling', ceiling, 'x real time',
                'core_physics_step / 1000: the factor of the integration alone'),
               extra={'cpu_percent': alone['cpu'], 'windows_rtf': alone['windows']},
               setup=setup)
    report.add('free_rtf_recorder', 'free-running real-time factor with the recorder',
               recorded['rtf'], 'x real time',
               dict({'subscribers': 'the record app on ' + ' '.join(recorded['topics'])
                     + ' (sim-time receive stamps), this benchmark on /clock',
                     'sim_seconds': recorded['sim_seconds']}, **recorded['conditions']),
               ('/clock only', alone['rtf'], 'x real time', 'free_rtf_clock'),
               extra={'cpu_percent': recorded['cpu'], 'bag': recorded['bag']}, setup=setup)
    return recorded


def recorder_figure(report, recorded, bag_write):
    """Record the recorder's CPU per message while it records the free-running simulator."""
    offered = recorded['rtf'] * PUBLISH_RATE * len(recorded['topics'])
    bag = recorded['bag']
    complete = bag['complete'] if math.isfinite(bag['complete']) else 1.0
    received = offered * complete
    cpu = recorded['cpu']['record']
    per_message = cpu / 100.0 / received if received > 0 else math.nan
    report.add('recorder_cost', 'CPU time of the record app per recorded message',
               1e6 * per_message, 'us/msg',
               {'load': f'the free-running simulator of free_rtf_recorder: {fmt(offered)} '
                        'msgs/s offered on ' + ' '.join(recorded['topics']),
                'how': 'CPU of the record process over the window / the messages in it (the '
                       'offered rate x the fraction of the samples the bag holds: the stamps '
                       'of odom, imu, joint_states and /clock in it, on their 5 ms grid)'},
               ('Writer.write alone', 1e6 * bag_write, 'us/msg',
                'the rosbags mcap Writer.write of an imu-sized message in this process: the '
                "recorder's floor"),
               extra={'messages_per_s': received, 'cpu_percent': cpu,
                      'capacity_msgs_per_s_one_core': 1.0 / per_message if per_message > 0
                      else None, 'bag_fraction_of_published': bag['complete']},
               setup='free running')


def lockstep_figures(report, durations, domain, logdir, pingpong):
    """Lockstep closed loop at real_time_factor 0: without, then with a recorder."""
    group = Group(domain, logdir, 'twbmr_bench_lockstep')
    try:
        sim = group.start('simulator', params={'real_time_factor': 0.0, 'lockstep': True})
        ctl = group.start('controller')
        clock = clock_subscription(group)
        wait_clock(group, clock)
        time.sleep(1.0)
        alone, recorded = around_recorder(group, clock, durations.lockstep, [sim, ctl],
                                          os.path.join(logdir, f'bag_lockstep_{domain}'))
        group.stop(ctl)
        group.stop(sim)
    finally:
        group.close()
    setup = report.setup('lockstep', {
        'simulator': 'lockstep true, real_time_factor 0.0, lockstep_timeout 0.0, physics '
                     '1000 Hz, odom/imu/joint_states//tf and /clock at 200 Hz of simulated time',
        'controller': 'config/controller.yaml (use_sim_time), no cmd_vel: balancing in place',
        'measured': 'as [free running], from /clock',
        'windows': f'{durations.lockstep:g} s of wall time each, as [free running]',
        'ros_domain_id': domain})
    round_trips = pingpong['hotwait']['round_trips_per_s'] if pingpong else None
    ceiling = round_trips / PUBLISH_RATE if round_trips else None
    report.add('lockstep_rtf', 'lockstep closed-loop real-time factor, no recorder',
               alone['rtf'], 'x real time',
               {'subscribers': 'the controller (odom, imu, /clock), this benchmark on /clock',
                'sim_seconds': alone['sim_seconds'],
                'samples_per_s': alone['rtf'] * PUBLISH_RATE},
               ('ping-pong ceiling', ceiling, 'x real time',
                'pingpong_hotwait / 200: one bare HotWait round trip per sample; the ratio is '
                'lockstep samples/s over ping-pong round trips/s'),
               extra={'cpu_percent': alone['cpu'], 'windows_rtf': alone['windows']},
               setup=setup)
    report.add('lockstep_rtf_recorder', 'lockstep closed-loop real-time factor with the '
               'recorder', recorded['rtf'], 'x real time',
               dict({'subscribers': 'the controller, the record app on '
                     + ' '.join(recorded['topics']) + ', this benchmark on /clock',
                     'sim_seconds': recorded['sim_seconds'],
                     'samples_per_s': recorded['rtf'] * PUBLISH_RATE}, **recorded['conditions']),
               ('no recorder', alone['rtf'], 'x real time', 'lockstep_rtf'),
               extra={'cpu_percent': recorded['cpu'], 'bag': recorded['bag']}, setup=setup)


# --------------------------------------------------------------------------------------------
# Real time: drift, latency, CPU, overruns (one run)
# --------------------------------------------------------------------------------------------

def simulator_counters(data: bytes):
    """Return the simulator's /diagnostics counters (dict of int), or None for another node."""
    for status in diagnostic_statuses(data):
        if status.hardware_id == SIMULATION_HARDWARE_ID:
            return {key: int(status.values[key]) for key in ('overruns', 'resyncs')
                    if key in status.values}
    return None


def realtime_window(durations, domain, logdir) -> dict:
    """
    Run the simulator at real_time_factor 1.0 with the controller; return the window's data.

    Returns
    -------
    dict
        ``clocks`` (DDS reception time, /clock stamp, ns), ``imu_sent`` and ``torque_sent``
        (sample stamp -> DDS source timestamp, ns), ``counters`` (reception time, the
        simulator's /diagnostics counters; the first one from before the window), ``cpu``
        (% of one core of simulator and controller), ``threads`` (the same per thread),
        ``wall`` (s, the window) and ``paused_wall`` (s: after the window, the simulator
        paused and stepped by one SimulateSteps goal of ``durations.paused_steps``, from the
        goal sent to its result; None without simulation_interfaces).

    """
    group = Group(domain, logdir, 'twbmr_bench_realtime')
    try:
        sim = group.start('simulator')
        ctl = group.start('controller')
        clock = clock_subscription(group)
        imu = group.subscribe(Imu, 'imu', qos(1000))
        torques = group.subscribe(JointState, 'wheel_torques', qos(1000))
        diagnostics = group.subscribe(DiagnosticArray, '/diagnostics', qos(100))
        group.wait_for(lambda: bool(group.take(torques)), 'wheel_torques from the controller')
        time.sleep(1.0)
        imu_sent, torque_sent, clocks, counters = {}, {}, [], []

        def poll():
            for data, info in group.take(imu):
                imu_sent.setdefault(first_stamp_ns(data), info['source_timestamp'])
            for data, info in group.take(torques):
                torque_sent.setdefault(first_stamp_ns(data), info['source_timestamp'])
            sample = newest_clock(group, clock)
            if sample is not None:
                clocks.append(sample)
            for data, info in group.take(diagnostics):
                values = simulator_counters(data)
                if values:
                    counters.append((info['received_timestamp'], values))

        def counted_since(since_ns):
            """Poll; True once the simulator's counters came after ``since_ns`` (system ns)."""
            poll()
            return bool(counters) and counters[-1][0] > since_ns

        # The overruns are counted between two /diagnostics of the simulator (1 Hz): the
        # newest one before the window and the first one after it, both waited for.
        group.wait_for(lambda: counted_since(0), "the simulator's /diagnostics")
        imu_sent.clear()
        torque_sent.clear()
        clocks.clear()
        del counters[:-1]           # the baseline: the newest counters before the window
        threads0 = (thread_seconds(sim.pid), thread_seconds(ctl.pid))
        cpu0, wall0 = (sim.cpu(), ctl.cpu()), time.monotonic()
        end = wall0 + durations.realtime
        while time.monotonic() < end:
            time.sleep(POLL)
            poll()
        wall = time.monotonic() - wall0
        cpu = (100.0 * (sim.cpu() - cpu0[0]) / wall, 100.0 * (ctl.cpu() - cpu0[1]) / wall)
        threads = [{name: 100.0 * (seconds - before.get(name, 0.0)) / wall
                    for name, seconds in thread_seconds(process.pid).items()
                    if seconds > before.get(name, 0.0)}
                   for process, before in zip((sim, ctl), threads0)]
        window_end = time.time_ns()
        group.wait_for(lambda: counted_since(window_end),
                       "the simulator's /diagnostics after the window")
        paused = step_paused(group, durations.paused_steps)
        group.check()
        group.stop(ctl)
        group.stop(sim)
    finally:
        group.close()
    return {'clocks': clocks, 'imu_sent': imu_sent, 'torque_sent': torque_sent,
            'counters': counters, 'cpu': cpu, 'threads': threads, 'wall': wall,
            'paused_wall': paused}


def realtime_figures(report, durations, domain, logdir, core_rates, supervise_time):
    """
    Measure one run at real_time_factor 1.0 with the controller (`realtime_window`).

    Pacing drift, sensor-to-torque latency, CPU per node and overruns, all over one window;
    then the steps of the same simulator paused, against its rate while playing.
    """
    window = realtime_window(durations, domain, logdir)
    clocks, imu_sent, torque_sent = window['clocks'], window['imu_sent'], window['torque_sent']
    counters, cpu, threads, wall = (window['counters'], window['cpu'], window['threads'],
                                    window['wall'])
    if len(clocks) < 2:
        raise BenchmarkError('too few /clock messages in the real-time run')
    w0, s0 = clocks[0]
    drifts = [((s - s0) - (w - w0)) * 1e-9 for w, s in clocks]
    elapsed = (clocks[-1][0] - w0) * 1e-9
    setup = report.setup('real time', {
        'simulator': 'real_time_factor 1.0, lockstep false, physics 1000 Hz, '
                     'odom/imu/joint_states//tf and /clock at 200 Hz',
        'controller': 'config/controller.yaml (use_sim_time), no cmd_vel: balancing in place',
        'subscribers': 'the controller; this benchmark on /clock (best effort depth 1) and on '
                       'imu, wheel_torques, /diagnostics (reliable, depth 1000 and 100, taken '
                       'every 20 ms); no recorder',
        'window': f'{wall:.1f} s of wall time, after the controller answered and 1 s more; '
                  'drift, latency, CPU and overruns all come from this one run',
        'ros_domain_id': domain})
    report.add('realtime_drift', 'real-time pacing drift: |simulated - wall time elapsed| at '
               'the end of the window', 1e3 * abs(drifts[-1]), 'ms',
               {'how': 'stamp of the newest /clock against its DDS reception time, from the '
                       'first message of the window to the last', 'clock_samples': len(clocks)},
               ('wall time elapsed', 1e3 * elapsed, 'ms', 'the length of the window: the ratio '
                'is the drift as a fraction'),
               extra={'final_drift_ms': 1e3 * drifts[-1],
                      'max_abs_drift_ms': 1e3 * max(abs(d) for d in drifts),
                      'p99_abs_drift_ms': 1e3 * percentile([abs(d) for d in drifts], 0.99),
                      'fraction': drifts[-1] / elapsed if elapsed > 0 else None}, setup=setup)
    latencies = [(torque_sent[s] - imu_sent[s]) * 1e-6 for s in imu_sent if s in torque_sent]
    if not latencies:
        raise BenchmarkError('no wheel_torques answered an imu sample in the window')
    latency_conditions = {
        'how': 'DDS source timestamp of the wheel_torques answering a sample minus that of '
               'the imu message of the same stamp (both publishers on the clock of this machine)',
        'samples': len(latencies),
        'unanswered': sum(1 for s in imu_sent if s not in torque_sent)}
    period = ('sample period', 1e3 / PUBLISH_RATE, 'ms', 'the control period (200 Hz)')
    for key, fraction in (('latency_p50', 0.5), ('latency_p99', 0.99)):
        report.add(key, f'sensor-to-torque latency, {int(fraction * 100)}th percentile',
                   percentile(latencies, fraction), 'ms', latency_conditions, period,
                   extra={'mean_ms': statistics.mean(latencies), 'max_ms': max(latencies)},
                   setup=setup)
    physics_share = 100.0 * 1000.0 / core_rates['simulator'] if core_rates else None
    control_share = 100.0 * PUBLISH_RATE * supervise_time if supervise_time else None
    how = {'how': 'user + system CPU time (psutil cpu_times, every thread) over the window / '
                  'its wall time'}
    report.add('cpu_simulator', 'CPU of the simulator process, % of one core', cpu[0], '%',
               how, ('physics alone', physics_share, '%', '1000 physics_step calls per second '
                     'at the core_physics_step rate: the integration without ROS'),
               extra={'threads_percent': threads[0]}, setup=setup)
    report.add('cpu_controller', 'CPU of the controller process, % of one core', cpu[1], '%',
               how, ('control law alone', control_share, '%', '200 supervise() calls per '
                     'second, timed in-process along a closed-loop run: the control without '
                     'ROS'), extra={'threads_percent': threads[1]}, setup=setup)
    report.add('cpu_total', 'CPU of simulator + controller, % of one core', sum(cpu), '%',
               how, ('core alone', (physics_share or 0.0) + (control_share or 0.0), '%',
                     'the sum of the two above'), setup=setup)
    if len(counters) >= 2:
        (t0, first), (t1, last) = counters[0], counters[-1]
        minutes = (t1 - t0) * 1e-9 / 60.0
        overruns = (last.get('overruns', 0) - first.get('overruns', 0)) / minutes \
            if minutes > 0 else math.nan
        resyncs = last.get('resyncs', 0) - first.get('resyncs', 0)
        span = (t1 - t0) * 1e-9
    else:
        overruns, resyncs, span = math.nan, None, 0.0
    report.add('overruns_per_minute', 'simulator overruns per minute (/diagnostics '
               "'overruns': a sample period that started more than one physics step late)",
               overruns, '/min',
               {'how': 'difference of the counter between the newest /diagnostics before the '
                       'window and the last one in it', 'counted_over_seconds': span,
                'diagnostics_messages': len(counters)},
               ('sample periods per minute', 60.0 * PUBLISH_RATE, '/min',
                'the ratio is the fraction of periods overrun'),
               extra={'resyncs': resyncs}, setup=setup)
    paused_wall = window['paused_wall']
    if paused_wall is None:
        print('paused_steps: not measured: simulation_interfaces is not installed here',
              flush=True)
        return
    report.add('paused_steps', 'steps/s of the paused simulator, stepped by one SimulateSteps '
               'goal', durations.paused_steps / paused_wall, 'steps/s',
               {'how': f'one goal of {durations.paused_steps} steps (publish periods) after the '
                       'window, the simulator paused by SetSimulationState; wall time from the '
                       'goal sent to its result, as ros2 action send_goal waits for it',
                'wall_seconds': paused_wall},
               ('playing', (clocks[-1][1] - s0) / (clocks[-1][0] - w0) * PUBLISH_RATE,
                'steps/s', 'publish periods per second of wall time while playing, from the '
                "window's /clock: a paused simulation steps at the same pace"),
               setup=setup)


# --------------------------------------------------------------------------------------------
# Several robots in one simulator, each with its controller
# --------------------------------------------------------------------------------------------

def set_parameters(group, node_name, values):
    """Set parameters of a node of the group; raise `BenchmarkError` if refused."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    node = rclpy.create_node('twbmr_bench_parameters', context=group.context)
    executor = SingleThreadedExecutor(context=group.context)
    executor.add_node(node)
    try:
        client = node.create_client(SetParameters, f'/{node_name}/set_parameters')
        if not client.wait_for_service(timeout_sec=STARTUP_TIMEOUT):
            raise BenchmarkError(f'no /{node_name}/set_parameters service')
        request = SetParameters.Request(parameters=[
            Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=STARTUP_TIMEOUT)
        if not future.done():
            raise BenchmarkError(f'/{node_name}/set_parameters did not answer')
        refused = [r.reason for r in future.result().results if not r.successful]
        if refused:
            raise BenchmarkError(f'/{node_name} refused {values}: {refused}')
    finally:
        executor.shutdown()
        node.destroy_node()


def fleet_run(group, robots, seconds):
    """
    Run ``robots`` robots in one simulator, each with its own controller process.

    The simulator starts in real time (``real_time_factor`` 1.0, no lockstep): the first
    window gives the CPU of every process; then it is switched to lockstep as fast as
    possible (``set_parameters``) and the second window gives the real-time factor.
    """
    names = [f'r{i + 1}' for i in range(robots)]
    sim = group.start('simulator', params={'robots': '[' + ', '.join(names) + ']'})
    controllers = []
    torques = {}
    for name in names:
        controllers.append(group.start(f'controller {name}', command=[
            executable('controller'), '--ros-args', '--params-file', config_file('robot.yaml'),
            '--params-file', config_file('controller.yaml'), '-r', f'__ns:=/{name}']))
        torques[name] = group.subscribe(JointState, f'/{name}/wheel_torques', qos(10))
    answered = set()

    def everyone_answers():
        answered.update(name for name, sub in torques.items() if group.take(sub))
        return len(answered) == robots

    group.wait_for(everyone_answers, f'wheel_torques from all {robots} controllers')
    clock = clock_subscription(group)
    wait_clock(group, clock)
    time.sleep(1.0)
    paced = measure_rtf(group, clock, seconds, [sim] + controllers)
    set_parameters(group, 'twbmr_simulator', {'lockstep': True, 'real_time_factor': 0.0})
    time.sleep(0.5)
    lockstep = measure_rtf(group, clock, seconds, [sim] + controllers)
    for process in reversed(controllers):
        group.stop(process)
    group.stop(sim)
    fell = [line for line in sim.output(100000).splitlines() if ' fell at ' in line]
    if fell:
        raise BenchmarkError(f'with {robots} robots: ' + '; '.join(fell))
    cpu = paced['cpu']
    return {'robots': robots, 'realtime_rtf': paced['rtf'], 'lockstep_rtf': lockstep['rtf'],
            'cpu_simulator': cpu['simulator'],
            'cpu_controllers': sum(v for k, v in cpu.items() if k.startswith('controller')),
            'cpu_total': sum(cpu.values()), 'lockstep_cpu_total': sum(lockstep['cpu'].values())}


def single_robot(report) -> dict:
    """Return the one-robot figures measured so far that the fleet figures compare with."""
    return {key: report.figures[key]['value'] for key in ('lockstep_rtf', 'cpu_total')
            if key in report.figures}


def fleet_figures(report, durations, domain, logdir, single):
    """
    One simulator with 2, 4, 8 robots (``durations.fleet_sizes``), each with its controller.

    ``single`` holds the one-robot figures of the lockstep and real-time groups (the
    references): ``lockstep_rtf`` and ``cpu_total``.
    """
    runs = []
    for robots in durations.fleet_sizes:
        group = Group(domain, logdir, 'twbmr_bench_fleet')
        try:
            runs.append(fleet_run(group, robots, durations.fleet))
        finally:
            group.close()
    setup = report.setup('fleet', {
        'simulator': 'one process, robots [r1, ..., rN] (each in its namespace /rN/, frames '
                     'rN/), physics 1000 Hz, 200 Hz samples per robot, one /clock',
        'controllers': 'one process per robot: config/controller.yaml, -r __ns:=/rN, no '
                       'cmd_vel: balancing in place',
        'windows': f'{durations.fleet:g} s of wall time at real_time_factor 1.0 (lockstep '
                   'false: CPU), then set_parameters lockstep true, real_time_factor 0.0 and '
                   f'{durations.fleet:g} s more (real-time factor), from /clock',
        'ros_domain_id': domain})
    one_rtf, one_cpu = single.get('lockstep_rtf'), single.get('cpu_total')
    for run in runs:
        robots = run['robots']
        report.add(f'fleet{robots}_lockstep_rtf', f'lockstep real-time factor, {robots} robots '
                   'in one simulator, each with its controller', run['lockstep_rtf'],
                   'x real time', {'robots': robots},
                   ('one robot', one_rtf, 'x real time', 'lockstep_rtf: the ratio is the '
                    'slow-down of the whole simulation'),
                   extra={'robot_seconds_per_s': robots * run['lockstep_rtf'],
                          'cpu_percent_total': run['lockstep_cpu_total']}, setup=setup)
        report.add(f'fleet{robots}_cpu', f'CPU of the simulator + {robots} controllers in '
                   'real time, % of one core', run['cpu_total'], '%', {'robots': robots},
                   (f'{robots} x one robot', robots * one_cpu if one_cpu else None, '%',
                    'cpu_total times the number of robots: linear scaling'),
                   extra={'cpu_simulator': run['cpu_simulator'],
                          'cpu_controllers': run['cpu_controllers'],
                          'realtime_rtf': run['realtime_rtf']}, setup=setup)


# --------------------------------------------------------------------------------------------
# The view page: its cost to the simulation it watches
# --------------------------------------------------------------------------------------------

VIEW_FIGURES = ('view_rtf_ratio', 'view_cpu', 'view_page_fps', 'view_rtf_ratio_unpinned')
PAGE_TIMEOUT = 120.0
"""s: the longest wait for the page to show the robot (a software-rendered first frame)."""
SPIN_RATE = 1.0
"""rad/s: the yaw rate the robot spins at in the real-time window (everything on the page
moves: the pose, the wheels, the plots)."""


def free_port() -> int:
    """Return a TCP port free on 127.0.0.1 now (for the view's page)."""
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def tree_cpu(pid: int) -> float:
    """Return the CPU time so far of a process and all its descendants (s, psutil)."""
    import psutil
    total = 0.0
    try:
        root = psutil.Process(pid)
        processes = [root] + root.children(recursive=True)
    except psutil.Error:
        return total
    for process in processes:
        try:
            times = process.cpu_times()
        except psutil.Error:
            continue                # ended meanwhile
        total += times.user + times.system + times.children_user + times.children_system
    return total


def pin_tree(pid: int, cores) -> set:
    """
    Run a process and all its descendants on ``cores`` only (CPU numbers; psutil).

    Returns the cores it ran on before (all of the machine's when it was not pinned).
    Processes it starts later inherit the affinity of their parent.
    """
    import psutil
    root = psutil.Process(pid)
    before = set(root.cpu_affinity())
    for process in [root] + root.children(recursive=True):
        try:
            process.cpu_affinity(sorted(cores))
        except psutil.Error:
            continue                # ended meanwhile
    return before


def browser_core() -> set:
    """Return the core the benchmark's browser is pinned to (the last; none on one core)."""
    cores = sorted(os.sched_getaffinity(0))
    return set(cores[-1:]) if len(cores) > 1 else set()


def page_window(group, clock, seconds, watched, browser):
    """
    `measure_rtf` with the page open; add the page's frames/s and the browser's CPU.

    ``page_fps`` is the animation frames per second in which the page drew an update it had
    received since the one before, ``page_received_per_s`` the updates it received and
    ``page_draws_per_s`` all its animation frames (`frames_received`); ``browser_cpu`` the %
    of one core of chromedriver and its Chromium.
    """
    from ..view.browser import frames_received
    frames_received(browser)                    # drop what came before the window
    pid = browser.service.process.pid
    cpu0, wall0 = tree_cpu(pid), time.time()
    measured = measure_rtf(group, clock, seconds, watched)
    wall1 = time.time()
    span = wall1 - wall0
    measured['browser_cpu'] = 100.0 * (tree_cpu(pid) - cpu0) / span
    received, drawn, shown = (
        [t for t in times if wall0 <= t <= wall1] for times in frames_received(browser))
    measured['page_fps'] = len(shown) / span
    measured['page_frames'] = len(shown)
    measured['page_received_per_s'] = len(received) / span
    measured['page_draws_per_s'] = len(drawn) / span
    return measured


def view_run(durations, domain, logdir) -> dict:
    """
    One free-running simulator, watched by ``view`` with its page open in headless Chromium.

    Windows of ``durations.view`` s: free running without the view; with the view and the
    page open, the browser pinned to a core of its own (`browser_core`: it stands for the
    user's screen, often another machine); the same with the browser on every core; at
    real_time_factor 1.0 with both (set_parameters) and the controller, the robot spinning
    at `SPIN_RATE`, the browser pinned again; free running again after the view, the browser
    and the controller stopped.  Returns the `measure_rtf` windows.
    """
    from selenium.common.exceptions import WebDriverException
    from ..view.browser import count_frames, headless_chromium
    group = Group(domain, logdir, 'twbmr_bench_view')
    browser = profile = None
    try:
        sim, clock = start_free_running(group)
        before = measure_rtf(group, clock, durations.view, [sim])
        port = free_port()
        url = f'http://127.0.0.1:{port}'
        view = group.start('view', param_files=[], extra_args=['--port', str(port)])
        group.wait_for(lambda: url in view.output(), 'the view serving its page')
        try:
            browser, profile = headless_chromium()
            pinned = browser_core()
            everywhere = pin_tree(browser.service.process.pid, pinned) if pinned else None
            count_frames(browser)
            browser.get(url)
        except WebDriverException as err:
            raise BenchmarkError(f'headless Chromium could not open {url}: {err.msg}') from None
        group.wait_for(lambda: 'robot: upright' in browser.execute_script(
            'return document.body.innerText'), 'the robot on the page', PAGE_TIMEOUT)
        time.sleep(0.5)
        watched = page_window(group, clock, durations.view, [sim, view], browser)
        if pinned:
            pin_tree(browser.service.process.pid, everywhere)
            time.sleep(0.5)
            unpinned = page_window(group, clock, durations.view, [sim, view], browser)
            pin_tree(browser.service.process.pid, pinned)
        else:
            unpinned = watched
        set_parameters(group, 'twbmr_simulator', {'real_time_factor': 1.0})
        ctl = group.start('controller', params={'cmd_vel_timeout': 3600.0})
        spin = group.node.create_publisher(Twist, 'cmd_vel', qos(10))
        group.wait_for(lambda: spin.get_subscription_count() > 0, 'the controller on cmd_vel')
        command = Twist()
        command.angular.z = SPIN_RATE
        odom = group.subscribe(Odometry, 'odom', qos(10, reliable=False))

        def spinning():
            # sent until the robot spins: a command published as the controller's
            # subscription is still matching is lost (the page would draw a robot standing)
            spin.publish(command)
            newest = group.newest(odom)
            return newest is not None and deserialize_message(
                newest[0], Odometry).twist.twist.angular.z > 0.5 * SPIN_RATE

        group.wait_for(spinning, f'the robot spinning at {SPIN_RATE:g} rad/s')
        time.sleep(1.0)
        paced = page_window(group, clock, durations.view, [sim, view, ctl], browser)
        browser.quit()
        browser = None
        group.stop(view)
        group.stop(ctl)
        set_parameters(group, 'twbmr_simulator', {'real_time_factor': 0.0})
        time.sleep(0.5)
        after = measure_rtf(group, clock, durations.view, [sim])
        group.stop(sim)
    finally:
        if browser is not None:
            browser.quit()
        if profile is not None:
            shutil.rmtree(profile, ignore_errors=True)
        group.close()
    return {'without': combine(before, after), 'with': watched, 'paced': paced,
            'unpinned': unpinned, 'browser_cores': sorted(pinned)}


def view_figures(report, durations, domain, logdir):
    """Measure the view's cost: the real-time factor with its page open, its CPU, its rate."""
    from ..view.browser import missing
    absent = missing()
    if absent:
        report.skip(VIEW_FIGURES, f'needs {", ".join(absent)} (apt-get install chromium '
                    'chromium-driver; pip install "twbmr_ros[view]" selenium)')
        return
    from ..view.live import FRAME_RATE
    run = view_run(durations, domain, logdir)
    without, watched, paced = run['without'], run['with'], run['paced']
    cores = run['browser_cores']
    pinning = (f'pinned to core {cores[0]} (chromedriver, Chromium and every process it '
               'starts: os.sched_setaffinity through psutil), standing for the screen of '
               'another machine; the simulator and view on any core' if cores
               else 'on the one core (not pinned)')
    setup = report.setup('view', {
        'simulator': 'real_time_factor 0.0 (then 1.0), lockstep false, startup_timeout 0, '
                     'physics 1000 Hz, odom/imu/joint_states//tf and /clock at 200 Hz of '
                     'simulated time; free running: no controller (zero torque: the robot '
                     'stays upright)',
        'real_time': 'real_time_factor 1.0 (set_parameters), the controller '
                     '(config/controller.yaml, cmd_vel_timeout 3600) spinning the robot in '
                     f'place at {SPIN_RATE:g} rad/s (one cmd_vel)',
        'view': 'view --port <free>, default parameters (draws at '
                f'{FRAME_RATE:g} frames/s of wall time)',
        'page': 'headless Chromium (view/browser.py: SwiftShader WebGL, 960 x 640) on the '
                "page, waited for until it shows the robot's status",
        'browser': pinning,
        'windows': f'{durations.view:g} s of wall time each: free running without view; with '
                   'view and the page (browser pinned); the same with the browser on every '
                   'core (view_rtf_ratio_unpinned); real time with both and the controller '
                   '(browser pinned); free running again after view, the browser and the '
                   'controller stopped (the figure without is the first and the last '
                   'together)',
        'ros_domain_id': domain})
    report.add('view_rtf_ratio', 'free-running real-time factor with view and its page '
               'open (the ratio to the same without is the target)', watched['rtf'],
               'x real time', {'sim_seconds': watched['sim_seconds']},
               ('without view', without['rtf'], 'x real time', 'the same simulator without '
                'view, before and after it in the same run'),
               extra={'cpu_percent': watched['cpu'], 'browser_cpu_percent':
                      watched['browser_cpu'], 'page_fps': watched['page_fps'],
                      'windows_rtf_without': without['windows']}, setup=setup)
    unpinned = run['unpinned']
    report.add('view_rtf_ratio_unpinned', 'free-running real-time factor with view and its '
               'page open, the browser on every core (informational: the browser competes '
               'with the simulator for the CPU)', unpinned['rtf'], 'x real time',
               {'sim_seconds': unpinned['sim_seconds'], 'browser': 'on every core' if cores
                else 'on the one core, as view_rtf_ratio (the same window)'},
               ('without view', without['rtf'], 'x real time', 'the same simulator without '
                'view, before and after it in the same run'),
               extra={'cpu_percent': unpinned['cpu'], 'browser_cpu_percent':
                      unpinned['browser_cpu'], 'page_fps': unpinned['page_fps']}, setup=setup)
    report.add('view_cpu', 'CPU of view at real time with its page open, % of one core',
               paced['cpu']['view'], '%',
               {'how': 'user + system CPU time (psutil) of the view process over the '
                       'real_time_factor 1.0 window / its wall time',
                'real_time_factor': paced['rtf']},
               ('simulator', paced['cpu']['simulator'], '%', 'the simulator it watches, '
                'same window'),
               extra={'browser_cpu_percent': paced['browser_cpu'],
                      'controller_cpu_percent': paced['cpu']['controller'],
                      'free_running_cpu_percent': watched['cpu']['view']}, setup=setup)
    report.add('view_page_fps', 'updates the page draws per second at real time',
               paced['page_fps'], 'frames/s',
               {'how': 'animation frames of the page over the real_time_factor 1.0 window '
                       'that drew an update received since the frame before (the '
                       "message_batch messages viser's websocket worker hands the page; "
                       'both counted by a script in the page: view/browser.py count_frames; '
                       'view sends one update per frame it draws) / its wall time',
                'frames': paced['page_frames']},
               ('frames sent', FRAME_RATE, 'frames/s', "view's frame rate: the ratio is the "
                'share of its frames the page drew'),
               extra={'free_running_page_fps': watched['page_fps'],
                      'updates_received_per_s': paced['page_received_per_s'],
                      'page_animation_frames_per_s': paced['page_draws_per_s'],
                      'browser_cpu_percent': paced['browser_cpu']}, setup=setup)


# --------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------

def domain_id(text: str) -> int:
    """Parse a ROS domain id that leaves room for every group (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if not 0 <= value <= MAX_DOMAIN - len(GROUPS) + 1:
        raise argparse.ArgumentTypeError(
            f'{value} is out of range: the groups use domains {value}..{value + len(GROUPS) - 1}'
            f', which must lie within 0..{MAX_DOMAIN}')
    return value


def parse(argv):
    """Parse the command line (an invalid one exits 2 with the reason)."""
    parser = argparse.ArgumentParser(prog='benchmark', description=__doc__.strip().splitlines()[0]
                                     .strip('`: '))
    parser.add_argument('--quick', action='store_true',
                        help='measure a few seconds per figure (about 40 s in all)')
    parser.add_argument('--json', metavar='FILE', help='also write the figures as JSON')
    parser.add_argument('--domain-id', type=domain_id, default=None,
                        help=f'first ROS domain id; group i uses it + i ({len(GROUPS)} groups). '
                             'Default: $ROS_DOMAIN_ID if set, else random in 150..230')
    parser.add_argument('--only', action='append', choices=GROUPS, metavar='GROUP',
                        help='measure only this group of processes (repeatable; one of '
                             f'{", ".join(GROUPS)}); the in-process figures, the references '
                             'of the others, are always measured')
    scope = parser.add_mutually_exclusive_group()
    scope.add_argument('--in-process', action='store_true',
                       help='only the in-process figures (the core, the batch engine and its '
                            'backends, the Gymnasium environments): no ROS processes')
    scope.add_argument('--ros', action='store_true',
                       help='only the figures of the ROS processes (with the in-process '
                            'measurements they are compared with)')
    parser.add_argument('--compare', nargs=2, metavar=('BEFORE', 'AFTER'),
                        help='measure nothing: print the figures of two --json files side by '
                             'side (two checkouts, say), marking those worse by more than '
                             '--tolerance')
    parser.add_argument('--tolerance', type=float, default=5.0, metavar='PERCENT',
                        help='with --compare: how much worse a figure may be (default 5)')
    parser.add_argument('--echo', choices=('hotwait', 'executor'), help=argparse.SUPPRESS)
    options = parser.parse_args(argv)
    if options.compare:
        options.documents = []
        for path in options.compare:
            try:
                with open(path) as handle:
                    document = json.load(handle)
            except (OSError, ValueError) as err:
                parser.error(f'--compare: cannot read {path}: {err}')
            if not isinstance(document, dict) or 'figures' not in document:
                parser.error(f'--compare: {path} is not a benchmark --json file (no figures)')
            options.documents.append(document)
        if not (math.isfinite(options.tolerance) and options.tolerance >= 0.0):
            parser.error(f'--tolerance must be a percentage >= 0, got {options.tolerance}')
        return options
    if options.in_process and options.only:
        parser.error('--only names groups of ROS processes, which --in-process leaves out')
    if not (options.in_process or options.echo) and importlib.util.find_spec('psutil') is None:
        parser.error('psutil is not installed; the CPU figures of the ROS processes need it '
                     '(pip install twbmr_ros[bench], or apt install python3-psutil); '
                     '--in-process runs without it')
    if options.domain_id is None:
        env = os.environ.get('ROS_DOMAIN_ID')
        if env:
            try:
                options.domain_id = domain_id(env)
            except argparse.ArgumentTypeError as err:
                parser.error(f'ROS_DOMAIN_ID: {err}')
        else:
            options.domain_id = random.randint(150, 230 - len(GROUPS) + 1)
    if options.json:
        folder = os.path.dirname(os.path.abspath(options.json))
        if not os.path.isdir(folder):
            parser.error(f'--json: no such directory {folder}')
    return options


def run(options) -> int:
    """Measure every figure, print them, write the JSON; return the exit status."""
    durations = QUICK if options.quick else FULL
    started = time.monotonic()
    wall_start = datetime.datetime.now(datetime.timezone.utc)
    report = Report(started)
    machine = machine_info()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_STATIC_PEERS', None)
    print(f'twbmr_ros benchmark ({"quick" if options.quick else "full"}): ROS domains '
          f'{options.domain_id}..{options.domain_id + len(GROUPS) - 1}, localhost discovery',
          flush=True)
    logdir = tempfile.mkdtemp(prefix='twbmr-bench-')
    core_rates, pingpong, recorded = None, None, None
    supervise_time = bag_write = None
    domains = {name: options.domain_id + i for i, name in enumerate(GROUPS)}
    try:
        core_rates = core_figures(report, durations, backends=not options.ros)
        if not options.ros:
            gym_figures(report, durations)
            identify_figures(report, options.quick)
        supervise_time = measure_supervise(400 if options.quick else 2000)
        bag_write = measure_bag_write(5000 if options.quick else 20000)
        steps = [('pingpong', lambda: pingpong_figures(report, durations,
                                                       domains['pingpong'], logdir)),
                 ('free', lambda: free_figures(report, durations, domains['free'], logdir,
                                               core_rates['simulator'])),
                 ('lockstep', lambda: lockstep_figures(report, durations, domains['lockstep'],
                                                       logdir, pingpong)),
                 ('realtime', lambda: realtime_figures(report, durations,
                                                       domains['realtime'], logdir,
                                                       core_rates, supervise_time)),
                 ('fleet', lambda: fleet_figures(report, durations, domains['fleet'], logdir,
                                                 single_robot(report))),
                 ('view', lambda: view_figures(report, durations, domains['view'], logdir))]
        for name, step in steps:
            if options.in_process or (options.only and name not in options.only):
                continue
            try:
                result = step()
            except BenchmarkError as err:
                report.fail(name, err)
                continue
            if name == 'pingpong':
                pingpong = result
            elif name == 'free':
                recorded = result
                recorder_figure(report, recorded, bag_write)
    except KeyboardInterrupt:
        print('benchmark: interrupted; the processes it started are stopped', file=sys.stderr)
        return 0
    total = time.monotonic() - started
    print_table(report, machine, total)
    if options.json:
        document = {'benchmark': 'twbmr_ros', 'mode': 'quick' if options.quick else 'full',
                    'started_utc': wall_start.isoformat(), 'wall_seconds': total,
                    'ros_domains': domains, 'machine': machine,
                    'durations_s': durations.__dict__, 'targets': {
                        k: {'op': op, 'value': v} for k, (op, v) in TARGETS.items()},
                    'figures': report.figures, 'skipped': report.skipped,
                    'errors': report.errors}
        with open(options.json, 'w') as out:
            json.dump(clean(document), out, indent=2, allow_nan=False)
            out.write('\n')
        print(f'wrote {options.json}')
    if not report.errors:
        shutil.rmtree(logdir, ignore_errors=True)
    else:
        print(f'process logs kept in {logdir}', file=sys.stderr)
    return 1 if report.errors else 0


def main(args=None):
    """Run the benchmark (or, with the hidden ``--echo``, the ping-pong's far end)."""
    original = sys.argv if args is None else args
    options = parse(rclpy.utilities.remove_ros_args(original)[1:])
    if options.echo:
        return run_node(lambda: EchoNode(options.echo), 'twbmr_bench_echo', original)
    if options.compare:
        tolerance = options.tolerance / 100.0
        print_comparison(compare(*options.documents, tolerance), tolerance)
        return 0
    signal.signal(signal.SIGINT, interrupt_once)
    signal.signal(signal.SIGTERM, interrupt_once)
    return run(options)


if __name__ == '__main__':
    sys.exit(main())
