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
Frames of the scene: the robot as its URDF draws it on a grid, offscreen, as uint8 RGB arrays.

The robot is the one of `twbmr_ros.core.physics.description`: the body a box of
``(BODY_BOX_DEPTH_PER_RADIUS r, BODY_BOX_WIDTH_PER_DISTANCE d, BODY_BOX_HEIGHT_PER_LENGTH l)``
from the axle, pitched about the axle, two cylinders of radius r for the wheels, each turned
by its angle of eq. (6) (a lighter spoke on each shows it), in the colours of the URDF's
materials (`BODY_MATERIAL`, `WHEEL_MATERIAL`, which the browser view uses too), lit by one
fixed light.  The ground is a grid of `GRID_SPACING` squares, so that motion shows against
it.  A pinhole camera looks at a point of the ground (by default under the robot's axle
centre, so that it follows the robot):

- ``'follow'``: from a fixed direction of the world (`FOLLOW_AZIMUTH`, `FOLLOW_ELEVATION`),
  behind and to the right of a robot heading along +x: the robot's travel shows against the
  grid and its yaw as it turns.
- ``'side'``: from the robot's right, level, along its axle: the pitch shows as it is (a
  positive pitch leans the body to the right of the picture, forward).

Drawing is matplotlib's Agg backend (an optional dependency: `Renderer` raises a
`RenderError` naming the install line where it is missing); nothing here imports it until a
`Renderer` is made.  This module never imports rclpy.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np

from .physics.description import (BODY_BOX_DEPTH_PER_RADIUS, BODY_BOX_HEIGHT_PER_LENGTH,
                                  BODY_BOX_WIDTH_PER_DISTANCE, BODY_MATERIAL,
                                  MAX_WHEEL_WIDTH, WHEEL_MATERIAL, WHEEL_WIDTH_PER_DISTANCE)
from .physics.model import State, wheel_angles
from .physics.robot import RobotParams

CAMERAS = ('follow', 'side')
"""The cameras of `FrameConfig.camera`."""
FOLLOW_AZIMUTH = -0.5 * math.pi - 0.6
"""Direction (rad, from +x counter-clockwise) from the target to the ``'follow'`` camera."""
FOLLOW_ELEVATION = 0.3
"""Elevation of the ``'follow'`` camera above the target (rad)."""
FOLLOW_DISTANCE_PER_HEIGHT = 4.5
"""Distance of the ``'follow'`` camera from its target, per robot height (r + 2 l)."""
FOLLOW_FIELD_OF_VIEW = 0.75
"""Vertical field of view of the ``'follow'`` camera (rad)."""
SIDE_DISTANCE_PER_HEIGHT = 9.0
"""Distance of the ``'side'`` camera from its target, per robot height."""
SIDE_FIELD_OF_VIEW = 0.25
"""Vertical field of view of the ``'side'`` camera (rad): nearly orthographic."""
GRID_SPACING = 0.5
"""Side of the ground grid's squares (m)."""
GRID_EXTENT = 8.0
"""The grid is drawn to this distance (m) from the camera's target along x and y."""
WHEEL_SEGMENTS = 24
"""Faces around a wheel's cylinder."""
SKY_COLOUR = (0.93, 0.94, 0.95)
"""RGB of the background above the horizon."""
GROUND_COLOUR = (0.80, 0.79, 0.76)
"""RGB of the ground."""
GRID_COLOUR = (0.52, 0.52, 0.50)
"""RGB of the grid lines."""
SPOKE_COLOUR = (0.62, 0.62, 0.62)
"""RGB of the spoke that shows a wheel's angle."""
LIGHT = (0.35, -0.55, 0.76)
"""Direction towards the light, in the world (normalised at use)."""
AMBIENT = 0.55
"""Brightness of a face turned away from the light (1 facing it)."""
NEAR = 0.05
"""Near clipping distance of the camera (m)."""


class RenderError(RuntimeError):
    """Frames cannot be drawn here (matplotlib is missing); the message names the install."""


@dataclass(frozen=True)
class FrameConfig:
    """The size of a frame and its camera; built by `frame_config`, which checks them."""

    width: int = 640
    """Frame width (pixels)."""
    height: int = 480
    """Frame height (pixels)."""
    camera: str = 'follow'
    """One of `CAMERAS`."""


def frame_config(width: int = 640, height: int = 480, camera: str = 'follow') -> FrameConfig:
    """
    Return a checked `FrameConfig`.

    Parameters
    ----------
    width, height : int
        Frame size (pixels), integers from 16 to 4096.
    camera : str
        ``'follow'`` or ``'side'`` (the module docstring).

    Raises
    ------
    ValueError
        Naming the argument that is wrong.

    """
    for name, value in (('width', width), ('height', height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
                or not 16 <= value <= 4096:
            raise ValueError(f'{name} must be an integer from 16 to 4096 (pixels), got '
                             f'{value!r}')
    if camera not in CAMERAS:
        raise ValueError(f'camera must be one of {", ".join(CAMERAS)}, got {camera!r}')
    return FrameConfig(int(width), int(height), camera)


class Camera:
    """A pinhole camera: where it is, where it looks, its focal length (pixels)."""

    def __init__(self, config: FrameConfig, params: RobotParams, state: State,
                 target: Optional[Tuple[float, float]] = None):
        height = params.wheel_radius + 2.0 * params.pendulum_length
        if target is None:
            x, y = state.x_c, state.y_c
        else:
            x, y = float(target[0]), float(target[1])
        if config.camera == 'follow':
            look = np.array([x, y, 0.45 * height])
            azimuth, elevation = FOLLOW_AZIMUTH, FOLLOW_ELEVATION
            distance, fov = FOLLOW_DISTANCE_PER_HEIGHT * height, FOLLOW_FIELD_OF_VIEW
        else:
            look = np.array([x, y, 0.5 * height])
            azimuth, elevation = state.yaw - 0.5 * math.pi, 0.0
            distance, fov = SIDE_DISTANCE_PER_HEIGHT * height, SIDE_FIELD_OF_VIEW
        toward = np.array([math.cos(elevation) * math.cos(azimuth),
                           math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
        self.position = look + distance * toward
        forward = -toward
        right = np.cross(forward, (0.0, 0.0, 1.0))
        right /= np.linalg.norm(right)
        self.axes = np.stack((right, np.cross(right, forward), forward))
        self.focal = 0.5 * config.height / math.tan(0.5 * fov)
        self.centre = (0.5 * config.width, 0.5 * config.height)

    def view(self, points: np.ndarray) -> np.ndarray:
        """Return world points (..., 3) in the camera's (right, up, forward) frame (m)."""
        return (np.asarray(points, dtype=float) - self.position) @ self.axes.T

    def pixels(self, viewed: np.ndarray) -> np.ndarray:
        """Return the pixel (column, row) of points in the camera frame (..., 3), forward > 0."""
        scale = self.focal / viewed[..., 2]
        return np.stack((self.centre[0] + scale * viewed[..., 0],
                         self.centre[1] - scale * viewed[..., 1]), axis=-1)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Return the pixel (column, row) of world points (..., 3) in front of the camera."""
        return self.pixels(self.view(points))


def _rotation_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotation_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _box_faces(size) -> Tuple[np.ndarray, ...]:
    """Return the six faces (4, 3) of a box centred at the origin, outward normals first."""
    hx, hy, hz = 0.5 * np.asarray(size, dtype=float)
    corners = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1)
                        for sz in (-1, 1)])
    quads = ((0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4),
             (1, 5, 7, 3))
    return tuple(corners[list(q)] for q in quads)


def _wheel_faces(radius: float, width: float):
    """Return a wheel's faces (polygons (k, 3)) about y at the origin, and which is a spoke."""
    angles = np.linspace(0.0, 2.0 * math.pi, WHEEL_SEGMENTS, endpoint=False)
    rim = np.stack((radius * np.cos(angles), np.zeros_like(angles), radius * np.sin(angles)),
                   axis=1)
    half = np.array([0.0, 0.5 * width, 0.0])
    faces, spokes = [], []
    for side in (1.0, -1.0):
        ring = rim + side * half
        faces.append(ring if side < 0 else ring[::-1])
        spokes.append(False)
        # The spoke along the wheel's own x, a thin quad on the outer face.
        tip, foot = 0.92 * radius, 0.08 * radius
        spoke = np.array([[0.0, 0.0, -foot], [tip, 0.0, -foot], [tip, 0.0, foot],
                          [0.0, 0.0, foot]]) + 1.001 * side * half
        faces.append(spoke[::-1] if side > 0 else spoke)
        spokes.append(True)
    for k in range(WHEEL_SEGMENTS):
        a, b = rim[k], rim[(k + 1) % WHEEL_SEGMENTS]
        faces.append(np.array([a - half, a + half, b + half, b - half]))
        spokes.append(False)
    return faces, spokes


def _normal(face: np.ndarray) -> np.ndarray:
    normal = np.cross(face[1] - face[0], face[2] - face[0])
    length = np.linalg.norm(normal)
    return normal / length if length > 0.0 else normal


def robot_parts(params: RobotParams, state: State):
    """
    Return the robot's solid parts in the world, as the URDF's visuals place them.

    Parameters
    ----------
    params : RobotParams
        The robot (its r, d, l size the parts).
    state : State
        Where it is: ``x_c, y_c`` (m), ``yaw``, ``pitch`` (rad), and ``x`` for the wheel
        angles of eq. (6).

    Returns
    -------
    list of (centre, faces, colours)
        Per part (body, left wheel, right wheel): its centre (3,) (m), its faces (polygons
        (k, 3), m, outward normals by the right-hand rule) and each face's RGB before
        lighting.

    """
    r, d, l_ = params.wheel_radius, params.wheel_distance, params.pendulum_length
    base = np.array([state.x_c, state.y_c, 0.0])
    heading = _rotation_z(state.yaw)
    axle = base + heading @ np.array([0.0, 0.0, r])
    body_rotation = heading @ _rotation_y(state.pitch)
    body_centre = axle + body_rotation @ np.array([0.0, 0.0, l_])
    size = (BODY_BOX_DEPTH_PER_RADIUS * r, BODY_BOX_WIDTH_PER_DISTANCE * d,
            BODY_BOX_HEIGHT_PER_LENGTH * l_)
    body = [body_centre + face @ body_rotation.T for face in _box_faces(size)]
    parts = [(body_centre, body, [BODY_MATERIAL[1][:3]] * len(body))]
    width = min(MAX_WHEEL_WIDTH, WHEEL_WIDTH_PER_DISTANCE * d)
    faces, spokes = _wheel_faces(r, width)
    colours = [SPOKE_COLOUR if spoke else WHEEL_MATERIAL[1][:3] for spoke in spokes]
    (left, right), _ = wheel_angles(params, state)
    for side, angle in ((1.0, left), (-1.0, right)):
        centre = axle + heading @ np.array([0.0, side * 0.5 * d, 0.0])
        rotation = heading @ _rotation_y(angle)
        parts.append((centre, [centre + face @ rotation.T for face in faces], colours))
    return parts


def _clip_near(polygon: np.ndarray) -> np.ndarray:
    """Return the part of a polygon in camera coordinates (k, 3) with forward >= NEAR."""
    out = []
    count = len(polygon)
    for i in range(count):
        a, b = polygon[i], polygon[(i + 1) % count]
        a_in, b_in = a[2] >= NEAR, b[2] >= NEAR
        if a_in:
            out.append(a)
        if a_in != b_in:
            out.append(a + (NEAR - a[2]) / (b[2] - a[2]) * (b - a))
    return np.array(out).reshape(-1, 3)


def _grid_lines(camera: Camera, target) -> np.ndarray:
    """Return the grid's line segments in pixels (n, 2, 2), clipped to the near plane."""
    cx, cy = target
    first = [math.floor((c - GRID_EXTENT) / GRID_SPACING) for c in (cx, cy)]
    count = int(math.ceil(2.0 * GRID_EXTENT / GRID_SPACING)) + 1
    segments = []
    for k in range(count):
        gx = (first[0] + k) * GRID_SPACING
        gy = (first[1] + k) * GRID_SPACING
        segments.append(((gx, cy - GRID_EXTENT, 0.0), (gx, cy + GRID_EXTENT, 0.0)))
        segments.append(((cx - GRID_EXTENT, gy, 0.0), (cx + GRID_EXTENT, gy, 0.0)))
    viewed = camera.view(np.array(segments))
    a, b = viewed[:, 0], viewed[:, 1]
    keep = (a[:, 2] >= NEAR) | (b[:, 2] >= NEAR)
    a, b = a[keep], b[keep]
    # Move the end behind the near plane onto it.
    for start, end in ((a, b), (b, a)):
        behind = start[:, 2] < NEAR
        t = (NEAR - start[behind, 2]) / (end[behind, 2] - start[behind, 2])
        start[behind] += t[:, None] * (end[behind] - start[behind])
    return np.stack((camera.pixels(a), camera.pixels(b)), axis=1)


def _lit(colour, normal: np.ndarray) -> Tuple[float, float, float]:
    light = np.asarray(LIGHT) / np.linalg.norm(LIGHT)
    brightness = AMBIENT + (1.0 - AMBIENT) * max(0.0, float(normal @ light))
    return tuple(min(1.0, brightness * c) for c in colour)


class Renderer:
    """
    Draws frames of the robot (matplotlib Agg, offscreen); one figure, reused.

    Parameters
    ----------
    config : FrameConfig
        Size and camera (`frame_config`).

    Raises
    ------
    RenderError
        Where matplotlib is not installed, naming the install line.

    """

    def __init__(self, config: FrameConfig):
        try:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.collections import LineCollection, PolyCollection
            from matplotlib.figure import Figure
        except ImportError as err:
            raise RenderError(f'rendering frames needs matplotlib ({err}): pip install '
                              'matplotlib (or pip install twbmr_ros[gym]; apt: '
                              'python3-matplotlib)') from None
        self.config = config
        dpi = 100.0
        figure = Figure(figsize=(config.width / dpi, config.height / dpi), dpi=dpi,
                        facecolor=SKY_COLOUR)
        self._canvas = FigureCanvasAgg(figure)
        axes = figure.add_axes((0.0, 0.0, 1.0, 1.0))
        axes.set_xlim(0.0, config.width)
        axes.set_ylim(config.height, 0.0)
        axes.set_axis_off()
        self._ground = PolyCollection([], facecolors=[GROUND_COLOUR], edgecolors='none')
        self._grid = LineCollection([], colors=[GRID_COLOUR], linewidths=1.0)
        self._robot = PolyCollection([], edgecolors='none', antialiaseds=True)
        for order, artist in enumerate((self._ground, self._grid, self._robot)):
            artist.set_zorder(order)        # the ground, its grid, then the robot over them
            axes.add_collection(artist)
        self._figure = figure

    def render(self, params: RobotParams, state: State,
               target: Optional[Sequence[float]] = None) -> np.ndarray:
        """
        Return a frame of the robot ``params`` in ``state``.

        Parameters
        ----------
        params : RobotParams
            The robot drawn.
        state : State
            Its state (a `State` or 8 numbers in its order).
        target : (float, float), optional
            The ground point (m) the camera looks at; by default the robot's axle centre
            ``(x_c, y_c)``, so that the camera follows it.

        Returns
        -------
        numpy.ndarray
            uint8, shape (height, width, 3), RGB.

        """
        state = State(*(float(value) for value in state))
        camera = Camera(self.config, params, state, target)
        centre = (state.x_c, state.y_c) if target is None else tuple(target)
        cx, cy = centre
        far = 100.0 * GRID_EXTENT
        ground = np.array([[cx - far, cy - far, 0.0], [cx + far, cy - far, 0.0],
                           [cx + far, cy + far, 0.0], [cx - far, cy + far, 0.0]])
        clipped = _clip_near(camera.view(ground))
        self._ground.set_verts([camera.pixels(clipped)] if len(clipped) >= 3 else [])
        self._grid.set_segments(list(_grid_lines(camera, centre)))
        polygons, colours = [], []
        parts = robot_parts(params, state)
        # Painter's order of the parts (far first); within a part (convex) only the faces
        # turned to the camera are drawn.
        distance = [float(np.linalg.norm(c - camera.position)) for c, _, _ in parts]
        for index in np.argsort(distance)[::-1]:
            _, faces, face_colours = parts[index]
            for face, colour in zip(faces, face_colours):
                normal = _normal(face)
                if normal @ (camera.position - face.mean(axis=0)) <= 0.0:
                    continue
                viewed = _clip_near(camera.view(face))
                if len(viewed) < 3:
                    continue
                polygons.append(camera.pixels(viewed))
                colours.append(_lit(colour, normal))
        self._robot.set_verts(polygons)
        self._robot.set_facecolor(colours)
        self._canvas.draw()
        frame = np.asarray(self._canvas.buffer_rgba())[..., :3]
        return np.array(frame[:self.config.height, :self.config.width], dtype=np.uint8)

    def close(self) -> None:
        """Let the figure go (the renderer draws no more)."""
        self._figure.clear()


def tile(frames: Sequence[np.ndarray], height: int, width: int) -> np.ndarray:
    """
    Return frames side by side in a grid of ``ceil(sqrt(k))`` columns, as one frame.

    Parameters
    ----------
    frames : sequence of numpy.ndarray
        k frames of equal shape (h, w, 3), uint8, ``h <= height // rows``,
        ``w <= width // columns`` (rows and columns of `tile_grid`).
    height, width : int
        The result's size (pixels); the margin the tiles leave is the sky's colour.

    Returns
    -------
    numpy.ndarray
        uint8, shape (height, width, 3); frame i in row ``i // columns``, column
        ``i % columns``.

    """
    rows, columns = tile_grid(len(frames))
    out = np.empty((height, width, 3), dtype=np.uint8)
    out[...] = np.round(255.0 * np.asarray(SKY_COLOUR)).astype(np.uint8)
    for i, frame in enumerate(frames):
        h, w = frame.shape[:2]
        top, left = (i // columns) * (height // rows), (i % columns) * (width // columns)
        out[top:top + h, left:left + w] = frame
    return out


def tile_grid(count: int) -> Tuple[int, int]:
    """Return the (rows, columns) of `tile` for ``count`` frames (>= 1)."""
    columns = int(math.ceil(math.sqrt(count)))
    return int(math.ceil(count / columns)), columns


__all__ = ['Camera', 'CAMERAS', 'FrameConfig', 'frame_config', 'GRID_SPACING', 'Renderer',
           'RenderError', 'robot_parts', 'tile', 'tile_grid']
