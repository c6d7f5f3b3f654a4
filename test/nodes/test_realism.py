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
Realistic sensors and motors over real DDS: what the installed nodes publish and do.

The statistics of the models themselves (100k-sample noise, Allan deviation, random walks,
the envelope) are checked in the core (test_sensor_models.py, test_actuators.py); here
the messages: noise and covariances as configured, counted encoder angles, the sensor delay
in samples, the motor envelope in joint_states' effort, saturation in /diagnostics, an IMU
faster than the odometry, an IMU without orientation; and the closed loop of
config/realistic.yaml, in lockstep: upright, tracking, reproducible for a seed.
"""

import bisect
import math
import statistics

from diagnostic_msgs.msg import DiagnosticArray
from helpers import stamp_ns
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_harness import (BEST_EFFORT, DEEP, deterministic_run, LOCKSTEP_PACE, next_domain_id,
                         RELIABLE, script_commands)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from twbmr_ros.core.config_files import node_configs
from twbmr_ros.core.physics.actuators import envelope, MotorConfig
from twbmr_ros.core.simulator.closed_loop import _run_nodes

NS = 1_000_000_000
PERIOD_NS = 5_000_000
RATE = 200.0
# Stand still 3 s, 0.5 m/s, then 0.5 m/s turning at 0.5 rad/s, then stop.
SCRIPT = ('--stamped', '--lookahead', '20', '--start-at', '3.0', '--quiet',
          '--step', '4.0', '0.5', '0.0', '--step', '3.0', '0.5', '0.5')
END_NS = 13 * NS
CLOCK_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)


def standalone(ros, params):
    """Start the simulator alone (nobody answers: it starts at once); return it."""
    return ros.start('simulator', params=dict({'startup_timeout': 0.0}, **params))


def keep(store):
    return lambda msg: store.__setitem__(stamp_ns(msg.header.stamp), msg)


def test_imu_noise_bias_and_covariances_are_as_configured(ros):
    gyro_density, accel_density = 2e-3, 2e-2
    bias = [0.01, -0.02, 0.03]
    probe = ros.probe()
    imu = probe.collect(Imu, 'imu')
    sim = standalone(ros, {'imu_gyro_noise_density': gyro_density,
                           'imu_accel_noise_density': accel_density, 'imu_gyro_bias': bias,
                           'real_time_factor': 4.0, 'noise_seed': 11})
    assert probe.spin_until(lambda: len(imu) >= 4000, 60.0), sim.output()
    gyro = np.array([(m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z)
                     for m in imu])
    accel = np.array([(m.linear_acceleration.x, m.linear_acceleration.y,
                       m.linear_acceleration.z) for m in imu])
    # The robot stands still and exactly upright (the noise is in the sensor only): the true
    # rates are zero and the true specific force (0, 0, g).
    sigma_gyro, sigma_accel = gyro_density * math.sqrt(RATE), accel_density * math.sqrt(RATE)
    assert np.allclose(gyro.std(axis=0), sigma_gyro, rtol=0.05), gyro.std(axis=0)
    assert np.allclose(accel.std(axis=0), sigma_accel, rtol=0.05), accel.std(axis=0)
    assert np.allclose(gyro.mean(axis=0), bias, atol=4 * sigma_gyro / math.sqrt(len(gyro)))
    assert abs(accel.mean(axis=0)[2] - 9.81) < 4 * sigma_accel / math.sqrt(len(accel))
    # Uncorrelated axes, and a white sequence (no correlation from one sample to the next).
    assert abs(np.corrcoef(gyro[:, 0], gyro[:, 1])[0, 1]) < 0.06
    assert abs(np.corrcoef(gyro[1:, 0], gyro[:-1, 0])[0, 1]) < 0.06
    message = imu[-1]
    assert message.angular_velocity_covariance[0] == pytest.approx(sigma_gyro ** 2)
    assert message.linear_acceleration_covariance[8] == pytest.approx(sigma_accel ** 2)
    assert message.orientation_covariance[0] > 0.0      # published (publish_orientation)
    print(f'\n[imu noise over DDS] {len(imu)} samples: gyro std {gyro.std(axis=0)} '
          f'(configured {sigma_gyro:.4g}), accel std {accel.std(axis=0)} '
          f'(configured {sigma_accel:.4g})')
    assert sim.stop() == 0


def test_sensor_delay_is_whole_publish_periods_and_the_imu_may_be_faster(ros):
    probe = ros.probe()
    sent = []       # (source timestamp, kind, stamp)

    def record(kind):
        def on(msg, info):
            stamp = stamp_ns(msg.clock) if kind == 'clock' else stamp_ns(msg.header.stamp)
            sent.append((info['source_timestamp'], kind, stamp))
        return on

    probe.subscribe(Clock, '/clock', record('clock'), CLOCK_QOS)
    probe.subscribe(Imu, 'imu', record('imu'), DEEP)
    probe.subscribe(Odometry, 'odom', record('odom'), DEEP)
    sim = standalone(ros, {'sensor_delay': 3, 'physics_rate': 2000.0, 'imu_rate': 400.0,
                           'clock_rate': 400.0})
    start = 100 * PERIOD_NS                  # past the start (the first sample held)
    assert probe.spin_until(lambda: sum(k == 'odom' and s > start for _, k, s in sent) > 100,
                            30.0), sim.output()
    # Each imu and odom message is published right after the /clock of the sample it goes
    # out with, and before the next /clock; best effort may lose a /clock, so only messages
    # between two consecutive /clock stamps count.
    events = sorted(sent)
    clocks = [(t, s) for t, k, s in events if k == 'clock']
    times = [t for t, _ in clocks]
    late = {'imu': set(), 'odom': set()}
    for source, kind, stamp in events:
        index = bisect.bisect_right(times, source) - 1
        if kind == 'clock' or index < 0 or index + 1 >= len(clocks):
            continue
        clock, following = clocks[index][1], clocks[index + 1][1]
        if clock > start and following - clock == PERIOD_NS // 2:
            late[kind].add(clock - stamp)
    # Published with the sample of 3 publish periods later: 15 ms late, whatever the rate.
    assert late['imu'] == {3 * PERIOD_NS} and late['odom'] == {3 * PERIOD_NS}, late
    imu_stamps = sorted({s for _, k, s in sent if k == 'imu'})
    assert {b - a for a, b in zip(imu_stamps, imu_stamps[1:])} == {PERIOD_NS // 2}
    assert sim.stop() == 0


def saturation(diagnostics, key='motor_saturated_share'):
    """Return the newest motor saturation share of the simulator's /diagnostics, or None."""
    for array in reversed(diagnostics):
        for status in array.status:
            values = {kv.key: kv.value for kv in status.values}
            if values.get(key, 'n/a') != 'n/a':
                return float(values[key])
    return None


def test_the_motor_envelope_limits_the_applied_torque_and_saturation_is_reported(ros):
    probe = ros.probe()
    joints, diagnostics = probe.collect(JointState, 'joint_states'), []
    probe.subscribe(DiagnosticArray, '/diagnostics', diagnostics.append, DEEP)
    push = probe.node.create_publisher(JointState, 'wheel_torques', RELIABLE)
    sim = standalone(ros, {'motor_enabled': True, 'motor_time_constant': 0.0,
                           'max_wheel_torque': 40.0, 'torque_timeout': 5.0,
                           'real_time_factor': 1.0})
    assert probe.wait_for_subscriber(push, 20.0)
    command = JointState(name=['left_wheel_joint', 'right_wheel_joint'], effort=[30.0, -30.0])
    push.publish(command)           # a hard spin on the spot: the motors saturate
    assert probe.spin_until(lambda: any(m.effort[0] != 0.0 for m in joints), 20.0)
    first = next(m for m in joints if m.effort[0] != 0.0)
    stall = MotorConfig().stall_torque
    assert first.effort[0] == pytest.approx(stall, rel=0.02)      # at (nearly) zero speed
    assert first.effort[1] == pytest.approx(-stall, rel=0.02)
    assert probe.spin_until(lambda: len(joints) > 400, 20.0)
    # Spinning up, the applied torque follows the envelope at each wheel's speed.
    config = MotorConfig()
    for m in joints[-100:]:
        omega = m.velocity[0] - m.velocity[2]          # wheel rate relative to the body
        low, high = envelope(config, omega)
        # (the effort applied over the last step, the envelope at the speed it ended with)
        assert low - 0.01 <= m.effort[0] <= high + 0.01
    assert m.effort[0] < 0.5 * stall                   # far from stall at speed

    assert probe.spin_until(lambda: saturation(diagnostics) is not None, 10.0)
    assert saturation(diagnostics) > 0.9, saturation(diagnostics)
    assert sim.stop() == 0


def refused_at_start(ros, executable, cases):
    """Start one process per ``(name, value)`` at once; each exits non-zero naming it."""
    started = [(name, ros.start(executable, params={name: value})) for name, value in cases]
    for name, process in started:
        assert process.wait_exit(30.0) not in (None, 0), process.output()
        assert name in process.output() and 'Traceback' not in process.output(), \
            process.output()


def test_bad_realism_parameters_are_refused_at_start(ros):
    refused_at_start(ros, 'simulator', [
        ('imu_gyro_noise_density', -1e-3), ('imu_accel_noise_density', -0.1),
        ('encoder_counts_per_revolution', 0), ('sensor_delay', 201),
        ('motor_delay_steps', 1001), ('imu_rate', 300.0), ('motor_efficiency', 1.5)])


def test_bad_estimator_parameters_are_refused_at_start(ros):
    refused_at_start(ros, 'controller', [('estimator', 'kalman'),
                                         ('imu_gyro_noise_density', -1e-3),
                                         ('encoder_counts_per_revolution', 0)])


def figures(pitch, twist):
    """
    Pitch RMS standing still, speed and yaw-rate tracking errors, worst pitch.

    ``pitch``: {stamp: body pitch (rad)} of joint_states; ``twist``: {stamp: (v, w)} of odom.
    """
    still = [p for s, p in pitch.items() if 1 * NS <= s <= 3 * NS]

    def mean_error(t0, t1, v, w):
        rows = [r for s, r in twist.items() if t0 <= s <= t1]
        return (abs(statistics.fmean(r[0] for r in rows) - v),
                abs(statistics.fmean(r[1] for r in rows) - w))

    speed_error, _ = mean_error(5 * NS, 7 * NS, 0.5, 0.0)
    turn_speed_error, yaw_error = mean_error(9 * NS, 10 * NS, 0.5, 0.5)
    return {'pitch_rms_still_mrad': 1e3 * math.sqrt(statistics.fmean(p * p for p in still)),
            'speed_error': max(speed_error, turn_speed_error), 'yaw_rate_error': yaw_error,
            'worst_pitch': max(abs(p) for p in pitch.values())}


def realistic_run(ros, seed=None, files=('realistic.yaml',)):
    ros.domain_id = next_domain_id()
    probe = ros.probe()
    joints, imu, wheel_odom, torques, diagnostics = {}, {}, {}, {}, []
    probe.subscribe(DiagnosticArray, '/diagnostics', diagnostics.append, DEEP)
    probe.subscribe(JointState, 'joint_states', keep(joints), DEEP)
    probe.subscribe(Imu, 'imu', keep(imu), DEEP)
    probe.subscribe(Odometry, 'wheel_odom', keep(wheel_odom), DEEP)
    probe.subscribe(JointState, 'wheel_torques', keep(torques), DEEP)
    params = {} if seed is None else {'noise_seed': seed}
    odom = deterministic_run(ros, probe, END_NS, simulator_params=params, script=SCRIPT,
                             extra_files=files, complete=(joints, imu))
    if files:       # the motors never saturated: the demand stayed inside the envelope
        assert probe.spin_until(lambda: saturation(diagnostics, 'motor_saturated_share_total')
                                is not None, 10.0)
        assert saturation(diagnostics, 'motor_saturated_share_total') == 0.0
    return odom, joints, imu, wheel_odom, torques


def in_process_run(seed=None, files=('realistic.yaml',)):
    """
    Run the same in one process: the engine and the controller core (`_run_nodes`).

    Returns ``{stamp: (x, y, v, w)}`` of odom, ``{stamp: pitch}`` of joint_states and
    ``{stamp: (T_L, T_R)}`` of wheel_torques, up to `END_NS`.
    """
    engine, controllers = node_configs(files, simulator=dict(
        {'lockstep': True}, **({} if seed is None else {'noise_seed': seed})))
    commands = script_commands(SCRIPT)
    odom, pitch, torques = {}, {}, {}

    def observe(record):
        stamp = engine.config.step_nanoseconds
        if record.sample.full:
            wheels = record.sample.wheels[0]
            truth = wheels.truth
            odom[stamp(wheels.step)] = (*truth.position, truth.velocity, truth.yaw_rate)
            pitch[stamp(wheels.step)] = wheels.pitch
        for answer_ns, answer in record.answers[0]:
            torques[answer_ns] = tuple(answer)

    # (0.1 s more: odom comes sensor_delay publish periods after its stamp)
    end_step = (END_NS + NS // 10) * int(engine.config.physics_rate) // NS
    _run_nodes(engine, controllers, end_step, commands, observe)
    return ({s: v for s, v in odom.items() if s <= END_NS},
            {s: v for s, v in pitch.items() if s <= END_NS},
            {s: v for s, v in torques.items() if s <= END_NS})


def test_realistic_yaml_balances_tracks_and_is_reproducible_for_a_seed(ros):
    odom, joints, imu, wheel_odom, torques = realistic_run(ros)
    pitch = {s: dict(zip(m.name, m.position))['body_pitch_joint'] for s, m in joints.items()
             if s <= END_NS}
    twist = {s: (m.twist.twist.linear.x, m.twist.twist.angular.z) for s, m in odom.items()}
    assert len(odom) == END_NS // PERIOD_NS + 1
    # One engine: the two nodes over DDS are the in-process loop, bit for bit (states and
    # torques), noise, delay, IMU, estimator and motors included.
    in_process, in_process_pitch, in_process_torques = in_process_run()
    assert {s: (m.pose.pose.position.x, m.pose.pose.position.y) + twist[s]
            for s, m in odom.items()} == in_process
    assert pitch == in_process_pitch
    # (every answer the probe heard: the controller's wheel_torques has a depth of 10, 25 ms
    # at this pace, so a probe held up on a busy machine may miss some the simulator took)
    sent = {s: (m.effort[0], m.effort[1]) for s, m in torques.items() if s <= END_NS}
    assert len(sent) > 0.9 * len(in_process_torques) and \
        sent == {s: t for s, t in in_process_torques.items() if s in sent}
    # Same seed: the same bytes (the two runs above, by processes and in one process, are
    # two runs of seed 1); another seed: other noise; exact sensors: other runs.
    assert in_process_run(seed=2)[0] != in_process
    exact, exact_pitch, _ = in_process_run(files=())
    real = figures(pitch, twist)
    exact_figures = figures(exact_pitch, {s: r[2:] for s, r in exact.items()})
    print(f'\n[realistic.yaml, lockstep] {real}\n[exact sensors, same script] {exact_figures}')
    assert real['worst_pitch'] < 0.3 and real['speed_error'] < 0.025
    assert real['yaw_rate_error'] < 0.025 and real['pitch_rms_still_mrad'] < 20.0
    assert exact_figures['worst_pitch'] < 0.3 and exact_figures['speed_error'] < 0.01
    # An IMU without orientation (REP 145), encoders counting whole counts, the motors'
    # torque in effort, wheel odometry that drifts with its radius error and knows it.
    last = imu[max(imu)]
    assert last.orientation_covariance[0] == -1.0
    count = 2.0 * math.pi / 52000
    positions = [p for m in joints.values() for p in m.position[:2]]
    assert max(abs(p / count - round(p / count)) for p in positions) < 1e-6
    assert len({round(p / count) for p in positions}) > 1000          # they moved
    end = max(wheel_odom.keys() & odom.keys())
    truth, dead_reckoned = odom[end].pose.pose.position, wheel_odom[end].pose.pose.position
    travelled = math.hypot(truth.x, truth.y)
    assert travelled > 2.0
    assert 0.0 < math.hypot(dead_reckoned.x - truth.x, dead_reckoned.y - truth.y) < \
        0.05 * travelled
    variances = [wheel_odom[s].pose.covariance[0] for s in sorted(wheel_odom)]
    assert variances[-1] > variances[len(variances) // 4] > variances[0]


def test_an_imu_faster_than_the_odometry_in_lockstep(ros):
    probe = ros.probe()
    imu, odom = {}, {}
    probe.subscribe(Imu, 'imu', keep(imu), DEEP)
    probe.subscribe(Odometry, 'odom', keep(odom), DEEP)
    fast = {'physics_rate': 2000.0, 'imu_rate': 400.0, 'publish_orientation': False,
            'initial_state.pitch': 0.05}
    sim = ros.start('simulator', params=dict(fast, lockstep=True, real_time_factor=2.0))
    ctl = ros.start('controller', params={'imu_rate': 400.0, 'sample_period': 0.0025})

    def two_seconds_of_both():       # the probe's subscriptions match one by one, at any time
        return imu and odom and min(max(imu), max(odom)) >= max(min(imu), min(odom)) + 2 * NS

    assert probe.spin_until(two_seconds_of_both, 60.0), sim.output() + ctl.output()
    first = max(min(imu), min(odom))
    window = [s for s in imu if first <= s <= first + 2 * NS]
    expected = set(range(first, first + 2 * NS + 1, PERIOD_NS // 2))
    assert set(window) == expected, sorted(expected - set(window))[:5]
    assert 'fallen' not in ctl.output() and 'fell' not in sim.output()
    assert sim.output().count('lockstep: no wheel_torques') == 0
    assert sim.stop() == 0 and ctl.stop() == 0


def test_a_publish_orientation_false_imu_with_the_default_controller(ros):
    probe = ros.probe()
    joints = {}
    probe.subscribe(JointState, 'joint_states', keep(joints), DEEP)
    clock = []
    probe.subscribe(Clock, '/clock', clock.append, BEST_EFFORT)
    sim = ros.start('simulator', params={'publish_orientation': False, 'lockstep': True,
                                         'real_time_factor': LOCKSTEP_PACE,
                                         'initial_state.pitch': 0.05})
    ctl = ros.start('controller')
    assert probe.spin_until(lambda: joints and max(joints) >= 3 * NS, 60.0), \
        sim.output() + ctl.output()
    pitch = [dict(zip(m.name, m.position))['body_pitch_joint'] for m in joints.values()]
    assert max(abs(p) for p in pitch[-200:]) < 0.01, sim.output() + ctl.output()
    assert 'fallen' not in ctl.output(), sim.output() + ctl.output()
    assert sim.stop() == 0 and ctl.stop() == 0
