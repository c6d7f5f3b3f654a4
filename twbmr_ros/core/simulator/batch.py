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
N robots at once: the stacked constants and gains, and the vectorised closed loop.

Everything here works on numpy arrays with one column per robot.  States are arrays of shape
``(8, N)`` whose rows are the fields of `twbmr_ros.core.physics.model.State` (``x_c, y_c, x,
pitch, yaw, velocity, pitch_rate, yaw_rate``).

Nothing is written again: `batch_coefficients` stacks the per-robot
`twbmr_ros.core.physics.model.coefficients` (of any model variant, even mixed) into arrays
and `stack_gains` the per-robot `Gains`; `simulate_batch` runs the single-robot closed loop
`twbmr_ros.core.simulator.closed_loop._run` (its physics step
`twbmr_ros.core.simulator.simulation.physics_step`, with `rk4_step`, and its supervisor and
`twbmr_ros.core.controller.law.law`) with the array namespace `ARRAY` instead of `SCALAR`.  The
tests hold each of these functions on arrays to the single-robot code to 1e-12 (in fact they
agree bit for bit).

`build_robots` turns columns of parameter values into `RobotParams`, marking impossible
robots (for example body inertias that break the triangle inequality) instead of raising;
`design_each` designs the node's LQR for every robot, sharing identical designs.

`_nodes_batch` makes N robots of the nodes' own loop
(`twbmr_ros.core.simulator.closed_loop._run_nodes`, every sensor and motor model, the controller
core with its estimator) one: the engine's one robot of arrays with the sensor models of all
(each robot its own noise stream) and the controllers stacked (`stack_controllers`).
"""

from dataclasses import fields, replace
import math
from typing import Dict, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from .closed_loop import _run, lockstep_engine
from .engine import Engine
from .kernel import array_math
from .scenario import Manoeuvre, schedule, simulator_config
from .simulation import SimulationState, terrain_slip_model
from ..controller.config import ControllerConfig
from ..controller.estimation import stack_filter_gains
from ..controller.lqr import ControlDesignError, design_lqr, Gains, linearize
from ..controller.supervisor import Controller
from ..physics.model import Coefficients, coefficients, stack_coefficients, State
from ..physics.robot import ParameterError, RobotParams, stack_robot_params
from ..physics.terrain import plane, stack_planes, Terrain
from ..xp import ARRAY

STATE_ROWS = State._fields
"""Row names of a batch state array, shape (8, N)."""

PITCH = STATE_ROWS.index('pitch')
"""Row of the pitch in a batch state array (the pitch metrics of `simulate_batch`)."""


class BatchShapeError(ValueError):
    """An array whose shape does not fit the number of robots; the message names it."""


class MixedPeriodError(ValueError):
    """Gains designed for different control periods cannot run in one batch."""


# --------------------------------------------------------------------------------------------
# Robots and their constants
# --------------------------------------------------------------------------------------------

INERTIA_COLUMNS = ('I1', 'I2', 'I3')
"""Names `build_robots` accepts for the components of ``body_inertia``."""

ROBOT_COLUMNS = INERTIA_COLUMNS + tuple(f.name for f in fields(RobotParams)
                                        if f.name != 'body_inertia')
"""Every column name `build_robots` accepts."""


class UnknownColumnError(ValueError):
    """A parameter column that is not a robot parameter; the message lists the valid ones."""


def build_robots(columns: Mapping[str, Sequence[float]], base: Optional[RobotParams] = None,
                 ) -> Tuple[Tuple[Optional[RobotParams], ...], Tuple[str, ...]]:
    """
    Build N robots from columns of parameter values, marking the impossible ones.

    Parameters
    ----------
    columns : mapping of str to sequence of float
        `ROBOT_COLUMNS` name to N values (``I1``, ``I2``, ``I3`` are the body inertias in
        kg m^2, the other names are `RobotParams` fields in their units); a scalar is used
        for every robot.
    base : RobotParams, optional
        The values of the parameters not given (default `RobotParams()`).

    Returns
    -------
    robots : tuple of RobotParams or None
        None where the values are invalid (for example inertias that break the triangle
        inequality): such robots are not to be simulated.
    reasons : tuple of str
        ``''`` for a valid robot, else the `ParameterError` message naming the rule.

    Raises
    ------
    UnknownColumnError
        For a name that is not in `ROBOT_COLUMNS`.
    BatchShapeError
        If the columns have different lengths.

    """
    base = RobotParams() if base is None else base
    for name in columns:
        if name not in ROBOT_COLUMNS:
            raise UnknownColumnError(f'unknown robot parameter {name!r}; known are '
                                     f'{", ".join(ROBOT_COLUMNS)}')
    arrays = {name: np.atleast_1d(np.asarray(values, dtype=float))
              for name, values in columns.items()}
    sizes = {a.size for a in arrays.values() if a.size != 1} or {1}
    if len(sizes) != 1:
        raise BatchShapeError('robot parameter columns must have one length (or be scalars); '
                              'got ' + ', '.join(f'{n}: {a.size}' for n, a in arrays.items()))
    count = sizes.pop()
    defaults = {f.name: getattr(base, f.name) for f in fields(RobotParams)}
    robots, reasons = [], []
    for i in range(count):
        values = dict(defaults)
        inertia = list(base.body_inertia)
        for name, array in arrays.items():
            value = float(array[i if array.size > 1 else 0])
            if name in INERTIA_COLUMNS:
                inertia[INERTIA_COLUMNS.index(name)] = value
            else:
                values[name] = value
        values['body_inertia'] = tuple(inertia)
        try:
            robots.append(RobotParams(**values))
            reasons.append('')
        except ParameterError as error:
            robots.append(None)
            reasons.append(str(error))
    return tuple(robots), tuple(reasons)


def batch_coefficients(robots: Sequence[RobotParams],
                       variant: Union[str, Sequence[str]] = 'exact',
                       terrain: Union[Terrain, Sequence[Terrain]] = Terrain()) -> Coefficients:
    """
    Return the model constants of N robots as arrays (`stack_coefficients` of each robot's).

    Parameters
    ----------
    robots : sequence of RobotParams
        The robots, length N (each validated by `RobotParams`).
    variant : str or sequence of str
        One model variant for all robots or one per robot (see `MODEL_VARIANTS`).
    terrain : Terrain or sequence of Terrain
        One ground for all robots or one per robot (default the flat floor).

    Returns
    -------
    Coefficients
        Fields of shape (N,).

    """
    if len(robots) == 0:
        raise BatchShapeError('a batch needs at least one robot, got none')
    variants = [variant] * len(robots) if isinstance(variant, str) else list(variant)
    if len(variants) != len(robots):
        raise BatchShapeError(
            f'variant must be one name or one per robot: {len(variants)} names for '
            f'{len(robots)} robots')
    return stack_coefficients(_each_coefficients(robots, variants,
                                                 _terrains(terrain, len(robots))))


def _each_coefficients(robots, variants, terrains) -> list:
    """Return each robot's `coefficients` (computed once for robots that repeat)."""
    keys = list(zip(robots, variants, terrains))
    known = {key: coefficients(*key) for key in set(keys)}   # a fleet repeats its robots
    return [known[key] for key in keys]


def batch_slips(robots: Sequence[RobotParams], variant: Union[str, Sequence[str]] = 'exact',
                terrain: Union[Terrain, Sequence[Terrain]] = Terrain()) -> list:
    """
    Return the slip model of each of N robots, None where its ground never slips.

    Parameters
    ----------
    robots, variant, terrain
        As `batch_coefficients`' (N robots; one variant and ground, or one per robot).

    Returns
    -------
    list of SlipModel or None
        Per robot `twbmr_ros.core.simulator.simulation.terrain_slip_model`'s: what the batch
        engine's robots whose ``terrain.friction`` is finite slip by
        (`twbmr_ros.core.physics.slip`), for ``Engine(..., slips=...)``.

    """
    terrains = _terrains(terrain, len(robots))
    if not any(ground.slips for ground in terrains):
        return [None] * len(robots)
    variants = [variant] * len(robots) if isinstance(variant, str) else list(variant)
    return [terrain_slip_model(robot, co, ground) for robot, co, ground in
            zip(robots, _each_coefficients(robots, variants, terrains), terrains)]


def _terrains(terrain: Union[Terrain, Sequence[Terrain]], n: int) -> list:
    """Return the ground of each of ``n`` robots: one `Terrain` for all, or one per robot."""
    terrains = [terrain] * n if isinstance(terrain, Terrain) else list(terrain)
    if len(terrains) != n:
        raise BatchShapeError(
            f'terrain must be one Terrain or one per robot: {len(terrains)} for {n} robots')
    return terrains


def stack_states(states: Sequence[State]) -> np.ndarray:
    """Return N `State` tuples as a batch state array, shape (8, N)."""
    if len(states) == 0:
        raise BatchShapeError('a batch needs at least one state, got none')
    return np.array([tuple(s) for s in states], dtype=float).T.copy()


def unstack_states(states: np.ndarray) -> Tuple[State, ...]:
    """Return a batch state array, shape (8, N), as N `State` tuples."""
    return tuple(State(*(float(v) for v in column)) for column in np.asarray(states).T)


def _check_states(states, n: int) -> np.ndarray:
    states = np.asarray(states, dtype=float)
    if states.shape != (8, n):
        raise BatchShapeError(
            f'states must have shape (8, N) = (8, {n}) with rows {", ".join(STATE_ROWS)}; '
            f'got {states.shape}')
    return states


# --------------------------------------------------------------------------------------------
# Controller
# --------------------------------------------------------------------------------------------

class BatchGains(NamedTuple):
    """The `Gains` of N robots, stacked (see `stack_gains`)."""

    gain: np.ndarray
    """K of every robot, shape (N, 2, 6) (N m per unit of `AUGMENTED_STATE`)."""
    feedforward: np.ndarray
    """F of every robot, shape (N, 3, 2), see `Gains.feedforward`."""
    period: float
    """Control period T (s), the same for all."""
    k_rows: tuple = ()
    """K as ``k_rows[wheel][column]``, contiguous arrays of shape (N,) (what the law reads)."""
    f_rows: tuple = ()
    """F as ``f_rows[row][column]``, contiguous arrays of shape (N,)."""
    acceleration_feedforward: Optional[np.ndarray] = None
    """F_a of every robot, shape (N, 3, 2), see `Gains.acceleration_feedforward`."""
    a_rows: tuple = ()
    """F_a as ``a_rows[row][column]``, contiguous arrays of shape (N,)."""
    speed_per_jerk: Optional[np.ndarray] = None
    """``mu`` of every robot (s^2), shape (N,), see `Gains.speed_per_jerk`."""
    nmp_time: Optional[np.ndarray] = None
    """``1 / omega_z`` of every robot (s), shape (N,), see `Gains.nmp_time`."""
    grade_lean: Optional[np.ndarray] = None
    """``c`` of every robot (rad/m), shape (N,), see `Gains.grade_lean`."""


def stack_gains(per_robot: Sequence[Gains]) -> BatchGains:
    """
    Stack the gains of N robots for `twbmr_ros.core.controller.law.law` on arrays.

    Raises
    ------
    MixedPeriodError
        If the gains were designed for different periods.

    """
    if len(per_robot) == 0:
        raise BatchShapeError('a batch needs at least one set of gains, got none')
    periods = {g.period for g in per_robot}
    if len(periods) != 1:
        raise MixedPeriodError(
            f'all gains of a batch must share one control period; got {sorted(periods)} s')
    gain = np.array([g.gain for g in per_robot], dtype=float)
    feedforward = np.array([g.feedforward for g in per_robot], dtype=float)
    acceleration = np.array([g.acceleration_feedforward for g in per_robot], dtype=float)
    return BatchGains(gain=gain, feedforward=feedforward, period=periods.pop(),
                      k_rows=tuple(tuple(gain[:, w, c].copy() for c in range(6))
                                   for w in range(2)),
                      f_rows=tuple(tuple(feedforward[:, r, c].copy() for c in range(2))
                                   for r in range(3)),
                      acceleration_feedforward=acceleration,
                      a_rows=tuple(tuple(acceleration[:, r, c].copy() for c in range(2))
                                   for r in range(3)),
                      speed_per_jerk=np.array([g.speed_per_jerk for g in per_robot]),
                      nmp_time=np.array([g.nmp_time for g in per_robot]),
                      grade_lean=np.array([g.grade_lean for g in per_robot]))


def design_each(robots: Sequence[RobotParams],
                configs: Union[ControllerConfig, Sequence[ControllerConfig], None] = None,
                ) -> Tuple[Tuple[Optional[Gains], ...], Tuple[Optional[Exception], ...]]:
    """
    Design the controller of every robot with `design_lqr`, as the controller node does.

    Robots whose linearisation and weights are identical share one design (for example
    robots that differ only in I1, which does not enter the model at rest).

    Parameters
    ----------
    robots : sequence of RobotParams
        N robots.
    configs : ControllerConfig or sequence of them, optional
        One for all or one per robot (default `ControllerConfig()`).

    Returns
    -------
    designs : tuple of Gains or None
        Per robot; None where the design failed.
    errors : tuple of ControlDesignError or None
        Per robot: None, or why the design failed.

    """
    if configs is None or isinstance(configs, ControllerConfig):
        configs = [configs or ControllerConfig()] * len(robots)
    if len(configs) != len(robots):
        raise BatchShapeError(
            f'configs must be one or one per robot: {len(configs)} for {len(robots)} robots')
    cache: Dict[tuple, tuple] = {}
    designs, errors = [], []
    for params, config in zip(robots, configs):
        a, b = linearize(params)
        key = (a.tobytes(), b.tobytes(), config)
        if key not in cache:
            try:
                cache[key] = (design_lqr(params, config), None)
            except ControlDesignError as error:
                cache[key] = (None, error)
        designs.append(cache[key][0])
        errors.append(cache[key][1])
    return tuple(designs), tuple(errors)


def design_gains(robots: Sequence[RobotParams],
                 configs: Union[ControllerConfig, Sequence[ControllerConfig], None] = None,
                 ) -> BatchGains:
    """
    Design and stack the controllers of N robots (see `design_each`).

    Raises
    ------
    ControlDesignError
        If some robot cannot be stabilised (the message names its index).

    """
    designs, errors = design_each(robots, configs)
    for index, error in enumerate(errors):
        if error is not None:
            raise type(error)(f'robot {index} ({robots[index]}): {error}')
    return stack_gains(designs)


WEIGHTS = tuple(f.name for f in fields(ControllerConfig)
                if f.name.startswith('q_') or f.name == 'r_torque')
"""The LQR weights of a `ControllerConfig`: what the controllers of a batch may differ in."""


def stack_controllers(configs: Sequence[Controller], xp=ARRAY) -> Controller:
    """
    Return the controllers of N robots as one, for the controller core on arrays.

    Parameters
    ----------
    configs : sequence of Controller
        Each robot's controller (`twbmr_ros.core.controller.supervisor.build_controller`),
        with the built-in LQR; they may differ in the robot and the
        weights (hence in the gains), the other settings must be the same.
    xp : ArrayMath
        The array namespace (`ARRAY`, or a backend's,
        `twbmr_ros.core.simulator.kernel.array_math`).

    Returns
    -------
    Controller
        On arrays (``xp``): the robots, the gains and the estimators stacked.

    Raises
    ------
    BatchShapeError
        If the controllers differ in a setting they must share, or one runs a law object.

    """
    configs = list(configs)
    if not configs:
        raise BatchShapeError('a batch needs at least one controller, got none')
    first = configs[0]
    for index, config in enumerate(configs):
        if config.custom_law is not None:
            raise BatchShapeError(f'controller {index} runs the law {config.law}: a batch runs '
                                  'the built-in LQR (a law object runs one robot at a time)')
        shared = (config.estimation, config.sensor_timeout, config.sensor_stall_timeout,
                  config.start_enabled, config.cmd_vel_stamped, config.control.replace(**{
                      name: getattr(first.control, name) for name in WEIGHTS}))
        if shared != (first.estimation, first.sensor_timeout, first.sensor_stall_timeout,
                      first.start_enabled, first.cmd_vel_stamped, first.control):
            raise BatchShapeError(f'controller {index} differs from controller 0 in more than '
                                  'the robot and the weights')
    filters = None if first.filter_gains is None else stack_filter_gains(
        [config.filter_gains for config in configs])
    return first._replace(
        robot=stack_robot_params([config.robot for config in configs]),
        gains=stack_gains([config.gains for config in configs]), filter_gains=filters, xp=xp)


def _nodes_batch(engines: Sequence[Engine], controllers: Sequence[Controller],
                 xp=ARRAY) -> Tuple[Engine, list]:
    """
    Return N robots of the nodes' loop as one batch, for `_run_nodes` on arrays.

    Parameters
    ----------
    engines : sequence of Engine
        The simulator of each robot alone (`SCALAR`, one robot; from the same parameter
        files but for the robot parameters and the ``noise_seed``).
    controllers : sequence of Controller
        Each robot's controller (see `stack_controllers`).
    xp : ArrayMath
        `ARRAY`, or a backend's namespace (`twbmr_ros.core.simulator.kernel.array_math`).

    Returns
    -------
    engine : Engine
        One robot of arrays (``xp``) with the sensor models of all: robot i draws the noise
        stream of ``engines[i]``.
    controllers : list
        One `Controller` on arrays, for ``_run_nodes(engine, controllers, ...)``.

    Raises
    ------
    BatchShapeError
        If the simulators differ in more than the robot, the model variant and the noise
        seed, or the controllers in more than the robot and the weights.

    """
    first = engines[0]
    shared = _but_robot(first.configs[0])
    for index, engine in enumerate(engines):
        if len(engine.configs) != 1 or _but_robot(engine.configs[0]) != shared \
                or _but_robot(engine.config) != _but_robot(first.config):
            raise BatchShapeError(f'simulator {index} differs from simulator 0 in more than '
                                  'the robot, the model and the noise seed, or has several '
                                  'robots')
    engine = Engine(first.config, [(first.names[0], first.configs[0])], xp=xp,
                    batch=[engine.configs[0] for engine in engines])
    return engine, [stack_controllers(controllers, xp)]


def _but_robot(config):
    """Return a `SimulatorConfig` without what the robots of a batch may differ in."""
    return replace(config, robot=RobotParams(), model='exact',
                   sensors=replace(config.sensors, noise_seed=0))


# --------------------------------------------------------------------------------------------
# Closed loop
# --------------------------------------------------------------------------------------------

class BatchResult(NamedTuple):
    """What `simulate_batch` returns (SI units; N robots)."""

    t: np.ndarray
    """Times of the recorded samples (s), shape (samples,)."""
    records: Dict[str, np.ndarray]
    """Recorded state rows by `State` field name, each shape (samples, N)."""
    final_states: np.ndarray
    """States at the end, shape (8, N)."""
    fallen: np.ndarray
    """Robots that reached the ground or that the controller found fallen, shape (N,)."""
    fall_time: np.ndarray
    """Time of the first fall (s), NaN where none, shape (N,)."""
    peak_deviation: np.ndarray
    """Largest ``|pitch(t) - pitch(t0)|`` over the metric window (rad), shape (N,); NaN
    without a window."""
    rms_deviation: np.ndarray
    """RMS of ``pitch(t) - pitch(t0)`` over the metric window (rad), shape (N,)."""
    peak_pitch: np.ndarray
    """Largest ``|pitch|`` over the metric window (rad), shape (N,)."""
    slip_time: Optional[np.ndarray] = None
    """How long a wheel slipped (s; physics steps at whose end one slipped), shape (N,):
    zero where the ground never lets it (``terrain.friction`` = .inf)."""


class PitchWindow:
    """
    The falls and the pitch metrics of N robots, taken physics step by physics step.

    Parameters
    ----------
    initial_pitch : ndarray, shape (N,)
        The pitch at step 0 (rad).
    dt : float
        The physics period (s).
    window : (float, float), optional
        ``(t0, t1)`` (s): the metrics are those of ``pitch(t) - pitch(t0)`` over
        ``t0 < t <= t1``; without a window they are NaN.

    """

    def __init__(self, initial_pitch, dt: float, window: Optional[Tuple[float, float]] = None):
        n = initial_pitch.shape[0]
        self.dt = dt
        self.first, self.last = (-1, -1) if window is None else (
            int(round(window[0] / dt)), int(round(window[1] / dt)))
        self.fall_time = np.full(n, math.nan)
        self.reference_pitch = initial_pitch.copy()
        self.peak, self.peak_abs, self.squares = np.zeros(n), np.zeros(n), np.zeros(n)
        self.count = 0

    def observe(self, step_index: int, pitch, fallen) -> None:
        """Take the pitch (rad, shape (N,)) and the falls (bool, (N,)) after a physics step."""
        new_fall = fallen & np.isnan(self.fall_time)
        if new_fall.any():
            self.fall_time[new_fall] = step_index * self.dt
        if self.first >= 0:
            if step_index == self.first:
                self.reference_pitch = pitch.copy()
            elif self.first < step_index <= self.last:
                deviation = pitch - self.reference_pitch
                np.maximum(self.peak, np.abs(deviation), out=self.peak)
                np.maximum(self.peak_abs, np.abs(pitch), out=self.peak_abs)
                self.squares += deviation * deviation
                self.count += 1

    def result(self) -> dict:
        """
        Return ``fallen``, ``fall_time`` and the metrics, as the fields of `BatchResult`.

        The metrics are NaN (not measured) without a window, and for a robot that was down
        by the window's start (its pitch after that is not a response to anything).
        """
        nan, count = np.full(self.fall_time.shape, math.nan), self.count
        if not count:
            return {'fallen': ~np.isnan(self.fall_time), 'fall_time': self.fall_time,
                    'peak_deviation': nan, 'rms_deviation': nan, 'peak_pitch': nan}
        down = self.fall_time <= self.first * self.dt
        return {'fallen': ~np.isnan(self.fall_time), 'fall_time': self.fall_time,
                'peak_deviation': np.where(down, math.nan, self.peak),
                'rms_deviation': np.where(down, math.nan, np.sqrt(self.squares / count)),
                'peak_pitch': np.where(down, math.nan, self.peak_abs)}


def simulate_batch(robots: Sequence[RobotParams], manoeuvre: Manoeuvre,
                   variant: Union[str, Sequence[str]] = 'exact',
                   config: Optional[ControllerConfig] = None,
                   gains: Optional[BatchGains] = None,
                   record: Sequence[str] = ('pitch', 'velocity', 'yaw_rate'),
                   record_every: Optional[int] = None,
                   window: Optional[Tuple[float, float]] = None,
                   initial_states: Optional[np.ndarray] = None,
                   backend: str = 'auto',
                   terrain: Union[Terrain, Sequence[Terrain]] = Terrain()) -> BatchResult:
    """
    Run N robots and their controllers through one manoeuvre at once.

    The loop of `twbmr_ros.core.simulator.scenario.simulate` (1 kHz physics, 200 Hz controller
    whose answer to the sample at t_k acts from t_k + 1 ms, clipping, disturbance, falls, the
    controller's fall latch) with every robot a column.

    Parameters
    ----------
    robots : sequence of RobotParams
        N robots.
    manoeuvre : Manoeuvre
        Commands and disturbance, the same for all.
    variant : str or sequence of str
        Model variant, one or one per robot.
    config : ControllerConfig, optional
        Controller limits and period, default `ControllerConfig()`.
    gains : BatchGains, optional
        Default: `design_gains` with ``config``.
    record : sequence of str
        `State` fields to record.
    record_every : int, optional
        Record every this many physics steps (default: each controller sample).
    window : (float, float), optional
        ``(t0, t1)`` (s) of the pitch metrics (``peak_deviation`` etc.).
    initial_states : ndarray, shape (8, N), optional
        Default: ``manoeuvre.initial_state`` for every robot.
    backend : str
        ``'numpy'``, ``'numba'`` (the compiled physics kernel) or ``'auto'`` (numba where
        installed); see `twbmr_ros.core.simulator.kernel`.  The results are the same bit for bit.
    terrain : Terrain or sequence of Terrain
        The ground, one or one per robot (default the flat floor).  The controllers are
        not told it: they measure the pitch from the vertical, as the IMU gives it
        (`twbmr_ros.core.simulator.closed_loop.exact_measurement`).  Where its
        ``friction`` is finite a robot's wheels may slip: its physics steps are the one
        robot's (`twbmr_ros.core.physics.slip.slip_step`), bit for bit, with either
        backend.

    Returns
    -------
    BatchResult

    """
    config = ControllerConfig() if config is None else config
    xp = array_math(backend)
    robots = list(robots)
    n = len(robots)
    co = batch_coefficients(robots, variant, terrain)
    if gains is None:
        gains = design_gains(robots, config)
    if gains.gain.shape != (n, 2, 6):
        raise BatchShapeError(f'gains must be for {n} robots, shape ({n}, 2, 6); got '
                              f'{gains.gain.shape}')
    sim_config = simulator_config(robots[0], manoeuvre)
    plan = schedule(manoeuvre, sim_config)
    dt = sim_config.physics_period
    every = plan.sample_every if record_every is None else int(record_every)
    if every < 1:
        raise BatchShapeError(f'record_every must be >= 1 physics step, got {record_every}')
    rows = [STATE_ROWS.index(name) for name in record]
    if initial_states is None:
        states = np.repeat(np.array(manoeuvre.initial_state, dtype=float)[:, None], n, axis=1)
    else:
        states = _check_states(initial_states, n).copy()
    metrics = PitchWindow(states[PITCH], dt, window)
    times, recorded = [0.0], [states[rows].copy()]
    slipping = np.zeros(n, dtype=np.int64)

    def observe(step_index, sim, supervisor):
        states = sim.state
        if sim.wheels is not None:
            slipping[(sim.wheels.modes[0] != 0) | (sim.wheels.modes[1] != 0)] += 1
        metrics.observe(step_index, states[PITCH], sim.fallen | supervisor.fallen)
        if step_index % every == 0:
            times.append(step_index * dt)
            recorded.append(states[rows].copy())

    slips = batch_slips(robots, variant, terrain)
    sim, _ = _run(lockstep_engine(sim_config, xp, co, slips), gains, config, plan,
                  SimulationState(step=0, state=states, fallen=np.zeros(n, dtype=bool)),
                  manoeuvre.disturbance_torques, observe,
                  ground=stack_planes([plane(t) for t in _terrains(terrain, n)]))
    return BatchResult(
        t=np.array(times), records={name: np.array([r[i] for r in recorded])
                                    for i, name in enumerate(record)},
        final_states=sim.state, slip_time=slipping * dt, **metrics.result())
