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
Message <-> core value conversions (`twbmr_ros.ros.conversions`), without DDS.

The encoders' bytes are read back with rclpy's own deserializer and checked against the
fields REP 103/105/145 and the interface prescribe; the readers are fed rclpy's own
serialized messages and malformed ones.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from helpers import quaternion_matrix, rot_y, rot_z
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from twbmr_ros.core.physics.model import Dynamics, State
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.physics.terrain import normal, plane, Terrain, to_odom
from twbmr_ros.core.simulator.simulation import Frames, sensor_reading, SimulationState
from twbmr_ros.ros import conversions as cv

STATE = State(x_c=1.5, y_c=-0.25, x=2.0, pitch=0.3, yaw=2.0, velocity=0.7, pitch_rate=-0.4,
              yaw_rate=1.1)
ENCODER = cv.SensorEncoder(Frames())


def reading(state=STATE, applied=(1.5, -2.0), fallen=False):
    sim = SimulationState(step=10, state=state, applied=applied, fallen=fallen)
    return sensor_reading(Dynamics(RobotParams()), sim)


@pytest.mark.parametrize('nanoseconds', [0, 1, 999_999_999, 1_000_000_000, 12_345_678_901])
def test_stamps_round_trip(nanoseconds):
    stamp = cv.stamp_from_nanoseconds(nanoseconds)
    assert 0 <= stamp.nanosec < 1_000_000_000
    assert cv.nanoseconds_from_stamp(stamp) == nanoseconds
    assert cv.seconds_from_stamp(stamp) == pytest.approx(nanoseconds * 1e-9, abs=1e-12)
    clock = deserialize_message(cv.clock_bytes(nanoseconds), Clock)
    assert cv.nanoseconds_from_stamp(clock.clock) == nanoseconds


def test_odometry_message_and_back():
    data = ENCODER.odom(reading(), 5_000_000)
    msg = deserialize_message(data, Odometry)
    assert msg.header.frame_id == 'odom' and msg.child_frame_id == 'base_link'
    assert cv.nanoseconds_from_stamp(msg.header.stamp) == 5_000_000
    assert (msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z) == (
        1.5, -0.25, 0.0)
    np.testing.assert_allclose(quaternion_matrix(msg.pose.pose.orientation), rot_z(2.0),
                               atol=1e-15)
    assert msg.twist.twist.linear.x == 0.7 and msg.twist.twist.angular.z == 1.1
    assert all(msg.pose.covariance[7 * k] > 0 for k in range(6))
    assert cv.odometry_sample(data) == cv.OdometrySample(5_000_000, (1.5, -0.25), 0.7, 1.1)


def test_on_a_slope_odom_and_tf_carry_the_height_and_the_plane_s_tilt():
    terrain = Terrain(slope=0.2, slope_direction=-0.4)
    sim = SimulationState(step=10, state=STATE)
    sloped = sensor_reading(Dynamics(RobotParams(), 'exact', terrain), sim)
    ground = plane(terrain)
    odom = deserialize_message(ENCODER.odom(sloped, 0), Odometry)
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    np.testing.assert_allclose((p.x, p.y, p.z), to_odom(ground, STATE.x_c, STATE.y_c),
                               atol=1e-15)
    assert p.z == sloped.height != 0.0
    np.testing.assert_allclose(quaternion_matrix(q)[:, 2], normal(ground), atol=1e-15)
    tf_message = pytest.importorskip('tf2_msgs.msg').TFMessage
    tf = deserialize_message(cv.TransformEncoder(tf_message, [Frames()]).transforms(
        [sloped], 0), tf_message)
    moved = tf.transforms[0].transform
    assert (moved.translation.x, moved.translation.y, moved.translation.z) == (p.x, p.y, p.z)
    assert (moved.rotation.x, moved.rotation.y, moved.rotation.z, moved.rotation.w) == (
        q.x, q.y, q.z, q.w)


def test_frames_carry_the_prefix():
    encoder = cv.SensorEncoder(Frames(frame_prefix='robot2/', base_frame='base'))
    odom = deserialize_message(encoder.odom(reading(), 0), Odometry)
    imu = deserialize_message(encoder.imu(reading(), 0), Imu)
    assert (odom.header.frame_id, odom.child_frame_id, imu.header.frame_id) == (
        'robot2/odom', 'robot2/base', 'robot2/imu_link')


def test_imu_message_and_back():
    data = ENCODER.imu(reading(), 10)
    msg = deserialize_message(data, Imu)
    assert msg.header.frame_id == 'imu_link'
    np.testing.assert_allclose(quaternion_matrix(msg.orientation), rot_z(2.0) @ rot_y(0.3),
                               atol=1e-15)
    s, c = math.sin(0.3), math.cos(0.3)
    w = msg.angular_velocity
    assert (w.x, w.y, w.z) == pytest.approx((-1.1 * s, -0.4, 1.1 * c), abs=1e-15)
    for cov in (msg.orientation_covariance, msg.angular_velocity_covariance,
                msg.linear_acceleration_covariance):
        assert all(cov[4 * k] > 0 for k in range(3))
    sample = cv.imu_sample(data)
    assert sample.stamp_ns == 10 and sample.frame_id == 'imu_link' and sample.orientation_known
    assert sample.measurement.pitch == pytest.approx(0.3, abs=1e-15)
    assert sample.measurement.pitch_rate == pytest.approx(-0.4, abs=1e-15)
    assert sample.measurement.yaw_rate == pytest.approx(1.1, abs=1e-15)


def test_upright_at_rest_the_accelerometer_reads_plus_g():
    msg = deserialize_message(ENCODER.imu(reading(State(), (0.0, 0.0)), 0), Imu)
    a = msg.linear_acceleration
    assert (a.x, a.y, a.z) == pytest.approx((0.0, 0.0, RobotParams().gravity), abs=1e-12)


def test_a_fallen_robot_reads_rest():
    lying = State(pitch=0.5 * math.pi)
    msg = deserialize_message(ENCODER.imu(reading(lying, (20.0, 20.0), fallen=True), 0), Imu)
    a = msg.linear_acceleration
    assert (a.x, a.y, a.z) == pytest.approx((-RobotParams().gravity, 0.0, 0.0), abs=1e-12)


def test_joint_states_carry_wheels_body_pitch_and_applied_torques():
    params = RobotParams()
    data = ENCODER.joint_states(reading(), 0)
    msg = deserialize_message(data, JointState)
    assert list(msg.name) == ['left_wheel_joint', 'right_wheel_joint', 'body_pitch_joint']
    half_d, r = 0.5 * params.wheel_distance, params.wheel_radius
    assert msg.position[0] == pytest.approx((2.0 - half_d * 2.0) / r)
    assert msg.velocity[1] == pytest.approx((0.7 + half_d * 1.1) / r)
    assert (msg.position[2], msg.velocity[2]) == (0.3, -0.4)
    assert list(msg.effort) == [1.5, -2.0, 0.5]
    sample = cv.joint_state_sample(data)
    assert sample.names == tuple(msg.name) and sample.efforts == (1.5, -2.0, 0.5)


def test_wheel_torques_message_and_back():
    data = cv.wheel_torques_bytes((3.0, -4.0), 7)
    msg = deserialize_message(data, JointState)
    assert list(msg.name) == ['left_wheel_joint', 'right_wheel_joint']
    assert cv.wheel_torques_sample(data) == (7, (3.0, -4.0))


@pytest.mark.parametrize('names, efforts, expected', [
    ([], [1.0, 2.0], (1.0, 2.0)),
    (['right_wheel_joint', 'left_wheel_joint'], [2.0, 1.0], (1.0, 2.0)),
])
def test_wheel_efforts_by_name_or_order(names, efforts, expected):
    data = serialize_message(JointState(name=names, effort=efforts))
    assert cv.wheel_torques_sample(data)[1] == expected


@pytest.mark.parametrize('names, efforts, error, text', [
    ([], [1.0], cv.MalformedMessageError, '2 values'),
    (['left_wheel_joint'], [1.0, 2.0], cv.MalformedMessageError, 'name has 1'),
    (['left_wheel_joint', 'left_wheel_joint'], [1.0, 2.0], cv.MalformedMessageError,
     'duplicate'),
    (['left_wheel_joint', 'tail'], [1.0, 2.0], cv.MalformedMessageError, 'unknown'),
    (['left_wheel_joint'], [1.0], cv.MalformedMessageError, 'missing'),
    ([], [math.nan, 1.0], cv.NonFiniteValueError, 'left_wheel_joint'),
    ([], [1.0, math.inf], cv.NonFiniteValueError, 'right_wheel_joint'),
])
def test_malformed_wheel_efforts_are_refused(names, efforts, error, text):
    data = serialize_message(JointState(name=names, effort=efforts))
    with pytest.raises(error, match=text):
        cv.wheel_torques_sample(data, 'wheel_torques')


def test_twist_commands():
    twist = Twist()
    twist.linear.x, twist.angular.z = 0.5, -1.0
    assert cv.twist_command(serialize_message(twist), stamped=False) == (None, 0.5, -1.0)
    stamped = TwistStamped()
    stamped.header.stamp.sec = 3
    stamped.twist = twist
    expected = (3_000_000_000, 0.5, -1.0)
    assert cv.twist_command(serialize_message(stamped), stamped=True) == expected
    twist.angular.z = math.nan
    with pytest.raises(cv.NonFiniteValueError, match='angular.z'):
        cv.twist_command(serialize_message(twist), stamped=False)
    with pytest.raises(cv.MalformedMessageError, match='cmd_vel'):
        cv.twist_command(b'\x00\x01\x00\x00\x00', stamped=True)


def test_cmd_vel_messages_read_back_as_sent():
    plain = cv.cmd_vel_msg(0.25, -0.75)
    assert isinstance(plain, Twist)
    assert cv.twist_command(serialize_message(plain), stamped=False) == (None, 0.25, -0.75)
    stamped = cv.cmd_vel_msg(0.25, -0.75, 4_005_000_000)
    assert isinstance(stamped, TwistStamped) and stamped.header.frame_id == 'base_link'
    read = cv.twist_command(serialize_message(stamped), stamped=True)
    assert read == (4_005_000_000, 0.25, -0.75)


def test_bad_imu_and_odom_are_refused():
    msg = deserialize_message(ENCODER.imu(reading(), 0), Imu)
    msg.orientation.x = msg.orientation.y = msg.orientation.z = msg.orientation.w = 0.0
    with pytest.raises(cv.MessageError, match='zero length'):
        cv.imu_sample(serialize_message(msg))
    msg = deserialize_message(ENCODER.imu(reading(), 0), Imu)
    msg.angular_velocity.y = math.inf
    with pytest.raises(cv.MessageError, match='non-finite'):
        cv.imu_sample(serialize_message(msg))
    odom = deserialize_message(ENCODER.odom(reading(), 0), Odometry)
    odom.twist.twist.linear.x = math.nan
    with pytest.raises(cv.NonFiniteValueError, match='linear.x'):
        cv.odometry_sample(serialize_message(odom))
    with pytest.raises(cv.MalformedMessageError, match='imu'):
        cv.imu_sample(b'\x00\x01\x00\x00')


def test_an_imu_without_orientation_is_read():
    msg = deserialize_message(ENCODER.imu(reading(), 0), Imu)
    msg.orientation_covariance[0] = -1.0
    msg.orientation.x = msg.orientation.y = msg.orientation.z = msg.orientation.w = 0.0
    sample = cv.imu_sample(serialize_message(msg))
    assert not sample.orientation_known and sample.angular_velocity[1] == -0.4


def test_diagnostics_read_back_as_sent():
    statuses = [('r1: simulation', cv.SIMULATION_HARDWARE_ID, 'error', 'fallen',
                 {'overruns': '2'}),
                ('twbmr_controller: control', 'twbmr_controller', 'warn', '', {})]
    data = serialize_message(cv.diagnostics_msg(7, statuses))
    assert deserialize_message(data, DiagnosticArray).status[1].level == DiagnosticStatus.WARN
    assert [tuple(status) for status in cv.diagnostic_statuses(data)] == statuses
    stale = DiagnosticArray(status=[DiagnosticStatus(name='x', level=DiagnosticStatus.STALE)])
    assert cv.diagnostic_statuses(serialize_message(stale))[0].level == 'stale'
    with pytest.raises(cv.MessageError, match='diagnostics'):
        cv.diagnostic_statuses(b'\x00\x01\x00')
