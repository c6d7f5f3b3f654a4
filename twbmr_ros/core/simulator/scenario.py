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
Scripted manoeuvres and the closed loop of one robot in one process (no rclpy).

`Manoeuvre` describes an experiment: the speed / yaw-rate commands over time and an optional
disturbance torque pulse on the wheels.  `simulate` runs one robot through it with the one
closed loop (`twbmr_ros.core.simulator.closed_loop._run`), which calls exactly the functions of the
two nodes, in the order they run them in lockstep.

The controller reads the pitch, speed, pitch rate and yaw rate straight from the state: the
node gets them from the IMU quaternion and odometry, which reproduces them to rounding
(about 1e-16 rad).  `twbmr_ros.core.simulator.batch.simulate_batch` runs the same loop for N
robots at once.
"""

from dataclasses import dataclass, replace
import itertools
import math
from typing import Callable, NamedTuple, Optional, Tuple

import numpy as np

from .closed_loop import _run, _run_nodes, exact_measurement, lockstep_engine, Plan, target_at
from .simulation import InitialState, SimulationState, SimulatorConfig
from ..controller.config import ControllerConfig
from ..controller.lqr import design_lqr, Gains
from ..physics.model import State
from ..physics.robot import RobotParams

__all__ = ['InvalidCommandError', 'InvalidDisturbanceError', 'InvalidDurationError',
           'command_stream', 'Manoeuvre', 'ManoeuvreError', 'Plan', 'schedule', 'simulate',
           'simulator_config', 'spin_impulse', 'target_at', 'Trace']


class ManoeuvreError(ValueError):
    """A manoeuvre setting breaks a rule; the message names the setting."""


class InvalidDurationError(ManoeuvreError):
    """A duration that is not a finite positive number of seconds."""


class InvalidCommandError(ManoeuvreError):
    """A command row that is not ``(t [s], v [m/s], w [rad/s])`` with finite, sorted times."""


class InvalidDisturbanceError(ManoeuvreError):
    """A disturbance time, torque or duration that is not finite (or is negative)."""


def _finite(name: str, value, error=ManoeuvreError) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise error(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(value):
        raise error(f'{name} must be finite, got {value}')
    return value


@dataclass(frozen=True)
class Manoeuvre:
    """
    A scripted experiment: commands over time and one optional disturbance pulse.

    Validated and immutable; a bad value raises a `ManoeuvreError` subclass naming it.
    """

    duration: float
    """Simulated time (s), > 0."""

    commands: Tuple[Tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),)
    """Rows ``(t_from [s], v [m/s], w [rad/s])`` sorted by time: from ``t_from`` on the
    controller is commanded speed ``v`` and yaw rate ``w`` (zero before the first row)."""

    disturbance_time: Optional[float] = None
    """Start of the disturbance pulse (s), or None for none."""

    disturbance_torques: Tuple[float, float] = (0.0, 0.0)
    """Disturbance ``(left, right)`` added to the clipped motor torques (N m)."""

    disturbance_duration: float = SimulatorConfig.disturbance_duration
    """Length of the pulse (s), the simulator's ``disturbance_duration``; > 0."""

    initial_state: State = State()
    """State at t = 0."""

    def __post_init__(self):
        duration = _finite('duration', self.duration, InvalidDurationError)
        if not duration > 0.0:
            raise InvalidDurationError(f'duration must be > 0 s, got {duration}')
        object.__setattr__(self, 'duration', duration)
        rows = []
        for i, row in enumerate(self.commands):
            try:
                t, v, w = row
            except (TypeError, ValueError):
                raise InvalidCommandError(
                    f'commands[{i}] must be (t [s], v [m/s], w [rad/s]), got {row!r}') from None
            rows.append(tuple(_finite(f'commands[{i}][{j}]', value, InvalidCommandError)
                              for j, value in enumerate((t, v, w))))
            if i and rows[i][0] < rows[i - 1][0]:
                raise InvalidCommandError(
                    f'commands must be sorted by time: commands[{i}] at {rows[i][0]} s comes '
                    f'after commands[{i - 1}] at {rows[i - 1][0]} s')
        object.__setattr__(self, 'commands', tuple(rows))
        if self.disturbance_time is not None:
            object.__setattr__(self, 'disturbance_time', _finite(
                'disturbance_time', self.disturbance_time, InvalidDisturbanceError))
        try:
            left, right = self.disturbance_torques
        except (TypeError, ValueError):
            raise InvalidDisturbanceError(
                'disturbance_torques must be (left, right) in N m, got '
                f'{self.disturbance_torques!r}') from None
        object.__setattr__(self, 'disturbance_torques', (
            _finite('disturbance_torques[0]', left, InvalidDisturbanceError),
            _finite('disturbance_torques[1]', right, InvalidDisturbanceError)))
        length = _finite('disturbance_duration', self.disturbance_duration,
                         InvalidDisturbanceError)
        if not length > 0.0:
            raise InvalidDisturbanceError(f'disturbance_duration must be > 0 s, got {length}')
        object.__setattr__(self, 'disturbance_duration', length)
        object.__setattr__(self, 'initial_state', State(*self.initial_state))

    def replace(self, **changes) -> 'Manoeuvre':
        """Return a copy with some fields changed (validated again)."""
        values = dict(self.__dict__)
        values.update(changes)
        return Manoeuvre(**values)


def spin_impulse(spin_rate: float = math.pi, impulse_time: float = 3.0,
                 duration: float = 6.0, torque: float = 10.0,
                 impulse_duration: float = SimulatorConfig.disturbance_duration) -> Manoeuvre:
    """
    Return a spin on the spot from 0 s with a torque impulse on both wheels (Fig. 4).

    Parameters
    ----------
    spin_rate : float
        Yaw-rate command (rad/s), default 180 deg/s.
    impulse_time, duration : float
        Start of the impulse and end of the run (s).
    torque : float
        Impulse on each wheel (N m).
    impulse_duration : float
        Length of the impulse (s).

    Returns
    -------
    Manoeuvre

    """
    return Manoeuvre(duration=duration, commands=((0.0, 0.0, spin_rate),),
                     disturbance_time=impulse_time, disturbance_torques=(torque, torque),
                     disturbance_duration=impulse_duration)


def simulator_config(params: RobotParams, manoeuvre: Manoeuvre, variant: str = 'exact',
                     physics_rate: float = 1000.0, publish_rate: float = 200.0,
                     max_wheel_torque: Optional[float] = None) -> SimulatorConfig:
    """
    Return the simulator configuration a manoeuvre runs with (the node's defaults).

    Parameters
    ----------
    params : RobotParams
        The robot.
    manoeuvre : Manoeuvre
        Supplies the disturbance duration and the initial state.
    variant : str
        Model variant.
    physics_rate, publish_rate : float
        Integration and controller sample rates (Hz).
    max_wheel_torque : float, optional
        Motor limit (N m); default the simulator's.

    Returns
    -------
    SimulatorConfig

    """
    limit = {} if max_wheel_torque is None else {'max_wheel_torque': max_wheel_torque}
    return SimulatorConfig(robot=params, model=variant, physics_rate=physics_rate,
                           publish_rate=publish_rate, clock_rate=publish_rate,
                           start=InitialState.of(manoeuvre.initial_state),
                           disturbance_duration=manoeuvre.disturbance_duration, **limit)


def schedule(manoeuvre: Manoeuvre, config: SimulatorConfig) -> Plan:
    """Return the manoeuvre's times rounded to whole physics steps of ``config``."""
    rate = config.physics_rate
    disturbance = -1
    if manoeuvre.disturbance_time is not None:
        disturbance = int(round(manoeuvre.disturbance_time * rate))
    return Plan(steps=int(round(manoeuvre.duration * rate)),
                sample_every=config.steps_per_publish,
                command_steps=tuple(int(round(row[0] * rate)) for row in manoeuvre.commands),
                commands=tuple((row[1], row[2]) for row in manoeuvre.commands),
                disturbance_step=disturbance)


def command_stream(manoeuvre: Manoeuvre, period_ns: int = 50_000_000) -> Tuple[tuple, ...]:
    """
    Return a manoeuvre's commands as stamped cmd_vel sent ahead of time.

    One ``(stamp [ns], v [m/s], w [rad/s])`` every ``period_ns`` (default 20 Hz, ``drive``'s
    rate) from 0 to the end of the manoeuvre, each the command in force at its stamp (zero
    before the first row): what ``drive --stamped --lookahead`` sends for a script.
    """
    stream = []
    for k in range(int(manoeuvre.duration * 1e9) // period_ns + 1):
        stamp = k * period_ns
        v = w = 0.0
        for t_from, row_v, row_w in manoeuvre.commands:
            if int(round(t_from * 1e9)) <= stamp:
                v, w = row_v, row_w
        stream.append((stamp, v, w))
    return tuple(stream)


def _run_manoeuvre(engine, controllers, manoeuvre: Manoeuvre, observe=None, observe_step=None):
    """
    Run a manoeuvre through the two nodes' own loop in one process, on every robot of a fleet.

    The engine of the ``simulator`` node with its sensor and motor models, and each robot's
    controller core (`twbmr_ros.core.simulator.closed_loop._run_nodes`), in lockstep: what the two
    nodes give for the same parameters over DDS.  Each robot starts from the manoeuvre's
    initial state and takes its disturbance (with the manoeuvre's pulse length); each
    controller gets the commands as stamped cmd_vel sent ahead (`command_stream`), so it must
    take stamped commands (``cmd_vel_stamped``).

    Parameters
    ----------
    engine : twbmr_ros.core.simulator.engine.Engine
        The simulator (`SCALAR`, or N robots as one of arrays:
        `twbmr_ros.core.simulator.batch._nodes_batch`); run in lockstep whatever its ``lockstep``
        setting.
    controllers : sequence of Controller
        Each robot's controller.
    manoeuvre : Manoeuvre
        What to run; its end is rounded up to a whole controller sample.
    observe, observe_step : callable, optional
        As `_run_nodes`: at every sample, after every physics step.

    Returns
    -------
    state : EngineState
        At the end.
    controllers : tuple of ControllerNodeState
        Each controller at the end.

    Raises
    ------
    ManoeuvreError
        If a controller does not take stamped cmd_vel.

    """
    for index, control in enumerate(controllers):
        if not control.cmd_vel_stamped:
            raise ManoeuvreError(f'the controller of robot {index} takes unstamped cmd_vel '
                                 '(cmd_vel_stamped false): a manoeuvre sends stamped ones')
    start = InitialState.of(manoeuvre.initial_state)
    robots = [(name, replace(config, start=start,
                             disturbance_duration=manoeuvre.disturbance_duration))
              for name, config in zip(engine.names, engine.configs)]
    engine = engine.reconfigured(robots, replace(engine.config, lockstep=True))
    plan = schedule(manoeuvre, engine.config)
    state = engine.start()
    if plan.disturbance_step >= 0:
        for index in range(len(robots)):
            state = engine.take_disturbance(state, index, manoeuvre.disturbance_torques,
                                            plan.disturbance_step)
    return _run_nodes(engine, controllers, plan.steps, command_stream(manoeuvre), observe,
                      state=state, observe_step=observe_step)


class Trace(NamedTuple):
    """The time series of one closed-loop run (one row per physics step, SI units)."""

    t: np.ndarray
    """Times (s), shape (steps + 1,), from 0."""
    states: np.ndarray
    """States, shape (steps + 1, 8), columns as `State`."""
    motor: np.ndarray
    """Clipped motor torques ``(T_L, T_R)`` applied over the step ending at ``t``, shape
    (steps + 1, 2) (N m); row 0 is zero."""
    disturbance: np.ndarray
    """Disturbance torques over the step ending at ``t``, shape (steps + 1, 2) (N m)."""
    reference: np.ndarray
    """Shaped ``(v_ref [m/s], w_ref [rad/s])`` of the last controller sample at or before
    ``t``, shape (steps + 1, 2)."""
    fallen: bool
    """Whether the body reached the ground or the controller found it fallen."""

    def column(self, name: str) -> np.ndarray:
        """Return one state column by its `State` field name."""
        return self.states[:, State._fields.index(name)]


def _stack(rows) -> np.ndarray:
    """Return equally long rows of floats as one array (rows, columns)."""
    return np.fromiter(itertools.chain.from_iterable(rows), float,
                       len(rows) * len(rows[0])).reshape(len(rows), -1)


def simulate(params: RobotParams, manoeuvre: Manoeuvre, variant: str = 'exact',
             config: Optional[ControllerConfig] = None, gains: Optional[Gains] = None,
             sim_config: Optional[SimulatorConfig] = None,
             measure: Callable = exact_measurement) -> Trace:
    """
    Run one robot and its controller through a manoeuvre (the reference closed loop).

    Parameters
    ----------
    params : RobotParams
        The robot (the simulator's and the controller's ``robot.*``).
    manoeuvre : Manoeuvre
        Commands and disturbance.
    variant : str
        Model variant the simulator integrates (see `MODEL_VARIANTS`).
    config : ControllerConfig, optional
        Controller settings, default `ControllerConfig()`.
    gains : Gains, optional
        Default: ``design_lqr(params, config)``, what the controller node computes.
    sim_config : SimulatorConfig, optional
        Default: `simulator_config` for these arguments.
    measure : callable
        What the controller measures: `exact_measurement` (default) or `imu_measurement`.

    Returns
    -------
    Trace
        Every physics step of the run.

    """
    config = ControllerConfig() if config is None else config
    gains = design_lqr(params, config) if gains is None else gains
    if sim_config is None:
        sim_config = simulator_config(params, manoeuvre, variant)
    plan = schedule(manoeuvre, sim_config)
    # Rows collected in lists and stacked once at the end (a numpy row assignment per step
    # costs more than a tenth of the step).
    states, motor = [tuple(manoeuvre.initial_state)], [(0.0, 0.0)]
    extra, reference = [(0.0, 0.0)], [(0.0, 0.0)]
    fell = [False]

    def observe(step, sim, supervisor):
        states.append(sim.state)
        motor.append(sim.applied)
        extra.append(sim.disturbance)
        reference.append((supervisor.law.v_ref, supervisor.law.w_ref))
        fell[0] = fell[0] or sim.fallen or supervisor.fallen

    _run(lockstep_engine(sim_config), gains, config, plan,
         SimulationState(step=0, state=manoeuvre.initial_state),
         manoeuvre.disturbance_torques, observe, measure)
    states, motor = _stack(states), _stack(motor)
    extra, reference = _stack(extra), _stack(reference)
    t = np.arange(plan.steps + 1) * sim_config.physics_period
    return Trace(t=t, states=states, motor=motor, disturbance=extra, reference=reference,
                 fallen=fell[0])


STEP_BAND = 0.02
"""Settling band of `step_response`, a fraction of the step."""


def step_response(config, axis, size, stop, end, params=None):
    """
    Run one step and its stop; return the trace and its metrics.

    Parameters
    ----------
    config : ControllerConfig
        The controller.
    axis : str
        ``'speed'`` or ``'yaw'``.
    size : float
        The step (m/s or rad/s).
    stop, end : float
        When the command drops to zero, and the end of the run (s).
    params : RobotParams, optional
        The robot, default `RobotParams()`.

    Returns
    -------
    dict
        ``trace`` and ``overshoot`` (fraction of the step), ``settling`` (s from the step
        until the response stays within `STEP_BAND` of it), ``stop_settling`` (s from the stop
        until it stays within `STEP_BAND` of the step around zero), ``pitch`` (largest |pitch|,
        rad), ``torque`` (largest |wheel torque|, N m), ``dip`` (largest backward response
        before the stop: the non-minimum-phase start, m/s or rad/s), ``reverse`` (largest
        backward response after the stop), ``rollback`` (m the robot rolls back after the
        stop), ``final`` (the response at ``end``), ``fallen``.

    """
    params = RobotParams() if params is None else params
    command = (size, 0.0) if axis == 'speed' else (0.0, size)
    manoeuvre = Manoeuvre(duration=end, commands=((0.0,) + command, (stop, 0.0, 0.0)))
    trace = simulate(params, manoeuvre, config=config)
    response = trace.column('velocity' if axis == 'speed' else 'yaw_rate')
    on, off = trace.t < stop, trace.t >= stop
    outside = np.nonzero(on & (np.abs(response - size) > STEP_BAND * size))[0]
    after = np.nonzero(off & (np.abs(response) > STEP_BAND * size))[0]
    travel = trace.column('x')
    return {
        'trace': trace,
        'overshoot': max(0.0, (float(np.max(response[on])) - size) / size),
        'settling': float(trace.t[outside[-1]]) if outside.size else 0.0,
        'stop_settling': float(trace.t[after[-1]] - stop) if after.size else 0.0,
        'pitch': float(np.max(np.abs(trace.column('pitch')))),
        'torque': float(np.max(np.abs(trace.motor))),
        'dip': max(0.0, -float(np.min(response[on]))),
        'reverse': max(0.0, -float(np.min(response[off]))),
        'rollback': float(np.max(travel[off]) - travel[-1]),
        'final': float(response[-1]),
        'fallen': bool(trace.fallen),
    }
