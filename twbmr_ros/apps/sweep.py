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
(`twbmr_ros.core.loops.batch.simulate_batch`: 1 kHz physics, 200 Hz controller, one step of
delay, 20 N m limit).  All robots of the sweep run through the same manoeuvre together,
vectorised (``--backend``: numpy, or the compiled kernel of `twbmr_ros.core.kernel` where
numba is installed; the same results either way).  The default manoeuvre is the one of
Fig. 4 of Kim & Kwon (2015): spin on the spot at 180 deg/s, 10 N m on both wheels for 10 ms
at 3 s, measured until 6 s.

Per point the sweep reports the pitch fluctuation after the impulse (RMS and peak of
``pitch(t) - pitch(t_impulse)``), the largest ``|pitch|`` and whether the robot fell.  Points
whose parameters are impossible (body inertias that break the triangle inequality, negative
masses, ...) or for which no stabilising LQR exists are marked invalid with the reason and
not simulated.

Axes are ``I1``, ``I2``, ``I3`` (the body inertia), any other `RobotParams` field
(``pendulum_length``, ``body_mass``, ...) and the LQR weights ``q_*`` and ``r_torque``.

With ``--params-file`` (the nodes' parameter files, e.g. ``config/realistic.yaml``) or a control
law of your own (``--law package.module:attribute``) every point runs through the two nodes' own
loop instead (`twbmr_ros.core.loops.scenario.run_manoeuvre`:
the simulator's engine with its sensor and motor models, the controller core with its
estimator), one robot after another, point i with the noise stream ``point_seed(--seed, i)``.
"""

import argparse
import csv
import inspect
import math
import os
import sys
import time
from typing import Dict, Mapping, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .parameter_files import ConfigFileError, node_configs
from ..core.control.config import ControllerConfig
from ..core.kernel import BackendError, BACKENDS, build as kernel_build, resolve_backend
from ..core.loops.batch import (build_robots, design_each, PitchWindow, ROBOT_COLUMNS,
                                simulate_batch, stack_gains)
from ..core.loops.scenario import (Manoeuvre, ManoeuvreError, run_manoeuvre, schedule,
                                   simulator_config, spin_impulse)
from ..core.physics.robot_params import ParameterError, RobotParams
from ..core.settings import values_of

WEIGHT_AXES = ('q_pitch', 'q_velocity', 'q_pitch_rate', 'q_yaw_rate', 'q_velocity_integral',
               'q_yaw_rate_integral', 'r_torque')
AXES = ROBOT_COLUMNS + WEIGHT_AXES
"""Every name a sweep axis may have."""

METRICS = ('rms_deviation', 'peak_deviation', 'peak_pitch')
"""Per-point results (rad), see `SweepResult`."""

PRESETS = {
    'inertia': ({'I1': np.round(np.arange(1, 41) * 0.1, 10),
                 'I3': np.round(np.arange(1, 41) * 0.1, 10)}, {'I2': 1.9}),
    'length_mass': ({'pendulum_length': np.round(np.linspace(0.05, 0.5, 46), 10),
                     'body_mass': np.round(np.linspace(10.0, 100.0, 46), 10)}, {}),
    'weights': ({'q_pitch': np.round(np.logspace(0, 4, 21), 10),
                 'r_torque': np.round(np.logspace(-2, 2, 21), 10)}, {}),
}
"""``name: (axes, fixed values)`` of the ready-made sweeps.  ``inertia`` is I1 x I3 with the
I2 of config/paper_case*.yaml, so the paper's Case 1 (0.6, 2.0) and Case 2 (2.0, 0.4) are
grid points; ``length_mass`` is l x m_B of the default robot; ``weights`` is q_pitch x
r_torque."""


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
        Seed of numpy's default generator.

    Returns
    -------
    dict of str to ndarray, each shape (count,)

    """
    if int(count) < 1:
        raise AxisValuesError(f'a random sweep needs count >= 1, got {count}')
    _check_axes({name: list(bounds) for name, bounds in ranges.items()})
    rng = np.random.default_rng(seed)
    return {name: rng.uniform(float(low), float(high), int(count))
            for name, (low, high) in ranges.items()}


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
    """Wall time of the simulation (s), without the LQR designs."""
    design_seconds: float
    """Wall time of the LQR designs (s)."""
    backend: str = 'numpy'
    """What simulated the points: the batch engine's backend (``'numpy'``, ``'numba'``),
    or ``'nodes'`` (the nodes' loop of ``files``)."""
    compile_seconds: float = 0.0
    """Wall time to compile or load the numba kernel (s; 0 once done in this process), not in
    ``seconds``."""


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


def sweep(points: Mapping[str, Sequence[float]], base: Optional[RobotParams] = None,
          config: Optional[ControllerConfig] = None, manoeuvre: Optional[Manoeuvre] = None,
          variant: Optional[str] = None, fixed: Optional[Mapping[str, float]] = None,
          shape: Optional[Tuple[int, ...]] = None, chunk: int = 20000,
          files: Optional[Sequence[str]] = None, seed: int = 0,
          law: Optional[str] = None, backend: str = 'auto') -> SweepResult:
    """
    Simulate every point of a sweep and measure the pitch after the impulse.

    Without ``files`` all robots run at once, vectorised, on exact sensors
    (`simulate_batch`).  With ``files`` (the nodes' parameter files) each point runs through
    the two nodes' own loop (`run_manoeuvre`: the simulator's engine with every sensor and
    motor model the files turn on, and the controller node's core with its estimator), one
    robot after another, each with its own noise stream (`point_seed`).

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
    chunk : int
        Largest number of robots simulated in one batch (bounds the memory).
    files : sequence of str, optional
        Parameter files given to both nodes after their own (names in config/ or paths;
        later files win), e.g. ``['realistic.yaml']``.  ``base`` and ``config`` then default
        to the files' robot and controller.
    seed : int
        Seed of the sensor noise with ``files``: point i draws from ``point_seed(seed, i)``.
    law : str, optional
        A control law, ``package.module:attribute`` (the controller node's ``law``, see
        `twbmr_ros.core.control.laws`): every point runs through the nodes' loop with it
        instead of the LQR (with ``files``, or on the nodes' own files: exact sensors).
    backend : str
        The batch engine's backend without ``files`` (`twbmr_ros.core.kernel.BACKENDS`:
        ``'auto'``, ``'numpy'`` or ``'numba'``); the results are the same bit for bit.

    Returns
    -------
    SweepResult

    Raises
    ------
    UnknownAxisError, AxisValuesError
        For a bad specification (not for impossible robots: those are marked invalid).

    """
    manoeuvre = spin_impulse() if manoeuvre is None else manoeuvre
    backend = resolve_backend(backend)
    controller = dict(NODES_CONTROLLER, **({'law': law} if law else {}))
    if law and files is None:
        files = ()
    if files is not None:
        simulator = dict(NODES_SIMULATOR, **({} if variant is None else {'model': variant}))
        engine, controls = node_configs(files, simulator, controller)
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
    robot_columns = {name: values for name, values in list(constant.items())
                     + list(checked.items()) if name not in WEIGHT_AXES}
    built, reason = build_robots(robot_columns, base)
    if len(built) != count:                     # only held values: one robot for all points
        built, reason = built * count, reason * count
    reason = list(reason)
    valid = np.zeros(count, dtype=bool)
    k = np.full(count, math.nan)
    robots, configs = [], []
    for i, robot in enumerate(built):
        if robot is None:
            continue
        weights = {name: float(v[0] if v.size == 1 else v[i])
                   for name, v in list(constant.items()) + list(checked.items())
                   if name in WEIGHT_AXES}
        try:
            robot_config = config.replace(**weights) if weights else config
        except ParameterError as error:
            reason[i] = str(error)
            continue
        k[i] = robot.inertia_difference
        robots.append((i, robot))
        configs.append(robot_config)
    if files is not None:
        return _sweep_nodes(checked, shape, robots, configs, reason, k, manoeuvre, files,
                            simulator, seed, controller)
    started = time.perf_counter()
    designs, errors = design_each([robot for _, robot in robots], configs)
    design_seconds = time.perf_counter() - started
    runs = []
    for (i, robot), gains, error in zip(robots, designs, errors):
        if error is not None:
            reason[i] = f'no stabilising LQR: {error}'
        else:
            valid[i] = True
            runs.append((i, robot, gains))
    nan = np.full(count, math.nan)
    fell, fall_time = np.zeros(count, dtype=bool), nan.copy()
    metrics = {name: nan.copy() for name in METRICS}
    window_start = manoeuvre.disturbance_time if manoeuvre.disturbance_time is not None \
        else 0.0
    started = time.perf_counter()
    if backend == 'numba' and runs:
        kernel_build()                          # compiles, or loads from the cache, once
    compile_seconds = time.perf_counter() - started
    started = time.perf_counter()
    steps = schedule(manoeuvre, simulator_config(base, manoeuvre)).steps
    for first in range(0, len(runs), max(1, int(chunk))):
        part = runs[first:first + max(1, int(chunk))]
        index = np.array([i for i, _, _ in part])
        result = simulate_batch([robot for _, robot, _ in part], manoeuvre,
                                'exact' if variant is None else variant, config,
                                stack_gains([gains for _, _, gains in part]), record=(),
                                record_every=steps + 1,
                                window=(window_start, manoeuvre.duration),
                                backend=backend)
        fell[index] = result.fallen
        fall_time[index] = result.fall_time
        for name in METRICS:
            metrics[name][index] = getattr(result, name)
    seconds = time.perf_counter() - started
    return SweepResult(points=checked, shape=shape, valid=valid, reason=tuple(reason),
                       fell=fell, fall_time=fall_time, k=k, robot_steps=len(runs) * steps,
                       seconds=seconds, design_seconds=design_seconds, backend=backend,
                       compile_seconds=compile_seconds, **metrics)


def _sweep_nodes(points, shape, robots, configs, reason, k, manoeuvre, files, simulator,
                 seed, controller=NODES_CONTROLLER) -> SweepResult:
    """Run each valid point through the nodes' loop (see `sweep`)."""
    count = len(reason)
    valid = np.zeros(count, dtype=bool)
    nan = np.full(count, math.nan)
    fell, fall_time = np.zeros(count, dtype=bool), nan.copy()
    metrics = {name: nan.copy() for name in METRICS}
    window = (manoeuvre.disturbance_time if manoeuvre.disturbance_time is not None else 0.0,
              manoeuvre.duration)
    robot_steps, design_seconds, started = 0, 0.0, time.perf_counter()
    for (i, robot), control in zip(robots, configs):
        robot_values = values_of(robot)
        weights = {name: getattr(control, name) for name in WEIGHT_AXES}
        designed = time.perf_counter()
        try:
            engine, controllers = node_configs(
                files, dict(simulator, noise_seed=point_seed(seed, i), **robot_values),
                dict(controller, **robot_values, **weights))
        except ParameterError as error:
            reason[i] = str(error)
            continue
        finally:
            design_seconds += time.perf_counter() - designed
        valid[i] = True
        window_metrics = PitchWindow(np.array([manoeuvre.initial_state.pitch]),
                                     engine.config.physics_period, window)
        latched = [False]           # the controller's fall latch, at its newest sample

        def observe(record, latched=latched):
            latched[0] = bool(record.controllers[0].supervisor.fallen)

        def observe_step(state, latched=latched, window_metrics=window_metrics):
            sim = state.robots[0].sim
            window_metrics.observe(state.step, np.array([sim.state.pitch]),
                                   np.array([sim.fallen or latched[0]]))

        state, _ = run_manoeuvre(engine, controllers, manoeuvre, observe, observe_step)
        robot_steps += state.step
        result = window_metrics.result()
        fell[i], fall_time[i] = result['fallen'][0], result['fall_time'][0]
        for name in METRICS:
            metrics[name][i] = result[name][0]
    seconds = time.perf_counter() - started - design_seconds
    return SweepResult(points=points, shape=shape, valid=valid, reason=tuple(reason),
                       fell=fell, fall_time=fall_time, k=k, robot_steps=robot_steps,
                       seconds=seconds, design_seconds=design_seconds, backend='nodes',
                       **metrics)


# --------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------

def write_csv(path: str, result: SweepResult) -> None:
    """Write one row per point: the axis values, validity, fall and the metrics."""
    names = list(result.points)
    with open(path, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(names + ['valid', 'fell', 'fall_time', 'k'] + list(METRICS)
                        + ['reason'])
        for i in range(result.valid.size):
            writer.writerow([f'{result.points[n][i]:.9g}' for n in names]
                            + [int(result.valid[i]), int(result.fell[i]),
                               f'{result.fall_time[i]:.4g}', f'{result.k[i]:.6g}']
                            + [f'{getattr(result, m)[i]:.9g}' for m in METRICS]
                            + [result.reason[i]])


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
    ok = result.valid & ~result.fell
    if ok.any():
        rms = result.rms_deviation[ok]
        best, worst = np.argmin(rms), np.argmax(rms)
        where = np.nonzero(ok)[0]
        for label, j in (('smallest', best), ('largest', worst)):
            point = ', '.join(f'{n} = {result.points[n][where[j]]:.4g}' for n in result.points)
            lines.append(f'  {label} RMS pitch deviation {np.degrees(rms[j]):.4f} deg at {point}')
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run sweeps from the command line; write CSV and PNG per sweep into --output."""
    parser = argparse.ArgumentParser(prog='sweep', description=__doc__.strip().splitlines()[0])
    parser.add_argument('--output', default='sweep_output', help='folder for CSV and PNG')
    parser.add_argument('--preset', action='append', choices=sorted(PRESETS),
                        help='ready-made sweep (repeatable; default: inertia and length_mass)')
    parser.add_argument('--axis', action='append', nargs=4, metavar=('NAME', 'LOW', 'HIGH', 'N'),
                        help='custom axis with N values from LOW to HIGH (repeatable)')
    parser.add_argument('--fixed', action='append', default=[], metavar='NAME=VALUE',
                        help='hold an axis at a value, e.g. I2=1.9')
    parser.add_argument('--random', type=int, metavar='COUNT',
                        help="sample COUNT random points in the axes' ranges instead of a grid")
    parser.add_argument('--params-file', action='append', metavar='FILE',
                        help="the nodes' parameter file (in config/ or a path; repeatable, "
                        "later files win): every point runs through the two nodes' own "
                        'loop with the sensor and motor models the files turn on')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of --random and of the sensor noise (point i draws from '
                        'its own stream of the seed)')
    parser.add_argument('--model', help="model variant (default 'exact', or the files')")
    parser.add_argument('--law', metavar='PACKAGE.MODULE:ATTRIBUTE',
                        help="a control law instead of the LQR (as the controller's law "
                        "parameter): every point runs through the two nodes' own loop")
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
    options = parser.parse_args(argv)
    try:
        resolve_backend(options.backend)
        manoeuvre = spin_impulse(options.spin_rate, options.impulse_time, options.duration,
                                 options.impulse)
        fixed = {}
        for item in options.fixed:
            name, _, value = item.partition('=')
            try:
                fixed[name] = float(value)
            except ValueError:
                raise AxisValuesError(f'--fixed needs NAME=VALUE, got {item!r}') from None
        if options.axis:
            specs = {'custom': ({a[0]: np.linspace(float(a[1]), float(a[2]), int(a[3]))
                                 for a in options.axis}, fixed)}
        else:
            specs = {name: (axes, dict(held, **fixed))
                     for name, (axes, held) in PRESETS.items()
                     if name in (options.preset or ['inertia', 'length_mass'])}
        os.makedirs(options.output, exist_ok=True)
        for name, (axes, held) in specs.items():
            if options.random:
                points = random_points({n: (float(np.min(v)), float(np.max(v)))
                                        for n, v in axes.items()}, options.random,
                                       options.seed)
                shape = None
            else:
                points, shape = grid(axes)
            result = sweep(points, manoeuvre=manoeuvre, variant=options.model, fixed=held,
                           shape=shape, files=options.params_file, seed=options.seed,
                           law=options.law, backend=options.backend)
            write_csv(os.path.join(options.output, f'sweep_{name}.csv'), result)
            plot(os.path.join(options.output, f'sweep_{name}.png'), result, options.metric,
                 title=f'{name}: spin {math.degrees(options.spin_rate):.0f} deg/s, '
                 f'{options.impulse:g} N m impulse at {options.impulse_time:g} s'
                 + (f' ({", ".join(f"{k}={v:g}" for k, v in held.items())})' if held else ''))
            print(describe(name, result))
    except (SweepError, ParameterError, ConfigFileError, ManoeuvreError,
            BackendError) as error:
        print(f'sweep: {error}', file=sys.stderr)
        return 2
    print(f'wrote {options.output}/sweep_*.csv and .png')
    return 0


if __name__ == '__main__':
    sys.exit(main())
