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

"""The serialized-message templates and reader (`twbmr_ros.ros.cdr`) against rclpy's own CDR."""

import math

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, JointState

from twbmr_ros.ros.cdr import CdrError, CdrReader, stamp_values, Template

ODOM_FIELDS = ('header.stamp.sec', 'header.stamp.nanosec', 'pose.pose.position.x',
               'pose.pose.position.y', 'pose.pose.orientation.z', 'pose.pose.orientation.w',
               'twist.twist.linear.x', 'twist.twist.angular.z')


def odometry(frame='odom', child='base_link'):
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = frame, child
    msg.pose.covariance = [float(i) for i in range(36)]
    return msg


@pytest.mark.parametrize('frame, child', [('odom', 'base_link'), ('r/odom', 'robot_12/base'),
                                          ('o', 'b')])
def test_template_fills_exactly_the_named_fields(frame, child):
    template = Template(odometry(frame, child), ODOM_FIELDS)
    rng = np.random.default_rng(1)
    for _ in range(50):
        sec, nanosec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9))
        values = [float(v) for v in rng.normal(size=6) * 10.0 ** rng.integers(-300, 300)]
        msg = deserialize_message(template.fill([sec, nanosec] + values), Odometry)
        expected = odometry(frame, child)
        expected.header.stamp.sec, expected.header.stamp.nanosec = sec, nanosec
        p = expected.pose.pose
        (p.position.x, p.position.y, p.orientation.z, p.orientation.w,
         expected.twist.twist.linear.x, expected.twist.twist.angular.z) = values
        assert serialize_message(msg) == serialize_message(expected)


def test_template_of_sequences_and_imu():
    joints = JointState(name=['left_wheel_joint', 'right_wheel_joint', 'body_pitch_joint'],
                        position=[0.0] * 3, velocity=[0.0] * 3, effort=[0.0] * 3)
    fields = ['header.stamp.sec', 'header.stamp.nanosec'] + [
        f'{kind}[{i}]' for kind in ('position', 'velocity', 'effort') for i in range(3)]
    values = [7, 5_000_000] + [0.5 * i - 2.0 for i in range(9)]
    msg = deserialize_message(Template(joints, fields).fill(values), JointState)
    assert list(msg.name) == list(joints.name)
    assert list(msg.position) + list(msg.velocity) + list(msg.effort) == values[2:]
    imu = Imu()
    imu.header.frame_id = 'imu_link'
    imu.orientation_covariance[0] = -1.0
    fields = ('orientation.x', 'orientation.w', 'angular_velocity.y', 'linear_acceleration.z')
    msg = deserialize_message(Template(imu, fields).fill((0.1, 0.9, -3.0, 9.81)), Imu)
    assert (msg.orientation.x, msg.orientation.w, msg.angular_velocity.y,
            msg.linear_acceleration.z) == (0.1, 0.9, -3.0, 9.81)
    assert msg.orientation_covariance[0] == -1.0 and imu.orientation.x == 0.0   # a copy


def test_template_refuses_an_unknown_field():
    with pytest.raises(AttributeError):
        Template(odometry(), ('pose.pose.position.q',))


def test_reader_reads_what_rclpy_wrote():
    rng = np.random.default_rng(2)
    for frame in ('', 'a', 'imu_link', 'robot7/imu_link'):
        imu = Imu()
        imu.header.frame_id = frame
        imu.header.stamp.sec, imu.header.stamp.nanosec = 12, 345
        values = [float(v) for v in rng.normal(size=10)]
        (imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w,
         imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z,
         imu.linear_acceleration.x, imu.linear_acceleration.y,
         imu.linear_acceleration.z) = values
        reader = CdrReader(serialize_message(imu))
        assert reader.header() == (12_000_000_345, frame)
        assert reader.doubles(4) == tuple(values[:4])
        reader.doubles(9)
        assert reader.doubles(3) == tuple(values[4:7])
        reader.doubles(9)
        assert reader.doubles(3) == tuple(values[7:])
    joints = JointState(name=['a', 'bcd', ''], position=[1.0, 2.0], effort=[3.0])
    reader = CdrReader(serialize_message(joints))
    reader.header()
    assert reader.string_sequence() == ('a', 'bcd', '')
    assert reader.double_sequence() == (1.0, 2.0)
    assert reader.double_sequence() == ()
    assert reader.double_sequence() == (3.0,)
    twist = TwistStamped()
    twist.twist.linear.x, twist.twist.angular.z = 0.5, -math.pi
    reader = CdrReader(serialize_message(twist))
    reader.header()
    assert reader.doubles(6) == (0.5, 0.0, 0.0, 0.0, 0.0, -math.pi)


def test_reader_refuses_short_or_foreign_bytes():
    data = serialize_message(odometry())
    with pytest.raises(CdrError, match='ends early'):
        reader = CdrReader(data[:40])
        reader.header()
        reader.string()
        reader.doubles(36)
    with pytest.raises(CdrError, match='little-endian'):
        CdrReader(b'\x00\x00\x00\x00')


def test_stamp_values():
    assert stamp_values(12_000_000_345) == (12, 345)
