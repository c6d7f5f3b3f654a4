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
Scripted manoeuvres and the in-process closed loop of one robot (no rclpy).

`Manoeuvre` describes an experiment: the speed / yaw-rate commands over time and an optional
disturbance torque pulse on the wheels.  `simulate` runs one robot through it with exactly the
code of the two nodes, in the order the nodes run it in lockstep:

* physics at ``physics_rate`` (1 kHz) by `twbmr_ros.core.simulation.advance` (RK4, motor
  clipping to ``max_wheel_torque``, the disturbance added after the clipping, the fall);
* every ``physics_rate / publish_rate`` steps (200 Hz) the controller answers the sample at
  ``t_k`` with `twbmr_ros.core.control.control_step`; the torques take effect one physics step
  later, from ``t_k + 1 ms``, as the simulator's lockstep mode applies them;
* once the controller has found the robot fallen it latches, like the controller node, and
  commands zero torque from then on.

The controller reads the pitch, speed, pitch rate and yaw rate straight from the state: the
node gets them from the IMU quaternion and odometry, which reproduces them to rounding
(about 1e-16 rad).  `twbmr_ros.core.batch.simulate_batch` is the vectorised twin of
`simulate`; the tests hold the two together to 1e-12.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple, Optional, Tuple

import numpy as np

from .control import control_step, ControllerConfig, ControllerState, design_lqr, Gains
from .model import Dynamics, State
from .params import RobotParams
from .simulation import advance, SimulationState, SimulatorConfig, TimedInput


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

    disturbance_duration: float = 0.01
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


class Schedule(NamedTuple):
    """A `Manoeuvre` in whole physics steps, as both closed loops use it."""

    steps: int
    """Number of physics steps to run."""
    sample_every: int
    """Physics steps per controller sample."""
    command_steps: Tuple[int, ...]
    """Physics step from which each command row holds."""
    commands: Tuple[Tuple[float, float], ...]
    """``(v [m/s], w [rad/s])`` of each row."""
    disturbance_step: int
    """Physics step at which the disturbance starts (-1: none)."""


def simulator_config(params: RobotParams, manoeuvre: Manoeuvre, variant: str = 'exact',
                     physics_rate: float = 1000.0, publish_rate: float = 200.0,
                     max_wheel_torque: float = 20.0) -> SimulatorConfig:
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
    max_wheel_torque : float
        Motor limit (N m).

    Returns
    -------
    SimulatorConfig

    """
    return SimulatorConfig(robot=params, model=variant, physics_rate=physics_rate,
                           publish_rate=publish_rate, clock_rate=publish_rate,
                           initial_state=manoeuvre.initial_state,
                           max_wheel_torque=max_wheel_torque,
                           disturbance_duration=manoeuvre.disturbance_duration)


def schedule(manoeuvre: Manoeuvre, config: SimulatorConfig) -> Schedule:
    """Return the manoeuvre's times rounded to whole physics steps of ``config``."""
    rate = config.physics_rate
    disturbance = -1
    if manoeuvre.disturbance_time is not None:
        disturbance = int(round(manoeuvre.disturbance_time * rate))
    return Schedule(steps=int(round(manoeuvre.duration * rate)),
                    sample_every=config.steps_per_publish,
                    command_steps=tuple(int(round(row[0] * rate)) for row in manoeuvre.commands),
                    commands=tuple((row[1], row[2]) for row in manoeuvre.commands),
                    disturbance_step=disturbance)


def target_at(plan: Schedule, step: int) -> Tuple[float, float]:
    """Return the command ``(v [m/s], w [rad/s])`` in force at physics step ``step``."""
    target = (0.0, 0.0)
    for start, command in zip(plan.command_steps, plan.commands):
        if start <= step:
            target = command
    return target


def sample_dt(period: float, previous_ns: Optional[int], stamp_ns: int) -> float:
    """
    Return the ``dt`` the controller node passes to `control_step` for a sample.

    The node uses its design period for the first sample, afterwards the difference of the
    integer-nanosecond stamps, limited to ``[0, 4 period]``.
    """
    if previous_ns is None:
        return period
    return min(max((stamp_ns - previous_ns) * 1e-9, 0.0), 4.0 * period)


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


def simulate(params: RobotParams, manoeuvre: Manoeuvre, variant: str = 'exact',
             config: Optional[ControllerConfig] = None, gains: Optional[Gains] = None,
             sim_config: Optional[SimulatorConfig] = None) -> Trace:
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

    Returns
    -------
    Trace
        Every physics step of the run.

    """
    config = ControllerConfig() if config is None else config
    gains = design_lqr(params, config) if gains is None else gains
    if sim_config is None:
        sim_config = simulator_config(params, manoeuvre, variant)
    dynamics = Dynamics(sim_config.robot, sim_config.model)
    plan = schedule(manoeuvre, sim_config)
    sim = SimulationState(step=0, state=sim_config.initial_state)
    command, disturbance = TimedInput(), TimedInput()
    ctrl, latched, previous_ns, pending = ControllerState(), False, None, (0.0, 0.0)
    states = np.empty((plan.steps + 1, 8))
    motor = np.zeros((plan.steps + 1, 2))
    extra = np.zeros((plan.steps + 1, 2))
    reference = np.zeros((plan.steps + 1, 2))
    states[0] = sim.state
    fell = False
    for n in range(plan.steps):
        if n == plan.disturbance_step:
            disturbance = TimedInput(manoeuvre.disturbance_torques, n)
        sample = n % plan.sample_every == 0
        if sample:
            stamp_ns = sim_config.step_nanoseconds(n)
            dt = sample_dt(config.period, previous_ns, stamp_ns)
            previous_ns = stamp_ns
            if latched:
                ctrl, pending = ControllerState(), (0.0, 0.0)
            else:
                s = sim.state
                ctrl, pending, info = control_step(
                    gains, config, ctrl, (s.pitch, s.velocity, s.pitch_rate, s.yaw_rate),
                    target_at(plan, n), dt)
                latched = info['fallen']
        sim = advance(dynamics, sim_config, sim, command, disturbance)
        if sample:
            command = TimedInput(pending, sim.step)     # in force from t_k + 1 step
        states[n + 1] = sim.state
        motor[n + 1] = sim.applied
        extra[n + 1] = sim.disturbance
        reference[n + 1] = (ctrl.v_ref, ctrl.w_ref)
        fell = fell or sim.fallen or latched
    t = np.arange(plan.steps + 1) * sim_config.physics_period
    return Trace(t=t, states=states, motor=motor, disturbance=extra, reference=reference,
                 fallen=fell)
