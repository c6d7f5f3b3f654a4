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
from twbmr_ros.core.view_state import (follow_camera, PLOT_PERIOD, PLOT_STEP, PLOTS, robot_name,
                                       RobotView, RTF_SPAN, thin, TRAIL, TRAIL_PIECE,
                                       trail_pieces, ViewState, WINDOW, yaw_of)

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


def joined(pieces):
    """Return the path the trail's pieces draw (each piece starts where the one before ended)."""
    ordered = [pieces[index] for index in sorted(pieces)]
    for before, after in zip(ordered, ordered[1:]):
        np.testing.assert_array_equal(after[0], before[-1])
    return np.concatenate([ordered[0]] + [piece[1:] for piece in ordered[1:]])


def test_the_trail_is_the_path_of_the_last_seconds_on_the_circle():
    robot = RobotView('')
    drive(robot, 8.0, v=0.5, w=0.5)
    points = joined(trail_pieces(robot.trail, TRAIL_PIECE))
    assert len(points) == len(robot.trail)
    np.testing.assert_array_equal(points[:, :2], np.array(robot.trail)[:, 1:])
    assert points.shape[1] == 3 and np.all(points[:, 2] == 0.0)
    # every point on the circle of radius v / w = 1 m about (0, 1)
    np.testing.assert_allclose(np.hypot(points[:, 0], points[:, 1] - 1.0), 1.0, atol=1e-9)
    times = np.array([entry[0] for entry in robot.trail])
    assert times[-1] - times[0] <= TRAIL
    assert robot.pose[2] == pytest.approx(0.5 * robot.time)
    assert robot.time - times[-1] < PLOT_PERIOD


def test_the_trail_moving_on_changes_only_its_newest_and_oldest_pieces():
    robot = RobotView('')
    drive(robot, 8.0, v=0.5, w=0.5)
    before = trail_pieces(robot.trail, TRAIL_PIECE)
    drive(robot, 0.3, v=0.5, w=0.5, start=robot.time + 1.0 / 200.0)
    after = trail_pieces(robot.trail, TRAIL_PIECE)
    # each piece is its span of time: the samples of [i, i + 1) pieces, and the join
    for index, piece in after.items():
        times = [t for t, _, _ in robot.trail if math.floor(t / TRAIL_PIECE) == index]
        assert len(piece) - len(times) in (0, 1)
    same = [index for index in after if index in before
            and np.array_equal(after[index], before[index])]
    assert sorted(set(after) - set(same)) in ([min(after), max(after)], [max(after)])
    assert len(same) >= TRAIL / TRAIL_PIECE - 2


def test_a_thinned_plot_keeps_its_points_as_the_window_moves_on():
    robot = RobotView('r1')
    drive(robot, 15.0)
    t, pitch = robot.plot('pitch', PLOT_STEP)
    every_t, _ = robot.plot('pitch')
    assert len(t) <= WINDOW / PLOT_STEP + 2 and len(every_t) > 2 * len(t)
    assert t[-1] == every_t[-1]                     # the newest is drawn
    # one point per step of time (the first of each), and the newest
    np.testing.assert_array_equal(np.unique(np.floor(t[:-1] / PLOT_STEP)),
                                  np.floor(t[:-1] / PLOT_STEP))
    np.testing.assert_allclose(pitch, np.degrees(0.1 * np.sin(t)), atol=1e-9)
    drive(robot, 0.5, start=robot.time + 1.0 / 200.0)
    later, _ = robot.plot('pitch', PLOT_STEP)
    # the points of before still in the window are drawn again (a plot that does not crawl)
    kept = t[:-1][t[:-1] >= later[0]]
    assert np.isin(kept, later).all()
    assert np.array_equal(thin(np.arange(5.0), 0.0), np.arange(5))


@pytest.mark.parametrize('moves', [[(0.3, 0.0)], [(0.1, 0.2), (-0.4, 0.05), (1.0, -2.0)]])
def test_the_camera_follows_the_robot_and_keeps_the_users_view(moves):
    camera, robot = np.array([1.6, -1.6, 0.9]), np.array([0.2, 0.1])
    start_offset = camera - np.r_[robot, 0.0]
    for dx, dy in moves:
        moved = robot + (dx, dy)
        camera = follow_camera(camera, robot, moved)
        robot = moved
        # where the robot is seen from the camera does not change: the same offset, and the
        # same height (the view rotates and zooms only when the user does)
        np.testing.assert_allclose(camera - np.r_[robot, 0.0], start_offset, atol=1e-12)
    np.testing.assert_allclose(follow_camera(camera, robot, robot), camera)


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
