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
``twbmr_ros/Balance-v0``: balance the robot and track a commanded (v, psi'), on the engine.

`BalanceEnv` is one robot on the simulator's engine (`twbmr_ros.core.simulator.engine.Engine`,
`SCALAR`, with its sensor models); `BalanceVectorEnv` is N robots on the batch engine (`ARRAY`: one
robot whose fields are arrays of shape (N,)), not N copies; where the files turn on sensor
or motor models, which the batch engine does not have, it runs each robot on its own scalar
engine instead (`sensor_models`).  Both take the same keyword arguments (`BalanceTask`) and,
robot for robot with the same seeds, give the same episodes.

Observation (float64, shape (6,); `twbmr_ros.core.controller.law_protocol.OBSERVATION`): what the
controller node's law receives at a sample: pitch (rad, from the imu's orientation), forward
speed (m/s, odom), pitch rate (rad/s, the imu's body rates), yaw rate (rad/s, odom), then the
episode's command v (m/s) and psi' (rad/s).  Exact sensors by default; with ``params_files``
the sensor models of those files (the simulator's, e.g. ``realistic.yaml``) and the
controller's decoding of them (its estimator where the files ask for one).

Action: the wheel torques ``(T_L, T_R)`` (N m) in ``Box(-max_wheel_torque,
max_wheel_torque)``, clipped to it as the simulator clips commands; a NaN or a wrong shape
raises a `ValueError` and changes nothing.  An action answers the observation it follows and
is held for one controller sample (``1 / publish_rate``, 5 ms by default) with the lockstep
answer rule: it acts from the physics step after that sample's (`answer_in_force`).
``sample_period`` (s) is the controller's ``sample_period``, the period of a law that runs
here (`twbmr_ros.gym.evaluate` refuses a law of another).

Episode: the initial pitch and the command are drawn from ``initial_pitch`` and the command
ranges; with ``randomise`` the robot's parameters and the ground's slope and friction
(``terrain.friction``: the wheels may slip) too.  ``info`` of `BalanceEnv`: ``'time'`` (s),
``'slipping'`` (a wheel slipped during this step) and ``'slip_steps'`` (the steps of the
episode in which one did so far).
``terminated`` when ``|pitch|`` (the true one) exceeds the controller's ``fall_angle``
(0.7 rad) or the body lies on the ground; ``truncated`` after ``episode_steps`` steps.
Reward per step, from the true state after it (`reward`)::

    alive_weight - tracking_weight ((v - v_cmd)^2 + (psi' - psi'_cmd)^2)
                 - pitch_weight pitch^2 - torque_weight (T_L^2 + T_R^2) / max_wheel_torque^2

Frames: with ``render_mode='rgb_array'`` `BalanceEnv.render` returns the robot now as uint8
(height, width, 3) (`twbmr_ros.core.render`, camera ``'follow'`` or ``'side'``), one frame
a step (``metadata['render_fps']``); nothing is drawn or imported for it until a frame is
asked for.  The vector environment renders robot 0, or the first ``render_robots`` in a grid.

``reset(seed=s)`` makes the episode reproducible bit for bit (noise included: the sensor noise
seed is drawn from the episode's generator); the vector environment seeds robot i with
``s + i``.
"""

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields, replace
import math
import numbers
from typing import Mapping, Optional, Tuple

import gymnasium
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
import numpy as np

from ..core.config_files import node_configs
from ..core.controller import supervisor as node
from ..core.physics.ideal_sensors import measured_pitch
from ..core.physics.model import Dynamics, is_tilted, stack_coefficients
from ..core.physics.robot import RobotParams
from ..core.physics.sensor_models import SensingConfig
from ..core.physics.slip import ROLLING, Wheels
from ..core.physics.terrain import plane, stack_planes, Terrain
from ..core.render import frame_config, FrameConfig, Renderer, tile, tile_grid
from ..core.simulator.closed_loop import received
from ..core.simulator.engine import Engine
from ..core.simulator.kernel import array_math, usable_cores
from ..core.simulator.simulation import SimulationState, terrain_slip_model
from ..core.xp import ARRAY

MIN_BLOCK = 512
"""Fewest robots per thread of the vector environment's physics."""

RENDER_ARGUMENTS = ('render_mode', 'width', 'height', 'camera')
"""The environments' arguments of their frames (`twbmr_ros.core.render.frame_config`)."""

TERRAIN_RANDOMISABLE = ('terrain.slope', 'terrain.slope_direction', 'terrain.friction')
"""The ground's settings ``randomise`` may draw (`twbmr_ros.core.physics.terrain`)."""
RANDOMISABLE = tuple(f.name for f in fields(RobotParams)
                     if f.name != 'body_inertia') + TERRAIN_RANDOMISABLE
"""The robot parameters and the ground's settings ``randomise`` may draw
(`twbmr_ros.core.physics.robot`, `twbmr_ros.core.physics.terrain`)."""


def _range(name: str, value) -> Tuple[float, float]:
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a pair (low, high), got {value!r}') from None
    if not (math.isfinite(low) and math.isfinite(high) and low <= high):
        raise ValueError(f'{name} must be finite with low <= high, got {value!r}')
    return low, high


@dataclass(frozen=True)
class BalanceTask:
    """
    The keyword arguments of both environments; an unknown one raises a ValueError.

    Weights are dimensionless multipliers of the terms of `reward` (SI units inside).
    """

    params_files: Tuple[str, ...] = ()
    """Parameter files for both nodes after their own (names in config/ or paths)."""
    episode_steps: int = 2000
    """Steps (controller samples) after which an episode is truncated (2000: 10 s)."""
    initial_pitch: float = 0.05
    """The initial pitch is drawn uniformly from +- this (rad)."""
    v_command_range: Tuple[float, float] = (-0.5, 0.5)
    """The episode's forward-speed command is drawn from this range (m/s)."""
    w_command_range: Tuple[float, float] = (-0.5, 0.5)
    """The episode's yaw-rate command is drawn from this range (rad/s)."""
    alive_weight: float = 1.0
    """Reward for each step upright."""
    tracking_weight: float = 1.0
    """Weight of the squared speed and yaw-rate errors ((m/s)^2, (rad/s)^2)."""
    pitch_weight: float = 1.0
    """Weight of the squared pitch (rad^2)."""
    torque_weight: float = 0.01
    """Weight of the squared torques, as fractions of max_wheel_torque."""
    randomise: Mapping[str, Tuple[float, float]] = None
    """Robot parameters and the ground drawn uniformly per episode, by name (`RANDOMISABLE`):
    ``{'body_mass': (35.0, 45.0), 'terrain.slope': (0.0, 0.15), 'terrain.friction': (0.1,
    0.8)}``; None: the files' robot and ground (``terrain.friction`` not randomised: the
    files' grip)."""

    def __post_init__(self):
        if isinstance(self.params_files, str):
            object.__setattr__(self, 'params_files', (self.params_files,))
        object.__setattr__(self, 'params_files', tuple(self.params_files))
        if not (isinstance(self.episode_steps, (int, np.integer))
                and self.episode_steps >= 1):
            raise ValueError(f'episode_steps must be an integer >= 1, got '
                             f'{self.episode_steps!r}')
        for name in ('initial_pitch', 'alive_weight', 'tracking_weight', 'pitch_weight',
                     'torque_weight'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
        if self.initial_pitch >= 0.5 * math.pi:
            raise ValueError(f'initial_pitch must be < pi/2 rad, got {self.initial_pitch}')
        for name in ('v_command_range', 'w_command_range'):
            object.__setattr__(self, name, _range(name, getattr(self, name)))
        ranges = {}
        for key, value in dict(self.randomise or {}).items():
            if key not in RANDOMISABLE:
                raise ValueError(f'randomise: unknown robot parameter {key!r}; one of '
                                 f'{", ".join(RANDOMISABLE)}')
            ranges[key] = _range(f'randomise[{key!r}]', value)
            if key in TERRAIN_RANDOMISABLE:
                for bound in ranges[key]:
                    try:
                        Terrain(**{key[len('terrain.'):]: bound})
                    except ValueError as error:
                        raise ValueError(f'randomise[{key!r}]: {error}') from None
        object.__setattr__(self, 'randomise', tuple(sorted(ranges.items())))

    @classmethod
    def of(cls, kwargs: Mapping, others: Tuple[str, ...] = ()) -> 'BalanceTask':
        """
        Return the task of an environment's keyword arguments (ValueError naming others).

        ``others`` are the environment's own arguments besides the task's, for the message.
        """
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - known)
        known |= set(others)
        if unknown:
            hint = ('; the episode length is episode_steps (both environments truncate '
                    'themselves)' if 'max_episode_steps' in unknown else '')
            raise ValueError(f'unknown argument(s) {", ".join(unknown)} of twbmr_ros/Balance-v0;'
                             f' the arguments are {", ".join(sorted(known))}{hint}')
        return cls(**kwargs)


class Episode:
    """What one episode draws from its generator, in this order."""

    def __init__(self, task: BalanceTask, rng: np.random.Generator):
        self.pitch = float(rng.uniform(-task.initial_pitch, task.initial_pitch))
        self.command = (float(rng.uniform(*task.v_command_range)),
                        float(rng.uniform(*task.w_command_range)))
        self.noise_seed = int(rng.integers(2 ** 31))
        drawn = {name: float(rng.uniform(low, high)) for name, (low, high) in task.randomise}
        self.robot = {name: value for name, value in drawn.items()
                      if name not in TERRAIN_RANDOMISABLE}
        self.terrain = {name[len('terrain.'):]: value for name, value in drawn.items()
                        if name in TERRAIN_RANDOMISABLE}


def reward(task: BalanceTask, state, command, torques, limit: float):
    """
    Return the reward of a step (floats, or arrays (N,)), from the true state after it.

    ``alive_weight - tracking_weight ((v - v_cmd)^2 + (psi' - psi'_cmd)^2) - pitch_weight
    pitch^2 - torque_weight (T_L^2 + T_R^2) / limit^2``; ``state`` is indexable as `State`
    (pitch [3], velocity [5], yaw_rate [7]).
    """
    speed_error, yaw_rate_error = state[5] - command[0], state[7] - command[1]
    tracking = speed_error * speed_error + yaw_rate_error * yaw_rate_error
    effort = (torques[0] * torques[0] + torques[1] * torques[1]) / (limit * limit)
    return (task.alive_weight - task.tracking_weight * tracking
            - task.pitch_weight * state[3] * state[3] - task.torque_weight * effort)


def _check_actions(action, shape) -> np.ndarray:
    try:
        raw = None if isinstance(action, str) else np.asarray(action)
    except (TypeError, ValueError):
        raw = None
    kind = None if raw is None else raw.dtype.kind
    if kind == 'O':         # Python objects (None, a dict, a mixed list): real numbers only
        kind = 'f' if all(isinstance(value, numbers.Real) and not isinstance(value, bool)
                          for value in raw.ravel().tolist()) else None
    if kind not in ('f', 'i', 'u'):
        what = {'c': 'complex numbers (the imaginary part is not a torque)',
                'b': 'booleans, not torques'}.get(kind, 'not numbers')
        raise ValueError(f'action must be wheel torques (T_L, T_R) in N m, real numbers of '
                         f'shape {shape}; got {action!r}: {what}')
    values = raw.astype(float)
    if values.shape != shape:
        raise ValueError(f'action must be wheel torques (T_L, T_R) in N m of shape {shape}, '
                         f'got shape {values.shape}')
    if not np.all(np.isfinite(values)):
        bad = np.argwhere(~np.isfinite(values))[:4].tolist()
        raise ValueError(f'action has non-finite torques (NaN or inf) at {bad}; nothing was '
                         'done')
    return values


RENDER_MODES = ('rgb_array',)
"""The render modes of both environments (``metadata['render_modes']``)."""


def _render_mode(render_mode):
    """Return ``render_mode`` if it is None or one of `RENDER_MODES`, else raise naming it."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f'render_mode={render_mode!r} is not a render mode of '
                         f'twbmr_ros/Balance-v0: its render_modes are {list(RENDER_MODES)} '
                         "(render() returns uint8 frames (height, width, 3); gymnasium.make's "
                         "render_mode='human' shows them in a window through pygame)")
    return render_mode


def _metadata(metadata: dict, setup: '_Setup') -> dict:
    """Return a class's metadata with the ``render_fps`` of a setup: one frame a step."""
    fps = 1.0 / (setup.steps_per_imu * setup.config.physics_period)
    return dict(metadata, render_fps=int(round(fps)) if abs(fps - round(fps)) < 1e-9 else fps)


class _Frames:
    """The renderer of an environment, made on the first frame asked for (none before)."""

    def __init__(self, config):
        self.config, self._renderer = config, None

    def draw(self, params, state):
        if self._renderer is None:      # matplotlib is imported here, at the first frame
            self._renderer = Renderer(self.config)
        return self._renderer.render(params, state)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class _Setup:
    """The configurations both environments start from (the nodes' files, lockstep)."""

    def __init__(self, task: BalanceTask):
        engine, controls = node_configs(task.params_files, simulator={'lockstep': True})
        self.config, self.robot = engine.config, engine.configs[0]
        self.name = engine.names[0]
        self.control = controls[0]
        self.limit = self.robot.max_wheel_torque
        self.fall_angle = self.control.control.fall_angle
        self.steps_per_imu = self.config.steps_per_imu

    def robot_config(self, episode: Episode):
        robot = self.robot
        if episode.robot:
            robot = replace(robot, robot=replace(robot.robot, **episode.robot))
        if episode.terrain:
            robot = replace(robot, terrain=replace(robot.terrain, **episode.terrain))
        start = replace(robot.start, pitch=episode.pitch)
        return replace(robot, start=start)


def _part(value, columns: slice, n: int):
    """Return the robots ``columns`` of a piece of an ARRAY engine state (views)."""
    if isinstance(value, np.ndarray):
        return value[..., columns] if value.ndim and value.shape[-1] == n else value
    if isinstance(value, tuple):
        parts = [_part(v, columns, n) for v in value]
        return type(value)(*parts) if hasattr(value, '_fields') else tuple(parts)
    return value


def _zeroed(values: np.ndarray, indices) -> np.ndarray:
    """Return a copy of ``values`` (N,) with zero at ``indices``."""
    values = values.copy()
    values[indices] = 0
    return values


def _joined(values):
    """Return the pieces of `_part` put back together, robots in order."""
    first = values[0]
    if isinstance(first, np.ndarray) and first.ndim:
        return np.concatenate(values, axis=-1)
    if isinstance(first, tuple):
        parts = [_joined(list(v)) for v in zip(*values)]
        return type(first)(*parts) if hasattr(first, '_fields') else tuple(parts)
    return first


def slipped(before, robot) -> np.ndarray:
    """
    Return whether a robot's wheel slipped in a step: at its end, or began to in it.

    Parameters
    ----------
    before : int or ndarray
        The engine's count of slips begun before the step (``RobotState.slip[0]``; (N,)
        for N robots).
    robot : RobotState
        The robot after the step (`twbmr_ros.core.simulator.engine.RobotState`).

    Returns
    -------
    ndarray of bool
        Shape () for one robot, (N,) for N.

    """
    wheels = robot.sim.wheels
    if wheels is None:
        return np.zeros(np.shape(robot.sim.fallen), dtype=bool)
    return np.asarray(((wheels.modes[0] != ROLLING) | (wheels.modes[1] != ROLLING))
                      | (robot.slip[0] > before))


def _spaces(limit: float):
    observation = spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float64)
    action = spaces.Box(-limit, limit, shape=(2,), dtype=np.float64)
    return observation, action


def sensor_models(setup: '_Setup') -> Tuple[str, ...]:
    """Return what of a setup the batch engine cannot run (its exact sensors do not), or ()."""
    reasons = []
    if replace(setup.config.sensors, noise_seed=0) != SensingConfig():
        reasons.append('sensor models (noise, bias, quantisation, latency)')
    if setup.robot.motor.enabled:
        reasons.append('a motor model')
    if setup.control.estimation.estimator == 'filter':
        reasons.append('the estimator (estimator: filter)')
    if setup.config.steps_per_imu != setup.config.steps_per_publish:
        reasons.append('an IMU faster than odom')
    return tuple(reasons)


def _reset_mask(mask, n: int, started: bool) -> np.ndarray:
    """Return the robots of ``options['reset_mask']`` (indices), or raise naming what is wrong."""
    values = np.asarray(mask)
    if values.dtype != np.bool_ or values.shape != (n,):
        raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},), got "
                         f'{values.dtype} of shape {values.shape}')
    if not values.any():
        raise ValueError("options['reset_mask'] is all false: it resets no robot")
    if not started:
        raise ValueError("options['reset_mask'] resets robots of running episodes: call "
                         'reset() without it first')
    return np.flatnonzero(values)


class BalanceEnv(gymnasium.Env):
    """
    One robot on the simulator's engine (see the module docstring).

    Parameters
    ----------
    render_mode : None or 'rgb_array'
        ``'rgb_array'``: `render` returns a frame of the robot after the last step
        (`twbmr_ros.core.render`); any other raises a ValueError.
    width, height : int
        The frames' size (pixels), 640 x 480 by default.
    camera : str
        ``'follow'`` (a camera that follows the robot from a fixed direction) or ``'side'``
        (from the robot's right: the pitch as it is).
    **kwargs
        `BalanceTask`.

    """

    metadata = {'render_modes': list(RENDER_MODES), 'render_fps': 200}

    def __init__(self, render_mode=None, width: int = 640, height: int = 480,
                 camera: str = 'follow', **kwargs):
        self.render_mode = _render_mode(render_mode)
        frames = frame_config(width, height, camera)
        task = BalanceTask.of(kwargs, RENDER_ARGUMENTS)
        self._configure(task, _Setup(task), frames)

    def _configure(self, task: BalanceTask, setup: '_Setup', frames: FrameConfig):
        self.task, self._setup = task, setup
        self.sample_period = setup.control.control.sample_period
        self.metadata = _metadata(type(self).metadata, setup)
        self.observation_space, self.action_space = _spaces(setup.limit)
        self._engine = self._state = self._controller = self._episode = None
        self._steps = self._slip_steps = 0
        self._frames = _Frames(frames)

    def render(self):
        """
        Return a frame of the robot now (uint8, (height, width, 3)), or None without render_mode.

        The frame is drawn only when asked for: stepping draws nothing.
        """
        if self.render_mode is None:
            return None
        if self._engine is None:
            raise ValueError('call reset() before render()')
        robot = self._engine.configs[0].robot
        return self._frames.draw(robot, self._state.robots[0].sim.state)

    def close(self):
        """Let the renderer go (if a frame was drawn)."""
        self._frames.close()

    @classmethod
    def of_setup(cls, task: BalanceTask, setup: '_Setup',
                 frames: FrameConfig = FrameConfig()) -> 'BalanceEnv':
        """Return an environment of a task whose files are read already (the vector one's)."""
        env = cls.__new__(cls)
        env.render_mode = None
        env._configure(task, setup, frames)
        return env

    def _observe(self, sample) -> np.ndarray:
        setup = self._setup
        odometry, wheels, imu = received(self._engine, sample, 0)
        controller = self._controller
        if odometry is not None:
            controller, _ = node.receive_odometry(setup.control, controller, odometry)
            controller, _ = node.receive_wheels(setup.control, controller, wheels)
        controller, values, _ = node.measure(setup.control, controller, imu)
        self._controller = controller
        if values is None:
            raise ValueError('the imu carries no orientation and the controller estimator is '
                             'direct: set estimator auto or filter in params_files')
        return np.array(tuple(values) + self._episode.command, dtype=np.float64)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """Start an episode; return ``(observation, info)``."""
        super().reset(seed=seed)
        if options:
            raise ValueError(f'unknown reset option(s) {", ".join(sorted(options))}')
        setup = self._setup
        episode = self._episode = Episode(self.task, self.np_random)
        config = replace(setup.config, sensors=replace(setup.config.sensors,
                                                       noise_seed=episode.noise_seed))
        self._engine = Engine(config, [(setup.name, setup.robot_config(episode))])
        self._controller = node.initial_controller(setup.control)
        self._steps = self._slip_steps = 0
        self._state, sample = self._engine.sample(self._engine.start())
        return self._observe(sample), {'time': 0.0, 'slipping': False, 'slip_steps': 0}

    def step(self, action):
        """Apply ``(T_L, T_R)`` for one sample; return obs, reward, terminated, truncated, info."""
        if self._engine is None:
            raise ValueError('call reset() before step()')
        torques = np.clip(_check_actions(action, (2,)), -self._setup.limit, self._setup.limit)
        engine, state = self._engine, self._state
        torques = (float(torques[0]), float(torques[1]))
        state = engine.take_torques(state, 0, torques, engine.config.step_nanoseconds(
            state.step), state.step + 1)
        before = state.robots[0]
        state = engine.integrate(state, engine.steps_per_imu)
        if state.step % engine.steps_per_publish == 0:
            state = engine.begin_period(state)
        state, sample = engine.sample(state)
        self._state, self._steps = state, self._steps + 1
        slipping = _slipped(before, state.robots[0])
        self._slip_steps += slipping
        sim = state.robots[0].sim
        true = sim.state
        observation = self._observe(sample)
        terminated = bool(sim.fallen or abs(true.pitch) > self._setup.fall_angle)
        value = float(reward(self.task, true, self._episode.command, torques,
                             self._setup.limit))
        truncated = self._steps >= self.task.episode_steps
        return observation, value, terminated, truncated, {
            'time': state.step * engine.config.physics_period, 'slipping': slipping,
            'slip_steps': self._slip_steps}


def _slipped(before, after) -> bool:
    """
    Whether a wheel slipped during one step, from a robot's engine state before and after.

    A wheel slipping as the step began or as it ended, or a slip begun within it (the
    engine's count of slips begun, `twbmr_ros.core.simulator.engine.RobotState.slip`).
    """
    def slips(robot):
        wheels = robot.sim.wheels
        return wheels is not None and any(wheels.modes)
    return bool(slips(before) or slips(after) or after.slip[0] > before.slip[0])


class BalanceVectorEnv(VectorEnv):
    """
    N robots on the batch engine (`ARRAY`), exact sensors (see the module docstring).

    Gymnasium 1.x semantics: ``metadata['autoreset_mode']`` is ``NEXT_STEP`` (the step after
    an episode ended resets that robot, returns its first observation with reward 0 and
    ignores its action); ``reset(seed=s)`` seeds robot i with ``s + i`` (or takes a list of
    seeds), ``reset()`` goes on with each robot's generator, ``reset(options={'reset_mask':
    mask})`` starts the robots of ``mask`` only; ``info`` holds arrays (N,): ``time``,
    ``slipping`` (a wheel slipped in this step: a finite ``terrain.friction``) and
    ``slip_steps`` (the steps of the episode a wheel slipped in).

    ``backend`` is the batch engine's (`twbmr_ros.core.simulator.kernel`: ``'auto'``, the compiled
    kernel where numba is installed, else ``'numpy'``); the compiled kernel runs the physics
    on its own threads.  On numpy, ``workers`` (default: the cores this process may use)
    threads take the physics of blocks of at least `MIN_BLOCK` robots each (numpy releases
    the GIL in its loops).  Robot for robot the result depends on neither.

    Realistic sensors (``params_files`` with sensor models, a motor model, an estimator or an
    IMU faster than the other sensors) need the sensor models and the controller's decoding
    of them per robot, which the batch engine does not have: then each robot runs on its own
    scalar engine (`BalanceEnv`'s, robot by robot in this process), with the same API and
    semantics and the single environment's episodes bit for bit, at the single
    environment's speed per robot (`sensor_models` says why).

    Frames (``render_mode='rgb_array'``; ``width``, ``height``, ``camera`` as `BalanceEnv`):
    `render` returns robot 0's, or with ``render_robots`` k > 1 the first k robots' in one
    frame of the same size, a grid of ``ceil(sqrt(k))`` columns (`twbmr_ros.core.render.tile`),
    each tile following its robot.
    """

    metadata = {'autoreset_mode': AutoresetMode.NEXT_STEP, 'render_modes': list(RENDER_MODES),
                'render_fps': 200}

    def __init__(self, num_envs: int = 1, render_mode=None, workers: Optional[int] = None,
                 backend: str = 'auto', width: int = 640, height: int = 480,
                 camera: str = 'follow', render_robots: int = 1, **kwargs):
        self.render_mode = _render_mode(render_mode)
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ValueError(f'num_envs must be an integer >= 1, got {num_envs!r}')
        if workers is not None and not (isinstance(workers, (int, np.integer))
                                        and workers >= 1):
            raise ValueError(f'workers must be an integer >= 1 or None, got {workers!r}')
        if isinstance(render_robots, bool) or not isinstance(render_robots, (int, np.integer)) \
                or not 1 <= render_robots <= num_envs:
            raise ValueError(f'render_robots must be an integer from 1 to num_envs '
                             f'({num_envs}), got {render_robots!r}')
        frames = frame_config(width, height, camera)
        self.render_robots = int(render_robots)
        rows, columns = tile_grid(self.render_robots)
        if frames.width // columns < 16 or frames.height // rows < 16:
            raise ValueError(f'render_robots={render_robots} leaves tiles of less than 16 '
                             f'pixels in a frame of {frames.width} x {frames.height}')
        self._frames = _Frames(frame_config(frames.width // columns, frames.height // rows,
                                            camera) if self.render_robots > 1 else frames)
        self._frame_size = (frames.height, frames.width)
        self._xp = array_math(backend)         # a BackendError (ValueError) names a bad one
        self.task = BalanceTask.of(kwargs, RENDER_ARGUMENTS + ('render_robots',))
        setup = self._setup = _Setup(self.task)
        self.sample_period = setup.control.control.sample_period
        self.metadata = _metadata(type(self).metadata, setup)
        self.num_envs = int(num_envs)
        self.sensor_models = sensor_models(setup)
        self._singles = [BalanceEnv.of_setup(self.task, setup) for _ in range(self.num_envs)] \
            if self.sensor_models else None
        self.single_observation_space, self.single_action_space = _spaces(setup.limit)
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space,
                                                               self.num_envs)
        self._rngs = [None] * self.num_envs
        self._episodes = [None] * self.num_envs
        self._coefficients = [None] * self.num_envs
        self._state = self._observations = None
        self._started = False
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._commands = np.zeros((2, self.num_envs))
        self._base_coefficients = self._one_coefficients = Dynamics(
            setup.robot.robot, setup.robot.model, setup.robot.terrain).co
        # Each robot's ground (its friction: the wheels may slip) and its slips this episode.
        self._terrains = [setup.robot.terrain] * self.num_envs
        self._slip_steps = np.zeros(self.num_envs, dtype=np.int64)
        # Each robot's ground, for the IMU's orientation (R_P Rz(psi) Ry(theta)).
        self._planes = [plane(setup.robot.terrain)] * self.num_envs
        self._ground = stack_planes(self._planes)
        if self._xp is not ARRAY:   # the compiled kernel takes every robot's constants
            self._base_coefficients = stack_coefficients([self._base_coefficients] * num_envs)
        # The physics of blocks of robots in threads (numpy releases the GIL in its loops);
        # each robot computes the same, bit for bit, whatever the blocks.
        count = usable_cores() if workers is None else int(workers)
        count = max(1, min(count, self.num_envs // MIN_BLOCK)) if self._xp is ARRAY else 1
        bounds = np.linspace(0, self.num_envs, count + 1).astype(int)
        self._blocks = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        self._pool = ThreadPoolExecutor(count) if count > 1 else None
        self._block_engines = None

    def _begin(self, indices, seeds=None):
        """Start new episodes of the robots ``indices`` (their generators reseeded if given)."""
        setup = self._setup
        for k, i in enumerate(indices):
            if seeds is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(None if seeds is None else seeds[k])
            episode = self._episodes[i] = Episode(self.task, self._rngs[i])
            self._commands[:, i] = episode.command
            if episode.robot or episode.terrain:
                robot = replace(setup.robot.robot, **episode.robot)
                terrain = replace(setup.robot.terrain, **episode.terrain)
                self._coefficients[i] = Dynamics(robot, setup.robot.model, terrain).co
                self._planes[i] = plane(terrain)
                self._terrains[i] = terrain
        if any(key in TERRAIN_RANDOMISABLE for key, _ in self.task.randomise):
            self._ground = stack_planes(self._planes)
        self._steps[indices] = 0
        self._slip_steps[indices] = 0

    def _slips(self):
        """Return each robot's slip model (None where it never slips), None if none slips."""
        if not any(terrain.slips for terrain in self._terrains):
            return None
        models = []
        for i, terrain in enumerate(self._terrains):
            robot, co = self._setup.robot.robot, self._coefficients[i]
            if self._episodes[i].robot:
                robot = replace(robot, **self._episodes[i].robot)
            models.append(terrain_slip_model(robot, self._one_coefficients if co is None
                                             else co, terrain))
        return models

    def _engine(self):
        setup = self._setup
        coefficients = self._base_coefficients
        if self.task.randomise:
            coefficients = stack_coefficients(self._coefficients)
        return Engine(setup.config, [(setup.name, setup.robot)], xp=self._xp,
                      coefficients=[coefficients], slips=self._slips())

    def _restack(self, indices):
        """Put the new robots of ``indices`` into the engine's stacked constants (in place)."""
        stacked = self._engine_now.coefficients[0]
        for i in indices:
            for column, value in zip(stacked, self._coefficients[i]):
                column[i] = value
        # A new robot's ground may be inclined where the engines' were not (or the reverse):
        # each decides afresh whether its steps add the slope's terms (model.is_tilted).
        for engine in [self._engine_now] + (self._block_engines or []):
            engine.tilted = tuple(is_tilted(co, ARRAY) for co in engine.coefficients)

    def _initial_columns(self, indices) -> np.ndarray:
        start = self._setup.robot.start
        columns = np.array([replace(start, pitch=self._episodes[i].pitch).state
                            for i in indices], dtype=float).T
        return columns

    def _observe(self) -> np.ndarray:
        """Return what each controller measures (as the node decodes imu and odom)."""
        state = self._state.robots[0].sim.state
        measured = measured_pitch(state[3], state[4], ARRAY, self._ground)
        return np.stack((measured, state[5], state[6], state[7], self._commands[0],
                         self._commands[1]), axis=1)

    def _integrate(self, state):
        """Take one sample's physics steps of every robot (in blocks, in threads)."""
        engine = self._engine_now
        if self._pool is None or engine.slip_models[0] is not None:
            # (robots whose wheels may slip step in this thread: their slips one by one)
            return engine.integrate(state, engine.steps_per_imu)
        n = self.num_envs
        if self._block_engines is None:
            self._block_engines = [
                Engine(engine.config, list(zip(engine.names, engine.configs)), xp=ARRAY,
                       coefficients=[_part(engine.coefficients[0], block, n)])
                for block in self._blocks]

        def run(index):
            part = _part(state, self._blocks[index], n)
            block_engine = self._block_engines[index]
            return block_engine.integrate(part, block_engine.steps_per_imu)
        return _joined(list(self._pool.map(run, range(len(self._blocks)))))

    def _step_each(self, torques: np.ndarray):
        """Step each robot on its own engine (sensor models), with the same autoreset."""
        n = self.num_envs
        observations = np.empty((n, 6))
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        times = np.zeros(n)
        slipping = np.zeros(n, dtype=bool)
        for i, env in enumerate(self._singles):
            if self._autoreset[i]:
                observations[i], _ = env.reset()
                self._slip_steps[i] = 0
                continue
            before = env._state.robots[0].slip[0]
            observations[i], rewards[i], terminated[i], truncated[i], info = env.step(
                torques[i])
            times[i] = info['time']
            slipping[i] = slipped(before, env._state.robots[0])
        self._autoreset = terminated | truncated
        self._observations = observations
        self._slip_steps += slipping
        return observations.copy(), rewards, terminated, truncated, {
            'time': times, 'slipping': slipping, 'slip_steps': self._slip_steps.copy()}

    def render(self):
        """
        Return a frame of robot 0, or of the first ``render_robots`` side by side.

        uint8, shape (height, width, 3); with ``render_robots`` k > 1 a grid of
        ``ceil(sqrt(k))`` columns, robot i in row ``i // columns``, each tile followed by
        its own camera.  None without render_mode.
        """
        if self.render_mode is None:
            return None
        if not self._started:
            raise ValueError('call reset() before render()')
        frames = [self._frames.draw(*self._robot_now(i)) for i in range(self.render_robots)]
        if self.render_robots == 1:
            return frames[0]
        return tile(frames, *self._frame_size)

    def _robot_now(self, index: int):
        """Return robot ``index``'s parameters and state now."""
        if self._singles is not None:
            env = self._singles[index]
            return env._engine.configs[0].robot, env._state.robots[0].sim.state
        robot = self._setup.robot.robot
        if self._episodes[index].robot:
            robot = replace(robot, **self._episodes[index].robot)
        return robot, self._state.robots[0].sim.state[:, index]

    def close_extras(self, **kwargs):
        """Stop the threads; let the renderer go."""
        self._frames.close()
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def reset(self, *, seed=None, options: Optional[dict] = None):
        """
        Start every robot's episode; return ``(observations (N, 6), info)``.

        ``options={'reset_mask': mask}`` (a bool array (N,), Gymnasium 1.x) starts those of
        the robots where ``mask`` is true only; the others go on.  Without ``seed`` each
        robot's generator goes on from where it is (seeded by an earlier ``reset(seed=...)``,
        else from fresh entropy).
        """
        options = dict(options or {})
        mask = options.pop('reset_mask', None)
        if options:
            raise ValueError(f'unknown reset option(s) {", ".join(sorted(options))}; the '
                             'option is reset_mask')
        n = self.num_envs
        if seed is None:
            seeds = None
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f'seed must be an int or {n} seeds, got {len(seeds)}')
        if mask is not None:
            return self._reset_some(_reset_mask(mask, n, self._started), seeds)
        self._started = True
        if self._singles is not None:
            observations = [env.reset(seed=None if seeds is None else seeds[i])[0]
                            for i, env in enumerate(self._singles)]
            self._observations = np.array(observations)
            self._autoreset[:] = False
            self._slip_steps[:] = 0
            return self._observations.copy(), self._reset_info(np.zeros(n))
        if not self.task.randomise:
            self._coefficients = [None] * n
        self._begin(range(n), seeds)
        self._engine_now = engine = self._engine()
        self._block_engines = None
        sim = SimulationState(step=0, state=self._initial_columns(range(n)),
                              fallen=np.zeros(n, dtype=bool))
        self._state = engine.start([sim], sensors=False)
        self._autoreset[:] = False
        return self._observe(), self._reset_info(np.zeros(n))

    def _reset_info(self, times):
        """Return the info of a reset: the times, no slip yet in the robots just started."""
        return {'time': times, 'slipping': np.zeros(self.num_envs, dtype=bool),
                'slip_steps': self._slip_steps.copy()}

    def _reset_some(self, indices: np.ndarray, seeds):
        """Start the episodes of the robots ``indices`` only (``reset_mask``)."""
        mine = None if seeds is None else [seeds[i] for i in indices]
        if self._singles is not None:
            for k, i in enumerate(indices):
                self._observations[i] = self._singles[i].reset(
                    seed=None if mine is None else mine[k])[0]
            self._autoreset[indices] = False
            self._slip_steps[indices] = 0
            times = np.array([env._state.step * env._engine.config.physics_period
                              for env in self._singles])
            return self._observations.copy(), self._reset_info(times)
        self._state = self._restart(self._state, indices, mine)
        self._autoreset[indices] = False
        return self._observe(), self._reset_info(self._times())

    def _restart(self, state, indices, seeds=None):
        """Return the engine state with new episodes of the robots ``indices`` begun."""
        self._begin(indices, seeds)
        if self.task.randomise:
            if self._engine_now.slip_models[0] is not None or any(
                    self._terrains[i].slips for i in indices):
                self._engine_now, self._block_engines = self._engine(), None   # new grips
            else:
                self._restack(indices)
        sim = state.robots[0].sim
        columns = sim.state.copy()
        columns[:, indices] = self._initial_columns(indices)
        fallen = sim.fallen.copy()
        fallen[indices] = False
        sim = sim._replace(state=columns, fallen=fallen)
        if sim.wheels is not None:      # the new episodes' wheels roll
            sim = sim._replace(wheels=Wheels(*(tuple(_zeroed(side, indices) for side in group)
                                               for group in sim.wheels)))
        # As a new engine starts: no command in force (the ignored action's is dropped).
        command = state.robots[0].command
        held = (command.torques[0].copy(), command.torques[1].copy())
        held[0][indices] = 0.0
        held[1][indices] = 0.0
        return state._replace(robots=(state.robots[0]._replace(
            sim=sim, command=command._replace(torques=held)),))

    def _times(self) -> np.ndarray:
        """Return each robot's time in its episode (s)."""
        config = self._setup.config
        return self._steps * config.steps_per_imu * config.physics_period

    def step(self, actions):
        """Apply torques (N, 2) for a sample; return obs, rewards, terminated, truncated, info."""
        if not self._started:
            raise ValueError('call reset() before step()')
        setup = self._setup
        torques = np.clip(_check_actions(actions, (self.num_envs, 2)), -setup.limit,
                          setup.limit)
        if self._singles is not None:
            return self._step_each(torques)
        engine, state = self._engine_now, self._state
        resetting = np.flatnonzero(self._autoreset)
        torques = (torques[:, 0].copy(), torques[:, 1].copy())
        state = engine.take_torques(state, 0, torques, engine.config.step_nanoseconds(
            state.step), state.step + 1)
        before = state.robots[0].slip[0]
        state = self._integrate(state)
        slipping = slipped(before, state.robots[0])
        self._steps += 1
        if resetting.size:
            state = self._restart(state, resetting)
            slipping[resetting] = False
        self._slip_steps += slipping
        self._state = state
        sim = state.robots[0].sim
        true = sim.state
        terminated = sim.fallen | (np.abs(true[3]) > setup.fall_angle)
        rewards = reward(self.task, true, self._commands, torques, setup.limit)
        truncated = self._steps >= self.task.episode_steps
        if resetting.size:
            terminated[resetting] = False
            truncated[resetting] = False
            rewards[resetting] = 0.0
        self._autoreset = terminated | truncated
        return self._observe(), rewards, terminated, truncated, {
            'time': self._times(), 'slipping': slipping, 'slip_steps': self._slip_steps.copy()}
