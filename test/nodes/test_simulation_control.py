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
Reset, pause and step, a start the user can rely on, and restarts, over real DDS.

The simulator and the controller run as separate processes, as a user starts them.  The
closed-loop assertions read samples by their stamps (simulation time) and run in lockstep,
paced (`LOCKSTEP_PACE`), so that neither the closed loop nor the probe depends on the load;
free running is tested for what it does, not for how well the robot balances in it.
"""

import math
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from helpers import pitch_of, stamp_ns
from nav_msgs.msg import Odometry
from ros_harness import BEST_EFFORT, DEEP, LOCKSTEP_PACE, next_domain_id, RELIABLE
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import SetBool, Trigger

NS = 1_000_000_000
PERIOD_NS = 5_000_000
LOCKSTEP = {'lockstep': True, 'real_time_factor': LOCKSTEP_PACE}
"""Paced lockstep: every closed-loop assertion holds whatever the load (the probe keeps up)."""


HOLD_COMMAND = {'cmd_vel_timeout': 5.0}
"""The probe sends cmd_vel on a wall-clock timer, which a busy machine may hold up for longer
than the default cmd_vel_timeout on both clocks: a long one keeps the command in force
(timeouts are tested in test_controller_node.py and in-process)."""


class Pair:
    """A simulator and a controller, and a probe that drives and records them by stamp."""

    def __init__(self, ros, simulator_params=None, controller_params=None, start=True,
                 running=True):
        self.ros = ros
        self.probe = ros.probe()
        node = self.probe.node
        self.odom, self.imu, self.clock = {}, {}, []
        self.since_ns = 0                   # samples published before this wall time are dropped
        self.probe.subscribe(Odometry, 'odom', self._keep(self.odom), DEEP)
        self.probe.subscribe(Imu, 'imu', self._keep(self.imu), DEEP)
        self.probe.subscribe(Clock, '/clock', lambda m: self.clock.append(stamp_ns(m.clock)),
                             BEST_EFFORT)
        self.diagnostics = []
        self.probe.subscribe(DiagnosticArray, '/diagnostics', self.diagnostics.append, DEEP)
        self.cmd_pub = node.create_publisher(Twist, 'cmd_vel', RELIABLE)
        self.push_pub = node.create_publisher(JointState, 'disturbance_torques', RELIABLE)
        self.command = None
        node.create_timer(0.02, self._send)
        self.sim = self.ctl = None
        if start:
            self.ctl = ros.start('controller', params=dict(HOLD_COMMAND,
                                                           **(controller_params or {})))
            self.sim = ros.start('simulator', params=simulator_params)
            assert self.probe.wait_for_subscriber(self.cmd_pub), self.logs()
            assert self.probe.wait_for_subscriber(self.push_pub), self.logs()
            assert not running or self.wait_until(0.5), self.logs()

    def _keep(self, store):
        def keep(msg, info):
            if info['source_timestamp'] >= self.since_ns:
                store[stamp_ns(msg.header.stamp)] = msg
        return keep

    def _send(self):
        if self.command is not None:
            twist = Twist()
            twist.linear.x, twist.angular.z = self.command
            self.cmd_pub.publish(twist)

    def logs(self):
        return '\n'.join(f'--- {p.name}:\n{p.output()}' for p in (self.sim, self.ctl) if p)

    def newest(self):
        """Return the newest stamp with both odom and imu (ns), -1 if none."""
        common = self.odom.keys() & self.imu.keys()
        return max(common) if common else -1

    def wait_until(self, seconds, timeout=60.0):
        """Spin until samples up to simulation time ``seconds`` are in."""
        return self.probe.spin_until(lambda: self.newest() >= seconds * NS, timeout)

    def run_for(self, seconds):
        """Spin for ``seconds`` of simulation time from the newest sample; return its stamp."""
        start = self.newest()
        assert self.wait_until(start / NS + seconds), self.logs()
        return start

    def call(self, service, kind, request):
        client = self.probe.node.create_client(kind, f'/twbmr_simulator/{service}')
        response = self.probe.call(client, request)
        assert response is not None, f'no answer from ~/{service}\n' + self.logs()
        return response

    def reset(self):
        before = self.newest()
        assert self.call('reset', Trigger, Trigger.Request()).success
        # The reset state: the first sample at the initial pose, after the request.
        assert self.probe.spin_until(lambda: self._reset_stamp(before) is not None, 30.0)
        return self._reset_stamp(before)

    def _reset_stamp(self, after):
        for stamp in sorted(s for s in self.odom if s > after):
            p = self.odom[stamp].pose.pose.position
            if p.x == 0.0 and p.y == 0.0 and self.odom[stamp].twist.twist.linear.x == 0.0:
                return stamp
        return None

    def window(self, start, seconds):
        """Return [(stamp, odom, imu)] of the samples in [start, start + seconds]."""
        return [(s, self.odom[s], self.imu[s]) for s in sorted(self.odom.keys() & self.imu)
                if start <= s <= start + seconds * NS]


def assert_stays_put(pair, start, seconds=5.0):
    rows = pair.window(start, seconds)
    assert len(rows) > 0.95 * seconds * NS / PERIOD_NS, (len(rows), pair.logs())
    worst_pitch = max(abs(pitch_of(imu)) for _, _, imu in rows)
    worst_distance = max(math.hypot(o.pose.pose.position.x, o.pose.pose.position.y)
                         for _, o, _ in rows)
    assert worst_pitch < 0.05 and worst_distance < 0.05, (worst_pitch, worst_distance,
                                                          pair.logs())
    return worst_pitch, worst_distance


def test_a_reset_while_driving_spinning_or_fallen_is_a_fresh_start(ros):
    pair = Pair(ros, dict(LOCKSTEP, disturbance_duration=0.3))
    figures = {}
    for case, command in (('driving', (1.0, 0.0)), ('spinning', (0.0, math.pi))):
        pair.command = command
        pair.run_for(3.0)
        speed = pair.odom[pair.newest()].twist.twist
        assert speed.linear.x > 0.5 * command[0] - 0.05, (speed, pair.logs())
        assert speed.angular.z > 0.5 * command[1] - 0.05, (speed, pair.logs())
        pair.command = None
        start = pair.reset()
        pair.run_for(5.0)
        figures[case] = assert_stays_put(pair, start)
    # A fall: a 100 N m kick for 0.3 s throws it over; the reset stands it up, balancing.
    pair.push_pub.publish(JointState(name=['left_wheel_joint', 'right_wheel_joint'],
                                     effort=[100.0, 100.0]))
    assert pair.probe.spin_until(lambda: 'fell' in pair.sim.output(), 30.0), pair.logs()
    pair.run_for(1.0)
    start = pair.reset()
    pair.run_for(5.0)
    figures['fallen'] = assert_stays_put(pair, start)
    # A command after the reset is tracked as usual.
    pair.command = (0.5, 0.5)
    start = pair.run_for(8.0)
    rows = pair.window(start + 5 * NS, 3.0)
    v = sum(o.twist.twist.linear.x for _, o, _ in rows) / len(rows)
    w = sum(o.twist.twist.angular.z for _, o, _ in rows) / len(rows)
    assert abs(v - 0.5) < 0.025 and abs(w - 0.5) < 0.025, (v, w)
    print(f'\n[reset, lockstep] worst pitch and distance after the reset: {figures}')
    assert 'starting afresh' in pair.ctl.output(), pair.logs()
    assert 'Traceback' not in pair.logs()


def test_a_reset_in_real_time_returns_to_the_initial_state_and_time_runs_on(ros):
    pair = Pair(ros, {'lockstep': False, 'real_time_factor': 1.0})
    pair.command = (1.0, 0.5)
    driven = pair.run_for(1.0)
    moved = pair.odom[pair.newest()].pose.pose.position
    assert math.hypot(moved.x, moved.y) > 0.0, pair.logs()
    pair.command = None
    start = pair.reset()
    pair.run_for(0.5)
    stamps = sorted(pair.odom)
    assert start > driven and all(b - a == PERIOD_NS for a, b in zip(stamps, stamps[1:])), \
        'time jumped at the reset'
    first = pair.odom[start]
    assert (first.twist.twist.linear.x, first.twist.twist.angular.z) == (0.0, 0.0)
    assert first.pose.pose.orientation.z == 0.0 and first.pose.pose.orientation.w == 1.0
    assert 'reset to the initial state' in pair.sim.output()
    assert pair.probe.spin_until(lambda: 'starting afresh' in pair.ctl.output(), 10.0), \
        pair.logs()


def test_pause_stops_time_step_advances_one_period_and_resume_balances(ros):
    pair = Pair(ros, dict(LOCKSTEP, **{'initial_state.pitch': 0.02}))
    pair.command = (0.3, 0.0)
    pair.run_for(2.0)
    assert pair.call('pause', SetBool, SetBool.Request(data=True)).success
    pair.probe.spin_for(0.5)
    frozen, clock = pair.newest(), pair.clock[-1]
    pair.probe.spin_for(1.5)           # longer than the controller's sensor_stall_timeout
    assert pair.newest() == frozen and pair.clock[-1] == clock, 'time went on while paused'
    for _ in range(3):
        response = pair.call('step', Trigger, Trigger.Request())
        assert response.success, response.message
        assert pair.probe.spin_until(lambda: pair.newest() == frozen + PERIOD_NS, 10.0)
        assert pair.clock[-1] == frozen + PERIOD_NS
        pair.probe.spin_for(0.2)
        assert pair.newest() == frozen + PERIOD_NS       # one period, no more
        frozen += PERIOD_NS
    assert pair.call('pause', SetBool, SetBool.Request(data=False)).success
    start = pair.run_for(3.0)
    refused = pair.call('step', Trigger, Trigger.Request())
    assert not refused.success and 'running' in refused.message
    rows = pair.window(start, 3.0)
    assert max(abs(pitch_of(imu)) for _, _, imu in rows) < 0.1
    output = pair.ctl.output()
    assert 'fallen' not in output and 'is paused' in output, output
    # Paused, the controller knows why no imu comes (a stall before, of a simulator starved
    # of the CPU on a busy machine, is reported, and rightly so).
    paused = output[output.index('is paused'):]
    assert 'runs again' in paused, output
    paused = paused[:paused.index('runs again')]
    assert 'stale' not in paused and 'no imu' not in paused, output


def test_a_tilted_start_under_load_waits_for_the_controller(ros):
    # Another process keeps one of the two cores busy, as RViz or a recorder would.
    # The simulator first: it holds the tilted initial state at t = 0 until a controller
    # answers, so the probe matches its publishers before anything moves (a probe that
    # matched late under load would miss the start), then the controller starts, loaded.
    load = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
    try:
        pair = Pair(ros, start=False)
        pair.sim = ros.start('simulator', params=dict(LOCKSTEP, **{'initial_state.pitch': 0.05}))
        assert pair.probe.wait_for_publishers(), pair.logs()
        pair.ctl = ros.start('controller')
        assert pair.wait_until(6.0), pair.logs()
    finally:
        load.kill()
        load.wait()
    rows = pair.window(0, 6.0)
    assert rows and rows[0][0] == 0, pair.logs()        # the start itself was seen
    assert len(rows) > 200 and max(abs(pitch_of(imu)) for _, _, imu in rows) < 0.1, \
        (len(rows), pair.logs())
    assert 'answered the first sample' in pair.sim.output(), pair.logs()
    assert 'fell' not in pair.sim.output(), pair.logs()
    assert 'fallen' not in pair.ctl.output() and '[ERROR]' not in pair.ctl.output(), \
        pair.logs()


def test_start_paused_then_resume(ros):
    pair = Pair(ros, dict(LOCKSTEP, start_paused=True, **{'initial_state.pitch': 0.05}),
                running=False)
    assert pair.probe.spin_until(lambda: 'answered the first sample' in pair.sim.output(),
                                 30.0), pair.logs()
    pair.probe.spin_for(1.0)
    assert pair.newest() == 0 and max(pair.odom) == 0, 'time ran while starting paused'
    assert pair.call('pause', SetBool, SetBool.Request(data=False)).success
    assert pair.wait_until(3.0), pair.logs()
    assert max(abs(pitch_of(imu)) for _, _, imu in pair.window(0, 3.0)) < 0.1


def test_a_simulator_restarted_under_a_running_controller(ros):
    pair = Pair(ros, LOCKSTEP)
    pair.command = (0.5, 0.0)
    pair.run_for(3.0)
    assert pair.sim.stop() == 0
    # What the old simulator sent may still wait in the probe's readers: drop it by when it
    # was sent, not by when the probe takes it.
    pair.since_ns = time.time_ns()
    pair.odom.clear()
    pair.imu.clear()
    # Paused until the probe hears the new simulator, so that it sees the run from t = 0.
    pair.sim = ros.start('simulator', params=dict(LOCKSTEP, start_paused=True,
                                                  **{'initial_state.pitch': 0.02}))
    pair.command = None
    assert pair.probe.spin_until(lambda: 'answered the first sample' in pair.sim.output(),
                                 30.0), pair.logs()
    assert pair.probe.wait_for_publishers(), pair.logs()
    assert pair.call('pause', SetBool, SetBool.Request(data=False)).success
    assert pair.wait_until(4.0), pair.logs()
    rows = pair.window(0, 4.0)
    assert max(abs(pitch_of(imu)) for _, _, imu in rows) < 0.1, pair.logs()
    assert max(abs(o.twist.twist.linear.x) for _, o, _ in rows) < 0.2, pair.logs()
    output = pair.ctl.output()
    assert 'went backwards' in output and 'fallen' not in output, output


def test_lockstep_runs_the_same_whatever_the_start_order(ros):
    runs = []
    for controller_first in (True, False):
        ros.domain_id = next_domain_id()      # a fresh graph for each run
        probe = ros.probe()
        odom = {}
        probe.subscribe(Odometry, 'odom', lambda m: odom.__setitem__(stamp_ns(m.header.stamp), m),
                        DEEP)
        params = {'lockstep': True, 'real_time_factor': LOCKSTEP_PACE, 'start_paused': True,
                  'initial_state.pitch': 0.05}
        order = [('controller', None), ('simulator', params)]
        if not controller_first:
            order.reverse()
        processes = [ros.start(order[0][0], params=order[0][1])]
        assert probe.wait_for_node(f'twbmr_{order[0][0]}'), processes[0].output()
        processes.append(ros.start(order[1][0], params=order[1][1]))
        sim = next(p for p in processes if p.name == 'simulator')
        # The first sample is published again until the controller answers it.
        assert probe.spin_until(lambda: 0 in odom and 'answered the first sample'
                                in sim.output(), 30.0), sim.output()
        client = probe.node.create_client(SetBool, '/twbmr_simulator/pause')
        assert probe.call(client, SetBool.Request(data=False)).success
        assert probe.spin_until(lambda: max(odom) >= 2 * NS, 60.0), sim.output()
        runs.append({s: (m.pose.pose.position.x, m.twist.twist.linear.x)
                     for s, m in odom.items() if s <= 2 * NS})
        assert 'lockstep: no wheel_torques' not in sim.output(), sim.output()
        for process in processes:
            process.kill()
    assert len(runs[0]) == len(runs[1]) == 401
    assert runs[0] == runs[1]


def test_a_time_reset_a_placement_and_a_state_reset_while_driving_do_not_throw_it(ros):
    # What a user does with ros2cli while `ros2 topic pub -r` sends 1 m/s: ResetSimulation
    # SCOPE_TIME (time back to 0, the robot driving on), SetEntityState keeping the speed,
    # ResetSimulation SCOPE_STATE (back at rest, the command still 1 m/s).  The controller
    # starts afresh from the measured state each time: the peak pitch after each call is at
    # most that of the same command from rest, measured first.
    import pytest
    try:
        from simulation_interfaces.srv import ResetSimulation, SetEntityState
    except ImportError:
        pytest.skip('simulation_interfaces is not installed')
    pair = Pair(ros, LOCKSTEP)
    seconds = 3.0

    def peak(start, end_ns=None):
        """Spin to ``seconds`` after ``start`` (ns); return the peak |pitch| from it."""
        end = start + int(seconds * NS) if end_ns is None else end_ns
        assert pair.probe.spin_until(lambda: end in pair.odom and end in pair.imu, 60.0), \
            pair.logs()
        rows = [(s, imu) for s, imu in pair.imu.items() if start <= s <= end]
        assert len(rows) > 0.95 * (end - start) / PERIOD_NS, (len(rows), pair.logs())
        return max(abs(pitch_of(imu)) for _, imu in rows)

    def speed():
        return pair.odom[pair.newest()].twist.twist.linear.x

    pair.command = (1.0, 0.0)
    from_rest = peak(pair.newest())
    assert abs(speed() - 1.0) < 0.05 and from_rest > 0.05, (speed(), from_rest)
    # SCOPE_TIME: the samples from before are dropped by when they were sent (their stamps
    # come again).
    pair.since_ns = time.time_ns()
    pair.odom.clear()
    pair.imu.clear()
    answer = pair.call('reset_simulation', ResetSimulation,
                       ResetSimulation.Request(scope=ResetSimulation.Request.SCOPE_TIME))
    assert answer.result.result == 1, answer.result
    end = int(seconds * NS)
    after_time_reset = peak(0, end)
    # The old time's last samples, sent between since_ns and the reset, are the ones after
    # the end (in order on each topic, they came before it).
    for store in (pair.odom, pair.imu):
        for stamp in [stamp for stamp in store if stamp > end]:
            del store[stamp]
    assert pair.odom[0].twist.twist.linear.x > 0.9, pair.logs()
    assert abs(speed() - 1.0) < 0.05, (speed(), pair.logs())
    # SetEntityState: placed elsewhere with its speed.
    before = pair.newest()
    request = SetEntityState.Request(entity='twbmr')
    request.state.pose.orientation.w = 1.0
    request.state.twist.linear.x = speed()
    answer = pair.call('set_entity_state', SetEntityState, request)
    assert answer.result.result == 1, answer.result
    after_placement = peak(before)
    assert abs(speed() - 1.0) < 0.05, (speed(), pair.logs())
    # SCOPE_STATE: back at rest, the command still 1 m/s: it starts as from any standstill.
    before = pair.newest()
    answer = pair.call('reset_simulation', ResetSimulation,
                       ResetSimulation.Request(scope=ResetSimulation.Request.SCOPE_STATE))
    assert answer.result.result == 1, answer.result
    # The reset state: the first sample at the initial pose, at rest, after the request.
    assert pair.probe.spin_until(lambda: pair._reset_stamp(before) is not None, 30.0), \
        pair.logs()
    start = pair._reset_stamp(before)
    after_state_reset = peak(start)
    assert abs(speed() - 1.0) < 0.05, (speed(), pair.logs())
    figures = (from_rest, after_time_reset, after_placement, after_state_reset)
    print(f'\n[driving at 1 m/s] peak pitch from rest, after a time reset, a placement, a '
          f'state reset: {figures}')
    assert after_time_reset <= from_rest and after_placement <= from_rest, figures
    assert after_state_reset <= from_rest, figures
    assert 'fallen' not in pair.ctl.output() and 'Traceback' not in pair.logs()
