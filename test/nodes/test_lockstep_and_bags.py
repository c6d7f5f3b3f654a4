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
Simulation time, lockstep determinism, disturbances, reset and rosbag output, over real DDS.

The simulator, the controller and the drive script run as separate processes; the probe
records what they publish.  Deterministic runs use lockstep with ``real_time_factor: 0.0``,
a controller that applies stamped commands from their stamp (``cmd_vel_stamped: true``) and
``drive --stamped --lookahead`` so that every command arrives before it is due.
"""

import math
import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from helpers import pitch_of, stamp_ns, stamp_seconds
from nav_msgs.msg import Odometry
import pytest
from ros_harness import (BEST_EFFORT, DEEP, deterministic_run, in_process_run, LOCKSTEP_PACE,
                         odom_values, RELIABLE)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header
from std_srvs.srv import SetBool, Trigger


LOCKSTEP = {'lockstep': True, 'real_time_factor': 0.0}
PACED_LOCKSTEP = {'lockstep': True, 'real_time_factor': LOCKSTEP_PACE}
"""Paced lockstep: the probe keeps up."""
HOLD_COMMAND = {'cmd_vel_timeout': 5.0}
NS = 1_000_000_000


def start_drive(ros, *args):
    return ros.start('drive', param_files=[], extra_args=list(args))


def wait_sim_time(probe, odom, seconds, timeout):
    return probe.spin_until(
        lambda: odom and stamp_seconds(odom[-1].header.stamp) >= seconds, timeout)


def test_lockstep_runs_are_bit_identical(ros):
    # The processes over DDS, and the same in one process (the engine and the controller
    # core, `_run_nodes`): bit for bit, so every lockstep run of the processes is the same.
    started = time.monotonic()
    received = deterministic_run(ros, ros.probe(), 5_500_000_000)
    wall = time.monotonic() - started
    first = {stamp: odom_values(m) for stamp, m in received.items()}
    assert min(first) == 0, 'the first sample was missed'
    second = in_process_run(5_500_000_000)
    # (the probe is an observer that lockstep does not wait for: one starved of the CPU for
    # longer than the simulator's history of 2.5 s of wall time loses samples)
    assert len(second) == 1101 and len(first) > 0.95 * len(second), (len(first), len(second))
    differences = [t for t in sorted(first) if first[t] != second[t]]
    assert not differences, f'{len(differences)} of {len(first)} samples differ, first at ' \
        f't = {differences[0] * 1e-9:.3f} s: {first[differences[0]]} vs {second[differences[0]]}'
    # The robot really drove: the script moved it forward and turned it.
    final = first[max(first)]
    assert final[0] > 0.3, final
    assert max(abs(values[5]) for values in first.values()) > 1.0
    print(f'lockstep: 5.5 s of simulation in {wall:.2f} s of wall time')


def test_lockstep_without_a_controller_runs_free(ros):
    # (it waits startup_timeout for a controller before the first step)
    sim = ros.start('simulator', params=dict(LOCKSTEP, lockstep_timeout=0.2, startup_timeout=1.0))
    probe = ros.probe()
    odom = probe.collect(Odometry, 'odom')
    assert wait_sim_time(probe, odom, 3.0, 30.0), sim.output()
    assert 'no controller' in sim.output()
    assert sim.stop() == 0


def test_bag_of_a_closed_loop_run(ros, tmp_path):
    rosbags = pytest.importorskip('rosbags.highlevel')
    from rosbags.typesys import get_typestore, Stores
    # In lockstep (at real time, no faster), so that a busy machine cannot make the
    # controller skip samples: every count below is then a count of the recorder's.
    sim = ros.start('simulator', params={'lockstep': True, 'real_time_factor': 1.0})
    ctl = ros.start('controller')
    probe = ros.probe()
    odom = probe.collect(Odometry, 'odom')
    assert probe.wait_for_node('twbmr_controller'), ctl.output()
    assert probe.spin_until(lambda: bool(odom), 30.0), sim.output()
    bag = os.path.join(tmp_path, 'bag')
    record = ros.start('record', param_files=[], extra_args=['--output', bag])

    def recording(topic):
        return any(info.node_name == 'twbmr_record'
                   for info in probe.node.get_subscriptions_info_by_topic(topic))

    assert probe.spin_until(lambda: all(recording(t) for t in (
        '/clock', '/odom', '/imu', '/joint_states', '/wheel_torques')), 30.0), record.output()
    # (the recorder must hear the whole script: the drive starts once both listen)
    drive = start_drive(ros, '--step', '3.0', '0.5', '0.5', '--quiet', '--subscribers', '2')
    assert drive.wait_exit(60.0) == 0, '\n'.join(
        (drive.output(), record.output(), sim.output(3000), ctl.output(3000)))
    assert record.stop() == 0, record.output()
    expected = {'/clock': 'rosgraph_msgs/msg/Clock', '/odom': 'nav_msgs/msg/Odometry',
                '/imu': 'sensor_msgs/msg/Imu', '/joint_states': 'sensor_msgs/msg/JointState',
                '/wheel_torques': 'sensor_msgs/msg/JointState',
                '/cmd_vel': 'geometry_msgs/msg/Twist',
                '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}
    stamps = {topic: [] for topic in expected}
    received = {topic: [] for topic in expected}
    with rosbags.AnyReader([tmp_path / 'bag'],
                           default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for topic, msgtype in expected.items():
            assert types.get(topic) == msgtype, (topic, types)
        for connection, bag_time, raw in reader.messages():
            if connection.topic not in expected:
                continue
            msg = reader.deserialize(raw, connection.msgtype)
            stamp = msg.clock if connection.topic == '/clock' else getattr(
                getattr(msg, 'header', None), 'stamp', None)
            if stamp is not None:
                stamps[connection.topic].append(stamp.sec * 10**9 + stamp.nanosec)
            received[connection.topic].append(bag_time)
    for topic, rate in (('/odom', 200.0), ('/imu', 200.0), ('/joint_states', 200.0),
                        ('/wheel_torques', 200.0), ('/clock', 200.0)):
        # (a lockstep simulator publishes a sample again while its answer is late, 0.25 s of
        # wall time on a busy machine, and the controller answers it again: a repeat is the
        # stamp before it again)
        published = stamps[topic]
        assert len(published) > 10, (topic, record.output()[:600])
        assert all(b >= a for a, b in zip(published, published[1:])), \
            f'{topic} stamps not increasing'
        series = sorted(set(published))
        span = (series[-1] - series[0]) * 1e-9
        assert span > 2.5, (topic, span)
        # The controller answers the newest sample and lets a backlog go when it is stalled
        # (depth-10 queues, 50 ms): its answers are allowed 5 %, the simulator's topics 2 %.
        allowed = 0.05 if topic == '/wheel_torques' else 0.02
        assert abs(len(series) - (rate * span + 1)) <= allowed * rate * span, \
            (topic, len(series), span)
        if topic != '/wheel_torques':
            assert all(s % 5_000_000 == 0 for s in series), f'{topic} off the 5 ms grid'
    # Sensor stamps are the simulation time they describe: the bag's receive times (the
    # recorder's clock follows /clock, as ros2 bag record --use-sim-time) are not earlier.
    for topic in ('/odom', '/imu'):
        lags = sorted((r - s) * 1e-9 for s, r in zip(stamps[topic], received[topic]))
        # (/clock is best effort: a burst of it lost while the recorder was held up lets the
        # recorder's clock lag behind for that long, so 1 % of the samples may come early)
        assert lags[len(lags) // 100] >= -0.0251 and lags[len(lags) // 2] < 0.05, \
            (topic, lags[:5], lags[len(lags) // 100])
    # The controller answers samples: its stamps are imu stamps (it also sends zero torques
    # stamped "now" while its sensors are stale, which may happen while things start).
    imu = set(stamps['/imu'])
    torques = [t for t in stamps['/wheel_torques'] if min(imu) <= t <= max(imu)]
    assert len(imu.intersection(torques)) > 0.95 * len(torques)
    clock = stamps['/clock']
    assert clock[0] <= stamps['/odom'][0] and clock[-1] >= stamps['/odom'][-1] - 5_000_000
    assert len(received['/cmd_vel']) > 40


def test_impulse_while_spinning_reset_and_controller_restart(ros):
    # The probe sends cmd_vel on a wall-clock timer; simulation time can run ahead of it,
    # so a long cmd_vel_timeout keeps the spin command in force (timeouts are tested
    # elsewhere).
    ctl = ros.start('controller', params=HOLD_COMMAND)
    probe = ros.probe()
    cmd_pub = probe.node.create_publisher(Twist, 'cmd_vel', 10)
    # Discovery can take seconds here: the command must reach the controller from the start.
    assert probe.wait_for_subscriber(cmd_pub), ctl.output()
    sim = ros.start('simulator', params=dict(PACED_LOCKSTEP, torque_timeout=0.2))
    imu = probe.collect(Imu, 'imu')
    odom = probe.collect(Odometry, 'odom')
    push_pub = probe.node.create_publisher(JointState, 'disturbance_torques', 10)
    spin = Twist()
    spin.angular.z = math.pi
    probe.node.create_timer(0.02, lambda: cmd_pub.publish(spin))
    assert probe.wait_for_subscriber(push_pub), sim.output()
    assert wait_sim_time(probe, odom, 5.0, 60.0), sim.output() + ctl.output()
    assert abs(odom[-1].twist.twist.angular.z - math.pi) < 0.05 * math.pi
    # The paper's impulse: 10 N m on both wheels (held disturbance_duration = 10 ms).
    push_pub.publish(JointState(name=['left_wheel_joint', 'right_wheel_joint'],
                                effort=[10.0, 10.0]))
    pushed_at = stamp_seconds(odom[-1].header.stamp)
    assert wait_sim_time(probe, odom, pushed_at + 4.0, 60.0)
    after = [(stamp_seconds(m.header.stamp), pitch_of(m)) for m in imu
             if stamp_seconds(m.header.stamp) > pushed_at]
    peak = max(abs(p) for _, p in after)
    assert peak > 1e-3, 'the impulse did nothing'
    assert peak < 0.3 and all(abs(p) < 0.01 for t, p in after if t > pushed_at + 3.0)
    assert abs(odom[-1].twist.twist.angular.z - math.pi) < 0.05 * math.pi

    # Kill the controller mid-run (SIGTERM): the simulator goes on (lockstep falls back to
    # free running), the robot falls once the torques time out; restart, reset, balance.
    assert ctl.stop(signal.SIGTERM) == 0
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    push_pub.publish(JointState(name=['left_wheel_joint', 'right_wheel_joint'],
                                effort=[40.0, 40.0]))
    last = stamp_seconds(odom[-1].header.stamp)
    assert wait_sim_time(probe, odom, last + 3.0, 60.0), 'the simulator stopped'
    assert probe.spin_until(lambda: cmd_pub.get_subscription_count() == 0, 30.0)
    ctl = ros.start('controller', params=HOLD_COMMAND)
    answers = probe.collect(JointState, 'wheel_torques')
    assert probe.wait_for_node('twbmr_controller'), ctl.output()
    # The new controller must hear cmd_vel before the robot is stood up (discovery is slow).
    assert probe.wait_for_subscriber(cmd_pub), ctl.output()
    # Read by stamps from the reset on (the probe's newest sample may lag behind the
    # simulation): the reset event says from which simulation time the reset state holds.
    resets = probe.collect(Header, 'sim_reset', RELIABLE)
    reset = probe.node.create_client(Trigger, '/twbmr_simulator/reset')
    assert probe.call(reset, Trigger.Request()).success
    assert probe.spin_until(lambda: resets, 30.0), sim.output()
    reset_ns = stamp_ns(resets[-1].stamp)
    # Once the controller answered a sample of the reset state it started afresh there
    # (latch open, motors on): enabling it again changes nothing, and is accepted.
    assert probe.spin_until(lambda: any(stamp_ns(m.header.stamp) >= reset_ns
                                        for m in answers), 30.0), ctl.output()
    enable = probe.node.create_client(SetBool, '/twbmr_controller/enable')
    response = probe.call(enable, SetBool.Request(data=True))
    assert response is not None and response.success, response
    end_ns = reset_ns + 6 * NS
    assert wait_sim_time(probe, odom, end_ns * 1e-9, 60.0)
    by_stamp = {stamp_ns(m.header.stamp): m for m in odom}
    recent = [pitch_of(m) for m in imu if end_ns - 2 * NS <= stamp_ns(m.header.stamp) <= end_ns]
    seen = {stamp_ns(m.header.stamp) for m in imu}
    missing = [t for t in range(end_ns - 2 * NS, end_ns + 1, NS // 200) if t not in seen]
    # imu is sensor data (best effort): on a loaded machine the probe may miss a run of
    # samples (33 of 400 seen at a load of 10 on 2 cores); half of the last 2 s is plenty to
    # see that the robot balances.
    assert len(recent) > 0.5 * 400 and max(abs(p) for p in recent) < 0.3, (
        len(recent), missing[:3], missing[-3:], len(missing), sim.output()[-3000:])
    assert abs(by_stamp[end_ns].twist.twist.angular.z - math.pi) < 0.05 * math.pi, \
        (by_stamp[end_ns].twist.twist.angular.z, ctl.output())
    assert any(v.key == 'fallen' for d in diagnostics for st in d.status for v in st.values)
    assert 'fell' in sim.output() and 'reset to the initial state' in sim.output()
    assert sim.stop() == 0 and 'Traceback' not in sim.output()


def simulator_counters(diagnostics) -> dict:
    """Return the newest overruns and resyncs of the simulator's /diagnostics."""
    for array in reversed(diagnostics):
        for status in array.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'resyncs' in values:
                return {key: int(values[key]) for key in ('overruns', 'resyncs')}
    return None


def test_real_time_factor_five(ros):
    # The pacing is judged on when the simulator published each /clock (its DDS source
    # timestamp), not on when this probe got it.  `lateness` is that wall time minus the
    # time the schedule of real_time_factor 5 gives the stamp, up to a constant.  Its lower
    # envelope (the samples on time) is flat at 5x; it falls if the simulator runs ahead, and
    # rises only if it falls behind for a whole stretch, which it must then report
    # (overruns or resyncs in /diagnostics): a loaded machine may slow it, never speed it up.
    sim = ros.start('simulator', params={'real_time_factor': 5.0, 'startup_timeout': 0.0})
    probe = ros.probe()
    clock, diagnostics = [], []
    probe.subscribe(Clock, '/clock', lambda msg, info: clock.append(
        (info['source_timestamp'], stamp_ns(msg.clock))), BEST_EFFORT)
    probe.subscribe(DiagnosticArray, '/diagnostics', lambda msg, info: diagnostics.append(
        (info['source_timestamp'], msg)), DEEP)
    assert probe.spin_until(lambda: len(clock) > 10 and diagnostics, 30.0), sim.output()
    first_wall, first = diagnostics[-1][0], simulator_counters([diagnostics[-1][1]])
    assert probe.spin_until(lambda: diagnostics[-1][0] - first_wall > 3 * NS, 20.0)
    last_wall, last = diagnostics[-1][0], simulator_counters([diagnostics[-1][1]])
    window = [(wall, stamp) for wall, stamp in clock if first_wall <= wall <= last_wall]
    assert len(window) > 30, len(window)
    lateness = [(wall - stamp / 5.0) / NS for wall, stamp in window]
    third = len(lateness) // 3
    drift = min(lateness[-third:]) - min(lateness[:third])      # s over about 3 s
    assert drift > -0.005, ('ran ahead of 5x', drift)
    behind = last['overruns'] > first['overruns'] or last['resyncs'] > first['resyncs']
    assert drift < 0.005 or behind, ('fell behind 5x without saying so', drift, first, last)
    factor = (window[-1][1] - window[0][1]) / (window[-1][0] - window[0][0])
    assert factor < 5.25 and (factor > 4.75 or behind), (factor, first, last)
    assert sim.stop() == 0
