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
The robot in the ROS tool chain, over real DDS: /tf, robot_description, frames, namespaces.

/tf is checked against odom; the URDF the simulator publishes is parsed with urdf_parser_py
and composed with /tf and joint_states into the pose of imu_link, which must be the imu's
orientation; several robots share one simulator, one simulation time and one /clock.
"""

import math
import os

from geometry_msgs.msg import Twist
from helpers import pitch_of, quaternion_matrix, stamp_ns
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import (BEST_EFFORT, DEEP, deterministic_run, hide_package, in_process_run,
                         LOCKSTEP_PACE, odom_values, RELIABLE)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

TFMessage = pytest.importorskip('tf2_msgs.msg').TFMessage
urdf_parser = pytest.importorskip('urdf_parser_py.urdf')
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
NS = 1_000_000_000
PACED_LOCKSTEP = {'lockstep': True, 'real_time_factor': LOCKSTEP_PACE}


def transform(xyz, rotation):
    """Return the 4x4 homogeneous transform of a translation and a rotation matrix."""
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = xyz
    return t


def rpy_matrix(rpy):
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
            @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
            @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))


def axis_angle(axis, angle):
    u = np.asarray(axis, dtype=float)
    k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def link_pose(robot, link, positions):
    """Return the pose of ``link`` in the URDF's root frame for joint ``positions``."""
    chain = robot.get_chain(robot.get_root(), link, links=False)
    pose = np.eye(4)
    for name in chain:
        joint = robot.joint_map[name]
        origin = joint.origin
        pose = pose @ transform(origin.xyz, rpy_matrix(origin.rpy))
        if joint.type in ('revolute', 'continuous'):
            pose = pose @ transform((0, 0, 0), axis_angle(joint.axis, positions[name]))
    return pose


class Recorder:
    def __init__(self, probe, prefix=''):
        self.odom, self.imu, self.joints, self.tf = {}, {}, {}, {}
        self.last_odom = None
        for kind, topic, store in ((Odometry, 'odom', self.odom), (Imu, 'imu', self.imu),
                                   (JointState, 'joint_states', self.joints)):
            probe.subscribe(kind, prefix + topic, self._keep(store), DEEP)
        probe.subscribe(TFMessage, '/tf', self._on_tf, DEEP)
        self.description = []
        probe.subscribe(String, prefix + 'robot_description', self.description.append, LATCHED)

    def _keep(self, store):
        def keep(msg):
            store[stamp_ns(msg.header.stamp)] = msg
            if store is self.odom:
                self.last_odom = msg
        return keep

    def heard(self, count):
        """Whether every stream (and /tf) brought more than ``count`` messages (cheap)."""
        return min(len(self.odom), len(self.imu), len(self.joints), len(self.tf)) > count

    def _on_tf(self, msg):
        for t in msg.transforms:
            self.tf[(t.child_frame_id, stamp_ns(t.header.stamp))] = t

    def common(self, child=None):
        """
        Return the stamps all streams carry, inside the window /tf has been heard for.

        The subscriptions match the simulator one after the other, so each stream starts at
        its own stamp; inside the window where all are heard, every sample must be in all.

        """
        stamps = self.odom.keys() & self.imu.keys() & self.joints.keys()
        tf_stamps = [s for c, s in self.tf if child is None or c == child]
        if not tf_stamps:
            return []
        low, high = min(tf_stamps), max(tf_stamps)
        return sorted(s for s in stamps if low <= s <= high)


def test_tf_equals_odom_and_urdf_plus_tf_plus_joint_states_give_the_imu(ros):
    sim = ros.start('simulator', params=PACED_LOCKSTEP)
    ros.start('controller')
    probe = ros.probe()
    rec = Recorder(probe)
    cmd = probe.node.create_publisher(Twist, 'cmd_vel', RELIABLE)
    spin = Twist()
    spin.linear.x, spin.angular.z = 0.8, 1.2
    probe.node.create_timer(0.02, lambda: cmd.publish(spin))
    assert probe.spin_until(lambda: rec.description and rec.heard(1300), 90.0), \
        sim.output()
    robot = urdf_parser.URDF.from_xml_string(rec.description[-1].data)
    links = {link.name for link in robot.links}
    assert links >= {'base_link', 'body_link', 'imu_link', 'left_wheel_link', 'right_wheel_link'}
    worst, checked = 0.0, 0
    for stamp in rec.common('base_link')[::10]:
        odom, imu, joints = rec.odom[stamp], rec.imu[stamp], rec.joints[stamp]
        tf = rec.tf[('base_link', stamp)]
        assert tf.header.frame_id == 'odom' and tf.header.stamp == odom.header.stamp
        t, p, q = tf.transform.translation, odom.pose.pose.position, odom.pose.pose.orientation
        assert (t.x, t.y, t.z) == (p.x, p.y, p.z)
        r = tf.transform.rotation
        assert (r.x, r.y, r.z, r.w) == (q.x, q.y, q.z, q.w)
        base = transform((t.x, t.y, t.z), quaternion_matrix(r))
        pose = base @ link_pose(robot, 'imu_link', dict(zip(joints.name, joints.position)))
        worst = max(worst, float(np.max(np.abs(pose[:3, :3]
                                               - quaternion_matrix(imu.orientation)))))
        checked += 1
    assert checked > 100 and worst < 1e-9, (checked, worst)
    missing = [s for s in rec.common('base_link') if ('base_link', s) not in rec.tf]
    assert not missing, missing[:5]                 # a transform for every sample
    print(f'\n[tf] {checked} instants, largest imu_link orientation error {worst:.2e}')


def test_frame_prefix_and_frame_names_in_a_namespace(ros):
    params = {'frame_prefix': 'robot1/', 'base_frame': 'chassis', 'imu_frame': 'imu',
              'odom_frame': 'world_odom', 'startup_timeout': 0.0}
    sim = ros.start('simulator', params=params,
                    extra_args=['--ros-args', '-r', '__ns:=/robot1'])
    ctl = ros.start('controller', extra_args=['--ros-args', '-r', '__ns:=/robot1'])
    probe = ros.probe()
    rec = Recorder(probe, '/robot1/')
    assert probe.spin_until(lambda: rec.description and rec.heard(450), 60.0), \
        sim.output()
    stamp = rec.common('robot1/chassis')[-1]
    odom, imu = rec.odom[stamp], rec.imu[stamp]
    assert (odom.header.frame_id, odom.child_frame_id, imu.header.frame_id) == (
        'robot1/world_odom', 'robot1/chassis', 'robot1/imu')
    assert ('robot1/chassis', stamp) in rec.tf
    assert rec.tf[('robot1/chassis', stamp)].header.frame_id == 'robot1/world_odom'
    robot = urdf_parser.URDF.from_xml_string(rec.description[-1].data)
    assert robot.get_root() == 'robot1/chassis'
    assert all(link.name.startswith('robot1/') for link in robot.links)
    # The controller works with any frame names: it balances (the probe sees it upright).
    assert max(abs(pitch_of(m)) for m in rec.imu.values()) < 0.05
    assert 'fallen' not in ctl.output()


def test_invalid_frame_and_robot_names_are_refused(ros):
    # (all at once: each process must exit at start)
    started = [(name, ros.start('simulator', params={name: value})) for name, value in [
        ('base_frame', ''), ('imu_frame', '/imu_link'), ('frame_prefix', '/robot1/'),
        ('robots', ['r1', 'r1']), ('robots', ['1st'])]]
    for name, sim in started:
        assert sim.wait_exit(30.0) not in (None, 0), sim.output()
        assert name in sim.output() and 'Traceback' not in sim.output(), sim.output()


def test_two_robots_in_one_simulation_balance_side_by_side(ros):
    params = dict(PACED_LOCKSTEP, robots=['r1', 'r2'])
    params['r2.initial_state.y'] = 1.0
    sim = ros.start('simulator', params=params)
    # (cmd_vel comes on a wall-clock timer that a busy machine may hold up: a long
    # cmd_vel_timeout keeps it in force)
    controllers = [ros.start('controller', params={'cmd_vel_timeout': 5.0},
                             extra_args=['--ros-args', '-r', f'__ns:=/{name}'])
                   for name in ('r1', 'r2')]
    probe = ros.probe()
    recs = {name: Recorder(probe, f'/{name}/') for name in ('r1', 'r2')}
    clocks = []
    clock_sub = probe.subscribe(Clock, '/clock', clocks.append, BEST_EFFORT)
    cmd = probe.node.create_publisher(Twist, '/r1/cmd_vel', RELIABLE)
    drive = Twist()
    drive.linear.x = 0.5
    probe.node.create_timer(0.02, lambda: cmd.publish(drive))

    def far_enough():
        return (all(r.heard(1500) for r in recs.values())
                and recs['r1'].last_odom.pose.pose.position.x > 1.0)

    # cmd_vel comes in wall time: the wait is for r1 to have driven 1 m, however long it took
    assert probe.spin_until(far_enough, 90.0), \
        sim.output() + ''.join(c.output() for c in controllers)
    assert clock_sub.get_publisher_count() == 1
    end = max(set(recs['r1'].common('r1/base_link')) & set(recs['r2'].common('r2/base_link')))
    r1, r2 = recs['r1'].odom[end], recs['r2'].odom[end]
    assert abs(r1.twist.twist.linear.x - 0.5) < 0.05
    assert abs(r2.pose.pose.position.x) < 0.01 and r2.pose.pose.position.y == 1.0
    for name, rec in recs.items():
        stamp = rec.common(f'{name}/base_link')[-1]
        assert rec.odom[stamp].header.frame_id == f'{name}/odom'
        assert rec.odom[stamp].child_frame_id == f'{name}/base_link'
        assert rec.imu[stamp].header.frame_id == f'{name}/imu_link'
        assert (f'{name}/base_link', stamp) in rec.tf
        assert all(link.name.startswith(f'{name}/') for link in urdf_parser.URDF
                   .from_xml_string(rec.description[-1].data).links)
        assert max(abs(pitch_of(m)) for m in rec.imu.values()) < 0.3
    for controller in controllers:
        assert 'fallen' not in controller.output()


def test_controllers_started_seconds_apart_log_no_error_while_the_simulator_waits(ros):
    """
    Waiting for the other robots' controllers is normal: no ERROR, no stall.

    The simulator waits at start-up until every robot's controller answered the first
    sample; the controllers start 1.5 s apart (longer than sensor_stall_timeout), so the
    first ones wait seconds for the last one.
    """
    names = ['r1', 'r2', 'r3']       # (the first two wait for the next ones)
    sim = ros.start('simulator', params=dict(PACED_LOCKSTEP, robots=names,
                                             startup_timeout=60.0))
    probe = ros.probe()
    answers = {name: probe.collect(JointState, f'/{name}/wheel_torques') for name in names}
    odom = {name: probe.collect(Odometry, f'/{name}/odom') for name in names}
    controllers = []
    for name in names:
        controllers.append(ros.start('controller',
                                     extra_args=['--ros-args', '-r', f'__ns:=/{name}']))
        assert probe.spin_until(lambda: answers[name], 30.0), controllers[-1].output()
        if name != names[-1]:
            probe.spin_for(1.5)         # the others wait for the next controller
    assert probe.spin_until(lambda: 'answered the first sample' in sim.output(), 30.0), \
        sim.output()
    assert probe.spin_until(lambda: all(o and stamp_ns(o[-1].header.stamp) >= NS
                                        for o in odom.values()), 30.0), sim.output()
    for controller in controllers:
        output = controller.output()
        assert '[ERROR]' not in output and '[WARN]' not in output, output
    assert '[ERROR]' not in sim.output(), sim.output()


def test_lockstep_with_two_robots_is_bit_identical(ros):
    # Over DDS and in one process (the engine and the controller core): the same, bit for
    # bit, so the two processes' run is reproducible too.
    received = deterministic_run(ros, ros.probe(), 4 * NS, robots=('r1', 'r2'))
    in_process = in_process_run(4 * NS, robots=('r1', 'r2'))
    for name in ('r1', 'r2'):
        over_dds = {s: odom_values(m) for s, m in received[name].items()}
        assert len(over_dds) == len(in_process[name]) == 801, name
        assert over_dds == in_process[name], name
    assert received['r1'][4 * NS].pose.pose.position.x > 0.3       # the script drove r1
    assert abs(received['r2'][4 * NS].pose.pose.position.x) < 0.01


def test_a_second_simulator_does_not_publish_clock(ros):
    first = ros.start('simulator', params={'startup_timeout': 0.0})
    probe = ros.probe()
    clocks = []
    subscription = probe.subscribe(Clock, '/clock', clocks.append, BEST_EFFORT)
    assert probe.spin_until(lambda: len(clocks) > 50, 30.0), first.output()
    second = ros.start('simulator', params={'startup_timeout': 1.0},
                       extra_args=['--ros-args', '-r', '__ns:=/other'])
    assert probe.spin_until(lambda: 'does not publish /clock' in second.output(), 30.0), \
        second.output()
    probe.spin_for(2.0)
    assert subscription.get_publisher_count() == 1
    stamps = [stamp_ns(m.clock) for m in clocks[-100:]]
    assert all(b > a for a, b in zip(stamps, stamps[1:])), 'two clocks interleaved'
    assert 'robots parameter' in second.output() and first.stop() == 0 and second.stop() == 0


def test_without_tf2_msgs_the_simulator_runs_without_tf(ros):
    previous = os.environ.get('PYTHONPATH', '')
    os.environ['PYTHONPATH'] = hide_package('tf2_msgs')
    try:
        sim = ros.start('simulator', params={'startup_timeout': 0.0})
    finally:
        os.environ['PYTHONPATH'] = previous
    probe = ros.probe()
    odom = probe.collect(Odometry, 'odom')
    assert probe.spin_until(lambda: len(odom) > 50, 30.0), sim.output()
    assert '/tf is off' in sim.output() and probe.node.count_publishers('/tf') == 0
    assert sim.stop() == 0 and 'Traceback' not in sim.output()
