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
``sweep --output DIR``: closed-loop parameter sweeps, every robot of a sweep at once.

Each point of a grid (or of a random sample) is a robot and its controller: the robot
parameters of the point, the LQR the controller node would design for them, the nodes' loop
(`twbmr_ros.core.simulator.batch.simulate_batch`: 1 kHz physics, 200 Hz controller, one step of
delay, 20 N m limit).  All robots of the sweep run through the same manoeuvre together,
vectorised (``--backend``: numpy, or the compiled kernel of `twbmr_ros.core.simulator.kernel` where
numba is installed; the same results either way).  The default manoeuvre is the one of
Fig. 4 of Kim & Kwon (2015): spin on the spot at 180 deg/s, 10 N m on both wheels for 10 ms
at 3 s, measured until 6 s.

Per point the sweep reports the pitch fluctuation after the impulse (RMS and peak of
``pitch(t) - pitch(t_impulse)``), the largest ``|pitch|`` and whether the robot fell.  Points
whose parameters are impossible (body inertias that break the triangle inequality, negative
masses, ...) or for which no stabilising LQR exists are marked invalid with the reason and
not simulated.

Axes are ``I1``, ``I2``, ``I3`` (the body inertia), any other `RobotParams` field
(``pendulum_length``, ``body_mass``, ...), the LQR weights ``q_*`` and ``r_torque``, and the
ground: ``slope``, ``slope_direction`` and ``friction`` (``terrain.friction``: the wheels
slip where they need more; each point reports how long a wheel slipped, ``slip_time``).
The preset ``friction_stop`` is a hard stop from 1 m/s over mu (`PRESET_MANOEUVRES`).

With ``--params-file`` (the nodes' parameter files, e.g. ``config/realistic.yaml``) or a control
law of your own (``--law package.module:attribute``) every point runs through the two nodes' own
loop instead (`twbmr_ros.core.simulator.scenario._run_manoeuvre`:
the simulator's engine with its sensor and motor models, the controller core with its
estimator), point i with the noise stream ``point_seed(--seed, i)``: with the built-in LQR all
robots of a chunk at once, vectorised (`twbmr_ros.core.simulator.batch._nodes_batch`; the
physics by ``--backend``), each robot getting what the loop of that robot alone gives it;
with ``--law`` (any Python object) one robot after another.

``--samples N --vary NAME=normal:MEAN:STD|uniform:LOW:HIGH`` is a Monte Carlo study
(`twbmr_ros.studies.montecarlo`: the fall probability with its Wilson interval, the metrics'
percentiles, the parameter that matters most).  Every sweep is split into chunks of
``--chunk-size`` robots, each a task run in this process (``--workers 0``) or on Dask (an
embedded LocalCluster of ``--workers N`` processes, or ``--scheduler tcp://HOST:PORT``;
`twbmr_ros.studies.cluster`); the CSV bytes are the same whatever the split.
"""

import argparse
import csv
import inspect
import json
import math
import os
import signal
import sys
import threading
import time
from typing import Callable, Dict, Mapping, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from . import OneLineParser
from ..core.config_files import ConfigFileError, configs_from_parameters, node_parameters
from ..core.controller.config import ControllerConfig
from ..core.physics.model import MODEL_VARIANTS, State
from ..core.physics.robot import ParameterError, RobotParams
from ..core.physics.terrain import Terrain
from ..core.settings import values_of
from ..core.simulator.batch import (_nodes_batch, build_robots, design_each, PitchWindow,
                                    ROBOT_COLUMNS, simulate_batch, stack_gains)
from ..core.simulator.kernel import (array_math, BackendError, BACKENDS, build as kernel_build,
                                     resolve_backend, set_threads as kernel_set_threads,
                                     usable_cores)
from ..core.simulator.scenario import (_run_manoeuvre, Manoeuvre, ManoeuvreError, schedule,
                                       simulator_config, spin_impulse)
from ..studies import montecarlo
from ..studies.cluster import (ClusterError, connect, dask_available, Interrupted, Progress,
                               run_chunks)
from ..studies.runs import write_all

WEIGHT_AXES = ('q_pitch', 'q_velocity', 'q_pitch_rate', 'q_yaw_rate', 'q_velocity_integral',
               'q_yaw_rate_integral', 'r_torque')
TERRAIN_AXES = ('slope', 'slope_direction', 'friction')
"""The ground's axes: ``terrain.slope`` and ``terrain.slope_direction`` (rad) and
``terrain.friction`` (mu, 1) of each point."""
AXES = ROBOT_COLUMNS + WEIGHT_AXES + TERRAIN_AXES
"""Every name a sweep axis may have."""

METRICS = ('rms_deviation', 'peak_deviation', 'peak_pitch')
"""Per-point results (rad), see `SweepResult`."""

CHUNK_LIMIT = 20000
"""The most robots of a chunk by default (bounds the memory of a task)."""
CHUNK_MIN = 1000
"""The fewest robots of a chunk of the batch engine by default (see `chunk_size`)."""

PRESETS = {
    'inertia': ({'I1': np.round(np.arange(1, 41) * 0.1, 10),
                 'I3': np.round(np.arange(1, 41) * 0.1, 10)}, {'I2': 1.9}),
    'length_mass': ({'pendulum_length': np.round(np.linspace(0.05, 0.5, 46), 10),
                     'body_mass': np.round(np.linspace(10.0, 100.0, 46), 10)}, {}),
    'weights': ({'q_pitch': np.round(np.logspace(0, 4, 21), 10),
                 'r_torque': np.round(np.logspace(-2, 2, 21), 10)}, {}),
    'slope_mass': ({'slope': np.round(np.linspace(0.0, 0.6, 25), 10),
                    'body_mass': np.round(np.linspace(20.0, 80.0, 13), 10)}, {}),
    'friction_stop': ({'friction': np.round(np.linspace(0.05, 1.0, 39), 10)}, {}),
}
"""``name: (axes, fixed values)`` of the ready-made sweeps.  ``inertia`` is I1 x I3 with the
I2 of config/paper_case*.yaml, so the paper's Case 1 (0.6, 2.0) and Case 2 (2.0, 0.4) are
grid points; ``length_mass`` is l x m_B of the default robot; ``weights`` is q_pitch x
r_torque; ``slope_mass`` is the ground's slope (rad, up the fall line at the start) x m_B
of the default robot; ``friction_stop`` is mu from 0.05 to 1 (steps of 0.025) of the default
robot in a hard stop (`PRESET_MANOEUVRES`)."""


def hard_stop(speed: float = 1.0, duration: float = 3.0) -> Manoeuvre:
    """
    Return a hard stop: driving at ``speed`` (m/s), the command drops to 0 at t = 0.

    The robot starts upright at ``speed``; the controller brakes as hard as its law asks
    within ``max_wheel_torque`` (20 N m, the demo's motor limits), measured until
    ``duration`` (s).
    """
    return Manoeuvre(duration=duration, commands=((0.0, 0.0, 0.0),),
                     initial_state=State(velocity=float(speed)))


PRESET_MANOEUVRES = {'friction_stop': hard_stop()}
"""The presets that run a manoeuvre of their own instead of the spin and push of the
command line (whose ``--spin-rate``, ``--impulse``, ``--impulse-time`` and ``--duration``
they refuse)."""


class SweepError(ValueError):
    """A sweep specification that cannot be run; the message names the problem."""


class UnknownAxisError(SweepError):
    """An axis name that is not in `AXES`."""


class AxisValuesError(SweepError):
    """Axis values that are empty, not finite, or of different lengths."""


def _check_axes(axes: Mapping[str, Sequence[float]]) -> Dict[str, np.ndarray]:
    checked = {}
    for name, values in axes.items():
        if name not in AXES:
            raise UnknownAxisError(f'unknown sweep axis {name!r}; axes are {", ".join(AXES)}')
        values = np.atleast_1d(np.asarray(values, dtype=float))
        if values.ndim != 1 or values.size == 0:
            raise AxisValuesError(f'axis {name} needs a non-empty list of values')
        if not np.all(np.isfinite(values)):
            raise AxisValuesError(f'axis {name} has a non-finite value: {values.tolist()}')
        checked[name] = values
    if not checked:
        raise AxisValuesError('a sweep needs at least one axis')
    return checked


def grid(axes: Mapping[str, Sequence[float]]) -> Tuple[Dict[str, np.ndarray], Tuple[int, ...]]:
    """
    Return every combination of the axis values as flat point arrays.

    Parameters
    ----------
    axes : mapping of str to sequence of float
        Axis name to its values, e.g. ``{'I1': [0.5, 1.0], 'I3': [0.5, 1.0, 2.0]}``.

    Returns
    -------
    points : dict of str to ndarray, each shape (P,)
        ``P = prod(len(values))``, in C order of ``shape``.
    shape : tuple of int
        The grid shape, one length per axis in order.

    """
    axes = _check_axes(axes)
    mesh = np.meshgrid(*axes.values(), indexing='ij')
    return ({name: values.ravel() for name, values in zip(axes, mesh)},
            tuple(len(values) for values in axes.values()))


def random_points(ranges: Mapping[str, Tuple[float, float]], count: int,
                  seed: int = 0) -> Dict[str, np.ndarray]:
    """
    Return ``count`` points drawn uniformly from the box ``ranges`` (reproducible by seed).

    Parameters
    ----------
    ranges : mapping of str to (float, float)
        Axis name to ``(low, high)``.
    count : int
        Number of points, >= 1.
    seed : int
        Point i of axis NAME is the i-th draw of the stream ``(seed, NAME)``
        (`montecarlo.draw`): it depends on neither ``count`` nor the other axes.

    Returns
    -------
    dict of str to ndarray, each shape (count,)

    """
    if int(count) < 1:
        raise AxisValuesError(f'a random sweep needs count >= 1, got {count}')
    _check_axes({name: list(bounds) for name, bounds in ranges.items()})
    return montecarlo.draw({name: montecarlo.Distribution('uniform', float(low), float(high))
                            for name, (low, high) in ranges.items()}, count, seed)


class SweepResult(NamedTuple):
    """The outcome of `sweep`, one entry per point (SI units)."""

    points: Dict[str, np.ndarray]
    """Swept values by axis name, each shape (P,)."""
    shape: Optional[Tuple[int, ...]]
    """Grid shape of the points (C order), or None for a random sample."""
    valid: np.ndarray
    """Points that were simulated, shape (P,)."""
    reason: Tuple[str, ...]
    """Why a point is invalid (``''`` where valid)."""
    fell: np.ndarray
    """Robots that fell (the body reached the ground or |pitch| > fall_angle), shape (P,)."""
    fall_time: np.ndarray
    """Time of the fall (s), NaN where none, shape (P,)."""
    rms_deviation: np.ndarray
    """RMS of ``pitch(t) - pitch(t_impulse)`` from the impulse to the end (rad); NaN where
    invalid."""
    peak_deviation: np.ndarray
    """Largest ``|pitch(t) - pitch(t_impulse)|`` after the impulse (rad)."""
    peak_pitch: np.ndarray
    """Largest ``|pitch|`` after the impulse (rad)."""
    k: np.ndarray
    """``I3 - I1 - m_B l^2`` of each point (kg m^2), the sign of Case 1 / Case 2."""
    robot_steps: int
    """Physics steps simulated, summed over the robots."""
    seconds: float
    """Wall time of running the chunks (s): LQR designs and simulation, end to end, on every
    worker (without starting a cluster)."""
    design_seconds: float
    """Time of the LQR designs (s), summed over the chunks."""
    backend: str = 'numpy'
    """What simulated the points: the batch engine's backend (``'numpy'``, ``'numba'``),
    or ``'nodes'`` (the nodes' loop of ``files``)."""
    compile_seconds: float = 0.0
    """Wall time to compile or load the numba kernel (s; 0 once done in this process), the
    longest of the chunks."""
    error: Tuple[str, ...] = ()
    """The law's first error at each point (``''`` where it answered at every sample; the
    text the controller node logs), with ``law``; () without."""
    slip_time: Optional[np.ndarray] = None
    """How long a wheel slipped (s; physics steps at whose end one slipped), shape (P,): 0
    where the ground grips (``friction`` .inf), NaN where invalid."""


def point_seed(seed: int, index: int) -> int:
    """
    Return the ``noise_seed`` of point ``index`` of a sweep seeded with ``seed``.

    It depends only on the two (`numpy.random.SeedSequence` of both), never on how the
    points are split or ordered.
    """
    return int(np.random.SeedSequence((int(seed), int(index))).generate_state(1)[0])


NODES_SIMULATOR = {'lockstep': True}
NODES_CONTROLLER = {'cmd_vel_stamped': True}
"""What the nodes' loop of a sweep sets over the parameter files: lockstep, and the
manoeuvre's commands sent ahead as stamped cmd_vel (`command_stream`)."""


class Study(NamedTuple):
    """What every chunk of a sweep shares (see `sweep`): picklable, sent to each task."""

    base: RobotParams
    config: ControllerConfig
    manoeuvre: Manoeuvre
    variant: Optional[str]
    constant: Dict[str, np.ndarray]
    backend: str
    nodes: Optional[Tuple[dict, dict]]
    """The simulator's and the controller's parameters by name (files read), or None for the
    batch engine."""
    seed: int
    threads: Optional[int] = None
    """Threads of the compiled kernel in a task (None: as set in the process)."""


class Chunk(NamedTuple):
    """What one chunk of a sweep gives, per point of the chunk (see `SweepResult`)."""

    valid: np.ndarray
    reason: Tuple[str, ...]
    fell: np.ndarray
    fall_time: np.ndarray
    k: np.ndarray
    metrics: Dict[str, np.ndarray]
    robot_steps: int
    design_seconds: float
    compile_seconds: float
    error: Tuple[str, ...] = ()
    """The law's first error at each point of the chunk (see `SweepResult`)."""
    slip_time: Optional[np.ndarray] = None
    """How long a wheel slipped at each point (s; see `SweepResult`)."""


def run_chunk(study: Study, first: int, points: Mapping[str, np.ndarray]) -> Chunk:
    """
    Simulate the points ``first, first + 1, ...`` of a sweep: one chunk, one batch.

    Each point's result depends on its values and its index only (its noise stream is
    ``point_seed(study.seed, index)``), never on the other points of the chunk.
    """
    count = next(iter(points.values())).size
    robot_columns = {name: values for name, values in list(study.constant.items())
                     + list(points.items())
                     if name not in WEIGHT_AXES and name not in TERRAIN_AXES}
    built, reason = build_robots(robot_columns, study.base)
    if len(built) != count:                     # only held values: one robot for all points
        built, reason = built * count, reason * count
    reason = list(reason)
    k = np.full(count, math.nan)
    robots, configs, terrains = [], [], []
    for i, robot in enumerate(built):
        if robot is None:
            continue
        values = {name: float(v[0] if v.size == 1 else v[i])
                  for name, v in list(study.constant.items()) + list(points.items())}
        weights = {name: value for name, value in values.items() if name in WEIGHT_AXES}
        try:
            robot_config = study.config.replace(**weights) if weights else study.config
            terrain = Terrain(**{name: value for name, value in values.items()
                                 if name in TERRAIN_AXES})
        except ParameterError as error:
            reason[i] = str(error)
            continue
        k[i] = robot.inertia_difference
        robots.append((i, robot))
        configs.append(robot_config)
        terrains.append(terrain)
    threads, compile_seconds = None, 0.0
    batched = study.nodes is None or not study.nodes[1].get('law')
    if study.backend == 'numba' and robots and batched:
        started = time.perf_counter()
        kernel_build()                          # compiles, or loads from the cache, once
        compile_seconds = time.perf_counter() - started
        if study.threads is not None:
            threads = kernel_set_threads(study.threads)
    try:
        run = _chunk_nodes if study.nodes is not None else _chunk_batch
        return run(study, first, count, robots, configs, terrains, reason, k)._replace(
            compile_seconds=compile_seconds)
    finally:
        if threads is not None:
            kernel_set_threads(threads)


def _window(manoeuvre: Manoeuvre) -> Tuple[float, float]:
    return (manoeuvre.disturbance_time if manoeuvre.disturbance_time is not None else 0.0,
            manoeuvre.duration)


def _chunk_batch(study, first, count, robots, configs, terrains, reason, k) -> Chunk:
    """Run the points of a chunk on the batch engine, all at once."""
    manoeuvre = study.manoeuvre
    started = time.perf_counter()
    designs, errors = design_each([robot for _, robot in robots], configs)
    design_seconds = time.perf_counter() - started
    valid = np.zeros(count, dtype=bool)
    runs = []
    for (i, robot), terrain, gains, error in zip(robots, terrains, designs, errors):
        if error is not None:
            reason[i] = f'no stabilising LQR: {error}'
        else:
            valid[i] = True
            runs.append((i, robot, gains, terrain))
    nan = np.full(count, math.nan)
    fell, fall_time = np.zeros(count, dtype=bool), nan.copy()
    metrics = {name: nan.copy() for name in METRICS}
    slip_time = nan.copy()
    steps = schedule(manoeuvre, simulator_config(study.base, manoeuvre)).steps
    if runs:
        index = np.array([run[0] for run in runs])
        result = simulate_batch([run[1] for run in runs], manoeuvre,
                                'exact' if study.variant is None else study.variant,
                                study.config, stack_gains([run[2] for run in runs]),
                                record=(), record_every=steps + 1, window=_window(manoeuvre),
                                backend=study.backend, terrain=[run[3] for run in runs])
        fell[index] = result.fallen
        fall_time[index] = result.fall_time
        slip_time[index] = result.slip_time
        for name in METRICS:
            metrics[name][index] = getattr(result, name)
    return Chunk(valid=valid, reason=tuple(reason), fell=fell, fall_time=fall_time, k=k,
                 metrics=metrics, robot_steps=len(runs) * steps, design_seconds=design_seconds,
                 compile_seconds=0.0, error=('',) * count, slip_time=slip_time)


def _point_configs(study, first, robots, configs, terrains, reason):
    """
    Return the nodes' configuration of each point of a chunk that has one.

    ``[(i, engine, controller), ...]``: the simulator's `Engine` of point i alone (its
    noise stream ``point_seed(study.seed, first + i)``) and its controller's
    `Controller`; where the parameters break a rule, ``reason[i]`` says so.  Also
    return the time of the designs (s).
    """
    simulator, controller = study.nodes
    points, design_seconds = [], 0.0
    for (i, robot), control, terrain in zip(robots, configs, terrains):
        robot_values = values_of(robot)
        ground = values_of(terrain)
        weights = {name: getattr(control, name) for name in WEIGHT_AXES}
        designed = time.perf_counter()
        try:
            engine, controllers = configs_from_parameters(
                dict(simulator, noise_seed=point_seed(study.seed, first + i), **robot_values,
                     **ground),
                dict(controller, **robot_values, **weights))
        except ParameterError as error:
            reason[i] = str(error)
            continue
        finally:
            design_seconds += time.perf_counter() - designed
        points.append((i, engine, controllers[0]))
    return points, design_seconds


def _chunk_nodes(study, first, count, robots, configs, terrains, reason, k) -> Chunk:
    """
    Run the points of a chunk through the nodes' loop.

    With the built-in law all at once (the engine and the controller core on arrays), with
    a law object (``--law``) one robot after another.
    """
    manoeuvre = study.manoeuvre
    points, design_seconds = _point_configs(study, first, robots, configs, terrains,
                                            reason)
    valid = np.zeros(count, dtype=bool)
    nan = np.full(count, math.nan)
    fell, fall_time = np.zeros(count, dtype=bool), nan.copy()
    metrics = {name: nan.copy() for name in METRICS}
    slip_time = nan.copy()
    if study.nodes[1].get('law'):
        runs = [([i], engine, [controller]) for i, engine, controller in points]
    else:
        # One batch per ground: the batch engine's robots share the simulator's settings.
        ground = {i: terrain for (i, _), terrain in zip(robots, terrains)}
        groups = {}
        for point in points:
            groups.setdefault(ground[point[0]], []).append(point)
        runs = [([i for i, _, _ in group], *_nodes_batch(
            [engine for _, engine, _ in group], [controller for _, _, controller in group],
            array_math(study.backend))) for group in groups.values()]
    robot_steps = 0
    errors = [''] * count
    for index, engine, controllers in runs:
        valid[index] = True
        window_metrics = PitchWindow(np.full(len(index), manoeuvre.initial_state.pitch),
                                     engine.config.physics_period, _window(manoeuvre))
        latched = [False]           # the controllers' fall latch, at their newest sample
        slipping = np.zeros(len(index), dtype=np.int64)

        def observe(record, latched=latched, point=index[0]):
            latched[0] = record.controllers[0].supervisor.fallen
            if not errors[point]:   # a law object runs one point: its first error
                errors[point] = next((text for _, key, text in record.logs[0]
                                      if key == 'law_error'), '')

        def observe_step(state, latched=latched, window_metrics=window_metrics, n=len(index),
                         slipping=slipping):
            sim = state.robots[0].sim
            window_metrics.observe(state.step, np.broadcast_to(sim.state[3], (n,)),
                                   np.broadcast_to(sim.fallen | latched[0], (n,)))
            if sim.wheels is not None:
                slipping[np.broadcast_to((np.asarray(sim.wheels.modes[0]) != 0)
                                         | (np.asarray(sim.wheels.modes[1]) != 0), (n,))] += 1

        state, _ = _run_manoeuvre(engine, controllers, manoeuvre, observe, observe_step)
        robot_steps += state.step * len(index)
        result = window_metrics.result()
        fell[index], fall_time[index] = result['fallen'], result['fall_time']
        slip_time[index] = slipping * engine.config.physics_period
        for name in METRICS:
            metrics[name][index] = result[name]
    return Chunk(valid=valid, reason=tuple(reason), fell=fell, fall_time=fall_time, k=k,
                 metrics=metrics, robot_steps=robot_steps, design_seconds=design_seconds,
                 compile_seconds=0.0, error=tuple(errors), slip_time=slip_time)


def chunk_size(points: int, workers: int, batch: bool = True) -> int:
    """
    Return the default robots per chunk: about four chunks per worker.

    On the batch engine and the nodes' loop of the built-in law (``batch``) at least
    `CHUNK_MIN` robots (below, a batch costs about its Python overhead per step, whatever its
    size) and at most `CHUNK_LIMIT`; through the nodes' loop of a law object (one robot after
    another) at least one.  ``workers`` 0 (in-process) counts as one.
    """
    size = -(-int(points) // (4 * max(1, int(workers))))
    return max(CHUNK_MIN, min(CHUNK_LIMIT, size)) if batch else max(1, size)


def sweep(points: Mapping[str, Sequence[float]], base: Optional[RobotParams] = None,
          config: Optional[ControllerConfig] = None, manoeuvre: Optional[Manoeuvre] = None,
          variant: Optional[str] = None, fixed: Optional[Mapping[str, float]] = None,
          shape: Optional[Tuple[int, ...]] = None, chunk: Optional[int] = None,
          files: Optional[Sequence[str]] = None, seed: int = 0,
          law: Optional[str] = None, backend: str = 'auto', client=None,
          progress: Optional[Callable] = None,
          law_errors: Optional[Callable[[int, str], None]] = None) -> SweepResult:
    """
    Simulate every point of a sweep and measure the pitch after the impulse.

    Without ``files`` all robots of a chunk run at once, vectorised, on exact sensors
    (`simulate_batch`).  With ``files`` (the nodes' parameter files) each point runs through
    the two nodes' own loop (`_run_manoeuvre`: the simulator's engine with every sensor and
    motor model the files turn on, and the controller node's core with its estimator), each
    with its own noise stream (`point_seed`): all robots of a chunk at once
    (`_nodes_batch`), or with a ``law`` one robot after another.  The points are split
    into chunks of ``chunk`` robots, each one task (`run_chunk`), in this process or on a Dask
    ``client``; the results are the same bit for bit whatever the chunks and the workers.

    Parameters
    ----------
    points : mapping of str to sequence of float
        Axis name to the values of all P points (same length), e.g. from `grid` or
        `random_points`.
    base : RobotParams, optional
        The parameters that are not swept (default `RobotParams()`).
    config : ControllerConfig, optional
        Controller settings not swept (default `ControllerConfig()`).
    manoeuvre : Manoeuvre, optional
        Default `spin_impulse()`.  The metric window runs from its disturbance (or from 0 s
        without one) to its end.
    variant : str, optional
        Model variant of all robots (default: 'exact', or the files' ``model``).
    fixed : mapping of str to float, optional
        Axis values held for every point (e.g. ``{'I2': 1.9}``).
    shape : tuple of int, optional
        Grid shape of the points, stored in the result for plotting.
    chunk : int, optional
        Robots per chunk (a task, one batch; bounds the memory).  Default `chunk_size`.
    files : sequence of str, optional
        Parameter files given to both nodes after their own (names in config/ or paths;
        later files win), e.g. ``['realistic.yaml']``.  ``base`` and ``config`` then default
        to the files' robot and controller.  The files are read here, once: the workers
        need not see them.
    seed : int
        Seed of the sensor noise with ``files``: point i draws from ``point_seed(seed, i)``.
    law : str, optional
        A control law, ``package.module:attribute`` (the controller node's ``law``, see
        `twbmr_ros.core.controller.law_protocol`): every point runs through the nodes' loop with it
        instead of the LQR (with ``files``, or on the nodes' own files: exact sensors).  The
        workers must be able to import it.
    backend : str
        The physics' backend of the batch engine and of the nodes' loop without a ``law``
        (`twbmr_ros.core.simulator.kernel.BACKENDS`: ``'auto'``, ``'numpy'`` or ``'numba'``); the
        results are the same bit for bit.
    client : distributed.Client, optional
        Run the chunks as tasks on this Dask client (see
        `twbmr_ros.studies.cluster.connect`); default: one after another in this process.
        On a client the compiled kernel runs one thread per task (the workers are the
        parallelism).
    progress : callable, optional
        ``progress(chunks, points)`` returns a `twbmr_ros.studies.cluster.Progress` for the run.
    law_errors : callable, optional
        With ``law``: ``law_errors(point, text)`` for each point where the law failed (raised,
        or answered anything but two finite torques), with its first error, as soon as the
        point's chunk is done (the result's ``error`` holds them all).

    Returns
    -------
    SweepResult

    Raises
    ------
    UnknownAxisError, AxisValuesError
        For a bad specification (not for impossible robots: those are marked invalid), or a
        ``seed`` < 0.
    twbmr_ros.studies.cluster.Interrupted
        On SIGINT: the tasks not done are cancelled.

    """
    manoeuvre = spin_impulse() if manoeuvre is None else manoeuvre
    backend = resolve_backend(backend)
    if int(seed) < 0:
        raise AxisValuesError(f'the seed must be an integer >= 0, got {seed}')
    start = manoeuvre.disturbance_time
    if start is not None and not 0.0 <= start < manoeuvre.duration:
        raise SweepError(f'the impulse at {start:g} s (--impulse-time) is not within the run, '
                         f'0 to {manoeuvre.duration:g} s (--duration): nothing would be '
                         'measured')
    if variant is not None and variant not in MODEL_VARIANTS:
        raise SweepError(f'unknown model {variant!r} (--model); the models are '
                         f'{", ".join(MODEL_VARIANTS)}')
    controller = dict(NODES_CONTROLLER, **({'law': law} if law else {}))
    if law and files is None:
        files = ()
    nodes = None
    if files is not None:
        simulator = dict(NODES_SIMULATOR, **({} if variant is None else {'model': variant}))
        nodes = (node_parameters('simulator', files, simulator),
                 node_parameters('controller', files, controller))
        engine, controls = configs_from_parameters(*nodes)
        if len(engine.configs) != 1:
            raise SweepError(f'the parameter files name {len(engine.configs)} robots '
                             f'({", ".join(engine.names)}): a point of a sweep is one robot')
        base = engine.configs[0].robot if base is None else base
        config = controls[0].control if config is None else config
    base = RobotParams() if base is None else base
    config = ControllerConfig() if config is None else config
    checked = _check_axes(points)
    constant = _check_axes({name: [value] for name, value in (fixed or {}).items()})\
        if fixed else {}
    sizes = {values.size for values in checked.values()}
    if len(sizes) != 1:
        raise AxisValuesError('all axes of a point list must have the same length; got '
                              + ', '.join(f'{n}: {v.size}' for n, v in checked.items()))
    count = sizes.pop()
    if shape is not None and int(np.prod(shape)) != count:
        raise AxisValuesError(f'shape {shape} does not hold {count} points')
    if chunk is None:
        chunk = chunk_size(count, 0 if client is None else _client_threads(client),
                           batch=not law)
    if int(chunk) < 1:
        raise AxisValuesError(f'the chunk size must be >= 1 robot, got {chunk}')
    study = Study(base=base, config=config, manoeuvre=manoeuvre, variant=variant,
                  constant=constant, backend=backend, nodes=nodes, seed=int(seed),
                  threads=None if client is None else 1)
    chunks = [(first, {name: values[first:first + int(chunk)]
                       for name, values in checked.items()})
              for first in range(0, count, int(chunk))]

    def chunk_done(index, part):
        for offset, text in enumerate(part.error):
            if text:
                law_errors(chunks[index][0] + offset, text)

    started = time.perf_counter()
    parts = run_chunks(run_chunk, study, chunks, client=client,
                       progress=None if progress is None else progress(len(chunks), count),
                       steps=lambda part: part.robot_steps,
                       points=lambda chunk: next(iter(chunk[1].values())).size,
                       arrived=None if law_errors is None else chunk_done)
    seconds = time.perf_counter() - started

    def joined(name):
        return np.concatenate([getattr(part, name) for part in parts])

    return SweepResult(
        points=checked, shape=shape, valid=joined('valid'),
        reason=tuple(reason for part in parts for reason in part.reason), fell=joined('fell'),
        fall_time=joined('fall_time'), k=joined('k'),
        robot_steps=sum(part.robot_steps for part in parts), seconds=seconds,
        design_seconds=sum(part.design_seconds for part in parts),
        backend='nodes' if nodes is not None else backend,
        compile_seconds=max(part.compile_seconds for part in parts),
        error=tuple(text for part in parts for text in part.error) if law else (),
        slip_time=joined('slip_time'),
        **{name: np.concatenate([part.metrics[name] for part in parts]) for name in METRICS})


def _client_threads(client) -> int:
    """Return the threads of a Dask client's workers (at least 1)."""
    return max(1, sum(client.nthreads().values()))


# --------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------

def write_csv(path: str, result: SweepResult) -> None:
    """
    Write one row per point: the axis values, validity, fall, the metrics and why not.

    A value that was not measured (an invalid point, no fall, a robot down before the
    impulse) is an empty cell; ``reason`` says why a point is invalid, ``error`` what the law
    did where it failed (``--law``).
    """
    names = list(result.points)
    with open(path, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(names + ['valid', 'fell', 'fall_time', 'k'] + list(METRICS)
                        + ['slip_time', 'reason', 'error'])
        for i in range(result.valid.size):
            writer.writerow([f'{result.points[n][i]:.9g}' for n in names]
                            + [int(result.valid[i]), int(result.fell[i]),
                               _cell(result.fall_time[i], '.4g'), _cell(result.k[i], '.6g')]
                            + [_cell(getattr(result, m)[i], '.9g') for m in METRICS]
                            + [_cell(result.slip_time[i], '.4g'), result.reason[i],
                               result.error[i] if result.error else ''])


def _cell(value: float, spec: str) -> str:
    """Return a CSV cell: ``value`` formatted, or empty where it was not measured (NaN)."""
    return '' if math.isnan(value) else format(value, spec)


def plot(path: str, result: SweepResult, metric: str = 'rms_deviation',
         title: str = '') -> None:
    """
    Draw a sweep to a PNG: a heat map for a 2-axis grid, else a scatter of the first two axes.

    Invalid points are grey, fallen robots are crossed; for an I1 x I3 sweep the lines of
    the paper's Case 1 (I3 = I1 + m_B l^2) and Case 2 (I3 = I1) boundaries are drawn.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    names = list(result.points)
    if len(names) == 1:
        return _plot_line(plt, path, result, metric, title)
    values = np.degrees(getattr(result, metric))
    shown = np.where(result.valid & ~result.fell, values, np.nan)
    finite = shown[np.isfinite(shown)]
    norm, extend = None, 'neither'
    if finite.size and finite.min() > 0:
        top = float(np.percentile(finite, 98))
        extend = 'max' if finite.max() > top * (1 + 1e-9) else 'neither'
        norm = LogNorm(vmin=finite.min(), vmax=max(top, finite.min() * (1 + 1e-6)))
    fig, axis = plt.subplots(figsize=(7.5, 6.0))
    x = result.points[names[0]]
    y = result.points[names[1]] if len(names) > 1 else np.zeros_like(x)
    cmap = plt.get_cmap('viridis').with_extremes(bad='0.85')
    if result.shape is not None and len(result.shape) == 2:
        xs = x.reshape(result.shape)[:, 0]
        ys = y.reshape(result.shape)[0, :]
        image = axis.pcolormesh(_edges(xs), _edges(ys), shown.reshape(result.shape).T,
                                cmap=cmap, norm=norm, shading='flat')
    else:
        image = axis.scatter(x[result.valid], y[result.valid], c=shown[result.valid],
                             cmap=cmap, norm=norm, s=16)
        axis.scatter(x[~result.valid], y[~result.valid], c='0.7', s=8, label='invalid')
    if result.fell.any():
        axis.scatter(x[result.fell], y[result.fell], marker='x', c='tab:red', s=14,
                     label='fell')
    if names[:2] == ['I1', 'I3']:
        span = np.array([x.min(), x.max()])
        mbl2 = float(np.nanmean(y - x - result.k))     # k = I3 - I1 - m_B l^2
        axis.plot(span, span + mbl2, 'w--', lw=1.2, label=r'$I_3 = I_1 + m_B l^2$ (Case 1 above)')
        axis.plot(span, span, 'w:', lw=1.2, label=r'$I_3 = I_1$ (Case 2 below)')
        for (i1, i3, label) in ((0.6, 2.0, 'Case 1'), (2.0, 0.4, 'Case 2')):
            if x.min() <= i1 <= x.max() and y.min() <= i3 <= y.max():
                axis.plot(i1, i3, 'o', mfc='none', mec='tab:red', ms=9)
                axis.annotate(label, (i1, i3), xytext=(5, 5), textcoords='offset points',
                              color='tab:red')
        axis.set_ylim(y.min() - 0.05, y.max() + 0.05)
    fig.colorbar(image, ax=axis, extend=extend,
                 label=f'{metric} of the pitch after the impulse (deg)')
    axis.set_xlabel(names[0])
    axis.set_ylabel(names[1] if len(names) > 1 else '')
    axis.set_title(title or f'sweep: {metric} (grey: invalid)')
    if axis.get_legend_handles_labels()[0]:
        axis.legend(fontsize=8, loc='upper right')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_line(plt, path: str, result: SweepResult, metric: str, title: str) -> None:
    """Draw a sweep of one axis: the metric against it, the falls, and the slip time."""
    name = next(iter(result.points))
    x = np.asarray(result.points[name], dtype=float)
    order = np.argsort(x, kind='stable')
    x, valid, fell = x[order], result.valid[order], result.fell[order]
    values = np.degrees(getattr(result, metric))[order]
    fig, axis = plt.subplots(figsize=(7.5, 4.5))
    axis.plot(x[valid & ~fell], values[valid & ~fell], 'o-', ms=4, color='tab:blue',
              label=f'{metric} (upright)')
    if fell.any():
        axis.plot(x[fell], np.zeros(int(fell.sum())), 'x', color='tab:red', ms=7,
                  label='fell')
    if (~valid).any():
        axis.plot(x[~valid], np.zeros(int((~valid).sum())), 's', color='0.7', ms=5,
                  label='invalid')
    axis.set_xlabel(name)
    axis.set_ylabel(f'{metric} of the pitch (deg)')
    handles, labels = axis.get_legend_handles_labels()
    slip = result.slip_time[order]
    if np.any(slip[valid] > 0.0):
        twin = axis.twinx()
        twin.plot(x[valid], slip[valid], 'd--', ms=4, color='tab:orange',
                  label='a wheel slipping (s)')
        twin.set_ylabel('time a wheel slipped (s)')
        more = twin.get_legend_handles_labels()
        handles, labels = handles + more[0], labels + more[1]
    axis.set_title(title or f'sweep: {metric}')
    axis.legend(handles, labels, fontsize=8, loc='center right')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _edges(centres: np.ndarray) -> np.ndarray:
    if centres.size == 1:
        return np.array([centres[0] - 0.5, centres[0] + 0.5])
    middle = 0.5 * (centres[1:] + centres[:-1])
    return np.concatenate([[2 * centres[0] - middle[0]], middle,
                           [2 * centres[-1] - middle[-1]]])


def describe(name: str, result: SweepResult) -> str:
    """Return a short text summary of a sweep."""
    valid = int(result.valid.sum())
    rate = result.robot_steps / result.seconds if result.seconds > 0 else float('nan')
    lines = [f'{name}: {result.valid.size} points, {valid} valid, '
             f'{int(result.fell.sum())} fell; {result.robot_steps:,} robot-steps in '
             f'{result.seconds:.2f} s = {rate:,.0f} robot-steps/s (LQR designs '
             f'{result.design_seconds:.2f} s; {result.backend}'
             + (f', kernel ready in {result.compile_seconds:.2f} s'
                if result.backend == 'numba' else '') + ')']
    erred = np.zeros(result.valid.size, dtype=bool)
    erred[[i for i, text in enumerate(result.error) if text]] = True
    if erred.any():
        lines[0] += f'; the law failed at {int(erred.sum())} points (not ranked)'
    ok = result.valid & ~result.fell & ~erred & np.isfinite(result.rms_deviation)
    if ok.any():
        rms = result.rms_deviation[ok]
        best, worst = np.argmin(rms), np.argmax(rms)
        where = np.nonzero(ok)[0]
        for label, j in (('smallest', best), ('largest', worst)):
            point = ', '.join(f'{n} = {result.points[n][where[j]]:.4g}' for n in result.points)
            lines.append(f'  {label} RMS pitch deviation {np.degrees(rms[j]):.4f} deg at {point}')
    if 'slope' in result.points:
        lines.extend(_steepest(result, ok))
    if 'friction' in result.points and (result.shape is not None or len(result.points) == 1):
        lines.extend(_grip(result))     # (per value of the other axes of a grid)
    return '\n'.join(lines)


def _others(result: SweepResult, axis: str):
    """Return the axes but ``axis``, and each point's values of them (a key per point)."""
    others = [name for name in result.points if name != axis]
    count = result.valid.size
    keys = list(zip(*(np.asarray(result.points[n]) for n in others))) if others else \
        [()] * count
    return others, keys


def _grip(result: SweepResult) -> list:
    """Return the lines of the lowest mu without slip and upright, per value of the others."""
    mu = np.asarray(result.points['friction'], dtype=float)
    others, keys = _others(result, 'friction')
    lines = []
    for key in sorted(set(keys)):
        mine = np.array([k == key for k in keys]) & result.valid
        where = ', '.join(f'{n} = {v:.4g}' for n, v in zip(others, key))
        upright = mine & ~result.fell
        gripped = upright & (result.slip_time == 0.0)
        fell, slipped = mine & result.fell, mine & (result.slip_time > 0.0)
        lowest = {label: f'{mu[chosen].min():.4g}' if chosen.any() else 'none'
                  for label, chosen in (('grip', gripped), ('upright', upright))}
        above = (f' (slips from {mu[slipped].max():.4g} down)' if slipped.any() else '')
        falls = (f' (falls from {mu[fell].max():.4g} down)' if fell.any() else '')
        lines.append(f'  lowest friction without slip{" at " + where if where else ""}: '
                     f'{lowest["grip"]}{above}; lowest upright: {lowest["upright"]}{falls}')
    return lines


def _steepest(result: SweepResult, held: np.ndarray) -> list:
    """Return the lines of the steepest slope held, for each value of the other axes."""
    slopes = np.asarray(result.points['slope'], dtype=float)
    others, keys = _others(result, 'slope')
    lines = []
    for key in sorted(set(keys)):
        mine = np.array([k == key for k in keys])
        kept, lost = slopes[mine & held], slopes[mine & result.fell]
        where = ', '.join(f'{n} = {v:.4g}' for n, v in zip(others, key))
        steepest = f'{kept.max():.4g} rad' if kept.size else 'none'
        first = f'; falls from {lost.min():.4g} rad' if lost.size else ''
        lines.append(f'  steepest slope held{" at " + where if where else ""}: '
                     f'{steepest}{first}')
    return lines


VARY_ALIASES = dict({f'robot.{name}': name for name in ROBOT_COLUMNS},
                    **{f'terrain.{name}': name for name in TERRAIN_AXES})
"""The nodes' names of the robot and ground parameters, accepted by ``--vary``
(``robot.body_mass``, ``terrain.slope``)."""


def _parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog='sweep', description=__doc__.strip().splitlines()[0])
    parser.add_argument('--output', default='sweep_output', help='folder for CSV and PNG')
    parser.add_argument('--preset', action='append', choices=sorted(PRESETS),
                        help='ready-made sweep (repeatable; default: inertia and length_mass)')
    parser.add_argument('--axis', action='append', nargs=4, metavar=('NAME', 'LOW', 'HIGH', 'N'),
                        help='custom axis with N values from LOW to HIGH (repeatable)')
    parser.add_argument('--fixed', action='append', default=[], metavar='NAME=VALUE',
                        help='hold an axis at a value, e.g. I2=1.9')
    parser.add_argument('--random', type=int, metavar='COUNT',
                        help="sample COUNT random points in the axes' ranges instead of a grid")
    parser.add_argument('--samples', type=int, metavar='N',
                        help='Monte Carlo: N robots with the parameters drawn from --vary')
    parser.add_argument('--vary', action='append', default=[], metavar='NAME=DIST',
                        help='a Monte Carlo parameter and its distribution: NAME=normal:MEAN:STD '
                        'or NAME=uniform:LOW:HIGH (NAME an axis or robot.<name>; repeatable)')
    parser.add_argument('--params-file', action='append', metavar='FILE',
                        help="the nodes' parameter file (in config/ or a path; repeatable, "
                        "later files win): every point runs through the two nodes' own "
                        'loop with the sensor and motor models the files turn on')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of --random, --samples and of the sensor noise (point i '
                        'draws from its own stream of the seed)')
    parser.add_argument('--model', choices=MODEL_VARIANTS,
                        help="model variant (default 'exact', or the files')")
    parser.add_argument('--law', metavar='PACKAGE.MODULE:ATTRIBUTE',
                        help="a control law instead of the LQR (as the controller's law "
                        "parameter): every point runs through the two nodes' own loop; where "
                        'it fails, its first error is printed and in the error column, and the '
                        'exit status is 1')
    manoeuvre_default = {name: parameter.default for name, parameter in
                         inspect.signature(spin_impulse).parameters.items()}
    parser.add_argument('--spin-rate', type=float, default=manoeuvre_default['spin_rate'],
                        help='rad/s')
    parser.add_argument('--impulse', type=float, default=manoeuvre_default['torque'],
                        help='N m on each wheel')
    parser.add_argument('--impulse-time', type=float,
                        default=manoeuvre_default['impulse_time'], help='s')
    parser.add_argument('--duration', type=float, default=manoeuvre_default['duration'],
                        help='s')
    parser.add_argument('--metric', default='rms_deviation', choices=METRICS)
    parser.add_argument('--backend', default='auto', choices=BACKENDS,
                        help='the batch engine: numpy, the compiled kernel (numba), or auto '
                        '(numba where installed); the same results bit for bit (not used '
                        'with --params-file)')
    parser.add_argument('--workers', type=int, metavar='N',
                        help='Dask worker processes of an embedded LocalCluster (default: the '
                        'usable cores where dask.distributed is installed, else 0); 0 runs '
                        'in this process without Dask.  The output is the same')
    parser.add_argument('--chunk-size', type=int, metavar='N',
                        help='robots per task (one vectorised batch; default: about four '
                        f'chunks per worker; on the batch engine {CHUNK_MIN} to '
                        f'{CHUNK_LIMIT}).  The output is the same')
    parser.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                        help='run on the Dask cluster of this scheduler instead (started with '
                        '`dask scheduler` and `dask worker`)')
    return parser


def _specs(options):
    """Return ``[(name, points, shape, held)]`` of the command line's sweeps."""
    fixed = {}
    for item in options.fixed:
        name, _, value = item.partition('=')
        try:
            fixed[name] = float(value)
        except ValueError:
            raise AxisValuesError(f'--fixed needs NAME=VALUE, got {item!r}') from None
    if options.samples is not None or options.vary:
        if options.samples is None:
            raise AxisValuesError('--vary needs --samples N (the Monte Carlo sample count)')
        if options.samples < 1:
            raise AxisValuesError(f'--samples must be >= 1, got {options.samples}')
        if options.axis or options.preset or options.random:
            raise AxisValuesError('--samples (Monte Carlo) takes --vary, not --axis, --preset '
                                  'or --random')
        if not options.vary:
            raise AxisValuesError('--samples needs at least one --vary NAME=DIST')
        distributions = {}
        for text in options.vary:
            name, distribution = montecarlo.parse_vary(text, AXES, VARY_ALIASES)
            if name in distributions:
                raise montecarlo.DistributionError(f'--vary: {name} is given twice')
            distributions[name] = distribution
        return [('montecarlo', montecarlo.draw(distributions, options.samples, options.seed),
                 None, fixed)]
    if options.random is not None and options.random < 1:
        raise AxisValuesError(f'--random must be >= 1, got {options.random}')
    if options.axis:
        try:
            specs = {'custom': ({a[0]: np.linspace(float(a[1]), float(a[2]), int(a[3]))
                                 for a in options.axis}, fixed)}
        except ValueError:
            raise AxisValuesError('--axis needs NAME LOW HIGH N (numbers, N an integer), got '
                                  + ' '.join(' '.join(a) for a in options.axis)) from None
    else:
        specs = {name: (axes, dict(held, **fixed)) for name, (axes, held) in PRESETS.items()
                 if name in (options.preset or ['inertia', 'length_mass'])}
    runs = []
    for name, (axes, held) in specs.items():
        if options.random:
            points = random_points({n: (float(np.min(v)), float(np.max(v)))
                                    for n, v in axes.items()}, options.random, options.seed)
            shape = None
        else:
            points, shape = grid(axes)
        runs.append((name, points, shape, held))
    return runs


MANOEUVRE_OPTIONS = ('spin_rate', 'impulse', 'impulse_time', 'duration')
"""The options of the spin and push (`spin_impulse`), which a preset of `PRESET_MANOEUVRES`
does not run."""


def _check_own_manoeuvres(options, specs) -> None:
    """Refuse spin and push options given with a preset that runs a manoeuvre of its own."""
    own = [name for name, *_ in specs if name in PRESET_MANOEUVRES]
    defaults = _parser()
    given = [f'--{name.replace("_", "-")}' for name in MANOEUVRE_OPTIONS
             if getattr(options, name) != defaults.get_default(name)]
    if own and given:
        raise SweepError(f'--preset {own[0]} runs its own manoeuvre (a hard stop from '
                         f'{PRESET_MANOEUVRES[own[0]].initial_state.velocity:g} m/s): '
                         f'{", ".join(given)} do not apply to it; run it alone')


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _check_output(folder: str) -> None:
    """Check, before any run, that the folder ``--output`` can be made and written."""
    existing = os.path.abspath(folder)
    while not os.path.exists(existing):
        existing = os.path.dirname(existing)
    if not os.path.isdir(existing):
        raise SweepError(f'--output {folder}: {existing} is a file, not a folder')
    if not os.access(existing, os.W_OK | os.X_OK):
        raise SweepError(f'--output {folder}: cannot write in {existing} (permission denied)')


LAW_ERROR_LINES = 20
"""The most points of a sweep whose law error is printed (the others are counted)."""


def _law_errors(name: str, points: Mapping[str, np.ndarray], said: list):
    """Return the ``law_errors`` of `sweep`: one line on stderr per point (`LAW_ERROR_LINES`)."""
    def say(index: int, text: str) -> None:
        said.append(index)
        if len(said) <= LAW_ERROR_LINES:
            where = ', '.join(f'{n} = {points[n][index]:.4g}' for n in points)
            print(f'sweep {name}: point {index} ({where}): {text}', file=sys.stderr,
                  flush=True)
    return say


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run sweeps from the command line; write CSV and PNG per sweep into --output."""
    options = _parser().parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _interrupt) if main_thread else None
    try:
        return _run(options)
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


def _run(options) -> int:
    """Run the sweeps of parsed options (see `main`); return the exit status."""
    name, failed = None, False
    try:
        resolve_backend(options.backend)
        if options.seed < 0:
            raise AxisValuesError(f'--seed must be an integer >= 0, got {options.seed}')
        manoeuvre = spin_impulse(options.spin_rate, options.impulse_time, options.duration,
                                 options.impulse)
        specs = _specs(options)
        _check_own_manoeuvres(options, specs)
        if options.chunk_size is not None and options.chunk_size < 1:
            raise AxisValuesError(f'--chunk-size must be >= 1, got {options.chunk_size}')
        workers = options.workers
        if workers is None:
            workers = usable_cores() if dask_available() else 0
            if not workers and options.scheduler is None:
                print('sweep: dask.distributed is not installed: running in this process '
                      '(--workers 0)', file=sys.stderr)
        _check_output(options.output)
        with connect(workers, options.scheduler) as client:
            for name, points, shape, held in specs:
                said = []
                own = PRESET_MANOEUVRES.get(name)
                result = sweep(points, manoeuvre=own or manoeuvre, variant=options.model,
                               fixed=held,
                               shape=shape, chunk=options.chunk_size,
                               files=options.params_file, seed=options.seed, law=options.law,
                               backend=options.backend, client=client,
                               progress=lambda chunks, count, name=name: Progress(
                                   f'sweep {name}', chunks, count),
                               law_errors=_law_errors(name, points, said) if options.law
                               else None)
                title = ((f'{name}: a hard stop from '
                          f'{own.initial_state.velocity:g} m/s' if own is not None else
                          f'{name}: spin {math.degrees(options.spin_rate):.0f} deg/s, '
                          f'{options.impulse:g} N m impulse at {options.impulse_time:g} s')
                         + (f' ({", ".join(f"{k}={v:g}" for k, v in held.items())})'
                            if held else ''))
                files = {f'sweep_{name}.csv': lambda path: write_csv(path, result),
                         f'sweep_{name}.png': lambda path: plot(path, result, options.metric,
                                                                title=title)}
                report = None
                if name == 'montecarlo':
                    report = montecarlo.summary(result, METRICS)
                    files[f'sweep_{name}.json'] = lambda path: _write_json(path, report)
                    files[f'sweep_{name}_fall.png'] = \
                        lambda path: montecarlo.plot_fall_probability(path, result, report)
                try:
                    write_all(options.output, files)
                except OSError as error:
                    raise SweepError(f'cannot write sweep_{name}.* into {options.output}: '
                                     f'{error}') from None
                print(describe(name, result))
                if report is not None:
                    print(montecarlo.describe(report))
                if said:
                    failed = True
                    hidden = len(said) - LAW_ERROR_LINES
                    print(f'sweep {name}: the law {options.law} failed at {len(said)} of '
                          f'{int(result.valid.sum())} points'
                          + (f' ({hidden} not shown above)' if hidden > 0 else '')
                          + f'; the first error of each is in the error column of '
                          f'{os.path.join(options.output, f"sweep_{name}.csv")}',
                          file=sys.stderr)
    except Interrupted as stop:
        print(f'sweep: interrupted: {stop.done} of {stop.total} chunks of {name} done, the '
              f'rest cancelled; sweep_{name}.* not written', file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print('sweep: interrupted' + (f'; sweep_{name}.* not written' if name else ''),
              file=sys.stderr)
        return 130
    except (SweepError, ParameterError, ConfigFileError, ManoeuvreError, BackendError,
            ClusterError, montecarlo.DistributionError) as error:
        print(f'sweep: {error}', file=sys.stderr)
        return 2
    print(f'wrote {options.output}/sweep_*.csv and .png')
    return 1 if failed else 0


def _write_json(path: str, report: dict) -> None:
    with open(path, 'w') as handle:
        json.dump(report, handle, indent=2)
        handle.write('\n')


if __name__ == '__main__':
    sys.exit(main())
