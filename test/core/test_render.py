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

"""The frames of twbmr_ros.core.render: the robot where the state puts it, as it pitches."""

import math
import subprocess
import sys

import numpy as np
import pytest

from twbmr_ros.core.physics.description import BODY_MATERIAL
from twbmr_ros.core.physics.model import State
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.render import (Camera, frame_config, GRID_SPACING, Renderer, RenderError,
                                   tile, tile_grid)

pytest.importorskip('matplotlib')

ROBOT = RobotParams()


def body_pixels(frame):
    """Return the (column, row) of the pixels of the body's colour (blue, lit or shaded)."""
    rgb = frame.astype(int)
    blue = (rgb[..., 2] - rgb[..., 0] > 40) & (rgb[..., 2] > 80)
    rows, columns = np.nonzero(blue)
    return np.stack((columns, rows), axis=1).astype(float)


def top_edge_slope(frame):
    """Return the slope (rows down per column right) of the body's top edge, a line fit."""
    pixels = body_pixels(frame)
    columns = np.unique(pixels[:, 0])
    tops = np.array([pixels[pixels[:, 0] == c, 1].min() for c in columns])
    inner = slice(len(columns) // 5, len(columns) - len(columns) // 5)     # not the corners
    return np.polyfit(columns[inner], tops[inner], 1)[0]


def test_a_frame_is_uint8_rgb_of_the_size_asked_with_the_body_in_its_colour():
    frame = Renderer(frame_config(320, 200)).render(ROBOT, State())
    assert frame.shape == (200, 320, 3) and frame.dtype == np.uint8
    pixels = body_pixels(frame)
    assert len(pixels) > 300
    colour = frame[pixels[:, 1].astype(int), pixels[:, 0].astype(int)].astype(float) / 255.0
    # Lit or shaded, the body keeps its material's hue: the same ratios of its channels.
    r, g, b = BODY_MATERIAL[1][:3]
    assert np.allclose(np.median(colour[:, 0] / colour[:, 2]), r / b, atol=0.06)
    assert np.allclose(np.median(colour[:, 1] / colour[:, 2]), g / b, atol=0.06)


@pytest.mark.parametrize('pitch', [-0.5, -0.2, 0.0, 0.15, 0.4])
def test_the_side_view_shows_the_pitch_as_the_body_leans(pitch):
    renderer = Renderer(frame_config(480, 360, camera='side'))
    for yaw in (0.0, 2.0):          # the side camera turns with the robot
        frame = renderer.render(ROBOT, State(pitch=pitch, yaw=yaw, x_c=1.0, y_c=-0.5))
        # The box's top edge is at right angles to its axis: its slope (image rows point
        # down, columns forward) is tan(pitch) for a body leaning forward by pitch.
        assert math.atan(top_edge_slope(frame)) == pytest.approx(pitch, abs=0.03)
        # Leaning forward moves the body's pixels forward of the axle (to the right).
        middle = np.mean(body_pixels(frame)[:, 0]) - 240.0
        assert middle * pitch >= 0.0 and (abs(pitch) < 0.1 or abs(middle) > 10.0)


def test_the_body_moves_in_the_picture_as_far_as_the_robot_moves_on_the_ground():
    renderer = Renderer(frame_config(480, 360, camera='side'))
    fixed = (0.0, 0.0)
    columns = {}
    for x in (0.0, 0.3):
        frame = renderer.render(ROBOT, State(x_c=x), target=fixed)
        pixels = body_pixels(frame)
        top = pixels[pixels[:, 1] < pixels[:, 1].min() + 3]     # the box's top edge
        columns[x] = (top[:, 0].min(), top[:, 0].max())
    width = columns[0.0][1] - columns[0.0][0]            # the box's depth r, in pixels
    shift = np.mean(columns[0.3]) - np.mean(columns[0.0])
    # 0.3 m forward is 0.3 / r box depths to the right (the camera looks from the right).
    assert shift / width == pytest.approx(0.3 / ROBOT.wheel_radius, rel=0.05)


def test_the_follow_camera_keeps_the_robot_in_view_where_the_grid_moves_under_it():
    renderer = Renderer(frame_config(320, 240))
    here = renderer.render(ROBOT, State(x_c=2.0, y_c=1.0))
    # A whole grid square further (the wheels' angles unchanged: x is the same) is the
    # same picture; half a square is the same robot on another part of the ground.
    square = renderer.render(ROBOT, State(x_c=2.0 + GRID_SPACING, y_c=1.0 - GRID_SPACING))
    half = renderer.render(ROBOT, State(x_c=2.0 + 0.5 * GRID_SPACING, y_c=1.0))
    assert np.abs(here.astype(int) - square).max() <= 2
    robot, moved = body_pixels(here), body_pixels(half)      # edges blend with the ground
    assert len(moved) == pytest.approx(len(robot), rel=0.02)
    assert np.linalg.norm(moved.mean(axis=0) - robot.mean(axis=0)) < 0.3
    assert np.mean(np.any(here != half, axis=2)) > 0.01
    # From a fixed camera the body is drawn where the state puts it.
    config = frame_config(320, 240)
    for x_c, y_c in ((0.0, 0.0), (0.8, 0.3), (-0.5, -0.6)):
        state = State(x_c=x_c, y_c=y_c, yaw=0.7)
        frame = renderer.render(ROBOT, state, target=(0.0, 0.0))
        camera = Camera(config, ROBOT, state, (0.0, 0.0))
        centre = (x_c, y_c, ROBOT.wheel_radius + ROBOT.pendulum_length)
        expected = camera.project(np.array(centre))
        assert np.linalg.norm(body_pixels(frame).mean(axis=0) - expected) < 6.0


def test_tiles_put_each_frame_in_its_place_of_a_grid():
    assert [tile_grid(k) for k in (1, 2, 3, 4, 5, 9)] == [(1, 1), (1, 2), (2, 2), (2, 2),
                                                          (2, 3), (3, 3)]
    frames = [np.full((50, 40, 3), 10 * i, dtype=np.uint8) for i in range(3)]
    out = tile(frames, 100, 80)
    assert out.shape == (100, 80, 3)
    assert (out[:50, :40] == 0).all() and (out[:50, 40:] == 10).all()
    assert (out[50:, :40] == 20).all() and (out[50:, 40:] > 200).all()     # the sky's


def test_bad_sizes_and_cameras_are_named():
    with pytest.raises(ValueError, match='width must be an integer from 16'):
        frame_config(width=8)
    with pytest.raises(ValueError, match='height must be an integer'):
        frame_config(height=480.0)
    with pytest.raises(ValueError, match="camera must be one of follow, side, got 'top'"):
        frame_config(camera='top')


def test_without_matplotlib_a_renderer_names_the_install_and_the_core_still_imports():
    code = ('import sys; sys.modules["matplotlib"] = None\n'
            'from twbmr_ros.core.render import Renderer, RenderError, frame_config\n'
            'try:\n'
            '    Renderer(frame_config())\n'
            'except RenderError as err:\n'
            '    print(err)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert 'pip install matplotlib' in out and issubclass(RenderError, RuntimeError)
