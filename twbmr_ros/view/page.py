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
The page: a viser server that draws a `ViewState` (the only module that imports viser).

The 3D scene: a ground grid, each robot from its URDF (``robot_description``, drawn by
viser's URDF loader through yourdfpy, with the joints of joint_states) at its odom pose,
and its trail.  The panel: the simulation time, the real-time factor, and per robot its
status line (upright or fallen, pose, speed and yaw rate against the command, pitch,
torques), its four plots of the last 10 s, and its controls when the page drives a live
run (`Actions`).  Each page (a browser tab) has its camera follow (`Follower`).  viser
serves its own client from its wheel: nothing is fetched from elsewhere.
"""

from collections import deque
import io
import math
import threading
from typing import Optional, Protocol

import numpy as np
import viser
from viser.extras import ViserUrdf
import yourdfpy

from .replay import speed_of, SPEEDS
from ..core.view_state import (follow_camera, PLOT_STEP, PLOTS, TRAIL_PIECE, trail_pieces,
                               ViewState)

__all__ = ['Actions', 'Page', 'PLOT_EVERY', 'robot_label']

PLOT_EVERY = 5
"""Frames between two updates of the plots, the trail and the numbers (the robots' poses and
joints: every frame)."""
SPEED_RANGE = 1.0      # m/s, the drive slider's range (+-)
YAW_RATE_RANGE = 2.0   # rad/s, the turn slider's range (+-)
DEFAULT_PUSH = 10.0    # N m on each wheel, the push button's torque to start with
FOLLOW_STEP = 1e-3
"""m: the least displacement of the followed robot a page's camera is moved by."""
ECHOES = 25
"""Cameras (position, look_at) a page's follow remembers having sent: a report of one of
their positions from the page is its echo, not the user's move."""
TRAIL_COLOUR = (230, 120, 30)
SERIES_COLOURS = ('#1f77b4', '#d62728')


def robot_label(name: str) -> str:
    """Return how the page names a robot: its namespace, or 'robot' for the unnamed one."""
    return name or 'robot'


class Actions(Protocol):
    """What the controls of a live page do (called from viser's threads)."""

    def push(self, robot: str, torque: float) -> None:
        """Put a short disturbance torque pulse (N m on each wheel) on the robot."""

    def pause(self, paused: bool) -> None:
        """Pause (True) or resume (False) the simulation."""

    def step(self) -> None:
        """Step the paused simulation by one publish period."""

    def reset(self, robot: str) -> None:
        """Reset the robot."""


class RobotPanel:
    """One robot's scene nodes and panel widgets."""

    def __init__(self, server, name: str, actions: Optional[Actions]):
        self.name = name
        key = name or '_'
        self.root = server.scene.add_frame(f'/robots/{key}', show_axes=False)
        self.urdf = None
        self.description = None
        self.trail = {}                 # piece index -> its line segments (trail_pieces)
        self.trail_key = f'/trails/{key}'
        self._pose = None
        gui = server.gui
        with gui.add_folder(robot_label(name)):
            self.status = gui.add_markdown(f'{robot_label(name)}: waiting for odom')
            if actions is not None:
                self._controls(gui, actions)
            self.plots = {}
            for plot, (title, series) in PLOTS.items():
                self.plots[plot] = gui.add_uplot(
                    data=(np.zeros(0),) * (len(series) + 1),
                    series=({'label': 't (s)'},) + tuple(
                        {'label': label, 'stroke': colour, 'width': 1.5}
                        for label, colour in zip(series, SERIES_COLOURS)),
                    title=title, scales={'x': {'time': False}}, aspect=2.0)

    def _controls(self, gui, actions):
        name = self.name
        self.v = gui.add_slider('v (m/s)', -SPEED_RANGE, SPEED_RANGE, 0.05, 0.0,
                                hint='cmd_vel linear.x, sent at 20 Hz while not 0')
        self.w = gui.add_slider('yaw rate (rad/s)', -YAW_RATE_RANGE, YAW_RATE_RANGE, 0.1, 0.0,
                                hint='cmd_vel angular.z, sent at 20 Hz while not 0')
        stop = gui.add_button('stop', hint='both sliders to 0: a zero cmd_vel')
        push_torque = gui.add_number('push torque (N m)', DEFAULT_PUSH, step=1.0)
        push = gui.add_button('push', hint='a short disturbance_torques pulse on both wheels')
        reset = gui.add_button('reset', hint="the simulator's reset service of this robot")

        def release(_):
            self.v.value = 0.0
            self.w.value = 0.0

        stop.on_click(release)
        push.on_click(lambda _: actions.push(name, float(push_torque.value)))
        reset.on_click(lambda _: actions.reset(name))

    def draw(self, server, robot, plots: bool) -> None:
        """Show the robot's newest pose, joints, trail and numbers (and plots)."""
        if robot.description is not None and robot.description != self.description:
            self.description = robot.description
            if self.urdf is not None:
                self.urdf.remove()
            model = yourdfpy.URDF.load(io.StringIO(robot.description), load_meshes=False,
                                       build_collision_scene_graph=False)
            self.urdf = ViserUrdf(server, model, root_node_name=self.root.name)
            self._pose = None
        pose = (robot.pose, tuple(robot.joints.items()))
        if pose != self._pose:
            self._pose = pose
            x, y, yaw = robot.pose
            self.root.position = (x, y, 0.0)
            self.root.wxyz = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))
            if self.urdf is not None:
                self.urdf.update_cfg(np.array([robot.joints.get(joint, 0.0) for joint
                                               in self.urdf.get_actuated_joint_names()]))
        if not plots:
            return
        self._draw_trail(server, trail_pieces(robot.trail, TRAIL_PIECE))
        self.status.content = status_text(robot)
        for plot, handle in self.plots.items():
            handle.data = robot.plot(plot, PLOT_STEP)

    def _draw_trail(self, server, pieces) -> None:
        """Draw the trail's pieces: add the new, remove the gone (viser sends what changed)."""
        for index in [index for index in self.trail if index not in pieces]:
            self.trail.pop(index).remove()
        for index, points in pieces.items():
            segments = np.stack((points[:-1], points[1:]), axis=1)
            if index in self.trail:
                self.trail[index].points = segments
            else:
                self.trail[index] = server.scene.add_line_segments(
                    f'{self.trail_key}/{index}', points=segments, colors=TRAIL_COLOUR,
                    thickness=0.01)

    def remove(self) -> None:
        """Take the robot off the page."""
        if self.urdf is not None:
            self.urdf.remove()
        self.root.remove()
        for piece in self.trail.values():
            piece.remove()
        self.status.remove()
        for handle in self.plots.values():
            handle.remove()


class Follower:
    """
    One page's camera follow: its toggle (on at first) and the robot it follows.

    While on, each frame moves the page's camera by the followed robot's displacement since
    the frame before (`follow_camera`): the robot stays where the user put it in the view,
    and the user's orbit, zoom and height stay theirs.
    """

    def __init__(self, client):
        self.client = client
        self.toggle = client.gui.add_checkbox(
            'follow', True, hint='the camera moves with the robot (your orbit stays)')
        self.choice = None              # the robot to follow, once there are robots
        self._last = None               # (robot, x, y) the camera was last moved to
        # viser calls its connect callbacks (`Page._connect`) once the page's first camera
        # message came: the camera is known from here on (waiting for a later one froze the
        # follow where the page sent no other)
        self._sent = deque(maxlen=ECHOES)   # the camera positions sent to the page lately

    def follow(self, robots) -> None:
        """Move the page's camera with the robot it follows (every frame)."""
        labels = tuple(robot_label(name) for name in sorted(robots))
        if self.choice is None:
            self.choice = self.client.gui.add_dropdown(
                'follow robot', labels, hint='the robot the camera follows')
        elif tuple(self.choice.options) != labels:
            self.choice.options = labels
        name = next((name for name in sorted(robots)
                     if robot_label(name) == self.choice.value), min(robots))
        if not self.toggle.value:
            self._last = None
            return
        x, y, _ = robots[name].pose
        last = self._last
        if last is None or last[0] != name:
            self._last = (name, x, y)
            return
        if math.hypot(x - last[1], y - last[2]) < FOLLOW_STEP:
            return                      # (the displacement adds up until it is worth a move)
        self._last = (name, x, y)
        camera = self.client.camera
        position, look_at = np.asarray(camera.position), np.asarray(camera.look_at)
        if any(np.allclose(position, sent, atol=1e-6) for sent, _ in self._sent):
            # the page's report of a camera sent before (it may have crossed the newer ones,
            # and its look_at with them): the newest sent is where the camera is
            position, look_at = self._sent[-1]
        else:
            self._sent.clear()          # the user moved the camera: from where they put it
        target = (follow_camera(position, last[1:], (x, y)),
                  follow_camera(look_at, last[1:], (x, y)))
        self._sent.append(target)
        with self.client.atomic():
            # both set: the position's setter would move viser's look_at, which a crossing
            # report may have put back, by the step alone
            camera.position, camera.look_at = target


def status_text(robot) -> str:
    """Return a robot's status line (markdown): upright or fallen and its newest values."""
    x, y, yaw = robot.pose
    v, w = robot.twist
    cv, cw = robot.command
    left, right = robot.torques
    state = '**FALLEN**' if robot.fallen else 'upright'
    return (f'{robot_label(robot.name)}: {state}  \nt = {robot.time:.3f} s, '
            f'x = {x:.3f} m, y = {y:.3f} m, yaw = {math.degrees(yaw):.1f} deg  \n'
            f'v = {v:.3f} m/s (command {cv:.3f}), yaw rate = {w:.3f} rad/s '
            f'(command {cw:.3f})  \npitch = {math.degrees(robot.pitch):.2f} deg, '
            f'torques = {left:.2f}, {right:.2f} N m')


class Page:
    """
    The viser server and what it shows of a `ViewState`.

    Parameters
    ----------
    host, port : str, int
        Where to serve (the port must be free: see `twbmr_ros.apps.view`).
    actions : Actions, optional
        The controls' effects (a live run); None: no controls (a replay).

    """

    def __init__(self, host: str, port: int, actions: Optional[Actions] = None):
        self.server = server = viser.ViserServer(host=host, port=port, label='twbmr_ros view',
                                                 verbose=False)
        self.port = server.get_port()
        server.scene.set_up_direction('+z')
        # shadow maps and the environment map's image-based lighting are most of a frame in a
        # software renderer (a headless browser): plain lights, no shadows
        server.scene.configure_environment_map(None)
        server.scene.configure_default_lights(cast_shadow=False)
        server.scene.add_grid('/ground', width=20.0, height=20.0, cell_size=0.5,
                              section_size=1.0, plane='xy')
        server.initial_camera.position = (1.6, -1.6, 0.9)
        server.initial_camera.look_at = (0.0, 0.0, 0.3)
        self.actions = actions
        self._lock = threading.Lock()
        self.clock = server.gui.add_markdown('waiting for the simulation')
        if actions is not None:
            with server.gui.add_folder('simulation'):
                pause = server.gui.add_button('pause', hint="the simulator's ~/pause service")
                resume = server.gui.add_button('resume')
                step = server.gui.add_button('step', hint='one publish period while paused '
                                             "(the simulator's ~/step service)")
            pause.on_click(lambda _: actions.pause(True))
            resume.on_click(lambda _: actions.pause(False))
            step.on_click(lambda _: actions.step())
        self.notice = server.gui.add_markdown('')
        self.panels = {}
        self._frames = 0
        self._aimed = False
        self._followers = {}            # client id -> Follower
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)

    def commands(self) -> dict:
        """Return the drive sliders' command of each robot: (v m/s, w rad/s)."""
        return {name: (float(panel.v.value), float(panel.w.value))
                for name, panel in list(self.panels.items()) if hasattr(panel, 'v')}

    def say(self, text: str) -> None:
        """Show a line under the simulation's controls (a service's answer)."""
        self.notice.content = text

    def draw(self, state: ViewState, wall: float) -> None:
        """Show the state; ``wall`` is now (s, the clock the state's /clock times are on)."""
        # one frame is one window of messages to the page (viser's atomic block): the page
        # applies a frame's poses and plots together, and receives one update per frame
        with self._lock, self.server.atomic():
            plots = self._frames % PLOT_EVERY == 0
            self._frames += 1
            if plots:
                rtf = state.real_time_factor(wall)
                self.clock.content = (
                    f'simulation time {state.sim_time:.3f} s, real-time factor '
                    f'{"-" if math.isnan(rtf) else f"{rtf:.2f}"}'
                    f'{", paused" if state.paused else ""}')
            for name in sorted(state.robots):
                if name not in self.panels:
                    self.panels[name] = RobotPanel(self.server, name, self.actions)
                self.panels[name].draw(self.server, state.robots[name], plots)
            if state.robots:
                self._aim(state.robots[min(state.robots)].pose)
                for follower in list(self._followers.values()):
                    follower.follow(state.robots)

    def _connect(self, client) -> None:
        """Give a page that opened its follow toggle (a viser callback)."""
        follower = Follower(client)
        with self._lock:
            self._followers[client.client_id] = follower

    def _disconnect(self, client) -> None:
        with self._lock:
            self._followers.pop(client.client_id, None)

    def _aim(self, pose) -> None:
        """Aim the camera of the clients that connect from now on at a robot's first pose."""
        if self._aimed:
            return
        self._aimed = True
        x, y = pose[0], pose[1]
        self.server.initial_camera.look_at = (x, y, 0.3)
        self.server.initial_camera.position = (x + 1.6, y - 1.6, 0.9)

    def add_player(self, player) -> None:
        """Add a replay's controls: a time slider, play, pause and the speed."""
        gui, duration = self.server.gui, player.recording.duration
        with gui.add_folder('replay'):
            slider = gui.add_slider('bag time (s)', 0.0, max(duration, 0.01), 0.01, 0.0)
            play = gui.add_button('play')
            pause = gui.add_button('pause')
            speed = gui.add_dropdown('speed', SPEEDS, initial_value='x1')
        self.time_slider, self._shown = slider, 0.0

        def seek(_):
            if abs(slider.value - self._shown) > 1e-6:
                with self._lock:
                    player.seek(float(slider.value))
                    self._shown = player.position

        def start(_):
            if player.position >= duration:
                player.seek(0.0)
            player.playing = True

        slider.on_update(seek)
        play.on_click(start)
        pause.on_click(lambda _: setattr(player, 'playing', False))
        speed.on_update(lambda _: setattr(player, 'speed', speed_of(speed.value)))

    def show_position(self, position: float) -> None:
        """Move the replay's time slider to where the player is."""
        with self._lock:
            if abs(position - self._shown) > 1e-6:
                self._shown = position
                self.time_slider.value = position

    def stop(self) -> None:
        """Stop serving."""
        self.server.stop()
