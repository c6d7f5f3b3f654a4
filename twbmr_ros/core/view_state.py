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
What the ``view`` page shows, as plain values fed by messages: no ROS, no browser.

One `RobotView` per robot: its pose (odom), its joints (joint_states: pitch, wheels), the
trail of its last `TRAIL` s of path, and the plots of its last `WINDOW` s of simulation
time (pitch; speed and yaw rate against the command; the two wheel torques), kept at most
one sample per `PLOT_PERIOD` of simulation time so that a free-running simulation costs the
page no more than a paced one.  `ViewState` holds the robots, the simulation time and the
measured real-time factor.  The live node and the bag replay feed the same functions, so
the page draws a bag exactly as it drew the run.  What the page sends is thinned here too
(`thin`: the plots' points; `trail_pieces`: the trail in pieces that change one at a time),
and `follow_camera` is where a page's camera goes to keep a robot in view.
"""

from collections import deque
import math
from typing import Dict, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .physics.description import (BODY_PITCH_JOINT, LEFT_WHEEL_JOINT, PITCH_LIMIT,
                                  RIGHT_WHEEL_JOINT)

__all__ = ['follow_camera', 'PLOT_PERIOD', 'PLOT_STEP', 'PLOTS', 'RobotView', 'thin', 'TRAIL',
           'TRAIL_PIECE', 'trail_pieces', 'ViewState', 'WINDOW', 'robot_name', 'yaw_of']

WINDOW = 10.0
"""s of simulation time the plots show."""
TRAIL = 5.0
"""s of simulation time of the path drawn behind a robot."""
PLOT_PERIOD = 0.02
"""s of simulation time between two plotted samples (50 per second at most)."""
PLOT_STEP = 0.05
"""s of simulation time between two points of a plot as the page draws it (`thin`: 200 over the
window, of the samples kept every `PLOT_PERIOD`)."""
TRAIL_PIECE = 1.0
"""s of simulation time of one piece of the drawn trail (`trail_pieces`: the page sends only
the pieces that changed, the newest and the oldest)."""
RTF_SPAN = 2.0
"""s of wall time over which the real-time factor is measured."""

PLOTS = {
    'pitch': ('pitch (deg)', ('pitch',)),
    'speed': ('speed (m/s)', ('v', 'v command')),
    'yaw_rate': ('yaw rate (rad/s)', ('yaw rate', 'yaw rate command')),
    'torques': ('wheel torques (N m)', ('left', 'right')),
}
"""Each plot: its title and the names of its series (over simulation time)."""


def robot_name(topic: str, leaf: str = 'odom') -> Optional[str]:
    """
    Return the robot a topic belongs to (its namespace, '' for the root), or None.

    ``/r1/odom`` -> ``'r1'``, ``/odom`` -> ``''``; any other leaf -> None.
    """
    if topic == f'/{leaf}':
        return ''
    if topic.endswith(f'/{leaf}') and topic.startswith('/'):
        return topic[1:-len(leaf) - 1]
    return None


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """Return the yaw (rad, about z) of a quaternion (REP 103)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def thin(times: np.ndarray, step: float) -> np.ndarray:
    """
    Return the indices of the samples a plot draws: the first of each ``step``, and the newest.

    The buckets are fixed in time (``floor(t / step)``), so a point once drawn stays drawn as
    the window moves on.  ``times`` (s) is increasing, shape (n,); ``step`` <= 0 keeps all.
    """
    times = np.asarray(times, dtype=float)
    if step <= 0.0 or len(times) < 2:
        return np.arange(len(times))
    bucket = np.floor(times / step)
    keep = np.ones(len(times), dtype=bool)
    keep[1:] = bucket[1:] != bucket[:-1]
    keep[-1] = True
    return np.flatnonzero(keep)


def trail_pieces(trail: Sequence[Tuple[float, float, float]],
                 piece: float) -> Dict[int, np.ndarray]:
    """
    Split a trail of ``(t, x, y)`` into pieces of ``piece`` s of time, joined end to start.

    Returns each piece's points (x, y, 0) in odom (m), shape (n, 3), by its index
    ``floor(t / piece)``; a piece begins with the last point of the one before, so that the
    pieces drawn one after the other are the whole path.  Only the newest piece (growing) and
    the oldest (trimmed) change as the trail moves on.  Pieces of fewer than 2 points are left
    out.
    """
    pieces: Dict[int, list] = {}
    previous = None
    for t, x, y in trail:
        index = math.floor(t / piece)
        if index not in pieces:
            pieces[index] = [] if previous is None else [previous]
        previous = (x, y, 0.0)
        pieces[index].append(previous)
    return {index: np.array(points) for index, points in pieces.items() if len(points) >= 2}


def follow_camera(position: Sequence[float], before: Sequence[float],
                  after: Sequence[float]) -> np.ndarray:
    """
    Return where a camera goes to keep a robot in view as it moves from ``before`` to ``after``.

    The camera (``position``, m, shape (3,)) moves by the robot's displacement in the ground
    plane (x, y of ``before`` and ``after``, m): what it looks at moves with it, so the view
    the user chose (distance, direction, height) stays as it was, around the robot.
    """
    shifted = np.array(position, dtype=float)
    shifted[:2] += np.asarray(after[:2], dtype=float) - np.asarray(before[:2], dtype=float)
    return shifted


class Sample(NamedTuple):
    """One plotted instant of a robot (simulation time t in s, SI units)."""

    t: float
    pitch: float
    v: float
    v_command: float
    w: float
    w_command: float
    torque_left: float
    torque_right: float


class RobotView:
    """
    One robot as the page draws it, fed message by message (times in s of simulation time).

    Parameters
    ----------
    name : str
        Its namespace ('' for the one unnamed robot).

    """

    def __init__(self, name: str):
        self.name = name
        self.description: Optional[str] = None
        """The URDF (robot_description), once received."""
        self.pose = (0.0, 0.0, 0.0)
        """x (m), y (m), yaw (rad) in odom."""
        self.twist = (0.0, 0.0)
        """Forward speed (m/s) and yaw rate (rad/s) of the newest odom."""
        self.joints: Dict[str, float] = {}
        """Joint positions (rad) by name, of the newest joint_states."""
        self.torques = (0.0, 0.0)
        """Applied wheel torques (N m), left and right."""
        self.command = (0.0, 0.0)
        """The newest cmd_vel: linear.x (m/s), angular.z (rad/s)."""
        self.time = -math.inf
        """Simulation time of the newest odom (s)."""
        self.samples: deque = deque()
        self.trail: deque = deque()

    @property
    def pitch(self) -> float:
        """Pitch theta (rad) of the newest joint_states (0 before one)."""
        return self.joints.get(BODY_PITCH_JOINT, 0.0)

    @property
    def fallen(self) -> bool:
        """Whether the body lies on the ground (|pitch| at the limit, as the simulator says)."""
        return abs(self.pitch) >= PITCH_LIMIT - 1e-9

    @property
    def wheels(self) -> Tuple[float, float]:
        """Left and right wheel angles (rad)."""
        return (self.joints.get(LEFT_WHEEL_JOINT, 0.0), self.joints.get(RIGHT_WHEEL_JOINT, 0.0))

    def clear(self) -> None:
        """Forget the plots and the trail (time went back: a reset, or a replay's scrub)."""
        self.samples.clear()
        self.trail.clear()
        self.time = -math.inf

    def on_odom(self, t: float, x: float, y: float, yaw: float, v: float, w: float) -> None:
        """Take an odom sample at simulation time ``t``: pose, twist, trail, plots."""
        if t < self.time:
            self.clear()
        self.time, self.pose, self.twist = t, (x, y, yaw), (v, w)
        trail = self.trail
        if not trail or t - trail[-1][0] >= PLOT_PERIOD:
            trail.append((t, x, y))
        while trail and trail[0][0] < t - TRAIL:
            trail.popleft()
        samples = self.samples
        if not samples or t - samples[-1].t >= PLOT_PERIOD:
            samples.append(Sample(t, self.pitch, v, self.command[0], w, self.command[1],
                                  *self.torques))
        while samples and samples[0].t < t - WINDOW:
            samples.popleft()

    def on_joints(self, names: Sequence[str], positions: Sequence[float],
                  efforts: Sequence[float]) -> None:
        """Take a joint_states message: positions by name, wheel efforts (applied torques)."""
        self.joints.update(zip(names, positions))
        by_name = dict(zip(names, efforts))
        if LEFT_WHEEL_JOINT in by_name and RIGHT_WHEEL_JOINT in by_name:
            self.torques = (by_name[LEFT_WHEEL_JOINT], by_name[RIGHT_WHEEL_JOINT])

    def on_command(self, v: float, w: float) -> None:
        """Take a cmd_vel: linear.x (m/s), angular.z (rad/s)."""
        self.command = (v, w)

    def plot(self, name: str, step: float = 0.0) -> Tuple[np.ndarray, ...]:
        """
        Return one plot of `PLOTS` as arrays: simulation time (s), then each series.

        The pitch in degrees; the rest in SI units.  Shapes (n,), n the samples kept, or with
        ``step`` (s) > 0 those `thin` keeps of them: one per ``step`` of time and the newest.
        """
        table = np.array(self.samples, dtype=float).reshape(-1, len(Sample._fields))
        table = table[thin(table[:, 0], step)]
        t = table[:, 0]
        if name == 'pitch':
            return t, np.degrees(table[:, 1])
        if name == 'speed':
            return t, table[:, 2], table[:, 3]
        if name == 'yaw_rate':
            return t, table[:, 4], table[:, 5]
        if name == 'torques':
            return t, table[:, 6], table[:, 7]
        raise KeyError(f'no plot {name!r}; the plots are {sorted(PLOTS)}')


class ViewState:
    """Every robot seen, the simulation time and the measured real-time factor."""

    def __init__(self):
        self.robots: Dict[str, RobotView] = {}
        self.sim_time = 0.0
        """The newest /clock (s), or the newest stamp where no /clock comes."""
        self.paused = False
        self._clock: deque = deque()     # (wall s, simulation s)

    def robot(self, name: str) -> RobotView:
        """Return the robot of that namespace, made at its first message."""
        if name not in self.robots:
            self.robots[name] = RobotView(name)
        return self.robots[name]

    def on_clock(self, t: float, wall: float) -> None:
        """Take the simulation time ``t`` (s) received at ``wall`` (s, a monotonic clock)."""
        clock = self._clock
        if t < self.sim_time or (clock and wall < clock[-1][0]):
            clock.clear()
        self.sim_time = t
        clock.append((wall, t))
        while len(clock) > 2 and clock[0][0] < wall - RTF_SPAN:
            clock.popleft()

    def real_time_factor(self, wall: float) -> float:
        """
        Return the simulation seconds per wall second over the last `RTF_SPAN` (NaN: unknown).

        ``wall`` is now on the clock ``on_clock`` was given: a simulation that stopped
        publishing /clock (paused) reads 0 once its newest /clock is `RTF_SPAN` old.
        """
        clock = self._clock
        if len(clock) < 2:
            return math.nan
        (w0, t0), (w1, t1) = clock[0], clock[-1]
        span = max(wall, w1) - w0
        if wall - w1 >= RTF_SPAN:
            return 0.0
        return (t1 - t0) / span if span > 0.0 else math.nan
