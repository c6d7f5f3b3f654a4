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
Conversions between ROS messages and the core's values: the one module that knows fields.

No physics here.

Encoders turn core values (a `SensorReading`, torques, stamps) into serialized messages
ready to publish (`twbmr_ros.ros.cdr.Template`: the frame ids and covariances are written
once, the numbers per sample); readers turn serialized messages (what a raw subscription
takes, and what a rosbag2 file holds) into core values, or raise a `MessageError` subclass
whose text names what was wrong.
"""

import math
from typing import NamedTuple, Optional, Sequence, Tuple

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TransformStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool, Header, String

from .cdr import CdrError, CdrReader, Template
from ..core.controller.samples import ImuSample, OdometrySample, WheelRatesSample
from ..core.physics.ideal_sensors import InvalidImuError
from ..core.physics.sensor_models import (ANGULAR_VELOCITY_VARIANCE,
                                          LINEAR_ACCELERATION_VARIANCE, ORIENTATION_VARIANCE,
                                          POSE_VARIANCE, TWIST_VARIANCE)
from ..core.simulator.simulation import Frames, SensorReading

LEFT_WHEEL_JOINT = 'left_wheel_joint'
RIGHT_WHEEL_JOINT = 'right_wheel_joint'
BODY_PITCH_JOINT = 'body_pitch_joint'
WHEEL_JOINTS = (LEFT_WHEEL_JOINT, RIGHT_WHEEL_JOINT)
JOINTS = WHEEL_JOINTS + (BODY_PITCH_JOINT,)
"""The joints of joint_states, in order: the wheels, then the body's pitch about the axle."""


class MessageError(ValueError):
    """A message that cannot be used; the text says why."""


class NonFiniteValueError(MessageError):
    """A message field holds NaN or infinity."""


class MalformedMessageError(MessageError):
    """Wrong lengths, missing or unknown names, bytes of another type."""


def tf_message_type():
    """
    Return ``tf2_msgs.msg.TFMessage``, or None where tf2_msgs is not installed.

    The simulator publishes /tf only where it is (a PyPI install may lack it), and whoever
    expects /tf from it asks here.
    """
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        return None
    return TFMessage


def _diagonal(size, variance):
    return [variance if i % (size + 1) == 0 else 0.0 for i in range(size * size)]


def stamp_from_nanoseconds(nanoseconds: int) -> Time:
    """Return a builtin_interfaces/Time for an integer number of nanoseconds."""
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def nanoseconds_from_stamp(stamp) -> int:
    """Return the integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def seconds_from_stamp(stamp) -> float:
    """Return a builtin_interfaces/Time in seconds (float)."""
    return stamp.sec + stamp.nanosec * 1e-9


_STAMP = ('header.stamp.sec', 'header.stamp.nanosec')
UNKNOWN = 1e6   # variance of a pose component an odometry does not estimate (z, roll, pitch)


def _stamped(stamp_ns: int, values) -> tuple:
    return (stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000) + tuple(values)


# ---- what the simulator publishes --------------------------------------------------------

class SensorEncoder:
    """
    Serialized odom, imu and joint_states messages of one robot (frames fixed at creation).

    odom: pose (x_C, y_C, yaw; on a slope the point and orientation on the plane, z its
    height) in the odom frame, twist (v, psi') in the base frame;
    imu: the body frame {B} (REP 145); joint_states: `JOINTS`, wheel angles of eq. (6), the
    body pitch, their rates, and the torques applied (the body joint's is their reaction).
    """

    def __init__(self, frames: Frames, imu_covariances=None):
        self.frames = frames
        odom = Odometry()
        odom.header.frame_id, odom.child_frame_id = frames.odom, frames.base
        odom.pose.covariance = _diagonal(6, POSE_VARIANCE)
        odom.twist.covariance = _diagonal(6, TWIST_VARIANCE)
        self._odom = Template(odom, _STAMP + (
            'pose.pose.position.x', 'pose.pose.position.y', 'pose.pose.position.z',
            'pose.pose.orientation.x',
            'pose.pose.orientation.y', 'pose.pose.orientation.z', 'pose.pose.orientation.w',
            'twist.twist.linear.x', 'twist.twist.angular.z'))
        wheel = Odometry()
        wheel.header.frame_id, wheel.child_frame_id = frames.odom, frames.base
        wheel.twist.covariance = _diagonal(6, TWIST_VARIANCE)
        self._wheel_odom = Template(wheel, _STAMP + (
            'pose.pose.position.x', 'pose.pose.position.y', 'pose.pose.orientation.z',
            'pose.pose.orientation.w', 'pose.covariance[0]', 'pose.covariance[7]',
            'pose.covariance[14]', 'pose.covariance[21]', 'pose.covariance[28]',
            'pose.covariance[35]', 'twist.twist.linear.x', 'twist.twist.angular.z'))
        imu = Imu()
        imu.header.frame_id = frames.imu
        if imu_covariances is None:
            imu.orientation_covariance = _diagonal(3, ORIENTATION_VARIANCE)
            imu.angular_velocity_covariance = _diagonal(3, ANGULAR_VELOCITY_VARIANCE)
            imu.linear_acceleration_covariance = _diagonal(3, LINEAR_ACCELERATION_VARIANCE)
        else:
            imu.orientation_covariance = [float(v) for v in imu_covariances.orientation]
            imu.angular_velocity_covariance = [float(v)
                                               for v in imu_covariances.angular_velocity]
            imu.linear_acceleration_covariance = [float(v) for v in
                                                  imu_covariances.linear_acceleration]
        self._imu = Template(imu, _STAMP + tuple(
            f'{field}.{axis}' for field, axes in (('orientation', 'xyzw'),
                                                  ('angular_velocity', 'xyz'),
                                                  ('linear_acceleration', 'xyz'))
            for axis in axes))
        joints = JointState(name=list(JOINTS), position=[0.0] * 3, velocity=[0.0] * 3,
                            effort=[0.0] * 3)
        self._joints = Template(joints, _STAMP + tuple(
            f'{kind}[{i}]' for kind in ('position', 'velocity', 'effort') for i in range(3)))

    def odom(self, reading: SensorReading, stamp_ns: int) -> bytes:
        """Return the serialized nav_msgs/Odometry of a reading."""
        return self._odom.fill(_stamped(stamp_ns, reading.position + (reading.height,)
                                        + reading.yaw_orientation
                                        + (reading.velocity, reading.yaw_rate)))

    def imu(self, reading: SensorReading, stamp_ns: int) -> bytes:
        """Return the serialized sensor_msgs/Imu of a reading."""
        return self._imu.fill(_stamped(stamp_ns, reading.orientation + reading.angular_velocity
                                       + reading.linear_acceleration))

    def joint_states(self, reading: SensorReading, stamp_ns: int) -> bytes:
        """Return the serialized sensor_msgs/JointState of a reading."""
        left, right = reading.wheel_efforts
        return self._joints.fill(_stamped(stamp_ns, reading.wheel_positions + (reading.pitch,)
                                          + reading.wheel_velocities + (reading.pitch_rate,)
                                          + (left, right, -(left + right))))

    def imu_measured(self, sample, stamp_ns: int) -> bytes:
        """
        Return the serialized sensor_msgs/Imu of a measured sample (`ImuMeasured`).

        Without an orientation (``sample.orientation`` None) the quaternion is the identity
        and orientation_covariance[0] is -1 (set at creation, REP 145).
        """
        orientation = (0.0, 0.0, 0.0, 1.0) if sample.orientation is None else sample.orientation
        return self._imu.fill(_stamped(stamp_ns, tuple(orientation)
                                       + tuple(sample.angular_velocity)
                                       + tuple(sample.linear_acceleration)))

    def joint_states_measured(self, sample, stamp_ns: int) -> bytes:
        """Return the serialized sensor_msgs/JointState of a `WheelMeasured` sample."""
        left, right = sample.efforts
        return self._joints.fill(_stamped(stamp_ns, tuple(sample.positions) + (sample.pitch,)
                                          + tuple(sample.velocities) + (sample.pitch_rate,)
                                          + (left, right, -(left + right))))

    def wheel_odom(self, sample, stamp_ns: int) -> bytes:
        """
        Return the serialized nav_msgs/Odometry of the wheel odometry of a `WheelMeasured`.

        Pose (x, y, yaw) dead-reckoned from the encoders, variance growing with the distance
        travelled (x, y and yaw; z, roll and pitch are not estimated: 1e6).
        """
        x, y, yaw = sample.pose
        variance = sample.pose_variance
        return self._wheel_odom.fill(_stamped(stamp_ns, (
            x, y, math.sin(0.5 * yaw), math.cos(0.5 * yaw), variance, variance, UNKNOWN,
            UNKNOWN, UNKNOWN, variance) + tuple(sample.twist)))


class TransformEncoder:
    """
    Serialized tf2_msgs/TFMessage of ``odom -> base`` for several robots at one instant.

    Parameters
    ----------
    message_type : type
        ``tf2_msgs.msg.TFMessage`` (imported by the caller, where it exists).
    frames : sequence of Frames
        One per robot, in the order of the readings passed to `transforms`.

    """

    def __init__(self, message_type, frames: Sequence[Frames]):
        msg = message_type()
        fields = []
        for i, robot in enumerate(frames):
            transform = TransformStamped()
            transform.header.frame_id, transform.child_frame_id = robot.odom, robot.base
            msg.transforms.append(transform)
            fields += [f'transforms[{i}].header.stamp.sec',
                       f'transforms[{i}].header.stamp.nanosec'] + [
                f'transforms[{i}].transform.{part}.{axis}' for part, axes in (
                    ('translation', 'xyz'), ('rotation', 'xyzw')) for axis in axes]
        self._template = Template(msg, fields)

    def transforms(self, readings: Sequence[SensorReading], stamp_ns: int) -> bytes:
        """Return the serialized TFMessage: each robot's chassis pose, as in its odom."""
        sec, nanosec = stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000
        values = []
        for reading in readings:
            values += ((sec, nanosec) + reading.position + (reading.height,)
                       + reading.yaw_orientation)
        return self._template.fill(values)


_CLOCK = Template(Clock(), ('clock.sec', 'clock.nanosec'))


def clock_bytes(stamp_ns: int) -> bytes:
    """Return a serialized rosgraph_msgs/Clock."""
    return _CLOCK.fill((stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000))


_TORQUES = Template(JointState(name=list(WHEEL_JOINTS), effort=[0.0, 0.0]),
                    _STAMP + ('effort[0]', 'effort[1]'))


def wheel_torques_bytes(torques, stamp_ns: int) -> bytes:
    """Return a serialized wheel_torques command: efforts [T_L, T_R] named by joint."""
    return _TORQUES.fill(_stamped(stamp_ns, (float(torques[0]), float(torques[1]))))


def reset_event_msg(stamp_ns: int, frame_id: str) -> Header:
    """Return the sim_reset event: the simulation time from which the reset state holds."""
    return Header(stamp=stamp_from_nanoseconds(stamp_ns), frame_id=frame_id)


def paused_msg(paused: bool) -> Bool:
    """Return the sim_paused state."""
    return Bool(data=bool(paused))


DIAGNOSTIC_LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
                     'error': DiagnosticStatus.ERROR}
SIMULATION_HARDWARE_ID = 'twbmr_sim'
"""The ``hardware_id`` of the simulator's status of each robot on /diagnostics."""


class Status(NamedTuple):
    """One diagnostic_msgs/DiagnosticStatus, as `diagnostics_msg` takes it."""

    name: str
    hardware_id: str
    level: str
    """'ok', 'warn', 'error' or 'stale'."""
    message: str
    values: dict
    """Key to value, both str."""


def diagnostics_msg(stamp_ns: int, statuses) -> DiagnosticArray:
    """
    Return a diagnostic_msgs/DiagnosticArray.

    Parameters
    ----------
    stamp_ns : int
        Its stamp (ns).
    statuses : sequence of tuple
        ``(name, hardware_id, level, message, values)``: ``level`` one of 'ok', 'warn',
        'error', ``values`` a mapping of str to str.

    """
    msg = DiagnosticArray(status=[
        DiagnosticStatus(name=name, hardware_id=hardware_id, level=DIAGNOSTIC_LEVELS[level],
                         message=message,
                         values=[KeyValue(key=k, value=v) for k, v in values.items()])
        for name, hardware_id, level, message, values in statuses])
    msg.header.stamp = stamp_from_nanoseconds(stamp_ns)
    return msg


def diagnostic_statuses(data) -> Tuple[Status, ...]:
    """Return the statuses of a serialized diagnostic_msgs/DiagnosticArray."""
    levels = {ord(value): name for name, value in DIAGNOSTIC_LEVELS.items()}
    levels[ord(DiagnosticStatus.STALE)] = 'stale'
    try:
        msg = deserialize_message(data, DiagnosticArray)
    except Exception as error:      # noqa: B902 - rclpy raises several types for bad bytes
        raise MalformedMessageError(f'diagnostics: not a DiagnosticArray ({error})') from None
    return tuple(Status(status.name, status.hardware_id,
                        levels.get(ord(status.level), str(ord(status.level))), status.message,
                        {kv.key: kv.value for kv in status.values})
                 for status in msg.status)


def description_msg(urdf: str) -> String:
    """Return the robot_description message."""
    return String(data=urdf)


# ---- what the nodes read (serialized messages) ---------------------------------------------

def _reader(data, what: str) -> CdrReader:
    try:
        return CdrReader(data)
    except CdrError as err:
        raise MalformedMessageError(f'{what}: {err}') from None


def imu_sample(data) -> ImuSample:
    """
    Read a serialized sensor_msgs/Imu.

    Raises
    ------
    MalformedMessageError
        Bytes that are not an Imu, a zero orientation, or a non-finite field.

    """
    reader = _reader(data, 'imu')
    try:
        stamp_ns, frame_id = reader.header()
        orientation = reader.doubles(4)
        covariance = reader.doubles(9)
        rates = reader.doubles(3)
        reader.doubles(9)
        acceleration = reader.doubles(3)
    except CdrError as err:
        raise MalformedMessageError(f'imu: {err}') from None
    known = covariance[0] != -1.0
    if not all(math.isfinite(v) for v in rates + acceleration + (orientation if known else ())):
        raise MalformedMessageError(f'imu: non-finite value in {orientation + rates}')
    sample = ImuSample(stamp_ns, frame_id, orientation, known, rates, acceleration)
    if known:
        try:
            sample.measurement
        except InvalidImuError as err:
            raise MalformedMessageError(f'imu: {err}') from None
    return sample


def odometry_sample(data) -> OdometrySample:
    """
    Read a serialized nav_msgs/Odometry: stamp, position, forward speed and yaw rate.

    Raises
    ------
    NonFiniteValueError
        If the twist is not finite.
    MalformedMessageError
        Bytes that are not an Odometry.

    """
    reader = _reader(data, 'odom')
    try:
        stamp_ns, _ = reader.header()
        reader.string()
        x, y = reader.doubles(7)[:2]
        reader.doubles(36)
        linear, angular = reader.doubles(3), reader.doubles(3)
    except CdrError as err:
        raise MalformedMessageError(f'odom: {err}') from None
    v, w = linear[0], angular[2]
    if not (math.isfinite(v) and math.isfinite(w)):
        raise NonFiniteValueError(f'odom: non-finite twist (linear.x = {v}, angular.z = {w})')
    return OdometrySample(stamp_ns, (x, y), v, w)


class JointStateSample(NamedTuple):
    """One joint_states message as core values."""

    stamp_ns: int
    """Header stamp (ns)."""
    names: Tuple[str, ...]
    """Joint names."""
    positions: Tuple[float, ...]
    """Positions (rad)."""
    velocities: Tuple[float, ...]
    """Rates (rad/s)."""
    efforts: Tuple[float, ...]
    """Efforts (N m)."""


def joint_state_sample(data, what: str = 'joint_states') -> JointStateSample:
    """
    Read a serialized sensor_msgs/JointState.

    Raises
    ------
    MalformedMessageError
        Bytes that are not a JointState.

    """
    reader = _reader(data, what)
    try:
        stamp_ns, _ = reader.header()
        return JointStateSample(stamp_ns, reader.string_sequence(), reader.double_sequence(),
                                reader.double_sequence(), reader.double_sequence())
    except CdrError as err:
        raise MalformedMessageError(f'{what}: {err}') from None


def wheel_efforts(names: Sequence[str], efforts: Sequence[float], what: str = 'wheel_torques'):
    """
    Return ``(left, right)`` efforts of a JointState's names and efforts.

    ``efforts`` are matched to ``left_wheel_joint``/``right_wheel_joint`` by ``names``, or
    taken as ``[left, right]`` when ``names`` is empty.

    Raises
    ------
    MalformedMessageError
        Wrong lengths, duplicate, missing or unknown names.
    NonFiniteValueError
        A NaN or infinite effort.

    """
    names, efforts = list(names), list(efforts)
    if not names:
        if len(efforts) != 2:
            raise MalformedMessageError(
                f'{what}: effort must hold [left, right] (2 values) when name is empty, '
                f'got {len(efforts)}')
        left, right = efforts
    else:
        if len(names) != len(efforts):
            raise MalformedMessageError(
                f'{what}: name has {len(names)} entries but effort has {len(efforts)}')
        if len(set(names)) != len(names):
            raise MalformedMessageError(f'{what}: duplicate joint names {names}')
        unknown = [n for n in names if n not in WHEEL_JOINTS]
        if unknown:
            raise MalformedMessageError(
                f'{what}: unknown joint name(s) {unknown}; expected {list(WHEEL_JOINTS)}')
        by_name = dict(zip(names, efforts))
        missing = [n for n in WHEEL_JOINTS if n not in by_name]
        if missing:
            raise MalformedMessageError(f'{what}: missing joint(s) {missing}')
        left, right = by_name[LEFT_WHEEL_JOINT], by_name[RIGHT_WHEEL_JOINT]
    for name, value in ((LEFT_WHEEL_JOINT, left), (RIGHT_WHEEL_JOINT, right)):
        if not math.isfinite(value):
            raise NonFiniteValueError(f'{what}: effort of {name} is {value}')
    return float(left), float(right)


def wheel_torques_sample(data, what: str = 'wheel_torques') -> Tuple[int, Tuple[float, float]]:
    """
    Read a serialized wheel_torques (or disturbance_torques) JointState: stamp and efforts.

    Raises
    ------
    MessageError
        As `joint_state_sample` and `wheel_efforts`.

    """
    sample = joint_state_sample(data, what)
    return sample.stamp_ns, wheel_efforts(sample.names, sample.efforts, what)


def reset_event_stamp(data) -> int:
    """
    Read a serialized sim_reset event (std_msgs/Header): the stamp from which it holds (ns).

    Raises
    ------
    MalformedMessageError
        Bytes that are not a Header.

    """
    reader = _reader(data, 'sim_reset')
    try:
        return reader.header()[0]
    except CdrError as err:
        raise MalformedMessageError(f'sim_reset: {err}') from None


def paused_state(data) -> bool:
    """Read a serialized sim_paused (std_msgs/Bool); a malformed one reads as False."""
    return bool(data[4]) if len(data) > 4 else False


def twist_command(data, stamped: bool) -> Tuple[Optional[int], float, float]:
    """
    Read a serialized cmd_vel: ``(stamp [ns] or None, linear.x [m/s], angular.z [rad/s])``.

    Parameters
    ----------
    data : bytes
        A serialized geometry_msgs/TwistStamped (``stamped``) or geometry_msgs/Twist.
    stamped : bool
        Which of the two.

    Raises
    ------
    NonFiniteValueError
        If either field is NaN or infinite.
    MalformedMessageError
        Bytes of another type.

    """
    reader = _reader(data, 'cmd_vel')
    try:
        stamp_ns = reader.header()[0] if stamped else None
        linear, angular = reader.doubles(3), reader.doubles(3)
    except CdrError as err:
        raise MalformedMessageError(f'cmd_vel: {err}') from None
    v, w = linear[0], angular[2]
    if not (math.isfinite(v) and math.isfinite(w)):
        raise NonFiniteValueError(
            f'cmd_vel: linear.x = {v} and angular.z = {w} must both be finite')
    return stamp_ns, float(v), float(w)


def cmd_vel_msg(linear: float, angular: float, stamp_ns: Optional[int] = None,
                frame_id: str = 'base_link'):
    """
    Return a cmd_vel: a geometry_msgs/Twist, or a TwistStamped when ``stamp_ns`` is given.

    Parameters
    ----------
    linear, angular : float
        ``linear.x`` (m/s) and ``angular.z`` (rad/s).
    stamp_ns : int, optional
        The header stamp (ns of the sender's clock); None for a plain Twist.
    frame_id : str
        The header frame of a TwistStamped.

    """
    twist = Twist()
    twist.linear.x, twist.angular.z = float(linear), float(angular)
    if stamp_ns is None:
        return twist
    msg = TwistStamped()
    msg.header.stamp = stamp_from_nanoseconds(stamp_ns)
    msg.header.frame_id = frame_id
    msg.twist = twist
    return msg


def wheel_rates_sample(data) -> WheelRatesSample:
    """
    Read the wheel rates of a serialized sensor_msgs/JointState (joints matched by name).

    Raises
    ------
    MalformedMessageError
        Bytes that are not a JointState, or without both wheel joints and their velocities.
    NonFiniteValueError
        A NaN or infinite wheel rate.

    """
    sample = joint_state_sample(data)
    by_name = dict(zip(sample.names, sample.velocities))
    if len(sample.velocities) != len(sample.names) or any(
            name not in by_name for name in WHEEL_JOINTS):
        raise MalformedMessageError(
            f'joint_states: needs the velocities of {list(WHEEL_JOINTS)}, got names '
            f'{list(sample.names)} and {len(sample.velocities)} velocities')
    left, right = by_name[LEFT_WHEEL_JOINT], by_name[RIGHT_WHEEL_JOINT]
    if not (math.isfinite(left) and math.isfinite(right)):
        raise NonFiniteValueError(f'joint_states: non-finite wheel rates ({left}, {right})')
    return WheelRatesSample(sample.stamp_ns, (float(left), float(right)))
