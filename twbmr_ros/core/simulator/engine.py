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
The simulator's engine: the robots, their sensors and motors, and the schedule of samples.

What the ``simulator`` node does, without ROS and without a clock, for one robot or several
(each with its own configuration): an `Engine` holds what does not change (the
configurations, the dynamics), an `EngineState` everything that does (each robot's
`SimulationState`, its sensor models and random stream, the commands in force, the lockstep
answer held, the resets asked for, pause and step).  Every method returns a new state.

The schedule, in physics steps of ``1 / physics_rate``:

* a *sample* every ``steps_per_imu`` steps (the IMU's own rate): `sample` measures it, and
  every ``steps_per_publish`` steps (a *publish period*) odom, joint_states and the wheel
  odometry come with it, late by ``sensor_delay`` publish periods;
* the answer rule of lockstep: the torques answering the sample at step k are held
  (`take_torques`) and act from step k + 1 (`integrate`); in real time a command acts from
  the step the caller says (the first one after it arrived);
* resets (`request_reset`: the robots' states, or the simulation time back to 0, or both),
  placements (`request_placement`: a robot's pose and velocities set at once) and pause and step
  (`pause`, `request_step`, `begin_period`) act at publish periods.

The simulation's state as the ROS 2 simulation standard names it (playing, paused, stopped,
quitting) and its transitions are `transition`'s; what one step is, is the engine's: one
publish period.  What the simulation control asks for (from the node's service threads) is a
`Requests` value changed by pure functions (`change_state`, `ask_step`, `ask_reset`,
`ask_placement`) and handed to the engine at publish periods (`Engine.hand`), which numbers
and counts done the steps, resets and placements in the `EngineState`; a lockstep sample gone
on from unanswered (``lockstep_timeout``) is counted there too (`Engine.go_on`).  An entity's
acceleration (`base_acceleration`) is the exact model's.

The simulator's run (`twbmr_ros.core.simulator.run_loop.SimulationLoop`) paces this against the
wall clock and hands what `sample` returns to the node to publish; the in-process loops
(`twbmr_ros.core.simulator.closed_loop`) call the same methods.  For N robots at
once (``xp = ARRAY``) the engine holds one robot whose fields are arrays: its sensor models
too (``batch``: the N robots' configurations), each robot drawing its own noise stream, the
one it draws alone (`twbmr_ros.core.physics.sensor_models.RobotStreams`).
"""

import math
from typing import Callable, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .simulation import (accelerations_now, batch_slip, initial_simulation, physics_step,
                         sensor_reading, SimulationState, SimulatorConfig, slip_model,
                         TimedInput)
from ..physics.contact import contact_forces
from ..physics.model import (ArrayDynamics, coefficients as model_coefficients, Dynamics,
                             is_tilted, stack_coefficients)
from ..physics.robot import stack_robot_params
from ..physics.sensor_models import (initial_sensor_state, robot_generators, RobotStreams,
                                     sample_imu, sample_wheels)
from ..physics.slip import ROLLING, wheel_accelerations
from ..physics.terrain import from_odom, plane, stack_planes, to_odom
from ..xp import SCALAR


def realism(config) -> str:
    """Return which sensor and motor models of a `SimulatorConfig` are on, as text."""
    imu, sensors = config.sensors.imu, config.sensors
    models = [name for name, on in (
        ('IMU noise', imu.noisy), ('IMU bias', any(imu.gyro_bias) or any(imu.accel_bias)),
        ('IMU lever arm', any(imu.position)),
        ('no IMU orientation', not imu.publish_orientation),
        (f'{sensors.encoder.counts_per_revolution}-count encoders',
         sensors.encoder.counts_per_revolution),
        (f'sensor delay {sensors.latency.sensor_delay} periods', sensors.latency.sensor_delay),
        ('DC motors', config.motor.enabled)) if on]
    if models:
        models.append(f'noise_seed {sensors.noise_seed}')
    return ', '.join(models) or 'exact sensors, ideal torque'


def answer_in_force(torques, sample_step: int) -> TimedInput:
    """
    Return the lockstep answer rule applied: the torques answering a sample, as a command.

    Parameters
    ----------
    torques : tuple
        ``(T_L, T_R)`` (N m; floats, or arrays of N robots).
    sample_step : int
        The physics step of the sample they answer.

    Returns
    -------
    TimedInput
        In force from the step after the sample (``sample_step + 1``): the controller
        computes while the step that starts at its sample is taken.

    """
    return TimedInput(torques, sample_step + 1)


PLAYING, PAUSED, STOPPED, QUITTING = 'playing', 'paused', 'stopped', 'quitting'
"""The simulation's states (the standard's STATE_PLAYING ... STATE_QUITTING).  Stopped is
paused and reset (the robots' states and the simulation time), with no step since."""

OK, ALREADY, INCORRECT = 'ok', 'already', 'incorrect'
"""The outcomes of a `transition`."""


class Transition(NamedTuple):
    """What a change of the simulation's state does (`transition`)."""

    outcome: str
    """`OK`; `ALREADY` (in the target state: nothing to do); `INCORRECT` (not allowed)."""
    paused: Optional[bool] = None
    """Pause (True) or run (False); None: unchanged."""
    reset: bool = False
    """Reset everything (the robots' states and the simulation time), as a full restart."""
    quits: bool = False
    """Stop the simulation and end the simulator."""
    message: str = ''
    """What was done, or why not."""


def transition(current: str, target: str) -> Transition:
    """
    Return what changing the simulation's state from ``current`` to ``target`` does.

    Playing and paused map to run and pause; stopped is paused and reset (to the initial
    state at t = 0); quitting stops and ends the simulator.  In the target state already:
    `ALREADY`.  From stopped, pausing is `INCORRECT` (the standard's example of an
    incorrect transition): play it, or step it (which leaves it paused).
    """
    if target == current:
        return Transition(ALREADY, message=f'the simulation is {current} already')
    if current == QUITTING:
        return Transition(INCORRECT, message='the simulator is quitting')
    if target == QUITTING:
        return Transition(OK, paused=True, quits=True, message='quitting')
    if target == PLAYING:
        return Transition(OK, paused=False, message='playing')
    if target == PAUSED:
        if current == STOPPED:
            return Transition(INCORRECT, message=(
                'the simulation is stopped: pausing a stopped simulation is an incorrect '
                'transition; play it, or step it (a step leaves it paused)'))
        return Transition(OK, paused=True, message='paused')
    if target == STOPPED:
        return Transition(OK, paused=True, reset=True,
                          message='stopped: paused, and reset to the initial state at t = 0')
    return Transition(INCORRECT, message=f'unknown target state {target!r}')


class Placement(NamedTuple):
    """
    A robot's pose and velocities in its odom frame, set at once (`request_placement`).

    On a slope ``x, y`` are odom's (the robot goes onto the plane's point there, its height
    from the plane) and ``yaw`` the chassis yaw about the plane's normal.
    """

    x: float
    """Axle centre position along the odom frame's x (m)."""
    y: float
    """Axle centre position along the odom frame's y (m)."""
    yaw: float
    """Yaw (rad), about the plane's normal (odom's z when flat)."""
    velocity: float
    """Forward speed (m/s)."""
    yaw_rate: float
    """Yaw rate (rad/s)."""


class Acceleration(NamedTuple):
    """
    A robot's base_link acceleration relative to its odom frame, in base_link's axes.

    The axes of the twist of an entity's state (the standard's convention): base_link moves
    in the plane and turns about z, so its linear acceleration is ``(v', v psi', 0)`` (the
    second term is the centripetal one of turning at speed) and its angular one
    ``(0, 0, psi'')``.
    """

    forward: float
    """Along base_link's x: the paper's x'' = v' (m/s^2)."""
    lateral: float
    """Along base_link's y: v psi', towards the centre of the turn (m/s^2)."""
    yaw: float
    """About z: psi'' (rad/s^2)."""


def base_acceleration(dynamics: Dynamics, sim: SimulationState, slip=None) -> Acceleration:
    """
    Return base_link's acceleration at ``sim``'s instant, from the model, eqs. (25)-(27).

    The accelerations of the exact model at that state with the torques (motor plus
    disturbance) of the physics step that ended there, as the accelerometer sees them
    (`twbmr_ros.core.simulator.simulation.sensor_reading`; the slipping equations' where
    ``slip`` is given); a body lying on the ground is at rest (zeros).
    """
    if sim.fallen:
        return Acceleration(0.0, 0.0, 0.0)
    state = sim.state
    x_dd, _, psi_dd = accelerations_now(dynamics, sim, slip)
    return Acceleration(float(x_dd), float(state.velocity * state.yaw_rate), float(psi_dd))


class RobotState(NamedTuple):
    """One robot's part of an `EngineState`."""

    sim: SimulationState
    """The mechanics and the motors."""
    sensing: object
    """The sensor models' `SensorState` (with the robot's random stream); None for exact
    sensors read in-process."""
    command: TimedInput = TimedInput()
    """The motor command in force."""
    answer: Optional[tuple] = None
    """``(torques, stamp [ns])``: the newest lockstep answer, held until its step."""
    answered_ns: int = -1
    """Stamp of the newest torque command taken (ns)."""
    disturbance: TimedInput = TimedInput()
    """The disturbance torques in force."""
    reading: Optional[tuple] = None
    """``(step, ImuMeasured, WheelMeasured)`` of the last sample measured."""
    saturation: Tuple[int, int] = (0, 0)
    """Physics steps with a saturated motor, and all physics steps (motor model on)."""
    slip: Tuple[int, int, int] = (0, 0, 0)
    """On a ground where the wheels may slip: the wheels' slips begun (a wheel rolling at one
    step, slipping at the next), the lateral skids begun (`SimulationState.skidding`), and
    the steps with stick-slip events left unlocated (`SimulationState.unresolved`)."""
    lift_off: Tuple[int, bool] = (0, False)
    """The lift-offs begun (a wheel whose normal force is <= 0 at a sample where neither's
    was at the one before: the model keeps both wheels on the ground), and whether one
    lifts at the last sample measured (`lifting_wheels`; one robot)."""


class EngineState(NamedTuple):
    """Everything that changes while the engine runs; start from `Engine.start`."""

    step: int
    """Physics steps since the start: simulation time is ``step / physics_rate``."""
    robots: Tuple[RobotState, ...]
    """Each robot, in the order of `Engine.robots`."""
    resets: frozenset = frozenset()
    """Indices of the robots to put back to their initial state at the next publish period."""
    paused: bool = False
    """Paused: `begin_period` holds the simulation at publish periods."""
    steps_requested: int = 0
    """Publish periods asked for by `request_step` while paused, since the start."""
    steps_done: int = 0
    """Those of them done."""
    stepping: bool = False
    """The publish period under way is a requested step."""
    time_reset: bool = False
    """Put the simulation time back to 0 at the next publish period."""
    placements: Tuple[Tuple[int, Placement], ...] = ()
    """``(index, Placement)`` to apply at the next publish period, in the order asked."""
    edits_handed: int = 0
    """The newest ticket (`Requests.edits`) of a reset or placement handed over (`hand`)."""
    edits_done: int = 0
    """The newest ticket of those done: every reset and placement up to it is done."""
    unanswered: int = 0
    """Lockstep samples the simulation went on from without every answer (`go_on`)."""
    reached_ns: int = -1
    """The simulation time reached when it last went back to 0 (ns; -1: it never did)."""


class Sample(NamedTuple):
    """What the simulator publishes at one sample, as core values."""

    step: int
    """Physics step of the sample."""
    full: bool
    """A publish period: odom, joint_states, wheel_odom and /tf come with the imu."""
    imu: Tuple[object, ...]
    """Per robot the `ImuMeasured` due now (its ``step`` is its stamp; older with
    ``sensor_delay``)."""
    wheels: Tuple[object, ...]
    """Per robot the `WheelMeasured` due now (its ``truth`` is the exact reading of odom and
    /tf); published where ``full``."""
    reset: Tuple[bool, ...]
    """Per robot: reset (its state, or the time) or placed at this sample."""
    restarted: bool = False
    """The simulation time went back to 0 at this sample (``step`` is 0)."""
    causes: Tuple[str, ...] = ()
    """Per robot why it was reset (`RESET`, `PLACED`, `RESTARTED`), or ''."""


RESET, PLACED, RESTARTED = 'reset', 'placed', 'restarted'
"""Why a robot started afresh at a sample: put back to its initial state, placed
(`request_placement`), or the simulation time went back to 0 (`Sample.causes`)."""


class Requests(NamedTuple):
    """
    What the simulation control asked for (services, on other threads), as pure values.

    The control's functions (`change_state`, `ask_step`, `ask_reset`, `ask_placement`)
    return new requests; the physics hands them to the engine at publish periods
    (`Engine.hand`), which counts what it took and did in the `EngineState`: a step asked
    for is numbered (``steps``) and done once ``EngineState.steps_done`` reaches its number,
    a reset or placement gets a ticket (``edits``) and is done once
    ``EngineState.edits_done`` reaches it.
    """

    paused: bool = False
    """Paused (PAUSED or STOPPED) rather than playing."""
    steps: int = 0
    """Steps asked for since the start and not retracted (the number of the newest)."""
    resets: frozenset = frozenset()
    """Robots to put back to their initial state, not yet handed over."""
    time_reset: bool = False
    """The simulation time to go back to 0, not yet handed over."""
    placements: Tuple[Tuple[int, Placement], ...] = ()
    """``(index, Placement)`` not yet handed over, in the order asked."""
    edits: int = 0
    """Resets and placements asked for since the start: the ticket of the newest."""
    stopped: bool = False
    """STOPPED: paused and reset, neither stepped nor placed since."""
    quitting: bool = False
    """QUITTING: the simulator ends."""


def simulation_state(requests: Requests) -> str:
    """Return the simulation's state: `PLAYING`, `PAUSED`, `STOPPED` or `QUITTING`."""
    if requests.quitting:
        return QUITTING
    if requests.stopped:
        return STOPPED
    return PAUSED if requests.paused else PLAYING


def change_state(requests: Requests, target: str, steps_done: int
                 ) -> Tuple[Requests, Transition]:
    """
    Return the requests after asking for ``target`` (`transition`), and the change.

    ``steps_done`` is `EngineState.steps_done`: playing and stopping forget the steps asked
    for and not begun (`retract_steps`).  The reset a stop asks for (``Transition.reset``) is
    the caller's to ask (`ask_reset`), so that it gets its ticket.
    """
    change = transition(simulation_state(requests), target)
    if change.outcome != OK:
        return requests, change
    if change.paused is not None:
        requests = requests._replace(paused=change.paused)
    if change.paused is False or target == STOPPED:
        requests = retract_steps(requests, steps_done)
    return requests._replace(quitting=requests.quitting or change.quits,
                             stopped=target == STOPPED), change


class StepOutcome(NamedTuple):
    """What a run of steps did (`step_refusal`, `steps_outcome`)."""

    kind: str
    """'ok' (all done), 'running' (refused: playing), 'failed' or 'cancelled'."""
    done: int
    """Steps done."""
    message: str
    """What was done, or why not."""
    unanswered: int = 0
    """Lockstep samples in them the simulation went on from without every answer."""


def step_refusal(requests: Requests) -> Optional[StepOutcome]:
    """
    Return why a run of steps cannot be asked for now, or None if it can.

    Only a paused (or stopped) simulation steps: playing refuses a run ('running'), and so
    does quitting ('failed').
    """
    if requests.paused and not requests.quitting:
        return None
    if not requests.quitting:
        return StepOutcome('running', 0, (
            'the simulation is running: pause it first (~/pause true, or SetSimulationState '
            'STATE_PAUSED); a step advances a paused simulation'))
    return StepOutcome('failed', 0, 'the simulator is quitting')


def run_end(requests: Requests, done: int) -> Optional[StepOutcome]:
    """
    Return why a run of steps under way (``done`` of them done) ends early, or None.

    Leaving the pause (playing), a stop (`STOPPED` resets: what was asked of the simulation
    before is gone) and quitting end it ('failed').
    """
    if requests.quitting:
        return StepOutcome('failed', done, f'the simulator is quitting: {done} steps done')
    if not requests.paused:
        return StepOutcome('failed', done, f'the simulation left the pause after {done} steps')
    if requests.stopped:
        return StepOutcome('failed', done, f'the simulation was stopped after {done} steps')
    return None


def ask_step(requests: Requests, count: int = 1, steps_done: int = 0
             ) -> Tuple[Requests, int]:
    """
    Ask for ``count`` more steps (a stopped simulation is then paused); return the last's number.

    They are numbered after those asked for and after ``steps_done``
    (`EngineState.steps_done`, which a step under way when the simulation was played may
    have passed), and granted one after the other at consecutive publish periods
    (`Engine.hand`).
    """
    steps = max(requests.steps, steps_done) + count
    return requests._replace(steps=steps, stopped=False), steps


def retract_steps(requests: Requests, done: int) -> Requests:
    """
    Return the requests without the steps asked for after number ``done`` (a run that ends).

    ``done`` is `EngineState.steps_done`; a step under way is finished all the same.
    """
    return requests._replace(steps=min(requests.steps, done))


def ask_reset(requests: Requests, indices, time: bool = False) -> Requests:
    """Ask for the robots ``indices`` to be reset and or the time to go back to 0 (a ticket)."""
    return requests._replace(resets=requests.resets | frozenset(indices),
                             time_reset=requests.time_reset or time, edits=requests.edits + 1)


def ask_placement(requests: Requests, index: int, placement: Placement) -> Requests:
    """Ask for robot ``index`` to be placed (a ticket); a stopped simulation is then paused."""
    return requests._replace(placements=requests.placements + ((index, placement),),
                             edits=requests.edits + 1, stopped=False)


def edits_waiting(state: EngineState, requests: Requests) -> bool:
    """Whether resets or placements wait: asked for, or handed over and not yet done."""
    return bool(requests.resets or requests.time_reset or requests.placements
                or state.resets or state.time_reset or state.placements)


def unanswered_note(unanswered: int, lockstep_timeout: float) -> str:
    """Return what a run of steps says about samples not answered in lockstep ('' if none)."""
    if not unanswered:
        return ''
    samples = '1 sample was' if unanswered == 1 else f'{unanswered} samples were'
    return (f'; {samples} not answered within lockstep_timeout '
            f'{lockstep_timeout:g} s: the simulation went on with the last command (the '
            'lockstep timeout rule), so this run is no longer reproducible')


def slip_counts(counts: Tuple[int, int, int], before: SimulationState,
                after: SimulationState) -> Tuple[int, int, int]:
    """
    Return `RobotState.slip` counted on by one physics step from ``before`` to ``after``.

    A slip begins where a wheel that rolled at ``before`` slips at ``after``; a skid where
    ``after`` skids and ``before`` did not.
    """
    started = 0
    if after.wheels is not None:
        modes = (ROLLING, ROLLING) if before.wheels is None else before.wheels.modes
        started = sum((was == ROLLING) & (now != ROLLING)
                      for was, now in zip(modes, after.wheels.modes))
    # (the counts of one robot are ints, of N robots (ARRAY) arrays (N,): ``a > b`` of two
    # bools is ``a and not b``, for Python's bools and numpy's alike)
    return (counts[0] + started, counts[1] + (after.skidding > before.skidding),
            counts[2] + after.unresolved)


class Engine:
    """
    The fixed part of a simulation: the global configuration and each robot's.

    Parameters
    ----------
    config : SimulatorConfig
        The global settings (rates, lockstep, ``start_paused``, the noise seed).
    robots : sequence of (str, SimulatorConfig)
        Each robot's name and configuration (`robot_configs`).
    xp : ScalarMath or ArrayMath
        `SCALAR` for robots of floats; `ARRAY` for one robot whose fields are arrays of
        shape (N,).
    coefficients : sequence, optional
        The model constants of each robot (default from its configuration); stacked arrays
        for `ARRAY`.
    batch : sequence of SimulatorConfig, optional
        For `ARRAY`, the configurations of the N robots: their robot parameters (the
        model's constants, unless ``coefficients`` gives them, and what the sensors read)
        and their ``noise_seed`` (robot i draws the stream of an engine of that robot alone,
        the first child of its seed).  Their other settings are those of ``robots``' one
        configuration.  Without it an `ARRAY` engine runs no sensor models (the caller reads
        the state).
    slips : sequence of SlipModel or None, optional
        For `ARRAY`, each of the N robots' `twbmr_ros.core.physics.slip.SlipModel` (None
        where it never slips; default from ``batch``, else none slips): the robots whose
        wheels may slip (`twbmr_ros.core.simulator.simulation.batch_slip`).

    """

    def __init__(self, config: SimulatorConfig, robots: Sequence[Tuple[str, SimulatorConfig]],
                 xp=SCALAR, coefficients: Optional[Sequence] = None,
                 batch: Optional[Sequence[SimulatorConfig]] = None,
                 slips: Optional[Sequence] = None):
        self.config = config
        self.names = tuple(name for name, _ in robots)
        self.configs = tuple(robot for _, robot in robots)
        self.xp = xp
        self.batch = None if batch is None else tuple(batch)
        if slips is None and self.batch is not None:
            slips = [slip_model(c, Dynamics(c.robot, c.model, c.terrain))
                     if c.terrain.slips else None for c in self.batch]
        if xp is not SCALAR and slips is None and any(c.terrain.slips for c in self.configs):
            raise ValueError('an engine of N robots of stacked constants on a ground where '
                             'the wheels may slip (a finite terrain.friction) needs their slip '
                             'models: give slips (or batch, their configurations)')
        self.slips = None if slips is None else tuple(slips)
        if coefficients is None and self.batch is not None:
            coefficients = [stack_coefficients(
                [model_coefficients(c.robot, c.model, c.terrain) for c in self.batch])]
        self.coefficients = None if coefficients is None else tuple(coefficients)
        if xp is SCALAR:
            self.dynamics = tuple(Dynamics(c.robot, c.model, c.terrain) for c in self.configs)
        elif self.batch is not None:
            self.dynamics = (ArrayDynamics(
                self.coefficients[0], stack_robot_params([c.robot for c in self.batch]),
                stack_planes([plane(c.terrain) for c in self.batch])),)
        else:
            self.dynamics = ()
        if self.coefficients is None:
            self.coefficients = tuple(d.co for d in self.dynamics)
        self.tilted = tuple(is_tilted(co, xp) for co in self.coefficients)
        """Whether each robot's (a batch's: any robot's) ground is inclined: its physics steps
        add the slope's terms (`twbmr_ros.core.physics.model.is_tilted`), chosen here once."""
        self.slip_models = (tuple(slip_model(c, d) for c, d in zip(self.configs, self.dynamics))
                            if xp is SCALAR else
                            (batch_slip(self.slips or ()),) * len(self.configs))
        """Each robot's `twbmr_ros.core.physics.slip.SlipModel` (`ARRAY`: a
        `twbmr_ros.core.simulator.simulation.BatchSlip`), None where it never slips."""
        self.limits = tuple(c.step_limits for c in self.configs)
        self.steps_per_imu = config.steps_per_imu
        self.steps_per_publish = config.steps_per_publish
        self.steps_per_clock = config.steps_per_clock
        self.lockstep = config.lockstep

    def reconfigured(self, robots: Sequence[Tuple[str, SimulatorConfig]],
                     config: Optional[SimulatorConfig] = None) -> 'Engine':
        """
        Return the engine with new configurations (call it at a publish period).

        An engine of N robots (`ARRAY`) keeps its model constants and its ``batch``.
        """
        if self.xp is SCALAR:
            return Engine(self.config if config is None else config, robots, self.xp)
        return Engine(self.config if config is None else config, robots, self.xp,
                      self.coefficients, self.batch, self.slips)

    # ---- start and reset -------------------------------------------------------------
    def start(self, initial: Optional[Sequence[SimulationState]] = None,
              sensors: bool = True) -> EngineState:
        """
        Return the state at step 0 (paused with ``start_paused``).

        ``initial`` gives each robot's `SimulationState` (default its configured initial
        state); ``sensors`` False leaves the sensor models out (exact sensors read from the
        state in-process).
        """
        generators = robot_generators(self.config.sensors.noise_seed, len(self.configs))
        if self.xp is not SCALAR:
            sensors = sensors and self.batch is not None
            if sensors:
                generators = [RobotStreams([robot_generators(c.sensors.noise_seed, 1)[0]
                                            for c in self.batch])]
        robots = tuple(
            RobotState(sim=self._initial_simulation(c) if initial is None else initial[i],
                       sensing=self._initial_sensing(c, rng) if sensors else None)
            for i, (c, rng) in enumerate(zip(self.configs, generators)))
        return EngineState(step=0, robots=robots, paused=self.config.start_paused)

    def _initial_simulation(self, config: SimulatorConfig, step: int = 0) -> SimulationState:
        """Return the configured initial state (N robots: every one of the ``batch`` in it)."""
        sim = initial_simulation(config, step)
        if self.batch is None:
            return sim if self.xp is SCALAR else sim._replace(wheels=None)
        count = len(self.batch)
        return sim._replace(state=np.repeat(np.array(sim.state, dtype=float)[:, None], count,
                                            axis=1), fallen=np.zeros(count, dtype=bool),
                            wheels=None)

    def _initial_sensing(self, config: SimulatorConfig, rng, pose=None):
        start = config.start
        return initial_sensor_state(config.sensors, rng, config.imu_per_publish,
                                    (start.x, start.y, start.yaw) if pose is None else pose)

    def request_reset(self, state: EngineState, indices=None, time: bool = False
                      ) -> EngineState:
        """
        Ask for a reset at the next publish period.

        ``indices``: the robots put back to their initial state (default all; empty for
        none).  ``time``: the simulation time goes back to 0; the robots not reset keep their
        pose, velocities and pitch, and everything else starts afresh at t = 0 (sensors,
        commands, the lockstep answers).
        """
        indices = range(len(self.configs)) if indices is None else indices
        return state._replace(resets=state.resets | frozenset(indices),
                              time_reset=state.time_reset or time)

    def request_placement(self, state: EngineState, index: int,
                          placement: Placement) -> EngineState:
        """
        Ask for robot ``index`` to be placed at the next publish period (`Placement`).

        Its position, yaw, speed and yaw rate are set at once; its pitch, pitch rate, forward
        travel (so the wheel angles follow the new yaw), motors and commands are kept; the
        sensors start afresh at the new pose (the wheel odometry starts there), as at a reset.
        """
        return state._replace(placements=state.placements + ((index, placement),))

    def _reset(self, state: EngineState) -> Tuple[EngineState, Tuple[str, ...]]:
        """
        Do the resets and placements handed over, at ``state.step`` (or at 0: time reset).

        Return the state and each robot's `Sample.causes`; every ticket handed over is done.
        """
        if not (state.resets or state.time_reset or state.placements):
            if state.edits_done != state.edits_handed:
                state = state._replace(edits_done=state.edits_handed)
            return state, ('',) * len(state.robots)
        step = 0 if state.time_reset else state.step
        placed = dict(state.placements)
        robots, causes = [], []
        for i, robot in enumerate(state.robots):
            config = self.configs[i]
            if i in state.resets:
                robot = RobotState(sim=self._initial_simulation(config, step),
                                   sensing=self._sensing_afresh(config, robot),
                                   answered_ns=-1 if state.time_reset else robot.answered_ns,
                                   saturation=robot.saturation, slip=robot.slip,
                                   lift_off=(robot.lift_off[0], False))
            elif state.time_reset:
                robot = RobotState(sim=robot.sim._replace(step=0),
                                   sensing=self._sensing_afresh(config, robot, robot.sim),
                                   saturation=robot.saturation, slip=robot.slip,
                                   lift_off=robot.lift_off)
            if i in placed:
                robot = self._placed(config, robot, placed[i])
            robots.append(robot)
            causes.append(RESET if i in state.resets else PLACED if i in placed
                          else RESTARTED if state.time_reset else '')
        reached = max(state.reached_ns, self.config.step_nanoseconds(state.step)) \
            if state.time_reset else state.reached_ns
        return state._replace(step=step, robots=tuple(robots), resets=frozenset(),
                              time_reset=False, placements=(),
                              edits_done=state.edits_handed, reached_ns=reached), tuple(causes)

    def _sensing_afresh(self, config: SimulatorConfig, robot: RobotState, sim=None):
        """Return the sensor models started afresh (at ``sim``'s pose, default the start)."""
        if robot.sensing is None:
            return None
        # (x_c, y_c, yaw: a State's fields, or the rows of N robots' states)
        pose = None if sim is None else (sim.state[0], sim.state[1], sim.state[4])
        return self._initial_sensing(config, robot.sensing.rng, pose)

    def _placed(self, config: SimulatorConfig, robot: RobotState,
                placement: Placement) -> RobotState:
        sim = robot.sim
        # The yaw nearest the present one that is the same heading: the wheels turn least.
        yaw = sim.state.yaw + math.remainder(placement.yaw - sim.state.yaw, 2.0 * math.pi)
        # odom's (x, y) is the plane's point above or below it (the same point when flat)
        x_p, y_p, _ = from_odom(plane(config.terrain), placement.x, placement.y)
        sim = sim._replace(state=sim.state._replace(
            x_c=x_p, y_c=y_p, yaw=yaw, velocity=placement.velocity,
            yaw_rate=placement.yaw_rate))
        if sim.wheels is not None:      # placed on its wheels: they roll at its speed
            sim = sim._replace(wheels=sim.wheels._replace(offset_rates=(0.0, 0.0),
                                                          modes=(ROLLING, ROLLING)))
        return robot._replace(sim=sim, sensing=self._sensing_afresh(config, robot, sim),
                              reading=None)

    # ---- pause and step --------------------------------------------------------------
    def pause(self, state: EngineState, paused: bool) -> EngineState:
        """Pause or resume (a resume forgets the steps asked for and not done)."""
        if paused:
            return state._replace(paused=True)
        return state._replace(paused=False, steps_requested=state.steps_done)

    def request_step(self, state: EngineState) -> Tuple[EngineState, int]:
        """Ask for one publish period while paused; return the state and its number."""
        requested = state.steps_requested + 1
        return state._replace(steps_requested=requested), requested

    def begin_period(self, state: EngineState) -> EngineState:
        """At a publish period: count the step just done, grant the next one asked for."""
        done = state.steps_done + (1 if state.stepping else 0)
        stepping = state.paused and state.steps_requested > done
        return state._replace(steps_done=done, stepping=stepping)

    def held(self, state: EngineState) -> bool:
        """Whether the simulation waits here: paused at a publish period, no step granted."""
        return (state.paused and not state.stepping
                and state.step % self.steps_per_publish == 0)

    def hand(self, state: EngineState, requests: Requests) -> Tuple[EngineState, Requests]:
        """
        Hand the control's requests to the engine (call it at a publish period).

        The resets and placements asked for are taken (done at the next publish period,
        `sample`; their tickets with them), the pause follows the request and the steps
        asked for are granted one by one (`begin_period`).  Return the state and the
        requests without what was taken.
        """
        if requests.resets or requests.time_reset:
            state = self.request_reset(state, requests.resets, time=requests.time_reset)
        for index, placement in requests.placements:
            state = self.request_placement(state, index, placement)
        if requests.paused != state.paused:
            state = self.pause(state, requests.paused)
        # The steps asked for, fewer if some were retracted; never the one under way.
        under_way = state.steps_done + (1 if state.stepping else 0)
        state = state._replace(steps_requested=max(requests.steps, under_way))
        return (state._replace(edits_handed=requests.edits),
                requests._replace(resets=frozenset(), time_reset=False, placements=()))

    def go_on(self, state: EngineState) -> EngineState:
        """Go on from a lockstep sample not every controller answered in time (counted)."""
        return state._replace(unanswered=state.unanswered + 1)

    # ---- commands --------------------------------------------------------------------
    def take_torques(self, state: EngineState, index: int, torques, stamp_ns: int,
                     from_step: int) -> EngineState:
        """
        Take a torque command for robot ``index``, stamped with the sample it answers.

        In lockstep it is held (the newest answer wins; an older one comes too late) and acts
        from the step after its sample (`integrate`); a command stamped after the current
        step cannot answer a sample (it answers one from before a time reset, or was stamped
        on another clock, `stamped_ahead`): it is refused.  Free running, it is in force from
        ``from_step`` whatever its stamp, as a motor drive applies a command when it arrives
        (stamped ahead, it counts as answering the current step).
        """
        now_ns = self.config.step_nanoseconds(state.step)
        if stamp_ns > now_ns:
            if self.lockstep:
                return state
            stamp_ns = now_ns
        sim, sensing, command, answer, answered, disturbance, reading, saturation, slip, \
            lift_off = state.robots[index]
        answered = answered if answered > stamp_ns else stamp_ns
        if not self.lockstep:
            command = TimedInput(torques, from_step)
        elif answer is None or stamp_ns >= answer[1]:
            answer = (torques, stamp_ns)
        robot = RobotState(sim, sensing, command, answer, answered, disturbance, reading,
                           saturation, slip, lift_off)
        return self._with_robot(state, index, robot)

    def stamped_ahead(self, state: EngineState, index: int, stamp_ns: int) -> bool:
        """
        Whether a command's stamp is on a clock other than the simulation's.

        That is: after the current step, and not an answer from before the time went back
        to 0 (stamped at most the time reached then, and robot ``index`` has not answered
        since).  A node stamping with its own clock without ``use_sim_time`` (the wall
        clock), or ahead of time, does this.
        """
        if stamp_ns <= self.config.step_nanoseconds(state.step):
            return False
        return not (stamp_ns <= state.reached_ns and state.robots[index].answered_ns < 0)

    def take_disturbance(self, state: EngineState, index: int, torques,
                         from_step: int) -> EngineState:
        """Put disturbance torques on robot ``index`` from ``from_step``."""
        robot = state.robots[index]._replace(disturbance=TimedInput(torques, from_step))
        return self._with_robot(state, index, robot)

    def waiting(self, state: EngineState, index: int) -> bool:
        """Whether robot ``index`` has not yet answered the imu sample published last."""
        robot = state.robots[index]
        if robot.reading is None:
            return True
        return robot.answered_ns < self.config.step_nanoseconds(robot.reading[1].step)

    @staticmethod
    def _with_robot(state: EngineState, index: int, robot: RobotState) -> EngineState:
        robots = state.robots
        return EngineState(state.step, robots[:index] + (robot,) + robots[index + 1:],
                           *state[2:])

    # ---- time ------------------------------------------------------------------------
    def integrate(self, state: EngineState, count: int = 1,
                  observe: Optional[Callable[[int, SimulationState], None]] = None
                  ) -> EngineState:
        """
        Take ``count`` physics steps of every robot (pure: a new state).

        The lockstep answer rule (`answer_in_force`) is applied here: after the step that
        starts at a sample, the held answer to it is in force.  ``observe(index, sim)``, if
        given, sees robot ``index``'s `SimulationState` after each of its steps.
        """
        step, end = state.step, state.step + count
        xp, every = self.xp, self.steps_per_imu
        robots = []
        for index, (robot, co, limits, model, tilted) in enumerate(zip(
                state.robots, self.coefficients, self.limits, self.slip_models, self.tilted)):
            sim, sensing, command, answer, answered, disturbance, reading, saturation, slip, \
                lift_off = robot
            motor = limits.motor.enabled
            for k in range(step, end):
                before = sim
                sim = physics_step(co, limits, sim, command, disturbance, xp, model, tilted)
                if model is not None:
                    slip = slip_counts(slip, before, sim)
                if observe is not None:
                    observe(index, sim)
                if motor:
                    saturated, steps = saturation
                    now = (bool(sim.saturated[0] or sim.saturated[1]) if xp is SCALAR
                           else sim.saturated[0] | sim.saturated[1])
                    saturation = (saturated + now, steps + 1)
                if answer is not None and k % every == 0:
                    command, answer = answer_in_force(answer[0], k), None
            # (built field by field: `_replace` cost a sixth of a sample's five steps)
            robots.append(RobotState(sim, sensing, command, answer, answered, disturbance,
                                     reading, saturation, slip, lift_off))
        return EngineState(end, tuple(robots), *state[2:])

    def clock_due(self, step: int) -> bool:
        """Whether /clock is published at ``step``."""
        return step % self.steps_per_clock == 0

    def sample(self, state: EngineState) -> Tuple[EngineState, Sample]:
        """
        Measure the sample at ``state.step`` (an IMU sample step); return it.

        At a publish period the resets asked for are done first (the sample is then that of
        the initial state) and the wheel sensors are measured too.  A sample measured
        already (paused) is returned again unchanged.
        """
        full = state.step % self.steps_per_publish == 0
        causes, restarted = ('',) * len(state.robots), False
        if full:
            restarted = state.time_reset
            state, causes = self._reset(state)
        step = state.step
        robots = []
        for robot, config, dynamics, slip in zip(state.robots, self.configs, self.dynamics,
                                                 self.slip_models):
            if robot.reading is None or robot.reading[0] != step:
                robot = self._measure(robot, config, dynamics, step, full, self.xp, slip)
            robots.append(robot)
        state = state._replace(robots=tuple(robots))
        return state, Sample(step=step, full=full, imu=tuple(r.reading[1] for r in robots),
                             wheels=tuple(r.reading[2] for r in robots),
                             reset=tuple(bool(c) for c in causes), restarted=restarted,
                             causes=causes)

    @staticmethod
    def _measure(robot: RobotState, config: SimulatorConfig, dynamics: Dynamics, step: int,
                 full: bool, xp=SCALAR, slip=None) -> RobotState:
        reading = sensor_reading(dynamics, robot.sim, xp, slip)
        if xp is SCALAR:
            lifting = bool(lifting_wheels(dynamics, robot.sim, slip))
            count, was = robot.lift_off
            robot = robot._replace(lift_off=(count + (lifting and not was), lifting))
        sensing, imu = sample_imu(config.sensors, robot.sensing, reading, step,
                                  config.steps_per_imu / config.physics_rate, xp)
        wheels = robot.reading[2] if robot.reading is not None else None
        if full:
            sensing, wheels = sample_wheels(config.sensors, dynamics.params, sensing, reading,
                                            step, 1.0 / config.publish_rate, xp)
        return robot._replace(sensing=sensing, reading=(step, imu, wheels))

    def placement(self, state: EngineState, index: int) -> Placement:
        """Return robot ``index``'s pose and velocities now (ground truth, odom frame)."""
        sim = state.robots[index].sim.state
        x, y, _ = to_odom(plane(self.configs[index].terrain), sim.x_c, sim.y_c)
        return Placement(x, y, sim.yaw, sim.velocity, sim.yaw_rate)

    def acceleration(self, state: EngineState, index: int) -> Acceleration:
        """Return robot ``index``'s base_link acceleration now (`base_acceleration`)."""
        return base_acceleration(self.dynamics[index], state.robots[index].sim,
                                 self.slip_models[index])

    def last_sample(self, state: EngineState) -> Sample:
        """Return the sample measured last (to publish it again)."""
        robots = state.robots
        step = robots[0].reading[0]
        return Sample(step=step, full=step % self.steps_per_publish == 0,
                      imu=tuple(r.reading[1] for r in robots),
                      wheels=tuple(r.reading[2] for r in robots),
                      reset=(False,) * len(robots), causes=('',) * len(robots))


def lifting_wheels(dynamics: Dynamics, sim: SimulationState, slip=None) -> str:
    """
    Return which wheels would lift off now: 'left wheel', 'right wheel', 'both wheels' or ''.

    A wheel whose normal force (`twbmr_ros.core.physics.contact.contact_forces`, of the
    accelerations the sensors read: `accelerations_now`) is <= 0 would leave the ground,
    which the model does not let it (it keeps both on the plane); one robot.
    """
    if sim.fallen:
        return ''
    total = (sim.applied[0] + sim.disturbance[0], sim.applied[1] + sim.disturbance[1])
    if slip is not None and sim.wheels is not None:
        normal = wheel_accelerations(slip, sim.state, sim.wheels, total).normal
    else:
        forces = contact_forces(dynamics.params, dynamics.plane, sim.state,
                                accelerations_now(dynamics, sim), total)
        normal = (forces.normal_left, forces.normal_right)
    left, right = (not value > 0.0 for value in normal)
    return 'both wheels' if left and right else 'left wheel' if left else \
        'right wheel' if right else ''


def slipping_wheels(sim: SimulationState) -> str:
    """Return which wheels slip now: 'left wheel', 'right wheel', 'both wheels' or ''."""
    if sim.wheels is None or sim.fallen:
        return ''
    left, right = (mode != ROLLING for mode in sim.wheels.modes)
    return 'both wheels' if left and right else 'left wheel' if left else \
        'right wheel' if right else ''


def simulation_status(config: SimulatorConfig, robot_config: SimulatorConfig,
                      state: EngineState, index: int, real_time_factor: float,
                      saturation_mark: Tuple[int, int], counters, controller: bool,
                      waited: float = 0.0, conflict: str = ''):
    """
    Return robot ``index``'s diagnostic status: level, message, key-value pairs as text.

    Parameters
    ----------
    config, robot_config : SimulatorConfig
        The global configuration and the robot's.
    state : EngineState
        Now.
    index : int
        The robot.
    real_time_factor : float
        The pace measured since the last status (simulated s per wall s).
    saturation_mark : tuple
        The robot's `RobotState.saturation` at the last status.
    counters : mapping
        The node's counters (overruns, resyncs, ...), reported as they are.
    controller : bool
        Whether a controller answers the robot.
    waited : float
        How long (wall s) the simulation has waited for the robot's controller, if it waits
        for it (0: it does not).
    conflict : str
        What else publishes the robot's topics ('' if nothing does).

    Returns
    -------
    tuple
        ``(level, message, values, mark)``: 'error' (fallen, or a conflict), 'warn' (waiting
        for the controller) or 'ok', what the robot does, the values, and the saturation
        counts to give as ``saturation_mark`` next time.

    """
    robot = state.robots[index]
    sim = robot.sim
    values = {
        'simulation_time': f'{state.step / config.physics_rate:.3f}',
        'real_time_factor_target': f'{config.real_time_factor:g}',
        'real_time_factor_measured': f'{real_time_factor:.3f}',
        'model': robot_config.model, 'lockstep': str(config.lockstep).lower(),
        'paused': str(state.paused).lower(), 'pitch': f'{sim.state.pitch:+.4f}',
        'fallen': str(sim.fallen).lower(), 'controller': str(controller).lower()}
    if robot_config.motor.enabled:
        (saturated, steps), (saturated0, steps0) = robot.saturation, saturation_mark
        values['motor_saturated_share'] = (
            f'{(saturated - saturated0) / (steps - steps0):.4f}' if steps > steps0 else 'n/a')
        values['motor_saturated_share_total'] = (f'{saturated / steps:.4f}' if steps
                                                 else 'n/a')
    slipping = skidding = ''
    if robot_config.terrain.slips:
        slipping = slipping_wheels(sim)
        skidding = 'lateral skid: the turn needs more side force than terrain.friction ' \
            'gives (not modelled: the wheels keep their track)' if sim.skidding else ''
        slips, skids, unresolved = robot.slip
        values.update(wheel_slipping=slipping or 'none', wheel_slips=str(slips),
                      lateral_skidding=str(sim.skidding).lower(), lateral_skids=str(skids),
                      slip_steps_unresolved=str(unresolved))
    lifting = 'wheel lift-off: a wheel carries no load (not modelled: the wheels keep to ' \
        'the ground)' if robot.lift_off[1] and not sim.fallen else ''
    values.update(wheel_lift_offs=str(robot.lift_off[0]),
                  wheel_lifting=str(bool(lifting)).lower())
    values.update({key: str(value) for key, value in counters.items()})
    values['lockstep_timeouts'] = str(state.unanswered)
    values['waiting_for_controller'] = f'{waited:.1f}'
    problems = [(level, text) for level, text, on in (
        ('error', 'fallen: lying on the ground', sim.fallen), ('error', conflict, conflict),
        ('warn', f'waiting {waited:.1f} s for its controller to answer', waited > 0.0),
        ('warn', f'wheel slip: {slipping} slipping (encoders and wheel odometry do not '
         'follow the ground)', slipping), ('warn', skidding, skidding),
        ('warn', lifting, lifting)) if on]
    if not problems:
        return 'ok', 'upright', values, robot.saturation
    level = 'error' if any(level == 'error' for level, _ in problems) else 'warn'
    return level, '; '.join(text for _, text in problems), values, robot.saturation
