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
The installed simulator over real DDS, with real processes and no mocks.

Every check compares what the simulator publishes with an independent computation done here:
finite differences of its own published trajectory (frames, sign conventions, the IMU), or
the core's RK4 step looped by the test from the same initial state (the motion, to 1e-9).
Several simulators often run at once in one domain under different namespaces
(``-r __ns:=/name``) to keep the file short in wall time.
"""

import functools
import math
import os
import signal
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from helpers import quaternion_matrix, rot_y, rot_z, stamp_ns, throttled_count
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_harness import BEST_EFFORT, DEEP, next_domain_id, Probe, RELIABLE, RosProcess
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from twbmr_ros.core.physics.model import Dynamics, State
from twbmr_ros.core.physics.robot import RobotParams

NODE = 'twbmr_simulator'
LEFT, RIGHT = 'left_wheel_joint', 'right_wheel_joint'
SENSORS = ('odom', 'imu', 'joint_states')
TYPES = {'odom': Odometry, 'imu': Imu, 'joint_states': JointState}
NS = 1_000_000_000
PERIOD_NS = 5_000_000            # default publish period: 1 / 200 Hz
ROBOT = RobotParams()
G = ROBOT.gravity
INITIAL = State(x_c=1.0, y_c=-2.0, pitch=0.05, yaw=0.3, velocity=0.4, pitch_rate=0.1,
                yaw_rate=1.0)
MOVING = {'initial_state.x': INITIAL.x_c, 'initial_state.y': INITIAL.y_c,
          'initial_state.yaw': INITIAL.yaw, 'initial_state.pitch': INITIAL.pitch,
          'initial_state.velocity': INITIAL.velocity,
          'initial_state.pitch_rate': INITIAL.pitch_rate,
          'initial_state.yaw_rate': INITIAL.yaw_rate}
TIGHT = 1e-9                     # agreement with the core's integration
EXACT = 1e-12                    # agreement of quantities computed from the same state
_FILES = tempfile.TemporaryDirectory(prefix='twbmr-simulator-test-')


# ---- helpers ------------------------------------------------------------------------------
def _yaml(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_yaml(v) for v in value) + ']'
    return repr(value) if isinstance(value, float) else str(value)


def override_file(params):
    """
    Write ``params`` to a parameter file whose entry (``/**/*``) applies to every node.

    Given after robot.yaml and simulator.yaml it overrides both.  ``-p name:=value`` would
    not do: it is a wildcard (``/**``) override, and rclpy lets the node-specific entry of
    simulator.yaml (keyed ``twbmr_simulator``) win over wildcard values.
    """
    handle, path = tempfile.mkstemp(suffix='.yaml', dir=_FILES.name)
    with os.fdopen(handle, 'w') as out:
        out.write('/**/*:\n  ros__parameters:\n')
        for name, value in params.items():
            out.write(f'    {name}: {_yaml(value)}\n')
    return path


def start_simulator(ros, params=None, namespace='', domain=None, cli=None):
    """
    Start the installed simulator as a user would.

    ``params`` go in an override file (see `override_file`), ``cli`` as ``-p name:=value``
    (which works for the ``robot.*`` parameters: robot.yaml's entry is a wildcard too); the
    node runs in ``namespace`` and in ``domain`` if given, else in the test's domain.
    """
    extra = ('--ros-args', '-r', f'__ns:=/{namespace}') if namespace else ()
    # No controller in these tests: start at once rather than wait for one.
    params = dict({'startup_timeout': 0.0}, **(params or {}))
    files = ['robot.yaml', 'simulator.yaml', override_file(params)]
    if domain is None:
        return ros.start('simulator', params=cli, param_files=files, extra_args=extra)
    process = RosProcess('simulator', domain, params=cli, param_files=files, extra_args=extra)
    ros.processes.append(process)
    return process


def probe_in_new_domain(ros):
    """Return (domain id, probe) of a second domain for this test, cleaned up by the fixture."""
    domain = next_domain_id()
    probe = Probe(domain, 'probe2')
    ros.probes.append(probe)
    return domain, probe


def spin_all(probes, predicate, timeout=20.0):
    """Spin several probes (domains) in turn until ``predicate()``; False on timeout."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        for probe in probes:
            probe.spin_once(0.002)
    return bool(predicate())


class Recorder:
    """
    Every odom, imu and joint_states message of one simulator, with its publication time.

    ``wall``: the DDS source timestamps (s of wall time), when the simulator published each
    message: a probe stalled on a loaded machine does not change them.
    """

    def __init__(self, probe, namespace='', topics=SENSORS):
        self.messages = {topic: [] for topic in topics}
        self.wall = {topic: [] for topic in topics}
        prefix = f'/{namespace}/' if namespace else ''
        for topic in topics:
            probe.subscribe(TYPES[topic], prefix + topic, functools.partial(self._on, topic),
                            DEEP)

    def _on(self, topic, msg, info):
        self.messages[topic].append(msg)
        self.wall[topic].append(info['source_timestamp'] * 1e-9)

    def count(self, topic):
        """Return how many messages arrived on ``topic``."""
        return len(self.messages[topic])

    def last_ns(self, topic):
        """Return the stamp (ns) of the newest message on ``topic`` (-1 if none)."""
        msgs = self.messages[topic]
        return stamp_ns(msgs[-1].header.stamp) if msgs else -1

    def stamps(self, topic):
        """Return the header stamps in ns of the messages on ``topic``, as received."""
        return [stamp_ns(m.header.stamp) for m in self.messages[topic]]

    def by_stamp(self, topic):
        """Return the messages of ``topic`` by stamp (ns)."""
        return {stamp_ns(m.header.stamp): m for m in self.messages[topic]}

    def samples(self):
        """Return {stamp: (odom, imu)} for the instants received on both topics."""
        odom, imu = self.by_stamp('odom'), self.by_stamp('imu')
        return {t: (odom[t], imu[t]) for t in sorted(set(odom) & set(imu))}


def pitch_yaw(q):
    """Return (pitch, yaw) of a quaternion of the form Rz(yaw) Ry(pitch)."""
    r = quaternion_matrix(q)
    return math.atan2(-r[2][0], r[2][2]), math.atan2(-r[0][1], r[1][1])


def odom_yaw(odom):
    """Return the yaw of an Odometry's orientation."""
    q = odom.pose.pose.orientation
    return 2.0 * math.atan2(q.z, q.w)


def angle_error(a, b):
    """Return a - b wrapped to [-pi, pi]."""
    return math.remainder(a - b, 2.0 * math.pi)


def reference(dynamics, initial, steps, dt, torques=lambda n: (0.0, 0.0)):
    """
    Return the states at physics steps 0..steps of the test's own loop of core RK4 steps.

    ``torques(n)`` is applied over step n -> n + 1.  Once |pitch| reaches pi/2 the body
    lies on the ground: pitch held at +-pi/2, every rate zero, the pose kept.
    """
    states, state, fallen = [initial], initial, False
    for n in range(steps):
        if not fallen:
            state = dynamics.step(state, torques(n), dt)
            if abs(state.pitch) >= 0.5 * math.pi:
                fallen = True
                state = state._replace(pitch=math.copysign(0.5 * math.pi, state.pitch),
                                       velocity=0.0, pitch_rate=0.0, yaw_rate=0.0)
        states.append(state)
    return states


def sample_error(odom, imu, ref):
    """Return the largest difference between a published sample and a reference state."""
    pitch, yaw = pitch_yaw(imu.orientation)
    pose, twist = odom.pose.pose.position, odom.twist.twist
    return max(abs(pose.x - ref.x_c), abs(pose.y - ref.y_c),
               abs(angle_error(odom_yaw(odom), ref.yaw)), abs(angle_error(yaw, ref.yaw)),
               abs(pitch - ref.pitch), abs(twist.linear.x - ref.velocity),
               abs(imu.angular_velocity.y - ref.pitch_rate),
               abs(twist.angular.z - ref.yaw_rate))


def joint_command(efforts, names=(LEFT, RIGHT)):
    """Return a wheel_torques message."""
    msg = JointState()
    msg.name = list(names)
    msg.effort = [float(e) for e in efforts]
    return msg


def drive(probe, joints, publisher, msg, expected, timeout=10.0, period=0.02):
    """
    Publish ``msg`` every ``period`` s until joint_states reports ``expected`` efforts.

    Returns the first joint_states message received with those efforts.
    """
    seen = len(joints)
    end = time.monotonic() + timeout
    next_send = None
    while time.monotonic() < end:
        if next_send is None or (period and time.monotonic() >= next_send):
            publisher.publish(msg)
            next_send = time.monotonic() + period
        probe.spin_once(0.005)
        while seen < len(joints):
            if list(joints[seen].effort[:2]) == list(expected):
                return joints[seen]
            seen += 1
    raise AssertionError(f'joint_states never reported effort {expected}; last '
                         f'{list(joints[-1].effort[:2]) if joints else None}')


def all_finite(*msgs):
    """Return True if every number of these odom/imu/joint_states messages is finite."""
    values = []
    for msg in msgs:
        if isinstance(msg, Odometry):
            p, q, t = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
            values += [p.x, p.y, p.z, q.x, q.y, q.z, q.w, t.linear.x, t.angular.z]
        elif isinstance(msg, Imu):
            q, w, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
            values += [q.x, q.y, q.z, q.w, w.x, w.y, w.z, a.x, a.y, a.z]
        else:
            values += list(msg.position) + list(msg.velocity) + list(msg.effort[:2])
    return all(math.isfinite(v) for v in values)


def start_paced(probe, node, recorders, rtf=1.0):
    """
    Wait for the first sample of each recorder, then set ``real_time_factor`` of the nodes.

    Simulators that must be seen from their first instants start with a real_time_factor of
    0.01: discovery sometimes takes a few seconds (a missed initial announcement).
    """
    assert probe.spin_until(lambda: all(r.count(t) > 0 for r in recorders for t in r.messages),
                            30.0)
    for name in ([node] if isinstance(node, str) else node):
        results = probe.set_parameters(name, {'real_time_factor': rtf})
        assert results and results[0].successful, (name, results)


def assert_clean_stop(process, sig=signal.SIGINT):
    """Stop a process with ``sig``; it must exit 0 without a traceback."""
    status = process.stop(sig)
    out = process.output()
    assert status == 0, f'exit status {status} after {sig!r}:\n{out}'
    assert 'Traceback' not in out, out


# ---- 1. messages, frames, conventions ------------------------------------------------------
def test_messages_frames_and_conventions(ros):
    probe = ros.probe()
    moving = Recorder(probe)
    rest = Recorder(probe, 'rest')
    clocks, clock_sent, odom_sent = [], {}, {}    # stamp -> DDS source timestamp

    def on_clock(msg, info):
        clocks.append(stamp_ns(msg.clock))
        clock_sent[clocks[-1]] = info['source_timestamp']

    probe.subscribe(Clock, '/clock', on_clock, BEST_EFFORT)
    probe.subscribe(Odometry, 'odom', lambda m, info: odom_sent.setdefault(
        stamp_ns(m.header.stamp), info['source_timestamp']), DEEP)
    sim = start_simulator(ros, dict(MOVING, real_time_factor=0.01))
    start_simulator(ros, {'publish_clock': False}, 'rest')
    start_paced(probe, NODE, [moving])
    assert probe.spin_until(lambda: min(moving.last_ns(t) for t in SENSORS) >= 600_000_000
                            and rest.count('joint_states') >= 5, 20.0), sim.output()

    # Stamps: simulation time from 0 on the publish grid, no gaps, one stamp per instant.
    for topic in SENSORS:
        stamps = moving.stamps(topic)
        assert stamps[0] <= 200_000_000, (topic, stamps[0])   # simulation time from 0
        assert all(s % PERIOD_NS == 0 for s in stamps), topic
        assert all(b - a == PERIOD_NS for a, b in zip(stamps, stamps[1:])), topic
    first = max(moving.stamps(t)[0] for t in SENSORS)
    last = min(moving.stamps(t)[-1] for t in SENSORS)
    common = [s for s in moving.stamps('odom') if first <= s <= last]
    for topic in ('imu', 'joint_states'):
        assert [s for s in moving.stamps(topic) if first <= s <= last] == common, topic
    assert len(common) >= 40
    instants = set(common)

    odom, imu, joints = (moving.by_stamp(t) for t in SENSORS)
    h = PERIOD_NS / NS
    half_d, r, l_ = 0.5 * ROBOT.wheel_distance, ROBOT.wheel_radius, ROBOT.pendulum_length
    fd_errors = {'x_c': 0.0, 'y_c': 0.0, 'yaw': 0.0, 'pitch': 0.0, 'x': 0.0, 'accel': 0.0}

    def com(t):
        pitch, yaw = pitch_yaw(imu[t].orientation)
        p = odom[t].pose.pose.position
        return (p.x + l_ * math.sin(pitch) * math.cos(yaw),
                p.y + l_ * math.sin(pitch) * math.sin(yaw), r + l_ * math.cos(pitch))

    for t in common:
        o, i, j = odom[t], imu[t], joints[t]
        # odom: frames, planar pose, yaw-only orientation, twist in base_link
        assert (o.header.frame_id, o.child_frame_id) == ('odom', 'base_link')
        q = o.pose.pose.orientation
        assert o.pose.pose.position.z == 0.0 and q.x == 0.0 and q.y == 0.0
        assert abs(q.z * q.z + q.w * q.w - 1.0) < EXACT
        tw = o.twist.twist
        assert (tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y) == (0.0, 0.0, 0.0, 0.0)
        v, w, yaw = tw.linear.x, tw.angular.z, odom_yaw(o)
        assert any(o.pose.covariance) and all(o.pose.covariance[k * 7] > 0 for k in range(6))
        assert any(o.twist.covariance) and all(o.twist.covariance[k * 7] > 0 for k in range(6))
        # imu: frame, orientation Rz(psi) Ry(theta) with psi the odom yaw, body rates eq. (8)
        assert i.header.frame_id == 'imu_link'
        pitch, imu_yaw = pitch_yaw(i.orientation)
        expected = rot_z(yaw) @ rot_y(pitch)
        got = quaternion_matrix(i.orientation)
        assert max(abs(got[a][b] - expected[a][b]) for a in range(3) for b in range(3)) < EXACT
        assert abs(i.angular_velocity.x + w * math.sin(pitch)) < EXACT
        assert abs(i.angular_velocity.z - w * math.cos(pitch)) < EXACT
        for cov in (i.orientation_covariance, i.angular_velocity_covariance,
                    i.linear_acceleration_covariance):
            assert all(cov[k * 4] > 0 for k in range(3)), list(cov)
        # joint_states: names, wheel rates and angles of eq. (6), no torque commanded
        assert list(j.name) == [LEFT, RIGHT, 'body_pitch_joint']
        assert abs(j.position[2] - pitch) < EXACT and j.velocity[2] == i.angular_velocity.y
        assert j.effort[2] == -(j.effort[0] + j.effort[1])
        assert abs(j.velocity[0] - (v - half_d * w) / r) < EXACT
        assert abs(j.velocity[1] - (v + half_d * w) / r) < EXACT
        assert abs((j.position[1] - j.position[0]) * r / (2 * half_d) - yaw) < EXACT
        assert list(j.effort[:2]) == [0.0, 0.0]
        # Rates against central differences of the published trajectory.
        if t - PERIOD_NS not in instants or t + PERIOD_NS not in instants or abs(pitch) > 1.2:
            continue
        before, after = t - PERIOD_NS, t + PERIOD_NS
        pa, pb = odom[after].pose.pose.position, odom[before].pose.pose.position
        fd = {'x_c': ((pa.x - pb.x) / (2 * h), v * math.cos(yaw)),
              'y_c': ((pa.y - pb.y) / (2 * h), v * math.sin(yaw)),
              'yaw': (angle_error(odom_yaw(odom[after]), odom_yaw(odom[before])) / (2 * h), w),
              'pitch': ((pitch_yaw(imu[after].orientation)[0]
                         - pitch_yaw(imu[before].orientation)[0]) / (2 * h),
                        i.angular_velocity.y),
              'x': ((sum(joints[after].position[:2]) - sum(joints[before].position[:2])) * r
                    / 2 / (2 * h), v)}
        for key, (numeric, published) in fd.items():
            fd_errors[key] = max(fd_errors[key], abs(numeric - published))
        # Accelerometer: specific force at the centre of mass, R^T (a - g), g = (0, 0, -g).
        acc = [(a - 2 * b + c) / (h * h) for a, b, c in zip(com(after), com(t), com(before))]
        f = (acc[0], acc[1], acc[2] + G)
        body = [sum(expected[row][col] * f[row] for row in range(3)) for col in range(3)]
        a = i.linear_acceleration
        fd_errors['accel'] = max(fd_errors['accel'], max(
            abs(a.x - body[0]), abs(a.y - body[1]), abs(a.z - body[2])))
    for key, tol in (('x_c', 1e-3), ('y_c', 1e-3), ('yaw', 1e-3), ('pitch', 5e-3),
                     ('x', 1e-3), ('accel', 5e-3)):
        assert fd_errors[key] < tol, fd_errors
    # Positive pitch is a forward lean: from +0.05 rad with no torque the body falls forward.
    pitches = [pitch_yaw(imu[t].orientation)[0] for t in common]
    assert pitches[-1] > pitches[0] > 0.0

    # At rest, upright: the accelerometer reads (0, 0, +g) (REP 145), all else zero.
    for msg in rest.messages['imu']:
        a, q = msg.linear_acceleration, msg.orientation
        assert abs(a.x) < EXACT and abs(a.y) < EXACT and abs(a.z - G) < EXACT
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
        w = msg.angular_velocity
        assert (w.x, w.y, w.z) == (0.0, 0.0, 0.0)
    for msg in rest.messages['joint_states']:
        assert list(msg.position[:2]) == [0.0, 0.0] and list(msg.velocity[:2]) == [0.0, 0.0]

    # /clock (best effort): simulation time on the same grid, increasing, never behind: the
    # /clock of an instant is published before its samples (by the DDS source timestamps;
    # a /clock message lost on the way says nothing), except the first sample's: that one
    # is published at start-up, and /clock only after the wait for the controllers (a
    # probe that matches early enough sees it).
    assert len(clocks) >= 0.8 * (clocks[-1] - clocks[0]) / PERIOD_NS, len(clocks)
    assert all(b > a for a, b in zip(clocks, clocks[1:]))
    assert all(c % PERIOD_NS == 0 for c in clocks)
    assert clocks[0] <= 200_000_000
    both = sorted(s for s in clock_sent.keys() & odom_sent.keys() if s > 0)
    assert len(both) > 0.5 * len(odom_sent), (len(both), len(odom_sent))
    behind = [stamp for stamp in both if clock_sent[stamp] > odom_sent[stamp]]
    assert not behind, behind[:5]
    assert_clean_stop(sim)


# ---- 2. zero-torque motion against the core ------------------------------------------------
def test_zero_torque_motion_matches_core_integration(ros):
    cases = {   # namespace: (extra parameters, model, physics rate)
        'exact': ({}, 'exact', 1000.0),
        'coarse': ({'physics_rate': 500.0, 'publish_rate': 100.0, 'clock_rate': 100.0},
                   'exact', 500.0),
        'variant': ({'model': 'inertia_neglected'}, 'inertia_neglected', 1000.0),
    }
    probe = ros.probe()
    recorders = {name: Recorder(probe, name) for name in cases}
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics')
    sims = {name: start_simulator(ros, dict(MOVING, real_time_factor=0.01, publish_clock=False,
                                            **extra), name)
            for name, (extra, _, _) in cases.items()}
    start_paced(probe, [f'{name}/{NODE}' for name in cases], recorders.values())
    assert probe.spin_until(
        lambda: all(rec.last_ns('imu') >= NS and rec.last_ns('odom') >= NS
                    for rec in recorders.values()), 20.0), sims['exact'].output()
    assert probe.spin_until(lambda: all('fell' in s.output() for s in sims.values()), 5.0)

    refs = {}
    for name, (_, model, rate) in cases.items():
        samples = recorders[name].samples()
        # (to the newest stamp of any topic: joint_states may have come a sample further)
        steps = max(round(t * rate / NS)
                    for t in list(samples) + recorders[name].stamps('joint_states'))
        ref = reference(Dynamics(ROBOT, model), INITIAL, steps, 1.0 / rate)
        refs[name] = ref
        errors = [sample_error(o, i, ref[round(t * rate / NS)]) for t, (o, i) in
                  samples.items()]
        assert max(errors) < TIGHT, (name, max(errors))
        upright = [t for t, (o, i) in samples.items() if abs(pitch_yaw(i.orientation)[0]) < 1.5]
        lying = [(o, i) for o, i in samples.values()
                 if abs(abs(pitch_yaw(i.orientation)[0]) - 0.5 * math.pi) < EXACT]
        assert len(upright) >= 10 and len(lying) >= 10, (name, len(upright), len(lying))
        for o, i in lying:   # on the ground: pose kept, every rate zero, gravity along -x_B
            assert o.twist.twist.linear.x == 0.0 and o.twist.twist.angular.z == 0.0
            w, a = i.angular_velocity, i.linear_acceleration
            assert (w.x, w.y, w.z) == (0.0, 0.0, 0.0)
            side = math.copysign(1.0, pitch_yaw(i.orientation)[0])
            assert abs(a.x + side * G) < EXACT and abs(a.y) < EXACT and abs(a.z) < EXACT
        assert 'the robot fell' in sims[name].output()
        if name == 'exact':   # wheel angles of eq. (6) from the integrated x and yaw
            half_d, r = 0.5 * ROBOT.wheel_distance, ROBOT.wheel_radius
            for t, j in recorders[name].by_stamp('joint_states').items():
                s = ref[round(t * rate / NS)]
                assert abs(j.position[0] - (s.x - half_d * s.yaw) / r) < TIGHT
                assert abs(j.position[1] - (s.x + half_d * s.yaw) / r) < TIGHT
    # The comparison can fail: the wrong step size or the wrong model is far off.
    exact = refs['exact']
    for name, tol in (('coarse', 1e-5), ('variant', 1e-3)):
        assert max(sample_error(o, i, exact[round(t * 1000 / NS)]) for t, (o, i) in
                   recorders[name].samples().items() if round(t * 1000 / NS) < len(exact)) > tol

    # /diagnostics tells upright from lying.
    assert probe.spin_until(lambda: any(
        kv.key == 'fallen' and kv.value == 'true'
        for msg in diagnostics for status in msg.status for kv in status.values), 5.0)
    levels = {status.level for msg in diagnostics for status in msg.status}
    assert {DiagnosticStatus.OK, DiagnosticStatus.ERROR} <= levels, levels

    # ~/reset: back to the initial state, while simulation time goes on.
    rec = recorders['exact']
    before = rec.last_ns('imu')
    client = probe.node.create_client(Trigger, '/exact/twbmr_simulator/reset')
    response = probe.call(client, Trigger.Request(), 10.0)
    assert response is not None and response.success
    count = rec.count('imu')

    def after_reset():
        return [(t, s) for t, s in rec.samples().items()
                if t > before and abs(pitch_yaw(s[1].orientation)[0]) < 1.0]
    assert probe.spin_until(lambda: len(after_reset()) >= 20, 10.0)
    assert rec.count('imu') > count
    fresh = after_reset()
    t0, (o0, i0) = fresh[0]
    assert t0 > before
    matches = [j for j in range(6) if sample_error(o0, i0, refs['exact'][j]) < TIGHT]
    assert len(matches) == 1, [sample_error(o0, i0, refs['exact'][j]) for j in range(6)]
    for t, (o, i) in fresh:
        step = matches[0] + round((t - t0) * 1000 / NS)
        assert sample_error(o, i, refs['exact'][step]) < TIGHT
    for sim in sims.values():
        assert 'Traceback' not in sim.output()


# ---- 3. torque commands ---------------------------------------------------------------------
def test_torque_commands_clipping_names_and_timeout(ros):
    probe = ros.probe()
    rec = Recorder(probe)
    joints = rec.messages['joint_states']
    pub = probe.node.create_publisher(JointState, 'wheel_torques', RELIABLE)
    sim = start_simulator(ros, {'max_wheel_torque': 5.0, 'torque_timeout': 0.3})
    assert probe.wait_for_subscriber(pub) and probe.spin_until(lambda: len(joints) > 0)
    assert list(joints[-1].effort[:2]) == [0.0, 0.0]

    def state_after(msg, delay_ns):
        t = stamp_ns(msg.header.stamp) + delay_ns
        assert probe.spin_until(lambda: rec.last_ns('odom') >= t and rec.last_ns('imu') >= t)
        return rec.by_stamp('odom')[t], rec.by_stamp('imu')[t]

    # Sign conventions: equal positive torques drive forward and pitch the body back
    # (reaction on the body, eq. 19); T_R > T_L turns counter-clockwise.
    m = drive(probe, joints, pub, joint_command((2.0, 2.0)), [2.0, 2.0])
    odom, imu = state_after(m, 10 * PERIOD_NS)
    assert odom.twist.twist.linear.x > 0.0
    assert pitch_yaw(imu.orientation)[0] < 0.0 and imu.angular_velocity.y < 0.0
    assert odom.twist.twist.angular.z == 0.0
    m = drive(probe, joints, pub, joint_command((-1.0, 1.0)), [-1.0, 1.0])
    odom, _ = state_after(m, 10 * PERIOD_NS)
    assert odom.twist.twist.angular.z > 0.0
    # Empty names: [left, right]; names in another order are matched by name.
    drive(probe, joints, pub, joint_command((0.5, 1.5), names=()), [0.5, 1.5])
    drive(probe, joints, pub, joint_command((3.0, -1.0), names=(RIGHT, LEFT)), [-1.0, 3.0])
    # Clipping to +-max_wheel_torque, each wheel on its own.
    drive(probe, joints, pub, joint_command((100.0, -100.0)), [5.0, -5.0])
    drive(probe, joints, pub, joint_command((-7.0, 4.5)), [-5.0, 4.5])

    # Timeout: one last, distinctive command, then silence.
    last = drive(probe, joints, pub, joint_command((0.25, 0.75)), [0.25, 0.75], period=0.0)
    arrival = stamp_ns(last.header.stamp)
    start = joints.index(last)
    assert probe.spin_until(lambda: any(list(j.effort[:2]) == [0.0, 0.0]
                                        for j in joints[start:]),
                            10.0)
    zero = next(j for j in joints[start:] if list(j.effort[:2]) == [0.0, 0.0])
    held = joints[start:joints.index(zero)]
    assert all(list(j.effort[:2]) == [0.25, 0.75] for j in held)
    elapsed = (stamp_ns(zero.header.stamp) - arrival) / NS
    assert abs(elapsed - 0.3) <= 2 * PERIOD_NS / NS, elapsed
    assert all(list(j.effort[:2]) == [0.0, 0.0] for j in joints[joints.index(zero):])
    assert_clean_stop(sim)


# ---- 4. bad input -----------------------------------------------------------------------------
BAD_COMMANDS = [
    ((LEFT, RIGHT), (math.nan, 0.3), 'effort of left_wheel_joint is nan'),
    ((), (0.3, math.inf), 'effort of right_wheel_joint is inf'),
    ((LEFT, RIGHT), (0.3, -math.inf), 'effort of right_wheel_joint is -inf'),
    ((), (0.3, 0.3, 0.3), 'when name is empty, got 3'),
    ((), (), 'when name is empty, got 0'),
    ((LEFT, 'foo_joint'), (0.3, 0.3), "unknown joint name(s) ['foo_joint']"),
    ((LEFT,), (0.3,), "missing joint(s) ['right_wheel_joint']"),
    ((LEFT, RIGHT), (0.3,), 'name has 2 entries but effort has 1'),
    ((LEFT, LEFT), (0.3, 0.3), 'duplicate joint names'),
]


def test_bad_commands_are_dropped_with_a_warning(ros):
    probe = ros.probe()
    rec = Recorder(probe)
    joints = rec.messages['joint_states']
    pub = probe.node.create_publisher(JointState, 'wheel_torques', RELIABLE)
    disturb = probe.node.create_publisher(JointState, 'disturbance_torques', RELIABLE)
    sim = start_simulator(ros, {'torque_timeout': 100.0})
    assert probe.wait_for_subscriber(pub) and probe.wait_for_subscriber(disturb)
    good = [0.1, 0.2]
    drive(probe, joints, pub, joint_command(good), good)

    def check_unchanged():
        start = {topic: rec.count(topic) for topic in SENSORS}
        assert probe.spin_until(lambda: all(rec.count(t) >= start[t] + 3 for t in SENSORS))
        assert all(list(j.effort[:2]) == good for j in joints[start['joint_states']:])
        assert all_finite(*(m for t in SENSORS for m in rec.messages[t][start[t]:]))

    for names, efforts, text in BAD_COMMANDS:
        pub.publish(joint_command(efforts, names))
        assert probe.spin_until(lambda: text in sim.output(), 5.0), (text, sim.output())
        line = next(ln for ln in sim.output().splitlines() if text in ln)
        assert 'WARN' in line and 'dropped a wheel_torques message' in line, line
        check_unchanged()
    disturb.publish(joint_command((math.nan, 1.0)))
    assert probe.spin_until(lambda: 'dropped a disturbance_torques message' in sim.output(),
                            5.0), sim.output()
    check_unchanged()
    assert sim.proc.poll() is None
    drive(probe, joints, pub, joint_command((0.4, 0.5)), [0.4, 0.5])
    assert_clean_stop(sim)


def test_a_burst_of_resets_and_falls_is_throttled_with_a_count_of_what_it_suppressed(ros):
    """
    A client resets a robot that falls at once, 20 times in a row, each once the last is done.

    Each reset and each fall was a line of its own; a repeated line now comes once per
    WARN_PERIOD, the next one (or one once the burst is over) with how many were
    suppressed, which /diagnostics counts too.
    """
    probe = ros.probe()
    resets = probe.collect(Header, 'sim_reset', RELIABLE)
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics', RELIABLE)
    sim = start_simulator(ros, {'initial_state.pitch': 1.5, 'real_time_factor': 0.0})
    client = probe.node.create_client(Trigger, f'/{NODE}/reset')
    assert probe.wait_for_publishers(), sim.output()
    assert probe.spin_until(lambda: 'fell at' in sim.output(), 10.0), sim.output()
    bursts = 20
    for k in range(bursts):
        response = probe.call(client, Trigger.Request(), 10.0)
        assert response is not None and response.success, sim.output()
        assert probe.spin_until(lambda: len(resets) > k, 10.0), sim.output()

    def lines(text):
        return [line for line in sim.output().splitlines() if text in line]

    assert probe.spin_until(
        lambda: throttled_count(lines('reset to the initial state')) == bursts, 10.0), \
        sim.output()
    said = lines('reset to the initial state')
    assert len(said) <= bursts // 2 and any('(the newest of ' in line for line in said), said
    # The falls (one before the burst, one after each reset that the next one did not come
    # before) are throttled alike.
    assert probe.spin_until(lambda: '(the newest of ' in ''.join(lines('fell at')), 10.0), \
        sim.output()
    falls = lines('fell at')
    assert 1 < throttled_count(falls) <= bursts + 1 and len(falls) <= bursts // 2, falls
    suppressed = throttled_count(said + falls) - sum('(the newest of ' not in line
                                                     for line in said + falls)

    def counted():
        for array in reversed(diagnostics):
            for status in array.status:
                values = {kv.key: kv.value for kv in status.values}
                if 'log_lines_suppressed' in values:
                    return int(values['log_lines_suppressed'])
        return -1

    assert probe.spin_until(lambda: counted() >= suppressed, 5.0), (counted(), suppressed)
    assert_clean_stop(sim)


# ---- 5. parameters --------------------------------------------------------------------------
INVALID_AT_START = [
    ({'robot.wheel_radius': -0.2}, ['robot.wheel_radius', '> 0']),
    ({'robot.body_inertia': [1.0, 1.0, 5.0]}, ['robot.body_inertia', 'triangle']),
    ({'robot.body_inertia': [1.2, 1.4]}, ['robot.body_inertia']),
    ({'publish_rate': 300.0}, ['publish_rate', 'physics_rate']),
    ({'clock_rate': 3000.0}, ['clock_rate']),
    ({'physics_rate': 0.0}, ['physics_rate']),
    ({'initial_state.pitch': 2.0}, ['initial_state.pitch']),
    ({'robot.body_mass': 41}, ['robot.body_mass']),
    ({'robot.gravity': '.nan'}, ['robot.gravity', 'finite']),
    ({'model': 'bogus'}, ['model', 'bogus']),
    ({'max_wheel_torque': 0.0}, ['max_wheel_torque']),
    ({'torque_timeout': -0.5}, ['torque_timeout']),
    ({'real_time_factor': -1.0}, ['real_time_factor']),
    ({'publish_clock': 1}, ['publish_clock']),
    ({'terrain.friction': 0.0}, ['terrain.friction', '> 0']),
    ({'terrain.friction': '.nan'}, ['terrain.friction', 'NaN']),
    ({'terrain.friction': 0.3, 'terrain.kinetic_friction': 0.5},
     ['terrain.kinetic_friction', 'must not exceed terrain.friction']),
]


def test_invalid_parameters_at_start_exit_non_zero(ros):
    procs = []
    for params, texts in INVALID_AT_START:
        robot = {k: v for k, v in params.items() if k.startswith('robot.')}
        others = {k: v for k, v in params.items() if k not in robot}
        procs.append((start_simulator(ros, others, cli=robot), texts))
    for proc, texts in procs:
        status = proc.wait_exit(30.0)
        out = proc.output()
        assert status not in (0, None), (proc.command, status, out)
        assert all(text in out for text in texts), (texts, out)
        assert 'Traceback' not in out, out


def test_parameters_at_run_time(ros):
    probe = ros.probe()
    rec = Recorder(probe)
    joints = rec.messages['joint_states']
    pub = probe.node.create_publisher(JointState, 'wheel_torques', RELIABLE)
    sim = start_simulator(ros)
    assert probe.wait_for_node(NODE) and probe.wait_for_subscriber(pub)

    def set_one(name, value):
        results = probe.set_parameters(NODE, {name: value})
        assert results is not None and len(results) == 1
        return results[0]

    result = set_one('robot.wheel_radius', -1.0)
    assert not result.successful and 'robot.wheel_radius' in result.reason, result.reason
    result = set_one('robot.body_inertia', [1.0, 1.0, 5.0])
    assert not result.successful and 'robot.body_inertia' in result.reason, result.reason
    result = set_one('physics_rate', 500.0)
    assert not result.successful and 'physics_rate' in result.reason, result.reason
    result = set_one('max_wheel_torque', 3)        # an int where a double is expected
    assert not result.successful
    result = set_one('terrain.friction', -0.5)
    assert not result.successful and 'terrain.friction' in result.reason, result.reason
    assert set_one('terrain.kinetic_friction', 0.4).successful     # mu = .inf: no slip
    result = set_one('terrain.friction', 0.3)                       # below the mu_k in force
    assert not result.successful and 'must not exceed' in result.reason, result.reason
    assert set_one('terrain.friction', 0.8).successful              # its wheels may slip
    assert probe.get_parameters(NODE, ['terrain.friction']) == {'terrain.friction': 0.8}
    assert set_one('terrain.friction', math.inf).successful         # and never again
    assert probe.get_parameters(NODE, ['terrain.friction', 'terrain.kinetic_friction']) == {
        'terrain.friction': math.inf, 'terrain.kinetic_friction': 0.4}
    values = probe.get_parameters(NODE, ['robot.wheel_radius', 'physics_rate',
                                         'max_wheel_torque'])
    assert values == {'robot.wheel_radius': 0.2, 'physics_rate': 1000.0,
                      'max_wheel_torque': 20.0}
    # Accepted changes take effect: gravity in the accelerometer, the torque limit.
    assert probe.spin_until(lambda: rec.count('imu') > 0)
    assert rec.messages['imu'][-1].linear_acceleration.z == G
    assert set_one('robot.gravity', 5.0).successful
    count = rec.count('imu')
    assert probe.spin_until(
        lambda: rec.messages['imu'][-1].linear_acceleration.z == 5.0 and rec.count('imu')
        > count)
    assert set_one('max_wheel_torque', 3.0).successful
    drive(probe, joints, pub, joint_command((10.0, -10.0)), [3.0, -3.0])
    assert probe.get_parameters(NODE, ['max_wheel_torque']) == {'max_wheel_torque': 3.0}
    assert 'Traceback' not in sim.output()


# ---- 6. signals -------------------------------------------------------------------------------
def test_sigint_and_sigterm_exit_cleanly(ros):
    probe = ros.probe()
    recs = {name: Recorder(probe, name, ('odom',)) for name in ('a', 'b')}
    sims = {name: start_simulator(ros, namespace=name) for name in recs}
    assert probe.spin_until(lambda: all(r.count('odom') >= 5 for r in recs.values()))
    assert_clean_stop(sims['a'], signal.SIGINT)
    assert_clean_stop(sims['b'], signal.SIGTERM)


# ---- 7. real_time_factor ---------------------------------------------------------------------
def test_free_running_is_much_faster_than_wall_time(ros):
    probe = ros.probe()
    received = []
    probe.subscribe(
        Clock, '/clock', lambda m: received.append((time.monotonic(), stamp_ns(m.clock))),
        QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    sim = start_simulator(ros, {'real_time_factor': 0.0})
    assert probe.spin_until(lambda: received, 20.0)
    assert probe.spin_until(lambda: received[-1][0] - received[0][0] >= 1.5, 10.0)
    (w0, s0), (w1, s1) = received[0], received[-1]
    speed = (s1 - s0) / NS / (w1 - w0)
    assert speed > 5.0, speed
    assert_clean_stop(sim)


def test_real_time_factor_one_follows_the_wall_clock(ros):
    probe = ros.probe()
    sent = []           # (DDS source timestamp [ns, wall clock], stamp [ns, simulation])
    probe.subscribe(
        Odometry, 'odom', lambda msg, info: sent.append((info['source_timestamp'],
                                                         stamp_ns(msg.header.stamp))), DEEP)
    sim = start_simulator(ros, {'real_time_factor': 1.0})
    assert probe.spin_until(lambda: sent and sent[-1][0] - sent[0][0] >= 3 * NS, 30.0)
    # When the simulator published each sample (its source timestamp), not when this probe
    # got it: the probe may stall on a loaded machine, the pacing is the simulator's.
    w0, s0 = sent[0]
    drift = [abs((w - w0) - (s - s0)) / NS for w, s in sent]
    # The 60 s drift figure is the benchmark command's (realtime_drift).
    assert sorted(drift)[int(0.9 * len(drift))] < 0.05, sorted(drift)[-10:]
    assert drift[-1] < 0.05, drift[-1]
    assert_clean_stop(sim)


# ---- 8. each parameter matters ------------------------------------------------------------
def test_rates_gravity_and_publish_clock(ros):
    probe = ros.probe()
    rec = Recorder(probe, topics=('odom', 'imu'))
    clocks = []
    probe.subscribe(Clock, '/clock', lambda m: clocks.append(
        stamp_ns(m.clock)), BEST_EFFORT)
    start_simulator(ros, {'publish_rate': 100.0, 'clock_rate': 50.0, 'robot.gravity': 3.7})
    domain, probe2 = probe_in_new_domain(ros)
    rec2 = Recorder(probe2, topics=('odom',))
    clocks2 = []
    probe2.subscribe(Clock, '/clock', lambda m: clocks2.append(m), BEST_EFFORT)
    quiet = start_simulator(ros, {'publish_clock': False}, domain=domain)
    assert spin_all([probe, probe2], lambda: rec.count('imu') >= 60 and len(clocks) >= 30
                    and rec2.count('odom') >= 120, 20.0), quiet.output()
    for topic in ('odom', 'imu'):
        stamps = rec.stamps(topic)
        assert all(b - a == 10_000_000 for a, b in zip(stamps, stamps[1:])), topic
        assert all(s % 10_000_000 == 0 for s in stamps)
    for msg in rec.messages['imu']:
        a = msg.linear_acceleration
        assert abs(a.z - 3.7) < EXACT and abs(a.x) < EXACT and abs(a.y) < EXACT
    gaps = [b - a for a, b in zip(clocks, clocks[1:])]
    assert all(c % 20_000_000 == 0 for c in clocks) and all(g > 0 for g in gaps)
    assert all(g % 20_000_000 == 0 for g in gaps) and gaps.count(20_000_000) > 0.8 * len(gaps)
    stamps2 = rec2.stamps('odom')
    assert all(b - a == PERIOD_NS for a, b in zip(stamps2, stamps2[1:]))
    assert clocks2 == []


def test_lockstep_waits_for_the_answer_to_each_sample(ros):
    probe = ros.probe()
    rec = Recorder(probe)
    pub = probe.node.create_publisher(JointState, 'wheel_torques', RELIABLE)
    answers = {}         # sample index k -> torques answered
    state = {'answering': False, 'zeros': 20}

    def torque(k):
        return (0.3 * math.sin(0.1 * k), 0.2 * math.cos(0.07 * k))

    def answer(msg):
        k = stamp_ns(msg.header.stamp) // PERIOD_NS
        if state['zeros'] > 0:
            state['zeros'] -= 1
            value = (0.0, 0.0)
        else:
            value = torque(k)
        answers[k] = value
        reply = joint_command(value)
        reply.header.stamp = msg.header.stamp
        pub.publish(reply)

    def on_imu(msg):
        if state['answering']:
            answer(msg)

    probe.subscribe(Imu, 'imu', on_imu, DEEP)
    sim = start_simulator(ros, {'lockstep': True, 'lockstep_timeout': 0.2})
    assert probe.wait_for_subscriber(pub)
    # Silent publisher: each sample waits lockstep_timeout of wall time, then goes on.
    assert probe.spin_until(lambda: rec.count('imu') >= 1, 20.0)
    assert probe.spin_until(lambda: 'lockstep: no wheel_torques answering' in sim.output(), 5.0)
    start = rec.count('imu')
    assert probe.spin_until(lambda: rec.count('imu') >= start + 4, 5.0)
    wall = rec.wall['imu'][start:start + 4]
    gaps = [b - a for a, b in zip(wall, wall[1:])]
    assert all(0.15 < g < 0.35 for g in gaps), gaps
    # Answering: the answer to sample k is applied from the next physics step on.
    results = probe.set_parameters(NODE, {'lockstep_timeout': 5.0})
    assert results and results[0].successful
    state['answering'] = True
    answer(rec.messages['imu'][-1])
    assert probe.spin_until(lambda: len([k for k, v in answers.items() if v != (0.0, 0.0)])
                            >= 120, 20.0)
    state['answering'] = False
    assert probe.spin_until(lambda: rec.last_ns('joint_states') >= rec.last_ns('imu'), 5.0)
    first = min(k for k, v in answers.items() if v != (0.0, 0.0))

    def applied(n):      # torque over physics step n -> n + 1 (5 steps per sample)
        k = (n - 1) // 5
        return answers[k] if k >= first else (0.0, 0.0)

    samples = {t: s for t, s in rec.samples().items() if first < t // PERIOD_NS}
    last = max(samples) // PERIOD_NS
    last = min(last, max(answers))
    ref = reference(Dynamics(ROBOT), State(), 5 * last, 0.001, applied)
    joints = rec.by_stamp('joint_states')
    checked = 0
    for t, (o, i) in samples.items():
        k = t // PERIOD_NS
        if k > last:
            continue
        assert sample_error(o, i, ref[5 * k]) < TIGHT, k
        assert tuple(joints[t].effort[:2]) == answers[k - 1], k
        checked += 1
    assert checked >= 100
    assert max(abs(o.twist.twist.linear.x) for o, _ in samples.values()) > 1e-3
    assert 'Traceback' not in sim.output()


def test_disturbance_duration(ros):
    probe = ros.probe()
    durations = {'short': 0.01, 'hold': 0.0}
    recs = {name: Recorder(probe, name) for name in durations}
    pubs = {name: probe.node.create_publisher(JointState, f'/{name}/disturbance_torques',
                                              RELIABLE) for name in durations}
    sims = {name: start_simulator(ros, {'disturbance_duration': d, 'publish_clock': False},
                                  name) for name, d in durations.items()}
    assert probe.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values())
                            and all(r.count('imu') > 0 for r in recs.values()), 20.0)
    kick = (3.0, 1.0)
    for pub in pubs.values():
        pub.publish(joint_command(kick))

    def moved(rec):
        return [t for t, (o, _) in rec.samples().items() if o.twist.twist.linear.x != 0.0]
    assert probe.spin_until(lambda: all(moved(r) and r.last_ns('imu') >= moved(r)[0] + 0.3 * NS
                                        and r.last_ns('odom') >= moved(r)[0] + 0.3 * NS
                                        for r in recs.values()), 10.0)
    dynamics = Dynamics(ROBOT)
    for name, duration in durations.items():
        rec = recs[name]
        samples = rec.samples()
        onset = moved(rec)[0]
        k = onset // PERIOD_NS
        assert all(sample_error(o, i, State()) == 0.0 for t, (o, i) in samples.items()
                   if t < onset)
        steps = max(samples) // 1_000_000
        matching = []
        for s in range(5 * k - 5, 5 * k):    # the step at which the message was latched
            def torques(n, s=s):
                on = n >= s and (duration == 0.0 or n - s < round(duration * 1000))
                return kick if on else (0.0, 0.0)
            ref = reference(dynamics, State(), steps, 0.001, torques)
            worst = max(sample_error(o, i, ref[t // 1_000_000]) for t, (o, i) in
                        samples.items())
            if worst < TIGHT:
                matching.append(s)
        assert len(matching) == 1, (name, matching)
        assert all(list(j.effort[:2]) == [0.0, 0.0] for j in rec.messages['joint_states'])
        assert 'Traceback' not in sims[name].output()


# ---- 10. what is not applied, or waits, is said (issue 28) ---------------------------------
def own_clock_command(node, efforts):
    """Return a wheel_torques stamped as a plain node stamps it: ``get_clock().now()``."""
    msg = joint_command(efforts)
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


def newest_status(diagnostics, name):
    """Return the newest DiagnosticStatus named ``name`` received (None if none)."""
    found = [status for msg in diagnostics for status in msg.status if status.name == name]
    return found[-1] if found else None


def test_a_plain_node_stamping_with_its_own_clock_is_applied_or_refused_and_said(ros):
    # The user's first controller: a plain rclpy node (use_sim_time false) stamping its
    # commands with get_clock().now().  Free running they drive the robot; in lockstep they
    # answer no sample: refused, said once naming use_sim_time, and /diagnostics warns.
    probe = ros.probe()
    joints = probe.collect(JointState, 'joint_states')
    lockstep_joints = probe.collect(JointState, '/lock/joint_states')
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics', RELIABLE)
    pubs = [probe.node.create_publisher(JointState, topic, RELIABLE)
            for topic in ('wheel_torques', '/lock/wheel_torques')]
    free = start_simulator(ros, {'torque_timeout': 100.0})
    locked = start_simulator(ros, {'lockstep': True, 'publish_clock': False}, 'lock')
    assert all(probe.wait_for_subscriber(pub) for pub in pubs)

    def applied():
        for pub in pubs:
            pub.publish(own_clock_command(probe.node, (0.4, -0.2)))
        return any(list(j.effort[:2]) == [0.4, -0.2] for j in joints)

    assert probe.spin_until(applied, 20.0), free.output()
    line = [ln for ln in free.output().splitlines() if 'ahead of the simulation time' in ln]
    assert len(line) == 1 and 'INFO' in line[0] and 'applied as it arrives' in line[0], line
    assert probe.spin_until(lambda: 'refused' in locked.output(), 10.0), locked.output()
    refused = [ln for ln in locked.output().splitlines() if 'ahead of the simulation' in ln]
    assert len(refused) == 1 and 'WARN' in refused[0] and 'use_sim_time' in refused[0]

    def warned():
        for pub in pubs:
            pub.publish(own_clock_command(probe.node, (0.4, -0.2)))
        status = newest_status(diagnostics, f'lock/{NODE}: simulation')
        # (a status of the start-up's wait, published before the first command came, is
        # WARN too: wait for one that has counted the commands)
        return status is not None and status.level == DiagnosticStatus.WARN and int(
            {kv.key: kv.value for kv in status.values}['torques_ahead']) > 1

    assert probe.spin_until(warned, 20.0), locked.output()
    status = newest_status(diagnostics, f'lock/{NODE}: simulation')
    assert 'waiting' in status.message and 'for its controller' in status.message
    values = {kv.key: kv.value for kv in status.values}
    assert int(values['torques_ahead']) > 1 and 'lockstep: waited' in locked.output()
    # (it ran free until the probe's publisher matched; from then on it waits)
    assert probe.spin_until(lambda: newest_status(diagnostics, f'lock/{NODE}: simulation')
                            is not status, 5.0)
    later = newest_status(diagnostics, f'lock/{NODE}: simulation')
    assert {kv.key: kv.value for kv in later.values}['simulation_time'] == \
        values['simulation_time'] and later.level == DiagnosticStatus.WARN
    assert all(list(j.effort[:2]) == [0.0, 0.0] for j in lockstep_joints)
    assert_clean_stop(free)
    assert_clean_stop(locked)


def test_a_second_simulator_of_the_same_robot_exits_2_and_the_first_says_so(ros):
    probe = ros.probe()
    rec = Recorder(probe, topics=('odom',))
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics', RELIABLE)
    first = start_simulator(ros)
    # (past its own start: it publishes /diagnostics once a second from then on)
    assert probe.spin_until(lambda: rec.count('odom') > 0 and len(diagnostics) >= 4, 30.0), \
        first.output()
    # Started again with the same command (the same node name), and under another name:
    # each finds another at its start and exits 2 with one line naming it.  (A long
    # start-up wait: discovery may take seconds, after a missed announcement.)
    files = ['robot.yaml', 'simulator.yaml', override_file({'startup_timeout': 30.0})]
    started = [ros.start('simulator', param_files=files, extra_args=extra)
               for extra in ((), ('--ros-args', '-r', '__node:=other_simulator'))]
    for process in started:
        assert process.wait_exit(40.0) == 2, process.output() + first.output()
        lines = [ln for ln in process.output().splitlines() if 'not starting' in ln]
        assert len(lines) == 1 and 'another node publishes' in lines[0], lines
        # (the other's name, or what stands for it while discovery has not named it yet)
        assert any(f'{name} on ' in lines[0] for name in (
            f'/{NODE}', '/other_simulator', 'a node that discovery has not named yet')), lines
        assert '/odom' in lines[0] and 'Traceback' not in process.output()
    # One met later (a stranger's node publishing odom: a bag played, another simulator)
    # is said once, as an ERROR, and reported in /diagnostics while it lasts.
    stranger = probe.node.create_publisher(Odometry, 'odom', RELIABLE)

    def reported(level, text=''):
        status = newest_status(diagnostics, f'{NODE}: simulation')
        return status is not None and status.level == level and text in status.message

    assert probe.spin_until(lambda: reported(DiagnosticStatus.ERROR, '/probe on /odom'),
                            20.0), first.output()
    probe.node.destroy_publisher(stranger)
    assert probe.spin_until(lambda: reported(DiagnosticStatus.OK), 20.0), first.output()
    assert 'no other node publishes its topics any more' in first.output()
    errors = [ln for ln in first.output().splitlines() if 'ERROR' in ln and '/probe' in ln]
    assert len(errors) == 1 and 'another node publishes its topics' in errors[0], errors
    assert_clean_stop(first)


def test_a_second_controller_of_a_robot_is_said_and_one_gone_too(ros):
    probe = ros.probe()
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics', RELIABLE)
    sim = start_simulator(ros)
    first = probe.node.create_publisher(JointState, 'wheel_torques', RELIABLE)
    assert probe.wait_for_subscriber(first), sim.output()
    other = ros.probe('second_controller')
    second = other.node.create_publisher(JointState, 'wheel_torques', RELIABLE)
    assert probe.spin_until(lambda: '2 nodes publish its wheel_torques' in sim.output(),
                            20.0), sim.output()
    line = next(ln for ln in sim.output().splitlines() if '2 nodes publish' in ln)
    assert 'ERROR' in line and '/probe, /second_controller' in line, line
    assert probe.spin_until(lambda: any(
        status.level == DiagnosticStatus.ERROR and '2 nodes publish its wheel_torques'
        in status.message for msg in diagnostics for status in msg.status), 20.0)
    other.node.destroy_publisher(second)
    assert probe.spin_until(lambda: 'no longer publishes its wheel_torques' in sim.output(),
                            20.0), sim.output()
    line = next(ln for ln in sim.output().splitlines() if 'no longer publishes' in ln)
    assert 'WARN' in line and '/second_controller' in line and '/probe still does' in line
    probe.node.destroy_publisher(first)
    assert probe.spin_until(lambda: 'the robot has no controller now' in sim.output(), 20.0), \
        sim.output()
    assert_clean_stop(sim)


def test_on_ice_a_skid_is_said_once_and_counted_in_diagnostics(ros):
    # At 1 m/s turning at 2 rad/s on mu 0.15: v psi' = 2 m/s^2 > mu g, a lateral skid.
    probe = ros.probe()
    diagnostics = probe.collect(DiagnosticArray, '/diagnostics', RELIABLE)
    sim = start_simulator(ros, {'terrain.friction': 0.15, 'initial_state.velocity': 1.0,
                                'initial_state.yaw_rate': 2.0})

    def skids():
        return [kv.value for msg in diagnostics for status in msg.status
                for kv in status.values if kv.key == 'lateral_skids']
    assert probe.spin_until(lambda: any(value != '0' for value in skids()), 20.0), \
        sim.output()
    out = sim.output()
    assert 'the wheels may slip (terrain.friction 0.15)' in out, out
    assert len([ln for ln in out.splitlines() if 'lateral skid at t = 0.001 s' in ln]) == 1, out
    keys = {kv.key for msg in diagnostics for status in msg.status for kv in status.values}
    assert {'wheel_slipping', 'wheel_slips', 'lateral_skidding'} <= keys
    assert 'Traceback' not in out
