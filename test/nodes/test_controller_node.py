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
Closed-loop tests of the installed controller over real DDS, with real processes.

The installed ``simulator`` and ``controller`` run with the installed default config files
(in lockstep so that machine load cannot change the closed loop, paced at
``LOCKSTEP_PACE`` x real time, the controller on ``use_sim_time``), a probe node publishes
cmd_vel at about 20 Hz of wall time and records odom, imu, joint_states, wheel_torques and
/diagnostics.  Every time and every performance window is measured on simulation time, i.e.
on the message stamps.  Several checks share one closed-loop run to keep the file short.
"""

import collections
import math
import os
import pathlib
import signal
import statistics
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from helpers import (pitch_of, stamp_ns, stamp_seconds, STATE_FEEDBACK_LAW, throttled_count,
                     write_module)
from nav_msgs.msg import Odometry
import pytest
from rclpy.parameter import Parameter
from rclpy.time import Time
from ros_harness import DEEP, LOCKSTEP_PACE, RELIABLE
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import SetBool

CONTROLLER = 'twbmr_controller'
CMD_PERIOD = 0.05          # s of wall time between two cmd_vel messages (20 Hz)
UPRIGHT = 0.3              # rad: |pitch| bound of every closed-loop run
TRACKING = 0.05            # relative tracking tolerance of the mean over the window
WINDOW = 3.0               # s: the tracking window is the last WINDOW s of a command
STOPPED = 0.05             # m/s: "stopped"
SAMPLE_PERIOD = 0.005      # s: the simulator's default publish period
HOLD_COMMAND = {'cmd_vel_timeout': 5.0}
"""A cmd_vel in force for 5 s: a wall-clock probe held up on a busy machine cannot age it."""


@pytest.fixture(autouse=True)
def private_logs():
    """Keep the process logs of each test in a directory of its own, not loose in /tmp."""
    previous = tempfile.tempdir
    with tempfile.TemporaryDirectory(prefix='twbmr-controller-test-') as directory:
        tempfile.tempdir = directory
        try:
            yield directory
        finally:
            tempfile.tempdir = previous


RCLPY_EXIT_NOISE = 'Exception ignored in: <function Future.__del__'
"""
rclpy 7.1 now and then prints this at interpreter exit after a signal (a half-built executor
Task garbage-collected, ``'Task' object has no attribute '_exception'``); it is not an error of
the node, which has exited 0 by then, so `has_traceback` does not count it.
"""


def has_traceback(output: str) -> bool:
    """Return whether a process printed a traceback (other than `RCLPY_EXIT_NOISE`)."""
    return output.count('Traceback') > output.count(RCLPY_EXIT_NOISE)


def node_params(node, values):
    """
    Return ``values`` keyed ``<node>:<name>``, so ``-p`` overrides the node's own yaml entry.

    A plain ``-p name:=value`` is a wildcard (``/**``) override, and rclpy lets the
    node-specific entry of controller.yaml (keyed ``twbmr_controller``) win over it.
    """
    return {f'{node}:{name}': value for name, value in values.items()}


def controller_status(diagnostics):
    """Return the newest DiagnosticStatus of the controller as (status, {key: value})."""
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name.startswith(CONTROLLER):
                return status, {kv.key: kv.value for kv in status.values}
    return None, {}


class Loop:
    """
    A simulator, a controller and a probe that drives cmd_vel and records the answers.

    In lockstep, so that the closed loop is the same however loaded the machine is; paced at
    ``pace`` x real time.  cmd_vel comes in wall time, as from a user's node, and a cmd_vel
    without a stamp goes stale once cmd_vel_timeout has passed on both clocks: the wall
    clock's share is a stall of the probe, which a busy machine may cause.  So a faster run
    keeps the command in force while it is tracked (`HOLD_COMMAND`, which a test may set
    back to check the timeout: ``hold``); stamped commands age on simulation time only, and
    a test sends them ahead of their time (``stamped``).
    """

    def __init__(self, ros, controller_params=None, simulator_params=None, stamped=False,
                 pace=LOCKSTEP_PACE, hold=True):
        self.sim = ros.start('simulator', params=node_params('twbmr_simulator', dict(
            {'lockstep': True, 'lockstep_timeout': 0.0, 'real_time_factor': pace},
            **(simulator_params or {}))))
        held = HOLD_COMMAND if hold else {}
        self.ctl = ros.start('controller', params=node_params(CONTROLLER, dict(
            held, **(controller_params or {}))))
        self.probe = ros.probe()
        node = self.probe.node
        self.odom, self.imu, self.joints, self.torques, self.diagnostics = [], [], [], [], []
        self.imu_sent, self.torque_sent = {}, {}   # stamp ns -> DDS source timestamp ns
        self.probe.subscribe(Odometry, 'odom', self.odom.append, DEEP)
        self.probe.subscribe(Imu, 'imu', self._on_imu, DEEP)
        self.probe.subscribe(JointState, 'joint_states', self.joints.append, DEEP)
        self.probe.subscribe(JointState, 'wheel_torques', self._on_torques, DEEP)
        self.probe.subscribe(DiagnosticArray, '/diagnostics', self.diagnostics.append, DEEP)
        self.stamped = stamped
        if stamped:
            # Stamp TwistStamped as a user's node would: on its clock, simulation time from
            # /clock.  (The newest odom this probe has taken may lag behind under load.)
            node.set_parameters([Parameter('use_sim_time', value=True)])
        self.cmd_pub = node.create_publisher(TwistStamped if stamped else Twist, 'cmd_vel',
                                             DEEP if stamped else RELIABLE)
        self.enable_client = node.create_client(SetBool, f'/{CONTROLLER}/enable')
        self.last_command = None     # simulation time of the last cmd_vel sent
        assert self.probe.wait_for_subscriber(self.cmd_pub, 30.0), self.logs()
        assert self.probe.spin_until(
            lambda: len(self.torques) >= 20 and self.odom
            and (not stamped or node.get_clock().now().nanoseconds > 0), 30.0), self.logs()

    def _on_imu(self, msg, info):
        self.imu.append(msg)
        self.imu_sent[stamp_ns(msg.header.stamp)] = info['source_timestamp']

    def _on_torques(self, msg, info):
        self.torques.append(msg)
        self.torque_sent.setdefault(stamp_ns(msg.header.stamp), info['source_timestamp'])

    def logs(self) -> str:
        return (f'--- simulator:\n{self.sim.output()}\n--- controller:\n{self.ctl.output()}')

    def now(self) -> float:
        """Return the simulation time of the newest odom sample (s)."""
        return stamp_seconds(self.odom[-1].header.stamp)

    def publish(self, v, w, stamp=None):
        twist = Twist()
        twist.linear.x, twist.angular.z = v, w
        if self.stamped:
            msg = TwistStamped(twist=twist)
            msg.header.stamp = self.probe.node.get_clock().now().to_msg() \
                if stamp is None else stamp
            msg.header.frame_id = 'base_link'
            self.cmd_pub.publish(msg)
        else:
            self.cmd_pub.publish(twist)

    def run(self, duration, command=None, until=None):
        """
        Spin for ``duration`` s of simulation time (or until ``until()``).

        ``command(t)`` (t: simulation time) gives the ``(v, w[, stamp])`` to publish every
        CMD_PERIOD of wall time, or None to publish nothing; ``last_command`` records the
        simulation time of the last finite one.
        """
        end = self.now() + duration
        wall_limit = time.monotonic() + 2.0 * duration + 15.0
        due = time.monotonic()
        while self.now() < end and not (until is not None and until()):
            assert time.monotonic() < wall_limit, 'simulation time stopped\n' + self.logs()
            if command is not None and time.monotonic() >= due:
                due = max(due + CMD_PERIOD, time.monotonic() - CMD_PERIOD)
                value = command(self.now())
                if value is not None:
                    self.publish(*value)
                    if all(math.isfinite(x) for x in value[:2]):
                        self.last_command = self.now()
            self.probe.spin_once(0.002)

    def enable(self, value: bool):
        response = self.probe.call(self.enable_client, SetBool.Request(data=value), 20.0)
        assert response is not None, 'no answer from ~/enable\n' + self.logs()
        return response

    def twists(self, t0, t1=math.inf):
        """Return [(t, v, w)] from odom with t0 <= t <= t1 (simulation time)."""
        rows = [(stamp_seconds(m.header.stamp), m.twist.twist.linear.x, m.twist.twist.angular.z)
                for m in self.odom]
        return [row for row in rows if t0 <= row[0] <= t1]

    def worst_pitch(self, t0, t1=math.inf) -> float:
        return max(abs(pitch_of(m)) for m in self.imu
                   if t0 <= stamp_seconds(m.header.stamp) <= t1)

    def tracking(self, t_end, v_ref, w_ref, window=WINDOW):
        """Return the mean (v, w) over [t_end - window, t_end] and their relative errors."""
        rows = self.twists(t_end - window, t_end)
        assert len(rows) > 0.9 * window / SAMPLE_PERIOD, f'{len(rows)} odom samples'
        v = statistics.fmean(r[1] for r in rows)
        w = statistics.fmean(r[2] for r in rows)
        return v, w, (v - v_ref) / v_ref if v_ref else None, (w - w_ref) / w_ref if w_ref else None

    def stop(self, sig=signal.SIGINT):
        """Stop both processes with ``sig``; check exit 0 and no traceback."""
        for process in (self.ctl, self.sim):
            assert process.stop(sig) == 0, self.logs()
        assert not has_traceback(self.sim.output() + self.ctl.output()), self.logs()


def report(name, **values):
    """Print one line of measurements (shown with pytest -s)."""
    text = ', '.join(f'{k} {v:.4g}' if isinstance(v, float) else f'{k} {v}'
                     for k, v in values.items())
    print(f'\n[{name}] {text}')


def test_tracks_cmd_vel_ignores_bad_input_stops_and_detects_a_dead_simulator(ros):
    """
    One run: 8 s of (0.5 m/s, 0.5 rad/s) then no cmd_vel for 6 s, then the simulator dies.

    Inside the 8 s, 0.3 s of NaN/inf cmd_vel must be ignored (the last good command stays in
    force, the robot keeps tracking).  The run also checks the wheel_torques stamps and the
    latency, the compute time in /diagnostics, and the controller's reaction to a simulator
    that stops (with use_sim_time its /clock stops too).
    """
    loop = Loop(ros)            # the command held (HOLD_COMMAND) while it is tracked
    t0 = loop.now()
    # Six bad commands from 4 s on, however late a busy machine lets the probe send them.
    bad_from, bad = t0 + 4.0, [(math.nan, 0.5), (0.5, math.inf), (-math.inf, math.nan)] * 2
    bad_sent = []

    def command(t):
        if t < bad_from or not bad:
            return (0.5, 0.5)
        bad_sent.append(t)
        return bad.pop(0)

    loop.run(8.0, command)
    t_end = loop.last_command
    # The default cmd_vel_timeout again, at run time: no more cmd_vel, and it stops.
    (result,) = loop.probe.set_parameters(CONTROLLER, {'cmd_vel_timeout': 0.5})
    assert result.successful, result.reason
    loop.run(6.0)
    v, w, v_err, w_err = loop.tracking(t_end, 0.5, 0.5)
    assert not bad, 'the bad commands were not all sent'
    during_bad = loop.twists(bad_sent[0], bad_sent[-1] + 0.5)
    bad_worst = max(max(abs(r[1] - 0.5), abs(r[2] - 0.5)) for r in during_bad) / 0.5
    after = loop.twists(t_end)
    moving = [r[0] for r in after if abs(r[1]) >= STOPPED]
    stop_time = (moving[-1] + SAMPLE_PERIOD - t_end) if moving else 0.0
    pitch = loop.worst_pitch(t0)
    report('cmd_vel (0.5, 0.5)', v=v, w=w, v_err_pct=100 * v_err, w_err_pct=100 * w_err,
           worst_pitch=pitch, bad_input_worst_dev_pct=100 * bad_worst, stop_time_s=stop_time)
    assert abs(v_err) < TRACKING and abs(w_err) < TRACKING
    assert pitch < UPRIGHT
    assert bad_worst < TRACKING, 'a NaN/inf cmd_vel changed the command in force'
    assert 'ignored a cmd_vel' in loop.ctl.output() and 'finite' in loop.ctl.output()
    assert stop_time < 5.0 and after[-1][0] - t_end > 5.5
    assert all(abs(r[1]) < STOPPED for r in after if r[0] >= t_end + 5.0)

    # Each answer carries the stamp of the imu sample it answers, and answers it once.
    # From the first imu the probe heard on (its subscriptions match one after the other).
    t0 = max(t0, min(loop.imu_sent) * 1e-9)
    imu_stamps = {stamp_ns(m.header.stamp) for m in loop.imu
                  if stamp_seconds(m.header.stamp) >= t0}
    # (up to the newest imu the probe has taken: its readers are not in step with each other)
    torque_stamps = [stamp_ns(m.header.stamp) for m in loop.torques
                     if t0 <= stamp_seconds(m.header.stamp)
                     and stamp_ns(m.header.stamp) <= max(loop.imu_sent)]
    assert set(torque_stamps) <= set(loop.imu_sent), 'a wheel_torques stamp is no imu stamp'
    # Once per publication: a lockstep simulator publishes an unanswered sample again.
    published = collections.Counter(stamp_ns(m.header.stamp) for m in loop.imu)
    answers = collections.Counter(torque_stamps)
    assert all(count <= published[s] for s, count in answers.items()), \
        'an imu sample answered twice'
    answered = len(imu_stamps & set(torque_stamps)) / len(imu_stamps)
    latencies = sorted(1e-6 * (loop.torque_sent[s] - loop.imu_sent[s])
                       for s in imu_stamps & set(torque_stamps))
    median = latencies[len(latencies) // 2]
    p99 = latencies[int(0.99 * (len(latencies) - 1))]
    # Not 100 %: a KEEP_LAST depth-10 queue drops samples when a process of this loaded
    # machine (or the Python probe) stalls for more than 50 ms.
    assert answered > 0.95
    assert 0.0 < median < 1e3 * SAMPLE_PERIOD

    # The compute time of the control law, from /diagnostics.
    status, values = controller_status(loop.diagnostics)
    assert status is not None, 'no /diagnostics from the controller'
    compute_mean = float(values['compute_time_mean_us'])
    report('timing', answered_pct=100 * answered, latency_median_ms=median,
           latency_p99_ms=p99, latency_max_ms=latencies[-1],
           compute_time_mean_us=compute_mean, compute_time_max_us=values['compute_time_max_us'])
    assert 0.0 < compute_mean < 1000.0

    # The simulator stops: no imu, and no /clock either.
    assert loop.sim.stop(signal.SIGINT) == 0, loop.logs()
    stopped_at = time.monotonic()
    assert loop.probe.spin_until(lambda: 'no imu' in loop.ctl.output(), 10.0), loop.logs()
    detected = time.monotonic() - stopped_at
    count = len(loop.diagnostics)

    def stale():
        status, _ = controller_status(loop.diagnostics[count:])
        return status is not None and status.level == DiagnosticStatus.ERROR \
            and 'stale' in status.message

    assert loop.probe.spin_until(stale, 5.0), 'no stale-sensor error in /diagnostics'
    report('dead simulator', detected_after_wall_s=detected,
           log=[line for line in loop.ctl.output().splitlines() if 'no imu' in line][0])
    assert loop.ctl.stop(signal.SIGTERM) == 0, loop.logs()
    assert not has_traceback(loop.sim.output() + loop.ctl.output()), loop.logs()


def test_spins_on_the_spot_at_180_deg_per_s_and_guards_its_parameters(ros):
    loop = Loop(ros)
    t0 = loop.now()
    loop.run(8.0, lambda t: (0.0, math.pi))
    t_end = loop.last_command
    v, w, _, w_err = loop.tracking(t_end, 0.0, math.pi)
    drift = max(abs(r[1]) for r in loop.twists(t_end - WINDOW, t_end))
    pitch = loop.worst_pitch(t0)
    report('spin (0, pi)', v=v, w=w, w_err_pct=100 * w_err, worst_speed=drift,
           worst_pitch=pitch)
    assert abs(w_err) < TRACKING
    assert drift < STOPPED
    assert pitch < UPRIGHT

    # Run-time parameters: read-only ones and out-of-range values are refused with a reason.
    probe = loop.probe
    (result,) = probe.set_parameters(CONTROLLER, {'q_pitch': 50.0})
    assert not result.successful and 'q_pitch' in result.reason, result.reason
    (result,) = probe.set_parameters(CONTROLLER, {'sensor_timeout': -1.0})
    assert not result.successful and 'sensor_timeout' in result.reason, result.reason
    report('parameters', sensor_timeout_refused=repr(result.reason))
    assert probe.get_parameters(CONTROLLER, ['q_pitch', 'sensor_timeout']) == \
        {'q_pitch': 100.0, 'sensor_timeout': 0.1}
    (result,) = probe.set_parameters(CONTROLLER, {'sensor_timeout': 0.2})
    assert result.successful, result.reason
    assert probe.get_parameters(CONTROLLER, ['sensor_timeout']) == {'sensor_timeout': 0.2}
    loop.stop(signal.SIGINT)


def test_drives_at_2_m_per_s_within_the_default_torque_limit(ros):
    loop = Loop(ros)
    t0 = loop.now()
    loop.run(8.0, lambda t: (2.0, 0.0))
    t_end = loop.last_command
    v, w, v_err, _ = loop.tracking(t_end, 2.0, 0.0)
    pitch = loop.worst_pitch(t0)
    effort = max(max(abs(e) for e in m.effort) for m in loop.joints)
    report('drive (2, 0)', v=v, w=w, v_err_pct=100 * v_err, worst_pitch=pitch,
           worst_effort=effort)
    assert abs(v_err) < TRACKING and abs(w) < 0.05
    assert pitch < UPRIGHT
    assert effort <= 20.0 + 1e-9
    loop.stop(signal.SIGTERM)


def test_tracks_twist_stamped_and_refuses_stamps_from_another_clock(ros):
    loop = Loop(ros, controller_params={'cmd_vel_stamped': True}, stamped=True, hold=False)
    wall_stamp = Time(nanoseconds=time.time_ns()).to_msg()   # wall time, not sim time
    t0 = loop.now()
    loop.run(0.5, lambda t: (0.3, 0.0, wall_stamp))
    assert 'ignored a cmd_vel: its stamp' in loop.ctl.output(), loop.logs()
    assert max(abs(r[1]) for r in loop.twists(t0)) < 0.01
    # Stamped on simulation time and sent ahead, as drive --stamped --lookahead sends a
    # script: each acts at its stamp, however late the probe is on a busy machine.
    start, grid = loop.now() + 0.1, 0.05       # s of simulation time: drive's 20 Hz grid
    for k in range(101):
        loop.publish(0.3, -0.4, Time(nanoseconds=int(round((start + k * grid) * 1e9))).to_msg())
    loop.last_command = start + 100 * grid
    loop.run(loop.last_command - loop.now())
    v, w, v_err, w_err = loop.tracking(loop.last_command, 0.3, -0.4)
    pitch = loop.worst_pitch(t0)
    report('TwistStamped (0.3, -0.4)', v=v, w=w, v_err_pct=100 * v_err,
           w_err_pct=100 * w_err, worst_pitch=pitch)
    assert abs(v_err) < TRACKING and abs(w_err) < TRACKING
    assert pitch < UPRIGHT
    loop.stop(signal.SIGINT)


def test_enable_disable_and_the_fall_latch(ros):
    loop = Loop(ros)
    t0 = loop.now()

    # Disabled while upright: zero torque.
    response = loop.enable(False)
    assert response.success, response.message
    t_off = loop.now()
    loop.run(0.5)
    efforts = [e for m in loop.joints if stamp_seconds(m.header.stamp) > t_off + 0.05
               for e in m.effort]
    assert efforts and all(e == 0.0 for e in efforts)

    # Enabled again: it balances, i.e. it can drive off and stays upright.
    response = loop.enable(True)
    assert response.success, response.message
    loop.run(5.0, lambda t: (0.5, 0.0))
    v, _, v_err, _ = loop.tracking(loop.last_command, 0.5, 0.0, window=2.0)
    pitch = loop.worst_pitch(t0)
    report('re-enabled', v=v, v_err_pct=100 * v_err, worst_pitch=pitch)
    assert abs(v_err) < TRACKING and pitch < UPRIGHT

    # Disabled while braking (leaning back): it falls, the simulator reports it.
    loop.run(2.0, lambda t: (0.0, 0.0), until=lambda: abs(pitch_of(loop.imu[-1])) > 0.05)
    response = loop.enable(False)
    assert response.success, response.message
    t_off = loop.now()
    loop.run(5.0, until=lambda: 'fell' in loop.sim.output())
    assert 'fell' in loop.sim.output(), loop.logs()
    loop.run(0.2)
    assert abs(pitch_of(loop.imu[-1])) > 1.5
    efforts = [e for m in loop.joints if stamp_seconds(m.header.stamp) > t_off + 0.05
               for e in m.effort]
    assert efforts and all(e == 0.0 for e in efforts)

    # Enabling is refused while it lies on the ground, with a reason.
    response = loop.enable(True)
    report('fallen', enable_true=repr(response.message))
    assert not response.success
    assert 'pitch' in response.message and 'fall_angle' in response.message
    loop.run(0.3)
    assert all(e == 0.0 for m in loop.joints[-20:] for e in m.effort)
    loop.stop(signal.SIGINT)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_sensor_timeout_on_the_node_clock(ros, sig):
    """
    With use_sim_time false, imu and odom come from the probe; when they stop, it says so.

    The watchdog's node-clock branch (the simulator keeps /clock running but the sensors
    stop): zero torque and an error naming sensor_timeout, until data returns.
    """
    ctl = ros.start('controller', params=node_params(CONTROLLER, {'use_sim_time': False}))
    probe = ros.probe()
    node = probe.node
    torques = probe.collect(JointState, 'wheel_torques')
    imu_pub = node.create_publisher(Imu, 'imu', RELIABLE)
    odom_pub = node.create_publisher(Odometry, 'odom', RELIABLE)
    assert probe.wait_for_subscriber(imu_pub, 30.0) and probe.wait_for_subscriber(odom_pub)
    sent = []

    def feed(seconds):
        """Publish an upright imu and an odom at rest every 5 ms, stamped on the wall clock."""
        due = time.monotonic()
        end = due + seconds
        while time.monotonic() < end:
            if time.monotonic() >= due:
                due += SAMPLE_PERIOD
                stamp = node.get_clock().now().to_msg()
                odom, imu = Odometry(), Imu()
                odom.header.stamp = imu.header.stamp = stamp
                imu.orientation.w = 1.0
                odom_pub.publish(odom)
                imu_pub.publish(imu)
                sent.append(stamp_ns(stamp))
            probe.spin_once(0.001)

    feed(1.0)
    probe.spin_for(0.1)
    answered = {stamp_ns(m.header.stamp) for m in torques}
    assert len(answered & set(sent)) > 0.5 * len(sent), ctl.output()
    last_sent = sent[-1]
    assert probe.spin_until(lambda: 'no imu for' in ctl.output(), 5.0), ctl.output()
    assert 'sensor_timeout' in ctl.output()
    probe.spin_for(0.1)
    zeros = [m for m in torques if stamp_ns(m.header.stamp) > last_sent]
    assert zeros and all(e == 0.0 for m in zeros for e in m.effort)
    feed(0.3)
    assert probe.spin_until(lambda: 'sensors are back' in ctl.output(), 5.0), ctl.output()
    assert ctl.stop(sig) == 0, ctl.output()
    assert not has_traceback(ctl.output()), ctl.output()


def test_a_stop_of_the_controller_itself_is_said_as_its_own_stall_not_the_simulator_s(ros):
    """
    ``kill -STOP`` of the controller for 2 s, then ``kill -CONT``, as a user would do it.

    The controller said "is the simulator running?" and "the simulator runs again": its
    watchdog, back first, took the silence for the simulator's.  It says that it was the one
    stalled, and balances on.
    """
    loop = Loop(ros)
    before = len(loop.ctl.output())
    os.kill(loop.ctl.pid, signal.SIGSTOP)
    try:
        loop.probe.spin_for(2.0)
    finally:
        os.kill(loop.ctl.pid, signal.SIGCONT)

    def stalled():
        """Return the lines since the stop that say the controller stood still 2 s or more."""
        return [line for line in loop.ctl.output()[before:].splitlines()
                if 'did not run for' in line
                and float(line.split('did not run for ')[1].split(' s')[0]) >= 2.0]

    assert loop.probe.spin_until(stalled, 10.0), loop.logs()
    t0 = loop.now()
    loop.run(0.5)
    line = stalled()[0]
    assert '[WARN]' in line and "the stall was this controller's" in line, line
    output = loop.ctl.output()[before:]
    assert 'is the simulator' not in output and 'runs again' not in output, loop.logs()
    assert loop.worst_pitch(t0) < UPRIGHT, loop.logs()
    loop.stop()


def upright_imu(stamp, pitch=0.0):
    """Return an imu sample at ``stamp`` of a robot at rest at ``pitch`` (rad)."""
    imu = Imu()
    imu.header.stamp = stamp
    imu.orientation.y, imu.orientation.w = math.sin(pitch / 2), math.cos(pitch / 2)
    imu.linear_acceleration.z = 9.81
    return imu


def test_a_flood_of_restarts_and_falls_is_throttled_with_a_count_of_what_it_suppressed(ros):
    """
    Samples of two clocks interleaved (two bags replayed at once), of a robot lying down.

    Every other sample is older than the one before: the controller starts afresh, and
    falls at once.  It logged both at every such sample (1,831 and 2,890 lines in 20 s in
    the issue); each now comes once per WARN_PERIOD with a count of what was suppressed,
    said once the flood is over, and counted in /diagnostics.
    """
    ctl = ros.start('controller')
    probe = ros.probe()
    node = probe.node
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics', RELIABLE)
    answered = set()
    probe.subscribe(JointState, 'wheel_torques',
                    lambda msg: answered.add(stamp_ns(msg.header.stamp)))
    imu_pub = node.create_publisher(Imu, 'imu', RELIABLE)
    odom_pub = node.create_publisher(Odometry, 'odom', RELIABLE)
    assert probe.wait_for_subscriber(imu_pub, 30.0) and probe.wait_for_subscriber(odom_pub)
    assert probe.wait_for_publishers(), ctl.output()
    backwards = 100
    for k in range(2 * backwards + 1):
        # Each sample once the one before is answered: none is lost on a loaded machine.
        stamp = Time(nanoseconds=node.get_clock().now().nanoseconds
                     - (10 * 10**9 if k % 2 else 0)).to_msg()
        odom = Odometry()
        odom.header.stamp = stamp
        odom_pub.publish(odom)
        imu_pub.publish(upright_imu(stamp, pitch=1.2))
        deadline = time.monotonic() + 10.0
        while stamp_ns(stamp) not in answered:
            assert time.monotonic() < deadline, ctl.output()
            probe.spin_once(0.001)

    def lines(text):
        return [line for line in ctl.output().splitlines() if text in line]

    # Every restart and every fall (the first sample's too) is counted once the flood is
    # over, in lines that say how many each stands for.
    assert probe.spin_until(
        lambda: throttled_count(lines('went backwards')) == backwards
        and throttled_count(lines('fallen: |pitch|')) == backwards + 1, 10.0), ctl.output()
    restarts, falls = lines('went backwards'), lines('fallen: |pitch|')
    # At most one line per 2 s, and one at the end: not one per sample.
    assert len(restarts) <= 10 and len(falls) <= 10, ctl.output()
    assert any('(the newest of ' in line for line in restarts), restarts
    assert all('[ERROR]' in line for line in falls) and '[INFO]' in restarts[0], falls

    def counted():
        _, values = controller_status(diagnostics)
        return int(values.get('log_lines_suppressed', -1))

    # (and more: the probe stopped, so the controller warns that no imu comes, throttled too)
    expected = 2 * backwards + 1 - sum('(the newest of ' not in line for line in restarts + falls)
    assert probe.spin_until(lambda: counted() >= expected, 5.0), (counted(), expected)
    assert ctl.stop(signal.SIGINT) == 0, ctl.output()
    assert not has_traceback(ctl.output()), ctl.output()


def output_has(process, *texts):
    """Return whether a line of ``process``'s output holds every one of ``texts``."""
    return any(all(text in line for text in texts) for line in process.output().splitlines())


INVALID_AT_START = [
    ({'r_torque': 0.0}, 'r_torque'),
    ({'fall_angle': 2.0}, 'fall_angle'),
    ({'robot.body_inertia': [1.0, 1.0, 5.0]}, 'body_inertia'),
    ({'sensor_timeout': -1.0}, 'sensor_timeout'),
    ({'max_wheel_torque': 20}, 'max_wheel_torque'),
    ({'law': 'no_such_module_xyz:law'}, "law 'no_such_module_xyz:law': cannot import"),
]
"""Controller parameters refused at start, and the text the refusal names."""


def test_invalid_parameters_at_start_exit_non_zero_naming_the_parameter(ros):
    # (all at once: each process must exit at start)
    started = [(name, ros.start('controller', params=node_params(CONTROLLER, params)))
               for params, name in INVALID_AT_START]
    for name, ctl in started:
        status = ctl.wait_exit(30.0)
        output = ctl.output()
        assert status not in (None, 0), output
        assert name in output and not has_traceback(output), output


def test_a_law_from_a_file_outside_the_package_balances_the_robot(ros, private_logs,
                                                                  monkeypatch):
    """``law:=module:attribute`` from PYTHONPATH balances and drives the robot, in lockstep."""
    # The module in this test's own directory (a tmp_path made under it would be removed
    # with it, under the feet of the tests after this one).
    folder = write_module(pathlib.Path(private_logs), 'dds_outside_law', STATE_FEEDBACK_LAW)
    monkeypatch.setenv('PYTHONPATH', os.pathsep.join(
        [folder] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    loop = Loop(ros, controller_params={'law': 'dds_outside_law:law'})
    t0 = loop.now()
    loop.run(5.0, lambda t: (0.3, 0.3))
    v, w, v_err, w_err = loop.tracking(loop.last_command, 0.3, 0.3)
    pitch = loop.worst_pitch(t0)
    report('law from a file', v=v, w=w, worst_pitch=pitch)
    assert abs(v_err) < TRACKING and abs(w_err) < TRACKING, loop.logs()
    assert pitch < UPRIGHT, loop.logs()
    assert "law 'dds_outside_law:law'" in loop.ctl.output(), loop.logs()
    loop.stop()


def test_a_law_that_loads_for_long_is_timed_apart_and_its_controller_seen_meanwhile(
        ros, private_logs, monkeypatch):
    """
    A law whose import takes long (one that imports torch: 8 to 12 s), as a user writes it.

    The start-up line said "LQR designed in 11038.4 ms": the import was in it.  The law's
    import and construction are timed apart from the design, and the controller's
    wheel_torques publisher is there while its law loads, for a simulator to see.  (The
    import here says that it began in a file, and waits for a file that the test writes
    once it saw the publisher, and 1 s after the import began.)
    """
    began, go = pathlib.Path(private_logs) / 'began', pathlib.Path(private_logs) / 'go'
    source = (f'import pathlib\nimport time\npathlib.Path({str(began)!r}).touch()\n'
              f'while not pathlib.Path({str(go)!r}).exists():\n'
              '    time.sleep(0.01)\n' + STATE_FEEDBACK_LAW)
    folder = write_module(pathlib.Path(private_logs), 'dds_slow_law', source)
    monkeypatch.setenv('PYTHONPATH', os.pathsep.join(
        [folder] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    ctl = ros.start('controller', params=node_params(CONTROLLER, {'law': 'dds_slow_law:law'}))
    probe = ros.probe()
    assert probe.spin_until(lambda: any(
        info.node_name == CONTROLLER
        for info in probe.node.get_publishers_info_by_topic('/wheel_torques')), 30.0), \
        ctl.output()
    assert probe.spin_until(began.exists, 30.0), ctl.output()
    assert 'LQR designed' not in ctl.output(), ctl.output()       # the law still loading
    probe.spin_for(1.0)
    go.touch()
    assert probe.spin_until(lambda: 'loaded (imported and constructed)' in ctl.output(),
                            30.0), ctl.output()
    output = ctl.output()
    law = output.split("law 'dds_slow_law:law' loaded (imported and constructed) in ")[1]
    lqr = output.split('LQR designed in ')[1]
    law_ms, lqr_ms = float(law.split(' ms')[0]), float(lqr.split(' ms')[0])
    report('slow law', law_ms=law_ms, lqr_ms=lqr_ms)
    assert law_ms >= 1000.0 and lqr_ms < law_ms, output
    assert ctl.stop(signal.SIGINT) == 0, ctl.output()
    assert not has_traceback(ctl.output()), ctl.output()


FAILING_ON_COMMAND = STATE_FEEDBACK_LAW + '''

class FailingOnCommand(StateFeedback):
    """Raises while the command in force is v = 0.125 m/s (a value the test sends)."""

    def __call__(self, observation):
        if float(observation[4]) == 0.125:
            raise RuntimeError('broken on purpose')
        return super().__call__(observation)


failing = FailingOnCommand()
'''
"""A law that fails while the command is (0.125, 0): the test decides when, on simulation
time, with stamped commands sent ahead."""


def test_a_failing_law_holds_zero_torque_logs_an_error_and_recovers_over_dds(ros, private_logs,
                                                                             monkeypatch):
    """
    A law that raises on some samples: one ERROR naming it, zero torque, then recovery.

    The failure is put on simulation time: stamped commands sent ahead ask for v = 0.125 m/s
    (on which the law raises) from ``start`` for 0.2 s (40 samples), then for (0, 0).  The
    controller answers those samples with zero torque, logs an error naming the law and the
    first sample, keeps running, and balances again once the law answers.
    """
    folder = write_module(pathlib.Path(private_logs), 'dds_failing_law', FAILING_ON_COMMAND)
    monkeypatch.setenv('PYTHONPATH', os.pathsep.join(
        [folder] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    # (tipped at the start: balanced exactly upright at rest, a law's torques are exactly 0)
    loop = Loop(ros, controller_params={'law': 'dds_failing_law:failing',
                                        'cmd_vel_stamped': True}, stamped=True,
                simulator_params={'initial_state.pitch': 0.05})
    t0 = loop.now()
    start, grid = round(t0 + 0.5, 2), 0.05     # s of simulation time: drive's 20 Hz grid
    for k in range(21):
        v = 0.125 if k < 4 else 0.0
        loop.publish(v, 0.0, Time(nanoseconds=int(round((start + k * grid) * 1e9))).to_msg())
    loop.run(start + 2.0 - loop.now())
    answers = {}
    for msg in loop.torques:
        answers.setdefault(stamp_ns(msg.header.stamp), tuple(msg.effort))
    stamps = sorted(t for t in answers if t >= t0 * 1e9)
    zeros = [t for t in stamps if answers[t] == (0.0, 0.0)]
    start_ns, end_ns = round(start * 1e9), round((start + 4 * grid) * 1e9)
    # Zero torque on the samples of the failing command, and only there (the probe, an
    # observer, may miss a few).
    runs = [t for i, t in enumerate(zeros) if i == 0 or t - zeros[i - 1] > 5_000_000]
    assert zeros and all(start_ns <= t < end_ns for t in zeros), (
        start, runs, len(zeros), len(stamps), loop.ctl.output()[-1500:])
    assert len(zeros) >= 35, len(zeros)
    after = [t for t in stamps if t >= end_ns]
    assert len(after) > 250 and all(answers[t] != (0.0, 0.0) for t in after), loop.logs()
    # One ERROR for the failure (not one per sample), naming the law, the sample and why;
    # once the throttle's period is over, the newest with the count of the others.
    output = loop.ctl.output()
    errors = [line for line in output.splitlines()
              if '[ERROR]' in line and 'similar line' not in line]
    assert len(errors) == 1, loop.logs()
    assert 'law dds_failing_law:failing failed at the sample of t = ' in errors[0], errors
    assert 'broken on purpose' in errors[0] and 'zero torque' in errors[0], errors
    failed_at = float(errors[0].split('t = ')[1].split(' s')[0])
    assert round(failed_at * 1e9) == start_ns, (failed_at, start)
    assert 'answers again' in output, output
    assert loop.worst_pitch(t0) < UPRIGHT, loop.logs()
    assert loop.ctl.proc.poll() is None, loop.logs()        # still running

    def failures():
        return [line for line in loop.ctl.output().splitlines() if 'failed at the sample' in line]

    assert loop.probe.spin_until(lambda: throttled_count(failures()) == 40, 10.0), failures()
    assert len(failures()) == 2 and '[ERROR]' in failures()[1], failures()
    loop.stop()
