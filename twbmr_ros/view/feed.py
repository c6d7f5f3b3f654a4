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

"""Serialized messages (as received raw, or as a bag stores them) into the view's state."""

import math
import struct
from typing import Optional

from ..core.view_state import robot_name, ViewState, yaw_of
from ..ros.cdr import CdrError, CdrReader, first_stamp_ns
from ..ros.conversions import joint_state_sample, MessageError, twist_command

__all__ = ['FEEDS', 'feed', 'odometry_pose', 'page_status', 'robot_of', 'string_data']

FEEDS = {
    'odom': 'nav_msgs/msg/Odometry',
    'joint_states': 'sensor_msgs/msg/JointState',
    'cmd_vel': 'geometry_msgs/msg/Twist',
    'robot_description': 'std_msgs/msg/String',
}
"""The per-robot topics (their last name) the page is drawn from, with their types (cmd_vel
may be geometry_msgs/msg/TwistStamped as well)."""
STAMPED_CMD_VEL = 'geometry_msgs/msg/TwistStamped'
CLOCK = 'rosgraph_msgs/msg/Clock'


def robot_of(topic: str) -> Optional[tuple]:
    """Return ``(robot, leaf)`` of a per-robot topic of `FEEDS`, or None."""
    for leaf in FEEDS:
        name = robot_name(topic, leaf)
        if name is not None:
            return name, leaf
    return None


def odometry_pose(data) -> tuple:
    """
    Read a serialized nav_msgs/Odometry: ``(stamp [ns], x, y, yaw, v, w)``.

    Position (m) and yaw (rad) in its frame, v = twist.linear.x (m/s), w = twist.angular.z
    (rad/s).

    Raises
    ------
    MessageError
        Bytes that are not an Odometry.

    """
    try:
        reader = CdrReader(data)
        stamp_ns, _ = reader.header()
        reader.string()
        x, y, _, qx, qy, qz, qw = reader.doubles(7)
        reader.doubles(36)
        linear, angular = reader.doubles(3), reader.doubles(3)
    except CdrError as err:
        raise MessageError(f'odom: {err}') from None
    return stamp_ns, x, y, yaw_of(qx, qy, qz, qw), linear[0], angular[2]


def string_data(data) -> str:
    """Read a serialized std_msgs/String."""
    try:
        return CdrReader(data).string()
    except CdrError as err:
        raise MessageError(f'robot_description: {err}') from None


def feed(state: ViewState, topic: str, type_name: str, data, wall: float) -> bool:
    """
    Give one serialized message to the state; return False if it is not one it draws.

    Parameters
    ----------
    state : ViewState
        What the page draws.
    topic, type_name : str
        Where it came from: ``/clock``, or a robot's topic of `FEEDS`.
    data : bytes
        The serialized message (CDR).
    wall : float
        When it was received (s, a monotonic clock; for the real-time factor).

    Raises
    ------
    MessageError
        A malformed message, one of another type than its topic's, or one whose pose or
        joint positions are not finite (the caller says it, throttled).

    """
    if topic == '/clock':
        _expect(topic, type_name, (CLOCK,))
        try:
            state.on_clock(first_stamp_ns(data) * 1e-9, wall)
        except (CdrError, IndexError, ValueError, struct.error) as err:
            raise MessageError(f'/clock: {err}') from None
        return True
    found = robot_of(topic)
    if found is None:
        return False
    name, leaf = found
    _expect(topic, type_name, (FEEDS[leaf], STAMPED_CMD_VEL) if leaf == 'cmd_vel'
            else (FEEDS[leaf],))
    if leaf == 'odom':
        stamp_ns, x, y, yaw, v, w = odometry_pose(data)
        if not all(map(math.isfinite, (x, y, yaw, v, w))):
            raise MessageError(f'odom: a pose or twist that is not finite (x {x}, y {y}, '
                               f'yaw {yaw}, v {v}, w {w})')
        state.robot(name).on_odom(stamp_ns * 1e-9, x, y, yaw, v, w)
    elif leaf == 'joint_states':
        sample = joint_state_sample(data)
        if not all(map(math.isfinite, sample.positions)):
            raise MessageError(f'joint_states: a position that is not finite '
                               f'({dict(zip(sample.names, sample.positions))})')
        state.robot(name).on_joints(sample.names, sample.positions, sample.efforts)
    elif leaf == 'cmd_vel':
        _, v, w = twist_command(data, type_name == STAMPED_CMD_VEL)
        state.robot(name).on_command(v, w)
    else:
        state.robot(name).description = string_data(data)
    return True


def _expect(topic: str, type_name: str, types: tuple) -> None:
    """Raise `MessageError` unless a message of ``topic`` has one of the types it is drawn from."""
    if type_name not in types:
        raise MessageError(f'a {type_name}, not the {" or ".join(types)} the page draws '
                           f'{topic} from')


def page_status(drawn: int, not_drawn: dict, example: str, robots: int,
                suppressed: int) -> tuple:
    """
    Return the view's status on /diagnostics: ``(level, message, values)``.

    Parameters
    ----------
    drawn : int
        Messages given to the page.
    not_drawn : dict
        Messages it could not draw, by topic.
    example : str
        Which of them, and why it was not drawn ('the newest: ...').
    robots, suppressed : int
        Robots drawn; repeated log lines suppressed.

    """
    rejected = sum(not_drawn.values())
    values = {'messages_drawn': str(drawn), 'messages_not_drawn': str(rejected),
              'robots': str(robots), 'log_lines_suppressed': str(suppressed)}
    values.update((f'not_drawn {topic}', str(count)) for topic, count in sorted(
        not_drawn.items()))
    message = (f'{rejected} messages not drawn; {example}' if rejected
               else f'drawing {robots} robots')
    return ('warn' if rejected else 'ok'), message, values
