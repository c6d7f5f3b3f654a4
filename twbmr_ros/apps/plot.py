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

"""Read a recorded rosbag2 directory with rosbags and plot pitch, speed, yaw rate and torques."""

import math
from pathlib import Path

from ..ros.cdr import CdrReader
from ..ros.conversions import (BODY_PITCH_JOINT, diagnostic_statuses, imu_sample,
                               joint_state_sample, odometry_sample, SIMULATION_HARDWARE_ID,
                               twist_command)


def read_bag(path):
    """
    Return the time series of a bag recorded from the simulator and the controller.

    Returns
    -------
    dict
        Lists keyed by series: ``t_imu``; ``t_odom, v, w, x, y, z`` (z: the height on a
        sloped ground, 0 on the flat floor); ``t_joint, pitch,
        torque_left, torque_right``; ``t_cmd, cmd_v, cmd_w``; ``t_diag, wheel_slips,
        wheel_slipping`` (the simulator's /diagnostics of a robot whose wheels may slip: the
        slips begun so far, whether a wheel slips now) (times in s, from header stamps where
        the message has one, else the bag's receive time).  The pitch is the
        body_pitch_joint of joint_states, the true pitch whatever the IMU reports (an IMU
        without orientation, or a noisy one).

    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    keys = ('t_imu', 't_odom', 'v', 'w', 'x', 'y', 'z', 't_joint', 'torque_left',
            'torque_right', 'pitch', 't_cmd', 'cmd_v', 'cmd_w', 't_clock', 't_diag',
            'wheel_slips', 'wheel_slipping')
    series = {key: [] for key in keys}
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, stamp_ns, raw in reader.messages():
            topic = connection.topic
            if topic == '/imu':
                series['t_imu'].append(imu_sample(raw).stamp_ns * 1e-9)
            elif topic == '/odom':
                odom = odometry_sample(raw)
                series['t_odom'].append(odom.stamp_ns * 1e-9)
                series['v'].append(odom.velocity)
                series['w'].append(odom.yaw_rate)
                series['x'].append(odom.position[0])
                series['y'].append(odom.position[1])
                series['z'].append(odom_height(raw))
            elif topic == '/joint_states':
                joints = joint_state_sample(raw)
                series['t_joint'].append(joints.stamp_ns * 1e-9)
                series['torque_left'].append(joints.efforts[0])
                series['torque_right'].append(joints.efforts[1])
                positions = dict(zip(joints.names, joints.positions))
                series['pitch'].append(positions.get(BODY_PITCH_JOINT, math.nan))
            elif topic == '/cmd_vel':
                _, v, w = twist_command(raw, stamped=connection.msgtype.endswith('Stamped'))
                series['t_cmd'].append(stamp_ns * 1e-9)
                series['cmd_v'].append(v)
                series['cmd_w'].append(w)
            elif topic == '/clock':
                series['t_clock'].append(CdrReader(raw).stamp_ns() * 1e-9)
            elif topic == '/diagnostics':
                for status in diagnostic_statuses(raw):
                    if (status.hardware_id == SIMULATION_HARDWARE_ID
                            and 'wheel_slips' in status.values):
                        series['t_diag'].append(CdrReader(raw).stamp_ns() * 1e-9)
                        series['wheel_slips'].append(int(status.values['wheel_slips']))
                        series['wheel_slipping'].append(
                            status.values['wheel_slipping'] != 'none')
    return series


def slip_intervals(series):
    """
    Return the intervals ``(t_from, t_to)`` (s) in which the simulator saw a wheel slip.

    From its /diagnostics (one status a second): an interval between two statuses in which
    a slip began (``wheel_slips`` grew) or at whose end a wheel slipped; adjacent ones
    joined.  Empty where the wheels never slip (no such status).
    """
    intervals = []
    times, counts, now = series['t_diag'], series['wheel_slips'], series['wheel_slipping']
    for k in range(1, len(times)):
        if counts[k] > counts[k - 1] or now[k]:
            if intervals and intervals[-1][1] == times[k - 1]:
                intervals[-1] = (intervals[-1][0], times[k])
            else:
                intervals.append((times[k - 1], times[k]))
    return intervals


def odom_height(raw) -> float:
    """Return pose.pose.position.z (m) of a serialized nav_msgs/Odometry."""
    reader = CdrReader(raw)
    reader.header()
    reader.string()
    return reader.doubles(7)[2]


def plot_series(series, png_path, title='twbmr_ros'):
    """Write a PNG: pitch, speed, yaw rate and wheel torques against time, and the x-y path."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    figure = plt.figure(figsize=(12, 8))
    grid = figure.add_gridspec(4, 2, width_ratios=(2, 1))
    axes = [figure.add_subplot(grid[i, 0]) for i in range(4)]
    for axis in axes[1:]:
        axis.sharex(axes[0])
    axes[0].plot(series['t_joint'], series['pitch'], color='tab:red')
    axes[0].set_ylabel('pitch (rad)')
    axes[1].plot(series['t_odom'], series['v'], label='speed')
    axes[1].step(series['t_cmd'], series['cmd_v'], where='post', color='gray', ls='--',
                 label='cmd_vel')
    axes[1].set_ylabel('v (m/s)')
    axes[1].legend(loc='upper right', fontsize=8)
    axes[2].plot(series['t_odom'], series['w'], label='yaw rate')
    axes[2].step(series['t_cmd'], series['cmd_w'], where='post', color='gray', ls='--',
                 label='cmd_vel')
    axes[2].set_ylabel('yaw rate (rad/s)')
    axes[2].legend(loc='upper right', fontsize=8)
    axes[3].plot(series['t_joint'], series['torque_left'], label='left')
    axes[3].plot(series['t_joint'], series['torque_right'], label='right')
    axes[3].set_ylabel('torque (N m)')
    axes[3].set_xlabel('simulation time (s)')
    axes[3].legend(loc='upper right', fontsize=8)
    for axis in axes:
        axis.grid(True, alpha=0.3)
    slipped = slip_intervals(series)
    for k, (start, end) in enumerate(slipped):
        for axis in axes:
            axis.axvspan(start, end, color='tab:orange', alpha=0.2,
                         label='wheel slip' if k == 0 and axis is axes[0] else None)
    if slipped:
        axes[0].legend(loc='upper right', fontsize=8)
    path = figure.add_subplot(grid[:, 1])
    path.plot(series['x'], series['y'])
    heights = series.get('z', ())
    if any(heights):       # on a slope: the path coloured by the height on the plane
        shown = path.scatter(series['x'], series['y'], c=heights, s=4, cmap='viridis')
        figure.colorbar(shown, ax=path, label='height z on the slope (m)')
    if series['x']:
        path.plot(series['x'][0], series['y'][0], 'go', label='start')
        path.plot(series['x'][-1], series['y'][-1], 'rs', label='end')
        path.legend(fontsize=8)
    path.set_aspect('equal', adjustable='datalim')
    path.set_xlabel('x (m)')
    path.set_ylabel('y (m)')
    path.set_title('path in odom')
    path.grid(True, alpha=0.3)
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(png_path, dpi=100)
    plt.close(figure)


def summary(series):
    """Return the worst |pitch| (rad), the duration (s), the distance travelled (m), the slips."""
    worst = max((abs(p) for p in series['pitch']), default=math.nan)
    duration = series['t_odom'][-1] - series['t_odom'][0] if series['t_odom'] else 0.0
    distance = sum(math.hypot(x1 - x0, y1 - y0) for x0, y0, x1, y1 in zip(
        series['x'], series['y'], series['x'][1:], series['y'][1:]))
    return {'worst_pitch': worst, 'duration': duration, 'distance': distance,
            'wheel_slips': series['wheel_slips'][-1] if series['wheel_slips'] else None}
