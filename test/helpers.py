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
Helpers shared by the tests: stamps, rotations, pitch, random robots and states.

Written independently of the package's code, so that tests can hold the package to them;
except `batch_law`, which only calls the package's law on arrays for N robots as the batch's
supervisor does, to compare it with the law of each robot.
"""

import math

import numpy as np

from twbmr_ros.core.controller.law import ControllerState, law
from twbmr_ros.core.physics.model import State
from twbmr_ros.core.physics.robot import RobotParams
from twbmr_ros.core.simulator.batch import stack_gains
from twbmr_ros.core.xp import ARRAY


def stamp_ns(stamp) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def stamp_seconds(stamp) -> float:
    """Return a builtin_interfaces/Time as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def rot_x(a):
    """Return the rotation matrix about x by ``a`` (rad)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a):
    """Return the rotation matrix about y by ``a`` (rad), C R_B of eq. (1)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a):
    """Return the rotation matrix about z by ``a`` (rad)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quaternion_matrix(q):
    """Return the rotation matrix of a quaternion in ROS order (x, y, z, w) or with fields."""
    x, y, z, w = (q.x, q.y, q.z, q.w) if hasattr(q, 'w') else q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def pitch_of(imu) -> float:
    """Return the body pitch of an imu message (orientation Rz(psi) Ry(theta))."""
    q = imu.orientation
    return math.atan2(2.0 * (q.w * q.y - q.x * q.z), 1.0 - 2.0 * (q.x * q.x + q.y * q.y))


def random_state(rng, pitch_max=1.3) -> State:
    """Return a random `State` with ``|pitch| <= pitch_max`` (rad)."""
    return State(x_c=rng.uniform(-3, 3), y_c=rng.uniform(-3, 3), x=rng.uniform(-5, 5),
                 pitch=rng.uniform(-pitch_max, pitch_max), yaw=rng.uniform(-math.pi, math.pi),
                 velocity=rng.uniform(-2, 2), pitch_rate=rng.uniform(-3, 3),
                 yaw_rate=rng.uniform(-5, 5))


def random_states(count, seed=1, pitch_max=1.3):
    """Return ``count`` random states (see `random_state`)."""
    rng = np.random.default_rng(seed)
    return [random_state(rng, pitch_max) for _ in range(count)]


def random_robots(count, seed=0):
    """Return ``count`` random, physically possible robots that the default LQR balances."""
    rng = np.random.default_rng(seed)
    robots = []
    for _ in range(count):
        i1, i3 = rng.uniform(0.3, 3.0, 2)
        i2 = rng.uniform(abs(i1 - i3) + 0.05, i1 + i3)
        robots.append(RobotParams(body_mass=rng.uniform(20.0, 60.0),
                                  pendulum_length=rng.uniform(0.08, 0.3),
                                  wheel_radius=rng.uniform(0.15, 0.25),
                                  axle_damping=rng.uniform(0.0, 0.2),
                                  body_inertia=(i1, i2, i3)))
    return robots


def batch_law(gains_list, config, states, measurements, targets, dt):
    """
    Run `law` on arrays for N robots (gains stacked, `ARRAY`), as the supervisor of a batch does.

    Parameters
    ----------
    gains_list : sequence of Gains
        One per robot, N.
    config : ControllerConfig
        Shared by all robots.
    states : sequence of ControllerState
        Each robot's memory (floats).
    measurements : sequence of 4-tuples
        Each robot's ``(pitch [rad], velocity [m/s], pitch_rate [rad/s], yaw_rate [rad/s])``.
    targets : sequence of 2-tuples
        Each robot's command ``(v [m/s], w [rad/s])``.
    dt : float
        Time since the previous sample (s).

    Returns
    -------
    new : ControllerState
        Fields of shape (N,).
    torques : ndarray, shape (2, N)
        ``(T_L, T_R)`` (N m).
    info : dict
        The law's info, every value of shape (N,) or, for pairs, (2, N).

    """
    n = len(states)
    ctrl = ControllerState(*(np.array([getattr(s, name) for s in states])
                             for name in ControllerState._fields))
    new, torques, info = law(stack_gains(gains_list), config, ctrl,
                             tuple(np.array(measurements, dtype=float).T),
                             tuple(np.array(targets, dtype=float).T), dt, ARRAY)
    pairs = ('saturated', 'unclipped_torques', 'reference')
    return (ControllerState(*(np.broadcast_to(value, (n,)) for value in new)),
            np.broadcast_to(np.array(torques), (2, n)),
            {key: np.broadcast_to(np.array(value), (2, n) if key in pairs else (n,))
             for key, value in info.items()})


STATE_FEEDBACK_LAW = '''
"""A control law outside the package: static state feedback on what the controller receives."""


class StateFeedback:
    period = 0.005

    def __init__(self, gains=(74.0, 34.0, 15.0, 4.0)):
        self.gains = tuple(float(g) for g in gains)
        self.calls = 0

    def reset(self):
        self.calls = 0

    def __call__(self, observation):
        pitch, v, pitch_rate, yaw_rate, v_cmd, w_cmd = (float(x) for x in observation)
        k_pitch, k_v, k_rate, k_yaw = self.gains
        self.calls += 1
        common = k_pitch * pitch + k_v * (v - v_cmd) + k_rate * pitch_rate
        turn = k_yaw * (yaw_rate - w_cmd)
        return (common + turn, common - turn)


law = StateFeedback()
'''
"""The source of a module with a `Law` (``law``): torques ``k . (pitch, v - v_cmd, pitch
rate) +- k_yaw (yaw rate - w_cmd)`` (N m), gains near the LQR's first three columns."""


def failing_law(first: int = 40) -> str:
    """
    Return the source of a module whose law ``failing`` fails on calls ``first`` on.

    It raises on its calls ``first`` to ``first + 9``, returns NaN on the next 10 and a
    wrong shape on the 10 after, and balances otherwise (`STATE_FEEDBACK_LAW`); it counts
    its resets.
    """
    return STATE_FEEDBACK_LAW + f'''
FIRST = {first}


class Failing(StateFeedback):
    """Raises, then returns NaN, then a wrong shape, on calls FIRST to FIRST + 29."""

    def __init__(self):
        super().__init__()
        self.sample = 0
        self.resets = 0

    def reset(self):
        super().reset()
        self.resets += 1

    def __call__(self, observation):
        self.sample += 1
        if FIRST <= self.sample < FIRST + 10:
            raise RuntimeError('broken on purpose')
        if FIRST + 10 <= self.sample < FIRST + 20:
            return (float('nan'), 0.0)
        if FIRST + 20 <= self.sample < FIRST + 30:
            return (1.0, 2.0, 3.0)
        return super().__call__(observation)


failing = Failing()
'''


def write_module(folder, name: str, source: str) -> str:
    """Write ``source`` as the module ``name`` in ``folder``; return the folder."""
    path = folder / f'{name}.py'
    path.write_text(source)
    return str(folder)


def throttled_count(lines) -> int:
    """
    Return how many log lines the throttled ``lines`` stand for, by the counts they carry.

    A line "... (N similar lines suppressed in the last T s)" stands for itself and the N
    before it, "... (the newest of N similar lines suppressed ...)" for N (it is one of
    them), any other for itself.
    """
    total = 0
    for line in lines:
        if '(the newest of ' in line:
            total += int(line.split('(the newest of ')[1].split(' ')[0])
        elif 'suppressed in the last' in line:
            total += 1 + int(line.rsplit('(', 1)[1].split(' ')[0])
        else:
            total += 1
    return total


BROKEN_LAWS = '''
"""Laws as a stranger writes them: a class of gains, and three that fail."""
import math


class PD:
    """A PD on the pitch; its gains are its constructor's (it is not a factory)."""

    period = 0.005

    def __init__(self, kp=60.0, kd=12.0):
        self.kp, self.kd = kp, kd

    def reset(self):
        pass

    def __call__(self, observation):
        torque = self.kp * observation[0] + self.kd * observation[2]
        return (torque, torque)


class Answer:
    period = 0.005

    def __init__(self, answer):
        self.answer = answer

    def reset(self):
        pass

    def __call__(self, observation):
        if self.answer is None:
            raise RuntimeError('broken on purpose')
        return self.answer


raising, not_finite, three = Answer(None), Answer((math.nan, 0.0)), Answer((1.0, 2.0, 3.0))
pushing = Answer((5.0, 5.0))
'''
"""The source of ``sweep_broken_laws``: ``PD`` (a class given as the law), ``raising``,
``not_finite`` and ``three`` (three torques), and ``pushing`` (5 N m on both wheels, a law
that answers but does not balance)."""
