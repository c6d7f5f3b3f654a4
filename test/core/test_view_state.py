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

"""The view's state, fed as the live node and the replay feed it: no ROS, no browser."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from twbmr_ros.core.physics.description import (BODY_PITCH_JOINT, LEFT_WHEEL_JOINT,
                                                RIGHT_WHEEL_JOINT)
from twbmr_ros.core.view_state import (PLOT_PERIOD, PLOTS, robot_name, RobotView, RTF_SPAN,
                                       TRAIL, ViewState, WINDOW, yaw_of)

JOINTS = (BODY_PITCH_JOINT, LEFT_WHEEL_JOINT, RIGHT_WHEEL_JOINT)


def test_robots_are_named_by_the_namespace_of_their_odom():
    assert robot_name('/odom') == ''
    assert robot_name('/r1/odom') == 'r1'
    assert robot_name('/fleet/r2/odom') == 'fleet/r2'
    assert robot_name('/r1/wheel_odom') is None
    assert robot_name('/r1/joint_states', 'joint_states') == 'r1'


@pytest.mark.parametrize('yaw', [0.0, 0.3, -2.0, 3.1])
def test_yaw_of_a_quaternion_is_scipys_z_angle(yaw):
    qx, qy, qz, qw = Rotation.from_euler('zyx', [yaw, 0.0, 0.0]).as_quat()
    assert yaw_of(qx, qy, qz, qw) == pytest.approx(yaw, abs=1e-12)
    # a pitched body's orientation Rz(psi) Ry(theta) (the imu's) keeps its yaw
    qx, qy, qz, qw = Rotation.from_euler('ZY', [yaw, 0.4]).as_quat()
    assert yaw_of(qx, qy, qz, qw) == pytest.approx(yaw, abs=1e-12)


def drive(robot, seconds, rate=200.0, v=0.5, w=0.2, start=0.0):
    """Feed a robot that drives on a circle at (v, w), pitch sin(t) (joint_states + odom)."""
    for k in range(int(round(seconds * rate))):
        t = start + k / rate
        yaw = w * t
        x, y = v / w * math.sin(yaw), v / w * (1.0 - math.cos(yaw))
        robot.on_joints(JOINTS, (0.1 * math.sin(t), 2.0 * t, 2.1 * t), (0.0, 1.0 + t, -t))
        robot.on_odom(t, x, y, yaw, v, w)


def test_plots_keep_the_last_window_at_most_one_sample_per_period():
    robot = RobotView('r1')
    robot.on_command(0.5, 0.2)
    drive(robot, 15.0)
    t, pitch = robot.plot('pitch')
    assert t[-1] - t[0] <= WINDOW and t[-1] - t[0] > WINDOW - 2 * PLOT_PERIOD
    assert np.all(np.diff(t) >= PLOT_PERIOD - 1e-9)
    np.testing.assert_allclose(pitch, np.degrees(0.1 * np.sin(t)), atol=1e-9)
    t, v, v_command = robot.plot('speed')
    assert np.all(v == 0.5) and np.all(v_command == 0.5)
    t, left, right = robot.plot('torques')
    np.testing.assert_allclose(left, 1.0 + t)
    np.testing.assert_allclose(right, -t)
    assert set(PLOTS) == {'pitch', 'speed', 'yaw_rate', 'torques'}
    for name, (_, series) in PLOTS.items():
        assert len(robot.plot(name)) == len(series) + 1
    with pytest.raises(KeyError, match='no plot'):
        robot.plot('altitude')


def test_the_trail_is_the_path_of_the_last_seconds_on_the_circle():
    robot = RobotView('')
    drive(robot, 8.0, v=0.5, w=0.5)
    points = robot.trail_points()
    assert points.shape[1] == 3 and np.all(points[:, 2] == 0.0)
    # every point on the circle of radius v / w = 1 m about (0, 1)
    np.testing.assert_allclose(np.hypot(points[:, 0], points[:, 1] - 1.0), 1.0, atol=1e-9)
    times = np.array([entry[0] for entry in robot.trail])
    assert times[-1] - times[0] <= TRAIL
    assert robot.pose[2] == pytest.approx(0.5 * robot.time)
    assert robot.time - times[-1] < PLOT_PERIOD


def test_time_going_back_clears_the_plots_and_the_trail():
    robot = RobotView('r1')
    drive(robot, 3.0)
    drive(robot, 1.0, start=0.5)
    t, _ = robot.plot('pitch')
    assert t[0] >= 0.5 and t[-1] < 1.5


def test_upright_until_the_pitch_reaches_the_ground():
    robot = RobotView('r1')
    assert not robot.fallen
    robot.on_joints((BODY_PITCH_JOINT,), (1.5,), ())
    assert not robot.fallen and robot.pitch == 1.5
    robot.on_joints((BODY_PITCH_JOINT,), (-0.5 * math.pi,), ())
    assert robot.fallen


def test_the_real_time_factor_is_simulation_over_wall_time():
    state = ViewState()
    assert math.isnan(state.real_time_factor(0.0))
    for k in range(100):
        state.on_clock(0.02 * k, 100.0 + 0.01 * k)      # 2 s of simulation per wall s
    assert state.real_time_factor(100.99) == pytest.approx(2.0)
    assert state.sim_time == pytest.approx(1.98)
    # a paused simulation (no /clock) reads 0 once its newest /clock is old
    assert state.real_time_factor(100.99 + RTF_SPAN) == 0.0
    state.on_clock(0.0, 200.0)                           # a new run
    assert math.isnan(state.real_time_factor(200.0))
    assert set(state.robots) == set()
    assert state.robot('r2') is state.robot('r2') and set(state.robots) == {'r2'}
